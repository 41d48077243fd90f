//! The environment's settings beyond the scenario ([`EnvConfig`]) and the planning channel's
//! error as training sees it ([`ModelError`]).

use serde::{Deserialize, Serialize};

use crate::reward::RewardWeights;

/// Environment settings beyond the scenario.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    /// GU slots in the observation.
    pub max_gus: usize,
    /// Distance from the start that counts as back, m.
    pub return_radius_m: f64,
    /// Lowest transmit power an action can ask for, dB below P_max.
    pub power_range_db: f64,
    pub reward: RewardWeights,
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            max_gus: 16,
            return_radius_m: 25.0,
            power_range_db: 30.0,
            reward: RewardWeights::default(),
        }
    }
}

/// The planning channel's own error, as training sees it: delivery is decided by the planning
/// loss plus `sigma_db` times a spatially correlated unit field ([`crate::shadowing::ShadowingField`]) drawn anew
/// each episode. A policy trained where the channel it believes is exactly the one that delivers
/// learns to hover where the model promises a link; under the ground truth it then waits forever
/// where the model is wrong. With the error it learns to act on the association it observes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelError {
    /// Standard deviation of the error, dB (by default [`Self::TRAINING_SIGMA_DB`] or, with a
    /// CKM, [`Self::TRAINING_SIGMA_CKM_DB`]).
    pub sigma_db: f64,
    /// Decorrelation distances of the field over the GU and the UAV position, m.
    pub decorrelation_gu_m: f64,
    pub decorrelation_uav_m: f64,
    pub seed: u64,
}

impl ModelError {
    /// Random Fourier features per field.
    pub(super) const FEATURES: usize = 32;
    /// The trainer's default error with the A2G model (and the truth), dB.
    pub const TRAINING_SIGMA_DB: f64 = 6.0;
    /// The trainer's default error with a CKM, dB. Less than the shipped CKM's RMSE against
    /// measurements (6.4 dB), chosen by measurement: on the 20 held-out layouts under the truth,
    /// ckm-PPO took 62.8 ± 0.7 s trained with 3 dB against 64.5 ± 0.5 s with 6 dB (seeds 1–3,
    /// `models/pretrained/model_error_experiment.md`). The bigger error makes the policy wait
    /// for links the model promises more than the truth then costs.
    pub const TRAINING_SIGMA_CKM_DB: f64 = 3.0;
    /// The label of the training environments' error seed ([`ModelError::training`]).
    pub const TRAINING_LABEL: &'static str = "model-error";
    /// The trainer's default decorrelation distances over the GU and the UAV position, m.
    pub const TRAINING_DECORRELATION_M: [f64; 2] = [40.0, 120.0];

    /// Whether `sigma_db` is a usable error σ: finite and ≥ 0 (0: no error). Every setting of
    /// it (the CLIs, the Python environments) is checked by this.
    pub fn is_valid_sigma_db(sigma_db: f64) -> bool {
        sigma_db.is_finite() && sigma_db >= 0.0
    }

    /// The error of training environment `k` of a run seeded `seed`: its field seed drawn from
    /// the seed labelled `label` and `k`; `None` when `sigma_db` ≤ 0 (no error).
    pub fn training(
        sigma_db: f64,
        decorrelation_m: [f64; 2],
        seed: u64,
        label: &str,
        k: usize,
    ) -> Option<ModelError> {
        (sigma_db > 0.0).then(|| ModelError {
            sigma_db,
            decorrelation_gu_m: decorrelation_m[0],
            decorrelation_uav_m: decorrelation_m[1],
            seed: crate::seed::derive_seed(seed, label) ^ k as u64,
        })
    }
}
