//! The deterministic policy as ONNX plus its card ([`planner::policy_card`]).
//!
//! Graph: `obs [batch, D]` → `(x − μ)·(σ² + ε)^−½` → Clip(±clip) → (Gemm → Tanh)ⁿ → Gemm → Tanh
//! → `action [batch, 4]` (with a set encoder, [`super::set_encoder`]'s nodes between the Clip
//! and the first Gemm): the observation normalisation and the squashing are inside, so the
//! onboard loader feeds the raw observation of [`planner::obs::build_observation`] and gets the
//! action in [−1, 1]^4 that [`planner::mission::map_action`] interprets.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, ensure};

use planner::env::EnvConfig;
use planner::mission::{ACTION_DIM, MissionParams};
use planner::obs::ObsSpec;
use planner::policy_card::{INPUT_OBS, OUTPUT_ACTION, ObsNorm, PolicyCard, PolicyProvenance};
use planner::scenario::World;

use super::config::PpoConfig;
use super::net::ActorCritic;
use super::normalize::{NORM_EPS, RunningMeanStd};
use crate::onnx::{Dim, GraphBuilder, encode, value_info};

/// What the card records about a finished run besides the network.
#[derive(Debug, Clone)]
pub struct RunInfo<'a> {
    pub world: &'a World,
    pub env: EnvConfig,
    pub ppo: &'a PpoConfig,
    /// `a2g` or `ckm:<file name>`.
    pub channel: String,
    pub global_steps: usize,
    pub updates: usize,
    pub train_time_s: f64,
    pub evaluation: Option<serde_json::Value>,
}

/// The card of `net` trained as `run` describes, with observation statistics `rms`.
pub fn card(net: &ActorCritic, rms: &RunningMeanStd, run: &RunInfo<'_>) -> PolicyCard {
    let mut card = PolicyCard::for_mission(
        &MissionParams::from_world(run.world),
        ObsSpec::with_target(run.env.max_gus, run.ppo.target),
        run.env.power_range_db,
        run.ppo.actions,
        run.channel.clone(),
        ObsNorm {
            mean: rms.mean.clone(),
            var: rms.var.clone(),
            eps: NORM_EPS,
            clip: run.ppo.obs_clip,
        },
        run.ppo.hidden.clone(),
        net.params(),
        PolicyProvenance {
            producer: format!("ckmpilot-train {}", env!("CARGO_PKG_VERSION")),
            seed: run.ppo.seed,
            scenario_sha256: planner::export::summary::scenario_hash(&run.world.scenario),
            global_steps: run.global_steps,
            updates: run.updates,
            train_time_s: run.train_time_s,
            ppo_config: serde_json::to_value(run.ppo).unwrap_or_default(),
        },
    );
    card.evaluation = run.evaluation.clone();
    card
}

/// ONNX bytes of the deterministic policy, with `card` embedded as metadata.
pub fn to_onnx(net: &ActorCritic, card: &PolicyCard) -> Result<Vec<u8>> {
    card.validate().context("the policy card")?;
    let dim = card.obs_spec.dim();
    let mut g = GraphBuilder::default();
    let offset: Vec<f32> = card.obs_norm.mean.iter().map(|m| *m as f32).collect();
    let scale: Vec<f32> = card
        .obs_norm
        .var
        .iter()
        .map(|v| (1.0 / (v + card.obs_norm.eps).sqrt()) as f32)
        .collect();
    let x = g.affine_columns(INPUT_OBS, &offset, &scale);
    let clip = card.obs_norm.clip as f32;
    let mut h = g.clip(&x, -clip, clip);
    if let Some(e) = &net.actor_encoder {
        h = e.to_onnx(&mut g, &h)?;
    }
    let layers = &net.actor.layers;
    for (k, l) in layers.iter().enumerate() {
        let [_, d_out] = l.weight.val().dims();
        let z = g.linear(&h, l)?;
        if k + 1 < layers.len() {
            h = g.tanh(&z);
        } else {
            ensure!(
                d_out == ACTION_DIM,
                "the policy head has {d_out} outputs, expected {ACTION_DIM}"
            );
            g.node_into("Tanh", &[&z], vec![], OUTPUT_ACTION);
        }
    }
    let card_json = serde_json::to_string(card)?;
    let model = g.finish(
        "ckmpilot_policy",
        vec![value_info(
            INPUT_OBS,
            &[Dim::Batch, Dim::Fixed(dim as i64)],
            "raw observation, planner::obs::ObsSpec layout (see the card's obs_names)",
        )],
        vec![value_info(
            OUTPUT_ACTION,
            &[Dim::Batch, Dim::Fixed(ACTION_DIM as i64)],
            "speed, heading, pitch, tx_power in [−1, 1] (planner::mission::map_action)",
        )],
        "ckmpilot PPO policy: deterministic action from the mission observation",
        &[
            (planner::model_card::CARD_METADATA_KEY, card_json),
            (
                "ckmpilot.obs_spec_version",
                card.obs_spec.version.to_string(),
            ),
        ],
    );
    Ok(encode(&model))
}

/// Writes `<stem>.onnx` and `<stem>.json` into `dir`.
pub fn write(
    dir: &Path,
    stem: &str,
    net: &ActorCritic,
    card: &PolicyCard,
) -> Result<(PathBuf, PathBuf)> {
    crate::onnx::write_with_card(dir, stem, &to_onnx(net, card)?, card)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::onnx::TractRunner;
    use burn::prelude::*;
    use planner::obs::ObsSpec;
    use planner::scenario::Scenario;
    use rand::{Rng, SeedableRng, rngs::StdRng};

    /// Exports `net` with statistics `rms`, runs `n` observations `obs` through tract and
    /// through burn, and checks they agree within 1e-5 and are spread out (not all near 0 or
    /// saturated, so the check has teeth).
    fn export_matches_burn(net: &ActorCritic, rms: &RunningMeanStd, obs: &[f32], n: usize) {
        let world = Scenario::paper().build().expect("world");
        let env = EnvConfig::default();
        let dim = rms.dim();
        let ppo = PpoConfig::default();
        let run = RunInfo {
            world: &world,
            env,
            ppo: &ppo,
            channel: "a2g".into(),
            global_steps: 0,
            updates: 0,
            train_time_s: 0.0,
            evaluation: None,
        };
        let card = card(net, rms, &run);
        let bytes = to_onnx(net, &card).expect("export");
        let runner = TractRunner::new(&bytes, &[dim], n).expect("tract");
        let onnx = runner.run(&[obs]).expect("run");
        let mut norm = obs.to_vec();
        for row in norm.chunks_mut(dim) {
            rms.normalize(row, ppo.obs_clip);
        }
        let x = Tensor::<2>::from_data(TensorData::new(norm, [n, dim]), &Device::flex());
        let burn = net
            .mean(x)
            .into_data()
            .as_slice::<f32>()
            .expect("f32")
            .to_vec();
        assert_eq!(onnx.len(), burn.len());
        let worst = onnx
            .iter()
            .zip(&burn)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst <= 1e-5, "worst |onnx − burn| = {worst}");
        let spread = burn
            .iter()
            .filter(|a| a.abs() > 0.05 && a.abs() < 0.95)
            .count();
        assert!(spread > burn.len() / 4, "{burn:?}");
    }

    /// Larger head weights, so the check is not near zero.
    fn louder(mut net: ActorCritic) -> ActorCritic {
        let last = net.actor.layers.len() - 1;
        net.actor.layers[last].weight = net.actor.layers[last]
            .weight
            .clone()
            .map(|w| w.mul_scalar(100.0));
        net
    }

    #[test]
    fn exported_policy_matches_the_burn_forward_pass() {
        let dim = ObsSpec::new(EnvConfig::default().max_gus).dim();
        let device = Device::flex();
        let net = crate::seeded::seeded(&device, 5, || {
            ActorCritic::new(dim, &[32, 32], 0.0, &device)
        });
        // Non-trivial statistics.
        let mut rng = StdRng::seed_from_u64(3);
        let mut rms = RunningMeanStd::new(dim);
        let rows: Vec<f32> = (0..64 * dim).map(|_| rng.random_range(-2.0..3.0)).collect();
        rms.update(&rows);
        let n = 20;
        let obs: Vec<f32> = (0..n * dim).map(|_| rng.random_range(-3.0..4.0)).collect();
        export_matches_burn(&louder(net), &rms, &obs, n);
    }

    #[test]
    fn exported_set_encoder_policy_matches_the_burn_forward_pass() {
        use crate::ppo::set_encoder::{SlotLayout, tied_statistics};
        let dim = ObsSpec::new(EnvConfig::default().max_gus).dim();
        let layout = SlotLayout::for_obs_dim(dim).expect("the mission layout");
        let device = Device::flex();
        let net = crate::seeded::seeded(&device, 6, || {
            ActorCritic::with_set_encoder(layout, &[16, 16], &[32, 32], 0.0, &device)
        });
        let mut rng = StdRng::seed_from_u64(4);
        let n = 24;
        // Random features, masks 0/1 with row r holding r % 17 present GUs (0 to 16).
        let mut obs: Vec<f32> = (0..n * dim).map(|_| rng.random_range(-3.0..4.0)).collect();
        for (r, row) in obs.chunks_mut(dim).enumerate() {
            for i in 0..layout.slots {
                row[layout.head + i * layout.block + layout.mask] = f32::from(u8::from(i < r % 17));
            }
        }
        let mut rms = RunningMeanStd::new(dim);
        rms.update(&obs);
        let rms = tied_statistics(&rms, &layout);
        export_matches_burn(&louder(net), &rms, &obs, n);
    }
}
