//! The console's web server: the page, its JSON API and its WebSocket (axum on tokio).
//!
//! | route | what |
//! |---|---|
//! | `GET /`, `GET /assets/…` | the page and its scripts (no token needed) |
//! | `GET /api/status` | the daemon's latest status, whether it is reachable |
//! | `GET /api/events` | the daemon's recent events |
//! | `GET /api/experiments` | the experiments in the daemon's state directory |
//! | `GET /api/experiments/{id}/history` | its journal's evaluations, faults and decisions |
//! | `GET /api/experiments/{id}/progress` | hypervolume after every kept evaluation |
//! | `GET /api/experiments/{id}/replay/{attempt}` | one evaluation's frames for the 3-D replay |
//! | `POST /api/estop` | emergency stop |
//! | `POST /api/command` | `rest`, `stop`, `torque_on`, `torque_off`, `reboot_servos` |
//! | `POST /api/operator` | answer the numbered prompt |
//! | `POST /api/experiment` | start (or resume) an experiment |
//! | `GET /ws` | live status and events; see [`super::ws`] |
//!
//! Every request is checked by [`Access`] first. Bodies are JSON objects with no unknown
//! fields, at most [`MAX_BODY_BYTES`]; anything else is answered 4xx here and never reaches the
//! daemon. Errors are `{"error": kind, "message": …}`.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use axum::extract::rejection::JsonRejection;
use axum::extract::{ConnectInfo, DefaultBodyLimit, Path, Request as HttpRequest, State};
use axum::http::{header, HeaderMap, Method, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response as HttpResponse};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::{Deserialize, Serialize};
use serde_json::json;

use super::access::Access;
use super::link::DaemonLink;
use super::replay::{evaluations, load_replay, ReplayError, RobotGeometry};
use crate::daemon::api::{ErrorKind, Request, Response, StatusReport};
use crate::daemon::client::ClientError;
use crate::position::PositionSourceKind;
use crate::supervisor::{ExperimentConfig, OperatorAction, PositionSource};

/// Largest request body, bytes.
pub const MAX_BODY_BYTES: usize = 16 * 1024;

/// Longest client label a page may give (`X-Dyret-Client`), characters.
const MAX_CLIENT_LABEL: usize = 40;

/// What the handlers share.
#[derive(Clone)]
pub struct AppState {
    /// The daemon.
    pub link: Arc<DaemonLink>,
    /// Who may do what.
    pub access: Arc<Access>,
    /// The robot to draw.
    pub geometry: Arc<RobotGeometry>,
    /// Where experiments are read from when the daemon cannot say (offline replay).
    pub state_dir: Option<PathBuf>,
    /// Numbers the WebSocket clients.
    pub next_client: Arc<AtomicU64>,
}

/// The router with every route and the access check.
pub fn router(state: AppState) -> Router {
    Router::new()
        .route("/", get(page))
        .route("/assets/{name}", get(asset))
        .route("/api/status", get(status))
        .route("/api/events", get(events))
        .route("/api/experiments", get(experiments))
        .route("/api/experiments/{id}/history", get(history))
        .route("/api/experiments/{id}/progress", get(progress))
        .route("/api/experiments/{id}/replay/{attempt}", get(replay))
        .route("/api/estop", post(estop))
        .route("/api/command", post(command))
        .route("/api/operator", post(operator))
        .route("/api/experiment", post(start_experiment))
        .route("/ws", get(super::ws::upgrade))
        .fallback(not_found)
        .layer(DefaultBodyLimit::max(MAX_BODY_BYTES))
        .layer(middleware::from_fn_with_state(state.clone(), check_access))
        .with_state(state)
}

/// An error answer: `{"error": kind, "message": …}` with `status`.
pub fn error(status: StatusCode, kind: &str, message: impl Into<String>) -> HttpResponse {
    (
        status,
        Json(json!({ "error": kind, "message": message.into() })),
    )
        .into_response()
}

async fn check_access(
    State(state): State<AppState>,
    request: HttpRequest,
    next: Next,
) -> HttpResponse {
    let path = request.uri().path();
    let query = request.uri().query();
    let headers = request.headers();
    let checked = if path.starts_with("/api/") || path == "/ws" {
        if request.method() == Method::GET && path != "/ws" {
            state.access.check_read(headers, query)
        } else {
            state.access.check_mutating(headers, query)
        }
    } else {
        state.access.check_page(headers)
    };
    match checked {
        Ok(()) => next.run(request).await,
        Err(refusal) => error(refusal.status(), "refused", refusal.to_string()),
    }
}

async fn not_found() -> HttpResponse {
    error(StatusCode::NOT_FOUND, "not_found", "no such page")
}

async fn page() -> HttpResponse {
    (
        [
            (header::CONTENT_TYPE, "text/html; charset=utf-8"),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        super::assets::INDEX_HTML,
    )
        .into_response()
}

async fn asset(Path(name): Path<String>) -> HttpResponse {
    match super::assets::asset(&name) {
        Some((mime, body)) => ([(header::CONTENT_TYPE, mime)], body).into_response(),
        None => not_found().await,
    }
}

/// What `GET /api/status` answers.
#[derive(Debug, Serialize)]
struct ConsoleStatus {
    /// The daemon answered its last status poll.
    connected: bool,
    /// Its socket.
    socket: PathBuf,
    /// The latest report, if any.
    status: Option<StatusReport>,
}

async fn status(State(state): State<AppState>) -> HttpResponse {
    Json(ConsoleStatus {
        connected: state.link.connected(),
        socket: state.link.socket().to_path_buf(),
        status: state.link.latest(),
    })
    .into_response()
}

async fn events(State(state): State<AppState>) -> HttpResponse {
    Json(state.link.recent_events()).into_response()
}

/// Runs one daemon request off the async threads and turns its answer into HTTP.
async fn forward(state: &AppState, request: Request) -> Result<Response, HttpResponse> {
    let link = Arc::clone(&state.link);
    match tokio::task::spawn_blocking(move || link.request(request)).await {
        Ok(Ok(response)) => Ok(response),
        Ok(Err(ClientError::Api(e))) => {
            let status = match e.kind {
                ErrorKind::NotFound => StatusCode::NOT_FOUND,
                ErrorKind::NotAllowed => StatusCode::CONFLICT,
                ErrorKind::Failed => StatusCode::INTERNAL_SERVER_ERROR,
                _ => StatusCode::BAD_REQUEST,
            };
            let kind = crate::daemon::socket::error_kind_name(e.kind);
            Err(error(status, kind, e.message))
        }
        Ok(Err(e)) => Err(error(
            StatusCode::BAD_GATEWAY,
            "daemon_unreachable",
            format!("the daemon could not be asked: {e}"),
        )),
        Err(e) => Err(error(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal",
            format!("request task failed: {e}"),
        )),
    }
}

fn answered(response: Response) -> HttpResponse {
    match response {
        Response::Ok { message, tick } => {
            Json(json!({ "ok": true, "message": message, "tick": tick })).into_response()
        }
        other => Json(other).into_response(),
    }
}

async fn experiments(State(state): State<AppState>) -> HttpResponse {
    match forward(&state, Request::Experiments).await {
        Ok(r) => Json(r).into_response(),
        Err(e) => e,
    }
}

/// Whether `id` can name an experiment directory (no path separators, no leading dot).
fn valid_id(id: &str) -> bool {
    !id.is_empty()
        && id.len() <= 200
        && !id.starts_with('.')
        && id
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'))
}

/// The experiment's directory: the daemon's word for it, else under `--state-dir`.
async fn experiment_dir(state: &AppState, id: &str) -> Result<PathBuf, HttpResponse> {
    if !valid_id(id) {
        return Err(error(
            StatusCode::BAD_REQUEST,
            "invalid_argument",
            "an experiment id is letters, digits, '.', '_' and '-'",
        ));
    }
    if let Some(dir) = &state.state_dir {
        let path = dir.join(id);
        if path.join(crate::supervisor::journal::CONFIG_FILE).exists() {
            return Ok(path);
        }
    }
    match forward(state, Request::Experiment { id: id.to_string() }).await? {
        Response::Experiment(view) => Ok(view.dir),
        other => Err(error(
            StatusCode::BAD_GATEWAY,
            "failed",
            format!("unexpected answer: {other:?}"),
        )),
    }
}

fn replay_error(e: &ReplayError) -> HttpResponse {
    match e {
        ReplayError::NoSamples(_) => error(StatusCode::NOT_FOUND, "not_found", e.to_string()),
        _ => error(StatusCode::INTERNAL_SERVER_ERROR, "failed", e.to_string()),
    }
}

async fn history(State(state): State<AppState>, Path(id): Path<String>) -> HttpResponse {
    let dir = match experiment_dir(&state, &id).await {
        Ok(d) => d,
        Err(e) => return e,
    };
    match tokio::task::spawn_blocking(move || evaluations(&dir)).await {
        Ok(Ok(lines)) => Json(lines).into_response(),
        Ok(Err(e)) => replay_error(&e),
        Err(e) => error(StatusCode::INTERNAL_SERVER_ERROR, "internal", e.to_string()),
    }
}

async fn progress(State(state): State<AppState>, Path(id): Path<String>) -> HttpResponse {
    let dir = match experiment_dir(&state, &id).await {
        Ok(d) => d,
        Err(e) => return e,
    };
    match tokio::task::spawn_blocking(move || crate::report::data::load_experiment(&dir)).await {
        Ok(Ok(data)) => Json(json!({
            "experiment": id,
            "budget": data.config.evaluations,
            "hypervolume": data.archive_hv,
            "front": data.front,
        }))
        .into_response(),
        Ok(Err(e)) => error(StatusCode::INTERNAL_SERVER_ERROR, "failed", e.to_string()),
        Err(e) => error(StatusCode::INTERNAL_SERVER_ERROR, "internal", e.to_string()),
    }
}

async fn replay(
    State(state): State<AppState>,
    Path((id, attempt)): Path<(String, String)>,
) -> HttpResponse {
    let Ok(attempt) = attempt.parse::<u64>() else {
        return error(
            StatusCode::BAD_REQUEST,
            "invalid_argument",
            "the attempt is a whole number",
        );
    };
    let dir = match experiment_dir(&state, &id).await {
        Ok(d) => d,
        Err(e) => return e,
    };
    let geometry = Arc::clone(&state.geometry);
    match tokio::task::spawn_blocking(move || load_replay(&geometry, &dir, &id, attempt)).await {
        Ok(Ok(replay)) => Json(replay).into_response(),
        Ok(Err(e)) => replay_error(&e),
        Err(e) => error(StatusCode::INTERNAL_SERVER_ERROR, "internal", e.to_string()),
    }
}

/// Reads a JSON body: a JSON object (not an array, which serde would also take for a struct)
/// with exactly the fields of `T`; a bad one is answered with its 4xx.
fn body<T: serde::de::DeserializeOwned>(
    parsed: Result<Json<serde_json::Value>, JsonRejection>,
) -> Result<T, HttpResponse> {
    let value = parsed
        .map(|Json(v)| v)
        .map_err(|rejection| error(rejection.status(), "malformed", rejection.body_text()))?;
    if !value.is_object() {
        return Err(error(
            StatusCode::UNPROCESSABLE_ENTITY,
            "malformed",
            "the body must be a JSON object",
        ));
    }
    serde_json::from_value(value)
        .map_err(|e| error(StatusCode::UNPROCESSABLE_ENTITY, "malformed", e.to_string()))
}

/// `POST /api/estop`'s optional body.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct EstopBody {
    /// When the button was pressed, ms since the Unix epoch (the page's clock), for the log.
    #[serde(default)]
    clicked_at_unix_ms: Option<f64>,
}

async fn estop(State(state): State<AppState>, raw: axum::body::Bytes) -> HttpResponse {
    // No body (curl), or the page's JSON object; anything else is malformed and refused like
    // every other bad request (the page always sends a valid one).
    let parsed: EstopBody = if raw.is_empty() {
        EstopBody::default()
    } else {
        match serde_json::from_slice::<serde_json::Value>(&raw) {
            Ok(v) if v.is_object() => match serde_json::from_value(v) {
                Ok(b) => b,
                Err(e) => {
                    return error(StatusCode::UNPROCESSABLE_ENTITY, "malformed", e.to_string())
                }
            },
            Ok(_) => {
                return error(
                    StatusCode::UNPROCESSABLE_ENTITY,
                    "malformed",
                    "the body must be a JSON object",
                )
            }
            Err(e) => return error(StatusCode::BAD_REQUEST, "malformed", e.to_string()),
        }
    };
    match forward(&state, Request::Estop).await {
        Ok(Response::Ok { message, tick }) => {
            let received = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs_f64() * 1000.0)
                .unwrap_or_default();
            let latency = parsed.clicked_at_unix_ms.map(|c| received - c);
            tracing::warn!(
                "console: e-stop, torque off at tick {tick:?}{}",
                latency
                    .map(|l| format!(", {l:.1} ms after the click"))
                    .unwrap_or_default()
            );
            Json(json!({ "ok": true, "message": message, "tick": tick, "click_to_answer_ms": latency })).into_response()
        }
        Ok(other) => answered(other),
        Err(e) => e,
    }
}

/// `POST /api/command`'s body.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CommandBody {
    /// `rest`, `stop`, `torque_on`, `torque_off` or `reboot_servos`.
    cmd: ConsoleCommand,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "snake_case")]
enum ConsoleCommand {
    Rest,
    Stop,
    TorqueOn,
    TorqueOff,
    RebootServos,
}

async fn command(
    State(state): State<AppState>,
    parsed: Result<Json<serde_json::Value>, JsonRejection>,
) -> HttpResponse {
    let cmd = match body::<CommandBody>(parsed) {
        Ok(b) => b.cmd,
        Err(e) => return e,
    };
    let request = match cmd {
        ConsoleCommand::Rest => Request::Rest,
        ConsoleCommand::Stop => Request::Stop,
        ConsoleCommand::TorqueOn => Request::Torque { on: true },
        ConsoleCommand::TorqueOff => Request::Torque { on: false },
        ConsoleCommand::RebootServos => Request::RebootServos,
    };
    match forward(&state, request).await {
        Ok(r) => answered(r),
        Err(e) => e,
    }
}

/// `POST /api/operator`'s body.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct OperatorBody {
    /// The answer.
    action: OperatorAction,
    /// The prompt's number: required, so a double click never answers the next prompt.
    prompt: u64,
    /// The distance walked, m, where the prompt asks for it.
    #[serde(default)]
    distance_m: Option<f64>,
}

/// This request's client as the journal names it: `console <label> from <address>`.
fn origin_of(headers: &HeaderMap, peer: SocketAddr) -> String {
    let label: String = headers
        .get("x-dyret-client")
        .and_then(|h| h.to_str().ok())
        .unwrap_or("browser")
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || matches!(c, ' ' | '-' | '_' | '.' | '/'))
        .take(MAX_CLIENT_LABEL)
        .collect();
    format!("console {} from {}", label.trim(), peer.ip())
}

async fn operator(
    State(state): State<AppState>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    headers: HeaderMap,
    parsed: Result<Json<serde_json::Value>, JsonRejection>,
) -> HttpResponse {
    let b = match body::<OperatorBody>(parsed) {
        Ok(b) => b,
        Err(e) => return e,
    };
    if b.distance_m.is_some_and(|d| !d.is_finite()) {
        return error(
            StatusCode::BAD_REQUEST,
            "invalid_argument",
            "distance_m is not a finite number",
        );
    }
    let request = Request::Operator {
        action: b.action,
        distance_m: b.distance_m,
        prompt: Some(b.prompt),
        origin: Some(origin_of(&headers, peer)),
    };
    match forward(&state, request).await {
        Ok(r) => answered(r),
        // The prompt was answered elsewhere: say so plainly.
        Err(e) if e.status() == StatusCode::NOT_FOUND => error(
            StatusCode::CONFLICT,
            "not_pending",
            format!(
                "prompt {} is no longer pending (answered elsewhere or withdrawn)",
                b.prompt
            ),
        ),
        Err(e) => e,
    }
}

/// `POST /api/experiment`'s body.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ExperimentBody {
    /// Gait complexity, 0–1.
    complexity: f64,
    /// The budget.
    evaluations: u64,
    /// The seed.
    #[serde(default = "default_seed")]
    seed: u64,
    /// The id (default: from the backend, complexity, budget and seed).
    #[serde(default)]
    id: Option<String>,
}

fn default_seed() -> u64 {
    1
}

async fn start_experiment(
    State(state): State<AppState>,
    parsed: Result<Json<serde_json::Value>, JsonRejection>,
) -> HttpResponse {
    let b = match body::<ExperimentBody>(parsed) {
        Ok(b) => b,
        Err(e) => return e,
    };
    let status = state.link.latest();
    let sim = status.as_ref().is_some_and(|s| s.backend == "sim");
    let prefix = if sim { "sim-daemon" } else { "robot" };
    let id = b
        .id
        .unwrap_or_else(|| format!("{prefix}-c{}-e{}-s{}", b.complexity, b.evaluations, b.seed));
    if !valid_id(&id) {
        return error(
            StatusCode::BAD_REQUEST,
            "invalid_argument",
            "an experiment id is letters, digits, '.', '_' and '-'",
        );
    }
    let mut config = ExperimentConfig::new(id, b.complexity, b.evaluations, b.seed);
    config.description = "started from the console".into();
    // As `dyret evolve --socket` chooses: ground truth on the simulated robot, motion capture
    // where the daemon has it, else the operator's tape measure.
    let mocap = status
        .as_ref()
        .and_then(|s| s.position.as_ref())
        .is_some_and(|p| p.source == PositionSourceKind::MotionCapture);
    config.position_source = if sim {
        PositionSource::SimGroundTruth
    } else if mocap {
        PositionSource::MotionCapture
    } else {
        PositionSource::Operator
    };
    match forward(
        &state,
        Request::ExperimentStart {
            config: Box::new(config),
        },
    )
    .await
    {
        Ok(r) => answered(r),
        Err(e) => e,
    }
}

/// A number for the next WebSocket client.
pub fn next_client(state: &AppState) -> u64 {
    state.next_client.fetch_add(1, Ordering::SeqCst) + 1
}
