//! The PMU state estimator (issue 12) on its own: the phasor-to-EMF relation exact, the
//! trigonometry it carries (no `libm` in `no_std`), every bad-frame case, and unobservable
//! PMU placements refused by the generator.

#![cfg(test)]

mod common_loop;

use common_loop::*;
use generated::controller_f64 as shipped;
use generated::estimator::{self, EstimateStatus, Frame, FrameStatus};
use generator::design::SplitMix;
use nalgebra::DVector;

fn uniform(rng: &mut SplitMix) -> f64 {
    (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

/// E' = V + (Ra + jX'd) I from the plant's own terminal phasors gives the plant's EMF to
/// 1e-12, and its angle the machine angle modulo 2π (with the emitted Ra, X'd).
#[test]
fn phasor_to_emf_is_exact_without_noise() {
    let d = &design(None).designed;
    let plant = &d.design.op.plant;
    let est = &d.estimator;
    let mut rng = SplitMix(12);
    let ng = shipped::NG;
    let mut worst: f64 = 0.0;
    let mut worst_angle: f64 = 0.0;
    for _ in 0..200 {
        let x = DVector::from_fn(2 * ng, |k, _| {
            d.design.op.x_ss[k] + (uniform(&mut rng) - 0.5) * if k < ng { 8.0 } else { 2.0 }
        });
        let u = DVector::from_fn(shipped::NU, |k, _| {
            d.design.op.u_ss[k] + (uniform(&mut rng) - 0.5) * 2.0
        });
        let ph = runtime::pmu::true_phasors(&d.design, est, plant, &x, &u);
        let e = plant.emf(&x);
        for (p, &target) in shipped::PMU_TARGET.iter().enumerate() {
            if target >= ng {
                continue;
            }
            let em = estimator::internal_emf(
                [ph[p].v.re, ph[p].v.im],
                [ph[p].i.re, ph[p].i.im],
                shipped::MACHINE_R_PU[target],
                shipped::MACHINE_X_PU[target],
            );
            let err = ((em[0] - e[target].re).powi(2) + (em[1] - e[target].im).powi(2)).sqrt();
            worst = worst.max(err);
            let th = estimator::atan2(em[1], em[0]);
            worst_angle = worst_angle.max(estimator::wrap_angle(th - x[target]).abs());
        }
    }
    eprintln!("worst |E' − E| = {worst:.2e} pu, worst angle error {worst_angle:.2e} rad");
    assert!(worst <= 1e-12, "{worst}");
    assert!(worst_angle <= 1e-12, "{worst_angle}");
}

/// The estimator's own sin, cos and atan2 (no `libm` in `no_std`) against the standard
/// library's, over the range it is used on.
#[test]
fn trigonometry_matches_std() {
    let mut rng = SplitMix(5);
    let (mut es, mut ea) = (0.0f64, 0.0f64);
    for _ in 0..20000 {
        let x = (uniform(&mut rng) - 0.5) * 200.0;
        let (s, c) = estimator::sin_cos(x);
        es = es.max((s - x.sin()).abs()).max((c - x.cos()).abs());
        let (y, z) = (uniform(&mut rng) - 0.5, uniform(&mut rng) - 0.5);
        ea = ea.max((estimator::atan2(y, z) - y.atan2(z)).abs());
    }
    let (s32, c32) = estimator::sin_cos(1.0f32);
    eprintln!("sin/cos {es:.2e}, atan2 {ea:.2e}; f32 sin 1 = {s32}, cos 1 = {c32}");
    assert!(es < 1e-13, "{es}");
    assert!(ea < 1e-14, "{ea}");
    assert!((f64::from(s32) - 1f64.sin()).abs() < 1e-6);
    assert!((f64::from(c32) - 1f64.cos()).abs() < 1e-6);
}

const T_US: u64 = shipped::DT_US as u64;

/// Exact frames of every PMU at x_ss, u_ss for time stamp `stamp` (in samples).
fn clean_frames(stamp: u64) -> Vec<Frame<f64>> {
    let d = &design(None).designed;
    let op = &d.design.op;
    let ph = runtime::pmu::true_phasors(&d.design, &d.estimator, &op.plant, &op.x_ss, &op.u_ss);
    ph.iter()
        .enumerate()
        .map(|(p, z)| Frame {
            pmu: p,
            time_us: stamp * T_US,
            v_pu: [z.v.re, z.v.im],
            i_pu: [z.i.re, z.i.im],
            frequency_hz: shipped::NOMINAL_FREQUENCY_HZ,
            rocof_hz_s: 0.0,
        })
        .collect()
}

fn call(
    est: &mut shipped::Estimator,
    k: u64,
    frames: &[Frame<f64>],
) -> estimator::EstimatorOutput<f64, { shipped::NX }> {
    shipped::estimate(est, k * T_US, frames, &shipped::U_SS)
}

/// Every bad frame is rejected with its own status, counted, and leaves the estimate bit
/// for bit as if it had not been sent.
#[test]
fn every_bad_frame_is_rejected_and_changes_nothing() {
    let mut est = shipped::Estimator::new();
    let mut reference = shipped::Estimator::new();
    for e in [&mut est, &mut reference] {
        let o = call(e, 0, &[]);
        assert_eq!(o.status, EstimateStatus::NoEstimate);
        assert!(!o.arrived);
        let o = call(e, 1, &clean_frames(1));
        assert_eq!(o.status, EstimateStatus::Complete);
        assert!(o.arrived);
        assert_eq!(o.age_s, 0.0);
        for (a, b) in o.x.iter().zip(shipped::X_SS.iter()) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
    }
    let good = clean_frames(2);
    let mut bad = Vec::new();
    let mut expect = [0u32; estimator::N_FRAME_STATUS];
    let mut push = |f: Frame<f64>, s: FrameStatus| {
        bad.push(f);
        expect[s.index()] += 1;
    };
    let mut f = good[0];
    f.v_pu[0] = f64::NAN;
    push(f, FrameStatus::NonFinite);
    let mut f = good[0];
    f.rocof_hz_s = f64::INFINITY;
    push(f, FrameStatus::NonFinite);
    let mut f = good[4];
    f.v_pu = [3.0, 0.0];
    push(f, FrameStatus::Implausible);
    let mut f = good[1];
    f.i_pu = [f.i_pu[0] * 10.0, f.i_pu[1] * 10.0];
    push(f, FrameStatus::Implausible); // |E'| far from |E|
    let mut f = good[2];
    f.frequency_hz += 10.0;
    push(f, FrameStatus::Implausible);
    let mut f = good[3];
    f.i_pu = [60.0, 0.0];
    push(f, FrameStatus::Implausible);
    push(clean_frames(1)[0], FrameStatus::Stale); // its time stamp was processed
    push(clean_frames(0)[1], FrameStatus::Stale);
    push(clean_frames(3)[0], FrameStatus::FutureTimeStamp);
    let mut f = good[0];
    f.time_us += 5;
    push(f, FrameStatus::OffGrid);
    let mut f = good[0];
    f.pmu = 99;
    push(f, FrameStatus::UnknownPmu);
    // The good frames of stamp 2, one of them twice (the second is the duplicate).
    let mut all: Vec<Frame<f64>> = bad.clone();
    all.extend(good.iter().copied());
    all.push(good[5]);
    expect[FrameStatus::Duplicate.index()] += 1;
    expect[FrameStatus::Accepted.index()] += good.len() as u32;
    let o = call(&mut est, 2, &all);
    let r = call(&mut reference, 2, &good);
    assert_eq!(o.frames, expect);
    assert_eq!(o.status, EstimateStatus::Complete);
    assert!(o.x.iter().all(|v| v.is_finite()));
    assert_eq!(o.x.map(f64::to_bits), r.x.map(f64::to_bits));
    assert_eq!(o.age_s, r.age_s);
    // Bad frames alone: nothing processed, nothing propagated.
    let o = call(&mut est, 3, &bad);
    assert!(!o.arrived);
    assert_eq!(o.status, EstimateStatus::Unchanged);
    assert!(o.x.iter().all(|v| v.is_finite()));
}

/// Frames are aligned by time stamp, not by arrival: frames of one stamp arriving over
/// several calls, out of order, give the same estimate as all at once; a stamp missing a
/// PMU is used after `PDC_WAIT_SAMPLES` with the status `Partial`, and the age says how old.
#[test]
fn frames_are_aligned_by_time_stamp() {
    let mut a = shipped::Estimator::new();
    let mut b = shipped::Estimator::new();
    call(&mut a, 0, &[]);
    call(&mut b, 0, &[]);
    let f1 = clean_frames(1);
    let f2 = clean_frames(2);
    // a: everything on time. b: half of stamp 1 on time, the rest after stamp 2's frames
    // (reversed) in the next period.
    call(&mut a, 1, &f1);
    let oa = call(&mut a, 2, &f2);
    let ob1 = call(&mut b, 1, &f1[..3]);
    assert_eq!(ob1.status, EstimateStatus::NoEstimate);
    let mut late: Vec<Frame<f64>> = f2.iter().rev().copied().collect();
    late.extend(f1[3..].iter().copied());
    let ob = call(&mut b, 2, &late);
    assert_eq!(ob.frames[FrameStatus::Accepted.index()], late.len() as u32);
    assert_eq!(ob.x.map(f64::to_bits), oa.x.map(f64::to_bits));
    assert_eq!(ob.time_us, 2 * T_US);
    // Stamp 3 without PMU 0: waits, then is used as Partial.
    let mut f3 = clean_frames(3);
    f3.remove(0);
    let wait = u64::from(shipped::PDC_WAIT_SAMPLES);
    let o = call(&mut a, 3, &f3);
    assert_eq!(o.status, EstimateStatus::Unchanged);
    let mut k = 4;
    while k < 3 + wait {
        let o = call(&mut a, k, &[]);
        assert_eq!(o.status, EstimateStatus::Unchanged, "k = {k}");
        k += 1;
    }
    let o = call(&mut a, 3 + wait, &[]);
    assert_eq!(o.status, EstimateStatus::Partial);
    assert!(o.arrived);
    assert_eq!(o.time_us, 3 * T_US);
    assert!((o.age_s - wait as f64 * shipped::DT_S).abs() < 1e-12);
}

fn grid_with_pmus(buses: serde_json::Value) -> String {
    let mut v: serde_json::Value = serde_json::from_str(GRID).expect("grid");
    v["measurement"] = serde_json::json!({ "pmu_buses": buses });
    v.to_string()
}

fn estimator_for(text: &str) -> Result<generator::estimator::EstimatorDesign, String> {
    let grid = generator::grid::Grid::from_json(text).map_err(|e| e.to_string())?;
    let d = generator::design::design(grid).map_err(|e| e.to_string())?;
    generator::estimator::design(&d).map_err(|e| e.to_string())
}

/// Without PMUs nothing is observable: the generator refuses and names every state.
#[test]
fn unobservable_placements_are_refused() {
    let e = estimator_for(&grid_with_pmus(serde_json::json!([]))).expect_err("refused");
    eprintln!("{e}");
    assert!(e.contains("measurement") && e.contains("pmu_buses"), "{e}");
    for sym in ["θ_1", "θ_2", "θ_3", "θ_4", "θ̇_1", "θ̇_2", "θ̇_3", "θ̇_4"] {
        assert!(e.contains(sym), "{sym} missing from: {e}");
    }
    // One converter end without the other cannot remove M_h2·I_h: refused, naming bus 9.
    let e = estimator_for(&grid_with_pmus(serde_json::json!([7]))).expect_err("refused");
    assert!(e.contains("missing bus(es) 9"), "{e}");
    // A bus without a machine or a converter.
    let e = estimator_for(&grid_with_pmus(serde_json::json!([1, 8]))).expect_err("refused");
    assert!(
        e.contains("8") && e.contains("no (non-stiff) machine"),
        "{e}"
    );
}

/// The generator's observability decision against an independent rank test (SVD of the
/// observability matrix of (A, C), built here), for placements with fewer PMUs.
#[test]
fn observability_decision_matches_an_independent_rank_test() {
    let d = &design(None).designed.design;
    let a = &d.discrete.a;
    for buses in [
        serde_json::json!([7, 9]),
        serde_json::json!([1]),
        serde_json::json!([3, 7, 9]),
    ] {
        let text = grid_with_pmus(buses.clone());
        let got = estimator_for(&text);
        // C as the generator's doc defines it, rebuilt for the check from the accepted
        // design, or from the full design's rows for a refused one.
        let full = &design(None).designed.estimator;
        let grid = generator::grid::Grid::from_json(&text).expect("grid");
        let pmus = grid.measurement.pmus(&grid).expect("placement");
        let rows: Vec<usize> = pmus
            .iter()
            .flat_map(|p| {
                let k = full
                    .pmus
                    .iter()
                    .position(|q| q == p)
                    .expect("pmu in the full set");
                [2 * k, 2 * k + 1]
            })
            .collect();
        let c = nalgebra::DMatrix::from_fn(rows.len(), 8, |r, j| full.c[(rows[r], j)]);
        let mut o = nalgebra::DMatrix::zeros(8 * rows.len(), 8);
        let mut ck = c.clone();
        for k in 0..8 {
            let s = ck.norm();
            o.view_mut((k * rows.len(), 0), (rows.len(), 8))
                .copy_from(&(&ck / s));
            ck = &ck * a;
        }
        let sv = o.svd(false, false).singular_values;
        let smax = sv.max();
        let rank = sv.iter().filter(|s| **s > 1e-9 * smax).count();
        eprintln!(
            "{buses}: rank {rank}, generator: {}",
            got.as_ref()
                .map(|_| "accepted".to_string())
                .unwrap_or_else(|e| e.clone())
        );
        assert_eq!(got.is_ok(), rank == 8, "{buses}: rank {rank}");
    }
}
