//! Errors of the Dynamixel bus client.

use std::fmt;

use dyret_firmware_protocol::dynamixel::{DropReason, EncodeError, ErrorNumber, FastReplyError};

use crate::transport::TransportError;

/// Why a reply was judged corrupt.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CorruptReason {
    /// Bytes arrived in the device's turn but did not form a valid packet (bad CRC, truncated, …).
    Dropped(DropReason),
    /// A valid status from the device, but with the wrong number of parameters.
    WrongLength {
        /// Parameter bytes expected.
        expected: usize,
        /// Parameter bytes received.
        got: usize,
    },
    /// A Fast Sync Read reply that could not be split into the requested blocks.
    FastReply(FastReplyError),
    /// A Fast Sync Read block carried another ID than the request listed at its position.
    FastBlockId {
        /// The ID listed at that position.
        expected: u8,
        /// The ID in the block.
        got: u8,
    },
}

impl fmt::Display for CorruptReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Dropped(r) => write!(f, "bytes dropped as {}", r.name()),
            Self::WrongLength { expected, got } => {
                write!(f, "{got} parameter bytes where {expected} were expected")
            }
            Self::FastReply(e) => write!(f, "fast reply: {e}"),
            Self::FastBlockId { expected, got } => {
                write!(
                    f,
                    "fast reply block from ID {got} where ID {expected} was listed"
                )
            }
        }
    }
}

/// What can go wrong talking to a device on the bus.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// Nothing (valid or not) arrived from the device before the deadline.
    #[error("device {id}: no reply before the deadline")]
    Timeout {
        /// The device addressed.
        id: u8,
    },
    /// Something arrived in the device's turn but it was not a usable reply.
    #[error("device {id}: corrupt reply: {reason}")]
    Corrupt {
        /// The device addressed.
        id: u8,
        /// What was wrong.
        reason: CorruptReason,
    },
    /// The device answered with an error number: the instruction was not executed.
    #[error("device {id}: status error {} ({}){}", error.name(), error.number(), if *alert { ", hardware alert set" } else { "" })]
    Status {
        /// The device.
        id: u8,
        /// The error number (bits 0–6 of the error byte).
        error: ErrorNumber,
        /// Whether the alert bit (hardware fault) was set as well.
        alert: bool,
    },
    /// The device has a hardware fault (alert bit in its status). `bits` is its Hardware Error Status,
    /// read right after (`None` if that read failed or the model is unknown). The instruction itself
    /// was executed; torque may be off until a Reboot.
    #[error("device {id}: hardware alert, Hardware Error Status {}", match bits { Some(b) => format!("0x{b:02X}"), None => "unknown".to_owned() })]
    HardwareAlert {
        /// The device.
        id: u8,
        /// Hardware Error Status bits.
        bits: Option<u8>,
    },
    /// The device's Status Return Level means it never answers this instruction (level 0: reads
    /// get no reply). Nothing was sent.
    #[error("device {id} has Status Return Level {level} and does not answer this instruction")]
    NoReplyAtLevel {
        /// The device.
        id: u8,
        /// Its Status Return Level as the bus knows it.
        level: u8,
    },
    /// A typed write of a value outside the field's raw range (nothing was sent).
    #[error("{field}: value {value} outside {min}..={max}")]
    OutOfRange {
        /// Field name.
        field: &'static str,
        /// The value refused.
        value: i64,
        /// Lowest valid raw value.
        min: i64,
        /// Highest valid raw value.
        max: i64,
    },
    /// A typed write of a read-only field (nothing was sent).
    #[error("{field} is read-only")]
    ReadOnly {
        /// Field name.
        field: &'static str,
    },
    /// A request that does not fit the protocol or the bus's buffers (nothing was sent).
    #[error("invalid request: {0}")]
    Request(&'static str),
    /// The instruction could not be encoded (bad ID, too long).
    #[error("cannot encode the instruction: {0}")]
    Encode(#[from] EncodeError),
    /// A Factory Reset whose confirmation names another device.
    #[error("factory reset confirmation is for device {confirmed}, not {id}")]
    ConfirmationMismatch {
        /// The device addressed.
        id: u8,
        /// The device the confirmation names.
        confirmed: u8,
    },
    /// The transport failed; the bus may need reopening.
    #[error(transparent)]
    Transport(#[from] TransportError),
}

impl BusError {
    /// The device the error is about, if it is about one.
    #[must_use]
    pub fn id(&self) -> Option<u8> {
        match self {
            Self::Timeout { id }
            | Self::Corrupt { id, .. }
            | Self::Status { id, .. }
            | Self::HardwareAlert { id, .. }
            | Self::NoReplyAtLevel { id, .. }
            | Self::ConfirmationMismatch { id, .. } => Some(*id),
            _ => None,
        }
    }

    /// Whether repeating the same request may succeed (lost or damaged reply).
    #[must_use]
    pub fn is_retryable(&self) -> bool {
        matches!(self, Self::Timeout { .. } | Self::Corrupt { .. })
    }
}
