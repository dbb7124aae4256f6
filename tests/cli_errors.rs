//! A user's mistakes get one clear message, with a hint that fits, and a non-zero exit — never
//! a stack trace, even with `RUST_BACKTRACE=1`.

use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_dyret");
const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn dyret(args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .env("RUST_BACKTRACE", "1")
        .env_remove("DYRET_SOCKET")
        .output()
        .expect("dyret runs")
}

/// Fails, and returns stderr.
fn fails(args: &[&str]) -> String {
    let out = dyret(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "{args:?} succeeded: {err}");
    assert!(
        !err.contains("Stack backtrace") && !err.contains("stack backtrace"),
        "a backtrace for a user error ({args:?}):\n{err}"
    );
    err
}

#[test]
fn a_directory_given_as_the_socket_is_named_as_one() {
    let dir = tempfile::tempdir().unwrap();
    let err = fails(&["status", "--socket", dir.path().to_str().unwrap()]);
    assert!(err.contains("that is a directory, not a socket"), "{err}");
    assert!(!err.contains("is the daemon running"), "{err}");
}

#[test]
fn a_regular_file_given_as_the_socket_is_not_a_socket() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("plain");
    std::fs::write(&file, b"x").unwrap();
    let err = fails(&["estop", "--socket", file.to_str().unwrap()]);
    assert!(err.contains("that is not a socket"), "{err}");
}

#[test]
fn a_stale_socket_says_nothing_listens() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("stale.sock");
    drop(std::os::unix::net::UnixListener::bind(&path).unwrap());
    let err = fails(&["status", "--socket", path.to_str().unwrap()]);
    assert!(err.contains("nothing listens on it"), "{err}");
    assert!(!err.contains("systemctl"), "{err}");
}

#[test]
fn the_socket_can_come_from_dyret_socket() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("from-env.sock");
    let out = Command::new(BIN)
        .arg("status")
        .env("DYRET_SOCKET", &path)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("from-env.sock"), "{err}");
}

#[test]
fn a_bad_experiment_id_and_a_missing_state_dir_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let err = fails(&[
        "experiment",
        "show",
        "nope",
        "--state-dir",
        dir.path().to_str().unwrap(),
    ]);
    assert!(err.contains("no experiment \"nope\""), "{err}");
    assert!(err.contains("dyret experiments"), "{err}");
    let missing = dir.path().join("nonexistent");
    let err = fails(&["experiments", "--dir", missing.to_str().unwrap()]);
    assert!(err.contains("no such state directory"), "{err}");
    // An empty one is fine.
    let out = dyret(&["experiments", "--state-dir", dir.path().to_str().unwrap()]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("no experiments"));
}

#[test]
fn a_percentage_as_complexity_suggests_the_fraction() {
    let err = fails(&[
        "evolve",
        "--sim",
        "--complexity",
        "20",
        "--evaluations",
        "64",
    ]);
    assert!(err.contains("did you mean 0.2?"), "{err}");
    assert!(err.contains("0–100 %"), "{err}");
    let err = fails(&["walk", "--complexity", "0", "--seconds", "601"]);
    assert!(err.contains("--seconds"), "{err}");
    assert!(!err.contains("duration_s"), "{err}");
}

#[test]
fn bad_hex_is_said_once() {
    let mut child = Command::new(BIN)
        .args(["decode", "--protocol", "dynamixel"])
        .env("RUST_BACKTRACE", "1")
        .stdin(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    use std::io::Write as _;
    child
        .stdin
        .take()
        .unwrap()
        .write_all(b"FF FF hh\n")
        .unwrap();
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert_eq!(err.matches("bad hex digit").count(), 1, "{err}");
    assert!(!err.contains("backtrace"), "{err}");
}

#[test]
fn config_check_without_the_installed_calibration_says_how() {
    let config = format!("{ROOT}/systemd/dyret.toml");
    if std::path::Path::new("/etc/dyret/calibration.json").exists() {
        return; // a robot's computer: the installed calibration is what it should check
    }
    let err = fails(&["config", "check", &config]);
    assert!(
        err.contains("--calibration calibration/dyret.json"),
        "{err}"
    );
}

#[test]
fn version_names_the_build() {
    let out = dyret(&["version"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for field in ["commit:", "target:", "profile:", "features:", "rustc:"] {
        assert!(text.contains(field), "{field} missing in\n{text}");
    }
    assert!(text.contains(std::env::consts::ARCH), "{text}");
}
