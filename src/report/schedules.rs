//! Complexity schedules against fixed complexities: per budget every arm's population
//! hypervolume (one run per seed, its longest), a Kruskal–Wallis test over all arms, and for
//! each schedule a Mann–Whitney U test against the fixed complexity with the highest mean,
//! Holm-adjusted over the schedules; and the arms' hypervolume over evaluations.
//!
//! Schedules do not sit on a complexity axis, so they get their own section and figure; the
//! report's figures and tables of fixed complexities are drawn from the fixed arms alone.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use super::data::{population_curve, ExperimentData, Stats};
use super::stats::{holm, kruskal_wallis, mann_whitney_u, Test};
use super::svg::{category, esc, Chart};

/// One arm: a fixed complexity or a schedule, with its runs (one per seed, the longest).
#[derive(Debug)]
pub struct Arm<'a> {
    /// `30 %` or the schedule as written, `0:0,256:0.3`.
    pub label: String,
    /// Whether it is a schedule.
    pub scheduled: bool,
    /// Its runs, by seed.
    pub runs: Vec<&'a ExperimentData>,
}

/// The arms of `exps`: fixed complexities ascending, then schedules in order of their text.
pub fn arms(exps: &[ExperimentData]) -> Vec<Arm<'_>> {
    // Fixed arms sort by complexity (key 0, the complexity's ordered bits), schedules after.
    let mut by_arm: BTreeMap<(u8, i64, String), BTreeMap<u64, &ExperimentData>> = BTreeMap::new();
    for e in exps {
        let c = &e.config;
        let key = if c.complexity_schedule.is_empty() {
            (0, (c.complexity * 1e9).round() as i64, String::new())
        } else {
            (1, 0, c.complexity_text())
        };
        let slot = by_arm.entry(key).or_default().entry(c.seed).or_insert(e);
        if slot.kept.len() < e.kept.len() {
            *slot = e;
        }
    }
    by_arm
        .into_iter()
        .map(|((kind, c, text), runs)| Arm {
            label: if kind == 0 {
                format!("{:.0} %", c as f64 / 1e7)
            } else {
                text
            },
            scheduled: kind == 1,
            runs: runs.into_values().collect(),
        })
        .collect()
}

/// One arm at one budget.
#[derive(Debug, Clone)]
pub struct ArmRow {
    /// The arm's label.
    pub label: String,
    /// Whether it is a schedule.
    pub scheduled: bool,
    /// Its runs' hypervolumes at the budget (runs that got there).
    pub values: Vec<f64>,
    /// Their statistics.
    pub stats: Option<Stats>,
    /// For a schedule: Mann–Whitney U against the best fixed arm, and its Holm-adjusted p.
    pub against_best_fixed: Option<(Test, f64)>,
}

/// The comparison at one budget.
#[derive(Debug, Clone)]
pub struct BudgetComparison {
    /// The budget.
    pub budget: u64,
    /// Kruskal–Wallis over every arm with runs at the budget.
    pub omnibus: Option<Test>,
    /// The fixed arm with the highest mean.
    pub best_fixed: Option<String>,
    /// Every arm, fixed ones first.
    pub rows: Vec<ArmRow>,
}

/// Compares the arms at `budget`.
pub fn compare(arms: &[Arm<'_>], budget: u64) -> BudgetComparison {
    let mut rows: Vec<ArmRow> = arms
        .iter()
        .map(|a| {
            let values: Vec<f64> = a
                .runs
                .iter()
                .filter_map(|e| e.hypervolume_at(budget))
                .collect();
            ArmRow {
                label: a.label.clone(),
                scheduled: a.scheduled,
                stats: Stats::of(&values),
                values,
                against_best_fixed: None,
            }
        })
        .collect();
    let groups: Vec<Vec<f64>> = rows
        .iter()
        .filter(|r| !r.values.is_empty())
        .map(|r| r.values.clone())
        .collect();
    let best = rows
        .iter()
        .enumerate()
        .filter(|(_, r)| !r.scheduled)
        .filter_map(|(i, r)| r.stats.map(|s| (i, s.mean)))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i);
    if let Some(b) = best {
        let reference = rows[b].values.clone();
        let tests: Vec<(usize, Test)> = rows
            .iter()
            .enumerate()
            .filter(|(_, r)| r.scheduled)
            .filter_map(|(i, r)| mann_whitney_u(&r.values, &reference).map(|t| (i, t)))
            .collect();
        let adjusted = holm(&tests.iter().map(|(_, t)| t.p_value).collect::<Vec<_>>());
        for ((i, t), p) in tests.into_iter().zip(adjusted) {
            rows[i].against_best_fixed = Some((t, p));
        }
    }
    BudgetComparison {
        budget,
        omnibus: kruskal_wallis(&groups),
        best_fixed: best.map(|b| rows[b].label.clone()),
        rows,
    }
}

/// The arms' population hypervolume over evaluations: the mean over each arm's runs at every
/// generation end all its runs reached (schedules drawn thicker).
pub fn figure(arms: &[Arm<'_>], largest: u64) -> String {
    let mut curves = Vec::new();
    let mut y_max: f64 = 0.0;
    for arm in arms {
        let pts: Vec<(f64, f64)> = population_curve(&arm.runs, largest)
            .into_iter()
            .map(|(a, s)| (a as f64, s.mean))
            .collect();
        y_max = pts.iter().map(|p| p.1).fold(y_max, f64::max);
        curves.push((arm, pts));
    }
    let mut chart = Chart::new(
        760.0,
        420.0,
        "Population hypervolume over evaluations: fixed complexities and schedules (mean over runs)",
        "evaluations",
        "hypervolume of the population",
        (0.0, largest as f64),
        (0.0, y_max.max(1e-6) * 1.05),
    );
    for (i, (arm, pts)) in curves.iter().enumerate() {
        let color = category(i);
        chart.line(pts, color, if arm.scheduled { 3.0 } else { 1.4 });
        let kind = if arm.scheduled { "schedule " } else { "" };
        chart.legend(&format!("{kind}{}", arm.label), color);
    }
    chart.finish()
}

fn p(t: Option<f64>) -> String {
    t.map(super::analysis::p_text).unwrap_or_else(|| "–".into())
}

/// The section of the report's page: a table per budget.
pub fn html(comparisons: &[BudgetComparison]) -> String {
    let mut h = String::from(
        "<h2>Complexity schedules against fixed complexities</h2>\n<p>Per budget: every arm's population hypervolume over its runs; Kruskal–Wallis over all arms; each schedule against the fixed complexity with the highest mean (Mann–Whitney U, Holm-adjusted over the schedules). The figures and tables above are of the fixed complexities alone.</p>\n",
    );
    for c in comparisons {
        let _ = writeln!(
            h,
            "<h3>{} evaluations</h3>\n<p>Kruskal–Wallis over the arms: p = {}; best fixed complexity: {}.</p>\n<table>\n<tr><th>arm</th><th>runs</th><th>mean</th><th>95 % CI</th><th>median</th><th>p vs best fixed</th><th>Holm-adjusted</th></tr>",
            c.budget,
            p(c.omnibus.map(|t| t.p_value)),
            esc(c.best_fixed.as_deref().unwrap_or("–"))
        );
        for r in &c.rows {
            let (mean, ci, median) =
                r.stats.map_or(("–".into(), "–".into(), "–".into()), |s| {
                    (
                        format!("{:.3}", s.mean),
                        format!("{:.3}–{:.3}", s.mean - s.ci95, s.mean + s.ci95),
                        format!("{:.3}", s.median),
                    )
                });
            let _ = writeln!(
                h,
                "<tr><td class=\"l\">{}{}</td><td>{}</td><td>{mean}</td><td>{ci}</td><td>{median}</td><td>{}</td><td>{}</td></tr>",
                if r.scheduled { "schedule " } else { "" },
                esc(&r.label),
                r.values.len(),
                p(r.against_best_fixed.map(|(t, _)| t.p_value)),
                p(r.against_best_fixed.map(|(_, adj)| adj)),
            );
        }
        h.push_str("</table>\n");
    }
    h
}

/// `schedules.csv`: per budget and arm, the statistics and the test against the best fixed arm.
pub fn csv(comparisons: &[BudgetComparison]) -> String {
    let mut s = String::from(
        "budget,arm,scheduled,n,mean,ci95_low,ci95_high,median,p_against_best_fixed,holm_p_against_best_fixed\n",
    );
    for c in comparisons {
        for r in &c.rows {
            let opt = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{},{},{},{}",
                c.budget,
                // A schedule's pairs separated by ';' here, so the field needs no quoting.
                r.label.replace(',', ";"),
                r.scheduled,
                r.values.len(),
                opt(r.stats.map(|x| x.mean)),
                opt(r.stats.map(|x| x.mean - x.ci95)),
                opt(r.stats.map(|x| x.mean + x.ci95)),
                opt(r.stats.map(|x| x.median)),
                opt(r.against_best_fixed.map(|(t, _)| t.p_value)),
                opt(r.against_best_fixed.map(|(_, a)| a)),
            );
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::supervisor::ExperimentConfig;

    /// A finished run reaching hypervolume `hv` at budget 64.
    fn run(schedule: Option<&str>, complexity: f64, seed: u64, hv: f64) -> ExperimentData {
        let mut config = ExperimentConfig::new(format!("r{seed}"), complexity, 64, seed);
        if let Some(text) = schedule {
            config.set_complexity_schedule(text).unwrap();
        }
        ExperimentData {
            dir: std::path::PathBuf::from(format!("r{seed}")),
            config,
            population: 8,
            finished: true,
            kept: Vec::new(),
            archive_hv: Vec::new(),
            population_hv: vec![(32, hv / 2.0), (64, hv)],
            final_hv: Some(hv),
            front: Vec::new(),
            final_population: Vec::new(),
        }
    }

    #[test]
    fn a_schedule_better_than_every_fixed_arm_is_found_and_a_tie_is_not() {
        let mut exps = Vec::new();
        for seed in 0..10u64 {
            let jitter = seed as f64 * 0.01;
            exps.push(run(None, 0.0, seed, 10.0 + jitter));
            exps.push(run(None, 0.5, 100 + seed, 11.0 + jitter));
            exps.push(run(Some("0:0,32:0.5"), 0.0, 200 + seed, 13.0 + jitter));
            exps.push(run(
                Some("0:0,32:0.3"),
                0.0,
                300 + seed,
                11.0 + jitter + 0.005,
            ));
        }
        let arms = arms(&exps);
        let labels: Vec<&str> = arms.iter().map(|a| a.label.as_str()).collect();
        assert_eq!(labels, ["0 %", "50 %", "0:0,32:0.3", "0:0,32:0.5"]);
        let c = compare(&arms, 64);
        assert_eq!(c.best_fixed.as_deref(), Some("50 %"));
        assert!(c.omnibus.unwrap().p_value < 1e-4);
        let better = &c.rows[3];
        let (test, holm_p) = better.against_best_fixed.unwrap();
        assert!(test.p_value < 1e-3 && holm_p < 0.01, "{test:?} {holm_p}");
        let tie = &c.rows[2];
        assert!(
            tie.against_best_fixed.unwrap().1 > 0.05,
            "{:?}",
            tie.against_best_fixed
        );
        assert!(
            c.rows[0].against_best_fixed.is_none(),
            "fixed arms are not tested"
        );
        // Read along the run too.
        assert_eq!(compare(&arms, 32).rows[3].stats.unwrap().n, 10);
        let csv = csv(&[c]);
        assert!(csv.contains("\n64,0:0;32:0.5,true,10,"), "{csv}");
    }
}
