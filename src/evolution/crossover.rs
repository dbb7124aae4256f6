//! Simulated binary crossover (SBX, Deb & Agrawal 1995) — optional; the paper used none.

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::mutation::Bounds;

/// SBX parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SbxConfig {
    /// Probability that a pair of parents is recombined at all (else the children are copies).
    pub probability: f64,
    /// Distribution index η: larger keeps children closer to their parents.
    pub eta: f64,
}

impl Default for SbxConfig {
    /// Common settings from the NSGA-II literature: probability 0.9, η = 15.
    fn default() -> Self {
        Self {
            probability: 0.9,
            eta: 15.0,
        }
    }
}

/// An unusable SBX setting.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SbxError {
    /// The pair probability must lie in [0, 1].
    #[error("crossover probability must be in [0, 1], got {0}")]
    Probability(f64),
    /// η must be finite and non-negative.
    #[error("crossover eta must be finite and >= 0, got {0}")]
    Eta(f64),
}

impl SbxConfig {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), SbxError> {
        if !(0.0..=1.0).contains(&self.probability) {
            return Err(SbxError::Probability(self.probability));
        }
        if !(self.eta.is_finite() && self.eta >= 0.0) {
            return Err(SbxError::Eta(self.eta));
        }
        Ok(())
    }

    /// Recombines two equally long parents in place into two children. Each gene pair is crossed
    /// with probability 1/2 (Deb's per-variable rule); children leave [0, 1] only by the spread
    /// factor and are brought back with `bounds`.
    pub fn cross<R: Rng + ?Sized>(
        &self,
        a: &mut [f64],
        b: &mut [f64],
        bounds: Bounds,
        rng: &mut R,
    ) {
        if rng.random::<f64>() >= self.probability {
            return;
        }
        for (x, y) in a.iter_mut().zip(b.iter_mut()) {
            let u: f64 = rng.random();
            if !rng.random_bool(0.5) {
                continue;
            }
            let exponent = 1.0 / (self.eta + 1.0);
            let beta = if u <= 0.5 {
                (2.0 * u).powf(exponent)
            } else {
                (1.0 / (2.0 * (1.0 - u))).powf(exponent)
            };
            let (p, q) = (*x, *y);
            *x = bounds.apply(0.5 * ((1.0 + beta) * p + (1.0 - beta) * q));
            *y = bounds.apply(0.5 * ((1.0 - beta) * p + (1.0 + beta) * q));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn children_keep_the_parents_mean_and_stay_in_bounds() {
        let cfg = SbxConfig {
            probability: 1.0,
            eta: 15.0,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut moved = 0;
        for _ in 0..1000 {
            let mut a = vec![0.3, 0.6, 0.1];
            let mut b = vec![0.5, 0.2, 0.15];
            cfg.cross(&mut a, &mut b, Bounds::Clamp, &mut rng);
            for k in 0..3 {
                assert!((0.0..=1.0).contains(&a[k]) && (0.0..=1.0).contains(&b[k]));
            }
            // Without clamping in play (gene 1 stays inside for η = 15), SBX preserves the mean.
            assert!((a[1] + b[1] - 0.8).abs() < 1e-12);
            moved += usize::from(a[0] != 0.3);
        }
        // Half the genes are crossed.
        assert!((400..=600).contains(&moved), "{moved}");
    }

    #[test]
    fn probability_zero_copies() {
        let cfg = SbxConfig {
            probability: 0.0,
            eta: 15.0,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (mut a, mut b) = (vec![0.1, 0.2], vec![0.9, 0.8]);
        cfg.cross(&mut a, &mut b, Bounds::Reflect, &mut rng);
        assert_eq!((a, b), (vec![0.1, 0.2], vec![0.9, 0.8]));
        assert_eq!(
            SbxConfig {
                probability: 2.0,
                eta: 1.0
            }
            .validate(),
            Err(SbxError::Probability(2.0))
        );
    }
}
