//! `dyret config`: check or show a daemon configuration without touching the robot.

use std::path::PathBuf;

use anyhow::Context;
use dyret::config::{DaemonConfig, DEFAULT_CONFIG_PATH};
use dyret::robot::{Calibration, CalibrationError};

/// Arguments of `dyret config`.
#[derive(clap::Args, Debug)]
pub struct ConfigArgs {
    #[command(subcommand)]
    pub action: ConfigAction,
}

/// What to do with the configuration.
#[derive(clap::Subcommand, Debug)]
pub enum ConfigAction {
    /// Parse and validate a configuration file and the calibration file it names.
    Check {
        /// The configuration file.
        #[arg(default_value = DEFAULT_CONFIG_PATH)]
        file: PathBuf,
        /// Check this calibration file instead of the one in `paths.calibration_file`.
        #[arg(long)]
        calibration: Option<PathBuf>,
    },
    /// Print the effective configuration as TOML (the built-in defaults without FILE).
    Show {
        /// The configuration file.
        file: Option<PathBuf>,
    },
}

/// Runs the command.
pub fn run(args: &ConfigArgs) -> anyhow::Result<()> {
    match &args.action {
        ConfigAction::Check { file, calibration } => {
            let config = DaemonConfig::load(file)?;
            let calibration_file = calibration
                .clone()
                .unwrap_or_else(|| config.paths.calibration_file.clone());
            let calibration = match Calibration::load(&calibration_file) {
                Ok(c) => c,
                // On a development machine the robot's calibration is not installed: say how
                // to check against the repository's.
                Err(e) if !calibration_file.exists() && calibration.is_none() => {
                    return Err(anyhow::Error::new(e).context(format!(
                        "{} names the calibration file {}, which does not exist here; to check \
                         against the repository's, add `--calibration calibration/dyret.json`",
                        file.display(),
                        calibration_file.display()
                    )))
                }
                Err(e) => return Err(e.into()),
            };
            calibration
                .check_servo_ids(&config.servo_bus.servo_ids)
                .map_err(|problems| CalibrationError::Invalid {
                    file: calibration_file.clone(),
                    problems,
                })?;
            println!("{}: ok", file.display());
            println!("{}: ok", calibration_file.display());
            Ok(())
        }
        ConfigAction::Show { file } => {
            let config = match file {
                Some(file) => DaemonConfig::load(file)?,
                None => DaemonConfig::default(),
            };
            print!(
                "{}",
                toml::to_string(&config).context("serialising the configuration")?
            );
            Ok(())
        }
    }
}
