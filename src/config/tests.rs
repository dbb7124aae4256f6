//! Tests of the configuration: the example file, and each kind of bad file with its message.

use super::*;

const EXAMPLE: &str = include_str!("../../systemd/dyret.toml");
const FILE: &str = "/etc/dyret/dyret.toml";

fn parse_str(text: &str) -> Result<DaemonConfig, ConfigError> {
    DaemonConfig::from_toml_str(text, Path::new(FILE))
}

/// The example with `old` replaced by `new` (which must occur exactly once).
fn edited(old: &str, new: &str) -> String {
    assert_eq!(
        EXAMPLE.matches(old).count(),
        1,
        "{old:?} must occur once in the example"
    );
    EXAMPLE.replace(old, new)
}

/// The error for `text`, its message, and its single (first) problem.
fn error_of(text: &str) -> (ConfigError, String) {
    let err = parse_str(text).expect_err("the file must be refused");
    let message = err.to_string();
    (err, message)
}

/// 1-based line of the first occurrence of `needle` in `text`.
fn line_of(text: &str, needle: &str) -> usize {
    let offset = text.find(needle).expect("needle in text");
    text[..offset].matches('\n').count() + 1
}

#[test]
fn example_file_equals_the_defaults() {
    let parsed = parse_str(EXAMPLE).expect("the example parses");
    assert_eq!(parsed, DaemonConfig::default());
}

#[test]
fn defaults_are_valid_and_as_specified() {
    let c = DaemonConfig::default();
    c.validate().expect("defaults are valid");
    assert_eq!(c.servo_bus.servo_ids, (0..12).collect::<Vec<u8>>());
    assert_eq!(c.servo_bus.actuator_board_id, 20);
    assert_eq!(c.servo_bus.baud, 1_000_000);
    assert_eq!(c.control.period(), std::time::Duration::from_millis(10));
    assert_eq!(c.servo_settings.bus_watchdog_raw(), 5);
    assert_eq!(c.servo_settings.return_delay_raw(), 0);
    assert_eq!(c.servo_settings.position_p_gain.coxa, 1024);
    assert_eq!(c.servo_settings.position_p_gain.femur, 844);
    use crate::robot::JointKind;
    assert_eq!(c.servo_settings.position_p_gain.get(JointKind::Coxa), 1024);
    assert_eq!(c.servo_settings.position_p_gain.get(JointKind::Tibia), 844);
}

#[test]
fn serialised_defaults_parse_back_identically() {
    let text = toml::to_string(&DaemonConfig::default()).expect("serialises");
    assert_eq!(parse_str(&text).expect("parses"), DaemonConfig::default());
}

#[test]
fn imu_baud_accepts_probe() {
    let text = edited("baud = 115200", "baud = \"probe\"");
    assert_eq!(parse_str(&text).expect("parses").imu.baud, ImuBaud::Probe);
}

#[test]
fn missing_field_names_file_field_and_line() {
    let text = edited("tilt_limit_deg = 30.0\n", "");
    let (err, msg) = error_of(&text);
    assert!(matches!(err, ConfigError::Parse { .. }), "{err:?}");
    assert!(msg.starts_with(FILE), "{msg}");
    assert!(msg.contains("limits.tilt_limit_deg"), "{msg}");
    assert!(msg.contains("missing field"), "{msg}");
    // Points at the [limits] table.
    let at = err.problems()[0].at.expect("position");
    assert!(at.line >= line_of(&text, "[limits]"), "{msg}");
}

#[test]
fn missing_section_is_named() {
    let start = EXAMPLE.find("[control]").expect("section");
    let end = EXAMPLE.find("[retry]").expect("next section");
    let text = format!("{}{}", &EXAMPLE[..start], &EXAMPLE[end..]);
    let (_, msg) = error_of(&text);
    assert!(msg.contains("field `control`"), "{msg}");
    assert!(msg.contains("missing field"), "{msg}");
}

#[test]
fn wrong_type_names_file_field_line_and_expectation() {
    let text = edited("loop_rate_hz = 100", "loop_rate_hz = \"fast\"");
    let (err, msg) = error_of(&text);
    assert!(matches!(err, ConfigError::Parse { .. }), "{err:?}");
    assert!(
        msg.starts_with(&format!("{FILE}:{}:", line_of(&text, "loop_rate_hz"))),
        "{msg}"
    );
    assert!(msg.contains("control.loop_rate_hz"), "{msg}");
    assert!(msg.contains("u32") || msg.contains("integer"), "{msg}");
}

#[test]
fn wrong_type_in_an_array_names_the_element() {
    let text = edited("5, 6, 7", "5, \"six\", 7");
    let (_, msg) = error_of(&text);
    assert!(msg.contains("servo_bus.servo_ids[6]"), "{msg}");
    assert!(
        msg.starts_with(&format!("{FILE}:{}:", line_of(&text, "servo_ids"))),
        "{msg}"
    );
}

#[test]
fn value_too_big_for_its_type_is_named() {
    let text = edited("actuator_board_id = 20", "actuator_board_id = 300");
    let (_, msg) = error_of(&text);
    assert!(msg.contains("servo_bus.actuator_board_id"), "{msg}");
    assert!(msg.contains("300"), "{msg}");
}

#[test]
fn unknown_field_is_refused_with_the_expected_names() {
    let text = edited(
        "tilt_limit_deg = 30.0",
        "tilt_limit_deg = 30.0\ntilt_limt_deg = 20.0",
    );
    let (err, msg) = error_of(&text);
    assert!(matches!(err, ConfigError::Parse { .. }), "{err:?}");
    assert!(
        msg.starts_with(&format!("{FILE}:{}:", line_of(&text, "tilt_limt_deg"))),
        "{msg}"
    );
    assert!(msg.contains("tilt_limt_deg"), "{msg}");
    assert!(msg.contains("expected one of"), "{msg}");
}

#[test]
fn unknown_section_is_refused() {
    let text = format!("{EXAMPLE}\n[gait]\nspeed = 1\n");
    let (_, msg) = error_of(&text);
    assert!(msg.contains("gait"), "{msg}");
    assert!(msg.contains("unknown field"), "{msg}");
}

#[test]
fn bad_enum_value_lists_the_variants() {
    let text = edited(
        "filter_profile = \"general\"",
        "filter_profile = \"sporty\"",
    );
    let (_, msg) = error_of(&text);
    assert!(msg.contains("imu.filter_profile"), "{msg}");
    assert!(msg.contains("low_mag_dep"), "{msg}");
}

#[test]
fn bad_imu_baud_string_says_what_is_expected() {
    let text = edited("baud = 115200", "baud = \"auto\"");
    let (_, msg) = error_of(&text);
    assert!(msg.contains("imu.baud"), "{msg}");
    assert!(msg.contains("\"probe\""), "{msg}");
}

#[test]
fn syntax_error_names_file_and_line() {
    let text = edited("loop_rate_hz = 100", "loop_rate_hz = = 100");
    let (err, msg) = error_of(&text);
    assert!(matches!(err, ConfigError::Parse { .. }), "{err:?}");
    assert!(
        msg.starts_with(&format!("{FILE}:{}:", line_of(&text, "loop_rate_hz"))),
        "{msg}"
    );
    assert!(msg.contains("not valid TOML"), "{msg}");
}

#[test]
fn out_of_range_loop_rate_names_file_field_line_and_range() {
    let text = edited("loop_rate_hz = 100", "loop_rate_hz = 5000");
    let (err, msg) = error_of(&text);
    assert!(matches!(err, ConfigError::Invalid { .. }), "{err:?}");
    assert_eq!(
        msg,
        format!(
            "{FILE}:{}:16: field `control.loop_rate_hz`: expected 1–1000 Hz, found 5000",
            line_of(&text, "loop_rate_hz")
        )
    );
}

#[test]
fn warn_temperature_must_be_below_stop() {
    let text = edited("temperature_warn_c = 50.0", "temperature_warn_c = 75.0");
    let (_, msg) = error_of(&text);
    assert!(msg.contains("limits.temperature_warn_c"), "{msg}");
    assert!(msg.contains("below limits.temperature_stop_c"), "{msg}");
    assert!(
        msg.starts_with(&format!("{FILE}:{}:", line_of(&text, "temperature_warn_c"))),
        "{msg}"
    );
}

#[test]
fn duplicate_and_out_of_range_ids_are_each_reported() {
    let text = edited("5, 6, 7", "5, 4, 253");
    let (err, msg) = error_of(&text);
    let fields: Vec<_> = err.problems().iter().map(|p| p.field.as_str()).collect();
    assert_eq!(
        fields,
        ["servo_bus.servo_ids[6]", "servo_bus.servo_ids[7]"],
        "{msg}"
    );
    assert!(
        msg.contains("ID 4 is already used by servo_bus.servo_ids[4]"),
        "{msg}"
    );
    assert!(msg.contains("expected an ID 0–252, found 253"), "{msg}");
    // Two lines, each with the file.
    assert_eq!(
        msg.lines().filter(|l| l.starts_with(FILE)).count(),
        2,
        "{msg}"
    );
}

#[test]
fn wrong_number_of_ids_is_reported() {
    let text = edited("9, 10, 11]", "9, 10]");
    let (_, msg) = error_of(&text);
    assert!(msg.contains("expected 12 IDs"), "{msg}");
}

#[test]
fn board_id_must_not_collide_with_a_servo() {
    let text = edited("actuator_board_id = 20", "actuator_board_id = 3");
    let (_, msg) = error_of(&text);
    assert!(msg.contains("servo_bus.actuator_board_id"), "{msg}");
    assert!(msg.contains("already used"), "{msg}");
}

#[test]
fn cross_field_checks() {
    let cases = [
        (
            "output_rate_hz = 100",
            "output_rate_hz = 200",
            "imu.output_rate_hz",
        ),
        (
            "bus_watchdog_ms = 100",
            "bus_watchdog_ms = 110",
            "servo_settings.bus_watchdog_ms",
        ),
        (
            "bus_watchdog_ms = 100",
            "bus_watchdog_ms = 0",
            "servo_settings.bus_watchdog_ms",
        ),
        (
            "loop_rate_hz = 100",
            "loop_rate_hz = 10",
            "servo_settings.bus_watchdog_ms",
        ),
        (
            "imu_stale_timeout_ms = 100",
            "imu_stale_timeout_ms = 10",
            "limits.imu_stale_timeout_ms",
        ),
        (
            "temperature_resume_c = 50.0",
            "temperature_resume_c = 60.0",
            "limits.temperature_resume_c",
        ),
        (
            "input_voltage_min_v = 11.1",
            "input_voltage_min_v = 15.0",
            "limits.input_voltage_min_v",
        ),
        (
            "input_voltage_max_v = 14.8",
            "input_voltage_max_v = 24.0",
            "limits.input_voltage_max_v",
        ),
        (
            "tilt_limit_deg = 30.0",
            "tilt_limit_deg = nan",
            "limits.tilt_limit_deg",
        ),
        (
            "max_complexity = 0.5",
            "max_complexity = 50.0",
            "limits.max_complexity",
        ),
        (
            "status_return_level = 1",
            "status_return_level = 0",
            "servo_settings.status_return_level",
        ),
        (
            "return_delay_us = 0",
            "return_delay_us = 3",
            "servo_settings.return_delay_us",
        ),
        (
            "coxa = 1024",
            "coxa = 20000",
            "servo_settings.position_p_gain.coxa",
        ),
        (
            "slow_move_profile_velocity_rpm = 10.0",
            "slow_move_profile_velocity_rpm = 0.0",
            "servo_settings.slow_move_profile_velocity_rpm",
        ),
        ("baud = 1000000", "baud = 1000001", "servo_bus.baud"),
        ("baud = 115200", "baud = 9600", "imu.baud"),
        (
            "port = \"/dev/dyret-imu\"",
            "port = \"/dev/dyret-servos\"",
            "imu.port",
        ),
        (
            "port = \"/dev/dyret-servos\"",
            "port = \"ttyUSB0\"",
            "servo_bus.port",
        ),
        (
            "startup_attempts = 3",
            "startup_attempts = 0",
            "retry.startup_attempts",
        ),
        (
            "socket = \"/run/dyret/dyret.sock\"",
            "socket = \"\"",
            "paths.socket",
        ),
    ];
    for (old, new, field) in cases {
        let text = edited(old, new);
        let (err, msg) = error_of(&text);
        assert!(matches!(err, ConfigError::Invalid { .. }), "{new}: {err:?}");
        assert!(
            err.problems()
                .iter()
                .any(|p| p.field == field && p.at.is_some()),
            "{new}: expected a located problem with {field}, got {msg}"
        );
        assert!(msg.starts_with(FILE), "{msg}");
    }
}

#[test]
fn load_reads_the_file_and_resolves_relative_paths() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("dyret.toml");
    let text = edited(
        "calibration_file = \"/etc/dyret/calibration.json\"",
        "calibration_file = \"calibration.json\"",
    );
    std::fs::write(&path, text).expect("write");
    let config = DaemonConfig::load(&path).expect("loads");
    assert_eq!(
        config.paths.calibration_file,
        dir.path().join("calibration.json")
    );
    assert_eq!(config.paths.socket, PathBuf::from("/run/dyret/dyret.sock"));
}

#[test]
fn load_of_a_missing_file_names_it() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("nope.toml");
    let err = DaemonConfig::load(&path).expect_err("missing");
    assert!(matches!(err, ConfigError::Read { .. }));
    assert!(err.to_string().contains("nope.toml"), "{err}");
}

#[test]
fn garbage_never_panics() {
    for text in [
        "",
        "\u{0}",
        "[",
        "a = [1,",
        "servo_bus = 3",
        "[[servo_bus]]\n",
        "é = 1",
    ] {
        assert!(parse_str(text).is_err(), "{text:?}");
    }
}

#[test]
fn explicit_config_must_exist_and_overrides_are_validated() {
    let dir = tempfile::tempdir().expect("temp dir");
    let missing = dir.path().join("none.toml");
    assert!(matches!(
        DaemonConfig::load_or_default(Some(&missing)),
        Err(ConfigError::Read { .. })
    ));
    let path = dir.path().join("dyret.toml");
    std::fs::write(&path, EXAMPLE).expect("write");
    let (config, source) = DaemonConfig::load_or_default(Some(&path)).expect("loads");
    assert_eq!(source.as_deref(), Some(path.as_path()));
    let config = config
        .with_overrides(Some("/tmp/d.sock".into()), None)
        .expect("valid");
    assert_eq!(config.paths.socket, PathBuf::from("/tmp/d.sock"));
    let problems = config
        .with_overrides(None, Some(PathBuf::new()))
        .expect_err("empty");
    assert_eq!(problems[0].field, "paths.state_dir");
}

#[test]
fn the_mocap_section_is_checked_like_the_others() {
    // A rigid body by id, unicast, z up: accepted.
    let text = edited(
        "rigid_body = { name = \"DyRET\" }",
        "rigid_body = { id = 3 }",
    )
    .replace("transport = \"multicast\"", "transport = \"unicast\"")
    .replace("up_axis = \"y\"", "up_axis = \"z\"");
    let c = parse_str(&text).expect("valid");
    assert_eq!(c.mocap.rigid_body, RigidBodySelector::Id(3));
    assert_eq!(c.mocap.transport, MocapTransport::Unicast);
    assert_eq!(c.mocap.up_axis, UpAxis::Z);
    // Each bad value names its field and line.
    for (old, new, field) in [
        (
            "multicast_group = \"239.255.42.99\"",
            "multicast_group = \"10.0.0.1\"",
            "mocap.multicast_group",
        ),
        (
            "max_latency_ms = 50.0",
            "max_latency_ms = 0.0",
            "mocap.max_latency_ms",
        ),
        (
            "max_dropout_ms = 200.0",
            "max_dropout_ms = -5.0",
            "mocap.max_dropout_ms",
        ),
        (
            "geofence_m = [-2.0, -2.0, 2.0, 2.0]",
            "geofence_m = [2.0, -2.0, -2.0, 2.0]",
            "mocap.geofence_m",
        ),
        (
            "geofence_margin_m = 0.3",
            "geofence_margin_m = 2.5",
            "mocap.geofence_margin_m",
        ),
        (
            "heading_offset_deg = 0.0",
            "heading_offset_deg = 270.0",
            "mocap.heading_offset_deg",
        ),
        ("data_port = 1511", "data_port = 0", "mocap.command_port"),
    ] {
        let text = edited(old, new);
        let (err, msg) = error_of(&text);
        assert!(matches!(err, ConfigError::Invalid { .. }), "{err:?}");
        assert!(msg.contains(field), "{msg}");
    }
    // Wrong words are refused by the parser, naming the field.
    let (_, msg) = error_of(&edited("up_axis = \"y\"", "up_axis = \"x\""));
    assert!(msg.contains("mocap.up_axis"), "{msg}");
    let (_, msg) = error_of(&edited(
        "server_address = \"127.0.0.1\"",
        "server_address = \"motive\"",
    ));
    assert!(msg.contains("mocap.server_address"), "{msg}");
    // An old file without the section is told which.
    let start = EXAMPLE.find("[mocap]").expect("section");
    let (_, msg) = error_of(&EXAMPLE[..start]);
    assert!(msg.contains("field `mocap`"), "{msg}");
}

#[test]
fn the_geofence_keeps_its_margin() {
    let m = MocapConfig::default();
    assert!(m.inside_geofence(0.0, 0.0));
    assert!(m.inside_geofence(1.69, -1.69));
    assert!(!m.inside_geofence(1.71, 0.0));
    assert!(!m.inside_geofence(0.0, -1.8));
}
