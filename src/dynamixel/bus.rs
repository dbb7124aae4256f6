//! [`DynamixelBus`]: transactions, deadlines, retries and counters.

use std::time::Duration;

use dyret_firmware_protocol::control_table::{Access, Field};
use dyret_firmware_protocol::dynamixel::{
    encode_action, encode_bulk_read, encode_bulk_write, encode_clear, encode_factory_reset,
    encode_fast_sync_read, encode_ping, encode_read, encode_reboot, encode_reg_write,
    encode_sync_read, encode_sync_write, encode_write, BulkReadEntry, BulkWriteEntry, DecoderStats,
    DropReason, EncodeError, ErrorNumber, Event, FactoryResetOption, Instruction, Packet,
    PacketWriter, StatusError, StreamDecoder, BROADCAST_ID, MAX_DEVICE_ID,
};

use super::error::{BusError, CorruptReason};
use super::reply::{Reply, Store, SyncReadResult};
use super::{DeviceModel, PingInfo};
use crate::transport::{wire_time, Transport, TransportError};

/// Decoder buffer: the longest packet accepted (a 1 KiB read plus stuffing and framing fits).
const DECODER_BYTES: usize = 2048;
/// Longest data a single read, sync read entry or fast read may ask for.
const MAX_READ_BYTES: u16 = 1024;
/// Wire bytes of a status without parameters: header 4, ID, LEN 2, INST, ERR, CRC 2.
const STATUS_OVERHEAD: usize = 11;
/// Number of addressable device IDs (0–252).
const IDS: usize = MAX_DEVICE_ID as usize + 1;
/// Largest Return Delay Time a device can have (254 × 2 µs), assumed until the real one is known.
const MAX_RETURN_DELAY: Duration = Duration::from_micros(508);
/// Reads returning nothing before the deadline passes; guards against a clock that does not move.
const MAX_IDLE_POLLS: u32 = 100_000;
/// Factory default Status Return Level of every device on the bus.
const DEFAULT_STATUS_RETURN_LEVEL: u8 = 2;

/// How often a request is repeated after a timeout or a corrupt reply.
///
/// Status errors and hardware alerts are never retried: the device answered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RetryPolicy {
    /// Extra attempts for Ping.
    pub ping: u8,
    /// Extra attempts for Read.
    pub read: u8,
    /// Extra attempts for Write, Reg Write, Action, Reboot, Clear (default 0: a lost status does not
    /// mean the write was lost; repeat only if the caller asks).
    pub write: u8,
    /// Extra rounds of a Sync/Bulk Read for the devices that failed (default 0: a control loop
    /// prefers fresh data next tick to a late retry now).
    pub sync_read: u8,
}

impl Default for RetryPolicy {
    fn default() -> Self {
        Self {
            ping: 2,
            read: 2,
            write: 0,
            sync_read: 0,
        }
    }
}

/// Settings of a [`DynamixelBus`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BusConfig {
    /// Added once to every reply deadline for the host side: USB frames, the adapter's latency
    /// timer (FTDI at 1 ms), scheduling. 2 ms suits an FTDI adapter with latency timer 1.
    pub usb_margin: Duration,
    /// Retries.
    pub retry: RetryPolicy,
    /// In a Sync/Bulk Read, devices answer in turn; one listed after a silent device answers once the
    /// line has been quiet this long (the actuator board's rule: 3 ms). The deadline is extended by
    /// this much when replies are missing and a later device may still be waiting its turn.
    pub turn_timeout: Duration,
    /// How long a broadcast ping listens. `None`: computed for 253 devices, each sending a 14-byte
    /// reply after the longest possible Return Delay Time.
    pub broadcast_ping_window: Option<Duration>,
    /// After a status with the alert bit, read the device's Hardware Error Status to report its bits
    /// (one extra transaction per alerting device).
    pub read_alert_bits: bool,
}

impl Default for BusConfig {
    fn default() -> Self {
        Self {
            usb_margin: Duration::from_millis(2),
            retry: RetryPolicy::default(),
            turn_timeout: Duration::from_millis(3),
            broadcast_ping_window: None,
            read_alert_bits: true,
        }
    }
}

/// Counters of a bus since it was created.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BusStats {
    /// Instruction packets sent (retries included).
    pub transactions: u64,
    /// Repeated requests.
    pub retries: u64,
    /// Replies that never came (per device).
    pub timeouts: u64,
    /// Replies that came damaged (CRC, truncated, wrong length; per device).
    pub corrupt: u64,
    /// Status packets with an error number.
    pub status_errors: u64,
    /// Status packets with the alert bit.
    pub alerts: u64,
    /// Valid packets discarded because they were not what the bus waited for (other ID, stale,
    /// duplicates, echoes of our own instructions).
    pub unexpected_packets: u64,
    /// Fast Sync Reads that failed and were redone as Sync Reads.
    pub fast_fallbacks: u64,
    /// Bytes written to the transport.
    pub bytes_written: u64,
    /// Bytes read from the transport.
    pub bytes_read: u64,
    /// The stream decoder's packet and drop counts (CRC errors are `dropped(BadCrc)`).
    pub decoder: DecoderStats,
}

/// Proof that the caller means to erase a device's settings: Factory Reset takes one.
///
/// There is deliberately no `Default`; build it with
/// [`FactoryResetConfirmation::erase_settings_of`] naming the same device as the call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FactoryResetConfirmation {
    id: u8,
}

impl FactoryResetConfirmation {
    /// Confirms that the EEPROM settings (ID, baud rate, limits, offsets) of device `id` may be lost.
    #[must_use]
    pub const fn erase_settings_of(id: u8) -> Self {
        Self { id }
    }
}

/// What the bus knows about one device ID.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Profile {
    model: Option<DeviceModel>,
    status_return_level: u8,
    /// `None`: not known, the maximum is assumed for deadlines.
    return_delay: Option<Duration>,
    /// Fast Sync Read: `None` not probed, then the probe's result.
    fast_sync_read: Option<bool>,
}

impl Default for Profile {
    fn default() -> Self {
        Self {
            model: None,
            status_return_level: DEFAULT_STATUS_RETURN_LEVEL,
            return_delay: None,
            fast_sync_read: None,
        }
    }
}

/// Which replies an instruction gets at a Status Return Level (Ping is answered at every level).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ReplyKind {
    /// Read, Sync Read, Bulk Read: level 1 and up.
    Read,
    /// Everything else: level 2 only.
    Write,
}

impl ReplyKind {
    fn answered_at(self, level: u8) -> bool {
        match self {
            Self::Read => level >= 1,
            Self::Write => level >= 2,
        }
    }
}

/// What a write changes in the bus's picture of the device.
#[derive(Debug, Clone, Copy, Default)]
struct WriteEffects {
    status_return_level: Option<u8>,
    return_delay: Option<Duration>,
    new_id: Option<u8>,
}

impl WriteEffects {
    fn any(&self) -> bool {
        self.status_return_level.is_some() || self.return_delay.is_some() || self.new_id.is_some()
    }
}

/// A Dynamixel 2.0 bus over a [`Transport`]. See the [module docs](super).
pub struct DynamixelBus<T: Transport> {
    transport: T,
    config: BusConfig,
    profiles: Vec<Profile>,
    tx: Vec<u8>,
    chunk: Vec<u8>,
    decoder: Box<StreamDecoder<DECODER_BYTES>>,
    single: Store,
    multi: Store,
    ids: Vec<u8>,
    stats: BusStats,
    /// When the last instruction sent has left the wire (transport time).
    sent_until: Duration,
}

impl<T: Transport> std::fmt::Debug for DynamixelBus<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DynamixelBus")
            .field("transport", &self.transport.name())
            .field("baud_rate", &self.transport.baud_rate())
            .field("config", &self.config)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl<T: Transport> DynamixelBus<T> {
    /// A bus on `transport`. Every device is assumed at factory settings (Status Return Level 2, Return
    /// Delay Time unknown) until told or learned otherwise.
    pub fn new(transport: T, config: BusConfig) -> Self {
        Self {
            transport,
            config,
            profiles: vec![Profile::default(); IDS],
            tx: vec![0; 256],
            chunk: vec![0; 512],
            decoder: Box::new(StreamDecoder::new()),
            single: Store::default(),
            multi: Store::default(),
            ids: Vec::with_capacity(IDS),
            stats: BusStats::default(),
            sent_until: Duration::ZERO,
        }
    }

    /// The settings.
    pub fn config(&self) -> &BusConfig {
        &self.config
    }

    /// Changes the settings.
    pub fn config_mut(&mut self) -> &mut BusConfig {
        &mut self.config
    }

    /// The transport.
    pub fn transport(&self) -> &T {
        &self.transport
    }

    /// The transport, mutably (for example to inject faults into a mock bus).
    pub fn transport_mut(&mut self) -> &mut T {
        &mut self.transport
    }

    /// Gives the transport back.
    pub fn into_transport(self) -> T {
        self.transport
    }

    /// Counters so far.
    pub fn stats(&self) -> BusStats {
        BusStats {
            decoder: self.decoder.stats(),
            ..self.stats
        }
    }

    // ----- what the bus knows about each device -----

    fn profile(&self, id: u8) -> Profile {
        self.profiles
            .get(usize::from(id))
            .copied()
            .unwrap_or_default()
    }

    fn profile_mut(&mut self, id: u8) -> Option<&mut Profile> {
        self.profiles.get_mut(usize::from(id))
    }

    /// The model learned from the last ping of `id`.
    pub fn model_of(&self, id: u8) -> Option<DeviceModel> {
        self.profile(id).model
    }

    /// Records the model of `id` without pinging it.
    pub fn assume_model(&mut self, id: u8, model: DeviceModel) {
        if let Some(p) = self.profile_mut(id) {
            p.model = Some(model);
        }
    }

    /// The Status Return Level the bus assumes for `id`.
    pub fn status_return_level(&self, id: u8) -> u8 {
        self.profile(id).status_return_level
    }

    /// Records the Status Return Level of `id` (0–2) without writing it (configured elsewhere);
    /// 254 sets it for every ID.
    pub fn assume_status_return_level(&mut self, id: u8, level: u8) {
        for (i, p) in self.profiles.iter_mut().enumerate() {
            if id == BROADCAST_ID || i == usize::from(id) {
                p.status_return_level = level.min(2);
            }
        }
    }

    /// The Return Delay Time the bus assumes for `id` (`None`: unknown, 508 µs is assumed).
    pub fn return_delay(&self, id: u8) -> Option<Duration> {
        self.profile(id).return_delay
    }

    /// Records the Return Delay Time of `id` without writing it.
    pub fn assume_return_delay(&mut self, id: u8, delay: Duration) {
        if let Some(p) = self.profile_mut(id) {
            p.return_delay = Some(delay.min(MAX_RETURN_DELAY));
        }
    }

    /// Whether Fast Sync Read has been found to work for `id` (`None`: not probed yet).
    pub fn fast_sync_read_support(&self, id: u8) -> Option<bool> {
        self.profile(id).fast_sync_read
    }

    /// Writes the Status Return Level of `id` (its model must be known: ping it first).
    pub fn set_status_return_level(&mut self, id: u8, level: u8) -> Result<(), BusError> {
        let address = self
            .model_for_write(id)?
            .status_return_level_address()
            .ok_or(BusError::Request(
                "status return level address unknown for this model",
            ))?;
        if level > 2 {
            return Err(BusError::Request("status return level must be 0, 1 or 2"));
        }
        self.write(id, address, &[level])
    }

    /// Writes the Return Delay Time of `id` (EEPROM: torque must be off), rounded down to 2 µs.
    pub fn set_return_delay(&mut self, id: u8, delay: Duration) -> Result<(), BusError> {
        let address = self
            .model_for_write(id)?
            .return_delay_address()
            .ok_or(BusError::Request(
                "return delay address unknown for this model",
            ))?;
        let units = u8::try_from(delay.as_micros() / 2)
            .ok()
            .filter(|&u| u <= 254)
            .ok_or(BusError::Request("return delay above 508 µs"))?;
        self.write(id, address, &[units])
    }

    fn model_for_write(&self, id: u8) -> Result<DeviceModel, BusError> {
        if id == BROADCAST_ID {
            // The address differs between the servos and the board: a broadcast would hit the wrong
            // item on one of them.
            return Err(BusError::Request(
                "set each device (or Sync Write the servos), not broadcast",
            ));
        }
        self.profile(id)
            .model
            .ok_or(BusError::Request("model unknown: ping the device first"))
    }

    /// Pings `id` (if its model is not known yet) and reads its Return Delay Time and Status Return
    /// Level, so deadlines and reply expectations match the device.
    pub fn learn_timing(&mut self, id: u8) -> Result<DeviceModel, BusError> {
        let model = match self.profile(id).model {
            Some(m) => m,
            None => self.ping(id)?.model(),
        };
        if let (Some(rdt), Some(srl)) = (
            model.return_delay_address(),
            model.status_return_level_address(),
        ) {
            let delay = self.read_reply(id, rdt, 1)?.data.first().copied();
            let level = self.read_reply(id, srl, 1)?.data.first().copied();
            if let Some(p) = self.profile_mut(id) {
                if let Some(d) = delay {
                    p.return_delay = Some(Duration::from_micros(2 * u64::from(d)));
                }
                if let Some(l) = level {
                    p.status_return_level = l.min(2);
                }
            }
        }
        Ok(model)
    }

    // ----- deadlines -----

    /// Wire time of `bytes` at the transport's baud rate.
    fn wire(&self, bytes: usize) -> Duration {
        wire_time(bytes, self.transport.baud_rate())
    }

    fn return_delay_for_deadline(&self, id: u8) -> Duration {
        self.profile(id).return_delay.unwrap_or(MAX_RETURN_DELAY)
    }

    /// The most wire bytes a status with `params` parameter bytes can take (stuffing can insert one
    /// byte per three of error byte + parameters).
    fn max_status_bytes(params: usize) -> usize {
        STATUS_OVERHEAD + params + (params + 1) / 3
    }

    // ----- transaction plumbing -----

    /// Ready for a new transaction: late bytes of earlier ones are discarded (and counted).
    fn begin(&mut self) -> Result<(), BusError> {
        self.transport.clear_input()?;
        self.decoder.finish();
        while let Some(event) = self.decoder.next_event() {
            if matches!(event, Event::Packet { .. }) {
                self.stats.unexpected_packets += 1;
            }
        }
        Ok(())
    }

    /// Sends `self.tx[..len]`; returns the transport time just before sending.
    fn send(&mut self, len: usize) -> Result<Duration, BusError> {
        let start = self.transport.now();
        let bytes = self
            .tx
            .get(..len)
            .ok_or(BusError::Request("instruction longer than the buffer"))?;
        self.transport.write_all(bytes)?;
        self.stats.transactions += 1;
        self.stats.bytes_written += len as u64;
        self.sent_until = start + wire_time(len, self.transport.baud_rate());
        Ok(start)
    }

    /// Waits until the last instruction sent has left the wire, so that every device on the bus
    /// has it when this returns (what an e-stop confirms). Bytes arriving meanwhile are dropped:
    /// after an unanswered instruction none belong to anything.
    ///
    /// # Errors
    /// The transport failed.
    pub fn wait_sent(&mut self) -> Result<(), BusError> {
        // Out of this machine's output queue first (a serial port's write returns once queued).
        self.transport.drain()?;
        // A few µs past the last stop bit, for the device to take the packet in.
        let until = self.sent_until + Duration::from_micros(10);
        let mut scratch = [0u8; 64];
        // Bounded: each read either waits out the rest or returns a byte that shortens it.
        for _ in 0..1024 {
            let now = self.transport.now();
            if now >= until {
                break;
            }
            if self.transport.read(&mut scratch, until - now)? == 0 {
                break;
            }
        }
        Ok(())
    }

    /// Encodes with `encode` into the reusable buffer, growing it if the packet does not fit.
    fn encode(
        &mut self,
        mut encode: impl FnMut(&mut [u8]) -> Result<usize, EncodeError>,
    ) -> Result<usize, BusError> {
        loop {
            match encode(self.tx.as_mut_slice()) {
                Err(EncodeError::BufferTooSmall) if self.tx.len() < 1 << 17 => {
                    let n = self.tx.len() * 2;
                    self.tx.resize(n, 0);
                }
                other => return other.map_err(BusError::from),
            }
        }
    }

    /// One device, one reply expected: sends `self.tx[..len]` (re-sending on retry), waits for the
    /// status of `id` with `params` parameter bytes. The result is in `self.single.entries[0]`.
    ///
    /// `optional`: a missing reply is not an error (a write that changes the Status Return Level).
    fn single(
        &mut self,
        id: u8,
        len: usize,
        address: u16,
        params: u16,
        retries: u8,
        optional: bool,
    ) -> Result<(), BusError> {
        let reply_bytes = Self::max_status_bytes(usize::from(params));
        let mut attempt = 0u8;
        loop {
            self.begin()?;
            self.single.clear();
            self.single.push(id, address, params);
            let start = self.send(len)?;
            let deadline = start
                + self.wire(len + reply_bytes)
                + self.return_delay_for_deadline(id)
                + self.config.usb_margin;
            self.collect_multi(deadline, false)?;
            let Some(entry) = self.single.entries.first() else {
                return Err(BusError::Request("internal: no entry"));
            };
            let failed = entry.error.as_ref().is_some_and(BusError::is_retryable);
            if failed && optional && matches!(entry.error, Some(BusError::Timeout { .. })) {
                // Silence was one of the two expected outcomes: not a timeout.
                self.stats.timeouts = self.stats.timeouts.saturating_sub(1);
                if let Some(e) = self.single.entries.first_mut() {
                    e.error = None;
                    e.data = Some(0..0);
                }
                return Ok(());
            }
            if failed && attempt < retries {
                attempt += 1;
                self.stats.retries += 1;
                continue;
            }
            return Ok(());
        }
    }

    /// Receives status packets for the pending entries of `self.single` (`use_multi` false) or
    /// `self.multi` until all are in or the deadline passes, extending it for devices that may be
    /// waiting their turn behind a silent one. Marks the rest Timeout or Corrupt.
    fn collect_multi(&mut self, deadline: Duration, use_multi: bool) -> Result<(), BusError> {
        let Self {
            transport,
            decoder,
            chunk,
            stats,
            single,
            multi,
            config,
            profiles,
            ..
        } = self;
        let store = if use_multi { multi } else { single };
        let mut last_received: Option<usize> = None;
        let mut deadline = deadline;
        let received = |s: &Store| s.entries.len() - s.pending_count();
        for round in 0..=store.entries.len() {
            let before = received(store);
            let complete = pump(
                transport,
                decoder,
                chunk,
                stats,
                deadline,
                &mut |event, stats| {
                    on_status_event(store, event, stats, &mut last_received);
                    store.pending_count() == 0
                },
            )?;
            if complete {
                break;
            }
            // A device that waits for a silent predecessor answers after the turn timeout. Worth
            // waiting for only if a device is pending behind the first missing one, and (after the
            // first extension) the last extension brought a reply.
            let progressed = received(store) > before;
            if store.pending_count() < 2
                || config.turn_timeout.is_zero()
                || (round > 0 && !progressed)
            {
                break;
            }
            let baud = transport.baud_rate();
            let mut extra = config.turn_timeout + config.usb_margin;
            for e in store.entries.iter().filter(|e| e.pending) {
                extra += wire_time(Self::max_status_bytes(usize::from(e.length)), baud);
                extra += profiles
                    .get(usize::from(e.id))
                    .and_then(|p| p.return_delay)
                    .unwrap_or(MAX_RETURN_DELAY);
            }
            deadline = transport.now().max(deadline) + extra;
        }
        if store.pending_count() > 0 {
            // Give a packet cut short its verdict (truncated) so its entry is marked corrupt.
            decoder.finish();
            while let Some(event) = decoder.next_event() {
                on_status_event(store, event, stats, &mut last_received);
            }
        }
        for i in 0..store.entries.len() {
            let Some(e) = store.entries.get(i) else {
                continue;
            };
            if !e.pending {
                continue;
            }
            let id = e.id;
            let expected = usize::from(e.length);
            let error = match (e.wrong_length, e.drop_hint) {
                (Some(got), _) => {
                    stats.corrupt += 1;
                    BusError::Corrupt {
                        id,
                        reason: CorruptReason::WrongLength { expected, got },
                    }
                }
                (None, Some(reason)) => {
                    stats.corrupt += 1;
                    BusError::Corrupt {
                        id,
                        reason: CorruptReason::Dropped(reason),
                    }
                }
                (None, None) => {
                    stats.timeouts += 1;
                    BusError::Timeout { id }
                }
            };
            store.fail(i, StatusError::OK, error);
        }
        Ok(())
    }

    /// For entries of `self.multi` with the alert bit, reads Hardware Error Status (if configured)
    /// and turns them into [`BusError::HardwareAlert`] (the data stays available as raw data).
    fn resolve_multi_alerts(&mut self) -> Result<(), BusError> {
        for i in 0..self.multi.entries.len() {
            let Some(e) = self.multi.entries.get(i) else {
                continue;
            };
            if e.error.is_some() || !e.status.alert() {
                continue;
            }
            let id = e.id;
            let bits = self.alert_bits(id)?;
            if let Some(e) = self.multi.entries.get_mut(i) {
                e.error = Some(BusError::HardwareAlert { id, bits });
            }
        }
        Ok(())
    }

    /// Hardware Error Status of `id` after an alert (`None` if not configured, unknown or unreadable).
    fn alert_bits(&mut self, id: u8) -> Result<Option<u8>, BusError> {
        if !self.config.read_alert_bits {
            return Ok(None);
        }
        let model = match self.profile(id).model {
            Some(m) => Some(m),
            None => match self.ping(id) {
                Ok(info) => Some(info.model()),
                Err(BusError::Transport(e)) => return Err(BusError::Transport(e)),
                Err(_) => None,
            },
        };
        let Some(address) = model.and_then(DeviceModel::hardware_error_address) else {
            return Ok(None);
        };
        match self.read_reply(id, address, 1) {
            Ok(reply) => Ok(reply.data.first().copied()),
            Err(BusError::Transport(e)) => Err(BusError::Transport(e)),
            Err(_) => Ok(None),
        }
    }

    /// The single entry's outcome as a [`Reply`] (alert kept as a flag).
    fn single_reply(&mut self) -> Result<Reply<'_>, BusError> {
        let Some(e) = self.single.entries.first_mut() else {
            return Err(BusError::Request("internal: no entry"));
        };
        if let Some(err) = e.error.take() {
            return Err(err);
        }
        let alert = e.status.alert();
        let data = e
            .data
            .clone()
            .and_then(|r| self.single.data.get(r))
            .unwrap_or(&[]);
        Ok(Reply { data, alert })
    }

    /// The single entry's outcome, an alert becoming [`BusError::HardwareAlert`].
    fn single_checked(&mut self, id: u8) -> Result<(), BusError> {
        let alert = self.single_reply()?.alert;
        if alert {
            let bits = self.alert_bits(id)?;
            return Err(BusError::HardwareAlert { id, bits });
        }
        Ok(())
    }

    fn check_answers(&self, id: u8, kind: ReplyKind) -> Result<bool, BusError> {
        if id == BROADCAST_ID {
            return Ok(false);
        }
        if id > MAX_DEVICE_ID {
            return Err(BusError::Encode(EncodeError::InvalidId(id)));
        }
        let level = self.profile(id).status_return_level;
        if kind == ReplyKind::Read && !kind.answered_at(level) {
            return Err(BusError::NoReplyAtLevel { id, level });
        }
        Ok(kind.answered_at(level))
    }

    // ----- ping and scan -----

    /// Pings `id`: model number, firmware version and the alert bit (an alert is not an error here:
    /// a ping asks whether the device is there). Records the model.
    pub fn ping(&mut self, id: u8) -> Result<PingInfo, BusError> {
        if id > MAX_DEVICE_ID {
            return Err(BusError::Request(
                "ping one device at a time; use broadcast_ping",
            ));
        }
        let len = self.encode(|b| encode_ping(b, id))?;
        self.single(id, len, 0, 3, self.config.retry.ping, false)?;
        let reply = self.single_reply()?;
        let info = ping_info(reply.data, reply.alert).ok_or(BusError::Corrupt {
            id,
            reason: CorruptReason::WrongLength {
                expected: 3,
                got: reply.data.len(),
            },
        })?;
        if let Some(p) = self.profile_mut(id) {
            p.model = Some(info.model());
        }
        Ok(info)
    }

    /// Broadcast ping: every device that answers, sorted by ID. Listens for the whole window (see
    /// [`BusConfig::broadcast_ping_window`]): a device with a high ID may answer last. Records models.
    pub fn broadcast_ping(&mut self) -> Result<Vec<(u8, PingInfo)>, BusError> {
        self.begin()?;
        let len = self.encode(|b| encode_ping(b, BROADCAST_ID))?;
        let window = self.config.broadcast_ping_window.unwrap_or_else(|| {
            self.wire(IDS * Self::max_status_bytes(3)) + MAX_RETURN_DELAY * IDS as u32
        });
        let start = self.send(len)?;
        let deadline = start + self.wire(len) + window + self.config.usb_margin;
        let mut found: Vec<(u8, PingInfo)> = Vec::new();
        let Self {
            transport,
            decoder,
            chunk,
            stats,
            ..
        } = self;
        let mut on = |event: Event<'_>, stats: &mut BusStats| {
            if let Event::Packet { packet, .. } = event {
                match status_parts(&packet) {
                    Some((id, status, params)) if id <= MAX_DEVICE_ID => {
                        match ping_info(params, status.alert()) {
                            Some(info) if !found.iter().any(|(f, _)| *f == id) => {
                                found.push((id, info));
                            }
                            _ => stats.unexpected_packets += 1,
                        }
                    }
                    _ => stats.unexpected_packets += 1,
                }
            }
            false
        };
        pump(transport, decoder, chunk, stats, deadline, &mut on)?;
        found.sort_by_key(|(id, _)| *id);
        for &(id, info) in &found {
            if let Some(p) = self.profile_mut(id) {
                p.model = Some(info.model());
            }
        }
        Ok(found)
    }

    // ----- registers -----

    /// Reads `length` bytes at `address` of `id`. A status with the alert bit becomes
    /// [`BusError::HardwareAlert`]; use [`Self::read_reply`] to get the data anyway.
    pub fn read(&mut self, id: u8, address: u16, length: u16) -> Result<&[u8], BusError> {
        self.read_transaction(id, address, length)?;
        self.single_checked(id)?;
        Ok(self.single_reply()?.data)
    }

    /// Reads like [`Self::read`] but reports the alert bit in the [`Reply`] instead of as an error.
    pub fn read_reply(&mut self, id: u8, address: u16, length: u16) -> Result<Reply<'_>, BusError> {
        self.read_transaction(id, address, length)?;
        self.single_reply()
    }

    fn read_transaction(&mut self, id: u8, address: u16, length: u16) -> Result<(), BusError> {
        if id > MAX_DEVICE_ID {
            return Err(BusError::Request("a read needs one device ID"));
        }
        if length == 0 || length > MAX_READ_BYTES {
            return Err(BusError::Request("read length must be 1..=1024"));
        }
        self.check_answers(id, ReplyKind::Read)?;
        let len = self.encode(|b| encode_read(b, id, address, length))?;
        self.single(id, len, address, length, self.config.retry.read, false)
    }

    /// Reads a typed field (sign-extended per the field).
    pub fn read_field(&mut self, id: u8, field: &Field) -> Result<i64, BusError> {
        let data = self.read(id, field.address, u16::from(field.size))?;
        field
            .decode(data)
            .ok_or(BusError::Request("field size is not 1, 2 or 4"))
    }

    fn check_field(field: &Field, value: i64, out: &mut [u8; 4]) -> Result<usize, BusError> {
        if field.access != Access::RW {
            return Err(BusError::ReadOnly { field: field.name });
        }
        field.encode(value, out).ok_or(BusError::OutOfRange {
            field: field.name,
            value,
            min: field.min,
            max: field.max,
        })
    }

    /// Writes a typed field after checking access and range (nothing is sent otherwise).
    pub fn write_field(&mut self, id: u8, field: &Field, value: i64) -> Result<(), BusError> {
        let mut bytes = [0u8; 4];
        let n = Self::check_field(field, value, &mut bytes)?;
        self.write(id, field.address, bytes.get(..n).unwrap_or(&[]))
    }

    /// Writes `data` at `address` of `id` (254: every device, no reply). At Status Return Level 1 or
    /// 0 no reply is awaited. An alert becomes [`BusError::HardwareAlert`] (the write was executed).
    ///
    /// A broadcast reaches the actuator board too, whose table differs from the servos' (MX 68,
    /// Status Return Level, is the board's Channel Enable\[4\]): prefer a Sync Write to the servo IDs.
    pub fn write(&mut self, id: u8, address: u16, data: &[u8]) -> Result<(), BusError> {
        let answered = self.write_transaction(id, address, data, false)?;
        if answered {
            self.single_checked(id)?;
        }
        Ok(())
    }

    /// Writes like [`Self::write`] but reports the alert bit instead of failing on it. Returns
    /// `None` when no reply was awaited (broadcast or Status Return Level below 2).
    pub fn write_reply(
        &mut self,
        id: u8,
        address: u16,
        data: &[u8],
    ) -> Result<Option<Reply<'_>>, BusError> {
        if self.write_transaction(id, address, data, false)? {
            self.single_reply().map(Some)
        } else {
            Ok(None)
        }
    }

    /// Reg Write: like [`Self::write`], executed at the next [`Self::action`].
    pub fn reg_write(&mut self, id: u8, address: u16, data: &[u8]) -> Result<(), BusError> {
        if self.write_transaction(id, address, data, true)? {
            self.single_checked(id)?;
        }
        Ok(())
    }

    /// What a write of `data` at `address` changes in the bus's record of device `id`.
    fn write_effects(&self, id: u8, address: u16, data: &[u8]) -> WriteEffects {
        let model = if id == BROADCAST_ID {
            None
        } else {
            self.profile(id).model
        };
        let byte_at = |a: Option<u16>| -> Option<u8> {
            let a = a?;
            let off = usize::from(a.checked_sub(address)?);
            data.get(off).copied()
        };
        let model = model.unwrap_or(DeviceModel::Unknown(0));
        WriteEffects {
            status_return_level: byte_at(model.status_return_level_address()),
            return_delay: byte_at(model.return_delay_address())
                .map(|u| Duration::from_micros(2 * u64::from(u))),
            new_id: byte_at(model.id_address()),
        }
    }

    /// Returns whether a reply was awaited (and is in `self.single`).
    fn write_transaction(
        &mut self,
        id: u8,
        address: u16,
        data: &[u8],
        registered: bool,
    ) -> Result<bool, BusError> {
        let effects = self.write_effects(id, address, data);
        let answered = self.check_answers(id, ReplyKind::Write)?;
        let len = if registered {
            self.encode(|b| encode_reg_write(b, id, address, data))?
        } else {
            self.encode(|b| encode_write(b, id, address, data))?
        };
        if !answered {
            self.begin()?;
            self.send(len)?;
            if registered {
                return Ok(false);
            }
            if id == BROADCAST_ID {
                // Every device applies the bytes at its own model's addresses.
                for device in 0..=MAX_DEVICE_ID {
                    if self.profile(device).model.is_some() {
                        let mut e = self.write_effects(device, address, data);
                        e.new_id = None;
                        self.apply_effects(device, e);
                    }
                }
            } else {
                self.apply_effects(id, effects);
            }
            return Ok(false);
        }
        // A write that changes the reply rules may be answered under the old or the new ones.
        let optional =
            effects.status_return_level.is_some_and(|l| l < 2) || effects.new_id.is_some();
        // The reply may come after the old or the new Return Delay Time: wait for the longer.
        let old_delay = self.profile(id).return_delay;
        if let (Some(new), Some(p)) = (effects.return_delay, self.profile_mut(id)) {
            p.return_delay = Some(old_delay.unwrap_or(MAX_RETURN_DELAY).max(new));
        }
        let sent = self.single(id, len, address, 0, self.config.retry.write, optional);
        if let Some(p) = self.profile_mut(id) {
            p.return_delay = old_delay;
        }
        sent?;
        let ok = self
            .single
            .entries
            .first()
            .is_some_and(|e| e.error.is_none());
        if ok && !registered {
            self.apply_effects(id, effects);
        }
        Ok(true)
    }

    fn apply_effects(&mut self, id: u8, effects: WriteEffects) {
        if !effects.any() {
            return;
        }
        if let Some(p) = self.profile_mut(id) {
            if let Some(level) = effects.status_return_level {
                p.status_return_level = level.min(2);
            }
            if let Some(delay) = effects.return_delay {
                p.return_delay = Some(delay);
            }
        }
        if let Some(new_id) = effects.new_id.filter(|&n| n <= MAX_DEVICE_ID && n != id) {
            let moved = self.profile(id);
            if let Some(p) = self.profile_mut(new_id) {
                *p = moved;
            }
            if let Some(p) = self.profile_mut(id) {
                *p = Profile::default();
            }
        }
    }

    /// Action: executes registered writes on `id` (254: on every device, no reply).
    pub fn action(&mut self, id: u8) -> Result<(), BusError> {
        let len = self.encode(|b| encode_action(b, id))?;
        self.simple_instruction(id, len, true)
    }

    /// Sends an instruction whose status carries no parameters; waits only if it will be answered.
    fn simple_instruction(
        &mut self,
        id: u8,
        len: usize,
        alert_is_error: bool,
    ) -> Result<(), BusError> {
        if !self.check_answers(id, ReplyKind::Write)? {
            self.begin()?;
            self.send(len)?;
            return Ok(());
        }
        self.single(id, len, 0, 0, self.config.retry.write, false)?;
        if alert_is_error {
            self.single_checked(id)
        } else {
            self.single_reply().map(|_| ())
        }
    }

    /// Reboot: the device restarts (RAM back to defaults, hardware errors re-evaluated; the only way
    /// to re-enable torque after a shutdown). An alert in the reply is expected and not an error.
    pub fn reboot(&mut self, id: u8) -> Result<(), BusError> {
        let len = self.encode(|b| encode_reboot(b, id))?;
        self.simple_instruction(id, len, false)?;
        // Status Return Level is in RAM: back to its default.
        if id == BROADCAST_ID {
            self.assume_status_return_level(BROADCAST_ID, DEFAULT_STATUS_RETURN_LEVEL);
        } else if let Some(p) = self.profile_mut(id) {
            p.status_return_level = DEFAULT_STATUS_RETURN_LEVEL;
        }
        Ok(())
    }

    /// Clear with option `option` (0x01: multi-turn revolution count) and the protocol's key.
    pub fn clear(&mut self, id: u8, option: u8) -> Result<(), BusError> {
        let len = self.encode(|b| encode_clear(b, id, option))?;
        self.simple_instruction(id, len, true)
    }

    /// Factory Reset of one device (never broadcast). `confirm` must name `id`. Afterwards the bus
    /// forgets what it knew of `id` (its ID may have changed to the factory default).
    pub fn factory_reset(
        &mut self,
        id: u8,
        option: FactoryResetOption,
        confirm: FactoryResetConfirmation,
    ) -> Result<(), BusError> {
        if id > MAX_DEVICE_ID {
            return Err(BusError::Request("factory reset is refused for broadcast"));
        }
        if confirm.id != id {
            return Err(BusError::ConfirmationMismatch {
                id,
                confirmed: confirm.id,
            });
        }
        let len = self.encode(|b| encode_factory_reset(b, id, option))?;
        let result = self.simple_instruction(id, len, false);
        if let Some(p) = self.profile_mut(id) {
            *p = Profile {
                model: p.model,
                ..Profile::default()
            };
        }
        result
    }

    // ----- many devices -----

    /// Sync Write of `length` bytes at `address`: one `(id, data)` per device, no reply.
    pub fn sync_write(
        &mut self,
        address: u16,
        length: u16,
        entries: &[(u8, &[u8])],
    ) -> Result<(), BusError> {
        let len = self.encode(|b| encode_sync_write(b, address, length, entries))?;
        self.begin()?;
        self.send(len)?;
        for &(id, data) in entries {
            self.note_write(id, address, data);
        }
        Ok(())
    }

    /// Updates the record of `id` after an unanswered write of `data` at `address`.
    fn note_write(&mut self, id: u8, address: u16, data: &[u8]) {
        let effects = self.write_effects(id, address, data);
        self.apply_effects(id, effects);
    }

    /// Sync Write of one typed field: `(id, raw value)` per device, each checked against the field.
    pub fn sync_write_field(
        &mut self,
        field: &Field,
        values: &[(u8, i64)],
    ) -> Result<(), BusError> {
        for &(_, v) in values {
            Self::check_field(field, v, &mut [0; 4])?;
        }
        let size = usize::from(field.size);
        let len = self.encode(|b| {
            let mut w = PacketWriter::instruction(b, BROADCAST_ID, Instruction::SyncWrite)?;
            w.push_u16(field.address)?.push_u16(u16::from(field.size))?;
            for &(id, value) in values {
                if id > MAX_DEVICE_ID {
                    return Err(EncodeError::InvalidId(id));
                }
                let bytes = value.to_le_bytes();
                w.push(&[id])?.push(bytes.get(..size).unwrap_or(&[]))?;
            }
            w.finish()
        })?;
        self.begin()?;
        self.send(len)?;
        for &(id, value) in values {
            let bytes = value.to_le_bytes();
            self.note_write(id, field.address, bytes.get(..size).unwrap_or(&[]));
        }
        Ok(())
    }

    /// Bulk Write: a different range per device, no reply.
    pub fn bulk_write(&mut self, entries: &[BulkWriteEntry<'_>]) -> Result<(), BusError> {
        let len = self.encode(|b| encode_bulk_write(b, entries))?;
        self.begin()?;
        self.send(len)?;
        for e in entries {
            self.note_write(e.id, e.address, e.data);
        }
        Ok(())
    }

    /// Fills `self.multi` with the entries and `self.ids` with the IDs to put in the request,
    /// failing at once (per ID) the devices that will not answer (Status Return Level 0).
    fn prepare_multi(
        &mut self,
        entries: impl Iterator<Item = (u8, u16, u16)>,
    ) -> Result<(), BusError> {
        self.multi.clear();
        self.ids.clear();
        for (id, address, length) in entries {
            if id > MAX_DEVICE_ID {
                return Err(BusError::Encode(EncodeError::InvalidId(id)));
            }
            if length == 0 || length > MAX_READ_BYTES {
                return Err(BusError::Request("read length must be 1..=1024"));
            }
            if self.multi.entries.iter().any(|e| e.id == id) {
                return Err(BusError::Request("an ID is listed twice"));
            }
            self.multi.push(id, address, length);
            let level = self.profile(id).status_return_level;
            if ReplyKind::Read.answered_at(level) {
                self.ids.push(id);
            } else {
                let i = self.multi.entries.len() - 1;
                self.multi
                    .fail(i, StatusError::OK, BusError::NoReplyAtLevel { id, level });
            }
        }
        Ok(())
    }

    fn multi_deadline(&self, start: Duration, tx_len: usize) -> Duration {
        let mut t = start + self.wire(tx_len) + self.config.usb_margin;
        for e in self.multi.entries.iter().filter(|e| e.pending) {
            t += self.wire(Self::max_status_bytes(usize::from(e.length)));
            t += self.return_delay_for_deadline(e.id);
        }
        t
    }

    /// Sync Read of `length` bytes at `address` from each of `ids`. Never fails because of one
    /// device: each gets its data or its error (timeout, corrupt, status, hardware alert).
    pub fn sync_read(
        &mut self,
        address: u16,
        length: u16,
        ids: &[u8],
    ) -> Result<SyncReadResult<'_>, BusError> {
        self.prepare_multi(ids.iter().map(|&id| (id, address, length)))?;
        self.run_sync_read(address, length)?;
        for _ in 0..self.config.retry.sync_read {
            if !self.retry_failed_multi(|bus, ids| {
                let len = bus.encode(|b| encode_sync_read(b, address, length, ids))?;
                Ok(len)
            })? {
                break;
            }
        }
        self.resolve_multi_alerts()?;
        Ok(SyncReadResult { store: &self.multi })
    }

    fn run_sync_read(&mut self, address: u16, length: u16) -> Result<(), BusError> {
        if self.ids.is_empty() {
            return Ok(());
        }
        let ids = std::mem::take(&mut self.ids);
        let len = self.encode(|b| encode_sync_read(b, address, length, &ids));
        self.ids = ids;
        let len = len?;
        self.begin()?;
        let start = self.send(len)?;
        let deadline = self.multi_deadline(start, len);
        self.collect_multi(deadline, true)
    }

    /// Re-requests the entries of `self.multi` that timed out or came corrupt. Returns whether any
    /// were re-requested.
    fn retry_failed_multi(
        &mut self,
        mut encode: impl FnMut(&mut Self, &[u8]) -> Result<usize, BusError>,
    ) -> Result<bool, BusError> {
        self.ids.clear();
        for e in &mut self.multi.entries {
            if e.error.as_ref().is_some_and(BusError::is_retryable) {
                e.error = None;
                e.pending = true;
                e.drop_hint = None;
                e.wrong_length = None;
                self.ids.push(e.id);
            }
        }
        if self.ids.is_empty() {
            return Ok(false);
        }
        self.stats.retries += 1;
        let ids = std::mem::take(&mut self.ids);
        let len = encode(self, &ids);
        self.ids = ids;
        let len = len?;
        self.begin()?;
        let start = self.send(len)?;
        let deadline = self.multi_deadline(start, len);
        self.collect_multi(deadline, true)?;
        Ok(true)
    }

    /// Bulk Read: a different range per device, one reply each; per-device outcomes as for Sync Read.
    pub fn bulk_read(&mut self, entries: &[BulkReadEntry]) -> Result<SyncReadResult<'_>, BusError> {
        self.prepare_multi(entries.iter().map(|e| (e.id, e.address, e.length)))?;
        if !self.ids.is_empty() {
            let ids = std::mem::take(&mut self.ids);
            let len = self.encode(|b| encode_bulk_read_answering(b, entries, &ids));
            self.ids = ids;
            let len = len?;
            self.begin()?;
            let start = self.send(len)?;
            let deadline = self.multi_deadline(start, len);
            self.collect_multi(deadline, true)?;
        }
        for _ in 0..self.config.retry.sync_read {
            if !self.retry_failed_multi(|bus, ids| {
                bus.encode(|b| encode_bulk_read_answering(b, entries, ids))
            })? {
                break;
            }
        }
        self.resolve_multi_alerts()?;
        Ok(SyncReadResult { store: &self.multi })
    }

    /// Fast Sync Read: one reply packet for all `ids`. If the reply does not come or cannot be split,
    /// every device gets that error (no fallback; see [`Self::sync_read_auto`]).
    pub fn fast_sync_read(
        &mut self,
        address: u16,
        length: u16,
        ids: &[u8],
    ) -> Result<SyncReadResult<'_>, BusError> {
        self.prepare_multi(ids.iter().map(|&id| (id, address, length)))?;
        self.run_fast_sync_read(address, length)?;
        self.resolve_multi_alerts()?;
        Ok(SyncReadResult { store: &self.multi })
    }

    /// Whether the fast attempt delivered every entry it asked for (no timeout/corrupt).
    fn run_fast_sync_read(&mut self, address: u16, length: u16) -> Result<bool, BusError> {
        if self.ids.is_empty() {
            return Ok(true);
        }
        let ids = std::mem::take(&mut self.ids);
        let len = self.encode(|b| encode_fast_sync_read(b, address, length, &ids));
        let count = ids.len();
        self.ids = ids;
        let len = len?;
        self.begin()?;
        let start = self.send(len)?;
        // One packet: 8 header bytes + (ERR ID data CRC) per device, never stuffed.
        let mut deadline =
            start + self.wire(len + 8 + count * (usize::from(length) + 4)) + self.config.usb_margin;
        for &id in &self.ids {
            deadline += self.return_delay_for_deadline(id);
        }
        let Self {
            transport,
            decoder,
            chunk,
            stats,
            multi,
            ..
        } = self;
        let mut drop_hint: Option<DropReason> = None;
        let mut on = |event: Event<'_>, stats: &mut BusStats| match event {
            Event::Packet { packet, .. } => {
                if packet.is_status() && packet.id() == BROADCAST_ID {
                    split_fast_reply(multi, &packet, length, count, stats);
                    true
                } else {
                    stats.unexpected_packets += 1;
                    false
                }
            }
            Event::Dropped { reason, .. } => {
                drop_hint.get_or_insert(reason);
                false
            }
        };
        let complete = pump(transport, decoder, chunk, stats, deadline, &mut on)?;
        if !complete {
            decoder.finish();
            while let Some(event) = decoder.next_event() {
                on(event, stats);
            }
        }
        let mut all_ok = true;
        for i in 0..multi.entries.len() {
            let Some(e) = multi.entries.get(i) else {
                continue;
            };
            if !e.pending {
                if matches!(e.error, Some(BusError::Corrupt { .. })) {
                    all_ok = false;
                }
                continue;
            }
            all_ok = false;
            let id = e.id;
            let error = match drop_hint {
                Some(reason) => {
                    stats.corrupt += 1;
                    BusError::Corrupt {
                        id,
                        reason: CorruptReason::Dropped(reason),
                    }
                }
                None => {
                    stats.timeouts += 1;
                    BusError::Timeout { id }
                }
            };
            multi.fail(i, StatusError::OK, error);
        }
        Ok(all_ok)
    }

    /// Sync Read that uses Fast Sync Read when every listed device supports it.
    ///
    /// Devices not probed yet are probed with this very request: if the fast reply comes and
    /// splits, they are remembered as capable; if any stays silent or the reply is malformed, they
    /// are remembered as not capable. Whenever the fast attempt fails, the same data is fetched by
    /// a plain Sync Read, so the caller always gets per-device outcomes.
    pub fn sync_read_auto(
        &mut self,
        address: u16,
        length: u16,
        ids: &[u8],
    ) -> Result<SyncReadResult<'_>, BusError> {
        let mut use_fast = !ids.is_empty();
        let mut probing = false;
        for &id in ids {
            let p = self.profile(id);
            let may = p.model.is_none_or(DeviceModel::may_support_fast_read);
            match p.fast_sync_read {
                Some(false) => use_fast = false,
                None if !may => use_fast = false,
                None => probing = true,
                Some(true) => {}
            }
        }
        if use_fast {
            self.prepare_multi(ids.iter().map(|&id| (id, address, length)))?;
            let ok = self.run_fast_sync_read(address, length)?;
            if probing {
                for &id in ids {
                    if let Some(p) = self.profile_mut(id) {
                        if p.fast_sync_read.is_none() {
                            p.fast_sync_read = Some(ok);
                        }
                    }
                }
            }
            if ok {
                self.resolve_multi_alerts()?;
                return Ok(SyncReadResult { store: &self.multi });
            }
            self.stats.fast_fallbacks += 1;
        }
        self.sync_read(address, length, ids)
    }
}

/// Bulk Read of the `entries` whose ID is in `only`.
fn encode_bulk_read_answering(
    buf: &mut [u8],
    entries: &[BulkReadEntry],
    only: &[u8],
) -> Result<usize, EncodeError> {
    if only.len() == entries.len() {
        return encode_bulk_read(buf, entries);
    }
    let mut w = PacketWriter::instruction(buf, BROADCAST_ID, Instruction::BulkRead)?;
    for e in entries.iter().filter(|e| only.contains(&e.id)) {
        w.push(&[e.id])?.push_u16(e.address)?.push_u16(e.length)?;
    }
    w.finish()
}

/// ID, error byte and parameters of a status packet.
fn status_parts<'a>(packet: &Packet<'a>) -> Option<(u8, StatusError, &'a [u8])> {
    let status = packet.status_error()?;
    Some((packet.id(), status, packet.params()))
}

fn ping_info(params: &[u8], alert: bool) -> Option<PingInfo> {
    match params {
        [lo, hi, fw] => Some(PingInfo {
            model_number: u16::from_le_bytes([*lo, *hi]),
            firmware_version: *fw,
            alert,
        }),
        _ => None,
    }
}

/// Files one event of a transaction into `store`.
fn on_status_event(
    store: &mut Store,
    event: Event<'_>,
    stats: &mut BusStats,
    last_received: &mut Option<usize>,
) {
    match event {
        Event::Packet { packet, .. } => {
            let Some((id, status, params)) = status_parts(&packet) else {
                // An instruction: the echo of our own on some adapters, or another host.
                stats.unexpected_packets += 1;
                return;
            };
            let Some(i) = store.pending_index(id) else {
                stats.unexpected_packets += 1;
                return;
            };
            *last_received = Some(last_received.map_or(i, |l| l.max(i)));
            if status.alert() {
                stats.alerts += 1;
            }
            let expected = store.entries.get(i).map_or(0, |e| usize::from(e.length));
            if status.number() != ErrorNumber::None {
                stats.status_errors += 1;
                store.fail(
                    i,
                    status,
                    BusError::Status {
                        id,
                        error: status.number(),
                        alert: status.alert(),
                    },
                );
            } else if params.len() != expected {
                // Not the reply awaited (a late reply to an earlier request, most likely): discard.
                stats.unexpected_packets += 1;
                if let Some(e) = store.entries.get_mut(i) {
                    e.wrong_length = Some(params.len());
                }
            } else {
                store.accept(i, status, params);
            }
        }
        Event::Dropped { reason, .. } => {
            // Replies come in request order: damaged bytes belong to the first device still pending
            // after the last one heard from.
            let from = last_received.map_or(0, |l| l + 1);
            if let Some(e) = store.entries.iter_mut().skip(from).find(|e| e.pending) {
                e.drop_hint.get_or_insert(reason);
            } else if let Some(e) = store.entries.iter_mut().find(|e| e.pending) {
                e.drop_hint.get_or_insert(reason);
            }
        }
    }
}

/// Splits a Fast Sync Read reply into `store`'s pending entries (request order).
fn split_fast_reply(
    store: &mut Store,
    packet: &Packet<'_>,
    length: u16,
    count: usize,
    stats: &mut BusStats,
) {
    fn fail_pending(store: &mut Store, reason: CorruptReason, stats: &mut BusStats) {
        while let Some(i) = store.entries.iter().position(|e| e.pending) {
            let id = store.entries.get(i).map_or(0, |e| e.id);
            stats.corrupt += 1;
            store.fail(i, StatusError::OK, BusError::Corrupt { id, reason });
        }
    }
    let blocks = match packet.fast_sync_read_blocks(length, count) {
        Ok(b) => b,
        Err(e) => return fail_pending(store, CorruptReason::FastReply(e), stats),
    };
    for block in blocks {
        // Blocks come in request order; the first pending entry is the next one listed.
        let Some(i) = store.entries.iter().position(|e| e.pending) else {
            break;
        };
        let expected_id = store.entries.get(i).map_or(0, |e| e.id);
        match block {
            Err(e) => return fail_pending(store, CorruptReason::FastReply(e), stats),
            Ok(b) if b.id != expected_id => {
                stats.corrupt += 1;
                store.fail(
                    i,
                    b.error,
                    BusError::Corrupt {
                        id: expected_id,
                        reason: CorruptReason::FastBlockId {
                            expected: expected_id,
                            got: b.id,
                        },
                    },
                );
            }
            Ok(b) => {
                if b.error.alert() {
                    stats.alerts += 1;
                }
                if b.error.number() != ErrorNumber::None {
                    stats.status_errors += 1;
                    store.fail(
                        i,
                        b.error,
                        BusError::Status {
                            id: expected_id,
                            error: b.error.number(),
                            alert: b.error.alert(),
                        },
                    );
                } else {
                    store.accept(i, b.error, b.data);
                }
            }
        }
    }
}

/// Reads from `transport` into `decoder` until `on` returns true for an event (returns true) or the
/// deadline (transport time) passes (returns false).
fn pump<T: Transport>(
    transport: &mut T,
    decoder: &mut StreamDecoder<DECODER_BYTES>,
    chunk: &mut [u8],
    stats: &mut BusStats,
    deadline: Duration,
    on: &mut dyn FnMut(Event<'_>, &mut BusStats) -> bool,
) -> Result<bool, TransportError> {
    while let Some(event) = decoder.next_event() {
        if on(event, stats) {
            return Ok(true);
        }
    }
    let mut idle = 0u32;
    loop {
        let now = transport.now();
        if now >= deadline {
            return Ok(false);
        }
        let n = transport.read(chunk, deadline - now)?;
        if n == 0 {
            idle += 1;
            if idle > MAX_IDLE_POLLS {
                return Ok(false);
            }
            continue;
        }
        idle = 0;
        stats.bytes_read += n as u64;
        let mut rest = chunk.get(..n).unwrap_or(&[]);
        while !rest.is_empty() {
            let taken = decoder.push(rest);
            rest = rest.get(taken..).unwrap_or(&[]);
            let mut any = false;
            while let Some(event) = decoder.next_event() {
                any = true;
                if on(event, stats) {
                    // Bytes after the awaited reply are stray; the next transaction clears them.
                    return Ok(true);
                }
            }
            if taken == 0 && !any {
                break;
            }
        }
    }
}
