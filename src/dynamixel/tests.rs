//! Unit tests of the bus against the scripted fake (the integration tests in `tests/` use the
//! simulator's emulated devices).

use std::time::Duration;

use dyret_firmware_protocol::control_table::mx;
use dyret_firmware_protocol::dynamixel::{DropReason, ErrorNumber};

use super::fake::{FakeBus, FakeDevice};
use super::*;
use crate::transport::{wire_time, Transport};

fn bus_with(ids: &[u8]) -> DynamixelBus<FakeBus> {
    let devices = ids
        .iter()
        .map(|&id| FakeDevice::new(id, mx::MX106_MODEL_NUMBER))
        .collect();
    let config = BusConfig {
        retry: RetryPolicy {
            ping: 0,
            read: 0,
            write: 0,
            sync_read: 0,
        },
        ..BusConfig::default()
    };
    let mut bus = DynamixelBus::new(FakeBus::new(devices), config);
    for &id in ids {
        bus.assume_return_delay(id, Duration::ZERO);
    }
    bus
}

#[test]
fn ping_sends_the_reference_bytes_and_records_the_model() {
    let mut bus = bus_with(&[1]);
    let info = bus.ping(1).unwrap();
    assert_eq!(
        bus.transport().log[0],
        [0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x03, 0x00, 0x01, 0x19, 0x4E]
    );
    assert_eq!(info.model(), DeviceModel::Mx106);
    assert_eq!(info.firmware_version, 44);
    assert!(!info.alert);
    assert_eq!(bus.model_of(1), Some(DeviceModel::Mx106));
    let s = bus.stats();
    assert_eq!((s.transactions, s.bytes_written, s.bytes_read), (1, 10, 14));
}

#[test]
fn typed_fields_round_trip_and_bad_values_are_not_sent() {
    let mut bus = bus_with(&[1]);
    bus.transport_mut().device(1).mem[132..136].copy_from_slice(&(-5i32).to_le_bytes());
    assert_eq!(bus.read_field(1, &mx::PRESENT_POSITION).unwrap(), -5);
    bus.write_field(1, &mx::GOAL_POSITION, 512).unwrap();
    assert_eq!(
        bus.transport().log[1],
        [
            0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x09, 0x00, 0x03, 0x74, 0x00, 0x00, 0x02, 0x00, 0x00,
            0xCA, 0x89
        ]
    );
    assert_eq!(bus.transport_mut().device(1).mem[116..118], [0x00, 0x02]);
    let sent = bus.transport().log.len();
    assert!(matches!(
        bus.write_field(1, &mx::GOAL_POSITION, 4096),
        Err(BusError::OutOfRange { value: 4096, .. })
    ));
    assert!(matches!(
        bus.write_field(1, &mx::PRESENT_POSITION, 1),
        Err(BusError::ReadOnly { .. })
    ));
    assert_eq!(bus.transport().log.len(), sent);
}

#[test]
fn deadline_is_wire_time_plus_return_delay_plus_margin() {
    let mut bus = bus_with(&[1]);
    bus.transport_mut().device(1).silent = true;
    bus.assume_return_delay(1, Duration::from_micros(100));
    let t0 = bus.transport().now();
    let err = bus.read(1, 132, 4).unwrap_err();
    assert!(matches!(err, BusError::Timeout { id: 1 }), "{err}");
    // Read: 14 bytes out; reply 11 + 4 data + (5 / 3) worst-case stuffing = 16 bytes.
    let expected =
        wire_time(14 + 16, 1_000_000) + Duration::from_micros(100) + Duration::from_millis(2);
    assert_eq!(bus.transport().now() - t0, expected);
    assert_eq!(bus.stats().timeouts, 1);
}

#[test]
fn status_return_level_one_writes_do_not_wait_and_level_zero_reads_are_refused() {
    let mut bus = bus_with(&[1]);
    // The bus does not know the model yet: set_status_return_level needs it.
    assert!(matches!(
        bus.set_status_return_level(1, 1),
        Err(BusError::Request(_))
    ));
    bus.ping(1).unwrap();
    bus.set_status_return_level(1, 1).unwrap();
    assert_eq!(bus.status_return_level(1), 1);
    let t0 = bus.transport().now();
    bus.write_field(1, &mx::GOAL_POSITION, 100).unwrap();
    assert_eq!(
        bus.transport().now(),
        t0,
        "no wait for a reply that never comes"
    );
    assert_eq!(bus.stats().timeouts, 0);
    assert_eq!(bus.read_field(1, &mx::GOAL_POSITION).unwrap(), 100);
    bus.set_status_return_level(1, 0).unwrap();
    let sent = bus.transport().log.len();
    assert!(matches!(
        bus.read_field(1, &mx::GOAL_POSITION),
        Err(BusError::NoReplyAtLevel { id: 1, level: 0 })
    ));
    assert_eq!(bus.transport().log.len(), sent);
    assert!(bus.ping(1).is_ok(), "ping is answered at every level");
}

#[test]
fn faults_give_typed_errors_and_the_next_call_works() {
    let mut bus = bus_with(&[1]);
    bus.transport_mut().device(1).flip_crc_once = true;
    let err = bus.read(1, 132, 4).unwrap_err();
    assert!(
        matches!(
            err,
            BusError::Corrupt {
                id: 1,
                reason: CorruptReason::Dropped(DropReason::BadCrc)
            }
        ),
        "{err}"
    );
    assert!(bus.read(1, 132, 4).is_ok());

    bus.transport_mut().device(1).drop_byte_once = true;
    let err = bus.read(1, 132, 4).unwrap_err();
    assert!(matches!(err, BusError::Corrupt { id: 1, .. }), "{err}");
    assert!(bus.read(1, 132, 4).is_ok());

    bus.transport_mut().device(1).error_once = Some(7);
    let err = bus.write(1, 8, &[3]).unwrap_err();
    assert!(
        matches!(
            err,
            BusError::Status {
                id: 1,
                error: ErrorNumber::AccessError,
                alert: false
            }
        ),
        "{err}"
    );
    assert!(bus.write(1, 116, &[0, 2, 0, 0]).is_ok());

    bus.transport_mut().noise_once = vec![0x00, 0xFF, 0x13, 0xFF, 0xFF, 0xFD];
    assert!(
        bus.read(1, 132, 4).is_ok(),
        "line noise before a reply is skipped"
    );
    assert!(bus.stats().decoder.dropped_bytes() > 0);
}

#[test]
fn late_replies_do_not_poison_the_next_transaction() {
    let mut bus = bus_with(&[1]);
    bus.transport_mut().device(1).mem[132] = 0x11;
    bus.transport_mut().device(1).extra_delay = Duration::from_millis(5);
    assert!(matches!(
        bus.read(1, 132, 4),
        Err(BusError::Timeout { id: 1 })
    ));
    bus.transport_mut().device(1).extra_delay = Duration::ZERO;
    bus.transport_mut().device(1).mem[146] = 0x22;
    // Just before the late 4-byte reply arrives, ask for 1 byte at 146: the stale reply comes in
    // first, with the right ID but the wrong length, and is discarded.
    bus.transport_mut().now = Duration::from_micros(4_900);
    let unexpected = bus.stats().unexpected_packets;
    assert_eq!(bus.read(1, 146, 1).unwrap(), [0x22]);
    assert_eq!(bus.stats().unexpected_packets, unexpected + 1);
    assert_eq!(bus.read(1, 146, 1).unwrap(), [0x22]);
}

#[test]
fn retries_repeat_reads_but_not_writes() {
    let mut bus = bus_with(&[1]);
    bus.config_mut().retry = RetryPolicy::default();
    bus.transport_mut().device(1).flip_crc_once = true;
    assert!(bus.read(1, 132, 4).is_ok());
    assert_eq!(bus.stats().retries, 1);
    bus.transport_mut().device(1).flip_crc_once = true;
    assert!(bus.write(1, 116, &[0; 4]).is_err());
    assert_eq!(bus.stats().retries, 1);
}

#[test]
fn hardware_alert_reports_the_bits_and_reboot_clears_it() {
    let mut bus = bus_with(&[1]);
    bus.ping(1).unwrap();
    {
        let dev = bus.transport_mut().device(1);
        dev.alert = true;
        dev.mem[70] = 0x04;
    }
    let err = bus.read(1, 132, 4).unwrap_err();
    assert!(
        matches!(
            err,
            BusError::HardwareAlert {
                id: 1,
                bits: Some(0x04)
            }
        ),
        "{err}"
    );
    let reply = bus.read_reply(1, 132, 4).unwrap();
    assert!(reply.alert);
    assert_eq!(reply.data.len(), 4);
    assert!(bus.ping(1).unwrap().alert);
    bus.reboot(1).unwrap();
    assert!(bus.read(1, 132, 4).is_ok());
}

#[test]
fn sync_read_with_a_silent_servo_returns_the_others() {
    let ids = [0, 1, 2, 3];
    let mut bus = bus_with(&ids);
    for &id in &ids {
        bus.transport_mut().device(id).mem[132] = id * 10;
    }
    bus.transport_mut().device(1).silent = true;
    {
        let r = bus.sync_read(132, 4, &ids).unwrap();
        assert_eq!(r.len(), 4);
        assert_eq!(r.get(0).unwrap().unwrap(), [0, 0, 0, 0]);
        assert!(matches!(r.get(1), Some(Err(BusError::Timeout { id: 1 }))));
        assert_eq!(r.get(2).unwrap().unwrap()[0], 20);
        assert_eq!(r.field(3, &mx::PRESENT_POSITION).unwrap().unwrap(), 30);
        assert!(!r.all_ok());
        assert_eq!(r.errors().count(), 1);
    }
    // The last one silent: the others still arrive, without an extension.
    bus.transport_mut().device(1).silent = false;
    bus.transport_mut().device(3).silent = true;
    {
        let r = bus.sync_read(132, 4, &ids).unwrap();
        assert!(matches!(r.get(3), Some(Err(BusError::Timeout { id: 3 }))));
        assert_eq!(r.errors().count(), 1);
    }
    bus.transport_mut().device(3).silent = false;
    bus.transport_mut().device(2).flip_crc_once = true;
    {
        let r = bus.sync_read(132, 4, &ids).unwrap();
        assert!(matches!(
            r.get(2),
            Some(Err(BusError::Corrupt { id: 2, .. }))
        ));
        assert_eq!(r.errors().count(), 1);
    }
    let r = bus.sync_read(132, 4, &ids).unwrap();
    assert!(r.all_ok());
    assert_eq!(
        bus.transport().log.last().unwrap()[..8],
        [0xFF, 0xFF, 0xFD, 0x00, 0xFE, 0x0B, 0x00, 0x82]
    );
}

#[test]
fn sync_read_alert_keeps_the_data() {
    let mut bus = bus_with(&[0, 1]);
    bus.ping(1).unwrap();
    {
        let dev = bus.transport_mut().device(1);
        dev.alert = true;
        dev.mem[70] = 0x20;
        dev.mem[146] = 71;
    }
    let r = bus
        .sync_read(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &[0, 1])
        .unwrap();
    assert!(r.get(0).unwrap().is_ok());
    assert!(matches!(
        r.get(1),
        Some(Err(BusError::HardwareAlert {
            id: 1,
            bits: Some(0x20)
        }))
    ));
    assert_eq!(r.raw_data(1).unwrap()[22], 71);
}

#[test]
fn fast_sync_read_is_probed_once_and_falls_back() {
    let ids = [0, 1, 2];
    let mut bus = bus_with(&ids);
    bus.transport_mut().device(2).mem[132] = 7;
    {
        let r = bus.sync_read_auto(132, 4, &ids).unwrap();
        assert!(r.all_ok());
        assert_eq!(r.get(2).unwrap().unwrap()[0], 7);
    }
    assert_eq!(bus.fast_sync_read_support(0), Some(true));
    assert_eq!(bus.transport().log.last().unwrap()[7], 0x8A);
    // A silent device breaks the fast reply: the same call falls back to a Sync Read.
    bus.transport_mut().device(1).silent = true;
    {
        let r = bus.sync_read_auto(132, 4, &ids).unwrap();
        assert!(matches!(r.get(1), Some(Err(BusError::Timeout { id: 1 }))));
        assert!(r.get(2).unwrap().is_ok());
    }
    assert_eq!(bus.stats().fast_fallbacks, 1);
    assert_eq!(bus.transport().log.last().unwrap()[7], 0x82);

    // Devices that do not support it: probed once, then plain Sync Read only.
    let mut bus = bus_with(&ids);
    bus.transport_mut().fast_supported = false;
    assert!(bus.sync_read_auto(132, 4, &ids).unwrap().all_ok());
    assert_eq!(bus.fast_sync_read_support(1), Some(false));
    let sent = bus.transport().log.len();
    assert!(bus.sync_read_auto(132, 4, &ids).unwrap().all_ok());
    assert_eq!(bus.transport().log.len(), sent + 1);
    assert_eq!(bus.transport().log.last().unwrap()[7], 0x82);
}

#[test]
fn bulk_read_and_writes() {
    let mut bus = bus_with(&[1, 2]);
    bus.transport_mut().device(1).mem[144] = 0x77;
    bus.transport_mut().device(2).mem[146] = 0x24;
    {
        let r = bus
            .bulk_read(&[
                BulkReadEntry {
                    id: 1,
                    address: 144,
                    length: 2,
                },
                BulkReadEntry {
                    id: 2,
                    address: 146,
                    length: 1,
                },
            ])
            .unwrap();
        assert_eq!(r.get(1).unwrap().unwrap(), [0x77, 0]);
        assert_eq!(r.get(2).unwrap().unwrap(), [0x24]);
    }
    bus.sync_write_field(&mx::GOAL_POSITION, &[(1, 150), (2, 170)])
        .unwrap();
    assert_eq!(
        bus.transport().log.last().unwrap(),
        &[
            0xFF, 0xFF, 0xFD, 0x00, 0xFE, 0x11, 0x00, 0x83, 0x74, 0x00, 0x04, 0x00, 0x01, 0x96,
            0x00, 0x00, 0x00, 0x02, 0xAA, 0x00, 0x00, 0x00, 0x82, 0x87
        ]
    );
    assert!(matches!(
        bus.sync_write_field(&mx::GOAL_POSITION, &[(1, -1)]),
        Err(BusError::OutOfRange { .. })
    ));
    bus.sync_write(116, 2, &[(1, &[1, 2]), (2, &[3, 4])])
        .unwrap();
    assert_eq!(bus.transport_mut().device(2).mem[116..118], [3, 4]);
    bus.bulk_write(&[
        BulkWriteEntry {
            id: 1,
            address: 32,
            data: &[0xA0, 0x00],
        },
        BulkWriteEntry {
            id: 2,
            address: 31,
            data: &[0x50],
        },
    ])
    .unwrap();
    assert_eq!(bus.transport_mut().device(2).mem[31], 0x50);
    bus.reg_write(1, 104, &[200, 0, 0, 0]).unwrap();
    assert_eq!(bus.transport_mut().device(1).mem[104], 0);
    bus.action(1).unwrap();
    assert_eq!(bus.transport_mut().device(1).mem[104], 200);
    bus.clear(1, 0x01).unwrap();
    assert!(matches!(
        bus.factory_reset(
            1,
            FactoryResetOption::ExceptId,
            FactoryResetConfirmation::erase_settings_of(2)
        ),
        Err(BusError::ConfirmationMismatch {
            id: 1,
            confirmed: 2
        })
    ));
    bus.factory_reset(
        1,
        FactoryResetOption::ExceptId,
        FactoryResetConfirmation::erase_settings_of(1),
    )
    .unwrap();
}

#[test]
fn broadcast_ping_finds_every_device_in_id_order() {
    let mut bus = bus_with(&[11, 0, 20, 5]);
    bus.transport_mut().device(20).model = 0x5944;
    let found = bus.broadcast_ping().unwrap();
    let ids: Vec<u8> = found.iter().map(|(id, _)| *id).collect();
    assert_eq!(ids, [0, 5, 11, 20]);
    assert_eq!(found[3].1.model(), DeviceModel::ActuatorBoard);
    assert_eq!(bus.model_of(20), Some(DeviceModel::ActuatorBoard));
}

#[test]
fn learn_timing_reads_return_delay_and_level() {
    let mut bus = bus_with(&[3]);
    bus.transport_mut().device(3).mem[9] = 250;
    bus.transport_mut().device(3).mem[68] = 1;
    let mut fresh = DynamixelBus::new(bus.into_transport(), BusConfig::default());
    assert_eq!(fresh.return_delay(3), None);
    assert_eq!(fresh.learn_timing(3).unwrap(), DeviceModel::Mx106);
    assert_eq!(fresh.return_delay(3), Some(Duration::from_micros(500)));
    assert_eq!(fresh.status_return_level(3), 1);
}
