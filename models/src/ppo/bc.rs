//! Behaviour cloning on the trainer ([`super::config::BcConfig`]): the actor's mean fitted to
//! demonstrated actions before PPO, the same fit as a decaying term of PPO's loss, and the
//! constant pull toward the frozen clone on PPO's own states (`ppo::anchor`) (both terms
//! added by `ppo::optimise`).

use std::path::Path;

use burn::module::Param;
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng, rngs::StdRng};

use planner::channel::ChannelModel;
use planner::mission::ACTION_DIM;
use planner::seed::derive_seed;

use super::anchor::Anchor;
use super::demos::Demos;
use super::net::ActorCritic;
use super::normalize::RunningMeanStd;
use super::tensors::{clip_global_norm, tensor2};
use super::train::Trainer;

impl<C: ChannelModel> Trainer<C> {
    /// Demonstration rows `rows` as tensors: normalised observations and demonstrated actions.
    fn demo_rows(&self, demos: &Demos, rows: &[usize]) -> DemoRows {
        let d = self.obs_dim();
        let mut o = Vec::with_capacity(rows.len() * d);
        let mut a = Vec::with_capacity(rows.len() * ACTION_DIM);
        for &i in rows {
            o.extend_from_slice(&demos.obs[i * d..(i + 1) * d]);
            a.extend_from_slice(&demos.act[i * ACTION_DIM..(i + 1) * ACTION_DIM]);
        }
        let o = self.normalized(&o);
        let n = rows.len();
        DemoRows {
            obs: tensor2(o, n, d, &self.device),
            act: tensor2(a, n, ACTION_DIM, &self.device),
        }
    }

    /// Fits the policy to `demos` (the observation statistics first, then `epochs` passes of
    /// minibatch MSE with a fresh Adam), sets log σ, and keeps the demonstrations for PPO's
    /// behaviour-cloning term; the fitted policy becomes the anchor (`ppo::anchor`) when
    /// it has a weight. Returns the mean loss of each pass.
    pub fn clone_behaviour(&mut self, demos: Demos) -> anyhow::Result<Vec<f64>> {
        anyhow::ensure!(
            demos.obs_dim == self.obs_dim() && !demos.is_empty(),
            "demonstrations of {} observations × {} do not fit this policy ({} observations)",
            demos.len(),
            demos.obs_dim,
            self.obs_dim()
        );
        anyhow::ensure!(self.cfg.bc.minibatch > 0, "the BC minibatch must be > 0");
        self.update_obs_stats(&demos.obs);
        match &mut self.demos {
            Some(d) => d.extend(demos),
            None => self.demos = Some(demos),
        }
        let losses = self.fit_demos();
        let log_std = self.cfg.bc.log_std;
        self.net.log_std = Param::from_tensor(Tensor::full([ACTION_DIM], log_std, &self.device));
        self.set_anchor();
        Ok(losses)
    }

    /// `epochs` passes over every demonstration kept.
    fn fit_demos(&mut self) -> Vec<f64> {
        let bc = self.cfg.bc.clone();
        let Some(demos) = self.demos.take() else {
            return vec![];
        };
        let mut optim = AdamConfig::new().with_epsilon(1e-5).init();
        let mut rng = StdRng::seed_from_u64(derive_seed(self.cfg.seed ^ demos.len() as u64, "bc"));
        let mut idx: Vec<usize> = (0..demos.len()).collect();
        let mut losses = vec![];
        for _ in 0..bc.epochs {
            idx.shuffle(&mut rng);
            let (mut sum, mut n) = (0.0, 0usize);
            for rows in idx.chunks(bc.minibatch) {
                let loss = self.demo_rows(&demos, rows).mse(&self.net);
                sum += f64::from(loss.clone().detach().into_scalar::<f32>());
                n += 1;
                let mut grads = GradientsParams::from_grads(loss.backward(), &self.net);
                clip_global_norm(&self.net, &mut grads, self.cfg.max_grad_norm);
                self.net = optim.step(bc.lr, self.net.clone(), grads);
            }
            losses.push(sum / n.max(1) as f64);
        }
        self.demos = Some(demos);
        losses
    }

    /// The current deterministic policy's raw action for a raw observation (for DAgger).
    pub fn learner(&self) -> impl Fn(&[f32]) -> [f64; ACTION_DIM] + Sync + use<'_, C> {
        let net = self.policy();
        let (rms, clip) = (self.obs_rms(), self.cfg.obs_clip);
        move |obs: &[f32]| {
            let mut o = obs.to_vec();
            rms.normalize(&mut o, clip);
            let d = o.len();
            let x = Tensor::<2>::from_data(TensorData::new(o, [1, d]), &Device::flex());
            let m = net.mean(x).into_data();
            let mut a = [0.0; ACTION_DIM];
            for (a, v) in a.iter_mut().zip(m.as_slice::<f32>().unwrap_or(&[])) {
                *a = f64::from(*v);
            }
            a
        }
    }

    /// The cloning term's weight this update: `coef` at the actor's first update (the first
    /// after the critic's warm-up), decaying linearly to 0 over `decay_updates`.
    pub(crate) fn bc_coef(&self) -> f32 {
        let bc = &self.cfg.bc;
        let actor_update = self.cfg.actor_update(self.update).unwrap_or(0);
        let left = 1.0 - actor_update as f32 / bc.decay_updates.max(1) as f32;
        bc.coef * left.max(0.0)
    }

    /// PPO's behaviour-cloning term this update: one demonstration minibatch the size of PPO's
    /// (rows drawn from `rng`), weighted by [`Self::bc_coef`]; `None` when there is none. The
    /// MSE itself ([`BcTerm::loss`]) is taken on the update's actor thread.
    pub(crate) fn bc_term(&self, rng: &mut StdRng) -> Option<BcTerm> {
        let demos = self.demos.as_ref()?;
        let coef = self.bc_coef();
        if coef <= 0.0 {
            return None;
        }
        let mb = (self.cfg.batch() / self.cfg.minibatches).min(demos.len());
        let rows: Vec<usize> = (0..mb).map(|_| rng.random_range(0..demos.len())).collect();
        Some(BcTerm {
            rows: self.demo_rows(demos, &rows),
            coef,
        })
    }
}

/// Demonstration rows: normalised observations `[n, obs_dim]` and actions `[n, ACTION_DIM]`.
pub(crate) struct DemoRows {
    obs: Tensor<2>,
    act: Tensor<2>,
}

impl DemoRows {
    /// The mean-squared error of `net`'s actor mean on these rows.
    fn mse(self, net: &ActorCritic) -> Tensor<1> {
        (net.mean(self.obs) - self.act).square().mean()
    }
}

/// The behaviour-cloning term of one PPO minibatch, ready to be taken ([`Trainer::bc_term`]).
pub(crate) struct BcTerm {
    rows: DemoRows,
    coef: f32,
}

impl BcTerm {
    /// `coef` × the MSE of `net`'s actor mean on the demonstration rows.
    pub(crate) fn loss(self, net: &ActorCritic) -> Tensor<1> {
        self.rows.mse(net).mul_scalar(self.coef)
    }
}

/// The anchor on the trainer (`ppo::anchor`).
impl<C: ChannelModel> Trainer<C> {
    /// Freezes the current actor and observation statistics as the anchor when the anchor's
    /// weight is above 0 (after cloning; again after each DAgger fit).
    pub(super) fn set_anchor(&mut self) {
        if self.cfg.bc.anchor_coef > 0.0 {
            self.anchor = Some(Anchor {
                net: self.policy(),
                obs_rms: self.obs_rms.clone(),
            });
        }
    }

    /// After a checkpoint's weights: the checkpoint's anchor (statistics `saved`, weights in
    /// `dir`) when this run's anchor weight is above 0; refused if the checkpoint has none.
    pub(super) fn restore_anchor(
        &mut self,
        dir: &Path,
        saved: Option<RunningMeanStd>,
    ) -> anyhow::Result<()> {
        let coef = self.cfg.bc.anchor_coef;
        if coef <= 0.0 {
            self.anchor = None;
            return Ok(());
        }
        let Some(obs_rms) = saved else {
            anyhow::bail!(
                "{}: this run pulls toward an anchor (anchor weight {coef}), but the checkpoint \
                 was written without one (--anchor-coef 0 resumes it without the pull)",
                dir.display()
            );
        };
        let net = super::checkpoint::load_anchor(dir, self.policy())?;
        self.anchor = Some(Anchor { net, obs_rms });
        Ok(())
    }

    /// The anchor term of one minibatch, ready to be taken: the anchor's means `anchor_mean`
    /// (`n` rows, row-major) and `anchor_coef`; `None` without an anchor.
    pub(super) fn anchor_term(&self, anchor_mean: Vec<f32>, n: usize) -> Option<AnchorTerm> {
        self.anchor.as_ref()?;
        Some(AnchorTerm {
            target: tensor2(anchor_mean, n, ACTION_DIM, &self.device),
            coef: self.cfg.bc.anchor_coef,
        })
    }
}

/// The anchor's pull on one minibatch ([`Trainer::anchor_term`]).
pub(crate) struct AnchorTerm {
    target: Tensor<2>,
    coef: f32,
}

impl AnchorTerm {
    /// `coef` × the mean squared difference between the actor's means `mean` (`[n,
    /// ACTION_DIM]`, on the autodiff graph) and the anchor's.
    pub(crate) fn loss(self, mean: Tensor<2>) -> Tensor<1> {
        (mean - self.target).square().mean().mul_scalar(self.coef)
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::ppo::config::{BcConfig, Expert, PpoConfig};
    use crate::ppo::demos::collect;

    #[test]
    fn cloning_fits_the_demonstrations_and_keeps_them_for_ppo() -> anyhow::Result<()> {
        let world = planner::scenario::Scenario::paper().build()?;
        let env_cfg = world.scenario.env;
        let cfg = PpoConfig {
            n_envs: 2,
            n_steps: 16,
            minibatches: 2,
            total_steps: 64,
            model_error_db: 0.0,
            bc: BcConfig {
                epochs: 15,
                minibatch: 64,
                ..BcConfig::default()
            },
            ..PpoConfig::default()
        };
        let ch: Arc<dyn ChannelModel> = Arc::new(world.a2g_channel());
        let build = || Ok(ch.clone());
        let demos = collect(&world, env_cfg, &cfg, &build, Expert::Heuristic, 3, 7, None)?;
        assert!(
            demos.len() > 50 && demos.report.successes == 3,
            "{:?}",
            demos.report
        );
        let mut t = Trainer::new(&world, env_cfg, cfg, |_| ch.clone())?;
        let n = demos.len();
        let losses = t.clone_behaviour(demos)?;
        assert_eq!(losses.len(), 15);
        assert!(losses[14] < 0.5 * losses[0], "{losses:?}");
        let sigma = t.policy().log_std.val().into_data();
        assert!(
            sigma
                .as_slice::<f32>()
                .unwrap_or(&[])
                .iter()
                .all(|s| (*s + 1.0).abs() < 1e-6)
        );
        // The term PPO adds, and its decay to nothing.
        let mut rng = StdRng::seed_from_u64(1);
        assert!(t.bc_term(&mut rng).is_some());
        t.update = t.config().bc.decay_updates;
        assert!(t.bc_term(&mut rng).is_none());
        // After a critic warm-up the decay starts where the actor does.
        let (coef, decay) = (t.config().bc.coef, t.config().bc.decay_updates);
        t.cfg.critic_warmup_updates = 5;
        for (update, want) in [
            (0, coef),
            (5, coef),
            (5 + decay / 2, coef / 2.0),
            (5 + decay, 0.0),
        ] {
            t.update = update;
            assert!(
                (t.bc_coef() - want).abs() < 1e-6,
                "update {update}: {}",
                t.bc_coef()
            );
        }
        t.cfg.critic_warmup_updates = 0;
        assert_eq!(t.demos.as_ref().map(Demos::len), Some(n));
        // PPO runs on with the term.
        t.update = 0;
        t.step()?;
        Ok(())
    }
}

#[cfg(test)]
mod anchor_tests {
    use std::sync::Arc;

    use super::*;
    use crate::ppo::config::{BcConfig, Expert, PpoConfig};
    use crate::ppo::demos::collect;

    type Dyn = Arc<dyn ChannelModel>;

    /// A trainer over A2G cloned on 3 heuristic missions, with the anchor weight `anchor_coef`
    /// and no cloning term in PPO (so that only the anchor pulls), and the demonstrations.
    fn cloned(anchor_coef: f32) -> anyhow::Result<(Trainer<Dyn>, Demos)> {
        let world = planner::scenario::Scenario::paper().build()?;
        let env_cfg = world.scenario.env;
        let cfg = PpoConfig {
            n_envs: 4,
            n_steps: 32,
            minibatches: 2,
            epochs: 4,
            total_steps: 1 << 20,
            lr: 3e-3,
            model_error_db: 0.0,
            bc: BcConfig {
                epochs: 10,
                minibatch: 64,
                coef: 0.0,
                anchor_coef,
                ..BcConfig::default()
            },
            ..PpoConfig::default()
        };
        let ch: Dyn = Arc::new(world.a2g_channel());
        let build = || Ok(ch.clone());
        let demos = collect(&world, env_cfg, &cfg, &build, Expert::Heuristic, 3, 7, None)?;
        let mut t = Trainer::new(&world, env_cfg, cfg, |_| ch.clone())?;
        t.clone_behaviour(demos.clone())?;
        Ok((t, demos))
    }

    /// The trainer's deterministic actions on raw observation rows `raw`.
    fn learner_means(t: &Trainer<Dyn>, raw: &[f32]) -> Vec<f32> {
        let learner = t.learner();
        raw.chunks(t.obs_dim())
            .flat_map(|o| learner(o).map(|a| a as f32))
            .collect()
    }

    fn mse(a: &[f32], b: &[f32]) -> f64 {
        let n = a.len().max(1) as f64;
        a.iter()
            .zip(b)
            .map(|(x, y)| f64::from(x - y).powi(2))
            .sum::<f64>()
            / n
    }

    #[test]
    fn the_anchor_is_the_frozen_clone_and_its_pull_keeps_ppo_near_it() -> anyhow::Result<()> {
        let (mut free, demos) = cloned(0.0)?;
        assert!(free.anchor.is_none(), "no anchor without a weight");
        let (mut pulled, _) = cloned(50.0)?;
        let clone = learner_means(&pulled, &demos.obs);
        let anchor = pulled.anchor.clone().expect("an anchor with a weight");
        let before = anchor.means(&demos.obs, pulled.cfg.obs_clip);
        // The anchor is the clone: same actions through its own statistics.
        assert!(mse(&before, &clone) < 1e-12, "{}", mse(&before, &clone));
        assert_eq!(
            clone,
            learner_means(&free, &demos.obs),
            "same seed, same clone"
        );
        for _ in 0..4 {
            free.step()?;
            pulled.step()?;
        }
        // Frozen: the statistics merged PPO's rollouts and the network moved, the anchor not.
        assert_ne!(pulled.obs_rms().mean, anchor.obs_rms.mean);
        let anchor_now = pulled.anchor.as_ref().expect("kept");
        assert_eq!(anchor_now.means(&demos.obs, pulled.cfg.obs_clip), before);
        let (d_free, d_pulled) = (
            mse(&learner_means(&free, &demos.obs), &clone),
            mse(&learner_means(&pulled, &demos.obs), &clone),
        );
        assert!(
            d_free > 0.0 && d_pulled < 0.5 * d_free,
            "distance from the clone: free {d_free:.2e}, pulled {d_pulled:.2e}"
        );
        Ok(())
    }

    #[test]
    fn a_checkpoint_keeps_the_anchor_and_one_without_is_refused_to_a_pulled_run()
    -> anyhow::Result<()> {
        let (mut pulled, demos) = cloned(1.0)?;
        pulled.step()?;
        let with = tempfile::tempdir()?;
        pulled.save_checkpoint(with.path())?;
        let (mut fresh, _) = cloned(1.0)?;
        fresh.anchor = None;
        fresh.load_checkpoint(with.path())?;
        let clip = pulled.cfg.obs_clip;
        let saved = pulled.anchor.as_ref().expect("anchor");
        let restored = fresh.anchor.as_ref().expect("restored anchor");
        assert_eq!(
            restored.means(&demos.obs, clip),
            saved.means(&demos.obs, clip)
        );

        let (free, _) = cloned(0.0)?;
        let without = tempfile::tempdir()?;
        free.save_checkpoint(without.path())?;
        let err = fresh
            .load_checkpoint(without.path())
            .expect_err("a pulled run cannot resume without an anchor");
        assert!(format!("{err:#}").contains("anchor"), "{err:#}");
        Ok(())
    }
}
