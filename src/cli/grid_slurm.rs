//! `dyret grid` on a SLURM cluster: the grid's manifest, a job-array batch script whose task
//! ids are cell indices, the array task itself (`dyret grid task`), and `dyret grid status`.
//!
//! - **Manifest** (`DIR/grid.json`): every cell the directory's grids asked for, each under a
//!   stable index with its id and its whole experiment configuration — everything that defines
//!   it, so a new grid dimension needs no new format. A later grid into the same directory keeps
//!   the indices of the cells it shares and appends new ones; a cell whose configuration differs
//!   from the manifest's stops it, as the local grid stops on a differing `config.json`.
//! - **Script** (`DIR/slurm/grid.sbatch`): `#SBATCH --array=<indices>` lists the cells that are
//!   neither finished nor running, so a re-submission runs only what is missing or failed; task
//!   `i` runs cell `i` (`SLURM_ARRAY_TASK_ID`) with `--threads` = its CPUs.
//! - **Outcomes** (`DIR/slurm/cells/<id>.jsonl`): each task appends `started`, then `finished`,
//!   `failed` or `terminated` (the scheduler's SIGTERM: time limit, preemption, `scancel`), with
//!   the job ids. A minimal cluster has no accounting, so this is what `dyret grid status` reads,
//!   with `squeue` for what still runs.
//! - Two tasks never write one cell: each cell is one array index, and the experiment's run lock
//!   refuses a second process. A terminated task leaves a journal the next submission resumes.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{bail, Context as _};
use dyret::supervisor::{show_experiment, ExperimentConfig, Status};
use serde::{Deserialize, Serialize};

use super::grid_cell::run_one;

/// The manifest's file name in the grid directory.
pub const MANIFEST_FILE: &str = "grid.json";
/// The manifest's format version.
const MANIFEST_FORMAT: u32 = 1;

/// `--slurm` options of `dyret grid`.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct SlurmArgs {
    /// Write a SLURM job-array batch script (and the manifest) into the grid directory instead
    /// of running the grid here.
    #[arg(long)]
    pub slurm: bool,
    /// Submit the script with `sbatch` and print the job id.
    #[arg(long, requires = "slurm")]
    pub submit: bool,
    /// SLURM partition.
    #[arg(long, requires = "slurm")]
    pub partition: Option<String>,
    /// Time limit per array task (SLURM's format, e.g. `4:00:00`).
    #[arg(long, requires = "slurm")]
    pub time: Option<String>,
    /// CPUs per array task; the task evaluates its generations on that many threads.
    #[arg(long, default_value_t = 1, requires = "slurm")]
    pub cpus_per_task: u32,
    /// Memory per array task (SLURM's format, e.g. `2G`).
    #[arg(long, requires = "slurm")]
    pub mem: Option<String>,
    /// Array tasks running at once (`%K` on the array).
    #[arg(long, requires = "slurm")]
    pub array_limit: Option<u32>,
    /// SLURM account.
    #[arg(long, requires = "slurm")]
    pub account: Option<String>,
}

/// One cell of the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManifestCell {
    /// Its array index.
    pub index: usize,
    /// Its experiment id (directory name).
    pub id: String,
    /// Everything that defines it.
    pub config: ExperimentConfig,
}

/// `grid.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Format version.
    pub format: u32,
    /// Whether a finished cell's sample files are deleted.
    pub discard_samples: bool,
    /// The cells, by index.
    pub cells: Vec<ManifestCell>,
}

impl Manifest {
    /// Reads `DIR/grid.json`, or an empty manifest where there is none.
    pub fn read(dir: &Path) -> anyhow::Result<Self> {
        let path = dir.join(MANIFEST_FILE);
        match std::fs::read_to_string(&path) {
            Ok(text) => {
                let m: Manifest = serde_json::from_str(&text)
                    .with_context(|| format!("{}: not a grid manifest", path.display()))?;
                if m.format != MANIFEST_FORMAT {
                    bail!(
                        "{}: manifest format {} is not {MANIFEST_FORMAT}",
                        path.display(),
                        m.format
                    );
                }
                if m.cells.iter().enumerate().any(|(i, c)| c.index != i) {
                    bail!("{}: cell indices are not 0, 1, 2, …", path.display());
                }
                Ok(m)
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Self {
                format: MANIFEST_FORMAT,
                discard_samples: false,
                cells: Vec::new(),
            }),
            Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
        }
    }

    /// Adds the cells of a grid, keeping the indices of cells already there.
    pub fn merge(&mut self, configs: &[ExperimentConfig]) -> anyhow::Result<()> {
        for c in configs {
            match self.cells.iter().find(|m| m.id == c.id) {
                Some(m) if m.config != *c => bail!(
                    "cell {} of the manifest has another configuration ({}); give this grid \
                     another --state-dir",
                    c.id,
                    m.config.differences(c).join("; ")
                ),
                Some(_) => {}
                None => self.cells.push(ManifestCell {
                    index: self.cells.len(),
                    id: c.id.clone(),
                    config: c.clone(),
                }),
            }
        }
        Ok(())
    }

    /// Writes `DIR/grid.json` atomically.
    pub fn write(&self, dir: &Path) -> anyhow::Result<()> {
        let bytes = serde_json::to_vec_pretty(self)?;
        dyret::supervisor::journal::write_atomic(&dir.join(MANIFEST_FILE), &bytes)?;
        Ok(())
    }
}

/// Where a cell stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CellState {
    /// Finished: its summary is written.
    Done,
    /// A process holds it now, or its job is in the queue.
    Running,
    /// Its last task failed or was terminated, or went away without saying so.
    Failed,
    /// Never started.
    Missing,
}

/// One line of a cell's outcome file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// When.
    pub at_unix_ms: u64,
    /// `started`, `finished`, `failed` or `terminated`.
    pub event: String,
    /// The array job and task (`<job>_<task>`), as `squeue` shows it.
    pub job: Option<String>,
    /// What failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detail: Option<String>,
}

fn outcome_path(dir: &Path, id: &str) -> PathBuf {
    dir.join("slurm").join("cells").join(format!("{id}.jsonl"))
}

/// The outcomes a cell's tasks recorded, oldest first (unreadable lines skipped: a task killed
/// mid-write leaves a partial last line).
pub fn outcomes(dir: &Path, id: &str) -> Vec<Outcome> {
    std::fs::read_to_string(outcome_path(dir, id))
        .map(|t| {
            t.lines()
                .filter_map(|l| serde_json::from_str(l).ok())
                .collect()
        })
        .unwrap_or_default()
}

fn record(dir: &Path, id: &str, event: &str, detail: Option<String>) -> anyhow::Result<()> {
    let path = outcome_path(dir, id);
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    let line = Outcome {
        at_unix_ms: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_millis() as u64)
            .unwrap_or(0),
        event: event.into(),
        job: this_job(),
        detail,
    };
    let mut text = serde_json::to_string(&line)?;
    text.push('\n');
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .with_context(|| format!("opening {}", path.display()))?;
    f.write_all(text.as_bytes())?;
    f.sync_data()?;
    Ok(())
}

/// This process's array job and task, `<job>_<task>`, from SLURM's environment.
fn this_job() -> Option<String> {
    let job = std::env::var("SLURM_ARRAY_JOB_ID").ok()?;
    let task = std::env::var("SLURM_ARRAY_TASK_ID").ok()?;
    Some(format!("{job}_{task}"))
}

/// The array tasks (`<job>_<index>`) that submissions gave cell `index`.
fn submitted_jobs(dir: &Path, index: usize) -> Vec<String> {
    std::fs::read_to_string(dir.join("slurm").join("submissions.jsonl"))
        .map(|t| {
            t.lines()
                .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
                .filter(|v| {
                    v["cells"]
                        .as_array()
                        .is_some_and(|c| c.iter().any(|i| i.as_u64() == Some(index as u64)))
                })
                .filter_map(|v| v["job"].as_str().map(|j| format!("{j}_{index}")))
                .collect()
        })
        .unwrap_or_default()
}

/// The jobs `squeue` lists (`<job>_<task>` for array tasks, pending ranges expanded), or
/// `None` where there is no `squeue`.
fn queued_jobs() -> Option<Vec<String>> {
    let out = Command::new("squeue")
        .args(["--me", "-h", "-r", "-o", "%i"])
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    Some(
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .map(|l| l.trim().to_string())
            .filter(|l| !l.is_empty())
            .collect(),
    )
}

/// A cell's state: its experiment's, its outcomes and the queue's.
pub fn cell_state(dir: &Path, cell: &ManifestCell, queue: Option<&[String]>) -> (CellState, u64) {
    let exp = dir.join(&cell.id);
    let view = exp
        .join(dyret::supervisor::journal::CONFIG_FILE)
        .exists()
        .then(|| show_experiment(&exp).ok())
        .flatten();
    let evaluations = view.as_ref().map(|v| v.evaluations).unwrap_or(0);
    if view.as_ref().is_some_and(|v| v.status == Status::Finished)
        && exp.join(dyret::supervisor::journal::SUMMARY_FILE).exists()
    {
        return (CellState::Done, evaluations);
    }
    if view.as_ref().is_some_and(|v| v.status == Status::Running) {
        // The run lock is held: a process runs it now.
        return (CellState::Running, evaluations);
    }
    let history = outcomes(dir, &cell.id);
    // Queued or running under any job that was given this cell (by `--submit`, or the job the
    // cell's last task recorded, which covers a script submitted by hand once it started).
    let mut jobs = submitted_jobs(dir, cell.index);
    jobs.extend(history.iter().rev().find_map(|o| o.job.clone()));
    let queued = queue.is_some_and(|q| jobs.iter().any(|job| q.iter().any(|j| j == job)));
    match history.last().map(|o| o.event.as_str()) {
        _ if queued => (CellState::Running, evaluations),
        None => (CellState::Missing, evaluations),
        Some(_) => (CellState::Failed, evaluations),
    }
}

/// `dyret grid --slurm`: writes the manifest and the batch script into the grid directory
/// `dir`; with `--submit`, submits.
pub fn write_and_submit(
    dir: &Path,
    slurm: &SlurmArgs,
    discard_samples: bool,
    configs: &[ExperimentConfig],
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir.join("slurm").join("logs"))
        .with_context(|| format!("creating {}", dir.join("slurm").display()))?;
    // Absolute as given (not through symlinks, which a compute node may see elsewhere).
    let dir = std::path::absolute(dir).with_context(|| format!("resolving {}", dir.display()))?;
    let plain = dir.display().to_string();
    if plain
        .chars()
        .any(|c| c.is_whitespace() || "'\"%\\$`".contains(c))
    {
        bail!(
            "{plain}: a grid directory for SLURM must not contain spaces, quotes, %, $, ` or \\ \
             (they would break the batch script's directives)"
        );
    }
    for (flag, value) in [
        ("--partition", &slurm.partition),
        ("--time", &slurm.time),
        ("--mem", &slurm.mem),
        ("--account", &slurm.account),
    ] {
        if let Some(v) = value {
            if v.is_empty()
                || !v
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || "_.:,-+".contains(c))
            {
                bail!("{flag} {v:?}: only letters, digits and _ . : , - + are allowed");
            }
        }
    }
    let mut manifest = Manifest::read(&dir)?;
    manifest.merge(configs)?;
    manifest.discard_samples |= discard_samples;
    manifest.write(&dir)?;
    let queue = queued_jobs();
    if queue.is_none() && slurm.submit {
        bail!(
            "squeue did not answer, so which cells still run or wait cannot be told; nothing was \
             submitted (run `dyret grid status {}` once the controller answers)",
            dir.display()
        );
    }
    let wanted: Vec<&ManifestCell> = manifest
        .cells
        .iter()
        .filter(|c| configs.iter().any(|x| x.id == c.id))
        .collect();
    let todo: Vec<usize> = wanted
        .iter()
        .filter(|c| {
            matches!(
                cell_state(&dir, c, queue.as_deref()).0,
                CellState::Missing | CellState::Failed
            )
        })
        .map(|c| c.index)
        .collect();
    let done = wanted.len() - todo.len();
    if todo.is_empty() {
        println!(
            "grid in {}: all {} cells are done or running; nothing to submit",
            dir.display(),
            wanted.len()
        );
        return Ok(());
    }
    let s = slurm;
    let exe = std::env::current_exe().context("finding this dyret binary")?;
    let mut script = String::from("#!/bin/bash\n");
    script.push_str("#SBATCH --job-name=dyret-grid\n");
    let mut array = ranges(&todo);
    if let Some(k) = s.array_limit {
        array.push_str(&format!("%{k}"));
    }
    script.push_str(&format!("#SBATCH --array={array}\n"));
    script.push_str(&format!("#SBATCH --cpus-per-task={}\n", s.cpus_per_task));
    script.push_str("#SBATCH --ntasks=1\n");
    script.push_str(&format!(
        "#SBATCH --output=\"{}/slurm/logs/%A_%a.out\"\n",
        dir.display()
    ));
    for (flag, value) in [
        ("partition", &s.partition),
        ("time", &s.time),
        ("mem", &s.mem),
        ("account", &s.account),
    ] {
        if let Some(v) = value {
            script.push_str(&format!("#SBATCH --{flag}={v}\n"));
        }
    }
    script.push_str(&format!(
        "# Written by `dyret grid --slurm`: task i runs cell i of {plain}/{MANIFEST_FILE}.\n\
         exec {exe} grid task {dir} --cell \"$SLURM_ARRAY_TASK_ID\" --threads \"${{SLURM_CPUS_PER_TASK:-1}}\"\n",
        plain = dir.display(),
        dir = shell_quote(&dir.display().to_string()),
        exe = shell_quote(&exe.display().to_string()),
    ));
    let script_path = dir.join("slurm").join("grid.sbatch");
    std::fs::write(&script_path, &script)
        .with_context(|| format!("writing {}", script_path.display()))?;
    println!(
        "grid in {}: {} cells ({done} done or running, {} to run); batch script {}",
        dir.display(),
        wanted.len(),
        todo.len(),
        script_path.display()
    );
    if !s.submit {
        println!("submit it with: sbatch {}", script_path.display());
        return Ok(());
    }
    let out = Command::new("sbatch")
        .arg("--parsable")
        .arg(&script_path)
        .output()
        .context("running sbatch (is this a SLURM login node?)")?;
    if !out.status.success() {
        bail!(
            "sbatch refused the script: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let job = String::from_utf8_lossy(&out.stdout)
        .trim()
        .split(';')
        .next()
        .unwrap_or("")
        .to_string();
    let mut log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join("slurm").join("submissions.jsonl"))?;
    writeln!(
        log,
        "{}",
        serde_json::json!({ "job": job, "cells": todo, "script": script_path })
    )?;
    println!("{job}");
    Ok(())
}

/// `0,1,2,5,7,8` → `0-2,5,7-8`.
fn ranges(indices: &[usize]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < indices.len() {
        let mut j = i;
        while j + 1 < indices.len() && indices[j + 1] == indices[j] + 1 {
            j += 1;
        }
        out.push(if i == j {
            indices[i].to_string()
        } else {
            format!("{}-{}", indices[i], indices[j])
        });
        i = j + 1;
    }
    out.join(",")
}

fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// Arguments of `dyret grid task` (what an array task runs).
#[derive(clap::Args, Debug)]
pub struct TaskArgs {
    /// The grid directory (with its `grid.json`).
    pub dir: PathBuf,
    /// The cell's index in the manifest (the array task id).
    #[arg(long)]
    pub cell: usize,
    /// Threads for the cell's generations.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
}

/// `dyret grid task`: runs one cell, recording its outcome; the scheduler's SIGTERM records
/// `terminated` and exits (the journal resumes).
pub fn run_task(args: &TaskArgs) -> anyhow::Result<()> {
    let manifest = Manifest::read(&args.dir)?;
    let Some(cell) = manifest.cells.get(args.cell).cloned() else {
        bail!(
            "{}: no cell {} (the manifest has {})",
            args.dir.display(),
            args.cell,
            manifest.cells.len()
        );
    };
    record(&args.dir, &cell.id, "started", None)?;
    {
        let dir = args.dir.clone();
        let id = cell.id.clone();
        let mut signals = signal_hook::iterator::Signals::new([signal_hook::consts::SIGTERM])?;
        std::thread::spawn(move || {
            if let Some(sig) = signals.forever().next() {
                let _ = record(&dir, &id, "terminated", Some(format!("signal {sig}")));
                // The journal is as a kill leaves it: the next submission resumes the cell.
                std::process::exit(143);
            }
        });
    }
    let bar = indicatif::ProgressBar::hidden();
    match run_one(
        &args.dir,
        cell.config.clone(),
        args.threads.max(1),
        manifest.discard_samples,
        &bar,
    ) {
        Ok(done) => {
            record(&args.dir, &cell.id, "finished", None)?;
            eprintln!(
                "finished {}: hypervolume {:.4}, {} evaluations in {:.1} s",
                done.id, done.hypervolume, done.evaluations, done.seconds
            );
            Ok(())
        }
        Err(e) => {
            record(&args.dir, &cell.id, "failed", Some(format!("{e:#}")))?;
            Err(e)
        }
    }
}

/// Arguments of `dyret grid status`.
#[derive(clap::Args, Debug)]
pub struct StatusArgs {
    /// The grid directory (with its `grid.json`).
    pub dir: PathBuf,
    /// One JSON object per cell, one per line.
    #[arg(long)]
    pub json: bool,
}

/// `dyret grid status`: per cell done / running / failed / missing, evaluations, job ids.
pub fn status(args: &StatusArgs) -> anyhow::Result<()> {
    let manifest = Manifest::read(&args.dir)?;
    if manifest.cells.is_empty() {
        bail!(
            "{}: no {MANIFEST_FILE} (write one with `dyret grid … --slurm`)",
            args.dir.display()
        );
    }
    let queue = queued_jobs();
    let mut counts = [0usize; 4];
    for cell in &manifest.cells {
        let (state, evaluations) = cell_state(&args.dir, cell, queue.as_deref());
        counts[state as usize] += 1;
        let jobs: Vec<String> = {
            let mut j: Vec<String> = outcomes(&args.dir, &cell.id)
                .into_iter()
                .filter_map(|o| o.job)
                .collect();
            j.dedup();
            j
        };
        if args.json {
            println!(
                "{}",
                serde_json::json!({
                    "index": cell.index, "id": cell.id, "state": state,
                    "evaluations": evaluations, "budget": cell.config.evaluations, "jobs": jobs,
                })
            );
        } else {
            println!(
                "{:>4}  {:<28} {:<8} {:>6}/{:<6} {}",
                cell.index,
                cell.id,
                format!("{state:?}").to_lowercase(),
                evaluations,
                cell.config.evaluations,
                jobs.join(" ")
            );
        }
    }
    if !args.json {
        println!(
            "{} cells: {} done, {} running, {} failed, {} missing{}",
            manifest.cells.len(),
            counts[0],
            counts[1],
            counts[2],
            counts[3],
            if queue.is_none() {
                " (no squeue here: running means a process on this machine holds the cell)"
            } else {
                ""
            }
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_ranges() {
        assert_eq!(ranges(&[0, 1, 2, 5, 7, 8]), "0-2,5,7-8");
        assert_eq!(ranges(&[3]), "3");
    }

    #[test]
    fn the_manifest_keeps_indices_and_refuses_a_changed_cell() {
        let a = ExperimentConfig::new("c0-r0", 0.0, 64, 1);
        let b = ExperimentConfig::new("c0-r1", 0.0, 64, 2);
        let mut m = Manifest {
            format: MANIFEST_FORMAT,
            discard_samples: false,
            cells: Vec::new(),
        };
        m.merge(&[a.clone(), b.clone()]).unwrap();
        let c = ExperimentConfig::new("c0.1-r0", 0.1, 64, 3);
        m.merge(&[c.clone(), a.clone()]).unwrap();
        let ids: Vec<(usize, &str)> = m.cells.iter().map(|c| (c.index, c.id.as_str())).collect();
        assert_eq!(ids, vec![(0, "c0-r0"), (1, "c0-r1"), (2, "c0.1-r0")]);
        let mut changed = b;
        changed.seed = 9;
        assert!(m.merge(&[changed]).is_err());
    }
}
