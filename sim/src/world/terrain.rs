//! The ground the robot walks on: flat, rough (a seeded height field) or a slope.
//!
//! - **Flat**: the half-space z ≤ 0 (the simulator's ground since its first version).
//! - **Rough**: a height field over a square of [`ROUGH_SIZE_M`] centred on the start, with a
//!   node every [`ROUGH_CELL_M`]. Each node's height is drawn uniformly from [0, H], and the
//!   ground is linear between nodes (two triangles per cell). Outside the square is the flat
//!   floor. The heights come from a hash of the node and the seed, so [`Ground::height_at`]
//!   needs no table: it is exact at the nodes and interpolates bilinearly between them (within
//!   the cell's relief of the collider's triangles), and [`Ground::highest_near`] bounds the
//!   ground under a foot from above.
//! - **Slope**: the plane rising at the given angle along +y (the robot's forward direction at
//!   the start), through the origin: walking forward is walking uphill.
//!
//! The robot is placed on the ground under each foot ([`Ground::height_at`]). Fall detection
//! measures the trunk's height above the ground beneath it.

use super::*;

/// Side of the rough patch, m: more than an evaluation walks (1 m, or 10 s at the fastest
/// gaits' ≈ 14 m/min ≈ 2.3 m) in any direction from the start.
pub const ROUGH_SIZE_M: f64 = 8.0;
/// Node spacing of the rough patch, m: a few foot diameters (the foot sphere is 28 mm across),
/// so a foot meets a new slope at most steps.
pub const ROUGH_CELL_M: f64 = 0.05;
/// The steepest slope the world accepts, rad (20°). The robot starts tilted with the slope and
/// its control loop's fall rule measures tilt from vertical (30° by default), so steeper
/// slopes would leave a walk almost no margin before it counts as a fall.
pub const MAX_SLOPE_RAD: f64 = 20.0 * std::f64::consts::PI / 180.0;
/// The highest rough ground the world accepts, m (0.1 m: higher than the robot lifts a foot).
pub const MAX_ROUGH_HEIGHT_M: f64 = 0.1;

/// The kind of ground.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Terrain {
    /// Flat floor.
    #[default]
    Flat,
    /// A seeded height field with node heights uniform in [0, `height_m`].
    Rough {
        /// The highest node, m.
        height_m: f64,
    },
    /// A plane rising along +y.
    Slope {
        /// Its angle, rad (positive: uphill forward).
        angle_rad: f64,
    },
}

impl Terrain {
    /// Whether the world can build it (a rough height in (0, 0.1] m, a slope within ±20°).
    pub fn is_valid(&self) -> bool {
        match *self {
            Terrain::Flat => true,
            Terrain::Rough { height_m } => height_m > 0.0 && height_m <= MAX_ROUGH_HEIGHT_M,
            Terrain::Slope { angle_rad } => {
                angle_rad.is_finite() && angle_rad.abs() <= MAX_SLOPE_RAD
            }
        }
    }
}

/// One evaluation's ground: the terrain and the seed of its height field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ground {
    /// The terrain.
    pub terrain: Terrain,
    /// Seeds a rough height field.
    pub seed: u64,
}

/// Nodes per side of the rough patch.
fn rough_nodes() -> usize {
    (ROUGH_SIZE_M / ROUGH_CELL_M).round() as usize + 1
}

/// (x, y) in node units of the rough patch (node (0, 0) at its corner), if inside it.
fn patch_coordinates(x: f64, y: f64) -> Option<(f64, f64)> {
    let half = ROUGH_SIZE_M / 2.0;
    let (u, v) = ((x + half) / ROUGH_CELL_M, (y + half) / ROUGH_CELL_M);
    let last = (rough_nodes() - 1) as f64;
    ((0.0..=last).contains(&u) && (0.0..=last).contains(&v)).then_some((u, v))
}

impl Ground {
    /// The height of node (`kx`, `ky`) of a rough patch, whose node (0, 0) is at
    /// (−size/2, −size/2).
    fn node_height(&self, height_m: f64, kx: usize, ky: usize) -> f64 {
        let key = mix_seeds(mix_seeds(self.seed, kx as u64), ky as u64);
        // The top 53 bits as a uniform number in [0, 1).
        let unit = (key >> 11) as f64 / (1u64 << 53) as f64;
        unit * height_m
    }

    /// The ground's height at (x, y), m: exact on flat ground and slopes and at the rough
    /// patch's nodes; between nodes the bilinear interpolation of the cell's corners (the
    /// collider's two triangles differ from it by less than the cell's relief).
    pub fn height_at(&self, x: f64, y: f64) -> f64 {
        match self.terrain {
            Terrain::Flat => 0.0,
            Terrain::Slope { angle_rad } => y * angle_rad.tan(),
            Terrain::Rough { height_m } => {
                let Some((u, v)) = patch_coordinates(x, y) else {
                    return 0.0;
                };
                let (i0, j0) = (u.floor() as usize, v.floor() as usize);
                let (i1, j1) = (u.ceil() as usize, v.ceil() as usize);
                let (fu, fv) = (u - u.floor(), v - v.floor());
                let h = |kx, ky| self.node_height(height_m, kx, ky);
                let bottom = h(i0, j0) * (1.0 - fu) + h(i1, j0) * fu;
                let top = h(i0, j1) * (1.0 - fu) + h(i1, j1) * fu;
                bottom * (1.0 - fv) + top * fv
            }
        }
    }

    /// An upper bound of the ground's height within `radius` of (x, y) (horizontally), m:
    /// where a foot sphere of that radius may touch it. Rough ground: the highest node of every
    /// cell the square of side 2·`radius` around the point overlaps.
    pub fn highest_near(&self, x: f64, y: f64, radius: f64) -> f64 {
        match self.terrain {
            Terrain::Flat | Terrain::Slope { .. } => self.height_at(x, y),
            Terrain::Rough { height_m } => {
                let last = rough_nodes() - 1;
                let index = |c: f64| {
                    let k = (c + ROUGH_SIZE_M / 2.0) / ROUGH_CELL_M;
                    k.clamp(0.0, last as f64)
                };
                let (kx0, kx1) = (index(x - radius).floor(), index(x + radius).ceil());
                let (ky0, ky1) = (index(y - radius).floor(), index(y + radius).ceil());
                let mut top = 0.0f64;
                for kx in kx0 as usize..=kx1 as usize {
                    for ky in ky0 as usize..=ky1 as usize {
                        top = top.max(self.node_height(height_m, kx, ky));
                    }
                }
                top
            }
        }
    }

    /// How much higher than `radius` above the ground a sphere's centre must be to clear it
    /// straight below: 1/cos θ on a slope (the plane's normal is tilted), 1 elsewhere.
    pub fn clearance_factor(&self) -> f64 {
        match self.terrain {
            Terrain::Slope { angle_rad } => 1.0 / angle_rad.cos(),
            Terrain::Flat | Terrain::Rough { .. } => 1.0,
        }
    }

    /// How the robot starts on it: tilted with a slope (about x, nose up for uphill),
    /// level elsewhere.
    pub(super) fn start_rotation(&self) -> Rotation {
        match self.terrain {
            Terrain::Slope { angle_rad } => Rotation::from_axis_angle(Vector::X, angle_rad as Real),
            Terrain::Flat | Terrain::Rough { .. } => Rotation::IDENTITY,
        }
    }

    /// The ground's colliders (shape and position); the caller gives them the floor's
    /// material.
    pub(super) fn shapes(&self) -> Vec<(SharedShape, Pose)> {
        let flat = (SharedShape::halfspace(Vector::Z), Pose::IDENTITY);
        match self.terrain {
            Terrain::Flat => vec![flat],
            Terrain::Slope { angle_rad } => {
                let (s, c) = angle_rad.sin_cos();
                let normal = Vector::new(0.0, -s as Real, c as Real);
                vec![(SharedShape::halfspace(normal), Pose::IDENTITY)]
            }
            Terrain::Rough { height_m } => {
                let n = rough_nodes();
                // parry's height field lies in its x–z plane with heights along y; turned
                // +90° about x, its y is the world's z and its z the world's −y. Row i (local
                // z) is world node ky = n − 1 − i, column j is kx = j.
                let mut data: Vec<Real> = vec![0.0; n * n];
                for j in 0..n {
                    for i in 0..n {
                        // Column-major: element (i, j) at j·n + i.
                        data[j * n + i] = self.node_height(height_m, j, n - 1 - i) as Real;
                    }
                }
                let heights = rapier3d::parry::utils::Array2::new(n, n, data);
                let side = ROUGH_SIZE_M as Real;
                let field = SharedShape::heightfield(heights, Vector::new(side, 1.0, side));
                let turn = Rotation::from_axis_angle(Vector::X, std::f32::consts::FRAC_PI_2);
                vec![(field, Pose::from_parts(Vector::ZERO, turn)), flat]
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The height the collider has at (x, y): a ray cast down from above.
    fn collider_height(ground: &Ground, x: f64, y: f64) -> Option<f64> {
        let ray = rapier3d::parry::query::Ray::new(
            Vector::new(x as Real, y as Real, 1.0),
            Vector::new(0.0, 0.0, -1.0),
        );
        ground
            .shapes()
            .iter()
            .filter_map(|(shape, pose)| shape.cast_ray(pose, &ray, 10.0, true))
            .map(|toi| 1.0 - f64::from(toi))
            .reduce(f64::max)
    }

    #[test]
    fn the_rough_collider_has_the_node_heights_and_stays_within_its_cells() {
        let ground = Ground {
            terrain: Terrain::Rough { height_m: 0.03 },
            seed: 7,
        };
        let mut top = 0.0f64;
        // Nodes off the patch's edges (parry's ray cast misses the outermost row of cells;
        // the robot never walks within 1.7 m of them).
        for kx in [1usize, 37, 80, 81, 150, 159] {
            for ky in [2usize, 80, 99, 158] {
                let x = -ROUGH_SIZE_M / 2.0 + kx as f64 * ROUGH_CELL_M;
                let y = -ROUGH_SIZE_M / 2.0 + ky as f64 * ROUGH_CELL_M;
                let want = ground.node_height(0.03, kx, ky);
                // 0.1 mm off the node: a ray through a vertex shared by six triangles can
                // slip between them (the error this costs is below the tolerance).
                let got = collider_height(&ground, x + 1e-4, y + 1e-4).unwrap();
                assert!(
                    (got - want).abs() < 2e-4,
                    "node ({kx}, {ky}): {got} vs {want}"
                );
                top = top.max(want);
            }
        }
        assert!(top > 0.02, "heights fill [0, 0.03]: max {top}");
        // Between nodes: the collider is within the cell's relief of the bilinear height, and
        // below the placement's bound.
        for (x, y) in [(0.012, 0.031), (-1.234, 0.777), (2.5, -3.3)] {
            let got = collider_height(&ground, x, y).unwrap();
            assert!((got - ground.height_at(x, y)).abs() <= 0.03, "{x}, {y}");
            assert!(
                got <= ground.highest_near(x, y, 0.0) + 1e-4 && got >= -1e-6,
                "{x}, {y}"
            );
            assert!(ground.highest_near(x, y, 0.014) >= ground.highest_near(x, y, 0.0));
        }
        // Outside the patch: the floor.
        assert_eq!(collider_height(&ground, 5.0, 0.0), Some(0.0));
        assert_eq!(ground.height_at(5.0, 0.0), 0.0);
    }

    #[test]
    fn a_slope_rises_forward_and_seeds_change_rough_ground() {
        let slope = Ground {
            terrain: Terrain::Slope {
                angle_rad: 10f64.to_radians(),
            },
            seed: 0,
        };
        let got = collider_height(&slope, 0.3, 1.0).unwrap();
        assert!((got - 10f64.to_radians().tan()).abs() < 1e-5, "{got}");
        assert!((slope.height_at(0.3, 1.0) - got).abs() < 1e-5);
        let a = Ground {
            terrain: Terrain::Rough { height_m: 0.02 },
            seed: 1,
        };
        let b = Ground { seed: 2, ..a };
        assert_ne!(a.height_at(0.1, 0.1), b.height_at(0.1, 0.1));
        assert!(!Terrain::Rough { height_m: 0.5 }.is_valid());
        assert!(!Terrain::Slope { angle_rad: 1.0 }.is_valid());
    }
}
