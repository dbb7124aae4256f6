//! The daemon's process-level pieces: for now, systemd integration (sd_notify).

pub mod notify;
