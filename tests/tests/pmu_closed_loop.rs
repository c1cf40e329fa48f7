//! The paper's study from PMU phasors (issue 12): the controller fed by the generated
//! estimator (`generated::estimator`) on noisy, delayed, lossy PMU frames
//! (`runtime::pmu`), against the same runs with the ideal delayed state; and the
//! estimator against the plant's true states, open and closed loop.
//!
//! Numbers are printed: `cargo test -p e2e --test pmu_closed_loop -- --nocapture`.

#![cfg(test)]

mod common_loop;

use common_loop::*;
use runtime::pmu::{PmuSpec, PmuStats};
use runtime::scenario::Scenario;
use runtime::sim::{self, Trace};

fn run_pmu(s: &Scenario) -> (Trace, PmuStats) {
    let v = variant(s);
    let mut c = controller(v, s.controller);
    let (trace, stats) = sim::simulate_with_pmu(&v.designed.design, s, c.as_mut())
        .unwrap_or_else(|e| panic!("{}: {e}", s.name));
    check_box(&trace);
    (trace, stats.expect("pmu stats"))
}

fn pmu_run(name: &str) -> Scenario {
    runtime::paper_pmu::runs()
        .into_iter()
        .find(|r| r.scenario.name == name)
        .unwrap_or_else(|| panic!("no PMU run {name}"))
        .scenario
}

fn peak_angle(t: &Trace) -> f64 {
    let ng = t.x_ss.len() / 2;
    t.rows
        .iter()
        .flat_map(|r| (0..ng).map(move |g| (r.x[g] - t.x_ss[g]).abs()))
        .fold(0.0, f64::max)
}

/// The design's steady-state posterior standard deviation of each angle estimate, rad:
/// sqrt(diag((I − K C) P)) with the noise model of `measurement` (1 % TVE, 5 mHz).
fn posterior_angle_std() -> Vec<f64> {
    let e = &design(None).designed.estimator;
    let n = e.p.nrows();
    let post = (nalgebra::DMatrix::identity(n, n) - &e.gain * &e.c) * &e.p;
    (0..n / 2).map(|g| post[(g, g)].sqrt()).collect()
}

fn counts(t: &Trace) -> std::collections::BTreeMap<(&'static str, &'static str), usize> {
    let mut c = std::collections::BTreeMap::new();
    for r in &t.rows {
        *c.entry((r.status, r.sample)).or_insert(0) += 1;
    }
    c
}

/// The worst-case angle error of a single machine frame at the design's TVE, rad: a TVE ε
/// on V and on I moves E' = V + Z I by at most ε(|V| + |Z I|), i.e. its angle by about
/// ε(|V| + |Z I|)/|E| ≤ 2√2 · (the row's noise standard deviation ε√(|V|² + |Z I|²)/(2|E|)).
fn single_frame_angle_bound(tve_scale: f64) -> f64 {
    let e = &design(None).designed.estimator;
    let worst_std = (0..e.n_pmu())
        .filter(|p| matches!(e.pmus[*p].target, generator::grid::PmuTarget::Machine(_)))
        .map(|p| e.noise_std[2 * p])
        .fold(0.0, f64::max);
    2.0 * 2f64.sqrt() * worst_std * tve_scale
}

/// Converged as in `closed_loop.rs`: the 0.1 rad start is down to at most 0.02 at 10 s.
const CONVERGED: f64 = 0.02;

/// The estimator against the plant's true states, open loop (2 s of the unstable grid with
/// constant injections) and closed loop (the paper's run): the RMS angle error is within
/// twice the design's posterior standard deviation, and no error exceeds what a single
/// frame's TVE can cause; without noise the error is a small fraction of that.
#[test]
fn estimates_follow_the_plant_within_the_noise_bounds() {
    let sigma = posterior_angle_std().into_iter().fold(0.0, f64::max);
    let bound = single_frame_angle_bound(1.0);
    let mut open = paper("open_loop");
    open.duration_s = 2.0;
    open.pmu = Some(PmuSpec::default());
    let (to, so) = run_pmu(&open);
    let (tc, sc) = run_pmu(&pmu_run("pmu_mpc_dmax_1"));
    let mut quiet = pmu_run("pmu_mpc_dmax_1");
    quiet.pmu = Some(PmuSpec {
        tve_pct: 0.0,
        frequency_error_mhz: 0.0,
        rocof_error_hz_s: 0.0,
        ..PmuSpec::default()
    });
    let (_, sq) = run_pmu(&quiet);
    for (name, s) in [("open loop", &so), ("closed loop", &sc), ("no noise", &sq)] {
        eprintln!(
            "{name}: angle error RMS {:.2e} max {:.2e} rad (σ_post {sigma:.2e}, single-frame bound {bound:.2e}); speed error max {:.3} rad/s; max age {:.3} s",
            s.rms_angle_error_rad, s.max_angle_error_rad, s.max_speed_error_rad_s, s.max_age_s
        );
    }
    assert!(
        final_error(&to) > 0.1,
        "the open-loop grid drifts away: {}",
        final_error(&to)
    );
    assert!(final_error(&tc) < CONVERGED, "{}", final_error(&tc));
    for s in [&so, &sc] {
        assert!(s.rms_angle_error_rad <= 2.0 * sigma, "{s:?}");
        assert!(s.max_angle_error_rad <= bound, "{s:?}");
        assert!(s.frames_by_status[0] > 0);
        assert_eq!(s.frames_by_status[1..].iter().sum::<u64>(), 0, "{s:?}");
    }
    assert!(
        sq.rms_angle_error_rad < 0.25 * sc.rms_angle_error_rad,
        "{sq:?}"
    );
    // Age: the frames' delay (20 ms + ≤ 10 ms jitter) rounded up to whole samples.
    assert!(sc.max_age_s <= 0.04 + 1e-12, "{sc:?}");
}

/// The paper's run from PMUs at 1 % and 3 % TVE, with G1's PMU failed for 2 s and with a
/// burst of 10 lost frames: each converges like the ideal run (final ‖x − x_ss‖ < 0.02,
/// ideal 9.7e-3), the peak angle deviation is the initial 0.1 rad, the box holds.
#[test]
fn the_paper_run_from_pmus_converges_in_every_variant() {
    let (ti, _) = run(&paper("mpc_dmax_1"));
    let ideal = final_error(&ti);
    for (name, tve_scale) in [
        ("pmu_mpc_dmax_1", 1.0),
        ("pmu_tve3_mpc_dmax_1", 3.0),
        ("pmu_g1_lost_2s_mpc_dmax_1", 1.0),
        ("pmu_burst_mpc_dmax_1", 1.0),
    ] {
        let (t, s) = run_pmu(&pmu_run(name));
        let e = final_error(&t);
        eprintln!(
            "{name}: final {e:.3e} (ideal {ideal:.3e}), peak {:.4} rad, angle error max {:.2e} RMS {:.2e}, lost frames {}, {:?}",
            peak_angle(&t),
            s.max_angle_error_rad,
            s.rms_angle_error_rad,
            s.frames_lost,
            counts(&t)
        );
        assert!(e < CONVERGED, "{name}: {e}");
        assert!((peak_angle(&t) - peak_angle(&ti)).abs() < 1e-9, "{name}");
        assert!(
            s.max_angle_error_rad <= single_frame_angle_bound(tve_scale),
            "{name}: {s:?}"
        );
        match name {
            "pmu_g1_lost_2s_mpc_dmax_1" => {
                // 2 s at 50 fps of one PMU; the other PMUs' stamps wait, then go partial.
                assert_eq!(s.frames_lost, 100);
                assert!(s.max_age_s > 0.04 && s.max_age_s <= 0.06 + 1e-12, "{s:?}");
            }
            "pmu_burst_mpc_dmax_1" => {
                assert_eq!(s.frames_lost, 60);
                // More than K = 5 samples without a new estimate: predicted, then u_ss.
                let c = counts(&t);
                assert_eq!(c.get(&("predicted", "lost")), Some(&5), "{c:?}");
                assert!(
                    c.get(&("fallback_steady", "lost")).copied().unwrap_or(0) > 3,
                    "{c:?}"
                );
            }
            _ => assert_eq!(s.frames_lost, 0),
        }
    }
}

/// The bus-8 fault (100 ms) from PMUs whose frames arrive 70–80 ms late (the ideal run:
/// 100 ms): the estimator keeps every frame (none stale: a time stamp waits for its
/// frames), and the run ends where the ideal one does (final ‖x − x_ss‖ within 25 % of it).
#[test]
fn the_fault_from_pmus_ends_like_the_ideal_run() {
    let (ti, _) = run(&paper("fault_bus8_100ms"));
    let (t, s) = run_pmu(&pmu_run("pmu_fault_bus8_100ms"));
    let (e, ei) = (final_error(&t), final_error(&ti));
    eprintln!(
        "fault: final {e:.3e} (ideal {ei:.3e}), peak {:.4} (ideal {:.4}); {s:?}",
        peak_angle(&t),
        peak_angle(&ti)
    );
    assert_eq!(s.frames_by_status[0] as usize + 30, s.frames_sent, "{s:?}");
    assert!((e - ei).abs() < 0.25 * ei, "{e} vs {ei}");
}
