// Each test file using this helper uses some of it.
#![allow(dead_code)]

//! A real `dyret daemon --sim` and a real `dyret console` in front of it, as processes, for the
//! console's tests. Both are killed when the stack is dropped.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, TcpListener};
use std::os::unix::net::UnixStream;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use dyret::daemon::api::{Request, Response, StatusReport};
use dyret::daemon::client::Client;

const BIN: &str = env!("CARGO_BIN_EXE_dyret");

/// A daemon and a console.
pub struct Stack {
    daemon: Option<Child>,
    consoles: Vec<Child>,
    /// Holds the socket, the state directory and the logs.
    pub dir: tempfile::TempDir,
    /// The daemon's control socket.
    pub socket: PathBuf,
    /// The first console's address.
    pub addr: SocketAddr,
}

/// A free TCP port on loopback (bound and released; the console binds it next).
pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

impl Stack {
    /// Starts the daemon (simulated robot at `sim_speed`) and a console on loopback.
    pub fn start(sim_speed: &str) -> Self {
        let dir = tempfile::tempdir().expect("temp dir");
        let socket = dir.path().join("dyret.sock");
        let log = std::fs::File::create(dir.path().join("daemon.log")).expect("log");
        let daemon = Command::new(BIN)
            .args(["daemon", "--sim", "--sim-speed", sim_speed, "--socket"])
            .arg(&socket)
            .arg("--state-dir")
            .arg(dir.path().join("state"))
            .env_remove("NOTIFY_SOCKET")
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .expect("start the daemon");
        let mut stack = Self {
            daemon: Some(daemon),
            consoles: Vec::new(),
            dir,
            socket,
            addr: "127.0.0.1:1".parse().expect("addr"),
        };
        stack.wait_daemon(Duration::from_secs(120));
        let (addr, _) = stack.add_console("127.0.0.1", &[]);
        stack.addr = addr;
        stack
    }

    /// The daemon's log.
    pub fn daemon_log(&self) -> String {
        std::fs::read_to_string(self.dir.path().join("daemon.log")).unwrap_or_default()
    }

    fn wait_daemon(&mut self, wall: Duration) {
        let end = Instant::now() + wall;
        while UnixStream::connect(&self.socket).is_err() {
            if let Some(s) = self
                .daemon
                .as_mut()
                .and_then(|d| d.try_wait().ok().flatten())
            {
                panic!("the daemon exited ({s}):\n{}", self.daemon_log());
            }
            assert!(
                Instant::now() < end,
                "no daemon socket:\n{}",
                self.daemon_log()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Starts another console listening on `host` (a free port) with `extra` arguments;
    /// returns its address (on loopback, where the tests reach it) and the URL it printed.
    pub fn add_console(&mut self, host: &str, extra: &[&str]) -> (SocketAddr, String) {
        let subscribed = |s: &Self| s.status().requests.get("subscribe").copied().unwrap_or(0);
        let before = subscribed(self);
        let port = free_port();
        let mut child = Command::new(BIN)
            .args(["console", "--listen", &format!("{host}:{port}"), "--socket"])
            .arg(&self.socket)
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start the console");
        let stdout = child.stdout.take().expect("stdout");
        let mut lines = BufReader::new(stdout).lines();
        // Its first line says where it serves, once it listens.
        let first = lines
            .next()
            .and_then(Result::ok)
            .unwrap_or_else(|| panic!("the console printed nothing"));
        let url = first
            .strip_prefix("dyret console: ")
            .unwrap_or_else(|| panic!("unexpected first line {first:?}"))
            .to_string();
        std::thread::spawn(move || for _ in lines {});
        self.consoles.push(child);
        // Its event link is up (so later request counts are the tests' own).
        self.wait_for(
            "the console's event subscription",
            Duration::from_secs(30),
            || (subscribed(self) > before).then_some(()),
        );
        (format!("127.0.0.1:{port}").parse().expect("addr"), url)
    }

    /// A client of the daemon's socket.
    pub fn client(&self) -> Client {
        Client::connect(&self.socket).expect("connect to the daemon")
    }

    /// The daemon's status, asked directly.
    pub fn status(&self) -> StatusReport {
        match self.client().request(Request::Status) {
            Ok(Response::Status(s)) => *s,
            other => panic!("status: {other:?}"),
        }
    }

    /// The daemon's request counters, every class but `status` (which the consoles poll).
    pub fn requests_but_status(&self) -> BTreeMap<String, u64> {
        let mut r = self.status().requests;
        r.remove("status");
        r
    }

    /// Polls `probe` every 20 ms until it gives a value, at most `wall`.
    pub fn wait_for<T>(
        &self,
        what: &str,
        wall: Duration,
        mut probe: impl FnMut() -> Option<T>,
    ) -> T {
        let end = Instant::now() + wall;
        loop {
            if let Some(v) = probe() {
                return v;
            }
            assert!(
                Instant::now() < end,
                "waited {wall:?} for {what}\n{}",
                self.daemon_log()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// The state directory.
    pub fn state_dir(&self) -> PathBuf {
        self.dir.path().join("state")
    }
}

impl Drop for Stack {
    fn drop(&mut self) {
        for c in &mut self.consoles {
            let _ = c.kill();
            let _ = c.wait();
        }
        if let Some(mut d) = self.daemon.take() {
            let _ = d.kill();
            let _ = d.wait();
        }
    }
}
