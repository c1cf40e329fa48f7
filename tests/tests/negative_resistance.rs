//! A negative transformer resistance (the star equivalent of a three-winding transformer,
//! e.g. case_ACTIVSg10k's 10079–10081) is accepted, listed by the import report, and taken
//! as it is by the power flow: on case9 with branch 1–4 as a transformer with R = −0.002
//! pu, the slack (bus 1, feeding bus 4 through that branch) produces r·|I|² less, to first
//! order, than with R = 0. A negative line resistance stays refused. And the DC-angle start
//! of the power flow (`powerflow::Start::Dc`) gives the flat start's solution.

#![cfg(test)]

use generator::grid::Grid;
use generator::import::{ImportError, MachineTable, Settings, matpower, to_grid};
use generator::network::{self, C64, Topology};
use generator::powerflow::{self, Start};

const CASE9: &str = include_str!("../data/matpower/case9.m");
const BRANCH_14: &str = "1\t4\t0\t0.0576\t0\t250\t250\t250\t0\t0\t1";

fn import_text(text: &str) -> Result<Grid, ImportError> {
    let case = matpower::parse("case9.m", text)?.to_imported()?;
    to_grid(case, &MachineTable::stated_defaults(), &Settings::default())
}

/// case9 with branch 1–4 a transformer (tap 1) of series resistance `r`.
fn case9_with_transformer_r(r: &str) -> String {
    assert!(CASE9.contains(BRANCH_14));
    CASE9.replace(
        BRANCH_14,
        &format!("1\t4\t{r}\t0.0576\t0\t250\t250\t250\t1\t0\t1"),
    )
}

fn solve(grid: &Grid) -> powerflow::PowerFlow {
    let y = network::bus_admittance(grid, &Topology::default());
    powerflow::solve(grid, &y).expect("power flow")
}

#[test]
fn a_negative_transformer_resistance_is_accepted_reported_and_solved() {
    let grid = import_text(&case9_with_transformer_r("-0.002")).expect("accepted");
    assert_eq!(grid.transformers.len(), 1);
    assert_eq!(grid.transformers[0].r_pu, -0.002);
    let report = grid.import.as_ref().expect("import report");
    assert_eq!(
        report.kept_as_given,
        vec!["transformers[0] (1-4): r_pu = -0.002 < 0 kept (a three-winding star-equivalent branch)"
            .to_string()]
    );
    let zero = import_text(&case9_with_transformer_r("0")).expect("r = 0");
    assert!(
        zero.import
            .as_ref()
            .expect("report")
            .kept_as_given
            .is_empty()
    );

    let (pf, pf0) = (solve(&grid), solve(&zero));
    assert!(pf.mismatch_pu < 1e-10);
    // The branch current of the R = 0 solution: I = (V1 − V4) / (j x), tap 1, no charging.
    let index = zero.bus_index();
    let (v1, v4) = (pf0.v[index[&1]], pf0.v[index[&4]]);
    let i_14 = (v1 - v4) / C64::new(0.0, 0.0576);
    let loss_change_pu = -0.002 * i_14.norm_sqr();
    let slack = zero.generators.iter().position(|g| g.slack).expect("slack");
    assert_eq!(zero.generators[slack].bus, 1);
    let dp = pf.gen_p_pu[slack] - pf0.gen_p_pu[slack];
    eprintln!("ΔP_slack = {dp:.6} pu, r·|I|² = {loss_change_pu:.6} pu");
    assert!(loss_change_pu < -1e-3, "{loss_change_pu}");
    assert!(
        (dp - loss_change_pu).abs() < 0.05 * loss_change_pu.abs(),
        "ΔP_slack {dp} vs r|I|² {loss_change_pu}"
    );
}

#[test]
fn a_negative_line_resistance_is_still_refused() {
    let text = CASE9.replace(BRANCH_14, "1\t4\t-0.002\t0.0576\t0\t250\t250\t250\t0\t0\t1");
    let e = import_text(&text).expect_err("refused");
    let msg = e.to_string();
    assert!(
        msg.contains("lines[0] (1-4)") && msg.contains("`r_pu`") && msg.contains("-0.002"),
        "{msg}"
    );
}

#[test]
fn the_dc_start_reaches_the_flat_starts_solution() {
    for text in [CASE9.to_string(), case9_with_transformer_r("-0.002")] {
        let grid = import_text(&text).expect("imports");
        let y = network::bus_admittance(&grid, &Topology::default());
        let flat = powerflow::solve_from(&grid, &y, Start::Flat).expect("flat");
        let dc = powerflow::solve_from(&grid, &y, Start::Dc).expect("dc");
        assert!(!flat.dc_start && dc.dc_start);
        for (a, b) in flat.v.iter().zip(&dc.v) {
            assert!((a - b).norm() < 1e-9, "{a} vs {b}");
        }
    }
}

#[test]
fn a_negative_transformer_resistance_above_its_reactance_is_refused() {
    let e = import_text(&case9_with_transformer_r("-0.1")).expect_err("refused");
    let msg = e.to_string();
    assert!(
        msg.contains("transformers[0] (1-4)")
            && msg.contains("`r_pu` = -0.1")
            && msg.contains("|x_pu| = 0.0576"),
        "{msg}"
    );
}
