//! `ckmpilot-train wgan` (train a generator, export it, write its quality report) and
//! `ckmpilot-train generate` (samples from an exported generator, through tract).

use std::path::PathBuf;

use anyhow::{Context, Result, ensure};

use models::dataset::{Split, budget, read_csv, write_csv};
use models::wgan::export::{OnnxGenerator, card, generate, write};
use models::wgan::{Lipschitz, Mode, Transform, WganConfig};

use crate::world::load_world;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum LipschitzArg {
    Clip,
    Spectral,
    Gp,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ModeArg {
    Joint,
    Conditional,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum TransformArg {
    Minmax,
    Physical,
}

/// Defaults are the paper's Algorithm 1 (weight clipping 0.01, Adam 1e-4, batch 256, n_critic 3,
/// the whole tuple min–max scaled).
#[derive(Debug, clap::Args)]
pub struct WganArgs {
    /// Real samples (a dataset CSV). Only its `train` split is learned from; its `val` and
    /// `test` splits are kept for the train-on-synthetic check.
    #[arg(long)]
    data: PathBuf,
    /// Output folder: generator.onnx/.json, synthetic.csv, quality.json/.md, pictures.
    #[arg(long)]
    out: PathBuf,
    /// The scenario the data was drawn on (the paper scenario if omitted).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Real training links to learn from (whole flights, seeded); all of the train split if
    /// omitted.
    #[arg(long)]
    budget: Option<usize>,
    /// What is generated: the whole tuple (`joint`, the paper) or the gain for given positions
    /// (`conditional`, from their CKM features).
    #[arg(long, value_enum, default_value = "joint")]
    mode: ModeArg,
    /// Column transform: `minmax` (the paper) or `physical` (positions bounded to their box,
    /// the excess loss over free space).
    #[arg(long, value_enum, default_value = "minmax")]
    transform: TransformArg,
    /// How the critic is kept 1-Lipschitz.
    #[arg(long, value_enum, default_value = "clip")]
    lipschitz: LipschitzArg,
    /// Weight clipping bound (clip).
    #[arg(long, default_value_t = 0.01)]
    clip: f32,
    /// Gradient-penalty weight λ (gp).
    #[arg(long, default_value_t = 10.0)]
    gp_lambda: f32,
    /// Passes of the critic over the real links.
    #[arg(long, default_value_t = WganConfig::default().epochs)]
    epochs: usize,
    #[arg(long, default_value_t = WganConfig::default().noise_dim)]
    noise_dim: usize,
    /// Hidden widths of the generator, comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = WganConfig::default().generator_widths)]
    generator_widths: Vec<usize>,
    /// Hidden widths of the critic, comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = WganConfig::default().critic_widths)]
    critic_widths: Vec<usize>,
    /// Adam learning rate (both networks).
    #[arg(long, default_value_t = WganConfig::default().lr)]
    lr: f64,
    #[arg(long, default_value_t = WganConfig::default().beta1)]
    beta1: f32,
    #[arg(long, default_value_t = WganConfig::default().beta2)]
    beta2: f32,
    #[arg(long, default_value_t = WganConfig::default().batch)]
    batch: usize,
    /// Critic steps per generator step.
    #[arg(long, default_value_t = WganConfig::default().n_critic)]
    n_critic: usize,
    /// Synthetic links written to synthetic.csv and judged (default: as many as the real ones).
    #[arg(long)]
    synthetic: Option<usize>,
    /// Epochs of the CKM trained for the train-on-synthetic check (0 skips it).
    #[arg(long, default_value_t = 40)]
    tstr_epochs: usize,
    /// Seed of everything random (budget, networks, batches, noise, folds).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Print the quality report as JSON instead of words.
    #[arg(long)]
    json: bool,
}

pub fn run(args: WganArgs) -> Result<()> {
    let world = load_world(args.scenario.as_deref())?;
    let cfg = WganConfig {
        mode: match args.mode {
            ModeArg::Joint => Mode::Joint,
            ModeArg::Conditional => Mode::Conditional,
        },
        transform: match args.transform {
            TransformArg::Minmax => Transform::MinMax,
            TransformArg::Physical => Transform::Physical,
        },
        lipschitz: match args.lipschitz {
            LipschitzArg::Clip => Lipschitz::Clip { c: args.clip },
            LipschitzArg::Spectral => Lipschitz::Spectral,
            LipschitzArg::Gp => Lipschitz::Gp {
                lambda: args.gp_lambda,
            },
        },
        noise_dim: args.noise_dim,
        generator_widths: args.generator_widths.clone(),
        critic_widths: args.critic_widths.clone(),
        lr: args.lr,
        beta1: args.beta1,
        beta2: args.beta2,
        batch: args.batch,
        n_critic: args.n_critic,
        epochs: args.epochs,
        seed: args.seed,
    };
    cfg.validate().context("the WGAN settings")?;
    let all = read_csv(&args.data)?;
    let train = match args.budget {
        Some(n) => budget(&all, Split::Train, n, args.seed)
            .with_context(|| format!("--budget for {}", args.data.display()))?,
        None => all
            .iter()
            .filter(|s| s.split == Split::Train)
            .cloned()
            .collect(),
    };
    ensure!(
        !train.is_empty(),
        "{}: no `train` links to learn from",
        args.data.display()
    );
    let of = |s: Split| -> Vec<_> { all.iter().filter(|x| x.split == s).cloned().collect() };
    let (val, test) = (of(Split::Val), of(Split::Test));
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let bar = indicatif::ProgressBar::new(cfg.epochs as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "training the WGAN [{bar:30}] epoch {pos}/{len} ({eta} left) {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let model = models::wgan::train::train(&world, &train, &cfg, |log| {
        bar.set_position(log.epoch as u64);
        bar.set_message(format!("W estimate {:.4}", log.wasserstein));
    })?;
    bar.finish_and_clear();
    tracing::info!(
        "trained on {} real links in {:.1} s ({} epochs)",
        train.len(),
        model.train_time_s,
        model.curve.len()
    );
    // Generate through the exported graph: what a user of the file gets.
    let mut c = card(&model, &world, &train);
    let (onnx, _) = write(&args.out, &model, &c)?;
    let generator = OnnxGenerator::load(&onnx)?;
    let n = args.synthetic.unwrap_or(train.len());
    let synthetic = generate(&generator, &world, n, args.seed)?;
    let q = models::wgan::report::assess(
        &world,
        &model.codec,
        &train,
        &synthetic,
        Some((&val, &test)),
        args.tstr_epochs,
        args.seed,
    );
    c.quality = Some(serde_json::to_value(&q)?);
    write(&args.out, &model, &c)?;
    write_csv(&args.out.join("synthetic.csv"), &world, &synthetic)?;
    let mut curve = String::from("epoch,critic_loss,wasserstein,generator_loss,penalty\n");
    for e in &model.curve {
        curve.push_str(&format!(
            "{},{},{},{},{}\n",
            e.epoch, e.critic_loss, e.wasserstein, e.generator_loss, e.penalty
        ));
    }
    std::fs::write(args.out.join("curves.csv"), curve)?;
    std::fs::write(
        args.out.join("settings.json"),
        serde_json::to_string_pretty(&serde_json::json!({
            "producer": format!("ckmpilot-train {}", env!("CARGO_PKG_VERSION")),
            "data": args.data.display().to_string(),
            "data_sha256": models::dataset::samples_hash(&train),
            "scenario_hash": planner::export::summary::scenario_hash(&world.scenario),
            "budget": args.budget,
            "n_real": train.len(),
            "n_synthetic": n,
            "tstr_epochs": args.tstr_epochs,
            "wgan": cfg,
        }))?,
    )?;
    std::fs::write(args.out.join("scenario.toml"), world.scenario.to_toml())?;
    let title = format!(
        "WGAN ({}, {}, {}) quality",
        cfg.mode.name(),
        cfg.transform.name(),
        cfg.lipschitz.name()
    );
    let md = models::wgan::report::write(&args.out, &q, &title, &train, &synthetic, &model.curve)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&q)?);
    } else {
        print!("{md}");
        println!(
            "\nwrote {} and its report to {}",
            onnx.display(),
            args.out.display()
        );
    }
    Ok(())
}

#[derive(Debug, clap::Args)]
pub struct GenerateArgs {
    /// An exported generator (generator.onnx from `ckmpilot-train wgan`).
    #[arg(long)]
    generator: PathBuf,
    /// Samples to write.
    #[arg(long)]
    n: usize,
    /// Output dataset CSV (the columns of `ckmpilot-train dataset`).
    #[arg(long)]
    out: PathBuf,
    /// The scenario the generator was trained on (the paper scenario if omitted): the features
    /// of the written samples, and the new flights a conditional generator fills in.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Seed of the noise (and of a conditional generator's flights).
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

pub fn run_generate(args: GenerateArgs) -> Result<()> {
    ensure!(args.n > 0, "--n must be at least 1");
    let world = load_world(args.scenario.as_deref())?;
    let generator = OnnxGenerator::load(&args.generator)?;
    let samples = generate(&generator, &world, args.n, args.seed)?;
    write_csv(&args.out, &world, &samples)?;
    println!(
        "wrote {} {} samples of {} to {}",
        samples.len(),
        generator.card.mode.name(),
        args.generator.display(),
        args.out.display()
    );
    Ok(())
}
