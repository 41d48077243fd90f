//! A small builder for conic programs solved by `clarabel` (LP, QP, SOCP): constraints are
//! written as affine expressions `e(x) = c + Σ g_j·x_j` constrained to a cone, which is exactly
//! clarabel's slack `s = b − A·x` with `b = c`, `A = −g`. Clarabel's own interface is sparse
//! triplets plus a list of cone sizes; this keeps the bookkeeping of row counts and cone order in
//! one place, so the scheduling LP and the trajectory SOCP read like their formulas.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

/// An affine expression `constant + Σ coef·x[col]` (repeated columns add up).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Affine {
    pub constant: f64,
    pub terms: Vec<(usize, f64)>,
}

impl Affine {
    pub fn constant(c: f64) -> Self {
        Affine {
            constant: c,
            terms: vec![],
        }
    }

    /// `coef·x[col]`.
    pub fn var(col: usize, coef: f64) -> Self {
        Affine {
            constant: 0.0,
            terms: vec![(col, coef)],
        }
    }

    /// Adds `coef·x[col]`.
    pub fn plus(mut self, col: usize, coef: f64) -> Self {
        self.terms.push((col, coef));
        self
    }

    /// Adds a constant.
    pub fn plus_constant(mut self, c: f64) -> Self {
        self.constant += c;
        self
    }

    /// `e(x) + other(x)`.
    pub fn plus_affine(mut self, other: Affine) -> Self {
        self.constant += other.constant;
        self.terms.extend(other.terms);
        self
    }

    /// `f·e(x)`.
    pub fn scaled(mut self, f: f64) -> Self {
        self.constant *= f;
        for t in &mut self.terms {
            t.1 *= f;
        }
        self
    }

    /// Value at `x`.
    pub fn eval(&self, x: &[f64]) -> f64 {
        self.constant + self.terms.iter().map(|(j, g)| g * x[*j]).sum::<f64>()
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Cone {
    Zero,
    Nonnegative,
    Soc(usize),
}

/// Why a conic solve gave no usable point.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConicError {
    #[error("the conic solver rejected the problem: {0}")]
    Setup(String),
    #[error("the convex step is infeasible (solver status {0:?})")]
    Infeasible(SolverStatus),
    #[error("the conic solver stopped without a solution (status {0:?})")]
    Failed(SolverStatus),
}

/// A solved program.
#[derive(Debug, Clone, PartialEq)]
pub struct ConicSolution {
    pub x: Vec<f64>,
    /// The objective `½xᵀPx + qᵀx` at `x`.
    pub objective: f64,
    /// `Solved` or `AlmostSolved` (reduced accuracy, still usable).
    pub status: SolverStatus,
    pub iterations: u32,
    pub solve_time_s: f64,
}

/// minimise `½xᵀPx + qᵀx` subject to the added cone constraints.
#[derive(Debug, Clone)]
pub struct ConicProgram {
    n: usize,
    q: Vec<f64>,
    p: Vec<(usize, usize, f64)>,
    rows: Vec<Affine>,
    cones: Vec<Cone>,
}

impl ConicProgram {
    /// A program over `n` variables with objective 0.
    pub fn new(n: usize) -> Self {
        ConicProgram {
            n,
            q: vec![0.0; n],
            p: vec![],
            rows: vec![],
            cones: vec![],
        }
    }

    pub fn num_vars(&self) -> usize {
        self.n
    }

    /// Adds `coef·x[col]` to the objective.
    pub fn linear_cost(&mut self, col: usize, coef: f64) {
        self.q[col] += coef;
    }

    /// Adds `½·w·x[col]²` to the objective (`w ≥ 0` keeps it convex).
    pub fn quadratic_cost(&mut self, col: usize, w: f64) {
        self.p.push((col, col, w));
    }

    /// `e(x) = 0`.
    pub fn eq(&mut self, e: Affine) {
        self.rows.push(e);
        self.cones.push(Cone::Zero);
    }

    /// `e(x) ≥ 0`.
    pub fn nonneg(&mut self, e: Affine) {
        self.rows.push(e);
        self.cones.push(Cone::Nonnegative);
    }

    /// `‖(e_1(x), …, e_m(x))‖₂ ≤ e_0(x)`: `head` is `e_0`, `tail` the rest.
    pub fn soc(&mut self, head: Affine, tail: Vec<Affine>) {
        let dim = 1 + tail.len();
        self.rows.push(head);
        self.rows.extend(tail);
        self.cones.push(Cone::Soc(dim));
    }

    /// `‖y‖² ≤ u` with `y` and `u` affine, as the SOC `‖(2y, u − 1)‖ ≤ u + 1`.
    pub fn squared_norm_le(&mut self, y: Vec<Affine>, u: Affine) {
        let mut tail: Vec<Affine> = y.into_iter().map(|e| e.scaled(2.0)).collect();
        tail.push(u.clone().plus_constant(-1.0));
        self.soc(u.plus_constant(1.0), tail);
    }

    /// Number of constraint rows.
    pub fn num_rows(&self) -> usize {
        self.rows.len()
    }

    /// Solves with clarabel (quiet), returning the point when the solver reports a solution.
    pub fn solve(&self, max_iter: u32) -> Result<ConicSolution, ConicError> {
        let m = self.rows.len();
        let (mut ai, mut aj, mut av) = (vec![], vec![], vec![]);
        let mut b = Vec::with_capacity(m);
        for (r, e) in self.rows.iter().enumerate() {
            for &(j, g) in &e.terms {
                ai.push(r);
                aj.push(j);
                av.push(-g);
            }
            b.push(e.constant);
        }
        let a = CscMatrix::new_from_triplets(m, self.n, ai, aj, av);
        let (pi, pj, pv): (Vec<usize>, Vec<usize>, Vec<f64>) = {
            let mut t = (vec![], vec![], vec![]);
            for &(i, j, w) in &self.p {
                let (i, j) = (i.min(j), i.max(j));
                t.0.push(i);
                t.1.push(j);
                t.2.push(w);
            }
            t
        };
        let p = CscMatrix::new_from_triplets(self.n, self.n, pi, pj, pv);
        // Merge runs of zero and nonnegative rows into one cone each (same rows, fewer cones).
        let mut cones: Vec<SupportedConeT<f64>> = vec![];
        for c in &self.cones {
            match (c, cones.last_mut()) {
                (Cone::Zero, Some(SupportedConeT::ZeroConeT(k))) => *k += 1,
                (Cone::Nonnegative, Some(SupportedConeT::NonnegativeConeT(k))) => *k += 1,
                (Cone::Zero, _) => cones.push(SupportedConeT::ZeroConeT(1)),
                (Cone::Nonnegative, _) => cones.push(SupportedConeT::NonnegativeConeT(1)),
                (Cone::Soc(d), _) => cones.push(SupportedConeT::SecondOrderConeT(*d)),
            }
        }
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(max_iter)
            .tol_gap_abs(1e-10)
            .tol_gap_rel(1e-10)
            .tol_feas(1e-10)
            .build()
            .map_err(|e| ConicError::Setup(e.to_string()))?;
        let mut solver = DefaultSolver::new(&p, &self.q, &a, &b, &cones, settings)
            .map_err(|e| ConicError::Setup(e.to_string()))?;
        solver.solve();
        let s = &solver.solution;
        match s.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(ConicSolution {
                x: s.x.clone(),
                objective: s.obj_val,
                status: s.status,
                iterations: s.iterations,
                solve_time_s: s.solve_time,
            }),
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                Err(ConicError::Infeasible(s.status))
            }
            other => Err(ConicError::Failed(other)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_speed_cone_example_of_the_reference_notes() {
        // x = q1 ∈ R³: minimise ‖q1 − (100, 0, 250)‖² with ‖q1 − (0, 0, 250)‖ ≤ 25 → (25, 0, 250).
        let target = [100.0, 0.0, 250.0];
        let mut p = ConicProgram::new(3);
        for (k, t) in target.iter().enumerate() {
            p.quadratic_cost(k, 2.0);
            p.linear_cost(k, -2.0 * t);
        }
        let start = [0.0, 0.0, 250.0];
        p.soc(
            Affine::constant(25.0),
            (0..3)
                .map(|k| Affine::var(k, 1.0).plus_constant(-start[k]))
                .collect(),
        );
        let s = p.solve(200).expect("solved");
        assert!(
            (s.x[0] - 25.0).abs() < 1e-6 && s.x[1].abs() < 1e-6,
            "{:?}",
            s.x
        );
        assert!((s.x[2] - 250.0).abs() < 1e-6);
    }

    #[test]
    fn a_small_lp_matches_its_vertex_and_an_empty_one_is_infeasible() {
        // max x + y s.t. x + 2y ≤ 4, 3x + y ≤ 6, x, y ≥ 0 → (1.6, 1.2), value 2.8.
        let mut p = ConicProgram::new(2);
        p.linear_cost(0, -1.0);
        p.linear_cost(1, -1.0);
        p.nonneg(Affine::constant(4.0).plus(0, -1.0).plus(1, -2.0));
        p.nonneg(Affine::constant(6.0).plus(0, -3.0).plus(1, -1.0));
        p.nonneg(Affine::var(0, 1.0));
        p.nonneg(Affine::var(1, 1.0));
        let s = p.solve(200).expect("solved");
        assert!((s.x[0] - 1.6).abs() < 1e-6 && (s.x[1] - 1.2).abs() < 1e-6);
        assert!((s.objective + 2.8).abs() < 1e-6);
        p.nonneg(Affine::constant(-10.0).plus(0, 1.0).plus(1, 1.0)); // x + y ≥ 10
        assert!(matches!(p.solve(200), Err(ConicError::Infeasible(_))));
    }

    #[test]
    fn the_rotated_cone_bounds_a_square() {
        // max t s.t. t² ≤ 9 − x, x ≥ 0: t = 3 at x = 0.
        let mut p = ConicProgram::new(2);
        p.linear_cost(1, -1.0);
        p.squared_norm_le(
            vec![Affine::var(1, 1.0)],
            Affine::constant(9.0).plus(0, -1.0),
        );
        p.nonneg(Affine::var(0, 1.0));
        let s = p.solve(200).expect("solved");
        assert!(
            (s.x[1] - 3.0).abs() < 1e-6 && s.x[0].abs() < 1e-6,
            "{:?}",
            s.x
        );
    }
}
