//! The linear-actuator board: a Dynamixel 2.0 device on the servo bus with 8 length channels.
//!
//! The layout is specified (for the board's firmware) in `firmware-protocol/README.md`; this module
//! is its machine-readable form. Channel-indexed items are arrays in [`Channel`] order; the state block
//! 128–174 is contiguous so one Sync/Bulk Read of [`STATE_BLOCK_ADDRESS`]/[`STATE_BLOCK_LEN`] fetches
//! every channel's state.

use super::{field, Access::*, Area::*, Field, Unit::*};

/// Model number the board reports to Ping (bytes `44 59`, "DY").
pub const MODEL_NUMBER: u16 = 0x5944;
/// Addresses below this are EEPROM, locked while any channel is enabled.
pub const EEPROM_END: u16 = 64;
/// Factory ID of the board (servos use 0–11).
pub const DEFAULT_ID: u8 = 20;

/// One linear actuator, in the order of every channel array.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Channel {
    /// Front-left femur.
    FlFemur = 0,
    /// Front-left tibia.
    FlTibia = 1,
    /// Front-right femur.
    FrFemur = 2,
    /// Front-right tibia.
    FrTibia = 3,
    /// Back-right femur.
    BrFemur = 4,
    /// Back-right tibia.
    BrTibia = 5,
    /// Back-left femur.
    BlFemur = 6,
    /// Back-left tibia.
    BlTibia = 7,
}

/// Number of channels.
pub const CHANNELS: usize = 8;

/// Stroke of a femur actuator (even channels), mm: the factory Max Length Limit.
pub const FEMUR_STROKE_MM: f64 = 50.0;
/// Stroke of a tibia actuator (odd channels), mm: the factory Max Length Limit.
pub const TIBIA_STROKE_MM: f64 = 95.0;

/// Which segment of a leg a channel lengthens.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Segment {
    /// The upper leg (even channels).
    Femur,
    /// The lower leg (odd channels).
    Tibia,
}

impl Channel {
    /// All channels in array order.
    pub const ALL: [Channel; CHANNELS] = [
        Self::FlFemur,
        Self::FlTibia,
        Self::FrFemur,
        Self::FrTibia,
        Self::BrFemur,
        Self::BrTibia,
        Self::BlFemur,
        Self::BlTibia,
    ];

    /// Index 0–7.
    #[must_use]
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The segment this channel lengthens: even channels are femurs, odd ones tibias.
    #[must_use]
    pub const fn segment(self) -> Segment {
        if (self as u8).is_multiple_of(2) {
            Segment::Femur
        } else {
            Segment::Tibia
        }
    }

    /// The channel at `index` 0–7.
    #[must_use]
    pub const fn from_index(index: usize) -> Option<Self> {
        if index < CHANNELS {
            Some(Self::ALL[index])
        } else {
            None
        }
    }

    /// The actuator's full stroke, mm ([`FEMUR_STROKE_MM`] or [`TIBIA_STROKE_MM`]).
    #[must_use]
    pub const fn stroke_mm(self) -> f64 {
        match self.segment() {
            Segment::Femur => FEMUR_STROKE_MM,
            Segment::Tibia => TIBIA_STROKE_MM,
        }
    }

    /// Short name: `fl_femur`, `fl_tibia`, … `bl_tibia` (calibration files, logs).
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::FlFemur => "fl_femur",
            Self::FlTibia => "fl_tibia",
            Self::FrFemur => "fr_femur",
            Self::FrTibia => "fr_tibia",
            Self::BrFemur => "br_femur",
            Self::BrTibia => "br_tibia",
            Self::BlFemur => "bl_femur",
            Self::BlTibia => "bl_tibia",
        }
    }

    /// Bit of this channel in Homing Command and Homed.
    #[must_use]
    pub const fn bit(self) -> u8 {
        1 << self as u8
    }

    /// Address of this channel's element of an array starting at `base` with `size`-byte elements.
    #[must_use]
    pub const fn address(self, base: u16, size: u8) -> u16 {
        base + self as u16 * size as u16
    }
}

/// First address of Min Length Limit[8] (i16, 0.01 mm).
pub const MIN_LENGTH_LIMIT: u16 = 16;
/// First address of Max Length Limit[8] (i16, 0.01 mm).
pub const MAX_LENGTH_LIMIT: u16 = 32;
/// First address of PWM Limit[8] (u16, 0.1 %).
pub const PWM_LIMIT: u16 = 48;
/// First address of Channel Enable[8] (u8, 0/1).
pub const CHANNEL_ENABLE: u16 = 64;
/// Address of Status Return Level.
pub const STATUS_RETURN_LEVEL: u16 = 73;
/// Address of Homing Command (bit set of channels; write starts homing, read = still homing).
pub const HOMING_COMMAND: u16 = 75;
/// Address of Bus Watchdog (20 ms units).
pub const BUS_WATCHDOG: u16 = 76;
/// First address of Goal Length[8] (i16, 0.01 mm).
pub const GOAL_LENGTH: u16 = 80;
/// First address of Present Length[8] (i16, 0.01 mm).
pub const PRESENT_LENGTH: u16 = 130;
/// First address of Present PWM[8] (i16, 0.1 %, sign = direction, + extends).
pub const PRESENT_PWM: u16 = 146;
/// First address of Channel State[8] (u8, [`ChannelState`]).
pub const CHANNEL_STATE: u16 = 162;
/// Address of Homed (bit set of channels homed since power-up).
pub const HOMED: u16 = 170;
/// Address of Hardware Error Status ([`HardwareError`] bits).
pub const HARDWARE_ERROR_STATUS: u16 = 171;
/// First address of the state block.
pub const STATE_BLOCK_ADDRESS: u16 = 128;
/// Length of the state block (128–174).
pub const STATE_BLOCK_LEN: u16 = 47;

/// Number of items in [`TABLE`].
pub const TABLE_LEN: usize = 84;

/// Every item, in address order.
pub const TABLE: [Field; TABLE_LEN] = [
    field(
        "Model Number",
        0,
        2,
        R,
        Eeprom,
        0,
        65535,
        Some(MODEL_NUMBER as i64),
        Raw,
    ),
    field(
        "Model Information",
        2,
        4,
        R,
        Eeprom,
        0,
        4294967295,
        None,
        Raw,
    ),
    field("Firmware Version", 6, 1, R, Eeprom, 0, 255, None, Raw),
    field("ID", 7, 1, RW, Eeprom, 0, 252, Some(20), Raw),
    field("Baud Rate", 8, 1, RW, Eeprom, 0, 7, Some(3), Raw),
    field(
        "Return Delay Time",
        9,
        1,
        RW,
        Eeprom,
        0,
        254,
        Some(0),
        Microsecond2,
    ),
    field(
        "Position Dead Band",
        10,
        1,
        RW,
        Eeprom,
        1,
        200,
        Some(25),
        HundredthMm,
    ),
    field(
        "Stuck Motion Threshold",
        11,
        1,
        RW,
        Eeprom,
        1,
        255,
        Some(10),
        HundredthMm,
    ),
    field(
        "Stuck Time",
        12,
        2,
        RW,
        Eeprom,
        100,
        10000,
        Some(2000),
        Millisecond,
    ),
    field(
        "Homing PWM",
        14,
        2,
        RW,
        Eeprom,
        100,
        1000,
        Some(500),
        Permille,
    ),
    field(
        "Min Length Limit FL femur",
        16,
        2,
        RW,
        Eeprom,
        0,
        9500,
        Some(0),
        HundredthMm,
    ),
    field(
        "Min Length Limit FL tibia",
        18,
        2,
        RW,
        Eeprom,
        0,
        9500,
        Some(0),
        HundredthMm,
    ),
    field(
        "Min Length Limit FR femur",
        20,
        2,
        RW,
        Eeprom,
        0,
        9500,
        Some(0),
        HundredthMm,
    ),
    field(
        "Min Length Limit FR tibia",
        22,
        2,
        RW,
        Eeprom,
        0,
        9500,
        Some(0),
        HundredthMm,
    ),
    field(
        "Min Length Limit BR femur",
        24,
        2,
        RW,
        Eeprom,
        0,
        9500,
        Some(0),
        HundredthMm,
    ),
    field(
        "Min Length Limit BR tibia",
        26,
        2,
        RW,
        Eeprom,
        0,
        9500,
        Some(0),
        HundredthMm,
    ),
    field(
        "Min Length Limit BL femur",
        28,
        2,
        RW,
        Eeprom,
        0,
        9500,
        Some(0),
        HundredthMm,
    ),
    field(
        "Min Length Limit BL tibia",
        30,
        2,
        RW,
        Eeprom,
        0,
        9500,
        Some(0),
        HundredthMm,
    ),
    field(
        "Max Length Limit FL femur",
        32,
        2,
        RW,
        Eeprom,
        0,
        9500,
        Some(5000),
        HundredthMm,
    ),
    field(
        "Max Length Limit FL tibia",
        34,
        2,
        RW,
        Eeprom,
        0,
        9500,
        Some(9500),
        HundredthMm,
    ),
    field(
        "Max Length Limit FR femur",
        36,
        2,
        RW,
        Eeprom,
        0,
        9500,
        Some(5000),
        HundredthMm,
    ),
    field(
        "Max Length Limit FR tibia",
        38,
        2,
        RW,
        Eeprom,
        0,
        9500,
        Some(9500),
        HundredthMm,
    ),
    field(
        "Max Length Limit BR femur",
        40,
        2,
        RW,
        Eeprom,
        0,
        9500,
        Some(5000),
        HundredthMm,
    ),
    field(
        "Max Length Limit BR tibia",
        42,
        2,
        RW,
        Eeprom,
        0,
        9500,
        Some(9500),
        HundredthMm,
    ),
    field(
        "Max Length Limit BL femur",
        44,
        2,
        RW,
        Eeprom,
        0,
        9500,
        Some(5000),
        HundredthMm,
    ),
    field(
        "Max Length Limit BL tibia",
        46,
        2,
        RW,
        Eeprom,
        0,
        9500,
        Some(9500),
        HundredthMm,
    ),
    field(
        "PWM Limit FL femur",
        48,
        2,
        RW,
        Eeprom,
        0,
        1000,
        Some(1000),
        Permille,
    ),
    field(
        "PWM Limit FL tibia",
        50,
        2,
        RW,
        Eeprom,
        0,
        1000,
        Some(1000),
        Permille,
    ),
    field(
        "PWM Limit FR femur",
        52,
        2,
        RW,
        Eeprom,
        0,
        1000,
        Some(1000),
        Permille,
    ),
    field(
        "PWM Limit FR tibia",
        54,
        2,
        RW,
        Eeprom,
        0,
        1000,
        Some(1000),
        Permille,
    ),
    field(
        "PWM Limit BR femur",
        56,
        2,
        RW,
        Eeprom,
        0,
        1000,
        Some(1000),
        Permille,
    ),
    field(
        "PWM Limit BR tibia",
        58,
        2,
        RW,
        Eeprom,
        0,
        1000,
        Some(1000),
        Permille,
    ),
    field(
        "PWM Limit BL femur",
        60,
        2,
        RW,
        Eeprom,
        0,
        1000,
        Some(1000),
        Permille,
    ),
    field(
        "PWM Limit BL tibia",
        62,
        2,
        RW,
        Eeprom,
        0,
        1000,
        Some(1000),
        Permille,
    ),
    field(
        "Channel Enable FL femur",
        64,
        1,
        RW,
        Ram,
        0,
        1,
        Some(0),
        Raw,
    ),
    field(
        "Channel Enable FL tibia",
        65,
        1,
        RW,
        Ram,
        0,
        1,
        Some(0),
        Raw,
    ),
    field(
        "Channel Enable FR femur",
        66,
        1,
        RW,
        Ram,
        0,
        1,
        Some(0),
        Raw,
    ),
    field(
        "Channel Enable FR tibia",
        67,
        1,
        RW,
        Ram,
        0,
        1,
        Some(0),
        Raw,
    ),
    field(
        "Channel Enable BR femur",
        68,
        1,
        RW,
        Ram,
        0,
        1,
        Some(0),
        Raw,
    ),
    field(
        "Channel Enable BR tibia",
        69,
        1,
        RW,
        Ram,
        0,
        1,
        Some(0),
        Raw,
    ),
    field(
        "Channel Enable BL femur",
        70,
        1,
        RW,
        Ram,
        0,
        1,
        Some(0),
        Raw,
    ),
    field(
        "Channel Enable BL tibia",
        71,
        1,
        RW,
        Ram,
        0,
        1,
        Some(0),
        Raw,
    ),
    field("LED", 72, 1, RW, Ram, 0, 1, Some(0), Raw),
    field("Status Return Level", 73, 1, RW, Ram, 0, 2, Some(2), Raw),
    field("Registered Instruction", 74, 1, R, Ram, 0, 1, Some(0), Raw),
    field("Homing Command", 75, 1, RW, Ram, 0, 255, Some(0), Raw),
    field(
        "Bus Watchdog",
        76,
        1,
        RW,
        Ram,
        0,
        127,
        Some(0),
        Millisecond20,
    ),
    field(
        "Goal Length FL femur",
        80,
        2,
        RW,
        Ram,
        0,
        9500,
        None,
        HundredthMm,
    ),
    field(
        "Goal Length FL tibia",
        82,
        2,
        RW,
        Ram,
        0,
        9500,
        None,
        HundredthMm,
    ),
    field(
        "Goal Length FR femur",
        84,
        2,
        RW,
        Ram,
        0,
        9500,
        None,
        HundredthMm,
    ),
    field(
        "Goal Length FR tibia",
        86,
        2,
        RW,
        Ram,
        0,
        9500,
        None,
        HundredthMm,
    ),
    field(
        "Goal Length BR femur",
        88,
        2,
        RW,
        Ram,
        0,
        9500,
        None,
        HundredthMm,
    ),
    field(
        "Goal Length BR tibia",
        90,
        2,
        RW,
        Ram,
        0,
        9500,
        None,
        HundredthMm,
    ),
    field(
        "Goal Length BL femur",
        92,
        2,
        RW,
        Ram,
        0,
        9500,
        None,
        HundredthMm,
    ),
    field(
        "Goal Length BL tibia",
        94,
        2,
        RW,
        Ram,
        0,
        9500,
        None,
        HundredthMm,
    ),
    field("Realtime Tick", 128, 2, R, Ram, 0, 65535, None, Millisecond),
    field(
        "Present Length FL femur",
        130,
        2,
        R,
        Ram,
        -32768,
        32767,
        None,
        HundredthMm,
    ),
    field(
        "Present Length FL tibia",
        132,
        2,
        R,
        Ram,
        -32768,
        32767,
        None,
        HundredthMm,
    ),
    field(
        "Present Length FR femur",
        134,
        2,
        R,
        Ram,
        -32768,
        32767,
        None,
        HundredthMm,
    ),
    field(
        "Present Length FR tibia",
        136,
        2,
        R,
        Ram,
        -32768,
        32767,
        None,
        HundredthMm,
    ),
    field(
        "Present Length BR femur",
        138,
        2,
        R,
        Ram,
        -32768,
        32767,
        None,
        HundredthMm,
    ),
    field(
        "Present Length BR tibia",
        140,
        2,
        R,
        Ram,
        -32768,
        32767,
        None,
        HundredthMm,
    ),
    field(
        "Present Length BL femur",
        142,
        2,
        R,
        Ram,
        -32768,
        32767,
        None,
        HundredthMm,
    ),
    field(
        "Present Length BL tibia",
        144,
        2,
        R,
        Ram,
        -32768,
        32767,
        None,
        HundredthMm,
    ),
    field(
        "Present PWM FL femur",
        146,
        2,
        R,
        Ram,
        -1000,
        1000,
        None,
        Permille,
    ),
    field(
        "Present PWM FL tibia",
        148,
        2,
        R,
        Ram,
        -1000,
        1000,
        None,
        Permille,
    ),
    field(
        "Present PWM FR femur",
        150,
        2,
        R,
        Ram,
        -1000,
        1000,
        None,
        Permille,
    ),
    field(
        "Present PWM FR tibia",
        152,
        2,
        R,
        Ram,
        -1000,
        1000,
        None,
        Permille,
    ),
    field(
        "Present PWM BR femur",
        154,
        2,
        R,
        Ram,
        -1000,
        1000,
        None,
        Permille,
    ),
    field(
        "Present PWM BR tibia",
        156,
        2,
        R,
        Ram,
        -1000,
        1000,
        None,
        Permille,
    ),
    field(
        "Present PWM BL femur",
        158,
        2,
        R,
        Ram,
        -1000,
        1000,
        None,
        Permille,
    ),
    field(
        "Present PWM BL tibia",
        160,
        2,
        R,
        Ram,
        -1000,
        1000,
        None,
        Permille,
    ),
    field("Channel State FL femur", 162, 1, R, Ram, 0, 4, Some(0), Raw),
    field("Channel State FL tibia", 163, 1, R, Ram, 0, 4, Some(0), Raw),
    field("Channel State FR femur", 164, 1, R, Ram, 0, 4, Some(0), Raw),
    field("Channel State FR tibia", 165, 1, R, Ram, 0, 4, Some(0), Raw),
    field("Channel State BR femur", 166, 1, R, Ram, 0, 4, Some(0), Raw),
    field("Channel State BR tibia", 167, 1, R, Ram, 0, 4, Some(0), Raw),
    field("Channel State BL femur", 168, 1, R, Ram, 0, 4, Some(0), Raw),
    field("Channel State BL tibia", 169, 1, R, Ram, 0, 4, Some(0), Raw),
    field("Homed", 170, 1, R, Ram, 0, 255, Some(0), Raw),
    field(
        "Hardware Error Status",
        171,
        1,
        R,
        Ram,
        0,
        255,
        Some(0),
        Raw,
    ),
    field(
        "Present Input Voltage",
        172,
        2,
        R,
        Ram,
        0,
        65535,
        None,
        Decivolt,
    ),
    field("Present Temperature", 174, 1, R, Ram, 0, 255, None, Celsius),
];

/// A channel's state (Channel State item).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum ChannelState {
    /// Enabled or not, within the dead band of its goal (or disabled): not driving.
    Idle = 0,
    /// Driving towards its goal.
    Moving = 1,
    /// Running its homing sequence.
    Homing = 2,
    /// Stuck rule fired; motor off until the next command to this channel.
    Stuck = 3,
    /// Hardware fault on this channel; motor off until Reboot.
    Error = 4,
}

impl ChannelState {
    /// The state for a raw value.
    #[must_use]
    pub const fn from_raw(raw: u8) -> Option<Self> {
        match raw {
            0 => Some(Self::Idle),
            1 => Some(Self::Moving),
            2 => Some(Self::Homing),
            3 => Some(Self::Stuck),
            4 => Some(Self::Error),
            _ => None,
        }
    }

    /// A snake_case name.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Idle => "idle",
            Self::Moving => "moving",
            Self::Homing => "homing",
            Self::Stuck => "stuck",
            Self::Error => "error",
        }
    }
}

/// Bits of the board's Hardware Error Status; any bit set raises the alert bit in every status.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HardwareError;

impl HardwareError {
    /// Input voltage outside 9.0–16.0 V.
    pub const INPUT_VOLTAGE: u8 = 1 << 0;
    /// At least one channel is Stuck (clears with the stuck channels).
    pub const STUCK: u8 = 1 << 1;
    /// Board temperature above 80 °C.
    pub const OVERHEATING: u8 = 1 << 2;
    /// An encoder gave no counts while its motor was driven (channel in Error).
    pub const ENCODER: u8 = 1 << 3;
    /// A motor driver reported a fault (over-current, short) (channel in Error).
    pub const MOTOR_DRIVER: u8 = 1 << 4;
    /// Homing did not reach the limit switch within travel + 10 mm (channel in Error).
    pub const LIMIT_SWITCH: u8 = 1 << 5;
}

/// The state block decoded: everything the control loop needs from the board each tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BoardState {
    /// Board time, ms (wraps).
    pub realtime_tick_ms: u16,
    /// Present length per channel, 0.01 mm.
    pub present_length: [i16; CHANNELS],
    /// Present PWM per channel, 0.1 % (+ extends).
    pub present_pwm: [i16; CHANNELS],
    /// State per channel; `None` for an undefined raw value.
    pub state: [Option<ChannelState>; CHANNELS],
    /// Bit set of homed channels.
    pub homed: u8,
    /// [`HardwareError`] bits.
    pub hardware_error: u8,
    /// Input voltage, 0.1 V.
    pub input_voltage: u16,
    /// Board temperature, °C.
    pub temperature_c: u8,
}

impl BoardState {
    /// Decodes the bytes of a read of [`STATE_BLOCK_ADDRESS`] × [`STATE_BLOCK_LEN`].
    #[must_use]
    pub fn decode(block: &[u8]) -> Option<Self> {
        if block.len() != usize::from(STATE_BLOCK_LEN) {
            return None;
        }
        let at = |addr: u16| usize::from(addr - STATE_BLOCK_ADDRESS);
        let i16_at = |addr: u16| i16::from_le_bytes([block[at(addr)], block[at(addr) + 1]]);
        let u16_at = |addr: u16| u16::from_le_bytes([block[at(addr)], block[at(addr) + 1]]);
        Some(Self {
            realtime_tick_ms: u16_at(STATE_BLOCK_ADDRESS),
            present_length: Channel::ALL.map(|c| i16_at(c.address(PRESENT_LENGTH, 2))),
            present_pwm: Channel::ALL.map(|c| i16_at(c.address(PRESENT_PWM, 2))),
            state: Channel::ALL
                .map(|c| ChannelState::from_raw(block[at(c.address(CHANNEL_STATE, 1))])),
            homed: block[at(HOMED)],
            hardware_error: block[at(HARDWARE_ERROR_STATUS)],
            input_voltage: u16_at(172),
            temperature_c: block[at(174)],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_is_sorted_disjoint_with_eeprom_below_64() {
        for pair in TABLE.windows(2) {
            assert!(
                pair[0].end() <= pair[1].address,
                "{} overlaps {}",
                pair[0].name,
                pair[1].name
            );
        }
        for f in &TABLE {
            assert_eq!(
                f.area == super::super::Area::Eeprom,
                f.address < EEPROM_END,
                "{}",
                f.name
            );
            if let Some(d) = f.default {
                assert!(f.in_range(d), "{}", f.name);
            }
        }
    }

    #[test]
    fn state_block_is_contiguous_and_covers_every_channel() {
        let block: contiguity::Span = TABLE
            .iter()
            .filter(|f| f.address >= STATE_BLOCK_ADDRESS)
            .fold(contiguity::Span::default(), |acc, f| acc.with(f));
        assert_eq!(block.first, STATE_BLOCK_ADDRESS);
        assert_eq!(block.end, STATE_BLOCK_ADDRESS + STATE_BLOCK_LEN);
        assert_eq!(block.bytes, STATE_BLOCK_LEN);
        for c in Channel::ALL {
            for (base, size) in [(PRESENT_LENGTH, 2), (PRESENT_PWM, 2), (CHANNEL_STATE, 1)] {
                let a = c.address(base, size);
                assert!(a >= STATE_BLOCK_ADDRESS && a + u16::from(size) <= block.end);
            }
        }
    }

    /// Tiny fold state to check contiguity without alloc.
    mod contiguity {
        use super::super::super::Field;
        #[derive(Default)]
        pub struct Span {
            pub first: u16,
            pub end: u16,
            pub bytes: u16,
        }
        impl Span {
            pub fn with(self, f: &Field) -> Self {
                if self.bytes == 0 {
                    return Self {
                        first: f.address,
                        end: f.end(),
                        bytes: u16::from(f.size),
                    };
                }
                assert_eq!(f.address, self.end, "gap before {}", f.name);
                Self {
                    end: f.end(),
                    bytes: self.bytes + u16::from(f.size),
                    ..self
                }
            }
        }
    }

    #[test]
    fn decodes_a_state_block() {
        let mut block = [0u8; STATE_BLOCK_LEN as usize];
        block[0..2].copy_from_slice(&1234u16.to_le_bytes());
        block[2..4].copy_from_slice(&2500i16.to_le_bytes()); // FL femur 25.00 mm
        block[(PRESENT_LENGTH - 128 + 14) as usize..][..2].copy_from_slice(&(-5i16).to_le_bytes());
        block[(PRESENT_PWM - 128 + 2) as usize..][..2].copy_from_slice(&(-1000i16).to_le_bytes());
        block[(CHANNEL_STATE - 128 + 3) as usize] = 3;
        block[(CHANNEL_STATE - 128 + 4) as usize] = 9;
        block[(HOMED - 128) as usize] = 0xFF;
        block[(HARDWARE_ERROR_STATUS - 128) as usize] = HardwareError::STUCK;
        block[44..46].copy_from_slice(&121u16.to_le_bytes());
        block[46] = 41;
        let s = BoardState::decode(&block).unwrap();
        assert_eq!(s.realtime_tick_ms, 1234);
        assert_eq!(s.present_length[0], 2500);
        assert_eq!(s.present_length[Channel::BlTibia.index()], -5);
        assert_eq!(s.present_pwm[Channel::FlTibia.index()], -1000);
        assert_eq!(s.state[Channel::FrTibia.index()], Some(ChannelState::Stuck));
        assert_eq!(s.state[Channel::BrFemur.index()], None);
        assert_eq!(s.state[0], Some(ChannelState::Idle));
        assert_eq!(
            (s.homed, s.hardware_error, s.input_voltage, s.temperature_c),
            (0xFF, 2, 121, 41)
        );
        assert_eq!(BoardState::decode(&block[1..]), None);
    }

    #[test]
    fn goal_length_defaults_and_limits_match_the_robot() {
        let max = |c: Channel| {
            super::super::field_at(&TABLE, c.address(MAX_LENGTH_LIMIT, 2)).and_then(|f| f.default)
        };
        assert_eq!(max(Channel::FlFemur), Some(5000));
        assert_eq!(max(Channel::BlTibia), Some(9500));
        assert_eq!(Channel::BlTibia.address(GOAL_LENGTH, 2), 94);
        assert_eq!(Channel::FrTibia.bit(), 0b1000);
        // The stroke facts are the factory Max Length Limits, for every channel.
        for c in Channel::ALL {
            assert_eq!(max(c), Some((c.stroke_mm() * 100.0) as i64), "{}", c.name());
            let femur = c.name().ends_with("femur");
            assert_eq!(c.segment() == Segment::Femur, femur, "{}", c.name());
            assert_eq!(Channel::from_index(c.index()), Some(c));
        }
        assert_eq!(Channel::from_index(CHANNELS), None);
    }
}
