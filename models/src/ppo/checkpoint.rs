//! PPO checkpoints: a folder with the network's weights (`net.bpk`), Adam's state (`optim.bpk`),
//! the run's settings, counters and statistics (`state.json`) and, with an anchor
//! (`ppo::anchor`), the anchor's weights (`anchor.bpk`; its statistics are in `state.json`).

use std::path::Path;

use anyhow::{Context, Result};
use burn::module::Module;
use burn::optim::ModuleOptimizer;
use serde::{Deserialize, Serialize};

use super::config::PpoConfig;
use super::net::ActorCritic;
use super::normalize::RunningMeanStd;

/// What is saved beside the weights in a checkpoint.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct CheckpointState {
    pub config: PpoConfig,
    /// Updates done.
    pub update: usize,
    /// Environment steps done, all environments together.
    pub global_step: usize,
    pub obs_rms: RunningMeanStd,
    pub ret_rms: RunningMeanStd,
    /// The anchor's observation statistics, when the run has an anchor (its weights are
    /// `anchor.bpk`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub anchor_obs_rms: Option<RunningMeanStd>,
}

/// The anchor's weights file in a checkpoint folder.
const ANCHOR_FILE: &str = "anchor.bpk";

/// Writes the anchor's weights into `dir` (beside [`save`]'s files).
pub(crate) fn save_anchor(dir: &Path, anchor: &ActorCritic) -> Result<()> {
    let path = dir.join(ANCHOR_FILE);
    anchor
        .clone()
        .into_record()
        .save(&path)
        .map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))
}

/// Reads the anchor's weights from `dir` into `template` (which gives the network's shape).
pub(crate) fn load_anchor(dir: &Path, template: ActorCritic) -> Result<ActorCritic> {
    let path = dir.join(ANCHOR_FILE);
    let rec = burn::store::ModuleRecord::load(&path)
        .map_err(|e| anyhow::anyhow!("reading {}: {e}", path.display()))?;
    Ok(template.load_record(rec))
}

/// Writes `net.bpk`, `optim.bpk` and `state.json` into `dir`.
pub(crate) fn save(
    dir: &Path,
    net: &ActorCritic,
    optim: &ModuleOptimizer,
    state: &CheckpointState,
) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    net.clone()
        .into_record()
        .save(dir.join("net.bpk"))
        .map_err(|e| anyhow::anyhow!("writing {}: {e}", dir.join("net.bpk").display()))?;
    optim
        .save(dir.join("optim.bpk"))
        .map_err(|e| anyhow::anyhow!("writing {}: {e}", dir.join("optim.bpk").display()))?;
    let path = dir.join("state.json");
    std::fs::write(&path, serde_json::to_string_pretty(state)?)
        .with_context(|| format!("writing {}", path.display()))
}

/// Reads the checkpoint in `dir` into `net` and `optim` (which give the network's shape), checking
/// that it was written by a run with `cfg`'s network (hidden widths and encoder) over `obs_dim`
/// inputs; returns the restored
/// network, optimiser and state.
pub(crate) fn load(
    dir: &Path,
    net: ActorCritic,
    optim: ModuleOptimizer,
    cfg: &PpoConfig,
    obs_dim: usize,
) -> Result<(ActorCritic, ModuleOptimizer, CheckpointState)> {
    let path = dir.join("state.json");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let state: CheckpointState = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a PPO checkpoint state", path.display()))?;
    anyhow::ensure!(
        state.config.hidden == cfg.hidden
            && state.config.encoder == cfg.encoder
            && state.obs_rms.dim() == obs_dim,
        "{}: the checkpoint's network (hidden {:?}, encoder {}, {} inputs) does not match this \
         run's (hidden {:?}, encoder {}, {} inputs)",
        path.display(),
        state.config.hidden,
        state.config.encoder.label(),
        state.obs_rms.dim(),
        cfg.hidden,
        cfg.encoder.label(),
        obs_dim
    );
    // The same features mean another GU under another target rule.
    anyhow::ensure!(
        state.config.target == cfg.target,
        "{}: the checkpoint was trained with the {} target, this run asks for the {} target \
         (--target {})",
        path.display(),
        state.config.target.name(),
        cfg.target.name(),
        state.config.target.name()
    );
    if state.config.model_error_db != cfg.model_error_db {
        tracing::warn!(
            "{}: the checkpoint trained with {} dB of model error, this run goes on with {} dB \
             (--model-error-db {} keeps the checkpoint's)",
            path.display(),
            state.config.model_error_db,
            cfg.model_error_db,
            state.config.model_error_db
        );
    }
    let (saved, now) = (&state.config, cfg);
    if (saved.critic_warmup_updates, saved.freeze_obs_stats)
        != (now.critic_warmup_updates, now.freeze_obs_stats)
    {
        let stats = |frozen: bool| if frozen { "frozen" } else { "merged" };
        tracing::warn!(
            "{}: the checkpoint trained with a critic warm-up of {} updates and the observation \
             statistics {}; this run goes on with {} and {}",
            path.display(),
            saved.critic_warmup_updates,
            stats(saved.freeze_obs_stats),
            now.critic_warmup_updates,
            stats(now.freeze_obs_stats)
        );
    }
    if saved.bc.anchor_coef != now.bc.anchor_coef {
        tracing::warn!(
            "{}: the checkpoint trained with an anchor weight of {}, this run goes on with {}{}",
            path.display(),
            saved.bc.anchor_coef,
            now.bc.anchor_coef,
            if now.bc.anchor_coef == 0.0 {
                " (the anchor is left out)"
            } else {
                ""
            }
        );
    }
    let rec = burn::store::ModuleRecord::load(dir.join("net.bpk"))
        .map_err(|e| anyhow::anyhow!("reading {}: {e}", dir.join("net.bpk").display()))?;
    let net = net.load_record(rec);
    let optim = optim
        .load(dir.join("optim.bpk"))
        .map_err(|e| anyhow::anyhow!("reading {}: {e}", dir.join("optim.bpk").display()))?;
    Ok((net, optim, state))
}
