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
//! is one sparse LU of Y_rr and NG + NH sparse triangular solves, done in panels of
//! [`KRON_PANEL_COLUMNS`] columns of which only Y_gr X and the converter
//! rows are kept: memory O(nr · panel + NG (NG + NH)), never the nr × (NG + NH) X.
//! The Newton Jacobian's symbolic LU is computed once per PV/PQ pattern and reused.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Lu, SymbolicLu};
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

/// Columns of X = Y_rr⁻¹ [Y_rg | E_h] solved at a time in the Kron reduction ([`reduce`]):
/// X is never held whole (a 10,000-bus grid with 1,937 machines: 310 MB), only an
/// nr × 64 panel, its right-hand side and residual (10 MB each there).
pub const KRON_PANEL_COLUMNS: usize = 64;

/// Panels of the Kron reduction solved at once ([`reduce_in_panels`]), each by a thread
/// with its own nr × [`KRON_PANEL_COLUMNS`] buffers: the machine's 2 cores (and CI's).
/// The result does not depend on it (each panel owns its columns; the residual sums are
/// added in panel order).
pub const KRON_WORKERS: usize = 2;

/// A sparse complex matrix (compressed columns), pu admittance.
#[derive(Clone, Debug)]
pub struct SparseY {
    /// The matrix.
    pub mat: SparseColMat<usize, c64>,
    /// The symbolic LU (fill-reducing order, elimination structure) of the last Newton
    /// Jacobian built from this Y, with its pattern (column pointers, row indices): the
    /// Jacobian's pattern depends only on Y's and on the PV/PQ sets, so the iterations of
    /// one power flow reuse it. Numerically the same as a fresh `sp_lu` (which is
    /// `SymbolicLu::try_new` then `Lu::try_new_with_symbolic`).
    jacobian_symbolic: Arc<Mutex<Option<JacobianSymbolic>>>,
}

/// A cached symbolic LU and the pattern it was computed for.
#[derive(Debug)]
struct JacobianSymbolic {
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    symbolic: SymbolicLu<usize>,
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
        Ok(SparseY {
            mat,
            jacobian_symbolic: Arc::default(),
        })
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

/// A sparse LU of `a`, checked: like [`network::invert_checked`], a reciprocal 1-norm
/// condition number below [`network::MIN_RCOND`] is an error (naming `what`); ‖A⁻¹‖₁ is
/// estimated from the LU (Hager–Higham, a few solves) instead of forming the inverse.
fn factor_checked(
    a: &SparseY,
    what: &str,
) -> Result<faer::sparse::linalg::solvers::Lu<usize, c64>, GenError> {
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
    Ok(lu)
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

impl SparseY {
    /// The LU of a Newton Jacobian, reusing the cached symbolic factorisation when the
    /// pattern is the one it was computed for. `None` when the LU fails.
    fn jacobian_lu(&self, jac: &SparseColMat<usize, f64>) -> Option<Lu<usize, f64>> {
        let pattern = jac.symbolic();
        let (col_ptr, row_idx) = (pattern.col_ptr(), pattern.row_idx());
        // A poisoned lock only loses the cache.
        let mut cache = self.jacobian_symbolic.lock().ok();
        let cached = cache.as_deref().and_then(Option::as_ref).and_then(|c| {
            (c.col_ptr == col_ptr && c.row_idx == row_idx).then(|| c.symbolic.clone())
        });
        let symbolic = match cached {
            Some(s) => s,
            None => {
                let s = SymbolicLu::try_new(pattern).ok()?;
                if let Some(slot) = cache.as_deref_mut() {
                    *slot = Some(JacobianSymbolic {
                        col_ptr: col_ptr.to_vec(),
                        row_idx: row_idx.to_vec(),
                        symbolic: s.clone(),
                    });
                }
                s
            }
        };
        drop(cache);
        Lu::try_new_with_symbolic(symbolic, jac.as_ref()).ok()
    }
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
        let lu = self.jacobian_lu(&jac)?;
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
    reduce_in_panels(grid, y_net, KRON_PANEL_COLUMNS)
}

/// [`reduce`] solving for `panel_columns` columns of X at a time (at least one; at least
/// NG + NH holds X whole, the path before panels). The same reduced network whatever the
/// width, to rounding
/// (`tests/tests/sparse_vs_dense.rs`: ≤ 1e-12 relative to X held whole).
///
/// Errors: those of [`reduce`].
pub fn reduce_in_panels(
    grid: &Grid,
    y_net: &SparseY,
    panel_columns: usize,
) -> Result<ReducedNetwork, GenError> {
    reduce_with_workers(grid, y_net, panel_columns, KRON_WORKERS)
}

/// [`reduce_in_panels`] with the panels shared among `workers` threads (at least one):
/// the same bytes for any number (`tests/tests/sparse_vs_dense.rs`).
///
/// Errors: those of [`reduce`].
pub fn reduce_with_workers(
    grid: &Grid,
    y_net: &SparseY,
    panel_columns: usize,
    workers: usize,
) -> Result<ReducedNetwork, GenError> {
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
    let what = "Y of the eliminated buses (a bus whose self-admittance cancels, e.g. a capacitor resonating with its only line)";
    let lu = factor_checked(&y_rr, what)?;
    // The right-hand side [Y_rg | E_h] (nr × (NG + NH)) by column: Y_rg's entries of each
    // column in their order, then the converters' unit columns.
    let mut rg_of_col: Vec<Vec<(usize, C64)>> = vec![Vec::new(); ng];
    for &(ri, gj, v) in &rg {
        if let Some(col) = rg_of_col.get_mut(gj) {
            col.push((ri, v));
        }
    }
    let n_cols = ng + nh;
    let width = panel_columns.clamp(1, n_cols.max(1));
    // K⁻¹ Y_rg = X[:, ..NG], K⁻¹ E_h = X[:, NG..]; Y_gr X (NG × (NG + NH)) and the
    // converter rows of X are all that is kept of each panel, written in place into the
    // panel's columns (column-major: disjoint slices).
    let mut y_gr_x = DMatrix::<C64>::zeros(ng, n_cols);
    let mut x_h = DMatrix::<C64>::zeros(nh, n_cols);
    // The panels are independent: KRON_WORKERS workers, each with its own right-hand side
    // and solution buffer (nr × width), take the panels round-robin; each panel writes
    // only its own columns of Y_gr X and of the converter rows (disjoint slices), and its
    // residual row sums are added up in panel order below, so the result is the same bytes
    // whatever the number of workers. (One task per panel on the rayon pool instead kept
    // 710 MB peak RSS on case_ACTIVSg10k, the pool threads' malloc arenas holding the
    // freed panels; a fixed count of buffers keeps it near their size.)
    let ng_chunk = (ng * width).max(1);
    let nh_chunk = (nh * width).max(1);
    let mut h_chunks = x_h.as_mut_slice().chunks_mut(nh_chunk);
    let mut jobs: Vec<PanelJob<'_>> = Vec::new();
    for (panel, y_out) in y_gr_x.as_mut_slice().chunks_mut(ng_chunk).enumerate() {
        let h_out = h_chunks.next().unwrap_or_default();
        jobs.push((panel, y_out, h_out));
    }
    let workers = workers.clamp(1, jobs.len().max(1));
    let mut by_worker: Vec<Vec<PanelJob<'_>>> = (0..workers).map(|_| Vec::new()).collect();
    for (k, job) in jobs.into_iter().enumerate() {
        if let Some(list) = by_worker.get_mut(k % workers) {
            list.push(job);
        }
    }
    let panel = KronPanel {
        lu: &lu,
        y_rr: &y_rr,
        rg_of_col: &rg_of_col,
        gr: &gr,
        ng,
        nh,
        nr,
        width,
        n_cols,
    };
    let work = |list: Vec<PanelJob<'_>>| {
        let mut rhs = Mat::<c64>::zeros(nr, width);
        let mut x = Mat::<c64>::zeros(nr, width);
        list.into_iter()
            .map(|(index, y_out, h_out)| {
                (index, panel.solve(index, y_out, h_out, &mut rhs, &mut x))
            })
            .collect::<Vec<_>>()
    };
    // Worker 0 on this thread, the others on scoped threads of their own (not the rayon
    // pool: a caller may be inside it, and each pool thread's malloc arena would keep its
    // buffers after the reduction).
    let mut lists = by_worker.into_iter();
    let first = lists.next().unwrap_or_default();
    let (mut panel_rows, lost): (Vec<(usize, PanelRows)>, usize) = std::thread::scope(|scope| {
        let others: Vec<_> = lists.map(|list| scope.spawn(move || work(list))).collect();
        let mut all = work(first);
        let mut lost = 0;
        for handle in others {
            match handle.join() {
                Ok(rows) => all.extend(rows),
                Err(_) => lost += 1,
            }
        }
        (all, lost)
    });
    if lost > 0 {
        // Not expected (a worker indexes only within its buffers).
        return Err(GenError::Numerical {
            stage: "Kron reduction",
            message: format!("{lost} panel worker thread(s) failed"),
        });
    }
    panel_rows.sort_by_key(|(index, _)| *index);
    let mut rows = PanelRows {
        x_rows: vec![0.0; nr],
        rhs_rows: vec![0.0; nr],
        res_rows: vec![0.0; nr],
    };
    for (_, p) in &panel_rows {
        rows.add(p);
    }
    rows.check(&y_rr, what)?;
    // [V_h; V_l] = X ([I_h; 0] − ...).
    let mg1 = &y_gg - y_gr_x.columns(0, ng);
    let mg2 = y_gr_x.columns(ng, nh).into_owned();
    let mh1 = DMatrix::from_fn(nh, ng, |m, k| -x_h[(m, k)]);
    let mh2 = DMatrix::from_fn(nh, nh, |m, k| x_h[(m, ng + k)]);
    Ok(ReducedNetwork { mg1, mg2, mh1, mh2 })
}

/// One panel of [`reduce_in_panels`]: its index and its columns of Y_gr X (NG per
/// column) and of the converter rows of X (NH per column).
type PanelJob<'a> = (usize, &'a mut [C64], &'a mut [C64]);

/// What every panel of [`reduce_in_panels`] reads: the LU of Y_rr, the right-hand side's
/// columns and Y_gr's entries.
struct KronPanel<'a> {
    lu: &'a Lu<usize, c64>,
    y_rr: &'a SparseY,
    /// Y_rg's entries (row in r, value) of each machine column.
    rg_of_col: &'a [Vec<(usize, C64)>],
    /// Y_gr's entries (row in g, column in r, value).
    gr: &'a [(usize, usize, C64)],
    ng: usize,
    nh: usize,
    nr: usize,
    width: usize,
    n_cols: usize,
}

impl KronPanel<'_> {
    /// Solve panel `index` (columns index·width… of X) into `rhs`, `x` (nr × width
    /// buffers), write its columns of Y_gr X into `y_out` (NG per column) and of the
    /// converter rows of X into `h_out` (NH per column), and return its residual row sums.
    fn solve(
        &self,
        index: usize,
        y_out: &mut [C64],
        h_out: &mut [C64],
        rhs: &mut Mat<c64>,
        x: &mut Mat<c64>,
    ) -> PanelRows {
        let (ng, nh) = (self.ng, self.nh);
        let c0 = index * self.width;
        let w = self.width.min(self.n_cols.saturating_sub(c0));
        rhs.fill(C64::new(0.0, 0.0));
        for p in 0..w {
            let c = c0 + p;
            if let Some(col) = self.rg_of_col.get(c) {
                for &(ri, v) in col {
                    rhs[(ri, p)] += v;
                }
            } else if c - ng < self.nr {
                rhs[(c - ng, p)] = C64::new(1.0, 0.0);
            }
        }
        x.copy_from(&*rhs);
        let mut xw = x.as_mut().subcols_mut(0, w);
        self.lu.solve_in_place(xw.as_mut());
        let rows = PanelRows::new(self.y_rr, xw.as_ref(), rhs.as_ref().subcols(0, w));
        for p in 0..w {
            let xc = x.col_as_slice(p);
            for &(gi, rj, v) in self.gr {
                if let Some(out) = y_out.get_mut(p * ng + gi) {
                    *out += v * xc[rj];
                }
            }
            if let (Some(out), Some(h)) = (h_out.get_mut(p * nh..(p + 1) * nh), xc.get(..nh)) {
                out.copy_from_slice(h);
            }
        }
        rows
    }
}

/// |z| as √(re² + im²): `C64::norm` (`hypot`, safe from overflow) took a third of the
/// residual check's time on case_ACTIVSg10k; the squares of pu admittances and voltages
/// are far from overflow, and an overflow gives ∞, which the check refuses.
fn modulus(z: C64) -> f64 {
    (z.re * z.re + z.im * z.im).sqrt()
}

/// For the relative residual ‖A X − RHS‖∞ / (‖A‖∞ ‖X‖∞ + ‖RHS‖∞) of a solve done in column
/// panels: the row sums of |X|, |RHS| and |A X − RHS| (length n) over a panel's columns,
/// then added up over the panels.
struct PanelRows {
    x_rows: Vec<f64>,
    rhs_rows: Vec<f64>,
    res_rows: Vec<f64>,
}

impl PanelRows {
    /// The row sums of one panel: `x`, `rhs` n × w with `a x ≈ rhs`.
    fn new(a: &SparseY, x: faer::MatRef<'_, c64>, rhs: faer::MatRef<'_, c64>) -> PanelRows {
        let m = a.mat.as_ref();
        let n = a.n();
        let mut out = PanelRows {
            x_rows: vec![0.0; n],
            rhs_rows: vec![0.0; n],
            res_rows: vec![0.0; n],
        };
        let mut res = vec![C64::new(0.0, 0.0); n];
        for k in 0..x.ncols() {
            let (xk, bk) = (x.col(k), rhs.col(k));
            res.fill(C64::new(0.0, 0.0));
            for j in 0..n {
                let xj = xk[j];
                for (i, v) in m.row_idx_of_col(j).zip(m.val_of_col(j).iter()) {
                    res[i] += v * xj;
                }
            }
            for i in 0..n {
                out.x_rows[i] += modulus(xk[i]);
                out.rhs_rows[i] += modulus(bk[i]);
                out.res_rows[i] += modulus(res[i] - bk[i]);
            }
        }
        out
    }

    fn add(&mut self, other: &PanelRows) {
        for (mine, theirs) in [
            (&mut self.x_rows, &other.x_rows),
            (&mut self.rhs_rows, &other.rhs_rows),
            (&mut self.res_rows, &other.res_rows),
        ] {
            for (a, b) in mine.iter_mut().zip(theirs) {
                *a += b;
            }
        }
    }

    /// Errors: the relative residual above [`MAX_RELATIVE_RESIDUAL`] or not finite.
    fn check(&self, a: &SparseY, what: &str) -> Result<(), GenError> {
        let mut row_norm = vec![0.0f64; a.n()];
        for (i, _, v) in a.entries() {
            row_norm[i] += v.norm();
        }
        let max = |v: &[f64]| v.iter().copied().fold(0.0f64, f64::max);
        let rel = max(&self.res_rows) / (max(&row_norm) * max(&self.x_rows) + max(&self.rhs_rows));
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
}
