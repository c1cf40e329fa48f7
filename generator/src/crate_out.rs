//! Stage 10: the controller crate. A self-contained `no_std` crate with no dependencies:
//! `Cargo.toml` (no workspace inheritance, so it builds wherever it is copied), `src/lib.rs`,
//! the hand-written core sources copied from `mpc-core/src/` ([`CORE_SOURCES`]), and the
//! emitted constants `src/controller_f64.rs` and `src/controller_f32.rs`.
//!
//! [`crate_files`] is pure (the file set as text); [`write_crate`] writes it atomically (a
//! temporary sibling folder moved into place, so a failure leaves the target untouched);
//! [`compare_crate`] is the freshness check (`--check` and `tests/tests/generated_is_fresh.rs`):
//! every emitted file must match byte for byte and no other file may be there.
//! The checked-in `generated/` is exactly [`crate_files`] for the shipped `grid.json`.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::error::GenError;
use crate::grid::Scalar;
use crate::pipeline::{self, Designed};

/// One hand-written source that every controller crate carries as `src/<module>.rs`.
#[derive(Clone, Copy, Debug)]
pub struct CoreSource {
    /// Module name (`pub mod <module>;` in the emitted `lib.rs`).
    pub module: &'static str,
    /// Where the one source of truth lives, relative to the repository root.
    pub origin: &'static str,
    /// The file's text, embedded at build time.
    pub text: &'static str,
}

/// The hand-written sources copied into every emitted crate, one line per file. To ship a
/// new one (e.g. `estimator.rs`), add it to `mpc-core/src/` (and `mpc-core/src/lib.rs`)
/// and add its line here.
pub const CORE_SOURCES: &[CoreSource] = &[
    CoreSource {
        module: "qp",
        origin: "mpc-core/src/qp.rs",
        text: include_str!("../../mpc-core/src/qp.rs"),
    },
    CoreSource {
        module: "mpc",
        origin: "mpc-core/src/mpc.rs",
        text: include_str!("../../mpc-core/src/mpc.rs"),
    },
    CoreSource {
        module: "fast",
        origin: "mpc-core/src/fast.rs",
        text: include_str!("../../mpc-core/src/fast.rs"),
    },
    CoreSource {
        module: "estimator",
        origin: "mpc-core/src/estimator.rs",
        text: include_str!("../../mpc-core/src/estimator.rs"),
    },
    CoreSource {
        module: "cap_reached",
        origin: "mpc-core/src/cap_reached.rs",
        text: include_str!("../../mpc-core/src/cap_reached.rs"),
    },
    CoreSource {
        module: "explicit",
        origin: "mpc-core/src/explicit.rs",
        text: include_str!("../../mpc-core/src/explicit.rs"),
    },
    CoreSource {
        module: "integrity",
        origin: "mpc-core/src/integrity.rs",
        text: include_str!("../../mpc-core/src/integrity.rs"),
    },
];

/// Top-level entries of a crate folder that [`compare_crate`] tolerates besides the emitted
/// files: build products of a standalone `cargo build` in the folder.
pub const BUILD_PRODUCTS: &[&str] = &["target", "Cargo.lock"];

/// The emitted controller module of each scalar type, as `src/<name>`.
pub fn controller_file(scalar: Scalar) -> &'static str {
    match scalar {
        Scalar::F64 => "src/controller_f64.rs",
        Scalar::F32 => "src/controller_f32.rs",
    }
}

/// Options of one crate.
#[derive(Clone, Debug, PartialEq)]
pub struct CrateOptions {
    /// Package name (see [`check_crate_name`]).
    pub name: String,
    /// The input's name as it should appear in the preambles (relative, e.g. `grid.json`).
    pub source_name: String,
    /// The command that regenerates the crate, for the preambles.
    pub command: String,
}

/// One file of the crate.
#[derive(Clone, Debug, PartialEq)]
pub struct CrateFile {
    /// Path relative to the crate root, `/`-separated (`Cargo.toml`, `src/qp.rs`, …).
    pub path: String,
    /// The full text.
    pub text: String,
}

/// A crate name derived from a case name: lower-case ASCII letters and digits, words
/// joined by `-`, at most 40 characters (cut at a word boundary), starting with a letter
/// (else prefixed with `mpc-`); `mpc-controller` if nothing is left.
pub fn crate_name_from_case(case_name: &str) -> String {
    let mut name = String::new();
    for word in case_name
        .split(|c: char| !c.is_ascii_alphanumeric())
        .filter(|w| !w.is_empty())
    {
        let word = word.to_ascii_lowercase();
        let extra = if name.is_empty() { 0 } else { 1 };
        if !name.is_empty() && name.len() + extra + word.len() > 40 {
            break;
        }
        if !name.is_empty() {
            name.push('-');
        }
        name.push_str(&word);
    }
    name.truncate(40);
    if name.is_empty() {
        return "mpc-controller".into();
    }
    if !name.starts_with(|c: char| c.is_ascii_lowercase()) {
        name.insert_str(0, "mpc-");
    }
    name
}

/// A package name Cargo accepts and that is not a standard crate: ASCII letters, digits,
/// `-` and `_`, starting with a letter, at most 64 characters.
pub fn check_crate_name(name: &str) -> Result<(), GenError> {
    let invalid = |reason: &str| GenError::Invalid {
        element: "command line".into(),
        field: "--name",
        value: format!("{name:?}"),
        reason: reason.into(),
    };
    if name.is_empty() || name.len() > 64 {
        return Err(invalid("a crate name has 1 to 64 characters"));
    }
    if !name.starts_with(|c: char| c.is_ascii_alphabetic()) {
        return Err(invalid("a crate name starts with an ASCII letter"));
    }
    if !name
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    {
        return Err(invalid(
            "a crate name has only ASCII letters, digits, `-` and `_`",
        ));
    }
    let lib = name.replace('-', "_");
    if [
        "core",
        "std",
        "alloc",
        "proc_macro",
        "test",
        "self",
        "crate",
        "super",
    ]
    .contains(&lib.as_str())
    {
        return Err(invalid("that name is taken by a built-in crate or keyword"));
    }
    Ok(())
}

/// The input name recorded in a controller module's preamble (first line, "… from
/// `NAME` …"), or `None` if the text has no such preamble.
pub fn recorded_source(controller_text: &str) -> Option<&str> {
    let first = controller_text.lines().next()?;
    let rest = first.strip_prefix("//! Generated by `")?;
    let (_, after) = rest.split_once(" from `")?;
    after.split_once('`').map(|(name, _)| name)
}

/// A TOML basic string (quotes, backslashes and control characters escaped).
fn toml_string(s: &str) -> String {
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if c.is_control() => out.push_str(&format!("\\u{:04X}", u32::from(c))),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// Text safe inside a `//` comment line or between backticks in one.
fn one_line(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_control() || c == '`' { ' ' } else { c })
        .collect()
}

fn manifest(opts: &CrateOptions, case_name: &str) -> String {
    let version = env!("CARGO_PKG_VERSION");
    format!(
        r#"# Generated by `{command}` (generator {version}) from `{source}`. Do not edit by hand.
# A self-contained controller crate: no dependencies and no workspace inheritance, so it
# builds wherever it is copied. Use it from a firmware project as one path dependency.
[package]
name = {name}
description = {description}
version = "{version}"
edition = "2024"
license = "MIT OR Apache-2.0"
publish = false

[lib]
# The solver's and the MPC step's unit tests run in mpc-core, where these sources live.
test = false

[dependencies]

# Negative controls for the embedded-readiness check (`.ci/nostd-check.sh`) ONLY.
# Each plants one fault so the check can show that it fails; never enable them
# (and never build with `--all-features`). Off by default.
[features]
# Plants a reachable bounds-check panic in `mpc::step` (index hidden behind `black_box`).
negative-control-panic = []
# Plants `extern crate std` (the sysroot check must fail with E0463).
negative-control-std = []
# Plants `extern crate alloc` and a `Box` in `mpc::step` (E0463, or "no global memory allocator").
negative-control-alloc = []

[lints.rust]
unsafe_code = "forbid"
missing_docs = "warn"

[lints.clippy]
unwrap_used = "deny"
expect_used = "deny"
panic = "deny"
dbg_macro = "deny"
"#,
        command = one_line(&opts.command),
        source = one_line(&opts.source_name),
        name = toml_string(&opts.name),
        description = toml_string(&format!(
            "Embedded MPC controller for {}, generated from {}: no_std, no alloc, no dependencies",
            one_line(case_name),
            one_line(&opts.source_name)
        )),
    )
}

fn lib_rs(opts: &CrateOptions, case_name: &str) -> String {
    let mut modules: Vec<&str> = CORE_SOURCES.iter().map(|s| s.module).collect();
    modules.sort_unstable();
    let mods: String = modules.iter().map(|m| format!("pub mod {m};\n")).collect();
    let origins: Vec<String> = CORE_SOURCES
        .iter()
        .map(|s| format!("`{}`", s.origin))
        .collect();
    format!(
        r#"//! Generated by `{command}` (generator {version}) from `{source}`. Do not edit by hand.
//!
//! The embedded MPC controller for {case}: `no_std`, no `alloc`, no dependencies.
//!
//! At its core is [`qp`], a dense dual active-set solver for the convex QP
//!
//! ```text
//! minimise    ½ zᵀ H z + fᵀ z
//! subject to  lb ≤ z ≤ ub
//!             gᵢ z = wᵢ   (i < n_eq)
//!             gᵢ z ≤ wᵢ   (n_eq ≤ i < M)
//! ```
//!
//! with a constant positive definite H = RᵀR whose factor inverse R⁻¹ and transformed
//! rows M = G R⁻¹ are computed offline by the generator. [`mpc`] is the delay-compensated
//! step; [`controller_f64`] and [`controller_f32`] hold the constants and a thin `step`.
//! The hand-written modules are copies of {origins} (tested there).
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

// Negative controls for `.ci/nostd-check.sh` only (see `Cargo.toml`); never enable.
#[cfg(feature = "negative-control-alloc")]
extern crate alloc;
#[cfg(feature = "negative-control-std")]
extern crate std;

{mods}
/// The controller generated from `{source}`, in `f64`.
#[rustfmt::skip]
#[allow(clippy::approx_constant)]
pub mod controller_f64;
/// The same controller in `f32` (the Cortex-M4F's native precision).
#[rustfmt::skip]
#[allow(clippy::approx_constant)]
pub mod controller_f32;

pub use qp::{{ActiveConstraint, QpData, Real, Settings, SolveInfo, Status, Workspace, solve}};
"#,
        command = one_line(&opts.command),
        version = env!("CARGO_PKG_VERSION"),
        source = one_line(&opts.source_name),
        case = one_line(case_name),
        origins = origins.join(", "),
    )
}

/// The copy of a core source: one preamble line, then the file unchanged.
pub fn core_copy(source: &CoreSource) -> String {
    format!(
        "// Copied from {} by the generator; do not edit (edit that file and regenerate).\n{}",
        source.origin, source.text
    )
}

/// Every file of the controller crate of a design, in a fixed order.
pub fn crate_files(
    designed: &Designed,
    grid_text: &str,
    opts: &CrateOptions,
) -> Result<Vec<CrateFile>, GenError> {
    check_crate_name(&opts.name)?;
    let case_name = &designed.design.grid.name;
    let mut files = vec![
        CrateFile {
            path: "Cargo.toml".into(),
            text: manifest(opts, case_name),
        },
        CrateFile {
            path: "src/lib.rs".into(),
            text: lib_rs(opts, case_name),
        },
    ];
    for source in CORE_SOURCES {
        files.push(CrateFile {
            path: format!("src/{}.rs", source.module),
            text: core_copy(source),
        });
    }
    // The two controllers are emitted in parallel (each is deterministic on its own).
    let controller = |scalar: Scalar| {
        let options = pipeline::Options {
            scalar,
            source_name: opts.source_name.clone(),
            command: opts.command.clone(),
        };
        pipeline::emit(designed, grid_text, &options).map(|g| CrateFile {
            path: controller_file(scalar).into(),
            text: g.text,
        })
    };
    let (f64_file, f32_file) = rayon::join(|| controller(Scalar::F64), || controller(Scalar::F32));
    files.push(f64_file?);
    files.push(f32_file?);
    Ok(files)
}

/// A failure to write or read a crate folder; names the path.
#[derive(Debug, Error)]
pub enum CrateError {
    /// A file-system operation failed.
    #[error("cannot {action} {}: {source}", path.display())]
    Io {
        /// What was being done (`create`, `write`, `move`, …).
        action: &'static str,
        /// The path it was done to.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The target exists and is not something this writer may replace.
    #[error("{}: {reason}", path.display())]
    Refused {
        /// The target folder.
        path: PathBuf,
        /// Why it is left alone.
        reason: String,
    },
}

fn io<'a>(action: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> CrateError + 'a {
    move |source| CrateError::Io {
        action,
        path: path.to_path_buf(),
        source,
    }
}

/// `Some(name)` if `dir` holds a crate this generator emitted (its `src/controller_f64.rs`
/// has the generator's preamble): the input name it records.
pub fn generated_crate_source(dir: &Path) -> Option<String> {
    let text = std::fs::read_to_string(dir.join(controller_file(Scalar::F64))).ok()?;
    recorded_source(&text).map(str::to_string)
}

/// Write `files` as the crate folder `dir`, atomically: everything goes into a temporary
/// sibling folder first, which then replaces `dir` (two renames on one file system; a
/// failure in between moves the old folder back). Any failure before that leaves `dir`
/// untouched and removes the temporary folder.
///
/// `dir` must be absent, an empty folder, or a crate this generator emitted
/// ([`generated_crate_source`]); anything else is refused, so a user's folder is never
/// replaced.
pub fn write_crate(dir: &Path, files: &[CrateFile]) -> Result<(), CrateError> {
    let refused = |reason: &str| CrateError::Refused {
        path: dir.to_path_buf(),
        reason: reason.into(),
    };
    let exists = dir.exists();
    if exists {
        if !dir.is_dir() {
            return Err(refused("exists and is not a folder; not replaced"));
        }
        let empty = std::fs::read_dir(dir)
            .map_err(io("read", dir))?
            .next()
            .is_none();
        if !empty && generated_crate_source(dir).is_none() {
            return Err(refused(
                "is not empty and holds no crate emitted by this generator (no `src/controller_f64.rs` with its preamble); not replaced",
            ));
        }
    }
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .ok_or_else(|| refused("has no folder name"))?;
    let parent = match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&parent).map_err(io("create", &parent))?;
    let pid = std::process::id();
    let tmp = parent.join(format!(".{name}.tmp-{pid}"));
    let old = parent.join(format!(".{name}.old-{pid}"));
    let fill = || -> Result<(), CrateError> {
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(io("remove", &tmp))?;
        }
        for f in files {
            let path = tmp.join(&f.path);
            if let Some(folder) = path.parent() {
                std::fs::create_dir_all(folder).map_err(io("create", folder))?;
            }
            std::fs::write(&path, &f.text).map_err(io("write", &path))?;
        }
        Ok(())
    };
    if let Err(e) = fill() {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    if exists && let Err(e) = std::fs::rename(dir, &old).map_err(io("move aside", dir)) {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    if let Err(e) = std::fs::rename(&tmp, dir).map_err(io("move into place", &tmp)) {
        if exists {
            let _ = std::fs::rename(&old, dir);
        }
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    if exists {
        std::fs::remove_dir_all(&old).map_err(io("remove the old copy", &old))?;
    }
    Ok(())
}

/// How one file of a crate folder differs from the generator's output.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Difference {
    /// An emitted file is absent.
    Missing(String),
    /// An emitted file has other content (first differing line, 1-based).
    Stale {
        /// Relative path.
        path: String,
        /// First line that differs.
        line: usize,
    },
    /// A file the generator does not emit (build products [`BUILD_PRODUCTS`] excepted).
    Stray(String),
}

impl std::fmt::Display for Difference {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Difference::Missing(p) => write!(f, "{p} is missing"),
            Difference::Stale { path, line } => {
                write!(f, "{path} is stale (differs from line {line})")
            }
            Difference::Stray(p) => write!(f, "{p} is not emitted by the generator (stray file)"),
        }
    }
}

fn list_files(root: &Path, rel: &str, out: &mut BTreeSet<String>) -> Result<(), CrateError> {
    let dir = if rel.is_empty() {
        root.to_path_buf()
    } else {
        root.join(rel)
    };
    for entry in std::fs::read_dir(&dir).map_err(io("read", &dir))? {
        let entry = entry.map_err(io("read", &dir))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if rel.is_empty() && BUILD_PRODUCTS.contains(&name.as_str()) {
            continue;
        }
        let path = if rel.is_empty() {
            name
        } else {
            format!("{rel}/{name}")
        };
        if entry.path().is_dir() {
            list_files(root, &path, out)?;
        } else {
            out.insert(path);
        }
    }
    Ok(())
}

/// Compare the folder `dir` with `files` (line endings normalised): every emitted file
/// present and equal, and no other file. Empty when fresh.
pub fn compare_crate(dir: &Path, files: &[CrateFile]) -> Result<Vec<Difference>, CrateError> {
    let mut diffs = Vec::new();
    for f in files {
        let path = dir.join(&f.path);
        let Ok(on_disk) = std::fs::read_to_string(&path) else {
            diffs.push(Difference::Missing(f.path.clone()));
            continue;
        };
        let have = on_disk.replace("\r\n", "\n");
        if have != f.text {
            let line = f
                .text
                .lines()
                .zip(have.lines())
                .position(|(a, b)| a != b)
                .unwrap_or_else(|| f.text.lines().count().min(have.lines().count()));
            diffs.push(Difference::Stale {
                path: f.path.clone(),
                line: line + 1,
            });
        }
    }
    let mut present = BTreeSet::new();
    if dir.is_dir() {
        list_files(dir, "", &mut present)?;
    }
    let emitted: BTreeSet<&str> = files.iter().map(|f| f.path.as_str()).collect();
    diffs.extend(
        present
            .into_iter()
            .filter(|p| !emitted.contains(p.as_str()))
            .map(Difference::Stray),
    );
    Ok(diffs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crate_names_from_case_names() {
        assert_eq!(
            crate_name_from_case("Kundur two-area system (Example 12.6) with a VSC-HVDC link 7-9"),
            "kundur-two-area-system-example-12-6-with"
        );
        assert_eq!(crate_name_from_case("IEEE 39"), "ieee-39");
        assert_eq!(crate_name_from_case("39 bus"), "mpc-39-bus");
        assert_eq!(crate_name_from_case("ÄÖÜ ()"), "mpc-controller");
        assert!(check_crate_name(&crate_name_from_case("39 bus")).is_ok());
    }

    #[test]
    fn bad_crate_names_are_named() {
        for bad in ["", "1abc", "a b", "std", "my/crate"] {
            let e = check_crate_name(bad).map(|_| ()).unwrap_err().to_string();
            assert!(
                e.contains("--name") && e.contains(&format!("{bad:?}")),
                "{e}"
            );
        }
        assert!(check_crate_name("generated").is_ok());
    }

    #[test]
    fn recorded_source_reads_the_preamble() {
        let text = "//! Generated by `cargo run -p generator -- a/b.json --crate x` (generator 0.1.0) from `a/b.json` (FNV-1a 64: 0x1). Do not edit by hand.\n";
        assert_eq!(recorded_source(text), Some("a/b.json"));
        assert_eq!(recorded_source("//! hand-written\n"), None);
        assert_eq!(recorded_source(""), None);
    }

    #[test]
    fn toml_strings_are_escaped() {
        assert_eq!(toml_string(r#"a "b" \c"#), r#""a \"b\" \\c""#);
        assert_eq!(toml_string("x\ny"), "\"x\\u000Ay\"");
    }
}
