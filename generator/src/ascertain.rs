//! Exact complexity certificate of the embedded solver's cold start, in the spirit of
//! ASCertain (Arnström and Axehill, "A unifying complexity certification framework for
//! active-set methods for convex quadratic programming", IEEE TAC 2022).
//!
//! The embedded solver (`mpc-core/src/qp.rs`) works on the least-distance form
//! minimise ½‖u‖² s.t. aₖ u ≤ dₖ(p), whose rows aₖ are constant and whose right-hand
//! sides dₖ(p) = sₖ(bₖ(p) + aₖ·v(p)) are affine in the QP parameter p (v = R⁻ᵀ(F p + f₀),
//! bₖ = a bound or w₀ + S p). For a fixed sequence of working sets every quantity the
//! solver compares is affine in p on the current piece of the parameter set:
//!
//! * λ*(p) = −(A_W A_Wᵀ)⁻¹ d_W(p) and, at a dual feasible point, u(p) = −A_Wᵀλ*(p) and
//!   every constraint's violation;
//! * during the partial steps after adding q, λ − λ* = t(p)·(r, −1) with a constant
//!   direction r (Goldfarb–Idnani: r depends on W only) and t(p) > 0, so the blocking
//!   ratios λₖ/(λₖ − λ*ₖ) = λₖ/(t rₖ) compare as λⱼ rₖ ≤ λₖ rⱼ, linear in p, and the
//!   iterate after the step, λ − (λⱼ/rⱼ)(r, −1), is affine again (the code checks that
//!   λ − λ* is proportional to its q entry, and fails if it is not);
//! * a dependent-row step moves λ by −(λⱼ/cⱼ)c with constant dependence coefficients c.
//!
//! So the parameter box splits into polyhedral pieces, each with one exact iteration
//! sequence. [`certify_exact`] follows the solver from its cold working set (the
//! equalities) over the box by depth-first search: at each decision the piece is split by
//! the solver's rule ([`Certifier::decide`], the one place that models it), and each
//! child is kept when its Chebyshev ball (an LP, `explicit::chebyshev`, solved by clarabel)
//! has a radius of at least [`MIN_RADIUS`]. The result is the exact worst-case iteration
//! count over the full-dimensional pieces, a witness p (the worst piece's Chebyshev
//! centre), the number of pieces and the time; on a timeout the worst count found so far
//! is only a lower bound.
//!
//! # The rule modelled
//!
//! * Cold start: W = the equality constraints (bounds with lb = ub, then the first n_eq
//!   rows) in index order, dependent ones skipped; λ = 0.
//! * Dual feasible (every inequality λ*ₖ ≥ 0; `dual_tol` is taken as 0): λ = λ*; among
//!   the constraints outside W whose violation in their own units (zᵢ − ubᵢ, lbᵢ − zᵢ,
//!   gᵢz − wᵢ) exceeds `primal_tol` (modelled exactly), add the one of largest normalised
//!   violation: the solver compares violₖ²·wₖ, wₖ = 1/‖aₖ‖² (`set_row_weights`), which
//!   for violations > 0 is violₖ·sₖ with sₖ = sqrt(wₖ), affine in p. A k below the
//!   threshold but with sₖ > s_c can outscore the chosen c, so such a k splits c's child
//!   in two (sₖviolₖ ≤ s_c viol_c, or the slab s_c viol_c/sₖ < violₖ ≤ `primal_tol`)
//!   unless that slab is too thin to hold a ball of [`MIN_RADIUS`]. Scan order bounds
//!   0 … NZ−1 (upper side, then lower), then rows, the first of equal scores winning
//!   (`score > best` strict; ties have measure zero and are not split).
//! * Otherwise remove the inequality of W whose multiplier blocks first: the smallest
//!   λₖ/(λₖ − λ*ₖ) over λ*ₖ < 0 (ties, of measure zero, not split).
//! * An addition whose LDLᵀ pivot is ≤ `zero_tol`·‖a‖² (a constant test: it depends on W
//!   only) takes the dependent-row step: remove the entry with the smallest λₖ/cₖ over
//!   inequalities with cₖ > `zero_tol`; if none, the piece ends `Infeasible`.
//! * Every addition chosen, removal and dependent-row step counts one iteration, as in
//!   `SolveInfo::iterations`; the host iteration limit ends a piece `MaxIterations`.
//!
//! Not modelled (numerical safeguards that do not act in exact arithmetic): the cycle
//! guard, the final refinement and the refactorise-and-continue retry after a failed
//! feasibility check, the clamping λ ← max(λ, 0), and the numerical-only dependence path;
//! nor the overflow of violₖ²·`f64::MAX` to ∞ (ties among violated zero rows) in the
//! solver's score.
//! The test `tests/tests/exact_certificate.rs` checks, on the explicit-law fixture, that
//! the solver's own count at random parameters equals the count of the piece containing
//! them.

use std::time::Instant;

use nalgebra::{DMatrix, DVector};
use thiserror::Error;

use crate::cap;
use crate::condense::CondensedQp;
use crate::explicit;
use crate::mpc::NO_BOUND;
use crate::qp::Settings;

/// A piece is kept when its Chebyshev ball (in p: rad, rad/s) has at least this radius.
pub const MIN_RADIUS: f64 = 1e-9;
/// Relative tolerance of the check that λ − λ* is proportional to its entry of the
/// constraint being added (the Goldfarb–Idnani structure behind the linear pieces).
const PROPORTIONAL_TOL: f64 = 1e-6;
/// Below this (relative to the largest |rₖ|) a step-direction entry counts as zero.
const DIRECTION_ZERO: f64 = 1e-12;
/// A row whose normal is shorter than this (relative to 1 + |b|) is constant in p.
const ZERO_NORMAL: f64 = 1e-13;

/// Why the exact certificate could not be computed.
#[derive(Debug, Error)]
pub enum AscertainError {
    /// A working-set Gram matrix A_W A_Wᵀ was not positive definite.
    #[error(
        "exact certificate: the Gram matrix of working set {working_set:?} is not positive definite"
    )]
    Gram {
        /// Constraint indices of W.
        working_set: Vec<usize>,
    },
    /// λ − λ* was not proportional to its entry of the constraint being added, so the
    /// pieces would not be polyhedral (the modelled rule does not match the data).
    #[error(
        "exact certificate: λ − λ* is not proportional along working set {working_set:?} (relative residual {residual:e})"
    )]
    NotProportional {
        /// Constraint indices of W.
        working_set: Vec<usize>,
        /// ‖Dₖ + rₖ D_q‖∞ / max(‖Dₖ‖∞, ‖D_q‖∞).
        residual: f64,
    },
    /// A removal was due without a constraint being added (not a cold-start path).
    #[error(
        "exact certificate: a removal from working set {working_set:?} without a pending addition"
    )]
    NoPendingAddition {
        /// Constraint indices of W.
        working_set: Vec<usize>,
    },
    /// clarabel failed on a piece's Chebyshev LP.
    #[error("exact certificate: the Chebyshev LP of a piece with {rows} rows failed")]
    Lp {
        /// Rows of the piece.
        rows: usize,
    },
}

/// How a piece's solve ends.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Optimal.
    Solved,
    /// The iteration limit was reached.
    MaxIterations,
    /// A dependent row with no blocking multiplier (the dual is unbounded).
    Infeasible,
}

/// A half-space a·p ≤ b of a piece, ‖a‖ = 1.
#[derive(Clone, Debug, PartialEq)]
pub struct HalfSpace {
    /// Unit normal a (NX).
    pub a: DVector<f64>,
    /// Offset b.
    pub b: f64,
}

/// One piece of the partition: a polyhedron in the box on which the solver's iteration
/// sequence from a cold start is one and the same.
#[derive(Clone, Debug, PartialEq)]
pub struct Piece {
    /// Its half-spaces besides the box (rows redundant over the box are dropped).
    pub rows: Vec<HalfSpace>,
    /// Iterations (working-set changes) of the solve.
    pub iterations: u32,
    /// Of those, removals (blocking steps and dependent-row steps).
    pub removals: u32,
    /// How the solve ends.
    pub outcome: Outcome,
    /// A point inside (NX) with its distance to the boundary (not necessarily the
    /// Chebyshev centre: see [`ExactCertificate::witness`] for the worst piece's).
    pub inner_point: DVector<f64>,
    /// Radius of a ball around `inner_point` inside the piece.
    pub inner_radius: f64,
}

impl Piece {
    /// Largest violation of the piece's rows at p (≤ 0 inside; the box not included).
    pub fn violation(&self, p: &DVector<f64>) -> f64 {
        self.rows
            .iter()
            .map(|h| h.a.dot(p) - h.b)
            .fold(f64::NEG_INFINITY, f64::max)
    }
}

/// Limits of [`certify_exact`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExactOptions {
    /// Wall-time limit, s: past it the search stops and the result is a lower bound.
    pub time_limit_s: f64,
    /// Keep every piece in [`ExactCertificate::pieces`] (for tests and small problems).
    pub keep_pieces: bool,
}

/// The result of [`certify_exact`].
#[derive(Clone, Debug, PartialEq)]
pub struct ExactCertificate {
    /// `true`: the whole box was partitioned and `worst` is the exact worst case;
    /// `false`: the time limit was hit and `worst` is only a lower bound.
    pub complete: bool,
    /// Worst iteration count over the pieces found.
    pub worst: u32,
    /// The worst piece's Chebyshev centre (NX): a parameter with `worst` iterations.
    pub witness: DVector<f64>,
    /// Its Chebyshev radius.
    pub witness_radius: f64,
    /// Outcome of the worst piece.
    pub worst_outcome: Outcome,
    /// Pieces (leaves of the search) found.
    pub pieces: usize,
    /// Of those, pieces ending `Solved`, `MaxIterations`, `Infeasible`.
    pub solved: usize,
    /// Pieces ending at the iteration limit.
    pub capped: usize,
    /// Pieces ending infeasible.
    pub infeasible: usize,
    /// Chebyshev LPs solved.
    pub lps: usize,
    /// Wall time, s.
    pub elapsed_s: f64,
    /// The box half-widths (NX) certified over.
    pub half_width: DVector<f64>,
    /// Every piece, when [`ExactOptions::keep_pieces`].
    pub pieces_kept: Vec<Piece>,
}

impl ExactCertificate {
    /// The kept piece containing p (the one with the smallest violation, at most 1e-9),
    /// if any.
    pub fn locate(&self, p: &DVector<f64>) -> Option<&Piece> {
        self.pieces_kept
            .iter()
            .map(|pc| (pc.violation(p), pc))
            .filter(|(v, _)| *v <= 1e-9)
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, pc)| pc)
    }

    /// One line for the report.
    pub fn summary(&self) -> String {
        let what = if self.complete {
            format!("exact worst case {} iterations", self.worst)
        } else {
            format!(
                "TIMED OUT: no certificate; worst found so far {} iterations (a lower bound only)",
                self.worst
            )
        };
        format!(
            "exact certificate (cold start, box ±{:?}): {what}; {} pieces ({} solved, {} at the limit, {} infeasible), {} LPs, {:.1} s; witness p = {:?} (Chebyshev radius {:.2e}, {:?})",
            self.half_width.as_slice(),
            self.pieces,
            self.solved,
            self.capped,
            self.infeasible,
            self.lps,
            self.elapsed_s,
            self.witness.as_slice(),
            self.witness_radius,
            self.worst_outcome
        )
    }
}

/// One working-set entry.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Entry {
    idx: usize,
    upper: bool,
    eq: bool,
}

/// What the search does next with a state.
#[derive(Clone, Debug)]
enum Phase {
    /// Compute λ* on W (after adding the pending constraint, if any) and decide.
    Iterate,
    /// λ = λ* is dual feasible: scan for the most violated constraint.
    Scan,
    /// The solve ends.
    Done(Outcome),
}

/// The solver's state on a piece, every multiplier an affine function of p stored as
/// (g; c), NX + 1 entries: g·p + c.
#[derive(Clone, Debug)]
struct State {
    w: Vec<Entry>,
    lam: Vec<DVector<f64>>,
    /// Constraint to add next (index, side, its multiplier).
    pending: Option<(usize, bool, DVector<f64>)>,
    /// The constraint whose addition is under way (partial steps), by index.
    partial: Option<usize>,
    iter: u32,
    removals: u32,
    phase: Phase,
}

/// A child of a decision: the affine rows (each ≤ 0 on the child) and its state.
struct Child {
    rows: Vec<DVector<f64>>,
    state: State,
}

/// The QP in least-distance form with affine right-hand sides, and the search.
struct Certifier {
    nx: usize,
    nz: usize,
    /// aₖ (NZ) of every constraint k < NZ + NC.
    rows: Vec<DVector<f64>>,
    /// aᵢ·aⱼ.
    gram: DMatrix<f64>,
    /// sₖ = sqrt(1/‖aₖ‖²) of every constraint, the weight being the solver's
    /// (`Workspace::set_row_weights`: bounds Σⱼ≥ᵢ (R⁻¹)ᵢⱼ², rows Σⱼ Mᵢⱼ², in that order;
    /// `f64::MAX` for a zero or non-finite norm), so that its comparison
    /// violᵢ²·wᵢ > violⱼ²·wⱼ of two violations > 0 is violᵢ·sᵢ > violⱼ·sⱼ, affine in p.
    scale: Vec<f64>,
    /// v(p) = R⁻ᵀ(F p + f₀) as NZ × (NX + 1).
    v_aff: DMatrix<f64>,
    /// aₖ·v(p), (NZ + NC) × (NX + 1).
    av: DMatrix<f64>,
    /// Finite upper and lower sides (affine) and equality flags.
    hi: Vec<Option<DVector<f64>>>,
    lo: Vec<Option<DVector<f64>>>,
    eq: Vec<bool>,
    settings: Settings<f64>,
    half_width: DVector<f64>,
    options: ExactOptions,
    started: Instant,
    timed_out: bool,
    lps: usize,
    /// The search's current rows (unit normals).
    region: Vec<HalfSpace>,
    best: Option<Piece>,
    counts: [usize; 3],
    kept: Vec<Piece>,
}

fn sign(upper: bool) -> f64 {
    if upper { 1.0 } else { -1.0 }
}

impl Certifier {
    fn new(qp: &CondensedQp, half_width: DVector<f64>, options: ExactOptions) -> Self {
        let (nx, nz, nc) = (qp.nx, qp.nz, qp.nc());
        let mut rows = Vec::with_capacity(nz + nc);
        for i in 0..nz {
            rows.push(qp.r_inv.row(i).transpose());
        }
        for i in 0..nc {
            rows.push(qp.m.row(i).transpose());
        }
        let ntot = rows.len();
        let weight = |nrm2: f64| {
            if nrm2 > 0.0 && nrm2.is_finite() {
                1.0 / nrm2
            } else {
                f64::MAX
            }
        };
        let scale = (0..ntot)
            .map(|k| {
                let a = &rows[k];
                // A bound's row of the upper-triangular R⁻¹ from its diagonal on.
                let from = if k < nz { k } else { 0 };
                let nrm2 = (from..nz).fold(0.0, |acc, j| acc + a[j] * a[j]);
                weight(nrm2).sqrt()
            })
            .collect();
        let gram = DMatrix::from_fn(ntot, ntot, |i, j| rows[i].dot(&rows[j]));
        let mut f_aff = DMatrix::zeros(nz, nx + 1);
        f_aff.view_mut((0, 0), (nz, nx)).copy_from(&qp.f);
        f_aff.set_column(nx, &qp.f0);
        let v_aff = qp.r_inv.transpose() * f_aff;
        let a_all = DMatrix::from_fn(ntot, nz, |k, j| rows[k][j]);
        let av = &a_all * &v_aff;
        let constant = |c: f64| {
            let mut g = DVector::zeros(nx + 1);
            g[nx] = c;
            g
        };
        let (mut hi, mut lo, mut eq) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..nz {
            let (l, u) = (qp.z_lower[i], qp.z_upper[i]);
            let lo_i = (l > -NO_BOUND).then(|| constant(l));
            let hi_i = (u < NO_BOUND).then(|| constant(u));
            eq.push(lo_i.is_some() && hi_i.is_some() && l == u);
            hi.push(hi_i);
            lo.push(lo_i);
        }
        for i in 0..nc {
            let mut g = DVector::zeros(nx + 1);
            for j in 0..nx {
                g[j] = qp.s[(i, j)];
            }
            g[nx] = qp.w0[i];
            let is_eq = i < qp.n_eq;
            lo.push(is_eq.then(|| g.clone()));
            hi.push((qp.w0[i] < NO_BOUND).then_some(g));
            eq.push(is_eq);
        }
        Certifier {
            nx,
            nz,
            rows,
            gram,
            scale,
            v_aff,
            av,
            hi,
            lo,
            eq,
            settings: Settings {
                inf_bound: NO_BOUND,
                max_iter: cap::host_iteration_limit(nz, nc),
                ..Settings::<f64>::new()
            },
            half_width,
            options,
            started: Instant::now(),
            timed_out: false,
            lps: 0,
            region: Vec::new(),
            best: None,
            counts: [0; 3],
            kept: Vec::new(),
        }
    }

    /// The signed right-hand side dₖ(p) of constraint `idx` on side `upper`.
    fn rhs(&self, idx: usize, upper: bool) -> Option<DVector<f64>> {
        let bound = if upper { &self.hi[idx] } else { &self.lo[idx] };
        let b = bound.as_ref()?;
        let av = self.av.row(idx).transpose();
        Some((b + av) * sign(upper))
    }

    /// The signed Gram matrix of W and its Cholesky factor.
    fn gram_w(
        &self,
        w: &[Entry],
    ) -> Result<nalgebra::Cholesky<f64, nalgebra::Dyn>, AscertainError> {
        let n = w.len();
        let g = DMatrix::from_fn(n, n, |i, j| {
            sign(w[i].upper) * sign(w[j].upper) * self.gram[(w[i].idx, w[j].idx)]
        });
        g.cholesky().ok_or_else(|| AscertainError::Gram {
            working_set: w.iter().map(|e| e.idx).collect(),
        })
    }

    /// Dependence coefficients c (A_Wᵀc = a, signed) of constraint (idx, upper) on W, if
    /// its pivot is ≤ `zero_tol`·‖a‖² (or W is full); `None` when it can be added.
    fn dependence(
        &self,
        w: &[Entry],
        idx: usize,
        upper: bool,
    ) -> Result<Option<DVector<f64>>, AscertainError> {
        let nrm = self.gram[(idx, idx)];
        if w.is_empty() {
            return Ok(None);
        }
        let g = DVector::from_fn(w.len(), |k, _| {
            sign(w[k].upper) * sign(upper) * self.gram[(w[k].idx, idx)]
        });
        let chol = self.gram_w(w)?;
        let c = chol.solve(&g);
        let piv = nrm - g.dot(&c);
        if w.len() >= self.nz || piv <= self.settings.zero_tol * nrm {
            Ok(Some(c))
        } else {
            Ok(None)
        }
    }

    /// λ*(p) = −(A_W A_Wᵀ)⁻¹ d_W(p), one affine function per entry.
    fn lam_star(&self, w: &[Entry]) -> Result<Vec<DVector<f64>>, AscertainError> {
        if w.is_empty() {
            return Ok(Vec::new());
        }
        let n = w.len();
        let mut d = DMatrix::zeros(n, self.nx + 1);
        for (k, e) in w.iter().enumerate() {
            if let Some(r) = self.rhs(e.idx, e.upper) {
                d.set_row(k, &(-r).transpose());
            }
        }
        let chol = self.gram_w(w)?;
        let x = chol.solve(&d);
        Ok((0..n).map(|k| x.row(k).transpose()).collect())
    }

    /// The cold working set: the equalities in index order, dependent ones skipped.
    fn cold_state(&self) -> Result<State, AscertainError> {
        let mut w: Vec<Entry> = Vec::new();
        for idx in 0..self.rows.len() {
            if self.eq[idx] && self.dependence(&w, idx, true)?.is_none() {
                w.push(Entry {
                    idx,
                    upper: true,
                    eq: true,
                });
            }
        }
        let lam = vec![DVector::zeros(self.nx + 1); w.len()];
        Ok(State {
            w,
            lam,
            pending: None,
            partial: None,
            iter: 0,
            removals: 0,
            phase: Phase::Iterate,
        })
    }

    /// THE model of the solver's decision rule (see the module docs): the children of
    /// `st` with the affine rows (≤ 0) that select each.
    fn decide(&self, st: &State) -> Result<Vec<Child>, AscertainError> {
        let mut st = st.clone();
        match st.phase {
            Phase::Done(_) => return Ok(Vec::new()),
            Phase::Scan => return Ok(self.scan(&st)),
            Phase::Iterate => {}
        }
        let max_iter = self.settings.max_iter;
        if let Some((idx, up, lam0)) = st.pending.take() {
            match self.dependence(&st.w, idx, up)? {
                None => {
                    st.w.push(Entry {
                        idx,
                        upper: up,
                        eq: self.eq[idx],
                    });
                    st.lam.push(lam0);
                    st.partial = Some(idx);
                }
                Some(c) => {
                    // Dependent-row step: block at the smallest λₖ/cₖ, cₖ > zero_tol.
                    if st.iter >= max_iter {
                        st.phase = Phase::Done(Outcome::MaxIterations);
                        return Ok(vec![Child {
                            rows: Vec::new(),
                            state: st,
                        }]);
                    }
                    let cands: Vec<usize> = (0..st.w.len())
                        .filter(|&k| !st.w[k].eq && c[k] > self.settings.zero_tol)
                        .collect();
                    if cands.is_empty() {
                        st.phase = Phase::Done(Outcome::Infeasible);
                        return Ok(vec![Child {
                            rows: Vec::new(),
                            state: st,
                        }]);
                    }
                    let mut out = Vec::new();
                    for &j in &cands {
                        let rows = cands
                            .iter()
                            .filter(|&&k| k != j)
                            .map(|&k| &st.lam[j] * c[k] - &st.lam[k] * c[j])
                            .collect();
                        let t = &st.lam[j] / c[j];
                        let mut ch = st.clone();
                        for k in 0..ch.w.len() {
                            ch.lam[k] -= &t * c[k];
                        }
                        ch.w.remove(j);
                        ch.lam.remove(j);
                        ch.pending = Some((idx, up, &lam0 + &t));
                        ch.iter += 1;
                        ch.removals += 1;
                        out.push(Child { rows, state: ch });
                    }
                    return Ok(out);
                }
            }
        }
        let lam_star = self.lam_star(&st.w)?;
        let ineq: Vec<usize> = (0..st.w.len()).filter(|&k| !st.w[k].eq).collect();
        let mut feasible = st.clone();
        feasible.lam = lam_star.clone();
        feasible.partial = None;
        feasible.phase = Phase::Scan;
        let Some(q) = st.partial else {
            if ineq.is_empty() {
                return Ok(vec![Child {
                    rows: Vec::new(),
                    state: feasible,
                }]);
            }
            return Err(AscertainError::NoPendingAddition {
                working_set: st.w.iter().map(|e| e.idx).collect(),
            });
        };
        let working_set = || st.w.iter().map(|e| e.idx).collect::<Vec<_>>();
        let Some(pq) = st.w.iter().position(|e| e.idx == q) else {
            return Err(AscertainError::NoPendingAddition {
                working_set: working_set(),
            });
        };
        // D = λ − λ* = t(p)·(r, −1): rₖ = −Dₖ/D_q, checked constant.
        let diff: Vec<DVector<f64>> = st.lam.iter().zip(&lam_star).map(|(l, s)| l - s).collect();
        let dq = &diff[pq];
        let dq2 = dq.dot(dq);
        let mut r = DVector::zeros(st.w.len());
        for (k, dk) in diff.iter().enumerate() {
            let rk = -dk.dot(dq) / dq2;
            let scale = dk.amax().max(dq.amax());
            let residual = (dk + dq * rk).amax() / scale;
            if scale > 0.0 && residual > PROPORTIONAL_TOL {
                return Err(AscertainError::NotProportional {
                    working_set: working_set(),
                    residual,
                });
            }
            r[k] = rk;
        }
        let r_zero = DIRECTION_ZERO * r.amax();
        // Common to every child: t(p) ≥ 0, i.e. D_q ≤ 0.
        let mut rows = vec![dq.clone()];
        rows.extend(ineq.iter().map(|&k| -&lam_star[k]));
        let mut out = vec![Child {
            rows,
            state: feasible,
        }];
        let cands: Vec<usize> = ineq
            .iter()
            .copied()
            .filter(|&k| k != pq && r[k] > r_zero)
            .collect();
        for &j in &cands {
            let mut rows = vec![dq.clone(), lam_star[j].clone()];
            rows.extend(
                cands
                    .iter()
                    .filter(|&&k| k != j)
                    .map(|&k| &st.lam[j] * r[k] - &st.lam[k] * r[j]),
            );
            let mut ch = st.clone();
            if st.iter >= max_iter {
                ch.phase = Phase::Done(Outcome::MaxIterations);
            } else {
                let step = &st.lam[j] / r[j];
                for k in 0..ch.w.len() {
                    ch.lam[k] -= &step * r[k];
                }
                ch.w.remove(j);
                ch.lam.remove(j);
                ch.iter += 1;
                ch.removals += 1;
            }
            out.push(Child { rows, state: ch });
        }
        Ok(out)
    }

    /// The dual feasible point: solved, or add the most violated constraint outside W.
    fn scan(&self, st: &State) -> Vec<Child> {
        let nx = self.nx;
        // y = u − v with u = −A_Wᵀλ*, NZ × (NX + 1).
        let mut y = -&self.v_aff;
        for (e, l) in st.w.iter().zip(&st.lam) {
            y -= &self.rows[e.idx] * (l.transpose() * sign(e.upper));
        }
        let tol = self.settings.primal_tol;
        let in_w = |idx: usize| st.w.iter().any(|e| e.idx == idx);
        // Candidates in the solver's scan order, with their violation (affine).
        let mut cands: Vec<(usize, bool, DVector<f64>)> = Vec::new();
        for idx in 0..self.rows.len() {
            if in_w(idx) {
                continue;
            }
            let value = (self.rows[idx].transpose() * &y).transpose();
            if let Some(h) = &self.hi[idx] {
                cands.push((idx, true, &value - h));
            }
            if let Some(l) = &self.lo[idx] {
                cands.push((idx, false, l - &value));
            }
        }
        // Never violated anywhere in the box: neither a branch nor a row.
        cands.retain(|(_, _, v)| self.box_max(v) > tol);
        let shift = |v: &DVector<f64>, by: f64| {
            let mut v = v.clone();
            v[nx] += by;
            v
        };
        let mut solved = st.clone();
        solved.phase = Phase::Done(Outcome::Solved);
        let mut out = vec![Child {
            rows: cands.iter().map(|(_, _, v)| shift(v, -tol)).collect(),
            state: solved,
        }];
        for (c, (idx, up, viol)) in cands.iter().enumerate() {
            let s_c = self.scale[*idx];
            let scaled_c = viol * s_c;
            // c is chosen where viol_c > tol and, for every other k, viol_k ≤ tol or
            // s_k viol_k ≤ s_c viol_c. With s_k ≤ s_c the first implies the second (both
            // ≤ 0 when viol_k ≤ tol < viol_c), so one row; with s_k > s_c the two sides
            // are a split: the second, or else the slab s_c viol_c / s_k < viol_k ≤ tol.
            let mut alternatives: Vec<Vec<DVector<f64>>> = vec![vec![shift(&-viol, tol)]];
            for (k, (idx_k, _, v)) in cands.iter().enumerate() {
                if k == c {
                    continue;
                }
                let s_k = self.scale[*idx_k];
                let row = v * s_k - &scaled_c;
                if s_k > s_c && self.slab_may_hold_a_piece(v, tol * (1.0 - s_c / s_k)) {
                    let mut other = alternatives.clone();
                    for a in &mut other {
                        a.push(shift(v, -tol));
                        a.push(-&row);
                    }
                    for a in &mut alternatives {
                        a.push(row.clone());
                    }
                    alternatives.extend(other);
                } else {
                    for a in &mut alternatives {
                        a.push(row.clone());
                    }
                }
            }
            let mut ch = st.clone();
            if st.iter >= self.settings.max_iter {
                ch.phase = Phase::Done(Outcome::MaxIterations);
            } else {
                ch.pending = Some((*idx, *up, DVector::zeros(nx + 1)));
                ch.iter += 1;
                ch.phase = Phase::Iterate;
            }
            out.extend(alternatives.into_iter().map(|rows| Child {
                rows,
                state: ch.clone(),
            }));
        }
        out
    }

    /// Whether the slab of p where the affine g·p + c lies in an interval of `width`
    /// could hold a ball of radius [`MIN_RADIUS`] (a piece kept); a constant g never.
    fn slab_may_hold_a_piece(&self, g: &DVector<f64>, width: f64) -> bool {
        let slope = g.rows(0, self.nx).norm();
        slope > 0.0 && width / slope >= 2.0 * MIN_RADIUS
    }

    /// max over the box of g·p + c.
    fn box_max(&self, g: &DVector<f64>) -> f64 {
        let nx = self.nx;
        g[nx]
            + (0..nx)
                .map(|i| g[i].abs() * self.half_width[i])
                .sum::<f64>()
    }

    /// The affine row g·p + c ≤ 0 as a unit half-space: `Ok(None)` if it holds on the
    /// whole box, `Err(())` if it holds nowhere (constant and positive).
    fn half_space(&self, g: &DVector<f64>) -> Result<Option<HalfSpace>, ()> {
        let nx = self.nx;
        let a = g.rows(0, nx).into_owned();
        let b = -g[nx];
        let n = a.norm();
        if n <= ZERO_NORMAL * (1.0 + b.abs()) {
            return if b >= 0.0 { Ok(None) } else { Err(()) };
        }
        if self.box_max(g) <= 0.0 {
            return Ok(None);
        }
        Ok(Some(HalfSpace { a: a / n, b: b / n }))
    }

    /// Chebyshev ball of the current region (LP).
    fn chebyshev(&mut self) -> Result<(DVector<f64>, f64), AscertainError> {
        self.lps += 1;
        let k = self.region.len();
        let a = DMatrix::from_fn(k, self.nx, |i, j| self.region[i].a[j]);
        let b = DVector::from_fn(k, |i, _| self.region[i].b);
        explicit::chebyshev(&a, &b, None, &self.half_width).ok_or(AscertainError::Lp { rows: k })
    }

    fn over_time(&mut self) -> bool {
        if !self.timed_out && self.started.elapsed().as_secs_f64() > self.options.time_limit_s {
            self.timed_out = true;
        }
        self.timed_out
    }

    /// Depth-first search below `st` on the current region, whose ball (centre, radius)
    /// is inside it.
    fn explore(
        &mut self,
        st: &State,
        centre: &DVector<f64>,
        radius: f64,
    ) -> Result<(), AscertainError> {
        if self.over_time() {
            return Ok(());
        }
        let children = self.decide(st)?;
        for ch in children {
            let mut new_rows = Vec::with_capacity(ch.rows.len());
            let mut empty = false;
            for g in &ch.rows {
                match self.half_space(g) {
                    Ok(Some(h)) => new_rows.push(h),
                    Ok(None) => {}
                    Err(()) => {
                        empty = true;
                        break;
                    }
                }
            }
            if empty {
                continue;
            }
            // The parent's ball shrunk to the new rows, or the child's own Chebyshev ball.
            let inner = new_rows
                .iter()
                .map(|h| h.b - h.a.dot(centre))
                .fold(radius, f64::min);
            let mark = self.region.len();
            self.region.extend(new_rows);
            let ball = if inner >= MIN_RADIUS {
                Some((centre.clone(), inner))
            } else {
                let (c, r) = self.chebyshev()?;
                (r >= MIN_RADIUS).then_some((c, r))
            };
            if let Some((c, r)) = ball {
                match ch.state.phase {
                    Phase::Done(outcome) => self.leaf(&ch.state, outcome, c, r),
                    _ => self.explore(&ch.state, &c, r)?,
                }
            }
            self.region.truncate(mark);
            if self.timed_out {
                break;
            }
        }
        Ok(())
    }

    fn leaf(&mut self, st: &State, outcome: Outcome, centre: DVector<f64>, radius: f64) {
        self.counts[match outcome {
            Outcome::Solved => 0,
            Outcome::MaxIterations => 1,
            Outcome::Infeasible => 2,
        }] += 1;
        let better = self.best.as_ref().is_none_or(|b| st.iter > b.iterations);
        if better || self.options.keep_pieces {
            let piece = Piece {
                rows: self.region.clone(),
                iterations: st.iter,
                removals: st.removals,
                outcome,
                inner_point: centre,
                inner_radius: radius,
            };
            if better {
                self.best = Some(piece.clone());
            }
            if self.options.keep_pieces {
                self.kept.push(piece);
            }
        }
    }
}

/// The exact worst-case iteration count of the embedded solver from a cold start over
/// the box |pᵢ| ≤ `half_width`ᵢ (see the module docs).
pub fn certify_exact(
    qp: &CondensedQp,
    half_width: &DVector<f64>,
    options: ExactOptions,
) -> Result<ExactCertificate, AscertainError> {
    let mut c = Certifier::new(qp, half_width.clone(), options);
    let st = c.cold_state()?;
    let centre = DVector::zeros(qp.nx);
    let radius = half_width.min();
    c.explore(&st, &centre, radius)?;
    let Some(best) = c.best.clone() else {
        return Err(AscertainError::Lp { rows: 0 });
    };
    // The worst piece's Chebyshev centre.
    c.region = best.rows.clone();
    let (witness, witness_radius) = match c.chebyshev()? {
        (x, r) if r >= best.inner_radius => (x, r),
        _ => (best.inner_point.clone(), best.inner_radius),
    };
    Ok(ExactCertificate {
        complete: !c.timed_out,
        worst: best.iterations,
        witness,
        witness_radius,
        worst_outcome: best.outcome,
        pieces: c.counts.iter().sum(),
        solved: c.counts[0],
        capped: c.counts[1],
        infeasible: c.counts[2],
        lps: c.lps,
        elapsed_s: c.started.elapsed().as_secs_f64(),
        half_width: half_width.clone(),
        pieces_kept: c.kept,
    })
}
