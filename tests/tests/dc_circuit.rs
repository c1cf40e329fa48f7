//! The DC side (issue 15): the plant's DC circuit (`runtime::dc`), its protection, the DC
//! data of grid.json, and the power balance (9) with several links.
//!
//! * **Energy balance.** Over a 20 s run through a bus fault, with converter and DC-line
//!   losses, each link's ledger closes: ΔW + ∫P_from + ∫P_to + ∫P_loss = 0 to 1e-9 of the
//!   energy moved; ∫P_from and ∫P_to agree with the powers of the trace (an independent
//!   path: the AC network's V_h conj(I_h) at the sample instants); the stored-energy change
//!   matches ½C(U² − U_ref²) of the trace's DC voltage.
//! * **Trips at the thresholds.** `DcCircuit::protect` trips just outside a threshold and
//!   not just inside; in closed loop, a threshold set between U_ref and the DC voltage a run
//!   reaches trips the link exactly where that run crosses it (then both converters carry no
//!   current and U_DC freezes), and a threshold just beyond the run's peak does not.
//! * **Bad DC data** (non-positive capacitance or voltage, thresholds in the wrong order,
//!   capacitance given twice or half, a voltage-margin band reaching a trip threshold) is
//!   rejected with the element and field named; the µF form and the time-constant form of
//!   the same capacitance give the same C.
//! * **A DC-voltage loop too fast for the plant step** is refused with the link and field named.
//! * **Two links.** With a second link 6–10 on the shipped grid, (9) has one row per link
//!   and stage; each row is link l's own P_from + P_to to second order (halving); in closed
//!   loop (online MPC) each link's row holds at every sample and each ledger closes.

#![cfg(test)]

use generator::GenError;
use generator::grid::Grid;
use generator::network::C64;
use nalgebra::DVector;
use runtime::controllers::ClarabelMpc;
use runtime::dc::{DcCircuit, DcState};
use runtime::scenario::Scenario;
use runtime::sim::{self, Trace};
use serde_json::{Value, json};

const GRID: &str = include_str!("../../grid.json");

fn shipped() -> Value {
    serde_json::from_str(GRID).expect("grid.json")
}

fn paper(name: &str) -> Scenario {
    runtime::paper::scenarios()
        .into_iter()
        .find(|s| s.name == name)
        .unwrap_or_else(|| panic!("no paper scenario {name}"))
}

fn run(grid: &Value, s: &Scenario) -> Trace {
    runtime::run_scenario(&grid.to_string(), s)
        .unwrap_or_else(|e| panic!("{}: {e}", s.name))
        .0
}

/// The ledger of every link closes: the residual ΔW + E_from + E_to + E_loss is at most
/// 1e-9 of the energy moved, abs(ΔW) + abs(E_from) + abs(E_to) + abs(E_loss). RK4 preserves
/// this linear invariant up to rounding (measured ~1e-15 relative), so 1e-9 catches any
/// inconsistency between the stored energy's derivative and the port powers or losses.
const LEDGER_CLOSURE_REL: f64 = 1e-9;

fn assert_ledger_closes(t: &Trace) -> f64 {
    let mut worst = 0.0f64;
    for e in &t.dc_energy {
        let sum = e.stored_change_pu_s + e.from_end_pu_s + e.to_end_pu_s + e.loss_pu_s;
        let moved = e.stored_change_pu_s.abs()
            + e.from_end_pu_s.abs()
            + e.to_end_pu_s.abs()
            + e.loss_pu_s.abs();
        let rel = sum.abs() / moved;
        eprintln!(
            "{} {}: ΔW {:.6e}, E_from {:.6e}, E_to {:.6e}, E_loss {:.6e} pu·s; residual {sum:.2e} ({rel:.2e} of {moved:.3e})",
            t.name, e.link, e.stored_change_pu_s, e.from_end_pu_s, e.to_end_pu_s, e.loss_pu_s
        );
        assert!(moved > 1.0, "{}: nothing moved", t.name);
        assert!(
            rel < LEDGER_CLOSURE_REL,
            "{}: ledger residual {rel:e}",
            t.name
        );
        worst = worst.max(rel);
    }
    worst
}

/// ∫P dt of the ledger (1 ms RK4) against the left Riemann sum of the trace's p_mw at the
/// 20 ms samples: the command is held over each sample, so the two differ only by the
/// variation of V_h and of the DC station's trim within a sample (measured ≲ 1e-3).
const LEDGER_VS_TRACE_REL: f64 = 5e-3;

#[test]
fn energy_balance_closes_with_losses_through_a_fault() {
    let mut g = shipped();
    g["hvdc"][0]["loss_per_current_mw_per_pu"] = json!(0.8);
    g["hvdc"][0]["r_dc_pu"] = json!(0.002);
    let t = run(&g, &paper("fault_bus8_100ms"));
    let peak = t.dc_peak_deviation_pu[0];
    assert!(
        peak > 1e-2,
        "U_DC moved only {peak} pu: the test would be vacuous"
    );
    assert!(t.dc_events.is_empty(), "{:?}", t.dc_events);
    assert_ledger_closes(&t);
    let base = 100.0;
    let dt = 0.02;
    let e = &t.dc_energy[0];
    let riemann = |m: usize| t.rows.iter().map(|r| r.p_mw[m] / base * dt).sum::<f64>();
    for (m, ledger) in [(0usize, e.from_end_pu_s), (1, e.to_end_pu_s)] {
        let r = riemann(m);
        let rel = (r - ledger).abs() / ledger.abs();
        eprintln!("end {m}: ledger {ledger:.6} pu·s, trace {r:.6} pu·s, rel {rel:.2e}");
        assert!(rel < LEDGER_VS_TRACE_REL, "end {m}: {rel}");
    }
    // The loss ledger is the losses: the no-load part alone would be P_0·t_end.
    let d = runtime::design_for(&g.to_string(), &Default::default())
        .expect("design")
        .0
        .design;
    let link = &d.dc[0];
    let variable = e.loss_pu_s - link.loss_no_load_pu * t.rows.len() as f64 * dt;
    let expected = link.loss_variable_ss_pu * t.rows.len() as f64 * dt;
    eprintln!("current-dependent losses {variable:.5} pu·s, at the op's currents {expected:.5}");
    assert!(expected > 0.0 && (variable / expected - 1.0).abs() < 0.2);
    // The stored energy is ½C(U² − U_ref²) of the voltage: compare at the last sample by
    // re-running the same scenario shortened to end there.
    let mut s = paper("fault_bus8_100ms");
    s.duration_s = 10.0;
    let short = run(&g, &s);
    let u_end = t.rows[500].u_dc_pu[0];
    let w = 0.5 * link.c_pu * (u_end * u_end - link.u_ref_pu * link.u_ref_pu);
    let dw = short.dc_energy[0].stored_change_pu_s;
    eprintln!("ΔW at 10 s: ledger {dw:.6e}, ½C(U² − U_ref²) {w:.6e}");
    assert!((dw - w).abs() <= 1e-12 + 1e-9 * w.abs(), "{dw} vs {w}");
}

fn state_at(dc: &DcCircuit, u_pu: f64) -> DcState {
    let mut s = dc.initial();
    let l = &dc.links()[0];
    s.links[0][0] = 0.5 * l.c_pu * (u_pu * u_pu - l.u_ref_pu * l.u_ref_pu);
    s
}

#[test]
fn protection_trips_just_outside_the_thresholds() {
    let (designed, _) = runtime::design_for(GRID, &Default::default()).expect("design");
    let dc = DcCircuit::new(&designed.design);
    let l = dc.links()[0].clone();
    assert_eq!((l.trip_low_pu, l.trip_high_pu), (1.12, 1.68));
    for (u, kind) in [
        (l.trip_high_pu * (1.0 + 1e-9), Some("over_voltage")),
        (l.trip_high_pu * (1.0 - 1e-9), None),
        (l.trip_low_pu * (1.0 - 1e-9), Some("under_voltage")),
        (l.trip_low_pu * (1.0 + 1e-9), None),
    ] {
        let mut s = state_at(&dc, u);
        let mut events = Vec::new();
        dc.protect(&mut s, 1.5, &mut events);
        assert_eq!(events.first().map(|e| e.kind), kind, "U = {u}");
        assert_eq!(s.tripped[0], kind.is_some());
        if let Some(e) = events.first() {
            assert!((e.u_dc_pu - u).abs() < 1e-12 && e.t_s == 1.5 && e.link == "HVDC1");
        }
        // A tripped link stays tripped and is not reported twice.
        dc.protect(&mut s, 1.6, &mut events);
        assert!(events.len() <= 1);
    }
}

#[test]
fn a_closed_loop_trip_happens_where_the_voltage_crosses_the_threshold() {
    let scenario = paper("mpc_dmax_1");
    let reference = run(&shipped(), &scenario);
    assert!(reference.dc_events.is_empty());
    let u_ref = reference.u_dc_ref_pu[0];
    let u: Vec<f64> = reference.rows.iter().map(|r| r.u_dc_pu[0]).collect();
    let (u_max, u_min) = u
        .iter()
        .fold((f64::MIN, f64::MAX), |(a, b), v| (a.max(*v), b.min(*v)));
    eprintln!("reference: U_DC in [{u_min:.5}, {u_max:.5}] pu at the samples, U_ref {u_ref}");
    for (field, threshold, kind) in [
        (
            "u_dc_trip_high_pu",
            u_ref + 0.5 * (u_max - u_ref),
            "over_voltage",
        ),
        (
            "u_dc_trip_low_pu",
            u_ref - 0.5 * (u_ref - u_min),
            "under_voltage",
        ),
    ] {
        assert!(
            (threshold - u_ref).abs() > 1e-3,
            "{kind}: the run barely moves"
        );
        let mut g = shipped();
        g["hvdc"][0][field] = json!(threshold);
        let t = run(&g, &scenario);
        assert_eq!(t.dc_events.len(), 1, "{kind}: {:?}", t.dc_events);
        let e = &t.dc_events[0];
        let beyond = |v: f64| {
            if kind == "over_voltage" {
                v > threshold
            } else {
                v < threshold
            }
        };
        let k = u.iter().position(|v| beyond(*v)).expect("crossing");
        let t_k = reference.rows[k].t_s;
        eprintln!(
            "{kind} at {threshold:.5} pu: trip at {} s with U = {:.6} pu; the reference run's first sample beyond it is at {t_k} s",
            e.t_s, e.u_dc_pu
        );
        assert_eq!(e.kind, kind);
        assert!(beyond(e.u_dc_pu) && (e.u_dc_pu - threshold).abs() < 1e-3);
        assert!(e.t_s <= t_k + 1e-9 && e.t_s > reference.rows[k - 1].t_s);
        let m = runtime::metrics::metrics(&t);
        assert_eq!(m.dc_trips.len(), 1);
        // After the trip the converters block and U_DC freezes.
        for r in t.rows.iter().filter(|r| r.t_s > e.t_s) {
            assert!(r.u.iter().all(|v| *v == 0.0), "t = {}: {:?}", r.t_s, r.u);
            assert_eq!(r.u_dc_pu[0], e.u_dc_pu);
        }
    }
    // A threshold just beyond the peak (over every plant step) does not trip.
    let mut g = shipped();
    g["hvdc"][0]["u_dc_trip_high_pu"] = json!(u_ref + reference.dc_peak_deviation_pu[0] + 1e-6);
    g["hvdc"][0]["u_dc_trip_low_pu"] = json!(u_ref - reference.dc_peak_deviation_pu[0] - 1e-6);
    assert!(run(&g, &scenario).dc_events.is_empty());
}

fn expect_field(v: &Value, field: &str) {
    match Grid::from_json(&v.to_string()) {
        Ok(_) => panic!("{field}: accepted"),
        Err(e) => {
            let msg = e.to_string();
            match &e {
                GenError::Invalid {
                    element, field: f, ..
                } => {
                    assert_eq!(element, "hvdc[0] (HVDC1)", "{msg}");
                    assert_eq!(*f, field, "{msg}");
                }
                other => panic!("{field}: expected Invalid, got {other:?}"),
            }
            assert!(msg.contains(&format!("`{field}`")), "{msg}");
        }
    }
}

#[test]
fn bad_dc_data_is_rejected_with_the_field_named() {
    let with = |edits: &[(&str, Value)]| {
        let mut g = shipped();
        for (k, val) in edits {
            if val.is_null() {
                g["hvdc"][0].as_object_mut().expect("object").remove(*k);
            } else {
                g["hvdc"][0][*k] = val.clone();
            }
        }
        g
    };
    let no_tc = ("dc_energy_time_constant_s", Value::Null);
    for (edits, field) in [
        (
            vec![("dc_energy_time_constant_s", json!(0.0))],
            "dc_energy_time_constant_s",
        ),
        (
            vec![("dc_energy_time_constant_s", json!(-0.02))],
            "dc_energy_time_constant_s",
        ),
        (
            vec![
                no_tc.clone(),
                ("c_dc_uf", json!(0.0)),
                ("u_dc_rated_kv", json!(320.0)),
            ],
            "c_dc_uf",
        ),
        (
            vec![
                no_tc.clone(),
                ("c_dc_uf", json!(-100.0)),
                ("u_dc_rated_kv", json!(320.0)),
            ],
            "c_dc_uf",
        ),
        (
            vec![
                no_tc.clone(),
                ("c_dc_uf", json!(100.0)),
                ("u_dc_rated_kv", json!(0.0)),
            ],
            "u_dc_rated_kv",
        ),
        (
            vec![no_tc.clone(), ("c_dc_uf", json!(100.0))],
            "u_dc_rated_kv",
        ),
        (
            vec![no_tc.clone(), ("u_dc_rated_kv", json!(320.0))],
            "u_dc_rated_kv",
        ),
        (
            vec![("c_dc_uf", json!(100.0)), ("u_dc_rated_kv", json!(320.0))],
            "c_dc_uf",
        ),
        (vec![("u_dc_pu", json!(0.0))], "u_dc_pu"),
        (vec![("u_dc_pu", json!(-1.4))], "u_dc_pu"),
        (
            vec![
                ("u_dc_trip_low_pu", json!(1.5)),
                ("u_dc_trip_high_pu", json!(1.3)),
            ],
            "u_dc_trip_low_pu",
        ),
        (vec![("u_dc_trip_low_pu", json!(1.4))], "u_dc_trip_low_pu"),
        (vec![("u_dc_trip_high_pu", json!(1.4))], "u_dc_trip_high_pu"),
        (vec![("u_dc_trip_high_pu", json!(1.3))], "u_dc_trip_high_pu"),
        (vec![("u_dc_trip_low_pu", json!(0.0))], "u_dc_trip_low_pu"),
        (
            vec![("dc_voltage_bandwidth_rad_s", json!(0.0))],
            "dc_voltage_bandwidth_rad_s",
        ),
        (vec![("r_dc_pu", json!(-0.01))], "r_dc_pu"),
        // The voltage-margin band must lie strictly inside the trips (1.12, 1.68).
        (
            vec![("dc_voltage_margin_pu", json!(0.28))],
            "dc_voltage_margin_pu",
        ),
        (
            vec![("dc_voltage_margin_pu", json!(0.0))],
            "dc_voltage_margin_pu",
        ),
        (
            vec![("dc_voltage_margin_pu", json!(-0.1))],
            "dc_voltage_margin_pu",
        ),
        (
            vec![("loss_per_current_mw_per_pu", json!(-1.0))],
            "loss_per_current_mw_per_pu",
        ),
    ] {
        expect_field(&with(&edits), field);
    }
    // The u_dc_pu that the default thresholds scale with: defaults 0.8 and 1.2 × u_dc_pu.
    let g = Grid::from_json(
        &with(&[
            ("u_dc_trip_low_pu", Value::Null),
            ("u_dc_trip_high_pu", Value::Null),
        ])
        .to_string(),
    )
    .expect("defaults");
    assert_eq!(g.hvdc[0].trip_low_pu(), 0.8 * 1.4);
    assert_eq!(g.hvdc[0].trip_high_pu(), 1.2 * 1.4);
    // The same capacitance in µF: W = H_dc U_DC I_DC,max S_base = 0.02 · 560 MW = 11.2 MJ =
    // ½ C (320 kV)² for C = 218.75 µF.
    let a = Grid::from_json(GRID).expect("shipped");
    let b = Grid::from_json(
        &with(&[
            no_tc,
            ("c_dc_uf", json!(218.75)),
            ("u_dc_rated_kv", json!(320.0)),
        ])
        .to_string(),
    )
    .expect("µF form");
    let (wa, wb) = (
        a.hvdc[0].dc_energy_pu_s(100.0),
        b.hvdc[0].dc_energy_pu_s(100.0),
    );
    assert!(
        (wa - 0.112).abs() < 1e-15 && (wb - wa).abs() < 1e-15,
        "{wa} vs {wb}"
    );
}

/// The shipped grid with a second link 6–10 (0.5 pu from bus 6 to bus 10 at the operating
/// point) and (9) on.
fn two_links() -> Value {
    let mut g = shipped();
    let mut second = g["hvdc"][0].clone();
    second["id"] = json!("HVDC2");
    second["from_bus"] = json!(6);
    second["to_bus"] = json!(10);
    second["dc_voltage_control"] = json!("from");
    g["hvdc"].as_array_mut().expect("array").push(second);
    let op = &mut g["operating_point"];
    for (key, extra) in [("i_re_pu", [-0.5, 0.5]), ("i_im_pu", [0.0, 0.0])] {
        let list = op[key].as_array_mut().expect("currents");
        list.extend(extra.iter().map(|v| json!(v)));
    }
    g["controller"]["constraints"]["dc_power_balance"] = json!(true);
    g["controller"]["solver"]["region_samples"] = json!(40);
    g
}

/// P_from + P_to of link l, pu, computed here from the reduced network.
fn link_balance(
    d: &generator::design::Design,
    x: &DVector<f64>,
    u: &DVector<f64>,
    l: usize,
) -> f64 {
    let p = &d.op.plant;
    let v = p.converter_voltages(x, u);
    let nh = v.len();
    [2 * l, 2 * l + 1]
        .iter()
        .map(|&m| (v[m] * C64::new(u[m], u[nh + m]).conj()).re)
        .sum()
}

#[test]
fn two_links_each_have_their_own_balance() {
    let g = two_links();
    let (designed, _) = runtime::design_for(&g.to_string(), &Default::default()).expect("design");
    let d = &designed.design;
    let n = d.grid.controller.horizon;
    let fam = d
        .problem
        .families
        .iter()
        .find(|f| f.name.starts_with("DC power balance"))
        .expect("(9) family");
    assert_eq!(fam.ex.nrows(), 2);
    assert_eq!(d.qp.n_eq, 2 * n, "one equality per link and stage");
    assert_eq!(d.dc.len(), 2);
    let (nx, nu) = (d.op.x_ss.len(), d.op.u_ss.len());
    let mut seed = 0x1234_5678_u64;
    let mut uniform = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    for _ in 0..10 {
        let dir_x = DVector::from_fn(nx, |i, _| if i < nx / 2 { uniform() } else { 0.0 });
        let dir_u = DVector::from_fn(nu, |_, _| uniform());
        for l in 0..2 {
            let p0 = link_balance(d, &d.op.x_ss, &d.op.u_ss, l);
            let errors: Vec<f64> = [1e-2, 5e-3, 2.5e-3]
                .iter()
                .map(|eps| {
                    let (dx, du) = (&dir_x * *eps, &dir_u * *eps);
                    let lin = (fam.ex.row(l) * &dx)[0] + (fam.eu.row(l) * &du)[0];
                    let nl = link_balance(d, &(&d.op.x_ss + &dx), &(&d.op.u_ss + &du), l) - p0;
                    (lin - nl).abs()
                })
                .collect();
            for w in errors.windows(2) {
                let r = w[0] / w[1];
                assert!((3.0..5.0).contains(&r), "link {l}: ratio {r} ({errors:?})");
            }
        }
    }
    // Closed loop with the online MPC (the generated one has the shipped grid's size).
    let mut s = paper("mpc_dmax_1");
    s.duration_s = 3.0;
    let mut c = ClarabelMpc::new(d);
    let t = sim::simulate(d, &s, &mut c).expect("simulate");
    assert_ledger_closes(&t);
    assert!(t.dc_events.is_empty());
    let nh = nu / 2;
    let mut worst = [0.0f64; 2];
    for r in &t.rows {
        let dx = DVector::from_vec(r.x.clone()) - &d.op.x_ss;
        let du = DVector::from_vec(r.command.clone()) - &d.op.u_ss;
        for (l, w) in worst.iter_mut().enumerate() {
            let row = (fam.ex.row(l) * &dx)[0] + (fam.eu.row(l) * &du)[0];
            *w = w.max(row.abs());
        }
    }
    eprintln!(
        "two links: linearised (9) rows at the commands, max {:.2e} / {:.2e} pu; U_DC peaks {:?} pu; commands move link 2 up to {:.3} pu",
        worst[0],
        worst[1],
        t.dc_peak_deviation_pu,
        t.rows
            .iter()
            .map(|r| (r.command[1 + 1] - d.op.u_ss[2])
                .abs()
                .max((r.command[nh + 2] - d.op.u_ss[nh + 2]).abs()))
            .fold(0.0, f64::max)
    );
    assert!(worst.iter().all(|w| *w < 1e-6), "{worst:?}");
}

#[test]
fn a_dc_voltage_loop_too_fast_for_the_plant_step_is_refused() {
    let mut g = shipped();
    g["hvdc"][0]["dc_voltage_bandwidth_rad_s"] = json!(300.0);
    let mut s = paper("mpc_dmax_1");
    s.duration_s = 0.1;
    let e = runtime::run_scenario(&g.to_string(), &s)
        .expect_err("300 rad/s at 1 ms must be refused")
        .to_string();
    assert!(
        e.contains("HVDC1") && e.contains("dc_voltage_bandwidth_rad_s = 300"),
        "{e}"
    );
    // A finer plant step resolves it.
    s.plant_step_s = 0.0005;
    assert!(run(&g, &s).dc_events.is_empty());
}
