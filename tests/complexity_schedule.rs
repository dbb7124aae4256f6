//! Complexity schedules: every widening keeps each individual's gait (to the stated precision,
//! for every pair of complexities), the journal records each switch, and a run crashed or
//! killed with SIGKILL anywhere — just before a switch, just after it, at every single journal
//! write — resumes to the uninterrupted result bit for bit.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use dyret::evolution::PopulationRounding;
use dyret::gait::params::{ranges_at, GAIT_PARAMS, MORPHOLOGY_PARAMS};
use dyret::gait::{Complexity, GaitParams, Genotype};
use dyret::supervisor::fake::{crash_then_resume, ZdtEvaluator};
use dyret::supervisor::journal::{read_journal, Entry, JOURNAL_FILE, SUMMARY_FILE};
use dyret::supervisor::schedule::{stages, widenings};
use dyret::supervisor::{
    AutomaticOperator, ExperimentConfig, OperatorAction, RunEnd, ScheduleStep, Summary, Supervisor,
};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};

/// One unit in the last place of `x`'s magnitude.
fn ulp(x: f64) -> f64 {
    let x = x.abs();
    x.next_up() - x
}

/// The gait parameters of `genes` at `complexity`, by name.
fn phenotype(genes: &[f64], complexity: f64) -> serde_json::Map<String, serde_json::Value> {
    let genotype = Genotype::from_slice(genes).unwrap();
    let params = GaitParams::decode(&genotype, Complexity::new(complexity).unwrap());
    match params.phenotype_json() {
        serde_json::Value::Object(map) => map,
        other => panic!("phenotype is not an object: {other}"),
    }
}

/// Widens `genes` from `from` to `to` as an experiment's schedule does, and checks that every
/// parameter keeps its value to within one ulp of the new range's largest magnitude.
fn check_widening(genes: &[f64], from: f64, to: f64) -> Result<(), String> {
    let step = ScheduleStep {
        after_evaluations: 64,
        complexity: to,
    };
    let st = stages(from, &[step], None, PopulationRounding::Log2).unwrap();
    let [widening] = widenings(&st, genes.len() == 18).try_into().unwrap();
    let mut widened = genes.to_vec();
    widening.reexpress(&mut widened);
    if widened.iter().any(|g| !(0.0..=1.0).contains(g)) {
        return Err(format!("a gene left [0, 1]: {widened:?}"));
    }
    let before = phenotype(genes, from);
    let after = phenotype(&widened, to);
    let names = GAIT_PARAMS.iter().chain(&MORPHOLOGY_PARAMS).map(|p| p.name);
    assert_eq!(before.len(), genes.len());
    for (name, (lo, hi)) in names.zip(ranges_at(to, genes.len() == 18)) {
        let (v, w) = (
            before[name].as_f64().unwrap(),
            after[name].as_f64().unwrap(),
        );
        let bound = ulp(lo.abs().max(hi.abs()));
        if (w - v).abs() > bound {
            return Err(format!(
                "{name}: {v} at {from} became {w} at {to} (|Δ| {:e} > {bound:e})",
                (w - v).abs()
            ));
        }
    }
    Ok(())
}

#[test]
fn every_widening_between_tenths_keeps_every_gait() {
    // Every pair of the study's complexities (c ≤ c′), 500 random genotypes with morphology
    // each, and the genes on the range ends.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    for i in 0..=10 {
        for j in i..=10 {
            let (from, to) = (f64::from(i) / 10.0, f64::from(j) / 10.0);
            for k in 0..502 {
                let genes: Vec<f64> = match k {
                    0 => vec![0.0; 18],
                    1 => vec![1.0; 18],
                    _ => (0..18).map(|_| rng.random::<f64>()).collect(),
                };
                if let Err(e) = check_widening(&genes, from, to) {
                    panic!("{from} → {to}: {e}");
                }
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, .. ProptestConfig::default() })]
    #[test]
    fn any_widening_keeps_every_gait(
        from in 0.0f64..=1.0,
        widen in 0.0f64..=1.0,
        genes in proptest::collection::vec(0.0f64..=1.0, 18),
        morphology in any::<bool>(),
    ) {
        let to = (from + widen * (1.0 - from)).min(1.0);
        let genes = if morphology { genes } else { genes[..16].to_vec() };
        prop_assert_eq!(check_widening(&genes, from, to), Ok(()));
    }
}

fn auto() -> AutomaticOperator {
    AutomaticOperator {
        on_fault: OperatorAction::Retry,
    }
}

/// 0 % for two generations of 8, then 20 % (population 16) for two generations: 48
/// evaluations with a switch after the 16th.
fn scheduled(id: &str, seed: u64) -> ExperimentConfig {
    let mut config = ExperimentConfig::new(id, 0.0, 48, seed);
    config.set_complexity_schedule("0:0,16:0.2").unwrap();
    config.budgets = vec![16, 32];
    config
}

fn entries(dir: &Path) -> Vec<Entry> {
    read_journal(&dir.join(JOURNAL_FILE))
        .unwrap()
        .lines
        .into_iter()
        .map(|l| l.entry)
        .collect()
}

fn bits(s: &Summary) -> Vec<u64> {
    let mut v = vec![s.hypervolume.to_bits()];
    for m in &s.population {
        v.extend(m.genotype.iter().map(|g| g.to_bits()));
        v.extend([m.speed_m_per_min.to_bits(), m.stability.to_bits()]);
    }
    v.extend(s.generation_ends.iter().map(|g| g.hypervolume.to_bits()));
    v
}

/// An uninterrupted run of `config` under `root`: its summary and final engine state.
fn reference(root: &Path, config: &ExperimentConfig) -> (Summary, String, ZdtEvaluator) {
    let mut sup = Supervisor::create(root, config.clone()).unwrap();
    let mut robot = ZdtEvaluator::default();
    let RunEnd::Finished(summary) = sup.run(&mut robot, &mut auto()).unwrap() else {
        panic!("the reference run did not finish")
    };
    (summary, sup.engine().to_json().unwrap(), robot)
}

#[test]
fn a_schedule_switches_once_at_its_point_and_the_journal_records_it() {
    let tmp = tempfile::tempdir().unwrap();
    let config = scheduled("sched", 5);
    assert_eq!(config.generations().unwrap(), 4);
    let (summary, _, robot) = reference(tmp.path(), &config);
    assert_eq!(summary.evaluations, 48);
    assert_eq!(summary.generations, 4);
    assert_eq!(
        summary.population.len(),
        16,
        "the population grew to 20 %'s"
    );
    // The evaluator was told each generation's complexity before it.
    assert_eq!(robot.complexities, vec![0.0, 0.0, 0.2, 0.2]);
    let lines = entries(&tmp.path().join("sched"));
    let switches: Vec<(usize, &Entry)> = lines
        .iter()
        .enumerate()
        .filter(|(_, e)| matches!(e, Entry::ComplexityWidened { .. }))
        .collect();
    assert_eq!(switches.len(), 1);
    let (at, switch) = switches[0];
    assert_eq!(
        switch,
        &Entry::ComplexityWidened {
            stage: 1,
            evaluations: 16,
            complexity: 0.2,
            population: 16,
        }
    );
    assert!(
        matches!(&lines[at + 1], Entry::GenerationAsked { generation: 2, order, .. } if order.len() == 16),
        "the first generation after the switch has 16 children: {:?}",
        lines[at + 1]
    );
    // Budgets read along the run say which complexity their genes are read at.
    let read: Vec<(u64, Option<f64>)> = summary
        .budgets
        .iter()
        .map(|b| (b.evaluations, b.complexity))
        .collect();
    assert_eq!(
        read,
        vec![(16, Some(0.2)), (32, Some(0.2)), (48, Some(0.2))]
    );
}

#[test]
fn schedules_that_narrow_or_switch_mid_generation_are_refused() {
    use dyret::supervisor::config::ConfigError;
    use dyret::supervisor::schedule::ScheduleError;
    let mut c = scheduled("bad", 1);
    c.complexity = 0.1; // population 16: 16 still ends its first generation
    c.validate().unwrap();
    c.complexity = 0.3;
    assert!(
        matches!(
            c.validate(),
            Err(ConfigError::Schedule(ScheduleError::Order { .. }))
        ),
        "0.3 → 0.2 narrows: {:?}",
        c.validate()
    );
    let mut c = scheduled("bad", 1);
    c.complexity_schedule[0].after_evaluations = 12;
    c.budgets = vec![];
    assert!(
        matches!(
            c.validate(),
            Err(ConfigError::Schedule(ScheduleError::NotAGenerationEnd {
                after: 12,
                population: 8,
                ..
            }))
        ),
        "{:?}",
        c.validate()
    );
    let mut c = scheduled("bad", 1);
    c.budgets = vec![24];
    assert!(
        matches!(
            c.validate(),
            Err(ConfigError::Budget {
                budget: 24,
                population: 16,
                ..
            })
        ),
        "24 is not a generation end of population 16 from 16: {:?}",
        c.validate()
    );
}

/// A crash at every single journal write of a scheduled run — before, at and after its switch,
/// each leaving a different torn prefix — resumes to the uninterrupted result.
#[test]
fn a_crash_at_every_journal_write_across_a_switch_resumes_to_the_same_result() {
    let tmp = tempfile::tempdir().unwrap();
    let config = scheduled("every", 11);
    let (expected, engine, _) = reference(&tmp.path().join("ref"), &config);
    let writes = entries(&tmp.path().join("ref").join("every")).len() as u64 - 1;
    assert!(writes > 100, "{writes}");
    for k in 0..writes {
        let root = tmp.path().join(format!("crash-{k}"));
        // The fake's speed depends on the complexity it was told, so a resumed run that read
        // genes at the wrong stage would not end bit for bit as the reference.
        let mut robot = ZdtEvaluator::default();
        let (s, sup) = crash_then_resume(&root, &config, k, (k as usize * 41) % 250, &mut robot);
        let told = &robot.complexities;
        assert!(
            told.iter().all(|&c| c == 0.0 || c == 0.2),
            "crash at write {k}: told {told:?}"
        );
        assert_eq!(bits(&s), bits(&expected), "crash at write {k}");
        assert_eq!(
            sup.engine().to_json().unwrap(),
            engine,
            "crash at write {k}"
        );
        let switches = entries(&root.join("every"))
            .into_iter()
            .filter(|e| matches!(e, Entry::ComplexityWidened { .. }))
            .count();
        assert_eq!(switches, 1, "crash at write {k}: the switch journaled once");
        std::fs::remove_dir_all(&root).unwrap();
    }
}

fn journal_text(dir: &Path) -> String {
    std::fs::read_to_string(dir.join(JOURNAL_FILE)).unwrap_or_default()
}

fn count(text: &str, event: &str) -> usize {
    let tag = format!("\"event\":\"{event}\"");
    text.lines().filter(|l| l.contains(&tag)).count()
}

fn kept(text: &str) -> usize {
    text.lines()
        .filter(|l| l.contains("\"event\":\"action\"") && l.contains("\"stage\":\"result\""))
        .count()
}

fn child(state_dir: &Path) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_dyret-fake-experiment"))
        .args(["--id", "k9", "--evaluations", "48", "--seed", "13"])
        .args(["--complexity-schedule", "0:0,16:0.2", "--delay-ms", "150"])
        .arg("--state-dir")
        .arg(state_dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn dyret-fake-experiment")
}

/// Starts the child and SIGKILLs it as soon as `ready` holds for its journal (polled every
/// millisecond, for at most a minute). Returns the journal as the kill left it.
fn kill_when(state: &Path, ready: impl Fn(&str) -> bool) -> String {
    let dir = state.join("k9");
    let mut c = child(state);
    let started = Instant::now();
    while !ready(&journal_text(&dir)) {
        assert!(
            c.try_wait().unwrap().is_none(),
            "the child ended before the kill point"
        );
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "kill point never reached"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    c.kill().unwrap(); // SIGKILL
    c.wait().unwrap();
    journal_text(&dir)
}

#[test]
fn sigkill_just_before_and_just_after_a_switch_resumes_to_the_uninterrupted_result() {
    let tmp = tempfile::tempdir().unwrap();
    let mut config = ExperimentConfig::new("k9", 0.0, 48, 13);
    config.set_complexity_schedule("0:0,16:0.2").unwrap();
    let (expected, engine, _) = reference(&tmp.path().join("ref"), &config);

    let state = tmp.path().join("killed");
    // Just before: the 16th evaluation, the last of the stage, is walking (150 ms).
    let before = kill_when(&state, |j| {
        kept(j) == 15 && count(j, "evaluation_started") == 16
    });
    assert_eq!(
        count(&before, "complexity_widened"),
        0,
        "killed before the switch"
    );
    // Just after: the switch is journaled; the first wider generation has not been evaluated.
    let after = kill_when(&state, |j| count(j, "complexity_widened") == 1);
    assert!(
        kept(&after) <= 17,
        "killed right after the switch: {} kept",
        kept(&after)
    );
    // Then to the end.
    let out = child(&state).wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let printed: Summary = serde_json::from_slice(&out.stdout).unwrap();
    let dir = state.join("k9");
    let written: Summary =
        serde_json::from_slice(&std::fs::read(dir.join(SUMMARY_FILE)).unwrap()).unwrap();
    for got in [&printed, &written] {
        assert_eq!(bits(got), bits(&expected));
        assert_eq!(got.pareto_front, expected.pareto_front);
    }
    assert_eq!(
        Supervisor::resume(&dir)
            .unwrap()
            .engine()
            .to_json()
            .unwrap(),
        engine,
        "the whole engine state, RNG and schedule included"
    );
    let text = journal_text(&dir);
    assert_eq!(count(&text, "complexity_widened"), 1);
    assert_eq!(count(&text, "experiment_resumed"), 2);
}
