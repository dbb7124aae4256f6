//! The host behind a USB-serial adapter (the default `SimConfig`): replies arrive in USB packets
//! of up to 62 bytes, a packet when full or 1 ms after its first byte reached the adapter.

mod common;

use std::time::Duration;

use common::*;
use dyret_firmware_protocol::dynamixel as dxl;
use dyret_sim::clock::SimTime;
use dyret_sim::wire::UsbDelivery;
use dyret_sim::{SimConfig, SimRobot};

#[test]
fn the_default_robot_sits_behind_an_ftdi_adapter_with_a_1_ms_latency_timer() {
    let c = SimConfig::default();
    assert_eq!(c.servo_usb, Some(UsbDelivery::FTDI_1MS));
    assert_eq!(c.imu_usb, Some(UsbDelivery::FTDI_1MS));
    assert_eq!(UsbDelivery::FTDI_1MS.payload_bytes, 62);
    assert_eq!(UsbDelivery::FTDI_1MS.latency, Duration::from_millis(1));
}

#[test]
fn a_short_reply_arrives_whole_one_latency_after_its_first_byte() {
    let mut h = Host::with(SimRobot::dyret());
    let ping = pkt(|b| dxl::encode_ping(b, 1));
    let t0 = h.now();
    h.send(&ping);
    let got = h.collect(Duration::from_millis(5));
    assert_eq!(got.len(), 14);
    // On the line the first reply byte arrives after the 10-byte Ping, the factory Return Delay
    // Time (500 µs) and one byte time; the adapter hands the packet over 1 ms later, all at once.
    let first_on_line = t0.0 + wire_ns(10) + 500 * US + wire_ns(1);
    assert!(got.iter().all(|&(t, _)| t.0 == first_on_line + 1_000 * US));
    assert_eq!(decode(&got).len(), 1);
}

#[test]
fn a_long_burst_arrives_in_full_packets_then_a_late_partial_one() {
    let mut h = Host::with(SimRobot::dyret());
    // Return Delay Time 0 everywhere, so a Sync Read's replies are back to back on the line.
    for id in 0..12u8 {
        h.write(id, 9, &[0]);
    }
    let ids: Vec<u8> = (0..12).collect();
    let sync = pkt(|b| dxl::encode_sync_read(b, 124, 23, &ids));
    let t0 = h.now();
    h.send(&sync);
    let got = h.collect(Duration::from_millis(5));
    let replies = decode(&got);
    assert_eq!(replies.len(), 12);
    let n = got.len() as u64;
    let first_on_line = t0.0 + wire_ns(sync.len() as u64) + wire_ns(1);
    // Byte i (from 0) reaches the adapter at first_on_line + i byte times: every 62nd byte
    // completes a packet, which the host gets at once; the rest come 1 ms after their first.
    for (i, &(t, _)) in got.iter().enumerate() {
        let i = i as u64;
        let packet = i / 62;
        let expected = if (packet + 1) * 62 <= n {
            first_on_line + wire_ns(packet * 62 + 61)
        } else {
            first_on_line + wire_ns(packet * 62) + 1_000 * US
        };
        assert_eq!(t, SimTime(expected), "byte {i} of {n}");
    }
}

#[test]
fn byte_level_config_sees_each_byte_at_its_arrival_on_the_line() {
    let mut h = Host::new();
    let ping = pkt(|b| dxl::encode_ping(b, 1));
    let t0 = h.now();
    h.send(&ping);
    let got = h.collect(Duration::from_millis(5));
    let first_on_line = t0.0 + wire_ns(10) + 500 * US + wire_ns(1);
    for (i, &(t, _)) in got.iter().enumerate() {
        assert_eq!(t.0, first_on_line + wire_ns(i as u64));
    }
}
