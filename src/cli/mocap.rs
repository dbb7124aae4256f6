//! `dyret mocap watch`: the live view of the motion capture stream, with the daemon's own
//! NatNet client — to set Motive up before an experiment, or to look alongside the daemon
//! (multicast frames reach every listener).

use std::fmt::Write as _;
use std::net::IpAddr;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use dyret::config::{DaemonConfig, MocapConfig, MocapTransport, RigidBodySelector, UpAxis};
use dyret::mocap::{ClientState, MocapHealth, NatNetClient};
use dyret::supervisor::sample::BodyPose;

/// Arguments of `dyret mocap`.
#[derive(clap::Args, Debug)]
pub struct MocapArgs {
    #[command(subcommand)]
    pub action: MocapAction,
}

/// What to do.
#[derive(clap::Subcommand, Debug)]
pub enum MocapAction {
    /// Print the rigid body's live pose, the frame rate, latency and dropouts, once a second.
    Watch(WatchArgs),
}

/// Arguments of `dyret mocap watch`: the `[mocap]` section of a configuration, each part
/// replaceable on the command line.
#[derive(clap::Args, Debug)]
pub struct WatchArgs {
    /// The daemon's configuration file, for its `[mocap]` section (default: the built-in
    /// defaults, Motive on this computer).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Motive's address.
    #[arg(long)]
    server: Option<IpAddr>,
    /// This computer's address toward Motive.
    #[arg(long)]
    local: Option<IpAddr>,
    /// Motive's command port.
    #[arg(long)]
    command_port: Option<u16>,
    /// The data port.
    #[arg(long)]
    data_port: Option<u16>,
    /// Unicast instead of multicast.
    #[arg(long)]
    unicast: bool,
    /// The rigid body's name in Motive.
    #[arg(long, conflicts_with = "rigid_body_id")]
    rigid_body: Option<String>,
    /// The rigid body's streaming id.
    #[arg(long)]
    rigid_body_id: Option<i32>,
    /// Motive's up axis.
    #[arg(long, value_parser = ["y", "z"])]
    up: Option<String>,
    /// Stop after this many lines (default: until Ctrl-C).
    #[arg(long)]
    count: Option<u64>,
    /// Give up when Motive has not answered within this many seconds.
    #[arg(long, default_value_t = 10.0)]
    connect_timeout_s: f64,
    /// One JSON object per line (the health the daemon's status reports).
    #[arg(long)]
    json: bool,
}

impl WatchArgs {
    fn config(&self) -> anyhow::Result<MocapConfig> {
        let mut c = match &self.config {
            Some(file) => DaemonConfig::load(file)?.mocap,
            None => MocapConfig::default(),
        };
        if let Some(v) = self.server {
            c.server_address = v;
        }
        if let Some(v) = self.local {
            c.local_address = v;
        }
        if let Some(v) = self.command_port {
            c.command_port = v;
        }
        if let Some(v) = self.data_port {
            c.data_port = v;
        }
        if self.unicast {
            c.transport = MocapTransport::Unicast;
        }
        if let Some(v) = &self.rigid_body {
            c.rigid_body = RigidBodySelector::Name(v.clone());
        }
        if let Some(v) = self.rigid_body_id {
            c.rigid_body = RigidBodySelector::Id(v);
        }
        match self.up.as_deref() {
            Some("y") => c.up_axis = UpAxis::Y,
            Some("z") => c.up_axis = UpAxis::Z,
            _ => {}
        }
        Ok(c)
    }
}

/// A pose for people: position and heading.
pub(crate) fn pose_text(p: &BodyPose) -> String {
    format!(
        "x {:+.3} y {:+.3} z {:+.3} m, heading {:+.1}°",
        p.position_m[0],
        p.position_m[1],
        p.position_m[2],
        p.heading_rad().to_degrees()
    )
}

/// One line for people.
fn line(h: &MocapHealth) -> String {
    let mut s = h
        .pose
        .as_ref()
        .map_or_else(|| "no tracked pose".to_string(), pose_text);
    let _ = write!(
        s,
        " | {} | {:.1} Hz, latency {}, {} frames, {} dropped",
        if h.tracked {
            "tracked".to_string()
        } else {
            format!("untracked for {:.0} ms", h.untracked_ms)
        },
        h.frame_rate_hz,
        h.latency_ms
            .map_or_else(|| "-".to_string(), |l| format!("{l:.1} ms")),
        h.frames,
        h.dropped_frames
    );
    if h.bad_messages > 0 {
        let _ = write!(
            s,
            ", {} unreadable ({})",
            h.bad_messages,
            h.last_error.as_deref().unwrap_or("?")
        );
    }
    s
}

/// Runs the command.
pub fn run(args: &MocapArgs) -> anyhow::Result<()> {
    let MocapAction::Watch(w) = &args.action;
    let config = w.config()?;
    let mut client = NatNetClient::open(&config).context("opening the motion capture sockets")?;
    let t0 = Instant::now();
    let now = || t0.elapsed().as_secs_f64();
    while client.state() != ClientState::Streaming {
        client.poll(now());
        if now() > w.connect_timeout_s {
            let h = client.health(now());
            bail!(
                "no stream from Motive at {} within {} s ({}): is it running, streaming \
                 (Data Streaming: Broadcast Frame Data), on this network, with the rigid body \
                 named as configured?",
                client.server(),
                w.connect_timeout_s,
                h.last_error.unwrap_or_else(|| match client.state() {
                    ClientState::Connecting => "no answer to the connect request".into(),
                    _ => "the rigid body was not found in the model definitions".into(),
                })
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let h = client.health(now());
    if !w.json {
        println!(
            "connected: {} — rigid body {}",
            h.server.as_deref().unwrap_or("?"),
            h.rigid_body_id.map_or("?".into(), |i| i.to_string())
        );
    }
    let mut printed = 0u64;
    let mut next = now() + 1.0;
    loop {
        client.poll(now());
        if now() >= next {
            next += 1.0;
            let h = client.health(now());
            if w.json {
                println!("{}", serde_json::to_string(&h)?);
            } else {
                println!("{}", line(&h));
            }
            printed += 1;
            if w.count.is_some_and(|c| printed >= c) {
                return Ok(());
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}
