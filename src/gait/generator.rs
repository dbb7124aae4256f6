//! The gait generator: a phenotype built once from (genotype, complexity, morphology), then joint
//! targets for all 12 joints and the commanded foot positions at any time, without allocating.
//!
//! A foot's commanded position in its leg frame (see [`ik`](super::ik)) is
//! `neutral + trajectory(leg phase) + wag(t)`: the neutral foot is 80 mm outward of the coxa axis,
//! 30 mm further back on the rear legs, at the ground height `z = −430 − 0.8·(femur ext + tibia ext)`
//! mm of the original code; the wag is a body-frame offset (x to the right), so it enters a left leg's
//! outward x with the opposite sign.

use super::ik::{JointAngles, LegGeometry};
use super::params::{gene, Complexity, GaitParams, Genotype, LegExtensions, MORPHOLOGY_PARAMS};
use super::spline::Vec3;
use super::trajectory::{wrap_unit, Trajectory};
use super::wag::Wag;
use super::GaitError;
use super::Leg;

/// Joints a gait drives (DyRET's joint count).
pub const JOINTS: usize = crate::robot::JOINT_COUNT;
/// Neutral foot position sideways, outward of the coxa axis, mm.
pub const FOOT_OUTWARD_MM: f64 = 80.0;
/// Extra backward shift of the rear legs' neutral foot, mm.
pub const REAR_FOOT_BACK_MM: f64 = 30.0;
/// Ground height at zero extension, mm below the coxa axis point.
pub const GROUND_BASE_Z_MM: f64 = -430.0;
/// Ground height change per mm of total leg extension (the original code's factor).
pub const GROUND_PER_EXTENSION: f64 = 0.8;

/// The ground height (z of a foot on the ground in the leg frame) for the given extensions, mm.
pub fn ground_z_mm(ext: LegExtensions) -> f64 {
    GROUND_BASE_Z_MM - GROUND_PER_EXTENSION * (ext.femur_mm + ext.tibia_mm)
}

/// What the generator commands at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointTargets {
    /// Joint angles in servo order: legs FL, FR, BR, BL; per leg coxa, femur, tibia (rad, URDF signs).
    pub joints_rad: [f64; JOINTS],
    /// Commanded foot positions per leg (same order), in each leg's frame, mm.
    pub feet_mm: [Vec3; 4],
    /// Per leg: true while the foot is in its swing.
    pub in_air: [bool; 4],
    /// Per leg: true if the target was outside the workspace and the IK clamped it.
    pub clamped: [bool; 4],
}

impl JointTargets {
    /// The three joint angles of `leg`.
    pub fn leg(&self, leg: Leg) -> JointAngles {
        let i = 3 * leg.index();
        JointAngles {
            coxa_rad: self.joints_rad[i],
            femur_rad: self.joints_rad[i + 1],
            tibia_rad: self.joints_rad[i + 2],
        }
    }
}

/// A gait phenotype: everything the control loop needs to produce targets at time t.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gait {
    params: GaitParams,
    extensions: LegExtensions,
    geometry: LegGeometry,
    trajectory: Trajectory,
    wag: Wag,
    frequency_hz: f64,
    ground_z_mm: f64,
}

fn clamp_extension(v: f64, max: f64) -> f64 {
    if v.is_finite() {
        v.clamp(0.0, max)
    } else {
        0.0
    }
}

impl Gait {
    /// The gait of an evaluated genotype: `genes` (gait genes, and the morphology genes' leg
    /// lengths when there are any, else the default lengths) at `complexity` — the one way the
    /// robot turns a genotype into a gait, in an experiment and for a `walk`.
    ///
    /// # Errors
    /// A gene count or value the genotype refuses.
    pub fn from_genes(genes: &[f64], complexity: Complexity) -> Result<Gait, GaitError> {
        let g = Genotype::from_slice(genes)?;
        Ok(Gait::new(&g, complexity, LegExtensions::default()))
    }

    /// Build the phenotype. The leg extensions come from the morphology genes when the genotype has
    /// them, else from `extensions` (the robot's current or fixed leg lengths), clamped into the
    /// actuators' ranges (non-finite → 0).
    pub fn new(genotype: &Genotype, complexity: Complexity, extensions: LegExtensions) -> Gait {
        let params = GaitParams::decode(genotype, complexity);
        let raw = params.extensions_or(extensions);
        let extensions = LegExtensions {
            femur_mm: clamp_extension(raw.femur_mm, MORPHOLOGY_PARAMS[0].max),
            tibia_mm: clamp_extension(raw.tibia_mm, MORPHOLOGY_PARAMS[1].max),
        };
        let trajectory = Trajectory::new(
            [
                params.value(gene::GROUND_FRONT_Y),
                params.value(gene::GROUND_BACK_Y),
            ],
            [
                params.air_point(0),
                params.air_point(1),
                params.air_point(2),
            ],
            params.value(gene::LIFT_DURATION),
        );
        let wag = Wag {
            amplitude_x_mm: params.value(gene::WAG_AMPLITUDE_X),
            amplitude_y_mm: params.value(gene::WAG_AMPLITUDE_Y),
            phase_rad: params.value(gene::WAG_PHASE),
        };
        Gait {
            params,
            extensions,
            geometry: LegGeometry::new(extensions),
            trajectory,
            wag,
            frequency_hz: params.value(gene::FREQUENCY),
            ground_z_mm: ground_z_mm(extensions),
        }
    }

    /// The decoded parameters (gene order, ranges at this complexity).
    pub fn params(&self) -> &GaitParams {
        &self.params
    }

    /// The foot trajectory shared by all legs (trajectory frame).
    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    /// The wag parameters.
    pub fn wag(&self) -> &Wag {
        &self.wag
    }

    /// The leg extensions this gait walks with.
    pub fn extensions(&self) -> LegExtensions {
        self.extensions
    }

    /// The leg geometry used by the IK.
    pub fn geometry(&self) -> &LegGeometry {
        &self.geometry
    }

    /// Gait frequency, periods per second.
    pub fn frequency_hz(&self) -> f64 {
        self.frequency_hz
    }

    /// Gait period, s.
    pub fn period_s(&self) -> f64 {
        1.0 / self.frequency_hz
    }

    /// Ground height in the leg frame, mm.
    pub fn ground_z_mm(&self) -> f64 {
        self.ground_z_mm
    }

    /// Neutral foot position of `leg` in its leg frame, mm (trajectory origin).
    pub fn neutral_foot_mm(&self, leg: Leg) -> Vec3 {
        let back = if leg.is_front() {
            0.0
        } else {
            REAR_FOOT_BACK_MM
        };
        [FOOT_OUTWARD_MM, -back, self.ground_z_mm]
    }

    /// Position in the gait cycle, `t/T mod 1`.
    pub fn cycle_position(&self, t_s: f64) -> f64 {
        wrap_unit(t_s * self.frequency_hz)
    }

    /// Cycle phase of `leg` at `t_s`: stance on [0, 1 − lift), swing on [1 − lift, 1).
    pub fn leg_phase(&self, leg: Leg, t_s: f64) -> f64 {
        wrap_unit(self.cycle_position(t_s) + leg.phase_offset())
    }

    /// The commanded foot of `leg` at `t_s` in its leg frame (mm) and whether it is in the air.
    pub fn foot_mm(&self, leg: Leg, t_s: f64) -> (Vec3, bool) {
        let tau = self.cycle_position(t_s);
        let (wag_x, wag_y) = self.wag.offset_mm(tau);
        self.foot_with_wag(leg, tau, wag_x, wag_y)
    }

    fn foot_with_wag(&self, leg: Leg, tau: f64, wag_x: f64, wag_y: f64) -> (Vec3, bool) {
        let point = self.trajectory.at(wrap_unit(tau + leg.phase_offset()));
        let n = self.neutral_foot_mm(leg);
        let p = point.position_mm;
        // Body x points right; a left leg's outward x points left.
        let wag_out = if leg.is_left() { -wag_x } else { wag_x };
        (
            [n[0] + p[0] + wag_out, n[1] + p[1] + wag_y, n[2] + p[2]],
            point.in_air,
        )
    }

    /// Joint targets and commanded feet for all 12 joints at `t_s` (s since the gait started).
    ///
    /// No allocation; targets outside the workspace (impossible for decoded genotypes, see the tests)
    /// are clamped by [`LegGeometry::inverse_clamped`] and flagged in `out.clamped`.
    pub fn targets(&self, t_s: f64, out: &mut JointTargets) {
        let tau = self.cycle_position(t_s);
        let (wag_x, wag_y) = self.wag.offset_mm(tau);
        for leg in Leg::ALL {
            let i = leg.index();
            let (foot, in_air) = self.foot_with_wag(leg, tau, wag_x, wag_y);
            let (q, clamped) = self.geometry.inverse_clamped(leg, foot);
            out.feet_mm[i] = foot;
            out.in_air[i] = in_air;
            out.clamped[i] = clamped;
            out.joints_rad[3 * i] = q.coxa_rad;
            out.joints_rad[3 * i + 1] = q.femur_rad;
            out.joints_rad[3 * i + 2] = q.tibia_rad;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::params::{ALL_GENES, GAIT_GENES};
    use crate::gait::spline::{norm, sub};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_gait(rng: &mut ChaCha8Rng, c: f64, morphology: bool) -> Gait {
        let n = if morphology { ALL_GENES } else { GAIT_GENES };
        let genes: Vec<f64> = (0..n).map(|_| rng.random()).collect();
        Gait::new(
            &Genotype::from_slice(&genes).unwrap(),
            Complexity::new(c).unwrap(),
            LegExtensions::default(),
        )
    }

    #[test]
    fn at_most_one_foot_in_the_air_and_each_for_the_lift_duration() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let mut out = JointTargets::default();
        for _ in 0..300 {
            let gait = {
                let c = rng.random();
                random_gait(&mut rng, c, false)
            };
            let n = 20_000;
            let mut air_samples = [0usize; 4];
            let mut lift_order = Vec::new();
            let mut was = [true; 4];
            let t0: f64 = rng.random::<f64>() * 100.0;
            for k in 0..n {
                let t = t0 + gait.period_s() * k as f64 / n as f64;
                gait.targets(t, &mut out);
                let up = out.in_air.iter().filter(|&&a| a).count();
                assert!(up <= 1, "{up} feet in the air at t = {t}");
                for leg in Leg::ALL {
                    let i = leg.index();
                    air_samples[i] += out.in_air[i] as usize;
                    if out.in_air[i] && !was[i] && k > 0 {
                        lift_order.push(leg);
                    }
                    was[i] = out.in_air[i];
                }
            }
            let lift = gait.trajectory().lift_duration();
            for s in air_samples {
                assert!((s as f64 / n as f64 - lift).abs() < 2.0 / n as f64 + 1e-9);
            }
            // Lift order FL → BR → FR → BL, cyclically.
            let order = [
                Leg::FrontLeft,
                Leg::BackRight,
                Leg::FrontRight,
                Leg::BackLeft,
            ];
            for w in lift_order.windows(2) {
                let a = order.iter().position(|&l| l == w[0]).unwrap();
                assert_eq!(order[(a + 1) % 4], w[1]);
            }
        }
    }

    #[test]
    fn outputs_finite_reachable_unclamped_and_consistent_with_fk() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut out = JointTargets::default();
        let mut worst_joint_rad = 0.0f64;
        for case in 0..2000 {
            let gait = random_gait(&mut rng, 1.0, case % 2 == 0);
            for k in 0..200 {
                let t = gait.period_s() * k as f64 / 200.0;
                gait.targets(t, &mut out);
                assert!(out.joints_rad.iter().all(|q| q.is_finite()));
                assert_eq!(out.clamped, [false; 4], "case {case} t {t}");
                for leg in Leg::ALL {
                    let q = out.leg(leg);
                    let p = gait.geometry().forward(leg, q);
                    assert!(norm(sub(p, out.feet_mm[leg.index()])) < 0.01);
                    assert!(gait
                        .geometry()
                        .inverse(leg, out.feet_mm[leg.index()])
                        .is_ok());
                }
                for q in out.joints_rad {
                    worst_joint_rad = worst_joint_rad.max(q.abs());
                }
            }
        }
        // High air points with the shortest legs bend the knee to about 1.85 rad, past the URDF's
        // ±1.57 rad (the robot layer clamps to calibrated limits); nothing comes near a half turn.
        println!("largest |joint angle| {worst_joint_rad:.3} rad");
        assert!(worst_joint_rad < 2.0, "{worst_joint_rad}");
    }

    #[test]
    fn stance_feet_share_one_body_frame_velocity() {
        let mut rng = ChaCha8Rng::seed_from_u64(10);
        for _ in 0..200 {
            let gait = {
                let c = rng.random();
                random_gait(&mut rng, c, false)
            };
            let dt = gait.period_s() / 5000.0;
            for k in 0..500 {
                let t = gait.period_s() * k as f64 / 500.0;
                let mut velocities = Vec::new();
                for leg in Leg::ALL {
                    let (a, air_a) = gait.foot_mm(leg, t);
                    let (b, air_b) = gait.foot_mm(leg, t + dt);
                    if air_a || air_b {
                        continue;
                    }
                    let side = if leg.is_left() { -1.0 } else { 1.0 };
                    velocities.push([
                        side * (b[0] - a[0]) / dt,
                        (b[1] - a[1]) / dt,
                        (b[2] - a[2]) / dt,
                    ]);
                }
                for v in &velocities[1..] {
                    assert!(norm(sub(*v, velocities[0])) < 1e-4, "{velocities:?}");
                }
            }
        }
    }

    #[test]
    fn wag_leans_the_body_away_from_the_lifted_leg() {
        let mut g = [0.5; GAIT_GENES];
        g[gene::WAG_AMPLITUDE_X] = 1.0;
        g[gene::WAG_AMPLITUDE_Y] = 1.0;
        let gait = Gait::new(
            &Genotype::new(g).unwrap(),
            Complexity::new(0.0).unwrap(),
            LegExtensions::default(),
        );
        assert_eq!(gait.params().value(gene::WAG_PHASE), 0.0);
        let lift = gait.trajectory().lift_duration();
        for leg in Leg::ALL {
            // Mid-swing of `leg`: its phase is 1 − lift/2.
            let tau = wrap_unit(1.0 - lift / 2.0 - leg.phase_offset());
            let (wx, wy) = gait.wag().offset_mm(tau);
            // Feet shift towards the lifted leg, i.e. the body away from it.
            assert_eq!(wx < 0.0, leg.is_left(), "{leg:?} wx {wx}");
            assert_eq!(wy > 0.0, leg.is_front(), "{leg:?} wy {wy}");
            assert!(wx.abs() > 1.0 && wy.abs() > 2.0);
        }
    }

    #[test]
    fn neutral_placement_and_ground_height() {
        let gait = Gait::new(
            &Genotype::from_slice(&[0.5; ALL_GENES]).unwrap(),
            Complexity::new(0.0).unwrap(),
            LegExtensions::default(),
        );
        assert_eq!(gait.extensions(), LegExtensions::new(25.0, 47.5).unwrap());
        assert!((gait.ground_z_mm() - (-430.0 - 0.8 * 72.5)).abs() < 1e-12);
        assert_eq!(gait.neutral_foot_mm(Leg::BackLeft)[..2], [80.0, -30.0]);
        assert_eq!(gait.neutral_foot_mm(Leg::FrontRight)[..2], [80.0, 0.0]);
        // Phase 0 of FL: the foot is on the front ground point (50 mm at the default genotype).
        let (p, air) = gait.foot_mm(Leg::FrontLeft, 0.0);
        assert!(!air);
        let (wx, wy) = gait.wag().offset_mm(0.0);
        assert!((p[1] - (50.0 + wy)).abs() < 1e-9 && (p[0] - (80.0 - wx)).abs() < 1e-9);
        assert!((p[2] - gait.ground_z_mm()).abs() < 1e-12);
        // Fixed extensions are used when the genotype has no morphology genes, clamped into range.
        let fixed = Gait::new(
            &Genotype::uniform(0.5).unwrap(),
            Complexity::new(0.0).unwrap(),
            LegExtensions {
                femur_mm: 80.0,
                tibia_mm: f64::NAN,
            },
        );
        assert_eq!(fixed.extensions(), LegExtensions::new(50.0, 0.0).unwrap());
    }

    #[test]
    fn non_finite_time_gives_finite_targets() {
        let gait = Gait::new(
            &Genotype::uniform(0.5).unwrap(),
            Complexity::new(1.0).unwrap(),
            LegExtensions::default(),
        );
        let mut out = JointTargets::default();
        for t in [f64::NAN, f64::INFINITY, -1e300, 1e300] {
            gait.targets(t, &mut out);
            assert!(out.joints_rad.iter().all(|q| q.is_finite()));
        }
    }
}
