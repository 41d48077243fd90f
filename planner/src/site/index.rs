//! Uniform-grid spatial index over building bounding boxes, walked along a segment with the
//! Amanatides–Woo traversal so a query touches only the cells the segment crosses.
//!
//! Written by hand: the R-tree crates answer box and nearest-neighbour queries, not an ordered
//! walk along a ray with early exit, which is what the LoS test needs.

use std::ops::ControlFlow;

use super::building::{Aabb2, Building};

/// Cells in compressed-row form: the ids of cell `c` are `ids[start[c]..start[c + 1]]`.
#[derive(Debug, Clone)]
pub struct GridIndex {
    origin: [f64; 2],
    cell_m: f64,
    n: [usize; 2],
    start: Vec<u32>,
    ids: Vec<u32>,
    extent: Aabb2,
}

impl GridIndex {
    pub fn build(buildings: &[Building], cell_m: f64) -> Self {
        let cell_m = if cell_m.is_finite() && cell_m > 0.0 {
            cell_m
        } else {
            50.0
        };
        let extent = buildings
            .iter()
            .fold(Aabb2::EMPTY, |e, b| e.union(b.bbox()));
        if buildings.is_empty() {
            return GridIndex {
                origin: [0.0, 0.0],
                cell_m,
                n: [0, 0],
                start: vec![0],
                ids: vec![],
                extent,
            };
        }
        let origin = extent.min;
        let n = [
            (((extent.max[0] - origin[0]) / cell_m).floor() as usize + 1).max(1),
            (((extent.max[1] - origin[1]) / cell_m).floor() as usize + 1).max(1),
        ];
        let mut index = GridIndex {
            origin,
            cell_m,
            n,
            start: vec![],
            ids: vec![],
            extent,
        };
        let mut cells: Vec<Vec<u32>> = vec![Vec::new(); n[0] * n[1]];
        for (id, b) in buildings.iter().enumerate() {
            let bb = b.bbox();
            let (i0, j0) = index.cell_coords(bb.min);
            let (i1, j1) = index.cell_coords(bb.max);
            for j in j0..=j1 {
                for i in i0..=i1 {
                    cells[j * n[0] + i].push(id as u32);
                }
            }
        }
        index.start.reserve(cells.len() + 1);
        index.start.push(0);
        for c in &cells {
            index.ids.extend_from_slice(c);
            index.start.push(index.ids.len() as u32);
        }
        index
    }

    pub fn extent(&self) -> Aabb2 {
        self.extent
    }

    fn cell_coords(&self, p: [f64; 2]) -> (usize, usize) {
        let i = ((p[0] - self.origin[0]) / self.cell_m).floor();
        let j = ((p[1] - self.origin[1]) / self.cell_m).floor();
        (
            (i.max(0.0) as usize).min(self.n[0] - 1),
            (j.max(0.0) as usize).min(self.n[1] - 1),
        )
    }

    /// The cell holding `p`, if `p` is inside the indexed extent.
    pub fn cell_of(&self, p: [f64; 2]) -> Option<usize> {
        if self.n[0] == 0 || !self.extent.contains(p) {
            return None;
        }
        let (i, j) = self.cell_coords(p);
        Some(j * self.n[0] + i)
    }

    /// Building ids registered in `cell`.
    pub fn cell(&self, cell: usize) -> &[u32] {
        &self.ids[self.start[cell] as usize..self.start[cell + 1] as usize]
    }

    /// Calls `f` for each cell crossed by `a + t·d`, `t ∈ [0, t_max]`, in order along the segment.
    pub fn for_each_cell(
        &self,
        a: [f64; 2],
        d: [f64; 2],
        t_max: f64,
        mut f: impl FnMut(usize) -> ControlFlow<()>,
    ) -> ControlFlow<()> {
        if self.n[0] == 0 || t_max < 0.0 {
            return ControlFlow::Continue(());
        }
        let Some((t0, t1)) = self.extent.clip(a, d, 0.0, t_max) else {
            return ControlFlow::Continue(());
        };
        let p0 = [a[0] + t0 * d[0], a[1] + t0 * d[1]];
        let (mut i, mut j) = self.cell_coords(p0);
        let mut step = [0isize; 2];
        let mut t_next = [f64::INFINITY; 2];
        let mut t_delta = [f64::INFINITY; 2];
        let cell_idx = [i, j];
        for k in 0..2 {
            if d[k] > 0.0 {
                step[k] = 1;
                let boundary = self.origin[k] + (cell_idx[k] + 1) as f64 * self.cell_m;
                t_next[k] = (boundary - a[k]) / d[k];
                t_delta[k] = self.cell_m / d[k];
            } else if d[k] < 0.0 {
                step[k] = -1;
                let boundary = self.origin[k] + cell_idx[k] as f64 * self.cell_m;
                t_next[k] = (boundary - a[k]) / d[k];
                t_delta[k] = -self.cell_m / d[k];
            }
        }
        loop {
            f(j * self.n[0] + i)?;
            let k = if t_next[0] < t_next[1] { 0 } else { 1 };
            if t_next[k] > t1 {
                return ControlFlow::Continue(());
            }
            t_next[k] += t_delta[k];
            if k == 0 {
                let ni = i as isize + step[0];
                if ni < 0 || ni >= self.n[0] as isize {
                    return ControlFlow::Continue(());
                }
                i = ni as usize;
            } else {
                let nj = j as isize + step[1];
                if nj < 0 || nj >= self.n[1] as isize {
                    return ControlFlow::Continue(());
                }
                j = nj as usize;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeSet;

    #[test]
    fn walk_visits_exactly_the_crossed_cells() {
        // Four 10 m buildings in the corners of a 110 m square → a 3×3 grid of 50 m cells.
        let b = |x: f64, y: f64| {
            Building::rectangle([x, y], [x + 10.0, y + 10.0], 10.0).expect("valid building")
        };
        let bs = vec![b(0.0, 0.0), b(100.0, 0.0), b(0.0, 100.0), b(100.0, 100.0)];
        let g = GridIndex::build(&bs, 50.0);
        assert_eq!(g.n, [3, 3]);
        let mut cells = vec![];
        let _ = g.for_each_cell([1.0, 1.0], [108.0, 0.0], 1.0, |c| {
            cells.push(c);
            ControlFlow::Continue(())
        });
        assert_eq!(cells, vec![0, 1, 2]);
        // Diagonal from corner to corner: stays in cells on or next to the diagonal.
        let mut diag = BTreeSet::new();
        let _ = g.for_each_cell([1.0, 1.0], [108.0, 108.5], 1.0, |c| {
            diag.insert(c);
            ControlFlow::Continue(())
        });
        assert!(diag.contains(&0) && diag.contains(&4) && diag.contains(&8));
        assert!(!diag.contains(&2) && !diag.contains(&6));
        // Early exit.
        let mut n = 0;
        let r = g.for_each_cell([1.0, 1.0], [98.0, 0.0], 1.0, |_| {
            n += 1;
            ControlFlow::Break(())
        });
        assert!(r.is_break());
        assert_eq!(n, 1);
        // Outside the extent: nothing.
        let r = g.for_each_cell([200.0, 200.0], [10.0, 0.0], 1.0, |_| ControlFlow::Break(()));
        assert!(r.is_continue());
    }
}
