//! AC-voltage control of a converter end (`hvdc[].ac_voltage_from` / `ac_voltage_to`,
//! PSS/E's VSC MODE 1) on the shipped Kundur grid at its power-flow point:
//! * the end's bus holds the set-point, and the converter (not a machine) supplies the Q;
//! * scheduling that Q as a fixed `q_from_mvar` instead gives the same power flow (the
//!   voltage control is exactly a PV bus whose reactive generation is the converter's);
//! * at a reactive limit the bus becomes PQ with the converter at the limit and |V| on the
//!   limit's side of the set-point, and the report names the bus;
//! * the operating point's converter current carries that Q (I_h = conj(S_h / V_h));
//! * bad values are refused with the element, field and value.

#![cfg(test)]

mod common;

use common::{bus_index, grid, shipped_power_flow};
use generator::network::{Topology, bus_admittance};
use generator::powerflow::PowerFlow;
use generator::powerflow_limits;
use serde_json::{Value, json};

fn solve(v: &Value) -> (generator::grid::Grid, PowerFlow) {
    let g = grid(v);
    let y = bus_admittance(&g, &Topology::default());
    let pf = powerflow_limits::solve(&g, &y).expect("power flow converges");
    (g, pf)
}

fn with_control(v_set_pu: f64, q_max_mvar: Option<f64>) -> Value {
    let mut v = shipped_power_flow();
    let mut c = json!({ "v_set_pu": v_set_pu });
    if let Some(q) = q_max_mvar {
        c["q_max_mvar"] = json!(q);
    }
    v["hvdc"][0]["ac_voltage_from"] = c;
    v
}

#[test]
fn the_converter_holds_its_bus_at_the_set_point() {
    let (g0, pf0) = solve(&shipped_power_flow());
    let bus = g0.hvdc[0].from_bus;
    let i = bus_index(&g0, bus);
    let v0 = pf0.v[i].norm();
    // A set-point 0.02 pu above the uncontrolled voltage needs a positive injection.
    let v_set = v0 + 0.02;
    let (g, pf) = solve(&with_control(v_set, None));
    assert!(
        (pf.v[i].norm() - v_set).abs() < 1e-9,
        "|V| = {}",
        pf.v[i].norm()
    );
    let q_conv = pf.converter_s_pu[0].im * g.system.base_mva;
    assert!(q_conv > 1.0, "converter Q = {q_conv} MVAr");
    // The to end and the active powers are as scheduled.
    assert_eq!(pf.converter_s_pu[1], pf0.converter_s_pu[1]);
    assert_eq!(pf.converter_s_pu[0].re, pf0.converter_s_pu[0].re);
    // No static generator appears in the result (the regulator is the converter's).
    assert_eq!(pf.static_s_pu.len(), g.static_generators.len());
    assert!(pf.switched_to_pq.is_empty());

    // The same Q scheduled as a fixed injection gives the same power flow.
    let mut fixed = shipped_power_flow();
    fixed["hvdc"][0]["q_from_mvar"] = json!(q_conv);
    let (_, pf_fixed) = solve(&fixed);
    for (k, (a, b)) in pf.v.iter().zip(&pf_fixed.v).enumerate() {
        assert!((a - b).norm() < 1e-8, "bus index {k}: {a} vs {b}");
    }
    for (a, b) in pf.gen_q_pu.iter().zip(&pf_fixed.gen_q_pu) {
        assert!((a - b).abs() < 1e-8);
    }
}

#[test]
fn at_its_reactive_limit_the_bus_is_pq() {
    let (g0, pf0) = solve(&shipped_power_flow());
    let bus = g0.hvdc[0].from_bus;
    let i = bus_index(&g0, bus);
    let v_set = pf0.v[i].norm() + 0.02;
    let (_, pf_free) = solve(&with_control(v_set, None));
    let base = g0.system.base_mva;
    let q_wanted = pf_free.converter_s_pu[0].im * base;
    let q_max = 0.5 * q_wanted;
    let (_, pf) = solve(&with_control(v_set, Some(q_max)));
    let q = pf.converter_s_pu[0].im * base;
    assert!(
        (q - q_max).abs() < 1e-9,
        "Q = {q} MVAr at the limit {q_max}"
    );
    let v = pf.v[i].norm();
    assert!(
        v < v_set - 1e-4,
        "|V| = {v} should stay below the set-point {v_set}"
    );
    assert!(v > pf0.v[i].norm(), "half the Q still raises |V|");
    let sw = pf
        .switched_to_pq
        .iter()
        .find(|s| s.bus == bus)
        .expect("the converter bus is reported");
    assert!((sw.q_mvar - q_max).abs() < 1e-9);
    assert!((sw.q_wanted_mvar - q_wanted).abs() < 1e-3 * q_wanted.abs());
}

#[test]
fn the_operating_point_current_carries_the_converter_q() {
    let (g, pf) = solve(&with_control(1.0, None));
    let op = generator::operating_point::compute(&g).expect("operating point");
    // |I_h| of the from end = |S_h| / |V_h|, with S_h's Q from the voltage control.
    let nh = g.n_converters();
    let i_mag = (op.u_ss[0].powi(2) + op.u_ss[nh].powi(2)).sqrt();
    let i = bus_index(&g, g.hvdc[0].from_bus);
    let expected = pf.converter_s_pu[0].norm() / pf.v[i].norm();
    assert!(
        (i_mag - expected).abs() < 1e-9,
        "|I_h| = {i_mag}, |S|/|V| = {expected}"
    );
    let (g0, _) = solve(&shipped_power_flow());
    let op0 = generator::operating_point::compute(&g0).expect("operating point");
    assert!(
        (op0.u_ss[nh] - op.u_ss[nh]).abs() > 1e-3,
        "the Q moved Im I_h"
    );
}

#[test]
fn bad_values_are_refused_by_name() {
    let cases: [(Value, &str, &str); 3] = [
        (with_control(2.0, None), "v_set_pu", "2"),
        (
            {
                let mut v = with_control(1.0, Some(10.0));
                v["hvdc"][0]["ac_voltage_from"]["q_min_mvar"] = json!(20.0);
                v
            },
            "q_min_mvar",
            "20",
        ),
        (
            {
                let mut v = with_control(1.0, None);
                v["hvdc"][0]["q_from_mvar"] = json!(5.0);
                v
            },
            "q_from_mvar",
            "5",
        ),
    ];
    for (v, field, value) in cases {
        let e = generator::grid::Grid::from_json(&v.to_string())
            .expect_err("refused")
            .to_string();
        assert!(
            e.contains("HVDC1") && e.contains(field) && e.contains(value),
            "{e}"
        );
    }
    let mut v = with_control(1.0, None);
    v["hvdc"][0]["ac_voltage_from"]["v_set"] = json!(1.0);
    let e = generator::grid::Grid::from_json(&v.to_string())
        .expect_err("unknown key")
        .to_string();
    assert!(e.contains("v_set"), "{e}");
}
