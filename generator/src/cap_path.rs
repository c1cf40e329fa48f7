//! The emitted controller's QP stage, run on the host for the iteration cap's certificate
//! (issue 10 (a): the certified counts are of the controller's own code path).
//!
//! [`ControllerQp`] holds the f64 controller's QP constants exactly as `emit` prints them
//! (R⁻¹, M, the Gram table `CONSTRAINT_GRAM` of `gram.rs`, the fast law `FAST_*` of
//! `fast_law.rs`, the setup maps `SETUP_*` of `setup_maps.rs`, F, f₀, S, w₀, the box),
//! padded to a host size class (N ≥ NZ variables, M ≥ NC rows, X ≥ NX parameters), and
//! [`ControllerQp::solve`] calls `mpc_core::mpc::solve_qp`, the very function the
//! generated `mpc::step` calls at its stage 4 (fast path first, then the warm-started
//! `qp::solve_with_setup` with the Gram table and the setup maps).
//!
//! The padding changes no choice of the solver:
//! * the padded variables sit between the free variables and the slacks (so that the
//!   fast path's base working set W₀ = the trailing block of bounds is still the slacks),
//!   with unit rows of R⁻¹, zero cost, bounds ±2·`NO_BOUND` (absent), zero columns in M,
//!   F, S and the maps: every sum over variables gains exact zeros only;
//! * the padded rows follow the unpaired real ones, before the mirrored pairs (which
//!   stay the last rows, `qp::Mirror`): zero rows of M with w = 2·`NO_BOUND` (off);
//! * the padded parameters are zero columns of F, S, the fast law and the maps;
//! * the real constraints keep their relative order (index ties break the same way).
//!
//! The final check's rounding bound (`qp::RowProof::v_error`, (2·X + N + 8)·q) is formed
//! with the padded sizes, so it is slightly larger than the exact-size controller's: it
//! only decides which rows of the final check are evaluated from their rows rather than
//! taken from the Gram table, not the iterates. `tests/tests/certificate.rs` replays
//! whole certificate chunks through the checked-in `generated` controller at its exact
//! size and compares statuses, iteration counts, working sets and z bit for bit.
//!
//! Precision: f64, as the certificate has always run (the cap is emitted into the f64
//! and the f32 controller alike; `tests/tests/f32_vs_f64.rs` compares the two).

use mpc_core::fast::{FastLaw as CoreFastLaw, SetupMaps as CoreSetupMaps};
use mpc_core::mpc::{ControllerData, solve_qp};
use nalgebra::{DMatrix, DVector};

use crate::condense::CondensedQp;
use crate::fast_law::FastLaw;
use crate::grid::Scalar;
use crate::mpc::NO_BOUND;
use crate::qp::{Mirror, QpData, Settings, Status, Workspace};
use crate::setup_maps::SetupMaps;

/// Call `$go::<X>(args…)` for the tightest parameter size class X ≥ NX, or give `None`.
macro_rules! parameter_class {
    ($nx:expr, $go:ident :: < $($c:ident),* > ( $($arg:expr),* $(,)? )) => {{
        let nx: usize = $nx;
        if nx <= 8 {
            $go::<$($c,)* 8>($($arg),*)
        } else if nx <= 16 {
            $go::<$($c,)* 16>($($arg),*)
        } else if nx <= 32 {
            $go::<$($c,)* 32>($($arg),*)
        } else if nx <= 64 {
            $go::<$($c,)* 64>($($arg),*)
        } else if nx <= 128 {
            $go::<$($c,)* 128>($($arg),*)
        } else if nx <= 256 {
            $go::<$($c,)* 256>($($arg),*)
        } else {
            None
        }
    }};
}
pub(crate) use parameter_class;

/// The controller data `solve_qp` takes, with one input, one delay-table entry and one
/// sub-sample (the fields of the other stages of `step` are not read by `solve_qp`).
pub(crate) type HostData<'a, const N: usize, const M: usize, const X: usize> =
    ControllerData<'a, f64, X, 1, N, M, 1, 1>;

/// A matrix R × C of `at(i, j)`, boxed (no large stack arrays).
pub(crate) fn boxed<const C: usize, const R: usize>(
    at: impl Fn(usize, usize) -> f64,
) -> Option<Box<[[f64; C]; R]>> {
    let rows: Vec<[f64; C]> = (0..R)
        .map(|i| {
            let mut row = [0.0; C];
            for (j, v) in row.iter_mut().enumerate() {
                *v = at(i, j);
            }
            row
        })
        .collect();
    <Box<[[f64; C]; R]>>::try_from(rows.into_boxed_slice()).ok()
}

fn vector<const R: usize>(at: impl Fn(usize) -> f64) -> [f64; R] {
    let mut out = [0.0; R];
    for (i, v) in out.iter_mut().enumerate() {
        *v = at(i);
    }
    out
}

/// The f64 controller's QP stage padded to (N, M, X) (see the module docs).
pub(crate) struct ControllerQp<const N: usize, const M: usize, const X: usize> {
    /// Exact sizes NZ, NC.
    nz: usize,
    nc: usize,
    /// First slack of the exact QP (the fast law's `pinned_first`).
    pinned_first: usize,
    /// First padded row (= the exact QP's first mirrored row, NC − 2P; NC without pairs).
    pad_rows_at: usize,
    /// The mirrored pairs in the padded numbering.
    mirror: Mirror<f64>,
    r_inv: Box<[[f64; N]; N]>,
    m: Box<[[f64; N]; M]>,
    /// (N + M)², row-major.
    gram: Vec<f64>,
    h: Box<[[f64; N]; N]>,
    g: Box<[[f64; N]; M]>,
    f: Box<[[f64; X]; N]>,
    f0: [f64; N],
    s: Box<[[f64; X]; M]>,
    w0: [f64; M],
    z_lower: [f64; N],
    z_upper: [f64; N],
    fast_gain: Box<[[f64; N]; X]>,
    fast_offset: [f64; N],
    fast_row_gain: Box<[[f64; M]; X]>,
    fast_row_offset: [f64; M],
    fast_dual_gain: Vec<[f64; X]>,
    fast_dual_offset: Vec<f64>,
    v_gain: Box<[[f64; N]; X]>,
    v_offset: [f64; N],
    bound_gain: Box<[[f64; N]; X]>,
    bound_offset: [f64; N],
    row_gain: Box<[[f64; M]; X]>,
    row_offset: [f64; M],
    bound_weight: [f64; N],
    row_weight: [f64; M],
    bound_norm: [f64; N],
    row_norm: [f64; M],
    v_colsum: [f64; X],
    /// Zero tables for the fields of `ControllerData` that `solve_qp` does not read.
    unused_a: Box<[[f64; X]; X]>,
    unused_b: Box<[[f64; 1]; X]>,
    unused_a_pow: Box<[[[f64; X]; X]; 1]>,
    unused_a_pow_b: Box<[[[f64; 1]; X]; 1]>,
    unused_x: [f64; X],
    unused_u: [f64; 1],
    n_eq: usize,
    settings: Settings<f64>,
}

impl<const N: usize, const M: usize, const X: usize> ControllerQp<N, M, X> {
    /// The padded data of `qp` with its fast `law`, its f64 setup `maps` and its f64 Gram
    /// table (`gram.rs`, (NZ + NC)² row-major), the host iteration limit `max_iter`;
    /// `None` if the QP does not fit (N, M, X) or a table has the wrong size.
    pub(crate) fn new(
        qp: &CondensedQp,
        law: &FastLaw,
        maps: &SetupMaps,
        gram: &DVector<f64>,
        max_iter: u32,
    ) -> Option<Self> {
        let (nz, nc, nx) = (qp.nz, qp.nc(), qp.nx);
        let pinned_first = law.pinned_first;
        let width = nz + nc;
        if nz > N || nc > M || nx > X || pinned_first > nz || gram.len() != width * width {
            return None;
        }
        let pad = N - nz;
        // Exact variable of padded variable j (None: a padded one).
        let var = |j: usize| {
            if j < pinned_first {
                Some(j)
            } else if j < pinned_first + pad {
                None
            } else {
                Some(j - pad)
            }
        };
        // Exact row of padded row i: the padded rows sit before the mirrored pairs.
        let pairs = qp.mirror.pairs;
        let pad_rows_at = nc.checked_sub(2 * pairs)?;
        let row = |i: usize| exact_row(i, nc, M - nc, pad_rows_at);
        let mirror = if pairs == 0 {
            Mirror::NONE
        } else {
            // The shared variable is a slack (at or after `pinned_first`) or not.
            let var = qp.mirror.var;
            Mirror {
                var: if var < pinned_first { var } else { var + pad },
                ..qp.mirror
            }
        };
        let par = |c: usize| (c < nx).then_some(c);
        // Exact constraint index (bounds, then rows) of padded constraint k.
        let constraint = |k: usize| {
            if k < N {
                var(k)
            } else {
                row(k - N).map(|i| nz + i)
            }
        };
        let square = |a: &DMatrix<f64>, i: usize, j: usize| match (var(i), var(j)) {
            (Some(a_i), Some(a_j)) => a[(a_i, a_j)],
            _ if i == j => 1.0,
            _ => 0.0,
        };
        let rows_by_var = |a: &DMatrix<f64>, i: usize, j: usize| match (row(i), var(j)) {
            (Some(a_i), Some(a_j)) => a[(a_i, a_j)],
            _ => 0.0,
        };
        let var_by_par = |a: &DMatrix<f64>, i: usize, c: usize| match (var(i), par(c)) {
            (Some(a_i), Some(a_c)) => a[(a_i, a_c)],
            _ => 0.0,
        };
        let row_by_par = |a: &DMatrix<f64>, i: usize, c: usize| match (row(i), par(c)) {
            (Some(a_i), Some(a_c)) => a[(a_i, a_c)],
            _ => 0.0,
        };
        let of_var =
            |v: &DVector<f64>, i: usize, pad_value: f64| var(i).map_or(pad_value, |k| v[k]);
        let of_row =
            |v: &DVector<f64>, i: usize, pad_value: f64| row(i).map_or(pad_value, |k| v[k]);
        let padded_width = N + M;
        let mut gram_padded = vec![0.0; padded_width * padded_width];
        for (k, out) in gram_padded.chunks_exact_mut(padded_width).enumerate() {
            for (l, entry) in out.iter_mut().enumerate() {
                *entry = match (constraint(k), constraint(l)) {
                    (Some(a), Some(b)) => gram[a * width + b],
                    // A padded bound's row is a unit vector, a padded row is zero.
                    _ if k == l && k < N => 1.0,
                    _ => 0.0,
                };
            }
        }
        let unit_norm = 1.0 + 4.0 * f64::EPSILON;
        let dual_rows = law.dual_gain.nrows();
        if dual_rows != nz - pinned_first || law.dual_offset.len() != dual_rows {
            return None;
        }
        Some(ControllerQp {
            nz,
            nc,
            pinned_first,
            pad_rows_at,
            mirror,
            r_inv: boxed(|i, j| square(&qp.r_inv, i, j))?,
            m: boxed(|i, j| rows_by_var(&qp.m, i, j))?,
            gram: gram_padded,
            h: boxed(|i, j| square(&qp.h, i, j))?,
            g: boxed(|i, j| rows_by_var(&qp.g, i, j))?,
            f: boxed(|i, c| var_by_par(&qp.f, i, c))?,
            f0: vector(|i| of_var(&qp.f0, i, 0.0)),
            s: boxed(|i, c| row_by_par(&qp.s, i, c))?,
            w0: vector(|i| of_row(&qp.w0, i, 2.0 * NO_BOUND)),
            z_lower: vector(|i| of_var(&qp.z_lower, i, -2.0 * NO_BOUND)),
            z_upper: vector(|i| of_var(&qp.z_upper, i, 2.0 * NO_BOUND)),
            fast_gain: boxed(|c, i| var_by_par(&law.gain, i, c))?,
            fast_offset: vector(|i| of_var(&law.offset, i, 0.0)),
            fast_row_gain: boxed(|c, i| row_by_par(&law.row_margin_gain, i, c))?,
            // A padded row's margin w − G z is its w.
            fast_row_offset: vector(|i| of_row(&law.row_margin_offset, i, 2.0 * NO_BOUND)),
            fast_dual_gain: (0..dual_rows)
                .map(|i| vector(|c| if c < nx { law.dual_gain[(i, c)] } else { 0.0 }))
                .collect(),
            fast_dual_offset: law.dual_offset.iter().copied().collect(),
            v_gain: boxed(|c, i| var_by_par(&maps.v_gain, i, c))?,
            v_offset: vector(|i| of_var(&maps.v_offset, i, 0.0)),
            bound_gain: boxed(|c, i| var_by_par(&maps.bound_gain, i, c))?,
            bound_offset: vector(|i| of_var(&maps.bound_offset, i, 0.0)),
            row_gain: boxed(|c, i| row_by_par(&maps.row_gain, i, c))?,
            row_offset: vector(|i| of_row(&maps.row_offset, i, 0.0)),
            bound_weight: vector(|i| of_var(&maps.bound_weight, i, 1.0)),
            row_weight: vector(|i| of_row(&maps.row_weight, i, f64::MAX)),
            bound_norm: vector(|i| of_var(&maps.bound_norm, i, unit_norm)),
            row_norm: vector(|i| of_row(&maps.row_norm, i, 0.0)),
            v_colsum: vector(|c| par(c).map_or(0.0, |k| maps.v_gain_abs_colsum[k])),
            unused_a: boxed(|_, _| 0.0)?,
            unused_b: boxed(|_, _| 0.0)?,
            unused_a_pow: Box::new([[[0.0; X]; X]; 1]),
            unused_a_pow_b: Box::new([[[0.0; 1]; X]; 1]),
            unused_x: [0.0; X],
            unused_u: [0.0; 1],
            n_eq: qp.n_eq,
            settings: Settings {
                inf_bound: NO_BOUND,
                max_iter,
                ..Settings::<f64>::new()
            },
        })
    }

    /// The data `solve_qp` reads (borrowing `self`).
    pub(crate) fn data(&self) -> HostData<'_, N, M, X> {
        ControllerData {
            dt_s: 0.0,
            horizon: 0,
            max_delay_samples: 0,
            control_delay_samples: 0,
            max_lost_samples: 0,
            x_ss: &self.unused_x,
            u_ss: &self.unused_u,
            u_min: &self.unused_u,
            u_max: &self.unused_u,
            du_lower: &self.unused_u,
            du_upper: &self.unused_u,
            angle_plausible_rad: 0.0,
            speed_plausible_rad_s: 0.0,
            a: &self.unused_a,
            b: &self.unused_b,
            a_pow: &self.unused_a_pow,
            a_pow_b: &self.unused_a_pow_b,
            frac_a: &self.unused_a_pow,
            frac_b: &self.unused_a_pow_b,
            f: &self.f,
            f0: &self.f0,
            w0: &self.w0,
            s: &self.s,
            z_lower: &self.z_lower,
            z_upper: &self.z_upper,
            h: &self.h,
            g: &self.g,
            qp: QpData {
                r_inv: &self.r_inv,
                m: &self.m,
                n_eq: self.n_eq,
                gram: Some(&self.gram),
                mirror: self.mirror,
            },
            fast: CoreFastLaw {
                gain: &self.fast_gain,
                offset: &self.fast_offset,
                row_margin_gain: &self.fast_row_gain,
                row_margin_offset: &self.fast_row_offset,
                pinned_first: self.pinned_first + (N - self.nz),
                dual_gain: &self.fast_dual_gain,
                dual_offset: &self.fast_dual_offset,
            },
            setup: CoreSetupMaps {
                v_gain: &self.v_gain,
                v_offset: &self.v_offset,
                bound_gain: &self.bound_gain,
                bound_offset: &self.bound_offset,
                row_gain: &self.row_gain,
                row_offset: &self.row_offset,
                bound_weight: &self.bound_weight,
                row_weight: &self.row_weight,
                bound_norm: &self.bound_norm,
                row_norm: &self.row_norm,
                v_gain_abs_colsum: &self.v_colsum,
            },
            settings: self.settings,
        }
    }

    /// The controller's stage 4 at parameter `p` (NX): `mpc::solve_qp` on `data` (from
    /// [`Self::data`]) with the warm start in `ws`. Status and iterations (0 on the fast
    /// path).
    pub(crate) fn solve(
        &self,
        data: &HostData<'_, N, M, X>,
        p: &DVector<f64>,
        ws: &mut Workspace<f64, N, M>,
    ) -> (Status, u32) {
        let mut padded = [0.0; X];
        for (o, v) in padded.iter_mut().zip(p.iter()) {
            *o = *v;
        }
        let info = solve_qp(data, ws, &padded);
        (info.status, info.iterations)
    }

    /// The exact variable of padded variable `j` (None: a padded one).
    fn exact_var(&self, j: usize) -> Option<usize> {
        let pad = N - self.nz;
        if j < self.pinned_first {
            Some(j)
        } else if j < self.pinned_first + pad {
            None
        } else {
            Some(j - pad)
        }
    }

    /// z of the exact QP (NZ) from the workspace.
    pub(crate) fn z(&self, ws: &Workspace<f64, N, M>) -> DVector<f64> {
        let pad = N - self.nz;
        DVector::from_fn(self.nz, |i, _| {
            let j = if i < self.pinned_first { i } else { i + pad };
            ws.z()[j]
        })
    }

    /// The first `nu` entries of z (ũ₀).
    pub(crate) fn first_input(&self, ws: &Workspace<f64, N, M>, nu: usize) -> DVector<f64> {
        DVector::from_fn(nu, |k, _| ws.z()[k])
    }

    /// The working set in the exact QP's numbering (k < NZ the bound on zₖ, NZ + i row i),
    /// with the side (`true`: upper); a padded member (never expected) as `usize::MAX`.
    pub(crate) fn active(&self, ws: &Workspace<f64, N, M>) -> Vec<(usize, bool)> {
        (0..ws.active_len())
            .filter_map(|k| ws.active(k))
            .map(|a| {
                let index = if a.index < N {
                    self.exact_var(a.index)
                } else {
                    exact_row(a.index - N, self.nc, M - self.nc, self.pad_rows_at)
                        .map(|i| self.nz + i)
                };
                (index.unwrap_or(usize::MAX), a.upper)
            })
            .collect()
    }
}

/// The exact row of padded row `i` of a QP with `nc` rows padded by `pad_rows` zero rows
/// placed at `pad_rows_at` (before the mirrored pairs, see the module docs); `None` for a
/// padded row.
fn exact_row(i: usize, nc: usize, pad_rows: usize, pad_rows_at: usize) -> Option<usize> {
    if i < pad_rows_at {
        Some(i)
    } else if i < pad_rows_at + pad_rows {
        None
    } else {
        Some(i - pad_rows).filter(|k| *k < nc)
    }
}

/// The fast law, the f64 setup maps and the f64 Gram table of `qp`, as `pipeline::emit`
/// forms them for the f64 controller.
pub(crate) fn emitted_tables(
    qp: &CondensedQp,
) -> Result<(FastLaw, SetupMaps, DVector<f64>), crate::GenError> {
    let law = crate::fast_law::fast_law(qp)?;
    let maps = crate::setup_maps::setup_maps(qp, Scalar::F64);
    let gram = crate::gram::gram_table(&qp.r_inv, &qp.m, Scalar::F64);
    Ok((law, maps, gram))
}
