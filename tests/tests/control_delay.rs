//! The generated controller with a control-signal delay c ≠ 0 (issue 10, item 4), in closed
//! loop against the nonlinear plant (`runtime::sim`, which applies every command c samples
//! after it was issued).
//!
//! For c = 1 and c = 2 the design is made in-process (`runtime::design_for` with the
//! `control_delay_samples` override; NP = d_max + c + 1 = 7, 8) and the generated code
//! (`generated::mpc::step`, built by `GeneratedMpc::from_design` exactly as
//! `runtime::run_scenario` builds it) runs it; the online clarabel MPC (an independent
//! nalgebra implementation of the same delay compensation and prediction) runs the same
//! design. The two loops must agree to the solver tolerance on every sample, and the
//! generated one must stabilise the grid.
//!
//! Numbers are printed: `cargo test -p e2e --test control_delay -- --nocapture`.

#![cfg(test)]

mod common_loop;

use common_loop::*;
use runtime::controllers::{ClarabelMpc, GeneratedMpc, LoopController};
use runtime::scenario::{DesignOverrides, Scenario};
use runtime::sim::Trace;

/// ‖x(10 s) − x_ss‖₂ that counts as converged (as `closed_loop.rs`: 0.02 from the 0.1 rad
/// start, Q̄ = diag(0, I) lets the angles return slowly).
const CONVERGED: f64 = 0.02;

/// Generated vs clarabel, states (rad, rad/s) on every sample of a 10 s run: the same
/// bound as `closed_loop.rs` for c = 0 (both solve the same QP each sample, clarabel to
/// 1e-10, the active-set solver exactly up to rounding).
const GENERATED_VS_CLARABEL: f64 = 1e-6;
/// Commands, pu (as `closed_loop.rs`).
const GENERATED_VS_CLARABEL_U_PU: f64 = 1e-5;

fn design_with_delay(c: usize) -> generator::pipeline::Designed {
    let overrides = DesignOverrides {
        angle_max_rad: None,
        control_delay_samples: Some(c),
        dc_power_balance: None,
    };
    let (designed, overridden) = runtime::design_for(GRID, &overrides).expect("design");
    assert!(overridden);
    assert_eq!(designed.design.discrete.control_delay_samples, c);
    assert_eq!(designed.design.discrete.a_pow.len(), 5 + c + 1, "NP");
    designed
}

fn simulate(
    designed: &generator::pipeline::Designed,
    s: &Scenario,
    c: &mut dyn LoopController,
) -> Trace {
    let t = runtime::sim::simulate(&designed.design, s, c).expect("simulate");
    check_box(&t);
    t
}

/// max over samples of |Δx| and |Δu| between two runs, with statuses compared too.
fn difference(a: &Trace, b: &Trace, same_status: bool) -> (f64, f64) {
    assert_eq!(a.rows.len(), b.rows.len());
    let (mut dx, mut du) = (0.0f64, 0.0f64);
    for (p, q) in a.rows.iter().zip(b.rows.iter()) {
        if same_status {
            assert_eq!((p.status, p.sample), (q.status, q.sample), "t = {}", p.t_s);
        }
        for (x, y) in p.x.iter().zip(q.x.iter()) {
            dx = dx.max((x - y).abs());
        }
        for (x, y) in p.command.iter().zip(q.command.iter()) {
            du = du.max((x - y).abs());
        }
    }
    (dx, du)
}

fn check_delay(c: usize) {
    let designed = design_with_delay(c);
    for name in ["mpc_dmax_1", "lossy_20pct_delay_100ms"] {
        let mut s = paper(name);
        s.design.control_delay_samples = Some(c);
        let mut generated = GeneratedMpc::from_design(&designed, false).expect("generated MPC");
        let g = simulate(&designed, &s, &mut generated);
        let mut clarabel = ClarabelMpc::new(&designed.design);
        let r = simulate(&designed, &s, &mut clarabel);
        let (dx, du) = difference(&g, &r, true);
        let m = runtime::metrics::metrics(&g);
        let (e5, e) = (error_at(&g, 5.0), final_error(&g));
        eprintln!(
            "c = {c}, {name}: generated vs clarabel max |Δx| {dx:.2e}, max |Δu| {du:.2e} pu; \
             generated: max |θ−θss| {:.4} rad, e(5 s) {e5:.3e}, e(10 s) {e:.3e}, statuses {:?}",
            m.max_angle_deviation_rad, m.status_counts
        );
        assert!(dx < GENERATED_VS_CLARABEL, "c = {c}, {name}: |Δx| = {dx}");
        assert!(
            du < GENERATED_VS_CLARABEL_U_PU,
            "c = {c}, {name}: |Δu| = {du}"
        );
        // Stabilised: converged and still shrinking (the open loop ends at ‖x−xss‖ > 1).
        assert!(e < CONVERGED, "c = {c}, {name}: final ‖x−xss‖ = {e}");
        assert!(
            e < 0.5 * e5,
            "c = {c}, {name}: e(10 s) = {e} vs e(5 s) = {e5}"
        );
        assert_eq!(m.input_box_violation_pu, 0.0);
        if name == "mpc_dmax_1" {
            // Every sample arrives fresh: every command is an optimal one of the QP.
            assert_eq!(m.status_counts.get("solved"), Some(&g.rows.len()));
        }
    }
}

#[test]
fn generated_mpc_with_control_delay_1_matches_clarabel_and_stabilises() {
    check_delay(1);
}

#[test]
fn generated_mpc_with_control_delay_2_matches_clarabel_and_stabilises() {
    check_delay(2);
}

#[test]
fn the_comparison_sees_a_controller_that_ignores_the_control_delay() {
    // The shipped controller (c = 0: its parameter is x̃(t_k), not x̃(t_{k+2})) on the plant
    // with c = 2: its loop must differ from the c = 2 controller's by far more than the
    // tolerance above, so that the agreement checked there is evidence of the prediction.
    let designed = design_with_delay(2);
    let mut s = paper("mpc_dmax_1");
    s.design.control_delay_samples = Some(2);
    let mut right = GeneratedMpc::from_design(&designed, false).expect("generated MPC");
    let a = simulate(&designed, &s, &mut right);
    let mut unaware = GeneratedMpc::shipped(false);
    let b = simulate(&designed, &s, &mut unaware);
    let (dx, du) = difference(&a, &b, false);
    eprintln!("c = 2 plant: c-aware vs c = 0 controller: max |Δx| {dx:.2e}, max |Δu| {du:.2e} pu");
    assert!(dx > 1e3 * GENERATED_VS_CLARABEL, "{dx}");
    assert!(du > 1e3 * GENERATED_VS_CLARABEL_U_PU, "{du}");
}

#[test]
fn every_accepted_control_delay_builds_a_generated_controller() {
    // The design accepts c < N (N = 10); the runtime instantiates the generated code for
    // each (c = 0 … 9), and one step on the steady state gives u_ss exactly.
    for c in [0, 3, runtime::controllers::MAX_CONTROL_DELAY_SAMPLES] {
        let designed = design_with_delay(c);
        let mut g = GeneratedMpc::from_design(&designed, false).expect("generated MPC");
        let x: Vec<f64> = designed.design.op.x_ss.iter().copied().collect();
        let out = g.step(&runtime::sim::Measurement {
            x,
            age_s: 0.0,
            arrived: true,
        });
        assert_eq!(out.status, "solved", "c = {c}");
        for (u, us) in out.command.iter().zip(designed.design.op.u_ss.iter()) {
            assert!((u - us).abs() < 1e-9, "c = {c}: {u} vs {us}");
        }
    }
    // c = N is refused by the design itself.
    let overrides = DesignOverrides {
        angle_max_rad: None,
        control_delay_samples: Some(10),
        dc_power_balance: None,
    };
    assert!(runtime::design_for(GRID, &overrides).is_err());
}
