//! One controller on the robot and in simulation: the same experiment evaluated by the
//! in-process simulated evaluator (which steps the robot's control loop itself on simulated
//! time) and by the daemon on the simulated robot (the same loop on its own thread, flat out,
//! every reset prompt answered over the service after a wait of its own) writes byte-identical
//! sample files and the same fitness — the waits at the prompts, during which the daemon's
//! robot stands and its simulated time races on, leave nothing behind: every evaluation starts
//! from the canonical reset.

mod common;

use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Duration;

use dyret::config::DaemonConfig;
use dyret::daemon::api::{Request, Response, Service};
use dyret::daemon::control_loop::SimSpeed;
use dyret::daemon::Daemon;
use dyret::robot::Calibration;
use dyret::simulation::sim_evaluator::{SimEvaluator, SimEvaluatorConfig};
use dyret::supervisor::{
    AutomaticOperator, ExperimentConfig, OperatorAction, RunEnd, Status, Supervisor,
};

const COMPLEXITY: f64 = 0.2;

fn experiment() -> ExperimentConfig {
    let mut c = ExperimentConfig::new("one-controller", COMPLEXITY, 8, 3);
    c.population = Some(4);
    c
}

/// Every evaluation's sample file of the experiment in `dir`, by name.
fn sample_files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir.join("evaluations"))
        .expect("evaluations/")
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    files.sort();
    files
}

/// The journal's kept results: (candidate id, speed, stability), in order.
fn fitness(dir: &Path) -> Vec<(u64, f64, f64)> {
    std::fs::read_to_string(dir.join("journal.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|l| l["event"] == "evaluation_result")
        .map(|l| {
            (
                l["id"].as_u64().unwrap(),
                l["fitness"]["speed_m_per_min"].as_f64().unwrap(),
                l["fitness"]["stability"].as_f64().unwrap(),
            )
        })
        .collect()
}

fn in_process(state_dir: &Path) -> std::path::PathBuf {
    let mut supervisor = Supervisor::open_or_create(state_dir, experiment()).unwrap();
    let mut robot = SimEvaluator::new(SimEvaluatorConfig::new(COMPLEXITY, false)).unwrap();
    let mut operator = AutomaticOperator {
        on_fault: OperatorAction::Continue,
    };
    let end = supervisor.run(&mut robot, &mut operator).unwrap();
    assert!(matches!(end, RunEnd::Finished(_)), "{end:?}");
    supervisor.dir().to_path_buf()
}

fn through_the_daemon(state_dir: &Path) -> std::path::PathBuf {
    let mut config = DaemonConfig::default();
    config.paths.state_dir = state_dir.to_path_buf();
    let d = Daemon::start_sim(
        config,
        Calibration::nominal(),
        SimSpeed::Max,
        Arc::new(AtomicBool::new(false)),
    )
    .expect("start-up");
    let mut events = d.service().subscribe();
    match d
        .service()
        .handle(Request::ExperimentStart {
            config: Box::new(experiment()),
        })
        .unwrap()
    {
        Response::Experiment(_) => {}
        other => panic!("{other:?}"),
    }
    let mut prompts = 0u64;
    let (view, _) = common::daemon::drive(
        &d,
        &mut events,
        Duration::from_secs(600),
        |_| {
            // The operator takes a while, a different while each time: the daemon's simulated
            // robot stands meanwhile, its time racing on.
            prompts += 1;
            std::thread::sleep(Duration::from_millis(5 + 17 * (prompts % 4)));
            OperatorAction::Continue
        },
        |_, _| {},
    );
    assert_eq!(view.status, Status::Finished, "{view:?}");
    d.shutdown();
    state_dir.join(&view.id)
}

#[test]
fn the_daemon_and_the_in_process_evaluator_write_identical_samples_and_fitness() {
    let dir = tempfile::tempdir().unwrap();
    let a = in_process(&dir.path().join("in-process"));
    let b = through_the_daemon(&dir.path().join("daemon"));
    let (fa, fb) = (fitness(&a), fitness(&b));
    assert_eq!(fa.len(), 8, "{fa:?}");
    assert!(fa.iter().any(|f| f.1 > 0.0), "nothing walked: {fa:?}");
    assert_eq!(fa, fb, "fitness differs");
    let (sa, sb) = (sample_files(&a), sample_files(&b));
    assert_eq!(sa.len(), 8);
    assert_eq!(
        sa.iter().map(|f| &f.0).collect::<Vec<_>>(),
        sb.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    for ((name, x), (_, y)) in sa.iter().zip(&sb) {
        assert!(
            x == y,
            "sample file {name} differs ({} vs {} bytes)",
            x.len(),
            y.len()
        );
    }
}
