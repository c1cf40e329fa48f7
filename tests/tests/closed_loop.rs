//! The generated controller in closed loop against the nonlinear grid (`runtime::sim`), on
//! the paper's study (`runtime::paper::scenarios`, §IV) and variants.
//!
//! Designs (~1–3 s each) are computed once per binary (`common_loop::design`) and every run
//! calls `runtime::sim::simulate` with the controller `runtime::run_scenario` would build.
//! Every run also checks, at every sample, that the applied input and the command stay in
//! the ±2.9 pu box (`common_loop::check_box`).
//!
//! Numbers are printed: `cargo test -p e2e --test closed_loop -- --nocapture`.

#![cfg(test)]

mod common_loop;

use common_loop::*;
use runtime::metrics::Metrics;
use runtime::scenario::{ControllerChoice, Fault, Scenario};
use runtime::sim::Trace;

/// ‖x(10 s) − x_ss‖₂ (rad, rad/s) that counts as converged. Q̄ = diag(0, I) penalises only
/// speeds, so the angles return slowly (LQR spectral radius 0.999 per 20 ms sample; the
/// paper's run needs ~30 s to settle to 2 %, see `paper.rs` `mpc_dmax_1_30s`). From the
/// 0.1 rad start the error after 10 s is 5–8e-3, against 2.8 in the open loop; 0.02 leaves
/// a margin of ~2.5× and is still 5× below the initial 0.1.
const CONVERGED: f64 = 0.02;

/// And the error must still be shrinking: e(10 s) < ½·e(5 s) (measured ≈ 0.12–0.17).
const SHRINK_5_TO_10_S: f64 = 0.5;

fn show(t: &Trace, m: &Metrics) {
    eprintln!(
        "{}: max |θ−θss| {:.4} rad, bound violation {:.2e} rad, e(5 s) {:.3e}, final {:.3e}, \
         Σ‖x−xss‖²T {:.4}, statuses {:?}, samples {:?}, loop {:.0} ms",
        t.name,
        m.max_angle_deviation_rad,
        m.angle_bound_violation_rad,
        error_at(t, 5.0),
        final_error(t),
        cost(t),
        m.status_counts,
        m.sample_counts,
        t.loop_time_s * 1e3
    );
}

fn assert_converged(t: &Trace) {
    let (e5, e) = (error_at(t, 5.0), final_error(t));
    assert!(e < CONVERGED, "{}: final ‖x−xss‖ = {e}", t.name);
    assert!(
        e < SHRINK_5_TO_10_S * e5,
        "{}: e(10 s) = {e} vs e(5 s) = {e5}",
        t.name
    );
}

#[test]
fn open_loop_leaves_the_equilibrium() {
    let (t, m) = run(&paper("open_loop"));
    show(&t, &m);
    let leave = t
        .rows
        .iter()
        .find(|r| (0..4).any(|i| (r.x[i] - t.x_ss[i]).abs() > 0.5))
        .map(|r| r.t_s);
    eprintln!("open loop: |θ−θss| first exceeds 0.5 rad at t = {leave:?} s");
    // The operating point is unstable (a real eigenvalue ≈ +0.61 1/s): constant u_ss lets
    // the 0.1 rad perturbation grow far past 0.5 rad within the 10 s.
    assert!(m.max_angle_deviation_rad > 0.5);
    assert!(final_error(&t) > 1.0);
}

#[test]
fn mpc_converges_for_each_angle_bound() {
    for (name, d) in [
        ("mpc_dmax_1", 1.0),
        ("mpc_dmax_0.2", 0.2),
        ("mpc_dmax_0.1", 0.1),
    ] {
        let s = paper(name);
        assert_eq!(s.design.angle_max_rad.unwrap_or(1.0), d);
        let (t, m) = run(&s);
        show(&t, &m);
        assert_eq!(t.angle_max_rad, Some(d));
        assert_converged(&t);
        assert_eq!(m.status_counts.get("solved"), Some(&t.rows.len()));
        // From θ₁ − θ₁,ss = 0.1 rad no bound ≥ 0.1 rad is violated after the first sample.
        assert!(m.angle_bound_violation_rad < ANGLE_BOUND_TOL, "{name}");
    }
}

#[test]
fn mpc_converges_for_each_delay() {
    for (name, tau) in [
        ("mpc_dmax_1", 0.0),
        ("mpc_delay_20ms", 0.02),
        ("mpc_delay_100ms", 0.1),
    ] {
        let s = paper(name);
        assert_eq!(s.measurement.delay_s, tau);
        let (t, m) = run(&s);
        show(&t, &m);
        assert_converged(&t);
        assert_eq!(m.status_counts.get("solved"), Some(&t.rows.len()));
        assert_eq!(m.sample_counts.get("fresh"), Some(&t.rows.len()));
    }
}

/// How far the nonlinear plant may go past the (soft) angle bound δ_max. The bound is
/// imposed on the linear prediction model; the plant differs from it by terms of second
/// order in the deviation (a few per cent at 0.2 rad), so a small overshoot measures the
/// model mismatch. 0.01 rad is 5 % of δ_max = 0.2 rad (measured 4.4e-5 rad).
const ANGLE_BOUND_TOL: f64 = 0.01;

#[test]
fn angle_bound_binds_after_a_speed_kick() {
    let (free, mf) = run(&paper("kick_mpc_dmax_1"));
    let (b02, m02) = run(&paper("kick_mpc_dmax_0.2"));
    let (b01, m01) = run(&paper("kick_mpc_dmax_0.1"));
    let (open, mo) = run(&paper("kick_open_loop"));
    for (t, m) in [(&free, &mf), (&b02, &m02), (&b01, &m01), (&open, &mo)] {
        show(t, m);
    }
    // The input box binds in these runs (so the box check of every sample is not vacuous).
    let max_u = free
        .rows
        .iter()
        .chain(b01.rows.iter())
        .flat_map(|r| r.u.iter())
        .fold(0.0f64, |a, u| a.max(u.abs()));
    assert!((max_u - BOX_PU).abs() < 1e-12, "max |u| = {max_u}");
    // Without a binding bound the kick takes θ past 0.2 rad: both tighter bounds bind.
    assert!(mf.max_angle_deviation_rad > 0.2 + 0.01);
    assert_eq!(mf.angle_bound_violation_rad, 0.0);
    // δ_max = 0.2 rad is held up to the model mismatch.
    assert!(m02.angle_bound_violation_rad < ANGLE_BOUND_TOL);
    assert!(m02.max_angle_deviation_rad < mf.max_angle_deviation_rad);
    // δ_max = 0.1 rad cannot be held from θ₁ = 0.1 rad, θ̇₁ = +1 rad/s: the start is already
    // on the bound and moving out. The paper's controller (no (9)) drives all four current
    // components to the box and commands more imbalance than the DC-voltage station can
    // take up there (its trim is clipped to the box): U_DC falls below the under-voltage
    // threshold, the link trips, and without it the grid loses synchronism. This is the
    // DC study's finding (`runtime paper`, summary.md), kept here as a regression check.
    let excess_free = mf.max_angle_deviation_rad - 0.1;
    let excess_open = mo.max_angle_deviation_rad - 0.1;
    eprintln!(
        "δ_max = 0.1 from the kick, paper's controller: trips {:?}, max |θ−θss| {:.3} rad",
        m01.dc_trips, m01.max_angle_deviation_rad
    );
    assert_eq!(m01.dc_trips.len(), 1, "{:?}", m01.dc_trips);
    assert_eq!(m01.dc_trips[0].kind, "under_voltage");
    assert!(m01.max_angle_deviation_rad > 1.0);
    // With (9) (the default design) the link stays in and the controller does what the
    // bound asks: the overshoot is well below that of the δ_max = 1 run (0.06 vs 0.12 rad
    // past 0.1 rad: factor 0.6 allowed), tiny next to the open loop's, and once the kick's
    // energy is spent (t ≥ 1.2 s) the bound holds up to the model mismatch.
    let with_balance = |name: &str| {
        let mut s = paper(name);
        s.design.dc_power_balance = Some(true);
        let (t, m) = runtime::run_scenario(GRID, &s).expect("run with (9)");
        check_box(&t);
        show(&t, &m);
        (t, m)
    };
    let (b01, m01) = with_balance("kick_mpc_dmax_0.1");
    let start: Vec<f64> = b01
        .rows
        .iter()
        .take_while(|r| r.t_s < 0.1 - 1e-9)
        .flat_map(|r| r.command.iter().map(|u| u.abs()))
        .collect();
    let at_box = start.iter().filter(|u| **u > BOX_PU - 1e-9).count();
    let k_late = b01.rows.iter().position(|r| r.t_s >= 1.2).expect("1.2 s");
    let late = max_angle_deviation(&b01, k_late) - 0.1;
    eprintln!(
        "δ_max = 0.1 from the kick, with (9): violation {:.4} rad (δ_max = 1 run: {excess_free:.4} past \
         0.1 rad, open loop {excess_open:.3}); {at_box}/{} command components at the box in the \
         first 0.1 s; after 1.2 s: {late:.4} rad past the bound; trips {:?}",
        m01.angle_bound_violation_rad,
        start.len(),
        m01.dc_trips
    );
    assert!(m01.dc_trips.is_empty());
    assert!(at_box > 0, "the controller is not at its limit");
    assert!(m01.angle_bound_violation_rad < 0.6 * excess_free);
    assert!(m01.angle_bound_violation_rad < 0.05 * excess_open);
    assert!(m01.max_angle_deviation_rad < m02.max_angle_deviation_rad);
    assert!(late < ANGLE_BOUND_TOL, "after 1.2 s: {late}");
}

/// Delay compensation must be at least as good as ignoring a 100 ms delay; it should in
/// fact nearly recover the delay-free loop: its Σ‖x−xss‖²T within 10 % of the 0-delay run's
/// (measured +2.7 %, while ignoring the delay costs +48 %).
const COMPENSATED_COST_VS_NO_DELAY: f64 = 1.10;

#[test]
fn delay_compensation_beats_ignoring_the_delay() {
    let (none, _) = run(&paper("mpc_dmax_1"));
    let (comp, mc) = run(&paper("mpc_delay_100ms"));
    let (ign, mi) = run(&paper("mpc_ignoring_delay_100ms"));
    show(&comp, &mc);
    show(&ign, &mi);
    let (c0, cc, ci) = (cost(&none), cost(&comp), cost(&ign));
    eprintln!(
        "Σ‖x−xss‖²T: no delay {c0:.4}, 100 ms compensated {cc:.4}, ignored {ci:.4}; final \
         {:.2e} vs {:.2e}",
        final_error(&comp),
        final_error(&ign)
    );
    assert!(cc <= ci, "compensated {cc} vs ignored {ci}");
    assert!(final_error(&comp) <= final_error(&ign));
    assert!(cc <= COMPENSATED_COST_VS_NO_DELAY * c0);
}

/// The generated solver and clarabel solve the same QP each sample (clarabel to 1e-10, the
/// dual active-set solver exactly up to rounding), so the loops may differ only by solver
/// tolerance amplified by the plant's unstable mode: 1e-6 (rad and rad/s) on every sample
/// of a 10 s run (measured 1e-9 to 1e-8).
const GENERATED_VS_CLARABEL: f64 = 1e-6;
/// The commands, pu: a single QP's ũ₀ agrees to 1e-6 (`generated_vs_clarabel.rs`), and the
/// loops' state difference enters through the feedback gain; 1e-5 pu (measured ≤ 4.4e-7).
const GENERATED_VS_CLARABEL_U_PU: f64 = 1e-5;

#[test]
fn generated_controller_matches_clarabel_in_closed_loop() {
    // The paper's run, a run where the angle bound and the box are active, and one with a
    // 100 ms delay and 20 % lost samples (delay compensation and prediction on both sides).
    for name in ["mpc_dmax_1", "kick_mpc_dmax_0.2", "lossy_20pct_delay_100ms"] {
        let s = paper(name);
        let (g, _) = run(&s);
        let mut sc = s.clone();
        sc.controller = ControllerChoice::Clarabel;
        let (c, _) = run(&sc);
        assert_eq!(g.rows.len(), c.rows.len());
        let mut dx = 0.0f64;
        let mut du = 0.0f64;
        for (a, b) in g.rows.iter().zip(c.rows.iter()) {
            assert_eq!((a.status, a.sample), (b.status, b.sample), "t = {}", a.t_s);
            for (p, q) in a.x.iter().zip(b.x.iter()) {
                dx = dx.max((p - q).abs());
            }
            for (p, q) in a.command.iter().zip(b.command.iter()) {
                du = du.max((p - q).abs());
            }
        }
        eprintln!(
            "{name}: generated vs clarabel: max |Δx| {dx:.2e}, max |Δu| {du:.2e} pu \
             (loops {:.0} ms / {:.0} ms)",
            g.loop_time_s * 1e3,
            c.loop_time_s * 1e3
        );
        assert!(dx < GENERATED_VS_CLARABEL, "{name}: {dx}");
        assert!(du < GENERATED_VS_CLARABEL_U_PU, "{name}: {du}");
    }
}

/// Angles stay within the controller's δ_max = 1 rad through the fault (measured 0.46 rad).
const FAULT_SWING_MAX_RAD: f64 = 1.0;
/// Relative angles θ_i − θ₁ end within 0.1 rad of their equilibrium differences after 20 s
/// (measured ~0.05 rad: the inter-area mode returns slowly since angles are not penalised).
const FAULT_RELATIVE_END_RAD: f64 = 0.1;

#[test]
fn three_phase_fault_cleared_after_100ms_is_survived() {
    let s = paper("fault_bus8_100ms");
    assert_eq!(s.measurement.delay_s, 0.1);
    assert!(matches!(
        s.faults.as_slice(),
        [Fault::BusFault { bus: 8, duration_s, .. }] if *duration_s == 0.1
    ));
    let (t, m) = run(&s);
    show(&t, &m);
    let ng = t.x_ss.len() / 2;
    let relative = |x: &[f64]| {
        (1..ng)
            .map(|i| ((x[i] - x[0]) - (t.x_ss[i] - t.x_ss[0])).abs())
            .fold(0.0, f64::max)
    };
    let speeds = |x: &[f64]| x[ng..].iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let peak = t
        .rows
        .iter()
        .map(|r| error(&r.x, &t.x_ss))
        .fold(0.0, f64::max);
    let k10 = t.rows.iter().position(|r| r.t_s >= 10.0).expect("10 s");
    let (e10, e_end) = (error(&t.rows[k10].x, &t.x_ss), final_error(&t));
    let (rel10, rel_end) = (relative(&t.rows[k10].x), relative(&t.x_final));
    eprintln!(
        "fault: peak ‖x−xss‖ {peak:.3}, at 10 s {e10:.3}, at 20 s {e_end:.3}; relative angles \
         off by {rel10:.3} rad at 10 s, {rel_end:.3} rad at 20 s; max |θ̇| at 20 s {:.4} rad/s",
        speeds(&t.x_final)
    );
    assert!(m.max_angle_deviation_rad < FAULT_SWING_MAX_RAD);
    assert!(rel_end < FAULT_RELATIVE_END_RAD && rel_end < rel10);
    assert!(e_end < 0.2 * peak && e_end < e10);
    // The machines are back in synchronism (speeds ~0; 0.02 rad/s ≈ 0.003 Hz).
    assert!(speeds(&t.x_final) < 0.02);
    assert!(
        t.rows
            .iter()
            .all(|r| r.status == "solved" || r.status == "predicted")
    );
}

#[test]
fn lost_samples_are_bridged() {
    // 20 % of the samples lost independently, with a 100 ms delay.
    let (t, m) = run(&paper("lossy_20pct_delay_100ms"));
    show(&t, &m);
    let lost = count_sample(&t, "lost");
    assert!(lost > 50, "{lost} lost of {}", t.rows.len());
    assert_eq!(count_status(&t, "predicted"), lost);
    assert_eq!(count_status(&t, "fallback_steady"), 0);
    assert_converged(&t);
    // A burst of 8 lost samples (> K = 5) from t = 2 s: 5 predicted, then u_ss for 3.
    let mut s = paper("mpc_delay_100ms");
    s.name = "burst_8_at_2s".into();
    s.measurement.loss_bursts = vec![(2.0, 8)];
    let (t, m) = run(&s);
    show(&t, &m);
    let k0 = t
        .rows
        .iter()
        .position(|r| r.t_s >= 2.0 - 1e-9)
        .expect("2 s");
    let k_max = generated::controller_f64::DATA.max_lost_samples as usize;
    assert_eq!(k_max, 5);
    for (j, r) in t.rows[k0..k0 + 8].iter().enumerate() {
        assert_eq!(r.sample, "lost");
        if j < k_max {
            assert_eq!(r.status, "predicted", "burst sample {j}");
        } else {
            assert_eq!(r.status, "fallback_steady", "burst sample {j}");
            assert_eq!(r.command, t.u_ss);
        }
    }
    assert_eq!(count_sample(&t, "lost"), 8);
    assert_eq!(t.rows[k0 + 8].status, "solved");
    assert_converged(&t);
}

#[test]
fn time_varying_delay() {
    let v = design(None);
    let disc = &v.designed.design.discrete;
    let (dt, ns, d_max) = (disc.dt_s, disc.subsample_steps, disc.max_delay_samples);
    // Delay uniform in [0, 100 ms] drawn independently per sample: a sample can be older
    // than the one used before it (reordering). The controller then treats it as lost
    // (`out_of_order`) and predicts; every other sample is `fresh` (none stale: τ ≤ d_max·T).
    let mut s = paper("mpc_dmax_1");
    s.name = "jitter_0_100ms".into();
    s.measurement.delay_jitter_s = 0.1;
    let mut rec = Recorder::new(controller(v, ControllerChoice::Mpc));
    let (t, m) = run_with(&s, &mut rec);
    show(&t, &m);
    // The expected classification, from the delivered ages: a sample is fresh iff its
    // measurement instant (on the sub-sample grid) is newer than the last one used.
    let mut last: Option<(usize, usize)> = None; // (sample k, age in sub-samples)
    let (mut fresh, mut reordered) = (0, 0);
    for (k, (r, tau)) in t.rows.iter().zip(rec.ages_s.iter()).enumerate() {
        let n = (tau / dt * ns as f64 + 0.5).floor() as usize;
        assert!(*tau <= 0.1 && n <= d_max * ns);
        let older = last.is_some_and(|(kl, nl)| n >= nl + ns * (k - kl));
        if older {
            assert_eq!(
                (r.sample, r.status),
                ("out_of_order", "predicted"),
                "k = {k}"
            );
            reordered += 1;
        } else {
            assert_eq!((r.sample, r.status), ("fresh", "solved"), "k = {k}");
            last = Some((k, n));
            fresh += 1;
        }
    }
    eprintln!("jitter [0, 100] ms: {fresh} fresh, {reordered} out of order");
    assert!(fresh > t.rows.len() / 2);
    assert_converged(&t);
    // A jitter that never reorders (τ in [60, 75] ms, consecutive ages differ < T): every
    // sample is fresh and solved.
    let mut s = paper("mpc_dmax_1");
    s.name = "jitter_60_75ms".into();
    s.measurement.delay_s = 0.06;
    s.measurement.delay_jitter_s = 0.015;
    let (t, m) = run(&s);
    show(&t, &m);
    assert_eq!(m.sample_counts.get("fresh"), Some(&t.rows.len()));
    assert_eq!(m.status_counts.get("solved"), Some(&t.rows.len()));
    assert_converged(&t);
}

#[test]
fn every_scenario_file_parses() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let grid = generator::grid::Grid::from_json(GRID).expect("grid");
    let mut files: Vec<_> = std::fs::read_dir(root.join("scenarios"))
        .expect("scenarios/")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    files.sort();
    let check = |what: &str, text: &str| {
        let s: Scenario = serde_json::from_str(text).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert!(!s.name.is_empty() && s.duration_s > 0.0, "{what}");
        let substeps = 0.02 / s.plant_step_s;
        assert!(
            (substeps - substeps.round()).abs() < 1e-9,
            "{what}: plant step"
        );
        for f in &s.faults {
            match f {
                Fault::BusFault { bus, .. } => {
                    assert!(grid.buses.iter().any(|b| b.id == *bus), "{what}: bus {bus}")
                }
                Fault::LineTrip { line, .. } => assert!(*line < grid.lines.len(), "{what}"),
            }
        }
        eprintln!(
            "{what}: {} ({:?}, {} s)",
            s.name, s.controller, s.duration_s
        );
    };
    for p in &files {
        let text = std::fs::read_to_string(p).expect("read");
        check(&p.display().to_string(), &text);
    }
    assert!(files.len() >= 4, "{files:?}");
    // Every ```json block of docs/scenarios.md is a valid scenario too.
    let doc = std::fs::read_to_string(root.join("docs/scenarios.md")).expect("docs");
    let mut blocks = 0;
    for (k, part) in doc.split("```json").skip(1).enumerate() {
        let block = part.split("```").next().expect("closed block");
        check(&format!("docs/scenarios.md block {k}"), block);
        blocks += 1;
    }
    assert!(blocks >= 1);
}
