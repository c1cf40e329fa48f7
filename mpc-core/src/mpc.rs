//! The embedded MPC step: delay compensation, the QP, and a safe command, always.
//!
//! Hand-written, generic over the scalar type and the dimensions; the emitted
//! `controller_*.rs` modules hold the numbers ([`ControllerData`]) and a thin `step`.
//!
//! # One sample
//!
//! 1. **Check the sample.** A sample is used only if every entry and its age are finite,
//!    the age is in `[0, MAX_AGE_FACTOR·d_max·T]` (plus half a sub-sample of rounding), and
//!    the state is plausible (|θ − θ_ss| ≤ `angle_plausible_rad` = 10⁴ rad, a range in which
//!    f32 still resolves an angle, and |θ̇| ≤ `speed_plausible_rad_s`). Otherwise it is
//!    treated as lost, and [`SampleStatus`] says why. The angle deviations are then reduced
//!    by whole relative turns ([`unwrap_angles`]): every relative angle θ̃_i − θ̃_1 into
//!    [−π, π], the machines in the majority's representation unchanged; the common mode is
//!    kept as given. A turn of one machine's angle is an exact symmetry of the network
//!    (V_g,i = |E_i| e^{jθ_i}), so each machine's angle may be passed modulo 2π relative to
//!    the others, and a grid whose machines drift together by more than π is never locked
//!    out; the common drift itself must arrive continuous (not wrapped), since a common
//!    rotation by less than a turn is not a symmetry with the converter currents in the
//!    synchronous frame.
//! 2. **Estimate the current state x̃(t_k).** With a usable sample of age τ = (d + q/S)·T
//!    (rounded to the sub-sample grid): `x(t_{k−d}) = Φ_q x̂ + Γ_q u_{k−d−1}`, then
//!    `x(t_k) = A^d x(t_{k−d}) + Σ_{j<d} A^j B u_{k−1−j}`, with the inputs u that the
//!    controller itself applied (its record). Past d_max (sample status
//!    [`SampleStatus::DelayBeyondDesign`]) the samples older than the record reaches are
//!    extrapolated with `x ← A x + B u` holding the oldest recorded input.
//!    Without a usable sample: `x(t_k) = A x(t_{k−1}) + B u_{k−1}` from the previous
//!    estimate, for at most `max_lost_samples` samples in a row.
//! 3. **Control delay c.** The QP parameter is `p = x̃(t_{k+c})`, predicted with the c
//!    commands already sent; the command computed now takes effect at t_{k+c}.
//! 4. **Solve** `min ½zᵀHz + (Fp + f₀)ᵀz s.t. z_lo ≤ z ≤ z_hi, G z ≤ w₀ + S p`: with an
//!    explicit law ([`step_with_law`], [`crate::explicit`]), its table lookup first (ũ₀ of
//!    the critical region holding p, no iteration); otherwise, or outside its regions, first
//!    the fast path ([`crate::fast`]: z = K p + k and every margin, affine in p; no
//!    iteration when nothing is violated), otherwise the solver, warm-started from the
//!    previous working set and its kept factor.
//! 5. **Command.** Solved: ũ₀ clipped to the input box. Iteration cap reached: of the
//!    solver's last iterate and the previous plan shifted, both clipped to the box with the
//!    slacks the soft rows need, the one with the lower QP objective
//!    ([`crate::cap_reached`]); it becomes the plan. Otherwise the previous plan,
//!    shifted by one sample and clipped, for up to `max_lost_samples` samples; after that,
//!    or with no state estimate at all, the steady-state input u_ss. The command is always
//!    finite and inside the box.

use crate::fast::{self, FastLaw, SetupMaps};
use crate::qp::{self, QpData, Real, Settings, Workspace};

/// The constants of one generated controller (see the emitted module for their values).
///
/// Dimensions: NX states, NU inputs, NZ decision variables (N·NU + slacks), NC rows of G,
/// NP = d_max + c + 1 entries of the delay tables and of the input record, NS sub-sample
/// steps per sample.
#[derive(Clone, Copy, Debug)]
pub struct ControllerData<
    'a,
    T,
    const NX: usize,
    const NU: usize,
    const NZ: usize,
    const NC: usize,
    const NP: usize,
    const NS: usize,
> {
    /// T, s: sample time.
    pub dt_s: T,
    /// N, samples: the horizon (the plan holds N·NU inputs, then the slacks).
    pub horizon: usize,
    /// d_max, samples.
    pub max_delay_samples: usize,
    /// c, samples: control-signal delay.
    pub control_delay_samples: usize,
    /// K: samples without a usable measurement (or with a failed QP) before u_ss.
    pub max_lost_samples: u32,
    /// x_ss, NX: rad, rad/s.
    pub x_ss: &'a [T; NX],
    /// u_ss, NU: pu.
    pub u_ss: &'a [T; NU],
    /// Lower bound of the command u, NU (pu): the box (35) itself.
    pub u_min: &'a [T; NU],
    /// Upper bound of the command u, NU (pu).
    pub u_max: &'a [T; NU],
    /// Lower input bound on ũ, NU (pu deviation).
    pub du_lower: &'a [T; NU],
    /// Upper input bound on ũ, NU (pu deviation).
    pub du_upper: &'a [T; NU],
    /// Largest accepted |θ − θ_ss| of a measurement (before the reduction by whole turns), rad.
    pub angle_plausible_rad: T,
    /// Largest plausible |θ̇|, rad/s.
    pub speed_plausible_rad_s: T,
    /// A, NX × NX.
    pub a: &'a [[T; NX]; NX],
    /// B, NX × NU.
    pub b: &'a [[T; NU]; NX],
    /// A^j, j = 0 … NP−1.
    pub a_pow: &'a [[[T; NX]; NX]; NP],
    /// A^j B, j = 0 … NP−1.
    pub a_pow_b: &'a [[[T; NU]; NX]; NP],
    /// Φ_q, q = 0 … NS−1.
    pub frac_a: &'a [[[T; NX]; NX]; NS],
    /// Γ_q, q = 0 … NS−1.
    pub frac_b: &'a [[[T; NU]; NX]; NS],
    /// F, NZ × NX.
    pub f: &'a [[T; NX]; NZ],
    /// f₀, NZ.
    pub f0: &'a [T; NZ],
    /// w₀, NC.
    pub w0: &'a [T; NC],
    /// S, NC × NX.
    pub s: &'a [[T; NX]; NC],
    /// z_lo, NZ.
    pub z_lower: &'a [T; NZ],
    /// z_hi, NZ.
    pub z_upper: &'a [T; NZ],
    /// H (NZ × NZ): the QP's Hessian, for the objective of the cap-reached candidates
    /// ([`crate::cap_reached`]).
    pub h: &'a [[T; NZ]; NZ],
    /// G (NC × NZ): the constraint rows, for the slacks of the cap-reached candidates.
    pub g: &'a [[T; NZ]; NC],
    /// The solver's constant data (R⁻¹, M = G R⁻¹, n_eq).
    pub qp: QpData<'a, T, NZ, NC>,
    /// The fast common path: the solution and margins on the base working set, affine
    /// in p (see [`crate::fast`]).
    pub fast: FastLaw<'a, T, NX, NZ, NC>,
    /// The solver's per-solve setup (v, A v, row weights) as maps of p (`fast.rs`).
    pub setup: SetupMaps<'a, T, NX, NZ, NC>,
    /// Solver settings (tolerances and the iteration cap).
    pub settings: Settings<T>,
}

/// Samples are used up to `MAX_AGE_FACTOR·d_max·T` old (beyond d_max·T as
/// [`SampleStatus::DelayBeyondDesign`]); older ones are [`SampleStatus::Stale`]. The bound
/// is the measured end of graceful degradation on the shipped grid (`runtime delay-curve`,
/// BENCHMARKS.md): up to it a constant delay still converges.
pub const MAX_AGE_FACTOR: usize = 2;

/// How the controller treated this sample's measurement.
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleStatus {
    /// Used: finite, plausible, not older than d_max.
    Fresh = 0,
    /// The caller said no sample arrived.
    Lost = 1,
    /// Older than `MAX_AGE_FACTOR·d_max·T`: not used (treated as lost).
    Stale = 2,
    /// Non-finite or implausible value or age: rejected (treated as lost).
    Invalid = 3,
    /// Older than the last sample used (out of order or duplicate): not used (treated as lost).
    OutOfOrder = 4,
    /// Used, but older than the design's d_max·T (at most `MAX_AGE_FACTOR·d_max·T`): the
    /// delay is compensated with the input record as far as it reaches (d_max + c + 1
    /// samples), and beyond it by the model holding the oldest recorded input.
    DelayBeyondDesign = 5,
}

impl SampleStatus {
    /// `true` when the measurement was used ([`SampleStatus::Fresh`] or
    /// [`SampleStatus::DelayBeyondDesign`]).
    pub const fn is_used(self) -> bool {
        matches!(self, SampleStatus::Fresh | SampleStatus::DelayBeyondDesign)
    }
}

/// What the command is, and why.
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// The QP was solved on a state from a sample used this period ([`SampleStatus::Fresh`]
    /// or [`SampleStatus::DelayBeyondDesign`]): the command is optimal.
    Solved = 0,
    /// The QP was solved on a state predicted from the last usable sample (this sample was
    /// lost, stale, invalid or out of order; see [`SampleStatus`]).
    Predicted = 1,
    /// The iteration cap was reached; the command is the first input of the better (lower
    /// QP objective) of the solver's last iterate and the previous plan shifted, both
    /// clipped to the box with the slacks the soft rows need ([`crate::cap_reached`]).
    IterationLimit = 2,
    /// The QP failed (infeasible or numerical error) or gave a non-finite result; the
    /// command is the previous plan shifted by one sample, clipped to the box.
    FallbackPlan = 3,
    /// No usable state for more than `max_lost_samples` samples (or none yet), or failures
    /// for that long: the command is the steady-state input u_ss.
    FallbackSteady = 4,
}

impl Status {
    /// `true` when the command came from a solved QP ([`Status::Solved`] or [`Status::Predicted`]).
    pub const fn is_optimal(self) -> bool {
        matches!(self, Status::Solved | Status::Predicted)
    }
}

/// The result of one [`step`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Output<T, const NU: usize> {
    /// The command u = u_ss + ũ, NU: (Re I_h…, Im I_h…) in pu. Always finite, inside the box.
    pub command: [T; NU],
    /// What the command is.
    pub status: Status,
    /// How the measurement was treated.
    pub sample: SampleStatus,
    /// The QP solver's own status (`InvalidInput` when no QP was solved).
    pub qp_status: qp::Status,
    /// Working-set changes in this solve.
    pub iterations: u32,
    /// Which law gave the command (the explicit table, or the online solver).
    pub law: LawUsed,
}

/// Which law computed the command (see `explicit.rs`).
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LawUsed {
    /// The online QP solver (an online controller, or no QP this sample).
    Online = 0,
    /// The explicit law: a table lookup, no iterations (`qp_status` is `Solved`).
    Explicit = 1,
    /// An explicit controller whose parameter lay outside every stored region (outside
    /// the design region): the online solver computed the command.
    OutsideRegion = 2,
}

/// The controller's state: the solver workspace (warm start), the state estimate, the
/// input record and the last plan. Owned by the firmware; `const fn new`, so it can be a
/// `static`.
#[derive(Clone, Debug)]
pub struct Controller<
    T,
    const NX: usize,
    const NU: usize,
    const NZ: usize,
    const NC: usize,
    const NP: usize,
> {
    workspace: Workspace<T, NZ, NC>,
    /// x̃(t_k) estimate (valid if `have_estimate`).
    estimate: [T; NX],
    have_estimate: bool,
    /// Issued command deviations ũ, newest first: `record[j]` was issued j+1 samples ago.
    record: [[T; NU]; NP],
    /// The last successful plan z.
    plan: [T; NZ],
    /// Samples since the last plan was computed (for shifting it).
    plan_age: usize,
    /// Consecutive samples without a usable measurement.
    lost_in_row: u32,
    /// Age of the last sample used, in sub-samples, aged every step (for out-of-order checks).
    last_used_age_steps: Option<usize>,
    /// Consecutive samples without an optimal command.
    failed_in_row: u32,
}

impl<T: Real, const NX: usize, const NU: usize, const NZ: usize, const NC: usize, const NP: usize>
    Default for Controller<T, NX, NU, NZ, NC, NP>
{
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Real, const NX: usize, const NU: usize, const NZ: usize, const NC: usize, const NP: usize>
    Controller<T, NX, NU, NZ, NC, NP>
{
    /// A controller that has seen nothing yet (its record holds u_ss, i.e. ũ = 0).
    pub const fn new() -> Self {
        Self {
            workspace: Workspace::new(),
            estimate: [T::ZERO; NX],
            have_estimate: false,
            record: [[T::ZERO; NU]; NP],
            plan: [T::ZERO; NZ],
            plan_age: 0,
            lost_in_row: 0,
            last_used_age_steps: None,
            failed_in_row: 0,
        }
    }

    /// Forget everything (as after power-up).
    pub fn reset(&mut self) {
        *self = Self::new();
    }

    /// The current state-deviation estimate x̃(t_k), if any.
    pub fn estimate(&self) -> Option<&[T; NX]> {
        if self.have_estimate {
            Some(&self.estimate)
        } else {
            None
        }
    }

    /// The current plan z = (ũ_0 … ũ_{N−1}, s): the last solved one, or the one chosen when
    /// the iteration cap was reached.
    pub fn plan(&self) -> &[T; NZ] {
        &self.plan
    }

    /// |W|: the size of the solver's working set after the last solve (the warm start).
    pub fn working_set_len(&self) -> usize {
        self.workspace.active_len()
    }

    /// The entries the last step's solve started from the base guess (0 when it kept the
    /// warm start, took the fast path or seeded nothing; see `qp::Workspace::seeded_len`).
    pub fn seeded_len(&self) -> usize {
        self.workspace.seeded_len()
    }

    /// Write a NaN into the solver's warm start and the plan (tests of the poisoning guard).
    #[doc(hidden)]
    pub fn poison_for_test(&mut self) {
        for v in self.plan.iter_mut() {
            *v = T::NAN;
        }
        self.workspace = Workspace::new();
        for row in self.record.iter_mut() {
            for v in row.iter_mut() {
                *v = T::NAN;
            }
        }
    }
}

fn mat_vec<T: Real, const R: usize, const C: usize>(m: &[[T; C]; R], x: &[T; C]) -> [T; R] {
    // Plain index loops (evidently in range): they compile to tighter code on thumbv7em
    // than the zipped iterators.
    let mut out = [T::ZERO; R];
    for (o, row) in out.iter_mut().zip(m.iter()) {
        let mut acc = T::ZERO;
        #[allow(clippy::needless_range_loop)]
        for j in 0..C {
            acc += row[j] * x[j];
        }
        *o = acc;
    }
    out
}

fn add_assign<T: Real, const R: usize>(x: &mut [T; R], y: &[T; R]) {
    for (a, b) in x.iter_mut().zip(y.iter()) {
        *a += *b;
    }
}

fn all_finite<T: Real>(x: &[T]) -> bool {
    x.iter().all(|v| v.is_finite())
}

/// Step 4: the QP at parameter `p`, by the fast path if W₀ is optimal there, otherwise by
/// the warm-started solver. The solution is `ws.z()`; `objective` is not computed (0) on
/// the fast path. Public so the benchmarks time exactly what [`step`] runs.
pub fn solve_qp<
    T: Real,
    const NX: usize,
    const NU: usize,
    const NZ: usize,
    const NC: usize,
    const NP: usize,
    const NS: usize,
>(
    data: &ControllerData<'_, T, NX, NU, NZ, NC, NP, NS>,
    ws: &mut Workspace<T, NZ, NC>,
    p: &[T; NX],
) -> qp::SolveInfo<T> {
    ws.forget_seed();
    let mut lam = [T::ZERO; NZ];
    // z = K p + k and the row margins once, for the fast path's test and, if it fails,
    // the base guess.
    let base = fast::BaseValues::at(&data.fast, p);
    if fast::solve_on_base_values(
        &data.fast,
        &base,
        p,
        data.z_lower,
        data.z_upper,
        data.qp.n_eq,
        &data.settings,
        &mut lam,
    ) {
        let pinned = NZ.saturating_sub(data.fast.pinned_first);
        let adopted = ws.adopt_lower_bound_solution(
            &data.qp,
            data.z_lower,
            data.z_upper,
            &base.z,
            data.fast.pinned_first,
            lam.get(..pinned).unwrap_or(&[]),
        );
        if adopted {
            return qp::SolveInfo {
                status: qp::Status::Solved,
                iterations: 0,
                objective: T::ZERO,
            };
        }
    }
    let (f, w) = qp_vectors(data, p);
    // The base solution's violated constraints as the start, unless the kept working
    // set (the last solve's) nearly agrees with them.
    let mut guess = [(0usize, false); NZ];
    let listed = fast::base_violations_of(
        &data.fast,
        &base,
        data.z_lower,
        data.z_upper,
        &data.settings,
        &mut guess,
    );
    if listed.saturating_mul(SEED_LIMIT_DEN) <= NZ.saturating_mul(SEED_LIMIT_NUM) {
        ws.seed_working_set(
            &data.qp,
            data.z_lower,
            data.z_upper,
            guess.get(..listed).unwrap_or(&[]),
            SEED_KEEP_WITHIN,
        );
    }
    let setup = data.setup.at(p);
    qp::solve_with_setup(
        &data.qp,
        &f,
        &w,
        data.z_lower,
        data.z_upper,
        &data.settings,
        &setup,
        ws,
    )
}

/// A kept working set that differs from the base guess in at most this many constraints
/// is kept (see [`qp::Workspace::seed_working_set`]): 0, keep it only when it is the guess.
pub const SEED_KEEP_WITHIN: usize = 0;

/// The base guess seeds the solve only when it lists at most
/// `SEED_LIMIT_NUM / SEED_LIMIT_DEN` (7/8) of NZ entries. A longer guess comes from a base
/// solution far from the optimum (it is cut at NZ, bounds before rows) and is a poor
/// start: on the shipped design's certificate, seeding every guess raised the iteration
/// cap from 105 to 114; with the 7/8 limit it is 104, and at N = 20 it stays 213 (see
/// `docs/design.md`, "The base guess").
pub const SEED_LIMIT_NUM: usize = 7;
/// See [`SEED_LIMIT_NUM`].
pub const SEED_LIMIT_DEN: usize = 8;

/// The QP's parameter-dependent vectors at p: f = F p + f₀ (NZ) and w = w₀ + S p (NC).
fn qp_vectors<
    T: Real,
    const NX: usize,
    const NU: usize,
    const NZ: usize,
    const NC: usize,
    const NP: usize,
    const NS: usize,
>(
    data: &ControllerData<'_, T, NX, NU, NZ, NC, NP, NS>,
    p: &[T; NX],
) -> ([T; NZ], [T; NC]) {
    let mut f = [T::ZERO; NZ];
    for ((o, row), off) in f.iter_mut().zip(data.f.iter()).zip(data.f0.iter()) {
        *o = fast::affine(row, p, *off);
    }
    let mut w = [T::ZERO; NC];
    for ((o, row), off) in w.iter_mut().zip(data.s.iter()).zip(data.w0.iter()) {
        *o = fast::affine(row, p, *off);
    }
    (f, w)
}

/// Clip ũ into the box, replacing anything non-finite by 0 (u_ss).
fn clip<T: Real, const NU: usize>(du: &mut [T; NU], lo: &[T; NU], hi: &[T; NU]) {
    for ((v, l), h) in du.iter_mut().zip(lo.iter()).zip(hi.iter()) {
        let x = if v.is_finite() { *v } else { T::ZERO };
        *v = x.max(*l).min(*h);
        if !v.is_finite() {
            *v = T::ZERO;
        }
    }
}

/// The rounded age in sub-samples, if the sample is usable (at most `max_steps`).
fn age_steps<T: Real>(age_s: T, dt_s: T, ns: usize, max_steps: usize) -> Option<usize> {
    if !(age_s.is_finite() && dt_s.is_finite()) || age_s < T::ZERO || dt_s <= T::ZERO {
        return None;
    }
    let ns_t = T::from_usize(ns);
    let steps = age_s / dt_s * ns_t + T::HALF;
    // Accept every age that rounds to at most `max_steps` sub-samples.
    let limit = T::from_usize(max_steps) + T::ONE;
    // NaN compares as unordered: rejected with everything not below the limit.
    if steps.partial_cmp(&limit) != Some(core::cmp::Ordering::Less) {
        return None;
    }
    // 0 ≤ steps < limit, a small number: `as` truncates exactly (and saturates, never panics).
    Some(steps.to_usize())
}

/// `x` rounded to the nearest integer, for |x| ≤ 2⁵² (a whole number of turns).
fn round_turns<T: Real>(x: T) -> T {
    // |x| + ½ truncated toward zero: `to_usize` is exact on this range.
    let n = T::from_usize((x.abs() + T::HALF).to_usize());
    if x < T::ZERO { T::ZERO - n } else { n }
}

/// Remove the relative turns from the angle deviations θ̃ = `dev[..ng]` (rad), in place,
/// keeping their common mode: with k_i the whole turns of θ̃_i − θ̃_1 (rounded) and s the
/// median of the k_i, every θ̃_i becomes θ̃_i − (k_i − s)·2π. Then every relative angle
/// θ̃_i − θ̃_1 is in [−π, π], and the machines in the majority representation (k_i = s) are
/// left bit for bit unchanged. Each change adds a multiple of 2π to one angle, an exact
/// symmetry of the nonlinear network (the EMF phasors |E_i| e^{jθ_i} and the converter
/// currents are unchanged), so the reduced state is the same physical state. The common
/// mode is kept as given, not wrapped: with the converter currents in the synchronous frame
/// a common rotation of all machines is not a symmetry but (nearly) a mode of the grid (the
/// unstable ±0.609 1/s pair of the shipped grid), which the controller steers back
/// continuously. Returns
/// `false` if an angle is not finite or |θ̃_i| > `range_rad` (`angle_plausible_rad`).
/// `dev` is the whole state (NX ≥ NG entries; the speeds are not touched). Cost: NG
/// divisions and NG² comparisons.
pub fn unwrap_angles<T: Real, const NX: usize>(dev: &mut [T; NX], ng: usize, range_rad: T) -> bool {
    let ng = ng.min(NX);
    let Some(angles) = dev.get_mut(..ng) else {
        return false;
    };
    if !angles.iter().all(|v| v.is_finite() && v.abs() <= range_rad) {
        return false;
    }
    let turn = T::from_f64(core::f64::consts::TAU);
    let reference = angles.first().copied().unwrap_or(T::ZERO);
    let mut turns = [T::ZERO; NX];
    for (k, v) in turns.iter_mut().zip(angles.iter()) {
        *k = round_turns((*v - reference) / turn);
    }
    let turns = turns.get(..ng).unwrap_or(&[]);
    // The median of the k_i: the first k_j with at most NG/2 of the k_i on either side.
    let mut median = T::ZERO;
    for k in turns.iter() {
        let below = turns.iter().filter(|w| **w < *k).count();
        let above = turns.iter().filter(|w| **w > *k).count();
        if 2 * below <= ng && 2 * above <= ng {
            median = *k;
            break;
        }
    }
    for (v, k) in angles.iter_mut().zip(turns.iter()) {
        let shift = *k - median;
        if shift != T::ZERO {
            *v -= shift * turn;
        }
    }
    true
}

/// One controller sample.
///
/// * `measurement`: x̂ = (θ rad, θ̇ rad/s) in the frame of x_ss, measured at t_k − `age_s`;
/// * `age_s`: its age τ_k ≥ 0 in s;
/// * `arrived`: `false` if no sample arrived this period (then `measurement` and `age_s`
///   are ignored).
pub fn step<
    T: Real,
    const NX: usize,
    const NU: usize,
    const NZ: usize,
    const NC: usize,
    const NP: usize,
    const NS: usize,
>(
    data: &ControllerData<'_, T, NX, NU, NZ, NC, NP, NS>,
    ctrl: &mut Controller<T, NX, NU, NZ, NC, NP>,
    measurement: &[T; NX],
    age_s: T,
    arrived: bool,
) -> Output<T, NU> {
    step_with_law(data, ctrl, measurement, age_s, arrived, None)
}

/// An explicit law: ũ₀ of the QP at the parameter p, or `None` outside its stored regions.
pub type ExplicitLookup<'l, T, const NX: usize, const NU: usize> =
    &'l dyn Fn(&[T; NX]) -> Option<[T; NU]>;

/// [`step`] with an optional explicit law tried before the online solver (`explicit.rs`).
pub fn step_with_law<
    T: Real,
    const NX: usize,
    const NU: usize,
    const NZ: usize,
    const NC: usize,
    const NP: usize,
    const NS: usize,
>(
    data: &ControllerData<'_, T, NX, NU, NZ, NC, NP, NS>,
    ctrl: &mut Controller<T, NX, NU, NZ, NC, NP>,
    measurement: &[T; NX],
    age_s: T,
    arrived: bool,
    explicit: Option<ExplicitLookup<'_, T, NX, NU>>,
) -> Output<T, NU> {
    // A poisoned internal state (NaN left behind) is cleared, not propagated.
    let sane = all_finite(&ctrl.estimate)
        && all_finite(&ctrl.plan)
        && ctrl.record.iter().all(|r| all_finite(r));
    if !sane {
        ctrl.reset();
    }
    let ng = NX / 2;
    let d_limit = data.max_delay_samples;
    let design_steps = d_limit.saturating_mul(NS);
    let max_steps = design_steps.saturating_mul(MAX_AGE_FACTOR);
    // The last used sample is now one sample older.
    ctrl.last_used_age_steps = ctrl
        .last_used_age_steps
        .map(|a| a.saturating_add(NS))
        .filter(|a| *a <= max_steps.saturating_add(NS));
    // 1. Check the sample.
    let mut sample = SampleStatus::Lost;
    let mut deviation = [T::ZERO; NX];
    let mut steps = None;
    if arrived {
        let finite = all_finite(measurement) && age_s.is_finite();
        for ((dv, m), xs) in deviation
            .iter_mut()
            .zip(measurement.iter())
            .zip(data.x_ss.iter())
        {
            *dv = *m - *xs;
        }
        // The angles' range checked and whole turns removed; then the speeds' range.
        let mut plausible = finite && unwrap_angles(&mut deviation, ng, data.angle_plausible_rad);
        for dv in deviation.iter().skip(ng) {
            let limit = data.speed_plausible_rad_s;
            if !matches!(
                dv.abs().partial_cmp(&limit),
                Some(core::cmp::Ordering::Less | core::cmp::Ordering::Equal)
            ) {
                plausible = false;
            }
        }
        if !finite || !plausible || age_s < T::ZERO {
            sample = SampleStatus::Invalid;
        } else {
            steps = age_steps(age_s, data.dt_s, NS, max_steps);
            sample = match steps {
                Some(n) if n > design_steps => SampleStatus::DelayBeyondDesign,
                Some(_) => SampleStatus::Fresh,
                None => SampleStatus::Stale,
            };
            if let (Some(n), Some(last)) = (steps, ctrl.last_used_age_steps)
                && n >= last
            {
                steps = None;
                sample = SampleStatus::OutOfOrder;
            }
        }
    }
    let c = data.control_delay_samples;
    // Applied input during interval k−1−j is the command issued c samples before it.
    let applied = |ctrl: &Controller<T, NX, NU, NZ, NC, NP>, j: usize| -> [T; NU] {
        ctrl.record.get(j + c).copied().unwrap_or([T::ZERO; NU])
    };
    // 2. Estimate x̃(t_k).
    match steps {
        Some(n) => {
            let (whole, q) = (n / NS.max(1), n % NS.max(1));
            // The record reaches back to interval k−1−d_max: older inputs are held at that one.
            let d = whole.min(d_limit);
            let oldest = applied(ctrl, d_limit);
            let held = |ctrl: &Controller<T, NX, NU, NZ, NC, NP>, j: usize| {
                if j <= d_limit {
                    applied(ctrl, j)
                } else {
                    oldest
                }
            };
            let mut x = match (data.frac_a.get(q), data.frac_b.get(q)) {
                (Some(fa), Some(fb)) => {
                    let mut x = mat_vec(fa, &deviation);
                    add_assign(&mut x, &mat_vec(fb, &held(ctrl, whole)));
                    x
                }
                _ => deviation,
            };
            // Past d_max: one sample at a time from t_{k−whole} to t_{k−d_max}.
            for j in (d..whole).rev() {
                x = mat_vec(data.a, &x);
                add_assign(&mut x, &mat_vec(data.b, &held(ctrl, j)));
            }
            if let Some(ad) = data.a_pow.get(d) {
                x = mat_vec(ad, &x);
            }
            for j in 0..d {
                if let Some(ajb) = data.a_pow_b.get(j) {
                    add_assign(&mut x, &mat_vec(ajb, &applied(ctrl, j)));
                }
            }
            ctrl.estimate = x;
            ctrl.have_estimate = true;
            ctrl.lost_in_row = 0;
            ctrl.last_used_age_steps = Some(n);
        }
        None => {
            if ctrl.have_estimate {
                let mut x = mat_vec(data.a, &ctrl.estimate);
                add_assign(&mut x, &mat_vec(data.b, &applied(ctrl, 0)));
                ctrl.estimate = x;
            }
            ctrl.lost_in_row = ctrl.lost_in_row.saturating_add(1);
        }
    }
    let usable = ctrl.have_estimate
        && ctrl.lost_in_row <= data.max_lost_samples
        && all_finite(&ctrl.estimate);
    let mut out = Output {
        command: [T::ZERO; NU],
        status: Status::FallbackSteady,
        sample,
        qp_status: qp::Status::InvalidInput,
        iterations: 0,
        law: LawUsed::Online,
    };
    let mut du = [T::ZERO; NU];
    let mut solved_plan = false;
    if usable {
        // 3. Parameter p = x̃(t_{k+c}): the c commands already issued act first.
        let mut p = ctrl.estimate;
        if c > 0 {
            if let Some(ac) = data.a_pow.get(c) {
                p = mat_vec(ac, &ctrl.estimate);
            }
            for j in 0..c {
                // The command issued at k−1−j (record[j]) acts during interval k+c−1−j.
                if let (Some(ajb), Some(u)) = (data.a_pow_b.get(j), ctrl.record.get(j)) {
                    add_assign(&mut p, &mat_vec(ajb, u));
                }
            }
        }
        // 4. The explicit law where it has a region for p (ũ₀ only: the stored plan is
        // ũ₀ then u_ss), otherwise the fast path (no iteration), else the QP data of this
        // parameter and the solver.
        let looked_up = explicit.and_then(|law| law(&p));
        if explicit.is_some() {
            out.law = LawUsed::OutsideRegion;
        }
        if let Some(u0) = looked_up.filter(|u| all_finite(u)) {
            out.law = LawUsed::Explicit;
            out.qp_status = qp::Status::Solved;
            du = u0;
            out.status = if sample.is_used() {
                Status::Solved
            } else {
                Status::Predicted
            };
            solved_plan = true;
            ctrl.plan = [T::ZERO; NZ];
            for (pl, d) in ctrl.plan.iter_mut().zip(du.iter()) {
                *pl = *d;
            }
            ctrl.plan_age = 0;
        } else {
            let info = solve_qp(data, &mut ctrl.workspace, &p);
            out.qp_status = info.status;
            out.iterations = info.iterations;
            let z = ctrl.workspace.z();
            for (d, zi) in du.iter_mut().zip(z.iter()) {
                *d = *zi;
            }
            let finite = all_finite(&du);
            match info.status {
                qp::Status::Solved if finite => {
                    out.status = if sample.is_used() {
                        Status::Solved
                    } else {
                        Status::Predicted
                    };
                    solved_plan = true;
                }
                qp::Status::MaxIterations => {
                    // The better of the iterate and the shifted plan, both made feasible
                    // (f and w formed again: this path is rare and the fast path skips them).
                    let (f, w) = qp_vectors(data, &p);
                    let best = crate::cap_reached::best_plan(
                        data.h,
                        data.g,
                        &f,
                        &w,
                        data.z_lower,
                        data.z_upper,
                        data.qp.n_eq,
                        NU,
                        data.horizon,
                        z,
                        &ctrl.plan,
                        ctrl.plan_age.saturating_add(1),
                    );
                    for (d, zi) in du.iter_mut().zip(best.plan.iter()) {
                        *d = *zi;
                    }
                    ctrl.plan = best.plan;
                    ctrl.plan_age = 0;
                    out.status = Status::IterationLimit;
                }
                _ => {
                    out.status = Status::FallbackPlan;
                }
            }
            if solved_plan {
                ctrl.plan = *z;
                ctrl.plan_age = 0;
            }
        }
    }
    if !solved_plan && out.status != Status::IterationLimit {
        ctrl.plan_age = ctrl.plan_age.saturating_add(1);
        ctrl.workspace.reset();
    }
    if out.status.is_optimal() || out.status == Status::IterationLimit {
        ctrl.failed_in_row = if out.status.is_optimal() {
            0
        } else {
            ctrl.failed_in_row.saturating_add(1)
        };
    } else {
        ctrl.failed_in_row = ctrl.failed_in_row.saturating_add(1);
    }
    if out.status == Status::FallbackPlan {
        if ctrl.failed_in_row <= data.max_lost_samples {
            // The previous plan, shifted by the samples since it was made.
            let start = ctrl.plan_age.saturating_mul(NU);
            let inputs = data.horizon.saturating_mul(NU);
            for (k, d) in du.iter_mut().enumerate() {
                let idx = start.saturating_add(k);
                *d = if idx < inputs {
                    ctrl.plan.get(idx).copied().unwrap_or(T::ZERO)
                } else {
                    T::ZERO
                };
            }
        } else {
            out.status = Status::FallbackSteady;
        }
    }
    if out.status == Status::FallbackSteady {
        du = [T::ZERO; NU];
    }
    // 5. Always finite and inside the box.
    clip(&mut du, data.du_lower, data.du_upper);
    // Negative controls for `.ci/nostd-check.sh` only (see `Cargo.toml`); never enable.
    // In bounds at run time (index 0), but the optimiser cannot see through `black_box`.
    #[cfg(feature = "negative-control-panic")]
    {
        du[core::hint::black_box(0)] += T::ZERO;
    }
    #[cfg(feature = "negative-control-alloc")]
    {
        out.iterations = *alloc::boxed::Box::new(core::hint::black_box(out.iterations));
    }
    // Record the issued command (newest first).
    ctrl.record.rotate_right(1);
    if let Some(first) = ctrl.record.get_mut(0) {
        *first = du;
    }
    // The absolute command, clipped once more to the box itself (u_ss + ũ may round past it).
    for ((((cmd, d), uss), lo), hi) in out
        .command
        .iter_mut()
        .zip(du.iter())
        .zip(data.u_ss.iter())
        .zip(data.u_min.iter())
        .zip(data.u_max.iter())
    {
        let u = *uss + *d;
        let u = if u.is_finite() { u } else { *uss };
        *cmd = u.max(*lo).min(*hi);
    }
    out
}
