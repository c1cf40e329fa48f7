//! Importers of other grid formats into grid.json: the types and steps they share.
//!
//! An importer reads its file into an [`ImportedCase`] (network elements already in
//! grid.json's types, generating units without dynamics yet), noting in its
//! [`ImportReport`] every element it dropped, approximated or filled with a default.
//! [`to_grid`] then attaches machine data from a [`MachineTable`] (a supplement file,
//! DYR records or stated defaults), adds the links and controller settings given on the
//! command line ([`Settings`]), validates the result as grid.json would be, and
//! [`write_grid`] writes it atomically. Format readers: [`matpower`].

pub mod dyr;
pub mod psse;
pub mod psse_impedance;
pub mod psse_lcc;
pub mod psse_raw;

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// What an import did to the source, element by element; written to the grid.json key
/// `import` (accepted and ignored by the design) and printed by `generator import`.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ImportReport {
    /// The source file as given (its name only when the path is absolute).
    #[serde(default)]
    pub source: String,
    /// The source format, e.g. `MATPOWER version 2`.
    #[serde(default)]
    pub format: String,
    /// Elements of the source not in the grid, each with the reason.
    #[serde(default)]
    pub dropped: Vec<String>,
    /// Elements represented approximately, each with what was done.
    #[serde(default)]
    pub approximated: Vec<String>,
    /// Values the source did not give and the importer chose, each with its value.
    #[serde(default)]
    pub defaults_used: Vec<String>,
    /// Parts of the source read but not needed (e.g. `mpc.gencost`).
    #[serde(default)]
    pub ignored: Vec<String>,
    /// Values kept as given that are unusual, each named: a negative transformer resistance
    /// (a three-winding star equivalent) or a negative series reactance (a series capacitor
    /// or a star branch).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub kept_as_given: Vec<String>,
    /// Element counts of the written grid, e.g. `buses`, `machines`, `static_generators`.
    #[serde(default)]
    pub counts: BTreeMap<String, usize>,
}

pub mod matpower;

use std::path::Path;

use thiserror::Error;

use crate::error::GenError;
use crate::grid::{
    Bus, ControllerSpec, Generator, Grid, HvdcLink, Line, LinkEnd, Load, MIN_REACTANCE_PU,
    OperatingPointSpec, Shunt, StaticGenerator, System, Transformer,
};

/// Why an import failed. Every variant names the file; a bad value also names the line,
/// the record (e.g. `mpc.branch row 12`), the field (the format's column name) and the value.
#[derive(Debug, Error)]
pub enum ImportError {
    /// A field of a record has a value the importer cannot use.
    #[error("{file}:{line}: {record}: field `{field}` = {value}: {reason}")]
    Field {
        /// The file as given.
        file: String,
        /// 1-based line of the record.
        line: usize,
        /// The record, e.g. `mpc.branch row 12`.
        record: String,
        /// The field, by the format's column name, e.g. `T_BUS`.
        field: &'static str,
        /// The value as written.
        value: String,
        /// Why it is rejected.
        reason: String,
    },
    /// The file's structure is broken (truncated, unbalanced brackets, missing section).
    #[error("{file}:{line}: {reason}")]
    Syntax {
        /// The file as given.
        file: String,
        /// 1-based line where the problem shows (the last line for a truncated file).
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// A file cannot be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The imported case does not make a usable grid.json (names the grid.json element).
    #[error("{file}: the imported grid is not usable: {source}")]
    Grid {
        /// The source file.
        file: String,
        /// The grid.json validation error.
        source: GenError,
    },
    /// A command-line setting (`--link`, `--controller`, `--machines`) is unusable.
    #[error("{what}: {reason}")]
    Setting {
        /// The option and its value.
        what: String,
        /// Why it is rejected.
        reason: String,
    },
}

/// Classical machine data of one unit, on its own base `s_mva` (the unit's MBASE when `None`).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MachineData {
    /// Inertia constant H, s on the machine base.
    pub h_s: f64,
    /// Transient reactance X'd, pu on the machine base.
    pub xd_prime_pu: f64,
    /// Armature resistance Ra, pu on the machine base (default 0).
    #[serde(default)]
    pub ra_pu: f64,
    /// Damping D, pu on the machine base (default 0).
    #[serde(default)]
    pub d_pu: f64,
    /// Machine base, MVA (default: the unit's MBASE from the source file).
    #[serde(default)]
    pub s_mva: Option<f64>,
}

/// The stated defaults for units without machine data when an importer has no better
/// source (MATPOWER files carry none): H = 4 s, X'd = 0.3 pu, Ra = 0, D = 0 on the unit's
/// MBASE, typical of large thermal units (Kundur, *Power System Stability and Control*,
/// tables 3.2 and 4.3: H 2.5–10 s, X'd 0.15–0.4 pu).
pub const DEFAULT_MACHINE: MachineData = MachineData {
    h_s: 4.0,
    xd_prime_pu: 0.3,
    ra_pu: 0.0,
    d_pu: 0.0,
    s_mva: None,
};

/// Machine data by unit: `(bus, unit id)` → data, from a supplement (`--machines`), DYR
/// records (`--dyr`), or nothing; `default` for units without a record (`None`: such units
/// become static generators).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MachineTable {
    /// Records by (bus id, unit id at the bus as the source spells it).
    pub records: BTreeMap<(u32, String), MachineData>,
    /// Data for units without a record; `None` makes them static generators.
    pub default: Option<MachineData>,
    /// Where the records and the default come from (for the report).
    pub source: String,
}

/// `--machines FILE.json`: `{"default": {…}, "machines": [{"bus": 30, "id": "1", "h_s": …,
/// "xd_prime_pu": …, "ra_pu": …, "d_pu": …, "s_mva": …}, …]}`, both keys optional.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MachinesFile {
    #[serde(default)]
    default: Option<MachineData>,
    #[serde(default)]
    machines: Vec<MachineRecord>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MachineRecord {
    bus: u32,
    id: String,
    #[serde(flatten)]
    data: MachineData,
}

impl MachineTable {
    /// No records, every unit gets [`DEFAULT_MACHINE`] (MATPOWER without a supplement).
    pub fn stated_defaults() -> MachineTable {
        MachineTable {
            records: BTreeMap::new(),
            default: Some(DEFAULT_MACHINE),
            source: "stated defaults".into(),
        }
    }

    /// Read a `--machines` supplement; units it does not list get its `default`, else
    /// [`DEFAULT_MACHINE`].
    pub fn from_machines_file(path: &Path) -> Result<MachineTable, ImportError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ImportError::Io {
            path: name.clone(),
            source,
        })?;
        let mut de = serde_json::Deserializer::from_str(&text);
        let file: MachinesFile =
            serde_path_to_error::deserialize(&mut de).map_err(|e| ImportError::Syntax {
                file: name.clone(),
                line: e.inner().line(),
                reason: format!("at `{}`: {}", e.path(), e.inner()),
            })?;
        let mut records = BTreeMap::new();
        for (k, r) in file.machines.into_iter().enumerate() {
            if records.insert((r.bus, r.id.clone()), r.data).is_some() {
                return Err(ImportError::Setting {
                    what: format!("{name}: machines[{k}]"),
                    reason: format!("a second record for unit {} at bus {}", r.id, r.bus),
                });
            }
        }
        Ok(MachineTable {
            records,
            default: Some(file.default.unwrap_or(DEFAULT_MACHINE)),
            source: name,
        })
    }
}

/// A generating unit as read from the source, before machine data are attached.
#[derive(Clone, Debug, PartialEq)]
pub struct ImportedUnit {
    /// The source record, for messages, e.g. `mpc.gen row 3`.
    pub record: String,
    /// Bus id.
    pub bus: u32,
    /// Unit id at the bus as the source spells it (PSS/E's machine id; MATPOWER: the
    /// ordinal among the bus's units in `mpc.gen`, "1", "2", …).
    pub id: String,
    /// Active output, MW.
    pub p_mw: f64,
    /// Reactive output, MVAr (used for units that do not regulate).
    pub q_mvar: f64,
    /// Voltage set-point, pu.
    pub v_set_pu: f64,
    /// Reactive limits, MVAr (`None`: unlimited).
    pub q_min_mvar: Option<f64>,
    /// Reactive limits, MVAr (`None`: unlimited).
    pub q_max_mvar: Option<f64>,
    /// MBASE, MVA (`None` or 0: not given).
    pub mbase_mva: Option<f64>,
    /// Largest active output, MW, for a default machine base.
    pub p_max_mw: Option<f64>,
    /// Whether the unit regulates its bus's voltage (false: a PQ injection).
    pub regulating: bool,
}

/// An imported case: network elements in grid.json's types (in-service only), units
/// without dynamics yet, the slack, and the report so far.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImportedCase {
    /// Case name.
    pub name: String,
    /// System base, MVA.
    pub base_mva: f64,
    /// Nominal frequency if the source gives it, Hz.
    pub f_hz: Option<f64>,
    /// Buses.
    pub buses: Vec<Bus>,
    /// Lines.
    pub lines: Vec<Line>,
    /// Transformers.
    pub transformers: Vec<Transformer>,
    /// Loads.
    pub loads: Vec<Load>,
    /// Shunts.
    pub shunts: Vec<Shunt>,
    /// Generating units.
    pub units: Vec<ImportedUnit>,
    /// The slack bus id and its voltage angle, degrees.
    pub slack: (u32, f64),
    /// Links read from the source (PSS/E's VSC section).
    pub hvdc: Vec<HvdcLink>,
    /// The report so far (source, format, dropped, approximated, ignored).
    pub report: ImportReport,
}

/// `--link FROM:TO:RATING_MW`: a VSC-HVDC link with stated defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkSpec {
    /// Bus of the first converter.
    pub from_bus: u32,
    /// Bus of the second converter.
    pub to_bus: u32,
    /// Rating, MW.
    pub rating_mw: f64,
}

/// U_DC of a `--link`, pu: headroom over |V| ≈ 1 for |V_h + Z I_h| ≤ U_DC (as the shipped grid).
pub const LINK_U_DC_PU: f64 = 1.4;
/// Converter reactance of a `--link`, pu on the link's rating.
pub const LINK_Z_X_PU_ON_RATING: f64 = 0.15;

impl std::str::FromStr for LinkSpec {
    type Err = ImportError;
    fn from_str(s: &str) -> Result<LinkSpec, ImportError> {
        let bad = |reason: &str| ImportError::Setting {
            what: format!("--link {s}"),
            reason: format!("{reason} (expected FROM:TO:RATING_MW, e.g. 7:9:400)"),
        };
        let parts: Vec<&str> = s.split(':').collect();
        let [from, to, rating] = parts.as_slice() else {
            return Err(bad("three fields separated by `:` expected"));
        };
        let from_bus = from
            .trim()
            .parse()
            .map_err(|_| bad("FROM is not a bus id"))?;
        let to_bus = to.trim().parse().map_err(|_| bad("TO is not a bus id"))?;
        let rating_mw: f64 = rating
            .trim()
            .parse()
            .map_err(|_| bad("RATING_MW is not a number"))?;
        if !(rating_mw.is_finite() && rating_mw > 0.0) {
            return Err(bad("RATING_MW must be positive"));
        }
        Ok(LinkSpec {
            from_bus,
            to_bus,
            rating_mw,
        })
    }
}

impl LinkSpec {
    /// The link with stated defaults: I_AC,max = rating/S_base, U_DC = [`LINK_U_DC_PU`],
    /// I_DC,max = rating/(S_base·U_DC), X = [`LINK_Z_X_PU_ON_RATING`] on the rating, no
    /// scheduled transfer; every other key at its grid.json default.
    pub fn to_link(&self, id: String, base_mva: f64) -> HvdcLink {
        let i_max = self.rating_mw / base_mva;
        HvdcLink {
            id,
            from_bus: self.from_bus,
            to_bus: self.to_bus,
            i_ac_max_pu: i_max,
            u_dc_pu: LINK_U_DC_PU,
            i_dc_max_pu: i_max / LINK_U_DC_PU,
            z_r_pu: 0.0,
            z_x_pu: LINK_Z_X_PU_ON_RATING * base_mva / self.rating_mw,
            p_mw: 0.0,
            q_from_mvar: 0.0,
            q_to_mvar: 0.0,
            ac_voltage_from: None,
            ac_voltage_to: None,
            dc_energy_time_constant_s: None,
            c_dc_uf: None,
            u_dc_rated_kv: None,
            r_dc_pu: 0.0,
            loss_per_current_mw_per_pu: 0.0,
            dc_voltage_control: LinkEnd::To,
            dc_voltage_bandwidth_rad_s: crate::grid::DEFAULT_DC_VOLTAGE_BANDWIDTH_RAD_S,
            u_dc_trip_low_pu: None,
            u_dc_trip_high_pu: None,
            dc_voltage_margin_pu: None,
            status: true,
        }
    }
}

/// Settings given on the command line.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Settings {
    /// `--link` links, added after the source's own.
    pub links: Vec<LinkSpec>,
    /// `--controller FILE.json`: the `controller` section (default: all defaults).
    pub controller: Option<ControllerSpec>,
    /// `--f-hz`: the nominal frequency when the source has none (default [`DEFAULT_F_HZ`]).
    pub f_hz: Option<f64>,
}

/// Nominal frequency when neither the source nor `--f-hz` gives one, Hz (the MATPOWER test
/// cases are North American).
pub const DEFAULT_F_HZ: f64 = 60.0;

impl Settings {
    /// Read a `--controller` file: a JSON object in the form of grid.json's `controller`.
    pub fn controller_from_file(path: &Path) -> Result<ControllerSpec, ImportError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ImportError::Io {
            path: name.clone(),
            source,
        })?;
        let mut de = serde_json::Deserializer::from_str(&text);
        serde_path_to_error::deserialize(&mut de).map_err(|e| ImportError::Syntax {
            file: name,
            line: e.inner().line(),
            reason: format!("controller section at `{}`: {}", e.path(), e.inner()),
        })
    }
}

/// grid.json ids of units: `G{bus}_{id}` (machines and static generators alike).
pub fn unit_grid_id(bus: u32, id: &str) -> String {
    format!("G{bus}_{}", id.trim())
}

/// Turn an imported case into a validated [`Grid`]: attach machine data (units without
/// data and without a default become static generators; units that do not regulate are
/// static PQ generators), mark the slack, add the links and the controller section, fill
/// the `import` key. The bus-count limit of today's dense stages is not applied
/// ([`Grid::validate_except_size`]).
pub fn to_grid(
    case: ImportedCase,
    machines: &MachineTable,
    settings: &Settings,
) -> Result<Grid, ImportError> {
    let mut report = case.report.clone();
    let base = case.base_mva;
    let f_hz = match (case.f_hz, settings.f_hz) {
        (_, Some(f)) => f,
        (Some(f), None) => f,
        (None, None) => {
            report.defaults_used.push(format!(
                "system.f_hz = {DEFAULT_F_HZ} Hz (the source has no frequency; --f-hz sets it)"
            ));
            DEFAULT_F_HZ
        }
    };
    let mut generators = Vec::new();
    let mut statics = Vec::new();
    let mut defaulted = Vec::new();
    let mut slack_done = false;
    for u in &case.units {
        let gid = unit_grid_id(u.bus, &u.id);
        let is_slack = !slack_done && u.regulating && u.bus == case.slack.0;
        let record = machines.records.get(&(u.bus, u.id.trim().to_string()));
        let data = match (record, &machines.default) {
            (Some(d), _) => Some(d.clone()),
            (None, Some(d)) if u.regulating => {
                defaulted.push(gid.clone());
                Some(d.clone())
            }
            (None, None) if is_slack => {
                report.defaults_used.push(format!(
                    "{gid} ({}): the slack has no machine data: H = {} s, X'd = {} pu, Ra = {}, D = {} on its base",
                    u.record,
                    DEFAULT_MACHINE.h_s,
                    DEFAULT_MACHINE.xd_prime_pu,
                    DEFAULT_MACHINE.ra_pu,
                    DEFAULT_MACHINE.d_pu
                ));
                Some(DEFAULT_MACHINE)
            }
            _ => None,
        };
        let (q_min, q_max) = (u.q_min_mvar, u.q_max_mvar);
        match data {
            Some(d) if u.regulating => {
                // The machine base: the record's, else MBASE; for stated-default data never
                // below the unit's PMAX or |S| (case files often write MBASE = baseMVA for
                // units far larger, which would give E' of several pu).
                let floor = u
                    .p_max_mw
                    .unwrap_or(0.0)
                    .max(u.p_mw.hypot(u.q_mvar))
                    .max(1.0);
                let s_mva = match (d.s_mva, u.mbase_mva.filter(|m| *m > 0.0)) {
                    (Some(s), _) => s,
                    (None, Some(m)) if record.is_some() || m >= floor => m,
                    (None, m) => {
                        report.defaults_used.push(format!(
                            "{gid} ({}): machine base {floor} MVA = max(PMAX, |S|, 1) ({})",
                            u.record,
                            m.map(|m| format!("MBASE {m} MVA is smaller"))
                                .unwrap_or_else(|| "no MBASE".into())
                        ));
                        floor
                    }
                };
                if is_slack {
                    slack_done = true;
                }
                generators.push(Generator {
                    id: gid,
                    bus: u.bus,
                    s_mva,
                    h_s: d.h_s,
                    d_pu: d.d_pu,
                    xd_prime_pu: d.xd_prime_pu,
                    ra_pu: d.ra_pu,
                    p_mw: u.p_mw,
                    v_set_pu: u.v_set_pu,
                    slack: is_slack,
                    angle_deg: if is_slack { case.slack.1 } else { 0.0 },
                    q_min_mvar: q_min,
                    q_max_mvar: q_max,
                    status: true,
                });
            }
            _ => {
                if u.regulating {
                    report.approximated.push(format!(
                        "{gid} ({}): no machine data: a static generator (PV), a negative constant-impedance load in the model",
                        u.record
                    ));
                } else {
                    report.approximated.push(format!(
                        "{gid} ({}): at a bus that does not regulate voltage: a static PQ generator at P = {} MW, Q = {} MVAr",
                        u.record, u.p_mw, u.q_mvar
                    ));
                }
                statics.push(StaticGenerator {
                    id: gid,
                    bus: u.bus,
                    p_mw: u.p_mw,
                    q_mvar: u.q_mvar,
                    v_set_pu: u.regulating.then_some(u.v_set_pu),
                    s_mva: u.mbase_mva.filter(|m| *m > 0.0),
                    q_min_mvar: if u.regulating { q_min } else { None },
                    q_max_mvar: if u.regulating { q_max } else { None },
                    status: true,
                });
            }
        }
    }
    if !defaulted.is_empty() {
        let d = machines.default.clone().unwrap_or(DEFAULT_MACHINE);
        report.defaults_used.push(format!(
            "{} machines without a record in {}: H = {} s, X'd = {} pu, Ra = {} pu, D = {} pu on their MBASE: {}",
            defaulted.len(),
            machines.source,
            d.h_s,
            d.xd_prime_pu,
            d.ra_pu,
            d.d_pu,
            defaulted.join(", ")
        ));
    }
    let mut hvdc = case.hvdc.clone();
    for l in &settings.links {
        let id = format!("HVDC{}", hvdc.len() + 1);
        report.defaults_used.push(format!(
            "--link {}:{}:{} ({id}): U_DC = {LINK_U_DC_PU} pu, I_AC,max = {} pu, I_DC,max = {} pu, X = {LINK_Z_X_PU_ON_RATING} pu on the rating, no scheduled transfer",
            l.from_bus,
            l.to_bus,
            l.rating_mw,
            l.rating_mw / base,
            l.rating_mw / base / LINK_U_DC_PU
        ));
        hvdc.push(l.to_link(id, base));
    }
    report
        .kept_as_given
        .extend(negative_impedances(&case.lines, &case.transformers));
    let mut grid = Grid {
        name: case.name.clone(),
        system: System {
            base_mva: base,
            f_hz,
        },
        buses: case.buses,
        lines: case.lines,
        transformers: case.transformers,
        loads: case.loads,
        shunts: case.shunts,
        generators,
        static_generators: statics,
        hvdc,
        operating_point: OperatingPointSpec::PowerFlow,
        controller: settings.controller.clone().unwrap_or_default(),
        import: None,
        measurement: Default::default(),
    };
    for (key, n) in [
        ("buses", grid.buses.len()),
        ("lines", grid.lines.len()),
        ("transformers", grid.transformers.len()),
        ("loads", grid.loads.len()),
        ("shunts", grid.shunts.len()),
        ("machines", grid.generators.len()),
        ("static_generators", grid.static_generators.len()),
        ("hvdc", grid.hvdc.len()),
    ] {
        report.counts.insert(key.into(), n);
    }
    grid.import = Some(report);
    grid.validate_except_size()
        .map_err(|source| ImportError::Grid {
            file: case.report.source.clone(),
            source,
        })?;
    Ok(grid)
}

/// One line per branch with a negative series resistance or reactance, naming the grid.json
/// element (`lines[i]`/`transformers[i]` and its buses), the field and the value. Both are
/// kept: a negative R or X is what the star equivalent of a three-winding transformer (or a
/// series capacitor) has, and the power flow and the model take it as it is.
pub fn negative_impedances(lines: &[Line], transformers: &[Transformer]) -> Vec<String> {
    let mut out = Vec::new();
    let mut note = |el: String, field: &str, v: f64, what: &str| {
        out.push(format!("{el}: {field} = {v} < 0 kept ({what})"));
    };
    for (i, l) in lines.iter().enumerate() {
        if l.x_pu < 0.0 {
            let el = format!("lines[{i}] ({}-{})", l.from, l.to);
            note(el, "x_pu", l.x_pu, "a series capacitor");
        }
    }
    for (i, t) in transformers.iter().enumerate() {
        let el = format!("transformers[{i}] ({}-{})", t.from, t.to);
        if t.r_pu < 0.0 {
            let what = "a three-winding star-equivalent branch";
            note(el.clone(), "r_pu", t.r_pu, what);
        }
        if t.x_pu < 0.0 {
            note(el, "x_pu", t.x_pu, "a three-winding star-equivalent branch");
        }
    }
    out
}

/// The grid as pretty-printed JSON text (what `generator import` writes).
pub fn grid_to_json(grid: &Grid) -> Result<String, ImportError> {
    serde_json::to_string_pretty(grid)
        .map(|mut s| {
            s.push('\n');
            s
        })
        .map_err(|e| ImportError::Setting {
            what: "grid.json".into(),
            reason: e.to_string(),
        })
}

/// Write `text` to `path` atomically: a temporary file in the same folder, renamed into
/// place, so a failure never leaves a half-written or overwritten file.
pub fn write_atomic(path: &Path, text: &str) -> Result<(), ImportError> {
    let io = |p: &Path| {
        let p = p.display().to_string();
        move |source| ImportError::Io { path: p, source }
    };
    if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
    }
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "grid.json".into());
    let tmp = path.with_file_name(format!(".{name}.tmp"));
    std::fs::write(&tmp, text).map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        io(path)(e)
    })
}

/// Merge the two ends of every zero-impedance branch (|x| < [`MIN_REACTANCE_PU`] and
/// r < [`MIN_REACTANCE_PU`]) into one bus, the one with the lower id: branches between
/// merged buses are dropped, every element at a merged bus moves to the kept one. Each
/// merge is listed in `report.approximated`. (A zero-impedance branch is singular in Y.)
pub fn merge_zero_impedance(case: &mut ImportedCase) {
    let zero = |r: f64, x: f64| r.abs() < MIN_REACTANCE_PU && x.abs() < MIN_REACTANCE_PU;
    let mut parent: BTreeMap<u32, u32> = BTreeMap::new();
    fn find(parent: &BTreeMap<u32, u32>, mut b: u32) -> u32 {
        while let Some(&p) = parent.get(&b) {
            if p == b {
                break;
            }
            b = p;
        }
        b
    }
    let mut pairs = Vec::new();
    for l in &case.lines {
        if zero(l.r_pu, l.x_pu) {
            pairs.push((l.from, l.to, "line"));
        }
    }
    for t in &case.transformers {
        if zero(t.r_pu, t.x_pu) && t.tap_pu == 1.0 && t.shift_deg == 0.0 {
            pairs.push((t.from, t.to, "transformer"));
        }
    }
    if pairs.is_empty() {
        return;
    }
    for (a, b, what) in pairs {
        let (ra, rb) = (find(&parent, a), find(&parent, b));
        let (keep, gone) = (ra.min(rb), ra.max(rb));
        if keep != gone {
            parent.insert(gone, keep);
            case.report.approximated.push(format!(
                "zero-impedance {what} {a}-{b}: buses merged (bus {gone} into bus {keep})"
            ));
        }
    }
    let map = |b: u32| find(&parent, b);
    case.buses.retain(|b| map(b.id) == b.id);
    case.lines.retain(|l| map(l.from) != map(l.to));
    case.transformers.retain(|t| map(t.from) != map(t.to));
    for l in &mut case.lines {
        (l.from, l.to) = (map(l.from), map(l.to));
    }
    for t in &mut case.transformers {
        (t.from, t.to) = (map(t.from), map(t.to));
    }
    for l in &mut case.loads {
        l.bus = map(l.bus);
    }
    for s in &mut case.shunts {
        s.bus = map(s.bus);
    }
    for u in &mut case.units {
        u.bus = map(u.bus);
    }
    for h in &mut case.hvdc {
        (h.from_bus, h.to_bus) = (map(h.from_bus), map(h.to_bus));
    }
    case.slack.0 = map(case.slack.0);
}

/// The name a report gives a source path: as given, or its file name when absolute.
pub fn source_name(path: &Path) -> String {
    if path.is_absolute() {
        path.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    } else {
        path.display().to_string()
    }
}

/// Parse grid.json text as [`Grid::from_json`] does, but without today's bus-count limit
/// ([`Grid::validate_except_size`]): to read back what an importer wrote for a large grid.
pub fn parse_grid_any_size(text: &str) -> Result<Grid, GenError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut de = serde_json::Deserializer::from_str(text);
    let grid: Grid = serde_path_to_error::deserialize(&mut de)?;
    de.end()?;
    let grid = grid.in_service()?;
    grid.validate_except_size()?;
    Ok(grid)
}
