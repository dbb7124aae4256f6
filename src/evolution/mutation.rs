//! Gaussian mutation of genotypes in [0, 1]ⁿ, with reflection or clamping at the bounds.

use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The paper's mutation step, σ = 1/6 (§3.3).
pub const PAPER_SIGMA: f64 = 1.0 / 6.0;

/// The step Sferes2 actually took for the paper's σ = 1/6: it squares the value it is given before
/// using it as a standard deviation, so the effective σ was (1/6)² = 1/36. Use this (with
/// [`Bounds::Clamp`], as stock Sferes2 does) to reproduce the paper's runs.
pub const SFERES2_EFFECTIVE_SIGMA: f64 = 1.0 / 36.0;

/// What happens to a gene that a mutation pushes outside [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Bounds {
    /// Fold back into the interval as a mirror would (DyRET's copy of Sferes2; the default).
    #[default]
    Reflect,
    /// Cut to the nearest bound (stock Sferes2).
    Clamp,
}

impl Bounds {
    /// Brings `x` into [0, 1]. Reflection folds repeatedly, so any finite step lands inside.
    pub fn apply(self, x: f64) -> f64 {
        match self {
            Bounds::Clamp => x.clamp(0.0, 1.0),
            Bounds::Reflect => {
                // A triangle wave of period 2: 1.2 → 0.8, −0.3 → 0.3, 2.5 → 0.5.
                let y = x.rem_euclid(2.0);
                let folded = if y > 1.0 { 2.0 - y } else { y };
                folded.clamp(0.0, 1.0)
            }
        }
    }
}

/// Gaussian mutation parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MutationConfig {
    /// Standard deviation of the step, in gene units (genes span [0, 1]).
    pub sigma: f64,
    /// Probability that each gene is mutated (the paper: 1.0).
    pub gene_probability: f64,
    /// Bound handling.
    pub bounds: Bounds,
}

impl Default for MutationConfig {
    /// The paper's operator: every gene, σ = 1/6, reflected at the bounds.
    fn default() -> Self {
        Self {
            sigma: PAPER_SIGMA,
            gene_probability: 1.0,
            bounds: Bounds::Reflect,
        }
    }
}

/// An unusable mutation setting.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MutationError {
    /// σ must be finite and non-negative.
    #[error("mutation sigma must be finite and >= 0, got {0}")]
    Sigma(f64),
    /// The per-gene probability must lie in [0, 1].
    #[error("mutation gene probability must be in [0, 1], got {0}")]
    GeneProbability(f64),
}

impl MutationConfig {
    /// The operator the paper's runs actually applied: every gene, σ = 1/36 (Sferes2's squaring
    /// of the stated 1/6), with the given bound handling (stock Sferes2 clamps; DyRET's reflects).
    pub fn sferes2_effective(bounds: Bounds) -> Self {
        Self {
            sigma: SFERES2_EFFECTIVE_SIGMA,
            gene_probability: 1.0,
            bounds,
        }
    }

    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), MutationError> {
        if !(self.sigma.is_finite() && self.sigma >= 0.0) {
            return Err(MutationError::Sigma(self.sigma));
        }
        if !(0.0..=1.0).contains(&self.gene_probability) {
            return Err(MutationError::GeneProbability(self.gene_probability));
        }
        Ok(())
    }

    /// Mutates `genes` in place. Each gene costs one uniform draw (is it mutated?) and, if it is,
    /// one normal draw — a fixed pattern, so runs replay exactly from a saved RNG.
    pub fn mutate<R: Rng + ?Sized>(&self, genes: &mut [f64], rng: &mut R) {
        for gene in genes {
            if rng.random::<f64>() < self.gene_probability {
                let step: f64 = rng.sample(StandardNormal);
                *gene = self.bounds.apply(*gene + self.sigma * step);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn mean_std(xs: &[f64]) -> (f64, f64) {
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        (mean, var.sqrt())
    }

    #[test]
    fn step_statistics_match_sigma() {
        // Genes at 0.5 with σ = 0.05: a bound is 10 σ away, so steps are pure Gaussian.
        let sferes2 = MutationConfig::sferes2_effective(Bounds::Clamp);
        assert_eq!(sferes2.sigma, PAPER_SIGMA * PAPER_SIGMA);
        for sigma in [0.05, SFERES2_EFFECTIVE_SIGMA] {
            let cfg = MutationConfig { sigma, ..sferes2 };
            let mut rng = ChaCha8Rng::seed_from_u64(42);
            let mut genes = vec![0.5; 200_000];
            cfg.mutate(&mut genes, &mut rng);
            let steps: Vec<f64> = genes.iter().map(|g| g - 0.5).collect();
            let (mean, std) = mean_std(&steps);
            let n = steps.len() as f64;
            // Standard error of the mean σ/√n; of the std about σ/√(2n). Allow five of each.
            assert!(mean.abs() < 5.0 * sigma / n.sqrt(), "mean {mean}");
            assert!(
                (std - sigma).abs() < 5.0 * sigma / (2.0 * n).sqrt(),
                "std {std}"
            );
        }
    }

    #[test]
    fn gene_probability_is_respected() {
        let cfg = MutationConfig {
            sigma: 0.1,
            gene_probability: 1.0 / 30.0,
            bounds: Bounds::Reflect,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut genes = vec![0.5; 300_000];
        cfg.mutate(&mut genes, &mut rng);
        let changed = genes.iter().filter(|&&g| g != 0.5).count() as f64;
        let p = 1.0 / 30.0;
        let n = genes.len() as f64;
        let sd = (n * p * (1.0 - p)).sqrt();
        assert!((changed - n * p).abs() < 5.0 * sd, "{changed}");
        // Probability 0 leaves everything alone.
        let none = MutationConfig {
            gene_probability: 0.0,
            ..cfg
        };
        let mut g = vec![0.25; 1000];
        none.mutate(&mut g, &mut rng);
        assert!(g.iter().all(|&x| x == 0.25));
    }

    #[test]
    fn reflection_examples() {
        let r = Bounds::Reflect;
        for (x, want) in [
            (1.2, 0.8),
            (-0.3, 0.3),
            (2.5, 0.5),
            (-1.75, 0.25),
            (0.4, 0.4),
            (1.0, 1.0),
        ] {
            assert!((r.apply(x) - want).abs() < 1e-12, "{x} -> {}", r.apply(x));
        }
        assert_eq!(Bounds::Clamp.apply(1.2), 1.0);
        assert_eq!(Bounds::Clamp.apply(-0.2), 0.0);
    }

    #[test]
    fn invalid_settings_are_rejected() {
        let bad_sigma = MutationConfig {
            sigma: f64::NAN,
            ..Default::default()
        };
        assert!(matches!(bad_sigma.validate(), Err(MutationError::Sigma(_))));
        let bad_p = MutationConfig {
            gene_probability: 1.5,
            ..Default::default()
        };
        assert_eq!(bad_p.validate(), Err(MutationError::GeneProbability(1.5)));
        assert_eq!(MutationConfig::default().validate(), Ok(()));
    }

    proptest! {
        #[test]
        fn reflection_keeps_genes_in_unit_interval(
            start in 0.0f64..=1.0,
            sigma in 0.0f64..10.0,
            seed in any::<u64>(),
        ) {
            let cfg = MutationConfig { sigma, gene_probability: 1.0, bounds: Bounds::Reflect };
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut genes = vec![start; 64];
            for _ in 0..20 {
                cfg.mutate(&mut genes, &mut rng);
                prop_assert!(genes.iter().all(|g| (0.0..=1.0).contains(g)));
            }
        }

        #[test]
        fn reflection_is_a_mirror(x in -50.0f64..50.0) {
            let r = Bounds::Reflect;
            prop_assert!((r.apply(x) - r.apply(-x)).abs() < 1e-9);
            prop_assert!((r.apply(x) - r.apply(x + 2.0)).abs() < 1e-9);
            prop_assert!((r.apply(1.0 + x.abs().fract()) - (1.0 - x.abs().fract())).abs() < 1e-9);
        }
    }
}
