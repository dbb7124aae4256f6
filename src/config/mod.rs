//! The daemon's configuration: one TOML file, by default [`DEFAULT_CONFIG_PATH`].
//!
//! The documented example is `systemd/dyret.toml` in the repository (installed as
//! `/etc/dyret/dyret.toml`); it equals [`DaemonConfig::default()`], which a test checks.
//!
//! Every field must be present in a file (there are no per-field serde defaults) and unknown fields
//! are refused: a safety limit must never be taken silently from a default because its name was
//! misspelt, and an old file that lacks a new field gets an error naming it. Relative paths in the
//! `[paths]` section are relative to the directory of the configuration file, not to the daemon's
//! working directory (which is `/` under systemd).
//!
//! [`DaemonConfig::load`] reports the file, the field's key path (e.g. `limits.temperature_warn_c`),
//! its line and column, and what was expected — both for syntax and type errors (from `toml`) and for
//! the range and consistency checks of [`DaemonConfig::validate`].

pub(crate) mod error;
mod mocap;

pub use error::{ConfigError, FieldProblem, LineCol};
pub use mocap::{MocapConfig, MocapTransport, RigidBodySelector, UpAxis, NATNET_MULTICAST_GROUP};

use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// Where the daemon looks for its configuration when not told otherwise.
pub const DEFAULT_CONFIG_PATH: &str = "/etc/dyret/dyret.toml";

/// Baud rates an MX-series servo (Protocol 2.0 firmware) can be set to.
pub const DYNAMIXEL_BAUD_RATES: [u32; 8] = [
    9_600, 57_600, 115_200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000,
];

/// Baud rates the MTi-30 supports (xbus.md, SetBaudrate codes).
pub const IMU_BAUD_RATES: [u32; 6] = [115_200, 230_400, 460_800, 921_600, 2_000_000, 4_000_000];

/// Bytes of one MTData2 frame with the items the daemon configures (xbus.md): used to check that the
/// chosen output rate fits the baud rate.
pub const IMU_FRAME_BYTES: u32 = 73;

/// Servos on the bus (one per joint).
pub const SERVO_COUNT: usize = crate::robot::JOINT_COUNT;

/// Highest usable Dynamixel ID (253 is reserved, 254 is broadcast).
pub const MAX_DYNAMIXEL_ID: u8 = 252;

/// The whole daemon configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DaemonConfig {
    /// The Dynamixel bus: servos and the actuator board.
    pub servo_bus: ServoBusConfig,
    /// The Xsens MTi-30.
    pub imu: ImuConfig,
    /// The control loop.
    pub control: ControlConfig,
    /// What to do when a bus transaction fails.
    pub retry: RetryPolicy,
    /// Health and safety limits.
    pub limits: SafetyLimits,
    /// Servo control-table settings written at start-up.
    pub servo_settings: ServoSettings,
    /// Files and sockets.
    pub paths: PathsConfig,
    /// Motion capture (off by default).
    pub mocap: MocapConfig,
}

/// The Dynamixel bus (one FTDI adapter: 12 servos and the actuator board).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoBusConfig {
    /// Serial device; the udev rule in `systemd/99-dyret.rules` creates the stable name.
    pub port: PathBuf,
    /// Line rate, bit/s; must match the servos' Baud Rate setting.
    pub baud: u32,
    /// Servo IDs in joint order FL, FR, BR, BL × coxa, femur, tibia (12 IDs).
    pub servo_ids: Vec<u8>,
    /// ID of the linear-actuator board on the same bus.
    pub actuator_board_id: u8,
    /// Added to every computed reply deadline for USB scheduling and adapter latency, ms.
    pub usb_margin_ms: u32,
}

/// The IMU's baud rate: a fixed rate, or `"probe"` to try every supported rate at start-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImuBaud {
    /// This rate, bit/s.
    Fixed(u32),
    /// Try [`IMU_BAUD_RATES`] in turn until the device answers.
    Probe,
}

impl Serialize for ImuBaud {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match self {
            Self::Fixed(baud) => serializer.serialize_u32(*baud),
            Self::Probe => serializer.serialize_str("probe"),
        }
    }
}

impl<'de> Deserialize<'de> for ImuBaud {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct BaudVisitor;
        impl serde::de::Visitor<'_> for BaudVisitor {
            type Value = ImuBaud;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a baud rate (an integer such as 115200) or the string \"probe\"")
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<ImuBaud, E> {
                u32::try_from(v)
                    .map(ImuBaud::Fixed)
                    .map_err(|_| E::invalid_value(serde::de::Unexpected::Signed(v), &self))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<ImuBaud, E> {
                u32::try_from(v)
                    .map(ImuBaud::Fixed)
                    .map_err(|_| E::invalid_value(serde::de::Unexpected::Unsigned(v), &self))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<ImuBaud, E> {
                if v == "probe" {
                    Ok(ImuBaud::Probe)
                } else {
                    Err(E::invalid_value(serde::de::Unexpected::Str(v), &self))
                }
            }
        }
        deserializer.deserialize_any(BaudVisitor)
    }
}

/// The MTi-30's sensor-fusion filter profile (the names Xsens uses for the MTi-10/100 series).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FilterProfile {
    /// `general`: the device default; moderate magnetic disturbance expected.
    General,
    /// `high_mag_dep`: trusts the magnetometer heavily (clean magnetic field).
    HighMagDep,
    /// `dynamic`: fast accelerations expected, magnetometer moderately trusted.
    Dynamic,
    /// `low_mag_dep`: disturbed magnetic field (motors nearby); heading drifts more.
    LowMagDep,
    /// `vru_general`: no magnetometer at all (roll and pitch only, heading unreferenced).
    VruGeneral,
}

impl FilterProfile {
    /// The profile's number in SetFilterProfile (MTi 10/100 series).
    #[must_use]
    pub fn xbus_number(self) -> u16 {
        match self {
            Self::General => 39,
            Self::HighMagDep => 40,
            Self::Dynamic => 41,
            Self::LowMagDep => 42,
            Self::VruGeneral => 43,
        }
    }
}

/// The Xsens MTi-30 on its own USB serial port.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuConfig {
    /// Serial device (stable udev name).
    pub port: PathBuf,
    /// Line rate or `"probe"`.
    pub baud: ImuBaud,
    /// Output rate of orientation, acceleration and rate of turn, Hz.
    pub output_rate_hz: u32,
    /// Sensor-fusion filter profile.
    pub filter_profile: FilterProfile,
}

/// The fixed-rate control loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlConfig {
    /// Ticks per second (one Sync Write + one Sync Read each).
    pub loop_rate_hz: u32,
}

impl ControlConfig {
    /// The tick period.
    #[must_use]
    pub fn period(&self) -> std::time::Duration {
        std::time::Duration::from_secs_f64(1.0 / f64::from(self.loop_rate_hz.max(1)))
    }
}

/// What to do when a bus transaction fails.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RetryPolicy {
    /// Extra attempts of a failed read within the same control tick (0 = none).
    pub tick_retries: u32,
    /// Attempts of each start-up transaction (ping, configure) before giving up.
    pub startup_attempts: u32,
    /// Pause between start-up attempts, ms.
    pub startup_retry_delay_ms: u32,
}

/// Health and safety limits (dyret-robot.md: the original's 50/70 °C and 11.1–14.8 V).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyLimits {
    /// A servo at or above this temperature raises a warning, °C.
    pub temperature_warn_c: f64,
    /// A servo at or above this temperature stops the evaluation (invalid) and starts a cool-down, °C.
    pub temperature_stop_c: f64,
    /// A cool-down (torque off) lasts until every servo is at or below this temperature, °C.
    pub temperature_resume_c: f64,
    /// Lowest acceptable servo input voltage, V.
    pub input_voltage_min_v: f64,
    /// Highest acceptable servo input voltage, V.
    pub input_voltage_max_v: f64,
    /// Roll or pitch beyond this is a fall (torque off), degrees.
    pub tilt_limit_deg: f64,
    /// No IMU sample for this long is a fault, ms.
    pub imu_stale_timeout_ms: u32,
    /// This many failed bus transactions in a row is a fault.
    pub max_consecutive_comm_failures: u32,
    /// The highest gait complexity (0–1) the daemon walks or runs an experiment at; above
    /// 0.5 the paper saw falls and damage on the robot.
    pub max_complexity: f64,
}

/// A value per joint kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerJointKind<T> {
    /// Hip abduction (MX-64).
    pub coxa: T,
    /// Hip flexion (MX-106).
    pub femur: T,
    /// Knee (MX-106).
    pub tibia: T,
}

impl<T: Copy> PerJointKind<T> {
    /// The value for `kind`.
    #[must_use]
    pub fn get(&self, kind: crate::robot::JointKind) -> T {
        use crate::robot::JointKind;
        match kind {
            JointKind::Coxa => self.coxa,
            JointKind::Femur => self.femur,
            JointKind::Tibia => self.tibia,
        }
    }
}

/// Servo control-table settings the daemon writes at start-up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoSettings {
    /// Return Delay Time, µs (2 µs steps, 0–508).
    pub return_delay_us: u32,
    /// Status Return Level: 1 = replies to Ping and Read only, 2 = to every instruction.
    pub status_return_level: u8,
    /// Position P Gain (raw, KpP = raw / 128).
    pub position_p_gain: PerJointKind<u16>,
    /// Position I Gain (raw, KpI = raw / 65536).
    pub position_i_gain: PerJointKind<u16>,
    /// Position D Gain (raw, KpD = raw / 16).
    pub position_d_gain: PerJointKind<u16>,
    /// Profile Velocity for slow moves (start-up, rest pose), rpm.
    pub slow_move_profile_velocity_rpm: f64,
    /// Profile Velocity while walking, rpm; 0 = unlimited (as the original).
    pub walking_profile_velocity_rpm: f64,
    /// Bus Watchdog of the servos and the actuator board, ms (20 ms steps, 20–2540).
    pub bus_watchdog_ms: u32,
}

impl ServoSettings {
    /// Return Delay Time in its raw 2 µs units (valid after [`DaemonConfig::validate`]).
    #[must_use]
    pub fn return_delay_raw(&self) -> u8 {
        u8::try_from(self.return_delay_us / 2).unwrap_or(u8::MAX)
    }

    /// Bus Watchdog in its raw 20 ms units (valid after [`DaemonConfig::validate`]).
    #[must_use]
    pub fn bus_watchdog_raw(&self) -> u8 {
        u8::try_from(self.bus_watchdog_ms / 20)
            .unwrap_or(127)
            .min(127)
    }
}

/// Files and sockets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathsConfig {
    /// Where experiments (journals, results) are stored.
    pub state_dir: PathBuf,
    /// The control socket (in the runtime directory).
    pub socket: PathBuf,
    /// The calibration file (JSON, see `calibration/README.md`).
    pub calibration_file: PathBuf,
}

impl Default for DaemonConfig {
    fn default() -> Self {
        Self {
            servo_bus: ServoBusConfig {
                port: PathBuf::from("/dev/dyret-servos"),
                baud: 1_000_000,
                servo_ids: (0..12).collect(),
                actuator_board_id: 20,
                usb_margin_ms: 3,
            },
            imu: ImuConfig {
                port: PathBuf::from("/dev/dyret-imu"),
                baud: ImuBaud::Fixed(115_200),
                output_rate_hz: 100,
                filter_profile: FilterProfile::General,
            },
            control: ControlConfig { loop_rate_hz: 100 },
            retry: RetryPolicy {
                tick_retries: 1,
                startup_attempts: 3,
                startup_retry_delay_ms: 100,
            },
            limits: SafetyLimits {
                temperature_warn_c: 50.0,
                temperature_stop_c: 70.0,
                temperature_resume_c: 50.0,
                input_voltage_min_v: 11.1,
                input_voltage_max_v: 14.8,
                tilt_limit_deg: 30.0,
                imu_stale_timeout_ms: 100,
                max_consecutive_comm_failures: 5,
                max_complexity: 0.5,
            },
            servo_settings: ServoSettings {
                return_delay_us: 0,
                status_return_level: 1,
                position_p_gain: PerJointKind {
                    coxa: 1024,
                    femur: 844,
                    tibia: 844,
                },
                position_i_gain: PerJointKind {
                    coxa: 0,
                    femur: 0,
                    tibia: 0,
                },
                position_d_gain: PerJointKind {
                    coxa: 0,
                    femur: 0,
                    tibia: 0,
                },
                slow_move_profile_velocity_rpm: 10.0,
                walking_profile_velocity_rpm: 0.0,
                bus_watchdog_ms: 100,
            },
            paths: PathsConfig {
                state_dir: PathBuf::from("/var/lib/dyret"),
                socket: PathBuf::from("/run/dyret/dyret.sock"),
                calibration_file: PathBuf::from("/etc/dyret/calibration.json"),
            },
            mocap: MocapConfig::default(),
        }
    }
}

impl DaemonConfig {
    /// Reads, parses and validates the file at `path`, then makes the `[paths]` relative to the file's
    /// directory.
    ///
    /// # Errors
    /// [`ConfigError::Read`] if the file cannot be read, [`ConfigError::Parse`] for a syntax error, an
    /// unknown, missing or wrongly typed field, [`ConfigError::Invalid`] for values out of range.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            file: path.to_owned(),
            source,
        })?;
        let mut config = Self::from_toml_str(&text, path)?;
        let base = path.parent().unwrap_or_else(|| Path::new(""));
        config.paths.resolve_relative_to(base);
        Ok(config)
    }

    /// The configuration for `dyret daemon`: the file given with `--config` (which must exist), else
    /// [`DEFAULT_CONFIG_PATH`] if it exists, else the built-in defaults. Returns the file used, or
    /// `None` for the defaults (which the daemon should log).
    ///
    /// # Errors
    /// As [`DaemonConfig::load`].
    pub fn load_or_default(
        explicit: Option<&Path>,
    ) -> Result<(Self, Option<PathBuf>), ConfigError> {
        let path = match explicit {
            Some(path) => path,
            None if Path::new(DEFAULT_CONFIG_PATH).exists() => Path::new(DEFAULT_CONFIG_PATH),
            None => return Ok((Self::default(), None)),
        };
        Ok((Self::load(path)?, Some(path.to_owned())))
    }

    /// Replaces the socket and state directory (`dyret daemon --socket`, `--state-dir`) and
    /// validates again.
    ///
    /// # Errors
    /// The problems, naming `paths.socket` / `paths.state_dir`.
    pub fn with_overrides(
        mut self,
        socket: Option<PathBuf>,
        state_dir: Option<PathBuf>,
    ) -> Result<Self, Vec<FieldProblem>> {
        if let Some(socket) = socket {
            self.paths.socket = socket;
        }
        if let Some(state_dir) = state_dir {
            self.paths.state_dir = state_dir;
        }
        self.validate()?;
        Ok(self)
    }

    /// Parses and validates `text`; `file` is the name used in errors. Paths are left as written.
    ///
    /// # Errors
    /// As [`DaemonConfig::load`], except [`ConfigError::Read`].
    pub fn from_toml_str(text: &str, file: &Path) -> Result<Self, ConfigError> {
        let config = parse(text, file)?;
        config.validate().map_err(|mut problems| {
            for problem in &mut problems {
                problem.at =
                    span_of_field(text, &problem.field).map(|o| LineCol::of_offset(text, o));
            }
            ConfigError::Invalid {
                file: file.to_owned(),
                problems,
            }
        })?;
        Ok(config)
    }

    /// Range and consistency checks; every problem found, each naming its field.
    ///
    /// # Errors
    /// The list of problems (never empty when `Err`).
    pub fn validate(&self) -> Result<(), Vec<FieldProblem>> {
        let mut p = Problems::default();
        self.validate_bus(&mut p);
        self.validate_imu(&mut p);
        self.validate_control(&mut p);
        self.validate_limits(&mut p);
        self.validate_servo_settings(&mut p);
        self.validate_paths(&mut p);
        self.mocap.validate(&mut p);
        p.finish()
    }

    fn validate_bus(&self, p: &mut Problems) {
        let bus = &self.servo_bus;
        if !bus.port.is_absolute() {
            p.add(
                "servo_bus.port",
                format!("expected an absolute device path, found {:?}", bus.port),
            );
        }
        if !DYNAMIXEL_BAUD_RATES.contains(&bus.baud) {
            p.add(
                "servo_bus.baud",
                format!(
                    "expected one of {DYNAMIXEL_BAUD_RATES:?} bit/s, found {}",
                    bus.baud
                ),
            );
        }
        if bus.servo_ids.len() != SERVO_COUNT {
            p.add(
                "servo_bus.servo_ids",
                format!(
                    "expected {SERVO_COUNT} IDs (FL, FR, BR, BL × coxa, femur, tibia), found {}",
                    bus.servo_ids.len()
                ),
            );
        }
        for (i, &id) in bus.servo_ids.iter().enumerate() {
            let field = format!("servo_bus.servo_ids[{i}]");
            if id > MAX_DYNAMIXEL_ID {
                p.add(
                    &field,
                    format!("expected an ID 0–{MAX_DYNAMIXEL_ID}, found {id}"),
                );
            } else if let Some(j) = bus.servo_ids[..i].iter().position(|&other| other == id) {
                p.add(
                    &field,
                    format!("ID {id} is already used by servo_bus.servo_ids[{j}]"),
                );
            }
        }
        let board = bus.actuator_board_id;
        if board > MAX_DYNAMIXEL_ID {
            p.add(
                "servo_bus.actuator_board_id",
                format!("expected an ID 0–{MAX_DYNAMIXEL_ID}, found {board}"),
            );
        } else if let Some(j) = bus.servo_ids.iter().position(|&id| id == board) {
            p.add(
                "servo_bus.actuator_board_id",
                format!("ID {board} is already used by servo_bus.servo_ids[{j}]"),
            );
        }
        if bus.usb_margin_ms > 100 {
            p.add(
                "servo_bus.usb_margin_ms",
                format!("expected 0–100 ms, found {}", bus.usb_margin_ms),
            );
        }
    }

    fn validate_imu(&self, p: &mut Problems) {
        let imu = &self.imu;
        if !imu.port.is_absolute() {
            p.add(
                "imu.port",
                format!("expected an absolute device path, found {:?}", imu.port),
            );
        } else if imu.port == self.servo_bus.port {
            p.add(
                "imu.port",
                "the IMU and the servo bus cannot share one serial port",
            );
        }
        if let ImuBaud::Fixed(baud) = imu.baud {
            if !IMU_BAUD_RATES.contains(&baud) {
                p.add(
                    "imu.baud",
                    format!("expected \"probe\" or one of {IMU_BAUD_RATES:?} bit/s, found {baud}"),
                );
            }
        }
        if !(1..=400).contains(&imu.output_rate_hz) {
            p.add(
                "imu.output_rate_hz",
                format!(
                    "expected 1–400 Hz (the MTi-30's orientation limit), found {}",
                    imu.output_rate_hz
                ),
            );
        } else if let ImuBaud::Fixed(baud) = imu.baud {
            // 10 bits per byte on the wire (8N1).
            let needed = u64::from(imu.output_rate_hz) * u64::from(IMU_FRAME_BYTES) * 10;
            if IMU_BAUD_RATES.contains(&baud) && needed > u64::from(baud) {
                p.add(
                    "imu.output_rate_hz",
                    format!(
                        "{} Hz of {IMU_FRAME_BYTES}-byte frames needs {needed} bit/s, more than imu.baud ({baud})",
                        imu.output_rate_hz
                    ),
                );
            }
        }
    }

    fn validate_control(&self, p: &mut Problems) {
        let rate = self.control.loop_rate_hz;
        if !(1..=1000).contains(&rate) {
            p.add(
                "control.loop_rate_hz",
                format!("expected 1–1000 Hz, found {rate}"),
            );
        }
        let retry = &self.retry;
        if retry.tick_retries > 5 {
            p.add(
                "retry.tick_retries",
                format!(
                    "expected 0–5 (retries must fit in one tick), found {}",
                    retry.tick_retries
                ),
            );
        }
        if !(1..=100).contains(&retry.startup_attempts) {
            p.add(
                "retry.startup_attempts",
                format!("expected 1–100, found {}", retry.startup_attempts),
            );
        }
        if retry.startup_retry_delay_ms > 10_000 {
            p.add(
                "retry.startup_retry_delay_ms",
                format!(
                    "expected 0–10000 ms, found {}",
                    retry.startup_retry_delay_ms
                ),
            );
        }
    }

    fn validate_limits(&self, p: &mut Problems) {
        let l = &self.limits;
        let temps = [
            ("limits.temperature_warn_c", l.temperature_warn_c),
            ("limits.temperature_stop_c", l.temperature_stop_c),
            ("limits.temperature_resume_c", l.temperature_resume_c),
        ];
        let mut temps_ok = true;
        for (field, t) in temps {
            // The MX servos' own Temperature Limit is at most 100 °C.
            if !(0.0..=100.0).contains(&t) {
                p.add(field, format!("expected 0–100 °C, found {t}"));
                temps_ok = false;
            }
        }
        if temps_ok {
            if l.temperature_warn_c >= l.temperature_stop_c {
                p.add(
                    "limits.temperature_warn_c",
                    format!(
                        "must be below limits.temperature_stop_c ({} °C), found {}",
                        l.temperature_stop_c, l.temperature_warn_c
                    ),
                );
            }
            if l.temperature_resume_c > l.temperature_warn_c {
                p.add(
                    "limits.temperature_resume_c",
                    format!(
                        "must be at most limits.temperature_warn_c ({} °C), found {}",
                        l.temperature_warn_c, l.temperature_resume_c
                    ),
                );
            }
        }
        let mut volts_ok = true;
        for (field, v) in [
            ("limits.input_voltage_min_v", l.input_voltage_min_v),
            ("limits.input_voltage_max_v", l.input_voltage_max_v),
        ] {
            // The MX servos' Min/Max Voltage Limit range.
            if !(9.5..=16.0).contains(&v) {
                p.add(
                    field,
                    format!("expected 9.5–16.0 V (the MX servos' range), found {v}"),
                );
                volts_ok = false;
            }
        }
        if volts_ok && l.input_voltage_min_v >= l.input_voltage_max_v {
            p.add(
                "limits.input_voltage_min_v",
                format!(
                    "must be below limits.input_voltage_max_v ({} V), found {}",
                    l.input_voltage_max_v, l.input_voltage_min_v
                ),
            );
        }
        if !(0.0..=1.0).contains(&l.max_complexity) {
            p.add(
                "limits.max_complexity",
                format!(
                    "expected 0–1 (a fraction, 0.5 = 50 %), found {}",
                    l.max_complexity
                ),
            );
        }
        if !(l.tilt_limit_deg > 0.0 && l.tilt_limit_deg <= 90.0) {
            p.add(
                "limits.tilt_limit_deg",
                format!(
                    "expected more than 0 and at most 90 degrees, found {}",
                    l.tilt_limit_deg
                ),
            );
        }
        // At least two IMU sample periods, or a single late sample would be a fault.
        let rate = self.imu.output_rate_hz.max(1);
        let min_stale_ms = 2000_u32.div_ceil(rate);
        if l.imu_stale_timeout_ms < min_stale_ms || l.imu_stale_timeout_ms > 10_000 {
            p.add(
                "limits.imu_stale_timeout_ms",
                format!(
                    "expected {min_stale_ms}–10000 ms (at least two samples at imu.output_rate_hz = {rate}), found {}",
                    l.imu_stale_timeout_ms
                ),
            );
        }
        if !(1..=1000).contains(&l.max_consecutive_comm_failures) {
            p.add(
                "limits.max_consecutive_comm_failures",
                format!("expected 1–1000, found {}", l.max_consecutive_comm_failures),
            );
        }
    }

    fn validate_servo_settings(&self, p: &mut Problems) {
        let s = &self.servo_settings;
        if s.return_delay_us > 508 || !s.return_delay_us.is_multiple_of(2) {
            p.add(
                "servo_settings.return_delay_us",
                format!(
                    "expected an even number of µs, 0–508, found {}",
                    s.return_delay_us
                ),
            );
        }
        if !(1..=2).contains(&s.status_return_level) {
            p.add(
                "servo_settings.status_return_level",
                format!(
                    "expected 1 (replies to Ping and Read) or 2 (to everything); 0 would silence Sync Read, found {}",
                    s.status_return_level
                ),
            );
        }
        for (name, gains) in [
            ("position_p_gain", &s.position_p_gain),
            ("position_i_gain", &s.position_i_gain),
            ("position_d_gain", &s.position_d_gain),
        ] {
            for (kind, g) in [
                ("coxa", gains.coxa),
                ("femur", gains.femur),
                ("tibia", gains.tibia),
            ] {
                if g > 16383 {
                    p.add(
                        format!("servo_settings.{name}.{kind}"),
                        format!("expected 0–16383, found {g}"),
                    );
                }
            }
        }
        let slow = s.slow_move_profile_velocity_rpm;
        if !(slow > 0.0 && slow <= 100.0) {
            p.add(
                "servo_settings.slow_move_profile_velocity_rpm",
                format!(
                    "expected more than 0 and at most 100 rpm (0 would be unlimited), found {slow}"
                ),
            );
        }
        let walking = s.walking_profile_velocity_rpm;
        // Profile Velocity holds at most 32767 steps of 0.229 rpm.
        if !(0.0..=7500.0).contains(&walking) {
            p.add(
                "servo_settings.walking_profile_velocity_rpm",
                format!("expected 0 (unlimited) to 7500 rpm, found {walking}"),
            );
        }
        let wd = s.bus_watchdog_ms;
        if !(20..=2540).contains(&wd) || !wd.is_multiple_of(20) {
            p.add(
                "servo_settings.bus_watchdog_ms",
                format!("expected a multiple of 20 ms, 20–2540 (0 would disable it), found {wd}"),
            );
        } else {
            // The watchdog must not bite while the daemon is merely between two ticks.
            let rate = self.control.loop_rate_hz.max(1);
            let min_ms = 2000_u32.div_ceil(rate);
            if wd < min_ms {
                p.add(
                    "servo_settings.bus_watchdog_ms",
                    format!(
                        "must be at least two control ticks ({min_ms} ms at control.loop_rate_hz = {rate}), found {wd}"
                    ),
                );
            }
        }
    }

    fn validate_paths(&self, p: &mut Problems) {
        for (field, path) in [
            ("paths.state_dir", &self.paths.state_dir),
            ("paths.socket", &self.paths.socket),
            ("paths.calibration_file", &self.paths.calibration_file),
        ] {
            if path.as_os_str().is_empty() {
                p.add(field, "expected a path, found an empty string");
            }
        }
    }
}

impl PathsConfig {
    /// Makes relative paths relative to `base` (the configuration file's directory).
    pub fn resolve_relative_to(&mut self, base: &Path) {
        for path in [
            &mut self.state_dir,
            &mut self.socket,
            &mut self.calibration_file,
        ] {
            if path.is_relative() {
                *path = base.join(&*path);
            }
        }
    }
}

/// Collects problems.
#[derive(Default)]
struct Problems(Vec<FieldProblem>);

impl Problems {
    fn add(&mut self, field: impl Into<String>, message: impl Into<String>) {
        self.0.push(FieldProblem::new(field, message));
    }

    fn finish(self) -> Result<(), Vec<FieldProblem>> {
        if self.0.is_empty() {
            Ok(())
        } else {
            Err(self.0)
        }
    }
}

/// TOML → config, with the field path and position of the first error.
fn parse(text: &str, file: &Path) -> Result<DaemonConfig, ConfigError> {
    let parse_error = |problem| ConfigError::Parse {
        file: file.to_owned(),
        problem,
    };
    let deserializer = toml::Deserializer::parse(text).map_err(|e| {
        parse_error(FieldProblem {
            field: String::new(),
            at: e.span().map(|s| LineCol::of_offset(text, s.start)),
            message: format!("not valid TOML: {}", e.message().trim_end()),
        })
    })?;
    serde_path_to_error::deserialize(deserializer).map_err(|e| {
        let parent = error::format_path(e.path());
        let inner = e.into_inner();
        let message = inner.message().trim_end().to_owned();
        let field = error::missing_field_path(&parent, &message).unwrap_or(parent);
        // toml's own span points at the offending value (or the table of a missing field); when it
        // has none, find the field in the document.
        let offset = inner
            .span()
            .map(|s| s.start)
            .or_else(|| span_of_field(text, &field));
        parse_error(FieldProblem {
            at: offset.map(|o| LineCol::of_offset(text, o)),
            field,
            message,
        })
    })
}

/// Byte offset of the value of `field` (a path like `a.b[2].c`) in the TOML `text`, if present.
fn span_of_field(text: &str, field: &str) -> Option<usize> {
    let root = toml::de::DeTable::parse(text).ok()?;
    let root_span = root.span();
    let root = toml::de::DeValue::Table(root.into_inner());
    let mut value = &root;
    let mut span = root_span;
    for segment in field.split('.') {
        let (key, indices) = match segment.find('[') {
            Some(i) => (&segment[..i], &segment[i..]),
            None => (segment, ""),
        };
        let next = value.get(key)?;
        span = next.span();
        value = next.get_ref();
        for index in indices.split(['[', ']']).filter(|s| !s.is_empty()) {
            let next = value.get(index.parse::<usize>().ok()?)?;
            span = next.span();
            value = next.get_ref();
        }
    }
    Some(span.start)
}

#[cfg(test)]
mod tests;
