//! PSS/E DYR dynamic data: GENCLS, GENROU and GENSAL as the classical machine.
//!
//! In: the file's text and its name (for messages). Out: [`DyrData`]: per machine (bus,
//! id) its inertia H (s), damping D (pu), transient reactance X'd (pu) and armature
//! resistance Ra (pu), all on the machine's MBASE, plus the count of every other model
//! (exciters, governors, stabilisers...), which the classical model ignores.
//!
//! A record is `IBUS 'MODEL' ID con1 con2 ... /` and may span several lines. The constants
//! used (PSS/E manual, in the record's order after IBUS, 'MODEL', ID):
//! - GENCLS: H, D. X'd and Ra are the generator's ZSORCE (ZX, ZR) in the RAW file.
//! - GENROU: T'do, T''do, T'qo, T''qo, H, D, Xd, Xq, X'd, X'q, X''d, Xl, S(1.0), S(1.2).
//! - GENSAL: T'do, T''do, T''qo, H, D, Xd, Xq, X'd, X''d, Xl, S(1.0), S(1.2).
//!
//! GENROU and GENSAL have no armature resistance constant: Ra = 0.

use std::collections::BTreeMap;

use thiserror::Error;

use super::psse_raw::{parse_int, parse_real, tokenize};

/// A DYR file that cannot be read.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum DyrError {
    /// A field of a record is missing or unusable.
    #[error("{0}")]
    Field(Box<DyrFieldError>),
    /// The record's header (IBUS 'MODEL' ID) cannot be read, or the file ends inside it.
    #[error("{file}:{line}: record {index}: {reason}")]
    Structure {
        /// File name.
        file: String,
        /// Line.
        line: usize,
        /// Record index.
        index: usize,
        /// What is wrong.
        reason: String,
    },
    /// Two machine models for one generator.
    #[error(
        "{file}:{line}: record {index}: a second machine model {model} for bus {bus}, id {id:?} (the first is on line {first_line})"
    )]
    Duplicate {
        /// File.
        file: String,
        /// Line.
        line: usize,
        /// Record index.
        index: usize,
        /// Model.
        model: String,
        /// IBUS.
        bus: u32,
        /// ID.
        id: String,
        /// Line of the first model.
        first_line: usize,
    },
}

/// A field of a DYR record that is missing or unusable.
#[derive(Debug, Error, Clone, PartialEq)]
#[error(
    "{file}:{line}: record {index} ({model} at bus {bus}, id {id:?}): field {field} = {value:?}: {reason}"
)]
pub struct DyrFieldError {
    /// File name as given.
    pub file: String,
    /// Line where the record starts.
    pub line: usize,
    /// 1-based index of the record in the file.
    pub index: usize,
    /// Model name.
    pub model: String,
    /// IBUS.
    pub bus: u32,
    /// ID.
    pub id: String,
    /// Field name (PSS/E manual).
    pub field: &'static str,
    /// The value as written.
    pub value: String,
    /// Why it is rejected.
    pub reason: String,
}

/// Which model a machine's data came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MachineModel {
    /// GENCLS (X'd, Ra from ZSORCE).
    Gencls,
    /// GENROU.
    Genrou,
    /// GENSAL.
    Gensal,
}

impl MachineModel {
    /// The PSS/E name.
    pub fn name(self) -> &'static str {
        match self {
            MachineModel::Gencls => "GENCLS",
            MachineModel::Genrou => "GENROU",
            MachineModel::Gensal => "GENSAL",
        }
    }
}

/// A machine's classical data, on its MBASE.
#[derive(Clone, Debug, PartialEq)]
pub struct DyrMachine {
    /// IBUS.
    pub bus: u32,
    /// ID (trimmed).
    pub id: String,
    /// The model it came from.
    pub model: MachineModel,
    /// H, s on MBASE.
    pub h_s: f64,
    /// D, pu on MBASE.
    pub d_pu: f64,
    /// X'd, pu on MBASE (`None` for GENCLS: from ZSORCE).
    pub xd_prime_pu: Option<f64>,
    /// Ra, pu on MBASE (`None` for GENCLS: from ZSORCE; 0 for GENROU, GENSAL).
    pub ra_pu: Option<f64>,
    /// Line where the record starts.
    pub line: usize,
}

/// A whole DYR file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DyrData {
    /// Machines, in file order.
    pub machines: Vec<DyrMachine>,
    /// Records of other models, by model name: how many each (ignored by the classical model).
    pub ignored: BTreeMap<String, usize>,
}

/// Read a DYR file. `file` is used in messages only.
pub fn parse(text: &str, file: &str) -> Result<DyrData, DyrError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut out = DyrData::default();
    let mut first_line_of: BTreeMap<(u32, String), usize> = BTreeMap::new();
    let mut fields: Vec<String> = Vec::new();
    let mut start_line = 0;
    let mut index = 0;
    let mut last_line = 0;
    for (k, line) in text.lines().enumerate() {
        let ln = k + 1;
        last_line = ln;
        if line.trim_start().starts_with("@!") {
            continue;
        }
        let (toks, ended) = tokenize(line);
        if fields.is_empty() && toks.is_empty() && !ended {
            continue;
        }
        if fields.is_empty() {
            start_line = ln;
        }
        fields.extend(toks.into_iter().map(|t| t.text));
        if ended {
            index += 1;
            let rec = std::mem::take(&mut fields);
            if rec.is_empty() {
                continue;
            }
            record(&rec, file, start_line, index, &mut out, &mut first_line_of)?;
        }
    }
    if !fields.is_empty() {
        return Err(DyrError::Structure {
            file: file.to_string(),
            line: last_line,
            index: index + 1,
            reason: format!(
                "the file ends inside the record that starts on line {start_line} (no closing `/`)"
            ),
        });
    }
    Ok(out)
}

fn record(
    rec: &[String],
    file: &str,
    line: usize,
    index: usize,
    out: &mut DyrData,
    first_line_of: &mut BTreeMap<(u32, String), usize>,
) -> Result<(), DyrError> {
    let structure = |reason: String| DyrError::Structure {
        file: file.to_string(),
        line,
        index,
        reason,
    };
    let bus_text = rec.first().map(String::as_str).unwrap_or("");
    let model = rec
        .get(1)
        .map(|s| s.trim().to_uppercase())
        .unwrap_or_default();
    if model.is_empty() {
        return Err(structure("no model name after the bus number".into()));
    }
    let kind = match model.as_str() {
        "GENCLS" => MachineModel::Gencls,
        "GENROU" => MachineModel::Genrou,
        "GENSAL" => MachineModel::Gensal,
        _ => {
            *out.ignored.entry(model).or_insert(0) += 1;
            return Ok(());
        }
    };
    let bus = parse_int(bus_text)
        .filter(|&b| (1..=999_999).contains(&b))
        .and_then(|b| u32::try_from(b).ok())
        .ok_or_else(|| {
            structure(format!(
                "{model}: IBUS = {bus_text:?} is not a bus number 1..999999"
            ))
        })?;
    let id = rec.get(2).map(|s| s.trim().to_string()).unwrap_or_default();
    if id.is_empty() {
        return Err(structure(format!("{model} at bus {bus}: no machine ID")));
    }
    let field_err = |field: &'static str, value: &str, reason: &str| {
        DyrError::Field(Box::new(DyrFieldError {
            file: file.to_string(),
            line,
            index,
            model: model.clone(),
            bus,
            id: id.clone(),
            field,
            value: value.to_string(),
            reason: reason.to_string(),
        }))
    };
    // con(k), 0-based after the header.
    let con = |k: usize, field: &'static str| -> Result<f64, DyrError> {
        let t = rec.get(3 + k).map(String::as_str).unwrap_or("");
        if t.is_empty() {
            return Err(field_err(field, t, "missing"));
        }
        parse_real(t).ok_or_else(|| field_err(field, t, "not a finite number"))
    };
    let (h_s, d_pu, xd_prime_pu, ra_pu) = match kind {
        MachineModel::Gencls => (con(0, "H")?, con(1, "D")?, None, None),
        MachineModel::Genrou => (con(4, "H")?, con(5, "D")?, Some(con(8, "Xdp")?), Some(0.0)),
        MachineModel::Gensal => (con(3, "H")?, con(4, "D")?, Some(con(7, "Xdp")?), Some(0.0)),
    };
    if h_s < 0.0 {
        return Err(field_err("H", &h_s.to_string(), "must be >= 0 s"));
    }
    if let Some(x) = xd_prime_pu
        && x <= 0.0
    {
        return Err(field_err("Xdp", &x.to_string(), "must be > 0 pu"));
    }
    let key = (bus, id.clone());
    if let Some(&first_line) = first_line_of.get(&key) {
        return Err(DyrError::Duplicate {
            file: file.to_string(),
            line,
            index,
            model,
            bus,
            id,
            first_line,
        });
    }
    first_line_of.insert(key, line);
    out.machines.push(DyrMachine {
        bus,
        id,
        model: kind,
        h_s,
        d_pu,
        xd_prime_pu,
        ra_pu,
        line,
    });
    Ok(())
}
