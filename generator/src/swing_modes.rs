//! Eigenvalues of the classical-machine Â for `inspect` (stage 3's modal analysis), fast.
//!
//! Â = [[0, I], [A₂₁, A₂₂]] (2NG × 2NG): the angle rows are θ̇ = θ̇ (identity), the speed
//! rows θ̈ = A₂₁ θ + A₂₂ θ̇ with A₂₁ = −M⁻¹ ∂P_e/∂θ (NG × NG, 1/s²) and A₂₂ = −M⁻¹ D
//! (diagonal, 1/s). Two ways, both exact:
//!
//! - **Reduced** when A₂₂ = −α I (every machine has the same D/M, e.g. D = 0, the default
//!   of imported machines): Â v = λ v with v = (x, λ x) gives λ² x = A₂₁ x − α λ x, so each
//!   eigenvalue ν of A₂₁ gives the two λ = (−α ± √(α² + 4ν)) / 2. An NG × NG problem instead
//!   of 2NG × 2NG: about 8× fewer flops.
//! - **Full** otherwise (or when Â is not of that form): the 2NG × 2NG real problem.
//!
//! Both by faer's dense real eigenvalue solver (Hessenberg + multishift QR), several times
//! faster than nalgebra's Schur on these sizes (`bench --scale`, BENCHMARKS.md "Scale").
//! They agree with [`crate::linalg::complex_eigenvalues`] (nalgebra) to 1e-8 of the
//! spectrum's scale (`tests/tests/swing_modes.rs`), except the rigid-rotation pair of a
//! grid without converters, a double zero (Jordan block) that every method returns as
//! ±√ε·‖Â‖-sized noise.

use num_complex::Complex;

use nalgebra::DMatrix;

use crate::linalg::LinalgError;

/// How the eigenvalues were computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// From the NG eigenvalues of A₂₁ (A₂₂ = −α I).
    Reduced,
    /// The 2NG × 2NG problem.
    Full,
}

/// Eigenvalues of a dense real square matrix by faer.
///
/// `m`: n × n, finite. Errors: not square, not finite, or faer's QR not converging.
pub fn eigenvalues(m: &DMatrix<f64>, what: &'static str) -> Result<Vec<Complex<f64>>, LinalgError> {
    if !m.is_square() {
        return Err(LinalgError::NotSquare {
            what,
            rows: m.nrows(),
            cols: m.ncols(),
        });
    }
    if !m.iter().all(|v| v.is_finite()) {
        return Err(LinalgError::NotFinite { what });
    }
    let n = m.nrows();
    if n == 0 {
        return Ok(Vec::new());
    }
    let f = faer::Mat::<f64>::from_fn(n, n, |i, j| m[(i, j)]);
    f.eigenvalues()
        .map_err(|_| LinalgError::EigenNoConvergence { what })
}

/// α when `a` is [[0, I], [A₂₁, −α I]] with NG = n/2 (exact equality of the entries),
/// else `None`.
pub fn uniform_damping(a: &DMatrix<f64>) -> Option<f64> {
    let n = a.nrows();
    if n == 0 || !n.is_multiple_of(2) || !a.is_square() {
        return None;
    }
    let ng = n / 2;
    let alpha = -a[(ng, ng)];
    // Column by column (the storage order): column j of [[0], [A₂₁]] has zeros on top;
    // column ng + j of [[I], [−α I]] has its one 1 at row j and its one −α at row ng + j.
    for j in 0..ng {
        let left = a.column(j);
        let right = a.column(ng + j);
        let top_left = left.rows(0, ng);
        let (top_right, bottom_right) = (right.rows(0, ng), right.rows(ng, ng));
        let unit = |col: nalgebra::DVectorView<'_, f64>, at: usize, value: f64| {
            col.iter()
                .enumerate()
                .all(|(i, &x)| x == if i == at { value } else { 0.0 })
        };
        if !(top_left.iter().all(|&x| x == 0.0)
            && unit(top_right, j, 1.0)
            && unit(bottom_right, j, -alpha))
        {
            return None;
        }
    }
    alpha.is_finite().then_some(alpha)
}

/// The 2NG eigenvalues of Â (any order) and how they were computed.
///
/// Errors: `a` not square or not finite, or the eigenvalue iteration not converging.
pub fn swing_eigenvalues(
    a: &DMatrix<f64>,
    what: &'static str,
) -> Result<(Vec<Complex<f64>>, Method), LinalgError> {
    let Some(alpha) = uniform_damping(a) else {
        return Ok((eigenvalues(a, what)?, Method::Full));
    };
    let ng = a.nrows() / 2;
    let a21 = a.view((ng, 0), (ng, ng)).into_owned();
    let nu = eigenvalues(&a21, what)?;
    let mut out = Vec::with_capacity(2 * ng);
    for v in nu {
        // λ² + α λ − ν = 0.
        let disc = (Complex::new(alpha * alpha, 0.0) + v * 4.0).sqrt();
        out.push((disc - alpha) * 0.5);
        out.push((-disc - alpha) * 0.5);
    }
    Ok((out, Method::Reduced))
}
