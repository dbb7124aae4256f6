//! Raw control-table values ↔ SI units: the one place each conversion lives.
//!
//! Conversions from raw are exact multiplications; conversions to raw round to the nearest step and
//! return `None` for non-finite input or a result that does not fit the raw type.

use core::f64::consts::TAU;

/// Position ticks per revolution (0.088° per tick).
pub const TICKS_PER_REV: f64 = 4096.0;
/// Velocity step in rpm.
pub const RPM_PER_STEP: f64 = 0.229;
/// Current step in mA.
pub const MA_PER_STEP: f64 = 3.36;
/// Voltage step in V.
pub const VOLTS_PER_STEP: f64 = 0.1;
/// Servo PWM step in percent.
pub const PWM_PERCENT_PER_STEP: f64 = 0.113;
/// Actuator length step in mm.
pub const MM_PER_LENGTH_STEP: f64 = 0.01;

/// Rounds half away from zero (core has no `f64::round`) and converts if it fits `i32`.
fn round_to_i32(x: f64) -> Option<i32> {
    if !x.is_finite() {
        return None;
    }
    let r = if x >= 0.0 { x + 0.5 } else { x - 0.5 };
    if r >= f64::from(i32::MAX) + 1.0 || r <= f64::from(i32::MIN) - 1.0 {
        return None;
    }
    // In range: truncation after the half offset is rounding.
    Some(r as i32)
}

/// Position ticks → radians (0 ticks = 0 rad; the robot's calibration adds its own zero).
#[must_use]
pub fn ticks_to_rad(ticks: i32) -> f64 {
    f64::from(ticks) * TAU / TICKS_PER_REV
}

/// Radians → nearest position tick.
#[must_use]
pub fn rad_to_ticks(angle_rad: f64) -> Option<i32> {
    round_to_i32(angle_rad * TICKS_PER_REV / TAU)
}

/// Velocity steps (0.229 rpm) → rad/s.
#[must_use]
pub fn velocity_raw_to_rad_per_s(raw: i32) -> f64 {
    f64::from(raw) * RPM_PER_STEP * TAU / 60.0
}

/// rad/s → nearest velocity step.
#[must_use]
pub fn rad_per_s_to_velocity_raw(velocity_rad_per_s: f64) -> Option<i32> {
    round_to_i32(velocity_rad_per_s * 60.0 / (TAU * RPM_PER_STEP))
}

/// Velocity steps → rpm.
#[must_use]
pub fn velocity_raw_to_rpm(raw: i32) -> f64 {
    f64::from(raw) * RPM_PER_STEP
}

/// Current steps (3.36 mA) → mA.
#[must_use]
pub fn current_raw_to_ma(raw: i16) -> f64 {
    f64::from(raw) * MA_PER_STEP
}

/// mA → nearest current step.
#[must_use]
pub fn ma_to_current_raw(current_ma: f64) -> Option<i16> {
    round_to_i32(current_ma / MA_PER_STEP).and_then(|r| i16::try_from(r).ok())
}

/// Voltage steps (0.1 V) → V.
#[must_use]
pub fn voltage_raw_to_v(raw: u16) -> f64 {
    f64::from(raw) * VOLTS_PER_STEP
}

/// V → nearest voltage step.
#[must_use]
pub fn v_to_voltage_raw(voltage_v: f64) -> Option<u16> {
    round_to_i32(voltage_v / VOLTS_PER_STEP).and_then(|r| u16::try_from(r).ok())
}

/// Temperature (1 °C steps) → °C.
#[must_use]
pub fn temperature_raw_to_c(raw: u8) -> f64 {
    f64::from(raw)
}

/// Servo PWM steps (0.113 %) → percent.
#[must_use]
pub fn pwm_raw_to_percent(raw: i16) -> f64 {
    f64::from(raw) * PWM_PERCENT_PER_STEP
}

/// Actuator length (0.01 mm) → mm.
#[must_use]
pub fn length_raw_to_mm(raw: i16) -> f64 {
    f64::from(raw) * MM_PER_LENGTH_STEP
}

/// mm → nearest actuator length step.
#[must_use]
pub fn mm_to_length_raw(length_mm: f64) -> Option<i16> {
    round_to_i32(length_mm / MM_PER_LENGTH_STEP).and_then(|r| i16::try_from(r).ok())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn reference_steps() {
        assert!(close(ticks_to_rad(4096), TAU));
        assert!(close(ticks_to_rad(1024), TAU / 4.0));
        assert!(close(ticks_to_rad(1).to_degrees(), 0.087890625));
        assert!(close(velocity_raw_to_rpm(435), 99.615));
        assert!(close(current_raw_to_ma(1941), 6521.76));
        assert!(close(current_raw_to_ma(-1), -3.36));
        assert!(close(voltage_raw_to_v(120), 12.0));
        assert!(close(temperature_raw_to_c(80), 80.0));
        assert!(close(length_raw_to_mm(9500), 95.0));
    }

    #[test]
    fn round_trips_for_every_tick_of_a_revolution() {
        for ticks in -4096..=8192 {
            assert_eq!(rad_to_ticks(ticks_to_rad(ticks)), Some(ticks));
        }
        for raw in -1023..=1023 {
            assert_eq!(
                rad_per_s_to_velocity_raw(velocity_raw_to_rad_per_s(raw)),
                Some(raw)
            );
        }
        for raw in i16::MIN..=i16::MAX {
            assert_eq!(ma_to_current_raw(current_raw_to_ma(raw)), Some(raw));
            assert_eq!(mm_to_length_raw(length_raw_to_mm(raw)), Some(raw));
        }
    }

    #[test]
    fn rejects_what_does_not_fit() {
        assert_eq!(rad_to_ticks(f64::NAN), None);
        assert_eq!(rad_to_ticks(f64::INFINITY), None);
        assert_eq!(rad_to_ticks(1e12), None);
        assert_eq!(v_to_voltage_raw(-1.0), None);
        assert_eq!(mm_to_length_raw(400.0), None);
        assert_eq!(rad_to_ticks(0.5 * TAU / 4096.0 + 1e-12), Some(1));
        assert_eq!(rad_to_ticks(-0.6 * TAU / 4096.0), Some(-1));
    }
}
