//! `dyret selftest` on the simulated robot (on its simulated stand): every check passes on a
//! healthy robot, and the self-test fails, naming the rule, when a servo is silenced, when the
//! configured stop temperature is below the present temperature, or when the bus watchdog is
//! configured off.

use std::process::Command;

use dyret::config::DaemonConfig;
use dyret::daemon::selftest::{Outcome, SelfTestOptions, SelfTestReport};
use dyret::daemon::sim_platform::selftest_sim;
use dyret::robot::Calibration;
use dyret_sim::Fault;

fn selftest(config: DaemonConfig, silence: Option<u8>) -> SelfTestReport {
    selftest_sim(
        config,
        Calibration::nominal(),
        &SelfTestOptions::default(),
        dyret::daemon::run::Signals::default(),
        |robot| match silence {
            Some(id) => robot
                .inject(Fault::Silence { id, silent: true })
                .map_err(|e| e.to_string()),
            None => Ok(()),
        },
    )
    .expect("start-up")
}

fn outcome(report: &SelfTestReport, name: &str) -> (Outcome, String) {
    let c = report
        .checks
        .iter()
        .find(|c| c.name == name)
        .unwrap_or_else(|| panic!("no check {name}: {report}"));
    (c.outcome, c.detail.clone())
}

#[test]
fn every_check_passes_on_a_healthy_simulated_robot() {
    let report = selftest(DaemonConfig::default(), None);
    assert!(report.passed(), "{report}");
    let names: Vec<&str> = report.checks.iter().map(|c| c.name).collect();
    assert_eq!(
        names,
        [
            "servos",
            "imu",
            "motion",
            "actuators",
            "bus watchdog",
            "communication fault",
            "temperature limit",
            "e-stop"
        ]
    );
    // Each rule was seen to act, not merely asked to.
    assert!(outcome(&report, "bus watchdog").1.contains("tripped"));
    assert!(outcome(&report, "communication fault")
        .1
        .contains("failed ticks in a row"));
    assert!(outcome(&report, "temperature limit")
        .1
        .contains("torque off"));
    assert!(outcome(&report, "e-stop").1.contains("1 tick(s)"));
}

#[test]
fn a_silenced_servo_fails_the_servo_check_by_name_and_nothing_moves() {
    let report = selftest(DaemonConfig::default(), Some(7));
    assert!(!report.passed());
    let (o, detail) = outcome(&report, "servos");
    assert_eq!(o, Outcome::Failed, "{report}");
    assert!(
        detail.contains("communication: servo 7 (br_femur) did not answer"),
        "{detail}"
    );
    for name in ["motion", "actuators", "e-stop"] {
        assert_eq!(outcome(&report, name).0, Outcome::Skipped, "{report}");
    }
}

#[test]
fn a_stop_temperature_below_the_present_one_fails_by_rule() {
    let mut config = DaemonConfig::default();
    // The simulated servos start at the ambient 25 °C.
    config.limits.temperature_warn_c = 18.0;
    config.limits.temperature_stop_c = 20.0;
    config.limits.temperature_resume_c = 15.0;
    let report = selftest(config, None);
    assert!(!report.passed());
    let (o, detail) = outcome(&report, "servos");
    assert_eq!(o, Outcome::Failed, "{report}");
    assert!(
        detail
            .contains("temperature: servo 0 (fl_coxa) at 25 °C, at or above the stop limit 20 °C"),
        "{detail}"
    );
    assert_eq!(outcome(&report, "motion").0, Outcome::Skipped);
}

#[test]
fn a_disabled_bus_watchdog_fails_its_check() {
    let mut config = DaemonConfig::default();
    config.servo_settings.bus_watchdog_ms = 0;
    let report = selftest(config, None);
    let (o, detail) = outcome(&report, "bus watchdog");
    assert_eq!(o, Outcome::Failed, "{report}");
    assert!(detail.contains("disabled"), "{detail}");
    // The other rules are still exercised.
    assert_eq!(outcome(&report, "e-stop").0, Outcome::Passed, "{report}");
}

#[test]
fn the_command_line_prints_the_report_and_exits_by_its_verdict() {
    let out = Command::new(env!("CARGO_BIN_EXE_dyret"))
        .args(["selftest", "--sim", "--json"])
        .output()
        .expect("runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_str(&stdout).expect("JSON report");
    assert_eq!(json["backend"], "sim");
    assert_eq!(json["checks"].as_array().map(Vec::len), Some(8));
    assert!(json["checks"]
        .as_array()
        .unwrap()
        .iter()
        .all(|c| c["outcome"] == "passed"));
    let bad = Command::new(env!("CARGO_BIN_EXE_dyret"))
        .args(["selftest", "--sim", "--move-deg", "40"])
        .output()
        .expect("runs");
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--move-deg 40 is outside"));
}

#[test]
fn a_stop_signal_e_stops_and_skips_every_moving_check() {
    // What SIGINT/SIGTERM does in `dyret selftest`: both flags set.
    let signals = dyret::daemon::run::Signals::default();
    let (estop, terminate) = (signals.estop.clone(), signals.terminate.clone());
    let mut robot = None;
    let report = selftest_sim(
        DaemonConfig::default(),
        Calibration::nominal(),
        &SelfTestOptions::default(),
        signals,
        |r| {
            // Right after start-up, as if Ctrl-C came then.
            estop.store(true, std::sync::atomic::Ordering::SeqCst);
            terminate.store(true, std::sync::atomic::Ordering::SeqCst);
            robot = Some(r.clone());
            Ok(())
        },
    )
    .expect("start-up");
    for name in ["motion", "actuators", "bus watchdog", "e-stop"] {
        let (o, detail) = outcome(&report, name);
        assert_eq!(o, Outcome::Skipped, "{report}");
        assert!(detail.contains("stopped"), "{detail}");
    }
    // Every servo's torque is off at the end.
    let robot = robot.unwrap();
    for id in 0..12u8 {
        let torque = robot
            .with_device::<dyret_sim::devices::EmulatedServo, _>(id, |s| {
                s.memory()
                    [usize::from(dyret_firmware_protocol::control_table::mx::TORQUE_ENABLE.address)]
            })
            .unwrap();
        assert_eq!(torque, 0, "servo {id}");
    }
}
