//! The control socket's protocol: one JSON object per line in each direction.
//!
//! A client sends [`ClientMessage`]s (`{"id": 7, "cmd": "status"}`); the daemon answers each with
//! exactly one [`ServerMessage::Response`] or [`ServerMessage::Error`] carrying the same `id`,
//! and, once a connection has sent `subscribe`, also pushes [`ServerMessage::Event`]s on it.
//!
//! ```text
//! → {"id":1,"cmd":"status"}
//! ← {"type":"response","id":1,"result":{"kind":"status", …}}
//! → {"id":2,"cmd":"walk","complexity":0.0,"duration_s":30.0}
//! ← {"type":"response","id":2,"result":{"kind":"ok","message":"walking for 30 s"}}
//! → {"id":3,"cmd":"dance"}
//! ← {"type":"error","id":3,"error":{"kind":"unknown_command","message":"…"}}
//! ```
//!
//! The daemon side implements [`Service`]; the socket server (`daemon::socket`) only moves lines
//! between connections and the service, so the service can be tested without a socket and the
//! server with a fake service.

use serde::{Deserialize, Serialize};

use crate::supervisor::{ExperimentConfig, ExperimentView, OperatorAction};

/// Longest request line the server reads, bytes (newline excluded). Longer ones are answered
/// with [`ErrorKind::Oversized`] and skipped up to the next newline.
pub const MAX_REQUEST_BYTES: usize = 64 * 1024;

/// Longest `origin` of an operator answer, characters.
pub const MAX_ORIGIN_CHARS: usize = 120;

/// One line from a client.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClientMessage {
    /// Echoed in the answer, so a client can match answers to requests (optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<u64>,
    /// What is asked.
    #[serde(flatten)]
    pub request: Request,
}

/// What a client can ask. The JSON tag is `cmd`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "cmd", rename_all = "snake_case")]
pub enum Request {
    /// The daemon's state, loop timing, servos, IMU, actuators ([`Response::Status`]).
    Status,
    /// Torque on (to hold the present goals) or off on every servo.
    Torque {
        /// On or off.
        on: bool,
    },
    /// Move slowly to the rest pose and hold it (torque on).
    Rest,
    /// Emergency stop: torque off on every servo by broadcast, within one control tick. Latched
    /// until `torque` on or `rest`.
    Estop,
    /// Walk a gait for a time, then hold the last pose.
    Walk {
        /// Gait complexity, 0–1.
        complexity: f64,
        /// Genes (16, or 18 with morphology genes); absent: the paper's default gait.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        genotype: Option<Vec<f64>>,
        /// How long, s (more than 0, at most 600).
        duration_s: f64,
    },
    /// Stop walking and hold the present pose.
    Stop,
    /// Push [`Event`]s on this connection from now on.
    Subscribe,
    /// Start (or resume, if its id exists with the same configuration) an experiment.
    ExperimentStart {
        /// The experiment.
        config: Box<ExperimentConfig>,
    },
    /// List the experiments in the state directory.
    Experiments,
    /// One experiment's progress.
    Experiment {
        /// Its id. On the wire `experiment` (`{"cmd":"experiment","experiment":"robot-c0.1-s1"}`):
        /// `id` is the envelope's request id.
        #[serde(rename = "experiment")]
        id: String,
    },
    /// Answer the running experiment's pending prompt ([`Event::Prompt`]).
    Operator {
        /// The answer.
        action: OperatorAction,
        /// At a reset prompt with the operator as position source: the distance walked, m.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        distance_m: Option<f64>,
        /// The [`Prompt::seq`] this answers. With it, an answer that arrives after its prompt
        /// was answered elsewhere or withdrawn is refused (`not_found`) instead of answering the
        /// next prompt — a late "continue" must never start the next walk. Every dyret client
        /// sends it; without it the answer goes to whichever prompt is pending.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        prompt: Option<u64>,
        /// Who answers, for the journal: `terminal`, `console <client>`, … (at most
        /// [`MAX_ORIGIN_CHARS`] characters; absent: not said).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        origin: Option<String>,
    },
    /// Reboot every servo that reports a hardware alert (a Dynamixel servo turns its torque off
    /// on an alert and only a Reboot clears it), then re-apply the start-up settings. Torque
    /// stays off; `rest` afterwards. Refused while walking.
    RebootServos,
}

/// One line from the daemon. The JSON tag is `type`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ServerMessage {
    /// A request succeeded.
    Response {
        /// The request's `id`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        id: Option<u64>,
        /// The answer.
        result: Response,
    },
    /// A request failed; nothing changed.
    Error {
        /// The request's `id`, if it could be read.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        id: Option<u64>,
        /// Why.
        error: ApiError,
    },
    /// Something happened (only on subscribed connections).
    Event {
        /// What.
        event: Event,
    },
}

/// A successful answer. The JSON tag is `kind`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Response {
    /// For `status`.
    Status(Box<StatusReport>),
    /// The command took effect.
    Ok {
        /// What was done, for people.
        message: String,
        /// The control tick at which it took effect, if it is a motion command.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        tick: Option<u64>,
    },
    /// Events follow on this connection.
    Subscribed,
    /// For `experiments`.
    Experiments {
        /// One per experiment directory that could be read.
        experiments: Vec<ExperimentView>,
    },
    /// For `experiment` and `experiment_start`.
    Experiment(Box<ExperimentView>),
}

/// Why a request failed. The JSON tag is `kind`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, thiserror::Error)]
#[error("{kind:?}: {message}")]
pub struct ApiError {
    /// The class of failure.
    pub kind: ErrorKind,
    /// What exactly, for people.
    pub message: String,
}

impl ApiError {
    /// An error of `kind` saying `message`.
    pub fn new(kind: ErrorKind, message: impl Into<String>) -> Self {
        Self {
            kind,
            message: message.into(),
        }
    }
}

/// Classes of request failure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorKind {
    /// Not JSON, not an object, or not valid UTF-8.
    Malformed,
    /// Longer than [`MAX_REQUEST_BYTES`].
    Oversized,
    /// A `cmd` the daemon does not know (or none).
    UnknownCommand,
    /// A known command with missing or out-of-range fields.
    InvalidArgument,
    /// Not possible in the present state (e.g. walking while e-stopped or faulted).
    NotAllowed,
    /// No such experiment, or no prompt pending.
    NotFound,
    /// The daemon failed to do it (bus error, file error); the message says what.
    Failed,
}

/// The robot's state as the daemon drives it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobotState {
    /// Bringing the devices up.
    Starting,
    /// Up, torque off.
    Idle,
    /// Moving slowly to, or holding, the rest pose.
    Resting,
    /// Walking a gait (a `walk` command or an experiment's evaluation).
    Walking,
    /// Holding the present pose (torque on) after a walk, a stop or a fault.
    Holding,
    /// Torque off until every servo is at or below the resume temperature.
    CoolingDown,
    /// Torque off after an e-stop (latched).
    Estopped,
    /// A fault that needs the operator (torque off on a fall).
    Faulted,
    /// Shutting down.
    Stopping,
}

/// Control-loop timing, from the loop's own clock (simulated time on the sim).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LoopTiming {
    /// Configured rate, Hz.
    pub rate_hz: f64,
    /// Ticks run.
    pub ticks: u64,
    /// Mean measured period, ms.
    pub period_mean_ms: f64,
    /// Deviation of tick starts from their due time, µs: median.
    pub jitter_p50_us: f64,
    /// 99th percentile.
    pub jitter_p99_us: f64,
    /// Maximum.
    pub jitter_max_us: f64,
    /// Ticks that started more than half a period late.
    pub overruns: u64,
    /// Work per tick (bus, IMU, gait), µs: mean.
    pub busy_mean_us: f64,
}

/// One servo in a status report.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ServoStatus {
    /// Bus ID.
    pub id: u8,
    /// Joint name (e.g. `FL coxa`).
    pub joint: String,
    /// Present position, rad (calibrated).
    pub position_rad: f64,
    /// Present current, A.
    pub current_a: f64,
    /// Present temperature, °C.
    pub temperature_c: f64,
    /// Present input voltage, V, if read.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub voltage_v: Option<f64>,
    /// Torque enabled.
    pub torque_on: bool,
    /// Hardware error status bits (0: none).
    pub hardware_error: u8,
}

/// The IMU in a status report.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ImuStatus {
    /// Roll, pitch, yaw, rad.
    pub orientation_rad: [f64; 3],
    /// Specific force, m/s².
    pub accel_mps2: [f64; 3],
    /// Samples received since start-up.
    pub samples: u64,
    /// Age of the latest sample, ms.
    pub age_ms: f64,
}

/// The running walk, if any.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WalkStatus {
    /// Gait complexity.
    pub complexity: f64,
    /// Walked so far, s.
    pub elapsed_s: f64,
    /// Planned, s.
    pub duration_s: f64,
    /// For an experiment's evaluation: the experiment and candidate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub evaluation: Option<String>,
}

/// The answer to `status`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StatusReport {
    /// dyret version.
    pub version: String,
    /// `"hardware"` or `"sim"`.
    pub backend: String,
    /// Since start-up, s (loop clock).
    pub uptime_s: f64,
    /// The state.
    pub state: RobotState,
    /// Why it is in that state (e.g. the fault), for people.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// The e-stop is latched.
    pub estopped: bool,
    /// Loop timing.
    pub timing: LoopTiming,
    /// Joint order.
    pub servos: Vec<ServoStatus>,
    /// The IMU.
    pub imu: Option<ImuStatus>,
    /// Actuator lengths (8 channels), mm, if read.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actuator_lengths_mm: Option<Vec<f64>>,
    /// Walking now.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub walk: Option<WalkStatus>,
    /// Active warnings (e.g. a servo above the warning temperature).
    pub warnings: Vec<String>,
    /// The running experiment.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub experiment: Option<ExperimentView>,
    /// The prompt waiting for the operator, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prompt: Option<Prompt>,
    /// Where the trunk is, by the position source (simulator ground truth, motion capture).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<PositionStatus>,
    /// Request lines the control socket has read since start-up, by command (`status`,
    /// `estop`, …) or, for a line that was refused, by error (`malformed`, `oversized`,
    /// `unknown_command`, `invalid_argument`).
    #[serde(default)]
    pub requests: std::collections::BTreeMap<String, u64>,
}

/// The position source's view of the trunk, in the status.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PositionStatus {
    /// Which source.
    pub source: crate::position::PositionSourceKind,
    /// The latest pose (world frame, z up).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pose: Option<crate::supervisor::sample::BodyPose>,
    /// Its heading (the trunk's forward from the world's +x, counter-clockwise), degrees.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading_deg: Option<f64>,
    /// The latest reading's latency (motion capture: Motive's, capture to transmission), ms;
    /// none before the first.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latency_ms: Option<f64>,
    /// How long the body has been untracked, ms; none if it never was tracked.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub untracked_ms: Option<f64>,
    /// Motion capture's health, with motion capture.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mocap: Option<crate::mocap::MocapHealth>,
}

pub use super::fault::FaultKind;

/// What a prompt asks the operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PromptKind {
    /// The robot is at the start pose: reset it, then `continue` (or another action).
    Reset,
    /// An evaluation ended: keep it (`continue`), `retry`, `discard`, …
    AfterEvaluation,
    /// An evaluation faulted and the retry policy is exhausted.
    Fault,
    /// The experiment is paused: `resume` or `abort`.
    Paused,
}

/// A question to the operator from the running experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Prompt {
    /// Numbers the daemon's prompts 1, 2, … (never reused while it runs); an answer names it
    /// (`Request::Operator::prompt`).
    #[serde(default)]
    pub seq: u64,
    /// What kind.
    pub kind: PromptKind,
    /// The experiment.
    pub experiment: String,
    /// The generation.
    pub generation: u64,
    /// The candidate.
    pub candidate: u64,
    /// Kept evaluations so far.
    pub evaluations: u64,
    /// The budget.
    pub budget: u64,
    /// For people: what happened and what to do.
    pub message: String,
    /// The actions that make sense here.
    pub actions: Vec<OperatorAction>,
    /// Whether the answer must carry `distance_m` (operator as position source).
    pub wants_distance: bool,
    /// At a reset prompt with motion capture: where the robot stands from the experiment's
    /// first start pose (`status` recomputes it while the prompt waits).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_offset: Option<StartOffset>,
}

/// Where the robot stands from the reference start pose (the experiment's first), by motion
/// capture: what the operator corrects before `continue`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StartOffset {
    /// Straight-line distance on the floor, m.
    pub distance_m: f64,
    /// Ahead of the reference (along its heading), m.
    pub forward_m: f64,
    /// To its right, m.
    pub lateral_m: f64,
    /// Heading minus the reference's (counter-clockwise positive), degrees.
    pub heading_deg: f64,
}

impl StartOffset {
    /// From `reference` to `now`.
    #[must_use]
    pub fn between(
        reference: &crate::supervisor::sample::BodyPose,
        now: &crate::supervisor::sample::BodyPose,
    ) -> Self {
        let (forward_m, lateral_m) =
            crate::supervisor::SampleRecord::forward_lateral(reference, now);
        let turn = (now.heading_rad() - reference.heading_rad() + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        Self {
            distance_m: forward_m.hypot(lateral_m),
            forward_m,
            lateral_m,
            heading_deg: turn.to_degrees(),
        }
    }
}

/// Something that happened. The JSON tag is `event`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    /// The robot changed state.
    State {
        /// Before.
        from: RobotState,
        /// After.
        to: RobotState,
        /// Why.
        reason: String,
        /// The control tick.
        tick: u64,
    },
    /// A safety fault: the gait stopped in a safe state.
    Fault {
        /// What class.
        fault: FaultKind,
        /// What exactly.
        detail: String,
        /// A running evaluation was marked invalid.
        evaluation_invalidated: bool,
        /// The control tick.
        tick: u64,
        /// The fault and its particulars (absent for an e-stop, which is no safety fault).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        cause: Option<super::fault::Fault>,
    },
    /// A warning (nothing stopped).
    Warning {
        /// What.
        detail: String,
    },
    /// The e-stop took effect.
    Estop {
        /// `socket` or `SIGUSR1`.
        source: String,
        /// The tick at which the request was seen.
        requested_tick: u64,
        /// The tick whose bus traffic carried the torque-off broadcast.
        effective_tick: u64,
    },
    /// A walk ended.
    WalkEnded {
        /// Walked, s.
        elapsed_s: f64,
        /// Forward distance, m, when known (simulator ground truth).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        distance_m: Option<f64>,
        /// Why it ended (`done`, `stop`, a fault).
        reason: String,
    },
    /// The running experiment waits for the operator.
    Prompt(Prompt),
    /// A prompt was answered (by any client): the others stop showing it.
    PromptAnswered {
        /// Its [`Prompt::seq`].
        seq: u64,
        /// The answer.
        action: OperatorAction,
        /// Who answered (the request's `origin`), if said.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        origin: Option<String>,
    },
    /// The running experiment journaled a decision: the operator's or the retry policy's
    /// (an automatic retry or cool-down), or the outcome of a maintenance action.
    Action {
        /// The experiment.
        experiment: String,
        /// The candidate concerned.
        candidate: u64,
        /// What was decided.
        action: OperatorAction,
        /// `operator` or `policy` (automatic), or `maintenance` for an outcome.
        by: String,
        /// For people: what happened.
        detail: String,
    },
    /// An evaluation was journaled.
    Evaluation {
        /// The experiment.
        experiment: String,
        /// Kept evaluations so far.
        evaluations: u64,
        /// The budget.
        budget: u64,
        /// Hypervolume so far.
        hypervolume: f64,
        /// For people: the result or the fault.
        detail: String,
    },
    /// The experiment finished or was aborted.
    ExperimentEnded {
        /// The progress at the end (summary in the experiment directory).
        view: Box<ExperimentView>,
        /// `finished` or `aborted` or an error.
        reason: String,
    },
    /// The subscriber fell behind and this many events were dropped for it.
    Lagged {
        /// Dropped events.
        missed: u64,
    },
}

/// The daemon as the socket server sees it. Implementations must be cheap to call from many
/// connection tasks at once; a request may block for at most a few control ticks.
pub trait Service: Send + Sync + 'static {
    /// Answers one request.
    ///
    /// # Errors
    /// An [`ApiError`] saying why nothing was done.
    fn handle(&self, request: Request) -> Result<Response, ApiError>;
    /// A receiver of every [`Event`] from now on.
    fn subscribe(&self) -> tokio::sync::broadcast::Receiver<Event>;
    /// Counts one request line the server read, by its command or its error's kind (see
    /// [`StatusReport::requests`]). The default counts nothing.
    fn count_request(&self, _class: &str) {}
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_read_as_documented() {
        let m: ClientMessage = serde_json::from_str(r#"{"id":1,"cmd":"status"}"#).unwrap();
        assert_eq!(m.id, Some(1));
        assert_eq!(m.request, Request::Status);
        let m: ClientMessage =
            serde_json::from_str(r#"{"cmd":"walk","complexity":0.0,"duration_s":30.0}"#).unwrap();
        assert_eq!(
            m.request,
            Request::Walk {
                complexity: 0.0,
                genotype: None,
                duration_s: 30.0
            }
        );
        let m: ClientMessage =
            serde_json::from_str(r#"{"cmd":"operator","action":"retry"}"#).unwrap();
        assert_eq!(
            m.request,
            Request::Operator {
                action: OperatorAction::Retry,
                distance_m: None,
                prompt: None,
                origin: None,
            }
        );
        let m: ClientMessage =
            serde_json::from_str(r#"{"cmd":"operator","action":"continue","prompt":12}"#).unwrap();
        assert_eq!(
            m.request,
            Request::Operator {
                action: OperatorAction::Continue,
                distance_m: None,
                prompt: Some(12),
                origin: None,
            }
        );
        let m: ClientMessage =
            serde_json::from_str(r#"{"id":4,"cmd":"experiment","experiment":"abc"}"#).unwrap();
        assert_eq!(m.id, Some(4));
        assert_eq!(m.request, Request::Experiment { id: "abc".into() });
        assert!(serde_json::from_str::<ClientMessage>(r#"{"cmd":"dance"}"#).is_err());
        assert!(serde_json::from_str::<ClientMessage>(r#"{"cmd":"torque"}"#).is_err());
    }

    #[test]
    fn answers_write_as_documented() {
        let ok = ServerMessage::Response {
            id: Some(2),
            result: Response::Ok {
                message: "resting".into(),
                tick: Some(40),
            },
        };
        assert_eq!(
            serde_json::to_string(&ok).unwrap(),
            r#"{"type":"response","id":2,"result":{"kind":"ok","message":"resting","tick":40}}"#
        );
        let err = ServerMessage::Error {
            id: None,
            error: ApiError::new(ErrorKind::Malformed, "expected value at line 1 column 1"),
        };
        let text = serde_json::to_string(&err).unwrap();
        assert_eq!(
            text,
            r#"{"type":"error","error":{"kind":"malformed","message":"expected value at line 1 column 1"}}"#
        );
        assert_eq!(serde_json::from_str::<ServerMessage>(&text).unwrap(), err);
        let ev = ServerMessage::Event {
            event: Event::Estop {
                source: "socket".into(),
                requested_tick: 10,
                effective_tick: 11,
            },
        };
        let text = serde_json::to_string(&ev).unwrap();
        assert!(text.starts_with(r#"{"type":"event","event":{"event":"estop""#));
        assert_eq!(serde_json::from_str::<ServerMessage>(&text).unwrap(), ev);
    }
}
