//! `dyret sim --pty` through real pseudo-terminals: the serial transport and `dyret scan` talk to
//! the simulated robot as to hardware.
//!
//! This runs in real time (it is the one place where the simulator follows the wall clock), so the
//! deadlines get a generous host margin: the machine running the tests may be busy.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use dyret::dynamixel::{BusConfig, DeviceModel, DynamixelBus};
use dyret::transport::serial::SerialTransport;
use dyret::transport::Transport;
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
    let mut child = Command::new(env!("CARGO_BIN_EXE_dyret"))
        .args(["sim", "--pty"])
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

    // The IMU pty opens like a serial port (silent until the MTi-30 emulation is on its line).
    let mut imu = SerialTransport::open(&imu_path, 115_200).expect("open the IMU pty");
    let mut buf = [0u8; 64];
    let _ = imu.read(&mut buf, Duration::from_millis(20)).expect("read");
}
