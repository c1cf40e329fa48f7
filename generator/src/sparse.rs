//! The sparse path of stages 1–2 for large grids: Y_bus as a sparse matrix, the
//! Newton–Raphson power flow with a sparse Jacobian, and the Kron reduction by a sparse
//! complex LU solve (faer), never forming an inverse.
//!
//! Same inputs and outputs as the dense path ([`crate::network::bus_admittance`],
//! [`crate::powerflow::solve`], [`crate::network::reduce`]); the two agree to rounding
//! (`tests/tests/sparse_vs_dense.rs`). [`crate::operating_point::compute`] takes this path
//! for grids above [`DENSE_MAX_BUSES`] buses, where it is faster; the dense path stays
//! callable (and is what the small grids, the shipped one among them, use).
//!
//! Kron reduction (paper (3), (25)): with the kept machine EMF nodes g and the eliminated
//! nodes r = h ∪ l (converter buses first), `Y_rr X = [Y_rg | E_h]` is solved for the
//! NG + NH columns only (E_h: the unit columns of the converter nodes in r), so the cost
//! is one sparse LU of Y_rr and NG + NH sparse triangular solves.

use std::collections::BTreeMap;

use faer::linalg::solvers::Solve;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Mat, c64};
use nalgebra::{DMatrix, DVector};

use crate::error::GenError;
use crate::grid::Grid;
use crate::network::{self, C64, ReducedNetwork, Topology};
use crate::powerflow::{JacobianLayout, NewtonAlgebra, jacobian_entry, unit_voltages};

/// Grids with more buses than this take the sparse path in
/// [`crate::operating_point::compute`] (measured by `bench --scale`: below about a hundred
/// buses the dense path is as fast, and it keeps the shipped designs' bytes unchanged).
pub const DENSE_MAX_BUSES: usize = 100;

/// Largest relative residual ‖Y_rr X − RHS‖∞ / (‖Y_rr‖∞ ‖X‖∞ + ‖RHS‖∞) accepted from the
/// sparse Kron solve; above it the eliminated network counts as singular.
pub const MAX_RELATIVE_RESIDUAL: f64 = 1e-9;

/// A sparse complex matrix (compressed columns), pu admittance.
#[derive(Clone, Debug)]
pub struct SparseY {
    /// The matrix.
    pub mat: SparseColMat<usize, c64>,
}

impl PartialEq for SparseY {
    fn eq(&self, other: &SparseY) -> bool {
        self.n() == other.n() && self.entries() == other.entries()
    }
}

impl SparseY {
    /// Build from (row, column, value) entries of an n × n matrix; entries at one position add up.
    pub fn from_entries(n: usize, entries: &[(usize, usize, C64)]) -> Result<SparseY, GenError> {
        // Sum in a fixed (column, row) order so the values do not depend on faer's sort.
        let mut acc: BTreeMap<(usize, usize), C64> = BTreeMap::new();
        for &(i, j, v) in entries {
            *acc.entry((j, i)).or_default() += v;
        }
        let triplets: Vec<Triplet<usize, usize, c64>> = acc
            .into_iter()
            .map(|((j, i), v)| Triplet::new(i, j, v))
            .collect();
        let mat = SparseColMat::try_new_from_triplets(n, n, &triplets).map_err(|e| {
            GenError::Numerical {
                stage: "sparse admittance matrix",
                message: format!("{e:?}"),
            }
        })?;
        Ok(SparseY { mat })
    }

    /// Dimension n.
    pub fn n(&self) -> usize {
        self.mat.nrows()
    }

    /// Stored entries (row, column, value), by column then row.
    pub fn entries(&self) -> Vec<(usize, usize, C64)> {
        let m = self.mat.as_ref();
        let mut out = Vec::with_capacity(m.compute_nnz());
        for j in 0..m.ncols() {
            for (i, v) in m.row_idx_of_col(j).zip(m.val_of_col(j).iter()) {
                out.push((i, j, *v));
            }
        }
        out
    }

    /// The dense n × n matrix.
    pub fn to_dense(&self) -> DMatrix<C64> {
        let n = self.n();
        let mut y = DMatrix::<C64>::zeros(n, n);
        for (i, j, v) in self.entries() {
            y[(i, j)] += v;
        }
        y
    }

    /// Y with `diag[k]` added to entry (k, k) (e.g. the load admittances).
    pub fn with_diagonal(&self, diag: &[C64]) -> Result<SparseY, GenError> {
        let mut e = self.entries();
        e.extend(diag.iter().enumerate().map(|(k, &v)| (k, k, v)));
        SparseY::from_entries(self.n(), &e)
    }
}

/// Sparse Y_bus (nb × nb, pu): the same entries as [`network::bus_admittance`].
pub fn bus_admittance(grid: &Grid, topology: &Topology) -> Result<SparseY, GenError> {
    let mut entries = Vec::new();
    network::admittance_entries(grid, topology, &mut |i, j, v| entries.push((i, j, v)));
    SparseY::from_entries(grid.buses.len(), &entries)
}

/// Solve `a x = rhs` (dense right-hand sides) by a sparse LU; the error names `what`.
/// Like [`network::invert_checked`], a reciprocal 1-norm condition number below
/// [`network::MIN_RCOND`] is an error; ‖A⁻¹‖₁ is estimated from the LU (Hager–Higham,
/// a few solves) instead of forming the inverse.
fn sparse_solve(a: &SparseY, rhs: &Mat<c64>, what: &str) -> Result<Mat<c64>, GenError> {
    let singular = |rcond: f64, detail: String| GenError::Singular {
        stage: "Kron reduction",
        what: format!("{what} ({detail})"),
        rcond,
    };
    let lu = a
        .mat
        .sp_lu()
        .map_err(|e| singular(0.0, format!("sparse LU: {e:?}")))?;
    let n = a.n();
    let mut col_norm = vec![0.0f64; n];
    for (_, j, v) in a.entries() {
        col_norm[j] += v.norm();
    }
    let a_norm = col_norm.iter().copied().fold(0.0, f64::max);
    let inv_norm = inverse_norm1_estimate(&lu, n);
    let rcond = 1.0 / (a_norm * inv_norm);
    if !(rcond.is_finite() && rcond >= network::MIN_RCOND) {
        let shown = if rcond.is_finite() { rcond } else { 0.0 };
        return Err(singular(shown, "sparse LU".into()));
    }
    Ok(lu.solve(rhs))
}

/// Estimate ‖A⁻¹‖₁ from an LU of A (Higham's complex version of Hager's method, at most
/// five solves each way).
fn inverse_norm1_estimate(lu: &faer::sparse::linalg::solvers::Lu<usize, c64>, n: usize) -> f64 {
    if n == 0 {
        return 0.0;
    }
    let norm1 = |m: &Mat<c64>| (0..n).map(|i| m[(i, 0)].norm()).sum::<f64>();
    let mut x = Mat::<c64>::from_fn(n, 1, |_, _| C64::new(1.0 / n as f64, 0.0));
    let mut estimate = 0.0f64;
    for iteration in 0..5 {
        let y = lu.solve(&x);
        let norm = norm1(&y);
        if !norm.is_finite() {
            return f64::INFINITY;
        }
        if iteration > 0 && norm <= estimate {
            break;
        }
        estimate = norm;
        // ξ = sign(y); z = A⁻ᴴ ξ = conj(A⁻ᵀ conj(ξ)).
        let xi_conj = Mat::<c64>::from_fn(n, 1, |i, _| {
            let v = y[(i, 0)];
            if v.norm() > 0.0 {
                (v / v.norm()).conj()
            } else {
                C64::new(1.0, 0.0)
            }
        });
        let w = lu.solve_transpose(&xi_conj);
        let (mut best, mut best_j) = (0.0f64, 0usize);
        let mut ztx = 0.0f64;
        for i in 0..n {
            let z = w[(i, 0)].conj();
            if z.norm() > best {
                best = z.norm();
                best_j = i;
            }
            ztx += (z.conj() * x[(i, 0)]).re;
        }
        if !best.is_finite() {
            return f64::INFINITY;
        }
        if iteration > 0 && best <= ztx {
            break;
        }
        x = Mat::<c64>::zeros(n, 1);
        x[(best_j, 0)] = C64::new(1.0, 0.0);
    }
    estimate
}

impl NewtonAlgebra for SparseY {
    fn current(&self, v: &DVector<C64>) -> DVector<C64> {
        let mut i_bus = DVector::<C64>::zeros(v.len());
        for (i, j, y) in self.entries() {
            i_bus[i] += y * v[j];
        }
        i_bus
    }

    fn newton_step(
        &self,
        v: &DVector<C64>,
        i_bus: &DVector<C64>,
        pvpq: &[usize],
        pq: &[usize],
        f: &DVector<f64>,
    ) -> Option<DVector<f64>> {
        let nb = v.len();
        let layout = JacobianLayout::new(nb, pvpq, pq);
        let n_unknown = layout.n_unknown;
        let v_norm = unit_voltages(v);
        let mut trip: Vec<Triplet<usize, usize, f64>> = Vec::new();
        let mut put = |r: usize, c: usize, x: f64| trip.push(Triplet::new(r, c, x));
        let mut has_diagonal = vec![false; nb];
        for (i, k, yik) in self.entries() {
            if i == k {
                has_diagonal[i] = true;
            }
            layout.place(i, k, jacobian_entry(v, &v_norm, i_bus, i, k, yik), &mut put);
        }
        for i in (0..nb).filter(|&i| !has_diagonal[i]) {
            let ds = jacobian_entry(v, &v_norm, i_bus, i, i, C64::new(0.0, 0.0));
            layout.place(i, i, ds, &mut put);
        }
        let jac =
            SparseColMat::<usize, f64>::try_new_from_triplets(n_unknown, n_unknown, &trip).ok()?;
        let lu = jac.sp_lu().ok()?;
        let rhs = Mat::<f64>::from_fn(n_unknown, 1, |r, _| f[r]);
        let dx = lu.solve(&rhs);
        let out = DVector::from_fn(n_unknown, |r, _| dx[(r, 0)]);
        out.iter().all(|x| x.is_finite()).then_some(out)
    }
}

/// Kron-reduce the network with a sparse LU: the same result as [`network::reduce`].
/// `y_net` is Y_bus with the load admittances (nb × nb, pu).
///
/// Errors: the eliminated network singular (the LU fails, or its solution is not finite
/// or leaves a relative residual above [`MAX_RELATIVE_RESIDUAL`]).
pub fn reduce(grid: &Grid, y_net: &SparseY) -> Result<ReducedNetwork, GenError> {
    let nb = grid.buses.len();
    let ng = grid.generators.len();
    let nh = grid.n_converters();
    let index = grid.bus_index();
    let mut g_node = Vec::with_capacity(ng);
    let mut n_nodes = nb;
    for g in &grid.generators {
        let bus = index.get(&g.bus).copied().unwrap_or(0);
        if g.is_stiff() {
            g_node.push(bus);
        } else {
            g_node.push(n_nodes);
            n_nodes += 1;
        }
    }
    let mut entries = y_net.entries();
    for (k, g) in grid.generators.iter().enumerate() {
        if g.is_stiff() {
            continue;
        }
        let yg = 1.0 / network::machine_impedance(grid, k);
        let bus = index.get(&g.bus).copied().unwrap_or(0);
        let node = g_node.get(k).copied().unwrap_or(0);
        entries.extend([
            (node, node, yg),
            (bus, bus, yg),
            (node, bus, -yg),
            (bus, node, -yg),
        ]);
    }
    let h_node: Vec<usize> = (0..nh)
        .filter_map(|m| grid.converter_bus(m))
        .filter_map(|b| index.get(&b).copied())
        .collect();
    // Position of each node among g (kept) and r = h ∪ l (eliminated, h first).
    let mut is_g = vec![false; n_nodes];
    for &n in &g_node {
        is_g[n] = true;
    }
    let mut r_pos = vec![None; n_nodes];
    let mut nr = 0;
    for &n in &h_node {
        r_pos[n] = Some(nr);
        nr += 1;
    }
    for n in 0..n_nodes {
        if !is_g[n] && r_pos[n].is_none() {
            r_pos[n] = Some(nr);
            nr += 1;
        }
    }
    let mut g_of: Vec<Vec<usize>> = vec![Vec::new(); n_nodes];
    for (p, &n) in g_node.iter().enumerate() {
        g_of[n].push(p);
    }
    let mut y_gg = DMatrix::<C64>::zeros(ng, ng);
    let mut gr: Vec<(usize, usize, C64)> = Vec::new();
    let mut rg: Vec<(usize, usize, C64)> = Vec::new();
    let mut rr: Vec<(usize, usize, C64)> = Vec::new();
    for &(i, j, v) in &entries {
        // A kept node may also be a converter node (a stiff machine's bus): it is then in
        // both sets, as in the dense path.
        for &gi in &g_of[i] {
            for &gj in &g_of[j] {
                y_gg[(gi, gj)] += v;
            }
            if let Some(rj) = r_pos[j] {
                gr.push((gi, rj, v));
            }
        }
        if let Some(ri) = r_pos[i] {
            for &gj in &g_of[j] {
                rg.push((ri, gj, v));
            }
            if let Some(rj) = r_pos[j] {
                rr.push((ri, rj, v));
            }
        }
    }
    if nr == 0 {
        return Ok(ReducedNetwork {
            mg1: y_gg,
            mg2: DMatrix::zeros(ng, 0),
            mh1: DMatrix::zeros(0, ng),
            mh2: DMatrix::zeros(0, 0),
        });
    }
    let y_rr = SparseY::from_entries(nr, &rr)?;
    // RHS = [Y_rg | E_h], nr × (NG + NH).
    let mut rhs = Mat::<c64>::zeros(nr, ng + nh);
    for &(ri, gj, v) in &rg {
        rhs[(ri, gj)] += v;
    }
    for m in 0..nh {
        rhs[(m, ng + m)] = C64::new(1.0, 0.0);
    }
    let what = "Y of the eliminated buses (a bus whose self-admittance cancels, e.g. a capacitor resonating with its only line)";
    let x = sparse_solve(&y_rr, &rhs, what)?;
    check_residual(&y_rr, &x, &rhs, what)?;
    // [V_h; V_l] = X ([I_h; 0] − ...): K⁻¹ Y_rg = X[:, ..NG], K⁻¹ E_h = X[:, NG..].
    let mut y_gr_x = DMatrix::<C64>::zeros(ng, ng + nh);
    for &(gi, rj, v) in &gr {
        for c in 0..ng + nh {
            y_gr_x[(gi, c)] += v * x[(rj, c)];
        }
    }
    let mg1 = &y_gg - y_gr_x.columns(0, ng);
    let mg2 = y_gr_x.columns(ng, nh).into_owned();
    let mh1 = DMatrix::from_fn(nh, ng, |m, k| -x[(m, k)]);
    let mh2 = DMatrix::from_fn(nh, nh, |m, k| x[(m, ng + k)]);
    Ok(ReducedNetwork { mg1, mg2, mh1, mh2 })
}

fn check_residual(a: &SparseY, x: &Mat<c64>, rhs: &Mat<c64>, what: &str) -> Result<(), GenError> {
    let (n, c) = (x.nrows(), x.ncols());
    let mut res = Mat::<c64>::zeros(n, c);
    let mut row_norm = vec![0.0f64; n];
    for (i, j, v) in a.entries() {
        row_norm[i] += v.norm();
        for k in 0..c {
            res[(i, k)] += v * x[(j, k)];
        }
    }
    let a_norm = row_norm.iter().copied().fold(0.0, f64::max);
    let mut x_norm = 0.0f64;
    let mut b_norm = 0.0f64;
    let mut r_norm = 0.0f64;
    for i in 0..n {
        let (mut xs, mut bs, mut rs) = (0.0, 0.0, 0.0);
        for k in 0..c {
            xs += x[(i, k)].norm();
            bs += rhs[(i, k)].norm();
            rs += (res[(i, k)] - rhs[(i, k)]).norm();
        }
        x_norm = x_norm.max(xs);
        b_norm = b_norm.max(bs);
        r_norm = r_norm.max(rs);
    }
    let rel = r_norm / (a_norm * x_norm + b_norm);
    if rel.is_finite() && rel <= MAX_RELATIVE_RESIDUAL {
        Ok(())
    } else {
        Err(GenError::Singular {
            stage: "Kron reduction",
            what: format!("{what} (sparse LU relative residual {rel:e})"),
            rcond: 0.0,
        })
    }
}
