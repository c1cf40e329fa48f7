//! `grid.json` text → generated controller text: the stages in order, and the summary.
//!
//! Pure and deterministic: no I/O, no clock, no hash-map order. The CLI and the freshness
//! test call [`generate`] with the same options and compare bytes.

use nalgebra::DMatrix;

use crate::cap::{self, IterationCap};
use crate::cost;
use crate::design::{self, Design};
use crate::emit::{self, EmitInput, Item};
use crate::error::GenError;
use crate::estimator::EstimatorDesign;
use crate::explicit::{ExplicitError, ExplicitLaw};
use crate::grid::{Grid, Scalar};
use crate::mpc::NO_BOUND;

/// Options of one generation.
#[derive(Clone, Debug, PartialEq)]
pub struct Options {
    /// Scalar type of the emitted controller.
    pub scalar: Scalar,
    /// The input's name as it should appear in the preamble (relative, e.g. `grid.json`).
    pub source_name: String,
    /// The command that regenerates the file, for the preamble.
    pub command: String,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            scalar: Scalar::F64,
            source_name: "grid.json".into(),
            command: "cargo run -p generator -- grid.json".into(),
        }
    }
}

/// Largest plausible speed deviation, as a fraction of ω_s (0.1 pu).
pub const SPEED_PLAUSIBLE_PU: f64 = 0.1;
/// Largest accepted angle deviation |θ − θ_ss| of a measurement, rad, before the embedded
/// controller reduces it by whole turns (`generated::mpc::unwrap_angles`): any angle is
/// physical modulo 2π; the bound only keeps f32 resolving it (ulp(10⁴) ≈ 10⁻³ rad).
pub const ANGLE_PLAUSIBLE_RAD: f64 = 1.0e4;

/// The design and its iteration cap: everything but the text.
#[derive(Clone, Debug)]
pub struct Designed {
    /// Every stage's output.
    pub design: Design,
    /// The iteration cap and its evidence.
    pub cap: IterationCap,
    /// The PMU state estimator ([`crate::estimator`]).
    pub estimator: EstimatorDesign,
    /// The explicit law (`controller.law = "explicit"` or [`with_explicit`]), or why the
    /// online law is kept; `None` for the online law.
    pub explicit: Option<Result<ExplicitLaw, ExplicitError>>,
}

/// Enumerate the explicit law of a design (the limits of `controller.explicit`).
pub fn with_explicit(mut designed: Designed) -> Designed {
    let d = &designed.design;
    let spec = &d.grid.controller;
    let half_width = crate::explicit::design_box(
        d.qp.nx,
        spec.constraints.angle_max_rad,
        spec.solver.region_speed_rad_s,
    );
    designed.explicit = Some(crate::explicit::enumerate(
        &d.qp,
        half_width,
        &spec.explicit.limits(),
        spec.explicit.coverage_samples,
        8,
    ));
    designed
}

/// One emitted module.
#[derive(Clone, Debug)]
pub struct Generated {
    /// The module text.
    pub text: String,
    /// What the emitter printed, as data (for the bit round-trip test).
    pub emitted: EmitInput,
}

impl Generated {
    /// Bytes of the constants that the controller's `step` links (flash).
    pub fn constant_bytes(&self) -> usize {
        let per = match self.emitted.scalar {
            Scalar::F64 => 8,
            Scalar::F32 => 4,
        };
        self.emitted
            .items
            .iter()
            .filter(|i| USED_ONLINE.contains(&i.name.as_str()))
            .map(|i| i.values.len() * per)
            .sum()
    }
}

/// Bytes of the `Controller` state (RAM) for this design and scalar: the sum of its
/// fields rounded up to the largest alignment (Rust packs fields by decreasing alignment).
/// Checked against `size_of` of the shipped controllers by a test.
pub fn state_bytes(designed: &Designed, scalar: Scalar) -> usize {
    let t = match scalar {
        Scalar::F64 => 8,
        Scalar::F32 => 4,
    };
    let us = std::mem::size_of::<usize>();
    let qp = &designed.design.qp;
    let (nz, nc, nx, nu) = (qp.nz, qp.nc(), qp.nx, qp.nu);
    let np = designed.design.discrete.a_pow.len();
    let round = |bytes: usize, align: usize| bytes.div_ceil(align) * align;
    let align = t.max(us);
    let workspace = round(us + nz * us + 3 * nz + nc + nz * nz * t + 9 * nz * t, align);
    let controller = workspace + nx * t + 1 + np * nu * t + nz * t + us + 4 + 2 * us + 4;
    round(controller, align)
}

/// The emitted arrays that `step` reads (the others are for review and tests).
pub const USED_ONLINE: [&str; 40] = [
    "X_SS",
    "U_SS",
    "U_MIN",
    "U_MAX",
    "DU_LOWER",
    "DU_UPPER",
    "A_DISCRETE",
    "B_DISCRETE",
    "DELAY_A_POW",
    "DELAY_A_POW_B",
    "DELAY_FRAC_A",
    "DELAY_FRAC_B",
    "LINEAR_TERM_FROM_STATE",
    "LINEAR_TERM_CONSTANT",
    "CONSTRAINT_BOUND",
    "CONSTRAINT_FROM_STATE",
    "Z_LOWER",
    "Z_UPPER",
    "HESSIAN_CHOL_INV",
    "CONSTRAINT_MATRIX_SCALED",
    "CONSTRAINT_GRAM",
    "FAST_GAIN",
    "FAST_OFFSET",
    "FAST_ROW_MARGIN_GAIN",
    "FAST_ROW_MARGIN_OFFSET",
    "FAST_DUAL_GAIN",
    "FAST_DUAL_OFFSET",
    "SETUP_V_GAIN",
    "SETUP_V_OFFSET",
    "SETUP_BOUND_GAIN",
    "SETUP_BOUND_OFFSET",
    "SETUP_ROW_GAIN",
    "SETUP_ROW_OFFSET",
    "SETUP_BOUND_WEIGHT",
    "SETUP_ROW_WEIGHT",
    "SETUP_BOUND_NORM",
    "SETUP_ROW_NORM",
    "SETUP_V_ABS_COLSUM",
    "HESSIAN",
    "CONSTRAINT_MATRIX",
];

/// The solver tolerances (primal, dual, zero pivot) emitted for a scalar type: those of
/// `qp::Settings::new()` for that type.
pub fn solver_tolerances(scalar: Scalar) -> (f64, f64, f64) {
    match scalar {
        Scalar::F64 => {
            let s = crate::qp::Settings::<f64>::new();
            (s.primal_tol, s.dual_tol, s.zero_tol)
        }
        Scalar::F32 => {
            let s = crate::qp::Settings::<f32>::new();
            (
                f64::from(s.primal_tol),
                f64::from(s.dual_tol),
                f64::from(s.zero_tol),
            )
        }
    }
}

/// The box limit (35) in pu, or NO_BOUND when the box is off.
pub fn box_limit_pu(d: &Design) -> f64 {
    d.grid
        .controller
        .constraints
        .current_box_pu
        .unwrap_or(NO_BOUND)
}

fn first_rows(m: &DMatrix<f64>, rows: usize) -> DMatrix<f64> {
    m.rows(0, rows.min(m.nrows())).into_owned()
}

/// Run every stage on `grid_text` up to the iteration cap.
pub fn design(grid_text: &str) -> Result<Designed, GenError> {
    design_with_progress(grid_text, &design::no_progress)
}

/// [`design`], reporting the progress of the sampled stages (exact penalty, iteration cap).
pub fn design_with_progress(
    grid_text: &str,
    progress: design::Progress,
) -> Result<Designed, GenError> {
    let grid = Grid::from_json(grid_text)?;
    let d = design::design_with_progress(grid, progress)?;
    let estimator = crate::estimator::design(&d)?;
    let cap = cap::certify(
        &d,
        cap::certificate_size(&d),
        d.grid.controller.solver.max_iterations,
        &|done, total| progress("iteration cap (host solves)", done, total),
    )?;
    let solver = &d.grid.controller.solver;
    if let Some(fraction) = solver.budget_fraction
        && let Some(w) = cost::worst_case(
            &cap,
            d.qp.nz,
            d.qp.nc(),
            d.discrete.dt_s,
            solver.cpu_hz,
            fraction,
        )
        && w.time_s > w.budget_s
    {
        return Err(cost::over_budget(&w, d.qp.horizon, fraction));
    }
    let explicit = d.grid.controller.law == crate::grid::LawKind::Explicit;
    let designed = Designed {
        design: d,
        cap,
        estimator,
        explicit: None,
    };
    Ok(if explicit {
        with_explicit(designed)
    } else {
        designed
    })
}

/// Emit the controller module of a design for `options.scalar`.
pub fn emit(
    designed: &Designed,
    grid_text: &str,
    options: &Options,
) -> Result<Generated, GenError> {
    let law = crate::fast_law::fast_law(&designed.design.qp)?;
    let mut emitted = emit_input(&designed.design, &designed.cap, grid_text, options);
    crate::fast_law::add_items(&mut emitted, &law);
    let maps = crate::setup_maps::setup_maps(&designed.design.qp, options.scalar);
    crate::setup_maps::add_items(&mut emitted, &maps);
    crate::gram::add_gram(
        &mut emitted,
        &designed.design.qp.r_inv,
        &designed.design.qp.m,
    );
    add_estimator(
        &mut emitted,
        &designed.estimator,
        designed.design.discrete.dt_s,
    );
    emitted.explicit = match &designed.explicit {
        Some(Ok(law)) => Some(crate::explicit_emit::ExplicitTables::new(law)),
        _ => None,
    };
    let text = emit::emit(&emitted)?;
    Ok(Generated { text, emitted })
}

/// Design and emit in one call.
pub fn generate(grid_text: &str, options: &Options) -> Result<Generated, GenError> {
    emit(&design(grid_text)?, grid_text, options)
}

fn emit_input(d: &Design, cap: &IterationCap, grid_text: &str, options: &Options) -> EmitInput {
    let qp = &d.qp;
    let disc = &d.discrete;
    let (nx, nu) = (qp.nx, qp.nu);
    let np = disc.a_pow.len();
    let limit = box_limit_pu(d);
    let u_min = nalgebra::DVector::from_element(nu, -limit);
    let u_max = nalgebra::DVector::from_element(nu, limit);
    let clamp_nb = |v: nalgebra::DVector<f64>| v.map(|x| x.clamp(-NO_BOUND, NO_BOUND));
    let stage = |s: &str| format!(" Stage: {s}.");
    let method = match disc.method {
        crate::grid::Discretisation::Zoh => "zero-order hold (matrix exponential)",
        crate::grid::Discretisation::Euler => "Euler forward (A = I + ÂT, B = B̂T)",
    };
    let mut a_pow_b = disc.a_pow_b.clone();
    // NP entries: A^j B for j = 0 … NP−1 (the last one is never needed beyond d_max + c − 1).
    if let Some(last) = disc.a_pow.last() {
        a_pow_b.push(last * &disc.b);
    }
    let items = vec![
        Item::vector(
            "X_SS",
            &format!(
                " x_ss (NX): the operating point, rad and rad/s.{}",
                stage("operating_point.rs")
            ),
            "NX",
            &d.op.x_ss,
        ),
        Item::vector(
            "U_SS",
            &format!(
                " u_ss (NU): the steady-state converter currents (Re…, Im…), pu.{}",
                stage("operating_point.rs")
            ),
            "NU",
            &d.op.u_ss,
        ),
        Item::vector(
            "U_MIN",
            &format!(
                " Lower bound of the command u (NU), pu: u_ss + DU_LOWER (box (35)); ±1e20 means none.{}",
                stage("constraints.rs")
            ),
            "NU",
            &clamp_nb(u_min),
        ),
        Item::vector(
            "U_MAX",
            &format!(
                " Upper bound of the command u (NU), pu: u_ss + DU_UPPER.{}",
                stage("constraints.rs")
            ),
            "NU",
            &clamp_nb(u_max),
        ),
        Item::vector(
            "DU_LOWER",
            &format!(
                " Lower bound of ũ = u − u_ss (NU), pu.{}",
                stage("constraints.rs")
            ),
            "NU",
            &d.problem.u_lower,
        ),
        Item::vector(
            "DU_UPPER",
            &format!(" Upper bound of ũ (NU), pu.{}", stage("constraints.rs")),
            "NU",
            &d.problem.u_upper,
        ),
        Item::matrix(
            "A_DISCRETE",
            &format!(
                " A (NX × NX): x̃_(k+1) = A x̃_k + B ũ_k, by {method}, T = DT_S.{}",
                stage("discretise.rs")
            ),
            "NX",
            "NX",
            &disc.a,
        ),
        Item::matrix(
            "B_DISCRETE",
            &format!(
                " B (NX × NU): rad/pu (angle rows), rad/(s·pu) (speed rows).{}",
                stage("discretise.rs")
            ),
            "NX",
            "NU",
            &disc.b,
        ),
        Item::matrix(
            "Q_WEIGHT",
            &format!(
                " Q̄ (NX × NX): stage state weight (not used online).{}",
                stage("constraints.rs")
            ),
            "NX",
            "NX",
            &d.problem.q,
        ),
        Item::matrix(
            "R_WEIGHT",
            &format!(
                " R̄ (NU × NU): stage input weight (not used online).{}",
                stage("constraints.rs")
            ),
            "NU",
            "NU",
            &d.problem.r,
        ),
        Item::matrix(
            "TERMINAL_WEIGHT",
            &format!(
                " P̄ (NX × NX): DARE solution, the LQR terminal weight (not used online).{}",
                stage("lqr.rs")
            ),
            "NX",
            "NX",
            &d.terminal.p,
        ),
        Item::matrix(
            "LQR_GAIN",
            &format!(
                " K (NU × NX): the LQR law ũ = −K x̃ of the terminal weight (not used online).{}",
                stage("lqr.rs")
            ),
            "NU",
            "NX",
            &d.terminal.k,
        ),
        Item::stack(
            "DELAY_A_POW",
            &format!(
                " A^j (NP × NX × NX), j = 0 … NP−1: whole-sample delay compensation.{}",
                stage("discretise.rs")
            ),
            "NP",
            "NX",
            "NX",
            &disc.a_pow,
        ),
        Item::stack(
            "DELAY_A_POW_B",
            &format!(
                " A^j B (NP × NX × NU), j = 0 … NP−1: input-to-state terms of the delay compensation.{}",
                stage("discretise.rs")
            ),
            "NP",
            "NX",
            "NU",
            &a_pow_b,
        ),
        Item::stack(
            "DELAY_FRAC_A",
            &format!(
                " Φ_q (NS × NX × NX) = e^(Â·qT/NS): the fractional part of a measurement's age.{}",
                stage("discretise.rs")
            ),
            "NS",
            "NX",
            "NX",
            &disc.frac_a,
        ),
        Item::stack(
            "DELAY_FRAC_B",
            &format!(
                " Γ_q (NS × NX × NU) = ∫₀^(qT/NS) e^(Âs) ds B̂.{}",
                stage("discretise.rs")
            ),
            "NS",
            "NX",
            "NU",
            &disc.frac_b,
        ),
        Item::matrix(
            "HESSIAN",
            &format!(
                " H (NZ × NZ) = blkdiag(2(ΓᵀQ̄Γ + R̄), 2γ): symmetric positive definite (the solver uses its factor; `step` evaluates the objective with it only when the iteration cap is reached).{}",
                stage("condense.rs")
            ),
            "NZ",
            "NZ",
            &qp.h,
        ),
        Item::matrix(
            "LINEAR_TERM_FROM_STATE",
            &format!(
                " F (NZ × NX): f = F p + f₀, p = x̃ at the time the command acts.{}",
                stage("condense.rs")
            ),
            "NZ",
            "NX",
            &qp.f,
        ),
        Item::vector(
            "LINEAR_TERM_CONSTANT",
            &format!(
                " f₀ (NZ): the exact-penalty weights ρ on the slacks, 0 elsewhere.{}",
                stage("condense.rs")
            ),
            "NZ",
            &qp.f0,
        ),
        Item::matrix(
            "CONSTRAINT_MATRIX",
            &format!(
                " G (NC × NZ): constraint rows, N_EQ equalities first (the solver uses M; `step` uses G only when the iteration cap is reached, for the slacks).{}",
                stage("condense.rs")
            ),
            "NC",
            "NZ",
            &qp.g,
        ),
        Item::vector(
            "CONSTRAINT_BOUND",
            &format!(" w₀ (NC): G z ≤ w₀ + S p.{}", stage("condense.rs")),
            "NC",
            &qp.w0,
        ),
        Item::matrix(
            "CONSTRAINT_FROM_STATE",
            &format!(" S (NC × NX).{}", stage("condense.rs")),
            "NC",
            "NX",
            &qp.s,
        ),
        Item::vector(
            "Z_LOWER",
            &format!(
                " z_lo (NZ): ũ box, then slack ≥ 0; −1e20 means none.{}",
                stage("condense.rs")
            ),
            "NZ",
            &qp.z_lower,
        ),
        Item::vector(
            "Z_UPPER",
            &format!(" z_hi (NZ); 1e20 means none.{}", stage("condense.rs")),
            "NZ",
            &qp.z_upper,
        ),
        Item::matrix(
            "HESSIAN_CHOL_INV",
            &format!(
                " R⁻¹ (NZ × NZ, upper triangular), H = RᵀR.{}",
                stage("condense.rs")
            ),
            "NZ",
            "NZ",
            &qp.r_inv,
        ),
        Item::matrix(
            "CONSTRAINT_MATRIX_SCALED",
            &format!(
                " M = G R⁻¹ (NC × NZ): the rows in the solver's transformed space.{}",
                stage("condense.rs")
            ),
            "NC",
            "NZ",
            &qp.m,
        ),
        Item::matrix(
            "GAIN_UNCONSTRAINED",
            &format!(
                " K_unc (NU × NX): ũ₀ = K_unc p when no constraint is active (not used online; for tests and review).{}",
                stage("condense.rs")
            ),
            "NU",
            "NX",
            &first_rows(&qp.gain_unconstrained, nu),
        ),
    ];
    let spec = &d.grid.controller;
    let (tp, td, tz) = solver_tolerances(options.scalar);
    EmitInput {
        command: options.command.clone(),
        source_name: options.source_name.clone(),
        source_hash: emit::fnv1a64(grid_text.as_bytes()),
        case_name: d.grid.name.clone(),
        scalar: options.scalar,
        preamble_notes: {
            let mut notes = cap::preamble_notes(cap);
            let solver = &spec.solver;
            if let Some(w) = cost::worst_case(
                cap,
                qp.nz,
                qp.nc(),
                disc.dt_s,
                solver.cpu_hz,
                solver.budget_fraction.unwrap_or(1.0),
            ) {
                notes.push(format!("{}.", w.summary(solver.cpu_hz)));
            }
            notes
        },
        items,
        dims: vec![
            ("NG".into(), nx / 2, " NG: machines.".into()),
            ("NX".into(), nx, " NX = 2·NG: states (θ then θ̇ per machine).".into()),
            ("NH".into(), nu / 2, " NH: converter ends (2 per link).".into()),
            ("NU".into(), nu, " NU = 2·NH: inputs (Re I_h then Im I_h per converter end).".into()),
            ("N_HORIZON".into(), qp.horizon, " N: prediction horizon, samples.".into()),
            ("N_SLACK".into(), qp.n_slack, " Slack variables (one per soft constraint family).".into()),
            ("NZ".into(), qp.nz, " NZ = N·NU + N_SLACK: decision variables.".into()),
            ("NC".into(), qp.nc(), " NC: general constraint rows of G.".into()),
            ("N_EQ".into(), qp.n_eq, " Leading equality rows of G.".into()),
            ("MIRROR_PAIRS".into(), qp.mirror.pairs, " P: the last P rows of G mirror the P before them (`qp::Mirror`): g_{NC−P+k} = −g_{NC−2P+k} + MIRROR_COEF·e_{MIRROR_VAR}.".into()),
            ("MIRROR_VAR".into(), qp.mirror.var, " j: the variable of the mirrored pairs' shared term (their slack; 0 without pairs).".into()),
            ("MAX_DELAY_SAMPLES".into(), disc.max_delay_samples, " d_max: oldest measurement compensated, samples.".into()),
            ("CONTROL_DELAY_SAMPLES".into(), disc.control_delay_samples, " c: control-signal delay, samples.".into()),
            ("NP".into(), np, " NP = d_max + c + 1: delay-table entries and input-record length.".into()),
            ("NS".into(), disc.subsample_steps, " NS: sub-sample steps per sample for fractional ages.".into()),
        ],
        dim_checks: vec![
            ("NX".into(), "2 * NG".into()),
            ("NU".into(), "2 * NH".into()),
            ("NZ".into(), "N_HORIZON * NU + N_SLACK".into()),
            ("NP".into(), "MAX_DELAY_SAMPLES + CONTROL_DELAY_SAMPLES + 1".into()),
        ],
        scalars: vec![
            ("DT_S".into(), disc.dt_s, " T: sample time, s.".into()),
            ("MIRROR_COEF".into(), qp.mirror.coef, " κ: the shared variable's coefficient in g_{NC−P+k} + g_{NC−2P+k} (`qp::Mirror`).".into()),
            ("ANGLE_PLAUSIBLE_RAD".into(), ANGLE_PLAUSIBLE_RAD, " Largest accepted |θ − θ_ss| of a measurement, rad, before the reduction by whole turns (f32 resolves 1e-3 rad there).".into()),
            ("SPEED_PLAUSIBLE_RAD_S".into(), SPEED_PLAUSIBLE_PU * d.grid.omega_s(), " Largest plausible |θ̇| of a measurement, rad/s (0.1 pu of ω_s).".into()),
        ],
        counts: vec![
            ("MAX_LOST_SAMPLES".into(), spec.delay.max_lost_samples as u32, " K: samples without a usable measurement (or QP) before the command falls back to u_ss.".into()),
            ("MAX_ITERATIONS".into(), cap.cap, cap::cap_doc(cap)),
        ],
        solver_tolerances: (tp, td, tz, NO_BOUND),
        index_arrays: Vec::new(),
        explicit: None,
    }
}

/// Append the estimator's constants ([`crate::estimator`]) to the emitted module.
fn add_estimator(e: &mut EmitInput, est: &EstimatorDesign, dt_s: f64) {
    let stage = " Stage: estimator.rs.";
    let n_pmu = est.n_pmu();
    e.dims.push((
        "N_PMU".into(),
        n_pmu,
        " N_PMU: phasor measurement units the estimator reads.".into(),
    ));
    e.dims.push((
        "NY".into(),
        2 * n_pmu,
        " NY = 2·N_PMU: measurement rows (two per PMU).".into(),
    ));
    e.dims.push((
        "N_SLOTS".into(),
        est.pdc_wait_samples + 2,
        " N_SLOTS = PDC_WAIT_SAMPLES + 2: time-stamp slots (and input record) of the estimator."
            .into(),
    ));
    e.dim_checks.push(("NY".into(), "2 * N_PMU".into()));
    e.counts.push((
        "DT_US".into(),
        (dt_s * 1e6).round() as u32,
        " T in µs: the grid of the PMU time stamps the estimator accepts.".into(),
    ));
    e.counts.push((
        "PDC_WAIT_SAMPLES".into(),
        est.pdc_wait_samples as u32,
        " Samples a time stamp waits for missing frames before the estimator uses the ones it has."
            .into(),
    ));
    e.scalars.push((
        "NOMINAL_FREQUENCY_HZ".into(),
        est.nominal_frequency_hz,
        " f₀, Hz.".into(),
    ));
    e.scalars.push((
        "EMF_TOLERANCE".into(),
        est.emf_tolerance,
        " Largest relative deviation of |E'| = |V + (Ra + jX'd) I| from the model's |E| in a plausible machine frame.".into(),
    ));
    e.scalars.push((
        "VOLTAGE_PLAUSIBLE_PU".into(),
        crate::estimator::VOLTAGE_PLAUSIBLE_PU,
        " Largest plausible |V| of a frame, pu.".into(),
    ));
    e.scalars.push((
        "CURRENT_PLAUSIBLE_PU".into(),
        crate::estimator::CURRENT_PLAUSIBLE_PU,
        " Largest plausible |I| of a frame, pu on the system base.".into(),
    ));
    e.scalars.push((
        "FREQUENCY_PLAUSIBLE_HZ".into(),
        crate::estimator::FREQUENCY_PLAUSIBLE_PU * est.nominal_frequency_hz,
        " Largest plausible |f − f₀| of a frame, Hz (0.1 pu).".into(),
    ));
    e.index_arrays.push((
        "PMU_TARGET".into(),
        "N_PMU".into(),
        est.targets(),
        " What each PMU watches: g < NG for machine g (terminal bus), NG + m for converter end m. Stage: estimator.rs.".into(),
    ));
    e.items.extend([
        Item::matrix(
            "ESTIMATOR_C",
            &format!(" C (NY × NX): measurement rows, (θ̃_i, θ̃̇_i) for a machine PMU, (Re, Im) of j·M_h1·V_g,ss (pu/rad) for a converter PMU.{stage}"),
            "NY",
            "NX",
            &est.c,
        ),
        Item::matrix(
            "ESTIMATOR_GAIN",
            &format!(" K (NX × NY): steady-state Kalman gain P Cᵀ (C P Cᵀ + R)⁻¹, P from the DARE of the dual problem.{stage}"),
            "NX",
            "NY",
            &est.gain,
        ),
        Item::vector(
            "ESTIMATOR_NOISE_STD",
            &format!(" Noise standard deviation of each measurement row (NY): rad, rad/s, pu (not used online).{stage}"),
            "NY",
            &est.noise_std,
        ),
        Item::vector(
            "MACHINE_R_PU",
            &format!(" Ra per machine (NG), pu on the system base.{stage}"),
            "NG",
            &est.machine_r_pu,
        ),
        Item::vector(
            "MACHINE_X_PU",
            &format!(" X'd per machine (NG), pu on the system base.{stage}"),
            "NG",
            &est.machine_x_pu,
        ),
        Item::vector(
            "EMF_MAGNITUDE_PU",
            &format!(" |E| per machine (NG), pu.{stage}"),
            "NG",
            &est.emf_pu,
        ),
        Item::matrix(
            "CONVERTER_MH2_RE",
            &format!(" Re M_h2 (NH × NH), pu: V_h = M_h1 V_g + M_h2 I_h.{stage}"),
            "NH",
            "NH",
            &est.mh2_re,
        ),
        Item::matrix(
            "CONVERTER_MH2_IM",
            &format!(" Im M_h2 (NH × NH), pu.{stage}"),
            "NH",
            "NH",
            &est.mh2_im,
        ),
        Item::vector(
            "CONVERTER_R_SS_RE",
            &format!(" Re r_ss = Re(M_h1 V_g,ss) (NH), pu.{stage}"),
            "NH",
            &est.r_ss_re,
        ),
        Item::vector(
            "CONVERTER_R_SS_IM",
            &format!(" Im r_ss (NH), pu.{stage}"),
            "NH",
            &est.r_ss_im,
        ),
    ]);
}
