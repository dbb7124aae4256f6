//! Why an evaluation attempt is invalid.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A fault that makes an evaluation attempt invalid. The retry policy retries the individual up
/// to N times, then asks the operator. Serialisable: faults are journaled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Error)]
#[serde(tag = "fault", rename_all = "snake_case")]
pub enum EvalFault {
    /// A servo ran too hot (the evaluation is invalid above 70 °C).
    #[error("joint {joint} overheated ({temperature_c} °C)")]
    Overheated {
        /// Servo id 0–11.
        joint: u8,
        /// Its temperature.
        temperature_c: f64,
    },
    /// The robot fell (a fault only with `FallPolicy::Fault`; otherwise scored).
    #[error("the robot fell")]
    Fell,
    /// The bus or a device stopped answering.
    #[error("communication failure: {detail}")]
    CommFailure {
        /// What failed.
        detail: String,
    },
    /// The IMU stopped delivering fresh samples.
    #[error("IMU data is stale")]
    ImuStale,
    /// A linear actuator did not move under full drive.
    #[error("linear actuator {actuator} is stuck")]
    StuckActuator {
        /// Actuator 0–7.
        actuator: u8,
    },
    /// Input voltage outside the safe range.
    #[error("input voltage {volts} V out of range")]
    Voltage {
        /// Measured voltage.
        volts: f64,
    },
    /// The emergency stop was pressed.
    #[error("emergency stop")]
    EStop,
    /// The samples cannot be scored (too few, NaN, time going backwards…).
    #[error("invalid fitness: {reason}")]
    InvalidFitness {
        /// The fitness error.
        reason: String,
    },
    /// The position source gave no distance.
    #[error("no position: {reason}")]
    PositionUnavailable {
        /// Why.
        reason: String,
    },
    /// The process stopped (kill, power loss) while the robot was walking; found on resume.
    #[error("the evaluation was interrupted (the process stopped while it ran)")]
    Interrupted,
    /// Anything else the evaluator reports.
    #[error("{detail}")]
    Other {
        /// What happened.
        detail: String,
    },
}
