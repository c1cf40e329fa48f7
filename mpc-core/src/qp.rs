//! Dense dual active-set QP solver (DAQP family), `no_std`, no allocation, no panics.
//!
//! # Problem
//!
//! ```text
//! minimise    ½ zᵀ H z + fᵀ z                       z ∈ ℝᴺ
//! subject to  lbᵢ ≤ zᵢ ≤ ubᵢ        i = 0 … N−1     (simple bounds)
//!             gᵢ z = wᵢ             i < n_eq        (equality rows of G)
//!             gᵢ z ≤ wᵢ             n_eq ≤ i < M    (inequality rows of G)
//! ```
//!
//! with H = RᵀR symmetric positive definite and constant. The generator supplies R⁻¹ and
//! M = G R⁻¹ (see [`QpData`]); everything else is an online input of [`solve`].
//!
//! # Algorithm
//!
//! With v = R⁻ᵀ f and u = R z + v the problem becomes the least-distance problem
//!
//! ```text
//! minimise ½‖u‖²  subject to  aₖ u ≤ dₖ,   aₖ = row k of R⁻¹ (bounds) or of M (rows),
//! ```
//!
//! which is solved by the dual active-set method of Arnström, Bemporad and Axehill
//! ("A dual active-set solver for embedded quadratic programming using recursive LDLᵀ
//! updates", IEEE TAC 2022). The working set W holds signed constraint rows; the Gram
//! matrix A_W A_Wᵀ is kept as a unit-lower-triangular LDLᵀ factorisation that is updated
//! (never recomputed) when a constraint is added (one forward substitution) or removed (a
//! square-root-free rank-one update). No square root is needed anywhere.
//!
//! Each iteration solves A_W A_Wᵀ λ* = −d_W.
//! * If λ* ≥ 0 on the inequalities of W, the primal point u = −A_Wᵀ λ* is formed and the
//!   constraint outside W of largest normalised violation (violation / ‖aₖ‖, the distance
//!   of u to it, as DAQP) is added (or, if none is violated by more than
//!   [`Settings::primal_tol`], the problem is solved). With a Gram table the values come
//!   from λ* directly and u is formed only where it is read (`LaggingPrimal`: the final
//!   check, the Farkas test, the cap), bit for bit the same u.
//! * A warm start with more than half of its inequality entries of the wrong sign
//!   (λ* < 0) at the new data is refused: the solve starts cold (see `docs/design.md`,
//!   "The iteration count").
//! * Otherwise λ moves from its current (dual feasible) value towards λ* until the first
//!   inequality multiplier hits zero, and that constraint leaves W.
//! * If the constraint being added is linearly dependent on W (zero LDLᵀ pivot, relative
//!   to its squared norm, below [`Settings::zero_tol`]), its dependence coefficients c
//!   (A_W ᵀ c = a_new, one back substitution) give a dual ray along which u is constant and
//!   the dual objective decreases; λ moves along it until an inequality multiplier hits
//!   zero, that constraint leaves W and the new one enters. If no multiplier blocks the
//!   ray, the dual is unbounded and the problem is [`Status::Infeasible`] — but only if
//!   the ray passes a Farkas-certificate test (see `infeasibility_certified`: inequality
//!   multipliers of the right sign, and the combination of rows it implies vanishing to
//!   well below the inconsistency it proves, on the iterate's scale). On
//!   ill-conditioned data a "dependent" row often is not; it is then added on its small
//!   positive pivot instead.
//!
//! The reported solution is the exact equality-constrained minimiser on the final
//! working set (plus one step of iterative refinement on the multipliers, skipped when the
//! working set's residual is already at rounding level), not an approximate iterate.
//!
//! # Verified statuses
//!
//! A wrong status is worse than a slow one. [`Status::Solved`] is returned only for a z
//! at which every constraint, those in W included, is known to hold to `primal_tol`:
//! * when the scan outside W finds nothing violated and the working set's residual is
//!   already at rounding level, the final refinement is skipped and W itself is checked
//!   at z (n dot products): the whole point is then verified at no extra cost (the common
//!   case; the scan outside W ran at this very u). With a Gram table and a [`RowProof`]
//!   in the setup ([`solve_with_setup`], the generated controllers), a row outside W whose
//!   Gram value clears its bound by more than a rounding bound δᵢ is taken as proven
//!   (mᵢ·(u − v) ≤ wᵢ + `primal_tol` in exact arithmetic on the stored u, v, *given* a
//!   table and setup consistent with the rows to rounding), and only the others are
//!   evaluated from their rows (`Workspace::rows_proven_by_gram` states δᵢ); a branch-free
//!   test of every candidate (`Workspace::nothing_violated`) settles the common outcome,
//!   nothing violated, before the full choice, which decides otherwise;
//! * otherwise the refined z is checked against every constraint, with the rounding bound
//!   of evaluating it (N·ε·Σ|aᵢⱼyⱼ|, which matters for f32) added to `primal_tol`; if one
//!   fails (the recursively updated factors have drifted, as on cond(H) ≳ 1e8), the final
//!   working set is refactorised from scratch and the iteration continues once; if the
//!   check fails again the status is [`Status::NumericalError`].
//!
//! [`Status::Infeasible`] requires the certificate above. A cycle (the same constraint
//! re-added three times without the dual objective ½‖u‖² = −½λ*ᵀd_W growing, as rounding
//! makes two nearly dependent rows swap forever) ends the solve early with
//! `NumericalError` instead of running to the cap. On the Maros–Meszaros problems with n ≤ 100 with singular P,
//! regularised to cond(H) = 1e6 … 1e12 (`tests/tests/maros_meszaros.rs`), no status is
//! wrong; all are `Solved` up to 1e7 but one (QSHARE2B, `NumericalError`), which is why
//! the generator rejects cond(H) > 1e7.
//!
//! # Semidefinite Hessians
//!
//! [`solve_proximal`] solves a QP whose P is only positive semidefinite by proximal-point
//! iterations on H = P + εI (as DAQP does); the suite's 15 problems with singular P go
//! through it.
//!
//! Equalities (rows i < n_eq, and bounds with lbᵢ = ubᵢ) have free-sign multipliers and
//! never leave W. Bounds are handled natively: bound i is the row i of R⁻¹ in the
//! transformed space, so no storage beyond R⁻¹ is needed.
//!
//! # Constraint numbering
//!
//! Constraint index k < N is the simple bound on zₖ; index N + i is row i of G (and M).
//! A bound or row may be active at its upper side (`upper = true`: zₖ ≤ ubₖ, gᵢ z ≤ wᵢ)
//! or at its lower side (`upper = false`: zₖ ≥ lbₖ, or −gᵢ z ≤ −wᵢ for an equality row,
//! which may enter the working set from either side).
//!
//! # Infinite bounds
//!
//! All inputs must be finite (NaN or ±∞ give [`Status::InvalidInput`]). A missing bound is
//! expressed by a large finite sentinel: any lbᵢ ≤ −`inf_bound`, ubᵢ ≥ `inf_bound`, or
//! inequality wᵢ ≥ `inf_bound` (default 10³⁰, see [`Settings::inf_bound`]; so ±`T::MAX`
//! works) disables that side. A sentinel on the impossible side (lbᵢ ≥ `inf_bound`,
//! ubᵢ ≤ −`inf_bound`, inequality wᵢ ≤ −`inf_bound`, or |wᵢ| ≥ `inf_bound` for an equality)
//! is [`Status::InvalidInput`], as is lbᵢ > ubᵢ.

// Dense linear algebra on fixed-size arrays reads clearer with explicit indices; every
// such loop runs over a range ending at `N` (breaking at the working-set size n ≤ N), so
// the indexing is provably in range (checked with a panic-free link probe at -O1/2/3/s/z).
#![allow(clippy::needless_range_loop)]

use core::fmt;
use core::ops::{Add, AddAssign, Div, Mul, Neg, Sub, SubAssign};

// ---------------------------------------------------------------------------------------
// Scalar type
// ---------------------------------------------------------------------------------------

/// The floating-point scalar the solver works in (implemented for `f32` and `f64`).
///
/// Only `core` operations are used: no square root, no fused multiply-add.
pub trait Real:
    Copy
    + PartialOrd
    + fmt::Debug
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
{
    /// 0.
    const ZERO: Self;
    /// 1.
    const ONE: Self;
    /// ½.
    const HALF: Self;
    /// Machine epsilon (distance from 1 to the next representable number).
    const EPS: Self;
    /// Largest finite value.
    const MAX: Self;
    /// Quiet NaN.
    const NAN: Self;
    /// Default [`Settings::primal_tol`] for this type.
    const DEFAULT_PRIMAL_TOL: Self;
    /// Default [`Settings::dual_tol`] for this type.
    const DEFAULT_DUAL_TOL: Self;
    /// Default [`Settings::zero_tol`] for this type.
    const DEFAULT_ZERO_TOL: Self;
    /// Default [`Settings::inf_bound`] for this type.
    const DEFAULT_INF_BOUND: Self;
    /// Absolute value.
    fn abs(self) -> Self;
    /// `true` unless NaN or ±∞.
    fn is_finite(self) -> bool;
    /// The larger of the two (the non-NaN one if one is NaN).
    fn max(self, other: Self) -> Self;
    /// The smaller of the two (the non-NaN one if one is NaN).
    fn min(self, other: Self) -> Self;
    /// Conversion from `f64` (rounding for `f32`).
    fn from_f64(x: f64) -> Self;
    /// Conversion to `f64` (exact).
    fn to_f64(self) -> f64;
    /// Truncating conversion to `usize` (saturating; NaN gives 0), without passing through `f64`.
    fn to_usize(self) -> usize;
    /// Conversion from `usize` (rounding), without passing through `f64`.
    fn from_usize(n: usize) -> Self;
}

impl Real for f64 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    const HALF: Self = 0.5;
    const EPS: Self = f64::EPSILON;
    const MAX: Self = f64::MAX;
    const NAN: Self = f64::NAN;
    const DEFAULT_PRIMAL_TOL: Self = 1e-9;
    const DEFAULT_DUAL_TOL: Self = 1e-12;
    const DEFAULT_ZERO_TOL: Self = 1e-11;
    const DEFAULT_INF_BOUND: Self = 1e30;
    #[inline]
    fn abs(self) -> Self {
        f64::abs(self)
    }
    #[inline]
    fn is_finite(self) -> bool {
        f64::is_finite(self)
    }
    #[inline]
    fn max(self, other: Self) -> Self {
        f64::max(self, other)
    }
    #[inline]
    fn min(self, other: Self) -> Self {
        f64::min(self, other)
    }
    #[inline]
    fn from_f64(x: f64) -> Self {
        x
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self
    }
    #[inline]
    fn to_usize(self) -> usize {
        self as usize
    }
    #[inline]
    fn from_usize(n: usize) -> Self {
        n as f64
    }
}

impl Real for f32 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    const HALF: Self = 0.5;
    const EPS: Self = f32::EPSILON;
    const MAX: Self = f32::MAX;
    const NAN: Self = f32::NAN;
    const DEFAULT_PRIMAL_TOL: Self = 1e-5;
    const DEFAULT_DUAL_TOL: Self = 1e-6;
    const DEFAULT_ZERO_TOL: Self = 1e-5;
    const DEFAULT_INF_BOUND: Self = 1e30;
    #[inline]
    fn abs(self) -> Self {
        f32::abs(self)
    }
    #[inline]
    fn is_finite(self) -> bool {
        f32::is_finite(self)
    }
    #[inline]
    fn max(self, other: Self) -> Self {
        f32::max(self, other)
    }
    #[inline]
    fn min(self, other: Self) -> Self {
        f32::min(self, other)
    }
    #[inline]
    fn from_f64(x: f64) -> Self {
        x as f32
    }
    #[inline]
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    #[inline]
    fn to_usize(self) -> usize {
        self as usize
    }
    #[inline]
    fn from_usize(n: usize) -> Self {
        n as f32
    }
}

// ---------------------------------------------------------------------------------------
// Public types
// ---------------------------------------------------------------------------------------

/// Offline (constant) problem data, precomputed by the generator.
///
/// Matrices are row-major: `r_inv[i][j]` = (R⁻¹)ᵢⱼ, `m[i][j]` = Mᵢⱼ.
#[derive(Clone, Copy, Debug)]
pub struct QpData<'a, T, const N: usize, const M: usize> {
    /// R⁻¹, N × N: inverse of the upper-triangular Cholesky factor R of the Hessian,
    /// H = RᵀR (so R⁻¹ is upper triangular). Row i is the bound zᵢ in the transformed
    /// space u = R z + R⁻ᵀ f. It must be upper triangular: the entries below the diagonal
    /// are never read (z = R⁻¹y, v = R⁻ᵀf and the bound rows skip them).
    pub r_inv: &'a [[T; N]; N],
    /// M = G R⁻¹, M × N: the general constraint rows in the transformed space.
    pub m: &'a [[T; N]; M],
    /// n_eq ≤ M: the first `n_eq` rows of G are equalities gᵢ z = wᵢ, the rest gᵢ z ≤ wᵢ.
    pub n_eq: usize,
    /// Optional Gram table of all constraint rows in the transformed space,
    /// G_all = A Aᵀ, A = [R⁻¹; M] ((N + M) × N: index k < N the bound rows, N + i the rows
    /// of M), dimensionless like A, stored whole and row-major (entry (k, j) at
    /// k(N + M) + j, so that the row of a working-set member is contiguous): length
    /// (N + M)² ([`gram_len`]), (N + M)² · size_of::<T>() bytes of flash.
    ///
    /// With it, the scan for the most violated constraint at each iteration costs
    /// (N + M)·|W| multiply-adds (the constraint values are affine in the multipliers:
    /// A(u − v) = −G_all[:, W] σλ* − A v, with A v formed once per solve) instead of
    /// M·N + N²/2, and a row entering W finds its products with W in the table. The
    /// verification behind [`Status::Solved`] is unchanged: the final point is scanned
    /// from the rows themselves. `None`: every product is formed from the rows. A table of
    /// another length gives [`Status::InvalidInput`].
    pub gram: Option<&'a [T]>,
    /// Mirrored pairs among the last rows of G, which the Gram scan forms from their
    /// partners instead of from the table ([`Mirror`]); [`Mirror::NONE`] for none.
    pub mirror: Mirror<T>,
}

/// Mirrored row pairs of G (see [`QpData::mirror`]): with P = `pairs`, the rows
/// M − P + k (k < P) are gₘ₋ₚ₊ₖ = −gₘ₋₂ₚ₊ₖ + κ e_j, κ = `coef`, j = `var`, so that
/// gₘ₋ₚ₊ₖ z = κ zⱼ − gₘ₋₂ₚ₊ₖ z. The soft pairs −δ − s ≤ θ ≤ δ + s, written as
/// θ − s ≤ δ and −θ − s ≤ δ with one shared slack s = zⱼ, are such pairs with κ = −2.
///
/// The declaration only guides the iteration: the Gram scan at each iteration forms the
/// values of the last P rows as κ zⱼ − gₘ₋₂ₚ₊ₖ z from the values it forms from the
/// table (M − P rows instead of M), and the most violated constraint is chosen on those.
/// The check behind [`Status::Solved`] forms the Gram values of every row from the
/// table, so a false declaration can cost iterations, never a wrong status. The pairs
/// must be inequalities (2P ≤ M − `n_eq`), j < N and κ finite, and they need the Gram
/// table; otherwise the solve is [`Status::InvalidInput`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mirror<T> {
    /// P, the number of pairs (0: none).
    pub pairs: usize,
    /// j, the variable of the pairs' shared term (a slack; 0 when `pairs` is 0).
    pub var: usize,
    /// κ, its coefficient in gₘ₋ₚ₊ₖ + gₘ₋₂ₚ₊ₖ = κ e_j (dimensionless; −2 for a shared
    /// slack with coefficient −1 in both rows).
    pub coef: T,
}

impl<T: Real> Mirror<T> {
    /// No mirrored rows: every row is formed from the table.
    pub const NONE: Self = Self {
        pairs: 0,
        var: 0,
        coef: T::ZERO,
    };

    /// Whether the declaration fits N variables, M rows of which `n_eq` equalities, and
    /// the table's presence `has_gram` (see [`Mirror`]).
    fn fits(&self, n: usize, m: usize, n_eq: usize, has_gram: bool) -> bool {
        self.pairs == 0
            || (has_gram
                && self.pairs.saturating_mul(2) <= m.saturating_sub(n_eq)
                && self.var < n
                && self.coef.is_finite())
    }
}

/// Length of the [`QpData::gram`] table for `n` bounds and `m` rows: (n + m)²
/// (saturating).
pub const fn gram_len(n: usize, m: usize) -> usize {
    let k = n.saturating_add(m);
    k.saturating_mul(k)
}

/// Fill `out` with the Gram table of [`QpData::gram`] for the bound rows `r_inv`
/// (upper triangular) and the rows `m`, formed in `T` arithmetic. `false` (and `out`
/// untouched) unless `out.len()` is [`gram_len`]`(N, M)`. For hosts and tests; the
/// generator emits the table it forms in f64 from the emitted (rounded) rows.
pub fn gram_table<T: Real, const N: usize, const M: usize>(
    r_inv: &[[T; N]; N],
    m: &[[T; N]; M],
    out: &mut [T],
) -> bool {
    if out.len() != gram_len(N, M) {
        return false;
    }
    let row = |k: usize| {
        if k < N {
            r_inv.get(k).map(|r| (r, k))
        } else {
            m.get(k - N).map(|r| (r, 0))
        }
    };
    let mut at = 0usize;
    for k in 0..N.saturating_add(M) {
        let Some((a, sa)) = row(k) else { return false };
        for j in 0..N.saturating_add(M) {
            let Some((b, sb)) = row(j) else { return false };
            if let Some(o) = out.get_mut(at) {
                *o = dot_from(a, b, sa.max(sb));
            }
            at += 1;
        }
    }
    true
}

/// Entry (k, j) of the table (see [`QpData::gram`]) of N + M = `width` constraints; NaN
/// (caught as a numerical error) if outside it.
#[inline]
fn gram_at<T: Real>(g: &[T], width: usize, k: usize, j: usize) -> T {
    g.get(k.saturating_mul(width).saturating_add(j))
        .copied()
        .unwrap_or(T::NAN)
}

impl<'a, T: Real, const N: usize, const M: usize> QpData<'a, T, N, M> {
    /// Row `idx` in the transformed space: row idx of R⁻¹ (a bound, idx < N) or of M.
    fn row(&self, idx: usize) -> Option<&'a [T; N]> {
        if idx < N {
            self.r_inv.get(idx)
        } else {
            self.m.get(idx - N)
        }
    }
}

/// The first possibly nonzero entry of constraint row `idx`: a bound row of the upper
/// triangular R⁻¹ starts at its diagonal, a row of M at 0.
#[inline]
fn row_start<const N: usize>(idx: usize) -> usize {
    if idx < N { idx } else { 0 }
}

/// Solver tolerances and limits. `Settings::<f64>::default()` (or the `const`
/// [`Settings::new`]) gives values scaled to the type.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings<T> {
    /// Primal feasibility tolerance, absolute, in the units of the constraint (z for a
    /// bound, w for a row): a constraint violated by at most this is accepted.
    /// Default 1e-9 (f64), 1e-5 (f32).
    pub primal_tol: T,
    /// Dual feasibility tolerance: inequality multipliers ≥ −`dual_tol` are accepted.
    /// Default 1e-12 (f64), 1e-6 (f32).
    pub dual_tol: T,
    /// Relative zero-pivot tolerance: a constraint a is linearly dependent on the working
    /// set when its LDLᵀ pivot is ≤ `zero_tol`·‖a‖²; also the threshold above which a
    /// dependence coefficient counts as positive. Default 1e-11 (f64), 1e-5 (f32).
    pub zero_tol: T,
    /// Magnitude from which a bound or right-hand side counts as infinite (absent).
    /// Default 1e30 (both types), so `±T::MAX` also means "no bound".
    pub inf_bound: T,
    /// Hard cap on the number of working-set changes per solve. Default 1000.
    pub max_iter: u32,
}

impl<T: Real> Settings<T> {
    /// The default settings for `T`, usable in `const`/`static` context.
    pub const fn new() -> Self {
        Self {
            primal_tol: T::DEFAULT_PRIMAL_TOL,
            dual_tol: T::DEFAULT_DUAL_TOL,
            zero_tol: T::DEFAULT_ZERO_TOL,
            inf_bound: T::DEFAULT_INF_BOUND,
            max_iter: 1000,
        }
    }

    fn is_valid(&self) -> bool {
        let pos = |x: T| x.is_finite() && x >= T::ZERO;
        pos(self.primal_tol) && pos(self.dual_tol) && pos(self.zero_tol) && pos(self.inf_bound)
    }
}

impl<T: Real> Default for Settings<T> {
    fn default() -> Self {
        Self::new()
    }
}

/// Outcome of a solve.
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// Optimal: z (in the workspace) is the exact minimiser on the final working set,
    /// checked feasible on every constraint (W included) after the last step to
    /// `primal_tol` plus the rounding bound of evaluating that constraint
    /// (N·ε·(Σ|aᵢⱼzⱼ| + |bᵢ|)), multipliers dual feasible to `dual_tol`, all finite.
    Solved = 0,
    /// The `max_iter` cap on working-set changes was reached. z holds the last primal
    /// candidate computed (or the previous z if none was): finite, but possibly infeasible
    /// and suboptimal. The working set is kept, so the next solve continues from it.
    MaxIterations = 1,
    /// The constraints are contradictory: the dual is unbounded along a ray that was checked
    /// to be a Farkas certificate. z is zeroed and the warm start is cleared.
    Infeasible = 2,
    /// A non-finite value appeared during the iteration (e.g. bad data in [`QpData`]), even
    /// after a retry from a cold start; or the final point failed the feasibility check
    /// behind `Solved` even after refactorising the working set (too ill-conditioned data);
    /// or the iteration cycled without progress (see the module docs);
    /// or a linearly dependent constraint without an infeasibility certificate could not
    /// be added. z is zeroed and the warm start is cleared.
    NumericalError = 3,
    /// An input was rejected before solving: non-finite f, w, lb or ub, lbᵢ > ubᵢ, a
    /// sentinel on an impossible side, `n_eq > M`, or invalid settings. Nothing in the
    /// workspace (z, warm start) was touched.
    InvalidInput = 4,
}

impl Status {
    /// `true` for [`Status::Solved`].
    pub const fn is_solved(self) -> bool {
        matches!(self, Status::Solved)
    }

    /// Short lower-case name, e.g. `"solved"`.
    pub const fn as_str(self) -> &'static str {
        match self {
            Status::Solved => "solved",
            Status::MaxIterations => "iteration limit reached",
            Status::Infeasible => "infeasible",
            Status::NumericalError => "numerical error",
            Status::InvalidInput => "invalid input",
        }
    }
}

impl fmt::Display for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// What [`solve`] returns; the primal solution itself is [`Workspace::z`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolveInfo<T> {
    /// Outcome.
    pub status: Status,
    /// Number of working-set changes (additions plus removals) made in this solve; the
    /// reconstruction of the warm-start working set is not counted.
    pub iterations: u32,
    /// ½ zᵀHz + fᵀz at the solution if `status` is `Solved`, otherwise 0.
    pub objective: T,
}

/// One member of the final working set (see [`Workspace::active`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ActiveConstraint<T> {
    /// Constraint index: k < N is the bound on zₖ, N + i is row i of G.
    pub index: usize,
    /// `true`: upper side (zₖ ≤ ubₖ, gᵢ z ≤ wᵢ, or an equality); `false`: zₖ ≥ lbₖ.
    pub upper: bool,
    /// Lagrange multiplier (≥ 0 for inequalities, any sign for equalities) of the
    /// constraint written as aᵢ z ≤ bᵢ (the lower side as −zₖ ≤ −lbₖ).
    pub multiplier: T,
}

/// Caller-owned solver state: working set, LDLᵀ factors, iterates and the solution.
///
/// Create it once (`const fn new`, so it may live in a `static` or a controller struct)
/// and pass it to every [`solve`]; it carries the warm start between solves.
#[derive(Clone, Debug)]
pub struct Workspace<T, const N: usize, const M: usize> {
    /// Size of the working set, n ≤ N.
    n: usize,
    /// Constraint index of each working-set entry.
    act: [usize; N],
    /// Side of each entry.
    upper: [bool; N],
    /// Whether each entry is an equality (free multiplier, never removed).
    eq: [bool; N],
    /// Membership markers for bounds and rows.
    in_b: [bool; N],
    in_g: [bool; M],
    /// Unit lower-triangular L (strict lower part used) and diagonal D of A_W A_Wᵀ.
    l: [[T; N]; N],
    d: [T; N],
    /// Signed right-hand sides d_W of the entries.
    dw: [T; N],
    /// Current dual iterate λ and the subspace minimiser λ*.
    lam: [T; N],
    lam_star: [T; N],
    /// The forward half of the λ* solve, y = L⁻¹(−d_W) (first `fwd_valid` entries valid):
    /// adding a constraint appends a row to L and removing entry p changes only rows ≥ p,
    /// so each iteration completes y from the first changed entry on instead of solving
    /// from scratch (bit for bit the same y).
    fwd: [T; N],
    fwd_valid: usize,
    /// Whether `lam_star` is [`Self::solve_lam_star`] of the current W and d_W (set by
    /// `warm_start_stale`, cleared by every change of W or d_W): the iteration's first
    /// pass then takes it instead of solving again (bit for bit the same λ*).
    lam_star_fresh: bool,
    /// Scratch vectors.
    t1: [T; N],
    t2: [T; N],
    /// v = R⁻ᵀ f, u (transformed primal) and z (primal solution).
    v: [T; N],
    u: [T; N],
    z: [T; N],
    /// Factor updates (additions and removals) since W was last factorised from scratch.
    /// The factor is kept across solves (it depends only on W) while this is 0: a
    /// recursively updated factor is rebuilt once at the next warm start (conservative:
    /// its drift must not reach the rounding bound of `refine`, past which every solve
    /// would pay a refinement and the full check behind `Solved`).
    updates: usize,
    /// Entries placed by the last [`Self::seed_working_set`] (0 if it kept W or none ran).
    seeded: usize,
    /// 1/‖aᵢ‖² of every bound row (row i of R⁻¹) and general row (row i of M), for the
    /// normalised choice of the constraint to add ([`Workspace::set_row_weights`]); set at
    /// the start of every solve.
    bound_weight: [T; N],
    row_weight: [T; M],
}

impl<T: Real, const N: usize, const M: usize> Default for Workspace<T, N, M> {
    fn default() -> Self {
        Self::new()
    }
}

/// Result of trying to add a constraint to the factorisation.
enum AddOutcome {
    Added,
    /// Linearly dependent on W; `t2[..n]` holds l = D⁻¹L⁻¹A_W a.
    Singular,
    /// The constraint index or side is unusable (not an error in the warm start).
    Unusable,
    Numerical,
}

impl<T: Real, const N: usize, const M: usize> Workspace<T, N, M> {
    /// An empty workspace (cold start).
    pub const fn new() -> Self {
        Self {
            n: 0,
            act: [0; N],
            upper: [false; N],
            eq: [false; N],
            in_b: [false; N],
            in_g: [false; M],
            l: [[T::ZERO; N]; N],
            d: [T::ZERO; N],
            dw: [T::ZERO; N],
            lam: [T::ZERO; N],
            lam_star: [T::ZERO; N],
            fwd: [T::ZERO; N],
            fwd_valid: 0,
            lam_star_fresh: false,
            t1: [T::ZERO; N],
            t2: [T::ZERO; N],
            v: [T::ZERO; N],
            u: [T::ZERO; N],
            z: [T::ZERO; N],
            updates: 0,
            seeded: 0,
            bound_weight: [T::ZERO; N],
            row_weight: [T::ZERO; M],
        }
    }

    /// Forget the warm start (and zero all internal state): the next solve is cold.
    pub fn reset(&mut self) {
        *self = Self::new();
    }

    /// The primal solution z of the last solve (see [`Status`] for its meaning when not
    /// solved).
    pub const fn z(&self) -> &[T; N] {
        &self.z
    }

    /// Number of constraints in the working set after the last solve.
    pub const fn active_len(&self) -> usize {
        if self.n < N { self.n } else { N }
    }

    /// Entry `k < active_len()` of the working set, `None` otherwise.
    pub fn active(&self, k: usize) -> Option<ActiveConstraint<T>> {
        if k >= self.active_len() {
            return None;
        }
        Some(ActiveConstraint {
            index: *self.act.get(k)?,
            upper: *self.upper.get(k)?,
            multiplier: *self.lam.get(k)?,
        })
    }

    /// Test hook: corrupt the whole state (NaNs, out-of-range indices).
    #[cfg(test)]
    pub(crate) fn poison_for_test(&mut self) {
        self.n = N;
        for k in 0..N {
            self.act[k] = usize::MAX - k;
            self.d[k] = T::NAN;
            self.lam[k] = T::NAN;
            self.z[k] = T::NAN;
            self.l[k] = [T::NAN; N];
        }
    }

    /// Test hook: only NaNs, valid indices (so only the finiteness scan catches it).
    #[cfg(test)]
    pub(crate) fn poison_values_for_test(&mut self) {
        for k in 0..N {
            self.lam[k] = T::NAN;
            self.d[k] = T::NAN;
            self.l[k] = [T::NAN; N];
        }
    }

    /// Is the persistent state plausible (indices in range, no duplicates, everything
    /// finite)? Of L only the part that is ever read is checked: the strict lower
    /// triangle of the first |W| rows (the rest is scratch, overwritten before use).
    fn is_sane(&self) -> bool {
        if !self.indices_sane() {
            return false;
        }
        let n = self.active_len();
        // One branch-free probe (see `FiniteProbe`) over all of them, tested once: the
        // common case is a sane workspace, where an early exit saves nothing.
        let mut probe = FiniteProbe::<T>::new();
        for a in [
            &self.d,
            &self.dw,
            &self.lam,
            &self.lam_star,
            &self.fwd,
            &self.t1,
            &self.t2,
            &self.v,
            &self.u,
            &self.z,
        ] {
            probe.feed(a);
        }
        for (k, row) in self.l.iter().enumerate().take(n) {
            probe.feed(row.get(..k).unwrap_or(&[T::NAN]));
        }
        probe.all_finite()
    }

    /// Is W's structure plausible (|W| ≤ N, indices in range and pairwise distinct)? The
    /// first part of [`Self::is_sane`], which adds the finiteness of every value.
    fn indices_sane(&self) -> bool {
        if self.n > N {
            return false;
        }
        let n = self.active_len();
        // Indices in range and pairwise distinct, by marking each one seen (n steps, not
        // the n²/2 comparisons of every pair).
        let (mut seen_b, mut seen_g) = ([false; N], [false; M]);
        for &idx in self.act.iter().take(n) {
            let seen = if idx < N {
                seen_b.get_mut(idx)
            } else {
                seen_g.get_mut(idx - N)
            };
            match seen {
                Some(s) if !*s => *s = true,
                _ => return false,
            }
        }
        true
    }

    fn mark(&mut self, idx: usize, on: bool) {
        if idx < N {
            if let Some(b) = self.in_b.get_mut(idx) {
                *b = on;
            }
        } else if let Some(b) = self.in_g.get_mut(idx - N) {
            *b = on;
        }
    }

    fn is_marked(&self, idx: usize) -> bool {
        if idx < N {
            self.in_b.get(idx).copied().unwrap_or(true)
        } else {
            self.in_g.get(idx - N).copied().unwrap_or(true)
        }
    }

    /// Empty working set (keeps the numeric scratch).
    fn clear_working_set(&mut self) {
        self.n = 0;
        self.fwd_valid = 0;
        self.lam_star_fresh = false;
        self.in_b = [false; N];
        self.in_g = [false; M];
    }

    /// Try to append constraint `idx` on side `upper` to the working set and factors.
    fn try_add(&mut self, p: &Problem<'_, T, N, M>, idx: usize, upper: bool) -> AddOutcome {
        self.try_add_tol(p, idx, upper, p.set.zero_tol)
    }

    /// [`Self::try_add`] with the relative zero-pivot tolerance `zero_tol` (0: accept any
    /// positive pivot).
    fn try_add_tol(
        &mut self,
        p: &Problem<'_, T, N, M>,
        idx: usize,
        upper: bool,
        zero_tol: T,
    ) -> AddOutcome {
        let (Some(a), Some(lim)) = (p.row(idx), p.limits(idx)) else {
            return AddOutcome::Unusable;
        };
        let bound = if upper { lim.hi } else { lim.lo };
        let Some(bound) = bound else {
            return AddOutcome::Unusable;
        };
        let piv = match self.factor_row(p.data, idx, upper, zero_tol) {
            Ok(piv) => piv,
            Err(outcome) => return outcome,
        };
        let dk = sign::<T>(upper) * (bound + p.row_dot_v(idx, a, &self.v));
        if !dk.is_finite() {
            return AddOutcome::Numerical;
        }
        self.push_entry(idx, upper, lim.eq, piv, dk);
        AddOutcome::Added
    }

    /// The factor's new row for constraint `idx` on side `upper`: l = D⁻¹L⁻¹A_W a into
    /// `t2[..n]` and the pivot, `Err(Singular)` if it is ≤ `zero_tol`·‖a‖² (or W is full).
    fn factor_row(
        &mut self,
        data: &QpData<'_, T, N, M>,
        idx: usize,
        upper: bool,
        zero_tol: T,
    ) -> Result<T, AddOutcome> {
        let Some(a) = data.row(idx) else {
            return Err(AddOutcome::Unusable);
        };
        let s = sign::<T>(upper);
        let n = self.active_len();
        let start = row_start::<N>(idx);
        let nrm;
        // g = A_W a (signed), into t1: from the Gram table if there is one.
        if let Some(g) = data.gram {
            let width = N.saturating_add(M);
            nrm = gram_at(g, width, idx, idx);
            for k in 0..N {
                if k >= n {
                    break;
                }
                self.t1[k] = sign::<T>(self.upper[k]) * s * gram_at(g, width, self.act[k], idx);
            }
        } else {
            nrm = dot_from(a, a, start);
            for k in 0..N {
                if k >= n {
                    break;
                }
                let Some(ak) = data.row(self.act[k]) else {
                    return Err(AddOutcome::Numerical);
                };
                let from = start.max(row_start::<N>(self.act[k]));
                self.t1[k] = sign::<T>(self.upper[k]) * s * dot_from(ak, a, from);
            }
        }
        // Forward substitution L y = g (y in t1), l = D⁻¹ y (in t2), pivot.
        forward_rows(&self.l, n, &mut self.t1, 0);
        let mut piv = nrm;
        for k in 0..N {
            if k >= n {
                break;
            }
            let yk = self.t1[k];
            let lk = yk / self.d[k];
            self.t2[k] = lk;
            piv -= yk * lk;
        }
        if !piv.is_finite() || !nrm.is_finite() {
            return Err(AddOutcome::Numerical);
        }
        if n >= N || piv <= zero_tol * nrm {
            return Err(AddOutcome::Singular);
        }
        Ok(piv)
    }

    /// Append the entry whose factor row [`Self::factor_row`] left in `t2`.
    fn push_entry(&mut self, idx: usize, upper: bool, eq: bool, piv: T, dk: T) {
        let n = self.active_len();
        let Some(row) = self.l.get_mut(n) else {
            return;
        };
        for (dst, src) in row.iter_mut().zip(self.t2.iter()).take(n) {
            *dst = *src;
        }
        self.d[n] = piv;
        self.act[n] = idx;
        self.upper[n] = upper;
        self.eq[n] = eq;
        self.dw[n] = dk;
        self.lam[n] = T::ZERO;
        self.lam_star[n] = T::ZERO;
        self.n = n + 1;
        self.lam_star_fresh = false;
        self.updates = self.updates.saturating_add(1);
        self.mark(idx, true);
    }

    /// Can the kept factor of W serve this solve? Every entry's side must still exist with
    /// the same equality status, and W must hold every current equality (the rebuild
    /// would put them first).
    fn factor_reusable(&self, p: &Problem<'_, T, N, M>) -> bool {
        let n = self.active_len();
        let mut eq_in_w = 0usize;
        for k in 0..N {
            if k >= n {
                break;
            }
            let Some(lim) = p.limits(self.act[k]) else {
                return false;
            };
            let side = if self.upper[k] { lim.hi } else { lim.lo };
            if side.is_none() || lim.eq != self.eq[k] {
                return false;
            }
            eq_in_w += usize::from(lim.eq);
        }
        let mut eq_now = p.data.n_eq.min(M);
        for i in 0..N {
            eq_now += usize::from(p.limits(i).is_some_and(|l| l.eq));
        }
        eq_in_w == eq_now
    }

    /// d_W of the kept working set for this solve's f and w (v must be set); `false` if
    /// one is not finite.
    fn refresh_rhs(&mut self, p: &Problem<'_, T, N, M>) -> bool {
        let n = self.active_len();
        self.fwd_valid = 0;
        self.lam_star_fresh = false;
        for k in 0..N {
            if k >= n {
                break;
            }
            let idx = self.act[k];
            let (Some(a), Some(lim)) = (p.row(idx), p.limits(idx)) else {
                return false;
            };
            let Some(bound) = (if self.upper[k] { lim.hi } else { lim.lo }) else {
                return false;
            };
            let dk = sign::<T>(self.upper[k]) * (bound + p.row_dot_v(idx, a, &self.v));
            if !dk.is_finite() {
                return false;
            }
            self.dw[k] = dk;
        }
        true
    }

    /// Record a solution found without iterating (the fast path of `fast.rs`): z, with
    /// the working set W = {zᵢ ≥ lbᵢ : i ≥ `first`} and its multipliers, factorised from
    /// scratch (|W|·N multiply-adds per entry at most), so the next solve warm-starts from
    /// it. `lb`, `ub` are the bounds of the solves to come. Returns `false` (and leaves a
    /// cold workspace) if z or a multiplier is not finite or a pinned row is dependent.
    pub fn adopt_lower_bound_solution(
        &mut self,
        data: &QpData<'_, T, N, M>,
        lb: &[T; N],
        ub: &[T; N],
        z: &[T; N],
        first: usize,
        multipliers: &[T],
    ) -> bool {
        let ok = z.iter().all(|x| x.is_finite()) && multipliers.iter().all(|x| x.is_finite());
        let same_w = self.n == N.saturating_sub(first)
            && (0..self.active_len())
                .all(|k| self.act[k] == first + k && !self.upper[k] && self.updates == 0);
        if ok && same_w {
            // The kept factor is this W's, built from scratch: only z and λ change.
            self.lam_star_fresh = false;
            self.z = *z;
            for (k, m) in multipliers.iter().enumerate().take(self.active_len()) {
                self.lam[k] = *m;
                self.lam_star[k] = *m;
            }
            return true;
        }
        self.clear_working_set();
        if !ok {
            self.reset();
            return false;
        }
        for (k, i) in (first..N).enumerate() {
            let piv = match self.factor_row(data, i, false, T::ZERO) {
                Ok(piv) => piv,
                Err(_) => {
                    self.reset();
                    return false;
                }
            };
            let eq = matches!((lb.get(i), ub.get(i)), (Some(l), Some(u)) if l == u);
            self.push_entry(i, false, eq, piv, T::ZERO);
            let m = multipliers.get(k).copied().unwrap_or(T::ZERO);
            self.lam[k] = m;
            self.lam_star[k] = m;
        }
        self.z = *z;
        self.updates = 0;
        true
    }

    /// Start the next solve from the working set `entries` ((index, upper side) each, as
    /// [`crate::fast::base_violations`] gives them) instead of the kept one: factorised from
    /// scratch here (Σₖ k multiply-adds per entry with the Gram table, |W|·N without),
    /// skipping an entry that is repeated, has no such side, or is dependent on those
    /// before it; λ = 0. The solve then treats it as any warm start (`run`: refused when
    /// stale, `iterate` from λ = 0 otherwise). Without a Gram table the workspace is left
    /// cold. The kept working set stays instead when it differs from `entries` in at most
    /// `keep_within` constraints (|W Δ entries|, by index): along a closed loop it is
    /// the better start. Returns whether W was replaced.
    pub fn seed_working_set(
        &mut self,
        data: &QpData<'_, T, N, M>,
        lb: &[T; N],
        ub: &[T; N],
        entries: &[(usize, bool)],
        keep_within: usize,
    ) -> bool {
        let n_prev = self.active_len();
        // Only W's indices and markers are read here: its values are checked by the
        // solve before any use (`is_sane` in `solve_with_setup`), whichever W it finds.
        if n_prev > 0 && self.indices_sane() {
            let listed = entries.len().min(N);
            let mut shared = 0usize;
            for &(idx, _) in entries.iter().take(N) {
                shared += usize::from(idx < N.saturating_add(M) && self.is_marked(idx));
            }
            let distance = (listed - shared.min(listed)) + (n_prev - shared.min(n_prev));
            if distance <= keep_within {
                self.seeded = 0;
                return false;
            }
        }
        self.clear_working_set();
        self.seeded = 0;
        if data.gram.is_none() {
            return true;
        }
        let n_eq = data.n_eq.min(M);
        for &(idx, upper) in entries.iter().take(N) {
            if idx >= N.saturating_add(M) || self.is_marked(idx) {
                continue;
            }
            // Inequalities only (a row's upper side; a bound that is not fixed): the solve
            // checks the sides themselves again (`factor_reusable`) and rebuilds if needed.
            let inequality = if idx < N {
                lb.get(idx) != ub.get(idx)
            } else {
                upper && idx - N >= n_eq
            };
            if !inequality {
                continue;
            }
            if let Ok(piv) = self.factor_row(data, idx, upper, T::DEFAULT_ZERO_TOL) {
                self.push_entry(idx, upper, false, piv, T::ZERO);
            }
        }
        self.updates = 0;
        self.seeded = self.active_len();
        true
    }

    /// The entries the last [`Self::seed_working_set`] placed (0 when it kept the working
    /// set): the cost model counts them (`firmware/cost-model.sh`).
    pub const fn seeded_len(&self) -> usize {
        self.seeded
    }

    /// Forget the count of [`Self::seeded_len`] (a solve that seeds nothing).
    pub fn forget_seed(&mut self) {
        self.seeded = 0;
    }

    /// Remove working-set entry `pos`, downdating the LDLᵀ factors.
    fn remove(&mut self, pos: usize) {
        // Every loop below runs over a range ending at N and every `[r + 1]`/`[c + 1]` is
        // guarded by an explicit `< N` test, so the optimiser can drop all bounds checks
        // at any optimisation level.
        let n = self.active_len();
        if pos >= n || pos >= N {
            return;
        }
        let n1 = n - 1;
        let idx = self.act[pos];
        let dp = self.d[pos];
        self.fwd_valid = self.fwd_valid.min(pos);
        // Column `pos` below the diagonal, re-indexed to the new positions (t1[r-1]).
        for r in 1..N {
            if r > pos && r < n {
                self.t1[r - 1] = self.l[r][pos];
            }
        }
        // Delete column `pos` in the rows below it, then shift those rows up. Only the
        // strict lower part is ever read (row r + 1 has r + 1 entries, r after the shift),
        // so only that part is copied: (r + 1) entries per row instead of N.
        for r in pos..N {
            if r + 1 >= n || r + 1 >= N {
                break;
            }
            let (head, tail) = self.l.split_at_mut(r + 1);
            let (Some(dst), Some(src)) = (head.last_mut(), tail.first()) else {
                break;
            };
            let (Some(dst_keep), Some(src_keep)) = (dst.get_mut(..pos), src.get(..pos)) else {
                break;
            };
            dst_keep.copy_from_slice(src_keep);
            let (Some(dst_shift), Some(src_shift)) = (dst.get_mut(pos..r), src.get(pos + 1..r + 1))
            else {
                break;
            };
            dst_shift.copy_from_slice(src_shift);
            self.d[r] = self.d[r + 1];
            self.act[r] = self.act[r + 1];
            self.upper[r] = self.upper[r + 1];
            self.eq[r] = self.eq[r + 1];
            self.dw[r] = self.dw[r + 1];
            self.lam[r] = self.lam[r + 1];
            self.lam_star[r] = self.lam_star[r + 1];
        }
        // Rank-one update of the trailing block: L̃D̃L̃ᵀ = LDLᵀ + dp·t1 t1ᵀ (Gill et al. C1,
        // square-root free; dp > 0 so it is stable).
        let mut alpha = dp;
        for j in pos..N {
            if j >= n1 {
                break;
            }
            let pj = self.t1[j];
            let dj = self.d[j] + alpha * pj * pj;
            let beta = pj * alpha / dj;
            alpha = self.d[j] * alpha / dj;
            self.d[j] = dj;
            for r in j + 1..N {
                if r >= n1 {
                    break;
                }
                self.t1[r] -= pj * self.l[r][j];
                self.l[r][j] += beta * self.t1[r];
            }
        }
        self.n = n1;
        self.lam_star_fresh = false;
        self.updates = self.updates.saturating_add(1);
        self.mark(idx, false);
    }

    /// x ← (LDLᵀ)⁻¹ x on the first n entries.
    fn ldl_solve(&self, x: &mut [T; N]) {
        let n = self.active_len();
        forward_rows(&self.l, n, x, 0);
        for k in 0..N {
            if k >= n {
                break;
            }
            x[k] = x[k] / self.d[k];
        }
        self.back_solve(x);
    }

    /// x ← L⁻ᵀ x on the first n entries, by columns: once xₖ is final (all columns > k
    /// done), xⱼ ← xⱼ − Lₖⱼ xₖ for every j < k, a contiguous row of L, four columns per
    /// pass over x. Each xⱼ subtracts its terms in decreasing k (the row-by-row
    /// substitution subtracts them in increasing k, which chains every entry to the one
    /// before: latency-bound); the same error bound, a different rounding.
    fn back_solve(&self, x: &mut [T; N]) {
        back_solve_rows(&self.l, self.active_len(), x);
    }

    /// λ* = −(A_W A_Wᵀ)⁻¹ d_W on the first n entries (the rest 0), into `lam_star`:
    /// [`Self::ldl_solve`] of −d_W, its forward half completed from `fwd` (see there)
    /// rather than redone.
    fn solve_lam_star(&mut self) {
        let n = self.active_len();
        let from = self.fwd_valid.min(n);
        for k in from..N {
            if k >= n {
                break;
            }
            self.fwd[k] = -self.dw[k];
        }
        forward_rows(&self.l, n, &mut self.fwd, from);
        self.fwd_valid = n;
        self.lam_star = [T::ZERO; N];
        for k in 0..N {
            if k >= n {
                break;
            }
            self.lam_star[k] = self.fwd[k] / self.d[k];
        }
        back_solve_rows(&self.l, n, &mut self.lam_star);
    }

    /// u ← −A_Wᵀ σλ* (N·|W| multiply-adds at most, over the rows of R⁻¹ and M); `false`
    /// if an entry's row does not exist.
    fn primal_from_lam_star(&mut self, p: &Problem<'_, T, N, M>) -> bool {
        let n = self.active_len();
        primal_from(p, &self.act, &self.upper, &self.lam_star, n, &mut self.u)
    }

    /// y = u − v and ½‖y‖², shared by [`Self::primal_z`] and
    /// [`Self::primal_z_with_magnitudes`].
    fn u_minus_v(&self) -> ([T; N], T) {
        let mut y = [T::ZERO; N];
        let mut half_sq = T::ZERO;
        for i in 0..N {
            y[i] = self.u[i] - self.v[i];
            half_sq += y[i] * y[i];
        }
        (y, half_sq)
    }

    /// z ← R⁻¹(u − v); returns ½‖u − v‖² + fᵀz (the objective).
    fn primal_z(&mut self, p: &Problem<'_, T, N, M>) -> T {
        let (y, half_sq) = self.u_minus_v();
        rows_dot(p.data.r_inv, &y, true, &mut self.z);
        let mut lin = T::ZERO;
        for i in 0..N {
            lin += p.f[i] * self.z[i];
        }
        T::HALF * half_sq + lin
    }

    /// The objective ½‖u − v‖² + fᵀz of [`Self::primal_z`] (bit for bit) for the z it
    /// already formed at this u, without forming z again.
    fn objective_at_z(&self, p: &Problem<'_, T, N, M>) -> T {
        let (_, half_sq) = self.u_minus_v();
        let mut lin = T::ZERO;
        for i in 0..N {
            lin += p.f[i] * self.z[i];
        }
        T::HALF * half_sq + lin
    }

    /// [`Self::primal_z`] (bit for bit the same z and objective), also giving
    /// `mag[i]` = Σⱼ|(R⁻¹)ᵢⱼ yⱼ|, y = u − v, for the rounding bound of zᵢ.
    fn primal_z_with_magnitudes(&mut self, p: &Problem<'_, T, N, M>, mag: &mut [T; N]) -> T {
        let (y, half_sq) = self.u_minus_v();
        let mut lin = T::ZERO;
        // Four rows side by side ([`dot_mag_from4`], each sum in increasing j as one row
        // at a time), then the remaining ones singly; fᵀz in increasing i.
        let mut i = 0usize;
        while i + 4 <= N {
            let Some(rows) = four_rows(p.data.r_inv, i) else {
                break;
            };
            let (zs, ms) = dot_mag_from4(rows, &y, [i, i + 1, i + 2, i + 3]);
            let (Some(zo), Some(mo), Some(fs)) = (
                self.z.get_mut(i..i + 4),
                mag.get_mut(i..i + 4),
                p.f.get(i..i + 4),
            ) else {
                break;
            };
            zo.copy_from_slice(&zs);
            mo.copy_from_slice(&ms);
            for (fi, zi) in fs.iter().zip(zs.iter()) {
                lin += *fi * *zi;
            }
            i += 4;
        }
        for i in i..N {
            let (mut zi, mut mi) = (T::ZERO, T::ZERO);
            let ri = &p.data.r_inv[i];
            for j in i..N {
                zi += ri[j] * y[j];
                mi += (ri[j] * y[j]).abs();
            }
            self.z[i] = zi;
            mag[i] = mi;
            lin += p.f[i] * zi;
        }
        T::HALF * half_sq + lin
    }

    /// Every working-set constraint holds at z to `primal_tol` (bounds as zₖ, rows as
    /// mₖ(u − v), both sides of an equality), z as computed by [`Self::primal_z`].
    /// `au[k]` = aₖ·u of entry k (formed by `refine`): with A v kept (`pv_kept`) a row's
    /// value is aₖ·u − (A v)ₖ, without another dot product.
    fn working_set_feasible(&self, p: &Problem<'_, T, N, M>, au: &[T; N]) -> bool {
        let mut y = [T::ZERO; N];
        if !p.pv_kept {
            for i in 0..N {
                y[i] = self.u[i] - self.v[i];
            }
        }
        let n = self.active_len();
        for k in 0..N {
            if k >= n {
                break;
            }
            let idx = self.act[k];
            let (Some(lim), Some(a)) = (p.limits(idx), p.row(idx)) else {
                return false;
            };
            let value = if idx < N {
                self.z[idx]
            } else if p.pv_kept {
                au[k] - p.pv_g.get(idx - N).copied().unwrap_or(T::NAN)
            } else {
                dot(a, &y)
            };
            let ok_hi = lim.hi.is_none_or(|hi| value - hi <= p.set.primal_tol);
            let ok_lo = lim.lo.is_none_or(|lo| lo - value <= p.set.primal_tol);
            if !(ok_hi && ok_lo && value.is_finite()) {
                return false;
            }
        }
        true
    }

    /// Whether [`Self::pick_violated`] at these values would find nothing: every value
    /// finite (stricter than the choice, which lets −∞ pass on an inequality row) and no side of a constraint outside W violated by more than
    /// `primal_tol` (its candidates; a proven row's Gram value clears its bound by δᵢ ≥ 0,
    /// so it is no candidate either way). Branch-free (all tests combined with `&`), so it
    /// vectorises: the final check behind [`Status::Solved`], where the Gram scan at this u
    /// has just found nothing, almost always ends here; `false` hands the values to the
    /// full choice, which then decides (so the outcome is exactly the choice's).
    /// The sides are [`Sides`]' (an absent one ±`T::MAX`, which no finite value violates),
    /// the same that the choice tests.
    fn nothing_violated(
        &self,
        p: &Problem<'_, T, N, M>,
        sides: &Sides<T, N, M>,
        zb: &[T; N],
        gz: &[T; M],
    ) -> bool {
        let tol = p.set.primal_tol;
        let mut probe = FiniteProbe::<T>::new();
        probe.feed(zb);
        probe.feed(gz);
        let mut bad = !probe.all_finite();
        for (((zi, lo), hi), member) in zb
            .iter()
            .zip(sides.lo_b.iter())
            .zip(sides.hi_b.iter())
            .zip(self.in_b.iter())
        {
            let (zi, lo, hi) = (*zi, *lo, *hi);
            bad |= !*member & ((zi - hi > tol) | (lo - zi > tol));
        }
        // Equality rows (both sides at wᵢ), then the inequality rows (upper side).
        let n_eq = p.data.n_eq.min(M);
        let (g_eq, g_in) = gz.split_at(n_eq);
        let (w_eq, w_in) = sides.hi_g.split_at(n_eq);
        let (m_eq, m_in) = self.in_g.split_at(n_eq);
        for ((gi, wi), member) in g_eq.iter().zip(w_eq.iter()).zip(m_eq.iter()) {
            let (gi, wi) = (*gi, *wi);
            bad |= !*member & ((gi - wi > tol) | (wi - gi > tol));
        }
        for ((gi, wi), member) in g_in.iter().zip(w_in.iter()).zip(m_in.iter()) {
            bad |= !*member & (*gi - *wi > tol);
        }
        !bad
    }

    /// ½‖u‖² of u = −A_Wᵀσλ* (the dual objective at a primal point, where λ = λ*), from
    /// λ* alone: A_W A_Wᵀ λ* = −d_W gives ‖u‖² = λ*ᵀ(A_W A_Wᵀ)λ* = −λ*ᵀd_W, so
    /// ½‖u‖² = −½ Σₖ λ*ₖ dₖ over W (|W| multiply-adds, in increasing k; equal to ½‖u‖² in
    /// exact arithmetic, to the rounding of the λ* solve otherwise). u itself need not be
    /// formed (see [`RecentAdds`]).
    fn half_norm_sq_u(&self) -> T {
        let n = self.active_len();
        let mut lam_d = T::ZERO;
        for k in 0..N {
            if k >= n {
                break;
            }
            lam_d += self.lam_star[k] * self.dw[k];
        }
        -(T::HALF * lam_d)
    }

    /// The largest violation at z of any constraint, inside W or not (bounds zᵢ = rᵢ·y and
    /// rows gᵢz = mᵢ·y, y = u − v), each less the rounding error of evaluating it:
    /// N·ε·(Σⱼ|aᵢⱼyⱼ| + |bᵢ|), the standard bound for a length-N dot product. Beyond that
    /// the solver's own representation cannot tell feasible from infeasible. A non-finite
    /// value gives `T::MAX`.
    /// `bound_mag` is the magnitude sum of each zᵢ from [`Self::primal_z_with_magnitudes`].
    fn max_violation(&self, p: &Problem<'_, T, N, M>, bound_mag: &[T; N]) -> T {
        let mut worst = T::ZERO;
        let round = T::from_usize(N.saturating_add(1)) * T::EPS;
        let mut consider = |viol: T, allowance: T| {
            let excess = viol - allowance;
            worst = if excess.is_finite() {
                worst.max(excess)
            } else {
                T::MAX
            };
        };
        let mut y = [T::ZERO; N];
        for i in 0..N {
            y[i] = self.u[i] - self.v[i];
        }
        let value_and_magnitude = |a: &[T; N]| {
            let (mut val, mut mag) = (T::ZERO, T::ZERO);
            for (aj, yj) in a.iter().zip(y.iter()) {
                val += *aj * *yj;
                mag += (*aj * *yj).abs();
            }
            (val, mag)
        };
        for (i, (zi, mag)) in self.z.iter().zip(bound_mag.iter()).enumerate() {
            let Some(lim) = p.limits(i) else { continue };
            let (zi, mag) = (*zi, *mag);
            if let Some(hi) = lim.hi {
                consider(zi - hi, round * (mag + hi.abs()));
            }
            if let Some(lo) = lim.lo {
                consider(lo - zi, round * (mag + lo.abs()));
            }
        }
        let mut check_row = |i: usize, gz: T, mag: T| {
            let Some(lim) = p.limits(N.saturating_add(i)) else {
                return;
            };
            if let Some(hi) = lim.hi {
                consider(gz - hi, round * (mag + hi.abs()));
            }
            if let Some(lo) = lim.lo {
                consider(lo - gz, round * (mag + lo.abs()));
            }
        };
        // Four rows side by side ([`dot_mag_from4`]: each sum in increasing j, as
        // `value_and_magnitude`), then the remaining ones singly; in increasing i.
        let mut i = 0usize;
        while i + 4 <= M {
            let Some(rows) = four_rows(p.data.m, i) else {
                break;
            };
            let (vals, mags) = dot_mag_from4(rows, &y, [0; 4]);
            for (k, (gz, mag)) in vals.iter().zip(mags.iter()).enumerate() {
                check_row(i + k, *gz, *mag);
            }
            i += 4;
        }
        for (i, mi) in p.data.m.iter().enumerate().skip(i) {
            let (gz, mag) = value_and_magnitude(mi);
            check_row(i, gz, mag);
        }
        worst
    }

    /// The weights 1/‖aᵢ‖² of every constraint row in the transformed space (bounds: row i
    /// of the upper-triangular R⁻¹; rows: row i of M) into `bound_weight` and `row_weight`,
    /// from the setup (formed by [`solve`] from the Gram diagonal or the rows, or emitted as
    /// constants by the generator): a copy, N + M values, set at the start of every solve.
    fn set_row_weights(&mut self, setup: &Setup<'_, T, N, M>) {
        self.bound_weight = *setup.bound_weight;
        self.row_weight = *setup.row_weight;
    }

    /// Unit weights: the choice of the constraint to add by absolute violation (the rule
    /// before the normalised one), for the retry after a `NumericalError`.
    fn set_unit_weights(&mut self) {
        self.bound_weight = [T::ONE; N];
        self.row_weight = [T::ONE; M];
    }

    /// The constraint outside W to add at z: the most violated one by its distance in the
    /// transformed space, violation / ‖aᵢ‖ (as DAQP normalises its rows), compared as
    /// violation² / ‖aᵢ‖² (no square root; weights from [`Self::set_row_weights`]):
    /// (index, upper side, violation). Any violated constraint is a valid choice for the
    /// method; the normalised one is invariant to the scaling of a row and takes far fewer
    /// additions and removals on MPC problems whose rows and bounds have very different
    /// norms (on the shipped design, the soft rows with their shared slack against the
    /// input bounds). Each row's value is formed from the row here (M·(u − v), M·N
    /// multiply-adds). `Err` if some constraint value is not finite (bad data).
    /// `gram_values`: the rows' Gram values at this very u as [`Self::most_violated_gram`]
    /// left them (then the proof reuses them instead of forming them again).
    fn most_violated(
        &self,
        p: &Problem<'_, T, N, M>,
        sides: &Sides<T, N, M>,
        gram_values: Option<&[T; M]>,
    ) -> Result<Option<(usize, bool, T)>, ()> {
        #[cfg(test)]
        tests::DIRECT_SCANS.with(|c| c.set(c.get() + 1));
        let mut y = [T::ZERO; N];
        for i in 0..N {
            y[i] = self.u[i] - self.v[i];
        }
        let mut gz = [T::ZERO; M];
        let formed = match gram_values {
            Some(values) => {
                gz = *values;
                true
            }
            None => false,
        };
        let proven = self.rows_proven_by_gram(p, &mut gz, formed);
        for i in 0..M {
            if !self.in_g[i] && !proven[i] {
                gz[i] = dot(&p.data.m[i], &y);
            }
        }
        if formed && self.nothing_violated(p, sides, &self.z, &gz) {
            // The final check's common outcome, decided without the choice's branches.
            return Ok(None);
        }
        self.pick_violated(p, sides, &self.z, &gz)
    }

    /// The rows outside W that the Gram table proves satisfied at u (= −A_Wᵀσλ*, as
    /// formed by `primal_from_lam_star`), with their Gram values in `gz`; all `false`
    /// without a [`RowProof`] (or a Gram table).
    ///
    /// The Gram value of row i is ĝᵢ = −π̃ᵢ − Σ_W cₖ G̃ᵢₖ (cₖ = σₖλ*ₖ, π̃ = A v from the
    /// setup's maps, G̃ the table; M·|W| multiply-adds). Against the exact value
    /// eᵢ = mᵢ·(u − v) of the stored u and v (real arithmetic), with S = Σ_W |cₖ|‖aₖ‖,
    /// q the setup's bound of ‖|V||p| + |v₀|‖ ([`RowProof::v_error`]), ε the unit roundoff and standard
    /// (Higham) bounds of sums and dot products: u's rounding contributes
    /// ≤ |W|ε‖mᵢ‖S, the table's ≤ (N + 2)ε‖mᵢ‖S (entries rounded from f64 sums of N
    /// products), the sum ĝᵢ ≤ (|W| + 2)ε(|π̃ᵢ| + ‖mᵢ‖S), v's and π̃'s ≤ (2·NX + N + 8)ε‖mᵢ‖q.
    /// Row i counts as proven when ĝᵢ + δᵢ ≤ wᵢ + `primal_tol` with
    /// δᵢ = 2ε[(2|W| + N + 6)‖mᵢ‖S + (2·NX + N + 8)‖mᵢ‖q + (|W| + 2)|π̃ᵢ|] (twice the sum,
    /// which also covers the rounding of δᵢ itself and of the stored norms): then eᵢ ≤
    /// wᵢ + `primal_tol` holds exactly. A non-finite value proves nothing (the
    /// comparison fails) and the row is evaluated from its row.
    ///
    /// The values are summed by the passes of [`Self::gram_values`] (groups of four
    /// rows): the bound above is the one of any order of summation of the |W| + 1 terms
    /// (every term passes through at most |W| additions), so the same δᵢ proves the row.
    /// With `formed`, `gz` already holds ĝ at this u from [`Self::gram_values`], except
    /// for the mirrored rows ([`Mirror`]), whose values there came from their partners:
    /// only those are formed here from the table (P·|W| multiply-adds), and S
    /// (|W| multiply-adds).
    #[inline(never)]
    fn rows_proven_by_gram(
        &self,
        p: &Problem<'_, T, N, M>,
        gz: &mut [T; M],
        formed: bool,
    ) -> [bool; M] {
        let mut proven = [false; M];
        let (Some(g), Some(proof), true) = (p.data.gram, p.proof, p.pv_kept) else {
            return proven;
        };
        let n = self.active_len();
        // Without `formed`, every row's Gram value is formed here; with it, only the
        // mirrored rows' (their values in `gz` came from their partners, [`Mirror`]).
        let from = if formed {
            M.saturating_sub(p.data.mirror.pairs)
        } else {
            0
        };
        if from < M {
            let mut unused_zb = [T::ZERO; N];
            if self
                .gram_passes(p, g, &mut unused_zb, 0, gz, from, M)
                .is_err()
            {
                return proven;
            }
        }
        let mut s = T::ZERO;
        for w in 0..N {
            if w >= n {
                break;
            }
            let col = self.act[w];
            let c = sign::<T>(self.upper[w]) * self.lam_star[w];
            let norm = if col < N {
                proof.bound_norm.get(col)
            } else {
                proof.row_norm.get(col - N)
            };
            let Some(norm) = norm else { return proven };
            s += c.abs() * *norm;
        }
        let two_eps = T::from_f64(2.0) * T::EPS;
        let n_t = T::from_usize(n);
        let n_dim = T::from_usize(N);
        let k_s = two_eps * (T::from_f64(2.0) * n_t + n_dim + T::from_f64(6.0)) * s;
        let k_q = two_eps * proof.v_error;
        let k_pi = two_eps * (n_t + T::from_f64(2.0));
        let tol = p.set.primal_tol;
        let inf = p.set.inf_bound;
        let n_eq = p.data.n_eq.min(M);
        for i in 0..M {
            if self.in_g[i] || i < n_eq {
                continue;
            }
            let wi = p.w[i];
            if wi >= inf {
                // No upper side: nothing to check (the scan skips it as well).
                proven[i] = true;
                continue;
            }
            let delta = proof.row_norm[i] * (k_s + k_q) + k_pi * p.pv_g[i].abs();
            // A non-finite Gram value proves nothing (−∞ would pass the test).
            proven[i] = gz[i].is_finite() && gz[i] + delta - wi <= tol;
            #[cfg(test)]
            if proven[i] {
                tests::PROVEN_ROWS.with(|c| c.set(c.get() + 1));
            }
        }
        proven
    }

    /// [`Self::most_violated`] from the Gram table `g` (see [`QpData::gram`]): the values
    /// of all constraints at u = −A_Wᵀσλ* are −Σ_W σₖλ*ₖ G_all[:, Wₖ] − A v, (N + M)·|W|
    /// multiply-adds ([`Self::gram_values`]). Only the choice of the constraint to add
    /// rests on it; a `None` (nothing violated) is confirmed by [`Self::most_violated`].
    /// The rows' values are left in `gz` (for the final check's proof, see
    /// [`Self::rows_proven_by_gram`]).
    fn most_violated_gram(
        &self,
        p: &Problem<'_, T, N, M>,
        sides: &Sides<T, N, M>,
        g: &[T],
        gz: &mut [T; M],
    ) -> Result<Option<(usize, bool, T)>, ()> {
        let mut zb = [T::ZERO; N];
        self.gram_values(p, g, &mut zb, gz)?;
        self.pick_violated(p, sides, &zb, gz)
    }

    /// The values of every constraint at u = −A_Wᵀσλ* from the Gram table `g`: the
    /// bounds' in `zb`, the rows' in `gz`, each −(A v)ᵢ − t₀ − t₁ − … (left to right)
    /// with one term per group of four working-set rows in W's order,
    /// (c₀G̃ᵢ₀ + c₁G̃ᵢ₁) + (c₂G̃ᵢ₂ + c₃G̃ᵢ₃) (cₖ = σₖλ*ₖ), then one term cₖG̃ᵢₖ per remaining
    /// row (|W| mod 4). The passes over the values ([`sub_rows`]) take two groups each
    /// (one load and store of each value per eight rows), and the last one also the
    /// remaining rows; the first starts from −A v. `Err` if W names a row outside `g`.
    fn gram_values(
        &self,
        p: &Problem<'_, T, N, M>,
        g: &[T],
        zb: &mut [T; N],
        gz: &mut [T; M],
    ) -> Result<(), ()> {
        let rows = M.saturating_sub(p.data.mirror.pairs);
        self.gram_passes(p, g, zb, N, gz, 0, rows)?;
        mirror_values(&p.data.mirror, zb, gz);
        Ok(())
    }

    /// The passes of [`Self::gram_values`] over the first `bounds` values of `zb` and the
    /// values `rows_from..rows_to` of `gz` (the others are left as they are).
    #[allow(clippy::too_many_arguments)]
    fn gram_passes(
        &self,
        p: &Problem<'_, T, N, M>,
        g: &[T],
        zb: &mut [T; N],
        bounds: usize,
        gz: &mut [T; M],
        rows_from: usize,
        rows_to: usize,
    ) -> Result<(), ()> {
        let n = self.active_len().min(N);
        let (quads, rest) = (n / 4, n % 4);
        let mut pass = GramPass {
            ws: self,
            g,
            w: 0,
            base: Some((p.pv_b, p.pv_g)),
            placeholder: (p.pv_b, p.pv_g),
            zb,
            gz,
            bounds,
            rows: (rows_from, rows_to),
        };
        let mut left = quads;
        while left >= 2 {
            pass.run::<2, 0>()?;
            left -= 2;
        }
        match (left, rest) {
            (1, 0) => pass.run::<1, 0>(),
            (1, 1) => pass.run::<1, 1>(),
            (1, 2) => pass.run::<1, 2>(),
            (1, _) => pass.run::<1, 3>(),
            (_, 1) => pass.run::<0, 1>(),
            (_, 2) => pass.run::<0, 2>(),
            (_, 3) => pass.run::<0, 3>(),
            // Nothing left; without any row (n = 0) the values are −A v.
            _ if pass.base.is_some() => pass.run::<0, 0>(),
            _ => Ok(()),
        }
    }

    /// The most violated constraint outside W given the bounds' values `zb` (z) and the
    /// rows' values `gz` (G z): the candidates, order and comparisons of a scan through
    /// [`Problem::limits`] (bounds first, upper side before lower, then the rows), written
    /// as tight loops over the finite sides of [`Sides`] (an absent side is ±`T::MAX`,
    /// which no finite value violates, so no comparison with `inf_bound` per value). One
    /// branch per bound, and per group of [`PICK_GROUP`] inequality rows after a
    /// branch-free screen of the group (it vectorises; the rows of a group that fails it
    /// are then taken one by one), rarely taken: whether some side fails to hold, written as
    /// "not every side ≤ `primal_tol`", which a NaN also fails (no comparison with NaN
    /// holds), so that a non-finite value is caught inside the branch at no cost per
    /// value; the members of W (which sit on their side, to rounding) are skipped inside
    /// it too, so that the common path carries no test of membership. `Err` if a value is
    /// not finite, with one exception, or the largest violation overflows. The exception:
    /// −∞ on an inequality row (upper side only) is a value that satisfies its row and
    /// is no candidate: every other non-finite value fails some side's test (x − MAX and
    /// −MAX − x are ±∞ or NaN for x = ±∞ or NaN), but −∞ − wᵢ holds. The choice only
    /// guides the iteration; the final check takes a row as proven by its Gram value only
    /// when that value is finite ([`Self::rows_proven_by_gram`]), so a −∞ from a corrupt
    /// table can prove nothing.
    fn pick_violated(
        &self,
        p: &Problem<'_, T, N, M>,
        sides: &Sides<T, N, M>,
        zb: &[T; N],
        gz: &[T; M],
    ) -> Result<Option<(usize, bool, T)>, ()> {
        let tol = p.set.primal_tol;
        let mut best = Choice::<T>::new(tol);
        // The bounds (both sides), one branch each: at an iterate far from the optimum
        // many are violated (about a quarter on the shipped design's hard instances),
        // so a screen of groups of them saves nothing. Four bounds per loop step (the
        // same order): the loop's own instructions are a quarter of a bound's test.
        let bound = |best: &mut Choice<T>, i: usize| -> Result<(), ()> {
            let (Some(&zi), Some(&hi), Some(&lo)) =
                (zb.get(i), sides.hi_b.get(i), sides.lo_b.get(i))
            else {
                return Err(());
            };
            let (up, lo) = (zi - hi, lo - zi);
            if !(holds(up, tol) & holds(lo, tol)) {
                if !zi.is_finite() {
                    return Err(());
                }
                if !self.in_b.get(i).copied().unwrap_or(true) {
                    let weight = self.bound_weight.get(i).copied().unwrap_or(T::NAN);
                    best.take(i, true, up, weight);
                    best.take(i, false, lo, weight);
                }
            }
            Ok(())
        };
        let mut i = 0;
        while i + 4 <= N {
            bound(&mut best, i)?;
            bound(&mut best, i + 1)?;
            bound(&mut best, i + 2)?;
            bound(&mut best, i + 3)?;
            i += 4;
        }
        while i < N {
            bound(&mut best, i)?;
            i += 1;
        }
        let n_eq = p.data.n_eq.min(M);
        for i in 0..n_eq {
            // An equality row: both sides, −gᵢ z ≤ −wᵢ the lower one (wᵢ = `hi_g[i]`).
            let gi = gz[i];
            let (up, lo) = (gi - sides.hi_g[i], sides.hi_g[i] - gi);
            if !(holds(up, tol) & holds(lo, tol)) {
                if !gi.is_finite() {
                    return Err(());
                }
                if !self.in_g[i] {
                    let weight = self.row_weight[i];
                    best.take(N + i, true, up, weight);
                    best.take(N + i, false, lo, weight);
                }
            }
        }
        // An inequality row (upper side only): −∞ holds (see above).
        let row = |best: &mut Choice<T>, i: usize| -> Result<(), ()> {
            let (Some(&gi), Some(&hi)) = (gz.get(i), sides.hi_g.get(i)) else {
                return Err(());
            };
            let up = gi - hi;
            if !holds(up, tol) {
                if !gi.is_finite() {
                    return Err(());
                }
                if !self.in_g.get(i).copied().unwrap_or(true) {
                    let weight = self.row_weight.get(i).copied().unwrap_or(T::NAN);
                    best.take(N.saturating_add(i), true, up, weight);
                }
            }
            Ok(())
        };
        let (g_in, w_in) = (
            gz.get(n_eq..).unwrap_or(&[]),
            sides.hi_g.get(n_eq..).unwrap_or(&[]),
        );
        let mut r = n_eq;
        for (gs, ws) in g_in
            .chunks_exact(PICK_GROUP)
            .zip(w_in.chunks_exact(PICK_GROUP))
        {
            let mut fails = false;
            for (gi, wi) in gs.iter().zip(ws) {
                fails |= !holds(*gi - *wi, tol);
            }
            if fails {
                for i in r..r.saturating_add(PICK_GROUP) {
                    row(&mut best, i)?;
                }
            }
            r = r.saturating_add(PICK_GROUP);
        }
        for i in r..M {
            row(&mut best, i)?;
        }
        best.result()
    }
}

/// Values per group of [`Workspace::pick_violated`]'s screen: one branch per group, in
/// the common case of no violation in it (a multiple of the SIMD width of f32 and f64).
const PICK_GROUP: usize = 8;

/// The running choice of [`Workspace::pick_violated`]: a violation above `primal_tol` is
/// a candidate; the largest violation² · weight wins, the first one on a tie (the scan's
/// order).
struct Choice<T> {
    tol: T,
    idx: usize,
    upper: bool,
    viol: T,
    score: T,
}

impl<T: Real> Choice<T> {
    fn new(tol: T) -> Self {
        Self {
            tol,
            idx: usize::MAX,
            upper: false,
            viol: T::ZERO,
            score: T::ZERO,
        }
    }

    #[inline(always)]
    fn take(&mut self, idx: usize, upper: bool, viol: T, weight: T) {
        if viol > self.tol {
            let score = viol * viol * weight;
            if self.idx == usize::MAX || score > self.score {
                (self.idx, self.upper, self.viol, self.score) = (idx, upper, viol, score);
            }
        }
    }

    /// The choice; `Err` if the chosen violation overflowed.
    fn result(self) -> Result<Option<(usize, bool, T)>, ()> {
        if !self.viol.is_finite() {
            return Err(());
        }
        Ok((self.idx != usize::MAX).then_some((self.idx, self.upper, self.viol)))
    }
}

/// x ≤ tol: a side that holds (`false` for a NaN, as every comparison with one).
#[inline(always)]
fn holds<T: Real>(x: T, tol: T) -> bool {
    x <= tol
}

/// The finite sides of every constraint (the rule of [`Problem::limits`]) as plain
/// arrays for [`Workspace::pick_violated`], built once per [`iterate`] (2N + M values): an
/// absent side is `T::MAX` (upper) or −`T::MAX` (lower), against which no finite value is
/// violated (x − MAX ≤ 0 ≤ `primal_tol`; a non-finite value is caught by the scan's own tests, see there).
struct Sides<T, const N: usize, const M: usize> {
    /// Upper bound ubₖ of each zₖ (N, units of z), `T::MAX` where ubₖ ≥ `inf_bound`.
    hi_b: [T; N],
    /// Lower bound lbₖ of each zₖ (N, units of z), −`T::MAX` where lbₖ ≤ −`inf_bound`.
    lo_b: [T; N],
    /// Right-hand side wᵢ of each row (M, units of w), `T::MAX` for an inequality row with
    /// wᵢ ≥ `inf_bound`; an equality row (i < n_eq) has wᵢ as both sides.
    hi_g: [T; M],
}

impl<T: Real, const N: usize, const M: usize> Sides<T, N, M> {
    fn new(p: &Problem<'_, T, N, M>) -> Self {
        let inf = p.set.inf_bound;
        let n_eq = p.data.n_eq.min(M);
        let mut s = Self {
            hi_b: [T::MAX; N],
            lo_b: [-T::MAX; N],
            hi_g: [T::MAX; M],
        };
        for i in 0..N {
            let (lo, hi) = (p.lb[i], p.ub[i]);
            if hi < inf {
                s.hi_b[i] = hi;
            }
            if lo > -inf {
                s.lo_b[i] = lo;
            }
        }
        for i in 0..M {
            let wi = p.w[i];
            if i < n_eq || wi < inf {
                s.hi_g[i] = wi;
            }
        }
        s
    }
}

// ---------------------------------------------------------------------------------------
// Per-solve problem view
// ---------------------------------------------------------------------------------------

/// Finite sides of one constraint.
#[derive(Clone, Copy)]
struct Limits<T> {
    lo: Option<T>,
    hi: Option<T>,
    eq: bool,
}

struct Problem<'p, T, const N: usize, const M: usize> {
    data: &'p QpData<'p, T, N, M>,
    f: &'p [T; N],
    w: &'p [T; M],
    lb: &'p [T; N],
    ub: &'p [T; N],
    set: &'p Settings<T>,
    /// A v of every constraint row (bounds `pv_b`, rows `pv_g`), v = R⁻ᵀ f, when
    /// `pv_kept` (always with a Gram table; zeros otherwise).
    pv_b: &'p [T; N],
    pv_g: &'p [T; M],
    /// Whether `pv_b`/`pv_g` hold A v ([`Setup::av_kept`]).
    pv_kept: bool,
    /// [`Setup::proof`], kept only with `pv_kept` from the setup.
    proof: Option<RowProof<'p, T, N, M>>,
}

impl<'p, T: Real, const N: usize, const M: usize> Problem<'p, T, N, M> {
    fn row(&self, idx: usize) -> Option<&'p [T; N]> {
        self.data.row(idx)
    }

    /// aᵢ·v for constraint `idx` with row `a`: from `pv_b`/`pv_g` (the same dot product,
    /// formed once per solve, or supplied by [`solve_with_setup`]) when `pv_kept`.
    fn row_dot_v(&self, idx: usize, a: &[T; N], v: &[T; N]) -> T {
        if self.pv_kept {
            let kept = if idx < N {
                self.pv_b.get(idx)
            } else {
                self.pv_g.get(idx - N)
            };
            if let Some(x) = kept {
                return *x;
            }
        }
        dot_from(a, v, row_start::<N>(idx))
    }

    fn limits(&self, idx: usize) -> Option<Limits<T>> {
        let inf = self.set.inf_bound;
        if idx < N {
            let lo = *self.lb.get(idx)?;
            let hi = *self.ub.get(idx)?;
            let lo = (lo > -inf).then_some(lo);
            let hi = (hi < inf).then_some(hi);
            let eq = matches!((lo, hi), (Some(a), Some(b)) if a == b);
            Some(Limits { lo, hi, eq })
        } else {
            let i = idx - N;
            let wi = *self.w.get(i)?;
            if i < self.data.n_eq {
                Some(Limits {
                    lo: Some(wi),
                    hi: Some(wi),
                    eq: true,
                })
            } else {
                Some(Limits {
                    lo: None,
                    hi: (wi < inf).then_some(wi),
                    eq: false,
                })
            }
        }
    }

    fn inputs_valid(&self) -> bool {
        let inf = self.set.inf_bound;
        if !self.set.is_valid() || self.data.n_eq > M {
            return false;
        }
        if self.data.gram.is_some_and(|g| g.len() != gram_len(N, M)) {
            return false;
        }
        if !self
            .data
            .mirror
            .fits(N, M, self.data.n_eq, self.data.gram.is_some())
        {
            return false;
        }
        // Every test of every entry, combined without a branch per entry (the inputs are
        // valid in the common case, where an early exit saves nothing): the loops vectorise.
        let mut probe = FiniteProbe::<T>::new();
        for x in [self.f, self.lb, self.ub] {
            probe.feed(x);
        }
        probe.feed(self.w);
        let mut ok = probe.all_finite();
        for (lo, hi) in self.lb.iter().zip(self.ub.iter()) {
            let (lo, hi) = (*lo, *hi);
            ok &= (lo <= hi) & (lo < inf) & (hi > -inf);
        }
        let (w_eq, w_ineq) = self.w.split_at(self.data.n_eq.min(M));
        for wi in w_eq {
            ok &= (*wi > -inf) & (*wi < inf);
        }
        for wi in w_ineq {
            ok &= *wi > -inf;
        }
        ok
    }
}

/// x ← L⁻¹ x on rows `from..n` (n = |W|), rows below `from` already solved: xₖ ← xₖ −
/// Σ_{j<k} Lₖⱼ xⱼ, each sum in increasing j (the row-by-row substitution, bit for bit),
/// four rows at a time so that their four sums run side by side (one load of xⱼ for
/// four products, no chain of dependent additions across the rows).
fn forward_rows<T: Real, const N: usize>(l: &[[T; N]; N], n: usize, x: &mut [T; N], from: usize) {
    let n = n.min(N);
    let mut k = from;
    while k + 4 <= n {
        let (Some(r0), Some(r1), Some(r2), Some(r3)) =
            (l.get(k), l.get(k + 1), l.get(k + 2), l.get(k + 3))
        else {
            return;
        };
        let Some(xs) = x.get_mut(..k + 4) else {
            return;
        };
        let (done, block) = xs.split_at_mut(k);
        let [b0, b1, b2, b3] = block else {
            return;
        };
        let (mut s0, mut s1, mut s2, mut s3) = (*b0, *b1, *b2, *b3);
        for ((((xj, a0), a1), a2), a3) in done.iter().zip(r0).zip(r1).zip(r2).zip(r3) {
            s0 -= *a0 * *xj;
            s1 -= *a1 * *xj;
            s2 -= *a2 * *xj;
            s3 -= *a3 * *xj;
        }
        // The triangle inside the block, in the same order.
        let (Some(l10), Some(l20), Some(l21), Some(l30), Some(l31), Some(l32)) = (
            r1.get(k),
            r2.get(k),
            r2.get(k + 1),
            r3.get(k),
            r3.get(k + 1),
            r3.get(k + 2),
        ) else {
            return;
        };
        s1 -= *l10 * s0;
        s2 -= *l20 * s0;
        s2 -= *l21 * s1;
        s3 -= *l30 * s0;
        s3 -= *l31 * s1;
        s3 -= *l32 * s2;
        (*b0, *b1, *b2, *b3) = (s0, s1, s2, s3);
        k += 4;
    }
    for kk in k..N {
        if kk >= n {
            break;
        }
        let mut acc = x[kk];
        let lk = &l[kk];
        for j in 0..kk {
            acc -= lk[j] * x[j];
        }
        x[kk] = acc;
    }
}

/// x ← L⁻ᵀ x on the first n entries (see [`Workspace::back_solve`]); a free function so
/// that λ* is solved in place in the workspace.
fn back_solve_rows<T: Real, const N: usize>(l: &[[T; N]; N], n: usize, x: &mut [T; N]) {
    let mut k = n.min(N);
    while k >= 4 {
        let (Some(ra), Some(rb), Some(rc), Some(rd)) =
            (l.get(k - 1), l.get(k - 2), l.get(k - 3), l.get(k - 4))
        else {
            return;
        };
        let Some(xs) = x.get_mut(..k) else {
            return;
        };
        let (rest, block) = xs.split_at_mut(k - 4);
        let [xd, xc, xb, xa] = block else {
            return;
        };
        let (Some(lab), Some(lac), Some(lad), Some(lbc), Some(lbd), Some(lcd)) = (
            ra.get(k - 2),
            ra.get(k - 3),
            ra.get(k - 4),
            rb.get(k - 3),
            rb.get(k - 4),
            rc.get(k - 4),
        ) else {
            return;
        };
        let a = *xa;
        *xb -= *lab * a;
        let b = *xb;
        *xc -= *lac * a;
        *xc -= *lbc * b;
        let c = *xc;
        *xd -= *lad * a;
        *xd -= *lbd * b;
        *xd -= *lcd * c;
        let d = *xd;
        for ((((xj, pa), pb), pc), pd) in rest.iter_mut().zip(ra).zip(rb).zip(rc).zip(rd) {
            *xj = (((*xj - *pa * a) - *pb * b) - *pc * c) - *pd * d;
        }
        k -= 4;
    }
    while k >= 1 {
        let Some(ra) = l.get(k - 1) else {
            return;
        };
        let Some(xs) = x.get_mut(..k) else {
            return;
        };
        let (rest, last) = xs.split_at_mut(k - 1);
        let [xa] = last else {
            return;
        };
        let a = *xa;
        for (xj, pa) in rest.iter_mut().zip(ra) {
            *xj -= *pa * a;
        }
        k -= 1;
    }
}

/// [`all_finite`] over several slices with one final test: the four partial sums of xᵢ·0
/// run on from slice to slice (order does not matter: every finite term is ±0, and a NaN
/// stays NaN), so that the slices cost no reduction and no test each.
struct FiniteProbe<T> {
    sums: [T; 4],
}

impl<T: Real> FiniteProbe<T> {
    fn new() -> Self {
        Self { sums: [T::ZERO; 4] }
    }

    /// Add xᵢ·0 of every entry of `x` to the partial sums (entry i to sum i mod 4 of the
    /// groups of four, the rest to the first ones).
    #[inline(always)]
    fn feed(&mut self, x: &[T]) {
        let chunks = x.chunks_exact(4);
        let rest = chunks.remainder();
        let [s0, s1, s2, s3] = &mut self.sums;
        for q in chunks {
            if let [a, b, c, d] = q {
                *s0 += *a * T::ZERO;
                *s1 += *b * T::ZERO;
                *s2 += *c * T::ZERO;
                *s3 += *d * T::ZERO;
            }
        }
        for (s, a) in [s0, s1, s2].into_iter().zip(rest) {
            *s += *a * T::ZERO;
        }
    }

    /// Whether every entry fed so far is finite (the sums are exactly zero).
    fn all_finite(&self) -> bool {
        let [s0, s1, s2, s3] = self.sums;
        (s0 + s1) + (s2 + s3) == T::ZERO
    }
}

/// Whether every entry of `x` is finite, without a branch per entry: Σ xᵢ·0 is 0 exactly
/// then (x·0 is NaN for an infinite or NaN x), summed in four partial sums (order does not
/// matter: every finite term is ±0) so that it vectorises.
#[inline]
fn all_finite<T: Real>(x: &[T]) -> bool {
    let (mut s0, mut s1, mut s2, mut s3) = (T::ZERO, T::ZERO, T::ZERO, T::ZERO);
    let chunks = x.chunks_exact(4);
    let rest = chunks.remainder();
    for q in chunks {
        if let [a, b, c, d] = q {
            s0 += *a * T::ZERO;
            s1 += *b * T::ZERO;
            s2 += *c * T::ZERO;
            s3 += *d * T::ZERO;
        }
    }
    let mut s = (s0 + s1) + (s2 + s3);
    for a in rest {
        s += *a * T::ZERO;
    }
    s == T::ZERO
}

#[inline]
fn dot<T: Real, const N: usize>(a: &[T; N], b: &[T; N]) -> T {
    dot_from(a, b, 0)
}

/// Σⱼ aⱼbⱼ over j ≥ `start` (the leading entries of a bound row of R⁻¹ are zero).
#[inline]
fn dot_from<T: Real, const N: usize>(a: &[T; N], b: &[T; N], start: usize) -> T {
    // A plain index loop (j < N is evident, no bounds checks): `zip().skip()` compiles
    // to a slower loop on thumbv7em.
    let mut s = T::ZERO;
    for j in start..N {
        s += a[j] * b[j];
    }
    s
}

/// [`dot_from`] of four rows `a` with the same `b` from their own `start`s, side by side:
/// each sum runs in increasing j from `T::ZERO` as there, so every result is bit for bit
/// that dot product, but the four chains of dependent additions overlap (one load of bⱼ for
/// four products) instead of each waiting for the previous row's.
#[inline]
fn dot_from4<T: Real, const N: usize>(a: [&[T; N]; 4], b: &[T; N], start: [usize; 4]) -> [T; 4] {
    let hi = start.iter().fold(0, |m, s| m.max(*s)).min(N);
    let mut s = [T::ZERO; 4];
    // Each row's own entries before the common part (none for rows of M).
    for ((sr, ar), st) in s.iter_mut().zip(a.iter()).zip(start.iter()) {
        for j in *st..hi {
            *sr += ar[j] * b[j];
        }
    }
    let [a0, a1, a2, a3] = a;
    let (Some(bt), Some(t0), Some(t1), Some(t2), Some(t3)) = (
        b.get(hi..),
        a0.get(hi..),
        a1.get(hi..),
        a2.get(hi..),
        a3.get(hi..),
    ) else {
        return [T::NAN; 4];
    };
    let [mut s0, mut s1, mut s2, mut s3] = s;
    for ((((bj, x0), x1), x2), x3) in bt.iter().zip(t0).zip(t1).zip(t2).zip(t3) {
        s0 += *x0 * *bj;
        s1 += *x1 * *bj;
        s2 += *x2 * *bj;
        s3 += *x3 * *bj;
    }
    [s0, s1, s2, s3]
}

/// [`dot_from4`] and, for each row, Σⱼ|aⱼbⱼ| over the same entries, summed in the same
/// order (the rounding bound of the dot product). Always inlined: its callers' loops
/// run a few times per solve, where a call per group of four rows costs more than it saves.
/// Rows i … i + 3 of a table, `None` past its end: the groups of four of
/// [`dot_from4`] and [`dot_mag_from4`].
#[inline(always)]
fn four_rows<T, const C: usize>(rows: &[[T; C]], i: usize) -> Option<[&[T; C]; 4]> {
    match rows.get(i..i.checked_add(4)?)? {
        [r0, r1, r2, r3] => Some([r0, r1, r2, r3]),
        _ => None,
    }
}

#[inline(always)]
fn dot_mag_from4<T: Real, const N: usize>(
    a: [&[T; N]; 4],
    b: &[T; N],
    start: [usize; 4],
) -> ([T; 4], [T; 4]) {
    let hi = start.iter().fold(0, |m, s| m.max(*s)).min(N);
    let mut s = [T::ZERO; 4];
    let mut g = [T::ZERO; 4];
    // Each row's own entries before the common part (none for rows of M).
    for (((sr, gr), ar), st) in s
        .iter_mut()
        .zip(g.iter_mut())
        .zip(a.iter())
        .zip(start.iter())
    {
        for j in *st..hi {
            let t = ar[j] * b[j];
            *sr += t;
            *gr += t.abs();
        }
    }
    let [a0, a1, a2, a3] = a;
    let (Some(bt), Some(t0), Some(t1), Some(t2), Some(t3)) = (
        b.get(hi..),
        a0.get(hi..),
        a1.get(hi..),
        a2.get(hi..),
        a3.get(hi..),
    ) else {
        return ([T::NAN; 4], [T::NAN; 4]);
    };
    let [mut s0, mut s1, mut s2, mut s3] = s;
    let [mut g0, mut g1, mut g2, mut g3] = g;
    for ((((bj, x0), x1), x2), x3) in bt.iter().zip(t0).zip(t1).zip(t2).zip(t3) {
        let (p0, p1, p2, p3) = (*x0 * *bj, *x1 * *bj, *x2 * *bj, *x3 * *bj);
        s0 += p0;
        s1 += p1;
        s2 += p2;
        s3 += p3;
        g0 += p0.abs();
        g1 += p1.abs();
        g2 += p2.abs();
        g3 += p3.abs();
    }
    ([s0, s1, s2, s3], [g0, g1, g2, g3])
}

/// `out[i]` = [`dot_from`]`(rows[i], x, sᵢ)` for every row, with sᵢ = i when `triangular`
/// (the rows of the upper-triangular R⁻¹) and 0 otherwise: bit for bit those dot
/// products, four rows at a time ([`dot_from4`]).
fn rows_dot<T: Real, const N: usize, const R: usize>(
    rows: &[[T; N]; R],
    x: &[T; N],
    triangular: bool,
    out: &mut [T; R],
) {
    let start = |i: usize| if triangular { i } else { 0 };
    let mut i = 0usize;
    while i + 4 <= R {
        let (Some(four), Some(o)) = (four_rows(rows, i), out.get_mut(i..i + 4)) else {
            return;
        };
        let st = [start(i), start(i + 1), start(i + 2), start(i + 3)];
        o.copy_from_slice(&dot_from4(four, x, st));
        i += 4;
    }
    for k in i..R {
        out[k] = dot_from(&rows[k], x, start(k));
    }
}

/// The state of [`Workspace::gram_values`] between its passes: the next working-set
/// position `w`, and −A v (`base`) until the first pass has started from it.
struct GramPass<'a, 'p, T, const N: usize, const M: usize> {
    ws: &'a Workspace<T, N, M>,
    g: &'a [T],
    w: usize,
    base: Option<(&'p [T; N], &'p [T; M])>,
    /// Stand-ins for the rows of an array being built (never read: any failure is `Err`).
    placeholder: (&'p [T; N], &'p [T; M]),
    zb: &'a mut [T; N],
    gz: &'a mut [T; M],
    /// The bounds' values formed: the first `bounds` (N, or 0 for none).
    bounds: usize,
    /// The rows' values formed: `rows.0..rows.1` (all but the mirrored ones, or only
    /// those).
    rows: (usize, usize),
}

impl<'a, 'p: 'a, T: Real, const N: usize, const M: usize> GramPass<'a, 'p, T, N, M> {
    /// Row `act[w]` of G_all (width N + M: the bounds' entries, then the rows') split
    /// there, and its coefficient σ_w λ*_w.
    fn entry(&self, w: usize) -> Result<(&'a [T; N], &'a [T; M], T), ()> {
        let ws = self.ws;
        let (Some(&col), Some(&upper), Some(&lam)) =
            (ws.act.get(w), ws.upper.get(w), ws.lam_star.get(w))
        else {
            return Err(());
        };
        let c = sign::<T>(upper) * lam;
        // One length test per half (the rows' entries follow the bounds').
        let start = col.checked_mul(N.saturating_add(M)).ok_or(())?;
        let (row_b, rest) = self
            .g
            .get(start..)
            .and_then(<[T]>::split_first_chunk::<N>)
            .ok_or(())?;
        let (row_g, _) = rest.split_first_chunk::<M>().ok_or(())?;
        Ok((row_b, row_g, c))
    }

    /// One pass over the values: `Q` groups of four rows and then `S` single rows, from
    /// position `w` on (4Q + S rows).
    fn run<const Q: usize, const S: usize>(&mut self) -> Result<(), ()> {
        let (pb, pg) = self.placeholder;
        let (mut quads_b, mut quads_g, mut quads_c) =
            ([[pb; 4]; Q], [[pg; 4]; Q], [[T::ZERO; 4]; Q]);
        let (mut singles_b, mut singles_g, mut singles_c) = ([pb; S], [pg; S], [T::ZERO; S]);
        let mut w = self.w;
        for q in 0..Q {
            for j in 0..4 {
                (quads_b[q][j], quads_g[q][j], quads_c[q][j]) = self.entry(w)?;
                w = w.saturating_add(1);
            }
        }
        for s in 0..S {
            (singles_b[s], singles_g[s], singles_c[s]) = self.entry(w)?;
            w = w.saturating_add(1);
        }
        self.w = w;
        let base = self.base.take();
        sub_rows(
            self.zb,
            (0, self.bounds),
            base.map(|b| b.0),
            &quads_b,
            &quads_c,
            &singles_b,
            &singles_c,
        );
        sub_rows(
            self.gz,
            self.rows,
            base.map(|b| b.1),
            &quads_g,
            &quads_c,
            &singles_g,
            &singles_c,
        );
        Ok(())
    }
}

/// One pass of the Gram scan over the values `from..to` of `L`: outᵢ ← xᵢ − t₀ − t₁ − … (left to right)
/// with xᵢ = −baseᵢ (with a `base`) or outᵢ, one term (c₀r₀ᵢ + c₁r₁ᵢ) + (c₂r₂ᵢ + c₃r₃ᵢ)
/// per group of `quads` (coefficients `quads_c`), then one term c rᵢ per entry of
/// `singles` (coefficients `singles_c`): the same operations
/// in the same order as one pass per group and per single row (bit for bit), with one
/// load and store of each value.
#[inline]
fn sub_rows<T: Real, const L: usize, const Q: usize, const S: usize>(
    out: &mut [T; L],
    (from, to): (usize, usize),
    base: Option<&[T; L]>,
    quads: &[[&[T; L]; 4]; Q],
    quads_c: &[[T; 4]; Q],
    singles: &[&[T; L]; S],
    singles_c: &[T; S],
) {
    let to = to.min(L);
    // Entry i of a row, NaN outside it (never: every row has L > i entries). Where the
    // closure is inlined into the loops below, which bound i by `to` ≤ L, the test folds
    // away; where it is not (thumbv7em keeps it out of line), it is a test, not a panic.
    let at = |r: &[T; L], i: usize| r.get(i).copied().unwrap_or(T::NAN);
    let terms = |i: usize, mut x: T| -> T {
        for ([r0, r1, r2, r3], [c0, c1, c2, c3]) in quads.iter().zip(quads_c) {
            x -= (*c0 * at(r0, i) + *c1 * at(r1, i)) + (*c2 * at(r2, i) + *c3 * at(r3, i));
        }
        for (r, c) in singles.iter().zip(singles_c) {
            x -= *c * at(r, i);
        }
        x
    };
    match base {
        Some(b) => {
            for i in from..to {
                out[i] = terms(i, -b[i]);
            }
        }
        None => {
            for i in from..to {
                out[i] = terms(i, out[i]);
            }
        }
    }
}

/// The values of the mirrored rows (see [`Mirror`]) from their partners' and the shared
/// variable's: gzₘ₋ₚ₊ₖ = κ zbⱼ − gzₘ₋₂ₚ₊ₖ (k < P). Nothing for P = 0 or a declaration
/// outside the arrays (the solve has refused those: [`Mirror`]).
#[inline]
fn mirror_values<T: Real, const N: usize, const M: usize>(
    mirror: &Mirror<T>,
    zb: &[T; N],
    gz: &mut [T; M],
) {
    let pairs = mirror.pairs;
    if pairs == 0 {
        return;
    }
    let (Some(&shared), Some(mid)) = (zb.get(mirror.var), M.checked_sub(pairs)) else {
        return;
    };
    let term = mirror.coef * shared;
    let Some((head, mirrored)) = gz.split_at_mut_checked(mid) else {
        return;
    };
    let Some(partners) = mid.checked_sub(pairs).and_then(|first| head.get(first..)) else {
        return;
    };
    for (b, a) in mirrored.iter_mut().zip(partners) {
        *b = term - *a;
    }
}

#[inline]
fn sign<T: Real>(upper: bool) -> T {
    if upper { T::ONE } else { -T::ONE }
}

// ---------------------------------------------------------------------------------------
// Solver
// ---------------------------------------------------------------------------------------

/// Solve the QP described in the [module docs](self).
///
/// * `data`: constant problem data; `f`: linear cost (N); `w`: row right-hand sides (M);
///   `lb`, `ub`: simple bounds (N), with the sentinel convention of the module docs.
/// * `ws`: the caller's workspace. Its working set from the previous solve is the warm
///   start (call [`Workspace::reset`] for a cold start); a corrupted workspace (non-finite
///   values, bad indices) is detected and cleared automatically.
///
/// On return the primal solution is [`Workspace::z`] and the final working set is
/// available through [`Workspace::active`]. Never panics, never allocates; the number of
/// working-set changes is capped by [`Settings::max_iter`].
pub fn solve<T: Real, const N: usize, const M: usize>(
    data: &QpData<'_, T, N, M>,
    f: &[T; N],
    w: &[T; M],
    lb: &[T; N],
    ub: &[T; N],
    settings: &Settings<T>,
    ws: &mut Workspace<T, N, M>,
) -> SolveInfo<T> {
    // Invalid inputs are rejected by `solve_with_setup` before anything is touched.
    // v = R⁻ᵀ f (row i of R⁻¹ is zero before its diagonal).
    let mut v = [T::ZERO; N];
    for (i, (ri, fi)) in data.r_inv.iter().zip(f.iter()).enumerate() {
        for j in i..N {
            v[j] += ri[j] * *fi;
        }
    }
    let mut av_bound = [T::ZERO; N];
    let mut av_row = [T::ZERO; M];
    if data.gram.is_some() {
        rows_dot(data.r_inv, &v, true, &mut av_bound);
        rows_dot(data.m, &v, false, &mut av_row);
    }
    let (bound_weight, row_weight) = row_weights(data);
    let setup = Setup {
        v,
        av_bound,
        av_row,
        av_kept: data.gram.is_some(),
        bound_weight: &bound_weight,
        row_weight: &row_weight,
        proof: None,
    };
    solve_with_setup(data, f, w, lb, ub, settings, &setup, ws)
}

/// The per-solve quantities [`solve`] forms before its first iteration, supplied by a
/// caller that has them cheaper (the generated controller forms them from maps affine in
/// its parameter, `fast::SetupMaps`, precomputed by the generator).
#[derive(Clone, Copy, Debug)]
pub struct Setup<'a, T, const N: usize, const M: usize> {
    /// v = R⁻ᵀ f (N), in the units of u (√cost).
    pub v: [T; N],
    /// A v of the bound rows: (R⁻¹ v)ₖ = (H⁻¹ f)ₖ (N), units of z.
    pub av_bound: [T; N],
    /// A v of the general rows: (M v)ᵢ = (G H⁻¹ f)ᵢ (M), units of w.
    pub av_row: [T; M],
    /// Whether `av_bound`/`av_row` hold A v (then every aₖ·v of the solve, the Gram scan's
    /// seed and each d_W entry, is read from them); `false`: formed from the rows.
    pub av_kept: bool,
    /// 1/‖aₖ‖² of the bound rows (row k of R⁻¹), N, dimensionless, finite and > 0
    /// (`T::MAX` for a zero row): the weights of the normalised choice of the
    /// constraint to add (see `Workspace::set_row_weights`).
    pub bound_weight: &'a [T; N],
    /// 1/‖mᵢ‖² of the general rows, M, as `bound_weight`.
    pub row_weight: &'a [T; M],
    /// The data of the cheaper final check (see [`RowProof`]); `None`: every row outside
    /// W is checked from its row at z.
    pub proof: Option<RowProof<'a, T, N, M>>,
}

/// What lets the final check behind [`Status::Solved`] take a row's value from the Gram
/// table instead of its dot product with u − v (see `Workspace::most_violated`): the row
/// norms and a bound on the rounding of v and A v. Requires `av_kept` and a Gram table.
#[derive(Clone, Copy, Debug)]
pub struct RowProof<'a, T, const N: usize, const M: usize> {
    /// ‖rₖ‖₂ of the rows of R⁻¹, N, rounded up (dimensionless).
    pub bound_norm: &'a [T; N],
    /// ‖mᵢ‖₂ of the rows of M, M, rounded up.
    pub row_norm: &'a [T; M],
    /// (2·NX + N + 8)·q with q ≥ ‖|V| |p| + |v₀|‖₂ (units of v), NX the parameter's
    /// length: with v = V p + v₀ and A v formed from the maps, their rounding changes
    /// row k's value by at most ε·‖aₖ‖ times this (see `Workspace::rows_proven_by_gram`).
    pub v_error: T,
}

/// The weights 1/‖aₖ‖² of every constraint row of `data` (bounds, rows), as
/// [`Setup::bound_weight`] and [`Setup::row_weight`]: from the Gram table's diagonal when
/// there is one (N + M divisions), otherwise from the rows.
fn row_weights<T: Real, const N: usize, const M: usize>(
    data: &QpData<'_, T, N, M>,
) -> ([T; N], [T; M]) {
    let weight = |nrm2: T| {
        if nrm2 > T::ZERO && nrm2.is_finite() {
            T::ONE / nrm2
        } else {
            T::MAX
        }
    };
    let mut bound_weight = [T::ZERO; N];
    let mut row_weight = [T::ZERO; M];
    if let Some(g) = data.gram {
        let width = N.saturating_add(M);
        let diag = |k: usize| {
            g.get(k.saturating_mul(width).saturating_add(k))
                .copied()
                .unwrap_or(T::ZERO)
        };
        for (i, wi) in bound_weight.iter_mut().enumerate() {
            *wi = weight(diag(i));
        }
        for (i, wi) in row_weight.iter_mut().enumerate() {
            *wi = weight(diag(N.saturating_add(i)));
        }
    } else {
        for (i, (wi, ri)) in bound_weight.iter_mut().zip(data.r_inv.iter()).enumerate() {
            *wi = weight(dot_from(ri, ri, i));
        }
        for (wi, mi) in row_weight.iter_mut().zip(data.m.iter()) {
            *wi = weight(dot(mi, mi));
        }
    }
    (bound_weight, row_weight)
}

/// [`solve`] with its per-solve setup (v = R⁻ᵀ f, A v and the row weights) supplied by the
/// caller in `setup`, which must hold those quantities for this `data` and `f` (to
/// rounding): only the choice of the constraints to add and the working set's right-hand
/// sides rest on them; the status behind [`Status::Solved`] is still verified from the
/// rows at the final z. A non-finite entry of `setup` ends as [`Status::NumericalError`]
/// (the scans' finiteness checks), never as a wrong `Solved`.
#[allow(clippy::too_many_arguments)]
pub fn solve_with_setup<T: Real, const N: usize, const M: usize>(
    data: &QpData<'_, T, N, M>,
    f: &[T; N],
    w: &[T; M],
    lb: &[T; N],
    ub: &[T; N],
    settings: &Settings<T>,
    setup: &Setup<'_, T, N, M>,
    ws: &mut Workspace<T, N, M>,
) -> SolveInfo<T> {
    // The Gram scan is seeded from A v: without it in the setup, form it from the rows.
    let mut formed = None;
    if !setup.av_kept && data.gram.is_some() {
        let (mut av_bound, mut av_row) = ([T::ZERO; N], [T::ZERO; M]);
        rows_dot(data.r_inv, &setup.v, true, &mut av_bound);
        rows_dot(data.m, &setup.v, false, &mut av_row);
        formed = Some((av_bound, av_row));
    }
    let (pv_b, pv_g, pv_kept) = match &formed {
        Some((b, g)) => (b, g, true),
        None => (&setup.av_bound, &setup.av_row, setup.av_kept),
    };
    let p = Problem {
        data,
        f,
        w,
        lb,
        ub,
        set: settings,
        pv_b,
        pv_g,
        pv_kept,
        proof: if pv_kept && formed.is_none() {
            setup.proof
        } else {
            None
        },
    };
    let mut info = SolveInfo {
        status: Status::InvalidInput,
        iterations: 0,
        objective: T::ZERO,
    };
    if !p.inputs_valid() {
        return info;
    }
    if !ws.is_sane() {
        ws.reset();
    }
    let v = setup.v;
    ws.v = v;
    ws.set_row_weights(setup);

    let mut warm = ws.active_len() > 0;
    let mut budget = settings.max_iter;
    let mut unverified = true;
    let mut objective = None;
    // The normalised choice first; after a `NumericalError` (or a final point that fails
    // its check), once more, cold, with unit weights: on ill-conditioned data (cond(H)
    // near the generator's 1e7 limit) the normalised choice can end in a cycle or a
    // drifted factor where the choice by absolute violation does not (QADLITTL at
    // cond(H) = 1.4e7 in tests/tests/maros_meszaros.rs). The retry shares the budget.
    for normalised in [true, false] {
        if !normalised {
            ws.reset();
            ws.v = v;
            ws.set_unit_weights();
            warm = false;
        }
        for _attempt in 0..2 {
            let (status, iters, moved) = run(&p, ws, warm, false, budget);
            unverified = moved;
            info.iterations = info.iterations.saturating_add(iters);
            budget = budget.saturating_sub(iters);
            info.status = status;
            if status == Status::NumericalError && warm {
                // The warm start may be to blame: retry once from a cold start.
                ws.reset();
                ws.v = v;
                if normalised {
                    ws.set_row_weights(setup);
                } else {
                    ws.set_unit_weights();
                }
                warm = false;
                continue;
            }
            break;
        }
        objective = None;
        if info.status == Status::Solved {
            objective = checked_objective(&p, ws, unverified);
            if objective.is_none() {
                // The final point fails the independent check (primal feasibility of every
                // constraint, W included): the recursively updated factors have drifted.
                // Refactorise the final working set from scratch and continue once.
                let (status, iters, moved) = run(&p, ws, true, true, budget);
                info.iterations = info.iterations.saturating_add(iters);
                budget = budget.saturating_sub(iters);
                info.status = status;
                if status == Status::Solved {
                    objective = checked_objective(&p, ws, moved);
                }
            }
        }
        let failed = info.status == Status::NumericalError
            || (info.status == Status::Solved && objective.is_none());
        if !failed {
            break;
        }
    }
    match (info.status, objective) {
        (Status::Solved, Some(obj)) => info.objective = obj,
        (Status::Solved, None) => {
            info.status = Status::NumericalError;
            ws.reset();
        }
        (Status::MaxIterations, _) => {
            if !all_finite(&ws.z) {
                ws.reset();
            }
        }
        _ => ws.reset(),
    }
    info
}

/// Solve a QP whose Hessian P is only positive *semi*definite, by proximal-point
/// iterations (as DAQP does with `eps_prox`): `data` must be built from H = P + ε·I
/// (`eps` = ε > 0), and the sequence
///
/// ```text
/// z_{k+1} = argmin ½ zᵀ(P + εI)z + (f − ε z_k)ᵀz   s.t. the constraints of `solve`
/// ```
///
/// (each a warm-started [`solve`]) converges to a minimiser of ½zᵀPz + fᵀz. It stops
/// when ‖z_{k+1} − z_k‖∞ ≤ `primal_tol`·max(1, ‖z_{k+1}‖∞), where the stationarity
/// residual of the original problem is ε‖z_{k+1} − z_k‖. `settings.max_iter` caps the
/// working-set changes of all inner solves together, `max_outer` the proximal steps;
/// reaching either gives [`Status::MaxIterations`] (z = the last inner solution).
/// `objective` is ½zᵀPz + fᵀz. Any other inner status is returned as it is.
#[allow(clippy::too_many_arguments)]
pub fn solve_proximal<T: Real, const N: usize, const M: usize>(
    data: &QpData<'_, T, N, M>,
    f: &[T; N],
    w: &[T; M],
    lb: &[T; N],
    ub: &[T; N],
    settings: &Settings<T>,
    eps: T,
    max_outer: u32,
    ws: &mut Workspace<T, N, M>,
) -> SolveInfo<T> {
    let mut info = SolveInfo {
        status: Status::InvalidInput,
        iterations: 0,
        objective: T::ZERO,
    };
    if !(eps.is_finite() && eps > T::ZERO) {
        return info;
    }
    let mut z_prev = [T::ZERO; N];
    let mut inner = *settings;
    for _ in 0..max_outer {
        let mut fk = [T::ZERO; N];
        for i in 0..N {
            fk[i] = f[i] - eps * z_prev[i];
        }
        let step = solve(data, &fk, w, lb, ub, &inner, ws);
        info.iterations = info.iterations.saturating_add(step.iterations);
        inner.max_iter = inner.max_iter.saturating_sub(step.iterations);
        info.status = step.status;
        if step.status != Status::Solved {
            return info;
        }
        let z = ws.z();
        let (mut dz, mut zmax, mut cross, mut sq) = (T::ZERO, T::ONE, T::ZERO, T::ZERO);
        for i in 0..N {
            dz = dz.max((z[i] - z_prev[i]).abs());
            zmax = zmax.max(z[i].abs());
            cross += z_prev[i] * z[i];
            sq += z[i] * z[i];
        }
        // ½zᵀPz + fᵀz = [½zᵀ(P + εI)z + f_kᵀz] + ε z_kᵀz − ½ε‖z‖².
        let objective = step.objective + eps * cross - T::HALF * eps * sq;
        z_prev = *z;
        if dz <= settings.primal_tol * zmax {
            info.objective = objective;
            return info;
        }
    }
    info.status = Status::MaxIterations;
    info
}

/// The check behind every [`Status::Solved`]: z (recomputed from the final u) is finite
/// and violates no constraint, in the working set or not, by more than `primal_tol`.
/// (Dual feasibility holds by construction: the reported multipliers are clipped at 0.)
/// Returns the objective if the check passes.
///
/// When the final refinement left u alone (`moved = false`, see [`refine`]) the point
/// is the one the last scan found feasible outside W, and W's residuals were within
/// `primal_tol`: only finiteness is checked, at no extra cost.
fn checked_objective<T: Real, const N: usize, const M: usize>(
    p: &Problem<'_, T, N, M>,
    ws: &mut Workspace<T, N, M>,
    moved: bool,
) -> Option<T> {
    if !moved {
        // z was formed at this very u before the final scan (u is unchanged since).
        let objective = ws.objective_at_z(p);
        let ok = objective.is_finite() && all_finite(&ws.z);
        return ok.then_some(objective);
    }
    let mut mag = [T::ZERO; N];
    let objective = ws.primal_z_with_magnitudes(p, &mut mag);
    let ok =
        objective.is_finite() && all_finite(&ws.z) && ws.max_violation(p, &mag) <= p.set.primal_tol;
    ok.then_some(objective)
}

/// Rebuild the working set (equalities, then the warm entries) and iterate.
///
/// With `warm` and not `refactor`, a kept factor of the previous W is reused as it is
/// (it depends only on W, since H and the rows are constant): only d_W is recomputed
/// (|W| dot products), unless W's equalities changed or the factor was updated
/// recursively since it was last built from scratch (then it is rebuilt once).
fn run<T: Real, const N: usize, const M: usize>(
    p: &Problem<'_, T, N, M>,
    ws: &mut Workspace<T, N, M>,
    warm: bool,
    refactor: bool,
    max_iter: u32,
) -> (Status, u32, bool) {
    let mut warm = warm;
    if warm && !refactor && ws.factor_reusable(p) {
        // Decide on the kept factor (|W|² multiply-adds) whether the warm start is stale,
        // before paying for a rebuild (Σₖ k·N, the bulk of a refused warm start's cost
        // otherwise): a factor updated recursively since it was built is still one of
        // A_W A_Wᵀ, to its drift, which only matters at the threshold of the test.
        if !ws.refresh_rhs(p) {
            return (Status::NumericalError, 0, true);
        }
        if ws.warm_start_stale(p) {
            warm = false;
        } else if ws.updates == 0 {
            return iterate(p, ws, max_iter);
        }
    }
    let n_prev = if warm { ws.active_len() } else { 0 };
    let prev_act = ws.act;
    let prev_upper = ws.upper;
    ws.clear_working_set();
    // Equalities first: bounds with lb = ub, then the first n_eq rows. Dependent ones are
    // skipped here (they re-enter through the violation check if inconsistent).
    let n_eq = p.data.n_eq.min(M);
    for idx in (0..N).chain(N..N.saturating_add(n_eq)) {
        let is_eq = p.limits(idx).is_some_and(|l| l.eq);
        if is_eq && matches!(ws.try_add(p, idx, true), AddOutcome::Numerical) {
            return (Status::NumericalError, 0, true);
        }
    }
    for (&idx, &up) in prev_act.iter().zip(prev_upper.iter()).take(n_prev) {
        if ws.is_marked(idx) {
            continue;
        }
        if matches!(ws.try_add(p, idx, up), AddOutcome::Numerical) {
            return (Status::NumericalError, 0, true);
        }
    }
    ws.updates = 0;
    if warm && !refactor && ws.warm_start_stale(p) {
        // Refused: the same working set a cold start begins with (the equalities only).
        ws.clear_working_set();
        for idx in (0..N).chain(N..N.saturating_add(n_eq)) {
            let is_eq = p.limits(idx).is_some_and(|l| l.eq);
            if is_eq && matches!(ws.try_add(p, idx, true), AddOutcome::Numerical) {
                return (Status::NumericalError, 0, true);
            }
        }
        ws.updates = 0;
    }
    iterate(p, ws, max_iter)
}

/// A warm start is refused (the solve starts cold) when more than 1/`STALE_WARM_START_DIVISOR`
/// of its inequality entries have a negative multiplier λ* at the new data, or when
/// clipping those at zero loses more than half of λ*'s dual value (see
/// `Workspace::warm_start_stale`).
pub const STALE_WARM_START_DIVISOR: usize = 2;

impl<T: Real, const N: usize, const M: usize> Workspace<T, N, M> {
    /// Is the factorised warm working set stale at this solve's data (d_W set)? It is when
    /// more than half ([`STALE_WARM_START_DIVISOR`]) of its inequality entries have
    /// λ*ₖ < −`dual_tol` on it (or a NaN). The iteration starts at λ = 0, where each of
    /// those leaves W by a step of length zero, one working-set change each, and most of
    /// them re-enter later (on the shipped design's certificate: all 41 entries of a full
    /// working set dropped, then 34 of them re-added): at least 2 changes per wrong sign,
    /// against about |W| additions from a cold start. A working set with fewer wrong signs
    /// (the common warm start along a closed loop) is kept, unless clipping its wrong
    /// signs at zero loses more than half of λ*'s dual value
    /// ([`Self::clipped_warm_start_poor`]). Cost: one LDLᵀ solve (|W|² multiply-adds),
    /// and with 0 < wrong signs ≤ |W|/2 one product δᵀKδ (≤ |W|²/4).
    fn warm_start_stale(&mut self, p: &Problem<'_, T, N, M>) -> bool {
        let n = self.active_len();
        self.solve_lam_star();
        self.lam_star_fresh = true;
        let ls = &self.lam_star;
        let mut negative = 0usize;
        for k in 0..N {
            if k >= n {
                break;
            }
            // A NaN counts as wrong: the cold start's own checks then handle the data.
            let wrong = !matches!(
                ls[k].partial_cmp(&-p.set.dual_tol),
                Some(core::cmp::Ordering::Greater | core::cmp::Ordering::Equal)
            );
            if !self.eq[k] && wrong {
                negative += 1;
            }
        }
        if negative.saturating_mul(STALE_WARM_START_DIVISOR) > n {
            return true;
        }
        negative > 0 && self.clipped_warm_start_poor(p.set.dual_tol)
    }

    /// Does clipping λ* at zero lose more than half of its dual value? With the dual
    /// objective q(λ) = −½λᵀKλ − d_Wᵀλ on W (K = A_W A_Wᵀ = LDLᵀ), maximised at λ* with
    /// q(λ*) = −½d_Wᵀλ*, the clipped point λ⁺ = λ* + δ, δ = max(0, −λ*) on the
    /// inequalities, has q(λ⁺) = q(λ*) − ½δᵀKδ, since Kλ* = −d_W: it is dual feasible,
    /// a lower bound on the optimum the warm start begins with. When
    /// q(λ⁺) < ½q(λ*) (δᵀKδ > q(λ*); also on a NaN) a few wrong signs carry most of the
    /// dual value and the warm W is a poor start (on the issue-10 batches: warm 136
    /// iterations against 66 cold). δᵀKδ = Σₖ dₖ(Lᵀδ)ₖ², (Lᵀδ) accumulated over the rows
    /// with δᵣ ≠ 0 only (≤ |W|²/4 multiply-adds, as at most half of W has a wrong sign
    /// here), in `t1`. `lam_star` must be the current λ*.
    fn clipped_warm_start_poor(&mut self, dual_tol: T) -> bool {
        let n = self.active_len();
        self.t1 = [T::ZERO; N];
        let mut q_star = T::ZERO;
        for r in 0..N {
            if r >= n {
                break;
            }
            q_star -= self.dw[r] * self.lam_star[r];
            let delta_r = -self.lam_star[r];
            let wrong = matches!(
                delta_r.partial_cmp(&dual_tol),
                Some(core::cmp::Ordering::Greater)
            );
            if self.eq[r] || !wrong {
                continue;
            }
            self.t1[r] += delta_r;
            let (Some(row), Some(y)) = (self.l.get(r), self.t1.get_mut(..r)) else {
                return true;
            };
            for (yj, lrj) in y.iter_mut().zip(row.iter()) {
                *yj += *lrj * delta_r;
            }
        }
        let mut quad = T::ZERO;
        for k in 0..N {
            if k >= n {
                break;
            }
            quad += self.d[k] * self.t1[k] * self.t1[k];
        }
        // q(λ*) = −½d_Wᵀλ*; refuse when ½δᵀKδ > ½q(λ*), i.e. δᵀKδ > −½d_Wᵀλ*.
        !matches!(
            quad.partial_cmp(&(T::HALF * q_star)),
            Some(core::cmp::Ordering::Less | core::cmp::Ordering::Equal)
        )
    }
}

/// The dual active-set iteration from the current working set with λ = 0.
fn iterate<T: Real, const N: usize, const M: usize>(
    p: &Problem<'_, T, N, M>,
    ws: &mut Workspace<T, N, M>,
    max_iter: u32,
) -> (Status, u32, bool) {
    let mut iter: u32 = 0;
    // A constraint waiting to enter W (after a dependent-row step), with its multiplier.
    let mut pending: Option<(usize, bool, T)> = None;
    let mut recent = RecentAdds::<T>::new();
    // z lags u (the Gram scan does not need it): form it before returning at the cap.
    let mut z_stale = false;
    // With a Gram table u lags λ* as well (the scan reads λ* only): the last dual-feasible
    // iterate's W and λ*, from which u is formed where it is read.
    let mut lag = LaggingPrimal::<T, N>::new();
    ws.lam = [T::ZERO; N];
    // The finite sides of every constraint for the scans, once per call.
    let sides = Sides::new(p);
    // The rows' Gram values of the last Gram scan (overwritten whole by each, so zeroed
    // once per call rather than per pass).
    let mut gram_values = [T::ZERO; M];
    // Every pass either terminates or is followed by one that changes W, so this bound
    // is never the binding one; it only makes termination evident.
    let max_pass = u64::from(max_iter) * 2 + 4;
    for _ in 0..max_pass {
        if let Some((idx, up, lam0)) = pending {
            match ws.try_add(p, idx, up) {
                AddOutcome::Added => {
                    let n = ws.active_len();
                    if let Some(l) = ws.lam.get_mut(n.wrapping_sub(1)) {
                        *l = lam0;
                    }
                    pending = None;
                }
                AddOutcome::Singular => {
                    if iter >= max_iter {
                        return capped(p, ws, iter, z_stale, &mut lag);
                    }
                    lag.keep_working_set(ws);
                    match singular_step(p, ws) {
                        Some(t) => {
                            pending = Some((idx, up, lam0 + t));
                            iter += 1;
                            continue;
                        }
                        None => {
                            // The certificate's scale is the dual-feasible iterate's u.
                            if !lag.form(p, ws) {
                                return (Status::NumericalError, iter, true);
                            }
                            if infeasibility_certified(p, ws, idx, up) {
                                return (Status::Infeasible, iter, true);
                            }
                            // The dependence is numerical only (no Farkas certificate):
                            // add the constraint on its small but positive pivot.
                            if !matches!(ws.try_add_tol(p, idx, up, T::ZERO), AddOutcome::Added) {
                                return (Status::NumericalError, iter, true);
                            }
                            let n = ws.active_len();
                            if let Some(l) = ws.lam.get_mut(n.wrapping_sub(1)) {
                                *l = lam0;
                            }
                            pending = None;
                            iter += 1;
                        }
                    }
                }
                AddOutcome::Unusable | AddOutcome::Numerical => {
                    return (Status::NumericalError, iter, true);
                }
            }
        }

        // λ* = −(A_W A_Wᵀ)⁻¹ d_W.
        let n = ws.active_len();
        if !ws.lam_star_fresh {
            lag.keep_lam_star(ws);
            ws.solve_lam_star();
        }
        ws.lam_star_fresh = false;
        let ls = &ws.lam_star;
        // Branch-free (see `all_finite`): λ* is finite in the common case.
        if !all_finite(ls) {
            return (Status::NumericalError, iter, true);
        }
        // Most negative inequality multiplier.
        let mut min_lam = T::ZERO;
        for k in 0..N {
            if k >= n {
                break;
            }
            if !ws.eq[k] && ls[k] < min_lam {
                min_lam = ls[k];
            }
        }

        if min_lam >= -p.set.dual_tol {
            // Dual feasible: λ = λ*, primal point, most violated constraint.
            for k in 0..N {
                if k >= n {
                    break;
                }
                ws.lam[k] = if ws.eq[k] { ls[k] } else { ls[k].max(T::ZERO) };
            }
            // With a Gram table the candidate comes from it, at λ* (u and z are formed
            // only where read: `lag`); "nothing violated" is always decided by the scan
            // from the rows at z, so u and z are formed then (without a Gram table always).
            let mut candidate = None;
            let mut have_gram_values = false;
            if let Some(g) = p.data.gram {
                have_gram_values = true;
                match ws.most_violated_gram(p, &sides, g, &mut gram_values) {
                    Err(()) => return (Status::NumericalError, iter, true),
                    Ok(c) => candidate = c,
                }
                z_stale = candidate.is_some();
            }
            if candidate.is_some() {
                lag.record(ws);
            } else {
                lag.lagging = false;
                if !ws.primal_from_lam_star(p) {
                    return (Status::NumericalError, iter, true);
                }
                z_stale = false;
                let _ = ws.primal_z(p);
                if !all_finite(&ws.z) {
                    return (Status::NumericalError, iter, true);
                }
                match ws.most_violated(p, &sides, have_gram_values.then_some(&gram_values)) {
                    Err(()) => return (Status::NumericalError, iter, true),
                    Ok(None) => {
                        let moved = refine(p, ws);
                        return (Status::Solved, iter, moved);
                    }
                    Ok(c) => candidate = c,
                }
            }
            match candidate {
                None => return (Status::NumericalError, iter, true),
                Some((idx, up, _)) => {
                    if iter >= max_iter {
                        return capped(p, ws, iter, z_stale, &mut lag);
                    }
                    if recent.stalled(idx, up, ws.half_norm_sq_u()) {
                        return (Status::NumericalError, iter, true);
                    }
                    pending = Some((idx, up, T::ZERO));
                    iter += 1;
                }
            }
        } else {
            // Step from λ towards λ* until the first inequality multiplier reaches zero.
            if iter >= max_iter {
                return capped(p, ws, iter, z_stale, &mut lag);
            }
            let mut best: Option<(usize, T, T)> = None; // (pos, alpha, λ*)
            for k in 0..N {
                if k >= n {
                    break;
                }
                if ws.eq[k] || ls[k] >= T::ZERO {
                    continue;
                }
                let lk = ws.lam[k].max(T::ZERO);
                let alpha = lk / (lk - ls[k]);
                let better = match best {
                    None => true,
                    Some((_, a, s)) => alpha < a || (alpha == a && ls[k] < s),
                };
                if better {
                    best = Some((k, alpha, ls[k]));
                }
            }
            let Some((j, alpha, _)) = best else {
                return (Status::NumericalError, iter, true);
            };
            for k in 0..N {
                if k >= n {
                    break;
                }
                let lk = ws.lam[k] + alpha * (ls[k] - ws.lam[k]);
                ws.lam[k] = if ws.eq[k] { lk } else { lk.max(T::ZERO) };
            }
            lag.keep_working_set(ws);
            ws.remove(j);
            iter += 1;
        }
    }
    capped(p, ws, iter, z_stale, &mut lag)
}

/// The return at the iteration cap: u and z are the primal point of the last
/// dual-feasible iterate (formed now from `lag` if the Gram scan skipped them), as
/// without a Gram table.
fn capped<T: Real, const N: usize, const M: usize>(
    p: &Problem<'_, T, N, M>,
    ws: &mut Workspace<T, N, M>,
    iter: u32,
    z_stale: bool,
    lag: &mut LaggingPrimal<T, N>,
) -> (Status, u32, bool) {
    #[cfg(test)]
    if lag.lagging && lag.have_lam {
        tests::LAGGED_CAPS.with(|c| c.set(c.get() + 1));
    }
    if !lag.form(p, ws) {
        return (Status::NumericalError, iter, true);
    }
    if z_stale {
        let _ = ws.primal_z(p);
    }
    (Status::MaxIterations, iter, true)
}

/// u ← −Σₖ σₖλₖ aₖ over the first `n` entries of a working set (`act`, `upper`; aₖ a row
/// of R⁻¹ or M, σₖ = ±1 its side): the primal point of the multipliers `lam`, N·n
/// multiply-adds at most (a bound's row of R⁻¹ from its diagonal on). `false` if an
/// entry's row does not exist.
fn primal_from<T: Real, const N: usize, const M: usize>(
    p: &Problem<'_, T, N, M>,
    act: &[usize; N],
    upper: &[bool; N],
    lam: &[T; N],
    n: usize,
    u: &mut [T; N],
) -> bool {
    *u = [T::ZERO; N];
    for k in 0..N {
        if k >= n {
            break;
        }
        let Some(a) = p.row(act[k]) else {
            return false;
        };
        let c = sign::<T>(upper[k]) * lam[k];
        for j in row_start::<N>(act[k])..N {
            u[j] -= c * a[j];
        }
    }
    true
}

/// The working set W and λ* of the last dual-feasible iterate whose primal point
/// u = −A_Wᵀσλ* has not been formed (`lagging`). With a Gram table the scan chooses the
/// constraint to add from λ* alone, so [`iterate`] only notes |W| here and forms u where
/// it is read: before the final check (from the current W and λ*, still the same), before
/// the Farkas test of [`infeasibility_certified`] (which scales its margin by ‖u‖∞) and
/// at the cap ([`capped`]), by then possibly after W and λ* changed. So that u can be
/// formed then, λ* is copied before it is first overwritten (the λ* solve after the next
/// addition, N values) and W before its first removal (N indices and sides, and λ* if not
/// yet: a removal shifts the entries); an addition only appends, leaving the first |W|
/// entries alone. That is N to 3N copies per addition against the N·|W| multiply-adds of
/// forming u. u is formed from the same W and λ* by the same operations as at the iterate
/// itself ([`primal_from`]), so it is bit for bit the u the solver formed at every
/// iterate before, and every reader sees the same value. The anti-cycling guard reads
/// ½‖u‖², which it takes from λ* (see [`RecentAdds`]).
struct LaggingPrimal<T, const N: usize> {
    lagging: bool,
    /// |W| at the iterate.
    n: usize,
    /// Whether `lam_star` (else `Workspace::lam_star`) holds the iterate's λ*.
    have_lam: bool,
    /// Whether `act`, `upper` (else the workspace's) hold the iterate's W.
    have_w: bool,
    act: [usize; N],
    upper: [bool; N],
    lam_star: [T; N],
}

impl<T: Real, const N: usize> LaggingPrimal<T, N> {
    fn new() -> Self {
        Self {
            lagging: false,
            n: 0,
            have_lam: false,
            have_w: false,
            act: [0; N],
            upper: [false; N],
            lam_star: [T::ZERO; N],
        }
    }

    /// The current W and λ* are the lagging primal point's (nothing is copied yet).
    fn record<const M: usize>(&mut self, ws: &Workspace<T, N, M>) {
        self.lagging = true;
        self.n = ws.active_len();
        self.have_lam = false;
        self.have_w = false;
    }

    /// Before λ* is overwritten: keep the lagging point's λ*.
    fn keep_lam_star<const M: usize>(&mut self, ws: &Workspace<T, N, M>) {
        if self.lagging && !self.have_lam {
            self.lam_star = ws.lam_star;
            self.have_lam = true;
        }
    }

    /// Before an entry leaves W (which shifts the entries after it): keep the lagging
    /// point's W and λ*.
    fn keep_working_set<const M: usize>(&mut self, ws: &Workspace<T, N, M>) {
        self.keep_lam_star(ws);
        if self.lagging && !self.have_w {
            self.act = ws.act;
            self.upper = ws.upper;
            self.have_w = true;
        }
    }

    /// Form the lagging u into `ws.u` (nothing if u is current); `false` if a row is
    /// missing (as [`Workspace::primal_from_lam_star`]).
    fn form<const M: usize>(
        &mut self,
        p: &Problem<'_, T, N, M>,
        ws: &mut Workspace<T, N, M>,
    ) -> bool {
        if !self.lagging {
            return true;
        }
        self.lagging = false;
        let act = if self.have_w { &self.act } else { &ws.act };
        let upper = if self.have_w { &self.upper } else { &ws.upper };
        let lam = if self.have_lam {
            &self.lam_star
        } else {
            &ws.lam_star
        };
        primal_from(p, act, upper, lam, self.n, &mut ws.u)
    }
}

/// How many recent additions [`RecentAdds`] remembers.
const CYCLE_MEMORY: usize = 8;
/// Additions of the same constraint without progress that count as a cycle.
const CYCLE_REPEATS: u8 = 3;

/// Anti-cycling guard. Between two additions of the same constraint the dual objective
/// ½‖u‖² (at the primal points, where λ = λ*) must grow; in exact arithmetic it grows
/// strictly at every addition. On ill-conditioned data rounding can make nearly dependent
/// rows swap in and out forever (e.g. a bound and a row exchanging through dependent-row
/// steps, each violated by 1e-9 … 1e-7 when the other is active). A constraint re-added
/// `CYCLE_REPEATS` times with ½‖u‖² not above its value at the previous addition (to
/// 1000·ε relative) is a cycle: the solve stops with [`Status::NumericalError`] instead of
/// running to the cap.
///
/// The value is ½‖u‖² taken from λ*, −½λ*ᵀd_W ([`Workspace::half_norm_sq_u`], |W|
/// multiply-adds), not from u: with a Gram table u is not formed at an addition at all
/// (see [`LaggingPrimal`]), and forming it for the guard alone would cost the N·|W|
/// multiply-adds the lazy u saves. The two agree in exact arithmetic and differ by the
/// rounding of the λ* solve, far below the growth of a step that makes progress; in a
/// cycle both repeat to rounding, so both stall. Without a Gram table the guard takes the
/// same value (one rule for both). It changes the path only where it fires: on the
/// Maros–Meszaros runs of `tests/tests/maros_meszaros.rs`, where it stops the cycles of
/// eight ill-conditioned runs (CVXQP3_S, QADLITTL, QAFIRO, QSHARE2B; without it they run
/// to the cap, which that test rejects), every status, iteration count and error is the
/// same as with ½‖u‖² from u, and so is every iteration count of the issue-10 batches.
struct RecentAdds<T> {
    entries: [(usize, bool, T, u8); CYCLE_MEMORY],
    next: usize,
}

impl<T: Real> RecentAdds<T> {
    fn new() -> Self {
        Self {
            entries: [(usize::MAX, false, T::ZERO, 0); CYCLE_MEMORY],
            next: 0,
        }
    }

    /// Record the addition of (`idx`, `upper`) at dual objective `j`; `true` on a cycle.
    fn stalled(&mut self, idx: usize, upper: bool, j: T) -> bool {
        let slack = T::from_f64(1000.0) * T::EPS;
        for e in self.entries.iter_mut() {
            if e.0 == idx && e.1 == upper {
                if j <= e.2 + slack * e.2.abs() {
                    e.3 = e.3.saturating_add(1);
                    return e.3 >= CYCLE_REPEATS;
                }
                e.2 = j;
                e.3 = 0;
                return false;
            }
        }
        if let Some(e) = self.entries.get_mut(self.next) {
            *e = (idx, upper, j, 0);
        }
        self.next = (self.next + 1) % CYCLE_MEMORY;
        false
    }
}

/// Dependent-row step. `ws.t2[..n]` holds l for the rejected constraint a_new. Computes
/// the dependence coefficients c (A_Wᵀ c = a_new), moves λ by −t·c where t is the largest
/// step keeping the inequality multipliers ≥ 0, removes the blocking entry and returns t.
/// `None` if nothing blocks (dual unbounded: infeasible).
fn singular_step<T: Real, const N: usize, const M: usize>(
    p: &Problem<'_, T, N, M>,
    ws: &mut Workspace<T, N, M>,
) -> Option<T> {
    let n = ws.active_len();
    // c = L⁻ᵀ l, into t1.
    for k in (0..N).rev() {
        if k >= n {
            continue;
        }
        let mut s = ws.t2[k];
        for j in k + 1..N {
            if j >= n {
                break;
            }
            s -= ws.l[j][k] * ws.t1[j];
        }
        ws.t1[k] = s;
    }
    let mut best: Option<(usize, T)> = None;
    for k in 0..N {
        if k >= n {
            break;
        }
        let c = ws.t1[k];
        if ws.eq[k] || c <= p.set.zero_tol {
            continue;
        }
        let t = ws.lam[k].max(T::ZERO) / c;
        if best.is_none_or(|(_, b)| t < b) {
            best = Some((k, t));
        }
    }
    let (j, t) = best?;
    if !t.is_finite() {
        return None;
    }
    for k in 0..N {
        if k >= n {
            break;
        }
        let lk = ws.lam[k] - t * ws.t1[k];
        ws.lam[k] = if ws.eq[k] { lk } else { lk.max(T::ZERO) };
    }
    ws.remove(j);
    Some(t)
}

/// Is the unblocked dual ray of a dependent constraint a sound proof of infeasibility?
///
/// `ws.t1[..n]` holds the dependence coefficients c of the new constraint sₙ aₙ u ≤ dₙ
/// on W (from [`singular_step`], which found no inequality with cₖ > `zero_tol`). The
/// Farkas combination y = (1 on the new row, −c on W) gives rᵀu ≤ δ for every feasible u,
/// with r = sₙaₙ − Σ cₖ sₖaₖ and δ = dₙ − Σ cₖ dₖ. It proves infeasibility when δ is
/// clearly negative (by more than `primal_tol`·‖y‖₁) and the residual r is too small to
/// matter anywhere within 100 × the current ‖u‖∞: ‖r‖₁ · 100·max(1, ‖u‖∞) < −δ.
/// A dependence that is only numerical (ill-conditioned rows) fails the test, and so does
/// one where an inequality would enter with a negative multiplier (cₖ > 0). The residual
/// margin is a safeguard judged on the iterate's scale, not a proof over all of ℝⁿ: where
/// the test fails the solver goes on (adds the row on its small pivot) rather than claim
/// `Infeasible`.
fn infeasibility_certified<T: Real, const N: usize, const M: usize>(
    p: &Problem<'_, T, N, M>,
    ws: &Workspace<T, N, M>,
    idx: usize,
    upper: bool,
) -> bool {
    let (Some(a_new), Some(lim)) = (p.row(idx), p.limits(idx)) else {
        return false;
    };
    let Some(bound) = (if upper { lim.hi } else { lim.lo }) else {
        return false;
    };
    let s = sign::<T>(upper);
    let mut r = [T::ZERO; N];
    for i in 0..N {
        r[i] = s * a_new[i];
    }
    let mut delta = s * (bound + dot(a_new, &ws.v));
    let mut y1 = T::ONE;
    let n = ws.active_len();
    for k in 0..N {
        if k >= n {
            break;
        }
        let Some(a) = p.row(ws.act[k]) else {
            return false;
        };
        let c = ws.t1[k];
        // The certificate's multiplier of this entry is −c: an inequality needs −c ≥ 0. An
        // inequality with c > 0 (one `singular_step` treated as non-blocking, c ≤ zero_tol)
        // would enter with the wrong sign: no certificate then.
        if !ws.eq[k] && c > T::ZERO {
            return false;
        }
        let cs = c * sign::<T>(ws.upper[k]);
        for (ri, ai) in r.iter_mut().zip(a.iter()) {
            *ri -= cs * *ai;
        }
        delta -= c * ws.dw[k];
        y1 += c.abs();
    }
    let mut r1 = T::ZERO;
    let mut u_max = T::ONE;
    for i in 0..N {
        r1 += r[i].abs();
        u_max = u_max.max(ws.u[i].abs());
    }
    let margin = T::from_f64(100.0);
    delta.is_finite()
        && r1.is_finite()
        && -delta > p.set.primal_tol * y1
        && r1 * margin * u_max < -delta
}

/// One step of iterative refinement of λ* on the final working set, then u = −A_Wᵀλ*,
/// when needed.
///
/// If the residual A_W u − d_W is already at the rounding level of its evaluation
/// (|rₖ| ≤ 4(N+1)ε(Σⱼ|aₖⱼuⱼ| + |dₖ|)), a refinement step cannot improve z, and u is
/// left alone; if moreover every working-set constraint holds at z to `primal_tol`
/// (evaluated as aₖ(u − v) against its bound, like the scan outside W, which ran at this
/// very u), `false` is returned: z is verified at no extra cost. Otherwise the refinement
/// is applied and `true` returned: z must be checked in full.
fn refine<T: Real, const N: usize, const M: usize>(
    p: &Problem<'_, T, N, M>,
    ws: &mut Workspace<T, N, M>,
) -> bool {
    let n = ws.active_len();
    // δ solves A_W A_Wᵀ δ = A_W u − d_W.
    let mut r = [T::ZERO; N];
    let mut au_w = [T::ZERO; N];
    let mut at_rounding = true;
    let round = T::from_f64(4.0) * T::from_usize(N.saturating_add(1)) * T::EPS;
    // aₖ·u and Σⱼ|aₖⱼuⱼ| of the entries, four rows side by side (each sum in increasing j,
    // as one row at a time), then the remaining ones singly.
    let mut mag_w = [T::ZERO; N];
    let mut k = 0usize;
    while k + 4 <= n.min(N) {
        let (Some(&i0), Some(&i1), Some(&i2), Some(&i3)) = (
            ws.act.get(k),
            ws.act.get(k + 1),
            ws.act.get(k + 2),
            ws.act.get(k + 3),
        ) else {
            return true;
        };
        let (Some(a0), Some(a1), Some(a2), Some(a3)) = (p.row(i0), p.row(i1), p.row(i2), p.row(i3))
        else {
            return true;
        };
        let st = [i0, i1, i2, i3].map(row_start::<N>);
        let (au, mag) = dot_mag_from4([a0, a1, a2, a3], &ws.u, st);
        let (Some(o), Some(m)) = (au_w.get_mut(k..k + 4), mag_w.get_mut(k..k + 4)) else {
            return true;
        };
        o.copy_from_slice(&au);
        m.copy_from_slice(&mag);
        k += 4;
    }
    for k in k..N {
        if k >= n {
            break;
        }
        let Some(a) = p.row(ws.act[k]) else {
            return true;
        };
        let (mut au, mut mag) = (T::ZERO, T::ZERO);
        for j in row_start::<N>(ws.act[k])..N {
            au += a[j] * ws.u[j];
            mag += (a[j] * ws.u[j]).abs();
        }
        au_w[k] = au;
        mag_w[k] = mag;
    }
    for k in 0..N {
        if k >= n {
            break;
        }
        r[k] = sign::<T>(ws.upper[k]) * au_w[k] - ws.dw[k];
        at_rounding &= r[k].abs() <= round * (mag_w[k] + ws.dw[k].abs());
    }
    if at_rounding && ws.working_set_feasible(p, &au_w) {
        return false;
    }
    ws.ldl_solve(&mut r);
    if !r.iter().all(|x| x.is_finite()) {
        return true;
    }
    let saved = ws.lam_star;
    for k in 0..N {
        if k >= n {
            break;
        }
        ws.lam_star[k] += r[k];
    }
    if !ws.primal_from_lam_star(p) {
        ws.lam_star = saved;
        let _ = ws.primal_from_lam_star(p);
        return true;
    }
    for k in 0..N {
        if k >= n {
            break;
        }
        ws.lam[k] = if ws.eq[k] {
            ws.lam_star[k]
        } else {
            ws.lam_star[k].max(T::ZERO)
        };
    }
    true
}

// ---------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::vec::Vec;

    const INF: f64 = f64::MAX;

    // ----- host-side precomputation (what the generator does with nalgebra) -----

    /// Upper-triangular Cholesky factor R with H = RᵀR.
    fn cholesky_upper<const N: usize>(h: &[[f64; N]; N]) -> [[f64; N]; N] {
        let mut r = [[0.0; N]; N];
        for j in 0..N {
            let mut s = h[j][j];
            for k in 0..j {
                s -= r[k][j] * r[k][j];
            }
            assert!(s > 0.0, "H not positive definite");
            r[j][j] = s.sqrt();
            for i in j + 1..N {
                let mut s = h[j][i];
                for k in 0..j {
                    s -= r[k][j] * r[k][i];
                }
                r[j][i] = s / r[j][j];
            }
        }
        r
    }

    /// Inverse of an upper-triangular matrix.
    fn inv_upper<const N: usize>(r: &[[f64; N]; N]) -> [[f64; N]; N] {
        let mut x = [[0.0; N]; N];
        for c in 0..N {
            for i in (0..N).rev() {
                let mut s = if i == c { 1.0 } else { 0.0 };
                for k in i + 1..N {
                    s -= r[i][k] * x[k][c];
                }
                x[i][c] = s / r[i][i];
            }
        }
        x
    }

    struct Prob<const N: usize, const M: usize> {
        h: [[f64; N]; N],
        g: [[f64; N]; M],
        n_eq: usize,
        f: [f64; N],
        w: [f64; M],
        lb: [f64; N],
        ub: [f64; N],
    }

    struct Pre<T, const N: usize, const M: usize> {
        r_inv: [[T; N]; N],
        m: [[T; N]; M],
    }

    fn precompute<T: Real, const N: usize, const M: usize>(
        h: &[[f64; N]; N],
        g: &[[f64; N]; M],
    ) -> Pre<T, N, M> {
        let ri = inv_upper(&cholesky_upper(h));
        let mut m = [[0.0; N]; M];
        for i in 0..M {
            for j in 0..N {
                m[i][j] = (0..N).map(|k| g[i][k] * ri[k][j]).sum();
            }
        }
        Pre {
            r_inv: ri.map(|r| r.map(T::from_f64)),
            m: m.map(|r| r.map(T::from_f64)),
        }
    }

    fn objective<const N: usize>(h: &[[f64; N]; N], f: &[f64; N], z: &[f64; N]) -> f64 {
        let mut o = 0.0;
        for i in 0..N {
            o += f[i] * z[i];
            for j in 0..N {
                o += 0.5 * z[i] * h[i][j] * z[j];
            }
        }
        o
    }

    fn solve_f64<const N: usize, const M: usize>(
        p: &Prob<N, M>,
        settings: &Settings<f64>,
        ws: &mut Workspace<f64, N, M>,
    ) -> SolveInfo<f64> {
        let pre = precompute::<f64, N, M>(&p.h, &p.g);
        let data = QpData {
            r_inv: &pre.r_inv,
            m: &pre.m,
            n_eq: p.n_eq,
            gram: None,
            mirror: Mirror::NONE,
        };
        // The same solve with the Gram table, from the same warm start: same status, and
        // on `Solved` the same z (to 1e-9) and objective.
        let table = gram_vec(&pre);
        let with = QpData {
            gram: Some(&table),
            ..data
        };
        let mut ws_gram = ws.clone();
        DIRECT_SCANS.with(|c| c.set(0));
        let info_gram = solve(&with, &p.f, &p.w, &p.lb, &p.ub, settings, &mut ws_gram);
        let scans = DIRECT_SCANS.with(|c| c.get());
        let info = solve(&data, &p.f, &p.w, &p.lb, &p.ub, settings, ws);
        assert_eq!(
            info.status, info_gram.status,
            "{info:?} vs Gram {info_gram:?}"
        );
        // The Gram table chooses the constraints to add; the rows are scanned only to
        // confirm "nothing violated" (once per pass of `run`, up to 4 in a solve: a
        // warm retry and a refactorisation; more only where the two scans disagree).
        SCANS.with(|c| {
            let (n, s, it) = c.get();
            c.set((n + 1, s + scans, it + info_gram.iterations));
        });
        assert!(
            scans <= 4 + info_gram.iterations / 4,
            "{scans} scans, {info_gram:?}"
        );
        if info.status == Status::Solved {
            assert!(
                close(ws.z(), ws_gram.z(), 1e-9),
                "z {:?} vs Gram {:?}",
                ws.z(),
                ws_gram.z()
            );
            let tol = 1e-9 * (1.0 + info.objective.abs());
            assert!((info.objective - info_gram.objective).abs() <= tol);
        }
        info
    }

    std::thread_local! {
        /// Scans from the rows (`most_violated`) in this test thread.
        pub(super) static DIRECT_SCANS: core::cell::Cell<u32> = const { core::cell::Cell::new(0) };
        pub(super) static PROVEN_ROWS: core::cell::Cell<u32> = const { core::cell::Cell::new(0) };
        /// Returns at the cap whose u was formed there from `LaggingPrimal`'s copy of λ*
        /// (λ*, and maybe W, having changed since the iterate).
        pub(super) static LAGGED_CAPS: core::cell::Cell<u32> = const { core::cell::Cell::new(0) };
        /// (solves, row scans, iterations) of the Gram solves in this test thread.
        static SCANS: core::cell::Cell<(u32, u32, u32)> = const { core::cell::Cell::new((0, 0, 0)) };
    }

    /// The Gram table of a precomputed problem.
    fn gram_vec<T: Real, const N: usize, const M: usize>(pre: &Pre<T, N, M>) -> std::vec::Vec<T> {
        let mut table = std::vec![T::ZERO; gram_len(N, M)];
        assert!(gram_table(&pre.r_inv, &pre.m, &mut table));
        table
    }

    fn cold<const N: usize, const M: usize>(p: &Prob<N, M>) -> (SolveInfo<f64>, [f64; N]) {
        let mut ws = Workspace::new();
        let info = solve_f64(p, &Settings::default(), &mut ws);
        (info, *ws.z())
    }

    fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
        a.iter()
            .zip(b)
            .all(|(x, y)| (x - y).abs() <= tol * (1.0 + y.abs()))
    }

    fn eye<const N: usize>() -> [[f64; N]; N] {
        let mut h = [[0.0; N]; N];
        for i in 0..N {
            h[i][i] = 1.0;
        }
        h
    }

    // ----- independent reference: brute-force enumeration of active sets -----

    /// Solve the square system a x = b by Gaussian elimination with partial pivoting;
    /// `None` if (numerically) singular.
    fn gauss(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Option<Vec<f64>> {
        let n = b.len();
        let scale = a
            .iter()
            .flatten()
            .fold(0.0f64, |m, x| m.max(x.abs()))
            .max(1e-300);
        for c in 0..n {
            let p = (c..n).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
            if a[p][c].abs() < 1e-10 * scale {
                return None;
            }
            a.swap(c, p);
            b.swap(c, p);
            for r in c + 1..n {
                let fct = a[r][c] / a[c][c];
                for k in c..n {
                    a[r][k] -= fct * a[c][k];
                }
                b[r] -= fct * b[c];
            }
        }
        let mut x = std::vec![0.0; n];
        for r in (0..n).rev() {
            let mut s = b[r];
            for k in r + 1..n {
                s -= a[r][k] * x[k];
            }
            x[r] = s / a[r][r];
        }
        Some(x)
    }

    /// Optimal z by enumerating every choice of active constraints (each bound: none,
    /// lower or upper; each inequality row: in or out; equalities always in), solving the
    /// KKT system and keeping the feasible candidate of least objective. `None` if no
    /// candidate is feasible.
    fn brute_force<const N: usize, const M: usize>(p: &Prob<N, M>) -> Option<([f64; N], f64)> {
        let n_ineq = M - p.n_eq;
        let mut best: Option<([f64; N], f64)> = None;
        let mut bound_choice = [0u8; N];
        let n_bound_sets = 3usize.pow(N as u32);
        for bs in 0..n_bound_sets {
            let mut code = bs;
            for c in bound_choice.iter_mut() {
                *c = (code % 3) as u8;
                code /= 3;
            }
            if bound_choice
                .iter()
                .enumerate()
                .any(|(i, &c)| (c == 1 && p.lb[i] <= -1e30) || (c == 2 && p.ub[i] >= 1e30))
            {
                continue;
            }
            for rs in 0..(1usize << n_ineq) {
                // Active rows: (coefficients, rhs).
                let mut rows: Vec<([f64; N], f64)> = Vec::new();
                for (i, &c) in bound_choice.iter().enumerate() {
                    let mut e = [0.0; N];
                    e[i] = 1.0;
                    match c {
                        1 => rows.push((e, p.lb[i])),
                        2 => rows.push((e, p.ub[i])),
                        _ => {}
                    }
                }
                for i in 0..M {
                    if i < p.n_eq || (rs >> (i - p.n_eq)) & 1 == 1 {
                        rows.push((p.g[i], p.w[i]));
                    }
                }
                let k = rows.len();
                if k > N {
                    continue;
                }
                let dim = N + k;
                let mut a = std::vec![std::vec![0.0; dim]; dim];
                let mut b = std::vec![0.0; dim];
                for i in 0..N {
                    for j in 0..N {
                        a[i][j] = p.h[i][j];
                    }
                    b[i] = -p.f[i];
                }
                for (r, (g, wr)) in rows.iter().enumerate() {
                    for j in 0..N {
                        a[N + r][j] = g[j];
                        a[j][N + r] = g[j];
                    }
                    b[N + r] = *wr;
                }
                let Some(x) = gauss(a, b) else { continue };
                let mut z = [0.0; N];
                z.copy_from_slice(&x[..N]);
                let tol = 1e-9;
                let feasible = (0..N).all(|i| z[i] >= p.lb[i] - tol && z[i] <= p.ub[i] + tol)
                    && (0..M).all(|i| {
                        let gz: f64 = (0..N).map(|j| p.g[i][j] * z[j]).sum();
                        if i < p.n_eq {
                            (gz - p.w[i]).abs() <= tol
                        } else {
                            gz <= p.w[i] + tol
                        }
                    });
                if !feasible {
                    continue;
                }
                let o = objective(&p.h, &p.f, &z);
                if best.is_none_or(|(_, bo)| o < bo) {
                    best = Some((z, o));
                }
            }
        }
        best
    }

    /// KKT check of the solver's own answer, using the multipliers it reports:
    /// Hz + f + Σ λₖ aₖ = 0, λ ≥ 0 on inequalities, active constraints tight, z feasible.
    fn check_kkt<const N: usize, const M: usize>(
        p: &Prob<N, M>,
        ws: &Workspace<f64, N, M>,
        tol: f64,
    ) {
        let z = ws.z();
        let mut grad = [0.0; N];
        for i in 0..N {
            grad[i] = p.f[i] + (0..N).map(|j| p.h[i][j] * z[j]).sum::<f64>();
        }
        for k in 0..ws.active_len() {
            let a = ws.active(k).unwrap();
            let s = if a.upper { 1.0 } else { -1.0 };
            let (row, rhs, eq) = if a.index < N {
                let mut e = [0.0; N];
                e[a.index] = 1.0;
                let rhs = if a.upper {
                    p.ub[a.index]
                } else {
                    p.lb[a.index]
                };
                (e, rhs, p.lb[a.index] == p.ub[a.index])
            } else {
                let i = a.index - N;
                (p.g[i], p.w[i], i < p.n_eq)
            };
            if !eq {
                assert!(a.multiplier >= -tol, "negative multiplier {a:?}");
            }
            let az: f64 = (0..N).map(|j| row[j] * z[j]).sum();
            assert!(
                (az - rhs).abs() <= tol * (1.0 + rhs.abs()),
                "active not tight {a:?}"
            );
            for j in 0..N {
                grad[j] += a.multiplier * s * row[j];
            }
        }
        let gscale = 1.0 + p.f.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        assert!(
            grad.iter().all(|g| g.abs() <= tol * gscale),
            "stationarity residual {grad:?}"
        );
        for i in 0..N {
            assert!(z[i] >= p.lb[i] - tol && z[i] <= p.ub[i] + tol);
        }
        for i in 0..M {
            let gz: f64 = (0..N).map(|j| p.g[i][j] * z[j]).sum();
            if i < p.n_eq {
                assert!((gz - p.w[i]).abs() <= tol);
            } else {
                assert!(gz <= p.w[i] + tol);
            }
        }
    }

    // ----- deterministic PRNG -----

    struct XorShift(u64);
    impl XorShift {
        fn next(&mut self) -> u64 {
            let mut x = self.0;
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            self.0 = x;
            x
        }
        /// Uniform in [lo, hi).
        fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * ((self.next() >> 11) as f64 / (1u64 << 53) as f64)
        }
        fn chance(&mut self, p: f64) -> bool {
            self.uniform(0.0, 1.0) < p
        }
    }

    /// A random problem, feasible by construction unless `allow_infeasible`, with
    /// occasional degeneracy: rows tight at the same point, duplicated rows, a row equal
    /// to a bound, fixed variables, absent bounds.
    fn random_problem<const N: usize, const M: usize>(
        rng: &mut XorShift,
        allow_infeasible: bool,
    ) -> Prob<N, M> {
        let mut b = [[0.0; N]; N];
        for row in b.iter_mut() {
            for x in row.iter_mut() {
                *x = rng.uniform(-1.0, 1.0);
            }
        }
        let mut h = [[0.0; N]; N];
        for i in 0..N {
            for j in 0..N {
                h[i][j] = (0..N).map(|k| b[k][i] * b[k][j]).sum::<f64>();
            }
            h[i][i] += 0.2;
        }
        let z0: [f64; N] = core::array::from_fn(|_| rng.uniform(-1.0, 1.0));
        let f: [f64; N] = core::array::from_fn(|_| rng.uniform(-3.0, 3.0));
        let mut g = [[0.0; N]; M];
        for row in g.iter_mut() {
            for x in row.iter_mut() {
                *x = rng.uniform(-1.0, 1.0);
            }
        }
        let n_eq = if M > 0 && N > 1 && rng.chance(0.3) {
            1 + (rng.next() as usize) % (M.min(N - 1))
        } else {
            0
        };
        let mut w = [0.0; M];
        for i in 0..M {
            let gz: f64 = (0..N).map(|j| g[i][j] * z0[j]).sum();
            w[i] = if i < n_eq {
                gz
            } else if allow_infeasible {
                gz + rng.uniform(-1.5, 0.5)
            } else if rng.chance(0.3) {
                gz
            } else {
                gz + rng.uniform(0.0, 1.0)
            };
        }
        let mut lb = [0.0; N];
        let mut ub = [0.0; N];
        for i in 0..N {
            lb[i] = if rng.chance(0.25) {
                -INF
            } else {
                z0[i] - rng.uniform(0.0, 1.0)
            };
            ub[i] = if rng.chance(0.25) {
                INF
            } else {
                z0[i] + rng.uniform(0.0, 1.0)
            };
        }
        if N > 1 && n_eq == 0 && rng.chance(0.1) {
            lb[0] = z0[0];
            ub[0] = z0[0];
        }
        // Degeneracy: a duplicated inequality row, a row equal to a bound.
        if M >= n_eq + 2 && rng.chance(0.2) {
            g[M - 1] = g[M - 2];
            w[M - 1] = w[M - 2];
        }
        if M > n_eq && N > 1 && rng.chance(0.2) && ub[1] < 1e30 {
            let mut e = [0.0; N];
            e[1] = 1.0;
            g[n_eq] = e;
            w[n_eq] = ub[1];
        }
        Prob {
            h,
            g,
            n_eq,
            f,
            w,
            lb,
            ub,
        }
    }

    // ----- hand-checkable problems -----

    #[test]
    fn one_dimensional_bounds() {
        let p = Prob::<1, 0> {
            h: [[1.0]],
            g: [],
            n_eq: 0,
            f: [-3.0],
            w: [],
            lb: [-INF],
            ub: [1.0],
        };
        let (info, z) = cold(&p);
        assert_eq!(info.status, Status::Solved);
        assert_eq!(info.iterations, 1);
        assert!((z[0] - 1.0).abs() < 1e-14);
        assert!((info.objective - (-2.5)).abs() < 1e-14);

        let p = Prob::<1, 0> {
            f: [3.0],
            lb: [-1.0],
            ub: [INF],
            ..p
        };
        let mut ws = Workspace::new();
        let info = solve_f64(&p, &Settings::default(), &mut ws);
        assert!(info.status.is_solved());
        assert!((ws.z()[0] + 1.0).abs() < 1e-14);
        let a = ws.active(0).unwrap();
        assert_eq!((a.index, a.upper), (0, false));
        assert!((a.multiplier - 2.0).abs() < 1e-12);

        // Unconstrained optimum inside the bounds: no iteration.
        let p = Prob::<1, 0> {
            f: [0.5],
            lb: [-1.0],
            ub: [1.0],
            ..p
        };
        let (info, z) = cold(&p);
        assert_eq!((info.status, info.iterations), (Status::Solved, 0));
        assert!((z[0] + 0.5).abs() < 1e-14);
    }

    fn two_d(g: [[f64; 2]; 1], w: [f64; 1], n_eq: usize) -> Prob<2, 1> {
        Prob {
            h: eye(),
            g,
            n_eq,
            f: [-2.0, -2.0],
            w,
            lb: [-INF; 2],
            ub: [INF; 2],
        }
    }

    #[test]
    fn general_row_active() {
        let p = two_d([[1.0, 1.0]], [1.0], 0);
        let mut ws = Workspace::new();
        let info = solve_f64(&p, &Settings::default(), &mut ws);
        assert_eq!((info.status, info.iterations), (Status::Solved, 1));
        assert!(close(ws.z(), &[0.5, 0.5], 1e-14));
        let a = ws.active(0).unwrap();
        assert_eq!((a.index, a.upper), (2, true));
        assert!((a.multiplier - 1.5).abs() < 1e-13);
        check_kkt(&p, &ws, 1e-12);
    }

    #[test]
    fn equality() {
        // min ½(z1² + 2 z2²) s.t. z1 + z2 = 3  →  z = (2, 1).
        let p = Prob::<2, 1> {
            h: [[1.0, 0.0], [0.0, 2.0]],
            g: [[1.0, 1.0]],
            n_eq: 1,
            f: [0.0, 0.0],
            w: [3.0],
            lb: [-INF; 2],
            ub: [INF; 2],
        };
        let mut ws = Workspace::new();
        let info = solve_f64(&p, &Settings::default(), &mut ws);
        assert!(info.status.is_solved());
        assert!(close(ws.z(), &[2.0, 1.0], 1e-14));
        check_kkt(&p, &ws, 1e-12);
        // The same with the equality entering from the other side (rhs below z = 0).
        let p = Prob::<2, 1> { w: [-3.0], ..p };
        let mut ws = Workspace::new();
        assert!(
            solve_f64(&p, &Settings::default(), &mut ws)
                .status
                .is_solved()
        );
        assert!(close(ws.z(), &[-2.0, -1.0], 1e-14));
        check_kkt(&p, &ws, 1e-12);
        // A fixed variable (lb = ub) is an equality too.
        let p = Prob::<2, 0> {
            h: eye(),
            g: [],
            n_eq: 0,
            f: [-1.0, 4.0],
            w: [],
            lb: [0.25, -INF],
            ub: [0.25, INF],
        };
        let mut ws = Workspace::new();
        assert!(
            solve_f64(&p, &Settings::default(), &mut ws)
                .status
                .is_solved()
        );
        assert!(close(ws.z(), &[0.25, -4.0], 1e-14));
    }

    #[test]
    fn redundant_constraints() {
        // Duplicated row, a row equal to a bound, and the bound itself.
        let p = Prob::<2, 3> {
            h: eye(),
            g: [[1.0, 1.0], [1.0, 1.0], [1.0, 0.0]],
            n_eq: 0,
            f: [-2.0, -2.0],
            w: [1.0, 1.0, 0.2],
            lb: [-INF; 2],
            ub: [0.2, INF],
        };
        let mut ws = Workspace::new();
        let info = solve_f64(&p, &Settings::default(), &mut ws);
        assert!(info.status.is_solved(), "{info:?}");
        assert!(close(ws.z(), &[0.2, 0.8], 1e-14));
        check_kkt(&p, &ws, 1e-12);

        // Three rows through one vertex in 2-D (linearly dependent active set).
        let p = Prob::<2, 3> {
            g: [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]],
            w: [0.0, 0.0, 0.0],
            ub: [INF; 2],
            f: [-1.0, -1.0],
            ..p
        };
        let mut ws = Workspace::new();
        let info = solve_f64(&p, &Settings::default(), &mut ws);
        assert!(info.status.is_solved(), "{info:?}");
        assert!(close(ws.z(), &[0.0, 0.0], 1e-14));
        check_kkt(&p, &ws, 1e-12);

        // Duplicated (consistent) equalities.
        let p = Prob::<2, 2> {
            h: [[1.0, 0.0], [0.0, 2.0]],
            g: [[1.0, 1.0], [2.0, 2.0]],
            n_eq: 2,
            f: [0.0, 0.0],
            w: [3.0, 6.0],
            lb: [-INF; 2],
            ub: [INF; 2],
        };
        let mut ws = Workspace::new();
        let info = solve_f64(&p, &Settings::default(), &mut ws);
        assert!(info.status.is_solved(), "{info:?}");
        assert!(close(ws.z(), &[2.0, 1.0], 1e-13));
        check_kkt(&p, &ws, 1e-12);
    }

    #[test]
    fn infeasible() {
        // z1 + z2 ≤ −1 and z1 + z2 ≥ 1.
        let p = Prob::<2, 2> {
            h: eye(),
            g: [[1.0, 1.0], [-1.0, -1.0]],
            n_eq: 0,
            f: [0.0, 0.0],
            w: [-1.0, -1.0],
            lb: [-INF; 2],
            ub: [INF; 2],
        };
        let mut ws = Workspace::new();
        assert_eq!(
            solve_f64(&p, &Settings::default(), &mut ws).status,
            Status::Infeasible
        );
        assert_eq!(ws.active_len(), 0, "warm start cleared");
        assert!(ws.z().iter().all(|&x| x == 0.0));

        // A row against a bound: z1 ≤ 0 with lb1 = 1.
        let p = Prob::<2, 1> {
            h: eye(),
            g: [[1.0, 0.0]],
            n_eq: 0,
            f: [0.0, 0.0],
            w: [0.0],
            lb: [1.0, -INF],
            ub: [INF; 2],
        };
        assert_eq!(cold(&p).0.status, Status::Infeasible);

        // Inconsistent equalities.
        let p = Prob::<2, 2> {
            h: eye(),
            g: [[1.0, 1.0], [1.0, 1.0]],
            n_eq: 2,
            f: [0.0, 0.0],
            w: [1.0, 2.0],
            lb: [-INF; 2],
            ub: [INF; 2],
        };
        assert_eq!(cold(&p).0.status, Status::Infeasible);

        // Bounds versus a row: z1 + z2 ≥ 3 with z ≤ 1.
        let p = Prob::<2, 1> {
            h: eye(),
            g: [[-1.0, -1.0]],
            n_eq: 0,
            f: [0.0, 0.0],
            w: [-3.0],
            lb: [-INF; 2],
            ub: [1.0, 1.0],
        };
        assert_eq!(cold(&p).0.status, Status::Infeasible);
    }

    #[test]
    fn max_iterations() {
        let p = Prob::<2, 0> {
            h: eye(),
            g: [],
            n_eq: 0,
            f: [-10.0, -20.0],
            w: [],
            lb: [-INF; 2],
            ub: [1.0, 1.0],
        };
        let (info, z) = cold(&p);
        assert_eq!((info.status, info.iterations), (Status::Solved, 2));
        assert!(close(&z, &[1.0, 1.0], 1e-14));

        let s = Settings {
            max_iter: 1,
            ..Settings::default()
        };
        let mut ws = Workspace::new();
        let info = solve_f64(&p, &s, &mut ws);
        assert_eq!((info.status, info.iterations), (Status::MaxIterations, 1));
        assert!(ws.z().iter().all(|x| x.is_finite()));
        // The working set is kept: a second capped solve finishes the job.
        let info = solve_f64(&p, &s, &mut ws);
        assert_eq!(info.status, Status::Solved);
        assert!(close(ws.z(), &[1.0, 1.0], 1e-14));
    }

    /// With a Gram table u is formed only where it is read (`LaggingPrimal`): at every
    /// cap k (returns at the cap after a dual-feasible scan and after steps towards λ*,
    /// where W has changed since the last dual-feasible iterate) and at `Solved`, the Gram
    /// solve's z must be the
    /// one of the solve without a table, which forms u at every iterate (to rounding: the
    /// table's entries differ from the rows' dot products in the last bits). A stale u
    /// (the one of an earlier iterate, or of the previous solve) fails this.
    #[test]
    fn lazily_formed_u_is_the_solve_without_gram_table_at_every_cap() {
        const N: usize = 6;
        const M: usize = 10;
        let mut rng = XorShift(4242);
        let (mut compared, mut capped_compared, mut solved_compared) = (0, 0, 0);
        LAGGED_CAPS.with(|c| c.set(0));
        for _case in 0..120 {
            let p = random_problem::<N, M>(&mut rng, false);
            let pre = precompute::<f64, N, M>(&p.h, &p.g);
            let table = gram_vec(&pre);
            let plain = QpData {
                r_inv: &pre.r_inv,
                m: &pre.m,
                n_eq: p.n_eq,
                gram: None,
                mirror: Mirror::NONE,
            };
            let with = QpData {
                gram: Some(&table),
                ..plain
            };
            // A workspace whose u and z are far from any iterate of this problem: a
            // lagging u never formed would show.
            let poisoned = || {
                let mut ws = Workspace::<f64, N, M>::new();
                ws.u = [1e3; N];
                ws.z = [-1e3; N];
                ws
            };
            let full = solve(
                &plain,
                &p.f,
                &p.w,
                &p.lb,
                &p.ub,
                &Settings::default(),
                &mut poisoned(),
            );
            for k in 0..=full.iterations {
                let set = Settings {
                    max_iter: k,
                    ..Settings::default()
                };
                let (mut ws_plain, mut ws_gram) = (poisoned(), poisoned());
                let a = solve(&plain, &p.f, &p.w, &p.lb, &p.ub, &set, &mut ws_plain);
                let b = solve(&with, &p.f, &p.w, &p.lb, &p.ub, &set, &mut ws_gram);
                assert_eq!(
                    (a.status, a.iterations),
                    (b.status, b.iterations),
                    "cap {k}"
                );
                let same_w = ws_plain.active_len() == ws_gram.active_len()
                    && (0..ws_plain.active_len()).all(|j| {
                        let (x, y) = (ws_plain.active(j).unwrap(), ws_gram.active(j).unwrap());
                        (x.index, x.upper) == (y.index, y.upper)
                    });
                if !same_w || a.status == Status::MaxIterations && k == 0 {
                    // Different paths (rounding), or no iterate at all (z is the caller's).
                    continue;
                }
                assert!(
                    close(ws_gram.z(), ws_plain.z(), 1e-9),
                    "cap {k} {b:?}: z {:?} vs {:?} without the table",
                    ws_gram.z(),
                    ws_plain.z()
                );
                compared += 1;
                match b.status {
                    Status::MaxIterations => capped_compared += 1,
                    Status::Solved => solved_compared += 1,
                    _ => {}
                }
            }
        }
        let lagged = LAGGED_CAPS.with(|c| c.get());
        std::println!(
            "{compared} compared: {capped_compared} capped, {solved_compared} solved; {lagged} lagged"
        );
        assert!(compared > 400, "{compared}");
        assert!(
            capped_compared > 200 && solved_compared > 80,
            "{capped_compared} {solved_compared}"
        );
        // The caps after W changed since the last dual-feasible iterate, where u is formed
        // from the recorded W and λ*, are exercised.
        assert!(lagged > 40, "{lagged}");
    }

    #[test]
    fn invalid_input_leaves_workspace_alone() {
        let p = two_d([[1.0, 1.0]], [1.0], 0);
        let mut ws = Workspace::new();
        assert!(
            solve_f64(&p, &Settings::default(), &mut ws)
                .status
                .is_solved()
        );
        let (z_before, n_before) = (*ws.z(), ws.active_len());
        let bad = [
            Prob {
                f: [f64::NAN, 0.0],
                ..two_d([[1.0, 1.0]], [1.0], 0)
            },
            Prob {
                w: [f64::NAN],
                ..two_d([[1.0, 1.0]], [1.0], 0)
            },
            Prob {
                lb: [f64::NAN, 0.0],
                ..two_d([[1.0, 1.0]], [1.0], 0)
            },
            Prob {
                ub: [f64::INFINITY, 0.0],
                ..two_d([[1.0, 1.0]], [1.0], 0)
            },
            Prob {
                lb: [1.0, -INF],
                ub: [0.0, INF],
                ..two_d([[1.0, 1.0]], [1.0], 0)
            },
            Prob {
                lb: [INF, -INF],
                ub: [INF, INF],
                ..two_d([[1.0, 1.0]], [1.0], 0)
            },
            two_d([[1.0, 1.0]], [-INF], 0),
            two_d([[1.0, 1.0]], [INF], 1),
            two_d([[1.0, 1.0]], [1.0], 2),
        ];
        for p in &bad {
            let info = solve_f64(p, &Settings::default(), &mut ws);
            assert_eq!((info.status, info.iterations), (Status::InvalidInput, 0));
            assert_eq!(*ws.z(), z_before);
            assert_eq!(ws.active_len(), n_before);
        }
        let s = Settings {
            primal_tol: f64::NAN,
            ..Settings::default()
        };
        assert_eq!(solve_f64(&p, &s, &mut ws).status, Status::InvalidInput);
        // A disabled row (w = T::MAX) is fine.
        let (info, z) = cold(&two_d([[1.0, 1.0]], [INF], 0));
        assert!(info.status.is_solved());
        assert!(close(&z, &[2.0, 2.0], 1e-14));
    }

    #[test]
    fn gram_table_of_the_wrong_length_is_invalid_input() {
        let p = two_d([[1.0, 1.0]], [1.0], 0);
        let pre = precompute::<f64, 2, 1>(&p.h, &p.g);
        let table = gram_vec(&pre);
        assert_eq!(table.len(), 9);
        // (k, j) at 3k + j: the bound rows' Gram is H⁻¹ = R⁻¹R⁻ᵀ (here I), their
        // products with the row R⁻¹Gᵀ = (1, 1), the row's norm ‖g R⁻¹‖² = g H⁻¹ gᵀ = 2.
        let expected = [1.0, 0.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0, 2.0];
        assert!(close(&table, &expected, 1e-15), "{table:?}");
        for len in [8, 10] {
            let short = std::vec![0.0; len];
            let data = QpData {
                r_inv: &pre.r_inv,
                m: &pre.m,
                n_eq: 0,
                gram: Some(&short),
                mirror: Mirror::NONE,
            };
            let mut ws = Workspace::new();
            let info = solve(
                &data,
                &p.f,
                &p.w,
                &p.lb,
                &p.ub,
                &Settings::default(),
                &mut ws,
            );
            assert_eq!(info.status, Status::InvalidInput);
        }
    }

    #[test]
    fn poisoned_workspace_is_cleared() {
        let p = two_d([[1.0, 1.0]], [1.0], 0);
        for hook in [0, 1] {
            let mut ws = Workspace::new();
            assert!(
                solve_f64(&p, &Settings::default(), &mut ws)
                    .status
                    .is_solved()
            );
            if hook == 0 {
                ws.poison_for_test();
            } else {
                ws.poison_values_for_test();
            }
            let info = solve_f64(&p, &Settings::default(), &mut ws);
            assert!(info.status.is_solved(), "{info:?}");
            assert!(close(ws.z(), &[0.5, 0.5], 1e-14));
            check_kkt(&p, &ws, 1e-12);
        }
    }

    /// [`FiniteProbe`] over several slices of every length 0 … 9 (each remainder of its
    /// groups of four) is `x.iter().all(is_finite)` of all of them together: one NaN, +∞ or
    /// −∞ at any position of any slice (also next to a −0 or huge finite values, whose
    /// products with 0 are ±0), and none.
    #[test]
    fn finite_probe_over_several_slices_is_every_value_finite() {
        let mut rng = XorShift(0xf1a1_7e00);
        let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
        let (mut clean, mut caught) = (0, 0);
        for case in 0..3000 {
            let lens: Vec<usize> = (0..1 + case % 3)
                .map(|_| (rng.next() % 10) as usize)
                .collect();
            let mut slices: Vec<Vec<f64>> = lens
                .iter()
                .map(|&n| {
                    (0..n)
                        .map(|_| match rng.next() % 6 {
                            0 => -0.0,
                            1 => f64::MAX,
                            2 => -f64::MAX,
                            _ => rng.uniform(-1e3, 1e3),
                        })
                        .collect()
                })
                .collect();
            let total: usize = lens.iter().sum();
            if total > 0 && rng.chance(0.6) {
                let mut at = (rng.next() as usize) % total;
                for sl in slices.iter_mut() {
                    if at < sl.len() {
                        sl[at] = bad[(rng.next() % 3) as usize];
                        break;
                    }
                    at -= sl.len();
                }
            }
            let want = slices.iter().flatten().all(|x| x.is_finite());
            let mut probe = FiniteProbe::<f64>::new();
            for sl in &slices {
                probe.feed(sl);
            }
            assert_eq!(probe.all_finite(), want, "case {case}: {slices:?}");
            // The same in f32 (f64::MAX scaled to 1.8e38, still finite).
            let as32: Vec<Vec<f32>> = slices
                .iter()
                .map(|sl| sl.iter().map(|x| (*x * 1e-270) as f32).collect())
                .collect();
            let mut probe32 = FiniteProbe::<f32>::new();
            for sl in &as32 {
                probe32.feed(sl);
            }
            assert_eq!(probe32.all_finite(), want, "case {case} (f32)");
            if want { clean += 1 } else { caught += 1 }
        }
        assert!(
            clean > 500 && caught > 500,
            "{clean} clean, {caught} caught"
        );
    }

    /// `is_sane` (one [`FiniteProbe`] over every array and the read part of L) fails on a
    /// NaN or ∞ at every position of each of its ten arrays and of L's strict lower
    /// triangle of the first |W| rows, and only there (L's other entries are scratch).
    #[test]
    fn is_sane_sees_each_value_it_checks_and_no_other() {
        // A solved workspace with |W| ≥ 3 (so L has a strict lower triangle to read).
        let mut rng = XorShift(0x5a4e_0001);
        let mut ws = Workspace::<f64, 6, 8>::new();
        for _ in 0..200 {
            let p = random_problem::<6, 8>(&mut rng, false);
            ws = Workspace::new();
            let info = solve_f64(&p, &Settings::default(), &mut ws);
            if info.status.is_solved() && (3..6).contains(&ws.active_len()) {
                break;
            }
        }
        let n = ws.active_len();
        assert!((3..6).contains(&n), "|W| = {n}");
        assert!(ws.is_sane());
        type Field = fn(&mut Workspace<f64, 6, 8>) -> &mut [f64; 6];
        let fields: [Field; 10] = [
            |w| &mut w.d,
            |w| &mut w.dw,
            |w| &mut w.lam,
            |w| &mut w.lam_star,
            |w| &mut w.fwd,
            |w| &mut w.t1,
            |w| &mut w.t2,
            |w| &mut w.v,
            |w| &mut w.u,
            |w| &mut w.z,
        ];
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for (f, field) in fields.iter().enumerate() {
                for i in 0..6 {
                    let mut w = ws.clone();
                    field(&mut w)[i] = bad;
                    assert!(!w.is_sane(), "field {f}, entry {i}, {bad}");
                }
            }
            for k in 0..6 {
                for j in 0..6 {
                    let mut w = ws.clone();
                    w.l[k][j] = bad;
                    let read = k < n && j < k;
                    assert_eq!(w.is_sane(), !read, "l[{k}][{j}] = {bad}, |W| = {n}");
                }
            }
        }
    }

    /// `seed_working_set` checks only W's indices: after it, a workspace with corrupt
    /// indices or values still solves to the fresh workspace's point, whether the seed
    /// keeps its W (the same entries) or replaces it (another guess). (The solve's own
    /// `is_sane` is one of several guards here: with it removed this test still passes,
    /// the stale test and the cold start catch these NaNs too.)
    #[test]
    fn seeding_a_poisoned_workspace_never_uses_it() {
        let p = two_d([[1.0, 1.0]], [1.0], 0);
        let pre = precompute::<f64, 2, 1>(&p.h, &p.g);
        let table = gram_vec(&pre);
        let data = QpData {
            r_inv: &pre.r_inv,
            m: &pre.m,
            n_eq: 0,
            gram: Some(&table),
            mirror: Mirror::NONE,
        };
        let set = Settings::default();
        let solve_on =
            |ws: &mut Workspace<f64, 2, 1>| solve(&data, &p.f, &p.w, &p.lb, &p.ub, &set, ws);
        let mut fresh = Workspace::new();
        assert!(solve_on(&mut fresh).status.is_solved());
        // The row is the one active constraint at the optimum (0.5, 0.5).
        assert_eq!(fresh.active_len(), 1);
        for hook in [0, 1] {
            for (guess, keep_within) in [(&[(2usize, true)][..], 2usize), (&[(0, true)][..], 0)] {
                let mut ws = fresh.clone();
                if hook == 0 {
                    ws.poison_for_test();
                } else {
                    ws.poison_values_for_test();
                }
                let _ = ws.seed_working_set(&data, &p.lb, &p.ub, guess, keep_within);
                let info = solve_on(&mut ws);
                assert!(info.status.is_solved(), "hook {hook}, {guess:?}: {info:?}");
                assert!(
                    close(ws.z(), &[0.5, 0.5], 1e-14),
                    "hook {hook}: {:?}",
                    ws.z()
                );
                check_kkt(&p, &ws, 1e-12);
            }
        }
    }

    #[test]
    fn bad_data_is_a_numerical_error() {
        let p = two_d([[1.0, 1.0]], [1.0], 0);
        let pre = precompute::<f64, 2, 1>(&p.h, &p.g);
        let m = [[f64::NAN, 1.0]];
        let data = QpData {
            r_inv: &pre.r_inv,
            m: &m,
            n_eq: 0,
            gram: None,
            mirror: Mirror::NONE,
        };
        let mut ws = Workspace::new();
        let info = solve(
            &data,
            &p.f,
            &p.w,
            &p.lb,
            &p.ub,
            &Settings::default(),
            &mut ws,
        );
        assert_eq!(info.status, Status::NumericalError);
        assert!(ws.z().iter().all(|&x| x == 0.0));
    }

    #[test]
    fn status_and_const_construction() {
        static WS: Workspace<f32, 3, 2> = Workspace::new();
        const S64: Settings<f64> = Settings::new();
        assert_eq!(S64, Settings::<f64>::default());
        assert_eq!(Settings::<f32>::default().primal_tol, 1e-5);
        assert_eq!(WS.active_len(), 0);
        assert_eq!(Status::Infeasible as u8, 2);
        assert!(Status::Solved.is_solved() && !Status::MaxIterations.is_solved());
        assert_eq!(std::format!("{}", Status::InvalidInput), "invalid input");
    }

    // ----- randomised -----

    fn random_suite<const N: usize, const M: usize>(seed: u64, count: usize) -> (usize, usize) {
        let mut rng = XorShift(seed);
        let (mut solved, mut infeasible) = (0, 0);
        for case in 0..count {
            let allow_infeasible = case % 4 == 3;
            let p = random_problem::<N, M>(&mut rng, allow_infeasible);
            let reference = brute_force(&p);
            let mut ws = Workspace::new();
            let info = solve_f64(&p, &Settings::default(), &mut ws);
            match reference {
                Some((zr, or)) => {
                    assert_eq!(info.status, Status::Solved, "case {case}: {info:?}");
                    assert!(
                        close(ws.z(), &zr, 1e-9),
                        "case {case}: z {:?} vs {zr:?}",
                        ws.z()
                    );
                    assert!(
                        // Loose-ish: some random cases have multipliers ~1e4, which
                        // amplifies rounding in both this solver and the reference.
                        (info.objective - or).abs() <= 1e-8 * (1.0 + or.abs()),
                        "case {case} N={N} M={M}: obj {} vs {or}, z {:?} vs {zr:?}",
                        info.objective,
                        ws.z()
                    );
                    let o = objective(&p.h, &p.f, ws.z());
                    assert!((info.objective - o).abs() <= 1e-10 * (1.0 + o.abs()));
                    check_kkt(&p, &ws, 1e-9);
                    solved += 1;

                    // f32 on the same problem, looser tolerance; skipped when the
                    // f64 multipliers reveal an ill-conditioned active set (|λ| > 100),
                    // where single precision cannot be expected to give 1e-3.
                    let lam_max = (0..ws.active_len())
                        .map(|k| ws.active(k).unwrap().multiplier.abs())
                        .fold(0.0, f64::max);
                    if lam_max > 100.0 {
                        continue;
                    }
                    // f32 through the Gram table (the path of the generated controllers).
                    let pre = precompute::<f32, N, M>(&p.h, &p.g);
                    let table = gram_vec(&pre);
                    let data = QpData {
                        r_inv: &pre.r_inv,
                        m: &pre.m,
                        n_eq: p.n_eq,
                        gram: Some(&table),
                        mirror: Mirror::NONE,
                    };
                    let c = |a: &[f64; N]| a.map(|x| x.clamp(-1e35, 1e35) as f32);
                    let mut ws32 = Workspace::<f32, N, M>::new();
                    let info32 = solve(
                        &data,
                        &c(&p.f),
                        &p.w.map(|x| x as f32),
                        &c(&p.lb),
                        &c(&p.ub),
                        &Settings::default(),
                        &mut ws32,
                    );
                    assert_eq!(info32.status, Status::Solved, "f32 case {case}");
                    let z32 = ws32.z().map(f64::from);
                    assert!(close(&z32, &zr, 2e-3), "f32 case {case}: {z32:?} vs {zr:?}");
                }
                None => {
                    assert_eq!(info.status, Status::Infeasible, "case {case}");
                    infeasible += 1;
                }
            }
        }
        (solved, infeasible)
    }

    #[test]
    fn random_against_brute_force() {
        let mut totals = (0, 0);
        let mut add = |r: (usize, usize)| {
            totals.0 += r.0;
            totals.1 += r.1;
        };
        add(random_suite::<1, 1>(0x1234_5678, 60));
        add(random_suite::<2, 2>(0x9e37_79b9, 100));
        add(random_suite::<2, 4>(0xdead_beef, 100));
        add(random_suite::<3, 3>(0x0bad_cafe, 100));
        add(random_suite::<3, 5>(0x1357_9bdf, 100));
        add(random_suite::<4, 0>(0x2468_ace0, 60));
        add(random_suite::<4, 5>(0xfeed_f00d, 100));
        std::eprintln!("solved {}, infeasible {}", totals.0, totals.1);
        assert!(totals.0 > 450 && totals.1 > 10, "{totals:?}");
        // The Gram path scans the rows about once per solve, not once per iteration.
        let (solves, scans, iterations) = SCANS.with(|c| c.get());
        std::eprintln!("Gram solves {solves}: {scans} row scans, {iterations} iterations");
        assert!(
            scans <= solves + solves / 10 && iterations > 2 * solves,
            "{solves} {scans} {iterations}"
        );
    }

    /// Larger sizes, where enumeration is too slow: the reported multipliers must
    /// certify optimality (KKT) on their own, and f32 must agree with f64.
    fn random_kkt<const N: usize, const M: usize>(seed: u64, count: usize) -> usize {
        let mut rng = XorShift(seed);
        let mut solved = 0;
        for case in 0..count {
            let p = random_problem::<N, M>(&mut rng, false);
            let mut ws = Workspace::new();
            let info = solve_f64(&p, &Settings::default(), &mut ws);
            assert_eq!(info.status, Status::Solved, "case {case}: {info:?}");
            check_kkt(&p, &ws, 1e-8);
            let o = objective(&p.h, &p.f, ws.z());
            assert!((info.objective - o).abs() <= 1e-9 * (1.0 + o.abs()));
            solved += 1;
        }
        solved
    }

    #[test]
    fn random_larger_kkt_certificate() {
        assert_eq!(random_kkt::<8, 12>(0xabcd_ef01, 100), 100);
        assert_eq!(random_kkt::<12, 20>(0x1020_3040, 50), 50);
    }

    /// The scan for the constraint to add as its rule states it: every constraint in
    /// index order through [`Problem::limits`] (bounds, upper side before lower, then the
    /// rows), the members of W skipped, a side violated by more than `primal_tol` a
    /// candidate, the largest violation² · weight chosen, the first on a tie; `Err` if a
    /// value is not finite or the chosen violation overflows. Written independently of
    /// [`Sides`] and of the loops of `pick_violated`.
    fn pick_by_limits<T: Real, const N: usize, const M: usize>(
        ws: &Workspace<T, N, M>,
        p: &Problem<'_, T, N, M>,
        zb: &[T; N],
        gz: &[T; M],
    ) -> Result<Option<(usize, bool, T)>, ()> {
        let mut best: Option<(usize, bool, T, T)> = None;
        let mut finite = true;
        for idx in 0..N + M {
            let (x, weight) = if idx < N {
                (zb[idx], ws.bound_weight[idx])
            } else {
                (gz[idx - N], ws.row_weight[idx - N])
            };
            // −∞ on an inequality row satisfies it (the one non-finite value allowed).
            let one_sided_row = idx >= N + p.data.n_eq;
            finite &= x.is_finite() || (one_sided_row && x < -T::MAX);
            if ws.is_marked(idx) {
                continue;
            }
            let lim = p.limits(idx).ok_or(())?;
            for (up, viol) in [
                (true, lim.hi.map(|h| x - h)),
                (false, lim.lo.map(|l| l - x)),
            ] {
                let Some(viol) = viol else { continue };
                if viol > p.set.primal_tol {
                    let score = viol * viol * weight;
                    if best.is_none_or(|b| score > b.3) {
                        best = Some((idx, up, viol, score));
                    }
                }
            }
        }
        if !finite || best.is_some_and(|b| !b.2.is_finite()) {
            return Err(());
        }
        Ok(best.map(|b| (b.0, b.1, b.2)))
    }

    /// Random scans for `pick_violated` against `pick_by_limits`: values and weights on
    /// coarse grids (ties of the score), bounds and right-hand sides at, beyond and just
    /// inside ±`inf_bound`, fixed variables, equality rows, random members of W, and now
    /// and then a non-finite value, a zero tolerance, a zero weight, a score that overflows
    /// or a negative or NaN weight; with `sparse`, most rows' values at or inside their
    /// side, so that most groups of `pick_violated`'s screen hold. Returns
    /// (scans, scans with a candidate, scans with `Err`).
    fn pick_matches_rule<T: Real, const N: usize, const M: usize>(
        seed: u64,
        count: usize,
        sparse: bool,
    ) -> (usize, usize, usize) {
        let mut rng = XorShift(seed);
        let (mut picked, mut errors) = (0, 0);
        let r_inv = [[T::ZERO; N]; N];
        let m = [[T::ZERO; N]; M];
        let (pv_b, pv_g) = ([T::ZERO; N], [T::ZERO; M]);
        let f = [T::ZERO; N];
        for case in 0..count {
            let mut set = Settings::<T>::new();
            if rng.chance(0.2) {
                set.primal_tol = T::ZERO;
            } else if rng.chance(0.2) {
                set.primal_tol = T::from_f64(0.25);
            }
            let big = set.inf_bound.to_f64();
            let grid = |rng: &mut XorShift| T::from_f64((rng.uniform(-8.0, 8.0)).round() * 0.25);
            let side = |rng: &mut XorShift, sign: f64, x: T| -> T {
                match rng.next() % 8 {
                    0 => T::from_f64(sign * big),
                    1 => T::from_f64(sign * big * 0.5),
                    2 => T::from_f64(sign * big * 4.0).max(-T::MAX).min(T::MAX),
                    3 => sign_max::<T>(sign),
                    _ => x,
                }
            };
            let mut lb = [T::ZERO; N];
            let mut ub = [T::ZERO; N];
            for k in 0..N {
                let (a, b) = (grid(&mut rng), grid(&mut rng));
                let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
                lb[k] = side(&mut rng, -1.0, lo);
                ub[k] = if rng.chance(0.15) && lb[k] > -set.inf_bound {
                    lb[k]
                } else {
                    side(&mut rng, 1.0, hi)
                };
            }
            let n_eq = (rng.next() as usize) % (M.min(3) + 1);
            let mut w = [T::ZERO; M];
            for (i, wi) in w.iter_mut().enumerate() {
                let x = grid(&mut rng);
                *wi = if i < n_eq { x } else { side(&mut rng, 1.0, x) };
            }
            let data = QpData {
                r_inv: &r_inv,
                m: &m,
                n_eq,
                gram: None,
                mirror: Mirror::NONE,
            };
            let p = Problem {
                data: &data,
                f: &f,
                w: &w,
                lb: &lb,
                ub: &ub,
                set: &set,
                pv_b: &pv_b,
                pv_g: &pv_g,
                pv_kept: false,
                proof: None,
            };
            assert!(p.inputs_valid(), "case {case}");
            let mut ws = Workspace::<T, N, M>::new();
            // A zero weight gives a candidate of score 0 (still a candidate).
            let weights = [0.0, 0.5, 1.0, 2.0, 3.0];
            for k in 0..N {
                ws.in_b[k] = rng.chance(0.3);
                ws.bound_weight[k] = T::from_f64(weights[(rng.next() % 5) as usize]);
            }
            for i in 0..M {
                ws.in_g[i] = rng.chance(0.3);
                ws.row_weight[i] = T::from_f64(weights[(rng.next() % 5) as usize]);
            }
            let mut zb: [T; N] = core::array::from_fn(|_| grid(&mut rng));
            let mut gz: [T; M] = core::array::from_fn(|_| grid(&mut rng));
            if sparse {
                for (gi, wi) in gz.iter_mut().zip(w.iter()) {
                    if rng.chance(0.97) && wi.abs() < set.inf_bound {
                        *gi = *wi - T::from_f64(0.25 * (rng.next() % 3) as f64);
                    }
                }
            }
            match rng.next() % 40 {
                0 => zb[(rng.next() as usize) % N] = T::NAN,
                1 => gz[(rng.next() as usize) % M] = T::MAX * T::from_f64(2.0),
                2 => zb[(rng.next() as usize) % N] = -T::MAX * T::from_f64(2.0),
                3 => zb[(rng.next() as usize) % N] = T::MAX,
                4 => gz[(rng.next() as usize) % M] = -T::MAX,
                // Finite violations whose square overflows.
                5 => zb[(rng.next() as usize) % N] = T::MAX * T::EPS,
                6 => gz[(rng.next() as usize) % M] = -T::MAX * T::EPS,
                // Weights no setup of the generator gives.
                7 => ws.bound_weight[(rng.next() as usize) % N] = -T::ONE,
                8 => ws.row_weight[(rng.next() as usize) % M] = T::NAN,
                // −∞ on a row: allowed on an inequality row, an error on an equality row.
                9 => gz[(rng.next() as usize) % M] = -T::MAX * T::from_f64(2.0),
                10 => gz[(rng.next() as usize) % M] = T::NAN,
                _ => {}
            }
            let sides = Sides::new(&p);
            let got = ws.pick_violated(&p, &sides, &zb, &gz);
            let want = pick_by_limits(&ws, &p, &zb, &gz);
            let bits = |r: Result<Option<(usize, bool, T)>, ()>| {
                r.map(|c| c.map(|(i, up, v)| (i, up, v.to_f64().to_bits())))
            };
            assert_eq!(bits(got), bits(want), "case {case}");
            picked += usize::from(matches!(want, Ok(Some(_))));
            errors += usize::from(want.is_err());
        }
        (count, picked, errors)
    }

    fn sign_max<T: Real>(sign: f64) -> T {
        if sign < 0.0 { -T::MAX } else { T::MAX }
    }

    #[test]
    fn pick_violated_follows_the_rule() {
        for (scans, picked, errors) in [
            pick_matches_rule::<f64, 7, 9>(0x5ca7_0001, 4000, false),
            pick_matches_rule::<f32, 7, 9>(0x5ca7_0002, 4000, false),
            pick_matches_rule::<f64, 1, 1>(0x5ca7_0003, 1000, false),
            pick_matches_rule::<f32, 13, 5>(0x5ca7_0004, 2000, false),
            // Several groups of the rows' screen and a remainder, mostly holding.
            pick_matches_rule::<f64, 9, 43>(0x5ca7_0005, 3000, true),
            pick_matches_rule::<f32, 5, 35>(0x5ca7_0006, 3000, true),
            pick_matches_rule::<f64, 41, 80>(0x5ca7_0007, 1000, true),
            // Every remainder of the bounds' groups of four (N mod 4 = 0, 1, 2, 3 above
            // and here: 8, 1/5/9/13/41, 6, 7).
            pick_matches_rule::<f64, 8, 9>(0x5ca7_0008, 2000, false),
            pick_matches_rule::<f32, 6, 9>(0x5ca7_0009, 2000, false),
            pick_matches_rule::<f64, 4, 3>(0x5ca7_000a, 2000, false),
        ] {
            // Both outcomes and the error path are exercised, not only "nothing to add".
            assert!(picked > scans / 3 && picked < scans, "{picked} of {scans}");
            assert!(errors > scans / 100, "{errors} errors of {scans}");
        }
    }

    /// The Gram scan's values ([`Workspace::gram_values`]) for random working sets of
    /// every size 0 … N (so every pass shape and remainder runs): bit for bit the order
    /// of its doc (−(A v)ᵢ, then one term per group of four rows, then one per remaining
    /// row, left to right, as one pass per group before the passes were merged), and
    /// against the constraint values aᵢ·(u − v), u − v = −Σ_W σₖλ*ₖ aₖ, evaluated directly
    /// from the rows in f64, within the rounding bound of `rows_proven_by_gram` without its
    /// v term (v is exact here): 2ε[(2|W| + N + 6)‖aᵢ‖S + (|W| + 2)|(A v)ᵢ|].
    fn gram_values_match_rows<T: Real, const N: usize, const M: usize>(seed: u64) -> usize {
        let mut rng = XorShift(seed);
        let mut checked = 0;
        for _case in 0..12 {
            let p = random_problem::<N, M>(&mut rng, false);
            let pre = precompute::<T, N, M>(&p.h, &p.g);
            let table = gram_vec(&pre);
            let data = QpData {
                r_inv: &pre.r_inv,
                m: &pre.m,
                n_eq: 0,
                gram: Some(&table),
                mirror: Mirror::NONE,
            };
            let v: [T; N] = core::array::from_fn(|_| T::from_f64(rng.uniform(-2.0, 2.0)));
            let a_f64 = |k: usize| -> [f64; N] {
                let row = if k < N { &pre.r_inv[k] } else { &pre.m[k - N] };
                row.map(|x| x.to_f64())
            };
            let av = |k: usize| -> f64 { (0..N).map(|j| a_f64(k)[j] * v[j].to_f64()).sum() };
            let pv_b: [T; N] = core::array::from_fn(|k| T::from_f64(av(k)));
            let pv_g: [T; M] = core::array::from_fn(|i| T::from_f64(av(N + i)));
            let (f, w, lb, ub) = ([T::ZERO; N], [T::ONE; M], [-T::ONE; N], [T::ONE; N]);
            let set = Settings::<T>::default();
            let prob = Problem {
                data: &data,
                f: &f,
                w: &w,
                lb: &lb,
                ub: &ub,
                set: &set,
                pv_b: &pv_b,
                pv_g: &pv_g,
                pv_kept: true,
                proof: None,
            };
            for n in 0..=N {
                let mut ws = Workspace::<T, N, M>::new();
                // n distinct constraints, bounds and rows mixed, in random order.
                let mut pool: Vec<usize> = (0..N + M).collect();
                for k in 0..n {
                    let j = k + (rng.next() as usize) % (N + M - k);
                    pool.swap(k, j);
                    ws.act[k] = pool[k];
                    ws.upper[k] = rng.chance(0.5);
                    ws.lam_star[k] = T::from_f64(rng.uniform(0.0, 3.0));
                }
                ws.n = n;
                let coef = |k: usize| sign::<T>(ws.upper[k]) * ws.lam_star[k];
                let (mut zb, mut gz) = ([T::NAN; N], [T::NAN; M]);
                assert_eq!(ws.gram_values(&prob, &table, &mut zb, &mut gz), Ok(()));
                for idx in 0..N + M {
                    let got = if idx < N { zb[idx] } else { gz[idx - N] };
                    let pv = if idx < N { pv_b[idx] } else { pv_g[idx - N] };
                    let width = N + M;
                    let gk = |k: usize| table[ws.act[k] * width + idx];
                    // The documented order, one operation at a time.
                    let mut x = -pv;
                    let quads = n / 4;
                    for q in 0..quads {
                        let k = 4 * q;
                        x -= (coef(k) * gk(k) + coef(k + 1) * gk(k + 1))
                            + (coef(k + 2) * gk(k + 2) + coef(k + 3) * gk(k + 3));
                    }
                    for k in 4 * quads..n {
                        x -= coef(k) * gk(k);
                    }
                    assert_eq!(
                        got.to_f64().to_bits(),
                        x.to_f64().to_bits(),
                        "n {n} idx {idx}"
                    );
                    // Against the rows.
                    let ai = a_f64(idx);
                    let norm = |a: &[f64; N]| a.iter().map(|x| x * x).sum::<f64>().sqrt();
                    let mut u_minus_v = [0.0; N];
                    let mut s = 0.0;
                    for k in 0..n {
                        let ak = a_f64(ws.act[k]);
                        let c = coef(k).to_f64();
                        s += c.abs() * norm(&ak);
                        for j in 0..N {
                            u_minus_v[j] -= c * ak[j];
                        }
                    }
                    let exact: f64 = (0..N).map(|j| ai[j] * (u_minus_v[j] - v[j].to_f64())).sum();
                    let eps = T::EPS.to_f64();
                    let (n_f, dim) = (n as f64, N as f64);
                    let bound = 2.0
                        * eps
                        * ((2.0 * n_f + dim + 6.0) * norm(&ai) * s
                            + (n_f + 2.0) * pv.to_f64().abs());
                    let err = (got.to_f64() - exact).abs();
                    assert!(
                        err <= bound,
                        "n {n} idx {idx}: {got:?} vs {exact}, bound {bound}"
                    );
                    checked += 1;
                }
            }
        }
        checked
    }

    #[test]
    fn gram_values_follow_their_order_and_the_rows() {
        // N = 13: every pass shape of `gram_values` runs: |W| = 0 … 3 one pass of single
        // rows (or −A v alone), 4 … 7 one group and 0 … 3 single rows, 8 two groups,
        // 9 … 11 two groups then 1 … 3 single rows, 12 and 13 two passes.
        for checked in [
            gram_values_match_rows::<f64, 13, 9>(0x6a4a_0001),
            gram_values_match_rows::<f32, 13, 9>(0x6a4a_0002),
            gram_values_match_rows::<f64, 9, 17>(0x6a4a_0003),
            gram_values_match_rows::<f32, 5, 3>(0x6a4a_0004),
        ] {
            assert!(checked > 500, "{checked}");
        }
    }

    #[test]
    fn warm_start_matches_cold_with_fewer_iterations() {
        let (w1, c1) = warm_sequence::<4, 5>(0x5eed);
        let (w2, c2) = warm_sequence::<8, 12>(0x5eed_0002);
        std::eprintln!("iterations: warm {w1} + {w2}, cold {c1} + {c2}");
        assert!(w1 <= c1 && w2 <= c2);
        assert!(c1 > 0 && c2 > 0);
    }

    /// Sequences of slightly perturbed problems: warm and cold answers agree; returns the
    /// total (warm, cold) iteration counts.
    fn warm_sequence<const N: usize, const M: usize>(seed: u64) -> (u32, u32) {
        let mut rng = XorShift(seed);
        let (mut warm_iters, mut cold_iters) = (0u32, 0u32);
        for _seq in 0..20 {
            let mut p = random_problem::<N, M>(&mut rng, false);
            let mut warm = Workspace::new();
            for _step in 0..15 {
                for x in p.f.iter_mut() {
                    *x += rng.uniform(-0.05, 0.05);
                }
                for x in p.w.iter_mut().skip(p.n_eq) {
                    *x += rng.uniform(0.0, 0.02);
                }
                let iw = solve_f64(&p, &Settings::default(), &mut warm);
                let (ic, zc) = cold(&p);
                assert_eq!((iw.status, ic.status), (Status::Solved, Status::Solved));
                assert!(close(warm.z(), &zc, 1e-9), "{:?} vs {zc:?}", warm.z());
                let tol = 1e-10 * (1.0 + ic.objective.abs());
                assert!((iw.objective - ic.objective).abs() <= tol);
                warm_iters += iw.iterations;
                cold_iters += ic.iterations;
            }
        }
        (warm_iters, cold_iters)
    }

    /// The constraint to add is chosen by normalised violation: scaling a row of G and its
    /// right-hand side by c > 0 (the same constraint) leaves the whole active-set path, so
    /// the iteration count, unchanged. The raw-violation rule (before) chose the scaled row
    /// earlier or later and took a different number of iterations on most of these.
    #[test]
    fn choice_of_constraint_is_invariant_to_row_scaling() {
        let mut rng = XorShift(0x5ca1e);
        let mut compared = 0;
        for _ in 0..200 {
            let p = random_problem::<6, 8>(&mut rng, false);
            let (base, z_base) = cold(&p);
            if base.status != Status::Solved || base.iterations < 3 {
                continue;
            }
            let mut scaled = Prob { ..p };
            for (i, (row, wi)) in scaled.g.iter_mut().zip(scaled.w.iter_mut()).enumerate() {
                // Powers of two: the scaled data are exact, so the path is bit-identical.
                let c = [1024.0, 1.0 / 512.0, 64.0, 0.25][i % 4];
                for v in row.iter_mut() {
                    *v *= c;
                }
                *wi *= c;
            }
            let (info, z) = cold(&scaled);
            assert_eq!(info.status, Status::Solved);
            assert_eq!(info.iterations, base.iterations);
            assert!(close(&z, &z_base, 1e-12), "{z:?} vs {z_base:?}");
            compared += 1;
        }
        assert!(compared > 50, "only {compared} problems compared");
    }

    /// A stale warm start (the working set of a very different problem: every input at the
    /// other side of its box) is refused: the solve is the cold solve, same z and the same
    /// number of iterations, instead of dropping every entry by a zero step and re-adding.
    /// A warm start with no wrong sign is kept and needs no iteration at all.
    #[test]
    fn stale_warm_start_is_refused_and_equals_cold() {
        const N: usize = 8;
        let mut p = Prob::<N, 1> {
            h: eye(),
            g: [[0.0; N]],
            n_eq: 0,
            f: [10.0; N],
            w: [INF],
            lb: [-1.0; N],
            ub: [1.0; N],
        };
        // Distinct coupling so the path is not trivially symmetric.
        for i in 0..N {
            for j in 0..N {
                if i != j {
                    p.h[i][j] = 0.05 / (1.0 + (i + j) as f64);
                }
            }
        }
        let mut ws = Workspace::new();
        let first = solve_f64(&p, &Settings::default(), &mut ws);
        assert_eq!(first.status, Status::Solved);
        assert_eq!(ws.active_len(), N, "every input at its lower bound");
        // Same problem again: the warm set is optimal, no iteration.
        let again = solve_f64(&p, &Settings::default(), &mut ws);
        assert_eq!((again.status, again.iterations), (Status::Solved, 0));
        // The cost flips sign: every lower bound has λ* < 0 now.
        p.f = [-10.0; N];
        let warm = solve_f64(&p, &Settings::default(), &mut ws);
        let (cold_info, z_cold) = cold(&p);
        assert_eq!(
            (warm.status, cold_info.status),
            (Status::Solved, Status::Solved)
        );
        assert_eq!(warm.iterations, cold_info.iterations);
        assert_eq!(
            cold_info.iterations as usize, N,
            "one addition per upper bound"
        );
        assert_eq!(
            ws.z(),
            &z_cold,
            "the refused warm start is exactly the cold solve"
        );
    }

    /// A warm start with few wrong signs is kept, unless those carry most of the dual
    /// value. H = I and every lower bound zᵢ ≥ −1 active: at the new cost f the
    /// multipliers on W are λ*ᵢ = fᵢ − 1, K = I, so with one wrong sign a = 1 − f₀ among
    /// three λ*ᵢ = 1 (1 of 4 wrong: kept by the fraction test) clipping loses
    /// δᵀKδ = a² of q(λ*) = ½(a² + 3), more than half when a² > 3. Kept, the solve drops
    /// that bound (1 iteration); refused, it is the cold solve (3 additions).
    #[test]
    fn warm_start_losing_most_dual_value_when_clipped_is_refused() {
        const N: usize = 4;
        let base = Prob::<N, 1> {
            h: eye(),
            g: [[0.0; N]],
            n_eq: 0,
            f: [10.0; N],
            w: [INF],
            lb: [-1.0; N],
            ub: [INF; N],
        };
        for (f0, refused) in [(0.0, false), (-10.0, true)] {
            let mut ws = Workspace::new();
            let first = solve_f64(&base, &Settings::default(), &mut ws);
            assert_eq!((first.status, ws.active_len()), (Status::Solved, N));
            let p = Prob::<N, 1> {
                f: [f0, 2.0, 2.0, 2.0],
                ..base
            };
            let warm = solve_f64(&p, &Settings::default(), &mut ws);
            let (cold_info, z_cold) = cold(&p);
            assert_eq!(
                (warm.status, cold_info.status),
                (Status::Solved, Status::Solved)
            );
            assert_eq!(cold_info.iterations, 3, "one addition per bound at -1");
            assert!(close(ws.z(), &z_cold, 1e-12), "{:?} vs {z_cold:?}", ws.z());
            if refused {
                assert_eq!(warm.iterations, 3, "f0 = {f0}: refused, the cold path");
                assert_eq!(ws.z(), &z_cold, "the refused warm start is the cold solve");
            } else {
                assert_eq!(warm.iterations, 1, "f0 = {f0}: kept, one removal");
            }
        }
    }

    #[test]
    fn warm_start_survives_changed_bounds() {
        // The warm set contains bounds that become absent or change side.
        let mut p = Prob::<2, 1> {
            h: eye(),
            g: [[1.0, 1.0]],
            n_eq: 0,
            f: [-2.0, -2.0],
            w: [10.0],
            lb: [-INF; 2],
            ub: [1.0, 1.0],
        };
        let mut ws = Workspace::new();
        assert!(
            solve_f64(&p, &Settings::default(), &mut ws)
                .status
                .is_solved()
        );
        assert_eq!(ws.active_len(), 2);
        p.ub = [INF, 0.5];
        p.f = [3.0, -2.0];
        p.lb = [-1.0, -INF];
        let info = solve_f64(&p, &Settings::default(), &mut ws);
        assert!(info.status.is_solved());
        assert!(close(ws.z(), &[-1.0, 0.5], 1e-14));
        check_kkt(&p, &ws, 1e-12);
    }

    /// The final check with a Gram proof (`solve_with_setup` with a [`RowProof`], the
    /// generated controllers' path) gives the same status, iterations and z, bit for bit,
    /// as the full check of `solve` on random f32 problems, while most rows outside W
    /// are proven from the table. A row wrongly proven satisfied would end a solve early
    /// (a `Solved` with a violated row, or fewer iterations) and fail the comparison; the
    /// proof's premise is a setup consistent with the rows (to rounding), which the
    /// generator's `setup_maps` test checks for the emitted maps.
    #[test]
    fn gram_proof_of_the_final_check_changes_nothing() {
        const N: usize = 6;
        const M: usize = 10;
        let mut rng = XorShift(77);
        let (mut compared, mut solved) = (0, 0);
        PROVEN_ROWS.with(|c| c.set(0));
        for _case in 0..300 {
            let p = random_problem::<N, M>(&mut rng, false);
            let pre = precompute::<f32, N, M>(&p.h, &p.g);
            let table = gram_vec(&pre);
            let data = QpData {
                r_inv: &pre.r_inv,
                m: &pre.m,
                n_eq: p.n_eq,
                gram: Some(&table),
                mirror: Mirror::NONE,
            };
            let c = |a: &[f64; N]| a.map(|x| x.clamp(-1e35, 1e35) as f32);
            let (f, w, lb, ub) = (c(&p.f), p.w.map(|x| x as f32), c(&p.lb), c(&p.ub));
            let set = Settings::<f32>::default();
            let mut ws_full = Workspace::<f32, N, M>::new();
            let full = solve(&data, &f, &w, &lb, &ub, &set, &mut ws_full);
            // The setup as `solve` forms it, with the proof's norms and a v bound
            // (v formed by R⁻ᵀ f directly: its error is within N·ε·‖f‖₁·max|R⁻¹|,
            // covered by taking q = N·‖f‖₁·max|R⁻¹| + ‖v‖₁).
            let mut v = [0f32; N];
            for i in 0..N {
                for j in i..N {
                    v[j] += pre.r_inv[i][j] * f[i];
                }
            }
            let mut av_bound = [0f32; N];
            let mut av_row = [0f32; M];
            for k in 0..N {
                av_bound[k] = dot_from(&pre.r_inv[k], &v, k);
            }
            for i in 0..M {
                av_row[i] = dot(&pre.m[i], &v);
            }
            let (bw, rw) = row_weights(&data);
            let norm = |r: &[f32; N]| {
                let s: f64 = r.iter().map(|x| f64::from(*x) * f64::from(*x)).sum();
                (s.sqrt() * (1.0 + 1e-6)) as f32
            };
            let bound_norm = pre.r_inv.map(|r| norm(&r));
            let row_norm = pre.m.map(|r| norm(&r));
            let rmax = pre.r_inv.iter().flatten().fold(0f32, |a, x| a.max(x.abs()));
            let q = N as f32 * f.iter().map(|x| x.abs()).sum::<f32>() * rmax
                + v.iter().map(|x| x.abs()).sum::<f32>();
            let setup = Setup {
                v,
                av_bound,
                av_row,
                av_kept: true,
                bound_weight: &bw,
                row_weight: &rw,
                proof: Some(RowProof {
                    bound_norm: &bound_norm,
                    row_norm: &row_norm,
                    v_error: (N + 8) as f32 * q,
                }),
            };
            let mut ws_proof = Workspace::<f32, N, M>::new();
            let proof = solve_with_setup(&data, &f, &w, &lb, &ub, &set, &setup, &mut ws_proof);
            assert_eq!(proof.status, full.status, "case {_case}");
            assert_eq!(proof.iterations, full.iterations, "case {_case}");
            assert_eq!(
                ws_proof.z().map(f32::to_bits),
                ws_full.z().map(f32::to_bits)
            );
            compared += 1;
            solved += usize::from(full.status == Status::Solved);
        }
        let proven = PROVEN_ROWS.with(|c| c.get());
        std::eprintln!("{compared} compared, {solved} solved, {proven} rows proven");
        assert!(
            solved > 100 && proven as usize > 2 * solved,
            "{solved} solved, {proven} proven"
        );
    }
    // ----- mirrored row pairs (`Mirror`) -----

    #[test]
    fn mirror_values_are_the_partners_reflected() {
        // N = 2, M = 4, one pair (rows 2 and 3) sharing z₁ with κ = −2: gz₃ = −2·zb₁ − gz₂.
        let mirror = Mirror {
            pairs: 1,
            var: 1,
            coef: -2.0,
        };
        let zb = [3.0, 0.5];
        let mut gz = [7.0, 1.25, 0.75, 99.0];
        mirror_values(&mirror, &zb, &mut gz);
        assert_eq!(gz, [7.0, 1.25, 0.75, -1.75]);
        // Two pairs: rows 2, 3 mirror rows 0, 1.
        let two = Mirror { pairs: 2, ..mirror };
        let mut gz = [7.0, 1.25, 99.0, 99.0];
        mirror_values(&two, &zb, &mut gz);
        assert_eq!(gz, [7.0, 1.25, -8.0, -2.25]);
        // None declared: nothing changes.
        let mut gz = [7.0, 1.25, 0.75, 99.0];
        mirror_values(&Mirror::NONE, &zb, &mut gz);
        assert_eq!(gz, [7.0, 1.25, 0.75, 99.0]);
    }

    /// A random problem whose last 2P rows are P soft pairs θ − s ≤ δ, −θ − s ≤ δ on the
    /// slack s = z_{N−1} ≥ 0 (κ = −2), after M − 2P unpaired inequality rows.
    fn mirrored_problem<const N: usize, const M: usize>(
        rng: &mut XorShift,
        pairs: usize,
    ) -> Prob<N, M> {
        let mut p = random_problem::<N, M>(rng, false);
        p.n_eq = 0;
        let s = N - 1;
        let first = M - 2 * pairs;
        for k in 0..pairs {
            let (a, b) = (first + k, first + pairs + k);
            let mut g = [0.0; N];
            for x in g.iter_mut().take(s) {
                *x = rng.uniform(-1.0, 1.0);
            }
            let mut ga = g;
            ga[s] = -1.0;
            let mut gb = g.map(|x| -x);
            gb[s] = -1.0;
            let delta = rng.uniform(0.05, 1.0);
            (p.g[a], p.g[b], p.w[a], p.w[b]) = (ga, gb, delta, delta);
        }
        for i in 0..first {
            p.w[i] = p.w[i].abs() + rng.uniform(0.0, 0.5);
        }
        p.lb[s] = 0.0;
        p.ub[s] = INF;
        p.h[s] = [0.0; N];
        for i in 0..N {
            p.h[i][s] = 0.0;
        }
        p.h[s][s] = 2.0;
        p.f[s] = rng.uniform(0.5, 5.0);
        p
    }

    #[test]
    fn mirrored_rows_solve_as_the_plain_table() {
        const N: usize = 7;
        const M: usize = 10;
        const P: usize = 4;
        let mut rng = XorShift(4242);
        let (mut solved, mut same_path) = (0usize, 0usize);
        let cases = 300;
        for case in 0..cases {
            let p = mirrored_problem::<N, M>(&mut rng, P);
            let pre = precompute::<f64, N, M>(&p.h, &p.g);
            let table = gram_vec(&pre);
            let plain = QpData {
                r_inv: &pre.r_inv,
                m: &pre.m,
                n_eq: 0,
                gram: Some(&table),
                mirror: Mirror::NONE,
            };
            let mirrored = QpData {
                mirror: Mirror {
                    pairs: P,
                    var: N - 1,
                    coef: -2.0,
                },
                ..plain
            };
            let set = Settings::default();
            let mut ws_plain = Workspace::new();
            let mut ws_mirror = Workspace::new();
            let a = solve(&plain, &p.f, &p.w, &p.lb, &p.ub, &set, &mut ws_plain);
            let b = solve(&mirrored, &p.f, &p.w, &p.lb, &p.ub, &set, &mut ws_mirror);
            assert_eq!(a.status, b.status, "case {case}: {a:?} vs {b:?}");
            if b.status == Status::Solved {
                solved += 1;
                check_kkt(&p, &ws_mirror, 1e-7);
                assert!(close(ws_mirror.z(), ws_plain.z(), 1e-9), "case {case}");
                same_path += usize::from(
                    a.iterations == b.iterations
                        && ws_mirror.z().map(f64::to_bits) == ws_plain.z().map(f64::to_bits),
                );
            }
        }
        std::eprintln!("{solved} of {cases} solved, {same_path} on the same path bit for bit");
        // The values differ from the table's by rounding only: the choices agree except
        // at near ties.
        assert!(solved > cases / 2, "{solved} solved");
        assert!(same_path * 10 >= solved * 9, "{same_path} of {solved}");
    }

    #[test]
    fn a_false_mirror_declaration_never_gives_a_wrong_solution() {
        // Rows that are not mirrored, declared as mirrored: the scan's guidance is wrong,
        // the final check is not (it forms every row's value from the table).
        const N: usize = 6;
        const M: usize = 8;
        let mut rng = XorShift(99);
        let (mut solved, mut cases) = (0usize, 0usize);
        for _ in 0..300 {
            let mut p = random_problem::<N, M>(&mut rng, false);
            p.n_eq = 0;
            let pre = precompute::<f64, N, M>(&p.h, &p.g);
            let table = gram_vec(&pre);
            let data = QpData {
                r_inv: &pre.r_inv,
                m: &pre.m,
                n_eq: 0,
                gram: Some(&table),
                mirror: Mirror {
                    pairs: 3,
                    var: 2,
                    coef: 1.5,
                },
            };
            let mut ws = Workspace::new();
            let info = solve(
                &data,
                &p.f,
                &p.w,
                &p.lb,
                &p.ub,
                &Settings::default(),
                &mut ws,
            );
            cases += 1;
            let (reference, z_ref) = cold(&p);
            assert_eq!(reference.status, Status::Solved);
            match info.status {
                Status::Solved => {
                    solved += 1;
                    check_kkt(&p, &ws, 1e-7);
                    assert!(close(ws.z(), &z_ref, 1e-7));
                }
                // Misguided choices can stall the iteration: a failure status, never a
                // wrong `Solved` (the command is then the caller's safe input).
                Status::NumericalError | Status::MaxIterations => {}
                other => panic!("{other:?} under a false declaration"),
            }
        }
        std::eprintln!("{solved} of {cases} solved under a false declaration");
        assert!(solved > cases / 5, "{solved} of {cases}");
    }

    #[test]
    fn a_mirror_that_does_not_fit_is_invalid_input() {
        const N: usize = 3;
        const M: usize = 4;
        let mut rng = XorShift(5);
        let p = mirrored_problem::<N, M>(&mut rng, 2);
        let pre = precompute::<f64, N, M>(&p.h, &p.g);
        let table = gram_vec(&pre);
        let good = Mirror {
            pairs: 2,
            var: N - 1,
            coef: -2.0,
        };
        let data = QpData {
            r_inv: &pre.r_inv,
            m: &pre.m,
            n_eq: 0,
            gram: Some(&table),
            mirror: good,
        };
        let run = |d: &QpData<'_, f64, N, M>| {
            let mut ws = Workspace::new();
            solve(d, &p.f, &p.w, &p.lb, &p.ub, &Settings::default(), &mut ws).status
        };
        assert_eq!(run(&data), Status::Solved);
        let bad = [
            Mirror { pairs: 3, ..good },
            Mirror { var: N, ..good },
            Mirror {
                coef: f64::NAN,
                ..good
            },
            Mirror {
                coef: f64::INFINITY,
                ..good
            },
        ];
        for mirror in bad {
            assert_eq!(
                run(&QpData { mirror, ..data }),
                Status::InvalidInput,
                "{mirror:?}"
            );
        }
        // Pairs among the equalities, or without the table they guide.
        assert_eq!(run(&QpData { n_eq: 1, ..data }), Status::InvalidInput);
        assert_eq!(run(&QpData { gram: None, ..data }), Status::InvalidInput);
        assert_eq!(
            run(&QpData {
                gram: None,
                mirror: Mirror::NONE,
                ..data
            }),
            Status::Solved
        );
    }
}
