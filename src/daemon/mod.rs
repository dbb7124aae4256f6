//! The daemon's pieces: the control socket's protocol ([`api`]), its server ([`socket`]) and
//! client ([`client`]), the operator of experiments run by the daemon ([`operator`]) and systemd
//! integration ([`notify`]).

pub mod api;
pub mod client;
pub mod notify;
pub mod operator;
pub mod socket;
