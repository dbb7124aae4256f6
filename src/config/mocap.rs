//! The `[mocap]` section: an OptiTrack (Motive) motion capture system streaming the trunk's
//! rigid body over NatNet, the position source of experiments run with
//! `position_source = "motion_capture"`.

use std::net::{IpAddr, Ipv4Addr};

use serde::{Deserialize, Serialize};

use super::Problems;

/// Motive's default multicast group for frame data.
pub const NATNET_MULTICAST_GROUP: Ipv4Addr = Ipv4Addr::new(239, 255, 42, 99);

/// How Motive sends frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MocapTransport {
    /// To a multicast group (Motive's default): any number of listeners.
    Multicast,
    /// To the clients that connected to its command port.
    Unicast,
}

/// Which of Motive's rigid bodies is the robot's trunk.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RigidBodySelector {
    /// By its name in Motive (looked up in the model definitions at connection).
    Name(String),
    /// By its streaming id.
    Id(i32),
}

/// Motive's up axis (its streaming setting "Up Axis").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UpAxis {
    /// y up (Motive's default): the floor is the x–z plane.
    Y,
    /// z up.
    Z,
}

/// The motion capture system (see `docs/mocap.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MocapConfig {
    /// Off: no motion capture; no socket is opened.
    pub enabled: bool,
    /// The computer running Motive (its command port answers there).
    pub server_address: IpAddr,
    /// This computer's address on the network toward Motive: multicast is joined on this
    /// interface, unicast frames arrive on it.
    pub local_address: IpAddr,
    /// Motive's command port (1510 by default).
    pub command_port: u16,
    /// The port frames are sent to (1511 by default).
    pub data_port: u16,
    /// Multicast or unicast.
    pub transport: MocapTransport,
    /// The multicast group (239.255.42.99 by default).
    pub multicast_group: Ipv4Addr,
    /// The trunk's rigid body.
    pub rigid_body: RigidBodySelector,
    /// Motive's up axis.
    pub up_axis: UpAxis,
    /// The robot's forward direction (trunk +y) from the rigid body's forward axis (its +y
    /// after the up axis is made z), measured counter-clockwise about up, degrees.
    pub heading_offset_deg: f64,
    /// A frame whose latency (Motive's, from the cameras' mid-exposure to its transmission)
    /// exceeds this is a position fault during an evaluation, ms.
    pub max_latency_ms: f64,
    /// The rigid body untracked (or no frame) for longer than this is a position fault during
    /// an evaluation, ms.
    pub max_dropout_ms: f64,
    /// The area a walk must stay in, `[x_min, y_min, x_max, y_max]` in metres, in the capture
    /// frame with z up.
    pub geofence_m: [f64; 4],
    /// A walk is stopped (and held) when the trunk comes this close to the geofence's edge, m.
    pub geofence_margin_m: f64,
}

impl Default for MocapConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            server_address: IpAddr::V4(Ipv4Addr::LOCALHOST),
            local_address: IpAddr::V4(Ipv4Addr::LOCALHOST),
            command_port: 1510,
            data_port: 1511,
            transport: MocapTransport::Multicast,
            multicast_group: NATNET_MULTICAST_GROUP,
            rigid_body: RigidBodySelector::Name("DyRET".into()),
            up_axis: UpAxis::Y,
            heading_offset_deg: 0.0,
            max_latency_ms: 50.0,
            max_dropout_ms: 200.0,
            geofence_m: [-2.0, -2.0, 2.0, 2.0],
            geofence_margin_m: 0.3,
        }
    }
}

impl MocapConfig {
    /// Whether `(x, y)` (m, capture frame, z up) is inside the geofence shrunk by its margin.
    #[must_use]
    pub fn inside_geofence(&self, x: f64, y: f64) -> bool {
        let [x0, y0, x1, y1] = self.geofence_m;
        let m = self.geofence_margin_m;
        x >= x0 + m && x <= x1 - m && y >= y0 + m && y <= y1 - m
    }

    pub(super) fn validate(&self, p: &mut Problems) {
        if self.command_port == 0 || self.data_port == 0 {
            p.add(
                "mocap.command_port",
                format!(
                    "expected two non-zero ports, found command {} and data {}",
                    self.command_port, self.data_port
                ),
            );
        }
        if self.transport == MocapTransport::Multicast && !self.multicast_group.is_multicast() {
            p.add(
                "mocap.multicast_group",
                format!(
                    "expected a multicast address (224.0.0.0–239.255.255.255), found {}",
                    self.multicast_group
                ),
            );
        }
        if self.transport == MocapTransport::Multicast && !self.local_address.is_ipv4() {
            p.add(
                "mocap.local_address",
                format!(
                    "multicast is joined on an IPv4 interface address, found {}",
                    self.local_address
                ),
            );
        }
        if let RigidBodySelector::Name(name) = &self.rigid_body {
            if name.is_empty() || name.len() > 255 {
                p.add(
                    "mocap.rigid_body",
                    "expected a rigid body name of 1–255 bytes (or { id = N })",
                );
            }
        }
        if !(self.heading_offset_deg.is_finite() && self.heading_offset_deg.abs() <= 180.0) {
            p.add(
                "mocap.heading_offset_deg",
                format!(
                    "expected −180–180 degrees, found {}",
                    self.heading_offset_deg
                ),
            );
        }
        for (field, v) in [
            ("mocap.max_latency_ms", self.max_latency_ms),
            ("mocap.max_dropout_ms", self.max_dropout_ms),
        ] {
            if !(v > 0.0 && v <= 10_000.0) {
                p.add(
                    field,
                    format!("expected more than 0 and at most 10000 ms, found {v}"),
                );
            }
        }
        let [x0, y0, x1, y1] = self.geofence_m;
        let m = self.geofence_margin_m;
        if !self.geofence_m.iter().all(|v| v.is_finite()) || x0 >= x1 || y0 >= y1 {
            p.add(
                "mocap.geofence_m",
                format!(
                    "expected [x_min, y_min, x_max, y_max] with min below max, found {:?}",
                    self.geofence_m
                ),
            );
        } else if !(m.is_finite() && m >= 0.0 && 2.0 * m < (x1 - x0).min(y1 - y0)) {
            p.add(
                "mocap.geofence_margin_m",
                format!(
                    "expected at least 0 m and less than half the geofence's narrower side ({:.2} m), found {m}",
                    0.5 * (x1 - x0).min(y1 - y0)
                ),
            );
        }
    }
}
