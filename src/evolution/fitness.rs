//! Fitness of one gait evaluation: speed and stability (paper §3.3, eq. 1 and 3).
//!
//! The control loop fills an [`Evaluation`] with [`Sample`]s; [`evaluate`] turns it into a
//! [`GaitFitness`] or a typed [`FitnessError`] — never a NaN.
//!
//! - Speed (m/min) = (forward position at the last sample − at the first) / (last time − first
//!   time) × 60. Only the forward axis counts; sideways motion is ignored. The displacement is
//!   signed: a gait walking backwards scores a negative speed (the paper's eq. 1 takes a norm, which
//!   would reward walking backwards once the position is reduced to the forward axis).
//! - Stability = −(α·Σ_axes σ(acc_axis) + Σ_axes σ(ang_axis)), floored at −1, where σ is the
//!   population standard deviation over the samples (the paper's G: √(mean(A²) − mean(A)²)),
//!   acceleration in m/s², orientation in radians as roll, pitch, yaw. Each orientation axis is
//!   unwrapped before the σ (a step of more than π between consecutive samples is taken as a
//!   crossing of ±π), so a robot heading near ±π does not score a huge yaw σ; in practice only
//!   yaw wraps.
//! - A fall scores (speed 0, stability −1) whatever the samples hold.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use thiserror::Error;

/// The paper's weight of acceleration against orientation, α = 1/50.
pub const PAPER_ALPHA: f64 = 1.0 / 50.0;
/// The floor of the stability objective (also the paper's hypervolume reference).
pub const STABILITY_FLOOR: f64 = -1.0;

/// One reading taken during an evaluation, in the world frame of the evaluation's start.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// Time since an arbitrary origin, in seconds.
    pub time_s: f64,
    /// Position along the walking direction, in metres (forward positive).
    pub forward_m: f64,
    /// Sideways position, in metres (recorded, not used by the fitness).
    pub lateral_m: f64,
    /// Accelerometer reading x, y, z in m/s².
    pub accel_mps2: [f64; 3],
    /// Orientation roll, pitch, yaw in radians (as the AHRS reports them, wrapped or not).
    pub orientation_rad: [f64; 3],
}

/// Everything one evaluation recorded.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Evaluation {
    /// The samples in time order.
    pub samples: Vec<Sample>,
    /// Whether the robot fell during the evaluation.
    pub fell: bool,
}

/// Parameters of the fitness.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FitnessConfig {
    /// Weight of the acceleration deviations (paper: 1/50).
    pub alpha: f64,
    /// Fewest samples that make a valid evaluation (at least 2).
    pub min_samples: usize,
}

impl Default for FitnessConfig {
    /// α = 1/50; at least 10 samples (0.1 s of the 100 Hz loop).
    fn default() -> Self {
        Self {
            alpha: PAPER_ALPHA,
            min_samples: 10,
        }
    }
}

/// The two objectives of one gait, both maximised.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GaitFitness {
    /// Forward speed in metres per minute.
    pub speed_m_per_min: f64,
    /// Negated weighted deviation, in [−1, 0].
    pub stability: f64,
}

impl GaitFitness {
    /// The score of a fall.
    pub const FALL: GaitFitness = GaitFitness {
        speed_m_per_min: 0.0,
        stability: STABILITY_FLOOR,
    };

    /// The objective vector the engine maximises: [speed, stability].
    pub fn objectives(&self) -> [f64; 2] {
        [self.speed_m_per_min, self.stability]
    }
}

/// Which field of a sample was not a finite number.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SampleField {
    /// `time_s`.
    Time,
    /// `forward_m`.
    Forward,
    /// `lateral_m`.
    Lateral,
    /// `accel_mps2`.
    Acceleration,
    /// `orientation_rad`.
    Orientation,
}

/// Why an evaluation cannot be scored.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FitnessError {
    /// Fewer samples than the configuration requires.
    #[error("evaluation has {got} samples, at least {need} are required")]
    TooFewSamples {
        /// Samples recorded.
        got: usize,
        /// Samples required.
        need: usize,
    },
    /// A NaN or infinite reading.
    #[error("sample {index}: {field:?} is not finite")]
    NonFinite {
        /// Index of the sample.
        index: usize,
        /// The offending field.
        field: SampleField,
    },
    /// Time went backwards between two samples.
    #[error("sample {index}: time goes backwards")]
    TimeNotMonotonic {
        /// Index of the later sample.
        index: usize,
    },
    /// The first and last samples share a time stamp: no speed can be computed.
    #[error("evaluation lasts zero seconds")]
    ZeroDuration,
    /// The configuration itself is unusable.
    #[error("invalid fitness configuration: {0}")]
    Config(&'static str),
}

/// Scores an evaluation.
pub fn evaluate(eval: &Evaluation, cfg: &FitnessConfig) -> Result<GaitFitness, FitnessError> {
    if !(cfg.alpha.is_finite() && cfg.alpha >= 0.0) {
        return Err(FitnessError::Config("alpha must be finite and >= 0"));
    }
    if eval.fell {
        return Ok(GaitFitness::FALL);
    }
    let samples = &eval.samples;
    let need = cfg.min_samples.max(2);
    if samples.len() < need {
        return Err(FitnessError::TooFewSamples {
            got: samples.len(),
            need,
        });
    }
    validate(samples)?;
    let (first, last) = match (samples.first(), samples.last()) {
        (Some(f), Some(l)) => (f, l),
        _ => return Err(FitnessError::TooFewSamples { got: 0, need }),
    };
    let duration_s = last.time_s - first.time_s;
    if duration_s <= 0.0 {
        return Err(FitnessError::ZeroDuration);
    }
    let speed_m_per_min = (last.forward_m - first.forward_m) / duration_s * 60.0;

    let mut deviation = 0.0;
    for axis in 0..3 {
        let acc: Vec<f64> = samples.iter().map(|s| s.accel_mps2[axis]).collect();
        let ang = unwrap_angles(samples.iter().map(|s| s.orientation_rad[axis]));
        deviation += cfg.alpha * population_std(&acc) + population_std(&ang);
    }
    let stability = (-deviation).max(STABILITY_FLOOR);
    if !(speed_m_per_min.is_finite() && stability.is_finite()) {
        // Only reachable through overflow of finite inputs (e.g. 1e308 m); still never a NaN.
        return Err(FitnessError::NonFinite {
            index: samples.len() - 1,
            field: SampleField::Forward,
        });
    }
    Ok(GaitFitness {
        speed_m_per_min,
        stability,
    })
}

fn validate(samples: &[Sample]) -> Result<(), FitnessError> {
    let mut previous_time = f64::NEG_INFINITY;
    for (index, s) in samples.iter().enumerate() {
        let checks = [
            (SampleField::Time, s.time_s.is_finite()),
            (SampleField::Forward, s.forward_m.is_finite()),
            (SampleField::Lateral, s.lateral_m.is_finite()),
            (
                SampleField::Acceleration,
                s.accel_mps2.iter().all(|v| v.is_finite()),
            ),
            (
                SampleField::Orientation,
                s.orientation_rad.iter().all(|v| v.is_finite()),
            ),
        ];
        if let Some((field, _)) = checks.iter().find(|(_, ok)| !ok) {
            return Err(FitnessError::NonFinite {
                index,
                field: *field,
            });
        }
        if s.time_s < previous_time {
            return Err(FitnessError::TimeNotMonotonic { index });
        }
        previous_time = s.time_s;
    }
    Ok(())
}

/// Removes 2π jumps: each step between consecutive angles is mapped into [−π, π).
fn unwrap_angles(angles: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::new();
    for a in angles {
        match out.last() {
            None => out.push(a),
            Some(&prev) => {
                let step = (a - prev + PI).rem_euclid(2.0 * PI) - PI;
                out.push(prev + step);
            }
        }
    }
    out
}

/// Population standard deviation (divides by n), two-pass for accuracy.
fn population_std(xs: &[f64]) -> f64 {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn still(time_s: f64, forward_m: f64) -> Sample {
        Sample {
            time_s,
            forward_m,
            lateral_m: 0.0,
            accel_mps2: [0.0, 0.0, 9.81],
            orientation_rad: [0.0, 0.0, 0.0],
        }
    }

    fn cfg(min_samples: usize) -> FitnessConfig {
        FitnessConfig {
            alpha: PAPER_ALPHA,
            min_samples,
        }
    }

    #[test]
    fn speed_is_forward_displacement_per_minute() {
        // 1 m in 10 s = 6 m/min; 5 m sideways changes nothing; a perfectly still body is stable.
        let mut samples: Vec<Sample> = (0..=10)
            .map(|i| still(2.0 + f64::from(i), 0.1 * f64::from(i)))
            .collect();
        for (i, s) in samples.iter_mut().enumerate() {
            s.lateral_m = 0.5 * i as f64;
        }
        let f = evaluate(
            &Evaluation {
                samples,
                fell: false,
            },
            &cfg(2),
        )
        .unwrap();
        assert!((f.speed_m_per_min - 6.0).abs() < 1e-12);
        assert_eq!(f.stability, 0.0);
        assert_eq!(f.objectives(), [f.speed_m_per_min, f.stability]);
    }

    #[test]
    fn walking_backwards_is_negative() {
        let samples = vec![still(0.0, 0.0), still(4.0, -0.2)];
        let f = evaluate(
            &Evaluation {
                samples,
                fell: false,
            },
            &cfg(2),
        )
        .unwrap();
        assert!((f.speed_m_per_min - (-3.0)).abs() < 1e-12);
    }

    #[test]
    fn stability_is_eq_3() {
        // Four samples alternating: acc x ∈ {1, 3} (σ 1), acc z ∈ {9, 11} (σ 1), roll ∈ {0.1, 0.3}
        // (σ 0.1), pitch ∈ {−0.05, 0.05} (σ 0.05), yaw constant.
        // Stability = −(1/50·(1 + 0 + 1) + 0.1 + 0.05 + 0) = −0.19.
        let samples: Vec<Sample> = (0..4)
            .map(|i| {
                let odd = i % 2 == 1;
                Sample {
                    time_s: f64::from(i),
                    forward_m: 0.0,
                    lateral_m: 0.0,
                    accel_mps2: if odd {
                        [3.0, 0.0, 11.0]
                    } else {
                        [1.0, 0.0, 9.0]
                    },
                    orientation_rad: if odd {
                        [0.3, 0.05, 1.0]
                    } else {
                        [0.1, -0.05, 1.0]
                    },
                }
            })
            .collect();
        let f = evaluate(
            &Evaluation {
                samples: samples.clone(),
                fell: false,
            },
            &cfg(4),
        )
        .unwrap();
        assert!((f.stability - (-0.19)).abs() < 1e-12, "{}", f.stability);
        // The paper's G: √(mean(A²) − mean(A)²) gives the same σ.
        let acc_x: Vec<f64> = samples.iter().map(|s| s.accel_mps2[0]).collect();
        let g = (acc_x.iter().map(|a| a * a).sum::<f64>() / 4.0 - 4.0).sqrt();
        assert!((g - population_std(&acc_x)).abs() < 1e-12);
        // α scales only the acceleration term: α = 1/4 gives −(2/4 + 0.15).
        let quarter = FitnessConfig {
            alpha: 0.25,
            min_samples: 4,
        };
        let f = evaluate(
            &Evaluation {
                samples,
                fell: false,
            },
            &quarter,
        )
        .unwrap();
        assert!((f.stability - (-0.65)).abs() < 1e-12);
    }

    #[test]
    fn stability_is_floored() {
        let samples: Vec<Sample> = (0..10)
            .map(|i| Sample {
                orientation_rad: [if i % 2 == 0 { 1.0 } else { -1.0 }, 0.0, 0.0],
                ..still(f64::from(i), 0.0)
            })
            .collect();
        let f = evaluate(
            &Evaluation {
                samples,
                fell: false,
            },
            &cfg(2),
        )
        .unwrap();
        assert_eq!(f.stability, -1.0);
    }

    #[test]
    fn yaw_crossing_pi_is_unwrapped() {
        // Heading sweeps smoothly through ±π: wrapped values jump from +3.1 to −3.1.
        let yaws = [3.04, 3.09, 3.13, -3.09, -3.04];
        let samples: Vec<Sample> = yaws
            .iter()
            .enumerate()
            .map(|(i, &y)| Sample {
                orientation_rad: [0.0, 0.0, y],
                ..still(i as f64, 0.0)
            })
            .collect();
        let f = evaluate(
            &Evaluation {
                samples,
                fell: false,
            },
            &cfg(2),
        )
        .unwrap();
        let unwrapped = [3.04, 3.09, 3.13, 2.0 * PI - 3.09, 2.0 * PI - 3.04];
        let want = -population_std(&unwrapped);
        assert!(
            (f.stability - want).abs() < 1e-9,
            "{} vs {want}",
            f.stability
        );
        assert!(f.stability > -0.1);
    }

    proptest::proptest! {
        #[test]
        fn unwrapping_undoes_wrapping(
            start in -10.0f64..10.0,
            steps in proptest::collection::vec(-3.0f64..3.0, 1..100),
        ) {
            // A path with steps below π, wrapped into (−π, π] as an AHRS reports it.
            let mut path = vec![start];
            for s in &steps {
                let last = path[path.len() - 1];
                path.push(last + s);
            }
            let wrapped = path.iter().map(|a| PI - (PI - a).rem_euclid(2.0 * PI));
            let unwrapped = unwrap_angles(wrapped);
            // Equal up to one constant multiple of 2π.
            let offset = unwrapped[0] - path[0];
            proptest::prop_assert!((offset / (2.0 * PI) - (offset / (2.0 * PI)).round()).abs() < 1e-9);
            for (u, p) in unwrapped.iter().zip(&path) {
                proptest::prop_assert!((u - p - offset).abs() < 1e-9, "{} vs {}", u, p);
            }
            proptest::prop_assert!(
                (population_std(&unwrapped) - population_std(&path)).abs() < 1e-9
            );
        }
    }

    #[test]
    fn a_fall_scores_the_floor() {
        let eval = Evaluation {
            samples: vec![still(0.0, 0.0), still(1.0, 0.5)],
            fell: true,
        };
        assert_eq!(evaluate(&eval, &cfg(2)), Ok(GaitFitness::FALL));
        assert_eq!(GaitFitness::FALL.objectives(), [0.0, -1.0]);
    }

    #[test]
    fn invalid_evaluations_are_errors() {
        let two = |a: Sample, b: Sample| Evaluation {
            samples: vec![a, b],
            fell: false,
        };
        assert_eq!(
            evaluate(
                &Evaluation {
                    samples: vec![still(0.0, 0.0)],
                    fell: false
                },
                &cfg(1)
            ),
            Err(FitnessError::TooFewSamples { got: 1, need: 2 })
        );
        assert_eq!(
            evaluate(
                &two(still(0.0, 0.0), still(1.0, 0.0)),
                &FitnessConfig::default()
            ),
            Err(FitnessError::TooFewSamples { got: 2, need: 10 })
        );
        assert_eq!(
            evaluate(&two(still(1.0, 0.0), still(1.0, 0.5)), &cfg(2)),
            Err(FitnessError::ZeroDuration)
        );
        assert_eq!(
            evaluate(&two(still(1.0, 0.0), still(0.5, 0.5)), &cfg(2)),
            Err(FitnessError::TimeNotMonotonic { index: 1 })
        );
        let mut nan = still(1.0, 0.0);
        nan.accel_mps2[1] = f64::NAN;
        assert_eq!(
            evaluate(&two(still(0.0, 0.0), nan), &cfg(2)),
            Err(FitnessError::NonFinite {
                index: 1,
                field: SampleField::Acceleration
            })
        );
        let inf = still(f64::INFINITY, 0.0);
        assert_eq!(
            evaluate(&two(inf, still(1.0, 0.0)), &cfg(2)),
            Err(FitnessError::NonFinite {
                index: 0,
                field: SampleField::Time
            })
        );
        let overflow = two(still(0.0, -1e308), still(1e-300, 1e308));
        assert!(evaluate(&overflow, &cfg(2)).is_err());
    }
}
