//! PPO's update over one rollout ([`Trainer::optimise`], called by [`Trainer::step`]): epochs
//! of shuffled minibatches of the clipped-surrogate loss, the clipped value loss, the entropy
//! bonus, the cloning term ([`super::bc`]) and the anchor's pull ([`super::anchor`]),
//! global-norm clipping and Adam; during the
//! critic's warm-up ([`super::config::PpoConfig::critic_warmup_updates`]) the value loss alone.

use burn::optim::GradientsParams;
use burn::prelude::*;
use rand::rngs::StdRng;
use rand::seq::SliceRandom;

use planner::channel::ChannelModel;
use planner::mission::ACTION_DIM;

use super::batch::{LossSums, Rollout};
use super::net::Evaluated;
use super::tensors::{clip_global_norm, host, tensor1, tensor2};
use super::train::Trainer;

impl<C: ChannelModel> Trainer<C> {
    /// `epochs` passes of shuffled minibatches (order from `rng`) of the clipped-surrogate loss
    /// over the rollout, each followed by global-norm clipping and an Adam step at `lr`; stops
    /// early past `target_kl`.
    pub(super) fn optimise(&mut self, r: &Rollout, lr: f64, rng: &mut StdRng) -> LossSums {
        let cfg = self.cfg.clone();
        let d = self.obs_dim();
        let batch = r.values.len();
        let mb = batch / cfg.minibatches;
        let mut idx: Vec<usize> = (0..batch).collect();
        let mut sums = LossSums::default();
        let dev = self.device.clone();
        let actor_moves = cfg.actor_update(self.update).is_some();
        'epochs: for _ in 0..cfg.epochs {
            idx.shuffle(rng);
            let mut epoch_kl = 0.0;
            let mut epoch_n = 0usize;
            for chunk in idx.chunks(mb).filter(|c| c.len() == mb) {
                let mut o = Vec::with_capacity(mb * d);
                let mut a = Vec::with_capacity(mb * ACTION_DIM);
                let mut anchor_a = Vec::with_capacity(r.anchor_mean.len() / batch.max(1) * mb);
                let (mut lp, mut ad, mut rt, mut v0) = (
                    Vec::with_capacity(mb),
                    Vec::with_capacity(mb),
                    Vec::with_capacity(mb),
                    Vec::with_capacity(mb),
                );
                for &i in chunk {
                    o.extend_from_slice(&r.obs[i * d..(i + 1) * d]);
                    a.extend_from_slice(&r.act[i * ACTION_DIM..(i + 1) * ACTION_DIM]);
                    if !r.anchor_mean.is_empty() {
                        anchor_a.extend_from_slice(
                            &r.anchor_mean[i * ACTION_DIM..(i + 1) * ACTION_DIM],
                        );
                    }
                    lp.push(r.logp[i]);
                    ad.push(r.adv[i]);
                    rt.push(r.ret[i]);
                    v0.push(r.values[i]);
                }
                if cfg.norm_adv {
                    let m = ad.iter().sum::<f32>() / mb as f32;
                    // Unbiased std, as torch's .std().
                    let s = (ad.iter().map(|x| (x - m).powi(2)).sum::<f32>()
                        / (mb.max(2) - 1) as f32)
                        .sqrt();
                    for x in &mut ad {
                        *x = (*x - m) / (s + 1e-8);
                    }
                }
                let (obs_t, act_t) = (tensor2(o, mb, d, &dev), tensor2(a, mb, ACTION_DIM, &dev));
                let ev = if actor_moves {
                    self.net.evaluate(obs_t, act_t)
                } else {
                    // The actor waits: its terms are figures only, computed off the autodiff
                    // graph (a tracked branch no backward consumes is kept, and each later
                    // step grows slower).
                    let (mean, log_prob, entropy) = self
                        .net
                        .clone()
                        .no_grad()
                        .policy_terms(obs_t.clone(), act_t);
                    Evaluated {
                        mean,
                        log_prob,
                        entropy,
                        value: self.net.value(obs_t),
                    }
                };
                let old_lp = tensor1(lp, &dev);
                let adv_t = tensor1(ad, &dev);
                let ret_t = tensor1(rt, &dev);
                let v0_t = tensor1(v0, &dev);
                let log_ratio = ev.log_prob - old_lp;
                let ratio = log_ratio.clone().exp();
                let pg1 = adv_t.clone().neg() * ratio.clone();
                let pg2 = adv_t.neg() * ratio.clone().clamp(1.0 - cfg.clip, 1.0 + cfg.clip);
                let pg_loss = pg1.max_pair(pg2).mean();
                let v_loss = if cfg.clip_value_loss {
                    let unclipped = (ev.value.clone() - ret_t.clone()).square();
                    let clipped_v = v0_t.clone() + (ev.value - v0_t).clamp(-cfg.clip, cfg.clip);
                    let clipped = (clipped_v - ret_t).square();
                    unclipped.max_pair(clipped).mean().mul_scalar(0.5)
                } else {
                    (ev.value - ret_t).square().mean().mul_scalar(0.5)
                };
                let ent = ev.entropy.mean();
                // The same sum as before the warm-up existed, so runs without it reproduce.
                let loss = if actor_moves {
                    let loss = pg_loss.clone() - ent.clone().mul_scalar(cfg.ent_coef)
                        + v_loss.clone().mul_scalar(cfg.vf_coef);
                    let loss = match self.bc_term(rng) {
                        Some(bc) => loss + bc,
                        None => loss,
                    };
                    match self.anchor_term(ev.mean, anchor_a) {
                        Some(pull) => loss + pull,
                        None => loss,
                    }
                } else {
                    v_loss.clone().mul_scalar(cfg.vf_coef)
                };
                // Diagnostics (no gradient).
                let lr_host = host(log_ratio.detach());
                let ratio_host: Vec<f32> = lr_host.iter().map(|x| x.exp()).collect();
                let okl = -lr_host.iter().sum::<f32>() / mb as f32;
                let kl = ratio_host
                    .iter()
                    .zip(&lr_host)
                    .map(|(r, l)| (r - 1.0) - l)
                    .sum::<f32>()
                    / mb as f32;
                let cf = ratio_host
                    .iter()
                    .filter(|r| (*r - 1.0).abs() > cfg.clip)
                    .count() as f32
                    / mb as f32;
                sums.policy += f64::from(pg_loss.clone().detach().into_scalar::<f32>());
                sums.value += f64::from(v_loss.clone().detach().into_scalar::<f32>());
                sums.entropy += f64::from(ent.detach().into_scalar::<f32>());
                sums.approx_kl += f64::from(kl);
                sums.old_approx_kl += f64::from(okl);
                sums.clipfrac += f64::from(cf);
                sums.minibatches += 1;
                epoch_kl += f64::from(kl);
                epoch_n += 1;

                let mut grads = GradientsParams::from_grads(loss.backward(), &self.net);
                clip_global_norm(&self.net, &mut grads, cfg.max_grad_norm);
                // Cloning a module clones parameter handles, not their data.
                self.net = self.optim.step(lr, self.net.clone(), grads);
            }
            if let Some(target) = cfg.target_kl
                && epoch_n > 0
                && epoch_kl / epoch_n as f64 > f64::from(target)
            {
                break 'epochs;
            }
        }
        sums
    }
}
