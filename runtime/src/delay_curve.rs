//! The delay curve: how the closed loop degrades as the measurement delay grows past the
//! design's d_max (`runtime delay-curve SCENARIO.json --out DIR`).
//!
//! The base scenario is run with a constant delay τ = 0, T/S, 2T/S, … 3·d_max·T (S =
//! `subsample_steps`), and with a uniformly jittered delay τ ∈ [0, J) for J = 0, T, 2T, …
//! 3·d_max·T, each with the generated MPC and with the same MPC told every sample is fresh
//! (no delay compensation). A run *converged* when its final error ‖x(t_end) − x_ss‖ is at
//! most half the initial one.

use serde::Serialize;

use crate::RuntimeError;
use crate::scenario::{ControllerChoice, Scenario};

/// A run converged when its final error is at most this fraction of the initial one.
pub const CONVERGED_FRACTION: f64 = 0.5;

/// One point of the curve.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CurvePoint {
    /// `constant` (τ = `delay_s`) or `jitter` (τ uniform in [0, `jitter_s`)).
    pub kind: &'static str,
    /// Constant part of the delay, s.
    pub delay_s: f64,
    /// Width of the uniform jitter, s.
    pub jitter_s: f64,
    /// ‖x(0) − x_ss‖ (rad, rad/s mixed).
    pub initial_error: f64,
    /// ‖x(t_end) − x_ss‖ with the generated MPC.
    pub final_error: f64,
    /// `final_error ≤ CONVERGED_FRACTION · initial_error`.
    pub converged: bool,
    /// ‖x(t_end) − x_ss‖ with the generated MPC ignoring the delay (age 0 for every sample).
    pub final_error_ignoring_delay: f64,
    /// The same criterion for that run.
    pub converged_ignoring_delay: bool,
    /// Samples used fresh (τ ≤ d_max·T) by the generated MPC.
    pub fresh: usize,
    /// Samples used past d_max (`delay_beyond_design`).
    pub beyond_design: usize,
    /// Samples refused as stale (older than the acceptance bound).
    pub stale: usize,
    /// Samples out of order (older than the last one used; jitter only).
    pub out_of_order: usize,
}

fn error(x: &[f64], x_ss: &[f64]) -> f64 {
    x.iter()
        .zip(x_ss.iter())
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt()
}

/// Run the curve for `base` (its measurement's delay, jitter and controller are replaced).
pub fn run(grid_text: &str, base: &Scenario) -> Result<Vec<CurvePoint>, RuntimeError> {
    let (designed, overridden) = crate::design_for(grid_text, &base.design)?;
    let disc = &designed.design.discrete;
    let (dt, ns, d_max) = (
        disc.dt_s,
        disc.subsample_steps.max(1),
        disc.max_delay_samples,
    );
    let mut cases: Vec<(&'static str, f64, f64)> = (0..=3 * d_max * ns)
        .map(|k| ("constant", k as f64 * dt / ns as f64, 0.0))
        .collect();
    cases.extend((0..=3 * d_max).map(|k| ("jitter", 0.0, k as f64 * dt)));
    let mut points = Vec::with_capacity(cases.len());
    for (kind, delay_s, jitter_s) in cases {
        let mut s = base.clone();
        s.measurement.delay_s = delay_s;
        s.measurement.delay_jitter_s = jitter_s;
        s.controller = ControllerChoice::Mpc;
        let (trace, m) = crate::run_designed(grid_text, &designed, overridden, &s)?;
        s.controller = ControllerChoice::MpcIgnoringDelay;
        let (ignoring, _) = crate::run_designed(grid_text, &designed, overridden, &s)?;
        let initial = trace
            .rows
            .first()
            .map(|r| error(&r.x, &trace.x_ss))
            .unwrap_or(0.0);
        let final_error = m.final_state_error;
        let final_ignoring = error(&ignoring.x_final, &ignoring.x_ss);
        let count = |name: &str| m.sample_counts.get(name).copied().unwrap_or(0);
        points.push(CurvePoint {
            kind,
            delay_s,
            jitter_s,
            initial_error: initial,
            final_error,
            converged: final_error <= CONVERGED_FRACTION * initial,
            final_error_ignoring_delay: final_ignoring,
            converged_ignoring_delay: final_ignoring <= CONVERGED_FRACTION * initial,
            fresh: count("fresh"),
            beyond_design: count("delay_beyond_design"),
            stale: count("stale"),
            out_of_order: count("out_of_order"),
        });
    }
    Ok(points)
}

/// The curve as CSV text (one header line, one line per point).
pub fn csv(points: &[CurvePoint]) -> String {
    let mut s = String::from(
        "kind,delay_s,jitter_s,initial_error,final_error,converged,final_error_ignoring_delay,converged_ignoring_delay,fresh,delay_beyond_design,stale,out_of_order\n",
    );
    for p in points {
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{}\n",
            p.kind,
            p.delay_s,
            p.jitter_s,
            p.initial_error,
            p.final_error,
            p.converged,
            p.final_error_ignoring_delay,
            p.converged_ignoring_delay,
            p.fresh,
            p.beyond_design,
            p.stale,
            p.out_of_order
        ));
    }
    s
}

/// The curve as a Markdown table (delays in ms).
pub fn table(points: &[CurvePoint]) -> String {
    let mut s = String::from(
        "| kind | τ ms | jitter ms | final ‖x−x_ss‖ MPC | converged | ignoring delay | converged | fresh / beyond d_max / stale / out of order |\n|---|---:|---:|---:|:-:|---:|:-:|---|\n",
    );
    let yes = |b: bool| if b { "yes" } else { "no" };
    for p in points {
        s.push_str(&format!(
            "| {} | {:.0} | {:.0} | {:.2e} | {} | {:.2e} | {} | {} / {} / {} / {} |\n",
            p.kind,
            p.delay_s * 1e3,
            p.jitter_s * 1e3,
            p.final_error,
            yes(p.converged),
            p.final_error_ignoring_delay,
            yes(p.converged_ignoring_delay),
            p.fresh,
            p.beyond_design,
            p.stale,
            p.out_of_order
        ));
    }
    s
}
