//! Stage 2a: the base-case AC power flow (Newton–Raphson, polar coordinates).
//!
//! In: a validated [`Grid`] and its bus admittance matrix (lines, transformers, shunts).
//! Out: [`PowerFlow`], the complex bus voltages and the machines' P and Q. The slack machine
//! fixes |V| and ∠V of its bus, the other machines fix P and |V| (PV), loads are constant
//! P + jQ, and each converter end is a PQ injection at its scheduled transfer (lossless:
//! the from end absorbs P, the to end injects it).

use std::sync::atomic::{AtomicBool, Ordering};

use nalgebra::{DMatrix, DVector};

use crate::error::GenError;
use crate::grid::Grid;
use crate::network::C64;

/// Newton–Raphson stops when the largest mismatch is below this, pu on the system base.
pub const PF_TOLERANCE_PU: f64 = 1e-10;
/// Newton–Raphson gives up after this many iterations.
pub const PF_MAX_ITERATIONS: usize = 30;
/// From this many buses on, a flat start ([`Start::Flat`], no warm start) runs the DC
/// start ([`crate::powerflow_start`] and its Newton–Raphson iteration) on a second thread
/// at the same time, in case the flat start diverges (case_ACTIVSg10k). The result is the
/// sequential one, byte for byte: the flat start's if it converges (the DC thread is then
/// told to stop), else the DC start's, else the full flat-start iteration's. Below it the
/// DC start runs only after a diverged flat start (small grids: not worth a thread).
pub const CONCURRENT_DC_START_MIN_BUSES: usize = 1000;

/// The power-flow solution.
#[derive(Clone, Debug, PartialEq)]
pub struct PowerFlow {
    /// Complex bus voltages, pu, in `grid.buses` order, in the slack's angle frame.
    pub v: Vec<C64>,
    /// Generated active power per machine, pu on the system base.
    pub gen_p_pu: Vec<f64>,
    /// Generated reactive power per machine, pu on the system base.
    pub gen_q_pu: Vec<f64>,
    /// Generated complex power per static generator, pu (`grid.static_generators` order).
    pub static_s_pu: Vec<C64>,
    /// Buses switched from PV to PQ at a reactive limit ([`crate::powerflow_limits`]).
    pub switched_to_pq: Vec<crate::powerflow_limits::SwitchedBus>,
    /// Complex power injected by each converter end, pu (order of [`Grid::converter_bus`]).
    pub converter_s_pu: Vec<C64>,
    /// Iterations used.
    pub iterations: usize,
    /// The iteration started from the DC power flow's angles
    /// ([`crate::powerflow_start`]) because the flat start diverged.
    pub dc_start: bool,
    /// Largest mismatch left, pu.
    pub mismatch_pu: f64,
}

impl PowerFlow {
    /// Generated complex power per machine, pu (`gen_p_pu` + j `gen_q_pu`).
    pub fn gen_s_pu(&self) -> Vec<C64> {
        self.gen_p_pu
            .iter()
            .zip(&self.gen_q_pu)
            .map(|(&p, &q)| C64::new(p, q))
            .collect()
    }
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum BusKind {
    Slack,
    Pv,
    Pq,
}

/// Scheduled complex injection of each converter end, pu.
pub fn scheduled_converter_power(grid: &Grid) -> Vec<C64> {
    let base = grid.system.base_mva;
    grid.hvdc
        .iter()
        .flat_map(|h| {
            [
                C64::new(-h.p_mw / base, h.q_from_mvar / base),
                C64::new(h.p_mw / base, h.q_to_mvar / base),
            ]
        })
        .collect()
}

/// The linear algebra of the Newton–Raphson iteration: I = Y V and the Newton step. The
/// dense Y ([`DMatrix`], this module) and the sparse Y ([`crate::sparse::SparseY`]) give
/// the same iteration.
pub trait NewtonAlgebra: Sync {
    /// I_bus = Y_bus V, pu (nb).
    fn current(&self, v: &DVector<C64>) -> DVector<C64>;
    /// Solve J dx = f for the polar Jacobian J (MATPOWER's dSbus_dV) at V: rows and
    /// columns are ∂P/∂θ of the buses `pvpq` then ∂Q/∂|V| of the buses `pq`. `None` when
    /// J is singular.
    fn newton_step(
        &self,
        v: &DVector<C64>,
        i_bus: &DVector<C64>,
        pvpq: &[usize],
        pq: &[usize],
        f: &DVector<f64>,
    ) -> Option<DVector<f64>>;
}

impl NewtonAlgebra for DMatrix<C64> {
    fn current(&self, v: &DVector<C64>) -> DVector<C64> {
        self * v
    }

    fn newton_step(
        &self,
        v: &DVector<C64>,
        i_bus: &DVector<C64>,
        pvpq: &[usize],
        pq: &[usize],
        f: &DVector<f64>,
    ) -> Option<DVector<f64>> {
        let nb = v.len();
        let layout = JacobianLayout::new(nb, pvpq, pq);
        let v_norm = unit_voltages(v);
        let mut jac = DMatrix::<f64>::zeros(layout.n_unknown, layout.n_unknown);
        for i in 0..nb {
            for k in 0..nb {
                let ds = jacobian_entry(v, &v_norm, i_bus, i, k, self[(i, k)]);
                layout.place(i, k, ds, &mut |r, c, x| jac[(r, c)] = x);
            }
        }
        jac.lu().solve(f)
    }
}

/// V_k / |V_k|, pu (nb): the unit phasors the Jacobian's ∂/∂|V| entries use.
pub(crate) fn unit_voltages(v: &DVector<C64>) -> Vec<C64> {
    v.iter().map(|x| x / x.norm()).collect()
}

/// The polar Jacobian's contribution of one entry `y_ik` of Y_bus (MATPOWER's dSbus_dV):
/// (∂S_i/∂θ_k, ∂S_i/∂|V_k|), pu per rad and pu per pu. On the diagonal (i = k) the bus
/// current `i_bus[i]` enters as well, so a bus's diagonal is complete in one call (a bus
/// without a diagonal entry in Y is called with y_ii = 0). `v`, `i_bus`: nb, pu;
/// `v_norm`: [`unit_voltages`]. The one formula of both the dense and the sparse path.
pub(crate) fn jacobian_entry(
    v: &DVector<C64>,
    v_norm: &[C64],
    i_bus: &DVector<C64>,
    i: usize,
    k: usize,
    yik: C64,
) -> (C64, C64) {
    let diag_i = if i == k { i_bus[i] } else { C64::new(0.0, 0.0) };
    let ds_dva = C64::new(0.0, 1.0) * v[i] * (diag_i - yik * v[k]).conj();
    let mut ds_dvm = v[i] * (yik * v_norm[k]).conj();
    if i == k {
        ds_dvm += i_bus[i].conj() * v_norm[i];
    }
    (ds_dva, ds_dvm)
}

/// Where the complex derivatives of [`jacobian_entry`] go in the real Newton Jacobian:
/// rows and columns ∂P/∂θ of the buses `pvpq`, then ∂Q/∂|V| of the buses `pq`.
pub(crate) struct JacobianLayout {
    /// Row/column of θ_i (P_i), if bus i is in `pvpq`.
    ang_pos: Vec<Option<usize>>,
    /// Row/column of |V_i| (Q_i), if bus i is in `pq`.
    mag_pos: Vec<Option<usize>>,
    /// Dimension of the Jacobian, |pvpq| + |pq|.
    pub(crate) n_unknown: usize,
}

impl JacobianLayout {
    /// The layout for `nb` buses.
    pub(crate) fn new(nb: usize, pvpq: &[usize], pq: &[usize]) -> JacobianLayout {
        let n_ang = pvpq.len();
        let mut ang_pos = vec![None; nb];
        for (r, &i) in pvpq.iter().enumerate() {
            ang_pos[i] = Some(r);
        }
        let mut mag_pos = vec![None; nb];
        for (r, &i) in pq.iter().enumerate() {
            mag_pos[i] = Some(n_ang + r);
        }
        JacobianLayout {
            ang_pos,
            mag_pos,
            n_unknown: n_ang + pq.len(),
        }
    }

    /// Hand the real entries of `(ds_dva, ds_dvm)` = [`jacobian_entry`] (i, k) to
    /// `put(row, column, value)`: Re into the P row of bus i, Im into its Q row.
    pub(crate) fn place(
        &self,
        i: usize,
        k: usize,
        (ds_dva, ds_dvm): (C64, C64),
        put: &mut impl FnMut(usize, usize, f64),
    ) {
        let (ca, cm) = (self.ang_pos[k], self.mag_pos[k]);
        if let Some(r) = self.ang_pos[i] {
            if let Some(c) = ca {
                put(r, c, ds_dva.re);
            }
            if let Some(c) = cm {
                put(r, c, ds_dvm.re);
            }
        }
        if let Some(r) = self.mag_pos[i] {
            if let Some(c) = ca {
                put(r, c, ds_dva.im);
            }
            if let Some(c) = cm {
                put(r, c, ds_dvm.im);
            }
        }
    }
}

/// Solve the base-case power flow with a dense Y_bus.
pub fn solve(grid: &Grid, ybus: &DMatrix<C64>) -> Result<PowerFlow, GenError> {
    solve_with(grid, ybus)
}

/// Solve the base-case power flow with the Newton linear algebra of `ybus` (dense or
/// sparse, [`NewtonAlgebra`]).
pub fn solve_with(grid: &Grid, ybus: &impl NewtonAlgebra) -> Result<PowerFlow, GenError> {
    solve_from(grid, ybus, Start::Flat)
}

/// Where the Newton–Raphson iteration starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Start {
    /// |V| at the set-points, θ = 0 (the slack's angle at its bus); on divergence (the
    /// mismatch above [`DIVERGENCE_FACTOR`] times the first) again from [`Start::Dc`].
    Flat,
    /// The DC power flow's angles ([`crate::powerflow_start`]), |V| as in the flat start.
    Dc,
}

/// A flat start counts as diverging once its mismatch exceeds this times the first.
pub const DIVERGENCE_FACTOR: f64 = 1e3;

/// [`solve_with`] from a chosen start; the result is the same solution to the tolerance.
pub fn solve_from(
    grid: &Grid,
    ybus: &impl NewtonAlgebra,
    start: Start,
) -> Result<PowerFlow, GenError> {
    solve_inner(grid, ybus, start, None)
}

/// [`solve_from`], first from the voltages `warm_v` (nb, pu, `grid.buses` order; e.g. the
/// solution of the previous PV→PQ round of [`crate::powerflow_limits::solve`]): the angles
/// of the non-slack buses and the magnitudes of the PQ buses are taken from it, the
/// set-points as in a flat start. When that iteration diverges (or `warm_v` has not nb
/// entries), the result is that of [`solve_from`] with `start`. Either way the solution
/// to the tolerance [`PF_TOLERANCE_PU`].
pub fn solve_warm(
    grid: &Grid,
    ybus: &impl NewtonAlgebra,
    start: Start,
    warm_v: &[C64],
) -> Result<PowerFlow, GenError> {
    solve_inner(grid, ybus, start, Some(warm_v))
}

fn solve_inner(
    grid: &Grid,
    ybus: &impl NewtonAlgebra,
    start: Start,
    warm_v: Option<&[C64]>,
) -> Result<PowerFlow, GenError> {
    let nb = grid.buses.len();
    let base = grid.system.base_mva;
    let index = grid.bus_index();
    let mut kind = vec![BusKind::Pq; nb];
    let mut v_mag = vec![1.0; nb];
    let mut v_ang = vec![0.0; nb];
    let mut s_spec = vec![C64::new(0.0, 0.0); nb];
    let mut s_load = vec![C64::new(0.0, 0.0); nb];
    for g in &grid.generators {
        let Some(&i) = index.get(&g.bus) else {
            continue;
        };
        if g.slack {
            kind[i] = BusKind::Slack;
        } else if kind[i] != BusKind::Slack {
            kind[i] = BusKind::Pv;
        }
        v_mag[i] = g.v_set_pu;
        if g.slack {
            v_ang[i] = g.angle_deg.to_radians();
        } else {
            s_spec[i] += C64::new(g.p_mw / base, 0.0);
        }
    }
    for u in &grid.static_generators {
        let Some(&i) = index.get(&u.bus) else {
            continue;
        };
        match u.v_set_pu {
            Some(v_set) => {
                if kind[i] != BusKind::Slack {
                    kind[i] = BusKind::Pv;
                }
                v_mag[i] = v_set;
                s_spec[i] += C64::new(u.p_mw / base, 0.0);
            }
            None => s_spec[i] += C64::new(u.p_mw / base, u.q_mvar / base),
        }
    }
    for l in &grid.loads {
        if let Some(&i) = index.get(&l.bus) {
            let s = C64::new(l.p_mw / base, l.q_mvar / base);
            s_spec[i] -= s;
            s_load[i] += s;
        }
    }
    let s_conv = scheduled_converter_power(grid);
    for (m, s) in s_conv.iter().enumerate() {
        if let Some(i) = grid.converter_bus(m).and_then(|b| index.get(&b).copied()) {
            s_spec[i] += *s;
        }
    }
    let pvpq: Vec<usize> = (0..nb).filter(|&i| kind[i] != BusKind::Slack).collect();
    let pq: Vec<usize> = (0..nb).filter(|&i| kind[i] == BusKind::Pq).collect();
    let n_ang = pvpq.len();
    let n_unknown = n_ang + pq.len();

    let voltages = |mag: &[f64], ang: &[f64]| -> DVector<C64> {
        DVector::from_iterator(
            nb,
            mag.iter()
                .zip(ang.iter())
                .map(|(&m, &a)| C64::from_polar(m, a)),
        )
    };
    let flat = (v_mag.clone(), v_ang.clone());
    // `give_up`: stop once the mismatch exceeds DIVERGENCE_FACTOR times the first one.
    // `stop`: give up (an error) once it is set, from another thread.
    let newton = |v_mag: &mut Vec<f64>,
                  v_ang: &mut Vec<f64>,
                  give_up: bool,
                  stop: Option<&AtomicBool>|
     -> Result<_, GenError> {
        let mut iterations = 0;
        let mut first = None;
        let mut worst: (f64, usize);
        loop {
            let v = voltages(v_mag, v_ang);
            let i_bus = ybus.current(&v);
            let s_calc: Vec<C64> = (0..nb).map(|i| v[i] * i_bus[i].conj()).collect();
            let mut f = DVector::<f64>::zeros(n_unknown);
            for (r, &i) in pvpq.iter().enumerate() {
                f[r] = s_calc[i].re - s_spec[i].re;
            }
            for (r, &i) in pq.iter().enumerate() {
                f[n_ang + r] = s_calc[i].im - s_spec[i].im;
            }
            worst = (0.0, 0);
            for (r, x) in f.iter().enumerate() {
                if !x.is_finite() {
                    worst = (f64::INFINITY, r);
                    break;
                }
                if x.abs() > worst.0 {
                    worst = (x.abs(), r);
                }
            }
            if worst.0 < PF_TOLERANCE_PU {
                break;
            }
            let first = *first.get_or_insert(worst.0);
            let diverging = give_up && worst.0 > DIVERGENCE_FACTOR * first.max(1.0);
            // The error naming the bus at index `at` (its id, 0 if none).
            let diverged = |at: Option<&usize>| GenError::PowerFlowDiverged {
                iterations,
                mismatch_pu: worst.0,
                bus: at
                    .and_then(|&i| grid.buses.get(i))
                    .map(|b| b.id)
                    .unwrap_or(0),
            };
            let stopped = stop.is_some_and(|s| s.load(Ordering::Relaxed));
            if iterations >= PF_MAX_ITERATIONS || !worst.0.is_finite() || diverging || stopped {
                let r = worst.1;
                return Err(diverged(if r < n_ang {
                    pvpq.get(r)
                } else {
                    pq.get(r - n_ang)
                }));
            }
            let Some(dx) = ybus.newton_step(&v, &i_bus, &pvpq, &pq, &f) else {
                return Err(diverged(pvpq.first()));
            };
            for (r, &i) in pvpq.iter().enumerate() {
                v_ang[i] -= dx[r];
            }
            for (r, &i) in pq.iter().enumerate() {
                v_mag[i] -= dx[n_ang + r];
            }
            iterations += 1;
        }
        Ok((iterations, worst))
    };
    let (mut v_mag, mut v_ang) = flat.clone();
    let mut dc_start = false;
    // A warm start that diverges (give_up) hands over to `start` as if it had not run.
    let warm = warm_v.filter(|w| w.len() == nb).and_then(|w| {
        let (mut mag, mut ang) = flat.clone();
        for (i, wv) in w.iter().enumerate() {
            if kind[i] == BusKind::Pq {
                mag[i] = wv.norm();
            }
            if kind[i] != BusKind::Slack {
                ang[i] = wv.arg();
            }
        }
        let r = newton(&mut mag, &mut ang, true, None).ok()?;
        Some((r, mag, ang))
    });
    // The DC start ([`crate::powerflow_start`], |V| flat) and its iteration (without the
    // early stop): the voltages and the iteration's result, `None` if either fails.
    let dc_newton = |stop: Option<&AtomicBool>| {
        let dc = crate::powerflow_start::dc_angles(grid, &s_spec, &pvpq, &flat.1)?;
        let (mut mag, mut ang) = (flat.0.clone(), dc);
        let r = newton(&mut mag, &mut ang, false, stop).ok()?;
        Some((mag, ang, r))
    };
    // The DC start's outcome when it ran concurrently with the flat start.
    let mut dc_done = None;
    let first_try = match (warm, start) {
        (Some((r, mag, ang)), _) => {
            (v_mag, v_ang) = (mag, ang);
            Ok(r)
        }
        (None, Start::Flat) if nb >= CONCURRENT_DC_START_MIN_BUSES => {
            let stop = AtomicBool::new(false);
            let (r, dc) = std::thread::scope(|s| {
                let dc = s.spawn(|| dc_newton(Some(&stop)));
                let r = newton(&mut v_mag, &mut v_ang, true, None);
                if r.is_ok() {
                    stop.store(true, Ordering::Relaxed);
                }
                (r, dc.join())
            });
            // A DC thread that panicked is run again here, as the sequential code would.
            dc_done = dc.ok();
            r
        }
        (None, Start::Flat) => newton(&mut v_mag, &mut v_ang, true, None),
        (None, Start::Dc) => Err(GenError::PowerFlowDiverged {
            iterations: 0,
            mismatch_pu: f64::INFINITY,
            bus: 0,
        }),
    };
    let (iterations, worst) = match first_try {
        Ok(r) => r,
        Err(_) => {
            // A flat start can diverge on large cases with phase shifters
            // (case_ACTIVSg10k): start again from the DC power flow's angles. When that
            // fails too, the full flat-start iteration (without the early stop) decides,
            // so that the result and the error are those of the flat start alone.
            // The DC run is not stopped when the flat start fails, so a concurrent
            // outcome is the one this sequential call would give.
            match dc_done.unwrap_or_else(|| dc_newton(None)) {
                Some((mag, ang, r)) => {
                    (v_mag, v_ang) = (mag, ang);
                    dc_start = true;
                    r
                }
                None => {
                    (v_mag, v_ang) = flat;
                    newton(&mut v_mag, &mut v_ang, false, None)?
                }
            }
        }
    };
    let v = voltages(&v_mag, &v_ang);
    let i_bus = ybus.current(&v);
    // Generation at each bus = network injection + load − converter injection.
    let mut s_gen_bus: Vec<C64> = (0..nb)
        .map(|i| v[i] * i_bus[i].conj() + s_load[i])
        .collect();
    for (m, sc) in s_conv.iter().enumerate() {
        if let Some(s) = grid
            .converter_bus(m)
            .and_then(|b| index.get(&b))
            .and_then(|&i| s_gen_bus.get_mut(i))
        {
            *s -= *sc;
        }
    }
    let (gen_s, static_s_pu) = crate::powerflow_limits::unit_outputs(grid, &s_gen_bus);
    Ok(PowerFlow {
        v: v.iter().copied().collect(),
        gen_p_pu: gen_s.iter().map(|s| s.re).collect(),
        gen_q_pu: gen_s.iter().map(|s| s.im).collect(),
        static_s_pu,
        switched_to_pq: Vec::new(),
        converter_s_pu: s_conv,
        dc_start,
        iterations,
        mismatch_pu: worst.0,
    })
}
