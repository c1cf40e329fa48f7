//! The start of the Newton–Raphson power flow after a diverged flat start: the angles of
//! the DC power flow (B θ = P with B from the series reactances, phase shifts as injections,
//! resistances, charging and shunts neglected), |V| at the flat start's.
//!
//! Large cases with phase shifters (case_ACTIVSg10k: 700 pu mismatch at a flat start)
//! diverge from θ = 0 and converge in a few iterations from the DC angles. The DC system is
//! solved with faer's sparse LU, on either path.

use faer::Mat;
use faer::linalg::solvers::Solve;
use faer::sparse::{SparseColMat, Triplet};

use crate::grid::Grid;
use crate::network::C64;

/// DC power-flow angles, rad, in `grid.buses` order: the buses in `pvpq` solve
/// B θ = P_spec (P_spec: `s_spec` real parts, pu on the system base); the others keep
/// `v_ang`. `None` when B restricted to `pvpq` is singular (e.g. an island without a slack)
/// or the solution is not finite.
pub fn dc_angles(grid: &Grid, s_spec: &[C64], pvpq: &[usize], v_ang: &[f64]) -> Option<Vec<f64>> {
    let nb = grid.buses.len();
    let index = grid.bus_index();
    let base = grid.system.base_mva;
    let mut pos = vec![None; nb];
    for (r, &i) in pvpq.iter().enumerate() {
        *pos.get_mut(i)? = Some(r);
    }
    // Branch (from, to, series susceptance 1/x on the system base, phase shift rad).
    let mut branches: Vec<(usize, usize, f64, f64)> = Vec::new();
    for l in &grid.lines {
        let (f, t) = (*index.get(&l.from)?, *index.get(&l.to)?);
        branches.push((f, t, f64::from(l.circuits) / l.x_pu, 0.0));
    }
    for tr in &grid.transformers {
        let (f, t) = (*index.get(&tr.from)?, *index.get(&tr.to)?);
        let x_sys = tr.x_pu * base / tr.s_mva;
        branches.push((f, t, 1.0 / (x_sys * tr.tap_pu), tr.shift_deg.to_radians()));
    }
    let mut p: Vec<f64> = pvpq.iter().map(|&i| s_spec[i].re).collect();
    let mut trip: Vec<Triplet<usize, usize, f64>> = Vec::new();
    // P_ft = b (θ_f − θ_t − shift).
    for &(f, t, b, shift) in &branches {
        for (i, k, sign) in [(f, t, 1.0), (t, f, -1.0)] {
            let Some(r) = pos[i] else { continue };
            p[r] += sign * b * shift;
            trip.push(Triplet::new(r, r, b));
            match pos[k] {
                Some(c) => trip.push(Triplet::new(r, c, -b)),
                None => p[r] += b * v_ang[k],
            }
        }
    }
    let n = pvpq.len();
    let b_mat = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &trip).ok()?;
    let lu = b_mat.sp_lu().ok()?;
    let theta = lu.solve(Mat::<f64>::from_fn(n, 1, |r, _| p[r]));
    let mut out = v_ang.to_vec();
    for (r, &i) in pvpq.iter().enumerate() {
        let th = theta[(r, 0)];
        if !th.is_finite() {
            return None;
        }
        out[i] = th;
    }
    Some(out)
}
