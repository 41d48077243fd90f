//! `ckmpilot-train baselines`: fit and score the CKM baselines on a dataset.

use std::path::PathBuf;

use anyhow::{Context, Result};

use crate::world::load_world;

#[derive(Debug, clap::Args)]
pub struct BaselinesArgs {
    /// Dataset CSV from `ckmpilot-train dataset`.
    #[arg(long)]
    data: PathBuf,
    /// The scenario the dataset was drawn on; the built-in paper scenario if omitted.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Neighbours of the kNN baseline.
    #[arg(long, default_value_t = models::report::KNN_K)]
    k: usize,
    #[arg(long, default_value = "out/baselines")]
    out: PathBuf,
}

pub fn run(args: BaselinesArgs) -> Result<()> {
    let BaselinesArgs {
        data,
        scenario,
        k,
        out,
    } = args;
    let world = load_world(scenario.as_deref())?;
    let samples = models::dataset::read_csv(&data)?;
    let report = models::report::baselines(&world, &samples, k);
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    print!("{}", models::report::write(&report, &out)?);
    Ok(())
}
