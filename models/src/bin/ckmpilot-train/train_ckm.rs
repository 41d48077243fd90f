//! `ckmpilot-train train-ckm`: train CKM networks on a dataset, score and export them, and write
//! the report. The CKM training settings and the train-and-report step are shared with
//! `pretrain`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use models::ckm::{Size, TrainConfig, Variant};
use models::dataset::Sample;
use planner::scenario::World;

use crate::world::load_world;

#[derive(Debug, clap::Args)]
pub struct TrainCkmArgs {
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
    size: SizeArg,
    #[command(flatten)]
    train: TrainArgs,
    #[arg(long, default_value = "out/ckm")]
    out: PathBuf,
}

/// CKM training settings shared by `train-ckm` and `pretrain`.
#[derive(Debug, Clone, Copy, clap::Args)]
pub struct TrainArgs {
    #[arg(long, default_value_t = TrainConfig::default().max_epochs)]
    max_epochs: usize,
    /// Adam learning rate (halved on validation plateaus).
    #[arg(long, default_value_t = TrainConfig::default().lr)]
    lr: f64,
    /// L2 regularisation (Adam weight decay); 1e-4 was chosen over 1e-5 and 1e-3 by
    /// KD-CKM validation MSE on the paper dataset.
    #[arg(long, default_value_t = TrainConfig::default().weight_decay)]
    weight_decay: f32,
    /// Seed of the training (and, for `pretrain`, of the dataset).
    #[arg(long, default_value_t = TrainConfig::default().seed)]
    pub seed: u64,
}

impl TrainArgs {
    pub fn config(&self) -> TrainConfig {
        TrainConfig {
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

/// [`Size`] on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum SizeArg {
    /// The paper's widths, 512/256/128/64.
    Paper,
    /// 128/64/32/16, for onboard inference.
    Compact,
}

impl From<SizeArg> for Size {
    fn from(s: SizeArg) -> Self {
        match s {
            SizeArg::Paper => Size::Paper,
            SizeArg::Compact => Size::Compact,
        }
    }
}

pub fn run(args: TrainCkmArgs) -> Result<()> {
    let TrainCkmArgs {
        data,
        scenario,
        variant,
        size,
        train,
        out,
    } = args;
    let world = load_world(scenario.as_deref())?;
    let samples = models::dataset::read_csv(&data)?;
    let variants: Vec<Variant> = match variant {
        VariantArg::Basic => vec![Variant::Basic],
        VariantArg::Kf => vec![Variant::Kf],
        VariantArg::Kd => vec![Variant::Kd],
        VariantArg::All => Variant::ALL.to_vec(),
    };
    let size = Size::from(size);
    let variants: Vec<_> = variants.into_iter().map(|v| (v, size)).collect();
    train_and_report(&world, &samples, &data, &variants, &train.config(), &out)
}

/// Trains `variants`, writes models, cards, report, plots and the resolved settings into `out`.
pub fn train_and_report(
    world: &World,
    samples: &[Sample],
    data_path: &Path,
    variants: &[(Variant, Size)],
    cfg: &TrainConfig,
    out: &Path,
) -> Result<()> {
    use models::report::KNN_K;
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
        "knn_k": KNN_K,
    });
    let settings_path = out.join("settings.json");
    std::fs::write(&settings_path, serde_json::to_string_pretty(&settings)?)
        .with_context(|| format!("writing {}", settings_path.display()))?;
    let report = models::report::with_ckms(world, samples, KNN_K, variants, cfg, out)?;
    print!("{}", models::report::write(&report, out)?);
    Ok(())
}
