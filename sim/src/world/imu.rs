//! Noise and bias for IMU readings.
//!
//! Decision: [`crate::plant::Plant::imu`] returns the noise-free truth of the trunk body, and the
//! emulated MTi-30 owns an [`ImuNoiseSource`] and applies it once per sample it outputs. Noise
//! belongs to samples at the sensor's output rate (100–400 Hz), not to physics steps, and the
//! plant's `imu()` takes `&self`; keeping the RNG in the device also keeps each device's random
//! stream independent of how often anything else reads the plant.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::plant::ImuReading;

/// White noise (σ per sample) and constant bias of each IMU output, and the RNG seed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuNoise {
    /// Standard deviation of each specific-force axis, m/s².
    pub accel_sigma_m_s2: f64,
    /// Standard deviation of each rate-of-turn axis, rad/s (default: the model's 0.01745).
    pub gyro_sigma_rad_s: f64,
    /// Standard deviation of a small random rotation applied to the orientation, rad per axis.
    pub orientation_sigma_rad: f64,
    /// Constant bias added to the specific force, m/s².
    pub accel_bias_m_s2: [f64; 3],
    /// Constant bias added to the rate of turn, rad/s.
    pub gyro_bias_rad_s: [f64; 3],
    /// Seed of the ChaCha8 stream.
    pub seed: u64,
}

impl Default for ImuNoise {
    fn default() -> Self {
        Self {
            accel_sigma_m_s2: 0.05,
            gyro_sigma_rad_s: 0.01745,
            orientation_sigma_rad: 0.0035,
            accel_bias_m_s2: [0.0; 3],
            gyro_bias_rad_s: [0.0; 3],
            seed: 0,
        }
    }
}

impl ImuNoise {
    /// No noise and no bias (the source then returns readings unchanged).
    pub fn none() -> Self {
        Self {
            accel_sigma_m_s2: 0.0,
            gyro_sigma_rad_s: 0.0,
            orientation_sigma_rad: 0.0,
            ..Self::default()
        }
    }
}

/// A seeded stream of IMU noise: same seed, same noise.
#[derive(Debug, Clone)]
pub struct ImuNoiseSource {
    config: ImuNoise,
    rng: ChaCha8Rng,
}

impl ImuNoiseSource {
    /// A source for `config` (seeded with `config.seed`).
    pub fn new(config: ImuNoise) -> Self {
        Self {
            config,
            rng: ChaCha8Rng::seed_from_u64(config.seed),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &ImuNoise {
        &self.config
    }

    fn gauss(&mut self, sigma: f64) -> f64 {
        // A zero or invalid σ means no noise (Normal rejects negative or NaN σ).
        match Normal::new(0.0, sigma) {
            Ok(n) if sigma > 0.0 => n.sample(&mut self.rng),
            _ => 0.0,
        }
    }

    /// `reading` with bias and one sample of noise added.
    pub fn apply(&mut self, reading: &ImuReading) -> ImuReading {
        let c = self.config;
        let mut out = *reading;
        for k in 0..3 {
            out.specific_force_m_s2[k] += c.accel_bias_m_s2[k] + self.gauss(c.accel_sigma_m_s2);
            out.rate_of_turn_rad_s[k] += c.gyro_bias_rad_s[k] + self.gauss(c.gyro_sigma_rad_s);
        }
        if c.orientation_sigma_rad > 0.0 {
            let e = [
                self.gauss(c.orientation_sigma_rad),
                self.gauss(c.orientation_sigma_rad),
                self.gauss(c.orientation_sigma_rad),
            ];
            // Small rotation δq ≈ (1, e/2), applied in the world frame: q' = δq · q.
            let [w, x, y, z] = reading.orientation;
            let (a, b, cq, d) = (1.0, e[0] / 2.0, e[1] / 2.0, e[2] / 2.0);
            let q = [
                a * w - b * x - cq * y - d * z,
                a * x + b * w + cq * z - d * y,
                a * y - b * z + cq * w + d * x,
                a * z + b * y - cq * x + d * w,
            ];
            let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            out.orientation = q.map(|v| v / n);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_noise_and_bias_is_added() {
        let cfg = ImuNoise {
            accel_bias_m_s2: [0.1, 0.0, 0.0],
            seed: 7,
            ..ImuNoise::default()
        };
        let r = ImuReading::default();
        let mut a = ImuNoiseSource::new(cfg);
        let mut b = ImuNoiseSource::new(cfg);
        let mut mean = 0.0;
        for _ in 0..2000 {
            let (ra, rb) = (a.apply(&r), b.apply(&r));
            assert_eq!(ra, rb);
            mean += ra.specific_force_m_s2[0] / 2000.0;
        }
        assert!((mean - 0.1).abs() < 0.01, "{mean}");
        assert_eq!(ImuNoiseSource::new(ImuNoise::none()).apply(&r), r);
    }
}
