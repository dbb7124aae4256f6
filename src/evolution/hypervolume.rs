//! Exact two-objective hypervolume in O(n log n).
//!
//! The dominated area between a point set and a reference point. Points that do not strictly
//! dominate the reference contribute nothing and are dropped; dominated points and duplicates
//! are harmless.

use thiserror::Error;

/// The paper's reference point for (speed m/min, stability), both maximised: speed 0, stability −1.
pub const PAPER_REFERENCE: [f64; 2] = [0.0, -1.0];

/// The usual reference point for ZDT problems (minimised).
pub const ZDT_REFERENCE: [f64; 2] = [1.1, 1.1];

/// A NaN in the points or the reference.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum HypervolumeError {
    /// A point has a NaN coordinate.
    #[error("point {0} has a NaN objective")]
    NanPoint(usize),
    /// The reference point has a NaN or infinite coordinate.
    #[error("the reference point must be finite")]
    Reference,
}

/// Hypervolume of `points` whose objectives are both minimised, bounded by `reference`.
pub fn hypervolume_2d_min(
    points: &[[f64; 2]],
    reference: [f64; 2],
) -> Result<f64, HypervolumeError> {
    if !reference.iter().all(|r| r.is_finite()) {
        return Err(HypervolumeError::Reference);
    }
    if let Some(i) = points.iter().position(|p| p.iter().any(|v| v.is_nan())) {
        return Err(HypervolumeError::NanPoint(i));
    }
    let mut inside: Vec<[f64; 2]> = points
        .iter()
        .copied()
        .filter(|p| p[0] < reference[0] && p[1] < reference[1])
        .collect();
    inside.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    let mut area = 0.0;
    let mut y_best = reference[1];
    for p in inside {
        if p[1] < y_best {
            area += (reference[0] - p[0]) * (y_best - p[1]);
            y_best = p[1];
        }
    }
    Ok(area)
}

/// Hypervolume of `points` whose objectives are both maximised, bounded below by `reference`
/// (for DyRET: [speed, stability] with [`PAPER_REFERENCE`]).
pub fn hypervolume_2d_max(
    points: &[[f64; 2]],
    reference: [f64; 2],
) -> Result<f64, HypervolumeError> {
    let negated: Vec<[f64; 2]> = points.iter().map(|p| [-p[0], -p[1]]).collect();
    hypervolume_2d_min(&negated, [-reference[0], -reference[1]])
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn reference_check_from_the_notes() {
        let pts = [[0.0, 1.0], [0.5, 0.5], [1.0, 0.0], [0.6, 0.6]];
        let hv = hypervolume_2d_min(&pts, [1.1, 1.1]).unwrap();
        assert!((hv - 0.46).abs() < 1e-12, "{hv}");
    }

    #[test]
    fn maximised_with_the_paper_reference() {
        // A single gait at 6 m/min and stability −0.2 dominates 6 × 0.8 of the box.
        let hv = hypervolume_2d_max(&[[6.0, -0.2]], PAPER_REFERENCE).unwrap();
        assert!((hv - 4.8).abs() < 1e-12);
        // A fall and a backwards walker add nothing.
        let hv = hypervolume_2d_max(&[[6.0, -0.2], [0.0, -1.0], [-1.0, -0.1]], PAPER_REFERENCE);
        assert!((hv.unwrap() - 4.8).abs() < 1e-12);
        assert_eq!(hypervolume_2d_max(&[], PAPER_REFERENCE), Ok(0.0));
    }

    #[test]
    fn nan_is_an_error() {
        assert_eq!(
            hypervolume_2d_min(&[[0.0, 0.0], [f64::NAN, 0.0]], ZDT_REFERENCE),
            Err(HypervolumeError::NanPoint(1))
        );
        assert_eq!(
            hypervolume_2d_min(&[[0.0, 0.0]], [f64::INFINITY, 1.0]),
            Err(HypervolumeError::Reference)
        );
    }

    /// Brute force on integer coordinates: count the unit cells of the box [0, R)² that some point
    /// dominates (cell (i, j) is covered when p ≤ (i, j) componentwise).
    fn brute_force_cells(points: &[[i32; 2]], r: i32) -> f64 {
        let mut covered = 0;
        for i in 0..r {
            for j in 0..r {
                if points.iter().any(|p| p[0] <= i && p[1] <= j) {
                    covered += 1;
                }
            }
        }
        f64::from(covered)
    }

    /// Brute force on real coordinates: midpoint-rule integration of the dominated indicator on a
    /// fine grid; exact up to the cells the front's staircase cuts.
    fn brute_force_grid(points: &[[f64; 2]], r: [f64; 2], cells: usize) -> f64 {
        let (dx, dy) = (r[0] / cells as f64, r[1] / cells as f64);
        let mut area = 0.0;
        for i in 0..cells {
            let x = (i as f64 + 0.5) * dx;
            for j in 0..cells {
                let y = (j as f64 + 0.5) * dy;
                if points.iter().any(|p| p[0] <= x && p[1] <= y) {
                    area += dx * dy;
                }
            }
        }
        area
    }

    proptest! {
        // Grid integration is slow: fewer cases.
        #![proptest_config(ProptestConfig::with_cases(48))]
        #[test]
        fn matches_grid_integration(pts in prop::collection::vec([0.0f64..1.2, 0.0f64..1.2], 1..15)) {
            let r = [1.1, 1.1];
            let cells = 200;
            let hv = hypervolume_2d_min(&pts, r).unwrap();
            let approx = brute_force_grid(&pts, r, cells);
            // Each point's staircase corner cuts at most 2 rows/columns of cells.
            let cell_area = (r[0] / cells as f64) * (r[1] / cells as f64);
            let tolerance = 2.0 * cells as f64 * cell_area * 2.0;
            prop_assert!((hv - approx).abs() <= tolerance, "{} vs {}", hv, approx);
        }

    }

    proptest! {
        #[test]
        fn matches_cell_counting(pts in prop::collection::vec([0i32..12, 0i32..12], 0..25)) {
            let r = 10;
            let real: Vec<[f64; 2]> = pts.iter().map(|p| [f64::from(p[0]), f64::from(p[1])]).collect();
            let hv = hypervolume_2d_min(&real, [f64::from(r), f64::from(r)]).unwrap();
            prop_assert_eq!(hv, brute_force_cells(&pts, r));
            // The maximised variant is the mirror image.
            let mirrored: Vec<[f64; 2]> = real.iter().map(|p| [-p[0], -p[1]]).collect();
            let hv_max = hypervolume_2d_max(&mirrored, [-f64::from(r), -f64::from(r)]).unwrap();
            prop_assert_eq!(hv_max, hv);
        }

        #[test]
        fn order_and_duplicates_do_not_matter(
            mut pts in prop::collection::vec([0.0f64..1.0, 0.0f64..1.0], 1..30),
        ) {
            let hv = hypervolume_2d_min(&pts, ZDT_REFERENCE).unwrap();
            pts.reverse();
            let copy = pts.clone();
            pts.extend(copy);
            let hv2 = hypervolume_2d_min(&pts, ZDT_REFERENCE).unwrap();
            prop_assert!((hv - hv2).abs() < 1e-12);
        }
    }
}
