//! The `generator inspect` report: power flow, operating point, modes, Â and B̂.
//!
//! In: the stage outputs. Out: [`ModelReport`], serialisable to JSON (keys documented in
//! `docs/inspect-json.md`) and printable as text. The report computes nothing new beyond
//! formatting conversions (degrees, Hz, MW).

use serde::Serialize;

use crate::error::GenError;
use crate::grid::Grid;
use crate::linearise::{self, ContinuousModel};
use crate::operating_point::OperatingPoint;

/// One bus of the power-flow solution.
#[derive(Clone, Debug, Serialize)]
pub struct BusReport {
    /// Bus id.
    pub id: u32,
    /// |V|, pu.
    pub v_pu: f64,
    /// ∠V, degrees, in the slack frame of the power flow.
    pub angle_deg: f64,
}

/// One machine.
#[derive(Clone, Debug, Serialize)]
pub struct GeneratorReport {
    /// Generator id.
    pub id: String,
    /// Power-flow active generation, MW.
    pub p_mw: f64,
    /// Power-flow reactive generation, MVAr.
    pub q_mvar: f64,
    /// θ_ss, rad, relative to the first machine's EMF.
    pub theta_rad: f64,
    /// θ̇_ss, rad/s.
    pub theta_dot_rad_s: f64,
    /// |E'|, pu.
    pub e_pu: f64,
    /// Pm, pu on the system base.
    pub pm_pu: f64,
}

/// One converter end at the operating point.
#[derive(Clone, Debug, Serialize)]
pub struct ConverterReport {
    /// Link id and end (`from` / `to`).
    pub name: String,
    /// Bus id.
    pub bus: u32,
    /// Re I_h,ss, pu (injected into the network).
    pub i_re_pu: f64,
    /// Im I_h,ss, pu.
    pub i_im_pu: f64,
    /// P injected into the AC network, MW.
    pub p_mw: f64,
    /// Q injected into the AC network, MVAr.
    pub q_mvar: f64,
    /// |V_h|, pu.
    pub v_pu: f64,
}

/// One continuous eigenvalue.
#[derive(Clone, Debug, Serialize)]
pub struct ModeReport {
    /// Re λ, 1/s.
    pub re: f64,
    /// Im λ, rad/s.
    pub im: f64,
    /// |Im λ|/2π, Hz.
    pub freq_hz: f64,
    /// ζ = −Re λ/|λ|.
    pub damping_ratio: f64,
}

/// The model-stage report.
#[derive(Clone, Debug, Serialize)]
pub struct ModelReport {
    /// Case name.
    pub name: String,
    /// `power_flow` or `explicit`.
    pub operating_point_kind: String,
    /// Newton–Raphson iterations.
    pub power_flow_iterations: usize,
    /// Buses of the base-case power flow.
    pub buses: Vec<BusReport>,
    /// Machines.
    pub generators: Vec<GeneratorReport>,
    /// Converter ends.
    pub converters: Vec<ConverterReport>,
    /// ‖f(x_ss, u_ss)‖∞.
    pub equilibrium_residual: f64,
    /// Eigenvalues of Â, by descending real part.
    pub eigenvalues: Vec<ModeReport>,
    /// Number of eigenvalues with positive real part (Re λ > 1e-6·(1 + max|λ|)).
    pub unstable_eigenvalues: usize,
    /// Â, rows.
    pub a_continuous: Vec<Vec<f64>>,
    /// B̂, rows.
    pub b_continuous: Vec<Vec<f64>>,
    /// Static generators (no machine data), each a negative constant-impedance load at its
    /// power-flow P, Q in the model.
    pub static_generators: usize,
    /// Buses switched from PV to PQ at a reactive limit in the power flow.
    pub pv_to_pq: Vec<crate::powerflow_limits::SwitchedBus>,
}

/// The text report prints Â and B̂ for models with at most this many states (2NG); the
/// JSON report always has them.
pub const MATRIX_TEXT_MAX_STATES: usize = 200;

/// Re λ above this times (1 + max |λ|) counts as unstable in the report.
pub const UNSTABLE_RELATIVE_THRESHOLD: f64 = 1e-6;

fn rows(m: &nalgebra::DMatrix<f64>) -> Vec<Vec<f64>> {
    m.row_iter().map(|r| r.iter().copied().collect()).collect()
}

/// Assemble the model report.
///
/// Errors: the modal analysis failing ([`linearise::modes`]).
pub fn model_report(
    grid: &Grid,
    op: &OperatingPoint,
    model: &ContinuousModel,
) -> Result<ModelReport, GenError> {
    let base = grid.system.base_mva;
    let ng = grid.generators.len();
    let nh = grid.n_converters();
    let pf = &op.power_flow;
    let buses = grid
        .buses
        .iter()
        .zip(pf.v.iter())
        .map(|(b, v)| BusReport {
            id: b.id,
            v_pu: v.norm(),
            angle_deg: v.arg().to_degrees(),
        })
        .collect();
    let generators = grid
        .generators
        .iter()
        .enumerate()
        .map(|(k, g)| GeneratorReport {
            id: g.id.clone(),
            p_mw: pf.gen_p_pu[k] * base,
            q_mvar: pf.gen_q_pu[k] * base,
            theta_rad: op.x_ss[k],
            theta_dot_rad_s: op.x_ss[ng + k],
            e_pu: op.plant.e_mag_pu[k],
            pm_pu: op.plant.pm_pu[k],
        })
        .collect();
    let vh = op.converter_voltages();
    let sh = op.converter_power();
    let converters = (0..nh)
        .map(|m| {
            let link = grid
                .hvdc
                .get(m / 2)
                .map(|h| h.id.clone())
                .unwrap_or_default();
            ConverterReport {
                name: format!("{link} {}", if m % 2 == 0 { "from" } else { "to" }),
                bus: grid.converter_bus(m).unwrap_or(0),
                i_re_pu: op.u_ss[m],
                i_im_pu: op.u_ss[nh + m],
                p_mw: sh[m].re * base,
                q_mvar: sh[m].im * base,
                v_pu: vh[m].norm(),
            }
        })
        .collect();
    let modes = linearise::modes(&model.a)?;
    // A real part counts as positive above a threshold relative to the spectrum's scale
    // (the rigid-rotation pair of a grid without converters comes out as ±1e-7 numerically).
    let scale = modes.iter().map(|m| m.re.hypot(m.im)).fold(0.0, f64::max);
    let unstable = modes
        .iter()
        .filter(|m| m.re > UNSTABLE_RELATIVE_THRESHOLD * (1.0 + scale))
        .count();
    Ok(ModelReport {
        name: grid.name.clone(),
        operating_point_kind: match grid.operating_point {
            crate::grid::OperatingPointSpec::PowerFlow => "power_flow".into(),
            crate::grid::OperatingPointSpec::Explicit { .. } => "explicit".into(),
        },
        power_flow_iterations: pf.iterations,
        buses,
        generators,
        converters,
        equilibrium_residual: op.residual,
        eigenvalues: modes
            .iter()
            .map(|m| ModeReport {
                re: m.re,
                im: m.im,
                freq_hz: m.freq_hz,
                damping_ratio: m.damping_ratio,
            })
            .collect(),
        unstable_eigenvalues: unstable,
        a_continuous: rows(&model.a),
        b_continuous: rows(&model.b),
        static_generators: grid.static_generators.len(),
        pv_to_pq: pf.switched_to_pq.clone(),
    })
}

fn matrix_text(out: &mut String, name: &str, m: &[Vec<f64>]) {
    out.push_str(&format!("{name}:\n"));
    for r in m {
        let cells: Vec<String> = r.iter().map(|x| format!("{x:>10.4}")).collect();
        out.push_str(&format!("  [{}]\n", cells.join(" ")));
    }
}

impl ModelReport {
    /// Human-readable text.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        s.push_str(&format!("== {} ==\n", self.name));
        s.push_str(&format!(
            "Base-case power flow: {} Newton-Raphson iterations\n",
            self.power_flow_iterations
        ));
        s.push_str(&pv_to_pq_text(&self.pv_to_pq));
        if self.static_generators > 0 {
            s.push_str(&format!(
                "{} static generators (no machine data): negative constant-impedance loads at their power-flow P, Q in the model\n",
                self.static_generators
            ));
        }
        s.push_str("  bus   |V| pu   angle deg\n");
        for b in &self.buses {
            s.push_str(&format!(
                "  {:>3}  {:>7.4}  {:>9.3}\n",
                b.id, b.v_pu, b.angle_deg
            ));
        }
        s.push_str(&format!(
            "Operating point ({}), angles relative to the first machine's EMF; ‖f(x_ss,u_ss)‖∞ = {:.2e}\n",
            self.operating_point_kind, self.equilibrium_residual
        ));
        s.push_str("  gen   P MW (pf)  Q MVAr (pf)  theta rad  |E'| pu   Pm pu\n");
        for g in &self.generators {
            s.push_str(&format!(
                "  {:<4} {:>9.1}  {:>11.1}  {:>9.4}  {:>7.4}  {:>7.4}\n",
                g.id, g.p_mw, g.q_mvar, g.theta_rad, g.e_pu, g.pm_pu
            ));
        }
        if !self.converters.is_empty() {
            s.push_str("  converter     bus  Re I pu  Im I pu    P MW   Q MVAr  |V_h| pu\n");
            for c in &self.converters {
                s.push_str(&format!(
                    "  {:<12} {:>4} {:>8.4} {:>8.4} {:>7.1} {:>8.1} {:>8.4}\n",
                    c.name, c.bus, c.i_re_pu, c.i_im_pu, c.p_mw, c.q_mvar, c.v_pu
                ));
            }
        }
        s.push_str(&format!(
            "Continuous eigenvalues of Â ({} with positive real part):\n",
            self.unstable_eigenvalues
        ));
        s.push_str("        Re 1/s      Im rad/s   f Hz    zeta\n");
        for m in &self.eigenvalues {
            s.push_str(&format!(
                "  {:>12.5} {:>12.5} {:>7.3} {:>7.4}\n",
                m.re, m.im, m.freq_hz, m.damping_ratio
            ));
        }
        if self.a_continuous.len() <= MATRIX_TEXT_MAX_STATES {
            matrix_text(
                &mut s,
                "A_hat (x = theta rad, theta_dot rad/s)",
                &self.a_continuous,
            );
            matrix_text(&mut s, "B_hat (u = Re I_h, Im I_h pu)", &self.b_continuous);
        } else {
            s.push_str(&format!(
                "A_hat ({n} x {n}) and B_hat ({n} x {}) not printed above {MATRIX_TEXT_MAX_STATES} states (`inspect --json` has them)\n",
                self.b_continuous.first().map_or(0, Vec::len),
                n = self.a_continuous.len(),
            ));
        }
        s
    }
}

/// The MPC-design part of the report.
#[derive(Clone, Debug, Serialize)]
pub struct DesignReport {
    /// T, s.
    pub dt_s: f64,
    /// N.
    pub horizon: usize,
    /// `zoh` or `euler`: the method the controller uses.
    pub discretisation: String,
    /// |λ(A)| by ZOH, descending.
    pub discrete_eigenvalue_magnitudes_zoh: Vec<f64>,
    /// |λ(A)| by Euler forward, descending.
    pub discrete_eigenvalue_magnitudes_euler: Vec<f64>,
    /// ρ(A − BK) of the LQR terminal controller.
    pub lqr_closed_loop_spectral_radius: f64,
    /// The centre-of-inertia angle weight added to Q̄ for the rigid rotation of all
    /// angles that Q̄ would not see (`design::state_weight`), 1/rad²; null when none.
    pub coi_angle_weight: Option<f64>,
    /// Relative Riccati residual.
    pub dare_residual: f64,
    /// NZ, decision variables.
    pub qp_variables: usize,
    /// Inequality rows of G.
    pub qp_inequality_rows: usize,
    /// Equality rows of G.
    pub qp_equality_rows: usize,
    /// Finite simple bounds (lower and upper counted separately).
    pub qp_simple_bounds: usize,
    /// Slack variables.
    pub qp_slacks: usize,
    /// cond(H).
    pub hessian_condition_number: f64,
    /// The soft-constraint penalties and how they were chosen.
    pub penalties: Vec<PenaltyReport>,
    /// Whether (9) is in the QP.
    pub dc_power_balance: bool,
    /// Each link's DC circuit and the imbalance the linearised (9) allows.
    pub dc_links: Vec<DcLinkReport>,
    /// Buses switched from PV to PQ at a reactive limit in the base-case power flow.
    pub pv_to_pq: Vec<crate::powerflow_limits::SwitchedBus>,
}

/// One link's DC circuit (see `generator::dc`).
#[derive(Clone, Debug, Serialize)]
pub struct DcLinkReport {
    /// Link id.
    pub id: String,
    /// C, pu (W = ½ C U²).
    pub c_pu: f64,
    /// Stored energy at U_DC,ref, MJ.
    pub energy_ref_mj: f64,
    /// −(P_from + P_to) at the operating point: the link's losses, MW.
    pub loss_ss_mw: f64,
    /// The constant (no-load) part of the losses, MW.
    pub loss_no_load_mw: f64,
    /// Protection thresholds (low, high), pu.
    pub trip_pu: (f64, f64),
    /// DC-voltage loop bandwidth, rad/s, and the controlling end (converter index).
    pub bandwidth_rad_s: f64,
    /// The converter end index that controls U_DC.
    pub control_end: usize,
    /// Largest |P_from + P_to − (P_from + P_to)_ss − linearised| over the corners of the
    /// design region (`generator::dc::edge_imbalance_pu`), MW.
    pub edge_imbalance_mw: f64,
    /// The same over the angle corners alone, currents at u_ss, MW.
    pub edge_imbalance_angles_mw: f64,
}

/// One soft family's penalty.
#[derive(Clone, Debug, Serialize)]
pub struct PenaltyReport {
    /// Family name.
    pub family: String,
    /// ρ.
    pub rho: f64,
    /// Largest Σλ of the hard problem over the sampled region.
    pub max_multiplier_sum: f64,
    /// Sampled states whose hard problem was feasible.
    pub feasible_samples: usize,
    /// Sampled states.
    pub samples: usize,
    /// How ρ was chosen.
    pub rule: String,
}

fn magnitudes(a: &nalgebra::DMatrix<f64>) -> Result<Vec<f64>, GenError> {
    let eigenvalues =
        crate::linalg::complex_eigenvalues(a, "A").map_err(|e| GenError::Numerical {
            stage: "design report",
            message: e.to_string(),
        })?;
    let mut v: Vec<f64> = eigenvalues.iter().map(|l| l.norm()).collect();
    v.sort_by(|x, y| y.total_cmp(x));
    Ok(v)
}

/// Assemble the design report.
///
/// Errors: an eigenvalue iteration of the report not converging (not expected after a
/// successful design).
pub fn design_report(d: &crate::design::Design) -> Result<DesignReport, GenError> {
    use crate::grid::Discretisation;
    let (zoh, euler) = match d.discrete.method {
        Discretisation::Zoh => (&d.discrete.a, &d.other_discretisation.1),
        Discretisation::Euler => (&d.other_discretisation.1, &d.discrete.a),
    };
    let qp = &d.qp;
    let bounds = qp
        .z_lower
        .iter()
        .filter(|v| **v > -crate::mpc::NO_BOUND)
        .count()
        + qp.z_upper
            .iter()
            .filter(|v| **v < crate::mpc::NO_BOUND)
            .count();
    Ok(DesignReport {
        dt_s: d.discrete.dt_s,
        horizon: qp.horizon,
        discretisation: match d.discrete.method {
            Discretisation::Zoh => "zoh".into(),
            Discretisation::Euler => "euler".into(),
        },
        discrete_eigenvalue_magnitudes_zoh: magnitudes(zoh)?,
        discrete_eigenvalue_magnitudes_euler: magnitudes(euler)?,
        lqr_closed_loop_spectral_radius: d.terminal.closed_loop_spectral_radius,
        coi_angle_weight: d.coi_angle_weight,
        dare_residual: d.terminal.residual,
        qp_variables: qp.nz,
        qp_inequality_rows: qp.nc() - qp.n_eq,
        qp_equality_rows: qp.n_eq,
        qp_simple_bounds: bounds,
        qp_slacks: qp.n_slack,
        hessian_condition_number: qp.condition_number,
        penalties: d
            .penalties
            .iter()
            .map(|p| PenaltyReport {
                family: p.family.clone(),
                rho: p.rho,
                max_multiplier_sum: p.max_multiplier_sum,
                feasible_samples: p.feasible_samples,
                samples: p.samples,
                rule: if p.user_given {
                    "given in grid.json, checked to exceed the bound".into()
                } else {
                    format!(
                        "max({} x largest multiplier sum of the hard problem, {})",
                        crate::design::PENALTY_MARGIN,
                        crate::design::PENALTY_FLOOR
                    )
                },
            })
            .collect(),
        dc_power_balance: d.grid.controller.constraints.dc_power_balance,
        dc_links: {
            let base = d.grid.system.base_mva;
            let edge = crate::dc::edge_imbalance_pu(&d.grid, &d.op);
            d.dc.iter()
                .zip(edge)
                .map(|(l, e)| DcLinkReport {
                    id: l.id.clone(),
                    c_pu: l.c_pu,
                    energy_ref_mj: l.energy_ref_pu_s() * base,
                    loss_ss_mw: -l.balance_ss_pu * base,
                    loss_no_load_mw: l.loss_no_load_pu * base,
                    trip_pu: (l.trip_low_pu, l.trip_high_pu),
                    bandwidth_rad_s: l.bandwidth_rad_s,
                    control_end: l.control_end,
                    edge_imbalance_mw: e.1 * base,
                    edge_imbalance_angles_mw: e.0 * base,
                })
                .collect()
        },
        pv_to_pq: d.op.power_flow.switched_to_pq.clone(),
    })
}

/// The PV→PQ switches as text (empty when none).
fn pv_to_pq_text(switched: &[crate::powerflow_limits::SwitchedBus]) -> String {
    let mut s = String::new();
    if switched.is_empty() {
        return s;
    }
    s.push_str(&format!(
        "PV->PQ: {} buses at a reactive limit\n  bus  limit  Q MVAr  wanted MVAr  |V| pu  v_set pu\n",
        switched.len()
    ));
    for b in switched {
        s.push_str(&format!(
            "  {:>4}  {:<5} {:>7.2} {:>12.2} {:>7.4} {:>9.4}\n",
            b.bus,
            match b.limit {
                crate::powerflow_limits::QLimit::Max => "q_max",
                crate::powerflow_limits::QLimit::Min => "q_min",
            },
            b.q_mvar,
            b.q_wanted_mvar,
            b.v_pu,
            b.v_set_pu
        ));
    }
    s
}

impl DesignReport {
    /// Human-readable text.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        s.push_str(&format!(
            "MPC design: T = {} s, N = {}, discretisation {}\n",
            self.dt_s, self.horizon, self.discretisation
        ));
        s.push_str(&pv_to_pq_text(&self.pv_to_pq));
        let fmt = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:.6}"))
                .collect::<Vec<_>>()
                .join(" ")
        };
        s.push_str(&format!(
            "  |eig(A)| zoh:   {}\n  |eig(A)| euler: {}\n",
            fmt(&self.discrete_eigenvalue_magnitudes_zoh),
            fmt(&self.discrete_eigenvalue_magnitudes_euler)
        ));
        s.push_str(&format!(
            "  LQR closed-loop spectral radius {:.6} (DARE residual {:.1e})\n",
            self.lqr_closed_loop_spectral_radius, self.dare_residual
        ));
        if let Some(w) = self.coi_angle_weight {
            s.push_str(&format!(
                "  Q: + {w:e} on the centre-of-inertia angle (the rigid rotation of all angles is a mode at 0 that q_angle = 0 does not see)\n"
            ));
        }
        s.push_str(&format!(
            "  QP: {} variables ({} slacks), {} inequality rows, {} equality rows, {} simple bounds, cond(H) = {:.3e}\n",
            self.qp_variables,
            self.qp_slacks,
            self.qp_inequality_rows,
            self.qp_equality_rows,
            self.qp_simple_bounds,
            self.hessian_condition_number
        ));
        for p in &self.penalties {
            s.push_str(&format!(
                "  soft {}: rho = {:.4} (hard-problem multiplier sum up to {:.4} over {}/{} feasible samples; {})\n",
                p.family, p.rho, p.max_multiplier_sum, p.feasible_samples, p.samples, p.rule
            ));
        }
        s.push_str(&format!(
            "  DC power balance (9) in the QP: {}\n",
            if self.dc_power_balance {
                "yes, one equality per link and stage"
            } else {
                "no (the paper's setting)"
            }
        ));
        for l in &self.dc_links {
            s.push_str(&format!(
                "  DC link {}: C = {:.4} pu ({:.2} MJ at U_ref), losses {:.3} MW at the operating point ({:.3} MW no-load), trips below {:.4} / above {:.4} pu, DC-voltage loop {} rad/s at converter end {}; (9) linearised leaves up to {:.2} MW of imbalance at the design region's corners (angles at ±δmax and the link's currents at ± the box; {:.2} MW with the currents at u_ss)\n",
                l.id,
                l.c_pu,
                l.energy_ref_mj,
                l.loss_ss_mw,
                l.loss_no_load_mw,
                l.trip_pu.0,
                l.trip_pu.1,
                l.bandwidth_rad_s,
                l.control_end,
                l.edge_imbalance_mw,
                l.edge_imbalance_angles_mw
            ));
            if l.loss_no_load_mw < 0.0 {
                s.push_str(&format!(
                    "    note: the operating point has the link deliver {:.3} MW more into the AC network than it takes: no real link can; the DC circuit holds it as a DC equilibrium with a negative no-load loss\n",
                    -l.loss_ss_mw
                ));
            }
        }
        s
    }
}

/// What `generator inspect` reports: the model (always, once the model stages ran) and the
/// design, or why the design failed. The modes explain most design failures (e.g. an
/// undamped mode at 0 that Q̄ does not see), so they are never withheld.
#[derive(Debug)]
pub struct Inspection {
    /// The model report.
    pub model: ModelReport,
    /// The design report; `Ok(None)` for a grid without VSC-HVDC links.
    pub design: Result<Option<DesignReport>, GenError>,
    /// The design itself when it succeeded (for the iteration cap's certificate).
    pub designed: Option<crate::design::Design>,
}

/// Run the model stages and, for a grid with links, the design.
///
/// Errors: only the model stages' (operating point, modal analysis); a failing design is
/// in [`Inspection::design`].
pub fn inspect(grid: Grid, progress: crate::design::Progress) -> Result<Inspection, GenError> {
    let op = crate::operating_point::compute(&grid)?;
    let model = linearise::linearise(&op);
    let report = model_report(&grid, &op, &model)?;
    let (design, designed) = if grid.hvdc.is_empty() {
        (Ok(None), None)
    } else {
        match crate::design::design_with_progress(grid, progress) {
            Ok(d) => match design_report(&d) {
                Ok(r) => (Ok(Some(r)), Some(d)),
                Err(e) => (Err(e), None),
            },
            Err(e) => (Err(e), None),
        }
    };
    Ok(Inspection {
        model: report,
        design,
        designed,
    })
}

impl Inspection {
    /// The text form: the model report, then the design report or the design's error.
    pub fn to_text(&self) -> String {
        let mut out = self.model.to_text();
        match &self.design {
            Ok(Some(d)) => out.push_str(&d.to_text()),
            Ok(None) => out.push_str("No VSC-HVDC link: modal analysis only, no controller.\n"),
            Err(e) => out.push_str(&format!("Design failed: {e}\n")),
        }
        out
    }

    /// The JSON form (`docs/inspect-json.md`): `model`, `design` (null without links or
    /// when the design failed) and, on failure, `design_error`.
    pub fn to_json(&self) -> serde_json::Value {
        match &self.design {
            Ok(d) => serde_json::json!({ "model": self.model, "design": d }),
            Err(e) => serde_json::json!({
                "model": self.model,
                "design": null,
                "design_error": e.to_string(),
            }),
        }
    }
}
