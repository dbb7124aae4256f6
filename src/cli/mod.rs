//! One module per `dyret` subcommand: argument structs (clap) and the glue that runs them.

pub mod calibrate;
pub mod config;
pub mod control;
pub mod daemon;
pub mod decode;
pub mod evolve;
pub mod fake_experiment;
pub mod gait;
pub mod grid;
pub mod report;
pub mod scan;
pub mod sim;
pub mod sim_bench;
