//! Experiments run by the daemon on the simulated robot: the supervisor with the
//! `DaemonEvaluator` (evaluations through the control loop) and the `SocketOperator` (prompts
//! answered over the socket or through `Service::handle`), at the fastest simulated speed.
//!
//! The daemons of these tests run one at a time (a simulated daemon at `max` speed keeps a core
//! busy), with short evaluations where a test is about the flow rather than the walking.

mod common;

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command as Process, Stdio};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use dyret::config::DaemonConfig;
use dyret::daemon::api::{
    ErrorKind, Event, FaultKind, Prompt, PromptKind, Request, Response, RobotState, Service,
    StatusReport,
};
use dyret::daemon::client::{Client, ClientError};
use dyret::daemon::control_loop::SimSpeed;
use dyret::daemon::socket::spawn_server;
use dyret::daemon::Daemon;
use dyret::robot::Calibration;
use dyret::supervisor::{ExperimentConfig, ExperimentView, OperatorAction, Status, Summary};
use dyret_sim::Fault;
use tokio::sync::broadcast::error::TryRecvError;

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn one_at_a_time() -> MutexGuard<'static, ()> {
    ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn start(state_dir: &Path) -> Daemon {
    start_at(state_dir, SimSpeed::Max)
}

fn start_at(state_dir: &Path, speed: SimSpeed) -> Daemon {
    let mut config = DaemonConfig::default();
    config.paths.state_dir = state_dir.to_path_buf();
    Daemon::start_sim(
        config,
        Calibration::nominal(),
        speed,
        Arc::new(AtomicBool::new(false)),
    )
    .expect("start-up")
}

fn status(d: &Daemon) -> StatusReport {
    match d.service().handle(Request::Status).expect("status") {
        Response::Status(s) => *s,
        other => panic!("{other:?}"),
    }
}

fn experiment(id: &str, evaluations: u64, population: usize, timeout_s: f64) -> ExperimentConfig {
    let mut c = ExperimentConfig::new(id, 0.0, evaluations, 5);
    c.population = Some(population);
    c.evaluation.timeout_s = timeout_s;
    c
}

fn start_experiment(d: &Daemon, config: &ExperimentConfig) -> ExperimentView {
    match d
        .service()
        .handle(Request::ExperimentStart {
            config: Box::new(config.clone()),
        })
        .expect("experiment_start")
    {
        Response::Experiment(v) => *v,
        other => panic!("{other:?}"),
    }
}

fn summary(dir: &Path) -> Summary {
    serde_json::from_slice(&std::fs::read(dir.join("summary.json")).expect("summary.json"))
        .expect("summary")
}

/// Every candidate whose evaluation faulted or whose result was dropped ends with a kept result
/// (same id after a retry, or — after a discard — the id the genotype was re-issued under).
fn nothing_lost(lines: &[serde_json::Value]) {
    fn resolved(lines: &[serde_json::Value], id: u64, after: usize) -> bool {
        lines[after..].iter().enumerate().any(|(j, l)| {
            l["event"] == "action"
                && l["id"] == id
                && ((l["stage"] == "result" && l["action"] == "continue")
                    || (l["action"] == "discard"
                        && l["new_id"]
                            .as_u64()
                            .is_some_and(|n| resolved(lines, n, after + j + 1))))
        })
    }
    for (i, l) in lines.iter().enumerate() {
        let touched = l["event"] == "fault"
            || (l["event"] == "action"
                && matches!(l["action"].as_str(), Some("retry" | "discard")));
        if let (true, Some(id)) = (touched, l["id"].as_u64()) {
            assert!(resolved(lines, id, i), "line {i} lost its candidate: {l}");
        }
    }
}

use common::daemon::{drive, journal, OPERATOR_DISTANCE_M};

#[test]
fn a_whole_experiment_of_64_evaluations_runs_through_the_daemon_and_the_socket() {
    let _one = one_at_a_time();
    let t0 = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let state_dir = dir.path().join("state");
    let d = start(&state_dir);
    let socket = dir.path().join("dyret.sock");
    let server = spawn_server(&socket, d.service()).expect("socket");
    // A second client follows the progress events.
    let mut watcher = Client::connect(&socket).unwrap();
    watcher.request(Request::Subscribe).unwrap();
    // `dyret evolve --socket`, the operator pressing Enter at every prompt (64 resets, 64
    // results).
    let mut child = Process::new(env!("CARGO_BIN_EXE_dyret"))
        .args([
            "evolve",
            "--socket",
            socket.to_str().unwrap(),
            "--complexity",
            "0.2",
            "--evaluations",
            "64",
            "--seed",
            "1",
            "--timeout-s",
            "2",
            "--json",
        ])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all("\n".repeat(400).as_bytes())
        .unwrap();
    let mut progress = Vec::new();
    let mut ended = None;
    let deadline = Instant::now() + Duration::from_secs(900);
    while ended.is_none() {
        assert!(Instant::now() < deadline, "no end after {progress:?}");
        match watcher.next_event(Duration::from_secs(1)) {
            Ok(Some(Event::Evaluation {
                evaluations,
                budget,
                hypervolume,
                detail,
                ..
            })) => progress.push((evaluations, budget, hypervolume, detail)),
            Ok(Some(Event::ExperimentEnded { view, reason })) => ended = Some((view, reason)),
            Ok(_) => {}
            Err(e) => panic!("watcher: {e}"),
        }
    }
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "stdout:\n{stdout}\nstderr:\n{stderr}");
    let (view, reason) = ended.unwrap();
    assert_eq!(reason, "finished");
    assert_eq!(view.evaluations, 64);
    assert_eq!(view.status, Status::Finished);
    // The client printed the summary (read from summary.json): the hypervolume is reported.
    let printed: Summary = serde_json::from_str(&stdout).expect("the summary as JSON");
    assert_eq!(printed.evaluations, 64);
    assert!(printed.hypervolume > 0.0, "{printed:?}");
    // The files.
    let exp_dir = state_dir.join("sim-daemon-c0.2-e64-s1-t2");
    assert_eq!(view.dir, exp_dir);
    let s = summary(&exp_dir);
    assert_eq!(s.evaluations, 64);
    assert!(s.hypervolume > 0.0);
    assert!(!s.pareto_front.is_empty());
    assert_eq!(s, printed);
    let lines = journal(&exp_dir);
    let results = lines
        .iter()
        .filter(|l| l["event"] == "evaluation_result")
        .count();
    let kept = lines
        .iter()
        .filter(|l| l["event"] == "action" && l["stage"] == "result" && l["action"] == "continue")
        .count();
    assert_eq!(kept, 64);
    // Every decision says it came from this terminal.
    for l in lines
        .iter()
        .filter(|l| l["event"] == "action" && l["by"] == "operator")
    {
        assert!(
            l["origin"]
                .as_str()
                .is_some_and(|o| o.starts_with("terminal ")),
            "{l}"
        );
    }
    assert!(results >= 64);
    assert_eq!(lines.last().unwrap()["event"], "experiment_finished");
    for l in lines.iter().filter(|l| l["event"] == "evaluation_result") {
        let file = exp_dir.join(l["raw"]["samples_file"].as_str().unwrap());
        assert!(file.exists(), "{}", file.display());
    }
    nothing_lost(&lines);
    // Progress: one event per kept evaluation, counting up to 64, hypervolume growing to the
    // final one.
    let kept_events: Vec<_> = progress.iter().filter(|p| p.3.contains("kept")).collect();
    assert_eq!(kept_events.len(), 64, "{progress:?}");
    let last = kept_events.last().unwrap();
    assert_eq!((last.0, last.1), (64, 64));
    assert!(
        (last.2 - s.hypervolume).abs() < 1e-9,
        "{last:?} vs {}",
        s.hypervolume
    );
    assert!(kept_events.windows(2).all(|w| w[1].2 >= w[0].2));
    // `experiments` and `experiment` read the state directory.
    let mut c = Client::connect(&socket).unwrap();
    let Response::Experiments { experiments } = c.request(Request::Experiments).unwrap() else {
        panic!()
    };
    assert_eq!(experiments.len(), 1);
    assert_eq!(experiments[0].evaluations, 64);
    let Response::Experiment(shown) = c
        .request(Request::Experiment {
            id: "sim-daemon-c0.2-e64-s1-t2".into(),
        })
        .unwrap()
    else {
        panic!()
    };
    assert_eq!(shown.status, Status::Finished);
    assert!(matches!(
        c.request(Request::Experiment { id: "nope".into() }),
        Err(ClientError::Api(e)) if e.kind == ErrorKind::NotFound
    ));
    // Nothing runs any more.
    assert!(status(&d).experiment.is_none());
    server.shutdown();
    d.shutdown();
    eprintln!(
        "64 evaluations through the socket in {:.1} s",
        t0.elapsed().as_secs_f64()
    );
}

/// Injects one fault into each of the first evaluations, 0.3 s into the walk by simulated time
/// (planned before the experiment starts, so flat out and with no thread racing the loop): a
/// silent servo, overheating, a stalled IMU, a push that topples the robot, corrupted reply
/// bytes — each undone later in simulated time as the robot's own recovery would need.
#[test]
fn each_injected_fault_is_retried_or_scored_per_the_policy_and_nothing_is_lost() {
    let _one = one_at_a_time();
    let t0 = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let state_dir = dir.path().join("state");
    let d = start(&state_dir);
    // The walk starts 0.5 s (the settling) after the evaluation's reset.
    let into_walk = |s: f64| Duration::from_secs_f64(0.5 + s);
    let plan = d.sim_evaluation_faults().unwrap();
    plan.push(vec![
        (
            into_walk(0.3),
            Fault::Silence {
                id: 7,
                silent: true,
            },
        ),
        (
            into_walk(0.8),
            Fault::Silence {
                id: 7,
                silent: false,
            },
        ),
    ]);
    plan.push(vec![
        (
            into_walk(0.3),
            Fault::Overheat {
                joint: 4,
                temperature_c: 72.0,
            },
        ),
        // It cools (the daemon waits with torque off for the resume temperature).
        (
            into_walk(1.0),
            Fault::Overheat {
                joint: 4,
                temperature_c: 45.0,
            },
        ),
    ]);
    plan.push(vec![(
        into_walk(0.3),
        Fault::StallImu {
            duration: Duration::from_secs(1),
        },
    )]);
    plan.push(vec![(
        into_walk(0.3),
        Fault::PushTrunk {
            impulse_n_s: [60.0, 0.0, 0.0],
            angular_impulse_n_m_s: [0.0, 8.0, 0.0],
        },
    )]);
    plan.push(vec![
        (
            into_walk(0.3),
            Fault::RandomReplyCorruption {
                id: Some(3),
                seed: 7,
                drop_probability: 0.0,
                flip_probability: 0.5,
            },
        ),
        (
            into_walk(0.8),
            Fault::RandomReplyCorruption {
                id: Some(3),
                seed: 7,
                drop_probability: 0.0,
                flip_probability: 0.0,
            },
        ),
    ]);
    let mut events = d.service().subscribe();
    let config = experiment("faults", 8, 4, 3.0);
    let view = start_experiment(&d, &config);
    assert_eq!(view.evaluations, 0);
    // The robot is the experiment's: a walk is refused.
    assert!(matches!(
        d.service().handle(Request::Walk { complexity: 0.0, genotype: None, duration_s: 1.0 }),
        Err(e) if e.kind == ErrorKind::NotAllowed
    ));
    // Another experiment is refused while this one runs; the same one is followed.
    assert!(matches!(
        d.service().handle(Request::ExperimentStart { config: Box::new(experiment("other", 8, 4, 3.0)) }),
        Err(e) if e.kind == ErrorKind::NotAllowed
    ));
    assert_eq!(start_experiment(&d, &config).id, "faults");
    let mut seen: Vec<FaultKind> = Vec::new();
    let (view, reason) = drive(
        &d,
        &mut events,
        Duration::from_secs(600),
        |_| OperatorAction::Continue,
        |_, e| {
            if let Event::Fault {
                fault,
                evaluation_invalidated,
                detail,
                ..
            } = e
            {
                eprintln!("fault {fault:?} ({detail}), invalidated {evaluation_invalidated}");
                if *evaluation_invalidated {
                    seen.push(*fault);
                }
            }
        },
    );
    assert_eq!(reason, "finished", "{view:?}");
    assert_eq!(view.evaluations, 8);
    for want in [
        FaultKind::Communication,
        FaultKind::Overheated,
        FaultKind::ImuStale,
        FaultKind::Fall,
    ] {
        assert!(seen.contains(&want), "no {want:?} during a walk: {seen:?}");
    }
    let exp_dir = state_dir.join("faults");
    let lines = journal(&exp_dir);
    let faults: Vec<&serde_json::Value> = lines
        .iter()
        .filter(|l| l["event"] == "fault" && l["stage"] == "evaluate")
        .collect();
    let kinds: Vec<&str> = faults
        .iter()
        .map(|l| l["fault"]["fault"].as_str().unwrap())
        .collect();
    eprintln!("journaled faults: {kinds:?}");
    for want in ["comm_failure", "overheated", "imu_stale"] {
        assert!(kinds.contains(&want), "{kinds:?}");
    }
    assert!(
        kinds.iter().filter(|k| **k == "comm_failure").count() >= 2,
        "silence and corruption: {kinds:?}"
    );
    // The fall is scored, as the default policy says (the paper's fall fitness).
    assert!(
        lines
            .iter()
            .any(|l| l["event"] == "evaluation_result" && l["raw"]["fell"] == true),
        "no fall scored"
    );
    // Retried by the policy, and the overheating cooled down first.
    assert!(lines.iter().any(|l| l["event"] == "action"
        && l["stage"] == "fault"
        && l["action"] == "retry"
        && l["by"] == "policy"));
    assert!(lines.iter().any(|l| l["event"] == "maintenance"
        && l["action"] == "cool_down"
        && l["error"].is_null()));
    nothing_lost(&lines);
    let s = summary(&exp_dir);
    assert_eq!(s.evaluations, 8);
    d.shutdown();
    eprintln!("fault test in {:.1} s", t0.elapsed().as_secs_f64());
}

fn next_prompt_or_end(c: &mut Client) -> Result<Prompt, Box<(ExperimentView, String)>> {
    loop {
        match c.next_event(Duration::from_secs(120)).unwrap() {
            Some(Event::Prompt(p)) => return Ok(p),
            Some(Event::ExperimentEnded { view, reason }) => return Err(Box::new((*view, reason))),
            Some(_) => {}
            None => panic!("no event for 120 s"),
        }
    }
}

fn answer(c: &mut Client, action: OperatorAction) {
    c.request(Request::Operator {
        action,
        distance_m: None,
        prompt: None,
        origin: None,
    })
    .unwrap_or_else(|e| panic!("{action:?}: {e}"));
}

#[test]
fn a_scripted_operator_continues_retries_discards_and_aborts_then_the_experiment_resumes() {
    let _one = one_at_a_time();
    let t0 = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let state_dir = dir.path().join("state");
    let d = start(&state_dir);
    let socket = dir.path().join("dyret.sock");
    let server = spawn_server(&socket, d.service()).expect("socket");
    let mut c = Client::connect(&socket).unwrap();
    c.request(Request::Subscribe).unwrap();
    let config = experiment("flow", 8, 4, 2.0);
    // Invalid configurations are refused.
    let mut bad = config.clone();
    bad.evaluations = 6;
    assert!(matches!(
        c.request(Request::ExperimentStart { config: Box::new(bad) }),
        Err(ClientError::Api(e)) if e.kind == ErrorKind::InvalidArgument
    ));
    assert!(matches!(
        c.request(Request::Operator { action: OperatorAction::Continue, distance_m: None, prompt: None, origin: None }),
        Err(ClientError::Api(e)) if e.kind == ErrorKind::NotFound
    ));
    let Response::Experiment(v) = c
        .request(Request::ExperimentStart {
            config: Box::new(config.clone()),
        })
        .unwrap()
    else {
        panic!()
    };
    assert_eq!((v.evaluations, v.budget), (0, 8));
    let mut resets = 0;
    let mut afters = 0;
    let aborted = loop {
        let p = match next_prompt_or_end(&mut c) {
            Ok(p) => p,
            Err(end) => break *end,
        };
        // The status shows the running experiment and the prompt.
        let Response::Status(s) = c.request(Request::Status).unwrap() else {
            panic!()
        };
        assert_eq!(s.prompt.as_ref(), Some(&p));
        assert_eq!(s.experiment.as_ref().map(|e| e.id.as_str()), Some("flow"));
        let action = match p.kind {
            PromptKind::Reset => {
                resets += 1;
                match resets {
                    1 => OperatorAction::Retry,
                    2 => OperatorAction::Discard,
                    6 => OperatorAction::Abort,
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
            other => panic!(
                "unexpected prompt {other:?}: {}\n{:#?}",
                p.message,
                journal(&state_dir.join("flow"))
            ),
        };
        answer(&mut c, action);
    };
    let (view, reason) = aborted;
    assert_eq!(reason, "aborted");
    assert_eq!(view.status, Status::Aborted);
    // Resets 3, 4, 5 were walked: one retried after the walk, two kept.
    assert_eq!(view.evaluations, 2);
    assert_eq!(view.discarded, 1);
    assert_eq!(afters, 3);
    assert!(status(&d).experiment.is_none());
    // The same experiment_start resumes it; finish it with Enter everywhere.
    let Response::Experiment(v) = c
        .request(Request::ExperimentStart {
            config: Box::new(config.clone()),
        })
        .unwrap()
    else {
        panic!()
    };
    assert_eq!(v.evaluations, 2);
    let (view, reason) = loop {
        match next_prompt_or_end(&mut c) {
            Ok(p) => {
                assert!(matches!(
                    p.kind,
                    PromptKind::Reset | PromptKind::AfterEvaluation
                ));
                answer(&mut c, OperatorAction::Continue);
            }
            Err(end) => break *end,
        }
    };
    assert_eq!(reason, "finished");
    assert_eq!(view.evaluations, 8);
    assert_eq!(view.discarded, 1);
    let exp_dir = state_dir.join("flow");
    let lines = journal(&exp_dir);
    assert!(lines.iter().any(|l| l["event"] == "experiment_resumed"));
    nothing_lost(&lines);
    assert_eq!(summary(&exp_dir).evaluations, 8);
    server.shutdown();
    d.shutdown();
    eprintln!("operator flow in {:.1} s", t0.elapsed().as_secs_f64());
}

#[test]
fn daemon_shutdown_aborts_the_experiment_and_a_restarted_daemon_resumes_it() {
    let _one = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let state_dir: PathBuf = dir.path().join("state");
    let config = experiment("restart", 4, 4, 2.0);
    let d = start(&state_dir);
    let mut events = d.service().subscribe();
    start_experiment(&d, &config);
    // Keep two evaluations, then stop the daemon at the next prompt.
    let mut kept = 0;
    let end = Instant::now() + Duration::from_secs(300);
    loop {
        assert!(Instant::now() < end);
        match events.try_recv() {
            Ok(Event::Prompt(p)) => {
                if p.kind == PromptKind::AfterEvaluation {
                    kept += 1;
                }
                if kept > 2 {
                    break;
                }
                d.service()
                    .handle(Request::Operator {
                        action: OperatorAction::Continue,
                        distance_m: None,
                        prompt: Some(p.seq),
                        origin: None,
                    })
                    .unwrap();
            }
            Ok(_) => {}
            Err(TryRecvError::Empty) => std::thread::sleep(Duration::from_millis(2)),
            Err(e) => panic!("{e}"),
        }
    }
    d.shutdown();
    let shown = dyret::supervisor::show_experiment(&state_dir.join("restart")).unwrap();
    assert_eq!(shown.status, Status::Aborted);
    assert_eq!(shown.evaluations, 2);
    // Restarted: resumed where it stopped; stopped again, this time in the middle of a walk.
    let d = start(&state_dir);
    let mut events = d.service().subscribe();
    assert_eq!(start_experiment(&d, &config).evaluations, 2);
    let end = Instant::now() + Duration::from_secs(300);
    loop {
        assert!(Instant::now() < end);
        match events.try_recv() {
            Ok(Event::Prompt(p)) => {
                let action = OperatorAction::Continue;
                if p.kind == PromptKind::Reset {
                    d.service()
                        .handle(Request::Operator {
                            action,
                            distance_m: None,
                            prompt: Some(p.seq),
                            origin: None,
                        })
                        .unwrap();
                    // Into the walk.
                    while status(&d).walk.as_ref().is_none_or(|w| w.elapsed_s < 0.2) {
                        assert!(Instant::now() < end);
                        std::thread::sleep(Duration::from_millis(1));
                    }
                    break;
                }
                d.service()
                    .handle(Request::Operator {
                        action,
                        distance_m: None,
                        prompt: Some(p.seq),
                        origin: None,
                    })
                    .unwrap();
            }
            Ok(_) => {}
            Err(TryRecvError::Empty) => std::thread::sleep(Duration::from_millis(2)),
            Err(e) => panic!("{e}"),
        }
    }
    let t = Instant::now();
    d.shutdown();
    eprintln!(
        "shutdown during a walk took {:.2} s",
        t.elapsed().as_secs_f64()
    );
    let lines = journal(&state_dir.join("restart"));
    assert!(
        lines
            .iter()
            .any(|l| l["event"] == "fault" && l["fault"]["fault"] == "interrupted"),
        "the walk is journaled as interrupted"
    );
    assert_eq!(lines.last().unwrap()["action"], "abort");
    let d = start(&state_dir);
    let mut events = d.service().subscribe();
    start_experiment(&d, &config);
    let (view, reason) = drive(
        &d,
        &mut events,
        Duration::from_secs(300),
        |_| OperatorAction::Continue,
        |_, _| {},
    );
    assert_eq!(reason, "finished");
    assert_eq!(view.evaluations, 4);
    nothing_lost(&journal(&state_dir.join("restart")));
    d.shutdown();
}

#[test]
fn maintenance_actions_restart_servos_rehome_actuators_and_cool_down() {
    let _one = one_at_a_time();
    let t0 = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let state_dir = dir.path().join("state");
    let d = start(&state_dir);
    let mut events = d.service().subscribe();
    let config = experiment("maintenance", 4, 4, 2.0);
    start_experiment(&d, &config);
    let mut resets = 0;
    let mut fault_prompts = 0;
    let mut walks = 0;
    let (view, reason) = drive(
        &d,
        &mut events,
        Duration::from_secs(300),
        |p| match p.kind {
            PromptKind::Reset => {
                resets += 1;
                match resets {
                    1 => OperatorAction::RestartServos,
                    2 => OperatorAction::RehomeActuators,
                    3 => OperatorAction::CoolDown,
                    _ => OperatorAction::Continue,
                }
            }
            // A latched hardware alert survives the policy's retries; a reboot clears it.
            PromptKind::Fault => {
                fault_prompts += 1;
                if fault_prompts == 1 {
                    OperatorAction::RestartServos
                } else {
                    OperatorAction::Continue
                }
            }
            _ => OperatorAction::Continue,
        },
        |d, e| {
            if let Event::State {
                to: RobotState::Walking,
                reason,
                ..
            } = e
            {
                if reason == "evaluation" {
                    walks += 1;
                    if walks == 1 {
                        d.sim_robot()
                            .unwrap()
                            .inject(Fault::HardwareAlert { id: 5, bits: 0x20 })
                            .unwrap();
                    }
                }
            }
        },
    );
    assert_eq!(reason, "finished", "{view:?}");
    assert_eq!(view.evaluations, 4);
    assert!(fault_prompts >= 1, "the alert went to the operator");
    let lines = journal(&state_dir.join("maintenance"));
    for action in ["restart_servos", "rehome_actuators", "cool_down"] {
        assert!(
            lines.iter().any(|l| l["event"] == "maintenance"
                && l["action"] == action
                && l["error"].is_null()),
            "no successful {action}"
        );
    }
    nothing_lost(&lines);
    d.shutdown();
    eprintln!("maintenance in {:.1} s", t0.elapsed().as_secs_f64());
}

#[test]
fn with_the_operator_as_position_source_the_walk_runs_to_the_timeout_and_the_distance_is_asked() {
    let _one = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let state_dir = dir.path().join("state");
    let d = start(&state_dir);
    let mut events = d.service().subscribe();
    let mut config = experiment("by-hand", 4, 4, 1.0);
    config.position_source = dyret::supervisor::PositionSource::Operator;
    // A short distance the ground truth would reach: with the operator measuring, only the
    // timeout ends the walk.
    config.evaluation.distance_m = 0.01;
    start_experiment(&d, &config);
    let mut distance_prompts = 0;
    let (view, reason) = drive(
        &d,
        &mut events,
        Duration::from_secs(300),
        |p| {
            distance_prompts += usize::from(p.wants_distance);
            OperatorAction::Continue
        },
        |_, _| {},
    );
    assert_eq!(reason, "finished", "{view:?}");
    assert_eq!(view.evaluations, 4);
    let lines = journal(&state_dir.join("by-hand"));
    let results: Vec<_> = lines
        .iter()
        .filter(|l| l["event"] == "evaluation_result")
        .collect();
    assert_eq!(results.len(), 4);
    // A fall is scored without a distance (speed 0); every other walk asked for one.
    let falls = results.iter().filter(|r| r["raw"]["fell"] == true).count();
    assert_eq!(distance_prompts + falls, 4);
    for r in results.iter().filter(|r| r["raw"]["fell"] == false) {
        assert_eq!(r["raw"]["distance_m"], OPERATOR_DISTANCE_M, "{r}");
        let duration = r["raw"]["duration_s"].as_f64().unwrap();
        assert!(duration > 0.9, "the walk stopped at {duration} s: {r}");
    }
    d.shutdown();
}
