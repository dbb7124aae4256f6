//! Parent selection (binary tournament) and elitist (μ + λ) survival.

use rand::{Rng, RngExt};

use super::crowding::crowding_distances;
use super::sort::{dominates, sort_fronts};

/// Crowding distance of every point, each computed within its own front.
pub fn crowding_per_point<P: AsRef<[f64]>>(points: &[P]) -> Vec<f64> {
    let mut crowding = vec![0.0; points.len()];
    for front in sort_fronts(points) {
        for (&i, d) in front.iter().zip(crowding_distances(points, &front)) {
            crowding[i] = d;
        }
    }
    crowding
}

/// Binary tournament between `a` and `b`: the dominating one wins, else the larger crowding
/// distance, else a fair coin flip (one RNG draw, only in that case).
pub fn tournament<P: AsRef<[f64]>, R: Rng + ?Sized>(
    points: &[P],
    crowding: &[f64],
    a: usize,
    b: usize,
    rng: &mut R,
) -> usize {
    let (pa, pb) = (points[a].as_ref(), points[b].as_ref());
    if dominates(pa, pb) {
        a
    } else if dominates(pb, pa) {
        b
    } else if crowding[a] > crowding[b] {
        a
    } else if crowding[b] > crowding[a] {
        b
    } else if rng.random_bool(0.5) {
        a
    } else {
        b
    }
}

/// Picks `count` parents by binary tournaments, pairing contestants as Deb's NSGA-II does:
/// consecutive entries of shuffled permutations of the population, so with `count` = μ every
/// individual enters exactly two tournaments. More tournaments draw further permutations.
pub fn select_parents<P: AsRef<[f64]>, R: Rng + ?Sized>(
    points: &[P],
    count: usize,
    rng: &mut R,
) -> Vec<usize> {
    let n = points.len();
    if n == 0 {
        return Vec::new();
    }
    let crowding = crowding_per_point(points);
    let mut stream: Vec<usize> = Vec::with_capacity(2 * count + n);
    while stream.len() < 2 * count {
        let mut perm: Vec<usize> = (0..n).collect();
        shuffle(&mut perm, rng);
        stream.extend(perm);
    }
    stream
        .chunks_exact(2)
        .take(count)
        .map(|pair| tournament(points, &crowding, pair[0], pair[1], rng))
        .collect()
}

/// Fisher–Yates shuffle written out, so the sequence of draws is fixed by this code and not by a
/// library's choice of algorithm (resumed runs must replay the same draws).
pub(crate) fn shuffle<T, R: Rng + ?Sized>(items: &mut [T], rng: &mut R) {
    for i in (1..items.len()).rev() {
        let j = rng.random_range(0..=i);
        items.swap(i, j);
    }
}

/// Elitist survival: the indices of the `mu` points kept from a merged parents + children pool.
///
/// Whole fronts are taken while they fit; the front that does not fit is cut by descending
/// crowding distance (computed on that whole front), ties kept in index order. Survivors are
/// listed front by front, each front in ascending index order (the cut front by crowding).
pub fn survivors<P: AsRef<[f64]>>(points: &[P], mu: usize) -> Vec<usize> {
    let mut kept = Vec::with_capacity(mu);
    for front in sort_fronts(points) {
        let room = mu - kept.len();
        if room == 0 {
            break;
        }
        if front.len() <= room {
            kept.extend(front);
        } else {
            let crowding = crowding_distances(points, &front);
            let mut order: Vec<usize> = (0..front.len()).collect();
            // Stable sort: equal crowding keeps the lower index first.
            order.sort_by(|&a, &b| crowding[b].total_cmp(&crowding[a]));
            kept.extend(order.into_iter().take(room).map(|k| front[k]));
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn tournament_prefers_dominance_then_crowding() {
        let pts = [[1.0, 1.0], [0.0, 0.0], [2.0, 0.0], [0.0, 2.0]];
        let crowding = [0.0, 5.0, 1.0, 3.0];
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        assert_eq!(tournament(&pts, &crowding, 0, 1, &mut rng), 0);
        assert_eq!(tournament(&pts, &crowding, 1, 0, &mut rng), 0);
        assert_eq!(tournament(&pts, &crowding, 2, 3, &mut rng), 3);
        assert_eq!(tournament(&pts, &crowding, 3, 2, &mut rng), 3);
    }

    #[test]
    fn tournament_coin_flip_is_fair() {
        let pts = [[1.0, 0.0], [0.0, 1.0]];
        let crowding = [1.0, 1.0];
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let wins = (0..10_000)
            .filter(|_| tournament(&pts, &crowding, 0, 1, &mut rng) == 0)
            .count();
        // Binomial(10000, 0.5): σ = 50; ±300 is six σ.
        assert!((4_700..=5_300).contains(&wins), "{wins}");
    }

    #[test]
    fn every_individual_enters_two_tournaments() {
        // A chain where each point dominates the previous ones.
        let pts: Vec<[f64; 2]> = (0..8).map(|i| [f64::from(i), f64::from(i)]).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let parents = select_parents(&pts, 8, &mut rng);
        assert_eq!(parents.len(), 8);
        // The best point (7) dominates everyone: it wins exactly its two tournaments, unless it
        // met itself across a permutation boundary (impossible here: 16 = 2 permutations of 8).
        assert_eq!(parents.iter().filter(|&&p| p == 7).count(), 2);
        // The worst point (0) can never win.
        assert!(!parents.contains(&0));
    }

    proptest::proptest! {
        #[test]
        fn survivors_respect_fronts_and_crowding(
            pts in proptest::collection::vec([0i32..8, 0i32..8], 1..60),
            mu_frac in 0.0f64..1.0,
        ) {
            let points: Vec<[f64; 2]> =
                pts.iter().map(|p| [f64::from(p[0]), f64::from(p[1])]).collect();
            let mu = ((points.len() as f64 * mu_frac) as usize).max(1);
            let kept = survivors(&points, mu);
            proptest::prop_assert_eq!(kept.len(), mu);
            let mut sorted = kept.clone();
            sorted.sort_unstable();
            sorted.dedup();
            proptest::prop_assert_eq!(sorted.len(), mu, "no duplicates");
            // Fronts before the cut are kept whole, fronts after it not at all; within the cut
            // front nobody dropped is less crowded than somebody kept.
            let fronts = sort_fronts(&points);
            let mut seen = 0;
            for front in &fronts {
                let inside = front.iter().filter(|i| kept.contains(i)).count();
                if seen + front.len() <= mu {
                    proptest::prop_assert_eq!(inside, front.len());
                } else if seen >= mu {
                    proptest::prop_assert_eq!(inside, 0);
                } else {
                    proptest::prop_assert_eq!(inside, mu - seen);
                    let d = crowding_distances(&points, front);
                    let kept_min = front.iter().zip(&d).filter(|(i, _)| kept.contains(i))
                        .map(|(_, &x)| x).fold(f64::INFINITY, f64::min);
                    let dropped_max = front.iter().zip(&d).filter(|(i, _)| !kept.contains(i))
                        .map(|(_, &x)| x).fold(f64::NEG_INFINITY, f64::max);
                    proptest::prop_assert!(kept_min >= dropped_max);
                }
                seen += front.len();
            }
        }
    }

    #[test]
    fn survival_takes_whole_fronts_then_most_isolated() {
        // Front 0: five evenly spaced points on a line; front 1: one point. Keeping 4 of front 0's
        // 5 keeps both ends (infinite) and, the interior distances being equal, the lower indices.
        let pts = [
            [0.0, 4.0],
            [1.0, 3.0],
            [2.0, 2.0],
            [3.0, 1.0],
            [4.0, 0.0],
            [0.0, 0.0],
        ];
        assert_eq!(survivors(&pts, 6), vec![0, 1, 2, 3, 4, 5]);
        assert_eq!(survivors(&pts, 4), vec![0, 4, 1, 2]);
        // Uneven spacing: (3.5, 0.5) is crowded against the boundary, so it goes first.
        let pts = [[0.0, 4.0], [1.0, 3.0], [3.5, 0.5], [4.0, 0.0], [-1.0, -1.0]];
        assert_eq!(survivors(&pts, 3), vec![0, 3, 1]);
    }
}
