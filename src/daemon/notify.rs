//! A small sd_notify client: tell systemd the daemon is ready, alive, stopping, or what it does.
//!
//! systemd passes `$NOTIFY_SOCKET` (a path, or `@name` for a Linux abstract socket) to units with
//! `Type=notify`; each notification is one datagram of `KEY=value` lines. `$WATCHDOG_USEC` (and
//! `$WATCHDOG_PID`) tell the service how often systemd expects `WATCHDOG=1`; the daemon should ping
//! at about half that interval ([`Notifier::ping_interval`]). Outside systemd, [`Notifier::from_env`]
//! returns `None` and the daemon simply does not notify.

use std::os::linux::net::SocketAddrExt;
use std::os::unix::net::{SocketAddr, UnixDatagram};
use std::time::Duration;

/// Why a notification could not be sent.
#[derive(Debug, thiserror::Error)]
pub enum NotifyError {
    /// `$NOTIFY_SOCKET` is set but is neither an absolute path nor `@name`.
    #[error("NOTIFY_SOCKET {0:?} is neither an absolute path nor an abstract name (@…)")]
    BadAddress(String),
    /// The socket could not be created or the datagram not sent.
    #[error("sending to the notification socket {address}: {source}")]
    Io {
        /// `$NOTIFY_SOCKET`.
        address: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

/// A connection to systemd's notification socket.
#[derive(Debug)]
pub struct Notifier {
    socket: UnixDatagram,
    address: SocketAddr,
    name: String,
}

impl Notifier {
    /// The notifier for `$NOTIFY_SOCKET`, or `None` if it is unset or empty (not run by systemd, or
    /// not `Type=notify`).
    ///
    /// # Errors
    /// [`NotifyError`] if the variable is set but unusable.
    pub fn from_env() -> Result<Option<Self>, NotifyError> {
        match std::env::var("NOTIFY_SOCKET") {
            Ok(address) if !address.is_empty() => Self::connect(&address).map(Some),
            _ => Ok(None),
        }
    }

    /// A notifier sending to `address`: an absolute path, or `@name` for an abstract socket.
    ///
    /// # Errors
    /// [`NotifyError::BadAddress`] or [`NotifyError::Io`].
    pub fn connect(address: &str) -> Result<Self, NotifyError> {
        let io = |source| NotifyError::Io {
            address: address.to_owned(),
            source,
        };
        let socket_address = if let Some(name) = address.strip_prefix('@') {
            SocketAddr::from_abstract_name(name.as_bytes()).map_err(io)?
        } else if address.starts_with('/') {
            SocketAddr::from_pathname(address).map_err(io)?
        } else {
            return Err(NotifyError::BadAddress(address.to_owned()));
        };
        let socket = UnixDatagram::unbound().map_err(io)?;
        // Never block the daemon (and its SIGTERM handling) on a full notification queue: a
        // notification that cannot be queued now fails with `WouldBlock` instead.
        socket.set_nonblocking(true).map_err(io)?;
        Ok(Self {
            socket,
            address: socket_address,
            name: address.to_owned(),
        })
    }

    /// Sends `state`, one or more `KEY=value` lines, as one datagram.
    ///
    /// # Errors
    /// [`NotifyError::Io`] if systemd's socket is gone or refuses the datagram.
    pub fn notify(&self, state: &str) -> Result<(), NotifyError> {
        self.socket
            .send_to_addr(state.as_bytes(), &self.address)
            .map(|_| ())
            .map_err(|source| NotifyError::Io {
                address: self.name.clone(),
                source,
            })
    }

    /// `READY=1`: start-up is complete (ports open, devices verified, rest pose reached).
    ///
    /// # Errors
    /// As [`Notifier::notify`].
    pub fn ready(&self) -> Result<(), NotifyError> {
        self.notify("READY=1")
    }

    /// `WATCHDOG=1`: the daemon is alive (send from the control loop's health check).
    ///
    /// # Errors
    /// As [`Notifier::notify`].
    pub fn watchdog(&self) -> Result<(), NotifyError> {
        self.notify("WATCHDOG=1")
    }

    /// `STOPPING=1`: shutdown has begun (rest pose, torque off, flush).
    ///
    /// # Errors
    /// As [`Notifier::notify`].
    pub fn stopping(&self) -> Result<(), NotifyError> {
        self.notify("STOPPING=1")
    }

    /// `EXTEND_TIMEOUT_USEC=…`: start-up (or shutdown) needs `by` more from now, e.g. while the
    /// actuators home.
    ///
    /// # Errors
    /// As [`Notifier::notify`].
    pub fn extend_timeout(&self, by: Duration) -> Result<(), NotifyError> {
        self.notify(&format!("EXTEND_TIMEOUT_USEC={}", by.as_micros()))
    }

    /// `STATUS=…`: one line shown by `systemctl status` (newlines become spaces).
    ///
    /// # Errors
    /// As [`Notifier::notify`].
    pub fn status(&self, status: &str) -> Result<(), NotifyError> {
        self.notify(&format!("STATUS={}", status.replace(['\n', '\r'], " ")))
    }

    /// How often to send `WATCHDOG=1`: half of systemd's interval from the environment, or `None` if
    /// the watchdog is off for this process.
    #[must_use]
    pub fn ping_interval() -> Option<Duration> {
        watchdog_interval_from_env().map(|interval| interval / 2)
    }
}

/// systemd's watchdog interval for this process from `$WATCHDOG_USEC` / `$WATCHDOG_PID`.
#[must_use]
pub fn watchdog_interval_from_env() -> Option<Duration> {
    let usec = std::env::var("WATCHDOG_USEC").ok();
    let pid = std::env::var("WATCHDOG_PID").ok();
    watchdog_interval(usec.as_deref(), pid.as_deref(), std::process::id())
}

/// The watchdog interval given the variables' values: `None` if `usec` is missing, not a positive
/// integer, or `pid` is set and names another process (the variables were inherited).
#[must_use]
pub fn watchdog_interval(usec: Option<&str>, pid: Option<&str>, own_pid: u32) -> Option<Duration> {
    if let Some(pid) = pid {
        if pid.trim().parse::<u32>().ok() != Some(own_pid) {
            return None;
        }
    }
    let usec: u64 = usec?.trim().parse().ok()?;
    (usec > 0).then(|| Duration::from_micros(usec))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn receive(socket: &UnixDatagram) -> String {
        socket
            .set_read_timeout(Some(Duration::from_secs(5)))
            .expect("timeout");
        let mut buf = [0u8; 512];
        let n = socket.recv(&mut buf).expect("a datagram");
        String::from_utf8_lossy(&buf[..n]).into_owned()
    }

    #[test]
    fn sends_each_notification_to_a_path_socket() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("notify.sock");
        let systemd = UnixDatagram::bind(&path).expect("bind");
        let notifier = Notifier::connect(path.to_str().expect("utf-8")).expect("connect");
        notifier.ready().expect("sent");
        assert_eq!(receive(&systemd), "READY=1");
        notifier.watchdog().expect("sent");
        assert_eq!(receive(&systemd), "WATCHDOG=1");
        notifier.status("walking\ngait 3").expect("sent");
        assert_eq!(receive(&systemd), "STATUS=walking gait 3");
        notifier
            .extend_timeout(Duration::from_secs(90))
            .expect("sent");
        assert_eq!(receive(&systemd), "EXTEND_TIMEOUT_USEC=90000000");
        notifier.stopping().expect("sent");
        assert_eq!(receive(&systemd), "STOPPING=1");
    }

    #[test]
    fn sends_to_an_abstract_socket() {
        let name = format!("dyret-notify-test-{}", std::process::id());
        let address = SocketAddr::from_abstract_name(name.as_bytes()).expect("address");
        let systemd = UnixDatagram::bind_addr(&address).expect("bind");
        let notifier = Notifier::connect(&format!("@{name}")).expect("connect");
        notifier.ready().expect("sent");
        assert_eq!(receive(&systemd), "READY=1");
    }

    #[test]
    fn a_missing_socket_is_an_error_not_a_panic() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("gone.sock");
        let notifier = Notifier::connect(path.to_str().expect("utf-8")).expect("connect");
        let err = notifier.ready().expect_err("nobody listens");
        assert!(err.to_string().contains("gone.sock"), "{err}");
        assert!(matches!(
            Notifier::connect("relative.sock"),
            Err(NotifyError::BadAddress(_))
        ));
    }

    #[test]
    fn watchdog_interval_from_the_variables() {
        assert_eq!(
            watchdog_interval(Some("2000000"), None, 7),
            Some(Duration::from_secs(2))
        );
        assert_eq!(
            watchdog_interval(Some("500000"), Some("7"), 7),
            Some(Duration::from_millis(500))
        );
        assert_eq!(watchdog_interval(Some("500000"), Some("8"), 7), None);
        assert_eq!(watchdog_interval(None, Some("7"), 7), None);
        assert_eq!(watchdog_interval(Some("0"), None, 7), None);
        assert_eq!(watchdog_interval(Some("soon"), None, 7), None);
    }
}
