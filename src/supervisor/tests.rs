//! Supervisor tests against the deterministic fake robot.

use std::collections::VecDeque;
use std::fs;
use std::path::{Path, PathBuf};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::fake::{zdt_targets, ZdtEvaluator};
use super::journal::{read_journal, Decider, Entry, JournalError, Stage};
use super::*;
use crate::evolution::GaitFitness;

fn config(id: &str, evaluations: u64, seed: u64) -> ExperimentConfig {
    // Complexity 0: population 8, so 64 evaluations are the paper's 8 generations × 8.
    ExperimentConfig::new(id, 0.0, evaluations, seed)
}

fn auto() -> AutomaticOperator {
    AutomaticOperator {
        on_fault: OperatorAction::Retry,
    }
}

fn entries(dir: &Path) -> Vec<Entry> {
    read_journal(&dir.join(journal::JOURNAL_FILE))
        .unwrap()
        .lines
        .into_iter()
        .map(|l| l.entry)
        .collect()
}

fn count_actions(entries: &[Entry], stage: Stage, action: OperatorAction, by: Decider) -> usize {
    entries
        .iter()
        .filter(|e| {
            matches!(e, Entry::Action { stage: s, action: a, by: b, .. }
                if *s == stage && *a == action && *b == by)
        })
        .count()
}

/// An uninterrupted run: its summary and the engine's final state.
fn reference(root: &Path, cfg: &ExperimentConfig) -> (Summary, String) {
    let mut sup = Supervisor::create(root, cfg.clone()).unwrap();
    let end = sup.run(&mut ZdtEvaluator::default(), &mut auto()).unwrap();
    let RunEnd::Finished(summary) = end else {
        panic!("reference run did not finish: {end:?}")
    };
    (summary, sup.engine().to_json().unwrap())
}

fn bits(s: &Summary) -> Vec<u64> {
    let mut v = vec![s.hypervolume.to_bits()];
    for m in &s.population {
        v.extend(m.genotype.iter().map(|g| g.to_bits()));
        v.push(m.speed_m_per_min.to_bits());
        v.push(m.stability.to_bits());
    }
    v
}

#[test]
fn an_uninterrupted_run_completes_with_a_complete_journal() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config("plain", 64, 1);
    let (summary, _) = reference(tmp.path(), &cfg);
    assert_eq!(summary.evaluations, 64);
    assert_eq!(summary.generations, 8);
    assert_eq!(summary.population.len(), 8);
    assert_eq!(
        (summary.attempts, summary.discarded, summary.faults),
        (64, 0, 0)
    );
    assert!(summary.hypervolume > 0.0 && summary.hypervolume <= 10.0);
    assert!(!summary.pareto_front.is_empty());
    let dir = tmp.path().join("plain");
    let on_disk: Summary = journal::read_json(&dir.join(journal::SUMMARY_FILE)).unwrap();
    assert_eq!(on_disk, summary);
    let raw: serde_json::Value = journal::read_json(&dir.join(journal::SUMMARY_FILE)).unwrap();
    for key in ["evaluations", "hypervolume", "pareto_front"] {
        assert!(raw.get(key).is_some(), "summary.json lacks {key}");
    }
    let e = entries(&dir);
    assert!(matches!(
        e[0],
        Entry::ExperimentStarted { population: 8, .. }
    ));
    assert!(matches!(
        e.last(),
        Some(Entry::ExperimentFinished {
            evaluations: 64,
            ..
        })
    ));
    let asked = e
        .iter()
        .filter(|e| matches!(e, Entry::GenerationAsked { .. }))
        .count();
    assert_eq!(asked, 8);
    let results: Vec<&EvaluationRecord> = e
        .iter()
        .filter_map(|e| match e {
            Entry::EvaluationResult(r) => Some(r),
            _ => None,
        })
        .collect();
    assert_eq!(results.len(), 64);
    // The fitness the supervisor computed from the samples is the fake's target.
    for r in &results {
        let (speed, stability) = zdt_targets(&r.genotype);
        assert!((r.fitness.speed_m_per_min - speed).abs() < 1e-9);
        assert!((r.fitness.stability - stability).abs() < 1e-9);
        assert_eq!(r.raw.samples, 20);
        let samples = journal::read_samples(&dir.join(&r.raw.samples_file)).unwrap();
        assert_eq!(samples.len(), 20);
    }
    assert_eq!(
        fs::read_dir(dir.join(journal::EVALUATIONS_DIR))
            .unwrap()
            .count(),
        64
    );
    // Resuming a finished experiment changes nothing and rewrites a lost summary.
    fs::remove_file(dir.join(journal::SUMMARY_FILE)).unwrap();
    let mut again = Supervisor::resume(&dir).unwrap();
    let end = again
        .run(&mut ZdtEvaluator::default(), &mut auto())
        .unwrap();
    assert_eq!(end, RunEnd::Finished(summary.clone()));
    assert!(dir.join(journal::SUMMARY_FILE).exists());
    assert_eq!(entries(&dir).len(), e.len(), "nothing journaled");
}

/// THE key test: a run crashed at ≥ 20 random points (some mid-write, leaving a torn line; some
/// followed by cutting the journal at a random byte) and resumed each time ends bit for bit as
/// the uninterrupted run.
#[test]
fn killed_at_random_points_and_resumed_ends_bit_for_bit_as_uninterrupted() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config("kill", 64, 2026);
    let (reference_summary, reference_engine) = reference(&tmp.path().join("ref"), &cfg);

    let root = tmp.path().join("interrupted");
    let dir = root.join("kill");
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let (mut crashes, mut torn_writes, mut truncations) = (0, 0, 0);
    let mut first = true;
    let (summary, engine) = loop {
        let mut sup = if first {
            Supervisor::create(&root, cfg.clone()).unwrap()
        } else {
            Supervisor::resume(&dir).unwrap()
        };
        first = false;
        let torn = if rng.random_bool(0.5) {
            rng.random_range(1..400)
        } else {
            0
        };
        sup.journal_mut()
            .inject_crash(rng.random_range(0..20), torn);
        match sup.run(&mut ZdtEvaluator::default(), &mut auto()) {
            Ok(RunEnd::Finished(s)) => break (s, sup.engine().to_json().unwrap()),
            Err(SupervisorError::Journal(JournalError::InjectedCrash(_))) => {
                crashes += 1;
                torn_writes += usize::from(torn > 0);
            }
            other => panic!("unexpected end: {other:?}"),
        }
        drop(sup);
        if crashes % 4 == 0 {
            // A torn write somewhere: cut the file at a random byte.
            let path = dir.join(journal::JOURNAL_FILE);
            let len = fs::metadata(&path).unwrap().len();
            let cut = rng.random_range(len / 2..len.max(1));
            fs::OpenOptions::new()
                .write(true)
                .open(&path)
                .unwrap()
                .set_len(cut)
                .unwrap();
            truncations += 1;
        }
    };
    assert!(crashes >= 20, "only {crashes} crashes");
    assert!(
        torn_writes >= 5 && truncations >= 5,
        "{torn_writes} {truncations}"
    );
    assert_eq!(bits(&summary), bits(&reference_summary));
    assert_eq!(summary.hypervolume, reference_summary.hypervolume);
    assert_eq!(summary.population, reference_summary.population);
    assert_eq!(summary.pareto_front, reference_summary.pareto_front);
    assert_eq!(
        engine, reference_engine,
        "the whole engine state, RNG included"
    );

    // Nothing repeated: every result in the journal got exactly one decision, and exactly 64
    // were kept.
    let e = entries(&dir);
    assert_eq!(
        count_actions(
            &e,
            Stage::Result,
            OperatorAction::Continue,
            Decider::Operator
        ),
        64
    );
    let mut open_result = false;
    for entry in &e {
        match entry {
            Entry::EvaluationResult(_) => {
                assert!(!open_result, "a result left undecided before the next one");
                open_result = true;
            }
            Entry::Action {
                stage: Stage::Result,
                ..
            } => open_result = false,
            Entry::EvaluationStarted { .. } => assert!(!open_result, "a result was re-run"),
            _ => {}
        }
    }
    let resumed = e
        .iter()
        .filter(|e| matches!(e, Entry::ExperimentResumed { .. }))
        .count();
    assert!(resumed >= 20, "{resumed}");
}

/// A crash at every single journal write of a 16-evaluation run (two generations), each
/// leaving a different torn prefix, resumes to the uninterrupted result.
#[test]
fn a_crash_at_every_journal_write_resumes_to_the_same_result() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config("every", 16, 11);
    let (reference_summary, reference_engine) = reference(&tmp.path().join("ref"), &cfg);
    let writes = entries(&tmp.path().join("ref").join("every")).len() as u64 - 1;
    assert!(writes > 50, "{writes}");
    for k in 0..writes {
        let root = tmp.path().join(format!("crash-{k}"));
        let (s, sup) = super::fake::crash_then_resume(
            &root,
            &cfg,
            k,
            (k as usize * 37) % 300,
            &mut ZdtEvaluator::default(),
        );
        assert_eq!(bits(&s), bits(&reference_summary), "crash at write {k}");
        assert_eq!(
            sup.engine().to_json().unwrap(),
            reference_engine,
            "crash at write {k}"
        );
        fs::remove_dir_all(&root).unwrap();
    }
}

/// Answers prompts from scripts; afterwards `Continue` (and `Retry` for faults).
#[derive(Default)]
struct Scripted {
    resets: VecDeque<OperatorAction>,
    results: VecDeque<OperatorAction>,
    faults: VecDeque<OperatorAction>,
    paused: VecDeque<OperatorAction>,
    distance_m: Option<f64>,
    fault_prompts: Vec<EvalFault>,
}

impl Operator for Scripted {
    fn await_reset(&mut self, _ctx: &Context) -> OperatorAction {
        self.resets.pop_front().unwrap_or(OperatorAction::Continue)
    }
    fn after_evaluation(&mut self, _ctx: &Context, verdict: Verdict<'_>) -> OperatorAction {
        match verdict {
            Verdict::Evaluated(_) => self.results.pop_front().unwrap_or(OperatorAction::Continue),
            Verdict::Fault(f) => {
                self.fault_prompts.push(f.clone());
                self.faults.pop_front().unwrap_or(OperatorAction::Retry)
            }
        }
    }
    fn paused(&mut self, _ctx: &Context) -> OperatorAction {
        self.paused.pop_front().unwrap_or(OperatorAction::Resume)
    }
    fn distance_walked_m(&mut self, _ctx: &Context) -> Option<f64> {
        self.distance_m
    }
}

#[test]
fn operator_flow_continue_retry_discard_pause_cool_down_abort_then_resume() {
    use OperatorAction as A;
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config("flow", 16, 5);
    let (reference_summary, _) = reference(&tmp.path().join("ref"), &cfg);
    let root = tmp.path().join("runs");
    let dir = root.join("flow");
    let mut sup = Supervisor::create(&root, cfg).unwrap();
    let mut robot = ZdtEvaluator::default();
    let mut op = Scripted {
        resets: [
            A::Continue,
            A::Retry,
            A::Continue,
            A::Discard,
            A::Pause,
            A::Continue,
            A::CoolDown,
            A::RestartServos,
            A::RehomeActuators,
            A::Continue,
        ]
        .into(),
        results: [A::Continue, A::Retry, A::Discard, A::Continue, A::Abort].into(),
        paused: [A::Resume].into(),
        ..Scripted::default()
    };
    assert_eq!(sup.run(&mut robot, &mut op).unwrap(), RunEnd::Aborted);
    assert_eq!(sup.status(), Status::Aborted);
    assert!(op.resets.is_empty() && op.results.is_empty() && op.paused.is_empty());
    assert_eq!(robot.maintenance, ["cool_down", "restart_servos", "rehome"]);

    let e = entries(&dir);
    let op_count = |stage, action| count_actions(&e, stage, action, Decider::Operator);
    assert_eq!(op_count(Stage::Reset, A::Retry), 1);
    assert_eq!(op_count(Stage::Reset, A::Discard), 1);
    assert_eq!(op_count(Stage::Reset, A::Pause), 1);
    assert_eq!(op_count(Stage::Paused, A::Resume), 1);
    assert_eq!(op_count(Stage::Reset, A::CoolDown), 1);
    assert_eq!(op_count(Stage::Result, A::Continue), 2);
    assert_eq!(op_count(Stage::Result, A::Retry), 1);
    assert_eq!(op_count(Stage::Result, A::Discard), 1);
    assert_eq!(op_count(Stage::Result, A::Abort), 1);
    let maintenance = e
        .iter()
        .filter(|e| matches!(e, Entry::Maintenance { error: None, .. }))
        .count();
    assert_eq!(maintenance, 3);
    // Five results: two kept, one retried, one discarded, one awaiting a decision at the abort.
    let view = show_experiment(&dir).unwrap();
    assert_eq!(view.status, Status::Aborted);
    assert_eq!((view.evaluations, view.attempts, view.discarded), (2, 5, 2));
    let results_before = e
        .iter()
        .filter(|e| matches!(e, Entry::EvaluationResult(_)))
        .count();
    assert_eq!(results_before, 5);

    // Resume: the result pending at the abort is decided (kept), not evaluated again.
    drop(sup);
    let mut sup = Supervisor::resume(&dir).unwrap();
    let calls_before = robot.evaluate_calls;
    let RunEnd::Finished(summary) = sup.run(&mut robot, &mut auto()).unwrap() else {
        panic!("did not finish")
    };
    assert_eq!(robot.evaluate_calls - calls_before, 16 - 3);
    let e = entries(&dir);
    let after_abort = e
        .iter()
        .position(|e| {
            matches!(
                e,
                Entry::Action {
                    action: A::Abort,
                    ..
                }
            )
        })
        .unwrap();
    assert!(matches!(
        e[after_abort + 1],
        Entry::ExperimentResumed { .. }
    ));
    assert!(matches!(
        e[after_abort + 2],
        Entry::Action {
            stage: Stage::Result,
            action: A::Continue,
            ..
        }
    ));
    assert_eq!(summary.evaluations, 16);
    assert_eq!(summary.discarded, 2);
    // Discarded individuals are re-asked with the same genotype: nothing is lost, and the
    // result is the uninterrupted run's.
    assert_eq!(summary.population, reference_summary.population);
    assert_eq!(summary.hypervolume, reference_summary.hypervolume);
}

/// An operator choosing at random among all actions.
struct Chaos(ChaCha8Rng);

impl Chaos {
    fn pick(&mut self, usual: OperatorAction, others: &[OperatorAction]) -> OperatorAction {
        if self.0.random_bool(0.6) {
            usual
        } else {
            others[self.0.random_range(0..others.len())]
        }
    }
}

impl Operator for Chaos {
    fn await_reset(&mut self, _ctx: &Context) -> OperatorAction {
        use OperatorAction as A;
        let all = [
            A::Retry,
            A::Discard,
            A::Pause,
            A::CoolDown,
            A::RestartServos,
            A::RehomeActuators,
            A::Abort,
            A::Resume,
        ];
        self.pick(A::Continue, &all)
    }
    fn after_evaluation(&mut self, _ctx: &Context, verdict: Verdict<'_>) -> OperatorAction {
        use OperatorAction as A;
        let all = [A::Retry, A::Discard, A::Pause, A::CoolDown, A::Abort];
        match verdict {
            Verdict::Evaluated(_) => self.pick(A::Continue, &all),
            Verdict::Fault(_) => self.pick(A::Retry, &all),
        }
    }
    fn paused(&mut self, _ctx: &Context) -> OperatorAction {
        use OperatorAction as A;
        self.pick(A::Resume, &[A::CoolDown, A::Abort, A::Continue, A::Discard])
    }
}

/// Random operator actions, random faults, random crashes and resumes: the result is still the
/// uninterrupted run's, because it depends only on the configuration, the seed and the fitness.
#[test]
fn random_operators_faults_and_crashes_do_not_change_the_result() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config("chaos", 64, 77);
    let (reference_summary, _) = reference(&tmp.path().join("ref"), &cfg);
    let mut rng = ChaCha8Rng::seed_from_u64(1234);
    let mut sup = Supervisor::create(&tmp.path().join("runs"), cfg).unwrap();
    let dir = sup.dir().to_path_buf();
    let (mut crashes, mut aborts) = (0, 0);
    let summary = loop {
        sup.set_durability(Durability::ProcessCrash);
        sup.journal_mut()
            .inject_crash(rng.random_range(0..60), rng.random_range(0..200));
        let mut robot = ZdtEvaluator::default();
        for _ in 0..5 {
            let call = rng.random_range(0..40);
            robot.faults.insert(call, EvalFault::ImuStale);
            robot.short.insert(call + 1);
        }
        let mut op = Chaos(ChaCha8Rng::seed_from_u64(rng.random()));
        match sup.run(&mut robot, &mut op) {
            Ok(RunEnd::Finished(s)) => break s,
            Ok(RunEnd::Aborted) => aborts += 1,
            Err(SupervisorError::Journal(JournalError::InjectedCrash(_))) => crashes += 1,
            Err(e) => panic!("{e}"),
        }
        drop(sup);
        sup = Supervisor::resume(&dir).unwrap();
    };
    eprintln!(
        "{crashes} crashes, {aborts} aborts, {} discards, {} faults, {} attempts",
        summary.discarded, summary.faults, summary.attempts
    );
    assert!(
        crashes >= 10 && aborts >= 10,
        "{crashes} crashes, {aborts} aborts"
    );
    assert!(summary.discarded > 0 && summary.faults > 0);
    assert_eq!(summary.evaluations, 64);
    assert_eq!(bits(&summary), bits(&reference_summary));
}

#[test]
fn faults_are_retried_per_policy_then_put_to_the_operator() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config("faults", 16, 9);
    let (reference_summary, _) = reference(&tmp.path().join("ref"), &cfg);
    let comm = EvalFault::CommFailure {
        detail: "servo 4 timed out".into(),
    };
    let mut robot = ZdtEvaluator::default();
    robot.faults.insert(0, comm.clone());
    robot.faults.insert(1, comm.clone());
    robot.faults.insert(2, comm.clone()); // third in a row: the operator is asked
    robot.faults.insert(
        5,
        EvalFault::Overheated {
            joint: 7,
            temperature_c: 71.0,
        },
    );
    robot.faults.insert(8, EvalFault::EStop); // always asked
    robot.short.insert(10); // invalid fitness
    let mut op = Scripted {
        faults: [OperatorAction::Retry, OperatorAction::Continue].into(),
        ..Scripted::default()
    };
    let mut sup = Supervisor::create(&tmp.path().join("runs"), cfg).unwrap();
    let RunEnd::Finished(summary) = sup.run(&mut robot, &mut op).unwrap() else {
        panic!("did not finish")
    };
    assert_eq!(op.fault_prompts, vec![comm, EvalFault::EStop]);
    assert_eq!(
        robot.maintenance,
        ["cool_down"],
        "overheating cools down first"
    );
    let e = entries(sup.dir());
    let faults: Vec<&EvalFault> = e
        .iter()
        .filter_map(|e| match e {
            Entry::Fault { fault, .. } => Some(fault),
            _ => None,
        })
        .collect();
    assert_eq!(faults.len(), 6);
    assert!(matches!(faults[5], EvalFault::InvalidFitness { .. }));
    assert_eq!(
        count_actions(&e, Stage::Fault, OperatorAction::Retry, Decider::Policy),
        4
    );
    assert_eq!(
        count_actions(&e, Stage::Fault, OperatorAction::CoolDown, Decider::Policy),
        1
    );
    assert_eq!(
        count_actions(&e, Stage::Fault, OperatorAction::Retry, Decider::Operator)
            + count_actions(
                &e,
                Stage::Fault,
                OperatorAction::Continue,
                Decider::Operator
            ),
        2
    );
    assert_eq!((summary.evaluations, summary.faults), (16, 6));
    assert_eq!(summary.attempts, 22);
    // Faults never change the result.
    assert_eq!(summary.population, reference_summary.population);
}

#[test]
fn an_unfixable_fault_aborts_the_automatic_operator_and_resume_continues() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config("stuck", 8, 1);
    let mut robot = ZdtEvaluator::default();
    for call in 0..3 {
        robot
            .faults
            .insert(call, EvalFault::StuckActuator { actuator: 2 });
    }
    let mut sup = Supervisor::create(tmp.path(), cfg).unwrap();
    let end = sup
        .run(&mut robot, &mut AutomaticOperator::default())
        .unwrap();
    assert_eq!(end, RunEnd::Aborted);
    // Running again (the actuator repaired) continues.
    let end = sup
        .run(&mut robot, &mut AutomaticOperator::default())
        .unwrap();
    assert!(matches!(end, RunEnd::Finished(s) if s.evaluations == 8));
}

#[test]
fn falls_are_scored_as_in_the_paper_or_faults_by_policy() {
    let tmp = tempfile::tempdir().unwrap();
    let mut robot = ZdtEvaluator::default();
    robot.falls.insert(0);
    let mut sup = Supervisor::create(tmp.path(), config("fall", 8, 1)).unwrap();
    sup.run(&mut robot, &mut auto()).unwrap();
    let first = entries(sup.dir())
        .into_iter()
        .find_map(|e| match e {
            Entry::EvaluationResult(r) => Some(r),
            _ => None,
        })
        .unwrap();
    assert_eq!(first.fitness, GaitFitness::FALL);
    assert!(first.raw.fell);

    let mut cfg = config("fall-fault", 8, 1);
    cfg.retry.fall = FallPolicy::Fault;
    let mut robot = ZdtEvaluator::default();
    robot.falls.insert(0);
    robot.faults.insert(1, EvalFault::Fell);
    let mut sup = Supervisor::create(tmp.path(), cfg).unwrap();
    let RunEnd::Finished(s) = sup.run(&mut robot, &mut auto()).unwrap() else {
        panic!()
    };
    assert_eq!((s.faults, s.attempts), (2, 10));
}

#[test]
fn morphology_generations_are_ordered_by_leg_length_alternating() {
    let tmp = tempfile::tempdir().unwrap();
    let mut cfg = config("morph", 32, 4);
    cfg.morphology = true;
    let mut sup = Supervisor::create(tmp.path(), cfg).unwrap();
    sup.run(&mut ZdtEvaluator::default(), &mut auto()).unwrap();
    let e = entries(sup.dir());
    let mut generations = 0;
    let mut results = e.iter().filter_map(|e| match e {
        Entry::EvaluationResult(r) => Some(r),
        _ => None,
    });
    for entry in &e {
        if let Entry::GenerationAsked {
            generation, order, ..
        } = entry
        {
            let legs: Vec<f64> = order
                .iter()
                .map(|id| {
                    let r = results.next().unwrap();
                    assert_eq!(r.id, *id, "evaluated in the journaled order");
                    config::leg_extension_mm(&r.genotype, true).unwrap()
                })
                .collect();
            let ascending = legs.windows(2).all(|w| w[0] <= w[1]);
            let descending = legs.windows(2).all(|w| w[0] >= w[1]);
            assert!(
                if generation % 2 == 0 {
                    ascending
                } else {
                    descending
                },
                "generation {generation}: {legs:?}"
            );
            generations += 1;
        }
    }
    assert_eq!(generations, 4);
    assert_eq!(sup.engine().config().genotype_len, 18);
}

#[test]
fn operator_entered_distance_and_per_sample_positions_give_the_speed() {
    let tmp = tempfile::tempdir().unwrap();
    let duration_s = 19.0 * fake::SAMPLE_PERIOD_S;
    let first_result = |dir: &Path| {
        entries(dir)
            .into_iter()
            .find_map(|e| match e {
                Entry::EvaluationResult(r) => Some(r),
                _ => None,
            })
            .unwrap()
    };

    let mut cfg = config("by-hand", 8, 1);
    cfg.position_source = PositionSource::Operator;
    let mut sup = Supervisor::create(tmp.path(), cfg).unwrap();
    let mut op = Scripted {
        distance_m: Some(0.5),
        ..Scripted::default()
    };
    sup.run(&mut ZdtEvaluator::default(), &mut op).unwrap();
    let r = first_result(sup.dir());
    assert_eq!(r.raw.distance_m, 0.5);
    assert!((r.fitness.speed_m_per_min - 0.5 / duration_s * 60.0).abs() < 1e-9);

    let mut cfg = config("no-distance", 8, 1);
    cfg.position_source = PositionSource::Operator;
    let mut sup = Supervisor::create(tmp.path(), cfg).unwrap();
    let end = sup
        .run(
            &mut ZdtEvaluator::default(),
            &mut AutomaticOperator::default(),
        )
        .unwrap();
    assert_eq!(end, RunEnd::Aborted);
    assert!(entries(sup.dir()).iter().any(|e| matches!(
        e,
        Entry::Fault {
            fault: EvalFault::PositionUnavailable { .. },
            ..
        }
    )));

    // Motion capture's positions are in the samples, as the ground truth's: the same
    // distance from the same samples.
    let mut distances = Vec::new();
    for (id, source) in [
        ("truth", PositionSource::SimGroundTruth),
        ("mocap", PositionSource::MotionCapture),
    ] {
        let mut cfg = config(id, 8, 1);
        cfg.position_source = source;
        let mut sup = Supervisor::create(tmp.path(), cfg).unwrap();
        sup.run(&mut ZdtEvaluator::default(), &mut auto()).unwrap();
        distances.push(first_result(sup.dir()).raw.distance_m);
    }
    assert!(distances[0] != 0.0);
    assert_eq!(distances[0], distances[1]);
}

#[test]
fn listing_shows_progress_front_and_hypervolume() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path();
    assert!(list_experiments(&root.join("missing")).unwrap().is_empty());
    reference(root, &config("b-done", 16, 1));
    let mut sup = Supervisor::create(root, config("a-half", 16, 1)).unwrap();
    let mut op = Scripted {
        resets: std::iter::repeat_n(OperatorAction::Continue, 10)
            .chain([OperatorAction::Abort])
            .collect(),
        ..Scripted::default()
    };
    sup.run(&mut ZdtEvaluator::default(), &mut op).unwrap();
    fs::create_dir(root.join("not-an-experiment")).unwrap();
    let broken = root.join("c-broken");
    fs::create_dir(&broken).unwrap();
    fs::write(broken.join(journal::CONFIG_FILE), "{").unwrap();

    let list = list_experiments(root).unwrap();
    let names: Vec<PathBuf> = list.iter().map(|l| l.dir.clone()).collect();
    assert_eq!(
        names,
        ["a-half", "b-done", "c-broken"].map(|n| root.join(n))
    );
    let half = list[0].view.as_ref().unwrap();
    assert_eq!(
        (half.status, half.evaluations, half.budget),
        (Status::Aborted, 10, 16)
    );
    assert_eq!(half.generation, 1);
    assert!(half.hypervolume > 0.0 && !half.pareto_front.is_empty());
    let done = list[1].view.as_ref().unwrap();
    assert_eq!((done.status, done.evaluations), (Status::Finished, 16));
    assert!(matches!(
        list[2].view,
        Err(SupervisorError::Journal(JournalError::Json { .. }))
    ));
    assert_eq!(show_experiment(&root.join("a-half")).unwrap(), *half);
}

#[test]
fn damaged_journals_are_typed_errors_and_ids_are_checked() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path();
    let cfg = config("dmg", 16, 1);
    reference(root, &cfg);
    assert!(matches!(
        Supervisor::create(root, cfg.clone()),
        Err(SupervisorError::AlreadyExists(_))
    ));
    let mut other = cfg.clone();
    other.seed = 2;
    match Supervisor::open_or_create(root, other) {
        Err(e @ SupervisorError::ConfigMismatch { .. }) => {
            let text = e.to_string();
            assert!(
                text.contains("seed: 1 in the directory, 2 asked for"),
                "{text}"
            );
            assert!(text.contains("--id"), "{text}");
        }
        other => panic!("expected a configuration mismatch, got {other:?}"),
    }
    assert!(matches!(
        Supervisor::resume(&root.join("nothing")),
        Err(SupervisorError::NotAnExperiment(_))
    ));
    let dir = root.join("dmg");
    let path = dir.join(journal::JOURNAL_FILE);
    let good = fs::read_to_string(&path).unwrap();

    // Garbage in the middle: a typed error naming the file and the line.
    let mut lines: Vec<String> = good.lines().map(str::to_string).collect();
    lines[3] = "{\"seq\":3,".into();
    fs::write(&path, lines.join("\n") + "\n").unwrap();
    match Supervisor::resume(&dir) {
        Err(SupervisorError::Journal(JournalError::Corrupt { line, path: p, .. })) => {
            assert_eq!((line, p), (4, path.clone()));
        }
        other => panic!("{other:?}"),
    }

    // A valid line with a changed fitness: the next generation's record of the population (and
    // its engine snapshot) no longer matches.
    let mut lines: Vec<serde_json::Value> = good
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let i = lines
        .iter()
        .position(|l| l["event"] == "evaluation_result")
        .unwrap();
    lines[i]["fitness"]["speed_m_per_min"] = serde_json::json!(123.0);
    let text: String = lines.iter().map(|l| format!("{l}\n")).collect();
    fs::write(&path, text).unwrap();
    let err = Supervisor::resume(&dir).unwrap_err();
    assert!(
        matches!(&err, SupervisorError::Replay { reason, .. }
            if reason.contains("differs from the replayed population")),
        "{err}"
    );

    // An empty journal next to config.json (killed right after creating it) starts afresh.
    fs::write(&path, "").unwrap();
    let mut sup = Supervisor::resume(&dir).unwrap();
    assert!(matches!(
        sup.run(&mut ZdtEvaluator::default(), &mut auto()).unwrap(),
        RunEnd::Finished(_)
    ));
}

#[test]
fn evaluation_order_without_morphology_is_breeding_order() {
    let c = |id, legs: [f64; 2]| crate::evolution::Candidate {
        id,
        genotype: [vec![0.5; 16], legs.to_vec()].concat(),
    };
    let gen = [
        c(4, [1.0, 1.0]),
        c(5, [0.0, 0.0]),
        c(6, [0.2, 0.0]),
        c(7, [0.0, 0.2]),
    ];
    assert_eq!(evaluation_order(&gen, 0, false), [4, 5, 6, 7]);
    // Totals: 145, 0, 10, 19 mm.
    assert_eq!(evaluation_order(&gen, 0, true), [5, 6, 7, 4]);
    assert_eq!(evaluation_order(&gen, 1, true), [4, 7, 6, 5]);
}

#[test]
fn the_supervisor_can_move_to_the_daemon_thread() {
    fn send<T: Send>() {}
    send::<Supervisor>();
    send::<ExperimentView>();
}

/// The evaluation key (what seeds the simulator's randomness) moves on with a candidate's
/// finished attempts — a fault and its retry get different keys — but not with an attempt a
/// crash cut short: the attempt that replaces it after the resume has the lost attempt's key.
#[test]
fn a_fault_moves_the_evaluation_key_on_and_a_crash_does_not() {
    let tmp = tempfile::tempdir().unwrap();
    let mut robot = ZdtEvaluator::default();
    robot.faults.insert(0, EvalFault::ImuStale);
    let mut sup = Supervisor::create(tmp.path(), config("keys", 16, 5)).unwrap();
    let mut op = AutomaticOperator {
        on_fault: OperatorAction::Retry,
    };
    assert!(matches!(
        sup.run(&mut robot, &mut op).unwrap(),
        RunEnd::Finished(_)
    ));
    let first = robot.keys[0];
    assert_eq!(first.run_seed, 5);
    assert_eq!(first.try_no, 0);
    assert_eq!(
        robot.keys[1],
        EvaluationKey { try_no: 1, ..first },
        "the retry after the fault"
    );
    assert_eq!(robot.keys[2].try_no, 0, "the next candidate");
    assert_ne!(robot.keys[2].candidate, first.candidate);

    // A crash while the first attempt's result is written: on resume the attempt is journaled
    // as interrupted and evaluated again, with the same key.
    let tmp = tempfile::tempdir().unwrap();
    let mut robot = ZdtEvaluator::default();
    let mut sup = Supervisor::create(tmp.path(), config("crash", 16, 5)).unwrap();
    // Written so far: experiment_started. Then generation_asked, evaluation_started; the
    // third write (the result) fails.
    sup.journal_mut().inject_crash(2, 0);
    assert!(sup.run(&mut robot, &mut op).is_err());
    let dir = sup.dir().to_path_buf();
    drop(sup);
    let mut sup = Supervisor::resume(&dir).unwrap();
    assert!(matches!(
        sup.run(&mut robot, &mut op).unwrap(),
        RunEnd::Finished(_)
    ));
    // The lost attempt was evaluated, journaled as interrupted, and evaluated again.
    assert_eq!(robot.evaluate_calls, 17);
    assert!(entries(sup.dir()).iter().any(|e| matches!(
        e,
        Entry::Fault {
            fault: EvalFault::Interrupted,
            attempt: Some(0),
            ..
        }
    )));
    assert_eq!(robot.keys[0], robot.keys[1], "{:?}", &robot.keys[..3]);
    assert_eq!(robot.keys[0].try_no, 0);
}

/// The kept evaluations' genotypes, in journal order.
fn evaluated_genotypes(dir: &Path) -> Vec<Vec<u64>> {
    let e = entries(dir);
    let mut out = Vec::new();
    let mut pending = None;
    for entry in e {
        match entry {
            Entry::EvaluationResult(r) => pending = Some(r.genotype),
            Entry::Action {
                stage: Stage::Result,
                action: OperatorAction::Continue,
                ..
            } => {
                if let Some(g) = pending.take() {
                    out.push(g.iter().map(|x| x.to_bits()).collect());
                }
            }
            _ => {}
        }
    }
    out
}

#[test]
fn repeat_prone_operators_never_evaluate_a_genotype_twice_and_resume_exactly() {
    // A small per-gene probability with clamping: about a third of the children would be
    // unmutated copies. Crashes at every journal write resume to the uninterrupted result, so
    // the archive of bred genotypes is rebuilt exactly by the replay.
    let tmp = tempfile::tempdir().unwrap();
    let mut cfg = config("repeats", 32, 3);
    cfg.mutation = crate::evolution::MutationConfig {
        sigma: 1.0 / 6.0,
        gene_probability: 1.0 / 16.0,
        bounds: crate::evolution::Bounds::Clamp,
    };
    let (reference_summary, reference_engine) = reference(&tmp.path().join("ref"), &cfg);
    let ref_dir = tmp.path().join("ref").join("repeats");
    let genotypes = evaluated_genotypes(&ref_dir);
    assert_eq!(genotypes.len(), 32);
    let distinct: std::collections::HashSet<&Vec<u64>> = genotypes.iter().collect();
    assert_eq!(distinct.len(), 32, "a genotype was evaluated twice");
    let redrawn = Supervisor::resume(&ref_dir).unwrap().engine().redrawn();
    assert!(redrawn > 0, "the operators bred no repeat to redraw");
    let writes = entries(&ref_dir).len() as u64 - 1;
    for k in (0..writes).step_by(3) {
        let root = tmp.path().join(format!("crash-{k}"));
        let (s, sup) = super::fake::crash_then_resume(
            &root,
            &cfg,
            k,
            (k as usize * 53) % 200,
            &mut ZdtEvaluator::default(),
        );
        assert_eq!(bits(&s), bits(&reference_summary), "crash at write {k}");
        assert_eq!(sup.engine().to_json().unwrap(), reference_engine);
        assert_eq!(sup.engine().redrawn(), redrawn, "crash at write {k}");
        fs::remove_dir_all(&root).unwrap();
    }
}

#[test]
fn budgets_read_along_a_run_are_the_shorter_runs_results() {
    // One run of 64 read at 16 and 32 records what runs of 16 and 32 evaluations end with.
    let tmp = tempfile::tempdir().unwrap();
    let mut long = config("long", 64, 21);
    long.budgets = vec![16, 32];
    let (summary, _) = reference(tmp.path(), &long);
    let at: Vec<u64> = summary.budgets.iter().map(|b| b.evaluations).collect();
    assert_eq!(at, vec![16, 32, 64]);
    assert_eq!(summary.generation_ends.len(), 8);
    assert_eq!(summary.budgets[2].hypervolume, summary.hypervolume);
    for (i, budget) in [16u64, 32].into_iter().enumerate() {
        let (short, _) = reference(tmp.path(), &config(&format!("short{budget}"), budget, 21));
        let read = &summary.budgets[i];
        assert_eq!(read.hypervolume.to_bits(), short.hypervolume.to_bits());
        assert_eq!(read.pareto_front, short.pareto_front);
        assert_eq!(read.generations, short.generations);
        let end = summary.generation_ends[(budget / 8 - 1) as usize];
        assert_eq!(
            (end.evaluations, end.hypervolume),
            (budget, short.hypervolume)
        );
    }
    // The journal records every generation's end with the next generation's ask.
    let recorded = entries(&tmp.path().join("long"))
        .into_iter()
        .filter(|e| {
            matches!(
                e,
                Entry::GenerationAsked {
                    completed: Some(_),
                    ..
                }
            )
        })
        .count();
    assert_eq!(recorded, 7, "generations 1-7 are asked after one ended");
}

#[test]
fn an_experiment_written_before_unique_genotypes_resumes_with_the_same_command() {
    // Its config.json has no `unique_genotypes` (it ran without the rule); today's command asks
    // for the rule by default and still resumes it, as it ran. Any other difference is refused.
    let tmp = tempfile::tempdir().unwrap();
    let mut old = config("old", 16, 4);
    old.unique_genotypes = false;
    drop(Supervisor::create(tmp.path(), old).unwrap());
    let path = tmp.path().join("old").join(journal::CONFIG_FILE);
    let mut raw: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(&path).unwrap()).unwrap();
    raw.as_object_mut().unwrap().remove("unique_genotypes");
    fs::write(&path, serde_json::to_vec(&raw).unwrap()).unwrap();
    let sup = Supervisor::open_or_create(tmp.path(), config("old", 16, 4)).unwrap();
    assert!(!sup.config().unique_genotypes);
    drop(sup);
    assert!(matches!(
        Supervisor::open_or_create(tmp.path(), config("old", 16, 5)),
        Err(SupervisorError::ConfigMismatch { .. })
    ));
}
