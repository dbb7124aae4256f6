//! MTData2 items in every precision and frame: encode → decode round trips, raw items, errors.

use dyret_firmware_protocol::xbus::mtdata2::Layout;
use dyret_firmware_protocol::xbus::*;
use proptest::prelude::*;

/// Owned description of an item (proptest needs 'static values).
#[derive(Debug, Clone)]
enum Spec {
    Known {
        ty: DataType,
        precision: Precision,
        frame: CoordinateFrame,
        values: Vec<f64>,
        int: u64,
        bytes: [u8; 12],
    },
    Raw {
        xdi: u16,
        data: Vec<u8>,
    },
}

fn value_in(p: Precision) -> BoxedStrategy<f64> {
    match p {
        Precision::F32 => any::<f32>()
            .prop_filter("finite", |v| v.is_finite())
            .prop_map(f64::from)
            .boxed(),
        Precision::Fp1220 => any::<i32>()
            .prop_map(|r| f64::from(r) / 1_048_576.0)
            .boxed(),
        Precision::Fp1632 => (-(1i64 << 47)..(1i64 << 47))
            .prop_map(|r| r as f64 / 4_294_967_296.0)
            .boxed(),
        Precision::F64 => any::<f64>()
            .prop_filter("finite", |v| v.is_finite())
            .boxed(),
    }
}

fn spec() -> impl Strategy<Value = Spec> {
    let known = (
        proptest::sample::select(DataType::ALL),
        proptest::sample::select(&Precision::ALL[..]),
        proptest::sample::select(&CoordinateFrame::ALL[..]),
    )
        .prop_flat_map(|(ty, precision, frame)| {
            let n = match ty.layout() {
                Layout::Floats(n) => n,
                Layout::Fixed(_) => 0,
            };
            (
                proptest::collection::vec(value_in(precision), n),
                any::<u64>(),
                any::<[u8; 12]>(),
            )
                .prop_map(move |(values, int, bytes)| Spec::Known {
                    ty,
                    precision,
                    frame,
                    values,
                    int,
                    bytes,
                })
        });
    // Unknown XDIs: type ids no known type uses (group 0x7000 is GNSS, here with an unused type).
    let raw = (0u16..16, proptest::collection::vec(any::<u8>(), 0..40)).prop_map(|(lo, data)| {
        Spec::Raw {
            xdi: 0x70F0 | lo,
            data,
        }
    });
    prop_oneof![4 => known, 1 => raw]
}

fn to_item(s: &Spec) -> Item<'_> {
    match s {
        Spec::Raw { xdi, data } => Item::Raw {
            xdi: Xdi(*xdi),
            data,
        },
        Spec::Known {
            ty,
            precision,
            frame,
            values,
            int,
            bytes,
        } => {
            macro_rules! fl {
                ($k:literal, $v:ident) => {{
                    let mut a = [0.0; $k];
                    a.copy_from_slice(values);
                    Item::$v(Floats::new(a, *precision, *frame))
                }};
            }
            match ty {
                DataType::Temperature => fl!(1, Temperature),
                DataType::UtcTime => Item::UtcTime(UtcTime {
                    nanoseconds: u32::from_be_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]),
                    year: u16::from_be_bytes([bytes[4], bytes[5]]),
                    month: bytes[6],
                    day: bytes[7],
                    hour: bytes[8],
                    minute: bytes[9],
                    second: bytes[10],
                    flags: bytes[11],
                }),
                DataType::PacketCounter => Item::PacketCounter(*int as u16),
                DataType::SampleTimeFine => Item::SampleTimeFine(*int as u32),
                DataType::SampleTimeCoarse => Item::SampleTimeCoarse(*int as u32),
                DataType::Quaternion => fl!(4, Quaternion),
                DataType::RotationMatrix => fl!(9, RotationMatrix),
                DataType::EulerAngles => fl!(3, EulerAngles),
                DataType::BaroPressure => Item::BaroPressure(*int as u32),
                DataType::DeltaV => fl!(3, DeltaV),
                DataType::Acceleration => fl!(3, Acceleration),
                DataType::FreeAcceleration => fl!(3, FreeAcceleration),
                DataType::AltitudeEllipsoid => fl!(1, AltitudeEllipsoid),
                DataType::PositionEcef => fl!(3, PositionEcef),
                DataType::LatLon => fl!(2, LatLon),
                DataType::RateOfTurn => fl!(3, RateOfTurn),
                DataType::DeltaQ => fl!(4, DeltaQ),
                DataType::MagneticField => fl!(3, MagneticField),
                DataType::VelocityXyz => fl!(3, VelocityXyz),
                DataType::StatusByte => Item::StatusByte(*int as u8),
                DataType::StatusWord => Item::StatusWord(*int as u32),
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eed_0003), ..ProptestConfig::default() })]

    #[test]
    fn item_lists_round_trip_in_every_precision(specs in proptest::collection::vec(spec(), 0..24)) {
        let items: Vec<Item<'_>> = specs.iter().map(to_item).collect();
        let mut buf = vec![0u8; MAX_FRAME_LEN];
        let n = encode_mtdata2(&items, &mut buf).unwrap();
        let frame = Frame::parse(&buf[..n]).unwrap();
        let Message::MtData2(data) = Message::decode(&frame).unwrap() else {
            panic!("not MTData2");
        };
        let decoded: Vec<Item<'_>> = data.items().map(Result::unwrap).collect();
        prop_assert_eq!(&decoded, &items);
        for (d, i) in decoded.iter().zip(&items) {
            prop_assert_eq!(d.xdi(), i.xdi());
        }
        // Re-encoding the decoded items gives the same bytes.
        let mut again = vec![0u8; MAX_FRAME_LEN];
        let m = encode_mtdata2(&decoded, &mut again).unwrap();
        prop_assert_eq!(&again[..m], &buf[..n]);
    }

    #[test]
    fn any_payload_parses_or_fails_typed(payload in proptest::collection::vec(any::<u8>(), 0..300)) {
        if let Ok(data) = MtData2::parse(&payload) {
            let total: usize = data.raw_items().map(|r| 3 + r.data.len()).sum();
            prop_assert_eq!(total, payload.len());
            for item in data.items() {
                match item {
                    Ok(item) => prop_assert_eq!(item.encoded_len(), 3 + item.data_len()),
                    Err(ItemError::BadSize { expected, received, .. }) => prop_assert_ne!(expected, received),
                }
            }
        }
    }
}

#[test]
fn xdi_bits_select_precision_and_frame() {
    let x = Xdi(0x4026);
    assert_eq!(x.type_id(), 0x4020);
    assert_eq!(x.precision(), Precision::Fp1632);
    assert_eq!(x.frame(), Some(CoordinateFrame::Ned));
    assert_eq!(x.data_type(), Some(DataType::Acceleration));
    assert_eq!(Xdi(0x2019).frame(), Some(CoordinateFrame::Nwu));
    assert_eq!(Xdi(0x2019).precision(), Precision::Fp1220);
    // Reserved frame bits and format bits on integer items leave the item raw.
    assert_eq!(Xdi(0x402C).data_type(), None);
    assert_eq!(Xdi(0x1021).data_type(), None);
    assert_eq!(Xdi(0x1720).data_type(), None);
}

#[test]
fn item_sizes_match_the_reference_table() {
    let table: [(u16, usize); 16] = [
        (0x0810, 4),
        (0x1010, 12),
        (0x1020, 2),
        (0x1060, 4),
        (0x1070, 4),
        (0x2010, 16),
        (0x2020, 36),
        (0x2030, 12),
        (0x4010, 12),
        (0x4020, 12),
        (0x4030, 12),
        (0x8020, 12),
        (0x8030, 16),
        (0xC020, 12),
        (0xE010, 1),
        (0xE020, 4),
    ];
    for (xdi, size) in table {
        let ty = Xdi(xdi).data_type().unwrap();
        assert_eq!(ty.data_len(Precision::F32), size, "{xdi:04X}");
    }
    // f64 doubles a float item, fp16.32 takes 6 bytes per component.
    assert_eq!(DataType::Quaternion.data_len(Precision::F64), 32);
    assert_eq!(DataType::Quaternion.data_len(Precision::Fp1632), 24);
    assert_eq!(DataType::Quaternion.data_len(Precision::Fp1220), 16);
}

#[test]
fn each_precision_decodes_a_known_value() {
    // 1.5 and -2.25 in each wire format, built by hand.
    let cases: [(Precision, Vec<u8>); 4] = [
        (
            Precision::F32,
            [1.5f32.to_be_bytes(), (-2.25f32).to_be_bytes()].concat(),
        ),
        (
            Precision::Fp1220,
            [(3i32 << 19).to_be_bytes(), (-(9i32 << 18)).to_be_bytes()].concat(),
        ),
        (
            Precision::Fp1632,
            vec![0x80, 0, 0, 0, 0x00, 0x01, 0xC0, 0, 0, 0, 0xFF, 0xFD],
        ),
        (
            Precision::F64,
            [1.5f64.to_be_bytes(), (-2.25f64).to_be_bytes()].concat(),
        ),
    ];
    for (p, data) in cases {
        let xdi = Xdi(0x5040 | p.bits());
        let Item::LatLon(f) = Item::decode(xdi, &data).unwrap() else {
            panic!("{p:?}")
        };
        assert_eq!(f.values, [1.5, -2.25], "{p:?}");
        let mut out = [0u8; 32];
        let n = Item::LatLon(f).encode(&mut out).unwrap();
        assert_eq!(&out[3..n], data.as_slice(), "{p:?}");
    }
}

#[test]
fn fixed_point_encoding_rounds_and_saturates() {
    let enc = |p: Precision, v: f64| {
        let mut out = [0u8; 16];
        let n = Item::Temperature(Floats::new([v], p, CoordinateFrame::Enu))
            .encode(&mut out)
            .unwrap();
        match Item::decode(Xdi(0x0810 | p.bits()), &out[3..n]).unwrap() {
            Item::Temperature(f) => f.values[0],
            other => panic!("{other:?}"),
        }
    };
    let value = |v: f64| v;
    // Nearest representable fp12.20 value.
    assert_eq!(
        value(enc(Precision::Fp1220, 0.1)),
        (0.1f64 * 1_048_576.0).round() / 1_048_576.0
    );
    assert_eq!(
        value(enc(Precision::Fp1220, 1e12)),
        f64::from(i32::MAX) / 1_048_576.0
    );
    assert_eq!(value(enc(Precision::Fp1632, -1e12)), -32768.0);
    assert_eq!(value(enc(Precision::Fp1632, f64::NAN)), 0.0);
}

#[test]
fn wrong_size_of_a_known_item_is_an_error_and_unknown_items_stay_raw() {
    let payload = [0x10, 0x20, 0x01, 0xAA, 0x12, 0x34, 0x02, 0xBE, 0xEF];
    let data = MtData2::parse(&payload).unwrap();
    let items: Vec<_> = data.items().collect();
    assert_eq!(
        items[0],
        Err(ItemError::BadSize {
            xdi: Xdi(0x1020),
            expected: 2,
            received: 1
        })
    );
    assert_eq!(
        items[1],
        Ok(Item::Raw {
            xdi: Xdi(0x1234),
            data: &[0xBE, 0xEF]
        })
    );
}
