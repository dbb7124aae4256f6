//! `dyret grid --slurm --submit` on a real single-node SLURM cluster (Debian's slurm-wlm with
//! munge, started by `scripts/slurm-single-node.sh start`, which `.ci/run` calls and which sets
//! `DYRET_SLURM_TEST=1` for this test). A grid of 2 complexities × 2 runs × 128 evaluations run
//! as array tasks, one of them cancelled mid-run with `scancel` and the grid re-submitted, ends
//! with summaries bit-identical to the same grid run locally; `dyret grid status` shows the
//! cancelled cell as failed before the re-submission and done after.
//!
//! Without `DYRET_SLURM_TEST=1` (no cluster on this machine) the test says so and passes.

use std::path::Path;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_dyret");

fn dyret(args: &[&str], dir: &Path, extra: &[&str]) -> Output {
    let out = Command::new(BIN)
        .args(args)
        .arg("--state-dir")
        .arg(dir)
        .args(extra)
        .env_remove("RUST_BACKTRACE")
        .output()
        .expect("run dyret");
    assert!(
        out.status.success(),
        "dyret {args:?} failed: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

const GRID: &[&str] = &[
    "grid",
    "--complexities",
    "0,0.2",
    "--budgets",
    "64,128",
    "--runs",
    "2",
    "--seed",
    "7",
    "--timeout-s",
    "2",
    "--no-progress",
];

fn submit(dir: &Path) -> String {
    let out = dyret(GRID, dir, &["--slurm", "--submit", "--cpus-per-task", "1"]);
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    let job = text.lines().last().unwrap_or("").trim().to_string();
    assert!(
        !job.is_empty() && job.chars().all(|c| c.is_ascii_digit()),
        "no job id in {text:?}"
    );
    job
}

fn squeue_has(job: &str) -> bool {
    let out = Command::new("squeue")
        .args(["-h", "-j", job, "-o", "%i"])
        .output()
        .expect("squeue");
    !String::from_utf8_lossy(&out.stdout).trim().is_empty()
}

/// Polls `done` every 20 ms for at most `limit`.
fn wait_for(what: &str, limit: Duration, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(start.elapsed() < limit, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn states(dir: &Path) -> Vec<(String, String)> {
    let out = Command::new(BIN)
        .args(["grid", "status"])
        .arg(dir)
        .arg("--json")
        .output()
        .expect("grid status");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).expect("status line");
            (
                v["id"].as_str().unwrap().to_string(),
                v["state"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

#[test]
fn a_grid_on_slurm_with_a_cancelled_task_resubmitted_equals_the_local_grid() {
    if std::env::var("DYRET_SLURM_TEST").as_deref() != Ok("1") {
        eprintln!(
            "skipped: no SLURM cluster here (scripts/slurm-single-node.sh start, then \
             DYRET_SLURM_TEST=1)"
        );
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let (local, cluster) = (tmp.path().join("local"), tmp.path().join("cluster"));
    dyret(GRID, &local, &[]);

    let first = submit(&cluster);
    // Cancel the last cell's task once it is part-way through its journal.
    let victim = "c0.2-r1-t2";
    let journal = cluster.join(victim).join("journal.jsonl");
    wait_for(
        "the last cell to be part-way",
        Duration::from_secs(300),
        || {
            std::fs::read_to_string(&journal)
                .map(|t| t.lines().count() >= 60)
                .unwrap_or(false)
        },
    );
    assert!(
        !cluster.join(victim).join("summary.json").exists(),
        "the cell finished before it could be cancelled"
    );
    let index = states(&cluster)
        .iter()
        .position(|(id, _)| id == victim)
        .unwrap();
    let status = Command::new("scancel")
        .arg(format!("{first}_{index}"))
        .status()
        .unwrap();
    assert!(status.success());
    wait_for(
        "the first job to leave the queue",
        Duration::from_secs(300),
        || !squeue_has(&first),
    );
    assert!(
        !cluster.join(victim).join("summary.json").exists(),
        "the cell finished before it was cancelled"
    );
    let before = states(&cluster);
    for (id, state) in &before {
        let want = if id == victim { "failed" } else { "done" };
        assert_eq!(state, want, "{id} before the re-submission: {before:?}");
    }
    let outcomes = std::fs::read_to_string(
        cluster
            .join("slurm")
            .join("cells")
            .join(format!("{victim}.jsonl")),
    )
    .unwrap();
    assert!(outcomes.contains("\"terminated\""), "{outcomes}");

    let second = submit(&cluster);
    assert_ne!(first, second);
    wait_for(
        "the re-submission to finish",
        Duration::from_secs(300),
        || !squeue_has(&second),
    );
    let after = states(&cluster);
    assert!(after.iter().all(|(_, s)| s == "done"), "{after:?}");
    // The cancelled cell resumed from its journal rather than starting over.
    let text = std::fs::read_to_string(&journal).unwrap();
    assert_eq!(text.matches("\"event\":\"experiment_resumed\"").count(), 1);

    for (id, _) in &after {
        let a = std::fs::read(local.join(id).join("summary.json")).unwrap();
        let b = std::fs::read(cluster.join(id).join("summary.json")).unwrap();
        assert!(
            a == b,
            "{id}: the cluster's summary differs from the local one"
        );
    }
}
