//! [`DaemonService`]: the [`Service`] the socket server calls. Motion commands go to the control
//! loop over a bounded channel and wait (at most [`ACK_TIMEOUT`]) for its acknowledgement, which
//! carries the tick at which the command took effect; `status` reads the loop's snapshot; the
//! e-stop sets a flag the loop checks at the top of every tick.
//!
//! Experiments (`experiment_start`): the configuration is checked, the experiment opened (or
//! resumed) in the state directory, and a supervisor thread runs it with a
//! [`DaemonEvaluator`] (the robot, through the loop) and a [`SocketOperator`] (the person, through
//! `operator` requests). Every journaled evaluation is published as [`Event::Evaluation`], the
//! end as [`Event::ExperimentEnded`]; `status` carries the running experiment's progress and the
//! pending prompt. One experiment at a time; [`DaemonService::stop_experiment`] (daemon shutdown)
//! answers the operator's prompts with `abort`, so the experiment stays resumable by the same
//! `experiment_start`.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::api::{ApiError, ErrorKind, Event, PromptKind, Request, Response, RobotState, Service};
use super::control_loop::{send_command, ACK_TIMEOUT};
use super::control_loop::{Command, CommandSender, Shared};
use super::evaluator::DaemonEvaluator;
use super::operator::{action_name, SocketOperator};
use crate::gait::{Complexity, Gait};
use crate::position::PositionSourceKind;
use crate::supervisor::journal::{Decider, Stage};
use crate::supervisor::{
    list_experiments, show_experiment, Entry, ExperimentConfig, ExperimentView, OperatorAction,
    PositionSource, RunEnd, Supervisor, SupervisorError,
};

/// The experiment the daemon runs (or ran last).
struct Running {
    config: ExperimentConfig,
    operator: SocketOperator,
    stopping: Arc<AtomicBool>,
    /// Progress, kept up to date by the supervisor's observer.
    view: Arc<Mutex<ExperimentView>>,
    /// Set when the supervisor thread is done.
    ended: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

/// The experiments side of the service.
#[derive(Default)]
struct Experiments {
    state_dir: Option<PathBuf>,
    running: Mutex<Option<Running>>,
}

impl std::fmt::Debug for Experiments {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Experiments")
            .field("state_dir", &self.state_dir)
            .finish_non_exhaustive()
    }
}

impl Experiments {
    fn lock(&self) -> MutexGuard<'_, Option<Running>> {
        self.running
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

/// The daemon as the socket server sees it.
#[derive(Debug, Clone)]
pub struct DaemonService {
    commands: CommandSender,
    shared: Arc<Shared>,
    events: tokio::sync::broadcast::Sender<Event>,
    experiments: Arc<Experiments>,
    /// `[limits] max_complexity`: walks and experiments above it are refused.
    max_complexity: f64,
    /// Request lines read by the control socket, by class (see `StatusReport::requests`).
    requests: Arc<Mutex<std::collections::BTreeMap<String, u64>>>,
}

impl DaemonService {
    /// A service over the loop's command channel, shared state and event sender.
    pub fn new(
        commands: CommandSender,
        shared: Arc<Shared>,
        events: tokio::sync::broadcast::Sender<Event>,
    ) -> Self {
        Self {
            commands,
            shared,
            events,
            experiments: Arc::default(),
            max_complexity: 1.0,
            requests: Arc::default(),
        }
    }

    /// With the configuration's safety cap on complexity (`[limits] max_complexity`).
    pub fn with_max_complexity(mut self, max_complexity: f64) -> Self {
        self.max_complexity = max_complexity;
        self
    }

    /// Refuses a complexity above the cap, naming the setting.
    fn check_complexity(&self, what: &str, complexity: f64) -> Result<(), ApiError> {
        if complexity > self.max_complexity {
            return Err(ApiError::new(
                ErrorKind::NotAllowed,
                format!(
                    "{what} {complexity}, above this daemon's limits.max_complexity \
                     ({}): the paper saw falls and damage above 0.5 on the robot; raise the limit \
                     in its configuration to allow it",
                    self.max_complexity
                ),
            ));
        }
        Ok(())
    }

    /// With experiments kept in `state_dir` (`dyret daemon --state-dir`, else
    /// `paths.state_dir`); without one, experiment requests are refused.
    pub fn with_state_dir(mut self, state_dir: PathBuf) -> Self {
        self.experiments = Arc::new(Experiments {
            state_dir: Some(state_dir),
            running: Mutex::new(None),
        });
        self
    }

    /// Sends `command` to the loop and waits for the tick at which it took effect.
    ///
    /// # Errors
    /// The loop refused it, or did not answer in time.
    pub fn command(&self, command: Command) -> Result<u64, ApiError> {
        send_command(&self.commands, command)
    }

    fn state_dir(&self) -> Result<&Path, ApiError> {
        self.experiments.state_dir.as_deref().ok_or_else(|| {
            ApiError::new(
                ErrorKind::NotAllowed,
                "this daemon has no state directory for experiments",
            )
        })
    }

    /// Whether an experiment's supervisor thread is running.
    pub fn experiment_running(&self) -> bool {
        self.experiments
            .lock()
            .as_ref()
            .is_some_and(|r| !r.ended.load(Ordering::SeqCst))
    }

    /// Stops the running experiment, if any, without waiting: its prompts are answered `abort`,
    /// a running evaluation is stopped and journaled as interrupted. The experiment stays
    /// resumable. See [`Self::join_experiment`].
    pub fn stop_experiment(&self) {
        let running = self.experiments.lock();
        if let Some(r) = running.as_ref() {
            if r.ended.load(Ordering::SeqCst) {
                return;
            }
            r.stopping.store(true, Ordering::SeqCst);
            r.operator.cancel();
            drop(running);
            let _ = self.command(Command::Stop);
        }
    }

    /// Waits for the experiment's supervisor thread to end (after [`Self::stop_experiment`]).
    pub fn join_experiment(&self) {
        let thread = self
            .experiments
            .lock()
            .as_mut()
            .and_then(|r| r.thread.take());
        if let Some(t) = thread {
            let _ = t.join();
        }
    }

    fn start_experiment(&self, config: ExperimentConfig) -> Result<Response, ApiError> {
        let bad = |m: String| ApiError::new(ErrorKind::InvalidArgument, m);
        config
            .validate()
            .map_err(|e| bad(format!("experiment: {e}")))?;
        // A schedule is checked at the highest complexity it reaches.
        let what = if config.complexity_schedule.is_empty() {
            "experiment complexity"
        } else {
            "experiment's complexity schedule reaches complexity"
        };
        self.check_complexity(what, config.max_complexity())?;
        let state_dir = self.state_dir()?.to_path_buf();
        let status = self
            .shared
            .status
            .lock()
            .map_err(|_| ApiError::new(ErrorKind::Failed, "status unavailable"))?
            .clone();
        let source = status.position.as_ref().map(|p| p.source);
        match config.position_source {
            PositionSource::SimGroundTruth if status.backend != "sim" => {
                return Err(bad(
                    "position_source sim_ground_truth needs the simulated robot; on the robot use \
                     motion_capture (with [mocap]) or operator"
                        .into(),
                ))
            }
            PositionSource::SimGroundTruth
                if source != Some(PositionSourceKind::SimGroundTruth) =>
            {
                return Err(bad(
                    "position_source sim_ground_truth: this simulated daemon's position source is \
                     motion capture ([mocap] enabled); use motion_capture"
                        .into(),
                ))
            }
            _ if !config.terrain.is_flat() => {
                return Err(bad(format!(
                "terrain {}: the daemon's robot walks on the ground it stands on (the lab's, or \
                     the simulated daemon's flat floor); run other terrains in-process with \
                     `dyret evolve --sim --terrain`",
                config.terrain
            )))
            }
            _ if status.backend == "sim" && !config.sim_noise => {
                return Err(bad(
                    "sim_noise false: this daemon's simulated robot has its sensor noise on; run \
                     a noiseless experiment in-process with `dyret evolve --sim --no-noise`"
                        .into(),
                ))
            }
            PositionSource::MotionCapture if source != Some(PositionSourceKind::MotionCapture) => {
                return Err(bad(
                    "position_source motion_capture: this daemon has no motion capture (set \
                     [mocap] enabled = true in its configuration, see docs/mocap.md)"
                        .into(),
                ))
            }
            _ => {}
        }
        let mut running = self.experiments.lock();
        if let Some(r) = running.as_ref() {
            if !r.ended.load(Ordering::SeqCst) {
                if r.config == config {
                    // The same experiment: follow it (e.g. `dyret evolve --socket` again).
                    let view = r.view.lock().map(|v| v.clone()).map_err(|_| {
                        ApiError::new(ErrorKind::Failed, "experiment progress unavailable")
                    })?;
                    return Ok(Response::Experiment(Box::new(view)));
                }
                return Err(ApiError::new(
                    ErrorKind::NotAllowed,
                    format!("experiment {} is running", r.config.id),
                ));
            }
        }
        if matches!(status.state, RobotState::Estopped | RobotState::Faulted) {
            return Err(ApiError::new(
                ErrorKind::NotAllowed,
                format!(
                    "the robot is {:?}{}: rest it first",
                    status.state,
                    status
                        .reason
                        .as_deref()
                        .map(|r| format!(" ({r})"))
                        .unwrap_or_default()
                ),
            ));
        }
        if let Some(r) = running.as_mut() {
            if let Some(t) = r.thread.take() {
                let _ = t.join();
            }
        }
        std::fs::create_dir_all(&state_dir).map_err(|e| {
            ApiError::new(
                ErrorKind::Failed,
                format!("creating {}: {e}", state_dir.display()),
            )
        })?;
        let mut supervisor =
            Supervisor::open_or_create(&state_dir, config.clone()).map_err(|e| match e {
                SupervisorError::ConfigMismatch { .. } | SupervisorError::Config(_) => {
                    bad(e.to_string())
                }
                SupervisorError::Lock(crate::supervisor::lock::LockError::Busy(_)) => {
                    ApiError::new(ErrorKind::NotAllowed, e.to_string())
                }
                e => ApiError::new(ErrorKind::Failed, e.to_string()),
            })?;
        let view = Arc::new(Mutex::new(supervisor.view()));
        let stopping = Arc::new(AtomicBool::new(false));
        let mut evaluator = DaemonEvaluator::new(self.commands.clone(), &config, stopping.clone())
            .map_err(|e| bad(e.to_string()))?;
        let operator = SocketOperator::new(self.events.clone());
        let operator = match source {
            // The reset prompts say where the robot stands from the first start pose.
            Some(PositionSourceKind::MotionCapture) => {
                let shared = self.shared.clone();
                operator.with_position(Arc::new(move || {
                    let s = shared.status.lock().ok()?;
                    s.position
                        .as_ref()
                        .filter(|p| p.untracked_ms.is_some_and(|ms| ms < 500.0))
                        .and_then(|p| p.pose)
                }))
            }
            _ => operator,
        };
        supervisor.set_observer(observer(self.events.clone(), view.clone()));
        let ended = Arc::new(AtomicBool::new(false));
        let thread = {
            let mut operator = operator.clone();
            let events = self.events.clone();
            let view = view.clone();
            let ended = ended.clone();
            std::thread::Builder::new()
                .name("dyret-experiment".into())
                .spawn(move || {
                    let result = supervisor.run(&mut evaluator, &mut operator);
                    let reason = match &result {
                        Ok(RunEnd::Finished(_)) => "finished".to_owned(),
                        Ok(RunEnd::Aborted) => "aborted".to_owned(),
                        Err(e) => format!("error: {e}"),
                    };
                    tracing::info!(experiment = %supervisor.config().id, reason, "experiment ended");
                    let v = supervisor.view();
                    if let Ok(mut shared) = view.lock() {
                        *shared = v.clone();
                    }
                    ended.store(true, Ordering::SeqCst);
                    let _ = events.send(Event::ExperimentEnded {
                        view: Box::new(v),
                        reason,
                    });
                })
                .map_err(|e| {
                    ApiError::new(ErrorKind::Failed, format!("starting the experiment: {e}"))
                })?
        };
        let first = view
            .lock()
            .map(|v| v.clone())
            .map_err(|_| ApiError::new(ErrorKind::Failed, "experiment progress unavailable"))?;
        *running = Some(Running {
            config,
            operator,
            stopping,
            view,
            ended,
            thread: Some(thread),
        });
        Ok(Response::Experiment(Box::new(first)))
    }

    /// Requests the e-stop and waits for the tick that carried it (requested, effective).
    ///
    /// # Errors
    /// The loop did not carry it out in time.
    pub fn estop(&self) -> Result<(u64, u64), ApiError> {
        let before = self.shared.estops_done.load(Ordering::SeqCst);
        let requested = self.shared.tick.load(Ordering::SeqCst);
        self.shared
            .estop_requested_tick
            .store(requested, Ordering::SeqCst);
        self.shared.estop.store(true, Ordering::SeqCst);
        let deadline = Instant::now() + ACK_TIMEOUT;
        while Instant::now() < deadline {
            if self.shared.estops_done.load(Ordering::SeqCst) > before {
                let effective = self.shared.estop_effective_tick.load(Ordering::SeqCst);
                return Ok((requested, effective));
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        Err(ApiError::new(
            ErrorKind::Failed,
            "the control loop did not carry out the e-stop in time",
        ))
    }

    fn ok(message: impl Into<String>, tick: u64) -> Response {
        Response::Ok {
            message: message.into(),
            tick: Some(tick),
        }
    }
}

impl Service for DaemonService {
    fn handle(&self, request: Request) -> Result<Response, ApiError> {
        match request {
            Request::Status => {
                let s = self
                    .shared
                    .status
                    .lock()
                    .map_err(|_| ApiError::new(ErrorKind::Failed, "status unavailable"))?
                    .clone();
                let mut s = s;
                s.requests = self.requests.lock().map(|r| r.clone()).unwrap_or_default();
                if let Some(r) = self.experiments.lock().as_ref() {
                    if !r.ended.load(Ordering::SeqCst) {
                        s.experiment = r.view.lock().ok().map(|v| v.clone());
                        s.prompt = r.operator.pending();
                        if let Some(p) = s.prompt.as_mut().filter(|p| p.kind == PromptKind::Reset) {
                            // Live, while the operator moves the robot (none before the first
                            // reset set the reference, or without motion capture).
                            p.start_offset = r.operator.start_offset();
                        }
                    }
                }
                Ok(Response::Status(Box::new(s)))
            }
            Request::Torque { on } => {
                let tick = self.command(Command::Torque(on))?;
                Ok(Self::ok(if on { "torque on" } else { "torque off" }, tick))
            }
            Request::Rest => Ok(Self::ok("resting", self.command(Command::Rest)?)),
            Request::Estop => {
                let (_, effective) = self.estop()?;
                Ok(Self::ok("e-stop: torque off", effective))
            }
            Request::Walk {
                complexity,
                genotype,
                duration_s,
            } => {
                let bad = |m: String| ApiError::new(ErrorKind::InvalidArgument, m);
                if self.experiment_running() {
                    return Err(ApiError::new(
                        ErrorKind::NotAllowed,
                        "an experiment is running: its evaluations use the robot",
                    ));
                }
                if !(duration_s > 0.0 && duration_s <= 600.0) {
                    return Err(bad(format!(
                        "duration_s {duration_s}: expected more than 0, at most 600"
                    )));
                }
                let c = Complexity::new(complexity).map_err(|e| bad(e.to_string()))?;
                self.check_complexity("walk complexity", complexity)?;
                let genes = genotype.unwrap_or_else(|| vec![0.5; crate::gait::params::GAIT_GENES]);
                let gait =
                    Gait::from_genes(&genes, c).map_err(|e| bad(format!("genotype: {e}")))?;
                let tick = self.command(Command::Walk {
                    gait: Box::new(gait),
                    complexity,
                    duration_s,
                })?;
                Ok(Self::ok(format!("walking for {duration_s} s"), tick))
            }
            Request::Stop => Ok(Self::ok("holding", self.command(Command::Stop)?)),
            Request::Subscribe => Ok(Response::Subscribed),
            Request::RebootServos => Ok(Self::ok(
                "rebooted the servos with a hardware alert (torque off; rest to stand)",
                self.command(Command::RebootServos)?,
            )),
            Request::ExperimentStart { config } => self.start_experiment(*config),
            Request::Experiments => {
                let dir = self.state_dir()?;
                if !dir.exists() {
                    return Ok(Response::Experiments {
                        experiments: Vec::new(),
                    });
                }
                let listed = list_experiments(dir)
                    .map_err(|e| ApiError::new(ErrorKind::Failed, e.to_string()))?;
                Ok(Response::Experiments {
                    experiments: listed.into_iter().filter_map(|l| l.view.ok()).collect(),
                })
            }
            Request::Experiment { id } => {
                let dir = self.state_dir()?;
                let valid = !id.is_empty()
                    && !id.starts_with('.')
                    && id
                        .bytes()
                        .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'));
                let path = dir.join(&id);
                if !valid || !path.join("config.json").exists() {
                    return Err(ApiError::new(
                        ErrorKind::NotFound,
                        format!("no experiment {id:?} in {}", dir.display()),
                    ));
                }
                let view = show_experiment(&path)
                    .map_err(|e| ApiError::new(ErrorKind::Failed, e.to_string()))?;
                Ok(Response::Experiment(Box::new(view)))
            }
            Request::Operator {
                action,
                distance_m,
                prompt,
                origin,
            } => {
                let operator = self
                    .experiments
                    .lock()
                    .as_ref()
                    .filter(|r| !r.ended.load(Ordering::SeqCst))
                    .map(|r| r.operator.clone());
                let Some(operator) = operator else {
                    return Err(ApiError::new(
                        ErrorKind::NotFound,
                        "no experiment is running",
                    ));
                };
                operator.answer(action, distance_m, prompt, origin)?;
                Ok(Response::Ok {
                    message: format!("answered {}", action_name(action)),
                    tick: None,
                })
            }
        }
    }

    fn subscribe(&self) -> tokio::sync::broadcast::Receiver<Event> {
        self.events.subscribe()
    }

    fn count_request(&self, class: &str) {
        if let Ok(mut counts) = self.requests.lock() {
            *counts.entry(class.to_string()).or_default() += 1;
        }
    }
}

/// The [`Event::Action`] for a journaled decision or maintenance outcome, if `entry` is one.
fn action_event(entry: &Entry, experiment: &str) -> Option<Event> {
    match entry {
        Entry::Action {
            id,
            stage,
            action,
            by,
            origin,
            ..
        } => {
            let by = match by {
                Decider::Operator => "operator",
                Decider::Policy => "policy",
            };
            let from = origin
                .as_ref()
                .map(|o| format!(" (from {o})"))
                .unwrap_or_default();
            let what = if by == "policy" {
                "automatically"
            } else {
                "by the operator"
            };
            Some(Event::Action {
                experiment: experiment.to_string(),
                candidate: *id,
                action: *action,
                by: by.to_string(),
                detail: format!(
                    "candidate {id}: {} at {} {what}{from}",
                    action_name(*action),
                    stage.name()
                ),
            })
        }
        Entry::Maintenance { id, action, error } => Some(Event::Action {
            experiment: experiment.to_string(),
            candidate: *id,
            action: *action,
            by: "maintenance".to_string(),
            detail: match error {
                None => format!("{} done", action_name(*action)),
                Some(e) => format!("{} failed: {e}", action_name(*action)),
            },
        }),
        _ => None,
    }
}

/// The supervisor's observer in the daemon: keeps `view` up to date and publishes an
/// [`Event::Evaluation`] for every journaled evaluation (kept, dropped or faulted).
fn observer(
    events: tokio::sync::broadcast::Sender<Event>,
    view: Arc<Mutex<ExperimentView>>,
) -> crate::supervisor::Observer {
    let mut last: Option<(u64, f64, f64, bool)> = None;
    Box::new(move |entry: &Entry, v: &ExperimentView| {
        if let Ok(mut shared) = view.lock() {
            *shared = v.clone();
        }
        let detail = match entry {
            Entry::EvaluationResult(rec) => {
                last = Some((
                    rec.id,
                    rec.fitness.speed_m_per_min,
                    rec.fitness.stability,
                    rec.raw.fell,
                ));
                None
            }
            Entry::Action {
                id,
                stage: Stage::Result,
                action,
                ..
            } => {
                let fitness = last
                    .filter(|l| l.0 == *id)
                    .map(|(_, speed, stability, fell)| {
                        format!(
                            "{speed:.2} m/min, stability {stability:.4}{}",
                            if fell { ", fell" } else { "" }
                        )
                    })
                    .unwrap_or_default();
                Some(match action {
                    OperatorAction::Continue => format!("candidate {id} kept: {fitness}"),
                    a => format!("candidate {id} ({fitness}) not kept: {}", action_name(*a)),
                })
            }
            Entry::Fault {
                id,
                attempt: Some(_),
                stage: Stage::Evaluate,
                fault,
                ..
            } => Some(format!("candidate {id} faulted: {fault}")),
            _ => None,
        };
        if let Some(action) = action_event(entry, &v.id) {
            let _ = events.send(action);
        }
        if let Some(detail) = detail {
            let _ = events.send(Event::Evaluation {
                experiment: v.id.clone(),
                evaluations: v.evaluations,
                budget: v.budget,
                hypervolume: v.hypervolume,
                detail,
            });
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn journaled_decisions_become_action_events_saying_who() {
        let policy = Entry::Action {
            id: 4,
            stage: Stage::Fault,
            action: OperatorAction::Retry,
            by: Decider::Policy,
            new_id: None,
            origin: None,
        };
        let Some(Event::Action {
            by,
            detail,
            candidate,
            ..
        }) = action_event(&policy, "e")
        else {
            panic!("no event");
        };
        assert_eq!((by.as_str(), candidate), ("policy", 4));
        assert_eq!(detail, "candidate 4: retry at fault automatically");
        let operator = Entry::Action {
            id: 5,
            stage: Stage::Result,
            action: OperatorAction::Continue,
            by: Decider::Operator,
            new_id: None,
            origin: Some("console client-2 phone from 10.0.0.7".into()),
        };
        let Some(Event::Action { by, detail, .. }) = action_event(&operator, "e") else {
            panic!("no event");
        };
        assert_eq!(by, "operator");
        assert!(
            detail.ends_with("by the operator (from console client-2 phone from 10.0.0.7)"),
            "{detail}"
        );
        let cooled = Entry::Maintenance {
            id: 5,
            action: OperatorAction::CoolDown,
            error: None,
        };
        let Some(Event::Action { by, detail, .. }) = action_event(&cooled, "e") else {
            panic!("no event");
        };
        assert_eq!(
            (by.as_str(), detail.as_str()),
            ("maintenance", "cool_down done")
        );
        assert!(action_event(
            &Entry::EvaluationStarted {
                attempt: 1,
                id: 1,
                reset_by: None
            },
            "e"
        )
        .is_none());
    }
}
