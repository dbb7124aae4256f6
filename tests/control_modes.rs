//! The control loop's transitions, every mode × every command and every fault, tick by tick:
//! the robot's own loop over the emulated devices on the kinematic plant (no physics), stepped
//! by the test on simulated time (no threads), with faults injected at simulated times.

use std::sync::atomic::Ordering;
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::Arc;
use std::time::Duration;

use dyret::config::DaemonConfig;
use dyret::daemon::api::{ErrorKind, Event, FaultKind, RobotState};
use dyret::daemon::control_loop::{
    command_channel, Command, CommandSender, ControlLoop, Envelope, Shared, SimSpeed,
};
use dyret::daemon::run::{loop_shared, LoopParts, Signals};
use dyret::daemon::sim_platform::start_sim_loop;
use dyret::gait::{Complexity, Gait, Genotype, LegExtensions};
use dyret::robot::Calibration;
use dyret::supervisor::{EvalFault, EvalSpec};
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
            truth: None,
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

/// The commands of the matrix, each with what it must do in every mode.
#[derive(Debug, Clone, Copy)]
enum Cmd {
    Rest,
    Hold,
    TorqueOn,
    TorqueOff,
    Walk,
    Stop,
    SetLegLengths,
    Prepare,
    Run,
    CoolDown,
    RestartServos,
    Rehome,
    RebootServos,
}

const CMDS: [Cmd; 13] = [
    Cmd::Rest,
    Cmd::Hold,
    Cmd::TorqueOn,
    Cmd::TorqueOff,
    Cmd::Walk,
    Cmd::Stop,
    Cmd::SetLegLengths,
    Cmd::Prepare,
    Cmd::Run,
    Cmd::CoolDown,
    Cmd::RestartServos,
    Cmd::Rehome,
    Cmd::RebootServos,
];

/// What a command must do: accepted or refused (and how), the state after its tick, and for a
/// job refused at once, its fault.
#[derive(Debug, PartialEq)]
struct Outcome {
    refused: Option<ErrorKind>,
    state: RobotState,
    job: Option<JobEnd>,
}

#[derive(Debug, PartialEq, Clone, Copy)]
enum JobEnd {
    /// Still running after the command's tick.
    Running,
    /// Ended at once with a fault of this shape.
    EStop,
    Overheated,
    Other,
    Ok,
}

fn job_end(r: Option<Result<(), EvalFault>>) -> JobEnd {
    match r {
        None => JobEnd::Running,
        Some(Ok(())) => JobEnd::Ok,
        Some(Err(EvalFault::EStop)) => JobEnd::EStop,
        Some(Err(EvalFault::Overheated { .. })) => JobEnd::Overheated,
        Some(Err(_)) => JobEnd::Other,
    }
}

/// The table: what `cmd` does in `mode`.
fn expected(mode: Mode, cmd: Cmd) -> Outcome {
    use RobotState as S;
    let same = mode.state();
    let ok = |state| Outcome {
        refused: None,
        state,
        job: None,
    };
    let refused = |kind| Outcome {
        refused: Some(kind),
        state: same,
        job: None,
    };
    let job = |state, end| Outcome {
        refused: None,
        state,
        job: Some(end),
    };
    match (cmd, mode) {
        (Cmd::Rest | Cmd::Hold | Cmd::TorqueOn, Mode::CoolingDown) => {
            refused(ErrorKind::NotAllowed)
        }
        (Cmd::Rest, _) => ok(S::Resting),
        (Cmd::Hold | Cmd::TorqueOn, _) => ok(S::Holding),
        (Cmd::TorqueOff, Mode::CoolingDown | Mode::Estopped) => ok(same),
        (Cmd::TorqueOff, _) => ok(S::Idle),
        (Cmd::Walk, Mode::Resting | Mode::Holding) => ok(S::Walking),
        (Cmd::Walk, _) => refused(ErrorKind::NotAllowed),
        (Cmd::Stop, Mode::Walking) => ok(S::Holding),
        (Cmd::Stop, _) => ok(same),
        (Cmd::SetLegLengths, Mode::Idle | Mode::Resting | Mode::Holding) => ok(same),
        (Cmd::SetLegLengths, _) => refused(ErrorKind::NotAllowed),
        (Cmd::Prepare, Mode::Estopped) => job(same, JobEnd::EStop),
        (Cmd::Prepare, Mode::CoolingDown) => job(same, JobEnd::Overheated),
        (Cmd::Prepare, Mode::Walking) => job(same, JobEnd::Other),
        (Cmd::Prepare, _) => job(S::Holding, JobEnd::Running),
        (Cmd::Run, Mode::Estopped) => job(same, JobEnd::EStop),
        (Cmd::Run, Mode::Resting | Mode::Holding) => job(S::Walking, JobEnd::Running),
        (Cmd::Run, _) => job(same, JobEnd::Other),
        (Cmd::CoolDown, Mode::Estopped) => job(same, JobEnd::EStop),
        (Cmd::CoolDown, Mode::CoolingDown) => job(same, JobEnd::Running),
        // Cool already: the cool-down ends in its own tick.
        (Cmd::CoolDown, _) => job(S::Idle, JobEnd::Ok),
        (Cmd::RestartServos, Mode::Estopped) => job(same, JobEnd::EStop),
        (Cmd::RestartServos, _) => job(S::Idle, JobEnd::Running),
        (Cmd::Rehome, Mode::Estopped) => job(same, JobEnd::EStop),
        (Cmd::Rehome, Mode::Walking) => job(same, JobEnd::Other),
        (Cmd::Rehome, _) => job(same, JobEnd::Running),
        // The overheated servo latched its own overheating alert: that one is rebooted.
        (Cmd::RebootServos, Mode::CoolingDown) => ok(same),
        (Cmd::RebootServos, _) => refused(ErrorKind::NotAllowed),
    }
}

fn run(rig: &mut Rig, cmd: Cmd) -> Outcome {
    let (done, rx) = sync_channel(1);
    let (eval_done, eval_rx) = sync_channel(1);
    let mut job: Option<Receiver<Result<(), EvalFault>>> = None;
    let command = match cmd {
        Cmd::Rest => Command::Rest,
        Cmd::Hold => Command::Hold(dyret::daemon::control_loop::rest_pose_rad()),
        Cmd::TorqueOn => Command::Torque(true),
        Cmd::TorqueOff => Command::Torque(false),
        Cmd::Walk => Command::Walk {
            gait: Box::new(gait()),
            complexity: 0.0,
            duration_s: 60.0,
        },
        Cmd::Stop => Command::Stop,
        Cmd::SetLegLengths => Command::SetLegLengths([10.0; 8]),
        Cmd::Prepare => {
            job = Some(rx);
            Command::PrepareEvaluation {
                gait: Box::new(gait()),
                lengths_mm: None,
                done,
            }
        }
        Cmd::Run => Command::RunEvaluation {
            gait: Box::new(gait()),
            spec: EvalSpec::default(),
            stop_at_distance: false,
            complexity: 0.3,
            evaluation_seed: 0,
            label: "test".into(),
            done: eval_done,
        },
        Cmd::CoolDown => {
            job = Some(rx);
            Command::CoolDown { done }
        }
        Cmd::RestartServos => {
            job = Some(rx);
            Command::RestartServos { done }
        }
        Cmd::Rehome => {
            job = Some(rx);
            Command::RehomeActuators { done }
        }
        Cmd::RebootServos => Command::RebootServos,
    };
    let ack = rig.command(command);
    let job = match (cmd, job) {
        (Cmd::Run, _) => Some(job_end(eval_rx.try_recv().ok().map(|r| r.map(|_| ())))),
        // Homed actuators finish homing at the board's first status read, which may fall in
        // the command's own tick: started either way.
        (Cmd::Rehome, Some(rx)) => Some(match job_end(rx.try_recv().ok()) {
            JobEnd::Ok => JobEnd::Running,
            other => other,
        }),
        (_, Some(rx)) => Some(job_end(rx.try_recv().ok())),
        _ => None,
    };
    Outcome {
        refused: ack.err().map(|e| e.kind),
        state: rig.state(),
        job,
    }
}

fn the_commands_in(mode: Mode) {
    for cmd in CMDS {
        let mut rig = Rig::new();
        rig.enter(mode);
        let got = run(&mut rig, cmd);
        assert_eq!(got, expected(mode, cmd), "{cmd:?} in {mode:?}");
        // Whatever it did, the loop goes on, and an e-stop still works.
        rig.steps(5);
        rig.shared.estop.store(true, Ordering::SeqCst);
        rig.steps(1);
        assert_eq!(
            rig.state(),
            RobotState::Estopped,
            "e-stop after {cmd:?} in {mode:?}"
        );
    }
}

#[test]
fn every_command_in_every_mode() {
    for mode in MODES {
        the_commands_in(mode);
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

/// What a fault does to `mode`: the state after it.
fn after_fault(mode: Mode, cause: Cause) -> RobotState {
    use RobotState as S;
    match (cause, mode) {
        // Torque is off and stays off; the latch or the cool-down stays.
        (Cause::Fall, Mode::CoolingDown | Mode::Estopped) => mode.state(),
        (Cause::Fall, _) => S::Faulted,
        (Cause::Overheating, Mode::Estopped) => S::Estopped,
        (Cause::Overheating, _) => S::CoolingDown,
        // The rest hold a torque-on mode and leave a torque-off one as it is.
        (_, m) if m.torque_on() => S::Holding,
        (_, m) => m.state(),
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
        assert_eq!(
            rig.state(),
            after_fault(mode, cause),
            "{cause:?} in {mode:?}"
        );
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
