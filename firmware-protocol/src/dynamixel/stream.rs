//! Incremental stream decoder for both directions: feed bytes in chunks of any size, take out
//! packets and dropped spans.
//!
//! Resync rule: a header candidate that is rejected (bad ID, impossible LEN, bad CRC, truncated) loses
//! only its first byte; scanning restarts one byte later, so a valid packet that starts inside the
//! rejected bytes is still found. Memory is the fixed `N`-byte buffer, whatever arrives.

use super::packet::{check_frame, unstuff_checked, FrameError, Packet};
use super::HEADER;

/// Why bytes were dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DropReason {
    /// Bytes outside any packet (no header).
    Garbage,
    /// A header with ID 253 or 255.
    BadId,
    /// A header whose LEN is below the minimum or above the configured maximum.
    BadLength,
    /// A complete packet whose CRC does not match.
    BadCrc,
    /// A packet cut short: another header began inside it, or the input ended (see
    /// [`StreamDecoder::finish`]).
    Truncated,
}

impl DropReason {
    /// Every reason, in the order of [`DecoderStats::dropped`].
    pub const ALL: [DropReason; 5] = [
        Self::Garbage,
        Self::BadId,
        Self::BadLength,
        Self::BadCrc,
        Self::Truncated,
    ];

    /// A snake_case name for logs and JSON.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Garbage => "garbage",
            Self::BadId => "bad_id",
            Self::BadLength => "bad_length",
            Self::BadCrc => "bad_crc",
            Self::Truncated => "truncated",
        }
    }

    const fn index(self) -> usize {
        self as usize
    }
}

/// Dropped spans and bytes for one reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DropCount {
    /// Spans dropped (a rejected header and the bytes up to the next header, or a run of garbage).
    pub spans: u64,
    /// Bytes dropped.
    pub bytes: u64,
}

/// What the decoder has seen: the line quality the daemon reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DecoderStats {
    /// Bytes accepted by [`StreamDecoder::push`].
    pub bytes_in: u64,
    /// Packets yielded.
    pub packets: u64,
    /// Per [`DropReason`], indexed in the order of [`DropReason::ALL`].
    pub dropped: [DropCount; 5],
}

impl DecoderStats {
    /// Drops for one reason.
    #[must_use]
    pub fn dropped(&self, reason: DropReason) -> DropCount {
        self.dropped[reason.index()]
    }

    /// Total bytes dropped for any reason.
    #[must_use]
    pub fn dropped_bytes(&self) -> u64 {
        self.dropped.iter().map(|d| d.bytes).sum()
    }
}

/// One thing the decoder found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event<'a> {
    /// A valid packet starting at stream offset `offset`.
    Packet {
        /// Stream offset of its first header byte.
        offset: u64,
        /// The packet.
        packet: Packet<'a>,
    },
    /// Dropped bytes. A long span may come in several consecutive pieces with the same reason.
    Dropped {
        /// Stream offset of the first dropped byte.
        offset: u64,
        /// Why.
        reason: DropReason,
        /// The bytes, as received.
        bytes: &'a [u8],
    },
}

/// Incremental decoder with an `N`-byte buffer (the longest packet it accepts is `N` bytes).
#[derive(Debug, Clone)]
pub struct StreamDecoder<const N: usize> {
    buf: [u8; N],
    head: usize,
    tail: usize,
    /// Stream offset of `buf[head]`.
    offset: u64,
    max_len_field: u16,
    /// Bytes of the last event, removed on the next call.
    consume: usize,
    /// Reason for the span being skipped now.
    reason: DropReason,
    /// A span of `reason` is open (counted once however many pieces it comes in).
    span_open: bool,
    finishing: bool,
    stats: DecoderStats,
}

impl<const N: usize> Default for StreamDecoder<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> StreamDecoder<N> {
    const CAPACITY_OK: () = assert!(N >= 16, "StreamDecoder needs at least 16 bytes of buffer");

    /// A decoder accepting every packet that fits its buffer.
    #[must_use]
    pub fn new() -> Self {
        let () = Self::CAPACITY_OK;
        let max = u16::try_from(N - 7).unwrap_or(u16::MAX);
        Self {
            buf: [0; N],
            head: 0,
            tail: 0,
            offset: 0,
            max_len_field: max,
            consume: 0,
            reason: DropReason::Garbage,
            span_open: false,
            finishing: false,
            stats: DecoderStats::default(),
        }
    }

    /// Sets the largest LEN field accepted (clamped to what the buffer holds). A LEN above it is an
    /// impossible length: dropped at once instead of waited for.
    #[must_use]
    pub fn with_max_len_field(mut self, max_len_field: u16) -> Self {
        let cap = u16::try_from(N - 7).unwrap_or(u16::MAX);
        self.max_len_field = max_len_field.clamp(super::packet::MIN_STATUS_LEN_FIELD, cap);
        self
    }

    /// Counts so far.
    #[must_use]
    pub fn stats(&self) -> DecoderStats {
        self.stats
    }

    /// Bytes held and not yet decoded.
    #[must_use]
    pub fn buffered(&self) -> usize {
        self.tail - self.head - self.consume
    }

    /// Appends bytes; returns how many were taken (fewer than offered only when the buffer is full:
    /// take events out with [`Self::next_event`] and push the rest).
    pub fn push(&mut self, bytes: &[u8]) -> usize {
        self.release();
        if self.tail + bytes.len() > N && self.head > 0 {
            self.buf.copy_within(self.head..self.tail, 0);
            self.tail -= self.head;
            self.head = 0;
        }
        let n = bytes.len().min(N - self.tail);
        self.buf[self.tail..self.tail + n].copy_from_slice(&bytes[..n]);
        self.tail += n;
        self.finishing = false;
        self.stats.bytes_in += n as u64;
        n
    }

    /// Declares the end of the input (or an inter-byte gap long enough for devices to drop a packet):
    /// a partial packet still buffered is dropped as truncated by the following `next_event` calls.
    pub fn finish(&mut self) {
        self.finishing = true;
    }

    /// Pushes all of `bytes`, handing every event to `on_event`.
    pub fn feed(&mut self, mut bytes: &[u8], mut on_event: impl FnMut(Event<'_>)) {
        loop {
            let n = self.push(bytes);
            bytes = &bytes[n..];
            while let Some(event) = self.next_event() {
                on_event(event);
            }
            if bytes.is_empty() {
                break;
            }
        }
    }

    fn release(&mut self) {
        self.head += self.consume;
        self.offset += self.consume as u64;
        self.consume = 0;
        if self.head == self.tail {
            self.head = 0;
            self.tail = 0;
        }
    }

    /// The next packet or dropped span, or `None` when more bytes are needed.
    pub fn next_event(&mut self) -> Option<Event<'_>> {
        self.release();
        if self.head == self.tail {
            return None;
        }
        let mut skip_from = 0;
        if self.buf[self.head] == HEADER[0] {
            match check_frame(&self.buf[self.head..self.tail], self.max_len_field) {
                Ok(total) => return Some(self.take_packet(total)),
                Err(FrameError::Incomplete(_)) if !self.finishing => return None,
                Err(FrameError::NoHeader) => {}
                Err(e) => {
                    let reason = match e {
                        FrameError::BadId(_) => DropReason::BadId,
                        FrameError::BadLength(_) => DropReason::BadLength,
                        FrameError::BadCrc if self.header_inside() => DropReason::Truncated,
                        FrameError::BadCrc => DropReason::BadCrc,
                        _ => DropReason::Truncated,
                    };
                    self.reason = reason;
                    self.span_open = false;
                    skip_from = 1;
                }
            }
        }
        let data = &self.buf[self.head..self.tail];
        let (drop_len, span_ends) = match find_header(&data[skip_from..]) {
            Some(k) => (skip_from + k, true),
            // Keep a tail that may be the start of a header, unless the input has ended.
            None if self.finishing => (data.len(), true),
            None => ((data.len() - header_prefix_len(data)).max(skip_from), false),
        };
        if drop_len == 0 {
            return None;
        }
        Some(self.take_dropped(drop_len, span_ends))
    }

    /// A rejected candidate with a complete LEN: does another header start inside its span?
    fn header_inside(&self) -> bool {
        let data = &self.buf[self.head..self.tail];
        let total = 7 + usize::from(u16::from_le_bytes([data[5], data[6]]));
        find_header(&data[1..total.min(data.len())]).is_some()
    }

    fn take_packet(&mut self, total: usize) -> Event<'_> {
        self.span_open = false;
        self.reason = DropReason::Garbage;
        self.stats.packets += 1;
        self.consume = total;
        let packet = unstuff_checked(&mut self.buf[self.head..self.head + total], total);
        Event::Packet {
            offset: self.offset,
            packet,
        }
    }

    fn take_dropped(&mut self, len: usize, span_ends: bool) -> Event<'_> {
        let reason = self.reason;
        let count = &mut self.stats.dropped[reason.index()];
        if !self.span_open {
            count.spans += 1;
        }
        count.bytes += len as u64;
        self.span_open = !span_ends;
        if span_ends {
            self.reason = DropReason::Garbage;
        }
        self.consume = len;
        Event::Dropped {
            offset: self.offset,
            reason,
            bytes: &self.buf[self.head..self.head + len],
        }
    }
}

/// Position of the first full header `FF FF FD 00` in `data`.
fn find_header(data: &[u8]) -> Option<usize> {
    let mut from = 0;
    while let Some(i) = data[from..].iter().position(|&b| b == HEADER[0]) {
        let at = from + i;
        if data.len() - at < 4 {
            return None;
        }
        if data[at..at + 4] == HEADER {
            return Some(at);
        }
        from = at + 1;
    }
    None
}

/// Length of the longest suffix of `data` that is a proper prefix of the header.
fn header_prefix_len(data: &[u8]) -> usize {
    (1..=3.min(data.len()))
        .rev()
        .find(|&n| data[data.len() - n..] == HEADER[..n])
        .unwrap_or(0)
}
