//! Discretisation, terminal weight and condensed Hessian of the shipped design, checked
//! with the test's own numerics: ZOH against RK4, the report's eigenvalue claim (ZOH keeps
//! the undamped modes on the unit circle, Euler pushes them out), the Riccati equation and
//! closed-loop stability of the LQR gain, and H positive definite with its condition number.

#![cfg(test)]

mod common_design;

use common_design::{
    Rng, design_of, inf_norm, max_abs, rk4, shipped_design, weights, with_controller,
};
use generator::grid::Discretisation;
use nalgebra::{Complex, DMatrix, DVector};

fn eigenvalues(m: &DMatrix<f64>) -> Vec<Complex<f64>> {
    m.complex_eigenvalues().iter().copied().collect()
}

#[test]
fn zoh_matches_rk4_over_one_sample() {
    let d = shipped_design();
    assert_eq!(d.discrete.method, Discretisation::Zoh);
    let (a_c, b_c) = (&d.continuous.a, &d.continuous.b);
    let (a, b) = (&d.discrete.a, &d.discrete.b);
    let t = d.discrete.dt_s;
    assert_eq!(t, 0.02);
    let mut rng = Rng(0x2011);
    let mut worst: f64 = 0.0;
    for _ in 0..6 {
        let x = rng.state(a.nrows(), 0.5, 1.0);
        let u = DVector::from_fn(b.ncols(), |_, _| rng.sym());
        let want = rk4(a_c, b_c, &x, &u, t, 1000);
        let got = a * &x + b * &u;
        let dev = inf_norm(&(&got - &want)) / inf_norm(&want);
        worst = worst.max(dev);
        assert!(dev <= 1e-9, "ZOH vs RK4: relative deviation {dev:e}");
        // Columns separately too: A alone (u = 0) and B alone (x = 0).
        let zero_u = DVector::zeros(b.ncols());
        let want_a = rk4(a_c, b_c, &x, &zero_u, t, 1000);
        assert!(inf_norm(&(a * &x - &want_a)) / inf_norm(&want_a) <= 1e-9);
        let want_b = rk4(a_c, b_c, &DVector::zeros(a.nrows()), &u, t, 1000);
        assert!(inf_norm(&(b * &u - &want_b)) / inf_norm(&want_b) <= 1e-9);
    }
    println!("ZOH vs RK4 worst relative deviation {worst:e}");
    // The other discretisation in the design is Euler: I + ÂT, B̂T exactly.
    let (method, ea, eb) = &d.other_discretisation;
    assert_eq!(*method, Discretisation::Euler);
    let n = a.nrows();
    assert!(max_abs(&(ea - (DMatrix::identity(n, n) + a_c * t))) <= 1e-15);
    assert!(max_abs(&(eb - b_c * t)) <= 1e-15);
}

#[test]
fn zoh_keeps_undamped_modes_on_unit_circle_euler_does_not() {
    let d = shipped_design();
    // The premise: Â has undamped oscillatory modes (d_pu = 0 in the shipped grid).
    let cont = eigenvalues(&d.continuous.a);
    let oscillatory: Vec<_> = cont.iter().filter(|l| l.im.abs() > 1e-3).collect();
    assert_eq!(oscillatory.len(), 6, "continuous eigenvalues {cont:?}");
    for l in &oscillatory {
        assert!(l.re.abs() < 1e-9, "continuous mode {l} is not undamped");
    }
    let w_min = oscillatory
        .iter()
        .map(|l| l.im.abs())
        .fold(f64::INFINITY, f64::min);
    let t = d.discrete.dt_s;
    // ZOH: e^{jωT}, modulus 1.
    let zoh: Vec<_> = eigenvalues(&d.discrete.a)
        .into_iter()
        .filter(|l| l.im.abs() > 1e-6)
        .collect();
    assert_eq!(zoh.len(), 6, "ZOH eigenvalues {zoh:?}");
    let worst_zoh = zoh
        .iter()
        .map(|l| (l.norm() - 1.0).abs())
        .fold(0.0, f64::max);
    assert!(
        worst_zoh <= 1e-9,
        "ZOH moduli deviate from 1 by {worst_zoh:e}"
    );
    // Euler: 1 + jωT, modulus √(1 + ω²T²) > 1.
    let (_, ea, _) = &d.other_discretisation;
    let euler: Vec<_> = eigenvalues(ea)
        .into_iter()
        .filter(|l| l.im.abs() > 1e-6)
        .collect();
    assert_eq!(euler.len(), 6, "Euler eigenvalues {euler:?}");
    let least_euler = euler.iter().map(|l| l.norm()).fold(f64::INFINITY, f64::min);
    assert!(
        least_euler > 1.0 + 1e-4,
        "smallest Euler modulus {least_euler}"
    );
    let expected = (1.0 + (w_min * t).powi(2)).sqrt();
    assert!(
        (least_euler - expected).abs() <= 1e-9,
        "Euler modulus {least_euler} vs √(1 + ω²T²) = {expected}"
    );
    println!("ZOH |λ| − 1 worst {worst_zoh:e}; Euler smallest |λ| {least_euler}");
}

#[test]
fn lqr_terminal_weight_solves_the_riccati_equation_and_stabilises() {
    let d = shipped_design();
    let (a, b) = (&d.discrete.a, &d.discrete.b);
    let (nx, nu) = (a.nrows(), b.ncols());
    let (q, r) = weights(&d.grid, nx, nu);
    assert_eq!(d.problem.q, q);
    assert_eq!(d.problem.r, r);
    let p = &d.terminal.p;
    assert_eq!(&d.problem.p, p);
    assert!(max_abs(&(p - p.transpose())) <= 1e-9 * max_abs(p));
    let p_eigs = p.clone().symmetric_eigen().eigenvalues;
    let p_min = p_eigs.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(p_min > -1e-9 * max_abs(p), "P has eigenvalue {p_min}");
    let s = &r + b.transpose() * p * b;
    let k = s
        .clone()
        .cholesky()
        .expect("R + BᵀPB is PD")
        .solve(&(b.transpose() * p * a));
    let residual = a.transpose() * p * a - a.transpose() * p * b * &k + &q - p;
    let rel = residual.norm() / p.norm();
    assert!(rel <= 1e-10, "relative Riccati residual {rel:e}");
    assert!(
        max_abs(&(&k - &d.terminal.k)) <= 1e-8 * max_abs(&k),
        "gain differs"
    );
    let rho = eigenvalues(&(a - b * &k))
        .iter()
        .map(|l| l.norm())
        .fold(0.0, f64::max);
    assert!(rho < 1.0, "closed-loop spectral radius {rho}");
    assert!((rho - d.terminal.closed_loop_spectral_radius).abs() <= 1e-9);
    // Open loop is unstable (the real mode at +0.609 1/s), so the stabilisation is real.
    let open = eigenvalues(a).iter().map(|l| l.norm()).fold(0.0, f64::max);
    assert!(open > 1.01, "open-loop spectral radius {open}");
    println!("Riccati residual {rel:e}, ρ(A − BK) = {rho}, ρ(A) = {open}");
}

#[test]
fn condensed_hessian_is_positive_definite_with_reported_condition() {
    for n in [10, 20] {
        // N = 20 with a lighter exact-penalty sampling (100 states): only H is checked.
        let owned;
        let d = if n == 10 {
            shipped_design()
        } else {
            owned = design_of(&with_controller(|c| {
                c["horizon"] = n.into();
                c["solver"]["region_samples"] = 100.into();
            }));
            &owned
        };
        let h = &d.qp.h;
        assert_eq!(h.nrows(), d.qp.nz);
        assert_eq!(max_abs(&(h - h.transpose())), 0.0);
        let chol = h.clone().cholesky().expect("H is positive definite");
        let l = chol.l();
        assert!(max_abs(&(&l * l.transpose() - h)) <= 1e-10 * max_abs(h));
        let eig = h.clone().symmetric_eigen().eigenvalues;
        let lo = eig.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = eig.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        assert!(lo > 0.0);
        let cond = hi / lo;
        let dev = (cond - d.qp.condition_number).abs() / cond;
        assert!(
            dev <= 1e-8,
            "cond(H) {} vs test {cond}",
            d.qp.condition_number
        );
        // The stored factor is the same H = RᵀR.
        let rc = &d.qp.r_chol;
        assert!(max_abs(&(rc.transpose() * rc - h)) <= 1e-10 * max_abs(h));
        println!("N = {n}: cond(H) = {cond:e} (λ {lo:e} … {hi:e})");
    }
}
