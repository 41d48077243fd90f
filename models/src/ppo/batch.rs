//! What one PPO rollout collected ([`Rollout`]) and what one update summed ([`LossSums`]):
//! plain data between [`super::train`] and [`super::optimise`].

/// What one rollout collected, time-major: row `t·n_envs + e` is environment `e` at step `t`.
#[derive(Debug)]
pub(super) struct Rollout {
    /// Normalised observations, `obs_dim` per row.
    pub(super) obs: Vec<f32>,
    /// Sampled (unclipped) actions, [`planner::mission::ACTION_DIM`] per row.
    pub(super) act: Vec<f32>,
    /// The actions' log-probabilities under the rollout's policy.
    pub(super) logp: Vec<f32>,
    /// The anchor's deterministic actions ([`super::anchor`]), as `act`; empty without one.
    pub(super) anchor_mean: Vec<f32>,
    /// V(s_t) of the rollout's policy (scaled-return units).
    pub(super) values: Vec<f32>,
    /// GAE advantages and the returns `adv + value`.
    pub(super) adv: Vec<f32>,
    pub(super) ret: Vec<f32>,
    pub(super) episodes: Episodes,
}

/// The episodes that ended during a rollout.
#[derive(Debug, Default)]
pub(super) struct Episodes {
    /// Undiscounted returns of the unscaled rewards.
    pub(super) returns: Vec<f64>,
    /// Lengths, environment steps.
    pub(super) lens: Vec<usize>,
    /// Mission times of the successful ones (every payload delivered, back home), s.
    pub(super) success_times_s: Vec<f64>,
}

/// An update's loss figures, summed over its minibatches.
#[derive(Debug, Default)]
pub(super) struct LossSums {
    pub(super) policy: f64,
    pub(super) value: f64,
    pub(super) entropy: f64,
    pub(super) approx_kl: f64,
    pub(super) old_approx_kl: f64,
    pub(super) clipfrac: f64,
    pub(super) minibatches: usize,
}
