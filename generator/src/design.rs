//! The whole offline pipeline, stage by stage, and the exact-penalty stage.
//!
//! `grid.json` → [`Grid`] → [`OperatingPoint`] → [`ContinuousModel`] → [`DiscreteModel`]
//! → [`TerminalWeight`] → [`MpcProblem`] (with exact-penalty weights) → [`CondensedQp`].
//! [`Design`] keeps every stage's output, so reports and tests can look at each.

use nalgebra::{DMatrix, DVector};

use crate::condense::{self, CondensedQp};
use crate::constraints::{self, Penalties};
use crate::discretise::{self, DiscreteModel};
use crate::error::GenError;
use crate::grid::{Discretisation, Grid};
use crate::linearise::{self, ContinuousModel};
use crate::lqr::{self, TerminalWeight};
use crate::mpc::{FamilyKind, MpcProblem};
use crate::operating_point::{self, OperatingPoint};
use crate::penalty::PenaltySolver;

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
    /// The centre-of-inertia angle weight added to Q̄ for an unobserved rigid rotation
    /// ([`state_weight`]), 1/rad²; `None` when Q̄ is the grid's diagonal.
    pub coi_angle_weight: Option<f64>,
    /// The condensed QP.
    pub qp: CondensedQp,
    /// Each link's DC circuit (the runtime's plant integrates it).
    pub dc: Vec<crate::dc::DcLink>,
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

/// Progress of the long, sampled stages: called with (stage, done, total) after each
/// sampled solve. The library never prints; the binary draws a bar on a terminal.
pub type Progress<'a> = &'a dyn Fn(&str, usize, usize);

/// A [`Progress`] that ignores everything.
pub fn no_progress(_stage: &str, _done: usize, _total: usize) {}

/// Run the pipeline on a grid.
pub fn design(grid: Grid) -> Result<Design, GenError> {
    design_with_progress(grid, &no_progress)
}

/// [`design`], reporting the progress of the exact-penalty sampling to `progress`.
pub fn design_with_progress(grid: Grid, progress: Progress) -> Result<Design, GenError> {
    let op = operating_point::compute(&grid)?;
    let dc = crate::dc::dc_links(&grid, &op);
    let continuous = linearise::linearise(&op);
    let nu = continuous.b.ncols();
    if nu == 0 {
        return Err(GenError::invalid(
            "grid",
            "hvdc",
            "[]",
            "the controller needs at least one VSC-HVDC link (inspect works without)",
        ));
    }
    constraints::validate_spec(&grid.controller, grid.omega_s())?;
    let spec = &grid.controller;
    let discrete = discretise::discretise(&continuous, spec)?;
    let other_method = match spec.discretisation {
        Discretisation::Zoh => Discretisation::Euler,
        Discretisation::Euler => Discretisation::Zoh,
    };
    let (oa, ob) = discretise::discretise_pair(&continuous, spec.dt_s, other_method)?;
    let (q, coi_angle_weight) = state_weight(&grid, &op, &continuous);
    let r = DMatrix::identity(nu, nu) * spec.r_input;
    let terminal = lqr::terminal_weight(&discrete.a, &discrete.b, &q, &r)?;
    let placeholder =
        constraints::build_problem(&grid, &op, &discrete, &terminal.p, Penalties::default())?;
    check_size(&placeholder, spec.solver.region_samples)?;
    let (penalties, choices) =
        choose_penalties(&grid, &placeholder, PenaltySolver::default(), progress)?;
    let problem = constraints::build_problem(&grid, &op, &discrete, &terminal.p, penalties)?;
    let qp = condense::condense(&problem)?;
    if qp.condition_number > MAX_HESSIAN_CONDITION || !qp.condition_number.is_finite() {
        return Err(GenError::Numerical {
            stage: "condense",
            message: format!(
                "the condensed Hessian is too ill-conditioned: cond(H) = {:e} (limit \
                 {MAX_HESSIAN_CONDITION:e}, the range in which the embedded solver is \
                 verified reliable); narrow the spread of the weights (`controller.q_angle`, \
                 `q_speed`, `r_input`) and the penalties (`angle_penalty`, `voltage_penalty`): \
                 a smaller penalty or a larger `r_input` lowers it",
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
        dc,
        coi_angle_weight,
    })
}

/// Below this, ‖Â·r‖∞ / ‖Â‖∞ for the rigid rotation r = (1, …, 1, 0, …, 0) of all machine
/// angles counts as zero: r is then an eigenvector of Â with eigenvalue 0 (the network
/// sees only angle differences, as with zero converter current at the operating point).
pub const RIGID_MODE_TOL: f64 = 1e-6;

/// The centre-of-inertia angle weight added to Q̄ for a rigid rotation that Q̄ does not
/// see, as a multiple of `q_speed` (1/rad² per s²/rad²).
pub const COI_ANGLE_WEIGHT_PER_Q_SPEED: f64 = 1e-3;

/// ‖Â·r‖∞ / ‖Â‖∞ for the rigid rotation r of all machine angles (0 when the common
/// rotation of the angles leaves the model unchanged).
pub fn rigid_rotation_residual(a: &DMatrix<f64>) -> f64 {
    let ng = a.nrows() / 2;
    let r = DVector::from_fn(a.nrows(), |i, _| if i < ng { 1.0 } else { 0.0 });
    let a_norm = a.abs().column_sum().max();
    if a_norm > 0.0 {
        (a * r).amax() / a_norm
    } else {
        0.0
    }
}

/// Q̄ (NX × NX, diagonal blocks q_angle·I on the angles in 1/rad², q_speed·I on the speeds
/// in s²/rad²) and the centre-of-inertia weight added to it, if any.
///
/// With a `power_flow` operating point and zero scheduled transfer on every link the
/// converter currents at the operating point are zero, so the rigid rotation of all
/// machine angles is an eigenvector of Â at 0 (discrete: at 1). With `q_angle = 0` (the
/// default) Q̄ does not see it and the DARE has no stabilising solution. When the rigid
/// rotation is such an eigenvector ([`rigid_rotation_residual`] ≤ [`RIGID_MODE_TOL`]) and
/// Q̄ does not weight angles, the weight w·c cᵀ on the centre-of-inertia angle
/// θ_coi = cᵀθ, c_i = M_i / ΣM, is added to the angle block, with
/// w = [`COI_ANGLE_WEIGHT_PER_Q_SPEED`] · q_speed (`docs/design.md`, rigid mode).
pub fn state_weight(
    grid: &Grid,
    op: &OperatingPoint,
    continuous: &ContinuousModel,
) -> (DMatrix<f64>, Option<f64>) {
    let spec = &grid.controller;
    let nx = continuous.a.nrows();
    let ng = nx / 2;
    let mut q = DMatrix::from_diagonal(&DVector::from_fn(nx, |i, _| {
        if i < ng { spec.q_angle } else { spec.q_speed }
    }));
    if spec.q_angle != 0.0 || rigid_rotation_residual(&continuous.a) > RIGID_MODE_TOL {
        return (q, None);
    }
    let m = &op.plant.inertia_pu_s2;
    let total: f64 = m.iter().sum();
    let w = COI_ANGLE_WEIGHT_PER_Q_SPEED * spec.q_speed;
    if total <= 0.0 || !total.is_finite() || m.len() != ng || w <= 0.0 {
        return (q, None);
    }
    for i in 0..ng {
        for j in 0..ng {
            q[(i, j)] += w * (m[i] / total) * (m[j] / total);
        }
    }
    (q, Some(w))
}

/// Largest estimated design work [`design_work`] accepted: about 30 s of the exact-penalty
/// and iteration-cap stages on one core of the reference machine (measured: N = 30 with
/// 300 samples, 1.6e9, 28 s; N = 50 with 60 samples, 1.5e9, 26 s; N = 10 with 300
/// samples, 6e7, 2 s).
pub const MAX_DESIGN_WORK: f64 = 1.6e9;

/// The estimated work of the sampled stages (exact penalty and iteration cap), which
/// dominate the generator's time: `region_samples · NZ² · (NZ + NC)`, one dense QP solve
/// per sampled state.
pub fn design_work(region_samples: usize, nz: usize, nc: usize) -> f64 {
    region_samples as f64 * (nz as f64).powi(2) * (nz + nc) as f64
}

fn check_size(problem: &MpcProblem, region_samples: usize) -> Result<(), GenError> {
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
    let work = design_work(region_samples, nz, nc);
    if work > MAX_DESIGN_WORK {
        return Err(GenError::invalid(
            "controller.solver",
            "region_samples",
            region_samples,
            format!(
                "the design would take too long: region_samples · NZ² · (NZ + NC) = {work:.2e} (NZ = {nz}, NC = {nc}, horizon N = {}) exceeds the limit {MAX_DESIGN_WORK:e} (about 30 s); use fewer `region_samples`, a shorter `horizon` or fewer polygon facets",
                problem.horizon
            ),
        ));
    }
    Ok(())
}

/// Tolerance of the offline clarabel solves.
pub const OFFLINE_TOL: f64 = 1e-10;

/// The largest cond(H) of the condensed Hessian that the generator accepts.
///
/// The embedded solver (`mpc-core/src/qp.rs`) works in the space u = Rz, H = RᵀR, so
/// rounding in its constraint values grows with cond(H). On the Maros–Meszaros problems
/// with n ≤ 100 regularised to cond(H) = 1e6 … 1e12 (`tests/tests/maros_meszaros.rs`),
/// every problem the suite solves is `Solved` (verified feasible, objective correct) up to
/// 1e7; at 1e8 about half end `NumericalError` or `MaxIterations` instead (honest, but
/// no solution). The former limit 1e10 was not reliable; the shipped grid has 4.7e5.
pub const MAX_HESSIAN_CONDITION: f64 = 1e7;

/// For each soft family: solve the problem with that family made hard over the sampled
/// region (`region_samples` states, [`sample_region`]), take the largest sum of its
/// multipliers ([`crate::penalty`], with `solver`), and choose (or check) ρ above it.
/// `problem` is the MPC problem with placeholder penalties.
pub fn choose_penalties(
    grid: &Grid,
    problem: &MpcProblem,
    solver: PenaltySolver,
    progress: Progress,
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
        let stage = format!("exact penalty of {}", fam.name);
        let sums = crate::penalty::family_multiplier_sums(&qp, fi, &samples, solver, &|d, t| {
            progress(&stage, d, t)
        })?;
        let feasible = sums.iter().flatten().count();
        let max_sum = sums.iter().flatten().fold(0.0_f64, |m, s| m.max(*s));
        let region = spec.solver.region_speed_rad_s;
        let needed = (crate::grid::limits::MIN_FEASIBLE_FRACTION * samples.len() as f64).ceil();
        if (feasible as f64) < needed {
            return Err(GenError::invalid(
                "controller.solver",
                "region_speed_rad_s",
                crate::grid::show_value(region),
                format!(
                    "the exact penalty of {} cannot be established: the hard problem is feasible at only {feasible} of {} sampled states (at least {needed} needed); choose a smaller region (`region_speed_rad_s`, or `angle_max_rad` for the angles) the controller must handle",
                    fam.name,
                    samples.len()
                ),
            ));
        }
        // Multipliers this small are solver noise: the region never reaches the bound.
        if PENALTY_MARGIN * max_sum < PENALTY_FLOOR {
            return Err(GenError::invalid(
                "controller.solver",
                "region_speed_rad_s",
                crate::grid::show_value(region),
                format!(
                    "the exact penalty of {} cannot be established: no sampled state makes the bound active (largest multiplier sum {max_sum:e} over {feasible} feasible samples); enlarge the region (`region_speed_rad_s`) to the states the controller must handle",
                    fam.name
                ),
            ));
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
