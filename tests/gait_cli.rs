//! `dyret gait show`: the JSON lines and the SVG, through the real binary.
use std::process::Command;

fn dyret(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_dyret"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn json_lines_in_gene_order_with_ranges() {
    let out = dyret(&["gait", "show", "--complexity", "0,1", "--json"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 2);
    // Field order as documented: complexity, genotype, parameters; name, value, min, max.
    assert!(lines[0].starts_with(r#"{"complexity":0.0,"genotype":[0.5,"#));
    assert!(lines[0]
        .contains(r#""parameters":[{"name":"ground_front_y","value":50.0,"min":25.0,"max":75.0}"#));
    let v: serde_json::Value = serde_json::from_str(lines[1]).unwrap();
    assert_eq!(v["complexity"], 1.0);
    let params = v["parameters"].as_array().unwrap();
    let names: Vec<&str> = params.iter().map(|p| p["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            "ground_front_y",
            "ground_back_y",
            "air1_x",
            "air1_y",
            "air1_z",
            "air2_x",
            "air2_y",
            "air2_z",
            "air3_x",
            "air3_y",
            "air3_z",
            "wag_phase",
            "wag_amplitude_x",
            "wag_amplitude_y",
            "lift_duration",
            "frequency"
        ]
    );
    // At c = 1 every range is the full one; gene 0.5 sits in the middle.
    assert_eq!(params[0]["min"], -150.0);
    assert_eq!(params[0]["max"], 150.0);
    assert_eq!(params[0]["value"], 0.0);
}

#[test]
fn morphology_seed_and_svg() {
    let dir = std::env::temp_dir().join(format!("dyret-gait-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let svg = dir.join("g.svg");
    let out = dyret(&[
        "gait",
        "show",
        "--complexity",
        "0.25,0.5",
        "--seed",
        "7",
        "--morphology",
        "--json",
        "--svg",
        svg.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.lines().count(), 2);
    for line in text.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        assert_eq!(v["genotype"].as_array().unwrap().len(), 18);
        assert_eq!(v["parameters"].as_array().unwrap().len(), 18);
        assert_eq!(v["parameters"][17]["name"], "tibia_mm");
    }
    let drawing = std::fs::read_to_string(&svg).unwrap();
    assert_eq!(drawing.matches("<path").count(), 2);
    std::fs::remove_dir_all(&dir).unwrap();
    // Wrong gene counts and complexities are errors, not panics.
    let bad_genes = dyret(&["gait", "show", "--complexity", "0", "--genotype", "0.5,0.5"]);
    assert!(!bad_genes.status.success());
    assert!(!dyret(&["gait", "show", "--complexity", "1.5"])
        .status
        .success());
}
