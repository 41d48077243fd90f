//! The site: buildings as extruded footprints over flat ground (z = 0), with a spatial index.
//!
//! A site comes either from a seeded synthetic city ([`synthetic`], ITU-R P.1410 statistics) or
//! from real footprints ([`geojson`]). The one geometric query everything else needs is
//! [`Site::for_each_blocking`]: which buildings does the straight segment between two points
//! pass through below their roofs, and where. It is exact for prisms (up to floating point).

pub mod building;
pub mod geojson;
pub mod index;
pub mod synthetic;

use std::ops::ControlFlow;

use nalgebra::Vector3;

pub use building::{Aabb2, Building, BuildingError};
use index::GridIndex;

/// One building that blocks a segment: where the segment is inside its footprint and below its roof.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Blockage {
    /// Entry and exit parameters along the segment from its lower end (t = 0) to its upper end (t = 1).
    pub t_in: f64,
    pub t_out: f64,
    /// Roof height, m.
    pub roof_m: f64,
}

/// A set of buildings with a uniform-grid spatial index.
#[derive(Debug, Clone)]
pub struct Site {
    buildings: Vec<Building>,
    index: GridIndex,
    max_height_m: f64,
}

impl Site {
    /// Default index cell size, m: about one urban block, so a building touches at most four cells.
    pub const DEFAULT_CELL_M: f64 = 50.0;

    pub fn new(buildings: Vec<Building>) -> Self {
        Self::with_cell_size(buildings, Self::DEFAULT_CELL_M)
    }

    pub fn with_cell_size(buildings: Vec<Building>, cell_m: f64) -> Self {
        let max_height_m = buildings.iter().map(|b| b.height_m).fold(0.0, f64::max);
        let index = GridIndex::build(&buildings, cell_m);
        Site {
            buildings,
            index,
            max_height_m,
        }
    }

    pub fn buildings(&self) -> &[Building] {
        &self.buildings
    }

    /// Height of the tallest building, m (0 for an empty site).
    pub fn max_height_m(&self) -> f64 {
        self.max_height_m
    }

    /// Horizontal extent of all buildings.
    pub fn extent(&self) -> Aabb2 {
        self.index.extent()
    }

    /// Whether the horizontal point is inside some building's footprint.
    pub fn is_inside_building(&self, p: [f64; 2]) -> bool {
        // Every building is taller than 0 m (checked at construction).
        self.roof_height_at(p) > 0.0
    }

    /// A uniformly random point on a street of the square `[0, size_m]²`: 10 m inside the edge
    /// (a quarter of the side for tiny areas) and 1 m clear of every wall; `None` after
    /// `max_tries` rejections.
    pub fn random_street_point(
        &self,
        rng: &mut impl rand::Rng,
        size_m: f64,
        max_tries: usize,
    ) -> Option<[f64; 2]> {
        let (margin, clear) = (10.0f64.min(size_m / 4.0), 1.0);
        (0..max_tries).find_map(|_| {
            let x = rng.random_range(margin..size_m - margin);
            let y = rng.random_range(margin..size_m - margin);
            [
                (0.0, 0.0),
                (clear, 0.0),
                (-clear, 0.0),
                (0.0, clear),
                (0.0, -clear),
            ]
            .iter()
            .all(|(dx, dy)| !self.is_inside_building([x + dx, y + dy]))
            .then_some([x, y])
        })
    }

    /// Roof height at a horizontal point, m: the tallest building whose footprint holds it, 0 on
    /// the street.
    pub fn roof_height_at(&self, p: [f64; 2]) -> f64 {
        self.index
            .cell_of(p)
            .map(|cell| {
                self.index
                    .cell(cell)
                    .iter()
                    .map(|&i| &self.buildings[i as usize])
                    .filter(|b| b.contains_xy(p))
                    .map(|b| b.height_m)
                    .fold(0.0, f64::max)
            })
            .unwrap_or(0.0)
    }

    /// Calls `f` for every building the segment `p`–`q` passes through below its roof; `f` may
    /// stop the walk early. The walk always runs from the lower end to the upper end, so the answer
    /// does not depend on the order of `p` and `q`.
    pub fn for_each_blocking(
        &self,
        p: &Vector3<f64>,
        q: &Vector3<f64>,
        mut f: impl FnMut(Blockage) -> ControlFlow<()>,
    ) -> ControlFlow<()> {
        let (lo, hi) = Site::ordered(p, q);
        if lo.z >= self.max_height_m {
            return ControlFlow::Continue(());
        }
        let dz = hi.z - lo.z;
        // Above the tallest roof nothing can block: only the low part of the segment is walked.
        let t_max = if hi.z > self.max_height_m {
            (self.max_height_m - lo.z) / dz
        } else {
            1.0
        };
        let a = [lo.x, lo.y];
        let d = [hi.x - lo.x, hi.y - lo.y];
        let mut seen = SeenSet::default();
        self.index.for_each_cell(a, d, t_max, |cell| {
            for &id in self.index.cell(cell) {
                if !seen.insert(id) {
                    continue;
                }
                let b = &self.buildings[id as usize];
                // Intervals over the whole segment, so `t_out` is the true exit of the footprint
                // even where it lies above the walked part.
                b.for_each_interval(a, d, 1.0, |t_in, t_out| {
                    // z rises along t, so the segment is lowest at the entry point.
                    if t_in <= t_max && lo.z + t_in * dz < b.height_m {
                        f(Blockage {
                            t_in,
                            t_out,
                            roof_m: b.height_m,
                        })
                    } else {
                        ControlFlow::Continue(())
                    }
                })?;
            }
            ControlFlow::Continue(())
        })
    }

    /// The two end points of a segment, lower first (ties broken by x, then y): the canonical
    /// direction in which segments are walked, which makes every query symmetric.
    pub fn ordered<'a>(
        p: &'a Vector3<f64>,
        q: &'a Vector3<f64>,
    ) -> (&'a Vector3<f64>, &'a Vector3<f64>) {
        if (p.z, p.x, p.y) <= (q.z, q.x, q.y) {
            (p, q)
        } else {
            (q, p)
        }
    }

    /// Whether the straight segment between `p` and `q` clears every building.
    pub fn is_los(&self, p: &Vector3<f64>, q: &Vector3<f64>) -> bool {
        self.for_each_blocking(p, q, |_| ControlFlow::Break(()))
            .is_continue()
    }
}

/// Building ids already tested on this walk (a building spans several cells). Overflowing it only
/// costs a repeated test: repeated blockages are harmless to the callers (identical edges).
struct SeenSet {
    ids: [u32; 48],
    len: usize,
}

impl Default for SeenSet {
    fn default() -> Self {
        SeenSet {
            ids: [0; 48],
            len: 0,
        }
    }
}

impl SeenSet {
    fn insert(&mut self, id: u32) -> bool {
        if self.ids[..self.len].contains(&id) {
            return false;
        }
        if self.len < self.ids.len() {
            self.ids[self.len] = id;
            self.len += 1;
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z)
    }

    fn wall_site() -> Site {
        // A 2 m thick, 30 m tall wall along y from x = 49 to x = 51.
        let wall = Building::rectangle([49.0, -100.0], [51.0, 100.0], 30.0).expect("valid wall");
        Site::new(vec![wall])
    }

    #[test]
    fn a_wall_between_two_points_blocks() {
        let site = wall_site();
        assert!(!site.is_los(&v(0.0, 0.0, 1.5), &v(100.0, 0.0, 1.5)));
        assert!(!site.is_los(&v(0.0, 0.0, 1.5), &v(100.0, 0.0, 50.0)));
        // Over the top: at x = 49 the ray is at 1.5 + 49/100·(80 − 1.5) = 39.97 m > 30 m.
        assert!(site.is_los(&v(0.0, 0.0, 1.5), &v(100.0, 0.0, 80.0)));
        // Beside the wall.
        assert!(site.is_los(&v(0.0, 150.0, 1.5), &v(100.0, 150.0, 1.5)));
        // Both on the same side.
        assert!(site.is_los(&v(0.0, 0.0, 1.5), &v(40.0, 10.0, 1.5)));
    }

    #[test]
    fn blockage_reports_entry_and_roof() {
        let site = wall_site();
        let mut seen = vec![];
        let _ = site.for_each_blocking(&v(100.0, 0.0, 20.0), &v(0.0, 0.0, 1.5), |b| {
            seen.push(b);
            ControlFlow::Continue(())
        });
        assert_eq!(seen.len(), 1);
        // The walk starts at the lower point (0, 0, 1.5): entry at x = 49 → t = 0.49.
        assert!((seen[0].t_in - 0.49).abs() < 1e-9, "{:?}", seen[0]);
        assert!((seen[0].t_out - 0.51).abs() < 1e-9);
        assert_eq!(seen[0].roof_m, 30.0);
    }

    #[test]
    fn concave_polygon_is_exact() {
        // A U-shaped building open to the north: the notch x ∈ [10, 20], y ∈ [10, 30] is empty.
        let u = Building::polygon(
            vec![
                [0.0, 0.0],
                [30.0, 0.0],
                [30.0, 30.0],
                [20.0, 30.0],
                [20.0, 10.0],
                [10.0, 10.0],
                [10.0, 30.0],
                [0.0, 30.0],
            ],
            20.0,
        )
        .expect("valid polygon");
        assert!(u.contains_xy([5.0, 20.0]));
        assert!(!u.contains_xy([15.0, 20.0]));
        assert!(u.contains_xy([15.0, 5.0]));
        let site = Site::new(vec![u]);
        // Straight down the notch, from north: clear.
        assert!(site.is_los(&v(15.0, 50.0, 1.5), &v(15.0, 12.0, 1.5)));
        // Across the two arms at y = 20: two separate blockages.
        let mut n = 0;
        let _ = site.for_each_blocking(&v(-5.0, 20.0, 1.5), &v(35.0, 20.0, 1.5), |_| {
            n += 1;
            ControlFlow::Continue(())
        });
        assert_eq!(n, 2);
    }

    #[test]
    fn bad_footprints_are_rejected() {
        assert_eq!(
            Building::polygon(vec![[0.0, 0.0], [1.0, 1.0]], 5.0),
            Err(BuildingError::TooFewVertices(2))
        );
        assert_eq!(
            Building::polygon(vec![[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]], 5.0),
            Err(BuildingError::ZeroArea)
        );
        assert_eq!(
            Building::rectangle([0.0, 0.0], [1.0, 1.0], -2.0),
            Err(BuildingError::BadHeight(-2.0))
        );
        assert!(matches!(
            Building::polygon(vec![[0.0, f64::NAN], [1.0, 0.0], [1.0, 1.0]], 5.0),
            Err(BuildingError::NonFiniteVertex { index: 0, .. })
        ));
        // Issue 14, validation holes: a bow-tie and a 1e6 m roof were accepted.
        assert_eq!(
            Building::polygon(vec![[0.0, 0.0], [2.0, 2.0], [2.0, 0.0], [0.0, 1.0]], 5.0),
            Err(BuildingError::SelfIntersecting(0, 2))
        );
        assert_eq!(
            Building::rectangle([0.0, 0.0], [1.0, 1.0], 1e6),
            Err(BuildingError::BadHeight(1e6))
        );
        // A concave but simple ring (an L) is fine, and so is the tallest roof allowed.
        let l = vec![
            [0.0, 0.0],
            [2.0, 0.0],
            [2.0, 1.0],
            [1.0, 1.0],
            [1.0, 2.0],
            [0.0, 2.0],
        ];
        assert!(Building::polygon(l, building::MAX_BUILDING_HEIGHT_M).is_ok());
    }

    fn random_site() -> Site {
        synthetic::SyntheticCity::preset(synthetic::CityPreset::Urban, 400.0).generate(5)
    }

    proptest! {
        #[test]
        fn los_test_is_symmetric(
            x1 in -50.0f64..450.0, y1 in -50.0f64..450.0, z1 in 0.0f64..80.0,
            x2 in -50.0f64..450.0, y2 in -50.0f64..450.0, z2 in 0.0f64..300.0,
        ) {
            let site = random_site();
            let (p, q) = (v(x1, y1, z1), v(x2, y2, z2));
            prop_assert_eq!(site.is_los(&p, &q), site.is_los(&q, &p));
        }

        #[test]
        fn index_agrees_with_brute_force(
            x1 in 0.0f64..400.0, y1 in 0.0f64..400.0,
            x2 in 0.0f64..400.0, y2 in 0.0f64..400.0, z2 in 1.5f64..200.0,
        ) {
            let site = random_site();
            let (p, q) = (v(x1, y1, 1.5), v(x2, y2, z2));
            let brute = site.buildings().iter().any(|b| {
                let one = Site::new(vec![b.clone()]);
                !one.is_los(&p, &q)
            });
            prop_assert_eq!(!site.is_los(&p, &q), brute);
        }
    }
}
