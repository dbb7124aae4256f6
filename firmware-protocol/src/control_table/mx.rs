//! MX-64(2.0) and MX-106(2.0) control tables (Protocol 2.0 firmware).
//!
//! The two models share the layout; Model Number and the defaults of Current Limit and Velocity Limit
//! differ, so those three have one constant per model and [`MX64_TABLE`] / [`MX106_TABLE`] list each
//! model's items in address order.

use super::{field, Access::*, Area::*, Field, Unit::*};

/// Model number of the MX-64(2.0).
pub const MX64_MODEL_NUMBER: u16 = 311;
/// Model number of the MX-106(2.0).
pub const MX106_MODEL_NUMBER: u16 = 321;
/// Addresses below this are EEPROM, locked while Torque Enable is 1.
pub const EEPROM_END: u16 = 64;

const U8: i64 = u8::MAX as i64;
const U16: i64 = u16::MAX as i64;
const U32: i64 = u32::MAX as i64;

/// Model Number (MX-64: 311).
pub const MODEL_NUMBER_MX64: Field = field("Model Number", 0, 2, R, Eeprom, 0, U16, Some(311), Raw);
/// Model Number (MX-106: 321).
pub const MODEL_NUMBER_MX106: Field =
    field("Model Number", 0, 2, R, Eeprom, 0, U16, Some(321), Raw);
/// Model Information.
pub const MODEL_INFORMATION: Field = field("Model Information", 2, 4, R, Eeprom, 0, U32, None, Raw);
/// Firmware Version.
pub const FIRMWARE_VERSION: Field = field("Firmware Version", 6, 1, R, Eeprom, 0, U8, None, Raw);
/// ID (0–252).
pub const ID: Field = field("ID", 7, 1, RW, Eeprom, 0, 252, Some(1), Raw);
/// Baud Rate code: 0=9600 1=57600 2=115200 3=1M 4=2M 5=3M 6=4M 7=4.5M.
pub const BAUD_RATE: Field = field("Baud Rate", 8, 1, RW, Eeprom, 0, 7, Some(1), Raw);
/// Return Delay Time, 2 µs units.
pub const RETURN_DELAY_TIME: Field = field(
    "Return Delay Time",
    9,
    1,
    RW,
    Eeprom,
    0,
    254,
    Some(250),
    Microsecond2,
);
/// Drive Mode: bit0 reverse, bit2 time-based profile.
pub const DRIVE_MODE: Field = field("Drive Mode", 10, 1, RW, Eeprom, 0, 5, Some(0), Raw);
/// Operating Mode: 0 current, 1 velocity, 3 position, 4 extended position, 5 current-based position, 16 PWM.
pub const OPERATING_MODE: Field = field("Operating Mode", 11, 1, RW, Eeprom, 0, 16, Some(3), Raw);
/// Secondary (shadow) ID; 253–255 disable it.
pub const SECONDARY_ID: Field = field("Secondary ID", 12, 1, RW, Eeprom, 0, U8, Some(255), Raw);
/// Protocol Type (2).
pub const PROTOCOL_TYPE: Field = field("Protocol Type", 13, 1, RW, Eeprom, 1, 2, Some(2), Raw);
/// Homing Offset, ticks.
pub const HOMING_OFFSET: Field = field(
    "Homing Offset",
    20,
    4,
    RW,
    Eeprom,
    -1_044_479,
    1_044_479,
    Some(0),
    Ticks,
);
/// Moving Threshold, 0.229 rpm.
pub const MOVING_THRESHOLD: Field = field(
    "Moving Threshold",
    24,
    4,
    RW,
    Eeprom,
    0,
    1023,
    Some(10),
    Rpm0229,
);
/// Temperature Limit, °C.
pub const TEMPERATURE_LIMIT: Field = field(
    "Temperature Limit",
    31,
    1,
    RW,
    Eeprom,
    0,
    100,
    Some(80),
    Celsius,
);
/// Max Voltage Limit, 0.1 V.
pub const MAX_VOLTAGE_LIMIT: Field = field(
    "Max Voltage Limit",
    32,
    2,
    RW,
    Eeprom,
    95,
    160,
    Some(160),
    Decivolt,
);
/// Min Voltage Limit, 0.1 V.
pub const MIN_VOLTAGE_LIMIT: Field = field(
    "Min Voltage Limit",
    34,
    2,
    RW,
    Eeprom,
    95,
    160,
    Some(95),
    Decivolt,
);
/// PWM Limit, 0.113 %.
pub const PWM_LIMIT: Field = field("PWM Limit", 36, 2, RW, Eeprom, 0, 885, Some(885), Pwm0113);
/// Current Limit (MX-64), 3.36 mA.
pub const CURRENT_LIMIT_MX64: Field = field(
    "Current Limit",
    38,
    2,
    RW,
    Eeprom,
    0,
    1941,
    Some(1941),
    Milliamp336,
);
/// Current Limit (MX-106), 3.36 mA.
pub const CURRENT_LIMIT_MX106: Field = field(
    "Current Limit",
    38,
    2,
    RW,
    Eeprom,
    0,
    2047,
    Some(2047),
    Milliamp336,
);
/// Acceleration Limit, 214.577 rev/min².
pub const ACCELERATION_LIMIT: Field = field(
    "Acceleration Limit",
    40,
    4,
    RW,
    Eeprom,
    0,
    32767,
    Some(32767),
    RevPerMin2,
);
/// Velocity Limit (MX-64), 0.229 rpm.
pub const VELOCITY_LIMIT_MX64: Field = field(
    "Velocity Limit",
    44,
    4,
    RW,
    Eeprom,
    0,
    1023,
    Some(435),
    Rpm0229,
);
/// Velocity Limit (MX-106), 0.229 rpm.
pub const VELOCITY_LIMIT_MX106: Field = field(
    "Velocity Limit",
    44,
    4,
    RW,
    Eeprom,
    0,
    1023,
    Some(360),
    Rpm0229,
);
/// Max Position Limit, ticks.
pub const MAX_POSITION_LIMIT: Field = field(
    "Max Position Limit",
    48,
    4,
    RW,
    Eeprom,
    0,
    4095,
    Some(4095),
    Ticks,
);
/// Min Position Limit, ticks.
pub const MIN_POSITION_LIMIT: Field = field(
    "Min Position Limit",
    52,
    4,
    RW,
    Eeprom,
    0,
    4095,
    Some(0),
    Ticks,
);
/// Shutdown: which Hardware Error Status bits turn torque off.
pub const SHUTDOWN: Field = field("Shutdown", 63, 1, RW, Eeprom, 0, U8, Some(52), Raw);
/// Torque Enable; 1 locks the EEPROM area.
pub const TORQUE_ENABLE: Field = field("Torque Enable", 64, 1, RW, Ram, 0, 1, Some(0), Raw);
/// LED.
pub const LED: Field = field("LED", 65, 1, RW, Ram, 0, 1, Some(0), Raw);
/// Status Return Level: 0 ping only, 1 ping + read, 2 all.
pub const STATUS_RETURN_LEVEL: Field =
    field("Status Return Level", 68, 1, RW, Ram, 0, 2, Some(2), Raw);
/// Registered Instruction (1 while a Reg Write waits for Action).
pub const REGISTERED_INSTRUCTION: Field =
    field("Registered Instruction", 69, 1, R, Ram, 0, 1, Some(0), Raw);
/// Hardware Error Status: bit0 input voltage, bit2 overheating, bit3 motor encoder, bit4 electrical
/// shock, bit5 overload.
pub const HARDWARE_ERROR_STATUS: Field =
    field("Hardware Error Status", 70, 1, R, Ram, 0, U8, Some(0), Raw);
/// Velocity I Gain.
pub const VELOCITY_I_GAIN: Field =
    field("Velocity I Gain", 76, 2, RW, Ram, 0, 16383, Some(1920), Raw);
/// Velocity P Gain.
pub const VELOCITY_P_GAIN: Field =
    field("Velocity P Gain", 78, 2, RW, Ram, 0, 16383, Some(100), Raw);
/// Position D Gain (KpD = raw / 16).
pub const POSITION_D_GAIN: Field = field("Position D Gain", 80, 2, RW, Ram, 0, 16383, Some(0), Raw);
/// Position I Gain (KpI = raw / 65536).
pub const POSITION_I_GAIN: Field = field("Position I Gain", 82, 2, RW, Ram, 0, 16383, Some(0), Raw);
/// Position P Gain (KpP = raw / 128).
pub const POSITION_P_GAIN: Field =
    field("Position P Gain", 84, 2, RW, Ram, 0, 16383, Some(850), Raw);
/// Feedforward 2nd Gain.
pub const FEEDFORWARD_2ND_GAIN: Field = field(
    "Feedforward 2nd Gain",
    88,
    2,
    RW,
    Ram,
    0,
    16383,
    Some(0),
    Raw,
);
/// Feedforward 1st Gain.
pub const FEEDFORWARD_1ST_GAIN: Field = field(
    "Feedforward 1st Gain",
    90,
    2,
    RW,
    Ram,
    0,
    16383,
    Some(0),
    Raw,
);
/// Bus Watchdog, 20 ms units; stops the motor when the host goes silent.
pub const BUS_WATCHDOG: Field = field(
    "Bus Watchdog",
    98,
    1,
    RW,
    Ram,
    0,
    127,
    Some(0),
    Millisecond20,
);
/// Goal PWM, 0.113 %.
pub const GOAL_PWM: Field = field("Goal PWM", 100, 2, RW, Ram, -885, 885, None, Pwm0113);
/// Goal Current, 3.36 mA (range bounded by Current Limit).
pub const GOAL_CURRENT: Field = field(
    "Goal Current",
    102,
    2,
    RW,
    Ram,
    -2047,
    2047,
    None,
    Milliamp336,
);
/// Goal Velocity, 0.229 rpm (range bounded by Velocity Limit).
pub const GOAL_VELOCITY: Field =
    field("Goal Velocity", 104, 4, RW, Ram, -1023, 1023, None, Rpm0229);
/// Profile Acceleration, 214.577 rev/min².
pub const PROFILE_ACCELERATION: Field = field(
    "Profile Acceleration",
    108,
    4,
    RW,
    Ram,
    0,
    32767,
    Some(0),
    RevPerMin2,
);
/// Profile Velocity, 0.229 rpm; 0 = unlimited.
pub const PROFILE_VELOCITY: Field = field(
    "Profile Velocity",
    112,
    4,
    RW,
    Ram,
    0,
    32767,
    Some(0),
    Rpm0229,
);
/// Goal Position, ticks (within the position limits in position mode).
pub const GOAL_POSITION: Field = field("Goal Position", 116, 4, RW, Ram, 0, 4095, None, Ticks);
/// Realtime Tick, ms, wraps at 32767.
pub const REALTIME_TICK: Field =
    field("Realtime Tick", 120, 2, R, Ram, 0, 32767, None, Millisecond);
/// Moving (1 while moving).
pub const MOVING: Field = field("Moving", 122, 1, R, Ram, 0, 1, Some(0), Raw);
/// Moving Status bits.
pub const MOVING_STATUS: Field = field("Moving Status", 123, 1, R, Ram, 0, U8, Some(0), Raw);
/// Present PWM, 0.113 %.
pub const PRESENT_PWM: Field = field("Present PWM", 124, 2, R, Ram, -885, 885, None, Pwm0113);
/// Present Current, 3.36 mA, signed.
pub const PRESENT_CURRENT: Field = field(
    "Present Current",
    126,
    2,
    R,
    Ram,
    -32768,
    32767,
    None,
    Milliamp336,
);
/// Present Velocity, 0.229 rpm, signed.
pub const PRESENT_VELOCITY: Field = field(
    "Present Velocity",
    128,
    4,
    R,
    Ram,
    -2_147_483_648,
    2_147_483_647,
    None,
    Rpm0229,
);
/// Present Position, ticks, signed (multi-turn modes leave 0–4095).
pub const PRESENT_POSITION: Field = field(
    "Present Position",
    132,
    4,
    R,
    Ram,
    -2_147_483_648,
    2_147_483_647,
    None,
    Ticks,
);
/// Velocity Trajectory, 0.229 rpm.
pub const VELOCITY_TRAJECTORY: Field = field(
    "Velocity Trajectory",
    136,
    4,
    R,
    Ram,
    -2_147_483_648,
    2_147_483_647,
    None,
    Rpm0229,
);
/// Position Trajectory, ticks.
pub const POSITION_TRAJECTORY: Field = field(
    "Position Trajectory",
    140,
    4,
    R,
    Ram,
    -2_147_483_648,
    2_147_483_647,
    None,
    Ticks,
);
/// Present Input Voltage, 0.1 V.
pub const PRESENT_INPUT_VOLTAGE: Field = field(
    "Present Input Voltage",
    144,
    2,
    R,
    Ram,
    0,
    U16,
    None,
    Decivolt,
);
/// Present Temperature, °C.
pub const PRESENT_TEMPERATURE: Field =
    field("Present Temperature", 146, 1, R, Ram, 0, U8, None, Celsius);
/// Indirect Address 1 (of 28, 2 bytes each, at 168 + 2·(n−1)).
pub const INDIRECT_ADDRESS_1: Field = field(
    "Indirect Address 1",
    168,
    2,
    RW,
    Ram,
    64,
    661,
    Some(224),
    Raw,
);
/// Indirect Data 1 (of 28, 1 byte each, at 224 + (n−1)).
pub const INDIRECT_DATA_1: Field = field("Indirect Data 1", 224, 1, RW, Ram, 0, U8, Some(0), Raw);

/// First address of the state block the control loop reads each tick (Present PWM … Present Temperature).
pub const STATE_BLOCK_ADDRESS: u16 = PRESENT_PWM.address;
/// Length of that block: 124–146 inclusive.
pub const STATE_BLOCK_LEN: u16 = PRESENT_TEMPERATURE.end() - PRESENT_PWM.address;

macro_rules! mx_table {
    ($model:expr, $current:expr, $velocity:expr) => {
        [
            $model,
            MODEL_INFORMATION,
            FIRMWARE_VERSION,
            ID,
            BAUD_RATE,
            RETURN_DELAY_TIME,
            DRIVE_MODE,
            OPERATING_MODE,
            SECONDARY_ID,
            PROTOCOL_TYPE,
            HOMING_OFFSET,
            MOVING_THRESHOLD,
            TEMPERATURE_LIMIT,
            MAX_VOLTAGE_LIMIT,
            MIN_VOLTAGE_LIMIT,
            PWM_LIMIT,
            $current,
            ACCELERATION_LIMIT,
            $velocity,
            MAX_POSITION_LIMIT,
            MIN_POSITION_LIMIT,
            SHUTDOWN,
            TORQUE_ENABLE,
            LED,
            STATUS_RETURN_LEVEL,
            REGISTERED_INSTRUCTION,
            HARDWARE_ERROR_STATUS,
            VELOCITY_I_GAIN,
            VELOCITY_P_GAIN,
            POSITION_D_GAIN,
            POSITION_I_GAIN,
            POSITION_P_GAIN,
            FEEDFORWARD_2ND_GAIN,
            FEEDFORWARD_1ST_GAIN,
            BUS_WATCHDOG,
            GOAL_PWM,
            GOAL_CURRENT,
            GOAL_VELOCITY,
            PROFILE_ACCELERATION,
            PROFILE_VELOCITY,
            GOAL_POSITION,
            REALTIME_TICK,
            MOVING,
            MOVING_STATUS,
            PRESENT_PWM,
            PRESENT_CURRENT,
            PRESENT_VELOCITY,
            PRESENT_POSITION,
            VELOCITY_TRAJECTORY,
            POSITION_TRAJECTORY,
            PRESENT_INPUT_VOLTAGE,
            PRESENT_TEMPERATURE,
            INDIRECT_ADDRESS_1,
            INDIRECT_DATA_1,
        ]
    };
}

/// Number of items listed per model.
pub const TABLE_LEN: usize = 54;
/// MX-64(2.0), in address order.
pub const MX64_TABLE: [Field; TABLE_LEN] =
    mx_table!(MODEL_NUMBER_MX64, CURRENT_LIMIT_MX64, VELOCITY_LIMIT_MX64);
/// MX-106(2.0), in address order.
pub const MX106_TABLE: [Field; TABLE_LEN] = mx_table!(
    MODEL_NUMBER_MX106,
    CURRENT_LIMIT_MX106,
    VELOCITY_LIMIT_MX106
);

/// Which MX model a model number names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MxModel {
    /// MX-64(2.0), model 311.
    Mx64,
    /// MX-106(2.0), model 321.
    Mx106,
}

impl MxModel {
    /// The model for a Ping's model number.
    #[must_use]
    pub const fn from_model_number(model: u16) -> Option<Self> {
        match model {
            MX64_MODEL_NUMBER => Some(Self::Mx64),
            MX106_MODEL_NUMBER => Some(Self::Mx106),
            _ => None,
        }
    }

    /// The model number.
    #[must_use]
    pub const fn model_number(self) -> u16 {
        match self {
            Self::Mx64 => MX64_MODEL_NUMBER,
            Self::Mx106 => MX106_MODEL_NUMBER,
        }
    }

    /// The model's control table.
    #[must_use]
    pub const fn table(self) -> &'static [Field] {
        match self {
            Self::Mx64 => &MX64_TABLE,
            Self::Mx106 => &MX106_TABLE,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_are_sorted_disjoint_and_eeprom_below_64() {
        for table in [&MX64_TABLE, &MX106_TABLE] {
            for pair in table.windows(2) {
                assert!(
                    pair[0].end() <= pair[1].address,
                    "{} overlaps {}",
                    pair[0].name,
                    pair[1].name
                );
            }
            for f in table {
                assert_eq!(
                    f.area == super::super::Area::Eeprom,
                    f.address < EEPROM_END,
                    "{}",
                    f.name
                );
            }
            for f in table {
                if let Some(d) = f.default {
                    assert!(
                        f.in_range(d),
                        "{} default {d} outside {}..={}",
                        f.name,
                        f.min,
                        f.max
                    );
                }
            }
        }
    }

    #[test]
    fn models_differ_where_the_reference_says() {
        assert_eq!(MX64_TABLE[0].default, Some(311));
        assert_eq!(MX106_TABLE[0].default, Some(321));
        assert_eq!(
            super::super::field_at(&MX64_TABLE, 38).and_then(|f| f.default),
            Some(1941)
        );
        assert_eq!(
            super::super::field_at(&MX106_TABLE, 38).and_then(|f| f.default),
            Some(2047)
        );
        assert_eq!(
            super::super::field_at(&MX64_TABLE, 45).and_then(|f| f.default),
            Some(435)
        );
        assert_eq!(
            super::super::field_at(&MX106_TABLE, 46).and_then(|f| f.default),
            Some(360)
        );
        let differing = MX64_TABLE
            .iter()
            .zip(MX106_TABLE.iter())
            .filter(|(a, b)| a != b)
            .count();
        assert_eq!(differing, 3);
        assert_eq!(MxModel::from_model_number(321), Some(MxModel::Mx106));
        assert_eq!(MxModel::from_model_number(320), None);
    }

    #[test]
    fn state_block_is_the_control_loop_read() {
        assert_eq!((STATE_BLOCK_ADDRESS, STATE_BLOCK_LEN), (124, 23));
        // Present Position decoded from the Read example's reply (value 166).
        assert_eq!(PRESENT_POSITION.decode(&[0xA6, 0, 0, 0]), Some(166));
        // Present Current of -1 is FF FF.
        assert_eq!(PRESENT_CURRENT.decode(&[0xFF, 0xFF]), Some(-1));
        let mut out = [0u8; 4];
        assert_eq!(GOAL_POSITION.encode(512, &mut out), Some(4));
        assert_eq!(out, [0x00, 0x02, 0x00, 0x00]);
        assert_eq!(GOAL_POSITION.encode(4096, &mut out), None);
    }
}
