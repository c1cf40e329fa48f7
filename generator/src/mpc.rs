//! Stage: the MPC problem as plain data, in deviation variables (paper (27)).
//!
//! In: the discrete model (`A`, `B`), the weights and the constraint families chosen in
//! `grid.json`. Out: [`MpcProblem`], consumed by two *independent* formulations:
//! the condensed QP ([`crate::condense`]) that the embedded controller solves, and the
//! sparse reference QP on clarabel ([`crate::reference`]) that checks it.
//!
//! The problem, for a parameter `p = x̃_0` (the delay-compensated state deviation):
//!
//! ```text
//! minimise   Σ_{l=0}^{N-1} ( x̃_lᵀ Q x̃_l + ũ_lᵀ R ũ_l ) + x̃_Nᵀ P x̃_N
//!            + Σ_k ( ρ_k s_k + γ_k s_k² )
//! subject to x̃_{l+1} = A x̃_l + B ũ_l,                 l = 0 … N-1
//!            u_lo ≤ ũ_l ≤ u_hi,                         l = 0 … N-1
//!            E_x x̃_l + E_u ũ_l ≤ e           (hard family,   l in its stages)
//!            E_x x̃_l + E_u ũ_l − s_k·1 ≤ e   (soft family k, l in its stages), s_k ≥ 0
//!            E_x x̃_l + E_u ũ_l = e           (equality family, l in its stages)
//! ```
//!
//! A family that includes stage `N` must have `E_u = 0` there (there is no `ũ_N`).
//! Decision vector of the condensed form: `z = (ũ_0, …, ũ_{N-1}, s_0, …, s_{ns-1})`.

use nalgebra::{DMatrix, DVector};

/// How a constraint family enters the QP.
#[derive(Clone, Debug, PartialEq)]
pub enum FamilyKind {
    /// Hard inequality rows `E_x x̃ + E_u ũ ≤ e`.
    Hard,
    /// Soft inequality rows `E_x x̃ + E_u ũ − s ≤ e` sharing one slack `s ≥ 0`, whose cost
    /// is `penalty_linear·s + penalty_quadratic·s²`. The linear weight is an exact
    /// (L1) penalty when it exceeds the sum of the hard problem's multipliers of the family.
    Soft {
        /// ρ, the exact-penalty weight (cost units per unit of violation).
        penalty_linear: f64,
        /// γ > 0, a small quadratic weight that keeps the Hessian positive definite.
        penalty_quadratic: f64,
    },
    /// Equality rows `E_x x̃ + E_u ũ = e`.
    Equality,
}

/// A family of linear constraints repeated over a range of stages.
#[derive(Clone, Debug, PartialEq)]
pub struct ConstraintFamily {
    /// Name used in reports and errors (e.g. `"angle (36)"`).
    pub name: String,
    /// `E_x`, rows × NX: coefficients on the state deviation x̃_l.
    pub ex: DMatrix<f64>,
    /// `E_u`, rows × NU: coefficients on the input deviation ũ_l.
    pub eu: DMatrix<f64>,
    /// `e`, rows: right-hand side.
    pub e: DVector<f64>,
    /// First stage `l` the rows apply at (inclusive).
    pub first_stage: usize,
    /// Last stage `l` the rows apply at (inclusive, ≤ N).
    pub last_stage: usize,
    /// Hard, soft or equality.
    pub kind: FamilyKind,
}

impl ConstraintFamily {
    /// Number of rows per stage.
    pub fn rows(&self) -> usize {
        self.e.len()
    }
    /// Number of stages the family applies at.
    pub fn stages(&self) -> usize {
        self.last_stage + 1 - self.first_stage
    }
}

/// One MPC problem, in deviation variables around the operating point.
#[derive(Clone, Debug, PartialEq)]
pub struct MpcProblem {
    /// `A`, NX × NX: discrete state matrix (dimensionless per sample).
    pub a: DMatrix<f64>,
    /// `B`, NX × NU: discrete input matrix.
    pub b: DMatrix<f64>,
    /// `Q̄`, NX × NX, symmetric PSD: stage state weight.
    pub q: DMatrix<f64>,
    /// `R̄`, NU × NU, symmetric PD: stage input weight.
    pub r: DMatrix<f64>,
    /// `P̄`, NX × NX, symmetric PSD: terminal weight (DARE solution).
    pub p: DMatrix<f64>,
    /// N, the horizon in samples (≥ 1).
    pub horizon: usize,
    /// Lower bound on every ũ_l, NU (pu current deviation).
    pub u_lower: DVector<f64>,
    /// Upper bound on every ũ_l, NU (pu current deviation).
    pub u_upper: DVector<f64>,
    /// The constraint families; soft ones get slacks in this order.
    pub families: Vec<ConstraintFamily>,
}

impl MpcProblem {
    /// NX, the state dimension.
    pub fn nx(&self) -> usize {
        self.a.nrows()
    }
    /// NU, the input dimension.
    pub fn nu(&self) -> usize {
        self.b.ncols()
    }
    /// Number of slack variables (one per soft family).
    pub fn n_slack(&self) -> usize {
        self.families
            .iter()
            .filter(|f| matches!(f.kind, FamilyKind::Soft { .. }))
            .count()
    }
    /// NZ = N·NU + slacks, the number of decision variables of the condensed QP.
    pub fn nz(&self) -> usize {
        self.horizon * self.nu() + self.n_slack()
    }
}

/// A bound at or beyond ±`NO_BOUND` means "no bound" (the QP batch format's convention:
/// JSON has no infinity, and the generated constants must be finite).
pub const NO_BOUND: f64 = 1e20;
