//! The hand-written core of every generated controller: [`qp`], a dense dual active-set
//! solver for the convex QP
//!
//! ```text
//! minimise    ½ zᵀ H z + fᵀ z
//! subject to  lb ≤ z ≤ ub
//!             gᵢ z = wᵢ   (i < n_eq)
//!             gᵢ z ≤ wᵢ   (n_eq ≤ i < M)
//! ```
//!
//! with a constant positive definite H = RᵀR (R⁻¹ and M = G R⁻¹ computed offline);
//! [`mpc`], the delay-compensated MPC step on generated constants; [`fast`], the affine
//! unconstrained law checked before the solver; [`cap_reached`], the command when the
//! iteration cap is reached; [`explicit`], the point location of the explicit law; and
//! [`estimator`], the PMU state estimator; and [`integrity`], the CRC-32 of the constant
//! tables that firmware checks at boot.
//!
//! `no_std`, no `alloc`, no dependencies. This crate is the one source of truth for these
//! files and holds their unit tests; the generator embeds them (`include_str!`, table
//! `generator::crate_out::CORE_SOURCES`) and writes a copy into every controller crate it
//! emits (`generator GRID --crate DIR`, and the checked-in `generated/`).
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

// Negative controls for `.ci/nostd-check.sh` only (see `Cargo.toml`); never enable.
#[cfg(feature = "negative-control-alloc")]
extern crate alloc;
#[cfg(feature = "negative-control-std")]
extern crate std;

pub mod cap_reached;
pub mod estimator;
pub mod explicit;
pub mod fast;
pub mod integrity;
pub mod mpc;
pub mod qp;

pub use qp::{ActiveConstraint, QpData, Real, Settings, SolveInfo, Status, Workspace, solve};
