//! A looping cubic Hermite spline through 5 points with centripetal Catmull–Rom tangents (α = 0.5),
//! and an arc-length lookup table over a chain of its segments.
//!
//! Segment `i` runs from point `i` to point `(i + 1) mod 5` for a local parameter `u ∈ [0, 1]`.
//! Tangents come from the non-uniform Catmull–Rom formula with knot intervals `dᵢ = |Pᵢ₊₁ − Pᵢ|^α`;
//! with α = 0.5 (centripetal) a segment has no cusps or self-intersections. Everything here is
//! fixed-size: building allocates nothing and evaluating costs a few dozen flops.

/// A point or vector in mm, `[x, y, z]`.
pub type Vec3 = [f64; 3];

/// Number of control points of the loop.
pub const POINTS: usize = 5;
/// Centripetal parametrisation exponent.
pub const ALPHA: f64 = 0.5;
/// Arc-length table resolution: samples per segment.
pub const SAMPLES_PER_SEGMENT: usize = 32;
/// Arc-length table size (entries) for a chain of up to all 5 segments.
pub const TABLE_LEN: usize = POINTS * SAMPLES_PER_SEGMENT + 1;

// Knot intervals of coincident points would divide 0 by 0; flooring them makes those terms exactly 0.
const MIN_KNOT: f64 = 1e-12;

pub(crate) fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(crate) fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

pub(crate) fn scale(a: Vec3, k: f64) -> Vec3 {
    [a[0] * k, a[1] * k, a[2] * k]
}

pub(crate) fn norm(a: Vec3) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// The looping spline: control points plus the per-point tangents (per unit knot parameter).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopSpline {
    points: [Vec3; POINTS],
    // Catmull–Rom velocity at each point with respect to the knot parameter.
    velocity: [Vec3; POINTS],
    // Knot interval of segment i (point i → i+1).
    knot: [f64; POINTS],
}

impl LoopSpline {
    /// The spline through `points` in loop order.
    pub fn new(points: [Vec3; POINTS]) -> LoopSpline {
        let knot: [f64; POINTS] = core::array::from_fn(|i| {
            norm(sub(points[(i + 1) % POINTS], points[i]))
                .powf(ALPHA)
                .max(MIN_KNOT)
        });
        let velocity = core::array::from_fn(|i| {
            let prev = (i + POINTS - 1) % POINTS;
            let next = (i + 1) % POINTS;
            let (d0, d1) = (knot[prev], knot[i]);
            let a = scale(sub(points[i], points[prev]), 1.0 / d0);
            let b = scale(sub(points[next], points[prev]), 1.0 / (d0 + d1));
            let c = scale(sub(points[next], points[i]), 1.0 / d1);
            add(sub(a, b), c)
        });
        LoopSpline {
            points,
            velocity,
            knot,
        }
    }

    /// The same spline with the along-`axis` component of point `i`'s tangent removed (used to make
    /// the swing leave and meet the ground vertically in the side view).
    pub fn without_tangent_component(mut self, i: usize, axis: usize) -> LoopSpline {
        if let Some(v) = self.velocity.get_mut(i) {
            if let Some(c) = v.get_mut(axis) {
                *c = 0.0;
            }
        }
        self
    }

    /// The same spline with every tangent scaled by `k` (clamped to [0, 1]). At `k = 0` each segment
    /// is the straight chord between its points, so the loop is the control polygon.
    pub fn with_tangent_scale(mut self, k: f64) -> LoopSpline {
        let k = if k.is_finite() {
            k.clamp(0.0, 1.0)
        } else {
            1.0
        };
        for v in &mut self.velocity {
            *v = scale(*v, k);
        }
        self
    }

    /// The control points in loop order.
    pub fn points(&self) -> &[Vec3; POINTS] {
        &self.points
    }

    /// Position on segment `seg` (taken mod 5) at `u ∈ [0, 1]`.
    pub fn eval(&self, seg: usize, u: f64) -> Vec3 {
        let (i, j) = (seg % POINTS, (seg + 1) % POINTS);
        let d = self.knot[i];
        let (u2, u3) = (u * u, u * u * u);
        let h00 = 2.0 * u3 - 3.0 * u2 + 1.0;
        let h10 = u3 - 2.0 * u2 + u;
        let h01 = -2.0 * u3 + 3.0 * u2;
        let h11 = u3 - u2;
        core::array::from_fn(|k| {
            h00 * self.points[i][k]
                + h10 * d * self.velocity[i][k]
                + h01 * self.points[j][k]
                + h11 * d * self.velocity[j][k]
        })
    }

    /// Derivative d(position)/du on segment `seg` at `u`.
    pub fn derivative(&self, seg: usize, u: f64) -> Vec3 {
        let (i, j) = (seg % POINTS, (seg + 1) % POINTS);
        let d = self.knot[i];
        let u2 = u * u;
        let h00 = 6.0 * u2 - 6.0 * u;
        let h10 = 3.0 * u2 - 4.0 * u + 1.0;
        let h01 = -6.0 * u2 + 6.0 * u;
        let h11 = 3.0 * u2 - 2.0 * u;
        core::array::from_fn(|k| {
            h00 * self.points[i][k]
                + h10 * d * self.velocity[i][k]
                + h01 * self.points[j][k]
                + h11 * d * self.velocity[j][k]
        })
    }

    /// Arc length of segment `seg` between `u0` and `u1` (3-point Gauss–Legendre on `steps` pieces).
    pub fn length(&self, seg: usize, u0: f64, u1: f64, steps: usize) -> f64 {
        const X: f64 = 0.774_596_669_241_483_4; // sqrt(3/5)
        const W: [f64; 3] = [5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0];
        let steps = steps.max(1);
        let h = (u1 - u0) / steps as f64;
        let mut total = 0.0;
        for s in 0..steps {
            let mid = u0 + (s as f64 + 0.5) * h;
            for (w, x) in W.iter().zip([-X, 0.0, X]) {
                total += w * norm(self.derivative(seg, mid + x * h / 2.0)) * h / 2.0;
            }
        }
        total
    }
}

/// Arc-length parametrisation of a chain of consecutive segments of a [`LoopSpline`].
///
/// Built once (per phenotype); `point_at` is a binary search in a fixed table plus one evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArcLengthChain {
    spline: LoopSpline,
    first_segment: usize,
    segments: usize,
    // cumulative[k] = arc length from the chain's start to sample k (k / SAMPLES_PER_SEGMENT segments).
    cumulative: [f64; TABLE_LEN],
}

impl ArcLengthChain {
    /// The chain of `segments` (1–5, clamped) segments starting at `first_segment`.
    pub fn new(spline: LoopSpline, first_segment: usize, segments: usize) -> ArcLengthChain {
        let segments = segments.clamp(1, POINTS);
        let mut cumulative = [0.0; TABLE_LEN];
        let n = segments * SAMPLES_PER_SEGMENT;
        let du = 1.0 / SAMPLES_PER_SEGMENT as f64;
        for k in 0..n {
            let seg = first_segment + k / SAMPLES_PER_SEGMENT;
            let u0 = (k % SAMPLES_PER_SEGMENT) as f64 * du;
            cumulative[k + 1] = cumulative[k] + spline.length(seg, u0, u0 + du, 2);
        }
        // Unused tail entries repeat the total so the table stays sorted.
        for k in n + 1..TABLE_LEN {
            cumulative[k] = cumulative[n];
        }
        ArcLengthChain {
            spline,
            first_segment,
            segments,
            cumulative,
        }
    }

    /// Total arc length of the chain, mm.
    pub fn length_mm(&self) -> f64 {
        self.cumulative[self.segments * SAMPLES_PER_SEGMENT]
    }

    /// The underlying spline.
    pub fn spline(&self) -> &LoopSpline {
        &self.spline
    }

    /// Segment index and local `u` of the point at arc length `s_mm` from the start (clamped).
    pub fn locate(&self, s_mm: f64) -> (usize, f64) {
        let n = self.segments * SAMPLES_PER_SEGMENT;
        let total = self.cumulative[n];
        let s = if s_mm.is_finite() {
            s_mm.clamp(0.0, total)
        } else {
            0.0
        };
        // First entry greater than s, minus one: the sample interval holding s.
        let k = self.cumulative[..=n]
            .partition_point(|&c| c <= s)
            .saturating_sub(1)
            .min(n - 1);
        let width = self.cumulative[k + 1] - self.cumulative[k];
        let frac = if width > 0.0 {
            ((s - self.cumulative[k]) / width).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let seg = self.first_segment + k / SAMPLES_PER_SEGMENT;
        let u_k = (k % SAMPLES_PER_SEGMENT) as f64 / SAMPLES_PER_SEGMENT as f64;
        let du = 1.0 / SAMPLES_PER_SEGMENT as f64;
        let mut u = u_k + frac * du;
        // One Newton step on s(u) = s refines the linear guess (speed varies within an interval).
        let speed = norm(self.spline.derivative(seg, u));
        if speed > 1e-9 {
            let residual = |u: f64| self.cumulative[k] + self.spline.length(seg, u_k, u, 1) - s;
            let r0 = residual(u);
            let refined = (u - r0 / speed).clamp(u_k, u_k + du);
            // Keep the step only if it helps (slow spots make Newton overshoot).
            if residual(refined).abs() < r0.abs() {
                u = refined;
            }
        }
        (seg, u)
    }

    /// The point at arc length `s_mm` from the chain's start (clamped to the chain).
    pub fn point_at(&self, s_mm: f64) -> Vec3 {
        let (seg, u) = self.locate(s_mm);
        self.spline.eval(seg, u)
    }

    /// The point at fraction `f ∈ [0, 1]` of the chain's arc length.
    pub fn point_at_fraction(&self, f: f64) -> Vec3 {
        self.point_at(f * self.length_mm())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn close(a: Vec3, b: Vec3, tol: f64) -> bool {
        norm(sub(a, b)) <= tol
    }

    fn pts() -> [Vec3; POINTS] {
        [
            [0.0, 50.0, 0.0],
            [0.0, -100.0, 0.0],
            [3.0, -75.0, 50.0],
            [-2.0, 0.0, 50.0],
            [1.0, 75.0, 30.0],
        ]
    }

    #[test]
    fn passes_through_every_control_point_and_is_c1() {
        let s = LoopSpline::new(pts());
        for i in 0..POINTS {
            assert!(close(s.eval(i, 0.0), pts()[i], 1e-12));
            assert!(close(s.eval(i, 1.0), pts()[(i + 1) % POINTS], 1e-9));
            // Velocity per knot unit is continuous across the point (dP/du = d·v).
            let prev = (i + POINTS - 1) % POINTS;
            let v_in = scale(s.derivative(prev, 1.0), 1.0 / s.knot[prev]);
            let v_out = scale(s.derivative(i, 0.0), 1.0 / s.knot[i]);
            assert!(close(v_in, v_out, 1e-9), "{v_in:?} {v_out:?}");
        }
    }

    #[test]
    fn collinear_points_give_a_straight_spline() {
        // All points on one line (a degenerate loop): every sample stays on the line.
        let p = [
            [0.0, 0.0, 0.0],
            [0.0, 10.0, 5.0],
            [0.0, 30.0, 15.0],
            [0.0, 40.0, 20.0],
            [0.0, 20.0, 10.0],
        ];
        let s = LoopSpline::new(p);
        for seg in 0..POINTS {
            for k in 0..=20 {
                let q = s.eval(seg, k as f64 / 20.0);
                assert!((q[2] - q[1] / 2.0).abs() < 1e-9 && q[0].abs() < 1e-12);
            }
        }
    }

    #[test]
    fn arc_length_matches_a_brute_force_polyline() {
        let s = LoopSpline::new(pts());
        let chain = ArcLengthChain::new(s, 1, 4);
        let mut brute = 0.0;
        let n = 20_000;
        for seg in 1..5 {
            let mut prev = s.eval(seg, 0.0);
            for k in 1..=n {
                let q = s.eval(seg, k as f64 / n as f64);
                brute += norm(sub(q, prev));
                prev = q;
            }
        }
        assert!((chain.length_mm() - brute).abs() < 1e-3, "{brute}");
        // The point found for arc length s really lies at arc length s (fine integration).
        for k in 0..=400 {
            let target = chain.length_mm() * k as f64 / 400.0;
            let (seg, u) = chain.locate(target);
            let before: f64 = (1..seg).map(|sg| s.length(sg, 0.0, 1.0, 256)).sum();
            let at = before + s.length(seg, 0.0, u, 256);
            assert!((at - target).abs() < 0.01, "k={k}: {at} vs {target}");
        }
        assert!(close(chain.point_at(0.0), pts()[1], 1e-9));
        assert!(close(chain.point_at(chain.length_mm()), pts()[0], 1e-9));
    }

    #[test]
    fn coincident_points_stay_finite() {
        let p = [[0.0, 0.0, 0.0]; POINTS];
        let s = LoopSpline::new(p);
        let chain = ArcLengthChain::new(s, 1, 4);
        assert_eq!(chain.length_mm(), 0.0);
        assert!(chain.point_at(1.0).iter().all(|v| v.is_finite()));
        let mut q = pts();
        q[3] = q[2];
        let chain = ArcLengthChain::new(LoopSpline::new(q), 1, 4);
        for k in 0..=100 {
            let v = chain.point_at_fraction(k as f64 / 100.0);
            assert!(v.iter().all(|x| x.is_finite()));
        }
        assert!(chain.point_at(f64::NAN).iter().all(|x| x.is_finite()));
    }

    proptest! {
        #[test]
        fn arc_length_lookup_is_monotone_and_interpolating(
            raw in proptest::array::uniform5(proptest::array::uniform3(-150.0f64..150.0))
        ) {
            let s = LoopSpline::new(raw);
            let chain = ArcLengthChain::new(s, 1, 4);
            for (i, &p) in raw.iter().enumerate().skip(1) {
                prop_assert!(close(s.eval(i, 0.0), p, 1e-9));
            }
            let mut last = (1usize, 0.0f64);
            for k in 0..=200 {
                let loc = chain.locate(chain.length_mm() * k as f64 / 200.0);
                prop_assert!(loc.0 > last.0 || (loc.0 == last.0 && loc.1 >= last.1 - 1e-12));
                last = loc;
            }
        }
    }
}
