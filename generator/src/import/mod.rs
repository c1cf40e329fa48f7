//! Importers of other grid formats.

pub mod psse_raw;
