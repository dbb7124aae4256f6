//! Typed configuration messages: encode → decode round trips, shared-MID disambiguation, unknown codes.

use dyret_firmware_protocol::xbus::*;

fn round_trip(msg: Message<'_>) -> Vec<u8> {
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = msg.encode(&mut buf).unwrap();
    let frame = Frame::parse(&buf[..n]).unwrap();
    assert_eq!(frame.mid(), msg.mid().0);
    assert_eq!(Message::decode(&frame).unwrap(), msg);
    buf[..n].to_vec()
}

#[test]
fn every_typed_message_round_trips() {
    let cfg = OutputConfiguration::from_settings(&[OutputSetting::new(0x2010, 100)]).unwrap();
    let msgs = [
        Message::ReqDid,
        Message::DeviceId(0xDEAD_BEEF),
        Message::ReqProductCode,
        Message::ProductCode(ProductCode::new(b"MTi-30-2A8G4").unwrap()),
        Message::ReqFwRev,
        Message::FirmwareRev(FirmwareRevision {
            major: 1,
            minor: 8,
            revision: 2,
            build: None,
        }),
        Message::FirmwareRev(FirmwareRevision {
            major: 4,
            minor: 3,
            revision: 1,
            build: Some((77, 12345)),
        }),
        Message::ReqBaudrate,
        Message::SetBaudrate(BaudRate::B921600),
        Message::Baudrate(BaudRate::B115200),
        Message::SetBaudrateAck,
        Message::ReqOutputConfiguration,
        Message::SetOutputConfiguration(cfg),
        Message::OutputConfiguration(cfg),
        Message::ReqOptionFlags,
        Message::SetOptionFlags {
            set: 0x0000_0010,
            clear: 0x0000_0004,
        },
        Message::OptionFlags(0x14),
        Message::SetOptionFlagsAck,
        Message::ResetOrientation(ResetOrientationCode::Alignment),
        Message::ResetOrientationAck,
        Message::ResetAck,
        Message::Error {
            code: ErrorCode::DataOverflow,
            detail: &[],
        },
        Message::ReqFilterProfile,
        Message::SetFilterProfile(43),
        Message::FilterProfile(39),
        Message::SetFilterProfileAck,
        Message::Other {
            mid: MessageId(0x7A),
            payload: &[0x00, 0x2A],
        },
    ];
    for m in msgs {
        round_trip(m);
    }
}

#[test]
fn shared_mids_are_told_apart_by_payload() {
    assert_eq!(
        round_trip(Message::ReqBaudrate),
        vec![0xFA, 0xFF, 0x18, 0x00, 0xE9]
    );
    let set = round_trip(Message::SetBaudrate(BaudRate::B460800));
    assert_eq!(set, vec![0xFA, 0xFF, 0x18, 0x01, 0x00, 0xE8]);
    assert_eq!(
        Message::SetBaudrate(BaudRate::B460800).name(),
        "set_baudrate"
    );
    assert_eq!(Message::ReqBaudrate.name(), "req_baudrate");
    assert_eq!(
        Message::MtData2(MtData2::parse(&[]).unwrap()).name(),
        "mtdata2"
    );
}

#[test]
fn unknown_codes_are_preserved() {
    let bytes = round_trip(Message::Error {
        code: ErrorCode::from_code(0x99),
        detail: &[1, 2],
    });
    assert_eq!(&bytes[..6], &[0xFA, 0xFF, 0x42, 0x03, 0x99, 0x01]);
    assert_eq!(ErrorCode::from_code(0x99), ErrorCode::Unknown(0x99));
    assert_eq!(ErrorCode::Unknown(0x99).code(), 0x99);
    assert_eq!(BaudRate::from_code(0x55), BaudRate::Unknown(0x55));
    assert_eq!(
        ResetOrientationCode::from_code(9),
        ResetOrientationCode::Unknown(9)
    );
}

#[test]
fn every_error_code_of_the_reference_has_a_name() {
    let codes = [
        0x03, 0x04, 0x1E, 0x20, 0x21, 0x23, 0x24, 0x28, 0x29, 0x2A, 0x2D, 0x2F, 0x31, 0x32, 0x35,
    ];
    for c in codes {
        let e = ErrorCode::from_code(c);
        assert!(!matches!(e, ErrorCode::Unknown(_)), "0x{c:02X}");
        assert_eq!(e.code(), c);
    }
    assert_eq!(ErrorCode::from_code(0x29), ErrorCode::DataOverflow);
}

#[test]
fn baud_codes_match_the_reference() {
    let table = [
        (0x02, 115_200),
        (0x01, 230_400),
        (0x00, 460_800),
        (0x0A, 921_600),
        (0x80, 921_600),
        (0x0C, 2_000_000),
        (0x0D, 4_000_000),
    ];
    for (code, bps) in table {
        assert_eq!(BaudRate::from_code(code).bits_per_s(), Some(bps));
        assert_eq!(BaudRate::from_code(code).code(), code);
    }
}

#[test]
fn reset_orientation_codes_match_the_reference() {
    for (code, v) in [
        (0u16, ResetOrientationCode::Store),
        (1, ResetOrientationCode::Heading),
        (3, ResetOrientationCode::Inclination),
        (4, ResetOrientationCode::Alignment),
    ] {
        assert_eq!(ResetOrientationCode::from_code(code), v);
    }
    let bytes = round_trip(Message::ResetOrientation(ResetOrientationCode::Heading));
    assert_eq!(&bytes[..6], &[0xFA, 0xFF, 0xA4, 0x02, 0x00, 0x01]);
}

#[test]
fn malformed_payloads_are_typed_errors() {
    let bad = |mid: u8, p: &[u8]| Message::from_parts(MessageId(mid), p).unwrap_err();
    assert_eq!(
        bad(0x01, &[1, 2, 3]),
        MessageError::BadLength {
            mid: MessageId::DEVICE_ID,
            len: 3
        }
    );
    assert!(matches!(bad(0x30, &[0]), MessageError::BadLength { .. }));
    assert!(matches!(bad(0x42, &[]), MessageError::BadLength { .. }));
    assert!(matches!(bad(0x13, &[1, 2]), MessageError::BadLength { .. }));
    assert_eq!(bad(0x1D, &[0x41, 0x07]), MessageError::NotAscii);
    assert_eq!(
        bad(0xC0, &[0x10, 0x20, 0xFF]),
        MessageError::OutputConfiguration(OutputConfigError::BadLength(3))
    );
    assert_eq!(
        bad(0xC0, &[0u8; 33 * 4]),
        MessageError::OutputConfiguration(OutputConfigError::TooManySettings)
    );
    assert_eq!(
        bad(0x36, &[0x10, 0x20, 0x02, 0x00]),
        MessageError::MtData2(MtData2Error::TruncatedItem { offset: 0 })
    );
}

#[test]
fn product_code_padding_is_trimmed() {
    let p = ProductCode::new(b"MTi-30-2A8G4        ").unwrap();
    assert_eq!(p.as_str(), "MTi-30-2A8G4");
    assert!(ProductCode::new(&[b'a'; 21]).is_err());
}
