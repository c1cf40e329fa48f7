//! The Gram table of all constraint rows for the solver's most-violated scan (issue 10,
//! "cheaper iterations"): G_all = A Aᵀ with A = [R⁻¹; M] ((NZ + NC) × NZ) in the solver's
//! transformed space, emitted as `CONSTRAINT_GRAM`, whole and row-major (entry (k, j) at
//! k(NZ + NC) + j, so that a working-set member's row is contiguous; see
//! `qp::QpData::gram`).
//!
//! Each entry is formed in f64 from the rows *as emitted* (rounded to the scalar type
//! first), then rounded once: the table is the Gram matrix of the very rows the controller
//! holds, to one rounding. Flash: (NZ + NC)² scalars (shipped grid: 121² = 14,641,
//! 58.6 KB in f32, 117 KB in f64; the symmetric half would do with half of it, at the price
//! of a strided, index-checked walk down a column in the scan).

use nalgebra::{DMatrix, DVector};

use crate::emit::{EmitInput, Item, to_scalar};
use crate::grid::Scalar;

/// Length of the table for `nz` bounds and `nc` rows.
pub fn table_len(nz: usize, nc: usize) -> usize {
    (nz + nc) * (nz + nc)
}

/// [R⁻¹; M][R⁻¹; M]ᵀ row-major, from `r_inv` (NZ × NZ) and `m` (NC × NZ) rounded to
/// `scalar`, as f64 (the emitter rounds it once more to `scalar`).
pub fn gram_table(r_inv: &DMatrix<f64>, m: &DMatrix<f64>, scalar: Scalar) -> DVector<f64> {
    let nz = r_inv.ncols();
    let rows: Vec<Vec<f64>> = r_inv
        .row_iter()
        .chain(m.row_iter())
        .map(|r| r.iter().map(|x| to_scalar(*x, scalar)).collect())
        .collect();
    let mut out = Vec::with_capacity(table_len(nz, m.nrows()));
    for a in &rows {
        for b in &rows {
            out.push(a.iter().zip(b.iter()).map(|(x, y)| x * y).sum());
        }
    }
    DVector::from_vec(out)
}

/// Append the table (dimension `NGRAM`, item `CONSTRAINT_GRAM`) to the emitted module.
pub fn add_gram(e: &mut EmitInput, r_inv: &DMatrix<f64>, m: &DMatrix<f64>) {
    let len = table_len(r_inv.ncols(), m.nrows());
    e.dims.push((
        "NGRAM".into(),
        len,
        " NGRAM = (NZ + NC)²: entries of the Gram table.".into(),
    ));
    e.dim_checks
        .push(("NGRAM".into(), "(NZ + NC) * (NZ + NC)".into()));
    e.items.push(Item::vector(
        "CONSTRAINT_GRAM",
        " G_all = A Aᵀ, A = [R⁻¹; M] ((NZ + NC)², dimensionless), row-major ((k, j) at k(NZ + NC) + j), formed in f64 from the emitted rows: the solver's most-violated scan at (NZ + NC)·|W| per iteration. Stage: gram.rs.",
        "NGRAM",
        &gram_table(r_inv, m, e.scalar),
    ));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gram_table_is_the_gram_matrix_of_the_rounded_rows() {
        // R⁻¹ upper triangular, one row of M.
        let r_inv = DMatrix::from_row_slice(2, 2, &[1.0, 0.1, 0.0, 2.0]);
        let m = DMatrix::from_row_slice(1, 2, &[0.3, -1.0]);
        let g = gram_table(&r_inv, &m, Scalar::F64);
        let a = DMatrix::from_row_slice(3, 2, &[1.0, 0.1, 0.0, 2.0, 0.3, -1.0]);
        let full = &a * a.transpose();
        assert_eq!(g.len(), table_len(2, 1));
        for k in 0..3 {
            for j in 0..3 {
                assert!((g[3 * k + j] - full[(k, j)]).abs() < 1e-15, "({k}, {j})");
            }
        }
        // f32: the entries are those of the f32-rounded rows (0.1 and 0.3 are not exact).
        let g32 = gram_table(&r_inv, &m, Scalar::F32);
        let r = |x: f64| f64::from(x as f32);
        assert_eq!(g32[0], 1.0 + r(0.1) * r(0.1));
        assert_eq!(g32[2], r(0.3) - r(0.1));
        assert_eq!(g32[6], g32[2]);
        assert_ne!(g32[0], g[0]);
    }
}
