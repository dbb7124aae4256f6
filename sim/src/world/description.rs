//! The robot description file the physics world is built from (`calibration/dyret-robot.json`).
//!
//! Frame: the chassis frame of `dyret-model.md` (origin on the bottom face of the body plate,
//! **x right, y forward, z up**). Every length is in metres unless the name says otherwise,
//! masses in kg, inertias in kg·m² about the body's centre of mass in body axes. The numbers of
//! the shipped file are the lumped rigid bodies of `dyret-model.md` §2 and the mounts and axes of
//! §1 (the simulation model, not the controller's `dimensions.h` geometry).
//!
//! One leg is described once, as the front-left leg; a leg with `mirrored: true` (the right legs)
//! negates the x of every centre of mass and the products of inertia that involve x, as the
//! model's right legs mirror their extension motors. Joint axes are **not** mirrored (the model's
//! axes are identical on all legs).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// A bad or unreadable description file.
#[derive(Debug, thiserror::Error)]
pub enum DescriptionError {
    /// The file could not be read.
    #[error("{path}: cannot read the robot description: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not valid JSON for the schema (missing, unknown or mistyped field).
    #[error("{path}: field `{field}`: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// JSON path of the field where parsing failed (`legs[2].coxa_axis_point_m`).
        field: String,
        /// What serde expected (includes line and column).
        message: String,
    },
    /// A field parsed but its value makes no physical sense.
    #[error("{path}: field `{field}`: expected {expected}, found {found}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// JSON path of the field.
        field: String,
        /// What was expected.
        expected: String,
        /// What the file holds.
        found: String,
    },
}

/// The robot description shipped with the repository, compiled in (`calibration/dyret-robot.json`).
pub const DYRET_DESCRIPTION_JSON: &str = include_str!("../../../calibration/dyret-robot.json");

/// Mass properties of one rigid body.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyMass {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Centre of mass, m, relative to the body's reference point (see the field using it).
    pub com_m: [f64; 3],
    /// Inertia tensor about the centre of mass in body axes, kg·m²: `[xx, yy, zz, xy, xz, yz]`.
    pub inertia_kg_m2: [f64; 6],
}

/// An axis-aligned box collider.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxShape {
    /// Full size along x, y, z, m.
    pub size_m: [f64; 3],
    /// Centre, m, in the body's frame.
    pub centre_m: [f64; 3],
}

/// The trunk: chassis, electronics, IMU and the four coxa servos (fixed to the chassis).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Trunk {
    /// Lumped mass; `com_m` relative to the chassis origin.
    pub mass: BodyMass,
    /// Collision box (the body plate and what sits on it).
    pub collision: BoxShape,
}

/// Where one leg is mounted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LegMount {
    /// FL, FR, BR or BL (the order of the file is the joint order: leg index 0..4).
    pub name: String,
    /// Point on the coxa axis (the leg's origin), m, in the chassis frame.
    pub coxa_axis_point_m: [f64; 3],
    /// Right legs mirror x of centres of mass and x-products of inertia.
    pub mirrored: bool,
}

/// One servo joint of the leg.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointSpec {
    /// Rotation axis in body axes at q = 0 (unit vector; + = the model's positive direction).
    pub axis: [f64; 3],
    /// Lower and upper joint limit, rad (the model's URDF limits; the brackets hit beyond them).
    pub limits_rad: [f64; 2],
    /// Which servo drives it: a key of [`RobotDescription::servos`] (`"MX-64"`, `"MX-106"`).
    pub servo: String,
}

/// A capsule collider along a segment, radius in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CapsuleShape {
    /// Radius, m.
    pub radius_m: f64,
}

/// The geometry and masses of one leg (described as the front-left leg).
///
/// Segment chain, all at q = 0 straight down the coxa axis point's vertical: coxa axis point →
/// femur joint (`coxa_length_m` below) → knee (`femur_length_m` + femur extension below) → foot
/// sphere centre (`tibia_to_foot_centre_m` + tibia extension below the knee).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LegSpec {
    /// Coxa axis point to the femur (joint 1) axis, m.
    pub coxa_length_m: f64,
    /// Femur axis to knee axis at zero femur extension, m.
    pub femur_length_m: f64,
    /// Knee axis to the foot sphere's centre at zero tibia extension, m.
    pub tibia_to_foot_centre_m: f64,
    /// Foot sphere radius, m (the model's contact sphere).
    pub foot_radius_m: f64,
    /// Coxa (joint 0), femur (joint 1), tibia/knee (joint 2).
    pub joints: [JointSpec; 3],
    /// The coxa servo (MX-64) bolted to the chassis, part of `trunk.mass`; `com_m` relative to
    /// the coxa axis point. The simulator moves it from the trunk onto the coxa body: its centre
    /// of mass is 17.6 mm from the coxa axis, so the robot's mass distribution barely changes
    /// (+40·10⁻⁶ kg·m² about the coxa axis), while a 34 g coxa bracket alone between a 1.2 kg
    /// trunk and a 0.6 kg femur would make the joint solver converge badly.
    pub coxa_servo: BodyMass,
    /// Coxa bracket body; `com_m` relative to the coxa axis point.
    pub coxa: BodyMass,
    /// Femur part that does not slide (servo, extension motor, inner tube); `com_m` relative to
    /// the femur axis point.
    pub femur_upper: BodyMass,
    /// Femur part that slides with the femur extension (outer tube, knee servo); `com_m` relative
    /// to the femur slide origin.
    pub femur_lower: BodyMass,
    /// Femur slide origin below the femur axis, m (at zero extension).
    pub femur_slide_origin_m: f64,
    /// Tibia part that does not slide; `com_m` relative to the knee axis point.
    pub tibia_upper: BodyMass,
    /// Tibia part that slides with the tibia extension (outer tube and foot); `com_m` relative to
    /// the tibia slide origin.
    pub tibia_lower: BodyMass,
    /// Tibia slide origin below the knee axis, m (at zero extension).
    pub tibia_slide_origin_m: f64,
    /// Femur collider: a capsule from the femur axis to the knee axis.
    pub femur_collision: CapsuleShape,
    /// Tibia collider: a capsule from the knee axis to the foot sphere's centre.
    pub tibia_collision: CapsuleShape,
}

/// Electrical and mechanical facts of one servo model at 12 V.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoSpec {
    /// Stall torque at 12 V, N·m.
    pub stall_torque_nm: f64,
    /// Stall current at 12 V, A (torque constant = stall torque / stall current).
    pub stall_current_a: f64,
    /// No-load speed at 12 V, rad/s.
    pub no_load_speed_rad_s: f64,
    /// Viscous damping of the joint with torque off, N·m·s/rad (the model's URDF damping).
    pub passive_damping_nm_s_rad: f64,
    /// Dry friction of the joint with torque off, N·m (the model's URDF friction).
    pub passive_friction_nm: f64,
}

/// Servo models by name.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Servos {
    /// Coxa servo.
    #[serde(rename = "MX-64")]
    pub mx64: ServoSpec,
    /// Femur and knee servo.
    #[serde(rename = "MX-106")]
    pub mx106: ServoSpec,
}

/// Contact and friction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSpec {
    /// Friction coefficient of the foot sphere on the ground (the model's `mu1 = mu2`).
    pub foot_friction: f64,
    /// Friction coefficient of every other robot collider on the ground.
    pub link_friction: f64,
    /// Restitution of every contact (0: no bounce).
    pub restitution: f64,
}

/// The whole robot description.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotDescription {
    /// Free text: where the numbers come from.
    pub source: String,
    /// The trunk.
    pub trunk: Trunk,
    /// IMU position in the chassis frame, m (the sensor frame is the chassis frame, unrotated).
    pub imu_position_m: [f64; 3],
    /// The four legs in joint order FL, FR, BR, BL.
    pub legs: [LegMount; 4],
    /// The geometry of one leg.
    pub leg: LegSpec,
    /// Servo models.
    pub servos: Servos,
    /// Contact parameters.
    pub contact: ContactSpec,
    /// Start pose, rad, in joint order (3·leg + joint): the model's `default_pose.yaml`.
    pub default_pose_rad: [f64; 12],
}

impl RobotDescription {
    /// The description shipped in `calibration/dyret-robot.json`.
    pub fn dyret() -> Self {
        // The embedded file is checked by a test; failing here is a build defect, not bad data.
        Self::from_json_str(
            DYRET_DESCRIPTION_JSON,
            Path::new("calibration/dyret-robot.json"),
        )
        .unwrap_or_else(|e| panic!("embedded robot description is invalid: {e}"))
    }

    /// Read and check a description file.
    pub fn load(path: &Path) -> Result<Self, DescriptionError> {
        let text = std::fs::read_to_string(path).map_err(|source| DescriptionError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::from_json_str(&text, path)
    }

    /// Parse and check a description; `path` only names the source in errors.
    pub fn from_json_str(text: &str, path: &Path) -> Result<Self, DescriptionError> {
        let desc: RobotDescription =
            serde_json::from_str(text).map_err(|e| DescriptionError::Parse {
                path: path.to_owned(),
                field: json_path_at(text, e.line(), e.column()),
                message: e.to_string(),
            })?;
        desc.validate(path)?;
        Ok(desc)
    }

    /// The servo model driving joint `j` (0 coxa, 1 femur, 2 tibia) of every leg.
    pub fn servo(&self, j: usize) -> Option<&ServoSpec> {
        match self.leg.joints.get(j)?.servo.as_str() {
            "MX-64" => Some(&self.servos.mx64),
            "MX-106" => Some(&self.servos.mx106),
            _ => None,
        }
    }

    fn validate(&self, path: &Path) -> Result<(), DescriptionError> {
        let bad = |field: &str, expected: &str, found: String| DescriptionError::Invalid {
            path: path.to_owned(),
            field: field.to_owned(),
            expected: expected.to_owned(),
            found,
        };
        let positive = |field: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(bad(field, "a finite number > 0", format!("{v}")))
            }
        };
        let non_negative = |field: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(bad(field, "a finite number >= 0", format!("{v}")))
            }
        };
        let finite = |field: &str, v: &[f64]| {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(bad(field, "finite numbers", format!("{v:?}")))
            }
        };
        let mass = |field: &str, m: &BodyMass| -> Result<(), DescriptionError> {
            positive(&format!("{field}.mass_kg"), m.mass_kg)?;
            finite(&format!("{field}.com_m"), &m.com_m)?;
            let i = &m.inertia_kg_m2;
            finite(&format!("{field}.inertia_kg_m2"), i)?;
            // Diagonal dominance is enough for the small products these bodies have and
            // guarantees a positive definite tensor.
            let ok = i[0] > i[3].abs() + i[4].abs()
                && i[1] > i[3].abs() + i[5].abs()
                && i[2] > i[4].abs() + i[5].abs();
            if ok {
                Ok(())
            } else {
                Err(bad(
                    &format!("{field}.inertia_kg_m2"),
                    "a positive definite tensor [xx, yy, zz, xy, xz, yz] (diagonal-dominant)",
                    format!("{i:?}"),
                ))
            }
        };
        mass("trunk.mass", &self.trunk.mass)?;
        for (k, v) in self.trunk.collision.size_m.iter().enumerate() {
            positive(&format!("trunk.collision.size_m[{k}]"), *v)?;
        }
        finite("trunk.collision.centre_m", &self.trunk.collision.centre_m)?;
        finite("imu_position_m", &self.imu_position_m)?;
        const NAMES: [&str; 4] = ["FL", "FR", "BR", "BL"];
        for (i, leg) in self.legs.iter().enumerate() {
            if leg.name != NAMES[i] {
                return Err(bad(
                    &format!("legs[{i}].name"),
                    &format!("\"{}\" (legs in the order FL, FR, BR, BL)", NAMES[i]),
                    format!("{:?}", leg.name),
                ));
            }
            finite(
                &format!("legs[{i}].coxa_axis_point_m"),
                &leg.coxa_axis_point_m,
            )?;
        }
        let l = &self.leg;
        positive("leg.coxa_length_m", l.coxa_length_m)?;
        positive("leg.femur_length_m", l.femur_length_m)?;
        positive("leg.tibia_to_foot_centre_m", l.tibia_to_foot_centre_m)?;
        positive("leg.foot_radius_m", l.foot_radius_m)?;
        non_negative("leg.femur_slide_origin_m", l.femur_slide_origin_m)?;
        non_negative("leg.tibia_slide_origin_m", l.tibia_slide_origin_m)?;
        positive("leg.femur_collision.radius_m", l.femur_collision.radius_m)?;
        positive("leg.tibia_collision.radius_m", l.tibia_collision.radius_m)?;
        for (j, js) in l.joints.iter().enumerate() {
            let n: f64 = js.axis.iter().map(|a| a * a).sum::<f64>().sqrt();
            if !n.is_finite() || (n - 1.0).abs() > 1e-6 {
                return Err(bad(
                    &format!("leg.joints[{j}].axis"),
                    "a unit vector",
                    format!("{:?}", js.axis),
                ));
            }
            let [lo, hi] = js.limits_rad;
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(bad(
                    &format!("leg.joints[{j}].limits_rad"),
                    "[lower, upper] with lower < upper",
                    format!("{:?}", js.limits_rad),
                ));
            }
            if self.servo(j).is_none() {
                return Err(bad(
                    &format!("leg.joints[{j}].servo"),
                    "\"MX-64\" or \"MX-106\"",
                    format!("{:?}", js.servo),
                ));
            }
        }
        mass("leg.coxa_servo", &l.coxa_servo)?;
        if l.coxa_servo.mass_kg * 4.0 >= self.trunk.mass.mass_kg {
            return Err(bad(
                "leg.coxa_servo.mass_kg",
                "less than a quarter of trunk.mass.mass_kg (the trunk includes the coxa servos)",
                format!("{}", l.coxa_servo.mass_kg),
            ));
        }
        mass("leg.coxa", &l.coxa)?;
        mass("leg.femur_upper", &l.femur_upper)?;
        mass("leg.femur_lower", &l.femur_lower)?;
        mass("leg.tibia_upper", &l.tibia_upper)?;
        mass("leg.tibia_lower", &l.tibia_lower)?;
        for (name, s) in [("MX-64", &self.servos.mx64), ("MX-106", &self.servos.mx106)] {
            positive(&format!("servos.{name}.stall_torque_nm"), s.stall_torque_nm)?;
            positive(&format!("servos.{name}.stall_current_a"), s.stall_current_a)?;
            positive(
                &format!("servos.{name}.no_load_speed_rad_s"),
                s.no_load_speed_rad_s,
            )?;
            non_negative(
                &format!("servos.{name}.passive_damping_nm_s_rad"),
                s.passive_damping_nm_s_rad,
            )?;
            non_negative(
                &format!("servos.{name}.passive_friction_nm"),
                s.passive_friction_nm,
            )?;
        }
        non_negative("contact.foot_friction", self.contact.foot_friction)?;
        non_negative("contact.link_friction", self.contact.link_friction)?;
        non_negative("contact.restitution", self.contact.restitution)?;
        for (i, q) in self.default_pose_rad.iter().enumerate() {
            let [lo, hi] = l.joints[i % 3].limits_rad;
            if !(q.is_finite() && *q >= lo && *q <= hi) {
                return Err(bad(
                    &format!("default_pose_rad[{i}]"),
                    &format!("an angle within the joint limits [{lo}, {hi}]"),
                    format!("{q}"),
                ));
            }
        }
        Ok(())
    }
}

/// The JSON path (`legs[2].coxa_axis_point_m`) of the innermost value open at 1-based `line`,
/// `column` of `text` — serde_json reports positions, not field names.
fn json_path_at(text: &str, line: usize, column: usize) -> String {
    enum Frame {
        Object(Option<String>),
        Array(usize),
    }
    let mut stack: Vec<Frame> = Vec::new();
    let mut in_string = false;
    let mut escaped = false;
    let mut string = String::new();
    let mut last_string: Option<String> = None;
    let (mut l, mut c) = (1usize, 0usize);
    for ch in text.chars() {
        if ch == '\n' {
            l += 1;
            c = 0;
        } else {
            c += 1;
        }
        if l > line || (l == line && c >= column) {
            break;
        }
        if in_string {
            if escaped {
                escaped = false;
                string.push(ch);
            } else if ch == '\\' {
                escaped = true;
            } else if ch == '"' {
                in_string = false;
                last_string = Some(std::mem::take(&mut string));
            } else {
                string.push(ch);
            }
            continue;
        }
        match ch {
            '"' => in_string = true,
            '{' => stack.push(Frame::Object(None)),
            '[' => stack.push(Frame::Array(0)),
            '}' | ']' => {
                stack.pop();
            }
            ':' => {
                if let Some(Frame::Object(key)) = stack.last_mut() {
                    *key = last_string.take();
                }
            }
            ',' => match stack.last_mut() {
                Some(Frame::Array(i)) => *i += 1,
                Some(Frame::Object(key)) => *key = None,
                None => {}
            },
            _ => {}
        }
    }
    // Inside an unfinished key string the key being typed is the best guess.
    if in_string {
        if let Some(Frame::Object(key @ None)) = stack.last_mut() {
            *key = Some(string);
        }
    }
    let mut path = String::new();
    for f in &stack {
        match f {
            Frame::Object(Some(k)) => {
                if !path.is_empty() {
                    path.push('.');
                }
                path.push_str(k);
            }
            Frame::Object(None) => {}
            Frame::Array(i) => path.push_str(&format!("[{i}]")),
        }
    }
    if path.is_empty() {
        "(top level)".to_owned()
    } else {
        path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_description_is_valid_and_matches_the_model_totals() {
        let d = RobotDescription::from_json_str(DYRET_DESCRIPTION_JSON, Path::new("x")).unwrap();
        let l = &d.leg;
        let leg = l.coxa.mass_kg
            + l.femur_upper.mass_kg
            + l.femur_lower.mass_kg
            + l.tibia_upper.mass_kg
            + l.tibia_lower.mass_kg;
        // dyret-model.md §3: 0.997 kg moves per leg, 5.206 kg in all.
        assert!((leg - 0.997).abs() < 1e-3, "{leg}");
        assert!((d.trunk.mass.mass_kg + 4.0 * leg - 5.206).abs() < 2e-3);
    }

    #[test]
    fn a_mistyped_field_is_named() {
        let text = DYRET_DESCRIPTION_JSON.replacen(
            "\"foot_radius_m\": 0.0142",
            "\"foot_radius_m\": \"big\"",
            1,
        );
        let e = RobotDescription::from_json_str(&text, Path::new("robot.json")).unwrap_err();
        let s = e.to_string();
        assert!(
            s.contains("robot.json") && s.contains("leg.foot_radius_m"),
            "{s}"
        );
    }

    #[test]
    fn a_bad_value_is_named_with_what_was_expected() {
        let text = DYRET_DESCRIPTION_JSON.replacen(
            "\"foot_radius_m\": 0.0142",
            "\"foot_radius_m\": -1",
            1,
        );
        let e = RobotDescription::from_json_str(&text, Path::new("robot.json")).unwrap_err();
        assert!(
            matches!(e, DescriptionError::Invalid { ref field, .. } if field == "leg.foot_radius_m"),
            "{e}"
        );
        let missing = DYRET_DESCRIPTION_JSON.replacen("\"imu_position_m\"", "\"imu_position\"", 1);
        let e = RobotDescription::from_json_str(&missing, Path::new("robot.json")).unwrap_err();
        assert!(e.to_string().contains("imu_position"), "{e}");
        let e = RobotDescription::load(Path::new("/nonexistent/robot.json")).unwrap_err();
        assert!(matches!(e, DescriptionError::Io { .. }));
    }
}
