//! The calibration file: reading it (JSON, with the path of every problem), checking it, and
//! writing it back atomically.

use std::io::Write;
use std::path::{Path, PathBuf};

use super::*;

impl Calibration {
    /// Reads and validates a calibration file.
    ///
    /// # Errors
    /// [`CalibrationError::Read`], [`CalibrationError::Parse`] (with the JSON path, line and column)
    /// or [`CalibrationError::Invalid`] (every problem, each with its JSON path).
    pub fn load(path: &Path) -> Result<Self, CalibrationError> {
        let text = std::fs::read_to_string(path).map_err(|source| CalibrationError::Read {
            file: path.to_owned(),
            source,
        })?;
        Self::from_json_str(&text, path)
    }

    /// Parses and validates `text`; `file` names it in errors.
    ///
    /// # Errors
    /// As [`Calibration::load`], except [`CalibrationError::Read`].
    pub fn from_json_str(text: &str, file: &Path) -> Result<Self, CalibrationError> {
        let data = parse_json(text, file)?;
        Self::from_file_data(data).map_err(|problems| CalibrationError::Invalid {
            file: file.to_owned(),
            problems,
        })
    }

    /// Validates file data.
    ///
    /// # Errors
    /// Every problem found, each naming its JSON path.
    pub fn from_file_data(data: CalibrationFile) -> Result<Self, Vec<FieldProblem>> {
        let problems = validate(&data);
        if !problems.is_empty() {
            return Err(problems);
        }
        let joints: [JointCalibration; JOINT_COUNT] = data
            .joints
            .try_into()
            .map_err(|_| vec![FieldProblem::new("joints", "expected 12 joints")])?;
        let actuators: [ActuatorCalibration; CHANNELS] = data
            .actuators
            .try_into()
            .map_err(|_| vec![FieldProblem::new("actuators", "expected 8 actuators")])?;
        Ok(Self {
            note: data.note,
            joints,
            actuators,
            geometry: data.geometry,
        })
    }

    /// The calibration as file data (for writing, or editing and re-validating).
    #[must_use]
    pub fn to_file_data(&self) -> CalibrationFile {
        CalibrationFile {
            format_version: FORMAT_VERSION,
            note: self.note.clone(),
            joints: self.joints.to_vec(),
            actuators: self.actuators.to_vec(),
            geometry: self.geometry,
        }
    }

    /// The file's JSON text (pretty, with a trailing newline).
    ///
    /// # Errors
    /// Only if serde_json fails on plain data, which it does not for these types.
    pub fn to_json_string(&self) -> Result<String, serde_json::Error> {
        let mut text = serde_json::to_string_pretty(&self.to_file_data())?;
        text.push('\n');
        Ok(text)
    }

    /// Writes the calibration to `path` atomically: a temporary file in the same directory, synced,
    /// then renamed over `path`. An existing file is first copied to `<path>.<unix seconds>.bak`,
    /// whose path is returned.
    ///
    /// # Errors
    /// [`CalibrationError::Write`] naming the file that could not be written.
    pub fn save(&self, path: &Path) -> Result<Option<PathBuf>, CalibrationError> {
        let text = self.to_json_string().map_err(|e| CalibrationError::Write {
            file: path.to_owned(),
            source: std::io::Error::other(e),
        })?;
        write_atomically(path, text.as_bytes())
    }
}

/// JSON → file data, with the path, line and column of the first error.
pub(super) fn parse_json(text: &str, file: &Path) -> Result<CalibrationFile, CalibrationError> {
    let mut deserializer = serde_json::Deserializer::from_str(text);
    let parse_error = |path: String, e: &serde_json::Error| {
        let full = e.to_string();
        // serde_json appends " at line L column C"; the location goes in front instead.
        let message = match full.rfind(" at line ") {
            Some(i) => full[..i].to_owned(),
            None => full,
        };
        let message = if e.is_syntax() || e.is_eof() {
            format!("not valid JSON: {message}")
        } else {
            message
        };
        let field = missing_field_path(&path, &message).unwrap_or(path);
        CalibrationError::Parse {
            file: file.to_owned(),
            problem: FieldProblem {
                field,
                at: (e.line() > 0).then_some(crate::config::LineCol {
                    line: e.line(),
                    column: e.column(),
                }),
                message,
            },
        }
    };
    let data: CalibrationFile =
        serde_path_to_error::deserialize(&mut deserializer).map_err(|e| {
            let path = format_path(e.path());
            parse_error(path, e.inner())
        })?;
    deserializer
        .end()
        .map_err(|e| parse_error(String::new(), &e))?;
    Ok(data)
}

/// Every problem of `data`, each naming its JSON path.
pub(super) fn validate(data: &CalibrationFile) -> Vec<FieldProblem> {
    let mut p = Vec::new();
    let mut add = |field: String, message: String| p.push(FieldProblem::new(field, message));
    if data.format_version != FORMAT_VERSION {
        add(
            "format_version".into(),
            format!("expected {FORMAT_VERSION}, found {}", data.format_version),
        );
    }
    if data.joints.len() != JOINT_COUNT {
        add(
            "joints".into(),
            format!(
                "expected {JOINT_COUNT} joints (FL, FR, BR, BL × coxa, femur, tibia), found {}",
                data.joints.len()
            ),
        );
    }
    for (i, (j, joint)) in data.joints.iter().zip(Joint::ALL).enumerate() {
        let at = |field: &str| format!("joints[{i}].{field}");
        let expected_name = joint.name();
        if j.name != expected_name {
            add(
                at("name"),
                format!(
                    "expected \"{expected_name}\" (joints are in the order FL, FR, BR, BL × coxa, femur, tibia), found {:?}",
                    j.name
                ),
            );
        }
        if j.id > crate::config::MAX_DYNAMIXEL_ID {
            add(at("id"), format!("expected an ID 0–252, found {}", j.id));
        } else if let Some(k) = data.joints[..i].iter().position(|other| other.id == j.id) {
            add(
                at("id"),
                format!("ID {} is already used by joints[{k}]", j.id),
            );
        }
        let expected_model = ServoModel::for_kind(joint.kind);
        if j.model != expected_model {
            add(
                at("model"),
                format!(
                    "expected \"{}\" for a {} joint, found \"{}\"",
                    expected_model.name(),
                    joint.kind.name(),
                    j.model.name()
                ),
            );
        }
        let zero_ok = (0..=MAX_TICKS).contains(&j.zero_offset_ticks);
        if !zero_ok {
            add(
                at("zero_offset_ticks"),
                format!(
                    "expected 0–{MAX_TICKS} ticks, found {}",
                    j.zero_offset_ticks
                ),
            );
        }
        let l = j.limits_rad;
        let mut limits_ok = true;
        for (name, v) in [("lower", l.lower), ("upper", l.upper)] {
            if !v.is_finite() {
                add(
                    at(&format!("limits_rad.{name}")),
                    format!("expected a finite angle in rad, found {v}"),
                );
                limits_ok = false;
            }
        }
        if limits_ok && l.lower >= l.upper {
            add(
                at("limits_rad.lower"),
                format!(
                    "must be below limits_rad.upper ({} rad), found {}",
                    l.upper, l.lower
                ),
            );
            limits_ok = false;
        }
        if limits_ok && zero_ok {
            for (name, v) in [("lower", l.lower), ("upper", l.upper)] {
                let ticks = raw_ticks(j.zero_offset_ticks, j.direction, v);
                if !ticks.is_some_and(|t| (0..=MAX_TICKS).contains(&t)) {
                    add(
                        at(&format!("limits_rad.{name}")),
                        format!(
                            "{v} rad is {} with zero_offset_ticks {} and direction {}: outside the servo's 0–{MAX_TICKS}",
                            ticks.map_or_else(|| "beyond i32".to_owned(), |t| format!("{t} ticks")),
                            j.zero_offset_ticks,
                            j.direction.sign()
                        ),
                    );
                }
            }
        }
    }
    if data.actuators.len() != CHANNELS {
        add(
            "actuators".into(),
            format!(
                "expected {CHANNELS} actuator channels (fl_femur, fl_tibia, … bl_tibia), found {}",
                data.actuators.len()
            ),
        );
    }
    for (i, (a, channel)) in data.actuators.iter().zip(Channel::ALL).enumerate() {
        let at = |field: &str| format!("actuators[{i}].{field}");
        let expected = channel.name();
        if a.name != expected {
            add(
                at("name"),
                format!(
                    "expected \"{expected}\" (the board's channel order), found {:?}",
                    a.name
                ),
            );
        }
        let stroke = channel.stroke_mm();
        let l = a.limits_mm;
        let mut ok = true;
        for (name, v) in [("lower", l.lower), ("upper", l.upper)] {
            if !(0.0..=stroke).contains(&v) {
                add(
                    at(&format!("limits_mm.{name}")),
                    format!("expected 0–{stroke} mm (the {expected} stroke), found {v}"),
                );
                ok = false;
            }
        }
        if ok && l.lower >= l.upper {
            add(
                at("limits_mm.lower"),
                format!(
                    "must be below limits_mm.upper ({} mm), found {}",
                    l.upper, l.lower
                ),
            );
        }
    }
    let g = &data.geometry;
    for (name, v) in [
        ("coxa_mm", g.coxa_mm),
        ("femur_mm", g.femur_mm),
        ("tibia_mm", g.tibia_mm),
    ] {
        if !(v.is_finite() && v > 0.0 && v <= 1000.0) {
            add(
                format!("geometry.{name}"),
                format!("expected a length of more than 0 and at most 1000 mm, found {v}"),
            );
        }
    }
    for (name, v) in [
        ("foot_outward_mm", g.foot_outward_mm),
        ("rear_foot_back_mm", g.rear_foot_back_mm),
    ] {
        if !(v.is_finite() && v.abs() <= 500.0) {
            add(
                format!("geometry.{name}"),
                format!("expected −500–500 mm, found {v}"),
            );
        }
    }
    if !(g.ground_base_z_mm.is_finite() && g.ground_base_z_mm < 0.0 && g.ground_base_z_mm > -1000.0)
    {
        add(
            "geometry.ground_base_z_mm".into(),
            format!("expected a negative height above −1000 mm (the ground is below the coxa), found {}", g.ground_base_z_mm),
        );
    }
    if !(g.ground_drop_per_extension_mm.is_finite()
        && (0.0..=2.0).contains(&g.ground_drop_per_extension_mm))
    {
        add(
            "geometry.ground_drop_per_extension_mm".into(),
            format!(
                "expected 0–2 mm per mm, found {}",
                g.ground_drop_per_extension_mm
            ),
        );
    }
    p
}

/// Writes `bytes` to `path` through a synced temporary file and a rename, copying an existing file
/// to a timestamped backup first. Returns the backup's path.
pub(crate) fn write_atomically(
    path: &Path,
    bytes: &[u8],
) -> Result<Option<PathBuf>, CalibrationError> {
    let write_error = |file: &Path| {
        let file = file.to_owned();
        move |source| CalibrationError::Write { file, source }
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_owned(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "calibration.json".to_owned());
    let backup = if path.exists() {
        let secs = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        let mut backup = dir.join(format!("{name}.{secs}.bak"));
        let mut n = 1;
        while backup.exists() {
            backup = dir.join(format!("{name}.{secs}-{n}.bak"));
            n += 1;
        }
        std::fs::copy(path, &backup).map_err(write_error(&backup))?;
        Some(backup)
    } else {
        None
    };
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()
    })();
    if let Err(source) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(CalibrationError::Write { file: tmp, source });
    }
    if let Err(source) = std::fs::rename(&tmp, path) {
        let _ = std::fs::remove_file(&tmp);
        return Err(CalibrationError::Write {
            file: path.to_owned(),
            source,
        });
    }
    // Make the rename durable; not every filesystem lets a directory be synced, so this is best effort.
    if let Ok(d) = std::fs::File::open(&dir) {
        let _ = d.sync_all();
    }
    Ok(backup)
}
