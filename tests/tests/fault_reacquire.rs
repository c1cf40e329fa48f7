//! No lock-out (issue 14, defect 4): after a bus-8 fault cleared at 350 or 500 ms the
//! machines drift together by many turns. The generated controller must keep using the
//! samples (its gate accepts any angle up to `ANGLE_PLAUSIBLE_RAD` = 10⁴ rad, relative turns
//! reduced by `generated::mpc::unwrap_angles`) and do what the clarabel MPC, which has no
//! plausibility gate, does on the same scenario. Before the fix every sample after the drift
//! passed π was `invalid` and the controller sat in `fallback_steady`, while the clarabel MPC
//! (on the plant of the time, with ideal converters) recovered to 0.3–0.7.
//!
//! With the plant's DC circuit (issue 15) these faults trip the link on U_DC (the MPC's CCT
//! at bus 8 is now about 195 ms, `docs/sweep/`), and then both controllers lose the grid:
//! the test therefore checks that nothing is rejected and that the generated MPC follows the
//! gate-free clarabel MPC to the end, not that the grid comes back.
//!
//! Numbers are printed: `cargo test -p e2e --test fault_reacquire -- --nocapture`.

#![cfg(test)]

mod common_loop;

use common_loop::*;
use runtime::scenario::{ControllerChoice, Fault, Scenario};
use runtime::sim::Trace;

/// The shipped scenario `fault_bus8_100ms.json` with the fault lasting `duration_s`.
fn fault(duration_s: f64, controller: ControllerChoice) -> Scenario {
    let text = include_str!("../../scenarios/fault_bus8_100ms.json");
    let mut s: Scenario = serde_json::from_str(text).expect("scenario");
    s.controller = controller;
    s.name = format!("bus8_{:.0}ms_{controller:?}", duration_s * 1e3);
    for f in s.faults.iter_mut() {
        if let Fault::BusFault { duration_s: d, .. } = f {
            *d = duration_s;
        }
    }
    s
}

/// ‖x − x_ss‖ in the relative-angle sense: the angle deviations with their mean removed,
/// and the speeds (a common rotation of all machines is not counted).
fn relative_error(x: &[f64], x_ss: &[f64]) -> f64 {
    let ng = x_ss.len() / 2;
    let dev: Vec<f64> = x.iter().zip(x_ss.iter()).map(|(a, b)| a - b).collect();
    let mean = dev.iter().take(ng).sum::<f64>() / ng as f64;
    dev.iter()
        .enumerate()
        .map(|(i, d)| if i < ng { d - mean } else { *d })
        .map(|d| d * d)
        .sum::<f64>()
        .sqrt()
}

/// The largest common drift of the angles from x_ss, rad.
fn max_common_drift(t: &Trace) -> f64 {
    let ng = t.x_ss.len() / 2;
    t.rows
        .iter()
        .map(|r| ((0..ng).map(|i| r.x[i] - t.x_ss[i]).sum::<f64>() / ng as f64).abs())
        .fold(0.0, f64::max)
}

#[test]
fn generated_mpc_reacquires_after_a_common_drift_past_pi() {
    for duration_s in [0.35, 0.5] {
        let (g, gm) = run(&fault(duration_s, ControllerChoice::Mpc));
        let (r, _) = run(&fault(duration_s, ControllerChoice::Clarabel));
        let (ge, re) = (
            relative_error(&g.x_final, &g.x_ss),
            relative_error(&r.x_final, &r.x_ss),
        );
        eprintln!(
            "{}: common drift up to {:.2} rad; final ‖x−xss‖ {:.3e} (relative {:.3e}); clarabel {:.3e} (relative {:.3e}); statuses {:?}, samples {:?}",
            g.name,
            max_common_drift(&g),
            final_error(&g),
            ge,
            final_error(&r),
            re,
            gm.status_counts,
            gm.sample_counts
        );
        // The scenario is the lock-out case: the machines drift together by more than π.
        assert!(max_common_drift(&g) > std::f64::consts::PI, "{}", g.name);
        // Every sample is used and every command optimal: never `fallback_steady` or
        // `invalid`, from the fault to the end of the run.
        assert_eq!(count_sample(&g, "fresh"), g.rows.len(), "{}", g.name);
        assert_eq!(count_status(&g, "solved"), g.rows.len(), "{}", g.name);
        // As the clarabel MPC (which has no plausibility gate) on the same scenario: the
        // same trajectory to the end, whatever the outcome.
        let gap = (0..g.x_final.len())
            .map(|i| (g.x_final[i] - r.x_final[i]).abs())
            .fold(0.0, f64::max);
        assert!(
            gap <= 1e-3 * (1.0 + final_error(&r)),
            "{}: final state differs from clarabel's by {gap}",
            g.name
        );
    }
}

#[test]
fn open_loop_loses_the_grid_after_the_same_faults() {
    // The faults are severe: without the controller the grid does not come back.
    for duration_s in [0.35, 0.5] {
        let (t, _) = run(&fault(duration_s, ControllerChoice::OpenLoop));
        let e = relative_error(&t.x_final, &t.x_ss);
        eprintln!("{}: final relative error {e:.3e}", t.name);
        assert!(final_error(&t) > 10.0, "{}", t.name);
    }
}
