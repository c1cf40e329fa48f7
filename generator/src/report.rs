//! The `generator inspect` report: power flow, operating point, modes, Â and B̂.
//!
//! In: the stage outputs. Out: [`ModelReport`], serialisable to JSON (keys documented in
//! `docs/inspect-json.md`) and printable as text. The report computes nothing new beyond
//! formatting conversions (degrees, Hz, MW).

use serde::Serialize;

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
    /// Number of eigenvalues with positive real part (> 1e-9).
    pub unstable_eigenvalues: usize,
    /// Â, rows.
    pub a_continuous: Vec<Vec<f64>>,
    /// B̂, rows.
    pub b_continuous: Vec<Vec<f64>>,
}

fn rows(m: &nalgebra::DMatrix<f64>) -> Vec<Vec<f64>> {
    m.row_iter().map(|r| r.iter().copied().collect()).collect()
}

/// Assemble the model report.
pub fn model_report(grid: &Grid, op: &OperatingPoint, model: &ContinuousModel) -> ModelReport {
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
            let link = grid.hvdc.get(m / 2).map(|h| h.id.clone()).unwrap_or_default();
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
    let modes = linearise::modes(&model.a);
    let unstable = modes.iter().filter(|m| m.re > 1e-9).count();
    ModelReport {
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
    }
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
        matrix_text(&mut s, "A_hat (x = theta rad, theta_dot rad/s)", &self.a_continuous);
        matrix_text(&mut s, "B_hat (u = Re I_h, Im I_h pu)", &self.b_continuous);
        s
    }
}
