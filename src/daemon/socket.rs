//! The control socket's server: a Unix domain socket speaking the JSON-lines protocol of
//! [`api`](super::api), in front of a [`Service`].
//!
//! The server runs a small tokio runtime on its own threads (`dyret-socket`), so the daemon's
//! control loop never waits for a client:
//!
//! - one accept task; at most [`MAX_CONNECTIONS`] connections at once (the rest get one
//!   `not_allowed` error line and are closed);
//! - per connection a reader task (reads lines of at most [`MAX_REQUEST_BYTES`], classifies
//!   them, runs [`Service::handle`] on the blocking pool, one request at a time, so answers come
//!   in request order), a writer task (drains a bounded queue of [`WRITE_QUEUE_LINES`] lines
//!   into the socket) and, after `subscribe`, an event task (forwards the broadcast channel);
//! - every line for a client goes through that queue with `try_send`: a client that does not
//!   read fills it, and is then dropped; nothing the daemon does ever waits for a client;
//! - a task that panics ends only its own connection.
//!
//! Errors are classified in this order: invalid UTF-8, not JSON or not a JSON object →
//! `malformed`; longer than [`MAX_REQUEST_BYTES`] → `oversized` (the rest of the line is
//! skipped; the connection stays usable); no `cmd`, or one the protocol does not have →
//! `unknown_command`; a known command whose fields do not fit → `invalid_argument`. The `id` is
//! echoed whenever it can be read as an unsigned integer — except for `experiment`, whose own
//! `id` field (the experiment's, a string) shares the envelope's key: that request is read
//! without an envelope id and answered without one.
//!
//! `subscribe` is answered by the server itself (with [`Service::subscribe`]); every other
//! request goes to [`Service::handle`].

use std::io;
use std::os::unix::fs::{FileTypeExt, MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use serde_json::Value;
use thiserror::Error;
use tokio::io::{AsyncBufReadExt, AsyncRead, AsyncWriteExt, BufReader};
use tokio::net::unix::OwnedWriteHalf;
use tokio::net::{UnixListener, UnixStream};
use tokio::sync::{broadcast, mpsc, Notify, Semaphore};

use super::api::{
    ApiError, ClientMessage, ErrorKind, Event, Response, ServerMessage, Service, MAX_REQUEST_BYTES,
};

/// Connections served at once; more are refused with an error line.
pub const MAX_CONNECTIONS: usize = 64;

/// Lines queued for one client (answers and events); a client that lets it fill is dropped.
pub const WRITE_QUEUE_LINES: usize = 1024;

/// The socket file's mode: owner and group (the `dyret` group) read and write.
pub const SOCKET_MODE: u32 = 0o660;

/// Every `cmd` of [`Request`](super::api::Request), as written on the wire.
pub const KNOWN_COMMANDS: &[&str] = &[
    "status",
    "torque",
    "rest",
    "estop",
    "walk",
    "stop",
    "subscribe",
    "experiment_start",
    "experiments",
    "experiment",
    "operator",
    "reboot_servos",
];

/// Why the server could not start.
#[derive(Debug, Error)]
pub enum SocketError {
    /// The socket's directory does not exist (under systemd: `RuntimeDirectory=dyret`).
    #[error("{}: the socket's directory does not exist", .0.display())]
    NoParent(PathBuf),
    /// Another process listens on the socket.
    #[error("{}: another process is listening on this socket (is a dyret daemon already running?)", .0.display())]
    InUse(PathBuf),
    /// Something that is not a socket is in the way.
    #[error("{}: exists and is not a socket; refusing to replace it", .0.display())]
    NotASocket(PathBuf),
    /// A file operation failed.
    #[error("{}: {what}: {source}", .path.display())]
    Io {
        /// The socket path.
        path: PathBuf,
        /// What was being done.
        what: &'static str,
        /// The error.
        source: io::Error,
    },
}

/// The running server; [`ServerHandle::shutdown`] stops it (dropping it does too).
#[derive(Debug)]
pub struct ServerHandle {
    runtime: Option<tokio::runtime::Runtime>,
    path: PathBuf,
    /// Device and inode of the socket file we bound, so shutdown removes only our own file.
    identity: (u64, u64),
}

impl ServerHandle {
    /// The socket's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Stops accepting, closes every connection and removes the socket file.
    pub fn shutdown(mut self) {
        self.stop();
    }

    fn stop(&mut self) {
        if let Some(rt) = self.runtime.take() {
            // Drops every task (closing the connections); requests running on the blocking pool
            // get a moment to finish. Inside another runtime, waiting is not allowed.
            if tokio::runtime::Handle::try_current().is_ok() {
                rt.shutdown_background();
            } else {
                rt.shutdown_timeout(Duration::from_secs(1));
            }
            if let Ok(m) = std::fs::symlink_metadata(&self.path) {
                if (m.dev(), m.ino()) == self.identity {
                    let _ = std::fs::remove_file(&self.path);
                }
            }
        }
    }
}

impl Drop for ServerHandle {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Checks that a server could bind `path`: its directory exists, nobody listens there and
/// nothing that is not a socket is in the way; a stale socket file (nobody listening) is
/// removed. The daemon calls this *before* start-up, so a second daemon on the same socket is
/// refused before it touches the serial ports (a start-up would ping, configure and move the
/// servos the first daemon drives).
///
/// # Errors
/// As [`spawn_server`].
pub fn check_free(path: &Path) -> Result<(), SocketError> {
    let io_err = |what: &'static str| {
        let path = path.to_path_buf();
        move |source| SocketError::Io { path, what, source }
    };
    let parent = match path.parent() {
        Some(p) if p.as_os_str().is_empty() => Path::new("."),
        Some(p) => p,
        None => return Err(SocketError::NoParent(path.to_path_buf())),
    };
    if !parent.is_dir() {
        return Err(SocketError::NoParent(path.to_path_buf()));
    }
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_socket() => match std::os::unix::net::UnixStream::connect(path) {
            Ok(_) => return Err(SocketError::InUse(path.to_path_buf())),
            Err(_) => std::fs::remove_file(path).map_err(io_err("removing the stale socket"))?,
        },
        Ok(_) => return Err(SocketError::NotASocket(path.to_path_buf())),
        Err(e) if e.kind() == io::ErrorKind::NotFound => {}
        Err(e) => return Err(io_err("inspecting")(e)),
    }
    Ok(())
}

/// Binds the socket at `path` (mode 0660), starts serving `service` on a runtime of its own and
/// returns once the socket listens.
///
/// A stale socket file (nobody listening) is replaced; a live one is refused.
///
/// # Errors
/// The directory is missing, another process listens there, something else is in the way, or
/// binding failed.
pub fn spawn_server(path: &Path, service: Arc<dyn Service>) -> Result<ServerHandle, SocketError> {
    let io_err = |what: &'static str| {
        let path = path.to_path_buf();
        move |source| SocketError::Io { path, what, source }
    };
    check_free(path)?;
    let listener = std::os::unix::net::UnixListener::bind(path).map_err(io_err("binding"))?;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(SOCKET_MODE))
        .map_err(io_err("setting the mode"))?;
    let meta = std::fs::symlink_metadata(path).map_err(io_err("inspecting"))?;
    listener
        .set_nonblocking(true)
        .map_err(io_err("setting non-blocking mode"))?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .max_blocking_threads(MAX_CONNECTIONS)
        .thread_name("dyret-socket")
        .enable_all()
        .build()
        .map_err(io_err("starting the runtime"))?;
    let listener = {
        let _guard = runtime.enter();
        UnixListener::from_std(listener).map_err(io_err("registering the listener"))?
    };
    runtime.spawn(accept_loop(listener, service));
    Ok(ServerHandle {
        runtime: Some(runtime),
        path: path.to_path_buf(),
        identity: (meta.dev(), meta.ino()),
    })
}

async fn accept_loop(listener: UnixListener, service: Arc<dyn Service>) {
    let slots = Arc::new(Semaphore::new(MAX_CONNECTIONS));
    loop {
        let stream = match listener.accept().await {
            Ok((stream, _)) => stream,
            Err(e) => {
                // Out of file descriptors and the like: wait for connections to close.
                tracing::warn!("control socket: accept failed: {e}");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        match Arc::clone(&slots).try_acquire_owned() {
            Ok(permit) => {
                let service = Arc::clone(&service);
                tokio::spawn(async move {
                    // A panic ends this task only (tokio catches it); the permit is released
                    // while unwinding.
                    let _permit = permit;
                    serve(stream, service).await;
                });
            }
            Err(_) => {
                tokio::spawn(refuse(stream));
            }
        }
    }
}

async fn refuse(mut stream: UnixStream) {
    let line = encode(&ServerMessage::Error {
        id: None,
        error: ApiError::new(
            ErrorKind::NotAllowed,
            format!("too many connections (at most {MAX_CONNECTIONS}); try again later"),
        ),
    });
    let _ = tokio::time::timeout(Duration::from_secs(1), async {
        stream.write_all(line.as_bytes()).await?;
        stream.shutdown().await
    })
    .await;
}

/// One message as a line (with its newline).
fn encode(message: &ServerMessage) -> String {
    let mut line = serde_json::to_string(message).unwrap_or_else(|e| {
        serde_json::to_string(&ServerMessage::Error {
            id: None,
            error: ApiError::new(ErrorKind::Failed, format!("cannot encode the answer: {e}")),
        })
        .unwrap_or_default()
    });
    line.push('\n');
    line
}

/// The sending side of a connection's write queue; a full queue closes the connection.
#[derive(Clone)]
struct Outbox {
    tx: mpsc::Sender<String>,
    kill: Arc<Notify>,
}

impl Outbox {
    /// Queues `message`; false (and the connection is being closed) if the client cannot keep up
    /// or is gone.
    fn push(&self, message: &ServerMessage) -> bool {
        match self.tx.try_send(encode(message)) {
            Ok(()) => true,
            Err(mpsc::error::TrySendError::Full(_)) => {
                tracing::warn!("control socket: a client does not read its answers; dropping it");
                self.kill.notify_one();
                false
            }
            Err(mpsc::error::TrySendError::Closed(_)) => {
                self.kill.notify_one();
                false
            }
        }
    }
}

async fn serve(stream: UnixStream, service: Arc<dyn Service>) {
    let (read, write) = stream.into_split();
    let (tx, rx) = mpsc::channel(WRITE_QUEUE_LINES);
    let kill = Arc::new(Notify::new());
    let outbox = Outbox {
        tx,
        kill: Arc::clone(&kill),
    };
    let writer = tokio::spawn(write_loop(write, rx, Arc::clone(&kill)));
    let mut events: Option<tokio::task::JoinHandle<()>> = None;
    let killed = tokio::select! {
        () = read_loop(read, service, outbox, &mut events) => false,
        () = kill.notified() => true,
    };
    if let Some(events) = events {
        events.abort();
    }
    let mut writer = writer;
    if !killed {
        // The queue's senders are gone with the reader and the event task: the writer flushes
        // what is queued and ends, unless the client does not read (then it is cut off).
        let _ = tokio::time::timeout(Duration::from_secs(2), &mut writer).await;
    }
    writer.abort();
}

async fn write_loop(mut write: OwnedWriteHalf, mut rx: mpsc::Receiver<String>, kill: Arc<Notify>) {
    while let Some(line) = rx.recv().await {
        if write.write_all(line.as_bytes()).await.is_err() {
            kill.notify_one();
            return;
        }
    }
    let _ = write.shutdown().await;
}

async fn read_loop<R: AsyncRead + Unpin>(
    read: R,
    service: Arc<dyn Service>,
    outbox: Outbox,
    events: &mut Option<tokio::task::JoinHandle<()>>,
) {
    let mut lines = LineReader::new(read);
    loop {
        let line = match lines.next().await {
            Ok(Line::Complete(line)) => line,
            Ok(Line::Oversized) => {
                service.count_request("oversized");
                let error = ApiError::new(
                    ErrorKind::Oversized,
                    format!("request longer than {MAX_REQUEST_BYTES} bytes; skipped"),
                );
                if !outbox.push(&ServerMessage::Error { id: None, error }) {
                    return;
                }
                continue;
            }
            Ok(Line::Eof) | Err(_) => return,
        };
        let classified = classify(&line);
        service.count_request(match &classified {
            Ok(m) => command_name(&m.request),
            Err((_, e)) => error_kind_name(e.kind),
        });
        let answer = match classified {
            Err((id, error)) => ServerMessage::Error { id, error },
            Ok(ClientMessage {
                id,
                request: super::api::Request::Subscribe,
            }) => {
                if events.is_none() {
                    let rx = service.subscribe();
                    // The answer is queued before any event, so it comes first.
                    if !outbox.push(&ServerMessage::Response {
                        id,
                        result: Response::Subscribed,
                    }) {
                        return;
                    }
                    *events = Some(tokio::spawn(forward_events(rx, outbox.clone())));
                    continue;
                }
                ServerMessage::Response {
                    id,
                    result: Response::Subscribed,
                }
            }
            Ok(ClientMessage { id, request }) => {
                let service = Arc::clone(&service);
                match tokio::task::spawn_blocking(move || service.handle(request)).await {
                    Ok(Ok(result)) => ServerMessage::Response { id, result },
                    Ok(Err(error)) => ServerMessage::Error { id, error },
                    Err(e) => {
                        tracing::error!("control socket: the request handler failed: {e}");
                        ServerMessage::Error {
                            id,
                            error: ApiError::new(
                                ErrorKind::Failed,
                                "internal error: the request handler panicked",
                            ),
                        }
                    }
                }
            }
        };
        if !outbox.push(&answer) {
            return;
        }
    }
}

async fn forward_events(mut rx: broadcast::Receiver<Event>, outbox: Outbox) {
    loop {
        let event = match rx.recv().await {
            Ok(event) => event,
            Err(broadcast::error::RecvError::Lagged(missed)) => Event::Lagged { missed },
            Err(broadcast::error::RecvError::Closed) => return,
        };
        if !outbox.push(&ServerMessage::Event { event }) {
            return;
        }
    }
}

/// A request's `cmd` as written on the wire.
pub fn command_name(request: &super::api::Request) -> &'static str {
    use super::api::Request as R;
    match request {
        R::Status => "status",
        R::Torque { .. } => "torque",
        R::Rest => "rest",
        R::Estop => "estop",
        R::Walk { .. } => "walk",
        R::Stop => "stop",
        R::Subscribe => "subscribe",
        R::ExperimentStart { .. } => "experiment_start",
        R::Experiments => "experiments",
        R::Experiment { .. } => "experiment",
        R::Operator { .. } => "operator",
        R::RebootServos => "reboot_servos",
    }
}

/// An error kind as written on the wire.
pub fn error_kind_name(kind: ErrorKind) -> &'static str {
    match kind {
        ErrorKind::Malformed => "malformed",
        ErrorKind::Oversized => "oversized",
        ErrorKind::UnknownCommand => "unknown_command",
        ErrorKind::InvalidArgument => "invalid_argument",
        ErrorKind::NotAllowed => "not_allowed",
        ErrorKind::NotFound => "not_found",
        ErrorKind::Failed => "failed",
    }
}

/// Classifies one request line (without its newline).
///
/// # Errors
/// The id (when readable) and the error to answer with.
pub fn classify(line: &[u8]) -> Result<ClientMessage, (Option<u64>, ApiError)> {
    let malformed = |m: String| (None, ApiError::new(ErrorKind::Malformed, m));
    let text = std::str::from_utf8(line)
        .map_err(|e| malformed(format!("not valid UTF-8: {e}")))?
        .trim();
    if text.is_empty() {
        return Err(malformed("empty line: expected a JSON object".into()));
    }
    let value: Value =
        serde_json::from_str(text).map_err(|e| malformed(format!("not JSON: {e}")))?;
    let Value::Object(object) = &value else {
        return Err(malformed(format!(
            "expected a JSON object, found {}",
            match value {
                Value::Null => "null",
                Value::Bool(_) => "a boolean",
                Value::Number(_) => "a number",
                Value::String(_) => "a string",
                Value::Array(_) => "an array",
                Value::Object(_) => "an object",
            }
        )));
    };
    let id = object.get("id").and_then(Value::as_u64);
    let unknown = |m: String| (id, ApiError::new(ErrorKind::UnknownCommand, m));
    let invalid =
        |e: serde_json::Error| (id, ApiError::new(ErrorKind::InvalidArgument, e.to_string()));
    match object.get("cmd") {
        None => return Err(unknown("no `cmd` field".into())),
        Some(Value::String(cmd)) if KNOWN_COMMANDS.contains(&cmd.as_str()) => {}
        Some(Value::String(cmd)) => {
            let shown: String = cmd.chars().take(64).collect();
            return Err(unknown(format!(
                "unknown command `{shown}`; known: {}",
                KNOWN_COMMANDS.join(", ")
            )));
        }
        Some(_) => return Err(unknown("`cmd` must be a string".into())),
    }
    serde_json::from_value::<ClientMessage>(value).map_err(invalid)
}

enum Line {
    Complete(Vec<u8>),
    Oversized,
    Eof,
}

/// Reads lines of at most [`MAX_REQUEST_BYTES`] without ever buffering more.
struct LineReader<R> {
    inner: BufReader<R>,
    buf: Vec<u8>,
    /// Inside an oversized line (already reported): drop bytes up to the next newline.
    skipping: bool,
}

impl<R: AsyncRead + Unpin> LineReader<R> {
    fn new(read: R) -> Self {
        Self {
            inner: BufReader::with_capacity(16 * 1024, read),
            buf: Vec::new(),
            skipping: false,
        }
    }

    async fn next(&mut self) -> io::Result<Line> {
        loop {
            let available = self.inner.fill_buf().await?;
            if available.is_empty() {
                if self.skipping || self.buf.is_empty() {
                    return Ok(Line::Eof);
                }
                return Ok(Line::Complete(std::mem::take(&mut self.buf)));
            }
            let newline = available.iter().position(|&b| b == b'\n');
            let take = newline.unwrap_or(available.len());
            if self.skipping {
                self.inner.consume(take + usize::from(newline.is_some()));
                if newline.is_some() {
                    self.skipping = false;
                }
                continue;
            }
            if self.buf.len() + take > MAX_REQUEST_BYTES {
                self.buf = Vec::new();
                self.inner.consume(take + usize::from(newline.is_some()));
                // Without the newline yet, skip the rest of the line on later calls.
                self.skipping = newline.is_none();
                return Ok(Line::Oversized);
            }
            self.buf.extend_from_slice(&available[..take]);
            self.inner.consume(take + usize::from(newline.is_some()));
            if newline.is_some() {
                let mut line = std::mem::take(&mut self.buf);
                if line.last() == Some(&b'\r') {
                    line.pop();
                }
                return Ok(Line::Complete(line));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::daemon::api::Request;
    use crate::supervisor::{ExperimentConfig, OperatorAction};

    #[test]
    fn known_commands_are_the_protocols() {
        let all = [
            Request::Status,
            Request::Torque { on: true },
            Request::Rest,
            Request::Estop,
            Request::Walk {
                complexity: 0.0,
                genotype: None,
                duration_s: 1.0,
            },
            Request::Stop,
            Request::Subscribe,
            Request::ExperimentStart {
                config: Box::new(ExperimentConfig::new("x", 0.0, 8, 1)),
            },
            Request::Experiments,
            Request::Experiment { id: "x".into() },
            Request::Operator {
                action: OperatorAction::Continue,
                distance_m: None,
                prompt: Some(3),
                origin: None,
            },
            Request::RebootServos,
        ];
        assert_eq!(all.len(), KNOWN_COMMANDS.len());
        for (request, name) in all.into_iter().zip(KNOWN_COMMANDS) {
            // Without an envelope id: `experiment`'s own `id` field shares its key.
            let text = serde_json::to_string(&ClientMessage {
                id: None,
                request: request.clone(),
            })
            .unwrap();
            let value: Value = serde_json::from_str(&text).unwrap();
            assert_eq!(value["cmd"], *name);
            assert_eq!(command_name(&request), *name);
            assert_eq!(classify(text.as_bytes()).unwrap().request, request);
        }
    }

    #[test]
    fn classification() {
        let kind = |line: &[u8]| classify(line).unwrap_err().1.kind;
        assert_eq!(kind(b""), ErrorKind::Malformed);
        assert_eq!(kind(b"\xff\xfe"), ErrorKind::Malformed);
        assert_eq!(kind(b"[1,2]"), ErrorKind::Malformed);
        assert_eq!(kind(b"{\"cmd\":"), ErrorKind::Malformed);
        assert_eq!(kind(b"{}"), ErrorKind::UnknownCommand);
        assert_eq!(kind(b"{\"cmd\":7}"), ErrorKind::UnknownCommand);
        assert_eq!(kind(b"{\"cmd\":\"dance\"}"), ErrorKind::UnknownCommand);
        assert_eq!(kind(b"{\"cmd\":\"torque\"}"), ErrorKind::InvalidArgument);
        assert_eq!(
            kind(b"{\"cmd\":\"torque\",\"on\":\"yes\"}"),
            ErrorKind::InvalidArgument
        );
        let (id, _) = classify(b"{\"id\":9,\"cmd\":\"dance\"}").unwrap_err();
        assert_eq!(id, Some(9));
        let ok = classify(b"  {\"id\":3,\"cmd\":\"status\"}  ").unwrap();
        assert_eq!(ok.id, Some(3));
    }

    #[tokio::test]
    async fn lines_are_capped() {
        let mut input = Vec::new();
        input.extend_from_slice(b"short\n");
        input.extend(std::iter::repeat_n(b'x', MAX_REQUEST_BYTES + 10));
        input.extend_from_slice(b"\nexact");
        input.extend(std::iter::repeat_n(b'y', MAX_REQUEST_BYTES - 5));
        input.extend_from_slice(b"\nlast\r\n");
        let mut r = LineReader::new(&input[..]);
        assert!(matches!(r.next().await.unwrap(), Line::Complete(l) if l == b"short"));
        assert!(matches!(r.next().await.unwrap(), Line::Oversized));
        assert!(
            matches!(r.next().await.unwrap(), Line::Complete(l) if l.len() == MAX_REQUEST_BYTES)
        );
        assert!(matches!(r.next().await.unwrap(), Line::Complete(l) if l == b"last"));
        assert!(matches!(r.next().await.unwrap(), Line::Eof));
    }
}
