//! Stage 5: the terminal weight P̄, the infinite-horizon LQR solution of the discrete model.
//!
//! In: `A`, `B`, `Q̄`, `R̄`. Out: [`TerminalWeight`] (DARE solution, gain, spectral radius).
//! A model that cannot be stabilised (the DARE has no stabilising solution) is an error.

use nalgebra::DMatrix;

use crate::error::GenError;
use crate::linalg;

/// P̄ and the LQR gain.
#[derive(Clone, Debug, PartialEq)]
pub struct TerminalWeight {
    /// P̄, NX × NX, symmetric PSD: solves P = AᵀPA − AᵀPB(R + BᵀPB)⁻¹BᵀPA + Q.
    pub p: DMatrix<f64>,
    /// K, NU × NX: the LQR law ũ = −K x̃.
    pub k: DMatrix<f64>,
    /// ρ(A − BK), the closed-loop spectral radius (< 1).
    pub closed_loop_spectral_radius: f64,
    /// Relative Riccati residual.
    pub residual: f64,
}

/// Solve the DARE for the terminal weight.
pub fn terminal_weight(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<TerminalWeight, GenError> {
    let d = linalg::dare(a, b, q, r).map_err(|e| GenError::Numerical {
        stage: "LQR terminal weight (DARE)",
        message: format!(
            "{e}; the model cannot be stabilised with these weights (controller.q_angle, controller.q_speed, controller.r_input)"
        ),
    })?;
    Ok(TerminalWeight {
        p: d.p,
        k: d.k,
        closed_loop_spectral_radius: d.closed_loop_spectral_radius,
        residual: d.residual,
    })
}
