//! Fuzz the Xbus stream decoder: arbitrary bytes in arbitrary chunks, every frame decoded as a message
//! and its MTData2 items; checks the decoder's bounds and byte accounting after every chunk.
#![no_main]

use dyret_firmware_protocol::xbus::stream::DEFAULT_CAPACITY;
use dyret_firmware_protocol::xbus::{Event, Message, StreamDecoder, MAX_FRAME_LEN};
use libfuzzer_sys::fuzz_target;

fn check_event(ev: Event<'_>) {
    match ev {
        Event::Frame { frame, .. } => {
            if let Ok(msg) = Message::decode(&frame) {
                if let Message::MtData2(data) = msg {
                    for item in data.items().flatten() {
                        let mut buf = [0u8; 300];
                        // Every decoded item re-encodes to its declared length.
                        let n = item.encode(&mut buf).expect("decoded item re-encodes");
                        assert_eq!(n, item.encoded_len());
                    }
                }
                let mut buf = [0u8; MAX_FRAME_LEN];
                let n = msg.encode(&mut buf).expect("decoded message re-encodes");
                // Frames re-encode byte for byte, except an extended header on a short payload (legal
                // on the wire, not canonical) and product codes (their padding is trimmed).
                let canonical = !frame.is_extended() || frame.payload().len() > 254;
                if canonical && !matches!(msg, Message::ProductCode(_)) {
                    assert_eq!(&buf[..n], frame.bytes());
                }
            }
        }
        Event::Dropped(d) => assert!(!d.bytes.is_empty()),
    }
}

fuzz_target!(|data: &[u8]| {
    // First byte picks the chunk size, so chunk boundaries are fuzzed too.
    let Some((&chunk, bytes)) = data.split_first() else {
        return;
    };
    let chunk = usize::from(chunk).max(1);
    let mut dec = StreamDecoder::<DEFAULT_CAPACITY>::new();
    let mut small = StreamDecoder::<64>::new();
    let mut pushed = 0u64;
    for c in bytes.chunks(chunk) {
        dec.decode(c, &mut check_event);
        small.decode(c, &mut |_| {});
        pushed += c.len() as u64;
        for (buffered, stats, cap) in [
            (dec.buffered(), *dec.stats(), dec.max_payload_len()),
            (small.buffered(), *small.stats(), small.max_payload_len()),
        ] {
            assert!(buffered < cap + 7);
            assert_eq!(stats.frame_bytes + stats.dropped_bytes() + buffered as u64, pushed);
        }
    }
    dec.decode_finish(&mut check_event);
    assert_eq!(dec.buffered(), 0);
});
