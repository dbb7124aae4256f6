//! Value parsers shared by the subcommands' arguments.

/// Parses a gait complexity: a fraction in [0, 1] (0–100 %). A value that reads like a
/// percentage (above 1, at most 100) is refused with the fraction it probably means.
///
/// # Errors
/// Not a number, not finite, or outside [0, 1].
pub fn complexity(s: &str) -> Result<f64, String> {
    let value: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("not a number: {s:?} (a fraction in [0, 1], e.g. 0.2 for 20 %)"))?;
    if (0.0..=1.0).contains(&value) {
        return Ok(value);
    }
    if value > 1.0 && value <= 100.0 {
        return Err(format!(
            "complexity is a fraction in [0, 1] (0–100 %), got {value}; did you mean {}?",
            value / 100.0
        ));
    }
    Err(format!(
        "complexity is a fraction in [0, 1] (0–100 %), got {value}"
    ))
}

/// A complexity schedule from the command line, `EVALUATIONS:COMPLEXITY,…` (first pair at 0).
#[derive(Debug, Clone, PartialEq)]
pub struct ScheduleArg {
    /// The complexity the run starts at.
    pub start: f64,
    /// The switches after it.
    pub steps: Vec<dyret::supervisor::ScheduleStep>,
}

impl ScheduleArg {
    /// For experiment ids: `c0.1_512-0.3_2048-0.6` (ids allow no `:` or `,`).
    pub fn id_part(&self) -> String {
        let mut s = format!("c{}", self.start);
        for step in &self.steps {
            s.push_str(&format!("_{}-{}", step.after_evaluations, step.complexity));
        }
        s
    }

    /// As written: `0:0.1,512:0.3,2048:0.6` (the grid's arms; a robot build has no grid).
    #[cfg_attr(not(feature = "sim"), allow(dead_code))]
    pub fn text(&self) -> String {
        dyret::supervisor::schedule::format_schedule(self.start, &self.steps)
    }
}

/// Parses `--complexity-schedule`.
///
/// # Errors
/// The schedule's [`dyret::supervisor::schedule::ScheduleError`], as text.
pub fn complexity_schedule(s: &str) -> Result<ScheduleArg, String> {
    let (start, steps) = dyret::supervisor::parse_schedule(s).map_err(|e| e.to_string())?;
    Ok(ScheduleArg { start, steps })
}

/// `n thing` or `n things`.
pub fn plural(n: u64, thing: &str) -> String {
    if n == 1 {
        format!("{n} {thing}")
    } else {
        format!("{n} {thing}s")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn complexity_takes_fractions_and_suggests_one_for_a_percentage() {
        assert_eq!(complexity("0.2"), Ok(0.2));
        assert_eq!(complexity("0"), Ok(0.0));
        assert_eq!(complexity("1"), Ok(1.0));
        let e = complexity("20").unwrap_err();
        assert!(e.contains("did you mean 0.2?"), "{e}");
        assert!(e.contains("0–100 %"), "{e}");
        let e = complexity("250").unwrap_err();
        assert!(!e.contains("did you mean"), "{e}");
        assert!(complexity("-0.1").is_err());
        assert!(complexity("NaN").is_err());
        assert!(complexity("lots").unwrap_err().contains("not a number"));
    }

    #[test]
    fn plural_counts() {
        assert_eq!(plural(1, "generation"), "1 generation");
        assert_eq!(plural(0, "experiment"), "0 experiments");
        assert_eq!(plural(3, "fault"), "3 faults");
    }
}
