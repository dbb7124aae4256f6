//! [`LoopEvaluator`]: the supervisor's [`Evaluator`] driving the robot through the control
//! loop's commands — the one way evaluations run, on the robot and in simulation. How it waits
//! for the loop is its [`LoopDriver`]: [`OnLoopThread`] in the daemon (the loop runs on its own
//! thread at the wall clock's pace; the devices never leave that thread), [`SteppedLoop`] in
//! the in-process simulated evaluator (it steps the loop itself, tick by tick on simulated time,
//! while it waits). [`DaemonEvaluator`] is the daemon's.
//!
//! - **prepare**: [`Command::PrepareEvaluation`] — the loop waits briefly for a transient fault
//!   to clear, sets the leg lengths of the genotype (with morphology) and waits for the
//!   actuators, moves slowly to the gait's start pose and holds it;
//! - **evaluate**: [`Command::RunEvaluation`] — on the simulator the loop first resets the
//!   physics world to the start pose (the operator's `continue` at the reset prompt stands for
//!   the human resetting the robot), then settles, walks until the ground truth says the
//!   distance is walked (position source: the simulator's ground truth) or the timeout, and
//!   answers with the samples (forward/lateral from the ground truth on the sim) or the safety
//!   fault as an [`EvalFault`] (a fall is [`EvalFault::Fell`], which the supervisor scores or
//!   retries per its policy);
//! - **cool_down** / **restart_servos** / **rehome_actuators**: [`Command::CoolDown`],
//!   [`Command::RestartServos`], [`Command::RehomeActuators`].
//!
//! Each command is acknowledged at once; the evaluator then waits on the job's own channel. When
//! the daemon stops, [`DaemonEvaluator::stopping`] makes every later call return
//! [`EvalFault::Interrupted`] at once.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, TryRecvError};
use std::sync::Arc;
use std::time::Duration;

use super::control_loop::{send_command, Command, CommandSender, ControlLoop, Envelope};
use crate::gait::{Complexity, Gait};
use crate::supervisor::{
    EvalFault, EvalSpec, EvaluationKey, EvaluationOutcome, Evaluator, ExperimentConfig,
};
use crate::transport::Transport;

/// Longest wait for a preparation or a maintenance job (the actuators move at 1 mm/s; a
/// cool-down can take minutes): wall time on the loop thread, loop time when stepped.
pub const JOB_TIMEOUT: Duration = Duration::from_secs(30 * 60);

/// How an evaluator hands the loop a command and waits for a job's answer.
pub trait LoopDriver {
    /// Sends `command` and waits until the loop took it.
    ///
    /// # Errors
    /// The loop refused it, or is gone.
    fn command(&mut self, command: Command) -> Result<(), EvalFault>;

    /// Waits at most `limit` for the job answered on `rx`.
    ///
    /// # Errors
    /// The job's fault, a timeout, or the loop is gone ([`EvalFault::Interrupted`]).
    fn wait<T>(
        &mut self,
        rx: &Receiver<Result<T, EvalFault>>,
        limit: Duration,
    ) -> Result<T, EvalFault>;
}

fn loop_refused(message: &str) -> EvalFault {
    EvalFault::CommFailure {
        detail: format!("control loop: {message}"),
    }
}

fn timed_out(limit: Duration) -> EvalFault {
    EvalFault::Other {
        detail: format!("the control loop did not finish within {limit:?}"),
    }
}

/// The daemon's driver: the loop runs on its own thread; wait on the channels (wall clock).
#[derive(Debug, Clone)]
pub struct OnLoopThread {
    commands: CommandSender,
}

impl OnLoopThread {
    /// A driver over the running loop's command channel.
    pub fn new(commands: CommandSender) -> Self {
        Self { commands }
    }
}

impl LoopDriver for OnLoopThread {
    fn command(&mut self, command: Command) -> Result<(), EvalFault> {
        send_command(&self.commands, command)
            .map(|_| ())
            .map_err(|e| loop_refused(&e.message))
    }

    fn wait<T>(
        &mut self,
        rx: &Receiver<Result<T, EvalFault>>,
        limit: Duration,
    ) -> Result<T, EvalFault> {
        match rx.recv_timeout(limit) {
            Ok(r) => r,
            Err(RecvTimeoutError::Timeout) => Err(timed_out(limit)),
            Err(RecvTimeoutError::Disconnected) => Err(EvalFault::Interrupted),
        }
    }
}

/// The in-process driver: nobody else runs the loop, so waiting is stepping it, one tick at a
/// time on its (simulated) clock, until the answer is there or `limit` of loop time passed.
pub struct SteppedLoop<S: Transport, I: Transport> {
    control: ControlLoop<S, I>,
    commands: CommandSender,
    period: Duration,
}

impl<S: Transport, I: Transport> std::fmt::Debug for SteppedLoop<S, I> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SteppedLoop")
            .field("period", &self.period)
            .finish_non_exhaustive()
    }
}

impl<S: Transport, I: Transport> SteppedLoop<S, I> {
    /// A driver stepping `control`, whose commands arrive from `commands`, at `period`.
    pub fn new(control: ControlLoop<S, I>, commands: CommandSender, period: Duration) -> Self {
        Self {
            control,
            commands,
            period,
        }
    }

    /// The loop (to look at it between jobs).
    pub fn control(&self) -> &ControlLoop<S, I> {
        &self.control
    }

    /// The loop, mutable (to step it between jobs).
    pub fn control_mut(&mut self) -> &mut ControlLoop<S, I> {
        &mut self.control
    }

    /// The control period it steps at.
    pub fn period(&self) -> Duration {
        self.period
    }

    /// Runs `ticks` ticks; false if the loop ended.
    pub fn step_ticks(&mut self, ticks: u64) -> bool {
        (0..ticks).all(|_| self.control.step())
    }

    /// Runs ticks until `done` holds for the loop or `limit` of loop time passed; whether it
    /// held.
    pub fn step_until(
        &mut self,
        limit: Duration,
        mut done: impl FnMut(&mut ControlLoop<S, I>) -> bool,
    ) -> bool {
        for _ in 0..=self.limit_ticks(limit) {
            if done(&mut self.control) {
                return true;
            }
            if !self.control.step() {
                return false;
            }
        }
        done(&mut self.control)
    }

    /// Ends the loop as the daemon's does at shutdown (rest pose, torque off, the bus watchdog
    /// disarmed).
    pub fn shut_down(&mut self) {
        self.control.shut_down();
    }

    fn limit_ticks(&self, limit: Duration) -> u64 {
        let p = self.period.as_nanos().max(1);
        u64::try_from(limit.as_nanos() / p).unwrap_or(u64::MAX)
    }
}

impl<S: Transport, I: Transport> Drop for SteppedLoop<S, I> {
    /// An owner done with its loop ends it quietly; one unwinding from a panic leaves the
    /// loop's own abnormal end (torque off by broadcast, an error logged) to run.
    fn drop(&mut self) {
        if !std::thread::panicking() {
            self.control.release();
        }
    }
}

impl<S: Transport, I: Transport> LoopDriver for SteppedLoop<S, I> {
    fn command(&mut self, command: Command) -> Result<(), EvalFault> {
        let (ack, acked) = sync_channel(1);
        self.commands
            .try_send(Envelope { command, ack })
            .map_err(|_| loop_refused("its command queue is full"))?;
        // The loop takes its commands at the start of a tick.
        if !self.control.step() {
            return Err(EvalFault::Interrupted);
        }
        match acked.try_recv() {
            Ok(Ok(_)) => Ok(()),
            Ok(Err(e)) => Err(loop_refused(&e.message)),
            Err(_) => Err(loop_refused("the command was not taken")),
        }
    }

    fn wait<T>(
        &mut self,
        rx: &Receiver<Result<T, EvalFault>>,
        limit: Duration,
    ) -> Result<T, EvalFault> {
        for _ in 0..=self.limit_ticks(limit) {
            match rx.try_recv() {
                Ok(r) => return r,
                Err(TryRecvError::Disconnected) => return Err(EvalFault::Interrupted),
                Err(TryRecvError::Empty) => {}
            }
            if !self.control.step() {
                return Err(EvalFault::Interrupted);
            }
        }
        rx.try_recv().unwrap_or_else(|_| Err(timed_out(limit)))
    }
}

/// What a [`LoopEvaluator`] evaluates: the experiment's settings it needs.
#[derive(Debug, Clone, PartialEq)]
pub struct EvaluationSettings {
    /// Gait complexity.
    pub complexity: Complexity,
    /// Leg lengths from the genotype (the actuators move before each evaluation).
    pub morphology: bool,
    /// End a walk at the distance by the ground truth (the simulator's position source).
    pub stop_at_distance: bool,
    /// For the status: the experiment.
    pub label: String,
}

impl EvaluationSettings {
    /// The settings of `config`.
    ///
    /// # Errors
    /// A complexity outside [0, 1].
    pub fn of(config: &ExperimentConfig) -> Result<Self, EvalFault> {
        let complexity = Complexity::new(config.complexity).map_err(|e| EvalFault::Other {
            detail: e.to_string(),
        })?;
        Ok(Self {
            complexity,
            morphology: config.morphology,
            stop_at_distance: config.position_source.per_sample(),
            label: config.id.clone(),
        })
    }
}

/// The robot of an experiment, through the control loop (see the [module docs](self)).
#[derive(Debug)]
pub struct LoopEvaluator<D: LoopDriver> {
    driver: D,
    settings: EvaluationSettings,
    stopping: Arc<AtomicBool>,
    gait: Option<(Vec<f64>, Gait)>,
    /// The key of the evaluation being prepared (it seeds the simulator's randomness).
    key: Option<EvaluationKey>,
}

/// The daemon's evaluator: the loop on its own thread.
pub type DaemonEvaluator = LoopEvaluator<OnLoopThread>;

impl DaemonEvaluator {
    /// An evaluator for `config` over the running loop's command channel.
    ///
    /// # Errors
    /// A complexity outside [0, 1].
    pub fn new(
        commands: CommandSender,
        config: &ExperimentConfig,
        stopping: Arc<AtomicBool>,
    ) -> Result<Self, EvalFault> {
        Ok(LoopEvaluator::with_driver(
            OnLoopThread::new(commands),
            EvaluationSettings::of(config)?,
            stopping,
        ))
    }
}

impl<D: LoopDriver> LoopEvaluator<D> {
    /// An evaluator with `settings` through `driver`.
    pub fn with_driver(driver: D, settings: EvaluationSettings, stopping: Arc<AtomicBool>) -> Self {
        Self {
            driver,
            settings,
            stopping,
            gait: None,
            key: None,
        }
    }

    /// The driver.
    pub fn driver(&self) -> &D {
        &self.driver
    }

    /// The driver, mutable.
    pub fn driver_mut(&mut self) -> &mut D {
        &mut self.driver
    }

    /// The flag that, once set, makes every call return [`EvalFault::Interrupted`].
    pub fn stopping(&self) -> Arc<AtomicBool> {
        self.stopping.clone()
    }

    fn check_stopping(&self) -> Result<(), EvalFault> {
        if self.stopping.load(Ordering::SeqCst) {
            Err(EvalFault::Interrupted)
        } else {
            Ok(())
        }
    }

    /// The gait of `genotype` at this evaluator's complexity: the one construction of a gait
    /// from a genotype, on the robot and in simulation.
    ///
    /// # Errors
    /// A genotype the gait refuses.
    pub fn gait_of(&mut self, genotype: &[f64]) -> Result<Gait, EvalFault> {
        if let Some((g, gait)) = &self.gait {
            if g == genotype {
                return Ok(*gait);
            }
        }
        let gait =
            Gait::from_genes(genotype, self.settings.complexity).map_err(|e| EvalFault::Other {
                detail: format!("genotype: {e}"),
            })?;
        self.gait = Some((genotype.to_vec(), gait));
        Ok(gait)
    }

    /// Hands the loop the evaluation of `genotype` (its walk, after the reset) without waiting
    /// for it: its samples or fault arrive on the returned channel.
    ///
    /// # Errors
    /// A genotype the gait refuses, the loop refused the command, or the evaluator is stopping.
    pub fn begin_evaluation(
        &mut self,
        genotype: &[f64],
        spec: &EvalSpec,
    ) -> Result<Receiver<Result<super::control_loop::EvaluationEnd, EvalFault>>, EvalFault> {
        self.check_stopping()?;
        let gait = self.gait_of(genotype)?;
        let (done, rx) = sync_channel(1);
        self.driver.command(Command::RunEvaluation {
            gait: Box::new(gait),
            spec: *spec,
            stop_at_distance: self.settings.stop_at_distance,
            complexity: self.settings.complexity.value(),
            evaluation_seed: self.key.map_or(0, |k| k.seed()),
            label: self.settings.label.clone(),
            done,
        })?;
        Ok(rx)
    }

    fn job(
        &mut self,
        make: impl FnOnce(super::control_loop::JobDone) -> Command,
    ) -> Result<(), EvalFault> {
        self.check_stopping()?;
        let (done, rx) = sync_channel(1);
        self.driver.command(make(done))?;
        self.driver.wait(&rx, JOB_TIMEOUT)
    }
}

impl<D: LoopDriver> Evaluator for LoopEvaluator<D> {
    fn set_key(&mut self, key: EvaluationKey) {
        self.key = Some(key);
    }

    fn set_complexity(&mut self, complexity: Complexity) {
        if complexity != self.settings.complexity {
            self.settings.complexity = complexity;
            // The cached gait read its genes at the old complexity.
            self.gait = None;
        }
    }

    fn prepare(&mut self, genotype: &[f64], _spec: &EvalSpec) -> Result<(), EvalFault> {
        let gait = self.gait_of(genotype)?;
        let lengths_mm = self
            .settings
            .morphology
            .then(|| gait.extensions().channel_lengths_mm());
        self.job(|done| Command::PrepareEvaluation {
            gait: Box::new(gait),
            lengths_mm,
            done,
        })
    }

    fn evaluate(
        &mut self,
        genotype: &[f64],
        spec: &EvalSpec,
    ) -> Result<EvaluationOutcome, EvalFault> {
        let rx = self.begin_evaluation(genotype, spec)?;
        let phenotype = self.gait_of(genotype)?.params().phenotype_json();
        // At real time the walk takes the timeout; a margin for a slow loop.
        // The experiment's validation bounds the timeout; never panic on it all the same.
        let timeout = Duration::try_from_secs_f64(spec.timeout_s * 4.0 + 60.0)
            .unwrap_or(Duration::from_secs(3600));
        match self.driver.wait(&rx, timeout) {
            Ok(end) => Ok(EvaluationOutcome {
                samples: end.samples,
                fell: end.fell,
                phenotype,
            }),
            Err(_) if self.stopping.load(Ordering::SeqCst) => Err(EvalFault::Interrupted),
            Err(fault) => Err(fault),
        }
    }

    fn cool_down(&mut self) -> Result<(), EvalFault> {
        self.job(|done| Command::CoolDown { done })
    }

    fn restart_servos(&mut self) -> Result<(), EvalFault> {
        self.job(|done| Command::RestartServos { done })
    }

    fn rehome_actuators(&mut self) -> Result<(), EvalFault> {
        self.job(|done| Command::RehomeActuators { done })
    }
}
