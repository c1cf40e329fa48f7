//! Shared helpers of the model-stage e2e tests: the shipped grid as JSON, a deterministic
//! random source, and an admittance assembly written independently of `generator::network`.

#![allow(dead_code)]

use generator::grid::Grid;
use nalgebra::DMatrix;
use num_complex::Complex64 as C64;
use serde_json::{Value, json};

/// The shipped `grid.json` text (Kundur two-area + HVDC 7–9, paper's explicit point).
pub const SHIPPED: &str = include_str!("../../../grid.json");

/// The shipped grid as a JSON value.
pub fn shipped() -> Value {
    serde_json::from_str(SHIPPED).expect("shipped grid.json is JSON")
}

/// The shipped grid with `operating_point` switched to the base-case power flow.
pub fn shipped_power_flow() -> Value {
    let mut v = shipped();
    v["operating_point"] = json!({"kind": "power_flow"});
    v
}

/// The shipped grid without HVDC links, at the power-flow point (Kundur's Example 12.6).
pub fn kundur_no_hvdc() -> Value {
    let mut v = shipped_power_flow();
    v.as_object_mut().expect("object").remove("hvdc");
    v
}

/// Every numeric leaf of `v`, as a JSON pointer.
pub fn numeric_pointers(v: &Value, path: String, out: &mut Vec<String>) {
    match v {
        Value::Number(_) => out.push(path),
        Value::Array(a) => {
            for (k, x) in a.iter().enumerate() {
                numeric_pointers(x, format!("{path}/{k}"), out);
            }
        }
        Value::Object(o) => {
            for (k, x) in o {
                numeric_pointers(x, format!("{path}/{k}"), out);
            }
        }
        _ => {}
    }
}

/// Parse a JSON value as a grid, expecting success.
pub fn grid(v: &Value) -> Grid {
    Grid::from_json(&v.to_string()).expect("grid parses and validates")
}

/// A small deterministic xorshift generator (no extra dev-dependency).
pub struct Rng(pub u64);

impl Rng {
    /// Uniform in [-1, 1).
    pub fn sym(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
    /// A complex number with both parts uniform in [-s, s).
    pub fn complex(&mut self, s: f64) -> C64 {
        C64::new(s * self.sym(), s * self.sym())
    }
}

/// A two-port branch in the test's own terms: the current injected into the branch at
/// its ends is `[i_f; i_t] = [[yff, yft], [ytf, ytt]] [v_f; v_t]`.
#[derive(Clone, Copy, Debug)]
pub struct Branch {
    /// Index of the from bus in `grid.buses`.
    pub f: usize,
    /// Index of the to bus.
    pub t: usize,
    /// Two-port admittances, pu on the system base.
    pub yff: C64,
    /// .
    pub yft: C64,
    /// .
    pub ytf: C64,
    /// .
    pub ytt: C64,
}

fn bus_pos(grid: &Grid, id: u32) -> usize {
    grid.buses
        .iter()
        .position(|b| b.id == id)
        .expect("bus exists")
}

/// Every line and transformer as a two-port, from the textbook models:
/// π line (series z per circuit, total charging b per circuit, n circuits in parallel);
/// transformer = ideal t:1 on the from side followed by z converted from its own MVA base.
pub fn branches(grid: &Grid) -> Vec<Branch> {
    let sb = grid.system.base_mva;
    let mut out = Vec::new();
    for l in &grid.lines {
        let n = l.circuits as f64;
        // One circuit: series z, shunt jb/2 at both ends; n in parallel multiply admittances.
        let z = C64::new(l.r_pu, l.x_pu);
        let ys = C64::new(n, 0.0) / z;
        let half = C64::new(0.0, n * l.b_pu * 0.5);
        out.push(Branch {
            f: bus_pos(grid, l.from),
            t: bus_pos(grid, l.to),
            yff: ys + half,
            yft: -ys,
            ytf: -ys,
            ytt: ys + half,
        });
    }
    for t in &grid.transformers {
        // Z_new = Z_own * (S_base / S_own) (same kV base on both sides).
        let z = C64::new(t.r_pu, t.x_pu) * (sb / t.s_mva);
        let y = z.inv();
        // Ideal transformer: v_f = a v_m, i_f = i_m / a with v_m the voltage behind the
        // ideal ratio; the series branch carries i_m = y (v_m - v_t).
        let a = t.tap_pu;
        out.push(Branch {
            f: bus_pos(grid, t.from),
            t: bus_pos(grid, t.to),
            yff: y / (a * a),
            yft: -y / a,
            ytf: -y / a,
            ytt: y,
        });
    }
    out
}

/// Shunt admittance per bus from `shunts` (capacitive q > 0 → +jB), pu.
pub fn shunt_admittance(grid: &Grid) -> Vec<C64> {
    let sb = grid.system.base_mva;
    let mut y = vec![C64::new(0.0, 0.0); grid.buses.len()];
    for s in &grid.shunts {
        // S consumed = |V|² conj(y): P = g at 1 pu, Q generated = b at 1 pu.
        y[bus_pos(grid, s.bus)] += C64::new(s.p_mw / sb, s.q_mvar / sb);
    }
    y
}

/// The bus admittance matrix assembled from [`branches`] and [`shunt_admittance`].
pub fn ybus(grid: &Grid) -> DMatrix<C64> {
    let nb = grid.buses.len();
    let mut y = DMatrix::<C64>::zeros(nb, nb);
    for b in branches(grid) {
        y[(b.f, b.f)] += b.yff;
        y[(b.f, b.t)] += b.yft;
        y[(b.t, b.f)] += b.ytf;
        y[(b.t, b.t)] += b.ytt;
    }
    for (k, ys) in shunt_admittance(grid).into_iter().enumerate() {
        y[(k, k)] += ys;
    }
    y
}

/// Load admittance per bus: S = |V|² conj(y) ⇒ y = conj(S)/|V|², at the given voltages.
pub fn load_admittance(grid: &Grid, v: &[C64]) -> Vec<C64> {
    let sb = grid.system.base_mva;
    let mut y = vec![C64::new(0.0, 0.0); grid.buses.len()];
    for l in &grid.loads {
        let k = bus_pos(grid, l.bus);
        let s = C64::new(l.p_mw / sb, l.q_mvar / sb);
        y[k] += s.conj() / v[k].norm_sqr();
    }
    y
}

/// Index of bus `id` in `grid.buses`.
pub fn bus_index(grid: &Grid, id: u32) -> usize {
    bus_pos(grid, id)
}

/// Largest entry magnitude of a complex matrix.
pub fn max_abs(m: &DMatrix<C64>) -> f64 {
    m.iter().map(|z| z.norm()).fold(0.0, f64::max)
}
