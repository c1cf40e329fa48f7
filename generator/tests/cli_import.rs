//! `generator import`: writes a grid.json `inspect` takes, lists what it approximated, and
//! never overwrites an existing output on failure.

#![allow(clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_generator"))
}

fn case(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/data/matpower")
        .join(name)
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hvdc-mpc-import-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

#[test]
fn import_writes_a_grid_that_inspect_takes() {
    let dir = scratch("ok");
    let out = dir.join("case9.json");
    let r = bin()
        .arg("import")
        .arg(case("case9.m"))
        .arg("--out")
        .arg(&out)
        .output()
        .expect("runs");
    let stdout = String::from_utf8_lossy(&r.stdout);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(stdout.contains("machine base 250 MVA"), "{stdout}");
    assert!(stdout.contains("3 machines without a record"), "{stdout}");
    assert!(stdout.contains("mpc.gencost"), "{stdout}");
    let text = std::fs::read_to_string(&out).expect("written");
    let v: serde_json::Value = serde_json::from_str(&text).expect("json");
    assert_eq!(v["import"]["counts"]["machines"], serde_json::json!(3));
    let r = bin().arg("inspect").arg(&out).output().expect("runs");
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(String::from_utf8_lossy(&r.stdout).contains("G2_1"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_failed_import_names_the_problem_and_leaves_the_output_untouched() {
    let dir = scratch("bad");
    let bad = dir.join("bad.m");
    let text = std::fs::read_to_string(case("case9.m")).expect("case9");
    std::fs::write(
        &bad,
        text.replace("mpc.version = '2';", "mpc.version = '3';"),
    )
    .expect("w");
    let out = dir.join("grid.json");
    std::fs::write(&out, "precious\n").expect("w");
    let r = bin()
        .arg("import")
        .arg(&bad)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("runs");
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("mpc.version") && err.contains("'3'"), "{err}");
    assert_eq!(
        std::fs::read_to_string(&out).expect("still there"),
        "precious\n"
    );
    let r = bin()
        .args(["import", "--link", "1:2"])
        .arg(case("case9.m"))
        .output()
        .expect("runs");
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("FROM:TO:RATING_MW"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_invalid_imported_grid_is_reported_once() {
    let dir = scratch("once");
    let bad = dir.join("neg.m");
    let text = std::fs::read_to_string(case("case9.m")).expect("case9");
    let row = "1\t4\t0\t0.0576\t0\t250\t250\t250\t0\t0\t1";
    assert!(text.contains(row));
    std::fs::write(
        &bad,
        text.replace(row, "1\t4\t-0.002\t0.0576\t0\t250\t250\t250\t0\t0\t1"),
    )
    .expect("w");
    let r = bin()
        .arg("import")
        .arg(&bad)
        .arg("--out")
        .arg(dir.join("neg.json"))
        .output()
        .expect("runs");
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("lines[0] (1-4)"), "{err}");
    assert_eq!(err.matches("field `r_pu` = -0.002").count(), 1, "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn import_help_is_printed() {
    let r = bin().args(["import", "--help"]).output().expect("runs");
    assert!(r.status.success());
    let s = String::from_utf8_lossy(&r.stdout);
    assert!(s.contains("--machines") && s.contains("--link"), "{s}");
}
