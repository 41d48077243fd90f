//! `ckmpilot-train`: offline work — datasets, baselines and benchmarks now; CKM, WGAN and PPO
//! training follow.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

use planner::scenario::Scenario;

#[derive(Debug, Parser)]
#[command(
    name = "ckmpilot-train",
    version,
    about = "Offline training and benchmarks for ckmpilot"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Draw a site-specific channel dataset (ENU m; gains g = −loss in dB, noise included) and
    /// write it as CSV, with the resolved settings beside it as `<out>.json`.
    Dataset {
        /// Scenario TOML; the built-in paper scenario if omitted.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// `flights`: measurement flights, split by flight; `uniform`: UAV uniform in the box,
        /// split by GU region.
        #[arg(long, value_enum, default_value = "flights")]
        mode: models::dataset::SamplingMode,
        #[arg(long, default_value_t = 60_000)]
        samples: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output CSV.
        #[arg(long, default_value = "out/dataset.csv")]
        out: PathBuf,
    },
    /// Train CKM networks on a dataset's train split (early stopping on val), score them with the
    /// baselines on the test split, and write report.json, report.md and learning curves
    /// (curves_<variant>.csv) into `--out`.
    TrainCkm {
        /// Dataset CSV from `ckmpilot-train dataset`.
        #[arg(long)]
        data: PathBuf,
        /// The scenario the dataset was drawn on; the built-in paper scenario if omitted.
        #[arg(long)]
        scenario: Option<PathBuf>,
        #[arg(long, value_enum, default_value = "all")]
        variant: VariantArg,
        #[arg(long, default_value_t = 500)]
        max_epochs: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long, default_value = "out/ckm")]
        out: PathBuf,
    },
    /// Fit and score the CKM baselines (A2G preset, A2G least-squares fit, kNN) on a dataset's
    /// train/test split; writes report.json and report.md into `--out`.
    Baselines {
        /// Dataset CSV from `ckmpilot-train dataset`.
        #[arg(long)]
        data: PathBuf,
        /// The scenario the dataset was drawn on; the built-in paper scenario if omitted.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Neighbours of the kNN baseline.
        #[arg(long, default_value_t = 8)]
        k: usize,
        #[arg(long, default_value = "out/baselines")]
        out: PathBuf,
    },
    /// Print throughput figures: ground-truth link evaluations per second on a scenario's site,
    /// and environment steps per second (one and many environments, A2G channel).
    Bench {
        /// Scenario TOML (ENU metres); the built-in paper scenario if omitted.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Links evaluated per measurement.
        #[arg(long, default_value_t = 2_000_000)]
        links: usize,
        /// Environment steps per measurement.
        #[arg(long, default_value_t = 200_000)]
        steps: usize,
        /// Environments stepped together in the vectorised measurement.
        #[arg(long, default_value_t = 64)]
        envs: usize,
        /// Seed of the random UAV positions and actions.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum VariantArg {
    Basic,
    Kf,
    Kd,
    All,
}

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let load = |p: Option<PathBuf>| -> Result<Scenario> {
        Ok(match p {
            Some(p) => Scenario::load(&p)?,
            None => Scenario::paper(),
        })
    };
    match cli.command {
        Command::Dataset {
            scenario,
            mode,
            samples,
            seed,
            out,
        } => {
            let world = load(scenario)?
                .build()
                .context("building the scenario's world")?;
            let cfg = models::dataset::DatasetConfig {
                mode,
                samples,
                seed,
                ..Default::default()
            };
            let bar = indicatif::ProgressBar::new(samples as u64);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{msg} [{bar:40}] {pos}/{len} samples ({eta})",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            bar.set_message("measuring");
            let data = models::dataset::generate(&world, &cfg, |n| bar.set_position(n as u64))?;
            bar.finish_and_clear();
            if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("creating {}", dir.display()))?;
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
            use models::dataset::Split;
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
        Command::TrainCkm {
            data,
            scenario,
            variant,
            max_epochs,
            seed,
            out,
        } => {
            use models::ckm::Variant;
            let world = load(scenario)?
                .build()
                .context("building the scenario's world")?;
            let samples = models::dataset::read_csv(&data)?;
            let variants: Vec<Variant> = match variant {
                VariantArg::Basic => vec![Variant::Basic],
                VariantArg::Kf => vec![Variant::Kf],
                VariantArg::Kd => vec![Variant::Kd],
                VariantArg::All => Variant::ALL.to_vec(),
            };
            let cfg = models::ckm::TrainConfig {
                max_epochs,
                seed,
                ..Default::default()
            };
            std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
            let report = models::report::with_ckms(&world, &samples, 8, &variants, &cfg, &out)?;
            print!("{}", models::report::write(&report, &out)?);
            Ok(())
        }
        Command::Baselines {
            data,
            scenario,
            k,
            out,
        } => {
            let world = load(scenario)?
                .build()
                .context("building the scenario's world")?;
            let samples = models::dataset::read_csv(&data)?;
            let report = models::report::baselines(&world, &samples, k);
            std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
            print!("{}", models::report::write(&report, &out)?);
            Ok(())
        }
        Command::Bench {
            scenario,
            links,
            steps,
            envs,
            seed,
        } => {
            let world = load(scenario)?
                .build()
                .context("building the scenario's world")?;
            models::bench::ground_truth(&world, links, seed);
            models::bench::environment(&world, envs, steps, seed)
        }
    }
}
