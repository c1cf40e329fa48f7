//! The generated dual active-set solver against clarabel (an interior-point solver, run on
//! the same condensed QP through `generator::dense_qp`, and on a sample of states on the
//! sparse, non-condensed problem through `generator::reference`).
//!
//! Over more than 10,000 QPs (random states across and beyond the sampled region, and
//! closed-loop sequences of the discrete linear model from large perturbations, so that
//! many constraints are active), for N = 10 and 20 and d_max = 0 and 5:
//! * the optimal cost J = ½zᵀHz + (Fp + f₀)ᵀz + pᵀYp agrees to 1e-8 relative;
//! * the first input ũ₀ agrees to 1e-6 (pu);
//! * for the shipped controller, the command of `controller_f64::step` (fresh controller,
//!   age 0) equals u_ss + clarabel's ũ₀ to 1e-6;
//! * with no constraint active in clarabel's solution, the command equals
//!   u_ss + GAIN_UNCONSTRAINED · p to 1e-9.
//!
//! Iteration counts (cold and warm) and the share of QPs with an active constraint are
//! printed (`cargo test -p e2e --test generated_vs_clarabel -- --nocapture`).

#![cfg(test)]

mod common_gen;

use common_gen::{Rng, array, design_variant, dmatrix, median_max, random_state, shipped_design};
use generated::controller_f64 as c64;
use generated::qp::{self, QpData, Settings, Workspace};
use generator::condense::CondensedQp;
use generator::dense_qp;
use generator::mpc::NO_BOUND;
use generator::pipeline::Designed;
use generator::reference::{self, ReferenceSettings};
use nalgebra::{DMatrix, DVector};

/// Relative tolerance on the optimal cost.
const COST_REL_TOL: f64 = 1e-8;
/// Absolute tolerance on the first input, pu.
const U0_TOL: f64 = 1e-6;
/// Absolute tolerance of the unconstrained-gain check, pu.
const GAIN_TOL: f64 = 1e-9;
/// clarabel's gap and feasibility tolerance (1e-8 saves only ~1 of ~12 interior-point
/// iterations and identifies the active set less reliably).
const CLARABEL_TOL: f64 = 1e-10;
/// Random states: angles within ±ANGLE rad, speeds within ±SPEED rad/s (beyond the sampled
/// region of ±1 rad, ±1 rad/s).
const ANGLE: f64 = 1.2;
const SPEED: f64 = 1.5;

#[derive(Default)]
struct Stats {
    qps: usize,
    with_active: usize,
    worst_cost_rel: f64,
    worst_u0: f64,
    worst_raw_u0: f64,
    worst_main_raw_cost_rel: f64,
    worst_cross_raw_cost_rel: f64,
    cross_checks: usize,
    cold: Vec<u32>,
    warm: Vec<u32>,
    cold_on_sequences: Vec<u32>,
    clarabel: Vec<u32>,
    cap: u32,
    over_cap: usize,
}

impl Stats {
    fn merge(&mut self, o: &Stats) {
        self.qps += o.qps;
        self.with_active += o.with_active;
        self.worst_cost_rel = self.worst_cost_rel.max(o.worst_cost_rel);
        self.worst_u0 = self.worst_u0.max(o.worst_u0);
        self.worst_raw_u0 = self.worst_raw_u0.max(o.worst_raw_u0);
        self.worst_main_raw_cost_rel = self.worst_main_raw_cost_rel.max(o.worst_main_raw_cost_rel);
        self.worst_cross_raw_cost_rel = self
            .worst_cross_raw_cost_rel
            .max(o.worst_cross_raw_cost_rel);
        self.cross_checks += o.cross_checks;
        self.cold.extend(&o.cold);
        self.warm.extend(&o.warm);
        self.cold_on_sequences.extend(&o.cold_on_sequences);
        self.clarabel.extend(&o.clarabel);
        self.over_cap += o.over_cap;
    }
    fn print(&self, name: &str) {
        let (cm, cx) = median_max(&self.cold);
        let (wm, wx) = median_max(&self.warm);
        let (sm, sx) = median_max(&self.cold_on_sequences);
        let (km, kx) = median_max(&self.clarabel);
        let cap = if self.cap == 0 {
            "of each configuration".to_string()
        } else {
            self.cap.to_string()
        };
        eprintln!(
            "{name}: {} QPs, {:.1} % with ≥1 active constraint (slack sign bounds not counted)\n  \
             vs the polished clarabel optimum: worst cost rel err {:.2e}, worst |Δũ₀| {:.2e} pu\n  \
             vs clarabel's raw objective: worst rel err {:.2e} (main), {:.2e} ({} cross-checks), clarabel tol {CLARABEL_TOL:e}\n  \
             clarabel's raw ũ₀ vs its polished KKT point: up to {:.2e} pu\n  \
             iterations (median/max): generated cold random {cm}/{cx}, warm sequences {wm}/{wx}, same sequence QPs cold {sm}/{sx}; clarabel {km}/{kx}\n  \
             {} QPs above the design's cap {cap}",
            self.qps,
            100.0 * self.with_active as f64 / self.qps.max(1) as f64,
            self.worst_cost_rel,
            self.worst_u0,
            self.worst_main_raw_cost_rel,
            self.worst_cross_raw_cost_rel,
            self.cross_checks,
            self.worst_raw_u0,
            self.over_cap,
        );
    }
}

/// One configuration's constant data in the solver's fixed-size form.
struct Fixed<const NZ: usize, const NC: usize> {
    r_inv: Box<[[f64; NZ]; NZ]>,
    m: Box<[[f64; NZ]; NC]>,
    lb: [f64; NZ],
    ub: [f64; NZ],
}

fn boxed_rows<const NZ: usize, const R: usize>(a: &DMatrix<f64>) -> Box<[[f64; NZ]; R]> {
    assert_eq!(a.shape(), (R, NZ), "matrix shape");
    let rows: Vec<[f64; NZ]> = (0..R).map(|i| std::array::from_fn(|j| a[(i, j)])).collect();
    rows.into_boxed_slice().try_into().expect("R rows")
}

impl<const NZ: usize, const NC: usize> Fixed<NZ, NC> {
    fn from_design(qp: &CondensedQp) -> Self {
        assert_eq!((qp.nz, qp.nc()), (NZ, NC), "const sizes match the design");
        Fixed {
            r_inv: boxed_rows(&qp.r_inv),
            m: boxed_rows(&qp.m),
            lb: array(&qp.z_lower),
            ub: array(&qp.z_upper),
        }
    }
}

/// The solution of one QP by the generated solver.
struct Gen {
    z: DVector<f64>,
    iterations: u32,
    active_non_slack: usize,
}

fn gen_solve<const NZ: usize, const NC: usize>(
    fixed: &Fixed<NZ, NC>,
    n_eq: usize,
    settings: &Settings<f64>,
    f: &DVector<f64>,
    w: &DVector<f64>,
    ws: &mut Workspace<f64, NZ, NC>,
    n_inputs: usize,
) -> Gen {
    let data = QpData {
        r_inv: &fixed.r_inv,
        m: &fixed.m,
        n_eq,
        gram: None,
        mirror: qp::Mirror::NONE,
    };
    let info = qp::solve(
        &data,
        &array(f),
        &array(w),
        &fixed.lb,
        &fixed.ub,
        settings,
        ws,
    );
    assert_eq!(
        info.status,
        qp::Status::Solved,
        "the generated solver solves"
    );
    let z = DVector::from_column_slice(ws.z());
    let active_non_slack = (0..ws.active_len())
        .filter_map(|k| ws.active(k))
        .filter(|a| !(a.index >= n_inputs && a.index < NZ && !a.upper))
        .count();
    Gen {
        z,
        iterations: info.iterations,
        active_non_slack,
    }
}

/// The exact optimum, from clarabel's solution. Interior-point iterates sit inside weakly
/// active bounds (by about √μ: up to 4e-4 pu in ũ₀ was seen at clarabel's tolerance
/// 1e-10), so clarabel's z alone cannot check ũ₀ to 1e-6. Polishing: take the constraints
/// clarabel leaves tight (slack < 1e-7) as the active set, solve that equality-constrained
/// QP's KKT system exactly (nalgebra LU), then correct the set like a primal active-set
/// method (add the most violated constraint, or drop the most negative multiplier) until
/// the point satisfies the optimality conditions of the full QP: primal feasible and
/// inequality multipliers ≥ 0. Such a point is *the* minimiser (H is positive definite).
/// Independent of the generated (dual active-set) solver. `None` if no KKT point is found.
fn polish(
    qp: &CondensedQp,
    f: &DVector<f64>,
    w: &DVector<f64>,
    z_ip: &DVector<f64>,
) -> Option<DVector<f64>> {
    let nz = qp.nz;
    // Constraint rows a·z ≤ b, equality flag: the bounds (upper +e_i, lower −e_i), then G.
    let mut rows: Vec<(DVector<f64>, f64, bool)> = Vec::new();
    let unit = |i: usize, s: f64| DVector::from_fn(nz, |k, _| if k == i { s } else { 0.0 });
    for i in 0..nz {
        if qp.z_upper[i] < NO_BOUND {
            rows.push((unit(i, 1.0), qp.z_upper[i], false));
        }
        if qp.z_lower[i] > -NO_BOUND {
            rows.push((unit(i, -1.0), -qp.z_lower[i], false));
        }
    }
    for r in 0..qp.nc() {
        rows.push((qp.g.row(r).transpose(), w[r], r < qp.n_eq));
    }
    let slack = |k: usize| rows[k].1 - rows[k].0.dot(z_ip);
    // Tight constraints, tightest first, kept only if linearly independent of those before
    // (a degenerate vertex has more tight constraints than the KKT system can take).
    let mut order: Vec<usize> = (0..rows.len())
        .filter(|&k| rows[k].2 || slack(k) < 1e-7)
        .collect();
    order.sort_by(|a, b| {
        (!rows[*a].2, slack(*a))
            .partial_cmp(&(!rows[*b].2, slack(*b)))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    // Orthonormal basis of the active rows (Gram–Schmidt); `None` if `a` depends on it.
    let orthogonal = |basis: &[DVector<f64>], a: &DVector<f64>| {
        let mut r = a.clone();
        for q in basis {
            r -= q * q.dot(a);
        }
        let n = r.norm();
        (n > 1e-9 * a.norm()).then(|| r / n)
    };
    let basis_of = |set: &[usize]| {
        let mut basis: Vec<DVector<f64>> = Vec::new();
        for &j in set {
            if let Some(q) = orthogonal(&basis, &rows[j].0) {
                basis.push(q);
            }
        }
        basis
    };
    let mut act: Vec<usize> = Vec::new();
    let mut basis: Vec<DVector<f64>> = Vec::new();
    for k in order {
        if let Some(q) = orthogonal(&basis, &rows[k].0) {
            basis.push(q);
            act.push(k);
        }
    }
    for _ in 0..100 {
        let na = act.len();
        let mut kkt = DMatrix::<f64>::zeros(nz + na, nz + na);
        let mut rhs = DVector::<f64>::zeros(nz + na);
        kkt.view_mut((0, 0), (nz, nz)).copy_from(&qp.h);
        rhs.rows_mut(0, nz).copy_from(&(-f));
        for (j, &k) in act.iter().enumerate() {
            for i in 0..nz {
                kkt[(nz + j, i)] = rows[k].0[i];
                kkt[(i, nz + j)] = rows[k].0[i];
            }
            rhs[nz + j] = rows[k].1;
        }
        let sol = kkt.clone().lu().solve(&rhs)?;
        if (&kkt * &sol - &rhs).amax() > 1e-9 * (1.0 + rhs.amax()) {
            return None;
        }
        let z = sol.rows(0, nz).into_owned();
        let violation = |k: usize| rows[k].0.dot(&z) - rows[k].1 - 1e-10 * (1.0 + rows[k].1.abs());
        let mut violated: Vec<usize> = (0..rows.len())
            .filter(|k| !act.contains(k) && violation(*k) > 0.0)
            .collect();
        violated.sort_by(|a, b| violation(*b).total_cmp(&violation(*a)));
        let basis = if violated.is_empty() {
            Vec::new()
        } else {
            basis_of(&act)
        };
        if let Some(&k) = violated.first() {
            if orthogonal(&basis, &rows[k].0).is_none() {
                // a_k = Σ c_j a_j over the active rows: exchange it for the active
                // inequality j with c_j > 0 and the smallest λ_j / c_j (the dual ratio test).
                let a_act = DMatrix::from_fn(nz, na, |i, j| rows[act[j]].0[i]);
                let c = a_act.svd(true, true).solve(&rows[k].0, 1e-12).ok()?;
                let out = (0..na)
                    .filter(|&j| !rows[act[j]].2 && c[j] > 1e-9)
                    .min_by(|a, b| (sol[nz + a] / c[*a]).total_cmp(&(sol[nz + b] / c[*b])))?;
                act.remove(out);
            }
            act.push(k);
            continue;
        }
        let most_negative = (0..na)
            .filter(|&j| !rows[act[j]].2 && sol[nz + j] < -1e-12)
            .min_by(|a, b| sol[nz + a].total_cmp(&sol[nz + b]));
        if let Some(j) = most_negative {
            act.remove(j);
            continue;
        }
        return Some(z);
    }
    None
}

/// clarabel set up once on the dense condensed QP of a configuration
/// (`min ½zᵀHz + fᵀz, G_eq z = w_eq, G z ≤ w, finite bounds as rows`), solved for each
/// parameter by updating f and the right-hand side only. The same QP as
/// `generator::dense_qp::solve` (which rebuilds everything per call).
struct DenseClarabel {
    solver: clarabel::solver::DefaultSolver<f64>,
    /// The finite bounds as rows: (variable, sign, right-hand side).
    bound_rows: Vec<(usize, f64, f64)>,
}

impl DenseClarabel {
    fn new(qp: &CondensedQp, tol: f64) -> Self {
        use clarabel::solver::{
            DefaultSettingsBuilder, DefaultSolver, NonnegativeConeT, ZeroConeT,
        };
        let (nz, nc) = (qp.nz, qp.nc());
        let mut bound_rows = Vec::new();
        for i in 0..nz {
            if qp.z_upper[i] < NO_BOUND {
                bound_rows.push((i, 1.0, qp.z_upper[i]));
            }
            if qp.z_lower[i] > -NO_BOUND {
                bound_rows.push((i, -1.0, -qp.z_lower[i]));
            }
        }
        let m = nc + bound_rows.len();
        let mut a = DMatrix::<f64>::zeros(m, nz);
        a.view_mut((0, 0), (nc, nz)).copy_from(&qp.g);
        for (k, (i, sign, _)) in bound_rows.iter().enumerate() {
            a[(nc + k, *i)] = *sign;
        }
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(tol)
            .tol_gap_rel(tol)
            .tol_feas(tol)
            .tol_ktratio(tol)
            .max_iter(200)
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .build()
            .expect("clarabel settings");
        let mut cones = Vec::new();
        if qp.n_eq > 0 {
            cones.push(ZeroConeT(qp.n_eq));
        }
        cones.push(NonnegativeConeT(m - qp.n_eq));
        let b = vec![0.0; m];
        let q = vec![0.0; nz];
        let solver = DefaultSolver::new(
            &dense_qp::to_csc(&qp.h, true),
            &q,
            &dense_qp::to_csc(&a, false),
            &b,
            &cones,
            settings,
        )
        .expect("clarabel setup");
        DenseClarabel { solver, bound_rows }
    }

    /// (raw interior-point z, iterations) at parameter p.
    fn solve(&mut self, qp: &CondensedQp, p: &DVector<f64>, context: &str) -> (DVector<f64>, u32) {
        use clarabel::solver::IPSolver;
        let f: Vec<f64> = qp.linear_term(p).iter().copied().collect();
        let mut b: Vec<f64> = qp.rhs(p).iter().copied().collect();
        b.extend(self.bound_rows.iter().map(|r| r.2));
        self.solver.update_q(&f).expect("update q");
        self.solver.update_b(&b).expect("update b");
        self.solver.solve();
        let sol = &self.solver.solution;
        assert_eq!(
            sol.status,
            clarabel::solver::SolverStatus::Solved,
            "{context}: clarabel (dense) solves"
        );
        (DVector::from_column_slice(&sol.x), sol.iterations)
    }
}

/// clarabel on the sparse, non-condensed MPC (`reference::solve_reference`: the states are
/// variables and the dynamics are equality rows, so this checks the condensation as well):
/// (its z in the condensed ordering, its full cost J, iterations).
fn sparse_solve(
    d: &Designed,
    p: &DVector<f64>,
    tol: f64,
    context: &str,
) -> (DVector<f64>, f64, u32) {
    let settings = ReferenceSettings {
        tol,
        ..Default::default()
    };
    let sol = reference::solve_reference(&d.design.problem, p, &settings)
        .unwrap_or_else(|e| panic!("{context}: the sparse reference fails: {e}"));
    // ũ_0 … ũ_{N−1}, then the slacks.
    let z = DVector::from_iterator(
        d.design.qp.nz,
        sol.u
            .iter()
            .flat_map(|u| u.iter().copied())
            .chain(sol.slacks.iter().copied()),
    );
    (z, sol.cost, sol.iterations)
}

/// Which clarabel formulation is the main reference of a configuration (the other one is
/// run on every `CROSS_EVERY`-th QP).
#[derive(Clone, Copy, PartialEq)]
enum Main {
    /// Faster for N = 10.
    Dense,
    /// Faster for N = 20 (banded KKT system).
    Sparse,
}

const CROSS_EVERY: usize = 25;

/// Compare one QP of parameter p: the generated solver's solution (already computed)
/// against clarabel, polished to the exact KKT point of the condensed QP.
#[allow(clippy::too_many_arguments)]
fn compare(
    d: &Designed,
    dense: &mut DenseClarabel,
    main: Main,
    p: &DVector<f64>,
    sol_gen: &Gen,
    stats: &mut Stats,
    context: &str,
    cross: bool,
) {
    let qp = &d.design.qp;
    let (f, w) = (qp.linear_term(p), qp.rhs(p));
    let j_gen = qp.cost(&sol_gen.z, p);
    let rel = |j: f64| (j_gen - j).abs() / j.abs().max(f64::MIN_POSITIVE);
    let du0 = |z: &DVector<f64>| {
        (0..qp.nu)
            .map(|k| (sol_gen.z[k] - z[k]).abs())
            .fold(0.0, f64::max)
    };
    let check = |z_ip: DVector<f64>, j_ip: f64, which: &str, stats: &mut Stats| {
        let z_ref = polish(qp, &f, &w, &z_ip)
            .unwrap_or_else(|| panic!("{context}: no KKT point near clarabel's {which} solution"));
        let raw = (0..qp.nu)
            .map(|k| (z_ref[k] - z_ip[k]).abs())
            .fold(0.0, f64::max);
        stats.worst_raw_u0 = stats.worst_raw_u0.max(raw);
        // clarabel's own optimum and the polished point's cost.
        let (rel_ip, rel_polished) = (rel(j_ip), rel(qp.cost(&z_ref, p)));
        assert!(
            rel_ip <= COST_REL_TOL && rel_polished <= COST_REL_TOL,
            "{context}: cost {j_gen} vs clarabel ({which}) {j_ip} (rel {rel_ip:e}), polished (rel {rel_polished:e}) at p = {p:?}"
        );
        let e = du0(&z_ref);
        assert!(
            e <= U0_TOL,
            "{context}: first input differs from clarabel ({which}) by {e:e} at p = {p:?}"
        );
        stats.worst_cost_rel = stats.worst_cost_rel.max(rel_polished);
        if which == "main" {
            stats.worst_main_raw_cost_rel = stats.worst_main_raw_cost_rel.max(rel_ip);
        } else {
            stats.worst_cross_raw_cost_rel = stats.worst_cross_raw_cost_rel.max(rel_ip);
        }
        stats.worst_u0 = stats.worst_u0.max(e);
    };
    let run_dense = |dense: &mut DenseClarabel| {
        let (z, it) = dense.solve(qp, p, context);
        let j = qp.cost(&z, p);
        (z, j, it)
    };
    let (z, j, iterations) = match main {
        Main::Dense => run_dense(dense),
        Main::Sparse => sparse_solve(d, p, CLARABEL_TOL, context),
    };
    check(z, j, "main", stats);
    if cross {
        let (z, j, _) = match main {
            Main::Dense => sparse_solve(d, p, CLARABEL_TOL, context),
            Main::Sparse => run_dense(dense),
        };
        check(z, j, "cross-check", stats);
        stats.cross_checks += 1;
    }
    stats.qps += 1;
    stats.clarabel.push(iterations);
    if sol_gen.active_non_slack > 0 {
        stats.with_active += 1;
    }
}

/// Random states (cold starts) and closed-loop sequences (warm starts) of one configuration.
#[allow(clippy::too_many_arguments)]
fn run_config<const NZ: usize, const NC: usize>(
    name: &str,
    d: &Designed,
    fixed: &Fixed<NZ, NC>,
    main: Main,
    seed: u64,
    random: usize,
    sequences: usize,
    steps: usize,
) -> Stats {
    let qp = &d.design.qp;
    let (a, b) = (&d.design.discrete.a, &d.design.discrete.b);
    // No cap here (the comparison is of the solutions); QPs that need more iterations than
    // the design's cap are counted and reported.
    let settings = Settings {
        inf_bound: NO_BOUND,
        max_iter: 100_000,
        ..Settings::<f64>::new()
    };
    let nu_all = qp.horizon * qp.nu;
    let mut stats = Stats {
        cap: d.cap.cap,
        ..Stats::default()
    };
    let started = std::time::Instant::now();
    let mut rng = Rng(seed);
    let mut ws: Box<Workspace<f64, NZ, NC>> = Box::new(Workspace::new());
    let mut ws_cold: Box<Workspace<f64, NZ, NC>> = Box::new(Workspace::new());
    let mut dense = DenseClarabel::new(qp, CLARABEL_TOL);
    for k in 0..random {
        let p = random_state(&mut rng, qp.nx, ANGLE, SPEED);
        ws.reset();
        let g = gen_solve(
            fixed,
            qp.n_eq,
            &settings,
            &qp.linear_term(&p),
            &qp.rhs(&p),
            &mut ws,
            nu_all,
        );
        stats.cold.push(g.iterations);
        stats.over_cap += usize::from(g.iterations > stats.cap);
        let context = format!("{name} random {k}");
        let cross = k % CROSS_EVERY == 0;
        compare(d, &mut dense, main, &p, &g, &mut stats, &context, cross);
    }
    for s in 0..sequences {
        // A large perturbation: every angle and speed random, one machine pushed hard.
        let mut x = random_state(&mut rng, qp.nx, 0.6, 0.8);
        let ng = qp.nx / 2;
        let kick = rng.below(ng);
        x[kick] = if rng.chance(0.5) { ANGLE } else { -ANGLE };
        x[ng + kick] = if rng.chance(0.5) { SPEED } else { -SPEED };
        ws.reset();
        for t in 0..steps {
            let (f, w) = (qp.linear_term(&x), qp.rhs(&x));
            let g = gen_solve(fixed, qp.n_eq, &settings, &f, &w, &mut ws, nu_all);
            stats.warm.push(g.iterations);
            stats.over_cap += usize::from(g.iterations > stats.cap);
            ws_cold.reset();
            let gc = gen_solve(fixed, qp.n_eq, &settings, &f, &w, &mut ws_cold, nu_all);
            stats.cold_on_sequences.push(gc.iterations);
            let context = format!("{name} sequence {s} step {t}");
            let cross = t % CROSS_EVERY == 0;
            compare(d, &mut dense, main, &x, &g, &mut stats, &context, cross);
            let u0 = g.z.rows(0, qp.nu).into_owned();
            x = a * &x + b * u0;
        }
    }
    stats.print(&format!(
        "{name} ({:.1} s)",
        started.elapsed().as_secs_f64()
    ));
    stats
}

#[test]
fn generated_solver_agrees_with_clarabel() {
    // (random cold-start states, closed-loop sequences, steps per sequence) per configuration.
    const SHIPPED_PLAN: (usize, usize, usize) = (3500, 30, 50);
    const N10_D0_PLAN: (usize, usize, usize) = (2500, 20, 50);
    const N20_PLAN: (usize, usize, usize) = (500, 6, 50);
    // The four configurations run in parallel threads (the design of a variant takes ~1 s).
    let results = std::thread::scope(|scope| {
        let shipped = scope.spawn(|| {
            let d = shipped_design();
            assert_eq!((d.design.qp.nz, d.design.qp.nc()), (c64::NZ, c64::NC));
            assert_eq!(d.design.discrete.max_delay_samples, 5);
            // The compiled constants themselves.
            let fixed: Fixed<{ c64::NZ }, { c64::NC }> = Fixed {
                r_inv: Box::new(c64::HESSIAN_CHOL_INV),
                m: Box::new(c64::CONSTRAINT_MATRIX_SCALED),
                lb: c64::Z_LOWER,
                ub: c64::Z_UPPER,
            };
            let (r, s, t) = SHIPPED_PLAN;
            run_config("N=10 d_max=5 (shipped)", d, &fixed, Main::Dense, 1, r, s, t)
        });
        let n10 = scope.spawn(|| {
            let d = design_variant(10, 0);
            assert_eq!(d.design.discrete.max_delay_samples, 0);
            let fixed = Fixed::<41, 80>::from_design(&d.design.qp);
            let (r, s, t) = N10_D0_PLAN;
            run_config("N=10 d_max=0", &d, &fixed, Main::Dense, 2, r, s, t)
        });
        let n20: Vec<_> = [(0usize, 3u64), (5, 4)]
            .into_iter()
            .map(|(dmax, seed)| {
                scope.spawn(move || {
                    let d = design_variant(20, dmax);
                    assert_eq!(d.design.qp.horizon, 20);
                    assert_eq!(d.design.discrete.max_delay_samples, dmax);
                    // NZ = 20·4 + 1 slack, NC = 8 angle rows × 20 stages.
                    let fixed = Fixed::<81, 160>::from_design(&d.design.qp);
                    let (r, s, t) = N20_PLAN;
                    let name = format!("N=20 d_max={dmax}");
                    run_config(&name, &d, &fixed, Main::Sparse, seed, r, s, t)
                })
            })
            .collect();
        let mut all = vec![shipped.join(), n10.join()];
        all.extend(n20.into_iter().map(|h| h.join()));
        all
    });
    let mut total = Stats::default();
    for r in results {
        match r {
            Ok(stats) => total.merge(&stats),
            Err(e) => std::panic::resume_unwind(e),
        }
    }
    total.print("ALL");
    let planned = |(r, s, t): (usize, usize, usize)| r + s * t;
    assert_eq!(
        total.qps,
        planned(SHIPPED_PLAN) + planned(N10_D0_PLAN) + 2 * planned(N20_PLAN)
    );
    assert!(total.qps >= 10_000, "{} QPs compared", total.qps);
    let share = total.with_active as f64 / total.qps as f64;
    assert!(
        share > 0.5,
        "only {:.1} % of the QPs had an active constraint",
        100.0 * share
    );
}

#[test]
fn shipped_step_command_matches_clarabel() {
    let d = shipped_design();
    let qp = &d.design.qp;
    let mut rng = Rng(11);
    let mut dense = DenseClarabel::new(qp, CLARABEL_TOL);
    let mut worst: f64 = 0.0;
    let n = 300;
    for k in 0..n {
        let p0 = random_state(&mut rng, c64::NX, ANGLE, SPEED);
        let meas: [f64; c64::NX] = std::array::from_fn(|i| c64::X_SS[i] + p0[i]);
        // The controller's own parameter at age 0: p = measurement − x_ss.
        let p = DVector::from_fn(c64::NX, |i, _| meas[i] - c64::X_SS[i]);
        let mut ctrl = c64::Controller::new();
        let out = c64::step(&mut ctrl, &meas, 0.0, true);
        assert_eq!(out.status, generated::mpc::Status::Solved, "state {k}");
        let (z_ip, _) = dense.solve(qp, &p, &format!("state {k}"));
        let z_ref = polish(qp, &qp.linear_term(&p), &qp.rhs(&p), &z_ip).expect("a KKT point");
        for i in 0..c64::NU {
            let want = c64::U_SS[i] + z_ref[i];
            let err = (out.command[i] - want).abs();
            worst = worst.max(err);
            assert!(
                err <= U0_TOL,
                "state {k}, input {i}: {} vs {want}",
                out.command[i]
            );
        }
    }
    eprintln!("step vs clarabel: {n} states, worst |Δu| {worst:.2e} pu");
}

#[test]
fn unconstrained_command_is_the_unconstrained_gain() {
    let d = shipped_design();
    let qp = &d.design.qp;
    let n_inputs = qp.horizon * qp.nu;
    let gain = dmatrix(&c64::GAIN_UNCONSTRAINED);
    let margin = 1e-6;
    let mut rng = Rng(21);
    let (mut checked, mut worst) = (0usize, 0.0f64);
    for _ in 0..300 {
        let p0 = random_state(&mut rng, c64::NX, 0.05, 0.05);
        let meas: [f64; c64::NX] = std::array::from_fn(|i| c64::X_SS[i] + p0[i]);
        let p = DVector::from_fn(c64::NX, |i, _| meas[i] - c64::X_SS[i]);
        let sol = dense_qp::solve(
            &qp.h,
            &qp.linear_term(&p),
            &qp.g,
            &qp.rhs(&p),
            qp.n_eq,
            &qp.z_lower,
            &qp.z_upper,
            CLARABEL_TOL,
        )
        .expect("clarabel runs");
        assert_eq!(sol.status, clarabel::solver::SolverStatus::Solved);
        // No active constraint in clarabel's solution, except the slacks at 0 (their
        // columns of H are decoupled from the inputs, so they do not change ũ).
        let inputs_free = (0..n_inputs)
            .all(|i| sol.z[i] - qp.z_lower[i] > margin && qp.z_upper[i] - sol.z[i] > margin);
        let slacks_zero = (n_inputs..qp.nz).all(|i| sol.z[i].abs() <= margin);
        let rows_free = (qp.rhs(&p) - &qp.g * &sol.z).iter().all(|r| *r > margin);
        if !(inputs_free && slacks_zero && rows_free) {
            continue;
        }
        let h_cross = qp.h.view((0, n_inputs), (n_inputs, qp.nz - n_inputs));
        assert!(h_cross.iter().all(|v| *v == 0.0), "H is block diagonal");
        let mut ctrl = c64::Controller::new();
        let out = c64::step(&mut ctrl, &meas, 0.0, true);
        let want = &gain * &p;
        for i in 0..c64::NU {
            let err = (out.command[i] - c64::U_SS[i] - want[i]).abs();
            worst = worst.max(err);
            assert!(err <= GAIN_TOL, "input {i}: error {err:e} at p = {p:?}");
        }
        checked += 1;
    }
    eprintln!(
        "unconstrained gain: {checked} states without active constraints, worst {worst:.2e} pu"
    );
    assert!(checked >= 100, "only {checked} unconstrained states");
}
