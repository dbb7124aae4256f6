//! Start-up: bring every configured device up, or refuse with a message saying what and where.
//!
//! [`bring_up`] is generic over the [`Transport`]s, so the daemon (serial ports or the simulated
//! robot) and [`SimEvaluator`](crate::simulation::sim_evaluator::SimEvaluator) share it:
//!
//! 1. ping every servo (with retries), check its model (MX-64 at the coxa joints, MX-106
//!    elsewhere) and log its firmware version; Return Delay Time and Status Return Level;
//! 2. optionally ([`StartupOptions::servo_settings`]) the position gains per joint kind and the
//!    slow-move Profile Velocity;
//! 3. the actuator board (ping, model, limits);
//! 4. the MTi-30 into measurement (the caller opens it: serial or simulated line);
//! 5. torque on by a Sync Write of Torque Enable to the servo IDs — never a broadcast Write, which
//!    would also land on the actuator board's Channel Enable registers at the same address;
//! 6. optionally home the actuators (torque on, so the robot stands), waiting with `wait`.
//!
//! [`move_slowly`] then takes the servos to a pose at the slow Profile Velocity (the daemon's
//! rest pose), and [`Robot::arm_bus_watchdog`] arms the servos' bus watchdog last: once it is armed the
//! control loop's traffic must not stop, or the servos hold still by themselves.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use dyret_firmware_protocol::control_table::mx;

use crate::actuators::{ActuatorBoard, ActuatorError, ChannelSet};
use crate::config::ServoSettings;
use crate::control::servo_bus::{
    broadcast_torque_off, configure_servo, hold_present, profile_velocity_raw, torque,
};
use crate::control::Robot;
use crate::dynamixel::{BusError, DeviceModel, DynamixelBus};
use crate::imu::{ImuSample, Mti30};
use crate::robot::{Calibration, Joint, JointKind, JOINT_COUNT};
use crate::transport::Transport;

/// What start-up does beyond the always-needed steps.
#[derive(Debug, Clone)]
pub struct StartupOptions {
    /// The actuator board's ID.
    pub board_id: u8,
    /// Return Delay Time of every servo.
    pub return_delay: Duration,
    /// Status Return Level of every servo (1: replies to Ping and Read only).
    pub status_return_level: u8,
    /// Gains and the slow-move profile velocity (the daemon); `None` keeps the devices' own
    /// (the simulated evaluator, whose results must not change).
    pub servo_settings: Option<ServoSettings>,
    /// Home the actuators.
    pub home_actuators: bool,
    /// Attempts of each ping before giving up (at least 1).
    pub attempts: u32,
    /// Longest homing, s.
    pub homing_timeout_s: f64,
    /// The e-stop request (SIGUSR1) checked while start-up waits with torque on: when set,
    /// torque goes off by broadcast at once and start-up ends early with
    /// [`Devices::estopped`] (the flag stays set for the control loop to latch).
    pub estop: Option<Arc<AtomicBool>>,
    /// The stop request (SIGTERM/SIGINT) checked at the same waits: when set, start-up turns
    /// torque off and ends with [`StartupError::Interrupted`].
    pub terminate: Option<Arc<AtomicBool>>,
}

impl Default for StartupOptions {
    fn default() -> Self {
        Self {
            board_id: crate::robot::BOARD_ID,
            return_delay: Duration::ZERO,
            status_return_level: 1,
            servo_settings: None,
            home_actuators: false,
            attempts: 3,
            homing_timeout_s: 60.0,
            estop: None,
            terminate: None,
        }
    }
}

/// Why start-up refused to go on: what is missing or wrong, and where.
#[derive(Debug, thiserror::Error)]
pub enum StartupError {
    /// A servo did not answer, answered wrongly, or refused a setting.
    #[error("servo {id} ({joint}) on {port}: {problem}")]
    Servo {
        /// Bus ID.
        id: u8,
        /// Joint name.
        joint: String,
        /// Serial device.
        port: String,
        /// What went wrong.
        problem: String,
    },
    /// The actuator board.
    #[error("actuator board {id} on {port}: {problem}")]
    Board {
        /// Bus ID.
        id: u8,
        /// Serial device.
        port: String,
        /// What went wrong.
        problem: String,
    },
    /// The IMU.
    #[error("IMU on {port}: {problem}")]
    Imu {
        /// Serial device.
        port: String,
        /// What went wrong.
        problem: String,
    },
    /// A bus-wide step (torque on, the slow move).
    #[error("servo bus {port}: {problem}")]
    Bus {
        /// Serial device.
        port: String,
        /// What went wrong.
        problem: String,
    },
    /// SIGTERM/SIGINT arrived during start-up: torque is off, nothing else was done.
    #[error("interrupted by SIGTERM/SIGINT; torque off")]
    Interrupted,
}

/// The model the calibration expects at `joint`.
pub fn expected_model(joint: Joint) -> DeviceModel {
    match joint.kind {
        JointKind::Coxa => DeviceModel::Mx64,
        JointKind::Femur | JointKind::Tibia => DeviceModel::Mx106,
    }
}

fn problem_of(e: &BusError, what: &str) -> String {
    match e {
        BusError::Timeout { .. } => format!("no reply to {what}"),
        other => format!("{what}: {other}"),
    }
}

/// The brought-up devices.
pub struct Devices<S: Transport, I: Transport> {
    /// The robot: servos (torque on), the actuator board and the IMU (measuring).
    pub robot: Robot<S, I>,
    /// An e-stop arrived during start-up: torque is off, the rest of start-up was skipped.
    pub estopped: bool,
}

impl StartupOptions {
    /// Whether an e-stop has been requested.
    pub fn estop_requested(&self) -> bool {
        self.estop
            .as_ref()
            .is_some_and(|f| f.load(Ordering::SeqCst))
    }

    /// Whether a stop (SIGTERM/SIGINT) has been requested.
    pub fn terminate_requested(&self) -> bool {
        self.terminate
            .as_ref()
            .is_some_and(|f| f.load(Ordering::SeqCst))
    }
}

/// Brings the devices up (see the [module docs](self)). `open_imu` opens the MTi-30 into
/// measurement; `wait` lets time pass while the actuators home (sleep on hardware, advance the
/// simulated robot on the sim).
///
/// # Errors
/// The first missing or misbehaving device, as a [`StartupError`] naming it and its port.
pub fn bring_up<S: Transport, I: Transport, E: std::fmt::Display>(
    mut bus: DynamixelBus<S>,
    open_imu: impl FnOnce() -> Result<Mti30<I>, (String, E)>,
    calibration: &Calibration,
    options: &StartupOptions,
    wait: &mut dyn FnMut(Duration),
) -> Result<Devices<S, I>, StartupError> {
    let port = bus.transport().name().to_owned();
    let ids = calibration.servo_ids();
    for (i, &id) in ids.iter().enumerate() {
        let joint = Joint::ALL[i];
        let servo_err = |problem: String| StartupError::Servo {
            id,
            joint: joint.to_string(),
            port: port.clone(),
            problem,
        };
        let mut last = None;
        let mut info = None;
        for _ in 0..options.attempts.max(1) {
            match bus.ping(id) {
                Ok(p) => {
                    info = Some(p);
                    break;
                }
                Err(e) => last = Some(e),
            }
        }
        let Some(info) = info else {
            let problem =
                last.map_or_else(|| "no reply to ping".into(), |e| problem_of(&e, "ping"));
            return Err(servo_err(problem));
        };
        let expected = expected_model(joint);
        if info.model() != expected {
            return Err(servo_err(format!(
                "expected {}, found model number {} ({})",
                expected.name(),
                info.model_number,
                info.model().name()
            )));
        }
        tracing::info!(
            id,
            joint = %joint,
            model = info.model().name(),
            firmware = info.firmware_version,
            "servo found"
        );
        // What the servo answers now (a daemon restarted without a power cycle finds the Status
        // Return Level it set, 1, under which a write gets no reply; the bus must not wait for
        // one) and its Return Delay Time, before anything is written.
        bus.learn_timing(id).map_err(|e| {
            servo_err(problem_of(
                &e,
                "reading its Return Delay Time and Status Return Level",
            ))
        })?;
        configure_servo(
            &mut bus,
            id,
            joint,
            Some(options.return_delay),
            options.status_return_level,
            options.servo_settings.as_ref(),
        )
        .map_err(|(step, e)| servo_err(problem_of(&e, step)))?;
        if let Some(s) = &options.servo_settings {
            bus.write_field(
                id,
                &mx::PROFILE_VELOCITY,
                profile_velocity_raw(s.slow_move_profile_velocity_rpm),
            )
            .map_err(|e| servo_err(problem_of(&e, "setting Profile Velocity")))?;
        }
    }
    let board_err = |problem: String| StartupError::Board {
        id: options.board_id,
        port: port.clone(),
        problem,
    };
    let board = ActuatorBoard::connect(&mut bus, options.board_id).map_err(|e| {
        board_err(match e {
            ActuatorError::Bus(BusError::Timeout { .. }) => "no reply to ping".into(),
            other => other.to_string(),
        })
    })?;
    tracing::info!(id = options.board_id, "actuator board found");
    let mut imu = open_imu().map_err(|(port, e)| StartupError::Imu {
        port,
        problem: e.to_string(),
    })?;
    if let Some(info) = imu.info() {
        tracing::info!(?info, "IMU measuring");
    }
    hold_present(&mut bus, calibration).map_err(|problem| StartupError::Bus {
        port: port.clone(),
        problem: format!("holding the present pose before torque on: {problem}"),
    })?;
    torque(&mut bus, &ids, true).map_err(|e| StartupError::Bus {
        port: port.clone(),
        problem: format!("torque on: {e}"),
    })?;
    // From here on torque is on: any failure turns it off again before reporting.
    match home(&mut bus, &board, &mut imu, options, &port, wait) {
        Ok(estopped) => Ok(Devices {
            robot: Robot::new(bus, imu, board, calibration.clone()),
            estopped,
        }),
        Err(e) => {
            if let Err(off) = torque(&mut bus, &ids, false) {
                tracing::error!(error = %off, "torque off after a failed start-up failed");
            }
            Err(e)
        }
    }
}

/// Homes the actuators if asked, keeping the IMU drained; `Ok(true)` when an e-stop cut it
/// short (torque already off by broadcast).
fn home<S: Transport, I: Transport>(
    bus: &mut DynamixelBus<S>,
    board: &ActuatorBoard,
    imu: &mut Mti30<I>,
    options: &StartupOptions,
    port: &str,
    wait: &mut dyn FnMut(Duration),
) -> Result<bool, StartupError> {
    let board_err = |problem: String| StartupError::Board {
        id: options.board_id,
        port: port.to_owned(),
        problem,
    };
    if options.home_actuators {
        board
            .home(bus, ChannelSet::ALL)
            .map_err(|e| board_err(format!("homing: {e}")))?;
        let mut scratch: Vec<ImuSample> = Vec::with_capacity(256);
        let mut waited_s = 0.0;
        loop {
            if options.estop_requested() {
                tracing::warn!("e-stop during homing: torque off");
                let _ = broadcast_torque_off(bus);
                return Ok(true);
            }
            if options.terminate_requested() {
                // `bring_up` turns torque off on this error.
                tracing::warn!("SIGTERM/SIGINT during homing");
                return Err(StartupError::Interrupted);
            }
            let status = board
                .read_status(bus)
                .map_err(|e| board_err(format!("homing: {e}")))?;
            if let Some(c) = status.stuck().iter().next() {
                return Err(board_err(format!(
                    "actuator {} stuck while homing",
                    c.index()
                )));
            }
            if status.homing().is_empty() && status.homed == ChannelSet::ALL {
                break;
            }
            if waited_s > options.homing_timeout_s {
                return Err(board_err(format!(
                    "actuators still homing after {} s",
                    options.homing_timeout_s
                )));
            }
            wait(Duration::from_millis(100));
            waited_s += 0.1;
            // Keep the IMU stream drained so it is not stale afterwards.
            scratch.clear();
            let _ = imu.poll_samples(&mut scratch);
        }
        tracing::info!(waited_s, "actuators homed");
    }
    Ok(false)
}

/// Moves the servos to `pose_rad` at the slow Profile Velocity already set and waits (ticking
/// `wait` between reads) until every joint is within `tolerance_rad`, the joints stopped short
/// of it (none moved more than [`SETTLED_RAD`] in [`SETTLED_FOR`]: a leg held off its goal by
/// the robot's weight goes no further), or `timeout` passed. Returns whether the pose was
/// reached.
///
/// # Errors
/// A NaN angle or the bus.
pub fn move_slowly<S: Transport, I: Transport>(
    tick: &mut Robot<S, I>,
    pose_rad: &[f64; JOINT_COUNT],
    tolerance_rad: f64,
    timeout: Duration,
    wait: &mut dyn FnMut(Duration),
    stop: &dyn Fn() -> bool,
) -> Result<bool, crate::control::ControlError> {
    tick.write_goals(pose_rad)?;
    let cal = tick.calibration().clone();
    let goals: [f64; JOINT_COUNT] = std::array::from_fn(|i| {
        let joint = Joint::ALL[i];
        cal.rad_to_ticks(joint, pose_rad[i])
            .map(|g| cal.ticks_to_rad(joint, g.ticks))
            .unwrap_or(0.0)
    });
    let mut sensed = crate::control::Sensed::default();
    let step = Duration::from_millis(20);
    let mut waited = Duration::ZERO;
    // Where the joints were when they last moved, and since when they have not.
    let mut still_at: Option<[f64; JOINT_COUNT]> = None;
    let mut still_for = Duration::ZERO;
    loop {
        tick.sense(0.0, &mut sensed);
        let answered = sensed.servos.iter().all(|s| s.answered);
        let q = sensed.record.joint_position_rad;
        let reached = answered
            && q.iter()
                .zip(goals.iter())
                .all(|(q, g)| (q - g).abs() <= tolerance_rad);
        if reached {
            return Ok(true);
        }
        match still_at {
            Some(at) if answered && q.iter().zip(at).all(|(q, a)| (q - a).abs() <= SETTLED_RAD) => {
                if still_for >= SETTLED_FOR {
                    return Ok(false);
                }
            }
            _ => {
                still_at = answered.then_some(q);
                still_for = Duration::ZERO;
            }
        }
        if waited >= timeout || stop() {
            return Ok(false);
        }
        wait(step);
        waited += step;
        still_for += step;
    }
}

/// How little a joint moves in [`SETTLED_FOR`] to count as stopped in [`move_slowly`], rad.
pub const SETTLED_RAD: f64 = 0.002;

/// How long the joints stay within [`SETTLED_RAD`] before [`move_slowly`] gives up on them.
pub const SETTLED_FOR: Duration = Duration::from_millis(500);

/// The calibration flow's servo access on a real bus: torque off by one Sync Write to the
/// servo IDs (never a broadcast Write), Present Position by one Sync Read.
pub struct BusJointReader<'a, S: Transport> {
    /// The bus.
    pub bus: &'a mut DynamixelBus<S>,
    /// The servo IDs, joint order.
    pub ids: [u8; JOINT_COUNT],
}

impl<S: Transport> crate::robot::calibrate::JointReader for BusJointReader<'_, S> {
    type Error = BusError;

    fn torque_off_all(&mut self) -> Result<(), BusError> {
        torque(self.bus, &self.ids, false)
    }

    fn read_positions(
        &mut self,
        ids: &[u8; JOINT_COUNT],
    ) -> Result<[Option<crate::robot::Ticks>; JOINT_COUNT], BusError> {
        let reply = self.bus.sync_read(
            mx::PRESENT_POSITION.address,
            u16::from(mx::PRESENT_POSITION.size),
            ids,
        )?;
        let out: [Option<crate::robot::Ticks>; JOINT_COUNT] =
            std::array::from_fn(|i| match reply.field(ids[i], &mx::PRESENT_POSITION) {
                Some(Ok(v)) => i32::try_from(v).ok().map(crate::robot::Ticks),
                _ => None,
            });
        if out.iter().all(Option::is_none) {
            return Err(BusError::Timeout { id: ids[0] });
        }
        Ok(out)
    }
}
