//! Zero scheduled transfer on every link, a `power_flow` operating point and the default
//! weights (q_angle = 0): the rigid rotation of all machine angles is a mode at 0 that Q̄
//! does not see. The design adds the centre-of-inertia angle weight
//! (`generator::design::state_weight`) and succeeds, on the shipped grid and on IEEE 39
//! with two links; without that weight the same DARE fails.

#![cfg(test)]

use generator::design::{self, COI_ANGLE_WEIGHT_PER_Q_SPEED, RIGID_MODE_TOL};
use generator::grid::Grid;
use generator::{discretise, linearise, lqr, operating_point};
use nalgebra::DMatrix;
use serde_json::{Value, json};

fn repo_json(rel: &str) -> Value {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(rel);
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).expect("JSON")
}

/// The grid with zero transfer on every link at the power-flow point; everything else
/// (the controller section, `region_samples` included) as shipped.
fn zero_transfer(mut v: Value) -> Value {
    for h in v["hvdc"].as_array_mut().expect("links") {
        h["p_mw"] = json!(0.0);
        h["q_from_mvar"] = json!(0.0);
        h["q_to_mvar"] = json!(0.0);
    }
    v["operating_point"] = json!({"kind": "power_flow"});
    v
}

fn check(v: &Value, name: &str) {
    let grid = Grid::from_json(&v.to_string()).expect("grid");
    assert_eq!(grid.controller.q_angle, 0.0, "{name}: the default q_angle");
    let op = operating_point::compute(&grid).expect("operating point");
    assert!(op.u_ss.amax() < 1e-9, "{name}: zero converter current");
    let cont = linearise::linearise(&op);
    // The rigid rotation is an eigenvector of Â at 0: every speed row of Â sums to 0 over
    // the angle columns (written out here, not through the code under test).
    let ng = cont.a.nrows() / 2;
    let a_norm = cont.a.abs().column_sum().max();
    for r in ng..2 * ng {
        let sum: f64 = (0..ng).map(|c| cont.a[(r, c)]).sum();
        assert!(
            sum.abs() <= RIGID_MODE_TOL * a_norm,
            "{name}: row {r} sums to {sum}"
        );
    }
    let spec = &grid.controller;
    let disc = discretise::discretise(&cont, spec).expect("discretise");
    let r = DMatrix::identity(cont.b.ncols(), cont.b.ncols()) * spec.r_input;
    // The grid's own diagonal Q̄ fails (the defect), ...
    let q_plain = DMatrix::from_fn(2 * ng, 2 * ng, |i, j| match (i == j, i < ng) {
        (true, true) => spec.q_angle,
        (true, false) => spec.q_speed,
        _ => 0.0,
    });
    let e = lqr::terminal_weight(&disc.a, &disc.b, &q_plain, &r).expect_err("plain Q fails");
    assert!(e.to_string().contains("not detectable"), "{name}: {e}");
    // ... the design's Q̄ is that plus w·c cᵀ with c_i = M_i / ΣM, and the DARE succeeds.
    let (q, w) = design::state_weight(&grid, &op, &cont);
    let w = w.expect("COI weight applied");
    assert_eq!(w, COI_ANGLE_WEIGHT_PER_Q_SPEED * spec.q_speed);
    let m = &op.plant.inertia_pu_s2;
    let total: f64 = m.iter().sum();
    for i in 0..2 * ng {
        for j in 0..2 * ng {
            let extra = if i < ng && j < ng {
                w * m[i] * m[j] / (total * total)
            } else {
                0.0
            };
            assert!(
                (q[(i, j)] - q_plain[(i, j)] - extra).abs() < 1e-15,
                "{name}: Q({i},{j})"
            );
        }
    }
    let t = lqr::terminal_weight(&disc.a, &disc.b, &q, &r).expect("DARE with the COI weight");
    assert!(t.closed_loop_spectral_radius < 1.0);
    // The whole design (exact penalties, condensing, cond(H) gate) goes through.
    let d = design::design(grid).unwrap_or_else(|e| panic!("{name}: design failed: {e}"));
    assert_eq!(d.coi_angle_weight, Some(w));
    assert!(d.qp.condition_number.is_finite());
}

#[test]
fn the_shipped_grid_designs_with_zero_transfer_and_default_weights() {
    let v = zero_transfer(serde_json::from_str(include_str!("../../grid.json")).expect("JSON"));
    check(&v, "shipped grid, zero transfer");
}

#[test]
fn ieee39_with_two_links_designs_with_zero_transfer_and_default_weights() {
    let v = zero_transfer(repo_json("scenarios/ieee39_2links/grid.json"));
    check(&v, "IEEE 39, 2 links, zero transfer");
}

#[test]
fn a_grid_with_transfer_keeps_the_diagonal_q() {
    // The shipped grid (explicit point, non-zero currents) and IEEE 39 with its 200 and
    // 150 MW transfers: no weight is added, so their designs are unchanged.
    for v in [
        serde_json::from_str::<Value>(include_str!("../../grid.json")).expect("JSON"),
        repo_json("scenarios/ieee39_2links/grid.json"),
    ] {
        let grid = Grid::from_json(&v.to_string()).expect("grid");
        let op = operating_point::compute(&grid).expect("op");
        let cont = linearise::linearise(&op);
        assert!(design::rigid_rotation_residual(&cont.a) > 1e3 * RIGID_MODE_TOL);
        let (q, w) = design::state_weight(&grid, &op, &cont);
        assert_eq!(w, None);
        assert_eq!(q, DMatrix::from_diagonal(&q.diagonal()));
    }
}
