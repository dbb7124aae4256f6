//! `dyret evolve --sim`: the experiment in this process on the simulated robot with the physics
//! world ([`ParallelSimEvaluator`]: `--threads` simulated robots at once, each running the
//! robot's own control loop), as fast as the CPU allows, resets confirmed automatically.

use dyret::supervisor::schedule::{is_generation_end, ScheduleStage};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{bail, Context as _};
use dyret::simulation::parallel_evaluator::ParallelSimEvaluator;
use dyret::simulation::sim_evaluator::SimEvaluatorConfig;
use dyret::supervisor::{
    AutomaticOperator, Context, Durability, Operator, OperatorAction, RunEnd, Status, Supervisor,
    Verdict,
};

use super::evolve::{build_config, print_summary, EvolveArgs};
use super::values::plural;

/// Confirms every reset at once, retries faults, and prints a line per generation on stderr.
/// After Ctrl-C (or SIGTERM) it answers the next reset with `abort`, so the journal ends
/// cleanly and the same command resumes the run.
struct Progress {
    inner: AutomaticOperator,
    interrupted: Arc<AtomicBool>,
    started: Instant,
    generation: Option<u64>,
    /// The run's stages: where generations end (a schedule changes the population).
    stages: Vec<ScheduleStage>,
    last_speed: f64,
    best_speed: f64,
    falls: u64,
}

impl Operator for Progress {
    fn await_reset(&mut self, ctx: &Context) -> OperatorAction {
        if self.interrupted.load(Ordering::Relaxed) {
            return OperatorAction::Abort;
        }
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
            if done == ctx.budget || is_generation_end(&self.stages, done) {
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
             {}, {elapsed:6.1} s",
            self.generation.unwrap_or(0),
            self.best_speed,
            plural(self.falls, "fall"),
        );
    }
}

/// `dyret evolve --sim`: the experiment in this process on the simulated robot.
pub(super) fn run_sim(args: &EvolveArgs) -> anyhow::Result<()> {
    let config = build_config(args, "sim", "dyret evolve --sim")?;
    let sim = SimEvaluatorConfig::of(&config);
    let id = config.id.clone();
    let stages = config.stages()?;
    let population = config.population_text()?;
    let complexity = config.complexity_text();
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let mut supervisor = Supervisor::open_or_create(&args.out, config)
        .with_context(|| format!("opening experiment {id} in {}", args.out.display()))?;
    supervisor.set_durability(Durability::ProcessCrash);
    let view = supervisor.view();
    eprintln!(
        "experiment {id} in {}: complexity {}, population {population}, {}/{} evaluations done",
        supervisor.dir().display(),
        complexity,
        view.evaluations,
        view.budget
    );
    let before = view.evaluations;
    if view.status == Status::Finished {
        eprintln!("experiment {id} finished earlier: its result again (nothing left to run)");
    }
    // First Ctrl-C: stop at the next evaluation's start and journal it; a second one exits at
    // once (the journal still resumes: it is written line by line).
    let interrupted = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register_conditional_shutdown(signal, 130, interrupted.clone())?;
        signal_hook::flag::register(signal, interrupted.clone())?;
    }
    let started = Instant::now();
    let mut robot =
        ParallelSimEvaluator::new(sim, args.threads).context("bringing up the simulated robot")?;
    let mut operator = Progress {
        inner: AutomaticOperator {
            on_fault: OperatorAction::Retry,
        },
        interrupted: interrupted.clone(),
        started,
        generation: None,
        stages,
        last_speed: 0.0,
        best_speed: 0.0,
        falls: 0,
    };
    let summary = match supervisor.run(&mut robot, &mut operator)? {
        RunEnd::Finished(summary) => summary,
        RunEnd::Aborted if interrupted.load(Ordering::Relaxed) => {
            let view = supervisor.view();
            bail!(
                "interrupted: experiment {id} stopped at {}/{} evaluations (journal in {}); run \
                 the same command to resume it",
                view.evaluations,
                view.budget,
                supervisor.dir().display()
            );
        }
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
    if done > 0 {
        eprintln!(
            "{} in {elapsed:.1} s ({:.2} evaluations/s, {})",
            plural(done, "evaluation"),
            done as f64 / elapsed.max(1e-9),
            plural(
                if args.morphology {
                    1
                } else {
                    robot.threads() as u64
                },
                "thread"
            ),
        );
    }
    Ok(())
}
