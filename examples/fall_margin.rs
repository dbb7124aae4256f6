//! How far the fastest evolved gaits of an experiment are from falling on the simulated robot:
//! each genotype of the given experiments' Pareto fronts walks under `--robots` different
//! evaluation keys (other drawn robots, floors and sensor noise; the simulator's realism on, or
//! off with `--no-noise`), and the largest tilt (roll or pitch, from the samples) is printed
//! against the fall limit.
//!
//! `cargo run --release --example fall_margin -- --robots 5 DIR...`

use anyhow::Context;
use dyret::simulation::sim_evaluator::{SimEvaluator, SimEvaluatorConfig};
use dyret::supervisor::{EvalSpec, EvaluationKey, Evaluator};

fn main() -> anyhow::Result<()> {
    let mut robots = 5u64;
    let mut noise = true;
    let mut dirs = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--robots" => robots = args.next().unwrap_or_default().parse()?,
            "--no-noise" => noise = false,
            d => dirs.push(std::path::PathBuf::from(d)),
        }
    }
    let mut tilts = Vec::new();
    let mut falls = 0;
    for dir in &dirs {
        let config: serde_json::Value = serde_json::from_slice(
            &std::fs::read(dir.join("config.json")).context("config.json")?,
        )?;
        let complexity = config["complexity"].as_f64().context("complexity")?;
        let summary: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("summary.json")).context("summary")?)?;
        let mut c = SimEvaluatorConfig::new(complexity, false);
        c.world.noise = noise;
        let mut sim = SimEvaluator::new(c)?;
        let limit = sim.control().safety_limits().tilt_limit_deg;
        for m in summary["pareto_front"].as_array().context("front")? {
            let genotype: Vec<f64> = serde_json::from_value(m["genotype"].clone())?;
            for k in 0..robots {
                sim.set_key(EvaluationKey {
                    run_seed: 0xFA11,
                    candidate: k,
                    try_no: 0,
                });
                let spec = EvalSpec::default();
                sim.prepare(&genotype, &spec)
                    .map_err(|e| anyhow::anyhow!("{e}"))?;
                match sim.evaluate(&genotype, &spec) {
                    Ok(out) => {
                        let tilt = out
                            .samples
                            .iter()
                            .map(|s| s.orientation_rad[0].abs().max(s.orientation_rad[1].abs()))
                            .fold(0.0, f64::max)
                            .to_degrees();
                        if out.fell {
                            falls += 1;
                        }
                        tilts.push(tilt);
                    }
                    Err(e) => {
                        falls += usize::from(matches!(e, dyret::supervisor::EvalFault::Fell));
                        eprintln!("{}: {e}", dir.display());
                    }
                }
            }
        }
        println!(
            "{}: complexity {complexity}, {} front members × {robots} robots, fall limit {limit}°",
            dir.display(),
            summary["pareto_front"].as_array().map_or(0, Vec::len)
        );
    }
    tilts.sort_by(f64::total_cmp);
    let q = |f: f64| tilts[((tilts.len() - 1) as f64 * f) as usize];
    println!(
        "{} walks, {falls} falls; largest tilt per walk: median {:.1}°, 90 % {:.1}°, max {:.1}°",
        tilts.len(),
        q(0.5),
        q(0.9),
        q(1.0)
    );
    Ok(())
}
