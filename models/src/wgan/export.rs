//! A trained generator as ONNX with its card, and generation through tract.
//!
//! The graph holds the whole decoding, so a user needs only noise (and, for a conditional
//! generator, the links' shared CKM features and distances):
//! - **joint**: `noise [batch, noise_dim]` → `samples [batch, 7]`: UAV x, y, z, GU x, y, z (m,
//!   ENU) and the gain (dB), in the order of [`crate::quality::COLUMNS`];
//! - **conditional**: `noise [batch, noise_dim]`, `features [batch, 26]` (and, for the physical
//!   transform, `distance_m [batch, 1]`) → `gain_db [batch, 1]`.
//!
//! The noise is N(0, 1), drawn by the caller (`generate` draws it from `--seed`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail, ensure};
use serde::{Deserialize, Serialize};

use planner::a2g::{MIN_LINK_DISTANCE_M, fspl_db};
use planner::features::{CKM_FEATURE_VERSION, CKM_FEATURES};
use planner::model_card::{CARD_METADATA_KEY, TensorSpec};
use planner::scenario::World;

use super::codec::{Codec, Mode, POSITIONS, Transform};
use super::train::{TrainedWgan, WganConfig};
use crate::onnx::{Dim, GraphBuilder, encode, value_info};

pub const WGAN_CARD_FORMAT: &str = "ckmpilot-wgan";
pub const WGAN_CARD_VERSION: u32 = 1;
pub const INPUT_NOISE: &str = "noise";
pub const INPUT_FEATURES: &str = "features";
pub const INPUT_DISTANCE: &str = "distance_m";
pub const OUTPUT_SAMPLES: &str = "samples";
pub const OUTPUT_GAIN: &str = "gain_db";

/// The generator's card.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WganCard {
    pub format: String,
    pub card_version: u32,
    pub mode: Mode,
    pub noise_dim: usize,
    pub inputs: Vec<TensorSpec>,
    pub outputs: Vec<TensorSpec>,
    /// Layout version of the features a conditional generator takes.
    pub feature_version: u32,
    pub codec: Codec,
    pub settings: WganConfig,
    pub producer: String,
    pub scenario: String,
    pub scenario_sha256: String,
    /// SHA-256 of the real samples it learned from (`dataset::samples_hash`).
    pub data_sha256: String,
    /// Real links it learned from (the data budget).
    pub n_real: usize,
    pub epochs: usize,
    pub train_time_s: f64,
    /// The quality report of its samples against the real data, when measured.
    pub quality: Option<serde_json::Value>,
}

fn spec(name: &str, cols: i64, units: &str) -> TensorSpec {
    TensorSpec {
        name: name.into(),
        shape: vec![-1, cols],
        dtype: "float32".into(),
        units: units.into(),
    }
}

/// The interface of a generator: its inputs and outputs.
pub fn io(codec: &Codec, noise_dim: usize) -> (Vec<TensorSpec>, Vec<TensorSpec>) {
    let mut inputs = vec![spec(INPUT_NOISE, noise_dim as i64, "N(0, 1)")];
    match codec.mode {
        Mode::Joint => (
            inputs,
            vec![spec(
                OUTPUT_SAMPLES,
                7,
                "uav_x_m, uav_y_m, uav_z_m, gu_x_m, gu_y_m, gu_z_m (ENU), gain_db",
            )],
        ),
        Mode::Conditional => {
            inputs.push(spec(
                INPUT_FEATURES,
                CKM_FEATURES as i64,
                "planner::features",
            ));
            if codec.transform == Transform::Physical {
                inputs.push(spec(INPUT_DISTANCE, 1, "m"));
            }
            (inputs, vec![spec(OUTPUT_GAIN, 1, "dB")])
        }
    }
}

/// The card of `model` learned from `real` on `world`.
pub fn card(model: &TrainedWgan, world: &World, real: &[crate::dataset::Sample]) -> WganCard {
    let (inputs, outputs) = io(&model.codec, model.cfg.noise_dim);
    WganCard {
        format: WGAN_CARD_FORMAT.into(),
        card_version: WGAN_CARD_VERSION,
        mode: model.codec.mode,
        noise_dim: model.cfg.noise_dim,
        inputs,
        outputs,
        feature_version: CKM_FEATURE_VERSION,
        codec: model.codec.clone(),
        settings: model.cfg.clone(),
        producer: format!("ckmpilot-train {}", env!("CARGO_PKG_VERSION")),
        scenario: world.scenario.name.clone(),
        scenario_sha256: planner::export::summary::scenario_hash(&world.scenario),
        data_sha256: crate::dataset::samples_hash(real),
        n_real: real.len(),
        epochs: model.curve.len(),
        train_time_s: model.train_time_s,
        quality: None,
    }
}

/// `−(e + FSPL(d))` for excess loss `e` and distance `d` (`[batch, 1]` each).
fn gain_from_excess(g: &mut GraphBuilder, excess: &str, distance: &str, carrier_hz: f64) -> String {
    let floor = g.constant_f32("min_distance", &[1], &[MIN_LINK_DISTANCE_M as f32]);
    let d = g.node("Max", &[distance, &floor], vec![]);
    let ln = g.node("Log", &[&d], vec![]);
    // FSPL(d) = (20/ln 10)·ln d + FSPL(1 m).
    let fspl = g.scale_shift(
        &ln,
        20.0 / std::f64::consts::LN_10,
        fspl_db(carrier_hz, 1.0),
    );
    let total = g.add(excess, &fspl);
    g.node("Neg", &[&total], vec![])
}

/// The ONNX bytes of `model` with `card` embedded.
pub fn to_onnx(model: &TrainedWgan, card: &WganCard) -> Result<Vec<u8>> {
    let codec = &model.codec;
    let mut g = GraphBuilder::default();
    let input = match codec.mode {
        Mode::Joint => INPUT_NOISE.to_string(),
        Mode::Conditional => g.concat_columns(&[INPUT_NOISE, INPUT_FEATURES]),
    };
    let layers = &model.generator.mlp.layers;
    let mut h = input;
    for (k, l) in layers.iter().enumerate() {
        h = g.linear(&h, l)?;
        if k + 1 < layers.len() {
            h = g.relu(&h);
        }
    }
    let tanh = codec.tanh_outputs();
    let mut out_cols: Vec<String> = (0..codec.out_dim())
        .map(|j| {
            let c = g.columns(&h, j as i64, j as i64 + 1);
            if tanh[j] { g.tanh(&c) } else { c }
        })
        .collect();
    let value = out_cols.pop().context("the generator has no output")?;
    let value = g.scale_shift(&value, codec.value_scale, codec.value_offset);
    let (inputs, outputs) = io(codec, model.cfg.noise_dim);
    let dims = |t: &TensorSpec| -> Vec<Dim> {
        t.shape
            .iter()
            .map(|&d| if d < 0 { Dim::Batch } else { Dim::Fixed(d) })
            .collect()
    };
    match codec.mode {
        Mode::Joint => {
            let mut free = out_cols.into_iter();
            let mut pos: Vec<String> = vec![];
            for k in 0..POSITIONS {
                let col = match codec.fixed[k] {
                    // A batch-shaped constant column: 0·(first output) + value.
                    Some(v) => {
                        let first = g.columns(&h, 0, 1);
                        g.scale_shift(&first, 0.0, v)
                    }
                    None => {
                        let m = free.next().context("fewer outputs than free columns")?;
                        let (lo, hi) = (codec.lo[k], codec.hi[k]);
                        g.scale_shift(&m, (hi - lo) / 2.0, (hi + lo) / 2.0)
                    }
                };
                pos.push(col);
            }
            let gain = match codec.transform {
                Transform::MinMax => value,
                Transform::Physical => {
                    let mut sq = vec![];
                    for k in 0..3 {
                        let d = g.node("Sub", &[&pos[k], &pos[k + 3]], vec![]);
                        sq.push(g.node("Mul", &[&d, &d], vec![]));
                    }
                    let s = g.add(&sq[0], &sq[1]);
                    let s = g.add(&s, &sq[2]);
                    let dist = g.node("Sqrt", &[&s], vec![]);
                    gain_from_excess(&mut g, &value, &dist, codec.carrier_hz)
                }
            };
            let mut parts: Vec<&str> = pos.iter().map(String::as_str).collect();
            parts.push(&gain);
            g.node_into(
                "Concat",
                &parts,
                vec![crate::onnx::attr_int("axis", 1)],
                OUTPUT_SAMPLES,
            );
        }
        Mode::Conditional => {
            let gain = match codec.transform {
                Transform::MinMax => value,
                Transform::Physical => {
                    gain_from_excess(&mut g, &value, INPUT_DISTANCE, codec.carrier_hz)
                }
            };
            g.node_into("Identity", &[&gain], vec![], OUTPUT_GAIN);
        }
    }
    let card_json = serde_json::to_string(card)?;
    let model_pb = g.finish(
        "ckmpilot_wgan_generator",
        inputs
            .iter()
            .map(|t| value_info(&t.name, &dims(t), &t.units))
            .collect(),
        outputs
            .iter()
            .map(|t| value_info(&t.name, &dims(t), &t.units))
            .collect(),
        "ckmpilot WGAN generator of channel samples",
        &[(CARD_METADATA_KEY, card_json)],
    );
    Ok(encode(&model_pb))
}

/// Writes `generator.onnx` and `generator.json` into `dir`.
pub fn write(dir: &Path, model: &TrainedWgan, card: &WganCard) -> Result<(PathBuf, PathBuf)> {
    let bytes = to_onnx(model, card)?;
    crate::onnx::write_with_card(dir, "generator", &bytes, card)
}

/// A generator read back: the card and a tract plan for batches of `batch`.
#[derive(Debug)]
pub struct OnnxGenerator {
    pub card: WganCard,
    runner: crate::onnx::TractRunner,
    batch: usize,
}

/// Rows per tract call in [`OnnxGenerator`].
pub const GENERATE_BATCH: usize = 1024;

impl OnnxGenerator {
    /// Reads `path` and its card; refuses a card of another format or version, or a graph whose
    /// inputs differ from the card's.
    pub fn load(path: &Path) -> Result<Self> {
        let (_, value): (_, serde_json::Value) = inference::model_file::read(path)
            .with_context(|| format!("reading {}", path.display()))?;
        let format = value
            .get("format")
            .and_then(|f| f.as_str())
            .unwrap_or("none");
        let version = value
            .get("card_version")
            .and_then(serde_json::Value::as_u64);
        let shown = version.map_or_else(|| "none".to_string(), |v| v.to_string());
        ensure!(
            format == WGAN_CARD_FORMAT && version == Some(u64::from(WGAN_CARD_VERSION)),
            "{}: its card is of format `{format}` (card version {shown}), not a WGAN generator's \
             (`{WGAN_CARD_FORMAT}` card version {WGAN_CARD_VERSION})",
            path.display(),
        );
        let card: WganCard = serde_json::from_value(value)
            .with_context(|| format!("{}: the generator's card", path.display()))?;
        let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        let cols: Vec<usize> = card.inputs.iter().map(|t| t.shape[1] as usize).collect();
        let runner = crate::onnx::TractRunner::new(&bytes, &cols, GENERATE_BATCH)
            .map_err(|e| anyhow::anyhow!("{}: tract: {e:#}", path.display()))?;
        Ok(OnnxGenerator {
            card,
            runner,
            batch: GENERATE_BATCH,
        })
    }

    /// Runs the graph on `n` rows of each input (row-major, in the card's input order); returns
    /// the output, `n × out_cols`.
    pub fn run(&self, inputs: &[&[f32]], n: usize) -> Result<Vec<f32>> {
        let cols: Vec<usize> = self
            .card
            .inputs
            .iter()
            .map(|t| t.shape[1] as usize)
            .collect();
        if inputs.len() != cols.len() {
            bail!(
                "{} inputs given, the generator takes {}",
                inputs.len(),
                cols.len()
            );
        }
        let mut out = vec![];
        let mut start = 0;
        while start < n {
            let rows = (n - start).min(self.batch);
            let padded: Vec<Vec<f32>> = inputs
                .iter()
                .zip(&cols)
                .map(|(x, &c)| {
                    let mut v = x[start * c..(start + rows) * c].to_vec();
                    v.resize(self.batch * c, 0.0);
                    v
                })
                .collect();
            let refs: Vec<&[f32]> = padded.iter().map(Vec::as_slice).collect();
            let y = self
                .runner
                .run(&refs)
                .map_err(|e| anyhow::anyhow!("tract: {e:#}"))?;
            let width = y.len() / self.batch;
            out.extend_from_slice(&y[..rows * width]);
            start += rows;
        }
        Ok(out)
    }
}

/// `n` samples of a generator read from ONNX, from `seed`. A conditional generator fills in the
/// links of new measurement flights over `world` (as `dataset` flies them) and needs the world
/// its card names.
pub fn generate(
    generator: &OnnxGenerator,
    world: &World,
    n: usize,
    seed: u64,
) -> Result<Vec<crate::dataset::Sample>> {
    use crate::dataset::{Sample, Split};
    let card = &generator.card;
    let z = super::train::noise_for(seed, n, card.noise_dim);
    match card.mode {
        Mode::Joint => {
            let y = generator.run(&[&z], n)?;
            Ok(y.chunks(7)
                .map(|r| {
                    let v: Vec<f64> = r.iter().map(|x| f64::from(*x)).collect();
                    Sample {
                        uav: nalgebra::Vector3::new(v[0], v[1], v[2]),
                        gu: nalgebra::Vector3::new(v[3], v[4], v[5]),
                        gain_db: v[6],
                        group: super::codec::SYNTHETIC_GROUP,
                        split: Split::Train,
                    }
                })
                .collect())
        }
        Mode::Conditional => {
            let hash = planner::export::summary::scenario_hash(&world.scenario);
            ensure!(
                hash == card.scenario_sha256,
                "the generator was trained on scenario `{}` (SHA-256 {}), not on `{}` ({hash}): \
                 pass its scenario with --scenario",
                card.scenario,
                card.scenario_sha256,
                world.scenario.name
            );
            let links = crate::dataset::flight_links(
                world,
                &crate::dataset::DatasetConfig::default(),
                n,
                seed,
            )?;
            let features = super::train::conditions(world, &links);
            let dist: Vec<f32> = links
                .iter()
                .map(|(gu, uav)| (uav - gu).norm() as f32)
                .collect();
            let y = if card.codec.transform == Transform::Physical {
                generator.run(&[&z, &features, &dist], n)?
            } else {
                generator.run(&[&z, &features], n)?
            };
            Ok(links
                .iter()
                .zip(y)
                .map(|((gu, uav), g)| Sample {
                    gu: *gu,
                    uav: *uav,
                    gain_db: f64::from(g),
                    group: super::codec::SYNTHETIC_GROUP,
                    split: Split::Train,
                })
                .collect())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::{DatasetConfig, generate as measure};
    use crate::wgan::train::{sample_conditional, sample_joint, train};
    use planner::scenario::Scenario;

    #[test]
    fn the_onnx_generator_matches_burn_for_every_mode_and_transform() -> Result<()> {
        let world = Scenario::paper().build()?;
        let real = measure(
            &world,
            &DatasetConfig {
                samples: 600,
                ..DatasetConfig::default()
            },
            |_| {},
        )?;
        let dir = tempfile::tempdir()?;
        for (mode, transform) in crate::wgan::train::KINDS {
            let model = train(&world, &real, &WganConfig::smoke(mode, transform), |_| {})?;
            let c = card(&model, &world, &real);
            let (onnx, _) = write(dir.path(), &model, &c)?;
            let g = OnnxGenerator::load(&onnx)?;
            assert_eq!(g.card, c);
            let n = 1500; // more than one tract batch
            let from_onnx = generate(&g, &world, n, 5)?;
            let from_burn = match mode {
                Mode::Joint => sample_joint(&model, n, 5),
                Mode::Conditional => {
                    let links: Vec<_> = from_onnx.iter().map(|s| (s.gu, s.uav)).collect();
                    sample_conditional(&model, &world, &links, 5)
                }
            };
            assert_eq!(from_onnx.len(), n);
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-5 * b.abs().max(1.0);
            for (a, b) in from_onnx.iter().zip(&from_burn) {
                let (ra, rb) = (crate::quality::row(a), crate::quality::row(b));
                for (x, y) in ra.iter().zip(&rb) {
                    assert!(close(*x, *y), "{mode:?}/{transform:?}: {ra:?} vs {rb:?}");
                }
            }
            if transform == Transform::Physical && mode == Mode::Joint {
                // tanh keeps every generated position inside its box.
                assert_eq!(model.codec.outside_box_fraction(&world, &from_onnx), 0.0);
            }
        }
        Ok(())
    }

    #[test]
    fn a_card_of_another_format_is_refused() -> Result<()> {
        let dir = tempfile::tempdir()?;
        let p = dir.path().join("ckm.onnx");
        std::fs::copy(
            concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/pretrained/ckm_kd_compact.onnx"
            ),
            &p,
        )?;
        let e = format!(
            "{:#}",
            OnnxGenerator::load(&p).expect_err("not a generator")
        );
        assert!(e.contains("ckm.onnx"), "{e}");
        Ok(())
    }
}
