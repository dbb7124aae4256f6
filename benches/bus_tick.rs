//! Bytes on the wire and bus time of one DyRET control tick at 1 Mbaud, through the simulator's
//! mock bus in simulated time, next to the minimum the protocol allows for the same data.
//!
//! A tick: one Sync Write of 12 goal positions (116, 4 bytes), one read of the 12 servos' state
//! block (124–146, 23 bytes: PWM, current, velocity, position, trajectories, voltage, temperature;
//! the span the original code read) and one read of the actuator board's state block (128–174,
//! 47 bytes). Run with `cargo bench -p dyret --bench bus_tick`.

use std::time::Duration;

use dyret::actuators::ActuatorBoard;
use dyret::dynamixel::{BulkReadEntry, BusConfig, DynamixelBus, BROADCAST_ID};
use dyret::transport::mock::{SimConfig, SimRobot};
use dyret::transport::{wire_time, Transport};
use dyret_firmware_protocol::control_table::{actuator_board as ab, mx};
use dyret_firmware_protocol::dynamixel::packet_len;
use dyret_sim::devices::{EmulatedActuatorBoard, EmulatedServo, ServoModel};
use dyret_sim::plant::SimplePlant;
use dyret_sim::SimPort;

const TICKS: usize = 1000;
const BAUD: u32 = 1_000_000;
const SERVOS: [u8; 12] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11];
const BOARD: u8 = ab::DEFAULT_ID;
const SERVO_LEN: usize = mx::STATE_BLOCK_LEN as usize;
const BOARD_LEN: usize = ab::STATE_BLOCK_LEN as usize;

#[derive(Clone, Copy, PartialEq)]
enum Read {
    /// Sync Read of the servos + Read of the board.
    Sync,
    /// Fast Sync Read of the servos (probed, with fallback) + Read of the board.
    Fast,
    /// One Bulk Read: the 12 servos' blocks and the board's.
    Bulk,
}

struct Scenario {
    name: &'static str,
    return_delay_raw: u8,
    read: Read,
    fast_capable_servos: bool,
}

/// Wire bytes of the tick's packets with no stuffing and nothing between them.
fn minimum_bytes(read: Read) -> usize {
    let n = SERVOS.len();
    let sync_write = packet_len(4 + n * (1 + 4));
    let status = |data: usize| packet_len(1 + data);
    let servo_reads = match read {
        Read::Sync => packet_len(4 + n) + n * status(SERVO_LEN),
        // One reply from ID 254: ERR ID data CRC per device, the last CRC being the packet's.
        Read::Fast => packet_len(4 + n) + packet_len(n * (SERVO_LEN + 4) - 2),
        Read::Bulk => 0,
    };
    let board = match read {
        Read::Bulk => packet_len(5 * (n + 1)) + n * status(SERVO_LEN) + status(BOARD_LEN),
        _ => packet_len(4) + status(BOARD_LEN),
    };
    sync_write + servo_reads + board
}

fn robot(s: &Scenario) -> SimRobot {
    if !s.fast_capable_servos {
        return SimRobot::dyret();
    }
    let robot = SimRobot::new(SimplePlant::new(), SimConfig::default());
    for id in SERVOS {
        let model = if id % 3 == 0 {
            ServoModel::Mx64
        } else {
            ServoModel::Mx106
        };
        robot.add_device(Box::new(
            EmulatedServo::new(model, id, usize::from(id))
                .with_baud_code(3)
                .with_fast_read_supported(true),
        ));
    }
    robot.add_device(Box::new(EmulatedActuatorBoard::new(BOARD)));
    robot
}

struct Figures {
    bytes_mean: f64,
    bytes_max: u64,
    time_mean: Duration,
    time_max: Duration,
    errors: usize,
    /// The read actually used (Fast falls back to Sync where unsupported).
    used: Read,
}

fn tick(
    bus: &mut DynamixelBus<SimPort>,
    board: &ActuatorBoard,
    read: Read,
    goals: &[(u8, i64); 12],
    bulk: &[BulkReadEntry],
) -> usize {
    let mut errors = 0;
    if bus.sync_write_field(&mx::GOAL_POSITION, goals).is_err() {
        errors += 1;
    }
    match read {
        Read::Sync | Read::Fast => {
            let r = if read == Read::Fast {
                bus.sync_read_auto(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &SERVOS)
            } else {
                bus.sync_read(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &SERVOS)
            };
            errors += r.map_or(SERVOS.len(), |r| r.errors().count());
            if board.read_status(bus).is_err() {
                errors += 1;
            }
        }
        Read::Bulk => {
            errors += bus.bulk_read(bulk).map_or(13, |r| r.errors().count());
        }
    }
    errors
}

fn run(s: &Scenario) -> Figures {
    let robot = robot(s);
    let mut bus = DynamixelBus::new(robot.servo_port(), BusConfig::default());
    let found = bus.broadcast_ping().expect("scan");
    assert_eq!(found.len(), 13, "12 servos and the board");
    for id in SERVOS {
        bus.set_return_delay(id, Duration::from_micros(2 * u64::from(s.return_delay_raw)))
            .expect("return delay");
    }
    bus.learn_timing(BOARD).expect("board timing");
    bus.write(BROADCAST_ID, mx::TORQUE_ENABLE.address, &[1])
        .expect("torque on");
    let board = ActuatorBoard::connect(&mut bus, BOARD).expect("board");
    let mut bulk: Vec<BulkReadEntry> = SERVOS
        .iter()
        .map(|&id| BulkReadEntry {
            id,
            address: mx::STATE_BLOCK_ADDRESS,
            length: mx::STATE_BLOCK_LEN,
        })
        .collect();
    bulk.push(BulkReadEntry {
        id: BOARD,
        address: ab::STATE_BLOCK_ADDRESS,
        length: ab::STATE_BLOCK_LEN,
    });
    let mut goals = [(0u8, 2048i64); 12];
    for (g, id) in goals.iter_mut().zip(SERVOS) {
        g.0 = id;
    }
    // Warm-up tick (probes Fast Sync Read where asked).
    tick(&mut bus, &board, s.read, &goals, &bulk);

    let (mut bytes_sum, mut bytes_max) = (0u64, 0u64);
    let (mut time_sum, mut time_max) = (Duration::ZERO, Duration::ZERO);
    let mut errors = 0;
    for k in 0..TICKS {
        // A slow sine on every joint, so positions, velocities and currents vary.
        let phase = k as f64 * 0.01;
        for (i, g) in goals.iter_mut().enumerate() {
            g.1 = 2048 + (300.0 * (phase + i as f64).sin()) as i64;
        }
        let before = bus.stats();
        let t0 = Transport::now(bus.transport());
        errors += tick(&mut bus, &board, s.read, &goals, &bulk);
        let dt = Transport::now(bus.transport()) - t0;
        let after = bus.stats();
        let bytes =
            (after.bytes_written - before.bytes_written) + (after.bytes_read - before.bytes_read);
        bytes_sum += bytes;
        bytes_max = bytes_max.max(bytes);
        time_sum += dt;
        time_max = time_max.max(dt);
        // The rest of a 10 ms (100 Hz) period: the plant moves on.
        if let Some(rest) = Duration::from_millis(10).checked_sub(dt) {
            bus.transport().advance_by(rest);
        }
    }
    let used = match s.read {
        Read::Fast if bus.fast_sync_read_support(0) != Some(true) => Read::Sync,
        other => other,
    };
    Figures {
        used,
        bytes_mean: bytes_sum as f64 / TICKS as f64,
        bytes_max,
        time_mean: time_sum / TICKS as u32,
        time_max,
        errors,
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn main() {
    // `cargo bench` passes `--bench`; nothing to parse.
    let scenarios = [
        Scenario {
            name: "Sync Read + Read, factory return delay 500 µs",
            return_delay_raw: 250,
            read: Read::Sync,
            fast_capable_servos: false,
        },
        Scenario {
            name: "Sync Read + Read, return delay 0",
            return_delay_raw: 0,
            read: Read::Sync,
            fast_capable_servos: false,
        },
        Scenario {
            name: "one Bulk Read (servos + board), return delay 0",
            return_delay_raw: 0,
            read: Read::Bulk,
            fast_capable_servos: false,
        },
        Scenario {
            name: "Fast Sync Read + Read, return delay 0 (fast-capable servos)",
            return_delay_raw: 0,
            read: Read::Fast,
            fast_capable_servos: true,
        },
        Scenario {
            name: "Fast Sync Read probe on MX(2.0) (unsupported: falls back)",
            return_delay_raw: 0,
            read: Read::Fast,
            fast_capable_servos: false,
        },
    ];
    println!(
        "DyRET control tick at {} baud, 12 servos + actuator board, {TICKS} ticks through the mock bus (simulated time)",
        BAUD
    );
    println!(
        "tick = Sync Write goals (12 × 4 B at 116) + servo state 124–146 (12 × 23 B) + board state 128–174 (47 B)\n"
    );
    println!(
        "{:<62} {:>10} {:>9} {:>10} {:>9} {:>9} {:>10} {:>7}",
        "scenario",
        "bytes mean",
        "bytes max",
        "time mean",
        "time max",
        "min bytes",
        "min time",
        "errors"
    );
    for s in &scenarios {
        let f = run(s);
        let min = minimum_bytes(f.used);
        let min_time = wire_time(min, BAUD);
        println!(
            "{:<62} {:>10.1} {:>9} {:>8.3}ms {:>7.3}ms {:>9} {:>8.3}ms {:>7}",
            s.name,
            f.bytes_mean,
            f.bytes_max,
            ms(f.time_mean),
            ms(f.time_max),
            min,
            ms(min_time),
            f.errors
        );
    }
    println!(
        "\nmin = the same packets with no stuffing and no gaps (return delay 0, no host turnaround): bytes × 10 bit / baud.\n\
         time = simulated time from the first instruction byte to the last reply byte received; the Sync Write gets no reply."
    );
}
