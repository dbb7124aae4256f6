//! `dyret selftest`: on the stand, each servo moved a little and back, the board homed, the IMU
//! checked, and each safety rule that can be triggered safely triggered on the real devices and
//! seen to act (see `dyret::daemon::selftest`). Exit status 0 only when every check passed.
//! Ctrl-C (SIGINT) or SIGTERM is an e-stop — torque off at the next tick — and stops the
//! self-test without moving again; SIGUSR1 e-stops as for the daemon.

use std::path::PathBuf;

use dyret::daemon::run::Signals;
use dyret::daemon::selftest::{SelfTestOptions, SelfTestReport};

/// Arguments of `dyret selftest`.
#[derive(clap::Args, Debug)]
pub struct SelftestArgs {
    /// The configuration (default /etc/dyret/dyret.toml; with --sim and no --config, the built-in
    /// defaults and the nominal calibration). The daemon must not be running: it holds the ports.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Run on the simulated robot instead of the serial ports.
    #[arg(long)]
    pub sim: bool,
    /// How far each servo moves and back, degrees.
    #[arg(long, default_value_t = SelfTestOptions::default().move_deg)]
    pub move_deg: f64,
    /// How close each move must get, degrees.
    #[arg(long, default_value_t = SelfTestOptions::default().tolerance_deg)]
    pub tolerance_deg: f64,
    /// Profile Velocity of the moves, rpm (the configured slow-move velocity if lower).
    #[arg(long, default_value_t = SelfTestOptions::default().velocity_rpm)]
    pub velocity_rpm: f64,
    /// Drive cap while moving, percent of each servo's PWM Limit.
    #[arg(long, default_value_t = SelfTestOptions::default().drive_fraction * 100.0)]
    pub drive_percent: f64,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs the self-test and prints its report.
///
/// # Errors
/// Start-up failed, or a check failed.
pub fn run(args: &SelftestArgs) -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("error")),
        )
        .init();
    for (name, v, lo, hi) in [
        ("--move-deg", args.move_deg, 0.5, 15.0),
        ("--tolerance-deg", args.tolerance_deg, 0.1, 10.0),
        ("--velocity-rpm", args.velocity_rpm, 0.5, 30.0),
        ("--drive-percent", args.drive_percent, 10.0, 100.0),
    ] {
        if !(lo..=hi).contains(&v) {
            anyhow::bail!("{name} {v} is outside {lo}–{hi}");
        }
    }
    let options = SelfTestOptions {
        move_deg: args.move_deg,
        tolerance_deg: args.tolerance_deg,
        velocity_rpm: args.velocity_rpm,
        drive_fraction: args.drive_percent / 100.0,
        ..SelfTestOptions::default()
    };
    let (config, calibration) = super::daemon::load_config(args.config.as_deref(), args.sim)?;
    // Ctrl-C (and SIGTERM) is an e-stop — torque off at the next tick — and stops the self-test;
    // SIGUSR1 e-stops as for the daemon.
    let signals = Signals::default();
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, signals.estop.clone())?;
        signal_hook::flag::register(sig, signals.terminate.clone())?;
    }
    signal_hook::flag::register(signal_hook::consts::SIGUSR1, signals.estop.clone())?;
    let report = if args.sim {
        on_sim(config, calibration, &options, signals)?
    } else {
        dyret::daemon::selftest::selftest_hardware(config, calibration, &options, signals)?
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("{report}");
    }
    if report.passed() {
        Ok(())
    } else {
        let names: Vec<&str> = report.failures().map(|c| c.name).collect();
        anyhow::bail!("self-test failed: {}", names.join(", "))
    }
}

#[cfg(feature = "sim")]
fn on_sim(
    config: dyret::config::DaemonConfig,
    calibration: dyret::robot::Calibration,
    options: &SelfTestOptions,
    signals: Signals,
) -> anyhow::Result<SelfTestReport> {
    Ok(dyret::daemon::sim_platform::selftest_sim(
        config,
        calibration,
        options,
        signals,
        |_| Ok(()),
    )?)
}

#[cfg(not(feature = "sim"))]
fn on_sim(
    _: dyret::config::DaemonConfig,
    _: dyret::robot::Calibration,
    _: &SelfTestOptions,
    _: Signals,
) -> anyhow::Result<SelfTestReport> {
    anyhow::bail!(super::NO_SIM)
}
