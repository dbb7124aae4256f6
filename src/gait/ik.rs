//! Inverse and forward kinematics of one DyRET leg for the current leg lengths.
//!
//! Leg frame (mm): origin at the coxa axis point, x sideways *outward* (for a left leg the reference's
//! frame, for a right leg its mirror image, so one solver serves all legs), y forward, z up.
//!
//! The coxa turns the leg plane about the y axis: the femur joint sits `coxa_mm` from the origin
//! along the plane's downward direction `(sin φ, 0, −cos φ)`. In that plane (forward y, distance `d`
//! down the plane from the femur joint) the femur and the tibia form a two-link arm. Knees point to the
//! body centre: backward on the front legs, forward on the rear legs (as in the original code and the
//! URDF's default pose).
//!
//! Output angles follow the URDF's signs (dyret-model.md §1 "Signs", joint axes identical on all
//! legs, 0 rad with the leg straight down): `coxa_rad` positive moves the foot to the body's −x (left):
//! outward for left legs, inward for right legs; `femur_rad` and `tibia_rad` positive swing the foot
//! backward. So the front legs have `tibia_rad ≤ 0` and the rear legs `tibia_rad ≥ 0`.

use super::params::LegExtensions;
use super::spline::Vec3;
use super::Leg;

/// Coxa length (coxa axis → femur joint), mm.
pub const COXA_MM: f64 = 72.0;
/// Femur length at zero extension, mm.
pub const FEMUR_BASE_MM: f64 = 185.0;
/// Tibia length at zero extension, mm.
pub const TIBIA_BASE_MM: f64 = 255.0;

/// Tolerance on the reach limits, mm: absorbs rounding at the boundary (acos is ill-conditioned
/// at a straight or fully folded knee, so a round trip there moves the foot by ~1e-5 mm).
const REACH_TOLERANCE_MM: f64 = 1e-4;

/// Why a foot target has no solution.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum IkError {
    /// A coordinate is NaN or infinite.
    #[error("foot target is not finite: {x_mm}, {y_mm}, {z_mm} mm")]
    NonFinite {
        /// Target x, mm.
        x_mm: f64,
        /// Target y, mm.
        y_mm: f64,
        /// Target z, mm.
        z_mm: f64,
    },
    /// The target is nearer the coxa axis than the femur joint.
    #[error("foot target {radial_mm:.3} mm from the coxa axis, inside the coxa ({coxa_mm} mm)")]
    InsideCoxa {
        /// Distance of the target from the coxa (y) axis, mm.
        radial_mm: f64,
        /// Coxa length, mm.
        coxa_mm: f64,
    },
    /// The femur-joint-to-foot distance is outside what femur and tibia can span.
    #[error(
        "foot target {distance_mm:.3} mm from the femur joint, reach is {min_mm:.3}–{max_mm:.3} mm"
    )]
    Unreachable {
        /// Femur joint to target, mm.
        distance_mm: f64,
        /// Shortest reach |femur − tibia|, mm.
        min_mm: f64,
        /// Longest reach femur + tibia, mm.
        max_mm: f64,
    },
}

/// Joint angles of one leg, rad, in the URDF's sign convention (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointAngles {
    /// Coxa (hip abduction), rad.
    pub coxa_rad: f64,
    /// Femur (hip flexion), rad.
    pub femur_rad: f64,
    /// Tibia (knee), rad, relative to the femur.
    pub tibia_rad: f64,
}

/// One leg's segment lengths.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegGeometry {
    /// Coxa length, mm.
    pub coxa_mm: f64,
    /// Femur length including its extension, mm.
    pub femur_mm: f64,
    /// Tibia length including its extension, mm.
    pub tibia_mm: f64,
}

impl LegGeometry {
    /// DyRET's leg with the given actuator extensions.
    pub fn new(ext: LegExtensions) -> LegGeometry {
        LegGeometry {
            coxa_mm: COXA_MM,
            femur_mm: FEMUR_BASE_MM + ext.femur_mm,
            tibia_mm: TIBIA_BASE_MM + ext.tibia_mm,
        }
    }

    /// Shortest and longest femur-joint-to-foot distance, mm.
    pub fn reach_mm(&self) -> (f64, f64) {
        (
            (self.femur_mm - self.tibia_mm).abs(),
            self.femur_mm + self.tibia_mm,
        )
    }

    /// The foot position for joint angles `q` of leg `leg`.
    pub fn forward(&self, leg: Leg, q: JointAngles) -> Vec3 {
        let phi = if leg.is_left() {
            q.coxa_rad
        } else {
            -q.coxa_rad
        };
        let (a, b) = (self.femur_mm, self.tibia_mm);
        let knee = q.femur_rad + q.tibia_rad;
        let y = -a * q.femur_rad.sin() - b * knee.sin();
        let d = a * q.femur_rad.cos() + b * knee.cos();
        let radial = self.coxa_mm + d;
        [radial * phi.sin(), y, -radial * phi.cos()]
    }

    /// Joint angles placing the foot of `leg` at `foot_mm`, or why that is impossible.
    pub fn inverse(&self, leg: Leg, foot_mm: Vec3) -> Result<JointAngles, IkError> {
        let [x, y, z] = foot_mm;
        if !(x.is_finite() && y.is_finite() && z.is_finite()) {
            return Err(IkError::NonFinite {
                x_mm: x,
                y_mm: y,
                z_mm: z,
            });
        }
        let radial = x.hypot(z);
        if radial < self.coxa_mm - REACH_TOLERANCE_MM {
            return Err(IkError::InsideCoxa {
                radial_mm: radial,
                coxa_mm: self.coxa_mm,
            });
        }
        let d = (radial - self.coxa_mm).max(0.0);
        let distance = d.hypot(y);
        let (min, max) = self.reach_mm();
        if distance < min - REACH_TOLERANCE_MM || distance > max + REACH_TOLERANCE_MM {
            return Err(IkError::Unreachable {
                distance_mm: distance,
                min_mm: min,
                max_mm: max,
            });
        }
        Ok(self.solve(leg, x.atan2(-z), d, y))
    }

    /// Like [`inverse`](Self::inverse) but never fails: the target is first moved to the nearest point
    /// of the workspace along simple rules, and the flag says whether it was moved.
    ///
    /// The clamp: non-finite coordinates become 0; a target inside the coxa is pushed out radially to
    /// the femur joint's circle (straight down if it is on the axis); then, in the leg plane, a target
    /// beyond reach is pulled towards the femur joint to the longest reach and one too close is pushed
    /// away to the shortest reach (straight down the plane if it sits on the joint).
    pub fn inverse_clamped(&self, leg: Leg, foot_mm: Vec3) -> (JointAngles, bool) {
        let mut clamped = false;
        let [x, y, z] = foot_mm.map(|v| {
            if v.is_finite() {
                v
            } else {
                clamped = true;
                0.0
            }
        });
        let radial = x.hypot(z);
        let phi = if radial > 0.0 { x.atan2(-z) } else { 0.0 };
        let mut d = radial - self.coxa_mm;
        if d < 0.0 {
            clamped |= d < -REACH_TOLERANCE_MM;
            d = 0.0;
        }
        let mut y = y;
        let distance = d.hypot(y);
        let (min, max) = self.reach_mm();
        if distance > max {
            clamped |= distance > max + REACH_TOLERANCE_MM;
            let k = max / distance;
            d *= k;
            y *= k;
        } else if distance < min {
            clamped |= distance < min - REACH_TOLERANCE_MM;
            if distance > 0.0 {
                let k = min / distance;
                d *= k;
                y *= k;
            } else {
                d = min;
            }
        }
        (self.solve(leg, phi, d, y), clamped)
    }

    /// The two-link solution in the leg plane; `d`, `y` are assumed within reach (cosines are clamped
    /// so rounding at the boundary cannot produce NaN).
    fn solve(&self, leg: Leg, phi: f64, d: f64, y: f64) -> JointAngles {
        let (a, b) = (self.femur_mm, self.tibia_mm);
        let l2 = d * d + y * y;
        let l = l2.sqrt();
        let cos_inner = ((a * a + b * b - l2) / (2.0 * a * b)).clamp(-1.0, 1.0);
        let bend = core::f64::consts::PI - cos_inner.acos();
        let cos_hip = if l > 0.0 {
            ((a * a + l2 - b * b) / (2.0 * a * l)).clamp(-1.0, 1.0)
        } else {
            1.0
        };
        let hip = cos_hip.acos();
        // Angle of the femur-joint → foot line from straight down, positive backward.
        let line = (-y).atan2(d);
        let (femur, tibia) = if leg.is_front() {
            (line + hip, -bend)
        } else {
            (line - hip, bend)
        };
        JointAngles {
            coxa_rad: if leg.is_left() { phi } else { -phi },
            femur_rad: femur,
            tibia_rad: tibia,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::spline::{norm, sub};
    use proptest::prelude::*;

    fn geometry(f: f64, t: f64) -> LegGeometry {
        LegGeometry::new(LegExtensions::new(f, t).unwrap())
    }

    #[test]
    fn straight_leg_is_all_zero() {
        let g = geometry(0.0, 0.0);
        for leg in Leg::ALL {
            let q = g.inverse(leg, [0.0, 0.0, -512.0]).unwrap();
            assert!(
                q.coxa_rad.abs() < 1e-12 && q.femur_rad.abs() < 1e-6 && q.tibia_rad.abs() < 1e-6
            );
        }
    }

    #[test]
    fn signs_follow_the_urdf() {
        let g = geometry(0.0, 0.0);
        let foot = [80.0, 0.0, -430.0];
        // Feet 80 mm outward: + coxa on left legs, − on right legs (URDF default pose ±0.18).
        let fl = g.inverse(Leg::FrontLeft, foot).unwrap();
        let fr = g.inverse(Leg::FrontRight, foot).unwrap();
        let br = g.inverse(Leg::BackRight, foot).unwrap();
        assert!(fl.coxa_rad > 0.1 && fr.coxa_rad < -0.1);
        assert!((fl.coxa_rad + fr.coxa_rad).abs() < 1e-12);
        // Knees point to the body centre: front femur back (+) and knee forward (−); rear the reverse.
        assert!(fl.femur_rad > 0.0 && fl.tibia_rad < 0.0);
        assert!(br.femur_rad < 0.0 && br.tibia_rad > 0.0);
        // +femur swings the foot backward.
        let q = JointAngles {
            coxa_rad: 0.0,
            femur_rad: 0.1,
            tibia_rad: 0.0,
        };
        assert!(g.forward(Leg::FrontLeft, q)[1] < 0.0);
        // Knee position of the front leg is behind the hip (towards the body centre).
        let knee_y = -g.femur_mm * fl.femur_rad.sin();
        assert!(knee_y < 0.0);
    }

    #[test]
    fn urdf_default_pose_is_a_plausible_stance() {
        // dyret-model.md: front joint1 +0.71, joint2 −1.2 puts the foot well below and near the hip.
        let g = geometry(0.0, 0.0);
        let q = JointAngles {
            coxa_rad: 0.18,
            femur_rad: 0.71,
            tibia_rad: -1.2,
        };
        let p = g.forward(Leg::FrontLeft, q);
        let back = g.inverse(Leg::FrontLeft, p).unwrap();
        assert!((back.femur_rad - 0.71).abs() < 1e-9 && (back.tibia_rad + 1.2).abs() < 1e-9);
        assert!(p[0] > 0.0 && p[2] < -350.0);
    }

    #[test]
    fn dense_grid_round_trip() {
        let mut checked = 0;
        for (f, t) in [(0.0, 0.0), (25.0, 50.0), (50.0, 95.0)] {
            let g = geometry(f, t);
            for leg in Leg::ALL {
                for xi in -10..=20 {
                    for yi in -30..=30 {
                        for zi in -80..=-5 {
                            let p = [xi as f64 * 15.0, yi as f64 * 15.0, zi as f64 * 8.0];
                            match g.inverse(leg, p) {
                                Ok(q) => {
                                    let back = g.forward(leg, q);
                                    assert!(norm(sub(back, p)) < 0.01, "{p:?} -> {back:?}");
                                    checked += 1;
                                }
                                Err(IkError::Unreachable {
                                    distance_mm,
                                    min_mm,
                                    max_mm,
                                }) => {
                                    assert!(distance_mm < min_mm || distance_mm > max_mm);
                                }
                                Err(IkError::InsideCoxa { radial_mm, .. }) => {
                                    assert!(radial_mm < COXA_MM)
                                }
                                Err(e) => panic!("{e}"),
                            }
                        }
                    }
                }
            }
        }
        assert!(checked > 100_000, "{checked}");
    }

    #[test]
    fn non_finite_and_unreachable_are_typed_errors_and_clamp_is_finite() {
        let g = geometry(0.0, 0.0);
        assert!(matches!(
            g.inverse(Leg::FrontLeft, [f64::NAN, 0.0, -400.0]),
            Err(IkError::NonFinite { .. })
        ));
        assert!(matches!(
            g.inverse(Leg::FrontLeft, [0.0, 0.0, -600.0]),
            Err(IkError::Unreachable { .. })
        ));
        assert!(matches!(
            g.inverse(Leg::FrontLeft, [0.0, 0.0, -10.0]),
            Err(IkError::InsideCoxa { .. })
        ));
        for p in [
            [0.0, 0.0, -600.0],
            [0.0, 0.0, 0.0],
            [0.0, 0.0, -72.0],
            [0.0, 1e6, 0.0],
            [f64::NAN, f64::INFINITY, -400.0],
            [0.0, 0.0, -100.0],
        ] {
            for leg in Leg::ALL {
                let (q, clamped) = g.inverse_clamped(leg, p);
                assert!(clamped, "{p:?}");
                assert!(
                    q.coxa_rad.is_finite() && q.femur_rad.is_finite() && q.tibia_rad.is_finite()
                );
                // The clamped pose is a reachable foot position that the strict solver accepts.
                let reached = g.forward(leg, q);
                let again = g.inverse(leg, reached).unwrap();
                assert!(norm(sub(g.forward(leg, again), reached)) < 0.01);
            }
        }
        // Beyond reach straight down: the clamp extends the leg fully along the same line.
        let (q, _) = g.inverse_clamped(Leg::BackLeft, [0.0, 0.0, -600.0]);
        let p = g.forward(Leg::BackLeft, q);
        assert!(norm(sub(p, [0.0, 0.0, -512.0])) < 1e-6, "{p:?}");
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]
        #[test]
        fn round_trip_within_0_01_mm(
            f in 0.0f64..=50.0, t in 0.0f64..=95.0,
            x in -300.0f64..300.0, y in -400.0f64..400.0, z in -700.0f64..-50.0,
            leg in 0usize..4,
        ) {
            let g = geometry(f, t);
            let leg = Leg::ALL[leg];
            let p = [x, y, z];
            match g.inverse(leg, p) {
                Ok(q) => prop_assert!(norm(sub(g.forward(leg, q), p)) < 0.01),
                Err(_) => {
                    let (q, clamped) = g.inverse_clamped(leg, p);
                    prop_assert!(clamped);
                    let reached = g.forward(leg, q);
                    prop_assert!(g.inverse(leg, reached).is_ok());
                }
            }
        }

        #[test]
        fn round_trip_from_joint_space(
            f in 0.0f64..=50.0, t in 0.0f64..=95.0,
            coxa in -1.2f64..1.2, femur in -1.5f64..1.5, bend in 0.01f64..2.8,
            leg in 0usize..4,
        ) {
            let g = geometry(f, t);
            let leg = Leg::ALL[leg];
            let tibia = if leg.is_front() { -bend } else { bend };
            let q = JointAngles { coxa_rad: coxa, femur_rad: femur, tibia_rad: tibia };
            let p = g.forward(leg, q);
            if let Ok(back) = g.inverse(leg, p) {
                prop_assert!(norm(sub(g.forward(leg, back), p)) < 0.01);
                // The plane solution is unique when the foot is below the femur joint.
                let d = g.femur_mm * femur.cos() + g.tibia_mm * (femur + tibia).cos();
                if d > 1.0 {
                    prop_assert!((back.tibia_rad - tibia).abs() < 1e-6);
                }
            }
        }
    }
}
