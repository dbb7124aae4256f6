//! The `dyret` command line: one subcommand per job, each defined in its own module under `cli/`.
use std::process::ExitCode;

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
    /// Run the daemon: start-up, the control loop, the control socket (on the robot or `--sim`).
    Daemon(cli::daemon::DaemonArgs),
    /// Decode captured bus bytes (hex or raw, on stdin) into JSON lines: one per packet, one per
    /// dropped span.
    Decode(cli::decode::DecodeArgs),
    /// Check or show the daemon's configuration (TOML) and its calibration file.
    Config(cli::config::ConfigArgs),
    /// Record the joints' zero offsets with torque off and write the calibration file.
    Calibrate(cli::calibrate::CalibrateArgs),
    /// Inspect the gait controller: phenotypes, parameter ranges, side-view drawings.
    Gait(cli::gait::GaitArgs),
    /// Find every device on a Dynamixel bus: ID, model, firmware and present state.
    Scan(cli::scan::ScanArgs),
    /// Check the robot on its stand: each servo moved a little and back, the actuators homed,
    /// the IMU, and each safety rule triggered and seen to act (the daemon must not be running).
    Selftest(cli::selftest::SelftestArgs),
    /// Run the simulated robot in real time on pseudo-terminals (`--pty`), or benchmark it (`bench`).
    #[cfg(feature = "sim")]
    #[command(long_about = cli::sim::LONG_ABOUT)]
    Sim(cli::sim::SimArgs),
    /// Run (or resume) an experiment: NSGA-II over gaits, on the simulated robot with `--sim`.
    Evolve(cli::evolve::EvolveArgs),
    /// Run (or resume) the paper's simulation study: complexities × runs, one experiment
    /// directory each, read at every budget along the run (see docs/grid.md); `grid status`.
    #[cfg(feature = "sim")]
    Grid(cli::grid::GridArgs),
    /// Write SVG plots, an HTML page and CSVs for an experiment or a grid directory.
    Report(cli::report::ReportArgs),
    /// The gait complexity to use for an evaluation budget, from a grid's runs or the
    /// project's own study.
    Recommend(cli::recommend::RecommendArgs),
    /// List the experiments in a state directory.
    Experiments(cli::evolve::ExperimentsArgs),
    /// Show one experiment.
    Experiment(cli::evolve::ExperimentArgs),
    /// Show the daemon's state, loop timing, servos, IMU, warnings and any prompt.
    Status(cli::control::StatusArgs),
    /// Emergency stop: torque off on every servo (latched until `torque on` or `rest`).
    Estop(cli::control::SimpleArgs),
    /// Torque on or off on every servo.
    Torque(cli::control::TorqueArgs),
    /// Move slowly to the rest pose and hold it.
    Rest(cli::control::SimpleArgs),
    /// Walk a gait for a time, then hold the last pose.
    Walk(cli::control::WalkArgs),
    /// Stop walking and hold the present pose.
    Stop(cli::control::SimpleArgs),
    /// Print the daemon's events as JSON lines.
    Events(cli::control::EventsArgs),
    /// Reboot the servos with a hardware alert (clears it); torque stays off, then `rest`.
    Reboot(cli::control::SimpleArgs),
    /// Motion capture (OptiTrack Motive over NatNet): `watch` the live stream.
    Mocap(cli::mocap::MocapArgs),
    /// The operator's console in a browser: live robot, prompts as buttons, e-stop, replay.
    Console(cli::console::ConsoleArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("{}", cli::error_report::render(&error));
            ExitCode::FAILURE
        }
    }
}

/// What this binary was built from and for (`dyret version`).
fn version_text() -> String {
    format!(
        "dyret {}\ncommit:   {}\ntarget:   {}\nprofile:  {}\nfeatures: {}\nrustc:    {}",
        env!("CARGO_PKG_VERSION"),
        env!("DYRET_GIT_COMMIT"),
        env!("DYRET_TARGET"),
        env!("DYRET_PROFILE"),
        env!("DYRET_FEATURES"),
        env!("DYRET_RUSTC_VERSION"),
    )
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Version => {
            println!("{}", version_text());
            Ok(())
        }
        Command::Daemon(args) => cli::daemon::run(&args),
        Command::Selftest(args) => cli::selftest::run(&args),
        Command::Decode(args) => cli::decode::run(&args),
        Command::Config(args) => cli::config::run(&args),
        Command::Calibrate(args) => cli::calibrate::run(&args),
        Command::Gait(args) => cli::gait::run(args),
        Command::Scan(args) => cli::scan::run(&args),
        #[cfg(feature = "sim")]
        Command::Sim(args) => cli::sim::run(&args),
        Command::Evolve(args) => cli::evolve(&args),
        #[cfg(feature = "sim")]
        Command::Grid(args) => cli::grid::run(&args),
        Command::Report(args) => cli::report::run(&args),
        Command::Recommend(args) => cli::recommend::run(&args),
        Command::Experiments(args) => cli::evolve::run_list(&args),
        Command::Experiment(args) => cli::evolve::run_experiment(&args),
        Command::Status(args) => cli::control::run_status(&args),
        Command::Estop(args) => cli::control::run_estop(&args),
        Command::Torque(args) => cli::control::run_torque(&args),
        Command::Rest(args) => cli::control::run_rest(&args),
        Command::Walk(args) => cli::control::run_walk(&args),
        Command::Stop(args) => cli::control::run_stop(&args),
        Command::Events(args) => cli::control::run_events(&args),
        Command::Reboot(args) => cli::control::run_reboot(&args),
        Command::Mocap(args) => cli::mocap::run(&args),
        Command::Console(args) => cli::console::run_console(&args),
    }
}
