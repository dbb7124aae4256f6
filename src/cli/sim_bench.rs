//! `dyret sim bench`: how fast the whole simulated stack runs.
//!
//! The paper's default gait (every gene 0.5 at complexity 0) walks for `--seconds` simulated
//! seconds on the rapier3d world through the real host code: [`SimEvaluator`] brings the robot
//! up (the daemon's start-up: ping, configuration, torque on, the MTi-30 into measurement) and
//! prepares the evaluation (not timed); then the evaluation is timed: the control loop's
//! canonical reset, settling and walk, each 100 Hz tick the world's physics steps, the emulated
//! servos, actuator board and MTi-30, the USB delivery model, one Sync Read of the twelve
//! servos' state block and one Sync Write of their goals on the byte-level bus, every IMU
//! sample decoded by the `Mti30` driver, the robot's safety rules and the gait. The simulated
//! time is the loop's ticks (the walk and its 0.5 s of settling).
//!
//! Time is measured as this thread's CPU time (`/proc/thread-self/schedstat`; the machine may
//! be shared) and as wall time: first one world on one thread, then `--worlds` worlds on as
//! many threads at once.

use std::io::Write;
use std::time::{Duration, Instant};

use anyhow::Context;
use dyret::simulation::sim_evaluator::{SimEvaluator, SimEvaluatorConfig};
use dyret::supervisor::{EvalFault, EvalSpec, Evaluator};
use dyret_sim::world::{JointModel, PhysicsPlant, WorldConfig};

/// Arguments of `dyret sim bench`.
#[derive(clap::Args, Debug, Clone)]
pub struct BenchArgs {
    /// Worlds run at once, one thread each, for the all-threads figures (default: the number
    /// of available cores).
    #[arg(long)]
    pub worlds: Option<usize>,
    /// Simulated seconds each world walks.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Physics step, ms (default: the world's default step).
    #[arg(long)]
    pub dt_ms: Option<f64>,
    /// How the legs' joints are simulated (the world's default: multibody).
    #[arg(long, value_enum)]
    pub joint_model: Option<JointModelArg>,
    /// Evaluations of the main job timed for `evaluations_per_core_second` (0: skip).
    #[arg(long, default_value_t = MAIN_JOB_EVALUATIONS)]
    pub main_job_evaluations: usize,
    /// rapier's semi-implicit Coriolis term instead of the default explicit one.
    #[arg(long)]
    pub implicit_coriolis: bool,
    /// The simulator without its sensor noise and randomisation (friction draw, parameter
    /// spread), as before they existed: to compare figures with and without them.
    #[arg(long)]
    pub no_noise: bool,
    /// Print one JSON line instead of the text report.
    #[arg(long)]
    pub json: bool,
}

/// `--joint-model`: see `dyret_sim::world::JointModel`.
#[derive(clap::ValueEnum, Debug, Clone, Copy)]
pub enum JointModelArg {
    /// One reduced-coordinate multibody (18 DoF).
    Multibody,
    /// A multibody per leg below the coxa, hung on the trunk by impulse joints.
    Hybrid,
    /// Twelve impulse joints.
    Impulse,
}

impl From<JointModelArg> for JointModel {
    fn from(m: JointModelArg) -> Self {
        match m {
            JointModelArg::Multibody => JointModel::Multibody,
            JointModelArg::Hybrid => JointModel::Hybrid,
            JointModelArg::Impulse => JointModel::Impulse,
        }
    }
}

/// The paper's default gait: every gene in the middle of its range, at complexity 0.
const GENOTYPE: [f64; 16] = [0.5; 16];
/// Evaluations timed for `evaluations_per_core_second`.
const MAIN_JOB_EVALUATIONS: usize = 8;
/// The control rate of the bench (100 Hz).
const PERIOD: Duration = Duration::from_millis(10);

/// CPU time of the calling thread (Linux `/proc/thread-self/schedstat`: ns on the CPU).
fn thread_cpu() -> Option<Duration> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: u64 = s.split_whitespace().next()?.parse().ok()?;
    Some(Duration::from_nanos(ns))
}

/// One world's walk.
#[derive(Debug, Clone, Copy)]
pub struct Walk {
    /// Wall time of the evaluation.
    pub wall: Duration,
    /// This thread's CPU time of the evaluation, where the system tells it.
    pub cpu: Option<Duration>,
    /// Control ticks of the evaluation (the canonical reset's settling and the walk).
    pub ticks: u64,
    /// Simulated time of those ticks, s.
    pub simulated_s: f64,
    /// Physics steps of that time.
    pub steps: u64,
    /// Ground-truth forward displacement of the trunk (along its heading at the walk's start), m.
    pub forward_m: f64,
    /// Ground-truth sideways displacement, m.
    pub lateral_m: f64,
    /// The robot fell.
    pub fallen: bool,
}

fn walk(world: &WorldConfig, seconds: f64) -> anyhow::Result<Walk> {
    walk_gait(world, seconds, &GENOTYPE, 0.0)
}

/// One evaluation of `genotype` at `complexity` on a world of `world`: `seconds` of walking
/// (no stop at a distance) through the whole stack, timed (bring-up and preparation excluded).
///
/// # Errors
/// Bring-up, preparation, or a fault other than a fall.
pub fn walk_gait(
    world: &WorldConfig,
    seconds: f64,
    genotype: &[f64],
    complexity: f64,
) -> anyhow::Result<Walk> {
    let mut config = SimEvaluatorConfig::new(complexity, false);
    config.world = world.clone();
    config.robot.control.loop_rate_hz = (1.0 / PERIOD.as_secs_f64()).round() as u32;
    let mut sim = SimEvaluator::new(config).context("bringing up the simulated robot")?;
    let spec = EvalSpec {
        distance_m: f64::INFINITY,
        timeout_s: seconds,
    };
    sim.prepare(genotype, &spec)
        .map_err(|e| anyhow::anyhow!("preparing the evaluation: {e:?}"))?;
    let ticks0 = sim.control().tick_no();
    let cpu0 = thread_cpu();
    let t0 = Instant::now();
    let outcome = sim.evaluate(genotype, &spec);
    let wall = t0.elapsed();
    let cpu = match (cpu0, thread_cpu()) {
        (Some(a), Some(b)) => Some(b.saturating_sub(a)),
        _ => None,
    };
    let ticks = sim.control().tick_no() - ticks0;
    let simulated_s = ticks as f64 * PERIOD.as_secs_f64();
    let (forward_m, lateral_m, fallen) = match outcome {
        Ok(out) => {
            let last = out.samples.last();
            (
                last.and_then(|r| r.forward_m).unwrap_or(0.0),
                last.and_then(|r| r.lateral_m).unwrap_or(0.0),
                out.fell,
            )
        }
        Err(EvalFault::Fell) => (0.0, 0.0, true),
        Err(e) => anyhow::bail!("the walk: {e:?}"),
    };
    Ok(Walk {
        wall,
        cpu,
        ticks,
        simulated_s,
        steps: (simulated_s / world.dt_s).round() as u64,
        forward_m,
        lateral_m,
        fallen,
    })
}

/// Evaluations of the README's main job (complexity 0.2, seeded random genotypes, "1 m or
/// 10 s") per second of this thread's CPU (wall time where the system does not tell), each
/// with its preparation, as the experiment runs them on one robot.
fn main_job_evaluations_per_core_second(world: &WorldConfig, n: usize) -> anyhow::Result<f64> {
    evaluations_per_core_second(world, 0.2, &EvalSpec::default(), n, 1)
}

/// Evaluations per second of this thread's CPU (wall time where the system does not tell) of
/// `n` seeded random genotypes at `complexity`, each walked to `spec` (the paper's "1 m or 10
/// s") with its preparation, as an experiment runs them on one robot.
pub fn evaluations_per_core_second(
    world: &WorldConfig,
    complexity: f64,
    spec: &EvalSpec,
    n: usize,
    seed: u64,
) -> anyhow::Result<f64> {
    use rand::{RngExt, SeedableRng};
    let mut config = SimEvaluatorConfig::new(complexity, false);
    config.world = world.clone();
    let mut sim = SimEvaluator::new(config).context("bringing up the simulated robot")?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let cpu0 = thread_cpu();
    let t0 = Instant::now();
    for _ in 0..n {
        let genotype: Vec<f64> = (0..16).map(|_| rng.random::<f64>()).collect();
        sim.prepare(&genotype, spec)
            .map_err(|e| anyhow::anyhow!("preparing an evaluation: {e:?}"))?;
        match sim.evaluate(&genotype, spec) {
            Ok(_) | Err(EvalFault::Fell) => {}
            Err(e) => anyhow::bail!("an evaluation: {e:?}"),
        }
    }
    let took = match (cpu0, thread_cpu()) {
        (Some(a), Some(b)) => b.saturating_sub(a),
        _ => t0.elapsed(),
    };
    Ok(n as f64 / took.as_secs_f64())
}

fn us_per(d: Duration, n: u64) -> f64 {
    d.as_secs_f64() * 1e6 / n.max(1) as f64
}

/// Runs the bench and prints its report.
pub fn run(args: &BenchArgs) -> anyhow::Result<()> {
    if !(args.seconds.is_finite() && args.seconds > 0.0) {
        anyhow::bail!("--seconds {}: expected a positive duration", args.seconds);
    }
    let mut world = WorldConfig::default();
    if let Some(dt_ms) = args.dt_ms {
        world.dt_s = dt_ms / 1000.0;
    }
    if let Some(m) = args.joint_model {
        world.joint_model = m.into();
    }
    world.explicit_coriolis = !args.implicit_coriolis;
    world.noise = !args.no_noise;
    // Refuse a bad step before timing anything.
    PhysicsPlant::dyret(world.clone()).context("the physics world")?;
    let worlds = args
        .worlds
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let seconds = args.seconds;

    // One world on this thread (after the others' bring-up noise is gone: it runs first).
    let one = walk(&world, seconds)?;
    let evals_per_core_s = match args.main_job_evaluations {
        0 => None,
        n => Some(main_job_evaluations_per_core_second(&world, n)?),
    };

    // N worlds on N threads at once.
    let t0 = Instant::now();
    let all: Vec<anyhow::Result<Walk>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..worlds)
            .map(|_| s.spawn(|| walk(&world, seconds)))
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("bench thread panicked")))
            })
            .collect()
    });
    let all_wall = t0.elapsed();
    let all: Vec<Walk> = all.into_iter().collect::<anyhow::Result<_>>()?;
    // The walks' own loops (bring-up excluded): the slowest one bounds the aggregate.
    let slowest_wall = all.iter().map(|w| w.wall).max().unwrap_or_default();
    let cpu_all: Option<Duration> = all.iter().map(|w| w.cpu).sum();
    let steps_all: u64 = all.iter().map(|w| w.steps).sum();
    let ticks_all: u64 = all.iter().map(|w| w.ticks).sum();
    let simulated_all: f64 = all.iter().map(|w| w.simulated_s).sum();

    let one_time = one.cpu.unwrap_or(one.wall);
    let rtf = one.simulated_s / one_time.as_secs_f64();
    let rtf_wall = one.simulated_s / one.wall.as_secs_f64();
    let rtf_all = simulated_all / slowest_wall.as_secs_f64();
    let rtf_all_cpu = cpu_all.map(|c| simulated_all / c.as_secs_f64());
    let dt_ms = world.dt_s * 1000.0;

    let mut out = std::io::stdout().lock();
    if args.json {
        let line = serde_json::json!({
            "worlds": worlds,
            "seconds": seconds,
            "simulated_s": one.simulated_s,
            "dt_ms": dt_ms,
            "control_hz": 1.0 / PERIOD.as_secs_f64(),
            "joint_model": format!("{:?}", world.joint_model).to_lowercase(),
            "explicit_coriolis": world.explicit_coriolis,
            "time_base": if one.cpu.is_some() { "thread_cpu" } else { "wall" },
            "real_time_factor": rtf,
            "us_per_step": us_per(one_time, one.steps),
            "us_per_tick": us_per(one_time, one.ticks),
            "real_time_factor_wall": rtf_wall,
            "us_per_step_wall": us_per(one.wall, one.steps),
            "us_per_tick_wall": us_per(one.wall, one.ticks),
            "real_time_factor_all_threads": rtf_all,
            "real_time_factor_per_world_all_threads": rtf_all / worlds as f64,
            "real_time_factor_per_busy_core_all_threads": rtf_all_cpu,
            "us_per_step_all_threads": cpu_all.map(|c| us_per(c, steps_all)),
            "us_per_tick_all_threads": cpu_all.map(|c| us_per(c, ticks_all)),
            "wall_s_all_threads": all_wall.as_secs_f64(),
            "distance_m": one.forward_m,
            "lateral_m": one.lateral_m,
            "fallen": one.fallen,
            "distance_m_all_threads": all.iter().map(|w| w.forward_m).collect::<Vec<_>>(),
            "evaluations_per_core_second": evals_per_core_s,
        });
        writeln!(out, "{line}")?;
        return Ok(());
    }
    writeln!(
        out,
        "dyret sim bench: the default gait (complexity 0), one evaluation of {seconds} s \
         ({:.2} s simulated with its settling), physics step {dt_ms} ms ({:?} joints), 100 Hz control through the whole stack (12 servos + actuator board + MTi-30 \
         on the byte-level bus)",
        one.simulated_s,
        world.joint_model
    )?;
    if let Some(cpu) = one.cpu {
        writeln!(
            out,
            "1 world, 1 thread, CPU time:  real-time factor {:.1}x, {:.2} us/physics step, {:.1} us/control tick",
            one.simulated_s / cpu.as_secs_f64(),
            us_per(cpu, one.steps),
            us_per(cpu, one.ticks)
        )?;
    }
    writeln!(
        out,
        "1 world, 1 thread, wall time: real-time factor {:.1}x, {:.2} us/physics step, {:.1} us/control tick",
        rtf_wall,
        us_per(one.wall, one.steps),
        us_per(one.wall, one.ticks)
    )?;
    writeln!(
        out,
        "  walked {:.3} m forward, {:.3} m sideways{}",
        one.forward_m,
        one.lateral_m,
        if one.fallen { ", FELL" } else { "" }
    )?;
    if let Some(e) = evals_per_core_s {
        writeln!(
            out,
            "the main job's evaluations (complexity 0.2, 1 m or 10 s, with preparation): {e:.2} per core-second"
        )?;
    }
    writeln!(
        out,
        "{worlds} worlds, {worlds} threads, wall time: real-time factor {rtf_all:.1}x in all ({:.1}x per world)",
        rtf_all / worlds as f64
    )?;
    if let (Some(c), Some(r)) = (cpu_all, rtf_all_cpu) {
        writeln!(
            out,
            "{worlds} worlds, {worlds} threads, CPU time:  {r:.1}x real time per busy core, {:.2} us/physics step, {:.1} us/control tick",
            us_per(c, steps_all),
            us_per(c, ticks_all)
        )?;
    }
    Ok(())
}
