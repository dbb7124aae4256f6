//! Stream-decode throughput: a realistic Sync Read reply stream (13 devices at 1 Mbaud) and noisy input.
//!
//! Run: `cargo bench -p dyret-firmware-protocol --bench dynamixel_decode`. Criterion prints time per
//! iteration and MB/s; the packets/s figure is printed once per benchmark from a timed pass.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use dyret_firmware_protocol::control_table::{actuator_board, mx};
use dyret_firmware_protocol::dynamixel::{
    encode_status, encode_sync_read, Event, StatusError, StreamDecoder,
};
use std::hint::black_box;
use std::time::Instant;

/// One control tick on the bus: the Sync Read instruction, 12 servo replies (state block 124–146)
/// and the actuator board's reply (state block 128–174). Returns (bytes, packets).
fn tick(seed: u32) -> (Vec<u8>, usize) {
    let mut out = Vec::new();
    let mut buf = [0u8; 128];
    let ids: Vec<u8> = (0..12).collect();
    let n = encode_sync_read(&mut buf, mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &ids).unwrap();
    out.extend_from_slice(&buf[..n]);
    for id in 0..12u8 {
        let mut state = [0u8; mx::STATE_BLOCK_LEN as usize];
        for (i, b) in state.iter_mut().enumerate() {
            *b = (seed
                .wrapping_mul(2654435761)
                .wrapping_add(u32::from(id) * 31 + i as u32)
                >> 7) as u8;
        }
        // Present current -1 now and then: the stuffing case.
        if seed % 7 == u32::from(id) % 7 {
            state[2..4].copy_from_slice(&[0xFF, 0xFF]);
            state[4] = 0xFD;
        }
        let n = encode_status(&mut buf, id, StatusError::OK, &state).unwrap();
        out.extend_from_slice(&buf[..n]);
    }
    let board = [seed as u8; actuator_board::STATE_BLOCK_LEN as usize];
    let n = encode_status(
        &mut buf,
        actuator_board::DEFAULT_ID,
        StatusError::OK,
        &board,
    )
    .unwrap();
    out.extend_from_slice(&buf[..n]);
    (out, 14)
}

fn sync_read_stream() -> (Vec<u8>, usize) {
    let mut bytes = Vec::new();
    let mut packets = 0;
    for seed in 0..200 {
        let (b, p) = tick(seed);
        bytes.extend(b);
        packets += p;
    }
    (bytes, packets)
}

/// The same stream with 1 % of bytes flipped by a fixed xorshift sequence.
fn noisy_stream() -> (Vec<u8>, usize) {
    let (mut bytes, packets) = sync_read_stream();
    let mut x: u32 = 0x9E37_79B9;
    for b in bytes.iter_mut() {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        if x.is_multiple_of(100) {
            *b ^= (x >> 8) as u8 | 1;
        }
    }
    (bytes, packets)
}

/// Decodes in 64-byte chunks (a USB-serial read) and returns the packets found.
fn decode(bytes: &[u8]) -> u64 {
    let mut d = StreamDecoder::<1024>::new();
    let mut found = 0u64;
    for chunk in bytes.chunks(64) {
        d.feed(chunk, |e| {
            if let Event::Packet { packet, .. } = e {
                black_box(packet.params());
                found += 1;
            }
        });
    }
    found
}

fn report(name: &str, bytes: &[u8]) {
    let rounds = 50;
    let start = Instant::now();
    let mut packets = 0;
    for _ in 0..rounds {
        packets += decode(black_box(bytes));
    }
    let secs = start.elapsed().as_secs_f64();
    let mb_s = (bytes.len() * rounds) as f64 / secs / 1e6;
    let pkt_s = packets as f64 / secs;
    // At 1 Mbaud a byte takes 10 µs on the wire: 100 kB/s.
    println!(
        "{name}: {} bytes, {} packets per pass; {mb_s:.1} MB/s, {pkt_s:.0} packets/s ({:.0}x a saturated 1 Mbaud bus)",
        bytes.len(),
        packets / rounds as u64,
        mb_s * 1e6 / 100_000.0
    );
}

fn bench(c: &mut Criterion) {
    let (clean, clean_packets) = sync_read_stream();
    let (noisy, _) = noisy_stream();
    assert_eq!(decode(&clean), clean_packets as u64);
    report("sync_read_13_devices", &clean);
    report("noisy_1pct", &noisy);

    let mut group = c.benchmark_group("dynamixel_decode");
    group.throughput(Throughput::Bytes(clean.len() as u64));
    group.bench_function("sync_read_13_devices", |b| {
        b.iter(|| decode(black_box(&clean)))
    });
    group.throughput(Throughput::Bytes(noisy.len() as u64));
    group.bench_function("noisy_1pct", |b| b.iter(|| decode(black_box(&noisy))));
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
