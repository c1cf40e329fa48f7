//! hvdc-mpc generator: `grid.json` → Kron-reduced classical model → linearised, discretised,
//! delay-compensated MPC → condensed QP → a `no_std` Rust controller.
//!
//! Each stage is a function from one plain, documented struct to the next:
//! [`grid::Grid`] → [`operating_point::OperatingPoint`] (with [`model::PlantModel`]) →
//! [`linearise::ContinuousModel`] → … The nonlinear model in [`model`] is also the
//! runtime's plant.

pub mod ascertain;
pub mod cap;
pub(crate) mod cap_path;
pub mod condense;
pub mod constraints;
pub mod cost;
pub mod crate_out;
pub mod dc;
pub mod dense_qp;
pub mod design;
pub mod discretise;
pub mod emit;
mod emit_tables;
pub mod error;
pub mod estimator;
pub mod explicit;
pub mod explicit_emit;
pub mod explicit_spec;
pub mod export;
pub mod fast_law;
pub mod gram;
pub mod grid;
pub mod grid_ac_voltage;
pub mod grid_measurement;
pub mod import;
pub mod linalg;
pub mod linearise;
pub mod lqr;
pub mod model;
pub mod mpc;
pub mod network;
pub mod operating_point;
pub mod penalty;
pub mod pipeline;
pub mod powerflow;
pub mod powerflow_limits;
pub mod powerflow_start;
/// The embedded QP solver (`mpc-core/src/qp.rs`, the source every emitted crate copies),
/// so the generator measures the very code the controller runs.
pub use mpc_core::qp;
pub mod reference;
pub mod report;
pub mod setup_maps;
pub mod sparse;
pub mod swing_modes;

pub use error::GenError;
