//! The files in `systemd/` agree with each other and with the daemon's defaults.

use std::path::Path;

use dyret::config::{DaemonConfig, DEFAULT_CONFIG_PATH};

const UNIT: &str = include_str!("../systemd/dyret.service");
const RULES: &str = include_str!("../systemd/99-dyret.rules");
const SYSUSERS: &str = include_str!("../systemd/dyret.sysusers");

/// Every value of `key` in the unit (`Key=value` lines, comments skipped).
fn values(key: &str) -> Vec<&'static str> {
    UNIT.lines()
        .filter(|l| !l.trim_start().starts_with('#'))
        .filter_map(|l| l.split_once('='))
        .filter(|(k, _)| k.trim() == key)
        .map(|(_, v)| v.trim())
        .collect()
}

fn value(key: &str) -> &'static str {
    let v = values(key);
    assert_eq!(v.len(), 1, "{key} must be set exactly once, found {v:?}");
    v[0]
}

#[test]
fn unit_has_the_required_settings() {
    for (key, expected) in [
        ("Type", "notify"),
        ("Restart", "on-failure"),
        ("User", "dyret"),
        ("Group", "dyret"),
        ("SupplementaryGroups", "dialout"),
        ("RuntimeDirectory", "dyret"),
        ("RuntimeDirectoryMode", "0750"),
        ("StateDirectory", "dyret"),
        ("ConfigurationDirectory", "dyret"),
        ("NoNewPrivileges", "yes"),
        ("ProtectSystem", "strict"),
        ("ProtectHome", "yes"),
        ("PrivateTmp", "yes"),
        ("DevicePolicy", "closed"),
        ("RestrictAddressFamilies", "AF_UNIX"),
        ("CapabilityBoundingSet", ""),
    ] {
        assert_eq!(value(key), expected, "{key}");
    }
    assert!(value("WatchdogSec").ends_with('s'));
    let allowed = values("DeviceAllow");
    assert!(allowed.contains(&"char-ttyUSB rw"), "{allowed:?}");
    let defaults = DaemonConfig::default();
    for port in [&defaults.servo_bus.port, &defaults.imu.port] {
        assert!(
            allowed.contains(&format!("{} rw", port.display()).as_str()),
            "{port:?} in {allowed:?}"
        );
    }
}

#[test]
fn unit_directories_match_the_default_paths() {
    let defaults = DaemonConfig::default();
    let run = Path::new("/run").join(value("RuntimeDirectory"));
    assert_eq!(defaults.paths.socket.parent(), Some(run.as_path()));
    assert_eq!(
        defaults.paths.state_dir,
        Path::new("/var/lib").join(value("StateDirectory"))
    );
    let etc = Path::new("/etc").join(value("ConfigurationDirectory"));
    assert_eq!(Path::new(DEFAULT_CONFIG_PATH).parent(), Some(etc.as_path()));
    assert_eq!(
        defaults.paths.calibration_file.parent(),
        Some(etc.as_path())
    );
    assert!(
        value("ExecStart").ends_with(&format!("dyret daemon --config {DEFAULT_CONFIG_PATH}")),
        "{}",
        value("ExecStart")
    );
}

#[test]
fn udev_rules_create_the_default_port_names_and_set_the_latency_timer() {
    let defaults = DaemonConfig::default();
    for port in [&defaults.servo_bus.port, &defaults.imu.port] {
        let name = port
            .strip_prefix("/dev")
            .expect("under /dev")
            .display()
            .to_string();
        assert!(
            RULES.contains(&format!("SYMLINK+=\"{name}\"")),
            "no rule creates {port:?}"
        );
    }
    assert!(RULES.contains("ATTRS{idVendor}==\"0403\", ATTRS{idProduct}==\"6014\""));
    assert!(RULES.contains("ATTRS{idVendor}==\"2639\""));
    assert!(RULES.contains("ATTR{device/latency_timer}=\"1\""));
}

#[test]
fn sysusers_puts_the_user_in_dialout() {
    let lines: Vec<&str> = SYSUSERS
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .collect();
    assert!(lines.iter().any(|l| l.starts_with("u dyret ")), "{lines:?}");
    assert!(lines.contains(&"m dyret dialout"), "{lines:?}");
}

#[test]
fn exec_start_parses_with_the_real_cli() {
    let exec = value("ExecStart");
    let words: Vec<&str> = exec.split_whitespace().collect();
    assert!(words[0].ends_with("/dyret"), "{exec}");
    assert_eq!(words[1], "daemon", "{exec}");
    let bin = env!("CARGO_BIN_EXE_dyret");
    let help = std::process::Command::new(bin)
        .args(["daemon", "--help"])
        .output()
        .expect("dyret daemon --help");
    assert!(help.status.success());
    let help = String::from_utf8_lossy(&help.stdout);
    for flag in words[2..].iter().filter(|w| w.starts_with("--")) {
        assert!(
            help.contains(flag),
            "{flag} of ExecStart is not in `dyret daemon --help`:\n{help}"
        );
    }
    // The whole command line parses (clap checks the arguments before --help; nothing starts).
    let mut args: Vec<&str> = words[1..].to_vec();
    args.push("--help");
    let out = std::process::Command::new(bin)
        .args(&args)
        .output()
        .expect("dyret daemon … --help");
    assert!(
        out.status.success(),
        "{exec}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The configuration it names is the shipped example's place, and the example parses.
    DaemonConfig::load(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/systemd/dyret.toml"
    )))
    .expect("systemd/dyret.toml");
}
