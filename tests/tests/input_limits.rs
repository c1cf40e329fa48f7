//! Input limits of the generator (issue 14, defects 1, 2, 3 and 7): inputs that used to
//! hang, be truncated, give a void exact penalty or an error naming no field now end
//! quickly with an error naming the field; and every numeric field of the shipped grid,
//! set to an extreme value, either designs and emits or names itself.

#![cfg(test)]

mod common;

use std::time::{Duration, Instant};

use common::{SHIPPED, numeric_pointers, shipped};
use generator::GenError;
use generator::grid::{Grid, Scalar};
use generator::pipeline;
use serde_json::{Value, json};

/// Wall-time bound of one rejected or accepted case (a hang used to be forever; a design of
/// the shipped grid takes about 1 s, and the machine is shared).
const CASE_LIMIT: Duration = Duration::from_secs(20);

/// The design and both emissions, as the binary runs them.
fn run_pipeline(text: &str) -> Result<(), GenError> {
    let designed = pipeline::design(text)?;
    for scalar in [Scalar::F64, Scalar::F32] {
        let options = pipeline::Options {
            scalar,
            ..pipeline::Options::default()
        };
        pipeline::emit(&designed, text, &options)?;
    }
    Ok(())
}

/// The shipped grid with `value` at the JSON pointer `pointer`.
fn with(pointer: &str, value: Value) -> String {
    let mut v = shipped();
    match v.pointer_mut(pointer) {
        Some(slot) => *slot = value,
        None => {
            // A key with a default that the shipped file omits: insert it.
            let (parent, key) = pointer.rsplit_once('/').expect("pointer has a parent");
            v.pointer_mut(parent)
                .and_then(Value::as_object_mut)
                .expect("parent object")
                .insert(key.to_string(), value);
        }
    }
    v.to_string()
}

/// Run the pipeline on `text`; it must fail within [`CASE_LIMIT`] with a message that
/// contains every string of `names`. Returns the message.
fn expect_error_naming(text: &str, names: &[&str]) -> String {
    let start = Instant::now();
    let result = run_pipeline(text);
    let elapsed = start.elapsed();
    let e = result.expect_err("the input was accepted");
    let msg = e.to_string();
    assert!(elapsed < CASE_LIMIT, "took {elapsed:?}: {msg}");
    for n in names {
        assert!(msg.contains(n), "the message does not name {n:?}: {msg}");
    }
    msg
}

const MAX: f64 = f64::MAX;

#[test]
fn inputs_that_hung_end_quickly_naming_the_field() {
    // Defect 1: nalgebra's max_niter = 0 iterated forever on these.
    for (pointer, value, names) in [
        (
            "/controller/q_angle",
            json!(MAX),
            &["controller", "`q_angle`", "1e8"][..],
        ),
        (
            "/controller/q_speed",
            json!(MAX),
            &["controller", "`q_speed`", "1e8"],
        ),
        (
            "/controller/r_input",
            json!(1e-300),
            &["controller", "`r_input`", "1e-8"],
        ),
        (
            "/operating_point/i_im_pu/0",
            json!(MAX),
            &["operating_point", "`i_im_pu`", "[0]", "42"],
        ),
    ] {
        expect_error_naming(&with(pointer, value), names);
    }
}

#[test]
fn inspect_stages_reject_a_huge_current_at_input() {
    // `inspect` hung in the modal analysis of a non-finite Â: the grid stage rejects it.
    let text = with("/operating_point/i_im_pu/0", json!(MAX));
    let e = Grid::from_json(&text).expect_err("rejected at input");
    assert!(
        matches!(
            &e,
            GenError::Invalid {
                field: "i_im_pu",
                ..
            }
        ),
        "{e:?}"
    );
}

#[test]
fn bounded_iterations_end_on_data_that_cannot_converge() {
    // Below validation: the eigenvalue routine itself ends on a matrix whose iteration
    // cannot converge (non-finite) with an error, instead of iterating forever.
    let a = nalgebra::DMatrix::from_row_slice(2, 2, &[1.0, f64::NAN, 0.0, 1.0]);
    let start = Instant::now();
    assert!(generator::linalg::complex_eigenvalues(&a, "A").is_err());
    assert!(generator::linearise::modes(&a).is_err());
    assert!(generator::linalg::spectral_radius(&a).is_nan());
    // And the shipped design's discrete A, with the input weight the issue reported
    // (r = 1e-300, which validation now rejects), ends with an error or a result.
    // (The design stages only: the iteration cap's 100,000-solve certificate is not needed.)
    let grid = Grid::from_json(SHIPPED).expect("shipped grid");
    let d = generator::design::design(grid).expect("shipped design");
    let r = nalgebra::DMatrix::identity(d.qp.nu, d.qp.nu) * 1e-300;
    let _ = generator::linalg::dare(&d.discrete.a, &d.discrete.b, &d.problem.q, &r);
    assert!(start.elapsed() < CASE_LIMIT);
}

#[test]
fn inputs_that_ran_without_bound_are_limited() {
    // Defect 1: a horizon of 100 and region_samples = 1e7 ran past 60 s.
    let msg = expect_error_naming(
        &with("/controller/horizon", json!(100)),
        &[
            "controller.solver",
            "`region_samples`",
            "horizon N = 100",
            "1.6e9",
        ],
    );
    assert!(msg.contains("too long"), "{msg}");
    expect_error_naming(
        &with("/controller/solver/region_samples", json!(10_000_000)),
        &["controller.solver", "`region_samples`", "5000"],
    );
}

#[test]
fn a_grid_with_too_many_buses_is_rejected_at_input() {
    // Defect 1: a 5,000-bus grid ran past 60 s in the dense power flow; the sparse path
    // lifted the limit to 20,000 buses.
    let n = 20_001;
    let buses: Vec<Value> = (1..=n).map(|i| json!({"id": i})).collect();
    let lines: Vec<Value> = (1..n)
        .map(|i| json!({"from": i, "to": i + 1, "r_pu": 0.0, "x_pu": 0.01}))
        .collect();
    let grid = json!({
        "system": {"base_mva": 100, "f_hz": 50},
        "buses": buses,
        "lines": lines,
        "generators": [
            {"id": "G1", "bus": 1, "s_mva": 100, "h_s": 5, "xd_prime_pu": 0.3, "p_mw": 50, "v_set_pu": 1},
            {"id": "G2", "bus": n, "s_mva": 100, "h_s": 5, "xd_prime_pu": 0.3, "v_set_pu": 1, "slack": true}
        ]
    });
    let start = Instant::now();
    let e = Grid::from_json(&grid.to_string()).expect_err("too many buses");
    assert!(start.elapsed() < CASE_LIMIT);
    let msg = e.to_string();
    assert!(
        msg.contains("`buses`") && msg.contains("20001 buses") && msg.contains("20000"),
        "{msg}"
    );
}

#[test]
fn out_of_range_integers_are_errors_not_truncated() {
    // Defect 2: 2^32 was emitted as 0.
    for (pointer, value, names) in [
        (
            "/controller/delay/max_lost_samples",
            json!(4_294_967_296_u64),
            &[
                "controller.delay",
                "`max_lost_samples`",
                "4294967296",
                "1000",
            ][..],
        ),
        (
            "/controller/solver/max_iterations",
            json!(4_294_967_296_u64),
            &[
                "controller.solver",
                "`max_iterations`",
                "4294967296",
                "100000",
            ],
        ),
        (
            "/controller/solver/max_iterations",
            json!(0),
            &["controller.solver", "`max_iterations`", "= 0"],
        ),
        (
            "/controller/delay/subsample_steps",
            json!(4_294_967_296_u64),
            &["controller.delay", "`subsample_steps`", "64"],
        ),
        // A u32 field: serde rejects it, and the message names the path.
        (
            "/lines/0/circuits",
            json!(4_294_967_296_u64),
            &["lines[0].circuits", "4294967296"],
        ),
        (
            "/lines/0/circuits",
            json!(101),
            &["lines[0]", "`circuits`", "100"],
        ),
        ("/buses/0/id", json!(-1), &["buses[0].id", "-1"]),
    ] {
        expect_error_naming(&with(pointer, value), names);
    }
}

#[test]
fn a_void_exact_penalty_is_an_error() {
    // Defect 3: these gave ρ = 1 (≈ 4.7e4 needed) and the generator still succeeded.
    for (pointer, value, names) in [
        (
            "/controller/solver/region_samples",
            json!(0),
            &["controller.solver", "`region_samples`", "20"][..],
        ),
        (
            "/controller/solver/region_samples",
            json!(1),
            &["controller.solver", "`region_samples`", "20"],
        ),
        (
            "/controller/solver/region_speed_rad_s",
            json!(0.0),
            &["controller.solver", "`region_speed_rad_s`"],
        ),
        (
            "/controller/solver/region_speed_rad_s",
            json!(-1.0),
            &["controller.solver", "`region_speed_rad_s`"],
        ),
        (
            "/controller/solver/region_speed_rad_s",
            json!(1e300),
            &["controller.solver", "`region_speed_rad_s`", "37.69"],
        ),
        // Within range but too small to make the angle bound active anywhere.
        (
            "/controller/solver/region_speed_rad_s",
            json!(1e-3),
            &["`region_speed_rad_s`", "cannot be established", "active"],
        ),
        // Within range but so large that the hard problem is infeasible almost everywhere.
        (
            "/controller/solver/region_speed_rad_s",
            json!(20.0),
            &[
                "`region_speed_rad_s`",
                "cannot be established",
                "feasible at only",
            ],
        ),
    ] {
        expect_error_naming(&with(pointer, value), names);
    }
}

#[test]
fn out_of_range_values_are_rejected_at_input_with_the_field_named() {
    // Defect 7: these failed deep in the pipeline ("expm non-finite", "non-finite value in
    // DU_LOWER[0][0]") or not at all.
    for (pointer, value, names) in [
        (
            "/operating_point/i_re_pu/0",
            json!(1e300),
            &["operating_point", "`i_re_pu`", "[0] = 1e300"][..],
        ),
        (
            "/operating_point/i_re_pu/1",
            json!(9e15),
            &["operating_point", "`i_re_pu`", "[1] = 9e15"],
        ),
        (
            "/controller/constraints/current_box_pu",
            json!(1e300),
            &[
                "controller.constraints",
                "`current_box_pu`",
                "= 1e300",
                "42",
            ],
        ),
        (
            "/controller/constraints/angle_max_rad",
            json!(1e300),
            &["controller.constraints", "`angle_max_rad`", "1.5707"],
        ),
        (
            "/controller/constraints/voltage_penalty",
            json!(100.0),
            &["`voltage_penalty`", "voltage_polygon_facets"],
        ),
    ] {
        let text = with(pointer, value);
        // Rejected by the grid stage itself (before any stage runs).
        let e = Grid::from_json(&text).expect_err("rejected at input");
        assert!(matches!(e, GenError::Invalid { .. }), "{e:?}");
        expect_error_naming(&text, names);
    }
}

#[test]
fn parse_errors_name_the_path_once_and_no_file() {
    let text = with("/lines/2/circuits", json!(-2));
    let e = Grid::from_json(&text).expect_err("negative count");
    let msg = e.to_string();
    assert!(msg.contains("at `lines[2].circuits`"), "{msg}");
    assert!(!msg.contains("grid.json"), "{msg}");
    // No source error, so a `{:#}` chain does not print serde's text a second time.
    assert!(std::error::Error::source(&e).is_none(), "{e:?}");
    assert_eq!(msg.matches("invalid value").count(), 1, "{msg}");
}

#[test]
fn a_byte_order_mark_is_accepted() {
    let with_bom = format!("\u{feff}{SHIPPED}");
    let a = Grid::from_json(&with_bom).expect("BOM stripped");
    let b = Grid::from_json(SHIPPED).expect("shipped");
    assert_eq!(a, b);
}

/// (element, field) as the messages spell them: `/lines/2/x_pu` → (`lines[2]`, `x_pu`),
/// `/operating_point/i_im_pu/0` → (`operating_point`, `i_im_pu`),
/// `/controller/solver/region_samples` → (`controller.solver`, `region_samples`).
fn element_and_field(pointer: &str) -> (String, String) {
    let parts: Vec<&str> = pointer.trim_start_matches('/').split('/').collect();
    let is_index = |s: &str| s.parse::<usize>().is_ok();
    let mut parts = parts.as_slice();
    if parts.last().is_some_and(|p| is_index(p)) {
        parts = &parts[..parts.len() - 1];
    }
    let (field, element) = parts.split_last().expect("non-empty pointer");
    let mut el = String::new();
    for p in element {
        if is_index(p) {
            el.push_str(&format!("[{p}]"));
        } else {
            if !el.is_empty() {
                el.push('.');
            }
            el.push_str(p);
        }
    }
    (el, field.to_string())
}

#[test]
fn every_numeric_field_is_accepted_or_names_itself() {
    // Each number of the shipped grid (and the numeric keys it leaves at their defaults),
    // one at a time, set to 0, −1, 1e-300, 1e300 and f64::MAX: either the whole pipeline
    // (design, f64 and f32 emission) succeeds, or the error names the element and the
    // field; and no case takes long. The horizon (N = 6 > d_max = 5) and the sampled
    // region (20 states, wide enough to reach the angle bound) and the certificate (100 QPs)
    // are reduced so that the accepted cases stay quick.
    let mut base = shipped();
    base["controller"]["horizon"] = json!(6);
    let solver = &mut base["controller"]["solver"];
    solver["region_samples"] = json!(20);
    solver["region_speed_rad_s"] = json!(3.0);
    solver["max_iterations"] = json!(300);
    // The iteration cap's certificate at its smallest n (100 QPs instead of 100,000).
    solver["certificate_samples"] = json!(100);
    base["controller"]["constraints"]["angle_penalty"] = json!(1e5);
    let mut pointers = Vec::new();
    numeric_pointers(&base, String::new(), &mut pointers);
    assert!(pointers.len() > 100, "{}", pointers.len());
    let values = [json!(0), json!(-1), json!(1e-300), json!(1e300), json!(MAX)];
    let (mut accepted, mut rejected) = (0, 0);
    let mut slowest = (Duration::ZERO, String::new());
    let mut failures = Vec::new();
    for p in &pointers {
        let (element, field) = element_and_field(p);
        for bad in &values {
            let mut v = base.clone();
            *v.pointer_mut(p).expect("pointer") = bad.clone();
            let text = v.to_string();
            let start = Instant::now();
            let result = run_pipeline(&text);
            let elapsed = start.elapsed();
            if elapsed > slowest.0 {
                slowest = (elapsed, format!("{p} = {bad}"));
            }
            match result {
                Ok(()) => accepted += 1,
                Err(e) => {
                    rejected += 1;
                    let msg = e.to_string();
                    // A changed bus id leaves the branches that referred to it dangling:
                    // the error names the referring field and the id, which is right.
                    let dangling = field == "id" && msg.contains("no bus with this id");
                    let named = msg.contains(&element) && msg.contains(&format!("`{field}`"))
                        || msg.contains(&format!("{element}.{field}"));
                    // A power flow without a solution cannot be blamed on one injection:
                    // the message lists the fields that schedule them.
                    let power_flow = matches!(e, GenError::PowerFlowDiverged { .. })
                        && msg.contains(&format!("`{field}`"));
                    // A changed operating point is a different design, whose sampled region
                    // may not establish the exact penalty: the error names the field to change.
                    let region = msg.contains("cannot be established")
                        && msg.contains("`region_speed_rad_s`");
                    if !(named || dangling || power_flow || region) {
                        failures.push(format!("{p} = {bad}: {msg}"));
                    }
                }
            }
        }
    }
    println!(
        "{} fields × {} values: {accepted} accepted, {rejected} rejected; slowest {} in {:?}",
        pointers.len(),
        values.len(),
        slowest.1,
        slowest.0
    );
    assert!(
        failures.is_empty(),
        "{} errors do not name their field:\n{}",
        failures.len(),
        failures.join("\n")
    );
    assert!(
        slowest.0 < CASE_LIMIT,
        "slowest case {} took {:?}",
        slowest.1,
        slowest.0
    );
    assert!(accepted > 0 && rejected > 0, "{accepted} {rejected}");
}
