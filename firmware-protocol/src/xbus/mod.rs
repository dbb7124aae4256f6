//! Xbus, the low-level protocol of Xsens MTi devices (here the MTi-30 IMU on its own serial port).
//!
//! - [`frame`]: `FA FF MID LEN [LENext] DATA CS` frames, checksum, encoder into a caller buffer, parser;
//! - [`stream`]: an incremental, fixed-memory stream decoder that resyncs after garbage and bad frames;
//! - [`mid`]: message identifiers; [`message`]: typed configuration messages, Error, MTData2;
//! - [`mtdata2`]: MTData2 items in every precision and coordinate frame, decode and encode;
//! - [`output_config`]: output configurations and the bandwidth they need at a baud rate.
//!
//! See `firmware-protocol/XBUS.md` for the resync rules, the fuzz target and the benchmark.

pub mod frame;
pub mod message;
pub mod mid;
pub mod mtdata2;
pub mod output_config;
pub mod stream;

pub use frame::{
    checksum, encode_frame, frame_len, EncodeError, Frame, FrameError, MAX_FRAME_LEN,
    MAX_PAYLOAD_LEN,
};
pub use message::{
    BaudRate, ErrorCode, FirmwareRevision, Message, MessageError, ProductCode, ResetOrientationCode,
};
pub use mid::MessageId;
pub use mtdata2::{
    encode_mtdata2, CoordinateFrame, DataType, Floats, Item, ItemError, ItemValue, MtData2,
    MtData2Error, Precision, UtcTime, Xdi,
};
pub use output_config::{
    Bandwidth, BandwidthError, OutputConfigError, OutputConfiguration, OutputRate, OutputSetting,
};
pub use stream::{DropReason, DropStats, Dropped, Event, StreamDecoder};
