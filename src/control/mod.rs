//! The control loop's building blocks: the [`Clock`] (wall clock on the robot, [`SimClock`] in
//! simulation) and the [`ControlTick`], the loop's I/O of one tick:
//!
//! 1. [`ControlTick::sense`]: one Sync Read of the servos' state block
//!    (`mx::STATE_BLOCK_ADDRESS`/`LEN`: present position, current, voltage, temperature) and
//!    every IMU sample that arrived ([`Mti30::poll_samples`]), into a [`Sensed`] with the tick's
//!    [`SampleRecord`];
//! 2. [`ControlTick::write_goals`]: goals through [`Calibration::rad_to_ticks`] (clamped to the
//!    calibrated limits) and ONE Sync Write of Goal Position.
//!
//! What to make of what was sensed — the safety rules, the modes, the gait — is the control
//! loop's (`daemon::control_loop`), the one on the robot and in simulation.
//!
//! Nothing allocates in a steady-state tick: the goal and ID arrays are fixed, the IMU buffer is
//! reserved at construction and cleared every tick.

#[cfg(feature = "sim")]
mod sim_clock;

#[cfg(feature = "sim")]
pub use sim_clock::SimClock;

use std::time::{Duration, Instant};

use dyret_firmware_protocol::control_table::mx;

use crate::dynamixel::{BusError, DynamixelBus};
use crate::imu::{ImuError, ImuSample, Mti30};
use crate::robot::{Calibration, ConversionError, Joint, Ticks, JOINT_COUNT};
use crate::supervisor::SampleRecord;
use crate::transport::Transport;

/// Amperes per raw Present Current unit of the MX series (3.36 mA).
const CURRENT_A_PER_RAW: f64 = 0.00336;

/// When the next control tick is due, and waiting for it.
pub trait Clock {
    /// Waits until the next tick is due and returns its time since the clock started, s.
    /// A tick that is already late returns at once (and counts as an overrun).
    fn wait_next_tick(&mut self) -> f64;
    /// Ticks that were already due when [`Clock::wait_next_tick`] was called.
    fn overruns(&self) -> u64;
}

/// The robot's clock: real time, fixed period, sleeping between ticks.
#[derive(Debug)]
pub struct WallClock {
    start: Instant,
    period: Duration,
    ticks: u64,
    overruns: u64,
}

impl WallClock {
    /// A clock ticking every `period`, starting now (the first tick is due at once).
    pub fn new(period: Duration) -> Self {
        Self {
            start: Instant::now(),
            period,
            ticks: 0,
            overruns: 0,
        }
    }
}

impl Clock for WallClock {
    fn wait_next_tick(&mut self) -> f64 {
        let due_of = |ticks: u64| {
            self.period
                .saturating_mul(u32::try_from(ticks).unwrap_or(u32::MAX))
        };
        let mut due = due_of(self.ticks);
        let elapsed = self.start.elapsed();
        if elapsed < due {
            std::thread::sleep(due - elapsed);
        } else if self.ticks > 0 && elapsed > due + self.period / 2 {
            self.overruns += 1;
            if elapsed >= due + self.period && !self.period.is_zero() {
                // Whole periods behind (a stall): skip the missed ticks instead of running the
                // backlog back to back, so the gait gets the real time, not a compressed one.
                let now = elapsed.as_nanos() / self.period.as_nanos();
                self.ticks = u64::try_from(now).unwrap_or(u64::MAX);
                due = due_of(self.ticks);
            }
        }
        self.ticks += 1;
        due.as_secs_f64()
    }

    fn overruns(&self) -> u64 {
        self.overruns
    }
}

/// Why a goal write failed.
#[derive(Debug, thiserror::Error)]
pub enum ControlError {
    /// The bus itself failed (transport, encoding) during the Sync Write.
    #[error("servo bus: {0}")]
    Bus(#[from] BusError),
    /// The gait produced an angle with no nearest allowed value (NaN).
    #[error("goal: {0}")]
    Goal(#[from] ConversionError),
}

/// The latest IMU readings held between samples.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct ImuHeld {
    accel_mps2: [f64; 3],
    gyro_radps: [f64; 3],
    orientation_rad: [f64; 3],
    tilt_rad: f64,
}

/// Tilt of the sensor's z axis from vertical for orientation quaternion (w, x, y, z), rad.
fn tilt_of(q: [f64; 4]) -> f64 {
    let [_, x, y, _] = q;
    (1.0 - 2.0 * (x * x + y * y)).clamp(-1.0, 1.0).acos()
}

/// One control tick over a servo bus and an IMU (see the [module docs](self)).
pub struct ControlTick<S: Transport, I: Transport> {
    /// The servo bus (public for bring-up and the actuator board, which share it).
    pub bus: DynamixelBus<S>,
    /// The IMU, measuring.
    pub imu: Mti30<I>,
    calibration: Calibration,
    ids: [u8; JOINT_COUNT],
    goals: [(u8, i64); JOINT_COUNT],
    imu_buf: Vec<ImuSample>,
    held: ImuHeld,
    clamped_goals: u64,
}

impl<S: Transport, I: Transport> ControlTick<S, I> {
    /// A tick over `bus` (servos as the calibration's IDs) and a measuring `imu`.
    pub fn new(bus: DynamixelBus<S>, imu: Mti30<I>, calibration: Calibration) -> Self {
        let ids = calibration.servo_ids();
        Self {
            bus,
            imu,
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
}

/// One servo's part of a [`ControlTick::sense`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ServoReading {
    /// A well-formed status with the state block arrived (possibly with the alert bit).
    pub answered: bool,
    /// The alert bit was set (a hardware fault).
    pub alert: bool,
    /// Hardware Error Status bits read after an alert (0 if unknown).
    pub hardware_error: u8,
    /// Present input voltage, V.
    pub voltage_v: f64,
    /// Present position, ticks.
    pub position_ticks: Ticks,
    /// Why no data arrived (timeout, corrupt reply), if so.
    pub failure: Option<String>,
}

/// What one [`ControlTick::sense`] found.
#[derive(Debug)]
pub struct Sensed {
    /// Positions, currents, temperatures and IMU readings (zero for a servo that failed).
    pub record: SampleRecord,
    /// Per servo, joint order.
    pub servos: [ServoReading; JOINT_COUNT],
    /// The whole Sync Read failed (transport, encoding).
    pub bus_error: Option<String>,
    /// The IMU stream failed or is stale.
    pub imu_error: Option<ImuError>,
    /// IMU samples that arrived.
    pub imu_samples: usize,
    /// Trunk tilt from the latest IMU orientation, rad.
    pub tilt_rad: f64,
}

impl Default for Sensed {
    fn default() -> Self {
        Self {
            record: SampleRecord::zeroed(0.0),
            servos: Default::default(),
            bus_error: None,
            imu_error: None,
            imu_samples: 0,
            tilt_rad: 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tilt_of_level_and_tipped() {
        assert!(tilt_of([1.0, 0.0, 0.0, 0.0]).abs() < 1e-12);
        let h = std::f64::consts::FRAC_PI_4;
        // 90° about x.
        let q = [h.cos(), h.sin(), 0.0, 0.0];
        assert!((tilt_of(q) - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        // Yaw alone is no tilt.
        let q = [h.cos(), 0.0, 0.0, h.sin()];
        assert!(tilt_of(q).abs() < 1e-9);
    }
}
