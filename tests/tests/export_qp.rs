//! `--export-qp` output against `shared/qp-batch-format.md` (`peers-qp-batch/1`): the keys
//! and shapes, every instance rebuilt from `meta` (f = F x0 + f0, w = w0 + S x0), the
//! reference solutions feasible and optimal (re-solved here with clarabel directly from the
//! JSON's H, G, f, w), and the closed-loop instances in time order.

#![cfg(test)]

mod common_design;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
    SupportedConeT, ZeroConeT,
};
use common_design::{design_of, shipped, with_controller};
use generator::design::Design;
use generator::export;
use nalgebra::{DMatrix, DVector};
use serde_json::Value;

const SAMPLES: usize = 50;
const STEPS: usize = 30;

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn vector(v: &Value, len: usize, what: &str) -> DVector<f64> {
    let a = v
        .as_array()
        .unwrap_or_else(|| panic!("{what} is not an array"));
    assert_eq!(a.len(), len, "{what} has length {}", a.len());
    DVector::from_iterator(len, a.iter().map(num))
}

fn matrix(v: &Value, rows: usize, cols: usize, what: &str) -> DMatrix<f64> {
    let a = v
        .as_array()
        .unwrap_or_else(|| panic!("{what} is not an array of rows"));
    assert_eq!(a.len(), rows, "{what} has {} rows", a.len());
    let mut m = DMatrix::zeros(rows, cols);
    for (i, r) in a.iter().enumerate() {
        let r = vector(r, cols, &format!("{what}[{i}]"));
        m.row_mut(i).copy_from(&r.transpose());
    }
    m
}

/// Dense to CSC, written here (upper triangle only if `upper`).
fn csc(m: &DMatrix<f64>, upper: bool) -> CscMatrix<f64> {
    let (rows, cols) = m.shape();
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for c in 0..cols {
        for r in 0..rows {
            if (!upper || r <= c) && m[(r, c)] != 0.0 {
                rowval.push(r);
                nzval.push(m[(r, c)]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows, cols, colptr, rowval, nzval)
}

/// Solve min ½zᵀHz + fᵀz s.t. wl ≤ Gz ≤ w (rows with wl = w are equalities, wl ≤ −1e20 is
/// −∞) with clarabel, straight from the batch data. Returns (z, objective).
fn resolve(
    h: &DMatrix<f64>,
    g: &DMatrix<f64>,
    f: &DVector<f64>,
    w: &DVector<f64>,
    wl: Option<&DVector<f64>>,
) -> (DVector<f64>, f64) {
    let (m, n) = g.shape();
    let mut eq = Vec::new();
    let mut ineq: Vec<(DVector<f64>, f64)> = Vec::new();
    for i in 0..m {
        let row = g.row(i).transpose();
        match wl.map(|l| l[i]) {
            Some(lo) if lo == w[i] => eq.push((row, w[i])),
            Some(lo) if lo > -1e20 => {
                ineq.push((row.clone(), w[i]));
                ineq.push((-row, -lo));
            }
            _ => ineq.push((row, w[i])),
        }
    }
    let all: Vec<_> = eq.iter().chain(ineq.iter()).collect();
    let a = DMatrix::from_fn(all.len(), n, |i, j| all[i].0[j]);
    let b: Vec<f64> = all.iter().map(|r| r.1).collect();
    let mut cones: Vec<SupportedConeT<f64>> = Vec::new();
    if !eq.is_empty() {
        cones.push(ZeroConeT(eq.len()));
    }
    cones.push(NonnegativeConeT(ineq.len()));
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-12)
        .tol_gap_rel(1e-12)
        .tol_feas(1e-12)
        .tol_ktratio(1e-12)
        .build()
        .expect("settings");
    let q: Vec<f64> = f.iter().copied().collect();
    let mut s = DefaultSolver::new(&csc(h, true), &q, &csc(&a, false), &b, &cones, settings)
        .expect("clarabel setup");
    s.solve();
    assert_eq!(s.solution.status, SolverStatus::Solved);
    let z = DVector::from_column_slice(&s.solution.x);
    let obj = 0.5 * z.dot(&(h * &z)) + f.dot(&z);
    (z, obj)
}

/// Check a batch of design `d` completely; returns (worst cost deviation, worst z deviation).
fn check_batch(d: &Design) -> (f64, f64) {
    let params = export::export_parameters(d, SAMPLES, STEPS, 0.1).expect("parameters");
    let batch = export::export_batch(d, &params).expect("batch");
    // Through text, as a file would be read.
    let text = serde_json::to_string(&batch).expect("serialises");
    let v: Value = serde_json::from_str(&text).expect("parses back");
    assert_eq!(v["format"], "peers-qp-batch/1");
    let n = v["n"].as_u64().expect("n") as usize;
    let m = v["m"].as_u64().expect("m") as usize;
    let (nx, nu) = (d.discrete.a.nrows(), d.discrete.b.ncols());
    let horizon = d.grid.controller.horizon;
    let meta = &v["meta"];
    assert_eq!(meta["N"].as_u64(), Some(horizon as u64));
    assert_eq!(meta["nx"].as_u64(), Some(nx as u64));
    assert_eq!(meta["nu"].as_u64(), Some(nu as u64));
    assert_eq!(meta["T_s"].as_f64(), Some(d.grid.controller.dt_s));
    let slacks = meta["slacks"].as_u64().expect("slacks") as usize;
    assert_eq!(n, horizon * nu + slacks);
    let h = matrix(&v["H"], n, n, "H");
    let g = matrix(&v["G"], m, n, "G");
    assert_eq!(h, h.transpose(), "H is not symmetric");
    assert!(h.clone().cholesky().is_some(), "H is not positive definite");
    // Simple-bound rows: ±e_i, after the general rows.
    let n_bound = meta["simple_bound_rows"]
        .as_u64()
        .expect("simple_bound_rows") as usize;
    let n_general = m - n_bound;
    for i in n_general..m {
        let nonzero: Vec<_> = g
            .row(i)
            .iter()
            .enumerate()
            .filter(|(_, x)| **x != 0.0)
            .map(|(j, x)| (j, *x))
            .collect();
        assert_eq!(nonzero.len(), 1, "bound row {i} is not ±e_j");
        assert_eq!(nonzero[0].1.abs(), 1.0);
    }
    // The input box on every ũ_l (upper and lower) and s ≥ 0 on every slack.
    assert_eq!(n_bound, 2 * horizon * nu + slacks);
    let f_par = matrix(&meta["F"], n, nx, "meta.F");
    let f0 = vector(&meta["f0"], n, "meta.f0");
    let w0 = vector(&meta["w0"], m, "meta.w0");
    let s_par = matrix(&meta["S"], m, nx, "meta.S");
    let n_eq = meta["n_eq_rows_first"].as_u64().expect("n_eq") as usize;
    let inst = v["instances"].as_array().expect("instances");
    assert_eq!(inst.len(), SAMPLES + STEPS);
    let kinds = meta["instance_kinds"].as_array().expect("instance_kinds");
    assert_eq!(kinds.len(), inst.len());
    let close = |a: &DVector<f64>, b: &DVector<f64>| {
        a.iter()
            .zip(b.iter())
            .all(|(x, y)| (x - y).abs() <= 1e-12 * (1.0 + y.abs()))
    };
    let mut first_w: Option<DVector<f64>> = None;
    let (mut worst_cost, mut worst_z): (f64, f64) = (0.0, 0.0);
    let mut prev: Option<(DVector<f64>, DVector<f64>)> = None;
    for (k, it) in inst.iter().enumerate() {
        let x0 = vector(&it["x0"], nx, "x0");
        let f = vector(&it["f"], n, "f");
        let w = vector(&it["w"], m, "w");
        let z = vector(&it["z_ref"], n, "z_ref");
        // Rebuilt in the test: f = F x0 + f0 and w = w0 + S x0.
        let mut f_t = f0.clone();
        let mut w_t = w0.clone();
        for j in 0..nx {
            for i in 0..n {
                f_t[i] += f_par[(i, j)] * x0[j];
            }
            for i in 0..m {
                w_t[i] += s_par[(i, j)] * x0[j];
            }
        }
        assert!(close(&f, &f_t), "instance {k}: f ≠ F x0 + f0");
        assert!(close(&w, &w_t), "instance {k}: w ≠ w0 + S x0");
        // Bound rows carry the same bound in every instance.
        let wb = w.rows(n_general, n_bound).into_owned();
        match &first_w {
            None => first_w = Some(wb),
            Some(w1) => assert_eq!(&wb, w1, "instance {k}: a simple bound changed"),
        }
        let wl = if n_eq > 0 {
            let wl = vector(&it["wl"], m, "wl");
            for i in 0..m {
                if i < n_eq {
                    assert_eq!(wl[i], w[i], "instance {k}: equality row {i}");
                } else {
                    assert!(wl[i] <= -1e20, "instance {k}: row {i} has a lower bound");
                }
            }
            Some(wl)
        } else {
            assert!(it.get("wl").is_none());
            None
        };
        // z_ref feasible.
        let gz = &g * &z;
        for i in 0..m {
            assert!(
                gz[i] <= w[i] + 1e-7,
                "instance {k}: row {i} violated by {:e}",
                gz[i] - w[i]
            );
            if let Some(wl) = wl.as_ref().filter(|wl| wl[i] > -1e20) {
                assert!(gz[i] >= wl[i] - 1e-7, "instance {k}: row {i} below wl");
            }
        }
        // z_ref optimal: its cost equals the test's own clarabel solve.
        let (z_t, obj_t) = resolve(&h, &g, &f, &w, wl.as_ref());
        let obj = 0.5 * z.dot(&(&h * &z)) + f.dot(&z);
        let dc = (obj - obj_t).abs() / obj_t.abs().max(1.0);
        let dz = (&z - &z_t).amax();
        assert!(dc <= 1e-8, "instance {k}: cost {obj} vs re-solve {obj_t}");
        // z itself is only as good as clarabel's tolerance 1e-10 allows: with costs up to
        // ~1e4 (ρ ≈ 5e4) and λ_min(H) = 0.2, a gap of 1e-10·|J| leaves z uncertain to
        // ~√(2·1e-6/0.2) ≈ 3e-3 where constraints are weakly active. Measured and
        // reported; only a gross mismatch fails.
        assert!(
            dz <= 1e-2,
            "instance {k}: z_ref differs from re-solve by {dz:e}"
        );
        worst_cost = worst_cost.max(dc);
        worst_z = worst_z.max(dz);
        // n_active brackets the rows tight at 1e-9 and 1e-5.
        let tight = |t: f64| {
            (0..m)
                .filter(|&i| (gz[i] - w[i]).abs() <= t * (1.0 + w[i].abs()))
                .count()
        };
        let n_active = it["n_active"].as_u64().expect("n_active") as usize;
        assert!(
            tight(1e-9) <= n_active && n_active <= tight(1e-5),
            "instance {k}: n_active {n_active}"
        );
        // Kinds and the closed-loop order.
        if k < SAMPLES {
            assert_eq!(kinds[k], "sampled");
            let delta = d.grid.controller.constraints.angle_max_rad.unwrap_or(0.5);
            for i in 0..nx {
                let lim = if i < nx / 2 {
                    delta
                } else {
                    d.grid.controller.solver.region_speed_rad_s
                };
                assert!(x0[i].abs() <= lim, "sampled x0 outside the region");
            }
        } else {
            assert_eq!(kinds[k], "closed_loop");
            match &prev {
                None => {
                    let mut want = DVector::zeros(nx);
                    want[0] = 0.1;
                    assert_eq!(x0, want, "closed loop does not start at θ_1 = 0.1 rad");
                }
                Some((xp, zp)) => {
                    let want = &d.discrete.a * xp + &d.discrete.b * zp.rows(0, nu);
                    assert!(
                        close(&x0, &want),
                        "closed-loop instance {k} is not A x + B u of the previous one"
                    );
                }
            }
            prev = Some((x0.clone(), z.clone()));
        }
    }
    (worst_cost, worst_z)
}

#[test]
fn shipped_batch_matches_format_and_solutions() {
    let d = design_of(&shipped());
    assert_eq!(d.qp.n_eq, 0);
    let (c, z) = check_batch(&d);
    println!("shipped: worst cost deviation {c:e}, worst z deviation {z:e}");
}

/// With the DC power balance (an equality) and a current polygon the batch has
/// two-sided rows (`wl`).
#[test]
fn batch_with_equalities_has_two_sided_rows() {
    let d = design_of(&with_controller(|c| {
        c["constraints"]["dc_power_balance"] = true.into();
        c["constraints"]["current_polygon_facets"] = 8.into();
    }));
    assert!(d.qp.n_eq > 0);
    let (c, z) = check_batch(&d);
    println!("with equalities: worst cost deviation {c:e}, worst z deviation {z:e}");
}
