//! Stage 2a, outer loop: PV reactive limits with PV→PQ switching, and the sharing of a
//! bus's generation among the units at it.
//!
//! [`solve`] runs the Newton power flow ([`crate::powerflow::solve`]); when the reactive
//! output of the voltage-regulating units at a PV bus leaves the sum of their
//! `q_min_mvar`…`q_max_mvar`, every such bus is switched to PQ with each unit at its
//! violated limit, and the power flow is solved again, until no limit is violated
//! (MATPOWER's `enforce_q_lims = 1`; the slack's bus is never switched). Unlike MATPOWER,
//! a switched bus whose voltage ends on the wrong side of its set-point (above it at
//! `q_max`, below it at `q_min`: its units would regulate with Q inside their range) is
//! switched back to PV in the same pass, as PSS/E and PowerWorld do; each bus returns at
//! most once, so the loop ends. The solution is then normally complementary at every PV
//! bus: |V| at the set-point with Q within the limits, or Q at a limit with |V| on that
//! limit's side (a bus that returned once and violated again stays at its limit).
//! The buses at a limit are returned in [`PowerFlow::switched_to_pq`].

use std::collections::{BTreeMap, BTreeSet};

use serde::Serialize;

use crate::error::GenError;
use crate::grid::{Grid, StaticGenerator};
use crate::network::C64;
use crate::powerflow::{self, NewtonAlgebra, PowerFlow};

/// A reactive output beyond its limit by more than this, pu on the system base, switches
/// the bus (MATPOWER's default `opf.violation` is 5e-6).
pub const Q_LIMIT_TOLERANCE_PU: f64 = 1e-6;

/// A switched bus returns to PV when its |V| is beyond its set-point by more than this, pu.
pub const V_SET_TOLERANCE_PU: f64 = 1e-8;

/// Which limit a switched bus sits at.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum QLimit {
    /// The sum of the units' `q_max_mvar`.
    Max,
    /// The sum of the units' `q_min_mvar`.
    Min,
}

/// A bus switched from PV to PQ because its units reached a reactive limit.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SwitchedBus {
    /// Bus id.
    pub bus: u32,
    /// The limit reached.
    pub limit: QLimit,
    /// The reactive output of the bus's regulating units, MVAr (the limit).
    pub q_mvar: f64,
    /// What the units wanted before the switch, MVAr.
    pub q_wanted_mvar: f64,
    /// The bus voltage magnitude with the bus at its limit, pu.
    pub v_pu: f64,
    /// The set-point it no longer holds, pu.
    pub v_set_pu: f64,
    /// The outer iteration (1-based) at which it was (last) switched.
    pub iteration: usize,
}

/// One voltage-regulating unit: a machine or a PV static generator.
struct Regulating {
    bus: u32,
    q_min_pu: Option<f64>,
    q_max_pu: Option<f64>,
}

fn regulating_units(grid: &Grid) -> Vec<Regulating> {
    let base = grid.system.base_mva;
    let machines = grid.generators.iter().map(|g| Regulating {
        bus: g.bus,
        q_min_pu: g.q_min_mvar.map(|q| q / base),
        q_max_pu: g.q_max_mvar.map(|q| q / base),
    });
    let statics = grid
        .static_generators
        .iter()
        .filter(|u| u.v_set_pu.is_some())
        .map(|u| Regulating {
            bus: u.bus,
            q_min_pu: u.q_min_mvar.map(|q| q / base),
            q_max_pu: u.q_max_mvar.map(|q| q / base),
        });
    machines.chain(statics).collect()
}

/// Sum of the limits of the units at each bus (`None`: unlimited).
fn bus_limits(units: &[Regulating]) -> BTreeMap<u32, (Option<f64>, Option<f64>)> {
    let mut out: BTreeMap<u32, (Option<f64>, Option<f64>)> = BTreeMap::new();
    for u in units {
        let e = out.entry(u.bus).or_insert((Some(0.0), Some(0.0)));
        e.0 = e.0.zip(u.q_min_pu).map(|(a, b)| a + b);
        e.1 = e.1.zip(u.q_max_pu).map(|(a, b)| a + b);
    }
    out
}

/// The grid with the regulating units of the `switched` buses turned into PQ static
/// generators at their limit (the same ids), for the inner power flow.
fn with_switched(grid: &Grid, switched: &BTreeMap<u32, QLimit>) -> Grid {
    let mut g2 = grid.clone();
    let at_limit = |lim: QLimit, lo: Option<f64>, hi: Option<f64>| match lim {
        QLimit::Max => hi.unwrap_or(0.0),
        QLimit::Min => lo.unwrap_or(0.0),
    };
    let mut pq_units = Vec::new();
    g2.generators.retain(|g| match switched.get(&g.bus) {
        Some(&lim) if !g.slack => {
            pq_units.push(StaticGenerator {
                id: g.id.clone(),
                bus: g.bus,
                p_mw: g.p_mw,
                q_mvar: at_limit(lim, g.q_min_mvar, g.q_max_mvar),
                v_set_pu: None,
                s_mva: Some(g.s_mva),
                q_min_mvar: None,
                q_max_mvar: None,
                status: true,
            });
            false
        }
        _ => true,
    });
    for u in &mut g2.static_generators {
        if let (Some(&lim), Some(_)) = (switched.get(&u.bus), u.v_set_pu) {
            u.q_mvar = at_limit(lim, u.q_min_mvar, u.q_max_mvar);
            u.v_set_pu = None;
        }
    }
    g2.static_generators.extend(pq_units);
    g2
}

/// The power flow with PV reactive limits enforced (see the module documentation).
/// Converter ends under AC-voltage control ([`crate::grid_ac_voltage`]) regulate like a
/// PV unit of their own, and their reactive output is the converter's.
///
/// Errors: the inner power flow diverging ([`GenError::PowerFlowDiverged`]).
pub fn solve(grid: &Grid, ybus: &impl NewtonAlgebra) -> Result<PowerFlow, GenError> {
    if crate::grid_ac_voltage::any(grid) {
        let with_regulators = crate::grid_ac_voltage::with_converter_regulators(grid);
        let pf = solve_units(&with_regulators, ybus)?;
        return Ok(crate::grid_ac_voltage::move_to_converters(grid, pf));
    }
    solve_units(grid, ybus)
}

/// [`solve`] for the grid's machines and static generators.
fn solve_units(grid: &Grid, ybus: &impl NewtonAlgebra) -> Result<PowerFlow, GenError> {
    let base = grid.system.base_mva;
    let index = grid.bus_index();
    let units = regulating_units(grid);
    let limits = bus_limits(&units);
    let slack_bus: BTreeSet<u32> = grid
        .generators
        .iter()
        .filter(|g| g.slack)
        .map(|g| g.bus)
        .collect();
    let v_set: BTreeMap<u32, f64> = grid
        .generators
        .iter()
        .map(|g| (g.bus, g.v_set_pu))
        .chain(
            grid.static_generators
                .iter()
                .filter_map(|u| u.v_set_pu.map(|v| (u.bus, v))),
        )
        .collect();
    let mut switched: BTreeMap<u32, QLimit> = BTreeMap::new();
    // Buses switched back to PV once: they do not return again.
    let mut returned: BTreeSet<u32> = BTreeSet::new();
    let mut report: Vec<SwitchedBus> = Vec::new();
    // Every outer iteration switches at least one bus, and a bus switches at most three
    // times (PV→PQ, back, PV→PQ), so this bounds the loop.
    // Once a flat start diverged, the later solves start from the DC angles directly.
    let mut start = powerflow::Start::Flat;
    // The rounds after the first start from the previous round's voltages (the buses that
    // switch move little): fewer Newton iterations, the same solution to the tolerance.
    let mut previous_v: Option<Vec<C64>> = None;
    for iteration in 1..=3 * limits.len() + 1 {
        let g2 = with_switched(grid, &switched);
        let pf = match previous_v.as_deref() {
            Some(warm_v) => powerflow::solve_warm(&g2, ybus, start, warm_v)?,
            None => powerflow::solve_from(&g2, ybus, start)?,
        };
        if pf.dc_start {
            start = powerflow::Start::Dc;
        }
        previous_v = Some(pf.v.clone());
        // Reactive output of the still-regulating units per bus (pu).
        let mut q_bus: BTreeMap<u32, f64> = BTreeMap::new();
        for (g, s) in g2.generators.iter().zip(&pf.gen_s_pu()) {
            *q_bus.entry(g.bus).or_default() += s.im;
        }
        for (u, s) in g2.static_generators.iter().zip(&pf.static_s_pu) {
            if u.v_set_pu.is_some() {
                *q_bus.entry(u.bus).or_default() += s.im;
            }
        }
        let mut new = Vec::new();
        for (&bus, &q) in &q_bus {
            if slack_bus.contains(&bus) || switched.contains_key(&bus) {
                continue;
            }
            let (lo, hi) = limits.get(&bus).copied().unwrap_or((None, None));
            if let Some(hi) = hi.filter(|hi| q > hi + Q_LIMIT_TOLERANCE_PU) {
                new.push((bus, QLimit::Max, q, hi));
            } else if let Some(lo) = lo.filter(|lo| q < lo - Q_LIMIT_TOLERANCE_PU) {
                new.push((bus, QLimit::Min, q, lo));
            }
        }
        // Back to PV: a switched bus whose |V| is on the wrong side of its set-point.
        let mut back = Vec::new();
        for (&bus, &lim) in &switched {
            let (Some(v_pu), Some(&v_set_pu)) = (
                index.get(&bus).and_then(|&i| pf.v.get(i)).map(|v| v.norm()),
                v_set.get(&bus),
            ) else {
                continue;
            };
            let wrong_side = match lim {
                QLimit::Max => v_pu > v_set_pu + V_SET_TOLERANCE_PU,
                QLimit::Min => v_pu < v_set_pu - V_SET_TOLERANCE_PU,
            };
            if wrong_side && !returned.contains(&bus) {
                back.push(bus);
            }
        }
        if new.is_empty() && back.is_empty() {
            return Ok(map_back(grid, &g2, pf, report, &index));
        }
        for bus in back {
            switched.remove(&bus);
            returned.insert(bus);
            report.retain(|r| r.bus != bus);
        }
        for (bus, lim, q, at) in new {
            switched.insert(bus, lim);
            report.push(SwitchedBus {
                bus,
                limit: lim,
                q_mvar: at * base,
                q_wanted_mvar: q * base,
                v_pu: 0.0,
                v_set_pu: v_set.get(&bus).copied().unwrap_or(1.0),
                iteration,
            });
        }
    }
    // Not reached: each iteration switches a bus, at most three times each.
    Err(GenError::Numerical {
        stage: "power flow with reactive limits",
        message: format!("{} buses switched without settling", switched.len()),
    })
}

/// The solution of the switched grid `g2`, reported for the units of `grid`.
fn map_back(
    grid: &Grid,
    g2: &Grid,
    mut pf: PowerFlow,
    mut report: Vec<SwitchedBus>,
    index: &BTreeMap<u32, usize>,
) -> PowerFlow {
    let mut by_id: BTreeMap<&str, C64> = BTreeMap::new();
    let gen_s = pf.gen_s_pu();
    for (g, s) in g2.generators.iter().zip(&gen_s) {
        by_id.insert(g.id.as_str(), *s);
    }
    for (u, s) in g2.static_generators.iter().zip(&pf.static_s_pu) {
        by_id.insert(u.id.as_str(), *s);
    }
    let pick = |id: &str| by_id.get(id).copied().unwrap_or_default();
    let machine_s: Vec<C64> = grid.generators.iter().map(|g| pick(&g.id)).collect();
    pf.gen_p_pu = machine_s.iter().map(|s| s.re).collect();
    pf.gen_q_pu = machine_s.iter().map(|s| s.im).collect();
    pf.static_s_pu = grid.static_generators.iter().map(|u| pick(&u.id)).collect();
    for r in &mut report {
        if let Some(v) = index.get(&r.bus).and_then(|&i| pf.v.get(i)) {
            r.v_pu = v.norm();
        }
    }
    pf.switched_to_pq = report;
    pf
}

/// Each unit's generation, pu, from each bus's total generation `s_gen_bus` (network
/// injection + load − converter injection, in `grid.buses` order): (machines in
/// `grid.generators` order, static generators in `grid.static_generators` order).
///
/// PQ static generators give their scheduled P + jQ. A regulating unit (machine or PV
/// static generator) alone at its bus gives the rest of the bus's generation as computed.
/// Several regulating units give their scheduled P, except the slack, which takes the rest
/// of its bus's P; they share the rest of the bus's Q in proportion to their reactive
/// ranges when every one has both limits (MATPOWER's rule), else to their ratings.
pub fn unit_outputs(grid: &Grid, s_gen_bus: &[C64]) -> (Vec<C64>, Vec<C64>) {
    let base = grid.system.base_mva;
    let index = grid.bus_index();
    let mut rest: Vec<C64> = s_gen_bus.to_vec();
    let mut statics = vec![C64::default(); grid.static_generators.len()];
    for (k, u) in grid.static_generators.iter().enumerate() {
        if u.v_set_pu.is_none() {
            let s = C64::new(u.p_mw / base, u.q_mvar / base);
            statics[k] = s;
            if let Some(r) = index.get(&u.bus).and_then(|&i| rest.get_mut(i)) {
                *r -= s;
            }
        }
    }
    // Regulating units: (bus index, is_slack, scheduled P pu, q range pu, rating MVA, slot).
    enum Slot {
        Machine(usize),
        Static(usize),
    }
    struct Unit {
        bus: usize,
        slack: bool,
        p_pu: f64,
        range: Option<(f64, f64)>,
        rating: f64,
        slot: Slot,
    }
    let mut units: Vec<Unit> = Vec::new();
    for (k, g) in grid.generators.iter().enumerate() {
        units.push(Unit {
            bus: index.get(&g.bus).copied().unwrap_or(0),
            slack: g.slack,
            p_pu: g.p_mw / base,
            range: g
                .q_min_mvar
                .zip(g.q_max_mvar)
                .map(|(a, b)| (a / base, b / base)),
            rating: g.s_mva,
            slot: Slot::Machine(k),
        });
    }
    for (k, u) in grid.static_generators.iter().enumerate() {
        if u.v_set_pu.is_some() {
            units.push(Unit {
                bus: index.get(&u.bus).copied().unwrap_or(0),
                slack: false,
                p_pu: u.p_mw / base,
                range: u
                    .q_min_mvar
                    .zip(u.q_max_mvar)
                    .map(|(a, b)| (a / base, b / base)),
                rating: u.s_mva.unwrap_or(base),
                slot: Slot::Static(k),
            });
        }
    }
    let mut machines = vec![C64::default(); grid.generators.len()];
    let mut at_bus: BTreeMap<usize, Vec<&Unit>> = BTreeMap::new();
    for u in &units {
        at_bus.entry(u.bus).or_default().push(u);
    }
    for (bus, group) in at_bus {
        let total = rest.get(bus).copied().unwrap_or_default();
        let p_others: f64 = group.iter().filter(|u| !u.slack).map(|u| u.p_pu).sum();
        let ranges: Option<Vec<(f64, f64)>> = group.iter().map(|u| u.range).collect();
        let span = ranges
            .as_ref()
            .map(|r| r.iter().map(|(lo, hi)| hi - lo).sum::<f64>())
            .unwrap_or(0.0);
        let q_min_sum = ranges
            .as_ref()
            .map(|r| r.iter().map(|(lo, _)| lo).sum::<f64>())
            .unwrap_or(0.0);
        let rating_sum: f64 = group.iter().map(|u| u.rating).sum();
        let alone = group.len() == 1;
        for (j, u) in group.iter().enumerate() {
            if alone {
                // One unit: all of the bus's generation, as computed.
                match u.slot {
                    Slot::Machine(k) => {
                        if let Some(m) = machines.get_mut(k) {
                            *m = total;
                        }
                    }
                    Slot::Static(k) => {
                        if let Some(m) = statics.get_mut(k) {
                            *m = total;
                        }
                    }
                }
                continue;
            }
            let p = if u.slack { total.re - p_others } else { u.p_pu };
            let q = match ranges.as_ref().and_then(|r| r.get(j)) {
                Some(&(lo, hi)) if span > 1e-12 => lo + (total.im - q_min_sum) / span * (hi - lo),
                _ => total.im * u.rating / rating_sum,
            };
            match u.slot {
                Slot::Machine(k) => {
                    if let Some(m) = machines.get_mut(k) {
                        *m = C64::new(p, q);
                    }
                }
                Slot::Static(k) => {
                    if let Some(m) = statics.get_mut(k) {
                        *m = C64::new(p, q);
                    }
                }
            }
        }
    }
    (machines, statics)
}
