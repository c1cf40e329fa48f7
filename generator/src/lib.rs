//! hvdc-mpc generator: `grid.json` → Kron-reduced classical model → linearised, discretised,
//! delay-compensated MPC → condensed QP → a `no_std` Rust controller.
//!
//! Each stage is a function from one plain, documented struct to the next:
//! [`grid::Grid`] → [`operating_point::OperatingPoint`] (with [`model::PlantModel`]) →
//! [`linearise::ContinuousModel`] → … The nonlinear model in [`model`] is also the
//! runtime's plant.

pub mod cap;
pub mod condense;
pub mod constraints;
pub mod dc;
pub mod dense_qp;
pub mod design;
pub mod discretise;
pub mod emit;
pub mod error;
pub mod explicit;
pub mod explicit_emit;
pub mod explicit_spec;
pub mod export;
pub mod grid;
pub mod linalg;
pub mod linearise;
pub mod lqr;
pub mod model;
pub mod mpc;
pub mod network;
pub mod operating_point;
pub mod pipeline;
pub mod powerflow;
/// The embedded QP solver, compiled from `generated/src/qp.rs` so the generator measures
/// the very code the controller runs.
#[path = "../../generated/src/qp.rs"]
pub mod qp;
pub mod reference;
pub mod report;

pub use error::GenError;
