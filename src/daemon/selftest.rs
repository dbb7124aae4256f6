//! `dyret selftest`: the first thing to run on new hardware (on the stand, legs free) and after
//! any change to the control code. It steps the daemon's own control loop — the same start-up,
//! modes, jobs and safety rules that walk the robot — and checks, one at a time:
//!
//! 1. **servos**: every servo answers, its temperature is below the stop limit and its input
//!    voltage within the limits;
//! 2. **imu**: samples arrive at the configured rate, the measured gravity is 9.81 m/s² within
//!    [`SelfTestOptions::gravity_tolerance_mps2`], the trunk is level within
//!    [`SelfTestOptions::max_tilt_deg`];
//! 3. **motion**: with the drive capped (Goal PWM) and a slow Profile Velocity, each servo in turn
//!    moves [`SelfTestOptions::move_deg`] from the rest pose and back, reaching it within the
//!    tolerance while no other joint follows it (a swapped ID or cable shows here);
//! 4. **actuators**: the board homes every channel;
//! 5. **bus watchdog**: the host falls silent for three watchdog periods; the servos' watchdog
//!    must trip, the loop must see it as a communication fault and re-arm it;
//! 6. **communication fault**: one servo is told to answer nothing (Status Return Level 0); the
//!    loop must fault on it, naming it, after its allowed consecutive failures;
//! 7. **temperature limit**: the loop's stop temperature is set just below the hottest servo;
//!    the loop must fault (overheated) and turn torque off, and recover once the limit is back;
//! 8. **e-stop**: the socket's e-stop flag; within one tick every servo's torque must be off.
//!
//! A failed check that leaves the robot unsafe to go on with (a servo not answering, too hot)
//! skips the moving checks after it. The loop ends as the daemon's does (rest pose, torque off).
//! What lets time pass without the host talking to the devices is the platform's: a sleep on the
//! robot, advancing the simulated world on the simulator.

use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

use serde::Serialize;
use tokio::sync::broadcast;

use super::api::{Event, RobotState};
use super::control_loop::{Command, ControlLoop, Shared};
use super::evaluator::{LoopDriver, SteppedLoop, JOB_TIMEOUT};
use super::fault::Fault;
use crate::actuators::ChannelSet;
use crate::robot::{Joint, JOINT_COUNT};
use crate::transport::Transport;

/// Standard gravity, m/s².
const GRAVITY_MPS2: f64 = 9.80665;

/// What the self-test asks of the robot.
#[derive(Debug, Clone, PartialEq)]
pub struct SelfTestOptions {
    /// How far each servo moves from the rest pose, degrees.
    pub move_deg: f64,
    /// How close it must get, degrees.
    pub tolerance_deg: f64,
    /// Profile Velocity of every move, rpm (the configured slow-move velocity if lower).
    pub velocity_rpm: f64,
    /// Drive cap, a fraction of each servo's PWM Limit.
    pub drive_fraction: f64,
    /// Allowed error of the measured gravity, m/s².
    pub gravity_tolerance_mps2: f64,
    /// Largest trunk tilt on the stand, degrees.
    pub max_tilt_deg: f64,
}

impl Default for SelfTestOptions {
    fn default() -> Self {
        Self {
            move_deg: 4.0,
            tolerance_deg: 1.5,
            velocity_rpm: 5.0,
            drive_fraction: 0.5,
            gravity_tolerance_mps2: 0.8,
            max_tilt_deg: 10.0,
        }
    }
}

/// One check's outcome.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Check {
    /// The check (and the rule it exercises): `servos`, `imu`, `motion`, `actuators`,
    /// `bus watchdog`, `communication fault`, `temperature limit`, `e-stop`.
    pub name: &'static str,
    /// Passed, failed, or skipped (after a failure that made it unsafe).
    pub outcome: Outcome,
    /// What was seen.
    pub detail: String,
}

/// A check's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Seen to work.
    Passed,
    /// Seen not to work.
    Failed,
    /// Not run.
    Skipped,
}

/// The self-test's report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SelfTestReport {
    /// The platform (`hardware` or `sim`).
    pub backend: String,
    /// Every check, in order.
    pub checks: Vec<Check>,
}

impl SelfTestReport {
    /// Whether every check passed.
    pub fn passed(&self) -> bool {
        self.checks.iter().all(|c| c.outcome == Outcome::Passed)
    }

    /// The checks that failed.
    pub fn failures(&self) -> impl Iterator<Item = &Check> {
        self.checks.iter().filter(|c| c.outcome == Outcome::Failed)
    }
}

impl std::fmt::Display for SelfTestReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "self-test on {}:", self.backend)?;
        for c in &self.checks {
            let mark = match c.outcome {
                Outcome::Passed => "pass",
                Outcome::Failed => "FAIL",
                Outcome::Skipped => "skip",
            };
            writeln!(f, "  {mark}  {:<20} {}", c.name, c.detail)?;
        }
        let failed = self.failures().count();
        if failed == 0 {
            write!(f, "all {} checks passed", self.checks.len())
        } else {
            write!(f, "{failed} of {} checks FAILED", self.checks.len())
        }
    }
}

/// The loop under test and what the self-test needs beside it.
pub struct SelfTestRig<'a, S: Transport, I: Transport> {
    /// The brought-up loop, stepped by the self-test.
    pub driver: SteppedLoop<S, I>,
    /// The loop's events (faults, e-stops).
    pub events: broadcast::Receiver<Event>,
    /// What the loop shares (the socket e-stop flag).
    pub shared: Arc<Shared>,
    /// Lets time pass with the host silent (sleep on the robot; the world advances on the sim).
    pub idle: &'a mut dyn FnMut(Duration),
    /// `hardware` or `sim`.
    pub backend: &'static str,
}

impl<S: Transport, I: Transport> SelfTestRig<'_, S, I> {
    /// Whether SIGINT/SIGTERM asked the self-test to stop (the loop has turned torque off).
    fn stopped(&self) -> bool {
        self.shared.terminate_signal.load(Ordering::SeqCst)
    }

    /// Hands the loop `command` — never once the self-test was stopped: a rest or hold would
    /// clear the e-stop the stop caused.
    fn command(&mut self, command: Command) -> Result<(), String> {
        if self.stopped() {
            return Err("stopped by SIGINT/SIGTERM".into());
        }
        self.driver.command(command).map_err(|e| e.to_string())
    }
}

const fn passed(name: &'static str, detail: String) -> Check {
    Check {
        name,
        outcome: Outcome::Passed,
        detail,
    }
}

const fn failed(name: &'static str, detail: String) -> Check {
    Check {
        name,
        outcome: Outcome::Failed,
        detail,
    }
}

fn joint_name(ids: &[u8; JOINT_COUNT], i: usize) -> String {
    format!("servo {} ({})", ids[i], Joint::ALL[i])
}

/// Runs every check on `rig` (see the [module docs](self)) and ends the loop.
pub fn run_selftest<S: Transport, I: Transport>(
    mut rig: SelfTestRig<'_, S, I>,
    options: &SelfTestOptions,
) -> SelfTestReport {
    let mut checks = Vec::new();
    // A few ticks for the first readings.
    rig.driver.step_ticks(10);
    drain(&mut rig.events);
    let servos = check_servos(rig.driver.control());
    let safe = servos.outcome == Outcome::Passed;
    checks.push(servos);
    checks.push(check_imu(&mut rig.driver, options));
    type Stage<'s, S, I> = fn(&mut SelfTestRig<'s, S, I>, &SelfTestOptions) -> Check;
    let moving: [(&'static str, Stage<'_, S, I>); 6] = [
        ("motion", check_motion),
        ("actuators", check_actuators),
        ("bus watchdog", check_bus_watchdog),
        ("communication fault", check_comm_fault),
        ("temperature limit", check_temperature_limit),
        ("e-stop", check_estop),
    ];
    let mut go_on = safe;
    for (name, stage) in moving {
        if !go_on || rig.stopped() {
            checks.push(Check {
                name,
                outcome: Outcome::Skipped,
                detail: if rig.stopped() {
                    "not run: stopped by SIGINT/SIGTERM (torque off)".into()
                } else {
                    "not run: an earlier check failed".into()
                },
            });
            continue;
        }
        let check = stage(&mut rig, options);
        // Motion failing means a servo that does not do what it is told: stop moving things.
        go_on = !(name == "motion" && check.outcome == Outcome::Failed);
        checks.push(check);
    }
    let _ = rig.driver.control_mut().robot_mut().limit_drive(1.0);
    if rig.stopped() {
        // The e-stop's torque-off stands: no move to the rest pose.
        let _ = rig.driver.control_mut().robot_mut().torque_off_everywhere();
        rig.driver.control().release();
    } else {
        rig.driver.shut_down();
    }
    SelfTestReport {
        backend: rig.backend.to_owned(),
        checks,
    }
}

fn drain(events: &mut broadcast::Receiver<Event>) {
    while !matches!(
        events.try_recv(),
        Err(broadcast::error::TryRecvError::Empty | broadcast::error::TryRecvError::Closed)
    ) {}
}

/// The first safety fault among `events` that `matches`.
fn fault_seen(
    events: &mut broadcast::Receiver<Event>,
    matches: &dyn Fn(&Fault) -> bool,
) -> Option<Fault> {
    loop {
        match events.try_recv() {
            Ok(Event::Fault { cause: Some(f), .. }) if matches(&f) => return Some(f),
            Ok(_) | Err(broadcast::error::TryRecvError::Lagged(_)) => {}
            Err(_) => return None,
        }
    }
}

/// Steps until a fault that `matches` is seen, at most `limit` of loop time.
fn await_fault<S: Transport, I: Transport>(
    rig: &mut SelfTestRig<'_, S, I>,
    limit: Duration,
    matches: &dyn Fn(&Fault) -> bool,
) -> Option<Fault> {
    let mut seen = None;
    let events = &mut rig.events;
    rig.driver.step_until(limit, |_| {
        seen = seen.take().or_else(|| fault_seen(events, matches));
        seen.is_some()
    });
    seen
}

fn check_servos<S: Transport, I: Transport>(lp: &ControlLoop<S, I>) -> Check {
    const NAME: &str = "servos";
    let sensed = lp.sensed();
    let limits = lp.safety_limits();
    let ids = lp.robot().servo_ids();
    let mut problems = Vec::new();
    if let Some(e) = &sensed.bus_error {
        problems.push(format!("the servo bus failed: {e}"));
    }
    for (i, s) in sensed.servos.iter().enumerate() {
        let who = joint_name(&ids, i);
        if !s.answered {
            problems.push(format!(
                "communication: {who} did not answer ({})",
                s.failure.as_deref().unwrap_or("no data")
            ));
            continue;
        }
        if s.alert {
            problems.push(format!(
                "hardware alert: {who} (Hardware Error Status 0x{:02X})",
                s.hardware_error
            ));
        }
        let t = sensed.record.joint_temperature_c[i];
        if t >= limits.temperature_stop_c {
            problems.push(format!(
                "temperature: {who} at {t} °C, at or above the stop limit {} °C",
                limits.temperature_stop_c
            ));
        }
        if !(limits.input_voltage_min_v..=limits.input_voltage_max_v).contains(&s.voltage_v) {
            problems.push(format!(
                "voltage: {who} at {:.1} V, outside {}–{} V",
                s.voltage_v, limits.input_voltage_min_v, limits.input_voltage_max_v
            ));
        }
    }
    if problems.is_empty() {
        let hottest = sensed
            .record
            .joint_temperature_c
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        passed(
            NAME,
            format!(
                "{JOINT_COUNT} servos answer; hottest {hottest} °C (stop at {} °C)",
                limits.temperature_stop_c
            ),
        )
    } else {
        failed(NAME, problems.join("; "))
    }
}

fn check_imu<S: Transport, I: Transport>(
    driver: &mut SteppedLoop<S, I>,
    options: &SelfTestOptions,
) -> Check {
    const NAME: &str = "imu";
    let ticks = 100u32;
    let (mut samples, mut gravity, mut tilt) = (0usize, 0.0, 0.0f64);
    let mut errors = Vec::new();
    for _ in 0..ticks {
        if !driver.step_ticks(1) {
            return failed(NAME, "the control loop ended".into());
        }
        let s = driver.control().sensed();
        samples += s.imu_samples;
        if let Some(e) = &s.imu_error {
            errors.push(e.to_string());
        }
        let a = s.record.accel_mps2;
        gravity += (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        tilt = tilt.max(s.tilt_rad.to_degrees());
    }
    let gravity = gravity / f64::from(ticks);
    let loop_s = f64::from(ticks) * driver.period().as_secs_f64();
    let rate_hz = samples as f64 / loop_s;
    let mut problems = Vec::new();
    if let Some(e) = errors.first() {
        problems.push(format!("the IMU stream failed: {e}"));
    }
    if samples == 0 {
        problems.push(format!("no IMU sample in {loop_s:.1} s"));
    }
    if (gravity - GRAVITY_MPS2).abs() > options.gravity_tolerance_mps2 {
        problems.push(format!(
            "gravity measured {gravity:.2} m/s², expected {:.2} ± {}",
            GRAVITY_MPS2, options.gravity_tolerance_mps2
        ));
    }
    if tilt > options.max_tilt_deg {
        problems.push(format!(
            "trunk tilted {tilt:.1}° (at most {}° on the stand)",
            options.max_tilt_deg
        ));
    }
    let seen = format!("{rate_hz:.0} samples/s, gravity {gravity:.2} m/s², tilt {tilt:.1}°");
    if problems.is_empty() {
        passed(NAME, seen)
    } else {
        failed(NAME, format!("{}; {seen}", problems.join("; ")))
    }
}

/// Steps until every joint is within `tolerance_rad` of `pose` and has stopped (none moved more
/// than [`STILL_RAD`] over [`STILL_TICKS`] ticks), or `limit`; the remaining error per joint.
fn settle_at<S: Transport, I: Transport>(
    driver: &mut SteppedLoop<S, I>,
    pose: &[f64; JOINT_COUNT],
    tolerance_rad: f64,
    limit: Duration,
) -> [f64; JOINT_COUNT] {
    let error = |lp: &ControlLoop<S, I>| -> [f64; JOINT_COUNT] {
        let q = lp.sensed().record.joint_position_rad;
        std::array::from_fn(|i| (q[i] - pose[i]).abs())
    };
    let mut history = std::collections::VecDeque::with_capacity(STILL_TICKS + 1);
    driver.step_until(limit, |lp| {
        let q = lp.sensed().record.joint_position_rad;
        history.push_back(q);
        if history.len() > STILL_TICKS {
            history.pop_front();
        }
        let still = history.len() == STILL_TICKS
            && history.front().is_some_and(|old: &[f64; JOINT_COUNT]| {
                old.iter().zip(&q).all(|(a, b)| (a - b).abs() <= STILL_RAD)
            });
        still && error(lp).iter().all(|e| *e <= tolerance_rad)
    });
    error(driver.control())
}

/// A joint that moved less than this over [`STILL_TICKS`] has stopped, rad (0.1°).
const STILL_RAD: f64 = 0.001_745;

/// Ticks over which a joint must be still to have stopped (0.2 s at 100 Hz).
const STILL_TICKS: usize = 20;

fn check_motion<S: Transport, I: Transport>(
    rig: &mut SelfTestRig<'_, S, I>,
    options: &SelfTestOptions,
) -> Check {
    const NAME: &str = "motion";
    let ids = rig.driver.control().robot().servo_ids();
    if let Err(e) = rig
        .driver
        .control_mut()
        .robot_mut()
        .limit_drive(options.drive_fraction)
    {
        return failed(NAME, format!("capping the drive (Goal PWM): {e}"));
    }
    let tol = options.tolerance_deg.to_radians();
    let step = options.move_deg.to_radians();
    let rest = super::control_loop::rest_pose_rad();
    if let Err(e) = rig.command(Command::Rest) {
        return failed(NAME, format!("rest refused: {e}"));
    }
    let off = settle_at(&mut rig.driver, &rest, tol, Duration::from_secs(10));
    if let Some(i) = off.iter().position(|e| *e > tol) {
        return failed(
            NAME,
            format!(
                "{} did not reach the rest pose ({:.1}° off)",
                joint_name(&ids, i),
                off[i].to_degrees()
            ),
        );
    }
    let cal = rig.driver.control().robot().calibration().clone();
    let mut worst = 0.0f64;
    for i in 0..JOINT_COUNT {
        let joint = Joint::ALL[i];
        let (lo, hi) = cal.limits_rad(joint);
        // Away from the nearer calibrated limit.
        let delta = if rest[i] + step <= hi { step } else { -step };
        let mut pose = rest;
        pose[i] = (rest[i] + delta).clamp(lo, hi);
        let before = rig.driver.control().sensed().record.joint_position_rad;
        if let Err(e) = rig.command(Command::Hold(pose)) {
            return failed(NAME, format!("{}: hold refused: {e}", joint_name(&ids, i)));
        }
        let err = settle_at(&mut rig.driver, &pose, tol, Duration::from_secs(5));
        let moved = rig.driver.control().sensed().record.joint_position_rad;
        if err[i] > tol {
            return failed(
                NAME,
                format!(
                    "{} moved {:.1}° of {:.1}° (tolerance {}°)",
                    joint_name(&ids, i),
                    (moved[i] - before[i]).abs().to_degrees(),
                    delta.abs().to_degrees(),
                    options.tolerance_deg
                ),
            );
        }
        // Another joint following the commanded one: a swapped ID or cable.
        if let Some(j) = (0..JOINT_COUNT)
            .filter(|&j| j != i)
            .find(|&j| (moved[j] - before[j]).abs() > delta.abs() / 2.0)
        {
            return failed(
                NAME,
                format!(
                    "{} moved {:.1}° when {} was commanded: swapped IDs or cables?",
                    joint_name(&ids, j),
                    (moved[j] - before[j]).abs().to_degrees(),
                    joint_name(&ids, i)
                ),
            );
        }
        worst = worst.max(err[i]);
        if let Err(e) = rig.command(Command::Hold(rest)) {
            return failed(NAME, format!("{}: hold refused: {e}", joint_name(&ids, i)));
        }
        settle_at(&mut rig.driver, &rest, tol, Duration::from_secs(5));
    }
    passed(
        NAME,
        format!(
            "each servo moved {}° and back at {} rpm, drive capped at {:.0} %; largest error {:.2}°",
            options.move_deg,
            options.velocity_rpm,
            options.drive_fraction * 100.0,
            worst.to_degrees()
        ),
    )
}

fn check_actuators<S: Transport, I: Transport>(
    rig: &mut SelfTestRig<'_, S, I>,
    _options: &SelfTestOptions,
) -> Check {
    const NAME: &str = "actuators";
    let (done, answer) = std::sync::mpsc::sync_channel(1);
    let started = rig.driver.control().tick_no();
    if let Err(e) = rig.command(Command::RehomeActuators { done }) {
        return failed(NAME, format!("homing refused: {e}"));
    }
    if let Err(e) = rig.driver.wait(&answer, JOB_TIMEOUT) {
        return failed(NAME, format!("homing: {e}"));
    }
    let took_s =
        (rig.driver.control().tick_no() - started) as f64 * rig.driver.period().as_secs_f64();
    match rig.driver.control_mut().robot_mut().read_board_status() {
        Ok(status) if status.homed == ChannelSet::ALL && status.stuck().is_empty() => {
            passed(NAME, format!("all 8 channels homed in {took_s:.1} s"))
        }
        Ok(status) => failed(
            NAME,
            format!(
                "after homing: homed {:?}, stuck {:?}",
                status.homed,
                status.stuck()
            ),
        ),
        Err(e) => failed(NAME, format!("reading the board's status: {e}")),
    }
}

fn check_bus_watchdog<S: Transport, I: Transport>(
    rig: &mut SelfTestRig<'_, S, I>,
    _options: &SelfTestOptions,
) -> Check {
    const NAME: &str = "bus watchdog";
    let ms = rig.driver.control().config().servo_settings.bus_watchdog_ms;
    if ms == 0 {
        return failed(
            NAME,
            "the bus watchdog is disabled in the configuration".into(),
        );
    }
    drain(&mut rig.events);
    // The host falls silent.
    (rig.idle)(Duration::from_millis(u64::from(ms) * 3));
    let seen = await_fault(
        rig,
        Duration::from_secs(2),
        &|f| matches!(f, Fault::Communication { detail, .. } if detail.contains("bus watchdog")),
    );
    let Some(fault) = seen else {
        return failed(
            NAME,
            format!("silent for {} ms: no watchdog trip was seen", 3 * ms),
        );
    };
    let tripped = rig.driver.control_mut().robot_mut().tripped_bus_watchdogs();
    match tripped {
        Ok(t) if t.is_empty() => {}
        Ok(t) => return failed(NAME, format!("still tripped after the re-arm: servo {t:?}")),
        Err(e) => return failed(NAME, format!("reading the watchdogs: {e}")),
    }
    if let Err(e) = rig.command(Command::Rest) {
        return failed(NAME, format!("rest after the trip refused: {e}"));
    }
    passed(
        NAME,
        format!(
            "tripped after {} ms of silence and re-armed: {fault}",
            3 * ms
        ),
    )
}

fn check_comm_fault<S: Transport, I: Transport>(
    rig: &mut SelfTestRig<'_, S, I>,
    _options: &SelfTestOptions,
) -> Check {
    const NAME: &str = "communication fault";
    let ids = rig.driver.control().robot().servo_ids();
    let id = ids[0];
    let level = rig
        .driver
        .control()
        .config()
        .servo_settings
        .status_return_level;
    let allowed = rig
        .driver
        .control()
        .safety_limits()
        .max_consecutive_comm_failures;
    drain(&mut rig.events);
    if let Err(e) = rig
        .driver
        .control_mut()
        .robot_mut()
        .set_status_return_level(id, 0)
    {
        return failed(NAME, format!("silencing {}: {e}", joint_name(&ids, 0)));
    }
    let limit = rig.driver.period() * (allowed + 10);
    let seen = await_fault(
        rig,
        limit,
        &|f| matches!(f, Fault::Communication { servo, .. } if *servo == Some(id)),
    );
    let restored = rig
        .driver
        .control_mut()
        .robot_mut()
        .set_status_return_level(id, level);
    if let Err(e) = restored {
        return failed(
            NAME,
            format!(
                "{} could not be made to answer again: {e}",
                joint_name(&ids, 0)
            ),
        );
    }
    let Some(fault) = seen else {
        return failed(
            NAME,
            format!(
                "{} silenced: no communication fault within {} ticks",
                joint_name(&ids, 0),
                allowed + 10
            ),
        );
    };
    let answering = rig.driver.step_until(Duration::from_secs(1), |lp| {
        lp.sensed().servos.iter().all(|s| s.answered)
    });
    if !answering {
        return failed(
            NAME,
            format!("{} did not answer again", joint_name(&ids, 0)),
        );
    }
    if let Err(e) = rig.command(Command::Rest) {
        return failed(NAME, format!("rest after the fault refused: {e}"));
    }
    passed(NAME, format!("{} silenced: {fault}", joint_name(&ids, 0)))
}

fn check_temperature_limit<S: Transport, I: Transport>(
    rig: &mut SelfTestRig<'_, S, I>,
    _options: &SelfTestOptions,
) -> Check {
    const NAME: &str = "temperature limit";
    let original = rig.driver.control().safety_limits().clone();
    let hottest = rig
        .driver
        .control()
        .sensed()
        .record
        .joint_temperature_c
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    let mut lowered = original.clone();
    lowered.temperature_stop_c = hottest - 1.0;
    lowered.temperature_warn_c = lowered.temperature_warn_c.min(hottest - 2.0);
    lowered.temperature_resume_c = lowered.temperature_resume_c.min(hottest - 3.0);
    drain(&mut rig.events);
    rig.driver.control_mut().set_safety_limits(lowered.clone());
    let seen = await_fault(rig, Duration::from_secs(1), &|f| {
        matches!(f, Fault::Overheated { .. })
    });
    let torque = rig.driver.control_mut().robot_mut().torque_enabled();
    rig.driver.control_mut().set_safety_limits(original);
    let Some(fault) = seen else {
        return failed(
            NAME,
            format!(
                "stop limit set to {} °C below the hottest servo's {hottest} °C: no fault",
                lowered.temperature_stop_c
            ),
        );
    };
    match torque {
        Ok(t) if t.iter().all(|on| *on == Some(false)) => {}
        Ok(t) => {
            return failed(
                NAME,
                format!("overheated, but torque stayed on: {t:?} ({fault})"),
            )
        }
        Err(e) => return failed(NAME, format!("reading Torque Enable: {e}")),
    }
    // With the limit back the servos count as cool: the cool-down ends.
    let cooled = rig.driver.step_until(Duration::from_secs(2), |lp| {
        lp.status().state != RobotState::CoolingDown
    });
    if !cooled {
        return failed(
            NAME,
            "the cool-down did not end with the limit restored".into(),
        );
    }
    if let Err(e) = rig.command(Command::Rest) {
        return failed(NAME, format!("rest after the cool-down refused: {e}"));
    }
    passed(
        NAME,
        format!(
            "stop limit {} °C: torque off ({fault}); recovered",
            lowered.temperature_stop_c
        ),
    )
}

fn check_estop<S: Transport, I: Transport>(
    rig: &mut SelfTestRig<'_, S, I>,
    _options: &SelfTestOptions,
) -> Check {
    const NAME: &str = "e-stop";
    let requested = rig.driver.control().tick_no();
    rig.shared
        .estop_requested_tick
        .store(requested, Ordering::SeqCst);
    rig.shared.estop.store(true, Ordering::SeqCst);
    rig.driver.step_ticks(1);
    let effective = rig.shared.estop_effective_tick.load(Ordering::SeqCst);
    let torque = rig.driver.control_mut().robot_mut().torque_enabled();
    let state = rig.driver.control().status().state;
    let check = match torque {
        Ok(t) if t.iter().all(|on| *on == Some(false)) && state == RobotState::Estopped => passed(
            NAME,
            format!(
                "every servo's torque off {} tick(s) after the request",
                effective.saturating_sub(requested)
            ),
        ),
        Ok(t) => failed(NAME, format!("state {state:?}, torque {t:?}")),
        Err(e) => failed(NAME, format!("reading Torque Enable: {e}")),
    };
    let _ = rig.command(Command::Rest);
    check
}

/// `config` as the self-test runs it: moves at most at the self-test's Profile Velocity.
pub fn selftest_config(
    mut config: crate::config::DaemonConfig,
    options: &SelfTestOptions,
) -> crate::config::DaemonConfig {
    let s = &mut config.servo_settings;
    s.slow_move_profile_velocity_rpm = if s.slow_move_profile_velocity_rpm > 0.0 {
        s.slow_move_profile_velocity_rpm.min(options.velocity_rpm)
    } else {
        options.velocity_rpm
    };
    config
}

/// The loop's parts for a self-test: its events (with a receiver), commands and shared state.
pub(super) fn selftest_parts(
    backend: &'static str,
    config: &crate::config::DaemonConfig,
    signals: super::run::Signals,
) -> (
    super::run::LoopParts,
    broadcast::Receiver<Event>,
    super::control_loop::CommandSender,
) {
    let shared = super::run::loop_shared(backend, config, signals);
    let (events, rx) = broadcast::channel(1024);
    let (tx, commands) = super::control_loop::command_channel();
    let parts = super::run::LoopParts {
        backend,
        shared,
        events,
        commands,
        position: None,
        world_reset: None,
    };
    (parts, rx, tx)
}

/// The self-test on the robot's serial ports (the daemon must not be running: it holds them).
/// `signals`: SIGUSR1 e-stops; SIGINT/SIGTERM should set both flags (torque off, and the
/// self-test stops).
///
/// # Errors
/// A port that cannot be opened, or start-up failed (torque is off then).
pub fn selftest_hardware(
    config: crate::config::DaemonConfig,
    calibration: crate::robot::Calibration,
    options: &SelfTestOptions,
    signals: super::run::Signals,
) -> Result<SelfTestReport, super::run::DaemonError> {
    let config = selftest_config(config, options);
    let period = config.control.period();
    let ports = super::run::HardwarePorts::open(&config)?;
    let (parts, events, commands) = selftest_parts("hardware", &config, signals);
    let shared = parts.shared.clone();
    let control = super::run::start_hardware_loop(ports, config, calibration, parts)?;
    let rig = SelfTestRig {
        driver: SteppedLoop::new(control, commands, period),
        events,
        shared,
        idle: &mut std::thread::sleep,
        backend: "hardware",
    };
    Ok(run_selftest(rig, options))
}
