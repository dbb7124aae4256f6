//! `dyret config check` as an operator runs it: the built binary on real and broken files.

use std::process::Command;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn run(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_dyret"))
        .args(args)
        .output()
        .expect("dyret runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn the_example_config_and_the_repository_calibration_check_out() {
    let config = format!("{ROOT}/systemd/dyret.toml");
    let calibration = format!("{ROOT}/calibration/dyret.json");
    let (code, stdout, stderr) = run(&["config", "check", &config, "--calibration", &calibration]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("dyret.toml: ok"), "{stdout}");
    assert!(stdout.contains("dyret.json: ok"), "{stdout}");
}

#[test]
fn a_broken_config_names_file_line_and_field() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("dyret.toml");
    let example = std::fs::read_to_string(format!("{ROOT}/systemd/dyret.toml")).expect("example");
    std::fs::write(
        &path,
        example.replace("loop_rate_hz = 100", "loop_rate_hz = 0"),
    )
    .expect("write");
    let (code, _, stderr) = run(&["config", "check", path.to_str().expect("utf-8")]);
    assert_ne!(code, 0);
    assert!(stderr.contains(&format!("{}:", path.display())), "{stderr}");
    assert!(stderr.contains("control.loop_rate_hz"), "{stderr}");
    assert!(stderr.contains("expected 1–1000 Hz, found 0"), "{stderr}");
}

#[test]
fn a_broken_calibration_names_file_and_json_path() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("calibration.json");
    let good = std::fs::read_to_string(format!("{ROOT}/calibration/dyret.json")).expect("file");
    std::fs::write(
        &path,
        good.replacen("\"direction\": 1", "\"direction\": 2", 1),
    )
    .expect("write");
    let config = format!("{ROOT}/systemd/dyret.toml");
    let (code, _, stderr) = run(&[
        "config",
        "check",
        &config,
        "--calibration",
        path.to_str().expect("utf-8"),
    ]);
    assert_ne!(code, 0);
    assert!(stderr.contains("calibration.json:"), "{stderr}");
    assert!(stderr.contains("joints[0].direction"), "{stderr}");
}

#[test]
fn show_prints_the_defaults_as_toml() {
    let (code, stdout, stderr) = run(&["config", "show"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("loop_rate_hz = 100"), "{stdout}");
}

#[test]
fn calibrate_without_a_configuration_names_the_file_and_touches_nothing() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("dyret.json");
    let config = dir.path().join("missing.toml");
    let (code, _, stderr) = run(&[
        "calibrate",
        "--output",
        out.to_str().expect("utf-8"),
        "--config",
        config.to_str().expect("utf-8"),
    ]);
    assert_ne!(code, 0);
    assert!(stderr.contains("missing.toml"), "{stderr}");
    assert!(!out.exists());
}
