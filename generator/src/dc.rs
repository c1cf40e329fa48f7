//! The DC circuit of each VSC-HVDC link: its parameters in per unit, derived from
//! `grid.json` and the operating point, and the linearised power balance (9).
//!
//! Signs: P_from, P_to are the active powers each converter end injects into the AC
//! network (pu on the system base), P_loss ≥ 0 the link's losses. The DC capacitance
//! stores W = ½ C U_DC² (pu·s) and
//!
//! ```text
//! dW/dt = C U_DC dU_DC/dt = −(P_from + P_to + P_loss)
//! P_loss = P_0 + k (|I_from| + |I_to|) + R_dc I_dc²,   I_dc = (P_to − P_from) / (2 U_DC)
//! ```
//!
//! k (`loss_per_current_mw_per_pu`) and R_dc (`r_dc_pu`) come from grid.json; the constant
//! (no-load) part P_0 is what the operating point leaves: the operating point is a DC
//! equilibrium, P_0 = −(P_from + P_to)_ss − k Σ|I_ss| − R_dc I_dc,ss². P_0 < 0 means the
//! operating point has the link deliver more active power into the AC network than it
//! takes from it, which no real link can do; the design report says so (the paper's
//! operating point (29)–(34) does it by 1.80 MW on the shipped grid). The runtime's plant
//! (`runtime::dc`) integrates this circuit; the MPC's (9) holds the linearised
//! P_from + P_to at its operating-point value −P_loss,ss.

use nalgebra::{DMatrix, DVector};

use crate::grid::{Grid, LinkEnd};
use crate::model::PlantModel;
use crate::network::C64;
use crate::operating_point::OperatingPoint;

/// One link's DC circuit, per unit on the system base.
#[derive(Clone, Debug, PartialEq)]
pub struct DcLink {
    /// The link's id.
    pub id: String,
    /// C, pu (W = ½ C U², pu·s with U in pu).
    pub c_pu: f64,
    /// U_DC,ref = `u_dc_pu`, the DC-voltage set-point, pu.
    pub u_ref_pu: f64,
    /// R_dc, pu.
    pub r_dc_pu: f64,
    /// P_0, pu: constant (no-load) loss of the two stations together.
    pub loss_no_load_pu: f64,
    /// k, pu power per pu current, per end.
    pub loss_per_current_pu: f64,
    /// The converter end index (2l or 2l + 1) whose station controls U_DC.
    pub control_end: usize,
    /// ω_b, rad/s: the DC-voltage loop's double closed-loop pole.
    pub bandwidth_rad_s: f64,
    /// Under-voltage trip threshold, pu.
    pub trip_low_pu: f64,
    /// Over-voltage trip threshold, pu.
    pub trip_high_pu: f64,
    /// m, pu: the voltage-margin band U_ref ± m outside which the other end's station
    /// trims its power too (`None`: it never does).
    pub margin_pu: Option<f64>,
    /// (P_from + P_to) at the operating point, pu (= −P_loss,ss).
    pub balance_ss_pu: f64,
    /// k Σ|I_ss| + R_dc I_dc,ss² at the operating point, pu.
    pub loss_variable_ss_pu: f64,
}

impl DcLink {
    /// W_ref = ½ C U_ref², pu·s.
    pub fn energy_ref_pu_s(&self) -> f64 {
        0.5 * self.c_pu * self.u_ref_pu * self.u_ref_pu
    }
    /// U_DC for stored energy W (pu·s), pu (0 for W ≤ 0).
    pub fn voltage_pu(&self, energy_pu_s: f64) -> f64 {
        (2.0 * energy_pu_s.max(0.0) / self.c_pu).sqrt()
    }
    /// The current-dependent losses k (|I_from| + |I_to|) + R_dc I_dc², pu, for the two
    /// ends' injected powers `p_from`, `p_to` (pu), currents (pu) and U_DC (pu, > 0).
    pub fn loss_variable_pu(
        &self,
        p_from: f64,
        p_to: f64,
        i_from_pu: f64,
        i_to_pu: f64,
        u_dc_pu: f64,
    ) -> f64 {
        let i_dc = (p_to - p_from) / (2.0 * u_dc_pu);
        self.loss_per_current_pu * (i_from_pu + i_to_pu) + self.r_dc_pu * i_dc * i_dc
    }
}

/// Complex powers S = V_h conj(I_h) injected by the two ends of link `l`, pu.
pub fn link_powers(plant: &PlantModel, x: &DVector<f64>, u: &DVector<f64>, l: usize) -> [C64; 2] {
    let v = plant.converter_voltages(x, u);
    let i = plant.converter_currents(u);
    let s = |m: usize| match (v.get(m), i.get(m)) {
        (Some(v), Some(i)) => v * i.conj(),
        _ => C64::new(0.0, 0.0),
    };
    [s(2 * l), s(2 * l + 1)]
}

/// The DC circuits of every link of `grid` at the operating point `op`.
pub fn dc_links(grid: &Grid, op: &OperatingPoint) -> Vec<DcLink> {
    let base = grid.system.base_mva;
    let nh = grid.n_converters();
    let mut out = Vec::with_capacity(grid.hvdc.len());
    for (l, h) in grid.hvdc.iter().enumerate() {
        let w = h.dc_energy_pu_s(base);
        let c_pu = 2.0 * w / (h.u_dc_pu * h.u_dc_pu);
        let [sf, st] = link_powers(&op.plant, &op.x_ss, &op.u_ss, l);
        let mag = |m: usize| op.u_ss[m].hypot(op.u_ss[nh + m]);
        let mut link = DcLink {
            id: h.id.clone(),
            c_pu,
            u_ref_pu: h.u_dc_pu,
            r_dc_pu: h.r_dc_pu,
            loss_no_load_pu: 0.0,
            loss_per_current_pu: h.loss_per_current_mw_per_pu / base,
            control_end: match h.dc_voltage_control {
                LinkEnd::From => 2 * l,
                LinkEnd::To => 2 * l + 1,
            },
            bandwidth_rad_s: h.dc_voltage_bandwidth_rad_s,
            trip_low_pu: h.trip_low_pu(),
            trip_high_pu: h.trip_high_pu(),
            margin_pu: h.dc_voltage_margin_pu,
            balance_ss_pu: sf.re + st.re,
            loss_variable_ss_pu: 0.0,
        };
        link.loss_variable_ss_pu =
            link.loss_variable_pu(sf.re, st.re, mag(2 * l), mag(2 * l + 1), h.u_dc_pu);
        link.loss_no_load_pu = -link.balance_ss_pu - link.loss_variable_ss_pu;
        out.push(link);
    }
    out
}

/// The linearised (9), one row per link: (P_from + P_to)(x_ss + x̃, u_ss + ũ) ≈
/// (P_from + P_to)_ss + E_x x̃ + E_u ũ, with V_g,i ≈ V_g,ss,i (1 + j θ̃_i).
/// E_x: links × NX (pu/rad; zero on the speeds), E_u: links × NU (pu/pu).
pub fn balance_rows(grid: &Grid, op: &OperatingPoint) -> (DMatrix<f64>, DMatrix<f64>) {
    let plant = &op.plant;
    let nx = op.x_ss.len();
    let nu = op.u_ss.len();
    let ng = nx / 2;
    let nh = nu / 2;
    let vg = plant.emf(&op.x_ss);
    let ih = plant.converter_currents(&op.u_ss);
    let vh = plant.converter_voltages(&op.x_ss, &op.u_ss);
    let net = &plant.network;
    let j = C64::new(0.0, 1.0);
    let links = grid.hvdc.len();
    let mut ex = DMatrix::zeros(links, nx);
    let mut eu = DMatrix::zeros(links, nu);
    for l in 0..links {
        for end in [2 * l, 2 * l + 1] {
            let ci = ih[end].conj();
            for i in 0..ng {
                ex[(l, i)] += (net.mh1[(end, i)] * j * vg[i] * ci).re;
            }
            for nn in 0..nh {
                eu[(l, nn)] += (net.mh2[(end, nn)] * ci).re;
                eu[(l, nh + nn)] += (net.mh2[(end, nn)] * j * ci).re;
            }
            eu[(l, end)] += vh[end].re;
            eu[(l, nh + end)] += vh[end].im;
        }
    }
    (ex, eu)
}

/// Per link, the largest imbalance |(P_from + P_to) − (P_from + P_to)_ss − (E_x x̃ + E_u ũ)|
/// (pu) over the corners of the design region: every machine angle at ±δ_max (±0.5 rad when
/// the angle bound is off; at most 2¹⁰ sign patterns, the first machines varied), and the
/// link's four current components at ±the box limit around zero (the input box (35); the
/// AC limit I_AC,max/√2 when the box is off). This is the nonlinear imbalance an input that
/// satisfies the linearised (9) exactly still leaves there. Returned per link as (the
/// angle corners with the currents at u_ss, the angle and current corners together).
pub fn edge_imbalance_pu(grid: &Grid, op: &OperatingPoint) -> Vec<(f64, f64)> {
    let (ex, eu) = balance_rows(grid, op);
    let nx = op.x_ss.len();
    let nu = op.u_ss.len();
    let ng = nx / 2;
    let nh = nu / 2;
    let c = &grid.controller.constraints;
    let delta = c.angle_max_rad.unwrap_or(0.5);
    let varied = ng.min(10);
    let mut out = Vec::with_capacity(grid.hvdc.len());
    for (l, h) in grid.hvdc.iter().enumerate() {
        let limit = c
            .current_box_pu
            .unwrap_or(h.i_ac_max_pu / std::f64::consts::SQRT_2);
        let [sf, st] = link_powers(&op.plant, &op.x_ss, &op.u_ss, l);
        let ss = sf.re + st.re;
        let comps = [2 * l, 2 * l + 1, nh + 2 * l, nh + 2 * l + 1];
        let mut worst = 0.0f64;
        let mut worst_angles = 0.0f64;
        for a in 0..(1usize << varied) {
            let mut x = op.x_ss.clone();
            for i in 0..varied {
                x[i] += if a >> i & 1 == 1 { delta } else { -delta };
            }
            let dx = &x - &op.x_ss;
            let [pf, pt] = link_powers(&op.plant, &x, &op.u_ss, l);
            let linear = (ex.row(l) * &dx)[0];
            worst_angles = worst_angles.max((pf.re + pt.re - ss - linear).abs());
            for b in 0..16usize {
                let mut u = op.u_ss.clone();
                for (k, &m) in comps.iter().enumerate() {
                    u[m] = if b >> k & 1 == 1 { limit } else { -limit };
                }
                let du = &u - &op.u_ss;
                let [pf, pt] = link_powers(&op.plant, &x, &u, l);
                let linear = (ex.row(l) * &dx)[0] + (eu.row(l) * &du)[0];
                let r = (pf.re + pt.re - ss - linear).abs();
                worst = worst.max(r);
            }
        }
        out.push((worst_angles, worst.max(worst_angles)));
    }
    out
}
