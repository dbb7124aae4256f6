//! The gait's parameters (paper Tables 1–2), the genotype and the complexity mapping.
//!
//! A genotype is 16 genes in [0, 1] (18 with the two morphology genes). Complexity c ∈ [0, 1] sets each
//! parameter's allowed range: it grows linearly from the minimum range at c = 0 (centred on the default,
//! shifted to stay inside [min, max]) to [min, max] at c = 1. A gene g maps to `lo + g·(hi − lo)`.

use core::f64::consts::FRAC_PI_2;

use dyret_firmware_protocol::control_table::actuator_board::{Channel, Segment, CHANNELS};

use super::GaitError;

/// Number of gait genes (11 spline + wag phase + 2 wag amplitudes + lift duration + frequency).
pub const GAIT_GENES: usize = 16;
/// Number of optional morphology genes (femur and tibia extension).
pub const MORPHOLOGY_GENES: usize = 2;
/// Gene count with morphology.
pub const ALL_GENES: usize = GAIT_GENES + MORPHOLOGY_GENES;

/// One row of the parameter table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamSpec {
    /// Name as used in the JSON output (unit in the name where it has one).
    pub name: &'static str,
    /// Lower bound of the full range.
    pub min: f64,
    /// Upper bound of the full range.
    pub max: f64,
    /// The conservative default; `None` means the parameter always uses its full range.
    pub default: Option<f64>,
    /// Width of the allowed range at complexity 0.
    pub min_range: f64,
}

impl ParamSpec {
    const fn scaled(
        name: &'static str,
        min: f64,
        max: f64,
        default: f64,
        min_range: f64,
    ) -> ParamSpec {
        ParamSpec {
            name,
            min,
            max,
            default: Some(default),
            min_range,
        }
    }

    const fn full(name: &'static str, min: f64, max: f64) -> ParamSpec {
        ParamSpec {
            name,
            min,
            max,
            default: None,
            min_range: max - min,
        }
    }

    /// The allowed range `(lo, hi)` at complexity `c` (assumed in [0, 1]).
    ///
    /// `range = min_range + (max − min − min_range)·c`, centred on the default, then shifted (not
    /// shrunk) to lie inside `[min, max]`.
    pub fn range_at(&self, c: f64) -> (f64, f64) {
        let Some(default) = self.default else {
            return (self.min, self.max);
        };
        let full = self.max - self.min;
        let width = self.min_range + (full - self.min_range) * c;
        let mut lo = default - width / 2.0;
        let mut hi = default + width / 2.0;
        if lo < self.min {
            lo = self.min;
            hi = self.min + width;
        }
        if hi > self.max {
            hi = self.max;
            lo = self.max - width;
        }
        // Rounding in the shift must not leave the bounds (at c = 1 the range is exactly [min, max]).
        (lo.max(self.min), hi.min(self.max))
    }

    /// The parameter value that gene `g` selects at complexity `c`.
    pub fn value_at(&self, g: f64, c: f64) -> f64 {
        let (lo, hi) = self.range_at(c);
        lo + g * (hi - lo)
    }
}

/// The 16 gait parameters in gene order (the order of `dyret gait show --json`).
///
/// Positions in mm in the trajectory frame (see `trajectory`); air z is height above the ground.
/// Air 3's default z is the paper's 50 mm (the original code used 30 mm, see docs/gait.md).
pub const GAIT_PARAMS: [ParamSpec; GAIT_GENES] = [
    ParamSpec::scaled("ground_front_y", -150.0, 150.0, 50.0, 50.0),
    ParamSpec::scaled("ground_back_y", -150.0, 150.0, -100.0, 50.0),
    ParamSpec::scaled("air1_x", -25.0, 25.0, 0.0, 0.0),
    ParamSpec::scaled("air1_y", -150.0, 150.0, 75.0, 50.0),
    ParamSpec::scaled("air1_z", 10.0, 80.0, 30.0, 10.0),
    ParamSpec::scaled("air2_x", -25.0, 25.0, 0.0, 0.0),
    ParamSpec::scaled("air2_y", -150.0, 150.0, 0.0, 0.0),
    ParamSpec::scaled("air2_z", 10.0, 80.0, 50.0, 10.0),
    ParamSpec::scaled("air3_x", -25.0, 25.0, 0.0, 0.0),
    ParamSpec::scaled("air3_y", -150.0, 150.0, -75.0, 50.0),
    ParamSpec::scaled("air3_z", 10.0, 80.0, 50.0, 10.0),
    ParamSpec::scaled("wag_phase", -FRAC_PI_2, FRAC_PI_2, 0.0, 0.2),
    ParamSpec::scaled("wag_amplitude_x", 0.0, 50.0, 0.0, 5.0),
    ParamSpec::scaled("wag_amplitude_y", 0.0, 50.0, 0.0, 5.0),
    ParamSpec::scaled("lift_duration", 0.05, 0.20, 0.175, 0.05),
    ParamSpec::full("frequency", 0.25, 1.5),
];

/// The two morphology parameters (leg extensions in mm), always over their full range.
pub const MORPHOLOGY_PARAMS: [ParamSpec; MORPHOLOGY_GENES] = [
    ParamSpec::full("femur_mm", 0.0, 50.0),
    ParamSpec::full("tibia_mm", 0.0, 95.0),
];

/// The spec of gene `index` (gait genes first, then morphology), if it exists.
pub fn spec(index: usize) -> Option<&'static ParamSpec> {
    GAIT_PARAMS
        .get(index)
        .or_else(|| MORPHOLOGY_PARAMS.get(index.wrapping_sub(GAIT_GENES)))
}

/// Every gene's range `(lo, hi)` at complexity `c`, in gene order (gait genes, then the two
/// morphology genes when `morphology`): what a gene means at that complexity.
pub fn ranges_at(c: f64, morphology: bool) -> Vec<(f64, f64)> {
    let gait = GAIT_PARAMS.iter().map(|p| p.range_at(c));
    let legs = MORPHOLOGY_PARAMS
        .iter()
        .filter(|_| morphology)
        .map(|p| p.range_at(c));
    gait.chain(legs).collect()
}

/// Controller complexity, a checked number in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd)]
pub struct Complexity(f64);

impl Complexity {
    /// A complexity; errors unless finite and in [0, 1].
    pub fn new(c: f64) -> Result<Complexity, GaitError> {
        if c.is_finite() && (0.0..=1.0).contains(&c) {
            Ok(Complexity(c))
        } else {
            Err(GaitError::ComplexityOutOfRange { value: c })
        }
    }

    /// The value in [0, 1].
    pub fn value(self) -> f64 {
        self.0
    }
}

/// A genotype: 16 gait genes and optionally the 2 morphology genes, all in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Genotype {
    genes: [f64; GAIT_GENES],
    morphology: Option<[f64; MORPHOLOGY_GENES]>,
}

fn check_gene(index: usize, g: f64) -> Result<(), GaitError> {
    if g.is_finite() && (0.0..=1.0).contains(&g) {
        Ok(())
    } else {
        Err(GaitError::GeneOutOfRange { index, value: g })
    }
}

impl Genotype {
    /// A genotype without morphology genes.
    pub fn new(genes: [f64; GAIT_GENES]) -> Result<Genotype, GaitError> {
        for (i, &g) in genes.iter().enumerate() {
            check_gene(i, g)?;
        }
        Ok(Genotype {
            genes,
            morphology: None,
        })
    }

    /// A genotype from a slice of 16 genes (no morphology) or 18 genes (with morphology).
    pub fn from_slice(genes: &[f64]) -> Result<Genotype, GaitError> {
        for (i, &g) in genes.iter().enumerate() {
            check_gene(i, g)?;
        }
        let mut gait = [0.0; GAIT_GENES];
        match genes.len() {
            GAIT_GENES => {
                gait.copy_from_slice(genes);
                Ok(Genotype {
                    genes: gait,
                    morphology: None,
                })
            }
            ALL_GENES => {
                gait.copy_from_slice(&genes[..GAIT_GENES]);
                Ok(Genotype {
                    genes: gait,
                    morphology: Some([genes[GAIT_GENES], genes[GAIT_GENES + 1]]),
                })
            }
            got => Err(GaitError::WrongGeneCount { got }),
        }
    }

    /// The genotype with every gene at `g` (no morphology), e.g. 0.5 for "the centre of every range".
    pub fn uniform(g: f64) -> Result<Genotype, GaitError> {
        Genotype::new([g; GAIT_GENES])
    }

    /// The 16 gait genes.
    pub fn gait_genes(&self) -> &[f64; GAIT_GENES] {
        &self.genes
    }

    /// The morphology genes, when the genotype has them.
    pub fn morphology_genes(&self) -> Option<&[f64; MORPHOLOGY_GENES]> {
        self.morphology.as_ref()
    }

    /// Number of genes (16 or 18).
    pub fn len(&self) -> usize {
        GAIT_GENES + self.morphology.map_or(0, |_| MORPHOLOGY_GENES)
    }

    /// Never true: a genotype has at least 16 genes (here for the `len` convention).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Gene `index` (gait genes first, then morphology).
    pub fn gene(&self, index: usize) -> Option<f64> {
        self.genes.get(index).copied().or_else(|| {
            self.morphology
                .as_ref()
                .and_then(|m| m.get(index.wrapping_sub(GAIT_GENES)).copied())
        })
    }
}

/// Leg segment extensions of the linear actuators (mm, the same on all four legs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LegExtensions {
    /// Femur extension, 0–50 mm.
    pub femur_mm: f64,
    /// Tibia extension, 0–95 mm.
    pub tibia_mm: f64,
}

impl LegExtensions {
    /// The length of each actuator channel (board order: femur, tibia of FL, FR, BR, BL), mm.
    #[must_use]
    pub fn channel_lengths_mm(&self) -> [f64; CHANNELS] {
        Channel::ALL.map(|c| match c.segment() {
            Segment::Femur => self.femur_mm,
            Segment::Tibia => self.tibia_mm,
        })
    }

    /// Checked extensions: each finite and within the actuator's range.
    pub fn new(femur_mm: f64, tibia_mm: f64) -> Result<LegExtensions, GaitError> {
        for (spec, v) in MORPHOLOGY_PARAMS.iter().zip([femur_mm, tibia_mm]) {
            if !(v.is_finite() && (spec.min..=spec.max).contains(&v)) {
                return Err(GaitError::ExtensionOutOfRange {
                    name: spec.name,
                    value_mm: v,
                });
            }
        }
        Ok(LegExtensions { femur_mm, tibia_mm })
    }
}

/// One parameter's value and its allowed range at the phenotype's complexity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamValue {
    /// The table row.
    pub spec: &'static ParamSpec,
    /// The value the gene selected.
    pub value: f64,
    /// Lower end of the allowed range at this complexity.
    pub lo: f64,
    /// Upper end of the allowed range at this complexity.
    pub hi: f64,
}

/// The decoded parameters: every gene mapped through the complexity, in gene order.
///
/// Ground points are in their gene order here (not yet sorted front/back).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaitParams {
    /// The 16 gait parameters in gene order.
    pub gait: [ParamValue; GAIT_GENES],
    /// The morphology parameters, when the genotype has morphology genes.
    pub morphology: Option<[ParamValue; MORPHOLOGY_GENES]>,
    /// The complexity they were decoded at.
    pub complexity: Complexity,
}

/// Gene indices, for readable access to `GaitParams::gait`.
pub mod gene {
    /// Ground point, front (before sorting), y mm.
    pub const GROUND_FRONT_Y: usize = 0;
    /// Ground point, back (before sorting), y mm.
    pub const GROUND_BACK_Y: usize = 1;
    /// First air point x mm (then y, z; air 2 and 3 follow at +3 and +6).
    pub const AIR1_X: usize = 2;
    /// Wag phase, rad.
    pub const WAG_PHASE: usize = 11;
    /// Wag amplitude sideways, mm.
    pub const WAG_AMPLITUDE_X: usize = 12;
    /// Wag amplitude forward, mm.
    pub const WAG_AMPLITUDE_Y: usize = 13;
    /// Lift duration, fraction of the period.
    pub const LIFT_DURATION: usize = 14;
    /// Gait frequency, Hz.
    pub const FREQUENCY: usize = 15;
}

fn decode(spec: &'static ParamSpec, g: f64, c: f64) -> ParamValue {
    let (lo, hi) = spec.range_at(c);
    ParamValue {
        spec,
        value: lo + g * (hi - lo),
        lo,
        hi,
    }
}

impl GaitParams {
    /// Map a genotype through complexity `c`.
    pub fn decode(genotype: &Genotype, c: Complexity) -> GaitParams {
        let c_val = c.value();
        let gait = core::array::from_fn(|i| decode(&GAIT_PARAMS[i], genotype.genes[i], c_val));
        let morphology = genotype
            .morphology
            .map(|m| core::array::from_fn(|i| decode(&MORPHOLOGY_PARAMS[i], m[i], c_val)));
        GaitParams {
            gait,
            morphology,
            complexity: c,
        }
    }

    /// Every parameter by name with its decoded value (gait genes, then morphology): the
    /// phenotype an evaluation journals.
    pub fn phenotype_json(&self) -> serde_json::Value {
        let mut map = serde_json::Map::new();
        for v in self.gait.iter().chain(self.morphology.iter().flatten()) {
            map.insert(v.spec.name.to_string(), serde_json::json!(v.value));
        }
        serde_json::Value::Object(map)
    }

    /// Value of gait gene `index` (see [`gene`]); out-of-range indices give 0.
    pub fn value(&self, index: usize) -> f64 {
        self.gait.get(index).map_or(0.0, |p| p.value)
    }

    /// Air point `k` (0, 1, 2) as (x, y, z) mm, z above the ground.
    pub fn air_point(&self, k: usize) -> [f64; 3] {
        let base = gene::AIR1_X + 3 * k;
        [self.value(base), self.value(base + 1), self.value(base + 2)]
    }

    /// Leg extensions from the morphology genes, or `fallback` when the genotype has none.
    pub fn extensions_or(&self, fallback: LegExtensions) -> LegExtensions {
        match self.morphology {
            Some([f, t]) => LegExtensions {
                femur_mm: f.value,
                tibia_mm: t.value,
            },
            None => fallback,
        }
    }

    /// Every parameter in gene order (gait, then morphology).
    pub fn iter(&self) -> impl Iterator<Item = &ParamValue> {
        self.gait.iter().chain(self.morphology.iter().flatten())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn c(v: f64) -> Complexity {
        Complexity::new(v).unwrap()
    }

    #[test]
    fn c0_ranges_are_min_range_centred_on_default_shifted_inside() {
        for spec in GAIT_PARAMS.iter().chain(MORPHOLOGY_PARAMS.iter()) {
            let (lo, hi) = spec.range_at(0.0);
            match spec.default {
                None => assert_eq!((lo, hi), (spec.min, spec.max), "{}", spec.name),
                Some(d) => {
                    assert!((hi - lo - spec.min_range).abs() < 1e-12, "{}", spec.name);
                    assert!(lo >= spec.min && hi <= spec.max, "{}", spec.name);
                    let centred = (d - spec.min_range / 2.0, d + spec.min_range / 2.0);
                    if centred.0 >= spec.min && centred.1 <= spec.max {
                        assert!((lo - centred.0).abs() < 1e-12, "{}", spec.name);
                    } else {
                        // Shifted: the range touches the bound it would have crossed.
                        assert!(lo == spec.min || hi == spec.max, "{}", spec.name);
                    }
                }
            }
        }
        // The table's concrete c = 0 ranges.
        let expect = [
            (25.0, 75.0),
            (-125.0, -75.0),
            (0.0, 0.0),
            (50.0, 100.0),
            (25.0, 35.0),
            (0.0, 0.0),
            (0.0, 0.0),
            (45.0, 55.0),
            (0.0, 0.0),
            (-100.0, -50.0),
            (45.0, 55.0),
            (-0.1, 0.1),
            (0.0, 5.0),
            (0.0, 5.0),
            (0.15, 0.20),
            (0.25, 1.5),
        ];
        for (spec, (lo, hi)) in GAIT_PARAMS.iter().zip(expect) {
            let r = spec.range_at(0.0);
            assert!(
                (r.0 - lo).abs() < 1e-12 && (r.1 - hi).abs() < 1e-12,
                "{}: {r:?}",
                spec.name
            );
        }
    }

    #[test]
    fn c1_genes_0_and_1_give_min_and_max() {
        for (i, spec) in GAIT_PARAMS.iter().enumerate() {
            let mut zeros = [0.5; GAIT_GENES];
            zeros[i] = 0.0;
            let mut ones = [0.5; GAIT_GENES];
            ones[i] = 1.0;
            let p0 = GaitParams::decode(&Genotype::new(zeros).unwrap(), c(1.0));
            let p1 = GaitParams::decode(&Genotype::new(ones).unwrap(), c(1.0));
            assert_eq!(p0.value(i), spec.min, "{}", spec.name);
            assert!((p1.value(i) - spec.max).abs() < 1e-12, "{}", spec.name);
        }
        let g = Genotype::from_slice(&[1.0; ALL_GENES]).unwrap();
        let p = GaitParams::decode(&g, c(1.0));
        let m = p.morphology.unwrap();
        assert_eq!((m[0].value, m[1].value), (50.0, 95.0));
    }

    #[test]
    fn all_half_at_c0_gives_defaults_where_the_min_range_fits() {
        let p = GaitParams::decode(&Genotype::uniform(0.5).unwrap(), c(0.0));
        for pv in p.gait.iter() {
            let s = pv.spec;
            match s.default {
                Some(d) if d - s.min_range / 2.0 >= s.min && d + s.min_range / 2.0 <= s.max => {
                    assert!((pv.value - d).abs() < 1e-12, "{}: {}", s.name, pv.value);
                }
                Some(_) => assert!((pv.value - (pv.lo + pv.hi) / 2.0).abs() < 1e-12),
                None => assert!((pv.value - (s.min + s.max) / 2.0).abs() < 1e-12),
            }
        }
        assert_eq!(p.value(gene::WAG_AMPLITUDE_X), 2.5);
        assert_eq!(p.value(gene::WAG_AMPLITUDE_Y), 2.5);
        assert!((p.value(gene::LIFT_DURATION) - 0.175).abs() < 1e-12);
        assert_eq!(p.value(10), 50.0); // air-3 z: the paper's default
        assert!((p.value(gene::FREQUENCY) - 0.875).abs() < 1e-12);
    }

    #[test]
    fn ranges_grow_monotonically_and_stay_inside_bounds() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..2000 {
            let c1: f64 = rng.random();
            let c2: f64 = rng.random();
            let (a, b) = if c1 < c2 { (c1, c2) } else { (c2, c1) };
            for s in GAIT_PARAMS.iter() {
                let (lo_a, hi_a) = s.range_at(a);
                let (lo_b, hi_b) = s.range_at(b);
                assert!(lo_a >= s.min - 1e-12 && hi_a <= s.max + 1e-12, "{}", s.name);
                assert!(hi_b - lo_b >= hi_a - lo_a - 1e-12, "{}", s.name);
                let g: f64 = rng.random();
                let v = s.value_at(g, a);
                assert!(v >= lo_a - 1e-12 && v <= hi_a + 1e-12);
            }
        }
    }

    #[test]
    fn rejects_bad_genes_and_complexity() {
        assert!(matches!(
            Genotype::from_slice(&[0.5; 15]),
            Err(GaitError::WrongGeneCount { got: 15 })
        ));
        let mut g = [0.5; GAIT_GENES];
        g[3] = 1.5;
        assert!(matches!(
            Genotype::new(g),
            Err(GaitError::GeneOutOfRange { index: 3, .. })
        ));
        g[3] = f64::NAN;
        assert!(Genotype::new(g).is_err());
        assert!(Complexity::new(-0.01).is_err());
        assert!(Complexity::new(f64::INFINITY).is_err());
        assert!(LegExtensions::new(51.0, 0.0).is_err());
        assert!(LegExtensions::new(0.0, 95.0).is_ok());
    }
}
