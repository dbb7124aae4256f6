//! `dyret calibrate`: walk the operator through recording the joints' zero offsets.
//!
//! The flow itself is [`dyret::robot::calibrate::run`] (tested with a scripted reader and scripted
//! input). What is missing is a [`dyret::robot::calibrate::JointReader`] on the real bus: it arrives
//! with the Dynamixel client (`src/dynamixel`), and `run` below then opens the servo port from the
//! configuration and passes it to the flow.

use std::path::PathBuf;

use dyret::config::DEFAULT_CONFIG_PATH;
use dyret::robot::calibration::REPOSITORY_CALIBRATION_PATH;
use dyret::robot::Calibration;

/// Arguments of `dyret calibrate`.
#[derive(clap::Args, Debug)]
pub struct CalibrateArgs {
    /// The calibration file to write (the daemon reads `paths.calibration_file`, by default
    /// /etc/dyret/calibration.json).
    #[arg(long, default_value = REPOSITORY_CALIBRATION_PATH)]
    pub output: PathBuf,
    /// Take IDs, directions, limits and geometry from this file (default: the output file if it
    /// exists, else the nominal calibration).
    #[arg(long)]
    pub base: Option<PathBuf>,
    /// The daemon configuration (servo port and baud rate).
    #[arg(long, default_value = DEFAULT_CONFIG_PATH)]
    pub config: PathBuf,
}

/// The base calibration: `--base`, else the existing output file, else nominal.
fn base_calibration(args: &CalibrateArgs) -> anyhow::Result<Calibration> {
    Ok(match &args.base {
        Some(base) => Calibration::load(base)?,
        None if args.output.exists() => Calibration::load(&args.output)?,
        None => Calibration::nominal(),
    })
}

/// Runs the command.
pub fn run(args: &CalibrateArgs) -> anyhow::Result<()> {
    let _base = base_calibration(args)?;
    anyhow::bail!(
        "dyret calibrate is not connected to the servo bus yet (it needs the Dynamixel client); \
         the base calibration is valid and {} was not touched",
        args.output.display()
    )
}
