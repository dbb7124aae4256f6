//! Every injectable fault changes the bytes exactly as documented, and the next transaction is clean.

mod common;

use std::time::Duration;

use common::*;
use dyret_firmware_protocol::dynamixel as dxl;
use dyret_sim::clock::SimTime;
use dyret_sim::line_device::LineDevice;
use dyret_sim::plant::{Plant, SimplePlant};
use dyret_sim::wire::Line;
use dyret_sim::{Fault, FaultError, SimConfig, SimRobot};

const PING_1_REPLY: [u8; 14] = [
    0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x07, 0x00, 0x55, 0x00, 0x41, 0x01, 0x2D, 0x00, 0x00,
];

fn ping(id: u8) -> Vec<u8> {
    pkt(|b| dxl::encode_ping(b, id))
}

/// The clean reply to Ping ID 1 (MX-106, firmware 45) with its real CRC, and its timing.
fn clean_ping(h: &mut Host) -> Vec<(SimTime, u8)> {
    h.send(&ping(1));
    let bytes = h.collect(Duration::from_millis(5));
    let r = decode(&bytes);
    assert_eq!(r.len(), 1, "clean reply");
    assert_eq!(&r[0].raw[..12], &PING_1_REPLY[..12]);
    bytes
}

#[test]
fn dropped_byte_is_missing_and_the_rest_keep_their_times() {
    let mut h = Host::new();
    let clean = clean_ping(&mut h);
    h.robot
        .inject(Fault::DropReplyByte {
            id: 1,
            index: 9,
            replies: 2,
        })
        .unwrap();
    for _ in 0..2 {
        let t0 = h.now();
        h.send(&ping(1));
        let got = h.collect(Duration::from_millis(5));
        let mut expected: Vec<u8> = clean.iter().map(|&(_, b)| b).collect();
        expected.remove(9);
        assert_eq!(got.iter().map(|&(_, b)| b).collect::<Vec<_>>(), expected);
        // Byte 10 arrives when it would have: first byte + 10 byte times.
        let first = t0.0 + wire_ns(10) + 500 * US + wire_ns(1);
        assert_eq!(got[0].0 .0, first);
        assert_eq!(got[9].0 .0, first + wire_ns(10));
        assert!(decode(&got).is_empty());
    }
    clean_ping(&mut h);
}

#[test]
fn flipped_byte_and_garbled_crc() {
    let mut h = Host::new();
    let clean: Vec<u8> = clean_ping(&mut h).iter().map(|&(_, b)| b).collect();
    h.robot
        .inject(Fault::FlipReplyByte {
            id: 1,
            index: 10,
            xor: 0x40,
            replies: 1,
        })
        .unwrap();
    h.send(&ping(1));
    let got: Vec<u8> = h
        .collect(Duration::from_millis(5))
        .iter()
        .map(|&(_, b)| b)
        .collect();
    let mut expected = clean.clone();
    expected[10] ^= 0x40;
    assert_eq!(got, expected);
    clean_ping(&mut h);

    h.robot.inject(Fault::GarbleCrc { id: 1 }).unwrap();
    h.send(&ping(1));
    let got: Vec<u8> = h
        .collect(Duration::from_millis(5))
        .iter()
        .map(|&(_, b)| b)
        .collect();
    let mut expected = clean.clone();
    expected[12] ^= 0xFF;
    assert_eq!(got, expected);
    assert_eq!(h.robot.bus_stats().replies, 4);
    clean_ping(&mut h);
}

#[test]
fn delayed_reply_pushes_the_ones_after_it() {
    let mut h = Host::new();
    h.robot
        .inject(Fault::DelayReplies {
            id: 1,
            extra: Duration::from_millis(2),
            replies: 1,
        })
        .unwrap();
    let sync = pkt(|b| dxl::encode_sync_read(b, 132, 4, &[1, 2]));
    let t0 = h.now();
    let r = h.request(&sync);
    assert_eq!(r.len(), 2);
    let end = t0.0 + wire_ns(sync.len() as u64);
    assert_eq!(r[0].first.0, end + 500 * US + 2_000 * US + wire_ns(1));
    assert_eq!(r[1].first.0, r[0].last.0 + 500 * US + wire_ns(1));
    let t1 = h.now();
    let r = h.request(&sync);
    assert_eq!(
        r[0].first.0,
        t1.0 + wire_ns(sync.len() as u64) + 500 * US + wire_ns(1)
    );
}

#[test]
fn silent_device_still_executes_and_the_next_in_turn_waits() {
    let mut h = Host::new();
    h.robot
        .inject(Fault::Silence {
            id: 3,
            silent: true,
        })
        .unwrap();
    assert!(h.request(&ping(3)).is_empty());
    assert!(h.write(3, 65, &[1]).is_empty());
    let sync = pkt(|b| dxl::encode_sync_read(b, 65, 1, &[3, 4]));
    let t0 = h.now();
    let r = h.request(&sync);
    assert_eq!(r.iter().map(|r| r.id).collect::<Vec<_>>(), [4]);
    let end = t0.0 + wire_ns(sync.len() as u64);
    assert_eq!(r[0].first.0, end + 3_000 * US + 500 * US + wire_ns(1));
    h.robot
        .inject(Fault::Silence {
            id: 3,
            silent: false,
        })
        .unwrap();
    assert_eq!(h.read_u8(3, 65), 1, "the write while silent was executed");
}

#[test]
fn random_corruption_is_deterministic_for_a_seed_and_turns_off() {
    fn run(seed: u64) -> Vec<u8> {
        let mut h = Host::new();
        h.robot
            .inject(Fault::RandomReplyCorruption {
                id: None,
                seed,
                drop_probability: 0.05,
                flip_probability: 0.05,
            })
            .unwrap();
        let sync =
            pkt(|b| dxl::encode_sync_read(b, 124, 23, &[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]));
        let mut all = Vec::new();
        for _ in 0..20 {
            h.send(&sync);
            all.extend(h.collect(Duration::from_millis(5)).iter().map(|&(_, b)| b));
        }
        h.robot
            .inject(Fault::RandomReplyCorruption {
                id: None,
                seed,
                drop_probability: 0.0,
                flip_probability: 0.0,
            })
            .unwrap();
        clean_ping(&mut h);
        all
    }
    let a = run(7);
    assert_eq!(a, run(7));
    assert_ne!(a, run(8));
    // 20 × 12 replies of 34 bytes: some, not all, lost or flipped.
    let clean_len = 20 * 12 * 34;
    assert!(
        a.len() < clean_len && a.len() > clean_len * 9 / 10,
        "{}",
        a.len()
    );
    assert_eq!(
        SimRobot::dyret().inject(Fault::RandomReplyCorruption {
            id: Some(1),
            seed: 0,
            drop_probability: 1.5,
            flip_probability: 0.0
        }),
        Err(FaultError::BadProbability(1.5))
    );
}

#[test]
fn hardware_alert_on_the_board() {
    let mut h = Host::new();
    h.robot
        .inject(Fault::HardwareAlert { id: 20, bits: 0x10 })
        .unwrap();
    let r = h.read(20, 171, 1);
    assert_eq!((r[0].error, r[0].params[0]), (0x80, 0x10));
    assert_eq!(
        h.robot.inject(Fault::HardwareAlert { id: 99, bits: 1 }),
        Err(FaultError::NoSuchDevice(99))
    );
    h.one(&pkt(|b| dxl::encode_reboot(b, 20)));
    assert_eq!(h.read(20, 171, 1)[0].error, 0);
}

#[test]
fn plant_faults_need_a_plant_with_the_hook() {
    let boxed: Box<dyn Plant> = Box::new(SimplePlant::new());
    let robot = SimRobot::dyret_with(boxed, SimConfig::default());
    assert_eq!(
        robot.inject(Fault::JamActuator {
            channel: 0,
            jammed: true
        }),
        Err(FaultError::UnsupportedByPlant("jam_actuator"))
    );
    // The boxed plant still drives the devices.
    let mut h = Host::with(robot);
    assert_eq!(h.one(&ping(1)).id, 1);
}

/// A tiny line device: echoes every byte it receives, when polled.
#[derive(Default)]
struct Echo {
    pending: Vec<u8>,
}

impl LineDevice for Echo {
    fn on_bytes(&mut self, _now: SimTime, bytes: &[u8]) {
        self.pending.extend_from_slice(bytes);
    }
    fn poll(&mut self, now: SimTime, _plant: &dyn Plant, out: &mut Line, baud: u32) {
        if !self.pending.is_empty() {
            out.send(now, &self.pending, baud);
            self.pending.clear();
        }
    }
}

#[test]
fn line_device_echoes_at_the_line_rate_and_imu_stall_holds_it() {
    // Byte by byte on the line (no USB adapter), to see each echo's own time.
    let robot = SimRobot::dyret_with(SimplePlant::new(), SimConfig::byte_level());
    robot.set_imu_device(Box::new(Echo::default()));
    let mut imu = robot.imu_port();
    assert_eq!(imu.baud_rate(), 115_200);
    let bit = 10_000_000_000u64 / 115_200; // ns per byte
    let t0 = robot.now();
    imu.write_all(&[1, 2, 3]);
    let mut got = Vec::new();
    let mut buf = [0u8; 8];
    while got.len() < 3 {
        let n = imu.read(&mut buf, Duration::from_millis(5));
        assert!(n > 0);
        got.extend(buf[..n].iter().map(|&b| (imu.now(), b)));
    }
    // Each byte is echoed as it arrives: byte i back at t0 + (i + 2) byte times.
    for (i, &(t, b)) in got.iter().enumerate() {
        assert_eq!(b, i as u8 + 1);
        assert_eq!(t.0, t0.0 + (i as u64 + 2) * bit);
    }
    // Stalled: nothing comes back for 50 ms, then the held bytes do.
    robot
        .inject(Fault::StallImu {
            duration: Duration::from_millis(50),
        })
        .unwrap();
    let t1 = robot.now();
    imu.write_all(&[9]);
    assert_eq!(imu.read(&mut buf, Duration::from_millis(40)), 0);
    let n = imu.read(&mut buf, Duration::from_millis(40));
    assert_eq!((n, buf[0]), (1, 9));
    assert!(imu.now().since(t1) >= Duration::from_millis(50));
    // The servo bus is unaffected and shares the clock.
    assert_eq!(robot.servo_port().now(), imu.now());
}
