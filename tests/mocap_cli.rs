//! `dyret mocap watch` against a real process: a simulated daemon (`dyret daemon --sim`) whose
//! position source is motion capture from the emulated Motive server, and the watch command
//! listening to the same multicast stream on loopback next to it; and the watch command's
//! failure when no server answers.

use std::net::UdpSocket;
use std::os::unix::net::UnixStream;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use dyret::config::DaemonConfig;
use dyret::mocap::MocapHealth;

const BIN: &str = env!("CARGO_BIN_EXE_dyret");

/// Two UDP ports free on loopback now.
fn free_ports() -> (u16, u16) {
    let a = UdpSocket::bind("127.0.0.1:0").unwrap();
    let b = UdpSocket::bind("127.0.0.1:0").unwrap();
    (
        a.local_addr().unwrap().port(),
        b.local_addr().unwrap().port(),
    )
}

#[test]
fn mocap_watch_follows_the_simulated_daemons_motion_capture_stream() {
    let dir = tempfile::tempdir().unwrap();
    let (command, data) = free_ports();
    let mut config = DaemonConfig::default();
    config.mocap.enabled = true;
    config.mocap.command_port = command;
    config.mocap.data_port = data;
    config.paths.state_dir = dir.path().join("state");
    let file = dir.path().join("dyret.toml");
    std::fs::write(&file, toml::to_string(&config).unwrap()).unwrap();
    // The configuration check accepts the section.
    let check = Command::new(BIN)
        .args(["config", "check", file.to_str().unwrap(), "--calibration"])
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/calibration/dyret.json"
        ))
        .output()
        .unwrap();
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stderr)
    );
    let socket = dir.path().join("dyret.sock");
    let log = std::fs::File::create(dir.path().join("stderr.log")).unwrap();
    let mut daemon = Command::new(BIN)
        .args(["daemon", "--sim", "--sim-speed", "1", "--config"])
        .arg(&file)
        .arg("--socket")
        .arg(&socket)
        .env_remove("NOTIFY_SOCKET")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .unwrap();
    let end = Instant::now() + Duration::from_secs(60);
    while UnixStream::connect(&socket).is_err() {
        if let Some(s) = daemon.try_wait().unwrap() {
            panic!(
                "the daemon exited ({s}):\n{}",
                std::fs::read_to_string(dir.path().join("stderr.log")).unwrap_or_default()
            );
        }
        assert!(Instant::now() < end, "no socket");
        std::thread::sleep(Duration::from_millis(20));
    }
    let watch = Command::new(BIN)
        .args(["mocap", "watch", "--config"])
        .arg(&file)
        .args(["--count", "2", "--json", "--connect-timeout-s", "20"])
        .output()
        .unwrap();
    // `dyret status` shows the daemon's motion capture too.
    let status = Command::new(BIN)
        .args(["status", "--socket"])
        .arg(&socket)
        .output()
        .unwrap();
    let _ = daemon.kill();
    let _ = daemon.wait();
    let stdout = String::from_utf8_lossy(&watch.stdout);
    assert!(
        watch.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&watch.stderr)
    );
    let lines: Vec<MocapHealth> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).expect("a health line"))
        .collect();
    assert_eq!(lines.len(), 2, "{stdout}");
    let h = &lines[1];
    assert!(h.connected && h.tracked, "{h:?}");
    assert_eq!(h.rigid_body_id, Some(1));
    // 100 frames a second in simulated time, the daemon at real time.
    assert!(h.frame_rate_hz > 60.0 && h.frame_rate_hz < 140.0, "{h:?}");
    let pose = h.pose.expect("a pose");
    // The trunk stands in its rest pose near the origin, above the floor.
    assert!(
        pose.position_m[2] > 0.2 && pose.position_m[2] < 0.6,
        "{pose:?}"
    );
    assert!(pose.position_m[0].abs() < 0.2 && pose.position_m[1].abs() < 0.2);
    let status = String::from_utf8_lossy(&status.stdout);
    assert!(status.contains("position: x"), "{status}");
    assert!(status.contains("(motion_capture)"), "{status}");
    assert!(status.contains("mocap:    Motive"), "{status}");
}

#[test]
fn mocap_watch_says_why_when_no_server_answers() {
    let (command, data) = free_ports();
    let out = Command::new(BIN)
        .args(["mocap", "watch", "--unicast", "--command-port"])
        .arg(command.to_string())
        .arg("--data-port")
        .arg(data.to_string())
        .args(["--connect-timeout-s", "0.5"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no stream from Motive"), "{err}");
    assert!(err.contains("no answer to the connect request"), "{err}");
}
