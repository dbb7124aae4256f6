//! A deterministic fake robot: the fitness is a fixed function of the genotype (ZDT1, turned into
//! two maximised objectives), delivered through samples that the real fitness code scores. For
//! tests of the supervisor and for `dyret-fake-experiment` (the kill -9 test's child process).

use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

use super::config::EvalSpec;
use super::fault::EvalFault;
use super::journal::SampleRecord;
use super::roles::{EvaluationKey, EvaluationOutcome, Evaluator};

/// Sample period of the fake control loop (100 Hz, as the real one).
pub const SAMPLE_PERIOD_S: f64 = 0.01;

/// The target objectives of a genotype: ZDT1 with f₁ = x₀ and f₂ = h·(1 − √(x₀/h)),
/// h = 1 + 9·mean(x₁…), mapped to speed = 10·x₀ m/min and stability = −f₂/10 ∈ [−1, 0]: both
/// maximised, trading off along ZDT1's front.
pub fn zdt_targets(genotype: &[f64]) -> (f64, f64) {
    let x0 = genotype.first().copied().unwrap_or(0.0);
    let rest = genotype.get(1..).unwrap_or(&[]);
    let mean = if rest.is_empty() {
        0.0
    } else {
        rest.iter().sum::<f64>() / rest.len() as f64
    };
    let h = 1.0 + 9.0 * mean;
    let f2 = h * (1.0 - (x0 / h).sqrt());
    (10.0 * x0, -(f2 / 10.0).min(1.0))
}

/// The fake robot. Faults can be scheduled by evaluate-call number.
#[derive(Debug, Clone)]
pub struct ZdtEvaluator {
    /// Samples per evaluation (even, ≥ 10 for the default fitness configuration).
    pub samples: usize,
    /// Faults to return instead of an outcome, keyed by the 0-based `evaluate` call number.
    pub faults: BTreeMap<u64, EvalFault>,
    /// `evaluate` calls that record only 3 samples (too few to score: an invalid fitness).
    pub short: BTreeSet<u64>,
    /// `evaluate` calls in which the robot falls.
    pub falls: BTreeSet<u64>,
    /// Calls made to `evaluate`.
    pub evaluate_calls: u64,
    /// Calls made to `prepare`.
    pub prepare_calls: u64,
    /// Maintenance actions performed, in order ("cool_down", "restart_servos", "rehome").
    pub maintenance: Vec<&'static str>,
    /// A wall-clock pause in every evaluation (to give a kill -9 test moments to hit).
    pub delay: Duration,
    /// The keys the supervisor set, in order (one before every preparation).
    pub keys: Vec<EvaluationKey>,
    /// The complexities the supervisor set, in order (one per generation); ZDT1 ignores them.
    pub complexities: Vec<f64>,
}

impl Default for ZdtEvaluator {
    fn default() -> Self {
        Self {
            samples: 20,
            faults: BTreeMap::new(),
            short: BTreeSet::new(),
            falls: BTreeSet::new(),
            evaluate_calls: 0,
            prepare_calls: 0,
            maintenance: Vec::new(),
            delay: Duration::ZERO,
            keys: Vec::new(),
            complexities: Vec::new(),
        }
    }
}

impl ZdtEvaluator {
    /// The samples that score (very nearly) [`zdt_targets`]: forward position growing at the
    /// target speed, roll alternating ±a so that its standard deviation is a = −stability.
    ///
    /// The speed is scaled by 1 + the complexity last set (unchanged at complexity 0), so that
    /// an evaluation read at the wrong stage of a complexity schedule scores differently.
    pub fn samples_for(&self, genotype: &[f64]) -> Vec<SampleRecord> {
        let (speed, stability) = zdt_targets(genotype);
        let speed_m_per_min = speed * (1.0 + self.complexities.last().copied().unwrap_or(0.0));
        let amplitude = -stability;
        (0..self.samples)
            .map(|i| {
                let t = i as f64 * SAMPLE_PERIOD_S;
                let mut s = SampleRecord::zeroed(t);
                s.forward_m = Some(speed_m_per_min / 60.0 * t);
                s.lateral_m = Some(0.0);
                s.accel_mps2 = [0.0, 0.0, 9.81];
                s.orientation_rad = [if i % 2 == 0 { amplitude } else { -amplitude }, 0.0, 0.0];
                s.joint_temperature_c = [40.0; 12];
                s.joint_current_a = [0.5; 12];
                s
            })
            .collect()
    }
}

impl Evaluator for ZdtEvaluator {
    fn set_key(&mut self, key: EvaluationKey) {
        self.keys.push(key);
    }

    fn set_complexity(&mut self, complexity: crate::gait::params::Complexity) {
        self.complexities.push(complexity.value());
    }

    fn prepare(&mut self, _genotype: &[f64], _spec: &EvalSpec) -> Result<(), EvalFault> {
        self.prepare_calls += 1;
        Ok(())
    }

    fn evaluate(
        &mut self,
        genotype: &[f64],
        _spec: &EvalSpec,
    ) -> Result<EvaluationOutcome, EvalFault> {
        let call = self.evaluate_calls;
        self.evaluate_calls += 1;
        if !self.delay.is_zero() {
            std::thread::sleep(self.delay);
        }
        if let Some(fault) = self.faults.get(&call) {
            return Err(fault.clone());
        }
        let mut samples = self.samples_for(genotype);
        if self.short.contains(&call) {
            samples.truncate(3);
        }
        Ok(EvaluationOutcome {
            samples,
            fell: self.falls.contains(&call),
            phenotype: serde_json::json!({ "fake": "zdt1", "genes": genotype.len() }),
        })
    }

    fn cool_down(&mut self) -> Result<(), EvalFault> {
        self.maintenance.push("cool_down");
        Ok(())
    }

    fn restart_servos(&mut self) -> Result<(), EvalFault> {
        self.maintenance.push("restart_servos");
        Ok(())
    }

    fn rehome_actuators(&mut self) -> Result<(), EvalFault> {
        self.maintenance.push("rehome");
        Ok(())
    }
}

/// What a test of resuming needs: a new run of `config` under `root` crashed (as by
/// [`JournalWriter::inject_crash`](super::journal::JournalWriter::inject_crash)) at journal
/// write `after_writes` with `torn_bytes` of that line on disk, then resumed and run to its end
/// on `robot` with the automatic operator retrying faults. Returns the finished run's summary
/// and its supervisor.
///
/// # Panics
/// If the run does not crash at the injected write, or the resumed run does not finish (test
/// scaffolding: a panic is the test's failure).
pub fn crash_then_resume(
    root: &std::path::Path,
    config: &super::ExperimentConfig,
    after_writes: u64,
    torn_bytes: usize,
    robot: &mut ZdtEvaluator,
) -> (super::Summary, super::Supervisor) {
    use super::journal::JournalError;
    use super::{
        AutomaticOperator, Durability, OperatorAction, RunEnd, Supervisor, SupervisorError,
    };
    let mut operator = AutomaticOperator {
        on_fault: OperatorAction::Retry,
    };
    let mut sup = Supervisor::create(root, config.clone()).expect("create the experiment");
    sup.set_durability(Durability::ProcessCrash);
    sup.journal_mut().inject_crash(after_writes, torn_bytes);
    let err = sup
        .run(&mut ZdtEvaluator::default(), &mut operator)
        .expect_err("the injected crash");
    assert!(
        matches!(
            err,
            SupervisorError::Journal(JournalError::InjectedCrash(_))
        ),
        "crash at write {after_writes}: {err}"
    );
    drop(sup);
    let mut sup = Supervisor::resume(&root.join(&config.id)).expect("resume");
    sup.set_durability(Durability::ProcessCrash);
    let RunEnd::Finished(summary) = sup.run(robot, &mut operator).expect("the resumed run") else {
        panic!("crash at write {after_writes}: the resumed run did not finish")
    };
    (summary, sup)
}
