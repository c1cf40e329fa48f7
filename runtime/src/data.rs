//! `ControllerData` of a design at run time, for const sizes chosen by the caller and either
//! scalar type: the same numbers the emitter prints (f32 values are `as f32` of the f64
//! design), for designs other than the shipped one (another δ_max, horizon or d_max). Used by
//! the runtime's controllers and by the benchmarks.

use generated::fast::{FastLaw, SetupMaps};
use generated::mpc::ControllerData;
use generated::qp::{QpData, Real, Settings};
use generator::grid::Scalar;
use generator::mpc::NO_BOUND;
use generator::pipeline::Designed;
use nalgebra::{DMatrix, DVector};

/// States of the shipped grid (the sizes below are the shipped controller's).
pub const NX: usize = generated::controller_f64::NX;
/// Inputs of the shipped grid.
pub const NU: usize = generated::controller_f64::NU;
/// Sub-sample steps of the shipped grid.
pub const NS: usize = generated::controller_f64::NS;

/// The data type for one size.
pub type Data<T, const NZ: usize, const NC: usize, const NP: usize> =
    ControllerData<'static, T, NX, NU, NZ, NC, NP, NS>;

/// The data type for any grid's size (NX states, NU inputs, NS sub-sample steps too).
pub type SizedData<
    T,
    const NX: usize,
    const NU: usize,
    const NZ: usize,
    const NC: usize,
    const NP: usize,
    const NS: usize,
> = ControllerData<'static, T, NX, NU, NZ, NC, NP, NS>;

pub(crate) fn leak<T: 'static>(v: T) -> &'static T {
    Box::leak(Box::new(v))
}

pub(crate) fn vector<T: Real, const N: usize>(
    v: &DVector<f64>,
    what: &str,
) -> Result<[T; N], String> {
    if v.len() != N {
        return Err(format!("{what} has {} entries, expected {N}", v.len()));
    }
    let mut out = [T::ZERO; N];
    for (o, x) in out.iter_mut().zip(v.iter()) {
        *o = T::from_f64(*x);
    }
    Ok(out)
}

/// A matrix on the heap (the large ones would not fit a thread's stack comfortably).
pub(crate) fn matrix<T: Real, const R: usize, const C: usize>(
    m: &DMatrix<f64>,
    what: &str,
) -> Result<&'static [[T; C]; R], String> {
    if m.shape() != (R, C) {
        return Err(format!(
            "{what} is {}×{}, expected {R}×{C}",
            m.nrows(),
            m.ncols()
        ));
    }
    let rows: Vec<[T; C]> = (0..R)
        .map(|i| {
            let mut row = [T::ZERO; C];
            for (j, v) in row.iter_mut().enumerate() {
                *v = T::from_f64(m[(i, j)]);
            }
            row
        })
        .collect();
    let boxed = <Box<[[T; C]; R]>>::try_from(rows.into_boxed_slice())
        .map_err(|_| format!("{what}: size"))?;
    Ok(Box::leak(boxed))
}

fn stack<T: Real, const K: usize, const R: usize, const C: usize>(
    ms: &[DMatrix<f64>],
    what: &str,
) -> Result<&'static [[[T; C]; R]; K], String> {
    if ms.len() != K {
        return Err(format!("{what} has {} matrices, expected {K}", ms.len()));
    }
    let mut out = Box::new([[[T::ZERO; C]; R]; K]);
    for (o, m) in out.iter_mut().zip(ms.iter()) {
        *o = *matrix::<T, R, C>(m, what)?;
    }
    Ok(Box::leak(out))
}

/// The Gram table of the rows [R⁻¹; M] as the emitter prints it (`generator::gram`, formed
/// in f64 from the rows rounded to `scalar`, then rounded once to `T`), leaked:
/// (NZ + NC)² entries, dimensionless.
fn gram<T: Real + 'static>(
    r_inv: &DMatrix<f64>,
    m: &DMatrix<f64>,
    scalar: Scalar,
    nz: usize,
    nc: usize,
) -> Result<&'static [T], String> {
    let table = generator::gram::gram_table(r_inv, m, scalar);
    if table.len() != generated::qp::gram_len(nz, nc) {
        return Err(format!(
            "Gram table has {} entries, expected ({nz} + {nc})²",
            table.len()
        ));
    }
    let v: Vec<T> = table.iter().map(|x| T::from_f64(*x)).collect();
    Ok(Vec::leak(v))
}

/// Build (and leak) the controller data of `designed` in scalar `T`, exactly as the
/// emitter prints it (f32 values are `as f32` of the f64 design).
pub fn build<T: Real + 'static, const NZ: usize, const NC: usize, const NP: usize>(
    designed: &Designed,
    scalar: Scalar,
) -> Result<&'static Data<T, NZ, NC, NP>, String> {
    build_sized::<T, NX, NU, NZ, NC, NP, NS>(designed, scalar)
}

/// [`build`] for a grid of any size (e.g. the fault sweep's larger grids).
pub fn build_sized<
    T: Real + 'static,
    const NX: usize,
    const NU: usize,
    const NZ: usize,
    const NC: usize,
    const NP: usize,
    const NS: usize,
>(
    designed: &Designed,
    scalar: Scalar,
) -> Result<&'static SizedData<T, NX, NU, NZ, NC, NP, NS>, String> {
    let d = &designed.design;
    let disc = &d.discrete;
    let qp = &d.qp;
    if (
        qp.nx,
        qp.nu,
        qp.nz,
        qp.nc(),
        disc.a_pow.len(),
        disc.subsample_steps,
    ) != (NX, NU, NZ, NC, NP, NS)
    {
        return Err(format!(
            "design has NX={} NU={} NZ={} NC={} NP={} NS={}, the bench instance NX={NX} NU={NU} NZ={NZ} NC={NC} NP={NP} NS={NS}",
            qp.nx,
            qp.nu,
            qp.nz,
            qp.nc(),
            disc.a_pow.len(),
            disc.subsample_steps
        ));
    }
    let mut a_pow_b = disc.a_pow_b.clone();
    if let Some(last) = disc.a_pow.last() {
        a_pow_b.push(last * &disc.b);
    }
    let limit = generator::pipeline::box_limit_pu(d);
    let tol = generator::pipeline::solver_tolerances(scalar);
    let t = T::from_f64;
    let law = generator::fast_law::fast_law(qp).map_err(|e| e.to_string())?;
    let dual_gain: Vec<[T; NX]> = (0..law.dual_gain.nrows())
        .map(|i| {
            let mut row = [T::ZERO; NX];
            for (j, v) in row.iter_mut().enumerate() {
                *v = t(law.dual_gain[(i, j)]);
            }
            row
        })
        .collect();
    let dual_offset: Vec<T> = law.dual_offset.iter().map(|v| t(*v)).collect();
    let maps = generator::setup_maps::setup_maps(qp, scalar);
    let data = SizedData::<T, NX, NU, NZ, NC, NP, NS> {
        dt_s: t(disc.dt_s),
        horizon: qp.horizon,
        max_delay_samples: disc.max_delay_samples,
        control_delay_samples: disc.control_delay_samples,
        max_lost_samples: d.grid.controller.delay.max_lost_samples as u32,
        x_ss: leak(vector::<T, NX>(&d.op.x_ss, "x_ss")?),
        u_ss: leak(vector::<T, NU>(&d.op.u_ss, "u_ss")?),
        u_min: leak([t(-limit); NU]),
        u_max: leak([t(limit); NU]),
        du_lower: leak(vector::<T, NU>(&d.problem.u_lower, "u_lower")?),
        du_upper: leak(vector::<T, NU>(&d.problem.u_upper, "u_upper")?),
        angle_plausible_rad: t(generator::pipeline::ANGLE_PLAUSIBLE_RAD),
        speed_plausible_rad_s: t(generator::pipeline::SPEED_PLAUSIBLE_PU * d.grid.omega_s()),
        a: matrix::<T, NX, NX>(&disc.a, "A")?,
        b: matrix::<T, NX, NU>(&disc.b, "B")?,
        a_pow: stack::<T, NP, NX, NX>(&disc.a_pow, "A^j")?,
        a_pow_b: stack::<T, NP, NX, NU>(&a_pow_b, "A^j B")?,
        frac_a: stack::<T, NS, NX, NX>(&disc.frac_a, "Phi_q")?,
        frac_b: stack::<T, NS, NX, NU>(&disc.frac_b, "Gamma_q")?,
        f: matrix::<T, NZ, NX>(&qp.f, "F")?,
        f0: leak(vector::<T, NZ>(&qp.f0, "f0")?),
        w0: leak(vector::<T, NC>(&qp.w0, "w0")?),
        s: matrix::<T, NC, NX>(&qp.s, "S")?,
        z_lower: leak(vector::<T, NZ>(&qp.z_lower, "z_lower")?),
        z_upper: leak(vector::<T, NZ>(&qp.z_upper, "z_upper")?),
        h: matrix::<T, NZ, NZ>(&qp.h, "H")?,
        g: matrix::<T, NC, NZ>(&qp.g, "G")?,
        qp: QpData {
            r_inv: matrix::<T, NZ, NZ>(&qp.r_inv, "R^-1")?,
            m: matrix::<T, NC, NZ>(&qp.m, "M")?,
            n_eq: qp.n_eq,
            // The emitted controller's `CONSTRAINT_GRAM` (same stage, same rounding).
            gram: Some(gram::<T>(&qp.r_inv, &qp.m, scalar, NZ, NC)?),
            mirror: generated::qp::Mirror {
                pairs: qp.mirror.pairs,
                var: qp.mirror.var,
                coef: T::from_f64(qp.mirror.coef),
            },
        },
        fast: FastLaw {
            gain: matrix::<T, NX, NZ>(&law.gain.transpose(), "K^T")?,
            offset: leak(vector::<T, NZ>(&law.offset, "k")?),
            row_margin_gain: matrix::<T, NX, NC>(&law.row_margin_gain.transpose(), "Sigma^T")?,
            row_margin_offset: leak(vector::<T, NC>(&law.row_margin_offset, "sigma0")?),
            pinned_first: law.pinned_first,
            dual_gain: Box::leak(dual_gain.into_boxed_slice()),
            dual_offset: Box::leak(dual_offset.into_boxed_slice()),
        },
        setup: SetupMaps {
            v_gain: matrix::<T, NX, NZ>(&maps.v_gain.transpose(), "V^T")?,
            v_offset: leak(vector::<T, NZ>(&maps.v_offset, "v0")?),
            bound_gain: matrix::<T, NX, NZ>(&maps.bound_gain.transpose(), "(H^-1 F)^T")?,
            bound_offset: leak(vector::<T, NZ>(&maps.bound_offset, "H^-1 f0")?),
            row_gain: matrix::<T, NX, NC>(&maps.row_gain.transpose(), "(G H^-1 F)^T")?,
            row_offset: leak(vector::<T, NC>(&maps.row_offset, "G H^-1 f0")?),
            bound_weight: leak(vector::<T, NZ>(&maps.bound_weight, "bound weights")?),
            row_weight: leak(vector::<T, NC>(&maps.row_weight, "row weights")?),
            bound_norm: leak(vector::<T, NZ>(&maps.bound_norm, "bound norms")?),
            row_norm: leak(vector::<T, NC>(&maps.row_norm, "row norms")?),
            v_gain_abs_colsum: leak(vector::<T, NX>(&maps.v_gain_abs_colsum, "|V| column sums")?),
        },
        settings: Settings {
            primal_tol: t(tol.0),
            dual_tol: t(tol.1),
            zero_tol: t(tol.2),
            inf_bound: t(NO_BOUND),
            max_iter: designed.cap.cap,
        },
    };
    Ok(leak(data))
}

/// Bytes of the constants `step` reads (the emitter's `USED_ONLINE` arrays) for one size.
pub const fn constant_bytes(scalar_bytes: usize, nz: usize, nc: usize, np: usize) -> usize {
    let entries = NX // X_SS
        + 5 * NU // U_SS, U_MIN, U_MAX, DU_LOWER, DU_UPPER
        + NX * NX + NX * NU // A, B
        + np * (NX * NX + NX * NU) // DELAY_A_POW, DELAY_A_POW_B
        + NS * (NX * NX + NX * NU) // DELAY_FRAC_A, DELAY_FRAC_B
        + nz * NX + nz // F, f0
        + nc + nc * NX // w0, S
        + 2 * nz // Z_LOWER, Z_UPPER
        + nz * nz + nc * nz // R^-1, M
        + nz * NX + nz + nc * NX + nc // FAST_GAIN, FAST_OFFSET, FAST_ROW_MARGIN_*
        + NX + 1 // FAST_DUAL_GAIN, FAST_DUAL_OFFSET (one slack)
        + 2 * (nz * NX + nz) + nc * NX + nc // SETUP_V_*, SETUP_BOUND_GAIN/OFFSET, SETUP_ROW_*
        + 2 * (nz + nc) + NX // SETUP_*_WEIGHT, SETUP_*_NORM, SETUP_V_ABS_COLSUM
        + nz * nz + nc * nz; // H, G (the cap-reached command)
    entries * scalar_bytes
}
