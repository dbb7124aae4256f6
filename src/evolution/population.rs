//! Population size from gait complexity (paper §3.3).
//!
//! The paper: 8 at complexity 0, 64 at complexity 1, linear in between, rounded to the nearest
//! power of two. "Nearest" is taken in log₂ space — `2^round(log₂(8 + 56·c))` — because powers of
//! two are spaced geometrically: the switch from 2^k to 2^(k+1) happens at 2^(k+½) (e.g. 32·√2 ≈
//! 45.25), not at the arithmetic midpoint 1.5·2^k. The two readings differ only for c in
//! (0.0591, 0.0714], (0.2612, 0.2857] and (0.6652, 0.7143]; on the 10 % grid only at c = 0.7,
//! which gives 64 here (32 in linear space). An exact tie in log₂ space rounds up (`f64::round`
//! rounds halves away from zero); it needs 8 + 56·c = 2^(k+½), which no decimal complexity hits.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// How the linear size 8 + 56·c is rounded to a power of two.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum PopulationRounding {
    /// Nearest in log₂ space, `2^round(log₂(8 + 56·c))`: the geometric midpoint switches
    /// (dyret's default; what experiments written before the option had).
    #[default]
    Log2,
    /// Nearest by absolute difference (the paper's literal reading; 0.7 → 32, not 64).
    Linear,
}

/// Population at complexity 0.
pub const MIN_POPULATION: f64 = 8.0;
/// Population at complexity 1.
pub const MAX_POPULATION: f64 = 64.0;

/// A complexity outside [0, 1] (or NaN).
#[derive(Debug, Clone, Copy, PartialEq, Error)]
#[error("gait complexity must be in [0, 1], got {0}")]
pub struct ComplexityError(pub f64);

/// The linear, unrounded size 8 + 56·c.
pub fn linear_population(complexity: f64) -> Result<f64, ComplexityError> {
    if !(0.0..=1.0).contains(&complexity) {
        return Err(ComplexityError(complexity));
    }
    Ok(MIN_POPULATION + (MAX_POPULATION - MIN_POPULATION) * complexity)
}

/// The paper's population size for a complexity in [0, 1]: a power of two from 8 to 64.
/// Callers wanting another size simply put it in the engine's configuration.
pub fn population_for_complexity(complexity: f64) -> Result<usize, ComplexityError> {
    population_rounded(complexity, PopulationRounding::Log2)
}

/// The population size for a complexity in [0, 1] under a rounding rule.
pub fn population_rounded(
    complexity: f64,
    rounding: PopulationRounding,
) -> Result<usize, ComplexityError> {
    let linear = linear_population(complexity)?;
    Ok(match rounding {
        PopulationRounding::Log2 => {
            let exponent = linear.log2().round();
            // exponent is in [3, 6], so the shift cannot overflow.
            1usize << (exponent as u32)
        }
        PopulationRounding::Linear => {
            // Ties (1.5·2^k, e.g. 12 or 24) round up, as `f64::round` would.
            let mut best = 8usize;
            for p in [16usize, 32, 64] {
                if (p as f64 - linear).abs() <= (best as f64 - linear).abs() {
                    best = p;
                }
            }
            best
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_at_every_ten_percent() {
        // c, linear size, chosen size, what linear-space rounding would give.
        let table: [(f64, f64, usize, usize); 11] = [
            (0.0, 8.0, 8, 8),
            (0.1, 13.6, 16, 16),
            (0.2, 19.2, 16, 16),
            (0.3, 24.8, 32, 32),
            (0.4, 30.4, 32, 32),
            (0.5, 36.0, 32, 32),
            (0.6, 41.6, 32, 32),
            (0.7, 47.2, 64, 32),
            (0.8, 52.8, 64, 64),
            (0.9, 58.4, 64, 64),
            (1.0, 64.0, 64, 64),
        ];
        for (c, linear, size, linear_space) in table {
            let l = linear_population(c).unwrap();
            assert!((l - linear).abs() < 1e-9, "c={c}: {l}");
            assert_eq!(population_for_complexity(c).unwrap(), size, "c={c}");
            // The linear-space reading, by brute force over the candidates, for the record.
            let nearest_linear = [8usize, 16, 32, 64]
                .into_iter()
                .min_by(|a, b| (*a as f64 - l).abs().total_cmp(&(*b as f64 - l).abs()))
                .unwrap();
            assert_eq!(nearest_linear, linear_space, "c={c}");
            assert_eq!(
                population_rounded(c, PopulationRounding::Linear).unwrap(),
                linear_space,
                "c={c}"
            );
        }
    }

    #[test]
    fn switches_at_the_geometric_midpoints() {
        // 8 + 56c = 32·√2 at c ≈ 0.66519.
        let c_switch = (32.0 * std::f64::consts::SQRT_2 - 8.0) / 56.0;
        assert_eq!(population_for_complexity(c_switch - 1e-9).unwrap(), 32);
        assert_eq!(population_for_complexity(c_switch + 1e-9).unwrap(), 64);
        let c_switch = (8.0 * std::f64::consts::SQRT_2 - 8.0) / 56.0;
        assert_eq!(population_for_complexity(c_switch - 1e-9).unwrap(), 8);
        assert_eq!(population_for_complexity(c_switch + 1e-9).unwrap(), 16);
    }

    #[test]
    fn rejects_out_of_range() {
        assert_eq!(population_for_complexity(1.01), Err(ComplexityError(1.01)));
        assert!(population_for_complexity(-0.1).is_err());
        assert!(population_for_complexity(f64::NAN).is_err());
    }
}
