// Copied from mpc-core/src/estimator.rs by the generator; do not edit (edit that file and regenerate).
//! The embedded state estimator: PMU frames in, (θ, θ̇) and its age out, for
//! [`crate::mpc::step`].
//!
//! Hand-written, generic over the scalar type and the dimensions, `no_std`, no allocation,
//! no panic; the emitted `controller_*.rs` modules hold the numbers ([`EstimatorData`],
//! designed by the generator's `estimator.rs`) and a thin `estimate`.
//!
//! # One call (every sample period, at t_k = `now_us`)
//!
//! 1. **Check each frame that arrived** ([`check_frame`]): finite, a known PMU, a time stamp
//!    on the T grid and not in the future, plausible magnitudes (|V| ≤ `voltage_plausible_pu`,
//!    |I| ≤ `current_plausible_pu`, |f − f₀| ≤ `frequency_plausible_hz`, and for a machine
//!    PMU |E'| = |V + (Ra + jX'd) I| within `emf_tolerance` of the model's |E|). A frame whose
//!    time stamp was already processed is stale; a second frame of one PMU for one time stamp
//!    is a duplicate. Rejected frames are counted by [`FrameStatus`] and never touch the
//!    estimate.
//! 2. **Align by time stamp.** Accepted frames go into the slot of their time stamp (not of
//!    their arrival). A slot is processed once it holds a frame of every PMU, or once it
//!    holds some and is `pdc_wait_samples` old; every older slot is processed first, in time
//!    order (an empty one as a pure prediction). A slot more than NW − 1 samples old is
//!    processed to make room for a newer time stamp.
//! 3. **Kalman filter per slot** (steady-state gain from the generator, the dual DARE):
//!    predict `x̃⁻ = A x̃ + B ũ` with the input that acted over the interval before the
//!    time stamp (the caller's record), then `x̃ = x̃⁻ + K (y − C x̃⁻)` over the rows that the
//!    slot holds (missing rows have zero innovation). Machine rows: y = (arg E' − θ_ss,
//!    2π(f − f₀)), the angle innovation reduced to [−π, π], the frequency (of the terminal
//!    voltage, not of the rotor) through its row of C; converter rows (only when every
//!    converter end reported): y = (Re, Im)(V_h − M_h2 I_h − r_ss).
//! 4. **Output**: the estimate at the time stamp of the newest processed slot and its age
//!    t_k − t_stamp, exactly the (state, age) pair that `mpc::step` compensates. `arrived` is
//!    `true` when a slot holding at least one accepted frame was processed in this call.

use crate::qp::Real;

/// The constants of one estimator (see the emitted module for their values).
///
/// NX = 2·NG states, NU = 2·NH inputs, NPMU PMUs, NY = 2·NPMU measurement rows.
#[derive(Clone, Copy, Debug)]
pub struct EstimatorData<
    'a,
    T,
    const NX: usize,
    const NU: usize,
    const NG: usize,
    const NH: usize,
    const NPMU: usize,
    const NY: usize,
> {
    /// T, µs: the sample time, and the grid of valid time stamps.
    pub dt_us: u32,
    /// Samples a time stamp waits for its missing frames.
    pub pdc_wait_samples: u32,
    /// x_ss (NX): rad, rad/s.
    pub x_ss: &'a [T; NX],
    /// u_ss (NU): pu.
    pub u_ss: &'a [T; NU],
    /// A (NX × NX): the controller's discrete model.
    pub a: &'a [[T; NX]; NX],
    /// B (NX × NU).
    pub b: &'a [[T; NU]; NX],
    /// C (NY × NX): two rows per PMU.
    pub c: &'a [[T; NX]; NY],
    /// K (NX × NY): the steady-state Kalman gain.
    pub gain: &'a [[T; NY]; NX],
    /// What each PMU watches: g < NG for machine g, NG + m for converter end m.
    pub pmu_target: &'a [usize; NPMU],
    /// Ra per machine, pu on the system base.
    pub machine_r_pu: &'a [T; NG],
    /// X'd per machine, pu on the system base.
    pub machine_x_pu: &'a [T; NG],
    /// |E| per machine, pu.
    pub emf_pu: &'a [T; NG],
    /// Re M_h2 (NH × NH), pu.
    pub mh2_re: &'a [[T; NH]; NH],
    /// Im M_h2 (NH × NH), pu.
    pub mh2_im: &'a [[T; NH]; NH],
    /// Re r_ss = Re(M_h1 V_g,ss) (NH), pu.
    pub r_ss_re: &'a [T; NH],
    /// Im r_ss (NH), pu.
    pub r_ss_im: &'a [T; NH],
    /// f₀, Hz.
    pub nominal_frequency_hz: T,
    /// Largest relative deviation of |E'| from |E|.
    pub emf_tolerance: T,
    /// Largest plausible |V|, pu.
    pub voltage_plausible_pu: T,
    /// Largest plausible |I|, pu.
    pub current_plausible_pu: T,
    /// Largest plausible |f − f₀|, Hz.
    pub frequency_plausible_hz: T,
}

/// One PMU data frame (IEEE C37.118-style: positive-sequence phasors, frequency, ROCOF,
/// GPS time stamp), already decoded to per unit on the system base.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame<T> {
    /// The PMU's index in the design (0 … NPMU−1).
    pub pmu: usize,
    /// GPS time stamp of the measurement, µs.
    pub time_us: u64,
    /// Positive-sequence voltage phasor (Re, Im), pu, in the synchronous frame.
    pub v_pu: [T; 2],
    /// Current phasor (Re, Im), pu on the system base: out of the machine into the
    /// network, or the converter's injection.
    pub i_pu: [T; 2],
    /// Frequency, Hz.
    pub frequency_hz: T,
    /// ROCOF, Hz/s (checked for finiteness; not used by the filter).
    pub rocof_hz_s: T,
}

/// What happened to one frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameStatus {
    /// Stored for its time stamp.
    Accepted,
    /// A non-finite value.
    NonFinite,
    /// A magnitude outside the plausible range (|V|, |I|, |f − f₀| or |E'|).
    Implausible,
    /// Its time stamp was already processed (or is older than the buffer).
    Stale,
    /// A second frame of the same PMU for the same time stamp.
    Duplicate,
    /// Its time stamp is later than the present time.
    FutureTimeStamp,
    /// Its time stamp is not a multiple of T.
    OffGrid,
    /// No PMU with this index in the design.
    UnknownPmu,
}

/// Number of [`FrameStatus`] values (the length of [`EstimatorOutput::frames`]).
pub const N_FRAME_STATUS: usize = 8;

impl FrameStatus {
    /// Index into [`EstimatorOutput::frames`].
    pub const fn index(self) -> usize {
        match self {
            FrameStatus::Accepted => 0,
            FrameStatus::NonFinite => 1,
            FrameStatus::Implausible => 2,
            FrameStatus::Stale => 3,
            FrameStatus::Duplicate => 4,
            FrameStatus::FutureTimeStamp => 5,
            FrameStatus::OffGrid => 6,
            FrameStatus::UnknownPmu => 7,
        }
    }
}

/// The estimate's state after a call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EstimateStatus {
    /// No estimate yet.
    NoEstimate,
    /// The newest processed slot held a frame of every PMU.
    Complete,
    /// The newest processed slot held some of the PMUs' frames.
    Partial,
    /// The newest processed slot held no frame: the estimate is the model's prediction.
    Predicted,
    /// Nothing was processed in this call: the previous estimate, older by one period.
    Unchanged,
}

/// What [`estimate`] returns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimatorOutput<T, const NX: usize> {
    /// x = x_ss + x̃ at `time_us`: θ rad (frame of x_ss), θ̇ rad/s.
    pub x: [T; NX],
    /// Time stamp of the estimate, µs.
    pub time_us: u64,
    /// Its age at the call, s (what `mpc::step` takes).
    pub age_s: T,
    /// `true` if this call processed a slot holding at least one accepted frame.
    pub arrived: bool,
    /// The estimate's state.
    pub status: EstimateStatus,
    /// Frames of this call by [`FrameStatus::index`].
    pub frames: [u32; N_FRAME_STATUS],
}

/// One time stamp's frames: (Re V, Im V, Re I, Im I, f) per PMU.
#[derive(Clone, Copy, Debug)]
struct Slot<T, const NPMU: usize> {
    stamp: u64,
    present: [bool; NPMU],
    values: [[T; 5]; NPMU],
}

/// The estimator's state (owned by the firmware; `const fn new`).
#[derive(Clone, Debug)]
pub struct Estimator<T, const NX: usize, const NU: usize, const NPMU: usize, const NW: usize> {
    x_dev: [T; NX],
    initialised: bool,
    started: bool,
    /// The newest processed time stamp, in samples.
    last: u64,
    slots: [Slot<T, NPMU>; NW],
    /// ũ of interval j (acting over [t_j, t_{j+1})) at `j mod NW`, with j in `input_stamp`.
    inputs: [[T; NU]; NW],
    input_stamp: [u64; NW],
    have_input: [bool; NW],
}

impl<T: Real, const NX: usize, const NU: usize, const NPMU: usize, const NW: usize> Default
    for Estimator<T, NX, NU, NPMU, NW>
{
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Real, const NX: usize, const NU: usize, const NPMU: usize, const NW: usize>
    Estimator<T, NX, NU, NPMU, NW>
{
    /// An estimator that has seen nothing.
    pub const fn new() -> Self {
        Self {
            x_dev: [T::ZERO; NX],
            initialised: false,
            started: false,
            last: 0,
            slots: [Slot {
                stamp: u64::MAX,
                present: [false; NPMU],
                values: [[T::ZERO; 5]; NPMU],
            }; NW],
            inputs: [[T::ZERO; NU]; NW],
            input_stamp: [u64::MAX; NW],
            have_input: [false; NW],
        }
    }

    /// Forget everything.
    pub fn reset(&mut self) {
        *self = Self::new();
    }

    /// The deviation estimate x̃ at the newest processed time stamp, if any.
    pub fn deviation(&self) -> Option<&[T; NX]> {
        if self.initialised {
            Some(&self.x_dev)
        } else {
            None
        }
    }
}

const PI: f64 = core::f64::consts::PI;

/// d reduced by whole turns into [−π, π].
pub fn wrap_angle<T: Real>(d: T) -> T {
    let pi = T::from_f64(PI);
    let two_pi = T::from_f64(2.0 * PI);
    let n = T::from_usize(((d.abs() + pi) / two_pi).to_usize());
    if d < T::ZERO {
        d + n * two_pi
    } else {
        d - n * two_pi
    }
}

/// (sin x, cos x), to the scalar's precision for |x| ≤ 10⁴ (Cody–Waite reduction by π/2,
/// Taylor series to degree 17/18 on [−π/4, π/4]); no `libm`.
pub fn sin_cos<T: Real>(x: T) -> (T, T) {
    let ax = x.abs();
    let pio2_hi = T::from_f64(core::f64::consts::FRAC_PI_2);
    let pio2_lo = T::from_f64(6.123_233_995_736_766e-17);
    let n = ((ax + T::from_f64(PI / 4.0)) / T::from_f64(PI / 2.0)).to_usize();
    let nf = T::from_usize(n);
    let r = (ax - nf * pio2_hi) - nf * pio2_lo;
    let r2 = r * r;
    // sin r = r (1 − r²/3! + r⁴/5! − …), cos r = 1 − r²/2! + …
    let mut s = T::ZERO;
    let mut c = T::ZERO;
    let mut k = 9usize;
    while k > 0 {
        // Horner with the coefficient ratios: term_k = (−1)^k r^{2k} / (2k+1)! (sin), /(2k)! (cos).
        let ks = T::from_usize((2 * k) * (2 * k + 1));
        let kc = T::from_usize((2 * k - 1) * (2 * k));
        s = T::ONE - r2 / ks * s;
        c = T::ONE - r2 / kc * c;
        k -= 1;
    }
    let sr = r * s;
    let cr = c;
    let (sin_ax, cos_ax) = match n % 4 {
        0 => (sr, cr),
        1 => (cr, -sr),
        2 => (-sr, -cr),
        _ => (-cr, sr),
    };
    if x < T::ZERO {
        (-sin_ax, cos_ax)
    } else {
        (sin_ax, cos_ax)
    }
}

/// atan2(y, x) in (−π, π], to the scalar's precision (a rational first guess refined by
/// three Newton steps on the rotation residual); 0 for (0, 0).
pub fn atan2<T: Real>(y: T, x: T) -> T {
    if x == T::ZERO && y == T::ZERO {
        return T::ZERO;
    }
    let pi = T::from_f64(PI);
    let half_pi = T::from_f64(PI / 2.0);
    let k = T::from_f64(0.28);
    let mut th = if y.abs() <= x.abs() {
        let t = y / x;
        let base = t / (T::ONE + k * t * t);
        if x > T::ZERO {
            base
        } else if y >= T::ZERO {
            base + pi
        } else {
            base - pi
        }
    } else {
        let t = x / y;
        let base = t / (T::ONE + k * t * t);
        if y > T::ZERO {
            half_pi - base
        } else {
            -half_pi - base
        }
    };
    for _ in 0..3 {
        let (s, c) = sin_cos(th);
        let num = y * c - x * s;
        let den = x * c + y * s;
        if den > T::ZERO {
            th += num / den;
        }
    }
    th
}

/// E' = V + (Ra + jX'd)·I: (Re, Im), pu.
pub fn internal_emf<T: Real>(v: [T; 2], i: [T; 2], r_pu: T, x_pu: T) -> [T; 2] {
    [
        v[0] + r_pu * i[0] - x_pu * i[1],
        v[1] + r_pu * i[1] + x_pu * i[0],
    ]
}

fn all_finite<T: Real>(f: &Frame<T>) -> bool {
    f.v_pu.iter().chain(f.i_pu.iter()).all(|v| v.is_finite())
        && f.frequency_hz.is_finite()
        && f.rocof_hz_s.is_finite()
}

/// The checks of one frame that need no time: finiteness, PMU index, plausibility.
pub fn check_frame<
    T: Real,
    const NX: usize,
    const NU: usize,
    const NG: usize,
    const NH: usize,
    const NPMU: usize,
    const NY: usize,
>(
    data: &EstimatorData<'_, T, NX, NU, NG, NH, NPMU, NY>,
    frame: &Frame<T>,
) -> FrameStatus {
    if !all_finite(frame) {
        return FrameStatus::NonFinite;
    }
    let Some(&target) = data.pmu_target.get(frame.pmu) else {
        return FrameStatus::UnknownPmu;
    };
    let sq = |z: [T; 2]| z[0] * z[0] + z[1] * z[1];
    let vmax = data.voltage_plausible_pu;
    let imax = data.current_plausible_pu;
    if sq(frame.v_pu) > vmax * vmax
        || sq(frame.i_pu) > imax * imax
        || (frame.frequency_hz - data.nominal_frequency_hz).abs() > data.frequency_plausible_hz
    {
        return FrameStatus::Implausible;
    }
    if target < NG {
        let (Some(&r), Some(&x), Some(&e)) = (
            data.machine_r_pu.get(target),
            data.machine_x_pu.get(target),
            data.emf_pu.get(target),
        ) else {
            return FrameStatus::UnknownPmu;
        };
        let em = sq(internal_emf(frame.v_pu, frame.i_pu, r, x));
        let lo = e * (T::ONE - data.emf_tolerance);
        let hi = e * (T::ONE + data.emf_tolerance);
        if !(em >= lo * lo && em <= hi * hi) {
            return FrameStatus::Implausible;
        }
    } else if target - NG >= NH {
        return FrameStatus::UnknownPmu;
    }
    FrameStatus::Accepted
}

/// One call of the estimator at `now_us` with the frames that arrived since the last call
/// and ũ_prev + u_ss = `u_prev`, the input that acted over the last period [t_{k−1}, t_k).
pub fn estimate<
    T: Real,
    const NX: usize,
    const NU: usize,
    const NG: usize,
    const NH: usize,
    const NPMU: usize,
    const NY: usize,
    const NW: usize,
>(
    data: &EstimatorData<'_, T, NX, NU, NG, NH, NPMU, NY>,
    est: &mut Estimator<T, NX, NU, NPMU, NW>,
    now_us: u64,
    frames: &[Frame<T>],
    u_prev: &[T; NU],
) -> EstimatorOutput<T, NX> {
    let dt = u64::from(data.dt_us.max(1));
    let nw = NW as u64;
    let now = now_us / dt;
    if !est.started {
        est.started = true;
        est.last = now.saturating_sub(nw.saturating_sub(1).max(1));
    }
    // Guard against a poisoned state (cannot happen through this API; cheap).
    if !est.x_dev.iter().all(|v| v.is_finite()) {
        est.x_dev = [T::ZERO; NX];
        est.initialised = false;
    }
    // Record the input of interval now − 1.
    if now > 0 {
        let j = now - 1;
        let idx = (j % nw) as usize;
        if let (Some(slot), Some(stamp), Some(have)) = (
            est.inputs.get_mut(idx),
            est.input_stamp.get_mut(idx),
            est.have_input.get_mut(idx),
        ) {
            let mut ok = true;
            for (s, (u, uss)) in slot.iter_mut().zip(u_prev.iter().zip(data.u_ss.iter())) {
                *s = *u - *uss;
                ok &= s.is_finite();
            }
            if !ok {
                *slot = [T::ZERO; NU];
            }
            *stamp = j;
            *have = ok;
        }
    }
    let mut counts = [0u32; N_FRAME_STATUS];
    let mut any_frames = false;
    let mut newest_status = EstimateStatus::Unchanged;
    let mut processed_any = false;
    for frame in frames {
        let mut status = check_frame(data, frame);
        if status == FrameStatus::Accepted {
            if frame.time_us % dt != 0 {
                status = FrameStatus::OffGrid;
            } else {
                let stamp = frame.time_us / dt;
                if stamp > now {
                    status = FrameStatus::FutureTimeStamp;
                } else if stamp <= est.last {
                    status = FrameStatus::Stale;
                } else {
                    // Make room: process every slot that would be overwritten.
                    while stamp > est.last + nw {
                        let (st, had) = process_next(data, est);
                        newest_status = st;
                        processed_any = true;
                        any_frames |= had;
                    }
                    let idx = (stamp % nw) as usize;
                    if let Some(slot) = est.slots.get_mut(idx) {
                        if slot.stamp != stamp {
                            slot.stamp = stamp;
                            slot.present = [false; NPMU];
                        }
                        match (
                            slot.present.get_mut(frame.pmu),
                            slot.values.get_mut(frame.pmu),
                        ) {
                            (Some(p), Some(v)) => {
                                if *p {
                                    status = FrameStatus::Duplicate;
                                } else {
                                    *p = true;
                                    *v = [
                                        frame.v_pu[0],
                                        frame.v_pu[1],
                                        frame.i_pu[0],
                                        frame.i_pu[1],
                                        frame.frequency_hz,
                                    ];
                                }
                            }
                            _ => status = FrameStatus::UnknownPmu,
                        }
                    }
                }
            }
        }
        if let Some(c) = counts.get_mut(status.index()) {
            *c = c.saturating_add(1);
        }
    }
    // The newest processable time stamp: complete, or waited out.
    let wait = u64::from(data.pdc_wait_samples);
    let mut target = est.last;
    let mut s = est.last + 1;
    while s <= now {
        let idx = (s % nw) as usize;
        let (complete, any) = est
            .slots
            .get(idx)
            .filter(|sl| sl.stamp == s)
            .map(|sl| (sl.present.iter().all(|p| *p), sl.present.iter().any(|p| *p)))
            .unwrap_or((false, false));
        if complete || (any && now - s >= wait) {
            target = s;
        }
        s += 1;
    }
    while est.last < target {
        let (st, had) = process_next(data, est);
        newest_status = st;
        processed_any = true;
        any_frames |= had;
    }
    let mut x = [T::ZERO; NX];
    for ((xo, xs), xd) in x.iter_mut().zip(data.x_ss.iter()).zip(est.x_dev.iter()) {
        *xo = *xs + *xd;
    }
    let time_us = est.last.saturating_mul(dt);
    let age_us = now_us.saturating_sub(time_us);
    let age_s = T::from_usize(usize::try_from(age_us).unwrap_or(usize::MAX)) * T::from_f64(1e-6);
    let status = if !est.initialised {
        EstimateStatus::NoEstimate
    } else if processed_any {
        newest_status
    } else {
        EstimateStatus::Unchanged
    };
    EstimatorOutput {
        x,
        time_us,
        age_s,
        arrived: est.initialised && any_frames,
        status,
        frames: counts,
    }
}

/// Process the slot of time stamp `last + 1`: predict, update, clear. Returns the status and
/// whether it held any frame.
fn process_next<
    T: Real,
    const NX: usize,
    const NU: usize,
    const NG: usize,
    const NH: usize,
    const NPMU: usize,
    const NY: usize,
    const NW: usize,
>(
    data: &EstimatorData<'_, T, NX, NU, NG, NH, NPMU, NY>,
    est: &mut Estimator<T, NX, NU, NPMU, NW>,
) -> (EstimateStatus, bool) {
    let nw = NW as u64;
    let s = est.last + 1;
    est.last = s;
    let idx = (s % nw) as usize;
    let (present, values) = match est.slots.get_mut(idx) {
        Some(slot) if slot.stamp == s => {
            slot.stamp = u64::MAX;
            (slot.present, slot.values)
        }
        _ => ([false; NPMU], [[T::ZERO; 5]; NPMU]),
    };
    let n_present = present.iter().filter(|p| **p).count();
    // Predict with the input of interval s − 1.
    if est.initialised {
        let j = s - 1;
        let jdx = (j % nw) as usize;
        let mut du = [T::ZERO; NU];
        if let (Some(u), Some(&st), Some(&have)) = (
            est.inputs.get(jdx),
            est.input_stamp.get(jdx),
            est.have_input.get(jdx),
        ) && st == j
            && have
        {
            du = *u;
        }
        let mut xn = [T::ZERO; NX];
        for ((xo, arow), brow) in xn.iter_mut().zip(data.a.iter()).zip(data.b.iter()) {
            let mut acc = T::ZERO;
            for (a, x) in arow.iter().zip(est.x_dev.iter()) {
                acc += *a * *x;
            }
            for (b, u) in brow.iter().zip(du.iter()) {
                acc += *b * *u;
            }
            *xo = acc;
        }
        est.x_dev = xn;
    }
    if n_present == 0 {
        return (EstimateStatus::Predicted, false);
    }
    let two_pi = T::from_f64(2.0 * PI);
    let f0 = data.nominal_frequency_hz;
    // Converter rows need every converter end's current.
    let mut conv_current = [[T::ZERO; 2]; NH];
    let mut conv_seen = [false; NH];
    for ((&t, &p), v) in data
        .pmu_target
        .iter()
        .zip(present.iter())
        .zip(values.iter())
    {
        if p && t >= NG {
            let m = t - NG;
            if let (Some(c), Some(seen)) = (conv_current.get_mut(m), conv_seen.get_mut(m)) {
                *c = [v[2], v[3]];
                *seen = true;
            }
        }
    }
    let conv_all = conv_seen.iter().all(|s| *s);
    let mut nu = [T::ZERO; NY];
    let mut used = [false; NY];
    let initialising = !est.initialised;
    for (p, ((&t, &pres), v)) in data
        .pmu_target
        .iter()
        .zip(present.iter())
        .zip(values.iter())
        .enumerate()
    {
        if !pres {
            continue;
        }
        let (r0, r1) = (2 * p, 2 * p + 1);
        if t < NG {
            let (Some(&ra), Some(&xd)) = (data.machine_r_pu.get(t), data.machine_x_pu.get(t))
            else {
                continue;
            };
            let e = internal_emf([v[0], v[1]], [v[2], v[3]], ra, xd);
            let theta = atan2(e[1], e[0]);
            let speed = two_pi * (v[4] - f0);
            let (Some(&th_ss), Some(&w_ss)) = (data.x_ss.get(t), data.x_ss.get(NG + t)) else {
                continue;
            };
            if initialising {
                if let Some(x) = est.x_dev.get_mut(t) {
                    *x = wrap_angle(theta - th_ss);
                }
                if let Some(x) = est.x_dev.get_mut(NG + t) {
                    *x = speed - w_ss;
                }
                continue;
            }
            let Some(&xt) = est.x_dev.get(t) else {
                continue;
            };
            set(&mut nu, &mut used, r0, wrap_angle(theta - th_ss - xt));
            // The terminal frequency through its C row (d/dt arg V, not the rotor speed).
            if let Some(crow) = data.c.get(r1) {
                let mut pred = w_ss;
                for (c, x) in crow.iter().zip(est.x_dev.iter()) {
                    pred += *c * *x;
                }
                set(&mut nu, &mut used, r1, speed - pred);
            }
        } else if conv_all && !initialising {
            let m = t - NG;
            let (Some(mre), Some(mim), Some(&rre), Some(&rim)) = (
                data.mh2_re.get(m),
                data.mh2_im.get(m),
                data.r_ss_re.get(m),
                data.r_ss_im.get(m),
            ) else {
                continue;
            };
            let mut r = [v[0], v[1]];
            for ((a, b), i) in mre.iter().zip(mim.iter()).zip(conv_current.iter()) {
                r[0] -= *a * i[0] - *b * i[1];
                r[1] -= *a * i[1] + *b * i[0];
            }
            let y = [r[0] - rre, r[1] - rim];
            for (row, yr) in [r0, r1].into_iter().zip(y) {
                if let Some(crow) = data.c.get(row) {
                    let mut pred = T::ZERO;
                    for (c, x) in crow.iter().zip(est.x_dev.iter()) {
                        pred += *c * *x;
                    }
                    set(&mut nu, &mut used, row, yr - pred);
                }
            }
        }
    }
    if initialising {
        est.initialised = true;
    } else {
        let mut dx = [T::ZERO; NX];
        for (d, krow) in dx.iter_mut().zip(data.gain.iter()) {
            let mut acc = T::ZERO;
            for ((k, n), u) in krow.iter().zip(nu.iter()).zip(used.iter()) {
                if *u {
                    acc += *k * *n;
                }
            }
            *d = acc;
        }
        for (x, d) in est.x_dev.iter_mut().zip(dx.iter()) {
            *x += *d;
        }
    }
    let status = if n_present == NPMU {
        EstimateStatus::Complete
    } else {
        EstimateStatus::Partial
    };
    (status, true)
}

fn set<T: Real, const NY: usize>(nu: &mut [T; NY], used: &mut [bool; NY], row: usize, v: T) {
    if let (Some(n), Some(u)) = (nu.get_mut(row), used.get_mut(row))
        && v.is_finite()
    {
        *n = v;
        *u = true;
    }
}
