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
use planner::policy_actions::PolicyActions;
use planner::policy_card::{INPUT_OBS, OUTPUT_ACTION, ObsNorm, PolicyCard, PolicyProvenance};
use planner::scenario::World;

use super::config::PpoConfig;
use super::net::ActorCritic;
use super::normalize::{NORM_EPS, RunningMeanStd};
use crate::onnx::{Dim, GraphBuilder, encode, value_info};
use tract_onnx::pb;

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

/// `onnx` (an exported policy) with the card in its metadata replaced by `card`, the graph and
/// its weights untouched: for the rules a fixed rule applies in flight and the network never
/// sees (the early return, [`planner::policy_actions::PolicyActions::early_return_margin_db`]).
pub fn with_card(onnx: &[u8], card: &PolicyCard) -> Result<Vec<u8>> {
    use prost::Message as _;
    let mut model = pb::ModelProto::decode(onnx).context("decoding the ONNX model")?;
    let key = planner::model_card::CARD_METADATA_KEY;
    let entry = model
        .metadata_props
        .iter_mut()
        .find(|e| e.key == key)
        .with_context(|| {
            format!("no {key:?} entry in the model's metadata: not a ckmpilot policy")
        })?;
    entry.value = serde_json::to_string(card)?;
    Ok(encode(&model))
}

/// The early return's margin the shipped ckm-PPO policies are flown with (set after training:
/// `scripts/pretrain-policy.sh`'s `ckm_margin_db`, and `reproduce --retrain`; chosen on tuning
/// layouts, `models/pretrained/early_return_experiment.md`).
pub const SHIPPED_CKM_EARLY_RETURN_MARGIN_DB: f64 = 9.0;

/// A copy of the policy `onnx` into `out` (and its card beside it) flown with the early return
/// at `margin_db` (`None`: off), the network unchanged (`set_flight_rules`).
pub fn set_early_return(onnx: &Path, margin_db: Option<f64>, out: &Path) -> Result<PolicyCard> {
    set_flight_rules(onnx, out, "the new early return", |a| {
        a.early_return_margin_db = margin_db;
    })
}

/// A copy of the policy `onnx` into `out` (and its card beside it) flown with the stall guard
/// after `after_s` slow (`None`: no guard) and `wander_s` wandering (`None`: not counted), the
/// network unchanged (`set_flight_rules`).
pub fn set_stall_guard(
    onnx: &Path,
    after_s: Option<f64>,
    wander_s: Option<f64>,
    out: &Path,
) -> Result<PolicyCard> {
    set_flight_rules(onnx, out, "the new stall guard", |a| {
        a.stall_rescue_s = after_s;
        a.stall_wander_s = wander_s;
    })
}

/// A copy of the policy `onnx` into `out` (and its card beside it) flown under the rules
/// `edit` makes of its card's [`PolicyActions`] (`what`: the edit, for the error), the network
/// unchanged. The card's held-out evaluation, made under the old rules, is dropped; its
/// provenance still records how the policy was trained. Returns the new card.
fn set_flight_rules(
    onnx: &Path,
    out: &Path,
    what: &str,
    edit: impl FnOnce(&mut PolicyActions),
) -> Result<PolicyCard> {
    // The file the loader would read (a relative path may be found elsewhere), for the card and
    // the bytes alike.
    let onnx = &inference::model_file::locate(onnx)?;
    let (_, mut card): (_, PolicyCard) =
        inference::model_file::read(onnx).with_context(|| format!("reading {}", onnx.display()))?;
    // Checked once, after the edit: a card whose only fault is the edited rule can be mended.
    edit(&mut card.actions);
    card.evaluation = None;
    card.validate()
        .with_context(|| format!("{}: the card with {what}", onnx.display()))?;
    let bytes = std::fs::read(onnx).with_context(|| format!("reading {}", onnx.display()))?;
    let stem = out
        .file_stem()
        .and_then(|s| s.to_str())
        .filter(|_| out.extension().is_some_and(|e| e == "onnx"))
        .with_context(|| format!("{}: expected an output path ending in .onnx", out.display()))?;
    let dir = out.parent().unwrap_or(Path::new(""));
    crate::onnx::write_with_card(dir, stem, &with_card(&bytes, &card)?, &card)?;
    Ok(card)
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
        let norm = rms.normalized_rows(obs, ppo.obs_clip);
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

    /// The early return set after training: the copy computes exactly what the original does,
    /// its two cards agree and carry the margin, the provenance is kept and the old evaluation
    /// dropped; a bad margin or output path is refused, naming it.
    #[test]
    fn setting_the_early_return_changes_the_card_and_nothing_else() {
        let shipped = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("..")
            .join(inference::policy::SEED1_POLICY);
        let dir = tempfile::tempdir().expect("tempdir");
        let out = dir.path().join("flight.onnx");
        // A margin the shipped card does not carry (it flies 9 dB), so the copy shows it set.
        let card = set_early_return(&shipped, Some(7.0), &out).expect("set");
        let (_, before): (_, PolicyCard) = inference::model_file::read(&shipped).expect("read");
        let (_, after): (_, PolicyCard) = inference::model_file::read(&out).expect("read copy");
        assert_ne!(before.actions.early_return_margin_db, Some(7.0));
        assert_eq!(after, card);
        assert_eq!(after.actions.early_return_margin_db, Some(7.0));
        assert_eq!(after.evaluation, None);
        assert_eq!(after.provenance, before.provenance);
        let mut same = after.clone();
        same.actions.early_return_margin_db = before.actions.early_return_margin_db;
        same.evaluation = before.evaluation.clone();
        assert_eq!(same, before, "only the margin and the evaluation change");
        let dim = before.obs_spec.dim();
        let mut rng = StdRng::seed_from_u64(9);
        let obs: Vec<f32> = (0..8 * dim).map(|_| rng.random_range(-1.0..2.0)).collect();
        let run = |path: &Path| {
            let bytes = std::fs::read(path).expect("bytes");
            TractRunner::new(&bytes, &[dim], 8)
                .expect("tract")
                .run(&[&obs])
                .expect("run")
        };
        assert_eq!(run(&shipped), run(&out));
        let off = set_early_return(&out, None, &out).expect("off again, in place");
        assert_eq!(off.actions.early_return_margin_db, None);
        let e = set_early_return(&shipped, Some(-1.0), &dir.path().join("bad.onnx"))
            .expect_err("negative");
        assert!(format!("{e:#}").contains("early_return_margin_db"), "{e:#}");
        let e = set_early_return(&shipped, Some(9.0), &dir.path().join("flight.json"))
            .expect_err("not .onnx");
        assert!(format!("{e:#}").contains("flight.json"), "{e:#}");
    }

    /// The stall guard set after training: only its two fields and the evaluation change; off
    /// clears the wandering rule too; a bad delay is refused, naming the field.
    #[test]
    fn setting_the_stall_guard_changes_its_fields_and_nothing_else() {
        let shipped = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("..")
            .join(inference::policy::SEED1_POLICY);
        let dir = tempfile::tempdir().expect("tempdir");
        let out = dir.path().join("flight.onnx");
        let card = set_stall_guard(&shipped, Some(4.0), Some(20.0), &out).expect("set");
        let (_, before): (_, PolicyCard) = inference::model_file::read(&shipped).expect("read");
        let (_, after): (_, PolicyCard) = inference::model_file::read(&out).expect("read copy");
        assert_eq!(after, card);
        assert_eq!(
            (after.actions.stall_rescue_s, after.actions.stall_wander_s),
            (Some(4.0), Some(20.0))
        );
        let mut same = after.clone();
        same.actions.stall_rescue_s = before.actions.stall_rescue_s;
        same.actions.stall_wander_s = before.actions.stall_wander_s;
        same.evaluation = before.evaluation.clone();
        assert_eq!(same, before, "only the guard and the evaluation change");
        let off = set_stall_guard(&out, None, None, &out).expect("off, in place");
        assert_eq!(
            (off.actions.stall_rescue_s, off.actions.stall_wander_s),
            (None, None)
        );
        let e = set_stall_guard(&shipped, Some(0.0), None, &dir.path().join("bad.onnx"))
            .expect_err("a zero delay");
        assert!(format!("{e:#}").contains("stall_rescue_s"), "{e:#}");
        let e = set_stall_guard(&shipped, None, Some(20.0), &dir.path().join("bad.onnx"))
            .expect_err("wandering without a guard");
        assert!(format!("{e:#}").contains("stall_wander_s"), "{e:#}");
    }
}
