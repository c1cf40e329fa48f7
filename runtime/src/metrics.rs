//! Metrics of a trace (written to `metrics.json`).

use std::collections::BTreeMap;

use serde::Serialize;

use crate::sim::Trace;

/// Tolerance band of the settling time: 2 % of the largest angle deviation.
pub const SETTLING_BAND: f64 = 0.02;

/// The figures of one run.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Metrics {
    /// Scenario name.
    pub name: String,
    /// max_i,t |θ_i − θ_ss,i|, rad.
    pub max_angle_deviation_rad: f64,
    /// Per machine max |θ_i − θ_ss,i|, rad.
    pub max_angle_deviation_per_machine_rad: Vec<f64>,
    /// Largest violation of the angle bound δ_max from the second sample on (0 if none or
    /// no bound), rad.
    pub angle_bound_violation_rad: f64,
    /// Largest violation of the input box by the applied input (0 if none), pu.
    pub input_box_violation_pu: f64,
    /// Last time the largest angle deviation is outside 2 % of its peak, s
    /// (`null` if it never settles within the run).
    pub settling_time_s: Option<f64>,
    /// ‖x(t_end) − x_ss‖₂ (rad, rad/s mixed).
    pub final_state_error: f64,
    /// max |I_h| over ends and time, pu.
    pub max_converter_current_pu: f64,
    /// max |Re I_h1|, pu (Fig. 4).
    pub max_re_i_h1_pu: f64,
    /// Controller status counts.
    pub status_counts: BTreeMap<String, usize>,
    /// Sample status counts.
    pub sample_counts: BTreeMap<String, usize>,
    /// Median QP iterations.
    pub median_iterations: u32,
    /// Largest QP iterations.
    pub max_iterations: u32,
    /// max over links and plant steps of |U_DC − U_DC,ref|, pu.
    pub max_dc_voltage_deviation_pu: f64,
    /// The same relative to U_DC,ref (max over links).
    pub max_dc_voltage_deviation_rel: f64,
    /// max over links and samples of |P_from + P_to − (P_from + P_to)_ss|, MW (the
    /// imbalance the AC side sees, at the sample instants).
    pub max_dc_imbalance_mw: f64,
    /// max over links and samples of the DC-voltage station's trim, MW: the active power
    /// its PI loop asks of its end beyond (or short of) the command, before the clipping
    /// to the box, the station's rating and the saturation (12) (what the end delivers is
    /// at most this).
    pub max_dc_trim_mw: f64,
    /// Protection trips of the DC links (empty if none).
    pub dc_trips: Vec<crate::dc::DcEvent>,
}

/// Compute the metrics.
pub fn metrics(trace: &Trace) -> Metrics {
    let ng = trace.x_ss.len() / 2;
    let nh = trace.u_ss.len() / 2;
    let mut per = vec![0.0f64; ng];
    let mut dev_t = Vec::with_capacity(trace.rows.len());
    for r in &trace.rows {
        let mut worst = 0.0f64;
        for ((p, x), xs) in per.iter_mut().zip(r.x.iter()).zip(trace.x_ss.iter()) {
            let d = (x - xs).abs();
            *p = p.max(d);
            worst = worst.max(d);
        }
        dev_t.push((r.t_s, worst));
    }
    let final_worst = (0..ng)
        .map(|i| (trace.x_final[i] - trace.x_ss[i]).abs())
        .fold(0.0, f64::max);
    let peak = per.iter().copied().fold(0.0, f64::max);
    let band = SETTLING_BAND * peak;
    let settling = if final_worst > band {
        None
    } else {
        Some(
            dev_t
                .iter()
                .rev()
                .find(|(_, d)| *d > band)
                .map(|(t, _)| *t)
                .unwrap_or(0.0),
        )
    };
    // The bound is judged from the first sample on where the controller has acted (k ≥ 1):
    // the initial state itself is the scenario's, not the controller's.
    let angle_violation = trace
        .angle_max_rad
        .map(|dm| {
            dev_t
                .iter()
                .skip(1)
                .map(|(_, d)| (d - dm).max(0.0))
                .fold(0.0, f64::max)
        })
        .unwrap_or(0.0);
    let box_violation = trace
        .current_box_pu
        .map(|lim| {
            trace
                .rows
                .iter()
                .flat_map(|r| r.u.iter())
                .map(|u| (u.abs() - lim).max(0.0))
                .fold(0.0, f64::max)
        })
        .unwrap_or(0.0);
    let max_i = trace
        .rows
        .iter()
        .flat_map(|r| (0..nh).map(move |m| r.u[m].hypot(r.u[nh + m])))
        .fold(0.0, f64::max);
    let max_re = trace.rows.iter().map(|r| r.u[0].abs()).fold(0.0, f64::max);
    let final_err = trace
        .x_final
        .iter()
        .zip(trace.x_ss.iter())
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt();
    let mut status_counts = BTreeMap::new();
    let mut sample_counts = BTreeMap::new();
    let mut iters: Vec<u32> = Vec::new();
    for r in &trace.rows {
        *status_counts.entry(r.status.to_string()).or_insert(0) += 1;
        *sample_counts.entry(r.sample.to_string()).or_insert(0) += 1;
        iters.push(r.iterations);
    }
    iters.sort_unstable();
    let max_dc_rel = trace
        .dc_peak_deviation_pu
        .iter()
        .zip(trace.u_dc_ref_pu.iter())
        .map(|(d, r)| d / r)
        .fold(0.0, f64::max);
    let balance_ss = &trace.dc_balance_ss_mw;
    let max_imbalance = trace
        .rows
        .iter()
        .flat_map(|r| {
            balance_ss
                .iter()
                .enumerate()
                .map(move |(l, b)| (r.p_mw[2 * l] + r.p_mw[2 * l + 1] - b).abs())
        })
        .fold(0.0, f64::max);
    Metrics {
        name: trace.name.clone(),
        max_angle_deviation_rad: peak,
        max_angle_deviation_per_machine_rad: per,
        angle_bound_violation_rad: angle_violation,
        input_box_violation_pu: box_violation,
        settling_time_s: settling,
        final_state_error: final_err,
        max_converter_current_pu: max_i,
        max_re_i_h1_pu: max_re,
        status_counts,
        sample_counts,
        median_iterations: iters.get(iters.len() / 2).copied().unwrap_or(0),
        max_iterations: iters.last().copied().unwrap_or(0),
        max_dc_voltage_deviation_pu: trace
            .dc_peak_deviation_pu
            .iter()
            .copied()
            .fold(0.0, f64::max),
        max_dc_voltage_deviation_rel: max_dc_rel,
        max_dc_imbalance_mw: max_imbalance,
        max_dc_trim_mw: trace
            .rows
            .iter()
            .flat_map(|r| r.dc_trim_mw.iter())
            .map(|p| p.abs())
            .fold(0.0, f64::max),
        dc_trips: trace.dc_events.clone(),
    }
}

/// The trace as CSV text.
pub fn csv(trace: &Trace) -> String {
    let ng = trace.x_ss.len() / 2;
    let nh = trace.u_ss.len() / 2;
    let mut s = String::from("t_s");
    for i in 0..ng {
        s.push_str(&format!(",theta{}_rad", i + 1));
    }
    for i in 0..ng {
        s.push_str(&format!(",speed{}_rad_s", i + 1));
    }
    for m in 0..nh {
        s.push_str(&format!(",re_i_h{}_pu", m + 1));
    }
    for m in 0..nh {
        s.push_str(&format!(",im_i_h{}_pu", m + 1));
    }
    for m in 0..nh {
        s.push_str(&format!(",p_h{}_mw,q_h{}_mvar", m + 1, m + 1));
    }
    for l in 0..trace.u_dc_ref_pu.len() {
        s.push_str(&format!(",u_dc{}_pu", l + 1));
    }
    s.push_str(",status,sample,iterations\n");
    for r in &trace.rows {
        s.push_str(&format!("{}", r.t_s));
        for v in r.x.iter().chain(r.u.iter()) {
            s.push_str(&format!(",{v}"));
        }
        for m in 0..nh {
            s.push_str(&format!(",{},{}", r.p_mw[m], r.q_mvar[m]));
        }
        for v in &r.u_dc_pu {
            s.push_str(&format!(",{v}"));
        }
        s.push_str(&format!(",{},{},{}\n", r.status, r.sample, r.iterations));
    }
    s
}
