//! The daemon and the one control loop: the control socket's protocol ([`api`]), start-up
//! ([`startup`]), the control core ([`control_core`]: the modes, jobs and safety reactions, with
//! no I/O) and its driver, the control loop ([`control_loop`]: on the daemon's thread, or
//! stepped by the in-process simulated robot), the safety rules ([`safety`]) and typed faults ([`fault`]),
//! timing statistics ([`timing`]), the [`Service`](api::Service) the socket calls ([`service`]),
//! the socket server ([`socket`]) and its client ([`client`]), the operator of experiments run
//! by the daemon ([`operator`]) and the evaluator over the loop ([`evaluator`]), assembling it all
//! ([`run`]; on the simulated robot `sim_platform`, with `evaluation_faults` for tests) and
//! systemd integration ([`notify`]).

pub mod api;
pub mod client;
pub mod control_core;
pub mod control_loop;
#[cfg(feature = "sim")]
pub mod evaluation_faults;
pub mod evaluator;
pub mod fault;
pub mod notify;
pub mod operator;
pub mod run;
pub mod safety;
pub mod selftest;
pub mod service;
#[cfg(feature = "sim")]
pub mod sim_mocap;
#[cfg(feature = "sim")]
pub mod sim_platform;
pub mod socket;
pub mod startup;
pub mod timing;

pub use run::{Daemon, DaemonError};
