//! Xbus message identifiers (MID). Every request is answered with MID + 1, or with [`MessageId::ERROR`].

/// A message identifier; the associated constants name the ones this crate knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct MessageId(pub u8);

impl MessageId {
    /// ReqDID: request the device id.
    pub const REQ_DID: Self = Self(0x00);
    /// DeviceID: reply to ReqDID (u32 BE).
    pub const DEVICE_ID: Self = Self(0x01);
    /// ReqConfiguration.
    pub const REQ_CONFIGURATION: Self = Self(0x0C);
    /// Configuration: reply to ReqConfiguration.
    pub const CONFIGURATION: Self = Self(0x0D);
    /// RestoreFactoryDef.
    pub const RESTORE_FACTORY_DEF: Self = Self(0x0E);
    /// RestoreFactoryDefAck.
    pub const RESTORE_FACTORY_DEF_ACK: Self = Self(0x0F);
    /// GoToMeasurement: leave Config state and start streaming.
    pub const GO_TO_MEASUREMENT: Self = Self(0x10);
    /// GoToMeasurementAck.
    pub const GO_TO_MEASUREMENT_ACK: Self = Self(0x11);
    /// ReqFWRev: request the firmware revision.
    pub const REQ_FW_REV: Self = Self(0x12);
    /// FirmwareRev: reply to ReqFWRev.
    pub const FIRMWARE_REV: Self = Self(0x13);
    /// ReqBaudrate (empty) / SetBaudrate (1-byte code).
    pub const BAUDRATE: Self = Self(0x18);
    /// ReqBaudrateAck (1-byte code) / SetBaudrateAck (empty).
    pub const BAUDRATE_ACK: Self = Self(0x19);
    /// ReqProductCode.
    pub const REQ_PRODUCT_CODE: Self = Self(0x1C);
    /// ProductCode: ASCII, at most 20 bytes.
    pub const PRODUCT_CODE: Self = Self(0x1D);
    /// ReqHardwareVersion.
    pub const REQ_HARDWARE_VERSION: Self = Self(0x1E);
    /// HardwareVersion.
    pub const HARDWARE_VERSION: Self = Self(0x1F);
    /// GoToConfig: stop streaming, enter Config state.
    pub const GO_TO_CONFIG: Self = Self(0x30);
    /// GoToConfigAck.
    pub const GO_TO_CONFIG_ACK: Self = Self(0x31);
    /// MTData2: measurement data.
    pub const MT_DATA2: Self = Self(0x36);
    /// WakeUp: sent by the device at power-up.
    pub const WAKE_UP: Self = Self(0x3E);
    /// WakeUpAck: keeps the device in Config state.
    pub const WAKE_UP_ACK: Self = Self(0x3F);
    /// Reset.
    pub const RESET: Self = Self(0x40);
    /// ResetAck.
    pub const RESET_ACK: Self = Self(0x41);
    /// Error.
    pub const ERROR: Self = Self(0x42);
    /// Warning.
    pub const WARNING: Self = Self(0x43);
    /// ReqOptionFlags (empty) / SetOptionFlags (set u32, clear u32).
    pub const OPTION_FLAGS: Self = Self(0x48);
    /// Reply to Req/SetOptionFlags.
    pub const OPTION_FLAGS_ACK: Self = Self(0x49);
    /// ReqFilterProfile / SetFilterProfile.
    pub const FILTER_PROFILE: Self = Self(0x64);
    /// Reply to Req/SetFilterProfile.
    pub const FILTER_PROFILE_ACK: Self = Self(0x65);
    /// ResetOrientation (u16 code).
    pub const RESET_ORIENTATION: Self = Self(0xA4);
    /// ResetOrientationAck.
    pub const RESET_ORIENTATION_ACK: Self = Self(0xA5);
    /// ReqOutputConfiguration (empty) / SetOutputConfiguration.
    pub const OUTPUT_CONFIGURATION: Self = Self(0xC0);
    /// Reply to Req/SetOutputConfiguration: what the device applied.
    pub const OUTPUT_CONFIGURATION_ACK: Self = Self(0xC1);
    /// SetErrorMode.
    pub const SET_ERROR_MODE: Self = Self(0xDA);
    /// SetErrorModeAck.
    pub const SET_ERROR_MODE_ACK: Self = Self(0xDB);

    /// snake_case name of a known id, `None` otherwise.
    pub fn name(self) -> Option<&'static str> {
        Some(match self {
            Self::REQ_DID => "req_did",
            Self::DEVICE_ID => "device_id",
            Self::REQ_CONFIGURATION => "req_configuration",
            Self::CONFIGURATION => "configuration",
            Self::RESTORE_FACTORY_DEF => "restore_factory_def",
            Self::RESTORE_FACTORY_DEF_ACK => "restore_factory_def_ack",
            Self::GO_TO_MEASUREMENT => "go_to_measurement",
            Self::GO_TO_MEASUREMENT_ACK => "go_to_measurement_ack",
            Self::REQ_FW_REV => "req_fw_rev",
            Self::FIRMWARE_REV => "firmware_rev",
            Self::BAUDRATE => "baudrate",
            Self::BAUDRATE_ACK => "baudrate_ack",
            Self::REQ_PRODUCT_CODE => "req_product_code",
            Self::PRODUCT_CODE => "product_code",
            Self::REQ_HARDWARE_VERSION => "req_hardware_version",
            Self::HARDWARE_VERSION => "hardware_version",
            Self::GO_TO_CONFIG => "go_to_config",
            Self::GO_TO_CONFIG_ACK => "go_to_config_ack",
            Self::MT_DATA2 => "mtdata2",
            Self::WAKE_UP => "wake_up",
            Self::WAKE_UP_ACK => "wake_up_ack",
            Self::RESET => "reset",
            Self::RESET_ACK => "reset_ack",
            Self::ERROR => "error",
            Self::WARNING => "warning",
            Self::OPTION_FLAGS => "option_flags",
            Self::OPTION_FLAGS_ACK => "option_flags_ack",
            Self::FILTER_PROFILE => "filter_profile",
            Self::FILTER_PROFILE_ACK => "filter_profile_ack",
            Self::RESET_ORIENTATION => "reset_orientation",
            Self::RESET_ORIENTATION_ACK => "reset_orientation_ack",
            Self::OUTPUT_CONFIGURATION => "output_configuration",
            Self::OUTPUT_CONFIGURATION_ACK => "output_configuration_ack",
            Self::SET_ERROR_MODE => "set_error_mode",
            Self::SET_ERROR_MODE_ACK => "set_error_mode_ack",
            _ => return None,
        })
    }

    /// The id of the reply to this request (MID + 1).
    pub fn ack(self) -> Self {
        Self(self.0.wrapping_add(1))
    }
}

impl From<u8> for MessageId {
    fn from(mid: u8) -> Self {
        Self(mid)
    }
}

impl From<MessageId> for u8 {
    fn from(mid: MessageId) -> Self {
        mid.0
    }
}
