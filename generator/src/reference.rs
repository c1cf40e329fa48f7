//! Stage: the independent reference MPC, a sparse (non-condensed) QP solved by clarabel.
//!
//! In: an [`MpcProblem`] (the problem statement is in the doc of [`crate::mpc`]), the
//! parameter x̃_0 and [`ReferenceSettings`]. Out: [`ReferenceSolution`] with the optimal
//! input and state trajectories, the slacks and the full cost J, used by tests to check
//! the condensed QP that the embedded controller solves.
//!
//! Decision vector ξ = (x̃_0, …, x̃_N, ũ_0, …, ũ_{N-1}, s_0, …, s_{ns-1}), of length
//! (N+1)·NX + N·NU + ns. Nothing is condensed: the dynamics are equality rows. The cost
//! is ½ξᵀPξ + qᵀξ with P = 2·blockdiag(Q̄, …, Q̄, P̄, R̄, …, R̄, diag(γ_k)) and q = ρ_k on
//! the slacks, so clarabel's objective is exactly J of [`crate::mpc`], including
//! x̃_0ᵀQ̄x̃_0. Constraints are written as clarabel's `Aξ + s = b`, `s ∈ K`:
//! a zero cone (x̃_0 = x0, dynamics, equality families) followed by a non-negative cone
//! (input box, hard and soft families, s_k ≥ 0). Input bounds at or beyond ±`NO_BOUND`
//! (including ±∞) and inequality-family rows with `e ≥ NO_BOUND` mean "no bound" and are
//! dropped.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector};

use crate::mpc::{FamilyKind, MpcProblem, NO_BOUND};

/// Why the reference QP could not be built or solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReferenceError {
    /// A matrix or vector of the problem has the wrong dimensions.
    #[error("{what} must be {expected_rows}×{expected_cols} but is {rows}×{cols}")]
    Dimension {
        /// Which matrix or vector (with the family name where relevant).
        what: String,
        /// Rows it must have.
        expected_rows: usize,
        /// Columns it must have.
        expected_cols: usize,
        /// Rows it has.
        rows: usize,
        /// Columns it has.
        cols: usize,
    },
    /// A number of the problem is NaN or infinite (input bounds may be ±∞).
    #[error("{what} contains a non-finite entry (NaN or infinity)")]
    NotFinite {
        /// Which matrix or vector.
        what: String,
    },
    /// The horizon is zero.
    #[error("the horizon N must be ≥ 1, got {horizon}")]
    EmptyHorizon {
        /// The horizon given.
        horizon: usize,
    },
    /// A family's stage range is empty or goes past N.
    #[error("family '{family}': stages {first}..={last} invalid for horizon N = {horizon}")]
    StageRange {
        /// Family name.
        family: String,
        /// First stage.
        first: usize,
        /// Last stage.
        last: usize,
        /// The horizon.
        horizon: usize,
    },
    /// A family that includes stage N has a non-zero `E_u` (there is no ũ_N).
    #[error(
        "family '{family}' includes the terminal stage N = {horizon} but has a non-zero E_u \
         (max |E_u| = {max_abs_eu:e}); there is no ũ_N"
    )]
    InputAtTerminalStage {
        /// Family name.
        family: String,
        /// The horizon.
        horizon: usize,
        /// Largest absolute entry of E_u.
        max_abs_eu: f64,
    },
    /// A soft family's penalty is negative or non-finite.
    #[error(
        "family '{family}': penalties ρ = {penalty_linear}, γ = {penalty_quadratic} must be finite and ≥ 0"
    )]
    BadPenalty {
        /// Family name.
        family: String,
        /// ρ.
        penalty_linear: f64,
        /// γ.
        penalty_quadratic: f64,
    },
    /// An input lower bound exceeds the upper bound.
    #[error("input {index}: lower bound {lower} > upper bound {upper}")]
    EmptyInputBox {
        /// Input index.
        index: usize,
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
    /// clarabel rejected the problem data or settings.
    #[error("clarabel setup failed: {message}")]
    Setup {
        /// clarabel's message.
        message: String,
    },
    /// clarabel proved (to its tolerances) that the constraints cannot be met.
    #[error(
        "reference QP is infeasible ({status}) after {iterations} iterations: the hard \
         constraints and the input box cannot all be met from this x0"
    )]
    Infeasible {
        /// clarabel's status, e.g. `PrimalInfeasible`.
        status: String,
        /// Interior-point iterations.
        iterations: u32,
    },
    /// clarabel stopped without a solution at the requested accuracy.
    #[error(
        "reference QP not solved: status {status} after {iterations} iterations \
         (primal residual {primal_residual:e}, dual residual {dual_residual:e})"
    )]
    NotSolved {
        /// clarabel's status.
        status: String,
        /// Interior-point iterations.
        iterations: u32,
        /// Final primal residual.
        primal_residual: f64,
        /// Final dual residual.
        dual_residual: f64,
    },
}

/// Accuracy and limits for the reference solve.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceSettings {
    /// Tolerance used for clarabel's absolute and relative gap and feasibility (default
    /// 1e-10; the KKT ratio tolerance is set to `tol` as well).
    pub tol: f64,
    /// Maximum interior-point iterations (default 200).
    pub max_iter: u32,
    /// Whether a solution at clarabel's reduced accuracy (`AlmostSolved`) is returned
    /// (with [`ReferenceStatus::AlmostSolved`]) instead of an error (default false).
    pub accept_almost_solved: bool,
    /// clarabel's Ruiz equilibration (default true).
    pub equilibrate: bool,
    /// Print clarabel's iteration log (default false).
    pub verbose: bool,
}

impl Default for ReferenceSettings {
    fn default() -> Self {
        Self {
            tol: 1e-10,
            max_iter: 200,
            accept_almost_solved: false,
            equilibrate: true,
            verbose: false,
        }
    }
}

/// How well clarabel solved the reference QP.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReferenceStatus {
    /// Solved to the requested tolerances.
    Solved,
    /// Solved only to clarabel's reduced tolerances (returned only if
    /// [`ReferenceSettings::accept_almost_solved`]).
    AlmostSolved,
}

/// The reference optimum.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceSolution {
    /// ũ_0 … ũ_{N-1}, each NU (pu current deviation).
    pub u: Vec<DVector<f64>>,
    /// x̃_0 … x̃_N, each NX (x̃_0 equals the given x0 to solver accuracy).
    pub x: Vec<DVector<f64>>,
    /// s_0 … s_{ns-1}, one per soft family in the order they appear (≥ 0).
    pub slacks: DVector<f64>,
    /// The full cost J of [`crate::mpc`] (clarabel's primal objective), including
    /// x̃_0ᵀQ̄x̃_0, the terminal term x̃_NᵀP̄x̃_N and the slack terms.
    pub cost: f64,
    /// Sum over all rows and stages of each family of the absolute dual multipliers, one
    /// entry per family in `problem.families` order (cost units per unit of constraint);
    /// for a hard family this is the bound an exact penalty ρ must exceed.
    pub family_multiplier_sums: Vec<f64>,
    /// Solved or almost solved.
    pub status: ReferenceStatus,
    /// Interior-point iterations.
    pub iterations: u32,
}

/// Triplet accumulator for a sparse matrix.
#[derive(Default)]
struct Triplets {
    rows: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<f64>,
}

impl Triplets {
    fn push(&mut self, row: usize, col: usize, val: f64) {
        if val != 0.0 {
            self.rows.push(row);
            self.cols.push(col);
            self.vals.push(val);
        }
    }
    /// Adds `scale·m` with its top-left corner at (row0, col0).
    fn block(&mut self, row0: usize, col0: usize, m: &DMatrix<f64>, scale: f64) {
        for c in 0..m.ncols() {
            for r in 0..m.nrows() {
                self.push(row0 + r, col0 + c, scale * m[(r, c)]);
            }
        }
    }
    /// Adds the upper triangle (including the diagonal) of `scale·(m + mᵀ)/2` on the
    /// diagonal block starting at `at`.
    fn sym_block_upper(&mut self, at: usize, m: &DMatrix<f64>, scale: f64) {
        for c in 0..m.ncols() {
            for r in 0..=c {
                self.push(at + r, at + c, scale * 0.5 * (m[(r, c)] + m[(c, r)]));
            }
        }
    }
    fn into_csc(self, m: usize, n: usize) -> CscMatrix<f64> {
        CscMatrix::new_from_triplets(m, n, self.rows, self.cols, self.vals)
    }
}

fn check_shape(
    what: &str,
    rows: usize,
    cols: usize,
    expected_rows: usize,
    expected_cols: usize,
) -> Result<(), ReferenceError> {
    if rows == expected_rows && cols == expected_cols {
        Ok(())
    } else {
        Err(ReferenceError::Dimension {
            what: what.to_string(),
            expected_rows,
            expected_cols,
            rows,
            cols,
        })
    }
}

fn check_finite<'a>(
    what: &str,
    values: impl IntoIterator<Item = &'a f64>,
) -> Result<(), ReferenceError> {
    if values.into_iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(ReferenceError::NotFinite {
            what: what.to_string(),
        })
    }
}

fn validate(problem: &MpcProblem, x0: &DVector<f64>) -> Result<(), ReferenceError> {
    let nx = problem.nx();
    let nu = problem.nu();
    let n = problem.horizon;
    if n == 0 {
        return Err(ReferenceError::EmptyHorizon { horizon: n });
    }
    check_shape("A", problem.a.nrows(), problem.a.ncols(), nx, nx)?;
    check_shape("B", problem.b.nrows(), problem.b.ncols(), nx, nu)?;
    check_shape("Q", problem.q.nrows(), problem.q.ncols(), nx, nx)?;
    check_shape("R", problem.r.nrows(), problem.r.ncols(), nu, nu)?;
    check_shape("P", problem.p.nrows(), problem.p.ncols(), nx, nx)?;
    check_shape("u_lower", problem.u_lower.len(), 1, nu, 1)?;
    check_shape("u_upper", problem.u_upper.len(), 1, nu, 1)?;
    check_shape("x0", x0.len(), 1, nx, 1)?;
    check_finite("A", problem.a.iter())?;
    check_finite("B", problem.b.iter())?;
    check_finite("Q", problem.q.iter())?;
    check_finite("R", problem.r.iter())?;
    check_finite("P", problem.p.iter())?;
    check_finite("x0", x0.iter())?;
    for (index, (lower, upper)) in problem
        .u_lower
        .iter()
        .zip(problem.u_upper.iter())
        .enumerate()
    {
        if lower.is_nan()
            || upper.is_nan()
            || *lower == f64::INFINITY
            || *upper == f64::NEG_INFINITY
        {
            return Err(ReferenceError::NotFinite {
                what: format!("input bound {index}"),
            });
        }
        if lower > upper {
            return Err(ReferenceError::EmptyInputBox {
                index,
                lower: *lower,
                upper: *upper,
            });
        }
    }
    for fam in &problem.families {
        let rows = fam.rows();
        let name = &fam.name;
        check_shape(
            &format!("family '{name}' E_x"),
            fam.ex.nrows(),
            fam.ex.ncols(),
            rows,
            nx,
        )?;
        check_shape(
            &format!("family '{name}' E_u"),
            fam.eu.nrows(),
            fam.eu.ncols(),
            rows,
            nu,
        )?;
        check_finite(
            &format!("family '{name}'"),
            fam.ex.iter().chain(fam.eu.iter()).chain(fam.e.iter()),
        )?;
        if fam.first_stage > fam.last_stage || fam.last_stage > n {
            return Err(ReferenceError::StageRange {
                family: name.clone(),
                first: fam.first_stage,
                last: fam.last_stage,
                horizon: n,
            });
        }
        let max_abs_eu = fam.eu.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        if fam.last_stage == n && max_abs_eu != 0.0 {
            return Err(ReferenceError::InputAtTerminalStage {
                family: name.clone(),
                horizon: n,
                max_abs_eu,
            });
        }
        if let FamilyKind::Soft {
            penalty_linear,
            penalty_quadratic,
        } = fam.kind
        {
            let ok = |v: f64| v.is_finite() && v >= 0.0;
            if !(ok(penalty_linear) && ok(penalty_quadratic)) {
                return Err(ReferenceError::BadPenalty {
                    family: name.clone(),
                    penalty_linear,
                    penalty_quadratic,
                });
            }
        }
    }
    Ok(())
}

/// Which cone a constraint row goes to and where its multiplier is credited.
struct RowBlock {
    triplets: Triplets,
    rhs: Vec<f64>,
    /// For each row: `Some(family index)` if it belongs to a family.
    owner: Vec<Option<usize>>,
}

impl RowBlock {
    fn new() -> Self {
        Self {
            triplets: Triplets::default(),
            rhs: Vec::new(),
            owner: Vec::new(),
        }
    }
    fn len(&self) -> usize {
        self.rhs.len()
    }
}

/// Solves the sparse reference QP of `problem` for the parameter x̃_0 = `x0`.
///
/// `problem`: the MPC problem (NX states, NU inputs, horizon N); `x0`: x̃_0, NX (state
/// deviation); `settings`: tolerances and limits. Returns the optimal trajectories, slacks
/// and full cost J (see the module doc for the formulation).
///
/// Errors: inconsistent dimensions, non-finite data, an invalid stage range, a non-zero
/// `E_u` at stage N, negative penalties, an empty input box, clarabel setup failure, an
/// infeasible QP ([`ReferenceError::Infeasible`]), or any clarabel status other than
/// `Solved` (and `AlmostSolved` when accepted).
pub fn solve_reference(
    problem: &MpcProblem,
    x0: &DVector<f64>,
    settings: &ReferenceSettings,
) -> Result<ReferenceSolution, ReferenceError> {
    validate(problem, x0)?;
    let nx = problem.nx();
    let nu = problem.nu();
    let n = problem.horizon;
    let ns = problem.n_slack();
    let x_at = |l: usize| l * nx;
    let u_at = |l: usize| (n + 1) * nx + l * nu;
    let s_at = |k: usize| (n + 1) * nx + n * nu + k;
    let n_var = (n + 1) * nx + n * nu + ns;

    // Cost: P upper triangle and q.
    let mut p_trip = Triplets::default();
    let mut q_lin = vec![0.0; n_var];
    for l in 0..n {
        p_trip.sym_block_upper(x_at(l), &problem.q, 2.0);
        p_trip.sym_block_upper(u_at(l), &problem.r, 2.0);
    }
    p_trip.sym_block_upper(x_at(n), &problem.p, 2.0);

    // Slack index of each soft family.
    let mut slack_of = vec![None; problem.families.len()];
    let mut k = 0;
    for (i, fam) in problem.families.iter().enumerate() {
        if let FamilyKind::Soft {
            penalty_linear,
            penalty_quadratic,
        } = fam.kind
        {
            slack_of[i] = Some(k);
            p_trip.push(s_at(k), s_at(k), 2.0 * penalty_quadratic);
            if let Some(q) = q_lin.get_mut(s_at(k)) {
                *q = penalty_linear;
            }
            k += 1;
        }
    }

    // Zero cone: x̃_0 = x0, dynamics, equality families.
    let mut zero = RowBlock::new();
    let ident_x = DMatrix::<f64>::identity(nx, nx);
    zero.triplets.block(0, x_at(0), &ident_x, 1.0);
    zero.rhs.extend(x0.iter());
    zero.owner.extend(std::iter::repeat_n(None, nx));
    for l in 0..n {
        let row = zero.len();
        zero.triplets.block(row, x_at(l + 1), &ident_x, 1.0);
        zero.triplets.block(row, x_at(l), &problem.a, -1.0);
        zero.triplets.block(row, u_at(l), &problem.b, -1.0);
        zero.rhs.extend(std::iter::repeat_n(0.0, nx));
        zero.owner.extend(std::iter::repeat_n(None, nx));
    }
    // Non-negative cone: input box, hard and soft families, slack signs.
    let mut nonneg = RowBlock::new();
    for l in 0..n {
        for j in 0..nu {
            let (lower, upper) = (problem.u_lower[j], problem.u_upper[j]);
            if upper < NO_BOUND {
                nonneg.triplets.push(nonneg.len(), u_at(l) + j, 1.0);
                nonneg.rhs.push(upper);
                nonneg.owner.push(None);
            }
            if lower > -NO_BOUND {
                nonneg.triplets.push(nonneg.len(), u_at(l) + j, -1.0);
                nonneg.rhs.push(-lower);
                nonneg.owner.push(None);
            }
        }
    }
    for (i, fam) in problem.families.iter().enumerate() {
        let is_equality = fam.kind == FamilyKind::Equality;
        let block = if is_equality { &mut zero } else { &mut nonneg };
        for l in fam.first_stage..=fam.last_stage {
            for r in 0..fam.rows() {
                let rhs = fam.e[r];
                if !is_equality && rhs >= NO_BOUND {
                    continue; // "no bound": the row can never be active.
                }
                let row = block.len();
                for c in 0..nx {
                    block.triplets.push(row, x_at(l) + c, fam.ex[(r, c)]);
                }
                if l < n {
                    for c in 0..nu {
                        block.triplets.push(row, u_at(l) + c, fam.eu[(r, c)]);
                    }
                }
                if let Some(k) = slack_of[i] {
                    block.triplets.push(row, s_at(k), -1.0);
                }
                block.rhs.push(rhs);
                block.owner.push(Some(i));
            }
        }
    }
    for k in 0..ns {
        nonneg.triplets.push(nonneg.len(), s_at(k), -1.0);
        nonneg.rhs.push(0.0);
        nonneg.owner.push(None);
    }

    // Stack: zero-cone rows first, then non-negative rows.
    let n_zero = zero.len();
    let n_nonneg = nonneg.len();
    let mut a_trip = zero.triplets;
    a_trip
        .rows
        .extend(nonneg.triplets.rows.iter().map(|r| r + n_zero));
    a_trip.cols.extend(nonneg.triplets.cols);
    a_trip.vals.extend(nonneg.triplets.vals);
    let mut b = zero.rhs;
    b.extend(nonneg.rhs);
    let mut owner = zero.owner;
    owner.extend(nonneg.owner);
    let a_csc = a_trip.into_csc(n_zero + n_nonneg, n_var);
    let p_csc = p_trip.into_csc(n_var, n_var);
    let mut cones = vec![SupportedConeT::ZeroConeT(n_zero)];
    if n_nonneg > 0 {
        cones.push(SupportedConeT::NonnegativeConeT(n_nonneg));
    }

    let tol = settings.tol;
    let clarabel_settings = DefaultSettingsBuilder::default()
        .verbose(settings.verbose)
        .max_iter(settings.max_iter)
        .tol_gap_abs(tol)
        .tol_gap_rel(tol)
        .tol_feas(tol)
        .tol_ktratio(tol)
        .equilibrate_enable(settings.equilibrate)
        .build()
        .map_err(|e| ReferenceError::Setup {
            message: e.to_string(),
        })?;
    let mut solver = DefaultSolver::new(&p_csc, &q_lin, &a_csc, &b, &cones, clarabel_settings)
        .map_err(|e| ReferenceError::Setup {
            message: e.to_string(),
        })?;
    solver.solve();
    let sol = &solver.solution;
    let status = match sol.status {
        SolverStatus::Solved => ReferenceStatus::Solved,
        SolverStatus::AlmostSolved if settings.accept_almost_solved => {
            ReferenceStatus::AlmostSolved
        }
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            return Err(ReferenceError::Infeasible {
                status: format!("{:?}", sol.status),
                iterations: sol.iterations,
            });
        }
        other => {
            return Err(ReferenceError::NotSolved {
                status: format!("{other:?}"),
                iterations: sol.iterations,
                primal_residual: sol.r_prim,
                dual_residual: sol.r_dual,
            });
        }
    };

    let xi = DVector::from_column_slice(&sol.x);
    let x = (0..=n).map(|l| xi.rows(x_at(l), nx).into_owned()).collect();
    let u = (0..n).map(|l| xi.rows(u_at(l), nu).into_owned()).collect();
    let slacks = xi.rows(s_at(0), ns).into_owned();
    let mut family_multiplier_sums = vec![0.0; problem.families.len()];
    for (z, who) in sol.z.iter().zip(owner.iter()) {
        if let Some(sum) = who.and_then(|i| family_multiplier_sums.get_mut(i)) {
            *sum += z.abs();
        }
    }
    Ok(ReferenceSolution {
        u,
        x,
        slacks,
        cost: sol.obj_val,
        family_multiplier_sums,
        status,
        iterations: sol.iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mpc::ConstraintFamily;

    fn problem(a: &[f64], b: &[f64], nx: usize, nu: usize, horizon: usize) -> MpcProblem {
        MpcProblem {
            a: DMatrix::from_row_slice(nx, nx, a),
            b: DMatrix::from_row_slice(nx, nu, b),
            q: DMatrix::identity(nx, nx),
            r: DMatrix::identity(nu, nu) * 0.5,
            p: DMatrix::identity(nx, nx) * 3.0,
            horizon,
            u_lower: DVector::from_element(nu, -1e6),
            u_upper: DVector::from_element(nu, 1e6),
            families: Vec::new(),
        }
    }

    fn three_state(horizon: usize) -> MpcProblem {
        let mut p = problem(
            &[1.02, 0.1, 0.0, 0.0, 0.95, 0.2, 0.1, 0.0, 0.9],
            &[0.0, 0.1, 0.2, 0.0, 0.05, 0.3],
            3,
            2,
            horizon,
        );
        p.q = DMatrix::from_diagonal(&DVector::from_row_slice(&[2.0, 0.0, 1.0]));
        p.r = DMatrix::from_row_slice(2, 2, &[0.4, 0.1, 0.1, 0.3]);
        p
    }

    fn family(
        name: &str,
        ex: &[f64],
        eu: &[f64],
        e: f64,
        stages: (usize, usize),
        kind: FamilyKind,
    ) -> ConstraintFamily {
        ConstraintFamily {
            name: name.to_string(),
            ex: DMatrix::from_row_slice(1, ex.len(), ex),
            eu: DMatrix::from_row_slice(1, eu.len(), eu),
            e: DVector::from_element(1, e),
            first_stage: stages.0,
            last_stage: stages.1,
            kind,
        }
    }

    /// J of the mpc.rs problem statement evaluated at a solution.
    fn evaluate_cost(pr: &MpcProblem, s: &ReferenceSolution) -> f64 {
        let mut j = 0.0;
        for l in 0..pr.horizon {
            j += (s.x[l].transpose() * &pr.q * &s.x[l])[0]
                + (s.u[l].transpose() * &pr.r * &s.u[l])[0];
        }
        j += (s.x[pr.horizon].transpose() * &pr.p * &s.x[pr.horizon])[0];
        let soft = pr.families.iter().filter_map(|f| match f.kind {
            FamilyKind::Soft {
                penalty_linear,
                penalty_quadratic,
            } => Some((penalty_linear, penalty_quadratic)),
            _ => None,
        });
        for ((rho, gamma), sk) in soft.zip(s.slacks.iter()) {
            j += rho * sk + gamma * sk * sk;
        }
        j
    }

    fn assert_dynamics(pr: &MpcProblem, x0: &DVector<f64>, s: &ReferenceSolution, tol: f64) {
        assert_eq!(s.x.len(), pr.horizon + 1);
        assert_eq!(s.u.len(), pr.horizon);
        assert!((&s.x[0] - x0).amax() < tol);
        for l in 0..pr.horizon {
            let res = (&s.x[l + 1] - &pr.a * &s.x[l] - &pr.b * &s.u[l]).amax();
            assert!(res < tol, "dynamics residual {res:e} at stage {l}");
        }
    }

    #[test]
    fn unconstrained_matches_backward_riccati() {
        let pr = three_state(6);
        let x0 = DVector::from_row_slice(&[1.0, -0.5, 2.0]);
        let sol = solve_reference(&pr, &x0, &ReferenceSettings::default()).unwrap();
        assert_eq!(sol.status, ReferenceStatus::Solved);
        // Backward recursion from P_N = P̄: K_l, P_l.
        let (a, b) = (&pr.a, &pr.b);
        let mut p_next = pr.p.clone();
        let mut gains = vec![DMatrix::zeros(0, 0); pr.horizon];
        for l in (0..pr.horizon).rev() {
            let s = &pr.r + b.transpose() * &p_next * b;
            let k = s.lu().solve(&(b.transpose() * &p_next * a)).unwrap();
            p_next = &pr.q + a.transpose() * &p_next * (a - b * &k);
            gains[l] = k;
        }
        let cost = (x0.transpose() * &p_next * &x0)[0];
        let mut x = x0.clone();
        let mut err: f64 = 0.0;
        for (l, gain) in gains.iter().enumerate() {
            let u = -gain * &x;
            err = err
                .max((&sol.u[l] - &u).amax())
                .max((&sol.x[l] - &x).amax());
            x = a * &x + b * u;
        }
        assert!(err < 1e-8, "trajectory error {err:e}");
        assert!(
            (sol.cost - cost).abs() < 1e-8 * cost,
            "{} vs {cost}",
            sol.cost
        );
        assert!((sol.cost - evaluate_cost(&pr, &sol)).abs() < 1e-9 * cost);
        assert_dynamics(&pr, &x0, &sol, 1e-9);
        eprintln!(
            "unconstrained: max trajectory error {err:e}, cost error {:e}, {} iterations",
            (sol.cost - cost).abs(),
            sol.iterations
        );
    }

    #[test]
    fn terminal_dare_weight_gives_stationary_lqr_and_infinite_bounds_are_dropped() {
        let mut pr = three_state(4);
        let dare = crate::linalg::dare(&pr.a, &pr.b, &pr.q, &pr.r).unwrap();
        pr.p = dare.p.clone();
        pr.u_lower = DVector::from_row_slice(&[f64::NEG_INFINITY, -NO_BOUND]);
        pr.u_upper = DVector::from_row_slice(&[f64::INFINITY, NO_BOUND]);
        pr.families.push(family(
            "no bound",
            &[1.0, 0.0, 0.0],
            &[0.0, 0.0],
            NO_BOUND,
            (0, 4),
            FamilyKind::Hard,
        ));
        let x0 = DVector::from_row_slice(&[-0.3, 0.8, 0.1]);
        let sol = solve_reference(&pr, &x0, &ReferenceSettings::default()).unwrap();
        for l in 0..pr.horizon {
            let u = -&dare.k * &sol.x[l];
            assert!((&sol.u[l] - u).amax() < 1e-8, "stage {l}");
        }
        let cost = (x0.transpose() * &dare.p * &x0)[0];
        assert!((sol.cost - cost).abs() < 1e-8 * cost);
        assert_eq!(sol.family_multiplier_sums, vec![0.0]);
    }

    #[test]
    fn scalar_active_input_bound_by_hand() {
        let mut pr = problem(&[1.1], &[0.5], 1, 1, 1);
        pr.q[(0, 0)] = 1.0;
        pr.r[(0, 0)] = 0.2;
        pr.p[(0, 0)] = 2.0;
        pr.u_lower[0] = -1.0;
        pr.u_upper[0] = 1.0;
        let x0 = DVector::from_element(1, 3.0);
        // Unconstrained optimum −p a b x0 / (r + p b²) = −4.714… < −1, so ũ_0 = −1.
        let sol = solve_reference(&pr, &x0, &ReferenceSettings::default()).unwrap();
        assert!((sol.u[0][0] + 1.0).abs() < 1e-9, "{}", sol.u[0][0]);
        assert!((sol.x[1][0] - 2.8).abs() < 1e-9);
        // J = q x0² + r u² + p x1² = 9 + 0.2 + 2·2.8².
        assert!((sol.cost - 24.88).abs() < 1e-8, "{}", sol.cost);
        assert_eq!(sol.slacks.len(), 0);
        assert!(sol.family_multiplier_sums.is_empty());
    }

    #[test]
    fn impossible_soft_state_bound_uses_its_slack() {
        let mut pr = problem(&[1.0, 0.1, 0.0, 0.98], &[0.0, 0.1], 2, 1, 5);
        let x0 = DVector::from_row_slice(&[2.0, 0.0]);
        let free = solve_reference(&pr, &x0, &ReferenceSettings::default()).unwrap();
        // x̃_0,0 ≤ 1 cannot hold because x̃_0 is fixed at 2: the slack must be exactly 1.
        let soft = |rho, gamma| FamilyKind::Soft {
            penalty_linear: rho,
            penalty_quadratic: gamma,
        };
        pr.families.push(family(
            "cap at stage 0",
            &[1.0, 0.0],
            &[0.0],
            1.0,
            (0, 0),
            soft(3.0, 0.5),
        ));
        // A soft family that is met everywhere keeps its slack at zero.
        pr.families.push(family(
            "loose",
            &[0.0, 1.0],
            &[0.0],
            100.0,
            (1, 5),
            soft(1.0, 0.1),
        ));
        let sol = solve_reference(&pr, &x0, &ReferenceSettings::default()).unwrap();
        assert_eq!(sol.slacks.len(), 2);
        assert!((sol.slacks[0] - 1.0).abs() < 1e-9, "{}", sol.slacks[0]);
        assert!(
            sol.slacks[1].abs() < 1e-9 && sol.slacks[1] > -1e-12,
            "{}",
            sol.slacks[1]
        );
        // The rest of the problem is unchanged, so J = J_free + ρ·1 + γ·1².
        assert!(
            (sol.cost - (free.cost + 3.5)).abs() < 1e-8,
            "{} vs {}",
            sol.cost,
            free.cost + 3.5
        );
        assert!((sol.cost - evaluate_cost(&pr, &sol)).abs() < 1e-8);
        for l in 0..5 {
            assert!((&sol.u[l] - &free.u[l]).amax() < 1e-8);
        }
        // The binding row's multiplier is ρ + 2γ s = 4 (cost per unit of the bound).
        assert!(
            (sol.family_multiplier_sums[0] - 4.0).abs() < 1e-7,
            "{:?}",
            sol.family_multiplier_sums
        );
        assert!(sol.family_multiplier_sums[1] < 1e-7);
    }

    #[test]
    fn equality_families_hold() {
        let mut pr = problem(&[1.0, 0.1, -0.2, 0.97], &[0.0, 0.1], 2, 1, 4);
        pr.families.push(family(
            "mixed",
            &[1.0, 0.0],
            &[1.0],
            0.3,
            (1, 2),
            FamilyKind::Equality,
        ));
        pr.families.push(family(
            "terminal",
            &[0.0, 1.0],
            &[0.0],
            -0.2,
            (4, 4),
            FamilyKind::Equality,
        ));
        let x0 = DVector::from_row_slice(&[0.5, 0.4]);
        let sol = solve_reference(&pr, &x0, &ReferenceSettings::default()).unwrap();
        for l in 1..=2 {
            let res = sol.x[l][0] + sol.u[l][0] - 0.3;
            assert!(res.abs() < 1e-9, "stage {l}: {res:e}");
        }
        assert!((sol.x[4][1] + 0.2).abs() < 1e-9, "{}", sol.x[4][1]);
        assert_dynamics(&pr, &x0, &sol, 1e-9);
        assert!((sol.cost - evaluate_cost(&pr, &sol)).abs() < 1e-9 * sol.cost);
        assert!(sol.family_multiplier_sums.iter().all(|m| *m > 0.0));
    }

    #[test]
    fn hard_family_binds_and_infeasible_hard_family_is_an_error() {
        let mut pr = problem(&[1.0, 0.1, 0.0, 0.98], &[0.0, 0.1], 2, 1, 5);
        let x0 = DVector::from_row_slice(&[2.0, 0.0]);
        // ũ_l ≥ −0.5 through a hard family with E_u only (stages 0..4).
        pr.families.push(family(
            "u floor",
            &[0.0, 0.0],
            &[-1.0],
            0.5,
            (0, 4),
            FamilyKind::Hard,
        ));
        let sol = solve_reference(&pr, &x0, &ReferenceSettings::default()).unwrap();
        assert!(sol.u.iter().all(|u| u[0] >= -0.5 - 1e-9));
        // An interior-point active constraint is met to about tol / multiplier (here ≈ 0.075).
        assert!((sol.u[0][0] + 0.5).abs() < 1e-8, "{:?}", sol.u);
        assert!(sol.family_multiplier_sums[0] > 1e-3);
        let tight = ReferenceSettings {
            tol: 1e-12,
            ..Default::default()
        };
        let sol_tight = solve_reference(&pr, &x0, &tight).unwrap();
        assert!((sol_tight.u[0][0] + 0.5).abs() < 1e-10, "{:?}", sol_tight.u);
        assert!((sol_tight.cost - sol.cost).abs() < 1e-8);
        pr.families.push(family(
            "impossible",
            &[1.0, 0.0],
            &[0.0],
            1.0,
            (0, 0),
            FamilyKind::Hard,
        ));
        let err = solve_reference(&pr, &x0, &ReferenceSettings::default()).unwrap_err();
        assert!(matches!(err, ReferenceError::Infeasible { .. }), "{err}");
    }

    #[test]
    fn invalid_problems_are_rejected() {
        let base = problem(&[1.0, 0.1, 0.0, 0.98], &[0.0, 0.1], 2, 1, 3);
        let x0 = DVector::from_row_slice(&[1.0, 0.0]);
        let set = ReferenceSettings::default();
        let mut pr = base.clone();
        pr.families.push(family(
            "terminal with input",
            &[1.0, 0.0],
            &[1.0],
            1.0,
            (2, 3),
            FamilyKind::Hard,
        ));
        assert!(matches!(
            solve_reference(&pr, &x0, &set),
            Err(ReferenceError::InputAtTerminalStage { .. })
        ));
        let mut pr = base.clone();
        pr.families.push(family(
            "late",
            &[1.0, 0.0],
            &[0.0],
            1.0,
            (2, 4),
            FamilyKind::Hard,
        ));
        assert!(matches!(
            solve_reference(&pr, &x0, &set),
            Err(ReferenceError::StageRange { .. })
        ));
        let mut pr = base.clone();
        pr.families.push(family(
            "wide",
            &[1.0, 0.0, 0.0],
            &[0.0],
            1.0,
            (0, 1),
            FamilyKind::Hard,
        ));
        assert!(matches!(
            solve_reference(&pr, &x0, &set),
            Err(ReferenceError::Dimension { .. })
        ));
        assert!(matches!(
            solve_reference(&base, &DVector::zeros(3), &set),
            Err(ReferenceError::Dimension { .. })
        ));
        let mut pr = base.clone();
        pr.u_lower[0] = 2e6;
        assert!(matches!(
            solve_reference(&pr, &x0, &set),
            Err(ReferenceError::EmptyInputBox { .. })
        ));
        let mut pr = base.clone();
        pr.families.push(family(
            "neg",
            &[1.0, 0.0],
            &[0.0],
            1.0,
            (0, 1),
            FamilyKind::Soft {
                penalty_linear: -1.0,
                penalty_quadratic: 1.0,
            },
        ));
        assert!(matches!(
            solve_reference(&pr, &x0, &set),
            Err(ReferenceError::BadPenalty { .. })
        ));
        let mut pr = base;
        pr.horizon = 0;
        assert!(matches!(
            solve_reference(&pr, &x0, &set),
            Err(ReferenceError::EmptyHorizon { .. })
        ));
    }
}
