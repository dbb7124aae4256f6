//! `dyret-sim`: the simulated DyRET.
//!
//! Layers, bottom up:
//! - [`clock`]: simulated time, shared by everything in one simulated robot;
//! - [`plant`]: the physical robot the devices sense and drive ([`plant::Plant`]), with a simple
//!   kinematic implementation ([`plant::SimplePlant`]); the rapier3d world implements the same trait;
//! - [`wire`]: bytes on a UART line with their arrival times;
//! - [`devices`]: byte-exact emulated devices (the MTi-30 IMU: [`devices::mti`]).
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod clock;
pub mod devices;
pub mod plant;
pub mod wire;
