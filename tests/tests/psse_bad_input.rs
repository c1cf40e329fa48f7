//! Bad PSS/E input (issue 11 item 6): every error names the file, the line, the record
//! (section and index), the field and the value; truncated files never panic.
#![cfg(test)]
#![allow(clippy::expect_used, clippy::unwrap_used, clippy::panic)] // test helpers outside #[test] fns

use std::path::PathBuf;

use generator::import::psse;

fn data(name: &str) -> (String, String) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("data/psse")
        .join(name);
    (
        std::fs::read_to_string(&path).expect("test data"),
        name.to_string(),
    )
}

fn import_err(raw: &str, dyr: Option<&str>) -> String {
    match psse::import(
        raw,
        "bad.raw",
        dyr.map(|d| (d, "bad.dyr")),
        &Default::default(),
    ) {
        Ok(_) => panic!("accepted"),
        Err(e) => e.to_string(),
    }
}

/// Truncate every test file at many points (each line end and inside lines): every
/// result is a grid or an error, never a panic.
#[test]
fn truncated_files_never_panic() {
    let files = [
        "11BUS_KUNDUR.raw",
        "case14.raw",
        "case14_with_pst3w.raw",
        "case4_zero_impedance_3wt.raw",
        "case14_zero_impedance_branch.raw",
        "case11_with_synchronous_condensers.raw",
        "case25_v35_savnwb.raw",
    ];
    let (dyr, _) = data("11BUS_KUNDUR_B.dyr");
    let mut n_ok = 0;
    let mut n_err = 0;
    for f in files {
        let (text, _) = data(f);
        let bytes = text.len();
        let step = (bytes / 150).max(1);
        let cuts = (0..bytes).step_by(step).chain(
            text.char_indices()
                .filter(|(_, c)| *c == '\n')
                .map(|(k, _)| k),
        );
        for cut in cuts {
            let Some(part) = text.get(..cut) else {
                continue;
            };
            let with_dyr = f == "11BUS_KUNDUR.raw";
            let r = std::panic::catch_unwind(|| {
                psse::import(
                    part,
                    f,
                    with_dyr.then_some((dyr.as_str(), "k.dyr")),
                    &Default::default(),
                )
                .map(|_| ())
                .map_err(|e| e.to_string())
            });
            match r {
                Ok(Ok(())) => n_ok += 1,
                Ok(Err(e)) => {
                    assert!(!e.to_string().is_empty());
                    n_err += 1;
                }
                Err(_) => panic!("{f} truncated at byte {cut}: panic"),
            }
        }
    }
    let (text, _) = data("11BUS_KUNDUR.raw");
    for cut in (0..dyr.len()).step_by(7) {
        let part = dyr.get(..cut).unwrap_or("");
        let r = std::panic::catch_unwind(|| {
            psse::import(&text, "k.raw", Some((part, "k.dyr")), &Default::default())
                .map(|_| ())
                .map_err(|e| e.to_string())
        });
        assert!(r.is_ok(), "DYR truncated at byte {cut}: panic");
    }
    // The 2000-bus case and its DYR at a dozen points each (each import takes ~0.1 s).
    let (big, _) = data("ACTIVSg2000.RAW");
    let (big_dyr, _) = data("ACTIVSg2000_dynamics.dyr");
    for k in 1..12 {
        let cut = big.len() * k / 12;
        let Some(part) = big.get(..cut) else { continue };
        let r = std::panic::catch_unwind(|| {
            psse::import(part, "big.raw", None, &Default::default())
                .map(|_| ())
                .map_err(|e| e.to_string())
        });
        assert!(
            matches!(r, Ok(Err(_))),
            "ACTIVSg2000.RAW cut at byte {cut}: {r:?}"
        );
        let cut = big_dyr.len() * k / 12;
        let Some(part) = big_dyr.get(..cut) else {
            continue;
        };
        let r = std::panic::catch_unwind(|| {
            psse::import(
                &big,
                "big.raw",
                Some((part, "big.dyr")),
                &Default::default(),
            )
            .map(|_| ())
            .map_err(|e| e.to_string())
        });
        assert!(r.is_ok(), "ACTIVSg2000 DYR cut at byte {cut}: panic");
    }
    // Most cuts must be rejected (a file cut inside a section is not a case).
    assert!(n_err > n_ok, "{n_err} errors, {n_ok} accepted");
}

#[test]
fn a_file_cut_inside_a_section_names_the_section() {
    let (text, _) = data("11BUS_KUNDUR.raw");
    let cut = text.find("     2,'1 ',   700.000").unwrap();
    let e = import_err(&text[..cut], None);
    assert!(
        e.contains("bad.raw") && e.contains("GENERATOR DATA") && e.contains("ends inside"),
        "{e}"
    );
}

#[test]
fn unknown_raw_versions_are_rejected() {
    let (text, _) = data("11BUS_KUNDUR.raw");
    for v in ["32", "36", "29"] {
        let bad = text.replacen("100.00, 33,", &format!("100.00, {v},"), 1);
        let e = import_err(&bad, None);
        assert!(
            e.contains("bad.raw:1:") && e.contains("REV") && e.contains(v),
            "{e}"
        );
    }
}

#[test]
fn a_branch_to_a_missing_bus_names_record_field_and_value() {
    let (text, _) = data("11BUS_KUNDUR.raw");
    let bad = text.replacen("     6,     7,'1 '", "     6,    77,'1 '", 1);
    let e = import_err(&bad, None);
    assert!(
        e.contains("bad.raw:28:")
            && e.contains("BRANCH DATA record 2")
            && e.contains("field J = 77")
            && e.contains("no such bus"),
        "{e}"
    );
    let bad = text.replacen("     4,    10,     0,'1 '", "     4,    12,     0,'1 '", 1);
    let e = import_err(&bad, None);
    assert!(
        e.contains("TRANSFORMER DATA record 4") && e.contains("field J = 12"),
        "{e}"
    );
}

#[test]
fn a_bad_number_names_line_section_field_and_value() {
    let (text, _) = data("11BUS_KUNDUR.raw");
    let bad = text.replacen("  1767.000,", "  17x67.000,", 1);
    let e = import_err(&bad, None);
    assert!(
        e.contains("bad.raw:17:")
            && e.contains("LOAD DATA record 2")
            && e.contains("field PL")
            && e.contains("17x67.000"),
        "{e}"
    );
    let bad = text.replacen("     3,'BUS 3',  20,3,", "     3,'BUS 3',  20,7,", 1);
    let e = import_err(&bad, None);
    assert!(
        e.contains("BUS DATA record 3") && e.contains("field IDE") && e.contains('7'),
        "{e}"
    );
}

#[test]
fn a_dyr_record_for_a_missing_generator_names_bus_id_and_line() {
    let (text, _) = data("11BUS_KUNDUR.raw");
    let (dyr, _) = data("11BUS_KUNDUR_B.dyr");
    let bad = format!("{dyr}\n  7 'GENCLS' 1  3.0  0.0 /\n");
    let e = import_err(&text, Some(&bad));
    let line = bad.lines().count();
    assert!(
        e.contains(&format!("bad.dyr:{line}:"))
            && e.contains("GENCLS")
            && e.contains("bus 7")
            && e.contains("\"1\"")
            && e.contains("no such generator"),
        "{e}"
    );
    // A second machine model for one unit, and a record without its closing slash.
    let bad = format!("{dyr}\n  1 'GENCLS' 1  3.0  0.0 /\n");
    let e = import_err(&text, Some(&bad));
    assert!(
        e.contains("second machine model") && e.contains("bus 1"),
        "{e}"
    );
    let bad = format!("{dyr}\n  1 'GENCLS' 2  3.0  0.0\n");
    let e = import_err(&text, Some(&bad));
    assert!(e.contains("no closing `/`"), "{e}");
    let bad = dyr.replacen("0.30  0.55", "-0.30  0.55", 1);
    let e = import_err(&text, Some(&bad));
    assert!(
        e.contains("bad.dyr:1:") && e.contains("Xdp") && e.contains("-0.3"),
        "{e}"
    );
}

/// A VSC DC line record (hand-made, PSS/E v33 layout) becomes a link.
#[test]
fn a_vsc_record_becomes_a_link() {
    let (text, _) = data("11BUS_KUNDUR.raw");
    let vsc = "\"VSC1\",1, 0.7100,   1,1.0000\n     7,   1,   1, 300.00,1.00000,100.000,  0.100, 50.000, 400.00,1200.00,0.10000, 100.00,-110.00,     0, 100.0\n     9,   2,   2, -150.00,0.95000,100.000,  0.150, 40.000, 350.00,1200.00,0.15000, 150.00,-140.00,     0, 100.0\n";
    let bad = text.replacen(
        "0 / END OF VSC DC LINE DATA",
        &format!("{vsc}0 / END OF VSC DC LINE DATA"),
        1,
    );
    let grid = psse::import(&bad, "k.raw", None, &Default::default()).unwrap();
    assert_eq!(grid.hvdc.len(), 1);
    let h = &grid.hvdc[0];
    assert_eq!((h.id.as_str(), h.from_bus, h.to_bus), ("VSC1", 7, 9));
    // Converter 2 (TYPE 2, MW control) takes DCSET = −150 MW from bus 9: 150 MW flow 7 → 9.
    assert_eq!(h.p_mw, 150.0);
    // SMAX 400 MVA on the 100 MVA base.
    assert_eq!(h.i_ac_max_pu, 4.0);
    // RDC 0.71 Ω on the DC base of converter 1's DCSET = 300 kV: 0.71·100/300².
    assert!((h.r_dc_pu - 0.71 * 100.0 / 300.0_f64.powi(2)).abs() < 1e-15);
    let bad2 = bad.replacen("     9,   2,   2, -150.00", "     9,   5,   2, -150.00", 1);
    let e = import_err(&bad2, None);
    assert!(
        e.contains("VOLTAGE SOURCE CONVERTER DATA record 1") && e.contains("field TYPE = \"5\""),
        "{e}"
    );
}

/// A two-terminal DC record (v33 layout) from bus 7 to bus 9 of Kundur's file.
const LCC_RECORD: [&str; 3] = [
    "\"LCC 1\",1,   0.0000,  100.00,   100.00,     0.00,   0.0000,   0.00000,'I',      0.00,  20,   1.00000",
    "     7, 1,60.00, 5.00, 0.0000, 1.0471975512,   100.0,1.00000,1.00000,1.50000,0.90000,0.00625,     0,     0,     0,'1 ', 0.0000",
    "     9, 1,60.00,15.00, 0.0000, 1.0471975512,   100.0,1.00000,1.00000,1.50000,0.90000,0.00625,     0,     0,     0,'1 ', 0.0000",
];

fn with_lcc(lines: &[&str]) -> String {
    let (text, _) = data("11BUS_KUNDUR.raw");
    let mut rec = lines.join("\n");
    rec.push('\n');
    text.replacen(
        "0 / END OF TWO-TERMINAL DC DATA",
        &format!("{rec}0 / END OF TWO-TERMINAL DC DATA"),
        1,
    )
}

/// The record imports as a load at the rectifier's bus and a negative load at the
/// inverter's (100 MW at VSCHD 100 kV: I_d = 1 kA, both ends 100 MW since RDC = 0).
#[test]
fn a_two_terminal_dc_record_becomes_converter_loads() {
    let (base, _) = data("11BUS_KUNDUR.raw");
    let n_loads = psse::import(&base, "k.raw", None, &Default::default())
        .unwrap()
        .loads
        .len();
    let grid = psse::import(&with_lcc(&LCC_RECORD), "k.raw", None, &Default::default()).unwrap();
    assert_eq!(grid.loads.len(), n_loads + 2);
    let (r, i) = (&grid.loads[n_loads], &grid.loads[n_loads + 1]);
    assert_eq!((r.bus, i.bus), (7, 9));
    assert!((r.p_mw - 100.0).abs() < 1e-9 && (i.p_mw + 100.0).abs() < 1e-9);
    assert!(
        r.q_mvar > 0.0 && i.q_mvar > 0.0,
        "both converters consume Q"
    );
    let report = grid.import.as_ref().unwrap();
    assert!(
        report
            .approximated
            .iter()
            .any(|a| a.contains("two-terminal DC line \"LCC 1\" 7-9")
                && a.contains("I_d = 1.0000 kA")),
        "{:?}",
        report.approximated
    );
}

#[test]
fn a_truncated_two_terminal_dc_record_names_the_record() {
    // The file ends after the rectifier's line.
    let text = with_lcc(&LCC_RECORD[..2]);
    let cut = text.find("0 / END OF TWO-TERMINAL DC DATA").unwrap();
    let e = import_err(&text[..cut], None);
    assert!(
        e.contains("bad.raw") && e.contains("ends inside TWO-TERMINAL DC DATA record 1"),
        "{e}"
    );
    // The inverter's line missing: the terminator is read as it and rejected by field.
    let e = import_err(&with_lcc(&LCC_RECORD[..2]), None);
    assert!(
        e.contains("TWO-TERMINAL DC DATA record 1") && e.contains("field IPI = \"0\""),
        "{e}"
    );
    // A converter line cut after NBR.
    let e = import_err(
        &with_lcc(&[LCC_RECORD[0], "     7, 1", LCC_RECORD[2]]),
        None,
    );
    assert!(
        e.contains("TWO-TERMINAL DC DATA record 1")
            && e.contains("field ANMXR = \"\"")
            && e.contains("missing"),
        "{e}"
    );
}

#[test]
fn a_two_terminal_dc_record_at_a_missing_bus_names_field_and_value() {
    let inv = LCC_RECORD[2].replacen("     9,", "    99,", 1);
    let e = import_err(&with_lcc(&[LCC_RECORD[0], LCC_RECORD[1], &inv]), None);
    assert!(
        e.contains("bad.raw:")
            && e.contains("TWO-TERMINAL DC DATA record 1")
            && e.contains("field IPI = 99")
            && e.contains("no such bus"),
        "{e}"
    );
    let bad = LCC_RECORD[0].replacen("100.00,   100.00", "100.00,   -5.00", 1);
    let e = import_err(&with_lcc(&[&bad, LCC_RECORD[1], LCC_RECORD[2]]), None);
    assert!(
        e.contains("field VSCHD = \"-5\"") && e.contains("> 0 kV"),
        "{e}"
    );
}

#[test]
fn a_bad_impedance_correction_table_names_the_record() {
    let (text, _) = data("case25_v35_savnwb.raw");
    // Table 3's points out of order: T 1.05 before 1.0.
    let bad = text.replacen(
        " 3,0.95000,1.00620,0.00058,1.00000,1.00000,0.00000,1.05000",
        " 3,0.95000,1.00620,0.00058,1.10000,1.00000,0.00000,1.05000",
        1,
    );
    let e = import_err(&bad, None);
    assert!(
        e.contains("IMPEDANCE CORRECTION DATA record 3")
            && e.contains("field T = \"1.05\"")
            && e.contains("increasing"),
        "{e}"
    );
    // The file ends inside table 1 (its first line has six points and no terminator).
    let cut = text.find("      6.00,1.03000,0.00000").unwrap();
    let e = import_err(&text[..cut], None);
    assert!(
        e.contains("ends inside IMPEDANCE CORRECTION DATA record 1"),
        "{e}"
    );
}

/// The converter loads are re-solved with the AC power flow: at the voltages of the
/// imported grid's own power flow, the line's operating point gives the loads' P and Q
/// (a fixed point), which the values at the stored voltages (bus 7 at 0.96102 pu, bus 9
/// at 0.97138 pu) are not.
#[test]
fn two_terminal_dc_loads_are_consistent_with_the_power_flow() {
    use generator::import::{psse_lcc, psse_raw};
    let text = with_lcc(&LCC_RECORD);
    let grid = psse::import(&text, "k.raw", None, &Default::default()).unwrap();
    let report = grid.import.as_ref().unwrap();
    assert!(
        report
            .approximated
            .iter()
            .any(|a| a.contains("re-solved with the AC power flow")),
        "{:?}",
        report.approximated
    );
    let g = grid.clone().in_service().unwrap();
    let y = generator::network::bus_admittance(&g, &Default::default());
    let pf = generator::powerflow_limits::solve(&g, &y).unwrap();
    let index = g.bus_index();
    let (v7, v9) = (pf.v[index[&7]].norm(), pf.v[index[&9]].norm());
    let raw = psse_raw::parse(&text, "k.raw").unwrap();
    let dc = &raw.two_terminal_dc[0];
    let op = psse_lcc::operating_point(dc, v7, v9).unwrap();
    let n = grid.loads.len();
    let (r, i) = (&grid.loads[n - 2], &grid.loads[n - 1]);
    assert!(
        (r.q_mvar - op.rectifier.q_mvar).abs() < 1e-4,
        "{r:?} {op:?}"
    );
    assert!((i.q_mvar - op.inverter.q_mvar).abs() < 1e-4, "{i:?} {op:?}");
    let stored = psse_lcc::operating_point(dc, 0.96102, 0.97138).unwrap();
    assert!(
        (stored.rectifier.q_mvar - r.q_mvar).abs() > 1e-2,
        "{stored:?}"
    );
}
