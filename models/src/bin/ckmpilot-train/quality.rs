//! `ckmpilot-train quality`: how close one channel dataset is to another (synthetic vs real).

use std::path::PathBuf;

use anyhow::{Context, Result};

use models::quality::{COLUMNS, QualityReport};

use crate::world::load_world;

#[derive(Debug, clap::Args)]
pub struct QualityArgs {
    /// The real samples (a dataset CSV from `ckmpilot-train dataset`).
    #[arg(long)]
    real: PathBuf,
    /// The samples to judge (same columns).
    #[arg(long)]
    synthetic: PathBuf,
    /// The scenario both were drawn on (its ground truth checks the synthetic gains); the
    /// built-in paper scenario if omitted.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Seed of the detection's folds.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Print the report as JSON instead of words.
    #[arg(long)]
    json: bool,
}

pub fn run(args: QualityArgs) -> Result<()> {
    let world = load_world(args.scenario.as_deref())?;
    let real = models::dataset::read_csv(&args.real)?;
    let synthetic = models::dataset::read_csv(&args.synthetic)?;
    anyhow::ensure!(!real.is_empty(), "{} has no samples", args.real.display());
    anyhow::ensure!(
        !synthetic.is_empty(),
        "{} has no samples",
        args.synthetic.display()
    );
    let r = models::quality::report(&real, &synthetic, Some(&world.truth), args.seed);
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&r).context("serialising the report")?
        );
    } else {
        print!("{}", words(&r, real.len(), synthetic.len()));
    }
    Ok(())
}

fn words(r: &QualityReport, n_real: usize, n_synth: usize) -> String {
    let mut s = format!("{n_synth} synthetic samples against {n_real} real ones\n");
    s.push_str(&format!(
        "KSComplement (1 = same marginal): mean {:.3}\n",
        r.ks_complement_mean
    ));
    for (name, ks) in COLUMNS.iter().zip(&r.ks_complement) {
        s.push_str(&format!("  {name:<8} {ks:.3}\n"));
    }
    s.push_str(&format!(
        "CorrelationSimilarity (1 = same pairwise correlations): mean {:.3}\n",
        r.correlation_similarity_mean
    ));
    match r.detection {
        Some(d) => s.push_str(&format!(
            "detection (a logistic classifier on held-out rows): AUC {:.3}, score {:.3} (1 = indistinguishable)\n",
            d.auc, d.score
        )),
        None => s.push_str("detection: too few samples (at least 3 of each)\n"),
    }
    if let Some(e) = r.truth_rmse_db {
        s.push_str(&format!(
            "synthetic gain against the ground truth at the synthetic positions: RMSE {e:.2} dB\n"
        ));
    }
    s
}
