//! The fast common path of the online solver, precomputed: the QP's solution on its
//! base working set and every margin, as affine functions of the parameter p.
//!
//! In: a [`CondensedQp`]. Out: a [`FastLaw`], plain data the emitter prints (the
//! `FAST_*` items) and `generated/src/fast.rs` evaluates.
//!
//! The base working set W₀ is the trailing block of bounds that the unconstrained
//! minimiser always meets: the slacks at their lower bound 0 (the exact penalty ρ > 0
//! pushes them there). With the free variables z_F and the pinned ones z_P = lo_P:
//!
//! ```text
//! z_F = −H_FF⁻¹ (F_F p + f₀,F + H_FP lo_P)          (the law z = K p + k)
//! λ_P = H_PF z_F + H_PP lo_P + F_P p + f₀,P          (multipliers of −z_P ≤ −lo_P)
//! margin of row i = w₀,ᵢ + Sᵢ p − gᵢ z               (≥ 0 when the row holds)
//! ```
//!
//! so z, λ_P and the row margins are K p + k, Λ p + λ₀ and Σ p + σ₀ with K = −H_FF⁻¹F_F
//! (zero rows for P), Σ = S − G K, σ₀ = w₀ − G k. If every margin (rows, and the box
//! z_lo ≤ z ≤ z_hi on the free entries) is ≥ −primal_tol and λ_P ≥ −dual_tol, z is the
//! QP's solution (KKT with W₀), found with (NZ + NC + |P|)·NX multiply-adds.

use nalgebra::{DMatrix, DVector};

use crate::condense::CondensedQp;
use crate::emit::{EmitInput, Item};
use crate::error::GenError;
use crate::mpc::NO_BOUND;

/// The affine fast law of one condensed QP (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct FastLaw {
    /// K, NZ × NX: z = K p + k on the base working set (pu per rad, pu per rad/s; zero
    /// rows for the pinned slacks).
    pub gain: DMatrix<f64>,
    /// k, NZ: the constant part (pu; the pinned slacks at their lower bound).
    pub offset: DVector<f64>,
    /// Σ = S − G K, NC × NX: row margins w − G z per unit parameter.
    pub row_margin_gain: DMatrix<f64>,
    /// σ₀ = w₀ − G k, NC: the constant part of the row margins.
    pub row_margin_offset: DVector<f64>,
    /// First pinned index: bounds `pinned_first … NZ−1` are in W₀ at their lower side.
    pub pinned_first: usize,
    /// Λ, |P| × NX: multipliers of the pinned bounds per unit parameter.
    pub dual_gain: DMatrix<f64>,
    /// λ₀, |P|: their constant part (ρ for the slacks).
    pub dual_offset: DVector<f64>,
}

fn numerical(message: String) -> GenError {
    GenError::Numerical {
        stage: "fast_law",
        message,
    }
}

/// The fast law of `qp`: W₀ = the slacks (the last `n_slack` variables) at their lower
/// bound, which must be finite.
pub fn fast_law(qp: &CondensedQp) -> Result<FastLaw, GenError> {
    let (nz, nx) = (qp.nz, qp.nx);
    let pinned_first = nz.saturating_sub(qp.n_slack);
    let nf = pinned_first;
    let np = nz - nf;
    let mut lo_p = DVector::zeros(np);
    for (k, i) in (nf..nz).enumerate() {
        let lo = qp.z_lower[i];
        if lo <= -NO_BOUND {
            return Err(numerical(format!(
                "slack z[{i}] has no lower bound; the fast law pins the slacks at it"
            )));
        }
        lo_p[k] = lo;
    }
    let h_ff = qp.h.view((0, 0), (nf, nf)).into_owned();
    let h_fp = qp.h.view((0, nf), (nf, np)).into_owned();
    let h_pf = qp.h.view((nf, 0), (np, nf)).into_owned();
    let h_pp = qp.h.view((nf, nf), (np, np)).into_owned();
    let f_f = qp.f.view((0, 0), (nf, nx)).into_owned();
    let f_p = qp.f.view((nf, 0), (np, nx)).into_owned();
    let f0_f = qp.f0.rows(0, nf).into_owned();
    let f0_p = qp.f0.rows(nf, np).into_owned();
    let chol = h_ff
        .cholesky()
        .ok_or_else(|| numerical("the free block of H is not positive definite".into()))?;
    let k_f = -chol.solve(&f_f);
    let off_f = -chol.solve(&(f0_f + &h_fp * &lo_p));
    let mut gain = DMatrix::zeros(nz, nx);
    gain.view_mut((0, 0), (nf, nx)).copy_from(&k_f);
    let mut offset = DVector::zeros(nz);
    offset.rows_mut(0, nf).copy_from(&off_f);
    offset.rows_mut(nf, np).copy_from(&lo_p);
    let dual_gain = &h_pf * &k_f + f_p;
    let dual_offset = &h_pf * &off_f + &h_pp * &lo_p + f0_p;
    let row_margin_gain = &qp.s - &qp.g * &gain;
    let row_margin_offset = &qp.w0 - &qp.g * &offset;
    let all_finite = gain.iter().chain(offset.iter()).all(|v| v.is_finite())
        && row_margin_gain.iter().all(|v| v.is_finite())
        && row_margin_offset.iter().all(|v| v.is_finite())
        && dual_gain
            .iter()
            .chain(dual_offset.iter())
            .all(|v| v.is_finite());
    if !all_finite {
        return Err(numerical(
            "a coefficient of the fast law is not finite".into(),
        ));
    }
    Ok(FastLaw {
        gain,
        offset,
        row_margin_gain,
        row_margin_offset,
        pinned_first,
        dual_gain,
        dual_offset,
    })
}

/// Append the law to the emitted module: the `FAST_*` items and `FAST_PINNED_FIRST`.
pub fn add_items(emitted: &mut EmitInput, law: &FastLaw) {
    let stage = " Stage: fast_law.rs.";
    emitted.dims.push((
        "FAST_PINNED_FIRST".into(),
        law.pinned_first,
        " First variable of the fast path's base working set W₀ = {zᵢ ≥ z_lo,ᵢ : i ≥ FAST_PINNED_FIRST} (the slacks).".into(),
    ));
    emitted
        .dim_checks
        .push(("FAST_PINNED_FIRST".into(), "NZ - N_SLACK".into()));
    emitted.items.extend([
        Item::matrix(
            "FAST_GAIN",
            &format!(
                " Kᵀ (NX × NZ, row j = column j of K): z = K p + FAST_OFFSET, the QP's solution on W₀ (pu per rad, pu per rad/s; zero columns on W₀); K = −H_FF⁻¹F_F. Transposed: each column pⱼ·(row j) is added to every output in one pass (fast::affine_map).{stage}"
            ),
            "NX",
            "NZ",
            &law.gain.transpose(),
        ),
        Item::vector(
            "FAST_OFFSET",
            &format!(" k (NZ), pu: the constant part of the fast law (W₀ at its lower bound).{stage}"),
            "NZ",
            &law.offset,
        ),
        Item::matrix(
            "FAST_ROW_MARGIN_GAIN",
            &format!(
                " Σᵀ (NX × NC), Σ = S − G K: the row margins w − G z on W₀ per unit parameter (units of w per rad, per rad/s).{stage}"
            ),
            "NX",
            "NC",
            &law.row_margin_gain.transpose(),
        ),
        Item::vector(
            "FAST_ROW_MARGIN_OFFSET",
            &format!(" σ₀ = w₀ − G k (NC): the constant part of the row margins.{stage}"),
            "NC",
            &law.row_margin_offset,
        ),
        Item::matrix(
            "FAST_DUAL_GAIN",
            &format!(
                " Λ (N_SLACK × NX): multipliers of W₀ per unit parameter (cost units per pu, per rad).{stage}"
            ),
            "N_SLACK",
            "NX",
            &law.dual_gain,
        ),
        Item::vector(
            "FAST_DUAL_OFFSET",
            &format!(" λ₀ (N_SLACK): the constant part of W₀'s multipliers (the penalties ρ).{stage}"),
            "N_SLACK",
            &law.dual_offset,
        ),
    ]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline;

    /// On the shipped grid: where the law's point passes its margins, it satisfies the
    /// KKT conditions of the full QP (checked independently with H, F, G, S), and the
    /// slacks' multipliers are the penalties ρ (H is block diagonal, F has no slack rows).
    #[test]
    fn law_is_the_kkt_point_on_the_base_working_set() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../grid.json");
        let text = std::fs::read_to_string(path).expect("grid.json");
        let designed = pipeline::design(&text).expect("design");
        let qp = &designed.design.qp;
        let law = fast_law(qp).expect("fast law");
        assert!(qp.n_slack > 0);
        for k in 0..qp.n_slack {
            assert_eq!(law.dual_offset[k], qp.f0[law.pinned_first + k]);
            assert!(law.dual_gain.row(k).iter().all(|v| v.abs() < 1e-12));
        }
        let mut checked = 0;
        for s in 0..40 {
            let p = DVector::from_fn(qp.nx, |i, _| 1e-3 * (((s * 7 + i * 13) % 11) as f64 - 5.0));
            let z = &law.gain * &p + &law.offset;
            let margins = &law.row_margin_gain * &p + &law.row_margin_offset;
            // Independent residuals: stationarity on the free block, the margins.
            let grad = &qp.h * &z + qp.linear_term(&p);
            let free_res = grad.rows(0, law.pinned_first).amax();
            assert!(
                free_res < 1e-9 * (1.0 + grad.amax()),
                "stationarity {free_res}"
            );
            let direct = qp.rhs(&p) - &qp.g * &z;
            assert!((&direct - &margins).amax() < 1e-9, "margins");
            if margins.min() >= 0.0 {
                checked += 1;
            }
        }
        assert!(
            checked > 0,
            "no sampled parameter inside the unconstrained region"
        );
    }
}
