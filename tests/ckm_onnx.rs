//! Exported CKMs across crates: the exporter (models, burn) → the file → the onboard loader
//! (agent, tract) and onnxruntime (Python).

use std::path::Path;

use anyhow::{Context, Result, ensure};
use nalgebra::Vector3;

use agent::ckm::{CkmError, CkmModel};
use models::ckm::{CkmData, TrainConfig, TrainedCkm, Variant, predict_unit, train};
use models::dataset::{DatasetConfig, Sample, generate};
use models::onnx::{Dim, GraphBuilder, TractRunner, encode, value_info};
use planner::channel::ChannelModel;
use planner::features::{CKM_FEATURES, FeatureSpec};
use planner::model_card::{
    CARD_METADATA_KEY, CkmCard, INPUT_A2G_GAIN, INPUT_FEATURES, OUTPUT_GAIN,
};
use planner::scenario::{Scenario, World};

struct Trained {
    world: World,
    data: CkmData,
    model: TrainedCkm,
    card: CkmCard,
}

fn trained(v: Variant) -> Result<Trained> {
    let world = Scenario::paper().build()?;
    let samples: Vec<Sample> = generate(
        &world,
        &DatasetConfig {
            samples: 500,
            gus_per_flight: 2,
            ..DatasetConfig::default()
        },
        |_| {},
    )?;
    let spec = models::dataset::feature_spec(&world);
    let fc = world.scenario.radio.carrier_hz;
    let data = CkmData::build(&world.site, &spec, &world.a2g, fc, &samples);
    let cfg = TrainConfig {
        max_epochs: 2,
        batch: 64,
        ..TrainConfig::default()
    };
    let model = train(v, models::ckm::Size::Paper, &data, &data, &cfg, |_| {});
    let card = models::ckm_export::card(&model, &world, &samples, &cfg, None);
    Ok(Trained {
        world,
        data,
        model,
        card,
    })
}

fn spec(world: &World) -> FeatureSpec {
    models::dataset::feature_spec(world)
}

#[test]
fn the_agent_loader_reproduces_the_burn_network_for_any_gu_count() -> Result<()> {
    let dir = tempfile::tempdir()?;
    for v in Variant::ALL {
        let t = trained(v)?;
        let (onnx, json) = models::ckm_export::write(dir.path(), &t.model.net, &t.card)?;
        ensure!(json.exists());
        // Batch 15 (the paper's GU count); 40 GUs run as 15 + 15 + 10 (padded).
        let ckm = CkmModel::load(&onnx, t.world.site.clone(), &spec(&t.world), 15)?;
        assert_eq!(ckm.card(), &t.card);
        let first: Vec<Vector3<f64>> = (0..40)
            .map(|k| Vector3::new(25.0 * k as f64, 990.0 - 23.0 * k as f64, 1.5))
            .collect();
        // The loader keeps each GU's surroundings between calls: a second call over other GUs
        // (fewer, reordered, one moved) from another position must not reuse the first's.
        let mut second: Vec<Vector3<f64>> = first.iter().rev().skip(3).copied().collect();
        second[5].x += 40.0;
        // A third call over the second's GUs from elsewhere reuses what the second computed.
        for (uav, gus) in [
            (Vector3::new(420.0, 610.0, 180.0), &first),
            (Vector3::new(700.0, 150.0, 120.0), &second),
            (Vector3::new(90.0, 880.0, 240.0), &second),
        ] {
            let mut loss = vec![0.0; gus.len()];
            ckm.loss_db_batch(&uav, gus, &mut loss);

            let samples: Vec<Sample> = gus
                .iter()
                .map(|gu| Sample {
                    gu: *gu,
                    uav,
                    gain_db: 0.0,
                    group: 0,
                    split: models::dataset::Split::Test,
                })
                .collect();
            let fc = t.world.scenario.radio.carrier_hz;
            let d = CkmData::build(&t.world.site, &spec(&t.world), &t.world.a2g, fc, &samples);
            let burn = predict_unit(&t.model.net, &d, &t.model.norm);
            for (k, (l, b)) in loss.iter().zip(&burn).enumerate() {
                let diff = (t.model.norm.to_unit(-l) - b).abs();
                ensure!(
                    diff <= 1e-5,
                    "{v:?} GU {k} of {}: loader {l} dB vs burn, |Δ| = {diff} (normalised)",
                    gus.len()
                );
            }
        }
    }
    Ok(())
}

#[test]
fn onnxruntime_accepts_the_graph_and_agrees_with_tract() -> Result<()> {
    let dir = tempfile::tempdir()?;
    for v in Variant::ALL {
        let t = trained(v)?;
        let (onnx, _) = models::ckm_export::write(dir.path(), &t.model.net, &t.card)?;
        let n = 32;
        let x = &t.data.x[..n * CKM_FEATURES];
        let prior: Vec<f32> = t.data.a2g_gain_db[..n].iter().map(|g| *g as f32).collect();
        let bytes = std::fs::read(&onnx)?;
        let out = TractRunner::new(&bytes, &[CKM_FEATURES, 1], n)
            .map_err(|e| anyhow::anyhow!("{e:#}"))?
            .run(&[x, &prior])
            .map_err(|e| anyhow::anyhow!("{e:#}"))?;
        let case = serde_json::json!({
            "inputs": {
                INPUT_FEATURES: { "shape": [n, CKM_FEATURES], "data": x },
                INPUT_A2G_GAIN: { "shape": [n, 1], "data": prior },
            },
            "outputs": { OUTPUT_GAIN: { "shape": [n, 1], "data": out } },
            // dB-valued outputs near −100: f32 summation order alone moves the last bits.
            "rtol": 1e-5,
            "atol": 1e-5,
        });
        let report = ckmpilot_e2e::onnx_interop(&onnx, &case, &format!("case_{}", v.name()))
            .map_err(anyhow::Error::msg)
            .with_context(|| format!("{v:?}"))?;
        assert_eq!(report["check_model"], "ok");
        assert!(
            report["metadata_keys"]
                .as_array()
                .is_some_and(|k| k.iter().any(|k| k == CARD_METADATA_KEY))
        );
    }
    Ok(())
}

fn load_err(path: &Path, t: &Trained) -> CkmError {
    match CkmModel::load(path, t.world.site.clone(), &spec(&t.world), 15) {
        Ok(_) => panic!("{} loaded", path.display()),
        Err(e) => e,
    }
}

/// A graph with the CKM's names but `cols` feature columns (output = the prior).
fn graph_with_feature_columns(cols: i64, card: Option<&CkmCard>) -> Result<Vec<u8>> {
    graph_scaling_the_prior(cols, 1.0, card)
}

/// A graph with the CKM's names and `cols` feature columns whose output is `scale` × the prior.
fn graph_scaling_the_prior(cols: i64, scale: f32, card: Option<&CkmCard>) -> Result<Vec<u8>> {
    let mut g = GraphBuilder::default();
    g.affine_out(INPUT_A2G_GAIN, scale, 0.0, OUTPUT_GAIN);
    let meta: Vec<(&str, String)> = match card {
        Some(c) => vec![(CARD_METADATA_KEY, serde_json::to_string(c)?)],
        None => vec![],
    };
    Ok(encode(&g.finish(
        "wrong",
        vec![
            value_info(INPUT_FEATURES, &[Dim::Batch, Dim::Fixed(cols)], ""),
            value_info(INPUT_A2G_GAIN, &[Dim::Batch, Dim::Fixed(1)], ""),
        ],
        vec![value_info(OUTPUT_GAIN, &[Dim::Batch, Dim::Fixed(1)], "")],
        "",
        &meta,
    )))
}

#[test]
fn bad_model_files_are_rejected_with_a_message_naming_the_problem() -> Result<()> {
    let t = trained(Variant::Kd)?;
    let dir = tempfile::tempdir()?;
    let (onnx, json) = models::ckm_export::write(dir.path(), &t.model.net, &t.card)?;
    let msg = |e: CkmError| e.to_string();

    let missing = dir.path().join("nope.onnx");
    let e = msg(load_err(&missing, &t));
    assert!(e.contains("nope.onnx") && e.contains("No such file"), "{e}");

    let bytes = std::fs::read(&onnx)?;
    let corrupt = dir.path().join("corrupt.onnx");
    std::fs::write(&corrupt, &bytes[..bytes.len() / 3])?;
    let e = msg(load_err(&corrupt, &t));
    assert!(e.contains("corrupt.onnx: not a readable ONNX model"), "{e}");
    std::fs::write(&corrupt, b"definitely not protobuf \xff\xfe")?;
    let e = msg(load_err(&corrupt, &t));
    assert!(e.contains("not a readable ONNX model"), "{e}");

    let wrong = dir.path().join("wrong.onnx");
    std::fs::write(&wrong, graph_with_feature_columns(25, Some(&t.card))?)?;
    let e = msg(load_err(&wrong, &t));
    assert!(
        e.contains("input `features` shape: expected [batch, 26], found [batch, 25]"),
        "{e}"
    );

    // A model that predicts NaN is refused at load (issue 14: it used to plan, and exit 0).
    let nan = dir.path().join("nan.onnx");
    std::fs::write(&nan, graph_scaling_the_prior(26, f32::NAN, Some(&t.card))?)?;
    let e = msg(load_err(&nan, &t));
    assert!(
        e.contains("nan.onnx") && e.contains("non-finite gain"),
        "{e}"
    );

    let bare = dir.path().join("bare.onnx");
    std::fs::write(&bare, graph_with_feature_columns(26, None)?)?;
    let e = msg(load_err(&bare, &t));
    assert!(
        e.contains("no model card") && e.contains("bare.json"),
        "{e}"
    );

    // The JSON beside the model disagrees with the copy inside it.
    let mut other = t.card.clone();
    other.gain_max_db += 1.0;
    std::fs::write(&json, serde_json::to_string(&other)?)?;
    let e = msg(load_err(&onnx, &t));
    assert!(e.contains("differs from the card inside"), "{e}");
    std::fs::write(&json, "{ not json")?;
    let e = msg(load_err(&onnx, &t));
    assert!(e.contains("ckm_kd.json: model card"), "{e}");
    std::fs::write(&json, serde_json::to_string(&t.card)?)?;

    // The right file for the wrong scene.
    let small = FeatureSpec::new(
        800.0,
        t.card.feature_spec.h_min_m,
        t.card.feature_spec.h_max_m,
    );
    let e = CkmModel::load(&onnx, t.world.site.clone(), &small, 15)
        .err()
        .map(msg)
        .unwrap_or_default();
    assert!(e.contains("size_m = 1000") && e.contains("800"), "{e}");

    // And the good one loads.
    let ok = CkmModel::load(&onnx, t.world.site.clone(), &spec(&t.world), 15)?;
    assert_eq!(ok.name(), "ckm-kd");
    Ok(())
}
