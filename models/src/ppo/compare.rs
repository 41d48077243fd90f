//! The held-out comparison behind `ckmpilot-train eval-policy`: every method flies every layout
//! in the mission environment with its own planning channel (what it observes and plans with)
//! while the ground truth decides delivery, and the trajectory is scored under the truth against
//! the layout's lower bound ([`planner::bounds::mission_lower_bound`]).

use std::sync::Arc;

use anyhow::{Context, Result};
use nalgebra::Vector3;
use rayon::prelude::*;
use serde::Serialize;

use planner::bounds::{BoundConfig, mission_lower_bound};
use planner::channel::ChannelModel;
use planner::env::MissionEnv;
use planner::evaluate::evaluate;
use planner::mission::MissionParams;
use planner::mission::Planner;
use planner::rollout::run_mission;
use planner::scenario::World;

/// Builds a method's planner for one layout.
pub type MakePlanner = dyn Fn(&[Vector3<f64>]) -> Result<Box<dyn Planner>> + Sync;

/// One contender.
pub struct Method {
    pub name: String,
    /// What it observes and plans with.
    pub planning: Arc<dyn ChannelModel>,
    pub make: Box<MakePlanner>,
}

impl std::fmt::Debug for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Method")
            .field("name", &self.name)
            .field("planning", &self.planning.name())
            .finish_non_exhaustive()
    }
}

/// One method on one layout.
#[derive(Debug, Clone, Serialize)]
pub struct LayoutResult {
    pub layout: usize,
    pub method: String,
    pub success: bool,
    /// Under the ground truth; `None` if the mission did not complete.
    pub mission_time_s: Option<f64>,
    pub payload_complete_s: Option<f64>,
    pub lower_bound_s: f64,
    pub ratio_to_bound: Option<f64>,
    /// Why it failed ([`planner::evaluate::Evaluation::failure`]).
    pub failure: Option<String>,
    /// Steps flown by the policy's stall guard rather than by the policy, and all steps.
    pub rescue_steps: u64,
    pub steps: usize,
}

/// One method over all layouts.
#[derive(Debug, Clone, Serialize)]
pub struct MethodSummary {
    pub method: String,
    pub planning_channel: String,
    pub layouts: usize,
    pub success_rate: f64,
    /// Mean mission time of the successful missions, s (NaN → null if none).
    pub mean_mission_time_s: Option<f64>,
    /// Mean over all layouts with a failed mission counted as T_max, s.
    pub mean_time_failures_at_t_max_s: f64,
    /// Mean ratio of mission time to the layout's lower bound, successful missions.
    pub mean_ratio_to_bound: Option<f64>,
    /// Missions in which the stall guard flew at all, and its share of all steps flown.
    pub rescued_missions: usize,
    pub rescue_step_share: f64,
}

/// The whole comparison.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    pub layouts: usize,
    pub layout_seed: u64,
    pub t_max_s: f64,
    pub mean_lower_bound_s: f64,
    pub methods: Vec<MethodSummary>,
    pub rows: Vec<LayoutResult>,
}

fn mean(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

/// Flies every method on every layout (`layouts` from [`planner::layouts::held_out`] with
/// `layout_seed`).
pub fn compare(
    world: &World,
    layouts: &[Vec<Vector3<f64>>],
    layout_seed: u64,
    methods: &[Method],
) -> Result<Comparison> {
    let params = MissionParams::from_world(world);
    let env_cfg = world.scenario.env;
    let truth: Arc<dyn ChannelModel> = Arc::new(world.truth.clone());
    let bounds: Vec<f64> = layouts
        .par_iter()
        .map(|gus| {
            mission_lower_bound(
                &params,
                gus,
                truth.as_ref(),
                env_cfg.return_radius_m,
                BoundConfig::default(),
            )
            .mission_s
        })
        .collect();
    let mut rows = vec![];
    let mut methods_out = vec![];
    for m in methods {
        let mut env = MissionEnv::new(world, m.planning.clone(), env_cfg)
            .context("the evaluation environment")?
            .with_delivery_channel(truth.clone());
        let mut mine = vec![];
        for (k, gus) in layouts.iter().enumerate() {
            env.reset(gus.clone())?;
            let mut planner = (m.make)(gus).with_context(|| format!("{} on layout {k}", m.name))?;
            let log = run_mission(&mut env, planner.as_mut())
                .with_context(|| format!("{} on layout {k}", m.name))?;
            let e = evaluate(
                &log.trajectory,
                &params,
                gus,
                truth.as_ref(),
                env_cfg.return_radius_m,
            );
            let time = e.mission_time_s.filter(|_| e.success);
            mine.push(LayoutResult {
                layout: k,
                method: m.name.clone(),
                success: e.success,
                mission_time_s: time,
                payload_complete_s: e.payload_complete_s,
                lower_bound_s: bounds[k],
                ratio_to_bound: time.map(|t| t / bounds[k]),
                failure: e.failure(params.payload_bits),
                rescue_steps: planner.rescue_steps(),
                steps: log.trajectory.points.len(),
            });
        }
        let n = mine.len().max(1) as f64;
        methods_out.push(MethodSummary {
            method: m.name.clone(),
            planning_channel: m.planning.name().to_owned(),
            layouts: mine.len(),
            success_rate: mine.iter().filter(|r| r.success).count() as f64 / n,
            mean_mission_time_s: mean(mine.iter().filter_map(|r| r.mission_time_s)),
            mean_time_failures_at_t_max_s: mine
                .iter()
                .map(|r| r.mission_time_s.unwrap_or(params.t_max_s))
                .sum::<f64>()
                / n,
            mean_ratio_to_bound: mean(mine.iter().filter_map(|r| r.ratio_to_bound)),
            rescued_missions: mine.iter().filter(|r| r.rescue_steps > 0).count(),
            rescue_step_share: mine.iter().map(|r| r.rescue_steps).sum::<u64>() as f64
                / mine.iter().map(|r| r.steps).sum::<usize>().max(1) as f64,
        });
        rows.extend(mine);
    }
    Ok(Comparison {
        layouts: layouts.len(),
        layout_seed,
        t_max_s: params.t_max_s,
        mean_lower_bound_s: mean(bounds.iter().copied()).unwrap_or(f64::NAN),
        methods: methods_out,
        rows,
    })
}

/// The summary table as markdown.
pub fn render(c: &Comparison) -> String {
    let f = |v: Option<f64>, p: usize| v.map_or("–".to_string(), |x| format!("{x:.p$}"));
    let mut s = format!(
        "# Held-out comparison: {} layouts (seed {}), scored under the ground truth\n\n\
         Mean lower bound {:.1} s; failures count as T_max = {:.0} s in the second time column.\n\n\
         | method | planning channel | success | mean mission time (s) | mean time, failures at T_max (s) | mean ratio to bound | stall guard: missions, share of steps |\n\
         |---|---|---|---|---|---|---|\n",
        c.layouts, c.layout_seed, c.mean_lower_bound_s, c.t_max_s
    );
    for m in &c.methods {
        s.push_str(&format!(
            "| {} | {} | {:.0} % | {} | {:.1} | {} | {}, {:.1} % |\n",
            m.method,
            m.planning_channel,
            100.0 * m.success_rate,
            f(m.mean_mission_time_s, 1),
            m.mean_time_failures_at_t_max_s,
            f(m.mean_ratio_to_bound, 2),
            m.rescued_missions,
            100.0 * m.rescue_step_share,
        ));
    }
    s
}
