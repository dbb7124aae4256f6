//! The calibration file and the one place where joint angles become servo ticks (and back) and
//! actuator lengths become board units.
//!
//! The file is JSON (format in `calibration/README.md`): per joint its name, ID, model, zero offset,
//! direction and limits in radians; per actuator channel its limits in mm; the geometry the gait's
//! kinematics assumes. [`CalibrationFile`] is the file as written; [`Calibration`] is a validated
//! calibration, the only kind that converts, so a conversion never meets a missing joint or an
//! inverted limit.
//!
//! The conversion of joint `j` (`k = 4096 / 2π` ticks per radian):
//! `ticks = zero_offset_ticks + direction · round(k · clamp(rad, lower, upper))`.
//! Validation guarantees that the ticks of both limits are within the servo's 0–4095, so every goal
//! produced is a valid Goal Position inside the calibrated limits, whatever the input.

use std::fmt;

use std::path::PathBuf;

use dyret_firmware_protocol::control_table::actuator_board::{Channel, CHANNELS};
use dyret_firmware_protocol::control_table::units;
use serde::{Deserialize, Serialize};

use super::{Joint, JointKind, JOINT_COUNT};
use crate::config::error::{format_path, located_list, missing_field_path, Located};
use crate::config::FieldProblem;

/// The calibration file of the repository (relative to the repository root).
pub const REPOSITORY_CALIBRATION_PATH: &str = "calibration/dyret.json";

/// The installed calibration file, the daemon's default (`paths.calibration_file`).
pub const INSTALLED_CALIBRATION_PATH: &str = "/etc/dyret/calibration.json";

/// The file format this code reads and writes.
pub const FORMAT_VERSION: u32 = 1;

/// Highest position tick of a servo (12-bit encoder, 0–4095 is one revolution).
pub const MAX_TICKS: i32 = 4095;

/// The raw reading at 0 rad in the original robot's convention (no offset).
pub const NOMINAL_ZERO_TICKS: i32 = 2048;

/// Physical strokes of the femur and tibia actuators, mm (the board's factory limits).
pub use dyret_firmware_protocol::control_table::actuator_board::{
    FEMUR_STROKE_MM, TIBIA_STROKE_MM,
};

/// A servo position in raw ticks (0.088° each).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
pub struct Ticks(pub i32);

impl fmt::Display for Ticks {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ticks", self.0)
    }
}

/// The servo model of a joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ServoModel {
    /// MX-64 (2.0): the coxa joints.
    Mx64,
    /// MX-106 (2.0): the femur and tibia joints.
    Mx106,
}

impl ServoModel {
    /// The model the joint kind uses on DyRET.
    #[must_use]
    pub const fn for_kind(kind: JointKind) -> Self {
        match kind {
            JointKind::Coxa => Self::Mx64,
            JointKind::Femur | JointKind::Tibia => Self::Mx106,
        }
    }

    /// The control-table model (model number, table).
    #[must_use]
    pub const fn mx_model(self) -> dyret_firmware_protocol::control_table::mx::MxModel {
        use dyret_firmware_protocol::control_table::mx::MxModel;
        match self {
            Self::Mx64 => MxModel::Mx64,
            Self::Mx106 => MxModel::Mx106,
        }
    }

    /// The name used in the file: `mx64` or `mx106`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Mx64 => "mx64",
            Self::Mx106 => "mx106",
        }
    }
}

/// Whether the servo's ticks grow with the joint angle (+1) or against it (−1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Direction {
    /// `+1`: ticks increase with the angle.
    Positive,
    /// `-1`: ticks decrease as the angle increases.
    Negative,
}

impl Direction {
    /// +1 or −1.
    #[must_use]
    pub const fn sign(self) -> i32 {
        match self {
            Self::Positive => 1,
            Self::Negative => -1,
        }
    }
}

impl Serialize for Direction {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_i32(self.sign())
    }
}

impl<'de> Deserialize<'de> for Direction {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct DirectionVisitor;
        impl serde::de::Visitor<'_> for DirectionVisitor {
            type Value = Direction;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("the integer 1 or -1")
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Direction, E> {
                match v {
                    1 => Ok(Direction::Positive),
                    -1 => Ok(Direction::Negative),
                    _ => Err(E::invalid_value(serde::de::Unexpected::Signed(v), &self)),
                }
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Direction, E> {
                match v {
                    1 => Ok(Direction::Positive),
                    _ => Err(E::invalid_value(serde::de::Unexpected::Unsigned(v), &self)),
                }
            }
        }
        deserializer.deserialize_any(DirectionVisitor)
    }
}

/// A closed interval `[lower, upper]` (radians for joints, mm for actuators).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// Lowest allowed value.
    pub lower: f64,
    /// Highest allowed value.
    pub upper: f64,
}

impl Limits {
    /// `value` clamped into the interval (a valid interval: finite, `lower < upper`) and whether it
    /// moved. ±∞ clamp to the nearer limit; NaN is the caller's business.
    fn clamp(self, value: f64) -> (f64, bool) {
        let clamped = value.clamp(self.lower, self.upper);
        (clamped, clamped != value)
    }
}

/// One joint's calibration, as in the file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointCalibration {
    /// `fl_coxa` … `bl_tibia`, in joint order.
    pub name: String,
    /// Servo ID on the bus.
    pub id: u8,
    /// Servo model (`mx64` for coxa joints, `mx106` for femur and tibia).
    pub model: ServoModel,
    /// The raw Present Position with the joint at 0 rad (its zero pose), ticks.
    pub zero_offset_ticks: i32,
    /// `1` if the ticks grow with the joint angle, `-1` if they fall.
    pub direction: Direction,
    /// The allowed joint angles, rad (joint frame of dyret-model.md: 0 = leg straight down).
    pub limits_rad: Limits,
}

/// One actuator channel's calibration, as in the file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorCalibration {
    /// `fl_femur`, `fl_tibia`, … `bl_tibia`, in the board's channel order.
    pub name: String,
    /// The allowed extensions, mm (0 = fully retracted, the homing point).
    pub limits_mm: Limits,
}

/// The dimensions the gait's kinematics assumes, mm (dyret-robot.md, "Geometry").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Geometry {
    /// Coxa axis → femur joint.
    pub coxa_mm: f64,
    /// Femur joint → knee at zero femur extension.
    pub femur_mm: f64,
    /// Knee → foot tip at zero tibia extension.
    pub tibia_mm: f64,
    /// Neutral foot position outward of the coxa axis.
    pub foot_outward_mm: f64,
    /// Extra backward shift of the rear legs' neutral foot.
    pub rear_foot_back_mm: f64,
    /// Ground height (foot z in the leg frame) at zero extension; negative (below the coxa).
    pub ground_base_z_mm: f64,
    /// Ground height drop per mm of total extension (femur + tibia), mm/mm.
    pub ground_drop_per_extension_mm: f64,
}

impl Geometry {
    /// The original robot's control code geometry (dyret-robot.md).
    pub const ORIGINAL: Geometry = Geometry {
        coxa_mm: 72.0,
        femur_mm: 185.0,
        tibia_mm: 255.0,
        foot_outward_mm: 80.0,
        rear_foot_back_mm: 30.0,
        ground_base_z_mm: -430.0,
        ground_drop_per_extension_mm: 0.8,
    };
}

/// The calibration file as written: plain data, not yet validated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationFile {
    /// Format version ([`FORMAT_VERSION`]).
    pub format_version: u32,
    /// Free text: which robot, who calibrated it and when.
    #[serde(default)]
    pub note: String,
    /// The 12 joints in joint order.
    pub joints: Vec<JointCalibration>,
    /// The 8 actuator channels in the board's order.
    pub actuators: Vec<ActuatorCalibration>,
    /// The kinematic dimensions.
    pub geometry: Geometry,
}

/// Why a calibration file could not be used or written.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    /// The file could not be read.
    #[error("{}: cannot read the calibration file: {source}", file.display())]
    Read {
        /// The file.
        file: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// Not valid JSON, or a field is missing, unknown or of the wrong type.
    #[error("{}", Located { file, problem })]
    Parse {
        /// The file.
        file: PathBuf,
        /// The field (JSON path such as `joints[4].limits_rad.lower`), its line and column, and
        /// what was expected.
        problem: FieldProblem,
    },
    /// Parsed, but inconsistent or out of range.
    #[error("{}", located_list(file, problems))]
    Invalid {
        /// The file.
        file: PathBuf,
        /// Every problem found (at least one).
        problems: Vec<FieldProblem>,
    },
    /// The file could not be written.
    #[error("{}: cannot write the calibration file: {source}", file.display())]
    Write {
        /// The file (or its temporary or backup copy).
        file: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

impl CalibrationError {
    /// The problems this error reports (empty for I/O errors).
    #[must_use]
    pub fn problems(&self) -> &[FieldProblem] {
        match self {
            Self::Parse { problem, .. } => std::slice::from_ref(problem),
            Self::Invalid { problems, .. } => problems,
            Self::Read { .. } | Self::Write { .. } => &[],
        }
    }
}

/// A conversion that has no safe answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ConversionError {
    /// The commanded joint angle is NaN: there is no nearest allowed angle. The control loop keeps
    /// the previous goal (holds) and reports the fault.
    #[error("{joint}: commanded angle is NaN")]
    JointNaN {
        /// The joint.
        joint: Joint,
    },
    /// The commanded actuator length is NaN.
    #[error("actuator channel {channel}: commanded length is NaN")]
    LengthNaN {
        /// The channel index 0–7.
        channel: usize,
    },
}

/// A joint goal: a Goal Position within the calibrated limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Goal {
    /// The Goal Position to write.
    pub ticks: Ticks,
    /// True if the commanded angle was outside the limits (including ±∞) and was clamped.
    pub clamped: bool,
}

/// An actuator goal: a Goal Length within the calibrated limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LengthGoal {
    /// The Goal Length to write, 0.01 mm.
    pub raw: i16,
    /// The clamped length, mm.
    pub length_mm: f64,
    /// True if the commanded length was outside the limits and was clamped.
    pub clamped: bool,
}

/// A validated calibration: 12 joints, 8 actuator channels, geometry.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    note: String,
    joints: [JointCalibration; JOINT_COUNT],
    actuators: [ActuatorCalibration; CHANNELS],
    geometry: Geometry,
}

/// Ticks of angle `rad` for a joint with `zero` and `direction`, unclamped; `None` if not finite or
/// too large for i32.
fn raw_ticks(zero: i32, direction: Direction, rad: f64) -> Option<i32> {
    let delta = units::rad_to_ticks(rad)?;
    zero.checked_add(direction.sign().checked_mul(delta)?)
}

impl Calibration {
    /// The nominal calibration of DyRET: the original convention (2048 ticks = 0 rad, direction +1,
    /// IDs 0–11), joint limits ±1.57 rad (the robot description's), full actuator strokes, the
    /// original geometry. What `calibration/dyret.json` holds until the robot is calibrated.
    #[must_use]
    pub fn nominal() -> Self {
        // Built directly (a test checks that it passes validation), so there is no error to handle.
        Self {
            note: "nominal: 2048 ticks = 0 rad, direction +1 (the original robot's convention, \
                   not yet calibrated)"
                .to_owned(),
            joints: std::array::from_fn(|i| {
                let joint = Joint::ALL[i];
                JointCalibration {
                    name: joint.name(),
                    id: u8::try_from(i).unwrap_or(u8::MAX),
                    model: ServoModel::for_kind(joint.kind),
                    zero_offset_ticks: NOMINAL_ZERO_TICKS,
                    direction: Direction::Positive,
                    limits_rad: Limits {
                        lower: -1.57,
                        upper: 1.57,
                    },
                }
            }),
            actuators: std::array::from_fn(|c| {
                let channel = Channel::ALL[c];
                ActuatorCalibration {
                    name: channel.name().to_owned(),
                    limits_mm: Limits {
                        lower: 0.0,
                        upper: channel.stroke_mm(),
                    },
                }
            }),
            geometry: Geometry::ORIGINAL,
        }
    }

    /// The free-text note.
    #[must_use]
    pub fn note(&self) -> &str {
        &self.note
    }

    /// Replaces the note (e.g. with who calibrated the robot and when).
    pub fn set_note(&mut self, note: impl Into<String>) {
        self.note = note.into();
    }

    /// One joint's calibration.
    #[must_use]
    pub fn joint(&self, joint: Joint) -> &JointCalibration {
        &self.joints[joint.index()]
    }

    /// All joints in joint order.
    #[must_use]
    pub fn joints(&self) -> &[JointCalibration; JOINT_COUNT] {
        &self.joints
    }

    /// One actuator channel's calibration.
    #[must_use]
    pub fn actuator(&self, channel: Channel) -> &ActuatorCalibration {
        &self.actuators[channel.index()]
    }

    /// The geometry.
    #[must_use]
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// The servo IDs in joint order.
    #[must_use]
    pub fn servo_ids(&self) -> [u8; JOINT_COUNT] {
        std::array::from_fn(|i| self.joints[i].id)
    }

    /// Checks that the calibration's servo IDs are the configuration's `servo_bus.servo_ids` (both
    /// in joint order); the daemon refuses to start otherwise.
    ///
    /// # Errors
    /// One problem per joint whose ID differs, naming `joints[i].id`.
    pub fn check_servo_ids(&self, config_ids: &[u8]) -> Result<(), Vec<FieldProblem>> {
        let mut problems = Vec::new();
        if config_ids.len() != JOINT_COUNT {
            problems.push(FieldProblem::new(
                "joints",
                format!(
                    "the configuration lists {} servo IDs, the calibration 12",
                    config_ids.len()
                ),
            ));
        }
        for (i, (j, &id)) in self.joints.iter().zip(config_ids).enumerate() {
            if j.id != id {
                problems.push(FieldProblem::new(
                    format!("joints[{i}].id"),
                    format!("{} has ID {} here but {id} in servo_bus.servo_ids[{i}] of the configuration", j.name, j.id),
                ));
            }
        }
        if problems.is_empty() {
            Ok(())
        } else {
            Err(problems)
        }
    }

    /// A copy with new zero offsets (ticks, joint order), e.g. recorded by `dyret calibrate`.
    ///
    /// # Errors
    /// The problems if the limits no longer fit the servo's range with the new offsets.
    pub fn with_zero_offsets(
        &self,
        zero_ticks: [Ticks; JOINT_COUNT],
    ) -> Result<Self, Vec<FieldProblem>> {
        let mut data = self.to_file_data();
        for (joint, zero) in data.joints.iter_mut().zip(zero_ticks) {
            joint.zero_offset_ticks = zero.0;
        }
        Self::from_file_data(data)
    }

    /// The Goal Position for `joint` at `angle_rad`, clamped to the calibrated limits first.
    ///
    /// Any finite or infinite input gives ticks within the limits' ticks (±∞ and huge values clamp
    /// to the nearer limit, with `clamped` set).
    ///
    /// # Errors
    /// [`ConversionError::JointNaN`] for NaN: there is no nearest angle, so the caller holds the
    /// previous goal.
    pub fn rad_to_ticks(&self, joint: Joint, angle_rad: f64) -> Result<Goal, ConversionError> {
        if angle_rad.is_nan() {
            return Err(ConversionError::JointNaN { joint });
        }
        let j = &self.joints[joint.index()];
        let (rad, clamped) = j.limits_rad.clamp(angle_rad);
        // Validation proved the limits' ticks fit i32 and 0–4095; rounding is monotone, so this does
        // too. The fallback is unreachable but keeps this free of panics.
        let ticks = raw_ticks(j.zero_offset_ticks, j.direction, rad)
            .ok_or(ConversionError::JointNaN { joint })?;
        Ok(Goal {
            ticks: Ticks(ticks.clamp(0, MAX_TICKS)),
            clamped,
        })
    }

    /// Goals for all 12 joints (joint order).
    ///
    /// # Errors
    /// The first NaN angle.
    pub fn goals(
        &self,
        angles_rad: &[f64; JOINT_COUNT],
    ) -> Result<[Goal; JOINT_COUNT], ConversionError> {
        let mut goals = [Goal {
            ticks: Ticks(0),
            clamped: false,
        }; JOINT_COUNT];
        for (i, (goal, &rad)) in goals.iter_mut().zip(angles_rad).enumerate() {
            *goal = self.rad_to_ticks(Joint::ALL[i], rad)?;
        }
        Ok(goals)
    }

    /// The joint angle of a raw position reading, rad. Not clamped: readings report where the
    /// joint really is, inside the limits or not.
    #[must_use]
    pub fn ticks_to_rad(&self, joint: Joint, ticks: Ticks) -> f64 {
        let j = &self.joints[joint.index()];
        let delta = ticks.0.saturating_sub(j.zero_offset_ticks);
        units::ticks_to_rad(delta.saturating_mul(j.direction.sign()))
    }

    /// The joint angles of 12 raw position readings (joint order), rad.
    #[must_use]
    pub fn angles_rad(&self, ticks: &[Ticks; JOINT_COUNT]) -> [f64; JOINT_COUNT] {
        std::array::from_fn(|i| self.ticks_to_rad(Joint::ALL[i], ticks[i]))
    }

    /// The limits of `joint` in ticks, `(min, max)` (the lower limit is the max for direction −1).
    #[must_use]
    pub fn limits_ticks(&self, joint: Joint) -> (Ticks, Ticks) {
        let j = &self.joints[joint.index()];
        let a = raw_ticks(j.zero_offset_ticks, j.direction, j.limits_rad.lower).unwrap_or(0);
        let b = raw_ticks(j.zero_offset_ticks, j.direction, j.limits_rad.upper).unwrap_or(0);
        (Ticks(a.min(b)), Ticks(a.max(b)))
    }

    /// The calibrated limits of `joint`, rad, `(lower, upper)`.
    #[must_use]
    pub fn limits_rad(&self, joint: Joint) -> (f64, f64) {
        let l = self.joints[joint.index()].limits_rad;
        (l.lower, l.upper)
    }

    /// True if `angle_rad` is within the joint's limits.
    #[must_use]
    pub fn within_limits(&self, joint: Joint, angle_rad: f64) -> bool {
        let l = self.joints[joint.index()].limits_rad;
        (l.lower..=l.upper).contains(&angle_rad)
    }

    /// The Goal Length for `channel` at `length_mm`, clamped to the calibrated limits first.
    ///
    /// # Errors
    /// [`ConversionError::LengthNaN`] for NaN.
    pub fn length_goal(
        &self,
        channel: Channel,
        length_mm: f64,
    ) -> Result<LengthGoal, ConversionError> {
        if length_mm.is_nan() {
            return Err(ConversionError::LengthNaN {
                channel: channel.index(),
            });
        }
        let (mm, clamped) = self.actuators[channel.index()].limits_mm.clamp(length_mm);
        // Limits are validated within 0–95 mm, which fits i16 in 0.01 mm.
        let raw = units::mm_to_length_raw(mm).ok_or(ConversionError::LengthNaN {
            channel: channel.index(),
        })?;
        Ok(LengthGoal {
            raw,
            length_mm: mm,
            clamped,
        })
    }
}

mod file;

#[cfg(test)]
mod tests;
