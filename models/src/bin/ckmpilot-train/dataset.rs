//! `ckmpilot-train dataset`: draw a channel dataset and write it as CSV with its settings.

use std::path::PathBuf;

use anyhow::{Context, Result};

use models::dataset::{DatasetConfig, Sample, SamplingMode, Split};
use planner::scenario::World;

use crate::world::load_world;

#[derive(Debug, clap::Args)]
pub struct DatasetArgs {
    /// Scenario TOML; the built-in paper scenario if omitted.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// `flights`: measurement flights, split by flight; `uniform`: UAV uniform in the box,
    /// split by GU region.
    #[arg(long, value_enum, default_value_t = ModeArg::from(DatasetConfig::default().mode))]
    mode: ModeArg,
    #[arg(long, default_value_t = DatasetConfig::default().samples)]
    samples: usize,
    #[arg(long, default_value_t = DatasetConfig::default().seed)]
    seed: u64,
    /// Output CSV.
    #[arg(long, default_value = "out/dataset.csv")]
    out: PathBuf,
}

/// [`SamplingMode`] on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ModeArg {
    Uniform,
    Flights,
}

impl From<ModeArg> for SamplingMode {
    fn from(m: ModeArg) -> Self {
        match m {
            ModeArg::Uniform => SamplingMode::Uniform,
            ModeArg::Flights => SamplingMode::Flights,
        }
    }
}

impl From<SamplingMode> for ModeArg {
    fn from(m: SamplingMode) -> Self {
        match m {
            SamplingMode::Uniform => ModeArg::Uniform,
            SamplingMode::Flights => ModeArg::Flights,
        }
    }
}

pub fn run(args: DatasetArgs) -> Result<()> {
    let DatasetArgs {
        scenario,
        mode,
        samples,
        seed,
        out,
    } = args;
    let world = load_world(scenario.as_deref())?;
    let cfg = DatasetConfig {
        mode: mode.into(),
        samples,
        seed,
        ..Default::default()
    };
    let data = measure(&world, &cfg)?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    models::dataset::write_csv(&out, &world, &data)?;
    let meta = out.with_extension("json");
    let json = serde_json::json!({
        "config": cfg,
        "scenario": world.scenario.to_toml(),
        "scenario_hash": planner::export::summary::scenario_hash(&world.scenario),
        "feature_spec": models::dataset::feature_spec(&world),
        "measurement_noise_db": world.scenario.channel.truth.measurement_noise_db,
    });
    std::fs::write(&meta, serde_json::to_string_pretty(&json)?)
        .with_context(|| format!("writing {}", meta.display()))?;
    let count = |sp| data.iter().filter(|s| s.split == sp).count();
    println!(
        "wrote {} samples to {} (train {}, val {}, test {}); settings in {}",
        data.len(),
        out.display(),
        count(Split::Train),
        count(Split::Val),
        count(Split::Test),
        meta.display()
    );
    Ok(())
}

/// Draws a dataset with a progress bar.
pub fn measure(world: &World, cfg: &DatasetConfig) -> Result<Vec<Sample>> {
    let bar = indicatif::ProgressBar::new(cfg.samples as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} samples ({eta})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_message("measuring");
    let data = models::dataset::generate(world, cfg, |n| bar.set_position(n as u64))?;
    bar.finish_and_clear();
    Ok(data)
}
