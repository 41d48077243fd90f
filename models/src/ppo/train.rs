//! The PPO loop (Algorithm 3; CleanRL's `ppo_continuous_action.py`): rollouts on the planner's
//! vectorised environment over random GU layouts, GAE, and clipped-surrogate updates with a
//! clipped value loss, an entropy bonus, Adam and global gradient-norm clipping.
//!
//! Like CleanRL's wrappers, observations are normalised with running statistics (updated on every
//! rollout step, saved with the policy) and rewards are scaled by the running standard deviation
//! of the discounted return; both are clipped to ±10. Unlike CleanRL, a time-out bootstraps the
//! value of the state it reached ([`super::gae`]).
//!
//! One update ([`Trainer::step`]) reads top to bottom: `Trainer::rollout` (act, step, scale
//! rewards, bootstrap, GAE), `Trainer::optimise` (in `ppo::optimise`: epochs of shuffled
//! minibatches of the clipped-surrogate loss) and `Trainer::update_log` (the figures CleanRL
//! logs, [`super::log`]). The settings are in [`super::config`], checkpoints in [`super::checkpoint`],
//! tensor plumbing in [`super::tensors`].
//!
//! Randomness: one `seed` gives the network initialisation, every environment's layout stream and
//! a per-update action-noise stream, so the same binary and seed train the same policy. Resuming
//! from a checkpoint restores weights, Adam state and statistics and starts fresh episodes.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use burn::optim::{AdamConfig, ModuleOptimizer};
use burn::prelude::*;
use rand::{Rng, SeedableRng, rngs::StdRng};
use rand_distr::StandardNormal;

use planner::channel::ChannelModel;
use planner::env::EnvConfig;
use planner::mission::ACTION_DIM;
use planner::scenario::World;
use planner::seed::derive_seed;
use planner::vec_env::{VecEnv, VecStep};

use super::batch::{Episodes, LossSums, Rollout};
use super::checkpoint::{self, CheckpointState};
use super::config::PpoConfig;
use super::gae::{StepRecord, gae};
use super::log::UpdateLog;
use super::net::ActorCritic;
use super::normalize::{NORM_EPS, RunningMeanStd};
use super::set_encoder::{Encoder, SlotLayout, tied_statistics};
use super::tensors::{host, host2, tensor2};

/// A PPO run in progress over the planning channel `C`.
pub struct Trainer<C> {
    pub(super) cfg: PpoConfig,
    pub(super) device: Device,
    pub(super) net: ActorCritic,
    pub(super) optim: ModuleOptimizer,
    pub(super) obs_rms: RunningMeanStd,
    /// With a set encoder, the GU slots its observation statistics are tied over.
    tied_slots: Option<SlotLayout>,
    ret_rms: RunningMeanStd,
    venv: VecEnv<C>,
    /// Raw observations of the current states.
    obs: Vec<f32>,
    /// Discounted return accumulators of the reward scaling, per environment.
    disc_return: Vec<f64>,
    ep_return: Vec<f64>,
    ep_len: Vec<usize>,
    pub(super) update: usize,
    global_step: usize,
    /// Demonstrations for the behaviour-cloning term ([`super::bc`]).
    pub(super) demos: Option<super::demos::Demos>,
    /// The frozen clone PPO is pulled toward ([`super::anchor`]).
    pub(super) anchor: Option<super::anchor::Anchor>,
}

impl<C> std::fmt::Debug for Trainer<C> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Trainer")
            .field("update", &self.update)
            .field("global_step", &self.global_step)
            .field("cfg", &self.cfg)
            .finish_non_exhaustive()
    }
}

/// [`Trainer::update_obs_stats`] on the statistics themselves (the rollout merges the trainer's
/// own observation buffer).
fn merge_obs_stats(rms: &mut RunningMeanStd, tied_slots: Option<&SlotLayout>, batch: &[f32]) {
    rms.update(batch);
    if let Some(layout) = tied_slots {
        *rms = tied_statistics(rms, layout);
    }
}

impl<C: ChannelModel> Trainer<C> {
    /// A new run: `channel(k)` is environment `k`'s planning channel.
    pub fn new(
        world: &World,
        env_cfg: EnvConfig,
        cfg: PpoConfig,
        channel: impl Fn(usize) -> C,
    ) -> Result<Self> {
        anyhow::ensure!(
            cfg.n_envs > 0 && cfg.n_steps > 0,
            "n_envs and n_steps must be > 0"
        );
        anyhow::ensure!(
            cfg.minibatches > 0 && cfg.batch() >= cfg.minibatches,
            "{} minibatches do not fit a batch of {}",
            cfg.minibatches,
            cfg.batch()
        );
        anyhow::ensure!(
            cfg.layouts.max_gus <= env_cfg.max_gus,
            "layouts of up to {} GUs do not fit the observation's {} slots",
            cfg.layouts.max_gus,
            env_cfg.max_gus
        );
        let device = Device::flex().autodiff();
        let venv = cfg
            .training_vec_env(world, env_cfg, channel)
            .context("building the training environments")?;
        let obs_dim = venv.obs_dim();
        let mut obs = vec![0.0; cfg.n_envs * obs_dim];
        venv.observe(&mut obs);
        // Nothing above draws from the device's random state: the network is what the seed
        // alone makes it.
        let set = match &cfg.encoder {
            Encoder::Flat => None,
            Encoder::Set(widths) => {
                let layout = SlotLayout::for_obs_dim(obs_dim).with_context(|| {
                    format!(
                        "a set encoder needs the mission observation's layout; {obs_dim} \
                         features are not one"
                    )
                })?;
                Some((layout, widths.clone()))
            }
        };
        let tied_slots = set.as_ref().map(|(layout, _)| *layout);
        let net = crate::seeded::seeded(&device, cfg.seed, || match &set {
            None => ActorCritic::new(obs_dim, &cfg.hidden, cfg.log_std_init, &device),
            Some((layout, widths)) => ActorCritic::with_set_encoder(
                *layout,
                widths,
                &cfg.hidden,
                cfg.log_std_init,
                &device,
            ),
        });
        Ok(Trainer {
            optim: AdamConfig::new().with_epsilon(1e-5).init(),
            net,
            obs_rms: RunningMeanStd::new(obs_dim),
            tied_slots,
            ret_rms: RunningMeanStd::new(1),
            disc_return: vec![0.0; cfg.n_envs],
            ep_return: vec![0.0; cfg.n_envs],
            ep_len: vec![0; cfg.n_envs],
            venv,
            obs,
            device,
            cfg,
            update: 0,
            global_step: 0,
            demos: None,
            anchor: None,
        })
    }

    pub fn config(&self) -> &PpoConfig {
        &self.cfg
    }

    pub fn obs_dim(&self) -> usize {
        self.obs_rms.dim()
    }

    /// The arithmetic of one update, FLOP: every rollout row through a forward and a backward
    /// pass of both networks once per epoch ([`ActorCritic::train_macs_per_row`]), 2 FLOP a
    /// multiply-add. Not counted: a cloning term's demonstration rows, and what a critic
    /// warm-up (no actor backward pass) or an early stop at `target_kl` leaves out; none of
    /// them is in the default settings `bench` times.
    pub fn update_flop(&self) -> f64 {
        2.0 * (self.net.train_macs_per_row() * self.cfg.batch() * self.cfg.epochs) as f64
    }

    /// Updates done so far.
    pub fn updates_done(&self) -> usize {
        self.update
    }

    pub fn global_step(&self) -> usize {
        self.global_step
    }

    pub fn is_finished(&self) -> bool {
        self.update >= self.cfg.updates()
    }

    /// The policy and value networks in inference mode, on the plain flex device.
    pub fn policy(&self) -> ActorCritic {
        self.net.valid().to_device(&Device::flex())
    }

    /// The observation statistics the policy's inputs are normalised with.
    pub fn obs_rms(&self) -> &RunningMeanStd {
        &self.obs_rms
    }

    /// Merges `batch` (rows of observations) into the observation statistics; a set encoder's
    /// are kept tied over the GU slots ([`super::set_encoder::tied_statistics`]). Merging tied
    /// statistics slot by slot and tying again is the pooled merge: every slot column counts
    /// the same rows.
    pub(super) fn update_obs_stats(&mut self, batch: &[f32]) {
        merge_obs_stats(&mut self.obs_rms, self.tied_slots.as_ref(), batch);
    }

    pub(super) fn normalized(&self, raw: &[f32]) -> Vec<f32> {
        self.obs_rms.normalized_rows(raw, self.cfg.obs_clip)
    }

    /// One rollout and one PPO update.
    pub fn step(&mut self) -> Result<UpdateLog> {
        let lr = self.learning_rate();
        // One stream per update: the rollout's action noise, then the minibatch shuffles.
        let mut rng = StdRng::seed_from_u64(derive_seed(
            self.cfg.seed ^ (self.update as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
            "ppo-actions",
        ));
        let t0 = Instant::now();
        let rollout = self.rollout(&mut rng)?;
        let rollout_s = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let losses = self.optimise(&rollout, lr, &mut rng);
        let update_s = t1.elapsed().as_secs_f64();
        self.update += 1;
        Ok(self.update_log(lr, &rollout, &losses, rollout_s, update_s))
    }

    /// This update's learning rate (decayed linearly to 0 over the run with `anneal_lr`).
    fn learning_rate(&self) -> f64 {
        let cfg = &self.cfg;
        if cfg.anneal_lr {
            cfg.lr * (1.0 - self.update as f64 / cfg.updates().max(1) as f64)
        } else {
            cfg.lr
        }
    }

    /// Steps every environment `n_steps` times with actions sampled from the current policy
    /// (noise from `rng`), updating the observation statistics before each step (unless
    /// frozen) and scaling the rewards once the return statistics include it; then V(s_{t+1})
    /// for every row and GAE.
    fn rollout(&mut self, rng: &mut StdRng) -> Result<Rollout> {
        let cfg = self.cfg.clone();
        let (n, t_len, d) = (cfg.n_envs, cfg.n_steps, self.obs_dim());
        let plain = Device::flex();
        let policy = self.policy();
        let mut b_obs = Vec::with_capacity(t_len * n * d);
        let mut b_act = Vec::with_capacity(t_len * n * ACTION_DIM);
        let mut b_logp = Vec::with_capacity(t_len * n);
        let mut b_anchor = Vec::new();
        let mut records: Vec<StepRecord> = Vec::with_capacity(t_len * n);
        let mut final_values: Vec<Option<f32>> = Vec::with_capacity(t_len * n);
        let mut episodes = Episodes::default();
        let mut out = VecStep::default();
        let mut next_obs = vec![0.0f32; n * d];
        let std: Vec<f32> = host(policy.std());
        let log_std: Vec<f32> = std.iter().map(|s| s.ln()).collect();
        // The anchor's pull waits with the actor during a critic warm-up.
        let anchor = self
            .anchor
            .as_ref()
            .filter(|_| cfg.actor_update(self.update).is_some());
        for _ in 0..t_len {
            if !cfg.freeze_obs_stats {
                merge_obs_stats(&mut self.obs_rms, self.tied_slots.as_ref(), &self.obs);
            }
            let o = self.normalized(&self.obs);
            if let Some(anchor) = anchor {
                b_anchor.extend(anchor.means(&self.obs, cfg.obs_clip));
            }
            let x = tensor2(o.clone(), n, d, &plain);
            let mean = host2(policy.mean(x.clone()));
            let value = host(policy.value(x));
            let mut act = vec![0.0f32; n * ACTION_DIM];
            let mut logp = vec![0.0f32; n];
            for e in 0..n {
                for k in 0..ACTION_DIM {
                    let z: f32 = rng.sample(StandardNormal);
                    act[e * ACTION_DIM + k] = mean[e * ACTION_DIM + k] + std[k] * z;
                    logp[e] += -0.5 * z * z - log_std[k] - 0.918_938_5;
                }
            }
            let act64: Vec<f64> = act.iter().map(|a| f64::from(*a)).collect();
            self.venv.step(&act64, &mut next_obs, &mut out)?;
            self.global_step += n;
            // Values of the states time-outs reached (before their reset).
            let trunc_rows: Vec<usize> = (0..n).filter(|&e| out.truncated[e]).collect();
            let mut trunc_v = vec![None; n];
            if !trunc_rows.is_empty() {
                let mut fo = Vec::with_capacity(trunc_rows.len() * d);
                for &e in &trunc_rows {
                    fo.extend_from_slice(&out.final_obs[e * d..(e + 1) * d]);
                }
                let fo = self.normalized(&fo);
                let v = host(policy.value(tensor2(fo, trunc_rows.len(), d, &plain)));
                for (&e, v) in trunc_rows.iter().zip(v) {
                    trunc_v[e] = Some(v);
                }
            }
            for e in 0..n {
                let r = out.rewards[e];
                self.ep_return[e] += r;
                self.ep_len[e] += 1;
                if cfg.normalize_reward {
                    self.disc_return[e] = self.disc_return[e] * f64::from(cfg.gamma) + r;
                }
                // Scaled below, once the return statistics include this step.
                records.push(StepRecord {
                    reward: r as f32,
                    value: value[e],
                    next_value: 0.0,
                    terminated: out.terminated[e],
                    truncated: out.truncated[e],
                });
                final_values.push(trunc_v[e]);
                if out.terminated[e] || out.truncated[e] {
                    episodes.returns.push(self.ep_return[e]);
                    episodes.lens.push(self.ep_len[e]);
                    if out.terminated[e] {
                        episodes
                            .success_times_s
                            .push(self.ep_len[e] as f64 * self.venv.envs()[e].params().dt_s);
                    }
                    self.ep_return[e] = 0.0;
                    self.ep_len[e] = 0;
                }
            }
            if cfg.normalize_reward {
                let rets: Vec<f32> = self.disc_return.iter().map(|r| *r as f32).collect();
                self.ret_rms.update(&rets);
                let k = 1.0 / (self.ret_rms.var[0] + NORM_EPS).sqrt();
                let base = records.len() - n;
                for (e, rec) in records[base..].iter_mut().enumerate() {
                    rec.reward =
                        (f64::from(rec.reward) * k).clamp(-cfg.reward_clip, cfg.reward_clip) as f32;
                    if out.terminated[e] || out.truncated[e] {
                        self.disc_return[e] = 0.0;
                    }
                }
            }
            b_obs.extend_from_slice(&o);
            b_act.extend_from_slice(&act);
            b_logp.extend_from_slice(&logp);
            std::mem::swap(&mut self.obs, &mut next_obs);
        }
        // V(s_{t+1}): the next row's value, a time-out's own final value, or the bootstrap of
        // the state after the rollout.
        let last = self.normalized(&self.obs);
        let last_v = host(policy.value(tensor2(last, n, d, &plain)));
        for i in 0..t_len * n {
            records[i].next_value = match final_values[i] {
                Some(v) => v,
                None if i + n < t_len * n => records[i + n].value,
                None => last_v[i % n],
            };
        }
        let (adv, ret) = gae(&records, n, cfg.gamma, cfg.gae_lambda);
        Ok(Rollout {
            obs: b_obs,
            act: b_act,
            logp: b_logp,
            anchor_mean: b_anchor,
            values: records.iter().map(|r| r.value).collect(),
            adv,
            ret,
            episodes,
        })
    }

    /// The update's figures: its rollout's episodes, its losses averaged over the minibatches,
    /// the value function's explained variance and the throughput.
    fn update_log(
        &self,
        lr: f64,
        r: &Rollout,
        losses: &LossSums,
        rollout_s: f64,
        update_s: f64,
    ) -> UpdateLog {
        let var = |x: &[f32]| {
            let m = x.iter().map(|v| f64::from(*v)).sum::<f64>() / x.len().max(1) as f64;
            x.iter().map(|v| (f64::from(*v) - m).powi(2)).sum::<f64>() / x.len().max(1) as f64
        };
        let resid: Vec<f32> = r.ret.iter().zip(&r.values).map(|(r, v)| r - v).collect();
        let var_y = var(&r.ret);
        let c = losses.minibatches.max(1) as f64;
        let mean = |v: &[f64]| {
            if v.is_empty() {
                f64::NAN
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            }
        };
        let ep = &r.episodes;
        let lens: Vec<f64> = ep.lens.iter().map(|l| *l as f64).collect();
        UpdateLog {
            update: self.update,
            global_step: self.global_step,
            learning_rate: lr,
            episodic_return: mean(&ep.returns),
            episodic_length: mean(&lens),
            episodes: ep.returns.len(),
            success_rate: if ep.returns.is_empty() {
                f64::NAN
            } else {
                ep.success_times_s.len() as f64 / ep.returns.len() as f64
            },
            mission_time_s: mean(&ep.success_times_s),
            value_loss: losses.value / c,
            policy_loss: losses.policy / c,
            entropy: losses.entropy / c,
            old_approx_kl: losses.old_approx_kl / c,
            approx_kl: losses.approx_kl / c,
            clipfrac: losses.clipfrac / c,
            explained_variance: if var_y == 0.0 {
                f64::NAN
            } else {
                1.0 - var(&resid) / var_y
            },
            sps: r.values.len() as f64 / (rollout_s + update_s),
            rollout_s,
            update_s,
        }
    }

    /// Writes `net.bpk`, `optim.bpk` and `state.json` into `dir`, and the anchor if any.
    pub fn save_checkpoint(&self, dir: &Path) -> Result<()> {
        let state = CheckpointState {
            config: self.cfg.clone(),
            update: self.update,
            global_step: self.global_step,
            obs_rms: self.obs_rms.clone(),
            ret_rms: self.ret_rms.clone(),
            anchor_obs_rms: self.anchor.as_ref().map(|a| a.obs_rms.clone()),
        };
        // The anchor first: `state.json`, written last, is what names it.
        if let Some(anchor) = &self.anchor {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
            checkpoint::save_anchor(dir, &anchor.net)?;
        }
        checkpoint::save(dir, &self.net, &self.optim, &state)
    }

    /// Restores weights, Adam state, statistics, counters and the anchor (when this run has
    /// one) from `dir` (written by [`Trainer::save_checkpoint`] of a run with the same network
    /// shape). Episodes restart.
    pub fn load_checkpoint(&mut self, dir: &Path) -> Result<()> {
        let (net, optim, state) = checkpoint::load(
            dir,
            self.net.clone(),
            self.optim.clone(),
            &self.cfg,
            self.obs_dim(),
        )?;
        self.net = net;
        self.optim = optim;
        self.update = state.update;
        self.global_step = state.global_step;
        self.obs_rms = state.obs_rms;
        self.ret_rms = state.ret_rms;
        self.restore_anchor(dir, state.anchor_obs_rms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ppo::eval::{BurnPolicy, run_episode};
    use planner::channel::A2gChannel;
    use planner::env::MissionEnv;
    use planner::layouts::LayoutConfig;
    use planner::scenario::Scenario;

    fn tiny() -> World {
        let mut s = Scenario::paper();
        s.gus.count = Some(3);
        s.mission.t_max_s = 60.0;
        s.build().expect("tiny world")
    }

    /// A trainer on the tiny world with `[total_steps, n_envs, n_steps, minibatches, epochs]`.
    fn tiny_trainer(world: &World, sizes: [usize; 5], encoder: Encoder) -> Trainer<A2gChannel> {
        let ch = A2gChannel {
            params: world.a2g,
            carrier_hz: world.scenario.radio.carrier_hz,
        };
        let cfg = PpoConfig {
            total_steps: sizes[0],
            n_envs: sizes[1],
            n_steps: sizes[2],
            minibatches: sizes[3],
            epochs: sizes[4],
            layouts: LayoutConfig {
                min_gus: 3,
                max_gus: 3,
            },
            encoder,
            ..PpoConfig::default()
        };
        Trainer::new(world, EnvConfig::default(), cfg, |_| ch).expect("trainer")
    }

    fn mean_return(
        world: &World,
        t: &Trainer<A2gChannel>,
        layouts: &[Vec<nalgebra::Vector3<f64>>],
    ) -> f64 {
        let ch = A2gChannel {
            params: world.a2g,
            carrier_hz: world.scenario.radio.carrier_hz,
        };
        let mut env = MissionEnv::new(world, ch, EnvConfig::default()).expect("env");
        let net = t.policy();
        let mut p = BurnPolicy::new(&net, t.obs_rms(), t.config());
        layouts
            .iter()
            .map(|g| {
                run_episode(&mut env, g.clone(), &mut p)
                    .expect("episode")
                    .ret
            })
            .sum::<f64>()
            / layouts.len() as f64
    }

    #[test]
    fn a_short_run_raises_the_mean_return_on_a_tiny_scenario() {
        let world = tiny();
        let mut t = tiny_trainer(&world, [6144, 8, 128, 8, 4], Encoder::Flat);
        let held_out = planner::layouts::held_out(&world, 6, 99).expect("layouts");
        // One rollout first, so the observation statistics are not the identity.
        let first = t.step().expect("update");
        let before = mean_return(&world, &t, &held_out);
        let mut logs = vec![first];
        while !t.is_finished() {
            logs.push(t.step().expect("update"));
        }
        let after = mean_return(&world, &t, &held_out);
        eprintln!(
            "held-out mean return {before:.3} → {after:.3}; training episodes' return per update: {:?}",
            logs.iter().map(|l| l.episodic_return).collect::<Vec<_>>()
        );
        assert_eq!(logs.len(), 6);
        assert_eq!(t.global_step(), 6144);
        for l in &logs {
            assert!(l.value_loss.is_finite() && l.approx_kl.is_finite(), "{l:?}");
            assert!((0.0..=1.0).contains(&l.clipfrac), "{l:?}");
        }
        assert!(
            after > before + 0.1,
            "held-out mean return {before:.3} → {after:.3}; logs {logs:#?}"
        );
    }

    #[test]
    fn the_critic_warm_up_moves_the_critic_alone_then_the_actor_moves() {
        let world = tiny();
        let mut t = tiny_trainer(&world, [2048, 4, 64, 4, 2], Encoder::Set(vec![4]));
        t.cfg.critic_warmup_updates = 2;
        let d = t.obs_dim();
        let probe: Vec<f32> = (0..3 * d).map(|i| ((i % 7) as f32 - 3.0) * 0.3).collect();
        let outputs = |t: &Trainer<A2gChannel>| {
            let net = t.policy();
            let x = tensor2(probe.clone(), 3, d, &Device::flex());
            (
                host2(net.mean(x.clone())),
                host(net.std()),
                host(net.value(x)),
            )
        };
        let mut last = outputs(&t);
        for update in 0..3 {
            t.step().expect("update");
            let now = outputs(&t);
            assert_ne!(now.2, last.2, "update {update}: the critic moves");
            if update < 2 {
                assert_eq!(now.0, last.0, "update {update}: the actor's mean waits");
                assert_eq!(now.1, last.1, "update {update}: σ waits");
            } else {
                assert_ne!(now.0, last.0, "update {update}: the actor moves");
            }
            last = now;
        }
    }

    #[test]
    fn frozen_observation_statistics_stay_as_they_start() {
        let world = tiny();
        let mut t = tiny_trainer(&world, [1024, 4, 64, 4, 1], Encoder::Flat);
        t.cfg.freeze_obs_stats = true;
        let d = t.obs_dim();
        let start: Vec<f32> = (0..d).map(|i| i as f32 * 0.1).collect();
        t.update_obs_stats(&start);
        let before = t.obs_rms().clone();
        t.step().expect("update");
        assert_eq!(t.obs_rms(), &before, "frozen");
        t.cfg.freeze_obs_stats = false;
        t.step().expect("update");
        assert_ne!(t.obs_rms(), &before, "merged once unfrozen");
    }

    #[test]
    fn a_checkpoint_restores_a_set_encoder_policy_and_refuses_another_network() {
        let world = tiny();
        let sizes = [2048, 4, 64, 4, 2];
        let set = Encoder::Set(vec![4]);
        let mut a = tiny_trainer(&world, sizes, set.clone());
        a.step().expect("update");
        // The rollout kept the statistics tied over the GU slots.
        let l = SlotLayout::for_obs_dim(a.obs_dim()).expect("layout");
        let rms = a.obs_rms();
        for j in 0..l.block {
            let col = |i: usize| l.head + i * l.block + j;
            for i in 1..l.slots {
                assert_eq!(
                    (rms.mean[col(i)], rms.var[col(i)]),
                    (rms.mean[col(0)], rms.var[col(0)]),
                    "feature {j}, slot {i}"
                );
            }
        }
        assert_ne!(a.obs_rms().mean, RunningMeanStd::new(a.obs_dim()).mean);
        let dir = tempfile::tempdir().expect("tempdir");
        a.save_checkpoint(dir.path()).expect("save");
        let mut b = tiny_trainer(&world, sizes, set);
        b.load_checkpoint(dir.path()).expect("load");
        assert_eq!(b.updates_done(), 1);
        assert_eq!(b.global_step(), 256);
        assert_eq!(b.obs_rms(), a.obs_rms());
        let x = Tensor::<2>::from_data(
            TensorData::new(vec![0.3f32; 2 * a.obs_dim()], [2, a.obs_dim()]),
            &Device::flex(),
        );
        let (ma, mb) = (host2(a.policy().mean(x.clone())), host2(b.policy().mean(x)));
        assert_eq!(ma, mb);
        // Both continue from the same Adam state.
        a.step().expect("a continues");
        b.step().expect("b continues");
        // A run with another network refuses the checkpoint, naming both.
        for other in [Encoder::Flat, Encoder::Set(vec![6])] {
            let mut c = tiny_trainer(&world, sizes, other.clone());
            let err = format!("{:#}", c.load_checkpoint(dir.path()).expect_err("refused"));
            assert!(
                err.contains("encoder set:4") && err.contains(&other.label()),
                "{err}"
            );
        }
    }
}
