//! `dyret sim bench --json`: the fields parse and the default gait moves the robot forward.
//! Performance is reported by the bench, never asserted here.

use std::process::Command;

#[test]
fn sim_bench_json_reports_the_fields_and_the_robot_walks_forward() {
    let out = Command::new(env!("CARGO_BIN_EXE_dyret"))
        .args(["sim", "bench", "--seconds", "1", "--worlds", "2", "--json"])
        .output()
        .expect("run dyret sim bench");
    assert!(
        out.status.success(),
        "dyret sim bench failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8(out.stdout).expect("UTF-8 stdout");
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 1, "exactly one JSON line: {stdout}");
    let v: serde_json::Value = serde_json::from_str(lines[0]).expect("JSON");
    assert_eq!(v["worlds"].as_u64(), Some(2));
    assert_eq!(v["seconds"].as_f64(), Some(1.0));
    assert!(v["dt_ms"].as_f64().is_some_and(|d| d > 0.0));
    for field in [
        "real_time_factor",
        "real_time_factor_all_threads",
        "us_per_step",
        "us_per_tick",
    ] {
        let x = v[field].as_f64().unwrap_or_else(|| panic!("{field}: {v}"));
        assert!(x.is_finite() && x > 0.0, "{field} = {x}");
    }
    let distance = v["distance_m"].as_f64().expect("distance_m");
    assert!(distance > 0.02, "walked {distance} m forward in 1 s");
    assert_eq!(v["fallen"].as_bool(), Some(false));
    // Every world walks the same walk (deterministic).
    let all = v["distance_m_all_threads"]
        .as_array()
        .expect("per-world distances");
    assert_eq!(all.len(), 2);
    assert!(all.iter().all(|d| d.as_f64() == Some(distance)));
}

#[test]
fn sim_pty_still_needs_pty_or_bench() {
    let out = Command::new(env!("CARGO_BIN_EXE_dyret"))
        .args(["sim"])
        .output()
        .expect("run dyret sim");
    assert!(!out.status.success());
}
