//! What can be wrong with a NatNet message.

use core::fmt;

/// Why a NatNet message could not be read or written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NatNetError {
    /// The message ends inside `what` (at byte `at` of the part being read, `needed` more bytes).
    Truncated {
        /// The field being read.
        what: &'static str,
        /// Its offset.
        at: usize,
        /// Bytes missing.
        needed: usize,
    },
    /// A datagram or payload longer than allowed.
    Oversized {
        /// Its length.
        len: usize,
        /// The limit.
        max: usize,
    },
    /// A count that is negative or larger than the rest of the message could hold.
    BadCount {
        /// What is counted.
        what: &'static str,
        /// The count on the wire.
        count: i32,
    },
    /// A section's declared byte size differs from what its entries take (NatNet 4.1+).
    SizeMismatch {
        /// The section.
        what: &'static str,
        /// Declared bytes.
        declared: i32,
        /// Bytes its entries take.
        actual: usize,
    },
    /// A string without its terminating NUL.
    Unterminated {
        /// The field.
        what: &'static str,
    },
    /// Bytes left over after the last field.
    TrailingBytes {
        /// How many.
        count: usize,
    },
    /// A message of another kind than expected.
    UnexpectedMessage {
        /// Expected id.
        expected: u16,
        /// Found id.
        found: u16,
    },
    /// A model description of a type this version does not have.
    UnknownDescription {
        /// Its type on the wire.
        kind: i32,
    },
    /// A NatNet version the decoders do not read (before 3.0, or 5.0 and later).
    UnsupportedVersion {
        /// Major.
        major: u8,
        /// Minor.
        minor: u8,
    },
    /// The output buffer is too small.
    BufferTooSmall {
        /// Bytes needed at least.
        needed: usize,
    },
}

impl fmt::Display for NatNetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Truncated { what, at, needed } => write!(
                f,
                "message truncated in {what} (at byte {at}, {needed} bytes missing)"
            ),
            Self::Oversized { len, max } => {
                write!(f, "message of {len} bytes, longer than {max}")
            }
            Self::BadCount { what, count } => write!(
                f,
                "{what} count {count} is negative or more than the message holds"
            ),
            Self::SizeMismatch {
                what,
                declared,
                actual,
            } => write!(
                f,
                "{what}: declared {declared} bytes, its entries take {actual}"
            ),
            Self::Unterminated { what } => write!(f, "{what}: string without its NUL"),
            Self::TrailingBytes { count } => {
                write!(f, "{count} bytes after the end of the message")
            }
            Self::UnexpectedMessage { expected, found } => {
                write!(f, "expected message {expected}, found {found}")
            }
            Self::UnknownDescription { kind } => {
                write!(f, "unknown model description type {kind}")
            }
            Self::UnsupportedVersion { major, minor } => write!(
                f,
                "NatNet {major}.{minor} is not supported (3.0 to 4.x are)"
            ),
            Self::BufferTooSmall { needed } => {
                write!(f, "output buffer too small ({needed} bytes needed)")
            }
        }
    }
}

impl core::error::Error for NatNetError {}
