//! Stage 3: the continuous linear model (Â, B̂) about the operating point (17)–(19).
//!
//! In: an [`OperatingPoint`]. Out: [`ContinuousModel`] with analytic Jacobians of f.

use nalgebra::{DMatrix, DVector};

use crate::error::GenError;
use crate::operating_point::OperatingPoint;

/// x̃̇ = Â x̃ + B̂ ũ, deviations from (x_ss, u_ss).
#[derive(Clone, Debug, PartialEq)]
pub struct ContinuousModel {
    /// Â = ∂f/∂x, 2NG × 2NG, 1/s (angle rows) and pu/(rad·s²)-type (speed rows).
    pub a: DMatrix<f64>,
    /// B̂ = ∂f/∂u, 2NG × 2NH, rad/(s²·pu) in the speed rows, 0 in the angle rows.
    pub b: DMatrix<f64>,
    /// x_ss, 2NG: rad, rad/s.
    pub x_ss: DVector<f64>,
    /// u_ss, 2NH: pu.
    pub u_ss: DVector<f64>,
}

/// Linearise the plant at its operating point.
pub fn linearise(op: &OperatingPoint) -> ContinuousModel {
    let (a, b) = op.plant.jacobians(&op.x_ss, &op.u_ss);
    ContinuousModel {
        a,
        b,
        x_ss: op.x_ss.clone(),
        u_ss: op.u_ss.clone(),
    }
}

/// One continuous eigenvalue with its modal figures.
#[derive(Clone, Debug, PartialEq)]
pub struct Mode {
    /// Real part, 1/s.
    pub re: f64,
    /// Imaginary part, rad/s.
    pub im: f64,
    /// Frequency |Im|/2π, Hz.
    pub freq_hz: f64,
    /// Damping ratio −Re/|λ| (1 for a real stable pole, −1 for a real unstable one).
    pub damping_ratio: f64,
}

/// Eigenvalues of a real matrix with frequency and damping, sorted by real part (descending).
/// For Â of the classical-machine form the NG-sized problem where it is exact
/// ([`crate::swing_modes`]); by faer's dense eigenvalue solver.
///
/// Errors: `a` not finite, or the eigenvalue iteration not converging.
pub fn modes(a: &DMatrix<f64>) -> Result<Vec<Mode>, GenError> {
    let (eigenvalues, _) =
        crate::swing_modes::swing_eigenvalues(a, "Â").map_err(|e| GenError::Numerical {
            stage: "modal analysis",
            message: e.to_string(),
        })?;
    let mut v: Vec<Mode> = eigenvalues
        .iter()
        .map(|l| {
            let mag = l.norm();
            Mode {
                re: l.re,
                im: l.im,
                freq_hz: l.im.abs() / (2.0 * std::f64::consts::PI),
                damping_ratio: if mag > 0.0 { -l.re / mag } else { 0.0 },
            }
        })
        .collect();
    v.sort_by(|a, b| {
        b.re.total_cmp(&a.re)
            .then(b.im.abs().total_cmp(&a.im.abs()))
            .then(b.im.total_cmp(&a.im))
    });
    Ok(v)
}
