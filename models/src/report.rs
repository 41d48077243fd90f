//! The CKM comparison report: every model and baseline scored on the same test split, next to
//! the floor set by the ground truth's measurement noise. The CKM networks add their rows to the
//! same table; the WGAN issue adds "MSE reduction with augmentation".

use std::fmt::Write as _;
use std::time::Instant;

use serde::Serialize;

use planner::scenario::World;

use crate::baselines::{Metrics, a2g_gain_db, fit_a2g, knn_predict, metrics};
use crate::dataset::{Sample, Split};

/// One model's row.
#[derive(Debug, Clone, Serialize)]
pub struct ModelRow {
    pub name: String,
    /// `baseline`, `oracle` or `ckm`.
    pub kind: String,
    /// Fitting or training time, s.
    pub train_time_s: f64,
    /// Mean prediction time per link over the test set, µs.
    pub infer_per_link_us: f64,
    /// Learned parameters.
    pub params: usize,
    pub test: Metrics,
    /// Free-form details (fitted parameters, k, ...).
    pub details: serde_json::Value,
}

/// The report.
#[derive(Debug, Clone, Serialize)]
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
        params: 0,
        test: metrics(&pred, &truth_gain),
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
        params: 0,
        test: metrics(&pred, &truth_gain),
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
        params: 0,
        test: metrics(&pred, &truth_gain),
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
        params: 4,
        test: metrics(&pred, &truth_gain),
        details: serde_json::to_value(fitted).unwrap_or_default(),
    });

    let (size, h_max) = (world.scenario.area.size_m, world.scenario.area.h_max_m);
    let (pred, t) = timed(|| knn_predict(&fit_data, &test, k, size, h_max));
    rows.push(ModelRow {
        name: format!("kNN (k = {k})"),
        kind: "baseline".into(),
        train_time_s: 0.0,
        infer_per_link_us: per_link_us(t),
        params: fit_data.len() * 7,
        test: metrics(&pred, &truth_gain),
        details: serde_json::json!({ "k": k, "space": "GU and UAV positions, x,y / X and z / H_max" }),
    });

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

/// The baselines plus trained CKMs; learning curves go to `out/curves_<variant>.csv`.
pub fn with_ckms(
    world: &World,
    samples: &[Sample],
    k: usize,
    variants: &[crate::ckm::Variant],
    cfg: &crate::ckm::TrainConfig,
    out: &std::path::Path,
) -> anyhow::Result<CkmReport> {
    use crate::ckm::{CkmData, predict_db, train};
    use anyhow::Context as _;
    let mut report = baselines(world, samples, k);
    let spec = crate::dataset::feature_spec(world);
    let fc = world.scenario.radio.carrier_hz;
    let build = |s: Split| CkmData::build(&world.site, &spec, &world.a2g, fc, &split(samples, s));
    let (tr, va, te) = (build(Split::Train), build(Split::Val), build(Split::Test));
    for &v in variants {
        let bar = indicatif::ProgressBar::new(cfg.max_epochs as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{msg} [{bar:30}] epoch {pos}/{len} {prefix}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar.set_message(format!("training {}", v.name()));
        let model = train(v, &tr, &va, cfg, |log| {
            bar.set_position(log.epoch as u64);
            bar.set_prefix(format!("val mse {:.5}, lr {:.1e}", log.val_mse, log.lr));
        });
        bar.finish_and_clear();
        let (pred, t) = timed(|| predict_db(&model, &te));
        let curves = out.join(format!("curves_{}.csv", v.name()));
        let mut text = String::from("epoch,train_mse,val_mse,lr\n");
        for c in &model.curve {
            let _ = writeln!(text, "{},{},{},{}", c.epoch, c.train_mse, c.val_mse, c.lr);
        }
        std::fs::write(&curves, text).with_context(|| format!("writing {}", curves.display()))?;
        report.rows.push(ModelRow {
            name: format!("{}-CKM", v.name().to_uppercase()),
            kind: "ckm".into(),
            train_time_s: model.train_time_s,
            infer_per_link_us: 1e6 * t / te.n.max(1) as f64,
            params: model.params,
            test: metrics(&pred, &te.gain_db),
            details: serde_json::json!({
                "best_epoch": model.best_epoch,
                "epochs": model.curve.len(),
                "gain_norm": model.norm,
                "train_config": cfg,
                "inference": "burn flex, batches of 4096",
            }),
        });
    }
    Ok(report)
}

/// Writes `report.json` and `report.md` into `out`; returns the markdown.
pub fn write(report: &CkmReport, out: &std::path::Path) -> anyhow::Result<String> {
    use anyhow::Context as _;
    let json = out.join("report.json");
    std::fs::write(&json, serde_json::to_string_pretty(report)?)
        .with_context(|| format!("writing {}", json.display()))?;
    let md = markdown(report);
    let md_path = out.join("report.md");
    std::fs::write(&md_path, &md).with_context(|| format!("writing {}", md_path.display()))?;
    Ok(md)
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
        "| model | kind | test RMSE (dB) | MSE (dB²) | MAPE (%) | bias (dB) | train (s) | infer (µs/link) | params |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for m in &r.rows {
        let _ = writeln!(
            s,
            "| {} | {} | {:.2} | {:.2} | {:.2} | {:+.2} | {:.2} | {:.2} | {} |",
            m.name,
            m.kind,
            m.test.rmse_db,
            m.test.mse_db2,
            m.test.mape_percent,
            m.test.mean_error_db,
            m.train_time_s,
            m.infer_per_link_us,
            m.params
        );
    }
    s
}
