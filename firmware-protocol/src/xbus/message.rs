//! Typed Xbus messages: the configuration requests and replies the driver uses, Error, and MTData2.

use core::fmt;

use super::frame::{write_frame_with, EncodeError, Frame};
use super::mid::MessageId;
use super::mtdata2::{MtData2, MtData2Error};
use super::output_config::{OutputConfigError, OutputConfiguration};

/// Longest product code the device sends.
pub const MAX_PRODUCT_CODE_LEN: usize = 20;

macro_rules! code_enum {
    (
        $(#[$meta:meta])* $name:ident: $repr:ty {
            $($(#[$doc:meta])* $variant:ident = $code:literal, $str:literal;)*
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $name {
            $($(#[$doc])* $variant,)*
            /// A code this crate does not know, preserved.
            Unknown($repr),
        }

        impl $name {
            /// From the wire code.
            pub fn from_code(code: $repr) -> Self {
                match code { $($code => Self::$variant,)* other => Self::Unknown(other) }
            }

            /// The wire code.
            pub fn code(self) -> $repr {
                match self { $(Self::$variant => $code,)* Self::Unknown(c) => c }
            }

            /// snake_case name (`unknown` for unknown codes).
            pub fn name(self) -> &'static str {
                match self { $(Self::$variant => $str,)* Self::Unknown(_) => "unknown" }
            }
        }
    };
}

code_enum! {
    /// Error codes of the Error message (MID 0x42).
    ErrorCode: u8 {
        /// Invalid period.
        InvalidPeriod = 0x03, "invalid_period";
        /// Invalid message.
        InvalidMessage = 0x04, "invalid_message";
        /// Timer overflow.
        TimerOverflow = 0x1E, "timer_overflow";
        /// Invalid baud rate.
        InvalidBaudrate = 0x20, "invalid_baudrate";
        /// Invalid parameter.
        InvalidParameter = 0x21, "invalid_parameter";
        /// TX buffer full.
        TxBufferFull = 0x23, "tx_buffer_full";
        /// TX buffer overflow.
        TxBufferOverflow = 0x24, "tx_buffer_overflow";
        /// Device error.
        DeviceError = 0x28, "device_error";
        /// More output than the baud rate carries.
        DataOverflow = 0x29, "data_overflow";
        /// Sample buffer overflow.
        SampleBufferOverflow = 0x2A, "sample_buffer_overflow";
        /// Power dip.
        PowerDip = 0x2D, "power_dip";
        /// Overheating.
        Overheating = 0x2F, "overheating";
        /// Invalid filter profile.
        InvalidFilterProfile = 0x31, "invalid_filter_profile";
        /// Invalid stored settings.
        InvalidStoredSettings = 0x32, "invalid_stored_settings";
        /// Output configuration error.
        OutputConfigurationError = 0x35, "output_configuration_error";
    }
}

code_enum! {
    /// Baud-rate codes of Req/SetBaudrate.
    BaudRate: u8 {
        /// 460800 bit/s.
        B460800 = 0x00, "460800";
        /// 230400 bit/s.
        B230400 = 0x01, "230400";
        /// 115200 bit/s (the default).
        B115200 = 0x02, "115200";
        /// 921600 bit/s.
        B921600 = 0x0A, "921600";
        /// 921600 bit/s, code of older firmware.
        B921600Legacy = 0x80, "921600";
        /// 2 Mbit/s.
        B2000000 = 0x0C, "2000000";
        /// 4 Mbit/s.
        B4000000 = 0x0D, "4000000";
    }
}

impl BaudRate {
    /// The code of a rate in bits per second (current firmware's codes), `None` if the MTi has
    /// no such rate.
    pub fn from_bits_per_s(bps: u32) -> Option<Self> {
        Some(match bps {
            115_200 => Self::B115200,
            230_400 => Self::B230400,
            460_800 => Self::B460800,
            921_600 => Self::B921600,
            2_000_000 => Self::B2000000,
            4_000_000 => Self::B4000000,
            _ => return None,
        })
    }

    /// Bits per second, `None` for unknown codes.
    pub fn bits_per_s(self) -> Option<u32> {
        Some(match self {
            Self::B460800 => 460_800,
            Self::B230400 => 230_400,
            Self::B115200 => 115_200,
            Self::B921600 | Self::B921600Legacy => 921_600,
            Self::B2000000 => 2_000_000,
            Self::B4000000 => 4_000_000,
            Self::Unknown(_) => return None,
        })
    }
}

code_enum! {
    /// What ResetOrientation (MID 0xA4) resets.
    ResetOrientationCode: u16 {
        /// Store the current alignment in non-volatile memory.
        Store = 0, "store";
        /// Heading reset.
        Heading = 1, "heading";
        /// Inclination reset.
        Inclination = 3, "inclination";
        /// Alignment reset (heading and inclination).
        Alignment = 4, "alignment";
    }
}

/// Firmware revision (reply to ReqFWRev): 3 bytes, or 11 with build number and SCM revision.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FirmwareRevision {
    /// Major.
    pub major: u8,
    /// Minor.
    pub minor: u8,
    /// Revision.
    pub revision: u8,
    /// Build number and SCM revision, on firmware that sends them.
    pub build: Option<(u32, u32)>,
}

/// Product code (reply to ReqProductCode): printable ASCII, at most 20 bytes, stored inline.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct ProductCode {
    bytes: [u8; MAX_PRODUCT_CODE_LEN],
    len: u8,
}

impl ProductCode {
    /// From the payload bytes; trailing spaces and NULs (padding) are dropped.
    pub fn new(bytes: &[u8]) -> Result<Self, MessageError> {
        if bytes.len() > MAX_PRODUCT_CODE_LEN {
            return Err(MessageError::BadLength {
                mid: MessageId::PRODUCT_CODE,
                len: bytes.len(),
            });
        }
        let trimmed_len = bytes
            .iter()
            .rposition(|&b| b != b' ' && b != 0)
            .map_or(0, |i| i + 1);
        let trimmed = &bytes[..trimmed_len];
        if !trimmed.iter().all(|b| (0x20..0x7F).contains(b)) {
            return Err(MessageError::NotAscii);
        }
        let mut code = Self {
            bytes: [0; MAX_PRODUCT_CODE_LEN],
            len: trimmed_len as u8,
        };
        code.bytes[..trimmed_len].copy_from_slice(trimmed);
        Ok(code)
    }

    /// The code, e.g. `MTi-30-2A8G4`.
    pub fn as_str(&self) -> &str {
        // Only printable ASCII is stored, so this never fails.
        core::str::from_utf8(&self.bytes[..usize::from(self.len)]).unwrap_or("")
    }
}

impl fmt::Debug for ProductCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_tuple("ProductCode").field(&self.as_str()).finish()
    }
}

/// Why a frame is not a well-formed message of its MID.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MessageError {
    /// The payload length does not fit the message.
    BadLength {
        /// Message id.
        mid: MessageId,
        /// Payload length received.
        len: usize,
    },
    /// A product code that is not printable ASCII.
    NotAscii,
    /// A malformed output configuration.
    OutputConfiguration(OutputConfigError),
    /// A malformed MTData2 payload.
    MtData2(MtData2Error),
}

impl fmt::Display for MessageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BadLength { mid, len } => {
                write!(
                    f,
                    "payload of {len} bytes is invalid for MID 0x{:02X}",
                    mid.0
                )
            }
            Self::NotAscii => f.write_str("product code is not printable ASCII"),
            Self::OutputConfiguration(e) => write!(f, "{e}"),
            Self::MtData2(e) => write!(f, "{e}"),
        }
    }
}

/// A decoded Xbus message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Message<'a> {
    /// ReqDID (0x00).
    ReqDid,
    /// DeviceID (0x01).
    DeviceId(u32),
    /// GoToConfig (0x30).
    GoToConfig,
    /// GoToConfigAck (0x31).
    GoToConfigAck,
    /// GoToMeasurement (0x10).
    GoToMeasurement,
    /// GoToMeasurementAck (0x11).
    GoToMeasurementAck,
    /// WakeUp (0x3E).
    WakeUp,
    /// WakeUpAck (0x3F).
    WakeUpAck,
    /// Reset (0x40).
    Reset,
    /// ResetAck (0x41).
    ResetAck,
    /// ReqProductCode (0x1C).
    ReqProductCode,
    /// ProductCode (0x1D).
    ProductCode(ProductCode),
    /// ReqFWRev (0x12).
    ReqFwRev,
    /// FirmwareRev (0x13).
    FirmwareRev(FirmwareRevision),
    /// ReqBaudrate (0x18, empty).
    ReqBaudrate,
    /// SetBaudrate (0x18, 1 byte).
    SetBaudrate(BaudRate),
    /// Reply to ReqBaudrate (0x19, 1 byte).
    Baudrate(BaudRate),
    /// Reply to SetBaudrate (0x19, empty).
    SetBaudrateAck,
    /// ReqOutputConfiguration (0xC0, empty).
    ReqOutputConfiguration,
    /// SetOutputConfiguration (0xC0).
    SetOutputConfiguration(OutputConfiguration),
    /// Reply to Req/SetOutputConfiguration (0xC1): what the device applied.
    OutputConfiguration(OutputConfiguration),
    /// ReqOptionFlags (0x48, empty).
    ReqOptionFlags,
    /// SetOptionFlags (0x48): flags to set, flags to clear.
    SetOptionFlags {
        /// Flags to set.
        set: u32,
        /// Flags to clear.
        clear: u32,
    },
    /// Reply with the option flags (0x49, u32).
    OptionFlags(u32),
    /// Empty reply to SetOptionFlags (0x49).
    SetOptionFlagsAck,
    /// ReqFilterProfile (0x64, empty).
    ReqFilterProfile,
    /// SetFilterProfile (0x64, u16: the profile number; MTi 10/100 series: 39 general,
    /// 40 high_mag_dep, 41 dynamic, 42 low_mag_dep, 43 vru_general).
    SetFilterProfile(u16),
    /// Reply to ReqFilterProfile (0x65, u16).
    FilterProfile(u16),
    /// Empty reply to SetFilterProfile (0x65).
    SetFilterProfileAck,
    /// ResetOrientation (0xA4).
    ResetOrientation(ResetOrientationCode),
    /// ResetOrientationAck (0xA5).
    ResetOrientationAck,
    /// Error (0x42): the code and any bytes after it.
    Error {
        /// Error code.
        code: ErrorCode,
        /// Bytes after the code (device-specific detail), usually empty.
        detail: &'a [u8],
    },
    /// MTData2 (0x36).
    MtData2(MtData2<'a>),
    /// Any other message, undecoded.
    Other {
        /// Message id.
        mid: MessageId,
        /// Payload.
        payload: &'a [u8],
    },
}

fn be_u32(b: &[u8]) -> u32 {
    u32::from_be_bytes([b[0], b[1], b[2], b[3]])
}

impl<'a> Message<'a> {
    /// Decodes a frame.
    pub fn decode(frame: &Frame<'a>) -> Result<Self, MessageError> {
        Self::from_parts(MessageId(frame.mid()), frame.payload())
    }

    /// Decodes a message from its id and payload.
    pub fn from_parts(mid: MessageId, p: &'a [u8]) -> Result<Self, MessageError> {
        let bad = || MessageError::BadLength { mid, len: p.len() };
        let empty = |m: Self| if p.is_empty() { Ok(m) } else { Err(bad()) };
        match mid {
            MessageId::REQ_DID => empty(Self::ReqDid),
            MessageId::DEVICE_ID if p.len() == 4 => Ok(Self::DeviceId(be_u32(p))),
            MessageId::DEVICE_ID => Err(bad()),
            MessageId::GO_TO_CONFIG => empty(Self::GoToConfig),
            MessageId::GO_TO_CONFIG_ACK => empty(Self::GoToConfigAck),
            MessageId::GO_TO_MEASUREMENT => empty(Self::GoToMeasurement),
            MessageId::GO_TO_MEASUREMENT_ACK => empty(Self::GoToMeasurementAck),
            MessageId::WAKE_UP => empty(Self::WakeUp),
            MessageId::WAKE_UP_ACK => empty(Self::WakeUpAck),
            MessageId::RESET => empty(Self::Reset),
            MessageId::RESET_ACK => empty(Self::ResetAck),
            MessageId::REQ_PRODUCT_CODE => empty(Self::ReqProductCode),
            MessageId::PRODUCT_CODE => ProductCode::new(p).map(Self::ProductCode),
            MessageId::REQ_FW_REV => empty(Self::ReqFwRev),
            MessageId::FIRMWARE_REV => match p.len() {
                3 | 11 => Ok(Self::FirmwareRev(FirmwareRevision {
                    major: p[0],
                    minor: p[1],
                    revision: p[2],
                    build: (p.len() == 11).then(|| (be_u32(&p[3..]), be_u32(&p[7..]))),
                })),
                _ => Err(bad()),
            },
            MessageId::BAUDRATE => match p {
                [] => Ok(Self::ReqBaudrate),
                [code] => Ok(Self::SetBaudrate(BaudRate::from_code(*code))),
                _ => Err(bad()),
            },
            MessageId::BAUDRATE_ACK => match p {
                [] => Ok(Self::SetBaudrateAck),
                [code] => Ok(Self::Baudrate(BaudRate::from_code(*code))),
                _ => Err(bad()),
            },
            MessageId::OUTPUT_CONFIGURATION if p.is_empty() => Ok(Self::ReqOutputConfiguration),
            MessageId::OUTPUT_CONFIGURATION => OutputConfiguration::parse(p)
                .map(Self::SetOutputConfiguration)
                .map_err(MessageError::OutputConfiguration),
            MessageId::OUTPUT_CONFIGURATION_ACK => OutputConfiguration::parse(p)
                .map(Self::OutputConfiguration)
                .map_err(MessageError::OutputConfiguration),
            MessageId::OPTION_FLAGS => match p.len() {
                0 => Ok(Self::ReqOptionFlags),
                8 => Ok(Self::SetOptionFlags {
                    set: be_u32(p),
                    clear: be_u32(&p[4..]),
                }),
                _ => Err(bad()),
            },
            MessageId::OPTION_FLAGS_ACK => match p.len() {
                0 => Ok(Self::SetOptionFlagsAck),
                4 => Ok(Self::OptionFlags(be_u32(p))),
                _ => Err(bad()),
            },
            MessageId::FILTER_PROFILE => match p {
                [] => Ok(Self::ReqFilterProfile),
                [hi, lo] => Ok(Self::SetFilterProfile(u16::from_be_bytes([*hi, *lo]))),
                _ => Err(bad()),
            },
            MessageId::FILTER_PROFILE_ACK => match p {
                [] => Ok(Self::SetFilterProfileAck),
                [hi, lo] => Ok(Self::FilterProfile(u16::from_be_bytes([*hi, *lo]))),
                _ => Err(bad()),
            },
            MessageId::RESET_ORIENTATION => match p {
                [hi, lo] => Ok(Self::ResetOrientation(ResetOrientationCode::from_code(
                    u16::from_be_bytes([*hi, *lo]),
                ))),
                _ => Err(bad()),
            },
            MessageId::RESET_ORIENTATION_ACK => empty(Self::ResetOrientationAck),
            MessageId::ERROR => match p.split_first() {
                Some((code, detail)) => Ok(Self::Error {
                    code: ErrorCode::from_code(*code),
                    detail,
                }),
                None => Err(bad()),
            },
            MessageId::MT_DATA2 => MtData2::parse(p)
                .map(Self::MtData2)
                .map_err(MessageError::MtData2),
            mid => Ok(Self::Other { mid, payload: p }),
        }
    }

    /// The message id.
    pub fn mid(&self) -> MessageId {
        match self {
            Self::ReqDid => MessageId::REQ_DID,
            Self::DeviceId(_) => MessageId::DEVICE_ID,
            Self::GoToConfig => MessageId::GO_TO_CONFIG,
            Self::GoToConfigAck => MessageId::GO_TO_CONFIG_ACK,
            Self::GoToMeasurement => MessageId::GO_TO_MEASUREMENT,
            Self::GoToMeasurementAck => MessageId::GO_TO_MEASUREMENT_ACK,
            Self::WakeUp => MessageId::WAKE_UP,
            Self::WakeUpAck => MessageId::WAKE_UP_ACK,
            Self::Reset => MessageId::RESET,
            Self::ResetAck => MessageId::RESET_ACK,
            Self::ReqProductCode => MessageId::REQ_PRODUCT_CODE,
            Self::ProductCode(_) => MessageId::PRODUCT_CODE,
            Self::ReqFwRev => MessageId::REQ_FW_REV,
            Self::FirmwareRev(_) => MessageId::FIRMWARE_REV,
            Self::ReqBaudrate | Self::SetBaudrate(_) => MessageId::BAUDRATE,
            Self::Baudrate(_) | Self::SetBaudrateAck => MessageId::BAUDRATE_ACK,
            Self::ReqOutputConfiguration | Self::SetOutputConfiguration(_) => {
                MessageId::OUTPUT_CONFIGURATION
            }
            Self::OutputConfiguration(_) => MessageId::OUTPUT_CONFIGURATION_ACK,
            Self::ReqOptionFlags | Self::SetOptionFlags { .. } => MessageId::OPTION_FLAGS,
            Self::OptionFlags(_) | Self::SetOptionFlagsAck => MessageId::OPTION_FLAGS_ACK,
            Self::ReqFilterProfile | Self::SetFilterProfile(_) => MessageId::FILTER_PROFILE,
            Self::FilterProfile(_) | Self::SetFilterProfileAck => MessageId::FILTER_PROFILE_ACK,
            Self::ResetOrientation(_) => MessageId::RESET_ORIENTATION,
            Self::ResetOrientationAck => MessageId::RESET_ORIENTATION_ACK,
            Self::Error { .. } => MessageId::ERROR,
            Self::MtData2(_) => MessageId::MT_DATA2,
            Self::Other { mid, .. } => *mid,
        }
    }

    /// snake_case name, distinguishing requests and replies that share a MID.
    pub fn name(&self) -> &'static str {
        match self {
            Self::ReqBaudrate => "req_baudrate",
            Self::SetBaudrate(_) => "set_baudrate",
            Self::Baudrate(_) => "baudrate",
            Self::SetBaudrateAck => "set_baudrate_ack",
            Self::ReqOutputConfiguration => "req_output_configuration",
            Self::SetOutputConfiguration(_) => "set_output_configuration",
            Self::OutputConfiguration(_) => "output_configuration",
            Self::ReqOptionFlags => "req_option_flags",
            Self::SetOptionFlags { .. } => "set_option_flags",
            Self::OptionFlags(_) => "option_flags",
            Self::SetOptionFlagsAck => "set_option_flags_ack",
            Self::ReqFilterProfile => "req_filter_profile",
            Self::SetFilterProfile(_) => "set_filter_profile",
            Self::FilterProfile(_) => "filter_profile",
            Self::SetFilterProfileAck => "set_filter_profile_ack",
            Self::FirmwareRev(_) => "firmware_rev",
            other => other.mid().name().unwrap_or("unknown"),
        }
    }

    /// Payload length when encoded.
    pub fn payload_len(&self) -> usize {
        match self {
            Self::DeviceId(_) | Self::OptionFlags(_) => 4,
            Self::ProductCode(c) => usize::from(c.len),
            Self::FirmwareRev(r) => {
                if r.build.is_some() {
                    11
                } else {
                    3
                }
            }
            Self::SetBaudrate(_) | Self::Baudrate(_) => 1,
            Self::SetOutputConfiguration(c) | Self::OutputConfiguration(c) => c.payload_len(),
            Self::SetOptionFlags { .. } => 8,
            Self::ResetOrientation(_) | Self::SetFilterProfile(_) | Self::FilterProfile(_) => 2,
            Self::Error { detail, .. } => 1 + detail.len(),
            Self::MtData2(m) => m.payload().len(),
            Self::Other { payload, .. } => payload.len(),
            _ => 0,
        }
    }

    /// Encodes the message as a frame into `out`; returns the frame length.
    pub fn encode(&self, out: &mut [u8]) -> Result<usize, EncodeError> {
        write_frame_with(self.mid().0, self.payload_len(), out, |p| {
            self.write_payload(p)
        })
    }

    /// Writes the payload into `p`, which holds exactly [`payload_len`](Self::payload_len) bytes.
    fn write_payload(&self, p: &mut [u8]) {
        match self {
            Self::DeviceId(v) | Self::OptionFlags(v) => p.copy_from_slice(&v.to_be_bytes()),
            Self::ProductCode(c) => p.copy_from_slice(&c.bytes[..usize::from(c.len)]),
            Self::FirmwareRev(r) => {
                p[..3].copy_from_slice(&[r.major, r.minor, r.revision]);
                if let Some((build, scm)) = r.build {
                    p[3..7].copy_from_slice(&build.to_be_bytes());
                    p[7..11].copy_from_slice(&scm.to_be_bytes());
                }
            }
            Self::SetBaudrate(b) | Self::Baudrate(b) => p[0] = b.code(),
            Self::SetOutputConfiguration(c) | Self::OutputConfiguration(c) => c.write_payload(p),
            Self::SetOptionFlags { set, clear } => {
                p[..4].copy_from_slice(&set.to_be_bytes());
                p[4..].copy_from_slice(&clear.to_be_bytes());
            }
            Self::ResetOrientation(code) => p.copy_from_slice(&code.code().to_be_bytes()),
            Self::SetFilterProfile(v) | Self::FilterProfile(v) => {
                p.copy_from_slice(&v.to_be_bytes());
            }
            Self::Error { code, detail } => {
                p[0] = code.code();
                p[1..].copy_from_slice(detail);
            }
            Self::MtData2(m) => p.copy_from_slice(m.payload()),
            Self::Other { payload, .. } => p.copy_from_slice(payload),
            _ => {}
        }
    }
}
