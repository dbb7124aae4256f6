//! `dyret sim --pty` through real pseudo-terminals: the serial transport and `dyret scan` talk to
//! the simulated robot as to hardware.
//!
//! This runs in real time (it is the one place where the simulator follows the wall clock), so the
//! deadlines get a generous host margin: the machine running the tests may be busy.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use dyret::dynamixel::{BusConfig, DeviceModel, DynamixelBus};
use dyret::imu::{Mti30, MtiOptions};
use dyret::transport::serial::SerialTransport;
use dyret_firmware_protocol::control_table::mx;

/// Kills the simulator however the test ends.
struct Sim(Child);

impl Drop for Sim {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn start_sim() -> (Sim, String, String) {
    start_sim_with(&[])
}

fn start_sim_with(extra: &[&str]) -> (Sim, String, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_dyret"))
        .args(["sim", "--pty"])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("spawn dyret sim --pty");
    let stdout = child.stdout.take().expect("piped stdout");
    let sim = Sim(child);
    let mut line = String::new();
    BufReader::new(stdout)
        .read_line(&mut line)
        .expect("read the JSON line");
    let v: serde_json::Value = serde_json::from_str(&line).expect("one JSON line");
    let servo = v["servo_bus"].as_str().expect("servo_bus path").to_owned();
    let imu = v["imu"].as_str().expect("imu path").to_owned();
    (sim, servo, imu)
}

const MARGIN_MS: u64 = 30;

fn config() -> BusConfig {
    BusConfig {
        usb_margin: Duration::from_millis(MARGIN_MS),
        ..BusConfig::default()
    }
}

#[test]
fn serial_transport_and_dyret_scan_talk_to_the_simulator() {
    let (_sim, servo_path, imu_path) = start_sim();
    assert!(servo_path.starts_with("/dev/"), "{servo_path}");

    // The daemon's own serial transport, as on the robot.
    {
        let port = SerialTransport::open(&servo_path, 1_000_000).expect("open the servo pty");
        let mut bus = DynamixelBus::new(port, config());
        for id in 0..12u8 {
            let info = bus.ping(id).expect("servo answers");
            let expected = if id % 3 == 0 {
                DeviceModel::Mx64
            } else {
                DeviceModel::Mx106
            };
            assert_eq!(info.model(), expected, "ID {id}");
        }
        assert_eq!(bus.ping(20).unwrap().model(), DeviceModel::ActuatorBoard);
        let ids: Vec<u8> = (0..12).collect();
        let r = bus
            .sync_read(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &ids)
            .unwrap();
        assert!(r.all_ok(), "{:?}", r.errors().collect::<Vec<_>>());
    }

    // Closed and reopened at another baud setting: still served.
    {
        let port = SerialTransport::open(&servo_path, 57_600).expect("reopen the servo pty");
        let mut bus = DynamixelBus::new(port, config());
        assert_eq!(bus.ping(3).unwrap().model(), DeviceModel::Mx64);
    }

    // `dyret scan` as an operator would run it.
    let out = Command::new(env!("CARGO_BIN_EXE_dyret"))
        .args(["scan", "--port", &servo_path, "--json"])
        .args(["--usb-margin-ms", &MARGIN_MS.to_string()])
        .output()
        .expect("run dyret scan");
    assert!(
        out.status.success(),
        "scan failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let devices: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON object per line"))
        .collect();
    let ids: Vec<u64> = devices.iter().filter_map(|d| d["id"].as_u64()).collect();
    assert_eq!(ids, [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 20]);
    for d in &devices {
        let id = d["id"].as_u64().unwrap_or(255);
        let expected = match id {
            20 => "actuator board",
            0 | 3 | 6 | 9 => "MX-64",
            _ => "MX-106",
        };
        assert_eq!(d["model"], expected, "{d}");
        assert!(d.get("error").is_none(), "{d}");
        if id == 20 {
            assert_eq!(d["board"]["lengths_mm"].as_array().map(Vec::len), Some(8));
            assert_eq!(d["board"]["states"][0], "idle");
        } else {
            assert_eq!(d["servo"]["position_ticks"], 2048);
            assert_eq!(d["servo"]["voltage_v"], 12.0);
        }
    }

    // The IMU pty carries the emulated MTi-30: the real driver brings it up over the serial
    // transport and samples stream at 100 Hz, level at rest.
    let imu = SerialTransport::open(&imu_path, 115_200).expect("open the IMU pty");
    let mut mti = Mti30::open(imu, None, MtiOptions::default()).expect("bring up the MTi-30");
    let mut samples = Vec::new();
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    while samples.len() < 20 && std::time::Instant::now() < deadline {
        if let Ok(s) = mti.next_sample(Duration::from_millis(500)) {
            samples.push(s);
        }
    }
    assert!(samples.len() >= 20, "only {} IMU samples", samples.len());
    for w in samples.windows(2) {
        assert!(w[1].sensor_time_s > w[0].sensor_time_s);
    }
    let last = samples[samples.len() - 1];
    assert!((last.acceleration_m_s2[2] - 9.81).abs() < 0.2, "{last:?}");
}

#[test]
fn the_physics_world_behind_the_pty_answers_the_same_bus() {
    let (_sim, servo_path, _imu) = start_sim_with(&["--physics"]);
    let port = SerialTransport::open(&servo_path, 1_000_000).expect("open the servo pty");
    let mut bus = DynamixelBus::new(port, config());
    let ids: Vec<u8> = (0..12).collect();
    let r = bus
        .sync_read(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &ids)
        .unwrap();
    assert!(r.all_ok(), "{:?}", r.errors().collect::<Vec<_>>());
    // Torque off on the physics world: the legs have sagged away from the centre position,
    // which the kinematic plant (every joint at 2048 ticks) never does.
    let moved = ids
        .iter()
        .filter(|&&id| matches!(r.field(id, &mx::PRESENT_POSITION), Some(Ok(t)) if (t - 2048).abs() > 20))
        .count();
    assert!(moved >= 6, "only {moved} joints away from the centre");
    assert_eq!(bus.ping(20).unwrap().model(), DeviceModel::ActuatorBoard);
}

#[test]
fn a_late_reader_of_the_imu_gets_no_backlog() {
    use std::io::Read as _;
    use std::os::unix::fs::OpenOptionsExt as _;
    let (_sim, _servo, imu_path) = start_sim();
    // Nobody reads the IMU line for a while: that is the situation under test, so this one wait
    // is on the wall clock (the pty simulator follows it). Before, the pty buffered all of it.
    std::thread::sleep(Duration::from_millis(800));
    let mut port = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(0o4000 | 0o400) // O_NONBLOCK | O_NOCTTY
        .open(&imu_path)
        .expect("open the IMU pty");
    // Raw mode, as `stty raw` or any serial library sets it.
    let status = Command::new("stty")
        .args(["-F", &imu_path, "raw"])
        .status()
        .expect("stty runs");
    assert!(status.success());
    // What is there at once, and over the next 200 ms (polled, bounded).
    let mut got = Vec::new();
    let start = std::time::Instant::now();
    let mut buf = [0u8; 4096];
    while start.elapsed() < Duration::from_millis(200) {
        match port.read(&mut buf) {
            Ok(n) => got.extend_from_slice(&buf[..n]),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(2));
            }
            Err(e) => panic!("reading the IMU pty: {e}"),
        }
    }
    let frames = got.windows(2).filter(|w| w == &[0xFA, 0xFF]).count();
    // 100 Hz for 0.2 s is about 20 frames; 0.8 s of backlog would add about 80 more.
    assert!(
        (5..=40).contains(&frames),
        "{frames} frame starts in 0.2 s after opening ({} bytes)",
        got.len()
    );
}
