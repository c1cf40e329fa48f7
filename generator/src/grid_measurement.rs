//! The optional `measurement` section of `grid.json`: where the PMUs are and how noisy they
//! are, for the design of the state estimator ([`crate::estimator`]).
//!
//! Every key is optional; the defaults place a PMU at each machine's terminal bus and at
//! each converter bus, with the IEEE C37.118.1 steady-state limits (1 % TVE, 5 mHz
//! frequency error). The section does not change the MPC design. Documented key by key in
//! `docs/grid-json.md`.

use serde::{Deserialize, Serialize};

use crate::error::GenError;
use crate::grid::{Grid, in_range};

/// The ranges of the `measurement` keys (checked before any stage runs).
pub mod limits {
    /// `tve_pct`, % (total vector error bound of each phasor).
    pub const TVE_PCT: (f64, f64) = (1e-6, 20.0);
    /// `frequency_error_mhz`, mHz.
    pub const FREQUENCY_ERROR_MHZ: (f64, f64) = (1e-6, 1000.0);
    /// `process_noise_rad_s`, rad/s per sample (standard deviation of the speed noise).
    pub const PROCESS_NOISE_RAD_S: (f64, f64) = (1e-9, 10.0);
    /// `pdc_wait_samples`, samples.
    pub const PDC_WAIT_SAMPLES: (usize, usize) = (0, 50);
    /// `emf_tolerance`, relative.
    pub const EMF_TOLERANCE: (f64, f64) = (1e-3, 0.9);
}

/// The default PDC wait, samples (60 ms at T = 20 ms), unless d_max is smaller.
pub const DEFAULT_PDC_WAIT_SAMPLES: usize = 3;

/// The `measurement` section.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct MeasurementDesign {
    /// Bus ids with a PMU (default: every non-stiff machine's terminal bus, then every
    /// converter bus). A PMU at a machine's bus watches that machine's current; one at a
    /// converter bus watches that converter's current.
    pub pmu_buses: Option<Vec<u32>>,
    /// TVE bound of every voltage and current phasor, % (default 1, the C37.118.1 limit).
    pub tve_pct: f64,
    /// Frequency-error bound, mHz (default 5, the C37.118.1 steady-state limit).
    pub frequency_error_mhz: f64,
    /// Standard deviation of the process noise on each speed per sample, rad/s (default
    /// 0.01): how far the estimator trusts its linear model.
    pub process_noise_rad_s: f64,
    /// How many samples the estimator waits for the frames of one time stamp before it
    /// uses the ones it has (default: 3, or d_max if that is smaller).
    pub pdc_wait_samples: Option<usize>,
    /// Largest relative deviation of a reconstructed |E'| from the model's |E| before a
    /// machine frame is implausible (default 0.2).
    pub emf_tolerance: f64,
}

impl MeasurementDesign {
    /// Whether every key has its default (then a written grid.json omits the section).
    pub fn is_default(&self) -> bool {
        *self == MeasurementDesign::default()
    }
}

impl Default for MeasurementDesign {
    fn default() -> Self {
        MeasurementDesign {
            pmu_buses: None,
            tve_pct: 1.0,
            frequency_error_mhz: 5.0,
            process_noise_rad_s: 0.01,
            pdc_wait_samples: None,
            emf_tolerance: 0.2,
        }
    }
}

/// What a PMU watches.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PmuTarget {
    /// Machine `g` (index into `grid.generators`): its terminal voltage and current.
    Machine(usize),
    /// Converter end `m` (0 … NH−1): its bus voltage and current.
    Converter(usize),
}

/// One PMU of the design.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Pmu {
    /// Bus id.
    pub bus: u32,
    /// What it watches.
    pub target: PmuTarget,
}

impl MeasurementDesign {
    /// Check every key (the error names the key and the value).
    pub fn validate(&self, grid: &Grid) -> Result<(), GenError> {
        let el = "measurement";
        in_range(el, "tve_pct", self.tve_pct, limits::TVE_PCT, "%")?;
        in_range(
            el,
            "frequency_error_mhz",
            self.frequency_error_mhz,
            limits::FREQUENCY_ERROR_MHZ,
            "mHz",
        )?;
        in_range(
            el,
            "process_noise_rad_s",
            self.process_noise_rad_s,
            limits::PROCESS_NOISE_RAD_S,
            "rad/s",
        )?;
        in_range(
            el,
            "emf_tolerance",
            self.emf_tolerance,
            limits::EMF_TOLERANCE,
            "(relative)",
        )?;
        let (lo, hi) = limits::PDC_WAIT_SAMPLES;
        let wait = self.pdc_wait(grid);
        if !(lo..=hi).contains(&wait) {
            return Err(GenError::invalid(
                el,
                "pdc_wait_samples",
                wait,
                format!("must be between {lo} and {hi} samples"),
            ));
        }
        let d_max = grid.controller.delay.max_measurement_delay_samples;
        if wait > d_max {
            return Err(GenError::invalid(
                el,
                "pdc_wait_samples",
                wait,
                format!(
                    "must not exceed controller.delay.max_measurement_delay_samples = {d_max}: the controller compensates estimates up to that age"
                ),
            ));
        }
        self.pmus(grid).map(|_| ())
    }

    /// The PDC wait in samples: `pdc_wait_samples`, or min(3, d_max) by default.
    pub fn pdc_wait(&self, grid: &Grid) -> usize {
        self.pdc_wait_samples.unwrap_or_else(|| {
            DEFAULT_PDC_WAIT_SAMPLES.min(grid.controller.delay.max_measurement_delay_samples)
        })
    }

    /// The PMUs, in the order of `pmu_buses` (or the default placement).
    pub fn pmus(&self, grid: &Grid) -> Result<Vec<Pmu>, GenError> {
        let el = "measurement";
        let machine_at = |bus: u32| {
            grid.generators
                .iter()
                .position(|g| g.bus == bus && !g.is_stiff())
        };
        let converter_at =
            |bus: u32| (0..grid.n_converters()).find(|&m| grid.converter_bus(m) == Some(bus));
        let Some(buses) = &self.pmu_buses else {
            let mut v: Vec<Pmu> = grid
                .generators
                .iter()
                .enumerate()
                .filter(|(_, g)| !g.is_stiff())
                .map(|(k, g)| Pmu {
                    bus: g.bus,
                    target: PmuTarget::Machine(k),
                })
                .collect();
            for m in 0..grid.n_converters() {
                if let Some(bus) = grid.converter_bus(m) {
                    v.push(Pmu {
                        bus,
                        target: PmuTarget::Converter(m),
                    });
                }
            }
            return Ok(v);
        };
        let mut v: Vec<Pmu> = Vec::with_capacity(buses.len());
        for &bus in buses {
            if v.iter().any(|p| p.bus == bus) {
                return Err(GenError::invalid(el, "pmu_buses", bus, "bus listed twice"));
            }
            let target = match (machine_at(bus), converter_at(bus)) {
                (Some(g), None) => PmuTarget::Machine(g),
                (None, Some(m)) => PmuTarget::Converter(m),
                (Some(_), Some(_)) => {
                    return Err(GenError::invalid(
                        el,
                        "pmu_buses",
                        bus,
                        "the bus has both a machine and a converter: which current the PMU watches is ambiguous",
                    ));
                }
                (None, None) => {
                    return Err(GenError::invalid(
                        el,
                        "pmu_buses",
                        bus,
                        "no (non-stiff) machine and no converter end at this bus: a PMU watches one of them",
                    ));
                }
            };
            v.push(Pmu { bus, target });
        }
        let n_conv = v
            .iter()
            .filter(|p| matches!(p.target, PmuTarget::Converter(_)))
            .count();
        if n_conv > 0 && n_conv < grid.n_converters() {
            let missing: Vec<String> = (0..grid.n_converters())
                .filter(|m| !v.iter().any(|p| p.target == PmuTarget::Converter(*m)))
                .filter_map(|m| grid.converter_bus(m))
                .map(|b| b.to_string())
                .collect();
            return Err(GenError::invalid(
                el,
                "pmu_buses",
                format!("{buses:?}"),
                format!(
                    "converter PMUs need every converter end (the estimator removes M_h2·I_h with the measured currents of all ends); missing bus(es) {}",
                    missing.join(", ")
                ),
            ));
        }
        Ok(v)
    }
}
