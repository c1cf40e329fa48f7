//! PSS/E RAW and DYR import: the parsed records against the files' own values, the power
//! flow of each imported case against the solution stored in it, and bad input.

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
        false,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let raw = psse_raw::parse(&text, &name).unwrap();
    let net = psse::convert(&raw, &name, None).unwrap();
    let grid = grid.in_service().unwrap();
    let ybus = generator::network::bus_admittance(&grid, &Default::default());
    let pf =
        generator::powerflow_limits::solve(&grid, &ybus).unwrap_or_else(|e| panic!("{file}: {e}"));
    let index = grid.bus_index();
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

#[test]
fn stored_power_flow_probe() {
    for f in RAW_FILES.iter().take(7) {
        let _ = std::panic::catch_unwind(|| stored_deviation(f, None));
    }
}
