//! The explicit control law: the critical regions of the condensed QP over the design
//! region, the affine law of the first input on each, and a binary search tree on
//! hyperplanes that locates a parameter in at most `depth` tests.
//!
//! The condensed QP (`condense.rs`) is a strictly convex multi-parametric QP in the
//! parameter p (NX = 2·NG entries: the delay-compensated predicted state, whatever d_max
//! is, since the delay is compensated by the predictor, not by augmenting the state):
//!
//! ```text
//! minimise ½ zᵀHz + (F p + f₀)ᵀz   s.t.  C z ≤ d + E p
//! ```
//!
//! where C stacks the rows of G (equalities first) and the finite simple bounds
//! (z_k ≤ z_hi,k as e_kᵀ, z_k ≥ z_lo,k as −e_kᵀ). For an active set A (equalities
//! always in it) whose rows are linearly independent (LICQ: W = M_A M_Aᵀ positive
//! definite, M = C R⁻¹ the rows in the least-distance form), the KKT system gives
//! `λ_A(p) = −W⁻¹(d_A + E_A p + C_A H⁻¹(F p + f₀))` and
//! `z(p) = −H⁻¹(F p + f₀ + C_Aᵀ λ_A(p))`, both affine, valid on the critical region
//! `{p : C_i z(p) ≤ d_i + E_i p (i ∉ A), λ_j(p) ≥ 0 (j ∈ A inequality)}` ∩ design box.
//!
//! **Degeneracy.** Only LICQ active sets are enumerated: by Carathéodory's theorem every
//! optimal point has multipliers supported on linearly independent active rows, so the
//! full-dimensional regions of LICQ sets cover the design region (the regions of
//! dependent sets are lower-dimensional or repeat a law already found). Regions are
//! kept only when full-dimensional (Chebyshev radius above [`FULL_DIM_RADIUS`]), so weakly
//! active constraints (λ_j ≡ 0) never yield a second, overlapping copy of a region.
//!
//! **Enumeration** is an adjacency walk, as in ParametricDAQP's exploration: from a seed
//! region, every facet (an LP on the facet: its Chebyshev centre) is crossed by a small
//! step; the neighbour's active set is A ∪ {i} across the primal facet of i, A \ {j}
//! across the dual facet of j, and, where that set violates LICQ or its region does not
//! contain the stepped point (degenerate facets), the exchanges A ∪ {i} \ {j} and
//! A \ {j} ∪ {i}; as the last resort the QP is solved at a point further out and the
//! active set read off the solution. Afterwards the coverage of a sample of the region is
//! checked and any state not in a region seeds a new walk. The LPs are solved by clarabel.
//!
//! **Point location**: regions with the same first-input law (e.g. all regions where ũ₀
//! is saturated the same way) share one law; a binary search tree on region hyperplanes
//! separates the laws (PDAQP's construction): at each node, a hyperplane from the node's
//! regions that splits them most evenly, each region sent to the side(s) it meets (LPs on
//! the region ∩ the node's cell), until a node holds one law.

use std::collections::BTreeMap;

use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, ZeroConeT,
};
use nalgebra::{DMatrix, DVector};

use crate::condense::CondensedQp;
use crate::dense_qp::to_csc;
use crate::design::SplitMix;
use crate::mpc::NO_BOUND;

/// A region is kept when its Chebyshev ball (in p, rad and rad/s) has at least this radius.
pub const FULL_DIM_RADIUS: f64 = 1e-8;
/// Step across a facet from its Chebyshev centre, in units of p.
const FACET_STEP: f64 = 1e-7;
/// Step of the last-resort QP solve beyond a facet.
const FAR_STEP: f64 = 1e-4;
/// Constraints with a primal slack below this are read as active at a generic point.
const ACTIVE_SLACK: f64 = 1e-7;
/// A row of a region with a normal shorter than this is constant in p.
const ZERO_NORMAL: f64 = 1e-12;
/// Regions of a tree node whose rows are tried as its hyperplane.
const CANDIDATE_REGIONS: usize = 16;
/// Deepest tree built (then list leaves).
pub const MAX_TREE_DEPTH: usize = 24;
/// LPs the tree may spend per region (then list leaves).
pub const TREE_LPS_PER_REGION: usize = 40;

/// Limits of the enumeration (grid.json `controller.explicit`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExplicitLimits {
    /// Most critical regions enumerated before giving up.
    pub max_regions: usize,
    /// Largest flash of the explicit tables (bytes, in the emitted scalar).
    pub max_flash_bytes: usize,
}

/// Why a row bounds a region.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum RowKind {
    /// Primal feasibility of the inactive constraint (index into the stacked constraints).
    Primal(usize),
    /// Dual non-negativity of the active inequality.
    Dual(usize),
}

/// One critical region.
#[derive(Clone, Debug, PartialEq)]
pub struct Region {
    /// Active constraints (indices into [`Stacked`]), sorted; equalities included.
    pub active: Vec<usize>,
    /// Region rows a (k × NX, unit norm): `a p ≤ b` (besides the design box).
    pub a: DMatrix<f64>,
    /// Region right-hand sides b (k).
    pub b: DVector<f64>,
    /// What each row is.
    pub kind: Vec<RowKind>,
    /// z(p) = z_gain p + z_offset: gain NZ × NX.
    pub z_gain: DMatrix<f64>,
    /// z offset, NZ.
    pub z_offset: DVector<f64>,
    /// Chebyshev centre (NX) and radius of the region ∩ the design box.
    pub center: DVector<f64>,
    /// Chebyshev radius.
    pub radius: f64,
}

impl Region {
    /// Largest violation of the region's rows at p (≤ 0 inside).
    pub fn violation(&self, p: &DVector<f64>) -> f64 {
        let r = &self.a * p - &self.b;
        r.iter().fold(f64::NEG_INFINITY, |m, v| m.max(*v))
    }
}

/// The QP's constraints stacked: C z ≤ d + E p, the first `n_eq` rows equalities.
#[derive(Clone, Debug, PartialEq)]
pub struct Stacked {
    /// C, m × NZ.
    pub c: DMatrix<f64>,
    /// d, m.
    pub d: DVector<f64>,
    /// E, m × NX.
    pub e: DMatrix<f64>,
    /// Leading equality rows.
    pub n_eq: usize,
    /// M = C R⁻¹, m × NZ.
    pub m: DMatrix<f64>,
}

impl Stacked {
    /// Stack G and the finite simple bounds of a condensed QP.
    pub fn new(qp: &CondensedQp) -> Stacked {
        let (nz, nx, nc) = (qp.nz, qp.nx, qp.nc());
        let mut rows: Vec<(DVector<f64>, f64, DVector<f64>)> = Vec::new();
        for i in 0..nc {
            rows.push((qp.g.row(i).transpose(), qp.w0[i], qp.s.row(i).transpose()));
        }
        for k in 0..nz {
            if qp.z_upper[k] < NO_BOUND {
                let mut c = DVector::zeros(nz);
                c[k] = 1.0;
                rows.push((c, qp.z_upper[k], DVector::zeros(nx)));
            }
            if qp.z_lower[k] > -NO_BOUND {
                let mut c = DVector::zeros(nz);
                c[k] = -1.0;
                rows.push((c, -qp.z_lower[k], DVector::zeros(nx)));
            }
        }
        let m = rows.len();
        let c = DMatrix::from_fn(m, nz, |i, j| rows[i].0[j]);
        let d = DVector::from_fn(m, |i, _| rows[i].1);
        let e = DMatrix::from_fn(m, nx, |i, j| rows[i].2[j]);
        let scaled = &c * &qp.r_inv;
        Stacked {
            c,
            d,
            e,
            n_eq: qp.n_eq,
            m: scaled,
        }
    }

    /// Number of stacked constraints.
    pub fn len(&self) -> usize {
        self.c.nrows()
    }

    /// `true` without constraints.
    pub fn is_empty(&self) -> bool {
        self.c.nrows() == 0
    }
}

/// One affine law of the first input: ũ₀ = gain p + offset.
#[derive(Clone, Debug, PartialEq)]
pub struct Law {
    /// Gain, NU × NX (pu per rad, pu per rad/s).
    pub gain: DMatrix<f64>,
    /// Offset, NU (pu).
    pub offset: DVector<f64>,
}

/// A child of a tree node.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Child {
    /// Another node.
    Node(usize),
    /// A leaf with one law: the law index.
    Leaf(usize),
    /// A leaf whose regions the tree could not separate: index into [`Tree::lists`]; the
    /// point is tested against each listed region's rows in turn.
    List(usize),
}

/// A tree node: `normal · p ≤ offset` goes to `children[0]`, otherwise `children[1]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Node {
    /// Hyperplane normal, NX (unit norm).
    pub normal: DVector<f64>,
    /// Hyperplane offset.
    pub offset: f64,
    /// Left (≤) and right (>) children.
    pub children: [Child; 2],
}

/// The point-location tree.
#[derive(Clone, Debug, PartialEq)]
pub struct Tree {
    /// Root.
    pub root: Child,
    /// Nodes.
    pub nodes: Vec<Node>,
    /// Region lists of the [`Child::List`] leaves.
    pub lists: Vec<Vec<usize>>,
    /// Largest number of node hyperplane tests of one lookup.
    pub depth: usize,
    /// Largest number of hyperplane tests of one lookup, the region rows tested in a
    /// [`Child::List`] leaf included: the worst case of a lookup.
    pub worst_tests: usize,
}

impl Tree {
    /// The leaf of p (p assumed inside the design box).
    pub fn leaf(&self, p: &DVector<f64>) -> Option<Child> {
        let mut at = self.root;
        for _ in 0..=self.nodes.len() {
            match at {
                Child::Node(n) => {
                    let node = self.nodes.get(n)?;
                    let side = usize::from(node.normal.dot(p) > node.offset);
                    at = node.children[side];
                }
                leaf => return Some(leaf),
            }
        }
        None
    }
}

/// The region of a list leaf that contains p, or else the one it violates least.
pub fn pick_region(regions: &[Region], list: &[usize], p: &DVector<f64>) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for &r in list {
        let v = regions.get(r)?.violation(p);
        if v <= 0.0 {
            return Some(r);
        }
        if best.is_none_or(|(_, b)| v < b) {
            best = Some((r, v));
        }
    }
    best.map(|(r, _)| r)
}

/// The explicit law of one design.
#[derive(Clone, Debug, PartialEq)]
pub struct ExplicitLaw {
    /// Half-widths of the design box, NX: δ_max (angles), `region_speed_rad_s` (speeds).
    pub half_width: DVector<f64>,
    /// Critical regions, in discovery order.
    pub regions: Vec<Region>,
    /// Distinct first-input laws.
    pub laws: Vec<Law>,
    /// Law of each region.
    pub region_law: Vec<usize>,
    /// The point-location tree over the laws.
    pub tree: Tree,
    /// LPs solved.
    pub lps: usize,
    /// Facets whose neighbour was found only by the last-resort QP solve.
    pub fallback_neighbours: usize,
    /// Facets whose neighbour could not be found (should be 0).
    pub unresolved_facets: usize,
    /// Wall-clock time of the enumeration and the tree, s (reported, never emitted).
    pub enumeration_s: f64,
}

impl ExplicitLaw {
    /// `true` if p is inside the design box.
    pub fn in_box(&self, p: &DVector<f64>) -> bool {
        p.iter()
            .zip(self.half_width.iter())
            .all(|(v, h)| v.abs() <= *h)
    }

    /// The law index of p through the tree, or `None` outside the design box.
    pub fn locate(&self, p: &DVector<f64>) -> Option<usize> {
        if !self.in_box(p) {
            return None;
        }
        match self.tree.leaf(p)? {
            Child::Leaf(l) => Some(l),
            Child::List(k) => {
                let r = pick_region(&self.regions, self.tree.lists.get(k)?, p)?;
                self.region_law.get(r).copied()
            }
            Child::Node(_) => None,
        }
    }

    /// ũ₀ at p through the tree, or `None` outside the design box.
    pub fn evaluate(&self, p: &DVector<f64>) -> Option<DVector<f64>> {
        let law = self.laws.get(self.locate(p)?)?;
        Some(&law.gain * p + &law.offset)
    }

    /// The regions stored with their rows (those in list leaves), in emission order.
    pub fn stored_regions(&self) -> Vec<usize> {
        let mut v: Vec<usize> = self.tree.lists.iter().flatten().copied().collect();
        v.sort_unstable();
        v.dedup();
        v
    }

    /// Flash bytes of the emitted tables for a scalar of `scalar_bytes`: per node the
    /// normal, offset and two u32 children; per law the gain and offset; per stored
    /// region its rows (normal and offset), its law and row start (u32); the lists (u32);
    /// the box.
    pub fn flash_bytes(&self, scalar_bytes: usize) -> usize {
        let nx = self.half_width.len();
        let nu = self.laws.first().map(|l| l.offset.len()).unwrap_or(0);
        let stored = self.stored_regions();
        let rows: usize = stored
            .iter()
            .filter_map(|r| self.regions.get(*r))
            .map(|r| r.a.nrows())
            .sum();
        let list_entries: usize = self.tree.lists.iter().map(Vec::len).sum();
        self.tree.nodes.len() * ((nx + 1) * scalar_bytes + 8)
            + self.laws.len() * (nu * (nx + 1)) * scalar_bytes
            + rows * (nx + 1) * scalar_bytes
            + stored.len() * 8
            + 4
            + (self.tree.lists.len() + 1) * 4
            + list_entries * 4
            + nx * scalar_bytes
    }
}

/// A failed enumeration (the generator keeps the online law and says why).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ExplicitError {
    /// More regions than allowed.
    #[error(
        "controller.explicit: field `max_regions` = {limit}: the enumeration found more critical regions than that ({found} so far); the online law is kept"
    )]
    TooManyRegions {
        /// The limit.
        limit: usize,
        /// Regions found when stopping.
        found: usize,
    },
    /// The tables exceed the flash limit.
    #[error(
        "controller.explicit: field `max_flash_bytes` = {limit}: the explicit tables need {bytes} bytes ({regions} regions, {laws} laws, {nodes} tree nodes); the online law is kept"
    )]
    TooLarge {
        /// The limit.
        limit: usize,
        /// Bytes needed.
        bytes: usize,
        /// Regions.
        regions: usize,
        /// Distinct laws.
        laws: usize,
        /// Tree nodes.
        nodes: usize,
    },
    /// A numerical failure (no seed region, a tree deeper than [`MAX_TREE_DEPTH`]).
    #[error("explicit law: {0}; the online law is kept")]
    Numerical(String),
}

/// The enumeration's working state.
struct Enumerator<'a> {
    qp: &'a CondensedQp,
    st: Stacked,
    h_inv: DMatrix<f64>,
    half_width: DVector<f64>,
    regions: Vec<Region>,
    known: BTreeMap<Vec<usize>, Option<usize>>,
    lps: usize,
    fallback_neighbours: usize,
    unresolved_facets: usize,
}

/// Largest Chebyshev ball of `{a p ≤ b} ∩ box` (∩ `{eq_a p = eq_b}`): (centre, radius);
/// the radius is negative when the set is empty. Rows of `a` are unit norm.
pub(crate) fn chebyshev(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    eq: Option<(&DVector<f64>, f64)>,
    half_width: &DVector<f64>,
) -> Option<(DVector<f64>, f64)> {
    let nx = half_width.len();
    let n = nx + 1;
    let k = a.nrows();
    let n_eq = usize::from(eq.is_some());
    let m = n_eq + k + 2 * nx;
    let mut am = DMatrix::<f64>::zeros(m, n);
    let mut bm = vec![0.0; m];
    let mut row = 0;
    if let Some((ea, eb)) = eq {
        for j in 0..nx {
            am[(row, j)] = ea[j];
        }
        bm[row] = eb;
        row += 1;
    }
    for i in 0..k {
        for j in 0..nx {
            am[(row, j)] = a[(i, j)];
        }
        am[(row, nx)] = 1.0;
        bm[row] = b[i];
        row += 1;
    }
    for j in 0..nx {
        am[(row, j)] = 1.0;
        am[(row, nx)] = 1.0;
        bm[row] = half_width[j];
        row += 1;
        am[(row, j)] = -1.0;
        am[(row, nx)] = 1.0;
        bm[row] = half_width[j];
        row += 1;
    }
    let p = to_csc(&DMatrix::zeros(n, n), true);
    let acsc = to_csc(&am, false);
    let mut q = vec![0.0; n];
    q[nx] = -1.0;
    let cones = if n_eq > 0 {
        vec![ZeroConeT(n_eq), NonnegativeConeT(m - n_eq)]
    } else {
        vec![NonnegativeConeT(m)]
    };
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-11)
        .tol_gap_rel(1e-11)
        .tol_feas(1e-11)
        .max_iter(200)
        .build()
        .ok()?;
    let mut solver = DefaultSolver::new(&p, &q, &acsc, &bm, &cones, settings).ok()?;
    solver.solve();
    let sol = &solver.solution;
    match sol.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            let x = DVector::from_fn(nx, |i, _| sol.x[i]);
            // The radius the centre really has (rows and box), not the solver's r.
            let mut r = sol.x[nx];
            for i in 0..k {
                r = r.min(b[i] - a.row(i).transpose().dot(&x));
            }
            for j in 0..nx {
                r = r.min(half_width[j] - x[j].abs());
            }
            if let Some((ea, eb)) = eq
                && (ea.dot(&x) - eb).abs() > 1e-9
            {
                r = f64::NEG_INFINITY;
            }
            Some((x, r))
        }
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            Some((DVector::zeros(nx), f64::NEG_INFINITY))
        }
        _ => None,
    }
}

impl<'a> Enumerator<'a> {
    fn new(qp: &'a CondensedQp, half_width: DVector<f64>) -> Self {
        let h_inv = &qp.r_inv * qp.r_inv.transpose();
        Enumerator {
            qp,
            st: Stacked::new(qp),
            h_inv,
            half_width,
            regions: Vec::new(),
            known: BTreeMap::new(),
            lps: 0,
            fallback_neighbours: 0,
            unresolved_facets: 0,
        }
    }

    /// The region of an active set (sorted, equalities included), if LICQ holds and it is
    /// full-dimensional inside the box.
    fn region_of(&mut self, active: &[usize]) -> Option<Region> {
        let (nz, nx) = (self.qp.nz, self.qp.nx);
        let st = &self.st;
        let k = active.len();
        let ca = DMatrix::from_fn(k, nz, |i, j| st.c[(active[i], j)]);
        let ma = DMatrix::from_fn(k, nz, |i, j| st.m[(active[i], j)]);
        let ea = DMatrix::from_fn(k, nx, |i, j| st.e[(active[i], j)]);
        let da = DVector::from_fn(k, |i, _| st.d[active[i]]);
        let (z_gain, z_offset, l_gain, l_offset) = if k == 0 {
            (
                -(&self.h_inv * &self.qp.f),
                -(&self.h_inv * &self.qp.f0),
                DMatrix::zeros(0, nx),
                DVector::zeros(0),
            )
        } else {
            let w = &ma * ma.transpose();
            let eig = w.clone().symmetric_eigen();
            let (lo, hi) = eig
                .eigenvalues
                .iter()
                .fold((f64::INFINITY, 0.0f64), |(l, h), v| (l.min(*v), h.max(*v)));
            if lo.is_nan() || lo <= 1e-10 * hi.max(1.0) {
                return None;
            }
            let w_inv = w.try_inverse()?;
            let ca_hinv = &ca * &self.h_inv;
            let l_gain = -(&w_inv * (&ea + &ca_hinv * &self.qp.f));
            let l_offset = -(&w_inv * (&da + &ca_hinv * &self.qp.f0));
            let z_gain = -(&self.h_inv * (&self.qp.f + ca.transpose() * &l_gain));
            let z_offset = -(&self.h_inv * (&self.qp.f0 + ca.transpose() * &l_offset));
            (z_gain, z_offset, l_gain, l_offset)
        };
        let mut rows: Vec<(DVector<f64>, f64, RowKind)> = Vec::new();
        let half_width = &self.half_width;
        // A row that holds (or fails) everywhere in the box is dropped (or empties the
        // region): max over the box of a·p is Σ|a_i|·w_i.
        let mut push = |a: DVector<f64>, b: f64, kind: RowKind| -> bool {
            let n = a.norm();
            let reach: f64 = a
                .iter()
                .zip(half_width.iter())
                .map(|(x, w)| x.abs() * w)
                .sum();
            if n < ZERO_NORMAL || b >= reach {
                return b >= -1e-9 - reach;
            }
            if b < -reach {
                return false;
            }
            rows.push((a / n, b / n, kind));
            true
        };
        let mut in_active = vec![false; st.len()];
        for i in active {
            if let Some(v) = in_active.get_mut(*i) {
                *v = true;
            }
        }
        for (i, inside) in in_active.iter().enumerate() {
            if *inside {
                continue;
            }
            let ci = st.c.row(i);
            let a = (ci * &z_gain - st.e.row(i)).transpose();
            let b = st.d[i] - (ci * &z_offset)[0];
            if !push(a, b, RowKind::Primal(i)) {
                return None;
            }
        }
        for (r, i) in active.iter().enumerate() {
            if *i < st.n_eq {
                continue;
            }
            let a = -l_gain.row(r).transpose();
            if !push(a, l_offset[r], RowKind::Dual(*i)) {
                return None;
            }
        }
        let a = DMatrix::from_fn(rows.len(), nx, |i, j| rows[i].0[j]);
        let b = DVector::from_fn(rows.len(), |i, _| rows[i].1);
        let kind = rows.iter().map(|r| r.2).collect();
        self.lps += 1;
        let (center, radius) = chebyshev(&a, &b, None, &self.half_width)?;
        if radius < FULL_DIM_RADIUS {
            return None;
        }
        Some(Region {
            active: active.to_vec(),
            a,
            b,
            kind,
            z_gain,
            z_offset,
            center,
            radius,
        })
    }

    /// Look up or build the region of an active set; its index if it is a region.
    fn lookup(&mut self, active: Vec<usize>) -> Option<usize> {
        if let Some(r) = self.known.get(&active) {
            return *r;
        }
        let r = self.region_of(&active).map(|reg| {
            self.regions.push(reg);
            self.regions.len() - 1
        });
        self.known.insert(active, r);
        r
    }

    /// The active set read off the exact solution at a generic point p.
    fn active_at(&self, p: &DVector<f64>) -> Option<Vec<usize>> {
        let qp = self.qp;
        let sol = crate::dense_qp::solve_condensed(qp, p, 1e-12).ok()?;
        let slack = &self.st.d + &self.st.e * p - &self.st.c * &sol.z;
        Some(
            (0..self.st.len())
                .filter(|i| *i < self.st.n_eq || slack[*i] < ACTIVE_SLACK)
                .collect(),
        )
    }

    /// A region containing p found by solving the QP there.
    fn seed(&mut self, p: &DVector<f64>) -> Option<usize> {
        let active = self.active_at(p)?;
        let r = self.lookup(active)?;
        (self.regions[r].violation(p) <= 1e-9).then_some(r)
    }

    /// Candidate active sets across the facet of `kind` of region `active`.
    fn candidates(&self, active: &[usize], kind: RowKind) -> Vec<Vec<usize>> {
        let mut out = Vec::new();
        let sorted = |mut v: Vec<usize>| {
            v.sort_unstable();
            v.dedup();
            v
        };
        let m = self.st.len();
        match kind {
            RowKind::Primal(i) => {
                let mut add = active.to_vec();
                add.push(i);
                out.push(sorted(add.clone()));
                for j in active.iter().filter(|j| **j >= self.st.n_eq) {
                    out.push(sorted(add.iter().copied().filter(|x| x != j).collect()));
                }
            }
            RowKind::Dual(j) => {
                let drop: Vec<usize> = active.iter().copied().filter(|x| *x != j).collect();
                out.push(drop.clone());
                for i in (0..m).filter(|i| !active.contains(i)) {
                    let mut v = drop.clone();
                    v.push(i);
                    out.push(sorted(v));
                }
            }
        }
        out
    }

    /// Walk from the regions in `queue`, crossing every facet.
    fn walk(&mut self, mut next: usize, limits: &ExplicitLimits) -> Result<(), ExplicitError> {
        while next < self.regions.len() {
            if self.regions.len() > limits.max_regions {
                return Err(ExplicitError::TooManyRegions {
                    limit: limits.max_regions,
                    found: self.regions.len(),
                });
            }
            let region = self.regions[next].clone();
            next += 1;
            for row in 0..region.a.nrows() {
                let normal = region.a.row(row).transpose();
                let b = region.b[row];
                // The facet: this row as an equality, the others as inequalities.
                let others: Vec<usize> = (0..region.a.nrows()).filter(|r| *r != row).collect();
                let oa =
                    DMatrix::from_fn(others.len(), normal.len(), |i, j| region.a[(others[i], j)]);
                let ob = DVector::from_fn(others.len(), |i, _| region.b[others[i]]);
                self.lps += 1;
                let Some((c, r)) = chebyshev(&oa, &ob, Some((&normal, b)), &self.half_width) else {
                    self.unresolved_facets += 1;
                    continue;
                };
                if r < FULL_DIM_RADIUS {
                    continue;
                }
                let step = FACET_STEP.min(0.5 * r);
                let beyond = &c + &normal * step;
                if !self
                    .half_width
                    .iter()
                    .zip(beyond.iter())
                    .all(|(h, v)| v.abs() <= *h)
                {
                    continue;
                }
                let mut found = false;
                for cand in self.candidates(&region.active, region.kind[row]) {
                    if let Some(k) = self.lookup(cand)
                        && self.regions[k].violation(&beyond) <= 0.0
                    {
                        found = true;
                        break;
                    }
                }
                if found {
                    continue;
                }
                // Last resort: solve the QP further out and read the active set.
                let far = &c + &normal * FAR_STEP.min(0.5 * r);
                if self
                    .half_width
                    .iter()
                    .zip(far.iter())
                    .all(|(h, v)| v.abs() <= *h)
                    && self.seed(&far).is_some()
                {
                    self.fallback_neighbours += 1;
                } else {
                    self.unresolved_facets += 1;
                }
            }
        }
        Ok(())
    }
}

/// The half-widths of the design box: angles ±δ_max (or 0.5 rad when the bound is off),
/// speeds ±`region_speed_rad_s`.
pub fn design_box(nx: usize, angle_max_rad: Option<f64>, region_speed_rad_s: f64) -> DVector<f64> {
    let ng = nx / 2;
    let angle = angle_max_rad.unwrap_or(0.5);
    DVector::from_fn(nx, |i, _| if i < ng { angle } else { region_speed_rad_s })
}

/// Enumerate the critical regions over the design box and build the tree.
///
/// `coverage_seeds` sampled states are checked after the walk; any that lies in no region
/// seeds a new walk (deterministic: the samples come from a fixed seed).
pub fn enumerate(
    qp: &CondensedQp,
    half_width: DVector<f64>,
    limits: &ExplicitLimits,
    coverage_seeds: usize,
    scalar_bytes: usize,
) -> Result<ExplicitLaw, ExplicitError> {
    let started = std::time::Instant::now();
    let nx = qp.nx;
    let mut en = Enumerator::new(qp, half_width.clone());
    let origin = DVector::zeros(nx);
    if en.seed(&origin).is_none() {
        return Err(ExplicitError::Numerical(
            "no critical region contains the operating point p = 0".into(),
        ));
    }
    en.walk(0, limits)?;
    let mut rng = SplitMix(0x5EED_E7C1);
    for _ in 0..coverage_seeds {
        let p = DVector::from_fn(nx, |i, _| rng.symmetric() * half_width[i]);
        let covered = en.regions.iter().any(|r| r.violation(&p) <= 1e-12);
        if !covered {
            let start = en.regions.len();
            if en.seed(&p).is_some() {
                en.walk(start, limits)?;
            }
        }
    }
    // Distinct first-input laws.
    let nu = qp.nu;
    let mut laws: Vec<Law> = Vec::new();
    let mut region_law = Vec::with_capacity(en.regions.len());
    for r in &en.regions {
        let gain = r.z_gain.rows(0, nu).into_owned();
        let offset = r.z_offset.rows(0, nu).into_owned();
        let same = |l: &Law| {
            let dg = (&l.gain - &gain).abs().max();
            let doff = (&l.offset - &offset).abs().max();
            dg <= 1e-10 * (1.0 + gain.abs().max()) && doff <= 1e-10 * (1.0 + offset.abs().max())
        };
        let idx = match laws.iter().position(same) {
            Some(i) => i,
            None => {
                laws.push(Law { gain, offset });
                laws.len() - 1
            }
        };
        region_law.push(idx);
    }
    let mut lps = en.lps;
    let tree = build_tree(&en.regions, &region_law, &half_width, &mut lps)?;
    let law = ExplicitLaw {
        half_width,
        regions: en.regions,
        laws,
        region_law,
        tree,
        lps,
        fallback_neighbours: en.fallback_neighbours,
        unresolved_facets: en.unresolved_facets,
        enumeration_s: started.elapsed().as_secs_f64(),
    };
    let bytes = law.flash_bytes(scalar_bytes);
    if bytes > limits.max_flash_bytes {
        return Err(ExplicitError::TooLarge {
            limit: limits.max_flash_bytes,
            bytes,
            regions: law.regions.len(),
            laws: law.laws.len(),
            nodes: law.tree.nodes.len(),
        });
    }
    Ok(law)
}

/// One pending tree node: its regions and its cell (the path's half-spaces).
struct Pending {
    regions: Vec<usize>,
    cell_a: Vec<DVector<f64>>,
    cell_b: Vec<f64>,
    /// Chebyshev centre of each region ∩ the cell.
    centers: Vec<DVector<f64>>,
    depth: usize,
    /// Where to write the result: (parent node, side), or the root.
    slot: Option<(usize, usize)>,
}

fn build_tree(
    regions: &[Region],
    region_law: &[usize],
    half_width: &DVector<f64>,
    lps: &mut usize,
) -> Result<Tree, ExplicitError> {
    let nx = half_width.len();
    // The LP work of the tree is bounded (deterministically): past it, list leaves.
    let budget = lps.saturating_add(TREE_LPS_PER_REGION.saturating_mul(regions.len()));
    let mut tree = Tree {
        root: Child::Leaf(0),
        nodes: Vec::new(),
        lists: Vec::new(),
        depth: 0,
        worst_tests: 0,
    };
    let mut stack = vec![Pending {
        regions: (0..regions.len()).collect(),
        cell_a: Vec::new(),
        cell_b: Vec::new(),
        centers: regions.iter().map(|r| r.center.clone()).collect(),
        depth: 0,
        slot: None,
    }];
    while let Some(pend) = stack.pop() {
        let first_law = pend.regions.first().map(|r| region_law[*r]).unwrap_or(0);
        let single = pend.regions.iter().all(|r| region_law[*r] == first_law);
        tree.depth = tree.depth.max(pend.depth);
        let list_leaf = |tree: &mut Tree, pend: &Pending| {
            let rows: usize = pend.regions.iter().map(|r| regions[*r].a.nrows()).sum();
            tree.worst_tests = tree.worst_tests.max(pend.depth + rows);
            tree.lists.push(pend.regions.clone());
            Child::List(tree.lists.len() - 1)
        };
        if single {
            tree.worst_tests = tree.worst_tests.max(pend.depth);
            set_child(&mut tree, pend.slot, Child::Leaf(first_law));
            continue;
        }
        if pend.depth >= MAX_TREE_DEPTH || *lps >= budget {
            let c = list_leaf(&mut tree, &pend);
            set_child(&mut tree, pend.slot, c);
            continue;
        }
        // Candidate hyperplanes: the rows of (a spread of) the node's regions; the one
        // that splits the centres of the regions ∩ the cell most evenly (ties: the first),
        // skipping hyperplanes that leave every centre on one side.
        let mut best: Option<(usize, DVector<f64>, f64)> = None;
        let stride = pend.regions.len().div_ceil(CANDIDATE_REGIONS).max(1);
        for &ri in pend.regions.iter().step_by(stride) {
            let reg = &regions[ri];
            for row in 0..reg.a.nrows() {
                let n = reg.a.row(row).transpose();
                let o = reg.b[row];
                let left = pend.centers.iter().filter(|c| n.dot(c) <= o).count();
                let score = left.min(pend.centers.len() - left);
                if score > 0 && best.as_ref().is_none_or(|(s, _, _)| score > *s) {
                    best = Some((score, n, o));
                }
            }
        }
        let Some((_, normal, offset)) = best else {
            let c = list_leaf(&mut tree, &pend);
            set_child(&mut tree, pend.slot, c);
            continue;
        };
        let mut sides = Vec::new();
        for side in 0..2 {
            let (sn, so) = if side == 0 {
                (normal.clone(), offset)
            } else {
                (-normal.clone(), -offset)
            };
            let mut cell_a = pend.cell_a.clone();
            let mut cell_b = pend.cell_b.clone();
            cell_a.push(sn);
            cell_b.push(so);
            let mut kept = Vec::new();
            let mut centers = Vec::new();
            for &ri in &pend.regions {
                let reg = &regions[ri];
                let k = reg.a.nrows() + cell_a.len();
                let nr = reg.a.nrows();
                let a = DMatrix::from_fn(k, nx, |i, j| {
                    if i < nr {
                        reg.a[(i, j)]
                    } else {
                        cell_a[i - nr][j]
                    }
                });
                let b = DVector::from_fn(k, |i, _| if i < nr { reg.b[i] } else { cell_b[i - nr] });
                *lps += 1;
                if let Some((c, r)) = chebyshev(&a, &b, None, half_width)
                    && r >= FULL_DIM_RADIUS
                {
                    kept.push(ri);
                    centers.push(c);
                }
            }
            if kept.is_empty() {
                kept.push(pend.regions[0]);
                centers.push(pend.centers[0].clone());
            }
            sides.push(Pending {
                regions: kept,
                cell_a,
                cell_b,
                centers,
                depth: pend.depth + 1,
                slot: None,
            });
        }
        // No progress (a side keeps every region): a list leaf instead.
        if sides.iter().any(|s| s.regions.len() == pend.regions.len()) {
            let c = list_leaf(&mut tree, &pend);
            set_child(&mut tree, pend.slot, c);
            continue;
        }
        let index = tree.nodes.len();
        tree.nodes.push(Node {
            normal,
            offset,
            children: [Child::Leaf(first_law); 2],
        });
        set_child(&mut tree, pend.slot, Child::Node(index));
        for (side, mut child) in sides.into_iter().enumerate() {
            child.slot = Some((index, side));
            stack.push(child);
        }
    }
    Ok(tree)
}

fn set_child(tree: &mut Tree, slot: Option<(usize, usize)>, child: Child) {
    match slot {
        None => tree.root = child,
        Some((n, side)) => {
            if let Some(node) = tree.nodes.get_mut(n) {
                node.children[side] = child;
            }
        }
    }
}
