//! A steady-state control tick through `DynamixelBus` allocates nothing: one tick's traffic with the
//! simulated robot is recorded, then replayed by an allocation-free transport while a wrapping
//! global allocator counts.
mod common;

use std::time::Duration;

use dyret::actuators::ActuatorBoard;
use dyret::dynamixel::{BusConfig, DynamixelBus};
use dyret::transport::mock::SimRobot;
use dyret::transport::{Transport, TransportError};
use dyret_firmware_protocol::control_table::mx;

use common::counting_alloc::{allocations, Counting};

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Records what each instruction got back.
struct Recorder<T> {
    inner: T,
    exchanges: Vec<Vec<u8>>,
}

impl<T: Transport> Transport for Recorder<T> {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        self.exchanges.push(Vec::new());
        self.inner.write_all(bytes)
    }
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        let n = self.inner.read(buf, timeout)?;
        if let Some(last) = self.exchanges.last_mut() {
            last.extend_from_slice(&buf[..n]);
        }
        Ok(n)
    }
    fn clear_input(&mut self) -> Result<(), TransportError> {
        self.inner.clear_input()
    }
    fn baud_rate(&self) -> u32 {
        self.inner.baud_rate()
    }
    fn now(&self) -> Duration {
        self.inner.now()
    }
    fn name(&self) -> &str {
        "recorder"
    }
}

/// Plays the recorded replies back, one exchange per instruction, without allocating.
struct Replay {
    exchanges: Vec<Vec<u8>>,
    next: usize,
    current: usize,
    pos: usize,
    now: Duration,
}

impl Transport for Replay {
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        self.current = self.next;
        self.next = (self.next + 1) % self.exchanges.len();
        self.pos = 0;
        self.now += Duration::from_micros(10 * bytes.len() as u64);
        Ok(())
    }
    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> Result<usize, TransportError> {
        let reply = &self.exchanges[self.current];
        let n = (reply.len() - self.pos).min(buf.len());
        if n == 0 {
            self.now += timeout;
            return Ok(0);
        }
        buf[..n].copy_from_slice(&reply[self.pos..self.pos + n]);
        self.pos += n;
        self.now += Duration::from_micros(10 * n as u64);
        Ok(n)
    }
    fn clear_input(&mut self) -> Result<(), TransportError> {
        Ok(())
    }
    fn baud_rate(&self) -> u32 {
        1_000_000
    }
    fn now(&self) -> Duration {
        self.now
    }
    fn name(&self) -> &str {
        "replay"
    }
}

const SERVOS: [u8; 12] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11];

/// One control tick: Sync Write of goals, Sync Read of the state block, the board's state.
fn tick<T: Transport>(bus: &mut DynamixelBus<T>, board: &ActuatorBoard, k: i64) -> usize {
    let mut goals = [(0u8, 0i64); 12];
    for (g, id) in goals.iter_mut().zip(SERVOS) {
        *g = (id, 2048 + (k % 7) * i64::from(id));
    }
    bus.sync_write_field(&mx::GOAL_POSITION, &goals).unwrap();
    let mut ok = 0;
    {
        let r = bus
            .sync_read(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &SERVOS)
            .unwrap();
        for &id in &SERVOS {
            if let Some(Ok(ticks)) = r.field(id, &mx::PRESENT_POSITION) {
                ok += usize::from(ticks >= 0);
            }
        }
    }
    let status = board.read_status(bus).unwrap();
    ok + usize::from(status.check().is_ok())
}

#[test]
fn a_control_tick_does_not_allocate() {
    let robot = SimRobot::dyret();
    let recorder = Recorder {
        inner: robot.servo_port(),
        exchanges: Vec::new(),
    };
    let mut bus = DynamixelBus::new(recorder, BusConfig::default());
    let board = ActuatorBoard::new(20);
    // Record one tick.
    assert_eq!(tick(&mut bus, &board, 0), 13);
    let exchanges = std::mem::take(&mut bus.transport_mut().exchanges);
    assert_eq!(exchanges.len(), 3, "sync write, sync read, board read");

    let replay = Replay {
        exchanges,
        next: 0,
        current: 0,
        pos: 0,
        now: Duration::ZERO,
    };
    let mut bus = DynamixelBus::new(replay, BusConfig::default());
    // Warm-up: buffers reach their steady size.
    assert_eq!(tick(&mut bus, &board, 0), 13);
    let before = allocations();
    let mut good = 0;
    for k in 1..=200 {
        good += tick(&mut bus, &board, k);
    }
    let after = allocations();
    assert_eq!(good, 200 * 13);
    assert_eq!(after - before, 0, "a steady-state tick allocated");
}
