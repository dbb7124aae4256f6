//! The emulated actuator board against its spec (firmware-protocol/README.md), byte by byte.

mod common;

use std::time::Duration;

use common::*;
use dyret_firmware_protocol::control_table::actuator_board::{
    BoardState, ChannelState, HardwareError, STATE_BLOCK_ADDRESS, STATE_BLOCK_LEN,
};
use dyret_firmware_protocol::dynamixel as dxl;
use dyret_sim::devices::EmulatedActuatorBoard;
use dyret_sim::Fault;

const B: u8 = 20;

fn state(h: &mut Host) -> (u8, BoardState) {
    let r = h.read(B, STATE_BLOCK_ADDRESS, STATE_BLOCK_LEN);
    assert_eq!(r.len(), 1, "{r:?}");
    (r[0].error, BoardState::decode(&r[0].params).unwrap())
}

/// Enables channels `mask` and homes them.
fn home(h: &mut Host, mask: u8) {
    for ch in 0..8u16 {
        if mask & (1 << ch) != 0 {
            assert_eq!(h.write_err(B, 64 + ch, &[1]), 0);
        }
    }
    assert_eq!(h.write_err(B, 75, &[mask]), 0);
    h.robot.advance_by(Duration::from_millis(20));
    let (_, s) = state(h);
    assert_eq!(s.homed & mask, mask);
}

#[test]
fn spec_examples_byte_for_byte() {
    let mut h = Host::new();
    // EEPROM write while a channel is enabled → Access Error.
    assert_eq!(h.write_err(B, 64, &[1]), 0);
    let r = h.one(&[
        0xFF, 0xFF, 0xFD, 0x00, 0x14, 0x07, 0x00, 0x03, 0x10, 0x00, 0x00, 0x00, 0x24, 0xCD,
    ]);
    assert_eq!(
        r.raw,
        [0xFF, 0xFF, 0xFD, 0x00, 0x14, 0x04, 0x00, 0x55, 0x07, 0xAB, 0x0A]
    );
    // Home all channels (every channel must be enabled first).
    for ch in 1..8u16 {
        assert_eq!(h.write_err(B, 64 + ch, &[1]), 0);
    }
    let r = h.one(&[
        0xFF, 0xFF, 0xFD, 0x00, 0x14, 0x06, 0x00, 0x03, 0x4B, 0x00, 0xFF, 0x10, 0xF0,
    ]);
    assert_eq!(
        r.raw,
        [0xFF, 0xFF, 0xFD, 0x00, 0x14, 0x04, 0x00, 0x55, 0x00, 0xBA, 0x8A]
    );
    h.robot.advance_by(Duration::from_millis(20));
    // FL femur goal 25.00 mm.
    let r = h.one(&[
        0xFF, 0xFF, 0xFD, 0x00, 0x14, 0x07, 0x00, 0x03, 0x50, 0x00, 0xC4, 0x09, 0x03, 0xD5,
    ]);
    assert_eq!(
        r.raw,
        [0xFF, 0xFF, 0xFD, 0x00, 0x14, 0x04, 0x00, 0x55, 0x00, 0xBA, 0x8A]
    );
    // Read the state block: 47 data bytes.
    let r = h.one(&[
        0xFF, 0xFF, 0xFD, 0x00, 0x14, 0x07, 0x00, 0x02, 0x80, 0x00, 0x2F, 0x00, 0x65, 0xEF,
    ]);
    assert_eq!(r.params.len(), 47);
    let s = BoardState::decode(&r.params).unwrap();
    assert_eq!(s.homed, 0xFF);
    assert_eq!(s.state[0], Some(ChannelState::Moving));
    assert_eq!(s.present_pwm[0], 1000, "full PWM beyond 2 mm of error");
    assert_eq!(s.input_voltage, 120);
}

#[test]
fn homing_sets_zero_and_homed_bits() {
    let mut h = Host::new();
    // Not enabled → Result Fail, nothing starts.
    assert_eq!(h.write_err(B, 75, &[0b11]), 1);
    assert_eq!(h.read_u8(B, 75), 0);
    assert_eq!(h.write_err(B, 64, &[1, 1]), 0);
    // At the limit switch already: homing ends within a plant step.
    assert_eq!(h.write_err(B, 75, &[0b11]), 0);
    let (err, s) = state(&mut h);
    assert_eq!((err, s.homed, s.present_length[0]), (0, 0b11, 0));
    // Out to 3 mm, then home again: it retracts at the actuator's speed.
    assert_eq!(h.write_err(B, 80, &300i16.to_le_bytes()), 0);
    h.robot.advance_by(Duration::from_secs(4));
    assert_eq!(h.write_err(B, 75, &[0b01]), 0);
    h.robot.advance_by(Duration::from_secs(1));
    assert_eq!(h.read_u8(B, 75), 0b01, "still homing");
    let (_, s) = state(&mut h);
    assert_eq!(s.state[0], Some(ChannelState::Homing));
    assert_eq!(s.present_pwm[0], -500, "Homing PWM, retracting");
    h.robot.advance_by(Duration::from_secs(3));
    assert_eq!(h.read_u8(B, 75), 0);
    let (err, s) = state(&mut h);
    assert_eq!(err, 0);
    assert_eq!(s.homed, 0b11);
    assert_eq!(s.present_length[0], 0);
    assert_eq!(s.state[0], Some(ChannelState::Idle));
}

#[test]
fn goal_rules_and_position_control() {
    let mut h = Host::new();
    assert_eq!(h.write_err(B, 64, &[1]), 0);
    // Not homed → Result Fail.
    assert_eq!(h.write_err(B, 80, &1000i16.to_le_bytes()), 1);
    home(&mut h, 0b1);
    // Outside the femur's Max Length Limit (50.00 mm) → Data Limit Error.
    assert_eq!(h.write_err(B, 80, &5001i16.to_le_bytes()), 6);
    // Outside the item range → Data Range Error; half an item → Data Length Error.
    assert_eq!(h.write_err(B, 80, &9501i16.to_le_bytes()), 4);
    assert_eq!(h.write_err(B, 80, &[10]), 5);
    // 3.00 mm at 1 mm/s.
    assert_eq!(h.write_err(B, 80, &300i16.to_le_bytes()), 0);
    h.robot.advance_by(Duration::from_millis(1500));
    let (_, s) = state(&mut h);
    assert_eq!(s.state[0], Some(ChannelState::Moving));
    let len = s.present_length[0];
    assert!((150..=152).contains(&len), "{len}");
    // 1.5 mm from the goal: PWM proportional, 2 mm error = full.
    let pwm = s.present_pwm[0];
    assert!((740..=760).contains(&pwm), "{pwm}");
    h.robot.advance_by(Duration::from_secs(3));
    let (_, s) = state(&mut h);
    assert_eq!(s.state[0], Some(ChannelState::Idle));
    assert!(
        (300 - s.present_length[0]).abs() <= 25,
        "{}",
        s.present_length[0]
    );
    assert_eq!(s.present_pwm[0], 0);
    // Disable: coast, idle.
    assert_eq!(h.write_err(B, 64, &[0]), 0);
    // Min above Max in one write → Data Limit; both together are checked as written.
    assert_eq!(h.write_err(B, 16, &6000i16.to_le_bytes()), 6);
    let mut both = Vec::new();
    both.extend_from_slice(&100i16.to_le_bytes());
    assert_eq!(h.write_err(B, 16, &both), 0);
}

#[test]
fn stuck_rule_fires_after_stuck_time_and_clears_on_next_command() {
    let mut h = Host::new();
    home(&mut h, 0b10);
    h.robot
        .inject(Fault::JamActuator {
            channel: 1,
            jammed: true,
        })
        .unwrap();
    assert_eq!(h.write_err(B, 82, &1000i16.to_le_bytes()), 0);
    h.robot.advance_by(Duration::from_millis(1900));
    let (err, s) = state(&mut h);
    assert_eq!((err, s.state[1]), (0, Some(ChannelState::Moving)));
    h.robot.advance_by(Duration::from_millis(200));
    let (err, s) = state(&mut h);
    assert_eq!(err, 0x80, "alert bit while a channel is stuck");
    assert_eq!(s.state[1], Some(ChannelState::Stuck));
    assert_eq!(s.hardware_error, HardwareError::STUCK);
    assert_eq!(s.present_pwm[1], 0);
    // Freed, and commanded again: the stuck state and bit 1 clear, and it moves.
    h.robot
        .inject(Fault::JamActuator {
            channel: 1,
            jammed: false,
        })
        .unwrap();
    // The status reflects the state after the command: nothing stuck, no alert.
    assert_eq!(h.write_err(B, 82, &1000i16.to_le_bytes()), 0);
    h.robot.advance_by(Duration::from_millis(500));
    let (err, s) = state(&mut h);
    assert_eq!((err, s.state[1]), (0, Some(ChannelState::Moving)));
    assert!(s.present_length[1] > 30);
}

#[test]
fn homing_without_a_switch_is_a_channel_error_until_reboot() {
    let mut h = Host::new();
    h.robot
        .inject(Fault::JamActuator {
            channel: 3,
            jammed: true,
        })
        .unwrap();
    assert_eq!(h.write_err(B, 67, &[1]), 0);
    assert_eq!(h.write_err(B, 75, &[0b1000]), 0);
    h.robot.advance_by(Duration::from_secs(59));
    assert_eq!(h.read_u8(B, 75), 0b1000);
    h.robot.advance_by(Duration::from_secs(2));
    let (err, s) = state(&mut h);
    assert_eq!(err, 0x80);
    assert_eq!(s.state[3], Some(ChannelState::Error));
    assert_eq!(s.hardware_error, HardwareError::LIMIT_SWITCH);
    // Error channels refuse commands.
    assert_eq!(h.write_err(B, 67, &[0]), 0x80 | 1);
    assert_eq!(h.write_err(B, 75, &[0b1000]), 0x80 | 1);
    assert_eq!(h.one(&pkt(|b| dxl::encode_reboot(b, B))).error, 0x80);
    let (err, s) = state(&mut h);
    assert_eq!((err, s.state[3], s.homed), (0, Some(ChannelState::Idle), 0));
}

#[test]
fn reads_writes_and_unsupported_instructions() {
    let mut h = Host::new();
    assert_eq!(h.read(B, 170, 6)[0].error, 7, "past 174");
    assert_eq!(h.read(B, 0, 0)[0].error, 7, "length 0");
    assert_eq!(h.read_ok(B, 96, 4), [0, 0, 0, 0], "reserved reads 0");
    assert_eq!(h.write_err(B, 77, &[0]), 7, "reserved");
    assert_eq!(h.write_err(B, 130, &[0, 0]), 7, "read-only");
    assert_eq!(h.write_err(B, 64, &[2]), 4);
    assert_eq!(h.write_err(B, 8, &[9]), 4);
    assert_eq!(h.one(&pkt(|b| dxl::encode_clear_multi_turn(b, B))).error, 2);
    assert_eq!(h.one(&pkt(|b| dxl::encode_action(b, B))).error, 2);
    let reg = pkt(|b| dxl::encode_reg_write(b, B, 72, &[1]));
    assert_eq!(h.one(&reg).error, 0);
    assert_eq!(h.read_u8(B, 74), 1);
    assert_eq!(h.one(&pkt(|b| dxl::encode_action(b, B))).error, 0);
    assert_eq!((h.read_u8(B, 72), h.read_u8(B, 74)), (1, 0));
    // Fast reads listing the board are ignored as broadcasts.
    let fast = pkt(|b| dxl::encode_fast_sync_read(b, 128, 47, &[B]));
    assert!(h.request(&fast).is_empty());
    // Factory reset 0x02 keeps ID and baud.
    assert_eq!(h.write_err(B, 9, &[10]), 0);
    let fr = pkt(|b| dxl::encode_factory_reset(b, B, dxl::FactoryResetOption::ExceptIdAndBaud));
    assert_eq!(h.one(&fr).error, 0);
    assert_eq!(h.read_u8(B, 9), 0);
}

#[test]
fn bus_watchdog_holds_every_channel() {
    let mut h = Host::new();
    home(&mut h, 0b1);
    assert_eq!(h.write_err(B, 76, &[5]), 0); // 100 ms
    assert_eq!(h.write_err(B, 80, &2000i16.to_le_bytes()), 0);
    h.robot.advance_by(Duration::from_millis(150));
    let (_, s) = state(&mut h);
    let goal = i16::from_le_bytes(h.read_ok(B, 80, 2).try_into().unwrap());
    assert!(
        goal < 2000 && (goal - s.present_length[0]).abs() <= 30,
        "{goal}"
    );
    assert_eq!(h.read_u8(B, 64), 1, "still enabled");
    assert_eq!(
        h.write_err(B, 80, &500i16.to_le_bytes()),
        0,
        "goals work again"
    );
}

#[test]
fn overheating_and_channel_faults_raise_the_alert() {
    let mut h = Host::new();
    home(&mut h, 0b1);
    h.robot
        .with_device::<EmulatedActuatorBoard, _>(B, |b| b.set_temperature_c(85.0))
        .unwrap();
    h.robot.advance_by(Duration::from_millis(2));
    let (err, s) = state(&mut h);
    assert_eq!((err, s.hardware_error), (0x80, HardwareError::OVERHEATING));
    h.robot
        .with_device::<EmulatedActuatorBoard, _>(B, |b| b.set_temperature_c(75.0))
        .unwrap();
    h.robot.advance_by(Duration::from_millis(2));
    assert_eq!(
        state(&mut h).1.hardware_error,
        HardwareError::OVERHEATING,
        "hysteresis"
    );
    h.robot
        .with_device::<EmulatedActuatorBoard, _>(B, |b| {
            b.set_temperature_c(60.0);
            b.fault_channel(0, HardwareError::MOTOR_DRIVER);
        })
        .unwrap();
    h.robot.advance_by(Duration::from_millis(2));
    let (err, s) = state(&mut h);
    assert_eq!((err, s.hardware_error), (0x80, HardwareError::MOTOR_DRIVER));
    assert_eq!(s.state[0], Some(ChannelState::Error));
}
