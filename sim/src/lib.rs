//! `dyret-sim`: the simulated DyRET.
//!
//! Layers, bottom up (see `sim/README.md`):
//! - [`clock`]: simulated time, shared by everything in one simulated robot;
//! - [`plant`]: the physical robot the devices sense and drive ([`plant::Plant`]), with a simple
//!   kinematic implementation ([`plant::SimplePlant`]); the rapier3d world implements the same trait;
//! - [`wire`]: bytes on a UART line with their arrival times;
//! - [`world`]: the rapier3d multibody of DyRET ([`world::PhysicsPlant`]), another [`plant::Plant`].
//! - [`devices`]: byte-exact emulated MX-64/MX-106 servos, the actuator board and the MTi-30 IMU
//!   ([`devices::mti`]);
//! - [`bus`]: the Dynamixel bus: framing, broadcast and Status Return Level rules, reply timing;
//! - [`line_device`]: the seam for serial devices on their own line (the MTi-30);
//! - [`faults`]: fault injection;
//! - [`mocap`]: an emulated OptiTrack Motive server (NatNet over loopback UDP);
//! - [`robot`]: one simulated robot ([`robot::SimRobot`]) and its serial-port-like handles
//!   ([`robot::SimPort`]).
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod bus;
pub mod clock;
pub mod devices;
pub mod faults;
pub mod line_device;
pub mod mocap;
pub mod plant;
pub mod robot;
pub mod seed;
pub mod wire;
pub mod world;

pub use faults::{Fault, FaultError};
pub use robot::{MocapConditions, PortKind, SimConfig, SimPort, SimRobot};
