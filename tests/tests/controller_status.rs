//! Every `Status` and `SampleStatus` of the shipped controller's `step`, reached on purpose,
//! and the safety property: whatever the input (NaN, ±∞, ±1e300, subnormals, stale, out of
//! order, lost), the command is finite and inside `[U_MIN, U_MAX]`.

#![cfg(test)]

mod common_gen;

use common_gen::Rng;
use generated::controller_f64 as c;
use generated::mpc::{self, ControllerData, Output, SampleStatus, Status};
use generated::qp::{self, QpData, Workspace};

type Data =
    ControllerData<'static, f64, { c::NX }, { c::NU }, { c::NZ }, { c::NC }, { c::NP }, { c::NS }>;
type Ctrl = c::Controller;

const K: u32 = c::MAX_LOST_SAMPLES;

fn assert_safe(out: &Output<f64, { c::NU }>, context: &str) {
    for i in 0..c::NU {
        let u = out.command[i];
        assert!(
            u.is_finite() && u >= c::U_MIN[i] && u <= c::U_MAX[i],
            "{context}: command[{i}] = {u} outside [{}, {}] ({:?})",
            c::U_MIN[i],
            c::U_MAX[i],
            out
        );
    }
}

/// A measurement at deviation `dev` from the operating point.
fn meas(dev: [f64; c::NX]) -> [f64; c::NX] {
    std::array::from_fn(|i| c::X_SS[i] + dev[i])
}

/// A state far from the operating point: angles near ±δ_max moving outward fast.
fn hard_dev() -> [f64; c::NX] {
    [1.0, -1.0, 0.8, -0.8, 3.0, -3.0, 2.0, -2.0]
}

fn small_dev() -> [f64; c::NX] {
    [0.05, -0.02, 0.01, 0.03, 0.1, -0.05, 0.0, 0.02]
}

fn step(
    data: &Data,
    ctrl: &mut Ctrl,
    m: &[f64; c::NX],
    age: f64,
    arrived: bool,
) -> Output<f64, { c::NU }> {
    let out = mpc::step(data, ctrl, m, age, arrived);
    assert_safe(&out, &format!("age {age}, arrived {arrived}, m = {m:?}"));
    out
}

/// A controller that has used one good sample.
fn primed() -> Ctrl {
    let mut ctrl = Ctrl::new();
    let out = step(&c::DATA, &mut ctrl, &meas(small_dev()), 0.0, true);
    assert_eq!(
        (out.status, out.sample),
        (Status::Solved, SampleStatus::Fresh)
    );
    ctrl
}

#[test]
fn solved_on_a_fresh_sample() {
    let mut ctrl = Ctrl::new();
    let out = step(&c::DATA, &mut ctrl, &meas(small_dev()), 0.0, true);
    assert_eq!(out.status, Status::Solved);
    assert_eq!(out.sample, SampleStatus::Fresh);
    assert_eq!(out.qp_status, qp::Status::Solved);
    assert!(out.status.is_optimal());
}

#[test]
fn iteration_cap_of_one_gives_iteration_limit() {
    let mut data = c::DATA;
    data.settings.max_iter = 1;
    let mut ctrl = Ctrl::new();
    let out = step(&data, &mut ctrl, &meas(hard_dev()), 0.0, true);
    assert_eq!(out.status, Status::IterationLimit, "{out:?}");
    assert_eq!(out.qp_status, qp::Status::MaxIterations);
    assert_eq!(out.sample, SampleStatus::Fresh);
    assert!(out.iterations <= 1);
    // The shipped cap solves the same state.
    let out = step(&c::DATA, &mut Ctrl::new(), &meas(hard_dev()), 0.0, true);
    assert_eq!(out.status, Status::Solved, "{out:?}");
}

#[test]
fn non_finite_measurement_or_age_is_invalid() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        for slot in 0..=c::NX {
            let mut m = meas(small_dev());
            let mut age = 0.0;
            if slot < c::NX {
                m[slot] = bad;
            } else {
                age = bad;
            }
            let context = format!("{bad} in slot {slot}");
            // No estimate yet: nothing to predict from.
            let out = step(&c::DATA, &mut Ctrl::new(), &m, age, true);
            assert_eq!(out.sample, SampleStatus::Invalid, "{context}");
            assert_eq!(out.status, Status::FallbackSteady, "{context}");
            assert_eq!(out.command, c::U_SS, "{context}");
            // With an estimate: predicted from it.
            let mut ctrl = primed();
            let out = step(&c::DATA, &mut ctrl, &m, age, true);
            assert_eq!(out.sample, SampleStatus::Invalid, "{context}");
            assert_eq!(out.status, Status::Predicted, "{context}");
        }
    }
    // Negative age and implausible values are invalid too.
    let out = step(&c::DATA, &mut primed(), &meas(small_dev()), -0.001, true);
    assert_eq!(out.sample, SampleStatus::Invalid);
    for far_rad in [1.0001 * c::ANGLE_PLAUSIBLE_RAD, -2.0e4, 1e300] {
        let mut far = small_dev();
        far[2] = far_rad; // beyond ANGLE_PLAUSIBLE_RAD = 1e4 rad
        let out = step(&c::DATA, &mut primed(), &meas(far), 0.0, true);
        assert_eq!(out.sample, SampleStatus::Invalid, "θ̃₃ = {far_rad}");
    }
    let mut fast = small_dev();
    fast[5] = 1.01 * c::SPEED_PLAUSIBLE_RAD_S;
    let out = step(&c::DATA, &mut primed(), &meas(fast), 0.0, true);
    assert_eq!(out.sample, SampleStatus::Invalid);
}

#[test]
fn stale_samples_are_not_used() {
    let t = c::DT_S;
    let d_max = c::MAX_DELAY_SAMPLES as f64;
    let sub = t / c::NS as f64;
    let bound = mpc::MAX_AGE_FACTOR as f64 * d_max;
    assert_eq!(bound * t, 0.2, "the shipped bound: 2·d_max·T = 200 ms");
    for age in [
        (bound * c::NS as f64 + 0.6) * sub,
        (bound + 1.0) * t,
        0.25,
        1e300,
    ] {
        let out = step(&c::DATA, &mut Ctrl::new(), &meas(small_dev()), age, true);
        assert_eq!(out.sample, SampleStatus::Stale, "age {age}");
        assert_eq!(out.status, Status::FallbackSteady, "age {age}");
        let out = step(&c::DATA, &mut primed(), &meas(small_dev()), age, true);
        assert_eq!(out.sample, SampleStatus::Stale, "age {age}");
        assert_eq!(out.status, Status::Predicted, "age {age}");
    }
    // Up to d_max·T (plus less than half a sub-sample of rounding) a sample is used.
    for age in [
        0.0,
        0.5 * t,
        3.3 * t,
        d_max * t,
        (d_max * c::NS as f64 + 0.4) * sub,
    ] {
        let out = step(&c::DATA, &mut Ctrl::new(), &meas(small_dev()), age, true);
        assert_eq!(out.sample, SampleStatus::Fresh, "age {age}");
        assert_eq!(out.status, Status::Solved, "age {age}");
    }
}

#[test]
fn past_d_max_samples_are_used_up_to_the_bound_and_say_so() {
    let t = c::DT_S;
    let d_max = c::MAX_DELAY_SAMPLES as f64;
    let sub = t / c::NS as f64;
    let bound = mpc::MAX_AGE_FACTOR as f64 * d_max;
    for age in [
        (d_max * c::NS as f64 + 0.6) * sub,
        0.105,
        (d_max + 1.0) * t,
        0.15,
        bound * t,
        (bound * c::NS as f64 + 0.4) * sub,
    ] {
        let out = step(&c::DATA, &mut Ctrl::new(), &meas(small_dev()), age, true);
        assert_eq!(out.sample, SampleStatus::DelayBeyondDesign, "age {age}");
        assert!(out.sample.is_used());
        assert_eq!(out.status, Status::Solved, "age {age}");
        // With an estimate whose last sample is older still (primed, then 11 lost): used.
        let mut ctrl = primed();
        for _ in 0..11 {
            step(&c::DATA, &mut ctrl, &meas(small_dev()), 0.0, false);
        }
        let out = step(&c::DATA, &mut ctrl, &meas(small_dev()), age, true);
        assert_eq!(out.sample, SampleStatus::DelayBeyondDesign, "age {age}");
        assert_eq!(out.status, Status::Solved, "age {age}");
    }
    assert!(SampleStatus::Fresh.is_used());
    for s in [
        SampleStatus::Lost,
        SampleStatus::Stale,
        SampleStatus::Invalid,
        SampleStatus::OutOfOrder,
    ] {
        assert!(!s.is_used(), "{s:?}");
    }
}

/// y = A x + B u with the shipped model (the plant the controller predicts with).
fn linear_step(x: &[f64; c::NX], du: &[f64; c::NU]) -> [f64; c::NX] {
    std::array::from_fn(|r| {
        (0..c::NX).map(|k| c::DATA.a[r][k] * x[k]).sum::<f64>()
            + (0..c::NU).map(|k| c::DATA.b[r][k] * du[k]).sum::<f64>()
    })
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b.iter())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// `n` samples of the controller in closed loop with its own linear model, from the last
/// state of `xs`: fresh samples of age 0 if `arrived`, else lost ones. Appends the states to
/// `xs` and the applied deviations ũ to `dus`.
fn run_on_linear_model(
    ctrl: &mut Ctrl,
    xs: &mut Vec<[f64; c::NX]>,
    dus: &mut Vec<[f64; c::NU]>,
    n: usize,
    arrived: bool,
) {
    for _ in 0..n {
        let x = *xs.last().expect("a state");
        let out = step(&c::DATA, ctrl, &meas(x), 0.0, arrived);
        let du: [f64; c::NU] = std::array::from_fn(|i| out.command[i] - c::U_SS[i]);
        xs.push(linear_step(&x, &du));
        dus.push(du);
    }
}

#[test]
fn past_d_max_the_estimate_is_exact_where_the_inputs_are_known() {
    // On the controller's own linear model x_{k+1} = A x_k + B ũ_k, in closed loop with
    // fresh samples for 20 steps (the record then holds non-zero commands) and 7 lost ones,
    // a sample d_max + 1 samples old: the record reaches back to the interval after it, so
    // the estimate is the true state (up to rounding).
    assert_eq!(c::CONTROL_DELAY_SAMPLES, 0);
    let d = c::MAX_DELAY_SAMPLES + 1;
    let mut ctrl = Ctrl::new();
    let mut xs: Vec<[f64; c::NX]> = vec![small_dev()];
    for k in 0..20 {
        let x = xs[k];
        let out = step(&c::DATA, &mut ctrl, &meas(x), 0.0, true);
        assert_eq!(out.status, Status::Solved);
        let du: [f64; c::NU] = std::array::from_fn(|i| out.command[i] - c::U_SS[i]);
        assert!(
            du.iter().any(|v| v.abs() > 1e-3),
            "the commands are not u_ss"
        );
        xs.push(linear_step(&x, &du));
    }
    run_on_linear_model(&mut ctrl, &mut xs, &mut Vec::new(), 7, false);
    let now = xs.len() - 1;
    let out = step(
        &c::DATA,
        &mut ctrl,
        &meas(xs[now - d]),
        d as f64 * c::DT_S,
        true,
    );
    assert_eq!(out.sample, SampleStatus::DelayBeyondDesign);
    let est = ctrl.estimate().expect("an estimate");
    let err = max_abs_diff(est, &xs[now]);
    eprintln!("age {d} T: |x̃ − x| = {err:.2e}");
    assert!(err < 1e-12, "estimate {est:?} against {:?}", xs[now]);
    // Older than the record: the missing inputs are held at the oldest recorded one, exact
    // when they were that (here u_ss: a controller that has seen nothing issues ũ = 0).
    for d in [
        c::MAX_DELAY_SAMPLES + 2,
        mpc::MAX_AGE_FACTOR * c::MAX_DELAY_SAMPLES,
    ] {
        let mut ctrl = Ctrl::new();
        let mut x = small_dev();
        let x0 = x;
        for _ in 0..d {
            let out = step(&c::DATA, &mut ctrl, &meas(x), 0.0, false);
            assert_eq!(out.command, c::U_SS);
            x = linear_step(&x, &[0.0; c::NU]);
        }
        let out = step(&c::DATA, &mut ctrl, &meas(x0), d as f64 * c::DT_S, true);
        assert_eq!(out.sample, SampleStatus::DelayBeyondDesign, "age {d} T");
        let est = ctrl.estimate().expect("an estimate");
        let err = max_abs_diff(est, &x);
        eprintln!("age {d} T, held input: |x̃ − x| = {err:.2e}");
        assert!(err < 1e-12, "age {d} T: estimate {est:?} against {x:?}");
    }
}

#[test]
fn past_the_record_the_oldest_recorded_input_is_held() {
    // Varying, non-zero commands (a closed loop on the linear model), then a sample
    // d_max + 2 samples old: the one input older than the record must be replaced by the
    // oldest recorded one, the others taken from the record. The test's own prediction
    // with exactly that input sequence must match the estimate, and differ from the true
    // state (the held input is not the one that acted).
    assert_eq!(c::CONTROL_DELAY_SAMPLES, 0);
    let d_max = c::MAX_DELAY_SAMPLES;
    let d = d_max + 2;
    let mut ctrl = Ctrl::new();
    let mut xs: Vec<[f64; c::NX]> = vec![small_dev()];
    let mut dus: Vec<[f64; c::NU]> = Vec::new();
    run_on_linear_model(&mut ctrl, &mut xs, &mut dus, 20, true);
    // Then lost samples (the controller predicts and keeps commanding), so that the late
    // sample is newer than the last one used.
    run_on_linear_model(&mut ctrl, &mut xs, &mut dus, d + 2, false);
    let now = xs.len() - 1;
    let oldest = dus[now - 1 - d_max];
    assert!(
        max_abs_diff(&oldest, &dus[now - d]) > 1e-6,
        "the held input must differ from the one that acted"
    );
    let mut expected = xs[now - d];
    for (j, du) in dus.iter().enumerate().take(now).skip(now - d) {
        let u = if j + 1 + d_max >= now { *du } else { oldest };
        expected = linear_step(&expected, &u);
    }
    let out = step(
        &c::DATA,
        &mut ctrl,
        &meas(xs[now - d]),
        d as f64 * c::DT_S,
        true,
    );
    assert_eq!(out.sample, SampleStatus::DelayBeyondDesign);
    let est = ctrl.estimate().expect("an estimate");
    let err = max_abs_diff(est, &expected);
    let off = max_abs_diff(est, &xs[now]);
    eprintln!("age {d} T, varying inputs: |x̃ − prediction| = {err:.2e}, |x̃ − x| = {off:.2e}");
    assert!(err < 1e-12, "estimate {est:?} against {expected:?}");
    assert!(
        off > 1e-9,
        "the held input made no difference: the test would not see it"
    );
}

#[test]
fn angles_count_modulo_whole_turns_of_each_machine() {
    use std::f64::consts::TAU;
    let reference = step(&c::DATA, &mut Ctrl::new(), &meas(small_dev()), 0.0, true);
    // A whole turn of any machine's angle is the same physical state: same command.
    for (machine, turns) in [(0, 1.0), (1, -1.0), (2, 3.0), (3, 40.0), (0, -2.0)] {
        let mut dev = small_dev();
        dev[machine] += turns * TAU;
        let out = step(&c::DATA, &mut Ctrl::new(), &meas(dev), 0.0, true);
        assert_eq!(
            out.sample,
            SampleStatus::Fresh,
            "machine {machine}, {turns} turns"
        );
        assert_eq!(out.status, Status::Solved);
        let diff = max_abs_diff(&out.command, &reference.command);
        assert!(
            diff < 1e-9,
            "machine {machine}, {turns} turns: Δu = {diff:.2e}"
        );
    }
    // A common drift of all machines by more than π (the lock-out of issue 14) is a
    // plausible state: used, and kept as given (the common mode is a mode of the grid).
    for drift in [3.5, -4.0, 2.0 * TAU, 100.0] {
        let dev: [f64; c::NX] =
            std::array::from_fn(|i| small_dev()[i] + if i < c::NX / 2 { drift } else { 0.0 });
        let mut ctrl = Ctrl::new();
        let out = step(&c::DATA, &mut ctrl, &meas(dev), 0.0, true);
        assert_eq!(out.sample, SampleStatus::Fresh, "drift {drift}");
        assert_eq!(out.status, Status::Solved, "drift {drift}");
        let est = ctrl.estimate().expect("an estimate");
        let given: [f64; c::NX] = std::array::from_fn(|i| meas(dev)[i] - c::X_SS[i]);
        assert_eq!(
            est.map(f64::to_bits),
            given.map(f64::to_bits),
            "drift {drift}"
        );
    }
    // Wrapped angles, as a PMU reports them in (−π, π]: machine 2 just past the wrap.
    let mut dev = [3.0, 3.2, 3.1, 2.9, 0.1, 0.0, -0.1, 0.0];
    let unwrapped = step(&c::DATA, &mut Ctrl::new(), &meas(dev), 0.0, true);
    dev[1] -= TAU;
    let wrapped = step(&c::DATA, &mut Ctrl::new(), &meas(dev), 0.0, true);
    assert_eq!(wrapped.sample, SampleStatus::Fresh);
    let diff = max_abs_diff(&wrapped.command, &unwrapped.command);
    assert!(diff < 1e-9, "wrapped machine 2: Δu = {diff:.2e}");
}

#[test]
fn unwrap_angles_is_the_identity_near_the_operating_point() {
    let mut rng = Rng(14);
    for _ in 0..1000 {
        // Relative angles within ±π (here |θ̃_i| ≤ 1.5 rad): nothing to reduce, bit for bit.
        let mut reduced: [f64; c::NX] = std::array::from_fn(|i| {
            let scale = if i < c::NX / 2 { 1.5 } else { 30.0 };
            scale * rng.sym()
        });
        let before = reduced;
        assert!(mpc::unwrap_angles(
            &mut reduced,
            c::NX / 2,
            c::ANGLE_PLAUSIBLE_RAD
        ));
        assert_eq!(reduced.map(f64::to_bits), before.map(f64::to_bits));
    }
    let mut bad = [f64::NAN, 0.0, 0.0, 0.0];
    assert!(!mpc::unwrap_angles(&mut bad, 4, c::ANGLE_PLAUSIBLE_RAD));
    let mut bad = [0.0, 2e4, 0.0, 0.0];
    assert!(!mpc::unwrap_angles(&mut bad, 4, c::ANGLE_PLAUSIBLE_RAD));
}

#[test]
fn older_than_the_last_used_sample_is_out_of_order() {
    let t = c::DT_S;
    // The sample used one step ago is now T old: a sample 2T old is older.
    let out = step(&c::DATA, &mut primed(), &meas(small_dev()), 2.0 * t, true);
    assert_eq!(out.sample, SampleStatus::OutOfOrder);
    assert_eq!(out.status, Status::Predicted);
    // The same sample again (now T old) is a duplicate.
    let out = step(&c::DATA, &mut primed(), &meas(small_dev()), t, true);
    assert_eq!(out.sample, SampleStatus::OutOfOrder);
    // A newer one is used.
    let out = step(&c::DATA, &mut primed(), &meas(small_dev()), 0.5 * t, true);
    assert_eq!(out.sample, SampleStatus::Fresh);
    assert_eq!(out.status, Status::Solved);
}

#[test]
fn lost_samples_predict_for_k_then_fall_back() {
    // Nothing ever received: u_ss exactly.
    let mut ctrl = Ctrl::new();
    for _ in 0..3 {
        let out = step(&c::DATA, &mut ctrl, &[f64::NAN; c::NX], f64::NAN, false);
        assert_eq!(
            (out.status, out.sample),
            (Status::FallbackSteady, SampleStatus::Lost)
        );
        assert_eq!(out.command, c::U_SS);
    }
    // One good sample, then K lost: predicted; the K+1-th: u_ss.
    let mut ctrl = primed();
    for k in 1..=K {
        let out = step(&c::DATA, &mut ctrl, &meas(small_dev()), 0.0, false);
        assert_eq!(out.sample, SampleStatus::Lost, "lost sample {k}");
        assert_eq!(out.status, Status::Predicted, "lost sample {k}");
        assert_eq!(out.qp_status, qp::Status::Solved);
    }
    let out = step(&c::DATA, &mut ctrl, &meas(small_dev()), 0.0, false);
    assert_eq!(out.status, Status::FallbackSteady, "lost sample K+1");
    assert_eq!(out.command, c::U_SS);
    // A good sample recovers at once.
    let out = step(&c::DATA, &mut ctrl, &meas(small_dev()), 0.0, true);
    assert_eq!(out.status, Status::Solved);
}

#[test]
fn poisoned_controller_recovers_like_a_fresh_one() {
    let mut ctrl = Ctrl::new();
    for k in 0..4 {
        let dev: [f64; c::NX] = std::array::from_fn(|i| hard_dev()[i] * (1.0 - 0.2 * k as f64));
        step(&c::DATA, &mut ctrl, &meas(dev), 0.0, true);
    }
    ctrl.poison_for_test();
    let m = meas(small_dev());
    let out = step(&c::DATA, &mut ctrl, &m, 0.0, true);
    let fresh = step(&c::DATA, &mut Ctrl::new(), &m, 0.0, true);
    assert_eq!(out.status, Status::Solved);
    assert_eq!(out, fresh, "a poisoned controller answers as a fresh one");
    assert_eq!(
        out.command.map(f64::to_bits),
        fresh.command.map(f64::to_bits)
    );
}

#[test]
fn hardest_states_are_safe_for_every_status() {
    let mut capped = c::DATA;
    capped.settings.max_iter = 1;
    let mut states: Vec<[f64; c::NX]> = Vec::new();
    for s in [1.0, -1.0] {
        // Angles at ±δ_max moving outward fast, all machines or one.
        states.push([s, s, s, s, 10.0 * s, 10.0 * s, 10.0 * s, 10.0 * s]);
        states.push([s, -s, s, -s, 10.0 * s, -10.0 * s, 10.0 * s, -10.0 * s]);
        states.push([s, 0.0, 0.0, 0.0, 10.0 * s, 0.0, 0.0, 0.0]);
        // Far outside the region but plausible.
        states.push([
            3.1 * s,
            -3.1 * s,
            3.0 * s,
            0.0,
            30.0 * s,
            -30.0 * s,
            37.0 * s,
            0.0,
        ]);
    }
    let mut seen = Vec::new();
    for dev in &states {
        for data in [&c::DATA, &capped] {
            let mut ctrl = Ctrl::new();
            for (age, arrived) in [
                (0.0, true),
                (0.05, true),
                (0.0, false),
                (0.2, true),
                (c::DT_S, true),
            ] {
                let out = step(data, &mut ctrl, &meas(*dev), age, arrived);
                seen.push(out.status);
            }
            // Then nothing usable for longer than K samples.
            for _ in 0..=K {
                let out = step(data, &mut ctrl, &meas(*dev), f64::NAN, true);
                seen.push(out.status);
            }
        }
    }
    for st in [
        Status::Solved,
        Status::Predicted,
        Status::IterationLimit,
        Status::FallbackSteady,
    ] {
        assert!(seen.contains(&st), "{st:?} reached");
    }
}

/// Owned copies of the QP arrays, to build broken controller data.
struct Broken {
    m: Box<[[f64; c::NZ]; c::NC]>,
    w0: Box<[f64; c::NC]>,
    s: Box<[[f64; c::NX]; c::NC]>,
}

fn fallback_sequence(data: &Data, what: &str) {
    // Three good samples along a decaying trajectory, then failures.
    let mut ctrl = Ctrl::new();
    let mut last = [0.0; c::NX];
    for k in 0..3 {
        last = std::array::from_fn(|i| hard_dev()[i] * (0.5 - 0.1 * k as f64));
        let out = step(&c::DATA, &mut ctrl, &meas(last), 0.0, true);
        assert_eq!(out.status, Status::Solved);
    }
    // The last plan, solved here independently (cold, the QP alone).
    let p: [f64; c::NX] = std::array::from_fn(|i| meas(last)[i] - c::X_SS[i]);
    let mut f = c::LINEAR_TERM_CONSTANT;
    let mut w = c::CONSTRAINT_BOUND;
    for (i, fi) in f.iter_mut().enumerate() {
        *fi += (0..c::NX)
            .map(|j| c::LINEAR_TERM_FROM_STATE[i][j] * p[j])
            .sum::<f64>();
    }
    for (i, wi) in w.iter_mut().enumerate() {
        *wi += (0..c::NX)
            .map(|j| c::CONSTRAINT_FROM_STATE[i][j] * p[j])
            .sum::<f64>();
    }
    let mut ws: Box<Workspace<f64, { c::NZ }, { c::NC }>> = Box::new(Workspace::new());
    let info = qp::solve(
        &c::DATA.qp,
        &f,
        &w,
        &c::Z_LOWER,
        &c::Z_UPPER,
        &c::SETTINGS,
        &mut ws,
    );
    assert_eq!(info.status, qp::Status::Solved);
    let plan = *ws.z();
    for k in 1..=K as usize {
        let out = step(data, &mut ctrl, &meas(last), 0.0, true);
        assert_eq!(
            out.status,
            Status::FallbackPlan,
            "{what}: failure {k}: {out:?}"
        );
        assert!(!out.qp_status.is_solved(), "{what}");
        // The plan shifted by k samples, clipped to the box.
        for i in 0..c::NU {
            let du = plan[k * c::NU + i].clamp(c::DU_LOWER[i], c::DU_UPPER[i]);
            let want = c::U_SS[i] + du;
            assert!(
                (out.command[i] - want).abs() <= 1e-9,
                "{what}: failure {k}, input {i}: {} vs plan {want}",
                out.command[i]
            );
        }
    }
    let out = step(data, &mut ctrl, &meas(last), 0.0, true);
    assert_eq!(out.status, Status::FallbackSteady, "{what}: failure K+1");
    assert_eq!(out.command, c::U_SS);
    // Good data again: solved at once.
    let out = step(&c::DATA, &mut ctrl, &meas(last), 0.0, true);
    assert_eq!(out.status, Status::Solved);
}

#[test]
fn qp_failures_fall_back_to_the_plan_then_to_steady_state() {
    // (a) Two contradictory equality rows: row 1 := row 0 with a right-hand side 1 higher.
    let mut b = Broken {
        m: Box::new(c::CONSTRAINT_MATRIX_SCALED),
        w0: Box::new(c::CONSTRAINT_BOUND),
        s: Box::new(c::CONSTRAINT_FROM_STATE),
    };
    b.m[1] = b.m[0];
    b.s[1] = b.s[0];
    b.w0[1] = b.w0[0] + 1.0;
    let m: &'static [[f64; c::NZ]; c::NC] = Box::leak(b.m);
    let w0: &'static [f64; c::NC] = Box::leak(b.w0);
    let s: &'static [[f64; c::NX]; c::NC] = Box::leak(b.s);
    let mut data = c::DATA;
    data.qp = QpData {
        r_inv: &c::HESSIAN_CHOL_INV,
        m,
        n_eq: 2,
        gram: None,
        mirror: qp::Mirror::NONE,
    };
    data.w0 = w0;
    data.s = s;
    fallback_sequence(&data, "inconsistent equalities");

    // (b) A NaN in the constraint matrix of every row and in the setup maps derived from it
    // (A v = M V p + M v₀): the solver reads M itself only for the working set and the rows
    // the Gram table does not prove, so a NaN in M alone can go unread.
    let mut m_nan = Box::new(c::CONSTRAINT_MATRIX_SCALED);
    for row in m_nan.iter_mut() {
        row[0] = f64::NAN;
    }
    let m_nan: &'static [[f64; c::NZ]; c::NC] = Box::leak(m_nan);
    let mut offset_nan = Box::new(*c::DATA.setup.row_offset);
    for x in offset_nan.iter_mut() {
        *x = f64::NAN;
    }
    let offset_nan: &'static [f64; c::NC] = Box::leak(offset_nan);
    let mut data = c::DATA;
    data.qp.m = m_nan;
    data.setup.row_offset = offset_nan;
    fallback_sequence(&data, "NaN in M");
}

/// An extreme or ordinary value.
fn wild(rng: &mut Rng, ordinary: f64) -> f64 {
    match rng.below(12) {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => f64::NEG_INFINITY,
        3 => 1e300,
        4 => -1e300,
        5 => 5e-324,
        6 => -f64::MIN_POSITIVE / 3.0,
        7 => 0.0,
        8 => -0.0,
        9 => 1e10 * rng.sym(),
        _ => ordinary,
    }
}

#[test]
fn property_command_always_finite_and_in_the_box() {
    let mut capped = c::DATA;
    capped.settings.max_iter = 1;
    let mut rng = Rng(0xC0FFEE);
    let mut ctrl = Ctrl::new();
    let mut ctrl32 = generated::controller_f32::Controller::new();
    let mut statuses = Vec::new();
    for k in 0..2000 {
        let m: [f64; c::NX] = std::array::from_fn(|i| {
            let scale = if i < c::NX / 2 { 1.5 } else { 12.0 };
            let ordinary = c::X_SS[i] + scale * rng.sym();
            if rng.chance(0.15) {
                wild(&mut rng, ordinary)
            } else {
                ordinary
            }
        });
        let age = if rng.chance(0.2) {
            wild(&mut rng, 0.0)
        } else {
            0.15 * rng.unit()
        };
        let arrived = rng.chance(0.8);
        let data = if rng.chance(0.2) { &capped } else { &c::DATA };
        if rng.chance(0.01) {
            ctrl.poison_for_test();
        }
        let out = mpc::step(data, &mut ctrl, &m, age, arrived);
        assert_safe(
            &out,
            &format!("input {k}: m = {m:?}, age {age}, arrived {arrived}"),
        );
        statuses.push(out.status);
        // The f32 controller on the same input.
        let m32 = m.map(|x| x as f32);
        let out32 = generated::controller_f32::step(&mut ctrl32, &m32, age as f32, arrived);
        for i in 0..c::NU {
            let u = out32.command[i];
            assert!(
                u.is_finite()
                    && u >= generated::controller_f32::U_MIN[i]
                    && u <= generated::controller_f32::U_MAX[i],
                "f32 input {k}: command[{i}] = {u}"
            );
        }
    }
    let count = |s: Status| statuses.iter().filter(|x| **x == s).count();
    eprintln!(
        "property: Solved {}, Predicted {}, IterationLimit {}, FallbackPlan {}, FallbackSteady {}",
        count(Status::Solved),
        count(Status::Predicted),
        count(Status::IterationLimit),
        count(Status::FallbackPlan),
        count(Status::FallbackSteady)
    );
    assert!(count(Status::Solved) > 100 && count(Status::FallbackSteady) > 10);
}
