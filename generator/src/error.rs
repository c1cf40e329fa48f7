//! The generator's error type: every failure names the element, the field and the value.

use thiserror::Error;

/// Everything that can go wrong between `grid.json` and the emitted controller.
#[derive(Debug, Error)]
pub enum GenError {
    /// The file is not valid JSON, or does not match the documented schema
    /// (unknown, missing or mistyped field). serde reports line and column.
    #[error("grid.json: {0}")]
    Json(#[from] serde_json::Error),

    /// A field has a value the model cannot use.
    #[error("{element}: field `{field}` = {value}: {reason}")]
    Invalid {
        /// The element, e.g. `generators[2] (G3)`.
        element: String,
        /// The field name as written in grid.json.
        field: &'static str,
        /// The offending value, as text.
        value: String,
        /// Why it is rejected.
        reason: String,
    },

    /// The AC network falls apart into islands.
    #[error("the AC network is disconnected into {} islands: {}", islands.len(), format_islands(islands))]
    Islands {
        /// Bus ids of each island.
        islands: Vec<Vec<u32>>,
    },

    /// A matrix that has to be inverted is singular (or nearly so).
    #[error("{stage}: singular matrix ({what}), reciprocal condition estimate {rcond:e}")]
    Singular {
        /// The stage, e.g. `Kron reduction`.
        stage: &'static str,
        /// Which matrix.
        what: String,
        /// Estimated reciprocal condition number.
        rcond: f64,
    },

    /// Newton–Raphson did not converge.
    #[error(
        "power flow did not converge in {iterations} iterations: largest mismatch {mismatch_pu:e} pu at bus {bus}"
    )]
    PowerFlowDiverged {
        /// Iterations done.
        iterations: usize,
        /// Largest power mismatch left, pu on the system base.
        mismatch_pu: f64,
        /// Bus with the largest mismatch.
        bus: u32,
    },

    /// The operating point is not an equilibrium of the model.
    #[error(
        "operating point is not an equilibrium: ‖f(x_ss, u_ss)‖∞ = {residual:e} (tolerance {tolerance:e}); worst entry {worst}"
    )]
    NotEquilibrium {
        /// ‖f(x_ss, u_ss)‖∞ in rad/s or rad/s².
        residual: f64,
        /// The tolerance it exceeded.
        tolerance: f64,
        /// Which state derivative is worst.
        worst: String,
    },

    /// A numerical stage failed (matrix exponential, DARE, factorisation...).
    #[error("{stage}: {message}")]
    Numerical {
        /// The stage.
        stage: &'static str,
        /// What failed, with the numbers.
        message: String,
    },

    /// A generated value is NaN or infinite.
    #[error("non-finite value in {matrix}[{row}][{col}]")]
    NonFinite {
        /// The matrix name.
        matrix: String,
        /// Row index.
        row: usize,
        /// Column index.
        col: usize,
    },
}

fn format_islands(islands: &[Vec<u32>]) -> String {
    islands
        .iter()
        .enumerate()
        .map(|(k, buses)| {
            let ids: Vec<String> = buses.iter().map(|b| b.to_string()).collect();
            format!("island {} = buses {{{}}}", k + 1, ids.join(", "))
        })
        .collect::<Vec<_>>()
        .join("; ")
}

impl GenError {
    /// Shorthand for [`GenError::Invalid`].
    pub fn invalid(
        element: impl Into<String>,
        field: &'static str,
        value: impl std::fmt::Display,
        reason: impl Into<String>,
    ) -> Self {
        GenError::Invalid {
            element: element.into(),
            field,
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}
