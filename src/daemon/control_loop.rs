//! The control loop on its own thread: fixed rate, one Sync Read + one Sync Write per tick
//! ([`ControlTick::sense`] / [`ControlTick::write_goals`]), safety every tick, commands from a
//! bounded channel, a status snapshot and events for everyone else.
//!
//! Per tick:
//! 1. wait for the tick ([`LoopClock`]: wall clock, or the simulated clock paced to X × wall time);
//! 2. the e-stop flags (socket, SIGUSR1): if set, a broadcast Torque Enable 0 in this tick;
//! 3. pending [`Command`]s, each acknowledged with this tick's number;
//! 4. sense (Sync Read, IMU) and [`Safety::check`]; a fault stops the walk in a safe state (hold the
//!    goals; torque off on a fall or overheating);
//! 5. the goals of the present mode (rest pose, held pose, gait, or the present positions while
//!    torque is off) in ONE Sync Write, clamped to the calibrated limits;
//! 6. timing statistics, status snapshot, events.
//!
//! Mode changes that need other writes (torque on/off by Sync Write to the 12 IDs, Profile
//! Velocity for slow moves) happen in the tick that handles the command or the fault.
//!
//! For issue #8 the command set is open: an evaluation is a walk whose samples are kept
//! ([`Command::Walk`] already records them) and whose end is answered on a channel; leg lengths
//! are [`Command::SetLegLengths`].

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use dyret_firmware_protocol::control_table::mx;
use dyret_sim::SimRobot;

use super::api::{
    ApiError, ErrorKind, Event, FaultKind, ImuStatus, RobotState, ServoStatus, StatusReport,
    WalkStatus,
};
use super::safety::{Finding, Safety};
use super::startup;
use super::timing::TimingStats;
use crate::actuators::ActuatorBoard;
use crate::config::DaemonConfig;
use crate::control::{Clock, ControlTick, Sensed, SimClock, WallClock};
use crate::gait::{Complexity, Gait, Genotype, JointTargets, LegExtensions};
use crate::robot::{Joint, JOINT_COUNT};
use crate::supervisor::SampleRecord;
use crate::transport::Transport;

/// Dynamixel broadcast ID.
const BROADCAST_ID: u8 = 0xFE;

/// The rest pose: the default gait (all genes 0.5, complexity 0) at t = 0, legs under the body.
pub fn rest_pose_rad() -> [f64; JOINT_COUNT] {
    let genes = Genotype::uniform(0.5).ok();
    let c = Complexity::new(0.0).ok();
    match (genes, c) {
        (Some(g), Some(c)) => {
            let gait = Gait::new(&g, c, LegExtensions::default());
            let mut t = JointTargets::default();
            gait.targets(0.0, &mut t);
            t.joints_rad
        }
        _ => [0.0; JOINT_COUNT],
    }
}

/// How fast the simulated clock may run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SimSpeed {
    /// At most this many times wall time (1 = real time).
    Times(f64),
    /// As fast as the CPU allows.
    Max,
}

impl std::str::FromStr for SimSpeed {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "max" {
            return Ok(Self::Max);
        }
        match s.parse::<f64>() {
            Ok(x) if x.is_finite() && x > 0.0 => Ok(Self::Times(x)),
            _ => Err(format!("{s:?}: expected a positive number or \"max\"")),
        }
    }
}

/// When one tick started.
#[derive(Debug, Clone, Copy)]
pub struct TickTime {
    /// Loop time (simulated on the sim), s.
    pub t_s: f64,
    /// How late the tick started against its wall-clock due time, s (0 at `max` speed).
    pub late_s: f64,
}

/// The loop's clock: [`WallClock`] on hardware, [`SimClock`] paced on the sim.
pub enum LoopClock {
    /// Real time.
    Wall {
        /// The clock.
        clock: WallClock,
        /// Its start.
        start: Instant,
    },
    /// Simulated time, never ahead of `speed` × wall time.
    Sim {
        /// The clock (advances the physics).
        clock: SimClock,
        /// The pace.
        speed: SimSpeed,
        /// Wall time at the start.
        wall_start: Instant,
        /// The period.
        period: Duration,
        /// Ticks so far.
        ticks: u32,
    },
}

impl LoopClock {
    /// A wall clock at `period`.
    pub fn wall(period: Duration) -> Self {
        Self::Wall {
            clock: WallClock::new(period),
            start: Instant::now(),
        }
    }

    /// The simulated clock of `robot` at `period`, paced to `speed`.
    pub fn sim(robot: SimRobot, period: Duration, speed: SimSpeed) -> Self {
        Self::Sim {
            clock: SimClock::new(robot, period),
            speed,
            wall_start: Instant::now(),
            period,
            ticks: 0,
        }
    }

    /// Waits for the next tick.
    pub fn wait(&mut self) -> TickTime {
        match self {
            Self::Wall { clock, start } => {
                let t_s = clock.wait_next_tick();
                TickTime {
                    t_s,
                    late_s: (start.elapsed().as_secs_f64() - t_s).max(0.0),
                }
            }
            Self::Sim {
                clock,
                speed,
                wall_start,
                period,
                ticks,
            } => {
                let due_sim = period.saturating_mul(*ticks);
                *ticks = ticks.saturating_add(1);
                let due_wall = match speed {
                    SimSpeed::Times(x) => Some(due_sim.div_f64(*x)),
                    SimSpeed::Max => None,
                };
                if let Some(due) = due_wall {
                    let elapsed = wall_start.elapsed();
                    if elapsed < due {
                        std::thread::sleep(due - elapsed);
                    }
                }
                let t_s = clock.wait_next_tick();
                let late_s = due_wall.map_or(0.0, |due| {
                    (wall_start.elapsed().as_secs_f64() - due.as_secs_f64()).max(0.0)
                });
                TickTime { t_s, late_s }
            }
        }
    }
}

/// What the loop can be asked.
#[derive(Debug, Clone)]
pub enum Command {
    /// Slowly to the rest pose and hold it (torque on); clears the e-stop latch.
    Rest,
    /// Torque on (hold the present pose) or off; on clears the e-stop latch.
    Torque(bool),
    /// Walk `gait` for `duration_s`, then hold.
    Walk {
        /// The gait.
        gait: Box<Gait>,
        /// Its complexity (for the status).
        complexity: f64,
        /// How long, s.
        duration_s: f64,
    },
    /// Stop walking, hold the present goals.
    Stop,
    /// Actuator lengths, mm (8 channels: femur, tibia per leg) — "prepare evaluation" of #8.
    SetLegLengths([f64; 8]),
    /// Rest pose, torque off, leave the loop.
    Shutdown,
    /// Reboot the servos with a hardware alert and re-apply their settings; torque stays off.
    RebootServos,
}

/// A command and where to acknowledge it.
pub struct Envelope {
    /// The command.
    pub command: Command,
    /// Gets the tick at which it took effect, or why not.
    pub ack: SyncSender<Result<u64, ApiError>>,
}

/// What the loop shares with the service.
#[derive(Debug)]
pub struct Shared {
    /// The latest status snapshot.
    pub status: Mutex<StatusReport>,
    /// The tick being run.
    pub tick: AtomicU64,
    /// E-stop from the socket.
    pub estop: AtomicBool,
    /// E-stop from SIGUSR1 (registered with signal-hook).
    pub estop_signal: Arc<AtomicBool>,
    /// The tick at which the socket e-stop was requested.
    pub estop_requested_tick: AtomicU64,
    /// E-stops carried out so far.
    pub estops_done: AtomicU64,
    /// The tick of the last one carried out.
    pub estop_effective_tick: AtomicU64,
    /// The loop is running (false once it left).
    pub running: AtomicBool,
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
    /// Loop time at which the gait's t = 0 is (after the approach).
    t0_s: Option<f64>,
    approach_until_s: f64,
    start_y: Option<f64>,
    samples: Vec<SampleRecord>,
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

/// Ground truth (x, y, z of the trunk, m) when the backend has one (the simulator).
pub type GroundTruth = Box<dyn Fn() -> Option<[f64; 3]> + Send>;

/// The running loop (see the [module docs](self)).
pub struct ControlLoop<S: Transport, I: Transport> {
    tick: ControlTick<S, I>,
    board: ActuatorBoard,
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
    commands: Receiver<Envelope>,
    truth: Option<GroundTruth>,
    sensed: Sensed,
    findings: Vec<Finding>,
    hold_rad: [f64; JOINT_COUNT],
    rest_rad: [f64; JOINT_COUNT],
    warnings: Vec<String>,
    tick_no: u64,
    imu_samples: u64,
    last_imu_t_s: f64,
    lengths_moving: bool,
    actuator_mm: Option<Vec<f64>>,
    now_s: f64,
}

impl<S: Transport, I: Transport> ControlLoop<S, I> {
    /// A loop over brought-up devices, starting in the rest pose (torque on).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        tick: ControlTick<S, I>,
        board: ActuatorBoard,
        clock: LoopClock,
        config: DaemonConfig,
        backend: &'static str,
        shared: Arc<Shared>,
        events: tokio::sync::broadcast::Sender<Event>,
        commands: Receiver<Envelope>,
        truth: Option<GroundTruth>,
    ) -> Self {
        let ids = tick.servo_ids();
        let rest = rest_pose_rad();
        Self {
            safety: Safety::new(config.limits.clone(), ids),
            stats: TimingStats::new(f64::from(config.control.loop_rate_hz)),
            tick,
            board,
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
            warnings: Vec::new(),
            tick_no: 0,
            imu_samples: 0,
            last_imu_t_s: 0.0,
            lengths_moving: false,
            actuator_mm: None,
            now_s: 0.0,
        }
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
        if let Err(e) = startup::torque(&mut self.tick.bus, &self.ids, on) {
            tracing::warn!(error = %e, on, "torque write failed");
        }
    }

    fn profile(&mut self, slow: bool) {
        let s = &self.config.servo_settings;
        let rpm = if slow {
            s.slow_move_profile_velocity_rpm
        } else {
            s.walking_profile_velocity_rpm
        };
        if let Err(e) = startup::set_profile_velocity(&mut self.tick.bus, &self.ids, rpm) {
            tracing::warn!(error = %e, "profile velocity write failed");
        }
    }

    fn truth_y(&self) -> Option<f64> {
        self.truth.as_ref().and_then(|f| f()).map(|p| p[1])
    }

    /// Ends a running walk (event), returning its samples.
    fn end_walk(&mut self, reason: &str) -> Option<Vec<SampleRecord>> {
        let Mode::Walking(w) = &mut self.mode else {
            return None;
        };
        let elapsed_s = w.t0_s.map_or(0.0, |t0| self.now_s - t0);
        let start_y = w.start_y;
        let samples = std::mem::take(&mut w.samples);
        let distance_m = start_y.and_then(|y0| self.truth_y().map(|y| y - y0));
        self.emit(Event::WalkEnded {
            elapsed_s,
            distance_m,
            reason: reason.to_owned(),
        });
        Some(samples)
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

    fn refuse(kind: ErrorKind, msg: impl Into<String>) -> Result<u64, ApiError> {
        Err(ApiError::new(kind, msg))
    }

    fn apply(&mut self, command: Command) -> Result<u64, ApiError> {
        let now = self.tick_no;
        match command {
            Command::Rest | Command::Torque(true) => {
                if matches!(self.mode, Mode::CoolingDown) {
                    return Self::refuse(
                        ErrorKind::NotAllowed,
                        "cooling down: torque stays off until every servo is at or below the resume temperature",
                    );
                }
                if let Some(r) = self.hardware_alert() {
                    return Self::refuse(ErrorKind::NotAllowed, r);
                }
                self.end_walk("stop");
                let rest = matches!(command, Command::Rest);
                self.safety.clear(FaultKind::Fall);
                if rest {
                    self.profile(true);
                } else {
                    // Hold where the joints are.
                    self.hold_rad = self.sensed.record.joint_position_rad;
                }
                self.torque(true);
                if rest {
                    self.set_mode(Mode::Resting, "rest");
                } else {
                    self.set_mode(Mode::Holding, "torque on");
                }
                Ok(now)
            }
            Command::Torque(false) => {
                self.end_walk("torque off");
                self.torque(false);
                let next = if matches!(self.mode, Mode::CoolingDown | Mode::Estopped) {
                    // Torque is already off; keep the latch or the cool-down.
                    return Ok(now);
                } else {
                    Mode::Idle
                };
                self.set_mode(next, "torque off");
                Ok(now)
            }
            Command::Walk {
                gait,
                complexity,
                duration_s,
            } => {
                if !matches!(self.mode, Mode::Resting | Mode::Holding) {
                    return Self::refuse(
                        ErrorKind::NotAllowed,
                        format!(
                            "cannot walk while {:?}{}",
                            self.mode.state(),
                            self.reason
                                .as_deref()
                                .map(|r| format!(" ({r})"))
                                .unwrap_or_default()
                        ),
                    );
                }
                if let Some(r) = self.safety.active_reason() {
                    return Self::refuse(ErrorKind::NotAllowed, format!("fault active: {r}"));
                }
                // Approach the gait's start pose slowly, then walk.
                self.profile(true);
                let period_s = self.config.control.period().as_secs_f64();
                let rate = (duration_s / period_s).ceil() as usize + 8;
                let walk = Walk {
                    gait: *gait,
                    complexity,
                    duration_s,
                    t0_s: None,
                    approach_until_s: self.now_s + 1.5,
                    start_y: None,
                    samples: Vec::with_capacity(rate.min(200_000)),
                };
                self.set_mode(Mode::Walking(Box::new(walk)), "walk");
                Ok(now)
            }
            Command::Stop => {
                if self.end_walk("stop").is_some() {
                    self.hold_rad = self.tick.last_goal_ticks_rad();
                    self.set_mode(Mode::Holding, "stop");
                }
                Ok(now)
            }
            Command::SetLegLengths(mm) => {
                self.board
                    .set_lengths_mm(&mut self.tick.bus, &mm)
                    .map_err(|e| {
                        ApiError::new(ErrorKind::Failed, format!("actuator board: {e}"))
                    })?;
                self.lengths_moving = true;
                Ok(now)
            }
            Command::Shutdown => Ok(now),
            Command::RebootServos => self.reboot_alerting().map(|()| now),
        }
    }

    /// Reboots every servo whose last status carried the alert bit, re-applies what start-up
    /// set (Status Return Level, gains, Profile Velocity, Bus Watchdog: RAM, reset by a reboot;
    /// Return Delay Time is in EEPROM) and leaves torque off.
    fn reboot_alerting(&mut self) -> Result<(), ApiError> {
        if matches!(self.mode, Mode::Walking(_)) {
            return Err(ApiError::new(ErrorKind::NotAllowed, "walking: stop first"));
        }
        let failed = |what: String| ApiError::new(ErrorKind::Failed, what);
        let alerting: Vec<usize> = (0..JOINT_COUNT)
            .filter(|&i| self.sensed.servos[i].alert)
            .collect();
        if alerting.is_empty() {
            return Err(ApiError::new(
                ErrorKind::NotAllowed,
                "no servo reports a hardware alert",
            ));
        }
        // Torque off everywhere first: the rebooted servos come back with torque off.
        self.end_walk("reboot");
        self.torque(false);
        let s = self.config.servo_settings.clone();
        for &i in &alerting {
            let id = self.ids[i];
            let joint = Joint::ALL[i];
            let what = |step: &str, e: crate::dynamixel::BusError| {
                failed(format!("servo {id} ({joint}): {step}: {e}"))
            };
            tracing::warn!(id, joint = %joint, "rebooting after a hardware alert");
            self.tick.bus.reboot(id).map_err(|e| what("reboot", e))?;
            self.tick
                .bus
                .set_status_return_level(id, s.status_return_level)
                .map_err(|e| what("setting Status Return Level", e))?;
            let kind = joint.kind;
            for (field, value) in [
                (&mx::POSITION_P_GAIN, s.position_p_gain.get(kind)),
                (&mx::POSITION_I_GAIN, s.position_i_gain.get(kind)),
                (&mx::POSITION_D_GAIN, s.position_d_gain.get(kind)),
            ] {
                self.tick
                    .bus
                    .write_field(id, field, i64::from(value))
                    .map_err(|e| what(field.name, e))?;
            }
        }
        self.profile(true);
        startup::arm_bus_watchdog(&mut self.tick.bus, &self.ids, s.bus_watchdog_ms)
            .map_err(|e| failed(format!("arming the bus watchdog: {e}")))?;
        self.safety.clear(FaultKind::HardwareAlert);
        for &i in &alerting {
            self.sensed.servos[i].alert = false;
        }
        if !matches!(self.mode, Mode::Estopped | Mode::CoolingDown) {
            self.set_mode(Mode::Idle, "servos rebooted after a hardware alert");
        }
        Ok(())
    }

    fn fault(&mut self, kind: FaultKind, detail: String) {
        let invalidated = self.end_walk(&format!("fault: {detail}")).is_some();
        tracing::warn!(?kind, detail, invalidated, "safety fault");
        self.emit(Event::Fault {
            fault: kind,
            detail: detail.clone(),
            evaluation_invalidated: invalidated,
            tick: self.tick_no,
        });
        match kind {
            FaultKind::Fall => {
                self.torque(false);
                self.set_mode(Mode::Faulted, &detail);
            }
            FaultKind::Overheated => {
                self.torque(false);
                self.set_mode(Mode::CoolingDown, &detail);
            }
            _ => {
                if self.mode.torque_on() {
                    self.hold_rad = self.tick.last_goal_ticks_rad();
                    self.set_mode(Mode::Holding, &detail);
                } else {
                    self.reason = Some(detail);
                }
            }
        }
    }

    fn estop(&mut self, source: &str, requested_tick: u64) {
        // Broadcast Torque Enable 0: every servo (and the board's channel 0, which is safe).
        if let Err(e) = self
            .tick
            .bus
            .write_field(BROADCAST_ID, &mx::TORQUE_ENABLE, 0)
        {
            tracing::error!(error = %e, "e-stop broadcast failed");
        }
        let invalidated = self.end_walk("e-stop").is_some();
        if invalidated {
            self.emit(Event::Fault {
                fault: FaultKind::Other,
                detail: "e-stop".into(),
                evaluation_invalidated: true,
                tick: self.tick_no,
            });
        }
        self.shared
            .estop_effective_tick
            .store(self.tick_no, Ordering::SeqCst);
        self.shared.estops_done.fetch_add(1, Ordering::SeqCst);
        self.emit(Event::Estop {
            source: source.to_owned(),
            requested_tick,
            effective_tick: self.tick_no,
        });
        self.set_mode(Mode::Estopped, &format!("e-stop ({source})"));
    }

    /// One tick. Returns false when the loop should end.
    fn step(&mut self) -> bool {
        let time = self.clock.wait();
        let started = Instant::now();
        self.tick_no += 1;
        self.now_s = time.t_s;
        self.shared.tick.store(self.tick_no, Ordering::SeqCst);
        // 2. E-stop first.
        if self.shared.estop.swap(false, Ordering::SeqCst) {
            let requested = self.shared.estop_requested_tick.load(Ordering::SeqCst);
            self.estop("socket", requested);
        }
        if self.shared.estop_signal.swap(false, Ordering::SeqCst) {
            let now = self.tick_no;
            self.estop("SIGUSR1", now);
        }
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
        if shutdown {
            return false;
        }
        // 4. Sense and check.
        let t_s = time.t_s;
        self.tick.sense(t_s, &mut self.sensed);
        if self.sensed.imu_samples > 0 {
            self.imu_samples += self.sensed.imu_samples as u64;
            self.last_imu_t_s = t_s;
        }
        let mut findings = std::mem::take(&mut self.findings);
        findings.clear();
        self.safety.check(t_s, &self.sensed, &mut findings);
        let board_every = if self.lengths_moving { 10 } else { 50 };
        if self.tick_no % board_every == 0 {
            match self.board.read_status(&mut self.tick.bus) {
                Ok(status) => {
                    self.safety.check_board(&status, &mut findings);
                    self.lengths_moving = !status.moving().is_empty();
                    self.actuator_mm = Some(status.length_mm.to_vec());
                }
                Err(e) => tracing::debug!(error = %e, "board status read failed"),
            }
        }
        for f in findings.drain(..) {
            match f {
                Finding::Warning(w) => {
                    tracing::warn!("{w}");
                    self.emit(Event::Warning { detail: w.clone() });
                    if self.warnings.len() < 32 {
                        self.warnings.push(w);
                    }
                }
                Finding::Fault { kind, detail } => self.fault(kind, detail),
            }
        }
        self.findings = findings;
        if matches!(self.mode, Mode::CoolingDown) && self.safety.cooled(&self.sensed) {
            self.set_mode(Mode::Idle, "cooled down");
        }
        // 5. Goals.
        let goals = self.goals(t_s);
        if let Err(e) = self.tick.write_goals(&goals) {
            tracing::warn!(error = %e, "goal write failed");
        }
        // 6. Bookkeeping.
        let busy = started.elapsed().as_secs_f64();
        self.stats.record(t_s, time.late_s, busy);
        if self.tick_no % 5 == 0 {
            self.publish();
        }
        true
    }

    /// The goals of this tick by mode (the walk's end and its samples included).
    fn goals(&mut self, t_s: f64) -> [f64; JOINT_COUNT] {
        let present = self.sensed.record.joint_position_rad;
        let answered: [bool; JOINT_COUNT] = std::array::from_fn(|i| self.sensed.servos[i].answered);
        let last = self.tick.last_goal_ticks_rad();
        let mut walk_done = false;
        let goals = match &mut self.mode {
            Mode::Resting => self.rest_rad,
            Mode::Holding => self.hold_rad,
            Mode::Walking(w) => {
                let mut targets = JointTargets::default();
                match w.t0_s {
                    None => {
                        w.gait.targets(0.0, &mut targets);
                        let near = present
                            .iter()
                            .zip(targets.joints_rad.iter())
                            .all(|(q, g)| (q - g).abs() < 0.05);
                        if near || t_s >= w.approach_until_s {
                            w.t0_s = Some(t_s);
                            w.start_y = self.truth.as_ref().and_then(|f| f()).map(|p| p[1]);
                            let s = &self.config.servo_settings;
                            let _ = startup::set_profile_velocity(
                                &mut self.tick.bus,
                                &self.ids,
                                s.walking_profile_velocity_rpm,
                            );
                        }
                    }
                    Some(t0) => {
                        let gt = t_s - t0;
                        w.gait.targets(gt, &mut targets);
                        if w.samples.len() < w.samples.capacity() {
                            let mut r = self.sensed.record.clone();
                            r.time_s = gt;
                            w.samples.push(r);
                        }
                        if gt >= w.duration_s {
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
            self.end_walk("done");
            self.hold_rad = goals;
            self.set_mode(Mode::Holding, "walk done");
        }
        goals
    }

    /// Publishes the status snapshot.
    fn publish(&self) {
        let cal = self.tick.calibration();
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
        let _ = cal;
        let r = &self.sensed.record;
        let walk = match &self.mode {
            Mode::Walking(w) => Some(WalkStatus {
                complexity: w.complexity,
                elapsed_s: w.t0_s.map_or(0.0, |t0| self.now_s - t0),
                duration_s: w.duration_s,
                evaluation: None,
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
            warnings: self.warnings.clone(),
            experiment: None,
            prompt: None,
        };
        if let Ok(mut s) = self.shared.status.lock() {
            *s = report;
        }
    }

    /// Runs until [`Command::Shutdown`] (or every command sender is gone): then the rest pose
    /// (slowly, at most 3 s), torque off, and the bus watchdog disarmed.
    pub fn run(mut self) {
        self.publish();
        while self.step() {}
        if self.end_walk("shutdown").is_some() {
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
                self.tick.sense(self.now_s, &mut self.sensed);
                let _ = self.tick.write_goals(&rest);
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
        let _ = startup::arm_bus_watchdog(&mut self.tick.bus, &self.ids, 0);
        self.shared.running.store(false, Ordering::SeqCst);
        tracing::info!("control loop stopped");
    }
}

impl<S: Transport, I: Transport> ControlTick<S, I> {
    /// The goals of the last Sync Write as angles, rad.
    pub fn last_goal_ticks_rad(&self) -> [f64; JOINT_COUNT] {
        let ticks = self.last_goal_ticks();
        let cal = self.calibration();
        std::array::from_fn(|i| cal.ticks_to_rad(Joint::ALL[i], ticks[i]))
    }
}
