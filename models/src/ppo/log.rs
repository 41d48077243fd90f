//! The training log: one [`UpdateLog`] row per update in `train_log.csv` (CleanRL's metric
//! names), and the columns of it read back for the learning-curve plot.

use std::path::Path;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use crate::plots::TrainingPoint;

/// One update's figures, under CleanRL's metric names (CSV columns in this order).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct UpdateLog {
    pub update: usize,
    pub global_step: usize,
    #[serde(rename = "charts/learning_rate")]
    pub learning_rate: f64,
    /// Mean undiscounted return of the episodes that ended in this rollout (NaN if none).
    #[serde(rename = "charts/episodic_return")]
    pub episodic_return: f64,
    #[serde(rename = "charts/episodic_length")]
    pub episodic_length: f64,
    #[serde(rename = "charts/episodes")]
    pub episodes: usize,
    /// Share of those episodes that ended in success (every payload delivered, back home).
    #[serde(rename = "charts/success_rate")]
    pub success_rate: f64,
    /// Mean mission time of the successful ones, s (NaN if none).
    #[serde(rename = "charts/mission_time_s")]
    pub mission_time_s: f64,
    #[serde(rename = "losses/value_loss")]
    pub value_loss: f64,
    #[serde(rename = "losses/policy_loss")]
    pub policy_loss: f64,
    #[serde(rename = "losses/entropy")]
    pub entropy: f64,
    #[serde(rename = "losses/old_approx_kl")]
    pub old_approx_kl: f64,
    #[serde(rename = "losses/approx_kl")]
    pub approx_kl: f64,
    #[serde(rename = "losses/clipfrac")]
    pub clipfrac: f64,
    #[serde(rename = "losses/explained_variance")]
    pub explained_variance: f64,
    #[serde(rename = "charts/SPS")]
    pub sps: f64,
    /// Wall-clock seconds of the rollout and of the update.
    pub rollout_s: f64,
    pub update_s: f64,
}

/// The columns of a PPO `train_log.csv` the learning-curve plot uses.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
struct CurveRow {
    global_step: usize,
    #[serde(rename = "charts/episodic_return")]
    episodic_return: f64,
    #[serde(rename = "charts/success_rate")]
    success_rate: f64,
}

/// Reads the rows of a PPO training log as learning-curve points (NaN cells stay NaN).
pub fn read_learning_curve(path: &Path) -> Result<Vec<TrainingPoint>> {
    let mut r =
        csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
    r.deserialize()
        .map(|row| {
            let row: CurveRow = row.with_context(|| {
                format!("{}: a row that is not a training log row", path.display())
            })?;
            Ok(TrainingPoint {
                global_step: row.global_step,
                episodic_return: row.episodic_return,
                success_rate: row.success_rate,
            })
        })
        .collect()
}
