//! Fuzz the NatNet decoders: any datagram, read as each message at each version (the first
//! byte picks the version): a value or a typed error, never a panic; a decoded frame's rigid
//! bodies and a decoded model's descriptions iterate to their counts.
#![no_main]

use dyret_firmware_protocol::natnet::{
    ConnectRequest, FrameOfData, ModelDefs, Packet, ServerInfo, Version,
};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|input: &[u8]| {
    let Some((&v, bytes)) = input.split_first() else { return };
    let version = Version::new(2 + (v >> 4) % 4, v & 0x0F);
    for payload in [bytes, Packet::parse(bytes).map_or(&[][..], |p| p.payload)] {
        if let Ok(f) = FrameOfData::parse(payload, version) {
            assert_eq!(f.rigid_bodies().count(), f.rigid_body_count());
        }
        if let Ok(d) = ModelDefs::parse(payload, version) {
            assert_eq!(d.descriptions().count(), d.len());
        }
    }
    if let Ok(p) = Packet::parse(bytes) {
        let _ = ServerInfo::from_packet(&p);
        let _ = ConnectRequest::from_packet(&p);
    }
});
