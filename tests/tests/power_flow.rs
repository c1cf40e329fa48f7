//! The base-case power flow of Kundur's two-area system (Example 12.6) against the book's
//! printed solution, and power balance checked from the voltages with the test's own
//! branch models.

#![cfg(test)]

mod common;

use common::{branches, bus_index, grid, shipped_power_flow, shunt_admittance};
use generator::network::{Topology, bus_admittance};
use generator::powerflow::{self, PowerFlow};
use num_complex::Complex64 as C64;

// The book prints the solution to 3 significant figures: a half-unit of the last digit is
// ±0.5 MVAr / ±0.5 MW / ±0.05°. The book's data are themselves rounded (line data to 4
// decimals, the slack angle to 0.1°) and its solution comes from another program, so the
// allowance is three half-units.
/// Reactive generation, MVAr.
const TOL_MVAR: f64 = 1.5;
/// Active generation, MW.
const TOL_MW: f64 = 1.5;
/// Terminal voltage angle, degrees.
const TOL_DEG: f64 = 0.15;
/// Terminal voltage magnitude: |V| of PV/slack buses is a set-point, exact up to the NR
/// tolerance (1e-10 pu of power ⇒ far below this).
const TOL_V_PU: f64 = 1e-9;

/// (generator id, terminal bus, P MW, Q MVAr, |V| pu, ∠V deg) from Kundur, Example 12.6.
const BOOK: [(&str, u32, f64, f64, f64, f64); 4] = [
    ("G1", 1, 700.0, 185.0, 1.03, 20.2),
    ("G2", 2, 700.0, 235.0, 1.01, 10.5),
    ("G3", 3, 719.0, 176.0, 1.03, -6.8),
    ("G4", 4, 700.0, 202.0, 1.01, -17.0),
];

fn kundur() -> (generator::grid::Grid, PowerFlow) {
    let g = grid(&shipped_power_flow());
    let y = bus_admittance(&g, &Topology::default());
    let pf = powerflow::solve(&g, &y).expect("power flow converges");
    (g, pf)
}

#[test]
fn kundur_generation_matches_the_book() {
    let (g, pf) = kundur();
    let sb = g.system.base_mva;
    for (k, (id, bus, p, q, vm, va)) in BOOK.iter().enumerate() {
        assert_eq!(g.generators[k].id, *id);
        let v = pf.v[bus_index(&g, *bus)];
        let (pg, qg) = (pf.gen_p_pu[k] * sb, pf.gen_q_pu[k] * sb);
        assert!((pg - p).abs() <= TOL_MW, "{id}: P = {pg} MW, book {p}");
        assert!((qg - q).abs() <= TOL_MVAR, "{id}: Q = {qg} MVAr, book {q}");
        assert!(
            (v.norm() - vm).abs() <= TOL_V_PU,
            "{id}: |V| = {}",
            v.norm()
        );
        let ang = v.arg().to_degrees();
        assert!(
            (ang - va).abs() <= TOL_DEG,
            "{id}: angle {ang}°, book {va}°"
        );
    }
}

#[test]
fn kundur_power_flow_converges_quickly() {
    let (_, pf) = kundur();
    // Newton–Raphson from a flat start on this well-conditioned case: quadratic convergence.
    assert!(pf.iterations <= 8, "{}", pf.iterations);
    assert!(pf.mismatch_pu < powerflow::PF_TOLERANCE_PU);
}

#[test]
fn a_warm_start_near_the_solution_converges_to_it_in_fewer_iterations() {
    // `powerflow::solve_warm` (the PV→PQ rounds after the first): from the solution with
    // every non-slack angle 5 % off and every PQ |V| 2 % low, the same solution to the
    // tolerance, in fewer iterations than the flat start; from the solution itself, none.
    let (g, flat) = kundur();
    let y = bus_admittance(&g, &Topology::default());
    let near: Vec<C64> = flat
        .v
        .iter()
        .map(|v| C64::from_polar(v.norm() * 0.98, v.arg() * 0.95))
        .collect();
    for (start, name, max_iterations) in [
        (&near, "near", flat.iterations - 1),
        (&flat.v, "at the solution", 0),
    ] {
        let warm = powerflow::solve_warm(&g, &y, powerflow::Start::Flat, start)
            .expect("warm start converges");
        assert!(warm.mismatch_pu < powerflow::PF_TOLERANCE_PU, "{name}");
        assert!(
            warm.iterations <= max_iterations,
            "{name}: {} iterations (flat start {})",
            warm.iterations,
            flat.iterations
        );
        for (k, (a, b)) in warm.v.iter().zip(&flat.v).enumerate() {
            assert!((a - b).norm() < 1e-9, "{name}: bus {k}: {a} vs {b}");
        }
        for (a, b) in warm.gen_q_pu.iter().zip(&flat.gen_q_pu) {
            assert!((a - b).abs() < 1e-8, "{name}: Q {a} vs {b}");
        }
    }
}

#[test]
fn an_unusable_warm_start_gives_the_flat_start_result() {
    // Non-finite voltages (the iteration fails at once) or the wrong length: the result is
    // that of the flat start, to the bit.
    let (g, flat) = kundur();
    let y = bus_admittance(&g, &Topology::default());
    let nan = vec![C64::new(f64::NAN, 0.0); flat.v.len()];
    for (warm_v, name) in [(&nan[..], "NaN"), (&flat.v[1..], "short")] {
        let pf = powerflow::solve_warm(&g, &y, powerflow::Start::Flat, warm_v)
            .expect("falls back to the flat start");
        assert_eq!(pf, flat, "{name}");
    }
}

/// Complex power injected into the network by each bus through branches and shunts,
/// from the test's own two-port models.
fn network_injection(g: &generator::grid::Grid, v: &[C64]) -> (Vec<C64>, C64) {
    let mut s = vec![C64::new(0.0, 0.0); v.len()];
    let mut losses = C64::new(0.0, 0.0);
    for b in branches(g) {
        let i_f = b.yff * v[b.f] + b.yft * v[b.t];
        let i_t = b.ytf * v[b.f] + b.ytt * v[b.t];
        let (s_f, s_t) = (v[b.f] * i_f.conj(), v[b.t] * i_t.conj());
        s[b.f] += s_f;
        s[b.t] += s_t;
        losses += s_f + s_t;
    }
    for (k, y) in shunt_admittance(g).into_iter().enumerate() {
        let ss = v[k] * (y * v[k]).conj();
        s[k] += ss;
        losses += ss;
    }
    (s, losses)
}

fn balance_check(value: serde_json::Value) {
    let g = grid(&value);
    let y = bus_admittance(&g, &Topology::default());
    let pf = powerflow::solve(&g, &y).expect("power flow");
    let sb = g.system.base_mva;
    let (s_net, losses) = network_injection(&g, &pf.v);
    // Per bus: generation + converter injection = load + what flows into the network.
    let mut gen_bus = vec![C64::new(0.0, 0.0); g.buses.len()];
    for (k, machine) in g.generators.iter().enumerate() {
        gen_bus[bus_index(&g, machine.bus)] += C64::new(pf.gen_p_pu[k], pf.gen_q_pu[k]);
    }
    let mut load_bus = vec![C64::new(0.0, 0.0); g.buses.len()];
    for l in &g.loads {
        load_bus[bus_index(&g, l.bus)] += C64::new(l.p_mw, l.q_mvar) / sb;
    }
    let mut conv_bus = vec![C64::new(0.0, 0.0); g.buses.len()];
    let mut total_conv = C64::new(0.0, 0.0);
    for h in &g.hvdc {
        // Sign convention: injections into the network; the from end absorbs p_mw.
        let sf = C64::new(-h.p_mw, h.q_from_mvar) / sb;
        let st = C64::new(h.p_mw, h.q_to_mvar) / sb;
        conv_bus[bus_index(&g, h.from_bus)] += sf;
        conv_bus[bus_index(&g, h.to_bus)] += st;
        total_conv += sf + st;
    }
    for k in 0..g.buses.len() {
        let r = gen_bus[k] + conv_bus[k] - load_bus[k] - s_net[k];
        assert!(r.norm() < 1e-8, "bus {}: mismatch {r}", g.buses[k].id);
    }
    let total_gen: C64 = gen_bus.iter().sum();
    let total_load: C64 = load_bus.iter().sum();
    let r = total_gen + total_conv - total_load - losses;
    assert!(r.norm() < 1e-8, "total balance {r}");
    // Series losses are positive and a small fraction of the transfer.
    assert!(
        losses.re > 0.0 && losses.re < 0.05 * total_load.re,
        "{losses}"
    );
}

#[test]
fn kundur_power_balance_from_voltages() {
    balance_check(shipped_power_flow());
}

#[test]
fn power_balance_with_a_scheduled_hvdc_transfer_and_a_tap() {
    let mut v = shipped_power_flow();
    v["hvdc"][0]["p_mw"] = serde_json::json!(200.0);
    v["hvdc"][0]["q_from_mvar"] = serde_json::json!(30.0);
    v["hvdc"][0]["q_to_mvar"] = serde_json::json!(-20.0);
    v["transformers"][1]["tap_pu"] = serde_json::json!(1.05);
    v["shunts"][0]["p_mw"] = serde_json::json!(5.0);
    balance_check(v);
}

#[test]
fn hvdc_transfer_relieves_the_slack() {
    // Physics: 200 MW sent from area 1 (bus 7) to area 2 (bus 9) through the lossless
    // link instead of the lossy tie: the slack (G3, area 2) generates less, by about the
    // tie-line losses saved; certainly by less than 200 MW and by more than 0.
    let (_, base) = kundur();
    let mut v = shipped_power_flow();
    v["hvdc"][0]["p_mw"] = serde_json::json!(200.0);
    let g = grid(&v);
    let pf = powerflow::solve(&g, &bus_admittance(&g, &Topology::default())).expect("pf");
    let d = (base.gen_p_pu[2] - pf.gen_p_pu[2]) * g.system.base_mva;
    assert!(d > 0.0 && d < 200.0, "slack change {d} MW");
}
