//! Xbus byte vectors from Xsens' low-level protocol documentation (see `XBUS.md`), in both
//! directions.

use dyret_firmware_protocol::xbus::frame::MAX_STANDARD_PAYLOAD_LEN;
use dyret_firmware_protocol::xbus::*;

fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|b| u8::from_str_radix(b, 16).unwrap())
        .collect()
}

fn encode(m: &Message<'_>) -> Vec<u8> {
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = m.encode(&mut buf).unwrap();
    buf[..n].to_vec()
}

fn decode(bytes: &[u8]) -> Message<'_> {
    Message::decode(&Frame::parse(bytes).unwrap()).unwrap()
}

/// Asserts `actual` equals the reference value printed with `decimals` decimals.
fn assert_printed(actual: f64, printed: f64, decimals: i32) {
    let tol = 0.5 * 10f64.powi(-decimals) + 1e-12;
    assert!(
        (actual - printed).abs() <= tol,
        "{actual} is not {printed} to {decimals} decimals"
    );
}

const VECTOR_A: &str = "FA FF 36 31 10 20 02 DF C5 10 60 04 00 45 9D A0 40 20 0C BE DC 9A FA 3F 54 9F 37 41 1C BB 70 80 20 0C BB AA 5C 80 3B 8C 55 01 BB 81 33 00 E0 20 04 00 00 00 81 45";
const VECTOR_B: &str = "FA FF 36 26 10 20 02 46 82 10 60 04 01 C4 FC 3E 20 10 10 3F 71 CE 6C BE A5 6B CF 3C 61 3B D8 BD 69 1D 25 E0 20 04 00 40 00 03 12";
const VECTOR_C: &str = "FA FF C0 28 10 20 FF FF 10 60 FF FF 20 10 00 64 40 20 01 90 80 20 01 90 C0 20 00 64 E0 20 FF FF 50 42 00 64 50 22 00 64 D0 12 00 64 73";

#[test]
fn empty_config_messages_both_directions() {
    let cases: [(Message<'_>, &str); 9] = [
        (Message::GoToConfig, "FA FF 30 00 D1"),
        (Message::GoToConfigAck, "FA FF 31 00 D0"),
        (Message::GoToMeasurement, "FA FF 10 00 F1"),
        (Message::GoToMeasurementAck, "FA FF 11 00 F0"),
        (Message::ReqDid, "FA FF 00 00 01"),
        (Message::WakeUp, "FA FF 3E 00 C3"),
        (Message::WakeUpAck, "FA FF 3F 00 C2"),
        (Message::Reset, "FA FF 40 00 C1"),
        (
            Message::Error {
                code: ErrorCode::InvalidMessage,
                detail: &[],
            },
            "FA FF 42 01 04 BA",
        ),
    ];
    for (msg, bytes) in cases {
        let bytes = hex(bytes);
        assert_eq!(encode(&msg), bytes, "{msg:?}");
        assert_eq!(decode(&bytes), msg);
    }
}

#[test]
fn device_id_reply_has_u32_be_and_checksum() {
    let id = 0x0370_1234u32;
    let msg = Message::DeviceId(id);
    let bytes = encode(&msg);
    assert_eq!(&bytes[..4], &[0xFA, 0xFF, 0x01, 0x04]);
    assert_eq!(&bytes[4..8], &id.to_be_bytes());
    // Independent checksum: sum of BID..CS is 0 mod 256.
    let sum: u32 = bytes[1..].iter().map(|&b| u32::from(b)).sum();
    assert_eq!(sum % 256, 0);
    assert_eq!(decode(&bytes), msg);
}

#[test]
fn vector_a_decodes_to_reference_values() {
    let bytes = hex(VECTOR_A);
    let Message::MtData2(data) = decode(&bytes) else {
        panic!("not MTData2")
    };
    let items: Vec<Item<'_>> = data.items().map(Result::unwrap).collect();
    assert_eq!(items.len(), 5);
    assert_eq!(items[0], Item::PacketCounter(57285));
    assert_eq!(items[1], Item::SampleTimeFine(4_562_336));
    let Item::Acceleration(acc) = items[2] else {
        panic!("{:?}", items[2])
    };
    assert_eq!(acc.precision, Precision::F32);
    assert_eq!(acc.frame, CoordinateFrame::Enu);
    for (v, r) in acc.values.iter().zip([-0.430870, 0.830554, 9.795761]) {
        assert_printed(*v, r, 6);
    }
    let Item::RateOfTurn(gyr) = items[3] else {
        panic!("{:?}", items[3])
    };
    for (v, r) in gyr.values.iter().zip([-0.0051990, 0.0042826, -0.0039428]) {
        assert_printed(*v, r, 7);
    }
    assert_eq!(items[4], Item::StatusWord(0x0000_0081));
}

#[test]
fn vector_a_encodes_from_its_values() {
    // The f32 values exactly as on the wire (decoded above to the printed precision).
    let f = |b: u32| f64::from(f32::from_bits(b));
    let items = [
        Item::PacketCounter(57285),
        Item::SampleTimeFine(4_562_336),
        Item::Acceleration(Floats::f32_enu([
            f(0xBEDC9AFA),
            f(0x3F549F37),
            f(0x411CBB70),
        ])),
        Item::RateOfTurn(Floats::f32_enu([
            f(0xBBAA5C80),
            f(0x3B8C5501),
            f(0xBB813300),
        ])),
        Item::StatusWord(0x81),
    ];
    let mut buf = [0u8; 128];
    let n = encode_mtdata2(&items, &mut buf).unwrap();
    assert_eq!(&buf[..n], hex(VECTOR_A).as_slice());
}

#[test]
fn vector_b_both_directions() {
    let bytes = hex(VECTOR_B);
    let Message::MtData2(data) = decode(&bytes) else {
        panic!("not MTData2")
    };
    let items: Vec<Item<'_>> = data.items().map(Result::unwrap).collect();
    assert_eq!(items.len(), 4);
    assert_eq!(items[0], Item::PacketCounter(18050));
    assert_eq!(items[1], Item::SampleTimeFine(29_686_846));
    let Item::Quaternion(q) = items[2] else {
        panic!("{:?}", items[2])
    };
    for (v, r) in q
        .values
        .iter()
        .zip([0.944556, -0.323088, 0.013747, -0.056913])
    {
        assert_printed(*v, r, 6);
    }
    assert_eq!(items[3], Item::StatusWord(0x0040_0003));

    let mut buf = [0u8; 128];
    let n = encode_mtdata2(&items, &mut buf).unwrap();
    assert_eq!(&buf[..n], bytes.as_slice());
}

fn vector_c_settings() -> OutputConfiguration {
    OutputConfiguration::from_settings(&[
        OutputSetting::new(0x1020, 0xFFFF),
        OutputSetting::new(0x1060, 0xFFFF),
        OutputSetting::new(0x2010, 100),
        OutputSetting::new(0x4020, 400),
        OutputSetting::new(0x8020, 400),
        OutputSetting::new(0xC020, 100),
        OutputSetting::new(0xE020, 0xFFFF),
        OutputSetting::new(0x5042, 100),
        OutputSetting::new(0x5022, 100),
        OutputSetting::new(0xD012, 100),
    ])
    .unwrap()
}

#[test]
fn vector_c_set_output_configuration_both_directions() {
    let bytes = hex(VECTOR_C);
    let msg = Message::SetOutputConfiguration(vector_c_settings());
    assert_eq!(encode(&msg), bytes);
    let decoded = decode(&bytes);
    assert_eq!(decoded, msg);
    let Message::SetOutputConfiguration(cfg) = decoded else {
        unreachable!()
    };
    assert_eq!(cfg.settings()[0].rate, OutputRate::EveryPacket);
    assert_eq!(cfg.settings()[3].rate, OutputRate::Hz(400));
    assert_eq!(cfg.settings()[7].xdi.precision(), Precision::Fp1632);
}

#[test]
fn vector_c_ack_is_same_bytes_with_mid_c1_and_checksum_72() {
    let mut ack = hex(VECTOR_C);
    ack[2] = 0xC1;
    let last = ack.len() - 1;
    ack[last] = 0x72;
    let msg = Message::OutputConfiguration(vector_c_settings());
    assert_eq!(encode(&msg), ack);
    assert_eq!(decode(&ack), msg);
}

#[test]
fn fp16_32_example_both_directions() {
    let bytes = [0xC3, 0x6A, 0x0B, 0x00, 0xFF, 0xFF];
    let v = Precision::Fp1632.read(&bytes).unwrap();
    assert_printed(v, -0.2366632, 7);
    // Exact value: -1 + 0xC36A0B00 / 2^32.
    assert_eq!(v, -1.0 + f64::from(0xC36A0B00u32) / 4_294_967_296.0);

    let item = Item::AltitudeEllipsoid(Floats::new([v], Precision::Fp1632, CoordinateFrame::Enu));
    let mut buf = [0u8; 16];
    let n = item.encode(&mut buf).unwrap();
    assert_eq!(
        &buf[..n],
        &[0x50, 0x22, 0x06, 0xC3, 0x6A, 0x0B, 0x00, 0xFF, 0xFF]
    );
}

#[test]
fn checksum_of_reference_vectors_sums_to_zero() {
    for v in [VECTOR_A, VECTOR_B, VECTOR_C, "FA FF 42 01 04 BA"] {
        let b = hex(v);
        assert_eq!(checksum(&b[1..b.len() - 1]), b[b.len() - 1]);
    }
}

#[test]
fn extended_length_frame_layout() {
    let payload: Vec<u8> = (0..300u32).map(|i| (i * 7) as u8).collect();
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = encode_frame(0x36, &payload, &mut buf).unwrap();
    assert_eq!(n, 6 + 300 + 1);
    assert_eq!(&buf[..6], &[0xFA, 0xFF, 0x36, 0xFF, 0x01, 0x2C]);
    let sum: u32 = buf[1..n].iter().map(|&b| u32::from(b)).sum();
    assert_eq!(sum % 256, 0);
    let frame = Frame::parse(&buf[..n]).unwrap();
    assert!(frame.is_extended());
    assert_eq!(frame.payload(), payload.as_slice());

    // 254 bytes is the largest standard length; 255 needs the extended one.
    assert_eq!(frame_len(MAX_STANDARD_PAYLOAD_LEN), 4 + 254 + 1);
    assert_eq!(frame_len(255), 6 + 255 + 1);
    assert_eq!(
        encode_frame(0x36, &[0; MAX_PAYLOAD_LEN + 1], &mut [0; 4096]),
        Err(EncodeError::PayloadTooLong {
            len: MAX_PAYLOAD_LEN + 1
        })
    );
}

#[test]
fn frame_parse_errors_are_typed() {
    assert_eq!(
        Frame::parse(&hex("FA FF 30 00 D2")),
        Err(FrameError::BadChecksum {
            expected: 0xD1,
            received: 0xD2
        })
    );
    assert_eq!(
        Frame::parse(&hex("FB FF 30 00 D1")),
        Err(FrameError::BadPreamble(0xFB))
    );
    assert_eq!(
        Frame::parse(&hex("FA 01 30 00 D1")),
        Err(FrameError::BadBusId(0x01))
    );
    assert!(matches!(
        Frame::parse(&hex("FA FF 30 02 00")),
        Err(FrameError::Truncated { .. })
    ));
    assert_eq!(
        Frame::parse(&hex("FA FF 30 00 D1 00")),
        Err(FrameError::TrailingBytes(1))
    );
    assert_eq!(
        Frame::parse(&hex("FA FF 36 FF 08 01 00")),
        Err(FrameError::TooLong(0x0801))
    );
    assert_eq!(
        encode_frame(0x30, &[], &mut [0; 4]),
        Err(EncodeError::BufferTooSmall {
            needed: 5,
            available: 4
        })
    );
}
