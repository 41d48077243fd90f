//! PPO's update over one rollout ([`Trainer::optimise`], called by [`Trainer::step`]): epochs
//! of shuffled minibatches of the clipped-surrogate loss, the clipped value loss, the entropy
//! bonus, the cloning term ([`super::bc`]) and the anchor's pull ([`super::anchor`]),
//! global-norm clipping and Adam; during the
//! critic's warm-up ([`super::config::PpoConfig::critic_warmup_updates`]) the value loss alone.
//!
//! The actor's terms and the critic's share no parameter, so each minibatch runs the actor's
//! forward and backward pass and the critic's on two threads (`rayon::join`) and merges the two
//! gradients ([`super::tensors::merge_grads`]) before clipping and Adam: the gradient of their
//! sum, so a run trains the same policy as with one backward pass of the whole loss (the
//! training logs of a 40,960-step run agreed in every loss column, on two threads and on one).
//! Measured on this project's 2-core machine (noisy, medians of 6 bench runs): the set
//! encoder's update 10–20 % faster, the flat network's no faster (burn's autodiff registers
//! every op under one global lock, which small ops contend for); the 40,960-step run 5 %
//! faster in all. Trainings side by side should share the cores (`RAYON_NUM_THREADS` = cores /
//! trainings, as `scripts/pretrain-policy.sh` sets it), or they spin against each other.

use burn::optim::GradientsParams;
use burn::prelude::*;
use rand::rngs::StdRng;
use rand::seq::SliceRandom;

use planner::channel::ChannelModel;
use planner::mission::ACTION_DIM;

use super::batch::{LossSums, Rollout};
use super::bc::{AnchorTerm, BcTerm};
use super::net::ActorCritic;
use super::tensors::{clip_global_norm, host, merge_grads, tensor1, tensor2};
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
                // The host-side inputs of the actor's extra terms, drawn here in the order the
                // sequential update drew them (the cloning rows are the only draw from `rng`).
                let extra = actor_moves.then(|| ActorExtras {
                    bc: self.bc_term(rng),
                    anchor: self.anchor_term(anchor_a, mb),
                });
                let actor_in = ActorInputs {
                    obs: obs_t.clone(),
                    act: act_t,
                    old_lp: tensor1(lp, &dev),
                    adv: tensor1(ad, &dev),
                    clip: cfg.clip,
                    ent_coef: cfg.ent_coef,
                    extra,
                };
                let critic_in = CriticInputs {
                    obs: obs_t,
                    ret: tensor1(rt, &dev),
                    v0: tensor1(v0, &dev),
                    clip: cfg.clip_value_loss.then_some(cfg.clip),
                    vf_coef: cfg.vf_coef,
                };
                // The actor's and the critic's losses share no parameter, so each backward
                // pass runs on its own thread and the two gradients are put together (the
                // same gradient as the backward pass of their sum).
                let net = &self.net;
                let (actor, critic) =
                    rayon::join(|| actor_side(net, actor_in), || critic_side(net, critic_in));
                let mut grads = critic.grads;
                if let Some(g) = actor.grads {
                    merge_grads(net, &mut grads, g);
                }

                // Diagnostics (no gradient).
                let lr_host = actor.log_ratio;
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
                sums.policy += f64::from(actor.pg_loss);
                sums.value += f64::from(critic.v_loss);
                sums.entropy += f64::from(actor.entropy);
                sums.approx_kl += f64::from(kl);
                sums.old_approx_kl += f64::from(okl);
                sums.clipfrac += f64::from(cf);
                sums.minibatches += 1;
                epoch_kl += f64::from(kl);
                epoch_n += 1;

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

/// The cloning and anchor terms of a minibatch in which the actor moves.
struct ActorExtras {
    bc: Option<BcTerm>,
    anchor: Option<AnchorTerm>,
}

/// What the actor's side of a minibatch needs.
struct ActorInputs {
    obs: Tensor<2>,
    act: Tensor<2>,
    old_lp: Tensor<1>,
    adv: Tensor<1>,
    clip: f32,
    ent_coef: f32,
    /// `None` while the actor waits (the critic's warm-up): its terms are figures only.
    extra: Option<ActorExtras>,
}

/// The actor's side of a minibatch: its gradient (none while it waits), the clipped-surrogate
/// loss and the entropy (means over the minibatch) and the per-row log-ratios.
struct ActorSide {
    grads: Option<GradientsParams>,
    pg_loss: f32,
    entropy: f32,
    log_ratio: Vec<f32>,
}

/// The clipped-surrogate loss − `ent_coef` × entropy (+ the cloning term + the anchor's pull)
/// of `net`'s actor, and its backward pass when the actor moves.
fn actor_side(net: &ActorCritic, x: ActorInputs) -> ActorSide {
    let (mean, log_prob, entropy) = match x.extra {
        Some(_) => net.policy_terms(x.obs, x.act),
        // A tracked branch no backward consumes is kept, and each later step grows slower.
        None => net.clone().no_grad().policy_terms(x.obs, x.act),
    };
    let log_ratio = log_prob - x.old_lp;
    let ratio = log_ratio.clone().exp();
    let pg1 = x.adv.clone().neg() * ratio.clone();
    let pg2 = x.adv.neg() * ratio.clamp(1.0 - x.clip, 1.0 + x.clip);
    let pg_loss = pg1.max_pair(pg2).mean();
    let ent = entropy.mean();
    let figures = |pg: &Tensor<1>, ent: &Tensor<1>, lr: &Tensor<1>| {
        (
            pg.clone().detach().into_scalar::<f32>(),
            ent.clone().detach().into_scalar::<f32>(),
            host(lr.clone().detach()),
        )
    };
    let (pg, h, lr) = figures(&pg_loss, &ent, &log_ratio);
    let grads = x.extra.map(|extra| {
        let loss = pg_loss - ent.mul_scalar(x.ent_coef);
        let loss = match extra.bc {
            Some(bc) => loss + bc.loss(net),
            None => loss,
        };
        let loss = match extra.anchor {
            Some(pull) => loss + pull.loss(mean),
            None => loss,
        };
        GradientsParams::from_grads(loss.backward(), net)
    });
    ActorSide {
        grads,
        pg_loss: pg,
        entropy: h,
        log_ratio: lr,
    }
}

/// What the critic's side of a minibatch needs.
struct CriticInputs {
    obs: Tensor<2>,
    ret: Tensor<1>,
    v0: Tensor<1>,
    /// The value clip, with `clip_value_loss`.
    clip: Option<f32>,
    vf_coef: f32,
}

/// The critic's side of a minibatch: its gradient and the value loss.
struct CriticSide {
    grads: GradientsParams,
    v_loss: f32,
}

/// The (clipped) value loss of `net`'s critic, and the backward pass of `vf_coef` × it.
fn critic_side(net: &ActorCritic, x: CriticInputs) -> CriticSide {
    let value = net.value(x.obs);
    let v_loss = match x.clip {
        Some(clip) => {
            let unclipped = (value.clone() - x.ret.clone()).square();
            let clipped_v = x.v0.clone() + (value - x.v0).clamp(-clip, clip);
            let clipped = (clipped_v - x.ret).square();
            unclipped.max_pair(clipped).mean().mul_scalar(0.5)
        }
        None => (value - x.ret).square().mean().mul_scalar(0.5),
    };
    let figure = v_loss.clone().detach().into_scalar::<f32>();
    CriticSide {
        grads: GradientsParams::from_grads(v_loss.mul_scalar(x.vf_coef).backward(), net),
        v_loss: figure,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ppo::set_encoder::SlotLayout;
    use planner::obs::ObsSpec;

    /// Every parameter's gradient in `grads`, flattened in visiting order.
    fn flat(net: &ActorCritic, grads: &GradientsParams) -> Vec<f32> {
        struct All<'a>(&'a GradientsParams, Vec<f32>);
        impl burn::module::ModuleVisitor for All<'_> {
            fn visit_float<const D: usize>(&mut self, p: &burn::module::Param<Tensor<D>>) {
                let g = self
                    .0
                    .get::<D>(p.id)
                    .expect("a gradient for every parameter");
                let d = g.into_data();
                self.1.extend_from_slice(d.as_slice::<f32>().expect("f32"));
            }
        }
        let mut v = All(grads, vec![]);
        burn::module::Module::visit(net, &mut v);
        v.1
    }

    /// The two sides of a minibatch, merged, give the loss figures and the gradient of PPO's
    /// whole loss written out in one piece (clipped surrogate − c·entropy + vf·clipped value
    /// loss), the way the update took it before the sides were split.
    #[test]
    fn the_actor_and_critic_sides_give_the_whole_loss_and_its_gradient() {
        let dev = Device::flex().autodiff();
        let dim = ObsSpec::UAV_FEATURES + 4 * ObsSpec::GU_FEATURES;
        let layout = SlotLayout::for_obs_dim(dim).expect("layout");
        let net = crate::seeded::seeded(&dev, 3, || {
            ActorCritic::with_set_encoder(layout, &[8, 8], &[16, 16], -0.3, &dev)
        });
        let n = 6;
        let wave = |k: usize, m: usize| ((k * m % 97) as f32 / 48.0) - 1.0;
        let mut obs: Vec<f32> = (0..n * dim).map(|k| wave(k, 31)).collect();
        for r in 0..n {
            for s in 0..layout.slots {
                obs[r * dim + layout.head + s * layout.block + layout.mask] = 1.0;
            }
        }
        let act: Vec<f32> = (0..n * ACTION_DIM).map(|k| wave(k, 17)).collect();
        // Old log-probabilities off by up to ±0.4, so some ratios leave the clip range.
        let (_, lp, _) = net.policy_terms(
            tensor2(obs.clone(), n, dim, &dev),
            tensor2(act.clone(), n, ACTION_DIM, &dev),
        );
        let lp_now = host(lp.detach());
        let old_lp: Vec<f32> = lp_now
            .iter()
            .enumerate()
            .map(|(k, l)| l + 0.4 * wave(k, 7))
            .collect();
        let adv: Vec<f32> = (0..n).map(|k| wave(k, 11)).collect();
        let ret: Vec<f32> = (0..n).map(|k| 2.0 * wave(k, 13)).collect();
        let v0: Vec<f32> = (0..n).map(|k| wave(k, 19)).collect();
        let (clip, ent_coef, vf_coef) = (0.2f32, 0.05f32, 0.5f32);
        let o = || tensor2(obs.clone(), n, dim, &dev);
        let a = || tensor2(act.clone(), n, ACTION_DIM, &dev);
        let t = |v: &Vec<f32>| tensor1(v.clone(), &dev);

        let actor = actor_side(
            &net,
            ActorInputs {
                obs: o(),
                act: a(),
                old_lp: t(&old_lp),
                adv: t(&adv),
                clip,
                ent_coef,
                extra: Some(ActorExtras {
                    bc: None,
                    anchor: None,
                }),
            },
        );
        let critic = critic_side(
            &net,
            CriticInputs {
                obs: o(),
                ret: t(&ret),
                v0: t(&v0),
                clip: Some(clip),
                vf_coef,
            },
        );
        let mut split = critic.grads;
        merge_grads(&net, &mut split, actor.grads.expect("the actor moves"));
        let split = flat(&net, &split);

        let (_, log_prob, entropy) = net.policy_terms(o(), a());
        let ratio = (log_prob - t(&old_lp)).exp();
        let pg = (t(&adv).neg() * ratio.clone())
            .max_pair(t(&adv).neg() * ratio.clamp(1.0 - clip, 1.0 + clip))
            .mean();
        let v = net.value(o());
        let v_clipped = t(&v0) + (v.clone() - t(&v0)).clamp(-clip, clip);
        let v_loss = (v - t(&ret))
            .square()
            .max_pair((v_clipped - t(&ret)).square())
            .mean()
            .mul_scalar(0.5);
        let ent = entropy.mean();
        let figures = (
            pg.clone().detach().into_scalar::<f32>(),
            ent.clone().detach().into_scalar::<f32>(),
            v_loss.clone().detach().into_scalar::<f32>(),
        );
        let whole = pg - ent.mul_scalar(ent_coef) + v_loss.mul_scalar(vf_coef);
        let whole = flat(&net, &GradientsParams::from_grads(whole.backward(), &net));

        let close = |x: f32, y: f32| (x - y).abs() <= 1e-6 * x.abs().max(1.0);
        assert!(
            close(actor.pg_loss, figures.0),
            "{} {}",
            actor.pg_loss,
            figures.0
        );
        assert!(close(actor.entropy, figures.1));
        assert!(close(critic.v_loss, figures.2));
        assert_eq!(split.len(), whole.len());
        assert!(
            whole.iter().any(|g| g.abs() > 1e-6),
            "a gradient of all zeros"
        );
        for (k, (x, y)) in whole.iter().zip(&split).enumerate() {
            assert!(close(*x, *y), "gradient {k}: {x} vs {y}");
        }
    }
}
