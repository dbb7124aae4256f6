//! What an experiment is: everything that decides its result, saved as `config.json`.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::evolution::{
    population_rounded, ConfigError as EngineConfigError, FitnessConfig, MutationConfig,
    Nsga2Config, PopulationRounding,
};

use super::schedule::{
    check_switch_points, is_generation_end, stages, widenings, ScheduleError, ScheduleStage,
    ScheduleStep,
};
use super::terrain::{Terrain, TerrainError};
use crate::gait::params::MORPHOLOGY_PARAMS;
pub use crate::gait::params::{GAIT_GENES, MORPHOLOGY_GENES};

/// How long one evaluation runs: until the robot has walked `distance_m` forward or `timeout_s`
/// has passed, whichever comes first (paper §3.3: 1 m or 10 s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EvalSpec {
    /// Forward distance that ends the evaluation, in metres.
    pub distance_m: f64,
    /// Time that ends the evaluation, in seconds.
    pub timeout_s: f64,
}

impl Default for EvalSpec {
    /// The paper's 1 m or 10 s.
    fn default() -> Self {
        Self {
            distance_m: 1.0,
            timeout_s: 10.0,
        }
    }
}

/// Where the forward displacement (the speed objective) comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PositionSource {
    /// The simulator's ground truth, in the samples' `forward_m`.
    #[default]
    SimGroundTruth,
    /// The distance the operator measures and enters at the reset prompt
    /// ([`Operator::distance_walked_m`](super::Operator::distance_walked_m)). The control loop
    /// cannot see the distance, so only the timeout ends an evaluation.
    Operator,
    /// Motion capture (the daemon's `[mocap]`): the trunk's pose per sample, in the samples'
    /// `forward_m`, as with the ground truth.
    MotionCapture,
}

impl PositionSource {
    /// Whether the control loop sees the position every tick (ground truth, motion capture):
    /// then the samples carry it, the distance is scored from them and a walk ends at the
    /// distance.
    #[must_use]
    pub fn per_sample(self) -> bool {
        matches!(self, Self::SimGroundTruth | Self::MotionCapture)
    }
}

/// What happens when an evaluation faults (overheating, lost communication, a stuck actuator…).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RetryPolicy {
    /// Automatic retries of the same individual after a fault; the next fault goes to the operator.
    pub max_retries: u32,
    /// Whether a fall is scored as the paper does (speed 0, stability −1) or treated as a fault.
    pub fall: FallPolicy,
}

impl Default for RetryPolicy {
    /// Two automatic retries; falls scored as in the paper.
    fn default() -> Self {
        Self {
            max_retries: 2,
            fall: FallPolicy::Score,
        }
    }
}

/// What a fall means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum FallPolicy {
    /// A valid evaluation with the fall fitness (speed 0, stability −1), as in the paper.
    #[default]
    Score,
    /// A fault, retried per the policy.
    Fault,
}

/// One experiment: a run of NSGA-II on the robot or in simulation. Everything here decides the
/// result; nothing else does (not the timing, not interruptions, not the order of retries).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// Names the experiment and its directory under the state directory: 1–64 characters of
    /// `[A-Za-z0-9._-]`, not starting with a dot.
    pub id: String,
    /// Free text for the researcher (not used by the run).
    #[serde(default)]
    pub description: String,
    /// Gait complexity in [0, 1] (paper §3.2); with a schedule, the complexity it starts at.
    pub complexity: f64,
    /// Switches to higher complexities during the run (the command line's
    /// `--complexity-schedule 0:c0,E1:c1,…` without its first pair, which is `complexity`);
    /// empty for a fixed complexity.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub complexity_schedule: Vec<ScheduleStep>,
    /// Evaluation budget: kept evaluations (discarded and faulted ones do not count). It must
    /// end a generation (a multiple of the population; with a schedule, of the last stage's
    /// population counted from where that stage begins).
    pub evaluations: u64,
    /// Smaller budgets read along the run: the summary records the population's hypervolume
    /// and front when each is spent (ascending, each at a generation end and below
    /// `evaluations`, which is always read).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub budgets: Vec<u64>,
    /// Population size; `None` takes the paper's size for the complexity.
    #[serde(default)]
    pub population: Option<usize>,
    /// How the paper's population size for the complexity is rounded to a power of two
    /// (when `population` is `None`).
    #[serde(default)]
    pub population_rounding: PopulationRounding,
    /// Seed of the engine's RNG.
    pub seed: u64,
    /// Whether the femur and tibia lengths are evolved (two extra genes, last in the genotype).
    #[serde(default)]
    pub morphology: bool,
    /// When an evaluation ends.
    #[serde(default)]
    pub evaluation: EvalSpec,
    /// Where the forward displacement comes from.
    #[serde(default)]
    pub position_source: PositionSource,
    /// What a fault leads to.
    #[serde(default)]
    pub retry: RetryPolicy,
    /// Fitness parameters.
    #[serde(default)]
    pub fitness: FitnessConfig,
    /// Mutation operator (default: the paper's σ = 1/6 on every gene, reflected).
    #[serde(default)]
    pub mutation: MutationConfig,
    /// On the simulated robot: its noise and randomisation (the MTi-30's measurement errors,
    /// drawn per evaluation from the evaluation's key) — the world's one noise switch. Ignored
    /// on the robot, whose noise is its own. New experiments have it on; a configuration
    /// written before the simulator had noise lacks the field and reads as off, as it ran.
    #[serde(default)]
    pub sim_noise: bool,
    /// No evaluation is spent on a genotype the run has already bred (the engine's
    /// `unique_genotypes`). New experiments have it on; a configuration written before the
    /// option lacks the field and reads as off, as it ran.
    #[serde(default)]
    pub unique_genotypes: bool,
    /// On the simulated robot: the ground it walks on (absent: flat, as every experiment
    /// before terrains). Refused on the robot, whose ground is the lab's.
    #[serde(default, skip_serializing_if = "Terrain::is_flat")]
    pub terrain: Terrain,
}

/// The longest evaluation an experiment may ask for, s (the paper's is 10 s).
pub const MAX_EVAL_TIMEOUT_S: f64 = 600.0;

/// The longest distance an evaluation may be asked to walk, m (the paper's is 1 m).
pub const MAX_EVAL_DISTANCE_M: f64 = 100.0;

/// An unusable experiment configuration.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ConfigError {
    /// The id cannot name a directory.
    #[error(
        "experiment id {0:?} must be 1-64 characters of [A-Za-z0-9._-], not starting with '.'"
    )]
    Id(String),
    /// Complexity outside [0, 1] or NaN.
    #[error("complexity must be in [0, 1], got {0}")]
    Complexity(f64),
    /// No evaluations.
    #[error("the evaluation budget must be at least one generation ({population}), got {budget}")]
    BudgetTooSmall {
        /// The budget.
        budget: u64,
        /// The population size.
        population: usize,
    },
    /// The budget would end in the middle of a generation.
    #[error(
        "the evaluation budget {budget} does not end a generation (population {population} \
         from {since} evaluations on)"
    )]
    BudgetNotMultiple {
        /// The budget.
        budget: u64,
        /// The population size of the stage it falls in.
        population: usize,
        /// Where that stage begins (0 without a complexity schedule).
        since: u64,
    },
    /// A non-positive, non-finite or absurd evaluation length.
    #[error(
        "evaluation distance must be in (0, {MAX_EVAL_DISTANCE_M}] m and the timeout in (0, \
         {MAX_EVAL_TIMEOUT_S}] s, got {distance_m} m, {timeout_s} s"
    )]
    EvalSpec {
        /// Distance.
        distance_m: f64,
        /// Timeout.
        timeout_s: f64,
    },
    /// Bad fitness parameters.
    #[error("fitness: alpha must be finite and >= 0 and min_samples >= 2")]
    Fitness,
    /// The engine refuses the population or mutation settings.
    #[error("engine: {0}")]
    Engine(#[from] EngineConfigError),
    /// A complexity schedule that does not widen or cannot switch where it says.
    #[error(transparent)]
    Schedule(#[from] ScheduleError),
    /// A terrain the simulator cannot build.
    #[error(transparent)]
    Terrain(#[from] TerrainError),
    /// A budget read along the run that the run cannot stop at.
    #[error(
        "budget {budget} read along the run must be a multiple of the population {population}, \
         below the final budget {evaluations}, and listed once in ascending order"
    )]
    Budget {
        /// The budget.
        budget: u64,
        /// The population size.
        population: usize,
        /// The final budget.
        evaluations: u64,
    },
}

impl ExperimentConfig {
    /// Where `self` (in a directory) and `wanted` (asked for now) differ, one line per leaf
    /// field, e.g. `seed: 1 in the directory, 2 asked for`: what a refusal to resume names.
    pub fn differences(&self, wanted: &Self) -> Vec<String> {
        fn walk(
            path: &str,
            have: &serde_json::Value,
            want: &serde_json::Value,
            out: &mut Vec<String>,
        ) {
            use serde_json::Value;
            match (have, want) {
                (Value::Object(a), Value::Object(b)) => {
                    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
                    keys.dedup();
                    let mut seen = std::collections::BTreeSet::new();
                    for k in keys {
                        if !seen.insert(k) {
                            continue;
                        }
                        let sub = if path.is_empty() {
                            k.clone()
                        } else {
                            format!("{path}.{k}")
                        };
                        walk(
                            &sub,
                            a.get(k).unwrap_or(&Value::Null),
                            b.get(k).unwrap_or(&Value::Null),
                            out,
                        );
                    }
                }
                (a, b) if a != b => {
                    out.push(format!("{path}: {a} in the directory, {b} asked for"))
                }
                _ => {}
            }
        }
        let (Ok(have), Ok(want)) = (serde_json::to_value(self), serde_json::to_value(wanted))
        else {
            return vec!["(the configurations cannot be compared)".into()];
        };
        let mut out = Vec::new();
        walk("", &have, &want, &mut out);
        out
    }

    /// An experiment with the paper's settings for everything not given: population from the
    /// complexity, 1 m or 10 s, simulated ground truth, two retries, no morphology.
    pub fn new(id: impl Into<String>, complexity: f64, evaluations: u64, seed: u64) -> Self {
        Self {
            id: id.into(),
            description: String::new(),
            complexity,
            complexity_schedule: Vec::new(),
            evaluations,
            budgets: Vec::new(),
            population: None,
            population_rounding: PopulationRounding::default(),
            seed,
            morphology: false,
            evaluation: EvalSpec::default(),
            position_source: PositionSource::default(),
            retry: RetryPolicy::default(),
            fitness: FitnessConfig::default(),
            mutation: MutationConfig::default(),
            sim_noise: true,
            unique_genotypes: true,
            terrain: Terrain::Flat,
        }
    }

    /// Genes per genotype: 16, or 18 with morphology.
    pub fn genotype_len(&self) -> usize {
        GAIT_GENES + if self.morphology { MORPHOLOGY_GENES } else { 0 }
    }

    /// The population size the run starts with: as configured, else the paper's for the
    /// (starting) complexity.
    pub fn population_size(&self) -> Result<usize, ConfigError> {
        match self.population {
            Some(p) => Ok(p),
            None => population_rounded(self.complexity, self.population_rounding)
                .map_err(|_| ConfigError::Complexity(self.complexity)),
        }
    }

    /// The run's stages (one for a fixed complexity): where each begins, its complexity and
    /// its population.
    pub fn stages(&self) -> Result<Vec<ScheduleStage>, ConfigError> {
        if !(0.0..=1.0).contains(&self.complexity) {
            return Err(ConfigError::Complexity(self.complexity));
        }
        Ok(stages(
            self.complexity,
            &self.complexity_schedule,
            self.population,
            self.population_rounding,
        )?)
    }

    /// The complexity of stage `stage` (the engine's count of widenings applied); the last
    /// one for a count beyond the schedule.
    pub fn complexity_of_stage(&self, stage: usize) -> f64 {
        match stage.checked_sub(1) {
            None => self.complexity,
            Some(i) => self
                .complexity_schedule
                .get(i)
                .or(self.complexity_schedule.last())
                .map_or(self.complexity, |s| s.complexity),
        }
    }

    /// Sets the complexity and its schedule from `EVALUATIONS:COMPLEXITY,…` (first pair at 0).
    ///
    /// # Errors
    /// The schedule does not parse ([`super::schedule::parse_schedule`]); `self` is unchanged.
    pub fn set_complexity_schedule(&mut self, text: &str) -> Result<(), ScheduleError> {
        let (start, steps) = super::schedule::parse_schedule(text)?;
        self.complexity = start;
        self.complexity_schedule = steps;
        Ok(())
    }

    /// The complexity as a user writes it: `0.2`, or the schedule `0:0.1,512:0.3`.
    pub fn complexity_text(&self) -> String {
        if self.complexity_schedule.is_empty() {
            self.complexity.to_string()
        } else {
            super::schedule::format_schedule(self.complexity, &self.complexity_schedule)
        }
    }

    /// The population of each stage, `32` or `8 → 32 → 64`.
    pub fn population_text(&self) -> Result<String, ConfigError> {
        Ok(self
            .stages()?
            .iter()
            .map(|s| s.population.to_string())
            .collect::<Vec<_>>()
            .join(" → "))
    }

    /// The highest complexity the run reaches (what a safety cap is checked against).
    pub fn max_complexity(&self) -> f64 {
        self.complexity_schedule
            .iter()
            .map(|s| s.complexity)
            .fold(self.complexity, f64::max)
    }

    /// Generations the budget buys.
    pub fn generations(&self) -> Result<u64, ConfigError> {
        let stages = self.stages()?;
        let mut generations = 0;
        for (i, stage) in stages.iter().enumerate() {
            let end = stages
                .get(i + 1)
                .map_or(self.evaluations, |next| next.since)
                .min(self.evaluations);
            generations += end.saturating_sub(stage.since) / stage.population as u64;
        }
        Ok(generations)
    }

    /// The engine configuration this experiment starts with.
    pub fn engine_config(&self) -> Result<Nsga2Config, ConfigError> {
        let mut cfg = Nsga2Config::new(self.population_size()?, self.genotype_len());
        cfg.mutation = self.mutation;
        cfg.unique_genotypes = self.unique_genotypes;
        Ok(cfg)
    }

    /// The engine this experiment starts with: its configuration, seed and the widenings of
    /// its complexity schedule.
    pub fn engine(&self) -> Result<crate::evolution::Nsga2, ConfigError> {
        let schedule = widenings(&self.stages()?, self.morphology);
        Ok(crate::evolution::Nsga2::with_schedule(
            self.engine_config()?,
            self.seed,
            schedule,
        )?)
    }

    /// `self` as an experiment written before the unique-genotype option would have stored it:
    /// where the `config.json` at `path` lacks `unique_genotypes` (it ran without the rule), the
    /// same settings with the rule off. So the command that created such an experiment still
    /// resumes it, as it ran.
    ///
    /// # Errors
    /// `path` unreadable or not JSON.
    pub fn as_written_before_options(
        &self,
        path: &std::path::Path,
    ) -> Result<Self, super::journal::JournalError> {
        let raw: serde_json::Value = super::journal::read_json(path)?;
        let mut old = self.clone();
        if raw.get("unique_genotypes").is_none() {
            old.unique_genotypes = false;
        }
        Ok(old)
    }

    /// Every budget the run is read at: `budgets`, then `evaluations`.
    pub fn read_budgets(&self) -> Vec<u64> {
        let mut all = self.budgets.clone();
        all.push(self.evaluations);
        all
    }

    /// Checks every setting.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !valid_id(&self.id) {
            return Err(ConfigError::Id(self.id.clone()));
        }
        if !(0.0..=1.0).contains(&self.complexity) {
            return Err(ConfigError::Complexity(self.complexity));
        }
        let engine = self.engine_config()?;
        engine.validate()?;
        let population = engine.population_size;
        if self.evaluations < population as u64 {
            return Err(ConfigError::BudgetTooSmall {
                budget: self.evaluations,
                population,
            });
        }
        let stages = self.stages()?;
        check_switch_points(&stages, self.evaluations)?;
        // Budgets must end generations of the stage they fall in.
        let population_at =
            |budget: u64| super::schedule::stage_ending_at(&stages, budget).population;
        if !is_generation_end(&stages, self.evaluations) {
            let stage = super::schedule::stage_ending_at(&stages, self.evaluations);
            return Err(ConfigError::BudgetNotMultiple {
                budget: self.evaluations,
                population: stage.population,
                since: stage.since,
            });
        }
        let mut previous = 0;
        for &budget in &self.budgets {
            let population = population_at(budget);
            if budget <= previous
                || budget >= self.evaluations
                || !is_generation_end(&stages, budget)
            {
                return Err(ConfigError::Budget {
                    budget,
                    population,
                    evaluations: self.evaluations,
                });
            }
            previous = budget;
        }
        let EvalSpec {
            distance_m,
            timeout_s,
        } = self.evaluation;
        // Bounded here, where every experiment is checked: the daemon's job deadline and sample
        // buffer are sized from the timeout, and a walk of hours is no gait evaluation.
        if !(distance_m > 0.0
            && distance_m <= MAX_EVAL_DISTANCE_M
            && timeout_s > 0.0
            && timeout_s <= MAX_EVAL_TIMEOUT_S)
        {
            return Err(ConfigError::EvalSpec {
                distance_m,
                timeout_s,
            });
        }
        self.terrain.validate()?;
        if !(self.fitness.alpha.is_finite() && self.fitness.alpha >= 0.0)
            || self.fitness.min_samples < 2
        {
            return Err(ConfigError::Fitness);
        }
        Ok(())
    }
}

fn valid_id(id: &str) -> bool {
    (1..=64).contains(&id.len())
        && !id.starts_with('.')
        && id
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'))
}

/// Total leg extension in mm that a genotype asks for (femur + tibia), or `None` without
/// morphology genes. Used to order a generation so the slow linear actuators move little.
pub fn leg_extension_mm(genotype: &[f64], morphology: bool) -> Option<f64> {
    if !morphology || genotype.len() < GAIT_GENES + MORPHOLOGY_GENES {
        return None;
    }
    // The gait module's mapping of the two genes (full range: lo + g·(hi − lo)).
    let tail = &genotype[genotype.len() - MORPHOLOGY_GENES..];
    let mm = |spec: &crate::gait::params::ParamSpec, g: f64| spec.min + g * (spec.max - spec.min);
    Some(mm(&MORPHOLOGY_PARAMS[0], tail[0]) + mm(&MORPHOLOGY_PARAMS[1], tail[1]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_defaults() {
        let c = ExperimentConfig::new("real-0.2", 0.2, 64, 1);
        c.validate().unwrap();
        assert_eq!(c.population_size().unwrap(), 16);
        assert_eq!(c.genotype_len(), 16);
        assert_eq!(c.generations().unwrap(), 4);
        assert_eq!(c.evaluation, EvalSpec::default());
        let mut m = c.clone();
        m.morphology = true;
        assert_eq!(m.genotype_len(), 18);
    }

    #[test]
    fn json_round_trip_and_defaults() {
        let c = ExperimentConfig::new("a", 0.0, 64, 7);
        let json = serde_json::to_string(&c).unwrap();
        let back: ExperimentConfig = serde_json::from_str(&json).unwrap();
        assert_eq!(back, c);
        let minimal: ExperimentConfig =
            serde_json::from_str(r#"{"id":"b","complexity":0.0,"evaluations":8,"seed":1}"#)
                .unwrap();
        minimal.validate().unwrap();
        assert_eq!(minimal.retry, RetryPolicy::default());
        // Written before these options: as it ran.
        assert!(!minimal.unique_genotypes);
        assert!(minimal.budgets.is_empty());
        assert_eq!(minimal.population_rounding, PopulationRounding::Log2);
        assert!(
            serde_json::from_str::<ExperimentConfig>(
                r#"{"id":"b","complexity":0.0,"evaluations":8,"seed":1,"typo":1}"#
            )
            .is_err(),
            "unknown fields are refused, so a typo cannot silently change an experiment"
        );
    }

    #[test]
    fn validation_errors_are_typed() {
        let ok = ExperimentConfig::new("x", 0.0, 64, 1);
        let with = |f: &dyn Fn(&mut ExperimentConfig)| {
            let mut c = ok.clone();
            f(&mut c);
            c.validate().unwrap_err()
        };
        assert!(matches!(
            with(&|c| c.id = String::new()),
            ConfigError::Id(_)
        ));
        assert!(matches!(
            with(&|c| c.id = "../x".into()),
            ConfigError::Id(_)
        ));
        assert!(matches!(
            with(&|c| c.id = ".hidden".into()),
            ConfigError::Id(_)
        ));
        assert!(matches!(
            with(&|c| c.complexity = f64::NAN),
            ConfigError::Complexity(_)
        ));
        assert!(matches!(
            with(&|c| c.evaluations = 4),
            ConfigError::BudgetTooSmall { .. }
        ));
        assert!(matches!(
            with(&|c| c.evaluations = 65),
            ConfigError::BudgetNotMultiple { .. }
        ));
        assert!(matches!(
            with(&|c| c.evaluation.timeout_s = 0.0),
            ConfigError::EvalSpec { .. }
        ));
        assert!(matches!(
            with(&|c| c.population = Some(1)),
            ConfigError::Engine(_)
        ));
        assert!(matches!(
            with(&|c| c.fitness.min_samples = 1),
            ConfigError::Fitness
        ));
        for budgets in [vec![24], vec![64], vec![32, 16], vec![16, 16], vec![128]] {
            let mut c = ok.clone();
            c.population = Some(16);
            c.budgets = budgets.clone();
            assert!(
                matches!(c.validate(), Err(ConfigError::Budget { .. })),
                "{budgets:?}"
            );
        }
        let mut read_along = ok.clone();
        read_along.budgets = vec![16, 32];
        read_along.validate().unwrap();
        assert_eq!(read_along.read_budgets(), vec![16, 32, 64]);
    }

    #[test]
    fn leg_extension_uses_the_last_two_genes() {
        let mut g = vec![0.0; 18];
        g[16] = 0.5;
        g[17] = 1.0;
        assert_eq!(leg_extension_mm(&g, true), Some(25.0 + 95.0));
        assert_eq!(leg_extension_mm(&g, false), None);
        assert_eq!(leg_extension_mm(&g[..16], true), None);
    }
}
