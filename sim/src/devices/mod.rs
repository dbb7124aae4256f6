//! Emulated devices on their simulated lines.

pub mod mti;

pub use mti::{EmulatedMti, MtiConfig, MtiState, MtiStats};
