//! `--batch FILE --grid GRID`: the generated QP solver (`generated::qp::solve`, f64) on an
//! exported `peers-qp-batch/1` file, for `bench/peers/run_peers.py`.
//!
//! The solver's constant data (R⁻¹, M, bounds) come from the design of GRID, which is
//! checked to be the batch's QP: H and the first NC rows of G equal bit for bit, and the
//! remaining rows are the design's finite simple bounds. Every instance's f and the first
//! NC entries of w are taken from the batch itself. Prints one JSON object.
//!
//! A third pass, `step`, times the QP part of `mpc::step` from each instance's parameter
//! `x0` ([`generated::mpc::solve_qp`]: the fast path, else f = F p + f₀, w = w₀ + S p
//! and the solver), warm along the batch in its order, and checks z against `z_ref`.

use std::hint::black_box;
use std::time::Instant;

use generated::mpc;
use generated::qp::{self, QpData, Settings, Workspace};
use generator::grid::Scalar;
use generator::mpc::NO_BOUND;
use generator::pipeline::{self, Designed};
use serde_json::{Value, json};

use crate::Args;

fn floats(v: &Value, what: &str) -> Result<Vec<f64>, String> {
    v.as_array()
        .ok_or_else(|| format!("{what} is not an array"))?
        .iter()
        .map(|x| x.as_f64().ok_or_else(|| format!("{what}: not a number")))
        .collect()
}

fn rows(v: &Value, what: &str) -> Result<Vec<Vec<f64>>, String> {
    v.as_array()
        .ok_or_else(|| format!("{what} is not an array"))?
        .iter()
        .map(|r| floats(r, what))
        .collect()
}

fn leak_matrix<const R: usize, const C: usize>(
    m: &nalgebra::DMatrix<f64>,
) -> &'static [[f64; C]; R] {
    let rows: Vec<[f64; C]> = (0..R)
        .map(|i| {
            let mut row = [0.0; C];
            for (j, v) in row.iter_mut().enumerate() {
                *v = m[(i, j)];
            }
            row
        })
        .collect();
    match <Box<[[f64; C]; R]>>::try_from(rows.into_boxed_slice()) {
        Ok(b) => Box::leak(b),
        Err(_) => Box::leak(Box::new([[0.0; C]; R])),
    }
}

/// States, inputs, delay-table entries and sub-sample steps of the exported designs (the
/// shipped grid with d_max = 5, c = 0).
const NX: usize = 8;
const NU: usize = 4;
const NP: usize = 6;
const NS: usize = 4;

fn solve_batch<const NZ: usize, const NC: usize>(
    designed: &Designed,
    batch: &Value,
    reps: usize,
) -> Result<Value, String> {
    let qp_d = &designed.design.qp;
    let h = rows(&batch["H"], "H")?;
    let g = rows(&batch["G"], "G")?;
    for (i, row) in h.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            if v.to_bits() != qp_d.h[(i, j)].to_bits() {
                return Err(format!(
                    "H[{i}][{j}] differs from the design's: not the same QP"
                ));
            }
        }
    }
    for (i, row) in g.iter().take(NC).enumerate() {
        for (j, v) in row.iter().enumerate() {
            if v.to_bits() != qp_d.g[(i, j)].to_bits() {
                return Err(format!(
                    "G[{i}][{j}] differs from the design's: not the same QP"
                ));
            }
        }
    }
    let finite_bounds = qp_d.z_upper.iter().filter(|v| **v < NO_BOUND).count()
        + qp_d.z_lower.iter().filter(|v| **v > -NO_BOUND).count();
    if g.len() != NC + finite_bounds {
        return Err(format!(
            "batch has {} rows, the design {NC} + {finite_bounds} bounds",
            g.len()
        ));
    }
    let (tp, td, tz) = pipeline::solver_tolerances(Scalar::F64);
    let r_inv = leak_matrix::<NZ, NZ>(&qp_d.r_inv);
    let m = leak_matrix::<NC, NZ>(&qp_d.m);
    // The Gram table of all constraint rows, as the emitted controller carries it.
    let mut gram = vec![0.0; generated::qp::gram_len(NZ, NC)];
    if !generated::qp::gram_table(r_inv, m, &mut gram) {
        return Err("the Gram table has the wrong length".into());
    }
    let data = QpData::<f64, NZ, NC> {
        r_inv,
        m,
        n_eq: qp_d.n_eq,
        gram: Some(Vec::leak(gram)),
        mirror: qp::Mirror {
            pairs: qp_d.mirror.pairs,
            var: qp_d.mirror.var,
            coef: qp_d.mirror.coef,
        },
    };
    let settings = Settings {
        primal_tol: tp,
        dual_tol: td,
        zero_tol: tz,
        inf_bound: NO_BOUND,
        max_iter: designed.cap.cap,
    };
    let mut lb = [0.0; NZ];
    let mut ub = [0.0; NZ];
    for i in 0..NZ {
        lb[i] = qp_d.z_lower[i];
        ub[i] = qp_d.z_upper[i];
    }
    let inst = batch["instances"]
        .as_array()
        .ok_or("instances is not an array")?;
    let mut fs: Vec<[f64; NZ]> = Vec::with_capacity(inst.len());
    let mut ws_: Vec<[f64; NC]> = Vec::with_capacity(inst.len());
    let mut zrefs: Vec<Vec<f64>> = Vec::with_capacity(inst.len());
    for (k, i) in inst.iter().enumerate() {
        let f = floats(&i["f"], "f")?;
        let w = floats(&i["w"], "w")?;
        let mut fa = [0.0; NZ];
        let mut wa = [0.0; NC];
        if f.len() != NZ || w.len() < NC {
            return Err(format!("instance {k}: wrong lengths"));
        }
        fa.copy_from_slice(&f);
        wa.copy_from_slice(&w[..NC]);
        fs.push(fa);
        ws_.push(wa);
        zrefs.push(floats(&i["z_ref"], "z_ref").unwrap_or_default());
    }
    let mut x0s: Vec<[f64; NX]> = Vec::with_capacity(inst.len());
    for (k, i) in inst.iter().enumerate() {
        let x = floats(&i["x0"], "x0")?;
        if x.len() != NX {
            return Err(format!(
                "instance {k}: x0 has {} entries, expected {NX}",
                x.len()
            ));
        }
        let mut xa = [0.0; NX];
        xa.copy_from_slice(&x);
        x0s.push(xa);
    }
    let ctrl_data =
        runtime::data::build_sized::<f64, NX, NU, NZ, NC, NP, NS>(designed, Scalar::F64)?;
    let mut ws: Box<Workspace<f64, NZ, NC>> = Box::default();
    let mut step_ns = vec![0u64; inst.len()];
    let mut step_it = vec![0u32; inst.len()];
    let mut step_fast = 0usize;
    let mut step_unsolved = 0usize;
    let mut step_err: f64 = 0.0;
    // One untimed pass first, on a scratch workspace. `run_peers.py` starts this process
    // anew for every repetition, so without it the first instance would pay the first
    // touch of the tables and of the workspace in every repetition (instance 0 of the
    // N = 10 batch: 118–121 µs for 12 iterations, against about 8 µs warm), which DAQP's
    // Python process, kept across the repetitions, pays once.
    let mut scratch: Box<Workspace<f64, NZ, NC>> = Box::default();
    for x0 in &x0s {
        black_box(mpc::solve_qp(ctrl_data, &mut scratch, black_box(x0)));
    }
    for rep in 0..reps {
        ws.reset();
        for k in 0..inst.len() {
            let t0 = Instant::now();
            let info = mpc::solve_qp(ctrl_data, &mut ws, black_box(&x0s[k]));
            let dt = t0.elapsed().as_nanos() as u64;
            let info = black_box(info);
            if rep == 0 || dt < step_ns[k] {
                step_ns[k] = dt;
            }
            step_it[k] = info.iterations;
            if rep == 0 {
                step_unsolved += usize::from(info.status != qp::Status::Solved);
                step_fast += usize::from(info.status == qp::Status::Solved && info.iterations == 0);
            }
            if let Some(zr) = zrefs.get(k) {
                for (a, b) in ws.z().iter().zip(zr.iter()) {
                    step_err = step_err.max((a - b).abs());
                }
            }
        }
    }
    let mut cold_ns = vec![0u64; inst.len()];
    let mut warm_ns = vec![0u64; inst.len()];
    let mut cold_it = vec![0u32; inst.len()];
    let mut warm_it = vec![0u32; inst.len()];
    let mut unsolved = 0usize;
    let mut z_err: f64 = 0.0;
    for rep in 0..reps {
        // Alternate the order of the two passes between repetitions.
        for pass in 0..2 {
            let cold = (pass + rep) % 2 == 0;
            ws.reset();
            for k in 0..inst.len() {
                if cold {
                    ws.reset();
                }
                let t0 = Instant::now();
                let info = qp::solve(
                    &data,
                    black_box(&fs[k]),
                    black_box(&ws_[k]),
                    &lb,
                    &ub,
                    &settings,
                    &mut ws,
                );
                let dt = t0.elapsed().as_nanos() as u64;
                let info = black_box(info);
                let (ns, it) = if cold {
                    (&mut cold_ns, &mut cold_it)
                } else {
                    (&mut warm_ns, &mut warm_it)
                };
                // Keep the fastest repetition of each instance (least disturbed by noise).
                if rep == 0 || dt < ns[k] {
                    ns[k] = dt;
                }
                it[k] = info.iterations;
                if rep == 0 && info.status != qp::Status::Solved {
                    unsolved += 1;
                }
                if let Some(zr) = zrefs.get(k) {
                    for (a, b) in ws.z().iter().zip(zr.iter()) {
                        z_err = z_err.max((a - b).abs());
                    }
                }
            }
        }
    }
    Ok(json!({
        "solver": "generated::qp::solve (f64)",
        "n": NZ,
        "nc": NC,
        "instances": inst.len(),
        "reps": reps,
        "cold_ns": cold_ns,
        "warm_ns": warm_ns,
        "cold_iterations": cold_it,
        "warm_iterations": warm_it,
        "not_solved_first_rep": unsolved,
        "max_abs_z_minus_z_ref": z_err,
        "step_solver": "generated::mpc::solve_qp (f64): fast path, else the warm solver, from x0",
        "step_ns": step_ns,
        "step_iterations": step_it,
        "step_zero_iterations_first_rep": step_fast,
        "step_not_solved_first_rep": step_unsolved,
        "step_max_abs_z_minus_z_ref": step_err,
    }))
}

/// Entry point of `--batch`.
pub fn run(args: &Args, path: &str) -> Result<(), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    let batch: Value = serde_json::from_str(&text).map_err(|e| format!("{path}: {e}"))?;
    let grid = std::fs::read_to_string(&args.grid).map_err(|e| format!("{}: {e}", args.grid))?;
    let designed = pipeline::design(&grid).map_err(|e| e.to_string())?;
    let qp = &designed.design.qp;
    let reps = args.reps.unwrap_or(3).max(1);
    let out = match (qp.nz, qp.nc()) {
        (41, 80) => solve_batch::<41, 80>(&designed, &batch, reps)?,
        (81, 160) => solve_batch::<81, 160>(&designed, &batch, reps)?,
        (201, 400) => solve_batch::<201, 400>(&designed, &batch, reps)?,
        other => return Err(format!("no batch instance for (NZ, NC) = {other:?}")),
    };
    println!("{out}");
    Ok(())
}
