//! `dyret console`: the operator's console in a browser, in front of the daemon's socket.

use std::net::SocketAddr;
use std::path::PathBuf;

use dyret::console::{run, ConsoleConfig};

use super::control::SocketArg;

/// Arguments of `dyret console`.
#[derive(clap::Args, Debug)]
pub struct ConsoleArgs {
    /// Where to serve the page. A loopback address (the default) is reachable from this
    /// machine only; any other address needs the access token on every request.
    #[arg(long, value_name = "ADDR:PORT", default_value = "127.0.0.1:8080")]
    listen: SocketAddr,
    #[command(flatten)]
    socket: SocketArg,
    /// The access token (default: none on loopback; generated and printed on any other
    /// address).
    #[arg(long, value_name = "TOKEN", env = "DYRET_CONSOLE_TOKEN")]
    token: Option<String>,
    /// Read experiments from this state directory first (replays of experiments the daemon
    /// does not know, or with no daemon running).
    #[arg(long, value_name = "DIR")]
    state_dir: Option<PathBuf>,
    /// The robot description to draw (default: DyRET's, calibration/dyret-robot.json).
    #[arg(long, value_name = "FILE")]
    robot: Option<PathBuf>,
}

/// Runs `dyret console`.
pub fn run_console(args: &ConsoleArgs) -> anyhow::Result<()> {
    if let Some(t) = &args.token {
        if t.len() < 8 || !t.bytes().all(|b| b.is_ascii_graphic()) {
            anyhow::bail!("--token: at least 8 printable characters, no spaces");
        }
    }
    run(ConsoleConfig {
        listen: args.listen,
        socket: args.socket.path(),
        token: args.token.clone(),
        state_dir: args.state_dir.clone(),
        robot: args.robot.clone(),
    })
}
