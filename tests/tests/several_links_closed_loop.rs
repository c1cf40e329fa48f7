//! Several links end to end on IEEE 39 (`scenarios/ieee39_2links/grid.json`, two links,
//! as checked in): design, the generated controller, and the closed loop on the nonlinear
//! plant through a three-phase fault, against the open loop on the same plant.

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
