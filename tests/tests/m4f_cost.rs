//! The certified worst-case time on the Cortex-M4F (`generator::cost`, issue 10 item 3b):
//! the checked-in cost model, the worst case the generator reports for the shipped design,
//! the budget error and the ranges of `cpu_hz` and `budget_fraction`.
//!
//! `cargo test -p e2e --test m4f_cost -- --nocapture` prints the figures.

#![cfg(test)]

mod common_gen;

use common_gen::{SHIPPED, shipped_design};
use serde_json::{Value, json};

fn with_solver(key: &str, value: Value) -> String {
    let mut v: Value = serde_json::from_str(SHIPPED).expect("json");
    v["controller"]["solver"][key] = value;
    // Fewer certificate samples: these designs only need a cap, not the shipped one.
    if key != "certificate_samples" {
        v["controller"]["solver"]["certificate_samples"] = json!(1000);
    }
    v.to_string()
}

#[test]
fn the_shipped_worst_case_is_the_model_at_the_cap_with_a_full_working_set() {
    // The model file read here with serde_json, independently of `generator::cost`.
    let model: Value =
        serde_json::from_str(include_str!("../../generator/data/m4f_cost.json")).expect("json");
    let f = |k: &str| model[k].as_f64().expect(k);
    let designed = shipped_design();
    let (nz, nc) = (designed.design.qp.nz, designed.design.qp.nc());
    assert_eq!(
        (f("nz") as usize, f("nc") as usize),
        (nz, nc),
        "measured for the shipped size"
    );
    assert!(
        f("steps") >= 100.0 && f("iterations_max") >= 50.0,
        "{model}"
    );
    let cap = f64::from(designed.cap.cap);
    // The seed from the base guess: at most 7/8 of NZ entries (mpc::SEED_LIMIT_*).
    let s = (nz * 7 / 8) as f64;
    assert_eq!(
        s as usize,
        nz * generated::mpc::SEED_LIMIT_NUM / generated::mpc::SEED_LIMIT_DEN
    );
    let g = |k: &str| f(k).max(0.0);
    let expect =
        f("a") + f("b") * cap + f("c") * cap * nz as f64 + g("d") * s * s + g("e") * s * s * s;
    let w = generator::cost::worst_case(&designed.cap, nz, nc, 0.02, 168e6, 1.0)
        .expect("model applies");
    eprintln!("{}", w.summary(168e6));
    assert!((w.instructions - expect).abs() <= 1e-6 * expect);
    assert!((w.time_s - expect / 168e6).abs() <= 1e-12);
    assert_eq!(w.budget_s, 0.02);
    // The measured steps never exceed the model's prediction for the cap: the largest
    // measured step is below the certified figure.
    assert!(f("instructions_max") < w.instructions);
    // The preamble states it.
    let text = include_str!("../../generated/src/controller_f32.rs");
    assert!(text.contains(&format!("{:.3e} instructions", w.instructions)));
    // Another size: the model does not apply.
    assert!(generator::cost::worst_case(&designed.cap, nz + 40, nc, 0.02, 168e6, 1.0).is_none());
}

#[test]
fn a_worst_case_above_the_budget_is_an_error_saying_what_to_change() {
    // With this test's 1,000 certificate samples the cap is about 70 iterations, whose
    // certified cost (about 9.5 ms since the session-7 solver) fits T/2 but not T/5.
    let err = generator::pipeline::design(&with_solver("budget_fraction", json!(0.2)))
        .expect_err("the shipped solver's worst case exceeds T/5")
        .to_string();
    eprintln!("{err}");
    for needle in [
        "controller.solver",
        "budget_fraction",
        "horizon",
        "f32",
        "fewer rows",
        "ms",
    ] {
        assert!(err.contains(needle), "{needle}: {err}");
    }
    // A budget it fits (10 T) designs.
    let ok = generator::pipeline::design(&with_solver("budget_fraction", json!(10.0)));
    assert!(ok.is_ok(), "{:?}", ok.err());
}

#[test]
fn cpu_hz_and_budget_fraction_are_range_checked() {
    for (key, bad) in [
        ("cpu_hz", json!(0.0)),
        ("cpu_hz", json!(1e12)),
        ("budget_fraction", json!(0.0)),
        ("budget_fraction", json!(1000.0)),
    ] {
        let err = generator::pipeline::design(&with_solver(key, bad.clone()))
            .expect_err("rejected")
            .to_string();
        assert!(
            err.contains("controller.solver") && err.contains(key),
            "{key} = {bad}: {err}"
        );
    }
}

#[test]
fn the_default_budget_is_one_period_and_null_only_reports() {
    // Without the key the budget is 1.0·T (the default): on a CPU at 50 MHz the
    // certified worst case of this 1,000-sample design (cap ≈ 70, ≈ 1.9e6 cycles, 38 ms)
    // exceeds T = 20 ms.
    let mut v: Value = serde_json::from_str(SHIPPED).expect("json");
    let solver = v["controller"]["solver"]
        .as_object_mut()
        .expect("controller.solver");
    solver.remove("budget_fraction");
    solver.insert("certificate_samples".into(), json!(1000));
    solver.insert("cpu_hz".into(), json!(50e6));
    let slow = v.to_string();
    let grid = generator::grid::Grid::from_json(&slow).expect("grid");
    assert_eq!(grid.controller.solver.budget_fraction, Some(1.0));
    let err = generator::pipeline::design(&slow)
        .expect_err("over the default budget")
        .to_string();
    eprintln!("{err}");
    for needle in ["budget_fraction", "= 1", "cpu_hz", "horizon", "20.00 ms"] {
        assert!(err.contains(needle), "{needle}: {err}");
    }
    // `null`: reported, not gated.
    v["controller"]["solver"]["budget_fraction"] = Value::Null;
    let ok = generator::pipeline::design(&v.to_string());
    assert!(ok.is_ok(), "{:?}", ok.err());
}
