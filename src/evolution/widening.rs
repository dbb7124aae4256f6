//! Widening the search during a run: genes re-expressed in wider ranges, keeping phenotypes.
//!
//! The engine works on genes in [0, 1]; a problem maps gene `g` of a range `(lo, hi)` to the
//! value `lo + g·(hi − lo)` ([`decode`], the gait's mapping). A [`Widening`] replaces every
//! gene's range by one that contains it, at a generation boundary. Each individual keeps its
//! phenotype: its gene becomes `g′ = (v − lo′)/(hi′ − lo′)` for its value `v`, and because
//! genes are stored (not values) that is exact only up to rounding. [`reexpress`] therefore
//! searches the floating-point neighbours of that quotient for the gene whose decoded value is
//! nearest to `v`: the value is kept to within one unit in the last place at the scale of the
//! new range, `|v′ − v| ≤ ulp(max(|lo′|, |hi′|))` — for the gait's ±150 mm parameters about
//! 3·10⁻¹⁴ mm. A gene whose range does not change is kept bit for bit.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The value gene `g` selects in the range `(lo, hi)`: `lo + g·(hi − lo)`.
#[inline]
pub fn decode(g: f64, (lo, hi): (f64, f64)) -> f64 {
    lo + g * (hi - lo)
}

/// Floating-point neighbours of the ideal gene tried on each side (the quotient is within a
/// couple of ulps of the best gene; more costs nothing that matters, once per switch).
const NEIGHBOURS: u32 = 8;

/// The gene in `to` whose value is nearest to the value gene `g` has in `from` (ties: the
/// gene nearer the quotient). Identical ranges keep `g` bit for bit; a range of zero width
/// keeps `g` too (every gene means the same value there).
pub fn reexpress(g: f64, from: (f64, f64), to: (f64, f64)) -> f64 {
    if from.0.to_bits() == to.0.to_bits() && from.1.to_bits() == to.1.to_bits() {
        return g;
    }
    let width = to.1 - to.0;
    if width <= 0.0 {
        return g;
    }
    let value = decode(g, from);
    let ideal = ((value - to.0) / width).clamp(0.0, 1.0);
    let error = |gene: f64| (decode(gene, to) - value).abs();
    let mut best = ideal;
    let mut best_error = error(ideal);
    for direction in [f64::next_up, f64::next_down] {
        let mut gene = ideal;
        for _ in 0..NEIGHBOURS {
            gene = direction(gene);
            if !(0.0..=1.0).contains(&gene) {
                break;
            }
            let e = error(gene);
            if e < best_error {
                best = gene;
                best_error = e;
            }
        }
    }
    best
}

/// One switch of a schedule: after the generation that brings the run's kept evaluations to at
/// least `after_evaluations`, every gene's range widens from `from` to `to` and the population
/// becomes `population_size`.
///
/// The population grows through breeding: the first generation after the switch has
/// `population_size` children, drawn by the usual tournaments from the (re-expressed) parents,
/// and survival keeps `population_size` of parents and children. No individual is added
/// without an evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Widening {
    /// The switch happens at the first generation end with at least this many evaluations.
    pub after_evaluations: u64,
    /// μ = λ from the switch on.
    pub population_size: usize,
    /// Per gene, its range before the switch.
    pub from: Vec<(f64, f64)>,
    /// Per gene, its range after the switch (containing `from`'s).
    pub to: Vec<(f64, f64)>,
}

/// A schedule the engine cannot follow.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum WideningError {
    /// Switch points must increase and be positive.
    #[error("switch {index} at {after} evaluations does not come after the one before it")]
    NotIncreasing {
        /// Which switch.
        index: usize,
        /// Its evaluation count.
        after: u64,
    },
    /// Ranges for another number of genes.
    #[error("switch {index} has ranges for {got} genes, the genotype has {expected}")]
    GeneCount {
        /// Which switch.
        index: usize,
        /// Ranges given.
        got: usize,
        /// Genes per genotype.
        expected: usize,
    },
    /// A range that narrows, or is not finite and ordered.
    #[error(
        "switch {index}: gene {gene}'s range {to:?} does not contain {from:?} (schedules only \
         widen)"
    )]
    Narrows {
        /// Which switch.
        index: usize,
        /// Which gene.
        gene: usize,
        /// The range before.
        from: (f64, f64),
        /// The range after.
        to: (f64, f64),
    },
    /// The ranges a switch starts from are not the ones the switch before it ended with.
    #[error("switch {index} does not start from the ranges switch {} ended with", index - 1)]
    Discontinuous {
        /// Which switch.
        index: usize,
    },
    /// A population that shrinks (or is too small to breed).
    #[error("switch {index}: population {population} is below the {before} before it")]
    Shrinks {
        /// Which switch.
        index: usize,
        /// The population after it.
        population: usize,
        /// The population before it.
        before: usize,
    },
}

/// Checks a schedule for a genotype of `genes` genes starting at population `population`.
///
/// # Errors
/// The first rule the schedule breaks.
pub fn validate_schedule(
    schedule: &[Widening],
    genes: usize,
    population: usize,
) -> Result<(), WideningError> {
    let mut previous_after = 0;
    let mut previous_population = population;
    for (index, w) in schedule.iter().enumerate() {
        if w.after_evaluations <= previous_after {
            return Err(WideningError::NotIncreasing {
                index,
                after: w.after_evaluations,
            });
        }
        for got in [w.from.len(), w.to.len()] {
            if got != genes {
                return Err(WideningError::GeneCount {
                    index,
                    got,
                    expected: genes,
                });
            }
        }
        for (gene, (&from, &to)) in w.from.iter().zip(&w.to).enumerate() {
            let ordered = |r: (f64, f64)| r.0.is_finite() && r.1.is_finite() && r.0 <= r.1;
            if !(ordered(from) && ordered(to) && to.0 <= from.0 && from.1 <= to.1) {
                return Err(WideningError::Narrows {
                    index,
                    gene,
                    from,
                    to,
                });
            }
        }
        if index > 0 && schedule[index - 1].to != w.from {
            return Err(WideningError::Discontinuous { index });
        }
        if w.population_size < previous_population {
            return Err(WideningError::Shrinks {
                index,
                population: w.population_size,
                before: previous_population,
            });
        }
        previous_after = w.after_evaluations;
        previous_population = w.population_size;
    }
    Ok(())
}

impl Widening {
    /// Re-expresses `genotype` (in `from`'s ranges) in `to`'s, gene by gene.
    pub fn reexpress(&self, genotype: &mut [f64]) {
        for ((g, &from), &to) in genotype.iter_mut().zip(&self.from).zip(&self.to) {
            *g = reexpress(*g, from, to);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ulp(x: f64) -> f64 {
        let x = x.abs();
        x.next_up() - x
    }

    #[test]
    fn identical_ranges_keep_the_gene_bit_for_bit() {
        for g in [0.0, 0.1, 1.0 / 3.0, 1.0] {
            assert_eq!(
                reexpress(g, (0.25, 1.5), (0.25, 1.5)).to_bits(),
                g.to_bits()
            );
        }
    }

    #[test]
    fn a_zero_width_range_keeps_its_value_when_it_opens() {
        // At complexity 0 some gait parameters are pinned to their default (width 0).
        let g = reexpress(0.37, (0.0, 0.0), (-12.5, 12.5));
        assert_eq!(decode(g, (-12.5, 12.5)), 0.0);
    }

    #[test]
    fn values_survive_a_widening_to_within_an_ulp_of_the_range() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..100_000 {
            let a: f64 = rng.random_range(-200.0..200.0);
            let w: f64 = rng.random_range(0.0..100.0);
            let from = (a, a + w);
            let to = (
                a - rng.random_range(0.0..100.0),
                a + w + rng.random_range(0.0..100.0),
            );
            let g: f64 = rng.random();
            let v = decode(g, from);
            let g2 = reexpress(g, from, to);
            assert!((0.0..=1.0).contains(&g2));
            let bound = ulp(to.0.abs().max(to.1.abs()));
            assert!(
                (decode(g2, to) - v).abs() <= bound,
                "{g} in {from:?} → {g2} in {to:?}: {} vs {v}",
                decode(g2, to)
            );
        }
    }

    #[test]
    fn schedules_that_narrow_or_shrink_are_refused() {
        let w = |after, pop, from: (f64, f64), to: (f64, f64)| Widening {
            after_evaluations: after,
            population_size: pop,
            from: vec![from],
            to: vec![to],
        };
        let ok = [w(8, 16, (0.0, 1.0), (-1.0, 2.0))];
        assert_eq!(validate_schedule(&ok, 1, 8), Ok(()));
        assert!(matches!(
            validate_schedule(&[w(8, 16, (0.0, 1.0), (0.1, 2.0))], 1, 8),
            Err(WideningError::Narrows { .. })
        ));
        assert!(matches!(
            validate_schedule(&[w(8, 4, (0.0, 1.0), (0.0, 2.0))], 1, 8),
            Err(WideningError::Shrinks { .. })
        ));
        assert!(matches!(
            validate_schedule(&[w(0, 8, (0.0, 1.0), (0.0, 2.0))], 1, 8),
            Err(WideningError::NotIncreasing { .. })
        ));
        assert!(matches!(
            validate_schedule(
                &[
                    w(8, 8, (0.0, 1.0), (0.0, 2.0)),
                    w(16, 8, (0.0, 1.5), (0.0, 3.0))
                ],
                1,
                8
            ),
            Err(WideningError::Discontinuous { index: 1 })
        ));
    }
}
