//! Exploration (temporary).

#![cfg(test)]

mod common_loop;

use common_loop::*;
use runtime::scenario::{ControllerChoice, Scenario};

fn show(name: &str, t: &runtime::sim::Trace, m: &runtime::metrics::Metrics) {
    eprintln!(
        "{name}: max dev {:.5} viol {:.5} e5 {:.3e} e10 {:.3e} final {:.3e} cost {:.4e} st {:?} sa {:?} loop {:.3}s",
        m.max_angle_deviation_rad,
        m.angle_bound_violation_rad,
        error_at(t, 5.0_f64.min(t.rows.last().map(|r| r.t_s).unwrap_or(0.0))),
        error_at(t, t.rows.last().map(|r| r.t_s).unwrap_or(0.0)),
        final_error(t),
        cost(t),
        m.status_counts,
        m.sample_counts,
        t.loop_time_s
    );
}

#[test]
fn explore_basic() {
    for n in [
        "open_loop",
        "mpc_dmax_1",
        "mpc_dmax_0.2",
        "mpc_dmax_0.1",
        "mpc_delay_20ms",
        "mpc_delay_100ms",
        "mpc_ignoring_delay_100ms",
        "kick_mpc_dmax_1",
        "kick_mpc_dmax_0.2",
        "kick_mpc_dmax_0.1",
        "kick_open_loop",
        "lossy_20pct_delay_100ms",
    ] {
        let s = paper(n);
        let (t, m) = run(&s);
        show(n, &t, &m);
    }
}

#[test]
fn explore_fault_jitter_burst() {
    let mut s = paper("fault_bus8_100ms");
    let (t, m) = run(&s);
    show("fault", &t, &m);
    for tt in [0.5, 0.6, 1.0, 2.0, 5.0, 10.0, 15.0, 19.98] {
        let r = t.rows.iter().find(|r| r.t_s + 1e-9 >= tt).unwrap();
        eprintln!(
            "fault t={tt} err {:.3e} x-xss {:?}",
            error(&r.x, &t.x_ss),
            r.x.iter()
                .zip(t.x_ss.iter())
                .map(|(a, b)| format!("{:.3}", a - b))
                .collect::<Vec<_>>()
        );
    }
    let (t, _) = run(&paper("kick_mpc_dmax_0.1"));
    for r in t.rows.iter().step_by(5).take(40) {
        eprintln!(
            "kick0.1 t={:.2} dth {:?} u {:?}",
            r.t_s,
            r.x.iter()
                .zip(t.x_ss.iter())
                .take(4)
                .map(|(a, b)| format!("{:.3}", a - b))
                .collect::<Vec<_>>(),
            r.u.iter().map(|v| format!("{v:.2}")).collect::<Vec<_>>()
        );
    }
    let ng = t.x_ss.len() / 2;
    let rel = |x: &[f64]| {
        (1..ng)
            .map(|i| ((x[i] - x[0]) - (t.x_ss[i] - t.x_ss[0])).abs())
            .fold(0.0, f64::max)
    };
    let peak = t
        .rows
        .iter()
        .map(|r| error(&r.x, &t.x_ss))
        .fold(0.0, f64::max);
    eprintln!(
        "fault: rel end {:.3e} peak err {:.3e} common {:.3e}",
        rel(&t.x_final),
        peak,
        t.x_final[0] - t.x_ss[0]
    );
    let mut s = paper("mpc_dmax_1");
    s.name = "jitter".into();
    s.measurement.delay_jitter_s = 0.1;
    let (t, m) = run(&s);
    show("jitter", &t, &m);
    let mut s = paper("mpc_delay_100ms");
    s.name = "burst".into();
    s.measurement.loss_bursts = vec![(2.0, 8)];
    let (t, m) = run(&s);
    show("burst", &t, &m);
    let mut s: Scenario = paper("mpc_dmax_1");
    s.controller = ControllerChoice::Clarabel;
    s.duration_s = 10.0;
    let (tc, m) = run(&s);
    show("clarabel", &tc, &m);
    let mut s: Scenario = paper("mpc_dmax_1");
    let (tg, _) = run(&s);
    let d = tc
        .rows
        .iter()
        .zip(tg.rows.iter())
        .flat_map(|(a, b)| a.x.iter().zip(b.x.iter()).map(|(p, q)| (p - q).abs()))
        .fold(0.0, f64::max);
    eprintln!("clarabel vs generated 10 s max dx {d:.3e}");
    let mut s: Scenario = paper("kick_mpc_dmax_0.2");
    s.controller = ControllerChoice::Clarabel;
    let (tc, m) = run(&s);
    show("clarabel kick", &tc, &m);
    let (tg, _) = run(&paper("kick_mpc_dmax_0.2"));
    let d = tc
        .rows
        .iter()
        .zip(tg.rows.iter())
        .flat_map(|(a, b)| a.x.iter().zip(b.x.iter()).map(|(p, q)| (p - q).abs()))
        .fold(0.0, f64::max);
    eprintln!("clarabel vs generated kick 0.2 max dx {d:.3e}");
    let mut s: Scenario = paper("lossy_20pct_delay_100ms");
    s.controller = ControllerChoice::Clarabel;
    let (tc, m) = run(&s);
    show("clarabel lossy", &tc, &m);
    let (tg, _) = run(&paper("lossy_20pct_delay_100ms"));
    let d = tc
        .rows
        .iter()
        .zip(tg.rows.iter())
        .flat_map(|(a, b)| a.x.iter().zip(b.x.iter()).map(|(p, q)| (p - q).abs()))
        .fold(0.0, f64::max);
    eprintln!("clarabel vs generated lossy max dx {d:.3e}");
}
