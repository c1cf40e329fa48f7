//! Link-time proof that no panic is reachable from `generated`'s `step` and `estimate` (f64
//! and f32).
//!
//! A `#![no_std]`, `#![no_main]` x86_64-linux binary against the C runtime only. Its panic
//! handler calls `generated_controller_has_a_reachable_panic`, which is defined nowhere:
//! if the optimiser cannot remove every panic path from the code `main` calls, the link
//! fails with "undefined symbol: generated_controller_has_a_reachable_panic".
//! The inputs go through `black_box`, so nothing is constant-folded away. Built with
//! `panic = "abort"`, `lto = "fat"`, `codegen-units = 1` (`tests/nostd/Cargo.toml`).
//!
//! It prints nothing. Exit code 0 when every command is finite and inside
//! `[U_MIN, U_MAX]`, lost / NaN samples are classified as such and fresh samples are
//! solved; otherwise a bit mask (f64 in bits 0-3, f32 in bits 4-7, a non-finite estimate in
//! bit 8 (f64) or 9 (f32)).
#![no_std]
#![no_main]

use core::hint::black_box;

use generated::mpc::{SampleStatus, Status};

// The host C runtime (`_start`, `__libc_start_main`, `memcpy`, `memset`).
#[link(name = "c")]
unsafe extern "C" {}

unsafe extern "C" {
    /// Deliberately defined nowhere.
    fn generated_controller_has_a_reachable_panic() -> !;
}

#[panic_handler]
fn on_panic(_: &core::panic::PanicInfo) -> ! {
    // SAFETY: never runs; any reachable call to it fails the link.
    unsafe { generated_controller_has_a_reachable_panic() }
}

/// Runs one controller through fresh, lost, NaN, stale, negative-age and out-of-order
/// samples; returns a failure bit mask (bit 0: a bad command, bit 1: lost not `Lost`,
/// bit 2: NaN not `Invalid`, bit 3: no fresh sample gave `Status::Solved`).
macro_rules! exercise {
    ($m:ident, $seed:expr) => {{
        use generated::$m as c;
        let seed = $seed as c::Real;
        let mut ctrl = c::Controller::new();
        let mut fails = 0i32;
        let mut solved = false;
        let bad = |out: &generated::mpc::Output<c::Real, { c::NU }>| -> i32 {
            let out = black_box(out);
            let mut b = 0;
            for ((u, lo), hi) in out.command.iter().zip(c::U_MIN.iter()).zip(c::U_MAX.iter()) {
                if !(u.is_finite() && *u >= *lo && *u <= *hi) {
                    b = 1;
                }
            }
            b
        };
        for k in 0..12u8 {
            let mut x = c::X_SS;
            for (i, v) in x.iter_mut().enumerate() {
                *v += seed * (0.01 * (k as c::Real) - 0.003 * (i as c::Real));
            }
            let age = black_box(0.007 * (k % 4) as c::Real);
            let arrived = black_box(k % 5 != 3);
            let out = c::step(&mut ctrl, black_box(&x), age, arrived);
            fails |= bad(&out);
            solved |= out.status == Status::Solved;
        }
        // Lost sample.
        let out = c::step(
            &mut ctrl,
            black_box(&c::X_SS),
            black_box(0.0),
            black_box(false),
        );
        fails |= bad(&out);
        if out.sample != SampleStatus::Lost {
            fails |= 2;
        }
        // NaN in the measurement, and a NaN age.
        let mut x = c::X_SS;
        x[1] = black_box(c::Real::NAN);
        let out = c::step(&mut ctrl, black_box(&x), black_box(0.0), black_box(true));
        fails |= bad(&out);
        if out.sample != SampleStatus::Invalid {
            fails |= 4;
        }
        let out = c::step(
            &mut ctrl,
            black_box(&c::X_SS),
            black_box(c::Real::NAN),
            black_box(true),
        );
        fails |= bad(&out);
        // Stale, negative age, infinite value, then out of order.
        let out = c::step(
            &mut ctrl,
            black_box(&c::X_SS),
            black_box(1.0e9),
            black_box(true),
        );
        fails |= bad(&out);
        let out = c::step(
            &mut ctrl,
            black_box(&c::X_SS),
            black_box(-0.01),
            black_box(true),
        );
        fails |= bad(&out);
        x = c::X_SS;
        x[0] = black_box(c::Real::INFINITY);
        let out = c::step(&mut ctrl, black_box(&x), black_box(0.0), black_box(true));
        fails |= bad(&out);
        let out = c::step(
            &mut ctrl,
            black_box(&c::X_SS),
            black_box(0.0),
            black_box(true),
        );
        fails |= bad(&out);
        let out = c::step(
            &mut ctrl,
            black_box(&c::X_SS),
            black_box(0.05),
            black_box(true),
        );
        fails |= bad(&out);
        // Many lost samples in a row (fallback to u_ss), then recovery.
        for _ in 0..8 {
            let out = c::step(
                &mut ctrl,
                black_box(&c::X_SS),
                black_box(0.0),
                black_box(false),
            );
            fails |= bad(&out);
        }
        let out = c::step(
            &mut ctrl,
            black_box(&c::X_SS),
            black_box(0.0),
            black_box(true),
        );
        fails |= bad(&out);
        if !solved {
            fails |= 8;
        }
        // The boot integrity check (the CRC-32 of every table) links panic-free as well.
        if !c::constants_intact() {
            fails |= 16;
        }
        fails
    }};
}

/// Runs one estimator through frames of every kind (plausible or not, unknown PMUs, NaN,
/// off-grid and stale time stamps, varying counts per call); returns 1 if an estimate or its
/// age is ever non-finite.
macro_rules! exercise_estimator {
    ($m:ident, $seed:expr) => {{
        use generated::estimator::Frame;
        use generated::$m as c;
        let s = $seed as c::Real;
        let mut est = c::Estimator::new();
        let mut fails = 0i32;
        let dt = c::DT_US as u64;
        for k in 0..24u64 {
            let mut frames = [Frame {
                pmu: 0,
                time_us: 0,
                v_pu: [0.0; 2],
                i_pu: [0.0; 2],
                frequency_hz: 0.0,
                rocof_hz_s: 0.0,
            }; 8];
            for (p, f) in frames.iter_mut().enumerate() {
                *f = Frame {
                    pmu: black_box(p + (k as usize % 3)),
                    time_us: black_box(k.saturating_sub(p as u64 % 3) * dt + u64::from(k % 7 == 3)),
                    v_pu: black_box([s * 0.9, s * 0.1 * (p as c::Real)]),
                    i_pu: black_box([s * 0.5, if k == 5 { c::Real::NAN } else { -s * 0.2 }]),
                    frequency_hz: black_box(c::NOMINAL_FREQUENCY_HZ + 0.01 * s),
                    rocof_hz_s: black_box(0.0),
                };
            }
            let n = black_box((k as usize) % 9);
            let slice = frames.get(..n).unwrap_or(&frames);
            let out = c::estimate(&mut est, black_box(k * dt), slice, black_box(&c::U_SS));
            let out = black_box(out);
            if !(out.x.iter().all(|v| v.is_finite()) && out.age_s.is_finite()) {
                fails = 1;
            }
        }
        fails
    }};
}

/// C entry point (called by the C runtime's `_start`).
#[unsafe(no_mangle)]
pub extern "C" fn main(argc: i32, _argv: *const *const u8) -> i32 {
    let seed = black_box(argc);
    let f64_fails = exercise!(controller_f64, seed);
    let f32_fails = exercise!(controller_f32, seed);
    let est_fails = exercise_estimator!(controller_f64, seed)
        | (exercise_estimator!(controller_f32, seed) << 1);
    f64_fails | (f32_fails << 4) | (est_fails << 8)
}
