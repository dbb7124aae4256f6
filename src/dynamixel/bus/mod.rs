//! [`DynamixelBus`]: transactions, deadlines, retries and counters. Its parts: `profile` (what it
//! knows about each ID), `exchange` (one request and its replies on the wire, with deadlines),
//! `instructions` (the protocol's instructions as transactions).

mod exchange;
mod instructions;
mod profile;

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
}
