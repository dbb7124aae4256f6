//! One simulated robot: simulated time, the plant, the Dynamixel bus with its devices, the IMU line
//! — shared behind a mutex and handed out as port handles that behave like serial ports.
//!
//! Time only moves when someone asks: [`SimPort::read`] waits (in simulated time) for the next byte
//! or its timeout; [`SimRobot::advance_to`] / [`SimRobot::advance_by`] move the control loop's
//! clock. On the way the plant is stepped in fixed steps and the devices are ticked and polled.

use std::any::Any;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use crate::bus::{BusConfig, BusStats, DxlBus};
use crate::clock::SimTime;
use crate::devices::{Ctx, DxlDevice, EmulatedActuatorBoard, EmulatedServo};
use crate::faults::{Fault, FaultError};
use crate::line_device::LineDevice;
use crate::plant::{
    ActuatorState, ImuReading, JointCommand, JointState, Plant, SimplePlant, JOINTS,
};
use crate::wire::{Line, UsbDelivery};
use crate::world::PhysicsPlant;

/// How a simulated robot is set up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimConfig {
    /// The Dynamixel bus.
    pub bus: BusConfig,
    /// IMU line rate, bit/s (MTi-30 default 115200).
    pub imu_baud_rate: u32,
    /// Fixed plant step (and device tick period).
    pub plant_step: Duration,
    /// How the host receives the servo bus: behind a USB-serial adapter (default: FTDI with a
    /// 1 ms latency timer, as on DyRET — see [`UsbDelivery`]) or, with `None`, byte by byte at
    /// each byte's arrival on the line.
    pub servo_usb: Option<UsbDelivery>,
    /// The same for the IMU line (default: FTDI, 1 ms).
    pub imu_usb: Option<UsbDelivery>,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            bus: BusConfig::default(),
            imu_baud_rate: 115_200,
            plant_step: Duration::from_millis(1),
            servo_usb: Some(UsbDelivery::FTDI_1MS),
            imu_usb: Some(UsbDelivery::FTDI_1MS),
        }
    }
}

impl SimConfig {
    /// The default configuration with both lines seen byte by byte at each byte's arrival on the
    /// line (no USB-serial adapter): the view of a logic analyser, for tests of line timing.
    pub fn byte_level() -> Self {
        Self {
            servo_usb: None,
            imu_usb: None,
            ..Self::default()
        }
    }
}

/// A plant that can also be downcast (for plant-specific fault hooks).
trait AnyPlant: Plant {
    fn as_plant(&self) -> &dyn Plant;
    fn as_plant_mut(&mut self) -> &mut dyn Plant;
    fn as_any_mut(&mut self) -> &mut dyn Any;
}

impl<P: Plant + 'static> AnyPlant for P {
    fn as_plant(&self) -> &dyn Plant {
        self
    }
    fn as_plant_mut(&mut self) -> &mut dyn Plant {
        self
    }
    fn as_any_mut(&mut self) -> &mut dyn Any {
        self
    }
}

/// A boxed plant is a plant (so [`SimRobot::new`] takes `Box<dyn Plant>` too).
impl Plant for Box<dyn Plant> {
    fn command_joint(&mut self, joint: usize, command: &JointCommand) {
        (**self).command_joint(joint, command);
    }
    fn joint_state(&self, joint: usize) -> JointState {
        (**self).joint_state(joint)
    }
    fn command_actuator(&mut self, channel: usize, goal_mm: Option<f64>) {
        (**self).command_actuator(channel, goal_mm);
    }
    fn home_actuator(&mut self, channel: usize) {
        (**self).home_actuator(channel);
    }
    fn actuator_state(&self, channel: usize) -> ActuatorState {
        (**self).actuator_state(channel)
    }
    fn imu(&self) -> ImuReading {
        (**self).imu()
    }
    fn step(&mut self, dt: Duration) {
        (**self).step(dt);
    }
}

/// The IMU's line: the device on it and both directions.
struct SerialLine {
    device: Option<Box<dyn LineDevice>>,
    to_device: Line,
    to_host: Line,
    baud_rate: u32,
    rx: Vec<u8>,
    stalled_until: SimTime,
}

impl SerialLine {
    fn deliver(&mut self, now: SimTime, plant: &dyn Plant) {
        if self.to_device.next_arrival().is_none_or(|t| t > now) {
            return;
        }
        self.rx.resize(self.to_device.len(), 0);
        let n = self.to_device.receive(now, &mut self.rx);
        if let Some(d) = self.device.as_mut() {
            d.on_bytes(now, &self.rx[..n]);
        }
        self.poll(now, plant);
    }

    fn poll(&mut self, now: SimTime, plant: &dyn Plant) {
        if now < self.stalled_until {
            return;
        }
        if let Some(d) = self.device.as_mut() {
            d.poll(now, plant, &mut self.to_host, self.baud_rate);
        }
    }
}

struct Inner {
    now: SimTime,
    plant: Box<dyn AnyPlant>,
    step: Duration,
    next_step: SimTime,
    bus: DxlBus,
    imu: SerialLine,
    /// Faults to inject at simulated times, earliest last (popped from the end).
    scheduled: Vec<(SimTime, u64, Fault)>,
    scheduled_seq: u64,
    mocap: MocapFaults,
}

/// What the injected faults do to the emulated motion capture.
#[derive(Debug, Clone, Copy, Default)]
struct MocapFaults {
    occluded_until: SimTime,
    delayed_until: SimTime,
    extra_latency: Duration,
    silent_until: SimTime,
}

/// The emulated motion capture's conditions at one moment, by the injected faults.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MocapConditions {
    /// The rigid body is out of the cameras' sight.
    pub occluded: bool,
    /// Frames leave this long after their capture (on top of the server's own latency).
    pub extra_latency: Duration,
    /// No frame is sent.
    pub silent: bool,
}

impl Inner {
    fn next_event(&self) -> SimTime {
        let mut t = self.next_step;
        for a in [
            self.bus.next_arrival(),
            self.imu.to_device.next_arrival(),
            self.scheduled.last().map(|s| s.0),
        ]
        .into_iter()
        .flatten()
        {
            t = t.min(a);
        }
        t
    }

    fn advance_to(&mut self, target: SimTime) {
        loop {
            let t = self.next_event();
            if t > target {
                break;
            }
            self.now = self.now.max(t);
            let now = self.now;
            // Scheduled faults first: they act at their time, before what happens then.
            while self.scheduled.last().is_some_and(|s| s.0 <= now) {
                if let Some((_, _, fault)) = self.scheduled.pop() {
                    // Checked when scheduled (`SimRobot::inject_at`); nothing else can fail.
                    let _ = self.apply(fault);
                }
            }
            self.bus.receive(now, self.plant.as_plant_mut());
            self.imu.deliver(now, self.plant.as_plant());
            if self.next_step <= now {
                self.plant.step(self.step);
                self.next_step = self.next_step.after(self.step);
                self.bus.tick(now, self.plant.as_plant_mut());
                self.imu.poll(now, self.plant.as_plant());
            }
        }
        self.now = self.now.max(target);
    }

    /// Whether `fault` could be injected (without injecting it).
    fn check(&mut self, fault: &Fault) -> Result<(), FaultError> {
        let known = |g: &mut Inner, id: u8| g.bus.devices_mut().iter().any(|d| d.id() == id);
        let any = self.plant.as_any_mut();
        let simple = any.is::<SimplePlant>();
        let physics = any.is::<PhysicsPlant>();
        match fault {
            Fault::DropReplyByte { id, .. }
            | Fault::FlipReplyByte { id, .. }
            | Fault::GarbleCrc { id }
            | Fault::DelayReplies { id, .. }
            | Fault::HardwareAlert { id, .. } => {
                if !known(self, *id) {
                    return Err(FaultError::NoSuchDevice(*id));
                }
            }
            Fault::RandomReplyCorruption {
                drop_probability,
                flip_probability,
                ..
            } => {
                for p in [*drop_probability, *flip_probability] {
                    if !(0.0..=1.0).contains(&p) {
                        return Err(FaultError::BadProbability(p));
                    }
                }
            }
            Fault::Silence { .. }
            | Fault::StallImu { .. }
            | Fault::OccludeMocap { .. }
            | Fault::DelayMocap { .. }
            | Fault::DropMocap { .. } => {}
            Fault::JamActuator { .. } if !(simple || physics) => {
                return Err(FaultError::UnsupportedByPlant("jam_actuator"))
            }
            Fault::Overheat { .. } if !(simple || physics) => {
                return Err(FaultError::UnsupportedByPlant("set_temperature"))
            }
            Fault::PushTrunk { .. } if !physics => {
                return Err(FaultError::UnsupportedByPlant("push_trunk"))
            }
            Fault::JamActuator { .. } | Fault::Overheat { .. } | Fault::PushTrunk { .. } => {}
        }
        Ok(())
    }

    /// Injects `fault` now.
    fn apply(&mut self, fault: Fault) -> Result<(), FaultError> {
        self.check(&fault)?;
        let g = self;
        match fault {
            Fault::DropReplyByte { .. }
            | Fault::FlipReplyByte { .. }
            | Fault::GarbleCrc { .. }
            | Fault::DelayReplies { .. } => g.bus.faults_mut().add_counted(&fault),
            Fault::Silence { id, silent } => g.bus.faults_mut().set_silent(id, silent),
            Fault::RandomReplyCorruption {
                id,
                seed,
                drop_probability,
                flip_probability,
            } => {
                g.bus
                    .faults_mut()
                    .set_random(id, seed, drop_probability, flip_probability)?;
            }
            Fault::HardwareAlert { id, bits } => {
                let now = g.now;
                let plant = g.plant.as_plant_mut();
                let device = g
                    .bus
                    .devices_mut()
                    .iter_mut()
                    .find(|d| d.id() == id)
                    .ok_or(FaultError::NoSuchDevice(id))?;
                device.inject_hardware_error(&mut Ctx { now, plant }, bits);
            }
            Fault::StallImu { duration } => g.imu.stalled_until = g.now.after(duration),
            Fault::OccludeMocap { duration } => g.mocap.occluded_until = g.now.after(duration),
            Fault::DelayMocap { latency, duration } => {
                g.mocap.extra_latency = latency;
                g.mocap.delayed_until = g.now.after(duration);
            }
            Fault::DropMocap { duration } => g.mocap.silent_until = g.now.after(duration),
            Fault::JamActuator { channel, jammed } => {
                let any = g.plant.as_any_mut();
                if let Some(p) = any.downcast_mut::<SimplePlant>() {
                    p.jam_actuator(channel, jammed);
                } else if let Some(p) = any.downcast_mut::<PhysicsPlant>() {
                    p.jam_actuator(channel, jammed);
                }
            }
            Fault::Overheat {
                joint,
                temperature_c,
            } => {
                let any = g.plant.as_any_mut();
                if let Some(p) = any.downcast_mut::<SimplePlant>() {
                    p.set_temperature(joint, temperature_c);
                } else if let Some(p) = any.downcast_mut::<PhysicsPlant>() {
                    p.set_temperature(joint, temperature_c);
                }
            }
            Fault::PushTrunk {
                impulse_n_s,
                angular_impulse_n_m_s,
            } => {
                if let Some(p) = g.plant.as_any_mut().downcast_mut::<PhysicsPlant>() {
                    p.push_trunk(impulse_n_s, angular_impulse_n_m_s);
                }
            }
        }
        Ok(())
    }

    fn host_line(&mut self, kind: PortKind) -> &mut Line {
        match kind {
            PortKind::Servo => self.bus.host_line(),
            PortKind::Imu => &mut self.imu.to_host,
        }
    }
}

/// One simulated robot. Cloning gives another handle to the same robot.
#[derive(Clone)]
pub struct SimRobot {
    inner: Arc<Mutex<Inner>>,
}

impl std::fmt::Debug for SimRobot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimRobot")
            .field("now", &self.now())
            .finish_non_exhaustive()
    }
}

/// ID of the actuator board on the standard robot.
pub const BOARD_ID: u8 = dyret_firmware_protocol::dyret::BOARD_ID;

impl SimRobot {
    /// A robot with `plant` and nothing on its lines yet.
    pub fn new<P: Plant + 'static>(plant: P, config: SimConfig) -> Self {
        let step = if config.plant_step.is_zero() {
            Duration::from_millis(1)
        } else {
            config.plant_step
        };
        let mut inner = Inner {
            now: SimTime::ZERO,
            plant: Box::new(plant),
            step,
            next_step: SimTime::ZERO.after(step),
            bus: DxlBus::new(config.bus),
            imu: SerialLine {
                device: None,
                to_device: Line::new(),
                to_host: Line::with_usb(config.imu_usb),
                baud_rate: config.imu_baud_rate,
                rx: Vec::new(),
                stalled_until: SimTime::ZERO,
            },
            scheduled: Vec::new(),
            scheduled_seq: 0,
            mocap: MocapFaults::default(),
        };
        inner.bus.host_line().set_usb(config.servo_usb);
        Self {
            inner: Arc::new(Mutex::new(inner)),
        }
    }

    /// The standard DyRET on `plant`: servos 0–11 (MX-64 at the coxa joints 0, 3, 6, 9, MX-106
    /// elsewhere) at 1 Mbaud with factory Return Delay Time (500 µs) and Status Return Level 2,
    /// and the actuator board at ID 20 with its defaults.
    pub fn dyret_with<P: Plant + 'static>(plant: P, config: SimConfig) -> Self {
        let robot = Self::new(plant, config);
        for joint in 0..JOINTS {
            let model = dyret_firmware_protocol::dyret::servo_model(joint);
            let servo = EmulatedServo::new(model, joint as u8, joint)
                .with_baud_code(dyret_firmware_protocol::dyret::SERVO_BAUD_CODE);
            robot.add_device(Box::new(servo));
        }
        robot.add_device(Box::new(EmulatedActuatorBoard::new(BOARD_ID)));
        robot
    }

    /// The standard DyRET on the kinematic [`SimplePlant`] with the default configuration.
    pub fn dyret() -> Self {
        Self::dyret_with(SimplePlant::new(), SimConfig::default())
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        // Nothing in the simulator panics while holding the lock; if a caller's closure did,
        // the state is still consistent enough to keep going.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Puts a Dynamixel device on the bus (it powers up now).
    pub fn add_device(&self, device: Box<dyn DxlDevice>) {
        let g = &mut *self.lock();
        g.bus.add(device, g.now, g.plant.as_plant_mut());
    }

    /// Puts a device on the IMU line (replacing any previous one).
    pub fn set_imu_device(&self, device: Box<dyn LineDevice>) {
        self.lock().imu.device = Some(device);
    }

    /// The Dynamixel bus port.
    pub fn servo_port(&self) -> SimPort {
        SimPort {
            robot: self.clone(),
            kind: PortKind::Servo,
        }
    }

    /// The IMU line port.
    pub fn imu_port(&self) -> SimPort {
        SimPort {
            robot: self.clone(),
            kind: PortKind::Imu,
        }
    }

    /// Simulated time now.
    pub fn now(&self) -> SimTime {
        self.lock().now
    }

    /// The emulated motion capture's conditions now, by the injected faults
    /// ([`Fault::OccludeMocap`], [`Fault::DelayMocap`], [`Fault::DropMocap`]).
    pub fn mocap_conditions(&self) -> MocapConditions {
        let g = self.lock();
        let m = g.mocap;
        MocapConditions {
            occluded: g.now < m.occluded_until,
            extra_latency: if g.now < m.delayed_until {
                m.extra_latency
            } else {
                Duration::ZERO
            },
            silent: g.now < m.silent_until,
        }
    }

    /// Advances simulated time to `t` (no-op if already past), running everything on the way.
    pub fn advance_to(&self, t: SimTime) {
        self.lock().advance_to(t);
    }

    /// Advances simulated time by `d`.
    pub fn advance_by(&self, d: Duration) {
        let mut g = self.lock();
        let t = g.now.after(d);
        g.advance_to(t);
    }

    /// Runs `f` on the plant (ground truth, fault hooks). The robot is locked meanwhile: `f` must
    /// not call back into this robot or its ports.
    pub fn with_plant<R>(&self, f: impl FnOnce(&mut dyn Plant) -> R) -> R {
        f(self.lock().plant.as_plant_mut())
    }

    /// Runs `f` on the plant if it is a `P`.
    pub fn with_plant_as<P: Plant + 'static, R>(&self, f: impl FnOnce(&mut P) -> R) -> Option<R> {
        let mut g = self.lock();
        g.plant.as_any_mut().downcast_mut::<P>().map(f)
    }

    /// Runs `f` on the device with ID `id` if it is a `D` (device-specific state and hooks).
    pub fn with_device<D: DxlDevice + 'static, R>(
        &self,
        id: u8,
        f: impl FnOnce(&mut D) -> R,
    ) -> Option<R> {
        let mut g = self.lock();
        g.bus
            .devices_mut()
            .iter_mut()
            .find(|d| d.id() == id)
            .and_then(|d| d.as_any_mut().downcast_mut::<D>())
            .map(f)
    }

    /// Bus counters.
    pub fn bus_stats(&self) -> BusStats {
        self.lock().bus.stats()
    }

    /// Injects a fault (see [`Fault`]) now; deterministic for a given seed and call sequence.
    pub fn inject(&self, fault: Fault) -> Result<(), FaultError> {
        self.lock().apply(fault)
    }

    /// Injects `fault` when simulated time reaches `at` (at once if it already has), so that a
    /// test's fault lands on the same tick in every run whatever the wall clock does. The fault
    /// is checked now (a device that is not there, a hook the plant lacks).
    pub fn inject_at(&self, at: SimTime, fault: Fault) -> Result<(), FaultError> {
        let g = &mut *self.lock();
        g.check(&fault)?;
        if at <= g.now {
            return g.apply(fault);
        }
        let seq = g.scheduled_seq;
        g.scheduled_seq += 1;
        g.scheduled.push((at, seq, fault));
        // Latest first, so the earliest (and, at one time, the first scheduled) pops first.
        g.scheduled.sort_by_key(|s| std::cmp::Reverse((s.0, s.1)));
        Ok(())
    }

    /// Removes every bus fault (counted, silent, random), ends an IMU stall and drops the faults
    /// scheduled for later. Latched hardware errors and plant faults stay (Reboot / the plant
    /// hooks undo those).
    pub fn clear_faults(&self) {
        let mut g = self.lock();
        g.bus.faults_mut().clear();
        g.scheduled.clear();
        g.imu.stalled_until = SimTime::ZERO;
        g.mocap = MocapFaults::default();
    }
}

/// Which line a port is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PortKind {
    /// The Dynamixel bus.
    Servo,
    /// The IMU's serial line.
    Imu,
}

/// A serial-port-like handle on one line of a [`SimRobot`].
#[derive(Debug, Clone)]
pub struct SimPort {
    robot: SimRobot,
    kind: PortKind,
}

impl SimPort {
    /// Sends `bytes` from the host, starting now (behind anything still being sent).
    pub fn write_all(&mut self, bytes: &[u8]) {
        let g = &mut *self.robot.lock();
        let now = g.now;
        match self.kind {
            PortKind::Servo => g.bus.host_send(now, bytes),
            PortKind::Imu => {
                let baud = g.imu.baud_rate;
                g.imu.to_device.send(now, bytes, baud);
            }
        }
    }

    /// Reads bytes that have arrived by now; if none, advances simulated time to the next arrival
    /// or `timeout`, whichever comes first. Returns 0 on timeout.
    pub fn read(&mut self, buf: &mut [u8], timeout: Duration) -> usize {
        if buf.is_empty() {
            return 0;
        }
        let g = &mut *self.robot.lock();
        let deadline = g.now.after(timeout);
        loop {
            let now = g.now;
            let line = g.host_line(self.kind);
            let n = line.receive(now, buf);
            if n > 0 || now >= deadline {
                return n;
            }
            let next_byte = line.next_arrival().unwrap_or(deadline);
            let t = deadline.min(next_byte).min(g.next_event());
            g.advance_to(t);
        }
    }

    /// Discards every byte that has arrived and not been read.
    pub fn clear_input(&mut self) {
        let g = &mut *self.robot.lock();
        let now = g.now;
        g.host_line(self.kind).clear_arrived(now);
    }

    /// Line rate, bit/s.
    pub fn baud_rate(&self) -> u32 {
        let g = self.robot.lock();
        match self.kind {
            PortKind::Servo => g.bus.config().baud_rate,
            PortKind::Imu => g.imu.baud_rate,
        }
    }

    /// Simulated time now (shared by both ports of the robot).
    pub fn now(&self) -> SimTime {
        self.robot.now()
    }

    /// A short name for logs.
    pub fn name(&self) -> &'static str {
        match self.kind {
            PortKind::Servo => "sim:servo_bus",
            PortKind::Imu => "sim:imu",
        }
    }

    /// Which line this is.
    pub fn kind(&self) -> PortKind {
        self.kind
    }

    /// The robot this port belongs to (time, plant, faults).
    pub fn robot(&self) -> &SimRobot {
        &self.robot
    }

    /// Advances simulated time to `t`.
    pub fn advance_to(&self, t: SimTime) {
        self.robot.advance_to(t);
    }

    /// Advances simulated time by `d`.
    pub fn advance_by(&self, d: Duration) {
        self.robot.advance_by(d);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn handles_can_cross_threads() {
        fn send_sync<T: Send + Sync>() {}
        send_sync::<SimRobot>();
        send_sync::<SimPort>();
    }

    #[test]
    fn advancing_steps_the_plant_in_fixed_steps() {
        let robot = SimRobot::new(SimplePlant::new(), SimConfig::default());
        robot.with_plant(|p| {
            p.command_joint(
                0,
                &JointCommand {
                    torque_on: true,
                    goal_rad: 1.0,
                    profile_velocity_rad_s: Some(1.0),
                    ..JointCommand::default()
                },
            )
        });
        robot.advance_by(Duration::from_micros(2_500));
        // Steps at 1 ms and 2 ms; the third is due at 3 ms.
        let p = robot.with_plant(|p| p.joint_state(0).position_rad);
        assert!((p - 0.002).abs() < 1e-12, "{p}");
        assert_eq!(robot.now(), SimTime(2_500_000));
    }
}
