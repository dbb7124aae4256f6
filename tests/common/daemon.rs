//! Driving an experiment the daemon runs, as an operator over the service would.

use std::time::{Duration, Instant};

use dyret::daemon::api::{Event, Prompt, Request, Service};
use dyret::daemon::Daemon;
use dyret::supervisor::{ExperimentView, OperatorAction};
use tokio::sync::broadcast::error::TryRecvError;

/// The journal of the experiment in `dir`, one JSON value per line.
pub fn journal(dir: &std::path::Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("journal.jsonl"))
        .expect("journal")
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect()
}

/// What the scripted operator measured, m.
pub const OPERATOR_DISTANCE_M: f64 = 0.4;

/// Answers the running experiment's prompts through the service with `script` until it ends;
/// calls `watch` with every event. Returns the end.
pub fn drive(
    d: &Daemon,
    events: &mut tokio::sync::broadcast::Receiver<Event>,
    wall: Duration,
    mut script: impl FnMut(&Prompt) -> OperatorAction,
    mut watch: impl FnMut(&Daemon, &Event),
) -> (ExperimentView, String) {
    let end = Instant::now() + wall;
    loop {
        assert!(
            Instant::now() < end,
            "the experiment did not end in {wall:?}"
        );
        let event = match events.try_recv() {
            Ok(e) => e,
            Err(TryRecvError::Empty) => {
                std::thread::sleep(Duration::from_millis(2));
                continue;
            }
            Err(e) => panic!("events: {e}"),
        };
        watch(d, &event);
        match event {
            Event::Prompt(p) => {
                let action = script(&p);
                // The distance walked, when asked (the operator as position source).
                let distance_m = p.wants_distance.then_some(OPERATOR_DISTANCE_M);
                d.service()
                    .handle(Request::Operator {
                        action,
                        distance_m,
                        prompt: Some(p.seq),
                        origin: Some("test script".into()),
                    })
                    .unwrap_or_else(|e| panic!("answering {p:?} with {action:?}: {e}"));
            }
            Event::ExperimentEnded { view, reason } => return (*view, reason),
            _ => {}
        }
    }
}
