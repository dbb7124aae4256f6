//! The [`Robot`] facade: the servo bus, the actuator board, the IMU and the calibration, owned
//! together after start-up. Everything the control loop (and the self-test) does to the devices
//! goes through it — one control tick's I/O and the rest:
//!
//! 1. [`Robot::sense`]: one Sync Read of the servos' state block
//!    (`mx::STATE_BLOCK_ADDRESS`/`LEN`: present position, current, voltage, temperature) and
//!    every IMU sample that arrived ([`Mti30::poll_samples`]), into a [`Sensed`] with the tick's
//!    [`SampleRecord`];
//! 2. [`Robot::write_goals`]: goals through [`Calibration::rad_to_ticks`] (clamped to the
//!    calibrated limits) and ONE Sync Write of Goal Position;
//! 3. torque, Profile Velocity, the Bus Watchdog, reboots and re-configuration, the actuator
//!    board's lengths, homing and status.
//!
//! Nothing allocates in a steady-state tick: the goal and ID arrays are fixed, the IMU buffer is
//! reserved at construction and cleared every tick.

use std::time::Duration;

use dyret_firmware_protocol::control_table::mx;

use super::servo_bus;
use super::{ControlError, Sensed, ServoReading};
use crate::actuators::{ActuatorBoard, ActuatorError, BoardStatus, ChannelSet};
use crate::config::ServoSettings;
use crate::dynamixel::{BusError, BusStats, DynamixelBus};
use crate::imu::{ImuError, ImuSample, Mti30};
use crate::robot::{Calibration, Joint, Ticks, JOINT_COUNT};
use crate::supervisor::SampleRecord;
use crate::transport::Transport;

/// Amperes per raw Present Current unit of the MX series (3.36 mA).
const CURRENT_A_PER_RAW: f64 = 0.00336;

/// The latest IMU readings held between samples.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct ImuHeld {
    accel_mps2: [f64; 3],
    gyro_radps: [f64; 3],
    orientation_rad: [f64; 3],
    tilt_rad: f64,
}

/// Tilt of the sensor's z axis from vertical for orientation quaternion (w, x, y, z), rad.
pub(super) fn tilt_of(q: [f64; 4]) -> f64 {
    let [_, x, y, _] = q;
    (1.0 - 2.0 * (x * x + y * y)).clamp(-1.0, 1.0).acos()
}

/// The brought-up robot (see the [module docs](self)): the only owner and writer of its bus.
pub struct Robot<S: Transport, I: Transport> {
    bus: DynamixelBus<S>,
    imu: Mti30<I>,
    board: ActuatorBoard,
    calibration: Calibration,
    ids: [u8; JOINT_COUNT],
    goals: [(u8, i64); JOINT_COUNT],
    imu_buf: Vec<ImuSample>,
    held: ImuHeld,
    clamped_goals: u64,
}

impl<S: Transport, I: Transport> Robot<S, I> {
    /// The robot over a brought-up `bus` (servos as the calibration's IDs, and the actuator
    /// `board`) and a measuring `imu`.
    pub fn new(
        bus: DynamixelBus<S>,
        imu: Mti30<I>,
        board: ActuatorBoard,
        calibration: Calibration,
    ) -> Self {
        let ids = calibration.servo_ids();
        Self {
            bus,
            imu,
            board,
            goals: ids.map(|id| (id, 2048)),
            ids,
            calibration,
            imu_buf: Vec::with_capacity(256),
            held: ImuHeld::default(),
            clamped_goals: 0,
        }
    }

    /// The calibration in use.
    pub fn calibration(&self) -> &Calibration {
        &self.calibration
    }

    /// The servo IDs, joint order.
    pub fn servo_ids(&self) -> [u8; JOINT_COUNT] {
        self.ids
    }

    /// Goals that had to be clamped to the calibrated limits so far.
    pub fn clamped_goals(&self) -> u64 {
        self.clamped_goals
    }

    /// Drops IMU samples that arrived while nobody ticked (e.g. after a reset).
    ///
    /// # Errors
    /// As [`Mti30::poll_samples`].
    pub fn drain_imu(&mut self) -> Result<(), ImuError> {
        self.imu_buf.clear();
        let r = self.imu.poll_samples(&mut self.imu_buf);
        self.absorb_imu();
        r.map(|_| ())
    }

    fn absorb_imu(&mut self) {
        if let Some(s) = self.imu_buf.last() {
            self.held = ImuHeld {
                accel_mps2: s.acceleration_m_s2,
                gyro_radps: s.rate_of_turn_rad_s,
                orientation_rad: [s.roll_rad, s.pitch_rad, s.yaw_rad],
                tilt_rad: tilt_of(s.quaternion),
            };
        }
        self.imu_buf.clear();
    }

    /// Sync Write of the goals for `angles_rad` (each through [`Calibration::rad_to_ticks`]).
    ///
    /// # Errors
    /// A NaN angle (nothing is written) or the bus.
    pub fn write_goals(&mut self, angles_rad: &[f64; JOINT_COUNT]) -> Result<(), ControlError> {
        // All twelve converted before any is kept: a NaN leaves the last written goals intact.
        let mut goals = self.goals;
        let mut clamped = 0;
        for (i, &rad) in angles_rad.iter().enumerate() {
            let goal = self.calibration.rad_to_ticks(Joint::ALL[i], rad)?;
            clamped += u64::from(goal.clamped);
            goals[i] = (self.ids[i], i64::from(goal.ticks.0));
        }
        self.bus.sync_write_field(&mx::GOAL_POSITION, &goals)?;
        self.goals = goals;
        self.clamped_goals += clamped;
        Ok(())
    }

    /// Steps 1 and 2 of a tick without judging them: one Sync Read of the state block and every
    /// IMU sample that arrived, into `sensed` (its record, per-servo readings and the IMU's
    /// result). Nothing allocates unless a device fails (the failure's text).
    pub fn sense(&mut self, t_s: f64, sensed: &mut Sensed) {
        sensed.record = SampleRecord::zeroed(t_s);
        sensed.bus_error = None;
        match self
            .bus
            .sync_read(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &self.ids)
        {
            Ok(reply) => {
                for (i, &id) in self.ids.iter().enumerate() {
                    let s = &mut sensed.servos[i];
                    *s = ServoReading::default();
                    let data = match reply.get(id) {
                        Some(Ok(data)) => Some(data),
                        Some(Err(BusError::HardwareAlert { bits, .. })) => {
                            s.alert = true;
                            s.hardware_error = bits.unwrap_or(0);
                            reply.raw_data(id)
                        }
                        Some(Err(e)) => {
                            s.failure = Some(e.to_string());
                            None
                        }
                        None => {
                            s.failure = Some("no reply".into());
                            None
                        }
                    };
                    let Some(data) = data else { continue };
                    let at = mx::STATE_BLOCK_ADDRESS;
                    let get =
                        |f: &dyret_firmware_protocol::control_table::Field| f.decode_in(at, data);
                    let (Some(position), Some(current), Some(voltage), Some(temperature)) = (
                        get(&mx::PRESENT_POSITION),
                        get(&mx::PRESENT_CURRENT),
                        get(&mx::PRESENT_INPUT_VOLTAGE),
                        get(&mx::PRESENT_TEMPERATURE),
                    ) else {
                        s.failure = Some("short state block".into());
                        continue;
                    };
                    s.answered = true;
                    s.position_ticks = Ticks(i32::try_from(position).unwrap_or(i32::MAX));
                    s.voltage_v = voltage as f64 * 0.1;
                    sensed.record.joint_position_rad[i] = self
                        .calibration
                        .ticks_to_rad(Joint::ALL[i], s.position_ticks);
                    sensed.record.joint_current_a[i] = current as f64 * CURRENT_A_PER_RAW;
                    sensed.record.joint_temperature_c[i] = temperature as f64;
                }
            }
            Err(e) => {
                for s in &mut sensed.servos {
                    *s = ServoReading::default();
                }
                sensed.bus_error = Some(e.to_string());
            }
        }
        let imu = self.imu.poll_samples(&mut self.imu_buf);
        sensed.imu_samples = self.imu_buf.len();
        self.absorb_imu();
        sensed.imu_error = imu.err();
        sensed.record.accel_mps2 = self.held.accel_mps2;
        sensed.record.gyro_radps = self.held.gyro_radps;
        sensed.record.orientation_rad = self.held.orientation_rad;
        sensed.tilt_rad = self.held.tilt_rad;
    }

    /// The goals of the last Sync Write, ticks (joint order).
    pub fn last_goal_ticks(&self) -> [Ticks; JOINT_COUNT] {
        self.goals.map(|(_, t)| {
            Ticks(i32::try_from(t).unwrap_or(crate::robot::calibration::NOMINAL_ZERO_TICKS))
        })
    }

    /// The goals of the last Sync Write as angles, rad.
    pub fn last_goal_rad(&self) -> [f64; JOINT_COUNT] {
        let ticks = self.last_goal_ticks();
        std::array::from_fn(|i| self.calibration.ticks_to_rad(Joint::ALL[i], ticks[i]))
    }

    /// The servo port's name (for messages).
    pub fn port_name(&self) -> &str {
        self.bus.transport().name()
    }

    /// The bus client's counters (bytes and packets on the wire).
    pub fn bus_stats(&self) -> BusStats {
        self.bus.stats()
    }

    /// The actuator board.
    pub fn board(&self) -> &ActuatorBoard {
        &self.board
    }

    /// Torque on or off on every servo by one Sync Write to their IDs (never a broadcast Write:
    /// Torque Enable's address is also the actuator board's Channel Enable).
    ///
    /// # Errors
    /// The bus.
    pub fn torque(&mut self, on: bool) -> Result<(), BusError> {
        servo_bus::torque(&mut self.bus, &self.ids, on)
    }

    /// The e-stop's write: Torque Enable 0 by broadcast, done once the bytes are on the wire
    /// (it also clears the board's first Channel Enable).
    ///
    /// # Errors
    /// The bus.
    pub fn torque_off_everywhere(&mut self) -> Result<(), BusError> {
        servo_bus::broadcast_torque_off(&mut self.bus)
    }

    /// Torque Enable of every servo, joint order (`None`: no answer).
    ///
    /// # Errors
    /// The bus as a whole.
    pub fn torque_enabled(&mut self) -> Result<[Option<bool>; JOINT_COUNT], BusError> {
        let ids = self.ids;
        let reply = self.bus.sync_read(
            mx::TORQUE_ENABLE.address,
            u16::from(mx::TORQUE_ENABLE.size),
            &ids,
        )?;
        Ok(std::array::from_fn(|i| {
            match reply.field(ids[i], &mx::TORQUE_ENABLE) {
                Some(Ok(v)) => Some(v != 0),
                _ => None,
            }
        }))
    }

    /// Profile Velocity of every servo, rpm (0 = unlimited), one Sync Write.
    ///
    /// # Errors
    /// The bus.
    pub fn set_profile_velocity(&mut self, rpm: f64) -> Result<(), BusError> {
        servo_bus::set_profile_velocity(&mut self.bus, &self.ids, rpm)
    }

    /// Arms (0 ms: disarms) every servo's Bus Watchdog, one Sync Write.
    ///
    /// # Errors
    /// The bus.
    pub fn arm_bus_watchdog(&mut self, watchdog_ms: u32) -> Result<(), BusError> {
        servo_bus::arm_bus_watchdog(&mut self.bus, &self.ids, watchdog_ms)
    }

    /// The servos whose Bus Watchdog tripped (they stopped and ignore goals).
    ///
    /// # Errors
    /// The bus as a whole.
    pub fn tripped_bus_watchdogs(&mut self) -> Result<Vec<u8>, BusError> {
        servo_bus::tripped_bus_watchdogs(&mut self.bus, &self.ids)
    }

    /// Clears a tripped Bus Watchdog and arms it again.
    ///
    /// # Errors
    /// The bus.
    pub fn rearm_bus_watchdog(&mut self, watchdog_ms: u32) -> Result<(), BusError> {
        servo_bus::rearm_bus_watchdog(&mut self.bus, &self.ids, watchdog_ms)
    }

    /// Reboots servo `id` (clears its hardware alert; its RAM settings are lost).
    ///
    /// # Errors
    /// The bus.
    pub fn reboot(&mut self, id: u8) -> Result<(), BusError> {
        self.bus.reboot(id)
    }

    /// Applies the per-servo settings of `settings` (Status Return Level, position gains and,
    /// with `return_delay`, Return Delay Time — EEPROM, kept over a reboot) to the servo of
    /// `joint`, as start-up does.
    ///
    /// # Errors
    /// The step that failed (its control-table name) and the bus error.
    pub fn configure_servo(
        &mut self,
        joint: Joint,
        settings: &ServoSettings,
        return_delay: bool,
    ) -> Result<(), (&'static str, BusError)> {
        servo_bus::configure_servo(
            &mut self.bus,
            self.ids[joint.index()],
            joint,
            return_delay.then(|| Duration::from_micros(u64::from(settings.return_delay_us))),
            settings.status_return_level,
            Some(settings),
        )
    }

    /// Caps every servo's drive at `fraction` (0–1) of its PWM Limit by one Sync Write of Goal
    /// PWM — in position mode the cap on its torque; 1 lifts the cap.
    ///
    /// # Errors
    /// The bus (reading the PWM Limits, or the write).
    pub fn limit_drive(&mut self, fraction: f64) -> Result<(), BusError> {
        let ids = self.ids;
        let reply =
            self.bus
                .sync_read(mx::PWM_LIMIT.address, u16::from(mx::PWM_LIMIT.size), &ids)?;
        let mut goals = [(0u8, 0i64); JOINT_COUNT];
        for (i, &id) in ids.iter().enumerate() {
            // A servo without a readable limit fails the whole write (its error is the reply's).
            let Some(Ok(limit)) = reply.field(id, &mx::PWM_LIMIT) else {
                return Err(BusError::Timeout { id });
            };
            let f = if fraction.is_finite() {
                fraction.clamp(0.0, 1.0)
            } else {
                0.0
            };
            goals[i] = (id, (limit as f64 * f).round() as i64);
        }
        self.bus.sync_write_field(&mx::GOAL_PWM, &goals)
    }

    /// Status Return Level of servo `id` alone (0: it answers nothing but Ping — how the
    /// self-test silences a servo on purpose).
    ///
    /// # Errors
    /// The bus.
    pub fn set_status_return_level(&mut self, id: u8, level: u8) -> Result<(), BusError> {
        self.bus.set_status_return_level(id, level)
    }

    /// Channel Enable of every actuator channel.
    ///
    /// # Errors
    /// The bus or the board.
    pub fn enable_actuators(&mut self, on: bool) -> Result<(), ActuatorError> {
        self.board.enable(&mut self.bus, ChannelSet::ALL, on)
    }

    /// Goal lengths of the eight actuator channels, mm (within the board's limits).
    ///
    /// # Errors
    /// The bus or the board (a length outside its limits).
    pub fn set_leg_lengths_mm(&mut self, mm: &[f64; 8]) -> Result<(), ActuatorError> {
        self.board.set_lengths_mm(&mut self.bus, mm)
    }

    /// Starts homing every actuator channel.
    ///
    /// # Errors
    /// The bus or the board.
    pub fn home_actuators(&mut self) -> Result<(), ActuatorError> {
        self.board.home(&mut self.bus, ChannelSet::ALL)
    }

    /// The actuator board's status block.
    ///
    /// # Errors
    /// The bus or the board.
    pub fn read_board_status(&mut self) -> Result<BoardStatus, ActuatorError> {
        self.board.read_status(&mut self.bus)
    }
}
