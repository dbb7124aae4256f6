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

use serde::{Deserialize, Serialize};

use crate::supervisor::sample::BodyPose;

/// How the motion capture is doing, for the status and `dyret mocap watch`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MocapHealth {
    /// Connected (the server answered) and the rigid body known.
    pub connected: bool,
    /// The server's application and NatNet version, once it answered.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub server: Option<String>,
    /// The rigid body's streaming id, once known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rigid_body_id: Option<i32>,
    /// Frames received.
    pub frames: u64,
    /// Frames missing between those received (gaps in the frame numbers).
    pub dropped_frames: u64,
    /// Frames received over the last second, Hz.
    pub frame_rate_hz: f64,
    /// The latest frame's latency (Motive's, mid-exposure to transmission), ms.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latency_ms: Option<f64>,
    /// Whether the rigid body is tracked in the latest frame.
    pub tracked: bool,
    /// How long it has been untracked (or no frame came), ms; 0 while tracked.
    pub untracked_ms: f64,
    /// Messages that could not be read (malformed, truncated, another version).
    pub bad_messages: u64,
    /// The last of those problems.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub last_error: Option<String>,
    /// The latest tracked pose (world frame, z up).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pose: Option<BodyPose>,
}
