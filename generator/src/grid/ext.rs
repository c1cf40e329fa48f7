//! grid.json keys for real grids: static generators (units without machine data), the
//! in-service `status` of every element, PV reactive limits, and the checks of buses that
//! several units share. Documented in `docs/grid-json.md`.

use std::collections::{BTreeMap, BTreeSet};

use serde::{Deserialize, Serialize};

use super::{Grid, bus_ref, in_range, limits, power};
use crate::error::GenError;

/// Default of every `status`: in service.
pub(super) fn in_service() -> bool {
    true
}

/// True for an in-service element (whose `status` is then not written).
pub(super) fn is_in_service(status: &bool) -> bool {
    *status
}

/// True for 0 (a default that is not written).
pub(super) fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// Two voltage set-points at one bus closer than this, pu, are the same.
pub const V_SET_AGREEMENT_PU: f64 = 1e-9;

/// A generating unit without machine data (e.g. a wind farm, or a unit a DYR file does
/// not describe). In the power flow: a PV injection when `v_set_pu` is given, else a PQ
/// injection at (`p_mw`, `q_mvar`). In the dynamic model: a negative constant-impedance
/// load at its power-flow P, Q.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StaticGenerator {
    /// Unique id (among generators and static generators).
    pub id: String,
    /// Bus id.
    pub bus: u32,
    /// Generated active power, MW.
    pub p_mw: f64,
    /// Generated reactive power of a PQ unit, MVAr (default 0; ignored when `v_set_pu` is given).
    #[serde(default)]
    pub q_mvar: f64,
    /// Voltage set-point, pu: the unit regulates its bus (PV) when given (default none: PQ).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub v_set_pu: Option<f64>,
    /// Rating, MVA, used to share a PV bus's reactive power (default: the system base).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub s_mva: Option<f64>,
    /// Smallest reactive output of a PV unit, MVAr (default none: unlimited).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q_min_mvar: Option<f64>,
    /// Largest reactive output of a PV unit, MVAr (default none: unlimited).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q_max_mvar: Option<f64>,
    /// In service (default true).
    #[serde(default = "in_service", skip_serializing_if = "is_in_service")]
    pub status: bool,
}

/// `q_min_mvar ≤ q_max_mvar`, each within ±`p_max`.
pub(super) fn q_limits(
    el: &str,
    q_min: Option<f64>,
    q_max: Option<f64>,
    p_max: f64,
) -> Result<(), GenError> {
    if let Some(q) = q_min {
        power(el, "q_min_mvar", q, p_max, "MVAr")?;
    }
    if let Some(q) = q_max {
        power(el, "q_max_mvar", q, p_max, "MVAr")?;
    }
    if let (Some(lo), Some(hi)) = (q_min, q_max)
        && lo > hi
    {
        return Err(GenError::invalid(
            el,
            "q_max_mvar",
            super::show_value(hi),
            format!("must not be below q_min_mvar = {}", super::show_value(lo)),
        ));
    }
    Ok(())
}

fn out_of_service_bus(el: String, field: &'static str, bus: u32) -> GenError {
    GenError::invalid(
        el,
        field,
        bus,
        "the bus is out of service (`status`: false): take this element out of service too, or the bus into service",
    )
}

impl Grid {
    /// The grid with every out-of-service element (`status`: false) dropped, in file
    /// order otherwise. An in-service element at an out-of-service bus is an error.
    pub fn in_service(mut self) -> Result<Grid, GenError> {
        let out: BTreeSet<u32> = self
            .buses
            .iter()
            .filter(|b| !b.status)
            .map(|b| b.id)
            .collect();
        let check = |el: &dyn Fn() -> String, field: &'static str, bus: u32| {
            if out.contains(&bus) {
                Err(out_of_service_bus(el(), field, bus))
            } else {
                Ok(())
            }
        };
        for (k, l) in self.lines.iter().enumerate().filter(|(_, l)| l.status) {
            let el = || format!("lines[{k}] ({}-{})", l.from, l.to);
            check(&el, "from", l.from)?;
            check(&el, "to", l.to)?;
        }
        for (k, t) in self
            .transformers
            .iter()
            .enumerate()
            .filter(|(_, t)| t.status)
        {
            let el = || format!("transformers[{k}] ({}-{})", t.from, t.to);
            check(&el, "from", t.from)?;
            check(&el, "to", t.to)?;
        }
        for (k, l) in self.loads.iter().enumerate().filter(|(_, l)| l.status) {
            check(&|| format!("loads[{k}] (bus {})", l.bus), "bus", l.bus)?;
        }
        for (k, s) in self.shunts.iter().enumerate().filter(|(_, s)| s.status) {
            check(&|| format!("shunts[{k}] (bus {})", s.bus), "bus", s.bus)?;
        }
        for (k, g) in self.generators.iter().enumerate().filter(|(_, g)| g.status) {
            check(&|| format!("generators[{k}] ({})", g.id), "bus", g.bus)?;
        }
        for (k, g) in self
            .static_generators
            .iter()
            .enumerate()
            .filter(|(_, g)| g.status)
        {
            check(
                &|| format!("static_generators[{k}] ({})", g.id),
                "bus",
                g.bus,
            )?;
        }
        for (k, h) in self.hvdc.iter().enumerate().filter(|(_, h)| h.status) {
            let el = || format!("hvdc[{k}] ({})", h.id);
            check(&el, "from_bus", h.from_bus)?;
            check(&el, "to_bus", h.to_bus)?;
        }
        self.buses.retain(|b| b.status);
        self.lines.retain(|l| l.status);
        self.transformers.retain(|t| t.status);
        self.loads.retain(|l| l.status);
        self.shunts.retain(|s| s.status);
        self.generators.retain(|g| g.status);
        self.static_generators.retain(|g| g.status);
        self.hvdc.retain(|h| h.status);
        Ok(self)
    }

    pub(super) fn validate_static_generators(&self, buses: &BTreeSet<u32>) -> Result<(), GenError> {
        let p_max = self.max_power();
        let mut ids: BTreeSet<&str> = self.generators.iter().map(|g| g.id.as_str()).collect();
        for (k, u) in self.static_generators.iter().enumerate() {
            let el = format!("static_generators[{k}] ({})", u.id);
            if !ids.insert(u.id.as_str()) {
                return Err(GenError::invalid(
                    &el,
                    "id",
                    &u.id,
                    "duplicate id (generators and static generators share one id space)",
                ));
            }
            bus_ref(buses, &el, "bus", u.bus)?;
            power(&el, "p_mw", u.p_mw, p_max, "MW")?;
            power(&el, "q_mvar", u.q_mvar, p_max, "MVAr")?;
            if let Some(v) = u.v_set_pu {
                in_range(&el, "v_set_pu", v, limits::V_SET_PU, "pu")?;
            }
            if let Some(s) = u.s_mva {
                in_range(&el, "s_mva", s, limits::RATING_MVA, "MVA")?;
            }
            q_limits(&el, u.q_min_mvar, u.q_max_mvar, p_max)?;
        }
        Ok(())
    }

    /// Units sharing a bus: a stiff source (X'd = Ra = 0) is alone at its bus, and every
    /// voltage-regulating unit at a bus has the same `v_set_pu`.
    pub(super) fn validate_shared_buses(&self) -> Result<(), GenError> {
        let mut machines_at: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
        for (k, g) in self.generators.iter().enumerate() {
            machines_at.entry(g.bus).or_default().push(k);
        }
        for (k, g) in self.generators.iter().enumerate() {
            let others = machines_at.get(&g.bus).map(|v| v.len()).unwrap_or(0);
            if g.is_stiff() && others > 1 {
                return Err(GenError::invalid(
                    format!("generators[{k}] ({})", g.id),
                    "xd_prime_pu",
                    0,
                    format!(
                        "a stiff source (X'd = Ra = 0) must be alone at its bus; bus {} has {others} machines",
                        g.bus
                    ),
                ));
            }
        }
        let mut set_at: BTreeMap<u32, (String, f64)> = BTreeMap::new();
        let regulating = self
            .generators
            .iter()
            .enumerate()
            .map(|(k, g)| {
                (
                    format!("generators[{k}] ({})", g.id),
                    &g.id,
                    g.bus,
                    g.v_set_pu,
                )
            })
            .chain(
                self.static_generators
                    .iter()
                    .enumerate()
                    .filter_map(|(k, u)| {
                        u.v_set_pu.map(|v| {
                            (
                                format!("static_generators[{k}] ({})", u.id),
                                &u.id,
                                u.bus,
                                v,
                            )
                        })
                    }),
            );
        for (el, id, bus, v) in regulating {
            match set_at.get(&bus) {
                Some((first, v0)) if (v - v0).abs() > V_SET_AGREEMENT_PU => {
                    return Err(GenError::invalid(
                        el,
                        "v_set_pu",
                        super::show_value(v),
                        format!(
                            "{first} at the same bus {bus} regulates it to {} pu: units at one bus share one set-point",
                            super::show_value(*v0)
                        ),
                    ));
                }
                Some(_) => {}
                None => {
                    set_at.insert(bus, (id.clone(), v));
                }
            }
        }
        Ok(())
    }
}
