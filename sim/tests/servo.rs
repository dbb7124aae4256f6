//! The emulated MX servos, byte by byte through the mock bus.

mod common;

use std::time::Duration;

use common::*;
use dyret_firmware_protocol::control_table::mx;
use dyret_firmware_protocol::dynamixel::{self as dxl, FactoryResetOption};
use dyret_sim::clock::SimTime;
use dyret_sim::devices::servo::hw;
use dyret_sim::Fault;

const ACCESS: u8 = 7;
const RANGE: u8 = 4;
const LENGTH: u8 = 5;
const INSTRUCTION: u8 = 2;

#[test]
fn ping_reports_model_and_firmware_of_every_device() {
    let mut h = Host::new();
    for id in 0..12u8 {
        let r = h.one(&pkt(|b| dxl::encode_ping(b, id)));
        let model = if id % 3 == 0 { 311u16 } else { 321 };
        assert_eq!((r.id, r.error), (id, 0));
        assert_eq!(
            r.params,
            [model.to_le_bytes()[0], model.to_le_bytes()[1], 45]
        );
    }
    // The board, byte for byte as in its spec's example.
    let r = h.one(&[0xFF, 0xFF, 0xFD, 0x00, 0x14, 0x03, 0x00, 0x01, 0x1F, 0x4A]);
    assert_eq!(
        r.raw,
        [0xFF, 0xFF, 0xFD, 0x00, 0x14, 0x07, 0x00, 0x55, 0x00, 0x44, 0x59, 0x01, 0xE2, 0x46]
    );
    // Nobody at ID 30.
    assert!(h.request(&pkt(|b| dxl::encode_ping(b, 30))).is_empty());
    // The Firmware Version register says what Ping says.
    for id in [0u8, 4] {
        let r = &h.read(id, mx::FIRMWARE_VERSION.address, 1)[0];
        assert_eq!((r.error, r.params.as_slice()), (0, &[45u8][..]), "ID {id}");
    }
}

#[test]
fn reply_starts_return_delay_after_the_instruction() {
    let mut h = Host::new();
    let t0 = h.now();
    let ping = pkt(|b| dxl::encode_ping(b, 1));
    let r = h.one(&ping);
    // 10 instruction bytes, 500 µs default return delay, then the first reply byte.
    assert_eq!(r.first.0, t0.0 + wire_ns(10) + 500 * US + wire_ns(1));
    assert_eq!(r.last.0, r.first.0 + wire_ns(13));
    // Return delay 0 (EEPROM, torque off): the reply follows the instruction at once.
    assert_eq!(h.write_err(1, 9, &[0]), 0);
    let t1 = h.now();
    let r = h.one(&ping);
    assert_eq!(r.first.0, t1.0 + wire_ns(11));
}

#[test]
fn every_write_rule_has_its_error_number() {
    let mut h = Host::new();
    // Reference vector: write ID 1 goal 512 → `… 55 00 A1 0C`.
    let r = h.one(&[
        0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x09, 0x00, 0x03, 0x74, 0x00, 0x00, 0x02, 0x00, 0x00, 0xCA,
        0x89,
    ]);
    assert_eq!(
        r.raw,
        [0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x04, 0x00, 0x55, 0x00, 0xA1, 0x0C]
    );
    // Read-only item.
    assert_eq!(h.write_err(1, 132, &[0, 0, 0, 0]), ACCESS);
    // Reserved address.
    assert_eq!(h.write_err(1, 14, &[0]), ACCESS);
    // Past the table.
    assert_eq!(h.write_err(1, 251, &[0, 0]), ACCESS);
    // Raw range and configured limits.
    assert_eq!(h.write_err(1, 116, &4096u32.to_le_bytes()), RANGE);
    assert_eq!(h.write_err(1, 64, &[2]), RANGE);
    assert_eq!(h.write_err(1, 52, &1000u32.to_le_bytes()), 0); // Min Position Limit 1000
    assert_eq!(h.write_err(1, 116, &999u32.to_le_bytes()), RANGE);
    assert_eq!(h.write_err(1, 116, &1000u32.to_le_bytes()), 0);
    assert_eq!(h.write_err(1, 104, &361i32.to_le_bytes()), RANGE); // > Velocity Limit 360
    assert_eq!(h.write_err(1, 102, &2048i16.to_le_bytes()), RANGE);
    // Partial items.
    assert_eq!(h.write_err(1, 116, &[0, 2]), LENGTH);
    assert_eq!(h.write_err(1, 117, &[0, 2, 0, 0]), LENGTH);
    // EEPROM locked while torque is on (reference torque-on vector).
    let r = h.one(&[
        0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x06, 0x00, 0x03, 0x40, 0x00, 0x01, 0xDB, 0x66,
    ]);
    assert_eq!(r.error, 0);
    assert_eq!(h.write_err(1, 7, &[5]), ACCESS);
    assert_eq!(h.write_err(1, 63, &[52, 0]), ACCESS); // Shutdown + Torque Enable together
    assert_eq!(h.write_err(1, 65, &[1]), 0); // RAM is fine
    assert_eq!(h.write_err(1, 64, &[0]), 0);
    assert_eq!(h.write_err(1, 31, &[70]), 0); // unlocked again
                                              // Unknown instruction 0x07, and a Read with the wrong parameter count.
    let mut bad = [0u8; 16];
    let n = {
        let mut w = dxl::PacketWriter::instruction(&mut bad, 1, dxl::Instruction::Ping).unwrap();
        w.push(&[]).unwrap();
        w.finish().unwrap()
    };
    bad[7] = 0x07;
    let crc = dxl::crc::crc16(&bad[..n - 2]).to_le_bytes();
    bad[n - 2..n].copy_from_slice(&crc);
    assert_eq!(h.one(&bad[..n]).error, INSTRUCTION);
    let mut short = pkt(|b| dxl::encode_write(b, 1, 0x84, &[4]));
    short[7] = 0x02; // a Read with 3 parameter bytes
    let n = short.len();
    let crc = dxl::crc::crc16(&short[..n - 2]).to_le_bytes();
    short[n - 2..].copy_from_slice(&crc);
    assert_eq!(h.one(&short).error, LENGTH);
    // Reads: length 0, past the end.
    assert_eq!(h.read(1, 132, 0)[0].error, LENGTH);
    assert_eq!(h.read(1, 250, 4)[0].error, ACCESS);
    // Action without Reg Write; Control Table Backup is not an MX(2.0) instruction.
    assert_eq!(h.one(&pkt(|b| dxl::encode_action(b, 1))).error, INSTRUCTION);
    let backup = pkt(|b| dxl::encode_control_table_backup(b, 1, dxl::BackupOperation::Store));
    assert_eq!(h.one(&backup).error, INSTRUCTION);
    // A corrupt CRC on an instruction to ID 1: CRC Error.
    let mut crc_bad = pkt(|b| dxl::encode_ping(b, 1));
    *crc_bad.last_mut().unwrap() ^= 1;
    assert_eq!(h.one(&crc_bad).error, 3);
}

#[test]
fn reg_write_waits_for_action() {
    let mut h = Host::new();
    assert_eq!(h.write_err(2, 64, &[1]), 0);
    // Reference Reg Write vector (goal velocity 200 at ID 1) — here to ID 2 goal position.
    let reg = pkt(|b| dxl::encode_reg_write(b, 2, 116, &3000u32.to_le_bytes()));
    assert_eq!(h.one(&reg).error, 0);
    assert_eq!(h.read_u8(2, 69), 1);
    assert_ne!(h.read_u32(2, 116), 3000);
    // Broadcast Action: executed, no reply.
    assert!(h.request(&pkt(|b| dxl::encode_action(b, 0xFE))).is_empty());
    assert_eq!(h.read_u32(2, 116), 3000);
    assert_eq!(h.read_u8(2, 69), 0);
    // An invalid Reg Write is refused at once.
    let bad = pkt(|b| dxl::encode_reg_write(b, 2, 116, &5000u32.to_le_bytes()));
    assert_eq!(h.one(&bad).error, RANGE);
}

#[test]
fn status_return_level_zero_one_two() {
    let mut h = Host::new();
    let ping = pkt(|b| dxl::encode_ping(b, 4));
    // Level 2 (default): writes answered.
    assert_eq!(h.write(4, 65, &[1]).len(), 1);
    // Level 1: the write that sets it still answers (level read before it runs), then no more.
    assert_eq!(h.write(4, 68, &[1]).len(), 1);
    assert!(h.write(4, 65, &[0]).is_empty());
    assert!(h.write(4, 116, &[0, 0]).is_empty()); // even a failing write is silent
    assert_eq!(h.read(4, 65, 1)[0].params, [0]); // but it executed
    assert_eq!(h.request(&ping).len(), 1);
    // Level 0: only Ping.
    assert!(h.write(4, 68, &[0]).is_empty());
    assert!(h.read(4, 65, 1).is_empty());
    let sync = pkt(|b| dxl::encode_sync_read(b, 132, 4, &[4]));
    assert!(h.request(&sync).is_empty());
    assert_eq!(h.request(&ping).len(), 1);
    // Broadcast writes are never answered, at any level.
    let all = pkt(|b| dxl::encode_write(b, 0xFE, 65, &[1]));
    assert!(h.request(&all).is_empty());
    assert_eq!(h.read(0, 65, 1)[0].params, [1]);
}

#[test]
fn sync_read_replies_chain_with_return_delays() {
    let mut h = Host::new();
    // Return delays 0, 100 µs, 500 µs for IDs 0, 1, 2.
    assert_eq!(h.write_err(0, 9, &[0]), 0);
    assert_eq!(h.write_err(1, 9, &[50]), 0);
    let t0 = h.now();
    let sync = pkt(|b| dxl::encode_sync_read(b, 124, 23, &[0, 1, 2, 20]));
    let r = h.request(&sync);
    assert_eq!(r.iter().map(|r| r.id).collect::<Vec<_>>(), [0, 1, 2, 20]);
    let end = t0.0 + wire_ns(sync.len() as u64);
    let reply_len = r[0].raw.len() as u64;
    assert!(r[..3].iter().all(|r| r.params.len() == 23));
    assert_eq!(r[0].first.0, end + wire_ns(1));
    assert_eq!(r[0].last.0, end + wire_ns(reply_len));
    let r1_start = r[0].last.0 + 100 * US;
    assert_eq!(r[1].first.0, r1_start + wire_ns(1));
    let r2_start = r[1].last.0 + 500 * US;
    assert_eq!(r[2].first.0, r2_start + wire_ns(1));
    // The board (return delay 0) reads 128×23 here: its bytes are the first 23 of its state block.
    assert_eq!(r[3].first.0, r[2].last.0 + wire_ns(1));
}

#[test]
fn sync_read_with_a_missing_device_waits_the_turn_timeout() {
    let mut h = Host::new();
    let t0 = h.now();
    // ID 40 does not exist; ID 0 after it answers 3 ms after the instruction, then its delay.
    let sync = pkt(|b| dxl::encode_sync_read(b, 132, 4, &[40, 0]));
    let r = h.request(&sync);
    assert_eq!(r.len(), 1);
    let end = t0.0 + wire_ns(sync.len() as u64);
    assert_eq!(r[0].first.0, end + 3_000 * US + 500 * US + wire_ns(1));
}

#[test]
fn bulk_read_reference_layout_and_values() {
    let mut h = Host::new();
    let bulk = pkt(|b| {
        dxl::encode_bulk_read(
            b,
            &[
                dxl::BulkReadEntry {
                    id: 1,
                    address: 144,
                    length: 2,
                },
                dxl::BulkReadEntry {
                    id: 2,
                    address: 146,
                    length: 1,
                },
            ],
        )
    });
    assert_eq!(
        bulk,
        [
            0xFF, 0xFF, 0xFD, 0x00, 0xFE, 0x0D, 0x00, 0x92, 0x01, 0x90, 0x00, 0x02, 0x00, 0x02,
            0x92, 0x00, 0x01, 0x00, 0x1A, 0x05
        ]
    );
    let r = h.request(&bulk);
    assert_eq!(r.len(), 2);
    assert_eq!(r[0].params, 120u16.to_le_bytes()); // 12.0 V
    assert_eq!(r[1].params, [25]); // ambient °C
    assert_eq!(r[1].first.0, r[0].last.0 + 500 * US + wire_ns(1));
}

#[test]
fn broadcast_ping_answers_in_id_order_back_to_back() {
    let mut h = Host::new();
    let t0 = h.now();
    let ping = [0xFF, 0xFF, 0xFD, 0x00, 0xFE, 0x03, 0x00, 0x01, 0x31, 0x42];
    let r = h.request(&ping);
    let ids: Vec<u8> = r.iter().map(|r| r.id).collect();
    assert_eq!(ids, [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 20]);
    let mut ready = t0.0 + wire_ns(10);
    for reply in &r {
        let delay = if reply.id == 20 { 0 } else { 500 * US };
        assert_eq!(reply.first.0, ready + delay + wire_ns(1), "ID {}", reply.id);
        ready = reply.last.0;
    }
}

#[test]
fn goals_move_the_plant_and_present_values_follow() {
    let mut h = Host::new();
    assert_eq!(h.read_u32(5, 132), 2048); // 0 rad is the centre tick
    assert_eq!(h.write_err(5, 112, &100u32.to_le_bytes()), 0); // profile velocity 22.9 rpm
    assert_eq!(h.write_err(5, 64, &[1]), 0);
    let goal = pkt(|b| dxl::encode_write(b, 5, 116, &3072u32.to_le_bytes())); // +90°
    let t0 = h.now();
    h.send(&goal);
    h.robot.advance_by(Duration::from_millis(200));
    let pos = h.robot.with_plant(|p| p.joint_state(5).position_rad);
    let speed = dyret_firmware_protocol::control_table::units::velocity_raw_to_rad_per_s(100);
    let moving_s = h.now().since(t0).as_secs_f64() - wire_ns(goal.len() as u64) as f64 * 1e-9;
    // The plant moves in whole 1 ms steps.
    assert!((pos - speed * moving_s).abs() < speed * 1e-3, "{pos}");
    h.port.clear_input(); // the write's status
    let v = h.read_u32(5, 128) as i32;
    assert_eq!(v, 100, "moving at the profile velocity");
    assert_eq!(h.read_u8(5, 122), 1);
    h.robot.advance_by(Duration::from_secs(2));
    assert_eq!(h.read_u32(5, 132), 3072);
    assert_eq!(h.read_u8(5, 122), 0);
    // Realtime tick is simulated milliseconds.
    let before_ms = h.now().0 / 1_000_000;
    let tick = u64::from(u16::from_le_bytes(h.read_ok(5, 120, 2).try_into().unwrap()));
    // Sampled when the Read arrived (the helper then waits 10 ms for silence).
    assert!(
        tick == before_ms || tick == before_ms + 1,
        "{tick} vs {before_ms}"
    );
}

#[test]
fn bus_watchdog_trips_holds_position_and_clears_on_zero() {
    let mut h = Host::new();
    assert_eq!(h.write_err(7, 64, &[1]), 0);
    assert_eq!(h.write_err(7, 98, &[5]), 0); // 100 ms
    assert_eq!(h.write_err(7, 116, &2500u32.to_le_bytes()), 0);
    // Traffic to other IDs does not feed servo 7's watchdog.
    for _ in 0..12 {
        h.read(3, 132, 4);
        h.robot.advance_by(Duration::from_millis(10));
    }
    assert_eq!(h.read_u8(7, 98), 255);
    let held = h.read_u32(7, 116);
    assert!(held < 2500, "goal := present at the trip, {held}");
    assert_eq!(h.read_u8(7, 64), 1, "torque stays on");
    // Goals are refused while tripped; other writes are not.
    assert_eq!(h.write_err(7, 116, &2400u32.to_le_bytes()), RANGE);
    assert_eq!(h.write_err(7, 98, &[3]), RANGE);
    assert_eq!(h.write_err(7, 65, &[1]), 0);
    assert_eq!(h.write_err(7, 98, &[0]), 0);
    assert_eq!(h.write_err(7, 116, &2400u32.to_le_bytes()), 0);
    h.robot.advance_by(Duration::from_secs(1));
    assert_eq!(h.read_u8(7, 98), 0, "off now: no trip");
}

#[test]
fn overheating_shuts_down_until_reboot() {
    let mut h = Host::new();
    assert_eq!(h.write_err(8, 64, &[1]), 0);
    h.robot
        .inject(Fault::Overheat {
            joint: 8,
            temperature_c: 85.0,
        })
        .unwrap();
    h.robot.advance_by(Duration::from_millis(5));
    let r = h.read(8, 146, 1);
    assert_eq!(r[0].error, 0x80, "alert bit, no error number");
    assert_eq!(r[0].params, [85]);
    assert_eq!(h.read_ok(8, 70, 1), [hw::OVERHEATING]);
    assert_eq!(h.read_ok(8, 64, 1), [0], "torque off");
    // Torque cannot come back; every status carries the alert.
    assert_eq!(h.write_err(8, 64, &[1]), 0x80);
    assert_eq!(h.read_ok(8, 64, 1), [0]);
    assert_eq!(h.one(&pkt(|b| dxl::encode_ping(b, 8))).error, 0x80);
    // Cooling alone does not clear it; Reboot does (reference Reboot vector shape).
    h.robot
        .inject(Fault::Overheat {
            joint: 8,
            temperature_c: 40.0,
        })
        .unwrap();
    h.robot.advance_by(Duration::from_millis(5));
    assert_eq!(h.read_ok(8, 70, 1), [hw::OVERHEATING]);
    assert_eq!(h.one(&pkt(|b| dxl::encode_reboot(b, 8))).error, 0x80);
    h.robot.advance_by(Duration::from_millis(5));
    assert_eq!(h.read(8, 70, 1)[0].error, 0);
    assert_eq!(h.write_err(8, 64, &[1]), 0);
    assert_eq!(h.read_ok(8, 64, 1), [1]);
}

#[test]
fn overheating_not_selected_by_shutdown_is_ignored() {
    let mut h = Host::new();
    assert_eq!(h.write_err(9, 63, &[0]), 0); // Shutdown: nothing
    h.robot
        .inject(Fault::Overheat {
            joint: 9,
            temperature_c: 95.0,
        })
        .unwrap();
    h.robot.advance_by(Duration::from_millis(5));
    assert_eq!(h.read(9, 70, 1)[0].error, 0);
}

#[test]
fn factory_reset_options_and_reboot() {
    let mut h = Host::new();
    assert_eq!(h.write_err(10, 9, &[7]), 0);
    // Reference vector shape: option 0x02 keeps ID and baud.
    let fr = pkt(|b| dxl::encode_factory_reset(b, 10, FactoryResetOption::ExceptIdAndBaud));
    assert_eq!(h.one(&fr).error, 0);
    assert_eq!(h.read_u8(10, 9), 250);
    assert_eq!(h.read_u8(10, 8), 3);
    // 0x01 keeps the ID only: the baud code goes back to 1 (57600) and the servo falls silent.
    let fr = pkt(|b| dxl::encode_factory_reset(b, 10, FactoryResetOption::ExceptId));
    assert_eq!(h.one(&fr).error, 0);
    assert!(h.request(&pkt(|b| dxl::encode_ping(b, 10))).is_empty());
    // 0xFF resets the ID too (1 at 57600): servo 11 keeps its own.
    let fr = pkt(|b| dxl::encode_factory_reset(b, 11, FactoryResetOption::All));
    assert_eq!(h.one(&fr).error, 0);
    assert!(h.request(&pkt(|b| dxl::encode_ping(b, 11))).is_empty());
    // Unknown option.
    let mut bad = pkt(|b| dxl::encode_factory_reset(b, 3, FactoryResetOption::All));
    bad[8] = 0x05;
    let n = bad.len();
    let crc = dxl::crc::crc16(&bad[..n - 2]).to_le_bytes();
    bad[n - 2..].copy_from_slice(&crc);
    assert_eq!(h.one(&bad).error, RANGE);
    // Reboot restores RAM but keeps EEPROM.
    assert_eq!(h.write_err(3, 31, &[60]), 0);
    assert_eq!(h.write_err(3, 65, &[1]), 0);
    assert_eq!(h.one(&pkt(|b| dxl::encode_reboot(b, 3))).error, 0);
    assert_eq!(h.read_u8(3, 65), 0);
    assert_eq!(h.read_u8(3, 31), 60);
    // Clear of the multi-turn count (reference vector) is accepted.
    let clear = [
        0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x08, 0x00, 0x10, 0x01, 0x44, 0x58, 0x4C, 0x22, 0xB1, 0xDC,
    ];
    assert_eq!(h.one(&clear).error, 0);
}

#[test]
fn sync_write_reaches_each_servo_and_id_change_takes_effect() {
    let mut h = Host::new();
    let entries: Vec<(u8, Vec<u8>)> = (0..12u8).map(|id| (id, vec![1])).collect();
    let refs: Vec<(u8, &[u8])> = entries.iter().map(|(i, d)| (*i, d.as_slice())).collect();
    let sw = pkt(|b| dxl::encode_sync_write(b, 64, 1, &refs));
    assert!(h.request(&sw).is_empty());
    for id in 0..12 {
        assert_eq!(h.read_u8(id, 64), 1);
    }
    let bw = pkt(|b| {
        dxl::encode_bulk_write(
            b,
            &[dxl::BulkWriteEntry {
                id: 0,
                address: 64,
                data: &[0],
            }],
        )
    });
    assert!(h.request(&bw).is_empty());
    assert_eq!(h.write_err(0, 7, &[33]), 0, "reply from the old ID");
    assert_eq!(h.one(&pkt(|b| dxl::encode_ping(b, 33))).id, 33);
}

#[test]
fn fast_sync_read_is_ignored_unless_supported() {
    use dyret_sim::devices::{EmulatedServo, ServoModel};
    let mut h = Host::new();
    let fast = pkt(|b| dxl::encode_fast_sync_read(b, 132, 4, &[0, 1]));
    assert!(h.request(&fast).is_empty());
    // Byte level (no USB adapter): the reply's first byte at its arrival on the line.
    let robot = dyret_sim::SimRobot::new(
        dyret_sim::plant::SimplePlant::new(),
        dyret_sim::SimConfig::byte_level(),
    );
    for id in [3u8, 7, 4] {
        let s = EmulatedServo::new(ServoModel::Mx64, id, usize::from(id))
            .with_baud_code(3)
            .with_return_delay_raw(0)
            .with_fast_read_supported(true);
        robot.add_device(Box::new(s));
    }
    let mut h = Host::with(robot);
    let fast = pkt(|b| dxl::encode_fast_sync_read(b, 132, 4, &[3, 7, 4]));
    assert_eq!(
        fast,
        [
            0xFF, 0xFF, 0xFD, 0x00, 0xFE, 0x0A, 0x00, 0x8A, 0x84, 0x00, 0x04, 0x00, 0x03, 0x07,
            0x04, 0x20, 0xF2
        ]
    );
    let t0 = h.now();
    let bytes = h.collect_after(&fast);
    let r = decode(&bytes);
    assert_eq!(r.len(), 1);
    assert_eq!(r[0].id, 0xFE);
    assert_eq!(r[0].raw.len(), 8 + 3 * 8 + 2 - 2);
    assert_eq!(r[0].first.0, t0.0 + wire_ns(fast.len() as u64 + 1));
}

trait CollectAfter {
    fn collect_after(&mut self, instruction: &[u8]) -> Vec<(SimTime, u8)>;
}
impl CollectAfter for Host {
    fn collect_after(&mut self, instruction: &[u8]) -> Vec<(SimTime, u8)> {
        self.send(instruction);
        self.collect(Duration::from_millis(10))
    }
}

#[test]
fn overload_latches_after_a_second_at_the_current_limit() {
    let mut h = Host::new();
    // Current Limit 0.148 A: the plant's holding current saturates it at once.
    assert_eq!(h.write_err(1, 38, &44u16.to_le_bytes()), 0);
    assert_eq!(h.write_err(1, 64, &[1]), 0);
    h.robot.advance_by(Duration::from_millis(900));
    assert_eq!(h.read(1, 70, 1)[0].params, [0]);
    h.robot.advance_by(Duration::from_millis(200));
    let r = h.read(1, 70, 1);
    assert_eq!((r[0].error, r[0].params[0]), (0x80, hw::OVERLOAD));
    assert_eq!(h.read_u8(1, 64), 0);
}

#[test]
fn hardware_alert_fault_sets_bits_and_clears_with_reboot() {
    let mut h = Host::new();
    assert_eq!(h.write_err(6, 64, &[1]), 0);
    h.robot
        .inject(Fault::HardwareAlert {
            id: 6,
            bits: hw::ELECTRICAL_SHOCK,
        })
        .unwrap();
    let r = h.read(6, 70, 1);
    assert_eq!((r[0].error, r[0].params[0]), (0x80, hw::ELECTRICAL_SHOCK));
    assert_eq!(
        h.read_u8(6, 64),
        0,
        "electrical shock is in the default Shutdown (52)"
    );
    // An error number and the alert together.
    assert_eq!(h.write_err(6, 116, &[0]), 0x80 | LENGTH);
    h.one(&pkt(|b| dxl::encode_reboot(b, 6)));
    assert_eq!(h.read(6, 70, 1)[0].error, 0);
    assert_eq!(mx::HARDWARE_ERROR_STATUS.address, 70);
}

#[test]
fn input_voltage_outside_the_limits_shuts_down_when_selected() {
    use dyret_sim::plant::SimplePlant;
    let mut h = Host::new();
    // Default Shutdown (52) does not select input voltage: no alert.
    h.robot
        .with_plant_as::<SimplePlant, _>(|p| p.supply_voltage_v = 17.0)
        .unwrap();
    h.robot.advance_by(Duration::from_millis(3));
    assert_eq!(h.read(2, 144, 2)[0].params, 170u16.to_le_bytes());
    assert_eq!(h.read(2, 70, 1)[0].error, 0);
    // Selected on servo 2 (torque off, so EEPROM is writable): latched with the alert.
    assert_eq!(h.write_err(2, 63, &[52 | hw::INPUT_VOLTAGE]), 0);
    h.robot.advance_by(Duration::from_millis(3));
    let r = h.read(2, 70, 1);
    assert_eq!((r[0].error, r[0].params[0]), (0x80, hw::INPUT_VOLTAGE));
    assert_eq!(h.write_err(2, 64, &[1]), 0x80);
    assert_eq!(h.read_u8(2, 64), 0, "no torque while shut down");
    // Back in range: still latched until Reboot.
    h.robot
        .with_plant_as::<SimplePlant, _>(|p| p.supply_voltage_v = 12.0)
        .unwrap();
    h.robot.advance_by(Duration::from_millis(3));
    assert_eq!(h.read(2, 70, 1)[0].error, 0x80);
    h.one(&pkt(|b| dxl::encode_reboot(b, 2)));
    assert_eq!(h.read(2, 70, 1)[0].error, 0);
    // A Clear with the wrong key is refused.
    let mut clear = pkt(|b| dxl::encode_clear_multi_turn(b, 2));
    clear[9] ^= 1;
    let n = clear.len();
    let crc = dxl::crc::crc16(&clear[..n - 2]).to_le_bytes();
    clear[n - 2..].copy_from_slice(&crc);
    assert_eq!(h.one(&clear).error, RANGE);
}
