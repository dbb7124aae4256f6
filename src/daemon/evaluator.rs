//! [`DaemonEvaluator`]: the supervisor's [`Evaluator`] in the daemon, driving the robot through
//! the control loop's commands (the devices never leave the loop's thread).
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
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError};
use std::sync::Arc;
use std::time::Duration;

use super::control_loop::{Command, CommandSender};
use super::service::send_command;
use crate::gait::{Complexity, Gait, Genotype, LegExtensions};
use crate::supervisor::{
    EvalFault, EvalSpec, EvaluationOutcome, Evaluator, ExperimentConfig, PositionSource,
};

/// Longest wall-clock wait for a preparation or a maintenance job (the actuators move at
/// 1 mm/s; a cool-down can take minutes).
pub const JOB_TIMEOUT: Duration = Duration::from_secs(30 * 60);

/// The robot of a daemon-run experiment (see the [module docs](self)).
#[derive(Debug)]
pub struct DaemonEvaluator {
    commands: CommandSender,
    complexity: Complexity,
    morphology: bool,
    stop_at_distance: bool,
    experiment: String,
    stopping: Arc<AtomicBool>,
    gait: Option<(Vec<f64>, Gait)>,
}

impl DaemonEvaluator {
    /// An evaluator for `config` over the loop's command channel.
    ///
    /// # Errors
    /// A complexity outside [0, 1].
    pub fn new(
        commands: CommandSender,
        config: &ExperimentConfig,
        stopping: Arc<AtomicBool>,
    ) -> Result<Self, EvalFault> {
        let complexity = Complexity::new(config.complexity).map_err(|e| EvalFault::Other {
            detail: e.to_string(),
        })?;
        Ok(Self {
            commands,
            complexity,
            morphology: config.morphology,
            stop_at_distance: config.position_source == PositionSource::SimGroundTruth,
            experiment: config.id.clone(),
            stopping,
            gait: None,
        })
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

    fn gait_of(&mut self, genotype: &[f64]) -> Result<Gait, EvalFault> {
        if let Some((g, gait)) = &self.gait {
            if g == genotype {
                return Ok(*gait);
            }
        }
        let g = Genotype::from_slice(genotype).map_err(|e| EvalFault::Other {
            detail: format!("genotype: {e}"),
        })?;
        let gait = Gait::new(&g, self.complexity, LegExtensions::default());
        self.gait = Some((genotype.to_vec(), gait));
        Ok(gait)
    }

    fn send(&self, command: Command) -> Result<(), EvalFault> {
        send_command(&self.commands, command)
            .map(|_| ())
            .map_err(|e| EvalFault::CommFailure {
                detail: format!("control loop: {}", e.message),
            })
    }

    fn wait<T>(
        &self,
        rx: &Receiver<Result<T, EvalFault>>,
        timeout: Duration,
    ) -> Result<T, EvalFault> {
        match rx.recv_timeout(timeout) {
            Ok(r) => r,
            Err(RecvTimeoutError::Timeout) => Err(EvalFault::Other {
                detail: format!("the control loop did not finish within {timeout:?}"),
            }),
            Err(RecvTimeoutError::Disconnected) => Err(EvalFault::Interrupted),
        }
    }

    fn job(
        &self,
        make: impl FnOnce(super::control_loop::JobDone) -> Command,
    ) -> Result<(), EvalFault> {
        self.check_stopping()?;
        let (done, rx) = sync_channel(1);
        self.send(make(done))?;
        self.wait(&rx, JOB_TIMEOUT)
    }
}

impl Evaluator for DaemonEvaluator {
    fn prepare(&mut self, genotype: &[f64], _spec: &EvalSpec) -> Result<(), EvalFault> {
        let gait = self.gait_of(genotype)?;
        let lengths_mm = self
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
        self.check_stopping()?;
        let gait = self.gait_of(genotype)?;
        let phenotype = gait.params().phenotype_json();
        let (done, rx) = sync_channel(1);
        self.send(Command::RunEvaluation {
            gait: Box::new(gait),
            spec: *spec,
            stop_at_distance: self.stop_at_distance,
            label: self.experiment.clone(),
            done,
        })?;
        // At real time the walk takes the timeout; a margin for a slow loop.
        // The experiment's validation bounds the timeout; never panic on it all the same.
        let timeout = Duration::try_from_secs_f64(spec.timeout_s * 4.0 + 60.0)
            .unwrap_or(Duration::from_secs(3600));
        match self.wait(&rx, timeout) {
            Ok(samples) => Ok(EvaluationOutcome {
                samples,
                fell: false,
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
