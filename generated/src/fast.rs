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
//! step then costs (NZ + NC + |P|)·NX multiply-adds and the comparisons, and no solver
//! iteration. z and the row margins are formed whole, once per step ([`BaseValues`], from
//! the transposed gains by `affine_map`), and tested without a branch per value; if a
//! test fails the solver takes over, seeded from what the same values violate
//! ([`base_violations_of`]).

use crate::qp::{Real, RowProof, Settings, Setup};

/// The precomputed fast law of one controller (see the module docs). Its gains are
/// stored transposed (one row per parameter entry), so that every output of a map is
/// formed in one pass over contiguous columns (`affine_map`).
#[derive(Clone, Copy, Debug)]
pub struct FastLaw<'a, T, const NX: usize, const NZ: usize, const NC: usize> {
    /// Kᵀ, NX × NZ (row j is column j of K): z = K p + k on W₀ (pu per rad and per
    /// rad/s; zero columns for W₀).
    pub gain: &'a [[T; NZ]; NX],
    /// k, NZ, pu (the pinned entries at their lower bound).
    pub offset: &'a [T; NZ],
    /// Σᵀ, NX × NC, Σ = S − G K: the margins w − G z of the rows per unit parameter.
    pub row_margin_gain: &'a [[T; NC]; NX],
    /// σ₀ = w₀ − G k, NC: their constant part.
    pub row_margin_offset: &'a [T; NC],
    /// The first pinned variable: W₀ = {zᵢ ≥ z_lo,ᵢ : i ≥ `pinned_first`}.
    pub pinned_first: usize,
    /// Λ, (NZ − `pinned_first`) × NX: multipliers of W₀ per unit parameter (row-major:
    /// a few rows, one per slack).
    pub dual_gain: &'a [[T; NX]],
    /// λ₀, NZ − `pinned_first`: their constant part.
    pub dual_offset: &'a [T],
}

/// The base solution at one parameter p: z = K p + k (the pinned entries exactly k) and
/// the row margins w − G z = Σ p + σ₀, (NZ + NC)·NX multiply-adds ([`Self::at`]). The
/// fast path tests them ([`solve_on_base`]) and, when it fails, the base guess lists what
/// they violate ([`base_violations`]), from the same values.
#[derive(Clone, Copy, Debug)]
pub struct BaseValues<T, const NZ: usize, const NC: usize> {
    /// z = K p + k, NZ, pu.
    pub z: [T; NZ],
    /// w − G z = Σ p + σ₀, NC, units of w.
    pub row_margin: [T; NC],
}

impl<T: Real, const NZ: usize, const NC: usize> BaseValues<T, NZ, NC> {
    /// The base solution and its row margins at `p`.
    #[inline]
    pub fn at<const NX: usize>(law: &FastLaw<'_, T, NX, NZ, NC>, p: &[T; NX]) -> Self {
        let mut base = Self {
            z: [T::ZERO; NZ],
            row_margin: [T::ZERO; NC],
        };
        affine_map(law.gain, p, law.offset, &mut base.z);
        // The pinned entries are their offset exactly (not k + 0·p).
        for (i, (zi, off)) in base.z.iter_mut().zip(law.offset.iter()).enumerate() {
            if i >= law.pinned_first {
                *zi = *off;
            }
        }
        affine_map(
            law.row_margin_gain,
            p,
            law.row_margin_offset,
            &mut base.row_margin,
        );
        base
    }
}

/// The solution of the QP at parameter `p` if W₀ is its optimal working set (see the
/// module docs), `None` as soon as one margin or multiplier fails (or is not finite), or
/// when the QP has equality rows (`n_eq > 0`, not covered by the law). On `Some`,
/// `multipliers[..NZ − pinned_first]` holds λ_P. Forms [`BaseValues`] first; see
/// [`solve_on_base_values`] to reuse them.
pub fn solve_on_base<T: Real, const NX: usize, const NZ: usize, const NC: usize>(
    law: &FastLaw<'_, T, NX, NZ, NC>,
    p: &[T; NX],
    z_lower: &[T; NZ],
    z_upper: &[T; NZ],
    n_eq: usize,
    settings: &Settings<T>,
    multipliers: &mut [T; NZ],
) -> Option<[T; NZ]> {
    let base = BaseValues::at(law, p);
    solve_on_base_values(law, &base, p, z_lower, z_upper, n_eq, settings, multipliers)
        .then_some(base.z)
}

/// [`solve_on_base`] from the base values `base` at `p` (`BaseValues::at(law, p)`):
/// `true` if `base.z` is the QP's solution (then `multipliers` holds λ_P). The box of the
/// free entries and every row margin are tested (the pinned entries sit on their lower
/// bound by construction), then the multipliers of W₀ are formed and tested
/// ((NZ − `pinned_first`)·NX multiply-adds).
#[allow(clippy::too_many_arguments)]
pub fn solve_on_base_values<T: Real, const NX: usize, const NZ: usize, const NC: usize>(
    law: &FastLaw<'_, T, NX, NZ, NC>,
    base: &BaseValues<T, NZ, NC>,
    p: &[T; NX],
    z_lower: &[T; NZ],
    z_upper: &[T; NZ],
    n_eq: usize,
    settings: &Settings<T>,
    multipliers: &mut [T; NZ],
) -> bool {
    if n_eq > 0 || law.pinned_first > NZ {
        return false;
    }
    let tol = settings.primal_tol;
    let neg_tol = T::ZERO - tol;
    // Every test is evaluated (no early exit: branch-free, and the common outcome in
    // closed loop is that all hold).
    let mut ok = true;
    for ((v, lo), hi) in base
        .z
        .iter()
        .zip(z_lower.iter())
        .zip(z_upper.iter())
        .take(law.pinned_first)
    {
        ok &= at_least(tol, *v - *hi) & at_least(tol, *lo - *v);
    }
    for margin in base.row_margin.iter() {
        ok &= at_least(*margin, neg_tol);
    }
    if !ok {
        return false;
    }
    let n_pinned = NZ - law.pinned_first;
    if law.dual_gain.len() != n_pinned || law.dual_offset.len() != n_pinned {
        return false;
    }
    let neg_dual_tol = T::ZERO - settings.dual_tol;
    for ((m, row), off) in multipliers
        .iter_mut()
        .zip(law.dual_gain.iter())
        .zip(law.dual_offset.iter())
    {
        let lam = affine(row, p, *off);
        if !at_least(lam, neg_dual_tol) {
            return false;
        }
        *m = lam.max(T::ZERO);
    }
    true
}

/// The constraints that the base solution z = K p + k violates, as a guess of the QP's
/// optimal working set, written into `guess` (at most NZ entries: W₀'s pinned bounds
/// first, then the violated bounds of the free entries, then the violated rows, in index
/// order, cut at NZ) and counted. Each entry is (constraint index, upper side), numbered as
/// in [`crate::qp`] (k < NZ the bound on zₖ, NZ + i row i). Forms [`BaseValues`] first
/// ((NZ + NC)·NX multiply-adds, the margins [`solve_on_base`] tests); see
/// [`base_violations_of`] to reuse them. On the shipped design's sampled states (N = 10)
/// the guess holds a median 96 % of entries of the optimal working set and finds 80 % of
/// it (see `docs/design.md`, "The base guess"). A non-finite margin counts as no
/// violation (the solver's own checks handle the data).
pub fn base_violations<T: Real, const NX: usize, const NZ: usize, const NC: usize>(
    law: &FastLaw<'_, T, NX, NZ, NC>,
    p: &[T; NX],
    z_lower: &[T; NZ],
    z_upper: &[T; NZ],
    settings: &Settings<T>,
    guess: &mut [(usize, bool); NZ],
) -> usize {
    let base = BaseValues::at(law, p);
    base_violations_of(law, &base, z_lower, z_upper, settings, guess)
}

/// [`base_violations`] from the base values `base` (comparisons only).
pub fn base_violations_of<T: Real, const NX: usize, const NZ: usize, const NC: usize>(
    law: &FastLaw<'_, T, NX, NZ, NC>,
    base: &BaseValues<T, NZ, NC>,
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
    for (i, (v, (lo, hi))) in base
        .z
        .iter()
        .zip(z_lower.iter().zip(z_upper.iter()))
        .enumerate()
        .take(first)
    {
        if *v - *hi > tol {
            push(i, true);
        } else if *lo - *v > tol {
            push(i, false);
        }
    }
    for (i, margin) in base.row_margin.iter().enumerate() {
        if *margin < -tol {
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
    /// Vᵀ, NX × NZ (row j is column j of V), V = R⁻ᵀ F (√cost per rad, per rad/s).
    pub v_gain: &'a [[T; NZ]; NX],
    /// v₀ = R⁻ᵀ f₀, NZ.
    pub v_offset: &'a [T; NZ],
    /// (R⁻¹ V)ᵀ, NX × NZ, R⁻¹ V = H⁻¹ F: A v of the bound rows per unit parameter (pu per
    /// rad, per rad/s).
    pub bound_gain: &'a [[T; NZ]; NX],
    /// R⁻¹ v₀ = H⁻¹ f₀, NZ, pu.
    pub bound_offset: &'a [T; NZ],
    /// (M V)ᵀ, NX × NC, M V = G H⁻¹ F: A v of the general rows per unit parameter (units
    /// of w).
    pub row_gain: &'a [[T; NC]; NX],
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
        affine_map(self.v_gain, p, self.v_offset, &mut v);
        affine_map(self.bound_gain, p, self.bound_offset, &mut av_bound);
        affine_map(self.row_gain, p, self.row_offset, &mut av_row);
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

/// x ≥ lo, and `false` if either is NaN (as every comparison with a NaN).
#[inline(always)]
fn at_least<T: Real>(x: T, lo: T) -> bool {
    x >= lo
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

/// out = A p + off for all R outputs of an affine map, from Aᵀ (`cols`, NX × R: row j is
/// column j of A): every outᵢ is [`affine`]`(row i of A, p, offᵢ)` bit for bit (the same
/// products, the same two partial sums, the same order of additions), computed for
/// [`MAP_BLOCK`] outputs at a time: their partial sums stay in registers while the
/// columns are read in order, so the host vectorises the block (contiguous loads, no
/// chain of dependent additions across outputs) and the M4F, without SIMD, still loads
/// each pⱼ once per block. The last R mod `MAP_BLOCK` outputs are formed one at a time.
/// (2·NX + 1)·R floating-point operations, as R calls of [`affine`].
pub(crate) fn affine_map<T: Real, const NX: usize, const R: usize>(
    cols: &[[T; R]; NX],
    p: &[T; NX],
    off: &[T; R],
    out: &mut [T; R],
) {
    let (out_blocks, out_rest) = out.as_chunks_mut::<MAP_BLOCK>();
    let (off_blocks, off_rest) = off.as_chunks::<MAP_BLOCK>();
    let full = out_blocks.len();
    for (b, (o, f)) in out_blocks.iter_mut().zip(off_blocks.iter()).enumerate() {
        map_block::<T, NX, R, MAP_BLOCK>(cols, p, b, f, o);
    }
    for (k, (o, f)) in out_rest.iter_mut().zip(off_rest.iter()).enumerate() {
        let one = core::array::from_mut(o);
        let i = full.saturating_mul(MAP_BLOCK).saturating_add(k);
        map_block::<T, NX, R, 1>(cols, p, i, core::array::from_ref(f), one);
    }
}

/// Outputs per block of [`affine_map`]: 8 (two partial sums each, 16 accumulators: four
/// SSE2 registers per sum on the host, 16 of the M4F's 32 single-precision registers).
pub(crate) const MAP_BLOCK: usize = 8;

/// Block `b` (outputs b·B … b·B + B − 1) of [`affine_map`], in [`affine`]'s order: with
/// pairs of parameters, s₀ = a₀p₀, s₁ = a₁p₁, then s₀ += a₂ⱼp₂ⱼ, s₁ += a₂ⱼ₊₁p₂ⱼ₊₁, then
/// s₀ + s₁, the odd last term, and the offset last. A block beyond the columns (which
/// `affine_map` never asks for) leaves `out` as it is.
#[inline(never)]
#[allow(clippy::needless_range_loop)]
fn map_block<T: Real, const NX: usize, const R: usize, const B: usize>(
    cols: &[[T; R]; NX],
    p: &[T; NX],
    b: usize,
    off: &[T; B],
    out: &mut [T; B],
) {
    let block = |col: &[T; R]| col.as_chunks::<B>().0.get(b).copied();
    let (c2, cr) = cols.as_chunks::<2>();
    let (q2, qr) = p.as_chunks::<2>();
    let mut acc = [T::ZERO; B];
    if let (Some((c0, ct)), Some((q0, qt))) = (c2.split_first(), q2.split_first()) {
        let (Some(a0), Some(a1)) = (block(&c0[0]), block(&c0[1])) else {
            return;
        };
        let (mut s0, mut s1) = ([T::ZERO; B], [T::ZERO; B]);
        for k in 0..B {
            s0[k] = a0[k] * q0[0];
            s1[k] = a1[k] * q0[1];
        }
        for (c, q) in ct.iter().zip(qt.iter()) {
            let (Some(a0), Some(a1)) = (block(&c[0]), block(&c[1])) else {
                return;
            };
            for k in 0..B {
                s0[k] += a0[k] * q[0];
                s1[k] += a1[k] * q[1];
            }
        }
        for k in 0..B {
            acc[k] = s0[k] + s1[k];
        }
    }
    for (c, q) in cr.iter().zip(qr.iter()) {
        let Some(a) = block(c) else {
            return;
        };
        for k in 0..B {
            acc[k] += a[k] * *q;
        }
    }
    for k in 0..B {
        out[k] = off[k] + acc[k];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One variable z ∈ [−1, 1] and one slack s ≥ 0 with p ∈ ℝ¹: z = −2p, the row
    /// z ≤ 0.5 has margin 0.5 + 2p, the slack's multiplier is 3 − p.
    fn law() -> FastLaw<'static, f64, 1, 2, 1> {
        static GAIN: [[f64; 2]; 1] = [[-2.0, 0.0]];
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

    /// The map of every output from Aᵀ in blocks is `affine` of each row of A, bit for
    /// bit, for block-multiple and remainder lengths, odd and even NX, and with values of
    /// mixed magnitude and sign (where a different order of additions would round
    /// differently); and the base values are the map's, with the pinned entries exact.
    fn map_is_affine_per_row<const NX: usize, const R: usize>(seed: u64) -> usize {
        let mut state = seed;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let unit = (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            let scale = [1e-8, 1e-3, 1.0, 1e3, 1e8][(state % 5) as usize];
            unit * scale
        };
        let mut a = [[0.0f64; NX]; R];
        let mut cols = [[0.0f64; R]; NX];
        for i in 0..R {
            for j in 0..NX {
                a[i][j] = next();
                cols[j][i] = a[i][j];
            }
        }
        let p: [f64; NX] = core::array::from_fn(|_| next());
        let off: [f64; R] = core::array::from_fn(|_| next());
        let mut out = [f64::NAN; R];
        affine_map(&cols, &p, &off, &mut out);
        for i in 0..R {
            assert_eq!(
                out[i].to_bits(),
                affine(&a[i], &p, off[i]).to_bits(),
                "NX = {NX}, R = {R}, output {i}"
            );
        }
        // f32 as well (the M4F's scalar).
        let cols32: [[f32; R]; NX] =
            core::array::from_fn(|j| core::array::from_fn(|i| cols[j][i] as f32));
        let p32: [f32; NX] = core::array::from_fn(|j| p[j] as f32);
        let off32: [f32; R] = core::array::from_fn(|i| off[i] as f32);
        let mut out32 = [f32::NAN; R];
        affine_map(&cols32, &p32, &off32, &mut out32);
        for i in 0..R {
            let row: [f32; NX] = core::array::from_fn(|j| cols32[j][i]);
            assert_eq!(out32[i].to_bits(), affine(&row, &p32, off32[i]).to_bits());
        }
        R
    }

    #[test]
    fn affine_map_is_affine_per_row_bit_for_bit() {
        let mut n = 0;
        for seed in 1..20u64 {
            n += map_is_affine_per_row::<1, 1>(seed);
            n += map_is_affine_per_row::<1, 9>(seed);
            n += map_is_affine_per_row::<2, 8>(seed);
            n += map_is_affine_per_row::<3, 7>(seed);
            n += map_is_affine_per_row::<8, 41>(seed);
            n += map_is_affine_per_row::<8, 80>(seed);
            n += map_is_affine_per_row::<9, 17>(seed);
            n += map_is_affine_per_row::<13, 16>(seed);
        }
        assert_eq!(n, 19 * (1 + 9 + 8 + 7 + 41 + 80 + 17 + 16));
    }

    #[test]
    fn base_values_pin_the_offset_and_follow_the_map() {
        // A pinned entry whose gain is not zero (and p = ∞) still reads its offset
        // exactly; a free entry is K p + k.
        static GAIN: [[f64; 2]; 1] = [[-2.0, 5.0]];
        static OFFSET: [f64; 2] = [0.25, -0.0];
        let mut l = law();
        l.gain = &GAIN;
        l.offset = &OFFSET;
        let b = BaseValues::at(&l, &[0.5]);
        assert_eq!(b.z[0], -0.75);
        assert_eq!(b.z[1].to_bits(), (-0.0f64).to_bits());
        assert_eq!(b.row_margin[0], 1.5);
        let inf = BaseValues::at(&l, &[f64::INFINITY]);
        assert_eq!(inf.z[1].to_bits(), (-0.0f64).to_bits());
        assert!(inf.z[0].is_infinite());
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
