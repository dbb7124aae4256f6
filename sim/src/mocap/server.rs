//! The emulated Motive server's sockets, on loopback only: the command port (connect, model
//! definitions, keep-alive, disconnect, text requests) answered on its own thread, and the
//! frames sent by its owner in lockstep with simulated time — to the multicast group with the
//! loopback interface set and a TTL of 0 (never by the default route), or unicast to the
//! clients that connected.

use std::net::{IpAddr, Ipv4Addr, SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use dyret_firmware_protocol::natnet::{message, Packet};
use socket2::{Domain, Protocol, Socket, Type};

/// Where the frames go.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameDestination {
    /// The multicast group and port, sent on the loopback interface.
    Multicast {
        /// The group.
        group: Ipv4Addr,
        /// The data port.
        port: u16,
    },
    /// The command sockets of the clients that connected.
    Unicast,
}

/// Why the server could not start.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    /// The emulator only serves loopback.
    #[error("the emulated Motive server serves loopback only, not {0}")]
    NotLoopback(SocketAddr),
    /// A socket could not be opened or bound.
    #[error("the emulated Motive server's socket ({what}): {source}")]
    Socket {
        /// What was being done.
        what: &'static str,
        /// Why.
        source: std::io::Error,
    },
}

/// The running server (see the [module docs](self)); dropping it stops its thread.
#[derive(Debug)]
pub struct MotiveServer {
    command: UdpSocket,
    multicast: Option<(UdpSocket, SocketAddr)>,
    clients: Arc<Mutex<Vec<SocketAddr>>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

fn socket_error(what: &'static str) -> impl FnOnce(std::io::Error) -> ServerError {
    move |source| ServerError::Socket { what, source }
}

impl MotiveServer {
    /// Starts the command channel on `command` (a loopback address), answering connects with
    /// `server_info` and model requests with `model_defs` (both whole messages, as
    /// [`MotiveEmulator`](super::MotiveEmulator) makes them).
    ///
    /// # Errors
    /// A non-loopback address, a socket that cannot be bound.
    pub fn start(
        command: SocketAddr,
        destination: FrameDestination,
        server_info: Vec<u8>,
        model_defs: Vec<u8>,
    ) -> Result<Self, ServerError> {
        if !command.ip().is_loopback() {
            return Err(ServerError::NotLoopback(command));
        }
        let socket = UdpSocket::bind(command).map_err(socket_error("binding the command port"))?;
        socket
            .set_read_timeout(Some(Duration::from_millis(20)))
            .map_err(socket_error("setting a read timeout"))?;
        let multicast = match destination {
            FrameDestination::Unicast => None,
            FrameDestination::Multicast { group, port } => {
                let s = Socket::new(Domain::IPV4, Type::DGRAM, Some(Protocol::UDP))
                    .map_err(socket_error("opening the data socket"))?;
                // Loopback only: the interface, no hop beyond this host, delivered locally.
                s.set_multicast_if_v4(&Ipv4Addr::LOCALHOST)
                    .map_err(socket_error("setting the multicast interface"))?;
                s.set_multicast_ttl_v4(0)
                    .map_err(socket_error("setting the multicast TTL"))?;
                s.set_multicast_loop_v4(true)
                    .map_err(socket_error("setting multicast loop"))?;
                let local = SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), 0);
                s.bind(&local.into())
                    .map_err(socket_error("binding the data socket"))?;
                Some((s.into(), SocketAddr::new(IpAddr::V4(group), port)))
            }
        };
        let clients = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let socket = socket.try_clone().map_err(socket_error("cloning"))?;
            let clients = clients.clone();
            let stop = stop.clone();
            std::thread::Builder::new()
                .name("motive-emulator".into())
                .spawn(move || serve(&socket, &clients, &stop, &server_info, &model_defs))
                .map_err(socket_error("starting its thread"))?
        };
        Ok(Self {
            command: socket,
            multicast,
            clients,
            stop,
            thread: Some(thread),
        })
    }

    /// Sends one frame datagram to the group, or to every connected client.
    pub fn send(&self, datagram: &[u8]) {
        if let Some((socket, to)) = &self.multicast {
            if let Err(e) = socket.send_to(datagram, to) {
                warn(&format!("emulated Motive: multicast send failed: {e}"));
            }
            return;
        }
        let clients = self
            .clients
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        for c in clients.iter() {
            let _ = self.command.send_to(datagram, c);
        }
    }
}

impl Drop for MotiveServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The simulator has no logging dependency: problems go to stderr.
fn warn(message: &str) {
    eprintln!("{message}");
}

/// The command channel: answers until told to stop.
fn serve(
    socket: &UdpSocket,
    clients: &Mutex<Vec<SocketAddr>>,
    stop: &AtomicBool,
    server_info: &[u8],
    model_defs: &[u8],
) {
    let mut buf = vec![0u8; 65_536];
    while !stop.load(Ordering::SeqCst) {
        let (n, from) = match socket.recv_from(&mut buf) {
            Ok(x) => x,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                continue
            }
            Err(_) => continue,
        };
        if !from.ip().is_loopback() {
            continue;
        }
        let Ok(p) = Packet::parse(&buf[..n]) else {
            continue;
        };
        let remember = |add: bool| {
            let mut c = clients
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            c.retain(|a| *a != from);
            if add {
                c.push(from);
            }
        };
        let reply: Option<&[u8]> = match p.id {
            message::CONNECT => {
                remember(true);
                Some(server_info)
            }
            message::REQUEST_MODEL_DEF => Some(model_defs),
            message::KEEP_ALIVE => {
                remember(true);
                None
            }
            message::DISCONNECT => {
                remember(false);
                None
            }
            // Text commands: "0", success, for any.
            message::REQUEST => Some(&[0x03, 0x00, 0x04, 0x00, 0, 0, 0, 0][..]),
            _ => Some(&[0x64, 0x00, 0x00, 0x00][..]),
        };
        if let Some(r) = reply {
            let _ = socket.send_to(r, from);
        }
    }
}
