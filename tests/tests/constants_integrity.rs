//! The CRC-32 of the constant tables (`generated::integrity`, `CONSTANTS_CRC32`,
//! `constants_intact()`), checked three ways:
//! * the shipped controllers' tables, as compiled, have the CRC the generator emitted;
//! * an independent recomputation from the checked-in source text (every `pub static` array
//!   literal in file order, parsed with `str::parse`, bytes little-endian) with the
//!   `crc32fast` crate gives the same CRC: so the emitted value covers every table, in order;
//! * `integrity::Crc32` agrees with `crc32fast` on random byte strings of every length up to
//!   300 and fed in random pieces.

#![cfg(test)]

use std::path::PathBuf;

use generated::integrity::Crc32;
use generated::{controller_f32 as c32, controller_f64 as c64};

#[test]
fn the_shipped_tables_are_intact() {
    assert!(
        c64::constants_intact(),
        "f64 tables: {:#010x} vs {:#010x}",
        c64::constants_crc32(),
        c64::CONSTANTS_CRC32
    );
    assert!(
        c32::constants_intact(),
        "f32 tables: {:#010x} vs {:#010x}",
        c32::constants_crc32(),
        c32::CONSTANTS_CRC32
    );
    assert_ne!(c64::CONSTANTS_CRC32, c32::CONSTANTS_CRC32);
}

/// Every `pub static NAME: [..] = [..];` of a controller file: (name, element type, the
/// literals' text in order).
fn static_arrays(text: &str) -> Vec<(String, String, Vec<String>)> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(at) = rest.find("\npub static ") {
        rest = &rest[at + "\npub static ".len()..];
        let Some(colon) = rest.find(':') else { break };
        let name = rest[..colon].to_string();
        let Some(eq) = rest.find(" = ") else { break };
        let ty = rest[colon + 1..eq].trim().to_string();
        // The type's own `;` come before ` = `; the statement ends at the first `;` after it.
        let Some(stmt_end) = rest[eq..].find(";\n").map(|e| e + eq) else {
            break;
        };
        if !ty.starts_with('[') {
            continue; // DATA, ESTIMATOR_DATA: structs of references, not tables
        }
        let elem = if ty.contains("usize") {
            "usize"
        } else {
            "Real"
        };
        let body = &rest[eq + 3..stmt_end];
        let lits = body
            .split(|c: char| c == '[' || c == ']' || c == ',' || c.is_whitespace())
            .filter(|s| !s.is_empty())
            .map(str::to_string)
            .collect();
        out.push((name, elem.to_string(), lits));
    }
    out
}

fn file(name: &str) -> String {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../generated/src")
        .join(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn crc_from_text(text: &str, f32_tables: bool) -> (u32, usize, usize) {
    let mut h = crc32fast::Hasher::new();
    let arrays = static_arrays(text);
    let mut values = 0;
    for (name, elem, lits) in &arrays {
        for l in lits {
            if elem == "usize" {
                let v: u32 = l.parse().unwrap_or_else(|e| panic!("{name}: {l}: {e}"));
                h.update(&v.to_le_bytes());
            } else if f32_tables {
                let v: f32 = l.parse().unwrap_or_else(|e| panic!("{name}: {l}: {e}"));
                h.update(&v.to_le_bytes());
            } else {
                let v: f64 = l.parse().unwrap_or_else(|e| panic!("{name}: {l}: {e}"));
                h.update(&v.to_le_bytes());
            }
            values += 1;
        }
    }
    (h.finalize(), arrays.len(), values)
}

#[test]
fn the_emitted_crc_is_the_crc_of_every_table_in_the_source() {
    for (name, f32_tables, emitted) in [
        ("controller_f64.rs", false, c64::CONSTANTS_CRC32),
        ("controller_f32.rs", true, c32::CONSTANTS_CRC32),
    ] {
        let (crc, tables, values) = crc_from_text(&file(name), f32_tables);
        assert!(
            tables > 50 && values > 10_000,
            "{name}: parsed only {tables} tables, {values} values"
        );
        assert_eq!(
            crc, emitted,
            "{name}: CRC of the {tables} tables' {values} literals"
        );
    }
    // The recomputation sees a change of one literal deep inside a table (negative control).
    let text = file("controller_f32.rs");
    let at = text.find("pub static CONSTRAINT_GRAM").unwrap_or(0);
    let digit = at
        + text[at..]
            .find(|c: char| c.is_ascii_digit() && c != '0')
            .unwrap_or(0);
    let mut bad = text.clone();
    bad.replace_range(
        digit..digit + 1,
        if &text[digit..digit + 1] == "7" {
            "8"
        } else {
            "7"
        },
    );
    assert_ne!(crc_from_text(&bad, true).0, c32::CONSTANTS_CRC32);
}

#[test]
fn the_crc_is_crc32_iso_hdlc() {
    // A small linear congruential generator: no dependency, the same bytes every run.
    let mut s: u64 = 0x2545_F491_4F6C_DD1D;
    let mut next = || {
        s = s
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (s >> 33) as u32
    };
    for len in 0..300usize {
        let bytes: Vec<u8> = (0..len).map(|_| next() as u8).collect();
        let cut = if len == 0 {
            0
        } else {
            next() as usize % (len + 1)
        };
        let mut ours = Crc32::new();
        ours.update_bytes(&bytes[..cut]);
        ours.update_bytes(&bytes[cut..]);
        assert_eq!(
            ours.finish(),
            crc32fast::hash(&bytes),
            "length {len}, cut at {cut}"
        );
    }
}
