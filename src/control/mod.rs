//! The control loop's building blocks: the [`Clock`] (wall clock on the robot, [`SimClock`] in
//! simulation) and the [`Robot`], the facade that owns the devices and does every tick's I/O
//! ([`Robot::sense`] into a [`Sensed`], [`Robot::write_goals`]) and everything else the loop
//! does to the devices.
//!
//! What to make of what was sensed — the safety rules, the modes, the gait — is the control
//! loop's (`daemon::control_loop`), the one on the robot and in simulation.

mod robot;
mod sensed;
pub(crate) mod servo_bus;
#[cfg(feature = "sim")]
mod sim_clock;

pub use robot::Robot;
pub use sensed::{Sensed, ServoReading};
pub use servo_bus::profile_velocity_raw;
#[cfg(feature = "sim")]
pub use sim_clock::SimClock;

use std::time::{Duration, Instant};

use crate::dynamixel::BusError;
use crate::robot::ConversionError;

/// When the next control tick is due, and waiting for it.
pub trait Clock {
    /// Waits until the next tick is due and returns its time since the clock started, s.
    /// A tick that is already late returns at once (and counts as an overrun).
    fn wait_next_tick(&mut self) -> f64;
    /// Ticks that were already due when [`Clock::wait_next_tick`] was called.
    fn overruns(&self) -> u64;
}

/// The robot's clock: real time, fixed period, sleeping between ticks.
#[derive(Debug)]
pub struct WallClock {
    start: Instant,
    period: Duration,
    ticks: u64,
    overruns: u64,
}

impl WallClock {
    /// A clock ticking every `period`, starting now (the first tick is due at once).
    pub fn new(period: Duration) -> Self {
        Self {
            start: Instant::now(),
            period,
            ticks: 0,
            overruns: 0,
        }
    }
}

impl Clock for WallClock {
    fn wait_next_tick(&mut self) -> f64 {
        let due_of = |ticks: u64| {
            self.period
                .saturating_mul(u32::try_from(ticks).unwrap_or(u32::MAX))
        };
        let mut due = due_of(self.ticks);
        let elapsed = self.start.elapsed();
        if elapsed < due {
            std::thread::sleep(due - elapsed);
        } else if self.ticks > 0 && elapsed > due + self.period / 2 {
            self.overruns += 1;
            if elapsed >= due + self.period && !self.period.is_zero() {
                // Whole periods behind (a stall): skip the missed ticks instead of running the
                // backlog back to back, so the gait gets the real time, not a compressed one.
                let now = elapsed.as_nanos() / self.period.as_nanos();
                self.ticks = u64::try_from(now).unwrap_or(u64::MAX);
                due = due_of(self.ticks);
            }
        }
        self.ticks += 1;
        due.as_secs_f64()
    }

    fn overruns(&self) -> u64 {
        self.overruns
    }
}

/// Why a goal write failed.
#[derive(Debug, thiserror::Error)]
pub enum ControlError {
    /// The bus itself failed (transport, encoding) during the Sync Write.
    #[error("servo bus: {0}")]
    Bus(#[from] BusError),
    /// The gait produced an angle with no nearest allowed value (NaN).
    #[error("goal: {0}")]
    Goal(#[from] ConversionError),
}

#[cfg(test)]
mod tests {
    use super::robot::tilt_of;

    #[test]
    fn tilt_of_level_and_tipped() {
        assert!(tilt_of([1.0, 0.0, 0.0, 0.0]).abs() < 1e-12);
        let h = std::f64::consts::FRAC_PI_4;
        // 90° about x.
        let q = [h.cos(), h.sin(), 0.0, 0.0];
        assert!((tilt_of(q) - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        // Yaw alone is no tilt.
        let q = [h.cos(), 0.0, 0.0, h.sin()];
        assert!(tilt_of(q).abs() < 1e-9);
    }
}
