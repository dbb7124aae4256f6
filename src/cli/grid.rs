//! `dyret grid`: the paper's simulation study (§4.2) — every complexity × run as its own
//! experiment directory under `--out`, run once to the largest budget and read at every budget
//! along the way (as the paper read its runs), on the simulated robot, resumable, with a
//! progress bar. See `docs/grid.md`.
//!
//! Threads: the experiments are independent, so the pool of `--threads` workers takes whole
//! experiments, highest complexity first (each then evaluates sequentially, one world per worker:
//! no idle thread inside a generation). When fewer experiments are left than workers, each one
//! gets the spare threads for its generations ([`ParallelSimEvaluator`]). Either way every
//! experiment's result is a pure function of its configuration, so the thread count changes
//! nothing but the time.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use anyhow::{bail, Context as _};
use dyret::simulation::parallel_evaluator::available_threads;
use dyret::supervisor::{ExperimentConfig, Status};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use super::grid_cell::{discard_samples, run_one};
use super::values::plural;

/// Arguments of `dyret grid`.
#[derive(clap::Args, Debug)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct GridArgs {
    /// `status` or `task` instead of running a grid.
    #[command(subcommand)]
    pub command: Option<GridCommand>,
    /// Gait complexities, comma-separated, each a fraction in [0, 1] (0–100 %).
    #[arg(
        long,
        value_delimiter = ',',
        required_unless_present = "schedules",
        value_parser = super::values::complexity
    )]
    pub complexities: Vec<f64>,
    /// A complexity schedule run as a further arm of the grid, `EVALUATIONS:COMPLEXITY,…`
    /// (as on `dyret evolve`; repeat the option for several). Its cells are named after it,
    /// e.g. `c0.1_512-0.3-r0`.
    #[arg(
        long = "complexity-schedule",
        value_name = "SCHEDULE",
        value_parser = super::values::complexity_schedule
    )]
    pub schedules: Vec<super::values::ScheduleArg>,
    /// Evaluation budgets, comma-separated, read along each run: every (complexity, run) runs
    /// once to the largest and its population is recorded when each is spent (each a multiple
    /// of every complexity's population).
    #[arg(long, value_delimiter = ',', required = true)]
    pub budgets: Vec<u64>,
    /// Runs per complexity.
    #[arg(long, required = true)]
    pub runs: Option<u64>,
    /// Worker threads (0: all cores). The results are the same for any number.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Base seed. Every (complexity, run) gets its own seed derived from it (independent
    /// samples); with --paired, run `r` has the same seed at every complexity.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// A paired design: run `r` uses the same seed (the same initial population) at every
    /// complexity, and the report's tests are blocked by run.
    #[arg(long)]
    pub paired: bool,
    /// State directory holding the grid's experiment directories.
    #[arg(
        long = "state-dir",
        visible_alias = "out",
        value_name = "DIR",
        required = true
    )]
    pub out: Option<PathBuf>,
    /// Evaluation timeout, s (the paper's 10 s; shorter for quick tests).
    #[arg(long, default_value_t = 10.0, hide = true)]
    pub timeout_s: f64,
    /// No sensor noise or randomisation on the simulated robot; the cells' ids end in
    /// `-nonoise`.
    #[arg(long)]
    pub no_noise: bool,
    /// No progress bar (a line per finished experiment on stderr instead).
    #[arg(long)]
    pub no_progress: bool,
    /// Delete a finished experiment's per-evaluation sample files (`evaluations/`, ≈ 0.75 MB
    /// per evaluation in simulation); the journal and summary keep every result, and the
    /// journal's sample file names then point at nothing. Also applied to experiments that
    /// finished before. Without it the full paper study needs ≈ 1.7 TB of disk.
    #[arg(long)]
    pub discard_samples: bool,
    /// Print what the grid would run — experiments, evaluations, and the core-hours and disk
    /// estimated from evaluations measured now on this machine — and run nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// With --dry-run: evaluations measured per complexity for the estimate.
    #[arg(long, default_value_t = 6, requires = "dry_run")]
    pub sample_evaluations: usize,
    /// The ground of every cell's simulated robot (`flat`, `rough:H_MM`, `slope:DEG`); the
    /// cells' ids end in `-rough20` etc. when not flat. One terrain per grid directory.
    #[arg(long, default_value = "flat", value_parser = super::evolve::terrain)]
    pub terrain: dyret::supervisor::Terrain,
    /// The evolutionary operators.
    #[command(flatten)]
    pub operators: super::operators::OperatorArgs,
    /// Running on a SLURM cluster.
    #[command(flatten)]
    pub slurm: super::grid_slurm::SlurmArgs,
}

/// `dyret grid status|task`.
#[derive(clap::Subcommand, Debug)]
pub enum GridCommand {
    /// Per cell of a grid directory: done, running, failed or missing, evaluations, SLURM jobs.
    Status(super::grid_slurm::StatusArgs),
    /// Run one cell of a grid directory's manifest (what a SLURM array task runs).
    #[command(hide = true)]
    Task(super::grid_slurm::TaskArgs),
}

impl GridArgs {
    /// The grid directory.
    pub fn out(&self) -> anyhow::Result<&Path> {
        self.out.as_deref().context("--state-dir is required")
    }

    fn runs(&self) -> anyhow::Result<u64> {
        self.runs.context("--runs is required")
    }
}

/// splitmix64 of the pair: the seed of run `run` of a grid with base seed `base` (`--paired`).
pub fn run_seed(base: u64, run: u64) -> u64 {
    let mut z = base
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(run.wrapping_add(1).wrapping_mul(0xBF58_476D_1CE4_E5B9));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of a cell's run: `run_seed(base, run)` in a paired design; otherwise mixed with its
/// arm's `salt` too (the complexity's bits, or a hash of the schedule), so that no two cells
/// share an initial population (and adding an arm changes no other cell's seed).
pub fn cell_seed(base: u64, salt: u64, run: u64, paired: bool) -> u64 {
    let seed = run_seed(base, run);
    if paired {
        seed
    } else {
        run_seed(seed ^ salt, u64::MAX)
    }
}

/// One arm of a grid: a fixed complexity or a complexity schedule.
#[derive(Debug, Clone, PartialEq)]
pub enum Arm {
    /// A complexity for the whole run.
    Fixed(f64),
    /// A complexity that widens during the run.
    Schedule(super::values::ScheduleArg),
}

impl Arm {
    /// The arms of `args`: its complexities, then its schedules.
    pub fn all(args: &GridArgs) -> Vec<Arm> {
        let fixed = args.complexities.iter().map(|&c| Arm::Fixed(c));
        fixed
            .chain(args.schedules.iter().cloned().map(Arm::Schedule))
            .collect()
    }

    /// What mixes into an unpaired cell's seed: the complexity's bits, or (FNV-1a) the
    /// schedule's text, so that no two arms share an initial population.
    fn seed_salt(&self) -> u64 {
        match self {
            Arm::Fixed(c) => c.to_bits(),
            Arm::Schedule(s) => s.text().bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
                (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
            }),
        }
    }

    /// `c0.2` or `c0.1_512-0.3`: the start of its cells' ids.
    fn id_part(&self) -> String {
        match self {
            Arm::Fixed(c) => format!("c{c}"),
            Arm::Schedule(s) => s.id_part(),
        }
    }

    /// `complexity 0.2` or `complexity schedule 0:0.1,512:0.3`.
    fn describe(&self) -> String {
        match self {
            Arm::Fixed(c) => format!("complexity {c}"),
            Arm::Schedule(s) => format!("complexity schedule {}", s.text()),
        }
    }
}

/// The experiment id of a run of an arm, e.g. `c0.2-r0` or `c0.1_512-0.3-r0`.
fn cell_id(args: &GridArgs, arm: &Arm, run: u64) -> String {
    let mut id = format!("{}-r{run}", arm.id_part());
    if args.paired {
        id.push_str("-paired");
    }
    if args.timeout_s != 10.0 {
        id.push_str(&format!("-t{}", args.timeout_s));
    }
    if args.no_noise {
        id.push_str("-nonoise");
    }
    id.push_str(&args.terrain.id_suffix());
    id.push_str(&args.operators.id_suffix());
    id
}

/// Every experiment of the grid, validated.
fn configs(args: &GridArgs) -> anyhow::Result<Vec<ExperimentConfig>> {
    let runs = args.runs()?;
    if runs == 0 {
        bail!("--runs must be at least 1");
    }
    let mut budgets = args.budgets.clone();
    budgets.sort_unstable();
    budgets.dedup();
    if budgets.len() != args.budgets.len() {
        bail!("a budget is listed twice");
    }
    let Some((&largest, along)) = budgets.split_last() else {
        bail!("--budgets needs at least one budget");
    };
    let mut out = Vec::new();
    for arm in Arm::all(args) {
        let what = arm.describe();
        for run in 0..runs {
            let id = cell_id(args, &arm, run);
            let seed = cell_seed(args.seed, arm.seed_salt(), run, args.paired);
            let mut c = match &arm {
                Arm::Fixed(complexity) => ExperimentConfig::new(&id, *complexity, largest, seed),
                Arm::Schedule(s) => {
                    let mut c = ExperimentConfig::new(&id, s.start, largest, seed);
                    c.complexity_schedule = s.steps.clone();
                    c
                }
            };
            c.budgets = along.to_vec();
            c.evaluation.timeout_s = args.timeout_s;
            c.sim_noise = !args.no_noise;
            c.terrain = args.terrain;
            args.operators.apply(&mut c);
            c.description = format!(
                "dyret grid: {what}, run {run} of base seed {}{}, read at budgets {}",
                args.seed,
                if args.paired { " (paired)" } else { "" },
                budgets
                    .iter()
                    .map(|b| b.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            c.validate().with_context(|| {
                format!(
                    "{what}, budgets {budgets:?} (population {})",
                    c.population_size()
                        .map(|p| p.to_string())
                        .unwrap_or_else(|_| "?".into())
                )
            })?;
            out.push(c);
        }
    }
    let mut ids: Vec<&str> = out.iter().map(|c| c.id.as_str()).collect();
    ids.sort_unstable();
    if ids.windows(2).any(|w| w[0] == w[1]) {
        bail!("the same complexity or schedule is listed twice");
    }
    Ok(out)
}

/// Stops a grid from mixing into a directory of per-budget experiments (the layout before
/// budgets were read along runs, same seed per run): its report would pool two designs.
fn refuse_per_budget_layout(out: &Path) -> anyhow::Result<()> {
    let Ok(listing) = dyret::supervisor::list_experiments(out) else {
        return Ok(());
    };
    if let Some(old) = listing.iter().find(|l| {
        l.view.as_ref().is_ok_and(|v| {
            v.config.budgets.is_empty()
                && v.config.description.starts_with("dyret grid: complexity")
                && v.config.description.contains(", budget ")
        })
    }) {
        bail!(
            "{} holds per-budget grid experiments ({}), written before budgets were read along \
             each run; give this grid another --state-dir (`dyret report` still reads that one)",
            out.display(),
            old.dir.display()
        );
    }
    Ok(())
}

/// Keeps one terrain per grid directory: the report compares cells on one ground.
fn refuse_another_terrain(out: &Path, terrain: dyret::supervisor::Terrain) -> anyhow::Result<()> {
    let Ok(listing) = dyret::supervisor::list_experiments(out) else {
        return Ok(());
    };
    if let Some(other) = listing.iter().find_map(|l| {
        l.view
            .as_ref()
            .ok()
            .filter(|v| v.config.description.starts_with("dyret grid:"))
            .filter(|v| v.config.terrain != terrain)
            .map(|v| (l.dir.clone(), v.config.terrain))
    }) {
        bail!(
            "{} holds grid experiments on terrain {} ({}), this grid is on {terrain}; give it \
             another --state-dir (one terrain per grid directory)",
            out.display(),
            other.1,
            other.0.display()
        );
    }
    Ok(())
}

/// Runs `dyret grid`.
pub fn run(args: &GridArgs) -> anyhow::Result<()> {
    match &args.command {
        Some(GridCommand::Status(s)) => return super::grid_slurm::status(s),
        Some(GridCommand::Task(t)) => return super::grid_slurm::run_task(t),
        None => {}
    }
    let all = configs(args)?;
    if args.dry_run {
        return dry_run(args, &all);
    }
    if let Ok(out) = args.out() {
        refuse_another_terrain(out, args.terrain)?;
    }
    if args.slurm.slurm {
        return super::grid_slurm::write_and_submit(
            args.out()?,
            &args.slurm,
            args.discard_samples,
            &all,
        );
    }
    let out = args.out()?;
    refuse_per_budget_layout(out)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    // The manifest, as a cluster run writes it: `dyret grid status` then works here too.
    let mut manifest = super::grid_slurm::Manifest::read(out)?;
    manifest.merge(&all)?;
    manifest.discard_samples |= args.discard_samples;
    manifest.write(out)?;
    let total: u64 = all.iter().map(|c| c.evaluations).sum();
    let mut done_evals = 0u64;
    let mut finished = 0usize;
    let mut jobs = Vec::new();
    for config in all.iter().cloned() {
        let dir = out.join(&config.id);
        if dir.join("config.json").exists() {
            let view = dyret::supervisor::show_experiment(&dir)
                .with_context(|| format!("reading {}", dir.display()))?;
            if view.config != config {
                bail!(
                    "{}: holds a grid experiment with a different configuration ({}); rerun \
                     the grid with the options that made it, or give this one another --state-dir",
                    dir.display(),
                    view.config.differences(&config).join("; ")
                );
            }
            done_evals += view.evaluations;
            if view.status == Status::Finished && dir.join("summary.json").exists() {
                if args.discard_samples {
                    discard_samples(&dir)?;
                }
                finished += 1;
                continue;
            }
        }
        jobs.push(config);
    }
    // Costliest first (higher complexities walk longer before the 1 m or a fall), so the pool
    // ends with cheap experiments and little idle time.
    jobs.sort_by(|a, b| b.max_complexity().total_cmp(&a.max_complexity()));
    let threads = if args.threads == 0 {
        available_threads()
    } else {
        args.threads
    };
    eprintln!(
        "grid in {}: {} ({finished} finished, {} to run), {done_evals}/{total} evaluations done, {}",
        out.display(),
        plural(all.len() as u64, "experiment"),
        jobs.len(),
        plural(threads as u64, "thread")
    );
    let bar = if args.no_progress {
        ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::hidden())
    } else {
        ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr())
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{wide_bar}] {pos}/{len} evaluations, {per_sec}, ETA {eta_precise} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_position(done_evals);
    bar.reset_eta();
    bar.enable_steady_tick(Duration::from_millis(500));
    let n_jobs = jobs.len();
    let next = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let errors: Mutex<Vec<anyhow::Error>> = Mutex::new(Vec::new());
    let finished_count = AtomicUsize::new(finished);
    let n_all = all.len();
    let workers = threads.min(n_jobs).max(1);
    let started = Instant::now();
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| loop {
                if failed.load(Ordering::Relaxed) {
                    break;
                }
                let i = next.fetch_add(1, Ordering::SeqCst);
                let Some(config) = jobs.get(i).cloned() else {
                    break;
                };
                // Spare threads (fewer experiments left than workers) go to the generations.
                let left = n_jobs - i;
                let per_job = (threads / left.min(workers).max(1)).max(1);
                let result = run_one(out, config, per_job, args.discard_samples, &bar);
                match result {
                    Ok(d) => {
                        let n = finished_count.fetch_add(1, Ordering::SeqCst) + 1;
                        bar.set_message(format!("({n}/{n_all} experiments)"));
                        let line = format!(
                            "finished {} ({n}/{n_all}): hypervolume {:.4}, {} evaluations in {:.1} s",
                            d.id, d.hypervolume, d.evaluations, d.seconds
                        );
                        if bar.is_hidden() {
                            eprintln!("{line}");
                        } else {
                            bar.println(line);
                        }
                    }
                    Err(e) => {
                        failed.store(true, Ordering::Relaxed);
                        if let Ok(mut errs) = errors.lock() {
                            errs.push(e);
                        }
                    }
                }
            });
        }
    });
    bar.finish_and_clear();
    let errors = errors.into_inner().unwrap_or_default();
    if let Some(e) = errors.into_iter().next() {
        return Err(e.context("the grid stopped (run the command again to resume it)"));
    }
    let elapsed = started.elapsed().as_secs_f64();
    let ran = bar.position().saturating_sub(done_evals);
    eprintln!(
        "grid finished: {n_all} experiments; {ran} evaluations in {elapsed:.1} s ({:.2} evaluations/s)",
        if elapsed > 0.0 { ran as f64 / elapsed } else { 0.0 }
    );
    Ok(())
}

/// Journal and summary bytes per evaluation, measured on grid experiments with samples
/// discarded (the journal's result line, its share of the generation snapshots, the summary).
const JOURNAL_BYTES_PER_EVALUATION: f64 = 2_300.0;
/// Sample file bytes per simulated evaluation (100 Hz, 10 s at most).
const SAMPLE_BYTES_PER_EVALUATION: f64 = 750_000.0;

/// `--dry-run`: the grid's size, and its cost estimated from evaluations measured now.
fn dry_run(args: &GridArgs, all: &[ExperimentConfig]) -> anyhow::Result<()> {
    let evaluations: u64 = all.iter().map(|c| c.evaluations).sum();
    println!(
        "{} ({} arms × {} runs) to {} evaluations each, read at budgets {}: {evaluations} evaluations",
        plural(all.len() as u64, "experiment"),
        Arm::all(args).len(),
        args.runs()?,
        all.first().map(|c| c.evaluations).unwrap_or(0),
        {
            let mut b = args.budgets.clone();
            b.sort_unstable();
            b.iter().map(|b| b.to_string()).collect::<Vec<_>>().join(", ")
        }
    );
    let world = dyret_sim::world::WorldConfig {
        noise: !args.no_noise,
        terrain: dyret::simulation::sim_evaluator::world_terrain(args.terrain),
        ..Default::default()
    };
    // Every complexity a cell spends evaluations at, with how many.
    let mut at: Vec<(f64, u64)> = Vec::new();
    for config in all {
        let stages = config.stages()?;
        for (i, stage) in stages.iter().enumerate() {
            let end = stages.get(i + 1).map_or(config.evaluations, |s| s.since);
            let n = end.saturating_sub(stage.since);
            match at.iter_mut().find(|(c, _)| *c == stage.complexity) {
                Some((_, total)) => *total += n,
                None => at.push((stage.complexity, n)),
            }
        }
    }
    at.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut core_seconds = 0.0;
    println!(
        "measuring {} random genotypes per complexity on this machine (one thread's CPU time):",
        args.sample_evaluations
    );
    for &(c, evals) in &at {
        let spec = dyret::supervisor::EvalSpec {
            timeout_s: args.timeout_s,
            ..Default::default()
        };
        let rate = super::sim_bench::evaluations_per_core_second(
            &world,
            c,
            &spec,
            args.sample_evaluations.max(1),
            args.seed,
        )
        .with_context(|| format!("measuring complexity {c}"))?;
        core_seconds += evals as f64 / rate;
        println!(
            "  {:>3.0} %: {:.3} s per evaluation, {evals} evaluations, {:.1} core-hours",
            c * 100.0,
            1.0 / rate,
            evals as f64 / rate / 3600.0
        );
    }
    let threads = if args.threads == 0 {
        available_threads()
    } else {
        args.threads
    };
    println!(
        "estimated {:.1} core-hours in all ({:.1} h on {}); disk ≈ {:.1} GB with --discard-samples, ≈ {:.0} GB without",
        core_seconds / 3600.0,
        core_seconds / 3600.0 / threads as f64,
        plural(threads as u64, "thread"),
        evaluations as f64 * JOURNAL_BYTES_PER_EVALUATION / 1e9,
        evaluations as f64 * (JOURNAL_BYTES_PER_EVALUATION + SAMPLE_BYTES_PER_EVALUATION) / 1e9,
    );
    println!(
        "(random genotypes: evolved gaits that reach 1 m early or fall cost less, ones that walk the full 10 s more)"
    );
    Ok(())
}
