//! `ckmpilot-train augment-study`: real-only vs augmented CKMs over data budgets and seeds.

use std::path::PathBuf;

use anyhow::{Context, Result};

use models::augment_study::{Augmenter, StudyConfig, markdown, run as run_study, summarise};
use models::plots::{Line, lines_svg};
use models::wgan::WganConfig;

use crate::world::load_world;

#[derive(Debug, clap::Args)]
pub struct AugmentStudyArgs {
    /// Output folder: study.json, study.md, mse_vs_budget.svg, settings.json, scenario.toml.
    #[arg(long)]
    out: PathBuf,
    /// Tiny budgets and one seed (a smoke run of a few minutes).
    #[arg(long)]
    quick: bool,
    /// The scenario (the paper scenario if omitted).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Real training links per cell, comma-separated (default: 1000,2000,5000,10000,25000).
    #[arg(long, value_delimiter = ',')]
    budgets: Option<Vec<usize>>,
    /// Added links per real link, comma-separated (default: 1,4).
    #[arg(long, value_delimiter = ',')]
    ratios: Option<Vec<f64>>,
    /// Links of the real dataset the budgets, validation and test links come from (default
    /// 60,000: 35,670 training links; a 50,000-link budget needs about 90,000).
    #[arg(long)]
    samples: Option<usize>,
    /// Seeds per cell (1..=N; default 3, or 1 with --quick).
    #[arg(long)]
    seeds: Option<u64>,
    /// The WGAN's settings as JSON (the `wgan` object of a `ckmpilot-train wgan` run's
    /// settings.json, or a WganConfig); the shipped generator's settings if omitted.
    #[arg(long)]
    wgan_settings: Option<PathBuf>,
    /// A CKM report (report.json of `train-ckm` or `pretrain`) whose "MSE reduction with
    /// augmentation" column to fill from this study; its report.md is rewritten beside it.
    #[arg(long)]
    fill_report: Option<PathBuf>,
    /// Print the summary as JSON instead of words.
    #[arg(long)]
    json: bool,
}

pub fn run(args: AugmentStudyArgs) -> Result<()> {
    let world = load_world(args.scenario.as_deref())?;
    // Read the report to fill before the (long) study, so a bad path fails at once.
    let report = match &args.fill_report {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            let r: models::report::CkmReport = serde_json::from_str(&text)
                .with_context(|| format!("{}: not a CKM report", p.display()))?;
            Some((p.clone(), r))
        }
        None => None,
    };
    let wgan: WganConfig = match &args.wgan_settings {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            let v: serde_json::Value =
                serde_json::from_str(&text).with_context(|| format!("parsing {}", p.display()))?;
            let inner = v.get("wgan").cloned().unwrap_or(v);
            serde_json::from_value(inner)
                .with_context(|| format!("{}: not WGAN settings", p.display()))?
        }
        None => models::wgan::shipped_config(),
    };
    let mut cfg = if args.quick {
        StudyConfig::quick(wgan)
    } else {
        StudyConfig::full(wgan)
    };
    if let Some(b) = args.budgets {
        cfg.budgets = b;
    }
    if let Some(r) = args.ratios {
        cfg.ratios = r;
    }
    if let Some(n) = args.samples {
        cfg.dataset.samples = n;
    }
    if let Some(n) = args.seeds {
        anyhow::ensure!(n >= 1, "--seeds must be at least 1");
        cfg.seeds = (1..=n).collect();
    }
    cfg.validate().context("the study's settings")?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let bar = indicatif::ProgressBar::new(cfg.trainings() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "augmentation study [{bar:30}] {pos}/{len} CKMs ({elapsed} spent, {eta} left) {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let t0 = std::time::Instant::now();
    let rows = run_study(&world, &cfg, |done, _, what| {
        bar.set_position(done as u64);
        bar.set_message(what.to_string());
    })?;
    bar.finish_and_clear();
    let cells = summarise(&rows);
    let md = markdown(&cfg, &cells);
    let put = |name: &str, text: &str| -> Result<()> {
        let p = args.out.join(name);
        std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))
    };
    put(
        "study.json",
        &serde_json::to_string_pretty(&serde_json::json!({
            "producer": format!("ckmpilot-train {}", env!("CARGO_PKG_VERSION")),
            "scenario_hash": planner::export::summary::scenario_hash(&world.scenario),
            "wall_time_s": t0.elapsed().as_secs_f64(),
            "settings": cfg,
            "cells": cells,
            "rows": rows,
        }))?,
    )?;
    put("settings.json", &serde_json::to_string_pretty(&cfg)?)?;
    put("scenario.toml", &world.scenario.to_toml())?;
    put("study.md", &md)?;
    // Test MSE against budget: real only (solid) and the best WGAN ratio (dashed), per variant.
    let mut lines = vec![];
    for (k, v) in cfg.variants.iter().enumerate() {
        for (aug, dashed) in [(Augmenter::None, false), (Augmenter::Wgan, true)] {
            let points: Vec<(f64, f64)> = cfg
                .budgets
                .iter()
                .filter_map(|b| {
                    cells
                        .iter()
                        .filter(|c| c.budget == *b && c.variant == *v && c.augmenter == aug)
                        .map(|c| c.mse_mean_db2)
                        .min_by(f64::total_cmp)
                        .map(|m| (*b as f64, m))
                })
                .collect();
            if !points.is_empty() {
                lines.push(Line {
                    label: format!(
                        "{}-CKM, {}",
                        v.name().to_uppercase(),
                        if aug == Augmenter::None {
                            "real only"
                        } else {
                            "+ WGAN (best ratio)"
                        }
                    ),
                    points,
                    colour: k,
                    dashed,
                });
            }
        }
    }
    put(
        "mse_vs_budget.svg",
        &lines_svg(
            "CKM test MSE against the real data budget",
            "real training links",
            "test MSE (dB²)",
            &lines,
        )?,
    )?;
    if let Some((path, mut r)) = report {
        models::report::fill_augmentation(&mut r, &cells, cfg.size.name());
        let dir = path.parent().unwrap_or(std::path::Path::new("."));
        models::report::write(&r, dir)?;
        tracing::info!("filled the augmentation column of {}", path.display());
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&cells)?);
    } else {
        print!("{md}");
        println!(
            "\n{} CKMs in {:.0} s; results in {}",
            rows.len(),
            t0.elapsed().as_secs_f64(),
            args.out.display()
        );
    }
    Ok(())
}
