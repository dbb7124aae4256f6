//! DyRET's wiring on its servo bus: the facts that the daemon, its drivers and the simulated
//! robot all rely on, written once.
//!
//! Joint order everywhere (servo IDs, target arrays, the calibration file): legs FL, FR, BR, BL,
//! each coxa, femur, tibia — joint `3 · leg + kind` is the servo with that ID in the default
//! wiring. The actuator channels' facts (which segment, stroke) are
//! [`Channel`](crate::control_table::actuator_board::Channel)'s.

use crate::control_table::mx::MxModel;

/// Servo joints: 4 legs × coxa, femur, tibia.
pub const JOINT_COUNT: usize = 12;

/// Whether joint `joint` (0–11) is a coxa (hip abduction) joint.
#[must_use]
pub const fn is_coxa(joint: usize) -> bool {
    joint.is_multiple_of(3)
}

/// The servo model at joint `joint`: MX-64 at the coxas (0, 3, 6, 9), MX-106 at the femurs and
/// knees.
#[must_use]
pub const fn servo_model(joint: usize) -> MxModel {
    if is_coxa(joint) {
        MxModel::Mx64
    } else {
        MxModel::Mx106
    }
}

/// The actuator board's ID on the bus (its factory default; the servos use 0–11).
pub const BOARD_ID: u8 = crate::control_table::actuator_board::DEFAULT_ID;

/// The servo bus's Dynamixel Baud Rate code on DyRET: 3 = 1 Mbit/s.
pub const SERVO_BAUD_CODE: u8 = 3;

/// How fast the linear actuators change a leg's length, mm/s (about: the full 95 mm tibia stroke
/// takes about 95 s).
pub const ACTUATOR_SPEED_MM_S: f64 = 1.0;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coxas_are_mx64_the_rest_mx106() {
        let models: [MxModel; JOINT_COUNT] = core::array::from_fn(servo_model);
        for (j, m) in models.iter().enumerate() {
            let want = if [0, 3, 6, 9].contains(&j) {
                MxModel::Mx64
            } else {
                MxModel::Mx106
            };
            assert_eq!(*m, want, "joint {j}");
        }
    }
}
