//! Deterministic replay of the checked-in fuzz corpus (`fuzz/corpus/<target>/*`) on the
//! stable toolchain: every file goes through the very harness function its cargo-fuzz
//! target calls (`fuzz/src/lib.rs`, included here by path), which asserts the target's
//! properties (no panic; the grid is accepted or rejected with a message; the pipeline
//! ends with Ok or an error; every controller command finite and inside [U_MIN, U_MAX]).

#![cfg(test)]

#[path = "../../fuzz/src/lib.rs"]
#[allow(dead_code)]
mod harness;

use std::path::{Path, PathBuf};

use generated::controller_f64;
use generated::mpc::{SampleStatus, Status};

fn corpus_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus")
}

/// The files of one target's corpus, sorted (deterministic order).
fn corpus_files(target: &str) -> Vec<PathBuf> {
    let dir = corpus_dir().join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
        .map(|entry| entry.expect("directory entry").path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    files
}

/// Run every corpus file of `target` through its harness; report all failures by file.
fn replay(target: &str) {
    let run = harness::harness(target).expect("a harness for every corpus directory");
    let files = corpus_files(target);
    assert!(!files.is_empty(), "the {target} corpus is empty");
    let mut failures = Vec::new();
    for path in &files {
        let data = std::fs::read(path).expect("corpus file is readable");
        if std::panic::catch_unwind(|| run(&data)).is_err() {
            failures.push(path.display().to_string());
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} {target} corpus files fail: {failures:?}",
        failures.len(),
        files.len()
    );
}

#[test]
fn every_corpus_directory_has_a_harness() {
    let mut names: Vec<String> = std::fs::read_dir(corpus_dir())
        .expect("fuzz/corpus exists")
        .map(|e| {
            e.expect("directory entry")
                .file_name()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    names.sort();
    assert_eq!(names, ["grid_numbers", "grid_parse", "pipeline", "step"]);
    for n in &names {
        assert!(harness::harness(n).is_some(), "no harness for {n}");
    }
}

#[test]
fn replay_grid_parse() {
    replay("grid_parse");
}

#[test]
fn replay_grid_numbers() {
    replay("grid_numbers");
}

#[test]
fn replay_pipeline() {
    replay("pipeline");
}

#[test]
fn replay_step() {
    replay("step");
}

/// The shipped grids are in the parser's corpus and are accepted (the corpus is seeded
/// from them).
#[test]
fn shipped_grids_seed_the_parser_corpus() {
    for (name, text) in [
        ("grid.json", harness::SHIPPED_GRID),
        ("two_machine.json", harness::TWO_MACHINE),
    ] {
        let seeded = std::fs::read_to_string(corpus_dir().join("grid_parse").join(name))
            .expect("seed file exists");
        assert_eq!(seeded, text, "{name} seed differs from the shipped file");
        assert!(
            generator::grid::Grid::from_json(text).is_ok(),
            "{name} is rejected"
        );
    }
}

/// The step harness's checks can fail: a command outside the box is caught.
#[test]
#[should_panic(expected = "outside")]
fn step_check_rejects_a_command_outside_the_box() {
    let mut command = controller_f64::U_SS;
    command[0] = controller_f64::U_MAX[0] + 1e-9;
    harness::check_output(
        "f64",
        &command,
        Status::Solved,
        SampleStatus::Fresh,
        &controller_f64::U_MIN,
        &controller_f64::U_MAX,
        &controller_f64::U_SS,
        true,
        true,
    );
}

/// ... and a non-finite command is caught.
#[test]
#[should_panic(expected = "not finite")]
fn step_check_rejects_a_non_finite_command() {
    let mut command = controller_f64::U_SS;
    command[1] = f64::NAN;
    harness::check_output(
        "f64",
        &command,
        Status::FallbackPlan,
        SampleStatus::Invalid,
        &controller_f64::U_MIN,
        &controller_f64::U_MAX,
        &controller_f64::U_SS,
        true,
        false,
    );
}

/// ... and a lost sample reported as anything but `Lost` is caught.
#[test]
#[should_panic(expected = "no sample arrived")]
fn step_check_rejects_a_wrong_sample_status() {
    harness::check_output(
        "f64",
        &controller_f64::U_SS,
        Status::Predicted,
        SampleStatus::Fresh,
        &controller_f64::U_MIN,
        &controller_f64::U_MAX,
        &controller_f64::U_SS,
        false,
        true,
    );
}

/// The pipeline corpus exercises the design, not only the skip filter: how far each file
/// gets (printed with `--nocapture`); some are designed, some rejected with an error.
#[test]
fn pipeline_corpus_reaches_the_design() {
    let mut counts = std::collections::BTreeMap::new();
    for path in corpus_files("pipeline") {
        let data = std::fs::read(&path).expect("corpus file is readable");
        *counts
            .entry(harness::pipeline_outcome(&data))
            .or_insert(0usize) += 1;
    }
    println!("pipeline corpus outcomes: {counts:?}");
    for outcome in [
        harness::PipelineOutcome::Designed,
        harness::PipelineOutcome::Rejected,
    ] {
        assert!(
            counts.get(&outcome).copied().unwrap_or(0) >= 4,
            "fewer than 4 pipeline corpus files {outcome:?}: {counts:?}"
        );
    }
}

/// The pipeline harness runs the design on its small bases (not only skips): both bases
/// are within the limits and design successfully.
#[test]
fn pipeline_bases_are_designed() {
    for text in [harness::SHIPPED_GRID, harness::TWO_MACHINE] {
        let v = harness::small_base(text).expect("small base");
        assert!(harness::within_pipeline_limits(&v));
        let d = generator::pipeline::design(&v.to_string()).expect("small base designs");
        assert_eq!(d.design.qp.horizon, 4);
    }
}
