//! `dyret calibrate`: walk the operator through recording the joints' zero offsets.
//!
//! The flow itself is [`dyret::robot::calibrate::run`] (tested with a scripted reader and scripted
//! input); the servo access is [`dyret::daemon::startup::BusJointReader`] on the configured servo
//! port.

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

/// Runs the command: opens the configured servo port and walks the operator through the flow.
pub fn run(args: &CalibrateArgs) -> anyhow::Result<()> {
    let base = base_calibration(args)?;
    let config = dyret::config::DaemonConfig::load(&args.config)?;
    let port = config.servo_bus.port.display().to_string();
    let transport = dyret::transport::serial::SerialTransport::open(&port, config.servo_bus.baud)
        .map_err(|e| anyhow::anyhow!("servo bus {port}: {e}"))?;
    let mut bus =
        dyret::dynamixel::DynamixelBus::new(transport, dyret::dynamixel::BusConfig::default());
    let mut reader = dyret::daemon::startup::BusJointReader {
        bus: &mut bus,
        ids: base.servo_ids(),
    };
    let stdin = std::io::stdin();
    let mut input = stdin.lock();
    let mut out = std::io::stdout();
    let outcome =
        dyret::robot::calibrate::run(&mut reader, &base, &args.output, &mut input, &mut out)?;
    println!("{outcome:?}");
    Ok(())
}
