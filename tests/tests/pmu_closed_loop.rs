//! The paper's study from PMU phasors (issue 12): the controller fed by the generated
//! estimator (`generated::estimator`) on noisy, delayed, lossy PMU frames
//! (`runtime::pmu`), against the same runs with the ideal delayed state.
//!
//! Numbers are printed: `cargo test -p e2e --test pmu_closed_loop -- --nocapture`.

#![cfg(test)]

mod common_loop;

use common_loop::*;
use runtime::pmu::{PmuSpec, PmuStats};
use runtime::scenario::Scenario;
use runtime::sim::{self, Trace};

fn with_pmu(mut s: Scenario, spec: PmuSpec) -> Scenario {
    s.name = format!("{}_pmu", s.name);
    s.pmu = Some(spec);
    s
}

fn run_pmu(s: &Scenario) -> (Trace, PmuStats) {
    let v = variant(s);
    let mut c = controller(v, s.controller);
    let (trace, stats) = sim::simulate_with_pmu(&v.designed.design, s, c.as_mut())
        .unwrap_or_else(|e| panic!("{}: {e}", s.name));
    check_box(&trace);
    (trace, stats.expect("pmu stats"))
}

fn peak_angle(t: &Trace) -> f64 {
    let ng = t.x_ss.len() / 2;
    t.rows
        .iter()
        .flat_map(|r| (0..ng).map(move |g| (r.x[g] - t.x_ss[g]).abs()))
        .fold(0.0, f64::max)
}

#[test]
fn explore() {
    let ideal = paper("mpc_dmax_1");
    let (ti, _) = run(&ideal);
    let (tp, st) = run_pmu(&with_pmu(paper("mpc_dmax_1"), PmuSpec::default()));
    eprintln!(
        "ideal final {:.3e} peak {:.3e}; pmu final {:.3e} peak {:.3e}; stats {st:?}",
        final_error(&ti),
        peak_angle(&ti),
        final_error(&tp),
        peak_angle(&tp)
    );
    let mut counts = std::collections::BTreeMap::new();
    for r in &tp.rows {
        *counts.entry((r.status, r.sample)).or_insert(0) += 1;
    }
    eprintln!("{counts:?}");
}
