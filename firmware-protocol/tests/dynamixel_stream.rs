//! Property tests of the encoders and the stream decoder: round trips, resync, chunking, bounded
//! memory, drop accounting.

use dyret_firmware_protocol::dynamixel::*;
use proptest::prelude::*;

const CAP: usize = 512;

/// A decoded packet, owned, for comparisons.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Owned {
    offset: u64,
    id: u8,
    code: u8,
    payload: Vec<u8>,
}

#[derive(Debug, Default)]
struct Seen {
    packets: Vec<Owned>,
    /// (offset, reason, length)
    dropped: Vec<(u64, DropReason, usize)>,
}

/// Feeds `input` in chunks of the given sizes (cycled), then finishes and drains.
fn decode_chunked(input: &[u8], chunks: &[usize]) -> (Seen, DecoderStats) {
    let mut d = StreamDecoder::<CAP>::new();
    let mut seen = Seen::default();
    let mut record = |e: Event<'_>| match e {
        Event::Packet { offset, packet } => seen.packets.push(Owned {
            offset,
            id: packet.id(),
            code: packet.instruction_code(),
            payload: packet.payload().to_vec(),
        }),
        Event::Dropped {
            offset,
            reason,
            bytes,
        } => seen.dropped.push((offset, reason, bytes.len())),
    };
    let mut rest = input;
    let mut i = 0;
    while !rest.is_empty() {
        let size = chunks[i % chunks.len()].clamp(1, rest.len());
        i += 1;
        d.feed(&rest[..size], &mut record);
        assert!(d.buffered() <= CAP);
        rest = &rest[size..];
    }
    d.finish();
    while let Some(e) = d.next_event() {
        record(e);
    }
    assert_eq!(d.buffered(), 0);
    (seen, d.stats())
}

/// Brute-force reference: at each position try to parse a whole packet, else skip one byte.
fn reference_packets(input: &[u8], max_len_field: u16) -> Vec<Owned> {
    let mut out = Vec::new();
    let mut pos = 0;
    while pos < input.len() {
        let mut copy = input[pos..].to_vec();
        match parse_frame(&mut copy, max_len_field) {
            Ok((p, used)) => {
                out.push(Owned {
                    offset: pos as u64,
                    id: p.id(),
                    code: p.instruction_code(),
                    payload: p.payload().to_vec(),
                });
                pos += used;
            }
            Err(_) => pos += 1,
        }
    }
    out
}

/// Bytes that make stuffing and false headers likely.
fn wire_byte() -> impl Strategy<Value = u8> {
    prop_oneof![Just(0xFFu8), Just(0xFD), Just(0x00), any::<u8>()]
}

fn data(max: usize) -> impl Strategy<Value = Vec<u8>> {
    prop::collection::vec(wire_byte(), 0..max)
}

/// A random packet: (wire bytes, id, code, expected un-stuffed payload).
fn packet() -> impl Strategy<Value = (Vec<u8>, u8, u8, Vec<u8>)> {
    let id = 0u8..=252;
    (id, 0u8..6, any::<u16>(), data(40), any::<u8>()).prop_map(|(id, kind, address, data, err)| {
        let mut buf = vec![0u8; 200];
        let (code, payload, n) = match kind {
            0 => {
                let n = encode_write(&mut buf, id, address, &data).unwrap();
                let mut p = address.to_le_bytes().to_vec();
                p.extend_from_slice(&data);
                (0x03, p, n)
            }
            1 => {
                let n = encode_status(&mut buf, id, StatusError::from_byte(err), &data).unwrap();
                let mut p = vec![err];
                p.extend_from_slice(&data);
                (0x55, p, n)
            }
            2 => {
                let n = encode_sync_read(&mut buf, address, 4, &[id, id / 2]).unwrap();
                let mut p = address.to_le_bytes().to_vec();
                p.extend_from_slice(&[4, 0, id, id / 2]);
                return (buf[..n].to_vec(), BROADCAST_ID, 0x82, p);
            }
            3 => {
                let n = encode_read(&mut buf, id, address, 4).unwrap();
                let mut p = address.to_le_bytes().to_vec();
                p.extend_from_slice(&[4, 0]);
                (0x02, p, n)
            }
            4 => (0x01, vec![], encode_ping(&mut buf, id).unwrap()),
            _ => {
                let n = encode_reg_write(&mut buf, id, address, &data).unwrap();
                let mut p = address.to_le_bytes().to_vec();
                p.extend_from_slice(&data);
                (0x04, p, n)
            }
        };
        (buf[..n].to_vec(), id, code, payload)
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Encode → decode gives back ID, instruction and the un-stuffed payload, for any chunking.
    #[test]
    fn round_trip((wire, id, code, payload) in packet(), chunk in 1usize..20) {
        let (seen, stats) = decode_chunked(&wire, &[chunk]);
        prop_assert_eq!(seen.packets.len(), 1);
        let p = &seen.packets[0];
        prop_assert_eq!((p.offset, p.id, p.code), (0, id, code));
        prop_assert_eq!(&p.payload, &payload);
        prop_assert!(seen.dropped.is_empty());
        prop_assert_eq!(stats.packets, 1);
        // Stuffing: no header survives inside the packet.
        prop_assert!(!wire[4..].windows(4).any(|w| w == HEADER));
    }

    /// Random bytes never panic, the buffer stays bounded, and every byte is accounted for.
    #[test]
    fn random_streams(input in prop::collection::vec(wire_byte(), 0..3000),
                      chunks in prop::collection::vec(1usize..700, 1..8)) {
        let (seen, stats) = decode_chunked(&input, &chunks);
        let packet_bytes: usize = seen.packets.iter().map(|p| wire_len(&input, p)).sum();
        let dropped: usize = seen.dropped.iter().map(|d| d.2).sum();
        prop_assert_eq!(packet_bytes + dropped, input.len());
        prop_assert_eq!(stats.bytes_in, input.len() as u64);
        prop_assert_eq!(stats.dropped_bytes(), dropped as u64);
        // Events tile the input: offsets are contiguous.
        let mut spans: Vec<(u64, usize)> = seen.dropped.iter().map(|d| (d.0, d.2)).collect();
        spans.extend(seen.packets.iter().map(|p| (p.offset, wire_len(&input, p))));
        spans.sort_unstable();
        let mut at = 0u64;
        for (offset, len) in spans {
            prop_assert_eq!(offset, at);
            at += len as u64;
        }
    }

    /// Garbage, then a valid packet, fed split at every possible boundary: the packet is decoded,
    /// and whatever the chunking, the decoder agrees with the brute-force reference scan.
    #[test]
    fn packet_after_garbage_at_every_split(garbage in data(60), (wire, id, code, payload) in packet()) {
        let mut input = garbage.clone();
        input.extend_from_slice(&wire);
        let expected = reference_packets(&input, (CAP - 7) as u16);
        let last = expected.last().cloned();
        prop_assert_eq!(last.as_ref().map(|p| (p.offset, p.id, p.code, &p.payload)),
                        Some((garbage.len() as u64, id, code, &payload)));
        for cut in 0..=input.len() {
            let (seen, _) = decode_two(&input, cut);
            prop_assert_eq!(&seen.packets, &expected, "cut at {}", cut);
        }
        for chunk in 1..=input.len().min(24) {
            let (seen, _) = decode_chunked(&input, &[chunk]);
            prop_assert_eq!(&seen.packets, &expected, "chunk {}", chunk);
        }
    }

    /// Many packets and noise interleaved: stream decoding equals the brute-force scan.
    #[test]
    fn matches_reference_scan(parts in prop::collection::vec((data(12), packet()), 1..8),
                              chunks in prop::collection::vec(1usize..64, 1..5)) {
        let mut input = Vec::new();
        for (noise, (wire, ..)) in &parts {
            input.extend_from_slice(noise);
            input.extend_from_slice(wire);
        }
        let expected = reference_packets(&input, (CAP - 7) as u16);
        prop_assert!(expected.len() >= parts.len() / 2);
        let (seen, stats) = decode_chunked(&input, &chunks);
        prop_assert_eq!(&seen.packets, &expected);
        prop_assert_eq!(stats.packets, expected.len() as u64);
    }
}

fn decode_two(input: &[u8], cut: usize) -> (Seen, DecoderStats) {
    // Chunk sizes: `cut` then the rest (a zero-size first chunk is skipped).
    if cut == 0 || cut == input.len() {
        decode_chunked(input, &[input.len()])
    } else {
        decode_chunked(input, &[cut, input.len() - cut])
    }
}

/// Wire length of a decoded packet: its LEN field + 7.
fn wire_len(input: &[u8], p: &Owned) -> usize {
    let at = p.offset as usize;
    7 + usize::from(u16::from_le_bytes([input[at + 5], input[at + 6]]))
}

fn ping(id: u8) -> Vec<u8> {
    let mut buf = [0u8; 16];
    let n = encode_ping(&mut buf, id).unwrap();
    buf[..n].to_vec()
}

fn write(id: u8, data: &[u8]) -> Vec<u8> {
    let mut buf = [0u8; 128];
    let n = encode_write(&mut buf, id, 116, data).unwrap();
    buf[..n].to_vec()
}

#[test]
fn bad_crc_is_dropped_and_counted() {
    let mut bad = write(1, &[1, 2, 3, 4]);
    let n = bad.len();
    bad[n - 1] ^= 0x40;
    let mut input = bad.clone();
    input.extend(ping(2));
    let (seen, stats) = decode_chunked(&input, &[3]);
    assert_eq!(seen.packets.len(), 1);
    assert_eq!(seen.packets[0].id, 2);
    assert_eq!(seen.dropped.iter().map(|d| d.2).sum::<usize>(), n);
    assert!(seen.dropped.iter().all(|d| d.1 == DropReason::BadCrc));
    assert_eq!(
        stats.dropped(DropReason::BadCrc),
        DropCount {
            spans: 1,
            bytes: n as u64
        }
    );
    assert_eq!(stats.dropped_bytes(), n as u64);
}

#[test]
fn valid_packet_inside_a_rejected_candidate_is_found() {
    // A header claiming 40 bytes swallows a whole ping: the CRC at its end fails, the ping inside
    // is still decoded and the false start is reported as truncated.
    let mut input = vec![0xFF, 0xFF, 0xFD, 0x00, 0x05, 40, 0x00, 0x03];
    input.extend(ping(9));
    input.extend(std::iter::repeat_n(0x11, 40));
    let (seen, stats) = decode_chunked(&input, &[1]);
    assert_eq!(seen.packets.len(), 1);
    assert_eq!((seen.packets[0].offset, seen.packets[0].id), (8, 9));
    assert_eq!(
        stats.dropped(DropReason::Truncated),
        DropCount { spans: 1, bytes: 8 }
    );
    assert_eq!(stats.dropped(DropReason::Garbage).bytes, 40);
}

#[test]
fn impossible_length_bad_id_and_truncated_do_not_hide_the_next_packet() {
    let cases: [(&[u8], DropReason); 4] = [
        (
            &[0xFF, 0xFF, 0xFD, 0x00, 0x01, 0xFF, 0xFF],
            DropReason::BadLength,
        ),
        (
            &[0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x02, 0x00],
            DropReason::BadLength,
        ),
        (
            &[0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x03, 0x00, 0x55, 0x00, 0x00],
            DropReason::BadLength,
        ),
        (
            &[0xFF, 0xFF, 0xFD, 0x00, 0xFD, 0x03, 0x00],
            DropReason::BadId,
        ),
    ];
    for (prefix, reason) in cases {
        let mut input = prefix.to_vec();
        input.extend(ping(3));
        for chunk in 1..input.len() {
            let (seen, stats) = decode_chunked(&input, &[chunk]);
            assert_eq!(seen.packets.len(), 1, "{reason:?} chunk {chunk}");
            assert_eq!(seen.packets[0].offset, prefix.len() as u64);
            assert_eq!(
                stats.dropped(reason),
                DropCount {
                    spans: 1,
                    bytes: prefix.len() as u64
                }
            );
        }
    }
    // A packet cut short, then a whole one.
    let cut = &write(1, &[9; 8])[..12];
    let mut input = cut.to_vec();
    input.extend(ping(4));
    let (seen, stats) = decode_chunked(&input, &[5]);
    assert_eq!(seen.packets.len(), 1);
    assert_eq!(seen.packets[0].id, 4);
    assert_eq!(
        stats.dropped(DropReason::Truncated),
        DropCount {
            spans: 1,
            bytes: 12
        }
    );
    // Input that ends inside a packet: dropped as truncated by finish().
    let (seen, stats) = decode_chunked(cut, &[4]);
    assert!(seen.packets.is_empty());
    assert_eq!(stats.dropped(DropReason::Truncated).bytes, 12);
}

#[test]
fn max_len_field_rejects_long_packets_at_once() {
    let long = write(1, &[0; 100]);
    let mut d = StreamDecoder::<CAP>::new().with_max_len_field(64);
    d.push(&long[..10]);
    // Known impossible from the header alone: no waiting for the rest.
    assert!(matches!(
        d.next_event(),
        Some(Event::Dropped {
            reason: DropReason::BadLength,
            ..
        })
    ));
}

#[test]
fn full_buffer_takes_only_what_fits() {
    let mut d = StreamDecoder::<64>::new();
    let noise = [0x12u8; 200];
    assert_eq!(d.push(&noise), 64);
    assert_eq!(d.push(&noise), 0);
    while d.next_event().is_some() {}
    assert_eq!(d.push(&noise), 64);
    assert_eq!(d.stats().dropped(DropReason::Garbage).bytes, 64);
    assert!(core::mem::size_of::<StreamDecoder<64>>() < 64 + 200);
}

#[test]
fn stuffed_present_current_minus_one_followed_by_fd() {
    // The field pitfall: Present Current -1 (FF FF) then FD must be un-stuffed.
    let data = [0xFF, 0xFF, 0xFD, 0x01];
    let mut buf = [0u8; 32];
    let n = encode_status(&mut buf, 7, StatusError::OK, &data).unwrap();
    assert_eq!(&buf[9..14], &[0xFF, 0xFF, 0xFD, 0xFD, 0x01]);
    let (seen, _) = decode_chunked(&buf[..n], &[2]);
    assert_eq!(seen.packets[0].payload[1..], data);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    /// Fast replies: random blocks encode, decode from the stream, and split back into the same blocks.
    #[test]
    fn fast_reply_round_trip(blocks in prop::collection::vec((0u8..=252, any::<u8>(), data(12)), 1..6)) {
        let lengths: Vec<u16> = blocks.iter().map(|b| b.2.len() as u16).collect();
        let views: Vec<FastBlock<'_>> = blocks
            .iter()
            .map(|(id, err, d)| FastBlock { error: StatusError::from_byte(*err), id: *id, data: d })
            .collect();
        let mut buf = vec![0u8; 256];
        let n = encode_fast_reply(&mut buf, &views).unwrap();
        let mut d = StreamDecoder::<CAP>::new();
        d.push(&buf[..n]);
        let Some(Event::Packet { packet, .. }) = d.next_event() else { panic!("no packet") };
        let got: Vec<FastBlock<'_>> = packet.fast_bulk_read_blocks(&lengths).unwrap().map(Result::unwrap).collect();
        prop_assert_eq!(&got, &views);
        if lengths.iter().all(|&l| l == lengths[0]) {
            let same: Vec<_> = packet.fast_sync_read_blocks(lengths[0], lengths.len()).unwrap().map(Result::unwrap).collect();
            prop_assert_eq!(&same, &views);
        }
    }

    /// Sync Write and Bulk Write entries survive encode → decode, stuffing included.
    #[test]
    fn sync_and_bulk_write_round_trip(address in any::<u16>(), len in 0usize..6,
                                      ids in prop::collection::vec(0u8..=252, 1..5),
                                      fill in data(30)) {
        let datas: Vec<Vec<u8>> = ids.iter().enumerate()
            .map(|(i, _)| (0..len).map(|j| fill.get(i * len + j).copied().unwrap_or(0xFF)).collect())
            .collect();
        let entries: Vec<(u8, &[u8])> = ids.iter().zip(&datas).map(|(&id, d)| (id, d.as_slice())).collect();
        let mut buf = vec![0u8; 256];
        let n = encode_sync_write(&mut buf, address, len as u16, &entries).unwrap();
        let mut d = StreamDecoder::<CAP>::new();
        d.push(&buf[..n]);
        let Some(Event::Packet { packet, .. }) = d.next_event() else { panic!("no packet") };
        let Ok(InstructionParams::SyncWrite(got)) = packet.instruction_params() else { panic!("not sync write") };
        prop_assert_eq!((got.address, got.length), (address, len as u16));
        prop_assert_eq!(got.collect::<Vec<_>>(), entries.clone());

        let bulk: Vec<BulkWriteEntry<'_>> = entries.iter().map(|&(id, data)| BulkWriteEntry { id, address, data }).collect();
        let n = encode_bulk_write(&mut buf, &bulk).unwrap();
        let mut d = StreamDecoder::<CAP>::new();
        d.push(&buf[..n]);
        let Some(Event::Packet { packet, .. }) = d.next_event() else { panic!("no packet") };
        let Ok(InstructionParams::BulkWrite(got)) = packet.instruction_params() else { panic!("not bulk write") };
        prop_assert_eq!(got.collect::<Vec<_>>(), bulk);
    }
}
