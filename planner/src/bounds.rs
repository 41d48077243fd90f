//! A lower bound on mission time that no planner can beat, to report each plan's ratio to it.
//!
//! For GU `i`, let `S_i` be the UAV positions from which it associates at all under the scoring
//! channel at P_max. Any mission must (a) fly from the start (at rest) into `S_i`, (b) spend at
//! least `η / R_i*` inside it, where `R_i*` is GU `i`'s rate alone on the whole band at the best
//! received power in `S_i`, and (c) fly back from `S_i` to within the return radius. Data can be
//! delivered while flying, but only inside `S_i`, so (a), (b) and (c) cannot overlap:
//! `T ≥ reach(d_i) + η/R_i* + (d_i − r)/V_max` with `d_i` the distance from the start to `S_i`,
//! `reach(d)` the shortest time to cover `d` from rest under V_max and a_max (no stop at the end).
//! Second, all `Nη` bits need time at the best sum rate: with the equal-share rule
//! `Σ (B/k)·log2(1 + k·SNR_i) ≤ B·log2(1 + N·SNR_max)` (concavity of log), so
//! `T ≥ reach(d_min) + Nη / (B·log2(1 + N·SNR_max)) + (d_min − r)/V_max`. The bound is the larger.
//!
//! `S_i` is found on a grid. To keep the bound below the truth despite the grid, `d_i` is reduced
//! by the grid cell's half-diagonal and the best received power is raised by `rx_slack_db`.
//! It is still a bound *at the grid's resolution*: a served region thinner than a cell could be
//! missed. Report it with its grid spacing.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::a2g::{noise_power_dbm, received_power_dbm};
use crate::channel::ChannelModel;
use crate::mission::MissionParams;
use crate::service::equal_share_rate_bps;

/// Grid and slack of the bound.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoundConfig {
    pub grid_m: f64,
    pub altitude_levels: usize,
    /// Added to the best received power found on the grid, dB.
    pub rx_slack_db: f64,
}

impl Default for BoundConfig {
    fn default() -> Self {
        BoundConfig {
            grid_m: 25.0,
            altitude_levels: 11,
            rx_slack_db: 3.0,
        }
    }
}

/// The bound and its parts (∞, written as `null` in JSON, where a GU can never be served).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LowerBound {
    pub mission_s: f64,
    /// Reach + service alone at the best rate + return, per GU.
    pub per_gu_s: Vec<f64>,
    /// Reach + every payload at the best possible sum rate + return.
    pub sum_rate_s: f64,
    pub config: BoundConfig,
}

/// Shortest time to cover `d_m` from rest with speed ≤ `v_max` and acceleration ≤ `a_max`,
/// arriving at any speed.
pub fn reach_time_s(d_m: f64, v_max_mps: f64, a_max_mps2: f64) -> f64 {
    let d = d_m.max(0.0);
    if d <= v_max_mps * v_max_mps / (2.0 * a_max_mps2) {
        (2.0 * d / a_max_mps2).sqrt()
    } else {
        d / v_max_mps + v_max_mps / (2.0 * a_max_mps2)
    }
}

/// The lower bound for `gus` under `channel` (the scoring channel: the ground truth).
pub fn mission_lower_bound(
    params: &MissionParams,
    gus: &[Vector3<f64>],
    channel: &dyn ChannelModel,
    return_radius_m: f64,
    cfg: BoundConfig,
) -> LowerBound {
    let f = &params.fence;
    let h = cfg.grid_m.max(1.0);
    let n_xy = ((f.max_enu_m[0] - f.min_enu_m[0]) / h).ceil() as usize + 1;
    let levels = cfg.altitude_levels.max(2);
    let dz = (f.max_enu_m[2] - f.min_enu_m[2]) / (levels - 1) as f64;
    let half_diag = (2.0 * (h / 2.0).powi(2) + (dz / 2.0).powi(2)).sqrt();
    let n = gus.len();
    let mut d_min = vec![f64::INFINITY; n];
    let mut rx_max = vec![f64::NEG_INFINITY; n];
    let mut loss = vec![0.0; n];
    for l in 0..levels {
        let z = f.min_enu_m[2] + dz * l as f64;
        for j in 0..n_xy {
            for i in 0..n_xy {
                let p = Vector3::new(
                    (f.min_enu_m[0] + i as f64 * h).min(f.max_enu_m[0]),
                    (f.min_enu_m[1] + j as f64 * h).min(f.max_enu_m[1]),
                    z,
                );
                channel.loss_db_batch(&p, gus, &mut loss);
                let d = (p - params.start_enu_m).norm();
                for g in 0..n {
                    let rx = received_power_dbm(params.p_max_dbm, loss[g]);
                    if rx >= params.p_min_dbm {
                        d_min[g] = d_min[g].min(d);
                        rx_max[g] = rx_max[g].max(rx);
                    }
                }
            }
        }
    }
    let (v, a) = (params.limits.v_max_mps, params.limits.a_max_mps2);
    let legs = |d: f64| {
        let d = (d - half_diag).max(0.0);
        reach_time_s(d, v, a) + (d - return_radius_m).max(0.0) / v
    };
    let per_gu_s: Vec<f64> = (0..n)
        .map(|g| {
            if d_min[g].is_finite() {
                let rate = equal_share_rate_bps(
                    rx_max[g] + cfg.rx_slack_db,
                    1,
                    params.bandwidth_hz,
                    params.noise_figure_db,
                );
                legs(d_min[g]) + params.payload_bits / rate
            } else {
                f64::INFINITY
            }
        })
        .collect();
    let d_any = d_min.iter().copied().fold(f64::INFINITY, f64::min);
    let rx_best = rx_max.iter().copied().fold(f64::NEG_INFINITY, f64::max) + cfg.rx_slack_db;
    let sum_rate_s = if d_any.is_finite() {
        let snr = 10f64
            .powf((rx_best - noise_power_dbm(params.bandwidth_hz, params.noise_figure_db)) / 10.0);
        let r_sum = params.bandwidth_hz * (1.0 + n as f64 * snr).log2();
        legs(d_any) + n as f64 * params.payload_bits / r_sum
    } else {
        f64::INFINITY
    };
    let mission_s = per_gu_s.iter().copied().fold(sum_rate_s, f64::max);
    LowerBound {
        mission_s,
        per_gu_s,
        sum_rate_s,
        config: cfg,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::a2g::fspl_db;
    use crate::env::{EnvConfig, MissionEnv};
    use crate::scenario::Scenario;
    use crate::site::Site;
    use crate::truth::{GroundTruth, GroundTruthParams};
    use std::sync::Arc;

    #[test]
    fn reach_time_from_rest() {
        // 0.5·20·t² = 40 → t = 2 s; beyond V²/(2a) = 62.5 m: d/50 + 1.25.
        assert!((reach_time_s(40.0, 50.0, 20.0) - 2.0).abs() < 1e-12);
        assert!((reach_time_s(1000.0, 50.0, 20.0) - 21.25).abs() < 1e-12);
    }

    #[test]
    fn a_gu_under_the_start_needs_only_its_service_time() {
        let mut s = Scenario::paper();
        s.gus.count = None;
        s.gus.positions_enu_m = Some(vec![[0.0, 0.0]]);
        let world = s.build().expect("world");
        let clear = GroundTruth::new(
            Arc::new(Site::new(vec![])),
            2e9,
            GroundTruthParams {
                los_shadow_sigma_db: 0.0,
                ..GroundTruthParams::default()
            },
            1,
        );
        let env = MissionEnv::new(&world, clear.clone(), EnvConfig::default()).expect("env");
        let lb = mission_lower_bound(
            env.params(),
            &world.gus_enu_m,
            &clear,
            25.0,
            BoundConfig::default(),
        );
        // Best point: straight above at 250 m (248.5 m away): P_r = 33 − FSPL − 1 dB; + 3 dB slack.
        let rx = 33.0 - fspl_db(2e9, 248.5) - 1.0 + 3.0;
        let rate = 1e6 * (1.0 + 10f64.powf((rx + 107.0) / 10.0)).log2();
        assert!((lb.per_gu_s[0] - 40e6 / rate).abs() < 1e-6, "{lb:?}");
        assert_eq!(lb.mission_s, lb.per_gu_s[0].max(lb.sum_rate_s));
    }
}
