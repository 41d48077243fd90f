//! PPO's settings, with CleanRL's continuous-action defaults where they exist.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::Context;
use serde::{Deserialize, Serialize};

use planner::channel::ChannelModel;
use planner::env::{EnvConfig, EnvError, MissionEnv, ModelError};
use planner::layouts::LayoutConfig;
use planner::mission::TargetRule;
use planner::policy_actions::PolicyActions;
use planner::scenario::World;
use planner::stop_pool::StopPool;
use planner::vec_env::{VecEnv, random_layouts, training_layout_rng};

use super::set_encoder::Encoder;

/// PPO settings; defaults are CleanRL's continuous-action ones where they exist.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Environment steps in all, summed over the environments; the run does
    /// `⌈total_steps / batch⌉` updates.
    pub total_steps: usize,
    /// Environments stepped together, each over its own stream of random GU layouts.
    pub n_envs: usize,
    /// Steps per environment per rollout (n_envs × n_steps = 2048 by default).
    pub n_steps: usize,
    /// Minibatches each epoch cuts the rollout's batch into (`batch / minibatches` steps each;
    /// a remainder that does not fill one is left out).
    pub minibatches: usize,
    /// Passes over the rollout's batch per update.
    pub epochs: usize,
    /// Adam's learning rate (at the start of the run when annealed).
    pub lr: f64,
    /// Linear decay of the learning rate to 0 over the run.
    pub anneal_lr: bool,
    /// Discount factor per environment step (one step is the mission's `dt_s`).
    pub gamma: f32,
    /// λ of generalised advantage estimation.
    pub gae_lambda: f32,
    /// ε of the clipped surrogate: the probability ratio is clipped to [1 − ε, 1 + ε]; with
    /// `clip_value_loss`, also how far a value may move from the rollout's (scaled-return units).
    pub clip: f32,
    /// Clip the value loss as CleanRL does (the larger of the clipped and unclipped squared
    /// errors).
    pub clip_value_loss: bool,
    /// Weight of the entropy bonus in the loss.
    pub ent_coef: f32,
    /// Weight of the value loss in the loss.
    pub vf_coef: f32,
    /// Global L2 norm of all gradients together, clipped to this before each Adam step.
    pub max_grad_norm: f32,
    /// Stop an update's epochs early once the approximate KL passes this (CleanRL: off).
    pub target_kl: Option<f32>,
    /// The first this many updates fit the critic alone, on rollouts of the policy as it
    /// starts (the actor, its σ, the entropy and the cloning term wait), so that a cloned actor
    /// is first moved by advantages of a critic that has seen it fly; the cloning term's decay
    /// starts after them. They are updates of the run (its steps, its annealed rate). 0: the
    /// actor moves from the first update (CleanRL).
    pub critic_warmup_updates: usize,
    /// Keep the observation statistics as PPO starts (after cloning: the demonstrations'), not
    /// merged with each rollout's: the cloned actor's inputs then mean what they meant when it
    /// was fitted. Without cloning the statistics stay the identity (mean 0, σ 1). Off: CleanRL.
    pub freeze_obs_stats: bool,
    /// Normalise the advantages per minibatch (zero mean, unit standard deviation).
    pub norm_adv: bool,
    /// Clip of normalised observations, in standard deviations: each is kept within ±obs_clip.
    pub obs_clip: f64,
    /// Clip of scaled rewards: each is kept within ±reward_clip.
    pub reward_clip: f64,
    /// Scale rewards by the running standard deviation of the discounted return (CleanRL's
    /// `NormalizeReward`).
    pub normalize_reward: bool,
    /// Hidden-layer widths of the policy MLP and of the value MLP (both the same).
    pub hidden: Vec<usize>,
    /// How both networks read the observation: whole (flat) or through a set encoder of the GU
    /// blocks ([`super::set_encoder`]); by default the set encoder 32-32. Absent from a settings
    /// file or checkpoint it reads as flat: what every run before the set encoder was.
    #[serde(default)]
    pub encoder: Encoder,
    /// Initial log σ of the Gaussian policy, every action dimension (σ in the units of the
    /// network's [−1, 1] action output).
    pub log_std_init: f32,
    /// Seed of everything random in the run: the network's initialisation, the layouts, the
    /// action noise and the model-error field.
    pub seed: u64,
    /// GUs per random training layout (drawn anew each episode).
    pub layouts: LayoutConfig,
    /// How the policy's actions are read (relative heading, return left to `fly_towards`).
    pub actions: PolicyActions,
    /// σ of the planning channel's error that decides delivery in training
    /// ([`planner::env::ModelError`]), dB; 0: the planning channel delivers exactly what it
    /// predicts.
    pub model_error_db: f64,
    /// The error field's decorrelation distances over the GU and the UAV position, m.
    pub model_error_decorrelation_m: [f64; 2],
    /// Behaviour cloning from an expert planner before and beside PPO (off by default).
    pub bc: BcConfig,
    /// How the target (shaping, observation, stall guard) is picked; recorded in the policy's
    /// observation version. Absent from a settings file or checkpoint it reads as the nearest
    /// GU: what every run before the tour target was.
    #[serde(default)]
    pub target: TargetRule,
    /// The stops target's training layouts, planned ahead ([`planner::stop_pool`], written by
    /// `ckmpilot-train plan-stops`): a JSON file; needed by the stops target and only by it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop_pool: Option<PathBuf>,
}

/// The planner demonstrations come from ([`super::demos`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Expert {
    ClosedTour,
    Heuristic,
}

impl std::str::FromStr for Expert {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "closed-tour" => Ok(Expert::ClosedTour),
            "heuristic" => Ok(Expert::Heuristic),
            _ => Err(format!(
                "{s:?} is not an expert: use closed-tour or heuristic"
            )),
        }
    }
}

/// Behaviour cloning: the expert flies `demo_layouts` training layouts through the policy's
/// actions ([`super::demos`]) (then `dagger_rounds` of DAgger); the actor's mean is fitted to the demonstrated actions (MSE) for
/// `epochs` passes, log σ is set to `log_std`, and PPO then runs with the same MSE on a
/// demonstration minibatch added to its loss, weighted `coef` at the actor's first update (the
/// first after [`PpoConfig::critic_warmup_updates`]) and decaying linearly to 0 over
/// `decay_updates` (the critic learns from PPO's own rollouts).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BcConfig {
    /// 0: no behaviour cloning.
    pub demo_layouts: usize,
    pub expert: Expert,
    pub epochs: usize,
    pub lr: f64,
    pub minibatch: usize,
    pub coef: f32,
    pub decay_updates: usize,
    pub log_std: f32,
    /// DAgger rounds after the first fit: the cloned policy flies `demo_layouts` new layouts,
    /// the expert labels every state it reaches, and the policy is fitted again to all.
    pub dagger_rounds: usize,
    /// Weight of the anchor term (`ppo::anchor`): the mean squared difference between the
    /// actor's mean and the cloned policy's on PPO's own rollout states, constant over the run
    /// (0: none).
    pub anchor_coef: f32,
}

impl Default for BcConfig {
    fn default() -> Self {
        BcConfig {
            demo_layouts: 0,
            expert: Expert::ClosedTour,
            epochs: 30,
            lr: 1e-3,
            minibatch: 256,
            coef: 1.0,
            decay_updates: 200,
            log_std: -1.0,
            dagger_rounds: 0,
            anchor_coef: 0.0,
        }
    }
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig {
            total_steps: 1_000_000,
            n_envs: 16,
            n_steps: 128,
            minibatches: 32,
            epochs: 10,
            lr: 3e-4,
            anneal_lr: true,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip: 0.2,
            clip_value_loss: true,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            target_kl: None,
            critic_warmup_updates: 0,
            freeze_obs_stats: false,
            norm_adv: true,
            obs_clip: 10.0,
            reward_clip: 10.0,
            normalize_reward: true,
            hidden: vec![64, 64],
            encoder: Encoder::Set(vec![32, 32]),
            log_std_init: 0.0,
            seed: 1,
            layouts: LayoutConfig {
                min_gus: 15,
                max_gus: 15,
            },
            actions: PolicyActions::default(),
            model_error_db: ModelError::TRAINING_SIGMA_DB,
            model_error_decorrelation_m: ModelError::TRAINING_DECORRELATION_M,
            bc: BcConfig::default(),
            target: TargetRule::Nearest,
            stop_pool: None,
        }
    }
}

impl PpoConfig {
    /// Environment steps per rollout, all environments together.
    pub fn batch(&self) -> usize {
        self.n_envs * self.n_steps
    }

    /// Updates in the whole run.
    pub fn updates(&self) -> usize {
        self.total_steps.div_ceil(self.batch().max(1))
    }

    /// The actor's own update count at PPO's update `update` (from 0): `None` during the
    /// critic's warm-up, when the actor waits; `Some(0)` at the first update that moves it.
    pub fn actor_update(&self, update: usize) -> Option<usize> {
        update.checked_sub(self.critic_warmup_updates)
    }

    /// The `n_envs` environments these settings train in (environment `k` over `channel(k)`),
    /// each reset to the first layout of its stream ([`planner::vec_env::training_layout_rng`]).
    pub fn training_vec_env<C: ChannelModel>(
        &self,
        world: &World,
        env_cfg: EnvConfig,
        channel: impl Fn(usize) -> C,
    ) -> anyhow::Result<VecEnv<C>> {
        let sampler = match (&self.stop_pool, self.target) {
            (None, TargetRule::Stops) => anyhow::bail!(
                "the stops target trains on a pool of planned layouts: plan one with \
                 `ckmpilot-train plan-stops` and give it as the stop pool (--stop-pool)"
            ),
            (Some(path), TargetRule::Stops) => {
                let pool = read_stop_pool(path)?;
                pool.check(world, channel(0).name(), env_cfg.max_gus)
                    .with_context(|| format!("the stop pool {}", path.display()))?;
                anyhow::ensure!(
                    pool.layout_config == self.layouts,
                    "the stop pool {} holds layouts of {}–{} GUs, but this run trains on {}–{}: \
                     plan a pool of these (plan-stops --min-gus, --max-gus)",
                    path.display(),
                    pool.layout_config.min_gus,
                    pool.layout_config.max_gus,
                    self.layouts.min_gus,
                    self.layouts.max_gus
                );
                Arc::new(pool).sampler()
            }
            (Some(path), rule) => anyhow::bail!(
                "the stop pool {} is for the stops target, not the {} target",
                path.display(),
                rule.name()
            ),
            (None, _) => random_layouts(world, self.layouts),
        };
        let pairs = (0..self.n_envs)
            .map(|k| {
                let e =
                    self.training_env(world, env_cfg, channel(k), ModelError::TRAINING_LABEL, k);
                e.map(|e| (e, training_layout_rng(self.seed, k)))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(VecEnv::with_rngs(pairs, sampler)?)
    }

    /// Environment `k` as these settings train in it: the policy's action reading and, when
    /// set, the model error on `channel`, its field drawn from the seed labelled `error_label`
    /// (the trainer's and the demonstrations' environments draw different fields).
    pub fn training_env<C: ChannelModel>(
        &self,
        world: &World,
        env_cfg: EnvConfig,
        channel: C,
        error_label: &str,
        k: usize,
    ) -> Result<MissionEnv<C>, EnvError> {
        let error = ModelError::training(
            self.model_error_db,
            self.model_error_decorrelation_m,
            self.seed,
            error_label,
            k,
        );
        Ok(
            MissionEnv::for_training(world, channel, env_cfg, self.actions, error)?
                .with_target_rule(self.target),
        )
    }
}

/// The stop pool in `path` ([`StopPool`], JSON).
pub fn read_stop_pool(path: &Path) -> anyhow::Result<StopPool> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| {
        format!(
            "{}: not a stop pool (ckmpilot-train plan-stops)",
            path.display()
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_actor_counts_its_updates_from_the_end_of_the_critic_warm_up() {
        let mut cfg = PpoConfig {
            critic_warmup_updates: 3,
            ..PpoConfig::default()
        };
        let counts: Vec<_> = (0..6).map(|u| cfg.actor_update(u)).collect();
        assert_eq!(counts, [None, None, None, Some(0), Some(1), Some(2)]);
        cfg.critic_warmup_updates = 0;
        assert_eq!(cfg.actor_update(0), Some(0));
        assert_eq!(cfg.actor_update(7), Some(7));
    }

    #[test]
    fn settings_written_before_the_set_encoder_and_the_tour_target_read_as_before_and_new_ones_round_trip()
     {
        let mut old = serde_json::to_value(PpoConfig::default()).expect("json");
        old.as_object_mut().expect("object").remove("encoder");
        old.as_object_mut().expect("object").remove("target");
        let read: PpoConfig = serde_json::from_value(old).expect("old settings");
        assert_eq!(read.encoder, Encoder::Flat);
        assert_eq!(
            read.target,
            TargetRule::Nearest,
            "runs before the tour target"
        );
        assert_eq!(PpoConfig::default().encoder, Encoder::Set(vec![32, 32]));
        let text = serde_json::to_string(&PpoConfig::default()).expect("json");
        let back: PpoConfig = serde_json::from_str(&text).expect("round trip");
        assert_eq!(back, PpoConfig::default());
    }
}
