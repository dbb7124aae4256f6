//! The variable-complexity gait controller of the paper (§3.2): complexity mapping, looping spline,
//! balancing wag and inverse kinematics, giving joint targets for all 12 joints at time t.
//!
//! Pure math: no I/O, and nothing allocates after [`Gait::new`]. See `docs/gait.md` for the design
//! and every point where the paper and the original code differ.
//!
//! ```
//! use dyret::gait::{Complexity, Gait, Genotype, JointTargets, LegExtensions};
//! let genotype = Genotype::uniform(0.5).unwrap();
//! let gait = Gait::new(&genotype, Complexity::new(0.25).unwrap(), LegExtensions::default());
//! let mut out = JointTargets::default();
//! gait.targets(0.3, &mut out);
//! assert!(out.joints_rad.iter().all(|q| q.is_finite()));
//! ```

pub mod generator;
pub mod ik;
pub mod params;
pub mod spline;
pub mod svg;
pub mod trajectory;
pub mod wag;

pub use generator::{Gait, JointTargets, JOINTS};
pub use ik::{IkError, JointAngles, LegGeometry};
pub use params::{Complexity, GaitParams, Genotype, LegExtensions};
pub use trajectory::Trajectory;
pub use wag::Wag;

/// Errors building a gait phenotype from its inputs.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum GaitError {
    /// A gene is not a finite number in [0, 1].
    #[error("gene {index} is {value}, not in [0, 1]")]
    GeneOutOfRange {
        /// Gene index (gene order, morphology last).
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A genotype needs 16 genes, or 18 with morphology.
    #[error("a genotype has 16 genes (18 with morphology), got {got}")]
    WrongGeneCount {
        /// Number of genes given.
        got: usize,
    },
    /// Complexity is not a finite number in [0, 1].
    #[error("complexity {value} is not in [0, 1]")]
    ComplexityOutOfRange {
        /// The offending value.
        value: f64,
    },
    /// A leg extension is outside its actuator's range.
    #[error("{name} extension {value_mm} mm is out of range")]
    ExtensionOutOfRange {
        /// Which extension.
        name: &'static str,
        /// The offending value, mm.
        value_mm: f64,
    },
}

/// The four legs in DyRET's order (servo IDs 0–2, 3–5, 6–8, 9–11).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Leg {
    /// Front left, servos 0–2.
    FrontLeft,
    /// Front right, servos 3–5.
    FrontRight,
    /// Back right, servos 6–8.
    BackRight,
    /// Back left, servos 9–11.
    BackLeft,
}

impl Leg {
    /// All legs in servo order.
    pub const ALL: [Leg; 4] = [
        Leg::FrontLeft,
        Leg::FrontRight,
        Leg::BackRight,
        Leg::BackLeft,
    ];

    /// Position in [`Leg::ALL`] (servo ID of the coxa / 3).
    pub fn index(self) -> usize {
        match self {
            Leg::FrontLeft => 0,
            Leg::FrontRight => 1,
            Leg::BackRight => 2,
            Leg::BackLeft => 3,
        }
    }

    /// True for the two left legs.
    pub fn is_left(self) -> bool {
        matches!(self, Leg::FrontLeft | Leg::BackLeft)
    }

    /// True for the two front legs.
    pub fn is_front(self) -> bool {
        matches!(self, Leg::FrontLeft | Leg::FrontRight)
    }

    /// Short name: FL, FR, BR, BL.
    pub fn name(self) -> &'static str {
        match self {
            Leg::FrontLeft => "FL",
            Leg::FrontRight => "FR",
            Leg::BackRight => "BR",
            Leg::BackLeft => "BL",
        }
    }

    /// Phase offset in the gait cycle (FL 0, FR 0.5, BR 0.75, BL 0.25: lift order FL → BR → FR → BL).
    pub fn phase_offset(self) -> f64 {
        match self {
            Leg::FrontLeft => 0.0,
            Leg::FrontRight => 0.5,
            Leg::BackRight => 0.75,
            Leg::BackLeft => 0.25,
        }
    }
}
