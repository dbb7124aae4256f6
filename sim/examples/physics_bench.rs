//! Physics-only benchmark: one simulated DyRET walking a scripted sinusoid on its joints.
//!
//! `cargo run --release -p dyret-sim --example physics_bench -- [--worlds N] [--seconds S]
//! [--dt-ms D] [--iterations I] [--model hybrid|impulse|multibody]
//! [--limits on|off]`
//!
//! Prints the real-time factor and µs per physics step for one world on one thread, then for N
//! worlds on N threads (default N = available cores). No devices or bus: the plant alone.

use std::time::{Duration, Instant};

use dyret_sim::plant::{JointCommand, Plant, JOINTS};
use dyret_sim::world::{JointModel, PhysicsPlant, WorldConfig};

struct Args {
    worlds: usize,
    seconds: f64,
    dt_ms: f64,
    iterations: usize,
    model: JointModel,
    limits: bool,
}

fn parse() -> Result<Args, String> {
    let mut a = Args {
        worlds: std::thread::available_parallelism().map_or(1, |n| n.get()),
        seconds: 10.0,
        dt_ms: 2.0,
        iterations: WorldConfig::default().solver_iterations,
        model: WorldConfig::default().joint_model,
        limits: WorldConfig::default().joint_limits,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let value = it.next().ok_or(format!("{flag} needs a value"))?;
        let bad = |e: &dyn std::fmt::Display| format!("{flag} {value}: {e}");
        match flag.as_str() {
            "--worlds" => a.worlds = value.parse().map_err(|e| bad(&e))?,
            "--seconds" => a.seconds = value.parse().map_err(|e| bad(&e))?,
            "--dt-ms" => a.dt_ms = value.parse().map_err(|e| bad(&e))?,
            "--iterations" => a.iterations = value.parse().map_err(|e| bad(&e))?,
            "--limits" => a.limits = value == "on",
            "--model" => {
                a.model = match value.as_str() {
                    "multibody" => JointModel::Multibody,
                    "impulse" => JointModel::Impulse,
                    "hybrid" => JointModel::Hybrid,
                    _ => {
                        return Err(format!(
                            "--model {value}: expected multibody, impulse or hybrid"
                        ))
                    }
                }
            }
            _ => return Err(format!("unknown flag {flag}")),
        }
    }
    Ok(a)
}

/// Joint goals of the scripted walk at time `t_s`: the default pose plus sinusoids on femur and
/// knee, the legs a quarter period apart (FL, BR, FR, BL), 1 Hz.
fn goals(default: &[f64; JOINTS], t_s: f64) -> [f64; JOINTS] {
    let phase = [0.0, 0.5, 0.25, 0.75];
    let mut q = *default;
    for leg in 0..4 {
        let s = (std::f64::consts::TAU * (t_s + phase[leg])).sin();
        let c = (std::f64::consts::TAU * (t_s + phase[leg])).cos();
        let dir = if leg < 2 { 1.0 } else { -1.0 };
        q[3 * leg + 1] += 0.12 * s * dir;
        q[3 * leg + 2] += 0.15 * c.max(0.0) * dir;
    }
    q
}

/// CPU time this thread has run, from Linux's `/proc/thread-self/schedstat` (None elsewhere):
/// the machine is shared, so wall time overstates the cost.
fn thread_cpu() -> Option<Duration> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: u64 = s.split_whitespace().next()?.parse().ok()?;
    Some(Duration::from_nanos(ns))
}

struct Run {
    wall: Duration,
    cpu: Option<Duration>,
    steps: u64,
    distance_m: f64,
    fallen: bool,
}

fn run(args: &Args) -> Result<Run, String> {
    let config = WorldConfig {
        dt_s: args.dt_ms / 1000.0,
        solver_iterations: args.iterations,
        joint_model: args.model,
        joint_limits: args.limits,
        ..WorldConfig::default()
    };
    let mut plant = PhysicsPlant::dyret(config).map_err(|e| e.to_string())?;
    let default = plant.description().default_pose_rad;
    let start = plant.ground_truth().position_m;
    let tick = Duration::from_millis(10);
    let ticks = (args.seconds * 100.0).round() as u64;
    let cpu0 = thread_cpu();
    let t0 = Instant::now();
    for k in 0..ticks {
        let q = goals(&default, k as f64 * 0.01);
        for (j, goal_rad) in q.iter().enumerate() {
            plant.command_joint(
                j,
                &JointCommand {
                    torque_on: true,
                    goal_rad: *goal_rad,
                    ..JointCommand::default()
                },
            );
        }
        plant.step(tick);
    }
    let wall = t0.elapsed();
    let cpu = match (cpu0, thread_cpu()) {
        (Some(a), Some(b)) => Some(b.saturating_sub(a)),
        _ => None,
    };
    let gt = plant.ground_truth();
    let d = [gt.position_m[0] - start[0], gt.position_m[1] - start[1]];
    Ok(Run {
        wall,
        cpu,
        steps: (args.seconds / (args.dt_ms / 1000.0)).round() as u64,
        distance_m: (d[0] * d[0] + d[1] * d[1]).sqrt(),
        fallen: gt.fallen,
    })
}

fn main() {
    let args = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("physics_bench: {e}");
            std::process::exit(2);
        }
    };
    println!(
        "physics_bench: {} s simulated, dt {} ms, {} solver iterations, {:?} joints",
        args.seconds, args.dt_ms, args.iterations, args.model
    );
    match run(&args) {
        Ok(r) => {
            let rtf = args.seconds / r.wall.as_secs_f64();
            if let Some(cpu) = r.cpu {
                println!(
                    "1 world, 1 thread, CPU time: real-time factor {:.1}x, {:.2} us/step",
                    args.seconds / cpu.as_secs_f64(),
                    cpu.as_secs_f64() * 1e6 / r.steps as f64
                );
            }
            println!(
                "1 world, 1 thread, wall time: real-time factor {rtf:.1}x, {:.2} us/step ({} steps in {:.3} s); moved {:.3} m, fallen {}",
                r.wall.as_secs_f64() * 1e6 / r.steps as f64,
                r.steps,
                r.wall.as_secs_f64(),
                r.distance_m,
                r.fallen
            );
        }
        Err(e) => {
            eprintln!("physics_bench: {e}");
            std::process::exit(1);
        }
    }
    let n = args.worlds.max(1);
    let t0 = Instant::now();
    let results: Vec<Result<Run, String>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..n).map(|_| s.spawn(|| run(&args))).collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|_| Err("thread panicked".into())))
            .collect()
    });
    let wall = t0.elapsed().as_secs_f64();
    let cpu: f64 = results
        .iter()
        .filter_map(|r| r.as_ref().ok()?.cpu)
        .map(|d| d.as_secs_f64())
        .sum();
    let ok: Vec<&Run> = results.iter().filter_map(|r| r.as_ref().ok()).collect();
    let steps: u64 = ok.iter().map(|r| r.steps).sum();
    println!(
        "{n} worlds, {n} threads: aggregate real-time factor {:.1}x ({:.1}x per world), {:.2} us/step per thread, {} failed",
        args.seconds * ok.len() as f64 / wall,
        args.seconds / wall,
        wall * 1e6 * n as f64 / steps.max(1) as f64,
        n - ok.len()
    );
    if cpu > 0.0 {
        println!(
            "{n} worlds, {n} threads, CPU time: {:.2} us/step per world, {:.1}x real time per busy core",
            cpu * 1e6 / steps.max(1) as f64,
            args.seconds * ok.len() as f64 / cpu
        );
    }
}
