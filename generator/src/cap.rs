//! Stage 8: the iteration cap and its sampling certificate, from the embedded solver itself.
//!
//! In: the [`Design`] (its [`CondensedQp`], discrete model, delays and operating region).
//! Out: [`IterationCap`] with its [`Certificate`]. The controller's own QP stage is run on
//! the host: `mpc::solve_qp` of `mpc-core` (copied verbatim into every emitted crate; the
//! fast path first, then `qp::solve_with_setup` warm-started, with the Gram table and the
//! setup maps), on the f64 controller's tables as `pipeline::emit` forms them, padded to a
//! host size class (`cap_path.rs`; the shipped design's class is its exact size, so
//! its counts, working sets and z are bit for bit the checked-in controller's:
//! `tests/tests/certificate.rs`), on `controller.solver.certificate_samples`
//! QPs (default 100,000) in four families of equal size ([`Family`]), all in the region
//! R = the design region (angles ±δ_max, speeds ±`region_speed_rad_s`) scaled by
//! [`CAP_REGION_FACTOR`]:
//!
//! 1. [`Family::Interior`]: uniform in R, cold starts;
//! 2. [`Family::Boundary`]: uniform on the boundary ∂R (one coordinate at ±its bound), cold;
//! 3. [`Family::Aged`]: the controller's parameter from a measurement in R of every age
//!    d + q/NS samples (d = 0 … d_max, q = 0 … NS−1, uniform), after 0 … K lost samples
//!    (K = `max_lost_samples`), predicted over the control delay c, with the issued inputs
//!    uniform in the input box; each warm-started from the previous one (a harsh warm start);
//! 4. [`Family::ClosedLoop`]: closed-loop sequences of [`SEQUENCE_STEPS`] samples on the
//!    linear model started on ∂R, with a disturbance of [`SEQUENCE_DISTURBANCE`] of R's
//!    half-widths per sample (the model error the delay compensation cannot see), each
//!    sample lost with probability [`SEQUENCE_LOSS_PROBABILITY`] (at most K in a row) or
//!    measured with an age uniform in 0 … d_max, the estimate and the parameter formed as
//!    `generated/src/mpc.rs` forms them, and the solver warm-started along the sequence.
//!
//! The work is split into chunks of [`CHUNK_SOLVES`] solves, each with its own seed and
//! workspace (a cold chunk further into pieces of [`COLD_PIECE_SOLVES`] of its states),
//! run in parallel with rayon and collected in chunk order: the counts, the cap
//! and the emitted bytes are the same on every run and on any number of threads.
//!
//! The cap is the worst case seen, with no margin. The certificate is the scenario bound:
//! with n samples and none above the cap, P(iterations > cap) ≤ ε holds with confidence
//! 1 − (1 − ε)ⁿ; ε is chosen for the confidence 1 − [`CERTIFICATE_RISK`]. Only the cold
//! families draw independent samples; the warm-started ones depend on their predecessor, so
//! the report also gives ε over the independent samples alone. A state beyond the cap is
//! still safe: `mpc::step` returns a box-feasible command no worse than the shifted plan.

use std::time::Instant;

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use crate::cap_path::{self, ControllerQp, HostData};
use crate::condense::CondensedQp;
use crate::design::{Design, SplitMix};
use crate::error::GenError;
use crate::fast_law::FastLaw;
use crate::mpc::NO_BOUND;
use crate::qp::{self, QpData, Settings, Workspace};
use crate::setup_maps::SetupMaps;

/// The sampled states of the certificate are the design region scaled by this.
pub const CAP_REGION_FACTOR: f64 = 1.5;
/// The cap used when the problem is too large to measure on the host.
pub const UNMEASURED_CAP_PER_CONSTRAINT: u32 = 4;
/// Solves per chunk: the unit of parallel work and of seeding.
pub const CHUNK_SOLVES: usize = 500;
/// Solves per parallel piece of a cold chunk (not a unit of seeding: the counts do not
/// depend on it).
pub const COLD_PIECE_SOLVES: usize = 50;
/// Samples of one closed-loop sequence.
pub const SEQUENCE_STEPS: usize = 100;
/// Probability that a sample of a closed-loop sequence is lost.
pub const SEQUENCE_LOSS_PROBABILITY: f64 = 0.2;
/// Disturbance per sample in the closed-loop sequences, as a fraction of R's half-widths
/// (uniform, every state).
pub const SEQUENCE_DISTURBANCE: f64 = 0.02;
/// β = 1 − confidence of the certificate.
pub const CERTIFICATE_RISK: f64 = 1e-6;
/// Seed of the certificate's samples (chunk k uses a seed derived from it and k).
pub const CERTIFICATE_SEED: u64 = 0x5EED_0004;

/// Iteration limit of one host solve of the measurement: 10 active-set changes per
/// variable and row, between 1000 and 100,000. It bounds the measurement's work when a
/// problem cycles; such a solve counts as not solved, and its count enters the worst case.
pub fn host_iteration_limit(nz: usize, nc: usize) -> u32 {
    let limit = 10usize.saturating_mul(nz.saturating_add(nc));
    limit.clamp(1000, 100_000) as u32
}

/// Call the size-class generic `$go::<N, M>(args…)` for the tightest host size class
/// (N ≥ NZ variables, M ≥ NC rows) of the QP, or give `None` when none fits. The solver's
/// cost per iteration grows with N·(N + M), padded entries included, so the ladder is
/// finer than the emitted controller's needs. Padded rows (off) and padded parameters
/// (zero columns) change no bit of the certificate's solves; padded variables (free, zero
/// cost, unit rows of R⁻¹) change no choice of the solver but can change z's last bits,
/// since the solver's rounding allowances scale with N (`refine`'s 4(N + 1)ε; the test
/// `padding_rows_and_parameters_is_transparent_padding_variables_is_not`). So the repository's
/// designs have classes of their exact NZ: shipped, NZ = 41, NC = 80 → (41, 80); IEEE 39
/// with two links (81, 220) → (81, 256); IEEE 68 with three links (121, 350) → (121, 384).
macro_rules! size_class {
    ($nz:expr, $nc:expr, $go:ident ( $($arg:expr),* $(,)? )) => {{
        let (nz, nc): (usize, usize) = ($nz, $nc);
        if nz <= 41 && nc <= 80 {
            $go::<41, 80>($($arg),*)
        } else if nz <= 48 && nc <= 96 {
            $go::<48, 96>($($arg),*)
        } else if nz <= 64 && nc <= 128 {
            $go::<64, 128>($($arg),*)
        } else if nz <= 64 && nc <= 256 {
            $go::<64, 256>($($arg),*)
        } else if nz <= 81 && nc <= 256 {
            $go::<81, 256>($($arg),*)
        } else if nz <= 96 && nc <= 256 {
            $go::<96, 256>($($arg),*)
        } else if nz <= 121 && nc <= 384 {
            $go::<121, 384>($($arg),*)
        } else if nz <= 128 && nc <= 384 {
            $go::<128, 384>($($arg),*)
        } else if nz <= 128 && nc <= 512 {
            $go::<128, 512>($($arg),*)
        } else if nz <= 256 && nc <= 1024 {
            $go::<256, 1024>($($arg),*)
        } else {
            None
        }
    }};
}
pub(crate) use size_class;

/// A family of sampled QPs (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Family {
    /// Uniform in R, cold.
    Interior,
    /// Uniform on ∂R, cold.
    Boundary,
    /// Every measurement age, lost samples and the control delay, warm from the previous.
    Aged,
    /// Closed-loop sequences from ∂R with losses and ages, warm along the sequence.
    ClosedLoop,
}

impl Family {
    /// All families, in chunk order (chunk k is of family k mod 4).
    pub const ALL: [Family; 4] = [
        Family::Interior,
        Family::Boundary,
        Family::Aged,
        Family::ClosedLoop,
    ];

    /// Short name.
    pub const fn name(self) -> &'static str {
        match self {
            Family::Interior => "interior (cold)",
            Family::Boundary => "boundary (cold)",
            Family::Aged => "ages/losses (warm)",
            Family::ClosedLoop => "closed loop (warm)",
        }
    }

    /// Whether its samples are independent draws.
    pub const fn independent(self) -> bool {
        matches!(self, Family::Interior | Family::Boundary)
    }
}

/// The counts of one family.
#[derive(Clone, Debug, PartialEq)]
pub struct FamilyCounts {
    /// Which family.
    pub family: Family,
    /// Solves.
    pub solves: usize,
    /// Worst iteration count.
    pub worst: u32,
    /// Median iteration count.
    pub median: u32,
    /// Largest final working set |W|.
    pub max_active: usize,
    /// Solves that did not end `Solved`.
    pub unsolved: usize,
    /// The first chunk (of [`CHUNK_SOLVES`] solves, see [`trace_chunk`]) in which the worst
    /// count was seen.
    pub worst_chunk: usize,
    /// Solves answered by the fast path (`fast.rs`: the base working set proven optimal,
    /// no solver call, 0 iterations), as in the controller.
    pub fast_path: usize,
}

/// The sampling certificate of the cap (scenario approach).
#[derive(Clone, Debug, PartialEq)]
pub struct Certificate {
    /// n: sampled QPs.
    pub samples: usize,
    /// Of those, independent draws (the cold families).
    pub independent_samples: usize,
    /// ε: P(iterations > cap) ≤ ε with confidence 1 − (1 − ε)ⁿ = 1 − β.
    pub epsilon: f64,
    /// ε over the independent samples alone, at the same confidence.
    pub epsilon_independent: f64,
    /// 1 − (1 − ε)ⁿ.
    pub confidence: f64,
    /// Per family.
    pub families: Vec<FamilyCounts>,
    /// Largest final working set |W| seen.
    pub max_active: usize,
    /// Wall time of the sampling, s (not emitted: it differs between runs).
    pub elapsed_s: f64,
}

impl Certificate {
    /// One line: n, ε, the confidence and the worst case.
    pub fn summary(&self, worst: u32) -> String {
        format!(
            "sampling certificate: n = {} QPs ({} independent), none above {worst} iterations: \
             P(iterations > {worst}) ≤ ε = {:.2e} with confidence 1 − (1 − ε)ⁿ = {:.6} \
             (ε = {:.2e} over the independent samples alone)",
            self.samples,
            self.independent_samples,
            self.epsilon,
            self.confidence,
            self.epsilon_independent
        )
    }
}

/// ε with 1 − (1 − ε)ⁿ = 1 − β, i.e. ε = 1 − β^(1/n) (1 if n = 0).
pub fn scenario_epsilon(n: usize, beta: f64) -> f64 {
    if n == 0 {
        return 1.0;
    }
    -(beta.ln() / n as f64).exp_m1()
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
    /// The sampling certificate (None if not measured).
    pub certificate: Option<Certificate>,
}

/// What the sampling needs of the design, in nalgebra form.
struct Context<'a> {
    qp: &'a CondensedQp,
    a: &'a DMatrix<f64>,
    b: &'a DMatrix<f64>,
    frac_a: &'a [DMatrix<f64>],
    frac_b: &'a [DMatrix<f64>],
    max_delay: usize,
    control_delay: usize,
    max_lost: usize,
    /// Half-widths of R per state.
    half: DVector<f64>,
    /// Input box of ũ (absent sides at 0).
    u_lo: DVector<f64>,
    u_hi: DVector<f64>,
    /// The f64 controller's fast law, setup maps and Gram table ([`cap_path::emitted_tables`]).
    tables: &'a (FastLaw, SetupMaps, DVector<f64>),
}

/// The iteration counts of one chunk.
struct Counts {
    family: Family,
    chunk: usize,
    iterations: Vec<u32>,
    max_active: usize,
    unsolved: usize,
}

fn uniform(rng: &mut SplitMix) -> f64 {
    0.5 * (rng.symmetric() + 1.0)
}

fn index(rng: &mut SplitMix, n: usize) -> usize {
    (rng.next_u64() % (n.max(1) as u64)) as usize
}

impl Context<'_> {
    fn interior(&self, rng: &mut SplitMix) -> DVector<f64> {
        DVector::from_fn(self.half.len(), |i, _| rng.symmetric() * self.half[i])
    }

    fn boundary(&self, rng: &mut SplitMix) -> DVector<f64> {
        let mut x = self.interior(rng);
        let i = index(rng, x.len());
        if let (Some(v), Some(h)) = (x.get_mut(i), self.half.get(i)) {
            *v = if rng.next_u64() & 1 == 0 { *h } else { -*h };
        }
        x
    }

    fn input(&self, rng: &mut SplitMix) -> DVector<f64> {
        DVector::from_fn(self.u_lo.len(), |i, _| {
            self.u_lo[i] + (self.u_hi[i] - self.u_lo[i]) * uniform(rng)
        })
    }

    /// The parameter of a measurement in R of a random age, after random losses,
    /// predicted over c, with random issued inputs.
    fn aged(&self, rng: &mut SplitMix) -> DVector<f64> {
        let mut x = self.interior(rng);
        let d = index(rng, self.max_delay + 1);
        let q = index(rng, self.frac_a.len());
        let lost = if rng.next_u64() & 1 == 0 {
            0
        } else {
            index(rng, self.max_lost + 1)
        };
        if let (Some(fa), Some(fb)) = (self.frac_a.get(q), self.frac_b.get(q)) {
            x = fa * x + fb * self.input(rng);
        }
        for _ in 0..(d + lost + self.control_delay) {
            x = self.a * x + self.b * self.input(rng);
        }
        x
    }

    fn clip(&self, u: &mut DVector<f64>) {
        for ((v, lo), hi) in u.iter_mut().zip(self.u_lo.iter()).zip(self.u_hi.iter()) {
            *v = if v.is_finite() {
                v.clamp(*lo, *hi)
            } else {
                0.0
            };
        }
    }
}

/// The seeded generator of chunk `chunk`.
fn chunk_rng(chunk: usize) -> SplitMix {
    SplitMix(CERTIFICATE_SEED ^ (chunk as u64).wrapping_mul(0xA24B_AED4_963E_E407))
}

/// The parameters of the `solves` cold QPs of chunk `chunk` of the cold `family`, in the
/// chunk's order.
fn cold_states(ctx: &Context, family: Family, chunk: usize, solves: usize) -> Vec<DVector<f64>> {
    let mut rng = chunk_rng(chunk);
    (0..solves)
        .map(|_| {
            if family == Family::Interior {
                ctx.interior(&mut rng)
            } else {
                ctx.boundary(&mut rng)
            }
        })
        .collect()
}

/// One solve of a certificate chunk as [`trace_chunk`] records it: the parameter, whether
/// the workspace was cold before it (reset, or fresh), and the controller path's result.
#[derive(Clone, Debug, PartialEq)]
pub struct TracedSolve {
    /// p (NX): rad, rad/s.
    pub p: DVector<f64>,
    /// The workspace was reset (or fresh) before this solve; otherwise the warm start is
    /// the previous solve's working set.
    pub cold: bool,
    /// The solver's status.
    pub status: qp::Status,
    /// Iterations (0 on the fast path).
    pub iterations: u32,
    /// z (NZ), exact numbering.
    pub z: DVector<f64>,
    /// The final working set: (constraint index, upper side), k < NZ the bound on zₖ,
    /// NZ + i row i.
    pub active: Vec<(usize, bool)>,
}

/// The controller's QP stage of one worker: the padded data, its workspace (the warm
/// start), the counts, and the trace when one is asked for.
struct Worker<'a, const N: usize, const M: usize, const X: usize> {
    qp: &'a ControllerQp<N, M, X>,
    data: HostData<'a, N, M, X>,
    ws: Box<Workspace<f64, N, M>>,
    cold: bool,
    counts: Counts,
    trace: Option<Vec<TracedSolve>>,
}

impl<'a, const N: usize, const M: usize, const X: usize> Worker<'a, N, M, X> {
    fn new(qp: &'a ControllerQp<N, M, X>, family: Family, chunk: usize, solves: usize) -> Self {
        Worker {
            qp,
            data: qp.data(),
            ws: Box::default(),
            cold: true,
            counts: Counts {
                family,
                chunk,
                iterations: Vec::with_capacity(solves),
                max_active: 0,
                unsolved: 0,
            },
            trace: None,
        }
    }

    fn reset(&mut self) {
        self.ws.reset();
        self.cold = true;
    }

    /// `mpc::solve_qp` at p, counted; ũ₀ clipped to the box (0 and a cold workspace when
    /// not solved, as `step` clears its warm start after a failure).
    fn solve(&mut self, ctx: &Context, p: &DVector<f64>) -> DVector<f64> {
        let (status, iterations) = self.qp.solve(&self.data, p, &mut self.ws);
        let counts = &mut self.counts;
        counts.iterations.push(iterations);
        counts.max_active = counts.max_active.max(self.ws.active_len());
        if let Some(trace) = self.trace.as_mut() {
            trace.push(TracedSolve {
                p: p.clone(),
                cold: self.cold,
                status,
                iterations,
                z: self.qp.z(&self.ws),
                active: self.qp.active(&self.ws),
            });
        }
        self.cold = false;
        let solved = status == qp::Status::Solved;
        let mut u = self.qp.first_input(&self.ws, ctx.qp.nu);
        if !solved {
            counts.unsolved += 1;
            self.reset();
            u.fill(0.0);
        }
        ctx.clip(&mut u);
        u
    }
}

/// The counts of chunk `chunk` (`solves` QPs), or, for a cold family with `piece` given,
/// of the QPs of `piece` (a part of [`cold_states`] of the chunk: cold solves are
/// independent); with `trace`, every solve recorded.
fn run_chunk<const N: usize, const M: usize, const X: usize>(
    ctx: &Context,
    padded: &ControllerQp<N, M, X>,
    chunk: usize,
    solves: usize,
    piece: Option<&[DVector<f64>]>,
    trace: bool,
) -> (Counts, Option<Vec<TracedSolve>>) {
    let family = Family::ALL[chunk % Family::ALL.len()];
    let mut rng = chunk_rng(chunk);
    let mut worker = Worker::new(padded, family, chunk, solves);
    if trace {
        worker.trace = Some(Vec::with_capacity(solves));
    }
    let nu = ctx.qp.nu;
    match family {
        Family::Interior | Family::Boundary => {
            let drawn;
            let states = match piece {
                Some(states) => states,
                None => {
                    drawn = cold_states(ctx, family, chunk, solves);
                    &drawn
                }
            };
            for p in states {
                worker.reset();
                worker.solve(ctx, p);
            }
        }
        Family::Aged => {
            for _ in 0..solves {
                let p = ctx.aged(&mut rng);
                worker.solve(ctx, &p);
            }
        }
        Family::ClosedLoop => {
            let (c, d_max, k_max) = (ctx.control_delay, ctx.max_delay, ctx.max_lost);
            let zero = DVector::zeros(nu);
            let mut left = solves;
            while left > 0 {
                let steps = left.min(SEQUENCE_STEPS);
                left -= steps;
                worker.reset();
                let mut x = ctx.boundary(&mut rng);
                // True states x_k, inputs applied during interval k, commands issued at k.
                let mut states = vec![x.clone()];
                let mut applied: Vec<DVector<f64>> = Vec::with_capacity(steps);
                let mut issued: Vec<DVector<f64>> = Vec::with_capacity(steps);
                let mut estimate = x.clone();
                let mut lost_in_row = 0;
                for k in 0..steps {
                    let lost = k > 0
                        && lost_in_row < k_max
                        && uniform(&mut rng) < SEQUENCE_LOSS_PROBABILITY;
                    if lost {
                        let u = applied.get(k - 1).unwrap_or(&zero);
                        estimate = ctx.a * &estimate + ctx.b * u;
                        lost_in_row += 1;
                    } else {
                        let d = index(&mut rng, d_max + 1).min(k);
                        estimate = states.get(k - d).cloned().unwrap_or_else(|| x.clone());
                        for j in (k - d)..k {
                            estimate = ctx.a * &estimate + ctx.b * applied.get(j).unwrap_or(&zero);
                        }
                        lost_in_row = 0;
                    }
                    // p = x̃(t_{k+c}): interval k+j carries the command issued at k+j−c.
                    let mut p = estimate.clone();
                    for j in 0..c {
                        let u = (k + j)
                            .checked_sub(c)
                            .and_then(|i| issued.get(i))
                            .unwrap_or(&zero);
                        p = ctx.a * &p + ctx.b * u;
                    }
                    let u = worker.solve(ctx, &p);
                    issued.push(u);
                    let acting = k
                        .checked_sub(c)
                        .and_then(|i| issued.get(i))
                        .cloned()
                        .unwrap_or_else(|| zero.clone());
                    let w = DVector::from_fn(x.len(), |i, _| {
                        SEQUENCE_DISTURBANCE * ctx.half[i] * rng.symmetric()
                    });
                    x = ctx.a * &x + ctx.b * &acting + w;
                    applied.push(acting);
                    states.push(x.clone());
                }
            }
        }
    }
    (worker.counts, worker.trace)
}

/// The padded controller data of class (N, M, X), or `None` if the QP does not fit it.
fn controller_qp<const N: usize, const M: usize, const X: usize>(
    ctx: &Context,
) -> Option<ControllerQp<N, M, X>> {
    let (law, maps, gram) = ctx.tables;
    ControllerQp::new(
        ctx.qp,
        law,
        maps,
        gram,
        host_iteration_limit(ctx.qp.nz, ctx.qp.nc()),
    )
}

fn run<const N: usize, const M: usize>(
    ctx: &Context,
    samples: usize,
    progress: &dyn Fn(usize, usize),
) -> Option<Vec<Counts>> {
    cap_path::parameter_class!(ctx.qp.nx, run_in::<N, M>(ctx, samples, progress))
}

fn run_in<const N: usize, const M: usize, const X: usize>(
    ctx: &Context,
    samples: usize,
    progress: &dyn Fn(usize, usize),
) -> Option<Vec<Counts>> {
    let padded = controller_qp::<N, M, X>(ctx)?;
    let chunks = samples.div_ceil(CHUNK_SOLVES);
    let size = |k: usize| CHUNK_SOLVES.min(samples - k * CHUNK_SOLVES);
    // All chunks in one parallel pass (no barrier between batches).
    // A cold chunk is solved in pieces of COLD_PIECE_SOLVES (its states drawn in its
    // order first), so that a few chunks still load every thread; the pieces' counts are
    // joined in order, the same counts as one pass over the chunk.
    let mut tasks: Vec<(usize, Option<Vec<DVector<f64>>>)> = Vec::new();
    for k in 0..chunks {
        let family = Family::ALL[k % Family::ALL.len()];
        if family.independent() {
            let states = cold_states(ctx, family, k, size(k));
            tasks.extend(
                states
                    .chunks(COLD_PIECE_SOLVES)
                    .map(|piece| (k, Some(piece.to_vec()))),
            );
        } else {
            tasks.push((k, None));
        }
    }
    let solve_all = |tasks: Vec<(usize, Option<Vec<DVector<f64>>>)>,
                     sender: Option<std::sync::mpsc::Sender<usize>>| {
        tasks
            .into_par_iter()
            .with_max_len(1)
            .map_with(sender, |sender, (k, piece)| {
                let (counts, _) = run_chunk(ctx, &padded, k, size(k), piece.as_deref(), false);
                if let Some(sender) = sender {
                    // The receiver outlives every sender; a failed send only loses a report.
                    let _ = sender.send(counts.iterations.len());
                }
                (k, counts)
            })
            .collect::<Vec<(usize, Counts)>>()
    };
    let pieces = if rayon::current_thread_index().is_some() {
        // Called inside a rayon pool (a caller's `install`): the pass runs in that pool,
        // and the progress is reported once, at the end (this thread is one of the
        // pool's workers and must not wait on a channel).
        let pieces = solve_all(tasks, None);
        progress(samples, samples);
        pieces
    } else {
        // From outside any pool (the CLI): the pass runs in the global pool from a scoped
        // thread, and each finished piece is reported here (`progress` is not `Sync`).
        let (sender, receiver) = std::sync::mpsc::channel::<usize>();
        std::thread::scope(|scope| {
            let work = scope.spawn(|| solve_all(tasks, Some(sender)));
            let mut done = 0;
            for solved in receiver {
                done += solved;
                progress(done, samples);
            }
            work.join().ok()
        })?
    };
    let mut out: Vec<Counts> = Vec::with_capacity(chunks);
    let mut last = None;
    for (k, counts) in pieces {
        match out.last_mut() {
            Some(c) if last == Some(k) => {
                c.iterations.extend(counts.iterations);
                c.max_active = c.max_active.max(counts.max_active);
                c.unsolved += counts.unsolved;
            }
            _ => out.push(counts),
        }
        last = Some(k);
    }
    Some(out)
}

fn trace_in<const N: usize, const M: usize, const X: usize>(
    ctx: &Context,
    chunk: usize,
    solves: usize,
) -> Option<Vec<TracedSolve>> {
    let padded = controller_qp::<N, M, X>(ctx)?;
    run_chunk(ctx, &padded, chunk, solves, None, true).1
}

fn trace_nm<const N: usize, const M: usize>(
    ctx: &Context,
    chunk: usize,
    solves: usize,
) -> Option<Vec<TracedSolve>> {
    cap_path::parameter_class!(ctx.qp.nx, trace_in::<N, M>(ctx, chunk, solves))
}

/// Every solve of chunk `chunk` of the certificate of `samples` QPs of design `d` (the
/// same parameters, warm starts and results as [`certify`] counts), for an independent
/// replay through the generated controller. `None` if the QP fits no host size class or
/// the chunk is past the last.
///
/// Errors: the fast law of the QP cannot be formed (as for the emitted controller).
pub fn trace_chunk(
    d: &Design,
    samples: usize,
    chunk: usize,
) -> Result<Option<Vec<TracedSolve>>, GenError> {
    let tables = cap_path::emitted_tables(&d.qp)?;
    let ctx = context(d, &tables);
    let solves = samples.saturating_sub(chunk.saturating_mul(CHUNK_SOLVES));
    if solves == 0 {
        return Ok(None);
    }
    let solves = solves.min(CHUNK_SOLVES);
    Ok(size_class!(
        d.qp.nz,
        d.qp.nc(),
        trace_nm(&ctx, chunk, solves)
    ))
}
/// Half-widths of the sampled region R per state (rad, rad/s): the design region (angles
/// ±δ_max, or ±0.5 rad without the bound; speeds ±`region_speed_rad_s`) × [`CAP_REGION_FACTOR`].
pub fn region_half_widths(d: &Design) -> DVector<f64> {
    let spec = &d.grid.controller;
    let ng = d.qp.nx / 2;
    let angle = spec.constraints.angle_max_rad.unwrap_or(0.5);
    let speed = spec.solver.region_speed_rad_s;
    DVector::from_fn(d.qp.nx, |i, _| {
        CAP_REGION_FACTOR * if i < ng { angle } else { speed }
    })
}

/// The status and iteration count of the embedded solver from a cold start on the QP of
/// each of `params` (the sampling certificate's host solve: padded to a size class, the
/// host iteration limit); `None` when the problem fits no size class.
pub fn cold_iterations(
    qp_data: &CondensedQp,
    params: &[DVector<f64>],
) -> Option<Vec<(qp::Status, u32)>> {
    fn go<const N: usize, const M: usize>(
        qp_data: &CondensedQp,
        params: &[DVector<f64>],
    ) -> Option<Vec<(qp::Status, u32)>> {
        let padded = Padded::<N, M>::new(qp_data)?;
        let mut ws: Box<Workspace<f64, N, M>> = Box::default();
        let mut out = Vec::with_capacity(params.len());
        for p in params {
            ws.reset();
            out.push(padded.solve(qp_data, p, &mut ws));
        }
        Some(out)
    }
    let (nz, nc) = (qp_data.nz, qp_data.nc());
    if nz <= 48 && nc <= 96 {
        go::<48, 96>(qp_data, params)
    } else if nz <= 64 && nc <= 256 {
        go::<64, 256>(qp_data, params)
    } else if nz <= 128 && nc <= 512 {
        go::<128, 512>(qp_data, params)
    } else if nz <= 256 && nc <= 1024 {
        go::<256, 1024>(qp_data, params)
    } else {
        None
    }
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

/// Buffers of the per-sample maps f(p) (NZ) and w(p) (NC) of one worker.
struct Scratch {
    f: DVector<f64>,
    w: DVector<f64>,
}

impl Scratch {
    fn new(qp_data: &CondensedQp) -> Self {
        Scratch {
            f: DVector::zeros(qp_data.f.nrows()),
            w: DVector::zeros(qp_data.s.nrows()),
        }
    }
}

/// The QP padded to a size class: extra variables unbounded with zero cost, extra rows off,
/// solved by `qp::solve` alone (no fast path, Gram table or setup maps): the exact
/// penalty's sampling, the exact certificate's witness and the QP export, not the
/// iteration cap's certificate (that is `cap_path::ControllerQp`, the controller's path).
pub(crate) struct Padded<const N: usize, const M: usize> {
    r_inv: Box<[[f64; N]; N]>,
    m: Box<[[f64; N]; M]>,
    lb: [f64; N],
    ub: [f64; N],
    settings: Settings<f64>,
    n_eq: usize,
}

impl<const N: usize, const M: usize> Padded<N, M> {
    pub(crate) fn new(qp_data: &CondensedQp) -> Option<Self> {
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
        let m = cap_path::boxed::<N, M>(|i, j| {
            if i < nc && j < nz {
                qp_data.m[(i, j)]
            } else {
                0.0
            }
        })?;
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

    pub(crate) fn solve(
        &self,
        qp_data: &CondensedQp,
        p: &DVector<f64>,
        ws: &mut Workspace<f64, N, M>,
    ) -> (qp::Status, u32) {
        self.solve_with(qp_data, p, ws, &mut Scratch::new(qp_data))
    }

    /// [`Self::solve`] with the maps f(p), w(p) formed in `scratch` (no allocation; the
    /// same operations as [`CondensedQp::linear_term`] and [`CondensedQp::rhs`], so the
    /// same bits).
    fn solve_with(
        &self,
        qp_data: &CondensedQp,
        p: &DVector<f64>,
        ws: &mut Workspace<f64, N, M>,
        scratch: &mut Scratch,
    ) -> (qp::Status, u32) {
        let data = QpData {
            r_inv: &self.r_inv,
            m: &self.m,
            n_eq: self.n_eq,
            gram: None,
            mirror: qp::Mirror::NONE,
        };
        // f = F p + f₀, w = w₀ + S p.
        qp_data.f.mul_to(p, &mut scratch.f);
        scratch.f += &qp_data.f0;
        qp_data.s.mul_to(p, &mut scratch.w);
        scratch.w += &qp_data.w0;
        let (fv, wv) = (&scratch.f, &scratch.w);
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

/// Largest estimated work of the sampling certificate, [`certificate_work`]: about six
/// minutes on one core (the shipped design, n = 100,000, NZ = 41, NC = 80: 6.0e10, 10.6 s of
/// CPU measured on a loaded 2-core machine); it admits N = 20 (4.7e11) and N = 30 (1.6e12)
/// at the default n.
pub const MAX_CERTIFICATE_WORK: f64 = 2e12;

/// The estimated work of the certificate: `certificate_samples · NZ · (NZ + NC)²` (one
/// solve of O(NZ + NC) iterations of O(NZ · (NZ + NC)) each per sample).
pub fn certificate_work(samples: usize, nz: usize, nc: usize) -> f64 {
    samples as f64 * nz as f64 * ((nz + nc) as f64).powi(2)
}

/// The certificate size: the default n wherever its work fits
/// [`DEFAULT_CERTIFICATE_WORK`].
pub const DEFAULT_CERTIFICATE_SAMPLES: usize = 100_000;
/// The time budget of the default certificate size, as work ([`certificate_work`]): 1e11,
/// the work of 100,000 QPs of NZ = 48, NC = 96. Measured CPU time (before the size-class ladder):
/// the shipped design's 6.0e10 (n = 100,000) 9.6 s; IEEE 39 with two links 8.8e10
/// (n = 12,000) 25 s; IEEE 68 with three links 5.4e10 (n = 2,000) 5.9 s.
pub const DEFAULT_CERTIFICATE_WORK: f64 = 1e11;
/// The fewest samples the default takes, however large the QP (ε = 6.9e-3 at confidence
/// 1 − 10⁻⁶); the default is a multiple of it, so the four families stay of equal size.
pub const MIN_DEFAULT_CERTIFICATE_SAMPLES: usize = 4 * CHUNK_SOLVES;

/// The default n of the certificate for a QP of NZ variables and NC rows: as many as fit
/// [`DEFAULT_CERTIFICATE_WORK`], rounded down to a multiple of
/// [`MIN_DEFAULT_CERTIFICATE_SAMPLES`], between that and [`DEFAULT_CERTIFICATE_SAMPLES`]
/// (never above what [`MAX_CERTIFICATE_WORK`] admits, nor below the documented 100).
pub fn default_certificate_samples(nz: usize, nc: usize) -> usize {
    let per = certificate_work(1, nz, nc).max(1.0);
    let step = MIN_DEFAULT_CERTIFICATE_SAMPLES;
    let fit = (DEFAULT_CERTIFICATE_WORK / per).floor();
    let fit = if fit >= DEFAULT_CERTIFICATE_SAMPLES as f64 {
        DEFAULT_CERTIFICATE_SAMPLES
    } else {
        (fit as usize / step * step).max(step)
    };
    let guard = (MAX_CERTIFICATE_WORK / per).floor();
    let lowest = crate::grid::limits::CERTIFICATE_SAMPLES.0;
    if (fit as f64) > guard {
        (guard as usize).max(lowest)
    } else {
        fit
    }
}

/// n of a design's certificate: `controller.solver.certificate_samples` if given, else
/// [`default_certificate_samples`].
pub fn certificate_size(d: &Design) -> usize {
    d.grid
        .controller
        .solver
        .certificate_samples
        .unwrap_or_else(|| default_certificate_samples(d.qp.nz, d.qp.nc()))
}

/// Whether the QP fits one of the host size classes (otherwise nothing is sampled).
fn fits_host(nz: usize, nc: usize) -> bool {
    nz <= 256 && nc <= 1024
}

/// The sampling's view of design `d`, with the controller's `tables`.
fn context<'a>(d: &'a Design, tables: &'a (FastLaw, SetupMaps, DVector<f64>)) -> Context<'a> {
    let spec = &d.grid.controller;
    let disc = &d.discrete;
    let finite_or_zero = |v: f64| if v.abs() < NO_BOUND { v } else { 0.0 };
    Context {
        qp: &d.qp,
        a: &disc.a,
        b: &disc.b,
        frac_a: &disc.frac_a,
        frac_b: &disc.frac_b,
        max_delay: disc.max_delay_samples,
        control_delay: disc.control_delay_samples,
        max_lost: spec.delay.max_lost_samples,
        half: region_half_widths(d),
        u_lo: d.problem.u_lower.map(finite_or_zero),
        u_hi: d.problem.u_upper.map(finite_or_zero),
        tables,
    }
}

/// Run the sampling certificate on `samples` QPs ([`certificate_size`] for the grid's) and
/// choose the cap (or take the user's).
///
/// Errors: the estimated work ([`certificate_work`]) above [`MAX_CERTIFICATE_WORK`] for a
/// QP that fits a host size class, naming `controller.solver.certificate_samples`.
pub fn certify(
    d: &Design,
    samples: usize,
    user_cap: Option<usize>,
    progress: &dyn Fn(usize, usize),
) -> Result<IterationCap, GenError> {
    let started = Instant::now();
    let qp_data = &d.qp;
    let work = certificate_work(samples, qp_data.nz, qp_data.nc());
    if work > MAX_CERTIFICATE_WORK && fits_host(qp_data.nz, qp_data.nc()) {
        return Err(GenError::invalid(
            "controller.solver",
            "certificate_samples",
            samples,
            format!(
                "the iteration cap's sampling certificate would take too long: certificate_samples · NZ · (NZ + NC)² = {work:.2e} (NZ = {}, NC = {}) exceeds the limit {MAX_CERTIFICATE_WORK:e} (about six minutes); use fewer `certificate_samples` (at least 100), a shorter `horizon` or fewer polygon facets",
                qp_data.nz,
                qp_data.nc()
            ),
        ));
    }
    let tables = cap_path::emitted_tables(qp_data)?;
    let ctx = context(d, &tables);
    let (nz, nc) = (qp_data.nz, qp_data.nc());
    // The tightest size class (the shipped design, NZ = 41, NC = 80, fits the first).
    let counts = size_class!(nz, nc, run(&ctx, samples, progress));
    let median = |v: &mut Vec<u32>| {
        v.sort_unstable();
        v.get(v.len() / 2).copied()
    };
    let (worst, median_all, solves, unsolved, certificate) = match counts {
        Some(chunks) if chunks.iter().any(|c| !c.iterations.is_empty()) => {
            let mut families = Vec::new();
            for family in Family::ALL {
                let mut v: Vec<u32> = chunks
                    .iter()
                    .filter(|c| c.family == family)
                    .flat_map(|c| c.iterations.iter().copied())
                    .collect();
                let of = chunks.iter().filter(|c| c.family == family);
                let max_active = of.clone().map(|c| c.max_active).max().unwrap_or(0);
                let unsolved = of.clone().map(|c| c.unsolved).sum();
                let worst_chunk = of
                    .map(|c| (c.iterations.iter().copied().max().unwrap_or(0), c.chunk))
                    .fold(
                        (0, 0),
                        |best, next| if next.0 > best.0 { next } else { best },
                    )
                    .1;
                let solves = v.len();
                let fast_path = v.iter().filter(|i| **i == 0).count();
                let med = median(&mut v).unwrap_or(0);
                families.push(FamilyCounts {
                    family,
                    solves,
                    worst: v.last().copied().unwrap_or(0),
                    median: med,
                    max_active,
                    unsolved,
                    worst_chunk,
                    fast_path,
                });
            }
            let mut all: Vec<u32> = chunks
                .iter()
                .flat_map(|c| c.iterations.iter().copied())
                .collect();
            let n = all.len();
            let med = median(&mut all);
            let worst = all.last().copied();
            let independent: usize = families
                .iter()
                .filter(|f| f.family.independent())
                .map(|f| f.solves)
                .sum();
            let epsilon = scenario_epsilon(n, CERTIFICATE_RISK);
            let unsolved = families.iter().map(|f| f.unsolved).sum();
            let certificate = Certificate {
                samples: n,
                independent_samples: independent,
                epsilon,
                epsilon_independent: scenario_epsilon(independent, CERTIFICATE_RISK),
                confidence: -(n as f64 * (-epsilon).ln_1p()).exp_m1(),
                max_active: families.iter().map(|f| f.max_active).max().unwrap_or(0),
                families,
                elapsed_s: started.elapsed().as_secs_f64(),
            };
            (worst, med, n, unsolved, Some(certificate))
        }
        _ => (None, None, 0, 0, None),
    };
    let measured_cap = match worst {
        Some(w) => w.max(1),
        None => {
            UNMEASURED_CAP_PER_CONSTRAINT.saturating_mul(u32::try_from(nz + nc).unwrap_or(u32::MAX))
        }
    };
    Ok(IterationCap {
        cap: user_cap
            .map(|c| u32::try_from(c).unwrap_or(u32::MAX))
            .unwrap_or(measured_cap),
        worst_seen: worst,
        median_seen: median_all,
        solves,
        unsolved,
        certificate,
    })
}

/// The doc line of the emitted `MAX_ITERATIONS`: the cap, its origin and the certificate.
/// Deterministic (no wall time).
pub fn cap_doc(cap: &IterationCap) -> String {
    match (&cap.certificate, cap.worst_seen) {
        (Some(c), Some(w)) if w == cap.cap => format!(
            " Iteration cap of the QP solver: the worst case seen on the host, no margin; {}.",
            c.summary(w)
        ),
        (Some(c), Some(w)) => format!(
            " Iteration cap of the QP solver: {} (controller.solver.max_iterations); worst case seen on the host {w}, {}.",
            cap.cap,
            c.summary(w)
        ),
        _ => format!(
            " Iteration cap of the QP solver: {} (not measured: the QP is larger than the host size classes).",
            cap.cap
        ),
    }
}

/// The preamble paragraph of the emitted module: the deadline certificate of the cap
/// (n, ε, the confidence and the worst case). Deterministic (no wall time).
pub fn preamble_notes(cap: &IterationCap) -> Vec<String> {
    match (&cap.certificate, cap.worst_seen) {
        (Some(c), Some(w)) => vec![format!(
            "Iteration cap `MAX_ITERATIONS` = {}: {}; sampled by `generator/src/cap.rs` with the embedded solver on the host (cold in the region ×{CAP_REGION_FACTOR} and on its boundary, every measurement age up to d_max with lost samples, closed-loop sequences from the boundary with warm starts).",
            cap.cap,
            c.summary(w)
        )],
        _ => Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;

    fn traces<const N: usize, const M: usize, const X: usize>(
        ctx: &Context,
        chunk: usize,
        solves: usize,
    ) -> Vec<TracedSolve> {
        let padded = controller_qp::<N, M, X>(ctx).expect("fits the class");
        run_chunk(ctx, &padded, chunk, solves, None, true)
            .1
            .expect("traced")
    }

    fn same_bits(a: &TracedSolve, b: &TracedSolve) -> bool {
        a.status == b.status
            && a.iterations == b.iterations
            && a.active == b.active
            && a.cold == b.cold
            && a.p
                .iter()
                .zip(b.p.iter())
                .all(|(x, y)| x.to_bits() == y.to_bits())
            && a.z
                .iter()
                .zip(b.z.iter())
                .all(|(x, y)| x.to_bits() == y.to_bits())
    }

    /// Padding the shipped QP (NZ = 41, NC = 80, NX = 8) with rows (M = 96) or parameters
    /// (X = 16) changes nothing, bit for bit, in all four families (500 solves each), warm
    /// sequences included. Padding variables (N = 48) keeps every status, iteration count
    /// and working set of the cold families (5,000 solves) but not always z's last bits
    /// (30 of the 5,000 when measured, within 1e-12 relative; 25 after session 6, after session 6's four-wide
    /// triangular solves, whose grouping depends on N, 3.3e-12 relative at worst, checked
    /// here against 1e-10, far below the tests' tolerances against clarabel): the solver's rounding allowances
    /// scale with N (`refine`'s 4(N + 1)ε residual test, the final check's N·ε bounds), so
    /// a refinement step can be taken at one size and skipped at the other, and a warm
    /// sequence then goes on from another z. Hence the shipped class is the exact (41, 80).
    #[test]
    fn padding_rows_and_parameters_is_transparent_padding_variables_is_not() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../grid.json");
        let text = std::fs::read_to_string(path).expect("grid.json");
        let d = crate::design::design(Grid::from_json(&text).expect("grid")).expect("design");
        assert_eq!((d.qp.nz, d.qp.nc(), d.qp.nx), (41, 80, 8));
        let tables = cap_path::emitted_tables(&d.qp).expect("tables");
        let ctx = context(&d, &tables);
        let solves = CHUNK_SOLVES;
        let (mut z_differs, mut cold_solves, mut worst_dz) = (0, 0, 0.0_f64);
        for chunk in 0..4 {
            let exact = traces::<41, 80, 8>(&ctx, chunk, solves);
            assert_eq!(exact.len(), solves);
            for (name, padded) in [
                ("rows", traces::<41, 96, 8>(&ctx, chunk, solves)),
                ("parameters", traces::<41, 80, 16>(&ctx, chunk, solves)),
            ] {
                for (i, (a, b)) in exact.iter().zip(padded.iter()).enumerate() {
                    assert!(same_bits(a, b), "{name}, chunk {chunk}, solve {i}");
                }
            }
        }
        // The cold chunks of the first 10,000 samples, variables padded.
        for chunk in (0..20).filter(|k| Family::ALL[k % 4].independent()) {
            let exact = traces::<41, 80, 8>(&ctx, chunk, CHUNK_SOLVES);
            let padded = traces::<48, 80, 8>(&ctx, chunk, CHUNK_SOLVES);
            for (i, (a, b)) in exact.iter().zip(padded.iter()).enumerate() {
                let what = format!("variables, chunk {chunk}, solve {i}");
                assert_eq!(a.status, b.status, "{what}");
                assert_eq!(a.iterations, b.iterations, "{what}");
                assert_eq!(a.active, b.active, "{what}");
                let scale = 1.0 + a.z.amax();
                let dz = (&a.z - &b.z).amax();
                worst_dz = worst_dz.max(dz / scale);
                assert!(dz <= 1e-10 * scale, "{what}: |Δz| = {dz:e}, scale {scale}");
                z_differs += usize::from(!same_bits(a, b));
                cold_solves += 1;
            }
        }
        eprintln!(
            "variables padded: z not bit-identical in {z_differs} of {cold_solves} cold solves, largest |Δz| / (1 + |z|) {worst_dz:e}"
        );
    }
}
