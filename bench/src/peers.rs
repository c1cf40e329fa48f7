//! The other solvers, on the condensed QP of a design: clarabel (two ways) and, with the
//! `osqp` feature, OSQP.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
};
use generator::dense_qp;
use generator::design::Design;
use generator::mpc::NO_BOUND;
use nalgebra::{DMatrix, DVector};

/// Tolerance of the clarabel solves in the benchmark (gap abs/rel, feasibility, kt ratio).
pub const CLARABEL_TOL: f64 = 1e-8;

/// The constraint rows `[G; +e_i; −e_i] z ≤ b(p)` of a design (finite bounds only).
pub struct Rows {
    /// Stacked matrix.
    pub a: DMatrix<f64>,
    /// Constant part of the right-hand side of the bound rows (G rows are filled per p).
    pub b_bounds: Vec<f64>,
}

/// Stack G and the finite simple bounds.
pub fn rows(d: &Design) -> Rows {
    let qp = &d.qp;
    let mut bounds: Vec<(usize, f64, f64)> = Vec::new();
    for i in 0..qp.nz {
        if qp.z_upper[i] < NO_BOUND {
            bounds.push((i, 1.0, qp.z_upper[i]));
        }
        if qp.z_lower[i] > -NO_BOUND {
            bounds.push((i, -1.0, -qp.z_lower[i]));
        }
    }
    let nc = qp.nc();
    let mut a = DMatrix::zeros(nc + bounds.len(), qp.nz);
    a.view_mut((0, 0), (nc, qp.nz)).copy_from(&qp.g);
    let mut b_bounds = Vec::with_capacity(bounds.len());
    for (k, (var, sign, rhs)) in bounds.iter().enumerate() {
        a[(nc + k, *var)] = *sign;
        b_bounds.push(*rhs);
    }
    Rows { a, b_bounds }
}

/// One solve's result.
pub struct Solved {
    /// First NU entries of z (ũ₀).
    pub u0: Vec<f64>,
    /// Solver iterations.
    pub iterations: u32,
    /// Whether the solver reported success.
    pub ok: bool,
}

/// clarabel, set up once per design; each QP is `update_q`/`update_b` then `solve`.
pub struct ClarabelPersistent {
    solver: DefaultSolver<f64>,
    b_bounds: Vec<f64>,
    nu: usize,
}

impl ClarabelPersistent {
    /// Set up (not timed).
    pub fn new(d: &Design) -> Result<Self, String> {
        let qp = &d.qp;
        let r = rows(d);
        let p = dense_qp::to_csc(&qp.h, true);
        let a: CscMatrix<f64> = dense_qp::to_csc(&r.a, false);
        let m = r.a.nrows();
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(CLARABEL_TOL)
            .tol_gap_rel(CLARABEL_TOL)
            .tol_feas(CLARABEL_TOL)
            .tol_ktratio(CLARABEL_TOL)
            .max_iter(200)
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .build()
            .map_err(|e| format!("{e:?}"))?;
        let q = vec![0.0; qp.nz];
        let mut b = vec![0.0; m];
        for (i, v) in qp.w0.iter().enumerate() {
            b[i] = *v;
        }
        b[qp.nc()..].copy_from_slice(&r.b_bounds);
        let cones = vec![NonnegativeConeT(m)];
        let solver =
            DefaultSolver::new(&p, &q, &a, &b, &cones, settings).map_err(|e| format!("{e:?}"))?;
        Ok(ClarabelPersistent {
            solver,
            b_bounds: r.b_bounds,
            nu: qp.nu,
        })
    }

    /// The right-hand side of parameter `w` (G rows) followed by the bounds.
    pub fn b_of(&self, w: &DVector<f64>) -> Vec<f64> {
        let mut b: Vec<f64> = w.iter().copied().collect();
        b.extend_from_slice(&self.b_bounds);
        b
    }

    /// Update and solve (the part that is timed).
    pub fn solve(&mut self, f: &[f64], b: &[f64]) -> Solved {
        let updated =
            self.solver.update_q(&f.to_vec()).is_ok() && self.solver.update_b(&b.to_vec()).is_ok();
        self.solver.solve();
        let sol = &self.solver.solution;
        Solved {
            u0: sol.x.iter().take(self.nu).copied().collect(),
            iterations: sol.iterations,
            ok: updated && sol.status == SolverStatus::Solved,
        }
    }
}

/// clarabel through `generator::dense_qp::solve` (dense → CSC, setup, solve, every call).
pub fn clarabel_dense(d: &Design, f: &DVector<f64>, w: &DVector<f64>) -> Solved {
    let qp = &d.qp;
    match dense_qp::solve(
        &qp.h,
        f,
        &qp.g,
        w,
        qp.n_eq,
        &qp.z_lower,
        &qp.z_upper,
        CLARABEL_TOL,
    ) {
        Ok(s) => Solved {
            u0: s.z.iter().take(qp.nu).copied().collect(),
            iterations: s.iterations,
            ok: s.status == SolverStatus::Solved,
        },
        Err(_) => Solved {
            u0: vec![f64::NAN; qp.nu],
            iterations: 0,
            ok: false,
        },
    }
}

/// OSQP tolerances used in the benchmark (absolute and relative), with polishing.
#[cfg(feature = "osqp")]
pub const OSQP_EPS: f64 = 1e-5;

/// OSQP iteration cap (its default).
#[cfg(feature = "osqp")]
pub const OSQP_MAX_ITER: u32 = 4000;

/// OSQP, set up once per sequence, `update_lin_cost`/`update_bounds` then `solve`.
#[cfg(feature = "osqp")]
pub struct Osqp {
    prob: osqp::Problem,
    lower: Vec<f64>,
    upper_bounds: Vec<f64>,
    nu: usize,
    n: usize,
    m: usize,
}

#[cfg(feature = "osqp")]
impl Osqp {
    /// Set up (not timed): `l ≤ [G; I] z ≤ u`, with ±1e30 (OSQP's infinity) for no bound.
    pub fn new(d: &Design) -> Result<Self, String> {
        let qp = &d.qp;
        let (nz, nc) = (qp.nz, qp.nc());
        let big = |v: f64| {
            if v >= NO_BOUND {
                1e30
            } else if v <= -NO_BOUND {
                -1e30
            } else {
                v
            }
        };
        let mut a = DMatrix::zeros(nc + nz, nz);
        a.view_mut((0, 0), (nc, nz)).copy_from(&qp.g);
        for i in 0..nz {
            a[(nc + i, i)] = 1.0;
        }
        let mut lower = vec![-1e30; nc];
        lower.extend(qp.z_lower.iter().map(|v| big(*v)));
        let upper_bounds: Vec<f64> = qp.z_upper.iter().map(|v| big(*v)).collect();
        let mut upper: Vec<f64> = qp.w0.iter().map(|v| big(*v)).collect();
        upper.extend_from_slice(&upper_bounds);
        let p = osqp::CscMatrix::from_column_iter(nz, nz, qp.h.iter().copied()).into_upper_tri();
        let a_csc = osqp::CscMatrix::from_column_iter(nc + nz, nz, a.iter().copied());
        let settings = osqp::Settings::default()
            .verbose(false)
            .eps_abs(OSQP_EPS)
            .eps_rel(OSQP_EPS)
            .polish(true)
            .warm_start(true)
            .max_iter(OSQP_MAX_ITER);
        let q = vec![0.0; nz];
        let prob = osqp::Problem::new(&p, &q, &a_csc, &lower, &upper, &settings)
            .map_err(|e| format!("{e:?}"))?;
        Ok(Osqp {
            prob,
            lower,
            upper_bounds,
            nu: qp.nu,
            n: nz,
            m: nc + nz,
        })
    }

    /// Cold start for the next solve (not timed).
    pub fn cold(&mut self) {
        self.prob.warm_start(&vec![0.0; self.n], &vec![0.0; self.m]);
    }

    /// The upper bounds of parameter `w` (G rows) then the box.
    pub fn upper_of(&self, w: &DVector<f64>) -> Vec<f64> {
        let mut u: Vec<f64> = w.iter().copied().collect();
        u.extend_from_slice(&self.upper_bounds);
        u
    }

    /// Update and solve (timed).
    pub fn solve(&mut self, f: &[f64], upper: &[f64]) -> Solved {
        self.prob.update_lin_cost(f);
        self.prob.update_bounds(&self.lower, upper);
        let status = self.prob.solve();
        let iterations = status.iter();
        let (sol, ok) = match status {
            osqp::Status::Solved(s) => (Some(s), true),
            osqp::Status::SolvedInaccurate(s) | osqp::Status::MaxIterationsReached(s) => {
                (Some(s), false)
            }
            _ => (None, false),
        };
        Solved {
            u0: match sol {
                Some(s) => s.x().iter().take(self.nu).copied().collect(),
                None => vec![f64::NAN; self.nu],
            },
            iterations,
            ok,
        }
    }
}
