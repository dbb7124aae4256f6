//! Motion capture: an OptiTrack Motive server streaming the trunk's rigid body over NatNet —
//! the position source that ends an evaluation at 1 m on the robot, as the paper measured it.
//!
//! - [`client`]: the NatNet client (the command channel, the frames on multicast or unicast),
//!   polled by its owner without blocking;
//! - [`axes`]: Motive's frame (y or z up) to the robot's world frame (z up), with the heading
//!   offset between the rigid body and the trunk;
//! - [`source`]: the client as the control loop's [`PositionSource`](crate::position::PositionSource):
//!   the latest pose, its age, how long the body has been untracked.
//!
//! The wire format is `dyret_firmware_protocol::natnet` (sans-IO); the sockets are here.

pub mod axes;
pub mod client;
pub mod source;

pub use client::{ClientState, MocapError, MocapSample, NatNetClient};
pub use source::MocapSource;

/// Its health, as the status reports it (defined with the position source it belongs to).
pub use crate::position::MocapHealth;
