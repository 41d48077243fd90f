//! `ckmpilot-train`: offline work — datasets, baselines, CKM training and ONNX export, the
//! shipped default models, benchmarks. WGAN and PPO training follow.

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
    /// baselines on the test split, export each as ONNX with its model card, and write
    /// report.json, report.md, radar.svg, learning curves (curves_<variant>.csv, curves.svg)
    /// and the resolved settings (settings.json, scenario.toml) into `--out`.
    TrainCkm {
        /// Dataset CSV from `ckmpilot-train dataset`.
        #[arg(long)]
        data: PathBuf,
        /// The scenario the dataset was drawn on; the built-in paper scenario if omitted.
        #[arg(long)]
        scenario: Option<PathBuf>,
        #[arg(long, value_enum, default_value = "all")]
        variant: VariantArg,
        /// Main-network widths: `paper` (512/256/128/64) or `compact` (128/64/32/16, the
        /// onboard model: about 1/4 of the multiply-adds).
        #[arg(long, value_enum, default_value = "paper")]
        size: models::ckm::Size,
        #[command(flatten)]
        train: TrainArgs,
        #[arg(long, default_value = "out/ckm")]
        out: PathBuf,
    },
    /// Produce the shipped default CKMs: draw the paper dataset (measurement flights), train the
    /// basic, KF and KD networks at the paper's widths and the compact KD network flown onboard,
    /// score them with the baselines, and write `ckm_<variant>[_compact].onnx` + model cards, report.{json,md}, radar.svg, curves.svg and the
    /// resolved settings into `--out`. The dataset CSV goes to `--work`.
    Pretrain {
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
    },
    /// Fit and score the CKM baselines (A2G preset, A2G least-squares fit, kNN, ordinary Kriging) on a dataset's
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

/// CKM training settings shared by `train-ckm` and `pretrain`.
#[derive(Debug, Clone, Copy, clap::Args)]
struct TrainArgs {
    #[arg(long, default_value_t = 500)]
    max_epochs: usize,
    /// Adam learning rate (halved on validation plateaus).
    #[arg(long, default_value_t = 1e-3)]
    lr: f64,
    /// L2 regularisation (Adam weight decay); 1e-4 was chosen over 1e-5 and 1e-3 by
    /// KD-CKM validation MSE on the paper dataset.
    #[arg(long, default_value_t = 1e-4)]
    weight_decay: f32,
    /// Seed of the training (and, for `pretrain`, of the dataset).
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

impl TrainArgs {
    fn config(&self) -> models::ckm::TrainConfig {
        models::ckm::TrainConfig {
            max_epochs: self.max_epochs,
            lr: self.lr,
            weight_decay: self.weight_decay,
            seed: self.seed,
            ..Default::default()
        }
    }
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
            let data = measure(&world, &cfg)?;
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
            size,
            train,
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
            let variants: Vec<_> = variants.into_iter().map(|v| (v, size)).collect();
            train_and_report(&world, &samples, &data, &variants, &train.config(), &out)
        }
        Command::Pretrain {
            scenario,
            samples,
            train,
            out,
            work,
        } => {
            let world = load(scenario)?
                .build()
                .context("building the scenario's world")?;
            let cfg = models::dataset::DatasetConfig {
                samples,
                seed: train.seed,
                ..Default::default()
            };
            let data = measure(&world, &cfg)?;
            std::fs::create_dir_all(&work)
                .with_context(|| format!("creating {}", work.display()))?;
            let csv = work.join("dataset.csv");
            models::dataset::write_csv(&csv, &world, &data)?;
            let cfg = train.config();
            use models::ckm::{Size, Variant};
            let models: Vec<_> = Variant::ALL
                .map(|v| (v, Size::Paper))
                .into_iter()
                .chain([(Variant::Kd, Size::Compact)])
                .collect();
            train_and_report(&world, &data, &csv, &models, &cfg, &out)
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

/// Draws a dataset with a progress bar.
fn measure(
    world: &planner::scenario::World,
    cfg: &models::dataset::DatasetConfig,
) -> Result<Vec<models::dataset::Sample>> {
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

/// Trains `variants`, writes models, cards, report, plots and the resolved settings into `out`.
fn train_and_report(
    world: &planner::scenario::World,
    samples: &[models::dataset::Sample],
    data_path: &std::path::Path,
    variants: &[(models::ckm::Variant, models::ckm::Size)],
    cfg: &models::ckm::TrainConfig,
    out: &std::path::Path,
) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let toml_path = out.join("scenario.toml");
    std::fs::write(&toml_path, world.scenario.to_toml())
        .with_context(|| format!("writing {}", toml_path.display()))?;
    let settings = serde_json::json!({
        "producer": format!("ckmpilot-train {}", env!("CARGO_PKG_VERSION")),
        "data": data_path.display().to_string(),
        "data_sha256": models::dataset::samples_hash(samples),
        "scenario_hash": planner::export::summary::scenario_hash(&world.scenario),
        "models": variants.iter().map(|(v, s)| s.stem(*v)).collect::<Vec<_>>(),
        "train_config": cfg,
        "kriging_support": models::report::KRIGING_SUPPORT,
        "knn_k": 8,
    });
    let settings_path = out.join("settings.json");
    std::fs::write(&settings_path, serde_json::to_string_pretty(&settings)?)
        .with_context(|| format!("writing {}", settings_path.display()))?;
    let report = models::report::with_ckms(world, samples, 8, variants, cfg, out)?;
    print!("{}", models::report::write(&report, out)?);
    Ok(())
}
