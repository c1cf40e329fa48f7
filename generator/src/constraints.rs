//! Stage 6: the controller design checks and the constraint families (paper (9)–(12), (35)–(36)).
//!
//! In: the grid's `controller` section, the operating point and the discrete model.
//! Out: [`MpcProblem`] with the input box and the selected constraint families, each
//! linearised about the operating point:
//! - (35) box |Re I_h|, |Im I_h| ≤ limit: simple bounds on ũ;
//! - (36) |θ_i − θ_ss,i| ≤ δ_max at stages 1 … N: soft, one shared slack;
//! - (10) |I_h| ≤ I_AC,max: inscribed polygon (hard, on ũ only), stages 0 … N−1;
//! - (11) |V_h + Z I_h| ≤ U_DC, with V_h from (25) and V_g,i ≈ V_g,ss,i (1 + j θ̃_i):
//!   inscribed polygon, soft (it depends on the state), stages 0 … N−1;
//! - (9) DC power balance: per link, the linearised sum of the two ends' AC powers is held
//!   at its operating-point value (−the link losses), an equality, one row per link and
//!   stage 0 … N−1 ([`crate::dc::balance_rows`]);
//! - (12) the DC current limit is not in the QP: the plant saturates it.

use nalgebra::{DMatrix, DVector};

use crate::discretise::DiscreteModel;
use crate::error::GenError;
use crate::grid::{ControllerSpec, Grid};
use crate::mpc::{ConstraintFamily, FamilyKind, MpcProblem};
use crate::network::C64;
use crate::operating_point::OperatingPoint;

/// Largest horizon accepted.
pub const MAX_HORIZON: usize = 200;
/// Largest number of stored solver constants (NZ² + NC·NZ) accepted, so the generated
/// arrays stay within a few MB of flash in f64.
pub const MAX_SOLVER_ENTRIES: usize = 1_000_000;
/// Fewest polygon facets accepted (a triangle is the smallest bounded polygon).
pub const MIN_FACETS: usize = 3;
/// Most polygon facets accepted.
pub const MAX_FACETS: usize = 64;
/// Quadratic slack weight γ relative to ρ: keeps H positive definite without changing the
/// exact-penalty property (the gradient of γs² vanishes at s = 0).
pub const SLACK_QUADRATIC_RATIO: f64 = 1.0;

const EL: &str = "controller";

/// Check the ranges of the controller section (sample time, horizon, weights, delays,
/// solver options, facets, bounds, penalties) that do not depend on the model; the
/// documented limits are in [`crate::grid::limits`]. `omega_s`: ω_s = 2π f, rad/s (the
/// sampled speed region is at most 0.1 pu of it). Called by [`Grid::validate`].
pub fn validate_spec(spec: &ControllerSpec, omega_s: f64) -> Result<(), GenError> {
    use crate::grid::{in_range, limits, show_value};
    let range = |el: &str, field: &'static str, v: f64, lo: f64, hi: f64, why: &str| {
        in_range(el, field, v, (lo, hi), &format!("({why})"))
    };
    let count = |el: &str, field: &'static str, v: usize, lo: usize, hi: usize, why: &str| {
        if (lo..=hi).contains(&v) {
            Ok(())
        } else {
            Err(GenError::invalid(
                el,
                field,
                v,
                format!("{why} must be between {lo} and {hi}"),
            ))
        }
    };
    let (lo, hi) = limits::DT_S;
    range(
        EL,
        "dt_s",
        spec.dt_s,
        lo,
        hi,
        "s: the sample time must be positive",
    )?;
    count(
        EL,
        "horizon",
        spec.horizon,
        1,
        MAX_HORIZON,
        "the horizon (samples)",
    )?;
    let (w_lo, w_hi) = limits::WEIGHT;
    range(
        EL,
        "r_input",
        spec.r_input,
        w_lo,
        w_hi,
        "R̄ = r·I must be positive definite, r > 0",
    )?;
    for (field, v) in [("q_angle", spec.q_angle), ("q_speed", spec.q_speed)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(GenError::invalid(
                EL,
                field,
                show_value(v),
                "Q̄ must be positive semidefinite (≥ 0)",
            ));
        }
        if v != 0.0 {
            range(
                EL,
                field,
                v,
                w_lo,
                w_hi,
                "a state weight is 0 or well scaled",
            )?;
        }
    }
    let d = &spec.delay;
    if d.max_measurement_delay_samples >= spec.horizon {
        return Err(GenError::invalid(
            "controller.delay",
            "max_measurement_delay_samples",
            d.max_measurement_delay_samples,
            format!(
                "d_max must be smaller than the horizon N = {}",
                spec.horizon
            ),
        ));
    }
    if d.control_delay_samples >= spec.horizon {
        return Err(GenError::invalid(
            "controller.delay",
            "control_delay_samples",
            d.control_delay_samples,
            format!("must be smaller than the horizon N = {}", spec.horizon),
        ));
    }
    count(
        "controller.delay",
        "subsample_steps",
        d.subsample_steps,
        1,
        64,
        "sub-sample steps",
    )?;
    count(
        "controller.delay",
        "max_lost_samples",
        d.max_lost_samples,
        1,
        limits::MAX_LOST_SAMPLES,
        "K (samples)",
    )?;
    spec.explicit.validate()?;
    let s = &spec.solver;
    if let Some(m) = s.max_iterations {
        count(
            "controller.solver",
            "max_iterations",
            m,
            1,
            limits::MAX_ITERATIONS,
            "the iteration cap",
        )?;
    }
    let (lo, hi) = limits::REGION_SAMPLES;
    count(
        "controller.solver",
        "region_samples",
        s.region_samples,
        lo,
        hi,
        "the number of sampled states (enough to establish the exact penalty, few enough to stay fast)",
    )?;
    if let Some(n) = s.certificate_samples {
        let (lo, hi) = limits::CERTIFICATE_SAMPLES;
        count(
            "controller.solver",
            "certificate_samples",
            n,
            lo,
            hi,
            "the number of QPs of the iteration cap's sampling certificate",
        )?;
    }
    range(
        "controller.solver",
        "cpu_hz",
        s.cpu_hz,
        limits::CPU_HZ.0,
        limits::CPU_HZ.1,
        "Hz: the target CPU's clock",
    )?;
    if let Some(b) = s.budget_fraction {
        range(
            "controller.solver",
            "budget_fraction",
            b,
            limits::BUDGET_FRACTION.0,
            limits::BUDGET_FRACTION.1,
            "of T: the step's time budget",
        )?;
    }
    range(
        "controller.solver",
        "region_speed_rad_s",
        s.region_speed_rad_s,
        limits::MIN_REGION_SPEED_RAD_S,
        limits::SPEED_PLAUSIBLE_PU * omega_s,
        "rad/s: the sampled speed region must be plausible, at most 0.1 pu of ω_s",
    )?;
    let c = &spec.constraints;
    for (field, facets) in [
        ("current_polygon_facets", c.current_polygon_facets),
        ("voltage_polygon_facets", c.voltage_polygon_facets),
    ] {
        if let Some(m) = facets
            && !(MIN_FACETS..=MAX_FACETS).contains(&m)
        {
            return Err(GenError::invalid(
                "controller.constraints",
                field,
                m,
                format!("a polygon needs between {MIN_FACETS} and {MAX_FACETS} facets"),
            ));
        }
    }
    for (field, v) in [
        ("current_box_pu", c.current_box_pu),
        ("angle_max_rad", c.angle_max_rad),
        ("angle_penalty", c.angle_penalty),
        ("voltage_penalty", c.voltage_penalty),
    ] {
        if let Some(v) = v
            && !(v.is_finite() && v > 0.0)
        {
            return Err(GenError::invalid(
                "controller.constraints",
                field,
                show_value(v),
                "must be positive",
            ));
        }
    }
    if let Some(v) = c.angle_max_rad {
        let (lo, hi) = limits::ANGLE_MAX_RAD;
        range(
            "controller.constraints",
            "angle_max_rad",
            v,
            lo,
            hi,
            "rad, the angle bound",
        )?;
    }
    let (lo, hi) = limits::PENALTY;
    for (field, v) in [
        ("angle_penalty", c.angle_penalty),
        ("voltage_penalty", c.voltage_penalty),
    ] {
        if let Some(v) = v {
            range(
                "controller.constraints",
                field,
                v,
                lo,
                hi,
                "an exact-penalty weight",
            )?;
        }
    }
    Ok(())
}

/// Facet normals of an m-gon: (cos φ_j, sin φ_j), φ_j = 2πj/m, and the inscribed radius factor cos(π/m).
fn facets(m: usize) -> (Vec<(f64, f64)>, f64) {
    let tau = 2.0 * std::f64::consts::PI;
    let normals = (0..m)
        .map(|j| {
            let phi = tau * j as f64 / m as f64;
            (phi.cos(), phi.sin())
        })
        .collect();
    (normals, (std::f64::consts::PI / m as f64).cos())
}

/// Penalties of the soft families, when already known (user-given or computed).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Penalties {
    /// ρ of the angle family.
    pub angle: Option<f64>,
    /// ρ of the voltage family.
    pub voltage: Option<f64>,
}

/// Build the MPC problem. Soft families get the penalties in `penalties` (a placeholder of
/// 1.0 where `None`; the penalty stage then computes the exact-penalty bound).
pub fn build_problem(
    grid: &Grid,
    op: &OperatingPoint,
    discrete: &DiscreteModel,
    p_terminal: &DMatrix<f64>,
    penalties: Penalties,
) -> Result<MpcProblem, GenError> {
    let spec = &grid.controller;
    let nx = discrete.a.nrows();
    let nu = discrete.b.ncols();
    let ng = nx / 2;
    let nh = nu / 2;
    let n = spec.horizon;
    let c = &spec.constraints;
    let q = DMatrix::from_diagonal(&DVector::from_fn(nx, |i, _| {
        if i < ng { spec.q_angle } else { spec.q_speed }
    }));
    let r = DMatrix::identity(nu, nu) * spec.r_input;
    // (35): the box, as simple bounds on ũ.
    let big = crate::mpc::NO_BOUND;
    let (mut u_lower, mut u_upper) = (
        DVector::from_element(nu, -big),
        DVector::from_element(nu, big),
    );
    if let Some(limit) = c.current_box_pu {
        for k in 0..nu {
            let uss = op.u_ss[k];
            if uss.abs() >= limit {
                let end = k % nh.max(1);
                let part = if k < nh { "Re" } else { "Im" };
                return Err(GenError::invalid(
                    "controller.constraints",
                    "current_box_pu",
                    limit,
                    format!(
                        "the box excludes the operating point: {part} I_h of converter end {end} is {uss} pu"
                    ),
                ));
            }
            u_lower[k] = -limit - uss;
            u_upper[k] = limit - uss;
        }
    }
    let mut families = Vec::new();
    let soft = |rho: Option<f64>| {
        let rho = rho.unwrap_or(1.0);
        FamilyKind::Soft {
            penalty_linear: rho,
            penalty_quadratic: rho * SLACK_QUADRATIC_RATIO,
        }
    };
    // (36): soft angle bound on stages 1 … N.
    if let Some(delta) = c.angle_max_rad {
        let mut ex = DMatrix::zeros(2 * ng, nx);
        for i in 0..ng {
            ex[(2 * i, i)] = 1.0;
            ex[(2 * i + 1, i)] = -1.0;
        }
        families.push(ConstraintFamily {
            name: "angle (36)".into(),
            ex,
            eu: DMatrix::zeros(2 * ng, nu),
            e: DVector::from_element(2 * ng, delta),
            first_stage: 1,
            last_stage: n,
            kind: soft(penalties.angle),
        });
    }
    // (10): inscribed polygon on each converter current.
    if let Some(m) = c.current_polygon_facets {
        let (normals, inscribed) = facets(m);
        let rows = nh * m;
        let mut eu = DMatrix::zeros(rows, nu);
        let mut e = DVector::zeros(rows);
        for end in 0..nh {
            let limit = grid.hvdc.get(end / 2).map(|h| h.i_ac_max_pu).unwrap_or(0.0);
            let (ire, iim) = (op.u_ss[end], op.u_ss[nh + end]);
            if (ire * ire + iim * iim).sqrt() >= limit * inscribed {
                return Err(GenError::invalid(
                    format!("hvdc[{}]", end / 2),
                    "i_ac_max_pu",
                    limit,
                    format!(
                        "the operating-point current |I_h| = {} pu is outside the inscribed {m}-gon",
                        (ire * ire + iim * iim).sqrt()
                    ),
                ));
            }
            for (j, (cs, sn)) in normals.iter().enumerate() {
                let row = end * m + j;
                eu[(row, end)] = *cs;
                eu[(row, nh + end)] = *sn;
                e[row] = limit * inscribed - (cs * ire + sn * iim);
            }
        }
        families.push(ConstraintFamily {
            name: "current polygon (10)".into(),
            ex: DMatrix::zeros(rows, nx),
            eu,
            e,
            first_stage: 0,
            last_stage: n - 1,
            kind: FamilyKind::Hard,
        });
    }
    let plant = &op.plant;
    let vg = plant.emf(&op.x_ss);
    let ih = plant.converter_currents(&op.u_ss);
    let vh = plant.converter_voltages(&op.x_ss, &op.u_ss);
    let net = &plant.network;
    let j = C64::new(0.0, 1.0);
    // (11): |V_h + Z I_h| ≤ U_DC, linearised, as a polygon; soft.
    if let Some(m) = c.voltage_polygon_facets {
        let (normals, inscribed) = facets(m);
        let rows = nh * m;
        let mut ex = DMatrix::zeros(rows, nx);
        let mut eu = DMatrix::zeros(rows, nu);
        let mut e = DVector::zeros(rows);
        for end in 0..nh {
            let Some(link) = grid.hvdc.get(end / 2) else {
                continue;
            };
            let z = C64::new(link.z_r_pu, link.z_x_pu);
            let c_ss = vh[end] + z * ih[end];
            if c_ss.norm() >= link.u_dc_pu * inscribed {
                return Err(GenError::invalid(
                    format!("hvdc[{}] ({})", end / 2, link.id),
                    "u_dc_pu",
                    link.u_dc_pu,
                    format!(
                        "the operating point has |V_h + Z I_h| = {} pu, outside the inscribed {m}-gon",
                        c_ss.norm()
                    ),
                ));
            }
            for (f, (cs, sn)) in normals.iter().enumerate() {
                let row = end * m + f;
                let proj = |k: C64| cs * k.re + sn * k.im;
                for i in 0..ng {
                    ex[(row, i)] = proj(net.mh1[(end, i)] * j * vg[i]);
                }
                for nn in 0..nh {
                    let kappa = net.mh2[(end, nn)] + if nn == end { z } else { C64::new(0.0, 0.0) };
                    eu[(row, nn)] = proj(kappa);
                    eu[(row, nh + nn)] = proj(kappa * j);
                }
                e[row] = link.u_dc_pu * inscribed - proj(c_ss);
            }
        }
        families.push(ConstraintFamily {
            name: "converter voltage polygon (11)".into(),
            ex,
            eu,
            e,
            first_stage: 0,
            last_stage: n - 1,
            kind: soft(penalties.voltage),
        });
    }
    // (9): linearised DC power balance per link, an equality.
    if c.dc_power_balance && !grid.hvdc.is_empty() {
        let links = grid.hvdc.len();
        let (ex, eu) = crate::dc::balance_rows(grid, op);
        families.push(ConstraintFamily {
            name: "DC power balance (9)".into(),
            ex,
            eu,
            e: DVector::zeros(links),
            first_stage: 0,
            last_stage: n - 1,
            kind: FamilyKind::Equality,
        });
    }
    Ok(MpcProblem {
        a: discrete.a.clone(),
        b: discrete.b.clone(),
        q,
        r,
        p: p_terminal.clone(),
        horizon: n,
        u_lower,
        u_upper,
        families,
    })
}
