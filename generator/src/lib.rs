//! hvdc-mpc generator (work in progress).
pub mod mpc;
