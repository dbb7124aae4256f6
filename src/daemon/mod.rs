//! The daemon's pieces: the control socket's protocol ([`api`]) and systemd integration
//! ([`notify`]).

pub mod api;
pub mod notify;
