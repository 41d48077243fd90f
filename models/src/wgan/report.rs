//! The quality report of a generator's samples: fidelity (KSComplement, CorrelationSimilarity,
//! detection), the physical check against the ground truth, "train on synthetic, test on real"
//! for a CKM, and the pictures — `quality.json`, `quality.md` and SVGs in the run's folder.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use serde::Serialize;

use planner::a2g::elevation_deg;
use planner::scenario::World;

use super::codec::Codec;
use crate::ckm::{CkmData, Size, TrainConfig, Variant};
use crate::dataset::{Sample, feature_spec};
use crate::quality::{COLUMNS, QualityReport};

/// Train-on-synthetic / test-on-real for one CKM variant, beside train-on-real.
#[derive(Debug, Clone, Serialize)]
pub struct Tstr {
    pub variant: String,
    pub n_test: usize,
    pub train_real_rmse_db: f64,
    pub train_synthetic_rmse_db: f64,
}

/// The report.
#[derive(Debug, Clone, Serialize)]
pub struct WganQuality {
    pub n_real: usize,
    pub n_synthetic: usize,
    pub fidelity: QualityReport,
    /// The real samples' own RMSE against the ground truth, dB (≈ σ_meas): the floor the
    /// synthetic gain's `truth_rmse_db` is to be read against.
    pub real_truth_rmse_db: f64,
    /// σ_meas of the scenario's ground truth, dB.
    pub measurement_noise_db: f64,
    /// Share of synthetic samples with a position outside the flight box or the area.
    pub outside_box_fraction: f64,
    pub tstr: Option<Tstr>,
}

/// Trains the compact KD-CKM on `train` and scores it on `test` (RMSE, dB).
fn ckm_rmse(
    world: &World,
    train: &[Sample],
    val: &[Sample],
    test: &[Sample],
    epochs: usize,
    seed: u64,
) -> f64 {
    let spec = feature_spec(world);
    let fc = world.scenario.radio.carrier_hz;
    let build = |s: &[Sample]| CkmData::build(&world.site, &spec, &world.a2g, fc, s);
    let cfg = TrainConfig {
        max_epochs: epochs,
        patience: 5,
        seed,
        ..TrainConfig::default()
    };
    let (tr, va, te) = (build(train), build(val), build(test));
    let model = crate::ckm::train(Variant::Kd, Size::Compact, &tr, &va, &cfg, |_| {});
    crate::baselines::metrics(&crate::ckm::predict_db(&model, &te), &te.gain_db).rmse_db
}

/// Measures `synthetic` against `real` (the samples the generator learned from). With `holdout`
/// (real validation and test links the generator never saw) and `tstr_epochs > 0`, also trains
/// a compact KD-CKM on synthetic and on real links and scores both on the test links.
pub fn assess(
    world: &World,
    codec: &Codec,
    real: &[Sample],
    synthetic: &[Sample],
    holdout: Option<(&[Sample], &[Sample])>,
    tstr_epochs: usize,
    seed: u64,
) -> WganQuality {
    let fidelity = crate::quality::report(real, synthetic, Some(&world.truth), seed);
    let tstr = holdout
        .filter(|(v, t)| tstr_epochs > 0 && !v.is_empty() && !t.is_empty())
        .map(|(val, test)| Tstr {
            variant: "KD-CKM compact".into(),
            n_test: test.len(),
            train_real_rmse_db: ckm_rmse(world, real, val, test, tstr_epochs, seed),
            train_synthetic_rmse_db: ckm_rmse(world, synthetic, val, test, tstr_epochs, seed),
        });
    WganQuality {
        n_real: real.len(),
        n_synthetic: synthetic.len(),
        real_truth_rmse_db: crate::quality::truth_rmse_db(real, &world.truth).unwrap_or(f64::NAN),
        measurement_noise_db: world.scenario.channel.truth.measurement_noise_db,
        outside_box_fraction: codec.outside_box_fraction(world, synthetic),
        fidelity,
        tstr,
    }
}

/// The report in words (markdown).
pub fn markdown(q: &WganQuality, title: &str) -> String {
    let mut s = format!(
        "# {title}\n\n{} synthetic samples against the {} real ones the generator learned from.\n\n",
        q.n_synthetic, q.n_real
    );
    let f = &q.fidelity;
    let _ = writeln!(
        s,
        "| column | KSComplement (1 = same marginal) |\n|---|---|"
    );
    for (name, ks) in COLUMNS.iter().zip(&f.ks_complement) {
        let _ = writeln!(s, "| {name} | {ks:.3} |");
    }
    let _ = writeln!(s, "| **mean** | **{:.3}** |\n", f.ks_complement_mean);
    let _ = writeln!(
        s,
        "- CorrelationSimilarity (Pearson, mean over column pairs): {:.3}",
        f.correlation_similarity_mean
    );
    match f.detection {
        Some(d) => {
            let _ = writeln!(
                s,
                "- Detection (logistic regression, 3-fold held-out): AUC {:.3}, score {:.3} (1 = indistinguishable)",
                d.auc, d.score
            );
        }
        None => s.push_str("- Detection: too few samples\n"),
    }
    if let Some(e) = f.truth_rmse_db {
        let _ = writeln!(
            s,
            "- **Physical check**: the synthetic gain against the ground truth at the synthetic positions: RMSE {e:.2} dB (the real data's own: {:.2} dB; σ_meas = {:.2} dB)",
            q.real_truth_rmse_db, q.measurement_noise_db
        );
    }
    let _ = writeln!(
        s,
        "- Positions outside the flight box or the area: {:.1} %",
        100.0 * q.outside_box_fraction
    );
    if let Some(t) = &q.tstr {
        let _ = writeln!(
            s,
            "- Train on synthetic, test on real ({}, {} real test links): RMSE {:.2} dB (trained on the real links: {:.2} dB)",
            t.variant, t.n_test, t.train_synthetic_rmse_db, t.train_real_rmse_db
        );
    }
    s.push_str(
        "\nPictures: `marginals.svg` (real vs synthetic per column), `gain_vs_distance.svg`, \
         `gain_vs_elevation.svg` (real and synthetic side by side), `curves.svg` (training).\n",
    );
    s
}

/// Writes `quality.json`, `quality.md` and the pictures into `dir`; returns the markdown.
pub fn write(
    dir: &Path,
    q: &WganQuality,
    title: &str,
    real: &[Sample],
    synthetic: &[Sample],
    curve: &[super::EpochLog],
) -> Result<String> {
    let put = |name: &str, text: &str| -> Result<()> {
        let p = dir.join(name);
        std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))
    };
    put("quality.json", &serde_json::to_string_pretty(q)?)?;
    let md = markdown(q, title);
    put("quality.md", &md)?;
    let cols = |s: &[Sample]| -> Vec<Vec<f64>> {
        let rows: Vec<Vec<f64>> = s.iter().map(crate::quality::row).collect();
        (0..COLUMNS.len())
            .map(|k| rows.iter().map(|r| r[k]).collect())
            .collect()
    };
    put(
        "marginals.svg",
        &super::pictures::marginals_svg(&COLUMNS, &cols(real), &cols(synthetic))?,
    )?;
    let by = |s: &[Sample], f: &dyn Fn(&Sample) -> f64| -> Vec<(f64, f64)> {
        s.iter().map(|x| (f(x), x.gain_db)).collect()
    };
    let dist = |x: &Sample| (x.uav - x.gu).norm();
    let elev = |x: &Sample| elevation_deg(&x.uav, &x.gu);
    put(
        "gain_vs_distance.svg",
        &super::pictures::side_by_side_svg(
            "gain vs distance",
            "distance (m)",
            "gain (dB)",
            &by(real, &dist),
            &by(synthetic, &dist),
        )?,
    )?;
    put(
        "gain_vs_elevation.svg",
        &super::pictures::side_by_side_svg(
            "gain vs elevation",
            "elevation (°)",
            "gain (dB)",
            &by(real, &elev),
            &by(synthetic, &elev),
        )?,
    )?;
    let pts: Vec<(usize, f64, f64)> = curve
        .iter()
        .map(|e| (e.epoch, e.wasserstein, e.generator_loss))
        .collect();
    put("curves.svg", &super::pictures::curves_svg(&pts)?)?;
    Ok(md)
}
