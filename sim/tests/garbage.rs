//! Random bytes and random well-formed instructions into the bus never panic, and the bus answers
//! a valid ping afterwards.

mod common;

use std::time::Duration;

use common::*;
use dyret_firmware_protocol::dynamixel::{self as dxl, Instruction, PacketWriter};
use proptest::prelude::*;

fn chunk() -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![
        proptest::collection::vec(any::<u8>(), 0..64),
        // A header with a random ID and length: makes the decoder wait, resync and drop.
        (
            any::<u8>(),
            any::<u16>(),
            proptest::collection::vec(any::<u8>(), 0..16)
        )
            .prop_map(|(id, len, rest)| {
                let mut v = vec![0xFF, 0xFF, 0xFD, 0x00, id];
                v.extend_from_slice(&len.to_le_bytes());
                v.extend(rest);
                v
            }),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, .. ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_wedge_the_bus(chunks in proptest::collection::vec(chunk(), 0..12), gaps in proptest::collection::vec(0u64..3_000, 12)) {
        let mut h = Host::new();
        for (c, gap) in chunks.iter().zip(gaps) {
            h.send(c);
            h.robot.advance_by(Duration::from_micros(gap));
        }
        h.collect(Duration::from_millis(5));
        // A long enough silence drops any partial instruction; then the bus is as good as new.
        h.robot.advance_by(Duration::from_millis(5));
        h.port.clear_input();
        let r = h.one(&pkt(|b| dxl::encode_ping(b, 1)));
        prop_assert_eq!(r.id, 1);
        prop_assert_eq!(&r.params[..2], &321u16.to_le_bytes()[..]);
    }

    #[test]
    fn random_valid_instructions_never_panic(
        packets in proptest::collection::vec(
            (prop_oneof![Just(1u8), Just(20u8), Just(0xFEu8), any::<u8>()],
             0usize..Instruction::ALL.len(),
             proptest::collection::vec(any::<u8>(), 0..40)),
            1..20)
    ) {
        let mut h = Host::new();
        for (id, which, params) in packets {
            let instruction = Instruction::ALL[which];
            let mut buf = [0u8; 128];
            let Ok(mut w) = PacketWriter::instruction(&mut buf, id, instruction) else { continue };
            if w.push(&params).is_err() { continue; }
            let Ok(n) = w.finish() else { continue };
            h.send(&buf[..n]);
            h.robot.advance_by(Duration::from_millis(2));
            // Whatever comes back decodes as status packets or nothing.
            let bytes = h.collect(Duration::from_millis(4));
            for r in decode(&bytes) {
                prop_assert!(r.error != 0xFF, "only status packets come back");
            }
        }
    }
}

#[test]
fn an_inter_byte_gap_over_1_5_ms_discards_the_instruction() {
    let mut h = Host::new();
    let ping = pkt(|b| dxl::encode_ping(b, 2));
    h.send(&ping[..5]);
    h.robot.advance_by(Duration::from_micros(1_600));
    h.send(&ping[5..]);
    assert!(h.replies().is_empty());
    // A 1.4 ms gap is tolerated.
    h.send(&ping[..5]);
    h.robot.advance_by(Duration::from_micros(1_400));
    h.send(&ping[5..]);
    assert_eq!(h.replies().len(), 1);
}
