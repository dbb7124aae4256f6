//! Fast Sync Read / Fast Bulk Read replies: ONE status packet from ID 254 holding a block
//! `ERR ID data… CRC_L CRC_H` per device, in request order, never stuffed.
//!
//! Each block's CRC covers the packet from its header through that block's data (a running CRC);
//! the last block's CRC is the packet CRC.

use super::crc::{crc16, crc16_update};
use super::encode::{EncodeError, PacketWriter};
use super::instruction::{Instruction, StatusError};
use super::packet::{Packet, PREFIX_LEN};
use super::BROADCAST_ID;

/// Why a Fast read reply could not be split.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FastReplyError {
    /// Not a status packet from ID 254.
    NotAFastReply,
    /// The payload length does not match the requested block lengths.
    LengthMismatch,
    /// The CRC ending the block of this (0-based) index does not match.
    BlockCrc(usize),
}

impl core::fmt::Display for FastReplyError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NotAFastReply => f.write_str("not a fast read reply (status from ID 254)"),
            Self::LengthMismatch => {
                f.write_str("reply length does not match the requested lengths")
            }
            Self::BlockCrc(i) => write!(f, "CRC of block {i} does not match"),
        }
    }
}

impl core::error::Error for FastReplyError {}

/// One device's answer inside a Fast read reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FastBlock<'a> {
    /// The device's error byte.
    pub error: StatusError,
    /// The device's ID.
    pub id: u8,
    /// The bytes it read.
    pub data: &'a [u8],
}

/// Block data lengths: one for every device (Fast Sync Read) or one per device (Fast Bulk Read).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Lengths<'l> {
    Same { length: u16, count: usize },
    Each(&'l [u16]),
}

impl Lengths<'_> {
    fn count(&self) -> usize {
        match self {
            Self::Same { count, .. } => *count,
            Self::Each(l) => l.len(),
        }
    }
    fn get(&self, i: usize) -> usize {
        match self {
            Self::Same { length, .. } => usize::from(*length),
            Self::Each(l) => l.get(i).map_or(0, |&n| usize::from(n)),
        }
    }
}

/// Iterator over the blocks of a Fast read reply, checking each block's CRC.
#[derive(Debug, Clone)]
pub struct FastBlocks<'a, 'l> {
    bytes: &'a [u8],
    lengths: Lengths<'l>,
    index: usize,
    pos: usize,
    crc: u16,
}

impl<'a> Iterator for FastBlocks<'a, '_> {
    type Item = Result<FastBlock<'a>, FastReplyError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.index >= self.lengths.count() {
            return None;
        }
        let i = self.index;
        let data_end = self.pos + 2 + self.lengths.get(i);
        let block = &self.bytes[self.pos..data_end];
        self.crc = crc16_update(self.crc, block);
        let last = i + 1 == self.lengths.count();
        self.index += 1;
        if !last {
            let wire = u16::from_le_bytes([self.bytes[data_end], self.bytes[data_end + 1]]);
            if wire != self.crc {
                self.index = self.lengths.count();
                return Some(Err(FastReplyError::BlockCrc(i)));
            }
            self.crc = crc16_update(self.crc, &self.bytes[data_end..data_end + 2]);
            self.pos = data_end + 2;
        }
        Some(Ok(FastBlock {
            error: StatusError::from_byte(block[0]),
            id: block[1],
            data: &block[2..],
        }))
    }
}

fn split<'a, 'l>(
    packet: &Packet<'a>,
    lengths: Lengths<'l>,
) -> Result<FastBlocks<'a, 'l>, FastReplyError> {
    if !packet.is_status() || packet.id() != BROADCAST_ID {
        return Err(FastReplyError::NotAFastReply);
    }
    let count = lengths.count();
    let expected = match lengths {
        Lengths::Same { length, count } => (usize::from(length) + 4).checked_mul(count),
        Lengths::Each(l) => Some(l.iter().map(|&n| usize::from(n) + 4).sum()),
    };
    // The last block's CRC is the packet CRC, which is not part of the payload.
    if count == 0 || expected != Some(packet.payload().len() + 2) {
        return Err(FastReplyError::LengthMismatch);
    }
    let bytes = packet.bytes();
    Ok(FastBlocks {
        bytes,
        lengths,
        index: 0,
        pos: PREFIX_LEN,
        crc: crc16(&bytes[..PREFIX_LEN]),
    })
}

impl<'a> Packet<'a> {
    /// Splits a Fast Sync Read reply of `count` devices reading `length` bytes each.
    pub fn fast_sync_read_blocks(
        &self,
        length: u16,
        count: usize,
    ) -> Result<FastBlocks<'a, 'static>, FastReplyError> {
        split(self, Lengths::Same { length, count })
    }

    /// Splits a Fast Bulk Read reply; `lengths[i]` is what device `i` of the request reads.
    pub fn fast_bulk_read_blocks<'l>(
        &self,
        lengths: &'l [u16],
    ) -> Result<FastBlocks<'a, 'l>, FastReplyError> {
        split(self, Lengths::Each(lengths))
    }
}

/// Encodes a Fast read reply from its blocks (what the simulator sends), returning its length.
pub fn encode_fast_reply(buf: &mut [u8], blocks: &[FastBlock<'_>]) -> Result<usize, EncodeError> {
    let mut w = PacketWriter::unstuffed(buf, BROADCAST_ID, Instruction::Status.code())?;
    for (i, block) in blocks.iter().enumerate() {
        w.push(&[block.error.byte(), block.id])?.push(block.data)?;
        if i + 1 < blocks.len() {
            // LEN is not known yet but is covered by this CRC: compute it from the final size.
            w.push(&[0, 0])?;
        }
    }
    if blocks.is_empty() {
        return Err(EncodeError::LengthMismatch);
    }
    let total = w.finish()?;
    // LEN is now in place: fill in the intermediate block CRCs front to back.
    let mut pos = PREFIX_LEN;
    for block in &blocks[..blocks.len() - 1] {
        let data_end = pos + 2 + block.data.len();
        let crc = crc16(&buf[..data_end]);
        buf[data_end..data_end + 2].copy_from_slice(&crc.to_le_bytes());
        pos = data_end + 2;
    }
    let packet_crc = crc16(&buf[..total - 2]);
    buf[total - 2..total].copy_from_slice(&packet_crc.to_le_bytes());
    Ok(total)
}
