//! One module per `dyret` subcommand: argument structs (clap) and the glue that runs them.

pub mod calibrate;
pub mod config;
pub mod console;
pub mod control;
pub mod daemon;
pub mod decode;
pub mod error_report;
pub mod evolve;
#[cfg(feature = "sim")]
pub mod evolve_sim;
pub mod gait;
#[cfg(feature = "sim")]
pub mod grid;
#[cfg(feature = "sim")]
pub mod grid_cell;
#[cfg(feature = "sim")]
pub mod grid_slurm;
pub mod mocap;
pub mod operators;
pub mod recommend;
pub mod report;
pub mod scan;
pub mod selftest;
#[cfg(feature = "sim")]
pub mod sim;
#[cfg(feature = "sim")]
pub mod sim_bench;
#[cfg(feature = "sim")]
pub mod sim_fidelity;
pub mod values;

/// Runs `dyret evolve`: in this process on the simulated robot with `--sim`, else through the
/// daemon.
pub fn evolve(args: &evolve::EvolveArgs) -> anyhow::Result<()> {
    if !args.sim {
        return evolve::run_socket(args);
    }
    #[cfg(feature = "sim")]
    return evolve_sim::run_sim(args);
    #[cfg(not(feature = "sim"))]
    anyhow::bail!(NO_SIM)
}

/// What a robot build (`--no-default-features`) says when asked for the simulated robot.
#[cfg(not(feature = "sim"))]
pub const NO_SIM: &str = "this dyret was built without the simulated robot (the `sim` feature, on \
                          by default); use the robot's daemon, or a default build";
