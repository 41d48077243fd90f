//! Many [`MissionEnv`]s stepped together (rayon), with automatic reset, for training throughput.

use rand::{SeedableRng, rngs::StdRng};
use rayon::prelude::*;

use crate::channel::ChannelModel;
use crate::env::{EnvError, MissionEnv, PlannedLayout};
use crate::layouts::{LayoutConfig, random_layout};
use crate::mission::ACTION_DIM;
use crate::scenario::World;
use crate::seed::splitmix64;

/// Draws the GU layout of a new episode (with its plan, where the target rule needs one the
/// environment cannot make: [`crate::env::PlannedLayout`]).
pub type LayoutSampler = dyn Fn(&mut StdRng) -> PlannedLayout + Send + Sync;

/// The layout stream of an environment seeded `seed` (a single environment's, or one of a
/// [`VecEnv`]'s).
pub fn layout_rng(seed: u64) -> StdRng {
    StdRng::seed_from_u64(splitmix64(seed))
}

/// The layout stream of environment `k` of a vector environment seeded `seed` ([`VecEnv::new`]).
pub fn member_layout_rng(seed: u64, k: usize) -> StdRng {
    layout_rng(seed ^ splitmix64(k as u64))
}

/// The layout stream of environment `k` of a training run seeded `run_seed` (the trainer's
/// environments; the Python package's environment seeded `run_seed` is environment 0).
pub fn training_layout_rng(run_seed: u64, k: usize) -> StdRng {
    member_layout_rng(crate::seed::derive_seed(run_seed, "ppo-layouts"), k)
}

/// Random layouts of `cfg` in `world` (the scenario's own layout where the site has no room,
/// never on the paper site): the trainer's and the Python package's sampler.
pub fn random_layouts(world: &World, cfg: LayoutConfig) -> Box<LayoutSampler> {
    let w = world.clone();
    Box::new(move |rng: &mut StdRng| {
        random_layout(&w, &cfg, rng)
            .unwrap_or_else(|| w.gus_enu_m.clone())
            .into()
    })
}

/// Outputs of one vectorised step; slices are indexed by environment.
#[derive(Debug, Default, Clone)]
pub struct VecStep {
    pub rewards: Vec<f64>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    /// `len() × obs_dim()`: for an environment whose episode ended this step, the observation of
    /// the state it reached, before the reset (a time-out bootstraps its value); zeros for the
    /// others.
    pub final_obs: Vec<f32>,
    /// For an environment whose episode ended this step: the mission time it reached and how
    /// many GUs it had served (0 for the others).
    pub final_time_s: Vec<f64>,
    pub final_gus_finished: Vec<usize>,
}

/// `N` environments; a finished one is reset at once with a fresh layout, so the observation
/// returned for it is the first of its next episode.
pub struct VecEnv<C> {
    envs: Vec<MissionEnv<C>>,
    rngs: Vec<StdRng>,
    sampler: Box<LayoutSampler>,
    /// A step or reset failed part-way (some environments moved on, others not): refuse to step
    /// until every environment is reset.
    broken: bool,
}

impl<C> std::fmt::Debug for VecEnv<C> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VecEnv")
            .field("n", &self.envs.len())
            .finish()
    }
}

impl<C: ChannelModel> VecEnv<C> {
    /// Environment `k`'s layouts come from its own RNG, [`member_layout_rng`]`(seed, k)`.
    pub fn new(
        envs: Vec<MissionEnv<C>>,
        sampler: Box<LayoutSampler>,
        seed: u64,
    ) -> Result<Self, EnvError> {
        let pairs = envs
            .into_iter()
            .enumerate()
            .map(|(k, e)| (e, member_layout_rng(seed, k)))
            .collect();
        VecEnv::with_rngs(pairs, sampler)
    }

    /// Each environment draws its layouts from the RNG beside it; each is reset now with its
    /// first one.
    pub fn with_rngs(
        pairs: Vec<(MissionEnv<C>, StdRng)>,
        sampler: Box<LayoutSampler>,
    ) -> Result<Self, EnvError> {
        let (mut envs, mut rngs): (Vec<_>, Vec<_>) = pairs.into_iter().unzip();
        for (e, r) in envs.iter_mut().zip(rngs.iter_mut()) {
            e.reset_planned(sampler(r))?;
        }
        Ok(VecEnv {
            envs,
            rngs,
            sampler,
            broken: false,
        })
    }

    /// Starts a new episode in every environment with the next layout of its stream.
    pub fn reset_all(&mut self) -> Result<(), EnvError> {
        let sampler = &self.sampler;
        let r = self
            .envs
            .iter_mut()
            .zip(self.rngs.iter_mut())
            .try_for_each(|(e, r)| e.reset_planned(sampler(r)));
        self.broken = r.is_err();
        r
    }

    pub fn len(&self) -> usize {
        self.envs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    pub fn envs(&self) -> &[MissionEnv<C>] {
        &self.envs
    }

    pub fn obs_dim(&self) -> usize {
        self.envs.first().map(|e| e.spec().dim()).unwrap_or(0)
    }

    /// Writes every environment's observation into `obs` (`len() × obs_dim()`).
    pub fn observe(&self, obs: &mut [f32]) {
        let dim = self.obs_dim();
        obs.par_chunks_mut(dim)
            .zip(self.envs.par_iter())
            .for_each(|(o, e)| e.observe(o));
    }

    /// Steps every environment with its row of `actions` (`len() × ACTION_DIM`), then writes the
    /// observations into `obs`.
    pub fn step(
        &mut self,
        actions: &[f64],
        obs: &mut [f32],
        out: &mut VecStep,
    ) -> Result<(), EnvError> {
        if self.broken {
            return Err(EnvError::Broken);
        }
        let n = self.envs.len();
        out.rewards.resize(n, 0.0);
        out.terminated.resize(n, false);
        out.truncated.resize(n, false);
        let sampler = &self.sampler;
        let dim = self.obs_dim();
        out.final_obs.resize(n * dim, 0.0);
        out.final_time_s.resize(n, 0.0);
        out.final_gus_finished.resize(n, 0);
        let r = self
            .envs
            .par_iter_mut()
            .zip(self.rngs.par_iter_mut())
            .zip(actions.par_chunks(ACTION_DIM))
            .zip(obs.par_chunks_mut(dim))
            .zip(out.rewards.par_iter_mut())
            .zip(
                out.terminated
                    .par_iter_mut()
                    .zip(out.truncated.par_iter_mut()),
            )
            .zip(out.final_obs.par_chunks_mut(dim))
            .zip(
                out.final_time_s
                    .par_iter_mut()
                    .zip(out.final_gus_finished.par_iter_mut()),
            )
            .try_for_each(
                |(((((((env, rng), a), o), r), (term, trunc)), fin), (t, g))| {
                    let tr = env.step(a)?;
                    *r = tr.reward;
                    *term = tr.terminated;
                    *trunc = tr.truncated;
                    if tr.terminated || tr.truncated {
                        env.observe(fin);
                        (*t, *g) = (env.time_s(), env.gus_finished());
                        env.reset_planned(sampler(rng))?;
                    } else {
                        fin.fill(0.0);
                        (*t, *g) = (0.0, 0);
                    }
                    env.observe(o);
                    Ok(())
                },
            );
        self.broken = r.is_err();
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::channel::A2gChannel;
    use crate::env::EnvConfig;
    use crate::scenario::Scenario;
    use rand::Rng;

    #[test]
    fn a_step_that_fails_part_way_leaves_the_vector_refusing_to_step_until_reset() {
        use std::sync::Arc;
        use std::sync::atomic::{AtomicBool, Ordering};
        let mut s = Scenario::paper();
        s.mission.t_max_s = 2.0;
        let world = s.build().expect("world");
        let ch = world.a2g_channel();
        let (good, bad) = (world.gus_enu_m.clone(), vec![world.gus_enu_m[0]; 99]);
        let fail = Arc::new(AtomicBool::new(false));
        let f = fail.clone();
        let sampler: Box<LayoutSampler> = Box::new(move |_: &mut StdRng| {
            if f.load(Ordering::SeqCst) {
                bad.clone()
            } else {
                good.clone()
            }
            .into()
        });
        let make = || MissionEnv::new(&world, ch, EnvConfig::default()).expect("env");
        let mut v = VecEnv::new(vec![make(), make()], sampler, 1).expect("vec env");
        let mut obs = vec![0.0f32; 2 * v.obs_dim()];
        let mut out = VecStep::default();
        let a = vec![0.0; 2 * ACTION_DIM];
        v.step(&a, &mut obs, &mut out).expect("first step");
        // The episodes end at T_max = 2 s and the new layouts do not fit: the step fails ...
        fail.store(true, Ordering::SeqCst);
        let e = v
            .step(&a, &mut obs, &mut out)
            .expect_err("a reset that cannot be done");
        assert!(matches!(e, EnvError::GuCount { got: 99, .. }), "{e}");
        // ... and the vector refuses the next, whichever environments had moved on.
        assert_eq!(v.step(&a, &mut obs, &mut out), Err(EnvError::Broken));
        assert!(v.reset_all().is_err());
        assert_eq!(v.step(&a, &mut obs, &mut out), Err(EnvError::Broken));
        fail.store(false, Ordering::SeqCst);
        v.reset_all().expect("reset");
        v.step(&a, &mut obs, &mut out).expect("steps again");
    }

    #[test]
    fn vectorised_steps_match_single_steps_and_reset_on_done() {
        let mut s = Scenario::paper();
        s.mission.t_max_s = 5.0;
        let world = s.build().expect("world");
        let ch = A2gChannel {
            params: world.a2g,
            carrier_hz: world.scenario.radio.carrier_hz,
        };
        let fixed = world.gus_enu_m.clone();
        let make = || MissionEnv::new(&world, ch, EnvConfig::default()).expect("env");
        let sampler: Box<LayoutSampler> = Box::new(move |_rng: &mut StdRng| fixed.clone().into());
        let mut v = VecEnv::new(vec![make(), make(), make()], sampler, 1).expect("vec env");
        let mut single = make();
        let dim = v.obs_dim();
        let mut obs = vec![0.0f32; 3 * dim];
        let mut out = VecStep::default();
        let mut rng = StdRng::seed_from_u64(5);
        for t in 0..5 {
            let a: Vec<f64> = (0..3 * ACTION_DIM)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            v.step(&a, &mut obs, &mut out).expect("step");
            let tr = single.step(&a[..ACTION_DIM]).expect("single");
            assert_eq!(out.rewards[0], tr.reward);
            assert_eq!(out.truncated[0], tr.truncated);
            let mut o = vec![0.0f32; dim];
            single.observe(&mut o);
            if t == 4 {
                // T_max = 5 s: every env was truncated and reset to t = 0; the state each one
                // reached is in final_obs.
                assert!(out.truncated.iter().all(|x| *x));
                assert!(v.envs().iter().all(|e| e.time_s() == 0.0));
                assert_eq!(&out.final_obs[..dim], &o[..]);
                assert_ne!(&obs[..dim], &o[..]);
            } else {
                assert_eq!(&obs[..dim], &o[..]);
                assert!(out.final_obs.iter().all(|x| *x == 0.0));
            }
        }
    }
}
