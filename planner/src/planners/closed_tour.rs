//! The closed-tour heuristic: the hover-and-fly planner of [`crate::planners::heuristic`] with
//! the way home counted. The original flies its tour and hovers at each stop until the stop's GUs
//! are served, then flies home with nothing left to deliver (on the paper layout the payload is
//! in at 38 s and the mission ends at 62 s). Here:
//! 1. the same service points and the same closed tour (nearest neighbour + 2-opt from the start
//!    back to the start);
//! 2. for every stop, the bits each GU is predicted to receive, under the planning channel, on
//!    the rest of the tour flown without hovering and on the way home ([`way_home_bits`]); at a
//!    stop the UAV hovers only until every one of its unfinished GUs is within
//!    `credit_share` of its payload by that prediction, leaving the rest to the way back;
//! 3. both directions of the tour are rehearsed under the planning channel and the faster kept.
//!
//! The prediction assumes every GU still needs data (the bandwidth is shared by all GUs in
//! range), so it errs low; `credit_share < 1` discounts it further because the planning channel
//! is not the truth. Whatever the way home does not finish, the fallback pass still serves.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::channel::ChannelModel;
use crate::env::{EnvConfig, MissionEnv};
use crate::manoeuvre::fly_towards;
use crate::mission::{MissionParams, StopPlan, TargetRule, Visits};
use crate::planners::heuristic::{HeuristicConfig, HeuristicPlanner};
use crate::rollout::run_mission;
use crate::tour::{Stop, cover, order_stops};

/// Settings of the closed-tour rule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClosedTourConfig {
    pub heuristic: HeuristicConfig,
    /// Share of the predicted way-home delivery a stop may count on, in [0, 1] (0: the
    /// original heuristic's hovering). 1 by measurement: on three sets of 20 tuning layouts
    /// (seeds 7, 8, 9, not the evaluation's), planning with the shipped KD-CKM and scored under
    /// the truth, the mean mission time was 57.9/59.3/58.4 s at 1.0 against 58.4/60.1/59.1 s at
    /// 0.5 and 58.7/60.4/59.6 s at 0 (the direction choice alone), with no failure; the original
    /// heuristic took 64.3/61.2/62.7 s.
    pub credit_share: f64,
}

impl Default for ClosedTourConfig {
    fn default() -> Self {
        ClosedTourConfig {
            heuristic: HeuristicConfig::default(),
            credit_share: 1.0,
        }
    }
}

/// The mission `params` with `gus` under `channel` deciding delivery too: where the planner
/// rehearses (a slot for every GU).
fn rehearsal_env<'a>(
    params: MissionParams,
    gus: &[Vector3<f64>],
    channel: &'a dyn ChannelModel,
) -> Option<MissionEnv<&'a dyn ChannelModel>> {
    let cfg = EnvConfig {
        max_gus: gus.len().max(1),
        ..EnvConfig::default()
    };
    MissionEnv::with_params(params, gus.to_vec(), channel, cfg).ok()
}

/// Bits each GU receives, under `channel` and the mission's delivery rule, while the UAV flies
/// from `from` (at rest) through `via` and home without hovering: a fresh mission whose payload
/// counters start at 0, so every GU in range shares the band.
pub fn path_delivery_bits(
    params: &MissionParams,
    gus: &[Vector3<f64>],
    channel: &dyn ChannelModel,
    from: &Vector3<f64>,
    via: &[Vector3<f64>],
    arrive_m: f64,
) -> Vec<f64> {
    let home = params.start_enu_m;
    let p = MissionParams {
        start_enu_m: *from,
        ..params.clone()
    };
    let Some(mut env) = rehearsal_env(p, gus, channel) else {
        return vec![0.0; gus.len()];
    };
    let max_steps = (params.t_max_s / params.dt_s).ceil() as usize;
    let mut steps = 0;
    'legs: for target in via.iter().chain(std::iter::once(&home)) {
        while (env.state().pos_enu_m - target).norm() > arrive_m {
            let a = fly_towards(env.state(), target, env.params());
            if steps >= max_steps || env.step(&a).is_err() || env.is_done() {
                break 'legs;
            }
            steps += 1;
        }
    }
    env.delivered_bits().to_vec()
}

/// For each stop of `tour`, [`path_delivery_bits`] from it over the rest of the tour and home.
pub fn way_home_bits(
    params: &MissionParams,
    gus: &[Vector3<f64>],
    channel: &dyn ChannelModel,
    tour: &[Stop],
    arrive_m: f64,
) -> Vec<Vec<f64>> {
    (0..tour.len())
        .map(|s| {
            let via: Vec<Vector3<f64>> = tour[s + 1..].iter().map(|t| t.pos_enu_m).collect();
            path_delivery_bits(params, gus, channel, &tour[s].pos_enu_m, &via, arrive_m)
        })
        .collect()
}

/// The closed-tour planner for `gus`, planned with `channel`.
pub fn plan(
    params: &MissionParams,
    gus: &[Vector3<f64>],
    channel: &dyn ChannelModel,
    cfg: ClosedTourConfig,
) -> HeuristicPlanner {
    let h = cfg.heuristic;
    let tour = order_stops(
        params,
        &params.start_enu_m,
        cover(params, gus, channel, &h.cover_grid()),
    );
    let name = format!("closed-tour[{}]", channel.name());
    let build = |tour: Vec<Stop>| {
        let credit = way_home_bits(params, gus, channel, &tour, h.arrive_m);
        HeuristicPlanner::with_tour(h, name.clone(), tour, gus.len(), credit, cfg.credit_share)
    };
    let mut reversed = tour.clone();
    reversed.reverse();
    let candidates = [build(tour), build(reversed)];
    let rehearsed = |p: &HeuristicPlanner| -> f64 {
        let Some(mut env) = rehearsal_env(params.clone(), gus, channel) else {
            return f64::INFINITY;
        };
        let mut p = p.clone();
        match run_mission(&mut env, &mut p) {
            Ok(log) if log.terminated => log.trajectory.points.last().map_or(0.0, |q| q.t_s),
            _ => f64::INFINITY,
        }
    };
    let times: Vec<f64> = candidates.iter().map(rehearsed).collect();
    let best = usize::from(times[1] < times[0]);
    let [a, b] = candidates;
    if best == 0 { a } else { b }
}

/// The stops target's plan for `gus` ([`crate::mission::TargetRule::Stops`]): the stops of the
/// closed tour [`plan`]ned with `channel` (the default settings, as the expert of the
/// demonstrations flies it).
pub fn stop_plan(
    params: &MissionParams,
    gus: &[Vector3<f64>],
    channel: &dyn ChannelModel,
) -> StopPlan {
    plan(params, gus, channel, ClosedTourConfig::default()).stop_plan(params)
}

/// What `rule` picks its target by for `gus` ([`crate::mission::target_gu`]): for the stops
/// target, [`stop_plan`]; else [`crate::tour::visits_for`].
pub fn visits_for(
    rule: TargetRule,
    params: &MissionParams,
    gus: &[Vector3<f64>],
    channel: &dyn ChannelModel,
) -> Visits {
    crate::tour::visits_for(rule, params, gus)
        .unwrap_or_else(|| Visits::Stops(stop_plan(params, gus, channel)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::channel::ChannelModel;
    use crate::evaluate::evaluate;
    use crate::mission::Planner;
    use crate::scenario::Scenario;
    use std::sync::Arc;

    #[test]
    fn the_way_home_delivers_to_gus_near_the_start_and_nothing_to_gus_out_of_range() {
        let world = Scenario::paper().build().expect("world");
        let params = MissionParams::from_world(&world);
        let a2g = world.a2g_channel();
        let gus = [
            Vector3::new(60.0, 60.0, 1.5),
            Vector3::new(990.0, 990.0, 1.5),
        ];
        let from = Vector3::new(500.0, 0.0, 250.0);
        let bits = path_delivery_bits(&params, &gus, &a2g, &from, &[], 1.0);
        assert!(bits[0] > 1e6, "{bits:?}");
        assert_eq!(bits[1], 0.0, "{bits:?}");
        // With no credit the closed tour is the original heuristic's hovering.
        let zero = ClosedTourConfig {
            credit_share: 0.0,
            ..ClosedTourConfig::default()
        };
        let p = plan(&params, &world.gus_enu_m, &a2g, zero);
        let h = HeuristicPlanner::plan(&params, &world.gus_enu_m, &a2g, HeuristicConfig::default());
        let pos = |s: &[Stop]| s.iter().map(|s| s.pos_enu_m).collect::<Vec<_>>();
        let (mut a, b) = (pos(p.stops()), pos(h.stops()));
        if a != b {
            a.reverse();
        }
        assert_eq!(a, b, "same stops, one direction or the other");
    }

    #[test]
    fn the_closed_tour_is_faster_on_the_paper_layout_and_still_completes_under_the_truth() {
        // Planning with the truth (the oracle), where the way-home prediction is right.
        let world = Scenario::paper().build().expect("world");
        let params = MissionParams::from_world(&world);
        let truth: Arc<dyn ChannelModel> = Arc::new(world.truth.clone());
        let planning = world.truth.clone();
        let fly = |p: &mut dyn Planner| {
            let mut env = MissionEnv::new(&world, &planning, EnvConfig::default())
                .expect("env")
                .with_delivery_channel(truth.clone());
            let log = run_mission(&mut env, p).expect("run");
            evaluate(
                &log.trajectory,
                &params,
                &world.gus_enu_m,
                truth.as_ref(),
                25.0,
            )
        };
        let mut closed = plan(
            &params,
            &world.gus_enu_m,
            &planning,
            ClosedTourConfig::default(),
        );
        assert!(closed.name().starts_with("closed-tour"));
        let mut old = HeuristicPlanner::plan(
            &params,
            &world.gus_enu_m,
            &planning,
            HeuristicConfig::default(),
        );
        let (c, o) = (fly(&mut closed), fly(&mut old));
        assert!(c.success && o.success, "{c:?} {o:?}");
        let (tc, to) = (
            c.mission_time_s.unwrap_or(f64::NAN),
            o.mission_time_s.unwrap_or(f64::NAN),
        );
        assert!(tc < to, "closed tour {tc} s vs heuristic {to} s");
    }
}
