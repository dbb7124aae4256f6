//! `dyret status`, `estop`, `torque on|off`, `rest`, `walk`, `stop`, `reboot`, `events`: clients of the
//! daemon's control socket.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context as _;
use dyret::config::DaemonConfig;
use dyret::daemon::api::{Request, Response, StatusReport};
use dyret::daemon::client::{Client, ClientError};
use dyret::daemon::operator::action_name;

/// The control socket to talk to.
#[derive(clap::Args, Debug, Clone)]
pub struct SocketArg {
    /// The daemon's control socket (default: the configuration's default,
    /// /run/dyret/dyret.sock).
    #[arg(long, value_name = "SOCKET", env = "DYRET_SOCKET")]
    pub socket: Option<PathBuf>,
}

impl SocketArg {
    /// The path to connect to.
    pub fn path(&self) -> PathBuf {
        self.socket
            .clone()
            .unwrap_or_else(|| DaemonConfig::default().paths.socket)
    }

    /// Connects.
    pub fn connect(&self) -> Result<Client, ClientError> {
        Client::connect(self.path())
    }
}

/// Arguments of `dyret status`.
#[derive(clap::Args, Debug)]
pub struct StatusArgs {
    #[command(flatten)]
    socket: SocketArg,
    /// Print the daemon's status report as JSON.
    #[arg(long)]
    json: bool,
}

/// Arguments of `dyret estop`, `dyret rest`, `dyret stop`.
#[derive(clap::Args, Debug)]
pub struct SimpleArgs {
    #[command(flatten)]
    socket: SocketArg,
}

/// On or off.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnOff {
    /// Torque on (hold the present goals).
    On,
    /// Torque off.
    Off,
}

/// Arguments of `dyret torque`.
#[derive(clap::Args, Debug)]
pub struct TorqueArgs {
    /// `on` or `off`.
    #[arg(value_enum)]
    state: OnOff,
    #[command(flatten)]
    socket: SocketArg,
}

/// Arguments of `dyret walk`.
#[derive(clap::Args, Debug)]
pub struct WalkArgs {
    /// Gait complexity: a fraction in [0, 1], i.e. 0–100 %.
    #[arg(long, value_parser = super::values::complexity)]
    complexity: f64,
    /// Genes, comma-separated (16, or 18 with morphology genes); default: the paper's gait.
    #[arg(long, value_delimiter = ',', num_args = 1..)]
    genotype: Option<Vec<f64>>,
    /// How long to walk, s (more than 0, at most 600).
    #[arg(long, value_parser = walk_seconds)]
    seconds: f64,
    #[command(flatten)]
    socket: SocketArg,
}

/// Arguments of `dyret events`.
#[derive(clap::Args, Debug)]
pub struct EventsArgs {
    #[command(flatten)]
    socket: SocketArg,
    /// Stop after this many events (default: run until interrupted or the daemon goes away).
    #[arg(long)]
    count: Option<u64>,
}

/// The longest walk the daemon accepts, s.
const MAX_WALK_S: f64 = 600.0;

fn walk_seconds(s: &str) -> Result<f64, String> {
    let value: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("not a number of seconds: {s:?}"))?;
    if value > 0.0 && value <= MAX_WALK_S {
        Ok(value)
    } else {
        Err(format!(
            "a walk lasts more than 0 and at most {MAX_WALK_S} s, got {value}"
        ))
    }
}

fn send(socket: &SocketArg, request: Request) -> anyhow::Result<Response> {
    let mut client = socket.connect()?;
    Ok(client.request(request)?)
}

fn print_ok(response: &Response) {
    match response {
        Response::Ok { message, tick } => match tick {
            Some(t) => println!("{message} (tick {t})"),
            None => println!("{message}"),
        },
        other => println!(
            "{}",
            serde_json::to_string(other).unwrap_or_else(|_| format!("{other:?}"))
        ),
    }
}

/// Runs `dyret status`.
pub fn run_status(args: &StatusArgs) -> anyhow::Result<()> {
    let response = send(&args.socket, Request::Status)?;
    let Response::Status(report) = response else {
        anyhow::bail!("the daemon answered status with {response:?}");
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", format_status(&report));
    }
    Ok(())
}

/// Runs `dyret estop`.
pub fn run_estop(args: &SimpleArgs) -> anyhow::Result<()> {
    print_ok(&send(&args.socket, Request::Estop)?);
    Ok(())
}

/// Runs `dyret rest`.
pub fn run_rest(args: &SimpleArgs) -> anyhow::Result<()> {
    print_ok(&send(&args.socket, Request::Rest)?);
    Ok(())
}

/// Runs `dyret reboot`.
pub fn run_reboot(args: &SimpleArgs) -> anyhow::Result<()> {
    print_ok(&send(&args.socket, Request::RebootServos)?);
    Ok(())
}

/// Runs `dyret stop`.
pub fn run_stop(args: &SimpleArgs) -> anyhow::Result<()> {
    print_ok(&send(&args.socket, Request::Stop)?);
    Ok(())
}

/// Runs `dyret torque on|off`.
pub fn run_torque(args: &TorqueArgs) -> anyhow::Result<()> {
    let on = args.state == OnOff::On;
    print_ok(&send(&args.socket, Request::Torque { on })?);
    Ok(())
}

/// Runs `dyret walk`.
pub fn run_walk(args: &WalkArgs) -> anyhow::Result<()> {
    let request = Request::Walk {
        complexity: args.complexity,
        genotype: args.genotype.clone(),
        duration_s: args.seconds,
    };
    print_ok(&send(&args.socket, request)?);
    Ok(())
}

/// Runs `dyret events`: one JSON line per event on stdout, the first (`"event": "current"`) the
/// state the daemon is in now, so a quiet daemon still says where it stands.
pub fn run_events(args: &EventsArgs) -> anyhow::Result<()> {
    let mut client = args.socket.connect()?;
    client.request(Request::Subscribe)?;
    let stdout = std::io::stdout();
    if let Response::Status(report) = client.request(Request::Status)? {
        let current = serde_json::json!({
            "event": "current",
            "state": report.state,
            "reason": report.reason,
            "estopped": report.estopped,
            "experiment": report.experiment.as_ref().map(|e| &e.id),
            "prompt": report.prompt,
            "warnings": report.warnings,
        });
        let mut out = stdout.lock();
        writeln!(out, "{current}")
            .and_then(|()| out.flush())
            .context("writing to stdout")?;
    }
    let mut seen = 0;
    while args.count.is_none_or(|c| seen < c) {
        match client.next_event(Duration::from_secs(3600)) {
            Ok(Some(event)) => {
                let mut out = stdout.lock();
                writeln!(out, "{}", serde_json::to_string(&event)?)
                    .and_then(|()| out.flush())
                    .context("writing to stdout")?;
                seen += 1;
            }
            Ok(None) => {}
            Err(ClientError::Closed) => anyhow::bail!("the daemon closed the connection"),
            Err(e) => return Err(e.into()),
        }
    }
    Ok(())
}

/// A serde enum's name as its JSON says it (`running`, `sim_ground_truth`), for people.
pub(super) fn state_name<T: serde::Serialize + std::fmt::Debug>(value: &T) -> String {
    serde_json::to_value(value)
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_else(|| format!("{value:?}"))
}

/// The status report as a table for people.
pub fn format_status(r: &StatusReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "dyret {} ({}), up {:.1} s",
        r.version, r.backend, r.uptime_s
    );
    let _ = write!(s, "state:    {}", state_name(&r.state));
    if r.estopped {
        s.push_str(" (e-stop latched)");
    }
    s.push('\n');
    if let Some(reason) = &r.reason {
        let _ = writeln!(s, "reason:   {reason}");
    }
    let t = &r.timing;
    let _ = writeln!(
        s,
        "loop:     {:.0} Hz, {} ticks, period {:.3} ms, jitter p50 {:.0} µs / p99 {:.0} µs / \
         max {:.0} µs, {} overruns, busy {:.0} µs",
        t.rate_hz,
        t.ticks,
        t.period_mean_ms,
        t.jitter_p50_us,
        t.jitter_p99_us,
        t.jitter_max_us,
        t.overruns,
        t.busy_mean_us
    );
    if let Some(w) = &r.walk {
        let _ = write!(
            s,
            "walk:     complexity {:.2}, {:.1}/{:.1} s",
            w.complexity, w.elapsed_s, w.duration_s
        );
        if let Some(e) = &w.evaluation {
            let _ = write!(s, " ({e})");
        }
        s.push('\n');
    }
    match &r.imu {
        Some(imu) => {
            let deg = |x: f64| x.to_degrees();
            let _ = writeln!(
                s,
                "imu:      roll {:.1}°, pitch {:.1}°, yaw {:.1}°; accel [{:.2}, {:.2}, {:.2}] m/s²; \
                 {} samples, last {:.1} ms ago",
                deg(imu.orientation_rad[0]),
                deg(imu.orientation_rad[1]),
                deg(imu.orientation_rad[2]),
                imu.accel_mps2[0],
                imu.accel_mps2[1],
                imu.accel_mps2[2],
                imu.samples,
                imu.age_ms
            );
        }
        None => s.push_str("imu:      none\n"),
    }
    if let Some(p) = &r.position {
        let _ = write!(
            s,
            "position: {}",
            p.pose
                .as_ref()
                .map_or_else(|| "none".to_string(), super::mocap::pose_text)
        );
        let _ = write!(s, " ({})", state_name(&p.source));
        match p.untracked_ms {
            Some(ms) if ms > 0.0 => {
                let _ = write!(s, ", untracked for {ms:.0} ms");
            }
            Some(_) => {}
            None => s.push_str(", never tracked"),
        }
        s.push('\n');
        if let Some(m) = &p.mocap {
            let _ = writeln!(
                s,
                "mocap:    {}; {:.1} Hz, latency {}, {} frames, {} dropped, {} unreadable{}",
                if m.connected {
                    m.server.as_deref().unwrap_or("connected")
                } else {
                    "not connected"
                },
                m.frame_rate_hz,
                m.latency_ms
                    .map_or_else(|| "-".to_string(), |l| format!("{l:.1} ms")),
                m.frames,
                m.dropped_frames,
                m.bad_messages,
                m.last_error
                    .as_deref()
                    .map_or_else(String::new, |e| format!(" (last: {e})"))
            );
        }
    }
    if let Some(lengths) = &r.actuator_lengths_mm {
        let shown: Vec<String> = lengths.iter().map(|l| format!("{l:.1}")).collect();
        let _ = writeln!(s, "actuators: [{}] mm", shown.join(", "));
    }
    if r.servos.is_empty() {
        s.push_str("servos:   none\n");
    } else {
        let _ = writeln!(
            s,
            "servos:\n  {:>3}  {:<12} {:>9} {:>8} {:>7} {:>7} {:>6} {:>5}",
            "id", "joint", "pos rad", "cur A", "temp °C", "volt V", "torque", "error"
        );
        for v in &r.servos {
            let _ = writeln!(
                s,
                "  {:>3}  {:<12} {:>9.3} {:>8.3} {:>7.1} {:>7} {:>6} {:>5}",
                v.id,
                v.joint,
                v.position_rad,
                v.current_a,
                v.temperature_c,
                v.voltage_v
                    .map_or_else(|| "-".to_string(), |x| format!("{x:.1}")),
                if v.torque_on { "on" } else { "off" },
                if v.hardware_error == 0 {
                    "-".to_string()
                } else {
                    format!("{:#04x}", v.hardware_error)
                }
            );
        }
    }
    if r.warnings.is_empty() {
        s.push_str("warnings: none\n");
    } else {
        s.push_str("warnings:\n");
        for w in &r.warnings {
            let _ = writeln!(s, "  - {w}");
        }
    }
    if let Some(e) = &r.experiment {
        let _ = writeln!(
            s,
            "experiment: {} ({}), {}/{} evaluations, generation {}, hypervolume {:.4}",
            e.id,
            state_name(&e.status),
            e.evaluations,
            e.budget,
            e.generation,
            e.hypervolume
        );
    }
    if let Some(p) = &r.prompt {
        let actions: Vec<String> = p.actions.iter().map(|a| action_name(*a)).collect();
        let _ = writeln!(
            s,
            "prompt:   [{}] {}{} (answer with: {})",
            state_name(&p.kind),
            p.message,
            if p.wants_distance {
                " (distance wanted)"
            } else {
                ""
            },
            actions.join(", ")
        );
        if let Some(o) = &p.start_offset {
            let _ = writeln!(
                s,
                "start:    now {:.3} m from the first start pose ({:+.3} m ahead, {:+.3} m right), \
                 heading {:+.1}° off",
                o.distance_m, o.forward_m, o.lateral_m, o.heading_deg
            );
        }
    }
    s
}
