//! Behaviour cloning on the trainer ([`super::config::BcConfig`]): the actor's mean fitted to
//! demonstrated actions before PPO, and the same fit as a decaying term of PPO's loss (which
//! [`super::train`]'s update adds).

use burn::module::Param;
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng, rngs::StdRng};

use planner::channel::ChannelModel;
use planner::mission::ACTION_DIM;
use planner::seed::derive_seed;

use super::demos::Demos;
use super::tensors::{clip_global_norm, tensor2};
use super::train::Trainer;

impl<C: ChannelModel> Trainer<C> {
    /// The mean-squared error of the actor's mean on demonstration rows `rows`.
    fn bc_mse(&self, demos: &Demos, rows: &[usize]) -> Tensor<1> {
        let d = self.obs_dim();
        let mut o = Vec::with_capacity(rows.len() * d);
        let mut a = Vec::with_capacity(rows.len() * ACTION_DIM);
        for &i in rows {
            o.extend_from_slice(&demos.obs[i * d..(i + 1) * d]);
            a.extend_from_slice(&demos.act[i * ACTION_DIM..(i + 1) * ACTION_DIM]);
        }
        let o = self.normalized(&o);
        let n = rows.len();
        let mean = self.net.mean(tensor2(o, n, d, &self.device));
        (mean - tensor2(a, n, ACTION_DIM, &self.device))
            .square()
            .mean()
    }

    /// Fits the policy to `demos` (the observation statistics first, then `epochs` passes of
    /// minibatch MSE with a fresh Adam), sets log σ, and keeps the demonstrations for PPO's
    /// behaviour-cloning term. Returns the mean loss of each pass.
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
                let loss = self.bc_mse(&demos, rows);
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

    /// PPO's behaviour-cloning term this update: the MSE on one demonstration minibatch the
    /// size of PPO's, weighted by [`Self::bc_coef`]; `None` when there is none.
    pub(crate) fn bc_term(&self, rng: &mut StdRng) -> Option<Tensor<1>> {
        let demos = self.demos.as_ref()?;
        let coef = self.bc_coef();
        if coef <= 0.0 {
            return None;
        }
        let mb = (self.cfg.batch() / self.cfg.minibatches).min(demos.len());
        let rows: Vec<usize> = (0..mb).map(|_| rng.random_range(0..demos.len())).collect();
        Some(self.bc_mse(demos, &rows).mul_scalar(coef))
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
