//! The robot layer: which joints DyRET has, and its calibration (ticks ↔ radians, actuator lengths).
//!
//! Joint order everywhere (servo IDs, arrays of targets, the calibration file): legs FL, FR, BR, BL,
//! each coxa, femur, tibia — index `3 · leg + kind`, the servo IDs 0–11 of the default wiring.

pub mod calibrate;
pub mod calibration;

pub use calibration::{Calibration, CalibrationError, ConversionError, Goal, LengthGoal, Ticks};

use std::fmt;

/// DyRET's wiring facts, written once for the daemon and the simulator: the number of servo
/// joints, the actuator board's ID, the actuators' speed.
pub use dyret_firmware_protocol::dyret::{ACTUATOR_SPEED_MM_S, BOARD_ID, JOINT_COUNT};

/// The legs, in the robot's order (shared with the gait).
pub use crate::gait::Leg;

/// Short lower-case name of a leg as used in joint names: `fl`, `fr`, `br`, `bl`.
#[must_use]
pub fn leg_short_name(leg: Leg) -> &'static str {
    match leg {
        Leg::FrontLeft => "fl",
        Leg::FrontRight => "fr",
        Leg::BackRight => "br",
        Leg::BackLeft => "bl",
    }
}

/// The three joints of a leg.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum JointKind {
    /// Hip abduction (MX-64).
    Coxa,
    /// Hip flexion (MX-106).
    Femur,
    /// Knee (MX-106).
    Tibia,
}

impl JointKind {
    /// All kinds in order.
    pub const ALL: [JointKind; 3] = [JointKind::Coxa, JointKind::Femur, JointKind::Tibia];

    /// Lower-case name: `coxa`, `femur`, `tibia`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            JointKind::Coxa => "coxa",
            JointKind::Femur => "femur",
            JointKind::Tibia => "tibia",
        }
    }
}

/// One servo joint: a leg and a kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Joint {
    /// The leg.
    pub leg: Leg,
    /// Which of its joints.
    pub kind: JointKind,
}

impl Joint {
    /// All 12 joints in order (index = position in this array).
    pub const ALL: [Joint; JOINT_COUNT] = {
        let mut all = [Joint {
            leg: Leg::FrontLeft,
            kind: JointKind::Coxa,
        }; JOINT_COUNT];
        let mut i = 0;
        while i < JOINT_COUNT {
            all[i] = Joint {
                leg: Leg::ALL[i / 3],
                kind: JointKind::ALL[i % 3],
            };
            i += 1;
        }
        all
    };

    /// The joint at `index` (0–11).
    #[must_use]
    pub const fn from_index(index: usize) -> Option<Joint> {
        if index < JOINT_COUNT {
            Some(Self::ALL[index])
        } else {
            None
        }
    }

    /// Index 0–11 (`3 · leg + kind`).
    #[must_use]
    pub fn index(self) -> usize {
        self.leg.index() * 3 + self.kind as usize
    }

    /// The name used in the calibration file and in messages, e.g. `fl_coxa`.
    #[must_use]
    pub fn name(self) -> String {
        format!("{}_{}", leg_short_name(self.leg), self.kind.name())
    }
}

impl fmt::Display for Joint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}_{}", leg_short_name(self.leg), self.kind.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_order_and_names() {
        for (i, joint) in Joint::ALL.iter().enumerate() {
            assert_eq!(joint.index(), i);
            assert_eq!(Joint::from_index(i), Some(*joint));
        }
        assert_eq!(Joint::from_index(12), None);
        assert_eq!(Joint::ALL[0].name(), "fl_coxa");
        assert_eq!(Joint::ALL[4].name(), "fr_femur");
        assert_eq!(Joint::ALL[8].to_string(), "br_tibia");
        assert_eq!(Joint::ALL[9].name(), "bl_coxa");
        assert_eq!(JOINT_COUNT, crate::gait::JOINTS);
    }
}
