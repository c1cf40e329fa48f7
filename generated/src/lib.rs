//! The generated embedded MPC controller: `no_std`, no `alloc`, no dependencies.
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
//! rows M = G R⁻¹ are computed offline by the generator.
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

// Negative controls for `.ci/nostd-check.sh` only (see `Cargo.toml`); never enable.
#[cfg(feature = "negative-control-alloc")]
extern crate alloc;
#[cfg(feature = "negative-control-std")]
extern crate std;

pub mod explicit;
pub mod mpc;
pub mod qp;

/// The controller generated from the shipped `grid.json`, in `f64`.
#[rustfmt::skip]
#[allow(clippy::approx_constant)]
pub mod controller_f64;
/// The same controller in `f32` (the Cortex-M4F's native precision).
#[rustfmt::skip]
#[allow(clippy::approx_constant)]
pub mod controller_f32;

pub use qp::{ActiveConstraint, QpData, Real, Settings, SolveInfo, Status, Workspace, solve};
