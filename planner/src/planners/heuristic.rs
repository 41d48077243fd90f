//! A hover-and-fly planner in the spirit of Zeng, Xu & Zhang's completion-time minimisation
//! (TSP with neighbourhoods): the reference every learned planner must beat.
//!
//! 1. **Service points**: candidates on a grid over the flight box (several altitudes) plus the
//!    point straight above each GU at H_min. A candidate covers a GU when the planning channel
//!    predicts `P_max − L ≥ P_min + margin`. Greedy set cover: repeatedly take the candidate that
//!    covers the most uncovered GUs, ties broken by the shortest shared service time for them.
//! 2. **Order**: nearest neighbour from the start by rest-to-rest flight time, then 2-opt on the
//!    closed tour.
//! 3. **Flight**: fly each leg at V_max within a_max ([`crate::manoeuvre::fly_towards`]), hover at full
//!    power until the stop's GUs have their payload (as acknowledged), then go on. If a stop makes
//!    no progress for `stall_s` (the planning channel was wrong there), its unfinished GUs are
//!    left for a fallback pass that visits each unfinished GU from straight above at H_min — a
//!    vertical path from a street is never blocked by a building — then the UAV returns.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::a2g::received_power_dbm;
use crate::channel::ChannelModel;
use crate::kinematics::min_travel_time_s;
use crate::manoeuvre::{fly_towards, hover};
use crate::mission::{
    ACTION_DIM, MissionParams, Planner, PlannerInput, gu_finished, remaining_bits,
};
use crate::service::shared_service_time_s;

/// Settings of the heuristic planner.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeuristicConfig {
    /// Horizontal spacing of candidate service points, m.
    pub grid_m: f64,
    /// Number of candidate altitudes from H_min to H_max.
    pub altitude_levels: usize,
    /// Received-power margin over P_min a candidate needs to count as covering a GU, dB.
    pub margin_db: f64,
    /// Give up a stop after this long without any of its GUs receiving data, s.
    pub stall_s: f64,
    /// Distance at which a stop counts as reached, m.
    pub arrive_m: f64,
}

impl Default for HeuristicConfig {
    fn default() -> Self {
        HeuristicConfig {
            grid_m: 50.0,
            altitude_levels: 5,
            margin_db: 3.0,
            stall_s: 3.0,
            arrive_m: 1.0,
        }
    }
}

/// One planned stop.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stop {
    pub pos_enu_m: Vector3<f64>,
    /// GUs this stop is meant to serve.
    pub gus: Vec<usize>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Tour,
    Fallback,
    Return,
}

/// The hover-and-fly planner.
#[derive(Debug, Clone)]
pub struct HeuristicPlanner {
    cfg: HeuristicConfig,
    name: String,
    stops: Vec<Stop>,
    next: usize,
    phase: Phase,
    arrived_at_s: Option<f64>,
    last_progress_s: f64,
    last_delivered: Vec<f64>,
    /// GUs the fallback pass gave up on.
    abandoned: Vec<bool>,
    /// Closed-tour rule ([`crate::planners::closed_tour`]): per tour stop, the bits each GU is
    /// predicted to receive on the rest of the way home; a stop's GU needs no more hovering once
    /// its remaining payload is within `credit_share` of that.
    way_home_bits: Option<Vec<Vec<f64>>>,
    credit_share: f64,
}

impl HeuristicPlanner {
    /// Plans the tour for `gus` with `channel` as the planning channel.
    pub fn plan(
        params: &MissionParams,
        gus: &[Vector3<f64>],
        channel: &dyn ChannelModel,
        cfg: HeuristicConfig,
    ) -> Self {
        let stops = order_stops(
            params,
            &params.start_enu_m,
            cover(params, gus, channel, &cfg),
        );
        HeuristicPlanner {
            cfg,
            name: format!("heuristic[{}]", channel.name()),
            stops,
            next: 0,
            phase: Phase::Tour,
            arrived_at_s: None,
            last_progress_s: 0.0,
            last_delivered: vec![0.0; gus.len()],
            abandoned: vec![false; gus.len()],
            way_home_bits: None,
            credit_share: 0.0,
        }
    }

    /// A planner over the tour `stops` (in flight order) that leaves a stop as soon as every
    /// unfinished GU of it is within `credit_share · way_home_bits[stop][gu]` of its payload:
    /// the closed-tour rule of [`crate::planners::closed_tour`].
    pub fn with_tour(
        cfg: HeuristicConfig,
        name: String,
        stops: Vec<Stop>,
        n_gus: usize,
        way_home_bits: Vec<Vec<f64>>,
        credit_share: f64,
    ) -> Self {
        HeuristicPlanner {
            stops,
            way_home_bits: Some(way_home_bits),
            credit_share,
            ..Self::fallback_only(n_gus, name, cfg)
        }
    }

    /// No tour: the first step starts the fallback pass (each unfinished GU visited from straight
    /// above, nearest first, then the return). What a planner whose own plan has run out hands
    /// over to.
    pub fn fallback_only(n_gus: usize, name: String, cfg: HeuristicConfig) -> Self {
        HeuristicPlanner {
            cfg,
            name,
            stops: vec![],
            next: 0,
            phase: Phase::Tour,
            arrived_at_s: None,
            last_progress_s: 0.0,
            last_delivered: vec![0.0; n_gus],
            abandoned: vec![false; n_gus],
            way_home_bits: None,
            credit_share: 0.0,
        }
    }

    /// The planned stops, in flight order.
    pub fn stops(&self) -> &[Stop] {
        &self.stops
    }

    fn unfinished(&self, i: &PlannerInput<'_>, gu: usize) -> bool {
        !gu_finished(i.delivered_bits[gu], i.params.payload_bits)
    }

    /// Moves on to the fallback pass: a stop above every GU still unfinished, nearest first.
    fn start_fallback(&mut self, i: &PlannerInput<'_>) {
        let h = i.params.fence.min_enu_m[2];
        let stops: Vec<Stop> = (0..i.gus_enu_m.len())
            .filter(|&g| self.unfinished(i, g) && !self.abandoned[g])
            .map(|g| Stop {
                pos_enu_m: overhead(&i.gus_enu_m[g], h, &i.params.fence),
                gus: vec![g],
            })
            .collect();
        self.stops = order_stops(i.params, &i.state.pos_enu_m, stops);
        self.next = 0;
        self.phase = Phase::Fallback;
        self.arrived_at_s = None;
    }
}

/// The point straight above `gu` at altitude `h_m`, inside the fence.
pub(crate) fn overhead(
    gu: &Vector3<f64>,
    h_m: f64,
    fence: &crate::kinematics::FlightBox,
) -> Vector3<f64> {
    fence.clamp(&Vector3::new(gu.x, gu.y, h_m))
}

impl Planner for HeuristicPlanner {
    fn name(&self) -> &str {
        &self.name
    }

    fn act(&mut self, i: &PlannerInput<'_>) -> [f64; ACTION_DIM] {
        // Which GUs acknowledged data since the last step (the stall watchdog's evidence).
        let progressed: Vec<bool> = i
            .delivered_bits
            .iter()
            .zip(&self.last_delivered)
            .map(|(now, before)| now > before)
            .collect();
        self.last_delivered.copy_from_slice(i.delivered_bits);
        loop {
            match self.phase {
                Phase::Return => return fly_towards(i.state, &i.params.start_enu_m, i.params),
                Phase::Tour | Phase::Fallback => {
                    let Some(stop) = self.stops.get(self.next).cloned() else {
                        if self.phase == Phase::Tour {
                            self.start_fallback(i);
                        } else {
                            self.phase = Phase::Return;
                        }
                        continue;
                    };
                    let waiting: Vec<usize> = stop
                        .gus
                        .iter()
                        .copied()
                        .filter(|&g| self.unfinished(i, g))
                        .collect();
                    if waiting.is_empty() {
                        self.next += 1;
                        self.arrived_at_s = None;
                        continue;
                    }
                    if (i.state.pos_enu_m - stop.pos_enu_m).norm() > self.cfg.arrive_m {
                        return fly_towards(i.state, &stop.pos_enu_m, i.params);
                    }
                    // Closed tour, at the stop: hover only for GUs the way home will not finish.
                    if let (Some(w), Phase::Tour) = (&self.way_home_bits, self.phase)
                        && let Some(credit) = w.get(self.next)
                        && waiting.iter().all(|&g| {
                            remaining_bits(i.delivered_bits[g], i.params.payload_bits)
                                <= self.credit_share * credit[g]
                        })
                    {
                        self.next += 1;
                        self.arrived_at_s = None;
                        continue;
                    }
                    let arrived = *self.arrived_at_s.get_or_insert(i.t_s);
                    // Only data for this stop's own GUs counts as progress here.
                    if waiting.iter().any(|&g| progressed[g]) {
                        self.last_progress_s = i.t_s;
                    }
                    let quiet_since = self.last_progress_s.max(arrived);
                    if i.t_s - quiet_since >= self.cfg.stall_s {
                        if self.phase == Phase::Fallback {
                            for &g in &waiting {
                                self.abandoned[g] = true;
                            }
                        }
                        self.next += 1;
                        self.arrived_at_s = None;
                        continue;
                    }
                    return hover(i.state);
                }
            }
        }
    }
}

/// Greedy set cover over the candidate service points.
pub(crate) fn cover(
    params: &MissionParams,
    gus: &[Vector3<f64>],
    channel: &dyn ChannelModel,
    cfg: &HeuristicConfig,
) -> Vec<Stop> {
    let f = &params.fence;
    let n_xy = ((f.max_enu_m[0] - f.min_enu_m[0]) / cfg.grid_m).floor() as usize + 1;
    let levels = cfg.altitude_levels.max(1);
    let mut candidates: Vec<Vector3<f64>> = vec![];
    for l in 0..levels {
        let z = if levels == 1 {
            f.min_enu_m[2]
        } else {
            f.min_enu_m[2] + (f.max_enu_m[2] - f.min_enu_m[2]) * l as f64 / (levels - 1) as f64
        };
        for j in 0..n_xy {
            for k in 0..n_xy {
                candidates.push(Vector3::new(
                    f.min_enu_m[0] + k as f64 * cfg.grid_m,
                    f.min_enu_m[1] + j as f64 * cfg.grid_m,
                    z,
                ));
            }
        }
    }
    candidates.extend(gus.iter().map(|g| overhead(g, f.min_enu_m[2], f)));
    // Predicted received power at P_max from every candidate to every GU.
    let mut loss = vec![0.0; gus.len()];
    let rx: Vec<Vec<f64>> = candidates
        .iter()
        .map(|c| {
            channel.loss_db_batch(c, gus, &mut loss);
            loss.iter()
                .map(|l| received_power_dbm(params.p_max_dbm, *l))
                .collect()
        })
        .collect();
    let threshold = params.p_min_dbm + cfg.margin_db;
    let mut uncovered: Vec<bool> = vec![true; gus.len()];
    let mut stops = vec![];
    while uncovered.iter().any(|u| *u) {
        let mut best: Option<(usize, f64, usize)> = None; // (count, -service, candidate)
        for (c, row) in rx.iter().enumerate() {
            let served: Vec<f64> = (0..gus.len())
                .filter(|&g| uncovered[g] && row[g] >= threshold)
                .map(|g| row[g])
                .collect();
            if served.is_empty() {
                continue;
            }
            let service = shared_service_time_s(
                &served,
                params.p_min_dbm,
                params.bandwidth_hz,
                params.noise_figure_db,
                params.payload_bits,
            )
            .unwrap_or(f64::INFINITY);
            if best.is_none_or(|(n, s, _)| (served.len(), -service) > (n, s)) {
                best = Some((served.len(), -service, c));
            }
        }
        let Some((_, _, c)) = best else {
            // The planning channel predicts no point serves these GUs: send the UAV above each.
            for (g, u) in uncovered.iter_mut().enumerate() {
                if *u {
                    stops.push(Stop {
                        pos_enu_m: overhead(&gus[g], f.min_enu_m[2], f),
                        gus: vec![g],
                    });
                    *u = false;
                }
            }
            break;
        };
        let served: Vec<usize> = (0..gus.len())
            .filter(|&g| uncovered[g] && rx[c][g] >= threshold)
            .collect();
        for &g in &served {
            uncovered[g] = false;
        }
        stops.push(Stop {
            pos_enu_m: candidates[c],
            gus: served,
        });
    }
    stops
}

/// Nearest neighbour from `from`, then 2-opt, on the path `from` → stops → start (the mission
/// always ends at the start), with rest-to-rest flight time as the metric.
pub(crate) fn order_stops(
    params: &MissionParams,
    from: &Vector3<f64>,
    stops: Vec<Stop>,
) -> Vec<Stop> {
    let t = |a: &Vector3<f64>, b: &Vector3<f64>| {
        min_travel_time_s(
            (a - b).norm(),
            params.limits.v_max_mps,
            params.limits.a_max_mps2,
        )
    };
    let (start, end) = (*from, params.start_enu_m);
    let mut pending = stops;
    let mut tour: Vec<Stop> = vec![];
    let mut here = start;
    while !pending.is_empty() {
        let (k, _) = pending
            .iter()
            .enumerate()
            .map(|(k, s)| (k, t(&here, &s.pos_enu_m)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((0, 0.0));
        let s = pending.swap_remove(k);
        here = s.pos_enu_m;
        tour.push(s);
    }
    // 2-opt over the path [from, tour..., start].
    let pos = |tour: &[Stop], k: usize| {
        if k == 0 {
            start
        } else if k == tour.len() + 1 {
            end
        } else {
            tour[k - 1].pos_enu_m
        }
    };
    let mut improved = true;
    while improved {
        improved = false;
        let m = tour.len();
        for a in 0..m {
            for b in a + 1..m {
                // Reverse tour[a..=b]: edges (a, a+1) and (b+1, b+2) in path indices.
                let (p0, p1, p2, p3) = (
                    pos(&tour, a),
                    pos(&tour, a + 1),
                    pos(&tour, b + 1),
                    pos(&tour, b + 2),
                );
                let delta = t(&p0, &p2) + t(&p1, &p3) - t(&p0, &p1) - t(&p2, &p3);
                if delta < -1e-9 {
                    tour[a..=b].reverse();
                    improved = true;
                }
            }
        }
    }
    tour
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::channel::A2gChannel;
    use crate::env::{EnvConfig, MissionEnv};
    use crate::evaluate::evaluate;
    use crate::rollout::run_mission;
    use crate::scenario::Scenario;
    use std::sync::Arc;

    #[test]
    fn two_opt_untangles_a_crossed_tour() {
        let world = Scenario::paper().build().expect("world");
        let env = MissionEnv::new(
            &world,
            A2gChannel {
                params: world.a2g,
                carrier_hz: 2e9,
            },
            EnvConfig::default(),
        )
        .expect("env");
        let p = env.params();
        let stop = |x: f64, y: f64| Stop {
            pos_enu_m: Vector3::new(x, y, 250.0),
            gus: vec![],
        };
        // Corners of a square: any crossing order is longer than the perimeter.
        let tour = order_stops(
            p,
            &p.start_enu_m,
            vec![stop(0.0, 800.0), stop(800.0, 0.0), stop(800.0, 800.0)],
        );
        let order: Vec<(f64, f64)> = tour
            .iter()
            .map(|s| (s.pos_enu_m.x, s.pos_enu_m.y))
            .collect();
        assert!(
            order == vec![(0.0, 800.0), (800.0, 800.0), (800.0, 0.0)]
                || order == vec![(800.0, 0.0), (800.0, 800.0), (0.0, 800.0)],
            "{order:?}"
        );
    }

    #[test]
    fn completes_the_paper_mission_under_the_truth() {
        let world = Scenario::paper().build().expect("world");
        let a2g = A2gChannel {
            params: world.a2g,
            carrier_hz: world.scenario.radio.carrier_hz,
        };
        let truth: Arc<dyn ChannelModel> = Arc::new(world.truth.clone());
        let probe = MissionEnv::new(&world, &a2g, EnvConfig::default()).expect("env");
        let lb = crate::bounds::mission_lower_bound(
            probe.params(),
            &world.gus_enu_m,
            truth.as_ref(),
            25.0,
            crate::bounds::BoundConfig::default(),
        );
        assert!(lb.mission_s.is_finite() && lb.mission_s > 0.0);
        for planning in [&a2g as &dyn ChannelModel, truth.as_ref()] {
            let mut env = MissionEnv::new(&world, planning, EnvConfig::default())
                .expect("env")
                .with_delivery_channel(truth.clone());
            let mut planner = HeuristicPlanner::plan(
                env.params(),
                &world.gus_enu_m,
                planning,
                HeuristicConfig::default(),
            );
            let log = run_mission(&mut env, &mut planner).expect("run");
            assert!(log.terminated, "{} did not complete", planner.name());
            let ev = evaluate(
                &log.trajectory,
                env.params(),
                &world.gus_enu_m,
                truth.as_ref(),
                25.0,
            );
            assert!(ev.success, "{ev:?}");
            assert!(
                ev.margins.speed_mps >= -1e-9
                    && ev.margins.accel_mps2 >= -1e-9
                    && ev.margins.fence_m >= -1e-9,
                "{:?}",
                ev.margins
            );
            assert_eq!(
                ev.mission_time_s,
                log.trajectory.points.last().map(|p| p.t_s)
            );
        }
    }
}
