//! `summary.json`: the record of one plan, scored under the ground truth.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::bounds::{BoundConfig, LowerBound, mission_lower_bound};
use crate::evaluate::{Evaluation, evaluate};
use crate::layouts::HeldOutLayout;
use crate::mission::MissionParams;
use crate::scenario::{Scenario, World};
use crate::trajectory::Trajectory;

/// SHA-256 (hex) of the resolved scenario as TOML: two plans with the same hash ran the same
/// scenario, seeds included.
pub fn scenario_hash(scenario: &Scenario) -> String {
    format!("{:x}", Sha256::digest(scenario.to_toml().as_bytes()))
}

/// The summary of a plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanSummary {
    pub planner: String,
    /// Channel the planner planned with.
    pub planning_channel: String,
    /// Channel that scored it (always the ground truth).
    pub scored_by: String,
    pub scenario: String,
    pub scenario_hash: String,
    pub success: bool,
    /// Mission time (complete and back), s; `null` if the mission did not complete.
    pub mission_time_s: Option<f64>,
    pub payload_complete_s: Option<f64>,
    pub lower_bound_s: f64,
    /// mission_time_s / lower_bound_s.
    pub ratio_to_lower_bound: Option<f64>,
    pub delivered_bits: Vec<f64>,
    pub payload_bits: f64,
    pub mean_throughput_bps: f64,
    /// Smallest margins to the speed (m/s), acceleration (m/s²), geofence (m), power (dB) and
    /// time (s) constraints.
    pub margins: serde_json::Value,
    pub lower_bound: serde_json::Value,
    /// Wall time to plan (build the planner), s.
    #[serde(default)]
    pub plan_time_s: Option<f64>,
    /// The planner's own report ([`crate::mission::Planner::planning_report`]).
    #[serde(default)]
    pub planner_report: Option<serde_json::Value>,
    /// The held-out layout flown instead of the scenario's GUs, if any (the scenario hash names
    /// the scenario, not the layout).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub layout: Option<HeldOutLayout>,
}

impl PlanSummary {
    pub fn new(
        scenario: &Scenario,
        planning_channel: &str,
        ev: &Evaluation,
        lb: &LowerBound,
    ) -> Self {
        PlanSummary {
            planner: ev.planner.clone(),
            planning_channel: planning_channel.to_owned(),
            scored_by: ev.channel.clone(),
            scenario: scenario.name.clone(),
            scenario_hash: scenario_hash(scenario),
            success: ev.success,
            mission_time_s: ev.mission_time_s,
            payload_complete_s: ev.payload_complete_s,
            lower_bound_s: lb.mission_s,
            ratio_to_lower_bound: ev.mission_time_s.map(|t| t / lb.mission_s),
            delivered_bits: ev.delivered_bits.clone(),
            payload_bits: scenario.mission.payload_bits,
            mean_throughput_bps: ev.mean_throughput_bps,
            margins: serde_json::to_value(ev.margins).unwrap_or_default(),
            lower_bound: serde_json::to_value(lb).unwrap_or_default(),
            plan_time_s: None,
            planner_report: None,
            layout: None,
        }
    }
}

/// A trajectory scored as `ckmpilot plan` scores it: under the world's ground truth, with the
/// mission's lower bound (also under the truth) and the summary built from both.
#[derive(Debug, Clone)]
pub struct Scored {
    pub evaluation: Evaluation,
    pub lower_bound: LowerBound,
    pub summary: PlanSummary,
}

/// [`score`] of a planner's flight, with its plan time and report in the summary.
pub fn score_plan(
    world: &World,
    planning_channel: &str,
    trajectory: &Trajectory,
    plan_time_s: f64,
    planner_report: Option<serde_json::Value>,
) -> Scored {
    let mut s = score(world, planning_channel, trajectory);
    s.summary.plan_time_s = Some(plan_time_s);
    s.summary.planner_report = planner_report;
    s
}

/// Scores `trajectory` (planned with the channel named `planning_channel`) in `world`.
pub fn score(world: &World, planning_channel: &str, trajectory: &Trajectory) -> Scored {
    let params = MissionParams::from_world(world);
    let radius_m = world.scenario.env.return_radius_m;
    let evaluation = evaluate(
        trajectory,
        &params,
        &world.gus_enu_m,
        &world.truth,
        radius_m,
    );
    let lower_bound = mission_lower_bound(
        &params,
        &world.gus_enu_m,
        &world.truth,
        radius_m,
        BoundConfig::default(),
    );
    let summary = PlanSummary::new(&world.scenario, planning_channel, &evaluation, &lower_bound);
    Scored {
        evaluation,
        lower_bound,
        summary,
    }
}
