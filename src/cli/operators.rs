//! The evolutionary operators a run uses, as options shared by `dyret evolve` and `dyret grid`:
//! the mutation step, bound handling, per-gene probability, population rounding and whether a
//! genotype may be evaluated twice. Every one is recorded in the experiment's `config.json`.

use dyret::evolution::mutation::{PAPER_SIGMA, SFERES2_EFFECTIVE_SIGMA};
use dyret::evolution::{Bounds, PopulationRounding};
use dyret::supervisor::ExperimentConfig;

/// Operator options (`--sigma`, `--bounds`, `--gene-prob`, `--population-rounding`,
/// `--allow-repeats`).
#[derive(clap::Args, Debug, Clone)]
pub struct OperatorArgs {
    /// Gaussian mutation step in gene units (genes span [0, 1]): a number, `paper` (1/6, the
    /// paper's stated value) or `sferes2` (1/36: Sferes2 squares the value it is given, so this
    /// is the step the paper's runs took).
    #[arg(long, default_value = "paper", value_parser = sigma)]
    pub sigma: f64,
    /// What a mutation that leaves [0, 1] does: fold back (`reflect`, DyRET's copy of Sferes2)
    /// or stop at the bound (`clamp`, stock Sferes2).
    #[arg(long, value_enum, default_value_t = Bounds::Reflect)]
    pub bounds: Bounds,
    /// Probability that each gene is mutated (the paper: 1).
    #[arg(long = "gene-prob", default_value_t = 1.0, value_parser = probability)]
    pub gene_prob: f64,
    /// How the paper's population size (8 + 56·complexity) is rounded to a power of two:
    /// nearest in log₂ space (0.7 → 64) or by absolute difference (0.7 → 32).
    #[arg(long, value_enum, default_value_t = PopulationRounding::Log2)]
    pub population_rounding: PopulationRounding,
    /// Let the run evaluate a genotype it has bred before (an unmutated copy of a parent, say).
    /// By default such a child is mutated again, so no evaluation repeats one.
    #[arg(long)]
    pub allow_repeats: bool,
}

/// `--sigma`: a positive number or a preset.
pub fn sigma(s: &str) -> Result<f64, String> {
    match s.trim() {
        "paper" => Ok(PAPER_SIGMA),
        "sferes2" => Ok(SFERES2_EFFECTIVE_SIGMA),
        other => {
            let v: f64 = other
                .parse()
                .map_err(|_| format!("not a number or preset (paper, sferes2): {s:?}"))?;
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(format!("sigma must be finite and above 0, got {v}"))
            }
        }
    }
}

/// `--gene-prob`: a probability in (0, 1].
pub fn probability(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("not a number: {s:?}"))?;
    if v > 0.0 && v <= 1.0 {
        Ok(v)
    } else {
        Err(format!(
            "the per-gene probability must be in (0, 1], got {v}"
        ))
    }
}

impl OperatorArgs {
    /// Puts the operators into an experiment's configuration.
    pub fn apply(&self, config: &mut ExperimentConfig) {
        config.mutation.sigma = self.sigma;
        config.mutation.bounds = self.bounds;
        config.mutation.gene_probability = self.gene_prob;
        config.population_rounding = self.population_rounding;
        config.unique_genotypes = !self.allow_repeats;
    }

    /// What an experiment id adds for operators other than the defaults (empty for the
    /// defaults), so that the same options name the same experiment and other ones another.
    pub fn id_suffix(&self) -> String {
        let mut s = String::new();
        if self.sigma == SFERES2_EFFECTIVE_SIGMA {
            s.push_str("-sferes2");
        } else if self.sigma != PAPER_SIGMA {
            s.push_str(&format!("-sigma{}", self.sigma));
        }
        if self.bounds == Bounds::Clamp {
            s.push_str("-clamp");
        }
        if self.gene_prob != 1.0 {
            s.push_str(&format!("-gp{}", self.gene_prob));
        }
        if self.population_rounding == PopulationRounding::Linear {
            s.push_str("-linpop");
        }
        if self.allow_repeats {
            s.push_str("-repeats");
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_and_numbers() {
        assert_eq!(sigma("paper"), Ok(1.0 / 6.0));
        assert_eq!(sigma("sferes2"), Ok(1.0 / 36.0));
        assert_eq!(sigma("0.1"), Ok(0.1));
        assert!(sigma("0").is_err());
        assert!(sigma("-1").is_err());
        assert!(sigma("lots").is_err());
        assert_eq!(probability("0.5"), Ok(0.5));
        assert!(probability("0").is_err());
        assert!(probability("1.1").is_err());
    }
}
