//! Shared helpers of the design-stage e2e tests: the shipped grid with edited `controller`
//! keys, the full design, a deterministic random source, and small numeric utilities
//! written in the tests' own terms (nothing here calls the code under test to produce an
//! expected value).

#![allow(dead_code)]

use generator::design::{self, Design};
use generator::grid::Grid;
use generator::mpc::NO_BOUND;
use generator::{GenError, condense::CondensedQp, dense_qp};
use nalgebra::{DMatrix, DVector};
use serde_json::Value;

/// The shipped `grid.json` text.
pub const SHIPPED: &str = include_str!("../../../grid.json");

/// The shipped grid as a JSON value.
pub fn shipped() -> Value {
    serde_json::from_str(SHIPPED).expect("shipped grid.json is JSON")
}

/// The shipped grid with `edit` applied to its `controller` object.
pub fn with_controller(edit: impl FnOnce(&mut Value)) -> Value {
    let mut v = shipped();
    edit(&mut v["controller"]);
    v
}

/// Parse and validate a grid (the grid stage itself must accept it).
pub fn grid_of(v: &Value) -> Grid {
    Grid::from_json(&v.to_string()).expect("grid parses and validates")
}

/// Run the whole design on a grid value: the grid stage (which checks every range of the
/// controller section too), then the design.
pub fn try_design(v: &Value) -> Result<Design, GenError> {
    design::design(Grid::from_json(&v.to_string())?)
}

/// Run the whole design, expecting success.
pub fn design_of(v: &Value) -> Design {
    try_design(v).expect("design succeeds")
}

/// The shipped design with horizon `n` and measurement delay `d_max`.
pub fn design_n_d(n: usize, d_max: usize) -> Design {
    design_of(&with_controller(|c| {
        c["horizon"] = n.into();
        c["delay"]["max_measurement_delay_samples"] = d_max.into();
    }))
}

/// A small deterministic xorshift generator (independent of the generator's SplitMix).
pub struct Rng(pub u64);

impl Rng {
    /// Uniform in [-1, 1).
    pub fn sym(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * 0.5 * (self.sym() + 1.0)
    }
    /// A state deviation: angles uniform in ±`angle`, speeds uniform in ±`speed`.
    pub fn state(&mut self, nx: usize, angle: f64, speed: f64) -> DVector<f64> {
        DVector::from_fn(nx, |i, _| {
            self.sym() * if i < nx / 2 { angle } else { speed }
        })
    }
}

/// Solve the condensed QP of parameter `p` with clarabel at tolerance `tol`.
pub fn solve_condensed(qp: &CondensedQp, p: &DVector<f64>, tol: f64) -> dense_qp::DenseSolution {
    let sol = dense_qp::solve(
        &qp.h,
        &qp.linear_term(p),
        &qp.g,
        &qp.rhs(p),
        qp.n_eq,
        &qp.z_lower,
        &qp.z_upper,
        tol,
    )
    .expect("dense QP set up");
    assert_eq!(
        sol.status,
        clarabel::solver::SolverStatus::Solved,
        "condensed QP not solved for p = {p}"
    );
    sol
}

/// Active constraints of a condensed solution: (simple bounds at a finite limit within
/// `tol`, rows of G within `tol` of their right-hand side).
pub fn active_counts(
    qp: &CondensedQp,
    z: &DVector<f64>,
    p: &DVector<f64>,
    tol: f64,
) -> (usize, usize) {
    let mut bounds = 0;
    for i in 0..qp.nz {
        let hi = qp.z_upper[i];
        let lo = qp.z_lower[i];
        if (hi < NO_BOUND && (z[i] - hi).abs() <= tol)
            || (lo > -NO_BOUND && (z[i] - lo).abs() <= tol)
        {
            bounds += 1;
        }
    }
    let w = qp.rhs(p);
    let gz = &qp.g * z;
    let rows = (0..qp.nc())
        .filter(|&i| (gz[i] - w[i]).abs() <= tol)
        .count();
    (bounds, rows)
}

/// ‖v‖∞.
pub fn inf_norm(v: &DVector<f64>) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

/// max |M_ij|.
pub fn max_abs(m: &DMatrix<f64>) -> f64 {
    m.iter().fold(0.0, |acc, x| acc.max(x.abs()))
}

/// The diagonal state weight Q̄ and input weight R̄ as documented in grid.json, built from
/// the grid's controller keys (not from the generator's matrices).
pub fn weights(grid: &Grid, nx: usize, nu: usize) -> (DMatrix<f64>, DMatrix<f64>) {
    let c = &grid.controller;
    let q = DMatrix::from_diagonal(&DVector::from_fn(nx, |i, _| {
        if i < nx / 2 { c.q_angle } else { c.q_speed }
    }));
    (q, DMatrix::identity(nu, nu) * c.r_input)
}

/// x(T) of ẋ = A_c x + B_c u (u held constant) by classical RK4 with `steps` steps.
pub fn rk4(
    a_c: &DMatrix<f64>,
    b_c: &DMatrix<f64>,
    x0: &DVector<f64>,
    u: &DVector<f64>,
    t: f64,
    steps: usize,
) -> DVector<f64> {
    let h = t / steps as f64;
    let bu = b_c * u;
    let f = |x: &DVector<f64>| a_c * x + &bu;
    let mut x = x0.clone();
    for _ in 0..steps {
        let k1 = f(&x);
        let k2 = f(&(&x + &k1 * (0.5 * h)));
        let k3 = f(&(&x + &k2 * (0.5 * h)));
        let k4 = f(&(&x + &k3 * h));
        x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    }
    x
}

/// The shipped design, computed once per test binary.
pub fn shipped_design() -> &'static Design {
    static CACHE: std::sync::OnceLock<Design> = std::sync::OnceLock::new();
    CACHE.get_or_init(|| design_of(&shipped()))
}

/// Solve the condensed QP of parameter `p` with the embedded dual active-set solver
/// (`generator::qp`, the controller's own solver): an exact minimiser on its final working
/// set, used where an interior-point solution is not accurate enough. `N` = NZ and
/// `M` = NC must match the QP. Returns `None` if the solver reports anything but solved.
pub fn daqp<const N: usize, const M: usize>(
    qp: &CondensedQp,
    p: &DVector<f64>,
) -> Option<DVector<f64>> {
    use generator::qp::{self as eqp, QpData, Settings, Workspace};
    assert_eq!((qp.nz, qp.nc()), (N, M), "const sizes do not match the QP");
    let mut r_inv = Box::new([[0.0; N]; N]);
    for (i, row) in r_inv.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = qp.r_inv[(i, j)];
        }
    }
    let mut m = Box::new([[0.0; N]; M]);
    for (i, row) in m.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = qp.m[(i, j)];
        }
    }
    let data = QpData {
        r_inv: &r_inv,
        m: &m,
        n_eq: qp.n_eq,
        gram: None,
        mirror: generator::qp::Mirror::NONE,
    };
    let settings = Settings {
        inf_bound: NO_BOUND,
        max_iter: 100_000,
        ..Settings::<f64>::new()
    };
    let (fv, wv) = (qp.linear_term(p), qp.rhs(p));
    let (mut f, mut lb, mut ub, mut w) = ([0.0; N], [0.0; N], [0.0; N], [0.0; M]);
    for i in 0..N {
        f[i] = fv[i];
        lb[i] = qp.z_lower[i];
        ub[i] = qp.z_upper[i];
    }
    for i in 0..M {
        w[i] = wv[i];
    }
    let mut ws: Box<Workspace<f64, N, M>> = Box::new(Workspace::new());
    let info = eqp::solve(&data, &f, &w, &lb, &ub, &settings, &mut ws);
    if info.status != eqp::Status::Solved {
        return None;
    }
    Some(DVector::from_iterator(N, ws.z().iter().copied()))
}
