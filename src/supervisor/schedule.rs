//! Complexity schedules: a run that starts simple and widens its gait's ranges as evaluations
//! accumulate (the paper's proposed future work), as the experiment's configuration states it.
//!
//! A schedule is written `EVALUATIONS:COMPLEXITY,…`, e.g. `0:0.1,512:0.3,2048:0.6`: the run
//! starts at complexity 0.1 and, once 512 evaluations are kept, every parameter's range widens
//! to complexity 0.3's and the population grows to 0.3's size; likewise at 2048. Complexities
//! never decrease, so each range contains the one before and every individual keeps its gait
//! (see [`crate::evolution::widening`]). A switch point must end a generation of the stage
//! before it, so the switch happens exactly there.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::evolution::{population_rounded, PopulationRounding, Widening};
use crate::gait::params::ranges_at;

/// One switch of a schedule: from `after_evaluations` kept evaluations on, `complexity`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleStep {
    /// Kept evaluations at which the switch happens (a generation end of the stage before).
    pub after_evaluations: u64,
    /// The complexity from then on.
    pub complexity: f64,
}

/// A schedule string that does not parse, or a schedule that does not widen.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ScheduleError {
    /// Not `EVALUATIONS:COMPLEXITY` pairs separated by commas.
    #[error(
        "complexity schedule {0:?}: expected EVALUATIONS:COMPLEXITY pairs separated by commas, \
         e.g. 0:0.1,512:0.3"
    )]
    Syntax(String),
    /// The first pair is not at 0 evaluations.
    #[error("complexity schedule {0:?} must start at 0 evaluations (the starting complexity)")]
    NoStart(String),
    /// A complexity outside [0, 1].
    #[error("complexity schedule: complexity {0} is not in [0, 1]")]
    Complexity(f64),
    /// Switch points out of order, or complexities that decrease.
    #[error(
        "complexity schedule: switch at {after} evaluations to {complexity} does not come after \
         the one before it, or lowers the complexity (schedules only widen)"
    )]
    Order {
        /// The switch point.
        after: u64,
        /// Its complexity.
        complexity: f64,
    },
    /// A switch point in the middle of a generation of the stage before it.
    #[error(
        "complexity schedule: the switch at {after} evaluations is not at a generation end of \
         the stage before it (population {population} from {since} evaluations)"
    )]
    NotAGenerationEnd {
        /// The switch point.
        after: u64,
        /// The population before the switch.
        population: usize,
        /// Where that stage began.
        since: u64,
    },
    /// A switch at or after the final budget.
    #[error(
        "complexity schedule: the switch at {after} evaluations is not before the budget \
         {evaluations}"
    )]
    AfterBudget {
        /// The switch point.
        after: u64,
        /// The final budget.
        evaluations: u64,
    },
}

/// Parses `EVALUATIONS:COMPLEXITY,…` into the starting complexity and the switches after it.
///
/// # Errors
/// Bad syntax, no pair at 0, a complexity outside [0, 1], switches out of order or lowering
/// the complexity.
pub fn parse_schedule(text: &str) -> Result<(f64, Vec<ScheduleStep>), ScheduleError> {
    let syntax = || ScheduleError::Syntax(text.to_string());
    let mut pairs = Vec::new();
    for part in text.split(',') {
        let (at, c) = part.trim().split_once(':').ok_or_else(syntax)?;
        let at: u64 = at.trim().parse().map_err(|_| syntax())?;
        let c: f64 = c.trim().parse().map_err(|_| syntax())?;
        pairs.push(ScheduleStep {
            after_evaluations: at,
            complexity: c,
        });
    }
    let Some((first, rest)) = pairs.split_first() else {
        return Err(syntax());
    };
    if first.after_evaluations != 0 {
        return Err(ScheduleError::NoStart(text.to_string()));
    }
    check_order(first.complexity, rest)?;
    Ok((first.complexity, rest.to_vec()))
}

/// The schedule written back as `0:c,EVALUATIONS:COMPLEXITY,…` (what [`parse_schedule`] reads).
pub fn format_schedule(start: f64, steps: &[ScheduleStep]) -> String {
    std::iter::once(format!("0:{start}"))
        .chain(
            steps
                .iter()
                .map(|s| format!("{}:{}", s.after_evaluations, s.complexity)),
        )
        .collect::<Vec<_>>()
        .join(",")
}

fn check_order(start: f64, steps: &[ScheduleStep]) -> Result<(), ScheduleError> {
    if !(0.0..=1.0).contains(&start) {
        return Err(ScheduleError::Complexity(start));
    }
    let (mut after, mut complexity) = (0u64, start);
    for s in steps {
        if !(0.0..=1.0).contains(&s.complexity) {
            return Err(ScheduleError::Complexity(s.complexity));
        }
        if s.after_evaluations <= after || s.complexity < complexity {
            return Err(ScheduleError::Order {
                after: s.after_evaluations,
                complexity: s.complexity,
            });
        }
        after = s.after_evaluations;
        complexity = s.complexity;
    }
    Ok(())
}

/// A run's stages: where each begins, its complexity and its population.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScheduleStage {
    /// Kept evaluations at which it begins (0 for the first).
    pub since: u64,
    /// Its complexity.
    pub complexity: f64,
    /// Its population (μ = λ).
    pub population: usize,
}

/// The stages of a run starting at `start` with `steps`; each stage's population is `fixed`
/// if given, else the paper's for its complexity under `rounding`.
///
/// # Errors
/// A complexity outside [0, 1] or out of order.
pub fn stages(
    start: f64,
    steps: &[ScheduleStep],
    fixed: Option<usize>,
    rounding: PopulationRounding,
) -> Result<Vec<ScheduleStage>, ScheduleError> {
    check_order(start, steps)?;
    let population = |c: f64| match fixed {
        Some(p) => Ok(p),
        None => population_rounded(c, rounding).map_err(|_| ScheduleError::Complexity(c)),
    };
    let mut out = vec![ScheduleStage {
        since: 0,
        complexity: start,
        population: population(start)?,
    }];
    for s in steps {
        out.push(ScheduleStage {
            since: s.after_evaluations,
            complexity: s.complexity,
            population: population(s.complexity)?,
        });
    }
    Ok(out)
}

/// The stage the kept evaluation count `evaluations` falls in, for a count at a generation end:
/// a switch point belongs to the stage it ends.
pub fn stage_ending_at(stages: &[ScheduleStage], evaluations: u64) -> &ScheduleStage {
    stages
        .iter()
        .rev()
        .find(|s| s.since < evaluations)
        .unwrap_or(&stages[0])
}

/// Checks that every switch ends a generation of the stage before it and comes before the
/// final budget `evaluations`.
///
/// # Errors
/// The first switch that does not.
pub fn check_switch_points(
    stages: &[ScheduleStage],
    evaluations: u64,
) -> Result<(), ScheduleError> {
    for pair in stages.windows(2) {
        let (before, next) = (&pair[0], &pair[1]);
        if !(next.since - before.since).is_multiple_of(before.population as u64) {
            return Err(ScheduleError::NotAGenerationEnd {
                after: next.since,
                population: before.population,
                since: before.since,
            });
        }
        if next.since >= evaluations {
            return Err(ScheduleError::AfterBudget {
                after: next.since,
                evaluations,
            });
        }
    }
    Ok(())
}

/// Whether a kept evaluation count is a generation end of its stage (budgets must be).
pub fn is_generation_end(stages: &[ScheduleStage], evaluations: u64) -> bool {
    let stage = stage_ending_at(stages, evaluations);
    evaluations > stage.since && (evaluations - stage.since).is_multiple_of(stage.population as u64)
}

/// The engine's widenings for `stages`: each switch's gene ranges before and after, for a
/// genotype with or without the morphology genes.
pub fn widenings(stages: &[ScheduleStage], morphology: bool) -> Vec<Widening> {
    stages
        .windows(2)
        .map(|pair| Widening {
            after_evaluations: pair[1].since,
            population_size: pair[1].population,
            from: ranges_at(pair[0].complexity, morphology),
            to: ranges_at(pair[1].complexity, morphology),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_formats_the_documented_example() {
        let (start, steps) = parse_schedule("0:0.1,512:0.3,2048:0.6").unwrap();
        assert_eq!(start, 0.1);
        assert_eq!(
            steps,
            vec![
                ScheduleStep {
                    after_evaluations: 512,
                    complexity: 0.3
                },
                ScheduleStep {
                    after_evaluations: 2048,
                    complexity: 0.6
                }
            ]
        );
        assert_eq!(format_schedule(start, &steps), "0:0.1,512:0.3,2048:0.6");
    }

    #[test]
    fn bad_schedules_get_typed_errors() {
        for (text, want) in [
            ("", "Syntax"),
            ("0:0.1,512", "Syntax"),
            ("0:x", "Syntax"),
            ("64:0.1", "NoStart"),
            ("0:1.5", "Complexity"),
            ("0:0.3,64:0.1", "Order"),
            ("0:0.1,64:0.2,64:0.3", "Order"),
        ] {
            let err = parse_schedule(text).unwrap_err();
            assert!(format!("{err:?}").starts_with(want), "{text}: {err:?}");
        }
    }

    #[test]
    fn switch_points_must_end_generations() {
        let (start, steps) = parse_schedule("0:0,100:0.5").unwrap();
        let st = stages(&start, &steps);
        assert!(matches!(
            check_switch_points(&st, 1024),
            Err(ScheduleError::NotAGenerationEnd { population: 8, .. })
        ));
        let (start, steps) = parse_schedule("0:0,128:0.5").unwrap();
        let st = stages(&start, &steps);
        assert_eq!(check_switch_points(&st, 1024), Ok(()));
        assert!(matches!(
            check_switch_points(&st, 128),
            Err(ScheduleError::AfterBudget { .. })
        ));
        // 0.5 → 32: 128 + 32k are generation ends, 128 + 8 is not.
        assert!(is_generation_end(&st, 128));
        assert!(is_generation_end(&st, 160));
        assert!(!is_generation_end(&st, 136));
        assert_eq!(stage_ending_at(&st, 128).complexity, 0.0);
        assert_eq!(stage_ending_at(&st, 160).complexity, 0.5);
    }

    fn stages(start: &f64, steps: &[ScheduleStep]) -> Vec<ScheduleStage> {
        super::stages(*start, steps, None, PopulationRounding::Log2).unwrap()
    }
}
