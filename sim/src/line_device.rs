//! The seam for serial devices that are not on the Dynamixel bus (the MTi-30 on its own line).
//!
//! A [`LineDevice`] sees the host's bytes as they arrive and, when polled, may put bytes on its
//! output [`Line`] at any time not before `now`. The robot polls it at every plant step and right
//! after delivering host bytes, so a device that answers "immediately" answers within one byte time
//! of the request plus whatever processing delay it chooses to model.

use crate::clock::SimTime;
use crate::plant::Plant;
use crate::wire::Line;

/// A device on its own UART line.
pub trait LineDevice: Send {
    /// Host bytes that arrived at `now` (in arrival order; may be part of a message).
    fn on_bytes(&mut self, now: SimTime, bytes: &[u8]);

    /// Called at every plant step (and after `on_bytes`): send whatever is due by `now` on `out`
    /// at `baud` (e.g. `out.send(now, frame, baud)`), reading the plant for measurements.
    fn poll(&mut self, now: SimTime, plant: &dyn Plant, out: &mut Line, baud: u32);
}
