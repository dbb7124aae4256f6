//! The one control loop — the driver of the [`ControlCore`]: on the daemon's own thread at the
//! wall clock's pace, or stepped tick by tick by the in-process simulated robot on simulated
//! time. The core decides; the loop owns the clock, the command channel, the devices (the
//! [`Robot`] facade and the platform's hooks), the event stream and the status snapshot.
//!
//! Per tick:
//! 1. wait for the tick ([`LoopClock`]: wall clock, or the simulated clock paced to X × wall time);
//! 2. pending [`Command`]s, each handled by the core and acknowledged with this tick's number;
//! 3. the e-stop flags (socket, SIGUSR1), after the commands so a torque-on queued in the same
//!    tick cannot undo it: if set, a broadcast Torque Enable 0 in this tick;
//! 4. sense: one Sync Read and the IMU's samples ([`Robot::sense`]), then the position
//!    source's fix ([`PositionSource::poll`]), if the platform has one;
//! 5. the core's [`step`](ControlCore::step): safety, jobs, and the goals of the present mode, in
//!    ONE Sync Write ([`Robot::write_goals`]), clamped to the calibrated limits;
//! 6. timing statistics, status snapshot, events.
//!
//! Its parts: [`clock`] (the loop's clock) and [`commands`] (the command channel, the shared
//! snapshot); what the robot does is the core's ([`super::control_core`]).

pub mod clock;
pub mod commands;

pub use super::control_core::{
    length_change_deadline_s, rest_pose_rad, ResetFor, WorldReset, FALL_GRACE_S, HOMING_TIMEOUT_S,
    LENGTH_CHANGE_TIMEOUT_S, PREPARE_FAULT_WAIT_S, PREPARE_POSE_S, REBOOT_WAIT_S, SETTLE_S,
};
pub use clock::{LoopClock, SimSpeed, TickTime};
pub use commands::{
    command_channel, send_command, Command, CommandReceiver, CommandSender, Envelope,
    EvaluationDone, EvaluationEnd, JobDone, Shared, ACK_TIMEOUT, COMMAND_QUEUE,
};

use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Instant;

use crossbeam_channel::TryRecvError;

use super::api::{Event, StatusReport};
use super::control_core::{near, ControlCore, LoopPort};
use super::timing::TimingStats;
use crate::config::DaemonConfig;
use crate::control::{Robot, Sensed};
use crate::position::PositionSource;
use crate::robot::JOINT_COUNT;
use crate::transport::Transport;

/// The running loop (see the [module docs](self)).
pub struct ControlLoop<S: Transport, I: Transport> {
    core: ControlCore,
    robot: Robot<S, I>,
    position: Option<Box<dyn PositionSource>>,
    world_reset: Option<WorldReset>,
    clock: LoopClock,
    backend: &'static str,
    stats: TimingStats,
    shared: Arc<Shared>,
    events: tokio::sync::broadcast::Sender<Event>,
    commands: CommandReceiver,
}

/// The core and the port to the devices, borrowed apart from the loop's other fields.
macro_rules! core_and_port {
    ($lp:expr) => {
        (
            &mut $lp.core,
            &mut LoopPort {
                robot: &mut $lp.robot,
                reset: $lp.world_reset.as_ref(),
            },
        )
    };
}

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
        position: Option<Box<dyn PositionSource>>,
    ) -> Self {
        let mut lp = Self {
            stats: TimingStats::new(f64::from(config.control.loop_rate_hz)),
            core: ControlCore::new(config, robot.calibration().clone()),
            robot,
            position,
            world_reset: None,
            clock,
            backend,
            shared,
            events,
            commands,
        };
        // Which source it has shows from the start, before its first fix.
        let kind = lp.position.as_ref().map(|p| p.kind());
        lp.core
            .set_position(kind.map(crate::position::PositionFix::none_yet));
        // The snapshot says Resting from the start, whoever steps the loop.
        lp.publish();
        lp
    }

    /// With a way to reset the (simulated) world before an evaluation.
    pub fn with_world_reset(mut self, reset: Option<WorldReset>) -> Self {
        self.world_reset = reset;
        self
    }

    /// Sends the core's events and e-stop confirmations, and publishes the status if it changed.
    fn flush(&mut self) {
        for event in self.core.take_events() {
            // No subscriber is fine.
            let _ = self.events.send(event);
        }
        for tick in self.core.take_estops_confirmed() {
            self.shared
                .estop_effective_tick
                .store(tick, Ordering::SeqCst);
            self.shared.estops_done.fetch_add(1, Ordering::SeqCst);
        }
        if self.core.take_status_changed() {
            self.publish();
        }
    }

    /// Takes a pending e-stop request (socket or SIGUSR1) into effect.
    fn check_estop(&mut self) {
        if self.shared.estop.swap(false, Ordering::SeqCst) {
            let requested = self.shared.estop_requested_tick.load(Ordering::SeqCst);
            let (core, port) = core_and_port!(self);
            core.estop("socket", requested, port);
        }
        if self.shared.estop_signal.swap(false, Ordering::SeqCst) {
            let (core, port) = core_and_port!(self);
            let now = core.tick_no();
            core.estop("SIGUSR1", now, port);
        }
    }

    /// One tick (see the [module docs](self)): the daemon's loop thread calls it at the wall
    /// clock's pace, the in-process simulated evaluator whenever it waits for a job. Returns
    /// false when the loop should end.
    pub fn step(&mut self) -> bool {
        let time = self.clock.wait();
        let started = Instant::now();
        let tick_no = self.core.begin_tick(time.t_s);
        self.shared.tick.store(tick_no, Ordering::SeqCst);
        // Commands.
        let mut shutdown = false;
        loop {
            match self.commands.try_recv() {
                Ok(env) => {
                    if matches!(env.command, Command::Shutdown) {
                        shutdown = true;
                    }
                    let (core, port) = core_and_port!(self);
                    let r = core.handle(env.command, port);
                    // The status says what the command did before its sender hears back.
                    self.flush();
                    let _ = env.ack.try_send(r);
                }
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => {
                    shutdown = true;
                    break;
                }
            }
        }
        // E-stop after the commands, so that a torque-on queued in the same tick cannot undo
        // it; before any goal is written.
        self.check_estop();
        {
            let (core, port) = core_and_port!(self);
            core.retry_torque_off(port);
        }
        // The e-stop's confirmation (and the commands' events) go out before the tick's I/O.
        self.flush();
        if shutdown {
            return false;
        }
        // Sense, then the core's step, then its goals in one write.
        self.robot.sense(time.t_s, self.core.sensed_mut());
        // Where the trunk is, as of the sensing (a sample's pose goes with its joints and IMU).
        let fix = self.position.as_mut().map(|p| p.poll(time.t_s));
        self.core.set_position(fix);
        let goals = {
            let (core, port) = core_and_port!(self);
            core.step(port)
        };
        if let Err(e) = self.robot.write_goals(&goals) {
            tracing::warn!(error = %e, "goal write failed");
        }
        self.flush();
        // Bookkeeping.
        let busy = started.elapsed().as_secs_f64();
        self.stats.record(time.t_s, time.late_s, busy);
        if tick_no.is_multiple_of(5) {
            self.publish();
        }
        true
    }

    /// Publishes the status snapshot.
    fn publish(&self) {
        let mut report = self.core.status_report(self.backend, self.stats.report());
        if let (Some(p), Some(source)) = (report.position.as_mut(), self.position.as_ref()) {
            p.mocap = source.health();
        }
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
        self.core.tick_no()
    }

    /// The tick's devices (to read what they last saw and wrote).
    pub fn robot(&self) -> &Robot<S, I> {
        &self.robot
    }

    /// What the last tick sensed.
    pub fn sensed(&self) -> &Sensed {
        self.core.sensed()
    }

    /// The devices, for a driver that acts on them between ticks (the self-test silencing a
    /// servo on purpose).
    pub fn robot_mut(&mut self) -> &mut Robot<S, I> {
        &mut self.robot
    }

    /// The configuration it runs with.
    pub fn config(&self) -> &DaemonConfig {
        self.core.config()
    }

    /// The safety limits in force.
    pub fn safety_limits(&self) -> &crate::config::SafetyLimits {
        &self.core.config().limits
    }

    /// Replaces the safety limits from the next tick on (see
    /// [`ControlCore::set_safety_limits`]).
    pub fn set_safety_limits(&mut self, limits: crate::config::SafetyLimits) {
        self.core.set_safety_limits(limits);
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
        let was_on = {
            let (core, port) = core_and_port!(self);
            core.begin_shutdown(port)
        };
        self.flush();
        if was_on {
            let rest: [f64; JOINT_COUNT] = self.core.rest_rad();
            let ticks = (3.0 / self.core.config().control.period().as_secs_f64()) as u32;
            for _ in 0..ticks {
                let time = self.clock.wait();
                if self.shared.estop.load(Ordering::SeqCst)
                    || self.shared.estop_signal.load(Ordering::SeqCst)
                {
                    self.check_estop();
                    self.flush();
                    break;
                }
                self.robot.sense(time.t_s, self.core.sensed_mut());
                let _ = self.robot.write_goals(&rest);
                if near(&self.core.sensed().record.joint_position_rad, &rest) {
                    break;
                }
            }
            tracing::info!("shutdown: at the rest pose");
        }
        {
            let (core, port) = core_and_port!(self);
            core.finish_shutdown(port);
        }
        self.flush();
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
