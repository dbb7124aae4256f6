//! Motive's coordinates to the robot's world frame.
//!
//! The robot's world frame is right-handed with z up (the simulator's and the gait's), and the
//! trunk faces its +y. Motive streams in a right-handed frame with y up by default (the floor is
//! its x–z plane) or, when set so, z up. A y-up pose is turned +90° about x (y becomes z, z
//! becomes −y), and so are the rigid body's own axes (Motive gives a new rigid body the
//! global axes: its y is up too); then they are turned about up by the heading offset, so that
//! the trunk's +y is the robot's forward whatever way the robot faced when the rigid body was
//! created.

use dyret_firmware_protocol::natnet::RigidBody;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use crate::config::UpAxis;
use crate::supervisor::sample::BodyPose;

/// The conversion of one configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Axes {
    up: UpAxis,
    /// The trunk's axes in the rigid body's (a turn about up).
    heading_offset: UnitQuaternion<f64>,
}

impl Axes {
    /// For Motive's `up` axis and the trunk's heading offset from the rigid body, degrees.
    #[must_use]
    pub fn new(up: UpAxis, heading_offset_deg: f64) -> Self {
        Self {
            up,
            heading_offset: UnitQuaternion::from_axis_angle(
                &Vector3::z_axis(),
                heading_offset_deg.to_radians(),
            ),
        }
    }

    /// The frame's turn that makes Motive's up the world's z.
    fn to_world(self) -> UnitQuaternion<f64> {
        match self.up {
            UpAxis::Y => {
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2)
            }
            UpAxis::Z => UnitQuaternion::identity(),
        }
    }

    /// The trunk's pose (world frame, z up) from a rigid body as Motive streams it.
    #[must_use]
    pub fn pose(self, body: &RigidBody) -> BodyPose {
        let r = self.to_world();
        let [x, y, z] = body.position.map(f64::from);
        let p = r * Vector3::new(x, y, z);
        let [qx, qy, qz, qw] = body.orientation.map(f64::from);
        let q = UnitQuaternion::from_quaternion(Quaternion::new(qw, qx, qy, qz));
        // The rigid body's own axes follow Motive's (y up for y-up): turned as the frame is.
        let q = r * q * r.inverse() * self.heading_offset;
        BodyPose {
            position_m: [p.x, p.y, p.z],
            orientation: [q.w, q.i, q.j, q.k],
        }
    }

    /// A rigid body as Motive would stream the trunk at `pose` (for the emulated server and
    /// tests): the inverse of [`pose`](Self::pose).
    #[must_use]
    pub fn motive_of(self, pose: &BodyPose) -> ([f32; 3], [f32; 4]) {
        let r_inv = self.to_world().inverse();
        let [x, y, z] = pose.position_m;
        let p = r_inv * Vector3::new(x, y, z);
        let [w, i, j, k] = pose.orientation;
        let q = UnitQuaternion::from_quaternion(Quaternion::new(w, i, j, k));
        let q = r_inv * q * self.heading_offset.inverse() * r_inv.inverse();
        (
            [p.x as f32, p.y as f32, p.z as f32],
            [q.i as f32, q.j as f32, q.k as f32, q.w as f32],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn body(position: [f32; 3], orientation: [f32; 4]) -> RigidBody {
        RigidBody {
            id: 1,
            position,
            orientation,
            mean_error: 0.0,
            params: 1,
        }
    }

    #[test]
    fn y_up_becomes_z_up_and_the_floor_is_x_y() {
        let a = Axes::new(UpAxis::Y, 0.0);
        // 0.4 m above the floor, 1 m along Motive's x, 2 m along its z.
        let p = a.pose(&body([1.0, 0.4, 2.0], [0.0, 0.0, 0.0, 1.0]));
        assert!((p.position_m[0] - 1.0).abs() < 1e-9);
        assert!((p.position_m[1] + 2.0).abs() < 1e-9);
        assert!((p.position_m[2] - 0.4).abs() < 1e-7);
        // A body turned 90° about Motive's up (y) turns 90° about the world's z.
        let s = std::f32::consts::FRAC_1_SQRT_2;
        let h0 = a.pose(&body([0.0; 3], [0.0, 0.0, 0.0, 1.0])).heading_rad();
        let h1 = a.pose(&body([0.0; 3], [0.0, s, 0.0, s])).heading_rad();
        let turn = (h1 - h0).rem_euclid(std::f64::consts::TAU);
        assert!((turn - std::f64::consts::FRAC_PI_2).abs() < 1e-6, "{turn}");
    }

    #[test]
    fn the_heading_offset_turns_the_trunk_about_up_and_the_round_trip_is_exact() {
        let a = Axes::new(UpAxis::Y, 90.0);
        let p = a.pose(&body([0.3, 0.4, -0.2], [0.0, 0.0, 0.0, 1.0]));
        let plain = Axes::new(UpAxis::Y, 0.0).pose(&body([0.3, 0.4, -0.2], [0.0, 0.0, 0.0, 1.0]));
        let d = (p.heading_rad() - plain.heading_rad()).rem_euclid(std::f64::consts::TAU);
        assert!((d - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        for up in [UpAxis::Y, UpAxis::Z] {
            let a = Axes::new(up, -30.0);
            let pose = BodyPose {
                position_m: [0.5, -0.25, 0.375],
                orientation: [0.9659258, 0.0, 0.0, 0.258819],
            };
            let (pos, q) = a.motive_of(&pose);
            let back = a.pose(&body(pos, q));
            for i in 0..3 {
                assert!((back.position_m[i] - pose.position_m[i]).abs() < 1e-6);
            }
            assert!((back.heading_rad() - pose.heading_rad()).abs() < 1e-6);
        }
    }
}
