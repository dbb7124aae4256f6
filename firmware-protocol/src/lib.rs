//! Wire formats of the DyRET robot, shared by the daemon, the simulator and device firmware:
//! Dynamixel 2.0, the actuator board, Xbus (the MTi-30), NatNet (motion capture).
//!
//! `#![no_std]`, no allocation, sans-IO: every encoder writes into a caller-provided buffer and every
//! decoder is fed bytes by its caller.
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod control_table;
pub mod dynamixel;
pub mod dyret;
pub mod natnet;
pub mod xbus;
