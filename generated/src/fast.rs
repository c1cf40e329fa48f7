// Copied from mpc-core/src/fast.rs by the generator; do not edit (edit that file and regenerate).
//! The fast common path of [`crate::mpc::step`]: the QP's solution on its base working set,
//! affine in the parameter p, with every margin, precomputed by the generator
//! (`generator/src/fast_law.rs`; the emitted `FAST_*` items).
//!
//! The base working set W₀ is the trailing block of bounds `pinned_first … NZ−1` (the
//! slacks) at their lower side. On W₀ the solution, the multipliers of W₀ and the margins
//! of the rows are
//!
//! ```text
//! z = K p + k,     λ_P = Λ p + λ₀,     w − G z = Σ p + σ₀.
//! ```
//!
//! If every margin (the rows, and z_lo ≤ z ≤ z_hi on the free entries) is ≥ −primal_tol
//! and λ_P ≥ −dual_tol, z satisfies the KKT conditions of the QP and is its solution: the
//! step then costs (NZ − |P| + NC + |P|)·NX multiply-adds and the comparisons, and no
//! solver iteration. The first failed comparison ends the check (the solver takes over).

use crate::qp::{Real, RowProof, Settings, Setup};

/// The precomputed fast law of one controller (see the module docs).
#[derive(Clone, Copy, Debug)]
pub struct FastLaw<'a, T, const NX: usize, const NZ: usize, const NC: usize> {
    /// K, NZ × NX: z = K p + k on W₀ (pu per rad and per rad/s; zero rows for W₀).
    pub gain: &'a [[T; NX]; NZ],
    /// k, NZ, pu (the pinned entries at their lower bound).
    pub offset: &'a [T; NZ],
    /// Σ = S − G K, NC × NX: the margins w − G z of the rows per unit parameter.
    pub row_margin_gain: &'a [[T; NX]; NC],
    /// σ₀ = w₀ − G k, NC: their constant part.
    pub row_margin_offset: &'a [T; NC],
    /// The first pinned variable: W₀ = {zᵢ ≥ z_lo,ᵢ : i ≥ `pinned_first`}.
    pub pinned_first: usize,
    /// Λ, (NZ − `pinned_first`) × NX: multipliers of W₀ per unit parameter.
    pub dual_gain: &'a [[T; NX]],
    /// λ₀, NZ − `pinned_first`: their constant part.
    pub dual_offset: &'a [T],
}

/// The solution of the QP at parameter `p` if W₀ is its optimal working set (see the
/// module docs), `None` as soon as one margin or multiplier fails (or is not finite), or
/// when the QP has equality rows (`n_eq > 0`, not covered by the law). On `Some`,
/// `multipliers[..NZ − pinned_first]` holds λ_P.
pub fn solve_on_base<T: Real, const NX: usize, const NZ: usize, const NC: usize>(
    law: &FastLaw<'_, T, NX, NZ, NC>,
    p: &[T; NX],
    z_lower: &[T; NZ],
    z_upper: &[T; NZ],
    n_eq: usize,
    settings: &Settings<T>,
    multipliers: &mut [T; NZ],
) -> Option<[T; NZ]> {
    if n_eq > 0 || law.pinned_first > NZ {
        return None;
    }
    let tol = settings.primal_tol;
    let neg_tol = T::ZERO - tol;
    // z and its box first: a saturated input (the common failure in closed loop) is
    // then found after NX multiply-adds; the rows next.
    let mut z = [T::ZERO; NZ];
    for (i, ((zi, row), off)) in z
        .iter_mut()
        .zip(law.gain.iter())
        .zip(law.offset.iter())
        .enumerate()
    {
        if i >= law.pinned_first {
            *zi = *off;
            continue;
        }
        let v = affine(row, p, *off);
        let (lo, hi) = (z_lower[i], z_upper[i]);
        if !(at_least(tol, v - hi) && at_least(tol, lo - v)) {
            return None;
        }
        *zi = v;
    }
    for (row, off) in law.row_margin_gain.iter().zip(law.row_margin_offset.iter()) {
        let margin = affine(row, p, *off);
        if !at_least(margin, neg_tol) {
            return None;
        }
    }
    let n_pinned = NZ - law.pinned_first;
    if law.dual_gain.len() != n_pinned || law.dual_offset.len() != n_pinned {
        return None;
    }
    let neg_dual_tol = T::ZERO - settings.dual_tol;
    for ((m, row), off) in multipliers
        .iter_mut()
        .zip(law.dual_gain.iter())
        .zip(law.dual_offset.iter())
    {
        let lam = affine(row, p, *off);
        if !at_least(lam, neg_dual_tol) {
            return None;
        }
        *m = lam.max(T::ZERO);
    }
    Some(z)
}

/// The constraints that the base solution z = K p + k violates, as a guess of the QP's
/// optimal working set, written into `guess` (at most NZ entries: W₀'s pinned bounds
/// first, then the violated bounds of the free entries, then the violated rows, in index
/// order, cut at NZ) and counted. Each entry is (constraint index, upper side), numbered as
/// in [`crate::qp`] (k < NZ the bound on zₖ, NZ + i row i). Costs (NZ + NC)·NX
/// multiply-adds, the margins [`solve_on_base`] would test, all of them. On the shipped
/// design's sampled states (N = 10) the guess holds a median 96 % of entries of the
/// optimal working set and finds 80 % of it (see `docs/design.md`, "The base guess").
/// A non-finite margin counts as no violation (the solver's own checks handle the data).
pub fn base_violations<T: Real, const NX: usize, const NZ: usize, const NC: usize>(
    law: &FastLaw<'_, T, NX, NZ, NC>,
    p: &[T; NX],
    z_lower: &[T; NZ],
    z_upper: &[T; NZ],
    settings: &Settings<T>,
    guess: &mut [(usize, bool); NZ],
) -> usize {
    let tol = settings.primal_tol;
    let first = law.pinned_first.min(NZ);
    let mut count = 0usize;
    let mut push = |idx: usize, upper: bool| {
        if let Some(slot) = guess.get_mut(count) {
            *slot = (idx, upper);
            count += 1;
        }
    };
    for i in first..NZ {
        push(i, false);
    }
    for (i, ((row, off), (lo, hi))) in law
        .gain
        .iter()
        .zip(law.offset.iter())
        .zip(z_lower.iter().zip(z_upper.iter()))
        .enumerate()
        .take(first)
    {
        let v = affine(row, p, *off);
        if v - *hi > tol {
            push(i, true);
        } else if *lo - v > tol {
            push(i, false);
        }
    }
    for (i, (row, off)) in law
        .row_margin_gain
        .iter()
        .zip(law.row_margin_offset.iter())
        .enumerate()
    {
        if affine(row, p, *off) < -tol {
            push(NZ.saturating_add(i), true);
        }
    }
    count
}

/// The solver's per-solve setup as maps affine in the parameter p, precomputed by the
/// generator (`generator/src/setup_maps.rs`; the emitted `SETUP_*` items): with
/// f = F p + f₀ the linear term of the QP,
///
/// ```text
/// v = R⁻ᵀ f = V p + v₀,     A v = [R⁻¹; M] v = P p + π₀,
/// ```
///
/// so that the solver's v and A v cost (2·NZ + NC)·NX multiply-adds instead of
/// NZ² + NC·NZ (v by back substitution, then every row), and the row weights 1/‖aₖ‖²
/// are constants instead of NZ + NC divisions per solve.
#[derive(Clone, Copy, Debug)]
pub struct SetupMaps<'a, T, const NX: usize, const NZ: usize, const NC: usize> {
    /// V = R⁻ᵀ F, NZ × NX (√cost per rad, per rad/s).
    pub v_gain: &'a [[T; NX]; NZ],
    /// v₀ = R⁻ᵀ f₀, NZ.
    pub v_offset: &'a [T; NZ],
    /// R⁻¹ V = H⁻¹ F, NZ × NX: A v of the bound rows per unit parameter (pu per rad, per rad/s).
    pub bound_gain: &'a [[T; NX]; NZ],
    /// R⁻¹ v₀ = H⁻¹ f₀, NZ, pu.
    pub bound_offset: &'a [T; NZ],
    /// M V = G H⁻¹ F, NC × NX: A v of the general rows per unit parameter (units of w).
    pub row_gain: &'a [[T; NX]; NC],
    /// M v₀ = G H⁻¹ f₀, NC.
    pub row_offset: &'a [T; NC],
    /// 1/‖rₖ‖², rₖ row k of R⁻¹, NZ, dimensionless (`Real::MAX` for a zero row).
    pub bound_weight: &'a [T; NZ],
    /// 1/‖mᵢ‖², mᵢ row i of M = G R⁻¹, NC, dimensionless (`Real::MAX` for a zero row).
    pub row_weight: &'a [T; NC],
    /// ‖rₖ‖₂, NZ, rounded up: the norms of the final check's Gram proof ([`RowProof`]).
    pub bound_norm: &'a [T; NZ],
    /// ‖mᵢ‖₂, NC, rounded up.
    pub row_norm: &'a [T; NC],
    /// Σₖ|Vₖⱼ| of each column j of V, NX, rounded up: ‖|V||p|‖₂ ≤ Σⱼ (Σₖ|Vₖⱼ|)|pⱼ|.
    pub v_gain_abs_colsum: &'a [T; NX],
}

impl<'a, T: Real, const NX: usize, const NZ: usize, const NC: usize> SetupMaps<'a, T, NX, NZ, NC> {
    /// The solver's setup at parameter `p` (for [`crate::qp::solve_with_setup`]).
    pub fn at(&self, p: &[T; NX]) -> Setup<'a, T, NZ, NC> {
        let mut v = [T::ZERO; NZ];
        let mut av_bound = [T::ZERO; NZ];
        let mut av_row = [T::ZERO; NC];
        for (o, (row, off)) in v
            .iter_mut()
            .zip(self.v_gain.iter().zip(self.v_offset.iter()))
        {
            *o = affine(row, p, *off);
        }
        for (o, (row, off)) in av_bound
            .iter_mut()
            .zip(self.bound_gain.iter().zip(self.bound_offset.iter()))
        {
            *o = affine(row, p, *off);
        }
        for (o, (row, off)) in av_row
            .iter_mut()
            .zip(self.row_gain.iter().zip(self.row_offset.iter()))
        {
            *o = affine(row, p, *off);
        }
        // q ≥ ‖|V||p| + |v₀|‖₂ (both 1-norms), and the rounding bound of RowProof.
        let mut q = T::ZERO;
        for (c, pj) in self.v_gain_abs_colsum.iter().zip(p.iter()) {
            q += *c * pj.abs();
        }
        for v0 in self.v_offset.iter() {
            q += v0.abs();
        }
        let factor = T::from_usize(
            2usize
                .saturating_mul(NX)
                .saturating_add(NZ)
                .saturating_add(8),
        );
        Setup {
            v,
            av_bound,
            av_row,
            av_kept: true,
            bound_weight: self.bound_weight,
            row_weight: self.row_weight,
            proof: Some(RowProof {
                bound_norm: self.bound_norm,
                row_norm: self.row_norm,
                v_error: factor * q,
            }),
        }
    }
}

/// x ≥ lo, and `false` if either is NaN.
#[inline]
fn at_least<T: Real>(x: T, lo: T) -> bool {
    matches!(
        x.partial_cmp(&lo),
        Some(core::cmp::Ordering::Greater | core::cmp::Ordering::Equal)
    )
}

/// row·p + off, the products summed in two partial sums (even and odd j, each starting at
/// its first product; then s₀ + s₁, then `off`): the same number of operations as one
/// running sum, half its chain of dependent additions, and a pair that vectorises. These
/// maps are short (NX terms) and well conditioned; the rounding bound that
/// [`RowProof::v_error`] assumes is that of any order of summation.
#[inline]
pub(crate) fn affine<T: Real, const NX: usize>(row: &[T; NX], p: &[T; NX], off: T) -> T {
    let (r2, rr) = row.as_chunks::<2>();
    let (q2, qr) = p.as_chunks::<2>();
    let mut acc = match (r2.split_first(), q2.split_first()) {
        (Some((r0, rt)), Some((q0, qt))) => {
            let (mut s0, mut s1) = (r0[0] * q0[0], r0[1] * q0[1]);
            for (r, q) in rt.iter().zip(qt.iter()) {
                s0 += r[0] * q[0];
                s1 += r[1] * q[1];
            }
            s0 + s1
        }
        _ => T::ZERO,
    };
    for (a, b) in rr.iter().zip(qr.iter()) {
        acc += *a * *b;
    }
    off + acc
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One variable z ∈ [−1, 1] and one slack s ≥ 0 with p ∈ ℝ¹: z = −2p, the row
    /// z ≤ 0.5 has margin 0.5 + 2p, the slack's multiplier is 3 − p.
    fn law() -> FastLaw<'static, f64, 1, 2, 1> {
        static GAIN: [[f64; 1]; 2] = [[-2.0], [0.0]];
        static OFFSET: [f64; 2] = [0.0, 0.0];
        static RG: [[f64; 1]; 1] = [[2.0]];
        static RO: [f64; 1] = [0.5];
        static DG: [[f64; 1]; 1] = [[-1.0]];
        static DO: [f64; 1] = [3.0];
        FastLaw {
            gain: &GAIN,
            offset: &OFFSET,
            row_margin_gain: &RG,
            row_margin_offset: &RO,
            pinned_first: 1,
            dual_gain: &DG,
            dual_offset: &DO,
        }
    }

    #[test]
    fn accepts_inside_and_rejects_each_violation() {
        let s = Settings::<f64>::default();
        let (lo, hi) = ([-1.0, 0.0], [1.0, 1e20]);
        let mut m = [0.0; 2];
        let z = solve_on_base(&law(), &[0.1], &lo, &hi, 0, &s, &mut m);
        assert_eq!(z, Some([-0.2, 0.0]));
        assert_eq!(m[0], 2.9);
        // Row violated (p < −0.25), box violated (p > 0.5), multiplier negative (p > 3
        // is also a box violation, so shrink the box test with a wide box).
        assert_eq!(
            solve_on_base(&law(), &[-0.3], &lo, &hi, 0, &s, &mut m),
            None
        );
        assert_eq!(solve_on_base(&law(), &[0.6], &lo, &hi, 0, &s, &mut m), None);
        let wide = [-1e20, 0.0];
        assert_eq!(
            solve_on_base(&law(), &[3.5], &wide, &hi, 0, &s, &mut m),
            None
        );
        assert!(solve_on_base(&law(), &[2.5], &wide, &hi, 0, &s, &mut m).is_some());
        assert_eq!(
            solve_on_base(&law(), &[f64::NAN], &lo, &hi, 0, &s, &mut m),
            None
        );
        assert_eq!(solve_on_base(&law(), &[0.1], &lo, &hi, 1, &s, &mut m), None);
    }
}
