//! `--export-qp`: the condensed QPs of sampled states and of a closed-loop sequence, in the
//! `peers-qp-batch/1` format (`../shared/qp-batch-format.md`), so other solvers can be timed
//! on the very same problems.
//!
//! In: a [`Design`]. Out: a JSON value. Simple bounds become rows ±e_i (the format has no
//! key of its own for them); equalities, if any, are two-sided rows with `wl = w`. The
//! parametric form (F, f₀, w₀, S) of every row is in `meta`, with `f = F x0 + f0` and
//! `w = w0 + S x0`. Reference solutions come from clarabel at tolerance 1e-10.

use nalgebra::{DMatrix, DVector};
use serde_json::{Value, json};

use crate::dense_qp;
use crate::design::{self, Design, OFFLINE_TOL};
use crate::error::GenError;
use crate::mpc::NO_BOUND;

/// The constraint set of the batch: `G_full z ≤ w0_full + S_full p` (bound rows included).
#[derive(Clone, Debug, PartialEq)]
pub struct BatchRows {
    /// G rows then +e_i (finite upper bounds) then −e_i (finite lower bounds).
    pub g: DMatrix<f64>,
    /// w₀ of every row.
    pub w0: DVector<f64>,
    /// S of every row (zero for bounds).
    pub s: DMatrix<f64>,
}

/// Append the simple bounds to G as rows.
pub fn batch_rows(d: &Design) -> BatchRows {
    let qp = &d.qp;
    let mut rows: Vec<(DVector<f64>, f64, DVector<f64>)> = Vec::new();
    for i in 0..qp.nc() {
        rows.push((qp.g.row(i).transpose(), qp.w0[i], qp.s.row(i).transpose()));
    }
    for i in 0..qp.nz {
        if qp.z_upper[i] < NO_BOUND {
            let mut e = DVector::zeros(qp.nz);
            e[i] = 1.0;
            rows.push((e, qp.z_upper[i], DVector::zeros(qp.nx)));
        }
    }
    for i in 0..qp.nz {
        if qp.z_lower[i] > -NO_BOUND {
            let mut e = DVector::zeros(qp.nz);
            e[i] = -1.0;
            rows.push((e, -qp.z_lower[i], DVector::zeros(qp.nx)));
        }
    }
    let m = rows.len();
    let mut g = DMatrix::zeros(m, qp.nz);
    let mut w0 = DVector::zeros(m);
    let mut s = DMatrix::zeros(m, qp.nx);
    for (k, (gr, w, sr)) in rows.into_iter().enumerate() {
        g.row_mut(k).copy_from(&gr.transpose());
        w0[k] = w;
        s.row_mut(k).copy_from(&sr.transpose());
    }
    BatchRows { g, w0, s }
}

fn rows_json(m: &DMatrix<f64>) -> Value {
    Value::Array(
        m.row_iter()
            .map(|r| Value::Array(r.iter().map(|v| json!(v)).collect()))
            .collect(),
    )
}

fn vec_json(v: &DVector<f64>) -> Value {
    Value::Array(v.iter().map(|x| json!(x)).collect())
}

/// The parameters exported: `samples` sampled states, then a closed-loop sequence of
/// `steps` samples of the discrete linear model under the MPC (solved exactly), from
/// the paper's initial state (θ_1 perturbed by `perturbation_rad`).
pub fn export_parameters(
    d: &Design,
    samples: usize,
    steps: usize,
    perturbation_rad: f64,
) -> Result<Vec<(String, DVector<f64>)>, GenError> {
    let qp = &d.qp;
    let mut out: Vec<(String, DVector<f64>)> =
        design::sample_region(&d.grid, qp.nx, samples, 0x5EED_0002)
            .into_iter()
            .map(|p| ("sampled".to_string(), p))
            .collect();
    let mut x = DVector::zeros(qp.nx);
    x[0] = perturbation_rad;
    for _ in 0..steps {
        out.push(("closed_loop".to_string(), x.clone()));
        // The same solution the batch's z_ref will hold: exact when the host solver fits.
        let z = match crate::cap::exact_solutions(qp, std::slice::from_ref(&x)) {
            Some(mut zs) if !zs.is_empty() => zs.swap_remove(0),
            _ => solve_clarabel(d, &x)?.z,
        };
        let u = z.rows(0, qp.nu).into_owned();
        x = &d.discrete.a * &x + &d.discrete.b * u;
    }
    Ok(out)
}

/// Solve the condensed QP of parameter `p` with clarabel.
pub fn solve_clarabel(d: &Design, p: &DVector<f64>) -> Result<dense_qp::DenseSolution, GenError> {
    dense_qp::solve_condensed(&d.qp, p, OFFLINE_TOL)
}

/// Build the batch JSON.
pub fn export_batch(d: &Design, params: &[(String, DVector<f64>)]) -> Result<Value, GenError> {
    let qp = &d.qp;
    let rows = batch_rows(d);
    let two_sided = qp.n_eq > 0;
    // z_ref: the exact active-set solution (the embedded solver, run on the host), or
    // clarabel at 1e-10 when the problem is too large for the host size classes.
    let ps: Vec<DVector<f64>> = params.iter().map(|(_, p)| p.clone()).collect();
    let exact = crate::cap::exact_solutions(qp, &ps);
    let z_ref_source = if exact.is_some() {
        "the embedded dual active-set solver (exact on its final working set), run on the host; cross-checked against clarabel 0.11 at tol 1e-10 in tests/tests/export_qp.rs"
    } else {
        "clarabel 0.11, tol 1e-10 (gap abs/rel, feasibility, kt ratio)"
    };
    let mut instances = Vec::with_capacity(params.len());
    for (k, (_, p)) in params.iter().enumerate() {
        let f = qp.linear_term(p);
        let w = &rows.w0 + &rows.s * p;
        let z = match exact.as_ref().and_then(|e| e.get(k)) {
            Some(z) => z.clone(),
            None => solve_clarabel(d, p)?.z,
        };
        let gz = &rows.g * &z;
        let n_active = gz
            .iter()
            .zip(w.iter())
            .filter(|(a, b)| (*a - *b).abs() <= 1e-7 * (1.0 + b.abs()))
            .count();
        let mut inst = json!({
            "f": vec_json(&f),
            "w": vec_json(&w),
            "z_ref": vec_json(&z),
            "x0": vec_json(p),
            "n_active": n_active,
        });
        if two_sided {
            let wl: Vec<f64> = (0..w.len())
                .map(|i| if i < qp.n_eq { w[i] } else { -1e20 })
                .collect();
            inst["wl"] = json!(wl);
        }
        instances.push(inst);
    }
    let kinds: Vec<&str> = params.iter().map(|(k, _)| k.as_str()).collect();
    Ok(json!({
        "format": "peers-qp-batch/1",
        "n": qp.nz,
        "m": rows.g.nrows(),
        "H": rows_json(&qp.h),
        "G": rows_json(&rows.g),
        "instances": instances,
        "meta": {
            "plant": d.grid.name,
            "T_s": d.discrete.dt_s,
            "N": qp.horizon,
            "nx": qp.nx,
            "nu": qp.nu,
            "slacks": qp.n_slack,
            "n_eq_rows_first": qp.n_eq,
            "simple_bound_rows": rows.g.nrows() - qp.nc(),
            "weights": {"q_angle": d.grid.controller.q_angle, "q_speed": d.grid.controller.q_speed, "r": d.grid.controller.r_input},
            "z_ref": z_ref_source,
            "instance_kinds": kinds,
            "closed_loop": "the discrete linear model under this MPC (solved as z_ref), from theta_1 perturbed by 0.1 rad",
            "F": rows_json(&qp.f),
            "f0": vec_json(&qp.f0),
            "w0": vec_json(&rows.w0),
            "S": rows_json(&rows.s),
        }
    }))
}
