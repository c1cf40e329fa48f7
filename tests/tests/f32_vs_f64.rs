//! The `f32` controller (the Cortex-M4F's native precision) against the `f64` one on the
//! same inputs.
//!
//! # Documented f32 accuracy
//!
//! Two regimes, with bounds computed from the shipped constants:
//!
//! * **Soft angle constraint inactive** (small-signal closed loop): the f32 controller gets
//!   the measurement rounded to f32 (relative ε₃₂ = 2⁻²³) and solves a QP whose input block
//!   H_UU has condition number κ ≈ 4 (H is block diagonal: inputs | slack). The command
//!   error is bounded by 4 · ε₃₂ · (‖K_unc‖∞ · ‖x̃‖∞ + 2.9 pu · κ): the unconstrained gain
//!   applied to the rounding of the state, plus the QP's own rounding relative to the input
//!   range, with a factor 4 for the accumulation in the length-NZ dot products. Measured:
//!   ≈ 3e-6 pu.
//! * **Soft angle constraint active**: the exact penalty makes the multipliers large — at the
//!   slack, stationarity reads λ_s + Σλ_rows = ρ (ρ ≈ 4.7e4 for the shipped grid), so the
//!   slack bound and the soft rows each carry up to ρ. f32 rounding of those terms leaves a
//!   stationarity residual of about ε₃₂ · ρ each, which H⁻¹ (norm 1/λ_min(H), λ_min = 2r̄ =
//!   0.2) maps into z: |u₃₂ − u₆₄| ≤ 2 · ε₃₂ · ρ / λ_min(H) ≈ 5.6e-2 pu (≈ 2 % of the range).
//!   That is the worst case; with the slack's quadratic weight γ = ρ (so that the slack's
//!   transformed cost ρ/√(2γ) stays of order √ρ instead of √(500ρ)) the measured error is
//!   ≈ 5e-5 pu at random states with the angle bound active.

#![cfg(test)]

mod common_gen;

use common_gen::{Rng, dmatrix};
use generated::controller_f32 as c32;
use generated::controller_f64 as c64;
use generated::mpc::Status;

/// Smallest eigenvalue and condition number of the input block H_UU of H (N·NU × N·NU),
/// from the compiled Hessian. H is block diagonal between the inputs and the slack, and the
/// slack block (2γ) is scaled on its own, so the input block is what governs the inputs.
fn eig_h() -> (f64, f64) {
    let n_inputs = c64::N_HORIZON * c64::NU;
    let full = dmatrix(&c64::HESSIAN);
    for i in 0..c64::NZ {
        for j in 0..c64::NZ {
            if (i < n_inputs) != (j < n_inputs) {
                assert_eq!(full[(i, j)], 0.0, "H is block diagonal (inputs | slack)");
            }
        }
    }
    let h = full.view((0, 0), (n_inputs, n_inputs)).into_owned();
    let eig = h.symmetric_eigen().eigenvalues;
    let (lo, hi) = eig.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), e| {
        (lo.min(*e), hi.max(*e))
    });
    assert!(lo > 0.0, "H is positive definite");
    (lo, hi / lo)
}

/// Small-signal bound: 4 · ε₃₂ · (‖K_unc‖∞ · ‖x̃‖∞ + 2.9 pu · cond(H_UU)).
fn small_signal_bound(cond_h: f64, state_inf: f64) -> f64 {
    let gain_inf = c64::GAIN_UNCONSTRAINED
        .iter()
        .map(|row| row.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    4.0 * f64::from(f32::EPSILON) * (gain_inf * state_inf + 2.9 * cond_h)
}

/// Constrained bound: 2 · ε₃₂ · ρ / λ_min(H).
fn constrained_bound(rho: f64, lambda_min: f64) -> f64 {
    2.0 * f64::from(f32::EPSILON) * rho / lambda_min
}

struct Compare {
    worst: f64,
    samples: usize,
    worst_rel_to_range: f64,
}

impl Compare {
    fn one(
        &mut self,
        meas: &[f64; c64::NX],
        c64s: &mut c64::Controller,
        c32s: &mut c32::Controller,
    ) -> [f64; c64::NU] {
        let out64 = c64::step(c64s, meas, 0.0, true);
        let m32 = meas.map(|x| x as f32);
        let out32 = c32::step(c32s, &m32, 0.0, true);
        assert_eq!(out64.status, Status::Solved, "f64 solves");
        assert_eq!(out32.status, Status::Solved, "f32 solves");
        for i in 0..c64::NU {
            let d = (f64::from(out32.command[i]) - out64.command[i]).abs();
            self.worst = self.worst.max(d);
        }
        self.samples += 1;
        self.worst_rel_to_range = self.worst / 2.9;
        out64.command
    }
}

#[test]
fn f32_command_tracks_f64_within_the_documented_bound() {
    let (lambda_min, cond) = eig_h();
    // ρ, the exact-penalty weight of the (single) soft family: f₀ on the slack.
    let rho = c64::LINEAR_TERM_CONSTANT[c64::N_HORIZON * c64::NU];
    assert_eq!(c64::N_SLACK, 1);
    // The closed loops start from 0.1 and 0.5 rad: ‖x̃‖∞ ≤ 0.5 rad (speeds stay smaller).
    let (b_small, b_constrained) = (
        small_signal_bound(cond, 0.5),
        constrained_bound(rho, lambda_min),
    );
    // The figures quoted in the module documentation.
    assert!((cond - 4.0).abs() < 0.5, "cond(H_UU) = {cond:e}");
    assert!(
        (b_constrained - 5.6e-2).abs() < 0.2e-2,
        "constrained bound {b_constrained:e}"
    );
    let mut cmp = Compare {
        worst: 0.0,
        samples: 0,
        worst_rel_to_range: 0.0,
    };
    let a = dmatrix(&c64::A_DISCRETE);
    let b = dmatrix(&c64::B_DISCRETE);
    // Closed loop of the discrete linear model, driven by the f64 commands, from a 0.1 rad
    // and a 0.5 rad angle perturbation of machine 1 (both controllers warm-started).
    for theta in [0.1, 0.5] {
        let mut x = nalgebra::DVector::<f64>::zeros(c64::NX);
        x[0] = theta;
        let (mut k64, mut k32) = (c64::Controller::new(), c32::Controller::new());
        for _ in 0..150 {
            let meas: [f64; c64::NX] = std::array::from_fn(|i| c64::X_SS[i] + x[i]);
            let u = cmp.one(&meas, &mut k64, &mut k32);
            let du = nalgebra::DVector::from_fn(c64::NU, |i, _| u[i] - c64::U_SS[i]);
            x = &a * &x + &b * du;
        }
    }
    let closed_loop = cmp.worst;
    // Random states across the sampled region (fresh controllers).
    let mut rng = Rng(32);
    for _ in 0..1000 {
        let meas: [f64; c64::NX] = std::array::from_fn(|i| {
            // The sampled region: angles ±1 rad (= δ_max), speeds ±1 rad/s.
            c64::X_SS[i] + rng.sym()
        });
        cmp.one(
            &meas,
            &mut c64::Controller::new(),
            &mut c32::Controller::new(),
        );
    }
    eprintln!(
        "f32 vs f64: {} samples, max |u32 − u64| = {:.2e} pu ({:.2e} of the 2.9 pu range; bound {b_constrained:.2e}); \
         closed loop from 0.1 and 0.5 rad: {closed_loop:.2e} pu (bound {b_small:.2e}); \
         cond(H) = {cond:.3e}, λ_min(H) = {lambda_min:.3e}, ρ = {rho:.4e}",
        cmp.samples, cmp.worst, cmp.worst_rel_to_range
    );
    assert!(
        closed_loop <= b_small,
        "closed loop: {closed_loop:e} > {b_small:e}"
    );
    assert!(
        cmp.worst <= b_constrained,
        "max |u32 − u64| = {:e} > {b_constrained:e}",
        cmp.worst
    );
}
