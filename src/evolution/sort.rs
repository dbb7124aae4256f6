//! Pareto dominance and non-dominated sorting, for maximised objectives.
//!
//! Two sorts give identical fronts: [`non_dominated_sort`] is Deb's general O(M·N²) algorithm and
//! [`non_dominated_sort_2d`] the O(N log N) sweep for two objectives (Jensen 2003 style). Every front
//! lists its members' indices in ascending order, so callers are deterministic whichever sort ran.

/// Whether `a` weakly dominates `b` (objectives maximised): no worse in any objective. Equal
/// points weakly dominate each other.
pub fn weakly_dominates(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| x >= y)
}

/// Whether `a` Pareto-dominates `b` when every objective is maximised: `a` is no worse in all
/// objectives and strictly better in at least one. Identical points do not dominate each other.
///
/// Slices of different lengths are compared over their common prefix.
pub fn dominates(a: &[f64], b: &[f64]) -> bool {
    let mut strictly_better = false;
    for (x, y) in a.iter().zip(b) {
        if x < y {
            return false;
        }
        if x > y {
            strictly_better = true;
        }
    }
    strictly_better
}

/// Deb's fast non-dominated sort (O(M·N²)) for any number of maximised objectives.
///
/// Returns the fronts best first; each front holds indices into `points` in ascending order.
/// Objectives must be comparable (no NaN); the engine rejects non-finite values before sorting.
pub fn non_dominated_sort<P: AsRef<[f64]>>(points: &[P]) -> Vec<Vec<usize>> {
    let n = points.len();
    // dominated_by_count[i]: how many points dominate i; dominates_list[i]: the points i dominates.
    let mut dominated_by_count = vec![0usize; n];
    let mut dominates_list: Vec<Vec<usize>> = vec![Vec::new(); n];
    for i in 0..n {
        for j in (i + 1)..n {
            let (a, b) = (points[i].as_ref(), points[j].as_ref());
            if dominates(a, b) {
                dominates_list[i].push(j);
                dominated_by_count[j] += 1;
            } else if dominates(b, a) {
                dominates_list[j].push(i);
                dominated_by_count[i] += 1;
            }
        }
    }
    let mut fronts = Vec::new();
    let mut current: Vec<usize> = (0..n).filter(|&i| dominated_by_count[i] == 0).collect();
    while !current.is_empty() {
        let mut next = Vec::new();
        for &i in &current {
            for &j in &dominates_list[i] {
                dominated_by_count[j] -= 1;
                if dominated_by_count[j] == 0 {
                    next.push(j);
                }
            }
        }
        next.sort_unstable();
        fronts.push(current);
        current = next;
    }
    fronts
}

/// Non-dominated sort for two maximised objectives in O(N log N).
///
/// Points are visited by the first objective descending (ties: second objective descending), so a
/// point can only be dominated by points visited before it. Within a front the visited members'
/// second objectives never decrease, so the last member added is the only one to test, and "front k
/// dominates p" holds for a prefix of the fronts, which a binary search finds.
pub fn non_dominated_sort_2d(points: &[[f64; 2]]) -> Vec<Vec<usize>> {
    let mut order: Vec<usize> = (0..points.len()).collect();
    order.sort_by(|&a, &b| {
        let (pa, pb) = (points[a], points[b]);
        pb[0]
            .total_cmp(&pa[0])
            .then(pb[1].total_cmp(&pa[1]))
            .then(a.cmp(&b))
    });
    let mut fronts: Vec<Vec<usize>> = Vec::new();
    // The point most recently added to each front: the member with the largest second objective.
    let mut last: Vec<[f64; 2]> = Vec::new();
    for &i in &order {
        let p = points[i];
        // An earlier-visited q (q0 ≥ p0) dominates p iff q1 > p1, or q1 == p1 and q is not p itself.
        let front_dominates = |q: &[f64; 2]| q[1] > p[1] || (q[1] == p[1] && q[0] != p[0]);
        let k = last.partition_point(front_dominates);
        if k == fronts.len() {
            fronts.push(vec![i]);
            last.push(p);
        } else {
            fronts[k].push(i);
            last[k] = p;
        }
    }
    for front in &mut fronts {
        front.sort_unstable();
    }
    fronts
}

/// The fronts of `points`, using the O(N log N) sort when there are exactly two objectives.
pub fn sort_fronts<P: AsRef<[f64]>>(points: &[P]) -> Vec<Vec<usize>> {
    let two: Option<Vec<[f64; 2]>> = points
        .iter()
        .map(|p| match p.as_ref() {
            [a, b] => Some([*a, *b]),
            _ => None,
        })
        .collect();
    match two {
        Some(two) => non_dominated_sort_2d(&two),
        None => non_dominated_sort(points),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Definition-level reference: repeatedly peel off the points no remaining point dominates.
    fn brute_force_fronts(points: &[Vec<f64>]) -> Vec<Vec<usize>> {
        let mut remaining: Vec<usize> = (0..points.len()).collect();
        let mut fronts = Vec::new();
        while !remaining.is_empty() {
            let front: Vec<usize> = remaining
                .iter()
                .copied()
                .filter(|&i| !remaining.iter().any(|&j| dominates(&points[j], &points[i])))
                .collect();
            remaining.retain(|i| !front.contains(i));
            fronts.push(front);
        }
        fronts
    }

    /// Points on a coarse grid, so ties and exact duplicates are frequent.
    fn grid_points(dims: usize) -> impl Strategy<Value = Vec<Vec<f64>>> {
        prop::collection::vec(prop::collection::vec(0i32..6, dims), 0..60).prop_map(|v| {
            v.into_iter()
                .map(|p| p.into_iter().map(f64::from).collect())
                .collect()
        })
    }

    fn continuous_points(dims: usize) -> impl Strategy<Value = Vec<Vec<f64>>> {
        prop::collection::vec(prop::collection::vec(-1e3f64..1e3, dims), 0..80)
    }

    proptest! {
        #[test]
        fn general_sort_matches_brute_force_on_grids(points in grid_points(3)) {
            prop_assert_eq!(non_dominated_sort(&points), brute_force_fronts(&points));
        }

        #[test]
        fn general_sort_matches_brute_force_continuous(points in continuous_points(4)) {
            prop_assert_eq!(non_dominated_sort(&points), brute_force_fronts(&points));
        }

        #[test]
        fn sort_2d_matches_brute_force_with_ties(points in grid_points(2)) {
            let two: Vec<[f64; 2]> = points.iter().map(|p| [p[0], p[1]]).collect();
            prop_assert_eq!(non_dominated_sort_2d(&two), brute_force_fronts(&points));
        }

        #[test]
        fn sort_2d_matches_brute_force_continuous(points in continuous_points(2)) {
            let two: Vec<[f64; 2]> = points.iter().map(|p| [p[0], p[1]]).collect();
            prop_assert_eq!(non_dominated_sort_2d(&two), brute_force_fronts(&points));
        }
    }

    #[test]
    fn dominance_basics() {
        assert!(dominates(&[1.0, 1.0], &[0.0, 1.0]));
        assert!(!dominates(&[0.0, 1.0], &[1.0, 1.0]));
        assert!(!dominates(&[1.0, 0.0], &[0.0, 1.0]));
        assert!(!dominates(&[1.0, 1.0], &[1.0, 1.0]));
        // Weak dominance: equal points count.
        assert!(weakly_dominates(&[1.0, 1.0], &[1.0, 1.0]));
        assert!(weakly_dominates(&[1.0, 1.0], &[0.0, 1.0]));
        assert!(!weakly_dominates(&[1.0, 0.0], &[0.0, 1.0]));
    }

    #[test]
    fn duplicates_share_a_front() {
        let pts = [[1.0, 1.0], [1.0, 1.0], [0.0, 0.0], [0.0, 0.0], [2.0, 0.0]];
        assert_eq!(non_dominated_sort_2d(&pts), vec![vec![0, 1, 4], vec![2, 3]]);
        assert_eq!(sort_fronts(&pts), non_dominated_sort(&pts));
    }
}
