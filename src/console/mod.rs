//! `dyret console`: the operator's console in a browser.
//!
//! A process of its own (the daemon keeps no network listener) that talks to the daemon's
//! control socket ([`link`]) and serves one page with live updates ([`server`], [`ws`]): the
//! robot's state, the operator's prompts as buttons, an e-stop always in view, the experiment's
//! progress and a 3-D replay of any recorded evaluation ([`replay`]). Several browsers may be
//! open at once; prompts are numbered, so the first answer wins and the others see it answered.
//! [`access`] decides who may connect.

pub mod access;
pub mod assets;
pub mod link;
pub mod replay;
pub mod server;
pub mod ws;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::AtomicU64;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context as _;

/// How often the console asks the daemon for its status (and pushes it to the pages).
pub const STATUS_POLL: Duration = Duration::from_millis(200);

/// What `dyret console` runs with.
#[derive(Debug, Clone)]
pub struct ConsoleConfig {
    /// Where to listen.
    pub listen: SocketAddr,
    /// The daemon's control socket.
    pub socket: PathBuf,
    /// The access token (generated on a non-loopback address when not given).
    pub token: Option<String>,
    /// Experiments read from here first (offline replay); else where the daemon says.
    pub state_dir: Option<PathBuf>,
    /// The robot description to draw (default: DyRET's).
    pub robot: Option<PathBuf>,
}

/// Serves the console until SIGINT or SIGTERM.
///
/// # Errors
/// The robot description does not read, or the address cannot be listened on.
pub fn run(config: ConsoleConfig) -> anyhow::Result<()> {
    let geometry = match &config.robot {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            replay::RobotGeometry::from_json(&text)
                .with_context(|| format!("robot description {}", path.display()))?
        }
        None => replay::RobotGeometry::dyret(),
    };
    let (access, generated) = access::Access::new(config.listen, config.token.clone());
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .thread_name("dyret-console")
        .enable_all()
        .build()
        .context("starting the console's runtime")?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(config.listen)
            .await
            .with_context(|| format!("listening on {}", config.listen))?;
        let addr = listener.local_addr()?;
        let link = link::DaemonLink::start(&config.socket, STATUS_POLL);
        let state = server::AppState {
            link: Arc::clone(&link),
            access: Arc::new(access.clone()),
            geometry: Arc::new(geometry),
            state_dir: config.state_dir.clone(),
            next_client: Arc::new(AtomicU64::new(0)),
        };
        let token_part = match (&generated, &config.token) {
            (Some(t), _) | (None, Some(t)) => format!("?token={t}"),
            _ => String::new(),
        };
        // The line tests and people read: where to point the browser.
        println!("dyret console: http://{addr}/{token_part}");
        if generated.is_some() {
            println!(
                "(listening beyond loopback: every request needs this token; pass --token to \
                 choose it)"
            );
        }
        println!("daemon socket: {}", config.socket.display());
        use std::io::Write as _;
        let _ = std::io::stdout().flush();
        let app = server::router(state).into_make_service_with_connect_info::<SocketAddr>();
        // Open WebSockets would hold a graceful shutdown forever: stop at the signal.
        tokio::select! {
            served = axum::serve(listener, app) => served.context("serving the console")?,
            () = shutdown_signal() => {}
        }
        link.stop();
        Ok(())
    })
}

async fn shutdown_signal() {
    let mut term = match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
        Ok(s) => s,
        Err(_) => return std::future::pending().await,
    };
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {}
        _ = term.recv() => {}
    }
}
