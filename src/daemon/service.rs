//! [`DaemonService`]: the [`Service`] the socket server calls. Motion commands go to the control
//! loop over a bounded channel and wait (at most [`ACK_TIMEOUT`]) for its acknowledgement, which
//! carries the tick at which the command took effect; `status` reads the loop's snapshot; the
//! e-stop sets a flag the loop checks at the top of every tick.

use std::sync::atomic::Ordering;
use std::sync::mpsc::{sync_channel, SyncSender};
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::api::{ApiError, ErrorKind, Event, Request, Response, Service};
use super::control_loop::{Command, Envelope, Shared};
use crate::gait::{Complexity, Gait, Genotype, LegExtensions};

/// Longest wait for the loop's acknowledgement.
pub const ACK_TIMEOUT: Duration = Duration::from_secs(2);

/// The daemon as the socket server sees it.
#[derive(Debug, Clone)]
pub struct DaemonService {
    commands: SyncSender<Envelope>,
    shared: Arc<Shared>,
    events: tokio::sync::broadcast::Sender<Event>,
}

impl DaemonService {
    /// A service over the loop's command channel, shared state and event sender.
    pub fn new(
        commands: SyncSender<Envelope>,
        shared: Arc<Shared>,
        events: tokio::sync::broadcast::Sender<Event>,
    ) -> Self {
        Self {
            commands,
            shared,
            events,
        }
    }

    /// Sends `command` to the loop and waits for the tick at which it took effect.
    ///
    /// # Errors
    /// The loop refused it, or did not answer in time.
    pub fn command(&self, command: Command) -> Result<u64, ApiError> {
        let (ack, done) = sync_channel(1);
        let gone = || ApiError::new(ErrorKind::Failed, "the control loop is not running");
        self.commands
            .send_timeout_compat(Envelope { command, ack })
            .map_err(|_| gone())?;
        match done.recv_timeout(ACK_TIMEOUT) {
            Ok(r) => r,
            Err(_) => Err(ApiError::new(
                ErrorKind::Failed,
                format!("the control loop did not answer within {ACK_TIMEOUT:?}"),
            )),
        }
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

trait SendCompat<T> {
    fn send_timeout_compat(&self, t: T) -> Result<(), ()>;
}

impl<T> SendCompat<T> for SyncSender<T> {
    /// `try_send`, retried for up to [`ACK_TIMEOUT`] while the channel is full.
    fn send_timeout_compat(&self, mut t: T) -> Result<(), ()> {
        let deadline = Instant::now() + ACK_TIMEOUT;
        loop {
            match self.try_send(t) {
                Ok(()) => return Ok(()),
                Err(std::sync::mpsc::TrySendError::Full(back)) if Instant::now() < deadline => {
                    t = back;
                    std::thread::sleep(Duration::from_millis(1));
                }
                Err(_) => return Err(()),
            }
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
                if !(duration_s > 0.0 && duration_s <= 600.0) {
                    return Err(bad(format!(
                        "duration_s {duration_s}: expected more than 0, at most 600"
                    )));
                }
                let c = Complexity::new(complexity).map_err(|e| bad(e.to_string()))?;
                let genes = genotype.unwrap_or_else(|| vec![0.5; crate::gait::params::GAIT_GENES]);
                let g = Genotype::from_slice(&genes).map_err(|e| bad(format!("genotype: {e}")))?;
                let gait = Gait::new(&g, c, LegExtensions::default());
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
            Request::ExperimentStart { .. }
            | Request::Experiments
            | Request::Experiment { .. }
            | Request::Operator { .. } => Err(ApiError::new(
                ErrorKind::NotAllowed,
                "experiments in the daemon are not available yet (issue #8)",
            )),
        }
    }

    fn subscribe(&self) -> tokio::sync::broadcast::Receiver<Event> {
        self.events.subscribe()
    }
}
