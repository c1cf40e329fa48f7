//! Â and B̂ (paper (17)) against central finite differences of the nonlinear f, and the
//! modes of the Kundur system with and without the HVDC link.

#![cfg(test)]

mod common;

use common::{Rng, grid, kundur_no_hvdc, shipped};
use generator::linearise::{self, ContinuousModel};
use generator::model::PlantModel;
use generator::operating_point::{self, OperatingPoint};
use nalgebra::{DMatrix, DVector};
use num_complex::Complex64 as C64;
use serde_json::Value;

/// Central-difference step.
const H: f64 = 1e-6;

fn op_of(v: &Value) -> OperatingPoint {
    operating_point::compute(&grid(v)).expect("operating point")
}

/// Central differences of f in x and u.
fn fd_jacobians(
    p: &PlantModel,
    x: &DVector<f64>,
    u: &DVector<f64>,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let (nx, nu) = (x.len(), u.len());
    let mut a = DMatrix::zeros(nx, nx);
    let mut b = DMatrix::zeros(nx, nu);
    for j in 0..nx {
        let (mut xp, mut xm) = (x.clone(), x.clone());
        xp[j] += H;
        xm[j] -= H;
        a.set_column(j, &((p.f(&xp, u) - p.f(&xm, u)) / (2.0 * H)));
    }
    for j in 0..nu {
        let (mut up, mut um) = (u.clone(), u.clone());
        up[j] += H;
        um[j] -= H;
        b.set_column(j, &((p.f(x, &up) - p.f(x, &um)) / (2.0 * H)));
    }
    (a, b)
}

/// Tolerance of a central difference of f: rounding in f, whose speed rows are
/// (Pm − Pe)/M with |Pm/M|, |Pe/M| up to S = max |Pm_k/M_k| (thousands of rad/s²), costs
/// ~ few·ε·S/h; truncation h²/6·|f'''| with |f'''| ~ |Â| ≤ 1e2 is ~1e-11. Allow 50·ε·S/h.
fn fd_tolerance(p: &PlantModel, x: &DVector<f64>, u: &DVector<f64>) -> f64 {
    let pe = p.electrical_power(x, u);
    let s = (0..p.ng())
        .map(|k| (p.pm_pu[k].abs() + pe[k].abs()) / p.inertia_pu_s2[k])
        .fold(1.0, f64::max);
    50.0 * f64::EPSILON * s / H + 1e-9
}

fn max_abs(m: &DMatrix<f64>) -> f64 {
    m.iter().fold(0.0, |a, x| a.max(x.abs()))
}

fn check_fd(
    p: &PlantModel,
    x: &DVector<f64>,
    u: &DVector<f64>,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
) {
    let (afd, bfd) = fd_jacobians(p, x, u);
    let tol = fd_tolerance(p, x, u);
    let (ea, eb) = (max_abs(&(a - &afd)), max_abs(&(b - &bfd)));
    assert!(ea < tol, "Â vs FD: {ea:e} > {tol:e}");
    assert!(eb < tol, "B̂ vs FD: {eb:e} > {tol:e}");
    // The tolerance is far below the entries themselves, so this is a real comparison.
    assert!(tol < 1e-4 * max_abs(a), "{tol:e} vs |Â| {}", max_abs(a));
    if b.ncols() > 0 {
        assert!(tol < 1e-4 * max_abs(b), "{tol:e} vs |B̂| {}", max_abs(b));
    }
}

#[test]
fn jacobians_match_finite_differences_at_the_explicit_point() {
    let op = op_of(&shipped());
    let m: ContinuousModel = linearise::linearise(&op);
    assert_eq!(m.a.shape(), (8, 8));
    assert_eq!(m.b.shape(), (8, 4));
    check_fd(&op.plant, &op.x_ss, &op.u_ss, &m.a, &m.b);
    // Structure: θ̇ rows are (0 I) and do not see u.
    for k in 0..4 {
        for j in 0..8 {
            assert_eq!(m.a[(k, j)], if j == k + 4 { 1.0 } else { 0.0 });
        }
        for j in 0..4 {
            assert_eq!(m.b[(k, j)], 0.0);
        }
    }
}

#[test]
fn jacobians_match_finite_differences_away_from_equilibrium() {
    let op = op_of(&shipped());
    let mut rng = Rng(2024);
    for _ in 0..3 {
        let x = DVector::from_fn(8, |k, _| {
            op.x_ss[k] + if k < 4 { 0.3 } else { 2.0 } * rng.sym()
        });
        let u = DVector::from_fn(4, |k, _| op.u_ss[k] + 0.5 * rng.sym());
        let (a, b) = op.plant.jacobians(&x, &u);
        check_fd(&op.plant, &x, &u, &a, &b);
    }
}

#[test]
fn jacobians_match_finite_differences_with_damping() {
    let mut v = shipped();
    for g in v["generators"].as_array_mut().expect("array") {
        g["d_pu"] = serde_json::json!(2.0);
    }
    let op = op_of(&v);
    let x = DVector::from_fn(8, |k, _| op.x_ss[k] + if k < 4 { 0.05 } else { 0.7 });
    let (a, b) = op.plant.jacobians(&x, &op.u_ss);
    check_fd(&op.plant, &x, &op.u_ss, &a, &b);
    // Damping: ∂θ̈/∂θ̇ = −D·S/(S_base ω_s) / M = −D/(2H) on the machine's own base.
    for k in 0..4 {
        let h = v["generators"][k]["h_s"].as_f64().expect("h");
        assert!((a[(4 + k, 4 + k)] + 2.0 / (2.0 * h)).abs() < 1e-12);
    }
}

fn eigenvalues(a: &DMatrix<f64>) -> Vec<C64> {
    a.complex_eigenvalues().iter().copied().collect()
}

/// Angle part of the eigenvector of `a` for eigenvalue `lambda` (inverse iteration).
fn mode_shape(a: &DMatrix<f64>, lambda: C64) -> Vec<C64> {
    let n = a.nrows();
    let shift = lambda * (1.0 + 1e-9);
    let ac = DMatrix::from_fn(n, n, |i, j| {
        C64::new(a[(i, j)], 0.0) - if i == j { shift } else { C64::new(0.0, 0.0) }
    });
    let lu = ac.lu();
    let mut v = DVector::from_fn(n, |k, _| C64::new(1.0 + k as f64, 0.5));
    for _ in 0..3 {
        v = lu.solve(&v).expect("solve");
        let s = v.norm();
        v /= C64::new(s, 0.0);
    }
    let ng = n / 2;
    let r = v.as_slice()[..ng]
        .iter()
        .copied()
        .max_by(|x, y| x.norm().total_cmp(&y.norm()))
        .expect("max");
    v.as_slice()[..ng].iter().map(|z| z / r).collect()
}

#[test]
fn kundur_modes_without_hvdc() {
    // Classical model, D = 0, loads as constant admittances. Physics:
    // - the rigid rotation of all machines changes nothing (no converter current fixed in
    //   the frame): a double zero eigenvalue (a Jordan block, so numerically ±√ε‖Â‖);
    // - Kundur, Example 12.6 (classical model): an inter-area mode ≈ 0.6 Hz (area 1
    //   against area 2) and two local modes ≈ 1.1 Hz (G1 against G2, G3 against G4);
    // - without damping the model is conservative: every pair on the imaginary axis.
    let op = op_of(&kundur_no_hvdc());
    let a = linearise::linearise(&op).a;
    let scale = max_abs(&a);
    let ev = eigenvalues(&a);
    assert_eq!(ev.len(), 8);
    let mut zero = Vec::new();
    let mut osc = Vec::new();
    for l in &ev {
        assert!(
            l.re.abs() < 1e-6 * scale,
            "undamped model, but Re λ = {}",
            l.re
        );
        if l.norm() < 1e-6 * scale {
            zero.push(*l);
        } else if l.im > 0.0 {
            osc.push(*l);
        }
    }
    assert_eq!(zero.len(), 2, "{ev:?}");
    assert_eq!(osc.len(), 3, "{ev:?}");
    osc.sort_by(|x, y| x.im.total_cmp(&y.im));
    let f: Vec<f64> = osc
        .iter()
        .map(|l| l.im / (2.0 * std::f64::consts::PI))
        .collect();
    assert!((0.4..0.8).contains(&f[0]), "inter-area {f:?}");
    assert!(
        (0.9..2.0).contains(&f[1]) && (0.9..2.0).contains(&f[2]),
        "local {f:?}"
    );

    // Mode shapes. Inter-area: G1, G2 swing together against G3, G4.
    let s = mode_shape(&a, osc[0]);
    let rel = |z: C64, w: C64| (z * w.conj()).re;
    assert!(rel(s[0], s[1]) > 0.0 && rel(s[2], s[3]) > 0.0, "{s:?}");
    assert!(rel(s[0], s[2]) < 0.0 && rel(s[1], s[3]) < 0.0, "{s:?}");
    // Local modes: within one area the two machines swing against each other and the
    // other area hardly takes part.
    for l in &osc[1..] {
        let s = mode_shape(&a, *l);
        let area1 = s[0].norm() + s[1].norm();
        let area2 = s[2].norm() + s[3].norm();
        let (i, j) = if area1 > area2 { (0, 1) } else { (2, 3) };
        assert!(rel(s[i], s[j]) < 0.0, "{s:?}");
        assert!(area1.min(area2) < 0.3 * area1.max(area2), "{s:?}");
    }

    // linearise::modes reports the same spectrum.
    let m = linearise::modes(&a).expect("modes");
    let mut f_modes: Vec<f64> = m
        .iter()
        .filter(|m| m.im > 1e-3)
        .map(|m| m.freq_hz)
        .collect();
    f_modes.sort_by(f64::total_cmp);
    for (x, y) in f_modes.iter().zip(&f) {
        assert!((x - y).abs() < 1e-9);
    }
}

#[test]
fn damping_moves_the_kundur_modes_into_the_left_half_plane() {
    // With D > 0 every oscillatory pair must acquire a negative real part (energy decays).
    let mut v = kundur_no_hvdc();
    for g in v["generators"].as_array_mut().expect("array") {
        g["d_pu"] = serde_json::json!(5.0);
    }
    let a = linearise::linearise(&op_of(&v)).a;
    for l in eigenvalues(&a) {
        if l.im.abs() > 1e-3 {
            assert!(l.re < -1e-3, "{l}");
        }
    }
}

#[test]
fn paper_explicit_point_has_exactly_one_unstable_eigenvalue() {
    // The paper's point (29)–(34) is an unstable equilibrium: one real eigenvalue with
    // positive real part. This physical model (machine data on 900 MVA converted to the
    // 100 MVA base, M = 2H·S/(S_base ω_s), loads as admittances at the power-flow
    // voltage) gives λ ≈ +0.609 1/s (and its mirror −0.609), plus three undamped pairs at
    // ≈ 0.53, 1.16 and 1.18 Hz. The paper prints 2.4661; its model scaling differs
    // (e.g. (5) has no ω_s), and the value is deliberately not matched here.
    let op = op_of(&shipped());
    let a = linearise::linearise(&op).a;
    let scale = max_abs(&a);
    let ev = eigenvalues(&a);
    let unstable: Vec<C64> = ev.iter().copied().filter(|l| l.re > 1e-6 * scale).collect();
    assert_eq!(unstable.len(), 1, "{ev:?}");
    let l = unstable[0];
    assert!(
        l.im.abs() < 1e-6 * scale,
        "the unstable eigenvalue is real: {l}"
    );
    // Hamiltonian-like structure of (θ, θ̇) with D = 0: λ and −λ come in pairs.
    assert!(ev.iter().any(|m| (m + l).norm() < 1e-6 * scale), "{ev:?}");
    // linearise::modes sorts it first.
    let modes = linearise::modes(&a).expect("modes");
    assert!((modes[0].re - l.re).abs() < 1e-9 && modes[0].damping_ratio == -1.0);
}
