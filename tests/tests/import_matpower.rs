//! MATPOWER import against the values the case files carry: the stored power-flow solution
//! (VM, VA of every bus) to 1e-4 pu and 0.01°, with the project's power flow on the
//! imported grid.json. The files are MATPOWER's own (`tests/data/matpower/`, BSD-3-Clause).

#![cfg(test)]

use std::path::{Path, PathBuf};

use generator::grid::Grid;
use generator::import::{self, MachineTable, Settings, matpower};
use generator::network::{Topology, bus_admittance};
use generator::powerflow::{self, NewtonAlgebra, PowerFlow};
use generator::{powerflow_limits, sparse};
use nalgebra::DVector;
use num_complex::Complex64 as C64;

const TOL_VM_PU: f64 = 1e-4;
const TOL_VA_DEG: f64 = 0.01;

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("data/matpower")
        .join(name)
}

/// Import a case with the stated machine defaults, write it as grid.json text and read it
/// back as the pipeline would (so the written file is what is tested).
fn import_roundtrip(name: &str) -> (matpower::MatpowerCase, Grid) {
    let case = matpower::read(&data(name)).expect("case parses");
    let grid = matpower::import(&data(name), None, &Settings::default()).expect("imports");
    let text = import::grid_to_json(&grid).expect("json");
    let back = import::parse_grid_any_size(&text).expect("written grid.json parses");
    assert_eq!(back, grid, "grid.json round trip");
    (case, back)
}

/// Largest |ΔVM| (pu) and |ΔVA| (deg) against the stored solution, with their buses.
fn compare(reference: &[(u32, f64, f64)], grid: &Grid, pf: &PowerFlow) -> ((f64, u32), (f64, u32)) {
    let index = grid.bus_index();
    let mut worst_vm = (0.0, 0);
    let mut worst_va = (0.0, 0);
    for &(bus, vm, va) in reference {
        let Some(&i) = index.get(&bus) else { continue };
        let v = pf.v[i];
        let dvm = (v.norm() - vm).abs();
        let mut dva = (v.arg().to_degrees() - va).abs();
        dva = dva.min((dva - 360.0).abs());
        if dvm > worst_vm.0 {
            worst_vm = (dvm, bus);
        }
        if dva > worst_va.0 {
            worst_va = (dva, bus);
        }
    }
    (worst_vm, worst_va)
}

/// The power flow without reactive limits, on the path `inspect` takes (sparse above
/// `sparse::DENSE_MAX_BUSES` buses).
fn limit_free_power_flow(grid: &Grid) -> PowerFlow {
    if grid.buses.len() > sparse::DENSE_MAX_BUSES {
        let ybus = sparse::bus_admittance(grid, &Topology::default()).expect("sparse Y");
        powerflow::solve_with(grid, &ybus).expect("power flow")
    } else {
        powerflow::solve(grid, &bus_admittance(grid, &Topology::default())).expect("power flow")
    }
}

/// The stored solutions were made with MATPOWER's default `pf.enforce_q_lims = 0`, so the
/// comparison uses the Newton power flow without reactive limits (with limits, case39's
/// bus 37 switches to PQ and moves 5e-4 pu).
fn check_stored_solution(name: &str) {
    let (case, grid) = import_roundtrip(name);
    let ybus = bus_admittance(&grid, &Topology::default());
    let pf = powerflow::solve(&grid, &ybus).expect("power flow");
    let stored = case.stored_voltages().expect("stored voltages");
    let ((dvm, bvm), (dva, bva)) = compare(&stored, &grid, &pf);
    println!("{name}: max |ΔVM| = {dvm:.2e} pu at bus {bvm}, max |ΔVA| = {dva:.2e}° at bus {bva}");
    assert!(dvm <= TOL_VM_PU, "{name}: |ΔVM| = {dvm:e} pu at bus {bvm}");
    assert!(dva <= TOL_VA_DEG, "{name}: |ΔVA| = {dva:e}° at bus {bva}");
}

/// case14 and case118 store the IEEE Common Data Format solutions (VM to 3 decimals, VA
/// to 2), which MATPOWER's Newton power flow does not reproduce: PYPOWER's runpf (an
/// independent port of it) is off by 1.33e-3 pu at bus 4 of case14 and 1.73e-2 pu at bus
/// 30 of case118, as this project's power flow is. The 1e-4 pu / 0.01° check against the
/// file cannot be met by either; these cases are checked against PYPOWER's solution
/// instead (`tests/data/matpower/pypower_reference.py` made the CSV files), and the
/// stored values are checked to be as far off as PYPOWER finds them.
fn check_against_pypower(name: &str, csv: &str, stored_off_vm_pu: f64) {
    let (case, grid) = import_roundtrip(name);
    let pf = limit_free_power_flow(&grid);
    let text = std::fs::read_to_string(data(csv)).expect("reference csv");
    let reference: Vec<(u32, f64, f64)> = text
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[0].parse().expect("bus"),
                f[1].parse().expect("vm"),
                f[2].parse().expect("va"),
            )
        })
        .collect();
    assert_eq!(reference.len(), grid.buses.len());
    let ((dvm, bvm), (dva, bva)) = compare(&reference, &grid, &pf);
    println!(
        "{name} vs PYPOWER: max |ΔVM| = {dvm:.2e} pu at bus {bvm}, max |ΔVA| = {dva:.2e}° at bus {bva}"
    );
    assert!(dvm <= 1e-8, "{name}: |ΔVM| = {dvm:e} pu at bus {bvm}");
    assert!(dva <= 1e-6, "{name}: |ΔVA| = {dva:e}° at bus {bva}");
    let stored = case.stored_voltages().expect("stored voltages");
    let ((svm, _), _) = compare(&stored, &grid, &pf);
    assert!(
        (svm - stored_off_vm_pu).abs() < 1e-5,
        "{name}: stored VM off by {svm:e}"
    );
}

#[test]
fn case14_matches_pypower_and_its_stored_solution_is_the_ieee_one() {
    check_against_pypower("case14.m", "pypower_case14.csv", 1.33e-3);
}

#[test]
fn case118_matches_pypower_and_its_stored_solution_is_the_ieee_one() {
    check_against_pypower("case118.m", "pypower_case118.csv", 1.733e-2);
}

#[test]
fn case39_matches_its_stored_solution() {
    check_stored_solution("case39.m");
}

/// case_ACTIVSg2000's stored VM/VA are not a limit-free Newton solution: PYPOWER's runpf
/// (ENFORCE_Q_LIMS = 0) on the same bus/gen/branch data is 3.52e-2 pu off them at bus 4195,
/// as this project's power flow is (the same maximum at the same bus). The limit-free
/// power flow is checked against PYPOWER's; the stored solution is the one with reactive
/// limits (`case_activsg2000_with_q_limits_matches_its_stored_solution`).
#[test]
fn case_activsg2000_matches_pypower() {
    check_against_pypower(
        "case_ACTIVSg2000.m",
        "pypower_case_ACTIVSg2000.csv",
        3.523e-2,
    );
}

/// Largest |ΔP| (pu) at a non-slack bus and the sum of ΔP over them, of the grid at the
/// file's stored voltages: the residual of the stored solution with respect to the data.
fn stored_p_residual(grid: &Grid, stored: &[(u32, f64, f64)]) -> (f64, f64) {
    let base = grid.system.base_mva;
    let index = grid.bus_index();
    let mut v = DVector::<C64>::zeros(grid.buses.len());
    for &(bus, vm, va) in stored {
        if let Some(&i) = index.get(&bus) {
            v[i] = C64::from_polar(vm, va.to_radians());
        }
    }
    let ybus = sparse::bus_admittance(grid, &Topology::default()).expect("sparse Y");
    let i_bus = ybus.current(&v);
    let mut p_spec = vec![0.0; v.len()];
    let mut slack = vec![false; v.len()];
    for g in &grid.generators {
        p_spec[index[&g.bus]] += g.p_mw / base;
        slack[index[&g.bus]] |= g.slack;
    }
    for l in &grid.loads {
        p_spec[index[&l.bus]] -= l.p_mw / base;
    }
    let (mut worst, mut sum) = (0.0f64, 0.0);
    for i in (0..v.len()).filter(|&i| !slack[i]) {
        let dp = (v[i] * i_bus[i].conj()).re - p_spec[i];
        worst = worst.max(dp.abs());
        sum += dp;
    }
    (worst, sum)
}

/// With reactive limits (PV→PQ switching, and back: `powerflow_limits`) the power flow
/// reproduces the stored VM of case_ACTIVSg2000 to the issue's 1e-4 pu, and the stored
/// angles to 0.046°, not 0.01°: the stored solution is converged only to about
/// PowerWorld's default 0.1 MVA (its P residual at the stored voltages is up to
/// 5.7e-4 pu at a PV bus, 1.57 MW summed over the non-slack buses), so the slack's bus
/// here produces 1.67 MW more than the stored PG and every other angle sits 0.031–0.046°
/// below the stored one (a common offset, not a local error: within ±0.012° of its
/// median). MATPOWER's rule alone (no switching back) is 3.6e-2 pu off.
#[test]
fn case_activsg2000_with_q_limits_matches_its_stored_solution() {
    let (case, grid) = import_roundtrip("case_ACTIVSg2000.m");
    let ybus = sparse::bus_admittance(&grid, &Topology::default()).expect("sparse Y");
    let pf = powerflow_limits::solve(&grid, &ybus).expect("power flow with limits");
    let stored = case.stored_voltages().expect("stored voltages");
    let ((dvm, bvm), (dva, bva)) = compare(&stored, &grid, &pf);
    println!(
        "case_ACTIVSg2000 with Q limits: max |ΔVM| = {dvm:.2e} pu at bus {bvm}, max |ΔVA| = {dva:.2e}° at bus {bva}, {} buses at a limit",
        pf.switched_to_pq.len()
    );
    assert!(dvm <= TOL_VM_PU, "|ΔVM| = {dvm:e} pu at bus {bvm}");
    assert!(dva <= 0.05, "|ΔVA| = {dva:e}° at bus {bva}");
    // The angle deviation is one common offset (the slack bus is the reference).
    let index = grid.bus_index();
    let slack_bus = grid.generators.iter().find(|g| g.slack).expect("slack").bus;
    let mut offsets: Vec<f64> = stored
        .iter()
        .filter(|s| s.0 != slack_bus)
        .map(|&(bus, _, va)| pf.v[index[&bus]].arg().to_degrees() - va)
        .collect();
    offsets.sort_by(f64::total_cmp);
    let median = offsets[offsets.len() / 2];
    let spread = offsets
        .iter()
        .map(|d| (d - median).abs())
        .fold(0.0, f64::max);
    println!("  ΔVA: median {median:.4}°, spread about it {spread:.4}°");
    assert!((-0.05..-0.03).contains(&median), "median ΔVA {median}°");
    assert!(spread <= 0.012, "ΔVA spread {spread}° about {median}°");
    // Its cause: the stored solution's residual, and the slack's output that balances it.
    let (p_worst, p_sum) = stored_p_residual(&grid, &stored);
    let k_slack = grid.generators.iter().position(|g| g.slack).expect("slack");
    let slack_extra_mw =
        pf.gen_p_pu[k_slack] * grid.system.base_mva - grid.generators[k_slack].p_mw;
    println!(
        "  stored solution's P residual: max {p_worst:.2e} pu, sum {:.2} MW; slack here {slack_extra_mw:.2} MW above its stored PG",
        p_sum * grid.system.base_mva
    );
    assert!((1e-4..1e-3).contains(&p_worst), "{p_worst}");
    assert!(
        (slack_extra_mw - p_sum * grid.system.base_mva).abs() < 0.2,
        "{slack_extra_mw} MW vs {p_sum} pu"
    );
}

#[test]
fn case9_has_no_stored_solution_but_imports_and_solves() {
    // case9.m stores a flat start (VM = 1, VA = 0 at every bus), not a solution: there is
    // nothing to compare with. The import must still give a grid whose power flow meets
    // the generators' set-points.
    let (case, grid) = import_roundtrip("case9.m");
    let stored = case.stored_voltages().expect("stored");
    assert!(stored.iter().all(|&(_, vm, va)| vm == 1.0 && va == 0.0));
    let pf = powerflow::solve(&grid, &bus_admittance(&grid, &Topology::default())).expect("pf");
    let index = grid.bus_index();
    for g in &grid.generators {
        assert!((pf.v[index[&g.bus]].norm() - g.v_set_pu).abs() < 1e-9);
    }
    assert_eq!(grid.generators.len(), 3);
    let report = grid.import.as_ref().expect("import key");
    assert!(
        report.ignored.iter().any(|s| s.contains("mpc.gencost")),
        "{report:?}"
    );
    assert!(
        report
            .defaults_used
            .iter()
            .any(|s| s.contains("3 machines") && s.contains("H = 4")),
        "{report:?}"
    );
    assert!(report.defaults_used.iter().any(|s| s.contains("f_hz = 60")));
}

#[test]
fn machines_supplement_overrides_the_defaults() {
    let dir = std::env::temp_dir().join(format!("import_matpower_{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let file = dir.join("machines.json");
    std::fs::write(
        &file,
        r#"{"machines": [{"bus": 2, "id": "1", "h_s": 6.4, "xd_prime_pu": 0.12, "d_pu": 2.0, "s_mva": 250.0}]}"#,
    )
    .expect("write");
    let table = MachineTable::from_machines_file(&file).expect("supplement");
    let grid =
        matpower::import(&data("case9.m"), Some(&table), &Settings::default()).expect("import");
    let g2 = grid
        .generators
        .iter()
        .find(|g| g.bus == 2)
        .expect("gen at bus 2");
    assert_eq!(
        (g2.h_s, g2.xd_prime_pu, g2.d_pu, g2.s_mva),
        (6.4, 0.12, 2.0, 250.0)
    );
    let g1 = grid
        .generators
        .iter()
        .find(|g| g.bus == 1)
        .expect("gen at bus 1");
    // Stated defaults on max(MBASE, PMAX, |S|): case9 writes MBASE 100 for a 250 MW unit.
    assert_eq!((g1.h_s, g1.xd_prime_pu, g1.s_mva), (4.0, 0.3, 250.0));
    assert!(g1.slack);
    let _ = std::fs::remove_dir_all(&dir);
}
