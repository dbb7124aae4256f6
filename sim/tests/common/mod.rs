//! A byte-level host for the tests: firmware-protocol's encoders out, its stream decoder in, and
//! the simulated arrival time of every byte.
#![allow(dead_code)]

use std::time::Duration;

use dyret_firmware_protocol::dynamixel::{self as dxl, Event, StreamDecoder};
use dyret_sim::clock::SimTime;
use dyret_sim::plant::SimplePlant;
use dyret_sim::{SimConfig, SimPort, SimRobot};

/// One status packet as the host received it.
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    pub id: u8,
    pub error: u8,
    pub params: Vec<u8>,
    /// Arrival of its first and last byte.
    pub first: SimTime,
    pub last: SimTime,
    /// The wire bytes.
    pub raw: Vec<u8>,
}

pub struct Host {
    pub robot: SimRobot,
    pub port: SimPort,
}

pub const US: u64 = 1_000;

impl Host {
    /// The standard robot on the kinematic plant, its bus seen byte by byte at each byte's
    /// arrival on the line (no USB-serial adapter: these tests check the line timing; the USB
    /// delivery on top of it is tested in `usb.rs`).
    pub fn new() -> Self {
        Self::with(SimRobot::dyret_with(
            SimplePlant::new(),
            SimConfig::byte_level(),
        ))
    }

    pub fn with(robot: SimRobot) -> Self {
        let port = robot.servo_port();
        Self { robot, port }
    }

    pub fn now(&self) -> SimTime {
        self.robot.now()
    }

    pub fn send(&mut self, bytes: &[u8]) {
        self.port.write_all(bytes);
    }

    /// Every byte until the line has been quiet for `quiet`, with arrival times.
    pub fn collect(&mut self, quiet: Duration) -> Vec<(SimTime, u8)> {
        let mut out = Vec::new();
        let mut buf = [0u8; 512];
        loop {
            let n = self.port.read(&mut buf, quiet);
            if n == 0 {
                return out;
            }
            let t = self.port.now();
            out.extend(buf[..n].iter().map(|&b| (t, b)));
        }
    }

    /// Decodes the bytes received until quiet into replies.
    pub fn replies(&mut self) -> Vec<Reply> {
        let bytes = self.collect(Duration::from_millis(10));
        decode(&bytes)
    }

    /// Sends `instruction` and returns the replies.
    pub fn request(&mut self, instruction: &[u8]) -> Vec<Reply> {
        self.send(instruction);
        self.replies()
    }

    /// The single reply to `instruction` (panics in the test if not exactly one).
    pub fn one(&mut self, instruction: &[u8]) -> Reply {
        let r = self.request(instruction);
        assert_eq!(r.len(), 1, "expected one reply, got {r:?}");
        r.into_iter().next().unwrap()
    }

    pub fn write(&mut self, id: u8, address: u16, data: &[u8]) -> Vec<Reply> {
        let p = pkt(|b| dxl::encode_write(b, id, address, data));
        self.request(&p)
    }

    pub fn read(&mut self, id: u8, address: u16, length: u16) -> Vec<Reply> {
        let p = pkt(|b| dxl::encode_read(b, id, address, length));
        self.request(&p)
    }

    /// Error byte of the single reply to a write.
    pub fn write_err(&mut self, id: u8, address: u16, data: &[u8]) -> u8 {
        let r = self.write(id, address, data);
        assert_eq!(r.len(), 1, "{r:?}");
        r[0].error
    }

    /// Data of a read that must succeed.
    pub fn read_ok(&mut self, id: u8, address: u16, length: u16) -> Vec<u8> {
        let r = self.read(id, address, length);
        assert_eq!(r.len(), 1, "{r:?}");
        assert_eq!(r[0].error & 0x7F, 0, "{r:?}");
        r[0].params.clone()
    }

    pub fn read_u32(&mut self, id: u8, address: u16) -> u32 {
        let d = self.read_ok(id, address, 4);
        u32::from_le_bytes([d[0], d[1], d[2], d[3]])
    }

    pub fn read_u8(&mut self, id: u8, address: u16) -> u8 {
        self.read_ok(id, address, 1)[0]
    }
}

/// Encodes with `f` into a fresh buffer.
pub fn pkt(f: impl FnOnce(&mut [u8]) -> Result<usize, dxl::EncodeError>) -> Vec<u8> {
    let mut buf = vec![0u8; 1024];
    let n = f(&mut buf).expect("encodes");
    buf.truncate(n);
    buf
}

pub fn decode(bytes: &[(SimTime, u8)]) -> Vec<Reply> {
    let raw: Vec<u8> = bytes.iter().map(|&(_, b)| b).collect();
    let mut dec = StreamDecoder::<4096>::new();
    let mut out = Vec::new();
    dec.feed(&raw, |ev| {
        if let Event::Packet { offset, packet } = ev {
            let b = packet.bytes();
            let wire = 7 + usize::from(u16::from_le_bytes([b[5], b[6]]));
            let at = offset as usize;
            out.push(Reply {
                id: packet.id(),
                error: packet.status_error().map_or(0xFF, |e| e.byte()),
                params: packet.params().to_vec(),
                first: bytes[at].0,
                last: bytes[at + wire - 1].0,
                raw: raw[at..at + wire].to_vec(),
            });
        }
    });
    out
}

/// Bytes at 1 Mbaud: 10 µs each.
pub fn wire_ns(bytes: u64) -> u64 {
    bytes * 10 * US
}
