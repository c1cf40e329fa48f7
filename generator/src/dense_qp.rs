//! A dense QP solved by clarabel, for the generator's offline sampling (exact-penalty
//! weights) and for tests. Not the embedded solver.
//!
//! Solves `min ½zᵀHz + fᵀz  s.t. G_eq z = w_eq (first n_eq rows), G z ≤ w, lb ≤ z ≤ ub`
//! (bounds at or beyond ±NO_BOUND are dropped) and returns z and the multipliers of the
//! rows of G.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, ZeroConeT,
};
use nalgebra::{DMatrix, DVector};

use crate::condense::CondensedQp;
use crate::error::GenError;
use crate::mpc::NO_BOUND;

/// The result of a dense solve.
#[derive(Clone, Debug, PartialEq)]
pub struct DenseSolution {
    /// The primal solution z.
    pub z: DVector<f64>,
    /// Multipliers of the rows of G (≥ 0 for inequalities), in row order.
    pub row_multipliers: DVector<f64>,
    /// Objective ½zᵀHz + fᵀz.
    pub objective: f64,
    /// Clarabel's status.
    pub status: SolverStatus,
    /// Interior-point iterations.
    pub iterations: u32,
}

/// Dense column-major matrix to clarabel CSC (dropping exact zeros); `upper` keeps the upper triangle only.
pub fn to_csc(m: &DMatrix<f64>, upper: bool) -> CscMatrix<f64> {
    let (rows, cols) = m.shape();
    let mut colptr = Vec::with_capacity(cols + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for c in 0..cols {
        for r in 0..rows {
            if upper && r > c {
                break;
            }
            let v = m[(r, c)];
            if v != 0.0 {
                rowval.push(r);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows, cols, colptr, rowval, nzval)
}

/// Solve the dense QP with clarabel at tolerance `tol`.
#[allow(clippy::too_many_arguments)]
pub fn solve(
    h: &DMatrix<f64>,
    f: &DVector<f64>,
    g: &DMatrix<f64>,
    w: &DVector<f64>,
    n_eq: usize,
    lb: &DVector<f64>,
    ub: &DVector<f64>,
    tol: f64,
) -> Result<DenseSolution, GenError> {
    let n = h.nrows();
    let nc = g.nrows();
    // Rows: equalities, then inequalities G z ≤ w, then the finite bounds.
    let mut bound_rows: Vec<(usize, f64, f64)> = Vec::new(); // (var, sign, rhs)
    for i in 0..n {
        if ub[i] < NO_BOUND {
            bound_rows.push((i, 1.0, ub[i]));
        }
        if lb[i] > -NO_BOUND {
            bound_rows.push((i, -1.0, -lb[i]));
        }
    }
    let m = nc + bound_rows.len();
    let mut a = DMatrix::<f64>::zeros(m, n);
    let mut b = vec![0.0; m];
    a.view_mut((0, 0), (nc, n)).copy_from(g);
    for (i, v) in w.iter().enumerate() {
        b[i] = *v;
    }
    for (k, (var, sign, rhs)) in bound_rows.iter().enumerate() {
        a[(nc + k, *var)] = *sign;
        b[nc + k] = *rhs;
    }
    let p = to_csc(h, true);
    let a = to_csc(&a, false);
    let cones = if n_eq > 0 {
        vec![ZeroConeT(n_eq), NonnegativeConeT(m - n_eq)]
    } else {
        vec![NonnegativeConeT(m)]
    };
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(tol)
        .tol_gap_rel(tol)
        .tol_feas(tol)
        .tol_ktratio(tol)
        .max_iter(200)
        .build()
        .map_err(|e| GenError::Numerical {
            stage: "clarabel settings",
            message: format!("{e:?}"),
        })?;
    let q: Vec<f64> = f.iter().copied().collect();
    let mut solver =
        DefaultSolver::new(&p, &q, &a, &b, &cones, settings).map_err(|e| GenError::Numerical {
            stage: "clarabel setup",
            message: format!("{e:?}"),
        })?;
    solver.solve();
    let sol = &solver.solution;
    let z = DVector::from_column_slice(&sol.x);
    let row_multipliers = DVector::from_iterator(nc, sol.z.iter().take(nc).copied());
    let objective = 0.5 * z.dot(&(h * &z)) + f.dot(&z);
    Ok(DenseSolution {
        z,
        row_multipliers,
        objective,
        status: sol.status,
        iterations: sol.iterations,
    })
}

/// Solve the condensed QP of parameter `p` (state x₀) with clarabel at tolerance `tol`:
/// [`solve`] on (H, F p + f₀, G, w₀ + S p, n_eq, z bounds).
pub fn solve_condensed(
    qp: &CondensedQp,
    p: &DVector<f64>,
    tol: f64,
) -> Result<DenseSolution, GenError> {
    solve(
        &qp.h,
        &qp.linear_term(p),
        &qp.g,
        &qp.rhs(p),
        qp.n_eq,
        &qp.z_lower,
        &qp.z_upper,
        tol,
    )
}
