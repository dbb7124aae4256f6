//! Cost of the emulated bus per 100 Hz control tick: one Sync Write of 12 goals and one Bulk Read
//! of the servos' state block (124×23) and the board's (128×47), read as a driver would (whatever
//! a `read` returns: USB packets by default, single bytes with `--usb off`), on the kinematic
//! plant. Prints bytes on the wire, bus time per tick and the speed-up over real time (CPU time
//! of the thread and wall time).
//!
//! `cargo run -p dyret-sim --release --example tick_cost [-- --usb on|off]`

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use dyret_firmware_protocol::dynamixel::{self as dxl, Event, StreamDecoder};
use dyret_sim::plant::SimplePlant;
use dyret_sim::{SimConfig, SimRobot};

/// Counts heap allocations, to check that a control tick allocates nothing in the bus and devices.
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

/// CPU time of this thread (Linux `/proc/thread-self/schedstat`): the machine is shared.
fn thread_cpu() -> Option<Duration> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: u64 = s.split_whitespace().next()?.parse().ok()?;
    Some(Duration::from_nanos(ns))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let usb = !args.windows(2).any(|w| w[0] == "--usb" && w[1] == "off");
    let config = if usb {
        SimConfig::default()
    } else {
        SimConfig::byte_level()
    };
    let robot = SimRobot::dyret_with(SimplePlant::new(), config);
    let mut port = robot.servo_port();
    let mut buf = [0u8; 1024];
    // Return Delay Time 0 on every servo, as the robot configures them.
    for id in 0..12u8 {
        let n = dxl::encode_write(&mut buf, id, 9, &[0]).unwrap();
        port.write_all(&buf[..n]);
        port.read(&mut buf, Duration::from_millis(2));
        robot.advance_by(Duration::from_millis(2));
        port.clear_input();
    }
    let mut goals = [[0u8; 4]; 12];
    let mut entries: Vec<dxl::BulkReadEntry> = (0..12)
        .map(|id| dxl::BulkReadEntry {
            id,
            address: 124,
            length: 23,
        })
        .collect();
    entries.push(dxl::BulkReadEntry {
        id: 20,
        address: 128,
        length: 47,
    });
    let mut read_req = [0u8; 128];
    let read_len = dxl::encode_bulk_read(&mut read_req, &entries).unwrap();
    let mut rx = StreamDecoder::<2048>::new();
    let ticks = 2_000u32;
    let tick = Duration::from_millis(10);
    let mut wire_bytes = 0usize;
    let mut bus_time = Duration::ZERO;
    let mut reads = 0u64;
    let cpu0 = thread_cpu();
    let mut allocations = 0;
    let wall = Instant::now();
    for k in 0..ticks {
        let start = robot.now();
        for (j, g) in goals.iter_mut().enumerate() {
            *g = (2048 + ((k as i32 + j as i32) % 200 - 100)).to_le_bytes();
        }
        let sw: [(u8, &[u8]); 12] = std::array::from_fn(|i| (i as u8, &goals[i][..]));
        let n = dxl::encode_sync_write(&mut buf, 116, 4, &sw).unwrap();
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        port.write_all(&buf[..n]);
        port.write_all(&read_req[..read_len]);
        wire_bytes += n + read_len;
        let mut replies = 0;
        let mut chunk = [0u8; 256];
        while replies < 13 {
            let got = port.read(&mut chunk, Duration::from_millis(5));
            reads += 1;
            assert!(got > 0, "reply timed out at tick {k}");
            wire_bytes += got;
            rx.feed(&chunk[..got], |e| {
                if let Event::Packet { .. } = e {
                    replies += 1;
                }
            });
        }
        bus_time += robot.now().since(start);
        robot.advance_to(start.after(tick));
        if k > 0 {
            // The first tick may still grow buffers.
            allocations += ALLOCATIONS.load(Ordering::Relaxed) - before;
        }
    }
    let wall = wall.elapsed();
    let cpu = thread_cpu().zip(cpu0).map(|(b, a)| b.saturating_sub(a));
    let simulated = tick * ticks;
    // The same robot without bus traffic: plant steps and device ticks only.
    let idle = Instant::now();
    robot.advance_by(simulated);
    let idle = idle.elapsed();
    println!(
        "{ticks} ticks, USB delivery {}: {} bytes/tick on the wire, {:.1} reads/tick, bus busy {:.0} µs/tick, {:.1} µs wall/tick, {:.0}x real time",
        if usb { "on" } else { "off" },
        wire_bytes / ticks as usize,
        reads as f64 / f64::from(ticks),
        bus_time.as_secs_f64() * 1e6 / f64::from(ticks),
        wall.as_secs_f64() * 1e6 / f64::from(ticks),
        simulated.as_secs_f64() / wall.as_secs_f64()
    );
    if let Some(cpu) = cpu {
        println!(
            "CPU time: {:.1} µs/tick, {:.0}x real time; {:.2} heap allocations per tick in the bus and devices",
            cpu.as_secs_f64() * 1e6 / f64::from(ticks),
            simulated.as_secs_f64() / cpu.as_secs_f64(),
            allocations as f64 / f64::from(ticks - 1)
        );
    }
    println!(
        "idle (no bus traffic): {:.1} µs wall/tick, {:.0}x real time",
        idle.as_secs_f64() * 1e6 / f64::from(ticks),
        simulated.as_secs_f64() / idle.as_secs_f64()
    );
}
