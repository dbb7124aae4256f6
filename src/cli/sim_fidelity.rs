//! `dyret sim fidelity`: how much the physics step changes what the simulator says.
//!
//! The default gait and `--gaits − 1` seeded random genotypes (at the `--complexity` values in
//! turn, by default 0.2, 0.5, 0.8) each walk `--seconds` through the whole stack (as `dyret sim bench` walks) at the
//! reference step and at every step of `--dt-ms`. Per step: the median and largest |distance
//! error| against the reference over the gaits that walk there (|distance| ≥ 0.1 m, no fall),
//! how many of those are within 1 %, the rank correlation of all gaits' distances with the
//! reference's (Spearman), the falls the reference does not have, and whether the stiffest P
//! gain and the largest D gain of the control table settle on the stand (each joint 0.05 rad
//! off its start, 1 s to settle, then 0.5 s within 0.01 rad and 0.05 rad/s).

use std::io::Write;
use std::time::Duration;

use anyhow::Context;
use dyret_sim::plant::{JointCommand, Plant};
use dyret_sim::world::{PhysicsPlant, WorldConfig};
use rand::{RngExt, SeedableRng};

use super::sim_bench::walk_gait;

/// Arguments of `dyret sim fidelity`.
#[derive(clap::Args, Debug, Clone)]
pub struct FidelityArgs {
    /// Gaits: the default gait and this many minus one seeded random genotypes.
    #[arg(long, default_value_t = 21)]
    pub gaits: usize,
    /// Simulated seconds each gait walks.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// The reference physics step, ms.
    #[arg(long, default_value_t = 0.5)]
    pub reference_dt_ms: f64,
    /// The steps compared with it, ms (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "2,2.5,5")]
    pub dt_ms: Vec<f64>,
    /// The complexities the random genotypes take in turn (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "0.2,0.5,0.8")]
    pub complexity: Vec<f64>,
    /// Seed of the random genotypes.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// rapier's semi-implicit Coriolis term instead of the default explicit one (see
    /// `WorldConfig::explicit_coriolis`).
    #[arg(long)]
    pub implicit_coriolis: bool,
    /// The simulator without its sensor noise and randomisation (friction draw, parameter
    /// spread), as before they existed: to compare figures with and without them.
    #[arg(long)]
    pub no_noise: bool,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// Below this the reference distance is not a walk whose relative error means anything, m.
const WALKING_M: f64 = 0.1;

/// One gait of the comparison.
#[derive(Debug, Clone)]
struct Gait {
    genotype: Vec<f64>,
    complexity: f64,
}

fn gaits(n: usize, seed: u64, complexities: &[f64]) -> Vec<Gait> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|i| {
            if i == 0 {
                Gait {
                    genotype: vec![0.5; 16],
                    complexity: 0.0,
                }
            } else {
                Gait {
                    genotype: (0..16).map(|_| rng.random::<f64>()).collect(),
                    complexity: complexities[(i - 1) % complexities.len()],
                }
            }
        })
        .collect()
}

fn world_at(dt_ms: f64, implicit_coriolis: bool, noise: bool) -> WorldConfig {
    WorldConfig {
        dt_s: dt_ms / 1000.0,
        explicit_coriolis: !implicit_coriolis,
        noise,
        ..WorldConfig::default()
    }
}

/// Each gait's (forward distance, fell) at `dt_ms`.
fn walks(world: WorldConfig, gaits: &[Gait], seconds: f64) -> anyhow::Result<Vec<(f64, bool)>> {
    let dt_ms = world.dt_s * 1000.0;
    PhysicsPlant::dyret(world.clone()).context("the physics world")?;
    gaits
        .iter()
        .enumerate()
        .map(|(i, g)| {
            walk_gait(&world, seconds, &g.genotype, g.complexity)
                .map(|w| (w.forward_m, w.fallen))
                .with_context(|| format!("gait {i} at {dt_ms} ms"))
        })
        .collect()
}

/// Whether every joint, on the stand, settles at 0.05 rad off its start with these gains.
fn settles(world: WorldConfig, p_gain_raw: u16, d_gain_raw: u16) -> anyhow::Result<bool> {
    let mut p = PhysicsPlant::dyret(WorldConfig {
        on_stand_clearance_m: Some(0.1),
        ..world
    })
    .context("the physics world")?;
    let pose = p.description().default_pose_rad;
    for (j, q) in pose.iter().enumerate() {
        p.command_joint(
            j,
            &JointCommand {
                torque_on: true,
                goal_rad: q + 0.05,
                p_gain_raw,
                d_gain_raw,
                ..JointCommand::default()
            },
        );
    }
    p.step(Duration::from_secs(1));
    for _ in 0..50 {
        p.step(Duration::from_millis(10));
        for (j, q) in pose.iter().enumerate() {
            let s = p.joint_state(j);
            if (s.position_rad - q - 0.05).abs() > 0.01 || s.velocity_rad_s.abs() > 0.05 {
                return Ok(false);
            }
        }
    }
    Ok(true)
}

/// Spearman's rank correlation of `a` and `b` (average ranks for ties).
fn spearman(a: &[f64], b: &[f64]) -> f64 {
    fn ranks(x: &[f64]) -> Vec<f64> {
        let mut idx: Vec<usize> = (0..x.len()).collect();
        idx.sort_by(|&i, &j| x[i].total_cmp(&x[j]));
        let mut r = vec![0.0; x.len()];
        let mut k = 0;
        while k < idx.len() {
            let mut e = k;
            while e + 1 < idx.len() && x[idx[e + 1]] == x[idx[k]] {
                e += 1;
            }
            let avg = (k + e) as f64 / 2.0 + 1.0;
            for &i in &idx[k..=e] {
                r[i] = avg;
            }
            k = e + 1;
        }
        r
    }
    let (ra, rb) = (ranks(a), ranks(b));
    let n = ra.len() as f64;
    let mean = (n + 1.0) / 2.0;
    let cov: f64 = ra
        .iter()
        .zip(&rb)
        .map(|(x, y)| (x - mean) * (y - mean))
        .sum();
    let va: f64 = ra.iter().map(|x| (x - mean).powi(2)).sum();
    let vb: f64 = rb.iter().map(|y| (y - mean).powi(2)).sum();
    if va == 0.0 || vb == 0.0 {
        f64::NAN
    } else {
        cov / (va * vb).sqrt()
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        (v[m - 1] + v[m]) / 2.0
    }
}

/// One step size's comparison with the reference.
#[derive(Debug, Clone, serde::Serialize)]
struct StepFidelity {
    dt_ms: f64,
    walking_gaits: usize,
    median_error_pct: f64,
    max_error_pct: f64,
    within_1_pct: usize,
    rank_correlation: f64,
    falls: usize,
    falls_not_in_reference: usize,
    stiffest_p_settles: bool,
    largest_d_settles: bool,
    distances_m: Vec<f64>,
}

/// The stiffest P and largest D gain of the MX control table.
const GAIN_MAX: u16 = 16_383;
/// The P gain the D gain is tried with (the daemon's default for femur and tibia).
const DEFAULT_P: u16 = 844;

/// Runs the comparison and prints it.
pub fn run(args: &FidelityArgs) -> anyhow::Result<()> {
    if args.gaits == 0 || args.gaits > 1000 {
        anyhow::bail!("--gaits {}: expected 1–1000", args.gaits);
    }
    if !(args.seconds.is_finite() && args.seconds > 0.0 && args.seconds <= 600.0) {
        anyhow::bail!("--seconds {}: expected 0–600 s", args.seconds);
    }
    if args.complexity.is_empty() || args.complexity.iter().any(|c| !(0.0..=1.0).contains(c)) {
        anyhow::bail!("--complexity {:?}: expected values in 0–1", args.complexity);
    }
    let gaits = gaits(args.gaits, args.seed, &args.complexity);
    let world = |dt_ms| world_at(dt_ms, args.implicit_coriolis, !args.no_noise);
    let reference = walks(world(args.reference_dt_ms), &gaits, args.seconds)?;
    let ref_d: Vec<f64> = reference.iter().map(|r| r.0).collect();
    let mut rows = Vec::new();
    for &dt_ms in &args.dt_ms {
        let got = walks(world(dt_ms), &gaits, args.seconds)?;
        let d: Vec<f64> = got.iter().map(|r| r.0).collect();
        let errors: Vec<f64> = reference
            .iter()
            .zip(&got)
            .filter(|((r, rf), (_, f))| r.abs() >= WALKING_M && !rf && !f)
            .map(|((r, _), (x, _))| ((x - r) / r).abs() * 100.0)
            .collect();
        rows.push(StepFidelity {
            dt_ms,
            walking_gaits: errors.len(),
            median_error_pct: median(errors.clone()),
            max_error_pct: errors.iter().copied().fold(f64::NAN, f64::max),
            within_1_pct: errors.iter().filter(|e| **e <= 1.0).count(),
            rank_correlation: spearman(&ref_d, &d),
            falls: got.iter().filter(|g| g.1).count(),
            falls_not_in_reference: reference
                .iter()
                .zip(&got)
                .filter(|(r, g)| g.1 && !r.1)
                .count(),
            stiffest_p_settles: settles(world(dt_ms), GAIN_MAX, 0)?,
            largest_d_settles: settles(world(dt_ms), DEFAULT_P, GAIN_MAX)?,
            distances_m: d,
        });
    }
    let mut out = std::io::stdout().lock();
    if args.json {
        let v = serde_json::json!({
            "gaits": args.gaits,
            "seconds": args.seconds,
            "seed": args.seed,
            "reference_dt_ms": args.reference_dt_ms,
            "reference_distances_m": ref_d,
            "reference_falls": reference.iter().filter(|r| r.1).count(),
            "steps": rows,
        });
        writeln!(out, "{v}")?;
        return Ok(());
    }
    writeln!(
        out,
        "dyret sim fidelity: {} gaits × {} s against the {} ms step ({} walk ≥ {WALKING_M} m there, {} fall)",
        args.gaits,
        args.seconds,
        args.reference_dt_ms,
        ref_d.iter().filter(|d| d.abs() >= WALKING_M).count(),
        reference.iter().filter(|r| r.1).count()
    )?;
    writeln!(
        out,
        "step ms | walking | median |err| % | max |err| % | within 1 % | rank corr. | falls (new) | P max settles | D max settles"
    )?;
    for r in &rows {
        writeln!(
            out,
            "{:>7} | {:>7} | {:>15.2} | {:>12.2} | {:>10} | {:>10.3} | {:>5} ({:>3}) | {:>13} | {:>13}",
            r.dt_ms,
            r.walking_gaits,
            r.median_error_pct,
            r.max_error_pct,
            r.within_1_pct,
            r.rank_correlation,
            r.falls,
            r.falls_not_in_reference,
            if r.stiffest_p_settles { "yes" } else { "NO" },
            if r.largest_d_settles { "yes" } else { "NO" },
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spearman_of_same_and_reversed_orders() {
        let a = [1.0, 2.0, 3.0, 4.0];
        assert!((spearman(&a, &[10.0, 20.0, 30.0, 40.0]) - 1.0).abs() < 1e-12);
        assert!((spearman(&a, &[4.0, 3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
        // Ties share their average rank.
        assert!(spearman(&a, &[1.0, 1.0, 2.0, 2.0]) > 0.8);
        assert!(spearman(&a, &[1.0; 4]).is_nan());
    }

    #[test]
    fn median_of_odd_and_even() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(median(Vec::new()).is_nan());
    }
}
