//! Fault injection: what can go wrong between the devices and the host, on request and
//! deterministically for a seed.
//!
//! Reply faults act on the status bytes a device sends *as the host receives them*: the device
//! (and, in a Sync/Bulk Read, the devices after it) transmitted a whole packet and keep their
//! timing; only what reaches the host changes. Every counted fault applies to the next `replies`
//! status packets of its ID and then disappears, so the transaction after it is clean.

use std::time::Duration;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A fault to inject (see [`crate::robot::SimRobot::inject`]).
#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    /// The byte at `index` of each of the next `replies` status packets of `id` is lost
    /// (an index past the end drops nothing). Later bytes keep their arrival times.
    DropReplyByte {
        /// Device ID.
        id: u8,
        /// Byte index in the status packet (0 = first header byte).
        index: usize,
        /// How many replies.
        replies: u32,
    },
    /// The byte at `index` of each of the next `replies` status packets of `id` is XORed with
    /// `xor` (an index past the end changes nothing).
    FlipReplyByte {
        /// Device ID.
        id: u8,
        /// Byte index in the status packet.
        index: usize,
        /// Bits to flip.
        xor: u8,
        /// How many replies.
        replies: u32,
    },
    /// The next status packet of `id` has its CRC low byte XORed with 0xFF.
    GarbleCrc {
        /// Device ID.
        id: u8,
    },
    /// The next `replies` status packets of `id` start `extra` later than they should (a
    /// device that is slow to answer; in a Sync Read the devices after it wait for it).
    DelayReplies {
        /// Device ID.
        id: u8,
        /// Added to the return delay.
        extra: Duration,
        /// How many replies.
        replies: u32,
    },
    /// Device `id`'s replies never reach the bus (it still executes instructions), until
    /// injected again with `silent: false`.
    Silence {
        /// Device ID.
        id: u8,
        /// On or off.
        silent: bool,
    },
    /// From now on every reply byte (of `id`, or of every device) is dropped with probability
    /// `drop_probability` or has one random bit flipped with probability `flip_probability`,
    /// drawn from a ChaCha8 generator seeded with `seed`. Probabilities of 0 turn it off.
    RandomReplyCorruption {
        /// Only this device, or all.
        id: Option<u8>,
        /// Seed of the generator.
        seed: u64,
        /// Per byte.
        drop_probability: f64,
        /// Per byte.
        flip_probability: f64,
    },
    /// Latch Hardware Error Status bits on device `id` (alert bit in its every status; a
    /// servo turns torque off if a bit is in its Shutdown item). Cleared by Reboot.
    HardwareAlert {
        /// Device ID.
        id: u8,
        /// Hardware Error Status bits.
        bits: u8,
    },
    /// The IMU line's device is not polled for `duration` from now (it sends nothing; bytes
    /// to it are still delivered).
    StallImu {
        /// How long.
        duration: Duration,
    },
    /// Jam (or free) linear actuator `channel` in the plant: it stops moving whatever the motor
    /// does, so the board's stuck rule fires. Needs a plant with that hook
    /// ([`crate::plant::SimplePlant`] or [`crate::world::PhysicsPlant`]).
    JamActuator {
        /// Actuator channel 0–7.
        channel: usize,
        /// Jammed or free.
        jammed: bool,
    },
    /// Set servo joint `joint`'s temperature in the plant (overheating). Needs
    /// [`crate::plant::SimplePlant`] or [`crate::world::PhysicsPlant`].
    Overheat {
        /// Joint 0–11.
        joint: usize,
        /// New temperature, °C.
        temperature_c: f64,
    },
    /// The emulated motion capture loses sight of the robot's rigid body for `duration` from
    /// now (its frames go on, the body untracked).
    OccludeMocap {
        /// How long.
        duration: Duration,
    },
    /// The emulated motion capture sends each frame `latency` after its capture, for `duration`
    /// from now (an overloaded Motive PC or network).
    DelayMocap {
        /// Capture to transmission.
        latency: Duration,
        /// How long.
        duration: Duration,
    },
    /// The emulated motion capture sends no frame for `duration` from now.
    DropMocap {
        /// How long.
        duration: Duration,
    },
    /// Push the trunk: an impulse (N·s, world frame) at its centre of mass and an angular
    /// impulse (N·m·s), over the next physics step. Needs [`crate::world::PhysicsPlant`].
    PushTrunk {
        /// Linear impulse, N·s.
        impulse_n_s: [f64; 3],
        /// Angular impulse, N·m·s.
        angular_impulse_n_m_s: [f64; 3],
    },
}

/// Why a fault could not be injected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FaultError {
    /// No device with that ID is on the bus.
    #[error("no device with ID {0} on the bus")]
    NoSuchDevice(u8),
    /// The plant has no hook for this fault.
    #[error("the plant does not support this fault ({0})")]
    UnsupportedByPlant(&'static str),
    /// A probability outside 0..=1 or not finite.
    #[error("probability {0} outside 0..=1")]
    BadProbability(f64),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Counted {
    Drop(usize),
    Flip(usize, u8),
    GarbleCrc,
    Delay(Duration),
}

#[derive(Debug, Clone)]
struct Pending {
    id: u8,
    remaining: u32,
    kind: Counted,
}

#[derive(Debug, Clone)]
struct Random {
    id: Option<u8>,
    rng: ChaCha8Rng,
    drop_probability: f64,
    flip_probability: f64,
}

/// What the faults do to one reply: extra delay, and which bytes are lost (`keep[i]`).
#[derive(Debug, Default)]
pub(crate) struct ReplyPlan {
    pub extra_delay: Duration,
    pub any_dropped: bool,
    pub keep: Vec<bool>,
}

/// The faults in force on one bus (and the IMU line).
#[derive(Debug, Clone, Default)]
pub(crate) struct FaultState {
    pending: Vec<Pending>,
    silent: [u64; 4],
    random: Option<Random>,
}

impl FaultState {
    pub fn add_counted(&mut self, fault: &Fault) {
        let (id, remaining, kind) = match *fault {
            Fault::DropReplyByte { id, index, replies } => (id, replies, Counted::Drop(index)),
            Fault::FlipReplyByte {
                id,
                index,
                xor,
                replies,
            } => (id, replies, Counted::Flip(index, xor)),
            Fault::GarbleCrc { id } => (id, 1, Counted::GarbleCrc),
            Fault::DelayReplies { id, extra, replies } => (id, replies, Counted::Delay(extra)),
            _ => return,
        };
        if remaining > 0 {
            self.pending.push(Pending {
                id,
                remaining,
                kind,
            });
        }
    }

    pub fn set_silent(&mut self, id: u8, silent: bool) {
        let (word, bit) = (usize::from(id / 64), id % 64);
        if silent {
            self.silent[word] |= 1 << bit;
        } else {
            self.silent[word] &= !(1 << bit);
        }
    }

    pub fn is_silent(&self, id: u8) -> bool {
        self.silent[usize::from(id / 64)] & (1 << (id % 64)) != 0
    }

    pub fn set_random(
        &mut self,
        id: Option<u8>,
        seed: u64,
        drop_probability: f64,
        flip_probability: f64,
    ) -> Result<(), FaultError> {
        for p in [drop_probability, flip_probability] {
            if !(0.0..=1.0).contains(&p) {
                return Err(FaultError::BadProbability(p));
            }
        }
        self.random = (drop_probability > 0.0 || flip_probability > 0.0).then(|| Random {
            id,
            rng: ChaCha8Rng::seed_from_u64(seed),
            drop_probability,
            flip_probability,
        });
        Ok(())
    }

    pub fn clear(&mut self) {
        *self = Self::default();
    }

    /// Applies the faults of `id` to a reply in place; fills `plan` and uses up one count each.
    pub fn corrupt(&mut self, id: u8, bytes: &mut [u8], plan: &mut ReplyPlan) {
        plan.extra_delay = Duration::ZERO;
        plan.any_dropped = false;
        plan.keep.clear();
        plan.keep.resize(bytes.len(), true);
        let n = bytes.len();
        for p in self.pending.iter_mut().filter(|p| p.id == id) {
            match p.kind {
                Counted::Drop(i) => {
                    if let Some(k) = plan.keep.get_mut(i) {
                        *k = false;
                        plan.any_dropped = true;
                    }
                }
                Counted::Flip(i, xor) => {
                    if let Some(b) = bytes.get_mut(i) {
                        *b ^= xor;
                    }
                }
                Counted::GarbleCrc => {
                    if n >= 2 {
                        bytes[n - 2] ^= 0xFF;
                    }
                }
                Counted::Delay(d) => plan.extra_delay += d,
            }
            p.remaining -= 1;
        }
        self.pending.retain(|p| p.remaining > 0);
        if let Some(r) = self
            .random
            .as_mut()
            .filter(|r| r.id.is_none_or(|x| x == id))
        {
            for (b, keep) in bytes.iter_mut().zip(plan.keep.iter_mut()) {
                let roll: f64 = r.rng.random();
                if roll < r.drop_probability {
                    *keep = false;
                    plan.any_dropped = true;
                } else if roll < r.drop_probability + r.flip_probability {
                    let bit: u32 = r.rng.random_range(0..8);
                    *b ^= 1 << bit;
                }
            }
        }
    }
}
