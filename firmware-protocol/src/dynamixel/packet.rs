//! A decoded packet (a borrowed view) and the one-frame parser the stream decoder is built on.

use super::crc::crc16;
use super::instruction::{Instruction, StatusError};
use super::stuffing::unstuff_in_place;
use super::{BROADCAST_ID, HEADER, MAX_DEVICE_ID};

/// Bytes before the parameters: header (4), ID, LEN (2), INST.
pub const PREFIX_LEN: usize = 8;
/// LEN of the shortest valid packet (an instruction without parameters).
pub const MIN_LEN_FIELD: u16 = 3;
/// LEN of the shortest valid status packet (error byte, no parameters).
pub const MIN_STATUS_LEN_FIELD: u16 = 4;

/// A CRC-checked, un-stuffed packet: instruction or status.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Packet<'a> {
    /// Header through last un-stuffed payload byte (no CRC). `bytes[5..7]` keeps the wire LEN.
    bytes: &'a [u8],
}

impl<'a> Packet<'a> {
    /// The device ID (254 = broadcast; a status from 254 is a Fast read reply).
    #[must_use]
    pub fn id(&self) -> u8 {
        self.bytes[4]
    }

    /// The raw instruction byte.
    #[must_use]
    pub fn instruction_code(&self) -> u8 {
        self.bytes[7]
    }

    /// The instruction, if the code is a known one.
    #[must_use]
    pub fn instruction(&self) -> Option<Instruction> {
        Instruction::from_code(self.instruction_code())
    }

    /// True for a status (reply) packet.
    #[must_use]
    pub fn is_status(&self) -> bool {
        self.instruction_code() == Instruction::Status.code()
    }

    /// Everything after INST, un-stuffed: for a status this starts with the error byte.
    #[must_use]
    pub fn payload(&self) -> &'a [u8] {
        &self.bytes[PREFIX_LEN..]
    }

    /// The parameters: the payload, minus the error byte of a status.
    #[must_use]
    pub fn params(&self) -> &'a [u8] {
        if self.is_status() {
            &self.payload()[1..]
        } else {
            self.payload()
        }
    }

    /// The error byte of a status packet (`None` for an instruction).
    #[must_use]
    pub fn status_error(&self) -> Option<StatusError> {
        self.is_status()
            .then(|| StatusError::from_byte(self.payload()[0]))
    }

    /// Header through the last payload byte, as the CRC saw it for unstuffed packets.
    #[must_use]
    pub fn bytes(&self) -> &'a [u8] {
        self.bytes
    }
}

/// Why bytes at a header could not become a packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameError {
    /// The bytes do not start with `FF FF FD 00`.
    NoHeader,
    /// More bytes are needed: at least this many in total.
    Incomplete(usize),
    /// ID 253 or 255, which no packet carries.
    BadId(u8),
    /// LEN below the minimum for its kind or above the configured maximum.
    BadLength(u16),
    /// The CRC does not match.
    BadCrc,
}

/// Parses one packet at the start of `frame`, un-stuffing it in place.
///
/// On success returns the packet and the number of wire bytes it used. `max_len_field` is the largest
/// LEN accepted (so a corrupt LEN cannot make the caller wait for 64 KiB). A status from the broadcast
/// ID is a Fast read reply and is never un-stuffed.
pub fn parse_frame(
    frame: &mut [u8],
    max_len_field: u16,
) -> Result<(Packet<'_>, usize), FrameError> {
    let total = check_frame(frame, max_len_field)?;
    Ok((unstuff_checked(frame, total), total))
}

/// Un-stuffs a frame `check_frame` accepted as `total` bytes long and returns its view.
pub(crate) fn unstuff_checked(frame: &mut [u8], total: usize) -> Packet<'_> {
    let is_fast_reply = frame[7] == Instruction::Status.code() && frame[4] == BROADCAST_ID;
    let end = total - 2;
    let payload_len = if is_fast_reply {
        end - PREFIX_LEN
    } else {
        unstuff_in_place(&mut frame[PREFIX_LEN..end])
    };
    Packet {
        bytes: &frame[..PREFIX_LEN + payload_len],
    }
}

/// Checks header, ID, LEN and CRC without changing anything; returns the wire length.
pub(crate) fn check_frame(frame: &[u8], max_len_field: u16) -> Result<usize, FrameError> {
    let have = frame.len();
    if frame[..have.min(4)] != HEADER[..have.min(4)] {
        return Err(FrameError::NoHeader);
    }
    if have < 7 {
        return Err(FrameError::Incomplete(7));
    }
    let id = frame[4];
    if id > MAX_DEVICE_ID && id != BROADCAST_ID {
        return Err(FrameError::BadId(id));
    }
    let len = u16::from_le_bytes([frame[5], frame[6]]);
    if !(MIN_LEN_FIELD..=max_len_field).contains(&len) {
        return Err(FrameError::BadLength(len));
    }
    if have < PREFIX_LEN {
        return Err(FrameError::Incomplete(PREFIX_LEN));
    }
    if frame[7] == Instruction::Status.code() && len < MIN_STATUS_LEN_FIELD {
        return Err(FrameError::BadLength(len));
    }
    let total = 7 + usize::from(len);
    if have < total {
        return Err(FrameError::Incomplete(total));
    }
    let wire_crc = u16::from_le_bytes([frame[total - 2], frame[total - 1]]);
    if crc16(&frame[..total - 2]) != wire_crc {
        return Err(FrameError::BadCrc);
    }
    Ok(total)
}

/// Why a packet's parameters do not fit its instruction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamsError {
    /// The packet is a status, not an instruction.
    NotAnInstruction,
    /// The instruction code is not one of Protocol 2.0's.
    UnknownInstruction(u8),
    /// The parameter count does not fit the instruction.
    BadParamsLength,
}

impl core::fmt::Display for ParamsError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NotAnInstruction => f.write_str("packet is a status, not an instruction"),
            Self::UnknownInstruction(c) => write!(f, "unknown instruction 0x{c:02X}"),
            Self::BadParamsLength => f.write_str("parameter length does not fit the instruction"),
        }
    }
}

impl core::error::Error for ParamsError {}

/// An instruction packet's parameters, decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InstructionParams<'a> {
    /// Ping.
    Ping,
    /// Read `length` bytes at `address`.
    Read {
        /// First address.
        address: u16,
        /// Number of bytes.
        length: u16,
    },
    /// Write `data` at `address`.
    Write {
        /// First address.
        address: u16,
        /// Bytes written.
        data: &'a [u8],
    },
    /// Registered write.
    RegWrite {
        /// First address.
        address: u16,
        /// Bytes written.
        data: &'a [u8],
    },
    /// Action.
    Action,
    /// Factory reset with its option byte.
    FactoryReset {
        /// 0xFF all, 0x01 keep ID, 0x02 keep ID and baud.
        option: u8,
    },
    /// Reboot.
    Reboot,
    /// Clear: option byte and key.
    Clear {
        /// All parameters (option, then the 4-byte key).
        params: &'a [u8],
    },
    /// Control Table Backup: operation and key.
    ControlTableBackup {
        /// All parameters (operation, then the 4-byte key).
        params: &'a [u8],
    },
    /// Sync Read or Fast Sync Read (`fast` tells which).
    SyncRead {
        /// Fast variant (one reply packet).
        fast: bool,
        /// First address.
        address: u16,
        /// Bytes per device.
        length: u16,
        /// Devices, in reply order.
        ids: &'a [u8],
    },
    /// Sync Write.
    SyncWrite(SyncWriteEntries<'a>),
    /// Bulk Read or Fast Bulk Read.
    BulkRead {
        /// Fast variant (one reply packet).
        fast: bool,
        /// Per-device ranges.
        entries: BulkReadEntries<'a>,
    },
    /// Bulk Write.
    BulkWrite(BulkWriteEntries<'a>),
}

fn u16_at(bytes: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([bytes[at], bytes[at + 1]])
}

impl<'a> Packet<'a> {
    /// Decodes an instruction's parameters by its instruction.
    pub fn instruction_params(&self) -> Result<InstructionParams<'a>, ParamsError> {
        let p = self.params();
        let code = self.instruction_code();
        let instruction =
            Instruction::from_code(code).ok_or(ParamsError::UnknownInstruction(code))?;
        let need = |ok: bool| {
            if ok {
                Ok(())
            } else {
                Err(ParamsError::BadParamsLength)
            }
        };
        Ok(match instruction {
            Instruction::Status => return Err(ParamsError::NotAnInstruction),
            Instruction::Ping => InstructionParams::Ping,
            Instruction::Action => InstructionParams::Action,
            Instruction::Reboot => InstructionParams::Reboot,
            Instruction::Read => {
                need(p.len() == 4)?;
                InstructionParams::Read {
                    address: u16_at(p, 0),
                    length: u16_at(p, 2),
                }
            }
            Instruction::Write | Instruction::RegWrite => {
                need(p.len() >= 2)?;
                let (address, data) = (u16_at(p, 0), &p[2..]);
                if instruction == Instruction::Write {
                    InstructionParams::Write { address, data }
                } else {
                    InstructionParams::RegWrite { address, data }
                }
            }
            Instruction::FactoryReset => {
                need(p.len() == 1)?;
                InstructionParams::FactoryReset { option: p[0] }
            }
            Instruction::Clear => InstructionParams::Clear { params: p },
            Instruction::ControlTableBackup => InstructionParams::ControlTableBackup { params: p },
            Instruction::SyncRead | Instruction::FastSyncRead => {
                need(p.len() >= 4)?;
                InstructionParams::SyncRead {
                    fast: instruction == Instruction::FastSyncRead,
                    address: u16_at(p, 0),
                    length: u16_at(p, 2),
                    ids: &p[4..],
                }
            }
            Instruction::SyncWrite => {
                need(p.len() >= 4)?;
                let length = u16_at(p, 2);
                need((p.len() - 4).is_multiple_of(usize::from(length) + 1))?;
                InstructionParams::SyncWrite(SyncWriteEntries {
                    address: u16_at(p, 0),
                    length,
                    rest: &p[4..],
                })
            }
            Instruction::BulkRead | Instruction::FastBulkRead => {
                need(p.len().is_multiple_of(5))?;
                InstructionParams::BulkRead {
                    fast: instruction == Instruction::FastBulkRead,
                    entries: BulkReadEntries { rest: p },
                }
            }
            Instruction::BulkWrite => {
                // Walk once to check every entry fits; the iterator can then not fail.
                let mut rest = p;
                while !rest.is_empty() {
                    need(rest.len() >= 5)?;
                    let n = 5 + usize::from(u16_at(rest, 3));
                    need(rest.len() >= n)?;
                    rest = &rest[n..];
                }
                InstructionParams::BulkWrite(BulkWriteEntries { rest: p })
            }
        })
    }
}

/// Sync Write entries: `(id, data)` pairs, all `length` bytes long.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SyncWriteEntries<'a> {
    /// First address.
    pub address: u16,
    /// Bytes per device.
    pub length: u16,
    rest: &'a [u8],
}

impl<'a> Iterator for SyncWriteEntries<'a> {
    type Item = (u8, &'a [u8]);
    fn next(&mut self) -> Option<Self::Item> {
        let n = usize::from(self.length) + 1;
        if self.rest.len() < n {
            return None;
        }
        let (entry, rest) = self.rest.split_at(n);
        self.rest = rest;
        Some((entry[0], &entry[1..]))
    }
}

/// Bulk Read entries: `(id, address, length)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BulkReadEntries<'a> {
    rest: &'a [u8],
}

impl Iterator for BulkReadEntries<'_> {
    type Item = super::encode::BulkReadEntry;
    fn next(&mut self) -> Option<Self::Item> {
        if self.rest.len() < 5 {
            return None;
        }
        let (e, rest) = self.rest.split_at(5);
        self.rest = rest;
        Some(super::encode::BulkReadEntry {
            id: e[0],
            address: u16_at(e, 1),
            length: u16_at(e, 3),
        })
    }
}

/// Bulk Write entries: id, address and data per device.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BulkWriteEntries<'a> {
    rest: &'a [u8],
}

impl<'a> Iterator for BulkWriteEntries<'a> {
    type Item = super::encode::BulkWriteEntry<'a>;
    fn next(&mut self) -> Option<Self::Item> {
        if self.rest.len() < 5 {
            return None;
        }
        let n = 5 + usize::from(u16_at(self.rest, 3));
        if self.rest.len() < n {
            return None;
        }
        let (e, rest) = self.rest.split_at(n);
        self.rest = rest;
        Some(super::encode::BulkWriteEntry {
            id: e[0],
            address: u16_at(e, 1),
            data: &e[5..],
        })
    }
}
