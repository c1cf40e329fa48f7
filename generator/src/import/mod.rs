//! Importers of other grid formats.

pub mod dyr;
pub mod psse;
pub mod psse_raw;
