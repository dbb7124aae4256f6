//! The MTi-30 driver: bring-up, configuration and the sample stream over any [`Transport`].

use std::collections::VecDeque;
use std::time::Duration;

use dyret_firmware_protocol::xbus::{
    output_config::line_bytes_per_s, BaudRate, DropReason, ErrorCode, Event, FirmwareRevision,
    Message, MessageId, OutputConfiguration, ProductCode, ResetOrientationCode, StreamDecoder,
};

use super::sample::{Assembled, ImuSample, SampleAssembler};
use super::{BaudSwitch, DeviceInfo, ImuCounters, ImuError, MtiOptions};
use crate::transport::Transport;

/// Largest request the driver sends (SetOutputConfiguration with 32 settings).
const MAX_REQUEST_LEN: usize = 6 + 32 * 4 + 1;
/// Replies kept while a request waits (anything older is dropped).
const INCOMING_CAPACITY: usize = 16;
/// Reads per [`Mti30::poll_samples`] call at most, so a flooding line cannot hold the control loop.
const MAX_READS_PER_POLL: usize = 64;

/// Whether the device is (as far as the driver knows) configuring or measuring.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeviceState {
    /// Config state: requests are answered, nothing streams.
    Config,
    /// Measurement state: MTData2 streams.
    Measurement,
}

/// A non-data message the device sent, kept until a request looks for it.
#[derive(Debug, Clone, Copy)]
enum Body {
    Empty,
    DeviceId(u32),
    ProductCode(ProductCode),
    FirmwareRev(FirmwareRevision),
    Baudrate(BaudRate),
    OutputConfiguration(OutputConfiguration),
    Error(ErrorCode),
    WakeUp,
    Other,
}

#[derive(Debug, Clone, Copy)]
struct Incoming {
    mid: MessageId,
    body: Body,
}

/// The receive side: decoder, sample assembly, queues. Separate from the transport so a read buffer
/// can be fed into it without borrowing conflicts.
struct Rx {
    decoder: StreamDecoder,
    assembler: SampleAssembler,
    samples: VecDeque<ImuSample>,
    incoming: VecDeque<Incoming>,
    measuring: bool,
    /// A device Error seen while measuring, reported by the next poll.
    pending_error: Option<ErrorCode>,
    /// Transport time of the last sample (or of the start of measurement).
    last_sample_at: Duration,
    /// Samples not yet handed out that the next message of the same instant may still merge into.
    mergeable: bool,
    counters: ImuCounters,
}

impl Rx {
    fn feed(&mut self, mut bytes: &[u8], now: Duration) {
        loop {
            while let Some(ev) = self.decoder.poll() {
                match ev {
                    Event::Frame { frame, .. } => {
                        self.counters.frames += 1;
                        let msg = match Message::decode(&frame) {
                            Ok(m) => m,
                            Err(_) => {
                                self.counters.malformed += 1;
                                continue;
                            }
                        };
                        let body = match msg {
                            Message::MtData2(data) => {
                                self.counters.mtdata2 += 1;
                                if !self.measuring {
                                    continue;
                                }
                                let assembled = self.assembler.push(&data);
                                self.last_sample_at = now;
                                match assembled {
                                    Assembled::SameInstant(s) if self.mergeable => {
                                        if let Some(last) = self.samples.back_mut() {
                                            *last = s;
                                        }
                                    }
                                    Assembled::SameInstant(s) | Assembled::New(s) => {
                                        if self.samples.len() == self.samples.capacity() {
                                            self.samples.pop_front();
                                            self.counters.samples_overwritten += 1;
                                        }
                                        self.samples.push_back(s);
                                        self.counters.samples += 1;
                                        self.mergeable = true;
                                    }
                                }
                                continue;
                            }
                            Message::Error { code, .. } => {
                                self.counters.device_errors += 1;
                                if self.measuring {
                                    self.pending_error = Some(code);
                                }
                                Body::Error(code)
                            }
                            Message::WakeUp => {
                                self.counters.wakeups += 1;
                                // The device rebooted: its counter and clock restart.
                                self.assembler.reanchor();
                                Body::WakeUp
                            }
                            Message::DeviceId(id) => Body::DeviceId(id),
                            Message::ProductCode(c) => Body::ProductCode(c),
                            Message::FirmwareRev(r) => Body::FirmwareRev(r),
                            Message::Baudrate(b) => Body::Baudrate(b),
                            Message::OutputConfiguration(c) => Body::OutputConfiguration(c),
                            Message::GoToConfigAck
                            | Message::GoToMeasurementAck
                            | Message::ResetAck
                            | Message::SetBaudrateAck
                            | Message::SetOptionFlagsAck
                            | Message::SetFilterProfileAck
                            | Message::ResetOrientationAck => Body::Empty,
                            _ => Body::Other,
                        };
                        if self.incoming.len() == INCOMING_CAPACITY {
                            self.incoming.pop_front();
                        }
                        self.incoming.push_back(Incoming {
                            mid: msg.mid(),
                            body,
                        });
                    }
                    Event::Dropped(d) => {
                        if d.reason == DropReason::Garbage {
                            self.counters.garbage_bytes += d.bytes.len() as u64;
                        }
                    }
                }
            }
            if bytes.is_empty() {
                break;
            }
            let n = self.decoder.push(bytes);
            bytes = &bytes[n..];
        }
        let stats = self.decoder.stats();
        self.counters.checksum_errors = stats.events(DropReason::BadChecksum);
        self.counters.dropped_packets = self.assembler.dropped;
        self.counters.bad_items = self.assembler.bad_items;
    }

    /// Removes and returns the first message with `mid` or an Error.
    fn take(&mut self, mid: MessageId) -> Option<Incoming> {
        let i = self
            .incoming
            .iter()
            .position(|m| m.mid == mid || matches!(m.body, Body::Error(_)))?;
        self.incoming.remove(i)
    }
}

/// The MTi-30 driver. See the [module docs](super).
pub struct Mti30<T: Transport> {
    transport: T,
    baud_switch: Option<BaudSwitch<T>>,
    options: MtiOptions,
    rx: Rx,
    rx_buf: [u8; 512],
    state: DeviceState,
    info: Option<DeviceInfo>,
    output: Option<OutputConfiguration>,
}

impl<T: Transport> std::fmt::Debug for Mti30<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mti30")
            .field("transport", &self.transport.name())
            .field("state", &self.state)
            .field("info", &self.info)
            .field("counters", &self.rx.counters)
            .finish()
    }
}

impl<T: Transport> Mti30<T> {
    fn bare(transport: T, baud_switch: Option<BaudSwitch<T>>, options: MtiOptions) -> Self {
        let capacity = options.sample_buffer.max(1);
        Self {
            transport,
            baud_switch,
            rx: Rx {
                decoder: StreamDecoder::new(),
                assembler: SampleAssembler::new(),
                samples: VecDeque::with_capacity(capacity),
                incoming: VecDeque::with_capacity(INCOMING_CAPACITY),
                measuring: false,
                pending_error: None,
                last_sample_at: Duration::ZERO,
                mergeable: false,
                counters: ImuCounters::default(),
            },
            options,
            rx_buf: [0; 512],
            state: DeviceState::Config,
            info: None,
            output: None,
        }
    }

    /// Brings the device into Config state at the transport's baud rate (answering WakeUp, resending
    /// GoToConfig, Reset as the fallback) and reads its identity. `baud_switch`, if given, lets
    /// [`set_baud_rate`](Self::set_baud_rate) change the line rate later.
    pub fn connect(
        transport: T,
        baud_switch: Option<BaudSwitch<T>>,
        options: MtiOptions,
    ) -> Result<Self, ImuError> {
        let mut imu = Self::bare(transport, baud_switch, options);
        imu.transport.clear_input()?;
        imu.go_to_config()?;
        imu.read_identity()?;
        Ok(imu)
    }

    /// Tries each of `options.probe_bauds` in turn (switching the line with `baud_switch`) until the
    /// device answers with a valid frame, then [`connect`](Self::connect)s at that rate.
    pub fn probe(
        mut transport: T,
        mut baud_switch: BaudSwitch<T>,
        options: MtiOptions,
    ) -> Result<Self, ImuError> {
        let bauds = options.probe_bauds.clone();
        for &baud in &bauds {
            baud_switch(&mut transport, baud)?;
            let mut imu = Self::bare(transport, Some(baud_switch), options.clone());
            imu.transport.clear_input()?;
            if imu.listen_for_device()? {
                tracing::info!(device = imu.transport.name(), baud, "MTi answers");
                imu.go_to_config()?;
                imu.read_identity()?;
                return Ok(imu);
            }
            let Mti30 {
                transport: t,
                baud_switch: s,
                ..
            } = imu;
            transport = t;
            // `bare` was given Some, so this is Some.
            baud_switch = match s {
                Some(s) => s,
                None => return Err(ImuError::NoBaudSwitch),
            };
        }
        Err(ImuError::NotFound { bauds })
    }

    /// Sends GoToConfig and listens for `probe_listen`: true if any valid frame arrives.
    fn listen_for_device(&mut self) -> Result<bool, ImuError> {
        self.send(&Message::GoToConfig)?;
        let deadline = self.transport.now() + self.options.probe_listen;
        loop {
            if self.rx.counters.frames > 0 {
                return Ok(true);
            }
            let now = self.transport.now();
            if now >= deadline {
                return Ok(false);
            }
            self.pump(deadline - now)?;
        }
    }

    /// Connects ([`connect`](Self::connect)), sets `options.output` and starts measuring.
    pub fn open(
        transport: T,
        baud_switch: Option<BaudSwitch<T>>,
        options: MtiOptions,
    ) -> Result<Self, ImuError> {
        let output = options.output;
        let mut imu = Self::connect(transport, baud_switch, options)?;
        imu.configure_output(&output)?;
        imu.start_measurement()?;
        Ok(imu)
    }

    /// Identity read at connect time.
    pub fn info(&self) -> Option<&DeviceInfo> {
        self.info.as_ref()
    }

    /// The output configuration the device acknowledged (what it actually applied).
    pub fn output_configuration(&self) -> Option<&OutputConfiguration> {
        self.output.as_ref()
    }

    /// What the driver believes the device's state is.
    pub fn state(&self) -> DeviceState {
        self.state
    }

    /// Counters: frames, dropped packets, checksum errors and more.
    pub fn counters(&self) -> &ImuCounters {
        &self.rx.counters
    }

    /// The transport (e.g. to inspect a simulated line in tests).
    pub fn transport(&self) -> &T {
        &self.transport
    }

    /// The transport, mutably (e.g. to advance simulated time in tests).
    pub fn transport_mut(&mut self) -> &mut T {
        &mut self.transport
    }

    /// Gives the transport back.
    pub fn into_transport(self) -> T {
        self.transport
    }

    fn send(&mut self, msg: &Message<'_>) -> Result<(), ImuError> {
        let mut buf = [0u8; MAX_REQUEST_LEN];
        let n = msg.encode(&mut buf).map_err(|_| ImuError::Encode {
            request: msg.name(),
        })?;
        self.transport.write_all(&buf[..n])?;
        Ok(())
    }

    /// One read of at most `timeout`; returns the bytes read.
    fn pump(&mut self, timeout: Duration) -> Result<usize, ImuError> {
        let n = self.transport.read(&mut self.rx_buf, timeout)?;
        if n > 0 {
            let now = self.transport.now();
            self.rx.feed(&self.rx_buf[..n], now);
        }
        Ok(n)
    }

    /// Sends `msg` and waits for the reply with MID `msg + 1` (or an Error).
    fn request(&mut self, msg: &Message<'_>) -> Result<Body, ImuError> {
        let request = msg.name();
        let expect = MessageId(msg.mid().0.wrapping_add(1));
        self.rx.incoming.clear();
        self.send(msg)?;
        let timeout = self.options.reply_timeout;
        let deadline = self.transport.now() + timeout;
        loop {
            if let Some(m) = self.rx.take(expect) {
                return match m.body {
                    Body::Error(code) => Err(ImuError::Device { code }),
                    body => Ok(body),
                };
            }
            let now = self.transport.now();
            if now >= deadline {
                return Err(ImuError::Timeout {
                    device: self.transport.name().to_owned(),
                    request,
                    timeout,
                });
            }
            self.pump(deadline - now)?;
        }
    }

    fn expect_state(&self, needed: DeviceState) -> Result<(), ImuError> {
        if self.state == needed {
            Ok(())
        } else {
            Err(ImuError::WrongState {
                needed,
                actual: self.state,
            })
        }
    }

    /// Enters Config state. GoToConfig is resent up to `goto_config_attempts` times while MTData2 keeps
    /// arriving; a WakeUp (device just powered up) is answered with WakeUpAck, which also means Config
    /// state. If no ack comes, Reset is the fallback.
    pub fn go_to_config(&mut self) -> Result<(), ImuError> {
        self.rx.measuring = false;
        self.rx.samples.clear();
        self.rx.incoming.clear();
        let attempts = self.options.goto_config_attempts.max(1);
        for attempt in 0..attempts {
            if attempt > 0 {
                self.rx.counters.goto_config_resends += 1;
            }
            self.send(&Message::GoToConfig)?;
            let deadline = self.transport.now() + self.options.goto_config_interval;
            loop {
                if let Some(i) = self.rx.incoming.iter().position(|m| {
                    m.mid == MessageId::GO_TO_CONFIG_ACK || matches!(m.body, Body::WakeUp)
                }) {
                    let woke = matches!(self.rx.incoming[i].body, Body::WakeUp);
                    self.rx.incoming.clear();
                    if woke {
                        self.send(&Message::WakeUpAck)?;
                    }
                    self.state = DeviceState::Config;
                    return Ok(());
                }
                let now = self.transport.now();
                if now >= deadline {
                    break;
                }
                self.pump(deadline - now)?;
            }
        }
        tracing::warn!(
            device = self.transport.name(),
            attempts,
            "no GoToConfig ack: resetting the MTi"
        );
        self.reset_to_config().map_err(|e| match e {
            ImuError::Timeout { .. } => ImuError::NoConfigState { attempts },
            other => other,
        })
    }

    /// Resets the device and keeps it in Config state (answers its WakeUp). Output configuration and
    /// baud rate stored in the device survive; counters and sensor time restart.
    pub fn reset_to_config(&mut self) -> Result<(), ImuError> {
        self.rx.measuring = false;
        self.rx.incoming.clear();
        self.rx.counters.resets += 1;
        self.send(&Message::Reset)?;
        self.await_wakeup()?;
        self.state = DeviceState::Config;
        Ok(())
    }

    /// Waits for WakeUp and answers WakeUpAck, then confirms Config state with one GoToConfig.
    fn await_wakeup(&mut self) -> Result<(), ImuError> {
        let timeout = self.options.wakeup_timeout;
        let deadline = self.transport.now() + timeout;
        loop {
            if self
                .rx
                .take(MessageId::WAKE_UP)
                .is_some_and(|m| matches!(m.body, Body::WakeUp))
            {
                self.send(&Message::WakeUpAck)?;
                self.rx.incoming.clear();
                self.request(&Message::GoToConfig)?;
                return Ok(());
            }
            let now = self.transport.now();
            if now >= deadline {
                return Err(ImuError::Timeout {
                    device: self.transport.name().to_owned(),
                    request: "wake_up",
                    timeout,
                });
            }
            self.pump(deadline - now)?;
        }
    }

    /// Reads device id, product code and firmware revision (Config state).
    pub fn read_identity(&mut self) -> Result<DeviceInfo, ImuError> {
        self.expect_state(DeviceState::Config)?;
        let unexpected = |request: &'static str| ImuError::UnexpectedReply { request };
        let Body::DeviceId(device_id) = self.request(&Message::ReqDid)? else {
            return Err(unexpected("req_did"));
        };
        let Body::ProductCode(code) = self.request(&Message::ReqProductCode)? else {
            return Err(unexpected("req_product_code"));
        };
        let Body::FirmwareRev(firmware) = self.request(&Message::ReqFwRev)? else {
            return Err(unexpected("req_fw_rev"));
        };
        let info = DeviceInfo {
            device_id,
            product_code: code.as_str().to_owned(),
            firmware,
            baud_bps: self.transport.baud_rate(),
        };
        tracing::info!(
            device = self.transport.name(),
            device_id = format_args!("{device_id:08X}"),
            product = info.product_code,
            "MTi identified"
        );
        self.info = Some(info.clone());
        Ok(info)
    }

    /// Checks `cfg` against the line (refusing, before anything is sent, one the baud rate cannot
    /// carry), sends it and stores what the device applied. Config state.
    pub fn configure_output(
        &mut self,
        cfg: &OutputConfiguration,
    ) -> Result<OutputConfiguration, ImuError> {
        check_fits(cfg, self.transport.baud_rate())?;
        self.expect_state(DeviceState::Config)?;
        let Body::OutputConfiguration(applied) =
            self.request(&Message::SetOutputConfiguration(*cfg))?
        else {
            return Err(ImuError::UnexpectedReply {
                request: "set_output_configuration",
            });
        };
        if applied != *cfg {
            tracing::warn!(
                device = self.transport.name(),
                requested = ?cfg.settings(),
                applied = ?applied.settings(),
                "the MTi applied a different output configuration"
            );
        }
        self.output = Some(applied);
        Ok(applied)
    }

    /// The baud rate stored in the device (ReqBaudrate: what it uses after the next reset), bit/s.
    pub fn stored_baud_rate(&mut self) -> Result<Option<u32>, ImuError> {
        self.expect_state(DeviceState::Config)?;
        match self.request(&Message::ReqBaudrate)? {
            Body::Baudrate(code) => Ok(code.bits_per_s()),
            _ => Err(ImuError::UnexpectedReply {
                request: "req_baudrate",
            }),
        }
    }

    /// Sets the sensor-fusion filter profile (SetFilterProfile, the profile's number: 39–43 on
    /// the MTi-30). Config state; the device refuses an unknown one
    /// ([`ImuError::Device`] with `InvalidFilterProfile`).
    pub fn set_filter_profile(&mut self, profile: u16) -> Result<(), ImuError> {
        self.expect_state(DeviceState::Config)?;
        self.request(&Message::SetFilterProfile(profile))?;
        tracing::info!(
            device = self.transport.name(),
            profile,
            "filter profile set"
        );
        Ok(())
    }

    /// Sets option flags (`set` then `clear`). Config state.
    pub fn set_option_flags(&mut self, set: u32, clear: u32) -> Result<(), ImuError> {
        self.expect_state(DeviceState::Config)?;
        self.request(&Message::SetOptionFlags { set, clear })?;
        Ok(())
    }

    /// Heading / inclination / alignment reset (either state).
    pub fn reset_orientation(&mut self, code: ResetOrientationCode) -> Result<(), ImuError> {
        if self.state == DeviceState::Measurement {
            // The ack arrives among MTData2; samples keep being collected meanwhile.
            self.rx.incoming.clear();
        }
        self.request(&Message::ResetOrientation(code))?;
        Ok(())
    }

    /// Changes the device's baud rate: SetBaudrate, Reset (where the MTi applies it), switch the line
    /// with the [`BaudSwitch`], answer WakeUp. The output configuration must then fit the new rate.
    pub fn set_baud_rate(&mut self, baud_bps: u32) -> Result<(), ImuError> {
        self.expect_state(DeviceState::Config)?;
        let code = baud_code(baud_bps).ok_or(ImuError::UnsupportedBaud { baud_bps })?;
        if self.baud_switch.is_none() {
            return Err(ImuError::NoBaudSwitch);
        }
        self.request(&Message::SetBaudrate(code))?;
        self.rx.counters.resets += 1;
        self.send(&Message::Reset)?;
        // Let the ResetAck arrive at the old rate before switching.
        let _ = self.request_wait(MessageId::RESET_ACK);
        if let Some(switch) = self.baud_switch.as_mut() {
            switch(&mut self.transport, baud_bps)?;
        }
        self.transport.clear_input()?;
        self.rx.decoder.clear();
        self.await_wakeup()?;
        if let Some(info) = self.info.as_mut() {
            info.baud_bps = baud_bps;
        }
        Ok(())
    }

    /// Waits up to the reply timeout for a message with `mid` (nothing sent).
    fn request_wait(&mut self, mid: MessageId) -> Result<(), ImuError> {
        let timeout = self.options.reply_timeout;
        let deadline = self.transport.now() + timeout;
        loop {
            if self.rx.take(mid).is_some() {
                return Ok(());
            }
            let now = self.transport.now();
            if now >= deadline {
                return Err(ImuError::Timeout {
                    device: self.transport.name().to_owned(),
                    request: "reset",
                    timeout,
                });
            }
            self.pump(deadline - now)?;
        }
    }

    /// Enters Measurement state; samples start.
    pub fn start_measurement(&mut self) -> Result<(), ImuError> {
        self.request(&Message::GoToMeasurement)?;
        self.state = DeviceState::Measurement;
        self.rx.assembler.restart();
        self.rx.samples.clear();
        self.rx.pending_error = None;
        self.rx.measuring = true;
        self.rx.mergeable = false;
        self.rx.last_sample_at = self.transport.now();
        Ok(())
    }

    /// Non-blocking: appends every sample that has arrived to `out` (no allocation when `out` has the
    /// capacity) and returns how many. Then reports, in this order, a device Error received while
    /// measuring (`ImuError::Device`) or a stale stream (`ImuError::Stale`); the samples are in `out`
    /// either way.
    pub fn poll_samples(&mut self, out: &mut Vec<ImuSample>) -> Result<usize, ImuError> {
        self.expect_state(DeviceState::Measurement)?;
        self.drain_arrived()?;
        let n = self.rx.samples.len();
        out.extend(self.rx.samples.drain(..));
        self.rx.mergeable = false;
        self.check_health()?;
        Ok(n)
    }

    /// Blocking: the next sample, waiting at most `timeout` (`ImuError::Timeout` if none came).
    pub fn next_sample(&mut self, timeout: Duration) -> Result<ImuSample, ImuError> {
        self.expect_state(DeviceState::Measurement)?;
        let deadline = self.transport.now() + timeout;
        loop {
            self.drain_arrived()?;
            if let Some(s) = self.rx.samples.pop_front() {
                self.rx.mergeable = !self.rx.samples.is_empty();
                return Ok(s);
            }
            self.check_health()?;
            let now = self.transport.now();
            if now >= deadline {
                return Err(ImuError::Timeout {
                    device: self.transport.name().to_owned(),
                    request: "sample",
                    timeout,
                });
            }
            let stale_at = self.rx.last_sample_at + self.options.stale_after;
            let wait = deadline.min(stale_at.max(now + Duration::from_micros(1))) - now;
            self.pump(wait)?;
        }
    }

    /// Reads what has already arrived, without waiting (bounded, so a flooding line cannot hold the
    /// control loop).
    fn drain_arrived(&mut self) -> Result<(), ImuError> {
        for _ in 0..MAX_READS_PER_POLL {
            if self.pump(Duration::ZERO)? == 0 {
                break;
            }
        }
        Ok(())
    }

    fn check_health(&mut self) -> Result<(), ImuError> {
        if let Some(code) = self.rx.pending_error.take() {
            return Err(ImuError::Device { code });
        }
        let since = self.transport.now().saturating_sub(self.rx.last_sample_at);
        if since > self.options.stale_after {
            self.rx.counters.stale_reports += 1;
            return Err(ImuError::Stale {
                since,
                limit: self.options.stale_after,
            });
        }
        Ok(())
    }
}

/// Refuses a configuration the line cannot carry (or whose size is unknown).
pub fn check_fits(cfg: &OutputConfiguration, baud_bps: u32) -> Result<(), ImuError> {
    let bw = cfg.bandwidth().map_err(ImuError::BadOutputConfiguration)?;
    let available = line_bytes_per_s(baud_bps);
    if bw.bytes_per_s > available {
        return Err(ImuError::OutputTooLarge {
            needed_bytes_per_s: bw.bytes_per_s,
            available_bytes_per_s: available,
            messages_per_s: bw.messages_per_s,
            baud_bps,
        });
    }
    Ok(())
}

/// The Xbus code of a baud rate ([`BaudRate::from_bits_per_s`]).
pub fn baud_code(baud_bps: u32) -> Option<BaudRate> {
    BaudRate::from_bits_per_s(baud_bps)
}
