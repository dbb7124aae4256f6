//! One leg's closed foot trajectory: a straight stance line and a swing along the spline's air part.
//!
//! Trajectory frame (mm), relative to the leg's neutral foot position: x sideways, outward positive
//! (the same numbers on every leg, so the sideways air x is mirrored between left and right legs in the
//! body frame), y forward, z height above the ground.
//!
//! The loop's control points are `[front ground, back ground, air a, air b, air c]`: the ground points are
//! sorted so the foot moves backward on the ground, and `(a, b, c)` is the order of the three air points
//! (of the 6) giving the shortest swing — among those whose side view is simple. When none of the 6
//! is (about 1 genotype in 200 at c = 1: the paper's claim that the shortest order never
//! self-intersects does not hold), the order with the shortest side-view control polygon is used
//! with its tangents flattened step by step until the swing is simple; at tangent scale 0 the swing
//! is that polygon, which cannot cross itself (a crossing could be undone by reversing the points
//! between the two segments, giving a strictly shorter polygon). A leg's cycle phase `p ∈ [0, 1)` runs the stance first,
//! `p ∈ [0, 1 − lift)`, front → back in a straight line at constant speed, then the swing,
//! `p ∈ [1 − lift, 1)`, back → air points → front along the spline at constant arc-length speed.

use super::spline::{self, ArcLengthChain, LoopSpline, Vec3};

/// The 6 orders of the three air points, in the order they are tried (ties keep the first).
pub const AIR_ORDERS: [[usize; 3]; 6] = [
    [0, 1, 2],
    [0, 2, 1],
    [1, 0, 2],
    [1, 2, 0],
    [2, 0, 1],
    [2, 1, 0],
];

// Segments of the loop that form the swing: back ground → a → b → c → front ground.
const SWING_FIRST_SEGMENT: usize = 1;
const SWING_SEGMENTS: usize = 4;

/// A leg's trajectory, built once per phenotype.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trajectory {
    front: Vec3,
    back: Vec3,
    swing: ArcLengthChain,
    air_order: [usize; 3],
    simple: bool,
    tangent_scale: f64,
    lift_duration: f64,
}

/// Tangent scales tried, in order, for the fallback order (see the module docs); the last is 0.
const FALLBACK_TANGENT_SCALES: [f64; 5] = [1.0, 0.75, 0.5, 0.25, 0.0];

/// Length of the side view (y, z) of the control polygon back → a → b → c → front.
fn side_polygon_length_mm(points: [Vec3; 5]) -> f64 {
    let side = |p: Vec3| [p[1], p[2]];
    let seq = [points[1], points[2], points[3], points[4], points[0]];
    seq.windows(2)
        .map(|w| {
            let (a, b) = (side(w[0]), side(w[1]));
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
        })
        .sum()
}

/// Where the foot is at one phase.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryPoint {
    /// Position in the trajectory frame, mm.
    pub position_mm: Vec3,
    /// True during the swing (the foot is in the air).
    pub in_air: bool,
}

/// Swing length for one air order (used to pick the shortest; cheaper than a full table).
fn swing_length_mm(points: [Vec3; 5]) -> f64 {
    let s = LoopSpline::new(points);
    (SWING_FIRST_SEGMENT..SWING_FIRST_SEGMENT + SWING_SEGMENTS)
        .map(|seg| s.length(seg, 0.0, 1.0, 16))
        .sum()
}

impl Trajectory {
    /// The trajectory through ground points at `ground_y_mm` (either order), air points `air_mm`
    /// (x, y, z above ground, in gene order) and a swing lasting `lift_duration` of the period
    /// (clamped into [0.01, 0.99] so both phases exist).
    pub fn new(ground_y_mm: [f64; 2], air_mm: [Vec3; 3], lift_duration: f64) -> Trajectory {
        let (front_y, back_y) = if ground_y_mm[0] >= ground_y_mm[1] {
            (ground_y_mm[0], ground_y_mm[1])
        } else {
            (ground_y_mm[1], ground_y_mm[0])
        };
        let front = [0.0, front_y, 0.0];
        let back = [0.0, back_y, 0.0];
        let loop_points = |o: [usize; 3]| [front, back, air_mm[o[0]], air_mm[o[1]], air_mm[o[2]]];
        // Orders by swing length; ties keep the table order. `sort_unstable_by` does not allocate.
        let mut ranked: [(f64, usize); 6] =
            core::array::from_fn(|i| (swing_length_mm(loop_points(AIR_ORDERS[i])), i));
        ranked.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        // The shortest order whose side view is simple with a margin; else the shortest with no
        // crossing found; else the shortest overall.
        let build = |i: usize, k: f64| {
            ArcLengthChain::new(
                LoopSpline::new(loop_points(AIR_ORDERS[i])).with_tangent_scale(k),
                SWING_FIRST_SEGMENT,
                SWING_SEGMENTS,
            )
        };
        // The shortest order whose side view is simple with a margin.
        let mut chosen = None;
        for &(_, i) in &ranked {
            let chain = build(i, 1.0);
            if simplicity(&chain) == Simplicity::Clear {
                chosen = Some((i, chain, true, 1.0));
                break;
            }
        }
        // Else the shortest side-view polygon, its tangents flattened until the swing is simple.
        let (order, swing, simple, tangent_scale) = chosen.unwrap_or_else(|| {
            let poly = (0..AIR_ORDERS.len())
                .min_by(|&a, &b| {
                    side_polygon_length_mm(loop_points(AIR_ORDERS[a]))
                        .total_cmp(&side_polygon_length_mm(loop_points(AIR_ORDERS[b])))
                })
                .unwrap_or(0);
            let mut last = (poly, build(poly, 0.0), false, 0.0);
            for k in FALLBACK_TANGENT_SCALES {
                let chain = build(poly, k);
                match simplicity(&chain) {
                    Simplicity::Clear => return (poly, chain, true, k),
                    // At k = 0 the polygon has no crossing by construction; only a near touch
                    // closer than the clearance can remain, which is not a self-intersection.
                    s if k == 0.0 => last = (poly, chain, s != Simplicity::Crossing, k),
                    _ => {}
                }
            }
            last
        });
        let chosen = (AIR_ORDERS[order], swing, simple);
        let lift = if lift_duration.is_finite() {
            lift_duration.clamp(0.01, 0.99)
        } else {
            0.5
        };
        Trajectory {
            front,
            back,
            swing: chosen.1,
            air_order: chosen.0,
            simple: chosen.2,
            tangent_scale,
            lift_duration: lift,
        }
    }

    /// The chosen air order (indices of air 1, 2, 3 in the order the foot visits them).
    pub fn air_order(&self) -> [usize; 3] {
        self.air_order
    }

    /// True when the swing's side view has no self-intersection (see [`side_view_is_simple`]).
    pub fn is_simple(&self) -> bool {
        self.simple
    }

    /// The factor on the Catmull–Rom tangents: 1 normally, less only in the fallback (module docs).
    pub fn tangent_scale(&self) -> f64 {
        self.tangent_scale
    }

    /// The loop's control points: front ground, back ground, then the air points in visiting order.
    pub fn control_points(&self) -> &[Vec3; 5] {
        self.swing.spline().points()
    }

    /// The swing's arc length, mm.
    pub fn swing_length_mm(&self) -> f64 {
        self.swing.length_mm()
    }

    /// Length of the stance line, mm.
    pub fn stance_length_mm(&self) -> f64 {
        self.front[1] - self.back[1]
    }

    /// The swing (lift) duration as a fraction of the period.
    pub fn lift_duration(&self) -> f64 {
        self.lift_duration
    }

    /// The swing's arc-length parametrisation.
    pub fn swing(&self) -> &ArcLengthChain {
        &self.swing
    }

    /// True when cycle phase `p` is in the swing.
    pub fn in_air(&self, phase: f64) -> bool {
        phase >= 1.0 - self.lift_duration
    }

    /// The foot at cycle phase `phase ∈ [0, 1)` (other values are wrapped; non-finite gives 0).
    pub fn at(&self, phase: f64) -> TrajectoryPoint {
        let p = wrap_unit(phase);
        let stance = 1.0 - self.lift_duration;
        if p < stance {
            let f = p / stance;
            TrajectoryPoint {
                position_mm: spline::add(
                    self.front,
                    spline::scale(spline::sub(self.back, self.front), f),
                ),
                in_air: false,
            }
        } else {
            let f = (p - stance) / self.lift_duration;
            TrajectoryPoint {
                position_mm: self.swing.point_at_fraction(f),
                in_air: true,
            }
        }
    }
}

/// Samples of the swing used by [`side_view_is_simple`].
pub const SIMPLICITY_SAMPLES: usize = 2048;
const CHUNK: usize = 16;

fn orient(p: [f64; 2], q: [f64; 2], r: [f64; 2]) -> f64 {
    (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
}

/// Proper crossing of the plane segments ab and cd (shared end points and touching excluded).
pub fn segments_cross(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
    orient(a, b, c) * orient(a, b, d) < 0.0 && orient(c, d, a) * orient(c, d, b) < 0.0
}

/// Minimum side-view distance between parts of the swing that are far apart along it, mm.
pub const SIMPLICITY_CLEARANCE_MM: f64 = 0.5;
/// Parts of the swing nearer than this along the closed trajectory need no clearance, mm.
const CLEARANCE_GAP_MM: f64 = 4.0;

/// Whether a swing is simple in the side view (y, z), with a margin: sampled at
/// [`SIMPLICITY_SAMPLES`] + 1 arc-length-equidistant points, every sample strictly between the end
/// points is above the ground (z > 0, so it can neither meet nor pass under the stance line), no two
/// non-adjacent segments of the polyline cross, and samples more than 4 mm apart along the closed
/// trajectory are at least [`SIMPLICITY_CLEARANCE_MM`] apart (so a crossing finer than the sampling
/// cannot hide in a near-touch).
pub fn side_view_is_simple(swing: &ArcLengthChain) -> bool {
    simplicity(swing) == Simplicity::Clear
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Simplicity {
    /// No crossing, above ground, clearance kept.
    Clear,
    /// No crossing found and above ground, but two distant parts come nearer than the clearance.
    NoCrossing,
    /// A crossing or a sample on or below the ground.
    Crossing,
}

fn simplicity(swing: &ArcLengthChain) -> Simplicity {
    const N: usize = SIMPLICITY_SAMPLES;
    let mut pts = [[0.0; 2]; N + 1];
    for (k, p) in pts.iter_mut().enumerate() {
        let q = swing.point_at_fraction(k as f64 / N as f64);
        *p = [q[1], q[2]];
    }
    if pts[1..N].iter().any(|p| p[1] <= 0.0) {
        return Simplicity::Crossing;
    }
    let mut near_touch = false;
    let step_mm = swing.length_mm() / N as f64;
    let gap = if step_mm > 0.0 {
        (CLEARANCE_GAP_MM / step_mm).ceil() as usize
    } else {
        N
    };
    let c2 = SIMPLICITY_CLEARANCE_MM * SIMPLICITY_CLEARANCE_MM;
    // Bounding boxes of chunks of CHUNK segments, inflated by the clearance, prune the pair tests.
    const CHUNKS: usize = N / CHUNK;
    let bbox: [[f64; 4]; CHUNKS] = core::array::from_fn(|c| {
        let seg = &pts[c * CHUNK..=(c + 1) * CHUNK];
        seg.iter().fold(
            [
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
            ],
            |b, p| {
                [
                    b[0].min(p[0]),
                    b[1].max(p[0]),
                    b[2].min(p[1]),
                    b[3].max(p[1]),
                ]
            },
        )
    });
    let m = SIMPLICITY_CLEARANCE_MM;
    for ca in 0..CHUNKS {
        for cb in ca..CHUNKS {
            let (a, b) = (bbox[ca], bbox[cb]);
            if a[1] + m < b[0] || b[1] + m < a[0] || a[3] + m < b[2] || b[3] + m < a[2] {
                continue;
            }
            for i in ca * CHUNK..(ca + 1) * CHUNK {
                for j in (cb * CHUNK).max(i + 2)..(cb + 1) * CHUNK {
                    if segments_cross(pts[i], pts[i + 1], pts[j], pts[j + 1]) {
                        return Simplicity::Crossing;
                    }
                    let along = (j - i).min(N - (j - i));
                    if along >= gap {
                        let (dy, dz) = (pts[i][0] - pts[j][0], pts[i][1] - pts[j][1]);
                        near_touch |= dy * dy + dz * dz < c2;
                    }
                }
            }
        }
    }
    if near_touch {
        Simplicity::NoCrossing
    } else {
        Simplicity::Clear
    }
}

/// `x` wrapped into [0, 1); non-finite values give 0.
pub fn wrap_unit(x: f64) -> f64 {
    let p = x.rem_euclid(1.0);
    // rem_euclid of a tiny negative number rounds to exactly 1.0.
    if p.is_finite() && p < 1.0 {
        p
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::params::{gene, Complexity, GaitParams, Genotype, GAIT_GENES};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn from_params(p: &GaitParams) -> Trajectory {
        Trajectory::new(
            [p.value(gene::GROUND_FRONT_Y), p.value(gene::GROUND_BACK_Y)],
            [p.air_point(0), p.air_point(1), p.air_point(2)],
            p.value(gene::LIFT_DURATION),
        )
    }

    fn random_trajectory(rng: &mut ChaCha8Rng, c: f64) -> Trajectory {
        let genes: [f64; GAIT_GENES] = core::array::from_fn(|_| rng.random());
        let p = GaitParams::decode(&Genotype::new(genes).unwrap(), Complexity::new(c).unwrap());
        from_params(&p)
    }

    use super::segments_cross as crosses;

    /// Side view (y, z) of the swing sampled at `n + 1` arc-length-equidistant points.
    fn side_view(t: &Trajectory, n: usize) -> Vec<[f64; 2]> {
        (0..=n)
            .map(|k| {
                let q = t.swing.point_at_fraction(k as f64 / n as f64);
                [q[1], q[2]]
            })
            .collect()
    }

    #[test]
    fn ground_points_sorted_so_the_foot_moves_backward() {
        let t = Trajectory::new([-100.0, 50.0], [[0.0, 75.0, 30.0]; 3], 0.175);
        let p = t.control_points();
        assert_eq!((p[0][1], p[1][1]), (50.0, -100.0));
        let a = t.at(0.1).position_mm;
        let b = t.at(0.2).position_mm;
        assert!(b[1] < a[1]);
    }

    #[test]
    fn defaults_visit_air_points_back_to_front() {
        let p = GaitParams::decode(
            &Genotype::uniform(0.5).unwrap(),
            Complexity::new(0.0).unwrap(),
        );
        let t = from_params(&p);
        // Back ground (−100) → air 3 (−75) → air 2 (0) → air 1 (75) → front ground (50).
        assert_eq!(t.air_order(), [2, 1, 0]);
    }

    #[test]
    fn chosen_order_is_the_shortest_simple_one_of_the_six() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for _ in 0..300 {
            let t = random_trajectory(&mut rng, 1.0);
            let pts = *t.control_points();
            let chosen = swing_length_mm(pts);
            // Recover the air points in gene order from the chosen order.
            let mut air = [[0.0; 3]; 3];
            for (k, &i) in t.air_order().iter().enumerate() {
                air[i] = pts[2 + k];
            }
            for o in AIR_ORDERS {
                let loop_pts = [pts[0], pts[1], air[o[0]], air[o[1]], air[o[2]]];
                let chain = ArcLengthChain::new(LoopSpline::new(loop_pts), 1, 4);
                if side_view_is_simple(&chain) || !t.is_simple() {
                    let len = swing_length_mm(loop_pts);
                    assert!(chosen <= len, "{chosen} > {len}");
                }
            }
        }
    }

    #[test]
    fn spline_passes_through_every_control_point() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..500 {
            let t = {
                let c = rng.random();
                random_trajectory(&mut rng, c)
            };
            let pts = *t.control_points();
            // Swing start and end are the ground points; the knots of the arc-length table hit each air point.
            let s = t.swing.spline();
            for (seg, expected) in [(1usize, pts[2]), (2, pts[3]), (3, pts[4]), (4, pts[0])] {
                let got = s.eval(seg, 1.0);
                assert!(spline::norm(spline::sub(got, expected)) < 1e-9);
            }
            assert!(spline::norm(spline::sub(t.swing.point_at(0.0), pts[1])) < 1e-9);
            // Every air point is on the arc-length-parametrised swing (dense search).
            for &air in &pts[2..] {
                let nearest = (0..=20_000)
                    .map(|k| {
                        let q = t.swing.point_at_fraction(k as f64 / 20_000.0);
                        spline::norm(spline::sub(q, air))
                    })
                    .fold(f64::INFINITY, f64::min);
                assert!(nearest < 0.05, "{nearest}");
            }
            // The trajectory is closed: stance ends where the swing starts and vice versa.
            let stance_end = t.at(1.0 - t.lift_duration() - 1e-12).position_mm;
            assert!(spline::norm(spline::sub(stance_end, pts[1])) < 1e-4);
            assert!(spline::norm(spline::sub(t.at(0.0).position_mm, pts[0])) < 1e-12);
            let swing_end = t.at(1.0 - 1e-12).position_mm;
            let gap = spline::norm(spline::sub(swing_end, pts[0]));
            assert!(gap < 1e-4, "{gap}");
        }
    }

    #[test]
    fn stance_is_a_straight_ground_line_at_constant_speed() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for _ in 0..500 {
            let t = {
                let c = rng.random();
                random_trajectory(&mut rng, c)
            };
            let stance = 1.0 - t.lift_duration();
            let n = 500;
            let dp = stance / n as f64;
            let expected_step = t.stance_length_mm() / n as f64;
            let mut prev = t.at(0.0).position_mm;
            for k in 1..n {
                let q = t.at(k as f64 * dp).position_mm;
                assert!(!t.at(k as f64 * dp).in_air);
                assert_eq!((q[0], q[2]), (0.0, 0.0), "off the ground line");
                let step = prev[1] - q[1];
                assert!(
                    (step - expected_step).abs() < 1e-9,
                    "{step} vs {expected_step}"
                );
                prev = q;
            }
        }
    }

    /// No self-intersection: in the side view (y, z) the swing polyline (2,000 arc-length samples,
    /// checked independently of the builder's 512-sample check) has no two non-adjacent segments that
    /// cross, and strictly between its end points it stays above the ground (z > 0), so it can neither
    /// cross nor touch the stance line. Returns how many of `cases` random genotypes fail.
    fn count_self_intersecting(c: f64, cases: usize, seed: u64) -> Failures {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let n = 4000;
        let mut failures = Failures::default();
        for case in 0..cases {
            let t = random_trajectory(&mut rng, c);
            let pts = side_view(&t, n);
            let lowest = pts[1..n].iter().map(|q| q[1]).fold(f64::INFINITY, f64::min);
            let mut ok = lowest > 0.0;
            let mut crossing = false;
            // Bucket segments by y to keep the pairwise check cheap.
            let bucket = |y: f64| (((y + 200.0) / 10.0).floor().clamp(0.0, 39.0)) as usize;
            let mut buckets: Vec<Vec<usize>> = vec![Vec::new(); 40];
            for s in 0..n {
                let (a, b) = (bucket(pts[s][0]), bucket(pts[s + 1][0]));
                for bucket in buckets.iter_mut().take(a.max(b) + 1).skip(a.min(b)) {
                    bucket.push(s);
                }
            }
            'outer: for b in &buckets {
                for (i, &s1) in b.iter().enumerate() {
                    for &s2 in &b[i + 1..] {
                        if s2 > s1 + 1 && crosses(pts[s1], pts[s1 + 1], pts[s2], pts[s2 + 1]) {
                            ok = false;
                            crossing = true;
                            break 'outer;
                        }
                    }
                }
            }
            // The builder's flag agrees with the independent check whenever it claims simplicity.
            assert!(t.is_simple(), "case {case}: no simple swing found");
            if t.is_simple() {
                assert!(
                    ok,
                    "case {case}: flagged simple but intersects: {:?}",
                    t.control_points()
                );
            }
            if !ok {
                failures.total += 1;
                failures.crossing += crossing as usize;
                failures.deepest_mm = failures.deepest_mm.min(lowest);
            }
        }
        failures
    }

    #[derive(Debug, Default)]
    struct Failures {
        /// Trajectories that are not simple.
        total: usize,
        /// Of those, how many cross themselves in the air (the rest only dip to or below the ground).
        crossing: usize,
        /// Lowest swing z among the failures, mm (0 when there are none).
        deepest_mm: f64,
    }

    #[test]
    fn no_self_intersection_over_10000_random_genotypes_at_c1() {
        let f = count_self_intersecting(1.0, 10_000, 2024);
        // The paper's rule alone (shortest order) intersects in about 4 % of these; the shortest
        // simple order plus the flattened-polygon fallback leaves none.
        assert_eq!(f.total, 0, "{f:?}");
    }

    #[test]
    fn no_self_intersection_at_low_complexity() {
        for (c, seed) in [(0.0, 1), (0.25, 2), (0.5, 3)] {
            assert_eq!(count_self_intersecting(c, 3000, seed).total, 0, "c = {c}");
        }
    }

    #[test]
    fn crossing_check_detects_a_crossing() {
        assert!(crosses([0.0, 0.0], [2.0, 2.0], [0.0, 2.0], [2.0, 0.0]));
        assert!(!crosses([0.0, 0.0], [1.0, 1.0], [1.0, 1.0], [2.0, 0.0]));
    }

    #[test]
    fn wrap_unit_stays_in_range() {
        for x in [
            -1e-18,
            -0.25,
            0.0,
            0.999_999,
            1.0,
            7.3,
            f64::NAN,
            f64::INFINITY,
        ] {
            let p = wrap_unit(x);
            assert!((0.0..1.0).contains(&p), "{x} -> {p}");
        }
        assert!((wrap_unit(-0.25) - 0.75).abs() < 1e-15);
    }
}
