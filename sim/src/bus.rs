//! The emulated Dynamixel bus: instruction bytes in, status bytes out, in simulated time.
//!
//! The host's bytes travel on one [`Line`] and reach the bus decoder at their arrival times; a
//! complete instruction is executed at the arrival of its last byte. Protocol rules that are the
//! same for every device live here: broadcast (only Ping, Sync Read and Bulk Read answered), Status
//! Return Level (0 Ping only, 1 Ping and reads, 2 all; evaluated before the instruction runs), CRC
//! Error for a corrupt unicast instruction, the 1.5 ms inter-byte gap, and turn-taking: a unicast
//! reply starts Return Delay Time after the instruction; in a Sync/Bulk Read (and a broadcast Ping,
//! in ID order) each device starts its Return Delay Time after the previous reply's last byte, or
//! after [`BusConfig::turn_timeout`] of silence when the device before it does not answer.

use std::time::Duration;

use dyret_firmware_protocol::dynamixel::{
    encode_fast_reply, encode_status, packet_len, ErrorNumber, FastBlock, Instruction,
    InstructionParams, Packet, ParamsError, StatusError, StreamDecoder, BROADCAST_ID,
};

use crate::clock::SimTime;
use crate::devices::{baud_from_code, Ctx, DxlDevice, Outcome};
use crate::faults::{FaultState, ReplyPlan};
use crate::plant::Plant;
use crate::wire::{byte_time, Line};

/// Decoder buffer: the longest instruction the emulated devices accept.
const RX_BUFFER: usize = 2048;

/// Bus timing parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BusConfig {
    /// Line rate, bit/s (DyRET: 1 Mbaud).
    pub baud_rate: u32,
    /// Silence after which a device in a Sync/Bulk Read stops waiting for the one listed before it
    /// (the actuator board spec's 3 ms; applied to the servos too).
    pub turn_timeout: Duration,
    /// An inter-byte gap longer than this discards a partial instruction (e-manual: 1.5 ms).
    pub inter_byte_timeout: Duration,
}

impl Default for BusConfig {
    fn default() -> Self {
        Self {
            baud_rate: 1_000_000,
            turn_timeout: Duration::from_millis(3),
            inter_byte_timeout: Duration::from_micros(1_500),
        }
    }
}

/// Counters of what the bus saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BusStats {
    /// Valid instruction packets decoded.
    pub instructions: u64,
    /// Status packets sent (Fast replies count once).
    pub replies: u64,
    /// Host bytes that were not part of a valid instruction.
    pub dropped_bytes: u64,
}

/// The devices and the two directions of the line.
pub struct DxlBus {
    config: BusConfig,
    /// Host → devices.
    pub(crate) to_devices: Line,
    decoder: StreamDecoder<RX_BUFFER>,
    last_rx: Option<SimTime>,
    core: Core,
}

/// Everything but the decoder, so a decoded packet (borrowing the decoder) can be dispatched.
struct Core {
    config: BusConfig,
    devices: Vec<Box<dyn DxlDevice>>,
    to_host: Line,
    tx: Vec<u8>,
    data: Vec<u8>,
    plan: ReplyPlan,
    order: Vec<usize>,
    faults: FaultState,
    stats: BusStats,
}

fn srl_allows(srl: u8, code: u8) -> bool {
    let read = [
        Instruction::Read,
        Instruction::SyncRead,
        Instruction::BulkRead,
        Instruction::FastSyncRead,
        Instruction::FastBulkRead,
    ]
    .iter()
    .any(|i| i.code() == code);
    code == Instruction::Ping.code() || (srl >= 1 && read) || srl >= 2
}

impl DxlBus {
    /// An empty bus.
    pub fn new(config: BusConfig) -> Self {
        Self {
            config,
            to_devices: Line::new(),
            decoder: StreamDecoder::new(),
            last_rx: None,
            core: Core {
                config,
                devices: Vec::new(),
                to_host: Line::new(),
                tx: vec![0; 256],
                data: vec![0; 256],
                plan: ReplyPlan::default(),
                order: Vec::new(),
                faults: FaultState::default(),
                stats: BusStats::default(),
            },
        }
    }

    /// The configuration.
    pub fn config(&self) -> BusConfig {
        self.config
    }

    /// Puts a device on the bus (it powers up now).
    pub fn add(&mut self, mut device: Box<dyn DxlDevice>, now: SimTime, plant: &mut dyn Plant) {
        device.power_up(&mut Ctx { now, plant });
        self.core.devices.push(device);
    }

    /// The devices, in the order they were added.
    pub fn devices_mut(&mut self) -> &mut [Box<dyn DxlDevice>] {
        &mut self.core.devices
    }

    /// Bytes towards the host.
    pub fn host_line(&mut self) -> &mut Line {
        &mut self.core.to_host
    }

    pub(crate) fn faults_mut(&mut self) -> &mut FaultState {
        &mut self.core.faults
    }

    /// Counters.
    pub fn stats(&self) -> BusStats {
        self.core.stats
    }

    /// The host sends `bytes` starting at `now`.
    pub fn host_send(&mut self, now: SimTime, bytes: &[u8]) {
        self.to_devices.send(now, bytes, self.config.baud_rate);
    }

    /// The next time a host byte reaches the devices.
    pub fn next_arrival(&self) -> Option<SimTime> {
        self.to_devices.next_arrival()
    }

    /// Feeds every host byte that has arrived by `now` to the devices, executing instructions at
    /// the arrival time of their last byte.
    pub fn receive(&mut self, now: SimTime, plant: &mut dyn Plant) {
        let mut byte = [0u8; 1];
        while let Some(t) = self.to_devices.next_arrival().filter(|&t| t <= now) {
            self.to_devices.receive(t, &mut byte);
            if self
                .last_rx
                .is_some_and(|last| t.since(last) > self.config.inter_byte_timeout)
            {
                // The gap discards whatever partial instruction the devices hold.
                self.decoder.finish();
                self.drain(t, plant);
            }
            self.last_rx = Some(t);
            self.decoder.push(&byte);
            self.drain(t, plant);
        }
    }

    fn drain(&mut self, t: SimTime, plant: &mut dyn Plant) {
        use dyret_firmware_protocol::dynamixel::{DropReason, Event};
        while let Some(event) = self.decoder.next_event() {
            match event {
                Event::Packet { packet, .. } => self.core.dispatch(t, &packet, plant),
                Event::Dropped { reason, bytes, .. } => {
                    self.core.stats.dropped_bytes += bytes.len() as u64;
                    if reason == DropReason::BadCrc {
                        self.core.crc_error(t, bytes);
                    }
                }
            }
        }
    }

    /// Periodic device update (watchdogs, protection, the board's control loop).
    pub fn tick(&mut self, now: SimTime, plant: &mut dyn Plant) {
        for d in &mut self.core.devices {
            d.tick(&mut Ctx { now, plant });
        }
    }
}

impl Core {
    fn listening(&self, index: usize) -> bool {
        let d = &self.devices[index];
        baud_from_code(d.baud_code()) == Some(self.config.baud_rate)
    }

    fn find(&self, id: u8) -> Option<usize> {
        (0..self.devices.len()).find(|&i| self.listening(i) && self.devices[i].id() == id)
    }

    fn dispatch(&mut self, t: SimTime, packet: &Packet<'_>, plant: &mut dyn Plant) {
        if packet.is_status() {
            return;
        }
        self.stats.instructions += 1;
        let id = packet.id();
        let broadcast = id == BROADCAST_ID;
        for i in 0..self.devices.len() {
            if self.listening(i) && (broadcast || self.devices[i].id() == id) {
                self.devices[i].heard(t);
            }
        }
        let code = packet.instruction_code();
        match packet.instruction_params() {
            Ok(params) => self.execute(t, id, code, params, plant),
            Err(ParamsError::UnknownInstruction(_)) => {
                self.unicast_error(t, id, code, ErrorNumber::InstructionError)
            }
            Err(ParamsError::BadParamsLength) => {
                self.unicast_error(t, id, code, ErrorNumber::DataLengthError)
            }
            Err(ParamsError::NotAnInstruction) => {}
        }
    }

    /// A corrupt instruction: a unicast one gets CRC Error (per its Status Return Level).
    fn crc_error(&mut self, t: SimTime, frame: &[u8]) {
        if frame.len() < 8 {
            return;
        }
        self.unicast_error(t, frame[4], frame[7], ErrorNumber::CrcError);
    }

    fn unicast_error(&mut self, t: SimTime, id: u8, code: u8, error: ErrorNumber) {
        if id == BROADCAST_ID {
            return;
        }
        if let Some(i) = self.find(id) {
            if srl_allows(self.devices[i].status_return_level(), code) {
                let start = t.after(self.devices[i].return_delay());
                let alert = self.devices[i].alert();
                self.send_status(start, alert, id, Err(error), 0);
            }
        }
    }

    fn execute(
        &mut self,
        t: SimTime,
        id: u8,
        code: u8,
        params: InstructionParams<'_>,
        plant: &mut dyn Plant,
    ) {
        let broadcast = id == BROADCAST_ID;
        match params {
            InstructionParams::Ping if broadcast => self.broadcast_ping(t),
            InstructionParams::Ping => {
                if let Some(i) = self.find(id) {
                    let d = &self.devices[i];
                    let model = d.model_number().to_le_bytes();
                    let fw = d.firmware_version();
                    self.data[..3].copy_from_slice(&[model[0], model[1], fw]);
                    let start = t.after(d.return_delay());
                    let alert = d.alert();
                    self.send_status(start, alert, id, Ok(()), 3);
                }
            }
            InstructionParams::Read { address, length } if !broadcast => {
                let Some(i) = self.find(id) else { return };
                let srl = self.devices[i].status_return_level();
                let n = usize::from(length);
                self.grow_data(n);
                let result =
                    self.devices[i].read(&mut Ctx { now: t, plant }, address, &mut self.data[..n]);
                if srl_allows(srl, code) {
                    let len = if result.is_ok() { n } else { 0 };
                    let start = t.after(self.devices[i].return_delay());
                    let alert = self.devices[i].alert();
                    self.send_status(start, alert, id, result, len);
                }
            }
            InstructionParams::Read { .. } => {}
            InstructionParams::SyncRead {
                fast,
                address,
                length,
                ids,
            } if broadcast => {
                if fast {
                    self.fast_read(t, ids.iter().map(|&i| (i, address, length)), plant);
                } else {
                    self.chained_read(t, ids.iter().map(|&i| (i, address, length)), plant);
                }
            }
            InstructionParams::BulkRead { fast, entries } if broadcast => {
                let entries = entries.map(|e| (e.id, e.address, e.length));
                if fast {
                    self.fast_read(t, entries, plant);
                } else {
                    self.chained_read(t, entries, plant);
                }
            }
            InstructionParams::SyncRead { .. } | InstructionParams::BulkRead { .. } => {}
            InstructionParams::SyncWrite(entries) if broadcast => {
                let address = entries.address;
                for (dev_id, data) in entries {
                    if let Some(i) = self.find(dev_id) {
                        let _ = self.devices[i].write(&mut Ctx { now: t, plant }, address, data);
                    }
                }
            }
            InstructionParams::BulkWrite(entries) if broadcast => {
                for e in entries {
                    if let Some(i) = self.find(e.id) {
                        let _ =
                            self.devices[i].write(&mut Ctx { now: t, plant }, e.address, e.data);
                    }
                }
            }
            InstructionParams::SyncWrite(_) | InstructionParams::BulkWrite(_) => {}
            other => self.simple(t, id, code, other, plant),
        }
    }

    /// Write, Reg Write, Action, Factory Reset, Reboot, Clear, Control Table Backup: executed by
    /// the addressed device (or all on broadcast); a status only for unicast at level 2.
    fn simple(
        &mut self,
        t: SimTime,
        id: u8,
        code: u8,
        params: InstructionParams<'_>,
        plant: &mut dyn Plant,
    ) {
        let broadcast = id == BROADCAST_ID;
        for i in 0..self.devices.len() {
            if !(self.listening(i) && (broadcast || self.devices[i].id() == id)) {
                continue;
            }
            let srl = self.devices[i].status_return_level();
            let delay = self.devices[i].return_delay();
            let ctx = &mut Ctx {
                now: t,
                plant: &mut *plant,
            };
            let d = &mut self.devices[i];
            // Reboot and Factory Reset answer before restarting: the status shows the old alert.
            let alert_before = d.alert();
            let result = match params {
                InstructionParams::Write { address, data } => d.write(ctx, address, data),
                InstructionParams::RegWrite { address, data } => d.reg_write(ctx, address, data),
                InstructionParams::Action => d.action(ctx),
                InstructionParams::FactoryReset { option } => d.factory_reset(ctx, option),
                InstructionParams::Reboot => d.reboot(ctx),
                InstructionParams::Clear { params } => d.clear(ctx, params),
                InstructionParams::ControlTableBackup { params } => {
                    d.control_table_backup(ctx, params)
                }
                _ => Err(ErrorNumber::InstructionError),
            };
            let restarts = matches!(
                params,
                InstructionParams::Reboot | InstructionParams::FactoryReset { .. }
            );
            let alert = if restarts {
                alert_before
            } else {
                self.devices[i].alert()
            };
            if !broadcast && srl_allows(srl, code) {
                self.send_status(t.after(delay), alert, id, result, 0);
            }
            if !broadcast {
                // One device per ID answers.
                break;
            }
        }
    }

    fn broadcast_ping(&mut self, t: SimTime) {
        let mut order = std::mem::take(&mut self.order);
        order.clear();
        order.extend((0..self.devices.len()).filter(|&i| self.listening(i)));
        order.sort_by_key(|&i| self.devices[i].id());
        let mut ready = t;
        for &i in &order {
            let d = &self.devices[i];
            let id = d.id();
            if self.faults.is_silent(id) {
                continue;
            }
            let model = d.model_number().to_le_bytes();
            let fw = d.firmware_version();
            self.data[..3].copy_from_slice(&[model[0], model[1], fw]);
            let start = ready.after(d.return_delay());
            let alert = d.alert();
            ready = self.send_status(start, alert, id, Ok(()), 3);
        }
        self.order = order;
    }

    /// Sync Read / Bulk Read: each listed device answers in turn.
    fn chained_read(
        &mut self,
        t: SimTime,
        entries: impl Iterator<Item = (u8, u16, u16)>,
        plant: &mut dyn Plant,
    ) {
        let mut ready = t;
        for (id, address, length) in entries {
            let answering = self
                .find(id)
                .filter(|&i| self.devices[i].status_return_level() >= 1)
                .filter(|_| !self.faults.is_silent(id));
            let Some(i) = answering else {
                ready = ready.after(self.config.turn_timeout);
                continue;
            };
            let n = usize::from(length);
            self.grow_data(n);
            let result =
                self.devices[i].read(&mut Ctx { now: t, plant }, address, &mut self.data[..n]);
            let len = if result.is_ok() { n } else { 0 };
            let start = ready.after(self.devices[i].return_delay());
            let alert = self.devices[i].alert();
            ready = self.send_status(start, alert, id, result, len);
        }
    }

    /// Fast Sync Read / Fast Bulk Read: one packet, only if every listed device takes part.
    fn fast_read(
        &mut self,
        t: SimTime,
        entries: impl Iterator<Item = (u8, u16, u16)> + Clone,
        plant: &mut dyn Plant,
    ) {
        let mut total = 0usize;
        let mut first_delay = None;
        for (id, _, length) in entries.clone() {
            let ok = self.find(id).filter(|&i| {
                let d = &self.devices[i];
                d.fast_read_supported()
                    && d.status_return_level() >= 1
                    && !self.faults.is_silent(id)
            });
            let Some(i) = ok else {
                // A device that ignores the instruction leaves no consistent reply to send.
                return;
            };
            first_delay.get_or_insert(self.devices[i].return_delay());
            total += usize::from(length);
        }
        let Some(delay) = first_delay else { return };
        self.grow_data(total);
        let mut errors = Vec::new();
        let mut at = 0;
        for (id, address, length) in entries.clone() {
            let Some(i) = self.find(id) else { return };
            let n = usize::from(length);
            let r = self.devices[i].read(
                &mut Ctx { now: t, plant },
                address,
                &mut self.data[at..at + n],
            );
            let number = r.err().unwrap_or(ErrorNumber::None);
            errors.push(StatusError::new(self.devices[i].alert(), number));
            at += n;
        }
        let mut blocks = Vec::with_capacity(errors.len());
        let mut at = 0;
        for ((id, _, length), error) in entries.zip(errors) {
            let n = usize::from(length);
            blocks.push(FastBlock {
                error,
                id,
                data: &self.data[at..at + n],
            });
            at += n;
        }
        let need = packet_len(total + 4 * blocks.len()) + 8;
        if self.tx.len() < need {
            self.tx.resize(need, 0);
        }
        let Ok(n) = encode_fast_reply(&mut self.tx, &blocks) else {
            return;
        };
        self.stats.replies += 1;
        self.to_host
            .send(t.after(delay), &self.tx[..n], self.config.baud_rate);
    }

    fn grow_data(&mut self, n: usize) {
        if self.data.len() < n {
            self.data.resize(n, 0);
        }
    }

    /// Encodes a status from `id` with `self.data[..len]`, applies the faults and puts it on the
    /// line from `start`; returns when its last byte is on the wire.
    fn send_status(
        &mut self,
        start: SimTime,
        alert: bool,
        id: u8,
        result: Outcome,
        len: usize,
    ) -> SimTime {
        let number = result.err().unwrap_or(ErrorNumber::None);
        let error = StatusError::new(alert, number);
        // Stuffing adds at most one byte per three.
        let need = packet_len(len + 1 + len.div_ceil(3) + 1);
        if self.tx.len() < need {
            self.tx.resize(need, 0);
        }
        let Ok(n) = encode_status(&mut self.tx, id, error, &self.data[..len]) else {
            return start;
        };
        let baud = self.config.baud_rate;
        let step = byte_time(baud);
        if self.faults.is_silent(id) {
            return start;
        }
        self.stats.replies += 1;
        self.faults.corrupt(id, &mut self.tx[..n], &mut self.plan);
        let start = start.after(self.plan.extra_delay);
        let mut end = start.after(step * n as u32);
        if self.plan.any_dropped {
            for (i, (&b, &keep)) in self.tx[..n].iter().zip(&self.plan.keep).enumerate() {
                if keep {
                    end = end.max(self.to_host.send(start.after(step * i as u32), &[b], baud));
                }
            }
        } else {
            end = end.max(self.to_host.send(start, &self.tx[..n], baud));
        }
        end
    }
}
