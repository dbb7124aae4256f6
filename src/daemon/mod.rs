//! The daemon: the control socket's protocol ([`api`]), start-up ([`startup`]), the control loop
//! on its own thread ([`control_loop`]), its safety rules ([`safety`]) and timing statistics
//! ([`timing`]), the [`Service`](api::Service) the socket calls ([`service`]), the socket server
//! ([`socket`]) and its client ([`client`]), the operator of experiments run by the daemon
//! ([`operator`]) and its robot ([`evaluator`]), assembling it all ([`run`]; on the simulated robot `sim_platform`) and systemd integration ([`notify`]).

pub mod api;
pub mod client;
pub mod control_loop;
pub mod evaluator;
pub mod fault;
pub mod notify;
pub mod operator;
pub mod run;
pub mod safety;
pub mod service;
#[cfg(feature = "sim")]
pub mod sim_platform;
pub mod socket;
pub mod startup;
pub mod timing;

pub use run::{Daemon, DaemonError};
