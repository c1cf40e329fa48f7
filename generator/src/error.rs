//! The generator's error type: every failure names the element, the field and the value.

use thiserror::Error;

/// Everything that can go wrong between `grid.json` and the emitted controller.
#[derive(Debug, Error)]
pub enum GenError {
    /// The file is not valid JSON, or does not match the documented schema
    /// (unknown, missing, mistyped or out-of-range field). Names the JSON path of the
    /// offending value (when known) and serde's line and column; the caller names the file.
    #[error("{0}")]
    Json(JsonError),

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
        "power flow did not converge in {iterations} iterations: largest mismatch {mismatch_pu:e} pu at bus {bus}; the scheduled injections (`p_mw`, `q_mvar` of loads and shunts, `p_mw` of generators, `p_mw`, `q_from_mvar`, `q_to_mvar` of links) or the set-points (`v_set_pu`, `angle_deg`) or the branch reactances (`x_pu`, negative for series capacitors) have no power-flow solution from a flat start"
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
        "operating_point: not an equilibrium (check `theta_rad`, `theta_dot_rad_s`, `i_re_pu`, `i_im_pu`): ‖f(x_ss, u_ss)‖∞ = {residual:e} (tolerance {tolerance:e}); worst entry {worst}"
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

/// A parse error of grid.json: serde's error (line, column, what) and the JSON path of the
/// value it was reading, e.g. `controller.delay.max_lost_samples` (empty when the text is
/// not even JSON, e.g. a syntax error at the top level).
#[derive(Debug)]
pub struct JsonError {
    /// JSON path of the offending value, e.g. `buses[3].id`; empty if unknown.
    pub path: String,
    /// serde's error.
    pub error: serde_json::Error,
}

impl JsonError {
    /// 1-based line of the error.
    pub fn line(&self) -> usize {
        self.error.line()
    }
    /// 1-based column of the error.
    pub fn column(&self) -> usize {
        self.error.column()
    }
}

impl std::fmt::Display for JsonError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.path.is_empty() {
            write!(f, "{}", self.error)
        } else {
            write!(f, "at `{}`: {}", self.path, self.error)
        }
    }
}

impl From<serde_json::Error> for GenError {
    fn from(error: serde_json::Error) -> Self {
        GenError::Json(JsonError {
            path: String::new(),
            error,
        })
    }
}

impl From<serde_path_to_error::Error<serde_json::Error>> for GenError {
    fn from(e: serde_path_to_error::Error<serde_json::Error>) -> Self {
        let path = e.path().to_string();
        // serde_path_to_error spells the root as ".".
        let path = if path == "." { String::new() } else { path };
        GenError::Json(JsonError {
            path,
            error: e.into_inner(),
        })
    }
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
