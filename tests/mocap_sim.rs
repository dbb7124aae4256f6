//! Motion capture on the simulated robot: the daemon's own NatNet client against the emulated
//! Motive server (loopback UDP, in lockstep with simulated time) as the position source of
//! experiments — distances as the ground truth's, the 1 m rule, position faults (occlusion,
//! latency) retried by the policy, and the geofence.
//!
//! The daemons run one at a time (each keeps a core busy at `max` speed); every test picks its
//! own ports.

use std::net::UdpSocket;
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use dyret::config::{DaemonConfig, MocapTransport};
use dyret::daemon::api::{Event, PromptKind, Request, Response, Service as _};
use dyret::daemon::control_loop::SimSpeed;
use dyret::daemon::Daemon;
use dyret::position::PositionSourceKind;
use dyret::robot::Calibration;
use dyret::supervisor::{ExperimentConfig, OperatorAction, PositionSource};
use dyret_sim::Fault;

mod common;
use common::daemon::{drive, journal};

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn one_at_a_time() -> MutexGuard<'static, ()> {
    ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Two UDP ports free on loopback now (the command and data ports of one test).
fn free_ports() -> (u16, u16) {
    let a = UdpSocket::bind("127.0.0.1:0").unwrap();
    let b = UdpSocket::bind("127.0.0.1:0").unwrap();
    (
        a.local_addr().unwrap().port(),
        b.local_addr().unwrap().port(),
    )
}

/// A simulated daemon; with `mocap`, its position source is motion capture over `transport`.
fn start(
    state_dir: &Path,
    mocap: Option<MocapTransport>,
    edit: impl FnOnce(&mut DaemonConfig),
) -> Daemon {
    let mut config = DaemonConfig::default();
    config.paths.state_dir = state_dir.to_path_buf();
    if let Some(transport) = mocap {
        let (command, data) = free_ports();
        config.mocap.enabled = true;
        config.mocap.transport = transport;
        config.mocap.command_port = command;
        config.mocap.data_port = data;
    }
    edit(&mut config);
    Daemon::start_sim(
        config,
        Calibration::nominal(),
        SimSpeed::Max,
        Arc::new(AtomicBool::new(false)),
    )
    .expect("start-up")
}

fn experiment(id: &str, evaluations: u64, source: PositionSource) -> ExperimentConfig {
    let mut c = ExperimentConfig::new(id, 0.3, evaluations, 3);
    c.population = Some(4);
    c.position_source = source;
    c
}

fn start_experiment(d: &Daemon, config: &ExperimentConfig) {
    match d
        .service()
        .handle(Request::ExperimentStart {
            config: Box::new(config.clone()),
        })
        .expect("experiment_start")
    {
        Response::Experiment(_) => {}
        other => panic!("{other:?}"),
    }
}

/// Runs `config` on `d` to its end, every prompt answered `continue`; returns the journal.
fn run(d: &Daemon, state_dir: &Path, config: &ExperimentConfig) -> Vec<serde_json::Value> {
    let mut events = d.service().subscribe();
    start_experiment(d, config);
    let (view, reason) = drive(
        d,
        &mut events,
        Duration::from_secs(900),
        |_| OperatorAction::Continue,
        |_, _| {},
    );
    assert_eq!(reason, "finished", "{view:?}");
    journal(&state_dir.join(&config.id))
}

/// (distance m, samples) of each kept evaluation, by attempt.
fn results(lines: &[serde_json::Value]) -> Vec<(u64, f64, u64)> {
    lines
        .iter()
        .filter(|l| l["event"] == "evaluation_result")
        .map(|l| {
            (
                l["attempt"].as_u64().unwrap(),
                l["raw"]["distance_m"].as_f64().unwrap(),
                l["raw"]["samples"].as_u64().unwrap(),
            )
        })
        .collect()
}

#[test]
fn motion_capture_measures_each_evaluation_as_the_ground_truth_does_and_ends_it_at_1_m() {
    let _one = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let truth_dir = dir.path().join("truth");
    let d = start(&truth_dir, None, |_| {});
    let truth = results(&run(
        &d,
        &truth_dir,
        &experiment("e", 8, PositionSource::SimGroundTruth),
    ));
    d.shutdown();

    let mocap_dir = dir.path().join("mocap");
    let d = start(&mocap_dir, Some(MocapTransport::Multicast), |_| {});
    // The status shows motion capture's health.
    let status = match d.service().handle(Request::Status).unwrap() {
        Response::Status(s) => *s,
        other => panic!("{other:?}"),
    };
    let position = status.position.expect("a position in the status");
    assert_eq!(position.source, PositionSourceKind::MotionCapture);
    let health = position.mocap.expect("motion capture health");
    assert!(health.connected, "{health:?}");
    assert!(health.server.unwrap().contains("NatNet 4.1"));
    let lines = run(
        &d,
        &mocap_dir,
        &experiment("e", 8, PositionSource::MotionCapture),
    );
    d.shutdown();
    let mocap = results(&lines);
    assert_eq!(mocap.len(), 8);
    assert_eq!(truth.len(), 8);
    let mut at_1_m = 0;
    for (t, m) in truth.iter().zip(&mocap) {
        // The same walk, measured by motion capture within 1 mm of the ground truth.
        assert!((t.1 - m.1).abs() < 1e-3, "truth {t:?}, mocap {m:?}");
        // And ended where the ground truth ended it (1 m, or the timeout).
        assert_eq!(t.2, m.2, "truth {t:?}, mocap {m:?}");
        if m.1 >= 1.0 && m.2 < 1000 {
            at_1_m += 1;
        }
    }
    assert!(at_1_m > 0, "no evaluation reached 1 m: {mocap:?}");
    // The samples carry motion capture's pose.
    let samples = std::fs::read_to_string(mocap_dir.join("e/evaluations/00001.jsonl")).unwrap();
    let first: serde_json::Value = serde_json::from_str(samples.lines().next().unwrap()).unwrap();
    assert!(first["body_pose"]["position_m"].is_array(), "{first}");
}

/// The faults of one evaluation, each `at` seconds into its walk (the walk starts 0.5 s after
/// the evaluation's reset).
fn into_walk(s: f64) -> Duration {
    Duration::from_secs_f64(0.5 + s)
}

#[test]
fn an_occlusion_or_late_frames_are_position_faults_and_the_evaluation_is_retried() {
    let _one = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let state_dir = dir.path().join("state");
    let d = start(&state_dir, Some(MocapTransport::Unicast), |_| {});
    let plan = d.sim_evaluation_faults().unwrap();
    plan.push(vec![(
        into_walk(2.0),
        Fault::OccludeMocap {
            duration: Duration::from_millis(500),
        },
    )]);
    plan.push(vec![(
        into_walk(1.0),
        Fault::DelayMocap {
            latency: Duration::from_millis(80),
            duration: Duration::from_millis(300),
        },
    )]);
    // A short occlusion (within the 200 ms allowed) is no fault.
    plan.push(vec![(
        into_walk(1.0),
        Fault::OccludeMocap {
            duration: Duration::from_millis(100),
        },
    )]);
    let lines = run(
        &d,
        &state_dir,
        &experiment("faults", 4, PositionSource::MotionCapture),
    );
    d.shutdown();
    let faults: Vec<&serde_json::Value> = lines.iter().filter(|l| l["event"] == "fault").collect();
    assert_eq!(faults.len(), 2, "{faults:#?}");
    let reason = |i: usize| faults[i]["fault"]["reason"].as_str().unwrap().to_owned();
    assert_eq!(faults[0]["fault"]["fault"], "position_unavailable");
    assert!(reason(0).contains("position lost"), "{}", reason(0));
    assert!(reason(1).contains("position late"), "{}", reason(1));
    // Each faulted candidate was evaluated again and kept.
    for f in &faults {
        let id = f["id"].as_u64().unwrap();
        assert!(
            lines
                .iter()
                .any(|l| l["event"] == "evaluation_result" && l["id"].as_u64() == Some(id)),
            "candidate {id} never kept"
        );
    }
    assert_eq!(results(&lines).len(), 4);
}

#[test]
fn a_walk_heading_out_of_the_geofence_is_stopped_inside_it() {
    let _one = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let state_dir = dir.path().join("state");
    // A fence 0.3 m ahead of and behind the start (the trunk starts at the origin): every walk
    // that goes 0.2 m in any direction is stopped.
    let d = start(&state_dir, Some(MocapTransport::Multicast), |c| {
        c.mocap.geofence_m = [-0.3, -0.3, 0.3, 0.3];
        c.mocap.geofence_margin_m = 0.1;
    });
    let lines = run(
        &d,
        &state_dir,
        &experiment("fence", 4, PositionSource::MotionCapture),
    );
    d.shutdown();
    let mut stopped = 0;
    for (attempt, distance, samples) in results(&lines) {
        let file = state_dir.join(format!("fence/evaluations/{attempt:05}.jsonl"));
        let text = std::fs::read_to_string(file).unwrap();
        let last: serde_json::Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
        let p = &last["body_pose"]["position_m"];
        let (x, y) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
        // Inside the fence, whatever the gait did.
        assert!(
            x.abs() < 0.3 && y.abs() < 0.3,
            "attempt {attempt} ended at ({x}, {y})"
        );
        if samples < 1000 {
            stopped += 1;
            assert!(x.abs() >= 0.2 - 0.01 || y.abs() >= 0.2 - 0.01, "({x}, {y})");
            assert!(distance.abs() < 0.3);
        }
    }
    assert!(stopped > 0, "no walk reached the fence");
}

#[test]
fn each_reset_prompt_says_how_far_the_robot_stands_from_the_first_start_pose() {
    let _one = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let state_dir = dir.path().join("state");
    let d = start(&state_dir, Some(MocapTransport::Multicast), |_| {});
    let mut events = d.service().subscribe();
    start_experiment(&d, &experiment("offsets", 4, PositionSource::MotionCapture));
    let mut resets = Vec::new();
    let mut live = Vec::new();
    let (_, reason) = drive(
        &d,
        &mut events,
        Duration::from_secs(600),
        |p| {
            if p.kind == PromptKind::Reset {
                resets.push((p.message.clone(), p.start_offset));
            }
            OperatorAction::Continue
        },
        |d, e| {
            if let Event::Prompt(p) = e {
                if p.kind == PromptKind::Reset {
                    if let Ok(Response::Status(s)) = d.service().handle(Request::Status) {
                        live.push(s.prompt.and_then(|p| p.start_offset));
                    }
                }
            }
        },
    );
    d.shutdown();
    assert_eq!(reason, "finished");
    assert!(resets.len() >= 4, "{resets:?}");
    // The first: no reference yet; where the robot stands becomes it.
    assert!(resets[0].1.is_none());
    assert!(
        resets[0].0.contains("becomes the start pose"),
        "{}",
        resets[0].0
    );
    // The later ones: the robot stands where the last walk left it (the simulator resets the
    // world only when the operator continues), away from the first start pose.
    for (message, offset) in &resets[1..] {
        let o = offset.expect("an offset");
        assert!(message.contains("from the first start pose"), "{message}");
        assert!(o.distance_m > 0.01 && o.distance_m < 1.5, "{o:?}");
        assert!((o.forward_m.hypot(o.lateral_m) - o.distance_m).abs() < 1e-9);
    }
    // `status` has it too, computed when asked.
    assert!(live[1..].iter().all(Option::is_some), "{live:?}");
}
