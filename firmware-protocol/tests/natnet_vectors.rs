//! NatNet byte vectors written by hand from the published format (the NatNet SDK's
//! depacketization sample: field order, sizes and version gates), decoded with the crate's
//! decoders; and the crate's encoders checked against the same layouts.

use dyret_firmware_protocol::natnet::{
    encode_connect, encode_frame, encode_model_defs, encode_server_info, message, ConnectRequest,
    Description, FrameContent, FrameOfData, ModelDefs, NatNetError, Packet, RigidBody,
    RigidBodyDescription, ServerInfo, Version,
};

/// A NatNet 3.0 frame of data, byte by byte: one marker set with one marker, one legacy
/// marker, one tracked rigid body, no skeleton, one labelled marker, no force plate or device.
#[rustfmt::skip]
const FRAME_3_0: [u8; 177] = [
    0x07, 0x00, 0xAD, 0x00,                         // NAT_FRAMEOFDATA, 173 payload bytes
    0xD2, 0x04, 0x00, 0x00,                         // frame number 1234
    0x01, 0x00, 0x00, 0x00,                         // 1 marker set
    b'm', b's', 0x00,                               //   "ms"
    0x01, 0x00, 0x00, 0x00,                         //   1 marker
    0x00, 0x00, 0x80, 0x3F, 0x00, 0x00, 0x00, 0x3F, 0x00, 0x00, 0x00, 0xC0, // (1, 0.5, -2)
    0x01, 0x00, 0x00, 0x00,                         // 1 legacy marker
    0x00, 0x00, 0x80, 0x3E, 0x00, 0x00, 0x80, 0x3E, 0x00, 0x00, 0x80, 0x3E, // (0.25 ×3)
    0x01, 0x00, 0x00, 0x00,                         // 1 rigid body
    0x07, 0x00, 0x00, 0x00,                         //   id 7
    0x00, 0x00, 0x80, 0x3F, 0x00, 0x00, 0x00, 0x3F, 0x00, 0x00, 0x00, 0xC0, // (1, 0.5, -2)
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // qx 0, qy 0
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x80, 0x3F, // qz 0, qw 1
    0x00, 0x00, 0x80, 0x3E,                         //   mean error 0.25
    0x01, 0x00,                                     //   params: tracked
    0x00, 0x00, 0x00, 0x00,                         // 0 skeletons
    0x01, 0x00, 0x00, 0x00,                         // 1 labelled marker
    0x01, 0x00, 0x07, 0x00,                         //   id: model 7, marker 1
    0x00, 0x00, 0x00, 0x3F, 0x00, 0x00, 0x00, 0x3F, 0x00, 0x00, 0x00, 0x3F, // (0.5 ×3)
    0x00, 0x00, 0x80, 0x3E,                         //   size 0.25
    0x0A, 0x00,                                     //   params
    0x00, 0x00, 0x80, 0x3E,                         //   residual 0.25
    0x00, 0x00, 0x00, 0x00,                         // 0 force plates
    0x00, 0x00, 0x00, 0x00,                         // 0 devices
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // timecode, subframe
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x29, 0x40, // timestamp 12.5 s
    0xE8, 0x03, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // mid-exposure 1000 ticks
    0xDC, 0x05, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // data received 1500
    0xB8, 0x0B, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // transmitted 3000
    0x02, 0x00,                                     // params: models changed
    0x00, 0x00, 0x00, 0x00,                         // end of data
];

/// A little-endian byte builder for the longer vectors (each field written as the format lays
/// it out, independently of the crate's encoders).
#[derive(Default)]
struct B(Vec<u8>);

impl B {
    fn i32(&mut self, v: i32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u32(&mut self, v: u32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn i16(&mut self, v: i16) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u64(&mut self, v: u64) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn f32s(&mut self, v: &[f32]) -> &mut Self {
        for x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
        self
    }
    fn f64(&mut self, v: f64) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn cstr(&mut self, s: &str) -> &mut Self {
        self.0.extend_from_slice(s.as_bytes());
        self.0.push(0);
        self
    }
    /// A 4.1 section: count, byte size of what `body` writes, then it.
    fn section(&mut self, count: i32, body: impl FnOnce(&mut B)) -> &mut Self {
        let mut inner = B::default();
        body(&mut inner);
        self.i32(count).i32(inner.0.len() as i32);
        self.0.extend_from_slice(&inner.0);
        self
    }
    /// A 4.1 description: type, byte size of its body, then it.
    fn description(&mut self, kind: i32, body: impl FnOnce(&mut B)) -> &mut Self {
        let mut inner = B::default();
        body(&mut inner);
        self.i32(kind).i32(inner.0.len() as i32);
        self.0.extend_from_slice(&inner.0);
        self
    }
    fn message(&self, id: u16) -> Vec<u8> {
        let mut m = id.to_le_bytes().to_vec();
        m.extend_from_slice(&(self.0.len() as u16).to_le_bytes());
        m.extend_from_slice(&self.0);
        m
    }
}

fn rigid_body(b: &mut B, id: i32, pos: [f32; 3], quat: [f32; 4], params: i16) {
    b.i32(id).f32s(&pos).f32s(&quat).f32s(&[0.0005]).i16(params);
}

const S: f32 = std::f32::consts::FRAC_1_SQRT_2;

/// A NatNet 4.1 frame: every section present with a byte size after its count, the asset
/// section, precision timestamps; two rigid bodies (the second untracked).
fn frame_4_1() -> Vec<u8> {
    let mut b = B::default();
    b.i32(77_001);
    b.section(1, |s| {
        s.cstr("all").i32(2).f32s(&[0.1, 0.2, 0.3, 0.4, 0.5, 0.6]);
    });
    b.section(0, |_| {});
    b.section(2, |s| {
        rigid_body(s, 3, [0.5, 0.3, -1.25], [0.0, S, 0.0, S], 1);
        rigid_body(s, 9, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], 0);
    });
    b.section(1, |s| {
        s.i32(1).i32(2);
        rigid_body(s, 0x0001_0001, [1.0, 1.0, 1.0], [0.0, 0.0, 0.0, 1.0], 1);
        rigid_body(s, 0x0001_0002, [1.0, 1.5, 1.0], [0.0, 0.0, 0.0, 1.0], 1);
    });
    b.section(1, |s| {
        s.i32(40).i32(1);
        rigid_body(s, 41, [2.0, 0.0, 2.0], [0.0, 0.0, 0.0, 1.0], 1);
        s.i32(1)
            .i32(5)
            .f32s(&[2.0, 0.1, 2.0, 0.014])
            .i16(0x20)
            .f32s(&[0.0001]);
    });
    b.section(1, |s| {
        s.i32(0x0003_0001)
            .f32s(&[0.5, 0.3, -1.2, 0.014])
            .i16(0x0A)
            .f32s(&[0.0002]);
    });
    b.section(1, |s| {
        s.i32(1).i32(2).i32(3).f32s(&[1.0, 2.0, 3.0]).i32(0);
    });
    b.section(1, |s| {
        s.i32(2).i32(1).i32(2).f32s(&[0.25, 0.5]);
    });
    b.u32(0x0102_0304).u32(0);
    b.f64(3600.25);
    b.u64(1_000_000).u64(1_002_000).u64(1_004_500);
    b.u32(1_700_000_000).u32(0x8000_0000);
    b.i16(0x01).i32(0);
    b.message(message::FRAME_OF_DATA)
}

#[test]
fn a_natnet_3_0_frame_decodes_field_by_field() {
    let p = Packet::parse(&FRAME_3_0).unwrap();
    assert_eq!(p.id, message::FRAME_OF_DATA);
    assert_eq!(p.payload.len(), 173);
    let f = FrameOfData::from_packet(&p, Version::new(3, 0)).unwrap();
    assert_eq!(f.frame_number, 1234);
    assert_eq!(f.rigid_body_count(), 1);
    let b = f.rigid_body(7).unwrap();
    assert_eq!(b.position, [1.0, 0.5, -2.0]);
    assert_eq!(b.orientation, [0.0, 0.0, 0.0, 1.0]);
    assert_eq!(b.mean_error, 0.25);
    assert!(b.tracking_valid());
    assert_eq!(f.timestamp_s, 12.5);
    assert_eq!(
        (
            f.mid_exposure_ticks,
            f.data_received_ticks,
            f.transmit_ticks
        ),
        (1000, 1500, 3000)
    );
    assert_eq!(f.precision_timestamp, None);
    assert!(f.models_changed());
    assert_eq!(f.server_latency_s(1000), Some(2.0));
    // The same bytes are a 3.1 frame (no wire difference) but not a 4.1 one.
    assert_eq!(FrameOfData::parse(p.payload, Version::new(3, 1)), Ok(f));
    assert!(FrameOfData::parse(p.payload, Version::new(4, 1)).is_err());
}

#[test]
fn a_natnet_4_1_frame_with_every_section_decodes() {
    let bytes = frame_4_1();
    let p = Packet::parse(&bytes).unwrap();
    let f = FrameOfData::from_packet(&p, Version::new(4, 1)).unwrap();
    assert_eq!(f.frame_number, 77_001);
    let bodies: Vec<RigidBody> = f.rigid_bodies().collect();
    assert_eq!(bodies.len(), 2);
    assert_eq!(bodies[0].id, 3);
    assert_eq!(bodies[0].position, [0.5, 0.3, -1.25]);
    assert_eq!(bodies[0].orientation, [0.0, S, 0.0, S]);
    assert!(bodies[0].tracking_valid());
    assert!(!bodies[1].tracking_valid());
    assert_eq!(f.timestamp_s, 3600.25);
    assert_eq!(f.precision_timestamp, Some((1_700_000_000, 0x8000_0000)));
    assert_eq!(f.params, 1);
    assert!(!f.models_changed());
    assert!((f.server_latency_s(1_000_000).unwrap() - 0.0045).abs() < 1e-12);
    // Read as 4.0 (no sizes, no assets), the bytes do not fit.
    assert!(FrameOfData::parse(p.payload, Version::new(4, 0)).is_err());
}

#[test]
fn a_natnet_4_1_section_size_that_lies_is_refused() {
    let mut bytes = frame_4_1();
    // The marker sets' size follows the frame number and the count: bytes 12..16.
    let declared = i32::from_le_bytes(bytes[12..16].try_into().unwrap());
    bytes[12..16].copy_from_slice(&(declared + 4).to_le_bytes());
    let p = Packet::parse(&bytes).unwrap();
    assert!(matches!(
        FrameOfData::parse(p.payload, Version::new(4, 1)),
        Err(NatNetError::SizeMismatch {
            what: "marker sets",
            ..
        })
    ));
}

#[test]
fn every_truncation_of_a_frame_is_a_typed_error() {
    for (bytes, v) in [
        (FRAME_3_0.to_vec(), Version::new(3, 0)),
        (frame_4_1(), Version::new(4, 1)),
    ] {
        let payload = &bytes[4..];
        for n in 0..payload.len() {
            let e = FrameOfData::parse(&payload[..n], v).expect_err("truncated");
            assert!(
                matches!(
                    e,
                    NatNetError::Truncated { .. }
                        | NatNetError::BadCount { .. }
                        | NatNetError::Unterminated { .. }
                        | NatNetError::SizeMismatch { .. }
                ),
                "{n}: {e:?}"
            );
        }
        // And a datagram shorter than its header says.
        assert!(matches!(
            Packet::parse(&bytes[..bytes.len() - 1]),
            Err(NatNetError::Truncated { .. })
        ));
        // A byte too many in the payload.
        let mut long = payload.to_vec();
        long.push(0);
        assert_eq!(
            FrameOfData::parse(&long, v),
            Err(NatNetError::TrailingBytes { count: 1 })
        );
    }
}

#[test]
fn a_huge_count_is_refused_before_anything_is_read() {
    let mut bytes = FRAME_3_0;
    // The marker set count: 0x7FFF_FFFF sets cannot fit.
    bytes[8..12].copy_from_slice(&i32::MAX.to_le_bytes());
    let p = Packet::parse(&bytes).unwrap();
    assert_eq!(
        FrameOfData::parse(p.payload, Version::new(3, 0)),
        Err(NatNetError::BadCount {
            what: "marker sets",
            count: i32::MAX
        })
    );
    bytes[8..12].copy_from_slice(&(-1i32).to_le_bytes());
    let p = Packet::parse(&bytes).unwrap();
    assert!(matches!(
        FrameOfData::parse(p.payload, Version::new(3, 0)),
        Err(NatNetError::BadCount { count: -1, .. })
    ));
}

/// A rigid body description as the format lays it out at `v`.
fn rigid_body_description(b: &mut B, v: Version, name: &str, id: i32, markers: &[[f32; 3]]) {
    b.cstr(name).i32(id).i32(-1).f32s(&[0.0, 0.0, 0.0]);
    if v >= Version::new(4, 2) {
        b.f32s(&[0.0, 0.0, 0.0, 1.0]);
    }
    b.i32(markers.len() as i32);
    for m in markers {
        b.f32s(m);
    }
    for _ in markers {
        b.i32(0);
    }
    if v >= Version::new(4, 0) {
        for i in 0..markers.len() {
            b.cstr(&format!("Marker{}", i + 1));
        }
    }
}

const MARKERS: [[f32; 3]; 3] = [[0.05, 0.0, 0.02], [-0.05, 0.0, 0.02], [0.0, 0.06, 0.03]];

/// Model definitions at `v`: a marker set, two rigid bodies, a skeleton with one bone, a force
/// plate, a device, a camera, and at 4.1 an asset — each with 4.1's byte size.
fn model_defs(v: Version) -> Vec<u8> {
    let v41 = v >= Version::new(4, 1);
    let mut b = B::default();
    b.i32(if v41 { 8 } else { 7 });
    let put = |b: &mut B, kind: i32, body: &dyn Fn(&mut B)| {
        if v41 {
            b.description(kind, |d| body(d));
        } else {
            b.i32(kind);
            body(b);
        }
    };
    put(&mut b, 0, &|d| {
        d.cstr("DyRET").i32(2).cstr("Marker1").cstr("Marker2");
    });
    put(&mut b, 1, &|d| {
        rigid_body_description(d, v, "Wand", 2, &MARKERS[..2])
    });
    put(&mut b, 1, &|d| {
        rigid_body_description(d, v, "DyRET", 5, &MARKERS)
    });
    put(&mut b, 2, &|d| {
        d.cstr("Person").i32(11).i32(1);
        rigid_body_description(d, v, "Hip", 1, &MARKERS[..1]);
    });
    put(&mut b, 3, &|d| {
        d.i32(1).cstr("FP-1234").f32s(&[0.6, 0.4]).f32s(&[0.0; 3]);
        d.f32s(&[0.0; 144]).f32s(&[0.0; 12]).i32(1).i32(0);
        d.i32(2).cstr("Fz").cstr("Mx");
    });
    put(&mut b, 4, &|d| {
        d.i32(2)
            .cstr("NI-DAQ")
            .cstr("SN9")
            .i32(1)
            .i32(0)
            .i32(1)
            .cstr("ai0");
    });
    put(&mut b, 5, &|d| {
        d.cstr("Prime 13 #1")
            .f32s(&[1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0]);
    });
    if v41 {
        put(&mut b, 6, &|d| {
            d.cstr("Trained").i32(1).i32(30).i32(1);
            rigid_body_description(d, v, "Seg", 31, &MARKERS[..1]);
            d.i32(1)
                .cstr("M1")
                .i32(1)
                .f32s(&[0.0, 0.0, 0.0, 0.01])
                .i16(1);
        });
    }
    b.message(message::MODEL_DEF)
}

#[test]
fn model_definitions_decode_at_every_version() {
    for v in [
        Version::new(3, 0),
        Version::new(3, 1),
        Version::new(4, 0),
        Version::new(4, 1),
        Version::new(4, 2),
    ] {
        let bytes = model_defs(v);
        let p = Packet::parse(&bytes).unwrap();
        let defs = ModelDefs::from_packet(&p, v).unwrap_or_else(|e| panic!("{v:?}: {e}"));
        assert_eq!(defs.len(), if v >= Version::new(4, 1) { 8 } else { 7 });
        assert_eq!(defs.rigid_body_id(b"DyRET"), Some(5), "{v:?}");
        assert_eq!(defs.rigid_body_id(b"Wand"), Some(2));
        // The skeleton's bone is no top-level rigid body.
        assert_eq!(defs.rigid_body_id(b"Hip"), None);
        let kinds: Vec<&str> = defs
            .descriptions()
            .map(|d| match d {
                Description::MarkerSet { .. } => "marker set",
                Description::RigidBody(b) => {
                    assert_eq!(b.parent_id, -1);
                    "rigid body"
                }
                Description::Skeleton { id, .. } => {
                    assert_eq!(id, 11);
                    "skeleton"
                }
                Description::ForcePlate { .. } => "force plate",
                Description::Device { name, .. } => {
                    assert_eq!(name, b"NI-DAQ");
                    "device"
                }
                Description::Camera { .. } => "camera",
                Description::Asset { id, .. } => {
                    assert_eq!(id, 30);
                    "asset"
                }
                Description::Unknown { .. } => "unknown",
            })
            .collect();
        assert_eq!(
            kinds[..4],
            ["marker set", "rigid body", "rigid body", "skeleton"]
        );
        for n in 0..p.payload.len() {
            assert!(
                ModelDefs::parse(&p.payload[..n], v).is_err(),
                "{v:?} at {n}"
            );
        }
    }
}

#[test]
fn an_unknown_description_is_passed_over_by_its_size_from_4_1_and_refused_before() {
    let mut b = B::default();
    b.i32(2);
    b.description(42, |d| {
        d.u32(0xDEAD_BEEF).cstr("future");
    });
    b.description(1, |d| {
        rigid_body_description(d, Version::new(4, 1), "DyRET", 1, &MARKERS)
    });
    let bytes = b.message(message::MODEL_DEF);
    let p = Packet::parse(&bytes).unwrap();
    let defs = ModelDefs::from_packet(&p, Version::new(4, 1)).unwrap();
    assert!(matches!(
        defs.descriptions().next(),
        Some(Description::Unknown { kind: 42 })
    ));
    assert_eq!(defs.rigid_body_id(b"DyRET"), Some(1));
    let mut b = B::default();
    b.i32(1).i32(42).u32(0);
    let bytes = b.message(message::MODEL_DEF);
    let p = Packet::parse(&bytes).unwrap();
    assert_eq!(
        ModelDefs::from_packet(&p, Version::new(3, 0)),
        Err(NatNetError::UnknownDescription { kind: 42 })
    );
}

/// Motive's answer to a connect, as the format lays it out (279 payload bytes).
fn server_info(version: [u8; 4]) -> Vec<u8> {
    let mut b = B::default();
    b.0.extend_from_slice(b"Motive\0");
    // Junk after the name's NUL, as Motive sends.
    b.0.extend_from_slice(&[0xAA; 9]);
    b.0.resize(256, 0);
    b.0.extend_from_slice(&[3, 1, 0, 0]);
    b.0.extend_from_slice(&version);
    b.u64(10_000_000);
    b.0.extend_from_slice(&1511u16.to_le_bytes());
    b.0.push(1);
    b.0.extend_from_slice(&[239, 255, 42, 99]);
    b.message(message::SERVER_INFO)
}

#[test]
fn the_server_info_and_the_connect_request_decode_and_encode() {
    let bytes = server_info([4, 1, 0, 0]);
    assert_eq!(bytes.len(), 4 + 279);
    let p = Packet::parse(&bytes).unwrap();
    let info = ServerInfo::from_packet(&p).unwrap();
    assert_eq!(info.app_name, b"Motive");
    assert_eq!(info.app_version, [3, 1, 0, 0]);
    assert_eq!(info.natnet_version, Version::new(4, 1));
    assert_eq!(info.clock_frequency_hz, 10_000_000);
    assert_eq!(info.data_port, 1511);
    assert!(info.multicast);
    assert_eq!(info.multicast_group, [239, 255, 42, 99]);
    // The encoder writes the same layout (the name's junk aside).
    let mut out = [0u8; 400];
    let n = encode_server_info(&info, &mut out).unwrap();
    assert_eq!(n, bytes.len());
    assert_eq!(out[..4], bytes[..4]);
    assert_eq!(out[4 + 256..n], bytes[4 + 256..]);
    assert_eq!(
        ServerInfo::from_packet(&Packet::parse(&out[..n]).unwrap()),
        Ok(info)
    );

    // The client's connect: name, versions, "subscribed data only", the version it asks for.
    let n = encode_connect(b"dyret", Version::new(4, 1), Version::new(4, 1), &mut out).unwrap();
    assert_eq!(n, 4 + 273);
    assert_eq!(out[..4], [0x00, 0x00, 0x11, 0x01]);
    assert_eq!(&out[4..9], b"dyret");
    assert_eq!(out[4 + 264], 0);
    assert_eq!(out[4 + 265..4 + 269], [4, 1, 0, 0]);
    let c = ConnectRequest::from_packet(&Packet::parse(&out[..n]).unwrap()).unwrap();
    assert_eq!(c.client_name, b"dyret");
    assert_eq!(c.requested_version, Some(Version::new(4, 1)));
    // The SDK 3 sample's empty connect, and the Python sample's "Ping" with a stray NUL.
    let c = ConnectRequest::from_packet(&Packet::parse(&[0, 0, 0, 0]).unwrap()).unwrap();
    assert_eq!((c.client_name, c.requested_version), (&b""[..], None));
    let c = ConnectRequest::from_packet(&Packet::parse(b"\0\0\x05\0Ping\0\0").unwrap()).unwrap();
    assert_eq!(c.client_name, b"Ping");
}

#[test]
fn the_encoders_write_what_the_decoders_read_at_every_version() {
    let bodies = [
        RigidBody {
            id: 5,
            position: [0.25, 0.4, -1.0],
            orientation: [0.0, 0.38268343, 0.0, 0.9238795],
            mean_error: 0.0003,
            params: 1,
        },
        RigidBody {
            id: 6,
            position: [0.0; 3],
            orientation: [0.0, 0.0, 0.0, 1.0],
            mean_error: 0.0,
            params: 0,
        },
    ];
    let descriptions = [RigidBodyDescription {
        name: b"DyRET",
        id: 5,
        parent_id: -1,
        offset: [0.0; 3],
        markers: MARKERS.len(),
    }];
    for v in [
        Version::new(3, 0),
        Version::new(4, 0),
        Version::new(4, 1),
        Version::new(4, 2),
    ] {
        let mut out = vec![0u8; 2000];
        let content = FrameContent {
            frame_number: 42,
            rigid_bodies: &bodies,
            timestamp_s: 1.5,
            mid_exposure_ticks: 10,
            data_received_ticks: 20,
            transmit_ticks: 30,
            params: 0,
        };
        let n = encode_frame(&content, v, &mut out).unwrap();
        let p = Packet::parse(&out[..n]).unwrap();
        let f = FrameOfData::from_packet(&p, v).unwrap();
        assert_eq!(f.frame_number, 42);
        assert_eq!(f.rigid_bodies().collect::<Vec<_>>(), bodies);
        let n = encode_model_defs(&descriptions, &MARKERS, v, &mut out).unwrap();
        // Byte for byte the layout the hand-written vector has.
        let mut b = B::default();
        b.i32(1);
        if v >= Version::new(4, 1) {
            b.description(1, |d| rigid_body_description(d, v, "DyRET", 5, &MARKERS));
        } else {
            b.i32(1);
            rigid_body_description(&mut b, v, "DyRET", 5, &MARKERS);
        }
        assert_eq!(out[..n], b.message(message::MODEL_DEF)[..], "{v:?}");
        let defs = ModelDefs::from_packet(&Packet::parse(&out[..n]).unwrap(), v).unwrap();
        assert_eq!(
            defs.descriptions().next(),
            Some(Description::RigidBody(descriptions[0]))
        );
    }
    // Too small a buffer is an error, not a panic.
    assert!(matches!(
        encode_frame(
            &FrameContent {
                frame_number: 1,
                rigid_bodies: &bodies,
                timestamp_s: 0.0,
                mid_exposure_ticks: 0,
                data_received_ticks: 0,
                transmit_ticks: 0,
                params: 0
            },
            Version::new(4, 1),
            &mut [0u8; 50]
        ),
        Err(NatNetError::BufferTooSmall { .. })
    ));
}

#[test]
fn versions_outside_3_to_4_are_refused() {
    let p = Packet::parse(&FRAME_3_0).unwrap();
    for v in [Version::new(2, 10), Version::new(5, 0)] {
        assert_eq!(
            FrameOfData::parse(p.payload, v),
            Err(NatNetError::UnsupportedVersion {
                major: v.major,
                minor: v.minor
            })
        );
    }
}
