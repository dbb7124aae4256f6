//! Recorded evaluations for the console's 3-D replay: the robot's geometry from its description,
//! and, per sample, where the trunk and every joint of every leg were.
//!
//! The points come from the samples' measured joint angles and leg lengths through the
//! description's kinematic chain (coxa axis point → femur joint → knee → foot centre, every joint
//! about its axis in the description, 0 rad with the leg straight down), placed by the sample's
//! trunk pose: the position source's pose where the sample has one (simulator ground truth,
//! motion capture), else the IMU's attitude over the origin at the height that puts the lowest
//! foot on the floor.

use std::path::Path;

use nalgebra::{Quaternion, Rotation3, Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::supervisor::journal::{read_journal, read_samples, ExperimentDir, JOURNAL_FILE};
use crate::supervisor::{Entry, SampleRecord};

/// The robot description the console draws by default (`calibration/dyret-robot.json`).
pub const DEFAULT_DESCRIPTION: &str = include_str!("../../calibration/dyret-robot.json");

/// Why a replay could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The robot description does not read.
    #[error("robot description: {0}")]
    Description(String),
    /// The experiment's journal or sample file does not read.
    #[error("{0}")]
    Journal(#[from] crate::supervisor::journal::JournalError),
    /// The attempt has no sample file (an experiment run with `--discard-samples`, or an attempt
    /// that never started).
    #[error("attempt {0} has no sample file")]
    NoSamples(u64),
}

#[derive(Debug, Clone, Deserialize)]
struct Description {
    trunk: TrunkDesc,
    legs: Vec<MountDesc>,
    leg: LegDesc,
}

#[derive(Debug, Clone, Deserialize)]
struct TrunkDesc {
    collision: BoxDesc,
}

#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq)]
struct BoxDesc {
    size_m: [f64; 3],
    centre_m: [f64; 3],
}

#[derive(Debug, Clone, Deserialize)]
struct MountDesc {
    name: String,
    coxa_axis_point_m: [f64; 3],
}

#[derive(Debug, Clone, Deserialize)]
struct LegDesc {
    coxa_length_m: f64,
    femur_length_m: f64,
    tibia_to_foot_centre_m: f64,
    foot_radius_m: f64,
    joints: [JointDesc; 3],
}

#[derive(Debug, Clone, Deserialize)]
struct JointDesc {
    axis: [f64; 3],
}

/// The robot's geometry as the console draws it.
#[derive(Debug, Clone)]
pub struct RobotGeometry {
    desc: Description,
}

/// What the page needs of the geometry to draw the robot (sent with every replay).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct GeometryView {
    /// The trunk's box: size and centre in the chassis frame, m.
    pub trunk_size_m: [f64; 3],
    /// Its centre.
    pub trunk_centre_m: [f64; 3],
    /// Foot sphere radius, m.
    pub foot_radius_m: f64,
    /// Leg names in joint order (FL, FR, BR, BL).
    pub legs: Vec<String>,
}

impl RobotGeometry {
    /// Reads a robot description (the simulator's format; fields the drawing does not use are
    /// ignored).
    ///
    /// # Errors
    /// [`ReplayError::Description`] naming what is wrong.
    pub fn from_json(text: &str) -> Result<Self, ReplayError> {
        let desc: Description =
            serde_json::from_str(text).map_err(|e| ReplayError::Description(e.to_string()))?;
        if desc.legs.len() != 4 {
            return Err(ReplayError::Description(format!(
                "{} legs; DyRET has 4",
                desc.legs.len()
            )));
        }
        let lengths = [
            desc.leg.coxa_length_m,
            desc.leg.femur_length_m,
            desc.leg.tibia_to_foot_centre_m,
            desc.leg.foot_radius_m,
        ];
        if lengths.iter().any(|l| !(l.is_finite() && *l >= 0.0)) {
            return Err(ReplayError::Description(
                "leg lengths must be finite and not negative".into(),
            ));
        }
        if desc
            .leg
            .joints
            .iter()
            .any(|j| Vector3::from(j.axis).norm() < 1e-9 || j.axis.iter().any(|a| !a.is_finite()))
        {
            return Err(ReplayError::Description(
                "a joint axis is zero or not finite".into(),
            ));
        }
        Ok(Self { desc })
    }

    /// DyRET as described in `calibration/dyret-robot.json`.
    pub fn dyret() -> Self {
        Self::from_json(DEFAULT_DESCRIPTION).expect("the shipped description reads")
    }

    /// The drawing's view of it.
    pub fn view(&self) -> GeometryView {
        GeometryView {
            trunk_size_m: self.desc.trunk.collision.size_m,
            trunk_centre_m: self.desc.trunk.collision.centre_m,
            foot_radius_m: self.desc.leg.foot_radius_m,
            legs: self.desc.legs.iter().map(|l| l.name.clone()).collect(),
        }
    }

    /// The points of every leg in the chassis frame, m: coxa axis point, femur joint, knee,
    /// foot centre; for joint angles `q` (servo order) and leg extensions `ext_mm` (femur, tibia
    /// per leg).
    pub fn legs_in_chassis(
        &self,
        q: &[f64; 12],
        ext_mm: Option<&[f64; 8]>,
    ) -> [[Vector3<f64>; 4]; 4] {
        let l = &self.desc.leg;
        let axis = |j: usize| Unit::new_normalize(Vector3::from(l.joints[j].axis));
        let down = Vector3::new(0.0, 0.0, -1.0);
        std::array::from_fn(|leg| {
            let (ef, et) = ext_mm.map_or((0.0, 0.0), |e| {
                (e[2 * leg] / 1000.0, e[2 * leg + 1] / 1000.0)
            });
            let p0 = Vector3::from(self.desc.legs[leg].coxa_axis_point_m);
            let r0 = Rotation3::from_axis_angle(&axis(0), q[3 * leg]);
            let p1 = p0 + r0 * down * l.coxa_length_m;
            let r1 = r0 * Rotation3::from_axis_angle(&axis(1), q[3 * leg + 1]);
            let p2 = p1 + r1 * down * (l.femur_length_m + ef);
            let r2 = r1 * Rotation3::from_axis_angle(&axis(2), q[3 * leg + 2]);
            let p3 = p2 + r2 * down * (l.tibia_to_foot_centre_m + et);
            [p0, p1, p2, p3]
        })
    }

    /// One replay frame from a sample.
    pub fn frame(&self, sample: &SampleRecord) -> Frame {
        let legs = self.legs_in_chassis(&sample.joint_position_rad, sample.actuator_mm.as_ref());
        let (rotation, position, tracked) = match &sample.body_pose {
            Some(pose) => {
                let [w, x, y, z] = pose.orientation;
                (
                    UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
                    Vector3::from(pose.position_m),
                    true,
                )
            }
            None => {
                let [roll, pitch, yaw] = sample.orientation_rad;
                let r = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
                let lowest = legs
                    .iter()
                    .map(|l| (r * l[3]).z)
                    .fold(f64::INFINITY, f64::min);
                let lift = self.desc.leg.foot_radius_m - lowest;
                (r, Vector3::new(0.0, 0.0, lift), false)
            }
        };
        let world = |p: &Vector3<f64>| round3(&(rotation * p + position));
        let q = rotation.quaternion();
        Frame {
            t: round(sample.time_s, 1e-4),
            trunk_position_m: round3(&position),
            trunk_orientation: [q.w, q.i, q.j, q.k].map(|v| round(v, 1e-6)),
            tracked,
            legs: legs.map(|l| l.map(|p| world(&p))),
        }
    }
}

fn round(v: f64, step: f64) -> f64 {
    (v / step).round() * step
}

fn round3(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z].map(|c| round(c, 1e-4))
}

/// The robot at one sample.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Frame {
    /// Time since the start of the evaluation, s.
    pub t: f64,
    /// The trunk's origin in the world, m.
    pub trunk_position_m: [f64; 3],
    /// Its orientation, unit quaternion (w, x, y, z).
    pub trunk_orientation: [f64; 4],
    /// Whether the pose is the position source's (else the IMU's attitude, placed on the floor).
    pub tracked: bool,
    /// Per leg (FL, FR, BR, BL): coxa axis point, femur joint, knee, foot centre, world frame, m.
    pub legs: [[[f64; 3]; 4]; 4],
}

/// A whole replay: the geometry and one frame per sample.
#[derive(Debug, Clone, Serialize)]
pub struct Replay {
    /// The experiment.
    pub experiment: String,
    /// The attempt (names the sample file).
    pub attempt: u64,
    /// The candidate.
    pub candidate: Option<u64>,
    /// The geometry to draw.
    pub geometry: GeometryView,
    /// The frames, in time order.
    pub frames: Vec<Frame>,
}

/// The replay of attempt `attempt` of the experiment in `dir`.
///
/// # Errors
/// The journal or the sample file does not read, or there is none.
pub fn load_replay(
    geometry: &RobotGeometry,
    dir: &Path,
    experiment: &str,
    attempt: u64,
) -> Result<Replay, ReplayError> {
    let path = dir.join(ExperimentDir::samples_name(attempt));
    if !path.exists() {
        return Err(ReplayError::NoSamples(attempt));
    }
    let samples = read_samples(&path)?;
    let candidate = evaluations(dir)?
        .into_iter()
        .find(|e| e.attempt == Some(attempt))
        .map(|e| e.candidate);
    Ok(Replay {
        experiment: experiment.to_string(),
        attempt,
        candidate,
        geometry: geometry.view(),
        frames: samples.iter().map(|s| geometry.frame(s)).collect(),
    })
}

/// One line of an experiment's history as the console lists it.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct HistoryLine {
    /// The journal line's number.
    pub seq: u64,
    /// `started`, `result`, `fault`, `action`, `maintenance`.
    pub kind: &'static str,
    /// The attempt, where the line concerns one (its samples are replayable if the file exists).
    pub attempt: Option<u64>,
    /// The candidate.
    pub candidate: u64,
    /// For people.
    pub text: String,
    /// Whether the attempt's sample file exists.
    pub replayable: bool,
}

/// The evaluations, faults and decisions in the journal of the experiment in `dir`.
///
/// # Errors
/// The journal does not read.
pub fn evaluations(dir: &Path) -> Result<Vec<HistoryLine>, ReplayError> {
    let journal = read_journal(&dir.join(JOURNAL_FILE))?;
    let has_samples = |attempt: u64| dir.join(ExperimentDir::samples_name(attempt)).exists();
    let mut out = Vec::new();
    for line in journal.lines {
        let (kind, attempt, candidate, text) = match line.entry {
            Entry::EvaluationStarted {
                attempt,
                id,
                reset_by,
            } => (
                "started",
                Some(attempt),
                id,
                format!(
                    "attempt {attempt}: candidate {id} started{}",
                    reset_by
                        .map(|o| format!(" (reset confirmed by {o})"))
                        .unwrap_or_default()
                ),
            ),
            Entry::EvaluationResult(rec) => (
                "result",
                Some(rec.attempt),
                rec.id,
                format!(
                    "attempt {}: {:.2} m/min, stability {:.4}, {:.3} m in {:.1} s{}",
                    rec.attempt,
                    rec.fitness.speed_m_per_min,
                    rec.fitness.stability,
                    rec.raw.distance_m,
                    rec.raw.duration_s,
                    if rec.raw.fell { ", fell" } else { "" }
                ),
            ),
            Entry::Fault {
                id, attempt, fault, ..
            } => ("fault", attempt, id, format!("fault: {fault}")),
            Entry::Action {
                id,
                stage,
                action,
                by,
                origin,
                ..
            } => (
                "action",
                None,
                id,
                format!(
                    "{} at {} by {}{}",
                    crate::daemon::operator::action_name(action),
                    stage.name(),
                    match by {
                        crate::supervisor::journal::Decider::Operator => "the operator",
                        crate::supervisor::journal::Decider::Policy => "the retry policy",
                    },
                    origin.map(|o| format!(" ({o})")).unwrap_or_default()
                ),
            ),
            Entry::Maintenance { id, action, error } => (
                "maintenance",
                None,
                id,
                match error {
                    None => format!("{} done", crate::daemon::operator::action_name(action)),
                    Some(e) => format!(
                        "{} failed: {e}",
                        crate::daemon::operator::action_name(action)
                    ),
                },
            ),
            _ => continue,
        };
        out.push(HistoryLine {
            seq: line.seq,
            kind,
            attempt,
            candidate,
            text,
            replayable: attempt.is_some_and(has_samples),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::supervisor::sample::BodyPose;

    fn close(a: [f64; 3], b: [f64; 3]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-3)
    }

    #[test]
    fn straight_legs_hang_below_their_mounts() {
        let g = RobotGeometry::dyret();
        let legs = g.legs_in_chassis(&[0.0; 12], None);
        let d = &g.desc.leg;
        let length = d.coxa_length_m + d.femur_length_m + d.tibia_to_foot_centre_m;
        for (leg, points) in legs.iter().enumerate() {
            let mount = Vector3::from(g.desc.legs[leg].coxa_axis_point_m);
            assert!((points[0] - mount).norm() < 1e-12);
            let foot = points[3] - mount;
            assert!(foot.x.abs() < 1e-12 && foot.y.abs() < 1e-12);
            assert!((foot.z + length).abs() < 1e-12);
        }
        // 20 mm of tibia extension lowers the foot by 20 mm.
        let mut ext = [0.0; 8];
        ext[1] = 20.0;
        let longer = g.legs_in_chassis(&[0.0; 12], Some(&ext));
        assert!((legs[0][3].z - longer[0][3].z - 0.020).abs() < 1e-12);
    }

    #[test]
    fn joint_signs_follow_the_model() {
        let g = RobotGeometry::dyret();
        let mut q = [0.0; 12];
        // Positive femur swings the foot backward (−y); positive coxa moves it to −x.
        q[1] = 0.3;
        let legs = g.legs_in_chassis(&q, None);
        assert!(legs[0][3].y < legs[0][0].y - 0.1);
        let mut q = [0.0; 12];
        q[0] = 0.3;
        let legs = g.legs_in_chassis(&q, None);
        assert!(legs[0][3].x < legs[0][0].x - 0.1);
    }

    #[test]
    fn frames_use_the_pose_or_stand_on_the_floor() {
        let g = RobotGeometry::dyret();
        let mut s = SampleRecord::zeroed(0.5);
        let untracked = g.frame(&s);
        assert!(!untracked.tracked);
        let lowest = untracked
            .legs
            .iter()
            .map(|l| l[3][2])
            .fold(f64::INFINITY, f64::min);
        assert!((lowest - g.desc.leg.foot_radius_m).abs() < 1e-3);
        // A quarter turn about z, 1 m ahead in x.
        let h = std::f64::consts::FRAC_PI_4;
        s.body_pose = Some(BodyPose {
            position_m: [1.0, 0.0, 0.5],
            orientation: [h.cos(), 0.0, 0.0, h.sin()],
        });
        let tracked = g.frame(&s);
        assert!(tracked.tracked);
        let mount = g.desc.legs[0].coxa_axis_point_m;
        // (x, y) → (−y, x), then shifted.
        let expect = [1.0 - mount[1], mount[0], 0.5 + mount[2]];
        assert!(
            close(tracked.legs[0][0], expect),
            "{:?}",
            tracked.legs[0][0]
        );
    }

    #[test]
    fn bad_descriptions_are_refused() {
        assert!(RobotGeometry::from_json("{").is_err());
        let mut v: serde_json::Value = serde_json::from_str(DEFAULT_DESCRIPTION).unwrap();
        v["leg"]["femur_length_m"] = serde_json::json!(-1.0);
        assert!(RobotGeometry::from_json(&v.to_string()).is_err());
        let mut v: serde_json::Value = serde_json::from_str(DEFAULT_DESCRIPTION).unwrap();
        v["legs"].as_array_mut().unwrap().pop();
        assert!(RobotGeometry::from_json(&v.to_string()).is_err());
    }
}
