//! Random GU layouts on a scenario's site: training draws a fresh layout for every episode, and
//! evaluation uses held-out layouts drawn from a separate seed stream.
//!
//! GUs stand on streets ([`crate::site::Site::random_street_point`]) at the scenario's antenna
//! height. Positions are continuous, so a training episode repeats an evaluation layout with
//! probability zero; the streams are also seeded apart ([`held_out`] derives its seed with the
//! tag `"held-out-layouts"`, training environments from the trainer's seed and their index).

use nalgebra::Vector3;
use rand::{Rng, SeedableRng, rngs::StdRng};
use serde::{Deserialize, Serialize};

use crate::scenario::World;
use crate::seed::derive_seed;

/// How many GUs a random layout has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct LayoutConfig {
    pub min_gus: usize,
    pub max_gus: usize,
}

impl LayoutConfig {
    /// Exactly the scenario's GU count.
    pub fn like(world: &World) -> Self {
        let n = world.gus_enu_m.len();
        LayoutConfig {
            min_gus: n,
            max_gus: n,
        }
    }
}

/// A random layout of `min_gus..=max_gus` GUs on the world's streets; `None` if the site has no
/// room (no street point found in 10,000 tries).
pub fn random_layout(
    world: &World,
    cfg: &LayoutConfig,
    rng: &mut impl Rng,
) -> Option<Vec<Vector3<f64>>> {
    let (lo, hi) = (cfg.min_gus.max(1), cfg.max_gus.max(cfg.min_gus.max(1)));
    let n = rng.random_range(lo..=hi);
    let z = world.scenario.gus.height_m;
    let side = world.scenario.area.size_m;
    (0..n)
        .map(|_| {
            world
                .site
                .random_street_point(rng, side, 10_000)
                .map(|p| Vector3::new(p[0], p[1], z))
        })
        .collect()
}

/// The seed of the evaluation layouts every report uses (`ckmpilot-train eval-policy`,
/// `reproduce`, the Python package's `plan(layout=k)`).
pub const EVAL_LAYOUT_SEED: u64 = 2026;

/// `n` held-out evaluation layouts with the scenario's GU count, the same for the same `seed`.
pub fn held_out(world: &World, n: usize, seed: u64) -> Option<Vec<Vec<Vector3<f64>>>> {
    let mut rng = StdRng::seed_from_u64(derive_seed(seed, "held-out-layouts"));
    let cfg = LayoutConfig::like(world);
    (0..n)
        .map(|_| random_layout(world, &cfg, &mut rng))
        .collect()
}

/// The most held-out layouts one call draws (each a few hundred street samples): layout indices
/// run from 0 to this − 1.
pub const MAX_HELD_OUT_LAYOUTS: usize = 100_000;

/// Held-out evaluation layout `index` (from 0) of those seeded `seed` ([`held_out`]): the
/// layouts `ckmpilot-train eval-policy --seed SEED` scores, in its rows' order. Written
/// `SEED:INDEX` on command lines.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct HeldOutLayout {
    pub index: usize,
    pub seed: u64,
}

/// Why a [`HeldOutLayout`] cannot be drawn.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum HeldOutError {
    #[error("held-out layout {0}: layout indices run from 0 to {max}", max = MAX_HELD_OUT_LAYOUTS - 1)]
    Index(HeldOutLayout),
    #[error("held-out layout {0}: the site has no room for its GUs (too few street points)")]
    NoRoom(HeldOutLayout),
}

impl HeldOutLayout {
    /// This layout's GUs on `world`'s site (the same as row `index` of [`held_out`] for any
    /// count above `index`: the layouts are drawn one after another from one stream).
    pub fn gus(&self, world: &World) -> Result<Vec<Vector3<f64>>, HeldOutError> {
        if self.index >= MAX_HELD_OUT_LAYOUTS {
            return Err(HeldOutError::Index(*self));
        }
        held_out(world, self.index + 1, self.seed)
            .and_then(|mut layouts| layouts.pop())
            .ok_or(HeldOutError::NoRoom(*self))
    }
}

impl std::fmt::Display for HeldOutLayout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}", self.seed, self.index)
    }
}

impl std::str::FromStr for HeldOutLayout {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || {
            format!(
                "{s:?} is not a held-out layout: write SEED:INDEX (e.g. {EVAL_LAYOUT_SEED}:7), \
                 INDEX from 0 to {}",
                MAX_HELD_OUT_LAYOUTS - 1
            )
        };
        let (seed, index) = s.split_once(':').ok_or_else(bad)?;
        let seed = seed.trim().parse().map_err(|_| bad())?;
        let index = index.trim().parse().map_err(|_| bad())?;
        if index >= MAX_HELD_OUT_LAYOUTS {
            return Err(bad());
        }
        Ok(HeldOutLayout { index, seed })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;

    #[test]
    fn layouts_are_on_streets_in_the_area_and_reproducible() {
        let world = Scenario::paper().build().expect("world");
        let a = held_out(&world, 5, 7).expect("layouts");
        let b = held_out(&world, 5, 7).expect("layouts");
        assert_eq!(a, b);
        assert_ne!(a, held_out(&world, 5, 8).expect("layouts"));
        for layout in &a {
            assert_eq!(layout.len(), world.gus_enu_m.len());
            for g in layout {
                assert!(!world.site.is_inside_building([g.x, g.y]), "{g:?}");
                assert!((0.0..=1000.0).contains(&g.x) && (0.0..=1000.0).contains(&g.y));
                assert_eq!(g.z, world.scenario.gus.height_m);
            }
        }
    }

    #[test]
    fn a_held_out_layout_is_its_row_of_the_held_out_set_and_reads_back() {
        let world = Scenario::paper().build().expect("world");
        let all = held_out(&world, 6, 2026).expect("layouts");
        for index in [0, 5] {
            let l = HeldOutLayout { index, seed: 2026 };
            assert_eq!(l.gus(&world).as_ref(), Ok(&all[index]));
            assert_eq!(l.to_string().parse::<HeldOutLayout>(), Ok(l));
        }
        assert_eq!("7:3".parse(), Ok(HeldOutLayout { index: 3, seed: 7 }));
        for bad in ["7", "x:1", "7:-1", "7:1.5", "7:100000"] {
            let err = bad.parse::<HeldOutLayout>().expect_err(bad);
            assert!(err.contains(bad) && err.contains("SEED:INDEX"), "{err}");
        }
        let far = HeldOutLayout {
            index: MAX_HELD_OUT_LAYOUTS,
            seed: 1,
        };
        assert_eq!(far.gus(&world), Err(HeldOutError::Index(far)));
        assert!(
            far.gus(&world)
                .expect_err("too far")
                .to_string()
                .contains("1:100000")
        );
    }

    #[test]
    fn the_gu_count_stays_in_range() {
        let world = Scenario::paper().build().expect("world");
        let cfg = LayoutConfig {
            min_gus: 3,
            max_gus: 6,
        };
        let mut rng = StdRng::seed_from_u64(1);
        let counts: Vec<usize> = (0..200)
            .map(|_| random_layout(&world, &cfg, &mut rng).expect("layout").len())
            .collect();
        assert!(counts.iter().all(|c| (3..=6).contains(c)));
        assert!(counts.contains(&3) && counts.contains(&6));
    }
}
