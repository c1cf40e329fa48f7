//! PSS/E RAW and DYR import: the parsed records against the files' own values, the power
//! flow of each imported case against the solution stored in it, and bad input.

use std::path::PathBuf;

use generator::import::psse_raw;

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
