//! The loop's clock: the wall clock on the robot, the simulated clock (paced) on the simulator.

use std::time::{Duration, Instant};

#[cfg(feature = "sim")]
use crate::control::SimClock;
use crate::control::{Clock, WallClock};

/// How fast the simulated clock may run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SimSpeed {
    /// At most this many times wall time (1 = real time).
    Times(f64),
    /// As fast as the CPU allows.
    Max,
}

impl std::str::FromStr for SimSpeed {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "max" {
            return Ok(Self::Max);
        }
        match s.parse::<f64>() {
            Ok(x) if x.is_finite() && x > 0.0 => Ok(Self::Times(x)),
            _ => Err(format!("{s:?}: expected a positive number or \"max\"")),
        }
    }
}

/// When one tick started.
#[derive(Debug, Clone, Copy)]
pub struct TickTime {
    /// Loop time (simulated on the sim), s.
    pub t_s: f64,
    /// How late the tick started against its wall-clock due time, s (0 at `max` speed).
    pub late_s: f64,
}

/// The loop's clock: [`WallClock`] on hardware, [`SimClock`] paced on the sim.
pub enum LoopClock {
    /// Real time.
    Wall {
        /// The clock.
        clock: WallClock,
        /// Its start.
        start: Instant,
    },
    /// Simulated time, never ahead of `speed` × wall time.
    #[cfg(feature = "sim")]
    Sim {
        /// The clock (advances the physics).
        clock: SimClock,
        /// The pace.
        speed: SimSpeed,
        /// Wall time at the start.
        wall_start: Instant,
        /// The period.
        period: Duration,
        /// Ticks so far.
        ticks: u32,
    },
}

impl LoopClock {
    /// A wall clock at `period`.
    pub fn wall(period: Duration) -> Self {
        Self::Wall {
            clock: WallClock::new(period),
            start: Instant::now(),
        }
    }

    /// The simulated clock of `robot` at `period`, paced to `speed`. Its ticks fall on whole
    /// multiples of `period` of simulated time (the robot is first advanced to the next one),
    /// so their phase against the plant's steps and the devices' clocks is the same however
    /// long start-up took.
    #[cfg(feature = "sim")]
    pub fn sim(robot: dyret_sim::SimRobot, period: Duration, speed: SimSpeed) -> Self {
        let p = period.as_nanos().max(1);
        let now = robot.now().as_duration().as_nanos();
        let aligned = now.div_ceil(p).saturating_mul(p);
        robot.advance_to(dyret_sim::clock::SimTime::ZERO.after(Duration::from_nanos(
            u64::try_from(aligned).unwrap_or(u64::MAX),
        )));
        Self::Sim {
            clock: SimClock::new(robot, period),
            speed,
            wall_start: Instant::now(),
            period,
            ticks: 0,
        }
    }

    /// Waits for the next tick.
    pub fn wait(&mut self) -> TickTime {
        match self {
            Self::Wall { clock, start } => {
                let t_s = clock.wait_next_tick();
                TickTime {
                    t_s,
                    late_s: (start.elapsed().as_secs_f64() - t_s).max(0.0),
                }
            }
            #[cfg(feature = "sim")]
            Self::Sim {
                clock,
                speed,
                wall_start,
                period,
                ticks,
            } => {
                let due_sim = period.saturating_mul(*ticks);
                *ticks = ticks.saturating_add(1);
                let due_wall = match speed {
                    SimSpeed::Times(x) => Some(due_sim.div_f64(*x)),
                    SimSpeed::Max => None,
                };
                if let Some(due) = due_wall {
                    let elapsed = wall_start.elapsed();
                    if elapsed < due {
                        std::thread::sleep(due - elapsed);
                    }
                }
                let t_s = clock.wait_next_tick();
                let late_s = due_wall.map_or(0.0, |due| {
                    (wall_start.elapsed().as_secs_f64() - due.as_secs_f64()).max(0.0)
                });
                TickTime { t_s, late_s }
            }
        }
    }
}
