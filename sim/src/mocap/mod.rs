//! An emulated OptiTrack Motive server: the robot's rigid body streamed as NatNet frames, from
//! the physics world's ground truth, in lockstep with simulated time.
//!
//! [`MotiveEmulator`] is sans-IO: at each step it is handed simulated time, the body's pose in
//! Motive's frame and the injected faults' [`MocapConditions`], captures the frames due at its
//! frame rate, delays each by the server's latency (plus a fault's, plus seeded jitter), drops
//! what a fault or the drop probability drops, and hands out the datagrams whose time has come.
//! [`server::MotiveServer`] puts them on loopback UDP — multicast with the loopback interface
//! set, or unicast to the clients that connected — and answers the command channel (connect,
//! model definitions, keep-alive) as Motive does.

pub mod server;

use std::collections::VecDeque;
use std::time::Duration;

use dyret_firmware_protocol::natnet::{
    encode_frame, encode_model_defs, encode_server_info, FrameContent, RigidBody,
    RigidBodyDescription, ServerInfo, Version, MULTICAST_GROUP, RIGID_BODY_TRACKED,
};
use rand::{RngExt as _, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::clock::SimTime;
use crate::robot::MocapConditions;

/// The markers of the emulated rigid body, m, in its frame (four markers on the trunk's top).
pub const MARKERS: [[f32; 3]; 4] = [
    [0.08, 0.03, 0.10],
    [-0.08, 0.03, 0.10],
    [0.05, -0.09, 0.10],
    [-0.02, 0.12, 0.11],
];

/// What the emulated server streams, and how.
#[derive(Debug, Clone, PartialEq)]
pub struct MotiveConfig {
    /// Frames per second (Motive's camera rate; 100 Hz matches the control loop's ticks).
    pub rate_hz: f64,
    /// The NatNet version of its messages.
    pub version: Version,
    /// The rigid body's name.
    pub body_name: String,
    /// Its streaming id.
    pub body_id: i32,
    /// Capture to transmission, always (Motive's own processing).
    pub latency: Duration,
    /// Up to this much more, uniformly, per frame (seeded).
    pub jitter: Duration,
    /// Probability that a frame is lost on the way (seeded).
    pub drop_probability: f64,
    /// Seed of the jitter and the drops.
    pub seed: u64,
    /// The server clock's ticks per second (the frames' timestamps).
    pub clock_hz: u64,
    /// Multicast (the server info says so) or unicast.
    pub multicast: bool,
    /// The data port the server info announces.
    pub data_port: u16,
}

impl Default for MotiveConfig {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            version: Version::new(4, 1),
            body_name: "DyRET".into(),
            body_id: 1,
            latency: Duration::ZERO,
            jitter: Duration::ZERO,
            drop_probability: 0.0,
            seed: 0,
            clock_hz: 10_000_000,
            multicast: true,
            data_port: 1511,
        }
    }
}

/// The rigid body as Motive sees it: position (m) and orientation (qx, qy, qz, qw) in
/// Motive's frame.
pub type MotivePose = ([f32; 3], [f32; 4]);

/// A frame captured and not yet sent.
#[derive(Debug, Clone, Copy)]
struct Pending {
    send_at: SimTime,
    captured: SimTime,
    frame_number: i32,
    body: RigidBody,
}

/// The emulated server's frame stream (see the [module docs](self)).
#[derive(Debug)]
pub struct MotiveEmulator {
    config: MotiveConfig,
    next_capture: SimTime,
    frame_number: i32,
    pending: VecDeque<Pending>,
    rng: ChaCha8Rng,
    buf: Vec<u8>,
    sent: u64,
    dropped: u64,
}

impl MotiveEmulator {
    /// An emulator streaming by `config`, its first frame at the first step.
    pub fn new(config: MotiveConfig) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(config.seed),
            config,
            next_capture: SimTime::ZERO,
            frame_number: 0,
            pending: VecDeque::new(),
            buf: vec![0u8; 2048],
            sent: 0,
            dropped: 0,
        }
    }

    /// Its configuration.
    pub fn config(&self) -> &MotiveConfig {
        &self.config
    }

    /// Frames sent and dropped so far.
    pub fn counts(&self) -> (u64, u64) {
        (self.sent, self.dropped)
    }

    fn ticks(&self, t: SimTime) -> u64 {
        // ns → server clock ticks, exactly for a clock that divides 1 GHz.
        let ns = u128::from(t.0) * u128::from(self.config.clock_hz) / 1_000_000_000;
        u64::try_from(ns).unwrap_or(u64::MAX)
    }

    /// At simulated time `now`: captures the frames due (the body at `body`, `None`: not in
    /// view), and calls `send` with each datagram whose time has come and its frame number, in
    /// order of sending. Returns the number of the last frame sent, if any.
    pub fn step(
        &mut self,
        now: SimTime,
        body: Option<MotivePose>,
        conditions: MocapConditions,
        send: &mut dyn FnMut(&[u8], i32),
    ) -> Option<i32> {
        // 1 Hz to 10 kHz: a rate of 0, infinity or NaN must not stop the step.
        let rate = if self.config.rate_hz.is_finite() {
            self.config.rate_hz.clamp(1.0, 10_000.0)
        } else {
            100.0
        };
        let period = Duration::from_secs_f64(1.0 / rate);
        while self.next_capture <= now {
            self.next_capture = self.next_capture.after(period);
            if self.next_capture.after(period) < now {
                // Far behind (the first step, a jump of simulated time): one frame for the gap.
                self.next_capture = now.after(period);
            }
            self.frame_number = self.frame_number.wrapping_add(1);
            let tracked = body.is_some() && !conditions.occluded;
            let (position, orientation) = match body {
                Some(p) if tracked => p,
                _ => ([0.0; 3], [0.0, 0.0, 0.0, 1.0]),
            };
            let jitter = if self.config.jitter.is_zero() {
                Duration::ZERO
            } else {
                self.config.jitter.mul_f64(self.rng.random::<f64>())
            };
            let lost = conditions.silent
                || (self.config.drop_probability > 0.0
                    && self.rng.random::<f64>() < self.config.drop_probability);
            if lost {
                self.dropped += 1;
                continue;
            }
            let p = Pending {
                send_at: now.after(self.config.latency + conditions.extra_latency + jitter),
                captured: now,
                frame_number: self.frame_number,
                body: RigidBody {
                    id: self.config.body_id,
                    position,
                    orientation,
                    mean_error: if tracked { 0.0003 } else { 0.0 },
                    params: if tracked { RIGID_BODY_TRACKED } else { 0 },
                },
            };
            // In order of sending (jitter may overtake).
            let at = self.pending.partition_point(|q| q.send_at <= p.send_at);
            self.pending.insert(at, p);
        }
        let mut last = None;
        while self.pending.front().is_some_and(|p| p.send_at <= now) {
            let Some(p) = self.pending.pop_front() else {
                break;
            };
            let bodies = [p.body];
            let content = FrameContent {
                frame_number: p.frame_number,
                rigid_bodies: &bodies,
                timestamp_s: p.captured.as_secs_f64(),
                mid_exposure_ticks: self.ticks(p.captured),
                data_received_ticks: self.ticks(p.captured),
                transmit_ticks: self.ticks(p.send_at),
                params: 0,
            };
            match encode_frame(&content, self.config.version, &mut self.buf) {
                Ok(n) => {
                    send(&self.buf[..n], p.frame_number);
                    self.sent += 1;
                    last = Some(p.frame_number);
                }
                Err(e) => debug_assert!(false, "frame encoding: {e}"),
            }
        }
        last
    }

    /// The server description it answers a connect with.
    pub fn server_info(&self) -> Vec<u8> {
        let mut out = vec![0u8; 512];
        let info = ServerInfo {
            app_name: b"Motive (dyret emulator)",
            app_version: [3, 1, 0, 0],
            natnet_version: self.config.version,
            clock_frequency_hz: self.config.clock_hz,
            data_port: self.config.data_port,
            multicast: self.config.multicast,
            multicast_group: MULTICAST_GROUP,
        };
        let n = encode_server_info(&info, &mut out).unwrap_or(0);
        out.truncate(n);
        out
    }

    /// The model definitions it answers a request with: the one rigid body.
    pub fn model_defs(&self) -> Vec<u8> {
        let mut out = vec![0u8; 4096];
        let body = RigidBodyDescription {
            name: self.config.body_name.as_bytes(),
            id: self.config.body_id,
            parent_id: -1,
            offset: [0.0; 3],
            markers: MARKERS.len(),
        };
        let n = encode_model_defs(&[body], &MARKERS, self.config.version, &mut out).unwrap_or(0);
        out.truncate(n);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dyret_firmware_protocol::natnet::{FrameOfData, Packet};

    fn frames(e: &mut MotiveEmulator, t_ms: u64, cond: MocapConditions) -> Vec<(i32, bool, f64)> {
        let mut out = Vec::new();
        let v = e.config().version;
        e.step(
            SimTime(t_ms * 1_000_000),
            Some(([1.0, 0.4, 2.0], [0.0, 0.0, 0.0, 1.0])),
            cond,
            &mut |bytes, n| {
                let p = Packet::parse(bytes).unwrap();
                let f = FrameOfData::from_packet(&p, v).unwrap();
                let b = f.rigid_body(1).unwrap();
                out.push((
                    n,
                    b.tracking_valid(),
                    f.server_latency_s(10_000_000).unwrap(),
                ));
            },
        );
        out
    }

    #[test]
    fn one_frame_per_period_delayed_by_the_latency_and_untracked_when_occluded() {
        let mut e = MotiveEmulator::new(MotiveConfig::default());
        let ok = MocapConditions::default();
        assert_eq!(frames(&mut e, 0, ok), vec![(1, true, 0.0)]);
        assert_eq!(frames(&mut e, 10, ok), vec![(2, true, 0.0)]);
        let hidden = MocapConditions {
            occluded: true,
            ..ok
        };
        assert_eq!(frames(&mut e, 20, hidden), vec![(3, false, 0.0)]);
        let late = MocapConditions {
            extra_latency: Duration::from_millis(25),
            ..ok
        };
        // Captured at 30, 40, 50 ms, sent 25 ms later each.
        assert!(frames(&mut e, 30, late).is_empty());
        assert!(frames(&mut e, 40, late).is_empty());
        assert!(frames(&mut e, 50, late).is_empty());
        assert_eq!(
            frames(&mut e, 60, ok),
            vec![(4, true, 0.025), (7, true, 0.0)]
        );
        assert_eq!(
            frames(&mut e, 70, ok),
            vec![(5, true, 0.025), (8, true, 0.0)]
        );
        let silent = MocapConditions { silent: true, ..ok };
        assert_eq!(frames(&mut e, 80, silent), vec![(6, true, 0.025)]);
        assert_eq!(e.counts().1, 1);
    }

    #[test]
    fn jitter_and_drops_follow_the_seed() {
        let config = MotiveConfig {
            latency: Duration::from_millis(3),
            jitter: Duration::from_millis(4),
            drop_probability: 0.25,
            seed: 9,
            ..MotiveConfig::default()
        };
        let run = |config: &MotiveConfig| {
            let mut e = MotiveEmulator::new(config.clone());
            let mut seen = Vec::new();
            for t in 0..400 {
                seen.extend(frames(&mut e, t * 10, MocapConditions::default()));
            }
            (seen, e.counts())
        };
        let (seen, (sent, dropped)) = run(&config);
        assert_eq!(
            sent + dropped,
            400 - 1,
            "the last frames may still be in flight"
        );
        assert!((70..130).contains(&dropped), "{dropped} of 400 dropped");
        for (_, tracked, latency) in &seen {
            assert!(*tracked);
            assert!((0.003..=0.007 + 1e-9).contains(latency), "{latency}");
        }
        // The same seed, the same frames; another seed, others.
        assert_eq!(run(&config).0, seen);
        assert_ne!(run(&MotiveConfig { seed: 10, ..config }).0, seen);
    }
}
