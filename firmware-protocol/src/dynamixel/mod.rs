//! Dynamixel Protocol 2.0: CRC, byte stuffing, encoders for every instruction and the status reply,
//! a borrowed packet view, Fast read reply splitting and an incremental stream decoder.
//!
//! ```
//! use dyret_firmware_protocol::dynamixel::{encode_sync_read, Event, StreamDecoder};
//! let mut buf = [0u8; 32];
//! let n = encode_sync_read(&mut buf, 132, 4, &[1, 2]).unwrap();
//! assert_eq!(&buf[..n], &[0xFF, 0xFF, 0xFD, 0x00, 0xFE, 0x09, 0x00, 0x82, 0x84, 0x00, 0x04, 0x00, 0x01, 0x02, 0xCE, 0xFA]);
//!
//! let mut decoder = StreamDecoder::<256>::new();
//! decoder.push(&[0x00, 0x13]); // line noise
//! decoder.push(&buf[..n]);
//! assert!(matches!(decoder.next_event(), Some(Event::Dropped { .. })));
//! match decoder.next_event() {
//!     Some(Event::Packet { packet, .. }) => assert_eq!(packet.params()[4..], [1, 2]),
//!     other => panic!("{other:?}"),
//! }
//! ```

pub mod crc;
pub mod encode;
pub mod fast;
pub mod instruction;
pub mod packet;
pub mod stream;
pub mod stuffing;

pub use encode::{
    encode_action, encode_bulk_read, encode_bulk_write, encode_clear, encode_clear_multi_turn,
    encode_control_table_backup, encode_factory_reset, encode_fast_bulk_read,
    encode_fast_sync_read, encode_ping, encode_read, encode_reboot, encode_reg_write,
    encode_status, encode_sync_read, encode_sync_write, encode_write, BackupOperation,
    BulkReadEntry, BulkWriteEntry, EncodeError, FactoryResetOption, PacketWriter, CLEAR_KEY,
};
pub use fast::{encode_fast_reply, FastBlock, FastBlocks, FastReplyError};
pub use instruction::{ErrorNumber, Instruction, StatusError};
pub use packet::{parse_frame, FrameError, InstructionParams, Packet, ParamsError};
pub use stream::{DecoderStats, DropCount, DropReason, Event, StreamDecoder};

/// The four bytes every packet starts with.
pub const HEADER: [u8; 4] = [0xFF, 0xFF, 0xFD, 0x00];
/// The broadcast ID.
pub const BROADCAST_ID: u8 = 0xFE;
/// The highest device ID.
pub const MAX_DEVICE_ID: u8 = 0xFC;

/// Bytes on the wire for an instruction or status with `stuffed_params` parameter bytes (after INST;
/// for a status this includes the error byte).
#[must_use]
pub const fn packet_len(stuffed_params: usize) -> usize {
    packet::PREFIX_LEN + stuffed_params + 2
}
