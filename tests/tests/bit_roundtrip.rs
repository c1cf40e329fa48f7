//! Every constant compiled into the shipped controllers equals the generator's value bit for
//! bit (`to_bits`), entry by entry: the emitted literal text round-trips exactly in `f64`,
//! and in `f32` it is the nearest `f32` (`x as f32`). Also the literal writer itself on edge
//! values, and its error on a non-finite value.

#![cfg(test)]

mod common_gen;

use common_gen::{shipped_design, shipped_generated};
use generator::emit::{self, float_tokens};
use generator::grid::Scalar;
use generator::{GenError, pipeline::USED_ONLINE};
use nalgebra::{DMatrix, DVector};

/// Flatten a compiled constant (any nesting of arrays of f32 or f64) to raw bits, row-major.
trait Bits {
    fn push_bits(&self, out: &mut Vec<u64>);
}
impl Bits for f64 {
    fn push_bits(&self, out: &mut Vec<u64>) {
        out.push(self.to_bits());
    }
}
impl Bits for f32 {
    fn push_bits(&self, out: &mut Vec<u64>) {
        out.push(u64::from(self.to_bits()));
    }
}
impl<T: Bits, const N: usize> Bits for [T; N] {
    fn push_bits(&self, out: &mut Vec<u64>) {
        self.iter().for_each(|x| x.push_bits(out));
    }
}
fn bits<T: Bits>(x: &T) -> Vec<u64> {
    let mut v = Vec::new();
    x.push_bits(&mut v);
    v
}

/// (name, bits) of every array constant of a compiled controller module.
macro_rules! compiled {
    ($module:ident) => {{
        use generated::$module as m;
        compiled!(@ m; X_SS, U_SS, U_MIN, U_MAX, DU_LOWER, DU_UPPER, A_DISCRETE, B_DISCRETE,
            Q_WEIGHT, R_WEIGHT, TERMINAL_WEIGHT, LQR_GAIN, DELAY_A_POW, DELAY_A_POW_B,
            DELAY_FRAC_A, DELAY_FRAC_B, HESSIAN, LINEAR_TERM_FROM_STATE, LINEAR_TERM_CONSTANT,
            CONSTRAINT_MATRIX, CONSTRAINT_BOUND, CONSTRAINT_FROM_STATE, Z_LOWER, Z_UPPER,
            HESSIAN_CHOL_INV, CONSTRAINT_MATRIX_SCALED, CONSTRAINT_GRAM, GAIN_UNCONSTRAINED, FAST_GAIN, FAST_OFFSET,
            FAST_ROW_MARGIN_GAIN, FAST_ROW_MARGIN_OFFSET, FAST_DUAL_GAIN, FAST_DUAL_OFFSET,
            SETUP_V_GAIN, SETUP_V_OFFSET, SETUP_BOUND_GAIN, SETUP_BOUND_OFFSET, SETUP_ROW_GAIN,
            SETUP_ROW_OFFSET, SETUP_BOUND_WEIGHT, SETUP_ROW_WEIGHT, SETUP_BOUND_NORM, SETUP_ROW_NORM,
            SETUP_V_ABS_COLSUM,
            ESTIMATOR_C, ESTIMATOR_GAIN, ESTIMATOR_NOISE_STD, MACHINE_R_PU, MACHINE_X_PU,
            EMF_MAGNITUDE_PU, CONVERTER_MH2_RE, CONVERTER_MH2_IM, CONVERTER_R_SS_RE,
            CONVERTER_R_SS_IM)
    }};
    (@ $m:ident; $($name:ident),* $(,)?) => {
        vec![$((stringify!($name), bits(&$m::$name))),*]
    };
}

/// Expected bits of an f64 value in the emitted scalar type.
fn expect_bits(x: f64, scalar: Scalar) -> u64 {
    match scalar {
        Scalar::F64 => x.to_bits(),
        Scalar::F32 => u64::from((x as f32).to_bits()),
    }
}

fn row_major(m: &DMatrix<f64>) -> Vec<f64> {
    let mut v = Vec::with_capacity(m.len());
    for i in 0..m.nrows() {
        for j in 0..m.ncols() {
            v.push(m[(i, j)]);
        }
    }
    v
}

fn stacked(ms: &[DMatrix<f64>]) -> Vec<f64> {
    ms.iter().flat_map(row_major).collect()
}

fn vector(v: &DVector<f64>) -> Vec<f64> {
    v.iter().copied().collect()
}

/// The generator's design values of each item, taken from the design's own fields (not
/// from the emitter's input), for the items that map one to one onto a field.
fn design_values() -> Vec<(&'static str, Vec<f64>)> {
    let d = &shipped_design().design;
    let est = &shipped_design().estimator;
    let (qp, disc) = (&d.qp, &d.discrete);
    let mut a_pow_b = disc.a_pow_b.clone();
    // The emitted table has NP entries A^j B, j < NP; the design keeps one fewer.
    while a_pow_b.len() < disc.a_pow.len() {
        let j = a_pow_b.len();
        a_pow_b.push(&disc.a_pow[j] * &disc.b);
    }
    let law = generator::fast_law::fast_law(qp).expect("fast law");
    vec![
        ("FAST_GAIN", row_major(&law.gain.transpose())),
        ("FAST_OFFSET", vector(&law.offset)),
        (
            "FAST_ROW_MARGIN_GAIN",
            row_major(&law.row_margin_gain.transpose()),
        ),
        ("FAST_ROW_MARGIN_OFFSET", vector(&law.row_margin_offset)),
        ("FAST_DUAL_GAIN", row_major(&law.dual_gain)),
        ("FAST_DUAL_OFFSET", vector(&law.dual_offset)),
        ("X_SS", vector(&d.op.x_ss)),
        ("U_SS", vector(&d.op.u_ss)),
        ("DU_LOWER", vector(&d.problem.u_lower)),
        ("DU_UPPER", vector(&d.problem.u_upper)),
        ("A_DISCRETE", row_major(&disc.a)),
        ("B_DISCRETE", row_major(&disc.b)),
        ("Q_WEIGHT", row_major(&d.problem.q)),
        ("R_WEIGHT", row_major(&d.problem.r)),
        ("TERMINAL_WEIGHT", row_major(&d.terminal.p)),
        ("LQR_GAIN", row_major(&d.terminal.k)),
        ("DELAY_A_POW", stacked(&disc.a_pow)),
        ("DELAY_A_POW_B", stacked(&a_pow_b)),
        ("DELAY_FRAC_A", stacked(&disc.frac_a)),
        ("DELAY_FRAC_B", stacked(&disc.frac_b)),
        ("HESSIAN", row_major(&qp.h)),
        ("LINEAR_TERM_FROM_STATE", row_major(&qp.f)),
        ("LINEAR_TERM_CONSTANT", vector(&qp.f0)),
        ("CONSTRAINT_MATRIX", row_major(&qp.g)),
        ("CONSTRAINT_BOUND", vector(&qp.w0)),
        ("CONSTRAINT_FROM_STATE", row_major(&qp.s)),
        ("Z_LOWER", vector(&qp.z_lower)),
        ("Z_UPPER", vector(&qp.z_upper)),
        ("HESSIAN_CHOL_INV", row_major(&qp.r_inv)),
        ("CONSTRAINT_MATRIX_SCALED", row_major(&qp.m)),
        (
            "GAIN_UNCONSTRAINED",
            row_major(&qp.gain_unconstrained.rows(0, qp.nu).into_owned()),
        ),
        ("ESTIMATOR_C", row_major(&est.c)),
        ("ESTIMATOR_GAIN", row_major(&est.gain)),
        ("ESTIMATOR_NOISE_STD", vector(&est.noise_std)),
        ("MACHINE_R_PU", vector(&est.machine_r_pu)),
        ("MACHINE_X_PU", vector(&est.machine_x_pu)),
        ("EMF_MAGNITUDE_PU", vector(&est.emf_pu)),
        ("CONVERTER_MH2_RE", row_major(&est.mh2_re)),
        ("CONVERTER_MH2_IM", row_major(&est.mh2_im)),
        ("CONVERTER_R_SS_RE", vector(&est.r_ss_re)),
        ("CONVERTER_R_SS_IM", vector(&est.r_ss_im)),
    ]
}

fn compare_bits(what: &str, name: &str, expected: &[u64], have: &[u64]) {
    assert_eq!(
        expected.len(),
        have.len(),
        "{what}: {name} has {} entries, expected {}",
        have.len(),
        expected.len()
    );
    for (k, (e, h)) in expected.iter().zip(have).enumerate() {
        assert_eq!(
            e, h,
            "{what}: {name}[{k}] has bits {h:#x}, the generator's value has {e:#x}"
        );
    }
}

fn check_module(scalar: Scalar, table: Vec<(&'static str, Vec<u64>)>) {
    let generated = shipped_generated(scalar);
    let items = &generated.emitted.items;
    // Same set of names: nothing emitted is left unchecked, nothing checked is not emitted.
    let mut emitted_names: Vec<&str> = items.iter().map(|i| i.name.as_str()).collect();
    let mut table_names: Vec<&str> = table.iter().map(|t| t.0).collect();
    emitted_names.sort_unstable();
    table_names.sort_unstable();
    assert_eq!(
        emitted_names, table_names,
        "{scalar:?}: emitted items vs compiled table"
    );
    let mut entries = 0usize;
    for item in items {
        let (_, have) = table
            .iter()
            .find(|t| t.0 == item.name)
            .expect("name in table");
        let expected: Vec<u64> = item
            .values
            .iter()
            .map(|x| expect_bits(*x, scalar))
            .collect();
        compare_bits(&format!("{scalar:?} emitted"), &item.name, &expected, have);
        entries += have.len();
    }
    // The emitter's input carries the design's own numbers.
    for (name, values) in design_values() {
        let (_, have) = table.iter().find(|t| t.0 == name).expect("name in table");
        let expected: Vec<u64> = values.iter().map(|x| expect_bits(*x, scalar)).collect();
        compare_bits(&format!("{scalar:?} design"), name, &expected, have);
    }
    for name in USED_ONLINE {
        assert!(table_names.contains(&name), "{name} used online is checked");
    }
    eprintln!(
        "{scalar:?}: {} arrays, {entries} entries equal bit for bit",
        items.len()
    );
    assert!(entries > 10_000, "the big matrices were compared");
}

#[test]
fn f64_constants_round_trip_bit_for_bit() {
    check_module(Scalar::F64, compiled!(controller_f64));
}

#[test]
fn f32_constants_are_the_nearest_f32() {
    check_module(Scalar::F32, compiled!(controller_f32));
}

#[test]
fn box_bounds_are_u_ss_plus_deviation_bounds() {
    let d = &shipped_design().design;
    use generated::controller_f64 as c;
    for i in 0..c::NU {
        let lo = d.op.u_ss[i] + d.problem.u_lower[i];
        let hi = d.op.u_ss[i] + d.problem.u_upper[i];
        assert!(
            (c::U_MIN[i] - lo).abs() <= 1e-12,
            "U_MIN[{i}] = {} vs {lo}",
            c::U_MIN[i]
        );
        assert!(
            (c::U_MAX[i] - hi).abs() <= 1e-12,
            "U_MAX[{i}] = {} vs {hi}",
            c::U_MAX[i]
        );
    }
}

#[test]
fn scalars_dimensions_counts_and_wiring() {
    let designed = shipped_design();
    let d = &designed.design;
    for scalar in [Scalar::F64, Scalar::F32] {
        let e = &shipped_generated(scalar).emitted;
        let dim = |n: &str| e.dims.iter().find(|x| x.0 == n).map(|x| x.1);
        let scal = |n: &str| e.scalars.iter().find(|x| x.0 == n).map(|x| x.1);
        let count = |n: &str| e.counts.iter().find(|x| x.0 == n).map(|x| x.1);
        assert_eq!(count("MAX_ITERATIONS"), Some(designed.cap.cap));
        assert_eq!(scal("DT_S"), Some(d.discrete.dt_s));
        macro_rules! same {
            ($m:ident, $t:ty) => {{
                use generated::$m as m;
                assert_eq!(dim("NX"), Some(m::NX));
                assert_eq!(dim("NU"), Some(m::NU));
                assert_eq!(dim("NZ"), Some(m::NZ));
                assert_eq!(dim("NC"), Some(m::NC));
                assert_eq!(dim("N_EQ"), Some(m::N_EQ));
                assert_eq!(dim("N_HORIZON"), Some(m::N_HORIZON));
                assert_eq!(dim("NP"), Some(m::NP));
                assert_eq!(dim("NS"), Some(m::NS));
                assert_eq!(dim("MAX_DELAY_SAMPLES"), Some(m::MAX_DELAY_SAMPLES));
                assert_eq!(m::NZ, d.qp.nz);
                assert_eq!(m::NC, d.qp.nc());
                assert_eq!(m::N_EQ, d.qp.n_eq);
                assert_eq!(m::MAX_ITERATIONS, designed.cap.cap);
                assert_eq!(m::DATA.settings.max_iter, designed.cap.cap);
                assert_eq!(
                    u64::from(m::MAX_LOST_SAMPLES),
                    d.grid.controller.delay.max_lost_samples as u64
                );
                for (name, v) in [
                    ("DT_S", m::DT_S),
                    ("ANGLE_PLAUSIBLE_RAD", m::ANGLE_PLAUSIBLE_RAD),
                    ("SPEED_PLAUSIBLE_RAD_S", m::SPEED_PLAUSIBLE_RAD_S),
                ] {
                    let want = scal(name).expect("scalar emitted");
                    assert_eq!(bits(&v), vec![expect_bits(want, scalar)], "{name}");
                }
                let (tp, td, tz, tinf) = e.solver_tolerances;
                let s = m::SETTINGS;
                assert_eq!(bits(&s.primal_tol), vec![expect_bits(tp, scalar)]);
                assert_eq!(bits(&s.dual_tol), vec![expect_bits(td, scalar)]);
                assert_eq!(bits(&s.zero_tol), vec![expect_bits(tz, scalar)]);
                assert_eq!(bits(&s.inf_bound), vec![expect_bits(tinf, scalar)]);
                // DATA points at the arrays checked above.
                let data = &m::DATA;
                assert!(std::ptr::eq(data.qp.r_inv, &m::HESSIAN_CHOL_INV));
                assert!(std::ptr::eq(data.qp.m, &m::CONSTRAINT_MATRIX_SCALED));
                assert!(
                    data.qp
                        .gram
                        .is_some_and(|g| std::ptr::eq(g, &m::CONSTRAINT_GRAM[..]))
                );
                assert!(std::ptr::eq(data.f, &m::LINEAR_TERM_FROM_STATE));
                assert!(std::ptr::eq(data.f0, &m::LINEAR_TERM_CONSTANT));
                assert!(std::ptr::eq(data.w0, &m::CONSTRAINT_BOUND));
                assert!(std::ptr::eq(data.s, &m::CONSTRAINT_FROM_STATE));
                assert!(std::ptr::eq(data.z_lower, &m::Z_LOWER));
                assert!(std::ptr::eq(data.z_upper, &m::Z_UPPER));
                assert!(std::ptr::eq(data.x_ss, &m::X_SS));
                assert!(std::ptr::eq(data.u_ss, &m::U_SS));
                assert!(std::ptr::eq(data.du_lower, &m::DU_LOWER));
                assert!(std::ptr::eq(data.du_upper, &m::DU_UPPER));
                assert!(std::ptr::eq(data.a, &m::A_DISCRETE));
                assert!(std::ptr::eq(data.b, &m::B_DISCRETE));
                assert!(std::ptr::eq(data.a_pow, &m::DELAY_A_POW));
                assert!(std::ptr::eq(data.a_pow_b, &m::DELAY_A_POW_B));
                assert!(std::ptr::eq(data.frac_a, &m::DELAY_FRAC_A));
                assert!(std::ptr::eq(data.frac_b, &m::DELAY_FRAC_B));
                assert!(std::ptr::eq(data.fast.gain, &m::FAST_GAIN));
                assert!(std::ptr::eq(data.fast.offset, &m::FAST_OFFSET));
                assert!(std::ptr::eq(
                    data.fast.row_margin_gain,
                    &m::FAST_ROW_MARGIN_GAIN
                ));
                assert!(std::ptr::eq(
                    data.fast.row_margin_offset,
                    &m::FAST_ROW_MARGIN_OFFSET
                ));
                assert_eq!(data.fast.pinned_first, m::FAST_PINNED_FIRST);
                assert_eq!(data.fast.dual_gain.as_ptr(), m::FAST_DUAL_GAIN.as_ptr());
                assert_eq!(data.fast.dual_offset.as_ptr(), m::FAST_DUAL_OFFSET.as_ptr());
                assert_eq!(data.qp.n_eq, m::N_EQ);
                assert_eq!(data.horizon, m::N_HORIZON);
                let _: $t = m::DT_S;
            }};
        }
        match scalar {
            Scalar::F64 => same!(controller_f64, f64),
            Scalar::F32 => same!(controller_f32, f32),
        }
    }
}

fn literal(x: f64, scalar: Scalar) -> String {
    float_tokens(x, scalar, "T", 0, 0)
        .expect("finite")
        .to_string()
        .replace(' ', "")
}

#[test]
fn float_literals_are_shortest_round_trip() {
    let cases_f64 = [
        (-0.0, "-0.0"),
        (5e-324, "5e-324"),
        (f64::MAX, "1.7976931348623157e308"),
        (1e-20, "1e-20"),
        (-1e-20, "-1e-20"),
        (0.1, "0.1"),
        (-2.9000000000000004, "-2.9000000000000004"),
    ];
    for (x, want) in cases_f64 {
        let text = literal(x, Scalar::F64);
        assert_eq!(text, want, "f64 literal of {x:e}");
        let back: f64 = text.parse().expect("the literal parses");
        assert_eq!(
            back.to_bits(),
            x.to_bits(),
            "f64 literal {text} round-trips"
        );
    }
    let cases_f32 = [
        (-0.0, "-0.0"),
        (5e-324, "0.0"),
        (1e-20, "1e-20"),
        (0.1, "0.1"),
        (f64::from(f32::MAX), "3.4028235e38"),
        (1.0 / 3.0, "0.33333334"),
    ];
    for (x, want) in cases_f32 {
        let text = literal(x, Scalar::F32);
        assert_eq!(text, want, "f32 literal of {x:e}");
        let back: f32 = text.parse().expect("the literal parses");
        assert_eq!(back.to_bits(), (x as f32).to_bits(), "f32 literal {text}");
    }
}

#[test]
fn non_finite_values_are_errors_naming_matrix_and_index() {
    for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        for scalar in [Scalar::F64, Scalar::F32] {
            let err = float_tokens(x, scalar, "HESSIAN", 3, 7).expect_err("non-finite");
            assert!(
                matches!(&err, GenError::NonFinite { matrix, row: 3, col: 7 } if matrix == "HESSIAN"),
                "{err:?}"
            );
        }
    }
    // A finite f64 that overflows f32 is non-finite in the f32 controller.
    assert!(matches!(
        float_tokens(f64::MAX, Scalar::F32, "X", 0, 1),
        Err(GenError::NonFinite { .. })
    ));
    // Through the whole emitter: a matrix entry, a stack entry and a vector entry.
    let base = shipped_generated(Scalar::F64).emitted.clone();
    let cases = [
        ("HESSIAN", 5usize, 2usize, None, "HESSIAN"),
        ("DELAY_A_POW", 3, 4, Some(2usize), "DELAY_A_POW[2]"),
        ("X_SS", 0, 6, None, "X_SS"),
    ];
    for (name, row, col, mat, want) in cases {
        for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut input = base.clone();
            let item = input
                .items
                .iter_mut()
                .find(|i| i.name == name)
                .expect("item exists");
            let k = mat.unwrap_or(0) * item.rows * item.cols + row * item.cols + col;
            item.values[k] = x;
            let err = emit::emit(&input).expect_err("a non-finite value must not be emitted");
            assert!(
                matches!(&err, GenError::NonFinite { matrix, row: r, col: c }
                    if matrix == want && *r == row && *c == col),
                "{name} with {x}: {err:?}"
            );
            assert!(err.to_string().contains(&format!("{want}[{row}][{col}]")));
        }
    }
}
