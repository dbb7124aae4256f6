//! Reports of experiments and grids (`dyret report`): SVG figures like the paper's Figs. 7–10,
//! one self-contained HTML page with the SVGs inlined, and CSVs of every number plotted.
//! See `docs/grid.md`.
//!
//! - **Hypervolume over evaluations** (Fig. 7), one figure per budget: for each complexity the
//!   mean over runs and its 95 % confidence band (Student's t) of the hypervolume of every kept
//!   evaluation so far, after each evaluation.
//! - **Final hypervolume per complexity** (Fig. 8), box plots per budget: the hypervolume of the
//!   final population (`summary.json`, as the paper compares populations). Whiskers min–max,
//!   box quartiles, bar median, cross mean.
//! - **Hypervolume against complexity** (Fig. 9): the mean final hypervolume per budget, 95 %
//!   confidence band shaded, ± one standard deviation as bars.
//! - **Pareto front** of the best run of the best complexity of each budget, over all its kept
//!   evaluations.
//! - **Parameters over the run** (Fig. 10): for that cell, pooled over its runs, a 2-D histogram
//!   of each gait parameter's value against the evaluation number.

pub mod data;
pub mod svg;

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use data::{cells, experiment_dirs, load_experiment, Cell, ExperimentData, Stats};
use svg::{category, esc, ramp, Chart, Margins};

use crate::evolution::PAPER_REFERENCE;

/// The paper's best complexity per budget (§4.2), for the table.
pub fn paper_best(budget: u64) -> Option<&'static str> {
    match budget {
        64 | 128 => Some("10 %"),
        512 | 2048 => Some("about 30 %"),
        8192 => Some("40–100 %"),
        _ => None,
    }
}

/// What [`write_report`] wrote.
#[derive(Debug, Clone)]
pub struct ReportFiles {
    /// The HTML page.
    pub html: PathBuf,
    /// The SVG files.
    pub svgs: Vec<PathBuf>,
    /// The CSV files.
    pub csvs: Vec<PathBuf>,
    /// Experiments read.
    pub experiments: usize,
    /// Of which finished.
    pub finished: usize,
}

/// A report failure.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// Reading the directory or writing a file.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// An experiment that does not read.
    #[error("{0}")]
    Experiment(#[from] crate::supervisor::SupervisorError),
    /// Nothing to report.
    #[error("{0}: no experiment directory (with a config.json) there")]
    Empty(PathBuf),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn pct(c: f64) -> String {
    format!("{:.0} %", c * 100.0)
}

fn name_of(e: &ExperimentData) -> String {
    e.dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| e.config.id.clone())
}

/// The complexity's colour in a grid spanning `range`.
fn complexity_color(c: f64, range: (f64, f64)) -> String {
    if range.1 > range.0 {
        ramp((c - range.0) / (range.1 - range.0))
    } else {
        ramp(0.3)
    }
}

fn fig7(exps: &[ExperimentData], cells: &[Cell], budget: u64, range: (f64, f64)) -> String {
    let mut curves = Vec::new();
    let mut y_max: f64 = 0.0;
    let step = (budget as usize).div_ceil(300).max(1);
    for cell in cells.iter().filter(|c| c.budget == budget) {
        let (mut xs, mut lo, mut hi, mut mean) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        // Only as far as every run of the cell got: a mean over fewer runs further on would jump.
        // Finished runs only (a run still going would cut the curves short), unless none is.
        let finished: Vec<usize> = cell
            .runs
            .iter()
            .copied()
            .filter(|&i| exps[i].finished)
            .collect();
        let runs = if finished.is_empty() {
            &cell.runs
        } else {
            &finished
        };
        let longest = runs
            .iter()
            .map(|&i| exps[i].archive_hv.len())
            .min()
            .unwrap_or(0);
        let mut k = 0;
        while k < longest {
            let k_at = (k + step - 1).min(longest - 1);
            let vals: Vec<f64> = runs
                .iter()
                .filter_map(|&i| exps[i].archive_hv.get(k_at).copied())
                .collect();
            if let Some(s) = Stats::of(&vals) {
                xs.push((k_at + 1) as f64);
                mean.push(s.mean);
                lo.push(s.mean - s.ci95);
                hi.push(s.mean + s.ci95);
                y_max = y_max.max(s.mean + s.ci95);
            }
            k += step;
        }
        curves.push((cell.complexity, xs, lo, hi, mean));
    }
    let mut chart = Chart::new(
        760.0,
        420.0,
        &format!("Hypervolume over evaluations, budget {budget} (mean, 95 % CI)"),
        "evaluations",
        "hypervolume of the evaluations so far",
        (0.0, budget as f64),
        (0.0, y_max.max(1e-6) * 1.05),
    );
    for (c, xs, lo, hi, mean) in &curves {
        let color = complexity_color(*c, range);
        chart.band(xs, lo, hi, &color);
        let pts: Vec<(f64, f64)> = xs.iter().copied().zip(mean.iter().copied()).collect();
        chart.line(&pts, &color, 1.8);
        chart.legend(&pct(*c), &color);
    }
    chart.finish()
}

fn fig8(exps: &[ExperimentData], cells: &[Cell], budget: u64, range: (f64, f64)) -> String {
    let row: Vec<(&Cell, Stats, Vec<f64>)> = cells
        .iter()
        .filter(|c| c.budget == budget)
        .filter_map(|c| {
            let f = c.finals(exps);
            Stats::of(&f).map(|s| (c, s, f))
        })
        .collect();
    let y_max = row.iter().map(|r| r.1.max).fold(0.0, f64::max);
    let y_min = row.iter().map(|r| r.1.min).fold(y_max, f64::min);
    let pad = ((y_max - y_min) * 0.08).max(1e-3);
    let mut chart = Chart::new(
        760.0,
        420.0,
        &format!("Final hypervolume per complexity, budget {budget}"),
        "gait complexity (%)",
        "hypervolume of the final population",
        (-5.0, 105.0),
        ((y_min - pad).max(0.0), y_max + pad),
    );
    for (cell, s, finals) in &row {
        let x = cell.complexity * 100.0;
        let color = complexity_color(cell.complexity, range);
        chart.boxplot(x, 3.0, s.min, s.q1, s.median, s.q3, s.max, s.mean, &color);
        let pts: Vec<(f64, f64)> = finals.iter().map(|v| (x + 4.0, *v)).collect();
        chart.dots(&pts, "#333", 1.8, 0.7);
    }
    chart.finish()
}

fn fig9(exps: &[ExperimentData], cells: &[Cell], budgets: &[u64]) -> String {
    let mut series = Vec::new();
    let mut y_max: f64 = 0.0;
    for &b in budgets {
        let pts: Vec<(f64, Stats)> = cells
            .iter()
            .filter(|c| c.budget == b)
            .filter_map(|c| Stats::of(&c.finals(exps)).map(|s| (c.complexity * 100.0, s)))
            .collect();
        for (_, s) in &pts {
            y_max = y_max.max(s.mean + s.sd.max(s.ci95));
        }
        series.push((b, pts));
    }
    let mut chart = Chart::new(
        760.0,
        420.0,
        "Hypervolume against complexity per budget (mean; bars ± sd, band 95 % CI)",
        "gait complexity (%)",
        "hypervolume of the final population",
        (-5.0, 105.0),
        (0.0, y_max.max(1e-6) * 1.05),
    );
    for (i, (b, pts)) in series.iter().enumerate() {
        let color = category(i);
        let xs: Vec<f64> = pts.iter().map(|p| p.0).collect();
        let lo: Vec<f64> = pts.iter().map(|p| p.1.mean - p.1.ci95).collect();
        let hi: Vec<f64> = pts.iter().map(|p| p.1.mean + p.1.ci95).collect();
        chart.band(&xs, &lo, &hi, color);
        let line: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, p.1.mean)).collect();
        chart.line(&line, color, 2.0);
        chart.dots(&line, color, 3.0, 1.0);
        for (x, s) in pts {
            chart.error_bar(*x, s.mean - s.sd, s.mean + s.sd, color);
        }
        chart.legend(&format!("{b} evaluations"), color);
    }
    chart.finish()
}

fn pareto(e: &ExperimentData) -> String {
    let all: Vec<(f64, f64)> = e
        .kept
        .iter()
        .map(|k| (k.objectives[0], k.objectives[1]))
        .collect();
    let x_max = all.iter().map(|p| p.0).fold(1.0, f64::max);
    let mut chart = Chart::new(
        760.0,
        420.0,
        &format!(
            "Pareto front of {} (hypervolume {:.4})",
            name_of(e),
            e.final_hv
                .unwrap_or_else(|| e.archive_hv.last().copied().unwrap_or(0.0))
        ),
        "speed (m/min)",
        "stability",
        (PAPER_REFERENCE[0], x_max * 1.05),
        (PAPER_REFERENCE[1], 0.0),
    );
    chart.dots(&all, "#999", 2.0, 0.5);
    chart.legend("every evaluation", "#999");
    // The dominated region's staircase, from the top-left to the bottom-right.
    let mut front = e.front.clone();
    front.sort_by(|a, b| a[0].total_cmp(&b[0]));
    let mut stair = Vec::new();
    if let Some(first) = front.first() {
        stair.push((PAPER_REFERENCE[0], first[1]));
    }
    for (i, p) in front.iter().enumerate() {
        stair.push((p[0], p[1]));
        if let Some(next) = front.get(i + 1) {
            stair.push((p[0], next[1]));
        } else {
            stair.push((p[0], PAPER_REFERENCE[1]));
        }
    }
    chart.line(&stair, "#d62728", 1.5);
    let pts: Vec<(f64, f64)> = front.iter().map(|p| (p[0], p[1])).collect();
    chart.dots(&pts, "#d62728", 4.0, 1.0);
    chart.legend("final Pareto front", "#d62728");
    chart.finish()
}

/// 2-D histograms of every parameter against the evaluation number, pooled over `runs`.
fn parameters(exps: &[ExperimentData], runs: &[usize], title: &str) -> String {
    let mut names: Vec<String> = Vec::new();
    for &i in runs {
        for k in &exps[i].kept {
            for (n, _) in &k.phenotype {
                if !names.contains(n) {
                    names.push(n.clone());
                }
            }
        }
    }
    let longest = runs.iter().map(|&i| exps[i].kept.len()).max().unwrap_or(0);
    let (cols, pw, ph) = (4usize, 250.0, 170.0);
    let rows = names.len().div_ceil(cols).max(1);
    let (w, h) = (cols as f64 * pw, rows as f64 * ph + 30.0);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" viewBox="0 0 {w:.0} {h:.0}" font-family="sans-serif" font-size="11">"#
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        s,
        r#"<text x="{:.1}" y="20" text-anchor="middle" font-size="14" font-weight="bold">{}</text>"#,
        w / 2.0,
        esc(title)
    );
    const XB: usize = 32;
    const YB: usize = 20;
    for (n, name) in names.iter().enumerate() {
        let values: Vec<(usize, f64)> = runs
            .iter()
            .flat_map(|&i| {
                exps[i].kept.iter().enumerate().filter_map(|(k, e)| {
                    e.phenotype
                        .iter()
                        .find(|(p, _)| p == name)
                        .map(|(_, v)| (k, *v))
                })
            })
            .collect();
        let lo = values.iter().map(|v| v.1).fold(f64::INFINITY, f64::min);
        let hi = values.iter().map(|v| v.1).fold(f64::NEG_INFINITY, f64::max);
        let (lo, hi) = if hi > lo {
            (lo, hi)
        } else {
            (lo - 0.5, lo + 0.5)
        };
        let mut counts = vec![[0u32; YB]; XB];
        for (k, v) in &values {
            let xb = (k * XB / longest.max(1)).min(XB - 1);
            let yb = (((v - lo) / (hi - lo)) * YB as f64).floor() as usize;
            counts[xb][yb.min(YB - 1)] += 1;
        }
        let peak = counts.iter().flatten().copied().max().unwrap_or(1).max(1);
        let mut chart = Chart::with_margins(
            pw,
            ph,
            name,
            "evaluation",
            "",
            (0.0, longest as f64),
            (lo, hi),
            Margins::COMPACT,
        );
        for (xb, col) in counts.iter().enumerate() {
            for (yb, &c) in col.iter().enumerate() {
                if c == 0 {
                    continue;
                }
                let x0 = xb as f64 * longest as f64 / XB as f64;
                let x1 = (xb + 1) as f64 * longest as f64 / XB as f64;
                let y0 = lo + yb as f64 * (hi - lo) / YB as f64;
                let y1 = lo + (yb + 1) as f64 * (hi - lo) / YB as f64;
                chart.cell(
                    x0,
                    y0,
                    x1,
                    y1,
                    "#08519c",
                    0.15 + 0.85 * c as f64 / peak as f64,
                );
            }
        }
        let panel = chart.finish();
        let (cx, cy) = ((n % cols) as f64 * pw, 30.0 + (n / cols) as f64 * ph);
        let _ = writeln!(s, r#"<g transform="translate({cx:.0},{cy:.0})">"#);
        // Nested <svg> elements keep each panel's coordinates.
        s.push_str(&panel);
        s.push_str("</g>\n");
    }
    s.push_str("</svg>\n");
    s
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn opt(v: Option<f64>) -> String {
    v.map(|v| format!("{v}")).unwrap_or_default()
}

/// Writes the report of the experiment or grid in `dir` into `out` (created).
///
/// # Errors
/// Unreadable experiments, or files that cannot be written.
pub fn write_report(dir: &Path, out: &Path) -> Result<ReportFiles, ReportError> {
    let dirs = experiment_dirs(dir).map_err(io(dir))?;
    if dirs.is_empty() {
        return Err(ReportError::Empty(dir.to_path_buf()));
    }
    let exps: Vec<ExperimentData> = dirs
        .iter()
        .map(|d| load_experiment(d))
        .collect::<Result<_, _>>()?;
    std::fs::create_dir_all(out).map_err(io(out))?;
    let cells = cells(&exps);
    let budgets: Vec<u64> = cells
        .iter()
        .map(|c| c.budget)
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    let complexities: Vec<f64> = cells.iter().map(|c| c.complexity).collect();
    let range = (
        complexities.iter().copied().fold(f64::INFINITY, f64::min),
        complexities
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max),
    );
    let finished = exps.iter().filter(|e| e.finished).count();

    let mut figures: Vec<(String, String, String)> = Vec::new(); // (file, caption, svg)
    let mut best_rows = Vec::new();
    for &b in &budgets {
        figures.push((
            format!("fig7-hypervolume-over-evaluations-e{b}.svg"),
            format!("Hypervolume of the kept evaluations so far over the run, budget {b}: mean per complexity with its 95 % confidence band (paper Fig. 7)."),
            fig7(&exps, &cells, b, range),
        ));
        figures.push((
            format!("fig8-final-hypervolume-e{b}.svg"),
            format!("Hypervolume of the final population per complexity, budget {b}: box (quartiles), bar (median), cross (mean), whiskers (min–max), dots (runs) (paper Fig. 8)."),
            fig8(&exps, &cells, b, range),
        ));
        // The best complexity (highest mean final hypervolume; else the longest run so far).
        let best_cell = cells.iter().filter(|c| c.budget == b).max_by(|x, y| {
            let m = |c: &Cell| Stats::of(&c.finals(&exps)).map(|s| s.mean).unwrap_or(-1.0);
            m(x).total_cmp(&m(y))
        });
        if let Some(cell) = best_cell {
            let best_run = cell.runs.iter().copied().max_by(|&x, &y| {
                let v = |i: usize| {
                    exps[i]
                        .final_hv
                        .or(exps[i].archive_hv.last().copied())
                        .unwrap_or(0.0)
                };
                v(x).total_cmp(&v(y))
            });
            if let Some(r) = best_run {
                figures.push((
                    format!("pareto-e{b}.svg"),
                    format!(
                        "Pareto front of the best run ({}) of the best complexity ({}) for budget {b}, over all its evaluations.",
                        name_of(&exps[r]),
                        pct(cell.complexity)
                    ),
                    pareto(&exps[r]),
                ));
            }
            figures.push((
                format!("fig10-parameters-e{b}.svg"),
                format!(
                    "Gait parameter values tried over the run (2-D histogram, darker = more), complexity {}, budget {b}, pooled over its {} runs (paper Fig. 10).",
                    pct(cell.complexity),
                    cell.runs.len()
                ),
                parameters(
                    &exps,
                    &cell.runs,
                    &format!(
                        "Parameters over the run: complexity {}, budget {b}",
                        pct(cell.complexity)
                    ),
                ),
            ));
            let s = Stats::of(&cell.finals(&exps));
            best_rows.push((b, cell.complexity, s));
        }
    }
    // Fig. 9 first: it sums up the grid.
    figures.insert(
        0,
        (
            "fig9-hypervolume-vs-complexity.svg".into(),
            "Mean final hypervolume against complexity per budget; bars ± one standard deviation, shaded 95 % confidence interval (paper Fig. 9).".into(),
            fig9(&exps, &cells, &budgets),
        ),
    );

    let mut svgs = Vec::new();
    for (file, _, svg) in &figures {
        let p = out.join(file);
        std::fs::write(&p, svg).map_err(io(&p))?;
        svgs.push(p);
    }

    // CSVs.
    let mut per_eval = String::from(
        "experiment,complexity,budget,seed,population,evaluation,generation,speed_m_per_min,stability,archive_hypervolume,population_hypervolume\n",
    );
    let mut params_csv = String::from("experiment,complexity,budget,evaluation,parameter,value\n");
    let mut per_exp = String::from(
        "experiment,complexity,budget,seed,population,evaluations,finished,final_hypervolume,front_size\n",
    );
    for e in &exps {
        let name = csv_field(&name_of(e));
        let c = &e.config;
        for (k, (ev, hv)) in e.kept.iter().zip(&e.archive_hv).enumerate() {
            let n = (k + 1) as u64;
            let pop_hv = e.population_hv.iter().find(|(at, _)| *at == n).map(|p| p.1);
            let _ = writeln!(
                per_eval,
                "{name},{},{},{},{},{n},{},{},{},{hv},{}",
                c.complexity,
                c.evaluations,
                c.seed,
                e.population,
                ev.generation,
                ev.objectives[0],
                ev.objectives[1],
                opt(pop_hv)
            );
            for (p, v) in &ev.phenotype {
                let _ = writeln!(
                    params_csv,
                    "{name},{},{},{n},{},{v}",
                    c.complexity,
                    c.evaluations,
                    csv_field(p)
                );
            }
        }
        let _ = writeln!(
            per_exp,
            "{name},{},{},{},{},{},{},{},{}",
            c.complexity,
            c.evaluations,
            c.seed,
            e.population,
            e.kept.len(),
            e.finished,
            opt(e.final_hv),
            e.front.len()
        );
    }
    let mut per_cell =
        String::from("budget,complexity,runs,finished,mean,sd,ci95,min,q1,median,q3,max\n");
    for cell in &cells {
        let f = cell.finals(&exps);
        match Stats::of(&f) {
            Some(s) => {
                let _ = writeln!(
                    per_cell,
                    "{},{},{},{},{},{},{},{},{},{},{},{}",
                    cell.budget,
                    cell.complexity,
                    cell.runs.len(),
                    s.n,
                    s.mean,
                    s.sd,
                    s.ci95,
                    s.min,
                    s.q1,
                    s.median,
                    s.q3,
                    s.max
                );
            }
            None => {
                let _ = writeln!(
                    per_cell,
                    "{},{},{},0,,,,,,,,",
                    cell.budget,
                    cell.complexity,
                    cell.runs.len()
                );
            }
        }
    }
    let csv_files = [
        ("cells.csv", per_cell, "per budget and complexity: statistics of the final hypervolume"),
        ("experiments.csv", per_exp, "per experiment: final hypervolume and front size"),
        ("hypervolume.csv", per_eval, "per kept evaluation: objectives, hypervolume of the evaluations so far, hypervolume of the population at generation ends"),
        ("parameters.csv", params_csv, "per kept evaluation and gait parameter: its value"),
    ];
    let mut csvs = Vec::new();
    for (file, text, _) in &csv_files {
        let p = out.join(file);
        std::fs::write(&p, text).map_err(io(&p))?;
        csvs.push(p);
    }

    // HTML.
    let mut h = String::new();
    let _ = writeln!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\"/>\n<title>dyret report: {}</title>\n<style>body{{font-family:sans-serif;max-width:1040px;margin:2em auto;padding:0 1em}}table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:3px 8px;text-align:right}}figure{{margin:1.5em 0}}figcaption{{color:#444;max-width:760px}}</style>\n</head>\n<body>",
        esc(&dir.display().to_string())
    );
    let _ = writeln!(
        h,
        "<h1>dyret report</h1>\n<p>{} in <code>{}</code> ({finished} finished; unfinished ones appear in the curves only). Budgets: {}. Complexities: {}. Hypervolume reference point: speed {} m/min, stability {}.</p>",
        if exps.len() == 1 { "1 experiment".to_string() } else { format!("{} experiments", exps.len()) },
        esc(&dir.display().to_string()),
        budgets.iter().map(|b| b.to_string()).collect::<Vec<_>>().join(", "),
        complexities
            .iter()
            .map(|c| pct(*c))
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect::<Vec<_>>()
            .join(", "),
        PAPER_REFERENCE[0],
        PAPER_REFERENCE[1]
    );
    let _ = writeln!(
        h,
        "<h2>Best complexity per budget</h2>\n<table>\n<tr><th>budget</th><th>best complexity here</th><th>mean final hypervolume</th><th>95 % CI</th><th>runs</th><th>paper's best</th></tr>"
    );
    for (b, c, s) in &best_rows {
        let (m, ci, n) = s
            // One run has no spread: no "± 0" that reads like a measured one.
            .map(|s| {
                let ci = if s.n > 1 {
                    format!("± {:.4}", s.ci95)
                } else {
                    "– (one run)".into()
                };
                (format!("{:.4}", s.mean), ci, s.n)
            })
            .unwrap_or_else(|| ("–".into(), "–".into(), 0));
        let _ = writeln!(
            h,
            "<tr><td>{b}</td><td>{}</td><td>{m}</td><td>{ci}</td><td>{n}</td><td>{}</td></tr>",
            if n > 0 { pct(*c) } else { "–".into() },
            paper_best(*b).unwrap_or("–")
        );
    }
    let _ = writeln!(h, "</table>");
    let _ = writeln!(
        h,
        "<h2>Final hypervolume (mean ± sd) per budget and complexity</h2>\n<table>\n<tr><th>budget \\ complexity</th>"
    );
    let cols: Vec<f64> = {
        let mut v: Vec<f64> = complexities.clone();
        v.sort_by(f64::total_cmp);
        v.dedup();
        v
    };
    for c in &cols {
        let _ = write!(h, "<th>{}</th>", pct(*c));
    }
    let _ = writeln!(h, "</tr>");
    for &b in &budgets {
        let _ = write!(h, "<tr><th>{b}</th>");
        for c in &cols {
            let cell = cells
                .iter()
                .find(|x| x.budget == b && (x.complexity - c).abs() < 1e-9);
            let text = cell
                .and_then(|x| Stats::of(&x.finals(&exps)))
                .map(|s| {
                    if s.n > 1 {
                        format!("{:.3} ± {:.3}", s.mean, s.sd)
                    } else {
                        format!("{:.3} (one run)", s.mean)
                    }
                })
                .unwrap_or_else(|| "–".into());
            let _ = write!(h, "<td>{text}</td>");
        }
        let _ = writeln!(h, "</tr>");
    }
    let _ = writeln!(h, "</table>\n<h2>Figures</h2>");
    for (file, caption, svg) in &figures {
        let _ = writeln!(
            h,
            "<figure id=\"{}\">\n{}<figcaption>{} (<a href=\"{}\">{}</a>)</figcaption>\n</figure>",
            esc(file.trim_end_matches(".svg")),
            svg,
            esc(caption),
            esc(file),
            esc(file)
        );
    }
    let _ = writeln!(h, "<h2>Data</h2>\n<ul>");
    for (file, _, what) in &csv_files {
        let _ = writeln!(
            h,
            "<li><a href=\"{}\">{}</a>: {}</li>",
            esc(file),
            esc(file),
            esc(what)
        );
    }
    let _ = writeln!(h, "</ul>\n</body>\n</html>");
    let html = out.join("index.html");
    std::fs::write(&html, h).map_err(io(&html))?;
    Ok(ReportFiles {
        html,
        svgs,
        csvs,
        experiments: exps.len(),
        finished,
    })
}
