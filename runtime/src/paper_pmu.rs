//! The paper's study from PMU phasors (issue 12): the runs of [`crate::paper`] repeated with
//! the controller fed by the generated estimator on PMU frames ([`crate::pmu`]) instead of
//! the ideal delayed state, side by side with the ideal runs.

use std::collections::BTreeMap;
use std::path::Path;

use crate::metrics::{self, Metrics};
use crate::plot::{self, Chart, Series};
use crate::pmu::{PmuFailure, PmuSpec, PmuStats};
use crate::scenario::Scenario;
use crate::sim::Trace;
use crate::{RuntimeError, design_for, run_designed_pmu};

/// One PMU run and the ideal-measurement run of [`crate::paper::scenarios`] it is compared with.
pub struct PmuRun {
    /// The ideal run's name.
    pub ideal: &'static str,
    /// What differs.
    pub variant: &'static str,
    /// The scenario, with its `pmu` section.
    pub scenario: Scenario,
}

/// The delay of the PMU frames in the fault run, s: with the jitter (≤ 10 ms) and the
/// alignment the estimates arrive 80–100 ms old, as the ideal fault run's 100 ms.
pub const FAULT_PMU_DELAY_S: f64 = 0.07;

/// The PMU runs: the paper's run at the default noise (1 % TVE, 5 mHz, 20 ms + ≤ 10 ms
/// delay), at 3 % TVE, with G1's PMU failed for 2 s, with a burst of 10 lost frames; the
/// speed kick with δ_max = 0.2 rad (the bound binds; with 0.1 rad the ideal run already
/// trips the link and loses the grid, see `docs/design.md`); the bus-8 fault.
pub fn runs() -> Vec<PmuRun> {
    let paper = crate::paper::scenarios();
    let find = |n: &str| paper.iter().find(|s| s.name == n).cloned();
    let mut v = Vec::new();
    let mut push = |ideal: &'static str, variant: &'static str, name: &str, spec: PmuSpec| {
        if let Some(mut s) = find(ideal) {
            s.name = name.into();
            s.pmu = Some(spec);
            v.push(PmuRun {
                ideal,
                variant,
                scenario: s,
            });
        }
    };
    push(
        "mpc_dmax_1",
        "PMUs, 1 % TVE (default)",
        "pmu_mpc_dmax_1",
        PmuSpec::default(),
    );
    push(
        "mpc_dmax_1",
        "PMUs, 3 % TVE",
        "pmu_tve3_mpc_dmax_1",
        PmuSpec {
            tve_pct: 3.0,
            ..PmuSpec::default()
        },
    );
    push(
        "mpc_dmax_1",
        "PMUs, G1's PMU failed 1–3 s",
        "pmu_g1_lost_2s_mpc_dmax_1",
        PmuSpec {
            failures: vec![PmuFailure {
                pmu: 0,
                start_s: 1.0,
                duration_s: 2.0,
            }],
            ..PmuSpec::default()
        },
    );
    push(
        "mpc_dmax_1",
        "PMUs, 10 whole frames lost from 2 s",
        "pmu_burst_mpc_dmax_1",
        PmuSpec {
            frame_loss_bursts: vec![(2.0, 10)],
            ..PmuSpec::default()
        },
    );
    push(
        "kick_mpc_dmax_0.2",
        "PMUs, 1 % TVE",
        "pmu_kick_mpc_dmax_0.2",
        PmuSpec::default(),
    );
    push(
        "fault_bus8_100ms",
        "PMUs, 1 % TVE, 70 ms + ≤ 10 ms delay",
        "pmu_fault_bus8_100ms",
        PmuSpec {
            delay_s: FAULT_PMU_DELAY_S,
            ..PmuSpec::default()
        },
    );
    v
}

fn peak_angle(trace: &Trace) -> f64 {
    let ng = trace.x_ss.len() / 2;
    trace
        .rows
        .iter()
        .flat_map(|r| (0..ng).map(move |g| (r.x[g] - trace.x_ss[g]).abs()))
        .fold(0.0, f64::max)
}

/// Run the PMU runs, write their traces, `fig9_pmu.png` and `pmu_metrics.json` into `out`,
/// and return the summary section (markdown) comparing them with the ideal runs in `ideal`.
pub fn run(
    grid_text: &str,
    out: &Path,
    ideal: &BTreeMap<String, Metrics>,
    ideal_traces: &BTreeMap<String, Trace>,
) -> Result<String, RuntimeError> {
    let mut s = String::new();
    s.push_str("\n## From PMU phasors instead of the ideal state (issue 12)\n\n");
    s.push_str("The same runs with the controller fed by the generated estimator (`generated::controller_f64::estimate`: E' = V + (Ra + jX'd) I per machine PMU, a steady-state Kalman filter on the discrete model, frames aligned by GPS time stamp) on PMU frames at each machine's terminal bus and each converter bus (50 fps, frequency error ±5 mHz, delay 20 ms + jitter ≤ 10 ms unless said otherwise), instead of the ideal delayed state. Estimate errors are at the estimate's time stamp against the plant's state then.\n\n");
    s.push_str("| run | measurement | final ‖x−xss‖ | max abs(θ−θss) rad | angle-bound violation rad | box violation pu | max / RMS abs(θ̂−θ) rad | max abs(θ̂̇−θ̇) rad/s | max age s | frames lost | statuses |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
    let mut metrics_out: BTreeMap<String, Metrics> = BTreeMap::new();
    let mut traces: BTreeMap<String, Trace> = BTreeMap::new();
    let mut done_ideal: Vec<&str> = Vec::new();
    for r in runs() {
        let (designed, overridden) = design_for(grid_text, &r.scenario.design)?;
        let (trace, m, stats) = run_designed_pmu(grid_text, &designed, overridden, &r.scenario)?;
        let stats: PmuStats = stats.unwrap_or_default();
        std::fs::write(
            out.join(format!("{}.csv", r.scenario.name)),
            metrics::csv(&trace),
        )?;
        if !done_ideal.contains(&r.ideal)
            && let Some(mi) = ideal.get(r.ideal)
        {
            s.push_str(&format!(
                "| {} | ideal state | {:.2e} | {:.4} | {:.4} | {:.1e} | — | — | — | — | {:?} |\n",
                r.ideal,
                mi.final_state_error,
                mi.max_angle_deviation_rad,
                mi.angle_bound_violation_rad,
                mi.input_box_violation_pu,
                mi.status_counts
            ));
            done_ideal.push(r.ideal);
        }
        s.push_str(&format!(
            "| {} | {} | {:.2e} | {:.4} | {:.4} | {:.1e} | {:.4} / {:.4} | {:.3} | {:.3} | {} | {:?} |\n",
            r.scenario.name,
            r.variant,
            m.final_state_error,
            peak_angle(&trace),
            m.angle_bound_violation_rad,
            m.input_box_violation_pu,
            stats.max_angle_error_rad,
            stats.rms_angle_error_rad,
            stats.max_speed_error_rad_s,
            stats.max_age_s,
            stats.frames_lost,
            m.status_counts
        ));
        metrics_out.insert(r.scenario.name.clone(), m);
        traces.insert(r.scenario.name.clone(), trace);
    }
    let json = serde_json::to_string_pretty(&metrics_out)
        .map_err(|e| RuntimeError::Scenario(format!("pmu metrics: {e}")))?;
    std::fs::write(out.join("pmu_metrics.json"), json)?;
    let mut series = Vec::new();
    if let Some(t) = ideal_traces.get("mpc_dmax_1") {
        series.push(Series {
            label: "θ1 − θ1,ss (mpc_dmax_1, ideal state)".into(),
            points: t.rows.iter().map(|r| (r.t_s, r.x[0] - t.x_ss[0])).collect(),
            dashed: false,
            colour: 0,
        });
    }
    for (k, name) in ["pmu_mpc_dmax_1", "pmu_tve3_mpc_dmax_1"].iter().enumerate() {
        if let Some(t) = traces.get(*name) {
            series.push(Series {
                label: format!("θ1 − θ1,ss ({name})"),
                points: t.rows.iter().map(|r| (r.t_s, r.x[0] - t.x_ss[0])).collect(),
                dashed: false,
                colour: k + 1,
            });
        }
    }
    if !series.is_empty() {
        plot::draw(
            &Chart {
                title: "θ1 − θ1,ss: ideal state vs PMU phasors (1 % and 3 % TVE)".into(),
                x_label: "time (s)".into(),
                y_label: "θ1 − θ1,ss (rad)".into(),
                series,
            },
            &out.join("fig9_pmu.png"),
        )?;
    }
    s.push_str("\nTraces: `pmu_*.csv`; metrics: `pmu_metrics.json`; θ1 of the ideal run and the PMU runs: `fig9_pmu.png`.\n");
    Ok(s)
}
