//! The linear constraint rows (10), (11) and (9) against the nonlinear quantities they
//! stand for: exact for the current polygon (it is affine in ũ), and first-order accurate
//! (error O(ε²), checked by halving ε) for the converter-voltage polygon and the DC power
//! balance, which are linearised about the operating point.

// Test helpers outside #[test] functions may panic on broken fixtures.
#![allow(clippy::expect_used, clippy::panic)]

use generator::design::{self, Design};
use generator::grid::Grid;
use generator::mpc::ConstraintFamily;
use generator::network::C64;
use nalgebra::DVector;

const FACETS: usize = 8;

fn design_with_all_constraints() -> Design {
    let mut v: serde_json::Value =
        serde_json::from_str(include_str!("../../grid.json")).expect("grid parses");
    let c = &mut v["controller"]["constraints"];
    c["current_polygon_facets"] = serde_json::json!(FACETS);
    c["voltage_polygon_facets"] = serde_json::json!(FACETS);
    c["dc_power_balance"] = serde_json::json!(true);
    // A small but wide region: few samples, some of which reach the soft bounds, so that
    // their exact penalties are established (a narrow one is an error).
    v["controller"]["solver"]["region_samples"] = serde_json::json!(40);
    v["controller"]["solver"]["region_speed_rad_s"] = serde_json::json!(3.0);
    let grid = Grid::from_json(&v.to_string()).expect("valid grid");
    design::design(grid).expect("design")
}

fn family<'a>(d: &'a Design, prefix: &str) -> &'a ConstraintFamily {
    d.problem
        .families
        .iter()
        .find(|f| f.name.starts_with(prefix))
        .unwrap_or_else(|| panic!("no family {prefix}"))
}

/// Row values E_x x̃ + E_u ũ − e.
fn linear_rows(f: &ConstraintFamily, dx: &DVector<f64>, du: &DVector<f64>) -> DVector<f64> {
    &f.ex * dx + &f.eu * du - &f.e
}

struct Rng(u64);
impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
    fn vector(&mut self, n: usize) -> DVector<f64> {
        DVector::from_fn(n, |_, _| self.uniform())
    }
}

fn normal(j: usize) -> (f64, f64) {
    let phi = 2.0 * std::f64::consts::PI * j as f64 / FACETS as f64;
    (phi.cos(), phi.sin())
}

#[test]
fn current_polygon_rows_are_the_inscribed_polygon() {
    let d = design_with_all_constraints();
    let f = family(&d, "current polygon");
    let nh = d.op.u_ss.len() / 2;
    let inscribed = (std::f64::consts::PI / FACETS as f64).cos();
    let mut rng = Rng(11);
    for _ in 0..200 {
        let du = rng.vector(2 * nh) * 3.0;
        let vals = linear_rows(f, &DVector::zeros(d.op.x_ss.len()), &du);
        for end in 0..nh {
            let limit = d.grid.hvdc[end / 2].i_ac_max_pu;
            let (re, im) = (d.op.u_ss[end] + du[end], d.op.u_ss[nh + end] + du[nh + end]);
            let mut worst = f64::NEG_INFINITY;
            for j in 0..FACETS {
                let (c, s) = normal(j);
                let want = c * re + s * im - limit * inscribed;
                let got = vals[end * FACETS + j];
                assert!(
                    (got - want).abs() < 1e-12,
                    "end {end} facet {j}: {got} vs {want}"
                );
                worst = worst.max(got);
            }
            let mag = re.hypot(im);
            // Inside the inscribed circle: every row holds; outside the circle: one fails.
            if mag <= limit * inscribed {
                assert!(worst <= 1e-12);
            }
            if mag > limit {
                assert!(worst > 0.0);
            }
        }
    }
}

/// The nonlinear |V_h + Z I_h| facet values and the DC power sum at a perturbed point.
fn nonlinear(d: &Design, dx: &DVector<f64>, du: &DVector<f64>) -> (Vec<f64>, f64) {
    let plant = &d.op.plant;
    let x = &d.op.x_ss + dx;
    let u = &d.op.u_ss + du;
    let v = plant.converter_voltages(&x, &u);
    let i = plant.converter_currents(&u);
    let nh = v.len();
    let mut facets = Vec::new();
    let inscribed = (std::f64::consts::PI / FACETS as f64).cos();
    for end in 0..nh {
        let link = &d.grid.hvdc[end / 2];
        let c = v[end] + C64::new(link.z_r_pu, link.z_x_pu) * i[end];
        for j in 0..FACETS {
            let (cs, sn) = normal(j);
            facets.push(cs * c.re + sn * c.im - link.u_dc_pu * inscribed);
        }
    }
    let p: f64 = (0..nh).map(|m| (v[m] * i[m].conj()).re).sum();
    (facets, p)
}

#[test]
fn voltage_polygon_and_dc_balance_are_first_order_accurate() {
    let d = design_with_all_constraints();
    let fv = family(&d, "converter voltage polygon");
    let fp = family(&d, "DC power balance");
    let nx = d.op.x_ss.len();
    let ng = nx / 2;
    let nu = d.op.u_ss.len();
    let (f0, p0) = nonlinear(&d, &DVector::zeros(nx), &DVector::zeros(nu));
    // At the operating point the linear rows equal the nonlinear values exactly.
    let lin0 = linear_rows(fv, &DVector::zeros(nx), &DVector::zeros(nu));
    for (a, b) in lin0.iter().zip(f0.iter()) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }
    let mut rng = Rng(5);
    for _ in 0..20 {
        let mut dir_x = rng.vector(nx);
        for k in ng..nx {
            dir_x[k] = 0.0; // the rows depend on the angles only
        }
        let dir_u = rng.vector(nu);
        let mut errors = Vec::new();
        for eps in [1e-2, 5e-3, 2.5e-3] {
            let (dx, du) = (&dir_x * eps, &dir_u * eps);
            let (fnl, pnl) = nonlinear(&d, &dx, &du);
            let lin = linear_rows(fv, &dx, &du);
            let ev = lin
                .iter()
                .zip(fnl.iter())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            let lp = (&fp.ex * &dx + &fp.eu * &du)[0];
            let ep = (lp - (pnl - p0)).abs();
            errors.push((ev, ep));
        }
        // Halving ε divides a second-order remainder by about 4 (allow 3–5).
        for w in errors.windows(2) {
            let (r1, r2) = (w[0].0 / w[1].0, w[0].1 / w[1].1);
            assert!(
                (3.0..5.0).contains(&r1),
                "voltage rows: ratio {r1} ({errors:?})"
            );
            assert!(
                (3.0..5.0).contains(&r2),
                "DC balance: ratio {r2} ({errors:?})"
            );
        }
        assert!(errors[0].0 < 1e-2 && errors[0].1 < 1e-2, "{errors:?}");
    }
}
