//! Harder ground on the simulated robot: the default gait walks through the one control core
//! on flat ground, uphill, downhill and on rough ground; the ground changes the walk as it
//! should, rough ground is a new field for each evaluation key (with noise on), and `dyret
//! evolve --sim --terrain` records the terrain in the experiment.

use std::process::Command;

use dyret::simulation::sim_evaluator::{SimEvaluator, SimEvaluatorConfig};
use dyret::supervisor::{EvalSpec, EvaluationKey, Evaluator, ExperimentConfig, Terrain};

/// The forward distance the paper's default gait (every gene 0.5, 20 %) walks in 6 s on
/// `terrain`, under evaluation key `candidate`.
fn walk(terrain: &str, noise: bool, candidate: u64) -> f64 {
    let mut experiment = ExperimentConfig::new("t", 0.2, 64, 1);
    experiment.terrain = terrain.parse().unwrap();
    experiment.sim_noise = noise;
    let mut sim = SimEvaluator::new(SimEvaluatorConfig::of(&experiment)).unwrap();
    let spec = EvalSpec {
        distance_m: 10.0,
        timeout_s: 6.0,
    };
    sim.set_key(EvaluationKey {
        run_seed: 1,
        candidate,
        try_no: 0,
    });
    let genotype = [0.5; 16];
    sim.prepare(&genotype, &spec).unwrap();
    let out = sim.evaluate(&genotype, &spec).unwrap();
    assert!(!out.fell, "{terrain}: fell");
    let (a, b) = (out.samples.first().unwrap(), out.samples.last().unwrap());
    b.forward_m.unwrap() - a.forward_m.unwrap()
}

#[test]
fn the_ground_changes_the_walk_as_it_should() {
    let flat = walk("flat", false, 0);
    let up = walk("slope:8", false, 0);
    let down = walk("slope:-8", false, 0);
    let rough = walk("rough:15", false, 0);
    eprintln!(
        "default gait, 6 s: flat {flat:.3} m, uphill {up:.3}, downhill {down:.3}, rough {rough:.3}"
    );
    assert!(flat > 0.2, "flat {flat}");
    assert!(
        up < flat && flat < down,
        "uphill {up}, flat {flat}, downhill {down}"
    );
    assert!(
        (rough - flat).abs() > 1e-3,
        "rough ground is not the flat floor: {rough}"
    );
    // Noise off: one field (the world's seed), whatever the key.
    assert_eq!(walk("rough:15", false, 1).to_bits(), rough.to_bits());
}

#[test]
fn rough_ground_is_a_new_field_per_evaluation_key_with_noise_on() {
    use dyret_sim::world::{PhysicsPlant, Terrain as World, WorldConfig};
    let ground_after = |noise: bool, key: u64| {
        let mut p = PhysicsPlant::dyret(WorldConfig {
            terrain: World::Rough { height_m: 0.015 },
            noise,
            ..WorldConfig::default()
        })
        .unwrap();
        let pose = p.default_start_pose();
        p.reset_canonical(&pose, key);
        let g = p.ground();
        (0..50)
            .map(|i| g.height_at(0.013 * f64::from(i), -0.021 * f64::from(i)))
            .collect::<Vec<f64>>()
    };
    assert_ne!(ground_after(true, 1), ground_after(true, 2));
    assert_eq!(ground_after(true, 1), ground_after(true, 1));
    assert_eq!(ground_after(false, 1), ground_after(false, 2));
}

#[test]
fn evolve_records_the_terrain_and_refuses_what_it_cannot_build() {
    let tmp = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_dyret"))
        .args(["evolve", "--sim", "--complexity", "0", "--evaluations", "8"])
        .args([
            "--timeout-s",
            "1",
            "--threads",
            "1",
            "--terrain",
            "rough:20",
        ])
        .arg("--state-dir")
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let dir = tmp.path().join("sim-c0-e8-s1-t1-rough20");
    let config: ExperimentConfig =
        serde_json::from_slice(&std::fs::read(dir.join("config.json")).unwrap()).unwrap();
    assert_eq!(config.terrain, Terrain::Rough { height_mm: 20.0 });
    let bad = Command::new(env!("CARGO_BIN_EXE_dyret"))
        .args(["evolve", "--sim", "--complexity", "0", "--evaluations", "8"])
        .args(["--terrain", "slope:25"])
        .arg("--state-dir")
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("slope within"), "{err}");
}
