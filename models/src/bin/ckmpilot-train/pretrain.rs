//! `ckmpilot-train pretrain`: the shipped default CKMs, from drawing the paper dataset to the
//! report.

use std::path::PathBuf;

use anyhow::{Context, Result};

use models::ckm::{Size, Variant};
use models::dataset::DatasetConfig;

use crate::dataset::measure;
use crate::train_ckm::{TrainArgs, train_and_report};
use crate::world::load_world;

#[derive(Debug, clap::Args)]
pub struct PretrainArgs {
    /// Scenario TOML; the built-in paper scenario if omitted.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Links drawn in all; the flight split leaves about 59 % for training, so 90,000 gives
    /// more than 50,000 training links.
    #[arg(long, default_value_t = 90_000)]
    samples: usize,
    #[command(flatten)]
    train: TrainArgs,
    #[arg(long, default_value = "models/pretrained")]
    out: PathBuf,
    #[arg(long, default_value = "out/pretrain")]
    work: PathBuf,
}

pub fn run(args: PretrainArgs) -> Result<()> {
    let PretrainArgs {
        scenario,
        samples,
        train,
        out,
        work,
    } = args;
    let world = load_world(scenario.as_deref())?;
    let cfg = DatasetConfig {
        samples,
        seed: train.seed,
        ..Default::default()
    };
    let data = measure(&world, &cfg)?;
    std::fs::create_dir_all(&work).with_context(|| format!("creating {}", work.display()))?;
    let csv = work.join("dataset.csv");
    models::dataset::write_csv(&csv, &world, &data)?;
    let cfg = train.config();
    let models: Vec<_> = Variant::ALL
        .map(|v| (v, Size::Paper))
        .into_iter()
        .chain([(Variant::Kd, Size::Compact)])
        .collect();
    train_and_report(&world, &data, &csv, &models, &cfg, &out)
}
