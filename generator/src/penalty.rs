//! The exact-penalty sampling: for each sampled state, the sum of the multipliers of one
//! constraint family in the problem where that family is hard (`design::choose_penalties`
//! takes their largest to choose ρ).
//!
//! In: the condensed hard QP, the family index and the sampled states x₀ (NX each, rad and
//! rad/s). Out: per state, `Some(Σλ)` (Σ over the family's rows of max(λ, 0), the
//! multipliers of rows `G z ≤ w`, in the units of the cost per unit of w) or `None` when
//! the hard problem is infeasible there.
//!
//! Solver ([`PenaltySolver`]): by default the embedded dual active-set solver
//! (`mpc-core/src/qp.rs`, f64, cold start), whose multipliers are the exact ones of its
//! final working set; a state where it ends neither `Solved` nor certified `Infeasible`
//! (iteration limit, numerical error), or a QP larger than its host size classes, is
//! solved by clarabel at [`OFFLINE_TOL`] instead. [`PenaltySolver::Clarabel`] is the
//! former path (clarabel on every state), kept for the cross-check test and the bench.
//!
//! The states are solved in parallel (rayon) in chunks of [`CHUNK_STATES`], every solve from
//! a cold start, and collected in index order: the result, and so ρ and the emitted bytes,
//! is the same on any number of threads.

use nalgebra::DVector;
use rayon::prelude::*;

use crate::cap::Padded;
use crate::condense::CondensedQp;
use crate::dense_qp;
use crate::design::OFFLINE_TOL;
use crate::error::GenError;
use crate::qp::{self, Workspace};

/// Which solver finds the multipliers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum PenaltySolver {
    /// The embedded active-set solver (exact on its final working set), clarabel where it
    /// gives no verified answer or the QP does not fit a host size class.
    #[default]
    Embedded,
    /// clarabel at [`OFFLINE_TOL`] on every state (the path before issue 11).
    Clarabel,
}

/// States per parallel chunk (each chunk has its own workspace).
pub const CHUNK_STATES: usize = 8;

/// Σ max(λ, 0) over the rows of `family` of the clarabel solution, `None` if not solved.
fn clarabel_sum(
    qp: &CondensedQp,
    family: usize,
    p: &DVector<f64>,
) -> Result<Option<f64>, GenError> {
    let sol = dense_qp::solve_condensed(qp, p, OFFLINE_TOL)?;
    if sol.status != clarabel::solver::SolverStatus::Solved {
        return Ok(None);
    }
    Ok(Some(
        qp.row_origin
            .iter()
            .zip(sol.row_multipliers.iter())
            .filter(|(o, _)| o.family == family)
            .map(|(_, l)| l.max(0.0))
            .sum(),
    ))
}

/// The sums of one chunk of states with the embedded solver (clarabel where it gives no
/// verified answer).
fn embedded_chunk<const N: usize, const M: usize>(
    qp: &CondensedQp,
    padded: &Padded<N, M>,
    family: usize,
    states: &[DVector<f64>],
) -> Result<Sums, GenError> {
    let mut ws: Box<Workspace<f64, N, M>> = Box::default();
    let mut out = Vec::with_capacity(states.len());
    for p in states {
        ws.reset();
        let (status, _) = padded.solve(qp, p, &mut ws);
        let sum = match status {
            qp::Status::Solved => Some(
                (0..ws.active_len())
                    .filter_map(|k| ws.active(k))
                    .filter(|a| {
                        a.index
                            .checked_sub(N)
                            .and_then(|row| qp.row_origin.get(row))
                            .is_some_and(|o| o.family == family)
                    })
                    .map(|a| a.multiplier.max(0.0))
                    .sum(),
            ),
            qp::Status::Infeasible => None,
            _ => clarabel_sum(qp, family, p)?,
        };
        out.push(sum);
    }
    Ok(out)
}

/// Per state, Σλ of the family or `None` (infeasible).
pub type Sums = Vec<Option<f64>>;

/// The work of one chunk of states.
type Chunk<'a> = dyn Fn(&[DVector<f64>]) -> Result<Sums, GenError> + Sync + 'a;

/// Chunks of states in parallel, in batches so that `progress` (not `Sync`) is called from
/// this thread; results in index order.
fn in_parallel(
    states: &[DVector<f64>],
    progress: &dyn Fn(usize, usize),
    chunk: &Chunk,
) -> Result<Sums, GenError> {
    let batch = CHUNK_STATES * 4 * rayon::current_num_threads().max(1);
    let mut out = Vec::with_capacity(states.len());
    for part in states.chunks(batch) {
        let sums: Vec<Sums> = part
            .par_chunks(CHUNK_STATES)
            .map(chunk)
            .collect::<Result<_, _>>()?;
        out.extend(sums.into_iter().flatten());
        progress(out.len(), states.len());
    }
    Ok(out)
}

fn embedded<const N: usize, const M: usize>(
    qp: &CondensedQp,
    family: usize,
    states: &[DVector<f64>],
    progress: &dyn Fn(usize, usize),
) -> Option<Result<Sums, GenError>> {
    let padded = Padded::<N, M>::new(qp)?;
    Some(in_parallel(states, progress, &|c| {
        embedded_chunk(qp, &padded, family, c)
    }))
}

/// Per sampled state, Σ max(λ, 0) over the rows of `family` of the hard QP `qp`, or `None`
/// where it is infeasible (see the module docs). `progress(done, total)` after each batch.
pub fn family_multiplier_sums(
    qp: &CondensedQp,
    family: usize,
    states: &[DVector<f64>],
    solver: PenaltySolver,
    progress: &dyn Fn(usize, usize),
) -> Result<Sums, GenError> {
    let (nz, nc) = (qp.nz, qp.nc());
    let fitted = match solver {
        PenaltySolver::Clarabel => None,
        PenaltySolver::Embedded => {
            crate::cap::size_class!(nz, nc, embedded(qp, family, states, progress))
        }
    };
    match fitted {
        Some(result) => result,
        None => in_parallel(states, progress, &|c| {
            c.iter().map(|p| clarabel_sum(qp, family, p)).collect()
        }),
    }
}
