//! The emulated linear-actuator board, exactly as `firmware-protocol/README.md` specifies it:
//! 8 channels on plant actuators, homing, position control with a dead band, the stuck rule,
//! channel errors, the alert bit, the bus watchdog, Reg Write/Action, Reboot and Factory Reset.

use std::any::Any;
use std::time::Duration;

use dyret_firmware_protocol::control_table::actuator_board::{
    self as ab, ChannelState, HardwareError, CHANNELS,
};
use dyret_firmware_protocol::control_table::{field_at, units, Field};
use dyret_firmware_protocol::dynamixel::ErrorNumber;

use super::table::{check_read, check_write, Item, Memory};
use super::{return_delay_from_raw, Ctx, DxlDevice, Outcome};
use crate::clock::SimTime;

/// One past the last address (Present Temperature, 174).
pub const TABLE_END: u16 = 175;
/// Firmware version the emulated board reports (the spec's Ping example).
pub const DEFAULT_FIRMWARE_VERSION: u8 = 1;
/// Model Information: board hardware revision.
pub const HARDWARE_REVISION: u32 = 1;
/// PWM reaches the channel's limit at this position error, mm.
pub const FULL_PWM_ERROR_MM: f64 = 2.0;
/// Homing gives up after this long.
pub const HOMING_TIMEOUT: Duration = Duration::from_secs(60);
/// Homing gives up after retracting Max Length Limit plus this, mm.
pub const HOMING_EXTRA_TRAVEL_MM: f64 = 10.0;
/// Input voltage window, V.
pub const VOLTAGE_RANGE_V: (f64, f64) = (9.0, 16.0);
/// Overheating sets above this, °C.
pub const OVERHEAT_SET_C: f64 = 80.0;
/// Overheating clears below this, °C.
pub const OVERHEAT_CLEAR_C: f64 = 70.0;

const CHANNEL_FAULTS: u8 =
    HardwareError::ENCODER | HardwareError::MOTOR_DRIVER | HardwareError::LIMIT_SWITCH;
const ADDR_ENABLE: u16 = ab::CHANNEL_ENABLE;
const ADDR_GOAL: u16 = ab::GOAL_LENGTH;
const ADDR_REGISTERED: u16 = 74;
const ADDR_DEAD_BAND: u16 = 10;
const ADDR_STUCK_THRESHOLD: u16 = 11;
const ADDR_STUCK_TIME: u16 = 12;
const ADDR_HOMING_PWM: u16 = 14;
const ADDR_VOLTAGE: u16 = 172;
const ADDR_TEMPERATURE: u16 = 174;

fn lookup(address: u16) -> Option<Field> {
    field_at(&ab::TABLE, address).copied()
}

/// What the board has last asked of a plant actuator (so the plant is only told of changes).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Drive {
    Off,
    Goal(f64),
    Home,
}

#[derive(Debug, Clone, Copy)]
struct Channel {
    state: ChannelState,
    /// Plant length at which this channel's encoder reads 0 (power-up point until homed).
    zero_mm: f64,
    present_mm: f64,
    pwm_raw: i16,
    homing_since: SimTime,
    homing_travel_mm: f64,
    /// Full-PWM window: since when, and the length at its start.
    full_since: Option<(SimTime, f64)>,
    drive: Option<Drive>,
}

impl Default for Channel {
    fn default() -> Self {
        Self {
            state: ChannelState::Idle,
            zero_mm: 0.0,
            present_mm: 0.0,
            pwm_raw: 0,
            homing_since: SimTime::ZERO,
            homing_travel_mm: 0.0,
            full_since: None,
            drive: None,
        }
    }
}

/// The emulated actuator board.
#[derive(Debug, Clone)]
pub struct EmulatedActuatorBoard {
    mem: [u8; TABLE_END as usize],
    firmware_version: u8,
    channels: [Channel; CHANNELS],
    homed: u8,
    /// Voltage (bit 0) and temperature (bit 2) as last evaluated.
    environment: u8,
    /// Bits latched until Reboot (channel faults and injected alerts).
    latched: u8,
    temperature_c: f64,
    registered: Option<(u16, Vec<u8>)>,
    last_heard: SimTime,
    watchdog_fired: bool,
    /// Time of the last event seen (Realtime Tick).
    now: SimTime,
}

impl Default for EmulatedActuatorBoard {
    fn default() -> Self {
        Self::new(ab::DEFAULT_ID)
    }
}

impl EmulatedActuatorBoard {
    /// A board with ID `id`, factory defaults otherwise, at 30 °C.
    pub fn new(id: u8) -> Self {
        let mut b = Self {
            mem: [0; TABLE_END as usize],
            firmware_version: DEFAULT_FIRMWARE_VERSION,
            channels: [Channel::default(); CHANNELS],
            homed: 0,
            environment: 0,
            latched: 0,
            temperature_c: 30.0,
            registered: None,
            last_heard: SimTime::ZERO,
            watchdog_fired: false,
            now: SimTime::ZERO,
        };
        b.reset_area(0, TABLE_END);
        b.mem.put(7, 1, i64::from(id.min(252)));
        b
    }

    /// Fault hook: the board's temperature, °C (the plant has no board sensor).
    pub fn set_temperature_c(&mut self, temperature_c: f64) {
        self.temperature_c = temperature_c;
    }

    /// Fault hook: put `channel` in Error with hardware bit `bit` (3 encoder, 4 driver, 5 switch).
    pub fn fault_channel(&mut self, channel: usize, bit: u8) {
        if let Some(c) = self.channels.get_mut(channel) {
            c.state = ChannelState::Error;
            c.pwm_raw = 0;
            self.latched |= bit & CHANNEL_FAULTS;
        }
    }

    /// The state of `channel`.
    pub fn channel_state(&self, channel: usize) -> Option<ChannelState> {
        self.channels.get(channel).map(|c| c.state)
    }

    fn reset_area(&mut self, from: u16, to: u16) {
        let mut a = from;
        while a < to {
            match lookup(a) {
                Some(f) => {
                    self.mem.set(&f, f.default.unwrap_or(0));
                    a = f.end();
                }
                None => {
                    self.mem.put(a, 1, 0);
                    a += 1;
                }
            }
        }
        if from == 0 {
            self.mem.put(2, 4, i64::from(HARDWARE_REVISION));
            self.mem.put(6, 1, i64::from(self.firmware_version));
        }
    }

    fn enabled(&self, ch: usize) -> bool {
        self.mem.u8_at(ADDR_ENABLE + ch as u16) == 1
    }

    fn any_enabled(&self) -> bool {
        (0..CHANNELS).any(|c| self.enabled(c))
    }

    fn hardware_bits(&self) -> u8 {
        let stuck = self.channels.iter().any(|c| c.state == ChannelState::Stuck);
        self.environment | self.latched | if stuck { HardwareError::STUCK } else { 0 }
    }

    fn motors_allowed(&self) -> bool {
        self.hardware_bits() & (HardwareError::INPUT_VOLTAGE | HardwareError::OVERHEATING) == 0
    }

    fn limit_mm(&self, base: u16, ch: usize) -> f64 {
        units::length_raw_to_mm(self.mem.i16_at(base + 2 * ch as u16))
    }

    fn present_raw(&self, ch: usize) -> i16 {
        let mm = self.channels[ch].present_mm;
        let raw = (mm / units::MM_PER_LENGTH_STEP).round();
        raw.clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
    }

    fn goal_mm(&self, ch: usize) -> f64 {
        units::length_raw_to_mm(self.mem.i16_at(ADDR_GOAL + 2 * ch as u16))
    }

    /// Goal Length := Present Length (kept inside the item's range).
    fn goal_to_present(&mut self, ch: usize) {
        let raw = self.present_raw(ch).clamp(0, 9500);
        self.mem.put(ADDR_GOAL + 2 * ch as u16, 2, i64::from(raw));
    }

    fn drive(&mut self, ctx: &mut Ctx<'_>, ch: usize, drive: Drive) {
        if self.channels[ch].drive == Some(drive) {
            return;
        }
        self.channels[ch].drive = Some(drive);
        match drive {
            Drive::Off => ctx.plant.command_actuator(ch, None),
            Drive::Goal(mm) => ctx.plant.command_actuator(ch, Some(mm)),
            Drive::Home => ctx.plant.home_actuator(ch),
        }
    }

    fn refresh(&mut self) {
        let tick = (self.last_tick_ms()) % 65_536;
        self.mem.put(128, 2, tick as i64);
        for ch in 0..CHANNELS {
            let present = self.present_raw(ch);
            self.mem
                .put(ab::PRESENT_LENGTH + 2 * ch as u16, 2, i64::from(present));
            let pwm = self.channels[ch].pwm_raw;
            self.mem
                .put(ab::PRESENT_PWM + 2 * ch as u16, 2, i64::from(pwm));
            let state = self.channels[ch].state as u8;
            self.mem
                .put(ab::CHANNEL_STATE + ch as u16, 1, i64::from(state));
        }
        let homing = (0..CHANNELS)
            .filter(|&c| self.channels[c].state == ChannelState::Homing)
            .fold(0u8, |m, c| m | 1 << c);
        self.mem.put(ab::HOMING_COMMAND, 1, i64::from(homing));
        self.mem.put(ab::HOMED, 1, i64::from(self.homed));
        self.mem.put(
            ab::HARDWARE_ERROR_STATUS,
            1,
            i64::from(self.hardware_bits()),
        );
        self.mem
            .put(ADDR_REGISTERED, 1, i64::from(self.registered.is_some()));
        let temp = self.temperature_c.round().clamp(0.0, 255.0) as i64;
        self.mem.put(ADDR_TEMPERATURE, 1, temp);
    }

    fn last_tick_ms(&self) -> u64 {
        self.now.0 / 1_000_000
    }

    /// Every rule of a write, checked against the table as the write would leave it.
    fn check(&self, address: u16, data: &[u8]) -> Outcome {
        let mut after = self.mem;
        for (i, &b) in data.iter().enumerate() {
            if let Some(slot) = after.get_mut(usize::from(address) + i) {
                *slot = b;
            }
        }
        check_write(
            lookup,
            TABLE_END,
            address,
            data,
            self.any_enabled(),
            |_| None,
            |item: Item| self.check_item(&after, item),
        )
    }

    fn check_item(&self, after: &[u8; TABLE_END as usize], item: Item) -> Outcome {
        let a = item.field.address;
        let error = |ch: usize| self.channels[ch].state == ChannelState::Error;
        if (ADDR_ENABLE..ADDR_ENABLE + CHANNELS as u16).contains(&a) {
            if error(usize::from(a - ADDR_ENABLE)) {
                return Err(ErrorNumber::ResultFail);
            }
        } else if a == ab::HOMING_COMMAND {
            for ch in 0..CHANNELS {
                let wanted = item.value & (1 << ch) != 0;
                let enabled = after.u8_at(ADDR_ENABLE + ch as u16) == 1;
                if wanted && (!enabled || error(ch)) {
                    return Err(ErrorNumber::ResultFail);
                }
            }
        } else if (ADDR_GOAL..ADDR_GOAL + 2 * CHANNELS as u16).contains(&a) {
            let ch = usize::from(a - ADDR_GOAL) / 2;
            if error(ch) || self.homed & (1 << ch) == 0 {
                return Err(ErrorNumber::ResultFail);
            }
            let min = i64::from(after.i16_at(ab::MIN_LENGTH_LIMIT + 2 * ch as u16));
            let max = i64::from(after.i16_at(ab::MAX_LENGTH_LIMIT + 2 * ch as u16));
            if item.value < min || item.value > max {
                return Err(ErrorNumber::DataLimitError);
            }
        } else if (ab::MIN_LENGTH_LIMIT..ab::PWM_LIMIT).contains(&a) {
            let ch = usize::from((a - ab::MIN_LENGTH_LIMIT) % 16) / 2;
            let min = after.i16_at(ab::MIN_LENGTH_LIMIT + 2 * ch as u16);
            let max = after.i16_at(ab::MAX_LENGTH_LIMIT + 2 * ch as u16);
            if min > max {
                return Err(ErrorNumber::DataLimitError);
            }
        }
        Ok(())
    }

    /// Applies a checked write and its side effects.
    fn apply(&mut self, ctx: &mut Ctx<'_>, address: u16, data: &[u8]) {
        for (i, &b) in data.iter().enumerate() {
            if let Some(slot) = self.mem.get_mut(usize::from(address) + i) {
                *slot = b;
            }
        }
        let end = usize::from(address) + data.len();
        let covers = |a: u16| usize::from(a) >= usize::from(address) && usize::from(a) < end;
        for ch in 0..CHANNELS {
            let c16 = ch as u16;
            if covers(ADDR_ENABLE + c16) {
                let c = &mut self.channels[ch];
                c.full_since = None;
                c.pwm_raw = 0;
                c.state = ChannelState::Idle;
                if self.enabled(ch) && !covers(ADDR_GOAL + 2 * c16) {
                    self.goal_to_present(ch);
                }
            }
            if covers(ADDR_GOAL + 2 * c16) {
                let c = &mut self.channels[ch];
                c.full_since = None;
                // A goal clears Stuck and ends homing; position control takes over.
                c.state = ChannelState::Idle;
            }
        }
        if covers(ab::HOMING_COMMAND) {
            let m = data[usize::from(ab::HOMING_COMMAND - address)];
            for ch in 0..CHANNELS {
                if m & (1 << ch) != 0 {
                    let c = &mut self.channels[ch];
                    c.state = ChannelState::Homing;
                    c.homing_since = ctx.now;
                    c.homing_travel_mm = 0.0;
                    c.full_since = None;
                    // Force a fresh homing command even if one was running.
                    c.drive = None;
                }
            }
        }
        self.control(ctx);
        self.refresh();
    }

    /// Position control, stuck rule and homing: what each channel's motor does now.
    fn control(&mut self, ctx: &mut Ctx<'_>) {
        let allowed = self.motors_allowed();
        let dead_band_mm = units::length_raw_to_mm(i16::from(self.mem.u8_at(ADDR_DEAD_BAND)));
        let stuck_mm = units::length_raw_to_mm(i16::from(self.mem.u8_at(ADDR_STUCK_THRESHOLD)));
        let stuck_time = Duration::from_millis(u64::from(self.mem.u16_at(ADDR_STUCK_TIME)));
        let homing_pwm = self.mem.i16_at(ADDR_HOMING_PWM);
        for ch in 0..CHANNELS {
            let state = ctx.plant.actuator_state(ch);
            let previous_mm = self.channels[ch].present_mm;
            self.channels[ch].present_mm = state.length_mm - self.channels[ch].zero_mm;
            let present = self.channels[ch].present_mm;
            let limit = self.mem.i16_at(ab::PWM_LIMIT + 2 * ch as u16);
            match self.channels[ch].state {
                ChannelState::Homing => {
                    let max_mm = self.limit_mm(ab::MAX_LENGTH_LIMIT, ch);
                    let c = &mut self.channels[ch];
                    c.homing_travel_mm += (present - previous_mm).abs();
                    if c.drive == Some(Drive::Home) && state.homed && state.length_mm <= 0.0 {
                        // The limit switch closed: that point is zero.
                        c.zero_mm = 0.0;
                        c.present_mm = state.length_mm;
                        c.state = ChannelState::Idle;
                        c.pwm_raw = 0;
                        self.homed |= 1 << ch;
                        self.mem.put(ADDR_GOAL + 2 * ch as u16, 2, 0);
                        self.drive(ctx, ch, Drive::Off);
                    } else if c.homing_travel_mm > max_mm + HOMING_EXTRA_TRAVEL_MM
                        || ctx.now.since(c.homing_since) >= HOMING_TIMEOUT
                    {
                        c.state = ChannelState::Error;
                        c.pwm_raw = 0;
                        self.latched |= HardwareError::LIMIT_SWITCH;
                        self.drive(ctx, ch, Drive::Off);
                    } else if allowed {
                        c.pwm_raw = -homing_pwm;
                        self.drive(ctx, ch, Drive::Home);
                    } else {
                        c.pwm_raw = 0;
                        self.drive(ctx, ch, Drive::Off);
                    }
                }
                ChannelState::Stuck | ChannelState::Error => {
                    self.channels[ch].pwm_raw = 0;
                    self.drive(ctx, ch, Drive::Off);
                }
                ChannelState::Idle | ChannelState::Moving => {
                    let homed = self.homed & (1 << ch) != 0;
                    if !(self.enabled(ch) && homed && allowed) {
                        let c = &mut self.channels[ch];
                        c.state = ChannelState::Idle;
                        c.pwm_raw = 0;
                        c.full_since = None;
                        self.drive(ctx, ch, Drive::Off);
                        continue;
                    }
                    let goal = self.goal_mm(ch);
                    let error = goal - present;
                    if error.abs() <= dead_band_mm {
                        let c = &mut self.channels[ch];
                        c.state = ChannelState::Idle;
                        c.pwm_raw = 0;
                        c.full_since = None;
                        self.drive(ctx, ch, Drive::Off);
                        continue;
                    }
                    let fraction = (error / FULL_PWM_ERROR_MM).clamp(-1.0, 1.0);
                    let pwm = (fraction * f64::from(limit)).round() as i16;
                    let zero = self.channels[ch].zero_mm;
                    let c = &mut self.channels[ch];
                    c.state = ChannelState::Moving;
                    c.pwm_raw = pwm;
                    let full = limit > 0 && pwm.unsigned_abs() == limit.unsigned_abs();
                    let mut stuck = false;
                    if full {
                        match c.full_since {
                            None => c.full_since = Some((ctx.now, present)),
                            Some((since, start_mm)) if ctx.now.since(since) >= stuck_time => {
                                if (present - start_mm).abs() < stuck_mm {
                                    stuck = true;
                                } else {
                                    c.full_since = Some((ctx.now, present));
                                }
                            }
                            Some(_) => {}
                        }
                    } else {
                        c.full_since = None;
                    }
                    if stuck {
                        c.state = ChannelState::Stuck;
                        c.pwm_raw = 0;
                        c.full_since = None;
                        self.drive(ctx, ch, Drive::Off);
                    } else {
                        self.drive(ctx, ch, Drive::Goal(goal + zero));
                    }
                }
            }
        }
    }

    fn evaluate_environment(&mut self, ctx: &Ctx<'_>) {
        let volts = ctx.plant.joint_state(0).input_voltage_v;
        let raw = units::v_to_voltage_raw(volts).unwrap_or(0);
        self.mem.put(ADDR_VOLTAGE, 2, i64::from(raw));
        if volts < VOLTAGE_RANGE_V.0 || volts > VOLTAGE_RANGE_V.1 {
            self.environment |= HardwareError::INPUT_VOLTAGE;
        } else {
            self.environment &= !HardwareError::INPUT_VOLTAGE;
        }
        if self.temperature_c > OVERHEAT_SET_C {
            self.environment |= HardwareError::OVERHEATING;
        } else if self.temperature_c < OVERHEAT_CLEAR_C {
            self.environment &= !HardwareError::OVERHEATING;
        }
    }
}

impl DxlDevice for EmulatedActuatorBoard {
    fn id(&self) -> u8 {
        self.mem.u8_at(7)
    }
    fn model_number(&self) -> u16 {
        ab::MODEL_NUMBER
    }
    fn firmware_version(&self) -> u8 {
        self.firmware_version
    }
    fn baud_code(&self) -> u8 {
        self.mem.u8_at(8)
    }
    fn return_delay(&self) -> Duration {
        return_delay_from_raw(self.mem.u8_at(9))
    }
    fn status_return_level(&self) -> u8 {
        self.mem.u8_at(ab::STATUS_RETURN_LEVEL)
    }
    fn alert(&self) -> bool {
        self.hardware_bits() != 0
    }

    fn power_up(&mut self, ctx: &mut Ctx<'_>) {
        self.now = ctx.now;
        self.last_heard = ctx.now;
        self.watchdog_fired = false;
        for ch in 0..CHANNELS {
            // The encoder counts from wherever the rod is at power-up until it is homed.
            let length = ctx.plant.actuator_state(ch).length_mm;
            self.channels[ch] = Channel {
                zero_mm: length,
                ..Channel::default()
            };
            self.drive(ctx, ch, Drive::Off);
        }
        self.homed = 0;
        self.evaluate_environment(ctx);
        self.control(ctx);
        for ch in 0..CHANNELS {
            self.goal_to_present(ch);
        }
        self.refresh();
    }

    fn heard(&mut self, now: SimTime) {
        self.last_heard = now;
        self.watchdog_fired = false;
    }

    fn tick(&mut self, ctx: &mut Ctx<'_>) {
        self.now = ctx.now;
        self.evaluate_environment(ctx);
        let watchdog = self.mem.u8_at(ab::BUS_WATCHDOG);
        if watchdog != 0
            && !self.watchdog_fired
            && ctx.now.since(self.last_heard) > Duration::from_millis(20 * u64::from(watchdog))
        {
            // Host silent: hold every channel where it is; channels stay enabled.
            self.watchdog_fired = true;
            for ch in 0..CHANNELS {
                self.goal_to_present(ch);
            }
        }
        self.control(ctx);
    }

    fn read(&mut self, ctx: &mut Ctx<'_>, address: u16, out: &mut [u8]) -> Outcome {
        self.now = ctx.now;
        if out.is_empty() {
            // The spec: a length of 0 is an Access Error, like a range past 174.
            return Err(ErrorNumber::AccessError);
        }
        check_read(TABLE_END, address, out.len())?;
        self.refresh();
        let at = usize::from(address);
        out.copy_from_slice(&self.mem[at..at + out.len()]);
        Ok(())
    }

    fn write(&mut self, ctx: &mut Ctx<'_>, address: u16, data: &[u8]) -> Outcome {
        self.now = ctx.now;
        self.check(address, data)?;
        self.apply(ctx, address, data);
        Ok(())
    }

    fn reg_write(&mut self, ctx: &mut Ctx<'_>, address: u16, data: &[u8]) -> Outcome {
        self.now = ctx.now;
        self.check(address, data)?;
        let (a, buf) = self.registered.get_or_insert_with(|| (0, Vec::new()));
        *a = address;
        buf.clear();
        buf.extend_from_slice(data);
        Ok(())
    }

    fn action(&mut self, ctx: &mut Ctx<'_>) -> Outcome {
        self.now = ctx.now;
        let Some((address, data)) = self.registered.take() else {
            return Err(ErrorNumber::InstructionError);
        };
        // "Validated at Reg Write time, applied at Action."
        self.apply(ctx, address, &data);
        Ok(())
    }

    fn reboot(&mut self, ctx: &mut Ctx<'_>) -> Outcome {
        self.reset_area(ab::EEPROM_END, TABLE_END);
        self.latched = 0;
        self.environment = 0;
        self.registered = None;
        self.power_up(ctx);
        Ok(())
    }

    fn factory_reset(&mut self, ctx: &mut Ctx<'_>, option: u8) -> Outcome {
        let keep_id = self.mem.u8_at(7);
        let keep_baud = self.mem.u8_at(8);
        match option {
            0xFF | 0x01 | 0x02 => {}
            _ => return Err(ErrorNumber::DataRangeError),
        }
        self.reset_area(0, ab::EEPROM_END);
        if option != 0xFF {
            self.mem.put(7, 1, i64::from(keep_id));
        }
        if option == 0x02 {
            self.mem.put(8, 1, i64::from(keep_baud));
        }
        self.reboot(ctx)
    }

    fn clear(&mut self, _ctx: &mut Ctx<'_>, _params: &[u8]) -> Outcome {
        Err(ErrorNumber::InstructionError)
    }

    fn inject_hardware_error(&mut self, _ctx: &mut Ctx<'_>, bits: u8) {
        self.latched |= bits;
    }

    fn hardware_error(&self) -> u8 {
        self.hardware_bits()
    }

    fn as_any_mut(&mut self) -> &mut dyn Any {
        self
    }
}
