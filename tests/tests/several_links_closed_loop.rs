//! Several links end to end on IEEE 39 (`scenarios/ieee39_2links/grid.json`, two links,
//! as checked in) and on IEEE 68 (`scenarios/links_sweep/ieee68_2links/grid.json`): design,
//! the generated controller, and the closed loop on the nonlinear plant through a
//! three-phase fault, against the open loop on the same plant (issue 11, item 3; the 2–5
//! link sweep is `scenarios/links_sweep/README.md`).

#![cfg(test)]

use runtime::scenario::Scenario;
use serde_json::json;

fn grid_text() -> String {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios/ieee39_2links/grid.json");
    std::fs::read_to_string(p).expect("grid")
}

fn scenario(controller: &str) -> Scenario {
    let s = json!({
        "name": format!("ieee39_2links_fault_{controller}"),
        "duration_s": 6.0,
        "controller": controller,
        "measurement": { "delay_s": 0.02 },
        "faults": [
            { "kind": "bus_fault", "bus": 4, "start_s": 0.2, "duration_s": 0.05, "r_pu": 0.0, "x_pu": 0.001 }
        ]
    });
    serde_json::from_value(s).expect("scenario")
}

#[test]
/// Measured: MPC max |θ − θ_ss| 0.233 rad, final ‖x − x_ss‖ 0.463 after 6 s; open loop
/// 1.729 rad and 4.833 (fault at bus 4 for 50 ms, 20 ms measurement delay). The bound
/// (half the open loop's final error) leaves a margin of 5×.
fn two_links_on_ieee39_design_and_damp_a_fault() {
    let text = grid_text();
    let (designed, _) = runtime::design_for(&text, &Default::default()).expect("design");
    let d = &designed.design;
    assert_eq!(d.qp.nu, 8, "two links: four converter ends, Re and Im each");
    // The generated controller is emitted for this grid.
    let g = generator::pipeline::emit(&designed, &text, &Default::default()).expect("emit");
    assert!(g.text.contains("pub const NU: usize = 8"));
    let show = |c: &str, m: &runtime::metrics::Metrics| {
        eprintln!(
            "{c}: max angle deviation {:.3} rad, final state error {:.4}, statuses {:?}",
            m.max_angle_deviation_rad, m.final_state_error, m.status_counts
        );
    };
    // The generated MPC (`generated::mpc::step`) on this design's constants, at the size
    // the runtime instantiates for this grid (`runtime::sizes::GRID_SIZES`).
    let data = runtime::data::build_sized::<f64, 20, 8, 81, 220, 6, 4>(
        &designed,
        generator::grid::Scalar::F64,
    )
    .expect("the runtime's instance for this grid's size");
    let mut mpc = runtime::controllers::SizedMpc::new(data, false);
    let t_mpc = runtime::sim::simulate(d, &scenario("mpc"), &mut mpc).expect("closed loop");
    let m_mpc = runtime::metrics::metrics(&t_mpc);
    show("mpc", &m_mpc);
    let (_, m_open) =
        runtime::run_designed(&text, &designed, false, &scenario("open_loop")).expect("open loop");
    show("open loop", &m_open);
    assert!(t_mpc.x_final.iter().all(|v| v.is_finite()));
    assert!(m_mpc.input_box_violation_pu <= 1e-9);
    assert!(
        m_mpc.final_state_error < 0.5 * m_open.final_state_error,
        "MPC {} vs open loop {}",
        m_mpc.final_state_error,
        m_open.final_state_error
    );
    let solved: usize = ["solved", "predicted"]
        .iter()
        .map(|k| m_mpc.status_counts.get(*k).copied().unwrap_or(0))
        .sum();
    let total: usize = m_mpc.status_counts.values().sum();
    assert_eq!(solved, total, "{:?}", m_mpc.status_counts);
}

/// The IEEE 68 case with two links (`scenarios/links_sweep/ieee68_2links/grid.json`:
/// HVDC1 36 → 16, HVDC2 41 → 1, each with a 10 % voltage margin), a 100 ms fault at bus 1,
/// HVDC2's DC-voltage station, 100 ms measurement delay, `duration_s` (6 s here for CI
/// time; `scenarios/links_sweep` runs 10 s).
fn scenario68(controller: &str, duration_s: f64) -> Scenario {
    let s = json!({
        "name": format!("ieee68_2links_fault_bus1_{controller}"),
        "duration_s": duration_s,
        "controller": controller,
        "measurement": { "delay_s": 0.1 },
        "faults": [
            { "kind": "bus_fault", "bus": 1, "start_s": 0.5, "duration_s": 0.1, "r_pu": 0.0, "x_pu": 0.001 }
        ]
    });
    serde_json::from_value(s).expect("scenario")
}

/// Largest angle deviation relative to the centre of inertia over the whole run and over
/// its last second (`runtime::sweep::judge`), rad.
fn coi_deviation(d: &generator::design::Design, t: &runtime::sim::Trace) -> (f64, f64) {
    let c = runtime::sweep::Criterion::default();
    let whole = runtime::sweep::judge(d, t, &c).max_relative_angle_rad;
    let end = t.rows.last().map_or(0.0, |r| r.t_s);
    let mut tail = t.clone();
    tail.rows.retain(|r| r.t_s >= end - 1.0 - 1e-9);
    (
        whole,
        runtime::sweep::judge(d, &tail, &c).max_relative_angle_rad,
    )
}

#[test]
/// IEEE 68 with two links end to end: the design with its defaults (the scenario's grid,
/// with `certificate_samples` 2,000 → 200 and `region_samples` 300 → 100 here for CI time:
/// they only set the iteration cap and the exact-penalty weight's sample), the generated MPC (`generated::mpc::step` at the
/// runtime's instance for (32, 8, 81, 340, 6, 4), reached through `runtime::run_designed`
/// as `runtime simulate` does), and the closed loop through a fault at the DC-voltage
/// station's own bus. Every bound is relative to the open loop of the same run or to the
/// MPC's own peak: the MPC run keeps the machines together (its peak deviation from the
/// centre of inertia below the open loop's), settles (over the last second within half its
/// own peak and within half the open loop's last second) and trips no link.
/// The same fault without the voltage margin trips HVDC2 on over-voltage even in open loop
/// (the cause the margin removes, `docs/design.md`, "The DC side").
fn two_links_on_ieee68_ride_through_a_station_fault_and_settle() {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios/links_sweep/ieee68_2links/grid.json");
    let mut grid: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(p).expect("grid")).expect("json");
    grid["controller"]["solver"]["certificate_samples"] = json!(200);
    grid["controller"]["solver"]["region_samples"] = json!(100);
    let text = grid.to_string();
    let (designed, overridden) = runtime::design_for(&text, &Default::default()).expect("design");
    let d = &designed.design;
    assert_eq!((d.qp.nx, d.qp.nu), (32, 8), "16 machines, two links");
    assert!(runtime::sizes::has_size(runtime::sizes::size_of(&designed)));
    let (t_mpc, m_mpc) =
        runtime::run_designed(&text, &designed, overridden, &scenario68("mpc", 6.0)).expect("mpc");
    let (t_open, m_open) =
        runtime::run_designed(&text, &designed, overridden, &scenario68("open_loop", 6.0))
            .expect("open loop");
    let (peak_mpc, tail_mpc) = coi_deviation(d, &t_mpc);
    let (peak_open, tail_open) = coi_deviation(d, &t_open);
    eprintln!(
        "mpc: COI deviation peak {peak_mpc:.3} rad, last second {tail_mpc:.3}; max |θ−θss| {:.3}, final ‖x−xss‖ {:.3}, statuses {:?}, trips {:?}",
        m_mpc.max_angle_deviation_rad, m_mpc.final_state_error, m_mpc.status_counts, m_mpc.dc_trips
    );
    eprintln!(
        "open loop: COI deviation peak {peak_open:.3} rad, last second {tail_open:.3}; max |θ−θss| {:.3}, final ‖x−xss‖ {:.3}, trips {:?}",
        m_open.max_angle_deviation_rad, m_open.final_state_error, m_open.dc_trips
    );
    assert!(t_mpc.x_final.iter().all(|v| v.is_finite()));
    assert!(m_mpc.input_box_violation_pu <= 1e-9);
    assert!(m_mpc.dc_trips.is_empty(), "{:?}", m_mpc.dc_trips);
    assert!(
        peak_mpc < peak_open,
        "MPC {peak_mpc} vs open loop {peak_open}"
    );
    assert!(
        tail_mpc < 0.5 * peak_mpc,
        "MPC last second {tail_mpc} vs its peak {peak_mpc}"
    );
    assert!(
        tail_mpc < 0.5 * tail_open,
        "MPC {tail_mpc} vs open loop {tail_open}"
    );
    assert!(m_mpc.final_state_error < m_open.final_state_error);
    assert!(
        !m_mpc.status_counts.contains_key("fallback_plan")
            && !m_mpc.status_counts.contains_key("fallback_steady"),
        "{:?}",
        m_mpc.status_counts
    );
    // Without the margin the same fault trips the station's link in open loop.
    let mut bare = d.clone();
    for l in &mut bare.dc {
        l.margin_pu = None;
    }
    let mut open = runtime::controllers::OpenLoop {
        u_ss: d.op.u_ss.iter().copied().collect(),
    };
    let t_bare =
        runtime::sim::simulate(&bare, &scenario68("open_loop", 1.0), &mut open).expect("bare");
    let trips = runtime::metrics::metrics(&t_bare).dc_trips;
    assert!(
        trips
            .iter()
            .any(|e| e.link == "HVDC2" && e.kind == "over_voltage"),
        "{trips:?}"
    );
    assert!(m_open.dc_trips.is_empty(), "{:?}", m_open.dc_trips);
}
