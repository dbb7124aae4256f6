//! [`SimEvaluator`]: the supervisor's [`Evaluator`] on the simulated DyRET, in this process —
//! the robot's own start-up, control loop, safety rules and evaluation jobs
//! ([`LoopEvaluator`]), on the emulated devices of a physics world, with the loop stepped on
//! simulated time while the evaluator waits ([`SteppedLoop`]). The daemon on the simulator
//! runs the same loop on its own thread; nothing here is particular to this process but who
//! steps the loop.
//!
//! - **Bring-up** (once, [`SimEvaluator::new`]): the daemon's start-up with the daemon's
//!   default configuration (or the one given): ping and check every servo and the actuator
//!   board, configure them, home the actuators, the MTi-30 into measurement, slowly to the rest
//!   pose.
//! - **Prepare**: the loop's preparation job: leg lengths of the genotype (with morphology),
//!   torque on, hold the gait's start pose.
//! - **Evaluate**: the loop's evaluation job: the world reset canonically at the start pose
//!   (pose, rebuilt physics, servos at ambient temperature — what the operator's reset is on
//!   the simulator), hold it while it settles, walk until the ground truth says the distance
//!   is walked or the timeout; the samples carry the ground-truth forward/lateral position.
//!   A safety fault (a fall, a silent servo, …) is the evaluation's [`EvalFault`], as on the
//!   robot.
//!
//! Because every evaluation starts from the canonical reset, without morphology an evaluation
//! that follows clean ones depends on its genotype alone: a resumed experiment ends as an
//! uninterrupted one, and [`ParallelSimEvaluator`](super::parallel_evaluator) may hand any
//! evaluation to any of its robots (it replaces a robot after a fault, which may leave state the
//! reset does not undo, such as a servo's latched alert).

use std::sync::atomic::AtomicBool;
use std::sync::mpsc::Receiver;
use std::sync::Arc;

use dyret_sim::devices::mti::MtiHandle;
use dyret_sim::world::WorldConfig;
use dyret_sim::{SimPort, SimRobot};

use crate::config::DaemonConfig;
use crate::daemon::control_loop::{command_channel, ControlLoop, SimSpeed};
use crate::daemon::evaluator::{EvaluationSettings, LoopEvaluator, SteppedLoop};
use crate::daemon::run::{loop_shared, LoopParts, Signals};
use crate::daemon::sim_platform::{
    build_sim_robot, ground_truth_of, start_sim_loop, world_reset_of, EvaluationFaults,
};
use crate::daemon::startup::StartupError;
use crate::gait::{Complexity, Gait, GaitError};
use crate::robot::Calibration;
use crate::supervisor::{
    EvalFault, EvalSpec, EvaluationOutcome, Evaluator, ExperimentConfig, Terrain,
};

/// How the simulated evaluations run.
#[derive(Debug, Clone)]
pub struct SimEvaluatorConfig {
    /// Gait complexity.
    pub complexity: f64,
    /// Leg lengths from the genotype.
    pub morphology: bool,
    /// The physics world.
    pub world: WorldConfig,
    /// The robot's configuration (control rate, safety limits, servo settings): the daemon's
    /// defaults unless changed.
    pub robot: DaemonConfig,
}

impl SimEvaluatorConfig {
    /// The default world and the daemon's default configuration.
    pub fn new(complexity: f64, morphology: bool) -> Self {
        Self {
            complexity,
            morphology,
            world: WorldConfig::default(),
            robot: DaemonConfig::default(),
        }
    }

    /// The simulated robot of an experiment: its (starting) complexity, morphology, noise
    /// switch and ground; the rest as [`Self::new`].
    pub fn of(config: &ExperimentConfig) -> Self {
        let mut sim = Self::new(config.complexity, config.morphology);
        sim.world.noise = config.sim_noise;
        sim.world.terrain = world_terrain(config.terrain);
        sim
    }
}

/// The physics world's ground for an experiment's terrain.
pub fn world_terrain(terrain: Terrain) -> dyret_sim::world::Terrain {
    use dyret_sim::world::Terrain as World;
    match terrain {
        Terrain::Flat => World::Flat,
        Terrain::Rough { height_mm } => World::Rough {
            height_m: height_mm / 1000.0,
        },
        Terrain::Slope { degrees } => World::Slope {
            angle_rad: degrees.to_radians(),
        },
    }
}

/// Why the simulated robot could not be brought up.
#[derive(Debug, thiserror::Error)]
pub enum BringUpError {
    /// The physics world refused its configuration.
    #[error("physics world: {0}")]
    World(String),
    /// The complexity is not in [0, 1].
    #[error("gait: {0}")]
    Gait(#[from] GaitError),
    /// The robot's start-up refused (a device missing or misbehaving).
    #[error("{0}")]
    Startup(#[from] StartupError),
}

/// The simulated DyRET as the supervisor's robot (see the [module docs](self)).
pub struct SimEvaluator {
    robot: SimRobot,
    _mti: MtiHandle,
    evaluator: LoopEvaluator<SteppedLoop<SimPort, SimPort>>,
    config: SimEvaluatorConfig,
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
        Self::with_robot(config, |_| Ok(()))
    }

    /// As [`new`](Self::new), with `prepare` run on the simulated robot before start-up (fault
    /// injection).
    ///
    /// # Errors
    /// `prepare`'s error (as [`BringUpError::World`]) or a start-up failure.
    pub fn with_robot(
        config: SimEvaluatorConfig,
        prepare: impl FnOnce(&SimRobot) -> Result<(), String>,
    ) -> Result<Self, BringUpError> {
        let complexity = Complexity::new(config.complexity)?;
        let (robot, mti) = build_sim_robot(config.world.clone()).map_err(BringUpError::World)?;
        prepare(&robot).map_err(BringUpError::World)?;
        let robot_config = config.robot.clone();
        let period = robot_config.control.period();
        let (commands_tx, commands) = command_channel();
        // Nobody subscribes to the events of an in-process run: they are dropped.
        let (events, _) = tokio::sync::broadcast::channel(64);
        let parts = LoopParts {
            backend: "sim",
            shared: loop_shared("sim", &robot_config, Signals::default()),
            events,
            commands,
            position: Some(ground_truth_of(&robot)),
            world_reset: Some(world_reset_of(&robot, EvaluationFaults::default())),
        };
        let control = start_sim_loop(
            &robot,
            robot_config,
            Calibration::nominal(),
            SimSpeed::Max,
            parts,
        )?;
        let settings = EvaluationSettings {
            complexity,
            morphology: config.morphology,
            stop_at_distance: true,
            label: "in-process".into(),
        };
        let evaluator = LoopEvaluator::with_driver(
            SteppedLoop::new(control, commands_tx, period),
            settings,
            Arc::new(AtomicBool::new(false)),
        );
        Ok(Self {
            robot,
            _mti: mti,
            evaluator,
            config,
        })
    }

    /// The simulated robot (ground truth, fault injection, the emulated devices).
    pub fn robot(&self) -> &SimRobot {
        &self.robot
    }

    /// The control loop (its status, tick count).
    pub fn control(&self) -> &ControlLoop<SimPort, SimPort> {
        self.evaluator.driver().control()
    }

    /// The control loop, mutable (to step it between evaluations in tests and tools).
    pub fn control_mut(&mut self) -> &mut ControlLoop<SimPort, SimPort> {
        self.evaluator.driver_mut().control_mut()
    }

    /// The loop's driver, to hand it commands and step it (tools that move the robot).
    pub fn driver_mut(&mut self) -> &mut crate::daemon::evaluator::SteppedLoop<SimPort, SimPort> {
        self.evaluator.driver_mut()
    }

    /// Starts the evaluation of `genotype` (after [`Evaluator::prepare`]) without running it:
    /// each [`step`](Self::step) runs one tick of it, and its samples or fault arrive on the
    /// returned channel — for tests that look at every tick. [`Evaluator::evaluate`] is this and
    /// stepping until the answer.
    ///
    /// # Errors
    /// As [`Evaluator::evaluate`].
    pub fn begin_evaluation(
        &mut self,
        genotype: &[f64],
        spec: &EvalSpec,
    ) -> Result<Receiver<Result<crate::daemon::control_loop::EvaluationEnd, EvalFault>>, EvalFault>
    {
        self.evaluator.begin_evaluation(genotype, spec)
    }

    /// Runs one tick of the control loop (false: the loop ended).
    pub fn step(&mut self) -> bool {
        self.control_mut().step()
    }

    /// The configuration.
    pub fn config(&self) -> &SimEvaluatorConfig {
        &self.config
    }

    /// The gait of `genotype` at this evaluator's complexity.
    ///
    /// # Errors
    /// A genotype the gait refuses.
    pub fn gait_of(&mut self, genotype: &[f64]) -> Result<Gait, EvalFault> {
        self.evaluator.gait_of(genotype)
    }
}

impl Evaluator for SimEvaluator {
    fn set_key(&mut self, key: crate::supervisor::EvaluationKey) {
        self.evaluator.set_key(key);
    }

    fn set_complexity(&mut self, complexity: Complexity) {
        self.config.complexity = complexity.value();
        self.evaluator.set_complexity(complexity);
    }

    fn prepare(&mut self, genotype: &[f64], spec: &EvalSpec) -> Result<(), EvalFault> {
        self.evaluator.prepare(genotype, spec)
    }

    fn evaluate(
        &mut self,
        genotype: &[f64],
        spec: &EvalSpec,
    ) -> Result<EvaluationOutcome, EvalFault> {
        self.evaluator.evaluate(genotype, spec)
    }

    fn cool_down(&mut self) -> Result<(), EvalFault> {
        self.evaluator.cool_down()
    }

    fn restart_servos(&mut self) -> Result<(), EvalFault> {
        self.evaluator.restart_servos()
    }

    fn rehome_actuators(&mut self) -> Result<(), EvalFault> {
        self.evaluator.rehome_actuators()
    }
}
