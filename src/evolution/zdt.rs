//! The ZDT benchmark problems (Zitzler, Deb & Thiele 2000), both objectives minimised, for
//! validating the engine. Genes are in [0, 1]; ZDT4's x₂…xₙ are mapped to [−5, 5].

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::str::FromStr;
use thiserror::Error;

/// One of the five continuous ZDT problems.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Zdt {
    /// Convex front f₂ = 1 − √f₁.
    Zdt1,
    /// Concave front f₂ = 1 − f₁².
    Zdt2,
    /// Disconnected front.
    Zdt3,
    /// ZDT1's front behind 21⁹ local fronts (x₂…xₙ in [−5, 5]).
    Zdt4,
    /// Non-uniform, biased search space, concave front.
    Zdt6,
}

/// A genotype the problem cannot evaluate.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ZdtError {
    /// ZDT needs at least two variables.
    #[error("ZDT needs at least 2 variables, got {0}")]
    TooFewVariables(usize),
    /// A gene outside [0, 1] or NaN.
    #[error("gene {0} is outside [0, 1]")]
    GeneOutOfRange(usize),
    /// Not one of zdt1, zdt2, zdt3, zdt4, zdt6.
    #[error("unknown ZDT problem {0:?}")]
    Unknown(String),
}

impl Zdt {
    /// The customary number of variables: 30 for ZDT1–3, 10 for ZDT4 and ZDT6.
    pub fn default_variables(self) -> usize {
        match self {
            Zdt::Zdt1 | Zdt::Zdt2 | Zdt::Zdt3 => 30,
            Zdt::Zdt4 | Zdt::Zdt6 => 10,
        }
    }

    /// Hypervolume of the true front at reference (1.1, 1.1) (from the project's reference notes).
    pub fn true_front_hypervolume(self) -> f64 {
        match self {
            Zdt::Zdt1 | Zdt::Zdt4 => 0.8767,
            Zdt::Zdt2 => 0.5433,
            Zdt::Zdt3 => 1.3317,
            Zdt::Zdt6 => 0.5079,
        }
    }

    /// The objectives (f₁, f₂), to be minimised, of a genotype in [0, 1]ⁿ.
    pub fn evaluate(self, genes: &[f64]) -> Result<[f64; 2], ZdtError> {
        let n = genes.len();
        if n < 2 {
            return Err(ZdtError::TooFewVariables(n));
        }
        if let Some(i) = genes.iter().position(|g| !(0.0..=1.0).contains(g)) {
            return Err(ZdtError::GeneOutOfRange(i));
        }
        let x1 = genes[0];
        let rest = &genes[1..];
        let m = (n - 1) as f64;
        let (f1, g, h): (f64, f64, fn(f64, f64) -> f64) = match self {
            Zdt::Zdt1 => (x1, 1.0 + 9.0 * rest.iter().sum::<f64>() / m, |f, g| {
                1.0 - (f / g).sqrt()
            }),
            Zdt::Zdt2 => (x1, 1.0 + 9.0 * rest.iter().sum::<f64>() / m, |f, g| {
                1.0 - (f / g).powi(2)
            }),
            Zdt::Zdt3 => (x1, 1.0 + 9.0 * rest.iter().sum::<f64>() / m, |f, g| {
                1.0 - (f / g).sqrt() - (f / g) * (10.0 * PI * f).sin()
            }),
            Zdt::Zdt4 => {
                let g = 1.0
                    + 10.0 * m
                    + rest
                        .iter()
                        .map(|&u| {
                            let x = 10.0 * u - 5.0;
                            x * x - 10.0 * (4.0 * PI * x).cos()
                        })
                        .sum::<f64>();
                (x1, g, |f, g| 1.0 - (f / g).sqrt())
            }
            Zdt::Zdt6 => {
                let f1 = 1.0 - (-4.0 * x1).exp() * (6.0 * PI * x1).sin().powi(6);
                let g = 1.0 + 9.0 * (rest.iter().sum::<f64>() / m).powf(0.25);
                (f1, g, |f, g| 1.0 - (f / g).powi(2))
            }
        };
        Ok([f1, g * h(f1, g)])
    }
}

impl FromStr for Zdt {
    type Err = ZdtError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "zdt1" => Ok(Zdt::Zdt1),
            "zdt2" => Ok(Zdt::Zdt2),
            "zdt3" => Ok(Zdt::Zdt3),
            "zdt4" => Ok(Zdt::Zdt4),
            "zdt6" => Ok(Zdt::Zdt6),
            _ => Err(ZdtError::Unknown(s.to_string())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evolution::asktell::{Nsga2, Nsga2Config};
    use crate::evolution::hypervolume::{hypervolume_2d_min, ZDT_REFERENCE};
    use crate::evolution::mutation::{Bounds, MutationConfig};

    #[test]
    fn known_values() {
        let mut x = vec![0.0; 30];
        x[0] = 0.25;
        assert_eq!(Zdt::Zdt1.evaluate(&x).unwrap(), [0.25, 0.5]);
        assert_eq!(Zdt::Zdt2.evaluate(&x).unwrap(), [0.25, 0.9375]);
        let [_, f2] = Zdt::Zdt3.evaluate(&x).unwrap();
        assert!((f2 - (0.5 - 0.25 * (2.5 * PI).sin())).abs() < 1e-12);
        // ZDT4 optimum: x₂…ₙ = 0 in the domain, gene 0.5.
        let mut x4 = vec![0.5; 10];
        x4[0] = 0.25;
        let [f1, f2] = Zdt::Zdt4.evaluate(&x4).unwrap();
        assert!(
            (f1 - 0.25).abs() < 1e-12 && (f2 - 0.5).abs() < 1e-12,
            "{f2}"
        );
        // ZDT1 with every gene at 1: g = 10.
        assert_eq!(
            Zdt::Zdt1.evaluate(&[1.0; 30]).unwrap(),
            [1.0, 10.0 * (1.0 - 0.1f64.sqrt())]
        );
        let mut x6 = vec![0.0; 10];
        x6[0] = 0.0;
        assert_eq!(Zdt::Zdt6.evaluate(&x6).unwrap(), [1.0, 0.0]);
        assert_eq!(
            Zdt::Zdt1.evaluate(&[0.5]),
            Err(ZdtError::TooFewVariables(1))
        );
        assert_eq!(
            Zdt::Zdt1.evaluate(&[0.5, 1.5]),
            Err(ZdtError::GeneOutOfRange(1))
        );
        assert_eq!("ZDT6".parse::<Zdt>(), Ok(Zdt::Zdt6));
        assert!("zdt5".parse::<Zdt>().is_err());
    }

    #[test]
    fn sampled_true_fronts_match_the_reference_hypervolumes() {
        // Dense samples of each true front (g = 1) approach the tabulated hypervolumes.
        for problem in [Zdt::Zdt1, Zdt::Zdt2, Zdt::Zdt3, Zdt::Zdt4, Zdt::Zdt6] {
            let n = problem.default_variables();
            let optimum_rest = if problem == Zdt::Zdt4 { 0.5 } else { 0.0 };
            let pts: Vec<[f64; 2]> = (0..=20_000)
                .map(|i| {
                    let mut x = vec![optimum_rest; n];
                    x[0] = f64::from(i) / 20_000.0;
                    problem.evaluate(&x).unwrap()
                })
                .collect();
            let hv = hypervolume_2d_min(&pts, ZDT_REFERENCE).unwrap();
            let want = problem.true_front_hypervolume();
            assert!((hv - want).abs() < 1e-3, "{problem:?}: {hv} vs {want}");
        }
    }

    /// Runs NSGA-II on a ZDT problem and returns the final front's hypervolume at (1.1, 1.1).
    pub(crate) fn run(problem: Zdt, cfg: Nsga2Config, evaluations: u64, seed: u64) -> f64 {
        let mut engine = Nsga2::new(cfg, seed).unwrap();
        while engine.evaluations() < evaluations {
            for c in engine.ask() {
                let [f1, f2] = problem.evaluate(&c.genotype).unwrap();
                engine.tell(c.id, &[-f1, -f2]).unwrap();
            }
        }
        let front: Vec<[f64; 2]> = engine
            .pareto_front()
            .iter()
            .map(|p| [-p.objectives[0], -p.objectives[1]])
            .collect();
        hypervolume_2d_min(&front, ZDT_REFERENCE).unwrap()
    }

    #[test]
    fn zdt1_median_hypervolume_over_five_seeds() {
        // The acceptance run: 30 variables, μ = 100, 25,000 evaluations, σ = 1/6,
        // gene probability 1/30, clamping. Runs in about a second at the test profile's opt-level.
        let cfg = Nsga2Config {
            population_size: 100,
            genotype_len: 30,
            objectives: 2,
            mutation: MutationConfig {
                sigma: 1.0 / 6.0,
                gene_probability: 1.0 / 30.0,
                bounds: Bounds::Clamp,
            },
            crossover: None,
            unique_genotypes: true,
        };
        let mut hvs: Vec<f64> = (1..=5)
            .map(|seed| run(Zdt::Zdt1, cfg.clone(), 25_000, seed))
            .collect();
        hvs.sort_by(f64::total_cmp);
        let median = hvs[2];
        assert!(median >= 0.86, "median {median}, all {hvs:?}");
        assert!(
            hvs[4] <= 0.8767 + 1e-9,
            "cannot beat the true front: {hvs:?}"
        );
    }
}
