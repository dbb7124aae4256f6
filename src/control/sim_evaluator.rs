//! [`SimEvaluator`]: the supervisor's [`Evaluator`] on the simulated DyRET with the rapier3d
//! physics world, driven through the same bus, IMU driver and [`ControlTick`] as the robot.
//!
//! - **Bring-up** (once, [`SimEvaluator::new`], through the daemon's shared
//!   [`bring_up`](crate::daemon::startup::bring_up)): ping every servo and check its model (MX-64 at
//!   the coxa joints, MX-106 elsewhere) and the actuator board at ID 20; Return Delay 0 and
//!   Status Return Level 1 (reads only) per servo; torque on by one Sync Write to the twelve
//!   servo IDs — not a broadcast Write, which would also land on the actuator board's Channel
//!   Enable registers at the same address; the MTi-30 into measurement. With morphology the
//!   actuators are homed.
//! - **Prepare**: without morphology, a freshly built robot for every evaluation after the first
//!   (so an evaluation's result depends on its genotype alone, not on the servos' heat or the
//!   devices' state left by earlier ones: a resumed experiment ends exactly as an uninterrupted
//!   one). With morphology the robot is kept, as on the real one: its actuators move at 1 mm/s,
//!   so rebuilding and re-extending them would cost far more than the walk. Then the leg lengths
//!   of the genotype (morphology genes, else the defaults — no
//!   actuator move), the gait's start pose (its joint angles at t = 0) commanded, the world reset
//!   to that pose, then [`SimEvaluatorConfig::settle_s`] of holding it.
//! - **Evaluate**: the gait at [`SimEvaluatorConfig::period`] (100 Hz) until the ground truth says
//!   the trunk went `distance_m` forward (world +y, the way the start pose faces) or
//!   `timeout_s` passed; each sample carries the ground-truth forward/lateral position; the fall
//!   flag is the world's fall latch (or the IMU tilt check).

use std::time::Duration;

use dyret_sim::devices::mti::{MtiConfig, MtiHandle};
use dyret_sim::world::{PhysicsPlant, StartPose, WorldConfig, WorldError};
use dyret_sim::{SimConfig, SimPort, SimRobot};

use super::{Clock, ControlError, ControlTick, SafetyLimits, SimClock};
use crate::actuators::{ActuatorBoard, ActuatorError};
use crate::daemon::startup::{bring_up, StartupError, StartupOptions};
use crate::dynamixel::{BusConfig, BusError, DeviceModel, DynamixelBus};
use crate::gait::{Complexity, Gait, GaitError, Genotype, LegExtensions};
use crate::imu::{ImuError, Mti30, MtiOptions};
use crate::robot::{Calibration, Joint, JOINT_COUNT};
use crate::supervisor::{EvalFault, EvalSpec, EvaluationOutcome, Evaluator};

/// How the simulated evaluations run.
#[derive(Debug, Clone)]
pub struct SimEvaluatorConfig {
    /// Gait complexity.
    pub complexity: f64,
    /// The physics world.
    pub world: WorldConfig,
    /// Control period (10 ms = 100 Hz).
    pub period: Duration,
    /// Time holding the start pose after a reset, s.
    pub settle_s: f64,
    /// Safety thresholds.
    pub safety: SafetyLimits,
    /// Home the actuators at bring-up (needed to set leg lengths).
    pub morphology: bool,
}

impl SimEvaluatorConfig {
    /// 100 Hz, 0.5 s settle, the default world and safety limits.
    pub fn new(complexity: f64, morphology: bool) -> Self {
        Self {
            complexity,
            world: WorldConfig::default(),
            period: Duration::from_millis(10),
            settle_s: 0.5,
            safety: SafetyLimits::default(),
            morphology,
        }
    }
}

/// Why the simulated robot could not be brought up.
#[derive(Debug, thiserror::Error)]
pub enum BringUpError {
    /// The physics world refused its configuration.
    #[error("physics world: {0}")]
    World(#[from] WorldError),
    /// The complexity is not in [0, 1].
    #[error("gait: {0}")]
    Gait(#[from] GaitError),
    /// A servo did not answer or the bus failed.
    #[error("servo {id}: {source}")]
    Servo {
        /// Servo ID.
        id: u8,
        /// The bus error.
        source: BusError,
    },
    /// A servo of the wrong model answered.
    #[error("servo {id}: expected {expected:?}, found {found:?}")]
    WrongModel {
        /// Servo ID.
        id: u8,
        /// The model the calibration expects.
        expected: DeviceModel,
        /// What answered.
        found: DeviceModel,
    },
    /// Torque on failed.
    #[error("torque on: {0}")]
    Bus(#[from] BusError),
    /// The actuator board.
    #[error("actuator board: {0}")]
    Actuators(#[from] ActuatorError),
    /// The actuators did not finish homing.
    #[error("actuators still homing after {0} s")]
    HomingTimeout(f64),
    /// The IMU.
    #[error("IMU: {0}")]
    Imu(#[from] ImuError),
    /// The shared start-up ([`crate::daemon::startup`]) refused.
    #[error("{0}")]
    Startup(#[from] StartupError),
}

/// The simulated DyRET as the supervisor's robot (see the [module docs](self)).
pub struct SimEvaluator {
    robot: SimRobot,
    _mti: MtiHandle,
    tick: ControlTick<SimPort, SimPort>,
    board: ActuatorBoard,
    config: SimEvaluatorConfig,
    complexity: Complexity,
    gait: Option<Gait>,
    /// Whether the robot has walked since it was built.
    used: bool,
}

impl std::fmt::Debug for SimEvaluator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimEvaluator")
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

impl SimEvaluator {
    /// Builds the simulated robot on the physics world and brings it up.
    ///
    /// # Errors
    /// Any device missing or misbehaving, as a [`BringUpError`].
    pub fn new(config: SimEvaluatorConfig) -> Result<Self, BringUpError> {
        let complexity = Complexity::new(config.complexity)?;
        let plant = PhysicsPlant::dyret(config.world.clone())?;
        let (robot, mti) =
            SimRobot::dyret_with_mti(plant, SimConfig::default(), MtiConfig::default());
        let calibration = Calibration::nominal();
        let bus = DynamixelBus::new(robot.servo_port(), BusConfig::default());
        let options = StartupOptions {
            board_id: crate::robot::BOARD_ID,
            attempts: 1,
            home_actuators: config.morphology,
            ..StartupOptions::default()
        };
        let imu_port = robot.imu_port();
        let devices = bring_up(
            bus,
            || {
                Mti30::open(imu_port, None, MtiOptions::default())
                    .map_err(|e| ("simulated IMU line".to_owned(), e))
            },
            &calibration,
            &options,
            &mut |d| robot.advance_by(d),
        )?;
        let tick = ControlTick::new(devices.bus, devices.imu, calibration, config.safety);
        let evaluator = Self {
            robot,
            _mti: mti,
            tick,
            board: devices.board,
            config,
            complexity,
            gait: None,
            used: false,
        };
        Ok(evaluator)
    }

    /// The simulated robot (ground truth, fault injection, the emulated devices).
    pub fn robot(&self) -> &SimRobot {
        &self.robot
    }

    /// The control tick (its bus, IMU and calibration).
    pub fn tick(&self) -> &ControlTick<SimPort, SimPort> {
        &self.tick
    }

    /// The control tick, mutable (to drive it tick by tick in tests and tools).
    pub fn tick_mut(&mut self) -> &mut ControlTick<SimPort, SimPort> {
        &mut self.tick
    }

    /// The control period.
    pub fn period(&self) -> Duration {
        self.config.period
    }

    /// Moves the actuators to `ext` (all legs) and waits until they stop.
    fn set_extensions(&mut self, ext: LegExtensions) -> Result<(), EvalFault> {
        let comm = |e: ActuatorError| EvalFault::CommFailure {
            detail: format!("actuator board: {e}"),
        };
        let lengths = ext.channel_lengths_mm();
        self.board
            .set_lengths_mm(&mut self.tick.bus, &lengths)
            .map_err(comm)?;
        let mut waited_s = 0.0;
        loop {
            let status = self.board.read_status(&mut self.tick.bus).map_err(comm)?;
            if let Some(c) = status.stuck().iter().next() {
                return Err(EvalFault::StuckActuator {
                    actuator: c.index() as u8,
                });
            }
            if status.moving().is_empty() {
                return Ok(());
            }
            // The longest stroke (95 mm) at the actuators' 1 mm/s, with a margin.
            if waited_s > 120.0 {
                return Err(EvalFault::Other {
                    detail: "actuators still moving after 120 s".into(),
                });
            }
            self.robot.advance_by(Duration::from_millis(50));
            waited_s += 0.05;
            let _ = self.tick.drain_imu();
        }
    }

    /// The gait of `genotype` at this evaluator's complexity.
    ///
    /// # Errors
    /// A genotype the gait refuses.
    pub fn gait_of(&self, genotype: &[f64]) -> Result<Gait, EvalFault> {
        let g = Genotype::from_slice(genotype).map_err(|e| EvalFault::Other {
            detail: format!("genotype: {e}"),
        })?;
        Ok(Gait::new(&g, self.complexity, LegExtensions::default()))
    }
}

impl Evaluator for SimEvaluator {
    fn prepare(&mut self, genotype: &[f64], _spec: &EvalSpec) -> Result<(), EvalFault> {
        let gait = self.gait_of(genotype)?;
        if self.used && !self.config.morphology {
            // A fresh robot per evaluation (bring-up costs a few ms): servo temperatures, the
            // IMU's noise and every device's state start the same, so the fitness depends on
            // the genotype alone and a resumed experiment ends as an uninterrupted one.
            *self = Self::new(self.config.clone()).map_err(|e| EvalFault::CommFailure {
                detail: format!("bringing up the simulated robot: {e}"),
            })?;
        }
        if self.config.morphology {
            self.set_extensions(gait.extensions())?;
        }
        // The start pose: the gait at t = 0, commanded first so the servos hold it after the
        // reset, clamped to the calibrated limits as every goal is.
        let mut targets = crate::gait::JointTargets::default();
        gait.targets(0.0, &mut targets);
        let cal = self.tick.calibration();
        let mut start = [0.0; JOINT_COUNT];
        for (i, q) in start.iter_mut().enumerate() {
            let joint = Joint::ALL[i];
            let goal = cal
                .rad_to_ticks(joint, targets.joints_rad[i])
                .map_err(|e| EvalFault::Other {
                    detail: e.to_string(),
                })?;
            *q = cal.ticks_to_rad(joint, goal.ticks);
        }
        self.tick
            .write_goals(&start)
            .map_err(|e| e.to_eval_fault())?;
        self.robot.with_plant_as::<PhysicsPlant, _>(|p| {
            p.reset_to(&StartPose {
                joints_rad: start,
                tilt_rad: [0.0; 2],
            });
        });
        let _ = self.tick.drain_imu();
        // Hold the start pose (the gait frozen at t = 0) while the robot settles.
        let mut clock = SimClock::new(self.robot.clone(), self.config.period);
        let ticks = (self.config.settle_s / self.config.period.as_secs_f64()).round() as u64;
        for _ in 0..ticks {
            clock.wait_next_tick();
            match self.tick.run(0.0, &gait) {
                // A fall while settling is seen by the evaluation (the latch stays set).
                Ok(_) | Err(ControlError::Fell { .. }) => {}
                Err(e) => return Err(e.to_eval_fault()),
            }
        }
        self.gait = Some(gait);
        Ok(())
    }

    fn evaluate(
        &mut self,
        genotype: &[f64],
        spec: &EvalSpec,
    ) -> Result<EvaluationOutcome, EvalFault> {
        let gait = match self.gait.take() {
            Some(g) => g,
            None => self.gait_of(genotype)?,
        };
        let truth = |robot: &SimRobot| {
            robot
                .with_plant_as::<PhysicsPlant, _>(|p| p.ground_truth())
                .ok_or_else(|| EvalFault::PositionUnavailable {
                    reason: "the simulated robot has no physics world".into(),
                })
        };
        self.used = true;
        let start = truth(&self.robot)?;
        let period_s = self.config.period.as_secs_f64();
        let max_ticks = (spec.timeout_s / period_s).ceil() as usize;
        let mut samples = Vec::with_capacity(max_ticks + 1);
        let mut clock = SimClock::new(self.robot.clone(), self.config.period);
        let mut fell = false;
        for _ in 0..=max_ticks {
            let t_s = clock.wait_next_tick();
            let gt = truth(&self.robot)?;
            let forward_m = gt.position_m[1] - start.position_m[1];
            let lateral_m = gt.position_m[0] - start.position_m[0];
            match self.tick.run(t_s, &gait) {
                Ok(mut record) => {
                    record.forward_m = Some(forward_m);
                    record.lateral_m = Some(lateral_m);
                    samples.push(record);
                }
                Err(ControlError::Fell { .. }) => {
                    fell = true;
                    break;
                }
                Err(e) => return Err(e.to_eval_fault()),
            }
            if gt.fallen {
                fell = true;
                break;
            }
            if forward_m >= spec.distance_m || t_s >= spec.timeout_s {
                break;
            }
        }
        Ok(EvaluationOutcome {
            samples,
            fell,
            phenotype: gait.params().phenotype_json(),
        })
    }
}
