//! Stage 0: `grid.json` as typed data, and its validation.
//!
//! In: the JSON text. Out: [`Grid`], whose every field has passed [`Grid::validate`]:
//! every number within its documented range ([`limits`]), the controller section included,
//! unique ids, existing buses, a connected AC network, exactly one slack machine. Parse
//! errors name the JSON path of the offending value. The format is documented
//! key by key in `docs/grid-json.md`; every physical quantity carries its unit in its key.

use std::collections::{BTreeMap, BTreeSet};

use serde::{Deserialize, Serialize};

mod ext;
pub use ext::StaticGenerator;

use crate::error::GenError;
pub use crate::explicit_spec::{ExplicitSpec, LawKind};
pub use crate::grid_measurement::{MeasurementDesign, Pmu, PmuTarget};

/// The whole grid description.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Grid {
    /// Free-form name of the case.
    #[serde(default)]
    pub name: String,
    /// System base and frequency.
    pub system: System,
    /// Buses, by id.
    pub buses: Vec<Bus>,
    /// π-section lines, in pu on the system base.
    #[serde(default)]
    pub lines: Vec<Line>,
    /// Two-winding transformers, impedance on their own MVA base.
    #[serde(default)]
    pub transformers: Vec<Transformer>,
    /// Loads, constant power in the base-case power flow, constant admittance in the model.
    #[serde(default)]
    pub loads: Vec<Load>,
    /// Fixed shunts (MVAr at 1 pu, capacitive positive).
    #[serde(default)]
    pub shunts: Vec<Shunt>,
    /// Synchronous machines (classical model: EMF behind X'd); several may share a bus.
    pub generators: Vec<Generator>,
    /// Generating units without machine data: PV or PQ injections in the power flow,
    /// negative constant-impedance loads at their power-flow P, Q in the dynamic model.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub static_generators: Vec<StaticGenerator>,
    /// Point-to-point VSC-HVDC links.
    #[serde(default)]
    pub hvdc: Vec<HvdcLink>,
    /// How the operating point (x_ss, u_ss) is found.
    #[serde(default)]
    pub operating_point: OperatingPointSpec,
    /// The MPC design (sample time, horizon, weights, delays, constraints).
    #[serde(default)]
    pub controller: ControllerSpec,
    /// What an importer dropped, approximated or defaulted (accepted and ignored by the design).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub import: Option<crate::import::ImportReport>,
    /// PMU placement and noise, for the state estimator (optional; see [`MeasurementDesign`]).
    #[serde(default, skip_serializing_if = "MeasurementDesign::is_default")]
    pub measurement: MeasurementDesign,
}

/// System base and frequency.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct System {
    /// S_base, MVA: the one per-unit base of the whole model.
    pub base_mva: f64,
    /// f, Hz: nominal frequency; ω_s = 2π f.
    pub f_hz: f64,
}

/// A bus.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Bus {
    /// Unique bus id.
    pub id: u32,
    /// Optional name.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub name: String,
    /// Nominal voltage, kV (informative only).
    #[serde(default)]
    pub base_kv: Option<f64>,
    /// In service (default true); out-of-service elements are dropped before any stage.
    #[serde(
        default = "ext::in_service",
        skip_serializing_if = "ext::is_in_service"
    )]
    pub status: bool,
}

fn one() -> f64 {
    1.0
}
fn one_circuit() -> u32 {
    1
}

/// A π-section line (per circuit; `circuits` identical circuits in parallel).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Line {
    /// From bus id.
    pub from: u32,
    /// To bus id.
    pub to: u32,
    /// Series resistance per circuit, pu on the system base.
    pub r_pu: f64,
    /// Series reactance per circuit, pu on the system base (negative: a series capacitor).
    pub x_pu: f64,
    /// Total line charging susceptance per circuit, pu on the system base.
    #[serde(default)]
    pub b_pu: f64,
    /// Number of identical parallel circuits (default 1).
    #[serde(default = "one_circuit")]
    pub circuits: u32,
    /// In service (default true); out-of-service elements are dropped before any stage.
    #[serde(
        default = "ext::in_service",
        skip_serializing_if = "ext::is_in_service"
    )]
    pub status: bool,
}

/// A two-winding transformer: series impedance on its own base, off-nominal tap on the from side.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Transformer {
    /// From (tapped) bus id.
    pub from: u32,
    /// To bus id.
    pub to: u32,
    /// Series resistance, pu on `s_mva` (negative allowed, e.g. a three-winding star branch).
    #[serde(default)]
    pub r_pu: f64,
    /// Series reactance, pu on `s_mva` (negative allowed, e.g. a three-winding star branch).
    pub x_pu: f64,
    /// Rating and impedance base, MVA.
    pub s_mva: f64,
    /// Off-nominal tap ratio |t| on the from side (default 1). With the phase shift,
    /// t = `tap_pu`·e^{j·shift}: Yff = (y + jb/2)/|t|², Yft = −y/conj(t), Ytf = −y/t,
    /// Ytt = y + jb/2 (MATPOWER's branch model).
    #[serde(default = "one")]
    pub tap_pu: f64,
    /// Phase shift of t, degrees (default 0; positive: the from side leads).
    #[serde(default, skip_serializing_if = "ext::is_zero")]
    pub shift_deg: f64,
    /// Total charging / magnetising susceptance b, pu on `s_mva` (default 0), split b/2 at each end.
    #[serde(default, skip_serializing_if = "ext::is_zero")]
    pub b_pu: f64,
    /// In service (default true); out-of-service elements are dropped before any stage.
    #[serde(
        default = "ext::in_service",
        skip_serializing_if = "ext::is_in_service"
    )]
    pub status: bool,
}

/// A load: constant P, Q in the base-case power flow; a constant admittance at the
/// power-flow voltage in the dynamic model.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Load {
    /// Bus id.
    pub bus: u32,
    /// Active power consumed, MW.
    pub p_mw: f64,
    /// Reactive power consumed, MVAr.
    #[serde(default)]
    pub q_mvar: f64,
    /// In service (default true); out-of-service elements are dropped before any stage.
    #[serde(
        default = "ext::in_service",
        skip_serializing_if = "ext::is_in_service"
    )]
    pub status: bool,
}

/// A fixed shunt: `q_mvar` at 1 pu voltage (capacitive positive), `p_mw` conductance losses at 1 pu.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Shunt {
    /// Bus id.
    pub bus: u32,
    /// Reactive power generated at 1 pu, MVAr (capacitor > 0, reactor < 0).
    pub q_mvar: f64,
    /// Active power consumed at 1 pu, MW (default 0; negative: a source, e.g. an equivalent).
    #[serde(default)]
    pub p_mw: f64,
    /// In service (default true); out-of-service elements are dropped before any stage.
    #[serde(
        default = "ext::in_service",
        skip_serializing_if = "ext::is_in_service"
    )]
    pub status: bool,
}

/// A synchronous machine, classical model: constant EMF E' behind Ra + jX'd.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Generator {
    /// Unique id, e.g. `"G1"`.
    pub id: String,
    /// Terminal bus id.
    pub bus: u32,
    /// Rating and impedance base, MVA.
    pub s_mva: f64,
    /// Inertia constant H, s on `s_mva`.
    pub h_s: f64,
    /// Damping D, pu power per pu speed on `s_mva` (default 0).
    #[serde(default)]
    pub d_pu: f64,
    /// Transient reactance X'd, pu on `s_mva`. X'd = 0 with Ra = 0 is a stiff source.
    pub xd_prime_pu: f64,
    /// Armature resistance Ra, pu on `s_mva` (default 0).
    #[serde(default)]
    pub ra_pu: f64,
    /// Dispatched active power, MW (ignored for the slack).
    #[serde(default)]
    pub p_mw: f64,
    /// Terminal voltage set-point, pu.
    pub v_set_pu: f64,
    /// The slack (reference) machine: exactly one.
    #[serde(default)]
    pub slack: bool,
    /// Terminal voltage angle of the slack, degrees (default 0; only for the slack).
    #[serde(default)]
    pub angle_deg: f64,
    /// Smallest reactive output, MVAr (default none: unlimited); with `q_max_mvar`, the
    /// power flow switches the bus from PV to PQ when the limit binds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q_min_mvar: Option<f64>,
    /// Largest reactive output, MVAr (default none: unlimited).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q_max_mvar: Option<f64>,
    /// In service (default true); out-of-service elements are dropped before any stage.
    #[serde(
        default = "ext::in_service",
        skip_serializing_if = "ext::is_in_service"
    )]
    pub status: bool,
}

impl Generator {
    /// True when X'd = 0 and Ra = 0: the EMF node is the terminal bus itself.
    pub fn is_stiff(&self) -> bool {
        self.xd_prime_pu == 0.0 && self.ra_pu == 0.0
    }
}

/// A point-to-point VSC-HVDC link, each converter an ideal controlled current source.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HvdcLink {
    /// Unique id, e.g. `"HVDC1"`.
    pub id: String,
    /// AC bus of the first converter (the rectifier for positive `p_mw`).
    pub from_bus: u32,
    /// AC bus of the second converter.
    pub to_bus: u32,
    /// I_AC,max, pu on the system base: converter AC current limit (10).
    pub i_ac_max_pu: f64,
    /// U_DC, pu: DC voltage, the set-point of the DC circuit and the bound on |V_h + Z I_h| (11).
    pub u_dc_pu: f64,
    /// I_DC,max, pu: DC current limit (12), enforced by the plant as a saturation.
    pub i_dc_max_pu: f64,
    /// Re Z, pu on the system base: converter series resistance (incl. filter).
    #[serde(default)]
    pub z_r_pu: f64,
    /// Im Z, pu on the system base: converter series reactance (incl. filter).
    pub z_x_pu: f64,
    /// Scheduled transfer from `from_bus` to `to_bus` in the base case, MW (default 0, lossless).
    #[serde(default)]
    pub p_mw: f64,
    /// Scheduled reactive injection at `from_bus`, MVAr (default 0).
    #[serde(default)]
    pub q_from_mvar: f64,
    /// Scheduled reactive injection at `to_bus`, MVAr (default 0).
    #[serde(default)]
    pub q_to_mvar: f64,
    /// AC-voltage control of the from end (PSS/E's VSC MODE 1): the converter holds |V| of
    /// `from_bus` at a set-point with its reactive power, within limits (default `null`:
    /// the end injects `q_from_mvar`). See [`crate::grid_ac_voltage`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ac_voltage_from: Option<crate::grid_ac_voltage::AcVoltageControl>,
    /// AC-voltage control of the to end (as `ac_voltage_from`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ac_voltage_to: Option<crate::grid_ac_voltage::AcVoltageControl>,
    /// H_dc, s: energy stored in the DC capacitance at `u_dc_pu`, over the link's rating
    /// U_DC·I_DC,max (default [`DEFAULT_DC_ENERGY_TIME_CONSTANT_S`] when neither this nor
    /// `c_dc_uf` is given; not with `c_dc_uf`).
    #[serde(default)]
    pub dc_energy_time_constant_s: Option<f64>,
    /// C, µF: the DC capacitance of the link (all of it, lumped), with `u_dc_rated_kv`.
    #[serde(default)]
    pub c_dc_uf: Option<f64>,
    /// The rated DC voltage in kV that `u_dc_pu` stands for (needed with `c_dc_uf`).
    #[serde(default)]
    pub u_dc_rated_kv: Option<f64>,
    /// R_dc, pu (system base, DC voltage in the pu of `u_dc_pu`): DC line resistance
    /// (default 0).
    #[serde(default)]
    pub r_dc_pu: f64,
    /// k, MW per pu of |I_h|: converter loss proportional to the AC current, per end
    /// (default 0). The constant (no-load) part is what the operating point leaves.
    #[serde(default)]
    pub loss_per_current_mw_per_pu: f64,
    /// The end whose station controls the DC voltage (default `to`).
    #[serde(default)]
    pub dc_voltage_control: LinkEnd,
    /// ω_b, rad/s: the double closed-loop pole of that station's DC-voltage loop (default
    /// [`DEFAULT_DC_VOLTAGE_BANDWIDTH_RAD_S`]).
    #[serde(default = "default_dc_bandwidth")]
    pub dc_voltage_bandwidth_rad_s: f64,
    /// Under-voltage protection threshold, pu (default [`DEFAULT_TRIP_LOW_RATIO`]·`u_dc_pu`).
    #[serde(default)]
    pub u_dc_trip_low_pu: Option<f64>,
    /// Over-voltage protection threshold, pu (default [`DEFAULT_TRIP_HIGH_RATIO`]·`u_dc_pu`).
    #[serde(default)]
    pub u_dc_trip_high_pu: Option<f64>,
    /// m, pu: voltage-margin control of the power-controlling end (default `null`: none).
    /// When U_DC leaves [`u_dc_pu` − m, `u_dc_pu` + m], the station at the other end of
    /// [`HvdcLink::dc_voltage_control`] trims its own active power to hold U_DC at the band's
    /// edge (the DC-voltage station at a faulted bus cannot deliver the power; `runtime::dc`).
    /// The band must lie inside the trip thresholds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dc_voltage_margin_pu: Option<f64>,
    /// In service (default true); out-of-service elements are dropped before any stage.
    #[serde(
        default = "ext::in_service",
        skip_serializing_if = "ext::is_in_service"
    )]
    pub status: bool,
}

/// One end of a link.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum LinkEnd {
    /// The converter at `from_bus`.
    From,
    /// The converter at `to_bus` (default).
    #[default]
    To,
}

/// Default H_dc, s (a VSC link's capacitors store a few tens of ms of rated power).
pub const DEFAULT_DC_ENERGY_TIME_CONSTANT_S: f64 = 0.02;
/// Default bandwidth of the DC-voltage loop, rad/s (about 8 Hz: fast against the
/// electromechanical modes below 2 Hz, slow against the 1 ms plant step).
pub const DEFAULT_DC_VOLTAGE_BANDWIDTH_RAD_S: f64 = 50.0;
/// Default under-voltage trip threshold, as a fraction of `u_dc_pu`.
pub const DEFAULT_TRIP_LOW_RATIO: f64 = 0.8;
/// Default over-voltage trip threshold, as a fraction of `u_dc_pu`.
pub const DEFAULT_TRIP_HIGH_RATIO: f64 = 1.2;

fn default_dc_bandwidth() -> f64 {
    DEFAULT_DC_VOLTAGE_BANDWIDTH_RAD_S
}

impl HvdcLink {
    /// The stored DC energy at `u_dc_pu`, pu·s on the system base `base_mva`:
    /// H_dc·U_DC·I_DC,max, or ½ C U_rated² (µF·kV² = J) / (S_base·10⁶).
    pub fn dc_energy_pu_s(&self, base_mva: f64) -> f64 {
        match (self.c_dc_uf, self.u_dc_rated_kv) {
            (Some(c_uf), Some(kv)) => 0.5 * c_uf * kv * kv / (base_mva * 1e6),
            _ => {
                self.dc_energy_time_constant_s
                    .unwrap_or(DEFAULT_DC_ENERGY_TIME_CONSTANT_S)
                    * self.u_dc_pu
                    * self.i_dc_max_pu
            }
        }
    }
    /// The under-voltage trip threshold, pu.
    pub fn trip_low_pu(&self) -> f64 {
        self.u_dc_trip_low_pu
            .unwrap_or(DEFAULT_TRIP_LOW_RATIO * self.u_dc_pu)
    }
    /// The over-voltage trip threshold, pu.
    pub fn trip_high_pu(&self) -> f64 {
        self.u_dc_trip_high_pu
            .unwrap_or(DEFAULT_TRIP_HIGH_RATIO * self.u_dc_pu)
    }

    /// Check the DC-circuit fields (element name `el`).
    fn validate_dc(&self, el: &str) -> Result<(), GenError> {
        match (
            self.dc_energy_time_constant_s,
            self.c_dc_uf,
            self.u_dc_rated_kv,
        ) {
            (Some(_), Some(c), _) => {
                return Err(GenError::invalid(
                    el,
                    "c_dc_uf",
                    c,
                    "give the DC capacitance once: either dc_energy_time_constant_s or c_dc_uf with u_dc_rated_kv",
                ));
            }
            (_, Some(c), Some(kv)) => {
                in_range(el, "c_dc_uf", c, limits::C_DC_UF, "µF")?;
                in_range(el, "u_dc_rated_kv", kv, limits::U_DC_RATED_KV, "kV")?;
            }
            (_, Some(_), None) => {
                return Err(GenError::invalid(
                    el,
                    "u_dc_rated_kv",
                    "null",
                    "c_dc_uf needs the rated DC voltage u_dc_rated_kv",
                ));
            }
            (_, None, Some(kv)) => {
                return Err(GenError::invalid(
                    el,
                    "u_dc_rated_kv",
                    kv,
                    "only used with c_dc_uf, which is missing",
                ));
            }
            (Some(tc), None, None) => in_range(
                el,
                "dc_energy_time_constant_s",
                tc,
                limits::DC_ENERGY_TIME_CONSTANT_S,
                "s",
            )?,
            (None, None, None) => {}
        }
        in_range(
            el,
            "r_dc_pu",
            self.r_dc_pu,
            limits::CONVERTER_IMPEDANCE_PU,
            "pu",
        )?;
        in_range(
            el,
            "loss_per_current_mw_per_pu",
            self.loss_per_current_mw_per_pu,
            limits::LOSS_PER_CURRENT_MW_PER_PU,
            "MW per pu",
        )?;
        in_range(
            el,
            "dc_voltage_bandwidth_rad_s",
            self.dc_voltage_bandwidth_rad_s,
            limits::DC_VOLTAGE_BANDWIDTH_RAD_S,
            "rad/s",
        )?;
        let (low, high) = (self.trip_low_pu(), self.trip_high_pu());
        in_range(el, "u_dc_trip_low_pu", low, limits::U_DC_PU_TRIP, "pu")?;
        in_range(el, "u_dc_trip_high_pu", high, limits::U_DC_PU_TRIP, "pu")?;
        if low >= self.u_dc_pu {
            return Err(GenError::invalid(
                el,
                "u_dc_trip_low_pu",
                low,
                format!(
                    "the under-voltage threshold must be below u_dc_pu = {}",
                    self.u_dc_pu
                ),
            ));
        }
        if high <= self.u_dc_pu {
            return Err(GenError::invalid(
                el,
                "u_dc_trip_high_pu",
                high,
                format!(
                    "the over-voltage threshold must be above u_dc_pu = {}",
                    self.u_dc_pu
                ),
            ));
        }
        if let Some(m) = self.dc_voltage_margin_pu {
            in_range(el, "dc_voltage_margin_pu", m, limits::U_DC_PU_TRIP, "pu")?;
            if self.u_dc_pu - m <= low || self.u_dc_pu + m >= high {
                return Err(GenError::invalid(
                    el,
                    "dc_voltage_margin_pu",
                    m,
                    format!(
                        "the band u_dc_pu ± margin = [{}, {}] must lie inside the trip thresholds ({low}, {high})",
                        self.u_dc_pu - m,
                        self.u_dc_pu + m
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// How the operating point is determined.
///
/// Read through `RawOperatingPoint`: an internally tagged unit variant would silently
/// ignore extra keys (`{"kind": "power_flow", "theta_rad": [...]}`), so the keys of each
/// kind are checked explicitly.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(
    try_from = "RawOperatingPoint",
    tag = "kind",
    rename_all = "snake_case"
)]
pub enum OperatingPointSpec {
    /// From the base-case AC power flow (converters at their scheduled P/Q).
    #[default]
    PowerFlow,
    /// Given angles and converter currents (paper (29)–(34)); |E'| and the load
    /// admittances from the base-case power flow, Pm := Pe(θ_ss, u_ss).
    Explicit {
        /// θ_ss, rad, one per generator in file order, relative to the first generator's EMF.
        theta_rad: Vec<f64>,
        /// θ̇_ss, rad/s, one per generator (default all 0).
        #[serde(default)]
        theta_dot_rad_s: Option<Vec<f64>>,
        /// Re I_h,ss per converter end, pu on the system base, injected into the network;
        /// order: for each link in file order, its from end then its to end.
        i_re_pu: Vec<f64>,
        /// Im I_h,ss per converter end, same order.
        i_im_pu: Vec<f64>,
    },
}

/// `operating_point` as written: every key of every kind, unknown keys rejected.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawOperatingPoint {
    kind: OperatingPointKind,
    theta_rad: Option<Vec<f64>>,
    theta_dot_rad_s: Option<Vec<f64>>,
    i_re_pu: Option<Vec<f64>>,
    i_im_pu: Option<Vec<f64>>,
}

#[derive(Deserialize)]
#[serde(rename_all = "snake_case")]
enum OperatingPointKind {
    PowerFlow,
    Explicit,
}

impl TryFrom<RawOperatingPoint> for OperatingPointSpec {
    type Error = String;
    fn try_from(r: RawOperatingPoint) -> Result<Self, String> {
        match r.kind {
            OperatingPointKind::PowerFlow => {
                let extra: Vec<&str> = [
                    ("theta_rad", r.theta_rad.is_some()),
                    ("theta_dot_rad_s", r.theta_dot_rad_s.is_some()),
                    ("i_re_pu", r.i_re_pu.is_some()),
                    ("i_im_pu", r.i_im_pu.is_some()),
                ]
                .into_iter()
                .filter_map(|(k, given)| given.then_some(k))
                .collect();
                if extra.is_empty() {
                    Ok(OperatingPointSpec::PowerFlow)
                } else {
                    Err(format!(
                        "operating_point: kind `power_flow` takes no other key, found `{}` (use kind `explicit` or remove it)",
                        extra.join("`, `")
                    ))
                }
            }
            OperatingPointKind::Explicit => {
                let need = |v: Option<Vec<f64>>, k: &str| {
                    v.ok_or_else(|| format!("operating_point (explicit): missing field `{k}`"))
                };
                Ok(OperatingPointSpec::Explicit {
                    theta_rad: need(r.theta_rad, "theta_rad")?,
                    theta_dot_rad_s: r.theta_dot_rad_s,
                    i_re_pu: need(r.i_re_pu, "i_re_pu")?,
                    i_im_pu: need(r.i_im_pu, "i_im_pu")?,
                })
            }
        }
    }
}

/// Discretisation method.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Discretisation {
    /// Exact zero-order hold (matrix exponential). Default.
    #[default]
    Zoh,
    /// Euler forward A = I + ÂT, B = B̂T (paper (20)–(21)), for reproduction only.
    Euler,
}

/// Scalar type of the generated controller.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Scalar {
    /// 64-bit floats.
    #[default]
    F64,
    /// 32-bit floats (native on a Cortex-M4F FPU).
    F32,
}

/// The controller design section.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerSpec {
    /// T, s: sample time (default 0.02).
    pub dt_s: f64,
    /// N, samples: prediction horizon (default 10).
    pub horizon: usize,
    /// Diagonal of Q̄ on the angle deviations, 1/rad² (default 0).
    pub q_angle: f64,
    /// Diagonal of Q̄ on the speed deviations, 1/(rad/s)² (default 1).
    pub q_speed: f64,
    /// r of R̄ = r·I, 1/pu² (default 0.1).
    pub r_input: f64,
    /// `zoh` (default) or `euler`.
    pub discretisation: Discretisation,
    /// The delay model.
    pub delay: DelaySpec,
    /// The constraint set.
    pub constraints: ConstraintSpec,
    /// Solver options of the generated controller.
    pub solver: SolverSpec,
    /// `online` (default) or `explicit` (see [`crate::explicit_spec`]).
    pub law: LawKind,
    /// Limits of the explicit law.
    pub explicit: ExplicitSpec,
}

impl Default for ControllerSpec {
    fn default() -> Self {
        ControllerSpec {
            dt_s: 0.02,
            horizon: 10,
            q_angle: 0.0,
            q_speed: 1.0,
            r_input: 0.1,
            discretisation: Discretisation::Zoh,
            delay: DelaySpec::default(),
            constraints: ConstraintSpec::default(),
            solver: SolverSpec::default(),
            law: LawKind::Online,
            explicit: ExplicitSpec::default(),
        }
    }
}

/// Measurement and control-signal delays.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct DelaySpec {
    /// d_max, samples: the oldest measurement the controller accepts (default 5 = 100 ms at 20 ms).
    pub max_measurement_delay_samples: usize,
    /// Control-signal delay, whole samples (default 0).
    pub control_delay_samples: usize,
    /// Sub-sample grid for delays that are not whole samples: the age is rounded to
    /// T / `subsample_steps` (default 4; 1 rounds to whole samples).
    pub subsample_steps: usize,
    /// K: consecutive samples without a usable measurement before the fallback (default 5).
    pub max_lost_samples: usize,
}

impl Default for DelaySpec {
    fn default() -> Self {
        DelaySpec {
            max_measurement_delay_samples: 5,
            control_delay_samples: 0,
            subsample_steps: 4,
            max_lost_samples: 5,
        }
    }
}

/// The constraint set; each constraint selectable.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ConstraintSpec {
    /// (35): |Re I_h| ≤ limit and |Im I_h| ≤ limit, pu (default 2.9; `null` disables).
    pub current_box_pu: Option<f64>,
    /// (36): |θ_i − θ_ss,i| ≤ δ_max over the horizon, rad, soft (default 1.0; `null` disables).
    pub angle_max_rad: Option<f64>,
    /// Exact-penalty weight ρ of the angle slack (default `null`: chosen by the generator).
    pub angle_penalty: Option<f64>,
    /// (10): |I_h| ≤ I_AC,max as an inscribed polygon with this many facets (default `null`: off).
    pub current_polygon_facets: Option<usize>,
    /// (11): |V_h + Z I_h| ≤ U_DC linearised, as a polygon with this many facets, soft (default `null`: off).
    pub voltage_polygon_facets: Option<usize>,
    /// Exact-penalty weight of the voltage slack (default `null`: chosen by the generator).
    pub voltage_penalty: Option<f64>,
    /// (9): each DC link's linearised active-power balance as an equality, one row per
    /// link and stage (default true; the paper's study, and the shipped grid.json, set false).
    pub dc_power_balance: bool,
}

impl Default for ConstraintSpec {
    fn default() -> Self {
        ConstraintSpec {
            current_box_pu: Some(2.9),
            angle_max_rad: Some(1.0),
            angle_penalty: None,
            current_polygon_facets: None,
            voltage_polygon_facets: None,
            voltage_penalty: None,
            dc_power_balance: true,
        }
    }
}

/// Options of the generated solver, and of the sampled operating region the generator
/// uses to choose the exact-penalty weights and the iteration cap.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SolverSpec {
    /// Hard iteration cap (default `null`: the worst case seen over a dense sample, with margin).
    pub max_iterations: Option<usize>,
    /// Speed-deviation half-width of the sampled region, rad/s (default 1.0). Angle
    /// deviations are sampled within ±`angle_max_rad` (±0.5 rad when that is off).
    pub region_speed_rad_s: f64,
    /// Number of sampled states (default 300).
    pub region_samples: usize,
    /// n: QPs solved on the host for the iteration cap's sampling certificate (`cap.rs`).
    /// Default `null`: as many as fit the time budget of the default
    /// (`cap::default_certificate_samples`: 100,000 where that fits).
    pub certificate_samples: Option<usize>,
    /// Clock of the target CPU, Hz, for the certified worst-case time (`cost.rs`; default
    /// 168e6, the Cortex-M4F of the cost model).
    pub cpu_hz: f64,
    /// The step's time budget as a fraction of T (default 1.0): a certified worst case
    /// above it is an error saying what to change. `null`: reported against 1.0·T only.
    pub budget_fraction: Option<f64>,
}

impl Default for SolverSpec {
    fn default() -> Self {
        SolverSpec {
            max_iterations: None,
            region_speed_rad_s: 1.0,
            region_samples: 300,
            certificate_samples: None,
            cpu_hz: 168e6,
            budget_fraction: Some(1.0),
        }
    }
}

/// Reactances below this (pu) are rejected as non-physical (they also make Y ill-conditioned).
pub const MIN_REACTANCE_PU: f64 = 1e-6;

/// The documented ranges of the numeric fields (`docs/grid-json.md`). They keep every
/// stage well scaled (no overflow, no iteration that cannot converge) and the generator's
/// work bounded by the input's size. Pairs are inclusive (lowest, highest).
pub mod limits {
    /// `system.base_mva`, MVA.
    pub const BASE_MVA: (f64, f64) = (1e-3, 1e6);
    /// `system.f_hz`, Hz.
    pub const F_HZ: (f64, f64) = (1.0, 1000.0);
    /// `buses[].base_kv`, kV.
    pub const BASE_KV: (f64, f64) = (1e-3, 2000.0);
    /// Most buses. Above [`crate::sparse::DENSE_MAX_BUSES`] the power flow and the Kron
    /// reduction are sparse (faer's LU), so their cost grows about linearly with the
    /// buses; the dense model of the machines (2NG states) then bounds the rest.
    pub const MAX_BUSES: usize = 20_000;
    /// Resistances and reactances of lines, transformers and machines, pu (reactances at
    /// least [`super::MIN_REACTANCE_PU`]).
    pub const IMPEDANCE_PU: (f64, f64) = (0.0, 100.0);
    /// `transformers[].r_pu`, pu on `s_mva`: negative allowed, as in the star equivalents of
    /// three-winding transformers (one winding's resistance can come out negative), with
    /// |r| ≤ |x| when negative.
    pub const TRANSFORMER_R_PU: (f64, f64) = (-100.0, 100.0);
    /// |`lines[].b_pu`|, pu.
    pub const MAX_LINE_CHARGING_PU: f64 = 100.0;
    /// `lines[].circuits`.
    pub const MAX_CIRCUITS: u32 = 100;
    /// Ratings (`s_mva`) of transformers and machines, MVA.
    pub const RATING_MVA: (f64, f64) = (1e-3, 1e6);
    /// `transformers[].tap_pu`.
    pub const TAP_PU: (f64, f64) = (0.5, 2.0);
    /// Largest |P|, |Q| of loads, shunts, machines and links, pu on the system base.
    pub const MAX_POWER_PU: f64 = 1000.0;
    /// `generators[].h_s`, s.
    pub const INERTIA_S: (f64, f64) = (1e-3, 1000.0);
    /// `generators[].d_pu`.
    pub const DAMPING_PU: (f64, f64) = (0.0, 1000.0);
    /// `generators[].v_set_pu`.
    pub const V_SET_PU: (f64, f64) = (0.5, 1.5);
    /// `generators[].angle_deg`.
    pub const ANGLE_DEG: (f64, f64) = (-180.0, 180.0);
    /// `hvdc[].i_ac_max_pu` and `i_dc_max_pu`, pu.
    pub const CONVERTER_CURRENT_PU: (f64, f64) = (1e-3, 1000.0);
    /// `hvdc[].u_dc_pu`.
    pub const U_DC_PU: (f64, f64) = (0.1, 10.0);
    /// `hvdc[].dc_energy_time_constant_s`, s (a VSC link stores a few tens of ms).
    pub const DC_ENERGY_TIME_CONSTANT_S: (f64, f64) = (1e-4, 10.0);
    /// `hvdc[].c_dc_uf`, µF.
    pub const C_DC_UF: (f64, f64) = (1e-3, 1e7);
    /// `hvdc[].u_dc_rated_kv`, kV.
    pub const U_DC_RATED_KV: (f64, f64) = (1.0, 2000.0);
    /// `hvdc[].loss_per_current_mw_per_pu`, MW per pu of |I_h|.
    pub const LOSS_PER_CURRENT_MW_PER_PU: (f64, f64) = (0.0, 1000.0);
    /// `hvdc[].dc_voltage_bandwidth_rad_s`, rad/s (the runtime also needs 2·ω_b·h ≤ 0.5).
    pub const DC_VOLTAGE_BANDWIDTH_RAD_S: (f64, f64) = (0.1, 1e4);
    /// `hvdc[].u_dc_trip_low_pu`, `u_dc_trip_high_pu`, pu (besides low < `u_dc_pu` < high).
    pub const U_DC_PU_TRIP: (f64, f64) = (1e-3, 100.0);
    /// `hvdc[].z_r_pu`, `z_x_pu`, `r_dc_pu`.
    pub const CONVERTER_IMPEDANCE_PU: (f64, f64) = (0.0, 10.0);
    /// Explicit converter currents and the current box: at most this multiple of the
    /// converter's (for the box: the largest) `i_ac_max_pu`.
    pub const CURRENT_RATING_MULTIPLE: f64 = 10.0;
    /// Smallest `current_box_pu`, pu.
    pub const MIN_CURRENT_BOX_PU: f64 = 1e-3;
    /// Largest speed deviation (explicit θ̇_ss, the sampled region), as a fraction of ω_s.
    pub const SPEED_PLAUSIBLE_PU: f64 = crate::pipeline::SPEED_PLAUSIBLE_PU;
    /// `controller.dt_s`, s.
    pub const DT_S: (f64, f64) = (1e-4, 1.0);
    /// Positive weights `q_angle`, `q_speed` (which may also be 0) and `r_input`.
    pub const WEIGHT: (f64, f64) = (1e-8, 1e8);
    /// `controller.delay.max_lost_samples`.
    pub const MAX_LOST_SAMPLES: usize = 1000;
    /// `controller.solver.max_iterations`.
    pub const MAX_ITERATIONS: usize = 100_000;
    /// `controller.solver.region_samples`.
    pub const REGION_SAMPLES: (usize, usize) = (20, 5000);
    /// `controller.solver.cpu_hz`, Hz.
    pub const CPU_HZ: (f64, f64) = (1e6, 1e10);
    /// `controller.solver.budget_fraction` (of T).
    pub const BUDGET_FRACTION: (f64, f64) = (1e-3, 100.0);
    /// `controller.solver.certificate_samples`.
    pub const CERTIFICATE_SAMPLES: (usize, usize) = (100, 10_000_000);
    /// `controller.solver.region_speed_rad_s`, rad/s (upper end: [`SPEED_PLAUSIBLE_PU`] · ω_s).
    pub const MIN_REGION_SPEED_RAD_S: f64 = 1e-3;
    /// `controller.constraints.angle_max_rad`, rad.
    pub const ANGLE_MAX_RAD: (f64, f64) = (1e-3, std::f64::consts::FRAC_PI_2);
    /// `angle_penalty`, `voltage_penalty` (exact-penalty weights ρ).
    pub const PENALTY: (f64, f64) = (1e-6, 1e8);
    /// Fewest sampled states whose hard problem must be feasible, as a fraction of
    /// `region_samples`, for the exact penalty to be established.
    pub const MIN_FEASIBLE_FRACTION: f64 = 0.5;
}

impl Grid {
    /// Parse and validate `grid.json` text. A leading UTF-8 byte-order mark is ignored.
    /// A parse error names the JSON path of the value (e.g. `buses[3].id`) and serde's
    /// line and column.
    pub fn from_json(text: &str) -> Result<Grid, GenError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut de = serde_json::Deserializer::from_str(text);
        let grid: Grid = serde_path_to_error::deserialize(&mut de)?;
        de.end()?;
        let grid = grid.in_service()?;
        grid.validate()?;
        Ok(grid)
    }

    /// Map from bus id to its index in `buses`.
    pub fn bus_index(&self) -> BTreeMap<u32, usize> {
        self.buses
            .iter()
            .enumerate()
            .map(|(k, b)| (b.id, k))
            .collect()
    }

    /// ω_s = 2π f, rad/s.
    pub fn omega_s(&self) -> f64 {
        2.0 * std::f64::consts::PI * self.system.f_hz
    }

    /// Number of converter ends (2 per link).
    pub fn n_converters(&self) -> usize {
        2 * self.hvdc.len()
    }

    /// The bus id of converter end `m` (link m/2, from end if m even).
    pub fn converter_bus(&self, m: usize) -> Option<u32> {
        let link = self.hvdc.get(m / 2)?;
        Some(if m.is_multiple_of(2) {
            link.from_bus
        } else {
            link.to_bus
        })
    }

    /// Check every field; the first problem found is returned.
    ///
    /// Every number is checked against its documented range (`docs/grid-json.md`, the
    /// constants in [`limits`]) before any stage runs, so that every later stage works on
    /// well-scaled data and its work is bounded by the input's size.
    pub fn validate(&self) -> Result<(), GenError> {
        self.check_size()?;
        self.validate_except_size()
    }

    /// [`Grid::validate`] without the bus-count limit [`limits::MAX_BUSES`] (for importers,
    /// which write grids larger than today's dense stages take).
    pub fn validate_except_size(&self) -> Result<(), GenError> {
        self.validate_system()?;
        let buses = self.validate_buses()?;
        self.validate_branches(&buses)?;
        self.validate_injections(&buses)?;
        self.validate_generators(&buses)?;
        self.validate_static_generators(&buses)?;
        self.validate_shared_buses()?;
        self.validate_hvdc(&buses)?;
        self.validate_operating_point()?;
        self.validate_controller()?;
        self.measurement.validate(self)?;
        self.check_connected()?;
        Ok(())
    }

    /// Largest |P| or |Q| of an injection, MW or MVAr ([`limits::MAX_POWER_PU`] × base).
    fn max_power(&self) -> f64 {
        limits::MAX_POWER_PU * self.system.base_mva
    }

    fn check_size(&self) -> Result<(), GenError> {
        if self.buses.len() > limits::MAX_BUSES {
            return Err(GenError::invalid(
                "grid",
                "buses",
                format!("{} buses", self.buses.len()),
                format!(
                    "at most {} buses (the bound of the sparse power flow and Kron reduction)",
                    limits::MAX_BUSES
                ),
            ));
        }
        Ok(())
    }

    fn validate_system(&self) -> Result<(), GenError> {
        in_range(
            "system",
            "base_mva",
            self.system.base_mva,
            limits::BASE_MVA,
            "MVA",
        )?;
        in_range("system", "f_hz", self.system.f_hz, limits::F_HZ, "Hz")
    }

    /// Unique ids and their nominal voltages; returns the set of bus ids.
    fn validate_buses(&self) -> Result<BTreeSet<u32>, GenError> {
        if self.buses.is_empty() {
            return Err(GenError::invalid(
                "grid",
                "buses",
                "[]",
                "at least one bus is needed",
            ));
        }
        let mut seen = BTreeSet::new();
        for (k, b) in self.buses.iter().enumerate() {
            if !seen.insert(b.id) {
                return Err(GenError::invalid(
                    format!("buses[{k}]"),
                    "id",
                    b.id,
                    "duplicate bus id",
                ));
            }
            if let Some(kv) = b.base_kv {
                let el = format!("buses[{k}] (bus {})", b.id);
                in_range(&el, "base_kv", kv, limits::BASE_KV, "kV")?;
            }
        }
        Ok(seen)
    }

    fn validate_branches(&self, buses: &BTreeSet<u32>) -> Result<(), GenError> {
        for (k, l) in self.lines.iter().enumerate() {
            let el = format!("lines[{k}] ({}-{})", l.from, l.to);
            bus_ref(buses, &el, "from", l.from)?;
            bus_ref(buses, &el, "to", l.to)?;
            if l.from == l.to {
                return Err(GenError::invalid(
                    &el,
                    "to",
                    l.to,
                    "a line from a bus to itself",
                ));
            }
            in_range(&el, "r_pu", l.r_pu, limits::IMPEDANCE_PU, "pu")?;
            series_reactance(&el, "x_pu", l.x_pu)?;
            let b_max = limits::MAX_LINE_CHARGING_PU;
            in_range(&el, "b_pu", l.b_pu, (-b_max, b_max), "pu")?;
            if l.circuits == 0 || l.circuits > limits::MAX_CIRCUITS {
                return Err(GenError::invalid(
                    &el,
                    "circuits",
                    l.circuits,
                    format!("must be between 1 and {}", limits::MAX_CIRCUITS),
                ));
            }
        }
        for (k, t) in self.transformers.iter().enumerate() {
            let el = format!("transformers[{k}] ({}-{})", t.from, t.to);
            bus_ref(buses, &el, "from", t.from)?;
            bus_ref(buses, &el, "to", t.to)?;
            if t.from == t.to {
                return Err(GenError::invalid(
                    &el,
                    "to",
                    t.to,
                    "a transformer from a bus to itself",
                ));
            }
            in_range(&el, "r_pu", t.r_pu, limits::TRANSFORMER_R_PU, "pu")?;
            series_reactance(&el, "x_pu", t.x_pu)?;
            if t.r_pu < 0.0 && t.r_pu.abs() > t.x_pu.abs() {
                return Err(GenError::invalid(
                    &el,
                    "r_pu",
                    show_value(t.r_pu),
                    format!(
                        "a negative resistance (a three-winding star branch) must be smaller in magnitude than |x_pu| = {}",
                        t.x_pu.abs()
                    ),
                ));
            }
            in_range(&el, "s_mva", t.s_mva, limits::RATING_MVA, "MVA")?;
            in_range(&el, "tap_pu", t.tap_pu, limits::TAP_PU, "pu")?;
            in_range(&el, "shift_deg", t.shift_deg, limits::ANGLE_DEG, "degrees")?;
            let b_max = limits::MAX_LINE_CHARGING_PU;
            in_range(&el, "b_pu", t.b_pu, (-b_max, b_max), "pu")?;
        }
        Ok(())
    }

    fn validate_injections(&self, buses: &BTreeSet<u32>) -> Result<(), GenError> {
        let p_max = self.max_power();
        for (k, l) in self.loads.iter().enumerate() {
            let el = format!("loads[{k}] (bus {})", l.bus);
            bus_ref(buses, &el, "bus", l.bus)?;
            power(&el, "p_mw", l.p_mw, p_max, "MW")?;
            power(&el, "q_mvar", l.q_mvar, p_max, "MVAr")?;
        }
        for (k, s) in self.shunts.iter().enumerate() {
            let el = format!("shunts[{k}] (bus {})", s.bus);
            bus_ref(buses, &el, "bus", s.bus)?;
            power(&el, "q_mvar", s.q_mvar, p_max, "MVAr")?;
            power(&el, "p_mw", s.p_mw, p_max, "MW")?;
        }
        Ok(())
    }

    fn validate_generators(&self, buses: &BTreeSet<u32>) -> Result<(), GenError> {
        if self.generators.is_empty() {
            return Err(GenError::invalid(
                "grid",
                "generators",
                "[]",
                "at least one machine is needed",
            ));
        }
        let p_max = self.max_power();
        let mut gen_ids = BTreeSet::new();
        for (k, g) in self.generators.iter().enumerate() {
            let el = format!("generators[{k}] ({})", g.id);
            if !gen_ids.insert(g.id.clone()) {
                return Err(GenError::invalid(
                    &el,
                    "id",
                    &g.id,
                    "duplicate generator id",
                ));
            }
            bus_ref(buses, &el, "bus", g.bus)?;
            in_range(&el, "s_mva", g.s_mva, limits::RATING_MVA, "MVA")?;
            in_range(&el, "h_s", g.h_s, limits::INERTIA_S, "s")?;
            in_range(&el, "d_pu", g.d_pu, limits::DAMPING_PU, "pu")?;
            in_range(&el, "ra_pu", g.ra_pu, limits::IMPEDANCE_PU, "pu")?;
            if !g.is_stiff() {
                reactance(&el, "xd_prime_pu", g.xd_prime_pu)?;
            }
            power(&el, "p_mw", g.p_mw, p_max, "MW")?;
            in_range(&el, "v_set_pu", g.v_set_pu, limits::V_SET_PU, "pu")?;
            in_range(&el, "angle_deg", g.angle_deg, limits::ANGLE_DEG, "degrees")?;
            ext::q_limits(&el, g.q_min_mvar, g.q_max_mvar, p_max)?;
        }
        let slacks: Vec<&Generator> = self.generators.iter().filter(|g| g.slack).collect();
        if slacks.len() != 1 {
            let ids: Vec<&str> = slacks.iter().map(|g| g.id.as_str()).collect();
            return Err(GenError::invalid(
                "generators",
                "slack",
                format!("{} slack machines {:?}", slacks.len(), ids),
                "exactly one generator must have \"slack\": true",
            ));
        }
        Ok(())
    }

    fn validate_hvdc(&self, buses: &BTreeSet<u32>) -> Result<(), GenError> {
        let p_max = self.max_power();
        let mut link_ids = BTreeSet::new();
        let mut conv_buses = BTreeMap::new();
        for (k, h) in self.hvdc.iter().enumerate() {
            let el = format!("hvdc[{k}] ({})", h.id);
            if !link_ids.insert(h.id.clone()) {
                return Err(GenError::invalid(&el, "id", &h.id, "duplicate link id"));
            }
            bus_ref(buses, &el, "from_bus", h.from_bus)?;
            bus_ref(buses, &el, "to_bus", h.to_bus)?;
            if h.from_bus == h.to_bus {
                return Err(GenError::invalid(
                    &el,
                    "to_bus",
                    h.to_bus,
                    "both converters at the same bus",
                ));
            }
            for (field, bus) in [("from_bus", h.from_bus), ("to_bus", h.to_bus)] {
                if let Some(other) = conv_buses.insert(bus, h.id.clone()) {
                    return Err(GenError::invalid(
                        &el,
                        field,
                        bus,
                        format!("link {other} already has a converter at this bus"),
                    ));
                }
                if let Some(g) = self
                    .generators
                    .iter()
                    .find(|g| g.bus == bus && g.is_stiff())
                {
                    return Err(GenError::invalid(
                        &el,
                        field,
                        bus,
                        format!(
                            "bus is the EMF node of stiff source {}; put the converter on a network bus",
                            g.id
                        ),
                    ));
                }
            }
            in_range(
                &el,
                "i_ac_max_pu",
                h.i_ac_max_pu,
                limits::CONVERTER_CURRENT_PU,
                "pu",
            )?;
            in_range(&el, "u_dc_pu", h.u_dc_pu, limits::U_DC_PU, "pu")?;
            in_range(
                &el,
                "i_dc_max_pu",
                h.i_dc_max_pu,
                limits::CONVERTER_CURRENT_PU,
                "pu",
            )?;
            in_range(
                &el,
                "z_r_pu",
                h.z_r_pu,
                limits::CONVERTER_IMPEDANCE_PU,
                "pu",
            )?;
            in_range(
                &el,
                "z_x_pu",
                h.z_x_pu,
                limits::CONVERTER_IMPEDANCE_PU,
                "pu",
            )?;
            power(&el, "p_mw", h.p_mw, p_max, "MW")?;
            power(&el, "q_from_mvar", h.q_from_mvar, p_max, "MVAr")?;
            power(&el, "q_to_mvar", h.q_to_mvar, p_max, "MVAr")?;
            h.validate_dc(&el)?;
        }
        crate::grid_ac_voltage::validate(self, p_max)?;
        Ok(())
    }

    fn validate_operating_point(&self) -> Result<(), GenError> {
        let OperatingPointSpec::Explicit {
            theta_rad,
            theta_dot_rad_s,
            i_re_pu,
            i_im_pu,
        } = &self.operating_point
        else {
            return Ok(());
        };
        let el = "operating_point (explicit)";
        let ng = self.generators.len();
        let nh = self.n_converters();
        let pi = std::f64::consts::PI;
        len_check(el, "theta_rad", theta_rad, ng, "one per generator")?;
        entries_within(el, "theta_rad", theta_rad, |_| pi, "rad")?;
        if let Some(td) = theta_dot_rad_s {
            len_check(el, "theta_dot_rad_s", td, ng, "one per generator")?;
            let speed = limits::SPEED_PLAUSIBLE_PU * self.omega_s();
            entries_within(el, "theta_dot_rad_s", td, |_| speed, "rad/s")?;
        }
        // |I| of each end within a multiple of its link's AC current rating.
        let rating = |m: usize| {
            self.hvdc
                .get(m / 2)
                .map(|h| limits::CURRENT_RATING_MULTIPLE * h.i_ac_max_pu)
                .unwrap_or(0.0)
        };
        len_check(el, "i_re_pu", i_re_pu, nh, "one per converter end")?;
        entries_within(el, "i_re_pu", i_re_pu, rating, "pu")?;
        len_check(el, "i_im_pu", i_im_pu, nh, "one per converter end")?;
        entries_within(el, "i_im_pu", i_im_pu, rating, "pu")?;
        Ok(())
    }

    /// The controller section: ranges of every field that does not depend on the model
    /// ([`crate::constraints::validate_spec`]), then those that depend on the rest of the grid.
    fn validate_controller(&self) -> Result<(), GenError> {
        let spec = &self.controller;
        crate::constraints::validate_spec(spec, self.omega_s())?;
        let c = &spec.constraints;
        let el = "controller.constraints";
        if let Some(limit) = c.current_box_pu {
            let largest = self.hvdc.iter().map(|h| h.i_ac_max_pu).fold(0.0, f64::max);
            if !self.hvdc.is_empty() {
                let hi = limits::CURRENT_RATING_MULTIPLE * largest;
                in_range(
                    el,
                    "current_box_pu",
                    limit,
                    (limits::MIN_CURRENT_BOX_PU, hi),
                    &format!(
                        "pu ({}× the largest converter rating i_ac_max_pu = {largest})",
                        limits::CURRENT_RATING_MULTIPLE
                    ),
                )?;
            }
        }
        if let Some(rho) = c.angle_penalty
            && c.angle_max_rad.is_none()
        {
            return Err(GenError::invalid(
                el,
                "angle_penalty",
                rho,
                "there is no angle bound to penalise: set `angle_max_rad` or remove `angle_penalty`",
            ));
        }
        if let Some(rho) = c.voltage_penalty
            && c.voltage_polygon_facets.is_none()
        {
            return Err(GenError::invalid(
                el,
                "voltage_penalty",
                rho,
                "there is no voltage polygon to penalise: set `voltage_polygon_facets` or remove `voltage_penalty`",
            ));
        }
        Ok(())
    }

    /// Union-find over lines and transformers; an error listing the islands if there is more than one.
    fn check_connected(&self) -> Result<(), GenError> {
        let index = self.bus_index();
        let mut parent: Vec<usize> = (0..self.buses.len()).collect();
        fn root(parent: &mut [usize], mut i: usize) -> usize {
            while let Some(&p) = parent.get(i) {
                if p == i {
                    break;
                }
                let gp = parent.get(p).copied().unwrap_or(p);
                if let Some(slot) = parent.get_mut(i) {
                    *slot = gp;
                }
                i = p;
            }
            i
        }
        let branches = self
            .lines
            .iter()
            .map(|l| (l.from, l.to))
            .chain(self.transformers.iter().map(|t| (t.from, t.to)));
        for (a, b) in branches {
            if let (Some(&ia), Some(&ib)) = (index.get(&a), index.get(&b)) {
                let (ra, rb) = (root(&mut parent, ia), root(&mut parent, ib));
                if let Some(slot) = parent.get_mut(ra) {
                    *slot = rb;
                }
            }
        }
        let mut islands: BTreeMap<usize, Vec<u32>> = BTreeMap::new();
        for (k, b) in self.buses.iter().enumerate() {
            let r = root(&mut parent, k);
            islands.entry(r).or_default().push(b.id);
        }
        if islands.len() > 1 {
            let mut list: Vec<Vec<u32>> = islands.into_values().collect();
            list.sort();
            return Err(GenError::Islands { islands: list });
        }
        Ok(())
    }
}

/// A limit as it reads best in a message: plain for ordinary magnitudes, else exponent form.
pub fn show_limit(v: f64) -> String {
    if v == 0.0 || (1e-3..1e5).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// A value as it reads best in a message: plain for ordinary magnitudes (so 0.001 and
/// -900 read as written), else exponent form (1e300, not 301 digits).
pub fn show_value(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || (1e-6..1e15).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// `lo ≤ v ≤ hi` (and finite), else an error naming the range and its unit (which may
/// carry a reason in parentheses).
pub(crate) fn in_range(
    el: &str,
    field: &'static str,
    v: f64,
    (lo, hi): (f64, f64),
    unit: &str,
) -> Result<(), GenError> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        return Ok(());
    }
    let hint = if v > 0.0 && v < lo && v < 1e-300 {
        " (a value that underflows, e.g. 1e-400, is 0)"
    } else {
        ""
    };
    Err(GenError::invalid(
        el,
        field,
        show_value(v),
        format!(
            "must be between {} and {} {unit}{hint}",
            show_limit(lo),
            show_limit(hi)
        ),
    ))
}

/// |v| ≤ max (MW or MVAr), max = [`limits::MAX_POWER_PU`] × `base_mva`.
fn power(el: &str, field: &'static str, v: f64, max: f64, unit: &str) -> Result<(), GenError> {
    in_range(
        el,
        field,
        v,
        (-max, max),
        &format!("{unit} ({} pu on the system base)", limits::MAX_POWER_PU),
    )
}

fn bus_ref(buses: &BTreeSet<u32>, el: &str, field: &'static str, id: u32) -> Result<(), GenError> {
    if buses.contains(&id) {
        Ok(())
    } else {
        Err(GenError::invalid(el, field, id, "no bus with this id"))
    }
}

/// A branch's series reactance: either sign (negative: a series capacitor), but
/// |x| ≥ [`MIN_REACTANCE_PU`] (a zero-impedance branch is singular: merge its buses).
fn series_reactance(el: &str, field: &'static str, v: f64) -> Result<(), GenError> {
    let hi = limits::IMPEDANCE_PU.1;
    if v.is_finite() && (MIN_REACTANCE_PU..=hi).contains(&v.abs()) {
        Ok(())
    } else {
        Err(GenError::invalid(
            el,
            field,
            show_value(v),
            format!(
                "reactance must be between {MIN_REACTANCE_PU:e} and {hi} pu in magnitude (negative for a series capacitor; a zero-impedance branch is singular: merge its two buses)"
            ),
        ))
    }
}

fn reactance(el: &str, field: &'static str, v: f64) -> Result<(), GenError> {
    if v.is_finite() && (MIN_REACTANCE_PU..=limits::IMPEDANCE_PU.1).contains(&v) {
        Ok(())
    } else {
        Err(GenError::invalid(
            el,
            field,
            show_value(v),
            format!(
                "reactance must be between {MIN_REACTANCE_PU:e} and {} pu",
                limits::IMPEDANCE_PU.1
            ),
        ))
    }
}

/// Every entry k of `v` within ±max(k).
fn entries_within(
    el: &str,
    field: &'static str,
    v: &[f64],
    max: impl Fn(usize) -> f64,
    unit: &str,
) -> Result<(), GenError> {
    for (k, x) in v.iter().enumerate() {
        let m = max(k);
        if x.is_nan() || x.abs() > m {
            return Err(GenError::invalid(
                el,
                field,
                format!("[{k}] = {}", show_value(*x)),
                format!(
                    "must be between -{} and {} {unit}",
                    show_limit(m),
                    show_limit(m)
                ),
            ));
        }
    }
    Ok(())
}

fn len_check(
    el: &str,
    field: &'static str,
    v: &[f64],
    n: usize,
    what: &str,
) -> Result<(), GenError> {
    if v.len() != n {
        return Err(GenError::invalid(
            el,
            field,
            format!("{} values", v.len()),
            format!("expected {n} ({what})"),
        ));
    }
    for (k, x) in v.iter().enumerate() {
        if !x.is_finite() {
            return Err(GenError::invalid(
                el,
                field,
                format!("[{k}] = {x}"),
                "must be finite",
            ));
        }
    }
    Ok(())
}
