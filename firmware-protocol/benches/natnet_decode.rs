//! NatNet frame decode throughput: a 4.1 frame of data with 8 rigid bodies (a small lab's
//! scene), checked from end to end and the robot's body looked up — what the daemon's client
//! does with every frame. Reports frames/s and bytes/s.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use dyret_firmware_protocol::natnet::{
    encode_frame, FrameContent, FrameOfData, Packet, RigidBody, Version,
};

fn frame(version: Version) -> Vec<u8> {
    let bodies: Vec<RigidBody> = (1..=8)
        .map(|id| RigidBody {
            id,
            position: [0.1 * id as f32, 0.4, -0.2],
            orientation: [0.0, 0.38268343, 0.0, 0.9238795],
            mean_error: 0.0002,
            params: 1,
        })
        .collect();
    let mut out = vec![0u8; 2048];
    let n = encode_frame(
        &FrameContent {
            frame_number: 123_456,
            rigid_bodies: &bodies,
            timestamp_s: 1234.5,
            mid_exposure_ticks: 1,
            data_received_ticks: 2,
            transmit_ticks: 3,
            params: 0,
        },
        version,
        &mut out,
    )
    .unwrap();
    out.truncate(n);
    out
}

fn bench(c: &mut Criterion) {
    for (name, v) in [
        ("natnet_3_0", Version::new(3, 0)),
        ("natnet_4_1", Version::new(4, 1)),
    ] {
        let bytes = frame(v);
        let mut g = c.benchmark_group(name);
        g.throughput(Throughput::Elements(1));
        g.bench_function("frame_and_body_lookup", |b| {
            b.iter(|| {
                let p = Packet::parse(black_box(&bytes)).unwrap();
                let f = FrameOfData::from_packet(&p, v).unwrap();
                black_box(f.rigid_body(5))
            });
        });
        g.throughput(Throughput::Bytes(bytes.len() as u64));
        g.bench_function("bytes", |b| {
            b.iter(|| {
                FrameOfData::parse(black_box(&bytes[4..]), v)
                    .unwrap()
                    .frame_number
            });
        });
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
