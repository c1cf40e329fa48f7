//! Issue 11, design time: the parallel exact-penalty sampling on the embedded solver gives
//! the multipliers clarabel gives, the emitted controller does not depend on the number of
//! threads, and the certificate's default size adapts so that a grid with three links
//! designs with the defaults (an explicit size stays guarded).

#![cfg(test)]

use generator::cap;
use generator::constraints::{self, Penalties};
use generator::design;
use generator::penalty::{self, PenaltySolver};
use generator::pipeline;
use serde_json::Value;

const SHIPPED: &str = include_str!("../../grid.json");

fn repo_file(rel: &str) -> String {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(rel);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn with_certificate_samples(text: &str, n: usize) -> String {
    let mut v: Value = serde_json::from_str(text).expect("JSON");
    v["controller"]["solver"]["certificate_samples"] = Value::from(n);
    v.to_string()
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool")
}

#[test]
fn the_emitted_controller_is_the_same_on_one_and_two_threads() {
    // 2,000 certificate samples (4 chunks) keep it fast; the exact-penalty sampling is the
    // shipped one (300 states in chunks of 8).
    let text = with_certificate_samples(SHIPPED, 2000);
    let run = |threads: usize| {
        pool(threads).install(|| {
            let designed = pipeline::design(&text).expect("designs");
            let f64_text = pipeline::emit(&designed, &text, &Default::default())
                .expect("emits")
                .text;
            (
                designed.design.penalties.clone(),
                designed.cap.cap,
                f64_text,
            )
        })
    };
    let (pen1, cap1, text1) = run(1);
    let (pen2, cap2, text2) = run(2);
    assert_eq!(
        pen1, pen2,
        "the exact-penalty choice depends on the threads"
    );
    assert_eq!(cap1, cap2, "the iteration cap depends on the threads");
    assert!(
        text1 == text2,
        "the emitted controller depends on the threads"
    );
}

/// The hard problem of every soft family of a design, with the placeholder penalties.
fn placeholder(d: &design::Design) -> generator::mpc::MpcProblem {
    constraints::build_problem(
        &d.grid,
        &d.op,
        &d.discrete,
        &d.terminal.p,
        Penalties::default(),
    )
    .expect("placeholder problem")
}

fn check_against_clarabel(text: &str, name: &str, min_active: usize) {
    let grid = generator::grid::Grid::from_json(text).expect("grid");
    let d = design::design(grid).expect("designs");
    let problem = placeholder(&d);
    // The design's sampled states (as `choose_penalties` draws them), and the same with
    // the speeds ×4, where many more states make the bounds active.
    let mut states = design::sample_region(
        &d.grid,
        problem.nx(),
        d.grid.controller.solver.region_samples,
        0x5EED_0001,
    );
    let ng = problem.nx() / 2;
    let faster: Vec<_> = states
        .iter()
        .map(|x| x.map_with_location(|i, _, v| if i < ng { v } else { 4.0 * v }))
        .collect();
    states.extend(faster);
    let mut families = 0;
    for (fi, fam) in problem.families.iter().enumerate() {
        if !matches!(fam.kind, generator::mpc::FamilyKind::Soft { .. }) {
            continue;
        }
        families += 1;
        let mut hard = problem.clone();
        hard.families[fi].kind = generator::mpc::FamilyKind::Hard;
        let qp = generator::condense::condense(&hard).expect("condense");
        let none = |_: usize, _: usize| {};
        let emb = penalty::family_multiplier_sums(&qp, fi, &states, PenaltySolver::Embedded, &none)
            .expect("embedded");
        let cla = penalty::family_multiplier_sums(&qp, fi, &states, PenaltySolver::Clarabel, &none)
            .expect("clarabel");
        assert_eq!(emb.len(), states.len());
        let max = cla.iter().flatten().fold(0.0_f64, |m, s| m.max(*s));
        assert!(max > 0.0, "{name} {}: no active bound", fam.name);
        let mut active = 0;
        for (k, (e, c)) in emb.iter().zip(cla.iter()).enumerate() {
            match (e, c) {
                (Some(e), Some(c)) => {
                    assert!(
                        (e - c).abs() <= 1e-6 * max,
                        "{name} {} state {k}: embedded Σλ {e} vs clarabel {c}",
                        fam.name
                    );
                    if *c > 1e-6 * max {
                        active += 1;
                    }
                }
                (None, None) => {}
                _ => panic!(
                    "{name} {} state {k}: feasibility differs (embedded {e:?}, clarabel {c:?})",
                    fam.name
                ),
            }
        }
        // The comparison means something only if many states make the bound active.
        eprintln!("{name} {}: {active} states with the bound active", fam.name);
        assert!(
            active >= min_active,
            "{name} {}: only {active} active",
            fam.name
        );
    }
    // And the chosen ρ agrees to the same accuracy.
    let (pe, ce) = design::choose_penalties(
        &d.grid,
        &problem,
        PenaltySolver::Embedded,
        &design::no_progress,
    )
    .expect("embedded");
    let (pc, cc) = design::choose_penalties(
        &d.grid,
        &problem,
        PenaltySolver::Clarabel,
        &design::no_progress,
    )
    .expect("clarabel");
    assert_eq!(ce.len(), cc.len());
    for (a, b) in ce.iter().zip(cc.iter()) {
        assert_eq!(a.feasible_samples, b.feasible_samples);
        assert!(
            (a.rho - b.rho).abs() <= 1e-6 * b.rho,
            "{name}: ρ {} vs {}",
            a.rho,
            b.rho
        );
    }
    assert_eq!(pe.angle.is_some(), pc.angle.is_some());
    assert_eq!(pe.voltage.is_some(), pc.voltage.is_some());
    assert!(families > 0, "{name}: no soft family");
}

#[test]
fn embedded_multipliers_match_clarabel_on_the_shipped_grid() {
    // Measured: 12 of the 586 states with the angle bound active.
    check_against_clarabel(SHIPPED, "shipped", 10);
}

#[test]
fn embedded_multipliers_match_clarabel_with_a_soft_voltage_polygon() {
    let mut v: Value = serde_json::from_str(SHIPPED).expect("JSON");
    v["controller"]["constraints"]["voltage_polygon_facets"] = Value::from(6);
    // A wider region than the shipped one, so that the design finds active angle bounds.
    v["controller"]["solver"]["region_samples"] = Value::from(100);
    v["controller"]["solver"]["region_speed_rad_s"] = Value::from(2.5);
    check_against_clarabel(&v.to_string(), "voltage polygon", 5);
}

#[test]
fn the_default_certificate_size_fits_its_budget() {
    // The shipped design, NZ = 41, NC = 80: 41 · 121² = 6.0e5 per QP, 1e11 admits 166,000:
    // the 100,000.
    assert_eq!(cap::default_certificate_samples(41, 80), 100_000);
    // IEEE 68 with three links, NZ = 121, NC = 350: 121 · 471² = 2.68e7 per QP, 1e11 admits
    // 3,725, rounded down to a multiple of 2,000.
    assert_eq!(cap::default_certificate_samples(121, 350), 2000);
    // The largest host size class: never below 2,000 while the guard admits it.
    let n = cap::default_certificate_samples(256, 1024);
    assert_eq!(n, 2000);
    assert!(cap::certificate_work(n, 256, 1024) <= cap::MAX_CERTIFICATE_WORK);
    // Beyond the guard at 2,000: the most the guard admits, at least the documented 100.
    let n = cap::default_certificate_samples(1000, 1000);
    assert!(cap::certificate_work(n, 1000, 1000) <= cap::MAX_CERTIFICATE_WORK || n == 100);
    assert!((100..2000).contains(&n), "{n}");
}

#[test]
fn three_links_on_ieee68_design_with_the_defaults() {
    let text = repo_file("scenarios/ieee68_3links/grid.json");
    let designed = pipeline::design(&text).expect("IEEE 68 with three links designs");
    let qp = &designed.design.qp;
    let n = cap::default_certificate_samples(qp.nz, qp.nc());
    let c = designed.cap.certificate.as_ref().expect("measured");
    assert_eq!(c.samples, n, "the default size was used");
    assert!(n < 100_000, "the issue's 100,000 do not fit this QP: {n}");
    assert_eq!(c.epsilon, cap::scenario_epsilon(n, cap::CERTIFICATE_RISK));
    // An explicit size stays as given and guarded.
    let err = pipeline::design(&with_certificate_samples(&text, 100_000))
        .expect_err("100,000 explicit samples are over the guard on this QP")
        .to_string();
    for needle in [
        "controller.solver",
        "certificate_samples",
        "100000",
        "too long",
    ] {
        assert!(err.contains(needle), "{needle} missing in: {err}");
    }
}
