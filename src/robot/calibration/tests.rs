//! Tests of the calibration file and the conversions.

use super::*;
use proptest::prelude::*;
use std::path::Path;

const FILE: &str = "calibration/dyret.json";
const REPO_FILE: &str = include_str!("../../../calibration/dyret.json");

fn nominal_json() -> String {
    Calibration::nominal().to_json_string().expect("serialises")
}

fn parse(text: &str) -> Result<Calibration, CalibrationError> {
    Calibration::from_json_str(text, Path::new(FILE))
}

/// The nominal file with `edit` applied to its JSON value.
fn edited(edit: impl FnOnce(&mut serde_json::Value)) -> String {
    let mut v: serde_json::Value = serde_json::from_str(&nominal_json()).expect("json");
    edit(&mut v);
    serde_json::to_string_pretty(&v).expect("json")
}

fn error_of(text: &str) -> (CalibrationError, String) {
    let err = parse(text).expect_err("must be refused");
    let msg = err.to_string();
    assert!(msg.starts_with(FILE), "the message names the file: {msg}");
    (err, msg)
}

fn fields(err: &CalibrationError) -> Vec<String> {
    err.problems().iter().map(|p| p.field.clone()).collect()
}

#[test]
fn nominal_is_valid_and_round_trips_through_json() {
    let nominal = Calibration::nominal();
    assert_eq!(parse(&nominal_json()).expect("valid"), nominal);
    assert_eq!(nominal.servo_ids(), std::array::from_fn(|i| i as u8));
    let fl_coxa = Joint::ALL[0];
    assert_eq!(
        nominal.rad_to_ticks(fl_coxa, 0.0).unwrap().ticks,
        Ticks(2048)
    );
    assert_eq!(nominal.ticks_to_rad(fl_coxa, Ticks(2048)), 0.0);
    assert_eq!(nominal.limits_ticks(fl_coxa), (Ticks(1025), Ticks(3071)));
    let angles = [
        0.1, -0.2, 0.3, 0.0, 1.0, -1.0, 0.5, 1.5, -1.5, 0.01, 0.7, -0.7,
    ];
    let goals = nominal.goals(&angles).expect("no NaN");
    let back = nominal.angles_rad(&goals.map(|g| g.ticks));
    for (a, b) in angles.iter().zip(back) {
        assert!((a - b).abs() <= std::f64::consts::PI / 4096.0, "{a} vs {b}");
    }
}

#[test]
fn nominal_passes_validation() {
    let nominal = Calibration::nominal();
    assert_eq!(
        Calibration::from_file_data(nominal.to_file_data()),
        Ok(nominal)
    );
}

#[test]
fn servo_ids_are_checked_against_the_configuration() {
    let c = Calibration::nominal();
    let ids: Vec<u8> = (0..12).collect();
    assert_eq!(c.check_servo_ids(&ids), Ok(()));
    let mut swapped = ids.clone();
    swapped.swap(3, 4);
    let problems = c.check_servo_ids(&swapped).expect_err("differs");
    let fields: Vec<_> = problems.iter().map(|p| p.field.as_str()).collect();
    assert_eq!(fields, ["joints[3].id", "joints[4].id"]);
    assert!(
        problems[0].message.contains("fr_coxa has ID 3 here but 4"),
        "{}",
        problems[0].message
    );
    assert!(c.check_servo_ids(&ids[..11]).is_err());
}

#[test]
fn repository_file_is_valid_and_uses_the_gait_geometry() {
    let c = parse(REPO_FILE).expect("calibration/dyret.json is valid");
    assert_eq!(*c.geometry(), Geometry::ORIGINAL);
    for joint in Joint::ALL {
        assert_eq!(c.joint(joint).name, joint.name());
    }
}

#[test]
fn original_geometry_is_what_the_gait_uses() {
    use crate::gait::{generator, ik};
    let g = Geometry::ORIGINAL;
    assert_eq!(g.coxa_mm, ik::COXA_MM);
    assert_eq!(g.femur_mm, ik::FEMUR_BASE_MM);
    assert_eq!(g.tibia_mm, ik::TIBIA_BASE_MM);
    assert_eq!(g.foot_outward_mm, generator::FOOT_OUTWARD_MM);
    assert_eq!(g.rear_foot_back_mm, generator::REAR_FOOT_BACK_MM);
    assert_eq!(g.ground_base_z_mm, generator::GROUND_BASE_Z_MM);
    assert_eq!(
        g.ground_drop_per_extension_mm,
        generator::GROUND_PER_EXTENSION
    );
}

#[test]
fn direction_and_offset_apply() {
    let c = parse(&edited(|v| {
        v["joints"][4]["direction"] = (-1).into();
        v["joints"][4]["zero_offset_ticks"] = 2000.into();
    }))
    .expect("valid");
    let fr_femur = Joint::ALL[4];
    // +90° is 1024 ticks against the direction.
    let quarter = std::f64::consts::FRAC_PI_2;
    let goal = c.rad_to_ticks(fr_femur, 1.0).unwrap();
    assert_eq!(goal.ticks, Ticks(2000 - 652));
    assert!(!goal.clamped);
    assert!((c.ticks_to_rad(fr_femur, Ticks(2000 - 1024)) - quarter).abs() < 1e-12);
    let (lo, hi) = c.limits_ticks(fr_femur);
    assert!(lo.0 < 2000 && hi.0 > 2000);
    assert_eq!(
        c.rad_to_ticks(fr_femur, 10.0).unwrap(),
        Goal {
            ticks: lo,
            clamped: true
        }
    );
    assert_eq!(
        c.rad_to_ticks(fr_femur, f64::NEG_INFINITY).unwrap(),
        Goal {
            ticks: hi,
            clamped: true
        }
    );
}

#[test]
fn nan_is_a_typed_error() {
    let c = Calibration::nominal();
    let joint = Joint::ALL[7];
    assert_eq!(
        c.rad_to_ticks(joint, f64::NAN),
        Err(ConversionError::JointNaN { joint })
    );
    let mut angles = [0.0; 12];
    angles[7] = f64::NAN;
    assert_eq!(c.goals(&angles), Err(ConversionError::JointNaN { joint }));
    assert!(c.length_goal(Channel::BrTibia, f64::NAN).is_err());
}

#[test]
fn actuator_lengths_clamp_to_their_limits() {
    let c = Calibration::nominal();
    assert_eq!(
        c.length_goal(Channel::FlTibia, 50.0).unwrap(),
        LengthGoal {
            raw: 5000,
            length_mm: 50.0,
            clamped: false
        }
    );
    assert_eq!(c.length_goal(Channel::FlFemur, 80.0).unwrap().raw, 5000);
    assert!(c.length_goal(Channel::FlFemur, 80.0).unwrap().clamped);
    assert_eq!(
        c.length_goal(Channel::BlTibia, f64::INFINITY).unwrap().raw,
        9500
    );
    assert_eq!(c.length_goal(Channel::BlTibia, -3.0).unwrap().raw, 0);
}

#[test]
fn zero_offsets_can_be_replaced() {
    let c = Calibration::nominal();
    let zeros = std::array::from_fn(|i| Ticks(2000 + i as i32));
    let d = c.with_zero_offsets(zeros).expect("still within range");
    assert_eq!(d.joint(Joint::ALL[3]).zero_offset_ticks, 2003);
    // An offset that pushes the ±1.57 rad limits off the encoder's range is refused.
    let mut bad = zeros;
    bad[0] = Ticks(100);
    let problems = c.with_zero_offsets(bad).expect_err("out of range");
    assert_eq!(problems[0].field, "joints[0].limits_rad.lower");
}

#[test]
fn missing_field_names_the_file_path_and_line() {
    let text = edited(|v| {
        v["joints"][4]["limits_rad"]
            .as_object_mut()
            .unwrap()
            .remove("lower");
    });
    let (err, msg) = error_of(&text);
    assert!(matches!(err, CalibrationError::Parse { .. }));
    assert_eq!(fields(&err), ["joints[4].limits_rad.lower"], "{msg}");
    assert!(msg.contains("missing field `lower`"), "{msg}");
    assert!(err.problems()[0].at.is_some(), "{msg}");
}

#[test]
fn wrong_type_names_the_path_and_what_was_expected() {
    let text = edited(|v| v["joints"][4]["limits_rad"]["lower"] = "low".into());
    let (err, msg) = error_of(&text);
    assert_eq!(fields(&err), ["joints[4].limits_rad.lower"], "{msg}");
    assert!(msg.contains("expected f64"), "{msg}");
    let at = err.problems()[0].at.expect("position");
    let line = text.lines().nth(at.line - 1).expect("line exists");
    assert!(line.contains("\"low\""), "points at the value: {line}");
}

#[test]
fn bad_direction_and_model_say_what_is_expected() {
    let (err, msg) = error_of(&edited(|v| v["joints"][2]["direction"] = 0.into()));
    assert_eq!(fields(&err), ["joints[2].direction"], "{msg}");
    assert!(msg.contains("1 or -1"), "{msg}");
    let (err, msg) = error_of(&edited(|v| v["joints"][2]["model"] = "ax12".into()));
    assert_eq!(fields(&err), ["joints[2].model"], "{msg}");
    assert!(msg.contains("mx106"), "{msg}");
}

#[test]
fn unknown_field_is_refused() {
    let (err, msg) = error_of(&edited(|v| v["joints"][1]["offset"] = 3.into()));
    assert!(matches!(err, CalibrationError::Parse { .. }));
    assert!(fields(&err)[0].starts_with("joints[1]"), "{msg}");
    assert!(msg.contains("unknown field `offset`"), "{msg}");
    let (_, msg) = error_of(&edited(|v| v["extra"] = true.into()));
    assert!(msg.contains("unknown field `extra`"), "{msg}");
}

#[test]
fn syntax_errors_and_trailing_garbage_name_line_and_column() {
    let (err, msg) = error_of("{\n  \"format_version\": 1,,\n}");
    assert!(msg.starts_with(&format!("{FILE}:2:")), "{msg}");
    assert!(msg.contains("not valid JSON"), "{msg}");
    assert!(matches!(err, CalibrationError::Parse { .. }));
    let (_, msg) = error_of(&format!("{}\n]", nominal_json()));
    assert!(msg.contains("not valid JSON"), "{msg}");
    for text in ["", "null", "[]", "{", "\u{0}", "{\"joints\": 5}"] {
        assert!(parse(text).is_err(), "{text:?}");
    }
}

#[test]
fn out_of_range_values_are_each_reported_with_their_path() {
    let text = edited(|v| {
        v["format_version"] = 2.into();
        v["joints"][0]["name"] = "fl_hip".into();
        v["joints"][1]["model"] = "mx64".into();
        v["joints"][3]["id"] = 1.into();
        v["joints"][5]["id"] = 253.into();
        v["joints"][6]["zero_offset_ticks"] = 5000.into();
        v["joints"][7]["limits_rad"]["lower"] = 2.0.into();
        v["joints"][8]["limits_rad"]["upper"] = 3.5.into();
        v["actuators"][1]["limits_mm"]["upper"] = 120.0.into();
        v["actuators"][2]["name"] = "fl_femur".into();
        v["actuators"][4]["limits_mm"]["lower"] = 30.0.into();
        v["actuators"][4]["limits_mm"]["upper"] = 20.0.into();
        v["geometry"]["femur_mm"] = (-185.0).into();
        v["geometry"]["ground_base_z_mm"] = 430.0.into();
    });
    let (err, msg) = error_of(&text);
    assert!(matches!(err, CalibrationError::Invalid { .. }));
    assert_eq!(
        fields(&err),
        [
            "format_version",
            "joints[0].name",
            "joints[1].model",
            "joints[3].id",
            "joints[5].id",
            "joints[6].zero_offset_ticks",
            "joints[7].limits_rad.lower",
            "joints[8].limits_rad.upper",
            "actuators[1].limits_mm.upper",
            "actuators[2].name",
            "actuators[4].limits_mm.lower",
            "geometry.femur_mm",
            "geometry.ground_base_z_mm",
        ],
        "{msg}"
    );
    assert!(
        msg.contains("expected \"mx106\" for a femur joint"),
        "{msg}"
    );
    assert!(msg.contains("ID 1 is already used by joints[1]"), "{msg}");
    assert!(msg.contains("outside the servo's 0–4095"), "{msg}");
    assert_eq!(msg.lines().count(), 13, "one line per problem: {msg}");
}

#[test]
fn wrong_joint_and_actuator_counts_are_reported() {
    let (err, msg) = error_of(&edited(|v| {
        v["joints"].as_array_mut().unwrap().pop();
        let first = v["actuators"][0].clone();
        v["actuators"].as_array_mut().unwrap().push(first);
    }));
    assert_eq!(fields(&err), ["joints", "actuators"], "{msg}");
}

#[test]
fn save_is_atomic_and_keeps_a_backup() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("dyret.json");
    let first = Calibration::nominal();
    assert_eq!(first.save(&path).expect("saved"), None);
    assert_eq!(Calibration::load(&path).expect("loads"), first);
    let second = first.with_zero_offsets([Ticks(2050); 12]).expect("valid");
    let backup = second.save(&path).expect("saved").expect("backup made");
    assert_eq!(Calibration::load(&backup).expect("backup loads"), first);
    assert_eq!(Calibration::load(&path).expect("loads"), second);
    // No temporary files left behind.
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
    assert!(names.iter().all(|n| !n.contains("tmp")), "{names:?}");
}

#[test]
fn load_of_a_missing_file_names_it() {
    let err = Calibration::load(Path::new("/nonexistent/dyret.json")).expect_err("missing");
    assert!(matches!(err, CalibrationError::Read { .. }));
    assert!(
        err.to_string().starts_with("/nonexistent/dyret.json"),
        "{err}"
    );
}

/// A random valid joint calibration: any offset, direction, and limits that fit the encoder.
fn arb_calibration() -> impl Strategy<Value = Calibration> {
    let joint = (0..=MAX_TICKS, any::<bool>(), 0.0..1.0f64, 0.0..1.0f64);
    proptest::collection::vec(joint, JOINT_COUNT).prop_map(|params| {
        let mut data = Calibration::nominal().to_file_data();
        for (j, (zero, negative, a, b)) in data.joints.iter_mut().zip(params) {
            j.zero_offset_ticks = zero;
            j.direction = if negative {
                Direction::Negative
            } else {
                Direction::Positive
            };
            // Room to the encoder's ends in radians, both directions, minus a tick for rounding.
            let tick = std::f64::consts::TAU / 4096.0;
            let below = f64::from(zero) * tick - tick;
            let above = f64::from(MAX_TICKS - zero) * tick - tick;
            let (room_neg, room_pos) = if negative {
                (above, below)
            } else {
                (below, above)
            };
            j.limits_rad = Limits {
                lower: -room_neg.max(0.0) * a - 0.01,
                upper: room_pos.max(0.0) * b + 0.01,
            };
        }
        // Offsets near the ends leave no room for the 0.01 rad margin: fall back to nominal there.
        Calibration::from_file_data(data).unwrap_or_else(|_| Calibration::nominal())
    })
}

/// Any f64: NaN, ±∞, subnormals, huge values, and ordinary angles.
fn arb_angle() -> impl Strategy<Value = f64> {
    prop_oneof![
        proptest::num::f64::ANY,
        -10.0..10.0f64,
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(f64::MAX),
        Just(f64::MIN),
    ]
}

proptest! {
    #[test]
    fn goals_never_leave_the_limits(c in arb_calibration(), rad in arb_angle(), j in 0..JOINT_COUNT) {
        let joint = Joint::ALL[j];
        let (lo, hi) = c.limits_ticks(joint);
        prop_assert!(lo.0 >= 0 && hi.0 <= MAX_TICKS);
        match c.rad_to_ticks(joint, rad) {
            Ok(goal) => {
                prop_assert!(!rad.is_nan());
                prop_assert!(lo <= goal.ticks && goal.ticks <= hi, "{goal:?} outside {lo}..{hi}");
                prop_assert_eq!(goal.clamped, !c.within_limits(joint, rad));
            }
            Err(e) => {
                prop_assert!(rad.is_nan());
                prop_assert_eq!(e, ConversionError::JointNaN { joint });
            }
        }
    }

    #[test]
    fn round_trip_within_half_a_tick(c in arb_calibration(), rad in -4.0..4.0f64, j in 0..JOINT_COUNT) {
        let joint = Joint::ALL[j];
        let l = c.joint(joint).limits_rad;
        let expected = rad.clamp(l.lower, l.upper);
        let goal = c.rad_to_ticks(joint, rad).unwrap();
        let back = c.ticks_to_rad(joint, goal.ticks);
        let half_tick = std::f64::consts::PI / 4096.0;
        prop_assert!((back - expected).abs() <= half_tick + 1e-12, "{rad} → {:?} → {back}", goal.ticks);
    }

    #[test]
    fn every_reading_has_an_angle(c in arb_calibration(), ticks in any::<i32>(), j in 0..JOINT_COUNT) {
        let joint = Joint::ALL[j];
        let rad = c.ticks_to_rad(joint, Ticks(ticks));
        prop_assert!(rad.is_finite());
        if (0..=MAX_TICKS).contains(&ticks) {
            // Readings in the encoder's range convert back to themselves.
            let back = c.rad_to_ticks(joint, rad).unwrap();
            if !back.clamped {
                prop_assert_eq!(back.ticks, Ticks(ticks));
            }
        }
    }

    #[test]
    fn lengths_never_leave_the_limits(mm in arb_angle(), ch in 0..CHANNELS) {
        let c = Calibration::nominal();
        let channel = Channel::ALL[ch];
        if let Ok(goal) = c.length_goal(channel, mm) {
            let l = c.actuator(channel).limits_mm;
            prop_assert!(l.lower <= goal.length_mm && goal.length_mm <= l.upper);
            prop_assert!(goal.raw >= 0 && f64::from(goal.raw) <= l.upper * 100.0 + 0.5);
        } else {
            prop_assert!(mm.is_nan());
        }
    }

    #[test]
    fn arbitrary_json_never_panics(text in "\\PC{0,200}") {
        let _ = parse(&text);
    }
}
