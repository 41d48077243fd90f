//! Demonstrations for behaviour cloning: an expert planner (the closed tour, by default) flies
//! training layouts in the environment the policy trains in — the same policy actions (relative
//! heading, fence braking, stall guard, automatic return) and the same model error — with its
//! planner actions turned into the policy's raw actions by
//! [`planner::policy_actions::PolicyActions::raw_for_planner_action`] (a turn beyond the per-step limit becomes the
//! full turn towards the wanted heading). A step enters the set only when the environment flew
//! exactly that raw action's reading: not the automatic return, not the stall guard. The expert plans with the planning channel, as the policy
//! observes with it; delivery is under the perturbed channel, as in training.

use std::sync::Arc;

use anyhow::{Context, Result};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rayon::prelude::*;
use serde::Serialize;

use nalgebra::Vector3;
use planner::channel::ChannelModel;
use planner::env::{EnvConfig, MissionEnv, PlannedLayout};
use planner::layouts::random_layout;
use planner::mission::{ACTION_DIM, MissionParams, Planner, TargetRule, Visits, map_action};
use planner::planners::closed_tour::{self, ClosedTourConfig};
use planner::planners::heuristic::{HeuristicConfig, HeuristicPlanner};
use planner::scenario::World;
use planner::seed::derive_seed;

use super::config::{Expert, PpoConfig};

impl Expert {
    fn plan(
        self,
        p: &MissionParams,
        gus: &[Vector3<f64>],
        channel: &dyn ChannelModel,
    ) -> HeuristicPlanner {
        match self {
            Expert::ClosedTour => closed_tour::plan(p, gus, channel, ClosedTourConfig::default()),
            Expert::Heuristic => {
                HeuristicPlanner::plan(p, gus, channel, HeuristicConfig::default())
            }
        }
    }
}

/// What the collection saw.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct DemoReport {
    pub layouts: usize,
    pub steps_flown: usize,
    /// Steps in the set.
    pub steps_kept: usize,
    /// Steps whose turn was cut at the per-step limit (kept, as the full turn).
    pub cut_turns: usize,
    /// Steps the environment flew otherwise (automatic return, stall guard, fence braking).
    pub overridden: usize,
    pub successes: usize,
    /// Mean mission time of the successful demonstrations (environment time, perturbed
    /// channel), s.
    pub mean_time_s: Option<f64>,
}

/// The demonstration set: raw observations and raw policy actions, row-major.
#[derive(Debug, Clone, Default)]
pub struct Demos {
    pub obs_dim: usize,
    pub obs: Vec<f32>,
    pub act: Vec<f32>,
    pub report: DemoReport,
}

impl Demos {
    /// Adds `more` (same observation size) to the set; the report adds up.
    pub fn extend(&mut self, more: Demos) {
        self.obs.extend(more.obs);
        self.act.extend(more.act);
        let (r, m) = (&mut self.report, more.report);
        let t = |r: &DemoReport| r.mean_time_s.map_or(0.0, |t| t * r.successes as f64);
        let total = t(r) + t(&m);
        r.layouts += m.layouts;
        r.steps_flown += m.steps_flown;
        r.steps_kept += m.steps_kept;
        r.cut_turns += m.cut_turns;
        r.overridden += m.overridden;
        r.successes += m.successes;
        r.mean_time_s = (r.successes > 0).then(|| total / r.successes as f64);
    }

    pub fn len(&self) -> usize {
        self.act.len() / ACTION_DIM
    }

    pub fn is_empty(&self) -> bool {
        self.act.is_empty()
    }
}

/// One demonstration flight: every step's (observation, raw action, kept).
#[derive(Debug, Clone, Default)]
pub struct Flight {
    pub obs: Vec<Vec<f32>>,
    pub raw: Vec<[f64; ACTION_DIM]>,
    pub kept: Vec<bool>,
    pub cut: usize,
    pub success: bool,
    pub time_s: f64,
    /// The UAV's position after each step, ENU m.
    pub track_enu_m: Vec<nalgebra::Vector3<f64>>,
}

/// The label of the demonstrations' model-error seed ([`PpoConfig::training_env`]).
pub const DEMO_ERROR_LABEL: &str = "demo-model-error";

/// A policy's raw action for a raw observation (the learner DAgger rolls out).
pub type Learner<'a> = dyn Fn(&[f32]) -> [f64; ACTION_DIM] + Sync + 'a;

/// Flies `env` (already reset to its layout) to the end, each step labelled with the expert's raw
/// action: flown by the expert itself, or with `learner` by the learner (DAgger: the expert
/// labels the states the learner reaches). A step is kept when the environment flew the flown
/// raw action's own reading (not the automatic return or the stall guard).
pub fn fly(
    env: &mut MissionEnv<Arc<dyn ChannelModel>>,
    expert: &mut dyn Planner,
    cfg: &PpoConfig,
    learner: Option<&Learner<'_>>,
) -> Result<Flight> {
    let mut f = Flight::default();
    let mut obs = vec![0.0f32; env.spec().dim()];
    let power_range = env.config().power_range_db;
    while !env.is_done() {
        env.observe(&mut obs);
        let (raw, exact, flown, expected) = {
            let input = env.planner_input(&obs);
            let a = expert.act(&input);
            let (raw, exact) = cfg.actions.raw_for_planner_action(&a, input.state);
            let flown = learner.map_or(raw, |l| l(&obs));
            let read = cfg
                .actions
                .to_planner_action(&flown, input.state, input.params);
            let p = input.params;
            (
                raw,
                exact,
                flown,
                map_action(&read, p.limits.v_max_mps, p.p_max_dbm, power_range),
            )
        };
        let tr = env.step(&flown).context("a demonstration step")?;
        f.cut += usize::from(!exact);
        f.kept.push(tr.info.action == expected);
        f.obs.push(obs.clone());
        f.raw.push(raw);
        f.track_enu_m.push(env.state().pos_enu_m);
        if tr.terminated || tr.truncated {
            f.success = tr.terminated && !tr.truncated;
            f.time_s = env.time_s();
        }
    }
    Ok(f)
}

/// `layouts` demonstrations on training layouts drawn with `seed`, each with a planning channel
/// from `channel()`, in parallel; flown by the expert, or by `learner` and labelled by the
/// expert ([`fly`]).
#[allow(clippy::too_many_arguments)]
pub fn collect(
    world: &World,
    env_cfg: EnvConfig,
    cfg: &PpoConfig,
    channel: &(dyn Fn() -> Result<Arc<dyn ChannelModel>> + Sync),
    expert: Expert,
    layouts: usize,
    seed: u64,
    learner: Option<&Learner<'_>>,
) -> Result<Demos> {
    let flights = (0..layouts)
        .into_par_iter()
        .map(|k| {
            let mut rng = StdRng::seed_from_u64(derive_seed(seed, "demos") ^ k as u64);
            let gus = random_layout(world, &cfg.layouts, &mut rng)
                .unwrap_or_else(|| world.gus_enu_m.clone());
            let ch = channel()?;
            let mut env = cfg.training_env(world, env_cfg, ch.clone(), DEMO_ERROR_LABEL, k)?;
            let mut planner = expert.plan(env.params(), &gus, ch.as_ref());
            // The stops target follows the closed tour's stops, as in training and in flight:
            // the closed-tour expert's own (the same plan), else planned for the target.
            let visits = (cfg.target == TargetRule::Stops).then(|| match expert {
                Expert::ClosedTour => Visits::Stops(planner.stop_plan(env.params())),
                Expert::Heuristic => {
                    Visits::Stops(closed_tour::stop_plan(env.params(), &gus, ch.as_ref()))
                }
            });
            env.reset_planned(PlannedLayout {
                gus_enu_m: gus,
                visits,
            })
            .context("a demonstration layout")?;
            fly(&mut env, &mut planner, cfg, learner)
        })
        .collect::<Result<Vec<_>>>()?;
    let obs_dim = env_cfg_dim(env_cfg);
    let mut d = Demos {
        obs_dim,
        ..Demos::default()
    };
    let mut times = vec![];
    for f in &flights {
        d.report.steps_flown += f.raw.len();
        d.report.cut_turns += f.cut;
        for ((o, a), kept) in f.obs.iter().zip(&f.raw).zip(&f.kept) {
            if *kept {
                d.obs.extend_from_slice(o);
                d.act.extend(a.iter().map(|x| *x as f32));
            }
        }
        if f.success {
            d.report.successes += 1;
            times.push(f.time_s);
        }
    }
    d.report.layouts = layouts;
    d.report.steps_kept = d.len();
    d.report.overridden = d.report.steps_flown - d.report.steps_kept;
    d.report.mean_time_s =
        (!times.is_empty()).then(|| times.iter().sum::<f64>() / times.len() as f64);
    Ok(d)
}

fn env_cfg_dim(env_cfg: EnvConfig) -> usize {
    planner::obs::ObsSpec::new(env_cfg.max_gus).dim()
}

#[cfg(test)]
mod tests {
    use super::*;
    use planner::rollout::run_mission;

    /// The expert flown through the policy's actions (the demonstration) against the same
    /// expert flying the environment directly: the same outcome, close in time and track.
    #[test]
    fn replayed_demonstration_actions_reproduce_the_expert() -> Result<()> {
        let world = planner::scenario::Scenario::paper().build()?;
        let env_cfg = world.scenario.env;
        let cfg = PpoConfig {
            model_error_db: 0.0,
            ..PpoConfig::default()
        };
        let ch: Arc<dyn ChannelModel> = Arc::new(world.a2g_channel());
        let mut env = cfg.training_env(&world, env_cfg, ch.clone(), DEMO_ERROR_LABEL, 0)?;
        env.reset(world.gus_enu_m.clone())?;
        let mut expert = Expert::ClosedTour.plan(env.params(), env.gus(), ch.as_ref());
        let demo = fly(&mut env, &mut expert, &cfg, None)?;
        // Replaying the recorded raw actions in a fresh environment flies the same track.
        let mut again = cfg.training_env(&world, env_cfg, ch.clone(), DEMO_ERROR_LABEL, 0)?;
        again.reset(world.gus_enu_m.clone())?;
        for (k, a) in demo.raw.iter().enumerate() {
            again.step(a)?;
            assert!((again.state().pos_enu_m - demo.track_enu_m[k]).norm() < 1e-9);
        }
        // The expert alone, reading its own actions (no policy actions).
        let mut direct = MissionEnv::new(&world, ch.clone(), env_cfg)?;
        direct.reset(world.gus_enu_m.clone())?;
        let mut expert2 = Expert::ClosedTour.plan(direct.params(), direct.gus(), ch.as_ref());
        let log = run_mission(&mut direct, &mut expert2)?;
        let direct_ok = log.terminated && !log.truncated;
        assert!(demo.success && direct_ok, "{} {direct_ok}", demo.success);
        // The demonstration ends when the last payload is in (the return is the automatic
        // one); the expert alone flies home too.
        let t_direct = log.trajectory.points.len() as f64 * world.scenario.mission.dt_s;
        assert!(
            demo.time_s < t_direct,
            "demonstration {:.0} s against the expert's {t_direct:.0} s",
            demo.time_s
        );
        let n = demo.track_enu_m.len().min(log.trajectory.points.len());
        let worst = (0..n)
            .map(|k| (demo.track_enu_m[k] - log.trajectory.points[k].pos_enu_m).norm())
            .fold(0.0, f64::max);
        assert!(worst < 150.0, "the tracks part by {worst:.0} m");
        let kept = demo.kept.iter().filter(|k| **k).count();
        assert!(
            kept * 2 > demo.kept.len(),
            "{kept} of {} steps kept",
            demo.kept.len()
        );
        Ok(())
    }

    /// DAgger: the learner flies, the expert labels; the labels are the expert's, not the
    /// learner's actions.
    #[test]
    fn the_expert_labels_the_states_a_learner_reaches() -> Result<()> {
        let world = planner::scenario::Scenario::paper().build()?;
        let cfg = PpoConfig {
            model_error_db: 0.0,
            ..PpoConfig::default()
        };
        let ch: Arc<dyn ChannelModel> = Arc::new(world.a2g_channel());
        let mut env =
            cfg.training_env(&world, world.scenario.env, ch.clone(), DEMO_ERROR_LABEL, 0)?;
        env.reset(world.gus_enu_m.clone())?;
        let mut expert = Expert::ClosedTour.plan(env.params(), env.gus(), ch.as_ref());
        // A learner that only climbs straight up, slowly.
        let climb = |_: &[f32]| [-0.8, 0.0, -1.0, 1.0];
        let start = env.state().pos_enu_m;
        let f = fly(&mut env, &mut expert, &cfg, Some(&climb))?;
        // The first steps are the learner's climb (later the stall guard takes over).
        for p in &f.track_enu_m[..3] {
            assert!((p.xy() - start.xy()).norm() < 1.0 && p.z > start.z, "{p}");
        }
        let labels: Vec<_> = f.raw.iter().zip(&f.kept).filter(|(_, k)| **k).collect();
        assert!(labels.len() >= 3 && f.kept[..3].iter().all(|k| *k));
        // The expert wants to go somewhere else: its labels are not the learner's action.
        assert!(
            labels
                .iter()
                .any(|(a, _)| a[0] > -0.8 + 1e-6 || a[2] > -1.0 + 1e-6)
        );
        Ok(())
    }
}
