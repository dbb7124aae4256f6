//! Property tests of the NatNet decoders: any bytes, any truncation of a valid message, any
//! version — a typed error or a value, never a panic; and encoded frames decode to what was
//! encoded.

use dyret_firmware_protocol::natnet::{
    encode_frame, ConnectRequest, FrameContent, FrameOfData, ModelDefs, Packet, RigidBody,
    ServerInfo, Version,
};
use proptest::prelude::*;

fn versions() -> impl Strategy<Value = Version> {
    (0u8..7, 0u8..5).prop_map(|(a, b)| Version::new(a, b))
}

fn rigid_body() -> impl Strategy<Value = RigidBody> {
    (
        any::<i32>(),
        prop::array::uniform3(-10.0f32..10.0),
        prop::array::uniform4(-1.0f32..1.0),
        0.0f32..0.01,
        any::<i16>(),
    )
        .prop_map(
            |(id, position, orientation, mean_error, params)| RigidBody {
                id,
                position,
                orientation,
                mean_error,
                params,
            },
        )
}

proptest! {
    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..600), v in versions()) {
        let _ = Packet::parse(&bytes);
        let _ = FrameOfData::parse(&bytes, v).map(|f| f.rigid_bodies().count());
        let _ = ModelDefs::parse(&bytes, v).map(|d| d.descriptions().count());
        if let Ok(p) = Packet::parse(&bytes) {
            let _ = ServerInfo::from_packet(&p);
            let _ = ConnectRequest::from_packet(&p);
        }
    }

    #[test]
    fn encoded_frames_decode_and_their_truncations_are_errors(
        bodies in prop::collection::vec(rigid_body(), 0..6),
        frame_number in any::<i32>(),
        v in (3u8..5, 0u8..4).prop_map(|(a, b)| Version::new(a, b)),
        cut in any::<prop::sample::Index>(),
        flip in any::<(prop::sample::Index, u8)>(),
    ) {
        let mut out = vec![0u8; 4096];
        let content = FrameContent {
            frame_number,
            rigid_bodies: &bodies,
            timestamp_s: 1.0,
            mid_exposure_ticks: 1,
            data_received_ticks: 2,
            transmit_ticks: 3,
            params: 0,
        };
        let n = encode_frame(&content, v, &mut out).unwrap();
        let p = Packet::parse(&out[..n]).unwrap();
        let f = FrameOfData::from_packet(&p, v).unwrap();
        prop_assert_eq!(f.frame_number, frame_number);
        prop_assert_eq!(f.rigid_bodies().collect::<Vec<_>>(), bodies);
        let payload = p.payload;
        let cut = cut.index(payload.len());
        prop_assert!(FrameOfData::parse(&payload[..cut], v).is_err());
        // A flipped byte gives a frame or a typed error.
        let mut bad = payload.to_vec();
        let i = flip.0.index(bad.len());
        bad[i] ^= flip.1;
        let _ = FrameOfData::parse(&bad, v).map(|f| f.rigid_bodies().count());
    }
}
