//! The generator's gate on cond(H) of the condensed Hessian (`design::MAX_HESSIAN_CONDITION`,
//! 1e7: the range in which `tests/tests/maros_meszaros.rs` shows the embedded solver
//! reliable). The slack's weight 2γ = 2ρ against the input block sets cond(H) on the shipped
//! grid (4.7e5 with the chosen ρ ≈ 4.7e4), so a user-given angle penalty moves it.

#![cfg(test)]
#![allow(clippy::expect_used, clippy::panic)]

mod common_design;

use common_design::{try_design, with_controller};
use generator::design::MAX_HESSIAN_CONDITION;
use serde_json::json;

#[test]
fn hessian_above_the_gate_is_an_error() {
    // ρ = 1e7: cond(H) ≈ 2ρ / λ_min(H_UU) ≈ 1e8.
    let e = try_design(&with_controller(|c| {
        c["constraints"]["angle_penalty"] = json!(1e7);
    }))
    .expect_err("cond(H) above the gate");
    let msg = e.to_string();
    assert!(msg.contains("too ill-conditioned"), "{msg}");
    assert!(msg.contains("limit 1e7"), "{msg}");
}

#[test]
fn hessian_below_the_gate_is_accepted() {
    // ρ = 1e5: cond(H) ≈ 1e6.
    let d = try_design(&with_controller(|c| {
        c["constraints"]["angle_penalty"] = json!(1e5);
    }))
    .expect("cond(H) below the gate");
    let cond = d.qp.condition_number;
    assert!(
        cond > 1e5 && cond <= MAX_HESSIAN_CONDITION,
        "cond(H) = {cond:e}"
    );
}
