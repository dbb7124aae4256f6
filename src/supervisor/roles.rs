//! Who the supervisor works with: the [`Evaluator`] that runs evaluations on the robot (or the
//! simulator), the [`Operator`] at the prompts, and what they are told and answer.

use serde::{Deserialize, Serialize};

use super::config::EvalSpec;
use super::fault::EvalFault;
use super::journal::{EvaluationRecord, SampleRecord};
use crate::gait::params::Complexity;

/// What the operator (or the retry policy) decides at a prompt.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OperatorAction {
    /// Go on: at a reset prompt, the robot is reset, evaluate; after an evaluation, keep its
    /// result; after a fault, try again.
    Continue,
    /// Do it again: at a reset prompt, prepare again (leg lengths, start pose); after an
    /// evaluation or a fault, drop the result and evaluate the same individual again.
    Retry,
    /// Give this individual back to the engine, which re-issues the same genotype under a new
    /// id; any result of it is dropped. Nothing is lost: it is evaluated again.
    Discard,
    /// Let the servos cool down (torque off until temperatures are safe), then prompt again.
    CoolDown,
    /// Reboot the servos, then prompt again.
    RestartServos,
    /// Home the linear actuators again, then prompt again.
    RehomeActuators,
    /// Pause until the operator resumes.
    Pause,
    /// End a pause (elsewhere the same as `Continue`).
    Resume,
    /// Stop the run now, cleanly; [`Supervisor::resume`] continues where it stopped.
    Abort,
}

impl OperatorAction {
    pub(super) fn is_maintenance(self) -> bool {
        matches!(
            self,
            OperatorAction::CoolDown
                | OperatorAction::RestartServos
                | OperatorAction::RehomeActuators
        )
    }
}

/// What an evaluation returns: the samples the control loop recorded and what the gait was.
#[derive(Debug, Clone, PartialEq)]
pub struct EvaluationOutcome {
    /// The samples, in time order.
    pub samples: Vec<SampleRecord>,
    /// Whether the robot fell.
    pub fell: bool,
    /// The gait parameters the genotype mapped to (journaled as given).
    pub phenotype: serde_json::Value,
}

/// Which evaluation this is, for the simulator's randomness: the run's seed, the candidate, and
/// how many of the candidate's earlier attempts ended with a result or a fault. An attempt lost to
/// a crash (journaled as interrupted) does not count, so the attempt that replaces it has its key
/// and the resumed run evaluates exactly what the uninterrupted one did; a retried or re-tested
/// candidate gets a new key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct EvaluationKey {
    /// The experiment's seed.
    pub run_seed: u64,
    /// The candidate's id.
    pub candidate: u64,
    /// Earlier attempts of the candidate that ended with a result or a fault.
    pub try_no: u32,
}

impl EvaluationKey {
    /// The key as one seed (SplitMix64 over its parts: neighbouring keys give unrelated seeds).
    pub fn seed(&self) -> u64 {
        let mut z = self.run_seed;
        for part in [self.candidate, u64::from(self.try_no)] {
            z = (z ^ part).wrapping_add(0x9E37_79B9_7F4A_7C15);
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
        }
        z
    }
}

/// The robot (real or simulated) as the supervisor drives it.
pub trait Evaluator {
    /// The individuals about to be evaluated (with the key each would be evaluated with), in the
    /// order the supervisor will take them: called
    /// once a generation's queue is formed (after its `generation_asked` line, and again with
    /// what is left of it when a run resumes). A hint only — the supervisor still calls
    /// [`Evaluator::prepare`] and [`Evaluator::evaluate`] for each, in order, and journals each
    /// as before. An evaluator whose results depend on the genotype alone may compute them ahead
    /// (in parallel) here; the default does nothing.
    fn upcoming(&mut self, _upcoming: &[(Vec<f64>, EvaluationKey)], _spec: &EvalSpec) {}
    /// The complexity the genotypes from now on are to be read at (the ranges their genes
    /// select from): called before every generation's [`Evaluator::upcoming`], so a run whose
    /// complexity schedule switches is evaluated at each stage's. Required, so that no
    /// evaluator can keep reading genes at a stale complexity.
    fn set_complexity(&mut self, complexity: Complexity);
    /// The key of the evaluation the next [`Evaluator::prepare`] and [`Evaluator::evaluate`]
    /// are for (called before every preparation). The simulator keys its randomness by it; the
    /// robot has no use for it.
    fn set_key(&mut self, _key: EvaluationKey) {}
    /// Sets the leg lengths for `genotype` and moves to the start pose.
    fn prepare(&mut self, genotype: &[f64], spec: &EvalSpec) -> Result<(), EvalFault>;
    /// Walks the gait until the distance or the timeout of `spec`, recording samples.
    fn evaluate(
        &mut self,
        genotype: &[f64],
        spec: &EvalSpec,
    ) -> Result<EvaluationOutcome, EvalFault>;
    /// Torque off and wait until every temperature is safe again.
    fn cool_down(&mut self) -> Result<(), EvalFault> {
        Ok(())
    }
    /// Reboots the servos and restores their settings.
    fn restart_servos(&mut self) -> Result<(), EvalFault> {
        Ok(())
    }
    /// Homes the linear actuators (retract to the limit switches).
    fn rehome_actuators(&mut self) -> Result<(), EvalFault> {
        Ok(())
    }
}

/// What a prompt is about.
#[derive(Debug, Clone, PartialEq)]
pub struct Context {
    /// The experiment id.
    pub experiment: String,
    /// The generation being evaluated.
    pub generation: u64,
    /// The candidate id.
    pub id: u64,
    /// Its genes.
    pub genotype: Vec<f64>,
    /// Total leg extension it asks for (with morphology).
    pub leg_extension_mm: Option<f64>,
    /// Kept evaluations so far.
    pub evaluations: u64,
    /// The budget.
    pub budget: u64,
    /// Consecutive faults of this individual.
    pub faults_in_a_row: u32,
}

/// The result an operator judges after an evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict<'a> {
    /// The evaluation ran and was scored.
    Evaluated(&'a EvaluationRecord),
    /// It faulted and the retry policy is exhausted.
    Fault(&'a EvalFault),
}

/// The person at the robot (or a script, or the automatic operator of the simulator).
pub trait Operator {
    /// The robot is at the start pose for `ctx`: reset it and confirm (`Continue`), or act.
    fn await_reset(&mut self, ctx: &Context) -> OperatorAction;
    /// An evaluation ended: keep it (`Continue`), or act.
    fn after_evaluation(&mut self, ctx: &Context, verdict: Verdict<'_>) -> OperatorAction;
    /// The run is paused: return `Resume` to go on (or `Abort`, or a maintenance action).
    fn paused(&mut self, _ctx: &Context) -> OperatorAction {
        OperatorAction::Resume
    }
    /// With [`PositionSource::Operator`]: the forward distance walked, in metres, measured at
    /// the reset; `None` if it could not be measured.
    fn distance_walked_m(&mut self, _ctx: &Context) -> Option<f64> {
        None
    }
    /// Who gave the last answer (a terminal, a console client), journaled with it; `None`
    /// when the operator does not say.
    fn answered_by(&self) -> Option<String> {
        None
    }
}

/// The operator of simulated runs: confirms every reset, keeps every result, and answers a
/// fault the policy could not fix with `on_fault` (default `Abort`: a deterministic fault would
/// otherwise loop forever; the experiment stays resumable).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AutomaticOperator {
    /// The answer to a fault the retry policy gave up on.
    pub on_fault: OperatorAction,
}

impl Default for AutomaticOperator {
    fn default() -> Self {
        Self {
            on_fault: OperatorAction::Abort,
        }
    }
}

impl Operator for AutomaticOperator {
    fn await_reset(&mut self, _ctx: &Context) -> OperatorAction {
        OperatorAction::Continue
    }
    fn after_evaluation(&mut self, _ctx: &Context, verdict: Verdict<'_>) -> OperatorAction {
        match verdict {
            Verdict::Evaluated(_) => OperatorAction::Continue,
            Verdict::Fault(_) => self.on_fault,
        }
    }
}
