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
//! **Time profile** (tighter, and the two above are its special cases). At time `t` of a mission
//! of length `T` the UAV is within `D_T(t) = min(reach⁻¹(t), r + V_max·(T − t))` of the start:
//! no farther than it can have flown from rest, and near enough to be back within the return
//! radius `r` at `T`. So GU `i` receives at most `∫₀ᵀ g_i(D_T(t)) dt`, where `g_i(D)` is its best
//! rate alone on the whole band anywhere within `D` of the start; and all GUs together at most
//! `∫₀ᵀ G(D_T(t)) dt`, where `G(D)` is the best total rate of the equal-share rule anywhere within
//! `D` (at a point, `max_k (B/k)·Σ_{k best} log2(1 + k·SNR)` bounds what any set of associated
//! GUs shares). `T` is feasible only if the first reaches `η` for every GU and the second `Nη`;
//! both grow with `T`, and the smallest such `T` is found by bisection. The integrals are exact:
//! with `g` a step function of distance, `∫ g(D_T(t)) dt = Σ_j Δg_j·|{t : D_T(t) ≥ e_j}|` and that
//! set is the interval `[reach(e_j), T − (e_j − r)⁺/V_max]`. Unlike the per-GU bound it knows that
//! a far GU is served at a high rate only near it, late in the outbound leg.
//!
//! **A far trip while sharing.** Let `H(y)` be the best total rate anywhere at distance `≥ y`
//! from the start (nonincreasing) and `H(0)` the best anywhere. Every mission visits the served
//! region of each GU `F` (distance `d_F`) and spends `η/R_F*` there, so it spends at least
//! `τ(y) = (d_F − y)/V + (d_F − max(y, r))/V + η/R_F*` at distance `≥ y` for every `y ≤ d_F`.
//! With `H = H(0) − ∫h`, `Nη ≤ ∫₀ᵀ H(x(t)) dt ≤ H(0)·T − ∫₀^{d_F} h(y)·τ(y) dy`, so
//! `T ≥ (Nη + Σ_j ΔH_j·τ(y_j)) / H(0)` over the drops `ΔH_j` of `H` below `d_F`; the largest over
//! `F` counts. It charges the bits the mission cannot deliver at the best rate while it is away.
//!
//! **A tour of disjoint regions** (TSP with neighbourhoods). For GUs whose served regions are
//! pairwise disjoint, the service times add up (the UAV is in one region at a time) and between
//! two visits it flies at least the distance between the regions: `T ≥ Σ η/R_a* + W/V_max`, with
//! `W` the shortest closed walk from the start through every region (the tour over the metric
//! closure of the region distances, solved exactly by Held–Karp; the last leg ends within `r`).
//! Regions are compared by their horizontal footprints, which only shortens distances. Sets of
//! GUs are chosen greedily (farthest first, and by service time); any set gives a valid bound.
//!
//! `S_i` is found on a grid. To keep the bound below the truth despite the grid, distances are
//! reduced by the grid cell's half-diagonal, received powers are raised by `rx_slack_db`
//! (association is tested with the slack too). It is still a bound *at the grid's resolution*:
//! a served region thinner than a cell could be missed. Report it with its grid spacing.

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
    /// The time-profile bound per GU, s.
    pub profile_per_gu_s: Vec<f64>,
    /// The time-profile bound of the whole payload, s.
    pub profile_sum_s: f64,
    /// The far-trip sum-rate bound, s (its largest over GUs).
    pub far_trip_s: f64,
    /// The tour bound over GUs with pairwise disjoint served regions, s.
    pub tour_s: f64,
    pub config: BoundConfig,
}

/// A nondecreasing step function of distance: `value(D) = max{v_j : e_j ≤ D}` (0 below all).
#[derive(Debug, Clone, Default, PartialEq)]
struct Steps {
    /// `(e_j, increment)`, `e_j` increasing, increments > 0.
    steps: Vec<(f64, f64)>,
}

impl Steps {
    /// From `(distance, value)` points: the running maximum by distance.
    fn from_points(mut pts: Vec<(f64, f64)>) -> Self {
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut best = 0.0;
        let mut steps = vec![];
        for (e, v) in pts {
            if v > best {
                steps.push((e, v - best));
                best = v;
            }
        }
        Steps { steps }
    }

    /// `∫₀ᵀ value(D_T(t)) dt` for the reachable-distance profile of a mission of length `t_s`.
    fn integral(&self, t_s: f64, v_max: f64, a_max: f64, return_radius_m: f64) -> f64 {
        self.steps
            .iter()
            .map(|&(e, dv)| {
                let out = reach_time_s(e, v_max, a_max);
                let back = (e - return_radius_m).max(0.0) / v_max;
                dv * (t_s - out - back).max(0.0)
            })
            .sum()
    }

    /// The smallest `T` with `integral(T) ≥ need` (∞ if the function is 0 everywhere).
    fn time_for(&self, need: f64, v_max: f64, a_max: f64, return_radius_m: f64) -> f64 {
        if self.steps.is_empty() {
            return f64::INFINITY;
        }
        let f = |t: f64| self.integral(t, v_max, a_max, return_radius_m);
        let mut hi = 1.0;
        while f(hi) < need {
            hi *= 2.0;
            if hi > 1e9 {
                return f64::INFINITY;
            }
        }
        let mut lo = 0.0;
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if f(mid) >= need {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        lo
    }
}

/// The best total rate of the equal-share rule over any set of the GUs with these received
/// powers (dBm; NaN or below `p_min` do not associate): `max_k (B/k)·Σ_{k best} log2(1 + k·SNR)`.
fn best_sum_rate_bps(rx_dbm: &mut [f64], p: &MissionParams) -> f64 {
    rx_dbm.sort_by(|a, b| b.total_cmp(a));
    let served = rx_dbm.iter().take_while(|r| **r >= p.p_min_dbm).count();
    (1..=served)
        .map(|k| {
            rx_dbm[..k]
                .iter()
                .map(|r| equal_share_rate_bps(*r, k, p.bandwidth_hz, p.noise_figure_db))
                .sum::<f64>()
        })
        .fold(0.0, f64::max)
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
    let slack = cfg.rx_slack_db;
    let mut per_gu_pts: Vec<Vec<(f64, f64)>> = vec![vec![]; n];
    let mut sum_pts: Vec<(f64, f64)> = vec![];
    // (largest distance a point of the cell can have, best total rate there).
    let mut far_pts: Vec<(f64, f64)> = vec![];
    let mut rx_buf = vec![0.0; n];
    // Horizontal footprint of each GU's served region (with the slack), cell j·n_xy + i.
    let mut footprint = vec![vec![false; n_xy * n_xy]; n];
    // The grid's horizontal points, cell j·n_xy + i (the fence's far edge included).
    let cells: Vec<(f64, f64)> = (0..n_xy * n_xy)
        .map(|c| {
            let (i, j) = (c % n_xy, c / n_xy);
            (
                (f.min_enu_m[0] + i as f64 * h).min(f.max_enu_m[0]),
                (f.min_enu_m[1] + j as f64 * h).min(f.max_enu_m[1]),
            )
        })
        .collect();
    // A GU's rate alone on the whole band at received power `rx_dbm`.
    let rate_alone =
        |rx_dbm: f64| equal_share_rate_bps(rx_dbm, 1, params.bandwidth_hz, params.noise_figure_db);
    for l in 0..levels {
        let z = f.min_enu_m[2] + dz * l as f64;
        for j in 0..n_xy {
            for i in 0..n_xy {
                let (x, y) = cells[j * n_xy + i];
                let p = Vector3::new(x, y, z);
                channel.loss_db_batch(&p, gus, &mut loss);
                let d = (p - params.start_enu_m).norm();
                let e = (d - half_diag).max(0.0);
                for g in 0..n {
                    let rx = received_power_dbm(params.p_max_dbm, loss[g]);
                    if rx >= params.p_min_dbm {
                        d_min[g] = d_min[g].min(d);
                        rx_max[g] = rx_max[g].max(rx);
                    }
                    rx_buf[g] = rx + slack;
                    if rx_buf[g] >= params.p_min_dbm {
                        footprint[g][j * n_xy + i] = true;
                        per_gu_pts[g].push((e, rate_alone(rx_buf[g])));
                    }
                }
                let total = best_sum_rate_bps(&mut rx_buf, params);
                if total > 0.0 {
                    sum_pts.push((e, total));
                    far_pts.push((d + half_diag, total));
                }
            }
        }
    }
    let (v, a) = (params.limits.v_max_mps, params.limits.a_max_mps2);
    // Per GU: the distance to its served region and its service time alone at its best rate
    // (∞ where it is never served).
    let start_gap: Vec<f64> = d_min.iter().map(|d| (d - half_diag).max(0.0)).collect();
    let service: Vec<f64> = rx_max
        .iter()
        .map(|rx| params.payload_bits / rate_alone(rx + slack))
        .collect();
    let legs = |d: f64| {
        let d = (d - half_diag).max(0.0);
        reach_time_s(d, v, a) + (d - return_radius_m).max(0.0) / v
    };
    let per_gu_s: Vec<f64> = (0..n)
        .map(|g| {
            if d_min[g].is_finite() {
                legs(d_min[g]) + service[g]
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
    let r = return_radius_m;
    let profile_per_gu_s: Vec<f64> = per_gu_pts
        .into_iter()
        .map(|pts| Steps::from_points(pts).time_for(params.payload_bits, v, a, r))
        .collect();
    let profile_sum_s = if n == 0 {
        0.0
    } else {
        Steps::from_points(sum_pts).time_for(n as f64 * params.payload_bits, v, a, r)
    };
    // The far trip: H(y) as suffix maxima over the points sorted by distance.
    far_pts.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut h_at: Vec<f64> = vec![0.0; far_pts.len() + 1];
    for j in (0..far_pts.len()).rev() {
        h_at[j] = h_at[j + 1].max(far_pts[j].1);
    }
    let h0 = h_at.first().copied().unwrap_or(0.0);
    let far_trip_s = (0..n)
        .filter(|&g| d_min[g].is_finite() && h0 > 0.0)
        .map(|g| {
            let d_f = start_gap[g];
            let tau = |y: f64| (d_f - y) / v + (d_f - y.max(r)).max(0.0) / v + service[g];
            // Drops of H at the thresholds below d_F: H(y_j) − H(y_j⁺).
            let drops: f64 = (0..far_pts.len())
                .filter(|&j| far_pts[j].0 < d_f)
                .map(|j| (h_at[j] - h_at[j + 1]) * tau(far_pts[j].0))
                .sum();
            (n as f64 * params.payload_bits + drops) / h0
        })
        .fold(0.0, f64::max);
    let tour_s = disjoint_tour_s(
        &footprint,
        &cells,
        2.0 * half_diag,
        &start_gap,
        &service,
        v,
        r,
    );
    let mission_s = per_gu_s.iter().chain(&profile_per_gu_s).copied().fold(
        sum_rate_s.max(profile_sum_s).max(far_trip_s).max(tour_s),
        f64::max,
    );
    LowerBound {
        mission_s,
        per_gu_s,
        sum_rate_s,
        profile_per_gu_s,
        profile_sum_s,
        far_trip_s,
        tour_s,
        config: cfg,
    }
}

/// The [`LowerBound::tour_s`] part: `footprint[g][c]` marks the cells `c` (centres `cells[c]`)
/// where GU `g` can be served; distances between footprints are reduced by `slack_m`.
fn disjoint_tour_s(
    footprint: &[Vec<bool>],
    cells: &[(f64, f64)],
    slack_m: f64,
    start_gap_m: &[f64],
    service_s: &[f64],
    v_max: f64,
    return_radius_m: f64,
) -> f64 {
    let n = footprint.len();
    let members: Vec<Vec<(f64, f64)>> = footprint
        .iter()
        .map(|f| {
            (0..cells.len())
                .filter(|&c| f[c])
                .map(|c| cells[c])
                .collect()
        })
        .collect();
    let gap = |a: usize, b: usize| -> f64 {
        let mut best = f64::INFINITY;
        for p in &members[a] {
            for q in &members[b] {
                best = best.min((p.0 - q.0).hypot(p.1 - q.1));
            }
        }
        (best - slack_m).max(0.0)
    };
    let servable: Vec<usize> = (0..n).filter(|&g| !members[g].is_empty()).collect();
    let mut dist = vec![vec![0.0; n]; n];
    for (x, &a) in servable.iter().enumerate() {
        for &b in &servable[x + 1..] {
            let d = gap(a, b);
            dist[a][b] = d;
            dist[b][a] = d;
        }
    }
    let mut orders: Vec<Vec<usize>> = vec![];
    let mut far = servable.clone();
    far.sort_by(|a, b| start_gap_m[*b].total_cmp(&start_gap_m[*a]));
    orders.push(far);
    let mut slow = servable.clone();
    slow.sort_by(|a, b| service_s[*b].total_cmp(&service_s[*a]));
    orders.push(slow);
    let mut best = 0.0f64;
    for order in orders {
        let mut set: Vec<usize> = vec![];
        for g in order {
            if set.len() < 10 && set.iter().all(|&s| dist[s][g] > 0.0) {
                set.push(g);
            }
        }
        let walk = closed_walk_m(&set, &dist, start_gap_m, return_radius_m);
        let service: f64 = set.iter().map(|&g| service_s[g]).sum();
        best = best.max(service + walk / v_max);
    }
    best
}

/// The shortest closed walk from the start through every region of `set` (node distances
/// `dist`, start distances `start_gap_m`, the last leg shortened by `return_radius_m`): Held–Karp
/// over the metric closure, so revisits and detours through other regions are covered.
fn closed_walk_m(
    set: &[usize],
    dist: &[Vec<f64>],
    start_gap_m: &[f64],
    return_radius_m: f64,
) -> f64 {
    let k = set.len();
    if k == 0 {
        return 0.0;
    }
    // Node 0 is the start, 1..=k the regions; Floyd–Warshall closure.
    let mut d = vec![vec![0.0; k + 1]; k + 1];
    for a in 0..k {
        d[0][a + 1] = start_gap_m[set[a]];
        d[a + 1][0] = start_gap_m[set[a]];
        for b in 0..k {
            d[a + 1][b + 1] = dist[set[a]][set[b]];
        }
    }
    for m in 0..=k {
        for a in 0..=k {
            for b in 0..=k {
                let via = d[a][m] + d[m][b];
                if via < d[a][b] {
                    d[a][b] = via;
                }
            }
        }
    }
    // best[mask][last]: the shortest path from the start through `mask`, ending at `last`.
    let full = 1usize << k;
    let mut best = vec![vec![f64::INFINITY; k]; full];
    for a in 0..k {
        best[1 << a][a] = d[0][a + 1];
    }
    for mask in 1..full {
        for last in 0..k {
            let here = best[mask][last];
            if !here.is_finite() || mask & (1 << last) == 0 {
                continue;
            }
            for next in 0..k {
                if mask & (1 << next) == 0 {
                    let m2 = mask | (1 << next);
                    let c = here + d[last + 1][next + 1];
                    if c < best[m2][next] {
                        best[m2][next] = c;
                    }
                }
            }
        }
    }
    (0..k)
        .map(|last| best[full - 1][last] + (d[last + 1][0] - return_radius_m).max(0.0))
        .fold(f64::INFINITY, f64::min)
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
        let (_, _, lb) = clear_world(vec![[0.0, 0.0]], -70.0);
        // Best point: straight above at 250 m (248.5 m away): P_r = 33 − FSPL − 1 dB; + 3 dB slack.
        let rx = 33.0 - fspl_db(2e9, 248.5) - 1.0 + 3.0;
        let rate = 1e6 * (1.0 + 10f64.powf((rx + 107.0) / 10.0)).log2();
        assert!((lb.per_gu_s[0] - 40e6 / rate).abs() < 1e-6, "{lb:?}");
        // Every part agrees here: hovering straight above from the start is optimal.
        for part in [
            lb.sum_rate_s,
            lb.profile_per_gu_s[0],
            lb.profile_sum_s,
            lb.far_trip_s,
        ] {
            assert!(part <= lb.per_gu_s[0] + 1e-6, "{lb:?}");
        }
        assert!((lb.mission_s - lb.per_gu_s[0]).abs() < 1e-6, "{lb:?}");
    }

    /// The paper scenario over an empty site without shadowing, with these GUs and `P_min`, and
    /// its bound.
    fn clear_world(
        gus: Vec<[f64; 2]>,
        p_min_dbm: f64,
    ) -> (crate::scenario::World, GroundTruth, LowerBound) {
        let mut s = Scenario::paper();
        s.radio.p_min_dbm = p_min_dbm;
        s.gus.count = None;
        s.gus.positions_enu_m = Some(gus);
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
        let params = MissionParams::from_world(&world);
        let lb = mission_lower_bound(
            &params,
            &world.gus_enu_m,
            &clear,
            25.0,
            BoundConfig::default(),
        );
        (world, clear, lb)
    }

    /// The best mission time over "fly to each stop in turn, hover there until its GUs are
    /// served, fly home" for every choice of stops in `stops` (one list per GU, or a shared
    /// list when `shared`), flown in the mission environment: an achievable time, so at least
    /// the optimum.
    fn brute_force_s(
        world: &crate::scenario::World,
        clear: &GroundTruth,
        plans: &[Vec<crate::tour::Stop>],
    ) -> f64 {
        use crate::planners::heuristic::{HeuristicConfig, HeuristicPlanner};
        use rayon::prelude::*;
        plans
            .par_iter()
            .map(|stops| {
                let mut env =
                    MissionEnv::new(world, clear.clone(), EnvConfig::default()).expect("env");
                let n = world.gus_enu_m.len();
                let mut p = HeuristicPlanner::with_tour(
                    HeuristicConfig::default(),
                    "brute force".into(),
                    stops.clone(),
                    n,
                    vec![vec![0.0; n]; stops.len()],
                    0.0,
                );
                let log = crate::rollout::run_mission(&mut env, &mut p).expect("run");
                if log.terminated {
                    log.trajectory
                        .points
                        .last()
                        .map_or(f64::INFINITY, |q| q.t_s)
                } else {
                    f64::INFINITY
                }
            })
            .reduce(|| f64::INFINITY, f64::min)
    }

    /// A GU associates only within about 300 m, so reaching it costs flight time.
    const P_MIN_LOCAL_DBM: f64 = -56.0;

    fn stop(x: f64, y: f64, z: f64, gus: Vec<usize>) -> crate::tour::Stop {
        crate::tour::Stop {
            pos_enu_m: Vector3::new(x, y, z),
            gus,
        }
    }

    #[test]
    fn the_bound_never_exceeds_a_brute_force_optimum_of_tiny_missions() {
        // Clear sky (free space + LoS excess, no shadowing), association only within about
        // 300 m (P_min −56 dBm): one GU at several distances, then
        // two GUs, each against the best of many hover-and-fly missions (every hover point on
        // a 25 m grid at three altitudes for one GU; every pair of points near the two GUs and
        // every shared point for two).
        for gu in [[150.0, 100.0], [500.0, 400.0], [900.0, 700.0]] {
            let (world, clear, lb) = clear_world(vec![gu], P_MIN_LOCAL_DBM);
            let mut plans = vec![];
            for z in [250.0, 350.0, 500.0] {
                for i in 0..=40 {
                    for j in 0..=40 {
                        plans.push(vec![stop(25.0 * i as f64, 25.0 * j as f64, z, vec![0])]);
                    }
                }
            }
            let best = brute_force_s(&world, &clear, &plans);
            assert!(
                lb.mission_s <= best,
                "GU {gu:?}: bound {} > {best}",
                lb.mission_s
            );
            // One GU: the bound is close to the optimum (within 30 %).
            assert!(
                lb.mission_s >= 0.7 * best,
                "GU {gu:?}: bound {} vs {best}",
                lb.mission_s
            );
        }
        let gus = [[200.0, 700.0], [800.0, 300.0]];
        let (world, clear, lb) = clear_world(gus.to_vec(), P_MIN_LOCAL_DBM);
        let near = |g: [f64; 2]| -> Vec<(f64, f64)> {
            let mut v = vec![];
            for dx in [-200.0, -100.0, 0.0] {
                for dy in [-200.0, -100.0, 0.0] {
                    v.push((g[0] + dx, g[1] + dy));
                }
            }
            v
        };
        let mut plans = vec![];
        for (ax, ay) in near(gus[0]) {
            for (bx, by) in near(gus[1]) {
                for z in [250.0, 400.0] {
                    plans.push(vec![stop(ax, ay, z, vec![0]), stop(bx, by, z, vec![1])]);
                    plans.push(vec![stop(bx, by, z, vec![1]), stop(ax, ay, z, vec![0])]);
                }
            }
        }
        for i in 0..=20 {
            for j in 0..=20 {
                for z in [250.0, 500.0, 750.0] {
                    plans.push(vec![stop(50.0 * i as f64, 50.0 * j as f64, z, vec![0, 1])]);
                }
            }
        }
        let best = brute_force_s(&world, &clear, &plans);
        assert!(best.is_finite());
        assert!(lb.mission_s <= best, "bound {} > {best}", lb.mission_s);
    }
}
