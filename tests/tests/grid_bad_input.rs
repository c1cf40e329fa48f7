//! Bad `grid.json` input: every case is reported as the right `GenError` variant whose
//! message names the element, the field and the value (or line and column for parse
//! errors), and nothing panics. Also keeps `docs/grid-json.md` honest.

#![cfg(test)]

mod common;

use common::{SHIPPED, numeric_pointers, shipped};
use generator::GenError;
use generator::grid::Grid;
use generator::operating_point;
use serde_json::{Value, json};

/// Parse the text, expecting a grid-stage error.
fn parse_err(text: &str) -> GenError {
    match Grid::from_json(text) {
        Ok(_) => panic!("expected an error, the grid was accepted"),
        Err(e) => e,
    }
}

/// Serialise (pretty, so that line numbers are meaningful) and parse.
fn pretty(v: &Value) -> String {
    serde_json::to_string_pretty(v).expect("serialise")
}

/// 1-based number of the first line of `text` that contains `needle`.
fn line_of(text: &str, needle: &str) -> usize {
    text.lines()
        .position(|l| l.contains(needle))
        .map(|k| k + 1)
        .unwrap_or_else(|| panic!("{needle} not in text"))
}

/// Expect `GenError::Invalid` with these element, field and value, all named in the message.
fn expect_invalid(v: &Value, element: &str, field: &str, value: &str) -> String {
    let e = parse_err(&v.to_string());
    let msg = e.to_string();
    match &e {
        GenError::Invalid {
            element: el,
            field: f,
            value: val,
            ..
        } => {
            assert_eq!(el, element, "{msg}");
            assert_eq!(*f, field, "{msg}");
            assert_eq!(val, value, "{msg}");
        }
        other => panic!("expected Invalid, got {other:?}"),
    }
    assert!(msg.contains(element), "{msg}");
    assert!(msg.contains(&format!("`{field}`")), "{msg}");
    assert!(msg.contains(&format!("= {value}")), "{msg}");
    msg
}

/// Expect a serde error at the given 1-based line, with `what` in the message.
fn expect_json_error(text: &str, line: usize, what: &str) {
    let e = parse_err(text);
    let msg = e.to_string();
    match &e {
        GenError::Json(j) => assert_eq!(j.line(), line, "{msg}"),
        other => panic!("expected Json, got {other:?}"),
    }
    assert!(msg.contains(what), "{msg}");
    assert!(msg.contains(&format!("line {line} column")), "{msg}");
}

/// Parse (must succeed) and compute the operating point (must fail).
fn model_err(v: &Value) -> GenError {
    let grid = Grid::from_json(&v.to_string()).expect("grid-stage validation passes");
    match operating_point::compute(&grid) {
        Ok(_) => panic!("expected a model-stage error"),
        Err(e) => e,
    }
}

#[test]
fn shipped_grid_is_accepted() {
    // The baseline every mutation starts from must itself be fine, or the cases below
    // would pass for the wrong reason.
    let grid = Grid::from_json(SHIPPED).expect("shipped grid");
    operating_point::compute(&grid).expect("operating point");
}

#[test]
fn malformed_json_reports_line_and_column() {
    let needle = "\"f_hz\": 60.0";
    let line = line_of(SHIPPED, needle);
    let text = SHIPPED.replacen(needle, "\"f_hz\": 60.0 \"oops\"", 1);
    expect_json_error(&text, line, "expected `,` or `}`");
}

#[test]
fn truncated_json_is_an_error() {
    let text = &SHIPPED[..SHIPPED.len() / 2];
    let e = parse_err(text);
    assert!(matches!(e, GenError::Json(_)), "{e:?}");
    assert!(e.to_string().contains("EOF"), "{e}");
}

#[test]
fn unknown_field_is_an_error() {
    let mut v = shipped();
    v["lines"][0]["xx_pu"] = json!(0.1);
    let text = pretty(&v);
    let line = line_of(&text, "\"xx_pu\"");
    expect_json_error(&text, line, "unknown field `xx_pu`");
}

#[test]
fn unknown_field_in_nested_controller_section_is_an_error() {
    let mut v = shipped();
    v["controller"]["constraints"]["angle_max_deg"] = json!(10.0);
    let text = pretty(&v);
    let line = line_of(&text, "\"angle_max_deg\"");
    expect_json_error(&text, line, "unknown field `angle_max_deg`");
}

#[test]
fn unknown_field_in_explicit_operating_point_is_an_error() {
    let mut v = shipped();
    v["operating_point"]["theta_deg"] = json!([0.0, 0.0, 0.0, 0.0]);
    let e = parse_err(&pretty(&v));
    assert!(matches!(e, GenError::Json(_)), "{e:?}");
    assert!(e.to_string().contains("theta_deg"), "{e}");
}

#[test]
fn unknown_operating_point_kind_is_an_error() {
    let mut v = shipped();
    v["operating_point"] = json!({"kind": "optimal_power_flow"});
    let e = parse_err(&pretty(&v));
    assert!(matches!(e, GenError::Json(_)), "{e:?}");
    assert!(e.to_string().contains("optimal_power_flow"), "{e}");
}

#[test]
fn missing_required_field_is_an_error() {
    let mut v = shipped();
    v["generators"][1]
        .as_object_mut()
        .expect("object")
        .remove("h_s");
    let text = pretty(&v);
    let e = parse_err(&text);
    let msg = e.to_string();
    let GenError::Json(j) = &e else {
        panic!("expected Json, got {e:?}")
    };
    assert!(msg.contains("missing field `h_s`"), "{msg}");
    // serde points at the end of the object that lacks the field: generators[1] (G2).
    let (g2, g3) = (
        line_of(&text, "\"id\": \"G2\""),
        line_of(&text, "\"id\": \"G3\""),
    );
    assert!(
        j.line() > g2 && j.line() < g3,
        "{msg} not inside G2's object"
    );
}

#[test]
fn wrong_type_is_an_error() {
    let mut v = shipped();
    v["generators"][2]["h_s"] = json!("6.175");
    let text = pretty(&v);
    let line = line_of(&text, "\"h_s\": \"6.175\"");
    expect_json_error(&text, line, "invalid type: string \"6.175\", expected f64");
}

#[test]
fn line_reactance_of_too_small_magnitude_is_rejected() {
    // Negative reactances (series capacitors) are accepted; |x| below 1e-6 pu is not.
    let mut v = shipped();
    v["lines"][2]["x_pu"] = json!(-1e-7);
    expect_invalid(&v, "lines[2] (7-8)", "x_pu", "-1e-7");
}

#[test]
fn zero_transformer_reactance_is_rejected() {
    let mut v = shipped();
    v["transformers"][3]["x_pu"] = json!(0.0);
    expect_invalid(&v, "transformers[3] (4-10)", "x_pu", "0");
}

#[test]
fn zero_inertia_is_rejected() {
    let mut v = shipped();
    v["generators"][1]["h_s"] = json!(0.0);
    expect_invalid(&v, "generators[1] (G2)", "h_s", "0");
}

#[test]
fn zero_base_mva_is_rejected() {
    let mut v = shipped();
    v["system"]["base_mva"] = json!(0.0);
    expect_invalid(&v, "system", "base_mva", "0");
}

#[test]
fn negative_transformer_rating_is_rejected() {
    let mut v = shipped();
    v["transformers"][0]["s_mva"] = json!(-900.0);
    expect_invalid(&v, "transformers[0] (1-5)", "s_mva", "-900");
}

#[test]
fn zero_generator_rating_is_rejected() {
    let mut v = shipped();
    v["generators"][3]["s_mva"] = json!(0.0);
    expect_invalid(&v, "generators[3] (G4)", "s_mva", "0");
}

#[test]
fn machine_with_resistance_but_no_reactance_is_rejected() {
    // X'd = 0 is only allowed together with Ra = 0 (a stiff source).
    let mut v = shipped();
    v["generators"][0]["xd_prime_pu"] = json!(0.0);
    expect_invalid(&v, "generators[0] (G1)", "xd_prime_pu", "0");
}

#[test]
fn reactance_that_underflows_to_zero_is_rejected() {
    // serde_json::Value cannot hold 1e-400 distinctly from 0, so edit the text: the first
    // `"x_pu": 0.025` is lines[0] (5-6).
    let text = SHIPPED.replacen("\"x_pu\": 0.025", "\"x_pu\": 1e-400", 1);
    assert_ne!(text, SHIPPED);
    let e = parse_err(&text);
    let msg = e.to_string();
    assert!(
        matches!(&e, GenError::Invalid { element, field: "x_pu", value, .. }
            if element == "lines[0] (5-6)" && value == "0"),
        "{e:?}"
    );
    assert!(msg.contains("lines[0] (5-6)") && msg.contains("`x_pu`") && msg.contains("= 0"));
}

#[test]
fn number_out_of_range_is_a_parse_error() {
    // JSON has no NaN/Inf; the nearest spelling, an overflowing literal, must not slip in.
    let needle = "\"h_s\": 6.5";
    let line = line_of(SHIPPED, needle);
    let text = SHIPPED.replacen(needle, "\"h_s\": 1e999", 1);
    expect_json_error(&text, line, "number out of range");
}

#[test]
fn nan_literal_is_a_parse_error() {
    let needle = "\"h_s\": 6.5";
    let line = line_of(SHIPPED, needle);
    let text = SHIPPED.replacen(needle, "\"h_s\": NaN", 1);
    expect_json_error(&text, line, "expected value");
}

#[test]
fn line_to_missing_bus_is_rejected() {
    let mut v = shipped();
    v["lines"][3]["to"] = json!(99);
    expect_invalid(&v, "lines[3] (8-99)", "to", "99");
}

#[test]
fn transformer_to_missing_bus_is_rejected() {
    let mut v = shipped();
    v["transformers"][1]["from"] = json!(12);
    expect_invalid(&v, "transformers[1] (12-6)", "from", "12");
}

#[test]
fn load_at_missing_bus_is_rejected() {
    let mut v = shipped();
    v["loads"][1]["bus"] = json!(42);
    expect_invalid(&v, "loads[1] (bus 42)", "bus", "42");
}

#[test]
fn shunt_at_missing_bus_is_rejected() {
    let mut v = shipped();
    v["shunts"][0]["bus"] = json!(0);
    expect_invalid(&v, "shunts[0] (bus 0)", "bus", "0");
}

#[test]
fn generator_at_missing_bus_is_rejected() {
    let mut v = shipped();
    v["generators"][0]["bus"] = json!(77);
    expect_invalid(&v, "generators[0] (G1)", "bus", "77");
}

#[test]
fn hvdc_to_missing_bus_is_rejected() {
    let mut v = shipped();
    v["hvdc"][0]["to_bus"] = json!(55);
    expect_invalid(&v, "hvdc[0] (HVDC1)", "to_bus", "55");
}

#[test]
fn duplicate_bus_id_is_rejected() {
    let mut v = shipped();
    v["buses"][3]["id"] = json!(2);
    expect_invalid(&v, "buses[3]", "id", "2");
}

#[test]
fn duplicate_generator_id_is_rejected() {
    let mut v = shipped();
    v["generators"][2]["id"] = json!("G1");
    expect_invalid(&v, "generators[2] (G1)", "id", "G1");
}

#[test]
fn two_generators_on_one_bus_with_different_set_points_are_rejected() {
    // Several machines may share a bus, but they regulate it to one voltage.
    let mut v = shipped();
    v["generators"][1]["bus"] = json!(1);
    let msg = expect_invalid(&v, "generators[1] (G2)", "v_set_pu", "1.01");
    assert!(msg.contains("G1"), "{msg}");
}

#[test]
fn line_from_a_bus_to_itself_is_rejected() {
    let mut v = shipped();
    v["lines"][1]["to"] = json!(6);
    expect_invalid(&v, "lines[1] (6-6)", "to", "6");
}

#[test]
fn hvdc_with_both_ends_on_one_bus_is_rejected() {
    let mut v = shipped();
    v["hvdc"][0]["to_bus"] = json!(7);
    expect_invalid(&v, "hvdc[0] (HVDC1)", "to_bus", "7");
}

#[test]
fn disconnected_network_lists_every_island() {
    // Without the two tie circuits 7-8 and 8-9 the areas separate and bus 8 is alone.
    let mut v = shipped();
    let lines = v["lines"].as_array_mut().expect("array");
    lines.retain(|l| !((l["from"] == 7 && l["to"] == 8) || (l["from"] == 8 && l["to"] == 9)));
    assert_eq!(lines.len(), 4);
    let e = parse_err(&v.to_string());
    let msg = e.to_string();
    let GenError::Islands { islands } = &e else {
        panic!("expected Islands, got {e:?}")
    };
    // Area 1: G1, G2 and their buses up to the load bus 7; area 2 likewise from bus 9.
    let mut got = islands.clone();
    got.sort();
    assert_eq!(
        got,
        vec![vec![1, 2, 5, 6, 7], vec![3, 4, 9, 10, 11], vec![8]],
        "{msg}"
    );
    for list in ["{1, 2, 5, 6, 7}", "{3, 4, 9, 10, 11}", "{8}"] {
        assert!(msg.contains(list), "{msg} lacks {list}");
    }
    assert!(msg.contains("3 islands"), "{msg}");
}

#[test]
fn resonant_bus_makes_the_reduction_singular() {
    // Stiff slack source at bus 1 (its EMF node is bus 1, kept). Bus 2 is the only
    // eliminated node; its connections are the line 1-2 (x = 0.5 pu → −j2) and G2's X'd
    // (0.5 pu on 100 MVA → −j2), resonating exactly with a 400 MVAr capacitor (+j4):
    // the eliminated block is the 1×1 matrix [0]. The power flow itself is fine
    // (flat start is the solution: no load, P2 = 0).
    let v = json!({
        "system": {"base_mva": 100.0, "f_hz": 50.0},
        "buses": [{"id": 1}, {"id": 2}],
        "lines": [{"from": 1, "to": 2, "r_pu": 0.0, "x_pu": 0.5}],
        "shunts": [{"bus": 2, "q_mvar": 400.0}],
        "generators": [
            {"id": "G1", "bus": 1, "s_mva": 100.0, "h_s": 5.0, "xd_prime_pu": 0.0,
             "v_set_pu": 1.0, "slack": true},
            {"id": "G2", "bus": 2, "s_mva": 100.0, "h_s": 5.0, "xd_prime_pu": 0.5,
             "p_mw": 0.0, "v_set_pu": 1.0}
        ]
    });
    let e = model_err(&v);
    let msg = e.to_string();
    let GenError::Singular { stage, rcond, .. } = &e else {
        panic!("expected Singular, got {e:?}")
    };
    assert_eq!(*stage, "Kron reduction", "{msg}");
    assert!(*rcond < generator::network::MIN_RCOND, "{msg}");
    assert!(
        msg.contains("Kron reduction") && msg.contains("singular"),
        "{msg}"
    );
}

#[test]
fn resonance_detuned_by_one_percent_is_fine() {
    // The same grid with a 396 MVAr capacitor: the block is −j0.04, far from singular.
    // Guards the test above against passing because the small grid is broken otherwise.
    let v = json!({
        "system": {"base_mva": 100.0, "f_hz": 50.0},
        "buses": [{"id": 1}, {"id": 2}],
        "lines": [{"from": 1, "to": 2, "r_pu": 0.0, "x_pu": 0.5}],
        "shunts": [{"bus": 2, "q_mvar": 396.0}],
        "generators": [
            {"id": "G1", "bus": 1, "s_mva": 100.0, "h_s": 5.0, "xd_prime_pu": 0.0,
             "v_set_pu": 1.0, "slack": true},
            {"id": "G2", "bus": 2, "s_mva": 100.0, "h_s": 5.0, "xd_prime_pu": 0.5,
             "p_mw": 0.0, "v_set_pu": 1.0}
        ]
    });
    let grid = Grid::from_json(&v.to_string()).expect("grid");
    operating_point::compute(&grid).expect("operating point");
}

#[test]
fn impossible_load_makes_the_power_flow_diverge() {
    let mut v = shipped();
    v["loads"][1]["p_mw"] = json!(50000.0);
    let e = model_err(&v);
    let msg = e.to_string();
    let GenError::PowerFlowDiverged {
        mismatch_pu, bus, ..
    } = &e
    else {
        panic!("expected PowerFlowDiverged, got {e:?}")
    };
    assert!(
        *mismatch_pu > generator::powerflow::PF_TOLERANCE_PU,
        "{msg}"
    );
    assert!((1..=11).contains(bus), "{msg}");
    assert!(msg.contains(&format!("at bus {bus}")), "{msg}");
    assert!(msg.contains("did not converge"), "{msg}");
}

#[test]
fn explicit_point_with_speed_is_not_an_equilibrium() {
    let mut v = shipped();
    v["operating_point"]["theta_dot_rad_s"] = json!([0.0, 0.1, 0.0, 0.0]);
    let e = model_err(&v);
    let msg = e.to_string();
    let GenError::NotEquilibrium {
        residual,
        tolerance,
        worst,
    } = &e
    else {
        panic!("expected NotEquilibrium, got {e:?}")
    };
    // dθ_2/dt = θ̇_2 = 0.1 rad/s is the worst entry of f(x_ss, u_ss).
    assert!((residual - 0.1).abs() < 1e-12, "{msg}");
    assert!(*tolerance < 1e-6, "{msg}");
    assert!(worst.contains("G2") && worst.contains("1e-1"), "{msg}");
    assert!(msg.contains("G2") && msg.contains("1e-1"), "{msg}");
}

#[test]
fn explicit_point_with_wrong_angle_count_is_rejected() {
    let mut v = shipped();
    v["operating_point"]["theta_rad"] = json!([0.0, -0.0168, -0.2998]);
    let msg = expect_invalid(&v, "operating_point (explicit)", "theta_rad", "3 values");
    assert!(msg.contains("expected 4"), "{msg}");
}

#[test]
fn explicit_point_with_wrong_speed_count_is_rejected() {
    let mut v = shipped();
    v["operating_point"]["theta_dot_rad_s"] = json!([0.0, 0.0, 0.0, 0.0, 0.0]);
    let msg = expect_invalid(
        &v,
        "operating_point (explicit)",
        "theta_dot_rad_s",
        "5 values",
    );
    assert!(msg.contains("expected 4"), "{msg}");
}

#[test]
fn explicit_point_with_wrong_current_count_is_rejected() {
    let mut v = shipped();
    v["operating_point"]["i_im_pu"] = json!([-0.2561]);
    let msg = expect_invalid(&v, "operating_point (explicit)", "i_im_pu", "1 values");
    assert!(msg.contains("expected 2"), "{msg}");
}

#[test]
fn no_slack_machine_is_rejected() {
    let mut v = shipped();
    v["generators"][2]["slack"] = json!(false);
    let msg = expect_invalid(&v, "generators", "slack", "0 slack machines []");
    assert!(msg.contains("exactly one"), "{msg}");
}

#[test]
fn two_slack_machines_are_rejected() {
    let mut v = shipped();
    v["generators"][0]["slack"] = json!(true);
    let msg = expect_invalid(
        &v,
        "generators",
        "slack",
        "2 slack machines [\"G1\", \"G3\"]",
    );
    assert!(msg.contains("exactly one"), "{msg}");
}

#[test]
fn no_single_number_mutation_panics() {
    // Set each number of the shipped grid, one at a time, to 0, −1 and 1e300 and run the
    // model stages: an error is fine, a panic (or a NaN operating point) is not.
    let base = shipped();
    let mut pointers = Vec::new();
    numeric_pointers(&base, String::new(), &mut pointers);
    assert!(pointers.len() > 100, "{}", pointers.len());
    let mut accepted = 0;
    for p in &pointers {
        for bad in [json!(0), json!(-1), json!(1e300)] {
            let mut v = base.clone();
            *v.pointer_mut(p).expect("pointer") = bad.clone();
            let text = v.to_string();
            let outcome = std::panic::catch_unwind(|| {
                Grid::from_json(&text)
                    .and_then(|g| operating_point::compute(&g))
                    .map(|op| {
                        op.x_ss.iter().all(|x| x.is_finite())
                            && op.u_ss.iter().all(|x| x.is_finite())
                            && op.plant.pm_pu.iter().all(|x| x.is_finite())
                    })
            });
            match outcome {
                Err(_) => panic!("panic with {p} = {bad}"),
                Ok(Ok(finite)) => {
                    assert!(
                        finite,
                        "accepted a non-finite operating point with {p} = {bad}"
                    );
                    accepted += 1;
                }
                Ok(Err(_)) => {}
            }
        }
    }
    assert!(accepted > 0);
}

/// Object keys anywhere in `v`.
fn keys(v: &Value, out: &mut std::collections::BTreeSet<String>) {
    match v {
        Value::Array(a) => a.iter().for_each(|x| keys(x, out)),
        Value::Object(o) => {
            for (k, x) in o {
                out.insert(k.clone());
                keys(x, out);
            }
        }
        _ => {}
    }
}

const DOCS: &str = include_str!("../../docs/grid-json.md");
const EXAMPLE: &str = include_str!("../../docs/examples/two_machine.json");

#[test]
fn docs_example_equals_the_example_file() {
    let start = DOCS.find("```json\n").expect("a json block in the docs") + "```json\n".len();
    let len = DOCS[start..].find("```").expect("end of the block");
    let in_docs: Value = serde_json::from_str(&DOCS[start..start + len]).expect("docs JSON");
    let file: Value = serde_json::from_str(EXAMPLE).expect("example JSON");
    assert_eq!(in_docs, file);
}

#[test]
fn docs_document_every_key_used_in_the_shipped_grid_and_example() {
    let mut all = std::collections::BTreeSet::new();
    keys(&shipped(), &mut all);
    keys(&serde_json::from_str(EXAMPLE).expect("example"), &mut all);
    for k in &all {
        assert!(
            DOCS.contains(&format!("`{k}`")),
            "key {k} is not documented in docs/grid-json.md"
        );
    }
}

#[test]
fn shortest_documented_file_parses() {
    // The defaults-only file shown at the end of docs/grid-json.md.
    let start = DOCS.rfind("```text\n").expect("text block") + "```text\n".len();
    let len = DOCS[start..].find("```").expect("end");
    let grid = Grid::from_json(&DOCS[start..start + len]).expect("shortest file");
    assert!(grid.hvdc.is_empty() && grid.loads.is_empty());
    operating_point::compute(&grid).expect("operating point");
}

#[test]
fn explicit_keys_with_kind_power_flow_are_an_error() {
    // A forgotten `"kind": "explicit"` must not silently discard the given point.
    let mut v = shipped();
    v["operating_point"]["kind"] = json!("power_flow");
    let text = pretty(&v);
    let e = parse_err(&text);
    let msg = e.to_string();
    let GenError::Json(j) = &e else {
        panic!("expected Json, got {e:?}")
    };
    for k in [
        "power_flow",
        "theta_rad",
        "theta_dot_rad_s",
        "i_re_pu",
        "i_im_pu",
    ] {
        assert!(msg.contains(k), "{msg} lacks {k}");
    }
    assert!(j.line() >= line_of(&text, "\"operating_point\""), "{msg}");
}

#[test]
fn explicit_point_without_angles_is_an_error() {
    let mut v = shipped();
    v["operating_point"]
        .as_object_mut()
        .expect("object")
        .remove("theta_rad");
    let e = parse_err(&pretty(&v));
    assert!(matches!(e, GenError::Json(_)), "{e:?}");
    assert!(e.to_string().contains("missing field `theta_rad`"), "{e}");
}

#[test]
fn operating_point_without_kind_is_an_error() {
    let mut v = shipped();
    v["operating_point"] = json!({});
    let e = parse_err(&pretty(&v));
    assert!(matches!(e, GenError::Json(_)), "{e:?}");
    assert!(e.to_string().contains("missing field `kind`"), "{e}");
}
