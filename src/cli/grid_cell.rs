//! One cell of a grid run to its end: what `dyret grid` runs per worker and a SLURM array
//! task runs per cell (resumable, with the automatic operator, samples discarded on request).

use std::path::Path;
use std::time::Instant;

use anyhow::{bail, Context as _};
use dyret::simulation::parallel_evaluator::ParallelSimEvaluator;
use dyret::simulation::sim_evaluator::SimEvaluatorConfig;
use dyret::supervisor::{
    AutomaticOperator, Context, Durability, ExperimentConfig, Operator, OperatorAction, RunEnd,
    Supervisor, Verdict,
};
use indicatif::ProgressBar;

/// Counts kept evaluations on the progress bar; otherwise the automatic operator (faults are
/// retried).
struct Counting<'a> {
    inner: AutomaticOperator,
    bar: &'a ProgressBar,
}

impl Operator for Counting<'_> {
    fn await_reset(&mut self, ctx: &Context) -> OperatorAction {
        self.inner.await_reset(ctx)
    }
    fn after_evaluation(&mut self, ctx: &Context, verdict: Verdict<'_>) -> OperatorAction {
        let action = self.inner.after_evaluation(ctx, verdict);
        if matches!(verdict, Verdict::Evaluated(_)) && action == OperatorAction::Continue {
            self.bar.inc(1);
        }
        action
    }
}

/// What a finished job reports.
pub struct Done {
    pub id: String,
    pub hypervolume: f64,
    pub evaluations: u64,
    pub seconds: f64,
}

/// Removes the sample files of a finished experiment (see `--discard-samples`), and the
/// then-empty `evaluations/` directory.
pub fn discard_samples(dir: &Path) -> anyhow::Result<()> {
    let evaluations = dir.join(dyret::supervisor::journal::EVALUATIONS_DIR);
    match std::fs::remove_dir_all(&evaluations) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(e).with_context(|| format!("removing {}", evaluations.display()))
        }
        _ => Ok(()),
    }
}

/// Runs (or resumes) one experiment of a grid to its end.
pub fn run_one(
    out: &Path,
    config: ExperimentConfig,
    threads: usize,
    discard: bool,
    bar: &ProgressBar,
) -> anyhow::Result<Done> {
    let id = config.id.clone();
    let sim = SimEvaluatorConfig::of(&config);
    let started = Instant::now();
    let mut supervisor = Supervisor::open_or_create(out, config)
        .with_context(|| format!("opening experiment {id} in {}", out.display()))?;
    supervisor.set_durability(Durability::ProcessCrash);
    let before = supervisor.view().evaluations;
    let mut robot =
        ParallelSimEvaluator::new(sim, threads).context("bringing up the simulated robot")?;
    let mut operator = Counting {
        inner: AutomaticOperator {
            on_fault: OperatorAction::Retry,
        },
        bar,
    };
    match supervisor
        .run(&mut robot, &mut operator)
        .with_context(|| format!("experiment {id}"))?
    {
        RunEnd::Finished(summary) => {
            if discard {
                discard_samples(&out.join(&id))?;
            }
            Ok(Done {
                id,
                hypervolume: summary.hypervolume,
                evaluations: summary.evaluations - before,
                seconds: started.elapsed().as_secs_f64(),
            })
        }
        RunEnd::Aborted => bail!("experiment {id} was aborted"),
    }
}
