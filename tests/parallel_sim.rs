//! [`ParallelSimEvaluator`] under the supervisor gives the journal of the sequential
//! [`SimEvaluator`] (bit for bit, except the wall-clock fields), for one thread and for two,
//! and serves every evaluation from its cache.

use std::path::Path;

use dyret::simulation::parallel_evaluator::ParallelSimEvaluator;
use dyret::simulation::sim_evaluator::{SimEvaluator, SimEvaluatorConfig};
use dyret::supervisor::{
    AutomaticOperator, Durability, Evaluator, ExperimentConfig, OperatorAction, RunEnd, Supervisor,
};

const ID: &str = "par";

fn run(dir: &Path, evaluator: &mut dyn Evaluator) -> Vec<serde_json::Value> {
    let mut config = ExperimentConfig::new(ID, 0.0, 16, 11);
    config.evaluation.timeout_s = 1.0;
    let mut sup = Supervisor::create(dir, config).unwrap();
    sup.set_durability(Durability::ProcessCrash);
    let mut op = AutomaticOperator {
        on_fault: OperatorAction::Retry,
    };
    assert!(matches!(
        sup.run(evaluator, &mut op).unwrap(),
        RunEnd::Finished(_)
    ));
    let text = std::fs::read_to_string(dir.join(ID).join("journal.jsonl")).unwrap();
    text.lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            let o = v.as_object_mut().unwrap();
            o.remove("at_unix_ms");
            o.remove("timings");
            v
        })
        .collect()
}

#[test]
fn parallel_evaluation_journals_exactly_what_sequential_evaluation_does() {
    let tmp = tempfile::tempdir().unwrap();
    let config = SimEvaluatorConfig::new(0.0, false);
    let mut sequential = SimEvaluator::new(config.clone()).unwrap();
    let expected = run(&tmp.path().join("seq"), &mut sequential);
    assert!(expected.len() > 16 * 3);
    for threads in [1, 2] {
        let mut parallel = ParallelSimEvaluator::new(config.clone(), threads).unwrap();
        let got = run(&tmp.path().join(format!("par{threads}")), &mut parallel);
        assert_eq!(got, expected, "{threads} threads");
        let stats = parallel.stats();
        assert_eq!((stats.precomputed, stats.hits, stats.misses), (16, 16, 0));
    }
}

/// With the simulator's randomness on (start-pose jitter), every evaluation is seeded by its
/// key (run seed, candidate, try): the parallel evaluator still journals exactly what the
/// sequential one does, and the jitter differs from evaluation to evaluation.
#[test]
fn keyed_randomness_gives_the_same_journal_for_any_thread_count() {
    let tmp = tempfile::tempdir().unwrap();
    let mut config = SimEvaluatorConfig::new(0.0, false);
    config.world.start_jitter_rad = 0.03;
    let mut sequential = SimEvaluator::new(config.clone()).unwrap();
    let expected = run(&tmp.path().join("seq"), &mut sequential);
    for threads in [1, 2] {
        let mut parallel = ParallelSimEvaluator::new(config.clone(), threads).unwrap();
        let got = run(&tmp.path().join(format!("par{threads}")), &mut parallel);
        assert_eq!(got, expected, "{threads} threads");
        assert_eq!(parallel.stats().misses, 0);
    }
    // Without jitter, and with it: the results differ (the jitter is applied), and so do the
    // start poses of two evaluations (it is drawn per evaluation, not once for the run).
    let plain = run(
        &tmp.path().join("plain"),
        &mut SimEvaluator::new(SimEvaluatorConfig::new(0.0, false)).unwrap(),
    );
    let fitness = |j: &[serde_json::Value]| -> Vec<serde_json::Value> {
        j.iter()
            .filter(|e| e["event"] == "evaluation_result")
            .map(|e| e["fitness"].clone())
            .collect()
    };
    assert_ne!(fitness(&expected), fitness(&plain));
    let start_poses: Vec<String> = (0..2)
        .map(|attempt| {
            let file = tmp
                .path()
                .join("seq")
                .join(ID)
                .join(format!("evaluations/{attempt:05}.jsonl"));
            let first = std::fs::read_to_string(file).unwrap();
            let v: serde_json::Value = serde_json::from_str(first.lines().next().unwrap()).unwrap();
            v["joint_position_rad"].to_string()
        })
        .collect();
    assert_ne!(start_poses[0], start_poses[1]);
}

#[test]
fn the_same_key_gives_the_same_evaluation_and_another_key_another() {
    use dyret::supervisor::{EvalSpec, EvaluationKey};
    let mut config = SimEvaluatorConfig::new(0.0, false);
    config.world.start_jitter_rad = 0.03;
    let mut sim = SimEvaluator::new(config).unwrap();
    let spec = EvalSpec {
        distance_m: 10.0,
        timeout_s: 1.0,
    };
    let genotype = [0.5; 16];
    let mut first_pose = |candidate: u64, try_no: u32| {
        sim.set_key(EvaluationKey {
            run_seed: 1,
            candidate,
            try_no,
        });
        sim.prepare(&genotype, &spec).unwrap();
        let out = sim.evaluate(&genotype, &spec).unwrap();
        out.samples[0].joint_position_rad
    };
    let a = first_pose(3, 0);
    assert_eq!(first_pose(3, 0), a, "the same key");
    assert_ne!(first_pose(3, 1), a, "another try");
    assert_ne!(first_pose(4, 0), a, "another candidate");
}
