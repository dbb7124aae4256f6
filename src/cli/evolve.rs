//! `dyret evolve`, `dyret experiments`, `dyret experiment show`: run (or resume) an experiment,
//! list experiments, show one.
//!
//! With `--sim` the experiment runs in this process on the simulated robot with the physics world
//! ([`SimEvaluator`]), as fast as the CPU allows, resets confirmed automatically. The journal is
//! written with [`Durability::ProcessCrash`] (an fsync per line would cost more than an
//! evaluation); a killed run resumes all the same when the command is run again with the same
//! arguments. Without `--sim` the experiment would be submitted to the daemon's socket, which does
//! not exist yet: the command says so.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context as _};
use dyret::control::parallel_evaluator::ParallelSimEvaluator;
use dyret::control::sim_evaluator::SimEvaluatorConfig;
use dyret::supervisor::{
    list_experiments, show_experiment, AutomaticOperator, Context, Durability, ExperimentConfig,
    ExperimentView, Operator, OperatorAction, RunEnd, Summary, SummaryMember, Supervisor, Verdict,
};

/// Arguments of `dyret evolve`.
#[derive(clap::Args, Debug)]
pub struct EvolveArgs {
    /// Gait complexity in [0, 1] (paper §3.2).
    #[arg(long)]
    pub complexity: f64,
    /// Evaluation budget (a multiple of the population).
    #[arg(long)]
    pub evaluations: u64,
    /// Population size (default: the paper's for the complexity).
    #[arg(long)]
    pub population: Option<usize>,
    /// Seed of the evolution.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Evolve the femur and tibia lengths too.
    #[arg(long)]
    pub morphology: bool,
    /// State directory holding the experiment directories.
    #[arg(long, default_value = "experiments")]
    pub out: PathBuf,
    /// Experiment id (default: from the settings, e.g. `sim-c0.2-e64-s1`; the same arguments
    /// resume the same experiment).
    #[arg(long)]
    pub id: Option<String>,
    /// Run on the simulated robot in this process (no daemon needed).
    #[arg(long)]
    pub sim: bool,
    /// The daemon's control socket (not available yet).
    #[arg(long, conflicts_with = "sim")]
    pub socket: Option<PathBuf>,
    /// Evaluation timeout, s (the paper's 10 s; shorter for quick tests).
    #[arg(long, default_value_t = 10.0, hide = true)]
    pub timeout_s: f64,
    /// Threads evaluating a generation in parallel, one simulated world each (0: all cores).
    /// The result is the same for any number; runs with morphology use one.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Print the summary as JSON on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `dyret experiments`.
#[derive(clap::Args, Debug)]
pub struct ExperimentsArgs {
    /// State directory holding the experiment directories.
    #[arg(long, default_value = "experiments")]
    pub dir: PathBuf,
}

/// Arguments of `dyret experiment`.
#[derive(clap::Args, Debug)]
pub struct ExperimentArgs {
    #[command(subcommand)]
    command: ExperimentCommand,
}

#[derive(clap::Subcommand, Debug)]
enum ExperimentCommand {
    /// Show one experiment (its id under --dir, or a directory path) as JSON.
    Show {
        /// Experiment id or directory.
        experiment: String,
        /// State directory holding the experiment directories.
        #[arg(long, default_value = "experiments")]
        dir: PathBuf,
    },
}

fn default_id(args: &EvolveArgs) -> String {
    let mut id = format!(
        "sim-c{}-e{}-s{}",
        args.complexity, args.evaluations, args.seed
    );
    if let Some(p) = args.population {
        id.push_str(&format!("-p{p}"));
    }
    if args.morphology {
        id.push_str("-m");
    }
    if args.timeout_s != 10.0 {
        id.push_str(&format!("-t{}", args.timeout_s));
    }
    id
}

/// Confirms every reset at once, retries faults, and prints a line per generation on stderr.
struct Progress {
    inner: AutomaticOperator,
    started: Instant,
    generation: Option<u64>,
    population: u64,
    last_speed: f64,
    best_speed: f64,
    falls: u64,
}

impl Operator for Progress {
    fn await_reset(&mut self, ctx: &Context) -> OperatorAction {
        if self.generation != Some(ctx.generation) {
            if self.generation.is_some() {
                self.report(ctx.evaluations, ctx.budget);
            }
            self.generation = Some(ctx.generation);
        }
        self.inner.await_reset(ctx)
    }

    fn after_evaluation(&mut self, ctx: &Context, verdict: Verdict<'_>) -> OperatorAction {
        if let Verdict::Evaluated(record) = verdict {
            self.last_speed = record.fitness.speed_m_per_min;
            self.best_speed = self.best_speed.max(record.fitness.speed_m_per_min);
            self.falls += u64::from(record.raw.fell);
            let done = ctx.evaluations + 1;
            if done == ctx.budget || (self.population > 0 && done % self.population == 0) {
                self.report(done, ctx.budget);
                self.generation = Some(ctx.generation + 1);
            }
        }
        self.inner.after_evaluation(ctx, verdict)
    }
}

impl Progress {
    fn report(&self, evaluations: u64, budget: u64) {
        let elapsed = self.started.elapsed().as_secs_f64();
        eprintln!(
            "generation {:>3}: {evaluations:>5}/{budget} evaluations, best speed {:6.2} m/min, \
             {} falls, {elapsed:6.1} s",
            self.generation.unwrap_or(0),
            self.best_speed,
            self.falls,
        );
    }
}

/// Runs `dyret evolve`.
pub fn run(args: &EvolveArgs) -> anyhow::Result<()> {
    if !args.sim {
        bail!(
            "the dyret daemon does not exist yet (issue 7), so there is no socket{} to submit \
             the experiment to; run it on the simulated robot with --sim",
            args.socket
                .as_deref()
                .map(|p| format!(" at {}", p.display()))
                .unwrap_or_default()
        );
    }
    let id = args.id.clone().unwrap_or_else(|| default_id(args));
    let mut config = ExperimentConfig::new(&id, args.complexity, args.evaluations, args.seed);
    config.population = args.population;
    config.morphology = args.morphology;
    config.evaluation.timeout_s = args.timeout_s;
    config.description = "dyret evolve --sim".into();
    config.validate().context("the experiment's settings")?;
    let population = config.population_size()? as u64;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let mut supervisor = Supervisor::open_or_create(&args.out, config)
        .with_context(|| format!("opening experiment {id} in {}", args.out.display()))?;
    supervisor.set_durability(Durability::ProcessCrash);
    let view = supervisor.view();
    eprintln!(
        "experiment {id} in {}: complexity {}, population {population}, {}/{} evaluations done",
        supervisor.dir().display(),
        args.complexity,
        view.evaluations,
        view.budget
    );
    let started = Instant::now();
    let mut robot = ParallelSimEvaluator::new(
        SimEvaluatorConfig::new(args.complexity, args.morphology),
        args.threads,
    )
    .context("bringing up the simulated robot")?;
    let mut operator = Progress {
        inner: AutomaticOperator {
            on_fault: OperatorAction::Retry,
        },
        started,
        generation: None,
        population,
        last_speed: 0.0,
        best_speed: 0.0,
        falls: 0,
    };
    let before = view.evaluations;
    let summary = match supervisor.run(&mut robot, &mut operator)? {
        RunEnd::Finished(summary) => summary,
        RunEnd::Aborted => bail!("the experiment was aborted"),
    };
    let elapsed = started.elapsed().as_secs_f64();
    let done = summary.evaluations.saturating_sub(before);
    let summary_path = supervisor.dir().join("summary.json");
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_summary(&summary, &summary_path);
    }
    eprintln!(
        "{done} evaluations in {elapsed:.1} s ({:.2} evaluations/s, {} threads)",
        if elapsed > 0.0 {
            done as f64 / elapsed
        } else {
            0.0
        },
        if args.morphology { 1 } else { robot.threads() },
    );
    Ok(())
}

fn print_summary(summary: &Summary, path: &Path) {
    println!(
        "experiment {}: {} evaluations, {} generations ({} attempts, {} faults)",
        summary.id, summary.evaluations, summary.generations, summary.attempts, summary.faults
    );
    println!(
        "final hypervolume: {:.4} (reference: speed {} m/min, stability {})",
        summary.hypervolume, summary.reference[0], summary.reference[1]
    );
    let mut front: Vec<&SummaryMember> = summary.pareto_front.iter().collect();
    front.sort_by(|a, b| b.speed_m_per_min.total_cmp(&a.speed_m_per_min));
    println!("Pareto front ({} members):", front.len());
    println!("  {:>12}  {:>10}", "speed m/min", "stability");
    for m in front {
        println!("  {:>12.3}  {:>10.4}", m.speed_m_per_min, m.stability);
    }
    println!("summary: {}", path.display());
}

/// Runs `dyret experiments`.
pub fn run_list(args: &ExperimentsArgs) -> anyhow::Result<()> {
    let listings = list_experiments(&args.dir)
        .with_context(|| format!("listing experiments in {}", args.dir.display()))?;
    if listings.is_empty() {
        println!("no experiments in {}", args.dir.display());
    }
    for l in listings {
        match l.view {
            Ok(v) => println!(
                "{:<32} {:<9} {:>5}/{:<5} evaluations  hypervolume {:.4}  {}",
                v.id,
                format!("{:?}", v.status).to_lowercase(),
                v.evaluations,
                v.budget,
                v.hypervolume,
                v.dir.display()
            ),
            Err(e) => println!("{:<32} unreadable: {e}", l.dir.display()),
        }
    }
    Ok(())
}

/// Runs `dyret experiment …`.
pub fn run_experiment(args: &ExperimentArgs) -> anyhow::Result<()> {
    match &args.command {
        ExperimentCommand::Show { experiment, dir } => {
            let as_path = Path::new(experiment);
            let path = if as_path.join("config.json").exists() {
                as_path.to_path_buf()
            } else {
                dir.join(experiment)
            };
            let view: ExperimentView = show_experiment(&path)
                .with_context(|| format!("reading experiment {}", path.display()))?;
            println!("{}", serde_json::to_string_pretty(&view)?);
            Ok(())
        }
    }
}
