//! The console's side of the daemon's control socket: one connection that follows the
//! daemon's events, one that polls `status`, one for the browsers' requests.
//!
//! Each runs on a plain thread with the blocking [`Client`], so a slow or absent daemon never
//! stalls the web server; what they learn goes to every browser through one broadcast channel
//! of [`Push`] messages. A lost connection is retried once a second, and the browsers are told
//! (`link` messages) while the daemon cannot be reached.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, RwLock};
use std::time::Duration;

use serde::Serialize;
use tokio::sync::broadcast;

use crate::daemon::api::{Event, Request, Response, StatusReport};
use crate::daemon::client::{Client, ClientError};

/// Events kept for a browser that connects later (its event list starts with them).
pub const RECENT_EVENTS: usize = 500;

/// Messages queued per browser before it counts as lagging.
const PUSH_QUEUE: usize = 1024;

/// How long to wait before connecting again after a failure.
const RETRY: Duration = Duration::from_secs(1);

/// A message to every browser, over the WebSocket. The JSON tag is `type`.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Push {
    /// The daemon's latest status report.
    Status {
        /// The report.
        status: Box<StatusReport>,
    },
    /// Something the daemon published.
    Event {
        /// The event.
        event: Event,
    },
    /// Whether the daemon can be reached.
    Link {
        /// Reached.
        connected: bool,
        /// For people.
        detail: String,
    },
}

/// The console's connections to the daemon; see the module documentation.
#[derive(Debug)]
pub struct DaemonLink {
    socket: PathBuf,
    requests: Mutex<Option<Client>>,
    latest: RwLock<Option<StatusReport>>,
    connected: AtomicBool,
    stopping: AtomicBool,
    push: broadcast::Sender<Push>,
    recent: Mutex<VecDeque<Event>>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl DaemonLink {
    /// Connects to the daemon at `socket` (or keeps trying), polling its status every `poll`.
    pub fn start(socket: &Path, poll: Duration) -> Arc<Self> {
        let (push, _) = broadcast::channel(PUSH_QUEUE);
        let link = Arc::new(Self {
            socket: socket.to_path_buf(),
            requests: Mutex::new(None),
            latest: RwLock::new(None),
            connected: AtomicBool::new(false),
            stopping: AtomicBool::new(false),
            push,
            recent: Mutex::new(VecDeque::new()),
        });
        let events = Arc::clone(&link);
        std::thread::Builder::new()
            .name("console-events".into())
            .spawn(move || events.follow_events())
            .ok();
        let status = Arc::clone(&link);
        std::thread::Builder::new()
            .name("console-status".into())
            .spawn(move || status.poll_status(poll))
            .ok();
        link
    }

    /// Ends the threads (within about a second).
    pub fn stop(&self) {
        self.stopping.store(true, Ordering::SeqCst);
    }

    /// The socket path.
    pub fn socket(&self) -> &Path {
        &self.socket
    }

    /// Sends one request on the request connection (connecting first if needed).
    ///
    /// # Errors
    /// The daemon's refusal ([`ClientError::Api`]) or why it could not be asked.
    pub fn request(&self, request: Request) -> Result<Response, ClientError> {
        let mut client = lock(&self.requests);
        if client.is_none() {
            *client = Some(Client::connect(&self.socket)?);
        }
        let Some(c) = client.as_mut() else {
            return Err(ClientError::Closed);
        };
        let result = c.request(request);
        if matches!(
            result,
            Err(ClientError::Closed | ClientError::Io(_) | ClientError::Timeout(_))
        ) {
            // A stale connection: the next request connects again.
            *client = None;
        }
        result
    }

    /// The latest status report, if one was read.
    pub fn latest(&self) -> Option<StatusReport> {
        self.latest
            .read()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone()
    }

    /// Whether the daemon answered the last status poll.
    pub fn connected(&self) -> bool {
        self.connected.load(Ordering::SeqCst)
    }

    /// A receiver of every [`Push`] from now on.
    pub fn subscribe(&self) -> broadcast::Receiver<Push> {
        self.push.subscribe()
    }

    /// The last [`RECENT_EVENTS`] events, oldest first.
    pub fn recent_events(&self) -> Vec<Event> {
        lock(&self.recent).iter().cloned().collect()
    }

    fn publish(&self, push: Push) {
        // No browser is fine.
        let _ = self.push.send(push);
    }

    fn follow_events(&self) {
        while !self.stopping.load(Ordering::SeqCst) {
            let mut client = match Client::connect(&self.socket) {
                Ok(c) => c,
                Err(_) => {
                    std::thread::sleep(RETRY);
                    continue;
                }
            };
            if client.request(Request::Subscribe).is_err() {
                std::thread::sleep(RETRY);
                continue;
            }
            while !self.stopping.load(Ordering::SeqCst) {
                match client.next_event(Duration::from_millis(500)) {
                    Ok(Some(event)) => {
                        {
                            let mut recent = lock(&self.recent);
                            if recent.len() == RECENT_EVENTS {
                                recent.pop_front();
                            }
                            recent.push_back(event.clone());
                        }
                        self.publish(Push::Event { event });
                    }
                    Ok(None) => {}
                    Err(_) => break,
                }
            }
        }
    }

    fn poll_status(&self, poll: Duration) {
        let mut client: Option<Client> = None;
        while !self.stopping.load(Ordering::SeqCst) {
            if client.is_none() {
                client = Client::connect(&self.socket).ok();
            }
            let report = client.as_mut().map(|c| c.request(Request::Status));
            match report {
                Some(Ok(Response::Status(status))) => {
                    if !self.connected.swap(true, Ordering::SeqCst) {
                        self.publish(Push::Link {
                            connected: true,
                            detail: format!("connected to {}", self.socket.display()),
                        });
                    }
                    *self
                        .latest
                        .write()
                        .unwrap_or_else(std::sync::PoisonError::into_inner) =
                        Some((*status).clone());
                    self.publish(Push::Status { status });
                    std::thread::sleep(poll);
                }
                other => {
                    client = None;
                    let detail = match other {
                        Some(Err(e)) => e.to_string(),
                        Some(Ok(r)) => format!("unexpected answer to status: {r:?}"),
                        None => format!("cannot connect to {}", self.socket.display()),
                    };
                    if self.connected.swap(false, Ordering::SeqCst) || self.latest().is_none() {
                        self.publish(Push::Link {
                            connected: false,
                            detail,
                        });
                    }
                    std::thread::sleep(RETRY);
                }
            }
        }
    }
}
