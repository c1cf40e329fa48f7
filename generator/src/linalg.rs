//! Stage: dense linear algebra for the offline generator.
//!
//! In: continuous or discrete state-space matrices and weights as `nalgebra::DMatrix<f64>`.
//! Out: the matrix exponential ([`expm`]), the zero-order-hold and Euler discretisations
//! ([`zoh`], [`euler`]), the stabilising solution of the discrete algebraic Riccati
//! equation with its gain and the checks that it is stabilising ([`dare`]), and small
//! helpers for the condensing stage ([`spectral_radius`], [`cholesky_upper`],
//! [`upper_triangular_inverse`], [`condition_number_spd`]).
//!
//! Every function checks its inputs (square, consistent dimensions, finite) and returns a
//! [`LinalgError`] that names the matrix and the offending number instead of panicking.

use nalgebra::{Complex, DMatrix, SymmetricEigen};

/// Why a linear-algebra stage failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinalgError {
    /// An input or an intermediate result contains NaN or ±∞.
    #[error("{what} contains a non-finite entry (NaN or infinity)")]
    NotFinite {
        /// Which matrix or scalar.
        what: &'static str,
    },
    /// A matrix that must be square is not.
    #[error("{what} must be square but is {rows}×{cols}")]
    NotSquare {
        /// Which matrix.
        what: &'static str,
        /// Its number of rows.
        rows: usize,
        /// Its number of columns.
        cols: usize,
    },
    /// A matrix does not have the dimensions implied by the others.
    #[error("{what} must be {expected_rows}×{expected_cols} but is {rows}×{cols}")]
    DimensionMismatch {
        /// Which matrix.
        what: &'static str,
        /// Rows it must have.
        expected_rows: usize,
        /// Columns it must have.
        expected_cols: usize,
        /// Rows it has.
        rows: usize,
        /// Columns it has.
        cols: usize,
    },
    /// A scalar parameter is out of its range.
    #[error("{what} = {value} is invalid: {requirement}")]
    InvalidScalar {
        /// Which parameter.
        what: &'static str,
        /// Its value.
        value: f64,
        /// What it must satisfy.
        requirement: &'static str,
    },
    /// A matrix that must be symmetric is not (within a relative tolerance).
    #[error("{what} is not symmetric: max |M − Mᵀ| = {asymmetry:e} (norm {norm:e})")]
    NotSymmetric {
        /// Which matrix.
        what: &'static str,
        /// Largest absolute entry of M − Mᵀ.
        asymmetry: f64,
        /// Frobenius norm of M.
        norm: f64,
    },
    /// A matrix that must be symmetric positive definite is not.
    #[error("{what} is not positive definite: smallest eigenvalue {min_eigenvalue:e}")]
    NotPositiveDefinite {
        /// Which matrix.
        what: &'static str,
        /// Its smallest eigenvalue (of the symmetric part).
        min_eigenvalue: f64,
    },
    /// A matrix that must be symmetric positive semidefinite is not.
    #[error(
        "{what} is not positive semidefinite: smallest eigenvalue {min_eigenvalue:e} \
         (norm {norm:e})"
    )]
    NotPositiveSemidefinite {
        /// Which matrix.
        what: &'static str,
        /// Its smallest eigenvalue (of the symmetric part).
        min_eigenvalue: f64,
        /// Its Frobenius norm.
        norm: f64,
    },
    /// A matrix that must be invertible is (numerically) singular.
    #[error("{what} is singular (or too ill-conditioned to invert)")]
    Singular {
        /// Which matrix.
        what: &'static str,
    },
    /// A matrix that must be upper triangular has a non-zero entry below the diagonal.
    #[error("{what} is not upper triangular: entry ({row},{col}) = {value:e}")]
    NotUpperTriangular {
        /// Which matrix.
        what: &'static str,
        /// Row of the offending entry.
        row: usize,
        /// Column of the offending entry.
        col: usize,
        /// Its value.
        value: f64,
    },
    /// An eigenvalue computation did not converge.
    #[error("eigenvalue computation for {what} did not converge within its iteration limit")]
    EigenNoConvergence {
        /// Which matrix.
        what: &'static str,
    },
    /// The doubling iteration for the DARE did not converge within the cap.
    #[error(
        "DARE: doubling iteration did not converge in {iterations} iterations \
         (last relative change of P {residual:e})"
    )]
    DareNoConvergence {
        /// Iterations performed.
        iterations: usize,
        /// Last relative change ‖P_{k+1} − P_k‖_F / ‖P_{k+1}‖_F.
        residual: f64,
    },
    /// (A, B) is not stabilisable: a mode with |λ| ≥ 1 cannot be moved by the input.
    #[error(
        "DARE: the model cannot be stabilised: (A, B) is not stabilisable at eigenvalue \
         λ = {re} {im:+}i (|λ| = {modulus}); smallest singular value of [A − λI, B] is \
         {pbh_singular_value:e}"
    )]
    NotStabilisable {
        /// Real part of the offending eigenvalue of A.
        re: f64,
        /// Imaginary part of the offending eigenvalue of A.
        im: f64,
        /// Its modulus.
        modulus: f64,
        /// Smallest singular value of the PBH matrix [A − λI, B].
        pbh_singular_value: f64,
    },
    /// A mode of A on the unit circle is not seen by Q, so no stabilising solution exists.
    #[error(
        "DARE: no stabilising solution: eigenvalue λ = {re} {im:+}i of A (|λ| = {modulus}) \
         lies on the unit circle and is not detectable through Q (smallest singular value \
         of [A − λI; Q] is {pbh_singular_value:e}); weight that mode in Q or remove it \
         from the model"
    )]
    UndetectableUnitCircleMode {
        /// Real part of the offending eigenvalue of A.
        re: f64,
        /// Imaginary part of the offending eigenvalue of A.
        im: f64,
        /// Its modulus.
        modulus: f64,
        /// Smallest singular value of the PBH matrix [A − λI; Q].
        pbh_singular_value: f64,
    },
    /// The computed P does not stabilise A − BK, or does not satisfy the equation.
    #[error(
        "DARE: solution rejected: closed-loop spectral radius ρ(A − BK) = {spectral_radius} \
         (must be < {bound}), relative Riccati residual {residual:e} (must be < {tolerance:e})"
    )]
    DareNotStabilising {
        /// ρ(A − BK) of the computed gain.
        spectral_radius: f64,
        /// The bound it must stay under.
        bound: f64,
        /// Relative residual of the Riccati equation.
        residual: f64,
        /// Tolerance on the residual.
        tolerance: f64,
    },
}

/// Relative tolerance for symmetry checks of weights and Hessians.
const SYMMETRY_TOL: f64 = 1e-10;
/// Relative tolerance on the smallest eigenvalue of a PSD weight.
const PSD_TOL: f64 = 1e-12;
/// Cap on the structure-preserving doubling iterations.
const DARE_MAX_ITER: usize = 200;
/// Relative change of P at which the doubling iteration stops.
const DARE_STEP_TOL: f64 = 1e-14;
/// Relative Riccati residual accepted for the final P.
const DARE_RESIDUAL_TOL: f64 = 1e-9;
/// ρ(A − BK) must be below `1 − DARE_STABILITY_MARGIN`.
const DARE_STABILITY_MARGIN: f64 = 1e-10;
/// Distance from the unit circle within which a mode counts as "on" it in diagnostics.
const UNIT_CIRCLE_TOL: f64 = 1e-6;
/// Relative singular-value threshold of the PBH rank tests.
const PBH_TOL: f64 = 1e-7;
/// Iteration budget of the QR-type iterations (Schur, symmetric eigen, SVD) per unit of
/// the matrix dimension. nalgebra reads a budget of 0 as "iterate forever"; convergence
/// normally takes 2–3 sweeps per eigenvalue, so 100·n (at least [`EIGEN_MIN_ITER`]) only
/// ends iterations that would not converge (non-finite or absurdly scaled entries).
pub const EIGEN_ITER_PER_DIM: usize = 100;
/// Smallest iteration budget of the QR-type iterations.
pub const EIGEN_MIN_ITER: usize = 1000;

/// The iteration budget of a QR-type iteration on an n × n (or n × m, n the larger) matrix.
pub fn eigen_iteration_limit(n: usize) -> usize {
    EIGEN_MIN_ITER.max(EIGEN_ITER_PER_DIM.saturating_mul(n))
}

fn check_finite(m: &DMatrix<f64>, what: &'static str) -> Result<(), LinalgError> {
    if m.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(LinalgError::NotFinite { what })
    }
}

fn check_square(m: &DMatrix<f64>, what: &'static str) -> Result<usize, LinalgError> {
    if m.is_square() {
        Ok(m.nrows())
    } else {
        Err(LinalgError::NotSquare {
            what,
            rows: m.nrows(),
            cols: m.ncols(),
        })
    }
}

fn check_shape(
    m: &DMatrix<f64>,
    what: &'static str,
    expected_rows: usize,
    expected_cols: usize,
) -> Result<(), LinalgError> {
    if m.nrows() == expected_rows && m.ncols() == expected_cols {
        Ok(())
    } else {
        Err(LinalgError::DimensionMismatch {
            what,
            expected_rows,
            expected_cols,
            rows: m.nrows(),
            cols: m.ncols(),
        })
    }
}

fn check_symmetric(m: &DMatrix<f64>, what: &'static str) -> Result<(), LinalgError> {
    let norm = m.norm();
    let asymmetry = (m - m.transpose()).amax();
    if asymmetry <= SYMMETRY_TOL * norm.max(f64::MIN_POSITIVE) {
        Ok(())
    } else {
        Err(LinalgError::NotSymmetric {
            what,
            asymmetry,
            norm,
        })
    }
}

fn symmetric_part(m: &DMatrix<f64>) -> DMatrix<f64> {
    (m + m.transpose()) * 0.5
}

fn symmetric_eigenvalues(
    m: &DMatrix<f64>,
    what: &'static str,
) -> Result<nalgebra::DVector<f64>, LinalgError> {
    check_finite(m, what)?;
    let limit = eigen_iteration_limit(m.nrows());
    SymmetricEigen::try_new(symmetric_part(m), f64::EPSILON, limit)
        .map(|e| e.eigenvalues)
        .ok_or(LinalgError::EigenNoConvergence { what })
}

/// Eigenvalues of a square real matrix, by the real Schur form with a bounded iteration.
///
/// `m`: n × n. Returns the n complex eigenvalues (conjugate pairs adjacent).
///
/// Errors: `m` not square or not finite, or the QR iteration not converging within
/// [`eigen_iteration_limit`]`(n)` sweeps ([`LinalgError::EigenNoConvergence`]).
pub fn complex_eigenvalues(
    m: &DMatrix<f64>,
    what: &'static str,
) -> Result<Vec<Complex<f64>>, LinalgError> {
    check_square(m, what)?;
    check_finite(m, what)?;
    let limit = eigen_iteration_limit(m.nrows());
    nalgebra::Schur::try_new(m.clone(), f64::EPSILON, limit)
        .map(|s| s.complex_eigenvalues().iter().copied().collect())
        .ok_or(LinalgError::EigenNoConvergence { what })
}

/// 1-norm (largest absolute column sum) of a matrix.
fn norm_1(m: &DMatrix<f64>) -> f64 {
    m.column_iter()
        .map(|c| c.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

/// Padé coefficients b_0..b_m of the [m/m] approximant of exp (Higham 2005, table 2.3).
const PADE_3: [f64; 4] = [120.0, 60.0, 12.0, 1.0];
const PADE_5: [f64; 6] = [30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0];
const PADE_7: [f64; 8] = [
    17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0,
];
const PADE_9: [f64; 10] = [
    17643225600.0,
    8821612800.0,
    2075673600.0,
    302702400.0,
    30270240.0,
    2162160.0,
    110880.0,
    3960.0,
    90.0,
    1.0,
];
const PADE_13: [f64; 14] = [
    64764752532480000.0,
    32382376266240000.0,
    7771770303897600.0,
    1187353796428800.0,
    129060195264000.0,
    10559470521600.0,
    670442572800.0,
    33522128640.0,
    1323241920.0,
    40840800.0,
    960960.0,
    16380.0,
    182.0,
    1.0,
];
/// θ_m: the largest 1-norm for which the [m/m] Padé approximant is accurate to unit
/// roundoff in double precision (Higham 2005, table 2.3), for m = 3, 5, 7, 9.
const THETA_LOW: [(f64, usize); 4] = [
    (1.495585217958292e-2, 3),
    (2.53939833006323e-1, 5),
    (9.504178996162932e-1, 7),
    (2.097847961257068e0, 9),
];
/// θ_13 of Higham 2005.
const THETA_13: f64 = 5.371920351148152;

/// Builds U (odd part) and V (even part) of the [m/m] Padé approximant for m ≤ 9.
fn pade_low(a: &DMatrix<f64>, coeffs: &[f64]) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = a.nrows();
    let ident = DMatrix::<f64>::identity(n, n);
    let a2 = a * a;
    // Powers A^0, A^2, A^4, … up to the degree.
    let mut even_powers = vec![ident.clone()];
    let degree = coeffs.len() - 1;
    while 2 * (even_powers.len()) <= degree {
        let next = even_powers
            .last()
            .map(|p| p * &a2)
            .unwrap_or_else(|| ident.clone());
        even_powers.push(next);
    }
    let mut u_inner = DMatrix::<f64>::zeros(n, n);
    let mut v = DMatrix::<f64>::zeros(n, n);
    for (j, pow) in even_powers.iter().enumerate() {
        if let Some(c) = coeffs.get(2 * j + 1) {
            u_inner += pow * *c;
        }
        if let Some(c) = coeffs.get(2 * j) {
            v += pow * *c;
        }
    }
    (a * u_inner, v)
}

/// Builds U and V of the [13/13] Padé approximant with Higham's 6-product evaluation.
fn pade_13(a: &DMatrix<f64>) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = a.nrows();
    let b = &PADE_13;
    let ident = DMatrix::<f64>::identity(n, n);
    let a2 = a * a;
    let a4 = &a2 * &a2;
    let a6 = &a4 * &a2;
    let u_high = &a6 * (&a6 * b[13] + &a4 * b[11] + &a2 * b[9]);
    let u_inner = u_high + &a6 * b[7] + &a4 * b[5] + &a2 * b[3] + &ident * b[1];
    let u = a * u_inner;
    let v_high = &a6 * (&a6 * b[12] + &a4 * b[10] + &a2 * b[8]);
    let v = v_high + &a6 * b[6] + &a4 * b[4] + &a2 * b[2] + &ident * b[0];
    (u, v)
}

/// Matrix exponential `exp(A)` by scaling and squaring with Padé approximants.
///
/// `a`: A, n × n, any units of 1/time already multiplied by the time step (dimensionless).
/// Returns exp(A), n × n. Algorithm 2.3 of Higham, "The scaling and squaring method for
/// the matrix exponential revisited" (SIAM J. Matrix Anal. Appl. 26(4), 2005): degree
/// m ∈ {3, 5, 7, 9} when ‖A‖₁ ≤ θ_m, otherwise degree 13 on A/2^s with
/// s = ⌈log₂(‖A‖₁/θ₁₃)⌉, θ₁₃ = 5.37, followed by s squarings. Accurate to a few units of
/// roundoff times the condition of the problem.
///
/// Errors: A not square, not finite, the Padé denominator singular, or an overflow.
pub fn expm(a: &DMatrix<f64>) -> Result<DMatrix<f64>, LinalgError> {
    let n = check_square(a, "expm argument A")?;
    check_finite(a, "expm argument A")?;
    if n == 0 {
        return Ok(DMatrix::zeros(0, 0));
    }
    let norm = norm_1(a);
    let mut scaled = a.clone();
    let mut squarings: u32 = 0;
    let (u, v) = if let Some(&(_, m)) = THETA_LOW.iter().find(|(theta, _)| norm <= *theta) {
        let coeffs: &[f64] = match m {
            3 => &PADE_3,
            5 => &PADE_5,
            7 => &PADE_7,
            _ => &PADE_9,
        };
        pade_low(a, coeffs)
    } else {
        let ratio = norm / THETA_13;
        if ratio > 1.0 {
            // ratio is finite and > 1, so the ceiling is a small positive integer.
            let s = ratio.log2().ceil().max(0.0);
            if s > 1000.0 {
                return Err(LinalgError::InvalidScalar {
                    what: "expm: ‖A‖₁",
                    value: norm,
                    requirement: "must be small enough that exp(A) is representable",
                });
            }
            squarings = s as u32;
            scaled = a * 2f64.powi(-(squarings as i32));
        }
        pade_13(&scaled)
    };
    let numerator = &v + &u;
    let denominator = &v - &u;
    let mut result = denominator
        .lu()
        .solve(&numerator)
        .ok_or(LinalgError::Singular {
            what: "expm Padé denominator V − U",
        })?;
    for _ in 0..squarings {
        result = &result * &result;
    }
    check_finite(&result, "expm result exp(A) (overflow)")?;
    Ok(result)
}

/// A discrete-time model `x_{k+1} = A x_k + B u_k`.
#[derive(Clone, Debug, PartialEq)]
pub struct Discretised {
    /// `A`, NX × NX: discrete state matrix (dimensionless, per sample).
    pub a: DMatrix<f64>,
    /// `B`, NX × NU: discrete input matrix (state units per input unit, per sample).
    pub b: DMatrix<f64>,
}

fn check_continuous_model(
    a_c: &DMatrix<f64>,
    b_c: &DMatrix<f64>,
    dt_s: f64,
) -> Result<usize, LinalgError> {
    let n = check_square(a_c, "A_c")?;
    if b_c.nrows() != n {
        return Err(LinalgError::DimensionMismatch {
            what: "B_c",
            expected_rows: n,
            expected_cols: b_c.ncols(),
            rows: b_c.nrows(),
            cols: b_c.ncols(),
        });
    }
    check_finite(a_c, "A_c")?;
    check_finite(b_c, "B_c")?;
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Err(LinalgError::InvalidScalar {
            what: "dt_s",
            value: dt_s,
            requirement: "the sample time must be finite and > 0 s",
        });
    }
    Ok(n)
}

/// Exact zero-order-hold discretisation of `ẋ = A_c x + B_c u`.
///
/// `a_c`: A_c, NX × NX (1/s); `b_c`: B_c, NX × NU (state units/s per input unit);
/// `dt_s`: the sample time T in seconds (> 0). Returns A = e^{A_c T} and
/// B = ∫₀ᵀ e^{A_c τ} dτ · B_c, read off exp([[A_c, B_c], [0, 0]]·T).
///
/// Errors: inconsistent dimensions, non-finite entries, T ≤ 0, or [`expm`] failing.
pub fn zoh(a_c: &DMatrix<f64>, b_c: &DMatrix<f64>, dt_s: f64) -> Result<Discretised, LinalgError> {
    let n = check_continuous_model(a_c, b_c, dt_s)?;
    let m = b_c.ncols();
    let mut aug = DMatrix::<f64>::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(&(a_c * dt_s));
    aug.view_mut((0, n), (n, m)).copy_from(&(b_c * dt_s));
    let e = expm(&aug)?;
    Ok(Discretised {
        a: e.view((0, 0), (n, n)).into_owned(),
        b: e.view((0, n), (n, m)).into_owned(),
    })
}

/// Forward-Euler discretisation of `ẋ = A_c x + B_c u`: A = I + A_c T, B = B_c T.
///
/// `a_c`: A_c, NX × NX (1/s); `b_c`: B_c, NX × NU; `dt_s`: T in seconds (> 0).
///
/// Errors: inconsistent dimensions, non-finite entries or T ≤ 0.
pub fn euler(
    a_c: &DMatrix<f64>,
    b_c: &DMatrix<f64>,
    dt_s: f64,
) -> Result<Discretised, LinalgError> {
    let n = check_continuous_model(a_c, b_c, dt_s)?;
    Ok(Discretised {
        a: DMatrix::identity(n, n) + a_c * dt_s,
        b: b_c * dt_s,
    })
}

/// The stabilising solution of the discrete algebraic Riccati equation and its checks.
#[derive(Clone, Debug, PartialEq)]
pub struct Dare {
    /// `P`, NX × NX, symmetric PSD: P = AᵀPA − AᵀPB(R + BᵀPB)⁻¹BᵀPA + Q (cost units per
    /// squared state unit).
    pub p: DMatrix<f64>,
    /// `K`, NU × NX: the LQR gain K = (R + BᵀPB)⁻¹BᵀPA, for u = −K x.
    pub k: DMatrix<f64>,
    /// Number of doubling iterations performed.
    pub iterations: usize,
    /// Relative Riccati residual ‖AᵀPA − AᵀPBK + Q − P‖_F / max(‖P‖_F, ‖Q‖_F).
    pub residual: f64,
    /// ρ(A − BK), the closed-loop spectral radius (< 1).
    pub closed_loop_spectral_radius: f64,
}

/// Relative Riccati residual and gain of a candidate P.
fn riccati_residual(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> Result<(f64, DMatrix<f64>), LinalgError> {
    let pb = p * b;
    let s = r + b.transpose() * &pb;
    let rhs = pb.transpose() * a;
    let k = symmetric_part(&s)
        .cholesky()
        .map(|c| c.solve(&rhs))
        .ok_or(LinalgError::Singular { what: "R + BᵀPB" })?;
    let res = a.transpose() * p * a - a.transpose() * &pb * &k + q - p;
    let scale = p.norm().max(q.norm()).max(f64::MIN_POSITIVE);
    Ok((res.norm() / scale, k))
}

/// Smallest singular value of a complex matrix.
///
/// Errors: non-finite entries, or the SVD not converging within
/// [`eigen_iteration_limit`] of the larger dimension.
fn min_singular_value(m: DMatrix<Complex<f64>>, what: &'static str) -> Result<f64, LinalgError> {
    if !m.iter().all(|v| v.re.is_finite() && v.im.is_finite()) {
        return Err(LinalgError::NotFinite { what });
    }
    let limit = eigen_iteration_limit(m.nrows().max(m.ncols()));
    nalgebra::SVD::try_new(m, false, false, f64::EPSILON, limit)
        .map(|s| {
            s.singular_values
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min)
        })
        .ok_or(LinalgError::EigenNoConvergence { what })
}

/// Structural conditions for a stabilising DARE solution, checked by PBH rank tests on
/// the eigenvalues λ of A: every mode with |λ| ≥ 1 − 1e-6 must be controllable from B,
/// and every mode with ||λ| − 1| ≤ 1e-6 must be observable through Q. Returns the first
/// violated condition, or `None`. Modes within 1e-6 of the unit circle count as on it:
/// eigenvalues that close to 1 are not resolved reliably (a double eigenvalue at 1 is
/// only computed to ~1e-8), and a controller would leave such a mode practically undamped.
fn structural_check(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
) -> Result<Option<LinalgError>, LinalgError> {
    let n = a.nrows();
    let m = b.ncols();
    let eigs = complex_eigenvalues(a, "A")?;
    let scale_b = a.norm().max(b.norm()).max(1.0);
    let scale_q = a.norm().max(q.norm()).max(1.0);
    let to_c = |x: f64| Complex::new(x, 0.0);
    for lambda in &eigs {
        let modulus = lambda.norm();
        if modulus < 1.0 - UNIT_CIRCLE_TOL {
            continue;
        }
        let mut shifted = a.map(to_c);
        for i in 0..n {
            shifted[(i, i)] -= *lambda;
        }
        let mut ctrl = DMatrix::<Complex<f64>>::zeros(n, n + m);
        ctrl.view_mut((0, 0), (n, n)).copy_from(&shifted);
        ctrl.view_mut((0, n), (n, m)).copy_from(&b.map(to_c));
        let sigma = min_singular_value(ctrl, "PBH controllability matrix [A − λI, B]")?;
        if sigma <= PBH_TOL * scale_b {
            return Ok(Some(LinalgError::NotStabilisable {
                re: lambda.re,
                im: lambda.im,
                modulus,
                pbh_singular_value: sigma,
            }));
        }
    }
    for lambda in &eigs {
        let modulus = lambda.norm();
        if (modulus - 1.0).abs() > UNIT_CIRCLE_TOL {
            continue;
        }
        let mut obs = DMatrix::<Complex<f64>>::zeros(2 * n, n);
        let mut shifted = a.map(to_c);
        for i in 0..n {
            shifted[(i, i)] -= *lambda;
        }
        obs.view_mut((0, 0), (n, n)).copy_from(&shifted);
        obs.view_mut((n, 0), (n, n)).copy_from(&q.map(to_c));
        let sigma = min_singular_value(obs, "PBH observability matrix [A − λI; Q]")?;
        if sigma <= PBH_TOL * scale_q {
            return Ok(Some(LinalgError::UndetectableUnitCircleMode {
                re: lambda.re,
                im: lambda.im,
                modulus,
                pbh_singular_value: sigma,
            }));
        }
    }
    Ok(None)
}

/// Stabilising solution of the discrete algebraic Riccati equation (LQR, u = −K x).
///
/// `a`: A, NX × NX; `b`: B, NX × NU; `q`: Q, NX × NX symmetric PSD; `r`: R, NU × NU
/// symmetric PD. Solves P = AᵀPA − AᵀPB(R + BᵀPB)⁻¹BᵀPA + Q by the structure-preserving
/// doubling algorithm (Chu, Fan, Lin, Wang, "Structure-preserving algorithms for periodic
/// discrete-time algebraic Riccati equations", Int. J. Control 77(8), 2004):
/// A₀ = A, G₀ = BR⁻¹Bᵀ, H₀ = Q, W = I + G_kH_k,
/// A_{k+1} = A_k W⁻¹ A_k, G_{k+1} = G_k + A_k W⁻¹ G_k A_kᵀ, H_{k+1} = H_k + A_kᵀ H_k W⁻¹ A_k,
/// H_k → P quadratically when the symplectic pencil has no unit-circle eigenvalues.
///
/// Before iterating, PBH rank tests on the eigenvalues λ of A reject the two structural
/// causes of failure: a mode with |λ| ≥ 1 − 1e-6 not controllable from B
/// ([`LinalgError::NotStabilisable`]), and a mode with ||λ| − 1| ≤ 1e-6 not observable
/// through Q ([`LinalgError::UndetectableUnitCircleMode`]; e.g. the uniform angle-drift
/// mode at λ = 1 when Q weights only speeds). A singular value of the PBH matrix below
/// 1e-7·max(1, ‖A‖_F, ‖B‖_F or ‖Q‖_F) counts as rank loss.
///
/// The result is then verified: the relative Riccati residual must be below 1e-9 and
/// ρ(A − BK) below 1 − 1e-10; otherwise [`LinalgError::DareNotStabilising`] with the
/// numbers. A diverging or stalling iteration gives [`LinalgError::DareNoConvergence`].
///
/// Errors also for: non-square or inconsistent dimensions, non-finite entries, R not
/// symmetric PD, Q not symmetric PSD (smallest eigenvalue < −1e-12·‖Q‖_F).
pub fn dare(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<Dare, LinalgError> {
    let n = check_square(a, "A")?;
    let m = b.ncols();
    check_shape(b, "B", n, m)?;
    check_shape(q, "Q", n, n)?;
    check_shape(r, "R", m, m)?;
    check_finite(a, "A")?;
    check_finite(b, "B")?;
    check_finite(q, "Q")?;
    check_finite(r, "R")?;
    check_symmetric(q, "Q")?;
    check_symmetric(r, "R")?;
    let q_eigs = symmetric_eigenvalues(q, "Q")?;
    let q_min = q_eigs.iter().copied().fold(f64::INFINITY, f64::min);
    let q_norm = q.norm();
    if n > 0 && q_min < -PSD_TOL * q_norm {
        return Err(LinalgError::NotPositiveSemidefinite {
            what: "Q",
            min_eigenvalue: q_min,
            norm: q_norm,
        });
    }
    let q = symmetric_part(q);
    let r = symmetric_part(r);
    let r_chol = r
        .clone()
        .cholesky()
        .ok_or_else(|| LinalgError::NotPositiveDefinite {
            what: "R",
            min_eigenvalue: symmetric_eigenvalues(&r, "R")
                .map(|e| e.iter().copied().fold(f64::INFINITY, f64::min))
                .unwrap_or(f64::NAN),
        })?;
    let r_eigs = symmetric_eigenvalues(&r, "R")?;
    let r_min = r_eigs.iter().copied().fold(f64::INFINITY, f64::min);
    if m > 0 && r_min <= 0.0 {
        return Err(LinalgError::NotPositiveDefinite {
            what: "R",
            min_eigenvalue: r_min,
        });
    }

    if let Some(cause) = structural_check(a, b, &q)? {
        return Err(cause);
    }

    let ident = DMatrix::<f64>::identity(n, n);
    let mut a_k = a.clone();
    let mut g_k = symmetric_part(&(b * r_chol.solve(&b.transpose())));
    let mut h_k = q.clone();
    let mut iterations = 0;
    let mut change = f64::INFINITY;
    let mut converged = false;
    let mut diverged = false;
    while iterations < DARE_MAX_ITER {
        iterations += 1;
        let w = &ident + &g_k * &h_k;
        let lu = w.lu();
        // W⁻¹A_k and W⁻¹G_k; W is nonsingular because G_k, H_k are PSD.
        let (Some(w_inv_a), Some(w_inv_g)) = (lu.solve(&a_k), lu.solve(&g_k)) else {
            diverged = true;
            break;
        };
        let a_next = &a_k * &w_inv_a;
        let g_next = symmetric_part(&(&g_k + &a_k * &w_inv_g * a_k.transpose()));
        let h_next = symmetric_part(&(&h_k + a_k.transpose() * &h_k * &w_inv_a));
        if !(a_next
            .iter()
            .chain(g_next.iter())
            .chain(h_next.iter())
            .all(|v| v.is_finite()))
        {
            diverged = true;
            break;
        }
        change = (&h_next - &h_k).norm() / h_next.norm().max(f64::MIN_POSITIVE);
        a_k = a_next;
        g_k = g_next;
        h_k = h_next;
        if change <= DARE_STEP_TOL || h_k.norm() == 0.0 {
            converged = true;
            break;
        }
    }
    if diverged || (!converged && change > 1e-12) {
        return Err(LinalgError::DareNoConvergence {
            iterations,
            residual: change,
        });
    }
    let p = h_k;
    let (residual, k) = riccati_residual(a, b, &q, &r, &p)?;
    let closed_loop = a - b * &k;
    let rho = spectral_radius(&closed_loop);
    let bound = 1.0 - DARE_STABILITY_MARGIN;
    if !(residual < DARE_RESIDUAL_TOL && rho < bound) {
        return Err(LinalgError::DareNotStabilising {
            spectral_radius: rho,
            bound,
            residual,
            tolerance: DARE_RESIDUAL_TOL,
        });
    }
    Ok(Dare {
        p,
        k,
        iterations,
        residual,
        closed_loop_spectral_radius: rho,
    })
}

/// Spectral radius ρ(A) = max |λ_i(A)| of a square real matrix.
///
/// `a`: A, n × n. Returns ρ(A) ≥ 0 (0 for an empty matrix), or NaN if A is not square,
/// not finite, or the Schur iteration fails.
pub fn spectral_radius(a: &DMatrix<f64>) -> f64 {
    if !a.is_square() || !a.iter().all(|v| v.is_finite()) {
        return f64::NAN;
    }
    match complex_eigenvalues(a, "A") {
        Ok(eigs) => eigs.iter().map(|l| l.norm()).fold(0.0, f64::max),
        Err(_) => f64::NAN,
    }
}

/// Upper Cholesky factor of a symmetric positive definite matrix.
///
/// `h`: H, n × n symmetric PD. Returns upper-triangular R (n × n, positive diagonal) with
/// H = RᵀR.
///
/// Errors: H not square, not finite, not symmetric (relative 1e-10), or not PD (the error
/// carries the smallest eigenvalue of the symmetric part).
pub fn cholesky_upper(h: &DMatrix<f64>) -> Result<DMatrix<f64>, LinalgError> {
    check_square(h, "H")?;
    check_finite(h, "H")?;
    check_symmetric(h, "H")?;
    let sym = symmetric_part(h);
    match sym.clone().cholesky() {
        Some(c) => Ok(c.l().transpose()),
        None => {
            let min_eigenvalue = symmetric_eigenvalues(&sym, "H")?
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min);
            Err(LinalgError::NotPositiveDefinite {
                what: "H",
                min_eigenvalue,
            })
        }
    }
}

/// Inverse of an upper-triangular matrix by back substitution.
///
/// `r`: R, n × n upper triangular with non-zero diagonal. Returns R⁻¹, n × n upper
/// triangular.
///
/// Errors: R not square, not finite, with a non-zero entry below the diagonal, or with a
/// zero diagonal entry.
pub fn upper_triangular_inverse(r: &DMatrix<f64>) -> Result<DMatrix<f64>, LinalgError> {
    let n = check_square(r, "R")?;
    check_finite(r, "R")?;
    for col in 0..n {
        for row in (col + 1)..n {
            let value = r[(row, col)];
            if value != 0.0 {
                return Err(LinalgError::NotUpperTriangular {
                    what: "R",
                    row,
                    col,
                    value,
                });
            }
        }
    }
    if r.diagonal().iter().any(|d| *d == 0.0) {
        return Err(LinalgError::Singular {
            what: "R (zero on the diagonal)",
        });
    }
    let inv = r
        .solve_upper_triangular(&DMatrix::identity(n, n))
        .ok_or(LinalgError::Singular { what: "R" })?;
    check_finite(&inv, "R⁻¹ (overflow)")?;
    Ok(inv)
}

/// Spectral condition number λ_max/λ_min of a symmetric positive definite matrix.
///
/// `h`: H, n × n (its symmetric part is used). Returns κ₂(H) ≥ 1; +∞ if λ_min ≤ 0; NaN
/// if H is not square, not finite, or the eigenvalue iteration fails; 1 for an empty H.
pub fn condition_number_spd(h: &DMatrix<f64>) -> f64 {
    if !h.is_square() || !h.iter().all(|v| v.is_finite()) {
        return f64::NAN;
    }
    if h.nrows() == 0 {
        return 1.0;
    }
    match symmetric_eigenvalues(h, "H") {
        Ok(e) => {
            let lo = e.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = e.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            if lo <= 0.0 { f64::INFINITY } else { hi / lo }
        }
        Err(_) => f64::NAN,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DVector;

    /// Deterministic pseudo-random numbers in [-1, 1) (xorshift64*).
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            let v = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D);
            (v >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        }
        fn matrix(&mut self, r: usize, c: usize) -> DMatrix<f64> {
            DMatrix::from_fn(r, c, |_, _| self.next())
        }
    }

    fn rel_err(x: &DMatrix<f64>, y: &DMatrix<f64>) -> f64 {
        (x - y).norm() / y.norm().max(1e-300)
    }

    /// Taylor series of exp(A) with enough terms, for small ‖A‖ only.
    fn expm_taylor(a: &DMatrix<f64>) -> DMatrix<f64> {
        let n = a.nrows();
        let mut term = DMatrix::<f64>::identity(n, n);
        let mut sum = term.clone();
        for k in 1..80 {
            term = &term * a / k as f64;
            sum += &term;
        }
        sum
    }

    #[test]
    fn expm_diagonal() {
        let d = [-20.0, -1.0, 0.0, 0.5, 3.0, 12.0];
        let a = DMatrix::from_diagonal(&DVector::from_row_slice(&d));
        let e = expm(&a).unwrap();
        for (i, di) in d.iter().enumerate() {
            assert!((e[(i, i)] - di.exp()).abs() <= 1e-13 * di.exp(), "{i}");
        }
        assert!(
            e.iter()
                .enumerate()
                .all(|(idx, v)| idx % 7 == 0 || *v == 0.0)
        );
    }

    #[test]
    fn expm_rotation_generator() {
        for w in [1e-3, 0.3, 1.0, 7.0, 50.0, 300.0] {
            let a = DMatrix::from_row_slice(2, 2, &[0.0, w, -w, 0.0]);
            let e = expm(&a).unwrap();
            let want = DMatrix::from_row_slice(2, 2, &[w.cos(), w.sin(), -w.sin(), w.cos()]);
            let err = (&e - &want).amax();
            // Squaring amplifies roundoff roughly in proportion to the number of squarings·w.
            assert!(err <= 1e-15 * w.max(1.0) * 20.0, "w = {w}: err {err:e}");
        }
    }

    #[test]
    fn expm_nilpotent_and_jordan() {
        let n = 5;
        let t = 3.0;
        let mut nil = DMatrix::<f64>::zeros(n, n);
        for i in 0..n - 1 {
            nil[(i, i + 1)] = t;
        }
        let e = expm(&nil).unwrap();
        let mut fact = 1.0;
        for k in 0..n {
            if k > 0 {
                fact *= k as f64;
            }
            let want = t.powi(k as i32) / fact;
            for i in 0..n - k {
                assert!(
                    (e[(i, i + k)] - want).abs() <= 1e-14 * want.max(1.0),
                    "k={k}"
                );
            }
        }
        for i in 0..n {
            for j in 0..i {
                assert_eq!(e[(i, j)], 0.0);
            }
        }
        // Jordan block λI + N: exp = e^λ exp(N).
        let lambda = -0.7;
        let jordan = &nil + DMatrix::<f64>::identity(n, n) * lambda;
        let ej = expm(&jordan).unwrap();
        assert!(rel_err(&ej, &(&e * lambda.exp())) < 1e-14);
    }

    #[test]
    fn expm_matches_taylor_on_every_pade_degree() {
        let mut rng = Rng(7);
        let base = rng.matrix(6, 6);
        // 1-norms chosen to hit degrees 3, 5, 7, 9 and 13 (without and with scaling).
        for target in [0.01, 0.2, 0.9, 2.0, 5.0, 1.0] {
            let a = &base * (target / norm_1(&base));
            let err = rel_err(&expm(&a).unwrap(), &expm_taylor(&a));
            assert!(err < 2e-15, "‖A‖₁ = {target}: rel err {err:e}");
        }
    }

    #[test]
    fn expm_inverse_identity_on_random_matrices() {
        let mut rng = Rng(42);
        for (n, scale) in [(3, 0.5), (10, 1.0), (30, 3.0), (100, 10.0)] {
            let a = rng.matrix(n, n) * (scale / (n as f64).sqrt());
            let (ea, eb) = (expm(&a).unwrap(), expm(&(-&a)).unwrap());
            let err = (&ea * &eb - DMatrix::<f64>::identity(n, n)).amax();
            // Forward error of the product is bounded by ~u·‖e^A‖·‖e^{-A}‖.
            let bound = 1e-15 * (ea.norm() * eb.norm()).max(1.0);
            assert!(err < bound, "n = {n}: err {err:e}, bound {bound:e}");
        }
    }

    #[test]
    fn expm_rejects_bad_input() {
        assert!(matches!(
            expm(&DMatrix::zeros(2, 3)),
            Err(LinalgError::NotSquare { .. })
        ));
        let mut a = DMatrix::<f64>::zeros(2, 2);
        a[(1, 0)] = f64::NAN;
        assert!(matches!(expm(&a), Err(LinalgError::NotFinite { .. })));
        assert_eq!(expm(&DMatrix::zeros(0, 0)).unwrap().nrows(), 0);
    }

    #[test]
    fn zoh_scalar_closed_form() {
        let (t, b) = (0.1, 3.0);
        for a in [-2.0, 0.7, 1e-9] {
            let d = zoh(
                &DMatrix::from_element(1, 1, a),
                &DMatrix::from_element(1, 1, b),
                t,
            )
            .unwrap();
            let ad = (a * t).exp();
            let bd = b * (a * t).exp_m1() / a;
            assert!((d.a[(0, 0)] - ad).abs() < 1e-15 * ad, "a={a}");
            assert!((d.b[(0, 0)] - bd).abs() < 1e-14 * bd.abs(), "a={a}");
        }
        let d0 = zoh(&DMatrix::zeros(1, 1), &DMatrix::from_element(1, 1, b), t).unwrap();
        assert_eq!(d0.a[(0, 0)], 1.0);
        assert!((d0.b[(0, 0)] - b * t).abs() < 1e-16);
    }

    fn rk4(
        a: &DMatrix<f64>,
        f: &DVector<f64>,
        x0: &DVector<f64>,
        t: f64,
        steps: usize,
    ) -> DVector<f64> {
        let h = t / steps as f64;
        let rhs = |x: &DVector<f64>| a * x + f;
        let mut x = x0.clone();
        for _ in 0..steps {
            let k1 = rhs(&x);
            let k2 = rhs(&(&x + &k1 * (h / 2.0)));
            let k3 = rhs(&(&x + &k2 * (h / 2.0)));
            let k4 = rhs(&(&x + &k3 * h));
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        x
    }

    #[test]
    fn zoh_matches_rk4_integration() {
        let a_c = DMatrix::from_row_slice(3, 3, &[-1.0, 2.0, 0.0, -3.0, -0.5, 1.0, 0.4, 0.0, 0.8]);
        let b_c = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, -2.0, 0.5, 0.3]);
        let t = 0.25;
        let d = zoh(&a_c, &b_c, t).unwrap();
        let zero = DVector::zeros(3);
        for i in 0..3 {
            let x = rk4(
                &a_c,
                &zero,
                &DVector::from_fn(3, |k, _| f64::from(u8::from(k == i))),
                t,
                2000,
            );
            assert!((d.a.column(i) - x).amax() < 1e-13, "A column {i}");
        }
        for j in 0..2 {
            let x = rk4(&a_c, &b_c.column(j).into_owned(), &zero, t, 2000);
            assert!((d.b.column(j) - x).amax() < 1e-13, "B column {j}");
        }
        let e = euler(&a_c, &b_c, t).unwrap();
        assert_eq!(e.a, DMatrix::identity(3, 3) + &a_c * t);
        assert_eq!(e.b, &b_c * t);
        assert!(matches!(
            zoh(&a_c, &b_c, 0.0),
            Err(LinalgError::InvalidScalar { .. })
        ));
        assert!(matches!(
            zoh(&a_c, &DMatrix::zeros(2, 1), t),
            Err(LinalgError::DimensionMismatch { .. })
        ));
    }

    /// Plain Riccati iteration P ← AᵀPA − AᵀPB(R+BᵀPB)⁻¹BᵀPA + Q from P = Q.
    fn riccati_iteration(
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        q: &DMatrix<f64>,
        r: &DMatrix<f64>,
    ) -> DMatrix<f64> {
        let mut p = q.clone();
        for _ in 0..200_000 {
            let s = r + b.transpose() * &p * b;
            let k = s.lu().solve(&(b.transpose() * &p * a)).unwrap();
            let next = a.transpose() * &p * a - a.transpose() * &p * b * k + q;
            let next = (&next + next.transpose()) * 0.5;
            let done = (&next - &p).norm() <= 1e-16 * next.norm();
            p = next;
            if done {
                break;
            }
        }
        p
    }

    #[test]
    fn dare_scalar_closed_form() {
        let (a, b, q, r) = (1.2, 0.5, 2.0, 0.3);
        let m = |v: f64| DMatrix::from_element(1, 1, v);
        let sol = dare(&m(a), &m(b), &m(q), &m(r)).unwrap();
        // b² p² + (r − a² r − q b²) p − q r = 0, positive root.
        let lin = r - a * a * r - q * b * b;
        let p = (-lin + (lin * lin + 4.0 * b * b * q * r).sqrt()) / (2.0 * b * b);
        let k = b * p * a / (r + b * b * p);
        assert!(
            (sol.p[(0, 0)] - p).abs() < 1e-14 * p,
            "{} vs {p}",
            sol.p[(0, 0)]
        );
        assert!((sol.k[(0, 0)] - k).abs() < 1e-14 * k);
        assert!((sol.closed_loop_spectral_radius - (a - b * k).abs()).abs() < 1e-14);
        assert!(sol.residual < 1e-14 && sol.iterations < 20);
    }

    #[test]
    fn dare_double_integrator_vs_plain_iteration() {
        let t = 0.1;
        let a = DMatrix::from_row_slice(2, 2, &[1.0, t, 0.0, 1.0]);
        let b = DMatrix::from_row_slice(2, 1, &[t * t / 2.0, t]);
        let q = DMatrix::identity(2, 2);
        let r = DMatrix::from_element(1, 1, 0.1);
        let sol = dare(&a, &b, &q, &r).unwrap();
        let p_ref = riccati_iteration(&a, &b, &q, &r);
        assert!(
            rel_err(&sol.p, &p_ref) < 1e-12,
            "{}",
            rel_err(&sol.p, &p_ref)
        );
        assert!(sol.residual < 1e-13);
        assert!(sol.closed_loop_spectral_radius < 1.0);
        assert!((sol.p.clone() - sol.p.transpose()).amax() == 0.0);
    }

    #[test]
    fn dare_unstable_two_by_two() {
        let a = DMatrix::from_row_slice(2, 2, &[1.1, 0.2, 0.0, 0.95]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let q = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.0]);
        let r = DMatrix::from_element(1, 1, 0.5);
        let sol = dare(&a, &b, &q, &r).unwrap();
        let p_ref = riccati_iteration(&a, &b, &q, &r);
        assert!(rel_err(&sol.p, &p_ref) < 1e-12);
        let rho = spectral_radius(&(&a - &b * &sol.k));
        assert!(rho < 1.0 && (rho - sol.closed_loop_spectral_radius).abs() < 1e-15);
        assert!(spectral_radius(&a) > 1.0);
    }

    /// A 4-machine swing model, states (4 angles, 4 speeds), ZOH at 5 ms. `grounding`
    /// adds a synchronising torque towards a fixed reference (0 keeps the uniform
    /// angle-drift mode at λ = 1 exactly); `unstable` adds a negative synchronising
    /// coefficient between machines 0 and 3, giving one real mode outside the unit circle.
    fn swing_model(grounding: f64, unstable: bool, damping: f64) -> (DMatrix<f64>, DMatrix<f64>) {
        let mut coupling = [
            [0.0, 1.2, 0.5, 0.0],
            [1.2, 0.0, 0.8, 0.3],
            [0.5, 0.8, 0.0, 1.0],
            [0.0, 0.3, 1.0, 0.0],
        ];
        if unstable {
            coupling[0][3] = -2.0;
            coupling[3][0] = -2.0;
        }
        let mut lap = DMatrix::<f64>::zeros(4, 4);
        for i in 0..4 {
            for j in 0..4 {
                if i != j {
                    lap[(i, j)] = -coupling[i][j];
                    lap[(i, i)] += coupling[i][j];
                }
            }
        }
        for i in 0..4 {
            lap[(i, i)] += grounding;
        }
        let inertia = [8.0, 6.0, 5.0, 7.0];
        let omega_b = 100.0;
        let mut a_c = DMatrix::<f64>::zeros(8, 8);
        let mut b_c = DMatrix::<f64>::zeros(8, 2);
        for i in 0..4 {
            a_c[(i, 4 + i)] = omega_b;
            for j in 0..4 {
                a_c[(4 + i, j)] = -lap[(i, j)] / inertia[i];
            }
            a_c[(4 + i, 4 + i)] = -damping / inertia[i];
        }
        b_c[(4, 0)] = 1.0 / inertia[0];
        b_c[(6, 1)] = 1.0 / inertia[2];
        b_c[(5, 0)] = -0.5 / inertia[1];
        let d = zoh(&a_c, &b_c, 0.005).unwrap();
        (d.a, d.b)
    }

    fn speed_weight() -> DMatrix<f64> {
        DMatrix::from_diagonal(&DVector::from_row_slice(&[
            0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0,
        ]))
    }

    #[test]
    fn dare_speed_weight_with_exact_drift_mode_is_reported() {
        // Damped: simple eigenvalue 1; undamped: a 2×2 Jordan block at 1 (COI drift).
        for damping in [0.05, 0.0] {
            let (a, b) = swing_model(0.0, true, damping);
            let eigs = complex_eigenvalues(&a, "A").unwrap();
            assert_eq!(eigs.iter().filter(|l| l.norm() > 1.0 + 1e-6).count(), 1);
            assert!(
                eigs.iter()
                    .any(|l| (l - Complex::new(1.0, 0.0)).norm() < 1e-7),
                "{eigs:?}"
            );
            let err = dare(&a, &b, &speed_weight(), &(DMatrix::identity(2, 2) * 0.1)).unwrap_err();
            match &err {
                LinalgError::UndetectableUnitCircleMode { re, im, .. } => {
                    assert!((re - 1.0).abs() < 1e-6 && im.abs() < 1e-6, "{err}");
                }
                other => panic!("damping {damping}: unexpected error {other}"),
            }
            assert!(err.to_string().contains("not detectable through Q"));
            // Weighting the angles as well makes the drift mode detectable.
            let q_full = DMatrix::<f64>::identity(8, 8);
            let sol = dare(&a, &b, &q_full, &(DMatrix::identity(2, 2) * 0.1)).unwrap();
            assert!(sol.closed_loop_spectral_radius < 1.0 && sol.residual < 1e-9);
        }
    }

    #[test]
    fn dare_speed_weight_with_near_drift_mode_converges() {
        for grounding in [1e-3, 1e-6] {
            let (a, b) = swing_model(grounding, true, 0.05);
            let eigs = complex_eigenvalues(&a, "A").unwrap();
            assert_eq!(eigs.iter().filter(|l| l.norm() > 1.0 + 1e-9).count(), 1);
            let sol = dare(&a, &b, &speed_weight(), &(DMatrix::identity(2, 2) * 0.1)).unwrap();
            assert!(sol.residual < 1e-9, "{grounding}: {}", sol.residual);
            assert!(sol.closed_loop_spectral_radius < 1.0);
            assert!(sol.iterations < 100, "{}", sol.iterations);
        }
    }

    #[test]
    fn dare_rejects_unstabilisable_pair() {
        let a = DMatrix::from_row_slice(2, 2, &[1.3, 0.1, 0.0, 0.5]);
        let b = DMatrix::zeros(2, 1);
        let err = dare(&a, &b, &DMatrix::identity(2, 2), &DMatrix::identity(1, 1)).unwrap_err();
        match err {
            LinalgError::NotStabilisable { re, modulus, .. } => {
                assert!((re - 1.3).abs() < 1e-12 && (modulus - 1.3).abs() < 1e-12);
            }
            other => panic!("unexpected error {other}"),
        }
        // An uncontrollable unstable mode next to a controllable one.
        let a = DMatrix::from_row_slice(2, 2, &[1.3, 0.0, 0.0, 0.5]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let err = dare(&a, &b, &DMatrix::identity(2, 2), &DMatrix::identity(1, 1)).unwrap_err();
        assert!(matches!(err, LinalgError::NotStabilisable { .. }), "{err}");
    }

    #[test]
    fn dare_rejects_bad_weights() {
        let a = DMatrix::identity(2, 2) * 0.5;
        let b = DMatrix::identity(2, 2);
        let q = DMatrix::identity(2, 2);
        let r_bad = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -1e-3]);
        let err = dare(&a, &b, &q, &r_bad).unwrap_err();
        match err {
            LinalgError::NotPositiveDefinite {
                what,
                min_eigenvalue,
            } => {
                assert_eq!(what, "R");
                assert!((min_eigenvalue + 1e-3).abs() < 1e-15);
            }
            other => panic!("unexpected error {other}"),
        }
        let r_singular = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
        assert!(matches!(
            dare(&a, &b, &q, &r_singular),
            Err(LinalgError::NotPositiveDefinite { .. })
        ));
        let q_bad = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        let err = dare(&a, &b, &q_bad, &DMatrix::identity(2, 2)).unwrap_err();
        match err {
            LinalgError::NotPositiveSemidefinite {
                what,
                min_eigenvalue,
                ..
            } => {
                assert_eq!(what, "Q");
                assert!((min_eigenvalue + 1.0).abs() < 1e-14);
            }
            other => panic!("unexpected error {other}"),
        }
        let q_asym = DMatrix::from_row_slice(2, 2, &[1.0, 0.1, 0.0, 1.0]);
        assert!(matches!(
            dare(&a, &b, &q_asym, &DMatrix::identity(2, 2)),
            Err(LinalgError::NotSymmetric { what: "Q", .. })
        ));
        assert!(matches!(
            dare(&a, &DMatrix::zeros(3, 1), &q, &DMatrix::identity(1, 1)),
            Err(LinalgError::DimensionMismatch { what: "B", .. })
        ));
        let mut a_nan = a.clone();
        a_nan[(0, 1)] = f64::INFINITY;
        assert!(matches!(
            dare(&a_nan, &b, &q, &DMatrix::identity(2, 2)),
            Err(LinalgError::NotFinite { what: "A" })
        ));
    }

    #[test]
    fn helper_spectral_radius() {
        let c = 0.9 * 0.3f64.cos();
        let s = 0.9 * 0.3f64.sin();
        let rot = DMatrix::from_row_slice(2, 2, &[c, s, -s, c]);
        assert!((spectral_radius(&rot) - 0.9).abs() < 1e-15);
        assert_eq!(
            spectral_radius(&DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0])),
            0.0
        );
        assert!(
            (spectral_radius(&DMatrix::from_row_slice(2, 2, &[-3.0, 5.0, 0.0, 2.0])) - 3.0).abs()
                < 1e-15
        );
        assert!(spectral_radius(&DMatrix::zeros(2, 3)).is_nan());
    }

    #[test]
    fn helper_cholesky_and_triangular_inverse() {
        let mut rng = Rng(3);
        let m = rng.matrix(7, 7);
        let h = &m * m.transpose() + DMatrix::<f64>::identity(7, 7) * 0.1;
        let r = cholesky_upper(&h).unwrap();
        assert!(rel_err(&(r.transpose() * &r), &h) < 1e-15);
        for i in 0..7 {
            assert!(r[(i, i)] > 0.0);
            for j in 0..i {
                assert_eq!(r[(i, j)], 0.0);
            }
        }
        let r_inv = upper_triangular_inverse(&r).unwrap();
        assert!((&r * &r_inv - DMatrix::<f64>::identity(7, 7)).amax() < 1e-12);
        for i in 0..7 {
            for j in 0..i {
                assert_eq!(r_inv[(i, j)], 0.0);
            }
        }
        let not_pd = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert!(matches!(
            cholesky_upper(&not_pd),
            Err(LinalgError::NotPositiveDefinite { .. })
        ));
        let lower = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 1.0, 1.0]);
        assert!(matches!(
            upper_triangular_inverse(&lower),
            Err(LinalgError::NotUpperTriangular { row: 1, col: 0, .. })
        ));
        let zero_diag = DMatrix::from_row_slice(2, 2, &[1.0, 3.0, 0.0, 0.0]);
        assert!(matches!(
            upper_triangular_inverse(&zero_diag),
            Err(LinalgError::Singular { .. })
        ));
    }

    #[test]
    fn helper_condition_number() {
        let h = DMatrix::from_diagonal(&DVector::from_row_slice(&[2.0, 200.0, 20.0]));
        assert!((condition_number_spd(&h) - 100.0).abs() < 1e-12);
        let singular = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
        assert_eq!(condition_number_spd(&singular), f64::INFINITY);
        assert!(condition_number_spd(&DMatrix::zeros(1, 2)).is_nan());
    }
}
