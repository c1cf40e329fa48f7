//! The base guess of the working set: when the fast path fails, `mpc::solve_qp` starts the
//! solver from the constraints that the base solution violates (`fast::base_violations`,
//! seeded by `qp::Workspace::seed_working_set`) instead of the last solve's working set.
//!
//! Checked here against an independent computation (nalgebra on the emitted H, f, G and
//! w, not the fast-law tables) and against the cold solver (`qp::solve` from a fresh
//! workspace, which uses neither the fast law nor a seed).
#![allow(clippy::expect_used, clippy::needless_range_loop)] // test helpers outside #[test] fns

use generated::controller_f64 as c64;
use generated::fast;
use generated::mpc;
use generated::qp::{self, Status, Workspace};
use nalgebra::{DMatrix, DVector};

mod common;
use common::Rng;

const NZ: usize = c64::NZ;
const NC: usize = c64::NC;
const NX: usize = c64::NX;

fn parameter(rng: &mut Rng, scale: f64) -> [f64; NX] {
    let mut p = [0.0; NX];
    for (i, v) in p.iter_mut().enumerate() {
        // Angles in rad, speeds in rad/s (a tenth of the angle scale).
        *v = rng.sym() * if i < NX / 2 { scale } else { 0.1 * scale };
    }
    p
}

/// f = F p + f₀ and w = S p + w₀ from the emitted problem tables.
fn vectors(p: &[f64; NX]) -> ([f64; NZ], [f64; NC]) {
    let mut f = c64::LINEAR_TERM_CONSTANT;
    for (fi, row) in f.iter_mut().zip(c64::LINEAR_TERM_FROM_STATE.iter()) {
        *fi += row.iter().zip(p.iter()).map(|(a, b)| a * b).sum::<f64>();
    }
    let mut w = c64::CONSTRAINT_BOUND;
    for (wi, row) in w.iter_mut().zip(c64::CONSTRAINT_FROM_STATE.iter()) {
        *wi += row.iter().zip(p.iter()).map(|(a, b)| a * b).sum::<f64>();
    }
    (f, w)
}

/// The base solution (z_i = lb_i for i ≥ `FAST_PINNED_FIRST`, the rest minimising the
/// cost) from H, and the violation of every constraint at it: bounds (upper, lower), rows.
fn base_violation_values(p: &[f64; NX]) -> (Vec<(usize, bool, f64)>, usize) {
    let first = c64::FAST_PINNED_FIRST;
    let (f, w) = vectors(p);
    let h = DMatrix::from_fn(NZ, NZ, |i, j| c64::HESSIAN[i][j]);
    let h_ff = h.view((0, 0), (first, first)).into_owned();
    let h_fp = h.view((0, first), (first, NZ - first)).into_owned();
    let z_p = DVector::from_fn(NZ - first, |i, _| c64::Z_LOWER[first + i]);
    let rhs = -(DVector::from_fn(first, |i, _| f[i]) + &h_fp * &z_p);
    let z_f = h_ff
        .cholesky()
        .expect("H_ff is positive definite")
        .solve(&rhs);
    let z: Vec<f64> = (0..NZ)
        .map(|i| if i < first { z_f[i] } else { z_p[i - first] })
        .collect();
    let mut out = Vec::new();
    for i in 0..first {
        out.push((i, true, z[i] - c64::Z_UPPER[i]));
        out.push((i, false, c64::Z_LOWER[i] - z[i]));
    }
    for (i, row) in c64::CONSTRAINT_MATRIX.iter().enumerate() {
        let gz: f64 = row.iter().zip(z.iter()).map(|(a, b)| a * b).sum();
        out.push((NZ + i, true, gz - w[i]));
    }
    (out, first)
}

#[test]
fn base_violations_are_the_base_solutions_violated_constraints() {
    let d = &c64::DATA;
    let tol = d.settings.primal_tol;
    let mut rng = Rng(0xba5e_0001);
    let (mut compared, mut nonempty) = (0, 0);
    for k in 0..300 {
        let scale = [1e-2, 0.05, 0.2, 0.5][k % 4];
        let p = parameter(&mut rng, scale);
        let mut guess = [(0usize, false); NZ];
        let listed =
            fast::base_violations(&d.fast, &p, d.z_lower, d.z_upper, &d.settings, &mut guess);
        let got: Vec<(usize, bool)> = guess[..listed].to_vec();
        let (values, first) = base_violation_values(&p);
        // The pinned bounds first, at their lower side, then the violated ones in order.
        let mut want: Vec<(usize, bool)> = (first..NZ).map(|i| (i, false)).collect();
        let mut ambiguous = false;
        for &(idx, up, viol) in &values {
            // Two evaluations of the same value differ by rounding: skip near the tolerance.
            if (viol - tol).abs() < 1e-7 * (1.0 + viol.abs()) {
                ambiguous = true;
            }
            if viol > tol {
                want.push((idx, up));
            }
        }
        if ambiguous || want.len() > NZ {
            continue;
        }
        compared += 1;
        nonempty += usize::from(want.len() > NZ - first);
        assert_eq!(got, want, "case {k} (scale {scale})");
    }
    assert!(compared >= 250, "compared {compared} of 300");
    assert!(nonempty >= 100, "only {nonempty} states with a violation");
}

/// The cold reference: status, z and iterations of `qp::solve` from a fresh workspace.
fn cold(p: &[f64; NX]) -> (Status, [f64; NZ], u32) {
    let d = &c64::DATA;
    let (f, w) = vectors(p);
    let mut ws = Box::new(Workspace::<f64, NZ, NC>::new());
    let info = qp::solve(&d.qp, &f, &w, d.z_lower, d.z_upper, &d.settings, &mut ws);
    (info.status, *ws.z(), info.iterations)
}

/// max |aᵢ − bᵢ|.
fn max_abs_diff(a: &[f64; NZ], b: &[f64; NZ]) -> f64 {
    a.iter()
        .zip(b.iter())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn seeded_solves_equal_the_cold_solver_and_save_iterations() {
    let d = &c64::DATA;
    let mut rng = Rng(0xba5e_0002);
    // One workspace along unrelated states: every solve starts from the last one's
    // working set unless the seed replaces it.
    let mut ws = Box::new(Workspace::new());
    let (mut seeded_iterations, mut cold_iterations, mut solver_calls) = (0u64, 0u64, 0);
    for k in 0..300 {
        let scale = [0.05, 0.2, 0.5][k % 3];
        let p = parameter(&mut rng, scale);
        let (st, zc, it_cold) = cold(&p);
        if st != Status::Solved {
            continue;
        }
        let info = mpc::solve_qp(d, &mut ws, &p);
        assert_eq!(info.status, Status::Solved, "case {k}");
        let err = max_abs_diff(ws.z(), &zc);
        assert!(err <= 1e-9, "case {k}: |z − z_cold| = {err:e}");
        if it_cold > 1 {
            solver_calls += 1;
            seeded_iterations += u64::from(info.iterations);
            cold_iterations += u64::from(it_cold);
        }
    }
    assert!(
        solver_calls >= 150,
        "only {solver_calls} states needed the solver"
    );
    // The guess is most of the optimal working set: far fewer changes than from cold.
    assert!(
        2 * seeded_iterations < cold_iterations,
        "seeded {seeded_iterations} vs cold {cold_iterations} iterations over {solver_calls} solves"
    );
}

#[test]
fn a_seed_of_junk_entries_still_gives_the_solution() {
    let d = &c64::DATA;
    let mut rng = Rng(0xba5e_0003);
    for k in 0..40 {
        let p = parameter(&mut rng, 0.3);
        let (st, zc, _) = cold(&p);
        if st != Status::Solved {
            continue;
        }
        let (f, w) = vectors(&p);
        let mut ws = Box::new(Workspace::<f64, NZ, NC>::new());
        // Out of range, repeated, both sides of a bound, a row's lower side (no such side),
        // a row that may well be satisfied, and the slack bound.
        let junk = [
            (NZ + NC + 7, true),
            (3, true),
            (3, false),
            (3, true),
            (NZ, false),
            (NZ + (k % NC), true),
            (NZ - 1, false),
            (usize::MAX, true),
        ];
        assert!(ws.seed_working_set(&d.qp, d.z_lower, d.z_upper, &junk, 0));
        let setup = d.setup.at(&p);
        let info = qp::solve_with_setup(
            &d.qp,
            &f,
            &w,
            d.z_lower,
            d.z_upper,
            &d.settings,
            &setup,
            &mut ws,
        );
        assert_eq!(info.status, Status::Solved, "case {k}");
        let err = max_abs_diff(ws.z(), &zc);
        assert!(err <= 1e-9, "case {k}: |z − z_cold| = {err:e}");
    }
}
