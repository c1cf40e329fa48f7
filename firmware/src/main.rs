//! The generated MPC controller as Cortex-M4F firmware (`thumbv7em-none-eabihf`), for
//! QEMU's `mps2-an386` board.
//!
//! Boots, replays the recorded closed-loop input sequence (`data/sequence.rs`, written by
//! `cargo run -p runtime --release -- record --out firmware/data`) sample by sample
//! through the shipped controller kept in `.bss`, and prints every output over
//! semihosting in exactly the format of `data/expected_f32.txt` (feature `f64`:
//! `expected_f64.txt`):
//!
//! ```text
//! k cmd0 cmd1 cmd2 cmd3 status sample qp_status iterations
//! ```
//!
//! Every `step` is bracketed by the marker functions [`fw_step_begin`] and
//! [`fw_step_end`], whose addresses the `insncount` QEMU plugin takes as its start and
//! stop markers (one bracket without a step is run first, to measure the markers' own
//! cost). At the end it prints, on lines starting with `fw:`, the stack high-water mark
//! (cortex-m-rt's `paint-stack` paints the stack with 0xCCCCCCCC at reset) and the
//! controller's size, and exits QEMU with status 0. A panic or a HardFault prints a
//! `fw: PANIC`/`fw: HARDFAULT` line and exits with status 1.
#![no_std]
#![no_main]

use core::fmt::Write;
use core::hint::black_box;
use core::ptr::{addr_of, addr_of_mut};

use cortex_m_rt::{ExceptionFrame, entry, exception};
use cortex_m_semihosting::{debug, hio};

#[cfg(not(any(feature = "f64", feature = "explicit")))]
use generated::controller_f32 as ctrl;
#[cfg(feature = "f64")]
use generated::controller_f64 as ctrl;
// Feature `explicit`: the explicit-law fixture (tests/fixtures/explicit_n1, f32), whose
// emitted module refers to `crate::{estimator, explicit, fast, integrity, mpc, qp}`.
#[cfg(feature = "explicit")]
use generated::{estimator, explicit, fast, integrity, mpc, qp};
#[cfg(feature = "explicit")]
#[path = "../../tests/fixtures/explicit_n1/controller_f32.rs"]
#[rustfmt::skip]
#[allow(dead_code, clippy::approx_constant)]
mod ctrl;

#[allow(dead_code)]
mod data {
    include!("../data/sequence.rs");
}

#[cfg(feature = "estimator")]
#[allow(dead_code)]
mod pmu_data {
    include!("../data/pmu_sequence.rs");
}

/// The estimator state (feature `estimator`): in `.bss`, owned by the replay only.
#[cfg(feature = "estimator")]
static mut ESTIMATOR: ctrl::Estimator = ctrl::Estimator::new();

/// Most frames one estimator call of the recorded sequence receives (it has at most 7).
#[cfg(feature = "estimator")]
const MAX_FRAMES_PER_CALL: usize = 16;

/// Feature `estimator`: replay the recorded PMU frames (`data/pmu_sequence.rs`) through
/// `ctrl::estimate`, each call bracketed by the markers, printing every output in the
/// format of `data/expected_pmu_f32.txt` (`k x0 … x7 age arrived status accepted rejected`).
#[cfg(feature = "estimator")]
fn replay_estimator(line: &mut Line) {
    use generated::estimator::Frame;
    // SAFETY: the only reference to ESTIMATOR, taken once.
    let est: &'static mut ctrl::Estimator = unsafe { &mut *addr_of_mut!(ESTIMATOR) };
    fw_step_end(fw_step_begin(u32::MAX));
    for (k, (now_us, first, count, u)) in pmu_data::PMU_CALLS.iter().enumerate() {
        let mut frames = [Frame::<ctrl::Real> {
            pmu: 0,
            time_us: 0,
            v_pu: [0.0; 2],
            i_pu: [0.0; 2],
            frequency_hz: 0.0,
            rocof_hz_s: 0.0,
        }; MAX_FRAMES_PER_CALL];
        let n = (*count).min(MAX_FRAMES_PER_CALL);
        for (f, (pmu, time_us, v)) in frames
            .iter_mut()
            .zip(pmu_data::PMU_FRAME_DATA.iter().skip(*first).take(n))
        {
            #[cfg(feature = "f64")]
            let v = v.map(f64::from);
            #[cfg(not(feature = "f64"))]
            let v = *v;
            *f = Frame {
                pmu: *pmu,
                time_us: *time_us,
                v_pu: [v[0], v[1]],
                i_pu: [v[2], v[3]],
                frequency_hz: v[4],
                rocof_hz_s: v[5],
            };
        }
        #[cfg(feature = "f64")]
        let u = u.map(f64::from);
        #[cfg(not(feature = "f64"))]
        let u = *u;
        let k = fw_step_begin(k as u32) as usize;
        let out = ctrl::estimate(est, *now_us, &frames[..n], &u);
        fw_step_end(out.frames[0]);
        let _ = write!(line, "{k}");
        for (j, x) in out.x.iter().chain(core::iter::once(&out.age_s)).enumerate() {
            if j == 4 {
                line.flush();
            }
            #[cfg(not(feature = "f64"))]
            let _ = write!(line, " {:08x}", x.to_bits());
            #[cfg(feature = "f64")]
            let _ = write!(line, " {:016x}", x.to_bits());
        }
        // Three writes: an f64 line is longer than the line buffer.
        line.flush();
        let rejected: u32 = out.frames.iter().skip(1).sum();
        let _ = writeln!(
            line,
            " {} {} {} {}",
            u8::from(out.arrived),
            out.status as u8,
            out.frames[0],
            rejected
        );
        line.flush();
    }
    let (used, reserved) = stack_high_water();
    let _ = writeln!(
        line,
        "fw: stack_high_water_bytes={used} stack_reserved_bytes={reserved} estimator_bytes={} calls={}",
        core::mem::size_of::<ctrl::Estimator>(),
        pmu_data::PMU_PERIODS
    );
    line.flush();
    exit(true)
}

/// The controller state: in `.bss`, owned by the control loop in `main` only.
#[cfg(feature = "cost-model")]
mod hard {
    include!("../data/hard_states.rs");
}

static mut CONTROLLER: ctrl::Controller = ctrl::Controller::new();

/// The cost-model run: one cold step per hard state (age 0, arrived), bracketed by the
/// markers, with its iterations and final working-set size printed.
#[cfg(feature = "cost-model")]
fn cost_model(controller: &mut ctrl::Controller, line: &mut Line) {
    for (k, x) in hard::STATES.iter().enumerate() {
        controller.reset();
        let k = fw_step_begin(k as u32) as usize;
        let out = ctrl::step(controller, x, 0.0, true);
        fw_step_end(out.iterations);
        let _ = writeln!(
            line,
            "fw: cost {k} iterations={} working_set={} seeded={} status={}",
            out.iterations,
            controller.working_set_len(),
            controller.seeded_len(),
            out.status as u8
        );
        line.flush();
    }
}

/// Written (volatile) by the markers, so that they have side effects and different bodies
/// (identical bodies could be merged by the linker; side-effect-free calls removed).
static mut MARKER: u32 = 0;

/// Start marker of one counted region (its first instruction is the plugin's `start=`).
#[unsafe(no_mangle)]
#[inline(never)]
pub extern "C" fn fw_step_begin(k: u32) -> u32 {
    // SAFETY: a plain volatile store to a word only the markers touch.
    unsafe { core::ptr::write_volatile(addr_of_mut!(MARKER), k) };
    black_box(k)
}

/// Stop marker of one counted region (its first instruction is the plugin's `stop=`).
#[unsafe(no_mangle)]
#[inline(never)]
pub extern "C" fn fw_step_end(iterations: u32) {
    // SAFETY: as in `fw_step_begin`.
    unsafe { core::ptr::write_volatile(addr_of_mut!(MARKER), !iterations) };
}

/// The shadow solver workspace of the `profile-qp` build.
#[cfg(feature = "profile-qp")]
static mut SHADOW: generated::qp::Workspace<ctrl::Real, { ctrl::NZ }, { ctrl::NC }> =
    generated::qp::Workspace::new();

/// `profile-qp`: the QP of this sample solved again, bracketed by the markers, on a shadow
/// workspace that follows the controller's warm start; prints the working-set sizes.
/// It runs `mpc::solve_qp` at p = x̃ (c = 0), exactly the QP part of `mpc::step`: the
/// fast path, else f = F p + f₀, w = S p + w₀ and `qp::solve`.
#[cfg(feature = "profile-qp")]
fn profile_qp(
    k: usize,
    controller: &ctrl::Controller,
    out: &generated::mpc::Output<ctrl::Real, { ctrl::NU }>,
    line: &mut Line,
) {
    // SAFETY: the only reference to SHADOW, used from main only.
    let ws = unsafe { &mut *addr_of_mut!(SHADOW) };
    let d = &ctrl::DATA;
    let optimal = out.status.is_optimal() || out.status == generated::mpc::Status::IterationLimit;
    let (Some(p), true) = (controller.estimate(), optimal) else {
        ws.reset();
        return;
    };
    let warm = (0..ctrl::NZ)
        .take_while(|j| ws.active(*j).is_some())
        .count();
    let k = fw_step_begin(k as u32) as usize;
    let info = generated::mpc::solve_qp(d, ws, p);
    fw_step_end(info.iterations);
    let after = (0..ctrl::NZ)
        .take_while(|j| ws.active(*j).is_some())
        .count();
    let _ = writeln!(
        line,
        "fw: qp {k} iterations={} warm_set={warm} final_set={after} same={}",
        info.iterations,
        info.iterations == out.iterations
    );
    line.flush();
}

/// A fixed line buffer: one semihosting write per line.
struct Line {
    buf: [u8; 160],
    len: usize,
}

impl Line {
    const fn new() -> Self {
        Line {
            buf: [0; 160],
            len: 0,
        }
    }
    fn flush(&mut self) {
        if let Ok(mut out) = hio::hstdout() {
            let _ = out.write_all(&self.buf[..self.len]);
        }
        self.len = 0;
    }
}

impl Write for Line {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        let b = s.as_bytes();
        let end = self.len + b.len();
        if end > self.buf.len() {
            return Err(core::fmt::Error);
        }
        self.buf[self.len..end].copy_from_slice(b);
        self.len = end;
        Ok(())
    }
}

fn exit(ok: bool) -> ! {
    debug::exit(if ok {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    // Only reached without a semihosting host: fault (and lock up) rather than run on.
    cortex_m::asm::udf()
}

unsafe extern "C" {
    static _stack_start: u32;
    static _stack_end: u32;
}

/// Bytes of stack ever used: the painted region's words that no longer hold the paint.
fn stack_high_water() -> (usize, usize) {
    let top = addr_of!(_stack_start) as usize;
    let bottom = addr_of!(_stack_end) as usize;
    let mut p = bottom;
    while p < top {
        // SAFETY: [bottom, top) is RAM reserved for the stack; reading it is harmless.
        let w = unsafe { core::ptr::read_volatile(p as *const u32) };
        if w != cortex_m_rt::STACK_PAINT_VALUE {
            break;
        }
        p += 4;
    }
    (top - p, top - bottom)
}

#[entry]
fn main() -> ! {
    // SAFETY: the only reference to CONTROLLER, taken once; main never returns.
    let controller: &'static mut ctrl::Controller = unsafe { &mut *addr_of_mut!(CONTROLLER) };
    let mut line = Line::new();

    // Boot: the constant tables' CRC-32 against the one the generator emitted; a corrupted
    // table stops the firmware before the controller runs.
    let crc = ctrl::constants_crc32();
    let _ = writeln!(
        line,
        "fw: constants_intact={} crc={crc:08x} emitted={:08x}",
        u8::from(crc == ctrl::CONSTANTS_CRC32),
        ctrl::CONSTANTS_CRC32
    );
    line.flush();
    if crc != ctrl::CONSTANTS_CRC32 {
        exit(false)
    }

    #[cfg(feature = "estimator")]
    replay_estimator(&mut line);

    // The markers' own cost (region 0 of the insncount plugin).
    fw_step_end(fw_step_begin(u32::MAX));

    // The boot check's own cost: region 1 is one `constants_intact()`, then the run ends.
    #[cfg(feature = "integrity-cost")]
    {
        let intact = fw_step_begin(1) == 1 && ctrl::constants_intact();
        fw_step_end(u32::from(intact));
        let _ = writeln!(line, "fw: integrity_cost_run intact={}", u8::from(intact));
        line.flush();
    }

    #[cfg(feature = "cost-model")]
    cost_model(controller, &mut line);
    // The cost-model run replays its hard states only; the integrity-cost run nothing.
    let inputs: &[([f32; 8], f32, bool)] = if cfg!(any(feature = "cost-model", feature = "integrity-cost")) {
        &[]
    } else {
        &data::INPUTS
    };

    for (k, (x, age, arrived)) in inputs.iter().enumerate() {
        #[cfg(not(feature = "f64"))]
        let (x, age) = (*x, *age);
        // The fixture has d_max = 0: the recorded states are replayed as fresh samples.
        #[cfg(feature = "explicit")]
        let age = black_box(0.0 * age);
        #[cfg(feature = "f64")]
        let (x, age) = (x.map(f64::from), f64::from(*age));
        #[cfg(feature = "negative-control-panic")]
        if black_box(k) == 123 {
            panic!("planted panic at sample {}", k);
        }
        #[cfg(feature = "negative-control-hardfault")]
        if black_box(k) == 123 {
            cortex_m::asm::udf();
        }

        #[cfg(not(feature = "profile-qp"))]
        let k = fw_step_begin(k as u32) as usize;
        #[cfg(not(feature = "explicit-online"))]
        let out = ctrl::step(controller, &x, age, *arrived);
        // The same fixture's QP solved online (the explicit law's comparison).
        #[cfg(feature = "explicit-online")]
        let out = mpc::step(&ctrl::DATA, controller, &x, age, *arrived);
        #[cfg(not(feature = "profile-qp"))]
        fw_step_end(out.iterations);
        #[cfg(feature = "profile-qp")]
        profile_qp(k, controller, &out, &mut line);

        #[allow(unused_mut)]
        let mut command = out.command;
        #[cfg(feature = "negative-control-bitflip")]
        if k == 200 {
            command[1] = ctrl::Real::from_bits(command[1].to_bits() ^ 1);
        }
        let _ = write!(line, "{k}");
        for c in command {
            #[cfg(not(feature = "f64"))]
            let _ = write!(line, " {:08x}", c.to_bits());
            #[cfg(feature = "f64")]
            let _ = write!(line, " {:016x}", c.to_bits());
        }
        let _ = writeln!(
            line,
            " {} {} {} {}",
            out.status as u8, out.sample as u8, out.qp_status as u8, out.iterations
        );
        #[cfg(feature = "explicit")]
        let _ = writeln!(line, "law {}", out.law as u8);
        line.flush();
    }

    let (used, reserved) = stack_high_water();
    let _ = writeln!(
        line,
        "fw: stack_high_water_bytes={used} stack_reserved_bytes={reserved} controller_bytes={} samples={}",
        core::mem::size_of::<ctrl::Controller>(),
        data::SAMPLES
    );
    line.flush();
    exit(true)
}

#[exception]
unsafe fn HardFault(ef: &ExceptionFrame) -> ! {
    let mut line = Line::new();
    let _ = writeln!(
        line,
        "fw: HARDFAULT pc={:#010x} lr={:#010x}",
        ef.pc(),
        ef.lr()
    );
    line.flush();
    exit(false)
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    let mut line = Line::new();
    let _ = writeln!(line, "fw: PANIC {}", info.message());
    line.flush();
    exit(false)
}
