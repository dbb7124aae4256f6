//! dyret: the on-robot software for evolving the gaits of the DyRET legged robot.
//!
//! See the README for the layout; each module holds one layer of the stack.
#![forbid(unsafe_code)]

pub mod actuators;
pub mod config;
pub mod console;
pub mod control;
pub mod daemon;
pub mod decode;
pub mod dynamixel;
pub mod evolution;
pub mod gait;
pub mod imu;
pub mod mocap;
pub mod position;
pub mod report;
pub mod robot;
#[cfg(feature = "sim")]
pub mod simulation;
pub mod supervisor;
pub mod transport;
