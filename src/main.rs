//! The `dyret` command line: one subcommand per job, each defined in its own module under `cli/`.
use clap::{Parser, Subcommand};

mod cli;

/// dyret: evolve the gaits of the DyRET legged robot, on the robot or in simulation.
#[derive(Parser, Debug)]
#[command(name = "dyret", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Print what this build of dyret contains.
    Version,
    /// Decode captured bus bytes (hex or raw, on stdin) into JSON lines: one per packet, one per
    /// dropped span.
    Decode(cli::decode::DecodeArgs),
    /// Check or show the daemon's configuration (TOML) and its calibration file.
    Config(cli::config::ConfigArgs),
    /// Record the joints' zero offsets with torque off and write the calibration file
    /// (not yet connected to the servo bus).
    Calibrate(cli::calibrate::CalibrateArgs),
    /// Inspect the gait controller: phenotypes, parameter ranges, side-view drawings.
    Gait(cli::gait::GaitArgs),
    /// Find every device on a Dynamixel bus: ID, model, firmware and present state.
    Scan(cli::scan::ScanArgs),
    /// Run the simulated robot in real time on pseudo-terminals (`--pty`), or benchmark it (`bench`).
    #[command(long_about = cli::sim::LONG_ABOUT)]
    Sim(cli::sim::SimArgs),
    /// Run (or resume) an experiment: NSGA-II over gaits, on the simulated robot with `--sim`.
    Evolve(cli::evolve::EvolveArgs),
    /// List the experiments in a state directory.
    Experiments(cli::evolve::ExperimentsArgs),
    /// Show one experiment.
    Experiment(cli::evolve::ExperimentArgs),
    /// Run or resume an experiment on a deterministic fake robot (for the kill -9 test).
    #[command(name = "__fake-experiment", hide = true)]
    FakeExperiment(cli::fake_experiment::FakeExperimentArgs),
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Version => {
            println!("dyret {}", env!("CARGO_PKG_VERSION"));
            Ok(())
        }
        Command::Decode(args) => cli::decode::run(&args),
        Command::Config(args) => cli::config::run(&args),
        Command::Calibrate(args) => cli::calibrate::run(&args),
        Command::Gait(args) => cli::gait::run(args),
        Command::Scan(args) => cli::scan::run(&args),
        Command::Sim(args) => cli::sim::run(&args),
        Command::Evolve(args) => cli::evolve::run(&args),
        Command::Experiments(args) => cli::evolve::run_list(&args),
        Command::Experiment(args) => cli::evolve::run_experiment(&args),
        Command::FakeExperiment(args) => cli::fake_experiment::run(&args),
    }
}
