//! The certified worst-case time of one controller step on the Cortex-M4F (issue 10,
//! item 3b).
//!
//! In: the [`IterationCap`] (the certified worst iteration count), the design's NZ, NC and
//! T, `controller.solver.cpu_hz` and `budget_fraction`, and the measured cost model
//! `generator/data/m4f_cost.json` (written by `bash firmware/cost-model.sh`: instructions of
//! one f32 `step` on the emulated M4F = a + b·iterations + c·iterations·|W|, fitted on cold
//! steps of hard states). Out: [`WorstCase`]: the instructions at the cap with the largest
//! possible working set |W| = NZ, the cycles at one cycle per instruction (QEMU has no
//! cycle model; on the M4F loads, FPU multiply-accumulates, branches and flash wait states
//! take more, so this is a lower bound of the cycles), and the time at `cpu_hz`.
//!
//! The model is measured for one size (NZ, NC); for another design it is not applicable and
//! [`worst_case`] returns `None`.

use serde::Deserialize;

use crate::cap::IterationCap;
use crate::error::GenError;

/// The checked-in cost model.
pub const M4F_COST_JSON: &str = include_str!("../data/m4f_cost.json");

/// The fields of `m4f_cost.json` the generator uses.
#[derive(Clone, Debug, Deserialize, PartialEq)]
pub struct CostModel {
    /// NZ of the measured controller.
    pub nz: usize,
    /// NC of the measured controller.
    pub nc: usize,
    /// a: instructions of a step with no iteration.
    pub a: f64,
    /// b: instructions per iteration.
    pub b: f64,
    /// c: instructions per iteration and working-set entry.
    pub c: f64,
    /// d: instructions per squared seeded entry (the start from the base guess, s entries
    /// factorised from scratch: ≈ s²/2 Gram entries); 0 in a model without the seed.
    #[serde(default)]
    pub d: f64,
    /// e: instructions per cubed seeded entry (its forward substitutions, ≈ s³/6).
    #[serde(default)]
    pub e: f64,
    /// Steps measured.
    pub steps: usize,
    /// Largest iteration count among them.
    pub iterations_max: u32,
    /// The command that regenerates the file.
    pub command: String,
}

/// The checked-in model (`None` if the file does not parse, which a test excludes).
pub fn m4f_cost_model() -> Option<CostModel> {
    serde_json::from_str(M4F_COST_JSON).ok()
}

/// The certified worst case of one step.
#[derive(Clone, Debug, PartialEq)]
pub struct WorstCase {
    /// Iterations (the cap).
    pub iterations: u32,
    /// |W| assumed: NZ, the most the working set can hold.
    pub working_set: usize,
    /// The most entries a step can seed from the base guess: ⌊7/8·NZ⌋
    /// (`mpc::SEED_LIMIT_NUM`/`SEED_LIMIT_DEN`).
    pub seeded: usize,
    /// Instructions: a + b·cap + c·cap·NZ + d·s² + e·s³ at s = `seeded` (d, e taken ≥ 0).
    pub instructions: f64,
    /// Cycles, at one cycle per instruction (a lower bound).
    pub cycles: f64,
    /// cycles / cpu_hz, s.
    pub time_s: f64,
    /// budget_fraction · T, s.
    pub budget_s: f64,
    /// The model's coefficients (a, b, c, d, e) as the bound uses them (d, e clipped at 0:
    /// a negative fitted seed term would lower the bound).
    pub model: (f64, f64, f64, f64, f64),
}

impl WorstCase {
    /// One line for the report and the preamble.
    pub fn summary(&self, cpu_hz: f64) -> String {
        format!(
            "Certified worst case on the Cortex-M4F (f32): {} iterations with |W| ≤ {} after a seed of ≤ {} entries: {:.3e} instructions (a + b·it + c·it·|W| + d·s² + e·s³, a = {:.0}, b = {:.0}, c = {:.1}, d = {:.2}, e = {:.3} (d, e ≥ 0); `generator/data/m4f_cost.json`) ≈ {:.3e} cycles at 1 cycle/instruction = {:.2} ms at {:.0} MHz, {:.2} × the budget {:.2} ms, {:.1} × 1 ms",
            self.iterations,
            self.working_set,
            self.seeded,
            self.instructions,
            self.model.0,
            self.model.1,
            self.model.2,
            self.model.3,
            self.model.4,
            self.cycles,
            self.time_s * 1e3,
            cpu_hz / 1e6,
            self.time_s / self.budget_s,
            self.budget_s * 1e3,
            self.time_s / 1e-3
        )
    }
}

/// The certified worst case of a design of size (NZ, NC) with sample time `dt_s`, if the
/// checked-in model was measured for that size.
pub fn worst_case(
    cap: &IterationCap,
    nz: usize,
    nc: usize,
    dt_s: f64,
    cpu_hz: f64,
    budget_fraction: f64,
) -> Option<WorstCase> {
    let m = m4f_cost_model()?;
    if (m.nz, m.nc) != (nz, nc) {
        return None;
    }
    let it = f64::from(cap.cap);
    let seeded = nz.saturating_mul(mpc_core::mpc::SEED_LIMIT_NUM) / mpc_core::mpc::SEED_LIMIT_DEN;
    let s = seeded as f64;
    let instructions =
        m.a + m.b * it + m.c * it * nz as f64 + m.d.max(0.0) * s * s + m.e.max(0.0) * s * s * s;
    Some(WorstCase {
        iterations: cap.cap,
        working_set: nz,
        seeded,
        instructions,
        cycles: instructions,
        time_s: instructions / cpu_hz,
        budget_s: budget_fraction * dt_s,
        model: (m.a, m.b, m.c, m.d.max(0.0), m.e.max(0.0)),
    })
}

/// The error for a worst case above the budget: what to change.
pub fn over_budget(w: &WorstCase, horizon: usize, budget_fraction: f64) -> GenError {
    GenError::invalid(
        "controller.solver",
        "budget_fraction",
        budget_fraction,
        format!(
            "the certified worst case {:.2} ms ({} iterations, {:.3e} cycles) exceeds the budget {:.2} ms: use a shorter `horizon` (now {horizon}), the f32 controller, fewer rows (`current_polygon_facets`, `voltage_polygon_facets`, the soft constraints), a faster `cpu_hz` or a larger `budget_fraction`",
            w.time_s * 1e3,
            w.iterations,
            w.cycles,
            w.budget_s * 1e3
        ),
    )
}
