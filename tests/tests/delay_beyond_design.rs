//! Graceful degradation past d_max (issue 14, defect 5), in closed loop against the
//! nonlinear grid: the paper's 0.1 rad scenario with a constant delay past d_max·T = 100 ms.
//! Before the fix every sample of a 105 ms delay was `stale`, the controller acted as open
//! loop and the grid was lost (final ‖x − x_ss‖ 2.8), while the same samples used ignoring
//! the delay converge (4.7e-2). Now the samples are used up to `MAX_AGE_FACTOR`·d_max·T
//! (`delay_beyond_design`) and refused beyond (`stale`). The whole curve from 0 to
//! 3·d_max·T is `runtime delay-curve` (BENCHMARKS.md).
//!
//! Numbers are printed: `cargo test -p e2e --test delay_beyond_design -- --nocapture`.

#![cfg(test)]

mod common_loop;

use common_loop::*;
use runtime::scenario::{ControllerChoice, Scenario};

/// `paper_delay_100ms.json` with another constant delay.
fn delayed(delay_s: f64, controller: ControllerChoice) -> Scenario {
    let text = include_str!("../../scenarios/paper_delay_100ms.json");
    let mut s: Scenario = serde_json::from_str(text).expect("scenario");
    s.measurement.delay_s = delay_s;
    s.controller = controller;
    s.name = format!("delay_{:.0}ms_{controller:?}", delay_s * 1e3);
    s
}

/// Converged as in `closed_loop.rs`: the 0.1 rad start is down to at most 0.02 at 10 s
/// (measured 5.4e-3 at 105 ms, 1.2e-2 at 150 ms).
const CONVERGED: f64 = 0.02;

#[test]
fn a_delay_of_105_ms_converges_with_the_generated_mpc() {
    let (t, m) = run(&delayed(0.105, ControllerChoice::Mpc));
    let (i, _) = run(&delayed(0.105, ControllerChoice::MpcIgnoringDelay));
    eprintln!(
        "{}: final {:.3e} (ignoring the delay {:.3e}); samples {:?}",
        t.name,
        final_error(&t),
        final_error(&i),
        m.sample_counts
    );
    assert_eq!(count_sample(&t, "delay_beyond_design"), t.rows.len());
    assert_eq!(count_status(&t, "solved"), t.rows.len());
    assert!(final_error(&t) < CONVERGED, "{}", final_error(&t));
    // Compensating beats ignoring the delay (4.7e-2).
    assert!(final_error(&t) < 0.5 * final_error(&i));
}

#[test]
fn past_d_max_up_to_the_bound_it_degrades_gracefully_then_refuses() {
    let d_max_s =
        generated::controller_f64::MAX_DELAY_SAMPLES as f64 * generated::controller_f64::DT_S;
    let bound_s = generated::mpc::MAX_AGE_FACTOR as f64 * d_max_s;
    for delay_s in [d_max_s, 0.15, bound_s] {
        let (t, m) = run(&delayed(delay_s, ControllerChoice::Mpc));
        let e = final_error(&t);
        eprintln!("{}: final {e:.3e}; samples {:?}", t.name, m.sample_counts);
        assert_eq!(count_status(&t, "solved"), t.rows.len(), "{}", t.name);
        // At most half the 0.1 rad start after 10 s (the criterion of `runtime delay-curve`,
        // with a margin). Not necessarily monotone in the delay: with the plant's DC circuit
        // 100 ms ends at 6.9e-3 and 150 ms at 6.3e-3 (the DC-voltage station's trim shapes
        // the transient); what must hold is that every age up to the bound still converges.
        assert!(e < 0.05, "{}: {e}", t.name);
    }
    // Beyond the bound the samples are refused: the controller predicts for K samples,
    // then holds u_ss, and the grid is lost as in open loop.
    let (t, m) = run(&delayed(bound_s + 0.005, ControllerChoice::Mpc));
    eprintln!(
        "{}: final {:.3e}; samples {:?}",
        t.name,
        final_error(&t),
        m.sample_counts
    );
    assert_eq!(count_sample(&t, "stale"), t.rows.len());
    assert!(final_error(&t) > 1.0);
}
