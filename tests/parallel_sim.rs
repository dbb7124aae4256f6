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
