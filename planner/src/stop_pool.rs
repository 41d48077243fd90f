//! A pool of training layouts planned ahead with the closed tour's stops: what the stops target
//! ([`crate::mission::TargetRule::Stops`]) trains on. Planning a layout's stops asks the
//! planning channel about every candidate service point (~0.2 s of one core a layout with a CKM
//! on the paper site, more than a training episode), so the pool is planned once
//! ([`StopPool::plan`], in parallel) and each training episode draws a layout of it
//! ([`StopPool::sampler`]). The file is JSON, written and read by the caller.

use std::sync::Arc;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng, rngs::StdRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::channel::ChannelModel;
use crate::env::PlannedLayout;
use crate::export::summary::scenario_hash;
use crate::layouts::{LayoutConfig, random_layout};
use crate::mission::{MissionParams, StopPlan, Visits};
use crate::planners::closed_tour;
use crate::scenario::World;
use crate::seed::{derive_seed, splitmix64};
use crate::vec_env::LayoutSampler;

/// The `format` of a pool this build writes and reads.
pub const STOP_POOL_FORMAT: &str = "ckmpilot-stop-pool/1";

/// One layout of a pool with its stops.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PooledLayout {
    pub gus_enu_m: Vec<Vector3<f64>>,
    /// The closed tour's stops for these GUs ([`closed_tour::visits_for`]).
    pub plan: StopPlan,
}

/// Layouts planned ahead for the stops target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StopPool {
    pub format: String,
    /// The scenario the layouts and stops are for ([`scenario_hash`]).
    pub scenario_sha256: String,
    /// The planning channel the stops were planned with.
    pub channel: String,
    /// The seed the layouts were drawn with.
    pub seed: u64,
    pub layout_config: LayoutConfig,
    pub layouts: Vec<PooledLayout>,
}

/// Why a pool cannot be used.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum StopPoolError {
    #[error("format {got:?} is not {STOP_POOL_FORMAT:?}")]
    Format { got: String },
    #[error("the pool was planned for another scenario (sha256 {pool}, this one {world})")]
    Scenario { pool: String, world: String },
    #[error("the pool has no layouts")]
    Empty,
    #[error("layout {index} has {gus} GUs, but the observation has 1 to {max} slots")]
    GuCount {
        index: usize,
        gus: usize,
        max: usize,
    },
    #[error("layout {index}: its stops name a GU it does not have, or do not start at the first")]
    Stops { index: usize },
    #[error("the pool was planned with {pool}, but the planning channel is {channel}")]
    Channel { pool: String, channel: String },
}

impl StopPool {
    /// `n` layouts of `cfg` in `world` drawn from `seed` (the scenario's own where the site has
    /// no room), each planned by the closed tour with a channel from `channel()` (one per
    /// layout, in parallel: a CKM instance is not shared between threads; and one first, for
    /// the pool's channel name); `planned()` runs after each layout.
    pub fn plan<E: Send>(
        world: &World,
        cfg: LayoutConfig,
        n: usize,
        seed: u64,
        channel: &(dyn Fn() -> Result<Arc<dyn ChannelModel>, E> + Sync),
        planned: &(dyn Fn() + Sync),
    ) -> Result<Self, E> {
        let params = MissionParams::from_world(world);
        let mut rng = StdRng::seed_from_u64(splitmix64(derive_seed(seed, "stop-pool")));
        let gus: Vec<Vec<Vector3<f64>>> = (0..n)
            .map(|_| {
                random_layout(world, &cfg, &mut rng).unwrap_or_else(|| world.gus_enu_m.clone())
            })
            .collect();
        let name = channel()?.name().to_owned();
        let layouts = gus
            .into_par_iter()
            .map(|gus_enu_m| {
                let plan = closed_tour::stop_plan(&params, &gus_enu_m, channel()?.as_ref());
                planned();
                Ok(PooledLayout { gus_enu_m, plan })
            })
            .collect::<Result<Vec<_>, E>>()?;
        Ok(StopPool {
            format: STOP_POOL_FORMAT.into(),
            scenario_sha256: scenario_hash(&world.scenario),
            channel: name,
            seed,
            layout_config: cfg,
            layouts,
        })
    }

    /// Whether the pool can train in `world` over the planning channel named `channel`, with
    /// `max_gus` observation slots.
    pub fn check(&self, world: &World, channel: &str, max_gus: usize) -> Result<(), StopPoolError> {
        if self.format != STOP_POOL_FORMAT {
            return Err(StopPoolError::Format {
                got: self.format.clone(),
            });
        }
        let here = scenario_hash(&world.scenario);
        if self.scenario_sha256 != here {
            return Err(StopPoolError::Scenario {
                pool: self.scenario_sha256.clone(),
                world: here,
            });
        }
        if self.channel != channel {
            return Err(StopPoolError::Channel {
                pool: self.channel.clone(),
                channel: channel.into(),
            });
        }
        if self.layouts.is_empty() {
            return Err(StopPoolError::Empty);
        }
        for (index, l) in self.layouts.iter().enumerate() {
            let gus = l.gus_enu_m.len();
            if gus == 0 || gus > max_gus {
                return Err(StopPoolError::GuCount {
                    index,
                    gus,
                    max: max_gus,
                });
            }
            if l.plan.next != 0 || !Visits::Stops(l.plan.clone()).fits(gus) {
                return Err(StopPoolError::Stops { index });
            }
        }
        Ok(())
    }

    /// Each new episode's layout: one of the pool's, uniformly at random.
    pub fn sampler(self: Arc<Self>) -> Box<LayoutSampler> {
        Box::new(move |rng: &mut StdRng| {
            let l = &self.layouts[rng.random_range(0..self.layouts.len().max(1))];
            PlannedLayout {
                gus_enu_m: l.gus_enu_m.clone(),
                visits: Some(Visits::Stops(l.plan.clone())),
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;

    #[test]
    fn a_pool_plans_the_closed_tours_stops_draws_them_and_refuses_what_does_not_fit() {
        let world = Scenario::paper().build().expect("world");
        let a2g: Arc<dyn ChannelModel> = Arc::new(world.a2g_channel());
        let cfg = LayoutConfig {
            min_gus: 4,
            max_gus: 6,
        };
        let make = || Ok::<_, std::convert::Infallible>(a2g.clone());
        let pool = StopPool::plan(&world, cfg, 3, 5, &make, &|| {}).expect("pool");
        assert_eq!(
            pool,
            StopPool::plan(&world, cfg, 3, 5, &make, &|| {}).expect("again")
        );
        assert_eq!(pool.layouts.len(), 3);
        assert_eq!(pool.channel, a2g.name());
        let params = MissionParams::from_world(&world);
        for l in &pool.layouts {
            assert!((4..=6).contains(&l.gus_enu_m.len()));
            let want = closed_tour::stop_plan(&params, &l.gus_enu_m, a2g.as_ref());
            assert_eq!(l.plan, want);
            // Every GU is served by some stop.
            for g in 0..l.gus_enu_m.len() {
                assert!(l.plan.stops.iter().any(|s| s.gus.contains(&g)), "GU {g}");
            }
        }
        let max = world.scenario.env.max_gus;
        pool.check(&world, a2g.name(), max).expect("fits");
        let json = serde_json::to_string(&pool).expect("json");
        let back: StopPool = serde_json::from_str(&json).expect("read");
        assert_eq!(back, pool);

        let pool = Arc::new(pool);
        let draw = pool.clone().sampler();
        let mut rng = StdRng::seed_from_u64(1);
        for _ in 0..6 {
            let l = draw(&mut rng);
            let Some(Visits::Stops(plan)) = &l.visits else {
                panic!("a pooled layout comes with its stops");
            };
            let k = pool
                .layouts
                .iter()
                .position(|p| p.gus_enu_m == l.gus_enu_m)
                .expect("a pool layout");
            assert_eq!(plan, &pool.layouts[k].plan);
        }

        let mut bad = (*pool).clone();
        bad.channel = "ckm".into();
        assert!(matches!(
            bad.check(&world, a2g.name(), max),
            Err(StopPoolError::Channel { .. })
        ));
        let mut bad = (*pool).clone();
        bad.layouts[1].plan.stops[0].gus[0] = 99;
        assert_eq!(
            bad.check(&world, a2g.name(), max),
            Err(StopPoolError::Stops { index: 1 })
        );
        assert!(matches!(
            pool.check(&world, a2g.name(), 3),
            Err(StopPoolError::GuCount { .. })
        ));
        let mut bad = (*pool).clone();
        bad.format = "other".into();
        assert!(matches!(
            bad.check(&world, a2g.name(), max),
            Err(StopPoolError::Format { .. })
        ));
        let mut bad = (*pool).clone();
        bad.scenario_sha256 = "0".into();
        assert!(matches!(
            bad.check(&world, a2g.name(), max),
            Err(StopPoolError::Scenario { .. })
        ));
    }
}
