//! An emulated MX-64(2.0) / MX-106(2.0): the full control table with its rules, on one plant joint.
//!
//! Rules (the ROBOTIS e-manual of the MX-64/MX-106 with Protocol 2.0): EEPROM (< 64) locked while torque is
//! on; read-only items; raw ranges and the configured limits (position, velocity, current, PWM)
//! give Data Range Error; partial items Data Length Error; Hardware Error Status latched with the
//! alert bit; the Shutdown bits turn torque off (overheating, input voltage, overload) until a
//! Reboot; the bus watchdog holds position and reads 255 until the host writes 0.

use std::any::Any;
use std::time::Duration;

use dyret_firmware_protocol::control_table::{field_at, mx, units, Field};
use dyret_firmware_protocol::dynamixel::ErrorNumber;

use super::table::{check_read, check_write, Item, Memory};
use super::{return_delay_from_raw, Ctx, DxlDevice, Outcome};
use crate::clock::SimTime;
use crate::plant::JointCommand;

/// Which MX servo.
pub use dyret_firmware_protocol::control_table::mx::MxModel as ServoModel;

/// One past the last control-table address emulated (Indirect Data 28 is 251).
pub const TABLE_END: u16 = 252;
/// Firmware version the emulated servos report (MX(2.0) firmware line).
pub const DEFAULT_FIRMWARE_VERSION: u8 = 45;
/// Hardware Error Status bits.
pub mod hw {
    /// Input voltage outside the voltage limits.
    pub const INPUT_VOLTAGE: u8 = 1 << 0;
    /// Present temperature above Temperature Limit.
    pub const OVERHEATING: u8 = 1 << 2;
    /// Motor encoder fault.
    pub const MOTOR_ENCODER: u8 = 1 << 3;
    /// Electrical shock / driver fault.
    pub const ELECTRICAL_SHOCK: u8 = 1 << 4;
    /// Persistent load above the maximum.
    pub const OVERLOAD: u8 = 1 << 5;
}
/// Bus Watchdog value while tripped (−1 as a u8).
pub const WATCHDOG_TRIPPED: u8 = 255;
/// How long the current must sit at Current Limit before the overload bit latches.
pub const OVERLOAD_TIME: Duration = Duration::from_secs(1);
/// Position error (ticks) within which Moving Status reports "in position".
/// Goal PWM of 100 % duty.
const PWM_FULL_RAW: f64 = 885.0;

const IN_POSITION_TICKS: i64 = 20;
/// 214.577 rev/min² in rad/s².
const ACCEL_STEP_RAD_S2: f64 = 214.577 * std::f64::consts::TAU / 3600.0;
/// Ticks of the centre (0 rad).
const CENTRE_TICKS: i32 = 2048;
/// Range of Goal Position in extended position mode.
const EXTENDED_POSITION_RANGE: (i64, i64) = (-1_048_575, 1_048_575);

const INDIRECT_ADDRESS_BASE: u16 = 168;
const INDIRECT_DATA_BASE: u16 = 224;
const INDIRECT_COUNT: u16 = 28;

/// The item covering `address` (indirect address/data 2–28 derived from entry 1).
fn field_of(model: ServoModel, address: u16) -> Option<Field> {
    if (INDIRECT_ADDRESS_BASE..INDIRECT_DATA_BASE).contains(&address) {
        let n = (address - INDIRECT_ADDRESS_BASE) / 2;
        let mut f = mx::INDIRECT_ADDRESS_1;
        f.address = INDIRECT_ADDRESS_BASE + 2 * n;
        f.default = Some(i64::from(INDIRECT_DATA_BASE + n));
        return Some(f);
    }
    if (INDIRECT_DATA_BASE..INDIRECT_DATA_BASE + INDIRECT_COUNT).contains(&address) {
        let mut f = mx::INDIRECT_DATA_1;
        f.address = address;
        return Some(f);
    }
    field_at(model.table(), address).copied()
}

fn mx64_field(a: u16) -> Option<Field> {
    field_of(ServoModel::Mx64, a)
}
fn mx106_field(a: u16) -> Option<Field> {
    field_of(ServoModel::Mx106, a)
}

/// An emulated MX servo driving plant joint `joint`.
#[derive(Debug, Clone)]
pub struct EmulatedServo {
    model: ServoModel,
    joint: usize,
    firmware_version: u8,
    fast_read_supported: bool,
    mem: [u8; TABLE_END as usize],
    /// Latched Hardware Error Status (also mirrored in the table).
    hardware_error: u8,
    /// Reg Write waiting for Action: address and data (buffer reused).
    registered: Option<(u16, Vec<u8>)>,
    last_heard: SimTime,
    /// Since when the current has been at the limit (overload detection).
    at_current_limit_since: Option<SimTime>,
}

impl EmulatedServo {
    /// A servo of `model` with ID `id` on plant joint `joint`, factory defaults otherwise.
    pub fn new(model: ServoModel, id: u8, joint: usize) -> Self {
        let mut s = Self {
            model,
            joint,
            firmware_version: DEFAULT_FIRMWARE_VERSION,
            fast_read_supported: false,
            mem: [0; TABLE_END as usize],
            hardware_error: 0,
            registered: None,
            last_heard: SimTime::ZERO,
            at_current_limit_since: None,
        };
        s.reset_area(0, TABLE_END);
        s.mem.set(&mx::ID, i64::from(id.min(252)));
        s
    }

    /// Sets the Baud Rate code (EEPROM), e.g. 3 for 1 Mbaud.
    pub fn with_baud_code(mut self, code: u8) -> Self {
        self.mem.set(&mx::BAUD_RATE, i64::from(code.min(7)));
        self
    }

    /// Sets Return Delay Time (2 µs units).
    pub fn with_return_delay_raw(mut self, raw: u8) -> Self {
        self.mem
            .set(&mx::RETURN_DELAY_TIME, i64::from(raw.min(254)));
        self
    }

    /// Sets the reported firmware version.
    pub fn with_firmware_version(mut self, version: u8) -> Self {
        self.firmware_version = version;
        self.mem.set(&mx::FIRMWARE_VERSION, i64::from(version));
        self
    }

    /// Lets the servo answer Fast Sync Read / Fast Bulk Read (off by default: the e-manual does
    /// not list MX(2.0) as supporting them).
    pub fn with_fast_read_supported(mut self, supported: bool) -> Self {
        self.fast_read_supported = supported;
        self
    }

    /// The model.
    pub fn model(&self) -> ServoModel {
        self.model
    }

    /// The raw control-table bytes (present values as of the last read or tick).
    pub fn memory(&self) -> &[u8] {
        &self.mem
    }

    fn lookup(&self) -> super::table::Lookup {
        match self.model {
            ServoModel::Mx64 => mx64_field,
            ServoModel::Mx106 => mx106_field,
        }
    }

    /// Restores defaults for every item starting in `from..to`.
    fn reset_area(&mut self, from: u16, to: u16) {
        let lookup = self.lookup();
        let mut a = from;
        while a < to {
            match lookup(a) {
                Some(f) => {
                    if let Some(d) = f.default {
                        self.mem.set(&f, d);
                    } else {
                        self.mem.put(f.address, f.size, 0);
                    }
                    a = f.end();
                }
                None => {
                    self.mem.put(a, 1, 0);
                    a += 1;
                }
            }
        }
        if from <= mx::FIRMWARE_VERSION.address && to > mx::FIRMWARE_VERSION.address {
            // Read-only, no table default: the servo's own firmware, as Ping reports it.
            self.mem
                .set(&mx::FIRMWARE_VERSION, i64::from(self.firmware_version));
        }
        if from <= mx::GOAL_PWM.address && to > mx::GOAL_CURRENT.address {
            // Goals without a table default start at the limits (goal position: at power-up).
            let pwm = self.mem.get(&mx::PWM_LIMIT);
            self.mem.set(&mx::GOAL_PWM, pwm);
            let current = self.mem.get(&self.current_limit_field());
            self.mem.set(&mx::GOAL_CURRENT, current);
        }
    }

    fn current_limit_field(&self) -> Field {
        match self.model {
            ServoModel::Mx64 => mx::CURRENT_LIMIT_MX64,
            ServoModel::Mx106 => mx::CURRENT_LIMIT_MX106,
        }
    }

    fn torque_on(&self) -> bool {
        self.mem.u8_at(mx::TORQUE_ENABLE.address) == 1
    }

    fn watchdog_tripped(&self) -> bool {
        self.mem.u8_at(mx::BUS_WATCHDOG.address) == WATCHDOG_TRIPPED
    }

    fn shutdown_latched(&self) -> bool {
        self.hardware_error & self.mem.u8_at(mx::SHUTDOWN.address) != 0
    }

    fn reverse(&self) -> bool {
        self.mem.u8_at(mx::DRIVE_MODE.address) & 1 != 0
    }

    fn sign(&self) -> f64 {
        if self.reverse() {
            -1.0
        } else {
            1.0
        }
    }

    fn operating_mode(&self) -> u8 {
        self.mem.u8_at(mx::OPERATING_MODE.address)
    }

    /// Present position ticks from the plant (homing offset and direction applied).
    fn present_position_ticks(&self, ctx: &Ctx<'_>) -> i32 {
        let rad = ctx.plant.joint_state(self.joint).position_rad * self.sign();
        let ticks = units::rad_to_ticks(rad).unwrap_or(0);
        ticks
            .saturating_add(CENTRE_TICKS)
            .saturating_add(self.mem.i32_at(mx::HOMING_OFFSET.address))
    }

    /// Goal position ticks → plant radians.
    fn goal_rad(&self) -> f64 {
        let raw = self.mem.i32_at(mx::GOAL_POSITION.address);
        let unoffset = raw.saturating_sub(self.mem.i32_at(mx::HOMING_OFFSET.address));
        units::ticks_to_rad(unoffset.saturating_sub(CENTRE_TICKS)) * self.sign()
    }

    /// Hands the control table's goals, torque, gains, profiles and PWM cap to the plant.
    fn push_command(&self, ctx: &mut Ctx<'_>) {
        let profile_velocity = self.mem.u32_at(mx::PROFILE_VELOCITY.address);
        let profile_acceleration = self.mem.u32_at(mx::PROFILE_ACCELERATION.address);
        let position_mode = matches!(self.operating_mode(), 3..=5);
        let command = JointCommand {
            // Modes without a position goal (current, velocity, PWM) are not emulated: the motor
            // is left free rather than driven wrongly.
            torque_on: self.torque_on() && position_mode,
            goal_rad: self.goal_rad(),
            profile_velocity_rad_s: (profile_velocity != 0)
                .then(|| units::velocity_raw_to_rad_per_s(profile_velocity as i32)),
            profile_acceleration_rad_s2: (profile_acceleration != 0)
                .then(|| f64::from(profile_acceleration) * ACCEL_STEP_RAD_S2),
            p_gain_raw: self.mem.u16_at(mx::POSITION_P_GAIN.address),
            i_gain_raw: self.mem.u16_at(mx::POSITION_I_GAIN.address),
            d_gain_raw: self.mem.u16_at(mx::POSITION_D_GAIN.address),
            current_limit_a: units::current_raw_to_ma(
                self.mem.i16_at(mx::CURRENT_LIMIT_MX64.address),
            ) / 1000.0,
            // Goal PWM (at most PWM Limit, which its write range enforces) over 100 % duty.
            pwm_limit: f64::from(self.mem.i16_at(mx::GOAL_PWM.address).unsigned_abs())
                / PWM_FULL_RAW,
        };
        ctx.plant.command_joint(self.joint, &command);
    }

    /// Goal Position := Present Position (torque on, watchdog trip, power-up).
    fn hold_position(&mut self, ctx: &Ctx<'_>) {
        let p = self.present_position_ticks(ctx);
        self.mem.put(mx::GOAL_POSITION.address, 4, i64::from(p));
    }

    /// Copies what the plant measures into the present-value items.
    fn refresh_present(&mut self, ctx: &Ctx<'_>) {
        let st = ctx.plant.joint_state(self.joint);
        let sign = self.sign();
        let tick = (ctx.now.0 / 1_000_000) % 32_768;
        self.mem.put(mx::REALTIME_TICK.address, 2, tick as i64);
        let velocity = units::rad_per_s_to_velocity_raw(st.velocity_rad_s * sign).unwrap_or(0);
        let position = self.present_position_ticks(ctx);
        let current = units::ma_to_current_raw(st.current_a * sign * 1000.0).unwrap_or(0);
        let current_limit = f64::from(self.mem.i16_at(mx::CURRENT_LIMIT_MX64.address)).max(1.0);
        let pwm_limit = f64::from(self.mem.i16_at(mx::PWM_LIMIT.address));
        let pwm = (f64::from(current) / current_limit).clamp(-1.0, 1.0) * pwm_limit;
        let threshold = i64::from(self.mem.u32_at(mx::MOVING_THRESHOLD.address));
        let moving = i64::from(velocity).abs() > threshold;
        let goal = i64::from(self.mem.i32_at(mx::GOAL_POSITION.address));
        let in_position = (goal - i64::from(position)).abs() <= IN_POSITION_TICKS;
        let moving_status = u8::from(in_position) | (u8::from(moving) << 1);
        self.mem.put(mx::MOVING.address, 1, i64::from(moving));
        self.mem
            .put(mx::MOVING_STATUS.address, 1, i64::from(moving_status));
        self.mem.put(mx::PRESENT_PWM.address, 2, pwm.round() as i64);
        self.mem
            .put(mx::PRESENT_CURRENT.address, 2, i64::from(current));
        self.mem
            .put(mx::PRESENT_VELOCITY.address, 4, i64::from(velocity));
        self.mem
            .put(mx::PRESENT_POSITION.address, 4, i64::from(position));
        // Trajectory items: the emulated profile is the plant's; report the goals.
        let goal_velocity = self.mem.i32_at(mx::GOAL_VELOCITY.address);
        self.mem
            .put(mx::VELOCITY_TRAJECTORY.address, 4, i64::from(goal_velocity));
        self.mem.put(mx::POSITION_TRAJECTORY.address, 4, goal);
        let volts = units::v_to_voltage_raw(st.input_voltage_v).unwrap_or(0);
        self.mem
            .put(mx::PRESENT_INPUT_VOLTAGE.address, 2, i64::from(volts));
        let temp = st.temperature_c.round().clamp(0.0, 255.0) as i64;
        self.mem.put(mx::PRESENT_TEMPERATURE.address, 1, temp);
        self.mem.put(
            mx::HARDWARE_ERROR_STATUS.address,
            1,
            i64::from(self.hardware_error),
        );
        let registered = self.registered.is_some();
        self.mem
            .put(mx::REGISTERED_INSTRUCTION.address, 1, i64::from(registered));
    }

    /// The range a goal item may take given the configured limits (`None`: the table's range).
    fn limit_range(&self, f: &Field) -> Option<(i64, i64)> {
        let sym = |limit: i64| Some((-limit, limit));
        match f.address {
            a if a == mx::GOAL_POSITION.address => {
                if self.operating_mode() == 4 {
                    Some(EXTENDED_POSITION_RANGE)
                } else {
                    Some((
                        i64::from(self.mem.u32_at(mx::MIN_POSITION_LIMIT.address)),
                        i64::from(self.mem.u32_at(mx::MAX_POSITION_LIMIT.address)),
                    ))
                }
            }
            a if a == mx::GOAL_VELOCITY.address => {
                sym(i64::from(self.mem.u32_at(mx::VELOCITY_LIMIT_MX64.address)))
            }
            a if a == mx::PROFILE_VELOCITY.address => Some((
                0,
                i64::from(self.mem.u32_at(mx::VELOCITY_LIMIT_MX64.address)),
            )),
            a if a == mx::GOAL_CURRENT.address => {
                sym(i64::from(self.mem.i16_at(mx::CURRENT_LIMIT_MX64.address)))
            }
            a if a == mx::GOAL_PWM.address => {
                sym(i64::from(self.mem.i16_at(mx::PWM_LIMIT.address)))
            }
            _ => None,
        }
    }

    /// Every rule of a write, without changing anything.
    fn check(&self, address: u16, data: &[u8]) -> Outcome {
        let tripped = self.watchdog_tripped();
        check_write(
            self.lookup(),
            TABLE_END,
            address,
            data,
            self.torque_on(),
            |f| self.limit_range(f),
            |item: Item| {
                let a = item.field.address;
                if tripped && (mx::GOAL_PWM.address..mx::REALTIME_TICK.address).contains(&a) {
                    // e-manual: goal writes are refused while the bus watchdog is tripped.
                    return Err(ErrorNumber::DataRangeError);
                }
                if a == mx::BUS_WATCHDOG.address && tripped && item.value != 0 {
                    // Only writing 0 releases a tripped watchdog.
                    return Err(ErrorNumber::DataRangeError);
                }
                Ok(())
            },
        )
    }

    /// Applies a checked write.
    fn apply(&mut self, ctx: &mut Ctx<'_>, address: u16, data: &[u8]) {
        let torque_before = self.torque_on();
        for (i, &b) in data.iter().enumerate() {
            if let Some(slot) = self.mem.get_mut(usize::from(address) + i) {
                *slot = b;
            }
        }
        if self.shutdown_latched() {
            // After a shutdown only a Reboot re-enables torque: Torque Enable stays 0.
            self.mem.put(mx::TORQUE_ENABLE.address, 1, 0);
        }
        if !torque_before && self.torque_on() {
            // Enabling torque holds the present position rather than jumping to a stale goal,
            // unless this very write also set a goal.
            let goal_in_write = address <= mx::GOAL_POSITION.address
                && usize::from(address) + data.len() >= usize::from(mx::GOAL_POSITION.end());
            if !goal_in_write {
                self.hold_position(ctx);
            }
        }
        self.push_command(ctx);
    }

    fn trip_shutdown(&mut self, ctx: &mut Ctx<'_>, bits: u8) {
        let new = bits & !self.hardware_error;
        if new == 0 {
            return;
        }
        self.hardware_error |= new;
        self.mem.put(
            mx::HARDWARE_ERROR_STATUS.address,
            1,
            i64::from(self.hardware_error),
        );
        if self.shutdown_latched() && self.torque_on() {
            self.mem.put(mx::TORQUE_ENABLE.address, 1, 0);
            self.push_command(ctx);
        }
    }
}

impl DxlDevice for EmulatedServo {
    fn id(&self) -> u8 {
        self.mem.u8_at(mx::ID.address)
    }
    fn model_number(&self) -> u16 {
        self.model.model_number()
    }
    fn firmware_version(&self) -> u8 {
        self.firmware_version
    }
    fn baud_code(&self) -> u8 {
        self.mem.u8_at(mx::BAUD_RATE.address)
    }
    fn return_delay(&self) -> Duration {
        return_delay_from_raw(self.mem.u8_at(mx::RETURN_DELAY_TIME.address))
    }
    fn status_return_level(&self) -> u8 {
        self.mem.u8_at(mx::STATUS_RETURN_LEVEL.address)
    }
    fn alert(&self) -> bool {
        self.hardware_error != 0
    }
    fn fast_read_supported(&self) -> bool {
        self.fast_read_supported
    }

    fn power_up(&mut self, ctx: &mut Ctx<'_>) {
        self.last_heard = ctx.now;
        self.hold_position(ctx);
        self.refresh_present(ctx);
        self.push_command(ctx);
    }

    fn heard(&mut self, now: SimTime) {
        self.last_heard = now;
    }

    fn tick(&mut self, ctx: &mut Ctx<'_>) {
        let st = ctx.plant.joint_state(self.joint);
        let shutdown = self.mem.u8_at(mx::SHUTDOWN.address);
        let mut detected = 0;
        if st.temperature_c > f64::from(self.mem.u8_at(mx::TEMPERATURE_LIMIT.address)) {
            detected |= hw::OVERHEATING;
        }
        let volts_raw = units::v_to_voltage_raw(st.input_voltage_v).unwrap_or(0);
        let (lo, hi) = (
            self.mem.u16_at(mx::MIN_VOLTAGE_LIMIT.address),
            self.mem.u16_at(mx::MAX_VOLTAGE_LIMIT.address),
        );
        if volts_raw < lo || volts_raw > hi {
            detected |= hw::INPUT_VOLTAGE;
        }
        let limit_a =
            units::current_raw_to_ma(self.mem.i16_at(mx::CURRENT_LIMIT_MX64.address)) / 1000.0;
        if self.torque_on() && st.current_a.abs() >= limit_a * 0.999 {
            let since = *self.at_current_limit_since.get_or_insert(ctx.now);
            if ctx.now.since(since) >= OVERLOAD_TIME {
                detected |= hw::OVERLOAD;
            }
        } else {
            self.at_current_limit_since = None;
        }
        // Conditions the Shutdown item does not select are not latched (no alert, no torque off).
        self.trip_shutdown(ctx, detected & shutdown);

        let watchdog = self.mem.u8_at(mx::BUS_WATCHDOG.address);
        if (1..=127).contains(&watchdog)
            && self.torque_on()
            && ctx.now.since(self.last_heard) > Duration::from_millis(20 * u64::from(watchdog))
        {
            // Stop the motor: hold where it is, goal velocity 0, and mark the trip.
            self.mem
                .put(mx::BUS_WATCHDOG.address, 1, i64::from(WATCHDOG_TRIPPED));
            self.hold_position(ctx);
            self.mem.put(mx::GOAL_VELOCITY.address, 4, 0);
            self.push_command(ctx);
        }
    }

    fn read(&mut self, ctx: &mut Ctx<'_>, address: u16, out: &mut [u8]) -> Outcome {
        check_read(TABLE_END, address, out.len())?;
        self.refresh_present(ctx);
        for (i, slot) in out.iter_mut().enumerate() {
            let a = address + i as u16;
            *slot = if (INDIRECT_DATA_BASE..TABLE_END).contains(&a) {
                // Indirect Data n reads the byte its Indirect Address n points at.
                let n = a - INDIRECT_DATA_BASE;
                self.mem
                    .u8_at(self.mem.u16_at(INDIRECT_ADDRESS_BASE + 2 * n))
            } else {
                self.mem.u8_at(a)
            };
        }
        Ok(())
    }

    fn write(&mut self, ctx: &mut Ctx<'_>, address: u16, data: &[u8]) -> Outcome {
        self.check(address, data)?;
        self.apply(ctx, address, data);
        Ok(())
    }

    fn reg_write(&mut self, _ctx: &mut Ctx<'_>, address: u16, data: &[u8]) -> Outcome {
        self.check(address, data)?;
        let (a, buf) = self.registered.get_or_insert_with(|| (0, Vec::new()));
        *a = address;
        buf.clear();
        buf.extend_from_slice(data);
        self.mem.put(mx::REGISTERED_INSTRUCTION.address, 1, 1);
        Ok(())
    }

    fn action(&mut self, ctx: &mut Ctx<'_>) -> Outcome {
        let Some((address, data)) = self.registered.take() else {
            return Err(ErrorNumber::InstructionError);
        };
        self.mem.put(mx::REGISTERED_INSTRUCTION.address, 1, 0);
        // Re-checked: torque or limits may have changed since the Reg Write.
        let result = self.check(address, &data);
        if result.is_ok() {
            self.apply(ctx, address, &data);
        }
        result
    }

    fn reboot(&mut self, ctx: &mut Ctx<'_>) -> Outcome {
        self.reset_area(mx::EEPROM_END, TABLE_END);
        self.hardware_error = 0;
        self.registered = None;
        self.at_current_limit_since = None;
        self.power_up(ctx);
        Ok(())
    }

    fn factory_reset(&mut self, ctx: &mut Ctx<'_>, option: u8) -> Outcome {
        let keep_id = self.mem.u8_at(mx::ID.address);
        let keep_baud = self.mem.u8_at(mx::BAUD_RATE.address);
        match option {
            0xFF | 0x01 | 0x02 => {}
            _ => return Err(ErrorNumber::DataRangeError),
        }
        self.reset_area(0, mx::EEPROM_END);
        if option != 0xFF {
            self.mem.put(mx::ID.address, 1, i64::from(keep_id));
        }
        if option == 0x02 {
            self.mem.put(mx::BAUD_RATE.address, 1, i64::from(keep_baud));
        }
        // A factory reset reboots the device.
        self.reboot(ctx)
    }

    fn clear(&mut self, _ctx: &mut Ctx<'_>, params: &[u8]) -> Outcome {
        use dyret_firmware_protocol::dynamixel::CLEAR_KEY;
        if params.len() != 5 {
            return Err(ErrorNumber::DataLengthError);
        }
        if params[0] != 0x01 || params[1..] != CLEAR_KEY {
            return Err(ErrorNumber::DataRangeError);
        }
        // Clearing the multi-turn count: positions are reported within one turn here already.
        Ok(())
    }

    fn inject_hardware_error(&mut self, ctx: &mut Ctx<'_>, bits: u8) {
        self.trip_shutdown(ctx, bits);
    }

    fn hardware_error(&self) -> u8 {
        self.hardware_error
    }

    fn as_any_mut(&mut self) -> &mut dyn Any {
        self
    }
}
