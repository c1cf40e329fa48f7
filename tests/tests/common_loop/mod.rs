//! Shared helpers of the closed-loop and plant tests: the shipped grid, designs computed
//! once per test binary (a design costs ~1–3 s), the controllers of
//! `runtime::run_scenario` built on those designs, and trace figures.

#![allow(dead_code)]

use std::sync::OnceLock;

use generator::pipeline::Designed;
use runtime::controllers::StepOut;
use runtime::controllers::{ClarabelMpc, GeneratedMpc, LoopController, OpenLoop};
use runtime::metrics::{self, Metrics};
use runtime::scenario::{ControllerChoice, Scenario};
use runtime::sim::{self, Measurement, Trace};

/// The shipped `grid.json` text.
pub const GRID: &str = include_str!("../../../grid.json");

/// The input box (35) of the shipped grid, pu per component (Re I_h, Im I_h).
pub const BOX_PU: f64 = 2.9;

/// Rounding allowed on the box: the command is clipped to ±2.9 exactly and the plant's
/// DC saturation only scales it down, so nothing but the last bit may differ.
pub const BOX_ROUNDING_PU: f64 = 1e-12;

/// A design and whether it differs from the shipped grid's.
pub struct Variant {
    /// The pipeline's output.
    pub designed: Designed,
    /// `true` if grid.json was overridden (then the generated code runs on in-process data).
    pub overridden: bool,
}

static DESIGNS: [OnceLock<Variant>; 3] = [OnceLock::new(), OnceLock::new(), OnceLock::new()];

/// The design for δ_max (`None`: the shipped grid's, δ_max = 1 rad). Designs are computed
/// once per test binary; tests running in parallel wait only for the design they need.
pub fn design(angle_max_rad: Option<f64>) -> &'static Variant {
    let (slot, overrides) = match angle_max_rad {
        None | Some(1.0) => (0, None),
        Some(0.2) => (1, Some(0.2)),
        Some(0.1) => (2, Some(0.1)),
        Some(a) => panic!("no cached design for δ_max = {a}"),
    };
    DESIGNS[slot].get_or_init(|| {
        let o = runtime::scenario::DesignOverrides {
            angle_max_rad: overrides,
            control_delay_samples: None,
            dc_power_balance: None,
        };
        let (designed, overridden) = runtime::design_for(GRID, &o).expect("design");
        if slot == 0 {
            assert_eq!(
                designed.design.grid.controller.constraints.angle_max_rad,
                Some(1.0),
                "the shipped grid's δ_max is 1 rad"
            );
        }
        Variant {
            designed,
            overridden,
        }
    })
}

/// The controller `runtime::run_scenario` would build for `choice` on this design.
pub fn controller(v: &Variant, choice: ControllerChoice) -> Box<dyn LoopController> {
    let d = &v.designed.design;
    match choice {
        ControllerChoice::Mpc | ControllerChoice::MpcIgnoringDelay => {
            let ignore = choice == ControllerChoice::MpcIgnoringDelay;
            let shipped = generator::emit::fnv1a64(GRID.as_bytes())
                == generated::controller_f64::SOURCE_FNV1A64;
            if v.overridden || !shipped {
                Box::new(GeneratedMpc::from_design(&v.designed, ignore).expect("data"))
            } else {
                Box::new(GeneratedMpc::shipped(ignore))
            }
        }
        ControllerChoice::OpenLoop => Box::new(OpenLoop {
            u_ss: d.op.u_ss.iter().copied().collect(),
        }),
        ControllerChoice::Clarabel => Box::new(ClarabelMpc::new(d)),
    }
}

/// A scenario of the paper's study (`runtime::paper::scenarios`) by name.
pub fn paper(name: &str) -> Scenario {
    runtime::paper::scenarios()
        .into_iter()
        .find(|s| s.name == name)
        .unwrap_or_else(|| panic!("no paper scenario {name}"))
}

/// Simulate a scenario with its own controller choice on the cached design of its δ_max,
/// and check what must hold in every run: the applied input and the command stay in the
/// box at every sample, and every state is finite.
pub fn run(s: &Scenario) -> (Trace, Metrics) {
    let mut c = controller(variant(s), s.controller);
    run_with(s, c.as_mut())
}

/// The cached design a scenario asks for.
pub fn variant(s: &Scenario) -> &'static Variant {
    assert_eq!(
        s.design.control_delay_samples, None,
        "only δ_max designs are cached"
    );
    design(s.design.angle_max_rad)
}

/// As [`run`], with a given controller (e.g. a [`Recorder`] around one).
pub fn run_with(s: &Scenario, c: &mut dyn LoopController) -> (Trace, Metrics) {
    let v = variant(s);
    let trace =
        sim::simulate(&v.designed.design, s, c).unwrap_or_else(|e| panic!("{}: {e}", s.name));
    check_box(&trace);
    let m = metrics::metrics(&trace);
    assert_eq!(m.input_box_violation_pu, 0.0, "{}: box violated", s.name);
    (trace, m)
}

/// |u| ≤ 2.9 pu for the applied input and the command, every component, every sample.
pub fn check_box(trace: &Trace) {
    assert_eq!(trace.current_box_pu, Some(BOX_PU));
    for r in &trace.rows {
        assert!(r.x.iter().all(|v| v.is_finite()), "{}: state", trace.name);
        for (k, (u, c)) in r.u.iter().zip(r.command.iter()).enumerate() {
            assert!(
                u.abs() <= BOX_PU + BOX_ROUNDING_PU && c.abs() <= BOX_PU + BOX_ROUNDING_PU,
                "{} t = {} s: input {k}: applied {u}, command {c} outside ±{BOX_PU} pu",
                trace.name,
                r.t_s
            );
        }
    }
}

/// ‖x − x_ss‖₂ of a state (rad and rad/s mixed, as `metrics::Metrics::final_state_error`).
pub fn error(x: &[f64], x_ss: &[f64]) -> f64 {
    x.iter()
        .zip(x_ss.iter())
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt()
}

/// ‖x(t) − x_ss‖₂ at the first sample at or after t.
pub fn error_at(trace: &Trace, t: f64) -> f64 {
    let r = trace
        .rows
        .iter()
        .find(|r| r.t_s + 1e-9 >= t)
        .expect("a sample at t");
    error(&r.x, &trace.x_ss)
}

/// ‖x(t_end) − x_ss‖₂.
pub fn final_error(trace: &Trace) -> f64 {
    error(&trace.x_final, &trace.x_ss)
}

/// Σ_k ‖x_k − x_ss‖² T (an integrated squared error, rad²·s with rad/s mixed in).
pub fn cost(trace: &Trace) -> f64 {
    let dt = trace.rows.get(1).map(|r| r.t_s).unwrap_or(0.02);
    trace
        .rows
        .iter()
        .map(|r| error(&r.x, &trace.x_ss).powi(2) * dt)
        .sum()
}

/// max_k max_i |θ_i − θ_ss,i| from sample `from` on, rad.
pub fn max_angle_deviation(trace: &Trace, from: usize) -> f64 {
    let ng = trace.x_ss.len() / 2;
    trace
        .rows
        .iter()
        .skip(from)
        .flat_map(|r| (0..ng).map(move |i| (r.x[i] - trace.x_ss[i]).abs()))
        .fold(0.0, f64::max)
}

/// How many samples carry this controller status.
pub fn count_status(trace: &Trace, status: &str) -> usize {
    trace.rows.iter().filter(|r| r.status == status).count()
}

/// How many samples carry this sample status.
pub fn count_sample(trace: &Trace, sample: &str) -> usize {
    trace.rows.iter().filter(|r| r.sample == sample).count()
}

/// A controller wrapper that records what the loop delivered (age, arrival) per sample.
pub struct Recorder {
    /// The wrapped controller.
    pub inner: Box<dyn LoopController>,
    /// τ_k per sample, s.
    pub ages_s: Vec<f64>,
    /// Whether the sample arrived.
    pub arrived: Vec<bool>,
}

impl Recorder {
    /// Wrap a controller.
    pub fn new(inner: Box<dyn LoopController>) -> Self {
        Recorder {
            inner,
            ages_s: Vec::new(),
            arrived: Vec::new(),
        }
    }
}

impl LoopController for Recorder {
    fn step(&mut self, m: &Measurement) -> StepOut {
        self.ages_s.push(m.age_s);
        self.arrived.push(m.arrived);
        self.inner.step(m)
    }
}
