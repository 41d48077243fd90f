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
        let bc = self.cfg.bc.clone();
        anyhow::ensure!(
            demos.obs_dim == self.obs_dim() && !demos.is_empty(),
            "demonstrations of {} observations × {} do not fit this policy ({} observations)",
            demos.len(),
            demos.obs_dim,
            self.obs_dim()
        );
        anyhow::ensure!(bc.minibatch > 0, "the BC minibatch must be > 0");
        self.obs_rms.update(&demos.obs);
        let mut optim = AdamConfig::new().with_epsilon(1e-5).init();
        let mut rng = StdRng::seed_from_u64(derive_seed(self.cfg.seed, "bc"));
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
        self.net.log_std = Param::from_tensor(Tensor::full([ACTION_DIM], bc.log_std, &self.device));
        self.demos = Some(demos);
        Ok(losses)
    }

    /// PPO's behaviour-cloning term this update: the MSE on one demonstration minibatch the
    /// size of PPO's, weighted by the decaying coefficient; `None` when there is none.
    pub(crate) fn bc_term(&self, rng: &mut StdRng) -> Option<Tensor<1>> {
        let bc = &self.cfg.bc;
        let demos = self.demos.as_ref()?;
        let left = 1.0 - self.update as f32 / bc.decay_updates.max(1) as f32;
        let coef = bc.coef * left.max(0.0);
        if coef <= 0.0 {
            return None;
        }
        let mb = (self.cfg.batch() / self.cfg.minibatches).min(demos.len());
        let rows: Vec<usize> = (0..mb).map(|_| rng.random_range(0..demos.len())).collect();
        Some(self.bc_mse(demos, &rows).mul_scalar(coef))
    }
}
