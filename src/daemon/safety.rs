//! The daemon's safety rules, as pure logic over what a tick sensed (testable without a bus).
//!
//! Every tick [`Safety::check`] looks at one [`Sensed`] and reports [`Finding`]s:
//! - **communication**: a tick in which the Sync Read failed or any servo gave no data counts as
//!   one failure; `max_consecutive_comm_failures` in a row are a fault (a single glitch is not);
//! - **hardware alert**: the alert bit in a servo's status (its Hardware Error Status bits);
//! - **temperature**: a warning once per servo at `temperature_warn_c`, a fault at
//!   `temperature_stop_c`; [`Safety::cooled`] says when every servo is back at or below
//!   `temperature_resume_c`;
//! - **input voltage** outside `[input_voltage_min_v, input_voltage_max_v]`;
//! - **stale IMU**: no sample for `imu_stale_timeout_ms` (loop time);
//! - **fall**: trunk tilt beyond `tilt_limit_deg`;
//! - **stuck actuator** (from the board's status, [`Safety::check_board`]).
//!
//! A fault is reported once when its condition starts ("edge"), and stays *active* until the
//! condition clears; walking is refused while any fault is active ([`Safety::active_fault`]).
//! What to do about a fault (hold, torque off) is the control loop's business.

use super::api::FaultKind;
use super::fault::Fault;
use crate::actuators::BoardStatus;
use crate::config::SafetyLimits as LimitsConfig;
use crate::control::Sensed;
use crate::robot::{Joint, JOINT_COUNT};

/// Something a check found.
#[derive(Debug, Clone, PartialEq)]
pub enum Finding {
    /// Worth telling; nothing stops.
    Warning(String),
    /// A safety fault that just started.
    Fault(Fault),
}

const KINDS: usize = 9;

fn slot(kind: FaultKind) -> usize {
    match kind {
        FaultKind::HardwareAlert => 0,
        FaultKind::Overheated => 1,
        FaultKind::Voltage => 2,
        FaultKind::Communication => 3,
        FaultKind::ImuStale => 4,
        FaultKind::Fall => 5,
        FaultKind::StuckActuator => 6,
        FaultKind::Other => 7,
        FaultKind::Position => 8,
    }
}

/// The safety state of the running daemon.
#[derive(Debug, Clone)]
pub struct Safety {
    limits: LimitsConfig,
    ids: [u8; JOINT_COUNT],
    /// The present temperature of each servo at or above the warning temperature (cleared
    /// once it is [`WARN_HYSTERESIS_C`] below it), °C.
    warm_c: [Option<f64>; JOINT_COUNT],
    comm_failures: u32,
    last_imu_s: Option<f64>,
    active: [Option<Fault>; KINDS],
}

/// How far below the warning temperature a servo must cool before its warning clears, °C.
pub const WARN_HYSTERESIS_C: f64 = 2.0;

impl Safety {
    /// Rules with `limits` for the servos `ids` (joint order).
    pub fn new(limits: LimitsConfig, ids: [u8; JOINT_COUNT]) -> Self {
        Self {
            limits,
            ids,
            warm_c: [None; JOINT_COUNT],
            comm_failures: 0,
            last_imu_s: None,
            active: Default::default(),
        }
    }

    /// Replaces the limits; what is active stays so until its condition clears under them.
    pub fn set_limits(&mut self, limits: LimitsConfig) {
        self.limits = limits;
    }

    /// The warnings that hold now (for the status): each servo still warm, at its present
    /// temperature. A warning that no longer holds is not listed.
    pub fn warnings(&self) -> Vec<String> {
        self.warm_c
            .iter()
            .enumerate()
            .filter_map(|(i, t)| {
                t.map(|t| {
                    format!(
                        "servo {} ({}) at {t} °C (warning at {} °C)",
                        self.ids[i],
                        Joint::ALL[i],
                        self.limits.temperature_warn_c
                    )
                })
            })
            .collect()
    }

    /// Consecutive failed ticks so far.
    pub fn comm_failures(&self) -> u32 {
        self.comm_failures
    }

    fn set(&mut self, kind: FaultKind, condition: Option<Fault>, out: &mut Vec<Finding>) {
        let s = slot(kind);
        match condition {
            Some(fault) => {
                if self.active[s].is_none() {
                    out.push(Finding::Fault(fault.clone()));
                    self.active[s] = Some(fault);
                }
            }
            None => self.active[s] = None,
        }
    }

    /// Whether a fault of `kind` is active.
    pub fn is_active(&self, kind: FaultKind) -> bool {
        self.active[slot(kind)].is_some()
    }

    /// The first active fault (for refusing a walk), in the order: fall, overheating,
    /// communication, stale IMU, hardware alert, voltage, stuck actuator, other.
    pub fn active_fault(&self) -> Option<&Fault> {
        [
            FaultKind::Fall,
            FaultKind::Overheated,
            FaultKind::Communication,
            FaultKind::ImuStale,
            FaultKind::HardwareAlert,
            FaultKind::Voltage,
            FaultKind::StuckActuator,
            FaultKind::Other,
        ]
        .into_iter()
        .find_map(|k| self.active[slot(k)].as_ref())
    }

    /// Checks one tick sensed at loop time `now_s`; appends what it found to `out`.
    pub fn check(&mut self, now_s: f64, sensed: &Sensed, out: &mut Vec<Finding>) {
        // Communication.
        let failed = sensed.bus_error.is_some() || sensed.servos.iter().any(|s| !s.answered);
        if failed {
            self.comm_failures = self.comm_failures.saturating_add(1);
        } else {
            self.comm_failures = 0;
        }
        let comm =
            (self.comm_failures >= self.limits.max_consecutive_comm_failures.max(1)).then(|| {
                let (servo, what) = match &sensed.bus_error {
                    Some(e) => (None, e.clone()),
                    None => {
                        let (i, s) = sensed
                            .servos
                            .iter()
                            .enumerate()
                            .find(|(_, s)| !s.answered)
                            .map_or((0, None), |(i, s)| (i, s.failure.clone()));
                        (
                            Some(self.ids[i]),
                            format!(
                                "servo {} ({}): {}",
                                self.ids[i],
                                Joint::ALL[i],
                                s.unwrap_or_else(|| "no data".into())
                            ),
                        )
                    }
                };
                Fault::Communication {
                    servo,
                    detail: format!("{} failed ticks in a row; {what}", self.comm_failures),
                }
            });
        self.set(FaultKind::Communication, comm, out);
        // Hardware alerts.
        let alert = sensed
            .servos
            .iter()
            .enumerate()
            .find(|(_, s)| s.alert)
            .map(|(i, s)| Fault::HardwareAlert {
                servo: self.ids[i],
                joint: Joint::ALL[i].to_string(),
                bits: s.hardware_error,
            });
        self.set(FaultKind::HardwareAlert, alert, out);
        // Temperature and voltage, from the servos that answered.
        let mut hot = None;
        let mut voltage = None;
        for (i, s) in sensed.servos.iter().enumerate() {
            if !s.answered {
                continue;
            }
            let t = sensed.record.joint_temperature_c[i];
            if t >= self.limits.temperature_warn_c {
                if self.warm_c[i].is_none() {
                    out.push(Finding::Warning(format!(
                        "servo {} ({}) at {t} °C (warning at {} °C)",
                        self.ids[i],
                        Joint::ALL[i],
                        self.limits.temperature_warn_c
                    )));
                }
                self.warm_c[i] = Some(t);
            } else if t < self.limits.temperature_warn_c - WARN_HYSTERESIS_C {
                self.warm_c[i] = None;
            } else if let Some(w) = self.warm_c[i].as_mut() {
                *w = t;
            }
            if t >= self.limits.temperature_stop_c && hot.is_none() {
                hot = Some(Fault::Overheated {
                    servo: self.ids[i],
                    joint: Joint::ALL[i].to_string(),
                    temperature_c: t,
                    limit_c: self.limits.temperature_stop_c,
                });
            }
            let v = s.voltage_v;
            if !(self.limits.input_voltage_min_v..=self.limits.input_voltage_max_v).contains(&v)
                && voltage.is_none()
            {
                voltage = Some(Fault::Voltage {
                    servo: self.ids[i],
                    joint: Joint::ALL[i].to_string(),
                    volts: v,
                    min_v: self.limits.input_voltage_min_v,
                    max_v: self.limits.input_voltage_max_v,
                });
            }
        }
        // Overheating stays active until the cool-down ends (see `cooled`).
        if hot.is_some() {
            self.set(FaultKind::Overheated, hot, out);
        }
        self.set(FaultKind::Voltage, voltage, out);
        // The IMU.
        if sensed.imu_samples > 0 || self.last_imu_s.is_none() {
            self.last_imu_s = Some(now_s);
        }
        let age_s = now_s - self.last_imu_s.unwrap_or(now_s);
        let stale_s = f64::from(self.limits.imu_stale_timeout_ms) / 1e3;
        let stale = (age_s > stale_s).then_some(Fault::ImuStale {
            age_ms: age_s * 1e3,
            limit_ms: stale_s * 1e3,
        });
        self.set(FaultKind::ImuStale, stale, out);
        // A fall.
        let limit_rad = self.limits.tilt_limit_deg.to_radians();
        let fall = (sensed.imu_samples > 0 || self.last_imu_s.is_some())
            .then_some(sensed.tilt_rad)
            .filter(|&t| t > limit_rad)
            .map(|t| Fault::Fall {
                tilt_deg: t.to_degrees(),
                limit_deg: self.limits.tilt_limit_deg,
            });
        self.set(FaultKind::Fall, fall, out);
    }

    /// Checks the actuator board's status.
    pub fn check_board(&mut self, status: &BoardStatus, out: &mut Vec<Finding>) {
        let stuck = status.stuck().iter().next().map(|c| Fault::StuckActuator {
            channel: c.index() as u8,
        });
        self.set(FaultKind::StuckActuator, stuck, out);
    }

    /// Whether every servo that answered is at or below the resume temperature (and at least one
    /// answered); ends an overheating fault when so.
    pub fn cooled(&mut self, sensed: &Sensed) -> bool {
        let answered = sensed.servos.iter().filter(|s| s.answered).count();
        let cool = answered == JOINT_COUNT
            && sensed
                .record
                .joint_temperature_c
                .iter()
                .all(|&t| t <= self.limits.temperature_resume_c);
        if cool {
            self.active[slot(FaultKind::Overheated)] = None;
        }
        cool
    }

    /// Forgets a latched fault of `kind` (e.g. after the operator's rest or torque on).
    pub fn clear(&mut self, kind: FaultKind) {
        self.active[slot(kind)] = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::DaemonConfig;

    fn healthy() -> Sensed {
        let mut s = Sensed {
            imu_samples: 1,
            ..Sensed::default()
        };
        for (i, r) in s.servos.iter_mut().enumerate() {
            r.answered = true;
            r.voltage_v = 12.0;
            s.record.joint_temperature_c[i] = 30.0;
        }
        s
    }

    fn safety() -> Safety {
        let c = DaemonConfig::default();
        Safety::new(c.limits, std::array::from_fn(|i| i as u8))
    }

    #[test]
    fn a_healthy_tick_finds_nothing() {
        let mut s = safety();
        let mut out = Vec::new();
        s.check(0.0, &healthy(), &mut out);
        assert!(out.is_empty(), "{out:?}");
    }

    #[test]
    fn comm_failures_fault_only_after_n_in_a_row() {
        let mut s = safety();
        let mut out = Vec::new();
        let mut bad = healthy();
        bad.servos[7].answered = false;
        bad.servos[7].failure = Some("no reply".into());
        for t in 0..4 {
            s.check(t as f64 * 0.01, &bad, &mut out);
        }
        assert!(out.is_empty());
        s.check(0.04, &healthy(), &mut out);
        for t in 5..10 {
            s.check(t as f64 * 0.01, &bad, &mut out);
        }
        assert_eq!(out.len(), 1, "{out:?}");
        assert!(
            matches!(&out[0], Finding::Fault(f @ Fault::Communication { servo: Some(7), .. }) if f.to_string().contains("servo 7"))
        );
        // Reported once while it lasts.
        s.check(0.11, &bad, &mut out);
        assert_eq!(out.len(), 1);
        assert!(s.active_fault().is_some());
        s.check(0.12, &healthy(), &mut out);
        assert!(s.active_fault().is_none());
    }

    #[test]
    fn heat_warns_once_then_stops_until_cooled() {
        let mut s = safety();
        let mut out = Vec::new();
        let mut warm = healthy();
        warm.record.joint_temperature_c[4] = 55.0;
        s.check(0.0, &warm, &mut out);
        s.check(0.01, &warm, &mut out);
        assert_eq!(out.len(), 1);
        assert!(matches!(out[0], Finding::Warning(_)));
        let mut hot = healthy();
        hot.record.joint_temperature_c[4] = 71.0;
        s.check(0.02, &hot, &mut out);
        assert!(matches!(&out[1], Finding::Fault(Fault::Overheated { .. })));
        assert!(!s.cooled(&warm));
        assert!(s.is_active(FaultKind::Overheated));
        assert!(s.cooled(&healthy()));
        assert!(!s.is_active(FaultKind::Overheated));
    }

    #[test]
    fn the_status_lists_a_warning_only_while_it_holds() {
        let mut s = safety();
        let mut out = Vec::new();
        let mut warm = healthy();
        warm.record.joint_temperature_c[4] = 55.0;
        s.check(0.0, &warm, &mut out);
        assert_eq!(s.warnings().len(), 1);
        assert!(s.warnings()[0].contains("at 55 °C"), "{:?}", s.warnings());
        // Warmer: the present temperature, still one warning and no new event.
        warm.record.joint_temperature_c[4] = 58.0;
        s.check(0.01, &warm, &mut out);
        assert_eq!(out.len(), 1);
        assert!(s.warnings()[0].contains("at 58 °C"), "{:?}", s.warnings());
        // Just below the warning temperature: kept (no flapping) …
        let mut cooling = healthy();
        cooling.record.joint_temperature_c[4] = s.limits.temperature_warn_c - 0.5;
        s.check(0.02, &cooling, &mut out);
        assert_eq!(s.warnings().len(), 1);
        // … cooled to 37 °C: gone.
        cooling.record.joint_temperature_c[4] = 37.0;
        s.check(0.03, &cooling, &mut out);
        assert!(s.warnings().is_empty(), "{:?}", s.warnings());
        // Warm again later: warned again.
        s.check(0.04, &warm, &mut out);
        assert_eq!(out.len(), 2);
    }

    #[test]
    fn voltage_imu_and_tilt() {
        let mut s = safety();
        let mut out = Vec::new();
        let mut low = healthy();
        low.servos[0].voltage_v = 10.0;
        s.check(0.0, &low, &mut out);
        assert!(matches!(&out[0], Finding::Fault(Fault::Voltage { .. })));
        let mut quiet = healthy();
        quiet.imu_samples = 0;
        s.check(0.05, &quiet, &mut out);
        assert_eq!(out.len(), 1);
        s.check(0.2, &quiet, &mut out);
        assert!(matches!(&out[1], Finding::Fault(Fault::ImuStale { .. })));
        let mut tipped = healthy();
        tipped.tilt_rad = 1.0;
        s.check(0.21, &tipped, &mut out);
        assert!(matches!(&out[2], Finding::Fault(Fault::Fall { .. })));
    }
}
