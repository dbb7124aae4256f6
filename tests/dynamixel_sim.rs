//! Every Dynamixel bus call and the actuator-board client against the emulated devices of
//! `dyret-sim`, through the mock bus in simulated time, including every injectable bus fault: the
//! driver returns the right typed error and the next call works.

use std::time::Duration;

use dyret::actuators::{ActuatorBoard, ActuatorError, ChannelSet};
use dyret::dynamixel::{
    BulkReadEntry, BulkWriteEntry, BusConfig, BusError, CorruptReason, DeviceModel, DynamixelBus,
    FactoryResetConfirmation, FactoryResetOption, RetryPolicy, BROADCAST_ID,
};
use dyret::transport::mock::{Fault, SimConfig, SimRobot};
use dyret::transport::Transport;
use dyret_firmware_protocol::control_table::actuator_board::{Channel, ChannelState};
use dyret_firmware_protocol::control_table::mx;
use dyret_firmware_protocol::dynamixel::{DropReason, ErrorNumber};
use dyret_sim::devices::{EmulatedServo, ServoModel};
use dyret_sim::plant::SimplePlant;
use dyret_sim::SimPort;

const SERVOS: [u8; 12] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11];
const BOARD: u8 = 20;

fn no_retries() -> BusConfig {
    BusConfig {
        retry: RetryPolicy {
            ping: 0,
            read: 0,
            write: 0,
            sync_read: 0,
        },
        ..BusConfig::default()
    }
}

fn robot() -> (SimRobot, DynamixelBus<SimPort>) {
    let robot = SimRobot::dyret();
    let bus = DynamixelBus::new(robot.servo_port(), no_retries());
    (robot, bus)
}

/// Waits `d` of simulated time (the control loop's clock).
fn wait(bus: &DynamixelBus<SimPort>, d: Duration) {
    bus.transport().advance_by(d);
}

#[test]
fn broadcast_ping_and_ping_find_the_robot() {
    let (_robot, mut bus) = robot();
    let found = bus.broadcast_ping().unwrap();
    let ids: Vec<u8> = found.iter().map(|(id, _)| *id).collect();
    assert_eq!(ids, [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 20]);
    for (id, info) in &found {
        let expected = match id {
            20 => DeviceModel::ActuatorBoard,
            0 | 3 | 6 | 9 => DeviceModel::Mx64,
            _ => DeviceModel::Mx106,
        };
        assert_eq!(info.model(), expected, "ID {id}");
        assert!(!info.alert);
    }
    let info = bus.ping(4).unwrap();
    assert_eq!(info.model(), DeviceModel::Mx106);
    assert!(matches!(bus.ping(13), Err(BusError::Timeout { id: 13 })));
    assert_eq!(bus.ping(20).unwrap().model(), DeviceModel::ActuatorBoard);
    assert_eq!(bus.learn_timing(7).unwrap(), DeviceModel::Mx106);
    assert_eq!(bus.return_delay(7), Some(Duration::from_micros(500)));
    assert_eq!(bus.status_return_level(7), 2);
}

#[test]
fn typed_reads_and_writes_drive_a_servo() {
    let (_robot, mut bus) = robot();
    bus.write_field(1, &mx::PROFILE_VELOCITY, 0).unwrap();
    bus.write_field(1, &mx::TORQUE_ENABLE, 1).unwrap();
    bus.write_field(1, &mx::GOAL_POSITION, 2048 + 300).unwrap();
    assert_eq!(bus.read_field(1, &mx::GOAL_POSITION).unwrap(), 2348);
    wait(&bus, Duration::from_millis(500));
    let pos = bus.read_field(1, &mx::PRESENT_POSITION).unwrap();
    assert!((pos - 2348).abs() <= 2, "present {pos}");
    assert_eq!(bus.read_field(1, &mx::MODEL_NUMBER_MX106).unwrap(), 321);
    assert_eq!(bus.read(1, 0, 2).unwrap(), 321u16.to_le_bytes());
    // Out of range: refused before sending; raw, the servo refuses it.
    assert!(matches!(
        bus.write_field(1, &mx::GOAL_POSITION, 5000),
        Err(BusError::OutOfRange { .. })
    ));
    let err = bus.write(1, 116, &5000i32.to_le_bytes()).unwrap_err();
    assert!(matches!(err, BusError::Status { id: 1, .. }), "{err}");
    // EEPROM with torque on: Access Error, and the next call works.
    let err = bus.write_field(1, &mx::RETURN_DELAY_TIME, 0).unwrap_err();
    assert!(
        matches!(
            err,
            BusError::Status {
                id: 1,
                error: ErrorNumber::AccessError,
                ..
            }
        ),
        "{err}"
    );
    assert_eq!(bus.read_field(1, &mx::TORQUE_ENABLE).unwrap(), 1);
}

#[test]
fn status_return_levels_are_honoured() {
    let (_robot, mut bus) = robot();
    bus.ping(2).unwrap();
    bus.set_status_return_level(2, 1).unwrap();
    let before = bus.stats();
    bus.write_field(2, &mx::LED, 1).unwrap();
    assert_eq!(bus.stats().timeouts, before.timeouts, "no wait at level 1");
    assert_eq!(bus.read_field(2, &mx::LED).unwrap(), 1);
    bus.set_status_return_level(2, 0).unwrap();
    assert!(matches!(
        bus.read_field(2, &mx::LED),
        Err(BusError::NoReplyAtLevel { id: 2, level: 0 })
    ));
    {
        let r = bus
            .sync_read(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &[1, 2, 3])
            .unwrap();
        assert!(r.get(1).unwrap().is_ok());
        assert!(matches!(
            r.get(2),
            Some(Err(BusError::NoReplyAtLevel { .. }))
        ));
        assert!(r.get(3).unwrap().is_ok());
    }
    assert!(bus.ping(2).is_ok());
    bus.set_status_return_level(2, 2).unwrap();
    assert_eq!(bus.read_field(2, &mx::STATUS_RETURN_LEVEL).unwrap(), 2);
    assert_eq!(bus.stats().timeouts, before.timeouts);
}

#[test]
fn broadcast_writes_update_each_known_devices_record_at_its_own_address() {
    let (_robot, mut bus) = robot();
    bus.broadcast_ping().unwrap();
    // MX Status Return Level (68) by broadcast: the servos go to level 1; for the board 68 is a
    // Channel Enable byte, so its level stays 2.
    bus.write(BROADCAST_ID, mx::STATUS_RETURN_LEVEL.address, &[1])
        .unwrap();
    assert_eq!(bus.status_return_level(0), 1);
    assert_eq!(bus.status_return_level(BOARD), 2);
    assert_eq!(bus.read(BOARD, 64, 8).unwrap(), [0, 0, 0, 0, 1, 0, 0, 0]);
    bus.write_field(0, &mx::LED, 1).unwrap();
    assert_eq!(bus.read_field(0, &mx::LED).unwrap(), 1);
    // A Sync Write of the level is recorded per servo; setting it by broadcast is refused.
    bus.sync_write(mx::STATUS_RETURN_LEVEL.address, 1, &[(0, &[2]), (1, &[2])])
        .unwrap();
    assert_eq!(
        (bus.status_return_level(0), bus.status_return_level(1)),
        (2, 2)
    );
    assert_eq!(bus.status_return_level(2), 1);
    bus.write_field(1, &mx::LED, 1).unwrap();
    assert!(matches!(
        bus.set_status_return_level(BROADCAST_ID, 2),
        Err(BusError::Request(_))
    ));
    assert_eq!(bus.stats().timeouts, 0);
}

#[test]
fn reg_write_action_reboot_clear_and_factory_reset() {
    let (_robot, mut bus) = robot();
    bus.reg_write(5, mx::LED.address, &[1]).unwrap();
    assert_eq!(bus.read_field(5, &mx::REGISTERED_INSTRUCTION).unwrap(), 1);
    assert_eq!(bus.read_field(5, &mx::LED).unwrap(), 0);
    bus.action(5).unwrap();
    assert_eq!(bus.read_field(5, &mx::LED).unwrap(), 1);
    // Broadcast Action: no reply awaited.
    bus.reg_write(6, mx::LED.address, &[1]).unwrap();
    bus.action(BROADCAST_ID).unwrap();
    assert_eq!(bus.read_field(6, &mx::LED).unwrap(), 1);
    // Action with nothing registered: Instruction Error.
    let err = bus.action(6).unwrap_err();
    assert!(
        matches!(
            err,
            BusError::Status {
                id: 6,
                error: ErrorNumber::InstructionError,
                ..
            }
        ),
        "{err}"
    );

    bus.reboot(5).unwrap();
    wait(&bus, Duration::from_millis(10));
    assert_eq!(
        bus.read_field(5, &mx::LED).unwrap(),
        0,
        "RAM back to defaults"
    );
    bus.clear(5, 0x01).unwrap();

    bus.write_field(5, &mx::MOVING_THRESHOLD, 20).unwrap();
    assert!(matches!(
        bus.factory_reset(
            5,
            FactoryResetOption::ExceptId,
            FactoryResetConfirmation::erase_settings_of(4)
        ),
        Err(BusError::ConfirmationMismatch {
            id: 5,
            confirmed: 4
        })
    ));
    assert!(matches!(
        bus.factory_reset(
            BROADCAST_ID,
            FactoryResetOption::All,
            FactoryResetConfirmation::erase_settings_of(BROADCAST_ID)
        ),
        Err(BusError::Request(_))
    ));
    bus.factory_reset(
        5,
        FactoryResetOption::ExceptIdAndBaud,
        FactoryResetConfirmation::erase_settings_of(5),
    )
    .unwrap();
    wait(&bus, Duration::from_millis(10));
    assert_eq!(bus.read_field(5, &mx::MOVING_THRESHOLD).unwrap(), 10);
}

#[test]
fn sync_and_bulk_reads_and_writes() {
    let (_robot, mut bus) = robot();
    bus.write(BROADCAST_ID, mx::TORQUE_ENABLE.address, &[1])
        .unwrap();
    let goals: Vec<(u8, i64)> = SERVOS
        .iter()
        .map(|&id| (id, 2048 + 10 * i64::from(id)))
        .collect();
    bus.sync_write_field(&mx::GOAL_POSITION, &goals).unwrap();
    wait(&bus, Duration::from_millis(300));
    {
        let r = bus
            .sync_read(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &SERVOS)
            .unwrap();
        assert!(r.all_ok(), "{:?}", r.errors().collect::<Vec<_>>());
        for &id in &SERVOS {
            let pos = r.field(id, &mx::PRESENT_POSITION).unwrap().unwrap();
            assert!(
                (pos - (2048 + 10 * i64::from(id))).abs() <= 2,
                "{id}: {pos}"
            );
            let volts = r.field(id, &mx::PRESENT_INPUT_VOLTAGE).unwrap().unwrap();
            assert_eq!(volts, 120);
        }
    }
    bus.sync_write(mx::LED.address, 1, &[(0, &[1]), (11, &[1])])
        .unwrap();
    assert_eq!(bus.read_field(11, &mx::LED).unwrap(), 1);
    bus.bulk_write(&[
        BulkWriteEntry {
            id: 0,
            address: mx::LED.address,
            data: &[0],
        },
        BulkWriteEntry {
            id: 4,
            address: mx::GOAL_POSITION.address,
            data: &2000i32.to_le_bytes(),
        },
    ])
    .unwrap();
    assert_eq!(bus.read_field(0, &mx::LED).unwrap(), 0);
    assert_eq!(bus.read_field(4, &mx::GOAL_POSITION).unwrap(), 2000);

    // One Bulk Read for the servos' state blocks and the board's.
    let mut entries: Vec<BulkReadEntry> = SERVOS
        .iter()
        .map(|&id| BulkReadEntry {
            id,
            address: mx::STATE_BLOCK_ADDRESS,
            length: mx::STATE_BLOCK_LEN,
        })
        .collect();
    entries.push(BulkReadEntry {
        id: BOARD,
        address: 128,
        length: 47,
    });
    let r = bus.bulk_read(&entries).unwrap();
    assert!(r.all_ok(), "{:?}", r.errors().collect::<Vec<_>>());
    let board = ActuatorBoard::decode_status(r.get(BOARD).unwrap().unwrap(), false).unwrap();
    assert!((board.input_voltage_v - 12.0).abs() < 0.2);
}

#[test]
fn a_silent_servo_in_a_sync_read_costs_only_its_own_data() {
    let (robot, mut bus) = robot();
    for silent in [4u8, 0, 11] {
        robot
            .inject(Fault::Silence {
                id: silent,
                silent: true,
            })
            .unwrap();
        {
            let r = bus
                .sync_read(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &SERVOS)
                .unwrap();
            for (id, outcome) in r.iter() {
                if id == silent {
                    assert!(matches!(outcome, Err(BusError::Timeout { id: s }) if *s == silent));
                } else {
                    assert!(outcome.is_ok(), "{id}: {outcome:?}");
                }
            }
        }
        robot
            .inject(Fault::Silence {
                id: silent,
                silent: false,
            })
            .unwrap();
        assert!(bus
            .sync_read(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &SERVOS)
            .unwrap()
            .all_ok());
    }
    // Several silent servos in a row: each makes the next wait the 3 ms turn timeout, beyond the
    // first deadline; the bus extends it while replies keep coming.
    for id in [0, 1, 2] {
        robot.inject(Fault::Silence { id, silent: true }).unwrap();
    }
    {
        let r = bus
            .sync_read(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &SERVOS)
            .unwrap();
        for (id, outcome) in r.iter() {
            if id <= 2 {
                assert!(matches!(outcome, Err(BusError::Timeout { .. })), "{id}");
            } else {
                assert!(outcome.is_ok(), "{id}: {outcome:?}");
            }
        }
    }
    // Without the extension the first deadline passes before the later servos get their turn.
    bus.config_mut().turn_timeout = Duration::ZERO;
    {
        let r = bus
            .sync_read(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &SERVOS)
            .unwrap();
        assert!(r.errors().count() > 3);
    }
    bus.config_mut().turn_timeout = BusConfig::default().turn_timeout;
    wait(&bus, Duration::from_millis(20));
    for id in [0, 1, 2] {
        robot.inject(Fault::Silence { id, silent: false }).unwrap();
    }
    // Silent on a single read: Timeout, and the next call works.
    robot
        .inject(Fault::Silence {
            id: 3,
            silent: true,
        })
        .unwrap();
    assert!(matches!(
        bus.read_field(3, &mx::LED),
        Err(BusError::Timeout { id: 3 })
    ));
    robot
        .inject(Fault::Silence {
            id: 3,
            silent: false,
        })
        .unwrap();
    assert!(bus.read_field(3, &mx::LED).is_ok());
}

#[test]
fn damaged_replies_are_corrupt_and_the_next_call_works() {
    let (robot, mut bus) = robot();
    robot.inject(Fault::GarbleCrc { id: 2 }).unwrap();
    let err = bus.read_field(2, &mx::PRESENT_POSITION).unwrap_err();
    assert!(
        matches!(
            err,
            BusError::Corrupt {
                id: 2,
                reason: CorruptReason::Dropped(DropReason::BadCrc)
            }
        ),
        "{err}"
    );
    assert!(bus.read_field(2, &mx::PRESENT_POSITION).is_ok());

    robot
        .inject(Fault::FlipReplyByte {
            id: 2,
            index: 9,
            xor: 0x10,
            replies: 1,
        })
        .unwrap();
    let err = bus.read_field(2, &mx::PRESENT_POSITION).unwrap_err();
    assert!(matches!(err, BusError::Corrupt { id: 2, .. }), "{err}");
    assert!(bus.read_field(2, &mx::PRESENT_POSITION).is_ok());

    for index in [0, 5, 9, 13] {
        robot
            .inject(Fault::DropReplyByte {
                id: 2,
                index,
                replies: 1,
            })
            .unwrap();
        let err = bus.read_field(2, &mx::PRESENT_POSITION).unwrap_err();
        assert!(
            matches!(err, BusError::Corrupt { id: 2, .. }),
            "drop {index}: {err}"
        );
        assert!(bus.read_field(2, &mx::PRESENT_POSITION).is_ok());
    }

    // In a Sync Read, only the damaged reply is lost.
    robot.inject(Fault::GarbleCrc { id: 6 }).unwrap();
    {
        let r = bus
            .sync_read(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &SERVOS)
            .unwrap();
        assert!(matches!(
            r.get(6),
            Some(Err(BusError::Corrupt { id: 6, .. }))
        ));
        assert_eq!(r.errors().count(), 1);
    }
    robot
        .inject(Fault::DropReplyByte {
            id: 7,
            index: 20,
            replies: 1,
        })
        .unwrap();
    {
        let r = bus
            .sync_read(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &SERVOS)
            .unwrap();
        assert!(
            matches!(r.get(7), Some(Err(BusError::Corrupt { id: 7, .. }))),
            "{:?}",
            r.get(7)
        );
        assert_eq!(r.errors().count(), 1);
    }
    assert!(bus
        .sync_read(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &SERVOS)
        .unwrap()
        .all_ok());

    // With retries, a one-off damaged reply is invisible to the caller (but counted).
    bus.config_mut().retry = RetryPolicy::default();
    robot.inject(Fault::GarbleCrc { id: 2 }).unwrap();
    assert!(bus.read_field(2, &mx::PRESENT_POSITION).is_ok());
    assert!(bus.stats().retries >= 1);
    assert!(bus.stats().decoder.dropped(DropReason::BadCrc).spans >= 3);
}

#[test]
fn late_replies_time_out_and_do_not_poison_the_next_transaction() {
    let (robot, mut bus) = robot();
    robot
        .inject(Fault::DelayReplies {
            id: 3,
            extra: Duration::from_millis(3),
            replies: 1,
        })
        .unwrap();
    assert!(matches!(
        bus.read(3, 132, 4),
        Err(BusError::Timeout { id: 3 })
    ));
    // The late 4-byte reply of ID 3 arrives during this read of ID 5 and is discarded.
    let unexpected = bus.stats().unexpected_packets;
    assert!(bus.read(5, 146, 1).is_ok());
    assert_eq!(bus.stats().unexpected_packets, unexpected + 1);
    // Same ID, other length: also discarded.
    robot
        .inject(Fault::DelayReplies {
            id: 3,
            extra: Duration::from_millis(3),
            replies: 1,
        })
        .unwrap();
    assert!(matches!(
        bus.read(3, 132, 4),
        Err(BusError::Timeout { id: 3 })
    ));
    assert_eq!(bus.read(3, 146, 1).unwrap().len(), 1);
    // A long delay: the late bytes are cleared before the next transaction.
    robot
        .inject(Fault::DelayReplies {
            id: 3,
            extra: Duration::from_millis(30),
            replies: 1,
        })
        .unwrap();
    assert!(matches!(
        bus.read(3, 132, 4),
        Err(BusError::Timeout { id: 3 })
    ));
    wait(&bus, Duration::from_millis(40));
    assert!(bus.read(3, 132, 4).is_ok());
}

#[test]
fn random_corruption_gives_only_typed_errors() {
    let (robot, mut bus) = robot();
    robot
        .inject(Fault::RandomReplyCorruption {
            id: None,
            seed: 7,
            drop_probability: 0.01,
            flip_probability: 0.01,
        })
        .unwrap();
    let mut failures = 0;
    for _ in 0..50 {
        let r = bus
            .sync_read(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &SERVOS)
            .unwrap();
        for (id, outcome) in r.iter() {
            if let Err(e) = outcome {
                failures += 1;
                assert!(e.is_retryable(), "{id}: {e}");
                assert_eq!(e.id(), Some(id));
            }
        }
    }
    assert!(failures > 0, "1 % per byte must hit some of 600 replies");
    robot
        .inject(Fault::RandomReplyCorruption {
            id: None,
            seed: 7,
            drop_probability: 0.0,
            flip_probability: 0.0,
        })
        .unwrap();
    assert!(bus
        .sync_read(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &SERVOS)
        .unwrap()
        .all_ok());
}

#[test]
fn hardware_alert_and_overheating_report_the_bits_until_reboot() {
    let (robot, mut bus) = robot();
    bus.ping(8).unwrap();
    robot
        .inject(Fault::HardwareAlert { id: 8, bits: 0x20 })
        .unwrap();
    let err = bus.read_field(8, &mx::PRESENT_POSITION).unwrap_err();
    assert!(
        matches!(
            err,
            BusError::HardwareAlert {
                id: 8,
                bits: Some(0x20)
            }
        ),
        "{err}"
    );
    assert!(bus.ping(8).unwrap().alert);
    {
        let r = bus
            .sync_read(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &[7, 8, 9])
            .unwrap();
        assert!(matches!(
            r.get(8),
            Some(Err(BusError::HardwareAlert {
                id: 8,
                bits: Some(0x20)
            }))
        ));
        assert!(r.raw_data(8).is_some(), "the alerting servo's data is kept");
        assert!(r.get(7).unwrap().is_ok() && r.get(9).unwrap().is_ok());
    }
    bus.reboot(8).unwrap();
    wait(&bus, Duration::from_millis(10));
    assert!(bus.read_field(8, &mx::PRESENT_POSITION).is_ok());

    robot
        .inject(Fault::Overheat {
            joint: 4,
            temperature_c: 85.0,
        })
        .unwrap();
    wait(&bus, Duration::from_millis(5));
    let err = bus.read_field(4, &mx::PRESENT_TEMPERATURE).unwrap_err();
    assert!(
        matches!(
            err,
            BusError::HardwareAlert {
                id: 4,
                bits: Some(0x04)
            }
        ),
        "{err}"
    );
    let reply = bus
        .read_reply(4, mx::PRESENT_TEMPERATURE.address, 1)
        .unwrap();
    assert!(reply.alert);
    assert_eq!(reply.data, [85]);
    robot
        .inject(Fault::Overheat {
            joint: 4,
            temperature_c: 30.0,
        })
        .unwrap();
    bus.reboot(4).unwrap();
    wait(&bus, Duration::from_millis(10));
    assert_eq!(bus.read_field(4, &mx::PRESENT_TEMPERATURE).unwrap(), 30);
}

#[test]
fn fast_sync_read_probe_falls_back_on_mx_and_is_used_where_supported() {
    // The standard robot: MX(2.0) without Fast Sync Read.
    let (_robot, mut bus) = robot();
    {
        let r = bus
            .sync_read_auto(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &SERVOS)
            .unwrap();
        assert!(r.all_ok());
    }
    assert_eq!(bus.fast_sync_read_support(0), Some(false));
    assert_eq!(bus.stats().fast_fallbacks, 1);
    let sent = bus.stats().transactions;
    assert!(bus
        .sync_read_auto(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &SERVOS)
        .unwrap()
        .all_ok());
    assert_eq!(bus.stats().transactions, sent + 1, "no second probe");
    let r = bus.fast_sync_read(132, 4, &[1, 2]).unwrap();
    assert!(matches!(r.get(1), Some(Err(BusError::Timeout { id: 1 }))));

    // Servos that support it.
    let robot = SimRobot::new(SimplePlant::new(), SimConfig::default());
    for id in 0..4u8 {
        let model = if id % 3 == 0 {
            ServoModel::Mx64
        } else {
            ServoModel::Mx106
        };
        robot.add_device(Box::new(
            EmulatedServo::new(model, id, usize::from(id))
                .with_baud_code(3)
                .with_return_delay_raw(0)
                .with_fast_read_supported(true),
        ));
    }
    let mut bus = DynamixelBus::new(robot.servo_port(), no_retries());
    let ids = [0, 1, 2, 3];
    {
        let r = bus
            .sync_read_auto(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &ids)
            .unwrap();
        assert!(r.all_ok(), "{:?}", r.errors().collect::<Vec<_>>());
        assert_eq!(
            r.field(2, &mx::PRESENT_INPUT_VOLTAGE).unwrap().unwrap(),
            120
        );
    }
    assert_eq!(bus.fast_sync_read_support(3), Some(true));
    assert_eq!(bus.stats().fast_fallbacks, 0);
    // A silent servo breaks the fast reply; the call falls back and reports it per ID.
    robot
        .inject(Fault::Silence {
            id: 1,
            silent: true,
        })
        .unwrap();
    {
        let r = bus
            .sync_read_auto(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &ids)
            .unwrap();
        assert!(matches!(r.get(1), Some(Err(BusError::Timeout { id: 1 }))));
        assert_eq!(r.errors().count(), 1);
    }
    assert_eq!(bus.stats().fast_fallbacks, 1);
    robot
        .inject(Fault::Silence {
            id: 1,
            silent: false,
        })
        .unwrap();
    let r = bus
        .sync_read_auto(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &ids)
        .unwrap();
    assert!(r.all_ok());
}

#[test]
fn actuator_board_homes_moves_and_reports_stuck() {
    let (robot, mut bus) = robot();
    assert!(matches!(
        ActuatorBoard::connect(&mut bus, 1),
        Err(ActuatorError::NotABoard {
            id: 1,
            model_number: 321
        })
    ));
    let board = ActuatorBoard::connect(&mut bus, BOARD).unwrap();
    assert_eq!(board.limits_mm(Channel::FlFemur), (0.0, 50.0));
    assert_eq!(board.limits_mm(Channel::BlTibia), (0.0, 95.0));

    // Not homed yet: the board refuses goals.
    let err = board
        .set_length_mm(&mut bus, Channel::FlFemur, 5.0)
        .unwrap_err();
    assert!(
        matches!(
            err,
            ActuatorError::Rejected {
                error: ErrorNumber::ResultFail,
                ..
            }
        ),
        "{err}"
    );
    board.home(&mut bus, ChannelSet::ALL).unwrap();
    wait(&bus, Duration::from_millis(100));
    let s = board.read_status(&mut bus).unwrap();
    assert_eq!(s.homed, ChannelSet::ALL, "{s:?}");
    assert!(s.homing().is_empty());
    s.check().unwrap();

    // Limits: refused, nothing sent; clamped variant.
    let sent = bus.stats().transactions;
    assert!(matches!(
        board.set_length_mm(&mut bus, Channel::FlFemur, 50.5),
        Err(ActuatorError::OutOfLimits {
            channel: Channel::FlFemur,
            ..
        })
    ));
    assert!(board
        .set_lengths_mm(&mut bus, &[1.0, 2.0, 1.0, 2.0, 1.0, 2.0, 1.0, f64::NAN])
        .is_err());
    assert_eq!(bus.stats().transactions, sent);
    assert_eq!(
        board
            .set_length_mm_clamped(&mut bus, Channel::FlTibia, 120.0)
            .unwrap(),
        95.0
    );

    board
        .set_lengths_mm(&mut bus, &[2.0, 3.0, 2.0, 3.0, 2.0, 3.0, 2.0, 3.0])
        .unwrap();
    wait(&bus, Duration::from_secs(5));
    let s = board.read_status(&mut bus).unwrap();
    for c in Channel::ALL {
        let goal = if c.index() % 2 == 0 { 2.0 } else { 3.0 };
        assert!((s.length_mm[c.index()] - goal).abs() <= 0.3, "{c:?}: {s:?}");
        assert_eq!(s.state[c.index()], Some(ChannelState::Idle));
    }

    // A jammed actuator: full PWM without motion for 2 s → Stuck, alert in every status.
    robot
        .inject(Fault::JamActuator {
            channel: 2,
            jammed: true,
        })
        .unwrap();
    board
        .set_length_mm(&mut bus, Channel::FrFemur, 20.0)
        .unwrap();
    wait(&bus, Duration::from_secs(3));
    let s = board.read_status(&mut bus).unwrap();
    assert!(s.alert);
    assert_eq!(s.stuck(), ChannelSet::one(Channel::FrFemur));
    assert!(
        matches!(s.check(), Err(ActuatorError::Stuck { channels }) if channels == ChannelSet::one(Channel::FrFemur))
    );
    // A plain read of the board now fails with the alert and its bits.
    let err = bus.read(BOARD, 130, 2).unwrap_err();
    assert!(
        matches!(
            err,
            BusError::HardwareAlert {
                id: BOARD,
                bits: Some(0x02)
            }
        ),
        "{err}"
    );
    // The next command clears Stuck.
    robot
        .inject(Fault::JamActuator {
            channel: 2,
            jammed: false,
        })
        .unwrap();
    board
        .set_length_mm(&mut bus, Channel::FrFemur, 4.0)
        .unwrap();
    wait(&bus, Duration::from_secs(3));
    let s = board.read_status(&mut bus).unwrap();
    s.check().unwrap();
    assert!((s.length_mm[2] - 4.0).abs() <= 0.3);

    // Board faults through the bus: silence and a garbled reply.
    robot
        .inject(Fault::Silence {
            id: BOARD,
            silent: true,
        })
        .unwrap();
    assert!(matches!(
        board.read_status(&mut bus),
        Err(ActuatorError::Bus(BusError::Timeout { id: BOARD }))
    ));
    robot
        .inject(Fault::Silence {
            id: BOARD,
            silent: false,
        })
        .unwrap();
    robot.inject(Fault::GarbleCrc { id: BOARD }).unwrap();
    assert!(matches!(
        board.read_status(&mut bus),
        Err(ActuatorError::Bus(BusError::Corrupt { id: BOARD, .. }))
    ));
    assert!(board.read_status(&mut bus).is_ok());
    // Disable one channel, the others stay enabled.
    board
        .enable(&mut bus, ChannelSet::one(Channel::BlTibia), false)
        .unwrap();
    assert_eq!(bus.read(BOARD, 64, 8).unwrap(), [1, 1, 1, 1, 1, 1, 1, 0]);
}

#[test]
fn transport_time_is_simulated() {
    let (_robot, mut bus) = robot();
    let t0 = Transport::now(bus.transport());
    bus.ping(0).unwrap();
    // Ping: 10 bytes out (100 µs), 500 µs return delay, the reply's first byte after 10 µs; its 14
    // bytes are less than a 62-byte USB packet, so the adapter hands them over 1 ms after that
    // first byte (the sim's FTDI model, latency timer 1 ms).
    assert_eq!(
        Transport::now(bus.transport()) - t0,
        Duration::from_micros(100 + 500 + 10 + 1000)
    );
}

#[test]
fn return_delay_is_set_and_used_for_timing() {
    let (_robot, mut bus) = robot();
    bus.ping(3).unwrap();
    bus.set_return_delay(3, Duration::ZERO).unwrap();
    assert_eq!(bus.return_delay(3), Some(Duration::ZERO));
    assert_eq!(bus.read_field(3, &mx::RETURN_DELAY_TIME).unwrap(), 0);
    let t0 = Transport::now(bus.transport());
    bus.ping(3).unwrap();
    // No return delay: first reply byte 10 µs after the instruction, handed over 1 ms later.
    assert_eq!(
        Transport::now(bus.transport()) - t0,
        Duration::from_micros(100 + 10 + 1000)
    );
    // EEPROM: refused by the servo while torque is on; the bus keeps its record.
    bus.write_field(3, &mx::TORQUE_ENABLE, 1).unwrap();
    let err = bus
        .set_return_delay(3, Duration::from_micros(100))
        .unwrap_err();
    assert!(
        matches!(
            err,
            BusError::Status {
                id: 3,
                error: ErrorNumber::AccessError,
                ..
            }
        ),
        "{err}"
    );
    assert_eq!(bus.return_delay(3), Some(Duration::ZERO));
    assert!(matches!(
        bus.set_return_delay(3, Duration::from_millis(1)),
        Err(BusError::Request(_))
    ));
}

#[test]
fn sync_and_bulk_read_retries_fetch_only_the_failed_devices() {
    let (robot, mut bus) = robot();
    bus.config_mut().retry.sync_read = 1;
    robot.inject(Fault::GarbleCrc { id: 6 }).unwrap();
    let before = bus.stats();
    {
        let r = bus
            .sync_read(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &SERVOS)
            .unwrap();
        assert!(r.all_ok(), "{:?}", r.errors().collect::<Vec<_>>());
        assert_eq!(r.len(), 12);
    }
    let after = bus.stats();
    assert_eq!(after.retries - before.retries, 1);
    assert_eq!(after.transactions - before.transactions, 2);
    // The retry asked only ID 6: one 11 + 23 byte reply more than a clean read.
    assert_eq!(
        after.bytes_read - before.bytes_read,
        13 * (11 + u64::from(mx::STATE_BLOCK_LEN))
    );

    robot
        .inject(Fault::Silence {
            id: BOARD,
            silent: true,
        })
        .unwrap();
    let entries = [
        BulkReadEntry {
            id: 1,
            address: 132,
            length: 4,
        },
        BulkReadEntry {
            id: BOARD,
            address: 128,
            length: 47,
        },
    ];
    let before = bus.stats();
    {
        let r = bus.bulk_read(&entries).unwrap();
        assert!(r.get(1).unwrap().is_ok());
        assert!(matches!(
            r.get(BOARD),
            Some(Err(BusError::Timeout { id: BOARD }))
        ));
    }
    assert_eq!(bus.stats().retries - before.retries, 1);
    robot
        .inject(Fault::Silence {
            id: BOARD,
            silent: false,
        })
        .unwrap();
    assert!(bus.bulk_read(&entries).unwrap().all_ok());
}
