//! The ground an experiment's simulated robot walks on, as its configuration records it:
//! `flat`, `rough:H_MM` (a seeded height field with node heights up to H mm) or `slope:DEG`
//! (uphill forward). See `docs/terrain.md`.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The highest rough ground, mm (the simulator's limit).
pub const MAX_ROUGH_MM: f64 = 100.0;
/// The steepest slope, degrees (the simulator's limit: the robot starts tilted with it, and
/// the control loop's fall rule allows 30° of tilt from vertical).
pub const MAX_SLOPE_DEG: f64 = 20.0;

/// The ground of an experiment's simulated robot.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Terrain {
    /// Flat floor (every experiment before terrains existed).
    #[default]
    Flat,
    /// Rough ground: a height field with a node every 5 cm, each node's height uniform in
    /// [0, `height_mm`]; a new field for every evaluation with the simulator's noise on.
    Rough {
        /// The highest node, mm.
        height_mm: f64,
    },
    /// A plane rising along the robot's forward direction.
    Slope {
        /// Its angle, degrees (negative: downhill).
        degrees: f64,
    },
}

/// A terrain that does not parse or that the simulator cannot build.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TerrainError {
    /// Not `flat`, `rough:H_MM` or `slope:DEG`.
    #[error(
        "terrain {0:?}: expected flat, rough:H_MM (e.g. rough:20) or slope:DEG (e.g. slope:5)"
    )]
    Syntax(String),
    /// Outside the simulator's limits.
    #[error(
        "terrain {0}: rough ground must be 0–{MAX_ROUGH_MM} mm high and a slope within \
         ±{MAX_SLOPE_DEG}°"
    )]
    Range(String),
}

impl Terrain {
    /// Whether it is flat (the default, left out of `config.json`).
    pub fn is_flat(&self) -> bool {
        *self == Terrain::Flat
    }

    /// Checks the simulator's limits.
    ///
    /// # Errors
    /// [`TerrainError::Range`].
    pub fn validate(&self) -> Result<(), TerrainError> {
        let ok = match *self {
            Terrain::Flat => true,
            Terrain::Rough { height_mm } => height_mm > 0.0 && height_mm <= MAX_ROUGH_MM,
            Terrain::Slope { degrees } => degrees.is_finite() && degrees.abs() <= MAX_SLOPE_DEG,
        };
        if ok {
            Ok(())
        } else {
            Err(TerrainError::Range(self.to_string()))
        }
    }

    /// For experiment ids: empty for flat, `-rough20`, `-slope5`.
    pub fn id_suffix(&self) -> String {
        match *self {
            Terrain::Flat => String::new(),
            Terrain::Rough { height_mm } => format!("-rough{height_mm}"),
            Terrain::Slope { degrees } => format!("-slope{degrees}"),
        }
    }
}

impl std::fmt::Display for Terrain {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Terrain::Flat => write!(f, "flat"),
            Terrain::Rough { height_mm } => write!(f, "rough:{height_mm}"),
            Terrain::Slope { degrees } => write!(f, "slope:{degrees}"),
        }
    }
}

impl std::str::FromStr for Terrain {
    type Err = TerrainError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let syntax = || TerrainError::Syntax(s.to_string());
        let t = match s.trim().split_once(':') {
            None if s.trim() == "flat" => Terrain::Flat,
            Some(("rough", h)) => Terrain::Rough {
                height_mm: h.trim().parse().map_err(|_| syntax())?,
            },
            Some(("slope", d)) => Terrain::Slope {
                degrees: d.trim().parse().map_err(|_| syntax())?,
            },
            _ => return Err(syntax()),
        };
        t.validate()?;
        Ok(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_formats_and_refuses() {
        for text in ["flat", "rough:20", "slope:5", "slope:-3.5"] {
            let t: Terrain = text.parse().unwrap();
            assert_eq!(t.to_string(), text);
        }
        assert_eq!(
            "rough:20".parse::<Terrain>().unwrap().id_suffix(),
            "-rough20"
        );
        for bad in ["", "hilly", "rough", "rough:x", "slope:"] {
            assert!(
                matches!(bad.parse::<Terrain>(), Err(TerrainError::Syntax(_))),
                "{bad}"
            );
        }
        for bad in ["rough:0", "rough:150", "slope:25"] {
            assert!(
                matches!(bad.parse::<Terrain>(), Err(TerrainError::Range(_))),
                "{bad}"
            );
        }
        let json = serde_json::to_string(&Terrain::Rough { height_mm: 20.0 }).unwrap();
        assert_eq!(json, r#"{"rough":{"height_mm":20.0}}"#);
        assert_eq!(serde_json::to_string(&Terrain::Flat).unwrap(), r#""flat""#);
    }
}
