//! The solver's per-solve setup as maps affine in the parameter p (issue 10, the fixed
//! per-solve work): with the QP's linear term f = F p + f₀ and A = [R⁻¹; M] the
//! constraint rows in the solver's transformed space,
//!
//! ```text
//! v = R⁻ᵀ f = V p + v₀,   V = R⁻ᵀ F (NZ × NX),        v₀ = R⁻ᵀ f₀,
//! R⁻¹ v     = H⁻¹ F p + H⁻¹ f₀                        (the bound rows' A v, NZ × NX),
//! M v       = G H⁻¹ F p + G H⁻¹ f₀                    (the general rows' A v, NC × NX),
//! ```
//!
//! and the weights 1/‖aₖ‖² of the normalised choice of the constraint to add, constants
//! (emitted as the `SETUP_*` items, read by `fast::SetupMaps`). Online, v and A v then cost
//! (2·NZ + NC)·NX multiply-adds (shipped grid: 976) instead of the back substitution and
//! the products with every row (NZ² + NC·NZ = 4,961), and no division.
//!
//! Each map is formed in f64 from the rows, F and f₀ *as emitted* (rounded to the scalar
//! type first), then rounded once, like the Gram table (`gram.rs`): A v is the product of
//! the very rows the controller holds with the v it forms, to one rounding of the map.

use nalgebra::{DMatrix, DVector};

use crate::condense::CondensedQp;
use crate::emit::{EmitInput, Item, to_scalar};
use crate::grid::Scalar;

/// The maps of the module docs, in f64 (rounded once more to the scalar type on emission).
#[derive(Clone, Debug)]
pub struct SetupMaps {
    /// V = R⁻ᵀ F, NZ × NX.
    pub v_gain: DMatrix<f64>,
    /// v₀ = R⁻ᵀ f₀, NZ.
    pub v_offset: DVector<f64>,
    /// R⁻¹ V = H⁻¹ F, NZ × NX.
    pub bound_gain: DMatrix<f64>,
    /// R⁻¹ v₀, NZ.
    pub bound_offset: DVector<f64>,
    /// M V = G H⁻¹ F, NC × NX.
    pub row_gain: DMatrix<f64>,
    /// M v₀, NC.
    pub row_offset: DVector<f64>,
    /// 1/‖rₖ‖² of the rows of R⁻¹ (the scalar's largest finite value for a zero row), NZ.
    pub bound_weight: DVector<f64>,
    /// 1/‖mᵢ‖² of the rows of M, NC.
    pub row_weight: DVector<f64>,
    /// ‖rₖ‖₂ of the rows of R⁻¹, NZ, rounded up (times 1 + 4ε of the scalar).
    pub bound_norm: DVector<f64>,
    /// ‖mᵢ‖₂ of the rows of M, NC, rounded up.
    pub row_norm: DVector<f64>,
    /// Σₖ|Vₖⱼ| of each column of V, NX, rounded up.
    pub v_gain_abs_colsum: DVector<f64>,
}

/// 1 + 4ε of `scalar`: a stored norm times it is not below the exact one after rounding.
fn round_up_factor(scalar: Scalar) -> f64 {
    match scalar {
        Scalar::F64 => 1.0 + 4.0 * f64::EPSILON,
        Scalar::F32 => 1.0 + 4.0 * f64::from(f32::EPSILON),
    }
}

/// ‖row‖₂ of every row of `a`, rounded up.
fn norms(a: &DMatrix<f64>, scalar: Scalar) -> DVector<f64> {
    let up = round_up_factor(scalar);
    DVector::from_iterator(a.nrows(), a.row_iter().map(|r| r.norm() * up))
}

fn rounded(m: &DMatrix<f64>, scalar: Scalar) -> DMatrix<f64> {
    m.map(|x| to_scalar(x, scalar))
}

/// 1/‖row‖² of every row of `a`; the scalar's largest finite value for a zero (or
/// non-finite) row, as the solver's own weights (`qp::Workspace::set_row_weights`).
fn weights(a: &DMatrix<f64>, scalar: Scalar) -> DVector<f64> {
    let max = match scalar {
        Scalar::F64 => f64::MAX,
        Scalar::F32 => f64::from(f32::MAX),
    };
    DVector::from_iterator(
        a.nrows(),
        a.row_iter().map(|r| {
            let n2 = r.norm_squared();
            if n2 > 0.0 && n2.is_finite() {
                (1.0 / n2).min(max)
            } else {
                max
            }
        }),
    )
}

/// The maps of `qp` for the controller in `scalar`.
pub fn setup_maps(qp: &CondensedQp, scalar: Scalar) -> SetupMaps {
    let r_inv = rounded(&qp.r_inv, scalar);
    let m = rounded(&qp.m, scalar);
    let f = rounded(&qp.f, scalar);
    let f0 = qp.f0.map(|x| to_scalar(x, scalar));
    let v_gain = r_inv.transpose() * &f;
    let v_offset = r_inv.transpose() * &f0;
    SetupMaps {
        bound_gain: &r_inv * &v_gain,
        bound_offset: &r_inv * &v_offset,
        row_gain: &m * &v_gain,
        row_offset: &m * &v_offset,
        bound_weight: weights(&r_inv, scalar),
        row_weight: weights(&m, scalar),
        bound_norm: norms(&r_inv, scalar),
        row_norm: norms(&m, scalar),
        v_gain_abs_colsum: DVector::from_iterator(
            v_gain.ncols(),
            v_gain
                .column_iter()
                .map(|c| c.iter().map(|x| x.abs()).sum::<f64>() * round_up_factor(scalar)),
        ),
        v_gain,
        v_offset,
    }
}

/// Append the maps to the emitted module (the `SETUP_*` items).
pub fn add_items(emitted: &mut EmitInput, maps: &SetupMaps) {
    let stage = " Stage: setup_maps.rs.";
    emitted.items.extend([
        Item::matrix(
            "SETUP_V_GAIN",
            &format!(" Vᵀ (NX × NZ, row j = column j of V), V = R⁻ᵀF: the solver's v = R⁻ᵀ f = V p + SETUP_V_OFFSET (√cost per rad, per rad/s). Transposed: each column pⱼ·(row j) is added to every output in one pass (fast::affine_map).{stage}"),
            "NX",
            "NZ",
            &maps.v_gain.transpose(),
        ),
        Item::vector(
            "SETUP_V_OFFSET",
            &format!(" v₀ = R⁻ᵀ f₀ (NZ).{stage}"),
            "NZ",
            &maps.v_offset,
        ),
        Item::matrix(
            "SETUP_BOUND_GAIN",
            &format!(" (R⁻¹V)ᵀ (NX × NZ), R⁻¹V = H⁻¹F: A v of the bound rows per unit parameter (pu per rad, per rad/s), the Gram scan's seed.{stage}"),
            "NX",
            "NZ",
            &maps.bound_gain.transpose(),
        ),
        Item::vector(
            "SETUP_BOUND_OFFSET",
            &format!(" R⁻¹v₀ = H⁻¹f₀ (NZ), pu.{stage}"),
            "NZ",
            &maps.bound_offset,
        ),
        Item::matrix(
            "SETUP_ROW_GAIN",
            &format!(" (M V)ᵀ (NX × NC), M V = G H⁻¹F: A v of the general rows per unit parameter (units of w per rad, per rad/s).{stage}"),
            "NX",
            "NC",
            &maps.row_gain.transpose(),
        ),
        Item::vector(
            "SETUP_ROW_OFFSET",
            &format!(" M v₀ = G H⁻¹f₀ (NC), units of w.{stage}"),
            "NC",
            &maps.row_offset,
        ),
        Item::vector(
            "SETUP_BOUND_WEIGHT",
            &format!(" 1/‖rₖ‖² of the rows of R⁻¹ (NZ, dimensionless): the weights of the normalised choice of the bound to add.{stage}"),
            "NZ",
            &maps.bound_weight,
        ),
        Item::vector(
            "SETUP_ROW_WEIGHT",
            &format!(" 1/‖mᵢ‖² of the rows of M = G R⁻¹ (NC, dimensionless): the weights of the normalised choice of the row to add.{stage}"),
            "NC",
            &maps.row_weight,
        ),
        Item::vector(
            "SETUP_BOUND_NORM",
            &format!(" ‖rₖ‖₂ of the rows of R⁻¹ (NZ, dimensionless, rounded up): the final check's Gram proof (qp::RowProof).{stage}"),
            "NZ",
            &maps.bound_norm,
        ),
        Item::vector(
            "SETUP_ROW_NORM",
            &format!(" ‖mᵢ‖₂ of the rows of M (NC, dimensionless, rounded up): the final check's Gram proof.{stage}"),
            "NC",
            &maps.row_norm,
        ),
        Item::vector(
            "SETUP_V_ABS_COLSUM",
            &format!(" Σₖ|Vₖⱼ| of each column of V (NX, rounded up): bounds ‖|V||p|‖ for the rounding of v and A v.{stage}"),
            "NX",
            &maps.v_gain_abs_colsum,
        ),
    ]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline;

    /// On the shipped grid: the maps reproduce, at sampled parameters, v and A v formed
    /// the solver's way (v by R⁻ᵀ f from f = F p + f₀, then each row times v), and the
    /// weights are the reciprocal squared row norms of the Gram table's diagonal.
    #[test]
    fn maps_equal_the_products_they_replace() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../grid.json");
        let text = std::fs::read_to_string(path).expect("grid.json");
        let designed = pipeline::design(&text).expect("design");
        let qp = &designed.design.qp;
        let maps = setup_maps(qp, Scalar::F64);
        let gram = crate::gram::gram_table(&qp.r_inv, &qp.m, Scalar::F64);
        let width = qp.nz + qp.nc();
        for s in 0..10 {
            let p = DVector::from_fn(qp.nx, |i, _| 0.1 * (((s * 7 + i * 13) % 11) as f64 - 5.0));
            let f = &qp.f * &p + &qp.f0;
            let v = qp.r_inv.transpose() * &f;
            let v_map = &maps.v_gain * &p + &maps.v_offset;
            let scale = 1.0 + v.amax();
            assert!((&v - &v_map).amax() < 1e-9 * scale, "v");
            let av_b = &qp.r_inv * &v;
            let av_g = &qp.m * &v;
            let b_map = &maps.bound_gain * &p + &maps.bound_offset;
            let g_map = &maps.row_gain * &p + &maps.row_offset;
            assert!((&av_b - &b_map).amax() < 1e-9 * (1.0 + av_b.amax()), "R⁻¹v");
            assert!((&av_g - &g_map).amax() < 1e-9 * (1.0 + av_g.amax()), "M v");
        }
        for k in 0..width {
            let w = if k < qp.nz {
                maps.bound_weight[k]
            } else {
                maps.row_weight[k - qp.nz]
            };
            let diag = gram[k * width + k];
            assert!(diag > 0.0);
            assert!((w * diag - 1.0).abs() < 1e-12, "weight {k}");
            let norm = if k < qp.nz {
                maps.bound_norm[k]
            } else {
                maps.row_norm[k - qp.nz]
            };
            assert!(
                norm * norm >= diag && norm * norm <= diag * (1.0 + 1e-14),
                "norm {k}"
            );
        }
    }

    /// A zero row gets the scalar's largest finite value, as the solver's own rule.
    #[test]
    fn a_zero_row_gets_the_largest_weight() {
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 3.0, 4.0]);
        let w32 = weights(&a, Scalar::F32);
        assert_eq!(w32[0], f64::from(f32::MAX));
        assert_eq!(w32[1], 1.0 / 25.0);
        assert_eq!(weights(&a, Scalar::F64)[0], f64::MAX);
    }
}
