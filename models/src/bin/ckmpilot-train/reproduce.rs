//! `ckmpilot-train reproduce`: the paper's Table I, Fig. 6 and CKM comparison in one command,
//! from the shipped models or (`--retrain`) from models rebuilt from scratch with the
//! documented seeds (`pretrain` for the dataset and the CKMs, `train-policy --demos 200 --seed 1`
//! for both policies, exactly as `scripts/pretrain-policy.sh` runs seed 1; one ckm seed, not the
//! shipped ensemble of three).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Parser;

use models::reproduce::{ModelFiles, ReproduceConfig};

use crate::pretrain::PretrainArgs;
use crate::train_policy::TrainPolicyArgs;
use crate::world::load_world;

#[derive(Debug, clap::Args)]
pub struct ReproduceArgs {
    /// Scenario TOML; the built-in paper scenario if omitted.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Output folder: report.md, report.json, fig6_trajectories.svg, radar.svg, scenario.toml
    /// (and models/ with `--retrain`).
    #[arg(long, default_value = "out/reproduce")]
    out: PathBuf,
    /// A check of the pipeline, not the paper's numbers: 2 held-out layouts, and with
    /// `--retrain` tiny training budgets (4,000 links, 3 epochs, 4 demonstration layouts, 4,096
    /// PPO steps).
    #[arg(long)]
    quick: bool,
    /// Rebuild every model first (dataset → CKMs → both policies) with the documented seeds,
    /// into OUT/models, and reproduce with those.
    #[arg(long)]
    retrain: bool,
    /// The models to reproduce with (without `--retrain`).
    #[arg(long, default_value = "models/pretrained")]
    models: PathBuf,
    /// Held-out layouts (default 20; 2 with `--quick`).
    #[arg(long)]
    layouts: Option<usize>,
    /// Seed of the held-out layouts.
    #[arg(long, default_value_t = planner::layouts::EVAL_LAYOUT_SEED)]
    seed: u64,
}

#[derive(Debug, Parser)]
struct PretrainCli {
    #[command(flatten)]
    a: PretrainArgs,
}

#[derive(Debug, Parser)]
struct TrainPolicyCli {
    #[command(flatten)]
    a: TrainPolicyArgs,
}

fn path_str(p: &Path) -> Result<String> {
    p.to_str()
        .map(str::to_owned)
        .with_context(|| format!("{} is not UTF-8", p.display()))
}

/// Dataset → CKMs → policies into `out/models`, as the shipped models were made.
fn retrain(scenario: Option<&Path>, out: &Path, quick: bool) -> Result<PathBuf> {
    let models = out.join("models");
    let work = out.join("work");
    let mut args = vec![
        "pretrain".to_string(),
        "--out".into(),
        path_str(&models)?,
        "--work".into(),
        path_str(&work.join("pretrain"))?,
    ];
    if let Some(s) = scenario {
        args.extend(["--scenario".into(), path_str(s)?]);
    }
    if quick {
        args.extend(["--samples", "4000", "--max-epochs", "3"].map(String::from));
    }
    tracing::info!("retraining: dataset and CKMs into {}", models.display());
    crate::pretrain::run(PretrainCli::try_parse_from(&args)?.a)?;
    let ckm = models.join("ckm_kd_compact.onnx");
    for (name, channel) in [
        ("ckm", format!("ckm:{}", path_str(&ckm)?)),
        ("a2g", "a2g".into()),
    ] {
        let dir = work.join(format!("policy-{name}"));
        let mut args = vec![
            "train-policy".to_string(),
            "--channel".into(),
            channel,
            "--seed".into(),
            "1".into(),
            "--demos".into(),
            if quick { "4" } else { "200" }.into(),
            "--out".into(),
            path_str(&dir)?,
        ];
        if let Some(s) = scenario {
            args.extend(["--scenario".into(), path_str(s)?]);
        }
        if quick {
            args.extend(["--total-steps", "4096", "--bc-epochs", "2"].map(String::from));
        }
        tracing::info!("retraining: the {name} policy into {}", dir.display());
        crate::train_policy::run(TrainPolicyCli::try_parse_from(&args)?.a)?;
        if name == "ckm" {
            // Flown as the shipped ckm-PPO is: with the early return set on its card.
            let to = models.join("policy_ckm.onnx");
            models::ppo::export::set_early_return(
                &dir.join("policy.onnx"),
                Some(models::ppo::export::SHIPPED_CKM_EARLY_RETURN_MARGIN_DB),
                &to,
            )
            .with_context(|| format!("setting the early return on {}", to.display()))?;
            continue;
        }
        for ext in ["onnx", "json"] {
            let (from, to) = (
                dir.join(format!("policy.{ext}")),
                models.join(format!("policy_{name}.{ext}")),
            );
            std::fs::copy(&from, &to)
                .with_context(|| format!("copying {} to {}", from.display(), to.display()))?;
        }
    }
    Ok(models)
}

pub fn run(args: ReproduceArgs) -> Result<()> {
    let ReproduceArgs {
        scenario,
        out,
        quick,
        retrain: rebuild,
        models,
        layouts,
        seed,
    } = args;
    let world = load_world(scenario.as_deref())?;
    let dir = if rebuild {
        retrain(scenario.as_deref(), &out, quick)?
    } else {
        models
    };
    let files = ModelFiles::in_dir(&dir);
    let cfg = ReproduceConfig {
        layouts: layouts.unwrap_or(if quick { 2 } else { 20 }),
        seed,
    };
    tracing::info!(
        "reproducing Table I on the paper layout and {} held-out layouts with the models in {}",
        cfg.layouts,
        dir.display()
    );
    let r = models::reproduce::run(&world, &files, cfg, &out)?;
    println!(
        "Table I over {} held-out layouts (ground truth):",
        cfg.layouts
    );
    for m in &r.held_out.methods {
        println!(
            "  {:<30} {:>6} s mean mission time, {:>3.0} % success",
            m.method,
            m.mean_mission_time_s
                .map_or("–".into(), |t| format!("{t:.1}")),
            100.0 * m.success_rate
        );
    }
    for o in &r.ordering {
        println!(
            "  {} faster than {}: {}",
            o.faster,
            o.slower,
            if o.holds { "holds" } else { "does not hold" }
        );
    }
    println!("wrote {} files into {}", r.files.len(), out.display());
    Ok(())
}
