//! The one control loop — on the daemon's own thread, or stepped tick by tick by the in-process
//! simulated robot: fixed rate, one Sync Read + one Sync Write per tick
//! ([`Robot::sense`] / [`Robot::write_goals`]), safety every tick, commands from a
//! bounded channel, a status snapshot and events for everyone else.
//!
//! Per tick:
//! 1. wait for the tick ([`LoopClock`]: wall clock, or the simulated clock paced to X × wall time);
//! 2. pending [`Command`]s, each acknowledged with this tick's number;
//! 3. the e-stop flags (socket, SIGUSR1), after the commands so a torque-on queued in the same
//!    tick cannot undo it: if set, a broadcast Torque Enable 0 in this tick;
//! 4. sense (Sync Read, IMU) and [`Safety::check`]; a fault stops the walk in a safe state (hold the
//!    goals; torque off on a fall or overheating);
//! 5. the goals of the present mode (rest pose, held pose, gait, or the present positions while
//!    torque is off) in ONE Sync Write, clamped to the calibrated limits;
//! 6. timing statistics, status snapshot, events.
//!
//! Mode changes that need other writes (torque on/off by Sync Write to the 12 IDs, Profile
//! Velocity for slow moves) happen in the tick that handles the command or the fault.
//!
//! An experiment's evaluations (driven by
//! [`DaemonEvaluator`](super::evaluator::DaemonEvaluator)) are *jobs* of the loop, each answered
//! on its own channel when it ends, so the loop never blocks:
//! - [`Command::PrepareEvaluation`]: wait (a few seconds at most) for a transient fault to
//!   clear, set the leg lengths and wait until the actuators stop, move slowly to the gait's
//!   start pose, hold it;
//! - [`Command::RunEvaluation`]: on the simulator reset the physics world to the start pose (the
//!   operator's "continue" at the reset prompt stands for the human resetting the robot), hold
//!   it for [`SETTLE_S`], walk until the ground truth says the distance is walked (when it is
//!   the position source) or the timeout; the samples (with ground-truth forward/lateral on the
//!   sim) or the safety fault, as an [`EvalFault`], go back on the channel;
//! - [`Command::CoolDown`], [`Command::RestartServos`], [`Command::RehomeActuators`]: the
//!   operator's maintenance actions.
//!
//! Its parts: [`clock`] (the loop's clock), [`commands`] (what it is asked, the channel, the
//! shared snapshot), `apply` (a command's handling), `jobs` (the jobs, a tick at a time); the
//! modes, safety reactions, goals and the status are here.

mod apply;
pub mod clock;
pub mod commands;
mod jobs;

pub use clock::{LoopClock, SimSpeed, TickTime};
pub use commands::{
    command_channel, send_command, Command, CommandReceiver, CommandSender, Envelope,
    EvaluationDone, EvaluationEnd, JobDone, Shared, ACK_TIMEOUT, COMMAND_QUEUE,
};

use std::sync::atomic::Ordering;

use crossbeam_channel::TryRecvError;
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::api::{
    ApiError, ErrorKind, Event, FaultKind, ImuStatus, RobotState, ServoStatus, StatusReport,
    WalkStatus,
};

use super::fault::Fault;
use super::safety::{Finding, Safety};
use super::timing::TimingStats;
use crate::actuators::ChannelSet;
use crate::config::DaemonConfig;
use crate::control::{Robot, Sensed};
use crate::gait::{Complexity, Gait, JointTargets};
use crate::robot::{Joint, JOINT_COUNT};
use crate::supervisor::sample::BodyPose;
use crate::supervisor::{EvalFault, SampleRecord};
use crate::transport::Transport;

/// Holding the start pose before an evaluation's walk (after the reset), s.
pub const SETTLE_S: f64 = 0.5;

/// After the simulated world is reset: how long a tilt is not a fall, s (the IMU's latest
/// sample may be from before the reset).
pub const FALL_GRACE_S: f64 = 0.2;

/// Longest wait in [`Command::PrepareEvaluation`] for an active fault to clear, s (loop time).
pub const PREPARE_FAULT_WAIT_S: f64 = 3.0;

/// Longest slow move to the start pose, s (loop time).
pub const PREPARE_POSE_S: f64 = 5.0;

/// After [`Command::RestartServos`]: time for the servos to boot before they are configured, s.
pub const REBOOT_WAIT_S: f64 = 0.5;

/// Longest homing of the actuators, s (loop time; the longest stroke at 1 mm/s with a margin).
pub const HOMING_TIMEOUT_S: f64 = 150.0;

/// Longest wait for the actuators to reach an evaluation's leg lengths, s (loop time; the
/// longest stroke at 1 mm/s with a margin, as for homing).
pub const LENGTH_CHANGE_TIMEOUT_S: f64 = HOMING_TIMEOUT_S;

/// How long a change of leg lengths from `from` (the last lengths read, if any) to `to` may
/// take, s: the longest move at the actuators' speed, half as long again and 10 s more, at most
/// [`LENGTH_CHANGE_TIMEOUT_S`]. Unknown present lengths count as the full stroke.
pub fn length_change_deadline_s(from: Option<&[f64]>, to: &[f64; 8]) -> f64 {
    let longest_mm = match from {
        Some(from) if from.len() == to.len() => from
            .iter()
            .zip(to)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max),
        _ => crate::robot::calibration::TIBIA_STROKE_MM,
    };
    (longest_mm / crate::robot::ACTUATOR_SPEED_MM_S * 1.5 + 10.0).min(LENGTH_CHANGE_TIMEOUT_S)
}

/// A walk's sample of this tick: what was sensed, at walk time `t_s`, with the ground truth's body
/// pose and forward/lateral position from the walk's start where there is a ground truth.
fn walk_sample(
    sensed: &Sensed,
    t_s: f64,
    start_pose: Option<BodyPose>,
    truth: &Option<GroundTruth>,
) -> SampleRecord {
    let mut r = sensed.record.clone();
    r.time_s = t_s;
    if let Some(start) = start_pose {
        if let Some(p) = truth.as_ref().and_then(|f| f()) {
            let (f, l) = SampleRecord::forward_lateral(&start, &p);
            r.forward_m = Some(f);
            r.lateral_m = Some(l);
            r.body_pose = Some(p);
        }
    }
    r
}

/// The rest pose: the default gait (all genes 0.5, complexity 0) at t = 0, legs under the body.
pub fn rest_pose_rad() -> [f64; JOINT_COUNT] {
    let genes = [0.5; crate::gait::params::GAIT_GENES];
    match Complexity::new(0.0).and_then(|c| Gait::from_genes(&genes, c)) {
        Ok(gait) => {
            let mut t = JointTargets::default();
            gait.targets(0.0, &mut t);
            t.joints_rad
        }
        Err(_) => [0.0; JOINT_COUNT],
    }
}

#[derive(Debug)]
enum Mode {
    Idle,
    Resting,
    Holding,
    Walking(Box<Walk>),
    CoolingDown,
    Estopped,
    Faulted,
}

#[derive(Debug)]
struct Walk {
    gait: Gait,
    complexity: f64,
    duration_s: f64,
    /// The tick at which the gait's t = 0 is (after the approach). Walk time is counted in
    /// whole ticks from it, so it is the same however long the loop ran before.
    t0_tick: Option<u64>,
    /// The approach (or an evaluation's settling) ends at this tick at the latest.
    approach_until_tick: u64,
    /// The trunk's pose at t = 0 (forward is its heading), by the position source.
    start_pose: Option<BodyPose>,
    samples: Vec<SampleRecord>,
    /// An experiment's evaluation.
    eval: Option<EvalRun>,
}

#[derive(Debug)]
struct EvalRun {
    /// End at this forward distance (ground truth), m.
    distance_m: Option<f64>,
    label: String,
    done: EvaluationDone,
}

#[derive(Debug)]
enum JobKind {
    Prepare {
        start_rad: [f64; JOINT_COUNT],
        lengths: bool,
        /// When waiting for the leg lengths gives up (a stuck actuator or a silent board).
        lengths_until_s: f64,
        clear_until_s: f64,
        pose_until_s: Option<f64>,
    },
    CoolDown,
    Restart {
        at_s: f64,
    },
    Rehome {
        until_s: f64,
    },
}

#[derive(Debug)]
struct Job {
    kind: JobKind,
    done: JobDone,
}

impl Mode {
    fn state(&self) -> RobotState {
        match self {
            Mode::Idle => RobotState::Idle,
            Mode::Resting => RobotState::Resting,
            Mode::Holding => RobotState::Holding,
            Mode::Walking(_) => RobotState::Walking,
            Mode::CoolingDown => RobotState::CoolingDown,
            Mode::Estopped => RobotState::Estopped,
            Mode::Faulted => RobotState::Faulted,
        }
    }
    fn torque_on(&self) -> bool {
        matches!(self, Mode::Resting | Mode::Holding | Mode::Walking(_))
    }
}

/// `ticks` periods in seconds, computed in integer nanoseconds so that a walk's time is the
/// same bits however long the loop ran before it.
fn ticks_to_s(period: Duration, ticks: u64) -> f64 {
    let ns = period.as_nanos().saturating_mul(u128::from(ticks));
    Duration::from_nanos(u64::try_from(ns).unwrap_or(u64::MAX)).as_secs_f64()
}

/// The trunk's pose by the position source, when the backend has one per tick (the
/// simulator's ground truth).
pub type GroundTruth = Box<dyn Fn() -> Option<BodyPose> + Send>;

/// Puts the robot at a pose (joint angles, rad), upright on the ground, when the backend can
/// (the simulator: `PhysicsPlant::reset_to`). What a person resetting the robot does.
pub type WorldReset = Box<dyn Fn(&[f64; JOINT_COUNT], ResetFor) + Send>;

/// Why the world is reset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResetFor {
    /// A fallen (or sunk) robot stood up before an evaluation is prepared.
    StandUp,
    /// The start of an evaluation: the canonical state it starts from, its randomness seeded
    /// by `seed` (the evaluation's key).
    Evaluation {
        /// The evaluation's seed.
        seed: u64,
    },
}

/// The running loop (see the [module docs](self)).
pub struct ControlLoop<S: Transport, I: Transport> {
    robot: Robot<S, I>,
    clock: LoopClock,
    config: DaemonConfig,
    backend: &'static str,
    ids: [u8; JOINT_COUNT],
    mode: Mode,
    reason: Option<String>,
    safety: Safety,
    stats: TimingStats,
    shared: Arc<Shared>,
    events: tokio::sync::broadcast::Sender<Event>,
    commands: CommandReceiver,
    truth: Option<GroundTruth>,
    sensed: Sensed,
    findings: Vec<Finding>,
    hold_rad: [f64; JOINT_COUNT],
    rest_rad: [f64; JOINT_COUNT],
    tick_no: u64,
    imu_samples: u64,
    last_imu_t_s: f64,
    lengths_moving: bool,
    /// The channels the last board status saw moving or homing.
    moving_channels: ChannelSet,
    /// Why the last board status read failed (`None`: it succeeded).
    board_read_error: Option<String>,
    actuator_mm: Option<Vec<f64>>,
    now_s: f64,
    /// A torque-off (e-stop or fault) whose write failed: retried by broadcast every tick.
    torque_off_pending: bool,
    /// An e-stop whose broadcast has not gone out yet (its request is still waiting).
    estop_unconfirmed: bool,
    job: Option<Job>,
    world_reset: Option<WorldReset>,
    /// Until this tick a fall is not a fault: the world was just reset and the latest IMU
    /// sample may still be from before.
    fall_grace_until_tick: u64,
    /// The tick from which the periodic reads (board status, bus watchdog) are counted: an
    /// evaluation's start, so its bus traffic is the same whatever ran before it.
    phase_tick: u64,
    /// The control period.
    period: Duration,
    /// The previous tick's loop time (the gap to it may have tripped the bus watchdog).
    prev_tick_t_s: Option<f64>,
}

/// Ticks between two reads of the servos' Bus Watchdog when no gap in the loop called for one
/// (a trip for another reason is found within a second at 100 Hz).
const WATCHDOG_CHECK_EVERY_TICKS: u64 = 100;

impl<S: Transport, I: Transport> ControlLoop<S, I> {
    /// A loop over brought-up devices, starting in the rest pose (torque on).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        robot: Robot<S, I>,
        clock: LoopClock,
        config: DaemonConfig,
        backend: &'static str,
        shared: Arc<Shared>,
        events: tokio::sync::broadcast::Sender<Event>,
        commands: CommandReceiver,
        truth: Option<GroundTruth>,
    ) -> Self {
        let ids = robot.servo_ids();
        let rest = rest_pose_rad();
        let period = config.control.period();
        let lp = Self {
            safety: Safety::new(config.limits.clone(), ids),
            stats: TimingStats::new(f64::from(config.control.loop_rate_hz)),
            robot,
            clock,
            config,
            backend,
            ids,
            mode: Mode::Resting,
            reason: Some("start-up".into()),
            shared,
            events,
            commands,
            truth,
            sensed: Sensed::default(),
            findings: Vec::with_capacity(8),
            hold_rad: rest,
            rest_rad: rest,
            tick_no: 0,
            prev_tick_t_s: None,
            imu_samples: 0,
            last_imu_t_s: 0.0,
            lengths_moving: false,
            moving_channels: ChannelSet::NONE,
            board_read_error: None,
            actuator_mm: None,
            now_s: 0.0,
            torque_off_pending: false,
            estop_unconfirmed: false,
            job: None,
            world_reset: None,
            fall_grace_until_tick: 0,
            phase_tick: 0,
            period,
        };
        // The snapshot says Resting from the start, whoever steps the loop.
        lp.publish();
        lp
    }

    /// `s` seconds in whole control ticks (rounded).
    fn ticks_of(&self, s: f64) -> u64 {
        (s / self.period.as_secs_f64()).round() as u64
    }

    /// With a way to reset the (simulated) world before an evaluation.
    pub fn with_world_reset(mut self, reset: Option<WorldReset>) -> Self {
        self.world_reset = reset;
        self
    }

    /// Why an evaluation cannot start while cooling down: the overheating fault, or (an
    /// operator's cool-down) the hottest servo.
    fn cooling_fault(&self) -> EvalFault {
        if let Some(f @ Fault::Overheated { .. }) = self.safety.active_fault() {
            return f.to_eval_fault();
        }
        let (i, t) = self
            .sensed
            .record
            .joint_temperature_c
            .iter()
            .copied()
            .enumerate()
            .fold((0, f64::MIN), |a, (i, t)| if t > a.1 { (i, t) } else { a });
        EvalFault::Overheated {
            joint: self.ids[i],
            temperature_c: t,
        }
    }

    /// The first active safety fault, as an evaluation fault.
    fn active_fault(&self) -> Option<EvalFault> {
        self.safety.active_fault().map(Fault::to_eval_fault)
    }

    /// Ends the running job (if any) with `result`.
    fn end_job(&mut self, result: Result<(), EvalFault>) {
        if let Some(job) = self.job.take() {
            let _ = job.done.try_send(result);
        }
    }

    /// The start pose of `gait` (its angles at t = 0), clamped to the calibrated limits as every
    /// goal is.
    fn start_pose(&self, gait: &Gait) -> [f64; JOINT_COUNT] {
        let mut targets = JointTargets::default();
        gait.targets(0.0, &mut targets);
        let cal = self.robot.calibration();
        std::array::from_fn(|i| {
            let joint = Joint::ALL[i];
            match cal.rad_to_ticks(joint, targets.joints_rad[i]) {
                Ok(goal) => cal.ticks_to_rad(joint, goal.ticks),
                Err(_) => self.rest_rad[i],
            }
        })
    }

    fn emit(&self, event: Event) {
        // No subscriber is fine.
        let _ = self.events.send(event);
    }

    fn set_mode(&mut self, mode: Mode, reason: &str) {
        let from = self.mode.state();
        self.mode = mode;
        self.reason = Some(reason.to_owned());
        let to = self.mode.state();
        if from != to {
            tracing::info!(?from, ?to, reason, tick = self.tick_no, "state");
            self.emit(Event::State {
                from,
                to,
                reason: reason.to_owned(),
                tick: self.tick_no,
            });
        }
        self.publish();
    }

    fn torque(&mut self, on: bool) {
        if let Err(e) = self.robot.torque(on) {
            tracing::warn!(error = %e, on, "torque write failed");
            if !on {
                // Never report torque off without it: retry (by broadcast) every tick.
                self.torque_off_pending = true;
            }
        } else if !on {
            self.torque_off_pending = false;
        }
    }

    /// Broadcast Torque Enable 0: every servo (and the board's channel 0, which is safe).
    fn broadcast_torque_off(&mut self) -> bool {
        match self.robot.torque_off_everywhere() {
            Ok(()) => {
                self.torque_off_pending = false;
                true
            }
            Err(e) => {
                tracing::error!(error = %e, "torque-off broadcast failed; retrying every tick");
                self.torque_off_pending = true;
                false
            }
        }
    }

    fn profile(&mut self, slow: bool) {
        let s = &self.config.servo_settings;
        let rpm = if slow {
            s.slow_move_profile_velocity_rpm
        } else {
            s.walking_profile_velocity_rpm
        };
        if let Err(e) = self.robot.set_profile_velocity(rpm) {
            tracing::warn!(error = %e, "profile velocity write failed");
        }
    }

    fn truth_now(&self) -> Option<BodyPose> {
        self.truth.as_ref().and_then(|f| f())
    }

    /// Ends a running walk (event), returning its samples; an evaluation's end, with the
    /// interruption as its fault. Any job running ends too.
    fn end_walk(&mut self, reason: &str) -> Option<Vec<SampleRecord>> {
        let fault = EvalFault::Other {
            detail: format!("interrupted: {reason}"),
        };
        self.end_job(Err(fault.clone()));
        self.end_walk_with(reason, Some(fault))
    }

    /// Ends a running walk (event); an evaluation's samples go to its channel (`fault`: `None`
    /// when it ran to its end), else they are returned.
    fn end_walk_with(
        &mut self,
        reason: &str,
        fault: Option<EvalFault>,
    ) -> Option<Vec<SampleRecord>> {
        let Mode::Walking(w) = &mut self.mode else {
            return None;
        };
        let elapsed_s = w
            .t0_tick
            .map_or(0.0, |t0| ticks_to_s(self.period, self.tick_no - t0));
        let start_pose = w.start_pose;
        if fault == Some(EvalFault::Fell) && w.samples.len() < w.samples.capacity() {
            // The tick that found the fall: its sample shows the tilt that ended the walk.
            if let Some(t0) = w.t0_tick {
                let t = ticks_to_s(self.period, self.tick_no - t0);
                w.samples
                    .push(walk_sample(&self.sensed, t, start_pose, &self.truth));
            }
        }
        let samples = std::mem::take(&mut w.samples);
        let eval = w.eval.take();
        let distance_m = start_pose
            .zip(self.truth_now())
            .map(|(a, b)| SampleRecord::forward_lateral(&a, &b).0);
        self.emit(Event::WalkEnded {
            elapsed_s,
            distance_m,
            reason: reason.to_owned(),
        });
        match eval {
            Some(e) => {
                let _ = e.done.try_send(match fault {
                    None => Ok(EvaluationEnd {
                        samples,
                        fell: false,
                    }),
                    // A fall is an outcome of the walk (scored or retried by the experiment's
                    // policy), and its samples show how it fell.
                    Some(EvalFault::Fell) => Ok(EvaluationEnd {
                        samples,
                        fell: true,
                    }),
                    Some(f) => Err(f),
                });
                Some(Vec::new())
            }
            None => Some(samples),
        }
    }

    /// Why torque cannot go on while a servo reports a hardware alert: the servo turned its
    /// torque off itself and only a Reboot clears the alert.
    fn hardware_alert(&self) -> Option<String> {
        let i = self.sensed.servos.iter().position(|s| s.alert)?;
        Some(format!(
            "servo {} ({}) has a hardware alert (Hardware Error Status 0x{:02X}): it keeps its \
             torque off until it is rebooted: check it, then `dyret reboot`, then torque on or \
             rest",
            self.ids[i],
            Joint::ALL[i],
            self.sensed.servos[i].hardware_error
        ))
    }

    /// Finds servos whose Bus Watchdog tripped (they stopped and ignore goals: a walk would go
    /// on only on paper). A trip is a communication fault — the walk ends, torque-on modes hold
    /// — and the watchdog is re-armed at once, holding where the servos stopped.
    fn check_bus_watchdog(&mut self, gap_s: f64) {
        let tripped = match self.robot.tripped_bus_watchdogs() {
            Ok(t) if t.is_empty() => return,
            Ok(t) => t,
            Err(e) => {
                tracing::debug!(error = %e, "bus watchdog read failed");
                return;
            }
        };
        let ms = self.config.servo_settings.bus_watchdog_ms;
        let rearmed = self.robot.rearm_bus_watchdog(ms);
        let names: Vec<String> = tripped
            .iter()
            .map(|id| match self.ids.iter().position(|x| x == id) {
                Some(i) => format!("{id} ({})", Joint::ALL[i]),
                None => id.to_string(),
            })
            .collect();
        let detail = format!(
            "bus watchdog ({ms} ms) tripped on servo {}: they stopped and ignored goals (the \
             loop's last gap between ticks was {:.0} ms); {}",
            names.join(", "),
            gap_s * 1000.0,
            match &rearmed {
                Ok(()) => "re-armed".to_string(),
                Err(e) => format!("re-arming failed: {e}"),
            }
        );
        let held = self.mode.torque_on();
        self.fault(Fault::Communication {
            servo: tripped.first().copied(),
            detail,
        });
        if held {
            // The servos stopped where they were: hold there (the last goal may be far ahead).
            for i in 0..JOINT_COUNT {
                if self.sensed.servos[i].answered {
                    self.hold_rad[i] = self.sensed.record.joint_position_rad[i];
                }
            }
        }
    }

    fn fault(&mut self, fault: Fault) {
        let kind = fault.kind();
        let detail = fault.to_string();
        let eval_fault = fault.to_eval_fault();
        let invalidated = self
            .end_walk_with(&format!("fault: {detail}"), Some(eval_fault.clone()))
            .is_some();
        // A preparation waits for a transient fault to clear; not for torque off.
        if matches!(kind, FaultKind::Fall | FaultKind::Overheated)
            && matches!(
                self.job.as_ref().map(|j| &j.kind),
                Some(JobKind::Prepare { .. })
            )
        {
            self.end_job(Err(eval_fault));
        }
        tracing::warn!(?kind, detail, invalidated, "safety fault");
        self.emit(Event::Fault {
            fault: kind,
            detail: detail.clone(),
            evaluation_invalidated: invalidated,
            tick: self.tick_no,
            cause: Some(fault),
        });
        match kind {
            // Torque is off while cooling down, and the cool-down must end first (a robot
            // sinking with torque off may tilt past the limit).
            FaultKind::Fall if matches!(self.mode, Mode::CoolingDown) => {
                self.reason = Some(detail);
            }
            FaultKind::Fall => {
                self.torque(false);
                if matches!(self.mode, Mode::CoolingDown | Mode::Estopped) {
                    // Torque is already off (a robot without torque sinks and may tilt): keep
                    // the cool-down or the latch; the fall stays active until `rest`.
                    self.reason = Some(detail);
                    self.publish();
                } else {
                    self.set_mode(Mode::Faulted, &detail);
                }
            }
            FaultKind::Overheated => {
                self.torque(false);
                if matches!(self.mode, Mode::Estopped) {
                    // The e-stop stays latched; the overheating stays active (torque on is
                    // refused) until the servos are cool.
                    self.reason = Some(detail);
                    self.publish();
                } else {
                    self.set_mode(Mode::CoolingDown, &detail);
                }
            }
            _ => {
                if self.mode.torque_on() {
                    self.hold_rad = self.robot.last_goal_rad();
                    self.set_mode(Mode::Holding, &detail);
                } else {
                    self.reason = Some(detail);
                }
            }
        }
    }

    fn estop(&mut self, source: &str, requested_tick: u64) {
        let done = self.broadcast_torque_off();
        self.end_job(Err(EvalFault::EStop));
        let invalidated = self
            .end_walk_with("e-stop", Some(EvalFault::EStop))
            .is_some();
        if invalidated {
            self.emit(Event::Fault {
                fault: FaultKind::Other,
                detail: "e-stop".into(),
                evaluation_invalidated: true,
                tick: self.tick_no,
                cause: None,
            });
        }
        if done {
            self.confirm_estop();
        } else {
            self.estop_unconfirmed = true;
        }
        self.emit(Event::Estop {
            source: source.to_owned(),
            requested_tick,
            effective_tick: self.tick_no,
        });
        self.set_mode(Mode::Estopped, &format!("e-stop ({source})"));
    }

    /// Takes a pending e-stop request (socket or SIGUSR1) into effect.
    fn check_estop(&mut self) {
        if self.shared.estop.swap(false, Ordering::SeqCst) {
            let requested = self.shared.estop_requested_tick.load(Ordering::SeqCst);
            self.estop("socket", requested);
        }
        if self.shared.estop_signal.swap(false, Ordering::SeqCst) {
            let now = self.tick_no;
            self.estop("SIGUSR1", now);
        }
    }

    /// The e-stop's torque-off is on the wire: tell the waiting request.
    fn confirm_estop(&mut self) {
        self.shared
            .estop_effective_tick
            .store(self.tick_no, Ordering::SeqCst);
        self.shared.estops_done.fetch_add(1, Ordering::SeqCst);
    }

    /// One tick (see the [module docs](self)): the daemon's loop thread calls it at the wall
    /// clock's pace, the in-process simulated evaluator whenever it waits for a job. Returns
    /// false when the loop should end.
    pub fn step(&mut self) -> bool {
        let time = self.clock.wait();
        let started = Instant::now();
        self.tick_no += 1;
        self.now_s = time.t_s;
        self.shared.tick.store(self.tick_no, Ordering::SeqCst);
        // 3. Commands.
        let mut shutdown = false;
        loop {
            match self.commands.try_recv() {
                Ok(env) => {
                    if matches!(env.command, Command::Shutdown) {
                        shutdown = true;
                    }
                    let r = self.apply(env.command);
                    let _ = env.ack.try_send(r);
                }
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => {
                    shutdown = true;
                    break;
                }
            }
        }
        // 3b. E-stop after the commands, so that a torque-on queued in the same tick cannot undo
        // it; before any goal is written.
        self.check_estop();
        if self.torque_off_pending && self.broadcast_torque_off() && self.estop_unconfirmed {
            self.estop_unconfirmed = false;
            self.confirm_estop();
        }
        if shutdown {
            return false;
        }
        // 4. Sense and check.
        let t_s = time.t_s;
        self.robot.sense(t_s, &mut self.sensed);
        if self.sensed.imu_samples > 0 {
            self.imu_samples += self.sensed.imu_samples as u64;
            self.last_imu_t_s = t_s;
        }
        let mut findings = std::mem::take(&mut self.findings);
        findings.clear();
        self.safety.check(t_s, &self.sensed, &mut findings);
        let board_every = if self.lengths_moving { 10 } else { 50 };
        let phase = self.tick_no.wrapping_sub(self.phase_tick);
        if phase.is_multiple_of(board_every) {
            match self.robot.read_board_status() {
                Ok(status) => {
                    self.safety.check_board(&status, &mut findings);
                    self.board_read_error = None;
                    self.moving_channels = ChannelSet(status.moving().0 | status.homing().0);
                    self.lengths_moving = !self.moving_channels.is_empty();
                    if matches!(
                        self.job.as_ref().map(|j| &j.kind),
                        Some(JobKind::Rehome { .. })
                    ) && status.homing().is_empty()
                        && status.homed == ChannelSet::ALL
                    {
                        self.end_job(Ok(()));
                    }
                    self.actuator_mm = Some(status.length_mm.to_vec());
                }
                Err(e) => {
                    tracing::debug!(error = %e, "board status read failed");
                    self.board_read_error = Some(e.to_string());
                }
            }
        }
        for f in findings.drain(..) {
            match f {
                Finding::Warning(w) => {
                    tracing::warn!("{w}");
                    self.emit(Event::Warning { detail: w });
                }
                Finding::Fault(Fault::Fall { .. }) if self.tick_no < self.fall_grace_until_tick => {
                    self.safety.clear(FaultKind::Fall)
                }
                Finding::Fault(fault) => self.fault(fault),
            }
        }
        self.findings = findings;
        // 4b. The bus watchdog: after a gap long enough to have tripped it, and now and then.
        let gap_s = self.prev_tick_t_s.map_or(0.0, |p| t_s - p);
        self.prev_tick_t_s = Some(t_s);
        let watchdog_s = f64::from(self.config.servo_settings.bus_watchdog_ms) / 1000.0;
        if watchdog_s > 0.0
            && (gap_s >= 0.5 * watchdog_s || phase.is_multiple_of(WATCHDOG_CHECK_EVERY_TICKS))
        {
            self.check_bus_watchdog(gap_s);
        }
        // A cool-down (the operator's, or an overheating's) ends when every servo is cool; an
        // overheating fault also clears while e-stopped, so torque may go on again.
        let cooling = matches!(self.mode, Mode::CoolingDown);
        let cooled = (cooling || self.safety.is_active(FaultKind::Overheated))
            && self.safety.cooled(&self.sensed);
        if cooled && cooling {
            self.set_mode(Mode::Idle, "cooled down");
        }
        self.run_job();
        // 5. Goals.
        let goals = self.goals();
        if let Err(e) = self.robot.write_goals(&goals) {
            tracing::warn!(error = %e, "goal write failed");
        }
        // 6. Bookkeeping.
        let busy = started.elapsed().as_secs_f64();
        self.stats.record(t_s, time.late_s, busy);
        if self.tick_no.is_multiple_of(5) {
            self.publish();
        }
        true
    }

    /// The goals of this tick by mode (the walk's end and its samples included).
    fn goals(&mut self) -> [f64; JOINT_COUNT] {
        let tick_no = self.tick_no;
        let period = self.period;
        let present = self.sensed.record.joint_position_rad;
        let answered: [bool; JOINT_COUNT] = std::array::from_fn(|i| self.sensed.servos[i].answered);
        let last = self.robot.last_goal_rad();
        let mut walk_done = false;
        let mut profile_failed = None;
        let goals = match &mut self.mode {
            Mode::Resting => self.rest_rad,
            Mode::Holding => self.hold_rad,
            Mode::Walking(w) => {
                let mut targets = JointTargets::default();
                match w.t0_tick {
                    None => {
                        w.gait.targets(0.0, &mut targets);
                        let near = present
                            .iter()
                            .zip(targets.joints_rad.iter())
                            .all(|(q, g)| (q - g).abs() < 0.05);
                        // An evaluation settles at its start pose for the whole approach.
                        if (near && w.eval.is_none()) || tick_no >= w.approach_until_tick {
                            w.t0_tick = Some(tick_no);
                            w.start_pose = self.truth.as_ref().and_then(|f| f());
                            let s = &self.config.servo_settings;
                            // With the slow-move profile still set the gait would be smoothed
                            // out of shape: not a walk worth scoring.
                            if let Err(e) = self
                                .robot
                                .set_profile_velocity(s.walking_profile_velocity_rpm)
                            {
                                profile_failed = Some(e.to_string());
                            }
                        }
                    }
                    Some(t0) => {
                        let gt = ticks_to_s(period, tick_no - t0);
                        w.gait.targets(gt, &mut targets);
                        let mut forward = None;
                        if w.samples.len() < w.samples.capacity() {
                            let r = walk_sample(&self.sensed, gt, w.start_pose, &self.truth);
                            forward = r.forward_m;
                            w.samples.push(r);
                        }
                        let far = match (forward, w.eval.as_ref().and_then(|e| e.distance_m)) {
                            (Some(f), Some(d)) => f >= d,
                            _ => false,
                        };
                        if gt >= w.duration_s || far {
                            walk_done = true;
                        }
                    }
                }
                targets.joints_rad
            }
            // Torque off: follow the present positions, so torque on holds them.
            Mode::Idle | Mode::CoolingDown | Mode::Estopped | Mode::Faulted => {
                std::array::from_fn(|i| if answered[i] { present[i] } else { last[i] })
            }
        };
        if walk_done {
            self.end_walk_with("done", None);
            self.hold_rad = goals;
            self.set_mode(Mode::Holding, "walk done");
        }
        if let Some(e) = profile_failed {
            self.fault(Fault::Communication {
                servo: None,
                detail: format!("setting the walking profile velocity failed: {e}"),
            });
            return self.hold_rad;
        }
        goals
    }

    /// Publishes the status snapshot.
    fn publish(&self) {
        let torque_on = self.mode.torque_on();
        let servos = (0..JOINT_COUNT)
            .map(|i| {
                let s = &self.sensed.servos[i];
                ServoStatus {
                    id: self.ids[i],
                    joint: Joint::ALL[i].to_string(),
                    position_rad: self.sensed.record.joint_position_rad[i],
                    current_a: self.sensed.record.joint_current_a[i],
                    temperature_c: self.sensed.record.joint_temperature_c[i],
                    voltage_v: s.answered.then_some(s.voltage_v),
                    torque_on,
                    hardware_error: s.hardware_error,
                }
            })
            .collect();
        let r = &self.sensed.record;
        let walk = match &self.mode {
            Mode::Walking(w) => Some(WalkStatus {
                complexity: w.complexity,
                elapsed_s: w
                    .t0_tick
                    .map_or(0.0, |t0| ticks_to_s(self.period, self.tick_no - t0)),
                duration_s: w.duration_s,
                evaluation: w.eval.as_ref().map(|e| e.label.clone()),
            }),
            _ => None,
        };
        let report = StatusReport {
            version: env!("CARGO_PKG_VERSION").to_owned(),
            backend: self.backend.to_owned(),
            uptime_s: self.now_s,
            state: self.mode.state(),
            reason: self.reason.clone(),
            estopped: matches!(self.mode, Mode::Estopped),
            timing: self.stats.report(),
            servos,
            imu: Some(ImuStatus {
                orientation_rad: r.orientation_rad,
                accel_mps2: r.accel_mps2,
                samples: self.imu_samples,
                age_ms: (self.now_s - self.last_imu_t_s) * 1e3,
            }),
            actuator_lengths_mm: self.actuator_mm.clone(),
            walk,
            warnings: self.safety.warnings(),
            experiment: None,
            prompt: None,
        };
        // A panic elsewhere while holding the lock must not freeze the status.
        *self
            .shared
            .status
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner) = report;
    }

    /// Says the loop no longer runs without its shutdown sequence: for a loop stepped by its
    /// owner (the in-process simulated robot), whose end is not an abnormal one.
    pub fn release(&self) {
        self.shared.running.store(false, Ordering::SeqCst);
    }

    /// The latest status snapshot.
    pub fn status(&self) -> StatusReport {
        self.shared
            .status
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone()
    }

    /// The number of the last tick run.
    pub fn tick_no(&self) -> u64 {
        self.tick_no
    }

    /// The tick's devices (to read what they last saw and wrote).
    pub fn robot(&self) -> &Robot<S, I> {
        &self.robot
    }

    /// What the last tick sensed.
    pub fn sensed(&self) -> &Sensed {
        &self.sensed
    }

    /// The devices, for a driver that acts on them between ticks (the self-test silencing a
    /// servo on purpose).
    pub fn robot_mut(&mut self) -> &mut Robot<S, I> {
        &mut self.robot
    }

    /// The configuration it runs with.
    pub fn config(&self) -> &DaemonConfig {
        &self.config
    }

    /// The safety limits in force.
    pub fn safety_limits(&self) -> &crate::config::SafetyLimits {
        &self.config.limits
    }

    /// Replaces the safety limits from the next tick on (the self-test lowering the temperature
    /// limit below the present temperature, then restoring it). Active faults stay active until
    /// their condition clears under the new limits.
    pub fn set_safety_limits(&mut self, limits: crate::config::SafetyLimits) {
        self.safety.set_limits(limits.clone());
        self.config.limits = limits;
    }

    /// Runs until [`Command::Shutdown`] (or every command sender is gone): then
    /// [`shut_down`](Self::shut_down).
    pub fn run(mut self) {
        self.publish();
        while self.step() {}
        self.shut_down();
    }

    /// The end of the loop: the rest pose (slowly, at most 3 s), torque off, and the bus
    /// watchdog disarmed.
    pub fn shut_down(&mut self) {
        self.end_job(Err(EvalFault::Interrupted));
        if self
            .end_walk_with("shutdown", Some(EvalFault::Interrupted))
            .is_some()
        {
            tracing::info!("shutdown: gait stopped");
        }
        let was_on = self.mode.torque_on();
        self.set_mode(Mode::Resting, "shutdown");
        if was_on {
            self.profile(true);
            let rest = self.rest_rad;
            let ticks = (3.0 / self.config.control.period().as_secs_f64()) as u32;
            for _ in 0..ticks {
                self.clock.wait();
                if self.shared.estop.load(Ordering::SeqCst)
                    || self.shared.estop_signal.load(Ordering::SeqCst)
                {
                    self.check_estop();
                    break;
                }
                self.robot.sense(self.now_s, &mut self.sensed);
                let _ = self.robot.write_goals(&rest);
                let near = self
                    .sensed
                    .record
                    .joint_position_rad
                    .iter()
                    .zip(rest.iter())
                    .all(|(q, g)| (q - g).abs() < 0.05);
                if near {
                    break;
                }
            }
            tracing::info!("shutdown: at the rest pose");
        }
        self.torque(false);
        tracing::info!("shutdown: torque off");
        let _ = self.robot.arm_bus_watchdog(0);
        self.shared.running.store(false, Ordering::SeqCst);
        tracing::info!("control loop stopped");
    }
}

impl<S: Transport, I: Transport> Drop for ControlLoop<S, I> {
    /// A loop that did not end through [`ControlLoop::run`]'s shutdown (a panic unwinding)
    /// turns torque off by broadcast on its way out and says it is no longer running.
    fn drop(&mut self) {
        if self.shared.running.swap(false, Ordering::SeqCst) {
            tracing::error!("control loop ended abnormally: torque off by broadcast");
            let _ = self.robot.torque_off_everywhere();
        }
    }
}
