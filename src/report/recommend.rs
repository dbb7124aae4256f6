//! `dyret recommend`: the complexity to use for an evaluation budget, from a grid's runs.
//!
//! The runs are the population hypervolumes each (complexity, seed) reached at each budget —
//! read from a grid directory, or from a `runs.csv` (`budget,complexity,seed,hypervolume`, the
//! file `dyret report` writes; the project's own study ships as one). At the budget asked for
//! (or the largest one the grid read below it) the analysis of [`super::analysis`] runs, and the
//! recommendation is the **simplest complexity not detectably worse than the best**: the best
//! mean where the omnibus test rejects and every other complexity is significantly worse, else
//! the lowest complexity among the best and those not distinguishable from it, and the lowest
//! complexity of the grid where there is no detectable difference at all. Simple gaits are the
//! safe ones on the robot, so a difference the data cannot show is not worth their risk.

use std::fmt::Write as _;

use super::analysis::{analyse, BudgetAnalysis, Verdict};
use super::data::{Cell, ExperimentData};

/// One run's population hypervolume at one budget.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunValue {
    /// The budget.
    pub budget: u64,
    /// The complexity.
    pub complexity: f64,
    /// The run's seed.
    pub seed: u64,
    /// The population's hypervolume when the budget was spent.
    pub hypervolume: f64,
}

/// Why there is no recommendation.
#[derive(Debug, thiserror::Error)]
pub enum RecommendError {
    /// A line of a runs file that does not parse.
    #[error("line {line}: {reason}")]
    Parse {
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// No run at or below the budget.
    #[error("no run was read at or below {budget} evaluations (the grid's budgets: {have})")]
    NoBudget {
        /// The budget asked for.
        budget: u64,
        /// The budgets there are.
        have: String,
    },
}

/// The runs of a grid's cells.
pub fn run_values(cells: &[Cell]) -> Vec<RunValue> {
    cells
        .iter()
        .flat_map(|c| {
            c.values.iter().map(|v| RunValue {
                budget: c.budget,
                complexity: c.complexity,
                seed: v.0,
                hypervolume: v.2,
            })
        })
        .collect()
}

/// `runs.csv`: a header and one line per run and budget.
pub fn runs_csv(values: &[RunValue]) -> String {
    let mut s = String::from("budget,complexity,seed,hypervolume\n");
    for v in values {
        let _ = writeln!(
            s,
            "{},{},{},{}",
            v.budget, v.complexity, v.seed, v.hypervolume
        );
    }
    s
}

/// Parses a `runs.csv` (lines starting with `#` are comments).
///
/// # Errors
/// A line that is not four numbers, a header other than `runs_csv`'s.
pub fn parse_runs_csv(text: &str) -> Result<Vec<RunValue>, RecommendError> {
    let mut out = Vec::new();
    let mut header = false;
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        if !header {
            if line != "budget,complexity,seed,hypervolume" {
                return Err(RecommendError::Parse {
                    line: line_no,
                    reason: format!(
                        "expected the header budget,complexity,seed,hypervolume, found {line:?}"
                    ),
                });
            }
            header = true;
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        let bad = |reason: String| RecommendError::Parse {
            line: line_no,
            reason,
        };
        if f.len() != 4 {
            return Err(bad(format!("expected 4 fields, found {}", f.len())));
        }
        let budget = f[0]
            .parse()
            .map_err(|_| bad(format!("budget {:?}", f[0])))?;
        let complexity: f64 = f[1]
            .parse()
            .map_err(|_| bad(format!("complexity {:?}", f[1])))?;
        let seed = f[2].parse().map_err(|_| bad(format!("seed {:?}", f[2])))?;
        let hypervolume: f64 = f[3]
            .parse()
            .map_err(|_| bad(format!("hypervolume {:?}", f[3])))?;
        if !(0.0..=1.0).contains(&complexity) || !hypervolume.is_finite() {
            return Err(bad(
                "complexity outside [0, 1] or a hypervolume not finite".into()
            ));
        }
        out.push(RunValue {
            budget,
            complexity,
            seed,
            hypervolume,
        });
    }
    Ok(out)
}

/// The runs of loaded experiments.
pub fn runs_of_experiments(exps: &[ExperimentData]) -> Vec<RunValue> {
    run_values(&super::data::cells(exps))
}

/// A recommendation.
#[derive(Debug, Clone)]
pub struct Recommendation {
    /// The budget asked for.
    pub requested_budget: u64,
    /// The budget the grid read that it is computed at (the largest at or below the request).
    pub budget: u64,
    /// The complexity to use.
    pub complexity: f64,
    /// Why, in words.
    pub reason: String,
    /// The full analysis at `budget`.
    pub analysis: BudgetAnalysis,
}

/// The recommendation for `budget` from `values`.
///
/// # Errors
/// No run at or below the budget.
pub fn recommend(values: &[RunValue], budget: u64) -> Result<Recommendation, RecommendError> {
    let mut budgets: Vec<u64> = values.iter().map(|v| v.budget).collect();
    budgets.sort_unstable();
    budgets.dedup();
    let Some(&used) = budgets.iter().rev().find(|&&b| b <= budget) else {
        return Err(RecommendError::NoBudget {
            budget,
            have: budgets
                .iter()
                .map(|b| b.to_string())
                .collect::<Vec<_>>()
                .join(", "),
        });
    };
    let at: Vec<&RunValue> = values.iter().filter(|v| v.budget == used).collect();
    let mut cells: Vec<Cell> = Vec::new();
    for v in &at {
        match cells
            .iter_mut()
            .find(|c| (c.complexity - v.complexity).abs() < 1e-9)
        {
            Some(c) => c.values.push((v.seed, 0, v.hypervolume)),
            None => cells.push(Cell {
                budget: used,
                complexity: v.complexity,
                runs: Vec::new(),
                values: vec![(v.seed, 0, v.hypervolume)],
            }),
        }
    }
    for c in &mut cells {
        c.values.sort_by_key(|v| v.0);
    }
    // Paired when every complexity has the same seeds.
    let seeds = |c: &Cell| c.values.iter().map(|v| v.0).collect::<Vec<_>>();
    let paired = cells.len() >= 2 && cells.iter().all(|c| seeds(c) == seeds(&cells[0]));
    let analysis = analyse(&cells, used, paired);
    let pct = |c: f64| format!("{:.0} %", c * 100.0);
    let lowest = analysis
        .rows
        .iter()
        .map(|r| r.complexity)
        .fold(f64::INFINITY, f64::min);
    let (complexity, reason) = match &analysis.verdict {
        Verdict::NotEnoughData => (
            lowest,
            "too few runs to compare complexities: the simplest one".to_string(),
        ),
        Verdict::NoDetectableDifference => (
            lowest,
            format!(
                "{}: the simplest complexity, as no other is detectably better",
                analysis.verdict_text()
            ),
        ),
        Verdict::Best {
            best,
            not_distinguishable,
        } => {
            let simplest = not_distinguishable.iter().copied().fold(*best, f64::min);
            let reason = if simplest < *best {
                format!(
                    "{}; {} is the simplest of those not detectably worse than the best mean",
                    analysis.verdict_text(),
                    pct(simplest)
                )
            } else {
                analysis.verdict_text()
            };
            (simplest, reason)
        }
    };
    Ok(Recommendation {
        requested_budget: budget,
        budget: used,
        complexity,
        reason,
        analysis,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values(means: &[f64], budget: u64) -> Vec<RunValue> {
        let mut out = Vec::new();
        for (k, m) in means.iter().enumerate() {
            for r in 0..8u64 {
                out.push(RunValue {
                    budget,
                    complexity: k as f64 / 10.0,
                    seed: 100 * k as u64 + r,
                    hypervolume: m + 0.1 * (r as f64 - 3.5),
                });
            }
        }
        out
    }

    #[test]
    fn the_simplest_not_detectably_worse() {
        // No effect: the simplest.
        let r = recommend(&values(&[10.0, 10.0, 10.0], 64), 64).unwrap();
        assert_eq!(r.complexity, 0.0);
        assert!(
            r.reason.contains("no detectable difference"),
            "{}",
            r.reason
        );
        // 20 % and 30 % are equally best, far above 0 % and 10 %: 20 %.
        let r = recommend(&values(&[10.0, 10.0, 16.0, 16.0], 512), 1000).unwrap();
        assert_eq!((r.budget, r.requested_budget), (512, 1000));
        assert_eq!(r.complexity, 0.2, "{}", r.reason);
        assert!(recommend(&values(&[1.0, 2.0], 64), 32).is_err());
    }

    #[test]
    fn runs_csv_round_trips_and_bad_lines_are_typed() {
        let v = values(&[10.0, 11.0], 128);
        assert_eq!(parse_runs_csv(&runs_csv(&v)).unwrap(), v);
        let err = parse_runs_csv("budget,complexity,seed,hypervolume\n64,2,1,3\n").unwrap_err();
        assert!(
            matches!(err, RecommendError::Parse { line: 2, .. }),
            "{err}"
        );
        assert!(parse_runs_csv("a,b\n").is_err());
    }
}
