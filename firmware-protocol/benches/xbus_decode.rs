//! Xbus decode throughput: a stream of 73-byte MTData2 frames (PacketCounter, SampleTimeFine,
//! Quaternion, Acceleration, RateOfTurn, StatusWord), clean and noisy, fed in 256-byte reads.
//! Reports bytes/s (MB/s, decimal) and frames/s for the framing layer alone and with every item decoded.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use dyret_firmware_protocol::xbus::{encode_mtdata2, Event, Floats, Item, Message, StreamDecoder};

const FRAMES: usize = 2000;
const READ_LEN: usize = 256;

/// Deterministic xorshift64 (no RNG dependency in the protocol crate).
struct XorShift(u64);

impl XorShift {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
}

fn frame(i: usize) -> Vec<u8> {
    let t = i as f64 * 0.01;
    let items = [
        Item::PacketCounter(i as u16),
        Item::SampleTimeFine((i * 100) as u32),
        Item::Quaternion(Floats::f32_enu([t.cos(), 0.0, 0.0, t.sin()])),
        Item::Acceleration(Floats::f32_enu([0.1 * t.sin(), 0.2, 9.81])),
        Item::RateOfTurn(Floats::f32_enu([0.01, -0.02, 0.03 * t.cos()])),
        Item::StatusWord(0x3),
    ];
    let mut buf = [0u8; 128];
    let n = encode_mtdata2(&items, &mut buf).unwrap();
    assert_eq!(n, 73);
    buf[..n].to_vec()
}

/// Clean: frames back to back. Noisy: ~5% of frames get a flipped byte, and random garbage (with stray
/// `FA FF` pairs) is inserted between ~10% of frames.
fn streams() -> (Vec<u8>, Vec<u8>) {
    let mut rng = XorShift(0x5eed_2026);
    let mut clean = Vec::new();
    let mut noisy = Vec::new();
    for i in 0..FRAMES {
        let f = frame(i);
        clean.extend_from_slice(&f);
        let mut g = f.clone();
        if rng.next().is_multiple_of(20) {
            let at = (rng.next() % 73) as usize;
            g[at] ^= 0x10;
        }
        if rng.next().is_multiple_of(10) {
            for _ in 0..rng.next() % 40 {
                noisy.push(rng.next() as u8);
            }
            noisy.extend_from_slice(&[0xFA, 0xFF, 0x36, 0x30]);
        }
        noisy.extend_from_slice(&g);
    }
    (clean, noisy)
}

/// Frames found, framing only.
fn frames_only(stream: &[u8]) -> usize {
    let mut dec = StreamDecoder::<4096>::new();
    let mut n = 0;
    for read in stream.chunks(READ_LEN) {
        dec.decode(read, &mut |ev| {
            n += usize::from(matches!(ev, Event::Frame { .. }))
        });
    }
    n
}

/// Items decoded, framing + message + every item.
fn full_decode(stream: &[u8]) -> usize {
    let mut dec = StreamDecoder::<4096>::new();
    let mut n = 0;
    for read in stream.chunks(READ_LEN) {
        dec.decode(read, &mut |ev| {
            if let Event::Frame { frame, .. } = ev {
                if let Ok(Message::MtData2(data)) = Message::decode(&frame) {
                    for item in data.items().flatten() {
                        black_box(item);
                        n += 1;
                    }
                }
            }
        });
    }
    n
}

fn bench(c: &mut Criterion) {
    let (clean, noisy) = streams();
    for (name, stream) in [("clean", &clean), ("noisy", &noisy)] {
        let frames = frames_only(stream);
        eprintln!(
            "xbus {name}: {} bytes, {frames} valid frames of {FRAMES}",
            stream.len()
        );
        let mut g = c.benchmark_group(format!("xbus_decode_{name}_bytes"));
        g.throughput(Throughput::BytesDecimal(stream.len() as u64));
        g.bench_function("frames", |b| b.iter(|| frames_only(black_box(stream))));
        g.bench_function("items", |b| b.iter(|| full_decode(black_box(stream))));
        g.finish();
        let mut g = c.benchmark_group(format!("xbus_decode_{name}_frames"));
        g.throughput(Throughput::Elements(frames as u64));
        g.bench_function("frames", |b| b.iter(|| frames_only(black_box(stream))));
        g.bench_function("items", |b| b.iter(|| full_decode(black_box(stream))));
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
