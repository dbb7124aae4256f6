//! The servo instructions the robot sends, over a raw [`DynamixelBus`]: the per-servo
//! configuration, torque, Profile Velocity, the Bus Watchdog, holding the present pose.
//!
//! Crate-internal: start-up uses them while it brings the devices up, then hands the bus to the
//! [`Robot`](super::Robot), the only writer of the bus afterwards.

use std::time::Duration;

use dyret_firmware_protocol::control_table::mx;
use dyret_firmware_protocol::dynamixel::BROADCAST_ID;

use crate::config::ServoSettings;
use crate::dynamixel::{BusError, DynamixelBus};
use crate::robot::{Calibration, Joint, JOINT_COUNT};
use crate::transport::Transport;

/// rpm per raw Profile Velocity unit of the MX series.
const RPM_PER_PROFILE_UNIT: f64 = 0.229;

/// Profile Velocity raw value for `rpm` (0 = unlimited).
pub fn profile_velocity_raw(rpm: f64) -> i64 {
    if rpm.is_finite() && rpm > 0.0 {
        ((rpm / RPM_PER_PROFILE_UNIT).round() as i64).max(1)
    } else {
        0
    }
}

/// The per-servo settings start-up and every re-configuration apply: Return Delay Time (EEPROM:
/// kept over a reboot, so only where asked), Status Return Level and, with `gains`, the position
/// PID gains of the joint's kind (RAM: lost on a reboot).
///
/// # Errors
/// The step that failed (its control-table name) and the bus error.
pub(crate) fn configure_servo<S: Transport>(
    bus: &mut DynamixelBus<S>,
    id: u8,
    joint: Joint,
    return_delay: Option<Duration>,
    status_return_level: u8,
    gains: Option<&ServoSettings>,
) -> Result<(), (&'static str, BusError)> {
    if let Some(d) = return_delay {
        bus.set_return_delay(id, d)
            .map_err(|e| ("setting Return Delay Time", e))?;
    }
    bus.set_status_return_level(id, status_return_level)
        .map_err(|e| ("setting Status Return Level", e))?;
    if let Some(s) = gains {
        let kind = joint.kind;
        for (field, value) in [
            (&mx::POSITION_P_GAIN, s.position_p_gain.get(kind)),
            (&mx::POSITION_I_GAIN, s.position_i_gain.get(kind)),
            (&mx::POSITION_D_GAIN, s.position_d_gain.get(kind)),
        ] {
            bus.write_field(id, field, i64::from(value))
                .map_err(|e| (field.name, e))?;
        }
    }
    Ok(())
}

/// Broadcast Torque Enable 0 (the e-stop; it also clears the board's Channel Enable[0]).
///
/// # Errors
/// The bus.
pub(crate) fn broadcast_torque_off<S: Transport>(
    bus: &mut DynamixelBus<S>,
) -> Result<(), BusError> {
    bus.write_field(BROADCAST_ID, &mx::TORQUE_ENABLE, 0)?;
    // Done means on the wire: an e-stop is confirmed only once every servo has the bytes.
    bus.wait_sent()
}

/// Writes every servo's present position (clamped to its calibrated limits) as its goal, so
/// that torque on holds the joints where they are, not at a goal left by an earlier run.
///
/// # Errors
/// The bus, or a servo missing from the reply.
pub(crate) fn hold_present<S: Transport>(
    bus: &mut DynamixelBus<S>,
    calibration: &Calibration,
) -> Result<(), String> {
    let ids = calibration.servo_ids();
    let reply = bus
        .sync_read(
            mx::PRESENT_POSITION.address,
            u16::from(mx::PRESENT_POSITION.size),
            &ids,
        )
        .map_err(|e| e.to_string())?;
    let mut goals = [(0u8, 0i64); JOINT_COUNT];
    for (i, &id) in ids.iter().enumerate() {
        let joint = Joint::ALL[i];
        let raw = match reply.field(id, &mx::PRESENT_POSITION) {
            Some(Ok(v)) => v,
            Some(Err(e)) => return Err(format!("servo {id} ({joint}): {e}")),
            None => return Err(format!("servo {id} ({joint}): no reply")),
        };
        let ticks = crate::robot::Ticks(i32::try_from(raw).unwrap_or(i32::MAX));
        let goal = calibration
            .rad_to_ticks(joint, calibration.ticks_to_rad(joint, ticks))
            .map_err(|e| e.to_string())?;
        goals[i] = (id, i64::from(goal.ticks.0));
    }
    bus.sync_write_field(&mx::GOAL_POSITION, &goals)
        .map_err(|e| e.to_string())
}

/// Torque on or off on the servos `ids` by ONE Sync Write of Torque Enable (never a broadcast
/// Write: address 64 is also the actuator board's Channel Enable).
///
/// # Errors
/// The bus.
pub(crate) fn torque<S: Transport>(
    bus: &mut DynamixelBus<S>,
    ids: &[u8; JOINT_COUNT],
    on: bool,
) -> Result<(), BusError> {
    let values = ids.map(|id| (id, i64::from(on)));
    bus.sync_write_field(&mx::TORQUE_ENABLE, &values)
}

/// Profile Velocity of every servo by one Sync Write, rpm (0 = unlimited).
///
/// # Errors
/// The bus.
pub(crate) fn set_profile_velocity<S: Transport>(
    bus: &mut DynamixelBus<S>,
    ids: &[u8; JOINT_COUNT],
    rpm: f64,
) -> Result<(), BusError> {
    let raw = profile_velocity_raw(rpm);
    let values = ids.map(|id| (id, raw));
    bus.sync_write_field(&mx::PROFILE_VELOCITY, &values)
}

/// Arms (or, with 0 ms, disarms) the servos' Bus Watchdog by one Sync Write.
///
/// # Errors
/// The bus.
pub(crate) fn arm_bus_watchdog<S: Transport>(
    bus: &mut DynamixelBus<S>,
    ids: &[u8; JOINT_COUNT],
    watchdog_ms: u32,
) -> Result<(), BusError> {
    let raw = i64::from((watchdog_ms / 20).min(127));
    let values = ids.map(|id| (id, raw));
    bus.sync_write_field(&mx::BUS_WATCHDOG, &values)
}

/// Bus Watchdog reads above this (255, i.e. −1) once it has tripped.
const WATCHDOG_MAX_RAW: i64 = 127;

/// The servos whose Bus Watchdog has tripped: the host was silent for longer than the watchdog,
/// so they stopped where they were (Goal Position := Present Position) and refuse goal writes
/// until the watchdog is cleared ([`rearm_bus_watchdog`]). One Sync Read of one byte; a servo
/// that does not answer is not listed (the comm-failure rule deals with it).
///
/// # Errors
/// The bus as a whole.
pub(crate) fn tripped_bus_watchdogs<S: Transport>(
    bus: &mut DynamixelBus<S>,
    ids: &[u8; JOINT_COUNT],
) -> Result<Vec<u8>, BusError> {
    let reply = bus.sync_read(
        mx::BUS_WATCHDOG.address,
        u16::from(mx::BUS_WATCHDOG.size),
        ids,
    )?;
    Ok(ids
        .iter()
        .copied()
        .filter(
            |&id| matches!(reply.field(id, &mx::BUS_WATCHDOG), Some(Ok(v)) if v > WATCHDOG_MAX_RAW),
        )
        .collect())
}

/// Clears a tripped Bus Watchdog (only writing 0 does) and arms it again, one Sync Write each.
///
/// # Errors
/// The bus.
pub(crate) fn rearm_bus_watchdog<S: Transport>(
    bus: &mut DynamixelBus<S>,
    ids: &[u8; JOINT_COUNT],
    watchdog_ms: u32,
) -> Result<(), BusError> {
    arm_bus_watchdog(bus, ids, 0)?;
    arm_bus_watchdog(bus, ids, watchdog_ms)
}
