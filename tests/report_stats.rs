//! The report's statistics against reference values SciPy computed
//! (`python3 scripts/stats-reference.py > tests/data/stats-reference.json`).

use dyret::report::stats::{
    friedman, kruskal_wallis, mann_whitney_u, t975, wilcoxon_signed_rank, Test,
};
use serde_json::Value;

fn reference() -> Value {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/stats-reference.json"
    ))
    .unwrap();
    serde_json::from_str(&text).unwrap()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn close(what: &str, got: f64, want: f64) {
    let tolerance = 1e-9 * want.abs().max(1e-3);
    assert!(
        (got - want).abs() <= tolerance,
        "{what}: {got} against SciPy's {want}"
    );
}

fn check(what: &str, got: Option<Test>, case: &Value) {
    let got = got.unwrap_or_else(|| panic!("{what}: no result"));
    close(
        &format!("{what} statistic"),
        got.statistic,
        case["statistic"].as_f64().unwrap(),
    );
    close(
        &format!("{what} p-value"),
        got.p_value,
        case["p_value"].as_f64().unwrap(),
    );
}

#[test]
fn kruskal_wallis_matches_scipy() {
    let r = reference();
    for (i, case) in r["kruskal"].as_array().unwrap().iter().enumerate() {
        let groups: Vec<Vec<f64>> = case["groups"]
            .as_array()
            .unwrap()
            .iter()
            .map(floats)
            .collect();
        check(&format!("kruskal case {i}"), kruskal_wallis(&groups), case);
    }
}

#[test]
fn friedman_matches_scipy() {
    let r = reference();
    for (i, case) in r["friedman"].as_array().unwrap().iter().enumerate() {
        let blocks: Vec<Vec<f64>> = case["blocks"]
            .as_array()
            .unwrap()
            .iter()
            .map(floats)
            .collect();
        check(&format!("friedman case {i}"), friedman(&blocks), case);
    }
}

#[test]
fn mann_whitney_u_matches_scipy() {
    let r = reference();
    for (i, case) in r["mannwhitneyu"].as_array().unwrap().iter().enumerate() {
        let (x, y) = (floats(&case["x"]), floats(&case["y"]));
        check(
            &format!("mannwhitneyu case {i}"),
            mann_whitney_u(&x, &y),
            case,
        );
    }
}

#[test]
fn wilcoxon_signed_rank_matches_scipy() {
    let r = reference();
    for (i, case) in r["wilcoxon"].as_array().unwrap().iter().enumerate() {
        let (x, y) = (floats(&case["x"]), floats(&case["y"]));
        check(
            &format!("wilcoxon case {i}"),
            wilcoxon_signed_rank(&x, &y),
            case,
        );
    }
}

#[test]
fn student_t_quantile_matches_scipy() {
    let r = reference();
    for case in r["t975"].as_array().unwrap() {
        let df = case["df"].as_u64().unwrap() as usize;
        close(
            &format!("t975({df})"),
            t975(df).unwrap(),
            case["value"].as_f64().unwrap(),
        );
    }
}
