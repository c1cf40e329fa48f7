//! PSS/E RAW (+ DYR) → the elements of a grid: bus numbering, per-unit conversions,
//! transformer windings, jumpers and statuses.
//!
//! In: a [`RawCase`] (and optionally [`DyrData`]). Out: [`PsseNetwork`], the in-service
//! network in grid.json's units (MW, MVAr, pu on the system base, degrees) and the notes
//! of what was dropped, approximated or defaulted. Conversions (PSS/E manual, "Power Flow
//! Raw Data File Contents"):
//! - Loads: PL + jQL constant power; IP + jIQ (constant current) as constant power at the
//!   stored |V| (approximated, noted); YP − jYQ (constant admittance at 1 pu) as a shunt.
//! - Fixed shunts GL + jBL and switched shunts at BINIT (their control is not modelled).
//! - Line shunts GI + jBI, GJ + jBJ as bus shunts; a branch with R = 0 and |X| ≤
//!   [`ZERO_IMPEDANCE_PU`] (and a closed v34+ switching device) is a jumper: its buses
//!   are merged into the smallest bus number, its charging added as a shunt.
//! - Transformers: each winding k has the ratio t_k = W_k / V_k (W_k the winding voltage
//!   in kV from CW, V_k the bus base kV) and the angle ANG_k; the impedance (CZ) is
//!   brought to the system base and the bus voltage base with the winding's nominal kV
//!   (NOMV, the bus base when 0). A two-winding transformer i —t1:1— Z —1:t2— j is the
//!   from-side tap t1/t2 ∠ANG1 with Z·t2² (exact). Three windings: a star bus, one
//!   branch per winding with Z1 = (Z12 + Z31 − Z23)/2 and its cyclic permutations.
//!   Magnetising admittance (CM) is a shunt at the winding-1 bus (the star bus for three
//!   windings). An impedance below [`ZERO_IMPEDANCE_PU`] is raised to it (noted). A
//!   winding with TAB ≠ 0 has its impedance scaled by that impedance correction table
//!   ([`super::psse_impedance`]). A transformer (or star branch) with |Z| ≤ THRSHZ is
//!   PSS/E's zero-impedance branch: ratio, shift and magnetising admittance not applied
//!   (see [`zero_impedance_transformer_note`] for the evidence).
//! - Generators at load buses (IDE 1) are out of service, as in PSS/E's power flow.
//! - Two-terminal DC lines: constant loads at their converter buses from the LCC
//!   equations at the stored voltages ([`super::psse_lcc`]).

use std::collections::{BTreeMap, BTreeSet};

use thiserror::Error;

use super::dyr::{DyrData, MachineModel};
use super::psse_raw::{RawCase, RawTransformer};

/// PSS/E's default zero-impedance threshold THRSHZ, pu.
pub const ZERO_IMPEDANCE_PU: f64 = 1e-4;

/// The RAW data refers to something that does not exist, or DYR and RAW disagree.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum PsseError {
    /// A record refers to a bus that is not in BUS DATA.
    #[error(
        "{file}:{line}: {section} record {index}: field {field} = {value}: no such bus in BUS DATA"
    )]
    MissingBus {
        /// RAW file.
        file: String,
        /// Line.
        line: usize,
        /// Section.
        section: &'static str,
        /// 1-based index in the section.
        index: usize,
        /// Field (I, J, K, IBUS...).
        field: &'static str,
        /// The bus number.
        value: u32,
    },
    /// A DYR machine record for a generator not in GENERATOR DATA.
    #[error("{file}:{line}: {model} for bus {bus}, id {id:?}: no such generator in the RAW file")]
    MissingGenerator {
        /// DYR file.
        file: String,
        /// Line.
        line: usize,
        /// Model.
        model: &'static str,
        /// IBUS.
        bus: u32,
        /// ID.
        id: String,
    },
    /// The case cannot be turned into a grid (no swing bus, bad bases...).
    #[error("{file}: {reason}")]
    Case {
        /// RAW file.
        file: String,
        /// What is wrong.
        reason: String,
    },
}

/// A bus of the imported network (after merging jumpers).
#[derive(Clone, Debug, PartialEq)]
pub struct NetBus {
    /// Bus number.
    pub id: u32,
    /// Name.
    pub name: String,
    /// Base kV (None when the file gives 0).
    pub base_kv: Option<f64>,
    /// Stored power-flow voltage, pu and degrees.
    pub stored_v: (f64, f64),
}

/// A π line on the system base.
#[derive(Clone, Debug, PartialEq)]
pub struct NetLine {
    /// From bus.
    pub from: u32,
    /// To bus.
    pub to: u32,
    /// R, pu.
    pub r_pu: f64,
    /// X, pu (negative: series capacitor).
    pub x_pu: f64,
    /// Total charging B, pu.
    pub b_pu: f64,
}

/// A transformer branch on the system base: from-side tap `tap_pu` ∠ `shift_deg`.
#[derive(Clone, Debug, PartialEq)]
pub struct NetTransformer {
    /// From (tapped) bus.
    pub from: u32,
    /// To bus.
    pub to: u32,
    /// R, pu on the system base.
    pub r_pu: f64,
    /// X, pu on the system base.
    pub x_pu: f64,
    /// |t|, pu.
    pub tap_pu: f64,
    /// ∠t, degrees.
    pub shift_deg: f64,
}

/// A constant-power load, MW, MVAr.
#[derive(Clone, Debug, PartialEq)]
pub struct NetLoad {
    /// Bus.
    pub bus: u32,
    /// P consumed, MW.
    pub p_mw: f64,
    /// Q consumed, MVAr.
    pub q_mvar: f64,
}

/// A shunt at 1 pu: `q_mvar` injected (capacitive > 0), `p_mw` consumed.
#[derive(Clone, Debug, PartialEq)]
pub struct NetShunt {
    /// Bus.
    pub bus: u32,
    /// Q injected at 1 pu, MVAr.
    pub q_mvar: f64,
    /// P consumed at 1 pu, MW.
    pub p_mw: f64,
}

/// A generating unit (in service) with its power-flow data and, when known, its machine.
#[derive(Clone, Debug, PartialEq)]
pub struct NetUnit {
    /// Unique id `"<bus>_<ID>"`.
    pub id: String,
    /// ID as in the file (trimmed).
    pub raw_id: String,
    /// The record, for messages: `GENERATOR DATA record k (line n)`.
    pub record: String,
    /// Whether the unit regulates its bus (always, since units at load buses, IDE = 1, are
    /// dropped as PSS/E's power flow ignores them).
    pub regulating: bool,
    /// Terminal bus (after merging).
    pub bus: u32,
    /// MBASE, MVA.
    pub mbase_mva: f64,
    /// PG, MW.
    pub p_mw: f64,
    /// QG, MVAr (the stored solution's).
    pub q_mvar: f64,
    /// QB, QT, MVAr.
    pub q_limits_mvar: (f64, f64),
    /// Voltage set-point of the terminal, pu.
    pub v_set_pu: f64,
    /// On the swing bus.
    pub slack: bool,
    /// Angle of the swing bus, degrees.
    pub angle_deg: f64,
    /// Classical machine data on MBASE (H s, D pu, X'd pu, Ra pu), if any.
    pub machine: Option<(f64, f64, f64, f64)>,
}

/// A VSC DC line as a link between two AC buses.
#[derive(Clone, Debug, PartialEq)]
pub struct NetLink {
    /// NAME.
    pub id: String,
    /// First converter's bus.
    pub from_bus: u32,
    /// Second converter's bus.
    pub to_bus: u32,
    /// Scheduled transfer from → to, MW.
    pub p_mw: f64,
    /// Current limit, pu on the system base.
    pub i_ac_max_pu: f64,
    /// RDC, pu on the system base and the DC voltage of the voltage-controlling end.
    pub r_dc_pu: f64,
    /// AC-voltage control (MODE 1) of the first and the second converter.
    pub ac_voltage: [Option<crate::grid_ac_voltage::AcVoltageControl>; 2],
}

/// The imported network and what was done to the source.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PsseNetwork {
    /// Case name (first title line).
    pub name: String,
    /// SBASE, MVA.
    pub base_mva: f64,
    /// Frequency, Hz.
    pub f_hz: f64,
    /// Buses in file order (merged buses and isolated ones removed, star buses appended).
    pub buses: Vec<NetBus>,
    /// Lines.
    pub lines: Vec<NetLine>,
    /// Transformer branches.
    pub transformers: Vec<NetTransformer>,
    /// Loads.
    pub loads: Vec<NetLoad>,
    /// Shunts.
    pub shunts: Vec<NetShunt>,
    /// Generating units.
    pub units: Vec<NetUnit>,
    /// Links.
    pub links: Vec<NetLink>,
    /// Every original bus number → the bus it became (merged or itself).
    pub bus_map: BTreeMap<u32, u32>,
    /// Elements dropped, with the reason.
    pub dropped: Vec<String>,
    /// Elements approximated, with what was done.
    pub approximated: Vec<String>,
    /// Values chosen by the importer.
    pub defaults_used: Vec<String>,
    /// Parts read but not needed.
    pub ignored: Vec<String>,
    /// Two-terminal DC lines represented by converter loads (indices into `loads`).
    pub dc_loads: Vec<super::psse_lcc::DcConverterLoads>,
}

/// Union-find over bus numbers, the smallest number representing its set.
struct Jumpers(BTreeMap<u32, u32>);

impl Jumpers {
    fn find(&mut self, b: u32) -> u32 {
        let mut r = b;
        while let Some(&p) = self.0.get(&r) {
            if p == r {
                break;
            }
            r = p;
        }
        // Path compression.
        let mut c = b;
        while let Some(&p) = self.0.get(&c) {
            if p == r {
                break;
            }
            self.0.insert(c, r);
            c = p;
        }
        r
    }
    fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
        self.0.insert(hi, lo);
        self.0.entry(lo).or_insert(lo);
    }
}

/// Convert a parsed RAW case (and DYR data) into the network's elements.
///
/// With `dyr`, units with a GENCLS/GENROU/GENSAL record get its data and the others none
/// (they become static generators); without it no unit has data here.
pub fn convert(
    raw: &RawCase,
    raw_file: &str,
    dyr: Option<(&DyrData, &str)>,
) -> Result<PsseNetwork, PsseError> {
    let base = raw.case.sbase_mva;
    let mut net = PsseNetwork {
        name: raw.case.title[0].clone(),
        base_mva: base,
        f_hz: raw.case.f_hz,
        ..PsseNetwork::default()
    };
    if raw.case.ic != 0 {
        net.ignored.push(format!(
            "IC = {}: the file is read as a complete base case",
            raw.case.ic
        ));
    }
    for s in &raw.skipped {
        net.ignored.push(format!(
            "{}: {} data lines skipped (not used by the model)",
            s.section, s.lines
        ));
    }
    let missing =
        |line: usize, section: &'static str, index: usize, field: &'static str, value: u32| {
            PsseError::MissingBus {
                file: raw_file.to_string(),
                line,
                section,
                index,
                field,
                value,
            }
        };
    // Buses: in service unless IDE = 4.
    let mut kv: BTreeMap<u32, f64> = BTreeMap::new();
    let mut ide: BTreeMap<u32, i64> = BTreeMap::new();
    let mut stored: BTreeMap<u32, (f64, f64)> = BTreeMap::new();
    for (k, b) in raw.buses.iter().enumerate() {
        if ide.insert(b.id, b.ide).is_some() {
            return Err(PsseError::Case {
                file: raw_file.to_string(),
                reason: format!(
                    "line {}: BUS DATA record {}: bus {} is defined twice",
                    b.line,
                    k + 1,
                    b.id
                ),
            });
        }
        kv.insert(b.id, b.base_kv);
        stored.insert(b.id, (b.vm_pu, b.va_deg));
    }
    let live = |bus: u32| ide.get(&bus).is_some_and(|&t| t != 4);
    let exists = |bus: u32| ide.contains_key(&bus);
    for b in raw.buses.iter().filter(|b| b.ide == 4) {
        net.dropped
            .push(format!("bus {}: isolated (IDE = 4)", b.id));
    }
    // Jumpers.
    let mut jumpers = Jumpers(BTreeMap::new());
    let mut jumper_shunts: Vec<(u32, f64)> = Vec::new();
    for (k, br) in raw.branches.iter().enumerate() {
        let section = if br.switching_device {
            "SYSTEM SWITCHING DEVICE DATA"
        } else {
            "BRANCH DATA"
        };
        if !exists(br.from) {
            return Err(missing(br.line, section, k + 1, "I", br.from));
        }
        if !exists(br.to) {
            return Err(missing(br.line, section, k + 1, "J", br.to));
        }
        if !br.in_service || !live(br.from) || !live(br.to) {
            continue;
        }
        let jumper = br.switching_device || (br.r_pu == 0.0 && br.x_pu.abs() <= ZERO_IMPEDANCE_PU);
        if jumper {
            jumpers.union(br.from, br.to);
            net.approximated.push(format!(
                "{} {}-{} ckt {:?} (line {}): zero impedance, buses merged into {}",
                if br.switching_device {
                    "switching device"
                } else {
                    "branch"
                },
                br.from,
                br.to,
                br.ckt,
                br.line,
                br.from.min(br.to)
            ));
            if br.b_pu != 0.0
                || br.bi_pu != 0.0
                || br.bj_pu != 0.0
                || br.gi_pu != 0.0
                || br.gj_pu != 0.0
            {
                jumper_shunts.push((br.from, br.b_pu / 2.0 + br.bi_pu));
                jumper_shunts.push((br.to, br.b_pu / 2.0 + br.bj_pu));
            }
        }
    }
    let mut map = |b: u32| jumpers.find(b);
    for b in &raw.buses {
        if b.ide != 4 {
            let m = map(b.id);
            net.bus_map.insert(b.id, m);
        }
    }
    for b in &raw.buses {
        if b.ide != 4 && net.bus_map.get(&b.id) == Some(&b.id) {
            net.buses.push(NetBus {
                id: b.id,
                name: b.name.clone(),
                base_kv: (b.base_kv > 0.0).then_some(b.base_kv),
                stored_v: (b.vm_pu, b.va_deg),
            });
        }
    }
    let bm = net.bus_map.clone();
    let to = |b: u32| bm.get(&b).copied().unwrap_or(b);
    for (bus, b) in jumper_shunts {
        net.shunts.push(NetShunt {
            bus: to(bus),
            q_mvar: b * base,
            p_mw: 0.0,
        });
    }
    // Branches.
    for (k, br) in raw.branches.iter().enumerate() {
        let what = format!(
            "branch {}-{} ckt {:?} (line {})",
            br.from, br.to, br.ckt, br.line
        );
        if !br.in_service {
            net.dropped.push(format!("{what}: out of service"));
            continue;
        }
        if !live(br.from) || !live(br.to) {
            net.dropped.push(format!("{what}: at an isolated bus"));
            continue;
        }
        let _ = k;
        if br.switching_device || (br.r_pu == 0.0 && br.x_pu.abs() <= ZERO_IMPEDANCE_PU) {
            continue;
        }
        let (i, j) = (to(br.from), to(br.to));
        if i == j {
            net.approximated.push(format!(
                "{what}: both ends merged into bus {i} by jumpers; only its shunts kept"
            ));
        } else {
            let x_pu = if br.x_pu.abs() < ZERO_IMPEDANCE_PU {
                net.approximated.push(format!(
                    "{what}: |X| = {} pu below {ZERO_IMPEDANCE_PU} pu, raised to it",
                    br.x_pu.abs()
                ));
                ZERO_IMPEDANCE_PU
            } else {
                br.x_pu
            };
            net.lines.push(NetLine {
                from: i,
                to: j,
                r_pu: br.r_pu,
                x_pu,
                b_pu: br.b_pu,
            });
        }
        for (bus, g, b) in [(i, br.gi_pu, br.bi_pu), (j, br.gj_pu, br.bj_pu)] {
            if g != 0.0 || b != 0.0 {
                net.shunts.push(NetShunt {
                    bus,
                    q_mvar: b * base,
                    p_mw: g * base,
                });
            }
        }
    }
    // Transformers.
    let mut next_star = raw.buses.iter().map(|b| b.id).max().unwrap_or(0);
    let mut corr = Corrections {
        tables: raw.impedance_tables.iter().map(|t| (t.number, t)).collect(),
        missing: BTreeMap::new(),
    };
    for (k, t) in raw.transformers.iter().enumerate() {
        let n_w = if t.buses[2] == 0 { 2 } else { 3 };
        for (w, field) in ["I", "J", "K"].iter().enumerate().take(n_w) {
            let b = t.buses[w];
            if !exists(b) {
                return Err(missing(t.line, "TRANSFORMER DATA", k + 1, field, b));
            }
        }
        let what = format!(
            "transformer {} ckt {:?} (line {})",
            t.buses[..n_w]
                .iter()
                .map(u32::to_string)
                .collect::<Vec<_>>()
                .join("-"),
            t.ckt,
            t.line
        );
        if t.stat == 0 {
            net.dropped.push(format!("{what}: out of service"));
            continue;
        }
        if t.buses[..n_w].iter().any(|&b| !live(b)) {
            net.dropped.push(format!("{what}: at an isolated bus"));
            continue;
        }
        transformer(
            t,
            n_w,
            base,
            &kv,
            &to,
            &mut next_star,
            &what,
            &mut corr,
            &mut net,
        )
        .map_err(|reason| PsseError::Case {
            file: raw_file.to_string(),
            reason: format!("{what}: {reason}"),
        })?;
    }
    for (n, users) in &corr.missing {
        net.ignored.push(format!(
            "impedance correction table {n} (named by TAB of {}) is not in the file: those impedances uncorrected",
            users.join(", ")
        ));
    }
    // Loads.
    for (k, l) in raw.loads.iter().enumerate() {
        if !exists(l.bus) {
            return Err(missing(l.line, "LOAD DATA", k + 1, "I", l.bus));
        }
        let what = format!("load {} {:?} (line {})", l.bus, l.id, l.line);
        if !l.in_service || !live(l.bus) {
            net.dropped.push(format!(
                "{what}: {}",
                if l.in_service {
                    "at an isolated bus"
                } else {
                    "out of service"
                }
            ));
            continue;
        }
        let vm = stored.get(&l.bus).map(|s| s.0).unwrap_or(1.0);
        let mut p = l.pl_mw;
        let mut q = l.ql_mvar;
        if l.ip_mw != 0.0 || l.iq_mvar != 0.0 {
            p += l.ip_mw * vm;
            q += l.iq_mvar * vm;
            net.approximated.push(format!(
                "{what}: constant-current part IP = {} MW, IQ = {} MVAr as constant power at the stored |V| = {vm} pu",
                l.ip_mw, l.iq_mvar
            ));
        }
        net.loads.push(NetLoad {
            bus: to(l.bus),
            p_mw: p,
            q_mvar: q,
        });
        if l.yp_mw != 0.0 || l.yq_mvar != 0.0 {
            net.shunts.push(NetShunt {
                bus: to(l.bus),
                q_mvar: -l.yq_mvar,
                p_mw: l.yp_mw,
            });
        }
    }
    for (k, s) in raw.fixed_shunts.iter().enumerate() {
        if !exists(s.bus) {
            return Err(missing(s.line, "FIXED SHUNT DATA", k + 1, "I", s.bus));
        }
        if !s.in_service || !live(s.bus) {
            net.dropped.push(format!(
                "fixed shunt {} {:?} (line {}): out of service or at an isolated bus",
                s.bus, s.id, s.line
            ));
            continue;
        }
        net.shunts.push(NetShunt {
            bus: to(s.bus),
            q_mvar: s.bl_mvar,
            p_mw: s.gl_mw,
        });
    }
    for (k, s) in raw.switched_shunts.iter().enumerate() {
        if !exists(s.bus) {
            return Err(missing(s.line, "SWITCHED SHUNT DATA", k + 1, "I", s.bus));
        }
        let what = format!("switched shunt at bus {} (line {})", s.bus, s.line);
        if !s.in_service || !live(s.bus) {
            net.dropped
                .push(format!("{what}: out of service or at an isolated bus"));
            continue;
        }
        if s.modsw != 0 {
            net.approximated.push(format!(
                "{what}: held at its present setting BINIT = {} MVAr (MODSW = {}: its voltage control is not modelled)",
                s.binit_mvar, s.modsw
            ));
        }
        net.shunts.push(NetShunt {
            bus: to(s.bus),
            q_mvar: s.binit_mvar,
            p_mw: 0.0,
        });
    }
    // Generators.
    let machines: BTreeMap<(u32, String), &super::dyr::DyrMachine> = dyr
        .map(|(d, _)| {
            d.machines
                .iter()
                .map(|m| ((m.bus, m.id.clone()), m))
                .collect()
        })
        .unwrap_or_default();
    let mut used = BTreeSet::new();
    let mut n_static = 0;
    let mut zsorce_noted = false;
    for (k, g) in raw.generators.iter().enumerate() {
        if !exists(g.bus) {
            return Err(missing(g.line, "GENERATOR DATA", k + 1, "I", g.bus));
        }
        let what = format!("generator {} {:?} (line {})", g.bus, g.id, g.line);
        if !g.in_service || !live(g.bus) {
            net.dropped.push(format!(
                "{what}: {}",
                if g.in_service {
                    "at an isolated bus"
                } else {
                    "out of service"
                }
            ));
            continue;
        }
        let bus_type = ide.get(&g.bus).copied().unwrap_or(1);
        if bus_type == 1 {
            // PSS/E's power flow ignores a machine at a load bus (IDE 1): the stored
            // solutions of case14_with_pst3w.raw and case14_zero_impedance_branch.raw have
            // bus 111's unit (90 MW, 785 MVAr) absent (mismatch < 0.6 MW without it).
            net.dropped.push(format!(
                "{what}: at a load bus (IDE 1), out of service in PSS/E's power flow (PG = {} MW, QG = {} MVAr not injected)",
                g.pg_mw, g.qg_mvar
            ));
            continue;
        }
        let bus = to(g.bus);
        let (vm_stored, va_stored) = stored.get(&g.bus).copied().unwrap_or((1.0, 0.0));
        let mut v_set_pu = g.vs_pu;
        if g.ireg != 0 && g.ireg != g.bus {
            v_set_pu = vm_stored;
            net.approximated.push(format!(
                "{what}: regulates remote bus {} to {} pu; held at its terminal's stored |V| = {vm_stored} pu instead",
                g.ireg, g.vs_pu
            ));
        }
        let key = (g.bus, g.id.clone());
        let machine = match dyr {
            None => None,
            Some(_) => match machines.get(&key) {
                Some(m) => {
                    let (model, h, d, xd, ra) = (m.model, m.h_s, m.d_pu, m.xd_prime_pu, m.ra_pu);
                    used.insert(key.clone());
                    match model {
                        MachineModel::Gencls => {
                            if !zsorce_noted {
                                net.approximated.push(
                                    "GENCLS machines: X'd and Ra are the generator's ZSORCE (ZX, ZR)".into(),
                                );
                                zsorce_noted = true;
                            }
                            Some((h, d, g.zx_pu, g.zr_pu))
                        }
                        _ => Some((h, d, xd.unwrap_or(0.0), ra.unwrap_or(0.0))),
                    }
                }
                None => {
                    n_static += 1;
                    None
                }
            },
        };
        let pv_capable = bus_type != 1;
        net.units.push(NetUnit {
            id: format!("{}_{}", g.bus, g.id),
            raw_id: g.id.trim().to_string(),
            record: format!("GENERATOR DATA record {} (line {})", k + 1, g.line),
            regulating: pv_capable,
            bus,
            mbase_mva: g.mbase_mva,
            p_mw: g.pg_mw,
            q_mvar: g.qg_mvar,
            q_limits_mvar: if pv_capable {
                (g.qb_mvar, g.qt_mvar)
            } else {
                (g.qg_mvar, g.qg_mvar)
            },
            v_set_pu,
            slack: bus_type == 3,
            angle_deg: va_stored,
            machine,
        });
    }
    if dyr.is_some() {
        net.approximated.push(
            "GENROU/GENSAL machines: the classical model keeps H, D, X'd (Ra = 0); ZSORCE ignored"
                .into(),
        );
    }
    if n_static > 0 {
        net.approximated.push(format!(
            "{n_static} units without machine data in the DYR file: static generators (negative constant-impedance loads at their power-flow P, Q in the model)"
        ));
    }
    if let Some((d, dyr_file)) = dyr {
        for m in &d.machines {
            if !used.contains(&(m.bus, m.id.clone())) {
                let in_raw = raw
                    .generators
                    .iter()
                    .any(|g| g.bus == m.bus && g.id == m.id);
                if !in_raw {
                    return Err(PsseError::MissingGenerator {
                        file: dyr_file.to_string(),
                        line: m.line,
                        model: m.model.name(),
                        bus: m.bus,
                        id: m.id.clone(),
                    });
                }
                net.dropped.push(format!(
                    "{} for bus {} id {:?} (line {}): its generator is out of service",
                    m.model.name(),
                    m.bus,
                    m.id,
                    m.line
                ));
            }
        }
        for (model, n) in &d.ignored {
            net.ignored.push(format!(
                "DYR: {n} {model} records (not part of the classical model)"
            ));
        }
    }
    // VSC DC lines.
    for (k, v) in raw.vsc_lines.iter().enumerate() {
        for c in &v.converters {
            if !exists(c.bus) {
                return Err(missing(
                    v.line,
                    "VOLTAGE SOURCE CONVERTER DATA",
                    k + 1,
                    "IBUS",
                    c.bus,
                ));
            }
        }
        let what = format!("VSC DC line {:?} (line {})", v.name, v.line);
        let [a, b] = &v.converters;
        if v.mdc == 0 || a.kind == 0 || b.kind == 0 || !live(a.bus) || !live(b.bus) {
            net.dropped.push(format!("{what}: out of service"));
            continue;
        }
        if to(a.bus) == to(b.bus) {
            net.dropped.push(format!(
                "{what}: both converters on bus {} after merging jumpers",
                to(a.bus)
            ));
            continue;
        }
        // The MW-controlling end's DCSET is the power it takes from its AC bus.
        let p_mw = match (a.kind, b.kind) {
            (2, _) => a.dcset,
            (_, 2) => -b.dcset,
            _ => 0.0,
        };
        let dc_kv = match (a.kind, b.kind) {
            (1, _) => a.dcset,
            (_, 1) => b.dcset,
            _ => 0.0,
        };
        let r_dc_pu = if dc_kv > 0.0 {
            v.rdc_ohm * base / (dc_kv * dc_kv)
        } else {
            0.0
        };
        let smax = a.smax_mva.max(b.smax_mva);
        let i_ac_max_pu = if smax > 0.0 {
            smax / base
        } else {
            net.defaults_used.push(format!(
                "{what}: no SMAX; current limit 1.2·|P| (at least 0.1 pu)"
            ));
            (1.2 * p_mw.abs() / base).max(0.1)
        };
        // MODE 1: AC-voltage control at ACSET with MINQ…MAXQ, and within SMAX at the
        // converter's P (the capability circle); MODE 2 (power factor) stays at Q = 0,
        // exact for a unity power factor.
        let ac_voltage = [(a, -p_mw), (b, p_mw)].map(|(c, p_inj_mw)| {
            (c.mode == 1).then(|| {
                let (maxq, minq) = c.q_limits_mvar;
                let cap = (c.smax_mva > 0.0).then(|| {
                    (c.smax_mva * c.smax_mva - p_inj_mw * p_inj_mw)
                        .max(0.0)
                        .sqrt()
                });
                let q_max = cap.map_or(maxq, |s| maxq.min(s));
                let q_min = cap.map_or(minq, |s| minq.max(-s));
                crate::grid_ac_voltage::AcVoltageControl {
                    v_set_pu: c.acset,
                    q_min_mvar: Some(q_min.min(q_max)),
                    q_max_mvar: Some(q_max),
                }
            })
        });
        for (c, control) in [a, b].iter().zip(&ac_voltage) {
            match control {
                Some(ctl) => net.approximated.push(format!(
                    "{what}: converter at bus {}: AC-voltage control (MODE 1) at {} pu with {}…{} MVAr (MINQ/MAXQ within SMAX at the scheduled P), of its own bus (a remote regulated bus is not read); in the dynamics its current is the MPC's input",
                    c.bus,
                    ctl.v_set_pu,
                    ctl.q_min_mvar.unwrap_or(f64::NEG_INFINITY),
                    ctl.q_max_mvar.unwrap_or(f64::INFINITY)
                )),
                None if c.mode == 2 && c.acset.abs() == 1.0 => {}
                None => net.approximated.push(format!(
                    "{what}: converter at bus {}: zero reactive injection (MODE = {}, ACSET = {} is not modelled)",
                    c.bus, c.mode, c.acset
                )),
            }
        }
        net.links.push(NetLink {
            id: if v.name.is_empty() {
                format!("VSC{}", k + 1)
            } else {
                v.name.clone()
            },
            from_bus: to(a.bus),
            to_bus: to(b.bus),
            p_mw,
            i_ac_max_pu,
            r_dc_pu,
            ac_voltage,
        });
    }
    two_terminal_dc_lines(raw, raw_file, &live, &to, &stored, &mut net)?;
    let n_slack = net.units.iter().filter(|u| u.slack).count();
    if n_slack == 0 {
        return Err(PsseError::Case {
            file: raw_file.to_string(),
            reason: "no in-service generator at a swing bus (IDE = 3)".into(),
        });
    }
    Ok(net)
}

/// Convert one transformer into branches (and a star bus for three windings).
#[allow(clippy::too_many_arguments)]
fn transformer(
    t: &RawTransformer,
    n_w: usize,
    base: f64,
    kv: &BTreeMap<u32, f64>,
    to: &dyn Fn(u32) -> u32,
    next_star: &mut u32,
    what: &str,
    corr: &mut Corrections,
    net: &mut PsseNetwork,
) -> Result<(), String> {
    if t.windings.len() < n_w {
        return Err(format!("{} winding lines, {n_w} needed", t.windings.len()));
    }
    // Per winding: bus base kV V, nominal kV N, ratio t (pu of V).
    let mut ratio = [0.0; 3];
    let mut nom = [0.0; 3];
    let mut vbase = [0.0; 3];
    for k in 0..n_w {
        let w = &t.windings[k];
        let v = kv.get(&t.buses[k]).copied().unwrap_or(0.0);
        let n = if w.nomv_kv > 0.0 { w.nomv_kv } else { v };
        let r = match t.cw {
            1 => w.windv,
            2 if v > 0.0 => w.windv / v,
            3 if v > 0.0 => w.windv * n / v,
            3 if w.nomv_kv == 0.0 => w.windv,
            _ => {
                return Err(format!(
                    "CW = {} needs the base kV of bus {} (BASKV = 0)",
                    t.cw, t.buses[k]
                ));
            }
        };
        ratio[k] = r;
        nom[k] = n;
        vbase[k] = v;
    }
    // Pair impedances on the system base and bus voltage base of their first winding.
    let pair = |p: usize| -> (f64, f64) {
        let (r, x, sb) = t.z[p];
        let (r, x) = match t.cz {
            3 => {
                let r_pu = r * 1e-6 / sb;
                (r_pu, (x * x - r_pu * r_pu).max(0.0).sqrt())
            }
            _ => (r, x),
        };
        if t.cz == 1 {
            return (r, x);
        }
        let volt = if vbase[p] > 0.0 && nom[p] > 0.0 {
            (nom[p] / vbase[p]).powi(2)
        } else {
            1.0
        };
        let f = base / sb * volt;
        (r * f, x * f)
    };
    // Magnetising admittance, pu on the system base.
    let (g_m, b_m) = match t.cm {
        2 => {
            let sb = t.z[0].2;
            let g = t.mag1 * 1e-6 / base;
            let y = t.mag2 * sb / base;
            (g, -(y * y - g * g).max(0.0).sqrt())
        }
        _ => (t.mag1, t.mag2),
    };
    let raise = |z: (f64, f64), net: &mut PsseNetwork, label: &str| -> (f64, f64) {
        if z.1.abs() < ZERO_IMPEDANCE_PU {
            net.approximated.push(format!(
                "{what}{label}: |X| = {} pu below {ZERO_IMPEDANCE_PU} pu, raised to it",
                z.1.abs()
            ));
            (z.0, ZERO_IMPEDANCE_PU)
        } else {
            z
        }
    };
    let zero_z = |z: (f64, f64)| z.0.hypot(z.1) <= ZERO_IMPEDANCE_PU;
    if n_w == 2 {
        let (r, x) = pair(0);
        let t2 = ratio[1];
        let (i, j) = (to(t.buses[0]), to(t.buses[1]));
        if i == j {
            net.approximated
                .push(format!("{what}: both ends merged by jumpers; dropped"));
            return Ok(());
        }
        if zero_z((r, x)) {
            // PSS/E's zero-impedance transformer (see `zero_impedance_transformer_note`).
            corr.note_missing(&t.windings[0], what, " winding 1");
            net.approximated.push(zero_impedance_transformer_note(
                what,
                "",
                (r, x),
                ratio[0] / t2,
                t.windings[0].ang_deg,
                (g_m, b_m),
            ));
            net.transformers.push(NetTransformer {
                from: i,
                to: j,
                r_pu: r,
                x_pu: ZERO_IMPEDANCE_PU,
                tap_pu: 1.0,
                shift_deg: 0.0,
            });
            return Ok(());
        }
        let (r, x) = corr.apply(&t.windings[0], ratio[0], (r, x), what, " winding 1", net);
        let (r, x) = raise((r * t2 * t2, x * t2 * t2), net, "");
        net.transformers.push(NetTransformer {
            from: i,
            to: j,
            r_pu: r,
            x_pu: x,
            tap_pu: ratio[0] / t2,
            shift_deg: t.windings[0].ang_deg,
        });
        if g_m != 0.0 || b_m != 0.0 {
            net.shunts.push(NetShunt {
                bus: i,
                q_mvar: b_m * base,
                p_mw: g_m * base,
            });
        }
        return Ok(());
    }
    let (z12, z23, z31) = (pair(0), pair(1), pair(2));
    let star_z = [
        ((z12.0 + z31.0 - z23.0) / 2.0, (z12.1 + z31.1 - z23.1) / 2.0),
        ((z12.0 + z23.0 - z31.0) / 2.0, (z12.1 + z23.1 - z31.1) / 2.0),
        ((z31.0 + z23.0 - z12.0) / 2.0, (z31.1 + z23.1 - z12.1) / 2.0),
    ];
    *next_star += 1;
    let star = *next_star;
    net.buses.push(NetBus {
        id: star,
        name: format!("STAR {}", what),
        base_kv: None,
        stored_v: t.star_v,
    });
    net.bus_map.insert(star, star);
    net.approximated
        .push(format!("{what}: three windings, star bus {star} added"));
    // STAT 2/3/4: winding 2/3/1 out of service.
    let off = match t.stat {
        2 => Some(1),
        3 => Some(2),
        4 => Some(0),
        _ => None,
    };
    let mut all_zero = true;
    for k in 0..3 {
        if off == Some(k) {
            net.dropped
                .push(format!("{what}: winding {} out of service", k + 1));
            continue;
        }
        let label = format!(" winding {}", k + 1);
        if zero_z(star_z[k]) {
            corr.note_missing(&t.windings[k], what, &label);
            net.approximated.push(zero_impedance_transformer_note(
                what,
                &label,
                star_z[k],
                ratio[k],
                t.windings[k].ang_deg,
                (0.0, 0.0),
            ));
            net.transformers.push(NetTransformer {
                from: to(t.buses[k]),
                to: star,
                r_pu: star_z[k].0,
                x_pu: ZERO_IMPEDANCE_PU,
                tap_pu: 1.0,
                shift_deg: 0.0,
            });
            continue;
        }
        all_zero = false;
        let z = corr.apply(&t.windings[k], ratio[k], star_z[k], what, &label, net);
        let z = raise(z, net, &label);
        net.transformers.push(NetTransformer {
            from: to(t.buses[k]),
            to: star,
            r_pu: z.0,
            x_pu: z.1,
            tap_pu: ratio[k],
            shift_deg: t.windings[k].ang_deg,
        });
    }
    if all_zero && (g_m != 0.0 || b_m != 0.0) {
        net.approximated.push(format!(
            "{what}: every winding of zero impedance: magnetising admittance G = {g_m} pu, B = {b_m} pu not applied (PSS/E's zero-impedance rule)"
        ));
    } else if g_m != 0.0 || b_m != 0.0 {
        net.shunts.push(NetShunt {
            bus: star,
            q_mvar: b_m * base,
            p_mw: g_m * base,
        });
    }
    Ok(())
}

/// The impedance correction tables of a case and the windings naming a missing one.
struct Corrections<'a> {
    tables: BTreeMap<u32, &'a super::psse_impedance::RawImpedanceTable>,
    /// Table number → the windings that name it.
    missing: BTreeMap<u32, Vec<String>>,
}

impl Corrections<'_> {
    /// Note a TAB naming a table the file does not have (for a winding whose impedance is
    /// not corrected anyway: a zero-impedance one).
    fn note_missing(&mut self, w: &super::psse_raw::RawWinding, what: &str, label: &str) {
        if w.tab != 0 && !self.tables.contains_key(&w.tab) {
            self.missing
                .entry(w.tab)
                .or_default()
                .push(format!("{what}{label}"));
        }
    }

    /// `z` (R, X pu) of a winding corrected by its TAB table, if any: F at the winding's
    /// angle (COD ±3) or ratio, Z·F (complex); reported. A table not in the file leaves
    /// `z` as it is and is collected in `missing`.
    fn apply(
        &mut self,
        w: &super::psse_raw::RawWinding,
        ratio: f64,
        z: (f64, f64),
        what: &str,
        label: &str,
        net: &mut PsseNetwork,
    ) -> (f64, f64) {
        if w.tab == 0 {
            return z;
        }
        let Some(table) = self.tables.get(&w.tab) else {
            self.missing
                .entry(w.tab)
                .or_default()
                .push(format!("{what}{label}"));
            return z;
        };
        let (arg, arg_name) = if w.cod.abs() == 3 {
            (w.ang_deg, "angle")
        } else {
            (ratio, "ratio")
        };
        let ((fr, fi), outside) = table.factor(arg);
        let out = (z.0 * fr - z.1 * fi, z.0 * fi + z.1 * fr);
        net.approximated.push(format!(
            "{what}{label}: impedance correction table {} at {arg_name} {arg}{}: Z x ({fr} + {fi}j), R {} -> {} pu, X {} -> {} pu",
            w.tab,
            if outside {
                " (outside the table: its end value)"
            } else {
                ""
            },
            z.0,
            out.0,
            z.1,
            out.1
        ));
        out
    }
}

/// The report line of a transformer branch with |Z| ≤ [`ZERO_IMPEDANCE_PU`] (THRSHZ).
///
/// PSS/E treats it as a zero-impedance line: ratio, phase shift and magnetising admittance
/// are not applied. Evidence from the stored solutions: in case14_with_pst3w.raw the
/// transformer 109-104 (X = 1e-4 pu, ANG1 = 50 deg) has its buses 0.042 deg apart, and
/// with ratio 1, no shift, no magnetising admittance on every such branch the mismatch
/// at the stored voltages is below 3 MW / 12 MVAr at every bus it touches; in
/// case14_zero_impedance_branch.raw the MAG of 109-110 (0.7 − 0.7j pu) and of the
/// three-winding 109-104-107 (1 − 2j pu) show as 68 MW / 99 MW mismatches if applied
/// and vanish (1.3 MW, 2.8 MW) if not. The branch is kept at X = THRSHZ (not merged: the
/// stored voltages across it differ) with ratio 1 and no shift.
fn zero_impedance_transformer_note(
    what: &str,
    label: &str,
    z: (f64, f64),
    ratio: f64,
    shift_deg: f64,
    mag: (f64, f64),
) -> String {
    let mag_note = if mag != (0.0, 0.0) {
        format!(
            ", magnetising admittance G = {} pu, B = {} pu",
            mag.0, mag.1
        )
    } else {
        String::new()
    };
    format!(
        "{what}{label}: |Z| = {:.3e} pu <= THRSHZ = {ZERO_IMPEDANCE_PU} pu: a zero-impedance branch as in PSS/E: ratio {ratio}, shift {shift_deg} deg{mag_note} not applied; R = {} pu, X = {ZERO_IMPEDANCE_PU} pu",
        z.0.hypot(z.1),
        z.0
    )
}

/// Anything that stops a PSS/E import.
#[derive(Debug, Error)]
pub enum PsseImportError {
    /// The RAW file.
    #[error(transparent)]
    Raw(#[from] super::psse_raw::RawError),
    /// The DYR file.
    #[error(transparent)]
    Dyr(#[from] super::dyr::DyrError),
    /// RAW and DYR together.
    #[error(transparent)]
    Case(#[from] PsseError),
    /// The grid built does not validate, or a setting is unusable.
    #[error(transparent)]
    Import(#[from] super::ImportError),
}

/// Read a RAW file (and a DYR file) into the common [`super::ImportedCase`] and the
/// [`super::MachineTable`] of its DYR machines (without DYR: the stated defaults
/// [`super::DEFAULT_MACHINE`] for every unit; with DYR: units without a record become
/// static generators).
pub fn read(
    raw_text: &str,
    raw_file: &str,
    dyr: Option<(&str, &str)>,
) -> Result<(super::ImportedCase, super::MachineTable), PsseImportError> {
    read_parts(raw_text, raw_file, dyr).map(|(case, machines, _)| (case, machines))
}

/// [`read`], and the two-terminal DC lines' converter loads.
type Parts = (
    super::ImportedCase,
    super::MachineTable,
    Vec<super::psse_lcc::DcConverterLoads>,
);

fn read_parts(
    raw_text: &str,
    raw_file: &str,
    dyr: Option<(&str, &str)>,
) -> Result<Parts, PsseImportError> {
    let raw = super::psse_raw::parse(raw_text, raw_file)?;
    let dyr_data = match dyr {
        Some((text, file)) => Some((super::dyr::parse(text, file)?, file)),
        None => None,
    };
    let net = convert(&raw, raw_file, dyr_data.as_ref().map(|(d, f)| (d, *f)))?;
    let mut report = super::ImportReport {
        source: raw_file.to_string(),
        format: format!("PSS/E RAW version {}", raw.case.version),
        dropped: net.dropped.clone(),
        approximated: net.approximated.clone(),
        defaults_used: net.defaults_used.clone(),
        ignored: net.ignored.clone(),
        counts: BTreeMap::new(),
        kept_as_given: Vec::new(),
    };
    if let Some((_, f)) = &dyr {
        report.format.push_str(&format!(" with DYR {f}"));
    }
    let machines = match dyr {
        None => super::MachineTable::stated_defaults(),
        Some((_, f)) => super::MachineTable {
            records: net
                .units
                .iter()
                .filter_map(|u| {
                    u.machine.map(|(h_s, d_pu, xd_prime_pu, ra_pu)| {
                        (
                            (u.bus, u.raw_id.clone()),
                            super::MachineData {
                                h_s,
                                xd_prime_pu,
                                ra_pu,
                                d_pu,
                                s_mva: Some(u.mbase_mva),
                            },
                        )
                    })
                })
                .collect(),
            default: None,
            source: f.to_string(),
        },
    };
    Ok((imported_case(&net, report), machines, net.dc_loads.clone()))
}

/// Read and convert into a validated grid ([`read`], then [`super::to_grid`]); the
/// converter loads of two-terminal DC lines are then re-solved with the AC power flow
/// ([`super::psse_lcc::resolve_with_power_flow`]).
pub fn import(
    raw_text: &str,
    raw_file: &str,
    dyr: Option<(&str, &str)>,
    settings: &super::Settings,
) -> Result<crate::grid::Grid, PsseImportError> {
    let (case, machines, dc) = read_parts(raw_text, raw_file, dyr)?;
    let mut grid = super::to_grid(case, &machines, settings)?;
    if !dc.is_empty() {
        super::psse_lcc::resolve_with_power_flow(&mut grid, &dc);
        grid.validate_except_size()
            .map_err(|source| super::ImportError::Grid {
                file: raw_file.to_string(),
                source,
            })?;
    }
    Ok(grid)
}

/// The network in grid.json's types.
fn imported_case(net: &PsseNetwork, report: super::ImportReport) -> super::ImportedCase {
    use crate::grid::{Bus, HvdcLink, Line, LinkEnd, Load, Shunt, Transformer};
    let base = net.base_mva;
    // One voltage set-point per bus (grid.json requires its units to agree): the first unit's.
    let mut v_set: BTreeMap<u32, f64> = BTreeMap::new();
    for u in &net.units {
        v_set.entry(u.bus).or_insert(u.v_set_pu);
    }
    let units = net
        .units
        .iter()
        .map(|u| super::ImportedUnit {
            record: u.record.clone(),
            bus: u.bus,
            id: u.raw_id.clone(),
            p_mw: u.p_mw,
            q_mvar: u.q_mvar,
            v_set_pu: v_set.get(&u.bus).copied().unwrap_or(u.v_set_pu),
            q_min_mvar: Some(u.q_limits_mvar.0),
            q_max_mvar: Some(u.q_limits_mvar.1),
            mbase_mva: Some(u.mbase_mva),
            p_max_mw: None,
            regulating: u.regulating,
        })
        .collect();
    let slack = net
        .units
        .iter()
        .find(|u| u.slack)
        .map(|u| (u.bus, u.angle_deg))
        .unwrap_or((0, 0.0));
    super::ImportedCase {
        name: net.name.clone(),
        base_mva: base,
        f_hz: Some(net.f_hz),
        buses: net
            .buses
            .iter()
            .map(|b| Bus {
                id: b.id,
                name: b.name.clone(),
                base_kv: b.base_kv,
                status: true,
            })
            .collect(),
        lines: net
            .lines
            .iter()
            .map(|l| Line {
                from: l.from,
                to: l.to,
                r_pu: l.r_pu,
                x_pu: l.x_pu,
                b_pu: l.b_pu,
                circuits: 1,
                status: true,
            })
            .collect(),
        transformers: net
            .transformers
            .iter()
            .map(|t| Transformer {
                from: t.from,
                to: t.to,
                r_pu: t.r_pu,
                x_pu: t.x_pu,
                s_mva: base,
                tap_pu: t.tap_pu,
                shift_deg: t.shift_deg,
                b_pu: 0.0,
                status: true,
            })
            .collect(),
        loads: net
            .loads
            .iter()
            .map(|l| Load {
                bus: l.bus,
                p_mw: l.p_mw,
                q_mvar: l.q_mvar,
                status: true,
            })
            .collect(),
        shunts: net
            .shunts
            .iter()
            .map(|s| Shunt {
                bus: s.bus,
                q_mvar: s.q_mvar,
                p_mw: s.p_mw,
                status: true,
            })
            .collect(),
        units,
        slack,
        hvdc: net
            .links
            .iter()
            .map(|l| {
                let rating_pu = l.i_ac_max_pu;
                HvdcLink {
                    id: l.id.clone(),
                    from_bus: l.from_bus,
                    to_bus: l.to_bus,
                    i_ac_max_pu: rating_pu,
                    u_dc_pu: super::LINK_U_DC_PU,
                    i_dc_max_pu: rating_pu / super::LINK_U_DC_PU,
                    z_r_pu: 0.0,
                    z_x_pu: super::LINK_Z_X_PU_ON_RATING / rating_pu,
                    p_mw: l.p_mw,
                    q_from_mvar: 0.0,
                    q_to_mvar: 0.0,
                    ac_voltage_from: l.ac_voltage[0].clone(),
                    ac_voltage_to: l.ac_voltage[1].clone(),
                    dc_energy_time_constant_s: None,
                    c_dc_uf: None,
                    u_dc_rated_kv: None,
                    r_dc_pu: l.r_dc_pu,
                    loss_per_current_mw_per_pu: 0.0,
                    dc_voltage_control: LinkEnd::To,
                    dc_voltage_bandwidth_rad_s: crate::grid::DEFAULT_DC_VOLTAGE_BANDWIDTH_RAD_S,
                    u_dc_trip_low_pu: None,
                    u_dc_trip_high_pu: None,
                    dc_voltage_margin_pu: None,
                    status: true,
                }
            })
            .collect(),
        report,
    }
}

/// TWO-TERMINAL DC DATA: each in-service line as the constant P, Q its converters take
/// from (rectifier) and give to (inverter) their AC buses, computed by
/// [`super::psse_lcc::operating_point`] at the voltages the file stores (re-solved with
/// the power flow by [`import`]): a load P_r + jQ_r at the rectifier's bus, a load
/// −P_i + jQ_i at the inverter's. A line without an operating point (blocked, no bridges,
/// angle limits) is dropped with the reason.
fn two_terminal_dc_lines(
    raw: &RawCase,
    raw_file: &str,
    live: &dyn Fn(u32) -> bool,
    to: &dyn Fn(u32) -> u32,
    stored: &BTreeMap<u32, (f64, f64)>,
    net: &mut PsseNetwork,
) -> Result<(), PsseError> {
    const SECTION: &str = "TWO-TERMINAL DC DATA";
    for (k, dc) in raw.two_terminal_dc.iter().enumerate() {
        for (c, field) in [(&dc.rectifier, "IPR"), (&dc.inverter, "IPI")] {
            if !stored.contains_key(&c.bus) {
                return Err(PsseError::MissingBus {
                    file: raw_file.to_string(),
                    line: c.line,
                    section: SECTION,
                    index: k + 1,
                    field,
                    value: c.bus,
                });
            }
        }
        let what = format!(
            "two-terminal DC line {:?} {}-{} (line {})",
            dc.name, dc.rectifier.bus, dc.inverter.bus, dc.line
        );
        let (r, i) = (dc.rectifier.bus, dc.inverter.bus);
        if dc.mdc == 0 {
            net.dropped.push(format!("{what}: blocked (MDC = 0)"));
            continue;
        }
        if !live(r) || !live(i) {
            net.dropped.push(format!("{what}: at an isolated bus"));
            continue;
        }
        let vm = |b: u32| stored.get(&b).map(|s| s.0).unwrap_or(1.0);
        let (vr, vi) = (vm(r), vm(i));
        match super::psse_lcc::operating_point(dc, vr, vi) {
            Err(reason) => net
                .dropped
                .push(format!("{what}: no operating point: {reason}")),
            Ok(op) => {
                let (a, b) = (&op.rectifier, &op.inverter);
                net.approximated.push(format!(
                    "{what}: constant loads from the LCC equations at the stored |V| ({vr} pu, {vi} pu): I_d = {:.4} kA; rectifier V_d = {:.3} kV, alpha = {:.3} deg, tap {} , takes {:.3} MW + {:.3} MVAr at bus {r}; inverter V_d = {:.3} kV, gamma = {:.3} deg, tap {}, gives {:.3} MW and takes {:.3} MVAr at bus {i} (first values; re-solved with the power flow by `generator import`)",
                    op.id_ka,
                    a.vd_kv,
                    a.angle_deg,
                    a.tap,
                    a.p_mw,
                    a.q_mvar,
                    b.vd_kv,
                    b.angle_deg,
                    b.tap,
                    b.p_mw,
                    b.q_mvar
                ));
                let mut unmodelled = Vec::new();
                if dc.vcmod_kv > 0.0 {
                    unmodelled.push(format!("mode switch VCMOD = {} kV", dc.vcmod_kv));
                }
                if dc.delti > 0.0 {
                    unmodelled.push(format!("current margin DELTI = {}", dc.delti));
                }
                for (c, name) in [(&dc.rectifier, "XCAPR"), (&dc.inverter, "XCAPI")] {
                    if c.xcap_ohm != 0.0 {
                        unmodelled.push(format!("{name} = {} ohm", c.xcap_ohm));
                    }
                }
                if !unmodelled.is_empty() {
                    net.ignored
                        .push(format!("{what}: not modelled: {}", unmodelled.join(", ")));
                }
                net.dc_loads.push(super::psse_lcc::DcConverterLoads {
                    dc: dc.clone(),
                    rectifier_load: net.loads.len(),
                    inverter_load: net.loads.len() + 1,
                });
                net.loads.push(NetLoad {
                    bus: to(r),
                    p_mw: a.p_mw,
                    q_mvar: a.q_mvar,
                });
                net.loads.push(NetLoad {
                    bus: to(i),
                    p_mw: -b.p_mw,
                    q_mvar: b.q_mvar,
                });
            }
        }
    }
    Ok(())
}
