//! Bad MATPOWER input: every error names the file, the line, the record, the field (the
//! column name) and the value; nothing panics.

#![cfg(test)]

use generator::import::{ImportError, MachineTable, Settings, matpower, to_grid};

const CASE9: &str = include_str!("../data/matpower/case9.m");

fn import_text(text: &str) -> Result<generator::grid::Grid, ImportError> {
    let case = matpower::parse("bad.m", text)?.to_imported()?;
    to_grid(case, &MachineTable::stated_defaults(), &Settings::default())
}

/// The 1-based line of the first occurrence of `needle` in case9.m.
fn line_of(needle: &str) -> usize {
    CASE9
        .lines()
        .position(|l| l.contains(needle))
        .map(|k| k + 1)
        .expect("needle in case9.m")
}

fn expect_field(text: &str, line: usize, record: &str, field: &str, value: &str) -> String {
    let e = import_text(text).expect_err("rejected");
    let msg = e.to_string();
    match &e {
        ImportError::Field {
            file,
            line: l,
            record: r,
            field: f,
            value: v,
            ..
        } => {
            assert_eq!(file, "bad.m", "{msg}");
            assert_eq!(*l, line, "{msg}");
            assert_eq!(r, record, "{msg}");
            assert_eq!(*f, field, "{msg}");
            assert_eq!(v, value, "{msg}");
        }
        other => panic!("expected a field error, got {other:?}"),
    }
    assert!(
        msg.starts_with(&format!(
            "bad.m:{line}: {record}: field `{field}` = {value}"
        )),
        "{msg}"
    );
    msg
}

#[test]
fn the_unmodified_file_imports() {
    assert!(import_text(CASE9).is_ok());
}

#[test]
fn a_truncated_file_names_the_open_matrix() {
    // Cut in the middle of mpc.branch.
    let cut = CASE9.find("\t6\t7\t").expect("branch 6-7");
    let text = &CASE9[..cut];
    let e = import_text(text).expect_err("rejected");
    let msg = e.to_string();
    assert!(matches!(e, ImportError::Syntax { .. }), "{msg}");
    assert!(msg.starts_with("bad.m:"), "{msg}");
    assert!(
        msg.contains("`mpc.branch`") && msg.contains("missing `]`"),
        "{msg}"
    );
    assert!(
        msg.contains(&format!("opened at line {}", line_of("mpc.branch = ["))),
        "{msg}"
    );
}

#[test]
fn a_file_cut_before_the_branches_says_so() {
    let cut = CASE9.find("%% branch data").expect("branch section");
    let e = import_text(&CASE9[..cut]).expect_err("rejected");
    let msg = e.to_string();
    assert!(msg.contains("no `mpc.branch`"), "{msg}");
}

#[test]
fn an_unknown_version_is_rejected() {
    let text = CASE9.replace("mpc.version = '2';", "mpc.version = '1';");
    let msg = expect_field(
        &text,
        line_of("mpc.version"),
        "mpc.version",
        "version",
        "'1'",
    );
    assert!(msg.contains("only version 2"), "{msg}");
}

#[test]
fn a_branch_to_a_missing_bus_is_named() {
    // The branch 9-4 (row 9) rewritten to end at bus 99.
    let row = "\t9\t4\t0.01\t0.085\t0.176";
    assert!(CASE9.contains(row));
    let text = CASE9.replace(row, "\t9\t99\t0.01\t0.085\t0.176");
    let msg = expect_field(&text, line_of(row), "mpc.branch row 9", "T_BUS", "99");
    assert!(msg.contains("no bus with this number"), "{msg}");
}

#[test]
fn a_non_numeric_field_is_named_by_its_column() {
    let row = "\t2\t163\t6.54\t300";
    assert!(CASE9.contains(row));
    let text = CASE9.replace(row, "\t2\t163\tsix\t300");
    let msg = expect_field(&text, line_of(row), "mpc.gen row 2", "QG", "six");
    assert!(msg.contains("not a number"), "{msg}");
}

#[test]
fn a_row_with_a_wrong_column_count_is_named() {
    // Bus 5 loses its last column.
    let row = "\t5\t1\t90\t30\t0\t0\t1\t1\t0\t345\t1\t1.1\t0.9;";
    assert!(CASE9.contains(row));
    let text = CASE9.replace(row, "\t5\t1\t90\t30\t0\t0\t1\t1\t0\t345\t1\t1.1;");
    let msg = expect_field(
        &text,
        line_of(row),
        "mpc.bus row 5",
        "(columns)",
        "12 columns",
    );
    assert!(msg.contains("has 13"), "{msg}");
}

#[test]
fn a_generator_at_a_missing_bus_is_named() {
    let row = "\t3\t85\t-10.95";
    let text = CASE9.replace(row, "\t33\t85\t-10.95");
    expect_field(&text, line_of(row), "mpc.gen row 3", "GEN_BUS", "33");
}

#[test]
fn continuations_and_comments_are_read() {
    // A row split with `...`, a comment inside the matrix, commas between entries.
    let row = "\t7\t1\t100\t35\t0\t0\t1\t1\t0\t345\t1\t1.1\t0.9;";
    let text = CASE9.replace(
        row,
        "\t7, 1, 100, 35, 0, ... the rest follows\n 0\t1\t1\t0\t345\t1\t1.1\t0.9; % bus 7\n",
    );
    let a = import_text(CASE9).expect("plain");
    let b = import_text(&text).expect("continued");
    assert_eq!(a.loads, b.loads);
    assert_eq!(a.buses, b.buses);
}

#[test]
fn garbage_does_not_panic() {
    for text in [
        "",
        "mpc.bus = [",
        "mpc.version =",
        "function mpc = x\nmpc.bus = [1 2; 3]\n",
        "mpc.bus = {",
    ] {
        assert!(import_text(text).is_err(), "{text:?}");
    }
}
