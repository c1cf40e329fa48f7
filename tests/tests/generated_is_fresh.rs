//! The checked-in crate `generated/` is exactly what the generator produces from the
//! shipped `grid.json` (the rust-analyzer "generated code is fresh" pattern): every file
//! (Cargo.toml, lib.rs, the copies of mpc-core's sources, both controllers) and no other.
//! Generation is deterministic: the same bytes on every run and whatever the order of the
//! JSON keys.
//!
//! On a mismatch the test fails and names the regenerating command. With the environment
//! variable `UPDATE_GENERATED` set (and `CI` not set) it also rewrites the emitted files, so
//! that a second run passes.

#![cfg(test)]

mod common_gen;

use std::path::PathBuf;

use common_gen::{SHIPPED, options, shipped_design, shipped_generated};
use generator::crate_out::{self, CrateFile, CrateOptions, Difference};
use generator::emit::fnv1a64;
use generator::grid::Scalar;
use generator::pipeline;
use serde_json::Value;

/// The command the failure message names (and the preamble of the file must name).
const REGENERATE: &str = "cargo run -p generator -- grid.json";

fn generated_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("generated")
}

/// What the generator emits for the shipped grid as the crate `generated/`.
fn shipped_crate() -> Vec<CrateFile> {
    let opts = CrateOptions {
        name: "generated".into(),
        source_name: "grid.json".into(),
        command: REGENERATE.into(),
    };
    crate_out::crate_files(shipped_design(), SHIPPED, &opts).expect("the shipped crate emits")
}

#[test]
fn every_file_of_generated_is_fresh_and_none_is_stray() {
    let files = shipped_crate();
    // The crate's modules are the pipeline's (what the determinism test below checks).
    for scalar in [Scalar::F64, Scalar::F32] {
        let module = files
            .iter()
            .find(|f| f.path == crate_out::controller_file(scalar))
            .expect("the crate has the module");
        assert!(module.text == shipped_generated(scalar).text, "{scalar:?}");
    }
    let dir = generated_dir();
    let diffs = crate_out::compare_crate(&dir, &files).expect("generated/ is readable");
    if diffs.is_empty() {
        return;
    }
    let mut note = String::new();
    if std::env::var_os("UPDATE_GENERATED").is_some() && std::env::var_os("CI").is_none() {
        for f in &files {
            std::fs::write(dir.join(&f.path), &f.text).expect("rewrite the generated file");
        }
        note = " (UPDATE_GENERATED is set: the emitted files were rewritten; stray files are left for you to delete)".into();
    }
    let list: Vec<String> = diffs.iter().map(|d| format!("generated/{d}")).collect();
    panic!(
        "generated/ is not the generator's output: {}{note}. Regenerate with `{REGENERATE}` \
         (or rerun this test with UPDATE_GENERATED=1).",
        list.join("; ")
    );
}

#[test]
fn the_freshness_check_catches_stale_missing_and_stray_files() {
    let files = shipped_crate();
    let copy = std::env::temp_dir().join(format!("hvdc-mpc-fresh-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&copy);
    for f in &files {
        let path = copy.join(&f.path);
        std::fs::create_dir_all(path.parent().expect("has a folder")).expect("mkdir");
        std::fs::write(&path, &f.text).expect("write");
    }
    assert_eq!(
        crate_out::compare_crate(&copy, &files).expect("reads"),
        vec![]
    );
    // Build products of a standalone build are tolerated.
    std::fs::create_dir_all(copy.join("target/debug")).expect("mkdir");
    std::fs::write(copy.join("Cargo.lock"), "# lock\n").expect("write");
    assert_eq!(
        crate_out::compare_crate(&copy, &files).expect("reads"),
        vec![]
    );
    let qp = copy.join("src/qp.rs");
    let text = std::fs::read_to_string(&qp).expect("read");
    std::fs::write(&qp, text.replacen("\n", "\n// edited by hand\n", 1)).expect("write");
    std::fs::remove_file(copy.join("src/controller_f32.rs")).expect("remove");
    std::fs::write(copy.join("src/not_emitted.rs"), "// not emitted\n").expect("write");
    let diffs = crate_out::compare_crate(&copy, &files).expect("reads");
    assert_eq!(
        diffs,
        vec![
            Difference::Stale {
                path: "src/qp.rs".into(),
                line: 2
            },
            Difference::Missing("src/controller_f32.rs".into()),
            Difference::Stray("src/not_emitted.rs".into()),
        ]
    );
    let _ = std::fs::remove_dir_all(&copy);
}

#[test]
fn the_copied_sources_are_mpc_core_with_one_preamble_line() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    for source in crate_out::CORE_SOURCES {
        let original = std::fs::read_to_string(root.join(source.origin)).expect("mpc-core file");
        let copy =
            std::fs::read_to_string(generated_dir().join(format!("src/{}.rs", source.module)))
                .expect("generated copy");
        let (preamble, rest) = copy.split_once('\n').expect("a preamble line");
        assert!(
            preamble.starts_with("// Copied from ") && preamble.contains(source.origin),
            "{preamble}"
        );
        assert!(
            rest == original,
            "generated/src/{}.rs is not a copy of {}",
            source.module,
            source.origin
        );
    }
}

/// Serialise a JSON value with every object's keys in the reverse of serde_json's
/// iteration order (serde_json's `Map` is a `BTreeMap` here, so this is reverse sorted).
fn reversed_json(v: &Value, out: &mut String) {
    match v {
        Value::Object(map) => {
            out.push('{');
            let entries: Vec<_> = map.iter().rev().collect();
            for (k, (key, value)) in entries.into_iter().enumerate() {
                if k > 0 {
                    out.push(',');
                }
                out.push_str(&serde_json::to_string(key).expect("a key serialises"));
                out.push(':');
                reversed_json(value, out);
            }
            out.push('}');
        }
        Value::Array(items) => {
            out.push('[');
            for (k, item) in items.iter().enumerate() {
                if k > 0 {
                    out.push(',');
                }
                reversed_json(item, out);
            }
            out.push(']');
        }
        other => out.push_str(&serde_json::to_string(other).expect("a scalar serialises")),
    }
}

fn key_order(v: &Value, out: &mut Vec<String>) {
    match v {
        Value::Object(map) => {
            for (k, value) in map {
                out.push(k.clone());
                key_order(value, out);
            }
        }
        Value::Array(items) => items.iter().for_each(|i| key_order(i, out)),
        _ => {}
    }
}

#[test]
fn generation_is_deterministic_and_ignores_key_order() {
    let first = shipped_generated(Scalar::F64);
    let second =
        pipeline::generate(SHIPPED, &options(Scalar::F64)).expect("the shipped grid generates");
    assert!(
        first.text == second.text,
        "two generations of the same input differ (or `generate` differs from design + emit)"
    );
    assert_eq!(
        first.emitted, second.emitted,
        "emitted data differ between runs"
    );

    let value: Value = serde_json::from_str(SHIPPED).expect("grid.json is JSON");
    let mut reordered = String::new();
    reversed_json(&value, &mut reordered);
    // The reordered text really is a different document with the same content.
    let back: Value = serde_json::from_str(&reordered).expect("reordered text is JSON");
    assert_eq!(back, value, "the reordering changed the content");
    let first_key = |text: &str| {
        let v: Vec<&str> = text.split('"').collect();
        v.get(1).map(|s| s.to_string())
    };
    assert_ne!(
        first_key(SHIPPED),
        first_key(&reordered),
        "the reordering did not change the key order"
    );
    let mut keys = Vec::new();
    key_order(&value, &mut keys);
    assert!(keys.len() > 50, "the grid has nested objects to reorder");

    let third = pipeline::generate(&reordered, &options(Scalar::F64))
        .expect("the reordered grid generates");
    // Only the hash of the input text may differ (the preamble's hex form and any decimal
    // constant), and it must be the hash of the text actually read.
    let (h_orig, h_new) = (fnv1a64(SHIPPED.as_bytes()), fnv1a64(reordered.as_bytes()));
    assert_ne!(h_orig, h_new);
    let hex = |h: u64| format!("{h:#018x}");
    assert_eq!(
        first.text.matches(&hex(h_orig)).count(),
        1,
        "the preamble shows the hash"
    );
    let expected = first
        .text
        .replace(&hex(h_orig), &hex(h_new))
        .replace(&h_orig.to_string(), &h_new.to_string());
    assert!(
        third.text == expected,
        "reordering the JSON keys changed the generated controller beyond the input hash"
    );
    let mut a = first.emitted.clone();
    let mut b = third.emitted.clone();
    a.source_hash = 0;
    b.source_hash = 0;
    assert_eq!(a, b, "emitted data depend on the key order");
}

/// `true` if `s` contains `dddd-dd-dd` or `dd:dd:dd` (a date or a clock time).
fn has_timestamp(s: &str) -> Option<String> {
    let b = s.as_bytes();
    let digit = |i: usize| b.get(i).is_some_and(|c| c.is_ascii_digit());
    let is = |i: usize, ch: u8| b.get(i) == Some(&ch);
    for i in 0..b.len() {
        let date = (0..4).all(|k| digit(i + k))
            && is(i + 4, b'-')
            && digit(i + 5)
            && digit(i + 6)
            && is(i + 7, b'-')
            && digit(i + 8)
            && digit(i + 9);
        let time = digit(i)
            && digit(i + 1)
            && is(i + 2, b':')
            && digit(i + 3)
            && digit(i + 4)
            && is(i + 5, b':')
            && digit(i + 6)
            && digit(i + 7);
        if date || time {
            return Some(String::from_utf8_lossy(&b[i..(i + 10).min(b.len())]).into_owned());
        }
    }
    None
}

#[test]
fn timestamp_detector_detects() {
    assert!(has_timestamp("built 2024-05-01 by").is_some());
    assert!(has_timestamp("at 12:34:56 UTC").is_some());
    assert!(has_timestamp("1.5e-10, -0.25, crate::mpc, 0x00ff").is_none());
}

#[test]
fn generated_text_has_no_path_or_timestamp() {
    for scalar in [Scalar::F64, Scalar::F32] {
        let text = &shipped_generated(scalar).text;
        for bad in ["/work", "/home", "/tmp", "/Users", "C:\\", "\\\\?\\"] {
            assert!(
                !text.contains(bad),
                "{scalar:?} text contains the path {bad:?}"
            );
        }
        if let Some(t) = has_timestamp(text) {
            panic!("{scalar:?} text contains timestamp-like text {t:?}");
        }
        let preamble = text.lines().next().unwrap_or_default();
        assert!(
            preamble.contains(REGENERATE) && preamble.contains("from `grid.json`"),
            "the preamble names the command and the relative input: {preamble}"
        );
    }
}
