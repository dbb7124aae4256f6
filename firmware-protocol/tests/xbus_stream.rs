//! Stream decoder: resync rules, bounded memory, chunking invariance, against a brute-force reference.

use dyret_firmware_protocol::xbus::stream::DEFAULT_CAPACITY;
use dyret_firmware_protocol::xbus::*;
use proptest::prelude::*;

/// Frames (offset, bytes) and dropped spans (offset, reason, length) from one decode run.
#[derive(Debug, Default, PartialEq)]
struct Run {
    frames: Vec<(u64, Vec<u8>)>,
    dropped: Vec<(u64, DropReason, usize)>,
}

/// Decodes `chunks` with a decoder of capacity N, checking bounds after every chunk; finishes at the end.
fn run_chunks<const N: usize>(dec: &mut StreamDecoder<N>, chunks: &[&[u8]], finish: bool) -> Run {
    let mut run = Run::default();
    let mut pushed = dec.stream_offset();
    let on = |ev: Event<'_>, run: &mut Run| match ev {
        Event::Frame { offset, frame } => run.frames.push((offset, frame.bytes().to_vec())),
        Event::Dropped(d) => run.dropped.push((d.offset, d.reason, d.bytes.len())),
    };
    for chunk in chunks {
        dec.decode(chunk, &mut |ev| on(ev, &mut run));
        pushed += chunk.len() as u64;
        // Bounded: after draining, at most one incomplete candidate frame is held.
        assert!(dec.buffered() < frame_len(dec.max_payload_len()));
        let s = dec.stats();
        assert_eq!(
            s.frame_bytes + s.dropped_bytes() + dec.buffered() as u64,
            pushed
        );
    }
    if finish {
        dec.decode_finish(&mut |ev| on(ev, &mut run));
        assert_eq!(dec.buffered(), 0);
    }
    run
}

fn decode_all(bytes: &[u8], chunk: usize) -> Run {
    let mut dec = StreamDecoder::<DEFAULT_CAPACITY>::new();
    let chunks: Vec<&[u8]> = bytes.chunks(chunk.max(1)).collect();
    run_chunks(&mut dec, &chunks, true)
}

/// The reference semantics written the obvious, non-incremental way: at each position, a frame if a
/// whole, checksum-valid frame with a length within the cap starts there, else skip one byte.
fn reference_frames(bytes: &[u8], max_payload: usize) -> Vec<(u64, Vec<u8>)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        if let Some(n) = valid_frame_at(bytes, i, max_payload) {
            out.push((i as u64, bytes[i..i + n].to_vec()));
            i += n;
        } else {
            i += 1;
        }
    }
    out
}

fn valid_frame_at(bytes: &[u8], i: usize, max_payload: usize) -> Option<usize> {
    let b = &bytes[i..];
    if b.len() < 5 || b[0] != 0xFA || b[1] != 0xFF {
        return None;
    }
    let (hdr, len) = if b[3] == 0xFF {
        (6, usize::from(u16::from_be_bytes([*b.get(4)?, *b.get(5)?])))
    } else {
        (4, usize::from(b[3]))
    };
    let total = hdr + len + 1;
    if len > max_payload || b.len() < total {
        return None;
    }
    let sum: u32 = b[1..total].iter().map(|&x| u32::from(x)).sum();
    sum.is_multiple_of(256).then_some(total)
}

fn frame_bytes(mid: u8, payload: &[u8]) -> Vec<u8> {
    let mut buf = vec![0u8; MAX_FRAME_LEN];
    let n = encode_frame(mid, payload, &mut buf).unwrap();
    buf.truncate(n);
    buf
}

/// Garbage rich in things that look like frame starts.
fn noisy_garbage() -> impl Strategy<Value = Vec<u8>> {
    let token = prop_oneof![
        4 => any::<u8>().prop_map(|b| vec![b]),
        1 => Just(vec![0xFA]),
        1 => Just(vec![0xFA, 0xFF]),
        1 => (any::<u8>(), 0u8..60).prop_map(|(mid, len)| vec![0xFA, 0xFF, mid, len]),
        1 => (any::<u8>(), 0u16..400).prop_map(|(mid, len)| {
            let [hi, lo] = len.to_be_bytes();
            vec![0xFA, 0xFF, mid, 0xFF, hi, lo]
        }),
    ];
    proptest::collection::vec(token, 0..40).prop_map(|t| t.concat())
}

fn frame_strategy() -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![
        3 => (any::<u8>(), proptest::collection::vec(any::<u8>(), 0..80)),
        1 => (any::<u8>(), proptest::collection::vec(any::<u8>(), 250..600)),
    ]
    .prop_map(|(mid, payload)| frame_bytes(mid, &payload))
}

#[test]
fn a_frame_inside_a_rejected_false_frame_is_not_lost() {
    // A false header announcing 40 bytes, then a real frame inside those 40 bytes.
    let real = frame_bytes(0x31, &[]);
    let mut stream = vec![0xFA, 0xFF, 0x36, 40, 0x01, 0x02];
    stream.extend_from_slice(&real);
    stream.extend_from_slice(&[0x55; 40]);
    let run = decode_all(&stream, 1);
    assert_eq!(run.frames, vec![(6, real.clone())]);
    assert_eq!(run.dropped[0], (0, DropReason::BadChecksum, 1));
    // Every byte is accounted for: 1 preamble + 5 + 40 garbage bytes.
    let dropped: usize = run.dropped.iter().map(|d| d.2).sum();
    assert_eq!(dropped + real.len(), stream.len());
}

#[test]
fn a_too_long_false_length_is_rejected_without_waiting() {
    let real = frame_bytes(0x11, &[]);
    let mut stream = vec![0xFA, 0xFF, 0x36, 0xFF, 0xFF, 0xFF];
    stream.extend_from_slice(&real);
    let mut dec = StreamDecoder::<DEFAULT_CAPACITY>::new();
    let mut frames = Vec::new();
    let mut reasons = Vec::new();
    dec.decode(&stream, &mut |ev| match ev {
        Event::Frame { frame, .. } => frames.push(frame.bytes().to_vec()),
        Event::Dropped(d) => reasons.push(d.reason),
    });
    // No finish(): the frame came out without waiting for 64 KiB.
    assert_eq!(frames, vec![real]);
    assert_eq!(reasons[0], DropReason::TooLong);
    assert_eq!(dec.stats().events(DropReason::TooLong), 1);
}

#[test]
fn a_lowered_cap_rejects_a_false_frame_at_once() {
    let real = frame_bytes(0x11, &[]);
    let mut stream = vec![0xFA, 0xFF, 0x36, 200];
    stream.extend_from_slice(&real);
    let mut dec = StreamDecoder::<DEFAULT_CAPACITY>::new().with_max_payload_len(100);
    let mut frames = 0;
    dec.decode(&stream, &mut |ev| {
        frames += usize::from(matches!(ev, Event::Frame { .. }))
    });
    assert_eq!(frames, 1);
}

#[test]
fn bad_checksum_drops_only_the_preamble() {
    let mut stream = frame_bytes(0x30, &[]);
    stream[4] ^= 1;
    let run = decode_all(&stream, 64);
    assert!(run.frames.is_empty());
    assert_eq!(
        run.dropped,
        vec![(0, DropReason::BadChecksum, 1), (1, DropReason::Garbage, 4)]
    );
}

#[test]
fn partial_frames_survive_pushes_and_truncation_is_reported() {
    let f = frame_bytes(0x36, &[1, 2, 3, 4, 5]);
    let mut dec = StreamDecoder::<DEFAULT_CAPACITY>::new();
    let run = run_chunks(&mut dec, &[&f[..3], &f[3..7], &f[7..]], false);
    assert_eq!(run.frames, vec![(0, f.clone())]);
    let run = run_chunks(&mut dec, &[&f[..7]], true);
    assert_eq!(run.dropped[0], (f.len() as u64, DropReason::Truncated, 1));
    assert_eq!(dec.stats().bytes(DropReason::Truncated), 1);
}

#[test]
fn a_small_buffer_still_decodes_frames_that_fit() {
    let f = frame_bytes(0x36, &[7; 20]);
    let mut stream = vec![0x00; 100];
    stream.extend_from_slice(&f);
    stream.extend_from_slice(&f);
    let mut dec = StreamDecoder::<32>::new();
    assert_eq!(dec.max_payload_len(), 32 - 7);
    let chunks: Vec<&[u8]> = stream.chunks(5).collect();
    let run = run_chunks(&mut dec, &chunks, true);
    assert_eq!(run.frames.len(), 2);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eed_0002), ..ProptestConfig::default() })]

    #[test]
    fn encode_parse_round_trip(mid in any::<u8>(), payload in proptest::collection::vec(any::<u8>(), 0..=MAX_PAYLOAD_LEN)) {
        let bytes = frame_bytes(mid, &payload);
        prop_assert_eq!(bytes.len(), frame_len(payload.len()));
        let frame = Frame::parse(&bytes).unwrap();
        prop_assert_eq!(frame.mid(), mid);
        prop_assert_eq!(frame.payload(), payload.as_slice());
        prop_assert_eq!(frame.is_extended(), payload.len() > 254);
        let run = decode_all(&bytes, 1 + payload.len() % 7);
        prop_assert_eq!(run.frames, vec![(0, bytes)]);
        prop_assert!(run.dropped.is_empty());
    }

    #[test]
    fn random_streams_stay_bounded_and_match_the_reference(
        bytes in proptest::collection::vec(any::<u8>(), 0..3000),
        noise in noisy_garbage(),
        chunk in 1usize..300,
    ) {
        let mut stream = noise;
        stream.extend_from_slice(&bytes);
        let run = decode_all(&stream, chunk);
        prop_assert_eq!(run.frames, reference_frames(&stream, MAX_PAYLOAD_LEN));
    }

    #[test]
    fn small_decoder_stays_bounded(bytes in proptest::collection::vec(any::<u8>(), 0..2000), chunk in 1usize..100) {
        let mut dec = StreamDecoder::<64>::new();
        let chunks: Vec<&[u8]> = bytes.chunks(chunk).collect();
        let run = run_chunks(&mut dec, &chunks, true);
        prop_assert_eq!(run.frames, reference_frames(&bytes, 64 - 7));
    }

    #[test]
    fn frame_after_garbage_is_decoded_at_every_split(garbage in noisy_garbage(), frame in frame_strategy(), tail in noisy_garbage()) {
        let mut stream = garbage.clone();
        stream.extend_from_slice(&frame);
        stream.extend_from_slice(&tail);
        let at = garbage.len();
        // Unless a false frame in the garbage happens to pass its checksum and swallow the real one.
        prop_assume!((0..at).all(|i| valid_frame_at(&stream, i, MAX_PAYLOAD_LEN).is_none()));
        for split in 0..=stream.len() {
            let mut dec = StreamDecoder::<DEFAULT_CAPACITY>::new();
            let run = run_chunks(&mut dec, &[&stream[..split], &stream[split..]], true);
            prop_assert!(
                run.frames.contains(&(at as u64, frame.clone())),
                "split {} lost the frame", split
            );
        }
    }

    #[test]
    fn chunking_never_changes_the_result(stream in noisy_garbage(), frames in proptest::collection::vec(frame_strategy(), 0..4), sizes in proptest::collection::vec(1usize..50, 1..20)) {
        let mut bytes = stream;
        for f in &frames { bytes.extend_from_slice(f); }
        let whole = decode_all(&bytes, bytes.len().max(1));
        let mut chunks = Vec::new();
        let mut rest = bytes.as_slice();
        let mut k = 0;
        while !rest.is_empty() {
            let n = sizes[k % sizes.len()].min(rest.len());
            chunks.push(&rest[..n]);
            rest = &rest[n..];
            k += 1;
        }
        let mut dec = StreamDecoder::<DEFAULT_CAPACITY>::new();
        let split = run_chunks(&mut dec, &chunks, true);
        prop_assert_eq!(&split.frames, &whole.frames);
        // Drops may be cut into more spans, but not into different bytes or reasons per byte.
        let per_byte = |r: &Run| {
            let mut v = Vec::new();
            for &(o, reason, n) in &r.dropped {
                for i in 0..n as u64 { v.push((o + i, reason)); }
            }
            v
        };
        prop_assert_eq!(per_byte(&split), per_byte(&whole));
    }
}
