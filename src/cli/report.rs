//! `dyret report`: SVG figures, one self-contained HTML page and CSVs for an experiment
//! directory or a grid directory (see `docs/grid.md`).

use std::path::PathBuf;

use anyhow::Context as _;
use dyret::report::write_report;

/// Arguments of `dyret report`.
#[derive(clap::Args, Debug)]
pub struct ReportArgs {
    /// An experiment directory, or a directory of them (a grid).
    pub dir: PathBuf,
    /// Where to write the report (default: DIR/report).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Runs `dyret report`.
pub fn run(args: &ReportArgs) -> anyhow::Result<()> {
    let out = args.out.clone().unwrap_or_else(|| args.dir.join("report"));
    let files = write_report(&args.dir, &out)
        .with_context(|| format!("reporting on {}", args.dir.display()))?;
    println!(
        "{} experiments ({} finished): {} SVGs, {} CSVs",
        files.experiments,
        files.finished,
        files.svgs.len(),
        files.csvs.len()
    );
    println!("{}", files.html.display());
    Ok(())
}
