//! PSS/E RAW and DYR import: the parsed records against the files' own values, the power
//! flow of each imported case against the solution stored in it, and bad input.
#![cfg(test)]
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    clippy::panic,
    clippy::type_complexity
)] // test helpers outside #[test] fns

use std::path::PathBuf;

use generator::import::{dyr, psse, psse_raw};

fn data(name: &str) -> (String, String) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("data/psse")
        .join(name);
    let text = std::fs::read_to_string(&path).expect("test data");
    (text, path.display().to_string())
}

const RAW_FILES: [&str; 8] = [
    "11BUS_KUNDUR.raw",
    "case14.raw",
    "case14_with_pst3w.raw",
    "case4_zero_impedance_3wt.raw",
    "case14_zero_impedance_branch.raw",
    "case11_with_synchronous_condensers.raw",
    "case25_v35_savnwb.raw",
    "ACTIVSg2000.RAW",
];

#[test]
fn every_raw_file_parses() {
    for f in RAW_FILES {
        let (text, name) = data(f);
        let case = psse_raw::parse(&text, &name).unwrap_or_else(|e| panic!("{e}"));
        eprintln!(
            "{f}: v{} {} buses {} loads {} gens {} branches {} xfmr {} swsh {} vsc skipped {:?}",
            case.case.version,
            case.buses.len(),
            case.loads.len(),
            case.generators.len(),
            case.branches.len(),
            case.transformers.len(),
            case.switched_shunts.len(),
            case.vsc_lines.len(),
            case.skipped
        );
    }
}

/// Kundur's machines, read by hand from `11BUS_KUNDUR_B.dyr`: GENROU with
/// H = 6.5 s (G1, G2) and 6.175 s (G3, G4), D = 0, X'd = 0.30 pu (the 9th constant),
/// and one SEXS exciter and one HYGOV governor per machine, ignored.
#[test]
fn kundur_dyr_machines_are_the_files_values() {
    let (text, name) = data("11BUS_KUNDUR_B.dyr");
    let dyr = dyr::parse(&text, &name).unwrap();
    let got: Vec<(u32, &str, f64, f64, Option<f64>, Option<f64>)> = dyr
        .machines
        .iter()
        .map(|m| (m.bus, m.id.as_str(), m.h_s, m.d_pu, m.xd_prime_pu, m.ra_pu))
        .collect();
    let expected = vec![
        (1, "1", 6.5, 0.0, Some(0.30), Some(0.0)),
        (2, "1", 6.5, 0.0, Some(0.30), Some(0.0)),
        (3, "1", 6.175, 0.0, Some(0.30), Some(0.0)),
        (4, "1", 6.175, 0.0, Some(0.30), Some(0.0)),
    ];
    assert_eq!(got, expected);
    assert!(
        dyr.machines
            .iter()
            .all(|m| m.model == dyr::MachineModel::Genrou)
    );
    assert_eq!(dyr.ignored.get("SEXS"), Some(&4));
    assert_eq!(dyr.ignored.get("HYGOV"), Some(&4));
    assert_eq!(dyr.ignored.len(), 2);
}

/// ACTIVSg2000's DYR: 410 GENROU + 25 GENSAL = 435 machines (counted with
/// `grep -c` on the file); the first record is bus 1048 GENROU with H = 5.0 s, D = 0,
/// X'd = 0.1702 pu (the 9th constant, on the second line: the record spans two lines).
#[test]
fn activsg2000_dyr_has_435_machines() {
    let (text, name) = data("ACTIVSg2000_dynamics.dyr");
    let dyr = dyr::parse(&text, &name).unwrap();
    assert_eq!(dyr.machines.len(), 435);
    let n_genrou = dyr
        .machines
        .iter()
        .filter(|m| m.model == dyr::MachineModel::Genrou)
        .count();
    assert_eq!(n_genrou, 410);
    let m = &dyr.machines[0];
    assert_eq!((m.bus, m.id.as_str()), (1048, "1"));
    assert_eq!((m.h_s, m.d_pu, m.xd_prime_pu), (5.0, 0.0, Some(0.1702)));
    assert_eq!(dyr.ignored.get("GGOV1"), Some(&367));
    assert_eq!(dyr.ignored.get("IEEEST"), Some(&434));
}

/// The imported case's power flow (the project's, with PV→PQ switching) and the largest
/// deviations from the voltages stored in the file: (|ΔVM| pu, bus, |ΔVA| degrees, bus),
/// over every original in-service bus (merged buses compared at their representative) and
/// the star points of three-winding transformers.
fn stored_deviation(file: &str, dyr: Option<&str>) -> (f64, u32, f64, u32) {
    let (text, name) = data(file);
    let dyr_text = dyr.map(data);
    let grid = psse::import(
        &text,
        &name,
        dyr_text.as_ref().map(|(t, n)| (t.as_str(), n.as_str())),
        &Default::default(),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let raw = psse_raw::parse(&text, &name).unwrap();
    let net = psse::convert(&raw, &name, None).unwrap();
    let grid = grid.in_service().unwrap();
    // The path `inspect` takes: sparse above sparse::DENSE_MAX_BUSES buses.
    let pf = if grid.buses.len() > generator::sparse::DENSE_MAX_BUSES {
        let ybus = generator::sparse::bus_admittance(&grid, &Default::default()).unwrap();
        generator::powerflow_limits::solve(&grid, &ybus)
    } else {
        let ybus = generator::network::bus_admittance(&grid, &Default::default());
        generator::powerflow_limits::solve(&grid, &ybus)
    }
    .unwrap_or_else(|e| panic!("{file}: {e}"));
    let index = grid.bus_index();
    if std::env::var("PSSE_DEBUG").is_ok() {
        eprintln!("{file}: switched to PQ {:?}", pf.switched_to_pq);
    }
    let mut stored: Vec<(u32, u32, (f64, f64))> = raw
        .buses
        .iter()
        .filter(|b| b.ide != 4)
        .map(|b| (b.id, net.bus_map[&b.id], (b.vm_pu, b.va_deg)))
        .collect();
    for b in &net.buses {
        if !raw.buses.iter().any(|r| r.id == b.id) {
            stored.push((b.id, b.id, b.stored_v));
        }
    }
    let mut worst = (0.0, 0, 0.0, 0);
    for (id, rep, (vm, va)) in stored {
        let v = pf.v[index[&rep]];
        let dm = (v.norm() - vm).abs();
        let da = ((v.arg().to_degrees() - va) + 180.0).rem_euclid(360.0) - 180.0;
        if std::env::var("PSSE_DEBUG").is_ok() && (dm > VM_TOL_PU || da.abs() > VA_TOL_DEG) {
            eprintln!(
                "  bus {id} (at {rep}): VM {:.5} stored {vm:.5}, VA {:.4} stored {va:.4}",
                v.norm(),
                v.arg().to_degrees()
            );
        }
        if dm > worst.0 {
            worst.0 = dm;
            worst.1 = id;
        }
        if da.abs() > worst.2 {
            worst.2 = da.abs();
            worst.3 = id;
        }
    }
    eprintln!(
        "{file}: |dVM| {:.2e} pu at {}, |dVA| {:.2e} deg at {}",
        worst.0, worst.1, worst.2, worst.3
    );
    worst
}

/// Largest power mismatch, pu, of the imported grid at the voltages stored in the file:
/// |ΔP| at every non-swing bus, |ΔQ| at buses without a voltage-regulating unit. A stored
/// solution of the data has a mismatch of the order of the file's rounding.
fn stored_mismatch(file: &str) -> (f64, u32) {
    let (grid, net) = imported(file);
    let mut worst = (0.0, 0);
    for (bus, (dp, dq)) in mismatches(&grid, &net) {
        let m = dp.abs().max(dq.map_or(0.0, f64::abs));
        if m > worst.0 {
            worst = (m, bus);
        }
    }
    eprintln!(
        "{file}: mismatch at the stored voltages {:.2e} pu at bus {}",
        worst.0, worst.1
    );
    worst
}

/// The in-service imported grid (without DYR) and the converted network.
fn imported(file: &str) -> (generator::grid::Grid, psse::PsseNetwork) {
    let (text, name) = data(file);
    let grid = psse::import(&text, &name, None, &Default::default())
        .unwrap()
        .in_service()
        .unwrap();
    let raw = psse_raw::parse(&text, &name).unwrap();
    let net = psse::convert(&raw, &name, None).unwrap();
    (grid, net)
}

/// Power mismatch of `grid` at the voltages stored in the file, pu, by bus: ΔP at every
/// non-swing bus, ΔQ (`None` at buses with a voltage-regulating unit). Computed − scheduled
/// injection. Links are not counted (none of the files' links carries power in its stored
/// solution).
fn mismatches(
    grid: &generator::grid::Grid,
    net: &psse::PsseNetwork,
) -> std::collections::BTreeMap<u32, (f64, Option<f64>)> {
    use generator::network::C64;
    let base = grid.system.base_mva;
    let ybus = generator::network::bus_admittance(grid, &Default::default());
    let v: Vec<C64> = grid
        .buses
        .iter()
        .map(|b| {
            let s = net.buses.iter().find(|n| n.id == b.id).unwrap().stored_v;
            C64::from_polar(s.0, s.1.to_radians())
        })
        .collect();
    let index = grid.bus_index();
    let nb = v.len();
    let mut spec = vec![C64::new(0.0, 0.0); nb];
    let mut pv = vec![false; nb];
    let mut slack = vec![false; nb];
    for g in &grid.generators {
        let i = index[&g.bus];
        spec[i] += C64::new(g.p_mw / base, 0.0);
        pv[i] = true;
        slack[i] |= g.slack;
    }
    for u in &grid.static_generators {
        let i = index[&u.bus];
        spec[i] += C64::new(u.p_mw / base, u.q_mvar / base);
        pv[i] |= u.v_set_pu.is_some();
    }
    for l in &grid.loads {
        spec[index[&l.bus]] -= C64::new(l.p_mw / base, l.q_mvar / base);
    }
    let mut out = std::collections::BTreeMap::new();
    for i in 0..nb {
        if slack[i] {
            continue;
        }
        let s: C64 = v[i] * (0..nb).map(|k| ybus[(i, k)] * v[k]).sum::<C64>().conj();
        let dq = (!pv[i]).then_some(s.im - spec[i].im);
        out.insert(grid.buses[i].id, (s.re - spec[i].re, dq));
    }
    out
}

/// PSS/E's zero-impedance transformers, shown by case14_with_pst3w.raw's stored solution:
/// its transformers of X = 1e-4 pu (= THRSHZ) with ratios 0.85–1.05 and shifts of −120° to
/// 150° have their buses within 0.05° of each other, so PSS/E applied neither. With the
/// importer's rule (ratio 1, no shift, X = THRSHZ kept) the mismatch at the stored voltages
/// at the buses they touch (106; 112 with 113; the star points 602, 603 and bus 107 on the
/// star 602) is
/// at most 0.12 pu, the rounding of 5-decimal voltages across 1e-4 pu. Control: restoring
/// the file's ratio 0.85 of 106-105 makes the mismatch at 106 thousands of pu.
#[test]
fn zero_impedance_transformers_apply_no_ratio_or_shift_as_in_the_stored_solution() {
    let (mut grid, net) = imported("case14_with_pst3w.raw");
    let m = mismatches(&grid, &net);
    for bus in [106, 107, 112, 602, 603] {
        let (dp, dq) = m[&bus];
        eprintln!("bus {bus}: dP {dp:.4} pu, dQ {dq:?} pu");
        assert!(
            dp.abs() < 0.05 && dq.unwrap().abs() < 0.15,
            "bus {bus}: {dp} {dq:?}"
        );
    }
    let t = grid
        .transformers
        .iter_mut()
        .find(|t| (t.from, t.to) == (106, 104))
        .unwrap();
    assert_eq!((t.tap_pu, t.shift_deg, t.x_pu), (1.0, 0.0, 1e-4));
    t.tap_pu = 0.85;
    let (dp, dq) = mismatches(&grid, &net)[&106];
    assert!(dp.abs().max(dq.unwrap().abs()) > 1e3, "{dp} {dq:?}");
}

/// PSS/E ignores a machine at a load bus (IDE 1): bus 111 of case14_with_pst3w.raw
/// (PG 90 MW, QG 784.759 MVAr, IDE 1) is the rectifier of the DC line. At the stored
/// voltages, without the unit and with the DC line's converter loads removed, the
/// mismatch at 111 is 0.52 MW, 0.02 MVAr; with the unit injecting it would be its PG, QG.
#[test]
fn a_machine_at_a_load_bus_is_out_of_service_as_in_the_stored_solution() {
    let (mut grid, net) = imported("case14_with_pst3w.raw");
    assert!(grid.static_generators.iter().all(|u| u.bus != 111));
    assert!(grid.generators.iter().all(|u| u.bus != 111));
    let report = grid.import.as_ref().unwrap();
    assert!(
        report
            .dropped
            .iter()
            .any(|d| d.contains("generator 111") && d.contains("IDE 1"))
    );
    // The converter loads of the two-terminal DC line (at 111 and 104) out, as in the
    // stored solution (which carries no DC power).
    let n = grid.loads.len();
    grid.loads.truncate(n - 2);
    let (dp, dq) = mismatches(&grid, &net)[&111];
    assert!(dp.abs() < 0.01 && dq.unwrap().abs() < 0.01, "{dp} {dq:?}");
}

/// The tolerance against the stored solution.
const VM_TOL_PU: f64 = 1e-4;
const VA_TOL_DEG: f64 = 0.01;

#[test]
fn kundur_power_flow_matches_the_stored_solution() {
    // The stored solution is one of the data: 7.5e-4 pu mismatch at the stored (5-decimal) voltages.
    assert!(stored_mismatch("11BUS_KUNDUR.raw").0 < 1e-3);
    for dyr in [None, Some("11BUS_KUNDUR_B.dyr")] {
        let (dvm, _, dva, _) = stored_deviation("11BUS_KUNDUR.raw", dyr);
        assert!(dvm <= VM_TOL_PU && dva <= VA_TOL_DEG, "{dvm} pu, {dva} deg");
    }
}

/// case14.raw stores the IEEE common-format solution (3 decimals of pu, 2 of a degree),
/// which is not a solution of its own data: at the stored voltages the mismatch is 4.2e-2 pu
/// (bus 4), far above the rounding. The power flow of the data differs from it by 1.3e-3 pu
/// and 0.017° (bus 4; MATPOWER's case14 gives the same 1.018 pu there), so the bound here
/// is 2e-3 pu and 0.02°, not the 1e-4 pu and 0.01°.
#[test]
fn case14_power_flow_is_within_the_stored_solutions_rounding_error() {
    assert!(stored_mismatch("case14.raw").0 > 1e-2);
    let (dvm, _, dva, _) = stored_deviation("case14.raw", None);
    assert!(dvm <= 2e-3 && dva <= 0.02, "{dvm} pu, {dva} deg");
}

/// case11_with_synchronous_condensers.raw is Kundur's grid with its transformers as lines
/// and two condensers at buses 10 and 11 (IDE 2), but it stores Kundur's bus voltages
/// unchanged (e.g. bus 10 at 0.98347 pu while its condenser regulates 1.03 pu within its
/// ±300 MVAr): the stored voltages are no solution of its data (mismatch 2.2e-2 pu at bus
/// 6). Checked: the import solves (condenser 10 reaches its 300 MVAr limit) and the
/// generator buses 1–4 hold their set-points.
#[test]
fn case11_stored_solution_is_not_its_own() {
    assert!(stored_mismatch("case11_with_synchronous_condensers.raw").0 > 1e-2);
    let (dvm, _, _, _) = stored_deviation("case11_with_synchronous_condensers.raw", None);
    assert!(dvm > 1e-2, "the stored voltages are Kundur's: {dvm}");
}

/// Stored star point 1.011 pu ∠ −14.89° of W-LIBER3 (windings' ANG all 0, terminal buses
/// within 0.07° of the swing): not consistent with the data (mismatch 26.9 pu at the star
/// bus 105 at the stored voltages). Power flow of the import: |ΔVM| 1.4e-2 pu, |ΔVA| 14.8°
/// at the star. Re-checked (session 6) whether the real buses alone match: they do not.
/// With the star solved from its own current balance at the stored voltages of buses
/// 101–104, the mismatch is −6.0 MW at bus 103, +2.8 MW at 102, +3.2 MW at 104 (the loads
/// are 5–10 MW), and the import's power flow differs by 0.375° at bus 103 and 2.5e-3 pu at
/// bus 104. Winding 3's star branch is 0.01 + j0 pu (|Z| above THRSHZ, so not a
/// zero-impedance branch); tying it to bus 104 instead changes bus 103 by < 0.001°.
#[test]
#[ignore = "the stored solution is not one of its data at the real buses either (mismatch 6.0 MW at bus 103 with the star solved from the stored voltages; 0.375 deg at bus 103 in the power flow)"]
fn case4_zero_impedance_3wt_matches_the_stored_solution() {
    let (dvm, _, dva, _) = stored_deviation("case4_zero_impedance_3wt.raw", None);
    assert!(dvm <= VM_TOL_PU && dva <= VA_TOL_DEG, "{dvm} pu, {dva} deg");
}

/// Zero-impedance transformers 105-106 (WINDV1 1.5) and 109-110 (1.4 ∠ 5°) with MAG
/// 0.6 − 0.6j and 0.7 − 0.7j pu: the stored solution has bus 106 within 3e-4 pu of 105, so
/// PSS/E did not apply those ratios. The importer now follows PSS/E (ratio, shift and MAG
/// of a transformer with |Z| ≤ THRSHZ not applied; machines at IDE 1 buses out of service):
/// |ΔVM| 0.324 pu (bus 106), |ΔVA| 2.87° before, 8.7e-3 pu (bus 103), 2.92° (bus 114) now.
/// What remains is in the stored solution itself: the in-service branch 101-105 has
/// R = X = 0 (a zero-impedance line by PSS/E's rule, so its buses tied) but its ends are
/// stored 2.87° apart (1.0 ∠ 0 and 0.99362 ∠ −2.873°); with it open, the mismatch at the
/// stored voltages at bus 104/105 is still +285 MW, −1965 MVAr (the inverter bus of the
/// two-terminal DC line, whose record has NBR = NBI = 0 bridges and is dropped).
#[test]
#[ignore = "the stored solution has the in-service zero-impedance branch 101-105 (R = X = 0) 2.87 deg apart and 285 MW / 1965 MVAr unexplained at bus 104"]
fn case14_zero_impedance_branch_matches_the_stored_solution() {
    let (dvm, _, dva, _) = stored_deviation("case14_zero_impedance_branch.raw", None);
    assert!(dvm <= VM_TOL_PU && dva <= VA_TOL_DEG, "{dvm} pu, {dva} deg");
}

/// Phase shifters of X = 1e-4 pu with 50°–150° shifts (not applied, as PSS/E does for
/// |Z| ≤ THRSHZ: see the test above) and a two-terminal (LCC) DC line 111 → 104. The
/// windings' TAB1 = 1…9 name impedance correction tables the file does not have (its
/// IMPEDANCE CORRECTION DATA section is empty), so no correction applies here. The stored
/// solution is not one of this file's data: at the stored voltages the mismatch at bus 109
/// is +228 MW, +312 MVAr and at bus 114 −233 MW, −299 MVAr, which is the flow at those
/// voltages (230 MW, 295 MVAr) of a branch 109-114 with case14_zero_impedance_branch.raw's
/// data (R 1.23e-3, X 1.6e-4, B 5.34e-3 pu) that this file does not have; and its DC line
/// carries no power (0.52 MW mismatch at the rectifier bus 111 without it), while the
/// record (SETVL 500 MW at VSCHD 7.5 kV, RDC 20 Ω) gives 500 MW and 5.8 GVAr by the LCC
/// equations. Import: diverged before; now |ΔVM| 5.2e-2 pu, |ΔVA| 6.0° (bus 111;
/// the converter loads re-solved with the power flow: 5.5 and 5.7 GVAr).
#[test]
#[ignore = "the stored solution has a branch 109-114 the file lacks (228 MW / 312 MVAr mismatch at bus 109) and no power on the DC line its record schedules at 500 MW"]
fn case14_with_pst3w_matches_the_stored_solution() {
    let (dvm, _, dva, _) = stored_deviation("case14_with_pst3w.raw", None);
    assert!(dvm <= VM_TOL_PU && dva <= VA_TOL_DEG, "{dvm} pu, {dva} deg");
}

/// Two two-terminal (LCC) DC lines (SETVL 1490.65 and 1500 MW, now modelled as converter
/// loads), VSC lines in AC-voltage control, FACTS devices and switched shunts under control
/// (these three not modelled) and impedance correction tables 1–6 (applied). The stored solution is
/// not one of the data: it carries no power on either DC line (mismatch at the stored
/// voltages 0.00 MW at the rectifier buses 101 and 107 without the lines, 1490.65 and
/// 1500 MW with them), and the closed switching devices 220-222 and 219-213 (X = 1e-4,
/// STAT 1) have their ends stored 16.0° and 14.7° apart. The power flow still diverges.
#[test]
#[ignore = "the stored solution carries no power on the two DC lines (0.00 MW mismatch at buses 101, 107 without them) and has closed switching devices 16 deg apart; the power flow diverges"]
fn case25_v35_matches_the_stored_solution() {
    let (dvm, _, dva, _) = stored_deviation("case25_v35_savnwb.raw", None);
    assert!(dvm <= VM_TOL_PU && dva <= VA_TOL_DEG, "{dvm} pu, {dva} deg");
}

/// ACTIVSg2000 with its DYR (435 machines, the other units static generators), on the
/// sparse path with reactive limits: the stored solution (PowerWorld Simulator's) has 176
/// of the 432 in-service units at a reactive limit (their buses on that limit's side of the
/// set-point or at it), and the power flow reproduces it to 1.0e-5 pu and 4.9e-4° once a
/// switched bus can return to PV (`powerflow_limits`). With MATPOWER's rule alone (no
/// return) it was 1.69e-2 pu at bus 7370 and 0.68° off (the former ignore reason).
#[test]
fn activsg2000_matches_the_stored_solution() {
    let (dvm, _, dva, _) = stored_deviation("ACTIVSg2000.RAW", Some("ACTIVSg2000_dynamics.dyr"));
    assert!(dvm <= VM_TOL_PU && dva <= VA_TOL_DEG, "{dvm} pu, {dva} deg");
}

/// Every file imports into a valid grid (with its DYR where there is one).
#[test]
fn every_raw_file_imports_into_a_valid_grid() {
    for f in RAW_FILES {
        let (text, name) = data(f);
        let dyr = match f {
            "11BUS_KUNDUR.raw" => Some(data("11BUS_KUNDUR_B.dyr")),
            "ACTIVSg2000.RAW" => Some(data("ACTIVSg2000_dynamics.dyr")),
            _ => None,
        };
        let grid = psse::import(
            &text,
            &name,
            dyr.as_ref().map(|(t, n)| (t.as_str(), n.as_str())),
            &Default::default(),
        )
        .unwrap_or_else(|e| panic!("{f}: {e}"));
        let report = grid.import.as_ref().unwrap();
        assert!(report.format.starts_with("PSS/E RAW version 3"));
        if f == "ACTIVSg2000.RAW" {
            // 544 units, 435 with a GENROU/GENSAL record; the rest static generators.
            let n_static_reported = report
                .approximated
                .iter()
                .find(|a| a.contains("units without machine data"))
                .unwrap();
            let n_out = 544 - grid.generators.len() - grid.static_generators.len();
            eprintln!(
                "ACTIVSg2000: {} machines, {} static, {n_out} out of service; {n_static_reported}",
                grid.generators.len(),
                grid.static_generators.len()
            );
            // The 435 DYR machines: in-service units become machines, those of
            // out-of-service units are reported as dropped.
            let dyr_of_unit_out = report
                .dropped
                .iter()
                .filter(|d| d.contains("its generator is out of service"))
                .count();
            assert_eq!(grid.generators.len() + dyr_of_unit_out, 435);
            assert!(
                n_static_reported.starts_with(&format!("{} units", grid.static_generators.len()))
            );
        }
    }
}

/// End to end: Kundur's RAW + DYR with a link 7–9 of 420 MW (the shipped grid's I_AC,max
/// 4.2 pu) through the model: the electromechanical modes against the shipped grid.json's.
/// The data differ in details: the shipped machines have Ra = 0.0025 pu (the RAW's ZSORCE
/// ZR), the imported ones Ra = 0 (GENROU has no Ra); the link's converter reactance is the
/// importer's default. The oscillation frequencies must agree to 2 %.
#[test]
fn kundur_import_modes_match_the_shipped_grid() {
    use generator::{linearise, operating_point};
    let (text, name) = data("11BUS_KUNDUR.raw");
    let (dyr, dyr_name) = data("11BUS_KUNDUR_B.dyr");
    let settings = generator::import::Settings {
        links: vec!["7:9:420".parse().unwrap()],
        ..Default::default()
    };
    let imported = psse::import(&text, &name, Some((&dyr, &dyr_name)), &settings).unwrap();
    let shipped_text =
        std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../grid.json"))
            .unwrap();
    let shipped = generator::grid::Grid::from_json(&shipped_text).unwrap();
    let modes = |g: &generator::grid::Grid| {
        let op = operating_point::compute(g).unwrap();
        let model = linearise::linearise(&op);
        let mut m: Vec<(f64, f64)> = linearise::modes(&model.a)
            .unwrap()
            .iter()
            .filter(|m| m.im > 1e-3)
            .map(|m| (m.re, m.im))
            .collect();
        m.sort_by(|a, b| a.1.total_cmp(&b.1));
        m
    };
    // What `generator import` writes reads back as the same grid.
    let text_out = generator::import::grid_to_json(&imported).unwrap();
    let back = generator::import::parse_grid_any_size(&text_out).unwrap();
    assert_eq!(back, imported);
    let out = std::env::temp_dir().join(format!("psse_kundur_{}.json", std::process::id()));
    generator::import::write_atomic(&out, &text_out).unwrap();
    let written = std::fs::read_to_string(&out).unwrap();
    std::fs::remove_file(&out).unwrap();
    assert_eq!(written, text_out);
    let (a, b) = (modes(&imported), modes(&shipped));
    eprintln!("imported modes (re, im rad/s): {a:?}\nshipped modes: {b:?}");
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert!((x.1 - y.1).abs() <= 0.02 * y.1, "{x:?} vs {y:?}");
    }
}

/// Version 34: case25 rewritten as v34 (no system-wide data, switched shunts without the
/// v35 ID field) reads into the same records as the v35 original.
#[test]
fn a_v34_rewrite_of_case25_reads_the_same_records() {
    let (text, name) = data("case25_v35_savnwb.raw");
    let mut out = Vec::new();
    let mut in_system_wide = false;
    let mut in_swsh = false;
    let mut n_title = 0;
    let mut seen_case = false;
    for line in text.lines() {
        if line.starts_with("@!") {
            continue;
        }
        if !seen_case {
            out.push(line.replacen("100.00, 35,", "100.00, 34,", 1));
            seen_case = true;
            continue;
        }
        if n_title < 2 {
            out.push(line.to_string());
            n_title += 1;
            in_system_wide = n_title == 2;
            continue;
        }
        if in_system_wide {
            in_system_wide = !line.starts_with("0 / END OF SYSTEM-WIDE DATA");
            continue;
        }
        if line.starts_with("0 / END OF FACTS") {
            in_swsh = true;
            out.push(line.to_string());
            continue;
        }
        if in_swsh && line.starts_with("0 /") {
            in_swsh = false;
        }
        if in_swsh {
            // Drop the second field ('ID').
            let q1 = line.find('\'').unwrap();
            let q2 = q1 + 1 + line[q1 + 1..].find('\'').unwrap();
            out.push(format!("{}{}", &line[..q1], &line[q2 + 2..]));
        } else {
            out.push(line.to_string());
        }
    }
    let v34 = out.join("\n");
    let a = psse_raw::parse(&text, &name).unwrap();
    let b = psse_raw::parse(&v34, "v34").unwrap();
    assert_eq!((a.case.version, b.case.version), (35, 34));
    let strip = |c: &psse_raw::RawCase| {
        (
            c.buses
                .iter()
                .map(|x| (x.id, x.ide, x.vm_pu, x.va_deg))
                .collect::<Vec<_>>(),
            c.generators
                .iter()
                .map(|x| (x.bus, x.pg_mw, x.mbase_mva, x.in_service))
                .collect::<Vec<_>>(),
            c.branches
                .iter()
                .map(|x| (x.from, x.to, x.x_pu, x.b_pu, x.in_service))
                .collect::<Vec<_>>(),
            c.transformers
                .iter()
                .map(|x| (x.buses, x.z, x.windings.clone()))
                .collect::<Vec<_>>(),
            c.switched_shunts
                .iter()
                .map(|x| (x.bus, x.modsw, x.binit_mvar))
                .collect::<Vec<_>>(),
            c.vsc_lines
                .iter()
                .map(|x| (x.name.clone(), x.converters.clone()))
                .collect::<Vec<_>>(),
        )
    };
    assert_eq!(strip(&a), strip(&b));
    // Values read by hand from the file: the first switched shunt (bus 101) BINIT −115 MVAr,
    // MODSW 1; the swing bus 213; VSC line VDCLINE1 from bus 212 (TYPE 2, DCSET −209 MW).
    assert_eq!(a.switched_shunts[0].binit_mvar, -115.0);
    assert_eq!(a.switched_shunts[0].modsw, 1);
    assert_eq!(a.buses.iter().find(|b| b.ide == 3).unwrap().id, 213);
    let v = &a.vsc_lines[0];
    assert_eq!(
        (
            v.name.as_str(),
            v.converters[0].bus,
            v.converters[0].kind,
            v.converters[0].dcset
        ),
        ("VDCLINE1", 212, 2, -209.0)
    );
}

/// case25_v35_savnwb.raw's impedance correction tables applied (by hand from the file):
/// transformer 109-212 (WINDV1 1.0375, COD1 1, TAB1 3; R + jX = 0.0023 + j0.02 pu) at
/// ratio 1.0375, three quarters from table 3's point (1.0, 1) to (1.05, 0.99006 + 0.00011j):
/// F = 0.992545 + 0.0000825j, Z·F = 0.0022812035 + j0.01985108975; 109-211 (WINDV1 1.05,
/// TAB1 2) at table 2's point (1.05, 0.99): X = 0.0198. case14_with_pst3w.raw names tables
/// 1–9 that its empty IMPEDANCE CORRECTION DATA does not have: reported.
#[test]
fn impedance_correction_tables_scale_the_windings_impedance() {
    let (grid, _) = imported("case25_v35_savnwb.raw");
    let t = |from: u32, to: u32| {
        grid.transformers
            .iter()
            .find(|t| (t.from, t.to) == (from, to))
            .unwrap()
    };
    let a = t(109, 212);
    assert!((a.r_pu - 0.002_281_203_5).abs() < 1e-12, "{}", a.r_pu);
    assert!((a.x_pu - 0.019_851_089_75).abs() < 1e-12, "{}", a.x_pu);
    assert!((t(109, 211).x_pu - 0.0198).abs() < 1e-12);
    let (grid, _) = imported("case14_with_pst3w.raw");
    let ignored = &grid.import.as_ref().unwrap().ignored;
    for n in 1..=9 {
        let needle = format!("impedance correction table {n} (named by TAB of");
        assert!(
            ignored.iter().any(|i| i.contains(&needle)),
            "{n}: {ignored:?}"
        );
    }
}

/// case25_v35_savnwb.raw's TWO_TERM_DC1 (v35 layout) at the stored |V| of its converter
/// buses (101: 1.04908 pu, 225: 1.00305 pu), computed apart from the code (a scratch
/// script of the module's equations): I_d = 2.78167 kA from 3.9123·I² + 525·I = 1490.65;
/// V_dr = 535.883 kV, V_di = 514.035 kV; the rectifier's α at its stored TAPR 1.06275 would
/// be 18.39° > ANMXR 13°, so the tap steps to 1.09425 (TMNR 0.9 + 37·0.00525), α 12.293°,
/// Q 537.699 MVAr; the inverter's γ at TAPI 1.075 would be 17.00° < ANMNI 18.5°, so the
/// tap steps to 1.0625 (0.8 + 42·0.00625), γ 19.055°, P 1429.876 MW, Q 624.760 MVAr.
#[test]
fn case25_two_terminal_dc_line_is_its_lcc_operating_point() {
    let (grid, _) = imported("case25_v35_savnwb.raw");
    let load = |bus: u32, p_sign: f64| {
        grid.loads
            .iter()
            .find(|l| l.bus == bus && l.p_mw * p_sign > 1000.0)
            .unwrap()
    };
    let r = load(101, 1.0);
    assert!(
        (r.p_mw - 1490.65).abs() < 1e-9 && (r.q_mvar - 537.699).abs() < 1e-3,
        "{r:?}"
    );
    let i = load(225, -1.0);
    assert!(
        (i.p_mw + 1429.876).abs() < 1e-3 && (i.q_mvar - 624.760).abs() < 1e-3,
        "{i:?}"
    );
}

/// VSC converters in AC-voltage control (MODE 1) become `ac_voltage_*` of their link, by
/// hand from case25_v35_savnwb.raw: VDCLINE1's converter at bus 213 (TYPE 1, MODE 1,
/// ACSET 0.99, SMAX 350 MVA, MAXQ 150, MINQ −140 MVAr) carries the line's 209 MW, so its
/// capability √(350² − 209²) = 280.7 MVAr leaves MAXQ/MINQ as they are; its converter at 212
/// is MODE 2 (power factor 0.95: not modelled, reported). With SMAX 250 MVA instead the
/// capability √(250² − 209²) = 137.19 MVAr bounds both limits. (VDCLINE2's converters end
/// on one bus after merging the closed switching device 220-222: dropped, reported.)
#[test]
fn vsc_ac_voltage_control_becomes_the_links_voltage_control() {
    let (grid, _) = imported("case25_v35_savnwb.raw");
    let l1 = grid
        .hvdc
        .iter()
        .find(|h| h.id.trim() == "VDCLINE1")
        .expect("VDCLINE1");
    assert_eq!((l1.from_bus, l1.to_bus), (212, 213));
    assert!(l1.ac_voltage_from.is_none());
    let c = l1.ac_voltage_to.as_ref().expect("bus 213 regulates");
    assert_eq!(c.v_set_pu, 0.99);
    assert_eq!((c.q_min_mvar, c.q_max_mvar), (Some(-140.0), Some(150.0)));
    let report = grid.import.as_ref().expect("import report");
    assert!(
        report
            .approximated
            .iter()
            .any(|r| r.contains("bus 212") && r.contains("MODE = 2")),
        "{:#?}",
        report.approximated
    );
    assert!(
        report
            .approximated
            .iter()
            .any(|r| r.contains("bus 213") && r.contains("AC-voltage control"))
    );
    assert!(
        report
            .dropped
            .iter()
            .any(|r| r.contains("VDCLINE2") && r.contains("merging")),
        "{:#?}",
        report.dropped
    );

    // The capability circle at the converter's P bounds MAXQ and MINQ.
    let (text, name) = data("case25_v35_savnwb.raw");
    let smaller = "   213,   1,   1, 100.00,0.99000, 90.000,  0.150, 40.000, 250.00,";
    let text = text.replace(
        "   213,   1,   1, 100.00,0.99000, 90.000,  0.150, 40.000, 350.00,",
        smaller,
    );
    assert!(text.contains(smaller));
    let grid = psse::import(&text, &name, None, &Default::default()).unwrap();
    let c = grid.hvdc[0]
        .ac_voltage_to
        .clone()
        .expect("bus 213 regulates");
    let cap = (250.0f64 * 250.0 - 209.0 * 209.0).sqrt();
    assert!((c.q_max_mvar.unwrap() - cap).abs() < 1e-9, "{c:?}");
    assert!((c.q_min_mvar.unwrap() + cap).abs() < 1e-9, "{c:?}");
}
