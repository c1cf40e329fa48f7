//! The operating point (paper (16)) of both kinds: an equilibrium of f, in the frame of
//! the first machine's EMF, consistent with the base-case power flow.

#![cfg(test)]

mod common;

use common::{bus_index, grid, kundur_no_hvdc, shipped, shipped_power_flow};
use generator::grid::Grid;
use generator::operating_point::{self, OperatingPoint};
use num_complex::Complex64 as C64;
use serde_json::{Value, json};

/// ‖f(x_ss, u_ss)‖∞ demanded (rad/s, rad/s²).
const F_TOL: f64 = 1e-9;
/// Power agreement, pu: the power flow converges to 1e-10 pu.
const P_TOL: f64 = 1e-8;

fn op_of(v: &Value) -> (Grid, OperatingPoint) {
    let g = grid(v);
    let op = operating_point::compute(&g).expect("operating point");
    (g, op)
}

fn f_inf(op: &OperatingPoint) -> f64 {
    op.plant
        .f(&op.x_ss, &op.u_ss)
        .iter()
        .fold(0.0, |a, x| a.max(x.abs()))
}

/// EMF of each machine from the power-flow terminal conditions, slack frame:
/// I = conj(S/V) out of the machine, E' = V + (Ra + jX'd)·S_base/S_mach·I.
fn emf_from_pf(g: &Grid, op: &OperatingPoint) -> Vec<(C64, C64)> {
    let pf = &op.power_flow;
    g.generators
        .iter()
        .enumerate()
        .map(|(k, m)| {
            let v = pf.v[bus_index(g, m.bus)];
            let i = (C64::new(pf.gen_p_pu[k], pf.gen_q_pu[k]) / v).conj();
            let z = C64::new(m.ra_pu, m.xd_prime_pu) * (g.system.base_mva / m.s_mva);
            (v + z * i, i)
        })
        .collect()
}

#[test]
#[allow(clippy::approx_constant)] // 1.5707 is the paper's Im I_h,2 (34), not π/2.
fn explicit_point_is_an_equilibrium_with_the_paper_values() {
    let (_, op) = op_of(&shipped());
    assert!(f_inf(&op) < F_TOL, "{}", f_inf(&op));
    // x (14) and u (15) orders: θ then θ̇; all Re I_h then all Im I_h, (33)–(34).
    let x = [0.0, -0.0168, -0.2998, -0.3235, 0.0, 0.0, 0.0, 0.0];
    let u = [2.4017, -1.7471, -0.2561, 1.5707];
    assert_eq!(op.x_ss.as_slice(), &x);
    assert_eq!(op.u_ss.as_slice(), &u);
    assert_eq!(op.x_ss[0], 0.0);
}

#[test]
fn power_flow_point_is_an_equilibrium() {
    for v in [shipped_power_flow(), kundur_no_hvdc()] {
        let (_, op) = op_of(&v);
        assert!(f_inf(&op) < F_TOL, "{}", f_inf(&op));
        assert!(op.residual < F_TOL);
        assert!(op.x_ss.rows(4, 4).iter().all(|&w| w == 0.0));
    }
}

#[test]
fn power_flow_point_reproduces_the_power_flow() {
    let mut v = shipped_power_flow();
    v["hvdc"][0]["p_mw"] = json!(200.0);
    let (g, op) = op_of(&v);
    let emf = emf_from_pf(&g, &op);
    let e1 = emf[0].0.arg();
    // Frame: the first machine's EMF angle is 0.
    assert_eq!(op.x_ss[0], 0.0);
    assert!((op.frame_rotation_rad - e1).abs() < 1e-12);
    let pe = op.plant.electrical_power(&op.x_ss, &op.u_ss);
    for (k, m) in g.generators.iter().enumerate() {
        let (e, i) = emf[k];
        // θ_k = ∠E'_k − ∠E'_1 (mod 2π), |E'_k| as from the terminal conditions.
        let d = C64::from_polar(1.0, op.x_ss[k] - (e.arg() - e1));
        assert!((d - 1.0).norm() < 1e-12, "{}: θ", m.id);
        assert!(
            (op.plant.e_mag_pu[k] - e.norm()).abs() < 1e-12,
            "{}: |E'|",
            m.id
        );
        // Pe = terminal P + stator copper losses Ra|I|² (Ra on the system base).
        let ra = m.ra_pu * g.system.base_mva / m.s_mva;
        let expect = op.power_flow.gen_p_pu[k] + ra * i.norm_sqr();
        assert!(
            (pe[k] - expect).abs() < P_TOL,
            "{}: Pe {} vs {expect}",
            m.id,
            pe[k]
        );
        assert!((op.plant.pm_pu[k] - expect).abs() < P_TOL, "{}: Pm", m.id);
        assert!(
            ra * i.norm_sqr() > 1e-3,
            "the loss term is not negligible here"
        );
    }
}

#[test]
fn converter_currents_reproduce_the_scheduled_power() {
    // 200 MW from bus 7 to bus 9 (lossless), 30 MVAr injected at 9: injections into the
    // network are −2.0 pu at the from end and +2.0 + j0.3 pu at the to end.
    let mut v = shipped_power_flow();
    v["hvdc"][0]["p_mw"] = json!(200.0);
    v["hvdc"][0]["q_to_mvar"] = json!(30.0);
    let (g, op) = op_of(&v);
    assert!(f_inf(&op) < F_TOL);
    let vh = op.plant.converter_voltages(&op.x_ss, &op.u_ss);
    let ih = op.plant.converter_currents(&op.u_ss);
    let s: Vec<C64> = vh
        .iter()
        .zip(ih.iter())
        .map(|(v, i)| v * i.conj())
        .collect();
    let expect = [C64::new(-2.0, 0.0), C64::new(2.0, 0.3)];
    for m in 0..2 {
        assert!(
            (s[m] - expect[m]).norm() < P_TOL,
            "end {m}: {} vs {}",
            s[m],
            expect[m]
        );
        // The reduced model puts the converter bus at its power-flow voltage magnitude.
        let bus = g.converter_bus(m).expect("bus");
        let vpf = op.power_flow.v[bus_index(&g, bus)];
        assert!((vh[m].norm() - vpf.norm()).abs() < 1e-10);
        // ... and at its power-flow angle, rotated into the first machine's frame.
        let d = vh[m] / vpf * C64::from_polar(1.0, op.frame_rotation_rad);
        assert!((d - 1.0).norm() < 1e-10, "{d}");
    }
    // OperatingPoint::converter_power agrees.
    for (a, b) in op.converter_power().iter().zip(&expect) {
        assert!((a - b).norm() < P_TOL);
    }
}

#[test]
#[allow(clippy::approx_constant)] // 1.5707 is the paper's Im I_h,2 (34), not π/2.
fn explicit_point_takes_emf_magnitudes_from_the_power_flow() {
    let (g, op) = op_of(&shipped());
    let emf = emf_from_pf(&g, &op);
    for (k, (e, _)) in emf.iter().enumerate() {
        assert!((op.plant.e_mag_pu[k] - e.norm()).abs() < 1e-12);
    }
    // Pm := Pe(θ_ss, u_ss) computed here from the reduced network directly.
    let n = &op.plant.network;
    let vg: Vec<C64> = (0..4)
        .map(|k| C64::from_polar(op.plant.e_mag_pu[k], op.x_ss[k]))
        .collect();
    let ih = [C64::new(2.4017, -0.2561), C64::new(-1.7471, 1.5707)];
    for k in 0..4 {
        let i: C64 = vg
            .iter()
            .enumerate()
            .map(|(j, e)| n.mg1[(k, j)] * e)
            .sum::<C64>()
            + ih.iter()
                .enumerate()
                .map(|(m, c)| n.mg2[(k, m)] * c)
                .sum::<C64>();
        let pe = (vg[k] * i.conj()).re;
        assert!((op.plant.pm_pu[k] - pe).abs() < 1e-12);
    }
}

#[test]
fn inertia_is_converted_to_the_system_base() {
    // M = 2H·S_mach/(S_base·ω_s): G1 with H = 6.5 s on 900 MVA, 100 MVA base, 60 Hz.
    let (_, op) = op_of(&shipped());
    let m1 = 2.0 * 6.5 * 900.0 / (100.0 * 2.0 * std::f64::consts::PI * 60.0);
    assert!((op.plant.inertia_pu_s2[0] - m1).abs() < 1e-15);
    let m3 = 2.0 * 6.175 * 9.0 / (2.0 * std::f64::consts::PI * 60.0);
    assert!((op.plant.inertia_pu_s2[2] - m3).abs() < 1e-15);
}

#[test]
fn documented_example_parses_and_has_an_operating_point() {
    let g = Grid::from_json(include_str!("../../docs/examples/two_machine.json"))
        .expect("docs/examples/two_machine.json parses");
    assert_eq!((g.generators.len(), g.n_converters()), (2, 2));
    let op = operating_point::compute(&g).expect("operating point");
    assert!(f_inf(&op) < F_TOL);
    assert_eq!(op.x_ss[0], 0.0);
    // 50 MW west → east, 10 MVAr injected at the east end.
    let expect = [C64::new(-0.5, 0.0), C64::new(0.5, 0.1)];
    for (a, b) in op.converter_power().iter().zip(&expect) {
        assert!((a - b).norm() < P_TOL, "{a} vs {b}");
    }
}
