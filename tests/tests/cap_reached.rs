//! The command when the iteration cap is reached (issue 10, item 3c): box-feasible and no
//! worse (in this sample's QP objective) than the previous plan shifted.
//!
//! The cap of the shipped controller is forced low (a copy of `DATA` with
//! `settings.max_iter` = 1 … 4) so that states that need many working-set changes reach it.
//! The chosen plan (`Controller::plan`) is checked with the design's own matrices in
//! nalgebra, independently of `generated::cap_reached`: every bound holds, every soft row
//! holds with the plan's slack, its objective ½zᵀHz + fᵀz is at least the QP's optimum (a
//! feasible point cannot beat it) and at most that of the previous plan shifted by one
//! sample with the smallest feasible slack (computed here), and the command is u_ss + ũ₀.
//!
//! `cargo test -p e2e --test cap_reached -- --nocapture` prints the objectives.

#![cfg(test)]

mod common_loop;

use generated::controller_f64 as c64;
use generated::mpc::{self, Status};
use nalgebra::{DMatrix, DVector};

type Data = generated::mpc::ControllerData<
    'static,
    f64,
    { c64::NX },
    { c64::NU },
    { c64::NZ },
    { c64::NC },
    { c64::NP },
    { c64::NS },
>;

fn capped(max_iter: u32) -> Data {
    let mut d = c64::DATA;
    d.settings.max_iter = max_iter;
    d
}

/// ½zᵀHz + fᵀz with the design's H.
fn objective(h: &DMatrix<f64>, f: &DVector<f64>, z: &DVector<f64>) -> f64 {
    0.5 * z.dot(&(h * z)) + f.dot(z)
}

/// The smallest slack (one soft family on the shipped grid), at least 0, with which every
/// soft row (negative slack coefficient) holds for the inputs of `z`.
fn min_slack(g: &DMatrix<f64>, w: &DVector<f64>, z: &DVector<f64>, inputs: usize) -> f64 {
    let mut s = 0.0f64;
    for i in 0..g.nrows() {
        let lhs: f64 = (0..inputs).map(|j| g[(i, j)] * z[j]).sum();
        let coef = g[(i, inputs)];
        if coef < 0.0 {
            s = s.max((lhs - w[i]) / -coef);
        }
    }
    s
}

/// Checks of one capped step: returns (J(plan), J(shifted), J*), or `None` if the QP was
/// solved within the cap.
fn check_capped_step(
    x_prev: &[f64; c64::NX],
    x: &[f64; c64::NX],
    max_iter: u32,
) -> Option<(f64, f64, f64)> {
    let designed = &common_loop::design(None).designed;
    let qp = &designed.design.qp;
    let inputs = qp.horizon * qp.nu;
    assert_eq!(qp.nz, inputs + 1, "one slack on the shipped grid");
    let mut ctrl = c64::Controller::new();
    // A solved plan at x_prev (full cap), then the capped sample at x (age 0: p = x − x_ss).
    let first = mpc::step(&c64::DATA, &mut ctrl, x_prev, 0.0, true);
    assert_eq!(first.status, Status::Solved);
    let previous = DVector::from_column_slice(ctrl.plan());
    let data = capped(max_iter);
    let out = mpc::step(&data, &mut ctrl, x, 0.0, true);
    if out.status == Status::Solved {
        return None;
    }
    assert_eq!(out.status, Status::IterationLimit, "cap {max_iter}");
    assert!(out.iterations <= max_iter);
    let plan = DVector::from_column_slice(ctrl.plan());
    let p = DVector::from_fn(qp.nx, |i, _| x[i] - c64::X_SS[i]);
    let f = qp.linear_term(&p);
    let w = qp.rhs(&p);
    // Box: every bound of z, and the command itself.
    for k in 0..qp.nz {
        assert!(
            plan[k] >= qp.z_lower[k] && plan[k] <= qp.z_upper[k],
            "z[{k}] = {} outside [{}, {}]",
            plan[k],
            qp.z_lower[k],
            qp.z_upper[k]
        );
    }
    for k in 0..qp.nu {
        let u = out.command[k];
        assert!(
            u.is_finite() && u >= c64::U_MIN[k] && u <= c64::U_MAX[k],
            "u[{k}] = {u}"
        );
        let expect = (c64::U_SS[k] + plan[k]).clamp(c64::U_MIN[k], c64::U_MAX[k]);
        assert!(
            (u - expect).abs() <= 1e-12,
            "command {u} vs u_ss + ũ₀ = {expect}"
        );
    }
    // Soft rows hold with the plan's slack, which is the smallest that makes them hold.
    let gz = &qp.g * &plan;
    for i in 0..qp.nc() {
        if qp.g[(i, inputs)] < 0.0 {
            assert!(
                gz[i] <= w[i] + 1e-9 * (1.0 + w[i].abs()),
                "soft row {i}: {} > {}",
                gz[i],
                w[i]
            );
        }
    }
    let s_min = min_slack(&qp.g, &w, &plan, inputs);
    assert!(
        (plan[inputs] - s_min).abs() <= 1e-9 * (1.0 + s_min),
        "slack {} vs {s_min}",
        plan[inputs]
    );
    // The previous plan shifted by one sample (zeros at the end), clipped, smallest slack.
    let mut shifted = DVector::zeros(qp.nz);
    for k in 0..inputs - qp.nu {
        shifted[k] = previous[k + qp.nu].clamp(qp.z_lower[k], qp.z_upper[k]);
    }
    shifted[inputs] = min_slack(&qp.g, &w, &shifted, inputs);
    let (j_plan, j_shift) = (objective(&qp.h, &f, &plan), objective(&qp.h, &f, &shifted));
    // The optimum of this QP (the solver with its shipped cap).
    let mut fresh = c64::Controller::new();
    let opt = mpc::step(&c64::DATA, &mut fresh, x, 0.0, true);
    assert_eq!(opt.status, Status::Solved);
    let j_opt = objective(&qp.h, &f, &DVector::from_column_slice(fresh.plan()));
    let scale = 1e-9 * (1.0 + j_opt.abs());
    eprintln!(
        "cap {max_iter}: {} iterations; J(chosen) = {j_plan:.6}, J(shifted plan) = {j_shift:.6}, J* = {j_opt:.6}",
        out.iterations
    );
    assert!(
        j_plan <= j_shift + scale,
        "chosen {j_plan} worse than the shifted plan {j_shift}"
    );
    assert!(
        j_plan >= j_opt - scale,
        "a feasible point {j_plan} below the optimum {j_opt}"
    );
    Some((j_plan, j_shift, j_opt))
}

fn state(theta: [f64; 4], speed: [f64; 4]) -> [f64; c64::NX] {
    let mut x = [0.0; c64::NX];
    for i in 0..4 {
        x[i] = c64::X_SS[i] + theta[i];
        x[4 + i] = c64::X_SS[4 + i] + speed[i];
    }
    x
}

#[test]
fn capped_command_is_box_feasible_and_no_worse_than_the_shifted_plan() {
    // From a small perturbation to one at the angle bound (δ_max = 1 rad) with large speeds:
    // the previous plan is poor for the new state, and the iterate after a few changes may
    // be better or worse than it; either way the chosen one is the better.
    let x_prev = state([0.05, 0.0, -0.05, 0.0], [0.1, 0.0, 0.0, -0.1]);
    let far = state([1.0, -0.8, 0.9, -1.0], [1.0, -1.0, 0.5, -0.5]);
    let opposite = state([-0.9, 1.0, -1.0, 0.8], [-1.0, 0.5, -1.0, 1.0]);
    // Near the previous state the shifted plan is nearly optimal and can beat an iterate
    // stopped after a change or two (the solver's normalised choice makes the far jumps'
    // iterates beat the shifted plan from the first change).
    let far_next = state([0.95, -0.75, 0.85, -0.95], [0.6, -0.6, 0.3, -0.3]);
    let opposite_next = state([-0.85, 0.95, -0.95, 0.75], [-0.6, 0.3, -0.6, 0.6]);
    let mut iterate_won = (false, false);
    let mut checked = 0;
    for (x0, x, name) in [
        (&x_prev, &far, "small → far"),
        (&far, &opposite, "far → opposite"),
        (&opposite, &x_prev, "opposite → small"),
        (&far, &far_next, "far → near it"),
        (&opposite, &opposite_next, "opposite → near it"),
    ] {
        for cap in [1, 2, 4, 8] {
            let Some((jp, js, _)) = check_capped_step(x0, x, cap) else {
                eprintln!("  ({name}: solved within {cap})");
                continue;
            };
            checked += 1;
            eprintln!("  ({name})");
            if jp < js - 1e-9 * (1.0 + js.abs()) {
                iterate_won.0 = true;
            } else {
                iterate_won.1 = true;
            }
        }
    }
    assert!(checked >= 6, "{checked} capped cases");
    // The comparison mattered at least once (the iterate beat the shifted plan).
    assert!(iterate_won.1, "the shifted plan was never chosen");
    assert!(
        iterate_won.0,
        "the iterate never beat the shifted plan: the test is not exercising the choice"
    );
}

#[test]
fn capped_closed_loop_keeps_the_box_and_stays_finite() {
    // The paper's run with the cap forced to 1 on the nonlinear plant: 20 of 500 samples reach it;
    // every command must stay in the box.
    let data: &'static Data = Box::leak(Box::new(capped(1)));
    let mut c = runtime::controllers::SizedMpc::new(data, false);
    let s = common_loop::paper("mpc_dmax_1");
    let (t, m) = common_loop::run_with(&s, &mut c);
    let limited = common_loop::count_status(&t, "iteration_limit");
    let e = common_loop::final_error(&t);
    eprintln!(
        "cap 1 closed loop: {limited} of {} samples at the cap, statuses {:?}, final ‖x−xss‖ {e:.3e}, max |θ−θss| {:.4}",
        t.rows.len(),
        m.status_counts,
        m.max_angle_deviation_rad
    );
    assert!(limited > 0);
    // And it still converges as the uncapped loop does (measured 9.2e-3; closed_loop.rs
    // counts 0.02 as converged).
    assert!(e.is_finite() && e < 0.02, "final error {e}");
}
