//! The daemon on the simulated robot: the physics world behind the emulated devices, its ground
//! truth and world reset handed to the control loop, the loop's simulated clock. Everything
//! else — start-up, the control loop, safety, the socket — is the robot's own code.

use std::sync::mpsc::sync_channel;

use dyret_sim::devices::mti::{MtiConfig, MtiHandle};
use dyret_sim::world::{PhysicsPlant, StartPose, WorldConfig};
use dyret_sim::{SimConfig, SimRobot};

use super::control_loop::{GroundTruth, LoopClock, SimSpeed, WorldReset};
use super::run::{
    imu_options, imu_problem, open_mti, parts, start_and_run, Daemon, DaemonError, Parts, Signals,
};
use crate::config::DaemonConfig;
use crate::dynamixel::{BusConfig, DynamixelBus};
use crate::robot::Calibration;

impl Daemon {
    /// Starts on the simulated DyRET (physics world) at `speed`; `signals` are the process's
    /// flags (an `Arc<AtomicBool>` is the SIGUSR1 e-stop flag alone).
    ///
    /// # Errors
    /// A start-up failure.
    pub fn start_sim(
        config: DaemonConfig,
        calibration: Calibration,
        speed: SimSpeed,
        signals: impl Into<Signals>,
    ) -> Result<Self, DaemonError> {
        Self::start_sim_with(config, calibration, speed, signals, |_| Ok(()))
    }

    /// As [`start_sim`](Self::start_sim), with `prepare` run on the simulated robot before
    /// start-up (fault injection: a servo silent from the start, …).
    ///
    /// # Errors
    /// `prepare`'s error, or a start-up failure.
    pub fn start_sim_with(
        config: DaemonConfig,
        calibration: Calibration,
        speed: SimSpeed,
        signals: impl Into<Signals>,
        prepare: impl FnOnce(&SimRobot) -> Result<(), String>,
    ) -> Result<Self, DaemonError> {
        let plant = PhysicsPlant::dyret(WorldConfig::default())
            .map_err(|e| DaemonError::Sim(e.to_string()))?;
        let (robot, mti) =
            SimRobot::dyret_with_mti(plant, SimConfig::default(), MtiConfig::default());
        prepare(&robot).map_err(DaemonError::Sim)?;
        let p = parts("sim", &config, signals.into());
        let (ready_tx, ready) = sync_channel(1);
        let r = robot.clone();
        let Parts {
            shared,
            events,
            commands,
            service,
        } = p;
        let shared2 = shared.clone();
        let thread = std::thread::Builder::new()
            .name("dyret-control".into())
            .spawn(move || {
                let bus = DynamixelBus::new(r.servo_port(), BusConfig::default());
                let imu_port = r.imu_port();
                let imu_options = imu_options(&config);
                let imu_config = config.clone();
                let period = config.control.period();
                let truth_robot = r.clone();
                let truth: GroundTruth = Box::new(move || {
                    truth_robot
                        .with_plant_as::<PhysicsPlant, _>(|p| p.ground_truth())
                        .map(|g| [g.position_m[0], g.position_m[1], g.position_m[2]])
                });
                let reset_robot = r.clone();
                let world_reset: WorldReset = Box::new(move |joints_rad| {
                    reset_robot.with_plant_as::<PhysicsPlant, _>(|p| {
                        p.reset_to(&StartPose {
                            joints_rad: *joints_rad,
                            tilt_rad: [0.0; 2],
                        });
                    });
                });
                let clock_robot = r.clone();
                let wait_robot = r.clone();
                start_and_run(
                    bus,
                    move || {
                        open_mti(imu_port, None, imu_options, &imu_config).map_err(|e| {
                            let problem = imu_problem(&imu_config, &e);
                            ("the simulated IMU line".to_owned(), problem)
                        })
                    },
                    config,
                    calibration,
                    move || LoopClock::sim(clock_robot, period, speed),
                    &mut |d| wait_robot.advance_by(d),
                    "sim",
                    shared2,
                    events,
                    commands,
                    Some(truth),
                    Some(world_reset),
                    ready_tx,
                );
            })
            .map_err(|_| DaemonError::Thread)?;
        Self::finish(service, shared, thread, ready, Some((robot, mti)))
    }

    /// The simulated robot, on the sim.
    pub fn sim_robot(&self) -> Option<&SimRobot> {
        self.sim.as_ref().map(|(r, _)| r)
    }

    /// The simulated IMU, on the sim.
    pub fn sim_imu(&self) -> Option<&MtiHandle> {
        self.sim.as_ref().map(|(_, m)| m)
    }
}
