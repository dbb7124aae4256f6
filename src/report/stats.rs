//! The statistics `dyret report` uses to compare complexities at a budget: rank tests that
//! assume nothing about the hypervolume's distribution, a multiple-comparison correction, the
//! bootstrap probability of being best, and intervals for the means.
//!
//! Every test is two-sided and computes what SciPy's function of the same name computes with
//! its default options (the test suite checks them against values SciPy printed):
//! - [`kruskal_wallis`]: `scipy.stats.kruskal` (independent samples; ties corrected);
//! - [`friedman`]: `scipy.stats.friedmanchisquare` (a paired design, blocked by run);
//! - [`mann_whitney_u`]: `scipy.stats.mannwhitneyu` (exact when a sample has at most 8 values
//!   and there are no ties, else the normal approximation with tie and continuity corrections);
//! - [`wilcoxon_signed_rank`]: `scipy.stats.wilcoxon` (zeros dropped; for up to 50 pairs exact
//!   without ties or zeros and an exact permutation test with them for up to 13 pairs — zeros
//!   counted —, else the normal approximation without continuity correction);
//! - [`holm`]: Holm's step-down adjustment of p-values;
//! - [`t_interval95`]: the mean's 95 % interval from Student's t.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use statrs::distribution::{ChiSquared, ContinuousCDF, Normal, StudentsT};

/// A test's statistic and two-sided p-value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Test {
    /// The statistic, as SciPy reports it.
    pub statistic: f64,
    /// The p-value.
    pub p_value: f64,
}

/// Average ranks (1-based) of `values` and the sizes of their groups of ties (only groups of
/// two or more).
pub fn ranks(values: &[f64]) -> (Vec<f64>, Vec<usize>) {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
    let mut ranks = vec![0.0; values.len()];
    let mut ties = Vec::new();
    let mut i = 0;
    while i < order.len() {
        let mut j = i + 1;
        while j < order.len() && values[order[j]] == values[order[i]] {
            j += 1;
        }
        // Positions i..j (0-based) share the average of ranks i+1..=j.
        let average = (i + j + 1) as f64 / 2.0;
        for &k in &order[i..j] {
            ranks[k] = average;
        }
        if j - i > 1 {
            ties.push(j - i);
        }
        i = j;
    }
    (ranks, ties)
}

fn tie_sum(ties: &[usize]) -> f64 {
    ties.iter().map(|&t| (t * t * t - t) as f64).sum()
}

fn finite(values: &[f64]) -> bool {
    values.iter().all(|v| v.is_finite())
}

fn chi2_sf(statistic: f64, df: f64) -> Option<f64> {
    let dist = ChiSquared::new(df).ok()?;
    Some(dist.sf(statistic))
}

fn normal_sf(z: f64) -> f64 {
    // Normal::new(0, 1) cannot fail.
    Normal::new(0.0, 1.0).map(|n| n.sf(z)).unwrap_or(f64::NAN)
}

/// The Kruskal–Wallis H test that independent samples come from one distribution. `None` with
/// fewer than two groups, an empty group, a non-finite value, or all values equal.
pub fn kruskal_wallis(groups: &[Vec<f64>]) -> Option<Test> {
    if groups.len() < 2 || groups.iter().any(|g| g.is_empty() || !finite(g)) {
        return None;
    }
    let all: Vec<f64> = groups.iter().flatten().copied().collect();
    let n = all.len() as f64;
    let (r, ties) = ranks(&all);
    let mut at = 0;
    let mut sum = 0.0;
    for g in groups {
        let rs: f64 = r[at..at + g.len()].iter().sum();
        sum += rs * rs / g.len() as f64;
        at += g.len();
    }
    let h = 12.0 / (n * (n + 1.0)) * sum - 3.0 * (n + 1.0);
    let correction = 1.0 - tie_sum(&ties) / (n * n * n - n);
    if correction <= 0.0 {
        return None;
    }
    let statistic = h / correction;
    Some(Test {
        statistic,
        p_value: chi2_sf(statistic, (groups.len() - 1) as f64)?,
    })
}

/// The Friedman test for a paired design: `blocks[b][t]` is treatment `t`'s value in block
/// (run) `b`. `None` with fewer than three treatments (SciPy's limit), fewer than two blocks,
/// ragged blocks, a non-finite value, or every block all ties.
pub fn friedman(blocks: &[Vec<f64>]) -> Option<Test> {
    let k = blocks.first()?.len();
    if k < 3 || blocks.len() < 2 || blocks.iter().any(|b| b.len() != k || !finite(b)) {
        return None;
    }
    let n = blocks.len() as f64;
    let kf = k as f64;
    let mut column_sums = vec![0.0; k];
    let mut ties = 0.0;
    for b in blocks {
        let (r, t) = ranks(b);
        for (s, v) in column_sums.iter_mut().zip(r) {
            *s += v;
        }
        ties += tie_sum(&t);
    }
    let correction = 1.0 - ties / (kf * (kf * kf - 1.0) * n);
    if correction <= 0.0 {
        return None;
    }
    let ssbn: f64 = column_sums.iter().map(|s| s * s).sum();
    let statistic = (12.0 / (kf * n * (kf + 1.0)) * ssbn - 3.0 * n * (kf + 1.0)) / correction;
    Some(Test {
        statistic,
        p_value: chi2_sf(statistic, kf - 1.0)?,
    })
}

/// Number of arrangements giving each Mann–Whitney U from 0 to n1·n2.
fn mwu_counts(n1: usize, n2: usize) -> Vec<f64> {
    // f[i][j][u]: arrangements of i values of x and j of y with U = u (x above y pairs).
    let max = n1 * n2;
    let mut f: Vec<Vec<Vec<f64>>> = vec![vec![Vec::new(); n2 + 1]; n1 + 1];
    for i in 0..=n1 {
        for j in 0..=n2 {
            let mut row = vec![0.0; i * j + 1];
            if i == 0 || j == 0 {
                row[0] = 1.0;
            } else {
                // The largest value is an x (it beats all j y's) or a y.
                for (u, c) in f[i - 1][j].iter().enumerate() {
                    row[u + j] += c;
                }
                for (u, c) in f[i][j - 1].iter().enumerate() {
                    row[u] += c;
                }
            }
            f[i][j] = row;
        }
    }
    let mut out = std::mem::take(&mut f[n1][n2]);
    out.resize(max + 1, 0.0);
    out
}

/// The two-sided Mann–Whitney U test of independent samples `x` and `y`; the statistic is x's
/// U. `None` if a sample is empty or a value not finite.
pub fn mann_whitney_u(x: &[f64], y: &[f64]) -> Option<Test> {
    if x.is_empty() || y.is_empty() || !finite(x) || !finite(y) {
        return None;
    }
    let (n1, n2) = (x.len(), y.len());
    let all: Vec<f64> = x.iter().chain(y).copied().collect();
    let (r, ties) = ranks(&all);
    let r1: f64 = r[..n1].iter().sum();
    let u1 = r1 - (n1 * (n1 + 1)) as f64 / 2.0;
    let u2 = (n1 * n2) as f64 - u1;
    let u = u1.max(u2);
    let exact = !(n1 > 8 && n2 > 8) && ties.is_empty();
    let p = if exact {
        let counts = mwu_counts(n1, n2);
        let total: f64 = counts.iter().sum();
        // U is an integer without ties.
        let from = u.round() as usize;
        2.0 * counts[from.min(counts.len())..].iter().sum::<f64>() / total
    } else {
        let n = (n1 + n2) as f64;
        let mu = (n1 * n2) as f64 / 2.0;
        let s = ((n1 * n2) as f64 / 12.0 * ((n + 1.0) - tie_sum(&ties) / (n * (n - 1.0)))).sqrt();
        if s == 0.0 {
            return None;
        }
        2.0 * normal_sf((u - mu - 0.5) / s)
    };
    Some(Test {
        statistic: u1,
        p_value: p.min(1.0),
    })
}

/// The two-sided Wilcoxon signed-rank test of paired samples (`x[i]` with `y[i]`); the
/// statistic is the smaller of the positive and negative rank sums. `None` if the lengths
/// differ, a value is not finite, or every pair is equal.
pub fn wilcoxon_signed_rank(x: &[f64], y: &[f64]) -> Option<Test> {
    if x.len() != y.len() || !finite(x) || !finite(y) {
        return None;
    }
    let all: Vec<f64> = x.iter().zip(y).map(|(a, b)| a - b).collect();
    let zeros = all.iter().filter(|d| **d == 0.0).count();
    let d: Vec<f64> = all.into_iter().filter(|d| *d != 0.0).collect();
    if d.is_empty() {
        return None;
    }
    let n = d.len();
    let magnitudes: Vec<f64> = d.iter().map(|v| v.abs()).collect();
    let (r, ties) = ranks(&magnitudes);
    let r_plus: f64 = r
        .iter()
        .zip(&d)
        .filter(|(_, v)| **v > 0.0)
        .map(|(r, _)| r)
        .sum();
    let total = (n * (n + 1)) as f64 / 2.0;
    let r_minus = total - r_plus;
    let pairs = n + zeros;
    let p = if pairs <= 50 && ties.is_empty() && zeros == 0 {
        // Exact: the number of sign assignments with each positive rank sum.
        let max = n * (n + 1) / 2;
        let mut counts = vec![0.0f64; max + 1];
        counts[0] = 1.0;
        for rank in 1..=n {
            for s in (rank..=max).rev() {
                counts[s] += counts[s - rank];
            }
        }
        let all: f64 = counts.iter().sum();
        let k = r_plus.round() as usize;
        let upper: f64 = counts[k..].iter().sum::<f64>() / all;
        let lower: f64 = counts[..=k].iter().sum::<f64>() / all;
        2.0 * upper.min(lower)
    } else if pairs <= 13 {
        // Ties or zeros: every sign assignment of the ranks, as SciPy's permutation test.
        let observed = r_plus;
        let gamma = (1e-14 * observed).abs();
        let (mut ge, mut le) = (0u64, 0u64);
        let assignments = 1u64 << n;
        for mask in 0..assignments {
            let s: f64 = (0..n).filter(|i| mask >> i & 1 == 1).map(|i| r[i]).sum();
            if s >= observed - gamma {
                ge += 1;
            }
            if s <= observed + gamma {
                le += 1;
            }
        }
        2.0 * ge.min(le) as f64 / assignments as f64
    } else {
        let nf = n as f64;
        let mean = nf * (nf + 1.0) * 0.25;
        let mut var = nf * (nf + 1.0) * (2.0 * nf + 1.0);
        var -= 0.5 * ties.iter().map(|&t| (t * (t * t - 1)) as f64).sum::<f64>();
        let se = (var / 24.0).sqrt();
        if se == 0.0 {
            return None;
        }
        2.0 * normal_sf(((r_plus - mean) / se).abs())
    };
    Some(Test {
        statistic: r_plus.min(r_minus),
        p_value: p.min(1.0),
    })
}

/// Holm's step-down adjustment: each p-value multiplied by the number of hypotheses not yet
/// rejected, made monotone and capped at 1 (the order of the input is kept).
pub fn holm(p: &[f64]) -> Vec<f64> {
    let m = p.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| p[a].total_cmp(&p[b]));
    let mut out = vec![0.0; m];
    let mut running: f64 = 0.0;
    for (i, &k) in order.iter().enumerate() {
        running = running.max(((m - i) as f64 * p[k]).min(1.0));
        out[k] = running;
    }
    out
}

/// The mean's 95 % confidence interval from Student's t; `None` for fewer than two values.
pub fn t_interval95(values: &[f64]) -> Option<(f64, f64)> {
    let n = values.len();
    if n < 2 || !finite(values) {
        return None;
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let sd = (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
    let half = t975(n - 1)? * sd / (n as f64).sqrt();
    Some((mean - half, mean + half))
}

/// The 97.5 % quantile of Student's t with `df` degrees of freedom.
pub fn t975(df: usize) -> Option<f64> {
    let t = StudentsT::new(0.0, 1.0, df as f64).ok()?;
    Some(t.inverse_cdf(0.975))
}

/// The bootstrap probability that each group has the highest mean: `resamples` resamples with
/// replacement — of each group's values on their own (independent samples), or of whole blocks
/// (`paired`: `groups[t][b]` is treatment `t` in block `b`, all of one length). A resample
/// with tied best means shares its vote. Seeded, so a report is reproducible.
pub fn bootstrap_probability_best(
    groups: &[Vec<f64>],
    paired: bool,
    resamples: usize,
    seed: u64,
) -> Vec<f64> {
    let k = groups.len();
    let mut votes = vec![0.0; k];
    if k == 0 || groups.iter().any(|g| g.is_empty()) || resamples == 0 {
        return votes;
    }
    let blocks = groups[0].len();
    let paired = paired && groups.iter().all(|g| g.len() == blocks);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut means = vec![0.0; k];
    let mut picks = vec![0usize; blocks];
    for _ in 0..resamples {
        if paired {
            for p in picks.iter_mut() {
                *p = rng.random_range(0..blocks);
            }
            for (m, g) in means.iter_mut().zip(groups) {
                *m = picks.iter().map(|&i| g[i]).sum::<f64>() / blocks as f64;
            }
        } else {
            for (m, g) in means.iter_mut().zip(groups) {
                let n = g.len();
                *m = (0..n).map(|_| g[rng.random_range(0..n)]).sum::<f64>() / n as f64;
            }
        }
        let best = means.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let winners = means.iter().filter(|&&m| m == best).count() as f64;
        for (v, m) in votes.iter_mut().zip(&means) {
            if *m == best {
                *v += 1.0 / winners;
            }
        }
    }
    votes.iter().map(|v| v / resamples as f64).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranks_average_ties() {
        let (r, t) = ranks(&[3.0, 1.0, 3.0, 2.0, 3.0]);
        assert_eq!(r, vec![4.0, 1.0, 4.0, 2.0, 4.0]);
        assert_eq!(t, vec![3]);
    }

    #[test]
    fn holm_by_hand() {
        let adjusted = holm(&[0.01, 0.04, 0.03, 0.5]);
        // Sorted 0.01, 0.03, 0.04, 0.5 → ×4, ×3, ×2, ×1 → 0.04, 0.09, 0.08→0.09, 0.5.
        let want = [0.04, 0.09, 0.09, 0.5];
        for (a, w) in adjusted.iter().zip(want) {
            assert!((a - w).abs() < 1e-12, "{adjusted:?}");
        }
    }

    #[test]
    fn degenerate_inputs_give_none() {
        assert!(kruskal_wallis(&[vec![1.0, 1.0], vec![1.0]]).is_none());
        assert!(kruskal_wallis(&[vec![1.0]]).is_none());
        assert!(friedman(&[vec![1.0, 2.0], vec![2.0, 1.0]]).is_none());
        assert!(mann_whitney_u(&[], &[1.0]).is_none());
        assert!(wilcoxon_signed_rank(&[1.0, 2.0], &[1.0, 2.0]).is_none());
        assert!(t_interval95(&[1.0]).is_none());
    }

    #[test]
    fn bootstrap_probabilities_sum_to_one_and_find_a_clear_best() {
        let groups = vec![
            vec![1.0, 1.1, 0.9, 1.0],
            vec![5.0, 5.1, 4.9, 5.2],
            vec![1.2, 0.8, 1.0, 1.1],
        ];
        for paired in [false, true] {
            let p = bootstrap_probability_best(&groups, paired, 2000, 7);
            assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-9);
            assert_eq!(p[1], 1.0, "{p:?}");
        }
        // Identical groups share the votes.
        let same = vec![vec![1.0, 2.0, 3.0]; 3];
        let p = bootstrap_probability_best(&same, true, 300, 1);
        assert!(p.iter().all(|v| (v - 1.0 / 3.0).abs() < 1e-9), "{p:?}");
    }
}
