//! The augmentation study (issue 15): does adding generated links to a small real training set
//! make the CKMs more accurate, and more so than the free baselines?
//!
//! For each data budget and seed, the real links are whole flights of the training split
//! ([`crate::dataset::budget`]); the WGAN learns from those links only; each augmenter adds
//! `ratio × budget` links; each CKM variant is trained on real only and on real + added, with
//! early stopping on the fixed real validation split, and scored on the fixed real test split.
//! Neither split is ever seen by a generator or an augmenter.

use std::fmt::Write as _;

use anyhow::{Result, ensure};
use serde::{Deserialize, Serialize};

use planner::scenario::World;
use planner::seed::derive_seed;

use crate::baselines::metrics;
use crate::ckm::{CkmData, Size, TrainConfig, Variant, predict_db, train};
use crate::dataset::{DatasetConfig, Sample, Split, budget, feature_spec, flight_links};
use crate::wgan::{Mode, WganConfig};

/// Where added links come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Augmenter {
    /// Real links only (the reference).
    None,
    /// The WGAN trained on the budget.
    Wgan,
    /// Real links again with Gaussian gain noise of the shadowing's spread.
    Jitter,
    /// The A2G model fitted on the budget, sampled at real positions.
    A2g,
}

impl Augmenter {
    pub fn name(self) -> &'static str {
        match self {
            Augmenter::None => "none",
            Augmenter::Wgan => "wgan",
            Augmenter::Jitter => "jitter",
            Augmenter::A2g => "a2g",
        }
    }
}

/// The study's settings (saved with its results).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyConfig {
    /// Real training links per cell.
    pub budgets: Vec<usize>,
    /// Added links per real link.
    pub ratios: Vec<f64>,
    pub variants: Vec<Variant>,
    pub augmenters: Vec<Augmenter>,
    pub seeds: Vec<u64>,
    pub size: Size,
    pub wgan: WganConfig,
    pub ckm: TrainConfig,
    /// Optimiser steps every CKM gets at least (its epochs and patience are scaled up on small
    /// sets), so that a bigger augmented set does not win merely by taking more steps.
    pub min_ckm_steps: usize,
    /// The real data the budgets, validation and test links are drawn from.
    pub dataset: DatasetConfig,
}

impl StudyConfig {
    /// The full study.
    pub fn full(wgan: WganConfig) -> Self {
        StudyConfig {
            budgets: vec![1000, 2000, 5000, 10_000, 25_000],
            ratios: vec![1.0, 4.0],
            variants: Variant::ALL.to_vec(),
            augmenters: vec![Augmenter::Wgan, Augmenter::Jitter, Augmenter::A2g],
            seeds: vec![1, 2, 3],
            size: Size::Compact,
            wgan,
            ckm: TrainConfig {
                max_epochs: 60,
                patience: 6,
                ..TrainConfig::default()
            },
            min_ckm_steps: 3000,
            dataset: DatasetConfig {
                samples: 60_000,
                ..DatasetConfig::default()
            },
        }
    }

    /// Tiny budgets, one seed: a smoke run for the test suite.
    pub fn quick(wgan: WganConfig) -> Self {
        StudyConfig {
            budgets: vec![600],
            ratios: vec![1.0],
            variants: vec![Variant::Basic, Variant::Kd],
            seeds: vec![1],
            wgan: WganConfig { epochs: 10, ..wgan },
            ckm: TrainConfig {
                max_epochs: 8,
                patience: 3,
                ..TrainConfig::default()
            },
            min_ckm_steps: 60,
            dataset: DatasetConfig {
                samples: 6000,
                ..DatasetConfig::default()
            },
            ..StudyConfig::full(WganConfig::default())
        }
    }

    /// Refuses settings that cannot run.
    pub fn validate(&self) -> Result<()> {
        ensure!(
            !self.budgets.is_empty(),
            "the study needs at least one budget"
        );
        ensure!(!self.seeds.is_empty(), "the study needs at least one seed");
        ensure!(
            !self.variants.is_empty(),
            "the study needs at least one CKM variant"
        );
        for r in &self.ratios {
            ensure!(
                r.is_finite() && *r >= 0.0,
                "ratio {r}: the added links per real link must be a number ≥ 0"
            );
        }
        for b in &self.budgets {
            ensure!(*b >= 10, "budget {b}: at least 10 real links");
        }
        self.wgan.validate()?;
        Ok(())
    }

    /// CKM trainings in the study (for the progress bar).
    pub fn trainings(&self) -> usize {
        let augmented = self
            .augmenters
            .iter()
            .filter(|a| **a != Augmenter::None)
            .count()
            * self.ratios.len();
        self.budgets.len() * self.seeds.len() * self.variants.len() * (1 + augmented)
    }
}

/// `cfg` for a training set of `n` links: at least `min_steps` optimiser steps, with the
/// patience scaled alike (a sixth of the epochs, the learning-rate plateau half of that).
pub fn scaled_training(cfg: &TrainConfig, n: usize, min_steps: usize) -> TrainConfig {
    let steps_per_epoch = n.div_ceil(cfg.batch.max(1)).max(1);
    let max_epochs = cfg.max_epochs.max(min_steps.div_ceil(steps_per_epoch));
    let patience = cfg.patience.max(max_epochs / 6);
    TrainConfig {
        max_epochs,
        patience,
        plateau_patience: cfg.plateau_patience.max(patience / 2),
        ..*cfg
    }
}

/// One trained CKM.
#[derive(Debug, Clone, Serialize)]
pub struct StudyRow {
    pub budget: usize,
    pub seed: u64,
    pub variant: Variant,
    pub augmenter: Augmenter,
    pub ratio: f64,
    pub n_train: usize,
    pub test_mse_db2: f64,
    pub test_rmse_db: f64,
}

/// Links added by `augmenter` to `real`.
fn added(
    world: &World,
    cfg: &StudyConfig,
    augmenter: Augmenter,
    real: &[Sample],
    wgan: Option<&crate::wgan::TrainedWgan>,
    n: usize,
    seed: u64,
) -> Result<Vec<Sample>> {
    let fc = world.scenario.radio.carrier_hz;
    Ok(match augmenter {
        Augmenter::None => vec![],
        Augmenter::Jitter => {
            let p = crate::baselines::fit_a2g(real, fc);
            let sigma = crate::augment::shadow_sigma_db(real, &p, fc);
            crate::augment::jitter(real, n, sigma, seed)?
        }
        Augmenter::A2g => crate::augment::a2g_samples(real, fc, n, seed)?.0,
        Augmenter::Wgan => {
            let model = wgan.ok_or_else(|| anyhow::anyhow!("no WGAN trained"))?;
            match model.cfg.mode {
                Mode::Joint => crate::wgan::train::sample_joint(model, n, seed),
                Mode::Conditional => {
                    let links = flight_links(world, &cfg.dataset, n, seed)?;
                    crate::wgan::train::sample_conditional(model, world, &links, seed)
                }
            }
        }
    })
}

/// What every cell of the study reads.
struct Shared<'a> {
    world: &'a World,
    cfg: &'a StudyConfig,
    data: &'a [Sample],
    val: &'a CkmData,
    test: &'a CkmData,
}

/// The rows of one (budget, seed) cell.
fn cell(
    sh: &Shared<'_>,
    b: usize,
    seed: u64,
    tick: &(dyn Fn(&str) + Sync),
) -> Result<Vec<StudyRow>> {
    let Shared {
        world,
        cfg,
        data,
        val,
        test,
    } = *sh;
    let spec = feature_spec(world);
    let fc = world.scenario.radio.carrier_hz;
    let build = |s: &[Sample]| CkmData::build(&world.site, &spec, &world.a2g, fc, s);
    let real = budget(data, Split::Train, b, seed)?;
    let wgan = if cfg.augmenters.contains(&Augmenter::Wgan) {
        let wcfg = WganConfig {
            seed: derive_seed(seed, "study-wgan"),
            ..cfg.wgan.clone()
        };
        Some(crate::wgan::train::train(world, &real, &wcfg, |_| {})?)
    } else {
        None
    };
    let mut sets = vec![(Augmenter::None, 0.0, real.clone())];
    for &a in cfg.augmenters.iter().filter(|a| **a != Augmenter::None) {
        for &r in &cfg.ratios {
            let n = (r * b as f64).round() as usize;
            let extra = added(world, cfg, a, &real, wgan.as_ref(), n, seed)?;
            sets.push((a, r, real.iter().chain(&extra).cloned().collect()));
        }
    }
    let mut rows = vec![];
    for (augmenter, ratio, set) in &sets {
        let tr = build(set);
        for &variant in &cfg.variants {
            let tcfg = TrainConfig {
                seed: derive_seed(seed, "study-ckm"),
                ..scaled_training(&cfg.ckm, tr.n, cfg.min_ckm_steps)
            };
            let model = train(variant, cfg.size, &tr, val, &tcfg, |_| {});
            let m = metrics(&predict_db(&model, test), &test.gain_db);
            rows.push(StudyRow {
                budget: b,
                seed,
                variant,
                augmenter: *augmenter,
                ratio: *ratio,
                n_train: tr.n,
                test_mse_db2: m.mse_db2,
                test_rmse_db: m.rmse_db,
            });
            tick(&format!(
                "budget {b}, seed {seed}, {} + {}",
                variant.name(),
                augmenter.name()
            ));
        }
    }
    Ok(rows)
}

/// Runs the study, its (budget, seed) cells in parallel on rayon's threads (each cell is
/// seeded on its own, so the rows do not depend on the thread count); `tick(done, total,
/// what)` after each CKM training.
pub fn run(
    world: &World,
    cfg: &StudyConfig,
    tick: impl FnMut(usize, usize, &str) + Send,
) -> Result<Vec<StudyRow>> {
    use rayon::prelude::*;
    cfg.validate()?;
    let data = crate::dataset::generate(world, &cfg.dataset, |_| {})?;
    let spec = feature_spec(world);
    let fc = world.scenario.radio.carrier_hz;
    let build = |s: &[Sample]| CkmData::build(&world.site, &spec, &world.a2g, fc, s);
    let of = |s: Split| -> Vec<Sample> { data.iter().filter(|x| x.split == s).cloned().collect() };
    let (val, test) = (build(&of(Split::Val)), build(&of(Split::Test)));
    let total = cfg.trainings();
    let progress = std::sync::Mutex::new((0usize, tick));
    let on_tick = |what: &str| {
        let mut g = progress.lock().unwrap_or_else(|e| e.into_inner());
        g.0 += 1;
        let done = g.0;
        (g.1)(done, total, what);
    };
    let cells: Vec<(usize, u64)> = cfg
        .budgets
        .iter()
        .flat_map(|&b| cfg.seeds.iter().map(move |&s| (b, s)))
        .collect();
    let parts: Vec<Result<Vec<StudyRow>>> = cells
        .par_iter()
        .map(|&(b, seed)| {
            let sh = Shared {
                world,
                cfg,
                data: &data,
                val: &val,
                test: &test,
            };
            cell(&sh, b, seed, &on_tick)
        })
        .collect();
    let mut rows = vec![];
    for p in parts {
        rows.extend(p?);
    }
    Ok(rows)
}

/// Mean and (sample) standard deviation.
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len().max(1) as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (m, var.sqrt())
}

/// One cell of the summary: test MSE over seeds, and its relative reduction from real only.
#[derive(Debug, Clone, Serialize)]
pub struct Cell {
    pub budget: usize,
    pub variant: Variant,
    pub augmenter: Augmenter,
    pub ratio: f64,
    pub seeds: usize,
    pub mse_mean_db2: f64,
    pub mse_std_db2: f64,
    /// `1 − MSE / MSE(real only)`, mean over seeds (paired by seed), %.
    pub reduction_percent: f64,
    pub reduction_std_percent: f64,
}

/// The summary cells of `rows`.
pub fn summarise(rows: &[StudyRow]) -> Vec<Cell> {
    let mut keys: Vec<(usize, Variant, Augmenter, u64)> = vec![];
    for r in rows {
        let k = (r.budget, r.variant, r.augmenter, r.ratio.to_bits());
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    keys.iter()
        .map(|&(budget, variant, augmenter, ratio)| {
            let mine: Vec<&StudyRow> = rows
                .iter()
                .filter(|r| {
                    (r.budget, r.variant, r.augmenter, r.ratio.to_bits())
                        == (budget, variant, augmenter, ratio)
                })
                .collect();
            let mse: Vec<f64> = mine.iter().map(|r| r.test_mse_db2).collect();
            let red: Vec<f64> = mine
                .iter()
                .filter_map(|r| {
                    rows.iter()
                        .find(|b| {
                            b.budget == budget
                                && b.variant == variant
                                && b.seed == r.seed
                                && b.augmenter == Augmenter::None
                        })
                        .map(|b| 100.0 * (1.0 - r.test_mse_db2 / b.test_mse_db2))
                })
                .collect();
            let ((m, s), (rm, rs)) = (mean_std(&mse), mean_std(&red));
            Cell {
                budget,
                variant,
                augmenter,
                ratio: f64::from_bits(ratio),
                seeds: mine.len(),
                mse_mean_db2: m,
                mse_std_db2: s,
                reduction_percent: rm,
                reduction_std_percent: rs,
            }
        })
        .collect()
}

/// The summary as a markdown table and a conclusion in words.
pub fn markdown(cfg: &StudyConfig, cells: &[Cell]) -> String {
    let mut s = String::from("# Augmentation study\n\n");
    let _ = writeln!(
        s,
        "Test MSE (dB²) of each CKM ({} widths) on the fixed real test split, mean ± std over {} seed(s); reduction = 1 − MSE/MSE(real only), paired by seed. WGAN: {} / {} / {}, {} epochs.\n",
        cfg.size.name(),
        cfg.seeds.len(),
        cfg.wgan.mode.name(),
        cfg.wgan.transform.name(),
        cfg.wgan.lipschitz.name(),
        cfg.wgan.epochs
    );
    let _ = writeln!(
        s,
        "| budget | CKM | added | ratio | test MSE (dB²) | reduction (%) |\n|---|---|---|---|---|---|"
    );
    for c in cells {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {:.2} ± {:.2} | {} |",
            c.budget,
            c.variant.name(),
            c.augmenter.name(),
            if c.augmenter == Augmenter::None {
                "–".into()
            } else {
                format!("{}×", c.ratio)
            },
            c.mse_mean_db2,
            c.mse_std_db2,
            if c.augmenter == Augmenter::None {
                "–".into()
            } else {
                format!(
                    "{:+.1} ± {:.1}",
                    c.reduction_percent, c.reduction_std_percent
                )
            }
        );
    }
    s.push_str("\n## Conclusion\n\n");
    s.push_str(&conclusion(cells));
    s
}

/// Per budget and variant: the best WGAN setting against real only and against the best
/// baseline, "helps" only when its mean reduction beats both by more than the scatter.
pub fn conclusion(cells: &[Cell]) -> String {
    let mut s = String::new();
    let mut seen = vec![];
    for c in cells {
        if seen.contains(&(c.budget, c.variant)) {
            continue;
        }
        seen.push((c.budget, c.variant));
        let here: Vec<&Cell> = cells
            .iter()
            .filter(|x| x.budget == c.budget && x.variant == c.variant)
            .collect();
        let best = |a: Augmenter| {
            here.iter()
                .filter(|x| x.augmenter == a)
                .max_by(|x, y| x.reduction_percent.total_cmp(&y.reduction_percent))
                .copied()
        };
        let Some(w) = best(Augmenter::Wgan) else {
            continue;
        };
        let baseline = [best(Augmenter::Jitter), best(Augmenter::A2g)]
            .into_iter()
            .flatten()
            .max_by(|x, y| x.reduction_percent.total_cmp(&y.reduction_percent));
        let scatter = w.reduction_std_percent;
        let beats_real = w.reduction_percent > scatter;
        let beats_base = baseline.is_none_or(|b| {
            w.reduction_percent - b.reduction_percent > scatter.max(b.reduction_std_percent)
        });
        let verdict = match (beats_real, beats_base) {
            (true, true) => "helps",
            (true, false) => "helps, but no more than a free baseline",
            _ => "does not help",
        };
        let _ = writeln!(
            s,
            "- {} links, {}-CKM: WGAN at {}× {verdict} ({:+.1} ± {:.1} %){}.",
            c.budget,
            c.variant.name().to_uppercase(),
            w.ratio,
            w.reduction_percent,
            scatter,
            baseline.map_or(String::new(), |b| format!(
                "; best baseline {} at {}×: {:+.1} ± {:.1} %",
                b.augmenter.name(),
                b.ratio,
                b.reduction_percent,
                b.reduction_std_percent
            ))
        );
    }
    s
}
