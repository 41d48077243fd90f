//! A whole `train-policy` run: the planning channel, the trainer, the CSV log with CleanRL's
//! metric names, periodic validation on held-out layouts, checkpoints, the learning-curve plot,
//! and the exported policy with its card and the resolved settings.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result};
use serde::Serialize;

use inference::channel::{ChannelChoice, planning_channel};
use planner::channel::ChannelModel;
use planner::env::{EnvConfig, MissionEnv, PlannedLayout};
use planner::mission::TargetRule;
use planner::planners::closed_tour;
use planner::scenario::World;
use planner::seed::derive_seed;

use crate::plots::{ValidationPoint, policy_curves_svg};

use super::compare::mean_time_failures_at_t_max_s;
use super::config::PpoConfig;
use super::eval::{BurnPolicy, run_episode};
use super::export::{RunInfo, write};
use super::log::{UpdateLog, read_learning_curve};
use super::net::ActorCritic;
use super::normalize::RunningMeanStd;
use super::train::Trainer;

/// The default CKM a `ckm` channel means: the shipped compact KD-CKM.
pub use inference::ckm::DEFAULT_CKM;

/// The planning channel of training.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TrainChannel {
    A2g,
    /// An exported CKM run by tract (one model per environment).
    Ckm(PathBuf),
}

impl Default for TrainChannel {
    /// The shipped CKM, [`DEFAULT_CKM`].
    fn default() -> Self {
        TrainChannel::Ckm(PathBuf::from(DEFAULT_CKM))
    }
}

impl std::str::FromStr for TrainChannel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "a2g" => Ok(TrainChannel::A2g),
            "ckm" => Ok(TrainChannel::default()),
            _ => match s.strip_prefix("ckm:") {
                Some(p) if !p.is_empty() => Ok(TrainChannel::Ckm(PathBuf::from(p))),
                _ => Err(format!(
                    "{s:?} is not a channel: use a2g, ckm (the shipped {DEFAULT_CKM}) or ckm:FILE.onnx"
                )),
            },
        }
    }
}

impl TrainChannel {
    /// `a2g` or `ckm:<file name>`, as the policy card records it.
    pub fn label(&self) -> String {
        match self {
            TrainChannel::A2g => "a2g".into(),
            TrainChannel::Ckm(p) => format!(
                "ckm:{}",
                p.file_name()
                    .map(|f| f.to_string_lossy().into_owned())
                    .unwrap_or_default()
            ),
        }
    }

    /// The same channel as the planning-channel choice shared with the agent.
    pub fn choice(&self) -> ChannelChoice {
        match self {
            TrainChannel::A2g => ChannelChoice::A2g,
            TrainChannel::Ckm(path) => ChannelChoice::Ckm(path.clone()),
        }
    }

    /// One instance of the channel for `world`, fixed to `batch` GUs per call.
    pub fn build(&self, world: &World, batch: usize) -> Result<Arc<dyn ChannelModel>> {
        Ok(planning_channel(world, &self.choice(), batch)?)
    }
}

/// Settings of a run beyond PPO's.
#[derive(Debug, Clone, Serialize)]
pub struct SessionConfig {
    /// The planning channel's label ([`TrainChannel::label`]).
    pub channel: String,
    /// Validate every this many updates (0: only at the end).
    pub eval_every: usize,
    /// Held-out layouts of each validation.
    pub eval_layouts: usize,
    /// Checkpoint every this many updates (0: only at the end).
    pub checkpoint_every: usize,
}

impl Default for SessionConfig {
    fn default() -> Self {
        SessionConfig {
            channel: TrainChannel::default().label(),
            eval_every: 10,
            eval_layouts: 8,
            checkpoint_every: 10,
        }
    }
}

/// Validation of the current policy: deterministic, held-out layouts, scored by the
/// environment with the ground truth deciding delivery.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Validation {
    pub update: usize,
    pub global_step: usize,
    pub mean_return: f64,
    pub success_rate: f64,
    pub mean_mission_time_s: Option<f64>,
    /// Mean mission time with every failed mission counted at T_max, s: the one number the
    /// best validated policy is picked by ([`mean_time_failures_at_t_max_s`]).
    pub mean_time_at_t_max_s: f64,
    pub mean_delivered_fraction: f64,
}

/// `layouts` with what `rule` needs planned for them that an environment cannot plan itself
/// (the stops target's stops, planned with `planning`: [`closed_tour::visits_for`]).
pub fn planned_layouts(
    world: &World,
    rule: TargetRule,
    layouts: Vec<Vec<nalgebra::Vector3<f64>>>,
    planning: &dyn ChannelModel,
) -> Vec<PlannedLayout> {
    let params = planner::mission::MissionParams::from_world(world);
    layouts
        .into_iter()
        .map(|gus_enu_m| PlannedLayout {
            visits: (rule == TargetRule::Stops)
                .then(|| closed_tour::visits_for(rule, &params, &gus_enu_m, planning)),
            gus_enu_m,
        })
        .collect()
}

/// Validates `t`'s policy on `layouts` with `planning` as the observation channel.
pub fn validate<C: ChannelModel>(
    world: &World,
    env_cfg: EnvConfig,
    t: &Trainer<C>,
    planning: Arc<dyn ChannelModel>,
    layouts: &[PlannedLayout],
) -> Result<Validation> {
    let truth: Arc<dyn ChannelModel> = Arc::new(world.truth.clone());
    let mut env = MissionEnv::new(world, planning, env_cfg)?.with_delivery_channel(truth);
    let net = t.policy();
    let mut p = BurnPolicy::new(&net, t.obs_rms(), t.config());
    let eps = layouts
        .iter()
        .map(|g| run_episode(&mut env, g.clone(), &mut p))
        .collect::<Result<Vec<_>, _>>()?;
    let n = eps.len().max(1) as f64;
    let times: Vec<f64> = eps.iter().filter(|e| e.success).map(|e| e.time_s).collect();
    let t_max_s = env.params().t_max_s;
    Ok(Validation {
        update: t.updates_done(),
        global_step: t.global_step(),
        mean_return: eps.iter().map(|e| e.ret).sum::<f64>() / n,
        success_rate: times.len() as f64 / n,
        mean_mission_time_s: (!times.is_empty())
            .then(|| times.iter().sum::<f64>() / times.len() as f64),
        mean_time_at_t_max_s: mean_time_failures_at_t_max_s(
            eps.iter().map(|e| e.success.then_some(e.time_s)),
            t_max_s,
        ),
        mean_delivered_fraction: eps.iter().map(|e| e.delivered_fraction).sum::<f64>() / n,
    })
}

/// What a finished run wrote.
#[derive(Debug, Clone)]
pub struct SessionOutcome {
    pub policy: PathBuf,
    pub card: PathBuf,
    pub last: Option<UpdateLog>,
    pub validation: Option<Validation>,
    pub train_time_s: f64,
    /// Behaviour cloning before PPO, if configured.
    pub bc: Option<BcOutcome>,
}

/// What behaviour cloning did (`bc.json` in the run's folder).
#[derive(Debug, Clone, Serialize)]
pub struct BcOutcome {
    pub demonstrations: super::demos::DemoReport,
    /// Each DAgger round's flights by the policy (labelled by the expert).
    pub dagger: Vec<super::demos::DemoReport>,
    /// Mean MSE of each pass over the demonstrations (the last fit).
    pub losses: Vec<f64>,
    /// The cloned policy on the validation layouts, before any PPO update.
    pub validation: Validation,
    pub time_s: f64,
}

/// Collects the expert's demonstrations, clones them into `t` and validates the result; writes
/// `bc.json` into `out`.
#[allow(clippy::too_many_arguments)]
fn clone_expert<C: ChannelModel>(
    world: &World,
    env_cfg: EnvConfig,
    channel: &TrainChannel,
    t: &mut Trainer<C>,
    val_channel: Arc<dyn ChannelModel>,
    val_layouts: &[PlannedLayout],
    out: &Path,
) -> Result<BcOutcome> {
    let t0 = Instant::now();
    let cfg = t.config().clone();
    let build = || channel.build(world, env_cfg.max_gus);
    // Round 0: the expert flies; round r > 0 (DAgger): the policy flies, the expert labels.
    let (mut demonstrations, mut dagger, mut losses) =
        (None::<super::demos::DemoReport>, vec![], vec![]);
    for round in 0..=cfg.bc.dagger_rounds {
        let more = {
            let learner = (round > 0).then(|| t.learner());
            let seed = match round {
                0 => derive_seed(cfg.seed, "demo-layouts"),
                r => derive_seed(cfg.seed ^ r as u64, "dagger-layouts"),
            };
            super::demos::collect(
                world,
                env_cfg,
                &cfg,
                &build,
                cfg.bc.expert,
                cfg.bc.demo_layouts,
                seed,
                learner.as_ref().map(|l| l as &super::demos::Learner),
            )
            .with_context(|| match round {
                0 => "collecting demonstrations".to_string(),
                r => format!("DAgger round {r}: the expert labelling the policy's flights"),
            })?
        };
        match demonstrations.as_mut() {
            None => demonstrations = Some(more.report.clone()),
            Some(d) => {
                // The learner's own flights: how the policy did before this round's fit.
                dagger.push(more.report.clone());
                d.steps_kept += more.report.steps_kept;
            }
        }
        losses = t.clone_behaviour(more)?;
    }
    let demonstrations = demonstrations.expect("round 0 always runs");
    let validation = validate(world, env_cfg, t, val_channel, val_layouts)?;
    let o = BcOutcome {
        demonstrations,
        dagger,
        losses,
        validation,
        time_s: t0.elapsed().as_secs_f64(),
    };
    let path = out.join("bc.json");
    std::fs::write(&path, serde_json::to_string_pretty(&o)?)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(o)
}

/// Trains (or resumes from `resume`) and writes everything into `out`. `progress(log)` runs after
/// each update.
pub fn train_policy(
    world: &World,
    channel: &TrainChannel,
    ppo: PpoConfig,
    session: &SessionConfig,
    resume: Option<&Path>,
    out: &Path,
    mut progress: impl FnMut(&UpdateLog, Option<&Validation>),
) -> Result<SessionOutcome> {
    let env_cfg = world.scenario.env;
    let batch = env_cfg.max_gus;
    // The anchor is the cloned policy (a resumed run's comes from its checkpoint).
    anyhow::ensure!(
        ppo.bc.anchor_coef == 0.0 || ppo.bc.demo_layouts > 0 || resume.is_some(),
        "an anchor weight of {} pulls toward the cloned policy, and there is none: clone first \
         (--demos N)",
        ppo.bc.anchor_coef
    );
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let channels = (0..ppo.n_envs)
        .map(|_| channel.build(world, batch))
        .collect::<Result<Vec<_>>>()?;
    let mut t = Trainer::new(world, env_cfg, ppo.clone(), |k| channels[k].clone())?;
    if let Some(dir) = resume {
        // The checkpoint is refused unless its network (widths, encoder) is this run's.
        t.load_checkpoint(dir)
            .with_context(|| format!("resuming from {}", dir.display()))?;
    }
    let settings = serde_json::json!({
        "producer": format!("ckmpilot-train {}", env!("CARGO_PKG_VERSION")),
        "scenario_sha256": planner::export::summary::scenario_hash(&world.scenario),
        "ppo": ppo,
        "session": session,
        "env": env_cfg,
        "resumed_from": resume.map(|p| p.display().to_string()),
    });
    std::fs::write(
        out.join("settings.json"),
        serde_json::to_string_pretty(&settings)?,
    )
    .with_context(|| format!("writing {}", out.join("settings.json").display()))?;
    std::fs::write(out.join("scenario.toml"), world.scenario.to_toml())
        .with_context(|| format!("writing {}", out.join("scenario.toml").display()))?;

    let val_channel = channel.build(world, batch)?;
    let val_layouts = planned_layouts(
        world,
        ppo.target,
        planner::layouts::held_out(
            world,
            session.eval_layouts.max(1),
            derive_seed(ppo.seed, "validation"),
        )
        .context("drawing validation layouts")?,
        val_channel.as_ref(),
    );
    let bc = if ppo.bc.demo_layouts > 0 && resume.is_none() {
        Some(clone_expert(
            world,
            env_cfg,
            channel,
            &mut t,
            val_channel.clone(),
            &val_layouts,
            out,
        )?)
    } else {
        None
    };
    let log_path = out.join("train_log.csv");
    let append = resume.is_some() && log_path.exists();
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(append)
        .write(true)
        .truncate(!append)
        .open(&log_path)
        .with_context(|| format!("opening {}", log_path.display()))?;
    let mut csv = csv::WriterBuilder::new()
        .has_headers(!append)
        .from_writer(file);
    let mut vals: Vec<Validation> = vec![];
    // The best validated policy so far: its network, statistics and validation.
    let mut best: Option<(ActorCritic, RunningMeanStd, Validation)> = None;
    let t0 = Instant::now();
    let mut last = None;
    while !t.is_finished() {
        let log = t.step()?;
        csv.serialize(log)
            .with_context(|| format!("writing {}", log_path.display()))?;
        csv.flush()?;
        let u = t.updates_done();
        let val = if (session.eval_every > 0 && u % session.eval_every == 0) || t.is_finished() {
            let v = validate(world, env_cfg, &t, val_channel.clone(), &val_layouts)?;
            vals.push(v);
            if best
                .as_ref()
                .is_none_or(|b| v.mean_time_at_t_max_s <= b.2.mean_time_at_t_max_s)
            {
                best = Some((t.policy(), t.obs_rms().clone(), v));
            }
            Some(v)
        } else {
            None
        };
        if (session.checkpoint_every > 0 && u % session.checkpoint_every == 0) || t.is_finished() {
            t.save_checkpoint(&out.join("checkpoint"))?;
        }
        progress(&log, val.as_ref());
        last = Some(log);
    }
    let train_time_s = t0.elapsed().as_secs_f64();
    let vpath = out.join("validation.json");
    std::fs::write(&vpath, serde_json::to_string_pretty(&vals)?)
        .with_context(|| format!("writing {}", vpath.display()))?;

    let net = t.policy();
    let run = |v: Option<&Validation>| RunInfo {
        world,
        env: env_cfg,
        ppo: t.config(),
        channel: channel.label(),
        global_steps: t.global_step(),
        updates: t.updates_done(),
        train_time_s,
        evaluation: v
            .map(|v| serde_json::json!({ "validation": v, "layouts": session.eval_layouts })),
    };
    let card = super::export::card(&net, t.obs_rms(), &run(vals.last()));
    let (policy, card_path) = write(out, "policy", &net, &card)?;
    // Beside the last policy, the one with the best validation (picked on the validation
    // layouts, which no evaluation uses).
    if let Some((net, rms, v)) = &best {
        let card = super::export::card(net, rms, &run(Some(v)));
        write(out, "policy_best", net, &card)?;
    }
    let rows = read_learning_curve(&log_path)?;
    let val_points: Vec<ValidationPoint> = vals
        .iter()
        .map(|v| ValidationPoint {
            global_step: v.global_step,
            success_rate: v.success_rate,
        })
        .collect();
    let svg = policy_curves_svg(&rows, &val_points)?;
    std::fs::write(out.join("learning_curve.svg"), svg)
        .with_context(|| format!("writing {}", out.join("learning_curve.svg").display()))?;
    Ok(SessionOutcome {
        policy,
        card: card_path,
        last,
        validation: vals.last().copied(),
        train_time_s,
        bc,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channels_parse_and_bad_ones_say_what_is_allowed() {
        assert_eq!("a2g".parse(), Ok(TrainChannel::A2g));
        assert_eq!(
            "ckm".parse(),
            Ok(TrainChannel::Ckm(PathBuf::from(DEFAULT_CKM)))
        );
        let c: TrainChannel = "ckm:some/dir/my.onnx".parse().expect("ckm:FILE");
        assert_eq!(c, TrainChannel::Ckm(PathBuf::from("some/dir/my.onnx")));
        assert_eq!(c.label(), "ckm:my.onnx");
        for bad in ["truth", "ckm:", "A2G", ""] {
            let e = bad.parse::<TrainChannel>().expect_err(bad);
            assert!(
                e.contains(&format!("{bad:?}")) && e.contains("ckm:FILE.onnx"),
                "{e}"
            );
        }
    }
}
