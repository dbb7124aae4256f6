//! Dynamixel Protocol 2.0 byte vectors from the ROBOTIS e-manual (and worked from its CRC and
//! stuffing rules), in both directions.

use dyret_firmware_protocol::control_table::mx;
use dyret_firmware_protocol::dynamixel::*;

fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|b| u8::from_str_radix(b, 16).unwrap())
        .collect()
}

/// Decodes exactly one packet from `wire` (no drops, nothing left over).
fn decode_one(wire: &[u8], check: impl FnOnce(Packet<'_>)) {
    let mut d = StreamDecoder::<512>::new();
    assert_eq!(d.push(wire), wire.len());
    match d.next_event() {
        Some(Event::Packet { offset: 0, packet }) => check(packet),
        other => panic!("expected a packet, got {other:?}"),
    }
    assert!(d.next_event().is_none());
    assert_eq!(d.stats().packets, 1);
    assert_eq!(d.stats().dropped_bytes(), 0);
    // The one-frame parser agrees.
    let mut copy = wire.to_vec();
    let (_, used) = parse_frame(&mut copy, 1000).unwrap();
    assert_eq!(used, wire.len());
}

fn encoded(f: impl FnOnce(&mut [u8]) -> Result<usize, EncodeError>) -> Vec<u8> {
    let mut buf = [0u8; 128];
    let n = f(&mut buf).unwrap();
    buf[..n].to_vec()
}

fn status_reply(wire: &str, id: u8, params: &[u8]) {
    let w = hex(wire);
    assert_eq!(
        encoded(|b| encode_status(b, id, StatusError::OK, params)),
        w
    );
    decode_one(&w, |p| {
        assert!(p.is_status());
        assert_eq!(p.id(), id);
        assert_eq!(p.instruction(), Some(Instruction::Status));
        assert_eq!(p.status_error(), Some(StatusError::OK));
        assert_eq!(p.params(), params);
        assert_eq!(p.instruction_params(), Err(ParamsError::NotAnInstruction));
    });
}

#[test]
fn ping_and_its_reply() {
    let w = hex("FF FF FD 00 01 03 00 01 19 4E");
    assert_eq!(encoded(|b| encode_ping(b, 1)), w);
    decode_one(&w, |p| {
        assert!(!p.is_status());
        assert_eq!(
            (p.id(), p.instruction_params()),
            (1, Ok(InstructionParams::Ping))
        );
    });
    // Model 0x0406, firmware 0x26.
    status_reply(
        "FF FF FD 00 01 07 00 55 00 06 04 26 65 5D",
        1,
        &[0x06, 0x04, 0x26],
    );
}

#[test]
fn broadcast_ping() {
    let w = hex("FF FF FD 00 FE 03 00 01 31 42");
    assert_eq!(encoded(|b| encode_ping(b, BROADCAST_ID)), w);
    decode_one(&w, |p| {
        assert_eq!((p.id(), p.instruction()), (0xFE, Some(Instruction::Ping)))
    });
}

#[test]
fn read_present_position_and_reply_166() {
    let w = hex("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15");
    assert_eq!(encoded(|b| encode_read(b, 1, 132, 4)), w);
    decode_one(&w, |p| {
        assert_eq!(
            p.instruction_params(),
            Ok(InstructionParams::Read {
                address: 132,
                length: 4
            })
        );
    });
    status_reply(
        "FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0",
        1,
        &[0xA6, 0, 0, 0],
    );
    assert_eq!(mx::PRESENT_POSITION.decode(&[0xA6, 0, 0, 0]), Some(166));
}

#[test]
fn write_goal_position_512_and_reply() {
    let w = hex("FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89");
    assert_eq!(
        encoded(|b| encode_write(b, 1, 116, &512u32.to_le_bytes())),
        w
    );
    decode_one(&w, |p| {
        assert_eq!(
            p.instruction_params(),
            Ok(InstructionParams::Write {
                address: 116,
                data: &[0x00, 0x02, 0x00, 0x00]
            })
        );
    });
    status_reply("FF FF FD 00 01 04 00 55 00 A1 0C", 1, &[]);
}

#[test]
fn reg_write_action_factory_reset_reboot_clear() {
    let w = hex("FF FF FD 00 01 09 00 04 68 00 C8 00 00 00 AE 8E");
    assert_eq!(
        encoded(|b| encode_reg_write(b, 1, 104, &200u32.to_le_bytes())),
        w
    );
    decode_one(&w, |p| {
        assert_eq!(
            p.instruction_params(),
            Ok(InstructionParams::RegWrite {
                address: 104,
                data: &[200, 0, 0, 0]
            })
        );
    });

    let w = hex("FF FF FD 00 01 03 00 05 02 CE");
    assert_eq!(encoded(|b| encode_action(b, 1)), w);
    decode_one(&w, |p| {
        assert_eq!(p.instruction_params(), Ok(InstructionParams::Action))
    });

    let w = hex("FF FF FD 00 01 04 00 06 01 A1 E6");
    assert_eq!(
        encoded(|b| encode_factory_reset(b, 1, FactoryResetOption::ExceptId)),
        w
    );
    decode_one(&w, |p| {
        assert_eq!(
            p.instruction_params(),
            Ok(InstructionParams::FactoryReset { option: 1 })
        )
    });

    let w = hex("FF FF FD 00 01 03 00 08 2F 4E");
    assert_eq!(encoded(|b| encode_reboot(b, 1)), w);
    decode_one(&w, |p| {
        assert_eq!(p.instruction_params(), Ok(InstructionParams::Reboot))
    });

    let w = hex("FF FF FD 00 01 08 00 10 01 44 58 4C 22 B1 DC");
    assert_eq!(encoded(|b| encode_clear_multi_turn(b, 1)), w);
    decode_one(&w, |p| {
        assert_eq!(
            p.instruction_params(),
            Ok(InstructionParams::Clear {
                params: &[0x01, 0x44, 0x58, 0x4C, 0x22]
            })
        );
    });
}

#[test]
fn control_table_backup_round_trip() {
    // No reference vector: check the layout (op + key) and the decoder's view of it.
    let w = encoded(|b| encode_control_table_backup(b, 3, BackupOperation::Restore));
    assert_eq!(&w[..13], &hex("FF FF FD 00 03 08 00 20 02 44 58 4C 22")[..]);
    decode_one(&w, |p| {
        assert_eq!(
            p.instruction_params(),
            Ok(InstructionParams::ControlTableBackup {
                params: &[0x02, 0x44, 0x58, 0x4C, 0x22]
            })
        );
    });
}

#[test]
fn sync_read_and_reply_2079() {
    let w = hex("FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA");
    assert_eq!(encoded(|b| encode_sync_read(b, 132, 4, &[1, 2])), w);
    decode_one(&w, |p| {
        assert_eq!(
            p.instruction_params(),
            Ok(InstructionParams::SyncRead {
                fast: false,
                address: 132,
                length: 4,
                ids: &[1, 2]
            })
        );
    });
    status_reply(
        "FF FF FD 00 02 08 00 55 00 1F 08 00 00 BA BE",
        2,
        &2079u32.to_le_bytes(),
    );
}

#[test]
fn sync_write_150_and_170() {
    let w = hex("FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87");
    let (a, b) = (150u32.to_le_bytes(), 170u32.to_le_bytes());
    assert_eq!(
        encoded(|buf| encode_sync_write(buf, 116, 4, &[(1, &a), (2, &b)])),
        w
    );
    decode_one(&w, |p| {
        let Ok(InstructionParams::SyncWrite(entries)) = p.instruction_params() else {
            panic!()
        };
        assert_eq!((entries.address, entries.length), (116, 4));
        let got: Vec<_> = entries.collect();
        assert_eq!(got, vec![(1, &a[..]), (2, &b[..])]);
    });
    assert_eq!(
        encode_sync_write(&mut [0; 64], 116, 4, &[(1, &a[..3])]),
        Err(EncodeError::LengthMismatch)
    );
}

#[test]
fn bulk_read_and_replies() {
    let w = hex("FF FF FD 00 FE 0D 00 92 01 90 00 02 00 02 92 00 01 00 1A 05");
    let entries = [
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
    ];
    assert_eq!(encoded(|b| encode_bulk_read(b, &entries)), w);
    decode_one(&w, |p| {
        let Ok(InstructionParams::BulkRead {
            fast: false,
            entries: got,
        }) = p.instruction_params()
        else {
            panic!()
        };
        assert_eq!(got.collect::<Vec<_>>(), entries.to_vec());
    });
    status_reply("FF FF FD 00 01 06 00 55 00 77 00 C3 69", 1, &[0x77, 0x00]);
    status_reply("FF FF FD 00 02 05 00 55 00 24 8B A9", 2, &[0x24]);
}

#[test]
fn bulk_write() {
    let w = hex("FF FF FD 00 FE 10 00 93 01 20 00 02 00 A0 00 02 1F 00 01 00 50 B7 68");
    let entries = [
        BulkWriteEntry {
            id: 1,
            address: 0x20,
            data: &[0xA0, 0x00],
        },
        BulkWriteEntry {
            id: 2,
            address: 0x1F,
            data: &[0x50],
        },
    ];
    assert_eq!(encoded(|b| encode_bulk_write(b, &entries)), w);
    decode_one(&w, |p| {
        let Ok(InstructionParams::BulkWrite(got)) = p.instruction_params() else {
            panic!()
        };
        assert_eq!(got.collect::<Vec<_>>(), entries.to_vec());
    });
}

#[test]
fn fast_sync_read_and_its_one_packet_reply() {
    let w = hex("FF FF FD 00 FE 0A 00 8A 84 00 04 00 03 07 04 20 F2");
    assert_eq!(encoded(|b| encode_fast_sync_read(b, 132, 4, &[3, 7, 4])), w);
    decode_one(&w, |p| {
        assert_eq!(
            p.instruction_params(),
            Ok(InstructionParams::SyncRead {
                fast: true,
                address: 132,
                length: 4,
                ids: &[3, 7, 4]
            })
        );
    });
    let reply = hex(
        "FF FF FD 00 FE 19 00 55 00 03 A6 00 00 00 84 08 00 07 1F 08 00 00 16 CA 00 04 FF 03 00 00 D1 9E",
    );
    let blocks = [
        FastBlock {
            error: StatusError::OK,
            id: 3,
            data: &166u32.to_le_bytes(),
        },
        FastBlock {
            error: StatusError::OK,
            id: 7,
            data: &2079u32.to_le_bytes(),
        },
        FastBlock {
            error: StatusError::OK,
            id: 4,
            data: &1023u32.to_le_bytes(),
        },
    ];
    assert_eq!(encoded(|b| encode_fast_reply(b, &blocks)), reply);
    decode_one(&reply, |p| {
        assert!(p.is_status());
        assert_eq!(p.id(), BROADCAST_ID);
        let got: Vec<_> = p
            .fast_sync_read_blocks(4, 3)
            .unwrap()
            .map(Result::unwrap)
            .collect();
        assert_eq!(got, blocks.to_vec());
        // Same reply seen as a Fast Bulk Read of 4 bytes each.
        let got: Vec<_> = p
            .fast_bulk_read_blocks(&[4, 4, 4])
            .unwrap()
            .map(Result::unwrap)
            .collect();
        assert_eq!(got, blocks.to_vec());
        assert_eq!(
            p.fast_sync_read_blocks(4, 2).err(),
            Some(FastReplyError::LengthMismatch)
        );
        assert_eq!(
            p.fast_bulk_read_blocks(&[2, 6, 4]).unwrap().next(),
            Some(Err(FastReplyError::BlockCrc(0)))
        );
    });
    // A corrupted intermediate CRC (with the packet CRC fixed up) is caught per block.
    let mut bad = reply.clone();
    bad[22] ^= 1;
    let crc = crc::crc16(&bad[..bad.len() - 2]).to_le_bytes();
    let n = bad.len();
    bad[n - 2..].copy_from_slice(&crc);
    decode_one(&bad, |p| {
        let got: Vec<_> = p.fast_sync_read_blocks(4, 3).unwrap().collect();
        assert!(got[0].is_ok());
        assert_eq!(got[1], Err(FastReplyError::BlockCrc(1)));
        assert_eq!(got.len(), 2);
    });
}

#[test]
fn fast_bulk_read_request() {
    let entries = [
        BulkReadEntry {
            id: 1,
            address: 132,
            length: 4,
        },
        BulkReadEntry {
            id: 5,
            address: 146,
            length: 1,
        },
    ];
    let w = encoded(|b| encode_fast_bulk_read(b, &entries));
    assert_eq!(&w[..8], &hex("FF FF FD 00 FE 0D 00 9A")[..]);
    decode_one(&w, |p| {
        let Ok(InstructionParams::BulkRead {
            fast: true,
            entries: got,
        }) = p.instruction_params()
        else {
            panic!()
        };
        assert_eq!(got.collect::<Vec<_>>(), entries.to_vec());
    });
}

#[test]
fn torque_on() {
    let w = hex("FF FF FD 00 01 06 00 03 40 00 01 DB 66");
    assert_eq!(
        encoded(|b| encode_write(b, 1, mx::TORQUE_ENABLE.address, &[1])),
        w
    );
    decode_one(&w, |p| {
        assert_eq!(
            p.instruction_params(),
            Ok(InstructionParams::Write {
                address: 64,
                data: &[1]
            })
        )
    });
}

#[test]
fn stuffing_vector() {
    let w = hex("FF FF FD 00 01 0A 00 03 74 00 FF FF FD FD 00 21 E7");
    assert_eq!(
        encoded(|b| encode_write(b, 1, 116, &[0xFF, 0xFF, 0xFD, 0x00])),
        w
    );
    decode_one(&w, |p| {
        assert_eq!(
            p.instruction_params(),
            Ok(InstructionParams::Write {
                address: 116,
                data: &[0xFF, 0xFF, 0xFD, 0x00]
            })
        );
    });
}

#[test]
fn status_error_byte_on_the_wire() {
    // Access error with the alert bit: 0x87.
    let e = StatusError::new(true, ErrorNumber::AccessError);
    let w = encoded(|b| encode_status(b, 4, e, &[]));
    assert_eq!(w[8], 0x87);
    decode_one(&w, |p| {
        let got = p.status_error().unwrap();
        assert!(got.alert());
        assert_eq!(got.number(), ErrorNumber::AccessError);
        assert_eq!(got.number().name(), "access_error");
    });
}

#[test]
fn encoder_errors_are_typed() {
    assert_eq!(
        encode_ping(&mut [0; 9], 1),
        Err(EncodeError::BufferTooSmall)
    );
    assert_eq!(encode_ping(&mut [0; 10], 1), Ok(10));
    assert_eq!(
        encode_write(&mut [0; 13], 1, 116, &[1, 2, 3, 4]),
        Err(EncodeError::BufferTooSmall)
    );
    assert_eq!(
        encode_ping(&mut [0; 16], 0xFD),
        Err(EncodeError::InvalidId(0xFD))
    );
    assert_eq!(
        encode_sync_read(&mut [0; 32], 0, 4, &[1, 0xFE]),
        Err(EncodeError::InvalidId(0xFE))
    );
    assert_eq!(
        encode_status(&mut [0; 16], 0xFE, StatusError::OK, &[]),
        Err(EncodeError::InvalidId(0xFE))
    );
    // 65 535 − 3 stuffed bytes fit LEN; one more does not.
    let mut big = vec![0u8; 70_000];
    let data = vec![0u8; 65_530];
    assert_eq!(encode_write(&mut big, 1, 0, &data), Ok(65_542));
    let data = vec![0u8; 65_531];
    assert_eq!(
        encode_write(&mut big, 1, 0, &data),
        Err(EncodeError::ParamsTooLong)
    );
}

#[test]
fn actuator_board_spec_examples() {
    use dyret_firmware_protocol::control_table::actuator_board as board;
    let id = board::DEFAULT_ID;
    let ok = hex("FF FF FD 00 14 04 00 55 00 BA 8A");
    assert_eq!(
        encoded(|b| encode_ping(b, id)),
        hex("FF FF FD 00 14 03 00 01 1F 4A")
    );
    let mut ping_reply = board::MODEL_NUMBER.to_le_bytes().to_vec();
    ping_reply.push(1);
    assert_eq!(
        encoded(|b| encode_status(b, id, StatusError::OK, &ping_reply)),
        hex("FF FF FD 00 14 07 00 55 00 44 59 01 E2 46")
    );
    let goal = board::Channel::FlFemur.address(board::GOAL_LENGTH, 2);
    assert_eq!(
        encoded(|b| encode_write(b, id, goal, &2500i16.to_le_bytes())),
        hex("FF FF FD 00 14 07 00 03 50 00 C4 09 03 D5")
    );
    assert_eq!(encoded(|b| encode_status(b, id, StatusError::OK, &[])), ok);
    assert_eq!(
        encoded(|b| encode_write(b, id, board::HOMING_COMMAND, &[0xFF])),
        hex("FF FF FD 00 14 06 00 03 4B 00 FF 10 F0")
    );
    assert_eq!(
        encoded(|b| encode_read(b, id, board::STATE_BLOCK_ADDRESS, board::STATE_BLOCK_LEN)),
        hex("FF FF FD 00 14 07 00 02 80 00 2F 00 65 EF")
    );
    assert_eq!(
        encoded(|b| encode_write(b, id, board::MIN_LENGTH_LIMIT, &[0, 0])),
        hex("FF FF FD 00 14 07 00 03 10 00 00 00 24 CD")
    );
    let access = StatusError::new(false, ErrorNumber::AccessError);
    assert_eq!(
        encoded(|b| encode_status(b, id, access, &[])),
        hex("FF FF FD 00 14 04 00 55 07 AB 0A")
    );
}
