//! The grid.json keys for real grids, each checked against a hand calculation: phase
//! shifters, series capacitors, several machines on one bus, static generators, `status`,
//! PV reactive limits with PV→PQ switching, and the `import` key.

#![cfg(test)]

mod common;

use common::{grid, kundur_no_hvdc, shipped_power_flow};
use generator::GenError;
use generator::grid::Grid;
use generator::network::{Topology, bus_admittance};
use generator::powerflow::{self, PowerFlow};
use generator::powerflow_limits::{self, QLimit};
use generator::{linearise, operating_point, report};
use num_complex::Complex64 as C64;
use serde_json::{Value, json};

fn solve(g: &Grid) -> PowerFlow {
    powerflow::solve(g, &bus_admittance(g, &Topology::default())).expect("power flow")
}

fn bus_v(g: &Grid, pf: &PowerFlow, bus: u32) -> C64 {
    let i = g.bus_index()[&bus];
    pf.v[i]
}

/// A two-bus case: slack at bus 1 (1 pu, 0°), a PV static unit at bus 2 (1 pu) absorbing
/// `p_mw`, and one branch given as `branch` (a transformer or line object without ends).
fn two_bus(p_mw: f64, transformer: Value) -> Value {
    let mut t = transformer;
    t["from"] = json!(1);
    t["to"] = json!(2);
    json!({
        "system": {"base_mva": 100.0, "f_hz": 50.0},
        "buses": [{"id": 1}, {"id": 2}],
        "transformers": [t],
        "generators": [{"id": "G1", "bus": 1, "s_mva": 100.0, "h_s": 5.0,
                        "xd_prime_pu": 0.3, "v_set_pu": 1.0, "slack": true}],
        "static_generators": [{"id": "S2", "bus": 2, "p_mw": -p_mw, "v_set_pu": 1.0}]
    })
}

#[test]
fn phase_shifter_flow_matches_the_lossless_formula() {
    // MATPOWER's model with t = e^{jφ}, y = 1/(jx), |V1| = |V2| = 1:
    // S_f = (j/x)(1 − e^{j(θ1 − θ2 − φ)}), so P = sin(θ1 − θ2 − φ)/x and
    // Q_f = (1 − cos(θ1 − θ2 − φ))/x. With P = 0.5 pu, x = 0.1, φ = 10°:
    // θ2 = −φ − asin(0.05).
    let (x, phi_deg, p) = (0.1, 10.0_f64, 0.5);
    let g = grid(&two_bus(
        p * 100.0,
        json!({"r_pu": 0.0, "x_pu": x, "s_mva": 100.0, "shift_deg": phi_deg}),
    ));
    let pf = solve(&g);
    let theta2_expected = -phi_deg.to_radians() - (p * x).asin();
    let v2 = bus_v(&g, &pf, 2);
    assert!((v2.norm() - 1.0).abs() < 1e-12);
    assert!(
        (v2.arg() - theta2_expected).abs() < 1e-9,
        "θ2 = {} rad, expected {theta2_expected}",
        v2.arg()
    );
    let delta = -v2.arg() - phi_deg.to_radians();
    assert!(
        (pf.gen_p_pu[0] - p).abs() < 1e-9,
        "slack P {}",
        pf.gen_p_pu[0]
    );
    let q_f = (1.0 - delta.cos()) / x;
    assert!(
        (pf.gen_q_pu[0] - q_f).abs() < 1e-9,
        "slack Q {} vs {q_f}",
        pf.gen_q_pu[0]
    );
}

#[test]
fn off_nominal_complex_tap_admittance_is_matpowers() {
    // Yff = (ys + jb/2)/|t|², Yft = −ys/conj(t), Ytf = −ys/t, Ytt = ys + jb/2, on a
    // transformer base of 200 MVA (system base 100): z and b convert by the factor 2.
    let v = two_bus(
        10.0,
        json!({"r_pu": 0.02, "x_pu": 0.2, "b_pu": 0.1, "s_mva": 200.0,
               "tap_pu": 1.05, "shift_deg": -30.0}),
    );
    let g = grid(&v);
    let y = bus_admittance(&g, &Topology::default());
    let ys = 1.0 / (C64::new(0.02, 0.2) * 0.5);
    let jb2 = C64::new(0.0, 0.1 * 2.0 / 2.0);
    let t = C64::from_polar(1.05, (-30.0_f64).to_radians());
    let expected = [
        ((0, 0), (ys + jb2) / t.norm_sqr()),
        ((0, 1), -ys / t.conj()),
        ((1, 0), -ys / t),
        ((1, 1), ys + jb2),
    ];
    for ((i, j), e) in expected {
        assert!(
            (y[(i, j)] - e).norm() < 1e-12,
            "Y[{i},{j}] = {} vs {e}",
            y[(i, j)]
        );
    }
}

#[test]
fn series_capacitor_cancels_part_of_a_line() {
    // 1 —(x = 0.3)— 2 —(x = −0.1)— 3 with nothing at bus 2 is 1 —(x = 0.2)— 3.
    let base = |lines: Value, buses: Value, load_bus: u32| {
        json!({
            "system": {"base_mva": 100.0, "f_hz": 50.0},
            "buses": buses,
            "lines": lines,
            "loads": [{"bus": load_bus, "p_mw": 80.0, "q_mvar": 30.0}],
            "shunts": [{"bus": load_bus, "q_mvar": 5.0, "p_mw": -2.0}],
            "generators": [{"id": "G1", "bus": 1, "s_mva": 100.0, "h_s": 5.0,
                            "xd_prime_pu": 0.3, "v_set_pu": 1.02, "slack": true}]
        })
    };
    let with_cap = grid(&base(
        json!([{"from": 1, "to": 2, "r_pu": 0.0, "x_pu": 0.3},
               {"from": 2, "to": 3, "r_pu": 0.0, "x_pu": -0.1}]),
        json!([{"id": 1}, {"id": 2}, {"id": 3}]),
        3,
    ));
    let single = grid(&base(
        json!([{"from": 1, "to": 3, "r_pu": 0.0, "x_pu": 0.2}]),
        json!([{"id": 1}, {"id": 3}]),
        3,
    ));
    let (a, b) = (solve(&with_cap), solve(&single));
    let (va, vb) = (bus_v(&with_cap, &a, 3), bus_v(&single, &b, 3));
    assert!((va - vb).norm() < 1e-10, "{va} vs {vb}");
    // The negative shunt conductance is a 2 MW source at 1 pu: it is in Y as −0.02 pu.
    let y = bus_admittance(&single, &Topology::default());
    let i3 = single.bus_index()[&3];
    assert!((y[(i3, i3)] - C64::new(-0.02, 0.05 - 1.0 / 0.2)).norm() < 1e-12);
}

/// Kundur without links, G1 split into two identical halves on bus 1.
fn kundur_split_g1() -> Value {
    let mut v = kundur_no_hvdc();
    let g1 = v["generators"][0].clone();
    let mut a = g1.clone();
    let mut b = g1.clone();
    for (m, id) in [(&mut a, "G1a"), (&mut b, "G1b")] {
        m["id"] = json!(id);
        m["s_mva"] = json!(g1["s_mva"].as_f64().expect("s_mva") / 2.0);
        m["p_mw"] = json!(g1["p_mw"].as_f64().expect("p_mw") / 2.0);
    }
    let gens = v["generators"].as_array_mut().expect("array");
    gens[0] = a;
    gens.insert(1, b);
    v
}

#[test]
fn two_identical_machines_on_a_bus_are_one_with_parallel_reactance_and_summed_inertia() {
    // Two machines of S/2 each: X'd on the system base doubles per machine (parallel: the
    // original), M = 2 H S/(S_base ω_s) halves per machine (sum: the original). The split
    // model has the original's modes plus one intra-plant pair.
    let one = grid(&kundur_no_hvdc());
    let two = grid(&kundur_split_g1());
    let op1 = operating_point::compute(&one).expect("op");
    let op2 = operating_point::compute(&two).expect("op");
    for (a, b) in op1.power_flow.v.iter().zip(&op2.power_flow.v) {
        assert!((a - b).norm() < 1e-10);
    }
    // Each half produces half of G1's P and Q, and has G1's EMF.
    for k in [0, 1] {
        assert!((op2.power_flow.gen_p_pu[k] - op1.power_flow.gen_p_pu[0] / 2.0).abs() < 1e-9);
        assert!((op2.power_flow.gen_q_pu[k] - op1.power_flow.gen_q_pu[0] / 2.0).abs() < 1e-9);
        assert!((op2.plant.e_mag_pu[k] - op1.plant.e_mag_pu[0]).abs() < 1e-9);
    }
    let m1 = linearise::modes(&linearise::linearise(&op1).a).expect("modes");
    let m2 = linearise::modes(&linearise::linearise(&op2).a).expect("modes");
    assert_eq!(m2.len(), m1.len() + 2);
    for m in &m1 {
        let scale = 1.0 + m.re.hypot(m.im);
        let nearest = m2
            .iter()
            .map(|n| (n.re - m.re).hypot(n.im - m.im))
            .fold(f64::INFINITY, f64::min);
        assert!(
            nearest < 1e-6 * scale,
            "mode {} {} not in the split model",
            m.re,
            m.im
        );
    }
}

#[test]
fn static_pq_generator_is_a_negative_load_in_the_flow_and_the_model() {
    // A static unit injecting 100 MW + 20 MVAr at bus 7 is the load there reduced by as
    // much: the same voltages, and in the model the same load admittance.
    let mut with_unit = kundur_no_hvdc();
    with_unit["static_generators"] = json!([{"id": "W7", "bus": 7, "p_mw": 100.0, "q_mvar": 20.0}]);
    let mut reduced = kundur_no_hvdc();
    reduced["loads"][0]["p_mw"] = json!(967.0 - 100.0);
    reduced["loads"][0]["q_mvar"] = json!(100.0 - 20.0);
    let (ga, gb) = (grid(&with_unit), grid(&reduced));
    let (a, b) = (
        operating_point::compute(&ga).expect("op"),
        operating_point::compute(&gb).expect("op"),
    );
    for (x, y) in a.power_flow.v.iter().zip(&b.power_flow.v) {
        assert!((x - y).norm() < 1e-10);
    }
    assert!((a.power_flow.static_s_pu[0] - C64::new(1.0, 0.2)).norm() < 1e-12);
    for (x, y) in a.load_admittance_pu.iter().zip(&b.load_admittance_pu) {
        assert!((x - y).norm() < 1e-10, "{x} vs {y}");
    }
    let model = linearise::linearise(&a);
    let rep = report::model_report(&ga, &a, &model).expect("report");
    assert_eq!(rep.static_generators, 1);
    assert!(rep.to_text().contains("1 static generators"));
}

#[test]
fn out_of_service_elements_are_dropped_before_any_stage() {
    let mut v = kundur_no_hvdc();
    v["buses"]
        .as_array_mut()
        .expect("buses")
        .push(json!({"id": 99, "status": false}));
    v["lines"]
        .as_array_mut()
        .expect("lines")
        .push(json!({"from": 7, "to": 99, "r_pu": 0.0, "x_pu": 0.1, "status": false}));
    v["lines"]
        .as_array_mut()
        .expect("lines")
        .push(json!({"from": 7, "to": 8, "r_pu": 0.0, "x_pu": 0.01, "status": false}));
    v["loads"]
        .as_array_mut()
        .expect("loads")
        .push(json!({"bus": 8, "p_mw": 500.0, "status": false}));
    let g = grid(&v);
    let plain = grid(&kundur_no_hvdc());
    assert_eq!(g, plain);
}

#[test]
fn in_service_element_at_an_out_of_service_bus_is_an_error_naming_it() {
    let mut v = kundur_no_hvdc();
    v["buses"]
        .as_array_mut()
        .expect("buses")
        .push(json!({"id": 99, "status": false}));
    v["loads"]
        .as_array_mut()
        .expect("loads")
        .push(json!({"bus": 99, "p_mw": 5.0}));
    let e = Grid::from_json(&v.to_string()).expect_err("rejected");
    assert!(
        matches!(&e, GenError::Invalid { element, field: "bus", value, .. }
            if element == "loads[2] (bus 99)" && value == "99"),
        "{e}"
    );
    assert!(e.to_string().contains("out of service"), "{e}");
}

#[test]
fn isolated_bus_in_service_is_an_error_naming_it() {
    let mut v = kundur_no_hvdc();
    v["buses"]
        .as_array_mut()
        .expect("buses")
        .push(json!({"id": 99}));
    let e = Grid::from_json(&v.to_string()).expect_err("rejected");
    assert!(
        matches!(&e, GenError::Islands { islands } if islands.contains(&vec![99])),
        "{e}"
    );
}

/// Kundur without links with G2's Q limited to `q_max` MVAr.
fn kundur_g2_qmax(q_max: f64) -> Grid {
    let mut v = kundur_no_hvdc();
    v["generators"][1]["q_min_mvar"] = json!(-100.0);
    v["generators"][1]["q_max_mvar"] = json!(q_max);
    grid(&v)
}

#[test]
fn pv_bus_switches_to_pq_at_its_reactive_limit() {
    let free = grid(&kundur_no_hvdc());
    let pf_free = solve(&free);
    let q_free_mvar = pf_free.gen_q_pu[1] * 100.0;
    // A limit 50 MVAr below what G2 wants: the bus becomes PQ at the limit.
    let q_max = (q_free_mvar - 50.0).round();
    let g = kundur_g2_qmax(q_max);
    let ybus = bus_admittance(&g, &Topology::default());
    let pf = powerflow_limits::solve(&g, &ybus).expect("power flow with limits");
    assert!(
        (pf.gen_q_pu[1] * 100.0 - q_max).abs() < 1e-6,
        "Q2 = {}",
        pf.gen_q_pu[1] * 100.0
    );
    assert_eq!(pf.switched_to_pq.len(), 1);
    let sw = &pf.switched_to_pq[0];
    assert_eq!((sw.bus, sw.limit), (2, QLimit::Max));
    assert!((sw.q_mvar - q_max).abs() < 1e-9);
    assert!((sw.q_wanted_mvar - q_free_mvar).abs() < 1e-6);
    // The voltage it gives: lower than the set-point, and with the network equations met
    // at bus 2 (no load there): V2 conj((Y V)_2) = P2 + j q_max.
    let i2 = g.bus_index()[&2];
    let v2 = pf.v[i2];
    assert!(v2.norm() < 1.01 - 1e-3, "|V2| = {}", v2.norm());
    assert!((sw.v_pu - v2.norm()).abs() < 1e-12);
    let v = nalgebra::DVector::from_column_slice(&pf.v);
    let s2 = v2 * (&ybus * &v)[i2].conj();
    assert!(
        (s2 - C64::new(7.0, q_max / 100.0)).norm() < 1e-9,
        "S2 = {s2}"
    );
    // Other machines still hold their set-points.
    let i1 = g.bus_index()[&1];
    assert!((pf.v[i1].norm() - 1.03).abs() < 1e-9);
    // The operating point uses it, and inspect reports it.
    let op = operating_point::compute(&g).expect("op");
    assert_eq!(op.power_flow.switched_to_pq, pf.switched_to_pq);
    let rep = report::model_report(&g, &op, &linearise::linearise(&op)).expect("report");
    assert!(
        rep.to_text().contains("PV->PQ: 1 buses"),
        "{}",
        rep.to_text()
    );
    let js = serde_json::to_value(&rep).expect("json");
    assert_eq!(js["pv_to_pq"][0]["bus"], json!(2));
    assert_eq!(js["pv_to_pq"][0]["limit"], json!("max"));
}

#[test]
fn limits_that_do_not_bind_change_nothing() {
    let g = kundur_g2_qmax(1000.0);
    let ybus = bus_admittance(&g, &Topology::default());
    let pf = powerflow_limits::solve(&g, &ybus).expect("pf");
    assert!(pf.switched_to_pq.is_empty());
    assert_eq!(pf, solve(&g));
}

#[test]
fn q_min_above_q_max_is_rejected() {
    let mut v = kundur_no_hvdc();
    v["generators"][1]["q_min_mvar"] = json!(50.0);
    v["generators"][1]["q_max_mvar"] = json!(10.0);
    let e = Grid::from_json(&v.to_string()).expect_err("rejected");
    assert!(
        matches!(&e, GenError::Invalid { element, field: "q_max_mvar", .. }
            if element == "generators[1] (G2)"),
        "{e}"
    );
}

#[test]
fn units_at_one_bus_must_share_the_voltage_set_point() {
    let mut v = kundur_split_g1();
    v["generators"][1]["v_set_pu"] = json!(1.0);
    let e = Grid::from_json(&v.to_string()).expect_err("rejected");
    assert!(
        matches!(&e, GenError::Invalid { element, field: "v_set_pu", .. }
            if element == "generators[1] (G1b)"),
        "{e}"
    );
}

#[test]
fn import_key_is_accepted_and_ignored() {
    let mut v = shipped_power_flow();
    v["import"] = json!({"source": "case9.m", "format": "MATPOWER version 2",
                         "dropped": ["gen 3: status 0"], "approximated": [],
                         "defaults_used": ["H = 4 s"], "counts": {"buses": 9}});
    let mut g = grid(&v);
    assert_eq!(
        g.import.as_ref().map(|r| r.source.as_str()),
        Some("case9.m")
    );
    g.import = None;
    assert_eq!(g, grid(&shipped_power_flow()));
}
