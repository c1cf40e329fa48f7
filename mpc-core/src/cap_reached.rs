//! The command when the QP solver reaches its iteration cap (issue 10, item 3c).
//!
//! The dual active-set solver's last iterate is in general neither feasible nor optimal.
//! Two candidate plans z = (ũ_0 … ũ_{N−1}, s) are made feasible for the box and the soft
//! rows, and the one with the lower QP objective ½zᵀHz + fᵀz of *this* sample's QP is taken:
//!
//! 1. the solver's last iterate;
//! 2. the previous plan shifted by the samples since it was made (zeros, i.e. u_ss, past
//!    its end).
//!
//! Each is made feasible by clipping every input to the bounds z_lo ≤ z ≤ z_hi, then
//! giving every slack the smallest value with which each soft row of G z ≤ w holds (a row
//! is soft for the first slack column with a negative coefficient in it; rows without one
//! are hard and are not repaired: of the hard rows the command keeps only the box). The
//! command is then box-feasible and its objective is no worse than the shifted plan's.
//! Cost: two products with H (NZ²) and two with G (NC·NZ), about 10⁴ multiply-adds on the
//! shipped design, once per capped sample; flash: H and G (NZ² + NC·NZ entries).

use crate::qp::Real;

/// The candidate chosen when the cap is reached, and the evidence.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CapReached<T, const NZ: usize> {
    /// The chosen plan (feasible for the bounds and the soft rows).
    pub plan: [T; NZ],
    /// Its objective ½zᵀHz + fᵀz.
    pub objective: T,
    /// The objective of the solver's iterate made feasible (non-finite: unusable).
    pub iterate_objective: T,
    /// The objective of the shifted previous plan made feasible.
    pub shifted_objective: T,
    /// `true` if the iterate was chosen, `false` for the shifted plan.
    pub chose_iterate: bool,
}

/// ½zᵀHz + fᵀz. `h` is NZ × NZ, row-major.
pub fn objective<T: Real, const NZ: usize>(h: &[[T; NZ]; NZ], f: &[T; NZ], z: &[T; NZ]) -> T {
    let mut total = T::ZERO;
    for ((row, zi), fi) in h.iter().zip(z.iter()).zip(f.iter()) {
        let mut hz = T::ZERO;
        for (hij, zj) in row.iter().zip(z.iter()) {
            hz += *hij * *zj;
        }
        total += *zi * (T::HALF * hz + *fi);
    }
    total
}

/// Make `z` feasible for the bounds and the soft rows, in place (see the module docs).
/// `inputs` = N·NU: the first `inputs` entries are inputs, the rest slacks; the first
/// `n_eq` rows of `g` are equalities (not repaired).
pub fn make_feasible<T: Real, const NZ: usize, const NC: usize>(
    z: &mut [T; NZ],
    g: &[[T; NZ]; NC],
    w: &[T; NC],
    lower: &[T; NZ],
    upper: &[T; NZ],
    inputs: usize,
    n_eq: usize,
) {
    let inputs = inputs.min(NZ);
    for ((v, lo), hi) in z
        .iter_mut()
        .zip(lower.iter())
        .zip(upper.iter())
        .take(inputs)
    {
        let x = if v.is_finite() { *v } else { T::ZERO };
        *v = x.max(*lo).min(*hi);
        if !v.is_finite() {
            *v = T::ZERO;
        }
    }
    // Slacks: from max(lower bound, 0) up to what the soft rows need.
    let mut slack = [T::ZERO; NZ];
    for (k, s) in slack.iter_mut().enumerate().skip(inputs) {
        let lo = lower.get(k).copied().unwrap_or(T::ZERO);
        *s = if lo.is_finite() {
            lo.max(T::ZERO)
        } else {
            T::ZERO
        };
    }
    for (row, wi) in g.iter().zip(w.iter()).skip(n_eq) {
        let Some(k) = (inputs..NZ).find(|k| row.get(*k).is_some_and(|c| *c < T::ZERO)) else {
            continue;
        };
        let mut lhs = T::ZERO;
        for (gij, zj) in row.iter().zip(z.iter()).take(inputs) {
            lhs += *gij * *zj;
        }
        let (Some(coef), Some(s)) = (row.get(k).copied(), slack.get_mut(k)) else {
            continue;
        };
        let need = (lhs - *wi) / (T::ZERO - coef);
        if need.is_finite() && need > *s {
            *s = need;
        }
    }
    for (k, v) in z.iter_mut().enumerate().skip(inputs) {
        let s = slack.get(k).copied().unwrap_or(T::ZERO);
        let hi = upper.get(k).copied().unwrap_or(T::DEFAULT_INF_BOUND);
        *v = s.min(hi);
    }
}

/// The best of the two cap-reached candidates (see the module docs): `iterate` is the
/// solver's last z, `previous` the last plan, `shift` the samples since it was made (≥ 1),
/// `nu` inputs per sample, `horizon` samples; `f`, `w` this sample's QP.
#[allow(clippy::too_many_arguments)]
pub fn best_plan<T: Real, const NZ: usize, const NC: usize>(
    h: &[[T; NZ]; NZ],
    g: &[[T; NZ]; NC],
    f: &[T; NZ],
    w: &[T; NC],
    lower: &[T; NZ],
    upper: &[T; NZ],
    n_eq: usize,
    nu: usize,
    horizon: usize,
    iterate: &[T; NZ],
    previous: &[T; NZ],
    shift: usize,
) -> CapReached<T, NZ> {
    let inputs = nu.saturating_mul(horizon).min(NZ);
    let mut a = *iterate;
    make_feasible(&mut a, g, w, lower, upper, inputs, n_eq);
    let mut b = [T::ZERO; NZ];
    let start = shift.saturating_mul(nu);
    for (k, v) in b.iter_mut().enumerate().take(inputs) {
        let idx = start.saturating_add(k);
        *v = if idx < inputs {
            previous.get(idx).copied().unwrap_or(T::ZERO)
        } else {
            T::ZERO
        };
    }
    make_feasible(&mut b, g, w, lower, upper, inputs, n_eq);
    let ja = objective(h, f, &a);
    let jb = objective(h, f, &b);
    let chose_iterate = ja.is_finite() && (!jb.is_finite() || ja <= jb);
    let (plan, objective) = if chose_iterate { (a, ja) } else { (b, jb) };
    CapReached {
        plan,
        objective,
        iterate_objective: ja,
        shifted_objective: jb,
        chose_iterate,
    }
}
