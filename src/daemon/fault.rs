//! [`Fault`]: one safety fault, typed — its class and what exactly (which servo, which channel,
//! how hot) — from the safety rule that found it to the control loop's reaction, the event on
//! the socket, the evaluation's fault in the journal and the operator's terminal, without
//! going through text on the way.

use serde::{Deserialize, Serialize};

use crate::supervisor::EvalFault;

/// Classes of safety fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// A servo reported a hardware error (overload, overheating, voltage, encoder, shock).
    HardwareAlert,
    /// A servo reached the stop temperature.
    Overheated,
    /// Input voltage outside the configured range.
    Voltage,
    /// Bus transactions failed too often in a row (silent servo, corrupted bytes).
    Communication,
    /// No IMU sample for too long.
    ImuStale,
    /// Roll or pitch beyond the tilt limit.
    Fall,
    /// An actuator did not move.
    StuckActuator,
    /// The position source (motion capture) lost the body or lags.
    Position,
    /// Anything else.
    Other,
}

/// A safety fault and its particulars. Its [`Display`](std::fmt::Display) is the sentence the
/// operator reads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Fault {
    /// A servo's status carries the alert bit.
    HardwareAlert {
        /// Servo ID.
        servo: u8,
        /// Its joint.
        joint: String,
        /// Hardware Error Status bits (0 if unknown).
        bits: u8,
    },
    /// A servo reached the stop temperature.
    Overheated {
        /// Servo ID.
        servo: u8,
        /// Its joint.
        joint: String,
        /// Its temperature, °C.
        temperature_c: f64,
        /// The stop temperature, °C.
        limit_c: f64,
    },
    /// A servo's input voltage is outside the allowed range.
    Voltage {
        /// Servo ID.
        servo: u8,
        /// Its joint.
        joint: String,
        /// Its input voltage, V.
        volts: f64,
        /// The allowed range, V.
        min_v: f64,
        /// The allowed range, V.
        max_v: f64,
    },
    /// Bus transactions failed too often in a row, or a bus watchdog tripped.
    Communication {
        /// The servo concerned, if one.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        servo: Option<u8>,
        /// What failed.
        detail: String,
    },
    /// No IMU sample for too long.
    ImuStale {
        /// Time since the last sample, ms.
        age_ms: f64,
        /// The limit, ms.
        limit_ms: f64,
    },
    /// The trunk tilted past the limit.
    Fall {
        /// The tilt, degrees.
        tilt_deg: f64,
        /// The limit, degrees.
        limit_deg: f64,
    },
    /// A linear actuator did not move.
    StuckActuator {
        /// Actuator channel 0–7.
        channel: u8,
    },
    /// The position source lost the trunk (untracked, or no frame) for too long during an
    /// evaluation.
    PositionLost {
        /// How long, ms (infinite: never seen).
        lost_ms: f64,
        /// The limit, ms.
        limit_ms: f64,
    },
    /// The position source's latest frame came later after its capture than allowed, during
    /// an evaluation.
    PositionLate {
        /// Its latency (capture to transmission), ms.
        latency_ms: f64,
        /// The limit, ms.
        limit_ms: f64,
    },
    /// An evaluation's walk started with the trunk at the geofence's edge.
    OutsideGeofence {
        /// Where the trunk was, m.
        x_m: f64,
        /// Where the trunk was, m.
        y_m: f64,
        /// The fence's margin, m.
        margin_m: f64,
    },
    /// Anything else.
    Other {
        /// What.
        detail: String,
    },
}

impl Fault {
    /// Its class.
    pub fn kind(&self) -> FaultKind {
        match self {
            Fault::HardwareAlert { .. } => FaultKind::HardwareAlert,
            Fault::Overheated { .. } => FaultKind::Overheated,
            Fault::Voltage { .. } => FaultKind::Voltage,
            Fault::Communication { .. } => FaultKind::Communication,
            Fault::ImuStale { .. } => FaultKind::ImuStale,
            Fault::Fall { .. } => FaultKind::Fall,
            Fault::StuckActuator { .. } => FaultKind::StuckActuator,
            Fault::PositionLost { .. }
            | Fault::PositionLate { .. }
            | Fault::OutsideGeofence { .. } => FaultKind::Position,
            Fault::Other { .. } => FaultKind::Other,
        }
    }

    /// The supervisor's view of it: what ends the evaluation (and what its retry policy sees).
    pub fn to_eval_fault(&self) -> EvalFault {
        match self {
            Fault::Fall { .. } => EvalFault::Fell,
            Fault::Overheated {
                servo,
                temperature_c,
                ..
            } => EvalFault::Overheated {
                joint: *servo,
                temperature_c: *temperature_c,
            },
            Fault::Voltage { volts, .. } => EvalFault::Voltage { volts: *volts },
            Fault::Communication { .. } => EvalFault::CommFailure {
                detail: self.to_string(),
            },
            Fault::ImuStale { .. } => EvalFault::ImuStale,
            Fault::StuckActuator { channel } => EvalFault::StuckActuator { actuator: *channel },
            Fault::PositionLost { .. }
            | Fault::PositionLate { .. }
            | Fault::OutsideGeofence { .. } => EvalFault::PositionUnavailable {
                reason: self.to_string(),
            },
            Fault::HardwareAlert { .. } => EvalFault::Other {
                detail: format!("hardware alert: {self}"),
            },
            Fault::Other { .. } => EvalFault::Other {
                detail: self.to_string(),
            },
        }
    }
}

impl std::fmt::Display for Fault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Fault::HardwareAlert { servo, joint, bits } => write!(
                f,
                "servo {servo} ({joint}): hardware alert, Hardware Error Status 0x{bits:02X}"
            ),
            Fault::Overheated {
                servo,
                joint,
                temperature_c,
                limit_c,
            } => write!(
                f,
                "servo {servo} ({joint}) at {temperature_c} °C (stop at {limit_c} °C)"
            ),
            Fault::Voltage {
                servo,
                joint,
                volts,
                min_v,
                max_v,
            } => write!(
                f,
                "servo {servo} ({joint}) input {volts:.1} V outside {min_v}–{max_v} V"
            ),
            Fault::Communication { detail, .. } | Fault::Other { detail } => f.write_str(detail),
            Fault::ImuStale { age_ms, limit_ms } => write!(
                f,
                "no IMU sample for {age_ms:.0} ms (limit {:.3} s)",
                limit_ms / 1e3
            ),
            Fault::Fall {
                tilt_deg,
                limit_deg,
            } => write!(f, "trunk tilted {tilt_deg:.1}° (limit {limit_deg}°)"),
            Fault::PositionLost { lost_ms, limit_ms } if lost_ms.is_infinite() => write!(
                f,
                "no position from the position source (the body must be tracked within {limit_ms:.0} ms)"
            ),
            Fault::PositionLost { lost_ms, limit_ms } => write!(
                f,
                "position lost: the trunk untracked for {lost_ms:.0} ms (limit {limit_ms:.0} ms)"
            ),
            Fault::PositionLate {
                latency_ms,
                limit_ms,
            } => write!(
                f,
                "position late: the latest frame left Motive {latency_ms:.0} ms after its capture \
                 (limit {limit_ms:.0} ms)"
            ),
            Fault::OutsideGeofence {
                x_m,
                y_m,
                margin_m,
            } => write!(
                f,
                "the walk started with the trunk at ({x_m:.2}, {y_m:.2}) m, within {margin_m} m of \
                 the geofence's edge: place the robot inside the fence"
            ),
            Fault::StuckActuator { channel } => {
                let name =
                    dyret_firmware_protocol::control_table::actuator_board::Channel::from_index(
                        usize::from(*channel),
                    )
                    .map_or("?", |c| c.name());
                write!(f, "actuator {channel} ({name}) did not move (stuck)")
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_particulars_reach_the_evaluation_fault_without_text() {
        assert_eq!(
            Fault::StuckActuator { channel: 5 }.to_eval_fault(),
            EvalFault::StuckActuator { actuator: 5 }
        );
        let hot = Fault::Overheated {
            servo: 4,
            joint: "FR femur".into(),
            temperature_c: 71.0,
            limit_c: 70.0,
        };
        assert_eq!(hot.kind(), FaultKind::Overheated);
        assert_eq!(
            hot.to_eval_fault(),
            EvalFault::Overheated {
                joint: 4,
                temperature_c: 71.0
            }
        );
        assert_eq!(
            hot.to_string(),
            "servo 4 (FR femur) at 71 °C (stop at 70 °C)"
        );
    }

    #[test]
    fn a_fault_travels_as_tagged_json() {
        let f = Fault::Fall {
            tilt_deg: 61.5,
            limit_deg: 60.0,
        };
        let j = serde_json::to_value(&f).unwrap();
        assert_eq!(j["kind"], "fall");
        assert_eq!(j["tilt_deg"], 61.5);
        assert_eq!(serde_json::from_value::<Fault>(j).unwrap(), f);
    }
}
