//! The exported WGAN generators pass `onnx.checker` (full check) and onnxruntime agrees with
//! tract on them, for every mode and transform.

use anyhow::{Context, Result};

use models::dataset::{DatasetConfig, generate};
use models::onnx::TractRunner;
use models::wgan::export::{card, io, write};
use models::wgan::train::{KINDS, noise_for, train};
use models::wgan::{Mode, Transform, WganConfig};
use planner::scenario::Scenario;

#[test]
fn onnxruntime_accepts_every_generator_and_agrees_with_tract() -> Result<()> {
    let world = Scenario::paper().build()?;
    let real = generate(
        &world,
        &DatasetConfig {
            samples: 500,
            ..DatasetConfig::default()
        },
        |_| {},
    )?;
    let dir = tempfile::tempdir()?;
    for (mode, transform) in KINDS {
        let cfg = WganConfig::smoke(mode, transform);
        let model = train(&world, &real, &cfg, |_| {})?;
        let c = card(&model, &world, &real);
        let sub = dir
            .path()
            .join(format!("{}_{}", mode.name(), transform.name()));
        let (onnx, _) = write(&sub, &model, &c)?;
        let n = 16;
        // Inputs in the card's order: noise, then (conditional) features and distances of real
        // links.
        let (inputs, outputs) = io(&model.codec, cfg.noise_dim);
        let mut data: Vec<Vec<f32>> = vec![noise_for(3, n, cfg.noise_dim)];
        if mode == Mode::Conditional {
            let links: Vec<_> = real.iter().take(n).map(|s| (s.gu, s.uav)).collect();
            data.push(models::wgan::train::conditions(&world, &links));
            if transform == Transform::Physical {
                data.push(links.iter().map(|(g, u)| (u - g).norm() as f32).collect());
            }
        }
        let cols: Vec<usize> = inputs.iter().map(|t| t.shape[1] as usize).collect();
        let refs: Vec<&[f32]> = data.iter().map(Vec::as_slice).collect();
        let out = TractRunner::new(&std::fs::read(&onnx)?, &cols, n)
            .map_err(|e| anyhow::anyhow!("{e:#}"))?
            .run(&refs)
            .map_err(|e| anyhow::anyhow!("{e:#}"))?;
        let mut case_inputs = serde_json::Map::new();
        for (t, d) in inputs.iter().zip(&data) {
            case_inputs.insert(
                t.name.clone(),
                serde_json::json!({ "shape": [n, t.shape[1]], "data": d }),
            );
        }
        let o = &outputs[0];
        let case = serde_json::json!({
            "inputs": case_inputs,
            "outputs": { o.name.clone(): { "shape": [n, o.shape[1]], "data": out } },
            // Positions up to 1 km and gains near −100 dB in f32.
            "rtol": 1e-5,
            "atol": 1e-4,
        });
        let report = ckmpilot_e2e::onnx_interop(&onnx, &case, "case")
            .map_err(anyhow::Error::msg)
            .with_context(|| format!("{mode:?}/{transform:?}"))?;
        assert_eq!(report["check_model"], "ok");
    }
    Ok(())
}
