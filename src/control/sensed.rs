//! What one tick sensed: per servo and from the IMU, judged later by the safety rules.

use crate::imu::ImuError;
use crate::robot::{Ticks, JOINT_COUNT};
use crate::supervisor::SampleRecord;

/// One servo's part of a [`Robot::sense`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ServoReading {
    /// A well-formed status with the state block arrived (possibly with the alert bit).
    pub answered: bool,
    /// The alert bit was set (a hardware fault).
    pub alert: bool,
    /// Hardware Error Status bits read after an alert (0 if unknown).
    pub hardware_error: u8,
    /// Present input voltage, V.
    pub voltage_v: f64,
    /// Present position, ticks.
    pub position_ticks: Ticks,
    /// Why no data arrived (timeout, corrupt reply), if so.
    pub failure: Option<String>,
}

/// What one [`Robot::sense`] found.
#[derive(Debug)]
pub struct Sensed {
    /// Positions, currents, temperatures and IMU readings (zero for a servo that failed).
    pub record: SampleRecord,
    /// Per servo, joint order.
    pub servos: [ServoReading; JOINT_COUNT],
    /// The whole Sync Read failed (transport, encoding).
    pub bus_error: Option<String>,
    /// The IMU stream failed or is stale.
    pub imu_error: Option<ImuError>,
    /// IMU samples that arrived.
    pub imu_samples: usize,
    /// Trunk tilt from the latest IMU orientation, rad.
    pub tilt_rad: f64,
}

impl Default for Sensed {
    fn default() -> Self {
        Self {
            record: SampleRecord::zeroed(0.0),
            servos: Default::default(),
            bus_error: None,
            imu_error: None,
            imu_samples: 0,
            tilt_rad: 0.0,
        }
    }
}
