//! Whole-stack benchmark: the rapier3d DyRET ([`PhysicsPlant`]) behind the emulated servos, the
//! actuator board and the MTi-30, driven through the byte-level bus at a 100 Hz control rate.
//!
//! `cargo run --release -p dyret-sim --example stack_bench -- [--worlds N] [--seconds S]
//! [--dt-ms D] [--iterations I] [--model multibody|hybrid|impulse] [--usb on|off]`
//!
//! Per 10 ms control tick: one Sync Write of 12 goal positions (the default pose plus a 1 Hz
//! sinusoid on femur and knee, as `physics_bench`), one Bulk Read of the 12 servos' state block
//! (124, 23 bytes) and the board's (128, 47 bytes) read until all 13 status packets are in, and
//! draining the IMU line (the MTi-30 streaming at 100 Hz); then the clock moves to the next tick.
//! Prints the real-time factor, µs per physics step and µs per control tick from CPU time (the
//! machine is shared) and wall time, for one world on one thread and for N worlds on N threads
//! (default N = available cores).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use dyret_firmware_protocol::control_table::units;
use dyret_firmware_protocol::dynamixel::{self as dxl, Event, StreamDecoder};
use dyret_sim::devices::mti::MtiConfig;
use dyret_sim::plant::JOINTS;
use dyret_sim::world::{JointModel, PhysicsPlant, WorldConfig};
use dyret_sim::{SimConfig, SimRobot};

#[derive(Clone)]
struct Args {
    worlds: usize,
    seconds: f64,
    dt_ms: f64,
    iterations: usize,
    model: JointModel,
    usb: bool,
}

fn parse() -> Result<Args, String> {
    let mut a = Args {
        worlds: std::thread::available_parallelism().map_or(1, |n| n.get()),
        seconds: 10.0,
        dt_ms: WorldConfig::default().dt_s * 1000.0,
        iterations: WorldConfig::default().solver_iterations,
        model: WorldConfig::default().joint_model,
        usb: SimConfig::default().servo_usb.is_some(),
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
            "--usb" => a.usb = value == "on",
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

/// Joint goals at `t_s`: the default pose plus sinusoids on femur and knee (as `physics_bench`).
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

/// Counts heap allocations, per control tick (all threads).
struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

// SAFETY: forwards to the system allocator unchanged; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller upholds `GlobalAlloc::alloc`'s contract.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: as for `realloc`'s contract.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// CPU time of this thread (Linux `/proc/thread-self/schedstat`).
fn thread_cpu() -> Option<Duration> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: u64 = s.split_whitespace().next()?.parse().ok()?;
    Some(Duration::from_nanos(ns))
}

struct Run {
    wall: Duration,
    cpu: Option<Duration>,
    ticks: u64,
    steps: u64,
    servo_reads: u64,
    imu_reads: u64,
    imu_bytes: u64,
    allocations: u64,
    distance_m: f64,
    fallen: bool,
}

fn sync_write(buf: &mut [u8], address: u16, len: u16, data: &[[u8; 4]; JOINTS]) -> usize {
    let entries: [(u8, &[u8]); JOINTS] =
        std::array::from_fn(|i| (i as u8, &data[i][..usize::from(len)]));
    dxl::encode_sync_write(buf, address, len, &entries).unwrap_or(0)
}

fn run(args: &Args) -> Result<Run, String> {
    let config = WorldConfig {
        dt_s: args.dt_ms / 1000.0,
        solver_iterations: args.iterations,
        joint_model: args.model,
        ..WorldConfig::default()
    };
    let plant = PhysicsPlant::dyret(config).map_err(|e| e.to_string())?;
    let default = plant.description().default_pose_rad;
    let mut sim = SimConfig::default();
    if !args.usb {
        sim.servo_usb = None;
        sim.imu_usb = None;
    }
    let (robot, _mti) = SimRobot::dyret_with_mti(plant, sim, MtiConfig::default());
    let start_pos = robot
        .with_plant_as::<PhysicsPlant, _>(|p| p.ground_truth().position_m)
        .unwrap_or_default();
    let mut bus = robot.servo_port();
    let mut imu = robot.imu_port();
    let mut buf = [0u8; 512];
    let mut chunk = [0u8; 512];
    let ticks_of = |rad: f64| (units::rad_to_ticks(rad).unwrap_or(0) + 2048).to_le_bytes();

    // Set-up (not timed): Return Delay Time 0, goals at the start pose, torque on.
    let mut data = [[0u8; 4]; JOINTS];
    let n = sync_write(&mut buf, 9, 1, &data);
    bus.write_all(&buf[..n]);
    for (j, d) in data.iter_mut().enumerate() {
        *d = ticks_of(default[j]);
    }
    let n = sync_write(&mut buf, 116, 4, &data);
    bus.write_all(&buf[..n]);
    let n = sync_write(&mut buf, 64, 1, &[[1, 0, 0, 0]; JOINTS]);
    bus.write_all(&buf[..n]);
    robot.advance_by(Duration::from_millis(10));
    bus.clear_input();

    let mut entries = [dxl::BulkReadEntry {
        id: 0,
        address: 124,
        length: 23,
    }; JOINTS + 1];
    for (id, e) in entries.iter_mut().enumerate().take(JOINTS) {
        e.id = id as u8;
    }
    entries[JOINTS] = dxl::BulkReadEntry {
        id: dyret_sim::robot::BOARD_ID,
        address: 128,
        length: 47,
    };
    let mut read_req = [0u8; 128];
    let read_len = dxl::encode_bulk_read(&mut read_req, &entries).map_err(|e| format!("{e:?}"))?;
    let mut rx = StreamDecoder::<2048>::new();
    let tick = Duration::from_millis(10);
    let ticks = (args.seconds * 100.0).round() as u64;
    let (mut servo_reads, mut imu_reads, mut imu_bytes) = (0u64, 0u64, 0u64);
    let allocations0 = ALLOCATIONS.load(Ordering::Relaxed);
    let cpu0 = thread_cpu();
    let t0 = Instant::now();
    for k in 0..ticks {
        let start = robot.now();
        let q = goals(&default, k as f64 * 0.01);
        for (j, d) in data.iter_mut().enumerate() {
            *d = ticks_of(q[j]);
        }
        let n = sync_write(&mut buf, 116, 4, &data);
        bus.write_all(&buf[..n]);
        bus.write_all(&read_req[..read_len]);
        let mut replies = 0;
        while replies < JOINTS + 1 {
            let got = bus.read(&mut chunk, Duration::from_millis(5));
            servo_reads += 1;
            if got == 0 {
                return Err(format!("reply timed out at tick {k}"));
            }
            rx.feed(&chunk[..got], |e| {
                if let Event::Packet { .. } = e {
                    replies += 1;
                }
            });
        }
        loop {
            let got = imu.read(&mut chunk, Duration::ZERO);
            if got == 0 {
                break;
            }
            imu_reads += 1;
            imu_bytes += got as u64;
        }
        robot.advance_to(start.after(tick));
    }
    let wall = t0.elapsed();
    let allocations = ALLOCATIONS.load(Ordering::Relaxed) - allocations0;
    let cpu = match (cpu0, thread_cpu()) {
        (Some(a), Some(b)) => Some(b.saturating_sub(a)),
        _ => None,
    };
    let gt = robot
        .with_plant_as::<PhysicsPlant, _>(|p| p.ground_truth())
        .ok_or("not a PhysicsPlant")?;
    let d = [
        gt.position_m[0] - start_pos[0],
        gt.position_m[1] - start_pos[1],
    ];
    Ok(Run {
        wall,
        cpu,
        ticks,
        steps: (args.seconds / (args.dt_ms / 1000.0)).round() as u64,
        servo_reads,
        imu_reads,
        imu_bytes,
        allocations,
        distance_m: (d[0] * d[0] + d[1] * d[1]).sqrt(),
        fallen: gt.fallen,
    })
}

fn main() {
    let args = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("stack_bench: {e}");
            std::process::exit(2);
        }
    };
    println!(
        "stack_bench: {} s simulated, dt {} ms, {} solver iterations, {:?} joints, USB delivery {}",
        args.seconds,
        args.dt_ms,
        args.iterations,
        args.model,
        if args.usb { "on" } else { "off" }
    );
    let r = match run(&args) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("stack_bench: {e}");
            std::process::exit(1);
        }
    };
    let per = |d: Duration, n: u64| d.as_secs_f64() * 1e6 / n.max(1) as f64;
    if let Some(cpu) = r.cpu {
        println!(
            "1 world, 1 thread, CPU time: real-time factor {:.1}x, {:.2} us/physics step, {:.1} us/control tick",
            args.seconds / cpu.as_secs_f64(),
            per(cpu, r.steps),
            per(cpu, r.ticks)
        );
    }
    println!(
        "1 world, 1 thread, wall time: real-time factor {:.1}x, {:.2} us/physics step, {:.1} us/control tick",
        args.seconds / r.wall.as_secs_f64(),
        per(r.wall, r.steps),
        per(r.wall, r.ticks)
    );
    println!(
        "  per tick: {:.1} servo-port reads, {:.1} IMU reads ({:.1} bytes), {:.1} heap allocations; moved {:.3} m, fallen {}",
        r.servo_reads as f64 / r.ticks as f64,
        r.imu_reads as f64 / r.ticks as f64,
        r.imu_bytes as f64 / r.ticks as f64,
        r.allocations as f64 / r.ticks as f64,
        r.distance_m,
        r.fallen
    );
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
    let ok: Vec<&Run> = results.iter().filter_map(|r| r.as_ref().ok()).collect();
    let cpu: f64 = ok
        .iter()
        .filter_map(|r| r.cpu)
        .map(|d| d.as_secs_f64())
        .sum();
    let steps: u64 = ok.iter().map(|r| r.steps).sum();
    let ticks: u64 = ok.iter().map(|r| r.ticks).sum();
    println!(
        "{n} worlds, {n} threads, wall time: aggregate real-time factor {:.1}x ({:.1}x per world), {} failed",
        args.seconds * ok.len() as f64 / wall,
        args.seconds / wall,
        n - ok.len()
    );
    if cpu > 0.0 {
        println!(
            "{n} worlds, {n} threads, CPU time: {:.1}x real time per busy core, {:.2} us/physics step, {:.1} us/control tick",
            args.seconds * ok.len() as f64 / cpu,
            cpu * 1e6 / steps.max(1) as f64,
            cpu * 1e6 / ticks.max(1) as f64
        );
    }
}
