//! Assembling the daemon: start-up on the loop's own thread (the devices never leave it), then
//! the control loop; [`Daemon`] holds the service, the thread and, on the sim, the simulated
//! robot (for ground truth and fault injection in tests).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::sync_channel;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use super::api::{LoopTiming, RobotState, StatusReport};
use super::control_loop::{rest_pose_rad, Command, ControlLoop, LoopClock, Shared, WorldReset};
use super::service::DaemonService;
use super::startup::{self, StartupError, StartupOptions};
use crate::config::{DaemonConfig, ImuBaud};
use crate::dynamixel::{BusConfig, DynamixelBus};
use crate::imu::{serial_baud_switch, Mti30, MtiOptions};
use crate::robot::Calibration;
use crate::transport::serial::SerialTransport;
use crate::transport::Transport;

/// Why the daemon did not start.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    /// A device is missing or misbehaves.
    #[error("start-up: {0}")]
    Startup(#[from] StartupError),
    /// The simulated world.
    #[error("simulated robot: {0}")]
    Sim(String),
    /// A serial port could not be opened.
    #[error("{0}")]
    Port(String),
    /// The loop thread died during start-up.
    #[error("the control loop thread ended during start-up")]
    Thread,
    /// The motion capture client's sockets could not be opened.
    #[error("{0}")]
    Mocap(#[from] crate::mocap::MocapError),
}

/// The process's signal flags (registered with signal-hook by `dyret daemon`; any flags in
/// tests). An `Arc<AtomicBool>` converts to the e-stop flag alone.
#[derive(Debug, Clone, Default)]
pub struct Signals {
    /// SIGUSR1: e-stop, from the moment torque goes on.
    pub estop: Arc<AtomicBool>,
    /// SIGTERM/SIGINT: stop; during start-up it ends start-up with torque off
    /// ([`StartupError::Interrupted`]).
    pub terminate: Arc<AtomicBool>,
}

impl From<Arc<AtomicBool>> for Signals {
    fn from(estop: Arc<AtomicBool>) -> Self {
        Self {
            estop,
            terminate: Arc::default(),
        }
    }
}

/// What a daemon on the simulated robot keeps of it (for ground truth and fault injection).
#[cfg(feature = "sim")]
pub(super) type SimParts = (
    dyret_sim::SimRobot,
    dyret_sim::devices::mti::MtiHandle,
    super::evaluation_faults::EvaluationFaults,
);

/// A robot build has no simulated robot: nothing to keep.
#[cfg(not(feature = "sim"))]
pub(super) type SimParts = std::convert::Infallible;

/// The running daemon.
pub struct Daemon {
    pub(super) service: Arc<DaemonService>,
    pub(super) shared: Arc<Shared>,
    pub(super) thread: Option<JoinHandle<()>>,
    #[cfg_attr(not(feature = "sim"), allow(dead_code))]
    pub(super) sim: Option<SimParts>,
}

impl std::fmt::Debug for Daemon {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Daemon").finish_non_exhaustive()
    }
}

fn initial_status(backend: &str, rate_hz: u32) -> StatusReport {
    StatusReport {
        version: env!("CARGO_PKG_VERSION").to_owned(),
        backend: backend.to_owned(),
        uptime_s: 0.0,
        state: RobotState::Starting,
        reason: None,
        estopped: false,
        timing: LoopTiming {
            rate_hz: f64::from(rate_hz),
            ..LoopTiming::default()
        },
        servos: Vec::new(),
        imu: None,
        actuator_lengths_mm: None,
        walk: None,
        warnings: Vec::new(),
        experiment: None,
        prompt: None,
        position: None,
        requests: std::collections::BTreeMap::new(),
    }
}

fn options_of(config: &DaemonConfig) -> StartupOptions {
    let s = &config.servo_settings;
    StartupOptions {
        board_id: config.servo_bus.actuator_board_id,
        return_delay: Duration::from_micros(u64::from(s.return_delay_us)),
        status_return_level: s.status_return_level,
        servo_settings: Some(s.clone()),
        home_actuators: true,
        attempts: config.retry.startup_attempts.max(1),
        homing_timeout_s: 120.0,
        estop: None,
        terminate: None,
    }
}

/// The IMU driver's options from the configuration: the output at `imu.output_rate_hz` (the
/// driver refuses, before sending it, an output the line's baud rate cannot carry) and the
/// stale timeout.
pub(super) fn imu_options(config: &DaemonConfig) -> MtiOptions {
    let rate = u16::try_from(config.imu.output_rate_hz).unwrap_or(u16::MAX);
    MtiOptions {
        output: crate::imu::output_at(rate),
        stale_after: Duration::from_millis(u64::from(config.limits.imu_stale_timeout_ms)),
        ..MtiOptions::default()
    }
}

/// [`Mti30::open`] with the configuration's filter profile: connect, SetFilterProfile, the
/// output (checked against the line first), measurement.
pub(super) fn open_mti<T: Transport>(
    transport: T,
    baud_switch: Option<crate::imu::BaudSwitch<T>>,
    options: MtiOptions,
    config: &DaemonConfig,
) -> Result<Mti30<T>, crate::imu::ImuError> {
    let output = options.output;
    let mut imu = Mti30::connect(transport, baud_switch, options)?;
    imu.set_filter_profile(config.imu.filter_profile.xbus_number())?;
    imu.configure_output(&output)?;
    imu.start_measurement()?;
    Ok(imu)
}

/// Names the configuration's IMU settings in an IMU start-up error.
pub(super) fn imu_problem(config: &DaemonConfig, e: &crate::imu::ImuError) -> String {
    match e {
        crate::imu::ImuError::OutputTooLarge { .. } => format!(
            "imu.output_rate_hz = {} Hz: {e}; lower the rate or raise imu.baud",
            config.imu.output_rate_hz
        ),
        other => other.to_string(),
    }
}

/// What a control loop is built from besides its devices: where it reports (status, events)
/// and where its commands come from, its clock, and the platform's hooks.
pub struct LoopParts {
    /// Which backend the loop runs on, for the status ("hardware", "sim").
    pub backend: &'static str,
    /// The status snapshot, tick counter and e-stop flags shared with the service.
    pub shared: Arc<Shared>,
    /// Where the loop's events go.
    pub events: tokio::sync::broadcast::Sender<super::api::Event>,
    /// The loop's commands.
    pub commands: super::control_loop::CommandReceiver,
    /// Where the trunk is: the simulator's ground truth, motion capture, or none.
    pub position: Option<Box<dyn crate::position::PositionSource>>,
    /// Puts the robot at a pose, on the simulator.
    pub world_reset: Option<WorldReset>,
}

/// The state shared between a control loop and whoever watches it, before start-up.
pub fn loop_shared(backend: &str, config: &DaemonConfig, signals: Signals) -> Arc<Shared> {
    Arc::new(Shared {
        status: Mutex::new(initial_status(backend, config.control.loop_rate_hz)),
        tick: AtomicU64::new(0),
        estop: AtomicBool::new(false),
        estop_signal: signals.estop,
        terminate_signal: signals.terminate,
        estop_requested_tick: AtomicU64::new(0),
        estops_done: AtomicU64::new(0),
        estop_effective_tick: AtomicU64::new(0),
        running: AtomicBool::new(true),
    })
}

/// Start-up on this thread (bring-up, slowly to the rest pose, the slow-move profile and the bus
/// watchdog), then the control loop over the brought-up devices, not yet running: the daemon's
/// thread runs it at the wall clock's pace, the in-process simulated evaluator steps it.
///
/// # Errors
/// Why start-up failed (torque is off then).
pub fn start_loop<S: Transport, I: Transport>(
    bus: DynamixelBus<S>,
    open_imu: impl FnOnce() -> Result<Mti30<I>, (String, String)>,
    config: DaemonConfig,
    calibration: Calibration,
    make_clock: impl FnOnce() -> LoopClock,
    wait: &mut dyn FnMut(Duration),
    parts: LoopParts,
) -> Result<ControlLoop<S, I>, StartupError> {
    let LoopParts {
        backend,
        shared,
        events,
        commands,
        position,
        world_reset,
    } = parts;
    let mut options = options_of(&config);
    // SIGUSR1 works from the moment torque goes on (the socket is not up yet).
    options.estop = Some(shared.estop_signal.clone());
    options.terminate = Some(shared.terminate_signal.clone());
    let devices = startup::bring_up(bus, open_imu, &calibration, &options, wait)?;
    let mut robot = devices.robot;
    let port = robot.port_name().to_owned();
    let estop = shared.estop_signal.clone();
    let terminate = shared.terminate_signal.clone();
    let reached = if devices.estopped {
        Ok(false)
    } else {
        startup::move_slowly(
            &mut robot,
            &rest_pose_rad(),
            0.05,
            Duration::from_secs(10),
            wait,
            &|| {
                estop.load(std::sync::atomic::Ordering::SeqCst)
                    || terminate.load(std::sync::atomic::Ordering::SeqCst)
            },
        )
    };
    if terminate.load(std::sync::atomic::Ordering::SeqCst) && !devices.estopped {
        tracing::warn!("SIGTERM/SIGINT during start-up: torque off");
        let _ = robot.torque(false);
        return Err(StartupError::Interrupted);
    }
    if estop.load(std::sync::atomic::Ordering::SeqCst) {
        // Torque off now; the loop latches the e-stop at its first tick (the flag stays set).
        tracing::warn!("e-stop during start-up: torque off");
        let _ = robot.torque_off_everywhere();
    }
    match reached {
        Ok(true) => tracing::info!("at the rest pose"),
        Ok(false) => tracing::warn!("rest pose not reached; holding the present goals"),
        Err(e) => {
            let _ = robot.torque(false);
            return Err(StartupError::Bus {
                port,
                problem: format!("moving to the rest pose: {e}"),
            });
        }
    }
    let settings = &config.servo_settings;
    if let Err(e) = robot
        .set_profile_velocity(settings.slow_move_profile_velocity_rpm)
        .and_then(|()| robot.arm_bus_watchdog(settings.bus_watchdog_ms))
    {
        let _ = robot.torque(false);
        return Err(StartupError::Bus {
            port,
            problem: format!("arming the bus watchdog: {e}"),
        });
    }
    let _ = robot.drain_imu();
    Ok(ControlLoop::new(
        robot,
        make_clock(),
        config,
        backend,
        shared,
        events,
        commands,
        position,
    )
    .with_world_reset(world_reset))
}

/// On the loop's thread after [`start_loop`]: says on `ready` how start-up ended, then runs the
/// loop until it ends.
pub(super) fn run_when_started<S: Transport, I: Transport>(
    started: Result<ControlLoop<S, I>, StartupError>,
    ready: std::sync::mpsc::SyncSender<Result<(), StartupError>>,
) {
    match started {
        Ok(lp) => {
            let _ = ready.send(Ok(()));
            lp.run();
        }
        Err(e) => {
            let _ = ready.send(Err(e));
        }
    }
}

/// The robot's serial ports, open: the servo bus and the MTi-30's line.
pub struct HardwarePorts {
    servo: SerialTransport,
    imu: SerialTransport,
    imu_path: String,
    probe_imu_baud: bool,
}

impl HardwarePorts {
    /// Opens the ports of `config`.
    ///
    /// # Errors
    /// A port that cannot be opened, named.
    pub fn open(config: &DaemonConfig) -> Result<Self, DaemonError> {
        let servo_port = config.servo_bus.port.display().to_string();
        let servo = SerialTransport::open(&servo_port, config.servo_bus.baud)
            .map_err(|e| DaemonError::Port(format!("servo bus {servo_port}: {e}")))?;
        let imu_path = config.imu.port.display().to_string();
        let (imu_baud, probe_imu_baud) = match config.imu.baud {
            ImuBaud::Fixed(b) => (b, false),
            ImuBaud::Probe => (115_200, true),
        };
        let imu = SerialTransport::open(&imu_path, imu_baud)
            .map_err(|e| DaemonError::Port(format!("IMU {imu_path}: {e}")))?;
        Ok(Self {
            servo,
            imu,
            imu_path,
            probe_imu_baud,
        })
    }
}

/// Start-up on the robot's serial ports and the control loop over them (not yet running), on
/// the wall clock: the daemon's thread runs it, the self-test steps it.
///
/// # Errors
/// Why start-up failed (torque is off then).
pub fn start_hardware_loop(
    ports: HardwarePorts,
    config: DaemonConfig,
    calibration: Calibration,
    parts: LoopParts,
) -> Result<ControlLoop<SerialTransport, SerialTransport>, StartupError> {
    let HardwarePorts {
        servo,
        imu,
        imu_path,
        probe_imu_baud,
    } = ports;
    let bus_config = BusConfig {
        usb_margin: Duration::from_millis(u64::from(config.servo_bus.usb_margin_ms)),
        ..BusConfig::default()
    };
    let bus = DynamixelBus::new(servo, bus_config);
    let options = imu_options(&config);
    let imu_config = config.clone();
    let period = config.control.period();
    start_loop(
        bus,
        move || {
            let out = options.output;
            let r = if probe_imu_baud {
                Mti30::probe(imu, serial_baud_switch(), options).and_then(|mut m| {
                    m.set_filter_profile(imu_config.imu.filter_profile.xbus_number())?;
                    m.configure_output(&out)?;
                    m.start_measurement()?;
                    Ok(m)
                })
            } else {
                open_mti(imu, Some(serial_baud_switch()), options, &imu_config)
            };
            r.map_err(|e| (imu_path, imu_problem(&imu_config, &e)))
        },
        config,
        calibration,
        move || LoopClock::wall(period),
        &mut std::thread::sleep,
        parts,
    )
}

pub(super) struct Parts {
    pub(super) shared: Arc<Shared>,
    pub(super) events: tokio::sync::broadcast::Sender<super::api::Event>,
    pub(super) commands: super::control_loop::CommandReceiver,
    pub(super) service: Arc<DaemonService>,
}

pub(super) fn parts(backend: &str, config: &DaemonConfig, signals: Signals) -> Parts {
    let shared = loop_shared(backend, config, signals);
    let (events, _) = tokio::sync::broadcast::channel(1024);
    let (tx, commands) = super::control_loop::command_channel();
    let service = Arc::new(
        DaemonService::new(tx, shared.clone(), events.clone())
            .with_state_dir(config.paths.state_dir.clone())
            .with_max_complexity(config.limits.max_complexity),
    );
    Parts {
        shared,
        events,
        commands,
        service,
    }
}

impl Daemon {
    /// Starts on the serial ports of `config`.
    ///
    /// # Errors
    /// A port that cannot be opened, or a start-up failure.
    pub fn start_hardware(
        config: DaemonConfig,
        calibration: Calibration,
        signals: impl Into<Signals>,
    ) -> Result<Self, DaemonError> {
        let ports = HardwarePorts::open(&config)?;
        let p = parts("hardware", &config, signals.into());
        let (ready_tx, ready) = sync_channel(1);
        let Parts {
            shared,
            events,
            commands,
            service,
        } = p;
        // Motion capture when configured: the client connects (and reconnects) as the loop
        // polls it; Motive may start after the daemon.
        let position: Option<Box<dyn crate::position::PositionSource>> = if config.mocap.enabled {
            Some(Box::new(crate::mocap::MocapSource::open(&config.mocap)?))
        } else {
            None
        };
        let loop_parts = LoopParts {
            backend: "hardware",
            shared: shared.clone(),
            events,
            commands,
            position,
            world_reset: None,
        };
        let thread = std::thread::Builder::new()
            .name("dyret-control".into())
            .spawn(move || {
                let started = start_hardware_loop(ports, config, calibration, loop_parts);
                run_when_started(started, ready_tx);
            })
            .map_err(|_| DaemonError::Thread)?;
        Self::finish(service, shared, thread, ready, None)
    }

    pub(super) fn finish(
        service: Arc<DaemonService>,
        shared: Arc<Shared>,
        thread: JoinHandle<()>,
        ready: std::sync::mpsc::Receiver<Result<(), StartupError>>,
        sim: Option<SimParts>,
    ) -> Result<Self, DaemonError> {
        match ready.recv() {
            Ok(Ok(())) => Ok(Self {
                service,
                shared,
                thread: Some(thread),
                sim,
            }),
            Ok(Err(e)) => {
                let _ = thread.join();
                Err(e.into())
            }
            Err(_) => {
                let _ = thread.join();
                Err(DaemonError::Thread)
            }
        }
    }

    /// The service (for the socket server and in-process tests).
    pub fn service(&self) -> Arc<DaemonService> {
        self.service.clone()
    }

    /// Whether the control loop is running.
    pub fn is_running(&self) -> bool {
        self.shared.running.load(Ordering::SeqCst)
    }

    /// The tick being run (grows while the loop is healthy).
    pub fn tick(&self) -> u64 {
        self.shared.tick.load(Ordering::SeqCst)
    }

    /// Stops the gait, rest pose, torque off; waits for the loop to end.
    pub fn shutdown(mut self) {
        // The experiment first: its operator answers `abort` (it stays resumable).
        self.service.stop_experiment();
        let _ = self.service.command(Command::Shutdown);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        self.service.join_experiment();
    }
}
