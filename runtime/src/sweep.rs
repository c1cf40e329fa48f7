//! The fault sweep (`runtime sweep SPEC --out DIR`, documented in `docs/sweep.md`):
//! three-phase faults at every bus over a range of clearing times, with and without the
//! controller, giving each bus's critical clearing time (CCT), and the survival rate of one
//! fault over a grid of measurement delays × loss rates × seeds. Every run is a
//! [`crate::sim::simulate`] of a [`Scenario`] built here; runs are spread over all cores.
//!
//! **Survived** (see [`Criterion`]): the run completes with a finite state; at every sample
//! t_k every machine's angle relative to the centre of inertia (COI, weights H_i·S_i) stays
//! within `max_relative_angle_rad` (default π) of its value at the operating point (no pole
//! slip); and over the last `final_window_s` of the run (default 1 s) the COI speed
//! deviation |Σ w_i θ̇_i| stays within `final_coi_speed_rad_s` (default 2π rad/s, 1 Hz: the
//! model has no governors or load damping, so after a fault the grid's frequency can drift
//! while the machines stay in step; this bound separates a slow drift from machines that stay
//! together but run away, as they do after long faults without control).

use std::path::Path;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use generated::controller_f64 as shipped;
use generator::design::Design;
use generator::pipeline::Designed;

use crate::RuntimeError;
use crate::controllers::{self, GeneratedMpc, LoopController, OpenLoop};
use crate::scenario::{ControllerChoice, Fault, Initial, MeasurementSpec, Scenario};
use crate::sim::{Plant, simulate};

/// Most runs one sweep may ask for (CCT runs + survival runs), so that a spec's work is
/// bounded and predictable.
pub const MAX_RUNS: usize = 200_000;
/// Most entries of each list of the survival grid (`delays_s`, `loss_probabilities`) and
/// most seeds.
pub const MAX_GRID_ENTRIES: usize = 1000;

/// A sweep specification.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    /// Name used in the outputs.
    pub name: String,
    /// The grid.json, relative to the spec file's folder (or absolute).
    pub grid: String,
    /// Buses to fault (ids); default all buses of the grid, in file order.
    #[serde(default)]
    pub buses: Option<Vec<u32>>,
    /// Controllers whose CCT is searched (default `["mpc", "open_loop"]`).
    #[serde(default = "default_controllers")]
    pub controllers: Vec<ControllerChoice>,
    /// The fault: start and impedance.
    #[serde(default)]
    pub fault: FaultSpec,
    /// The clearing-time search.
    pub clearing: ClearingSpec,
    /// Simulated time of each run, s (default 10).
    #[serde(default = "ten")]
    pub duration_s: f64,
    /// Plant RK4 step, s (default 0.001); must divide T.
    #[serde(default = "one_ms")]
    pub plant_step_s: f64,
    /// Measurements of the CCT runs (default: no delay, no loss), as in a scenario.
    #[serde(default)]
    pub measurement: MeasurementSpec,
    /// The survival grid (optional).
    #[serde(default)]
    pub survival: Option<SurvivalSpec>,
    /// What "survived" means.
    #[serde(default)]
    pub criterion: Criterion,
    /// Overrides of the grid's `controller` section for the MPC's design, as in a scenario
    /// (e.g. `{"dc_power_balance": true}`); default none. With any override the MPC runs the
    /// generated code on constants designed in-process, not the checked-in controller.
    #[serde(default)]
    pub design: crate::scenario::DesignOverrides,
}

fn default_controllers() -> Vec<ControllerChoice> {
    vec![ControllerChoice::Mpc, ControllerChoice::OpenLoop]
}
fn ten() -> f64 {
    10.0
}
fn one_ms() -> f64 {
    0.001
}

/// The three-phase fault applied at each bus.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FaultSpec {
    /// Fault start, s (default 0.5).
    pub start_s: f64,
    /// Fault resistance, pu (default 0).
    pub r_pu: f64,
    /// Fault reactance, pu (default 0.001: near-bolted).
    pub x_pu: f64,
}

impl Default for FaultSpec {
    fn default() -> Self {
        FaultSpec {
            start_s: 0.5,
            r_pu: 0.0,
            x_pu: 0.001,
        }
    }
}

/// The clearing times searched: bisection on [min_s, max_s] to `resolution_s`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ClearingSpec {
    /// Shortest clearing time, s (> 0).
    pub min_s: f64,
    /// Longest clearing time, s (> `min_s`).
    pub max_s: f64,
    /// Bisection stops when the bracket [survived, lost] is at most this wide, s.
    pub resolution_s: f64,
}

/// The survival grid: one fault, every (delay, loss probability) pair, `seeds` seeds each.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SurvivalSpec {
    /// Faulted bus id.
    pub bus: u32,
    /// Clearing time, s.
    pub clearing_s: f64,
    /// Constant measurement delays, s.
    pub delays_s: Vec<f64>,
    /// Loss probabilities, in [0, 1].
    pub loss_probabilities: Vec<f64>,
    /// Random seeds per cell: 1 … `seeds` (default 5).
    #[serde(default = "five")]
    pub seeds: u64,
    /// Extra random delay per sample, uniform in [0, `delay_jitter_s`], s (default 0).
    #[serde(default)]
    pub delay_jitter_s: f64,
    /// Controllers of the grid (default `["mpc"]`; open loop does not depend on delay or
    /// loss: the summary gives its single run).
    #[serde(default = "mpc_only")]
    pub controllers: Vec<ControllerChoice>,
}

fn five() -> u64 {
    5
}
fn mpc_only() -> Vec<ControllerChoice> {
    vec![ControllerChoice::Mpc]
}

/// What "survived" means (module docs).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Criterion {
    /// Bound on |(θ_i − θ_COI) − (θ_i,ss − θ_COI,ss)| at every sample, rad (default π).
    pub max_relative_angle_rad: f64,
    /// Bound on the COI speed deviation over the last `final_window_s`, rad/s (default 2π,
    /// 1 Hz).
    pub final_coi_speed_rad_s: f64,
    /// The final window, s (default 1).
    pub final_window_s: f64,
}

impl Default for Criterion {
    fn default() -> Self {
        Criterion {
            max_relative_angle_rad: std::f64::consts::PI,
            final_coi_speed_rad_s: 2.0 * std::f64::consts::PI,
            final_window_s: 1.0,
        }
    }
}

fn spec_err(field: &str, value: impl std::fmt::Display, why: &str) -> RuntimeError {
    RuntimeError::Scenario(format!("sweep spec: `{field}` = {value}: {why}"))
}

fn finite_in(field: &str, v: f64, lo: f64, hi: f64) -> Result<(), RuntimeError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(spec_err(field, v, &format!("must be in [{lo}, {hi}]")))
    }
}

/// Name of a controller choice (as in scenario files).
pub fn controller_name(c: ControllerChoice) -> &'static str {
    match c {
        ControllerChoice::Mpc => "mpc",
        ControllerChoice::MpcIgnoringDelay => "mpc_ignoring_delay",
        ControllerChoice::OpenLoop => "open_loop",
        ControllerChoice::Clarabel => "clarabel",
    }
}

impl SweepSpec {
    /// Parse a spec (unknown keys are errors).
    pub fn from_json(text: &str, file: &str) -> Result<Self, RuntimeError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        serde_json::from_str(text).map_err(|e| RuntimeError::Scenario(format!("{file}: {e}")))
    }

    /// Bisection runs of one (bus, controller) at most: both ends, then halvings.
    pub fn runs_per_search(&self) -> usize {
        let c = &self.clearing;
        let halvings = ((c.max_s - c.min_s) / c.resolution_s)
            .log2()
            .ceil()
            .max(0.0);
        2 + halvings as usize
    }

    /// Check every field against the grid's design (names the field and value).
    pub fn validate(&self, design: &Design) -> Result<Vec<u32>, RuntimeError> {
        let grid = &design.grid;
        let ids: Vec<u32> = grid.buses.iter().map(|b| b.id).collect();
        let buses = match &self.buses {
            None => ids.clone(),
            Some(list) => {
                if list.is_empty() {
                    return Err(spec_err(
                        "buses",
                        "[]",
                        "give at least one bus, or omit the key",
                    ));
                }
                for (k, b) in list.iter().enumerate() {
                    if !ids.contains(b) {
                        return Err(spec_err(
                            &format!("buses[{k}]"),
                            b,
                            "no bus with this id in the grid",
                        ));
                    }
                }
                list.clone()
            }
        };
        if self.controllers.is_empty() {
            return Err(spec_err(
                "controllers",
                "[]",
                "give at least one controller",
            ));
        }
        let dt = design.discrete.dt_s;
        let h = self.plant_step_s;
        let substeps = (dt / h).round();
        if !(h.is_finite() && h > 0.0 && substeps >= 1.0 && (substeps * h - dt).abs() <= 1e-9) {
            return Err(spec_err(
                "plant_step_s",
                h,
                &format!("must be positive and divide T = {dt} s"),
            ));
        }
        finite_in("duration_s", self.duration_s, dt, 3600.0)?;
        let f = &self.fault;
        finite_in("fault.start_s", f.start_s, 0.0, self.duration_s)?;
        finite_in("fault.r_pu", f.r_pu, 0.0, 1e6)?;
        finite_in("fault.x_pu", f.x_pu, 0.0, 1e6)?;
        if f.r_pu == 0.0 && f.x_pu == 0.0 {
            return Err(spec_err(
                "fault.x_pu",
                0,
                "r_pu and x_pu are both 0 (an infinite admittance)",
            ));
        }
        let c = &self.clearing;
        finite_in("clearing.min_s", c.min_s, h, self.duration_s)?;
        finite_in(
            "clearing.max_s",
            c.max_s,
            c.min_s,
            self.duration_s - f.start_s,
        )?;
        if c.max_s <= c.min_s {
            return Err(spec_err(
                "clearing.max_s",
                c.max_s,
                "must exceed clearing.min_s",
            ));
        }
        finite_in(
            "clearing.resolution_s",
            c.resolution_s,
            h,
            c.max_s - c.min_s,
        )?;
        let m = &self.measurement;
        finite_in("measurement.delay_s", m.delay_s, 0.0, 60.0)?;
        finite_in("measurement.delay_jitter_s", m.delay_jitter_s, 0.0, 60.0)?;
        finite_in("measurement.loss_probability", m.loss_probability, 0.0, 1.0)?;
        finite_in(
            "criterion.max_relative_angle_rad",
            self.criterion.max_relative_angle_rad,
            1e-6,
            1e3,
        )?;
        finite_in(
            "criterion.final_coi_speed_rad_s",
            self.criterion.final_coi_speed_rad_s,
            0.0,
            1e6,
        )?;
        finite_in(
            "criterion.final_window_s",
            self.criterion.final_window_s,
            0.0,
            self.duration_s,
        )?;
        let mut runs = buses.len() * self.controllers.len() * self.runs_per_search();
        if let Some(s) = &self.survival {
            if !ids.contains(&s.bus) {
                return Err(spec_err(
                    "survival.bus",
                    s.bus,
                    "no bus with this id in the grid",
                ));
            }
            finite_in(
                "survival.clearing_s",
                s.clearing_s,
                h,
                self.duration_s - f.start_s,
            )?;
            finite_in("survival.delay_jitter_s", s.delay_jitter_s, 0.0, 60.0)?;
            for (name, list, hi) in [
                ("survival.delays_s", &s.delays_s, 60.0),
                ("survival.loss_probabilities", &s.loss_probabilities, 1.0),
            ] {
                if list.is_empty() || list.len() > MAX_GRID_ENTRIES {
                    return Err(spec_err(
                        name,
                        format!("{} entries", list.len()),
                        &format!("give 1 to {MAX_GRID_ENTRIES} entries"),
                    ));
                }
                for (k, v) in list.iter().enumerate() {
                    finite_in(&format!("{name}[{k}]"), *v, 0.0, hi)?;
                }
            }
            if s.seeds == 0 || s.seeds > MAX_GRID_ENTRIES as u64 {
                return Err(spec_err(
                    "survival.seeds",
                    s.seeds,
                    &format!("must be in [1, {MAX_GRID_ENTRIES}]"),
                ));
            }
            if s.controllers.is_empty() {
                return Err(spec_err(
                    "survival.controllers",
                    "[]",
                    "give at least one controller",
                ));
            }
            runs += s.controllers.len()
                * s.delays_s.len()
                * s.loss_probabilities.len()
                * s.seeds as usize;
        }
        if runs > MAX_RUNS {
            return Err(spec_err(
                "buses/clearing/survival",
                format!("{runs} runs"),
                &format!("a sweep may ask for at most {MAX_RUNS} runs"),
            ));
        }
        Ok(buses)
    }
}

/// Outcome of one run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Outcome {
    /// Whether the run survived (module docs).
    pub survived: bool,
    /// max over samples and machines of the relative-angle deviation from the COI, rad
    /// (infinite if the plant state became non-finite).
    pub max_relative_angle_rad: f64,
    /// max over the final window of the COI speed deviation |Σ w_i θ̇_i|, rad/s.
    pub final_coi_speed_rad_s: f64,
    /// Samples the controller rejected as `invalid` (non-finite or implausible).
    pub invalid_samples: usize,
}

impl Outcome {
    fn lost() -> Self {
        Outcome {
            survived: false,
            max_relative_angle_rad: f64::INFINITY,
            final_coi_speed_rad_s: f64::INFINITY,
            invalid_samples: 0,
        }
    }
}

/// Centre-of-inertia weights M_i ∝ H_i·S_i (normalised).
fn coi_weights(design: &Design) -> Vec<f64> {
    let w: Vec<f64> = design
        .grid
        .generators
        .iter()
        .map(|g| g.h_s * g.s_mva)
        .collect();
    let total: f64 = w.iter().sum();
    w.iter().map(|v| v / total).collect()
}

/// Angles relative to the COI, θ_i − Σ w_j θ_j, of a state x = (θ, θ̇) (rad).
fn relative_angles(x: &[f64], w: &[f64]) -> Vec<f64> {
    let th = &x[..w.len()];
    let coi: f64 = th.iter().zip(w).map(|(a, b)| a * b).sum();
    th.iter().map(|v| v - coi).collect()
}

/// Judge a finished run (module docs).
pub fn judge(design: &Design, trace: &crate::sim::Trace, criterion: &Criterion) -> Outcome {
    let w = coi_weights(design);
    let ng = w.len();
    let rel_ss = relative_angles(&trace.x_ss, &w);
    let states: Vec<&Vec<f64>> = trace
        .rows
        .iter()
        .map(|r| &r.x)
        .chain(std::iter::once(&trace.x_final))
        .collect();
    let mut worst: f64 = 0.0;
    for x in &states {
        for (a, b) in relative_angles(x, &w).iter().zip(&rel_ss) {
            let d = (a - b).abs();
            worst = if d.is_finite() {
                worst.max(d)
            } else {
                f64::INFINITY
            };
        }
    }
    let t_end = trace.rows.last().map_or(0.0, |r| r.t_s);
    let mut final_speed: f64 = 0.0;
    let window = trace
        .rows
        .iter()
        .filter(|r| r.t_s >= t_end - criterion.final_window_s - 1e-9)
        .map(|r| &r.x)
        .chain(std::iter::once(&trace.x_final));
    for x in window {
        let coi: f64 = x[ng..2 * ng].iter().zip(&w).map(|(v, wi)| v * wi).sum();
        final_speed = if coi.is_finite() {
            final_speed.max(coi.abs())
        } else {
            f64::INFINITY
        };
    }
    Outcome {
        survived: worst <= criterion.max_relative_angle_rad
            && final_speed <= criterion.final_coi_speed_rad_s,
        max_relative_angle_rad: worst,
        final_coi_speed_rad_s: final_speed,
        invalid_samples: trace.rows.iter().filter(|r| r.sample == "invalid").count(),
    }
}

/// Makes a fresh controller for each run.
type Factory = crate::sizes::Factory;

/// The generated MPC for a design: the checked-in controller for the shipped grid, else the
/// same generated code on the design's constants (as the emitter prints them), at any size
/// of [`crate::sizes::GRID_SIZES`].
fn mpc_factory(
    grid_text: &str,
    overridden: bool,
    designed: &Designed,
) -> Result<Factory, RuntimeError> {
    if !overridden && generator::emit::fnv1a64(grid_text.as_bytes()) == shipped::SOURCE_FNV1A64 {
        return Ok(Box::new(|ignore| Box::new(GeneratedMpc::shipped(ignore))));
    }
    crate::sizes::factory(designed)
}

/// Everything the runs share.
struct Context<'a> {
    spec: &'a SweepSpec,
    design: &'a Design,
    mpc: Option<Factory>,
}

impl Context<'_> {
    fn controller(
        &self,
        choice: ControllerChoice,
    ) -> Result<Box<dyn LoopController>, RuntimeError> {
        let d = self.design;
        Ok(match choice {
            ControllerChoice::Mpc | ControllerChoice::MpcIgnoringDelay => {
                let f = self
                    .mpc
                    .as_ref()
                    .ok_or_else(|| RuntimeError::Dimensions("no generated MPC".into()))?;
                f(choice == ControllerChoice::MpcIgnoringDelay)
            }
            ControllerChoice::OpenLoop => Box::new(OpenLoop {
                u_ss: d.op.u_ss.iter().copied().collect(),
            }),
            ControllerChoice::Clarabel => Box::new(controllers::ClarabelMpc::new(d)),
        })
    }

    /// One run: a fault at `bus` cleared after `clearing_s`.
    fn run(
        &self,
        bus: u32,
        clearing_s: f64,
        choice: ControllerChoice,
        measurement: &MeasurementSpec,
    ) -> Result<Outcome, RuntimeError> {
        let f = &self.spec.fault;
        let scenario = Scenario {
            name: format!(
                "{}_bus{bus}_{}_{clearing_s}",
                self.spec.name,
                controller_name(choice)
            ),
            duration_s: self.spec.duration_s,
            initial: Initial::default(),
            controller: choice,
            design: Default::default(),
            measurement: measurement.clone(),
            faults: vec![Fault::BusFault {
                bus,
                start_s: f.start_s,
                duration_s: clearing_s,
                r_pu: f.r_pu,
                x_pu: f.x_pu,
            }],
            plant_step_s: self.spec.plant_step_s,
            pmu: None,
        };
        let mut ctrl = self.controller(choice)?;
        match simulate(self.design, &scenario, ctrl.as_mut()) {
            Ok(trace) => Ok(judge(self.design, &trace, &self.spec.criterion)),
            // Every faulted network was built once before the sweep, so a plant error here
            // is the state becoming non-finite: the grid is lost.
            Err(RuntimeError::Plant(_)) => Ok(Outcome::lost()),
            Err(e) => Err(e),
        }
    }
}

/// How a CCT search ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CctStatus {
    /// Survived at `survived_s`, lost at `lost_s`, at most the resolution apart.
    Bracketed,
    /// Lost already at the shortest clearing time: CCT < `clearing.min_s`.
    LostAtMin,
    /// Survived even at the longest clearing time: CCT ≥ `clearing.max_s`.
    SurvivedAtMax,
}

/// The CCT of one bus with one controller.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CctResult {
    /// Faulted bus id.
    pub bus: u32,
    /// Controller name.
    pub controller: &'static str,
    /// How the search ended.
    pub status: CctStatus,
    /// Longest clearing time that survived (the CCT, to the resolution), s; `None` if
    /// none did.
    pub survived_s: Option<f64>,
    /// Shortest clearing time that was lost, s; `None` if none was.
    pub lost_s: Option<f64>,
    /// Runs spent.
    pub runs: usize,
    /// The run at `lost_s` (why it was lost), if any.
    pub lost_outcome: Option<Outcome>,
}

impl CctResult {
    /// Which part of the criterion the run at `lost_s` broke: `angle` (synchronism),
    /// `frequency`, `both`, or "" if none was lost.
    pub fn lost_by(&self, c: &Criterion) -> &'static str {
        match self.lost_outcome {
            None => "",
            Some(o) => match (
                o.max_relative_angle_rad > c.max_relative_angle_rad,
                o.final_coi_speed_rad_s > c.final_coi_speed_rad_s,
            ) {
                (true, true) => "both",
                (true, false) => "angle",
                (false, true) => "frequency",
                (false, false) => "",
            },
        }
    }
}

/// One cell of the survival grid.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SurvivalCell {
    /// Controller name.
    pub controller: &'static str,
    /// Constant delay, s.
    pub delay_s: f64,
    /// Loss probability.
    pub loss_probability: f64,
    /// Runs (seeds).
    pub runs: usize,
    /// Runs that survived.
    pub survived: usize,
}

/// A sweep's results.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SweepResult {
    /// Spec name.
    pub name: String,
    /// Grid name.
    pub grid_name: String,
    /// The criterion used.
    pub criterion: Criterion,
    /// Per bus and controller.
    pub cct: Vec<CctResult>,
    /// The survival grid (empty if none).
    pub survival: Vec<SurvivalCell>,
    /// Open loop at the survival grid's fault (one run; `None` if no grid).
    pub survival_open_loop: Option<Outcome>,
    /// Runs done.
    pub runs: usize,
}

/// Round a clearing time to whole plant steps.
fn to_steps(t: f64, h: f64) -> f64 {
    (t / h).round() * h
}

/// Bisection of the clearing time for one bus and controller (assumes that a longer fault
/// is never easier to survive).
fn search_cct(
    ctx: &Context,
    bus: u32,
    choice: ControllerChoice,
    progress: &(dyn Fn() + Sync),
) -> Result<CctResult, RuntimeError> {
    let c = &ctx.spec.clearing;
    let h = ctx.spec.plant_step_s;
    let mut runs = 0;
    let mut lost_outcome: Option<(f64, Outcome)> = None;
    let mut at = |t: f64| -> Result<bool, RuntimeError> {
        runs += 1;
        let r = ctx.run(bus, t, choice, &ctx.spec.measurement);
        progress();
        let o = r?;
        if !o.survived && lost_outcome.is_none_or(|(lt, _)| t < lt) {
            lost_outcome = Some((t, o));
        }
        Ok(o.survived)
    };
    let (lo, hi) = (to_steps(c.min_s, h), to_steps(c.max_s, h));
    let (status, survived_s, lost_s) = if !at(lo)? {
        (CctStatus::LostAtMin, None, Some(lo))
    } else if at(hi)? {
        (CctStatus::SurvivedAtMax, Some(hi), None)
    } else {
        let (mut lo, mut hi) = (lo, hi);
        while hi - lo > c.resolution_s + 1e-12 {
            let mid = to_steps(0.5 * (lo + hi), h);
            if mid <= lo || mid >= hi {
                break;
            }
            if at(mid)? {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        (CctStatus::Bracketed, Some(lo), Some(hi))
    };
    Ok(CctResult {
        bus,
        controller: controller_name(choice),
        status,
        survived_s,
        lost_s,
        runs,
        lost_outcome: lost_outcome.map(|(_, o)| o),
    })
}

/// Run a sweep on a designed grid. `progress` is called after every run; the number of
/// runs is at most [`planned_runs`].
pub fn run(
    spec: &SweepSpec,
    grid_text: &str,
    designed: &Designed,
    progress: &(dyn Fn() + Sync),
) -> Result<SweepResult, RuntimeError> {
    let design = &designed.design;
    let buses = spec.validate(design)?;
    // Build every faulted network once: a bad bus is an error here, not a lost run.
    let mut all_buses = buses.clone();
    if let Some(s) = &spec.survival {
        all_buses.push(s.bus);
    }
    for &bus in &all_buses {
        let faults = [Fault::BusFault {
            bus,
            start_s: 0.0,
            duration_s: 1.0,
            r_pu: spec.fault.r_pu,
            x_pu: spec.fault.x_pu,
        }];
        Plant::new(design, &faults).model_at(0.0)?;
    }
    let needs_mpc = spec
        .controllers
        .iter()
        .chain(spec.survival.iter().flat_map(|s| s.controllers.iter()))
        .any(|c| {
            matches!(
                c,
                ControllerChoice::Mpc | ControllerChoice::MpcIgnoringDelay
            )
        });
    let ctx = Context {
        spec,
        design,
        mpc: if needs_mpc {
            Some(mpc_factory(
                grid_text,
                spec.design != crate::scenario::DesignOverrides::default(),
                designed,
            )?)
        } else {
            None
        },
    };
    let jobs: Vec<(u32, ControllerChoice)> = buses
        .iter()
        .flat_map(|&b| spec.controllers.iter().map(move |&c| (b, c)))
        .collect();
    let cct: Vec<CctResult> = jobs
        .par_iter()
        .map(|&(bus, choice)| search_cct(&ctx, bus, choice, progress))
        .collect::<Result<_, _>>()?;
    let mut runs: usize = cct.iter().map(|r| r.runs).sum();
    let mut survival = Vec::new();
    let mut survival_open_loop = None;
    if let Some(s) = &spec.survival {
        let mut cells = Vec::new();
        for &c in &s.controllers {
            for &delay in &s.delays_s {
                for &loss in &s.loss_probabilities {
                    for seed in 1..=s.seeds {
                        cells.push((c, delay, loss, seed));
                    }
                }
            }
        }
        let outcomes: Vec<bool> = cells
            .par_iter()
            .map(|&(c, delay, loss, seed)| {
                let m = MeasurementSpec {
                    delay_s: delay,
                    delay_jitter_s: s.delay_jitter_s,
                    loss_probability: loss,
                    seed,
                    ..MeasurementSpec::default()
                };
                let r = ctx.run(s.bus, s.clearing_s, c, &m);
                progress();
                r.map(|o| o.survived)
            })
            .collect::<Result<_, _>>()?;
        runs += cells.len();
        for (chunk, cell) in outcomes
            .chunks(s.seeds as usize)
            .zip(cells.chunks(s.seeds as usize))
        {
            if let Some(&(c, delay, loss, _)) = cell.first() {
                survival.push(SurvivalCell {
                    controller: controller_name(c),
                    delay_s: delay,
                    loss_probability: loss,
                    runs: chunk.len(),
                    survived: chunk.iter().filter(|&&v| v).count(),
                });
            }
        }
        survival_open_loop = Some(ctx.run(
            s.bus,
            s.clearing_s,
            ControllerChoice::OpenLoop,
            &MeasurementSpec::default(),
        )?);
        runs += 1;
    }
    Ok(SweepResult {
        name: spec.name.clone(),
        grid_name: design.grid.name.clone(),
        criterion: spec.criterion.clone(),
        cct,
        survival,
        survival_open_loop,
        runs,
    })
}

/// Most runs [`run`] does for a spec whose buses are `n_buses` (for a progress bar).
pub fn planned_runs(spec: &SweepSpec, n_buses: usize) -> usize {
    let cct = n_buses * spec.controllers.len() * spec.runs_per_search();
    let grid = spec.survival.as_ref().map_or(0, |s| {
        s.controllers.len() * s.delays_s.len() * s.loss_probabilities.len() * s.seeds as usize + 1
    });
    cct + grid
}

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| format!("{x:.4}"))
}

/// `cct.csv`: one row per bus and controller.
pub fn cct_csv(r: &SweepResult) -> String {
    let mut s =
        String::from("bus,controller,status,cct_s,lost_s,lost_by,lost_invalid_samples,runs\n");
    for c in &r.cct {
        let status = match c.status {
            CctStatus::Bracketed => "bracketed",
            CctStatus::LostAtMin => "lost_at_min",
            CctStatus::SurvivedAtMax => "survived_at_max",
        };
        s += &format!(
            "{},{},{},{},{},{},{},{}\n",
            c.bus,
            c.controller,
            status,
            opt(c.survived_s),
            opt(c.lost_s),
            c.lost_by(&r.criterion),
            c.lost_outcome
                .map_or(String::new(), |o| o.invalid_samples.to_string()),
            c.runs
        );
    }
    s
}

/// `survival.csv`: one row per controller, delay and loss probability.
pub fn survival_csv(r: &SweepResult) -> String {
    let mut s = String::from("controller,delay_s,loss_probability,runs,survived,survival_rate\n");
    for c in &r.survival {
        s += &format!(
            "{},{},{},{},{},{:.4}\n",
            c.controller,
            c.delay_s,
            c.loss_probability,
            c.runs,
            c.survived,
            c.survived as f64 / c.runs.max(1) as f64
        );
    }
    s
}

/// `summary.md`: the CCT table and the survival grid.
pub fn summary(spec: &SweepSpec, r: &SweepResult) -> String {
    let mut s = format!("# Fault sweep `{}`\n\nGrid: {}\n\n", r.name, r.grid_name);
    s += &format!(
        "Three-phase fault (r = {} pu, x = {} pu) at each bus from t = {} s, cleared after t_c; runs of {} s, plant step {} ms; CCT by bisection on [{}, {}] s to {} s. Survived: finite state, every machine's angle relative to the centre of inertia within {:.4} rad of its operating-point value at every sample, and the centre of inertia's speed deviation within {:.4} rad/s over the last {} s. {} runs.\n\n",
        spec.fault.r_pu,
        spec.fault.x_pu,
        spec.fault.start_s,
        spec.duration_s,
        spec.plant_step_s * 1e3,
        spec.clearing.min_s,
        spec.clearing.max_s,
        spec.clearing.resolution_s,
        r.criterion.max_relative_angle_rad,
        r.criterion.final_coi_speed_rad_s,
        r.criterion.final_window_s,
        r.runs
    );
    let names: Vec<&'static str> = spec
        .controllers
        .iter()
        .map(|&c| controller_name(c))
        .collect();
    s += "| bus |";
    for n in &names {
        s += &format!(" CCT {n}, s |");
    }
    s += "\n|---|";
    for _ in &names {
        s += "---:|";
    }
    s += "\n";
    let mut buses: Vec<u32> = Vec::new();
    for c in &r.cct {
        if !buses.contains(&c.bus) {
            buses.push(c.bus);
        }
    }
    for b in &buses {
        s += &format!("| {b} |");
        for n in &names {
            let cell = r
                .cct
                .iter()
                .find(|c| c.bus == *b && c.controller == *n)
                .map_or(String::from("—"), |c| cct_cell(c, &r.criterion));
            s += &format!(" {cell} |");
        }
        s += "\n";
    }
    s += "\n(`< a`: lost already at the shortest clearing time a; `≥ b`: survived the longest, b; otherwise the longest clearing time that survived, the next lost one being at most the resolution longer. In parentheses, what the shortest lost run broke: `angle` (synchronism), `frequency` (the COI speed bound at the end) or `both`.)\n";
    if let Some(sv) = &spec.survival {
        s += &format!(
            "\n## Survival under delay and loss\n\nFault at bus {}, cleared after {} s; constant delay × independent loss probability, seeds 1–{} per cell{}.\n",
            sv.bus,
            sv.clearing_s,
            sv.seeds,
            if sv.delay_jitter_s > 0.0 {
                format!(", plus a jitter uniform in [0, {}] s", sv.delay_jitter_s)
            } else {
                String::new()
            }
        );
        if let Some(o) = &r.survival_open_loop {
            s += &format!(
                "Open loop at this fault: {} (max relative angle deviation {:.3} rad, final COI speed deviation {:.3} rad/s).\n",
                if o.survived { "survived" } else { "lost" },
                o.max_relative_angle_rad,
                o.final_coi_speed_rad_s
            );
        }
        for &c in &sv.controllers {
            let n = controller_name(c);
            s += &format!("\n{n}: survival rate\n\n| delay, ms \\ loss |");
            for p in &sv.loss_probabilities {
                s += &format!(" {p} |");
            }
            s += "\n|---|";
            for _ in &sv.loss_probabilities {
                s += "---:|";
            }
            s += "\n";
            for d in &sv.delays_s {
                s += &format!("| {} |", d * 1e3);
                for p in &sv.loss_probabilities {
                    let cell = r
                        .survival
                        .iter()
                        .find(|x| x.controller == n && x.delay_s == *d && x.loss_probability == *p)
                        .map_or(String::from("—"), |x| {
                            format!("{}/{}", x.survived, x.runs)
                        });
                    s += &format!(" {cell} |");
                }
                s += "\n";
            }
        }
    }
    s
}

fn cct_cell(c: &CctResult, criterion: &Criterion) -> String {
    let by = match c.lost_by(criterion) {
        "" => String::new(),
        why => format!(" ({why})"),
    };
    match c.status {
        CctStatus::LostAtMin => format!("< {}{by}", opt(c.lost_s)),
        CctStatus::SurvivedAtMax => format!("≥ {}", opt(c.survived_s)),
        CctStatus::Bracketed => format!("{}{by}", opt(c.survived_s)),
    }
}

/// Write `cct.csv`, `survival.csv`, `summary.md`, `sweep.json`, `cct.png` and (with a
/// survival grid) `survival_<controller>.png` into `out`.
pub fn write(spec: &SweepSpec, r: &SweepResult, out: &Path) -> Result<Vec<String>, RuntimeError> {
    std::fs::create_dir_all(out)?;
    let mut written = Vec::new();
    let mut put = |name: &str, text: String| -> Result<(), RuntimeError> {
        std::fs::write(out.join(name), text)?;
        written.push(name.to_string());
        Ok(())
    };
    put("cct.csv", cct_csv(r))?;
    put("summary.md", summary(spec, r))?;
    put(
        "sweep.json",
        serde_json::to_string_pretty(r).map_err(|e| RuntimeError::Plot(e.to_string()))? + "\n",
    )?;
    if !r.survival.is_empty() {
        put("survival.csv", survival_csv(r))?;
    }
    crate::heatmap::cct(r, &out.join("cct.png"))?;
    written.push("cct.png".into());
    if let Some(sv) = &spec.survival {
        for &c in &sv.controllers {
            let name = format!("survival_{}.png", controller_name(c));
            crate::heatmap::survival(r, sv, controller_name(c), &out.join(&name))?;
            written.push(name);
        }
    }
    Ok(written)
}
