//! `dyret sim bench --json` and `dyret sim fidelity --json`: the fields parse and the default
//! gait moves the robot forward. Performance and fidelity are reported by the tools, never
//! asserted here.

use std::process::Command;

#[test]
fn sim_bench_json_reports_the_fields_and_the_robot_walks_forward() {
    let out = Command::new(env!("CARGO_BIN_EXE_dyret"))
        .args([
            "sim",
            "bench",
            "--seconds",
            "1",
            "--worlds",
            "2",
            "--main-job-evaluations",
            "1",
            "--json",
        ])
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
        "evaluations_per_core_second",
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

#[test]
fn sim_fidelity_json_compares_each_step_with_the_reference() {
    let out = Command::new(env!("CARGO_BIN_EXE_dyret"))
        .args([
            "sim",
            "fidelity",
            "--gaits",
            "2",
            "--seconds",
            "1",
            "--reference-dt-ms",
            "1",
            "--dt-ms",
            "1,2.5",
            "--json",
        ])
        .output()
        .expect("run dyret sim fidelity");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let reference: Vec<f64> = v["reference_distances_m"]
        .as_array()
        .expect("reference distances")
        .iter()
        .filter_map(serde_json::Value::as_f64)
        .collect();
    assert_eq!(reference.len(), 2);
    let steps = v["steps"].as_array().expect("steps");
    assert_eq!(steps.len(), 2);
    // The reference's own step reproduces it exactly (the world is deterministic).
    let same: Vec<f64> = steps[0]["distances_m"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(serde_json::Value::as_f64)
        .collect();
    assert_eq!(same, reference);
    assert_eq!(steps[0]["max_error_pct"].as_f64(), Some(0.0), "{v}");
    assert_eq!(steps[1]["dt_ms"].as_f64(), Some(2.5));
    assert!(steps[1]["stiffest_p_settles"].is_boolean());
    let bad = Command::new(env!("CARGO_BIN_EXE_dyret"))
        .args(["sim", "fidelity", "--gaits", "0"])
        .output()
        .expect("runs");
    assert!(!bad.status.success());
}
