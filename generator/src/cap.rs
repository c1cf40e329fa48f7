//! Stage 8: the iteration cap, from the worst case observed with the embedded solver itself.
//!
//! In: the [`CondensedQp`] and the sampled operating region. Out: [`IterationCap`]. The
//! very solver the controller runs (`mpc-core/src/qp.rs`, a dependency of the generator,
//! copied verbatim into every emitted crate) is run on the host, on the QP padded to a fixed size class (extra
//! variables unbounded with zero cost, extra rows disabled: the active-set path is the
//! same), over (a) cold starts at every sampled state, (b) warm starts from one sampled
//! state to the next (a harsh warm start), and (c) closed-loop sequences of the linear
//! model from angle perturbations at half the angle bound. The cap is
//! `CAP_FACTOR · worst + CAP_MARGIN`.

use nalgebra::DVector;

use crate::condense::CondensedQp;
use crate::mpc::NO_BOUND;
use crate::qp::{self, QpData, Settings, Workspace};

/// The sampled states of the cap measurement are the design region scaled by this.
pub const CAP_REGION_FACTOR: f64 = 1.5;
/// Cap = CAP_FACTOR · worst + CAP_MARGIN.
pub const CAP_FACTOR: u32 = 2;
/// See [`CAP_FACTOR`].
pub const CAP_MARGIN: u32 = 10;
/// The cap used when the problem is too large to measure on the host.
pub const UNMEASURED_CAP_PER_CONSTRAINT: u32 = 4;

/// Iteration limit of one host solve of the measurement: 10 active-set changes per
/// variable and row (the shipped design needs at most 140 for NZ + NC = 121), between
/// 1000 and 100,000. It bounds the measurement's work when a problem cycles; such a solve
/// counts as not solved, and its count enters the worst case.
pub fn host_iteration_limit(nz: usize, nc: usize) -> u32 {
    let limit = 10usize.saturating_mul(nz.saturating_add(nc));
    limit.clamp(1000, 100_000) as u32
}

/// The chosen cap and the evidence.
#[derive(Clone, Debug, PartialEq)]
pub struct IterationCap {
    /// The cap emitted into the controller.
    pub cap: u32,
    /// The worst iteration count seen (None if not measured).
    pub worst_seen: Option<u32>,
    /// Median over all solves.
    pub median_seen: Option<u32>,
    /// Number of QPs solved for the measurement.
    pub solves: usize,
    /// Solves that did not end `Solved` (they should not exist in the sampled region).
    pub unsolved: usize,
}

/// Iteration statistics of one run of the padded host solver.
struct Counts {
    iterations: Vec<u32>,
    unsolved: usize,
}

fn run<const N: usize, const M: usize>(
    qp_data: &CondensedQp,
    cold: &[DVector<f64>],
    sequences: &[DVector<f64>],
    a: &nalgebra::DMatrix<f64>,
    b: &nalgebra::DMatrix<f64>,
    steps: usize,
    progress: &dyn Fn(usize, usize),
) -> Counts {
    let mut counts = Counts {
        iterations: Vec::new(),
        unsolved: 0,
    };
    let Some(padded) = Padded::<N, M>::new(qp_data) else {
        return counts;
    };
    let mut ws: Box<Workspace<f64, N, M>> = Box::default();
    let total = 2 * cold.len() + sequences.len() * steps;
    let solve = |p: &DVector<f64>, ws: &mut Workspace<f64, N, M>, counts: &mut Counts| {
        let (status, iterations) = padded.solve(qp_data, p, ws);
        counts.iterations.push(iterations);
        progress(counts.iterations.len(), total);
        if status != qp::Status::Solved {
            counts.unsolved += 1;
        }
        DVector::from_fn(qp_data.nu, |k, _| ws.z()[k])
    };
    for p in cold {
        ws.reset();
        solve(p, &mut ws, &mut counts);
    }
    ws.reset();
    for p in cold {
        solve(p, &mut ws, &mut counts);
    }
    for x0 in sequences {
        ws.reset();
        let mut x = x0.clone();
        for _ in 0..steps {
            let u = solve(&x, &mut ws, &mut counts);
            x = a * &x + b * u;
        }
    }
    counts
}

/// The exact solutions of the QPs of `params` (cold starts) by the embedded active-set
/// solver, when the problem fits a size class; `None` otherwise or if any is not solved.
pub fn exact_solutions(
    qp_data: &CondensedQp,
    params: &[DVector<f64>],
) -> Option<Vec<DVector<f64>>> {
    let (nz, nc) = (qp_data.nz, qp_data.nc());
    if nz <= 64 && nc <= 256 {
        exact::<64, 256>(qp_data, params)
    } else if nz <= 128 && nc <= 512 {
        exact::<128, 512>(qp_data, params)
    } else if nz <= 256 && nc <= 1024 {
        exact::<256, 1024>(qp_data, params)
    } else {
        None
    }
}

fn exact<const N: usize, const M: usize>(
    qp_data: &CondensedQp,
    params: &[DVector<f64>],
) -> Option<Vec<DVector<f64>>> {
    let padded = Padded::<N, M>::new(qp_data)?;
    let mut ws: Box<Workspace<f64, N, M>> = Box::default();
    let mut out = Vec::with_capacity(params.len());
    for p in params {
        ws.reset();
        let (status, _) = padded.solve(qp_data, p, &mut ws);
        if status != qp::Status::Solved {
            return None;
        }
        out.push(DVector::from_fn(qp_data.nz, |k, _| ws.z()[k]));
    }
    Some(out)
}

/// The QP padded to a size class: extra variables unbounded with zero cost, extra rows off.
struct Padded<const N: usize, const M: usize> {
    r_inv: Box<[[f64; N]; N]>,
    m: Box<[[f64; N]; M]>,
    lb: [f64; N],
    ub: [f64; N],
    settings: Settings<f64>,
    n_eq: usize,
}

impl<const N: usize, const M: usize> Padded<N, M> {
    fn new(qp_data: &CondensedQp) -> Option<Self> {
        let (nz, nc) = (qp_data.nz, qp_data.nc());
        let mut r_inv: Box<[[f64; N]; N]> = Box::new([[0.0; N]; N]);
        for (i, row) in r_inv.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = if i < nz && j < nz {
                    qp_data.r_inv[(i, j)]
                } else if i == j {
                    1.0
                } else {
                    0.0
                };
            }
        }
        let rows: Vec<[f64; N]> = (0..M)
            .map(|i| {
                let mut row = [0.0; N];
                if i < nc {
                    for (j, v) in row.iter_mut().enumerate().take(nz) {
                        *v = qp_data.m[(i, j)];
                    }
                }
                row
            })
            .collect();
        let m = <Box<[[f64; N]; M]>>::try_from(rows.into_boxed_slice()).ok()?;
        let mut lb = [-2.0 * NO_BOUND; N];
        let mut ub = [2.0 * NO_BOUND; N];
        for i in 0..nz {
            lb[i] = qp_data.z_lower[i];
            ub[i] = qp_data.z_upper[i];
        }
        Some(Padded {
            r_inv,
            m,
            lb,
            ub,
            settings: Settings {
                inf_bound: NO_BOUND,
                max_iter: host_iteration_limit(qp_data.nz, qp_data.nc()),
                ..Settings::<f64>::new()
            },
            n_eq: qp_data.n_eq,
        })
    }

    fn solve(
        &self,
        qp_data: &CondensedQp,
        p: &DVector<f64>,
        ws: &mut Workspace<f64, N, M>,
    ) -> (qp::Status, u32) {
        let data = QpData {
            r_inv: &self.r_inv,
            m: &self.m,
            n_eq: self.n_eq,
        };
        let fv = qp_data.linear_term(p);
        let wv = qp_data.rhs(p);
        let mut f = [0.0; N];
        let mut w = [2.0 * NO_BOUND; M];
        for (i, v) in fv.iter().enumerate().take(N) {
            f[i] = *v;
        }
        for (i, v) in wv.iter().enumerate().take(M) {
            w[i] = *v;
        }
        let info = qp::solve(&data, &f, &w, &self.lb, &self.ub, &self.settings, ws);
        (info.status, info.iterations)
    }
}

/// Measure the worst case and choose the cap (or take the user's).
pub fn choose_cap(
    qp_data: &CondensedQp,
    samples: &[DVector<f64>],
    a: &nalgebra::DMatrix<f64>,
    b: &nalgebra::DMatrix<f64>,
    angle_bound_rad: f64,
    user_cap: Option<usize>,
    progress: &dyn Fn(usize, usize),
) -> IterationCap {
    let ng = qp_data.nx / 2;
    let mut sequences = Vec::new();
    for i in 0..ng {
        for sign in [1.0, -1.0] {
            let mut x = DVector::zeros(qp_data.nx);
            x[i] = sign * 0.5 * angle_bound_rad;
            sequences.push(x);
        }
    }
    let steps = 100;
    let (nz, nc) = (qp_data.nz, qp_data.nc());
    let counts = if nz <= 64 && nc <= 256 {
        Some(run::<64, 256>(
            qp_data, samples, &sequences, a, b, steps, progress,
        ))
    } else if nz <= 128 && nc <= 512 {
        Some(run::<128, 512>(
            qp_data, samples, &sequences, a, b, steps, progress,
        ))
    } else if nz <= 256 && nc <= 1024 {
        Some(run::<256, 1024>(
            qp_data, samples, &sequences, a, b, steps, progress,
        ))
    } else {
        None
    };
    let (worst, median, solves, unsolved) = match &counts {
        Some(c) if !c.iterations.is_empty() => {
            let mut v = c.iterations.clone();
            v.sort_unstable();
            (
                v.last().copied(),
                v.get(v.len() / 2).copied(),
                v.len(),
                c.unsolved,
            )
        }
        _ => (None, None, 0, 0),
    };
    let measured_cap = match worst {
        Some(w) => CAP_FACTOR.saturating_mul(w).saturating_add(CAP_MARGIN),
        None => {
            UNMEASURED_CAP_PER_CONSTRAINT.saturating_mul(u32::try_from(nz + nc).unwrap_or(u32::MAX))
        }
    };
    IterationCap {
        cap: user_cap
            .map(|c| u32::try_from(c).unwrap_or(u32::MAX))
            .unwrap_or(measured_cap),
        worst_seen: worst,
        median_seen: median,
        solves,
        unsolved,
    }
}
