//! PSS/E RAW and DYR import: the parsed records against the files' own values, the power
//! flow of each imported case against the solution stored in it, and bad input.

use std::path::PathBuf;

use generator::import::{dyr, psse_raw};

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

mod pf {
    //! The imported network's power flow with the project's Newton–Raphson.
    use generator::grid::{Bus, Generator, Grid, Load, System};
    use generator::import::psse::PsseNetwork;
    use generator::network::C64;
    use nalgebra::DMatrix;

    pub fn solve(net: &PsseNetwork) -> Result<Vec<C64>, String> {
        let index: std::collections::BTreeMap<u32, usize> = net
            .buses
            .iter()
            .enumerate()
            .map(|(k, b)| (b.id, k))
            .collect();
        let nb = net.buses.len();
        let base = net.base_mva;
        let mut y = DMatrix::<C64>::zeros(nb, nb);
        for l in &net.lines {
            let (i, j) = (index[&l.from], index[&l.to]);
            let ys = 1.0 / C64::new(l.r_pu, l.x_pu);
            let sh = C64::new(0.0, l.b_pu / 2.0);
            y[(i, i)] += ys + sh;
            y[(j, j)] += ys + sh;
            y[(i, j)] -= ys;
            y[(j, i)] -= ys;
        }
        for t in &net.transformers {
            let (i, j) = (index[&t.from], index[&t.to]);
            let ys = 1.0 / C64::new(t.r_pu, t.x_pu);
            let tap = C64::from_polar(t.tap_pu, t.shift_deg.to_radians());
            y[(i, i)] += ys / (tap.norm_sqr());
            y[(j, j)] += ys;
            y[(i, j)] -= ys / tap.conj();
            y[(j, i)] -= ys / tap;
        }
        for s in &net.shunts {
            let i = index[&s.bus];
            y[(i, i)] += C64::new(s.p_mw / base, s.q_mvar / base);
        }
        // One machine per bus for this pre-format check: PV at VS with the units' total PG;
        // units at load buses as PQ injections.
        let mut generators: Vec<Generator> = Vec::new();
        let mut loads: Vec<Load> = net
            .loads
            .iter()
            .map(|l| Load {
                bus: l.bus,
                p_mw: l.p_mw,
                q_mvar: l.q_mvar,
            })
            .collect();
        let mut per_bus: std::collections::BTreeMap<u32, (f64, f64, bool, f64)> =
            Default::default();
        for u in &net.units {
            if u.q_limits_mvar.0 == u.q_limits_mvar.1 && !u.slack {
                loads.push(Load {
                    bus: u.bus,
                    p_mw: -u.p_mw,
                    q_mvar: -u.q_mvar,
                });
                continue;
            }
            let e = per_bus
                .entry(u.bus)
                .or_insert((0.0, u.v_set_pu, false, u.angle_deg));
            e.0 += u.p_mw;
            e.2 |= u.slack;
        }
        for (bus, (p, v, slack, ang)) in per_bus {
            generators.push(Generator {
                id: format!("G{bus}"),
                bus,
                s_mva: 100.0,
                h_s: 5.0,
                d_pu: 0.0,
                xd_prime_pu: 0.3,
                ra_pu: 0.0,
                p_mw: p,
                v_set_pu: v,
                slack,
                angle_deg: ang,
            });
        }
        let grid = Grid {
            name: String::new(),
            system: System {
                base_mva: base,
                f_hz: net.f_hz,
            },
            buses: net
                .buses
                .iter()
                .map(|b| Bus {
                    id: b.id,
                    name: String::new(),
                    base_kv: None,
                })
                .collect(),
            lines: vec![],
            transformers: vec![],
            loads,
            shunts: vec![],
            generators,
            hvdc: vec![],
            operating_point: Default::default(),
            controller: Default::default(),
        };
        generator::powerflow::solve(&grid, &y)
            .map(|p| p.v)
            .map_err(|e| e.to_string())
    }
}

/// Largest |ΔVM| (pu) and |ΔVA| (degrees, in the swing bus's frame) over the buses.
fn compare(
    net: &generator::import::psse::PsseNetwork,
    v: &[num_complex::Complex64],
) -> (f64, u32, f64, u32) {
    let mut worst = (0.0, 0, 0.0, 0);
    for (b, vc) in net.buses.iter().zip(v) {
        let dm = (vc.norm() - b.stored_v.0).abs();
        let mut da = vc.arg().to_degrees() - b.stored_v.1;
        da = (da + 180.0).rem_euclid(360.0) - 180.0;
        if dm > worst.0 {
            worst.0 = dm;
            worst.1 = b.id;
        }
        if da.abs() > worst.2 {
            worst.2 = da.abs();
            worst.3 = b.id;
        }
    }
    worst
}

#[test]
fn stored_power_flow_probe() {
    for f in RAW_FILES {
        let (text, name) = data(f);
        let case = psse_raw::parse(&text, &name).unwrap();
        let net = generator::import::psse::convert(&case, &name, None).unwrap();
        match pf::solve(&net) {
            Ok(v) => eprintln!("{f}: {:?}", compare(&net, &v)),
            Err(e) => eprintln!("{f}: {e}"),
        }
    }
}
