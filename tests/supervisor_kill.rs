//! kill -9 at random moments: `dyret-fake-experiment` is killed with SIGKILL ≥ 20 times and
//! restarted until it finishes; the result must be bit for bit that of an uninterrupted run.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use dyret::supervisor::fake::ZdtEvaluator;
use dyret::supervisor::journal::{read_journal, Entry, JOURNAL_FILE, SUMMARY_FILE};
use dyret::supervisor::{
    AutomaticOperator, ExperimentConfig, OperatorAction, RunEnd, Summary, Supervisor,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const SEED: u64 = 31;

fn journal_len(path: &Path) -> u64 {
    std::fs::metadata(path).map(|m| m.len()).unwrap_or(0)
}

fn child(state_dir: &Path) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_dyret-fake-experiment"))
        .args(["--id", "k9", "--evaluations", "64"])
        .args([
            "--seed",
            &SEED.to_string(),
            "--delay-ms",
            "40",
            "--state-dir",
        ])
        .arg(state_dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn dyret")
}

#[test]
fn twenty_kill_9s_at_random_moments_end_as_the_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    // The same experiment, uninterrupted, in this process.
    let config = ExperimentConfig::new("k9", 0.0, 64, SEED);
    let mut reference = Supervisor::create(&tmp.path().join("ref"), config).unwrap();
    let mut auto = AutomaticOperator {
        on_fault: OperatorAction::Retry,
    };
    let RunEnd::Finished(expected) = reference
        .run(&mut ZdtEvaluator::default(), &mut auto)
        .unwrap()
    else {
        panic!("reference run did not finish")
    };

    let state = tmp.path().join("killed");
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut kills = 0;
    let stdout = loop {
        let journal = state.join("k9").join(JOURNAL_FILE);
        let before = journal_len(&journal);
        let mut c = child(&state);
        if kills < 20 {
            // Wait until the child is at work (it journals when it opens the experiment), so
            // that a slow start on a busy machine cannot make every kill miss; then kill at a
            // random moment.
            let started = Instant::now();
            while journal_len(&journal) <= before
                && c.try_wait().unwrap().is_none()
                && started.elapsed() < Duration::from_secs(20)
            {
                std::thread::sleep(Duration::from_millis(1));
            }
            // At most 100 ms of work per child: 20 children cannot finish the 64 × 40 ms.
            std::thread::sleep(Duration::from_millis(rng.random_range(0..100)));
            if c.try_wait().unwrap().is_none() {
                c.kill().unwrap(); // SIGKILL
                c.wait().unwrap();
                kills += 1;
                continue;
            }
        }
        let out = c.wait_with_output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        break String::from_utf8(out.stdout).unwrap();
    };
    assert!(kills >= 20);

    let printed: Summary = serde_json::from_str(stdout.trim()).unwrap();
    let dir = state.join("k9");
    let written: Summary =
        serde_json::from_slice(&std::fs::read(dir.join(SUMMARY_FILE)).unwrap()).unwrap();
    for got in [&printed, &written] {
        assert_eq!(got.hypervolume.to_bits(), expected.hypervolume.to_bits());
        assert_eq!(got.population, expected.population);
        assert_eq!(got.pareto_front, expected.pareto_front);
        assert_eq!(got.evaluations, 64);
    }
    let resumed = Supervisor::resume(&dir).unwrap();
    assert_eq!(
        resumed.engine().to_json().unwrap(),
        reference.engine().to_json().unwrap(),
        "the whole engine state, RNG included"
    );
    let lines = read_journal(&dir.join(JOURNAL_FILE)).unwrap().lines;
    let resumes = lines
        .iter()
        .filter(|l| matches!(l.entry, Entry::ExperimentResumed { .. }))
        .count();
    let interrupted = lines
        .iter()
        .filter(|l| matches!(l.entry, Entry::Fault { .. }))
        .count();
    eprintln!("{kills} kills, {resumes} resumes, {interrupted} interrupted evaluations");
    assert!(resumes >= 15, "the kills must hit a running experiment");
}
