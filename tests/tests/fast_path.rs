//! The fast common path of the shipped controllers (`generated/src/fast.rs`, the emitted
//! `FAST_*` items) and the kept LDLᵀ factor of the warm start give the solver's answer.
//!
//! The reference is `qp::solve` from a cold workspace on f = F p + f₀, w = w₀ + S p (the
//! solver's own path, which uses neither the fast law nor a kept factor). From a fresh
//! workspace the solver needs at least one iteration on every one of these QPs (the slack
//! bound enters), so a zero-iteration answer of `mpc::solve_qp` that seeded nothing from
//! the base guess (`Workspace::seeded_len() == 0`, see `tests/tests/base_guess.rs`) is the
//! fast path.

use generated::mpc::{self, ControllerData};
use generated::qp::{self, Real, Status, Workspace};
use generated::{controller_f32 as c32, controller_f64 as c64};

struct Rng(u64);
impl Rng {
    fn sym(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

fn mat_vec<T: Real, const R: usize, const C: usize>(m: &[[T; C]; R], x: &[T; C]) -> [T; R] {
    let mut out = [T::ZERO; R];
    for (o, row) in out.iter_mut().zip(m.iter()) {
        for (a, b) in row.iter().zip(x.iter()) {
            *o += *a * *b;
        }
    }
    out
}

/// The cold reference: (status, z).
fn cold<
    T: Real,
    const NX: usize,
    const NU: usize,
    const NZ: usize,
    const NC: usize,
    const NP: usize,
    const NS: usize,
>(
    d: &ControllerData<'_, T, NX, NU, NZ, NC, NP, NS>,
    p: &[T; NX],
) -> (Status, [T; NZ]) {
    let mut f = mat_vec(d.f, p);
    let mut w = mat_vec(d.s, p);
    for (a, b) in f.iter_mut().zip(d.f0.iter()) {
        *a += *b;
    }
    for (a, b) in w.iter_mut().zip(d.w0.iter()) {
        *a += *b;
    }
    let mut ws = Box::new(Workspace::<T, NZ, NC>::new());
    let info = qp::solve(&d.qp, &f, &w, d.z_lower, d.z_upper, &d.settings, &mut ws);
    (info.status, *ws.z())
}

fn parameter(rng: &mut Rng, scale: f64) -> [f64; 8] {
    let mut p = [0.0; 8];
    for (i, v) in p.iter_mut().enumerate() {
        // Angles in rad, speeds in rad/s (a tenth of the angle scale).
        *v = rng.sym() * if i < 4 { scale } else { 0.1 * scale };
    }
    p
}

#[test]
fn fast_path_answers_equal_the_cold_solver_f64() {
    let d = &c64::DATA;
    let mut rng = Rng(0x0fa5_7a11);
    let (mut hits, mut misses) = (0, 0);
    for k in 0..400 {
        let scale = [1e-3, 1e-2, 0.05, 0.2][k % 4];
        let p = parameter(&mut rng, scale);
        let mut ws = Box::new(Workspace::new());
        let info = mpc::solve_qp(d, &mut ws, &p);
        let (st, zc) = cold(d, &p);
        assert_eq!(st, Status::Solved, "reference at case {k}");
        assert_eq!(info.status, Status::Solved, "case {k}");
        let err = ws
            .z()
            .iter()
            .zip(zc.iter())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(
            err <= 1e-9,
            "case {k} (iterations {}): |z − z_cold| = {err:e}",
            info.iterations
        );
        if info.iterations == 0 && ws.seeded_len() == 0 {
            hits += 1;
        } else {
            misses += 1;
        }
    }
    eprintln!("fast path: {hits} hits, {misses} solver calls");
    assert!(
        hits >= 50 && misses >= 50,
        "both branches exercised: {hits} / {misses}"
    );
}

#[test]
fn fast_path_answers_equal_the_cold_solver_f32() {
    let d = &c32::DATA;
    let mut rng = Rng(0x0fa5_7a12);
    let mut hits = 0;
    for k in 0..200 {
        let scale = [1e-3, 1e-2, 0.05, 0.2][k % 4];
        let p = parameter(&mut rng, scale).map(|v| v as f32);
        let mut ws = Box::new(Workspace::new());
        let info = mpc::solve_qp(d, &mut ws, &p);
        let (st, zc) = cold(d, &p);
        if st != Status::Solved {
            continue;
        }
        assert_eq!(info.status, Status::Solved, "case {k}");
        let err = ws
            .z()
            .iter()
            .zip(zc.iter())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
        // The two f32 evaluations round differently (cond(H) amplifies it): 1e-3 pu.
        assert!(err <= 1e-3, "case {k}: |z − z_cold| = {err:e}");
        hits += usize::from(info.iterations == 0 && ws.seeded_len() == 0);
    }
    assert!(hits >= 20, "fast path used: {hits}");
}

/// Closed loop on the linear model, warm along the trajectory (fast path, kept factor,
/// adopted working set): every answer equals the cold solver's, and the warm steps need
/// no more iterations in total than the cold solves.
#[test]
fn warm_sequence_with_kept_factor_equals_cold_f64() {
    let d = &c64::DATA;
    let mut rng = Rng(0x5e9_0001);
    let (mut warm_it, mut cold_it, mut steps) = (0u64, 0u64, 0);
    for seq in 0..12 {
        let mut x = parameter(&mut rng, [0.1, 0.3, 0.5][seq % 3]);
        let mut ws = Box::new(Workspace::new());
        for k in 0..60 {
            let info = mpc::solve_qp(d, &mut ws, &x);
            let mut f = mat_vec(d.f, &x);
            let mut w = mat_vec(d.s, &x);
            for (a, b) in f.iter_mut().zip(d.f0.iter()) {
                *a += *b;
            }
            for (a, b) in w.iter_mut().zip(d.w0.iter()) {
                *a += *b;
            }
            let mut wc = Box::new(Workspace::new());
            let ic = qp::solve(&d.qp, &f, &w, d.z_lower, d.z_upper, &d.settings, &mut wc);
            assert_eq!(
                (info.status, ic.status),
                (Status::Solved, Status::Solved),
                "seq {seq} step {k}"
            );
            let err = ws
                .z()
                .iter()
                .zip(wc.z().iter())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(
                err <= 1e-9,
                "seq {seq} step {k}: |z_warm − z_cold| = {err:e}"
            );
            warm_it += u64::from(info.iterations);
            cold_it += u64::from(ic.iterations);
            steps += 1;
            let mut u = [0.0; 4];
            u.copy_from_slice(&ws.z()[..4]);
            let mut next = mat_vec(d.a, &x);
            let bu = mat_vec(d.b, &u);
            for (a, b) in next.iter_mut().zip(bu.iter()) {
                *a += *b;
            }
            x = next;
        }
    }
    eprintln!("{steps} steps: warm {warm_it} iterations, cold {cold_it}");
    assert!(warm_it < cold_it, "warm {warm_it} vs cold {cold_it}");
}
