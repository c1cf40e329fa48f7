//! Bad `controller` sections of grid.json: every case is an error (never a panic) whose
//! message names the offending field and its value.

#![cfg(test)]

mod common_design;

use common_design::{design_of, shipped, try_design, with_controller};
use generator::GenError;
use generator::lqr;
use nalgebra::{DMatrix, DVector};
use serde_json::{Value, json};

/// The design error of a shipped grid with `edit` applied to `controller`.
fn error_of(edit: impl FnOnce(&mut Value)) -> GenError {
    match try_design(&with_controller(edit)) {
        Ok(_) => panic!("the design accepted a bad controller section"),
        Err(e) => e,
    }
}

/// Assert an `Invalid` error on `field` with `value`, whose message contains every
/// string of `also`.
fn assert_invalid(e: &GenError, field: &str, value: &str, also: &[&str]) {
    let msg = e.to_string();
    match e {
        GenError::Invalid {
            field: f, value: v, ..
        } => {
            assert_eq!(*f, field, "{msg}");
            assert_eq!(v, value, "{msg}");
        }
        other => panic!("expected an Invalid error on {field}, got {other:?}"),
    }
    assert!(
        msg.contains(&format!("`{field}` = {value}")),
        "message does not name {field} = {value}: {msg}"
    );
    for s in also {
        assert!(msg.contains(s), "message lacks {s:?}: {msg}");
    }
}

#[test]
fn shipped_controller_is_accepted() {
    let d = design_of(&shipped());
    assert_eq!(d.qp.horizon, 10);
}

#[test]
fn zero_sample_time() {
    let e = error_of(|c| c["dt_s"] = json!(0.0));
    assert_invalid(&e, "dt_s", "0", &["positive"]);
}

#[test]
fn negative_sample_time() {
    let e = error_of(|c| c["dt_s"] = json!(-0.02));
    assert_invalid(&e, "dt_s", "-0.02", &["positive"]);
}

#[test]
fn zero_horizon() {
    let e = error_of(|c| c["horizon"] = json!(0));
    assert_invalid(&e, "horizon", "0", &["between 1 and 200"]);
}

#[test]
fn huge_horizon_names_the_limit() {
    let e = error_of(|c| c["horizon"] = json!(1000));
    assert_invalid(&e, "horizon", "1000", &["200"]);
}

/// Within the horizon limit but the solver arrays would exceed NZ² + NC·NZ ≤ 1e6:
/// N = 150 with two 64-facet polygons gives NZ = 602, NC = 39 600.
#[test]
fn horizon_150_with_64_facet_polygons_exceeds_the_array_limit() {
    let e = error_of(|c| {
        c["horizon"] = json!(150);
        c["constraints"]["current_polygon_facets"] = json!(64);
        c["constraints"]["voltage_polygon_facets"] = json!(64);
    });
    // NZ = 150·4 + 2 slacks, NC = 150·(8 angle + 2·64 current + 2·64 voltage).
    let (nz, nc) = (150 * 4 + 2, 150 * (8 + 128 + 128));
    let entries = nz * nz + nc * nz;
    assert_invalid(
        &e,
        "horizon",
        "150",
        &[
            &format!("= {entries}"),
            &format!("NZ = {nz}"),
            &format!("NC = {nc}"),
            "1000000",
        ],
    );
}

#[test]
fn input_weight_zero_is_not_positive_definite() {
    let e = error_of(|c| c["r_input"] = json!(0.0));
    assert_invalid(&e, "r_input", "0", &["positive definite"]);
}

#[test]
fn input_weight_negative_is_not_positive_definite() {
    let e = error_of(|c| c["r_input"] = json!(-0.1));
    assert_invalid(&e, "r_input", "-0.1", &["positive definite"]);
}

#[test]
fn negative_speed_weight_is_not_psd() {
    let e = error_of(|c| c["q_speed"] = json!(-1.0));
    assert_invalid(&e, "q_speed", "-1", &["positive semidefinite"]);
}

#[test]
fn negative_angle_weight_is_not_psd() {
    let e = error_of(|c| c["q_angle"] = json!(-0.5));
    assert_invalid(&e, "q_angle", "-0.5", &["positive semidefinite"]);
}

/// Q̄ = 0 is PSD, but the undamped electromechanical modes sit on the unit circle (ZOH)
/// and are then invisible to the cost: the DARE has no stabilising solution. The
/// pipeline must report it as an error from the LQR stage, naming an eigenvalue on the
/// unit circle.
#[test]
fn zero_state_weight_has_no_stabilising_dare_solution() {
    let e = error_of(|c| {
        c["q_angle"] = json!(0.0);
        c["q_speed"] = json!(0.0);
    });
    let msg = e.to_string();
    assert!(matches!(e, GenError::Numerical { .. }), "{e:?}");
    assert!(msg.contains("DARE"), "{msg}");
    assert!(msg.contains("not detectable through Q"), "{msg}");
    assert!(msg.contains("|λ| = 1"), "{msg}");
    assert!(msg.contains("cannot be stabilised"), "{msg}");
}

/// The shipped discrete model with the input matrix projected so that the unstable
/// real mode (|λ| ≈ 1.0123 at T = 20 ms) cannot be reached by any input: (A, B′) is not
/// stabilisable, and the terminal-weight stage must say so with that eigenvalue.
#[test]
fn unreachable_unstable_mode_is_not_stabilisable() {
    let d = design_of(&shipped());
    let a = &d.discrete.a;
    let n = a.nrows();
    let eigs = a.complex_eigenvalues();
    let lambda = eigs
        .iter()
        .filter(|l| l.im.abs() < 1e-9)
        .map(|l| l.re)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(lambda > 1.01, "unstable real eigenvalue {lambda}");
    // Right (v) and left (w) eigenvectors of λ: null vectors of A − λI and Aᵀ − λI.
    let null = |m: DMatrix<f64>| -> DVector<f64> {
        let svd = m.svd(false, true);
        let vt = svd.v_t.expect("V requested");
        let (k, smin) =
            svd.singular_values
                .iter()
                .enumerate()
                .fold(
                    (0, f64::INFINITY),
                    |acc, (i, s)| if *s < acc.1 { (i, *s) } else { acc },
                );
        assert!(smin < 1e-10, "λ is not an eigenvalue: σ_min = {smin:e}");
        vt.row(k).transpose()
    };
    let shift = DMatrix::identity(n, n) * lambda;
    let v = null(a - &shift);
    let w = null(a.transpose() - &shift);
    let proj = DMatrix::identity(n, n) - &v * w.transpose() / w.dot(&v);
    let b = &proj * &d.discrete.b;
    assert!((w.transpose() * &b).amax() < 1e-12);
    let q = &d.problem.q;
    let r = &d.problem.r;
    let e = lqr::terminal_weight(a, &b, q, r).expect_err("(A, B′) is not stabilisable");
    let msg = e.to_string();
    assert!(msg.contains("not stabilisable"), "{msg}");
    assert!(msg.contains(&format!("{:.4}", lambda)[..5]), "{msg}");
    // And the original B does stabilise the same mode.
    assert!(lqr::terminal_weight(a, &d.discrete.b, q, r).is_ok());
}

#[test]
fn measurement_delay_not_below_horizon() {
    let e = error_of(|c| {
        c["horizon"] = json!(10);
        c["delay"]["max_measurement_delay_samples"] = json!(10);
    });
    assert_invalid(&e, "max_measurement_delay_samples", "10", &["N = 10"]);
}

#[test]
fn current_box_excludes_the_operating_point() {
    let e = error_of(|c| c["constraints"]["current_box_pu"] = json!(1.0));
    // |Re I_h1,ss| = 2.4017 pu in the shipped operating point.
    assert_invalid(
        &e,
        "current_box_pu",
        "1",
        &["excludes the operating point", "2.4017"],
    );
}

#[test]
fn current_polygon_with_two_facets() {
    let e = error_of(|c| c["constraints"]["current_polygon_facets"] = json!(2));
    assert_invalid(&e, "current_polygon_facets", "2", &["between 3 and 64"]);
}

#[test]
fn voltage_polygon_with_too_many_facets() {
    let e = error_of(|c| c["constraints"]["voltage_polygon_facets"] = json!(65));
    assert_invalid(&e, "voltage_polygon_facets", "65", &["between 3 and 64"]);
}

#[test]
fn angle_penalty_below_exact_penalty_bound() {
    let e = error_of(|c| c["constraints"]["angle_penalty"] = json!(1e-3));
    assert_invalid(
        &e,
        "angle_penalty",
        "0.001",
        &["below the exact-penalty bound"],
    );
}

#[test]
fn angle_penalty_above_bound_is_accepted() {
    let chosen = design_of(&shipped()).penalties[0].max_multiplier_sum;
    let d = design_of(&with_controller(|c| {
        c["constraints"]["angle_penalty"] = json!(1.5 * chosen);
    }));
    assert!(d.penalties[0].user_given);
    assert_eq!(d.penalties[0].rho, 1.5 * chosen);
}
