//! A small scripted bus for the unit tests: MX-like devices answering with `encode_status`, in
//! simulated time, with one-shot faults. The full emulation lives in `dyret-sim`.

use std::collections::VecDeque;
use std::time::Duration;

use dyret_firmware_protocol::dynamixel::{
    encode_fast_reply, encode_status, Event, FastBlock, InstructionParams, StatusError,
    StreamDecoder, BROADCAST_ID,
};

use crate::transport::{wire_time, Transport, TransportError};

/// One fake device with a flat 256-byte memory (SRL at 68, return delay at 9, hardware error at 70).
#[derive(Debug, Clone)]
pub struct FakeDevice {
    pub id: u8,
    pub model: u16,
    pub firmware: u8,
    pub mem: [u8; 256],
    /// Never answers.
    pub silent: bool,
    /// One-shot: the next reply's last byte is flipped (bad CRC).
    pub flip_crc_once: bool,
    /// One-shot: the next reply loses its 6th byte.
    pub drop_byte_once: bool,
    /// One-shot: the next reply is this status error number.
    pub error_once: Option<u8>,
    /// Added to every reply's start.
    pub extra_delay: Duration,
    /// Sets the alert bit in every status.
    pub alert: bool,
}

impl FakeDevice {
    pub fn new(id: u8, model: u16) -> Self {
        let mut mem = [0u8; 256];
        mem[0..2].copy_from_slice(&model.to_le_bytes());
        mem[6] = 44;
        mem[7] = id;
        mem[9] = 0;
        mem[68] = 2;
        Self {
            id,
            model,
            firmware: 44,
            mem,
            silent: false,
            flip_crc_once: false,
            drop_byte_once: false,
            error_once: None,
            extra_delay: Duration::ZERO,
            alert: false,
        }
    }

    fn srl(&self) -> u8 {
        self.mem[68]
    }

    fn return_delay(&self) -> Duration {
        Duration::from_micros(2 * u64::from(self.mem[9])) + self.extra_delay
    }
}

/// The fake bus: a Transport whose far end is `devices`.
pub struct FakeBus {
    pub now: Duration,
    pub baud: u32,
    pub devices: Vec<FakeDevice>,
    pub fast_supported: bool,
    /// Silence after which a device whose predecessor stayed silent answers (Sync/Bulk Read).
    pub turn_timeout: Duration,
    /// Every instruction packet received, raw.
    pub log: Vec<Vec<u8>>,
    /// Bytes to inject before the next reply (line noise).
    pub noise_once: Vec<u8>,
    to_host: VecDeque<(Duration, u8)>,
    line_free: Duration,
    registered: Vec<(u8, u16, Vec<u8>)>,
}

impl FakeBus {
    pub fn new(devices: Vec<FakeDevice>) -> Self {
        Self {
            now: Duration::ZERO,
            baud: 1_000_000,
            devices,
            fast_supported: true,
            turn_timeout: Duration::from_millis(3),
            log: Vec::new(),
            noise_once: Vec::new(),
            to_host: VecDeque::new(),
            line_free: Duration::ZERO,
            registered: Vec::new(),
        }
    }

    pub fn device(&mut self, id: u8) -> &mut FakeDevice {
        self.devices
            .iter_mut()
            .find(|d| d.id == id)
            .expect("test device exists")
    }

    /// Queues `bytes` to arrive starting at `start`; returns when the last byte arrives.
    fn send(&mut self, start: Duration, bytes: &[u8]) -> Duration {
        let byte = wire_time(1, self.baud);
        let mut t = start.max(self.line_free);
        for &b in bytes {
            t += byte;
            self.to_host.push_back((t, b));
        }
        self.line_free = t;
        t
    }

    /// A status from device index `d` after `after`; returns the end time, or None if silent.
    fn reply(&mut self, d: usize, after: Duration, params: &[u8]) -> Option<Duration> {
        let dev = &mut self.devices[d];
        if dev.silent {
            return None;
        }
        let mut error = if dev.alert { 0x80 } else { 0 };
        if let Some(n) = dev.error_once.take() {
            error |= n;
        }
        let mut buf = vec![0u8; 64 + params.len() * 2];
        let n = encode_status(&mut buf, dev.id, StatusError::from_byte(error), params)
            .expect("status fits");
        buf.truncate(n);
        if std::mem::take(&mut dev.flip_crc_once) {
            if let Some(last) = buf.last_mut() {
                *last ^= 0xFF;
            }
        }
        if std::mem::take(&mut dev.drop_byte_once) {
            buf.remove(5.min(buf.len() - 1));
        }
        let start = after + dev.return_delay();
        let noise = std::mem::take(&mut self.noise_once);
        if !noise.is_empty() {
            self.send(start, &noise);
        }
        Some(self.send(start, &buf))
    }

    fn index(&self, id: u8) -> Option<usize> {
        self.devices.iter().position(|d| d.id == id)
    }

    fn ack(&mut self, d: usize, end: Duration) {
        if self.devices[d].srl() >= 2 {
            self.reply(d, end, &[]);
        }
    }

    fn write_mem(&mut self, d: usize, address: u16, data: &[u8]) {
        let a = usize::from(address);
        if let Some(dst) = self.devices[d].mem.get_mut(a..a + data.len()) {
            dst.copy_from_slice(data);
        }
    }

    fn read_mem(&self, d: usize, address: u16, length: u16) -> Vec<u8> {
        let a = usize::from(address);
        self.devices[d]
            .mem
            .get(a..a + usize::from(length))
            .map(<[u8]>::to_vec)
            .unwrap_or_default()
    }

    /// Devices answering one after another (Sync/Bulk Read, broadcast ping), with turn-taking: a
    /// device after a silent one starts after `turn_timeout` of silence.
    fn in_turn(&mut self, end: Duration, replies: Vec<(usize, Vec<u8>)>) {
        let mut last = end;
        for (d, params) in replies {
            match self.reply(d, last, &params) {
                Some(t) => last = t,
                None => last += self.turn_timeout,
            }
        }
    }

    fn handle(&mut self, raw: &[u8], end: Duration) {
        // Every write_all of the bus is one whole instruction packet.
        let mut dec = StreamDecoder::<4096>::new();
        dec.push(raw);
        while let Some(ev) = dec.next_event() {
            if let Event::Packet { packet, .. } = ev {
                if let Ok(params) = packet.instruction_params() {
                    self.execute(packet.id(), params, end);
                }
            }
        }
    }

    fn execute(&mut self, id: u8, params: InstructionParams<'_>, end: Duration) {
        let target = self.index(id);
        match params {
            InstructionParams::Ping => {
                if id == BROADCAST_ID {
                    let mut order: Vec<usize> = (0..self.devices.len()).collect();
                    order.sort_by_key(|&d| self.devices[d].id);
                    let replies = order
                        .into_iter()
                        .map(|d| {
                            let dev = &self.devices[d];
                            let m = dev.model.to_le_bytes();
                            (d, vec![m[0], m[1], dev.firmware])
                        })
                        .collect();
                    self.in_turn(end, replies);
                } else if let Some(d) = target {
                    let dev = &self.devices[d];
                    let m = dev.model.to_le_bytes();
                    let p = [m[0], m[1], dev.firmware];
                    self.reply(d, end, &p);
                }
            }
            InstructionParams::Read { address, length } => {
                if let Some(d) = target {
                    if self.devices[d].srl() >= 1 {
                        let data = self.read_mem(d, address, length);
                        self.reply(d, end, &data);
                    }
                }
            }
            InstructionParams::Write { address, data } => {
                if id == BROADCAST_ID {
                    for d in 0..self.devices.len() {
                        self.write_mem(d, address, data);
                    }
                } else if let Some(d) = target {
                    self.write_mem(d, address, data);
                    self.ack(d, end);
                }
            }
            InstructionParams::RegWrite { address, data } => {
                if let Some(d) = target {
                    self.registered.push((id, address, data.to_vec()));
                    self.ack(d, end);
                }
            }
            InstructionParams::Action => {
                let regs = std::mem::take(&mut self.registered);
                for (rid, address, data) in regs {
                    if id == BROADCAST_ID || rid == id {
                        if let Some(d) = self.index(rid) {
                            self.write_mem(d, address, &data);
                        }
                    }
                }
                if let Some(d) = target {
                    self.ack(d, end);
                }
            }
            InstructionParams::Reboot => {
                if let Some(d) = target {
                    self.ack(d, end);
                    let dev = &mut self.devices[d];
                    dev.alert = false;
                    dev.mem[70] = 0;
                    dev.mem[68] = 2;
                }
            }
            InstructionParams::FactoryReset { .. } | InstructionParams::Clear { .. } => {
                if let Some(d) = target {
                    self.ack(d, end);
                }
            }
            InstructionParams::ControlTableBackup { .. } => {}
            InstructionParams::SyncRead {
                fast,
                address,
                length,
                ids,
            } => {
                let listed: Vec<usize> = ids.iter().filter_map(|&i| self.index(i)).collect();
                if fast {
                    if !self.fast_supported || listed.len() != ids.len() {
                        return;
                    }
                    if listed.iter().any(|&d| self.devices[d].silent) {
                        return;
                    }
                    let datas: Vec<Vec<u8>> = listed
                        .iter()
                        .map(|&d| self.read_mem(d, address, length))
                        .collect();
                    let blocks: Vec<FastBlock<'_>> = listed
                        .iter()
                        .zip(&datas)
                        .map(|(&d, data)| FastBlock {
                            error: StatusError::from_byte(if self.devices[d].alert {
                                0x80
                            } else {
                                0
                            }),
                            id: self.devices[d].id,
                            data,
                        })
                        .collect();
                    let mut buf = vec![0u8; 4096];
                    let n = encode_fast_reply(&mut buf, &blocks).expect("fast reply fits");
                    buf.truncate(n);
                    let first = listed.first().copied().unwrap_or(0);
                    let start = end + self.devices[first].return_delay();
                    self.send(start, &buf);
                } else {
                    let replies = ids
                        .iter()
                        .filter_map(|&i| self.index(i))
                        .map(|d| (d, self.read_mem(d, address, length)))
                        .collect();
                    self.in_turn(end, replies);
                }
            }
            InstructionParams::BulkRead { entries, .. } => {
                let replies = entries
                    .filter_map(|e| self.index(e.id).map(|d| (d, e)))
                    .map(|(d, e)| (d, self.read_mem(d, e.address, e.length)))
                    .collect();
                self.in_turn(end, replies);
            }
            InstructionParams::SyncWrite(entries) => {
                let address = entries.address;
                for (i, data) in entries {
                    if let Some(d) = self.index(i) {
                        self.write_mem(d, address, data);
                    }
                }
            }
            InstructionParams::BulkWrite(entries) => {
                for e in entries {
                    if let Some(d) = self.index(e.id) {
                        self.write_mem(d, e.address, e.data);
                    }
                }
            }
        }
    }
}

impl Transport for FakeBus {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        self.log.push(bytes.to_vec());
        let end = self.now.max(self.line_free) + wire_time(bytes.len(), self.baud);
        self.line_free = end;
        self.handle(bytes, end);
        Ok(())
    }

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        if !matches!(self.to_host.front(), Some(&(t, _)) if t <= self.now) {
            match self.to_host.front() {
                Some(&(t, _)) if t <= self.now + timeout => self.now = t,
                _ => {
                    self.now += timeout;
                    return Ok(0);
                }
            }
        }
        let mut n = 0;
        while n < buf.len() {
            match self.to_host.front() {
                Some(&(t, b)) if t <= self.now => {
                    buf[n] = b;
                    n += 1;
                    self.to_host.pop_front();
                }
                _ => break,
            }
        }
        Ok(n)
    }

    fn clear_input(&mut self) -> Result<(), TransportError> {
        while matches!(self.to_host.front(), Some(&(t, _)) if t <= self.now) {
            self.to_host.pop_front();
        }
        Ok(())
    }

    fn baud_rate(&self) -> u32 {
        self.baud
    }

    fn now(&self) -> Duration {
        self.now
    }

    fn name(&self) -> &str {
        "fake"
    }
}
