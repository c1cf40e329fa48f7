//! Scenario files: what to simulate (documented key by key in `docs/scenarios.md`).

use serde::Deserialize;

/// A closed-loop scenario.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name used in outputs.
    pub name: String,
    /// Simulated time, s (default 10).
    #[serde(default = "ten")]
    pub duration_s: f64,
    /// Initial perturbation of the state from x_ss.
    #[serde(default)]
    pub initial: Initial,
    /// Which controller runs the converters.
    #[serde(default)]
    pub controller: ControllerChoice,
    /// Overrides of the grid's controller section (give a different design, e.g. δ_max).
    #[serde(default)]
    pub design: DesignOverrides,
    /// Wide-area measurements: delay, loss, disturbance.
    #[serde(default)]
    pub measurement: MeasurementSpec,
    /// Faults applied to the plant (the controller's model stays as generated).
    #[serde(default)]
    pub faults: Vec<Fault>,
    /// Plant integration step, s (default 0.001; RK4; must divide T).
    #[serde(default = "one_ms")]
    pub plant_step_s: f64,
    /// PMUs and the generated estimator between the plant and the controller (replaces
    /// the ideal `measurement` when present; see [`crate::pmu`]).
    #[serde(default)]
    pub pmu: Option<crate::pmu::PmuSpec>,
}

fn ten() -> f64 {
    10.0
}
fn one_ms() -> f64 {
    0.001
}

/// Initial state x(0) = x_ss + perturbation.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Initial {
    /// Angle offsets, rad, one per machine (missing entries are 0).
    pub theta_offset_rad: Vec<f64>,
    /// Speed offsets, rad/s, one per machine (missing entries are 0).
    pub speed_offset_rad_s: Vec<f64>,
}

/// The controller in the loop.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ControllerChoice {
    /// The generated MPC, told each sample's age.
    #[default]
    Mpc,
    /// The generated MPC, told every sample is fresh (age 0): no delay compensation.
    MpcIgnoringDelay,
    /// Constant injections u_ss (open loop).
    OpenLoop,
    /// The online MPC on clarabel (independent reference), with the same delay compensation.
    Clarabel,
}

/// Overrides of the grid's `controller` section for this scenario.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct DesignOverrides {
    /// δ_max of the angle bound (36), rad.
    pub angle_max_rad: Option<f64>,
    /// Control-signal delay, samples.
    pub control_delay_samples: Option<usize>,
    /// (9) in the QP (`controller.constraints.dc_power_balance`).
    pub dc_power_balance: Option<bool>,
}

/// Measurement delay, loss and disturbance.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct MeasurementSpec {
    /// Constant delay τ, s (default 0).
    pub delay_s: f64,
    /// Extra random delay, uniform in [0, `delay_jitter_s`], s (default 0).
    pub delay_jitter_s: f64,
    /// Probability that a sample is lost, independently (default 0).
    pub loss_probability: f64,
    /// Bursts of lost samples: `[start_s, count]` pairs.
    pub loss_bursts: Vec<(f64, usize)>,
    /// Constant disturbance d_i on the measured angles (8), rad (default none).
    pub angle_disturbance_rad: Vec<f64>,
    /// Seed of the random delay and loss (default 1).
    pub seed: u64,
}

impl Default for MeasurementSpec {
    fn default() -> Self {
        MeasurementSpec {
            delay_s: 0.0,
            delay_jitter_s: 0.0,
            loss_probability: 0.0,
            loss_bursts: Vec::new(),
            angle_disturbance_rad: Vec::new(),
            seed: 1,
        }
    }
}

/// A disturbance of the plant.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Fault {
    /// A three-phase fault at a bus: a shunt of `r_pu + j x_pu` (system base) from
    /// `start_s` for `duration_s`.
    BusFault {
        /// Bus id.
        bus: u32,
        /// Start, s.
        start_s: f64,
        /// Duration, s.
        duration_s: f64,
        /// Fault resistance, pu (default 0).
        #[serde(default)]
        r_pu: f64,
        /// Fault reactance, pu (default 0.001: a near-bolted fault).
        #[serde(default = "fault_x")]
        x_pu: f64,
    },
    /// Trip (open) all circuits of a line at `at_s`, for good.
    LineTrip {
        /// Index into `grid.lines`.
        line: usize,
        /// Time, s.
        at_s: f64,
    },
}

fn fault_x() -> f64 {
    0.001
}
