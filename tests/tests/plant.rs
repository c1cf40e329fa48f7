//! The runtime's nonlinear plant (`runtime::sim`): RK4 integration, the equilibrium, the
//! DC-current saturation (12) and faults.
//!
//! * **RK4 is 4th order.** The open-loop plant (constant u_ss) from the paper's perturbed
//!   state (θ₁ + 0.1 rad), run for 2 s through `sim::simulate` with h = 2, 1 and 0.5 ms:
//!   halving the step shrinks the difference between successive solutions ~16×, and the
//!   Richardson estimate of the 1 ms error is far below 1e-6 rad.
//! * **x_ss is an equilibrium.** From x_ss with u_ss the plant stays at x_ss to 1e-9 over 2 s.
//! * **The DC limit.** `sim::saturate_dc` never lets |P_ac| at either converter end exceed
//!   U_DC·I_DC,max (random states and currents), scales both ends of the link by the same
//!   factor, and leaves currents whose power is below the limit untouched (bit for bit).
//! * **Faults re-solve the network.** A bolted fault at converter bus 7 gives a different
//!   reduced network while it lasts (|V_h1| near 0), the healthy one before and after;
//!   a line trip changes the network for good.

#![cfg(test)]

mod common_loop;

use common_loop::{GRID, design};
use nalgebra::DVector;
use runtime::controllers::OpenLoop;
use runtime::scenario::{ControllerChoice, Fault, Initial, Scenario};
use runtime::sim::{self, Plant};

/// The paper's initial perturbation of θ₁, rad.
const PERTURBATION_RAD: f64 = 0.1;

/// Open-loop run of `duration` s from x_ss + (θ offsets) with plant step h.
fn open_loop(theta_offset: Vec<f64>, h: f64, duration: f64) -> sim::Trace {
    let v = design(None);
    let d = &v.designed.design;
    let s = Scenario {
        name: format!("open_loop_h{h}"),
        duration_s: duration,
        initial: Initial {
            theta_offset_rad: theta_offset,
            speed_offset_rad_s: Vec::new(),
        },
        controller: ControllerChoice::OpenLoop,
        design: Default::default(),
        measurement: Default::default(),
        faults: Vec::new(),
        plant_step_s: h,
        pmu: None,
    };
    let mut c = OpenLoop {
        u_ss: d.op.u_ss.iter().copied().collect(),
    };
    sim::simulate(d, &s, &mut c).expect("open-loop simulation")
}

/// max over the samples and the final state of max_i |a_i − b_i| (angles only if `angles`).
fn max_diff(a: &sim::Trace, b: &sim::Trace, angles: bool) -> f64 {
    let n = if angles {
        a.x_ss.len() / 2
    } else {
        a.x_ss.len()
    };
    a.rows
        .iter()
        .map(|r| &r.x)
        .chain(std::iter::once(&a.x_final))
        .zip(
            b.rows
                .iter()
                .map(|r| &r.x)
                .chain(std::iter::once(&b.x_final)),
        )
        .flat_map(|(x, y)| x.iter().zip(y.iter()).take(n).map(|(p, q)| (p - q).abs()))
        .fold(0.0, f64::max)
}

/// RK4's global error is O(h⁴): the difference between the h and h/2 solutions shrinks by
/// 2⁴ = 16 per halving. Tolerance band [12, 20]: the ratio is 16·(1 + O(h)), and at these
/// steps the higher-order terms are a few per cent (measured ≈ 16.0).
const ORDER_RATIO_BAND: (f64, f64) = (12.0, 20.0);

/// The 1 ms plant (the runtime's default) must be accurate far beyond what the controller
/// can notice: its angle error (Richardson estimate |x_h − x_{h/2}|·16/15) below 1e-6 rad.
const RK4_1MS_ANGLE_ERROR_RAD: f64 = 1e-6;

#[test]
fn rk4_converges_at_fourth_order() {
    let p = vec![PERTURBATION_RAD];
    let t2 = open_loop(p.clone(), 0.002, 2.0);
    let t1 = open_loop(p.clone(), 0.001, 2.0);
    let t05 = open_loop(p, 0.0005, 2.0);
    // The run must move (the open loop is unstable), or the test would be vacuous.
    let moved = common_loop::max_angle_deviation(&t1, 0);
    assert!(moved > 0.1, "the open loop moved only {moved} rad in 2 s");
    let d_2_1 = max_diff(&t2, &t1, false);
    let d_1_05 = max_diff(&t1, &t05, false);
    let ratio = d_2_1 / d_1_05;
    let err_1ms = max_diff(&t1, &t05, true) * 16.0 / 15.0;
    eprintln!(
        "RK4: |x(2 ms) − x(1 ms)| = {d_2_1:.3e}, |x(1 ms) − x(0.5 ms)| = {d_1_05:.3e}, \
         ratio {ratio:.2}; 1 ms angle error ≈ {err_1ms:.3e} rad; max |θ−θss| {moved:.3} rad"
    );
    assert!(
        ratio > ORDER_RATIO_BAND.0 && ratio < ORDER_RATIO_BAND.1,
        "halving ratio {ratio} is not ~16"
    );
    assert!(err_1ms < RK4_1MS_ANGLE_ERROR_RAD, "1 ms error {err_1ms}");
}

/// x_ss, u_ss is an exact equilibrium of the plant up to rounding (the operating point's
/// residual ‖f(x_ss, u_ss)‖∞ is at rounding level, measured 0); the one unstable mode (≈ 0.6 1/s) amplifies that
/// by only e^{1.2} ≈ 3.3 over 2 s, so 1e-9 has ample margin and would catch any plant/model
/// mismatch (a wrong u_ss, saturation or network would move the state by ≫ 1e-6).
const EQUILIBRIUM_DRIFT: f64 = 1e-9;

#[test]
fn equilibrium_stays_put() {
    let v = design(None);
    let op = &v.designed.design.op;
    let f = op.plant.f(&op.x_ss, &op.u_ss);
    let residual = f.amax();
    let t = open_loop(Vec::new(), 0.001, 2.0);
    let drift = t
        .rows
        .iter()
        .map(|r| &r.x)
        .chain(std::iter::once(&t.x_final))
        .map(|x| common_loop::error(x, &t.x_ss))
        .fold(0.0, f64::max);
    // The applied input is u_ss itself: the DC saturation is inactive at the equilibrium.
    let du = t
        .rows
        .iter()
        .flat_map(|r| r.u.iter().zip(t.u_ss.iter()).map(|(a, b)| (a - b).abs()))
        .fold(0.0, f64::max);
    eprintln!(
        "equilibrium: ‖f(x_ss, u_ss)‖∞ = {residual:.2e}, drift over 2 s {drift:.2e}, Δu {du:.1e}"
    );
    assert!(residual < 1e-12, "residual {residual}");
    assert!(drift < EQUILIBRIUM_DRIFT, "drift {drift}");
    assert_eq!(du, 0.0);
}

/// Tiny deterministic generator (xorshift64), uniform in [−1, 1).
struct Rng(u64);
impl Rng {
    fn sym(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

/// |P_ac| may exceed the limit by rounding only: the saturation iterates on V_h (which
/// depends on I_h), so the limit holds to the accuracy of that iteration.
const DC_LIMIT_REL_TOL: f64 = 1e-9;

#[test]
fn dc_saturation_never_exceeds_the_limit() {
    let v = design(None);
    let d = &v.designed.design;
    let plant = &d.op.plant;
    let nh = plant.nh();
    let ng = plant.ng();
    let link = &d.grid.hvdc[0];
    let limit = link.u_dc_pu * link.i_dc_max_pu;
    let p_ac = |x: &DVector<f64>, u: &DVector<f64>| -> Vec<f64> {
        let vh = plant.converter_voltages(x, u);
        let ih = plant.converter_currents(u);
        (0..nh).map(|m| (vh[m] * ih[m].conj()).re.abs()).collect()
    };
    let mut rng = Rng(0x5EED_1234_ABCD_0001);
    let (mut active, mut worst_ratio, mut worst_before) = (0usize, 0.0f64, 0.0f64);
    for _ in 0..2000 {
        let mut x = d.op.x_ss.clone();
        for i in 0..ng {
            x[i] += 0.5 * rng.sym();
            x[ng + i] += 2.0 * rng.sym();
        }
        // Currents up to ±7 pu per component: |I| up to ~10 pu, |P| up to ~2.5× the limit.
        let u = DVector::from_fn(2 * nh, |_, _| 7.0 * rng.sym());
        let before = p_ac(&x, &u).into_iter().fold(0.0, f64::max);
        let s = sim::saturate_dc(d, plant, &x, &u, None);
        let after = p_ac(&x, &s);
        for (m, p) in after.iter().enumerate() {
            assert!(
                *p <= limit * (1.0 + DC_LIMIT_REL_TOL),
                "end {m}: |P| = {p} > {limit} (before {before}) at u = {u:?}"
            );
        }
        // One factor for the whole link (both ends, Re and Im), never amplifying.
        let k = (0..2 * nh)
            .find(|&j| u[j].abs() > 1e-3)
            .map(|j| s[j] / u[j])
            .unwrap_or(1.0);
        assert!(k > 0.0 && k <= 1.0, "scale {k}");
        for j in 0..2 * nh {
            assert!((s[j] - k * u[j]).abs() <= 1e-12 * u[j].abs().max(1.0));
        }
        if before > limit {
            active += 1;
            worst_before = worst_before.max(before / limit);
        } else {
            assert_eq!(s, u, "below the limit the currents must be untouched");
        }
        worst_ratio = worst_ratio.max(after.iter().copied().fold(0.0, f64::max) / limit);
    }
    // Currents below the limit: ±1.5 pu per component, |P| ≤ ~2.5 pu < 5.6 pu.
    for _ in 0..500 {
        let mut x = d.op.x_ss.clone();
        for i in 0..ng {
            x[i] += 0.5 * rng.sym();
        }
        let u = DVector::from_fn(2 * nh, |_, _| 1.5 * rng.sym());
        assert!(p_ac(&x, &u).iter().all(|p| *p < limit));
        assert_eq!(sim::saturate_dc(d, plant, &x, &u, None), u);
    }
    eprintln!(
        "DC limit {limit} pu: {active}/2000 random inputs saturated (up to {worst_before:.2}× the \
         limit); largest |P|/limit − 1 after saturation {:.1e}",
        worst_ratio - 1.0
    );
    assert!(
        active > 200,
        "too few saturated cases ({active}) to test anything"
    );
}

/// The limit (12) follows the DC voltage of the plant's DC circuit: U_DC(t)·I_DC,max, not
/// the set-point's. At 80 % of the set-point (the default under-voltage threshold), inputs
/// that pass at the set-point are scaled down to 80 % of its power limit.
#[test]
fn dc_saturation_follows_the_dc_voltage() {
    let v = design(None);
    let d = &v.designed.design;
    let plant = &d.op.plant;
    let nh = plant.nh();
    let link = &d.grid.hvdc[0];
    let limit = link.u_dc_pu * link.i_dc_max_pu;
    let p_max = |x: &DVector<f64>, u: &DVector<f64>| -> f64 {
        let vh = plant.converter_voltages(x, u);
        let ih = plant.converter_currents(u);
        (0..nh)
            .map(|m| (vh[m] * ih[m].conj()).re.abs())
            .fold(0.0, f64::max)
    };
    let x = d.op.x_ss.clone();
    let mut rng = Rng(0x5EED_1234_ABCD_0002);
    let mut bound = 0;
    for _ in 0..500 {
        let u = DVector::from_fn(2 * nh, |_, _| 4.5 * rng.sym());
        let before = p_max(&x, &u);
        let at_ref = sim::saturate_dc(d, plant, &x, &u, Some(&[link.u_dc_pu]));
        assert_eq!(at_ref, sim::saturate_dc(d, plant, &x, &u, None));
        let low = sim::saturate_dc(d, plant, &x, &u, Some(&[0.8 * link.u_dc_pu]));
        let after = p_max(&x, &low);
        assert!(
            after <= 0.8 * limit * (1.0 + DC_LIMIT_REL_TOL),
            "{after} > 0.8 × {limit}"
        );
        if before > 0.8 * limit && before <= limit {
            bound += 1;
            assert_eq!(at_ref, u, "within the set-point's limit: untouched");
            assert!(
                after < before,
                "at 0.8 U_DC the same input must be scaled down"
            );
        }
    }
    assert!(
        bound > 20,
        "too few inputs between the two limits ({bound})"
    );
}

/// During a bolted fault (x_f = 0.001 pu) at converter bus 7, V_7 is the fault current
/// through 0.001 pu: a few hundredths of a pu at most, against ~1 pu when healthy.
const FAULTED_BUS_VOLTAGE_PU: f64 = 0.05;

#[test]
fn faults_re_solve_the_network() {
    let v = design(None);
    let d = &v.designed.design;
    let op = &d.op;
    let faults = vec![
        Fault::BusFault {
            bus: 7,
            start_s: 0.5,
            duration_s: 0.1,
            r_pu: 0.0,
            x_pu: 0.001,
        },
        Fault::LineTrip { line: 0, at_s: 2.0 },
    ];
    let mut plant = Plant::new(d, &faults);
    let diff = |a: &generator::model::PlantModel, b: &generator::model::PlantModel| {
        let n = &a.network;
        let m = &b.network;
        [
            (&n.mg1 - &m.mg1)
                .iter()
                .map(|z| z.norm())
                .fold(0.0, f64::max),
            (&n.mg2 - &m.mg2)
                .iter()
                .map(|z| z.norm())
                .fold(0.0, f64::max),
            (&n.mh1 - &m.mh1)
                .iter()
                .map(|z| z.norm())
                .fold(0.0, f64::max),
            (&n.mh2 - &m.mh2)
                .iter()
                .map(|z| z.norm())
                .fold(0.0, f64::max),
        ]
        .into_iter()
        .fold(0.0, f64::max)
    };
    let healthy = plant.model_at(0.0).expect("healthy").clone();
    let during = plant.model_at(0.55).expect("faulted").clone();
    let cleared = plant.model_at(0.6).expect("cleared").clone();
    let tripped = plant.model_at(2.0).expect("tripped").clone();
    let v_h = |m: &generator::model::PlantModel| -> Vec<f64> {
        m.converter_voltages(&op.x_ss, &op.u_ss)
            .iter()
            .map(|z| z.norm())
            .collect()
    };
    let (vh_healthy, vh_fault, vh_tripped) = (v_h(&healthy), v_h(&during), v_h(&tripped));
    eprintln!(
        "|V_h| healthy {vh_healthy:?}, bolted fault at bus 7 {vh_fault:?}, line 0 tripped \
         {vh_tripped:?}; ‖ΔM‖ fault {:.3}, trip {:.3}",
        diff(&healthy, &during),
        diff(&healthy, &tripped)
    );
    // Before the fault: the generator's own model of the healthy grid.
    assert!(diff(&healthy, &op.plant) < 1e-12);
    // During: a different network, with the faulted converter bus near 0 V.
    assert!(diff(&healthy, &during) > 0.1);
    assert!(vh_healthy.iter().all(|v| *v > 0.9));
    assert!(vh_fault[0] < FAULTED_BUS_VOLTAGE_PU, "{vh_fault:?}");
    assert!(vh_fault[1] > vh_fault[0] * 5.0, "the far end stays up");
    // After clearing (t = start + duration): healthy again.
    assert!(diff(&healthy, &cleared) < 1e-15);
    // A trip is permanent.
    assert!(diff(&healthy, &tripped) > 1e-3);
    assert!(diff(&tripped, plant.model_at(9.0).expect("later")) < 1e-15);
    // The fault scenario's text form parses to the same faults.
    let s: Scenario = serde_json::from_value(serde_json::json!({
        "name": "f",
        "faults": [
            {"kind": "bus_fault", "bus": 7, "start_s": 0.5, "duration_s": 0.1},
            {"kind": "line_trip", "line": 0, "at_s": 2.0}
        ]
    }))
    .expect("scenario");
    assert_eq!(s.faults, faults);
    assert!(!GRID.is_empty());
}
