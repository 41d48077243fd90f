//! A hover-and-fly planner in the spirit of Zeng, Xu & Zhang's completion-time minimisation
//! (TSP with neighbourhoods): the reference every learned planner must beat.
//!
//! 1. **Service points** ([`crate::tour::cover`]): greedy set cover of the GUs by candidate
//!    points on a grid over the flight box, by the planning channel's predicted received power.
//! 2. **Order** ([`crate::tour::order_stops`]): nearest neighbour from the start by rest-to-rest
//!    flight time, then 2-opt on the closed tour.
//! 3. **Flight**: fly each leg at V_max within a_max ([`crate::manoeuvre::fly_towards`]), hover at full
//!    power until the stop's GUs have their payload (as acknowledged), then go on. If a stop makes
//!    no progress for `stall_s` (the planning channel was wrong there), its unfinished GUs are
//!    left for a fallback pass that visits each unfinished GU from straight above at H_min — a
//!    vertical path from a street is never blocked by a building — then the UAV returns.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::channel::ChannelModel;
use crate::manoeuvre::{fly_towards, hover};
use crate::mission::{
    ACTION_DIM, MissionParams, PlannedStop, Planner, PlannerInput, StopPlan, gu_finished,
    stop_pending,
};
use crate::tour::{CoverGrid, Stop, cover, order_stops, overhead};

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
        let g = CoverGrid::default();
        HeuristicConfig {
            grid_m: g.grid_m,
            altitude_levels: g.altitude_levels,
            margin_db: g.margin_db,
            stall_s: 3.0,
            arrive_m: 1.0,
        }
    }
}

impl HeuristicConfig {
    /// The service-point candidates and cover margin of these settings.
    pub fn cover_grid(&self) -> CoverGrid {
        CoverGrid {
            grid_m: self.grid_m,
            altitude_levels: self.altitude_levels,
            margin_db: self.margin_db,
        }
    }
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
            cover(params, gus, channel, &cfg.cover_grid()),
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

    /// The closed tour's stops with the credit it leaves each by ([`stop_pending`]), from the
    /// first: what the stops target follows ([`crate::mission::TargetRule::Stops`]). Without a
    /// way-home credit (the original heuristic) every credit is 0: the tour hovers until each GU
    /// is finished.
    pub fn stop_plan(&self, params: &MissionParams) -> StopPlan {
        let stops = self
            .stops
            .iter()
            .enumerate()
            .map(|(s, stop)| PlannedStop {
                pos_enu_m: stop.pos_enu_m,
                gus: stop.gus.clone(),
                credit_bits: stop
                    .gus
                    .iter()
                    .map(|&g| {
                        let w = self.way_home_bits.as_ref().and_then(|w| w.get(s));
                        w.and_then(|w| w.get(g))
                            .map_or(0.0, |b| self.credit_share * b)
                    })
                    .collect(),
            })
            .collect();
        StopPlan::new(stops, params)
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
                        && !waiting.iter().any(|&g| {
                            stop_pending(
                                i.delivered_bits[g],
                                i.params.payload_bits,
                                self.credit_share * credit[g],
                            )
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
