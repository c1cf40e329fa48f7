//! Importers of other grid formats.

pub mod dyr;
pub mod psse_raw;
