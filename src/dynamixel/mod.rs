//! The Dynamixel Protocol 2.0 bus client: every instruction, over any [`Transport`].
//!
//! [`DynamixelBus`] owns a transport (a serial port on the robot, the simulator's mock bus in tests)
//! and turns requests into instruction packets (via `dyret-firmware-protocol`) and status packets into
//! typed results:
//!
//! - **ping / scan**: [`DynamixelBus::ping`], [`DynamixelBus::broadcast_ping`];
//! - **registers**: [`DynamixelBus::read`] / [`DynamixelBus::write`] (raw bytes),
//!   [`DynamixelBus::read_field`] / [`DynamixelBus::write_field`] (typed by a control-table
//!   [`Field`](dyret_firmware_protocol::control_table::Field)), Reg Write / Action;
//! - **many devices at once**: Sync Read/Write, Bulk Read/Write, Fast Sync Read
//!   ([`DynamixelBus::sync_read_auto`] probes it once per device and falls back to Sync Read);
//! - **maintenance**: Reboot, Clear, Factory Reset (only with a [`FactoryResetConfirmation`]).
//!
//! Timing: every reply deadline is computed, never padded: (request bytes + the reply's maximum bytes,
//! worst-case stuffing included) × 10 / baud + each replying device's Return Delay Time + a USB margin
//! ([`BusConfig::usb_margin`]). The bus remembers each device's Status Return Level and Return Delay
//! Time (learned by [`DynamixelBus::learn_timing`], set with the `set_*` methods, or assumed) and
//! does not wait for replies a device will not send.
//!
//! Broadcast writes reach every device, the actuator board included, and its control table is not
//! the servos' (MX address 68, Status Return Level, is the board's Channel Enable\[4\]; MX 64, Torque
//! Enable, is its Channel Enable\[0\]). Address the servos with a Sync Write instead.
//!
//! Robustness: the input is cleared before every transaction; packets that are not the awaited reply
//! (wrong ID, stale) are discarded and counted; a Sync Read in which one device stays silent returns
//! the others' data and a per-ID [`BusError`]. Nothing here panics on bytes from the wire.
//!
//! ```no_run
//! use dyret::dynamixel::{BusConfig, DynamixelBus};
//! use dyret::transport::serial::SerialTransport;
//! use dyret_firmware_protocol::control_table::mx;
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let port = SerialTransport::open("/dev/dyret-servos", 1_000_000)?;
//! let mut bus = DynamixelBus::new(port, BusConfig::default());
//! let info = bus.ping(3)?;
//! let ticks = bus.read_field(3, &mx::PRESENT_POSITION)?;
//! let state = bus.sync_read(mx::STATE_BLOCK_ADDRESS, mx::STATE_BLOCK_LEN, &[0, 1, 2])?;
//! for (id, data) in state.iter() {
//!     match data { Ok(block) => println!("{id}: {} bytes", block.len()), Err(e) => println!("{e}") }
//! }
//! # let _ = (info, ticks); Ok(()) }
//! ```
//!
//! [`Transport`]: crate::transport::Transport

mod bus;
mod error;
mod reply;

#[cfg(test)]
mod fake;
#[cfg(test)]
mod tests;

pub use bus::{BusConfig, BusStats, DynamixelBus, FactoryResetConfirmation, RetryPolicy};
pub use error::{BusError, CorruptReason};
pub use reply::{Reply, SyncReadResult};

pub use dyret_firmware_protocol::dynamixel::{
    BulkReadEntry, BulkWriteEntry, FactoryResetOption, BROADCAST_ID, MAX_DEVICE_ID,
};

use dyret_firmware_protocol::control_table::{actuator_board, mx};

/// What a device is, from the model number it reports to Ping.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DeviceModel {
    /// MX-64(2.0), model 311 (the coxa joints).
    Mx64,
    /// MX-106(2.0), model 321 (femur and tibia joints).
    Mx106,
    /// DyRET's linear-actuator board, model 0x5944.
    ActuatorBoard,
    /// Any other model number.
    Unknown(u16),
}

impl DeviceModel {
    /// The model for a model number.
    #[must_use]
    pub const fn from_model_number(model_number: u16) -> Self {
        match model_number {
            mx::MX64_MODEL_NUMBER => Self::Mx64,
            mx::MX106_MODEL_NUMBER => Self::Mx106,
            actuator_board::MODEL_NUMBER => Self::ActuatorBoard,
            other => Self::Unknown(other),
        }
    }

    /// The model number.
    #[must_use]
    pub const fn model_number(self) -> u16 {
        match self {
            Self::Mx64 => mx::MX64_MODEL_NUMBER,
            Self::Mx106 => mx::MX106_MODEL_NUMBER,
            Self::ActuatorBoard => actuator_board::MODEL_NUMBER,
            Self::Unknown(n) => n,
        }
    }

    /// A display name: `MX-64`, `MX-106`, `actuator board` or `unknown`.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Mx64 => "MX-64",
            Self::Mx106 => "MX-106",
            Self::ActuatorBoard => "actuator board",
            Self::Unknown(_) => "unknown",
        }
    }

    /// Whether this is one of the MX(2.0) servos.
    #[must_use]
    pub const fn is_mx(self) -> bool {
        matches!(self, Self::Mx64 | Self::Mx106)
    }

    /// Address of the Hardware Error Status byte, if the model is known.
    #[must_use]
    pub const fn hardware_error_address(self) -> Option<u16> {
        match self {
            Self::Mx64 | Self::Mx106 => Some(mx::HARDWARE_ERROR_STATUS.address),
            Self::ActuatorBoard => Some(actuator_board::HARDWARE_ERROR_STATUS),
            Self::Unknown(_) => None,
        }
    }

    /// Address of the Status Return Level byte, if the model is known.
    #[must_use]
    pub const fn status_return_level_address(self) -> Option<u16> {
        match self {
            Self::Mx64 | Self::Mx106 => Some(mx::STATUS_RETURN_LEVEL.address),
            Self::ActuatorBoard => Some(actuator_board::STATUS_RETURN_LEVEL),
            Self::Unknown(_) => None,
        }
    }

    /// Address of the Return Delay Time byte (2 µs units), if the model is known.
    #[must_use]
    pub const fn return_delay_address(self) -> Option<u16> {
        match self {
            // Both tables put Return Delay Time at 9 and ID at 7.
            Self::Mx64 | Self::Mx106 | Self::ActuatorBoard => Some(mx::RETURN_DELAY_TIME.address),
            Self::Unknown(_) => None,
        }
    }

    /// Address of the ID byte, if the model is known.
    #[must_use]
    pub const fn id_address(self) -> Option<u16> {
        match self {
            Self::Mx64 | Self::Mx106 | Self::ActuatorBoard => Some(mx::ID.address),
            Self::Unknown(_) => None,
        }
    }

    /// Whether the model may support Fast Sync Read (the board does not; MX must be probed).
    #[must_use]
    pub const fn may_support_fast_read(self) -> bool {
        !matches!(self, Self::ActuatorBoard)
    }
}

/// A device's answer to Ping.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PingInfo {
    /// Model number (311 MX-64, 321 MX-106, 0x5944 actuator board).
    pub model_number: u16,
    /// Firmware version.
    pub firmware_version: u8,
    /// The alert bit of the reply: the device has a hardware fault (read its Hardware Error Status).
    pub alert: bool,
}

impl PingInfo {
    /// The model the number names.
    #[must_use]
    pub const fn model(&self) -> DeviceModel {
        DeviceModel::from_model_number(self.model_number)
    }
}
