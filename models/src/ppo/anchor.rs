//! The anchor ([`super::config::BcConfig::anchor_coef`]): the cloned policy kept frozen beside
//! the observation statistics it was fitted under, and a term of PPO's loss that pulls the actor's
//! mean toward the anchor's on PPO's own rollout states, with a constant weight.
//!
//! The cloning term ([`super::bc`]) fits the demonstration states and decays; PPO's states drift
//! away from those as the policy changes, and there the clone's behaviour was the better one
//! (`models/pretrained/target_experiment.md`: PPO random-walks away from the clone's level). The
//! anchor acts where PPO flies and stays for the whole run, so PPO can improve on the clone only
//! where the advantage outweighs the pull. It needs no expert at training time (DAgger does).
//! The anchor's actions are computed during the rollout from the raw observations, through the
//! anchor's own statistics, so merging the rollouts into PPO's statistics does not move them.
//! The trainer's side (setting it after cloning, the loss term, restoring it from a checkpoint)
//! is in [`super::bc`].

use burn::prelude::*;

use super::net::ActorCritic;
use super::normalize::RunningMeanStd;
use super::tensors::{host2, tensor2};

/// The frozen policy PPO is pulled toward: its network (plain device) and statistics.
#[derive(Debug, Clone)]
pub(crate) struct Anchor {
    pub(crate) net: ActorCritic,
    pub(crate) obs_rms: RunningMeanStd,
}

impl Anchor {
    /// The anchor's deterministic actions μ(s) for raw observation rows `raw` (each as long as
    /// the statistics), normalised with the anchor's statistics and clipped to ±`clip`.
    pub(crate) fn means(&self, raw: &[f32], clip: f64) -> Vec<f32> {
        let d = self.obs_rms.dim();
        let o = self.obs_rms.normalized_rows(raw, clip);
        let n = o.len() / d.max(1);
        host2(self.net.mean(tensor2(o, n, d, &Device::flex())))
    }
}
