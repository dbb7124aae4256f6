//! `dyret evolve --sim` through the binary: a small experiment on the simulated robot completes
//! with a summary, a rerun resumes without repeating evaluations, a run killed halfway resumes to
//! the end, and without `--sim` the command refuses clearly.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_dyret");
const ID: &str = "small";

fn evolve(out: &Path) -> Command {
    let mut cmd = Command::new(BIN);
    cmd.args([
        "evolve",
        "--sim",
        "--complexity",
        "0",
        "--evaluations",
        "16",
        "--timeout-s",
        "2",
        "--seed",
        "7",
        "--id",
        ID,
        "--out",
    ])
    .arg(out)
    .env_remove("RUST_BACKTRACE");
    cmd
}

fn count_events(out: &Path, event: &str) -> usize {
    let journal = std::fs::read_to_string(out.join(ID).join("journal.jsonl")).unwrap_or_default();
    let tag = format!("\"event\":\"{event}\"");
    journal.lines().filter(|l| l.contains(&tag)).count()
}

/// `evolve` in `out`, running until its journal holds `results` results (polled, bounded).
fn started_until(out: &Path, results: usize, stderr: Stdio) -> std::process::Child {
    let child = evolve(out)
        .stdout(Stdio::null())
        .stderr(stderr)
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    while count_events(out, "evaluation_result") < results && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(5));
    }
    child
}

fn summary(out: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(out.join(ID).join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("summary.json is JSON")
}

fn check_summary(s: &serde_json::Value) {
    assert_eq!(s["evaluations"], 16);
    let hv = s["hypervolume"].as_f64().expect("hypervolume");
    assert!(hv.is_finite() && hv >= 0.0, "hypervolume {hv}");
    let front = s["pareto_front"].as_array().expect("pareto_front");
    assert!(!front.is_empty());
    for m in front {
        assert!(m["speed_m_per_min"].as_f64().is_some_and(f64::is_finite));
        assert!(m["stability"]
            .as_f64()
            .is_some_and(|x| (-1.0..=0.0).contains(&x)));
    }
}

#[test]
fn a_small_experiment_completes_and_a_rerun_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path();
    let run = evolve(out).output().unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(stdout.contains("final hypervolume"), "{stdout}");
    assert!(stdout.contains("Pareto front"), "{stdout}");
    assert!(stdout.contains("summary.json"), "{stdout}");
    let first = summary(out);
    check_summary(&first);
    assert_eq!(count_events(out, "evaluation_started"), 16);

    // The same command again: nothing is re-evaluated, the result is the same.
    let again = evolve(out).output().unwrap();
    assert!(again.status.success());
    assert_eq!(count_events(out, "evaluation_started"), 16);
    assert_eq!(summary(out), first);

    let listed = Command::new(BIN)
        .args(["experiments", "--dir"])
        .arg(out)
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&listed.stdout).contains(ID));
    let shown = Command::new(BIN)
        .args(["experiment", "show", ID, "--json", "--dir"])
        .arg(out)
        .output()
        .unwrap();
    let view: serde_json::Value = serde_json::from_slice(&shown.stdout).unwrap();
    assert_eq!(view["status"], "finished");
}

#[test]
fn a_killed_run_resumes_to_the_same_result() {
    let reference = tempfile::tempdir().unwrap();
    assert!(evolve(reference.path()).output().unwrap().status.success());

    let dir = tempfile::tempdir().unwrap();
    let out = dir.path();
    let mut child = started_until(out, 5, Stdio::null());
    let _ = child.kill();
    let _ = child.wait();
    let kept = count_events(out, "evaluation_result");
    assert!(kept >= 5, "only {kept} evaluations before the kill");
    // Nothing runs it now: listed as interrupted, not running.
    let listed = Command::new(BIN)
        .args(["experiments", "--state-dir"])
        .arg(out)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&listed.stdout);
    assert!(text.contains(ID) && text.contains("interrupted"), "{text}");

    assert!(evolve(out).output().unwrap().status.success());
    assert_eq!(count_events(out, "evaluation_result"), 16, "none repeated");
    // Same seed, same deterministic simulation: the same result as the uninterrupted run.
    let (a, b) = (summary(out), summary(reference.path()));
    assert_eq!(a["hypervolume"], b["hypervolume"]);
    assert_eq!(a["pareto_front"], b["pareto_front"]);
}

#[test]
fn without_sim_a_missing_daemon_is_named() {
    let out = Command::new(BIN)
        .args([
            "evolve",
            "--complexity",
            "0.2",
            "--evaluations",
            "64",
            "--socket",
            "/nonexistent/dyret.sock",
        ])
        .env_remove("RUST_BACKTRACE")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("/nonexistent/dyret.sock") && err.contains("no socket there"),
        "{err}"
    );
    assert!(err.contains("add --sim"), "{err}");
    // The socket named once, with its own hint; the OS error not repeated as a cause.
    assert_eq!(err.matches("/nonexistent/dyret.sock").count(), 1, "{err}");
    assert_eq!(err.matches("No such file or directory").count(), 0, "{err}");
}

#[test]
fn ctrl_c_stops_at_the_next_evaluation_says_so_and_resumes_to_the_same_result() {
    let reference = tempfile::tempdir().unwrap();
    assert!(evolve(reference.path()).output().unwrap().status.success());

    let dir = tempfile::tempdir().unwrap();
    let out = dir.path();
    let child = started_until(out, 3, Stdio::piped());
    let sent = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let done = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&done.stderr);
    assert!(!done.status.success(), "{err}");
    assert!(
        err.contains("interrupted: experiment small stopped at")
            && err.contains("run the same command to resume it"),
        "{err}"
    );
    // The journal ended cleanly: an abort, so the listing says so.
    let journal = std::fs::read_to_string(out.join(ID).join("journal.jsonl")).unwrap();
    let aborts = journal
        .lines()
        .filter(|l| l.contains("\"event\":\"action\"") && l.contains("\"abort\""))
        .count();
    assert_eq!(aborts, 1, "one abort journaled");
    let listed = Command::new(BIN)
        .args(["experiments", "--state-dir"])
        .arg(out)
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&listed.stdout).contains("aborted"));

    let rerun = evolve(out).output().unwrap();
    assert!(rerun.status.success());
    assert_eq!(count_events(out, "evaluation_result"), 16, "none repeated");
    let (a, b) = (summary(out), summary(reference.path()));
    assert_eq!(a["hypervolume"], b["hypervolume"]);
    assert_eq!(a["pareto_front"], b["pareto_front"]);
    // A finished experiment run again says so instead of "0 evaluations in 0.0 s".
    let again = evolve(out).output().unwrap();
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(err.contains("finished earlier"), "{err}");
    assert!(!err.contains("0 evaluations in"), "{err}");
}
