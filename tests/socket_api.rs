//! The control socket's server and client against a fake daemon ([`FakeService`]): malformed
//! requests, file handling, events, slow clients, connection limits, and the `dyret` subcommands
//! that are its clients.

use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::fs::PermissionsExt;
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use dyret::daemon::api::{
    ApiError, ClientMessage, ErrorKind, Event, LoopTiming, Prompt, PromptKind, Request, Response,
    RobotState, ServerMessage, Service, ServoStatus, StatusReport, MAX_REQUEST_BYTES,
};
use dyret::daemon::client::{Client, ClientError};
use dyret::daemon::operator::SocketOperator;
use dyret::daemon::socket::{spawn_server, ServerHandle, SocketError, MAX_CONNECTIONS};
use dyret::supervisor::fake::ZdtEvaluator;
use dyret::supervisor::{
    Durability, ExperimentConfig, ExperimentView, OperatorAction, RunEnd, Status, SummaryMember,
    Supervisor,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tokio::sync::broadcast;

#[path = "common/malformed.rs"]
mod malformed;
use malformed::malformed_case;

/// A daemon that answers from memory and fires events on demand.
struct FakeService {
    events: broadcast::Sender<Event>,
    estops: AtomicU64,
    handled: AtomicU64,
    operator_answers: Mutex<Vec<(OperatorAction, Option<f64>)>>,
    /// The experiment `experiment_start` pretends to run: (view, prompts to ask).
    experiment: Mutex<Option<ExperimentView>>,
}

impl FakeService {
    fn new() -> Arc<Self> {
        Self::with_capacity(4096)
    }

    fn with_capacity(events: usize) -> Arc<Self> {
        Arc::new(Self {
            events: broadcast::channel(events).0,
            estops: AtomicU64::new(0),
            handled: AtomicU64::new(0),
            operator_answers: Mutex::new(Vec::new()),
            experiment: Mutex::new(None),
        })
    }
}

fn report() -> StatusReport {
    StatusReport {
        version: "0.1.0".into(),
        backend: "sim".into(),
        uptime_s: 12.5,
        state: RobotState::Resting,
        reason: Some("at rest".into()),
        estopped: false,
        timing: LoopTiming {
            rate_hz: 100.0,
            ticks: 1250,
            period_mean_ms: 10.0,
            jitter_p50_us: 12.0,
            jitter_p99_us: 80.0,
            jitter_max_us: 150.0,
            overruns: 0,
            busy_mean_us: 900.0,
        },
        servos: vec![ServoStatus {
            id: 1,
            joint: "FL coxa".into(),
            position_rad: 0.1,
            current_a: 0.2,
            temperature_c: 41.0,
            voltage_v: Some(12.1),
            torque_on: true,
            hardware_error: 0,
        }],
        imu: None,
        actuator_lengths_mm: None,
        walk: None,
        warnings: vec!["servo 1 warm".into()],
        experiment: None,
        prompt: None,
        position: None,
        requests: Default::default(),
    }
}

fn view(config: &ExperimentConfig, evaluations: u64, status: Status) -> ExperimentView {
    ExperimentView {
        id: config.id.clone(),
        dir: PathBuf::from("/nonexistent/experiments").join(&config.id),
        status,
        evaluations,
        budget: config.evaluations,
        generation: evaluations / 4,
        attempts: evaluations,
        discarded: 0,
        faults: 0,
        hypervolume: 0.25 * evaluations as f64,
        pareto_front: vec![SummaryMember {
            genotype: vec![0.5; 16],
            speed_m_per_min: 3.5,
            stability: -0.25,
        }],
        torn_bytes: 0,
        config: config.clone(),
    }
}

fn prompt(id: &str, candidate: u64, evaluations: u64, budget: u64) -> Prompt {
    Prompt {
        kind: PromptKind::Reset,
        experiment: id.into(),
        generation: 0,
        candidate,
        evaluations,
        budget,
        message: format!("Reset the robot for candidate {candidate}"),
        actions: vec![
            OperatorAction::Continue,
            OperatorAction::Retry,
            OperatorAction::Discard,
            OperatorAction::Abort,
        ],
        wants_distance: false,
        start_offset: None,
        seq: candidate + 1,
    }
}

impl Service for FakeService {
    fn handle(&self, request: Request) -> Result<Response, ApiError> {
        self.handled.fetch_add(1, Ordering::SeqCst);
        match request {
            Request::Status => Ok(Response::Status(Box::new(report()))),
            Request::Estop => {
                self.estops.fetch_add(1, Ordering::SeqCst);
                Ok(Response::Ok {
                    message: "e-stop: torque off".into(),
                    tick: Some(42),
                })
            }
            Request::Torque { on } => Ok(Response::Ok {
                message: format!("torque {}", if on { "on" } else { "off" }),
                tick: Some(43),
            }),
            Request::Walk { duration_s, .. } if duration_s <= 0.0 || duration_s > 600.0 => {
                Err(ApiError::new(
                    ErrorKind::InvalidArgument,
                    format!("duration_s {duration_s} is not in (0, 600]"),
                ))
            }
            Request::Walk {
                complexity: 13.0, ..
            } => {
                panic!("the fake service panics")
            }
            Request::Walk {
                complexity: 7.0, ..
            } => {
                std::thread::sleep(Duration::from_secs(2));
                Err(ApiError::new(ErrorKind::NotFound, "slow"))
            }
            Request::Experiment { id } => Err(ApiError::new(
                ErrorKind::NotFound,
                format!("no experiment {id}"),
            )),
            Request::ExperimentStart { config } => {
                // Two evaluations, one reset prompt each (the test's operator answers them).
                let v = view(&config, 0, Status::Running);
                *self.experiment.lock().unwrap() = Some(v.clone());
                let events = self.events.clone();
                let id = config.id.clone();
                let budget = config.evaluations;
                std::thread::spawn(move || {
                    std::thread::sleep(Duration::from_millis(100));
                    let _ = events.send(Event::Prompt(prompt(&id, 0, 0, budget)));
                });
                Ok(Response::Experiment(Box::new(v)))
            }
            Request::Operator {
                action, distance_m, ..
            } => {
                let mut answers = self.operator_answers.lock().unwrap();
                answers.push((action, distance_m));
                let n = answers
                    .iter()
                    .filter(|(a, _)| *a == OperatorAction::Continue)
                    .count() as u64;
                let experiment = self.experiment.lock().unwrap().clone();
                let Some(v) = experiment else {
                    return Err(ApiError::new(ErrorKind::NotFound, "no prompt is pending"));
                };
                let events = self.events.clone();
                std::thread::spawn(move || {
                    let id = v.id.clone();
                    let budget = v.budget;
                    match action {
                        OperatorAction::Continue => {
                            let _ = events.send(Event::Evaluation {
                                experiment: id.clone(),
                                evaluations: n,
                                budget,
                                hypervolume: 0.25 * n as f64,
                                detail: format!("candidate {n}: 3.5 m/min"),
                            });
                            if n >= budget {
                                let _ = events.send(Event::ExperimentEnded {
                                    view: Box::new(view(&v.config, n, Status::Finished)),
                                    reason: "finished".into(),
                                });
                            } else {
                                let _ = events.send(Event::Prompt(prompt(&id, n, n, budget)));
                            }
                        }
                        _ => {
                            let _ = events.send(Event::Prompt(prompt(&id, n, n, budget)));
                        }
                    }
                });
                Ok(Response::Ok {
                    message: "answered".into(),
                    tick: None,
                })
            }
            _ => Err(ApiError::new(ErrorKind::NotAllowed, "not in the fake")),
        }
    }

    fn subscribe(&self) -> broadcast::Receiver<Event> {
        self.events.subscribe()
    }
}

struct Server {
    _dir: tempfile::TempDir,
    path: PathBuf,
    fake: Arc<FakeService>,
    handle: Option<ServerHandle>,
}

fn server() -> Server {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("dyret.sock");
    let fake = FakeService::new();
    let handle = spawn_server(&path, fake.clone()).unwrap();
    Server {
        _dir: dir,
        path,
        fake,
        handle: Some(handle),
    }
}

/// A raw connection: bytes in, lines out.
struct Raw {
    reader: BufReader<UnixStream>,
    writer: UnixStream,
}

impl Raw {
    fn connect(path: &Path) -> Self {
        let stream = UnixStream::connect(path).unwrap();
        stream
            .set_read_timeout(Some(Duration::from_secs(10)))
            .unwrap();
        stream
            .set_write_timeout(Some(Duration::from_secs(10)))
            .unwrap();
        Self {
            writer: stream.try_clone().unwrap(),
            reader: BufReader::new(stream),
        }
    }

    fn send(&mut self, bytes: &[u8]) {
        self.writer.write_all(bytes).unwrap();
    }

    fn line(&mut self) -> ServerMessage {
        let mut line = String::new();
        let n = self.reader.read_line(&mut line).unwrap();
        assert!(n > 0, "connection closed");
        assert!(line.ends_with('\n'));
        serde_json::from_str(&line).unwrap_or_else(|e| panic!("{e}: {line}"))
    }

    /// Nothing arrives within `wait`.
    fn silent(&mut self, wait: Duration) -> bool {
        self.reader.get_ref().set_read_timeout(Some(wait)).unwrap();
        let mut line = String::new();
        let silent = matches!(
            self.reader.read_line(&mut line),
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut)
        );
        self.reader
            .get_ref()
            .set_read_timeout(Some(Duration::from_secs(10)))
            .unwrap();
        silent && line.is_empty()
    }

    fn status_works(&mut self, id: u64) {
        self.send(format!("{{\"id\":{id},\"cmd\":\"status\"}}\n").as_bytes());
        match self.line() {
            ServerMessage::Response {
                id: got,
                result: Response::Status(r),
            } => {
                assert_eq!(got, Some(id));
                assert_eq!(r.state, RobotState::Resting);
            }
            other => panic!("expected a status response, got {other:?}"),
        }
    }
}

#[test]
fn thousand_malformed_requests_each_get_one_error_and_the_server_stays_up() {
    let s = server();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut connections: Vec<Raw> = (0..4).map(|_| Raw::connect(&s.path)).collect();
    let mut kinds = std::collections::BTreeMap::new();
    for n in 0..1000u64 {
        let (mut bytes, kind, id) = malformed_case(&mut rng, n);
        bytes.push(b'\n');
        let c = &mut connections[(n % 4) as usize];
        c.send(&bytes);
        match c.line() {
            ServerMessage::Error { id: got, error } => {
                assert_eq!(
                    error.kind,
                    kind,
                    "request {n} {:?}: {}",
                    String::from_utf8_lossy(&bytes[..bytes.len().min(200)]),
                    error.message
                );
                if id.is_some() {
                    assert_eq!(got, id, "request {n}: the id is echoed");
                }
            }
            other => panic!("request {n}: expected an error, got {other:?}"),
        }
        *kinds.entry(format!("{kind:?}")).or_insert(0) += 1;
    }
    assert_eq!(kinds.len(), 4, "every kind of error was tried: {kinds:?}");
    // Exactly one answer per request: the next line on each connection answers the status.
    for (i, c) in connections.iter_mut().enumerate() {
        c.status_works(10_000 + i as u64);
    }
    // Nothing reached the service but the status requests.
    assert_eq!(s.fake.handled.load(Ordering::SeqCst), 4);
    let mut fresh = Raw::connect(&s.path);
    fresh.status_works(20_000);
    let mut client = Client::connect(&s.path).unwrap();
    assert!(matches!(
        client.request(Request::Status).unwrap(),
        Response::Status(_)
    ));
}

#[test]
fn oversized_line_without_newline_yet_is_answered_at_once_and_skipped() {
    let s = server();
    let mut c = Raw::connect(&s.path);
    c.send(&vec![b'{'; MAX_REQUEST_BYTES + 1]);
    match c.line() {
        ServerMessage::Error { error, .. } => assert_eq!(error.kind, ErrorKind::Oversized),
        other => panic!("{other:?}"),
    }
    // The rest of that line, however long, is skipped without another answer.
    c.send(&vec![b'x'; 3 * MAX_REQUEST_BYTES]);
    c.send(b"\n");
    c.status_works(1);
    // A line of exactly the limit is read.
    let mut exact = b"{\"id\":2,\"cmd\":\"status\",\"pad\":\"".to_vec();
    exact.resize(MAX_REQUEST_BYTES - 2, b'a');
    exact.extend_from_slice(b"\"}\n");
    assert_eq!(exact.len(), MAX_REQUEST_BYTES + 1);
    c.send(&exact);
    assert!(matches!(
        c.line(),
        ServerMessage::Response { id: Some(2), .. }
    ));
}

#[test]
fn pipelined_requests_are_answered_in_order() {
    let s = server();
    let mut c = Raw::connect(&s.path);
    let mut batch = Vec::new();
    for id in 0..50u64 {
        let line = match id % 3 {
            0 => format!("{{\"id\":{id},\"cmd\":\"status\"}}\n"),
            1 => format!("{{\"id\":{id},\"cmd\":\"dance\"}}\n"),
            _ => format!("{{\"id\":{id},\"cmd\":\"torque\",\"on\":false}}\n"),
        };
        batch.extend_from_slice(line.as_bytes());
    }
    c.send(&batch);
    for id in 0..50u64 {
        let got = match c.line() {
            ServerMessage::Response { id, .. } | ServerMessage::Error { id, .. } => id,
            other => panic!("{other:?}"),
        };
        assert_eq!(got, Some(id));
    }
}

#[test]
fn socket_file_is_mode_0660_and_removed_on_shutdown() {
    let mut s = server();
    let mode = std::fs::metadata(&s.path).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o660, "mode {mode:o}");
    let mut open = Raw::connect(&s.path);
    open.status_works(1);
    s.handle.take().unwrap().shutdown();
    assert!(!s.path.exists());
    assert!(UnixStream::connect(&s.path).is_err());
    // Open connections are closed.
    let mut rest = String::new();
    assert_eq!(open.reader.read_line(&mut rest).unwrap_or(0), 0);
}

#[tokio::test]
async fn shutdown_inside_an_async_context_does_not_panic() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("dyret.sock");
    let handle = spawn_server(&path, FakeService::new()).unwrap();
    assert_eq!(handle.path(), path);
    handle.shutdown();
    assert!(!path.exists());
}

#[test]
fn stale_socket_is_replaced_and_a_live_one_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("dyret.sock");
    // A socket file nobody listens on (a daemon killed with -9).
    drop(std::os::unix::net::UnixListener::bind(&path).unwrap());
    assert!(path.exists());
    let fake = FakeService::new();
    let first = spawn_server(&path, fake.clone()).unwrap();
    let mut c = Raw::connect(&path);
    c.status_works(1);
    // A second server on the same path is refused; the first keeps serving.
    match spawn_server(&path, fake.clone()) {
        Err(e @ SocketError::InUse(_)) => {
            assert!(
                e.to_string().contains("another process is listening"),
                "{e}"
            );
        }
        other => panic!("expected InUse, got {other:?}"),
    }
    c.status_works(2);
    Raw::connect(&path).status_works(3);
    first.shutdown();
    // Not a socket: refused, left alone.
    std::fs::write(&path, "precious").unwrap();
    assert!(matches!(
        spawn_server(&path, fake.clone()),
        Err(SocketError::NotASocket(_))
    ));
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "precious");
    // No directory.
    assert!(matches!(
        spawn_server(&dir.path().join("missing/dyret.sock"), fake),
        Err(SocketError::NoParent(_))
    ));
}

#[test]
fn events_reach_subscribed_connections_only() {
    let s = server();
    let mut subscribed = Client::connect(&s.path).unwrap();
    assert_eq!(
        subscribed.request(Request::Subscribe).unwrap(),
        Response::Subscribed
    );
    let mut other = Raw::connect(&s.path);
    other.status_works(1);
    let warning = Event::Warning {
        detail: "servo 3 at 52 °C".into(),
    };
    s.fake.events.send(warning.clone()).unwrap();
    assert_eq!(
        subscribed.next_event(Duration::from_secs(5)).unwrap(),
        Some(warning)
    );
    // An event arriving while a request waits for its answer is kept for later.
    s.fake
        .events
        .send(Event::Warning {
            detail: "second".into(),
        })
        .unwrap();
    std::thread::sleep(Duration::from_millis(50));
    assert!(matches!(
        subscribed.request(Request::Status).unwrap(),
        Response::Status(_)
    ));
    assert_eq!(
        subscribed.next_event(Duration::from_secs(5)).unwrap(),
        Some(Event::Warning {
            detail: "second".into()
        })
    );
    assert_eq!(
        subscribed.next_event(Duration::from_millis(100)).unwrap(),
        None
    );
    assert!(other.silent(Duration::from_millis(200)));
    other.status_works(2);
}

#[test]
fn a_subscriber_that_falls_behind_is_told_how_many_events_it_missed() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("dyret.sock");
    // A tiny broadcast channel: the connection's event task cannot keep up with a burst.
    let fake = FakeService::with_capacity(2);
    let _server = spawn_server(&path, fake.clone()).unwrap();
    let mut client = Client::connect(&path).unwrap();
    client.request(Request::Subscribe).unwrap();
    // Bursts far beyond the channel's 2 slots but well inside the connection's write queue: the
    // client reads between bursts, as a live subscriber does, so it is never dropped as a
    // client that does not read (which an unread 10,000-event burst would be).
    let (total, burst) = (10_000u64, 500u64);
    let (mut received, mut missed, mut lags) = (0, 0, 0);
    let mut sent = 0u64;
    while sent < total {
        for i in sent..sent + burst {
            fake.events
                .send(Event::Warning {
                    detail: i.to_string(),
                })
                .unwrap();
        }
        sent += burst;
        while received + missed < sent {
            match client.next_event(Duration::from_secs(5)).unwrap() {
                Some(Event::Lagged { missed: n }) => {
                    missed += n;
                    lags += 1;
                }
                Some(Event::Warning { .. }) => received += 1,
                other => panic!("{other:?} after {received} + {missed}"),
            }
        }
    }
    assert_eq!(received + missed, total);
    assert!(
        lags > 0 && received > 0,
        "{received} received, {missed} missed"
    );
}

#[test]
fn a_client_that_never_reads_blocks_nobody_and_is_dropped() {
    let s = server();
    // Subscribes, then never reads.
    let mut sleeper = Raw::connect(&s.path);
    sleeper.send(b"{\"id\":1,\"cmd\":\"subscribe\"}\n");
    std::thread::sleep(Duration::from_millis(100));
    let mut reader = Client::connect(&s.path).unwrap();
    reader.request(Request::Subscribe).unwrap();
    let mut talker = Raw::connect(&s.path);
    let started = Instant::now();
    let detail = "x".repeat(200);
    let mut received = 0u64;
    for i in 0..20_000u64 {
        // Sending never waits for a subscriber.
        let _ = s.fake.events.send(Event::Warning {
            detail: detail.clone(),
        });
        if i % 1000 == 0 {
            talker.status_works(i);
        }
        if i % 50 == 0 {
            // The reading subscriber keeps up (it would be cut off too if it let its queue fill).
            while let Some(_e) = reader.next_event(Duration::from_millis(1)).unwrap() {
                received += 1;
            }
        }
    }
    assert!(
        started.elapsed() < Duration::from_secs(20),
        "{:?}",
        started.elapsed()
    );
    while let Some(_e) = reader.next_event(Duration::from_millis(500)).unwrap() {
        received += 1;
    }
    // The reading subscriber got them (or was told how many it missed).
    assert!(received > 1000, "{received}");
    // The sleeper was cut off: after what the kernel buffered, the connection ends.
    sleeper
        .reader
        .get_ref()
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    let mut sink = Vec::new();
    let end = sleeper.reader.read_to_end(&mut sink);
    assert!(end.is_ok(), "{end:?}");
    // (All of them would be 20,000 lines of more than 200 bytes.)
    assert!(sink.len() < 10_000 * 200, "{}", sink.len());
    talker.status_works(99);
}

#[test]
fn a_client_that_sends_but_never_reads_is_dropped() {
    let s = server();
    let mut greedy = Raw::connect(&s.path);
    greedy
        .writer
        .set_write_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    let line = b"{\"id\":1,\"cmd\":\"status\"}\n".repeat(100);
    let mut closed = false;
    for _ in 0..2000 {
        if greedy.writer.write_all(&line).is_err() {
            closed = true;
            break;
        }
    }
    assert!(
        closed,
        "the server kept reading from a client that never reads"
    );
    Raw::connect(&s.path).status_works(5);
}

#[test]
fn connections_beyond_the_limit_get_an_error_line() {
    let s = server();
    let mut held: Vec<Raw> = (0..MAX_CONNECTIONS)
        .map(|_| Raw::connect(&s.path))
        .collect();
    // Every one of them is being served.
    for (i, c) in held.iter_mut().enumerate() {
        c.status_works(i as u64);
    }
    let mut extra = Raw::connect(&s.path);
    match extra.line() {
        ServerMessage::Error { error, .. } => {
            assert_eq!(error.kind, ErrorKind::NotAllowed);
            assert!(error.message.contains("too many connections"));
        }
        other => panic!("{other:?}"),
    }
    let mut rest = String::new();
    assert_eq!(extra.reader.read_line(&mut rest).unwrap(), 0, "closed");
    // A slot frees up when a client leaves.
    drop(held.pop());
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        let mut c = Raw::connect(&s.path);
        c.send(b"{\"id\":7,\"cmd\":\"status\"}\n");
        if let ServerMessage::Response { id: Some(7), .. } = c.line() {
            break;
        }
        assert!(Instant::now() < deadline, "no slot freed");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_panicking_handler_fails_one_request_only() {
    let s = server();
    let mut c = Raw::connect(&s.path);
    c.send(b"{\"id\":1,\"cmd\":\"walk\",\"complexity\":13.0,\"duration_s\":1}\n");
    match c.line() {
        ServerMessage::Error { error, .. } => assert_eq!(error.kind, ErrorKind::Failed),
        other => panic!("{other:?}"),
    }
    c.status_works(2);
    Raw::connect(&s.path).status_works(3);
}

#[test]
fn slow_requests_do_not_hold_up_other_connections() {
    let s = server();
    let mut slow = Raw::connect(&s.path);
    slow.send(b"{\"cmd\":\"walk\",\"complexity\":7.0,\"duration_s\":1}\n");
    let started = Instant::now();
    Raw::connect(&s.path).status_works(1);
    assert!(started.elapsed() < Duration::from_millis(1500));
    assert!(matches!(slow.line(), ServerMessage::Error { .. }));
}

#[test]
fn client_errors_name_the_socket() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("nobody.sock");
    let e = Client::connect(&path).unwrap_err();
    let text = e.to_string();
    assert!(text.contains("nobody.sock"), "{text}");
    assert!(text.contains("no daemon runs with this socket"), "{text}");
    let s = server();
    let mut c = Client::connect(&s.path).unwrap();
    match c.request(Request::Walk {
        complexity: 0.0,
        genotype: None,
        duration_s: 0.0,
    }) {
        Err(ClientError::Api(e)) => assert_eq!(e.kind, ErrorKind::InvalidArgument),
        other => panic!("{other:?}"),
    }
    // `experiment` (its `id` is the experiment's) goes through.
    match c.request(Request::Experiment { id: "abc".into() }) {
        Err(ClientError::Api(e)) => assert_eq!(e.message, "no experiment abc"),
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        c.request(Request::Status),
        Ok(Response::Status(_))
    ));
    // The wire format the client writes is the protocol's.
    let text = serde_json::to_string(&ClientMessage {
        id: Some(1),
        request: Request::Estop,
    })
    .unwrap();
    assert_eq!(text, r#"{"id":1,"cmd":"estop"}"#);
}

fn dyret(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_dyret"))
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

#[test]
fn cli_status_and_estop_talk_to_the_socket() {
    let s = server();
    let sock = s.path.to_str().unwrap();
    let out = dyret(&["status", "--socket", sock, "--json"]);
    assert!(out.status.success(), "{out:?}");
    let got: StatusReport = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(got, report());
    let out = dyret(&["status", "--socket", sock]);
    assert!(out.status.success(), "{out:?}");
    let text = String::from_utf8(out.stdout).unwrap();
    for needle in [
        "resting",
        "at rest",
        "100 Hz",
        "FL coxa",
        "41.0",
        "12.1",
        "servo 1 warm",
    ] {
        assert!(text.contains(needle), "{needle:?} missing in\n{text}");
    }
    let out = dyret(&["estop", "--socket", sock]);
    assert!(out.status.success(), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("e-stop: torque off"));
    assert_eq!(s.fake.estops.load(Ordering::SeqCst), 1);
    let out = dyret(&["torque", "off", "--socket", sock]);
    assert!(out.status.success(), "{out:?}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("torque off"));
    // The daemon's error: non-zero, with its message.
    let out = dyret(&[
        "walk",
        "--complexity",
        "0",
        "--seconds",
        "0",
        "--socket",
        sock,
    ]);
    // Refused before it reaches the daemon, in the option's own words.
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--seconds") && err.contains("more than 0 and at most 600 s, got 0"),
        "{err}"
    );
    let out = dyret(&["rest", "--socket", sock]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("not in the fake"));
    // No daemon.
    let missing = s.path.with_file_name("missing.sock");
    let out = dyret(&["status", "--socket", missing.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("missing.sock") && err.contains("no daemon runs with this socket"),
        "{err}"
    );
    // Not under /run/dyret: no systemctl hint, but how to start one by hand.
    assert!(!err.contains("systemctl"), "{err}");
    assert!(
        err.contains("dyret daemon --sim --socket` and this path"),
        "{err}"
    );
}

#[test]
fn cli_events_prints_json_lines() {
    let s = server();
    let child = Command::new(env!("CARGO_BIN_EXE_dyret"))
        .args([
            "events",
            "--count",
            "2",
            "--socket",
            s.path.to_str().unwrap(),
        ])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until it has subscribed.
    let deadline = Instant::now() + Duration::from_secs(10);
    while s.fake.events.receiver_count() == 0 {
        assert!(Instant::now() < deadline);
        std::thread::sleep(Duration::from_millis(10));
    }
    let events = [
        Event::Warning {
            detail: "one".into(),
        },
        Event::Lagged { missed: 3 },
    ];
    for e in &events {
        s.fake.events.send(e.clone()).unwrap();
    }
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    let stdout = String::from_utf8(out.stdout).unwrap();
    let mut lines = stdout.lines();
    // First the state the daemon is in now, then the events as they come.
    let current: serde_json::Value = serde_json::from_str(lines.next().unwrap()).unwrap();
    assert_eq!(current["event"], "current", "{current}");
    assert!(current["state"].is_string(), "{current}");
    let got: Vec<Event> = lines.map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(got, events);
}

#[test]
fn cli_evolve_walks_the_operator_through_the_prompts() {
    let s = server();
    let mut child = Command::new(env!("CARGO_BIN_EXE_dyret"))
        .args([
            "evolve",
            "--socket",
            s.path.to_str().unwrap(),
            "--complexity",
            "0",
            "--evaluations",
            "2",
            "--population",
            "2",
            "--id",
            "robot-test",
        ])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Retry the first reset, then confirm two resets.
    child.stdin.take().unwrap().write_all(b"r\n\n\n").unwrap();
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "stdout:\n{stdout}\nstderr:\n{stderr}");
    assert_eq!(
        *s.fake.operator_answers.lock().unwrap(),
        vec![
            (OperatorAction::Retry, None),
            (OperatorAction::Continue, None),
            (OperatorAction::Continue, None)
        ]
    );
    assert!(
        stderr.contains("Reset the robot to the start pose, then press Enter (r = retry"),
        "{stderr}"
    );
    assert!(
        stdout.contains("experiment robot-test: 2 evaluations"),
        "{stdout}"
    );
    assert!(stdout.contains("final hypervolume: 0.5000"), "{stdout}");
    assert!(stdout.contains("Pareto front (1 member)"), "{stdout}");
}

/// A daemon that runs real experiments (the supervisor on the fake ZDT robot) with a
/// [`SocketOperator`] answered over the socket.
struct SupervisedService {
    events: broadcast::Sender<Event>,
    state_dir: PathBuf,
    operator: Mutex<Option<SocketOperator>>,
}

impl Service for SupervisedService {
    fn handle(&self, request: Request) -> Result<Response, ApiError> {
        match request {
            Request::Status => {
                let mut r = report();
                r.prompt = self
                    .operator
                    .lock()
                    .unwrap()
                    .as_ref()
                    .and_then(|o| o.pending());
                Ok(Response::Status(Box::new(r)))
            }
            Request::ExperimentStart { config } => {
                let mut supervisor = Supervisor::open_or_create(&self.state_dir, *config)
                    .map_err(|e| ApiError::new(ErrorKind::Failed, e.to_string()))?;
                supervisor.set_durability(Durability::ProcessCrash);
                let view = supervisor.view();
                let operator = SocketOperator::new(self.events.clone());
                *self.operator.lock().unwrap() = Some(operator.clone());
                let events = self.events.clone();
                std::thread::spawn(move || {
                    let mut operator = operator;
                    let mut robot = ZdtEvaluator::default();
                    let reason = match supervisor.run(&mut robot, &mut operator) {
                        Ok(RunEnd::Finished(_)) => "finished".to_string(),
                        Ok(RunEnd::Aborted) => "aborted".to_string(),
                        Err(e) => e.to_string(),
                    };
                    let _ = events.send(Event::ExperimentEnded {
                        view: Box::new(supervisor.view()),
                        reason,
                    });
                });
                Ok(Response::Experiment(Box::new(view)))
            }
            Request::Operator {
                action,
                distance_m,
                prompt,
                origin,
            } => {
                let operator = self.operator.lock().unwrap().clone();
                match operator {
                    Some(o) => {
                        o.answer(action, distance_m, prompt, origin)
                            .map(|()| Response::Ok {
                                message: "answered".into(),
                                tick: None,
                            })
                    }
                    None => Err(ApiError::new(ErrorKind::NotFound, "no experiment")),
                }
            }
            _ => Err(ApiError::new(ErrorKind::NotAllowed, "not here")),
        }
    }

    fn subscribe(&self) -> broadcast::Receiver<Event> {
        self.events.subscribe()
    }
}

fn supervised_server() -> (tempfile::TempDir, PathBuf, ServerHandle) {
    let dir = tempfile::tempdir().unwrap();
    let state_dir = dir.path().join("experiments");
    std::fs::create_dir(&state_dir).unwrap();
    let service = Arc::new(SupervisedService {
        events: broadcast::channel(1024).0,
        state_dir,
        operator: Mutex::new(None),
    });
    let path = dir.path().join("dyret.sock");
    let handle = spawn_server(&path, service).unwrap();
    (dir, path, handle)
}

#[test]
fn a_scripted_operator_answers_a_real_experiment_over_the_socket() {
    let (_dir, path, _server) = supervised_server();
    let mut client = Client::connect(&path).unwrap();
    client.request(Request::Subscribe).unwrap();
    let mut config = ExperimentConfig::new("flow", 0.0, 8, 3);
    config.population = Some(4);
    let Response::Experiment(view) = client
        .request(Request::ExperimentStart {
            config: Box::new(config),
        })
        .unwrap()
    else {
        panic!()
    };
    assert_eq!(view.budget, 8);
    // Reset prompts: retry, discard, continue…; after each evaluation: first retry, then keep.
    let mut resets = 0;
    let mut afters = 0;
    let ended = loop {
        let event = client
            .next_event(Duration::from_secs(20))
            .unwrap()
            .expect("an event");
        match event {
            Event::Prompt(p) => {
                assert_eq!(p.experiment, "flow");
                let action = match p.kind {
                    PromptKind::Reset => {
                        resets += 1;
                        match resets {
                            1 => OperatorAction::Retry,
                            2 => OperatorAction::Discard,
                            _ => OperatorAction::Continue,
                        }
                    }
                    PromptKind::AfterEvaluation => {
                        afters += 1;
                        if afters == 1 {
                            OperatorAction::Retry
                        } else {
                            OperatorAction::Continue
                        }
                    }
                    other => panic!("unexpected prompt {other:?}"),
                };
                // The status shows the prompt while it waits.
                let Response::Status(r) = client.request(Request::Status).unwrap() else {
                    panic!()
                };
                assert_eq!(r.prompt.as_ref(), Some(&p));
                // An action the prompt does not offer is refused, and it still waits.
                assert!(matches!(
                    client.request(Request::Operator {
                        action: OperatorAction::Resume,
                        distance_m: None,
                        prompt: Some(p.seq),
                        origin: None,
                    }),
                    Err(ClientError::Api(ApiError {
                        kind: ErrorKind::InvalidArgument,
                        ..
                    }))
                ));
                client
                    .request(Request::Operator {
                        action,
                        distance_m: None,
                        prompt: Some(p.seq),
                        origin: None,
                    })
                    .unwrap();
                // The same answer again (a double press): refused, nothing else answered.
                assert!(matches!(
                    client.request(Request::Operator {
                        action,
                        distance_m: None,
                        prompt: Some(p.seq),
                        origin: None,
                    }),
                    Err(ClientError::Api(ApiError {
                        kind: ErrorKind::NotFound,
                        ..
                    }))
                ));
            }
            Event::ExperimentEnded { view, reason } => break (view, reason),
            // Every answer is announced to the other clients.
            Event::PromptAnswered { .. } => {}
            other => panic!("unexpected event {other:?}"),
        }
    };
    let (view, reason) = ended;
    assert_eq!(reason, "finished");
    assert_eq!(view.evaluations, 8);
    assert_eq!(view.discarded, 1);
    // 8 kept + 1 retried after evaluation = 9 evaluations; 2 extra resets (retry, discard).
    assert_eq!(view.attempts, 9);
    assert_eq!(afters, 9);
    assert_eq!(resets, 11);
    // No prompt is pending any more.
    assert!(matches!(
        client.request(Request::Operator {
            action: OperatorAction::Continue,
            distance_m: None,
            prompt: None,
            origin: None,
        }),
        Err(ClientError::Api(ApiError {
            kind: ErrorKind::NotFound,
            ..
        }))
    ));
    // A second experiment, aborted at its first prompt, ends resumable.
    let mut config = ExperimentConfig::new("flow-abort", 0.0, 8, 3);
    config.population = Some(4);
    client
        .request(Request::ExperimentStart {
            config: Box::new(config),
        })
        .unwrap();
    loop {
        match client.next_event(Duration::from_secs(20)).unwrap() {
            Some(Event::Prompt(p)) => {
                client
                    .request(Request::Operator {
                        action: OperatorAction::Abort,
                        distance_m: None,
                        prompt: Some(p.seq),
                        origin: None,
                    })
                    .unwrap();
            }
            Some(Event::ExperimentEnded { view, reason }) => {
                assert_eq!(reason, "aborted");
                assert_eq!(view.status, Status::Aborted);
                break;
            }
            Some(Event::PromptAnswered { .. }) => {}
            other => panic!("{other:?}"),
        }
    }
}

#[test]
fn cli_evolve_runs_a_real_experiment_and_prints_its_summary() {
    let (_dir, path, _server) = supervised_server();
    let mut child = Command::new(env!("CARGO_BIN_EXE_dyret"))
        .args([
            "evolve",
            "--socket",
            path.to_str().unwrap(),
            "--complexity",
            "0",
            "--evaluations",
            "8",
            "--population",
            "4",
            "--seed",
            "3",
        ])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Enter at every prompt: 8 resets and 8 results.
    child
        .stdin
        .take()
        .unwrap()
        .write_all("\n".repeat(16).as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "stdout:\n{stdout}\nstderr:\n{stderr}");
    // Read from the experiment's summary.json, printed as `--sim` prints it.
    assert!(
        // The fake daemon reports the simulated backend.
        stdout.contains("experiment sim-daemon-c0-e8-s3-p4: 8 evaluations, 2 generations"),
        "{stdout}"
    );
    assert!(stdout.contains("final hypervolume: "), "{stdout}");
    assert!(stdout.contains("Pareto front ("), "{stdout}");
    assert!(stdout.contains("summary.json"), "{stdout}");
}
