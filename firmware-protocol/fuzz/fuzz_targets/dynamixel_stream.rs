//! Fuzz the Dynamixel stream decoder: arbitrary bytes in arbitrary chunks must never panic, must keep
//! the buffer bounded, and every byte must end up in exactly one packet or dropped span.
#![no_main]

use dyret_firmware_protocol::dynamixel::{Event, StreamDecoder};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|input: &[u8]| {
    // First byte picks the chunk size, so the fuzzer explores split points too.
    let Some((&chunk, bytes)) = input.split_first() else { return };
    let chunk = usize::from(chunk).max(1);
    let mut decoder = StreamDecoder::<300>::new();
    let mut accounted = 0usize;
    let mut on_event = |e: Event<'_>| match e {
        Event::Packet { packet, .. } => {
            // Exercise the typed views too.
            let _ = packet.instruction_params();
            let _ = packet.status_error();
            if let Ok(blocks) = packet.fast_sync_read_blocks(4, 3) {
                blocks.for_each(drop);
            }
            accounted += 1;
        }
        Event::Dropped { bytes, .. } => assert!(!bytes.is_empty()),
    };
    for piece in bytes.chunks(chunk) {
        decoder.feed(piece, &mut on_event);
        assert!(decoder.buffered() <= 300);
    }
    decoder.finish();
    while let Some(e) = decoder.next_event() {
        on_event(e);
    }
    let stats = decoder.stats();
    assert_eq!(stats.packets, accounted as u64);
    assert_eq!(stats.bytes_in, bytes.len() as u64);
    assert_eq!(decoder.buffered(), 0);
});
