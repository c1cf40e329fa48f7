//! The `generated` controller as a Cortex-M4F staticlib (`--target thumbv7em-none-eabihf`).
//!
//! Exports `probe_step_f32` and `probe_step_f64`, each driving a controller kept in
//! `.bss` as firmware would. The panic handler calls
//! `generated_controller_has_a_reachable_panic`, defined nowhere: `nm -u` of the archive
//! lists it exactly when a panic is reachable from the exported functions.
#![no_std]

use generated::{controller_f32 as c32, controller_f64 as c64};

unsafe extern "C" {
    /// Deliberately defined nowhere.
    fn generated_controller_has_a_reachable_panic() -> !;
}

#[panic_handler]
fn on_panic(_: &core::panic::PanicInfo) -> ! {
    // SAFETY: never runs; a reachable call leaves the marker undefined in the archive.
    unsafe { generated_controller_has_a_reachable_panic() }
}

static mut CONTROLLER_F32: c32::Controller = c32::Controller::new();
static mut CONTROLLER_F64: c64::Controller = c64::Controller::new();

/// One f32 controller sample; writes the command and returns the status (`mpc::Status as u8`).
///
/// # Safety
/// Not reentrant: call from one control task only (it owns the controller in `.bss`).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn probe_step_f32(
    measurement: &[f32; c32::NX],
    age_s: f32,
    arrived: bool,
    command: &mut [f32; c32::NU],
) -> u8 {
    let ctrl = &raw mut CONTROLLER_F32;
    // SAFETY: the caller guarantees exclusive, non-reentrant access.
    let ctrl = unsafe { &mut *ctrl };
    let out = c32::step(ctrl, measurement, age_s, arrived);
    *command = out.command;
    out.status as u8
}

/// One f64 controller sample; writes the command and returns the status (`mpc::Status as u8`).
///
/// # Safety
/// Not reentrant: call from one control task only (it owns the controller in `.bss`).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn probe_step_f64(
    measurement: &[f64; c64::NX],
    age_s: f64,
    arrived: bool,
    command: &mut [f64; c64::NU],
) -> u8 {
    let ctrl = &raw mut CONTROLLER_F64;
    // SAFETY: the caller guarantees exclusive, non-reentrant access.
    let ctrl = unsafe { &mut *ctrl };
    let out = c64::step(ctrl, measurement, age_s, arrived);
    *command = out.command;
    out.status as u8
}
