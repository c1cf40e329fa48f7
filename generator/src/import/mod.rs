//! Importers of other grid formats into grid.json: the types and steps they share.
//!
//! An importer reads its file into an [`ImportedCase`] (network elements already in
//! grid.json's types, generating units without dynamics yet), noting in its
//! [`ImportReport`] every element it dropped, approximated or filled with a default.
//! [`to_grid`] then attaches machine data from a [`MachineTable`] (a supplement file,
//! DYR records or stated defaults), adds the links and controller settings given on the
//! command line ([`Settings`]), validates the result as grid.json would be, and
//! [`write_grid`] writes it atomically. Format readers: [`matpower`].

pub mod dyr;
pub mod psse;
pub mod psse_raw;

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// What an import did to the source, element by element; written to the grid.json key
/// `import` (accepted and ignored by the design) and printed by `generator import`.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ImportReport {
    /// The source file as given (its name only when the path is absolute).
    #[serde(default)]
    pub source: String,
    /// The source format, e.g. `MATPOWER version 2`.
    #[serde(default)]
    pub format: String,
    /// Elements of the source not in the grid, each with the reason.
    #[serde(default)]
    pub dropped: Vec<String>,
    /// Elements represented approximately, each with what was done.
    #[serde(default)]
    pub approximated: Vec<String>,
    /// Values the source did not give and the importer chose, each with its value.
    #[serde(default)]
    pub defaults_used: Vec<String>,
    /// Parts of the source read but not needed (e.g. `mpc.gencost`).
    #[serde(default)]
    pub ignored: Vec<String>,
    /// Element counts of the written grid, e.g. `buses`, `machines`, `static_generators`.
    #[serde(default)]
    pub counts: BTreeMap<String, usize>,
}
