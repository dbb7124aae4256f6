//! What the control core asks of the robot, and of the platform it runs on: the one seam
//! between the core's decisions and the devices.
//!
//! On the robot and in simulation alike the driver hands the core a [`Robot`] facade wrapped
//! with the platform's hooks ([`LoopPort`]); the core's own tests hand it a recording fake.
//! The core needs some results within the same tick (a torque-off whose write failed is retried
//! every tick and an e-stop is not confirmed before one went out; a leg-length write the board
//! refused fails the job that asked for it), so it calls the port rather than returning a list
//! of writes to be made later.

use crate::actuators::{ActuatorError, BoardStatus};
use crate::config::ServoSettings;
use crate::control::Robot;
use crate::dynamixel::BusError;
use crate::robot::{Joint, JOINT_COUNT};
use crate::transport::Transport;

/// Why the world is reset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResetFor {
    /// A fallen (or sunk) robot stood up before an evaluation is prepared.
    StandUp,
    /// The start of an evaluation: the canonical state it starts from, its randomness seeded
    /// by `seed` (the evaluation's key).
    Evaluation {
        /// The evaluation's seed.
        seed: u64,
    },
}

/// Puts the robot at a pose (joint angles, rad), upright on the ground, when the backend can
/// (the simulator: `PhysicsPlant::reset_to`). What a person resetting the robot does.
pub type WorldReset = Box<dyn Fn(&[f64; JOINT_COUNT], ResetFor) + Send>;

/// Everything the control core does to the devices and the platform, besides the tick's one
/// Sync Read and one Sync Write (which its driver does).
pub trait RobotPort {
    /// The goals last written, rad, as clamped to the calibrated limits.
    fn last_goal_rad(&self) -> [f64; JOINT_COUNT];
    /// Torque on or off on the twelve servos.
    ///
    /// # Errors
    /// The bus.
    fn torque(&mut self, on: bool) -> Result<(), BusError>;
    /// Broadcast Torque Enable 0 (every device on the bus).
    ///
    /// # Errors
    /// The bus.
    fn torque_off_everywhere(&mut self) -> Result<(), BusError>;
    /// Profile Velocity of every servo, rpm.
    ///
    /// # Errors
    /// The bus.
    fn set_profile_velocity(&mut self, rpm: f64) -> Result<(), BusError>;
    /// Arms (or, with 0, disarms) every servo's Bus Watchdog.
    ///
    /// # Errors
    /// The bus.
    fn arm_bus_watchdog(&mut self, watchdog_ms: u32) -> Result<(), BusError>;
    /// The servos whose Bus Watchdog tripped.
    ///
    /// # Errors
    /// The bus.
    fn tripped_bus_watchdogs(&mut self) -> Result<Vec<u8>, BusError>;
    /// Clears a trip and arms the watchdog again.
    ///
    /// # Errors
    /// The bus.
    fn rearm_bus_watchdog(&mut self, watchdog_ms: u32) -> Result<(), BusError>;
    /// Reboots one servo.
    ///
    /// # Errors
    /// The bus.
    fn reboot(&mut self, id: u8) -> Result<(), BusError>;
    /// Configures one servo as start-up does (Return Delay Time too when `return_delay`).
    ///
    /// # Errors
    /// The step that failed and why.
    fn configure_servo(
        &mut self,
        joint: Joint,
        settings: &ServoSettings,
        return_delay: bool,
    ) -> Result<(), (&'static str, BusError)>;
    /// Enables (or disables) every actuator channel.
    ///
    /// # Errors
    /// The board.
    fn enable_actuators(&mut self, on: bool) -> Result<(), ActuatorError>;
    /// Goal lengths of the eight actuator channels, mm.
    ///
    /// # Errors
    /// The board (a length outside its limits sends nothing).
    fn set_leg_lengths_mm(&mut self, mm: &[f64; 8]) -> Result<(), ActuatorError>;
    /// Homes every actuator channel.
    ///
    /// # Errors
    /// The board.
    fn home_actuators(&mut self) -> Result<(), ActuatorError>;
    /// One read of the board's state block.
    ///
    /// # Errors
    /// The board.
    fn read_board_status(&mut self) -> Result<BoardStatus, ActuatorError>;
    /// Drops IMU samples that arrived while nobody ticked (after a world reset).
    fn drain_imu(&mut self);
    /// The platform puts the robot at a pose itself (the simulator); on the robot the
    /// operator does.
    fn can_reset_world(&self) -> bool;
    /// Puts the robot at `pose`, upright, when [`can_reset_world`](Self::can_reset_world).
    fn reset_world(&mut self, pose: &[f64; JOINT_COUNT], why: ResetFor);
}

/// The port the daemon's loop and the simulated evaluator hand the core: the [`Robot`] facade
/// and the platform's world reset (the simulator's; none on the robot).
pub struct LoopPort<'a, S: Transport, I: Transport> {
    /// The devices.
    pub robot: &'a mut Robot<S, I>,
    /// The world reset, if any.
    pub reset: Option<&'a WorldReset>,
}

impl<S: Transport, I: Transport> RobotPort for LoopPort<'_, S, I> {
    fn last_goal_rad(&self) -> [f64; JOINT_COUNT] {
        self.robot.last_goal_rad()
    }
    fn torque(&mut self, on: bool) -> Result<(), BusError> {
        self.robot.torque(on)
    }
    fn torque_off_everywhere(&mut self) -> Result<(), BusError> {
        self.robot.torque_off_everywhere()
    }
    fn set_profile_velocity(&mut self, rpm: f64) -> Result<(), BusError> {
        self.robot.set_profile_velocity(rpm)
    }
    fn arm_bus_watchdog(&mut self, watchdog_ms: u32) -> Result<(), BusError> {
        self.robot.arm_bus_watchdog(watchdog_ms)
    }
    fn tripped_bus_watchdogs(&mut self) -> Result<Vec<u8>, BusError> {
        self.robot.tripped_bus_watchdogs()
    }
    fn rearm_bus_watchdog(&mut self, watchdog_ms: u32) -> Result<(), BusError> {
        self.robot.rearm_bus_watchdog(watchdog_ms)
    }
    fn reboot(&mut self, id: u8) -> Result<(), BusError> {
        self.robot.reboot(id)
    }
    fn configure_servo(
        &mut self,
        joint: Joint,
        settings: &ServoSettings,
        return_delay: bool,
    ) -> Result<(), (&'static str, BusError)> {
        self.robot.configure_servo(joint, settings, return_delay)
    }
    fn enable_actuators(&mut self, on: bool) -> Result<(), ActuatorError> {
        self.robot.enable_actuators(on)
    }
    fn set_leg_lengths_mm(&mut self, mm: &[f64; 8]) -> Result<(), ActuatorError> {
        self.robot.set_leg_lengths_mm(mm)
    }
    fn home_actuators(&mut self) -> Result<(), ActuatorError> {
        self.robot.home_actuators()
    }
    fn read_board_status(&mut self) -> Result<BoardStatus, ActuatorError> {
        self.robot.read_board_status()
    }
    fn drain_imu(&mut self) {
        // Stale samples dropped; a failing stream is found by the next tick's sense.
        let _ = self.robot.drain_imu();
    }
    fn can_reset_world(&self) -> bool {
        self.reset.is_some()
    }
    fn reset_world(&mut self, pose: &[f64; JOINT_COUNT], why: ResetFor) {
        if let Some(reset) = self.reset {
            reset(pose, why);
        }
    }
}
