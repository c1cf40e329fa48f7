//! The embedded QP solver (`mpc-core/src/qp.rs`, as copied into `generated/`) on the
//! Maros–Meszaros convex QPs with n ≤ 100 (30 problems, `tests/data/maros_meszaros/`,
//! published optima of Maros & Meszaros 1999; see that folder's README).
//!
//! Conversion to the solver's form: the last n rows of A are the simple bounds (lb, ub);
//! a general row with l = u is a native equality row of the solver (first `n_eq` rows of
//! G), a row with one finite side is one inequality (−a x ≤ −l for a lower side), a row
//! with two different finite sides is two inequalities. The problem is padded to a fixed
//! size class (extra variables with unit Hessian, zero cost and no bounds; extra rows
//! disabled with an infinite right-hand side), as `generator/src/cap.rs` does.
//!
//! * The 15 problems with a positive definite P are solved by [`qp::solve`] on H = P and
//!   must be `Solved` to 1e-6 relative objective error (1e-6 absolute when |f*| < 1).
//! * The 15 with a singular (or numerically singular, cond ≥ 1e16) P are solved by
//!   [`qp::solve_proximal`] on H = P + εI (ε = `EPS_PROX`·max(1, max Pᵢᵢ)): a sequence of
//!   QPs with the proximal term ½ε‖z − zₖ‖², whose limit is a solution of the original
//!   problem. Each has a recorded expected status ([`EXPECTED`]); a `Solved` must meet the
//!   published optimum to the same tolerance.
//! * Whatever the status, `Infeasible` is wrong (all 30 are feasible), and every `Solved`
//!   is checked independently here, on the original data: max violation of l ≤ Ax ≤ u
//!   at most `FEAS_TOL`·(1 + |bound|).

#![cfg(test)]
#![allow(clippy::expect_used, clippy::panic, clippy::needless_range_loop)]

use std::fs;
use std::path::PathBuf;

use generated::qp::{self, QpData, Settings, Status, Workspace};
use nalgebra::DMatrix;
use serde_json::Value;

/// |value| ≥ this is "no bound" in the data files.
const DATA_INF: f64 = 1e20;
/// The solver's "no bound" sentinel.
const SOLVER_INF: f64 = 1e30;
/// Relative (or, for |f*| < 1, absolute) objective tolerance.
const OBJ_TOL: f64 = 1e-6;
/// Independent primal feasibility tolerance on the original rows (see [`Mm::violation`]).
const FEAS_TOL: f64 = 1e-6;
/// Proximal weight relative to max(1, max Pᵢᵢ) for the problems with singular P.
const EPS_PROX: f64 = 1e-6;
/// Cap on working-set changes per inner solve.
const MAX_ITER: u32 = 100_000;
/// Target cond(H) (max Pᵢᵢ / ε) up to which plain `qp::solve` must reach `Solved`.
const RELIABLE_COND: f64 = 1e7;
/// Cap on proximal outer iterations.
const MAX_OUTER: u32 = 1000;

/// One problem in the solver's form (before padding).
struct Mm {
    name: String,
    n: usize,
    /// P, n × n, dense.
    p: DMatrix<f64>,
    q: Vec<f64>,
    r: f64,
    /// The original general rows (for the independent check): A_gen, l_gen, u_gen.
    a_gen: DMatrix<f64>,
    l_gen: Vec<f64>,
    u_gen: Vec<f64>,
    /// Simple bounds (solver sentinels).
    lb: Vec<f64>,
    ub: Vec<f64>,
    /// Solver rows G (equalities first) and right-hand sides w.
    g: Vec<Vec<f64>>,
    w: Vec<f64>,
    n_eq: usize,
    f_opt: f64,
    p_singular: bool,
    cond_report: f64,
    /// clarabel's solution (for the bound on the regularised objective).
    x_ref: Vec<f64>,
    /// max(1, largest finite |bound| or |right-hand side| of the row-scaled problem): the
    /// solver's primal tolerance is `1e-9·scale`, the independent check's `FEAS_TOL·scale`.
    scale: f64,
}

fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/maros_meszaros")
}

fn triplets(v: &Value, rows: usize, cols: usize) -> DMatrix<f64> {
    let get = |k: &str| v[k].as_array().expect("triplet array").clone();
    let (i, j, x) = (get("i"), get("j"), get("v"));
    let mut m = DMatrix::zeros(rows, cols);
    for ((i, j), x) in i.iter().zip(&j).zip(&x) {
        let (i, j) = (
            i.as_u64().expect("i") as usize,
            j.as_u64().expect("j") as usize,
        );
        m[(i, j)] += x.as_f64().expect("v");
    }
    m
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn load(name: &str) -> Mm {
    let path = data_dir().join(format!("{name}.json"));
    let text = fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let d: Value = serde_json::from_str(&text).expect("json");
    let n = d["n"].as_u64().expect("n") as usize;
    let m = d["m"].as_u64().expect("m") as usize;
    assert!(d["bounds_are_last_n_rows_of_A"].as_bool().expect("flag"));
    let p = triplets(&d["P"], n, n);
    let a = triplets(&d["A"], m, n);
    let (l, u) = (floats(&d["l"]), floats(&d["u"]));
    let mg = m - n;
    for i in 0..n {
        for j in 0..n {
            assert_eq!(
                a[(mg + i, j)],
                if i == j { 1.0 } else { 0.0 },
                "{name}: bound rows"
            );
        }
    }
    let side = |x: f64| (x.abs() < DATA_INF).then_some(x);
    let lb: Vec<f64> = (0..n)
        .map(|i| side(l[mg + i]).unwrap_or(-SOLVER_INF))
        .collect();
    let ub: Vec<f64> = (0..n)
        .map(|i| side(u[mg + i]).unwrap_or(SOLVER_INF))
        .collect();
    // Each row is scaled to unit ∞-norm (an equivalent problem), so that the solver's
    // absolute primal tolerance means the same on every row.
    let row_scale = |i: usize| {
        let s = (0..n).fold(0.0f64, |m, j| m.max(a[(i, j)].abs()));
        if s > 0.0 { 1.0 / s } else { 1.0 }
    };
    let row = |i: usize, s: f64| {
        (0..n)
            .map(|j| s * row_scale(i) * a[(i, j)])
            .collect::<Vec<f64>>()
    };
    let (mut g, mut w) = (Vec::new(), Vec::new());
    for i in 0..mg {
        if let (Some(lo), Some(hi)) = (side(l[i]), side(u[i]))
            && lo == hi
        {
            g.push(row(i, 1.0));
            w.push(hi * row_scale(i));
        }
    }
    let n_eq = g.len();
    for i in 0..mg {
        match (side(l[i]), side(u[i])) {
            (Some(lo), Some(hi)) if lo == hi => {}
            (lo, hi) => {
                if let Some(hi) = hi {
                    g.push(row(i, 1.0));
                    w.push(hi * row_scale(i));
                }
                if let Some(lo) = lo {
                    g.push(row(i, -1.0));
                    w.push(-lo * row_scale(i));
                }
            }
        }
    }
    let scale = w
        .iter()
        .chain(&lb)
        .chain(&ub)
        .filter(|x| x.abs() < SOLVER_INF)
        .fold(1.0f64, |a, x| a.max(x.abs()));
    Mm {
        scale,
        name: name.to_string(),
        n,
        p,
        q: floats(&d["q"]),
        r: d["r"].as_f64().expect("r"),
        a_gen: a.rows(0, mg).into_owned(),
        l_gen: l[..mg].to_vec(),
        u_gen: u[..mg].to_vec(),
        lb,
        ub,
        g,
        w,
        n_eq,
        f_opt: d["objective_opt"].as_f64().expect("objective_opt"),
        p_singular: d["P_singular_report"].as_bool().expect("P_singular_report"),
        cond_report: d["cond_P_report"].as_f64().unwrap_or(f64::INFINITY),
        x_ref: floats(&d["x_ref"]),
    }
}

impl Mm {
    /// ½xᵀPx + qᵀx + r on the original data.
    fn objective(&self, x: &[f64]) -> f64 {
        let mut o = self.r;
        for i in 0..self.n {
            o += self.q[i] * x[i];
            for j in 0..self.n {
                o += 0.5 * x[i] * self.p[(i, j)] * x[j];
            }
        }
        o
    }

    /// Largest violation of l ≤ Ax ≤ u on the original data (general rows and bounds),
    /// each row divided by its ∞-norm, relative to [`Mm::scale`].
    fn violation(&self, x: &[f64]) -> f64 {
        let mut worst: f64 = 0.0;
        let scale = self.scale;
        let mut check = |v: f64, lo: f64, hi: f64, norm: f64| {
            if lo.abs() < DATA_INF {
                worst = worst.max((lo - v) / norm / scale);
            }
            if hi.abs() < DATA_INF {
                worst = worst.max((v - hi) / norm / scale);
            }
        };
        for i in 0..self.a_gen.nrows() {
            let v: f64 = (0..self.n).map(|j| self.a_gen[(i, j)] * x[j]).sum();
            let norm = (0..self.n).fold(0.0f64, |m, j| m.max(self.a_gen[(i, j)].abs()));
            check(
                v,
                self.l_gen[i],
                self.u_gen[i],
                if norm > 0.0 { norm } else { 1.0 },
            );
        }
        for i in 0..self.n {
            let lo = if self.lb[i] <= -SOLVER_INF {
                -DATA_INF
            } else {
                self.lb[i]
            };
            let hi = if self.ub[i] >= SOLVER_INF {
                DATA_INF
            } else {
                self.ub[i]
            };
            check(x[i], lo, hi, 1.0);
        }
        worst
    }

    fn objective_error(&self, f: f64) -> f64 {
        if self.f_opt.abs() < 1.0 {
            (f - self.f_opt).abs()
        } else {
            (f - self.f_opt).abs() / self.f_opt.abs()
        }
    }
}

/// What one run gives.
struct Outcome {
    status: Status,
    iterations: u32,
    x: Vec<f64>,
    /// cond(H) of the Hessian given to the solver.
    cond_h: f64,
}

/// Upper-triangular R with H = RᵀR, and R⁻¹; `None` if H is not positive definite.
fn r_inverse(h: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let chol = h.clone().cholesky()?;
    let r = chol.l().transpose();
    let id = DMatrix::identity(h.nrows(), h.ncols());
    r.solve_upper_triangular(&id)
}

fn cond_spd(h: &DMatrix<f64>) -> f64 {
    let ev = h.clone().symmetric_eigenvalues();
    let (lo, hi) = ev.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &e| {
        (lo.min(e), hi.max(e.abs()))
    });
    if lo <= 0.0 { f64::INFINITY } else { hi / lo }
}

/// How the solver is run on one problem.
#[derive(Clone, Copy)]
struct Mode {
    /// H = P + shift·I.
    shift: f64,
    /// Proximal iterations with ε = `shift` ([`qp::solve_proximal`]) instead of one
    /// [`qp::solve`] of the shifted problem.
    proximal: bool,
    max_iter: u32,
}

/// Pad to the size class (N, M) and run the solver.
fn run_padded<const N: usize, const M: usize>(mm: &Mm, mode: Mode) -> Outcome {
    let n = mm.n;
    assert!(
        n <= N && mm.g.len() <= M,
        "{}: size class too small",
        mm.name
    );
    let mut h = DMatrix::<f64>::identity(N, N);
    for i in 0..n {
        for j in 0..n {
            h[(i, j)] = mm.p[(i, j)] + if i == j { mode.shift } else { 0.0 };
        }
    }
    let cond_h = cond_spd(&h.view((0, 0), (n, n)).into_owned());
    let Some(ri) = r_inverse(&h) else {
        return Outcome {
            status: Status::NumericalError,
            iterations: 0,
            x: vec![0.0; n],
            cond_h,
        };
    };
    let mut r_inv: Box<[[f64; N]; N]> = Box::new([[0.0; N]; N]);
    for i in 0..N {
        for j in 0..N {
            r_inv[i][j] = ri[(i, j)];
        }
    }
    let mut m_rows: Vec<[f64; N]> = vec![[0.0; N]; M];
    for (k, gk) in mm.g.iter().enumerate() {
        for j in 0..N {
            m_rows[k][j] = (0..n).map(|i| gk[i] * ri[(i, j)]).sum();
        }
    }
    let m_rows: Box<[[f64; N]; M]> = m_rows.into_boxed_slice().try_into().expect("M rows");
    let mut w: Box<[f64; M]> = Box::new([SOLVER_INF; M]);
    w[..mm.w.len()].copy_from_slice(&mm.w);
    let mut f = [0.0; N];
    f[..n].copy_from_slice(&mm.q);
    let mut lb = [-SOLVER_INF; N];
    let mut ub = [SOLVER_INF; N];
    lb[..n].copy_from_slice(&mm.lb);
    ub[..n].copy_from_slice(&mm.ub);
    let data = QpData {
        r_inv: &r_inv,
        m: &m_rows,
        n_eq: mm.n_eq,
        gram: None,
        mirror: qp::Mirror::NONE,
    };
    // primal_tol is absolute in the units of the constraints: scale the default 1e-9 by
    // the magnitude of the problem's finite bounds and right-hand sides.
    let scale = mm.scale;
    let settings = Settings {
        max_iter: mode.max_iter,
        primal_tol: Settings::<f64>::default().primal_tol * scale,
        ..Settings::<f64>::default()
    };
    let mut ws: Box<Workspace<f64, N, M>> = Box::default();
    let info = if mode.proximal {
        qp::solve_proximal(
            &data, &f, &w, &lb, &ub, &settings, mode.shift, MAX_OUTER, &mut ws,
        )
    } else {
        qp::solve(&data, &f, &w, &lb, &ub, &settings, &mut ws)
    };
    Outcome {
        status: info.status,
        iterations: info.iterations,
        x: ws.z()[..n].to_vec(),
        cond_h,
    }
}

fn run(mm: &Mm, mode: Mode) -> Outcome {
    let (n, m) = (mm.n, mm.g.len());
    if n <= 16 && m <= 32 {
        run_padded::<16, 32>(mm, mode)
    } else if n <= 32 && m <= 1024 {
        run_padded::<32, 1024>(mm, mode)
    } else {
        run_padded::<100, 128>(mm, mode)
    }
}

/// Every problem and the status it must end with. The 15 strictly convex ones must be
/// `Solved`; for the others this records what the solver achieves (a `Solved` is still
/// checked against the published optimum and on the original constraints).
const EXPECTED: [(&str, Status); 30] = [
    ("CVXQP1_S", Status::Solved),
    ("CVXQP2_S", Status::Solved),
    ("CVXQP3_S", Status::Solved),
    ("DUAL1", Status::Solved),
    ("DUAL2", Status::Solved),
    ("DUAL4", Status::Solved),
    ("DUALC1", Status::Solved),
    ("DUALC2", Status::Solved),
    ("DUALC5", Status::Solved),
    ("DUALC8", Status::Solved),
    ("GENHS28", Status::Solved),
    ("HS118", Status::Solved),
    ("HS21", Status::Solved),
    ("HS268", Status::Solved),
    ("HS35", Status::Solved),
    ("HS35MOD", Status::Solved),
    ("HS51", Status::Solved),
    ("HS52", Status::Solved),
    ("HS53", Status::Solved),
    ("HS76", Status::Solved),
    ("KSIP", Status::Solved),
    ("LOTSCHD", Status::Solved),
    ("QADLITTL", Status::Solved),
    ("QAFIRO", Status::Solved),
    ("QPCBLEND", Status::Solved),
    ("QPTEST", Status::Solved),
    // The first proximal step's final point fails the solver's own check (primal_tol =
    // 1e-9 × scale) even after the refactorisation, so it is not called Solved (the
    // solver before issue 14 did; that point passes this file's looser 1e-6 check).
    ("QSHARE2B", Status::NumericalError),
    ("S268", Status::Solved),
    ("TAME", Status::Solved),
    ("ZECEVIC2", Status::Solved),
];

/// The checks every status must pass: never `Infeasible` (all 30 are feasible); a
/// `Solved` feasible on the original data and with f(x) within `[lo, hi]`.
fn wrong_status(mm: &Mm, out: &Outcome, lo: f64, hi: f64) -> Option<String> {
    let f = mm.objective(&out.x);
    let viol = mm.violation(&out.x);
    match out.status {
        Status::Infeasible => Some(format!("{}: Infeasible on a feasible problem", mm.name)),
        Status::Solved if viol > FEAS_TOL => {
            Some(format!("{}: Solved with violation {viol:e}", mm.name))
        }
        Status::Solved if !(lo..=hi).contains(&f) => Some(format!(
            "{}: Solved with objective {f} outside [{lo}, {hi}] (f* = {})",
            mm.name, mm.f_opt
        )),
        _ => None,
    }
}

fn line(mm: &Mm, label: &str, out: &Outcome) {
    println!(
        "{:<9} n={:>3} rows={:>4} cond(P)={:>8.1e} {label:<14} cond(H)={:>8.1e} {:<15} iters={:>6} obj_err={:>8.1e} viol={:>8.1e}",
        mm.name,
        mm.n,
        mm.g.len(),
        mm.cond_report,
        out.cond_h,
        format!("{:?}", out.status),
        out.iterations,
        mm.objective_error(mm.objective(&out.x)),
        mm.violation(&out.x)
    );
}

fn p_max_diag(mm: &Mm) -> f64 {
    (0..mm.n).fold(1.0f64, |a, i| a.max(mm.p[(i, i)]))
}

/// The suite: all 30 problems to the published optimum (see the module docs).
#[test]
fn maros_meszaros_small() {
    let mut failures = Vec::new();
    for &(name, expected) in &EXPECTED {
        let mm = load(name);
        let mode = if mm.p_singular {
            Mode {
                shift: EPS_PROX * p_max_diag(&mm),
                proximal: true,
                max_iter: MAX_ITER,
            }
        } else {
            Mode {
                shift: 0.0,
                proximal: false,
                max_iter: MAX_ITER,
            }
        };
        let out = run(&mm, mode);
        line(&mm, if mode.proximal { "proximal" } else { "plain" }, &out);
        let tol = OBJ_TOL * mm.f_opt.abs().max(1.0);
        failures.extend(wrong_status(&mm, &out, mm.f_opt - tol, mm.f_opt + tol));
        if !mm.p_singular && out.status != Status::Solved {
            failures.push(format!("{name}: strictly convex but {:?}", out.status));
        }
        if out.status != expected {
            failures.push(format!("{name}: {:?}, expected {expected:?}", out.status));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Plain [`qp::solve`] (no proximal iterations) on the 15 problems with singular P,
/// regularised to H = P + εI with ε = max Pᵢᵢ / c for c = 1e6 … 1e12, and with the
/// issue's ε = 1e-8: the ill-conditioned cases of issue 14. Whatever cond(H), no status may be wrong: no `Infeasible`,
/// and a `Solved` must be feasible on the original data with
/// f* − tol ≤ f(x) ≤ f* + ½ε‖x_ref‖² + tol (x_ε minimises f + ½ε‖x‖², so
/// f(x_ε) ≤ f(x*) + ½ε‖x*‖²). Up to `RELIABLE_COND`, every problem that the suite
/// solves must be `Solved` here too.
#[test]
fn ill_conditioned_statuses_are_never_wrong() {
    let mut failures = Vec::new();
    let mut at_cap = Vec::new();
    for &(name, expected) in &EXPECTED {
        let mm = load(name);
        if !mm.p_singular {
            continue;
        }
        // The targets, then the issue's own regularisation P + 1e-8·I (c = ∞: no demand).
        let shifts = [1e6, 1e7, 1e8, 1e10, 1e12]
            .map(|c| (p_max_diag(&mm) / c, c))
            .into_iter()
            .chain([(1e-8, f64::INFINITY)]);
        for (eps, c) in shifts {
            let mode = Mode {
                shift: eps,
                proximal: false,
                max_iter: 10_000,
            };
            let out = run(&mm, mode);
            line(&mm, &format!("P+{eps:.0e}I"), &out);
            if out.status == Status::MaxIterations {
                at_cap.push(format!("{name} P+{eps:.0e}I"));
            }
            let tol = OBJ_TOL * mm.f_opt.abs().max(1.0);
            let x_sq: f64 = mm.x_ref.iter().map(|x| x * x).sum();
            failures.extend(wrong_status(
                &mm,
                &out,
                mm.f_opt - tol,
                mm.f_opt + 0.5 * eps * x_sq + tol,
            ));
            if c <= RELIABLE_COND && expected == Status::Solved && out.status != Status::Solved {
                failures.push(format!("{name} at cond target {c:e}: {:?}", out.status));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    // The anti-cycling guard (`RecentAdds` in qp.rs) ends the cycles of rows swapping
    // through rounding early with `NumericalError`: only these two runs reach the cap
    // (without the guard eight more do: CVXQP3_S at 1e8, 1e10 and 1e12, QADLITTL at 1e12
    // and with 1e-8·I, QAFIRO at 1e12, QSHARE2B at 1e10 and with 1e-8·I).
    assert_eq!(
        at_cap,
        ["QADLITTL P+2e-9I", "QSHARE2B P+5e-11I"],
        "runs reaching the cap of 10,000"
    );
}
