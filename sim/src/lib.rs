//! `dyret-sim`: the simulated DyRET.
//!
//! Layers, bottom up:
//! - [`clock`]: simulated time, shared by everything in one simulated robot;
//! - [`plant`]: the physical robot the devices sense and drive ([`plant::Plant`]), with a simple
//!   kinematic implementation ([`plant::SimplePlant`]); the rapier3d world implements the same trait;
//! - [`wire`]: bytes on a UART line with their arrival times;
//! - [`world`]: the rapier3d multibody of DyRET ([`world::PhysicsPlant`]), another [`plant::Plant`].
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod clock;
pub mod plant;
pub mod wire;
pub mod world;
