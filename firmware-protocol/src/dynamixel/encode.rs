//! Encoders: every instruction and the Status reply, written into a caller-provided buffer.
//!
//! Each `encode_*` function returns the number of bytes written. [`PacketWriter`] is the general tool
//! they are built on: it stuffs parameters as they are pushed and fills in LEN and CRC at the end.

use super::crc::crc16;
use super::instruction::{Instruction, StatusError};
use super::stuffing::Pattern;
use super::{BROADCAST_ID, HEADER, MAX_DEVICE_ID};

/// Why a packet could not be encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EncodeError {
    /// The output buffer is too small.
    BufferTooSmall,
    /// The stuffed parameters would not fit in the 16-bit LEN field.
    ParamsTooLong,
    /// An ID outside 0–252 (or 254 where broadcast is allowed).
    InvalidId(u8),
    /// A sync entry's data is not the common length, or a length does not fit its field.
    LengthMismatch,
}

impl core::fmt::Display for EncodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::BufferTooSmall => f.write_str("output buffer too small for the packet"),
            Self::ParamsTooLong => f.write_str("parameters too long for the LEN field"),
            Self::InvalidId(id) => write!(f, "invalid Dynamixel ID {id}"),
            Self::LengthMismatch => f.write_str("data length does not match the declared length"),
        }
    }
}

impl core::error::Error for EncodeError {}

/// Writes one packet: header, ID, INST, stuffed parameters; [`PacketWriter::finish`] adds LEN and CRC.
#[derive(Debug)]
pub struct PacketWriter<'a> {
    buf: &'a mut [u8],
    pos: usize,
    pattern: Pattern,
    stuff: bool,
}

impl<'a> PacketWriter<'a> {
    /// Starts an instruction packet to `id` (0–252 or 254 broadcast).
    pub fn instruction(
        buf: &'a mut [u8],
        id: u8,
        instruction: Instruction,
    ) -> Result<Self, EncodeError> {
        if id > MAX_DEVICE_ID && id != BROADCAST_ID {
            return Err(EncodeError::InvalidId(id));
        }
        Self::start(buf, id, instruction.code(), true)
    }

    /// Starts a status packet from `id` with its error byte.
    pub fn status(buf: &'a mut [u8], id: u8, error: StatusError) -> Result<Self, EncodeError> {
        if id > MAX_DEVICE_ID {
            return Err(EncodeError::InvalidId(id));
        }
        let mut w = Self::start(buf, id, Instruction::Status.code(), true)?;
        w.push(&[error.byte()])?;
        Ok(w)
    }

    /// Starts an unstuffed packet (the Fast read replies; see [`super::fast`]).
    pub(crate) fn unstuffed(buf: &'a mut [u8], id: u8, code: u8) -> Result<Self, EncodeError> {
        Self::start(buf, id, code, false)
    }

    fn start(buf: &'a mut [u8], id: u8, code: u8, stuff: bool) -> Result<Self, EncodeError> {
        if buf.len() < 10 {
            return Err(EncodeError::BufferTooSmall);
        }
        buf[..4].copy_from_slice(&HEADER);
        buf[4] = id;
        buf[7] = code;
        Ok(Self {
            buf,
            pos: 8,
            pattern: Pattern::default(),
            stuff,
        })
    }

    /// Appends parameter bytes, stuffing as needed.
    pub fn push(&mut self, bytes: &[u8]) -> Result<&mut Self, EncodeError> {
        for &byte in bytes {
            self.put(byte)?;
            if self.stuff && self.pattern.feed(byte) {
                self.put(0xFD)?;
            }
        }
        Ok(self)
    }

    /// Appends a little-endian u16.
    pub fn push_u16(&mut self, value: u16) -> Result<&mut Self, EncodeError> {
        self.push(&value.to_le_bytes())
    }

    fn put(&mut self, byte: u8) -> Result<(), EncodeError> {
        // Keep two bytes free for the CRC.
        if self.pos + 2 >= self.buf.len() {
            return Err(EncodeError::BufferTooSmall);
        }
        self.buf[self.pos] = byte;
        self.pos += 1;
        Ok(())
    }

    /// Fills in LEN, appends the CRC and returns the packet's length in bytes.
    pub fn finish(self) -> Result<usize, EncodeError> {
        let len = u16::try_from(self.pos - 7 + 2).map_err(|_| EncodeError::ParamsTooLong)?;
        self.buf[5..7].copy_from_slice(&len.to_le_bytes());
        let crc = crc16(&self.buf[..self.pos]);
        self.buf[self.pos..self.pos + 2].copy_from_slice(&crc.to_le_bytes());
        Ok(self.pos + 2)
    }
}

fn check_device_id(id: u8) -> Result<u8, EncodeError> {
    if id > MAX_DEVICE_ID {
        Err(EncodeError::InvalidId(id))
    } else {
        Ok(id)
    }
}

fn simple(
    buf: &mut [u8],
    id: u8,
    instruction: Instruction,
    params: &[u8],
) -> Result<usize, EncodeError> {
    let mut w = PacketWriter::instruction(buf, id, instruction)?;
    w.push(params)?;
    w.finish()
}

/// Ping `id` (254 pings every device).
pub fn encode_ping(buf: &mut [u8], id: u8) -> Result<usize, EncodeError> {
    simple(buf, id, Instruction::Ping, &[])
}

/// Read `length` bytes at `address` of `id`.
pub fn encode_read(
    buf: &mut [u8],
    id: u8,
    address: u16,
    length: u16,
) -> Result<usize, EncodeError> {
    let mut w = PacketWriter::instruction(buf, id, Instruction::Read)?;
    w.push_u16(address)?.push_u16(length)?;
    w.finish()
}

/// Write `data` at `address` of `id`.
pub fn encode_write(
    buf: &mut [u8],
    id: u8,
    address: u16,
    data: &[u8],
) -> Result<usize, EncodeError> {
    let mut w = PacketWriter::instruction(buf, id, Instruction::Write)?;
    w.push_u16(address)?.push(data)?;
    w.finish()
}

/// Register a write at `address` of `id`, executed by [`encode_action`].
pub fn encode_reg_write(
    buf: &mut [u8],
    id: u8,
    address: u16,
    data: &[u8],
) -> Result<usize, EncodeError> {
    let mut w = PacketWriter::instruction(buf, id, Instruction::RegWrite)?;
    w.push_u16(address)?.push(data)?;
    w.finish()
}

/// Execute registered writes.
pub fn encode_action(buf: &mut [u8], id: u8) -> Result<usize, EncodeError> {
    simple(buf, id, Instruction::Action, &[])
}

/// What a Factory Reset keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum FactoryResetOption {
    /// 0xFF: reset everything.
    All = 0xFF,
    /// 0x01: everything but the ID.
    ExceptId = 0x01,
    /// 0x02: everything but ID and baud rate.
    ExceptIdAndBaud = 0x02,
}

/// Factory reset `id`.
pub fn encode_factory_reset(
    buf: &mut [u8],
    id: u8,
    option: FactoryResetOption,
) -> Result<usize, EncodeError> {
    simple(buf, id, Instruction::FactoryReset, &[option as u8])
}

/// Reboot `id`; the only way to re-enable torque after a hardware-error shutdown.
pub fn encode_reboot(buf: &mut [u8], id: u8) -> Result<usize, EncodeError> {
    simple(buf, id, Instruction::Reboot, &[])
}

/// The fixed key that follows the option byte of Clear and Control Table Backup ("DXL\"").
pub const CLEAR_KEY: [u8; 4] = [0x44, 0x58, 0x4C, 0x22];

/// Clear the multi-turn revolution count of `id` (option 0x01 + key).
pub fn encode_clear_multi_turn(buf: &mut [u8], id: u8) -> Result<usize, EncodeError> {
    encode_clear(buf, id, 0x01)
}

/// Clear with an explicit option byte (0x01 multi-turn, 0x02 errors on newer firmware) + key.
pub fn encode_clear(buf: &mut [u8], id: u8, option: u8) -> Result<usize, EncodeError> {
    let mut w = PacketWriter::instruction(buf, id, Instruction::Clear)?;
    w.push(&[option])?.push(&CLEAR_KEY)?;
    w.finish()
}

/// Control Table Backup operation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum BackupOperation {
    /// 0x01: store the current control table.
    Store = 0x01,
    /// 0x02: restore the stored control table.
    Restore = 0x02,
}

/// Store or restore the control table backup of `id`.
pub fn encode_control_table_backup(
    buf: &mut [u8],
    id: u8,
    op: BackupOperation,
) -> Result<usize, EncodeError> {
    let mut w = PacketWriter::instruction(buf, id, Instruction::ControlTableBackup)?;
    w.push(&[op as u8])?.push(&CLEAR_KEY)?;
    w.finish()
}

fn sync_read_like(
    buf: &mut [u8],
    instruction: Instruction,
    address: u16,
    length: u16,
    ids: &[u8],
) -> Result<usize, EncodeError> {
    let mut w = PacketWriter::instruction(buf, BROADCAST_ID, instruction)?;
    w.push_u16(address)?.push_u16(length)?;
    for &id in ids {
        w.push(&[check_device_id(id)?])?;
    }
    w.finish()
}

/// Sync Read of `length` bytes at `address` from each of `ids`; each answers with its own status.
pub fn encode_sync_read(
    buf: &mut [u8],
    address: u16,
    length: u16,
    ids: &[u8],
) -> Result<usize, EncodeError> {
    sync_read_like(buf, Instruction::SyncRead, address, length, ids)
}

/// Fast Sync Read: like [`encode_sync_read`], answered by one packet (see [`super::fast`]).
pub fn encode_fast_sync_read(
    buf: &mut [u8],
    address: u16,
    length: u16,
    ids: &[u8],
) -> Result<usize, EncodeError> {
    sync_read_like(buf, Instruction::FastSyncRead, address, length, ids)
}

/// Sync Write of `length` bytes at `address`: one `(id, data)` per device, each `data` exactly `length` long.
pub fn encode_sync_write(
    buf: &mut [u8],
    address: u16,
    length: u16,
    entries: &[(u8, &[u8])],
) -> Result<usize, EncodeError> {
    let mut w = PacketWriter::instruction(buf, BROADCAST_ID, Instruction::SyncWrite)?;
    w.push_u16(address)?.push_u16(length)?;
    for &(id, data) in entries {
        if data.len() != usize::from(length) {
            return Err(EncodeError::LengthMismatch);
        }
        w.push(&[check_device_id(id)?])?.push(data)?;
    }
    w.finish()
}

/// One device's range in a Bulk Read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BulkReadEntry {
    /// Device ID (0–252).
    pub id: u8,
    /// First address.
    pub address: u16,
    /// Number of bytes.
    pub length: u16,
}

/// One device's write in a Bulk Write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BulkWriteEntry<'d> {
    /// Device ID (0–252).
    pub id: u8,
    /// First address.
    pub address: u16,
    /// Bytes to write (their count is the length field).
    pub data: &'d [u8],
}

fn bulk_read_like(
    buf: &mut [u8],
    instruction: Instruction,
    entries: &[BulkReadEntry],
) -> Result<usize, EncodeError> {
    let mut w = PacketWriter::instruction(buf, BROADCAST_ID, instruction)?;
    for e in entries {
        w.push(&[check_device_id(e.id)?])?
            .push_u16(e.address)?
            .push_u16(e.length)?;
    }
    w.finish()
}

/// Bulk Read: a different range per device; each answers with its own status.
pub fn encode_bulk_read(buf: &mut [u8], entries: &[BulkReadEntry]) -> Result<usize, EncodeError> {
    bulk_read_like(buf, Instruction::BulkRead, entries)
}

/// Fast Bulk Read: like [`encode_bulk_read`], answered by one packet.
pub fn encode_fast_bulk_read(
    buf: &mut [u8],
    entries: &[BulkReadEntry],
) -> Result<usize, EncodeError> {
    bulk_read_like(buf, Instruction::FastBulkRead, entries)
}

/// Bulk Write: a different range per device.
pub fn encode_bulk_write(
    buf: &mut [u8],
    entries: &[BulkWriteEntry<'_>],
) -> Result<usize, EncodeError> {
    let mut w = PacketWriter::instruction(buf, BROADCAST_ID, Instruction::BulkWrite)?;
    for e in entries {
        let length = u16::try_from(e.data.len()).map_err(|_| EncodeError::LengthMismatch)?;
        w.push(&[check_device_id(e.id)?])?
            .push_u16(e.address)?
            .push_u16(length)?
            .push(e.data)?;
    }
    w.finish()
}

/// A status packet from `id` with `error` and parameters `params` (the simulator's replies).
pub fn encode_status(
    buf: &mut [u8],
    id: u8,
    error: StatusError,
    params: &[u8],
) -> Result<usize, EncodeError> {
    let mut w = PacketWriter::status(buf, id, error)?;
    w.push(params)?;
    w.finish()
}
