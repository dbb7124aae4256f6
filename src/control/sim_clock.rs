//! The loop's clock on the simulated robot.

use std::time::Duration;

use dyret_sim::clock::SimTime;
use dyret_sim::SimRobot;

use super::Clock;

/// The simulated clock: waiting for the next tick advances the simulated robot (and its physics)
/// to it, so a simulated run goes as fast as the CPU allows and is deterministic.
#[derive(Debug)]
pub struct SimClock {
    robot: SimRobot,
    start: SimTime,
    period: Duration,
    ticks: u64,
    overruns: u64,
}

impl SimClock {
    /// A clock on `robot` ticking every `period`, starting at the robot's present time.
    pub fn new(robot: SimRobot, period: Duration) -> Self {
        let start = robot.now();
        Self {
            robot,
            start,
            period,
            ticks: 0,
            overruns: 0,
        }
    }
}

impl Clock for SimClock {
    fn wait_next_tick(&mut self) -> f64 {
        let offset = self
            .period
            .saturating_mul(u32::try_from(self.ticks).unwrap_or(u32::MAX));
        let due = self.start.after(offset);
        if self.robot.now() > due {
            self.overruns += 1;
        }
        self.robot.advance_to(due);
        self.ticks += 1;
        offset.as_secs_f64()
    }

    fn overruns(&self) -> u64 {
        self.overruns
    }
}
