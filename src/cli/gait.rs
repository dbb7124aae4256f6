//! `dyret gait show`: print a gait phenotype with every parameter's allowed range, as text, JSON
//! lines or a side-view SVG.

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::{Args, Subcommand};
use dyret::gait::params::{ALL_GENES, GAIT_GENES};
use dyret::gait::{svg, Complexity, Gait, Genotype, LegExtensions};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// `dyret gait …`
#[derive(Args, Debug)]
pub struct GaitArgs {
    #[command(subcommand)]
    command: GaitCommand,
}

#[derive(Subcommand, Debug)]
enum GaitCommand {
    /// Print the phenotype of a genotype at one or more complexities.
    Show(ShowArgs),
}

#[derive(Args, Debug)]
struct ShowArgs {
    /// Complexities, fractions in [0, 1] (0–100 %), comma-separated.
    #[arg(long, value_delimiter = ',', required = true, num_args = 1.., value_parser = super::values::complexity)]
    complexity: Vec<f64>,
    /// Genes in [0, 1], comma-separated: 16, or 18 with --morphology (default: all 0.5).
    #[arg(long, value_delimiter = ',', conflicts_with = "seed")]
    genotype: Option<Vec<f64>>,
    /// Draw the genotype at random (uniform genes) from this seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Add the two morphology genes (femur and tibia extension).
    #[arg(long)]
    morphology: bool,
    /// One JSON object per complexity, one per line.
    #[arg(long)]
    json: bool,
    /// Also write a side-view SVG (one panel per complexity) to this file.
    #[arg(long)]
    svg: Option<PathBuf>,
}

/// Run `dyret gait …`.
pub fn run(args: GaitArgs) -> anyhow::Result<()> {
    match args.command {
        GaitCommand::Show(show) => run_show(show),
    }
}

fn genotype(args: &ShowArgs) -> anyhow::Result<Genotype> {
    let n = if args.morphology {
        ALL_GENES
    } else {
        GAIT_GENES
    };
    let genes: Vec<f64> = match (&args.genotype, args.seed) {
        (Some(g), _) => {
            if g.len() != n {
                bail!(
                    "--genotype needs {n} genes{}, got {}",
                    if args.morphology {
                        " with --morphology"
                    } else {
                        ""
                    },
                    g.len()
                );
            }
            g.clone()
        }
        (None, Some(seed)) => {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            (0..n).map(|_| rng.random::<f64>()).collect()
        }
        (None, None) => vec![0.5; n],
    };
    Ok(Genotype::from_slice(&genes)?)
}

fn run_show(args: ShowArgs) -> anyhow::Result<()> {
    let genotype = genotype(&args)?;
    let mut gaits = Vec::with_capacity(args.complexity.len());
    for &c in &args.complexity {
        gaits.push(Gait::new(
            &genotype,
            Complexity::new(c)?,
            LegExtensions::default(),
        ));
    }
    let genes: Vec<f64> = (0..genotype.len())
        .filter_map(|i| genotype.gene(i))
        .collect();
    for gait in &gaits {
        if args.json {
            println!("{}", json_line(gait, &genes)?);
        } else {
            print_text(gait, &genes);
        }
    }
    if let Some(path) = &args.svg {
        std::fs::write(path, svg::side_view(&gaits))
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// One line of `--json` output; field order is the documented output order.
#[derive(Serialize)]
struct JsonPhenotype<'a> {
    complexity: f64,
    genotype: &'a [f64],
    parameters: Vec<JsonParameter>,
}

#[derive(Serialize)]
struct JsonParameter {
    name: &'static str,
    value: f64,
    min: f64,
    max: f64,
}

fn json_line(gait: &Gait, genes: &[f64]) -> anyhow::Result<String> {
    let line = JsonPhenotype {
        complexity: gait.params().complexity.value(),
        genotype: genes,
        parameters: gait
            .params()
            .iter()
            .map(|p| JsonParameter {
                name: p.spec.name,
                value: p.value,
                min: p.lo,
                max: p.hi,
            })
            .collect(),
    };
    Ok(serde_json::to_string(&line)?)
}

fn print_text(gait: &Gait, genes: &[f64]) {
    let params = gait.params();
    let genes: Vec<String> = genes.iter().map(|g| format!("{g:.4}")).collect();
    println!("complexity {}", params.complexity.value());
    println!("genotype {}", genes.join(","));
    println!(
        "{:<16} {:>10} {:>10} {:>10}",
        "parameter", "value", "min", "max"
    );
    for p in params.iter() {
        println!(
            "{:<16} {:>10.4} {:>10.4} {:>10.4}",
            p.spec.name, p.value, p.lo, p.hi
        );
    }
    let t = gait.trajectory();
    let order = t.air_order();
    println!(
        "air order {}-{}-{}, stance {:.1} mm, swing {:.1} mm, period {:.3} s, ground z {:.1} mm",
        order[0] + 1,
        order[1] + 1,
        order[2] + 1,
        t.stance_length_mm(),
        t.swing_length_mm(),
        gait.period_s(),
        gait.ground_z_mm()
    );
    println!();
}
