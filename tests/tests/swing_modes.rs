//! `linearise::modes` (faer; the NG-sized problem where every machine has the same D/M,
//! `generator::swing_modes`) against nalgebra's Schur form of the full 2NG × 2NG Â
//! (`linalg::complex_eigenvalues`, what the modes were computed with before) on the grids
//! the model tests cover: the shipped grid (explicit and power-flow points), Kundur without
//! the link, IEEE 39 with two links, IEEE 68 with three links, and MATPOWER case118 with
//! the default machine data; each as given and with D/M made uniform or non-uniform, so
//! that both methods run on every grid.

#![cfg(test)]

mod common;

use generator::grid::Grid;
use generator::import::{Settings, matpower};
use generator::swing_modes::{self, Method};
use generator::{linalg, linearise, operating_point};
use num_complex::Complex64 as C64;
use serde_json::Value;

/// Largest difference to nalgebra's eigenvalues allowed, relative to max |λ|.
const REL_TOL: f64 = 1e-8;

fn repo_file(rel: &str) -> String {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(rel);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn sorted(mut v: Vec<C64>) -> Vec<C64> {
    v.sort_by(|a, b| {
        b.re.total_cmp(&a.re)
            .then(b.im.abs().total_cmp(&a.im.abs()))
            .then(b.im.total_cmp(&a.im))
    });
    v
}

/// Each of `a` matched to its nearest unused one of `b`; the largest distance.
fn match_distance(a: &[C64], b: &[C64]) -> f64 {
    let mut used = vec![false; b.len()];
    let mut worst: f64 = 0.0;
    for x in a {
        let (k, d) = b
            .iter()
            .enumerate()
            .filter(|(k, _)| !used[*k])
            .map(|(k, y)| (k, (x - y).norm()))
            .min_by(|p, q| p.1.total_cmp(&q.1))
            .expect("same count");
        used[k] = true;
        worst = worst.max(d);
    }
    worst
}

/// Compare, excluding the modes both methods put within `zero_band` of 0 (the double zero
/// of the rigid rotation in a grid without converters, returned as ±√ε‖Â‖-sized noise by
/// every method). Returns the method used.
fn check(grid: &Grid, name: &str) -> Method {
    let op = operating_point::compute(grid).expect("operating point");
    let a = linearise::linearise(&op).a;
    let reference = linalg::complex_eigenvalues(&a, "A").expect("nalgebra Schur");
    let (_, method) = swing_modes::swing_eigenvalues(&a, "A").expect("faer");
    let modes = linearise::modes(&a).expect("modes");
    let got: Vec<C64> = modes.iter().map(|m| C64::new(m.re, m.im)).collect();
    assert_eq!(got.len(), reference.len(), "{name}");
    let scale = reference.iter().map(|l| l.norm()).fold(0.0, f64::max);
    let zero_band = 1e-5 * scale;
    let outside =
        |v: &[C64]| -> Vec<C64> { v.iter().copied().filter(|l| l.norm() > zero_band).collect() };
    let (g, r) = (outside(&got), outside(&reference));
    assert_eq!(g.len(), r.len(), "{name}: modes near 0 differ in number");
    let d = match_distance(&g, &r).max(match_distance(&r, &g));
    eprintln!(
        "{name}: {method:?}, 2NG = {}, max |λ| = {scale:.3}, max distance {:.2e} (relative {:.2e}), {} within {zero_band:.1e} of 0",
        a.nrows(),
        d,
        d / scale,
        got.len() - g.len()
    );
    assert!(d <= REL_TOL * scale, "{name}: {d:e} > {REL_TOL:e}·{scale}");
    // linearise::modes sorts as before.
    assert_eq!(got, sorted(got.clone()), "{name}: order");
    method
}

/// The same grid with D_k = c·M_k (uniform ratio; c = 0 keeps D = 0) or D_k = k + 1 pu.
fn with_damping(v: &Value, uniform: bool) -> Value {
    let mut v = v.clone();
    if let Some(gens) = v["generators"].as_array_mut() {
        for (k, g) in gens.iter_mut().enumerate() {
            let d = if uniform { 0.0 } else { (k % 5) as f64 + 1.0 };
            g["d_pu"] = serde_json::json!(d);
        }
    }
    v
}

fn both(v: &Value, name: &str) {
    let g = common::grid(&with_damping(v, true));
    assert_eq!(check(&g, &format!("{name}, D = 0")), Method::Reduced);
    let g = common::grid(&with_damping(v, false));
    assert_eq!(check(&g, &format!("{name}, D non-uniform")), Method::Full);
}

#[test]
fn modes_match_nalgebra_on_the_shipped_grid_and_kundur() {
    check(
        &common::grid(&common::shipped()),
        "shipped (explicit point)",
    );
    both(&common::shipped_power_flow(), "shipped (power flow)");
    both(&common::kundur_no_hvdc(), "Kundur without the link");
}

#[test]
fn modes_match_nalgebra_on_ieee39_and_ieee68() {
    for (file, name) in [
        ("scenarios/ieee39_2links/grid.json", "IEEE 39, two links"),
        ("scenarios/ieee68_3links/grid.json", "IEEE 68, three links"),
    ] {
        let v: Value = serde_json::from_str(&repo_file(file)).expect("json");
        check(&common::grid(&v), name);
        both(&v, name);
    }
}

#[test]
fn modes_match_nalgebra_on_case118_with_default_machines() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/matpower/case118.m");
    let grid = matpower::import(&path, None, &Settings::default()).expect("imports");
    // The stated default machine data has D = 0 for every unit: the reduced problem.
    assert_eq!(check(&grid, "case118 (defaults)"), Method::Reduced);
    let v: Value =
        serde_json::from_str(&generator::import::grid_to_json(&grid).expect("json")).expect("json");
    let g =
        generator::import::parse_grid_any_size(&with_damping(&v, false).to_string()).expect("grid");
    assert_eq!(check(&g, "case118, D non-uniform"), Method::Full);
}

#[test]
fn the_reduction_is_only_taken_for_the_exact_structure() {
    let g = common::grid(&common::shipped_power_flow());
    let op = operating_point::compute(&g).expect("op");
    let mut a = linearise::linearise(&op).a;
    assert_eq!(swing_modes::uniform_damping(&a), Some(0.0));
    let ng = a.nrows() / 2;
    a[(ng + 1, ng + 1)] = -1e-12;
    assert_eq!(swing_modes::uniform_damping(&a), None);
    a[(ng + 1, ng + 1)] = 0.0;
    a[(0, 1)] = 1e-300;
    assert_eq!(swing_modes::uniform_damping(&a), None);
}
