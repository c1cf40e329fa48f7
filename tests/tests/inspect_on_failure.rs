//! `generator inspect` reports the model and its modes even when the design fails
//! (`generator::report::inspect`, which the binary prints): the modes are what explains a
//! failing design.

#![cfg(test)]

use generator::grid::Grid;
use generator::report;
use serde_json::{Value, json};

fn shipped() -> Value {
    serde_json::from_str(include_str!("../../grid.json")).expect("JSON")
}

fn inspect(v: &Value) -> report::Inspection {
    let grid = Grid::from_json(&v.to_string()).expect("grid validates");
    report::inspect(grid, &generator::design::no_progress).expect("model stages succeed")
}

#[test]
fn inspect_prints_the_modes_when_the_dare_fails() {
    // Zero transfer at the power-flow point with no weight at all on the angles nor the
    // speeds: the rigid rotation is a mode at 0 (discrete 1) that nothing observes, so the
    // DARE fails, and the report still holds the model and that mode.
    let mut v = shipped();
    for h in v["hvdc"].as_array_mut().expect("links") {
        h["p_mw"] = json!(0.0);
    }
    v["operating_point"] = json!({"kind": "power_flow"});
    v["controller"]["q_speed"] = json!(0.0);
    let ins = inspect(&v);
    let e = ins.design.as_ref().expect_err("the design fails");
    assert!(e.to_string().contains("DARE"), "{e}");
    let ng = 4;
    assert_eq!(ins.model.eigenvalues.len(), 2 * ng);
    assert!(
        ins.model
            .eigenvalues
            .iter()
            .any(|m| m.re.abs() < 1e-6 && m.im.abs() < 1e-6),
        "the mode at 0 is reported"
    );
    let text = ins.to_text();
    assert!(text.contains("Continuous eigenvalues"), "{text}");
    assert!(
        text.contains("Design failed:") && text.contains("DARE"),
        "{text}"
    );
    let j = ins.to_json();
    assert_eq!(j["design"], Value::Null);
    assert!(
        j["design_error"]
            .as_str()
            .is_some_and(|s| s.contains("DARE"))
    );
    assert_eq!(
        j["model"]["eigenvalues"].as_array().map(Vec::len),
        Some(2 * ng)
    );
}

#[test]
fn inspect_prints_the_model_when_the_design_work_is_too_large() {
    let mut v = shipped();
    v["controller"]["horizon"] = json!(30);
    v["controller"]["solver"]["region_samples"] = json!(5000);
    let ins = inspect(&v);
    let e = ins.design.as_ref().expect_err("over the design-work limit");
    assert!(e.to_string().contains("region_samples"), "{e}");
    assert_eq!(ins.model.generators.len(), 4);
    assert!(ins.to_text().contains("Design failed:"));
}

#[test]
fn inspect_of_a_grid_without_links_is_modal_analysis_only() {
    let mut v = shipped();
    v.as_object_mut().expect("object").remove("hvdc");
    v["operating_point"] = json!({"kind": "power_flow"});
    let ins = inspect(&v);
    assert!(matches!(ins.design, Ok(None)));
    assert!(ins.to_text().contains("modal analysis only"));
}
