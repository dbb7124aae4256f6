//! Crowding distance within one front (Deb 2002).

/// Crowding distances of the members of `front` (indices into `points`), in the order of `front`.
///
/// Per objective the members are ordered by value (ties by index, so the result is deterministic);
/// the first and last are infinitely far, and every interior member adds
/// (next − previous) / (max − min), or 0 when that objective's range in the front is 0.
/// Fronts of one or two members are all boundary points.
pub fn crowding_distances<P: AsRef<[f64]>>(points: &[P], front: &[usize]) -> Vec<f64> {
    let n = front.len();
    let mut distance = vec![0.0; n];
    if n == 0 {
        return distance;
    }
    let objectives = points[front[0]].as_ref().len();
    // Positions into `front`, reordered per objective.
    let mut order: Vec<usize> = (0..n).collect();
    for m in 0..objectives {
        let value = |k: usize| points[front[k]].as_ref()[m];
        order.sort_by(|&a, &b| value(a).total_cmp(&value(b)).then(front[a].cmp(&front[b])));
        let (first, last) = (order[0], order[n - 1]);
        distance[first] = f64::INFINITY;
        distance[last] = f64::INFINITY;
        let range = value(last) - value(first);
        if range > 0.0 {
            for w in order.windows(3) {
                distance[w[1]] += (value(w[2]) - value(w[0])) / range;
            }
        }
    }
    distance
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Independent reference: a member's rank per objective is found by counting, its neighbours by
    /// searching for the members ranked one below and one above.
    #[allow(clippy::needless_range_loop)] // index loops mirror the definition
    fn brute_force(points: &[Vec<f64>], front: &[usize]) -> Vec<f64> {
        let n = front.len();
        let m_count = points[front[0]].len();
        let mut d = vec![0.0; n];
        for m in 0..m_count {
            let key = |k: usize| (points[front[k]][m], front[k]);
            let less = |a: (f64, usize), b: (f64, usize)| a.0 < b.0 || (a.0 == b.0 && a.1 < b.1);
            let rank = |k: usize| (0..n).filter(|&j| less(key(j), key(k))).count();
            let min = (0..n).map(|k| key(k).0).fold(f64::INFINITY, f64::min);
            let max = (0..n).map(|k| key(k).0).fold(f64::NEG_INFINITY, f64::max);
            for k in 0..n {
                let r = rank(k);
                if r == 0 || r == n - 1 {
                    d[k] = f64::INFINITY;
                } else if max > min {
                    let prev = (0..n).find(|&j| rank(j) == r - 1).unwrap();
                    let next = (0..n).find(|&j| rank(j) == r + 1).unwrap();
                    d[k] += (key(next).0 - key(prev).0) / (max - min);
                }
            }
        }
        d
    }

    fn assert_close(a: &[f64], b: &[f64]) -> Result<(), TestCaseError> {
        prop_assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            if x.is_infinite() || y.is_infinite() {
                prop_assert_eq!(x, y);
            } else {
                prop_assert!((x - y).abs() < 1e-12, "{} vs {}", x, y);
            }
        }
        Ok(())
    }

    proptest! {
        #[test]
        fn matches_brute_force_with_ties(
            pts in prop::collection::vec(prop::collection::vec(0i32..4, 2), 1..40),
        ) {
            let points: Vec<Vec<f64>> =
                pts.into_iter().map(|p| p.into_iter().map(f64::from).collect()).collect();
            // A front of every other point, so indices are not simply 0..n.
            let front: Vec<usize> = (0..points.len()).step_by(2).collect();
            assert_close(&crowding_distances(&points, &front), &brute_force(&points, &front))?;
        }

        #[test]
        fn matches_brute_force_continuous(
            points in prop::collection::vec(prop::collection::vec(-10f64..10.0, 3), 1..50),
        ) {
            let front: Vec<usize> = (0..points.len()).collect();
            assert_close(&crowding_distances(&points, &front), &brute_force(&points, &front))?;
        }
    }

    #[test]
    fn hand_computed_front() {
        // On a line x + y = 3: ranges 3 in both; interior (1,2): (2-0)/3 + (3-1)/3 = 4/3.
        let pts = [[0.0, 3.0], [1.0, 2.0], [2.0, 1.0], [3.0, 0.0]];
        let d = crowding_distances(&pts, &[0, 1, 2, 3]);
        assert_eq!(d[0], f64::INFINITY);
        assert_eq!(d[3], f64::INFINITY);
        assert!((d[1] - 4.0 / 3.0).abs() < 1e-12);
        assert!((d[2] - 4.0 / 3.0).abs() < 1e-12);
        assert_eq!(crowding_distances(&pts, &[1, 2]), vec![f64::INFINITY; 2]);
    }

    #[test]
    fn zero_range_contributes_nothing() {
        let pts = [[1.0, 1.0]; 4];
        let d = crowding_distances(&pts, &[0, 1, 2, 3]);
        assert_eq!(d, vec![f64::INFINITY, 0.0, 0.0, f64::INFINITY]);
    }
}
