//! The CKM comparison report: every model and baseline scored on the same test split, next to
//! the floor set by the ground truth's measurement noise. The CKM networks add their rows to the
//! same table.

use std::fmt::Write as _;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use planner::scenario::World;

use crate::baselines::{Metrics, a2g_gain_db, fit_a2g, knn_predict, metrics};
use crate::ckm::CkmData;
use crate::dataset::{Sample, Split};
use crate::plots::{EpochPoint, LearningCurve, PlotError, RadarSeries};

/// One model's row.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ModelRow {
    pub name: String,
    /// `baseline`, `oracle` or `ckm`.
    pub kind: String,
    /// Fitting or training time, s.
    pub train_time_s: f64,
    /// Mean prediction time per link over the test set, µs.
    pub infer_per_link_us: f64,
    /// Median time of one tract call on 1 and on 15 links (the paper's GU count), µs: the
    /// exported network alone, features excluded. CKM rows only.
    pub tract_batch1_us: Option<f64>,
    pub tract_batch15_us: Option<f64>,
    /// Learned parameters.
    pub params: usize,
    pub test: Metrics,
    /// Free-form details (fitted parameters, k, ...).
    pub details: serde_json::Value,
    /// What WGAN augmentation did to this CKM in the augmentation study (CKM rows).
    #[serde(default)]
    pub augmentation: Option<AugmentationEffect>,
}

/// The augmentation study's result for one CKM variant, as the report's column shows it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AugmentationEffect {
    /// Real training links of the study's cell (its largest budget).
    pub budget: usize,
    /// Added WGAN links per real link (the best ratio of that budget).
    pub ratio: f64,
    /// `1 − MSE/MSE(real only)`, mean ± std over seeds, %.
    pub reduction_percent: f64,
    pub reduction_std_percent: f64,
    pub seeds: usize,
    /// Widths of the networks the study trained.
    pub widths: String,
}

/// The report.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CkmReport {
    pub scenario: String,
    pub scenario_hash: String,
    pub n_train: usize,
    pub n_val: usize,
    pub n_test: usize,
    /// σ_meas of the ground truth, dB: no predictor can beat it on measured test data.
    pub measurement_noise_db: f64,
    pub rows: Vec<ModelRow>,
}

/// Neighbours of the kNN baseline in the CKM reports (`train-ckm`, `pretrain`) and the default
/// of `baselines --k`.
pub const KNN_K: usize = 8;

/// Support points of the Kriging baselines (the system is dense: O(n³) to fit).
pub const KRIGING_SUPPORT: usize = 2000;

fn split(samples: &[Sample], s: Split) -> Vec<Sample> {
    samples.iter().filter(|x| x.split == s).cloned().collect()
}

fn timed<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t = Instant::now();
    let v = f();
    (v, t.elapsed().as_secs_f64())
}

/// Scores the baselines and the noise-free oracle on `samples`' test split.
pub fn baselines(world: &World, samples: &[Sample], k: usize) -> CkmReport {
    let train = split(samples, Split::Train);
    let val = split(samples, Split::Val);
    let test = split(samples, Split::Test);
    let truth_gain: Vec<f64> = test.iter().map(|s| s.gain_db).collect();
    let fc = world.scenario.radio.carrier_hz;
    let per_link_us = |secs: f64| 1e6 * secs / test.len().max(1) as f64;
    let mut rows = vec![];

    let (pred, t) = timed(|| {
        test.iter()
            .map(|s| -world.truth.loss_db(&s.gu, &s.uav))
            .collect::<Vec<f64>>()
    });
    rows.push(ModelRow {
        name: "ground truth (noise-free)".into(),
        kind: "oracle".into(),
        train_time_s: 0.0,
        infer_per_link_us: per_link_us(t),
        tract_batch1_us: None,
        tract_batch15_us: None,
        params: 0,
        test: metrics(&pred, &truth_gain),
        augmentation: None,
        details: serde_json::json!({ "note": "the floor: only the i.i.d. measurement noise remains" }),
    });

    // The deterministic site part alone: what a perfect map of the buildings predicts, without
    // the shadowing (correlated, but unknowable at GUs no flight measured) or the noise.
    let (pred, t) = timed(|| {
        test.iter()
            .map(|s| {
                let l = world.truth.link(&s.gu, &s.uav);
                -(l.fspl_db + l.excess_db)
            })
            .collect::<Vec<f64>>()
    });
    rows.push(ModelRow {
        name: "site geometry only (no shadowing)".into(),
        kind: "oracle".into(),
        train_time_s: 0.0,
        infer_per_link_us: per_link_us(t),
        tract_batch1_us: None,
        tract_batch15_us: None,
        params: 0,
        test: metrics(&pred, &truth_gain),
        augmentation: None,
        details: serde_json::json!({ "note": "FSPL + η_LoS or diffraction; shadowing and noise remain" }),
    });

    let preset = world.a2g;
    let (pred, t) = timed(|| {
        test.iter()
            .map(|s| a2g_gain_db(&preset, fc, s))
            .collect::<Vec<f64>>()
    });
    rows.push(ModelRow {
        name: format!("A2G preset ({:?})", world.scenario.channel.a2g_preset),
        kind: "baseline".into(),
        train_time_s: 0.0,
        infer_per_link_us: per_link_us(t),
        tract_batch1_us: None,
        tract_batch15_us: None,
        params: 0,
        test: metrics(&pred, &truth_gain),
        augmentation: None,
        details: serde_json::to_value(preset).unwrap_or_default(),
    });

    // The fit uses train + val: it has no hyper-parameters to select on val.
    let fit_data: Vec<Sample> = train.iter().chain(&val).cloned().collect();
    let (fitted, fit_t) = timed(|| fit_a2g(&fit_data, fc));
    let (pred, t) = timed(|| {
        test.iter()
            .map(|s| a2g_gain_db(&fitted, fc, s))
            .collect::<Vec<f64>>()
    });
    rows.push(ModelRow {
        name: "A2G least-squares fit".into(),
        kind: "baseline".into(),
        train_time_s: fit_t,
        infer_per_link_us: per_link_us(t),
        tract_batch1_us: None,
        tract_batch15_us: None,
        params: 4,
        test: metrics(&pred, &truth_gain),
        augmentation: None,
        details: serde_json::to_value(fitted).unwrap_or_default(),
    });

    let (size, h_max) = (world.scenario.area.size_m, world.scenario.area.h_max_m);
    let (pred, t) = timed(|| knn_predict(&fit_data, &test, k, size, h_max));
    rows.push(ModelRow {
        name: format!("kNN (k = {k})"),
        kind: "baseline".into(),
        train_time_s: 0.0,
        infer_per_link_us: per_link_us(t),
        tract_batch1_us: None,
        tract_batch15_us: None,
        params: fit_data.len() * 7,
        test: metrics(&pred, &truth_gain),
        augmentation: None,
        details: serde_json::json!({ "k": k, "space": "GU and UAV positions, x,y / X and z / H_max" }),
    });

    // Ordinary Kriging on a subsample, of the gain and of the A2G-fit residual.
    let support = KRIGING_SUPPORT.min(train.len());
    let seed = planner::seed::derive_seed(world.scenario.seed, "kriging");
    for (label, residual) in [("gain", false), ("A2G residual", true)] {
        let target = |s: &Sample| {
            if residual {
                s.gain_db - a2g_gain_db(&fitted, fc, s)
            } else {
                s.gain_db
            }
        };
        let (kr, fit_t) =
            timed(|| crate::kriging::fit_selected(&train, &val, target, support, size, seed));
        let Some(kr) = kr else {
            tracing::warn!("Kriging ({label}): no positive-definite covariance; row left out");
            continue;
        };
        let (pred, t) = timed(|| {
            let p = crate::kriging::predict_samples(&kr, &test, size);
            if residual {
                p.iter()
                    .zip(&test)
                    .map(|(r, s)| r + a2g_gain_db(&fitted, fc, s))
                    .collect::<Vec<f64>>()
            } else {
                p
            }
        });
        rows.push(ModelRow {
            name: format!("ordinary Kriging, {label} (n = {support})"),
            kind: "baseline".into(),
            train_time_s: fit_t,
            infer_per_link_us: per_link_us(t),
            tract_batch1_us: None,
            tract_batch15_us: None,
            params: support * 6 + 3,
            test: metrics(&pred, &truth_gain),
            augmentation: None,
            details: serde_json::json!({
                "covariance": "exponential, nugget; range and nugget chosen on validation",
                "selected": kr.params,
                "space": "(x_G, y_G, x_U, y_U, z_U) / X",
            }),
        });
    }

    CkmReport {
        scenario: world.scenario.name.clone(),
        scenario_hash: planner::export::summary::scenario_hash(&world.scenario),
        n_train: train.len(),
        n_val: val.len(),
        n_test: test.len(),
        measurement_noise_db: world.scenario.channel.truth.measurement_noise_db,
        rows,
    }
}

/// Median wall time of `f` over `reps` calls, µs.
fn median_us(reps: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

/// Median tract call time on `batch` rows of `data`, µs.
fn tract_time_us(onnx: &[u8], data: &CkmData, batch: usize) -> anyhow::Result<f64> {
    use planner::features::CKM_FEATURES;
    let runner = crate::onnx::TractRunner::new(onnx, &[CKM_FEATURES, 1], batch)
        .map_err(|e| anyhow::anyhow!("tract: {e:#}"))?;
    let b = batch.min(data.n);
    anyhow::ensure!(b == batch, "need {batch} test links for the timing");
    let x = &data.x[..b * CKM_FEATURES];
    let p: Vec<f32> = data.a2g_gain_db[..b].iter().map(|v| *v as f32).collect();
    runner
        .run(&[x, &p])
        .map_err(|e| anyhow::anyhow!("tract: {e:#}"))?;
    Ok(median_us(2000, || {
        let _ = runner.run(&[x, &p]);
    }))
}

/// The baselines plus trained CKMs. Into `out`: each variant's learning curve
/// (`curves_<variant>.csv`), its ONNX model and card (`ckm_<variant>.onnx`/`.json`), and
/// `curves.svg`.
pub fn with_ckms(
    world: &World,
    samples: &[Sample],
    k: usize,
    models: &[(crate::ckm::Variant, crate::ckm::Size)],
    cfg: &crate::ckm::TrainConfig,
    out: &std::path::Path,
) -> anyhow::Result<CkmReport> {
    use crate::ckm::{predict_db, train};
    use anyhow::Context as _;
    let mut report = baselines(world, samples, k);
    let spec = crate::dataset::feature_spec(world);
    let fc = world.scenario.radio.carrier_hz;
    let build = |s: Split| CkmData::build(&world.site, &spec, &world.a2g, fc, &split(samples, s));
    let (tr, va, te) = (build(Split::Train), build(Split::Val), build(Split::Test));
    let mut curves = vec![];
    for &(v, size) in models {
        let stem = size.stem(v);
        let label = match size {
            crate::ckm::Size::Paper => format!("{}-CKM", v.name().to_uppercase()),
            crate::ckm::Size::Compact => format!(
                "{}-CKM compact ({})",
                v.name().to_uppercase(),
                size.widths().map(|w| w.to_string()).join("/")
            ),
        };
        let bar = indicatif::ProgressBar::new(cfg.max_epochs as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{msg} [{bar:30}] epoch {pos}/{len} {prefix}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar.set_message(format!("training {stem}"));
        let model = train(v, size, &tr, &va, cfg, |log| {
            bar.set_position(log.epoch as u64);
            bar.set_prefix(format!("val mse {:.5}, lr {:.1e}", log.val_mse, log.lr));
        });
        bar.finish_and_clear();
        let (pred, t) = timed(|| predict_db(&model, &te));
        let test = metrics(&pred, &te.gain_db);
        let path = out.join(format!("curves_{}.csv", stem.trim_start_matches("ckm_")));
        let mut text = String::from("epoch,train_mse,val_mse,lr\n");
        for c in &model.curve {
            let _ = writeln!(text, "{},{},{},{}", c.epoch, c.train_mse, c.val_mse, c.lr);
        }
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;

        let card = crate::ckm_export::card(&model, world, samples, cfg, Some(&test));
        let (onnx_path, _) = crate::ckm_export::write(out, &model.net, &card)?;
        let onnx = std::fs::read(&onnx_path)?;
        let (b1, b15) = (
            tract_time_us(&onnx, &te, 1)?,
            tract_time_us(&onnx, &te, 15)?,
        );
        tracing::info!(
            "{}: test RMSE {:.2} dB; tract {:.1} µs (1 link), {:.1} µs (15 links); {}",
            stem,
            test.rmse_db,
            b1,
            b15,
            onnx_path.display()
        );
        report.rows.push(ModelRow {
            name: label,
            kind: "ckm".into(),
            train_time_s: model.train_time_s,
            infer_per_link_us: 1e6 * t / te.n.max(1) as f64,
            tract_batch1_us: Some(b1),
            tract_batch15_us: Some(b15),
            params: model.params,
            test,
            augmentation: None,
            details: serde_json::json!({
                "best_epoch": model.best_epoch,
                "epochs": model.curve.len(),
                "gain_norm": model.norm,
                "train_config": cfg,
                "inference": "infer_per_link_us: burn flex, batches of 4096",
                "onnx": onnx_path.file_name().map(|f| f.to_string_lossy().into_owned()),
                "onnx_bytes": onnx.len(),
            }),
        });
        curves.push(LearningCurve {
            name: stem.trim_start_matches("ckm_").to_string(),
            epochs: model
                .curve
                .iter()
                .map(|e| EpochPoint {
                    epoch: e.epoch,
                    train: e.train_mse,
                    val: e.val_mse,
                })
                .collect(),
        });
    }
    if !curves.is_empty() {
        let path = out.join("curves.svg");
        let svg = crate::plots::curves_svg(&curves)?;
        std::fs::write(&path, svg).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(report)
}

/// Writes `report.json`, `report.md` and the radar chart `radar.svg` into `out`; returns the
/// markdown.
pub fn write(report: &CkmReport, out: &std::path::Path) -> anyhow::Result<String> {
    use anyhow::Context as _;
    let json = out.join("report.json");
    std::fs::write(&json, serde_json::to_string_pretty(report)?)
        .with_context(|| format!("writing {}", json.display()))?;
    let radar = out.join("radar.svg");
    let svg = radar_svg(report)?;
    std::fs::write(&radar, svg).with_context(|| format!("writing {}", radar.display()))?;
    let md = markdown(report);
    let md_path = out.join("report.md");
    std::fs::write(&md_path, &md).with_context(|| format!("writing {}", md_path.display()))?;
    Ok(md)
}

/// A radar axis: its label and the row's value on it.
type Axis = (&'static str, fn(&ModelRow) -> f64);

/// The radar chart's axes (lower is better on every axis).
fn radar_axes() -> Vec<Axis> {
    vec![
        ("RMSE (dB)", |r| r.test.rmse_db),
        ("MSE (dB²)", |r| r.test.mse_db2),
        ("MAPE (%)", |r| r.test.mape_percent),
        ("training time (s)", |r| r.train_time_s),
        ("inference (µs/link)", |r| r.infer_per_link_us),
        ("parameters", |r| r.params as f64),
    ]
}

/// The radar chart of the report's learned models and baselines (oracle rows left out: they
/// are floors, not predictors), SVG text.
pub fn radar_svg(report: &CkmReport) -> Result<String, PlotError> {
    let axes = radar_axes();
    let labels: Vec<&str> = axes.iter().map(|(label, _)| *label).collect();
    let series: Vec<RadarSeries> = report
        .rows
        .iter()
        .filter(|r| r.kind != "oracle")
        .map(|r| RadarSeries {
            label: format!("{} ({:.2} dB)", r.name, r.test.rmse_db),
            values: axes.iter().map(|(_, f)| f(r)).collect(),
        })
        .collect();
    crate::plots::radar_svg(&labels, &series)
}

/// The report as a markdown table.
pub fn markdown(r: &CkmReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# CKM comparison on `{}` ({} train / {} val / {} test links)\n",
        r.scenario, r.n_train, r.n_val, r.n_test
    );
    let _ = writeln!(
        s,
        "Measurement noise σ_meas = {:.2} dB: the RMSE no predictor can beat on measured test data.\n",
        r.measurement_noise_db
    );
    let _ = writeln!(
        s,
        "| model | kind | test RMSE (dB) | MSE (dB²) | MAPE (%) | bias (dB) | train (s) | infer (µs/link) | tract 1 / 15 links (µs) | params | MSE reduction with augmentation (%) |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|");
    for m in &r.rows {
        let _ = writeln!(
            s,
            "| {} | {} | {:.2} | {:.2} | {:.2} | {:+.2} | {:.2} | {:.2} | {} | {} | {} |",
            m.name,
            m.kind,
            m.test.rmse_db,
            m.test.mse_db2,
            m.test.mape_percent,
            m.test.mean_error_db,
            m.train_time_s,
            m.infer_per_link_us,
            match (m.tract_batch1_us, m.tract_batch15_us) {
                (Some(a), Some(b)) => format!("{a:.1} / {b:.1}"),
                _ => "–".into(),
            },
            m.params,
            match &m.augmentation {
                Some(a) => format!(
                    "{:+.1} ± {:.1} ({} links, WGAN {}×, {} widths, {} seeds)",
                    a.reduction_percent,
                    a.reduction_std_percent,
                    a.budget,
                    a.ratio,
                    a.widths,
                    a.seeds
                ),
                None if m.kind == "ckm" => "not measured".into(),
                None => "–".into(),
            }
        );
    }
    s
}

/// Fills each CKM row's augmentation column from the augmentation study's `cells`: the
/// variant's largest budget, its best WGAN ratio.
pub fn fill_augmentation(
    report: &mut CkmReport,
    cells: &[crate::augment_study::Cell],
    widths: &str,
) {
    use crate::augment_study::Augmenter;
    for row in report.rows.iter_mut().filter(|r| r.kind == "ckm") {
        let name = row.name.to_lowercase();
        let variant = crate::ckm::Variant::ALL
            .into_iter()
            .find(|v| name.starts_with(&format!("{}-ckm", v.name())));
        let Some(v) = variant else { continue };
        let largest = cells
            .iter()
            .filter(|c| c.variant == v && c.augmenter == Augmenter::Wgan)
            .map(|c| c.budget)
            .max();
        row.augmentation = largest.and_then(|b| {
            cells
                .iter()
                .filter(|c| c.variant == v && c.augmenter == Augmenter::Wgan && c.budget == b)
                .max_by(|x, y| x.reduction_percent.total_cmp(&y.reduction_percent))
                .map(|c| AugmentationEffect {
                    budget: b,
                    ratio: c.ratio,
                    reduction_percent: c.reduction_percent,
                    reduction_std_percent: c.reduction_std_percent,
                    seeds: c.seeds,
                    widths: widths.into(),
                })
        });
    }
}
