//! Incremental Xbus stream decoder: bytes arrive in chunks of any size, whole frames come out.
//!
//! Resync rules (see `XBUS.md`): search for the pair `FA FF`; when a candidate frame fails its
//! checksum, drop only the preamble byte and rescan from the next byte, because a real frame may start
//! inside the rejected one; a candidate announcing more than the length cap is rejected at once, so a false
//! preamble never makes the reader wait for more than one capped frame of garbage. Partial frames are kept
//! across pushes. Memory is one fixed array of `N` bytes.

use super::frame::{
    checksum_ok, Frame, BUS_ID, EXTENDED_HEADER_LEN, EXTENDED_LEN_MARKER, MAX_PAYLOAD_LEN,
    PREAMBLE, STANDARD_HEADER_LEN,
};

/// Buffer capacity that holds the longest frame ([`super::MAX_FRAME_LEN`]) with room to spare.
pub const DEFAULT_CAPACITY: usize = 4096;

/// Smallest buffer the decoder accepts: an extended header, an empty payload and the checksum, plus one.
pub const MIN_CAPACITY: usize = EXTENDED_HEADER_LEN + 2;

/// Why bytes were dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DropReason {
    /// Bytes that are not the start of an `FA FF` pair.
    Garbage,
    /// The preamble of a candidate frame whose checksum failed.
    BadChecksum,
    /// The preamble of a candidate frame announcing a payload above the length cap.
    TooLong,
    /// The preamble of a candidate frame still incomplete when the input ended (see
    /// [`StreamDecoder::finish`]), or trailing bytes at the end of input.
    Truncated,
}

impl DropReason {
    /// All reasons, in the order used by [`DropStats`].
    pub const ALL: [DropReason; 4] = [
        DropReason::Garbage,
        DropReason::BadChecksum,
        DropReason::TooLong,
        DropReason::Truncated,
    ];

    /// snake_case name, for logs and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Self::Garbage => "garbage",
            Self::BadChecksum => "bad_checksum",
            Self::TooLong => "too_long",
            Self::Truncated => "truncated",
        }
    }

    fn index(self) -> usize {
        match self {
            Self::Garbage => 0,
            Self::BadChecksum => 1,
            Self::TooLong => 2,
            Self::Truncated => 3,
        }
    }
}

/// Running counts of what the decoder produced and dropped, for line-quality reports.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DropStats {
    /// Valid frames emitted.
    pub frames: u64,
    /// Bytes in valid frames.
    pub frame_bytes: u64,
    events: [u64; 4],
    bytes: [u64; 4],
}

impl DropStats {
    /// Number of drop events for `reason` (for `BadChecksum`/`TooLong`, the number of rejected candidates).
    pub fn events(&self, reason: DropReason) -> u64 {
        self.events[reason.index()]
    }

    /// Number of bytes dropped for `reason`.
    pub fn bytes(&self, reason: DropReason) -> u64 {
        self.bytes[reason.index()]
    }

    /// Bytes dropped for any reason.
    pub fn dropped_bytes(&self) -> u64 {
        self.bytes.iter().sum()
    }
}

/// A span of bytes the decoder discarded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dropped<'a> {
    /// Stream offset of the first dropped byte (counting every byte ever pushed).
    pub offset: u64,
    /// Why they were dropped.
    pub reason: DropReason,
    /// The dropped bytes.
    pub bytes: &'a [u8],
}

/// What [`StreamDecoder::poll`] yields.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event<'a> {
    /// A checksum-valid frame.
    Frame {
        /// Stream offset of its preamble.
        offset: u64,
        /// The frame.
        frame: Frame<'a>,
    },
    /// Bytes that were discarded.
    Dropped(Dropped<'a>),
}

/// Incremental decoder with a fixed buffer of `N` bytes.
///
/// Use: [`push`](Self::push) bytes (it takes as many as fit), then [`poll`](Self::poll) until `None`,
/// and repeat; or let [`decode`](Self::decode) do that loop. At end of input call
/// [`finish`](Self::finish) and poll again to drain what is left.
#[derive(Clone)]
pub struct StreamDecoder<const N: usize = DEFAULT_CAPACITY> {
    buf: [u8; N],
    start: usize,
    end: usize,
    /// Stream offset of `buf[start]`.
    offset: u64,
    max_payload_len: usize,
    finishing: bool,
    stats: DropStats,
}

impl<const N: usize> Default for StreamDecoder<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> StreamDecoder<N> {
    /// A decoder whose length cap is [`MAX_PAYLOAD_LEN`], or less if `N` cannot hold such a frame.
    pub fn new() -> Self {
        // Compile-time check that N can hold at least an empty extended frame (no stall when full).
        let () = Self::CAPACITY_OK;
        Self {
            buf: [0; N],
            start: 0,
            end: 0,
            offset: 0,
            max_payload_len: Self::payload_cap_for_capacity(),
            finishing: false,
            stats: DropStats::default(),
        }
    }

    const CAPACITY_OK: () = assert!(N >= MIN_CAPACITY, "StreamDecoder capacity too small");

    /// Largest payload a buffer of `N` bytes can hold as a whole frame.
    const fn payload_cap_for_capacity() -> usize {
        let room = N.saturating_sub(EXTENDED_HEADER_LEN + 1);
        if room < MAX_PAYLOAD_LEN {
            room
        } else {
            MAX_PAYLOAD_LEN
        }
    }

    /// Lowers the length cap: candidates announcing more payload are rejected as [`DropReason::TooLong`]
    /// without waiting for their bytes. Set it to the largest frame the link is configured to carry to
    /// resync faster. Values above what the buffer can hold are clamped.
    pub fn with_max_payload_len(mut self, max_payload_len: usize) -> Self {
        self.max_payload_len = max_payload_len.min(Self::payload_cap_for_capacity());
        self
    }

    /// Current length cap.
    pub fn max_payload_len(&self) -> usize {
        self.max_payload_len
    }

    /// Counters of frames and dropped bytes so far.
    pub fn stats(&self) -> &DropStats {
        &self.stats
    }

    /// Bytes held (a partial frame, or bytes not yet polled).
    pub fn buffered(&self) -> usize {
        self.end - self.start
    }

    /// Stream offset of the next byte [`push`](Self::push) will take.
    pub fn stream_offset(&self) -> u64 {
        self.offset + self.buffered() as u64
    }

    /// Forgets buffered bytes (without counting them) and the end-of-input mark; keeps stats and offset.
    pub fn clear(&mut self) {
        self.offset += self.buffered() as u64;
        self.start = 0;
        self.end = 0;
        self.finishing = false;
    }

    /// Copies as many bytes of `input` as fit into the buffer and returns how many it took. It takes at
    /// least one byte whenever `input` is non-empty and every event has been polled.
    pub fn push(&mut self, input: &[u8]) -> usize {
        self.finishing = false;
        if self.start > 0 && self.end + input.len() > N {
            self.buf.copy_within(self.start..self.end, 0);
            self.end -= self.start;
            self.start = 0;
        }
        let n = input.len().min(N - self.end);
        self.buf[self.end..self.end + n].copy_from_slice(&input[..n]);
        self.end += n;
        n
    }

    /// Marks the end of input: from now on [`poll`](Self::poll) resolves incomplete candidates (dropping
    /// their preamble as [`DropReason::Truncated`] and rescanning the rest) until the buffer is empty.
    /// A later [`push`](Self::push) clears the mark.
    pub fn finish(&mut self) {
        self.finishing = true;
    }

    /// Pushes all of `input`, calling `on_event` for every event; does not [`finish`](Self::finish).
    pub fn decode(&mut self, mut input: &[u8], on_event: &mut dyn FnMut(Event<'_>)) {
        loop {
            while let Some(ev) = self.poll() {
                on_event(ev);
            }
            if input.is_empty() {
                break;
            }
            let n = self.push(input);
            input = &input[n..];
        }
    }

    /// Finishes the input and calls `on_event` for everything still buffered.
    pub fn decode_finish(&mut self, on_event: &mut dyn FnMut(Event<'_>)) {
        self.finish();
        while let Some(ev) = self.poll() {
            on_event(ev);
        }
        self.finishing = false;
    }

    /// The next frame or dropped span, or `None` if more bytes are needed.
    pub fn poll(&mut self) -> Option<Event<'_>> {
        let avail = &self.buf[self.start..self.end];
        if avail.is_empty() {
            return None;
        }
        match find_preamble(avail) {
            Some(0) => {}
            Some(i) => return Some(self.drop_front(i, DropReason::Garbage)),
            None => {
                // A trailing FA may pair with the next byte pushed.
                let keep = usize::from(!self.finishing && avail[avail.len() - 1] == PREAMBLE);
                let n = avail.len() - keep;
                if n == 0 {
                    return None;
                }
                let reason = if keep == 0 && self.finishing && n == 1 && avail[0] == PREAMBLE {
                    DropReason::Truncated
                } else {
                    DropReason::Garbage
                };
                return Some(self.drop_front(n, reason));
            }
        }
        // avail starts with FA FF.
        if avail.len() < STANDARD_HEADER_LEN {
            return self.incomplete();
        }
        let (hdr, payload_len) = if avail[3] == EXTENDED_LEN_MARKER {
            if avail.len() < EXTENDED_HEADER_LEN {
                return self.incomplete();
            }
            (
                EXTENDED_HEADER_LEN,
                usize::from(u16::from_be_bytes([avail[4], avail[5]])),
            )
        } else {
            (STANDARD_HEADER_LEN, usize::from(avail[3]))
        };
        if payload_len > self.max_payload_len {
            return Some(self.drop_front(1, DropReason::TooLong));
        }
        let total = hdr + payload_len + 1;
        if avail.len() < total {
            return self.incomplete();
        }
        if !checksum_ok(&avail[1..total]) {
            return Some(self.drop_front(1, DropReason::BadChecksum));
        }
        let offset = self.offset;
        let start = self.start;
        self.start += total;
        self.offset += total as u64;
        self.stats.frames += 1;
        self.stats.frame_bytes += total as u64;
        Some(Event::Frame {
            offset,
            frame: Frame::from_validated(&self.buf[start..start + total], hdr),
        })
    }

    /// A candidate needs more bytes: wait, unless the input has ended.
    fn incomplete(&mut self) -> Option<Event<'_>> {
        if self.finishing {
            Some(self.drop_front(1, DropReason::Truncated))
        } else {
            None
        }
    }

    fn drop_front(&mut self, n: usize, reason: DropReason) -> Event<'_> {
        let offset = self.offset;
        let start = self.start;
        self.start += n;
        self.offset += n as u64;
        self.stats.events[reason.index()] += 1;
        self.stats.bytes[reason.index()] += n as u64;
        if self.start == self.end {
            self.start = 0;
            self.end = 0;
        }
        Event::Dropped(Dropped {
            offset,
            reason,
            bytes: &self.buf[start..start + n],
        })
    }
}

/// Index of the first `FA FF` pair in `bytes`.
fn find_preamble(bytes: &[u8]) -> Option<usize> {
    let mut from = 0;
    while let Some(i) = bytes[from..].iter().position(|&b| b == PREAMBLE) {
        let at = from + i;
        match bytes.get(at + 1) {
            Some(&BUS_ID) => return Some(at),
            Some(_) => from = at + 1,
            None => return None,
        }
    }
    None
}
