//! The Kron-reduced network (paper (2)–(4), (25)) against a direct solve of the full
//! network equations, with the extended admittance matrix assembled in this test.

#![cfg(test)]

mod common;

use common::{Rng, bus_index, grid, kundur_no_hvdc, load_admittance, max_abs, shipped, ybus};
use generator::grid::Grid;
use generator::network::{Topology, bus_admittance};
use generator::operating_point::{self, OperatingPoint};
use nalgebra::{DMatrix, DVector};
use num_complex::Complex64 as C64;
use serde_json::{Value, json};

/// Relative agreement demanded between the reduced model and the full solve: both are
/// direct factorisations of matrices with condition numbers ~1e3, so ~1e-13 is typical.
const REL_TOL: f64 = 1e-10;

/// The extended network: buses, then one internal node per non-stiff machine.
struct Extended {
    y: DMatrix<C64>,
    /// EMF node of each machine.
    emf_node: Vec<usize>,
    /// Node of each converter end.
    conv_node: Vec<usize>,
}

fn extended(g: &Grid, v_pf: &[C64]) -> Extended {
    let nb = g.buses.len();
    let stiff = |m: &generator::grid::Generator| m.xd_prime_pu == 0.0 && m.ra_pu == 0.0;
    let n_int = g.generators.iter().filter(|m| !stiff(m)).count();
    let n = nb + n_int;
    let mut y = DMatrix::<C64>::zeros(n, n);
    let yb = ybus(g);
    let yl = load_admittance(g, v_pf);
    for i in 0..nb {
        for j in 0..nb {
            y[(i, j)] = yb[(i, j)];
        }
        y[(i, i)] += yl[i];
    }
    let mut emf_node = Vec::new();
    let mut next = nb;
    for m in &g.generators {
        let t = bus_index(g, m.bus);
        if stiff(m) {
            emf_node.push(t);
            continue;
        }
        // Machine impedance converted from its own rating to the system base.
        let z = C64::new(m.ra_pu, m.xd_prime_pu) * (g.system.base_mva / m.s_mva);
        let ym = z.inv();
        y[(next, next)] += ym;
        y[(t, t)] += ym;
        y[(next, t)] -= ym;
        y[(t, next)] -= ym;
        emf_node.push(next);
        next += 1;
    }
    let conv_node = g
        .hvdc
        .iter()
        .flat_map(|h| [bus_index(g, h.from_bus), bus_index(g, h.to_bus)])
        .collect();
    Extended {
        y,
        emf_node,
        conv_node,
    }
}

/// Solve the full network: EMF node voltages fixed to `vg`, `ih` injected at the converter
/// buses, no injection anywhere else. Returns (I_g, V_h).
fn full_solve(ext: &Extended, vg: &[C64], ih: &[C64]) -> (Vec<C64>, Vec<C64>) {
    let n = ext.y.nrows();
    let mut a = ext.y.clone();
    let mut rhs = DVector::<C64>::zeros(n);
    for (m, &node) in ext.conv_node.iter().enumerate() {
        rhs[node] += ih[m];
    }
    for (k, &node) in ext.emf_node.iter().enumerate() {
        for c in 0..n {
            a[(node, c)] = C64::new(0.0, 0.0);
        }
        a[(node, node)] = C64::new(1.0, 0.0);
        rhs[node] = vg[k];
    }
    let v = a.lu().solve(&rhs).expect("full network is solvable");
    let inj = &ext.y * &v;
    let ig = ext.emf_node.iter().map(|&n| inj[n]).collect();
    let vh = ext.conv_node.iter().map(|&n| v[n]).collect();
    (ig, vh)
}

fn rel_err(a: &[C64], b: &[C64]) -> f64 {
    let scale = b.iter().map(|z| z.norm()).fold(0.0, f64::max).max(1e-300);
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).norm())
        .fold(0.0, f64::max)
        / scale
}

fn op_of(v: &Value) -> (Grid, OperatingPoint) {
    let g = grid(v);
    let op = operating_point::compute(&g).expect("operating point");
    (g, op)
}

/// Compare the reduced matrices with the full solve for several random (V_g, I_h).
fn check_against_full(v: &Value, seed: u64) -> OperatingPoint {
    let (g, op) = op_of(v);
    let ext = extended(&g, &op.power_flow.v);
    let net = &op.plant.network;
    let (ng, nh) = (g.generators.len(), g.n_converters());
    assert_eq!(net.mg1.shape(), (ng, ng));
    assert_eq!(net.mg2.shape(), (ng, nh));
    assert_eq!(net.mh1.shape(), (nh, ng));
    assert_eq!(net.mh2.shape(), (nh, nh));
    let mut rng = Rng(seed);
    for _ in 0..5 {
        let vg: Vec<C64> = (0..ng).map(|_| rng.complex(1.2)).collect();
        let ih: Vec<C64> = (0..nh).map(|_| rng.complex(3.0)).collect();
        let (ig_full, vh_full) = full_solve(&ext, &vg, &ih);
        let vgv = DVector::from_vec(vg.clone());
        let ihv = DVector::from_vec(ih.clone());
        let ig = &net.mg1 * &vgv + &net.mg2 * &ihv;
        let vh = &net.mh1 * &vgv + &net.mh2 * &ihv;
        let e_i = rel_err(ig.as_slice(), &ig_full);
        assert!(e_i < REL_TOL, "I_g relative error {e_i:e}");
        if nh > 0 {
            let e_v = rel_err(vh.as_slice(), &vh_full);
            assert!(e_v < REL_TOL, "V_h relative error {e_v:e}");
        }
    }
    op
}

/// Reciprocity: Y is complex symmetric (no phase shifters), so is its Kron reduction:
/// M_g1 = M_g1ᵀ, M_h2 = M_h2ᵀ and M_h1 = −M_g2ᵀ.
fn check_reciprocity(op: &OperatingPoint) {
    let n = &op.plant.network;
    let s = max_abs(&n.mg1).max(1.0);
    assert!(max_abs(&(&n.mg1 - n.mg1.transpose())) < 1e-12 * s);
    assert!(max_abs(&(&n.mh2 - n.mh2.transpose())) < 1e-12 * s);
    assert!(max_abs(&(&n.mh1 + n.mg2.transpose())) < 1e-12 * s);
}

#[test]
fn bus_admittance_matches_independent_assembly() {
    let mut v = shipped();
    // An off-nominal tap exercises the asymmetric-looking transformer stamps.
    v["transformers"][2]["tap_pu"] = json!(0.95);
    v["shunts"][1]["p_mw"] = json!(3.0);
    let g = grid(&v);
    let theirs = bus_admittance(&g, &Topology::default());
    let mine = ybus(&g);
    assert!(max_abs(&(&theirs - &mine)) < 1e-12 * max_abs(&mine));
    // Two entries by hand. Y(7,8): two circuits of 0.011 + j0.11 in parallel.
    let (i7, i8) = (bus_index(&g, 7), bus_index(&g, 8));
    let y78 = -2.0 / C64::new(0.011, 0.11);
    assert!((theirs[(i7, i8)] - y78).norm() < 1e-12);
    // Y(1,1): j0.15 on 900 MVA = j0.15/9 on 100 MVA, alone at bus 1 → −j60.
    let i1 = bus_index(&g, 1);
    assert!((theirs[(i1, i1)] - C64::new(0.0, -60.0)).norm() < 1e-9);
}

#[test]
fn network_with_loads_matches_independent_assembly() {
    let (g, op) = op_of(&shipped());
    let mut mine = ybus(&g);
    for (k, y) in load_admittance(&g, &op.power_flow.v)
        .into_iter()
        .enumerate()
    {
        mine[(k, k)] += y;
    }
    assert!(max_abs(&(&op.y_net.to_dense() - &mine)) < 1e-12 * max_abs(&mine));
}

#[test]
fn kundur_with_one_link_matches_full_solve() {
    let op = check_against_full(&shipped(), 0x1234_5678_9abc_def1);
    check_reciprocity(&op);
}

#[test]
fn grid_without_converters_reduces_to_machines_only() {
    let op = check_against_full(&kundur_no_hvdc(), 42);
    let n = &op.plant.network;
    assert_eq!(n.mg2.shape(), (4, 0));
    assert_eq!(n.mh1.shape(), (0, 4));
    assert_eq!(n.mh2.shape(), (0, 0));
    assert_eq!(op.u_ss.len(), 0);
    check_reciprocity(&op);
}

#[test]
fn kundur_with_two_links_matches_full_solve() {
    let mut v = shipped();
    v["operating_point"] = json!({"kind": "power_flow"});
    v["hvdc"][0]["p_mw"] = json!(150.0);
    let mut second = v["hvdc"][0].clone();
    second["id"] = json!("HVDC2");
    second["from_bus"] = json!(6);
    second["to_bus"] = json!(10);
    second["p_mw"] = json!(-80.0);
    second["q_to_mvar"] = json!(25.0);
    v["hvdc"].as_array_mut().expect("array").push(second);
    let op = check_against_full(&v, 7);
    assert_eq!(op.plant.network.mh2.shape(), (4, 4));
    check_reciprocity(&op);
}

#[test]
fn stiff_source_uses_its_terminal_bus_as_emf_node() {
    let mut v = shipped();
    v["generators"][2]["xd_prime_pu"] = json!(0.0);
    v["generators"][2]["ra_pu"] = json!(0.0);
    check_against_full(&v, 99);
}

#[test]
fn off_nominal_tap_breaks_nothing() {
    // With a tap Y is still symmetric (Y_ft = Y_tf = −y/t); the reduction must still agree.
    let mut v = shipped();
    v["transformers"][0]["tap_pu"] = json!(1.04);
    let op = check_against_full(&v, 3);
    check_reciprocity(&op);
}

#[test]
fn injected_current_raises_the_local_voltage_most() {
    // Physics: M_h2 is the driving-point/transfer impedance seen by the converters; for
    // this mostly inductive network its diagonal has a positive real and imaginary part
    // and dominates the transfer term between buses 7 and 9, which are 2 × 0.11 pu apart.
    let (_, op) = op_of(&shipped());
    let z = &op.plant.network.mh2;
    for k in 0..2 {
        assert!(z[(k, k)].re > 0.0 && z[(k, k)].im > 0.0, "{}", z[(k, k)]);
    }
    assert!(z[(0, 0)].norm() > z[(0, 1)].norm());
    assert!(z[(1, 1)].norm() > z[(1, 0)].norm());
}
