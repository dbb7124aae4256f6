//! Validates the NSGA-II engine on a ZDT problem and prints one JSON line.
//!
//! `cargo run --release --example zdt -- --problem zdt1 --n-var 30 --pop 100 --evaluations 25000
//! --seed 1 --sigma 0.1667 --gene-prob 0.0333 --bounds clamp`
//!
//! The hypervolume is that of the final population's non-dominated set, objectives minimised as
//! usual for ZDT, at reference (1.1, 1.1). Whole generations are run while they fit the budget.
use anyhow::{bail, Context};
use clap::{Parser, ValueEnum};
use dyret::evolution::crossover::SbxConfig;
use dyret::evolution::zdt::Zdt;
use dyret::evolution::{
    hypervolume_2d_min, Bounds, MutationConfig, Nsga2, Nsga2Config, ZDT_REFERENCE,
};

#[derive(Debug, Clone, Copy, ValueEnum)]
enum BoundsArg {
    Reflect,
    Clamp,
}

#[derive(Debug, Parser)]
#[command(about = "Run NSGA-II on a ZDT problem and print the result as one JSON line")]
struct Args {
    /// zdt1, zdt2, zdt3, zdt4 or zdt6.
    #[arg(long)]
    problem: String,
    /// Number of variables (default: 30 for ZDT1-3, 10 for ZDT4 and ZDT6).
    #[arg(long)]
    n_var: Option<usize>,
    /// Population size (μ = λ).
    #[arg(long, default_value_t = 100)]
    pop: usize,
    /// Evaluation budget.
    #[arg(long, default_value_t = 25_000)]
    evaluations: u64,
    /// RNG seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Mutation σ in gene units (default 1/6).
    #[arg(long)]
    sigma: Option<f64>,
    /// Per-gene mutation probability (default 1).
    #[arg(long)]
    gene_prob: Option<f64>,
    /// Bound handling.
    #[arg(long, value_enum, default_value_t = BoundsArg::Reflect)]
    bounds: BoundsArg,
    /// Turn on SBX crossover with this pair probability (off by default).
    #[arg(long)]
    sbx: Option<f64>,
    /// Let the run evaluate a genotype it has bred before (by default a repeated child is
    /// mutated again).
    #[arg(long)]
    allow_repeats: bool,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let problem: Zdt = args.problem.parse()?;
    let n_var = args.n_var.unwrap_or(problem.default_variables());
    let defaults = MutationConfig::default();
    let cfg = Nsga2Config {
        population_size: args.pop,
        genotype_len: n_var,
        objectives: 2,
        mutation: MutationConfig {
            sigma: args.sigma.unwrap_or(defaults.sigma),
            gene_probability: args.gene_prob.unwrap_or(defaults.gene_probability),
            bounds: match args.bounds {
                BoundsArg::Reflect => Bounds::Reflect,
                BoundsArg::Clamp => Bounds::Clamp,
            },
        },
        crossover: args.sbx.map(|probability| SbxConfig {
            probability,
            ..SbxConfig::default()
        }),
        unique_genotypes: !args.allow_repeats,
    };
    if args.evaluations < args.pop as u64 {
        bail!("the budget must cover at least the initial population");
    }
    let mut engine = Nsga2::new(cfg.clone(), args.seed)?;
    let mut seen = std::collections::HashSet::new();
    let mut repeated = 0u64;
    while engine.evaluations() + args.pop as u64 <= args.evaluations {
        for c in engine.ask() {
            let bits: Vec<u64> = c.genotype.iter().map(|g| g.to_bits()).collect();
            if !seen.insert(bits) {
                repeated += 1;
            }
            let [f1, f2] = problem
                .evaluate(&c.genotype)
                .context("evaluating a genotype")?;
            engine.tell(c.id, &[-f1, -f2])?;
        }
    }
    let front: Vec<[f64; 2]> = engine
        .pareto_front()
        .iter()
        .map(|p| [-p.objectives[0], -p.objectives[1]])
        .collect();
    let hypervolume = hypervolume_2d_min(&front, ZDT_REFERENCE)?;
    let line = serde_json::json!({
        "problem": args.problem.to_ascii_lowercase(),
        "n_var": n_var,
        "pop": args.pop,
        "seed": args.seed,
        "sigma": cfg.mutation.sigma,
        "gene_prob": cfg.mutation.gene_probability,
        "bounds": cfg.mutation.bounds,
        "sbx": args.sbx,
        "unique_genotypes": cfg.unique_genotypes,
        "evaluations": engine.evaluations(),
        "repeated_evaluations": repeated,
        "redrawn_children": engine.redrawn(),
        "generations": engine.generation(),
        "front_size": front.len(),
        "hypervolume": hypervolume,
        "true_front_hypervolume": problem.true_front_hypervolume(),
    });
    println!("{line}");
    Ok(())
}
