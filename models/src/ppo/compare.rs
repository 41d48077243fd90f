//! The held-out comparison behind `ckmpilot-train eval-policy`: every method flies every layout
//! in the mission environment with its own planning channel (what it observes and plans with)
//! while the ground truth decides delivery, and the trajectory is scored under the truth against
//! the layout's lower bound ([`planner::bounds::mission_lower_bound`]).
//!
//! [`Judge::Planning`] scores each method under its own planning channel instead: delivery, the
//! score and the bound all by what the method believed. Against the truth's score that splits a
//! method's mission time into what its planning costs in the world it modelled and what the
//! model's errors add.

use std::path::Path;
use std::sync::Arc;

use anyhow::{Context, Result};
use nalgebra::Vector3;
use rayon::prelude::*;
use serde::Serialize;

use inference::policy::PolicyModel;
use planner::bounds::{BoundConfig, mission_lower_bound};
use planner::channel::ChannelModel;
use planner::env::MissionEnv;
use planner::evaluate::evaluate;
use planner::mission::MissionParams;
use planner::mission::{Planner, TargetRule};
use planner::planners::bcd::{BcdConfig, BcdVariant, plan_world};
use planner::planners::closed_tour::{self, ClosedTourConfig};
use planner::planners::heuristic::{HeuristicConfig, HeuristicPlanner};
use planner::rollout::run_mission;
use planner::scenario::World;

/// Builds a method's planner for one layout.
pub type MakePlanner = dyn Fn(&[Vector3<f64>]) -> Result<Box<dyn Planner>> + Sync;

/// A method's planner: the hover-and-fly heuristic planned with `channel`.
pub fn heuristic_maker(world: &World, channel: Arc<dyn ChannelModel>) -> Box<MakePlanner> {
    let params = MissionParams::from_world(world);
    Box::new(move |gus: &[Vector3<f64>]| {
        Ok(Box::new(HeuristicPlanner::plan(
            &params,
            gus,
            channel.as_ref(),
            HeuristicConfig::default(),
        )) as Box<dyn Planner>)
    })
}

/// A method's planner: the closed-tour heuristic planned with `channel`.
pub fn closed_tour_maker(world: &World, channel: Arc<dyn ChannelModel>) -> Box<MakePlanner> {
    let params = MissionParams::from_world(world);
    Box::new(move |gus: &[Vector3<f64>]| {
        Ok(Box::new(closed_tour::plan(
            &params,
            gus,
            channel.as_ref(),
            ClosedTourConfig::default(),
        )) as Box<dyn Planner>)
    })
}

/// A method's planner: the paper's BCD/SCA baseline `variant` (los-BCD or los-BCD-loose), planned
/// with the A2G model and its default settings.
pub fn bcd_maker(world: &World, variant: BcdVariant) -> Box<MakePlanner> {
    let world = world.clone();
    Box::new(move |gus: &[Vector3<f64>]| {
        let (follower, _) = plan_world(&world, gus, variant, &BcdConfig::default())?;
        Ok(Box::new(follower) as Box<dyn Planner>)
    })
}

/// A method's planner: the exported policy in `path`, loaded once up front (so a bad file fails
/// before any flying) and afresh for every layout; a policy with the stops target gets the
/// closed tour's stops planned with `channel` for each layout (in its planning time).
pub fn policy_maker(
    world: &World,
    path: &Path,
    channel: Arc<dyn ChannelModel>,
) -> Result<Box<MakePlanner>> {
    let params = MissionParams::from_world(world);
    let env = world.scenario.env;
    let spec = planner::obs::ObsSpec::new(env.max_gus);
    let mission = planner::policy_card::TrainedFor::of(&params, env.power_range_db);
    let rule = PolicyModel::load(path, spec, &mission)
        .with_context(|| format!("loading the policy {}", path.display()))?
        .target_rule();
    let path = path.to_path_buf();
    Ok(Box::new(move |gus: &[Vector3<f64>]| {
        let model = PolicyModel::load(&path, spec, &mission)?;
        Ok(Box::new(match rule {
            Some(TargetRule::Stops) => model.with_visits(closed_tour::visits_for(
                TargetRule::Stops,
                &params,
                gus,
                channel.as_ref(),
            )),
            _ => model,
        }) as Box<dyn Planner>)
    }))
}

/// Which channel decides delivery and scores the trajectories.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Judge {
    /// The site's ground truth (the record).
    #[default]
    Truth,
    /// Each method's own planning channel: how it does in the world it believes.
    Planning,
}

impl Judge {
    /// What the report's title says the trajectories were scored under.
    pub fn describe(self) -> &'static str {
        match self {
            Judge::Truth => "scored under the ground truth",
            Judge::Planning => "scored under each method's own planning channel (not the truth)",
        }
    }
}

impl std::str::FromStr for Judge {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "truth" => Ok(Judge::Truth),
            "planning" => Ok(Judge::Planning),
            _ => Err(format!("{s:?} is not a judge: use truth or planning")),
        }
    }
}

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
    /// Under the judge (the ground truth by default); `None` if the mission did not complete.
    pub mission_time_s: Option<f64>,
    pub payload_complete_s: Option<f64>,
    /// Delivered bits over the mission time, under the judge (the paper's "throughput").
    pub mean_throughput_bps: f64,
    pub lower_bound_s: f64,
    pub ratio_to_bound: Option<f64>,
    /// Why it failed ([`planner::evaluate::Evaluation::failure`]), or why planning failed.
    pub failure: Option<String>,
    /// The planner could not plan at all (an optimiser found no feasible mission).
    pub planning_failed: bool,
    /// Wall time to build the planner (plan), s.
    pub plan_time_s: f64,
    /// The planner's own report ([`Planner::planning_report`]), if it has one.
    pub planner_report: Option<serde_json::Value>,
    /// Steps flown by the policy's stall guard rather than by the policy, and all steps.
    pub rescue_steps: u64,
    pub steps: usize,
    /// The flown track `(t, x, y, z)` (s, ENU m), kept when asked for.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub track: Vec<[f64; 4]>,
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
    /// Sample standard deviation of those, s (`None` below two).
    pub std_mission_time_s: Option<f64>,
    /// Mean over all layouts with a failed mission counted as T_max, s.
    pub mean_time_failures_at_t_max_s: f64,
    /// Mean and sample std of the throughput of the successful missions, bit/s.
    pub mean_throughput_bps: Option<f64>,
    pub std_throughput_bps: Option<f64>,
    /// Mean ratio of mission time to the layout's lower bound, successful missions.
    pub mean_ratio_to_bound: Option<f64>,
    pub mean_plan_time_s: f64,
    pub planning_failures: usize,
    /// Missions in which the stall guard flew at all, and its share of all steps flown.
    pub rescued_missions: usize,
    pub rescue_step_share: f64,
}

/// The whole comparison.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    /// What decided delivery and scored the trajectories.
    pub judge: Judge,
    pub layouts: usize,
    pub layout_seed: u64,
    pub t_max_s: f64,
    pub mean_lower_bound_s: f64,
    pub methods: Vec<MethodSummary>,
    /// Methods given once per training seed (`NAME #k`), over their seeds.
    pub seed_groups: Vec<SeedGroup>,
    pub rows: Vec<LayoutResult>,
}

pub(crate) fn mean(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

/// Sample standard deviation (`n − 1`), `None` below two values.
pub(crate) fn std(v: &[f64]) -> Option<f64> {
    let m = mean(v.iter().copied())?;
    (v.len() >= 2)
        .then(|| (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt())
}

/// Flies every method on every layout (`layouts` from [`planner::layouts::held_out`] with
/// `layout_seed`), layouts in parallel (the results do not depend on the thread count: each
/// layout has its own environment and planner). A planner that fails to plan counts as a
/// failed mission, with the reason; `keep_tracks` keeps every flown track. Scored under the
/// ground truth: [`compare_judged`] with [`Judge::Truth`].
pub fn compare(
    world: &World,
    layouts: &[Vec<Vector3<f64>>],
    layout_seed: u64,
    methods: &[Method],
    keep_tracks: bool,
) -> Result<Comparison> {
    compare_judged(
        world,
        layouts,
        layout_seed,
        methods,
        keep_tracks,
        Judge::Truth,
    )
}

/// The layouts' lower bounds under `channel`.
fn lower_bounds(
    params: &MissionParams,
    layouts: &[Vec<Vector3<f64>>],
    channel: &dyn ChannelModel,
    return_radius_m: f64,
) -> Vec<f64> {
    layouts
        .par_iter()
        .map(|gus| {
            mission_lower_bound(
                params,
                gus,
                channel,
                return_radius_m,
                BoundConfig::default(),
            )
            .mission_s
        })
        .collect()
}

/// [`compare`] with `judge` deciding delivery and scoring (the bounds too, so each ratio is
/// to the bound in the judged world; the report's mean bound is the truth's).
pub fn compare_judged(
    world: &World,
    layouts: &[Vec<Vector3<f64>>],
    layout_seed: u64,
    methods: &[Method],
    keep_tracks: bool,
    judge: Judge,
) -> Result<Comparison> {
    let params = MissionParams::from_world(world);
    let env_cfg = world.scenario.env;
    let truth: Arc<dyn ChannelModel> = Arc::new(world.truth.clone());
    let truth_bounds = lower_bounds(&params, layouts, truth.as_ref(), env_cfg.return_radius_m);
    // Under each method's own channel, the bounds once per channel (methods share the `Arc`).
    let mut planning_bounds: Vec<(Arc<dyn ChannelModel>, Vec<f64>)> = vec![];
    if judge == Judge::Planning {
        for m in methods {
            if !planning_bounds
                .iter()
                .any(|(c, _)| Arc::ptr_eq(c, &m.planning))
            {
                let b = lower_bounds(
                    &params,
                    layouts,
                    m.planning.as_ref(),
                    env_cfg.return_radius_m,
                );
                planning_bounds.push((m.planning.clone(), b));
            }
        }
    }
    let mut rows = vec![];
    let mut methods_out = vec![];
    for m in methods {
        let (judge_ch, bounds): (_, &[f64]) = match judge {
            Judge::Truth => (truth.clone(), &truth_bounds),
            Judge::Planning => (
                m.planning.clone(),
                planning_bounds
                    .iter()
                    .find(|(c, _)| Arc::ptr_eq(c, &m.planning))
                    .map_or(&truth_bounds, |(_, b)| b),
            ),
        };
        let mine: Vec<LayoutResult> = layouts
            .par_iter()
            .enumerate()
            .map(|(k, gus)| -> Result<LayoutResult> {
                let started = std::time::Instant::now();
                let planner = (m.make)(gus);
                let plan_time_s = started.elapsed().as_secs_f64();
                let mut planner = match planner {
                    Ok(p) => p,
                    Err(e) => {
                        return Ok(LayoutResult {
                            layout: k,
                            method: m.name.clone(),
                            success: false,
                            mission_time_s: None,
                            payload_complete_s: None,
                            mean_throughput_bps: 0.0,
                            lower_bound_s: bounds[k],
                            ratio_to_bound: None,
                            failure: Some(format!("planning failed: {e:#}")),
                            planning_failed: true,
                            plan_time_s,
                            planner_report: None,
                            rescue_steps: 0,
                            steps: 0,
                            track: vec![],
                        });
                    }
                };
                let mut env = MissionEnv::new(world, m.planning.clone(), env_cfg)
                    .context("the evaluation environment")?
                    .with_delivery_channel(judge_ch.clone());
                env.reset(gus.clone())?;
                let log = run_mission(&mut env, planner.as_mut())
                    .with_context(|| format!("{} on layout {k}", m.name))?;
                let e = evaluate(
                    &log.trajectory,
                    &params,
                    gus,
                    judge_ch.as_ref(),
                    env_cfg.return_radius_m,
                );
                let time = e.mission_time_s.filter(|_| e.success);
                let start = std::iter::once([
                    0.0,
                    params.start_enu_m.x,
                    params.start_enu_m.y,
                    params.start_enu_m.z,
                ]);
                Ok(LayoutResult {
                    layout: k,
                    method: m.name.clone(),
                    success: e.success,
                    mission_time_s: time,
                    payload_complete_s: e.payload_complete_s,
                    mean_throughput_bps: e.mean_throughput_bps,
                    lower_bound_s: bounds[k],
                    ratio_to_bound: time.map(|t| t / bounds[k]),
                    failure: e.failure(params.payload_bits),
                    planning_failed: false,
                    plan_time_s,
                    planner_report: planner.planning_report(),
                    rescue_steps: planner.rescue_steps(),
                    steps: log.trajectory.points.len(),
                    track: if keep_tracks {
                        start
                            .chain(
                                log.trajectory
                                    .points
                                    .iter()
                                    .map(|p| [p.t_s, p.pos_enu_m.x, p.pos_enu_m.y, p.pos_enu_m.z]),
                            )
                            .collect()
                    } else {
                        vec![]
                    },
                })
            })
            .collect::<Result<_>>()?;
        methods_out.push(summarise(m, &mine, params.t_max_s));
        rows.extend(mine);
    }
    let mut c = Comparison {
        judge,
        layouts: layouts.len(),
        layout_seed,
        t_max_s: params.t_max_s,
        mean_lower_bound_s: mean(truth_bounds.iter().copied()).unwrap_or(f64::NAN),
        methods: methods_out,
        seed_groups: vec![],
        rows,
    };
    c.seed_groups = seed_groups(&c);
    Ok(c)
}

/// The mean of mission times with every failed mission (`None`) counted at `t_max_s`; 0 for
/// no missions. The evaluation and the training's validation score by it.
pub fn mean_time_failures_at_t_max_s(
    times_s: impl ExactSizeIterator<Item = Option<f64>>,
    t_max_s: f64,
) -> f64 {
    let n = times_s.len().max(1) as f64;
    times_s.map(|t| t.unwrap_or(t_max_s)).sum::<f64>() / n
}

fn summarise(m: &Method, mine: &[LayoutResult], t_max_s: f64) -> MethodSummary {
    let n = mine.len().max(1) as f64;
    let ok: Vec<&LayoutResult> = mine.iter().filter(|r| r.success).collect();
    let times: Vec<f64> = ok.iter().filter_map(|r| r.mission_time_s).collect();
    let rates: Vec<f64> = ok.iter().map(|r| r.mean_throughput_bps).collect();
    MethodSummary {
        method: m.name.clone(),
        planning_channel: m.planning.name().to_owned(),
        layouts: mine.len(),
        success_rate: ok.len() as f64 / n,
        mean_mission_time_s: mean(times.iter().copied()),
        std_mission_time_s: std(&times),
        mean_time_failures_at_t_max_s: mean_time_failures_at_t_max_s(
            mine.iter().map(|r| r.mission_time_s),
            t_max_s,
        ),
        mean_throughput_bps: mean(rates.iter().copied()),
        std_throughput_bps: std(&rates),
        mean_ratio_to_bound: mean(mine.iter().filter_map(|r| r.ratio_to_bound)),
        mean_plan_time_s: mine.iter().map(|r| r.plan_time_s).sum::<f64>() / n,
        planning_failures: mine.iter().filter(|r| r.planning_failed).count(),
        rescued_missions: mine.iter().filter(|r| r.rescue_steps > 0).count(),
        rescue_step_share: mine.iter().map(|r| r.rescue_steps).sum::<u64>() as f64
            / mine.iter().map(|r| r.steps).sum::<usize>().max(1) as f64,
    }
}

/// The summary table as markdown.
pub fn render(c: &Comparison) -> String {
    let f = |v: Option<f64>, p: usize| v.map_or("–".to_string(), |x| format!("{x:.p$}"));
    let mut s = format!(
        "# Held-out comparison: {} layouts (seed {}), {}\n\n\
         Mean lower bound {:.1} s{}; failures count as T_max = {:.0} s in the second time column.\n\n\
         | method | planning channel | success | mean mission time (s) | mean time, failures at T_max (s) | mean ratio to bound | stall guard: missions, share of steps |\n\
         |---|---|---|---|---|---|---|\n",
        c.layouts,
        c.layout_seed,
        c.judge.describe(),
        c.mean_lower_bound_s,
        match c.judge {
            Judge::Truth => "",
            Judge::Planning => " (under the truth; each ratio is to the bound in its judged world)",
        },
        c.t_max_s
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
    let groups = &c.seed_groups;
    if !groups.is_empty() {
        s.push_str(
            "\n## Across training seeds\n\nEach run's mean over the layouts, then the mean ± sample \
             std over the runs. A run is one training seed, or for an ensemble one ensemble of \
             seeds trained apart.\n\n| method | runs | success | mean mission time (s) | mean \
             time, failures at T_max (s) |\n|---|---|---|---|---|\n",
        );
        for g in groups {
            s.push_str(&format!(
                "| {} | {} | {:.0} % | {} ± {} | {:.1} ± {} |\n",
                g.method,
                g.seeds,
                100.0 * g.success_rate,
                f(g.mean_mission_time_s, 1),
                f(g.std_mission_time_s, 1),
                g.mean_time_failures_at_t_max_s,
                f(g.std_time_failures_at_t_max_s, 1),
            ));
        }
    }
    s
}

/// Methods named `NAME #k` (one per training seed) summarised over their seeds.
#[derive(Debug, Clone, Serialize)]
pub struct SeedGroup {
    pub method: String,
    pub seeds: usize,
    /// Mean over the seeds of the success rate.
    pub success_rate: f64,
    /// Mean and sample std over the seeds of each seed's mean mission time (successes).
    pub mean_mission_time_s: Option<f64>,
    pub std_mission_time_s: Option<f64>,
    pub mean_time_failures_at_t_max_s: f64,
    pub std_time_failures_at_t_max_s: Option<f64>,
}

/// The `NAME #k` methods of `c` grouped by `NAME`, for groups of two or more.
pub fn seed_groups(c: &Comparison) -> Vec<SeedGroup> {
    let mut names: Vec<&str> = vec![];
    for m in &c.methods {
        if let Some((name, _)) = m.method.rsplit_once(" #")
            && !names.contains(&name)
        {
            names.push(name);
        }
    }
    names
        .into_iter()
        .filter_map(|name| {
            let ms: Vec<&MethodSummary> = c
                .methods
                .iter()
                .filter(|m| m.method.rsplit_once(" #").is_some_and(|(n, _)| n == name))
                .collect();
            let times: Vec<f64> = ms.iter().filter_map(|m| m.mean_mission_time_s).collect();
            let at_max: Vec<f64> = ms.iter().map(|m| m.mean_time_failures_at_t_max_s).collect();
            (ms.len() >= 2).then(|| SeedGroup {
                method: name.to_string(),
                seeds: ms.len(),
                success_rate: mean(ms.iter().map(|m| m.success_rate)).unwrap_or(0.0),
                mean_mission_time_s: (times.len() == ms.len())
                    .then(|| mean(times.iter().copied()))
                    .flatten(),
                std_mission_time_s: (times.len() == ms.len()).then(|| std(&times)).flatten(),
                mean_time_failures_at_t_max_s: mean(at_max.iter().copied()).unwrap_or(0.0),
                std_time_failures_at_t_max_s: std(&at_max),
            })
        })
        .collect()
}

#[cfg(test)]
mod seed_tests {
    use super::*;

    fn summary(method: &str, success_rate: f64, time: Option<f64>, at_max: f64) -> MethodSummary {
        MethodSummary {
            method: method.into(),
            planning_channel: "a2g".into(),
            layouts: 20,
            success_rate,
            mean_mission_time_s: time,
            std_mission_time_s: None,
            mean_time_failures_at_t_max_s: at_max,
            mean_throughput_bps: None,
            std_throughput_bps: None,
            mean_ratio_to_bound: None,
            mean_plan_time_s: 0.0,
            planning_failures: 0,
            rescued_missions: 0,
            rescue_step_share: 0.0,
        }
    }

    #[test]
    fn seeds_are_summarised_as_mean_and_std_of_their_means() {
        let c = Comparison {
            judge: Judge::Truth,
            layouts: 20,
            layout_seed: 1,
            t_max_s: 300.0,
            mean_lower_bound_s: 30.0,
            methods: vec![
                summary("ckm-PPO #1", 1.0, Some(70.0), 70.0),
                summary("ckm-PPO #2", 1.0, Some(80.0), 80.0),
                summary("ckm-PPO #3", 0.9, Some(90.0), 111.0),
                summary("heuristic (CKM)", 1.0, Some(63.0), 63.0),
                summary("a2g-PPO", 1.0, Some(81.0), 81.0),
            ],
            seed_groups: vec![],
            rows: vec![],
        };
        let g = seed_groups(&c);
        assert_eq!(g.len(), 1);
        assert_eq!((g[0].method.as_str(), g[0].seeds), ("ckm-PPO", 3));
        assert!((g[0].mean_mission_time_s.expect("mean") - 80.0).abs() < 1e-9);
        assert!((g[0].std_mission_time_s.expect("std") - 10.0).abs() < 1e-9);
        assert!((g[0].success_rate - 29.0 / 30.0).abs() < 1e-9);
        assert!((g[0].mean_time_failures_at_t_max_s - 87.0).abs() < 1e-9);
        let c = Comparison {
            seed_groups: g,
            ..c
        };
        assert!(render(&c).contains("| ckm-PPO | 3 | 97 % | 80.0 ± 10.0 | 87.0 ±"));
    }

    /// The judge decides delivery and the score: the heuristic planned with the A2G model is
    /// scored under the truth by default and under the A2G model with `Judge::Planning` (the
    /// model is optimistic on this site, so it believes it flies faster), and a method planning
    /// with the truth itself scores the same either way.
    #[test]
    fn the_judge_decides_delivery_and_score() -> Result<()> {
        let world = planner::scenario::Scenario::paper().build()?;
        let layouts = planner::layouts::held_out(&world, 2, 7).context("held-out layouts")?;
        let a2g: Arc<dyn ChannelModel> = Arc::new(world.a2g_channel());
        let truth: Arc<dyn ChannelModel> = Arc::new(world.truth.clone());
        let methods = [
            Method {
                name: "heuristic (A2G)".into(),
                planning: a2g.clone(),
                make: heuristic_maker(&world, a2g),
            },
            Method {
                name: "heuristic (truth)".into(),
                planning: truth.clone(),
                make: heuristic_maker(&world, truth),
            },
        ];
        let by_truth = compare(&world, &layouts, 7, &methods, false)?;
        let by_plan = compare_judged(&world, &layouts, 7, &methods, false, Judge::Planning)?;
        assert_eq!(
            (by_truth.judge, by_plan.judge),
            (Judge::Truth, Judge::Planning)
        );
        let time = |c: &Comparison, k: usize| c.methods[k].mean_time_failures_at_t_max_s;
        assert!(
            time(&by_plan, 0) < time(&by_truth, 0) - 1.0,
            "A2G-judged {} s, truth-judged {} s",
            time(&by_plan, 0),
            time(&by_truth, 0)
        );
        assert_eq!(time(&by_plan, 1), time(&by_truth, 1));
        // The bounds are the judge's too (29.9 s under the A2G model, 28.6 s under the truth
        // on this layout).
        let bound = |c: &Comparison| c.rows[0].lower_bound_s;
        assert!((bound(&by_plan) - bound(&by_truth)).abs() > 0.1);
        assert!(render(&by_plan).contains("each method's own planning channel"));
        Ok(())
    }
}
