//! Evolution engine: NSGA-II as the paper runs it (§3.3), behind a resumable ask/tell interface.
//!
//! Pure and deterministic for a seed: no I/O, no clocks, one ChaCha8 RNG inside the engine state.
//! Objectives are maximised throughout (DyRET's are speed and stability); ZDT problems, which are
//! minimised, are negated at the edge. See `docs/evolution.md` for the algorithm, the defaults and
//! where they deviate from Sferes2 and the paper.
//!
//! - [`sort`]: Pareto dominance, non-dominated sorting (O(N log N) for two objectives, O(M·N²) general)
//! - [`crowding`]: crowding distance
//! - [`selection`]: binary tournament and elitist (μ + λ) survival
//! - [`mutation`], [`crossover`]: Gaussian mutation with bounds handling; optional SBX
//! - [`population`]: population size from gait complexity
//! - [`fitness`]: speed and stability from an evaluation's samples
//! - [`hypervolume`]: exact two-objective hypervolume
//! - [`asktell`]: the engine, [`Nsga2`]
//! - [`widening`]: wider gene ranges during a run (complexity schedules), phenotypes kept
//! - [`zdt`]: benchmark problems for validation

pub mod asktell;
pub mod crossover;
pub mod crowding;
pub mod fitness;
pub mod hypervolume;
pub mod mutation;
pub mod population;
pub mod selection;
pub mod sort;
pub mod widening;
pub mod zdt;

pub use asktell::{
    AskTellError, Candidate, ConfigError, Individual, Nsga2, Nsga2Config, StateError, TellOutcome,
};
pub use fitness::{evaluate, Evaluation, FitnessConfig, FitnessError, GaitFitness, Sample};
pub use hypervolume::{hypervolume_2d_max, hypervolume_2d_min, PAPER_REFERENCE, ZDT_REFERENCE};
pub use mutation::{Bounds, MutationConfig};
pub use population::{population_for_complexity, population_rounded, PopulationRounding};
pub use widening::{Widening, WideningError};
