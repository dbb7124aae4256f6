//! A small blocking client of the control socket (for the `dyret` subcommands and tests).
//!
//! ```no_run
//! # fn main() -> Result<(), dyret::daemon::client::ClientError> {
//! use dyret::daemon::{api::Request, client::Client};
//! let mut client = Client::connect("/run/dyret/dyret.sock")?;
//! let status = client.request(Request::Status)?;
//! # let _ = status; Ok(()) }
//! ```

use std::collections::VecDeque;
use std::io::{self, BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use thiserror::Error;

use super::api::{ApiError, ClientMessage, Event, Request, Response, ServerMessage};

/// How long connecting may take.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);

/// How long an answer may take by default (a request blocks the daemon for a few ticks at most;
/// starting an experiment reads its journal).
pub const REQUEST_TIMEOUT: Duration = Duration::from_secs(30);

/// A client failure.
#[derive(Debug, Error)]
pub enum ClientError {
    /// The socket could not be reached.
    #[error("cannot connect to the dyret daemon at {}: {}", .path.display(), .problem)]
    Connect {
        /// The socket path.
        path: PathBuf,
        /// What is wrong with it, for people, with what to do (see [`ConnectProblem`]).
        problem: ConnectProblem,
        /// The operating system's error.
        error: io::Error,
    },
    /// The daemon refused the request.
    #[error("the daemon answered: {}", .0.message)]
    Api(ApiError),
    /// No answer in time.
    #[error("no answer from the daemon within {0:?}")]
    Timeout(Duration),
    /// The daemon closed the connection.
    #[error("the daemon closed the connection")]
    Closed,
    /// The daemon sent something this client does not understand.
    #[error("unexpected line from the daemon: {0}")]
    Protocol(String),
    /// Reading or writing failed.
    #[error("control socket: {0}")]
    Io(#[from] io::Error),
}

/// Why a control socket could not be reached, diagnosed from the path itself so that the hint
/// fits: a directory or a regular file given as the socket, a socket nobody listens on, no
/// socket at all.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ConnectProblem {
    /// Nothing exists at the path.
    Missing {
        /// The path is the robot's (under /run/dyret), where systemd starts the daemon.
        system: bool,
    },
    /// The path is a directory.
    Directory,
    /// The path exists but is not a socket (a regular file, a device …).
    NotASocket,
    /// A socket, but no process accepts on it (a daemon that died and left it behind).
    Refused {
        /// As for [`ConnectProblem::Missing`].
        system: bool,
    },
    /// The socket exists but this user may not use it.
    PermissionDenied,
    /// The daemon did not accept in time.
    TimedOut(Duration),
    /// Anything else the operating system said.
    Other(String),
}

/// Where systemd's daemon puts its socket; hints about `systemctl` only make sense there.
const SYSTEM_SOCKET_DIR: &str = "/run/dyret";

impl ConnectProblem {
    /// Tells what is at `path`, after connecting to it failed with `error`.
    pub fn diagnose(path: &Path, error: &io::Error) -> Self {
        use std::os::unix::fs::FileTypeExt as _;
        let system = path.starts_with(SYSTEM_SOCKET_DIR);
        match std::fs::metadata(path) {
            Err(e) if e.kind() == io::ErrorKind::NotFound => Self::Missing { system },
            Ok(m) if m.is_dir() => Self::Directory,
            Ok(m) if !m.file_type().is_socket() => Self::NotASocket,
            _ => match error.kind() {
                io::ErrorKind::ConnectionRefused => Self::Refused { system },
                io::ErrorKind::NotFound => Self::Missing { system },
                io::ErrorKind::PermissionDenied => Self::PermissionDenied,
                _ => Self::Other(error.to_string()),
            },
        }
    }
}

impl std::fmt::Display for ConnectProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        const SYSTEMCTL: &str = "start it with `sudo systemctl start dyret` (its log: \
                                 `journalctl -u dyret -b`)";
        const BY_HAND: &str = if cfg!(feature = "sim") {
            "start one on it with `dyret daemon --sim --socket` and this path (the simulated \
             robot), or point --socket or DYRET_SOCKET at the socket of a running daemon"
        } else {
            "start the daemon with `--socket` and this path, or point --socket or DYRET_SOCKET \
             at the socket of a running daemon"
        };
        match self {
            Self::Missing { system: true } => write!(f, "no socket there: the daemon is not running; {SYSTEMCTL}"),
            Self::Missing { system: false } => write!(f, "no socket there: no daemon runs with this socket; {BY_HAND}"),
            Self::Directory => f.write_str("that is a directory, not a socket; give the socket's own path (e.g. /run/dyret/dyret.sock)"),
            Self::NotASocket => f.write_str("that is not a socket (a regular file or a device); give the daemon's socket (e.g. /run/dyret/dyret.sock)"),
            Self::Refused { system: true } => write!(f, "a socket, but nothing listens on it (the daemon stopped or crashed); {SYSTEMCTL}"),
            Self::Refused { system: false } => write!(f, "a socket, but nothing listens on it (its daemon stopped or crashed); {BY_HAND}"),
            Self::PermissionDenied => f.write_str("permission denied; join the daemon's group (`sudo usermod -aG dyret $USER`, then log in again)"),
            Self::TimedOut(t) => write!(f, "the daemon did not accept the connection within {t:?} (busy or hung?)"),
            Self::Other(e) => f.write_str(e),
        }
    }
}

/// A connection to the daemon.
#[derive(Debug)]
pub struct Client {
    reader: BufReader<UnixStream>,
    writer: UnixStream,
    /// A line read partly before a timeout.
    partial: Vec<u8>,
    next_id: u64,
    events: VecDeque<Event>,
    timeout: Duration,
}

impl Client {
    /// Connects to the socket at `path` (within [`CONNECT_TIMEOUT`]).
    ///
    /// # Errors
    /// [`ClientError::Connect`], naming the path.
    pub fn connect(path: impl AsRef<Path>) -> Result<Self, ClientError> {
        Self::connect_timeout(path, CONNECT_TIMEOUT)
    }

    /// Connects to the socket at `path`, waiting at most `timeout`.
    ///
    /// # Errors
    /// [`ClientError::Connect`], naming the path.
    pub fn connect_timeout(path: impl AsRef<Path>, timeout: Duration) -> Result<Self, ClientError> {
        let path = path.as_ref().to_path_buf();
        let (tx, rx) = mpsc::channel();
        let target = path.clone();
        // std has no connect timeout for Unix sockets; a full backlog would block.
        std::thread::spawn(move || {
            let _ = tx.send(UnixStream::connect(target));
        });
        let stream = match rx.recv_timeout(timeout) {
            Ok(Ok(stream)) => stream,
            Ok(Err(error)) => {
                let problem = ConnectProblem::diagnose(&path, &error);
                return Err(ClientError::Connect {
                    path,
                    problem,
                    error,
                });
            }
            Err(_) => {
                return Err(ClientError::Connect {
                    path,
                    problem: ConnectProblem::TimedOut(timeout),
                    error: io::Error::new(
                        io::ErrorKind::TimedOut,
                        format!("no connection within {timeout:?}"),
                    ),
                })
            }
        };
        let writer = stream.try_clone()?;
        writer.set_write_timeout(Some(REQUEST_TIMEOUT))?;
        Ok(Self {
            reader: BufReader::new(stream),
            writer,
            partial: Vec::new(),
            next_id: 1,
            events: VecDeque::new(),
            timeout: REQUEST_TIMEOUT,
        })
    }

    /// Sets how long [`request`](Self::request) waits for its answer.
    pub fn set_timeout(&mut self, timeout: Duration) {
        self.timeout = timeout;
    }

    /// Sends `request` and waits for its answer; events arriving meanwhile are kept for
    /// [`next_event`](Self::next_event).
    ///
    /// # Errors
    /// The daemon's error ([`ClientError::Api`]), a timeout, or a connection problem.
    pub fn request(&mut self, request: Request) -> Result<Response, ClientError> {
        let id = self.next_id;
        self.next_id += 1;
        let id = Some(id);
        let mut line = serde_json::to_string(&ClientMessage { id, request })
            .map_err(|e| ClientError::Protocol(e.to_string()))?;
        line.push('\n');
        self.writer.write_all(line.as_bytes())?;
        let deadline = Instant::now() + self.timeout;
        loop {
            let Some(message) = self.read_message(deadline)? else {
                return Err(ClientError::Timeout(self.timeout));
            };
            match message {
                ServerMessage::Event { event } => self.events.push_back(event),
                ServerMessage::Response { id: got, result } if got == id => return Ok(result),
                ServerMessage::Error { id: got, error } if got == id || got.is_none() => {
                    return Err(ClientError::Api(error))
                }
                _ => {} // an answer to an earlier request that timed out
            }
        }
    }

    /// The next event (after `subscribe`), waiting at most `timeout`; `None` if none came.
    ///
    /// # Errors
    /// A connection problem, or the daemon closed the connection.
    pub fn next_event(&mut self, timeout: Duration) -> Result<Option<Event>, ClientError> {
        if let Some(event) = self.events.pop_front() {
            return Ok(Some(event));
        }
        let deadline = Instant::now() + timeout;
        loop {
            match self.read_message(deadline)? {
                None => return Ok(None),
                Some(ServerMessage::Event { event }) => return Ok(Some(event)),
                Some(_) => {} // a late answer
            }
        }
    }

    /// Reads one message before `deadline`; `None` on timeout.
    fn read_message(&mut self, deadline: Instant) -> Result<Option<ServerMessage>, ClientError> {
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            self.reader.get_ref().set_read_timeout(Some(left))?;
            match self.reader.read_until(b'\n', &mut self.partial) {
                Ok(0) => return Err(ClientError::Closed),
                Ok(_) if self.partial.last() != Some(&b'\n') => return Err(ClientError::Closed),
                Ok(_) => {
                    let line = std::mem::take(&mut self.partial);
                    return serde_json::from_slice(&line).map(Some).map_err(|e| {
                        ClientError::Protocol(format!(
                            "{e}: {}",
                            String::from_utf8_lossy(&line).trim_end()
                        ))
                    });
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                    ) => {}
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e.into()),
            }
        }
    }
}
