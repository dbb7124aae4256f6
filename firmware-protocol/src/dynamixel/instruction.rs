//! Instruction codes and the status error byte.

/// An instruction code (the byte after LEN). [`Instruction::Status`] marks a reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Instruction {
    /// 0x01: is a device there? Replies with model number and firmware version.
    Ping = 0x01,
    /// 0x02: read `length` bytes from `address`.
    Read = 0x02,
    /// 0x03: write bytes at `address`.
    Write = 0x03,
    /// 0x04: write held until an [`Instruction::Action`].
    RegWrite = 0x04,
    /// 0x05: execute the registered write.
    Action = 0x05,
    /// 0x06: restore factory settings (option byte says what to keep).
    FactoryReset = 0x06,
    /// 0x08: restart the device.
    Reboot = 0x08,
    /// 0x10: clear the multi-turn count or errors.
    Clear = 0x10,
    /// 0x20: store or restore the control table backup.
    ControlTableBackup = 0x20,
    /// 0x55: a status packet (reply).
    Status = 0x55,
    /// 0x82: one address range from many devices, one reply each.
    SyncRead = 0x82,
    /// 0x83: one address range to many devices.
    SyncWrite = 0x83,
    /// 0x8A: like Sync Read, but all devices answer in one packet.
    FastSyncRead = 0x8A,
    /// 0x92: a different address range per device, one reply each.
    BulkRead = 0x92,
    /// 0x93: a different address range per device.
    BulkWrite = 0x93,
    /// 0x9A: like Bulk Read, but all devices answer in one packet.
    FastBulkRead = 0x9A,
}

impl Instruction {
    /// Every instruction, in code order.
    pub const ALL: [Instruction; 16] = [
        Self::Ping,
        Self::Read,
        Self::Write,
        Self::RegWrite,
        Self::Action,
        Self::FactoryReset,
        Self::Reboot,
        Self::Clear,
        Self::ControlTableBackup,
        Self::Status,
        Self::SyncRead,
        Self::SyncWrite,
        Self::FastSyncRead,
        Self::BulkRead,
        Self::BulkWrite,
        Self::FastBulkRead,
    ];

    /// The instruction with this code, if there is one.
    #[must_use]
    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.iter().copied().find(|i| i.code() == code)
    }

    /// The wire code.
    #[must_use]
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// A snake_case name for logs and JSON (`"sync_read"`).
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Ping => "ping",
            Self::Read => "read",
            Self::Write => "write",
            Self::RegWrite => "reg_write",
            Self::Action => "action",
            Self::FactoryReset => "factory_reset",
            Self::Reboot => "reboot",
            Self::Clear => "clear",
            Self::ControlTableBackup => "control_table_backup",
            Self::Status => "status",
            Self::SyncRead => "sync_read",
            Self::SyncWrite => "sync_write",
            Self::FastSyncRead => "fast_sync_read",
            Self::BulkRead => "bulk_read",
            Self::BulkWrite => "bulk_write",
            Self::FastBulkRead => "fast_bulk_read",
        }
    }
}

/// The error NUMBER in bits 0–6 of a status packet's error byte (not a set of flags).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ErrorNumber {
    /// 0: no error.
    None,
    /// 1: the device failed to process the instruction.
    ResultFail,
    /// 2: undefined instruction, or Action without a Reg Write.
    InstructionError,
    /// 3: the instruction's CRC did not match.
    CrcError,
    /// 4: the value is outside the item's range.
    DataRangeError,
    /// 5: fewer bytes than the item's size were written.
    DataLengthError,
    /// 6: the value is outside the configured limit.
    DataLimitError,
    /// 7: read-only / undefined address, or EEPROM written while torque (enable) is on.
    AccessError,
    /// 8–127: not defined by the protocol.
    Unknown(u8),
}

impl ErrorNumber {
    /// The number on the wire (0–127).
    #[must_use]
    pub const fn number(self) -> u8 {
        match self {
            Self::None => 0,
            Self::ResultFail => 1,
            Self::InstructionError => 2,
            Self::CrcError => 3,
            Self::DataRangeError => 4,
            Self::DataLengthError => 5,
            Self::DataLimitError => 6,
            Self::AccessError => 7,
            Self::Unknown(n) => n & 0x7F,
        }
    }

    /// The error for a number; only the low 7 bits are used.
    #[must_use]
    pub const fn from_number(number: u8) -> Self {
        match number & 0x7F {
            0 => Self::None,
            1 => Self::ResultFail,
            2 => Self::InstructionError,
            3 => Self::CrcError,
            4 => Self::DataRangeError,
            5 => Self::DataLengthError,
            6 => Self::DataLimitError,
            7 => Self::AccessError,
            n => Self::Unknown(n),
        }
    }

    /// A snake_case name for logs and JSON.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::ResultFail => "result_fail",
            Self::InstructionError => "instruction_error",
            Self::CrcError => "crc_error",
            Self::DataRangeError => "data_range_error",
            Self::DataLengthError => "data_length_error",
            Self::DataLimitError => "data_limit_error",
            Self::AccessError => "access_error",
            Self::Unknown(_) => "unknown",
        }
    }
}

/// A status packet's error byte: bit 7 = alert (hardware fault, read Hardware Error Status),
/// bits 0–6 = [`ErrorNumber`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct StatusError(u8);

impl StatusError {
    /// No alert, no error.
    pub const OK: StatusError = StatusError(0);
    const ALERT: u8 = 0x80;

    /// Wraps the raw byte.
    #[must_use]
    pub const fn from_byte(byte: u8) -> Self {
        Self(byte)
    }

    /// Builds the byte from its two parts.
    #[must_use]
    pub const fn new(alert: bool, number: ErrorNumber) -> Self {
        Self(if alert { Self::ALERT } else { 0 } | number.number())
    }

    /// The raw byte.
    #[must_use]
    pub const fn byte(self) -> u8 {
        self.0
    }

    /// Bit 7: the device has a hardware fault.
    #[must_use]
    pub const fn alert(self) -> bool {
        self.0 & Self::ALERT != 0
    }

    /// Bits 0–6 as an error number.
    #[must_use]
    pub const fn number(self) -> ErrorNumber {
        ErrorNumber::from_number(self.0)
    }

    /// True when neither alert nor error is set.
    #[must_use]
    pub const fn is_ok(self) -> bool {
        self.0 == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip_and_are_unique() {
        for i in Instruction::ALL {
            assert_eq!(Instruction::from_code(i.code()), Some(i));
        }
        let known = (0..=255u8)
            .filter(|&c| Instruction::from_code(c).is_some())
            .count();
        assert_eq!(known, Instruction::ALL.len());
    }

    #[test]
    fn error_byte_is_alert_plus_number() {
        for byte in 0..=255u8 {
            let e = StatusError::from_byte(byte);
            assert_eq!(e.alert(), byte >= 0x80);
            assert_eq!(e.number().number(), byte & 0x7F);
            assert_eq!(StatusError::new(e.alert(), e.number()), e);
        }
        let e = StatusError::from_byte(0x87);
        assert!(e.alert());
        assert_eq!(e.number(), ErrorNumber::AccessError);
        // 0x03 is the number three (CRC error), not bits 0 and 1.
        assert_eq!(StatusError::from_byte(0x03).number(), ErrorNumber::CrcError);
    }
}
