//! The NatNet client: the command channel to Motive (connect, model definitions, keep-alive) and
//! the frames (multicast on the data port, or unicast on the command socket), read without
//! blocking whenever its owner polls it — once per control tick on the robot.
//!
//! Connecting is a state machine driven by the polls: a connect request every second until the
//! server answers with its description (the NatNet version its frames are laid out in), then
//! the model definitions until the rigid body's name is found (skipped when it is configured by
//! id). A server silent for [`SERVER_TIMEOUT_S`] is connected to again. Reading a frame
//! allocates nothing; the receive buffer is allocated once.

use std::net::{IpAddr, SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use dyret_firmware_protocol::natnet::{
    encode_connect, message, FrameOfData, ModelDefs, NatNetError, Packet, ServerInfo, Version,
    MAX_DATAGRAM,
};
use socket2::{Domain, Protocol, Socket, Type};
use thiserror::Error;

use super::axes::Axes;
use super::MocapHealth;
use crate::config::{MocapConfig, MocapTransport, RigidBodySelector};
use crate::supervisor::sample::BodyPose;

/// Between two connect requests (or model definition requests, or keep-alives), s.
pub const REQUEST_INTERVAL_S: f64 = 1.0;

/// A connected server silent this long is connected to again, s.
pub const SERVER_TIMEOUT_S: f64 = 5.0;

/// The NatNet version dyret speaks: its connect request asks Motive to stream it (Motive honours
/// the request where it can; the server's description says what it streams, and any 3.x or 4.x is
/// read).
pub const CLIENT_VERSION: Version = Version::new(4, 1);

/// Frames at most this far behind the latest are late ones (dropped); farther either way is a
/// restart of Motive's numbering.
const FRAME_RESTART_GAP: i64 = 1000;

/// Datagrams read from one socket in one poll at most: a flood cannot hold up the control loop.
const MAX_DATAGRAMS_PER_POLL: usize = 256;

/// Whether a tracked rigid body's numbers can be a pose: finite, a unit quaternion.
fn plausible(b: &dyret_firmware_protocol::natnet::RigidBody) -> bool {
    let finite = b
        .position
        .iter()
        .chain(&b.orientation)
        .all(|v| v.is_finite());
    let norm2: f32 = b.orientation.iter().map(|q| q * q).sum();
    finite && (0.81..=1.21).contains(&norm2)
}

/// Why the client could not open its sockets.
#[derive(Debug, Error)]
pub enum MocapError {
    /// A socket could not be opened, set up or bound.
    #[error("motion capture: {what} ({addr}): {source}")]
    Socket {
        /// What was being done.
        what: &'static str,
        /// The address.
        addr: SocketAddr,
        /// Why.
        source: std::io::Error,
    },
    /// Multicast needs an IPv4 group and interface.
    #[error("motion capture: multicast needs an IPv4 local address, found {0}")]
    NotIpv4(IpAddr),
}

/// Where the client is in connecting.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClientState {
    /// Asking the server for its description.
    Connecting,
    /// The server answered; looking the rigid body up in its model definitions.
    FindingBody,
    /// Receiving the rigid body's frames.
    Streaming,
}

/// The rigid body in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MocapSample {
    /// Motive's frame number.
    pub frame_number: i32,
    /// Whether the body was tracked in it.
    pub tracked: bool,
    /// Its pose (world frame, z up), when tracked.
    pub pose: Option<BodyPose>,
    /// Its mean marker error, m.
    pub mean_error_m: f32,
    /// Motive's latency for the frame (mid-exposure to transmission), s.
    pub server_latency_s: f64,
    /// When the client received it (its owner's clock), s.
    pub received_s: f64,
}

/// Frames counted over one second for the frame rate.
#[derive(Debug, Clone, Copy, Default)]
struct RateWindow {
    start_s: f64,
    count: u32,
    rate_hz: f64,
}

/// The NatNet client (see the [module docs](self)).
#[derive(Debug)]
pub struct NatNetClient {
    server: SocketAddr,
    transport: MocapTransport,
    selector: RigidBodySelector,
    axes: Axes,
    command: UdpSocket,
    data: Option<UdpSocket>,
    buf: Box<[u8]>,
    state: ClientState,
    version: Option<Version>,
    clock_hz: u64,
    server_name: Option<String>,
    body_id: Option<i32>,
    last_request_s: Option<f64>,
    last_keepalive_s: Option<f64>,
    last_heard_s: Option<f64>,
    started_s: Option<f64>,
    latest: Option<MocapSample>,
    latest_tracked: Option<MocapSample>,
    last_frame_number: Option<i32>,
    frames: u64,
    dropped: u64,
    bad: u64,
    last_error: Option<String>,
    rate: RateWindow,
}

fn socket_error(what: &'static str, addr: SocketAddr) -> impl FnOnce(std::io::Error) -> MocapError {
    move |source| MocapError::Socket { what, addr, source }
}

impl NatNetClient {
    /// Opens the sockets of `config` (not yet connected: [`poll`](Self::poll) connects): the
    /// command socket on the local address, and for multicast the data socket bound to the
    /// group's port with the group joined on the local interface (shared with other listeners,
    /// such as `dyret mocap watch` next to the daemon).
    ///
    /// # Errors
    /// A socket that cannot be opened, set up or bound.
    pub fn open(config: &MocapConfig) -> Result<Self, MocapError> {
        let server = SocketAddr::new(config.server_address, config.command_port);
        let local = SocketAddr::new(config.local_address, 0);
        let command =
            UdpSocket::bind(local).map_err(socket_error("binding the command socket", local))?;
        command.set_nonblocking(true).map_err(socket_error(
            "setting the command socket non-blocking",
            local,
        ))?;
        let data = match config.transport {
            MocapTransport::Unicast => None,
            MocapTransport::Multicast => Some(Self::join(config)?),
        };
        Ok(Self {
            server,
            transport: config.transport,
            selector: config.rigid_body.clone(),
            axes: Axes::new(config.up_axis, config.heading_offset_deg),
            command,
            data,
            buf: vec![0u8; MAX_DATAGRAM + 1].into_boxed_slice(),
            state: ClientState::Connecting,
            version: None,
            clock_hz: 0,
            server_name: None,
            body_id: match config.rigid_body {
                RigidBodySelector::Id(id) => Some(id),
                RigidBodySelector::Name(_) => None,
            },
            last_request_s: None,
            last_keepalive_s: None,
            last_heard_s: None,
            started_s: None,
            latest: None,
            latest_tracked: None,
            last_frame_number: None,
            frames: 0,
            dropped: 0,
            bad: 0,
            last_error: None,
            rate: RateWindow::default(),
        })
    }

    /// The multicast data socket: bound to the group and port (so it receives that group's
    /// datagrams only), address reuse on, the group joined on the local interface.
    fn join(config: &MocapConfig) -> Result<UdpSocket, MocapError> {
        let IpAddr::V4(interface) = config.local_address else {
            return Err(MocapError::NotIpv4(config.local_address));
        };
        let group = config.multicast_group;
        let addr = SocketAddr::new(IpAddr::V4(group), config.data_port);
        let s = Socket::new(Domain::IPV4, Type::DGRAM, Some(Protocol::UDP))
            .map_err(socket_error("opening the data socket", addr))?;
        s.set_reuse_address(true)
            .map_err(socket_error("sharing the data port", addr))?;
        s.bind(&addr.into())
            .map_err(socket_error("binding the data socket", addr))?;
        s.join_multicast_v4(&group, &interface)
            .map_err(socket_error("joining the multicast group", addr))?;
        // Frames are larger than the MTU; a few of them must fit while the loop is busy.
        let _ = s.set_recv_buffer_size(1 << 20);
        s.set_nonblocking(true)
            .map_err(socket_error("setting the data socket non-blocking", addr))?;
        Ok(s.into())
    }

    /// Back to connecting, as new: a server that went silent may come back as another Motive
    /// (another project, its frame numbers from 0), so the rigid body is looked up again.
    fn restart(&mut self) {
        self.state = ClientState::Connecting;
        self.last_request_s = None;
        self.last_frame_number = None;
        self.rate = RateWindow::default();
        if matches!(self.selector, RigidBodySelector::Name(_)) {
            self.body_id = None;
        }
    }

    /// Where it is in connecting.
    #[must_use]
    pub fn state(&self) -> ClientState {
        self.state
    }

    /// The latest frame's number, once one came.
    #[must_use]
    pub fn last_frame_number(&self) -> Option<i32> {
        self.last_frame_number
    }

    /// The rigid body in the latest frame (tracked or not).
    #[must_use]
    pub fn latest(&self) -> Option<MocapSample> {
        self.latest
    }

    /// The rigid body in the latest frame that tracked it.
    #[must_use]
    pub fn latest_tracked(&self) -> Option<MocapSample> {
        self.latest_tracked
    }

    /// Sends what is due and reads every datagram waiting, at `now_s` on its owner's clock.
    pub fn poll(&mut self, now_s: f64) {
        self.started_s.get_or_insert(now_s);
        if self.state != ClientState::Connecting
            && self
                .last_heard_s
                .is_some_and(|t| now_s - t > SERVER_TIMEOUT_S)
        {
            tracing::warn!(server = %self.server, "motion capture server silent: connecting again");
            self.restart();
        }
        self.send_due(now_s);
        let mut buf = std::mem::take(&mut self.buf);
        for from_data in [false, true] {
            for _ in 0..MAX_DATAGRAMS_PER_POLL {
                let socket = if from_data {
                    match &self.data {
                        Some(s) => s,
                        None => break,
                    }
                } else {
                    &self.command
                };
                match socket.recv_from(&mut buf) {
                    Ok((n, from)) if from.ip() == self.server.ip() => {
                        self.last_heard_s = Some(now_s);
                        if n > MAX_DATAGRAM {
                            self.problem(NatNetError::Oversized {
                                len: n,
                                max: MAX_DATAGRAM,
                            });
                        } else {
                            self.handle(&buf[..n], now_s);
                        }
                    }
                    // Not from the server: not ours to read.
                    Ok(_) => {}
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                    Err(e) => {
                        self.bad += 1;
                        self.last_error = Some(format!("receive: {e}"));
                        break;
                    }
                }
            }
        }
        self.buf = buf;
    }

    /// Polls until a frame numbered `frame` or later has come, for at most `bound` of wall
    /// time (the lockstep of a simulated server that has just sent it over loopback). Returns
    /// whether it came.
    pub fn poll_until_frame(&mut self, now_s: f64, frame: i32, bound: Duration) -> bool {
        let started = Instant::now();
        loop {
            self.poll(now_s);
            if self.last_frame_number.is_some_and(|n| n >= frame) {
                return true;
            }
            if started.elapsed() > bound {
                return false;
            }
            std::thread::sleep(Duration::from_micros(20));
        }
    }

    /// Polls until the client streams (connected, the rigid body known), for at most `bound`
    /// of wall time, advancing its clock by `step_s` per try.
    pub fn poll_until_streaming(&mut self, mut now_s: f64, step_s: f64, bound: Duration) -> bool {
        let started = Instant::now();
        while started.elapsed() <= bound {
            self.poll(now_s);
            if self.state == ClientState::Streaming {
                return true;
            }
            std::thread::sleep(Duration::from_millis(1));
            now_s += step_s;
        }
        false
    }

    /// Sends message `id` to the server: the connect request, or a request without payload.
    fn send(&mut self, id: u16) {
        let mut out = [0u8; 300];
        let n = if id == message::CONNECT {
            encode_connect(b"dyret", CLIENT_VERSION, CLIENT_VERSION, &mut out)
        } else {
            Packet::encode(id, &[], &mut out)
        };
        match n {
            Ok(n) => {
                if let Err(e) = self.command.send_to(&out[..n], self.server) {
                    self.last_error = Some(format!("sending to {}: {e}", self.server));
                }
            }
            Err(e) => self.last_error = Some(e.to_string()),
        }
    }

    /// The connect request, the model definitions' request, the keep-alive (unicast), when due.
    fn send_due(&mut self, now_s: f64) {
        let due = |last: Option<f64>| last.is_none_or(|t| now_s - t >= REQUEST_INTERVAL_S);
        match self.state {
            ClientState::Connecting if due(self.last_request_s) => {
                self.send(message::CONNECT);
                self.last_request_s = Some(now_s);
            }
            ClientState::FindingBody if due(self.last_request_s) => {
                self.send(message::REQUEST_MODEL_DEF);
                self.last_request_s = Some(now_s);
            }
            _ => {}
        }
        if self.transport == MocapTransport::Unicast
            && self.state != ClientState::Connecting
            && due(self.last_keepalive_s)
        {
            self.send(message::KEEP_ALIVE);
            self.last_keepalive_s = Some(now_s);
        }
    }

    fn problem(&mut self, e: NatNetError) {
        self.bad += 1;
        if self.bad.is_power_of_two() {
            tracing::warn!(error = %e, count = self.bad, "motion capture: unreadable message");
        }
        self.last_error = Some(e.to_string());
    }

    fn handle(&mut self, datagram: &[u8], now_s: f64) {
        let packet = match Packet::parse(datagram) {
            Ok(p) => p,
            Err(e) => return self.problem(e),
        };
        match packet.id {
            message::SERVER_INFO => self.on_server_info(&packet),
            message::MODEL_DEF => self.on_model_defs(&packet),
            message::FRAME_OF_DATA => self.on_frame(&packet, now_s),
            message::UNRECOGNIZED_REQUEST => {
                self.last_error = Some("the server did not recognise a request".into());
            }
            // Answers to text commands, messages, echoes: nothing dyret needs.
            _ => {}
        }
    }

    fn on_server_info(&mut self, packet: &Packet<'_>) {
        let info = match ServerInfo::from_packet(packet) {
            Ok(i) => i,
            Err(e) => return self.problem(e),
        };
        let v = info.natnet_version;
        if let Err(e) = v.check_supported() {
            return self.problem(e);
        }
        if self.version != Some(v) || self.state == ClientState::Connecting {
            tracing::info!(
                server = %String::from_utf8_lossy(info.app_name),
                natnet = %format!("{}.{}", v.major, v.minor),
                "motion capture server answered"
            );
        }
        self.server_name = Some(format!(
            "{} {}.{}.{} (NatNet {}.{})",
            String::from_utf8_lossy(info.app_name),
            info.app_version[0],
            info.app_version[1],
            info.app_version[2],
            v.major,
            v.minor
        ));
        self.version = Some(v);
        self.clock_hz = info.clock_frequency_hz;
        if self.state == ClientState::Connecting {
            self.state = if self.body_id.is_some() {
                ClientState::Streaming
            } else {
                ClientState::FindingBody
            };
            self.last_request_s = None;
        }
    }

    fn on_model_defs(&mut self, packet: &Packet<'_>) {
        let Some(v) = self.version else { return };
        let RigidBodySelector::Name(name) = &self.selector else {
            return;
        };
        let defs = match ModelDefs::from_packet(packet, v) {
            Ok(d) => d,
            Err(e) => return self.problem(e),
        };
        match defs.rigid_body_id(name.as_bytes()) {
            Some(id) => {
                if self.body_id != Some(id) {
                    tracing::info!(name, id, "motion capture: rigid body found");
                }
                self.body_id = Some(id);
                self.state = ClientState::Streaming;
            }
            None => {
                let known: Vec<String> = defs
                    .descriptions()
                    .filter_map(|d| match d {
                        dyret_firmware_protocol::natnet::Description::RigidBody(b) => {
                            Some(String::from_utf8_lossy(b.name).into_owned())
                        }
                        _ => None,
                    })
                    .collect();
                self.last_error = Some(format!(
                    "Motive has no rigid body named {name:?} (it has: {})",
                    if known.is_empty() {
                        "none".to_string()
                    } else {
                        known.join(", ")
                    }
                ));
                self.body_id = None;
                self.state = ClientState::FindingBody;
            }
        }
    }

    fn on_frame(&mut self, packet: &Packet<'_>, now_s: f64) {
        let (Some(v), Some(id)) = (self.version, self.body_id) else {
            return;
        };
        let frame = match FrameOfData::from_packet(packet, v) {
            Ok(f) => f,
            Err(e) => return self.problem(e),
        };
        if let Some(last) = self.last_frame_number {
            // In i64: frame numbers come off the wire and may be anything.
            let step = i64::from(frame.frame_number) - i64::from(last);
            if (-FRAME_RESTART_GAP..=0).contains(&step) {
                // Late or repeated: a newer frame is already in.
                return;
            }
            if (1..=FRAME_RESTART_GAP).contains(&step) {
                self.dropped += u64::try_from(step - 1).unwrap_or(0);
            }
            // A jump farther either way: Motive restarted or jumped; counting starts again.
        }
        self.last_frame_number = Some(frame.frame_number);
        self.frames += 1;
        if now_s - self.rate.start_s >= 1.0 {
            self.rate.rate_hz = f64::from(self.rate.count) / (now_s - self.rate.start_s);
            self.rate.start_s = now_s;
            self.rate.count = 0;
        }
        self.rate.count += 1;
        if frame.models_changed() && matches!(self.selector, RigidBodySelector::Name(_)) {
            // The body may have a new id: look it up again (frames go on meanwhile).
            self.send(message::REQUEST_MODEL_DEF);
        }
        let mut body = frame.rigid_body(id);
        if body.is_some_and(|b| b.tracking_valid() && !plausible(&b)) {
            // A tracked body whose numbers cannot be a pose: unreadable, and untracked.
            self.bad += 1;
            self.last_error = Some(format!(
                "frame {}: rigid body {id} with a non-finite position or a quaternion of norm \
                 far from 1",
                frame.frame_number
            ));
            body = None;
        }
        let tracked = body.is_some_and(|b| b.tracking_valid());
        let sample = MocapSample {
            frame_number: frame.frame_number,
            tracked,
            pose: body.filter(|_| tracked).map(|b| self.axes.pose(&b)),
            mean_error_m: body.map_or(0.0, |b| b.mean_error),
            server_latency_s: frame.server_latency_s(self.clock_hz).unwrap_or(0.0),
            received_s: now_s,
        };
        self.latest = Some(sample);
        if tracked {
            self.latest_tracked = Some(sample);
        }
    }

    /// Its health at `now_s`.
    #[must_use]
    pub fn health(&self, now_s: f64) -> MocapHealth {
        MocapHealth {
            connected: self.state == ClientState::Streaming,
            server: self.server_name.clone(),
            rigid_body_id: self.body_id,
            frames: self.frames,
            dropped_frames: self.dropped,
            // No frame for two seconds: no rate to speak of.
            frame_rate_hz: if self.latest.is_some_and(|s| now_s - s.received_s < 2.0) {
                self.rate.rate_hz
            } else {
                0.0
            },
            latency_ms: self.latest.as_ref().map(|s| s.server_latency_s * 1e3),
            tracked: self.latest.is_some_and(|s| s.tracked) && self.untracked_s(now_s) < 0.1,
            untracked_ms: self.untracked_s(now_s) * 1e3,
            bad_messages: self.bad,
            last_error: self.last_error.clone(),
            pose: self.latest_tracked.and_then(|s| s.pose),
        }
    }

    /// How long the body has been untracked (or no frame came) at `now_s`, s: since the last
    /// frame that tracked it arrived (0 if one arrived now), or since the first poll.
    #[must_use]
    pub fn untracked_s(&self, now_s: f64) -> f64 {
        let since = self
            .latest_tracked
            .map(|s| s.received_s)
            .or(self.started_s)
            .unwrap_or(now_s);
        (now_s - since).max(0.0)
    }

    /// The server's command address.
    #[must_use]
    pub fn server(&self) -> SocketAddr {
        self.server
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dyret_firmware_protocol::natnet::{
        encode_frame, encode_server_info, FrameContent, RigidBody,
    };

    /// A client (no server needed: datagrams are handed to it) streaming at 4.1 for body 1.
    fn streaming() -> NatNetClient {
        let config = MocapConfig {
            transport: MocapTransport::Unicast,
            rigid_body: RigidBodySelector::Id(1),
            ..MocapConfig::default()
        };
        let mut c = NatNetClient::open(&config).unwrap();
        let mut out = [0u8; 512];
        let info = ServerInfo {
            app_name: b"Motive",
            app_version: [3, 1, 0, 0],
            natnet_version: Version::new(4, 1),
            clock_frequency_hz: 1_000_000,
            data_port: 1511,
            multicast: false,
            multicast_group: [239, 255, 42, 99],
        };
        let n = encode_server_info(&info, &mut out).unwrap();
        c.handle(&out[..n], 0.0);
        assert_eq!(c.state(), ClientState::Streaming);
        c
    }

    fn frame(c: &mut NatNetClient, number: i32, body: RigidBody, now_s: f64) {
        let mut out = [0u8; 512];
        let bodies = [body];
        let content = FrameContent {
            frame_number: number,
            rigid_bodies: &bodies,
            timestamp_s: 0.0,
            mid_exposure_ticks: 0,
            data_received_ticks: 0,
            transmit_ticks: 2000,
            params: 0,
        };
        let n = encode_frame(&content, Version::new(4, 1), &mut out).unwrap();
        c.handle(&out[..n], now_s);
    }

    fn body(position: [f32; 3], orientation: [f32; 4]) -> RigidBody {
        RigidBody {
            id: 1,
            position,
            orientation,
            mean_error: 0.0,
            params: 1,
        }
    }

    #[test]
    fn frame_numbers_from_the_wire_never_overflow_and_late_frames_are_dropped() {
        let mut c = streaming();
        let ok = body([0.0, 0.4, 0.0], [0.0, 0.0, 0.0, 1.0]);
        frame(&mut c, 5, ok, 0.0);
        frame(&mut c, i32::MIN, ok, 0.01);
        frame(&mut c, i32::MAX, ok, 0.02);
        frame(&mut c, -1, ok, 0.03);
        assert_eq!(c.last_frame_number(), Some(-1));
        // A gap of 3 frames, then a late one.
        frame(&mut c, 3, ok, 0.04);
        frame(&mut c, 2, ok, 0.05);
        assert_eq!(c.last_frame_number(), Some(3));
        let h = c.health(0.05);
        assert_eq!(h.dropped_frames, 3, "{h:?}");
        assert_eq!(h.latency_ms, Some(2.0));
    }

    #[test]
    fn a_tracked_body_that_cannot_be_a_pose_is_unreadable_and_untracked() {
        let mut c = streaming();
        frame(&mut c, 1, body([0.0, 0.4, 0.0], [0.0, 0.0, 0.0, 1.0]), 0.0);
        assert!(c.latest_tracked().is_some());
        for (n, bad) in [
            body([f32::NAN, 0.4, 0.0], [0.0, 0.0, 0.0, 1.0]),
            body([0.0, 0.4, 0.0], [0.0, 0.0, 0.0, 0.0]),
            body([0.0, 0.4, 0.0], [0.0, f32::INFINITY, 0.0, 1.0]),
        ]
        .into_iter()
        .enumerate()
        {
            frame(&mut c, 2 + n as i32, bad, 0.01);
            assert!(!c.latest().unwrap().tracked);
        }
        let h = c.health(0.2);
        assert_eq!(h.bad_messages, 3);
        assert!(!h.tracked);
        assert!(h.untracked_ms > 150.0);
        // The pose kept is the last good one.
        assert_eq!(c.latest_tracked().unwrap().frame_number, 1);
    }
}
