//! `dyret-fake-experiment`: runs or resumes an experiment on the deterministic fake robot of
//! `dyret::supervisor::fake`. Test scaffolding, built only with the `test-fakes` feature (the
//! tests turn it on): the kill -9 test kills this process at random moments and restarts it
//! until the experiment is done.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use dyret::supervisor::fake::ZdtEvaluator;
use dyret::supervisor::{AutomaticOperator, ExperimentConfig, OperatorAction, RunEnd, Supervisor};

use clap::Parser;

/// Arguments of `dyret-fake-experiment`.
#[derive(Parser, Debug)]
struct FakeExperimentArgs {
    /// State directory holding the experiment directory.
    #[arg(long)]
    state_dir: PathBuf,
    /// Experiment id.
    #[arg(long, default_value = "fake")]
    id: String,
    /// Gait complexity (sets the population).
    #[arg(long, default_value_t = 0.0)]
    complexity: f64,
    /// Evaluation budget.
    #[arg(long, default_value_t = 64)]
    evaluations: u64,
    /// Engine seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// A complexity schedule (`EVALUATIONS:COMPLEXITY,…`), replacing `--complexity`.
    #[arg(long)]
    complexity_schedule: Option<String>,
    /// Wall-clock milliseconds each fake evaluation takes.
    #[arg(long, default_value_t = 0)]
    delay_ms: u64,
}

/// Runs (or resumes) the experiment; prints `summary.json`'s content on stdout when it
/// finishes, exits with status 3 if it was aborted.
fn main() -> anyhow::Result<()> {
    let args = FakeExperimentArgs::parse();
    let mut config = ExperimentConfig::new(&args.id, args.complexity, args.evaluations, args.seed);
    if let Some(text) = &args.complexity_schedule {
        config.set_complexity_schedule(text)?;
    }
    let mut supervisor =
        Supervisor::open_or_create(&args.state_dir, config).context("opening the experiment")?;
    let mut robot = ZdtEvaluator {
        delay: Duration::from_millis(args.delay_ms),
        ..ZdtEvaluator::default()
    };
    // Kills show up as interrupted attempts (faults): always retry them.
    let mut operator = AutomaticOperator {
        on_fault: OperatorAction::Retry,
    };
    match supervisor.run(&mut robot, &mut operator)? {
        RunEnd::Finished(summary) => {
            println!("{}", serde_json::to_string(&summary)?);
            Ok(())
        }
        RunEnd::Aborted => std::process::exit(3),
    }
}
