//! The whole offline pipeline, stage by stage, and the exact-penalty stage.
//!
//! `grid.json` → [`Grid`] → [`OperatingPoint`] → [`ContinuousModel`] → [`DiscreteModel`]
//! → [`TerminalWeight`] → [`MpcProblem`] (with exact-penalty weights) → [`CondensedQp`].
//! [`Design`] keeps every stage's output, so reports and tests can look at each.

use nalgebra::{DMatrix, DVector};

use crate::condense::{self, CondensedQp};
use crate::constraints::{self, Penalties};
use crate::dense_qp;
use crate::discretise::{self, DiscreteModel};
use crate::error::GenError;
use crate::grid::{Discretisation, Grid};
use crate::linearise::{self, ContinuousModel};
use crate::lqr::{self, TerminalWeight};
use crate::mpc::{FamilyKind, MpcProblem};
use crate::operating_point::{self, OperatingPoint};

/// The chosen weight of a soft family and the evidence for it.
#[derive(Clone, Debug, PartialEq)]
pub struct PenaltyChoice {
    /// Family name.
    pub family: String,
    /// ρ used.
    pub rho: f64,
    /// The largest Σλ (family multipliers) of the hard problem over the sampled states.
    pub max_multiplier_sum: f64,
    /// Samples whose hard problem was solved (the others were infeasible).
    pub feasible_samples: usize,
    /// Samples tried.
    pub samples: usize,
    /// `true` if the user gave ρ in grid.json (checked against the bound), `false` if chosen.
    pub user_given: bool,
}

/// ρ = max(PENALTY_MARGIN · max Σλ, PENALTY_FLOOR).
pub const PENALTY_MARGIN: f64 = 2.0;
/// Smallest ρ chosen.
pub const PENALTY_FLOOR: f64 = 1.0;

/// Every stage's output.
#[derive(Clone, Debug)]
pub struct Design {
    /// The validated grid.
    pub grid: Grid,
    /// The operating point and nonlinear model.
    pub op: OperatingPoint,
    /// (Â, B̂).
    pub continuous: ContinuousModel,
    /// The discrete model with delay tables (the chosen method).
    pub discrete: DiscreteModel,
    /// (A, B) by the other method, for the report's comparison.
    pub other_discretisation: (Discretisation, DMatrix<f64>, DMatrix<f64>),
    /// P̄ and the LQR gain.
    pub terminal: TerminalWeight,
    /// The MPC problem with its final penalties.
    pub problem: MpcProblem,
    /// How each soft penalty was chosen.
    pub penalties: Vec<PenaltyChoice>,
    /// The condensed QP.
    pub qp: CondensedQp,
}

/// A deterministic SplitMix64 generator for the sampled region (same samples every run).
#[derive(Clone, Debug)]
pub struct SplitMix(pub u64);

impl SplitMix {
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [−1, 1).
    pub fn symmetric(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

/// The sampled operating region: state deviations with angles within ±δ (δ_max, or 0.5 rad)
/// and speeds within ±`region_speed_rad_s`. Deterministic for a given grid.
pub fn sample_region(grid: &Grid, nx: usize, samples: usize, seed: u64) -> Vec<DVector<f64>> {
    let ng = nx / 2;
    let angle = grid.controller.constraints.angle_max_rad.unwrap_or(0.5);
    let speed = grid.controller.solver.region_speed_rad_s;
    let mut rng = SplitMix(seed);
    (0..samples)
        .map(|_| {
            DVector::from_fn(nx, |i, _| {
                rng.symmetric() * if i < ng { angle } else { speed }
            })
        })
        .collect()
}

/// Run the pipeline on a grid.
pub fn design(grid: Grid) -> Result<Design, GenError> {
    let op = operating_point::compute(&grid)?;
    let continuous = linearise::linearise(&op);
    let nx = continuous.a.nrows();
    let nu = continuous.b.ncols();
    if nu == 0 {
        return Err(GenError::invalid(
            "grid",
            "hvdc",
            "[]",
            "the controller needs at least one VSC-HVDC link (inspect works without)",
        ));
    }
    constraints::validate_spec(&grid.controller)?;
    let spec = &grid.controller;
    let discrete = discretise::discretise(&continuous, spec)?;
    let other_method = match spec.discretisation {
        Discretisation::Zoh => Discretisation::Euler,
        Discretisation::Euler => Discretisation::Zoh,
    };
    let (oa, ob) = discretise::discretise_pair(&continuous, spec.dt_s, other_method)?;
    let q = DMatrix::from_diagonal(&DVector::from_fn(nx, |i, _| {
        if i < nx / 2 {
            spec.q_angle
        } else {
            spec.q_speed
        }
    }));
    let r = DMatrix::identity(nu, nu) * spec.r_input;
    let terminal = lqr::terminal_weight(&discrete.a, &discrete.b, &q, &r)?;
    let placeholder =
        constraints::build_problem(&grid, &op, &discrete, &terminal.p, Penalties::default())?;
    check_size(&placeholder)?;
    let (penalties, choices) = choose_penalties(&grid, &placeholder)?;
    let problem = constraints::build_problem(&grid, &op, &discrete, &terminal.p, penalties)?;
    let qp = condense::condense(&problem)?;
    if qp.condition_number > MAX_HESSIAN_CONDITION || !qp.condition_number.is_finite() {
        return Err(GenError::Numerical {
            stage: "condense",
            message: format!(
                "the condensed Hessian is too ill-conditioned: cond(H) = {:e} (limit \
                 {MAX_HESSIAN_CONDITION:e}, the range in which the embedded solver is \
                 verified reliable); a smaller angle_penalty/voltage_penalty or a larger \
                 r_input lowers it",
                qp.condition_number
            ),
        });
    }
    Ok(Design {
        grid,
        op,
        continuous,
        discrete,
        other_discretisation: (other_method, oa, ob),
        terminal,
        problem,
        penalties: choices,
        qp,
    })
}

fn check_size(problem: &MpcProblem) -> Result<(), GenError> {
    let nz = problem.nz();
    let nc: usize = problem.families.iter().map(|f| f.rows() * f.stages()).sum();
    let entries = nz * nz + nc * nz;
    if entries > constraints::MAX_SOLVER_ENTRIES {
        return Err(GenError::invalid(
            "controller",
            "horizon",
            problem.horizon,
            format!(
                "the generated solver would hold NZ² + NC·NZ = {entries} constants (NZ = {nz}, NC = {nc}); the limit is {}",
                constraints::MAX_SOLVER_ENTRIES
            ),
        ));
    }
    Ok(())
}

/// Tolerance of the offline clarabel solves.
pub const OFFLINE_TOL: f64 = 1e-10;

/// The largest cond(H) of the condensed Hessian that the generator accepts.
///
/// The embedded solver (`generated/src/qp.rs`) works in the space u = Rz, H = RᵀR, so
/// rounding in its constraint values grows with cond(H). On the Maros–Meszaros problems
/// with n ≤ 100 regularised to cond(H) = 1e6 … 1e12 (`tests/tests/maros_meszaros.rs`),
/// every problem the suite solves is `Solved` (verified feasible, objective correct) up to
/// 1e7; at 1e8 about half end `NumericalError` or `MaxIterations` instead (honest, but
/// no solution). The former limit 1e10 was not reliable; the shipped grid has 4.7e5.
pub const MAX_HESSIAN_CONDITION: f64 = 1e7;

/// For each soft family: solve the problem with that family made hard over the sampled
/// region, take the largest sum of its multipliers, and choose (or check) ρ above it.
fn choose_penalties(
    grid: &Grid,
    problem: &MpcProblem,
) -> Result<(Penalties, Vec<PenaltyChoice>), GenError> {
    let spec = &grid.controller;
    let samples = sample_region(grid, problem.nx(), spec.solver.region_samples, 0x5EED_0001);
    let mut penalties = Penalties::default();
    let mut choices = Vec::new();
    for (fi, fam) in problem.families.iter().enumerate() {
        if !matches!(fam.kind, FamilyKind::Soft { .. }) {
            continue;
        }
        let mut hard = problem.clone();
        for (k, other) in hard.families.iter_mut().enumerate() {
            if k == fi {
                other.kind = FamilyKind::Hard;
            }
        }
        let qp = condense::condense(&hard)?;
        let mut max_sum: f64 = 0.0;
        let mut feasible = 0;
        for p in &samples {
            let sol = dense_qp::solve(
                &qp.h,
                &qp.linear_term(p),
                &qp.g,
                &qp.rhs(p),
                qp.n_eq,
                &qp.z_lower,
                &qp.z_upper,
                OFFLINE_TOL,
            )?;
            if sol.status != clarabel::solver::SolverStatus::Solved {
                continue;
            }
            feasible += 1;
            let sum: f64 = qp
                .row_origin
                .iter()
                .zip(sol.row_multipliers.iter())
                .filter(|(o, _)| o.family == fi)
                .map(|(_, l)| l.max(0.0))
                .sum();
            max_sum = max_sum.max(sum);
        }
        let is_angle = fam.name.starts_with("angle");
        let given = if is_angle {
            spec.constraints.angle_penalty
        } else {
            spec.constraints.voltage_penalty
        };
        let field = if is_angle {
            "angle_penalty"
        } else {
            "voltage_penalty"
        };
        let rho = match given {
            Some(rho) => {
                if rho <= max_sum {
                    return Err(GenError::invalid(
                        "controller.constraints",
                        field,
                        rho,
                        format!(
                            "below the exact-penalty bound: the hard problem's multipliers of {} sum to {max_sum} over the sampled region",
                            fam.name
                        ),
                    ));
                }
                rho
            }
            None => (PENALTY_MARGIN * max_sum).max(PENALTY_FLOOR),
        };
        if is_angle {
            penalties.angle = Some(rho);
        } else {
            penalties.voltage = Some(rho);
        }
        choices.push(PenaltyChoice {
            family: fam.name.clone(),
            rho,
            max_multiplier_sum: max_sum,
            feasible_samples: feasible,
            samples: samples.len(),
            user_given: given.is_some(),
        });
    }
    Ok((penalties, choices))
}
