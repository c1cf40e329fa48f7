//! The fault sweep (`runtime::sweep`, `docs/sweep.md`): the survival criterion on synthetic
//! traces, the CCT bisection on the shipped grid (MPC ≥ open loop at bus 8, the bracket
//! checked by independent closed-loop runs), the written files, and spec validation.

#![allow(clippy::expect_used, clippy::panic)] // test helpers outside #[test] fns

use std::f64::consts::PI;

use runtime::scenario::{ControllerChoice, Fault, Scenario};
use runtime::sim::{Trace, TraceRow};
use runtime::sweep::{self, CctStatus, Criterion, SweepSpec};

const GRID: &str = include_str!("../../grid.json");

/// The shipped grid's design, once for all tests of this file.
fn designed() -> &'static generator::pipeline::Designed {
    static DESIGNED: std::sync::OnceLock<generator::pipeline::Designed> =
        std::sync::OnceLock::new();
    DESIGNED.get_or_init(|| generator::pipeline::design(GRID).expect("shipped grid designs"))
}

fn row(t_s: f64, x: Vec<f64>) -> TraceRow {
    TraceRow {
        t_s,
        x,
        u: vec![],
        command: vec![],
        p_mw: vec![],
        q_mvar: vec![],
        status: "open_loop",
        sample: "ignored",
        iterations: 0,
        u_dc_pu: vec![],
        dc_trim_mw: vec![],
    }
}

/// A trace of `n` samples at 20 ms whose state at t is `f(t)`.
fn trace(x_ss: &[f64], n: usize, f: impl Fn(f64) -> Vec<f64>) -> Trace {
    let rows: Vec<TraceRow> = (0..n)
        .map(|k| row(k as f64 * 0.02, f(k as f64 * 0.02)))
        .collect();
    Trace {
        name: "synthetic".into(),
        x_final: f(n as f64 * 0.02),
        rows,
        x_ss: x_ss.to_vec(),
        u_ss: vec![],
        angle_max_rad: None,
        current_box_pu: None,
        loop_time_s: 0.0,
        u_dc_ref_pu: vec![],
        dc_balance_ss_mw: vec![],
        dc_peak_deviation_pu: vec![],
        dc_events: vec![],
        dc_energy: vec![],
    }
}

#[test]
fn the_criterion_separates_drift_pole_slip_and_run_away() {
    let d = designed();
    let x_ss: Vec<f64> = d.design.op.x_ss.iter().copied().collect();
    let ng = x_ss.len() / 2;
    let c = Criterion::default();
    // All machines rotating together at 1 rad/s (a drift of 10 rad in 10 s): in step, and
    // the frequency within 1 Hz: survived.
    let drift = trace(&x_ss, 500, |t| {
        let mut x = x_ss.clone();
        for i in 0..ng {
            x[i] += t;
            x[ng + i] = 1.0;
        }
        x
    });
    let o = sweep::judge(&d.design, &drift, &c);
    assert!(o.survived, "{o:?}");
    assert!(o.max_relative_angle_rad < 1e-9, "{o:?}");
    assert!((o.final_coi_speed_rad_s - 1.0).abs() < 1e-9, "{o:?}");
    // Machine 1 slipping a pole against the others (its angle grows by 1 rad/s relative to
    // the rest) for 10 s: lost, with the relative deviation (1 − w₁)·10 > π.
    let slip = trace(&x_ss, 500, |t| {
        let mut x = x_ss.clone();
        x[0] += t;
        x
    });
    let o = sweep::judge(&d.design, &slip, &c);
    assert!(!o.survived && o.max_relative_angle_rad > PI, "{o:?}");
    // In step but running away at 10 rad/s (> 2π) at the end: lost.
    let run_away = trace(&x_ss, 500, |t| {
        let mut x = x_ss.clone();
        for i in 0..ng {
            x[i] += 0.5 * t * t;
            x[ng + i] = t;
        }
        x
    });
    let o = sweep::judge(&d.design, &run_away, &c);
    assert!(!o.survived && o.max_relative_angle_rad < 1e-9, "{o:?}");
    // The same run-away judged with a looser frequency bound survives: the bound is used.
    let loose = Criterion {
        final_coi_speed_rad_s: 20.0,
        ..Criterion::default()
    };
    assert!(sweep::judge(&d.design, &run_away, &loose).survived);
}

/// Relative-angle deviation from the COI (weights H·S) and the final COI speed, computed
/// here independently of `sweep::judge`.
fn independent_judgement(grid: &generator::grid::Grid, t: &Trace) -> bool {
    let w: Vec<f64> = grid.generators.iter().map(|g| g.h_s * g.s_mva).collect();
    let total: f64 = w.iter().sum();
    let ng = w.len();
    let coi = |v: &[f64]| v.iter().zip(&w).map(|(a, b)| a * b).sum::<f64>() / total;
    let c_ss = coi(&t.x_ss[..ng]);
    let mut worst: f64 = 0.0;
    for r in &t.rows {
        let c = coi(&r.x[..ng]);
        for i in 0..ng {
            worst = worst.max(((r.x[i] - c) - (t.x_ss[i] - c_ss)).abs());
        }
    }
    let last_s = t.rows.last().map_or(0.0, |r| r.t_s);
    let speed = t
        .rows
        .iter()
        .filter(|r| r.t_s >= last_s - 1.0)
        .map(|r| coi(&r.x[ng..]).abs())
        .fold(0.0, f64::max);
    worst <= PI && speed <= 2.0 * PI
}

#[test]
fn cct_with_the_mpc_beats_open_loop_at_bus_8_and_files_are_written() {
    let spec_text = r#"{
        "name": "test_bus8",
        "grid": "grid.json",
        "buses": [8],
        "controllers": ["mpc", "open_loop"],
        "clearing": { "min_s": 0.02, "max_s": 0.5, "resolution_s": 0.02 },
        "duration_s": 10.0,
        "survival": { "bus": 8, "clearing_s": 0.1, "delays_s": [0.0, 0.15],
                      "loss_probabilities": [0.0], "seeds": 1 }
    }"#;
    let spec = SweepSpec::from_json(spec_text, "test.json").expect("spec");
    let d = designed();
    let result = sweep::run(&spec, GRID, d, &|| {}).expect("sweep");
    let get = |name: &str| {
        result
            .cct
            .iter()
            .find(|c| c.bus == 8 && c.controller == name)
            .expect("a result")
    };
    let (mpc, open) = (get("mpc"), get("open_loop"));
    eprintln!("{mpc:?}\n{open:?}");
    for c in [mpc, open] {
        assert_eq!(c.status, CctStatus::Bracketed, "{c:?}");
        let (s, l) = (c.survived_s.expect("s"), c.lost_s.expect("l"));
        assert!(l > s && l - s <= 0.02 + 1e-9, "{c:?}");
        assert!(c.runs <= spec.runs_per_search());
    }
    assert!(
        mpc.survived_s >= open.survived_s,
        "CCT with the MPC {:?} < open loop {:?}",
        mpc.survived_s,
        open.survived_s
    );
    // The bracket of the MPC, re-run with the checked-in controller and judged independently.
    let grid = &d.design.grid;
    for (clearing_s, expect) in [(mpc.survived_s, true), (mpc.lost_s, false)] {
        let scenario = Scenario {
            name: "bracket".into(),
            duration_s: 10.0,
            initial: Default::default(),
            controller: ControllerChoice::Mpc,
            design: Default::default(),
            measurement: Default::default(),
            faults: vec![Fault::BusFault {
                bus: 8,
                start_s: 0.5,
                duration_s: clearing_s.expect("bracketed"),
                r_pu: 0.0,
                x_pu: 0.001,
            }],
            plant_step_s: 0.001,
            pmu: None,
        };
        let mut mpc = runtime::controllers::GeneratedMpc::shipped(false);
        let survived = match runtime::sim::simulate(&d.design, &scenario, &mut mpc) {
            Ok(t) => independent_judgement(grid, &t),
            Err(runtime::RuntimeError::Plant(_)) => false,
            Err(e) => panic!("{e}"),
        };
        assert_eq!(survived, expect, "clearing {clearing_s:?}");
    }
    // Survival grid: a 150 ms delay is past d_max = 100 ms (every sample stale).
    assert_eq!(result.survival.len(), 2);
    assert!(result.survival.iter().all(|c| c.runs == 1));
    let out = std::env::temp_dir().join(format!("hvdc_sweep_test_{}", std::process::id()));
    let written = sweep::write(&spec, &result, &out).expect("write");
    for f in [
        "cct.csv",
        "summary.md",
        "sweep.json",
        "survival.csv",
        "cct.png",
        "survival_mpc.png",
    ] {
        assert!(written.iter().any(|w| w == f), "{f} not in {written:?}");
        let bytes = std::fs::read(out.join(f)).expect(f);
        assert!(bytes.len() > 50, "{f}: {} bytes", bytes.len());
    }
    assert_eq!(
        &std::fs::read(out.join("cct.png")).expect("png")[..8],
        b"\x89PNG\r\n\x1a\n"
    );
    let csv = std::fs::read_to_string(out.join("cct.csv")).expect("csv");
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(
        lines[0],
        "bus,controller,status,cct_s,lost_s,lost_by,lost_invalid_samples,runs"
    );
    assert_eq!(lines.len(), 3, "{csv}");
    assert!(lines[1].starts_with("8,mpc,bracketed,"), "{csv}");
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn bad_specs_name_the_field() {
    let d = designed();
    let base = serde_json::json!({
        "name": "bad", "grid": "grid.json",
        "clearing": { "min_s": 0.02, "max_s": 0.5, "resolution_s": 0.01 }
    });
    let check = |patch: &dyn Fn(&mut serde_json::Value), needle: &str| {
        let mut v = base.clone();
        patch(&mut v);
        let err = match SweepSpec::from_json(&v.to_string(), "spec.json") {
            Err(e) => e.to_string(),
            Ok(spec) => match spec.validate(&d.design) {
                Err(e) => e.to_string(),
                Ok(_) => panic!("accepted: {v}"),
            },
        };
        assert!(err.contains(needle), "{err:?} lacks {needle:?}");
    };
    check(
        &|v| v["clearing"]["resolution"] = 0.1.into(),
        "unknown field `resolution`",
    );
    check(
        &|v| v["buses"] = serde_json::json!([8, 99]),
        "`buses[1]` = 99",
    );
    check(&|v| v["buses"] = serde_json::json!([]), "`buses`");
    check(
        &|v| v["clearing"]["resolution_s"] = (-1.0).into(),
        "`clearing.resolution_s` = -1",
    );
    check(
        &|v| v["clearing"]["max_s"] = 0.01.into(),
        "`clearing.max_s` = 0.01",
    );
    check(
        &|v| v["duration_s"] = 1e9.into(),
        "`duration_s` = 1000000000",
    );
    check(
        &|v| v["plant_step_s"] = 0.003.into(),
        "`plant_step_s` = 0.003",
    );
    check(
        &|v| v["fault"] = serde_json::json!({"x_pu": 0.0}),
        "`fault.x_pu` = 0",
    );
    check(
        &|v| v["controllers"] = serde_json::json!(["lqr"]),
        "unknown variant `lqr`",
    );
    let survival = |patch: serde_json::Value| {
        move |v: &mut serde_json::Value| {
            let mut s = serde_json::json!({"bus": 8, "clearing_s": 0.1, "delays_s": [0.0],
                                           "loss_probabilities": [0.0]});
            for (k, x) in patch.as_object().into_iter().flatten() {
                s[k] = x.clone();
            }
            v["survival"] = s;
        }
    };
    check(
        &survival(serde_json::json!({"bus": 12})),
        "`survival.bus` = 12",
    );
    check(
        &survival(serde_json::json!({"loss_probabilities": [0.1, 1.5]})),
        "`survival.loss_probabilities[1]` = 1.5",
    );
    check(
        &survival(serde_json::json!({"seeds": 0})),
        "`survival.seeds` = 0",
    );
    check(
        &survival(serde_json::json!({"seeds": 1000, "delays_s": vec![0.0; 1000]})),
        "at most 200000 runs",
    );
    // A byte-order mark is accepted.
    let bom = format!("\u{feff}{base}");
    assert!(SweepSpec::from_json(&bom, "bom.json").is_ok());
}

#[test]
fn shipped_sweep_specs_parse_and_validate() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/sweep");
    let text = std::fs::read_to_string(root.join("kundur.json")).expect("kundur.json");
    let spec = SweepSpec::from_json(&text, "kundur.json").expect("parses");
    assert_eq!(spec.grid, "../../grid.json");
    let buses = spec.validate(&designed().design).expect("valid");
    assert_eq!(buses.len(), 11);
    let text = std::fs::read_to_string(root.join("ieee39_2links.json")).expect("ieee39");
    let spec = SweepSpec::from_json(&text, "ieee39_2links.json").expect("parses");
    assert_eq!(spec.grid, "../ieee39_2links/grid.json");
    // Every ```json block of docs/sweep.md is a valid spec for the shipped grid.
    let doc = std::fs::read_to_string(root.join("../../docs/sweep.md")).expect("docs/sweep.md");
    let mut blocks = 0;
    for part in doc.split("```json").skip(1) {
        let block = part.split("```").next().expect("closed block");
        let spec = SweepSpec::from_json(block, "docs/sweep.md").expect("doc block parses");
        spec.validate(&designed().design)
            .expect("doc block is valid");
        blocks += 1;
    }
    assert!(blocks >= 1);
}
