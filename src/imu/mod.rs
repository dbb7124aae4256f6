//! The Xsens MTi-30 AHRS over any [`Transport`](crate::transport::Transport) (Xbus; the protocol
//! in `firmware-protocol/XBUS.md` and `docs/imu.md`, codec in `dyret_firmware_protocol::xbus`).
//!
//! # Bring-up
//! [`Mti30::open`] = [`Mti30::connect`] + [`Mti30::configure_output`] + [`Mti30::start_measurement`]:
//! 1. **Config state.** GoToConfig is sent and resent (up to [`MtiOptions::goto_config_attempts`], 30
//!    as in the public drivers, every [`MtiOptions::goto_config_interval`]) while MTData2 keeps
//!    arriving. A WakeUp (the device just powered up or reset) is answered with WakeUpAck, which keeps
//!    it in Config state. If nothing acks, Reset is the fallback: wait for WakeUp, answer it, confirm
//!    with GoToConfig ([`ImuError::NoConfigState`] if even that fails).
//! 2. **Identity.** ReqDID, ReqProductCode, ReqFWRev → [`DeviceInfo`].
//! 3. **Output.** The configuration (default [`default_output`]: PacketCounter, SampleTimeFine,
//!    Quaternion, Acceleration, RateOfTurn, StatusWord at 100 Hz) is checked with
//!    `OutputConfiguration::bandwidth` against the line (baud/10 bytes/s, 8N1) and refused *before
//!    anything is sent* with [`ImuError::OutputTooLarge`] and the numbers. The device's ack (what it
//!    applied: it rounds rates to its internal clocks) is stored and returned.
//! 4. **Measurement.** GoToMeasurement; then samples.
//!
//! # Samples
//! [`Mti30::poll_samples`] (non-blocking, for the control loop: one call per tick; drains what has
//! arrived into the caller's `Vec`, no allocation when it has capacity) or [`Mti30::next_sample`]
//! (blocking with a timeout). Each MTData2 message is one output instant; items at lower rates arrive
//! in fewer messages, so fields a message does not carry are held from earlier ones and
//! [`ImuSample::fresh`] says which came now. Messages of the same instant (same SampleTimeFine, or same
//! PacketCounter without time) merge into one sample while it has not been handed out.
//! SampleTimeFine (u32, 10 kHz) is unwrapped into monotonic `sample_time_ticks`; PacketCounter (u16)
//! gaps give `dropped_before` (wraps handled). A device Error while measuring surfaces as
//! [`ImuError::Device`]; no sample for [`MtiOptions::stale_after`] is [`ImuError::Stale`], which the
//! safety layer can act on. A WakeUp while measuring (the device rebooted) is not answered, so the
//! device resumes measuring by itself with its stored configuration; the driver re-anchors its time
//! base (sensor time continues monotonic, the restarted PacketCounter reports no gap).
//!
//! # Baud rates
//! The [`Transport`](crate::transport::Transport) trait has no way to change the line rate, so the driver
//! takes an optional [`BaudSwitch`] hook: a closure that puts the transport at a given rate (for a
//! [`SerialTransport`] [`serial_baud_switch`] changes the
//! open port's rate; a reopen callback works as well). [`Mti30::probe`] tries
//! [`MtiOptions::probe_bauds`] in turn until a valid frame comes back; [`Mti30::set_baud_rate`] sends
//! SetBaudrate, then Reset (the MTi applies a new rate at reset), switches the line and answers WakeUp.
//! Without a hook, [`Mti30::connect`] works at the transport's rate only.

mod driver;
pub mod sample;

use std::time::Duration;

use dyret_firmware_protocol::xbus::{
    BandwidthError, ErrorCode, FirmwareRevision, OutputConfiguration, OutputSetting,
};

pub use driver::{baud_code, check_fits, DeviceState, Mti30};
pub use sample::{Fresh, ImuSample, SampleAssembler};

use crate::transport::serial::SerialTransport;
use crate::transport::TransportError;

/// Puts a transport at a baud rate (see the [module docs](self)).
pub type BaudSwitch<T> = Box<dyn FnMut(&mut T, u32) -> Result<(), TransportError> + Send>;

/// A [`BaudSwitch`] for a serial port: changes the rate of the open port.
pub fn serial_baud_switch() -> BaudSwitch<SerialTransport> {
    Box::new(|t: &mut SerialTransport, baud| t.set_baud_rate(baud))
}

/// The usual MTi baud rates, most likely first (115200 is the factory default).
pub const USUAL_BAUDS: [u32; 6] = [115_200, 921_600, 460_800, 230_400, 2_000_000, 4_000_000];

/// The default output: PacketCounter, SampleTimeFine, Quaternion, Acceleration, RateOfTurn, StatusWord,
/// each at 100 Hz (f32, ENU): 73-byte messages, 7300 B/s, fits 115200 baud.
pub fn default_output() -> OutputConfiguration {
    output_at(100)
}

/// The items of [`default_output`], each at `rate_hz` (the daemon's `imu.output_rate_hz`).
pub fn output_at(rate_hz: u16) -> OutputConfiguration {
    let mut cfg = OutputConfiguration::new();
    for xdi in [0x1020, 0x1060, 0x2010, 0x4020, 0x8020, 0xE020] {
        // Six settings always fit in 32.
        let _ = cfg.push(OutputSetting::new(xdi, rate_hz));
    }
    cfg
}

/// Driver settings.
#[derive(Debug, Clone)]
pub struct MtiOptions {
    /// Output configuration [`Mti30::open`] sets.
    pub output: OutputConfiguration,
    /// How long a request waits for its reply.
    pub reply_timeout: Duration,
    /// GoToConfig attempts before the Reset fallback.
    pub goto_config_attempts: u32,
    /// Wait for the GoToConfig ack before resending.
    pub goto_config_interval: Duration,
    /// Wait for WakeUp after a Reset.
    pub wakeup_timeout: Duration,
    /// No sample for longer than this while measuring is [`ImuError::Stale`].
    pub stale_after: Duration,
    /// Rates [`Mti30::probe`] tries, in order.
    pub probe_bauds: Vec<u32>,
    /// How long [`Mti30::probe`] listens at each rate.
    pub probe_listen: Duration,
    /// Samples buffered between polls (older ones are overwritten and counted).
    pub sample_buffer: usize,
}

impl Default for MtiOptions {
    fn default() -> Self {
        Self {
            output: default_output(),
            reply_timeout: Duration::from_millis(200),
            goto_config_attempts: 30,
            goto_config_interval: Duration::from_millis(50),
            wakeup_timeout: Duration::from_secs(3),
            stale_after: Duration::from_millis(100),
            probe_bauds: USUAL_BAUDS.to_vec(),
            probe_listen: Duration::from_millis(300),
            sample_buffer: 1024,
        }
    }
}

/// What the device says it is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeviceInfo {
    /// Device id (ReqDID), e.g. 0x03700001.
    pub device_id: u32,
    /// Product code, e.g. `MTi-30-2A8G4`.
    pub product_code: String,
    /// Firmware revision.
    pub firmware: FirmwareRevision,
    /// Line rate, bit/s.
    pub baud_bps: u32,
}

/// Running counts for line-quality reports.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ImuCounters {
    /// Valid frames received.
    pub frames: u64,
    /// MTData2 messages received.
    pub mtdata2: u64,
    /// Samples produced.
    pub samples: u64,
    /// Packets lost (PacketCounter gaps).
    pub dropped_packets: u64,
    /// Candidate frames rejected for a bad checksum.
    pub checksum_errors: u64,
    /// Bytes between frames that were not frames.
    pub garbage_bytes: u64,
    /// Valid frames that were not well-formed messages.
    pub malformed: u64,
    /// MTData2 items that failed to decode.
    pub bad_items: u64,
    /// Error messages from the device.
    pub device_errors: u64,
    /// GoToConfig resends.
    pub goto_config_resends: u64,
    /// Resets the driver sent.
    pub resets: u64,
    /// WakeUp messages received.
    pub wakeups: u64,
    /// Samples overwritten because nobody polled.
    pub samples_overwritten: u64,
    /// Stale-stream reports.
    pub stale_reports: u64,
}

/// What can go wrong with the IMU.
#[derive(Debug, thiserror::Error)]
pub enum ImuError {
    /// The transport failed.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// No reply in time.
    #[error("{device}: no reply to {request} within {timeout:?}")]
    Timeout {
        /// Transport name.
        device: String,
        /// The request (snake_case message name, or `sample`, `wake_up`).
        request: &'static str,
        /// How long the driver waited.
        timeout: Duration,
    },
    /// The device sent an Error message.
    #[error("MTi error 0x{:02X} ({})", code.code(), code.name())]
    Device {
        /// The error code.
        code: ErrorCode,
    },
    /// Neither GoToConfig (resent) nor Reset brought the device into Config state.
    #[error("MTi did not enter Config state after {attempts} GoToConfig attempts and a Reset")]
    NoConfigState {
        /// GoToConfig attempts made.
        attempts: u32,
    },
    /// The output configuration needs more than the line carries (refused before sending).
    #[error(
        "output configuration needs {needed_bytes_per_s} B/s ({messages_per_s} messages/s) but \
         {baud_bps} baud carries {available_bytes_per_s} B/s"
    )]
    OutputTooLarge {
        /// Bytes per second the configuration sends.
        needed_bytes_per_s: u64,
        /// Bytes per second the line carries.
        available_bytes_per_s: u64,
        /// MTData2 messages per second.
        messages_per_s: u64,
        /// The line rate.
        baud_bps: u32,
    },
    /// The configuration's bandwidth cannot be computed (unknown item, nothing periodic).
    #[error("output configuration rejected: {0}")]
    BadOutputConfiguration(BandwidthError),
    /// The reply had the right MID but not the expected content.
    #[error("unexpected reply to {request}")]
    UnexpectedReply {
        /// The request.
        request: &'static str,
    },
    /// No sample for longer than the stale limit while measuring.
    #[error("IMU stream stale: no sample for {since:?} (limit {limit:?})")]
    Stale {
        /// Time since the last sample (or the start of measurement).
        since: Duration,
        /// The limit.
        limit: Duration,
    },
    /// The call needs another device state.
    #[error("MTi is in {actual:?} state, the call needs {needed:?}")]
    WrongState {
        /// State needed.
        needed: DeviceState,
        /// State the driver is in.
        actual: DeviceState,
    },
    /// No device answered at any probed rate.
    #[error("no MTi answered at any of {bauds:?} baud")]
    NotFound {
        /// Rates tried.
        bauds: Vec<u32>,
    },
    /// Changing the baud rate needs a [`BaudSwitch`].
    #[error("changing the baud rate needs a BaudSwitch hook")]
    NoBaudSwitch,
    /// A rate the MTi has no code for.
    #[error("{baud_bps} baud is not an MTi baud rate")]
    UnsupportedBaud {
        /// The rate asked for.
        baud_bps: u32,
    },
    /// A request could not be encoded (never for well-formed messages).
    #[error("could not encode {request}")]
    Encode {
        /// The request.
        request: &'static str,
    },
}
