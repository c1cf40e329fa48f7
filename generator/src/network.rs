//! Stage 1: the network admittance matrix Y and its Kron reduction (paper (1)–(4), (25)).
//!
//! In: a validated [`Grid`] (and, for the dynamic model, the load admittances of the
//! base-case power flow). Out: the bus admittance matrix, and [`ReducedNetwork`], the
//! complex matrices of `I_g = M_g1 V_g + M_g2 I_h` and `V_h = M_h1 V_g + M_h2 I_h`, where
//! `V_g` are the machines' EMF nodes (behind Ra + jX'd) and `I_h` the converter injections.
//! All quantities are pu on the system base.

use nalgebra::DMatrix;
use num_complex::Complex64;

use crate::error::GenError;
use crate::grid::Grid;

/// Complex number shorthand.
pub type C64 = Complex64;

/// Below this reciprocal condition number a matrix to invert is treated as singular.
pub const MIN_RCOND: f64 = 1e-13;

/// Which branches are in service (all, by default); used by the runtime for line trips.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Topology {
    /// Indices into `grid.lines` of lines that are out of service (all circuits).
    pub tripped_lines: Vec<usize>,
    /// Extra shunt admittances (bus id, pu on the system base), e.g. a three-phase fault.
    pub extra_shunts: Vec<(u32, C64)>,
}

/// Bus admittance matrix Y_bus (nb × nb, pu) of lines (π sections, with charging),
/// transformers (off-nominal tap) and fixed shunts. Loads and machines are not in it.
pub fn bus_admittance(grid: &Grid, topology: &Topology) -> DMatrix<C64> {
    let nb = grid.buses.len();
    let mut y = DMatrix::<C64>::zeros(nb, nb);
    admittance_entries(grid, topology, &mut |i, j, v| {
        if let Some(e) = y.get_mut((i, j)) {
            *e += v;
        }
    });
    y
}

/// Every contribution `(row, column, admittance pu)` to Y_bus, in a fixed order (lines,
/// transformers, shunts, extra shunts; indices into `grid.buses`). Entries at one position
/// add up. [`bus_admittance`] and the sparse assembly
/// ([`crate::sparse::bus_admittance`]) both sum these.
pub fn admittance_entries(
    grid: &Grid,
    topology: &Topology,
    add: &mut dyn FnMut(usize, usize, C64),
) {
    let index = grid.bus_index();
    let base = grid.system.base_mva;
    for (k, l) in grid.lines.iter().enumerate() {
        if topology.tripped_lines.contains(&k) {
            continue;
        }
        let (Some(&i), Some(&j)) = (index.get(&l.from), index.get(&l.to)) else {
            continue;
        };
        let n = f64::from(l.circuits);
        let ys = n / C64::new(l.r_pu, l.x_pu);
        let ysh = C64::new(0.0, n * l.b_pu / 2.0);
        add(i, i, ys + ysh);
        add(j, j, ys + ysh);
        add(i, j, -ys);
        add(j, i, -ys);
    }
    for t in &grid.transformers {
        let (Some(&i), Some(&j)) = (index.get(&t.from), index.get(&t.to)) else {
            continue;
        };
        let scale = base / t.s_mva;
        let ys = 1.0 / (C64::new(t.r_pu, t.x_pu) * scale);
        let ysh = C64::new(0.0, t.b_pu / scale / 2.0);
        let tap = t.tap_pu;
        if t.shift_deg == 0.0 {
            // Real tap: the same arithmetic as before phase shifters existed.
            add(i, i, (ys + ysh) / (tap * tap));
            add(i, j, -ys / tap);
            add(j, i, -ys / tap);
        } else {
            let t_c = C64::from_polar(tap, t.shift_deg.to_radians());
            add(i, i, (ys + ysh) / t_c.norm_sqr());
            add(i, j, -ys / t_c.conj());
            add(j, i, -ys / t_c);
        }
        add(j, j, ys + ysh);
    }
    for s in &grid.shunts {
        if let Some(&i) = index.get(&s.bus) {
            add(i, i, C64::new(s.p_mw / base, s.q_mvar / base));
        }
    }
    for (bus, ysh) in &topology.extra_shunts {
        if let Some(&i) = index.get(bus) {
            add(i, i, *ysh);
        }
    }
}

/// The Kron-reduced network seen by the machines' EMF nodes and the converter buses.
#[derive(Clone, Debug, PartialEq)]
pub struct ReducedNetwork {
    /// M_g1, NG × NG, pu admittance: I_g = M_g1 V_g + M_g2 I_h (3).
    pub mg1: DMatrix<C64>,
    /// M_g2, NG × NH, dimensionless current ratio (4).
    pub mg2: DMatrix<C64>,
    /// M_h1, NH × NG, dimensionless voltage ratio: V_h = M_h1 V_g + M_h2 I_h (25).
    pub mh1: DMatrix<C64>,
    /// M_h2, NH × NH, pu impedance (25).
    pub mh2: DMatrix<C64>,
}

/// Machine series impedance Ra + jX'd converted to the system base, pu.
pub fn machine_impedance(grid: &Grid, g: usize) -> C64 {
    grid.generators
        .get(g)
        .map(|m| C64::new(m.ra_pu, m.xd_prime_pu) * (grid.system.base_mva / m.s_mva))
        .unwrap_or_default()
}

/// Kron-reduce the network. `y_net` is the bus admittance matrix including the load
/// admittances (nb × nb). The machines' internal nodes are added behind Ra + jX'd (a stiff
/// source, X'd = Ra = 0, uses its terminal bus as its EMF node); converter buses are kept;
/// every other bus is eliminated.
pub fn reduce(grid: &Grid, y_net: &DMatrix<C64>) -> Result<ReducedNetwork, GenError> {
    let nb = grid.buses.len();
    let ng = grid.generators.len();
    let nh = grid.n_converters();
    let index = grid.bus_index();
    // Node numbering of the extended network: buses 0..nb, then one internal node per non-stiff machine.
    let mut g_node = Vec::with_capacity(ng);
    let mut n_nodes = nb;
    for g in &grid.generators {
        let bus = index.get(&g.bus).copied().unwrap_or(0);
        if g.is_stiff() {
            g_node.push(bus);
        } else {
            g_node.push(n_nodes);
            n_nodes += 1;
        }
    }
    let mut y = DMatrix::<C64>::zeros(n_nodes, n_nodes);
    y.view_mut((0, 0), (nb, nb)).copy_from(y_net);
    for (k, g) in grid.generators.iter().enumerate() {
        if g.is_stiff() {
            continue;
        }
        let yg = 1.0 / machine_impedance(grid, k);
        let bus = index.get(&g.bus).copied().unwrap_or(0);
        let node = g_node.get(k).copied().unwrap_or(0);
        y[(node, node)] += yg;
        y[(bus, bus)] += yg;
        y[(node, bus)] -= yg;
        y[(bus, node)] -= yg;
    }
    let h_node: Vec<usize> = (0..nh)
        .filter_map(|m| grid.converter_bus(m))
        .filter_map(|b| index.get(&b).copied())
        .collect();
    // Kept nodes: g; eliminated (in the sense of (3)): r = h ∪ l, with h first.
    let mut r_nodes = h_node.clone();
    for n in 0..n_nodes {
        if !g_node.contains(&n) && !h_node.contains(&n) {
            r_nodes.push(n);
        }
    }
    let nr = r_nodes.len();
    let pick = |rows: &[usize], cols: &[usize]| {
        DMatrix::<C64>::from_fn(rows.len(), cols.len(), |i, j| y[(rows[i], cols[j])])
    };
    let y_gg = pick(&g_node, &g_node);
    let y_gr = pick(&g_node, &r_nodes);
    let y_rg = pick(&r_nodes, &g_node);
    let y_rr = pick(&r_nodes, &r_nodes);
    if nr == 0 {
        return Ok(ReducedNetwork {
            mg1: y_gg,
            mg2: DMatrix::zeros(ng, 0),
            mh1: DMatrix::zeros(0, ng),
            mh2: DMatrix::zeros(0, 0),
        });
    }
    let k_inv = invert_checked(&y_rr, "Kron reduction", || {
        "Y of the eliminated buses (a bus whose self-admittance cancels, e.g. a capacitor resonating with its only line)".to_string()
    })?;
    // [V_h; V_l] = K⁻¹ ([I_h; 0] − Y_rg V_g)
    let k_inv_y_rg = &k_inv * &y_rg;
    let k_inv_h = k_inv.columns(0, nh).into_owned();
    let mg1 = &y_gg - &y_gr * &k_inv_y_rg;
    let mg2 = &y_gr * &k_inv_h;
    let mh1 = -k_inv_y_rg.rows(0, nh).into_owned();
    let mh2 = k_inv_h.rows(0, nh).into_owned();
    Ok(ReducedNetwork { mg1, mg2, mh1, mh2 })
}

/// Invert a complex matrix, with an error carrying the reciprocal 1-norm condition number
/// when it is singular or too ill-conditioned.
pub fn invert_checked(
    k: &DMatrix<C64>,
    stage: &'static str,
    what: impl Fn() -> String,
) -> Result<DMatrix<C64>, GenError> {
    let inv = k.clone().try_inverse();
    let rcond = match &inv {
        Some(inv) => 1.0 / (norm1(k) * norm1(inv)),
        None => 0.0,
    };
    match inv {
        Some(inv) if rcond.is_finite() && rcond >= MIN_RCOND => Ok(inv),
        _ => Err(GenError::Singular {
            stage,
            what: what(),
            rcond: if rcond.is_finite() { rcond } else { 0.0 },
        }),
    }
}

/// Induced 1-norm (largest column sum of magnitudes).
pub fn norm1(m: &DMatrix<C64>) -> f64 {
    m.column_iter()
        .map(|c| c.iter().map(|z| z.norm()).sum::<f64>())
        .fold(0.0, f64::max)
}
