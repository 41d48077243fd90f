//! A trained CKM as ONNX plus its model card ([`planner::model_card`]).
//!
//! The graph takes the shared features (`[batch, 26]`) and the A2G prior gain `−L̂` in dB
//! (`[batch, 1]`, computed by the planner's eq. 3 with the card's parameters) and returns the gain
//! in dB. The gain normalisation — prior in, prediction out — is inside the graph, and each
//! BatchNorm (inference mode, running statistics) is folded into the Dense before it:
//! `BN(x·W + b) = x·(W·s) + (b − μ)·s + β` with `s = γ/√(σ² + ε)`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use burn::nn::{BatchNorm, Linear};

use planner::features::CKM_FEATURES;
use planner::model_card::{
    CARD_METADATA_KEY, CKM_CARD_FORMAT, CKM_CARD_VERSION, CardMetrics, CkmCard, INPUT_A2G_GAIN,
    INPUT_FEATURES, OUTPUT_GAIN, Provenance, io_specs,
};
use planner::scenario::World;

use crate::baselines::Metrics;
use crate::ckm::{CkmNet, ENV_FEATURES, POS_FEATURES, Size, TrainConfig, TrainedCkm, Variant};
use crate::dataset::{Sample, Split};
use crate::onnx::{Dim, GraphBuilder, encode, value_info};

use crate::onnx::{linear_params, tensor_values};

/// A Dense followed by an inference-mode BatchNorm, folded into one Dense.
fn folded(l: &Linear, bn: &BatchNorm) -> Result<(Vec<f32>, Vec<f32>, usize, usize)> {
    let (w, b, d_in, d_out) = linear_params(l)?;
    let gamma = tensor_values(bn.gamma.val())?;
    let beta = tensor_values(bn.beta.val())?;
    let mean = tensor_values(bn.running_mean.value())?;
    let var = tensor_values(bn.running_var.value())?;
    let s: Vec<f64> = (0..d_out)
        .map(|j| f64::from(gamma[j]) / (f64::from(var[j]) + bn.epsilon).sqrt())
        .collect();
    let w2 = w
        .iter()
        .enumerate()
        .map(|(k, v)| (f64::from(*v) * s[k % d_out]) as f32)
        .collect();
    let b2 = (0..d_out)
        .map(|j| ((f64::from(b[j]) - f64::from(mean[j])) * s[j] + f64::from(beta[j])) as f32)
        .collect();
    Ok((w2, b2, d_in, d_out))
}

fn dense(g: &mut GraphBuilder, x: &str, p: &(Vec<f32>, Vec<f32>, usize, usize)) -> String {
    g.dense(x, &p.0, &p.1, p.2, p.3)
}

/// The ONNX bytes of `net` with the gain normalisation `[min_db, max_db]` of `card`.
pub fn to_onnx(net: &CkmNet, card: &CkmCard) -> Result<Vec<u8>> {
    card.validate().context("the model card")?;
    let (min, range) = (card.gain_min_db, card.gain_max_db - card.gain_min_db);
    let mut g = GraphBuilder::default();
    let prior = g.affine_in(INPUT_A2G_GAIN, min as f32, (1.0 / range) as f32);
    let pos = g.columns(INPUT_FEATURES, 0, POS_FEATURES as i64);
    let env = g.columns(
        INPUT_FEATURES,
        POS_FEATURES as i64,
        (POS_FEATURES + ENV_FEATURES) as i64,
    );
    let e = dense(&mut g, &env, &folded(&net.enc1, &net.bn1)?);
    let e = g.relu(&e);
    let e = dense(&mut g, &e, &folded(&net.enc2, &net.bn2)?);
    let e = g.relu(&e);
    let cat = if net.variant == 1 {
        g.concat_columns(&[&pos, &e, &prior])
    } else {
        g.concat_columns(&[&pos, &e])
    };
    let h = dense(&mut g, &cat, &linear_params(&net.input)?);
    let mut h = g.relu(&h);
    for b in &net.blocks {
        let a = dense(&mut g, &h, &linear_params(&b.fc1)?);
        let a = g.relu(&a);
        let a = dense(&mut g, &a, &linear_params(&b.fc2)?);
        let a = g.relu(&a);
        let s = dense(&mut g, &h, &linear_params(&b.skip)?);
        h = g.add(&a, &s);
    }
    let mut out = dense(&mut g, &h, &linear_params(&net.head)?);
    if net.variant == 2 {
        out = g.add(&out, &prior);
    }
    g.affine_out(&out, range as f32, min as f32, OUTPUT_GAIN);
    let card_json = serde_json::to_string(card)?;
    let model = g.finish(
        &stem(card),
        vec![
            value_info(
                INPUT_FEATURES,
                &[Dim::Batch, Dim::Fixed(CKM_FEATURES as i64)],
                "planner::features layout (see the card's feature_names)",
            ),
            value_info(
                INPUT_A2G_GAIN,
                &[Dim::Batch, Dim::Fixed(1)],
                "A2G prior gain −L̂ (eq. 3), dB",
            ),
        ],
        vec![value_info(
            OUTPUT_GAIN,
            &[Dim::Batch, Dim::Fixed(1)],
            "predicted gain −L, dB",
        )],
        &format!(
            "ckmpilot {}-CKM: channel gain (dB) from UAV/GU features and the A2G prior",
            card.variant
        ),
        &[
            (CARD_METADATA_KEY, card_json),
            ("ckmpilot.variant", card.variant.clone()),
            (
                "ckmpilot.feature_version",
                card.feature_spec.version.to_string(),
            ),
        ],
    );
    Ok(encode(&model))
}

/// The card of a model trained on `samples` of `world`, scored with `metrics` on the test split.
pub fn card(
    model: &TrainedCkm,
    world: &World,
    samples: &[Sample],
    cfg: &TrainConfig,
    metrics: Option<&Metrics>,
) -> CkmCard {
    let spec = crate::dataset::feature_spec(world);
    let (inputs, outputs) = io_specs(-1);
    let count = |s: Split| samples.iter().filter(|x| x.split == s).count();
    CkmCard {
        format: CKM_CARD_FORMAT.into(),
        card_version: CKM_CARD_VERSION,
        variant: model.variant.name().into(),
        feature_names: spec.names(),
        feature_spec: spec,
        inputs,
        outputs,
        gain_min_db: model.norm.min_db,
        gain_max_db: model.norm.max_db,
        a2g: world.a2g,
        carrier_hz: world.scenario.radio.carrier_hz,
        widths: model.size.widths().to_vec(),
        params: model.params,
        metrics: metrics.map(|m| CardMetrics {
            n: m.n,
            rmse_db: m.rmse_db,
            mse_db2: m.mse_db2,
            mape_percent: m.mape_percent,
            mean_error_db: m.mean_error_db,
            measurement_noise_db: world.scenario.channel.truth.measurement_noise_db,
        }),
        provenance: Provenance {
            producer: format!("ckmpilot-train {}", env!("CARGO_PKG_VERSION")),
            seed: cfg.seed,
            data_sha256: crate::dataset::samples_hash(samples),
            scenario_sha256: planner::export::summary::scenario_hash(&world.scenario),
            n_train: count(Split::Train),
            n_val: count(Split::Val),
            n_test: count(Split::Test),
            best_epoch: model.best_epoch,
            epochs: model.curve.len(),
            train_time_s: model.train_time_s,
            train_config: serde_json::to_value(cfg).unwrap_or_default(),
        },
    }
}

/// `ckm_<variant>` for the paper's widths, `ckm_<variant>_compact` for the compact network.
pub fn stem(card: &CkmCard) -> String {
    let variant = match card.variant.as_str() {
        "basic" => Variant::Basic,
        "kf" => Variant::Kf,
        _ => Variant::Kd,
    };
    let size = if card.widths == Size::Compact.widths() {
        Size::Compact
    } else {
        Size::Paper
    };
    size.stem(variant)
}

/// Writes `<stem>.onnx` and its card `<stem>.json` into `dir` (see [`stem`]).
pub fn write(dir: &Path, net: &CkmNet, card: &CkmCard) -> Result<(PathBuf, PathBuf)> {
    crate::onnx::write_with_card(dir, &stem(card), &to_onnx(net, card)?, card)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ckm::{CkmData, predict_unit, train};
    use crate::dataset::{DatasetConfig, generate};
    use crate::onnx::TractRunner;
    use planner::scenario::Scenario;

    #[test]
    fn exported_onnx_matches_the_burn_forward_pass() {
        let world = Scenario::paper().build().expect("world");
        let samples = generate(
            &world,
            &DatasetConfig {
                samples: 600,
                gus_per_flight: 2,
                ..DatasetConfig::default()
            },
            |_| {},
        )
        .expect("data");
        let spec = crate::dataset::feature_spec(&world);
        let fc = world.scenario.radio.carrier_hz;
        let data = CkmData::build(&world.site, &spec, &world.a2g, fc, &samples);
        let cfg = TrainConfig {
            max_epochs: 2,
            batch: 64,
            ..TrainConfig::default()
        };
        let models = Variant::ALL
            .map(|v| (v, Size::Paper))
            .into_iter()
            .chain([(Variant::Kd, Size::Compact)]);
        for (v, size) in models {
            // Two epochs move the BatchNorm running statistics away from (0, 1), so the fold is
            // exercised with real values.
            let m = train(v, size, &data, &data, &cfg, |_| {});
            let card = card(&m, &world, &samples, &cfg, None);
            let bytes = to_onnx(&m.net, &card).expect("export");
            let n = 50;
            let runner = TractRunner::new(&bytes, &[CKM_FEATURES, 1], n).expect("tract load");
            let prior: Vec<f32> = data.a2g_gain_db[..n].iter().map(|g| *g as f32).collect();
            let out = runner
                .run(&[&data.x[..n * CKM_FEATURES], &prior])
                .expect("tract run");
            let sub = CkmData {
                n,
                x: data.x[..n * CKM_FEATURES].to_vec(),
                a2g_gain_db: data.a2g_gain_db[..n].to_vec(),
                gain_db: data.gain_db[..n].to_vec(),
            };
            let burn = predict_unit(&m.net, &sub, &m.norm);
            let worst = out
                .iter()
                .zip(&burn)
                .map(|(o, b)| (m.norm.to_unit(f64::from(*o)) - b).abs())
                .fold(0.0, f64::max);
            assert!(
                worst <= 1e-5,
                "{v:?} {size:?}: worst |onnx − burn| = {worst} (normalised gain)"
            );
        }
    }
}
