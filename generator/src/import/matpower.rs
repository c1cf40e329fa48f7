//! MATPOWER case files, version 2 (`function mpc = NAME`, `mpc.version = '2'`,
//! `mpc.baseMVA`, `mpc.bus`, `mpc.gen`, `mpc.branch`).
//!
//! The reader understands `%` comments, `...` continuations, and `;` or newlines between
//! matrix rows (commas or blanks between entries). Other `mpc.*` fields (`gencost`,
//! `areas`, `bus_name`, …) are read over and listed in the report's `ignored`. MATPOWER
//! has no machine data: dynamics come from a [`MachineTable`] (a `--machines` supplement or
//! [`MachineTable::stated_defaults`]). Errors name the file, the line, the record
//! (`mpc.branch row 12`), the column (`T_BUS`) and the value.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use super::{
    ImportError, ImportReport, ImportedCase, ImportedUnit, MachineTable, Settings,
    merge_zero_impedance, source_name, to_grid,
};
use crate::grid::{Bus, Grid, Line, Load, MIN_REACTANCE_PU, Shunt, Transformer};

/// Column names of `mpc.bus` (MATPOWER's `idx_bus`; 13 in a case file, 17 with OPF results).
pub const BUS_COLUMNS: [&str; 17] = [
    "BUS_I", "BUS_TYPE", "PD", "QD", "GS", "BS", "BUS_AREA", "VM", "VA", "BASE_KV", "ZONE", "VMAX",
    "VMIN", "LAM_P", "LAM_Q", "MU_VMAX", "MU_VMIN",
];
/// Column names of `mpc.gen` (`idx_gen`; 21 in version 2, 10 at least, 25 with OPF results).
pub const GEN_COLUMNS: [&str; 25] = [
    "GEN_BUS",
    "PG",
    "QG",
    "QMAX",
    "QMIN",
    "VG",
    "MBASE",
    "GEN_STATUS",
    "PMAX",
    "PMIN",
    "PC1",
    "PC2",
    "QC1MIN",
    "QC1MAX",
    "QC2MIN",
    "QC2MAX",
    "RAMP_AGC",
    "RAMP_10",
    "RAMP_30",
    "RAMP_Q",
    "APF",
    "MU_PMAX",
    "MU_PMIN",
    "MU_QMAX",
    "MU_QMIN",
];
/// Column names of `mpc.branch` (`idx_brch`; 13 in a case file, 17 or 21 with results).
pub const BRANCH_COLUMNS: [&str; 21] = [
    "F_BUS",
    "T_BUS",
    "BR_R",
    "BR_X",
    "BR_B",
    "RATE_A",
    "RATE_B",
    "RATE_C",
    "TAP",
    "SHIFT",
    "BR_STATUS",
    "ANGMIN",
    "ANGMAX",
    "PF",
    "QF",
    "PT",
    "QT",
    "MU_SF",
    "MU_ST",
    "MU_ANGMIN",
    "MU_ANGMAX",
];
/// Fewest columns read from each matrix (through `BASE_KV`, `PMIN`, `BR_STATUS`).
const MIN_COLUMNS: [(&str, usize); 3] = [("bus", 10), ("gen", 10), ("branch", 11)];

/// Reactive limits at or beyond this magnitude, MVAr, mean "unlimited" (MATPOWER cases
/// write 9999 or Inf; the former is kept, only huge values are dropped).
pub const UNLIMITED_MVAR: f64 = 1e9;

/// One matrix row as written.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// 1-based line where the row starts.
    pub line: usize,
    /// The entries as written.
    pub cells: Vec<String>,
}

/// An `mpc.NAME = [ … ];` matrix.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Matrix {
    /// 1-based line of `mpc.NAME`.
    pub line: usize,
    /// Its rows.
    pub rows: Vec<Row>,
}

/// A parsed case file, before conversion.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MatpowerCase {
    /// The file as given.
    pub file: String,
    /// The function name (`function mpc = case9`).
    pub name: String,
    /// `mpc.version`, with its line.
    pub version: Option<(String, usize)>,
    /// `mpc.baseMVA`, with its line.
    pub base_mva: Option<(String, usize)>,
    /// Matrices by field name (`bus`, `gen`, `branch`, and any other).
    pub matrices: BTreeMap<String, Matrix>,
    /// Other fields, with their line.
    pub other: Vec<(String, usize)>,
    /// Last line of the file.
    pub last_line: usize,
}

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Word(String),
    Str(String),
    Punct(char),
    Newline,
}

/// Split the text into tokens with their lines: comments dropped, `...` joins lines.
fn tokens(text: &str) -> Vec<(Tok, usize)> {
    let mut out = Vec::new();
    let mut line = 1;
    let mut chars = text.chars().peekable();
    let mut word = String::new();
    let flush = |word: &mut String, out: &mut Vec<(Tok, usize)>, line: usize| {
        if !word.is_empty() {
            out.push((Tok::Word(std::mem::take(word)), line));
        }
    };
    while let Some(c) = chars.next() {
        match c {
            '%' | '#' => {
                flush(&mut word, &mut out, line);
                while chars.peek().is_some_and(|&n| n != '\n') {
                    chars.next();
                }
            }
            '.' if word.is_empty() && chars.peek() == Some(&'.') => {
                // `...`: the rest of the line is a comment and the row continues.
                while chars.peek().is_some_and(|&n| n != '\n') {
                    chars.next();
                }
                if chars.next() == Some('\n') {
                    line += 1;
                }
            }
            '\n' => {
                flush(&mut word, &mut out, line);
                out.push((Tok::Newline, line));
                line += 1;
            }
            '\'' | '"' if word.is_empty() => {
                let mut s = String::new();
                let start = line;
                for n in chars.by_ref() {
                    if n == c {
                        break;
                    }
                    if n == '\n' {
                        line += 1;
                    }
                    s.push(n);
                }
                out.push((Tok::Str(s), start));
            }
            '=' | '[' | ']' | '{' | '}' | ';' | ',' | '(' | ')' => {
                flush(&mut word, &mut out, line);
                out.push((Tok::Punct(c), line));
            }
            c if c.is_whitespace() => flush(&mut word, &mut out, line),
            c => word.push(c),
        }
    }
    flush(&mut word, &mut out, line);
    out
}

/// Read a case file.
pub fn read(path: &Path) -> Result<MatpowerCase, ImportError> {
    let text = std::fs::read_to_string(path).map_err(|source| ImportError::Io {
        path: path.display().to_string(),
        source,
    })?;
    parse(&source_name(path), &text)
}

/// Parse case-file text (`file` names it in errors).
pub fn parse(file: &str, text: &str) -> Result<MatpowerCase, ImportError> {
    let toks = tokens(text);
    let last_line = text.lines().count().max(1);
    let syntax = |line: usize, reason: String| ImportError::Syntax {
        file: file.to_string(),
        line,
        reason,
    };
    let mut case = MatpowerCase {
        file: file.to_string(),
        last_line,
        ..MatpowerCase::default()
    };
    let mut k = 0;
    while let Some((tok, line)) = toks.get(k) {
        let line = *line;
        k += 1;
        let Tok::Word(w) = tok else { continue };
        if w == "function" {
            // function mpc = NAME
            while let Some((t, _)) = toks.get(k) {
                k += 1;
                match t {
                    Tok::Newline => break,
                    Tok::Word(n) => case.name = n.clone(),
                    _ => {}
                }
            }
            continue;
        }
        let Some(field) = w.strip_prefix("mpc.") else {
            // Not an mpc field (e.g. `return`): read over the statement.
            while let Some((t, _)) = toks.get(k) {
                if matches!(t, Tok::Newline | Tok::Punct(';')) {
                    break;
                }
                k += 1;
            }
            continue;
        };
        if toks.get(k).map(|t| &t.0) != Some(&Tok::Punct('=')) {
            return Err(syntax(
                line,
                format!("`mpc.{field}` is not followed by `=`"),
            ));
        }
        k += 1;
        match toks.get(k) {
            Some((Tok::Punct('['), _)) => {
                k += 1;
                let mut m = Matrix {
                    line,
                    rows: Vec::new(),
                };
                let mut row = Row {
                    line,
                    cells: Vec::new(),
                };
                loop {
                    let Some((t, l)) = toks.get(k) else {
                        return Err(syntax(
                            last_line,
                            format!(
                                "the file ends inside `mpc.{field}` (opened at line {line}): missing `]` (truncated file?)"
                            ),
                        ));
                    };
                    k += 1;
                    match t {
                        Tok::Word(c) => {
                            if row.cells.is_empty() {
                                row.line = *l;
                            }
                            row.cells.push(c.clone());
                        }
                        Tok::Punct(',') => {}
                        Tok::Punct(';') | Tok::Newline => {
                            if !row.cells.is_empty() {
                                m.rows.push(std::mem::replace(
                                    &mut row,
                                    Row {
                                        line: *l,
                                        cells: Vec::new(),
                                    },
                                ));
                            }
                        }
                        Tok::Punct(']') => {
                            if !row.cells.is_empty() {
                                m.rows.push(row);
                            }
                            break;
                        }
                        Tok::Str(s) => {
                            return Err(syntax(
                                *l,
                                format!("`mpc.{field}`: a string '{s}' inside a numeric matrix"),
                            ));
                        }
                        Tok::Punct(p) => {
                            return Err(syntax(
                                *l,
                                format!(
                                    "`mpc.{field}` (opened at line {line}): unexpected `{p}` inside the matrix (a missing `]`?)"
                                ),
                            ));
                        }
                    }
                }
                case.matrices.insert(field.to_string(), m);
            }
            Some((Tok::Punct('{'), _)) => {
                k += 1;
                let mut depth = 1;
                while depth > 0 {
                    let Some((t, _)) = toks.get(k) else {
                        return Err(syntax(
                            last_line,
                            format!(
                                "the file ends inside `mpc.{field}` (opened at line {line}): missing `}}` (truncated file?)"
                            ),
                        ));
                    };
                    k += 1;
                    match t {
                        Tok::Punct('{') => depth += 1,
                        Tok::Punct('}') => depth -= 1,
                        _ => {}
                    }
                }
                case.other.push((field.to_string(), line));
            }
            Some((Tok::Str(s), _)) | Some((Tok::Word(s), _)) => {
                k += 1;
                match field {
                    "version" => case.version = Some((s.clone(), line)),
                    "baseMVA" => case.base_mva = Some((s.clone(), line)),
                    _ => case.other.push((field.to_string(), line)),
                }
            }
            _ => {
                return Err(syntax(
                    line,
                    format!("`mpc.{field} =` has no value (truncated file?)"),
                ));
            }
        }
    }
    Ok(case)
}

/// A parsed number (MATLAB spellings `Inf`, `-Inf` accepted; `NaN` is not a value).
fn number(s: &str) -> Option<f64> {
    match s {
        "Inf" | "inf" | "+Inf" => Some(f64::INFINITY),
        "-Inf" | "-inf" => Some(f64::NEG_INFINITY),
        _ => s.parse::<f64>().ok().filter(|v| !v.is_nan()),
    }
}

/// A matrix with every cell numeric and every row the same width, with its column names.
struct Table<'a> {
    file: &'a str,
    name: &'static str,
    columns: &'static [&'static str],
    rows: Vec<(usize, Vec<f64>)>,
    raw: &'a Matrix,
}

impl<'a> Table<'a> {
    fn new(
        case: &'a MatpowerCase,
        name: &'static str,
        columns: &'static [&'static str],
    ) -> Result<Table<'a>, ImportError> {
        let Some(m) = case.matrices.get(name) else {
            return Err(ImportError::Syntax {
                file: case.file.clone(),
                line: case.last_line,
                reason: format!("no `mpc.{name}` matrix in the file (truncated file?)"),
            });
        };
        let min = MIN_COLUMNS
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, c)| *c)
            .unwrap_or(1);
        let width = m.rows.first().map(|r| r.cells.len()).unwrap_or(0);
        let mut rows = Vec::with_capacity(m.rows.len());
        for (k, r) in m.rows.iter().enumerate() {
            let record = format!("mpc.{name} row {}", k + 1);
            if r.cells.len() != width || width < min || width > columns.len() {
                return Err(ImportError::Field {
                    file: case.file.clone(),
                    line: r.line,
                    record,
                    field: "(columns)",
                    value: format!("{} columns", r.cells.len()),
                    reason: if r.cells.len() != width {
                        format!("the first row of mpc.{name} has {width}: every row needs the same")
                    } else {
                        format!(
                            "mpc.{name} needs {min} to {} columns ({} …)",
                            columns.len(),
                            columns
                                .iter()
                                .take(min)
                                .copied()
                                .collect::<Vec<_>>()
                                .join(" ")
                        )
                    },
                });
            }
            let mut values = Vec::with_capacity(width);
            for (c, cell) in r.cells.iter().enumerate() {
                let Some(v) = number(cell) else {
                    return Err(ImportError::Field {
                        file: case.file.clone(),
                        line: r.line,
                        record,
                        field: columns.get(c).copied().unwrap_or("?"),
                        value: cell.clone(),
                        reason: "not a number".into(),
                    });
                };
                values.push(v);
            }
            rows.push((r.line, values));
        }
        Ok(Table {
            file: &case.file,
            name,
            columns,
            rows,
            raw: m,
        })
    }

    fn err(&self, row: usize, col: usize, reason: impl Into<String>) -> ImportError {
        ImportError::Field {
            file: self.file.to_string(),
            line: self.rows.get(row).map(|r| r.0).unwrap_or(self.raw.line),
            record: format!("mpc.{} row {}", self.name, row + 1),
            field: self.columns.get(col).copied().unwrap_or("?"),
            value: self
                .raw
                .rows
                .get(row)
                .and_then(|r| r.cells.get(col))
                .cloned()
                .unwrap_or_default(),
            reason: reason.into(),
        }
    }

    fn get(&self, row: usize, col: usize) -> f64 {
        self.rows
            .get(row)
            .and_then(|r| r.1.get(col))
            .copied()
            .unwrap_or(0.0)
    }

    /// A finite value.
    fn finite(&self, row: usize, col: usize) -> Result<f64, ImportError> {
        let v = self.get(row, col);
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.err(row, col, "must be finite"))
        }
    }

    /// A bus id: a positive integer.
    fn bus_id(&self, row: usize, col: usize) -> Result<u32, ImportError> {
        let v = self.get(row, col);
        if v.fract() == 0.0 && v >= 1.0 && v <= f64::from(u32::MAX) {
            Ok(v as u32)
        } else {
            Err(self.err(row, col, "a bus number must be a positive integer"))
        }
    }
}

/// Column indices (MATPOWER's `idx_*`).
mod col {
    pub const BUS_I: usize = 0;
    pub const BUS_TYPE: usize = 1;
    pub const PD: usize = 2;
    pub const QD: usize = 3;
    pub const GS: usize = 4;
    pub const BS: usize = 5;
    pub const VM: usize = 7;
    pub const VA: usize = 8;
    pub const BASE_KV: usize = 9;
    pub const GEN_BUS: usize = 0;
    pub const PG: usize = 1;
    pub const QG: usize = 2;
    pub const QMAX: usize = 3;
    pub const QMIN: usize = 4;
    pub const VG: usize = 5;
    pub const MBASE: usize = 6;
    pub const GEN_STATUS: usize = 7;
    pub const PMAX: usize = 8;
    pub const F_BUS: usize = 0;
    pub const T_BUS: usize = 1;
    pub const BR_R: usize = 2;
    pub const BR_X: usize = 3;
    pub const BR_B: usize = 4;
    pub const TAP: usize = 8;
    pub const SHIFT: usize = 9;
    pub const BR_STATUS: usize = 10;
}

impl MatpowerCase {
    /// The version and base checks, with errors naming the line.
    fn header(&self) -> Result<f64, ImportError> {
        let syntax = |line: usize, reason: String| ImportError::Syntax {
            file: self.file.clone(),
            line,
            reason,
        };
        match &self.version {
            Some((v, _)) if v.trim() == "2" => {}
            Some((v, line)) => {
                return Err(ImportError::Field {
                    file: self.file.clone(),
                    line: *line,
                    record: "mpc.version".into(),
                    field: "version",
                    value: format!("'{v}'"),
                    reason: "unknown case format version: only version 2 is read (MATPOWER's `savecase` writes it)".into(),
                });
            }
            None => {
                return Err(syntax(
                    self.last_line,
                    "no `mpc.version` (a version 2 case file sets `mpc.version = '2';`)".into(),
                ));
            }
        }
        let Some((b, line)) = &self.base_mva else {
            return Err(syntax(self.last_line, "no `mpc.baseMVA`".into()));
        };
        match number(b) {
            Some(v) if v.is_finite() && v > 0.0 => Ok(v),
            _ => Err(ImportError::Field {
                file: self.file.clone(),
                line: *line,
                record: "mpc.baseMVA".into(),
                field: "baseMVA",
                value: b.clone(),
                reason: "must be a positive number, MVA".into(),
            }),
        }
    }

    /// The stored power-flow solution: (bus id, VM pu, VA degrees) per `mpc.bus` row.
    pub fn stored_voltages(&self) -> Result<Vec<(u32, f64, f64)>, ImportError> {
        let bus = Table::new(self, "bus", &BUS_COLUMNS)?;
        (0..bus.rows.len())
            .map(|r| {
                Ok((
                    bus.bus_id(r, col::BUS_I)?,
                    bus.finite(r, col::VM)?,
                    bus.finite(r, col::VA)?,
                ))
            })
            .collect()
    }

    /// Convert to an [`ImportedCase`] (in-service elements only; what is dropped or
    /// approximated is in its report).
    pub fn to_imported(&self) -> Result<ImportedCase, ImportError> {
        let base_mva = self.header()?;
        let bus = Table::new(self, "bus", &BUS_COLUMNS)?;
        let gen_t = Table::new(self, "gen", &GEN_COLUMNS)?;
        let branch = Table::new(self, "branch", &BRANCH_COLUMNS)?;
        let mut report = ImportReport {
            source: self.file.clone(),
            format: "MATPOWER case, version 2".into(),
            ..ImportReport::default()
        };
        for name in self.matrices.keys() {
            if !["bus", "gen", "branch"].contains(&name.as_str()) {
                report
                    .ignored
                    .push(format!("mpc.{name} (not needed for the dynamic model)"));
            }
        }
        for (name, line) in &self.other {
            report
                .ignored
                .push(format!("mpc.{name} (line {line}, not needed)"));
        }
        // Buses.
        let mut buses = Vec::new();
        let mut loads = Vec::new();
        let mut shunts = Vec::new();
        let mut kind: BTreeMap<u32, u32> = BTreeMap::new();
        let mut slack: Option<(u32, f64)> = None;
        for r in 0..bus.rows.len() {
            let id = bus.bus_id(r, col::BUS_I)?;
            let t = bus.get(r, col::BUS_TYPE);
            if ![1.0, 2.0, 3.0, 4.0].contains(&t) {
                return Err(bus.err(
                    r,
                    col::BUS_TYPE,
                    "must be 1 (PQ), 2 (PV), 3 (reference) or 4 (isolated)",
                ));
            }
            if kind.insert(id, t as u32).is_some() {
                return Err(bus.err(r, col::BUS_I, "duplicate bus number"));
            }
            let (pd, qd, gs, bs) = (
                bus.finite(r, col::PD)?,
                bus.finite(r, col::QD)?,
                bus.finite(r, col::GS)?,
                bus.finite(r, col::BS)?,
            );
            if t == 4.0 {
                report.dropped.push(format!(
                    "bus {id} (mpc.bus row {}): isolated (BUS_TYPE 4)",
                    r + 1
                ));
                continue;
            }
            if t == 3.0 {
                if let Some((first, _)) = slack {
                    return Err(bus.err(
                        r,
                        col::BUS_TYPE,
                        format!("a second reference bus (bus {first} is one): one slack only"),
                    ));
                }
                slack = Some((id, bus.finite(r, col::VA)?));
            }
            let kv = bus.finite(r, col::BASE_KV)?;
            buses.push(Bus {
                id,
                name: String::new(),
                base_kv: (kv > 0.0).then_some(kv),
                status: true,
            });
            if pd != 0.0 || qd != 0.0 {
                loads.push(Load {
                    bus: id,
                    p_mw: pd,
                    q_mvar: qd,
                    status: true,
                });
            }
            if gs != 0.0 || bs != 0.0 {
                shunts.push(Shunt {
                    bus: id,
                    q_mvar: bs,
                    p_mw: gs,
                    status: true,
                });
            }
        }
        let Some(slack) = slack else {
            return Err(ImportError::Syntax {
                file: self.file.clone(),
                line: bus.raw.line,
                reason: "mpc.bus has no reference bus (BUS_TYPE 3)".into(),
            });
        };
        // Generators.
        let mut units: Vec<ImportedUnit> = Vec::new();
        let mut ordinal: BTreeMap<u32, usize> = BTreeMap::new();
        let mut v_set_at: BTreeMap<u32, (f64, String)> = BTreeMap::new();
        let mut slack_has_unit = false;
        for r in 0..gen_t.rows.len() {
            let record = format!("mpc.gen row {}", r + 1);
            let b = gen_t.bus_id(r, col::GEN_BUS)?;
            let Some(&t) = kind.get(&b) else {
                return Err(gen_t.err(r, col::GEN_BUS, "no bus with this number in mpc.bus"));
            };
            let n = ordinal.entry(b).or_insert(0);
            *n += 1;
            let id = n.to_string();
            if gen_t.get(r, col::GEN_STATUS) <= 0.0 {
                report
                    .dropped
                    .push(format!("{record} (bus {b}): out of service (GEN_STATUS 0)"));
                continue;
            }
            if t == 4 {
                report
                    .dropped
                    .push(format!("{record} (bus {b}): at an isolated bus"));
                continue;
            }
            let limit = |c: usize| -> Result<Option<f64>, ImportError> {
                let v = gen_t.get(r, c);
                if v.is_nan() {
                    return Err(gen_t.err(r, c, "not a number"));
                }
                Ok((v.abs() < UNLIMITED_MVAR).then_some(v))
            };
            let (q_max, q_min) = (limit(col::QMAX)?, limit(col::QMIN)?);
            if let (Some(lo), Some(hi)) = (q_min, q_max)
                && lo > hi
            {
                return Err(gen_t.err(r, col::QMIN, format!("above QMAX = {hi}")));
            }
            let regulating = t == 2 || t == 3;
            let mut v_set = gen_t.finite(r, col::VG)?;
            if regulating {
                match v_set_at.get(&b) {
                    Some((v0, first)) if (v_set - v0).abs() > 1e-9 => {
                        report.approximated.push(format!(
                            "{record} (bus {b}): VG = {v_set} differs from {first}'s {v0}; the bus is regulated to {v0}"
                        ));
                        v_set = *v0;
                    }
                    Some(_) => {}
                    None => {
                        v_set_at.insert(b, (v_set, record.clone()));
                    }
                }
            }
            if b == slack.0 {
                slack_has_unit = true;
            }
            let mbase = gen_t.finite(r, col::MBASE)?;
            let pmax = gen_t.get(r, col::PMAX);
            units.push(ImportedUnit {
                record,
                bus: b,
                id,
                p_mw: gen_t.finite(r, col::PG)?,
                q_mvar: gen_t.finite(r, col::QG)?,
                v_set_pu: v_set,
                q_min_mvar: q_min,
                q_max_mvar: q_max,
                mbase_mva: (mbase > 0.0).then_some(mbase),
                p_max_mw: (pmax.is_finite() && pmax > 0.0).then_some(pmax),
                regulating,
            });
        }
        if !slack_has_unit {
            return Err(ImportError::Syntax {
                file: self.file.clone(),
                line: gen_t.raw.line,
                reason: format!(
                    "the reference bus {} has no in-service generator in mpc.gen",
                    slack.0
                ),
            });
        }
        // Branches.
        let mut lines = Vec::new();
        let mut transformers = Vec::new();
        let isolated: BTreeSet<u32> = kind
            .iter()
            .filter(|(_, t)| **t == 4)
            .map(|(b, _)| *b)
            .collect();
        for r in 0..branch.rows.len() {
            let record = format!("mpc.branch row {}", r + 1);
            let f = branch.bus_id(r, col::F_BUS)?;
            let t = branch.bus_id(r, col::T_BUS)?;
            for (c, b) in [(col::F_BUS, f), (col::T_BUS, t)] {
                if !kind.contains_key(&b) {
                    return Err(branch.err(r, c, "no bus with this number in mpc.bus"));
                }
            }
            if branch.get(r, col::BR_STATUS) <= 0.0 {
                report
                    .dropped
                    .push(format!("{record} ({f}-{t}): out of service (BR_STATUS 0)"));
                continue;
            }
            if isolated.contains(&f) || isolated.contains(&t) {
                report
                    .dropped
                    .push(format!("{record} ({f}-{t}): to an isolated bus"));
                continue;
            }
            let r_pu = branch.finite(r, col::BR_R)?;
            let mut x_pu = branch.finite(r, col::BR_X)?;
            let b_pu = branch.finite(r, col::BR_B)?;
            let tap = branch.finite(r, col::TAP)?;
            let shift = branch.finite(r, col::SHIFT)?;
            if x_pu.abs() < MIN_REACTANCE_PU && r_pu.abs() >= MIN_REACTANCE_PU {
                report.approximated.push(format!(
                    "{record} ({f}-{t}): BR_X = {x_pu} with BR_R = {r_pu}: x set to {MIN_REACTANCE_PU:e} pu"
                ));
                x_pu = MIN_REACTANCE_PU;
            }
            if tap == 0.0 && shift == 0.0 {
                lines.push(Line {
                    from: f,
                    to: t,
                    r_pu,
                    x_pu,
                    b_pu,
                    circuits: 1,
                    status: true,
                });
            } else {
                if tap < 0.0 {
                    return Err(branch.err(r, col::TAP, "a tap ratio must be positive (0: none)"));
                }
                transformers.push(Transformer {
                    from: f,
                    to: t,
                    r_pu,
                    x_pu,
                    s_mva: base_mva,
                    tap_pu: if tap == 0.0 { 1.0 } else { tap },
                    shift_deg: shift,
                    b_pu,
                    status: true,
                });
            }
        }
        let mut case = ImportedCase {
            name: if self.name.is_empty() {
                self.file.clone()
            } else {
                self.name.clone()
            },
            base_mva,
            f_hz: None,
            buses,
            lines,
            transformers,
            loads,
            shunts,
            units,
            slack,
            hvdc: Vec::new(),
            report,
        };
        merge_zero_impedance(&mut case);
        Ok(case)
    }
}

/// Import a MATPOWER case file into a validated [`Grid`] (see [`super::to_grid`]);
/// `machines` defaults to [`MachineTable::stated_defaults`].
pub fn import(
    path: &Path,
    machines: Option<&MachineTable>,
    settings: &Settings,
) -> Result<Grid, ImportError> {
    let case = read(path)?.to_imported()?;
    let defaults = MachineTable::stated_defaults();
    to_grid(case, machines.unwrap_or(&defaults), settings)
}
