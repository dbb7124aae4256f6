//! PLACEHOLDER for the control socket server (another helper writes the real one; the lead
//! replaces this file at merge). Same API: [`spawn_server`] and [`ServerHandle::shutdown`]; this
//! one listens nowhere.

use std::path::Path;
use std::sync::Arc;

use super::api::Service;

/// Why the server could not start.
#[derive(Debug, thiserror::Error)]
#[error("control socket: {0}")]
pub struct SocketError(pub String);

/// The running server (placeholder: holds nothing).
#[derive(Debug)]
pub struct ServerHandle {}

impl ServerHandle {
    /// Stops the server.
    pub fn shutdown(self) {}
}

/// Serves `service` on the Unix socket `path` (placeholder: does nothing).
///
/// # Errors
/// Never (placeholder).
pub fn spawn_server(path: &Path, service: Arc<dyn Service>) -> Result<ServerHandle, SocketError> {
    let _ = (path, service);
    Ok(ServerHandle {})
}
