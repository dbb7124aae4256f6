//! Xbus frames: `FA | BID=FF | MID | LEN | [LENext u16 BE] | DATA | CS`, checksum, encoder, parser.

use core::fmt;

/// First byte of every frame.
pub const PREAMBLE: u8 = 0xFA;
/// Bus identifier of the master/device link (the only one a serial MTi uses).
pub const BUS_ID: u8 = 0xFF;
/// `LEN` value that announces a 2-byte big-endian extended length.
pub const EXTENDED_LEN_MARKER: u8 = 0xFF;
/// Largest payload a standard (1-byte) length can announce.
pub const MAX_STANDARD_PAYLOAD_LEN: usize = 254;
/// Largest payload this crate encodes or accepts. The format allows 65535, but devices send at most 2048
/// in practice; capping it keeps a false preamble from making a reader wait for 64 KiB of garbage.
pub const MAX_PAYLOAD_LEN: usize = 2048;
/// Bytes before the payload of a standard frame (`FA FF MID LEN`).
pub const STANDARD_HEADER_LEN: usize = 4;
/// Bytes before the payload of an extended frame (`FA FF MID FF LENhi LENlo`).
pub const EXTENDED_HEADER_LEN: usize = 6;
/// Length of the longest frame this crate encodes or accepts.
pub const MAX_FRAME_LEN: usize = EXTENDED_HEADER_LEN + MAX_PAYLOAD_LEN + 1;

/// The checksum byte for the bytes after the preamble (`BID..last data byte`): the sum of all of them
/// and the checksum is 0 mod 256.
pub fn checksum(after_preamble: &[u8]) -> u8 {
    after_preamble
        .iter()
        .fold(0u8, |acc, &b| acc.wrapping_add(b))
        .wrapping_neg()
}

/// True if the bytes after the preamble, checksum included, sum to 0 mod 256.
pub fn checksum_ok(after_preamble_with_cs: &[u8]) -> bool {
    after_preamble_with_cs
        .iter()
        .fold(0u8, |acc, &b| acc.wrapping_add(b))
        == 0
}

/// Header length used for a payload of `payload_len` bytes (standard up to 254, else extended).
pub const fn header_len(payload_len: usize) -> usize {
    if payload_len > MAX_STANDARD_PAYLOAD_LEN {
        EXTENDED_HEADER_LEN
    } else {
        STANDARD_HEADER_LEN
    }
}

/// Total encoded length of a frame carrying `payload_len` bytes.
pub const fn frame_len(payload_len: usize) -> usize {
    header_len(payload_len) + payload_len + 1
}

/// Why a frame could not be encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EncodeError {
    /// The output buffer is shorter than the encoded frame.
    BufferTooSmall {
        /// Bytes the frame needs.
        needed: usize,
        /// Bytes the caller provided.
        available: usize,
    },
    /// The payload is longer than [`MAX_PAYLOAD_LEN`].
    PayloadTooLong {
        /// Requested payload length.
        len: usize,
    },
    /// A message field cannot be represented (for example more than 32 output settings).
    InvalidField,
}

impl fmt::Display for EncodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BufferTooSmall { needed, available } => {
                write!(
                    f,
                    "output buffer too small: need {needed} bytes, have {available}"
                )
            }
            Self::PayloadTooLong { len } => {
                write!(f, "payload of {len} bytes exceeds {MAX_PAYLOAD_LEN}")
            }
            Self::InvalidField => f.write_str("message field out of range"),
        }
    }
}

/// Writes a frame with message id `mid` and a payload of `payload_len` bytes into `out`; `fill` writes the
/// payload into the slice it is given. Returns the frame length.
pub fn write_frame_with(
    mid: u8,
    payload_len: usize,
    out: &mut [u8],
    fill: impl FnOnce(&mut [u8]),
) -> Result<usize, EncodeError> {
    if payload_len > MAX_PAYLOAD_LEN {
        return Err(EncodeError::PayloadTooLong { len: payload_len });
    }
    let total = frame_len(payload_len);
    if out.len() < total {
        return Err(EncodeError::BufferTooSmall {
            needed: total,
            available: out.len(),
        });
    }
    let hdr = header_len(payload_len);
    out[0] = PREAMBLE;
    out[1] = BUS_ID;
    out[2] = mid;
    if hdr == EXTENDED_HEADER_LEN {
        out[3] = EXTENDED_LEN_MARKER;
        // payload_len <= MAX_PAYLOAD_LEN, so it fits in u16.
        out[4..6].copy_from_slice(&(payload_len as u16).to_be_bytes());
    } else {
        out[3] = payload_len as u8;
    }
    fill(&mut out[hdr..hdr + payload_len]);
    out[total - 1] = checksum(&out[1..total - 1]);
    Ok(total)
}

/// Encodes a frame with message id `mid` and `payload` into `out`; returns the frame length.
pub fn encode_frame(mid: u8, payload: &[u8], out: &mut [u8]) -> Result<usize, EncodeError> {
    write_frame_with(mid, payload.len(), out, |dst| dst.copy_from_slice(payload))
}

/// Why a byte slice is not exactly one valid frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameError {
    /// Fewer bytes than the header and checksum need.
    Truncated {
        /// Bytes the frame announces (or the minimum header).
        needed: usize,
        /// Bytes available.
        available: usize,
    },
    /// The first byte is not `FA`.
    BadPreamble(u8),
    /// The bus id is not `FF`.
    BadBusId(u8),
    /// The announced payload exceeds [`MAX_PAYLOAD_LEN`].
    TooLong(usize),
    /// The checksum does not bring the sum to 0.
    BadChecksum {
        /// The checksum the bytes call for.
        expected: u8,
        /// The checksum received.
        received: u8,
    },
    /// Bytes follow the frame.
    TrailingBytes(usize),
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Truncated { needed, available } => {
                write!(f, "truncated frame: need {needed} bytes, have {available}")
            }
            Self::BadPreamble(b) => write!(f, "bad preamble 0x{b:02X}"),
            Self::BadBusId(b) => write!(f, "bad bus id 0x{b:02X}"),
            Self::TooLong(n) => write!(f, "payload length {n} exceeds {MAX_PAYLOAD_LEN}"),
            Self::BadChecksum { expected, received } => {
                write!(
                    f,
                    "bad checksum 0x{received:02X}, expected 0x{expected:02X}"
                )
            }
            Self::TrailingBytes(n) => write!(f, "{n} bytes after the frame"),
        }
    }
}

/// One validated frame, borrowing its bytes.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Frame<'a> {
    bytes: &'a [u8],
    header_len: u8,
}

impl<'a> Frame<'a> {
    /// Wraps bytes already known to be a whole, checksum-valid frame with the given header length.
    pub(crate) fn from_validated(bytes: &'a [u8], header_len: usize) -> Self {
        Self {
            bytes,
            header_len: header_len as u8,
        }
    }

    /// Parses `bytes` as exactly one frame.
    pub fn parse(bytes: &'a [u8]) -> Result<Self, FrameError> {
        let (hdr, payload_len) = parse_header(bytes)?;
        let total = hdr + payload_len + 1;
        if bytes.len() < total {
            return Err(FrameError::Truncated {
                needed: total,
                available: bytes.len(),
            });
        }
        if bytes.len() > total {
            return Err(FrameError::TrailingBytes(bytes.len() - total));
        }
        if !checksum_ok(&bytes[1..total]) {
            return Err(FrameError::BadChecksum {
                expected: checksum(&bytes[1..total - 1]),
                received: bytes[total - 1],
            });
        }
        Ok(Self::from_validated(bytes, hdr))
    }

    /// Message identifier.
    pub fn mid(&self) -> u8 {
        self.bytes[2]
    }

    /// Payload (`DATA`) bytes.
    pub fn payload(&self) -> &'a [u8] {
        let hdr = usize::from(self.header_len);
        &self.bytes[hdr..self.bytes.len() - 1]
    }

    /// The whole frame, preamble to checksum.
    pub fn bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// True if the frame used the 2-byte extended length.
    pub fn is_extended(&self) -> bool {
        usize::from(self.header_len) == EXTENDED_HEADER_LEN
    }
}

impl fmt::Debug for Frame<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Frame")
            .field("mid", &self.mid())
            .field("payload", &self.payload())
            .finish()
    }
}

/// Parses the header at the start of `bytes`: returns (header length, payload length).
fn parse_header(bytes: &[u8]) -> Result<(usize, usize), FrameError> {
    if bytes.len() < STANDARD_HEADER_LEN + 1 {
        return Err(FrameError::Truncated {
            needed: STANDARD_HEADER_LEN + 1,
            available: bytes.len(),
        });
    }
    if bytes[0] != PREAMBLE {
        return Err(FrameError::BadPreamble(bytes[0]));
    }
    if bytes[1] != BUS_ID {
        return Err(FrameError::BadBusId(bytes[1]));
    }
    if bytes[3] != EXTENDED_LEN_MARKER {
        return Ok((STANDARD_HEADER_LEN, usize::from(bytes[3])));
    }
    if bytes.len() < EXTENDED_HEADER_LEN {
        return Err(FrameError::Truncated {
            needed: EXTENDED_HEADER_LEN + 1,
            available: bytes.len(),
        });
    }
    let len = usize::from(u16::from_be_bytes([bytes[4], bytes[5]]));
    if len > MAX_PAYLOAD_LEN {
        return Err(FrameError::TooLong(len));
    }
    Ok((EXTENDED_HEADER_LEN, len))
}
