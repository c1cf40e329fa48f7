//! AC-voltage control of a converter end (`hvdc[].ac_voltage_from`, `ac_voltage_to`): the
//! converter holds the |V| of its bus at a set-point with its reactive power, within
//! limits, as PSS/E's VSC MODE 1 does.
//!
//! In the power flow the end's bus is a PV bus whose reactive generation is the
//! converter's ([`with_converter_regulators`] adds one PV static generator per such end,
//! P = 0, for [`crate::powerflow_limits::solve`], which enforces its limits with the same
//! PV→PQ switching as for machines; [`move_to_converters`] gives its Q back to the
//! converter). The operating point's converter current I_h,ss = conj(S_h / V_h) then
//! carries that Q. In the dynamics nothing changes: the converter current is the MPC's
//! input, so the voltage control is the operating point's, not a closed loop of the plant.

use serde::{Deserialize, Serialize};

use crate::error::GenError;
use crate::grid::{Grid, StaticGenerator, in_range};
use crate::network::C64;
use crate::powerflow::PowerFlow;

/// The ranges of the keys.
pub mod limits {
    /// `v_set_pu`, pu.
    pub const V_SET_PU: (f64, f64) = (0.5, 1.5);
}

/// One converter end's AC-voltage control.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AcVoltageControl {
    /// |V| set-point of the converter's bus, pu.
    pub v_set_pu: f64,
    /// Least reactive injection into the network, MVAr (default: unlimited).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q_min_mvar: Option<f64>,
    /// Largest reactive injection into the network, MVAr (default: unlimited).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q_max_mvar: Option<f64>,
}

/// The id of the PV static generator that stands for one end in the power flow
/// (`<link id>#from-ac-voltage`; [`validate`] refuses a static generator of the file with
/// that id).
fn regulator_id(link_id: &str, end: &str) -> String {
    format!("{link_id}#{end}-ac-voltage")
}

/// Check the `ac_voltage_*` keys of every link (`p_max_mvar`: the largest power accepted).
pub fn validate(grid: &Grid, p_max_mvar: f64) -> Result<(), GenError> {
    for (k, h) in grid.hvdc.iter().enumerate() {
        let ends = [
            (
                "ac_voltage_from",
                &h.ac_voltage_from,
                h.q_from_mvar,
                "q_from_mvar",
            ),
            ("ac_voltage_to", &h.ac_voltage_to, h.q_to_mvar, "q_to_mvar"),
        ];
        for (key, control, q_sched, q_key) in ends {
            let Some(c) = control else { continue };
            let el = format!("hvdc[{k}] ({}).{key}", h.id);
            in_range(&el, "v_set_pu", c.v_set_pu, limits::V_SET_PU, "pu")?;
            for (field, q) in [("q_min_mvar", c.q_min_mvar), ("q_max_mvar", c.q_max_mvar)] {
                if let Some(q) = q {
                    in_range(&el, field, q, (-p_max_mvar, p_max_mvar), "MVAr")?;
                }
            }
            if let (Some(lo), Some(hi)) = (c.q_min_mvar, c.q_max_mvar)
                && lo > hi
            {
                return Err(GenError::Invalid {
                    element: el,
                    field: "q_min_mvar",
                    value: format!("{lo}"),
                    reason: format!("above q_max_mvar = {hi}"),
                });
            }
            if q_sched != 0.0 {
                return Err(GenError::Invalid {
                    element: format!("hvdc[{k}] ({})", h.id),
                    field: q_key,
                    value: format!("{q_sched}"),
                    reason: format!(
                        "a scheduled reactive injection at an end under `{key}`: the power flow sets it (leave it 0 or remove `{key}`)"
                    ),
                });
            }
        }
    }
    for (m, _, end, _) in regulated_ends(grid) {
        let link = &grid.hvdc[m / 2];
        let id = regulator_id(&link.id, end);
        if let Some(k) = grid.static_generators.iter().position(|u| u.id == id) {
            return Err(GenError::Invalid {
                element: format!("static_generators[{k}]"),
                field: "id",
                value: id,
                reason: format!(
                    "reserved for the AC-voltage control of link {} in the power flow",
                    link.id
                ),
            });
        }
    }
    Ok(())
}

/// The converter ends under AC-voltage control: (end index m in [`Grid::converter_bus`]
/// order, bus id, `"from"` or `"to"`, control).
fn regulated_ends(grid: &Grid) -> Vec<(usize, u32, &'static str, &AcVoltageControl)> {
    let mut out = Vec::new();
    for (k, h) in grid.hvdc.iter().enumerate() {
        if let Some(c) = &h.ac_voltage_from {
            out.push((2 * k, h.from_bus, "from", c));
        }
        if let Some(c) = &h.ac_voltage_to {
            out.push((2 * k + 1, h.to_bus, "to", c));
        }
    }
    out
}

/// Whether any converter end is under AC-voltage control.
pub fn any(grid: &Grid) -> bool {
    grid.hvdc
        .iter()
        .any(|h| h.ac_voltage_from.is_some() || h.ac_voltage_to.is_some())
}

/// The grid for the power flow: one PV static generator (P = 0, the end's set-point and
/// reactive limits, rated at the converter's current limit at 1 pu) at the bus of each
/// end under AC-voltage control, appended after the file's static generators.
pub fn with_converter_regulators(grid: &Grid) -> Grid {
    let mut g = grid.clone();
    let base = grid.system.base_mva;
    for (m, bus, end, c) in regulated_ends(grid) {
        let link = &grid.hvdc[m / 2];
        g.static_generators.push(StaticGenerator {
            id: regulator_id(&link.id, end),
            bus,
            p_mw: 0.0,
            q_mvar: 0.0,
            v_set_pu: Some(c.v_set_pu),
            s_mva: Some(link.i_ac_max_pu * base),
            q_min_mvar: c.q_min_mvar,
            q_max_mvar: c.q_max_mvar,
            status: true,
        });
    }
    g
}

/// The power flow of [`with_converter_regulators`]`(grid)` as one of `grid`: the appended
/// static generators' reactive output moves into the converter ends' `converter_s_pu`
/// (their active output is the power flow's residual at a PV bus, zero to its tolerance,
/// and is dropped).
pub fn move_to_converters(grid: &Grid, mut pf: PowerFlow) -> PowerFlow {
    let n_file = grid.static_generators.len();
    for ((m, _, _, _), s) in regulated_ends(grid)
        .into_iter()
        .zip(pf.static_s_pu.iter().skip(n_file))
    {
        if let Some(c) = pf.converter_s_pu.get_mut(m) {
            *c += C64::new(0.0, s.im);
        }
    }
    pf.static_s_pu.truncate(n_file);
    pf
}
