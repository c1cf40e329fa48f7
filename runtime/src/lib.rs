//! The runtime: the generated controller in closed loop against the nonlinear grid.
//!
//! The plant is the generator's own model ([`generator::model::PlantModel`], eqs. (2)–(7)),
//! integrated with RK4 at 1 ms; converters are current sources with the DC-current
//! limit (12) as a saturation, and each link has its DC circuit ([`dc`]: the DC voltage as
//! a state, the DC-voltage station's loop, the protection); faults re-solve the network, while the controller's model
//! stays as generated. Measurements arrive every T, delayed by a known τ_k (8), possibly
//! lost or disturbed.

pub mod controllers;
pub mod data;
pub mod dc;
pub mod delay_curve;
pub mod heatmap;
pub mod metrics;
pub mod paper;
pub mod paper_pmu;
pub mod plot;
pub mod pmu;
pub mod scenario;
pub mod sim;
pub mod sizes;
pub mod sweep;

use thiserror::Error;

/// Runtime errors (bad scenarios, plant failures).
#[derive(Debug, Error)]
pub enum RuntimeError {
    /// The scenario file is invalid.
    #[error("scenario: {0}")]
    Scenario(String),
    /// The plant could not be built or integrated.
    #[error("plant: {0}")]
    Plant(String),
    /// The design does not match the generated controller's dimensions.
    #[error("dimensions: {0}")]
    Dimensions(String),
    /// The generator failed.
    #[error(transparent)]
    Generator(#[from] generator::GenError),
    /// A figure could not be drawn.
    #[error("plot: {0}")]
    Plot(String),
    /// File output failed.
    #[error("io: {0}")]
    Io(#[from] std::io::Error),
}

/// Build the controller a scenario asks for, with the design it asks for.
pub fn run_scenario(
    grid_text: &str,
    scenario: &scenario::Scenario,
) -> Result<(sim::Trace, metrics::Metrics), RuntimeError> {
    let (designed, overridden) = design_for(grid_text, &scenario.design)?;
    run_designed(grid_text, &designed, overridden, scenario)
}

/// [`run_scenario`] on a design already made by [`design_for`] from `grid_text` (`overridden`
/// as it returned): for many runs of one design.
pub fn run_designed(
    grid_text: &str,
    designed: &generator::pipeline::Designed,
    overridden: bool,
    scenario: &scenario::Scenario,
) -> Result<(sim::Trace, metrics::Metrics), RuntimeError> {
    run_designed_pmu(grid_text, designed, overridden, scenario).map(|(t, m, _)| (t, m))
}

/// [`run_designed`], with the PMU chain's statistics when the scenario has a `pmu` section.
pub fn run_designed_pmu(
    grid_text: &str,
    designed: &generator::pipeline::Designed,
    overridden: bool,
    scenario: &scenario::Scenario,
) -> Result<(sim::Trace, metrics::Metrics, Option<pmu::PmuStats>), RuntimeError> {
    let d = &designed.design;
    let mut ctrl: Box<dyn controllers::LoopController> = match scenario.controller {
        scenario::ControllerChoice::Mpc | scenario::ControllerChoice::MpcIgnoringDelay => {
            let ignore = scenario.controller == scenario::ControllerChoice::MpcIgnoringDelay;
            let shipped = generator::emit::fnv1a64(grid_text.as_bytes())
                == generated::controller_f64::SOURCE_FNV1A64;
            if overridden || !shipped {
                Box::new(controllers::GeneratedMpc::from_design(designed, ignore)?)
            } else {
                Box::new(controllers::GeneratedMpc::shipped(ignore))
            }
        }
        scenario::ControllerChoice::OpenLoop => Box::new(controllers::OpenLoop {
            u_ss: d.op.u_ss.iter().copied().collect(),
        }),
        scenario::ControllerChoice::Clarabel => Box::new(controllers::ClarabelMpc::new(d)),
    };
    let (trace, pmu) = sim::simulate_with_pmu(d, scenario, ctrl.as_mut())?;
    let m = metrics::metrics(&trace);
    Ok((trace, m, pmu))
}

/// The design for a scenario: the shipped grid's, or one with the overrides applied
/// (`true` if anything was overridden). An overridden design gets `budget_fraction = null`
/// (its M4F time reported, not enforced) unless the grid file sets `budget_fraction`.
pub fn design_for(
    grid_text: &str,
    overrides: &scenario::DesignOverrides,
) -> Result<(generator::pipeline::Designed, bool), RuntimeError> {
    let mut value: serde_json::Value = serde_json::from_str(grid_text)
        .map_err(|e| RuntimeError::Scenario(format!("grid.json: {e}")))?;
    let mut changed = false;
    if let Some(a) = overrides.angle_max_rad {
        value["controller"]["constraints"]["angle_max_rad"] = serde_json::json!(a);
        changed = true;
    }
    if let Some(b) = overrides.dc_power_balance {
        value["controller"]["constraints"]["dc_power_balance"] = serde_json::json!(b);
        changed = true;
    }
    if let Some(c) = overrides.control_delay_samples {
        value["controller"]["delay"]["control_delay_samples"] = serde_json::json!(c);
        changed = true;
    }
    if changed
        && value["controller"]["solver"]
            .get("budget_fraction")
            .is_none()
    {
        // An overridden design is a host study (the paper's δ_max sweep, the control-delay
        // variants), not the firmware the grid file ships: its certified M4F time is
        // reported, not enforced (a tighter δ_max needs more iterations, e.g. 274 at
        // δ_max = 0.1 rad, 2.2 × T). A `budget_fraction` the grid file sets is kept.
        value["controller"]["solver"]["budget_fraction"] = serde_json::Value::Null;
    }
    let text = if changed {
        value.to_string()
    } else {
        grid_text.to_string()
    };
    Ok((generator::pipeline::design(&text)?, changed))
}
