//! The control loop over the emulated devices on the kinematic plant (no physics), stepped by
//! the test on simulated time (no threads), with faults injected into the devices at simulated
//! times: every device fault in every mode reaches the core through the bytes on the bus, and a
//! fault at a simulated time hits the same tick on every run. The core's transition tables
//! (every mode × every command and fault) are its own unit tests, with no devices at all.

use std::sync::atomic::Ordering;
use std::sync::mpsc::sync_channel;
use std::sync::Arc;
use std::time::Duration;

use dyret::config::DaemonConfig;
use dyret::daemon::api::{Event, FaultKind, RobotState};
use dyret::daemon::control_loop::{
    command_channel, Command, CommandSender, ControlLoop, Envelope, Shared, SimSpeed,
};
use dyret::daemon::run::{loop_shared, LoopParts, Signals};
use dyret::daemon::sim_platform::start_sim_loop;
use dyret::gait::{Complexity, Gait, Genotype, LegExtensions};
use dyret::robot::Calibration;
use dyret::supervisor::EvalSpec;
use dyret_sim::devices::mti::MtiHandle;
use dyret_sim::plant::SimplePlant;
use dyret_sim::{Fault, SimConfig, SimPort, SimRobot};
use tokio::sync::broadcast;

/// The modes a test can put the loop in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    Idle,
    Resting,
    Holding,
    Walking,
    CoolingDown,
    Estopped,
    Faulted,
}

const MODES: [Mode; 7] = [
    Mode::Idle,
    Mode::Resting,
    Mode::Holding,
    Mode::Walking,
    Mode::CoolingDown,
    Mode::Estopped,
    Mode::Faulted,
];

impl Mode {
    fn state(self) -> RobotState {
        match self {
            Mode::Idle => RobotState::Idle,
            Mode::Resting => RobotState::Resting,
            Mode::Holding => RobotState::Holding,
            Mode::Walking => RobotState::Walking,
            Mode::CoolingDown => RobotState::CoolingDown,
            Mode::Estopped => RobotState::Estopped,
            Mode::Faulted => RobotState::Faulted,
        }
    }

    fn torque_on(self) -> bool {
        matches!(self, Mode::Resting | Mode::Holding | Mode::Walking)
    }
}

/// The loop on the kinematic DyRET, with its command channel, events and shared flags.
struct Rig {
    robot: SimRobot,
    _mti: MtiHandle,
    control: ControlLoop<SimPort, SimPort>,
    commands: CommandSender,
    shared: Arc<Shared>,
    events: broadcast::Receiver<Event>,
}

fn gait() -> Gait {
    Gait::new(
        &Genotype::uniform(0.5).unwrap(),
        Complexity::new(0.0).unwrap(),
        LegExtensions::default(),
    )
}

impl Rig {
    fn new() -> Self {
        let (robot, mti) = SimRobot::dyret_with_mti(
            SimplePlant::new(),
            SimConfig::default(),
            dyret_sim::devices::mti::MtiConfig::default(),
        );
        let config = DaemonConfig::default();
        let (commands, rx) = command_channel();
        let (events_tx, events) = broadcast::channel(1024);
        let shared = loop_shared("sim", &config, Signals::default());
        let parts = LoopParts {
            backend: "sim",
            shared: shared.clone(),
            events: events_tx,
            commands: rx,
            position: None,
            world_reset: None,
        };
        let control = start_sim_loop(&robot, config, Calibration::nominal(), SimSpeed::Max, parts)
            .expect("start-up");
        let mut rig = Self {
            robot,
            _mti: mti,
            control,
            commands,
            shared,
            events,
        };
        rig.steps(2);
        assert_eq!(rig.state(), RobotState::Resting);
        rig
    }

    fn step(&mut self) -> bool {
        self.control.step()
    }

    fn steps(&mut self, n: usize) {
        for _ in 0..n {
            assert!(self.step(), "the loop ended");
        }
    }

    fn state(&self) -> RobotState {
        self.control.status().state
    }

    fn state_torque_on(&self) -> bool {
        MODES
            .iter()
            .any(|m| m.state() == self.state() && m.torque_on())
    }

    /// Sends `command`, runs the tick that takes it and returns its acknowledgement.
    fn command(&mut self, command: Command) -> Result<u64, dyret::daemon::api::ApiError> {
        let (ack, acked) = sync_channel(1);
        self.commands
            .try_send(Envelope { command, ack })
            .expect("queue");
        self.step();
        acked.try_recv().expect("acknowledged in the tick")
    }

    fn plant(&self, f: impl FnOnce(&mut SimplePlant)) {
        self.robot.with_plant_as::<SimplePlant, _>(f).unwrap();
    }

    /// `s` seconds of simulated time from now.
    fn in_s(&self, s: f64) -> dyret_sim::clock::SimTime {
        self.robot.now().after(Duration::from_secs_f64(s))
    }

    /// Puts the loop in `mode`.
    fn enter(&mut self, mode: Mode) {
        match mode {
            Mode::Resting => {}
            Mode::Idle => {
                self.command(Command::Torque(false)).unwrap();
            }
            Mode::Holding => {
                self.command(Command::Torque(true)).unwrap();
            }
            Mode::Walking => {
                self.command(Command::Walk {
                    gait: Box::new(gait()),
                    complexity: 0.0,
                    duration_s: 60.0,
                })
                .unwrap();
            }
            Mode::CoolingDown => {
                // Hot enough to stay hot for the test's ticks.
                self.plant(|p| p.set_temperature(4, 90.0));
                self.steps(2);
            }
            Mode::Estopped => {
                self.shared.estop.store(true, Ordering::SeqCst);
                self.steps(1);
            }
            Mode::Faulted => {
                self.plant(|p| p.tip(1.3));
                self.steps(3);
                // Stood up again: the mode stays until the operator acts.
                self.plant(|p| p.tip(0.0));
                self.steps(3);
            }
        }
        self.steps(1);
        assert_eq!(self.state(), mode.state(), "entering {mode:?}");
        while self.events.try_recv().is_ok() {}
    }

    /// The safety faults reported since the last call.
    fn faults(&mut self) -> Vec<FaultKind> {
        let mut out = Vec::new();
        while let Ok(e) = self.events.try_recv() {
            if let Event::Fault {
                fault,
                cause: Some(c),
                ..
            } = e
            {
                assert_eq!(c.kind(), fault, "the cause is the fault's class");
                out.push(fault);
            }
        }
        out
    }
}

impl Drop for Rig {
    /// The test is done with the loop: not an abnormal end.
    fn drop(&mut self) {
        self.control.release();
    }
}

/// The faults of the matrix and how to cause them.
#[derive(Debug, Clone, Copy)]
enum Cause {
    Fall,
    Overheating,
    SilentServo,
    StalledImu,
    HardwareAlert,
    LowVoltage,
}

const CAUSES: [Cause; 6] = [
    Cause::Fall,
    Cause::Overheating,
    Cause::SilentServo,
    Cause::StalledImu,
    Cause::HardwareAlert,
    Cause::LowVoltage,
];

impl Cause {
    fn kind(self) -> FaultKind {
        match self {
            Cause::Fall => FaultKind::Fall,
            Cause::Overheating => FaultKind::Overheated,
            Cause::SilentServo => FaultKind::Communication,
            Cause::StalledImu => FaultKind::ImuStale,
            Cause::HardwareAlert => FaultKind::HardwareAlert,
            Cause::LowVoltage => FaultKind::Voltage,
        }
    }

    /// Injects it 0.1 s of simulated time from now.
    fn inject(self, rig: &Rig) {
        let at = rig.in_s(0.1);
        let fault = match self {
            Cause::Fall | Cause::LowVoltage => {
                // Plant hooks, at once (the rig's next ticks are all simulated time).
                rig.plant(|p| match self {
                    Cause::Fall => p.tip(1.3),
                    _ => p.supply_voltage_v = 9.0,
                });
                return;
            }
            Cause::Overheating => Fault::Overheat {
                joint: 7,
                temperature_c: 90.0,
            },
            Cause::SilentServo => Fault::Silence {
                id: 7,
                silent: true,
            },
            Cause::StalledImu => Fault::StallImu {
                duration: Duration::from_secs(2),
            },
            Cause::HardwareAlert => Fault::HardwareAlert { id: 7, bits: 0x01 },
        };
        rig.robot.inject_at(at, fault).unwrap();
    }
}

fn the_faults_in(mode: Mode) {
    for cause in CAUSES {
        // Cooling down from an overheating, whose servo also latched its own overheating
        // alert: those faults are active already.
        let already = matches!(
            (mode, cause),
            (Mode::CoolingDown, Cause::Overheating | Cause::HardwareAlert)
        );
        let mut rig = Rig::new();
        rig.enter(mode);
        cause.inject(&rig);
        // 0.1 s to the fault, then the rules' own delays (five failed ticks, the IMU's 100 ms).
        rig.steps(40);
        // What the core makes of it, mode by mode, is its own unit tests' table; here: the
        // devices' fault reached it, and a fall or overheating turned torque off on the wire.
        if matches!(cause, Cause::Fall | Cause::Overheating) {
            assert!(
                !rig.state_torque_on(),
                "{cause:?} in {mode:?}: {:?}",
                rig.state()
            );
            // (An overheated servo latched its alert and may not answer the read.)
            let torque = rig.control.robot_mut().torque_enabled().expect("read back");
            assert!(
                torque.iter().all(|t| *t != Some(true)),
                "{cause:?} in {mode:?}: torque {torque:?}"
            );
        }
        let faults = rig.faults();
        if already {
            assert!(!faults.contains(&cause.kind()), "{faults:?}");
        } else {
            assert!(
                faults.contains(&cause.kind()),
                "{cause:?} in {mode:?}: reported {faults:?}"
            );
        }
        // A walk is refused while the fault is active.
        assert!(
            rig.command(Command::Walk {
                gait: Box::new(gait()),
                complexity: 0.0,
                duration_s: 1.0,
            })
            .is_err(),
            "walk after {cause:?} in {mode:?}"
        );
    }
}

#[test]
fn every_fault_in_every_mode() {
    for mode in MODES {
        the_faults_in(mode);
    }
}

/// The same fault at the same simulated time stops a walk at the same tick, run after run.
#[test]
fn a_fault_at_a_simulated_time_hits_the_same_tick() {
    let at_tick = || {
        let mut rig = Rig::new();
        rig.enter(Mode::Walking);
        rig.robot
            .inject_at(
                rig.in_s(0.737),
                Fault::Overheat {
                    joint: 2,
                    temperature_c: 80.0,
                },
            )
            .unwrap();
        for _ in 0..200 {
            rig.steps(1);
            if rig.state() != RobotState::Walking {
                return rig.control.tick_no();
            }
        }
        panic!("the fault did not stop the walk");
    };
    let first = at_tick();
    for _ in 0..3 {
        assert_eq!(at_tick(), first);
    }
}

#[test]
fn an_evaluation_reports_its_gait_complexity_in_the_status() {
    let mut rig = Rig::new();
    let (done, _rx) = sync_channel(1);
    rig.command(Command::RunEvaluation {
        gait: Box::new(gait()),
        spec: EvalSpec::default(),
        stop_at_distance: false,
        complexity: 0.3,
        evaluation_seed: 0,
        label: "test".into(),
        done,
    })
    .expect("accepted");
    // Past the status's publishing period.
    rig.steps(10);
    let walk = rig.control.status().walk.expect("walking");
    assert_eq!(walk.complexity, 0.3);
}
