//! A building: an extruded footprint (polygon and roof height), and the horizontal boxes the
//! spatial index files it under.

use std::ops::ControlFlow;
use thiserror::Error;

/// Axis-aligned box in the horizontal plane, metres ENU.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb2 {
    pub min: [f64; 2],
    pub max: [f64; 2],
}

impl Aabb2 {
    /// The empty box (union identity).
    pub const EMPTY: Aabb2 = Aabb2 {
        min: [f64::INFINITY, f64::INFINITY],
        max: [f64::NEG_INFINITY, f64::NEG_INFINITY],
    };

    pub fn union(self, o: Aabb2) -> Aabb2 {
        Aabb2 {
            min: [self.min[0].min(o.min[0]), self.min[1].min(o.min[1])],
            max: [self.max[0].max(o.max[0]), self.max[1].max(o.max[1])],
        }
    }

    pub fn contains(&self, p: [f64; 2]) -> bool {
        p[0] >= self.min[0] && p[0] <= self.max[0] && p[1] >= self.min[1] && p[1] <= self.max[1]
    }

    /// Parameter interval `[t0, t1] ⊂ [t_lo, t_hi]` of `a + t·d` inside the box (Liang–Barsky).
    pub fn clip(&self, a: [f64; 2], d: [f64; 2], t_lo: f64, t_hi: f64) -> Option<(f64, f64)> {
        let (mut t0, mut t1) = (t_lo, t_hi);
        for k in 0..2 {
            if d[k].abs() < 1e-12 {
                if a[k] < self.min[k] || a[k] > self.max[k] {
                    return None;
                }
                continue;
            }
            let inv = 1.0 / d[k];
            let (mut ta, mut tb) = ((self.min[k] - a[k]) * inv, (self.max[k] - a[k]) * inv);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            t0 = t0.max(ta);
            t1 = t1.min(tb);
            if t0 > t1 {
                return None;
            }
        }
        Some((t0, t1))
    }
}

/// Bad building geometry.
#[derive(Debug, Error, PartialEq)]
pub enum BuildingError {
    #[error("a footprint needs at least 3 distinct vertices, got {0}")]
    TooFewVertices(usize),
    #[error("footprint vertex {index} is not finite: ({x}, {y})")]
    NonFiniteVertex { index: usize, x: f64, y: f64 },
    #[error("footprint has zero area")]
    ZeroArea,
    #[error("building height must be a finite number in (0, {MAX_BUILDING_HEIGHT_M}] m, got {0}")]
    BadHeight(f64),
    #[error("footprint edges {0} and {1} cross: the ring intersects itself (a bow-tie?)")]
    SelfIntersecting(usize, usize),
}

/// The tallest roof accepted, m (the tallest building stands 828 m).
pub const MAX_BUILDING_HEIGHT_M: f64 = 1000.0;

/// One building: a footprint polygon (outer ring, ENU metres) extruded from the ground to a flat roof.
#[derive(Debug, Clone, PartialEq)]
pub struct Building {
    pub(super) footprint_enu_m: Vec<[f64; 2]>,
    pub(super) height_m: f64,
    pub(super) bbox: Aabb2,
    /// Axis-aligned rectangle: the bbox *is* the footprint, which allows a slab test.
    pub(super) is_rect: bool,
}

impl Building {
    /// An axis-aligned rectangular building.
    pub fn rectangle(min: [f64; 2], max: [f64; 2], height_m: f64) -> Result<Self, BuildingError> {
        let ring = vec![min, [max[0], min[1]], max, [min[0], max[1]]];
        let mut b = Building::polygon(ring, height_m)?;
        b.is_rect = true;
        Ok(b)
    }

    /// A building with an arbitrary simple polygon footprint (either orientation; a repeated
    /// closing vertex is dropped).
    pub fn polygon(mut ring: Vec<[f64; 2]>, height_m: f64) -> Result<Self, BuildingError> {
        if !(height_m.is_finite() && height_m > 0.0 && height_m <= MAX_BUILDING_HEIGHT_M) {
            return Err(BuildingError::BadHeight(height_m));
        }
        for (index, p) in ring.iter().enumerate() {
            if !(p[0].is_finite() && p[1].is_finite()) {
                return Err(BuildingError::NonFiniteVertex {
                    index,
                    x: p[0],
                    y: p[1],
                });
            }
        }
        ring.dedup();
        if ring.len() > 1 && ring.first() == ring.last() {
            ring.pop();
        }
        if ring.len() < 3 {
            return Err(BuildingError::TooFewVertices(ring.len()));
        }
        if signed_area(&ring).abs() < 1e-9 {
            return Err(BuildingError::ZeroArea);
        }
        if let Some((a, b)) = crossing_edges(&ring) {
            return Err(BuildingError::SelfIntersecting(a, b));
        }
        let bbox = ring
            .iter()
            .fold(Aabb2::EMPTY, |b, p| b.union(Aabb2 { min: *p, max: *p }));
        Ok(Building {
            footprint_enu_m: ring,
            height_m,
            bbox,
            is_rect: false,
        })
    }

    pub fn footprint_enu_m(&self) -> &[[f64; 2]] {
        &self.footprint_enu_m
    }

    pub fn height_m(&self) -> f64 {
        self.height_m
    }

    pub fn bbox(&self) -> Aabb2 {
        self.bbox
    }

    /// Footprint area in m².
    pub fn area_m2(&self) -> f64 {
        signed_area(&self.footprint_enu_m).abs()
    }

    /// Whether the horizontal point lies inside the footprint (even–odd rule).
    pub fn contains_xy(&self, p: [f64; 2]) -> bool {
        if !self.bbox.contains(p) {
            return false;
        }
        if self.is_rect {
            return true;
        }
        let ring = &self.footprint_enu_m;
        let mut inside = false;
        let mut j = ring.len() - 1;
        for i in 0..ring.len() {
            let (pi, pj) = (ring[i], ring[j]);
            if (pi[1] > p[1]) != (pj[1] > p[1]) {
                let x = pj[0] + (p[1] - pj[1]) / (pi[1] - pj[1]) * (pi[0] - pj[0]);
                if p[0] < x {
                    inside = !inside;
                }
            }
            j = i;
        }
        inside
    }

    /// Calls `f(t0, t1)` for each parameter interval of `a + t·d`, `t ∈ [0, t_max]`, inside the
    /// footprint.
    pub(super) fn for_each_interval(
        &self,
        a: [f64; 2],
        d: [f64; 2],
        t_max: f64,
        mut f: impl FnMut(f64, f64) -> ControlFlow<()>,
    ) -> ControlFlow<()> {
        let Some((t0, t1)) = self.bbox.clip(a, d, 0.0, t_max) else {
            return ControlFlow::Continue(());
        };
        if self.is_rect {
            return f(t0, t1);
        }
        // General polygon: crossings of the segment with the edges, then walk them in order.
        let ring = &self.footprint_enu_m;
        let mut ts: Vec<f64> = Vec::with_capacity(8);
        let mut j = ring.len() - 1;
        for i in 0..ring.len() {
            let (p, q) = (ring[j], ring[i]);
            let e = [q[0] - p[0], q[1] - p[1]];
            let denom = d[0] * e[1] - d[1] * e[0];
            if denom.abs() > 1e-15 {
                let w = [p[0] - a[0], p[1] - a[1]];
                let t = (w[0] * e[1] - w[1] * e[0]) / denom;
                let u = (w[0] * d[1] - w[1] * d[0]) / denom;
                if (0.0..1.0).contains(&u) && t > t0 && t < t1 {
                    ts.push(t);
                }
            }
            j = i;
        }
        ts.sort_by(f64::total_cmp);
        let start = [a[0] + t0 * d[0], a[1] + t0 * d[1]];
        let mut inside = self.contains_xy(start);
        let mut from = t0;
        for &t in ts.iter().chain(std::iter::once(&t1)) {
            if inside && t > from {
                f(from, t)?;
            }
            inside = !inside;
            from = t;
        }
        ControlFlow::Continue(())
    }
}

fn signed_area(ring: &[[f64; 2]]) -> f64 {
    let mut s = 0.0;
    let mut j = ring.len() - 1;
    for i in 0..ring.len() {
        s += ring[j][0] * ring[i][1] - ring[i][0] * ring[j][1];
        j = i;
    }
    s / 2.0
}

/// The first pair of non-adjacent edges of the closed `ring` that cross or touch (edge `i` runs
/// from vertex `i` to `i + 1`), if any: a simple polygon has none.
fn crossing_edges(ring: &[[f64; 2]]) -> Option<(usize, usize)> {
    let n = ring.len();
    let edge = |i: usize| (ring[i], ring[(i + 1) % n]);
    let orient = |a: [f64; 2], b: [f64; 2], c: [f64; 2]| {
        (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    };
    let on_segment = |a: [f64; 2], b: [f64; 2], p: [f64; 2]| {
        p[0] >= a[0].min(b[0])
            && p[0] <= a[0].max(b[0])
            && p[1] >= a[1].min(b[1])
            && p[1] <= a[1].max(b[1])
    };
    for i in 0..n {
        for j in i + 2..n {
            if i == 0 && j == n - 1 {
                continue; // adjacent through the closing vertex
            }
            let ((p1, p2), (q1, q2)) = (edge(i), edge(j));
            let (d1, d2) = (orient(q1, q2, p1), orient(q1, q2, p2));
            let (d3, d4) = (orient(p1, p2, q1), orient(p1, p2, q2));
            let proper = d1 * d2 < 0.0 && d3 * d4 < 0.0;
            let touching = (d1 == 0.0 && on_segment(q1, q2, p1))
                || (d2 == 0.0 && on_segment(q1, q2, p2))
                || (d3 == 0.0 && on_segment(p1, p2, q1))
                || (d4 == 0.0 && on_segment(p1, p2, q2));
            if proper || touching {
                return Some((i, j));
            }
        }
    }
    None
}
