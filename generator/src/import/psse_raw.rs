//! PSS/E RAW power-flow data, versions 33, 34 and 35: the text as typed records.
//!
//! In: the file's text and its name (for messages). Out: [`RawCase`], every record of the
//! sections the model uses, with the values as the file gives them (units of the file:
//! MW, MVAr, pu on the system or a winding base, kV, degrees). Turning them into a grid is
//! [`super::psse`]'s job. Sections the model has no use for (areas, zones, owners,
//! inter-area transfers, multi-terminal DC,
//! multi-section lines, FACTS, GNE, induction machines, substations, v35's system-wide
//! data) are skipped and counted in [`RawCase::skipped`].
//!
//! Every error names the file, the line, the section and the record's index in it
//! (1-based), the field (as the PSS/E manual names it) and the value.

use thiserror::Error;

/// A RAW file that cannot be read.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum RawError {
    /// A field is missing or has a value that cannot be used.
    #[error("{file}:{line}: {section} record {index}: field {field} = {value:?}: {reason}")]
    Field {
        /// File name as given.
        file: String,
        /// 1-based line number.
        line: usize,
        /// Section, e.g. `BUS DATA`.
        section: &'static str,
        /// 1-based index of the record in its section.
        index: usize,
        /// Field name as in the PSS/E manual, e.g. `IDE`.
        field: &'static str,
        /// The value as written (empty when missing).
        value: String,
        /// Why it is rejected.
        reason: String,
    },
    /// The file's structure is wrong (no case line, a section not terminated...).
    #[error("{file}:{line}: {reason}")]
    Structure {
        /// File name as given.
        file: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
}

/// One token of a RAW or DYR line.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Token {
    /// The text, without quotes.
    pub text: String,
    /// Whether it was quoted.
    pub quoted: bool,
}

/// Split a line into fields: separated by commas or blanks, `'…'`/`"…"` quoted strings
/// (which may contain commas, blanks and slashes), `,,` an empty (default) field, and
/// everything after an unquoted `/` a comment. Returns the fields and whether a `/` was met.
pub(crate) fn tokenize(line: &str) -> (Vec<Token>, bool) {
    let chars: Vec<char> = line.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    let n = chars.len();
    let is_blank = |c: char| c == ' ' || c == '\t' || c == '\r';
    loop {
        while i < n && chars.get(i).copied().is_some_and(is_blank) {
            i += 1;
        }
        let Some(&c) = chars.get(i) else {
            return (out, false);
        };
        if c == '/' {
            return (out, true);
        }
        if c == ',' {
            out.push(Token {
                text: String::new(),
                quoted: false,
            });
            i += 1;
            continue;
        }
        if c == '\'' || c == '"' {
            let start = i + 1;
            let mut j = start;
            while j < n && chars.get(j) != Some(&c) {
                j += 1;
            }
            let text: String = chars.get(start..j).unwrap_or(&[]).iter().collect();
            out.push(Token { text, quoted: true });
            i = (j + 1).min(n);
        } else {
            let start = i;
            while i < n {
                match chars.get(i) {
                    Some(&d) if d == ',' || d == '/' || is_blank(d) => break,
                    _ => i += 1,
                }
            }
            let text: String = chars.get(start..i).unwrap_or(&[]).iter().collect();
            out.push(Token {
                text,
                quoted: false,
            });
        }
        while i < n && chars.get(i).copied().is_some_and(is_blank) {
            i += 1;
        }
        if chars.get(i) == Some(&',') {
            i += 1;
        }
    }
}

/// The fields of one record (one or several lines), with where it came from.
pub(crate) struct Record<'a> {
    pub file: &'a str,
    pub line: usize,
    pub section: &'static str,
    pub index: usize,
    pub fields: Vec<Token>,
}

impl Record<'_> {
    pub(crate) fn err(
        &self,
        field: &'static str,
        value: &str,
        reason: impl Into<String>,
    ) -> RawError {
        RawError::Field {
            file: self.file.to_string(),
            line: self.line,
            section: self.section,
            index: self.index,
            field,
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    fn raw(&self, k: usize) -> Option<&str> {
        self.fields
            .get(k)
            .map(|t| t.text.as_str())
            .filter(|t| !t.trim().is_empty())
    }

    /// A required real field.
    pub fn real(&self, k: usize, field: &'static str) -> Result<f64, RawError> {
        match self.raw(k) {
            None => Err(self.err(field, "", "missing")),
            Some(t) => parse_real(t).ok_or_else(|| self.err(field, t, "not a finite number")),
        }
    }

    /// A real field with the manual's default when absent.
    pub fn real_or(&self, k: usize, field: &'static str, default: f64) -> Result<f64, RawError> {
        match self.raw(k) {
            None => Ok(default),
            Some(_) => self.real(k, field),
        }
    }

    /// A required integer field.
    pub fn int(&self, k: usize, field: &'static str) -> Result<i64, RawError> {
        match self.raw(k) {
            None => Err(self.err(field, "", "missing")),
            Some(t) => parse_int(t).ok_or_else(|| self.err(field, t, "not an integer")),
        }
    }

    /// An integer field with the manual's default when absent.
    pub fn int_or(&self, k: usize, field: &'static str, default: i64) -> Result<i64, RawError> {
        match self.raw(k) {
            None => Ok(default),
            Some(_) => self.int(k, field),
        }
    }

    /// A bus number (its sign, the metered end in some records, dropped); 0 when allowed.
    pub fn bus(&self, k: usize, field: &'static str, allow_zero: bool) -> Result<u32, RawError> {
        let v = if allow_zero {
            self.int_or(k, field, 0)?
        } else {
            self.int(k, field)?
        };
        let a = v.unsigned_abs();
        if (a == 0 && !allow_zero) || a > 999_999 {
            return Err(self.err(field, &v.to_string(), "a bus number must be 1..999999"));
        }
        u32::try_from(a).map_err(|_| self.err(field, &v.to_string(), "bus number out of range"))
    }

    /// A status field: 0 or 1 (any other value is rejected).
    pub fn status(&self, k: usize, field: &'static str) -> Result<bool, RawError> {
        match self.int_or(k, field, 1)? {
            0 => Ok(false),
            1 => Ok(true),
            v => Err(self.err(field, &v.to_string(), "a status must be 0 or 1")),
        }
    }

    /// A code field that must be one of `allowed`.
    pub fn code(
        &self,
        k: usize,
        field: &'static str,
        default: i64,
        allowed: &[i64],
    ) -> Result<i64, RawError> {
        let v = self.int_or(k, field, default)?;
        if allowed.contains(&v) {
            Ok(v)
        } else {
            Err(self.err(field, &v.to_string(), format!("must be one of {allowed:?}")))
        }
    }

    /// A string field (trimmed), default when absent.
    pub fn text(&self, k: usize, default: &str) -> String {
        self.fields
            .get(k)
            .map(|t| t.text.trim().to_string())
            .filter(|t| !t.is_empty())
            .unwrap_or_else(|| default.to_string())
    }
}

/// Parse a real as PSS/E writes it (Fortran `D` exponents included); finite only.
pub(crate) fn parse_real(t: &str) -> Option<f64> {
    let t = t.trim();
    let v = t
        .parse::<f64>()
        .ok()
        .or_else(|| t.replace(['D', 'd'], "E").parse::<f64>().ok())?;
    v.is_finite().then_some(v)
}

/// Parse an integer; a real with no fractional part (`1.0`) is accepted.
pub(crate) fn parse_int(t: &str) -> Option<i64> {
    let t = t.trim();
    t.parse::<i64>().ok().or_else(|| {
        let v = parse_real(t)?;
        (v.fract() == 0.0 && v.abs() < 1e15).then_some(v as i64)
    })
}

/// Case identification (the first data line).
#[derive(Clone, Debug, PartialEq)]
pub struct CaseId {
    /// IC: 0 for a base case (1 = add to a working case, accepted and reported).
    pub ic: i64,
    /// SBASE, MVA.
    pub sbase_mva: f64,
    /// REV: 33, 34 or 35.
    pub version: u32,
    /// BASFRQ, Hz (60 when absent).
    pub f_hz: f64,
    /// The two title lines.
    pub title: [String; 2],
}

/// BUS DATA.
#[derive(Clone, Debug, PartialEq)]
pub struct RawBus {
    /// I, bus number.
    pub id: u32,
    /// NAME.
    pub name: String,
    /// BASKV, kV (0 = unknown).
    pub base_kv: f64,
    /// IDE: 1 load, 2 generator, 3 swing, 4 isolated.
    pub ide: i64,
    /// VM, pu: stored power-flow voltage magnitude.
    pub vm_pu: f64,
    /// VA, degrees: stored power-flow voltage angle.
    pub va_deg: f64,
    /// 1-based line of the record.
    pub line: usize,
}

/// LOAD DATA.
#[derive(Clone, Debug, PartialEq)]
pub struct RawLoad {
    /// I.
    pub bus: u32,
    /// ID.
    pub id: String,
    /// STATUS.
    pub in_service: bool,
    /// PL, QL: constant power, MW, MVAr.
    pub pl_mw: f64,
    /// QL, MVAr.
    pub ql_mvar: f64,
    /// IP, IQ: constant current, MW, MVAr at 1 pu.
    pub ip_mw: f64,
    /// IQ, MVAr at 1 pu.
    pub iq_mvar: f64,
    /// YP, YQ: constant admittance, MW, MVAr at 1 pu (YQ > 0 inductive, a consumption).
    pub yp_mw: f64,
    /// YQ, MVAr at 1 pu.
    pub yq_mvar: f64,
    /// Line of the record.
    pub line: usize,
}

/// FIXED SHUNT DATA.
#[derive(Clone, Debug, PartialEq)]
pub struct RawFixedShunt {
    /// I.
    pub bus: u32,
    /// ID.
    pub id: String,
    /// STATUS.
    pub in_service: bool,
    /// GL, MW consumed at 1 pu.
    pub gl_mw: f64,
    /// BL, MVAr injected at 1 pu (capacitive > 0).
    pub bl_mvar: f64,
    /// Line of the record.
    pub line: usize,
}

/// GENERATOR DATA.
#[derive(Clone, Debug, PartialEq)]
pub struct RawGenerator {
    /// I.
    pub bus: u32,
    /// ID.
    pub id: String,
    /// PG, MW.
    pub pg_mw: f64,
    /// QG, MVAr.
    pub qg_mvar: f64,
    /// QT, MVAr: upper reactive limit.
    pub qt_mvar: f64,
    /// QB, MVAr: lower reactive limit.
    pub qb_mvar: f64,
    /// VS, pu: voltage set-point.
    pub vs_pu: f64,
    /// IREG: regulated bus (0 = own terminal).
    pub ireg: u32,
    /// MBASE, MVA.
    pub mbase_mva: f64,
    /// ZR, pu on MBASE (ZSORCE, used only for GENCLS machines).
    pub zr_pu: f64,
    /// ZX, pu on MBASE.
    pub zx_pu: f64,
    /// STAT.
    pub in_service: bool,
    /// Line of the record.
    pub line: usize,
}

/// NON-TRANSFORMER BRANCH DATA (and v34+ SYSTEM SWITCHING DEVICE DATA, with R = B = 0).
#[derive(Clone, Debug, PartialEq)]
pub struct RawBranch {
    /// I.
    pub from: u32,
    /// J.
    pub to: u32,
    /// CKT.
    pub ckt: String,
    /// R, pu on the system base.
    pub r_pu: f64,
    /// X, pu.
    pub x_pu: f64,
    /// B, pu: total charging.
    pub b_pu: f64,
    /// GI, BI: line shunt at the I end, pu.
    pub gi_pu: f64,
    /// BI, pu.
    pub bi_pu: f64,
    /// GJ, pu.
    pub gj_pu: f64,
    /// BJ, pu.
    pub bj_pu: f64,
    /// ST.
    pub in_service: bool,
    /// True for a system switching device (v34+).
    pub switching_device: bool,
    /// Line of the record.
    pub line: usize,
}

/// One winding of a transformer (its line of the record).
#[derive(Clone, Debug, PartialEq)]
pub struct RawWinding {
    /// WINDVk: ratio or voltage, per CW.
    pub windv: f64,
    /// NOMVk, kV (0 = the bus base).
    pub nomv_kv: f64,
    /// ANGk, degrees (0 for winding 2 of a two-winding transformer).
    pub ang_deg: f64,
    /// CODk: control mode (±3: phase shift; 0 for winding 2 of two windings).
    pub cod: i64,
    /// TABk: impedance correction table number (0: none).
    pub tab: u32,
}

/// TRANSFORMER DATA: two windings (K = 0) or three.
#[derive(Clone, Debug, PartialEq)]
pub struct RawTransformer {
    /// I, J, K (K = 0 for two windings).
    pub buses: [u32; 3],
    /// CKT.
    pub ckt: String,
    /// CW: 1 ratio in pu of bus base kV, 2 winding kV, 3 pu of NOMV.
    pub cw: i64,
    /// CZ: 1 pu on system base, 2 pu on winding base, 3 load loss W and |Z| pu.
    pub cz: i64,
    /// CM: 1 G, B pu on system base; 2 no-load loss W and exciting current pu.
    pub cm: i64,
    /// MAG1.
    pub mag1: f64,
    /// MAG2.
    pub mag2: f64,
    /// STAT: 0 off, 1 on; for three windings 2/3/4 = only winding 2/3/1 off.
    pub stat: i64,
    /// R1-2, X1-2, SBASE1-2, R2-3, X2-3, SBASE2-3, R3-1, X3-1, SBASE3-1 (R, X per CZ; MVA).
    pub z: [(f64, f64, f64); 3],
    /// VMSTAR, pu, ANSTAR, degrees: the star point's stored voltage (three windings).
    pub star_v: (f64, f64),
    /// The windings (two or three).
    pub windings: Vec<RawWinding>,
    /// Line of the record's first line.
    pub line: usize,
}

/// SWITCHED SHUNT DATA (only what the present setting needs).
#[derive(Clone, Debug, PartialEq)]
pub struct RawSwitchedShunt {
    /// I.
    pub bus: u32,
    /// MODSW: 0 fixed, 1 discrete, 2 continuous, ...
    pub modsw: i64,
    /// STAT.
    pub in_service: bool,
    /// BINIT, MVAr at 1 pu.
    pub binit_mvar: f64,
    /// Line of the record.
    pub line: usize,
}

/// One converter of a VSC DC line.
#[derive(Clone, Debug, PartialEq)]
pub struct RawVscConverter {
    /// IBUS.
    pub bus: u32,
    /// TYPE: 0 out of service, 1 DC voltage control, 2 MW control.
    pub kind: i64,
    /// MODE: 1 AC voltage control, 2 fixed power factor.
    pub mode: i64,
    /// DCSET: kV (TYPE 1) or MW (TYPE 2, > 0 into the converter from AC).
    pub dcset: f64,
    /// ACSET: pu voltage (MODE 1) or power factor (MODE 2).
    pub acset: f64,
    /// SMAX, MVA (0 = none).
    pub smax_mva: f64,
    /// IMAX, A (0 = none).
    pub imax_a: f64,
    /// MAXQ, MINQ, MVAr.
    pub q_limits_mvar: (f64, f64),
}

/// VOLTAGE SOURCE CONVERTER DATA: one DC line, two converters.
#[derive(Clone, Debug, PartialEq)]
pub struct RawVscLine {
    /// NAME.
    pub name: String,
    /// MDC: 0 out of service, 1 in service.
    pub mdc: i64,
    /// RDC, Ω.
    pub rdc_ohm: f64,
    /// The two converters.
    pub converters: [RawVscConverter; 2],
    /// Line of the record's first line.
    pub line: usize,
}

/// A section that was skipped, with its number of data lines.
#[derive(Clone, Debug, PartialEq)]
pub struct SkippedSection {
    /// Section name.
    pub section: &'static str,
    /// Data lines in it (not records: some records span several lines).
    pub lines: usize,
}

/// A whole RAW file.
#[derive(Clone, Debug, PartialEq)]
pub struct RawCase {
    /// Case identification.
    pub case: CaseId,
    /// Buses.
    pub buses: Vec<RawBus>,
    /// Loads.
    pub loads: Vec<RawLoad>,
    /// Fixed shunts.
    pub fixed_shunts: Vec<RawFixedShunt>,
    /// Generators.
    pub generators: Vec<RawGenerator>,
    /// Non-transformer branches and (v34+) system switching devices.
    pub branches: Vec<RawBranch>,
    /// Transformers.
    pub transformers: Vec<RawTransformer>,
    /// Switched shunts.
    pub switched_shunts: Vec<RawSwitchedShunt>,
    /// VSC DC lines.
    pub vsc_lines: Vec<RawVscLine>,
    /// Two-terminal (LCC) DC lines.
    pub two_terminal_dc: Vec<super::psse_lcc::RawTwoTerminalDc>,
    /// Impedance correction tables.
    pub impedance_tables: Vec<super::psse_impedance::RawImpedanceTable>,
    /// Non-empty sections skipped.
    pub skipped: Vec<SkippedSection>,
    /// Whether the file ended with `Q` (a file may also end after the switched shunts).
    pub ended_with_q: bool,
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Section {
    SystemWide,
    Bus,
    Load,
    FixedShunt,
    Generator,
    Branch,
    SwitchingDevice,
    Transformer,
    Area,
    TwoTerminalDc,
    Vsc,
    ImpedanceCorrection,
    MultiTerminalDc,
    MultiSectionLine,
    Zone,
    InterArea,
    Owner,
    Facts,
    SwitchedShunt,
    Gne,
    InductionMachine,
    Substation,
}

impl Section {
    fn name(self) -> &'static str {
        match self {
            Section::SystemWide => "SYSTEM-WIDE DATA",
            Section::Bus => "BUS DATA",
            Section::Load => "LOAD DATA",
            Section::FixedShunt => "FIXED SHUNT DATA",
            Section::Generator => "GENERATOR DATA",
            Section::Branch => "BRANCH DATA",
            Section::SwitchingDevice => "SYSTEM SWITCHING DEVICE DATA",
            Section::Transformer => "TRANSFORMER DATA",
            Section::Area => "AREA DATA",
            Section::TwoTerminalDc => "TWO-TERMINAL DC DATA",
            Section::Vsc => "VOLTAGE SOURCE CONVERTER DATA",
            Section::ImpedanceCorrection => "IMPEDANCE CORRECTION DATA",
            Section::MultiTerminalDc => "MULTI-TERMINAL DC DATA",
            Section::MultiSectionLine => "MULTI-SECTION LINE DATA",
            Section::Zone => "ZONE DATA",
            Section::InterArea => "INTER-AREA TRANSFER DATA",
            Section::Owner => "OWNER DATA",
            Section::Facts => "FACTS DEVICE DATA",
            Section::SwitchedShunt => "SWITCHED SHUNT DATA",
            Section::Gne => "GNE DATA",
            Section::InductionMachine => "INDUCTION MACHINE DATA",
            Section::Substation => "SUBSTATION DATA",
        }
    }

    /// The sections in file order for a version.
    fn order(version: u32) -> Vec<Section> {
        use Section::*;
        let mut v = Vec::new();
        if version >= 35 {
            v.push(SystemWide);
        }
        v.extend([Bus, Load, FixedShunt, Generator, Branch]);
        if version >= 34 {
            v.push(SwitchingDevice);
        }
        v.extend([
            Transformer,
            Area,
            TwoTerminalDc,
            Vsc,
            ImpedanceCorrection,
            MultiTerminalDc,
            MultiSectionLine,
            Zone,
            InterArea,
            Owner,
            Facts,
            SwitchedShunt,
            Gne,
            InductionMachine,
        ]);
        if version >= 34 {
            v.push(Substation);
        }
        v
    }
}

/// The lines of the file, without `@!` comment lines, with 1-based numbers.
struct Lines<'a> {
    lines: Vec<(usize, &'a str)>,
    pos: usize,
}

impl<'a> Lines<'a> {
    fn new(text: &'a str) -> Self {
        let lines = text
            .lines()
            .enumerate()
            .map(|(k, l)| (k + 1, l))
            .filter(|(_, l)| !l.trim_start().starts_with("@!"))
            .collect();
        Lines { lines, pos: 0 }
    }
    fn next(&mut self) -> Option<(usize, &'a str)> {
        let l = self.lines.get(self.pos).copied();
        if l.is_some() {
            self.pos += 1;
        }
        l
    }
    fn last_line(&self) -> usize {
        self.lines.last().map(|l| l.0).unwrap_or(0)
    }
}

/// `0` alone (a section terminator) or `Q` (end of data).
fn terminator(line: &str) -> Option<bool> {
    let (toks, _) = tokenize(line);
    match toks.first().map(|t| (t.text.as_str(), t.quoted)) {
        Some(("0", false)) if toks.len() == 1 => Some(false),
        Some(("Q", false)) | Some(("q", false)) if toks.len() == 1 => Some(true),
        _ => None,
    }
}

/// Read a RAW file. `file` is used in messages only.
pub fn parse(text: &str, file: &str) -> Result<RawCase, RawError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = Lines::new(text);
    let structure = |line: usize, reason: String| RawError::Structure {
        file: file.to_string(),
        line,
        reason,
    };
    let Some((l0, first)) = lines.next() else {
        return Err(structure(0, "the file is empty".into()));
    };
    let rec = Record {
        file,
        line: l0,
        section: "CASE IDENTIFICATION",
        index: 1,
        fields: tokenize(first).0,
    };
    let ic = rec.int_or(0, "IC", 0)?;
    let sbase_mva = rec.real(1, "SBASE")?;
    if sbase_mva <= 0.0 {
        return Err(rec.err("SBASE", &sbase_mva.to_string(), "must be > 0 MVA"));
    }
    let rev = rec.int_or(2, "REV", 33)?;
    let version = match rev {
        33..=35 => rev as u32,
        _ => {
            return Err(rec.err(
                "REV",
                &rev.to_string(),
                "unsupported PSS/E RAW version: 33, 34 and 35 are read",
            ));
        }
    };
    let f_hz = rec.real_or(5, "BASFRQ", 60.0)?;
    let f_hz = if f_hz == 0.0 { 60.0 } else { f_hz };
    if f_hz <= 0.0 {
        return Err(rec.err("BASFRQ", &f_hz.to_string(), "must be > 0 Hz"));
    }
    let mut title = [String::new(), String::new()];
    for t in &mut title {
        match lines.next() {
            Some((_, l)) => *t = l.trim().to_string(),
            None => {
                return Err(structure(
                    lines.last_line(),
                    "the file ends inside the two title lines".into(),
                ));
            }
        }
    }
    let mut case = RawCase {
        case: CaseId {
            ic,
            sbase_mva,
            version,
            f_hz,
            title,
        },
        buses: Vec::new(),
        loads: Vec::new(),
        fixed_shunts: Vec::new(),
        generators: Vec::new(),
        branches: Vec::new(),
        transformers: Vec::new(),
        switched_shunts: Vec::new(),
        vsc_lines: Vec::new(),
        two_terminal_dc: Vec::new(),
        impedance_tables: Vec::new(),
        skipped: Vec::new(),
        ended_with_q: false,
    };
    for section in Section::order(version) {
        let mut index = 0;
        let mut data_lines = 0;
        loop {
            let Some((ln, line)) = lines.next() else {
                // A file may stop after the switched shunts (the last section the model uses).
                let done = matches!(
                    section,
                    Section::Gne | Section::InductionMachine | Section::Substation
                );
                if done {
                    return Ok(case);
                }
                return Err(structure(
                    lines.last_line(),
                    format!(
                        "the file ends inside {} (no `0 /` terminator, no `Q`)",
                        section.name()
                    ),
                ));
            };
            match terminator(line) {
                Some(true) => {
                    case.ended_with_q = true;
                    if data_lines > 0 {
                        case.skipped.push(SkippedSection {
                            section: section.name(),
                            lines: data_lines,
                        });
                    }
                    return Ok(case);
                }
                Some(false) => break,
                None => {}
            }
            index += 1;
            // A further line of the record; the file must not end before it.
            let next_line = |lines: &mut Lines| -> Result<Record, RawError> {
                let Some((l2, text2)) = lines.next() else {
                    return Err(structure(
                        lines.last_line(),
                        format!(
                            "the file ends inside {} record {index} (started on line {ln})",
                            section.name()
                        ),
                    ));
                };
                Ok(Record {
                    file,
                    line: l2,
                    section: section.name(),
                    index,
                    fields: tokenize(text2).0,
                })
            };
            // The record's lines (several for transformers and DC lines), one `Record` each.
            let lines_of = |lines: &mut Lines, extra: usize| -> Result<Vec<Record>, RawError> {
                let mut out = vec![Record {
                    file,
                    line: ln,
                    section: section.name(),
                    index,
                    fields: tokenize(line).0,
                }];
                for _ in 0..extra {
                    out.push(next_line(lines)?);
                }
                Ok(out)
            };
            let one = Record {
                file,
                line: ln,
                section: section.name(),
                index,
                fields: tokenize(line).0,
            };
            match section {
                Section::Bus => case.buses.push(bus(&one)?),
                Section::Load => case.loads.push(load(&one)?),
                Section::FixedShunt => case.fixed_shunts.push(fixed_shunt(&one)?),
                Section::Generator => case.generators.push(generator(&one, version)?),
                Section::Branch => case.branches.push(branch(&one, version)?),
                Section::SwitchingDevice => case.branches.push(switching_device(&one)?),
                Section::Transformer => {
                    let k = one.bus(2, "K", true)?;
                    let recs = lines_of(&mut lines, if k == 0 { 3 } else { 4 })?;
                    case.transformers.push(transformer(&recs, version)?);
                }
                Section::Vsc => {
                    let recs = lines_of(&mut lines, 2)?;
                    case.vsc_lines.push(vsc(&recs)?);
                }
                Section::ImpedanceCorrection => {
                    // v34+: points (T, Re F, Im F) over as many lines as it takes, ended
                    // by a point with F = 0; v33: one line of (T, F) pairs.
                    let mut recs = vec![one];
                    while version >= 34
                        && !super::psse_impedance::v35_table_ends(&recs, recs.len() == 1)
                    {
                        recs.push(next_line(&mut lines)?);
                    }
                    case.impedance_tables
                        .push(super::psse_impedance::table(&recs, version)?);
                }
                Section::TwoTerminalDc => {
                    let recs = lines_of(&mut lines, 2)?;
                    case.two_terminal_dc
                        .push(super::psse_lcc::two_terminal_dc(&recs, version)?);
                }
                Section::SwitchedShunt => case.switched_shunts.push(switched_shunt(&one, version)?),
                _ => data_lines += 1,
            }
        }
        if data_lines > 0 {
            case.skipped.push(SkippedSection {
                section: section.name(),
                lines: data_lines,
            });
        }
    }
    // After the last section: a `Q` (or nothing) must follow.
    match lines.next() {
        None => Ok(case),
        Some((_, l)) if terminator(l) == Some(true) => {
            case.ended_with_q = true;
            Ok(case)
        }
        Some((ln, l)) => Err(structure(
            ln,
            format!("expected `Q` after the last section, found {:?}", l.trim()),
        )),
    }
}

fn bus(r: &Record) -> Result<RawBus, RawError> {
    let ide = r.code(3, "IDE", 1, &[1, 2, 3, 4])?;
    let base_kv = r.real_or(2, "BASKV", 0.0)?;
    if base_kv < 0.0 {
        return Err(r.err("BASKV", &base_kv.to_string(), "must be >= 0 kV"));
    }
    let vm_pu = r.real_or(7, "VM", 1.0)?;
    if vm_pu <= 0.0 {
        return Err(r.err("VM", &vm_pu.to_string(), "must be > 0 pu"));
    }
    Ok(RawBus {
        id: r.bus(0, "I", false)?,
        name: r.text(1, ""),
        base_kv,
        ide,
        vm_pu,
        va_deg: r.real_or(8, "VA", 0.0)?,
        line: r.line,
    })
}

fn load(r: &Record) -> Result<RawLoad, RawError> {
    Ok(RawLoad {
        bus: r.bus(0, "I", false)?,
        id: r.text(1, "1"),
        in_service: r.status(2, "STATUS")?,
        pl_mw: r.real_or(5, "PL", 0.0)?,
        ql_mvar: r.real_or(6, "QL", 0.0)?,
        ip_mw: r.real_or(7, "IP", 0.0)?,
        iq_mvar: r.real_or(8, "IQ", 0.0)?,
        yp_mw: r.real_or(9, "YP", 0.0)?,
        yq_mvar: r.real_or(10, "YQ", 0.0)?,
        line: r.line,
    })
}

fn fixed_shunt(r: &Record) -> Result<RawFixedShunt, RawError> {
    Ok(RawFixedShunt {
        bus: r.bus(0, "I", false)?,
        id: r.text(1, "1"),
        in_service: r.status(2, "STATUS")?,
        gl_mw: r.real_or(3, "GL", 0.0)?,
        bl_mvar: r.real_or(4, "BL", 0.0)?,
        line: r.line,
    })
}

fn generator(r: &Record, version: u32) -> Result<RawGenerator, RawError> {
    // v34+ insert NREG after IREG.
    let o = usize::from(version >= 34);
    let mbase_mva = r.real_or(8 + o, "MBASE", 100.0)?;
    if mbase_mva <= 0.0 {
        return Err(r.err("MBASE", &mbase_mva.to_string(), "must be > 0 MVA"));
    }
    let vs_pu = r.real_or(6, "VS", 1.0)?;
    if vs_pu <= 0.0 {
        return Err(r.err("VS", &vs_pu.to_string(), "must be > 0 pu"));
    }
    Ok(RawGenerator {
        bus: r.bus(0, "I", false)?,
        id: r.text(1, "1"),
        pg_mw: r.real_or(2, "PG", 0.0)?,
        qg_mvar: r.real_or(3, "QG", 0.0)?,
        qt_mvar: r.real_or(4, "QT", 9999.0)?,
        qb_mvar: r.real_or(5, "QB", -9999.0)?,
        vs_pu,
        ireg: r.bus(7, "IREG", true)?,
        mbase_mva,
        zr_pu: r.real_or(9 + o, "ZR", 0.0)?,
        zx_pu: r.real_or(10 + o, "ZX", 1.0)?,
        in_service: r.status(14 + o, "STAT")?,
        line: r.line,
    })
}

fn branch(r: &Record, version: u32) -> Result<RawBranch, RawError> {
    // v33: I,J,CKT,R,X,B,RATEA,RATEB,RATEC,GI,BI,GJ,BJ,ST
    // v34+: I,J,CKT,R,X,B,NAME,RATE1..RATE12,GI,BI,GJ,BJ,STAT
    let g = if version >= 34 { 19 } else { 9 };
    Ok(RawBranch {
        from: r.bus(0, "I", false)?,
        to: r.bus(1, "J", false)?,
        ckt: r.text(2, "1"),
        r_pu: r.real(3, "R")?,
        x_pu: r.real(4, "X")?,
        b_pu: r.real_or(5, "B", 0.0)?,
        gi_pu: r.real_or(g, "GI", 0.0)?,
        bi_pu: r.real_or(g + 1, "BI", 0.0)?,
        gj_pu: r.real_or(g + 2, "GJ", 0.0)?,
        bj_pu: r.real_or(g + 3, "BJ", 0.0)?,
        in_service: r.status(g + 4, "ST")?,
        switching_device: false,
        line: r.line,
    })
}

fn switching_device(r: &Record) -> Result<RawBranch, RawError> {
    // I,J,CKT,X,RATE1..RATE12,STAT,NSTAT,MET,STYPE,NAME
    Ok(RawBranch {
        from: r.bus(0, "I", false)?,
        to: r.bus(1, "J", false)?,
        ckt: r.text(2, "1"),
        r_pu: 0.0,
        x_pu: r.real_or(3, "X", 0.0001)?,
        b_pu: 0.0,
        gi_pu: 0.0,
        bi_pu: 0.0,
        gj_pu: 0.0,
        bj_pu: 0.0,
        in_service: r.status(16, "STAT")?,
        switching_device: true,
        line: r.line,
    })
}

fn transformer(recs: &[Record], version: u32) -> Result<RawTransformer, RawError> {
    // Line 1: I,J,K,CKT,CW,CZ,CM,MAG1,MAG2,NMETR,NAME,STAT,O1,F1..O4,F4,VECGRP[,ZCOD]
    // Line 2: R1-2,X1-2,SBASE1-2[,R2-3,X2-3,SBASE2-3,R3-1,X3-1,SBASE3-1,VMSTAR,ANSTAR]
    // Line 3 (and 4, 5 for three windings): WINDVk,NOMVk,ANGk,...; two windings: WINDV2,NOMV2.
    let [r, z, w @ ..] = recs else {
        return Err(RawError::Structure {
            file: String::new(),
            line: 0,
            reason: "transformer record without its lines".into(),
        });
    };
    let buses = [
        r.bus(0, "I", false)?,
        r.bus(1, "J", false)?,
        r.bus(2, "K", true)?,
    ];
    let three = buses[2] != 0;
    let stat_allowed: &[i64] = if three { &[0, 1, 2, 3, 4] } else { &[0, 1] };
    let stat = r.code(11, "STAT", 1, stat_allowed)?;
    let cz = r.code(5, "CZ", 1, &[1, 2, 3])?;
    let sbase_default = 100.0;
    let pair = |k: usize, names: [&'static str; 3]| -> Result<(f64, f64, f64), RawError> {
        let rr = z.real_or(3 * k, names[0], 0.0)?;
        let xx = z.real(3 * k + 1, names[1])?;
        let sb = z.real_or(3 * k + 2, names[2], sbase_default)?;
        if cz != 1 && sb <= 0.0 {
            return Err(z.err(names[2], &sb.to_string(), "must be > 0 MVA"));
        }
        Ok((rr, xx, sb))
    };
    let mut zs = [(0.0, 0.0, sbase_default); 3];
    zs[0] = pair(0, ["R1-2", "X1-2", "SBASE1-2"])?;
    let mut star_v = (1.0, 0.0);
    if three {
        zs[1] = pair(1, ["R2-3", "X2-3", "SBASE2-3"])?;
        zs[2] = pair(2, ["R3-1", "X3-1", "SBASE3-1"])?;
        star_v = (z.real_or(9, "VMSTAR", 1.0)?, z.real_or(10, "ANSTAR", 0.0)?);
    }
    const NAMES: [[&str; 5]; 3] = [
        ["WINDV1", "NOMV1", "ANG1", "TAB1", "COD1"],
        ["WINDV2", "NOMV2", "ANG2", "TAB2", "COD2"],
        ["WINDV3", "NOMV3", "ANG3", "TAB3", "COD3"],
    ];
    let mut windings = Vec::with_capacity(w.len());
    for (k, (rec, names)) in w.iter().zip(NAMES.iter()).enumerate() {
        let windv = rec.real_or(0, names[0], 1.0)?;
        if windv <= 0.0 {
            return Err(rec.err(names[0], &windv.to_string(), "must be > 0"));
        }
        let nomv_kv = rec.real_or(1, names[1], 0.0)?;
        if nomv_kv < 0.0 {
            return Err(rec.err(names[1], &nomv_kv.to_string(), "must be >= 0 kV"));
        }
        // A two-winding transformer's winding 2 has no angle.
        let ang_deg = if three || k == 0 {
            rec.real_or(2, names[2], 0.0)?
        } else {
            0.0
        };
        // COD and TAB (not on winding 2 of two windings): v33 after three ratings, v34+
        // after twelve ratings and CONT, NOD, RMA, RMI, VMA, VMI, NTP.
        let (cod, tab) = if three || k == 0 {
            let (c, t) = if version >= 34 { (15, 23) } else { (6, 13) };
            let tab = rec.int_or(t, names[3], 0)?;
            let tab = u32::try_from(tab)
                .map_err(|_| rec.err(names[3], &tab.to_string(), "must be >= 0"))?;
            (rec.int_or(c, names[4], 0)?, tab)
        } else {
            (0, 0)
        };
        windings.push(RawWinding {
            windv,
            nomv_kv,
            ang_deg,
            cod,
            tab,
        });
    }
    Ok(RawTransformer {
        buses,
        ckt: r.text(3, "1"),
        cw: r.code(4, "CW", 1, &[1, 2, 3])?,
        cz,
        cm: r.code(6, "CM", 1, &[1, 2])?,
        mag1: r.real_or(7, "MAG1", 0.0)?,
        mag2: r.real_or(8, "MAG2", 0.0)?,
        stat,
        z: zs,
        star_v,
        windings,
        line: r.line,
    })
}

fn switched_shunt(r: &Record, version: u32) -> Result<RawSwitchedShunt, RawError> {
    // v33: I,MODSW,ADJM,STAT,VSWHI,VSWLO,SWREM,RMPCT,RMIDNT,BINIT,N1,B1...
    // v34: I,MODSW,ADJM,STAT,VSWHI,VSWLO,SWREG,NREG,RMPCT,RMIDNT,BINIT,N1,B1...
    // v35: I,ID,MODSW,ADJM,STAT,VSWHI,VSWLO,SWREG,NREG,RMPCT,RMIDNT,BINIT,S1,N1,B1...
    let (m, b) = match version {
        33 => (1, 9),
        34 => (1, 10),
        _ => (2, 11),
    };
    Ok(RawSwitchedShunt {
        bus: r.bus(0, "I", false)?,
        modsw: r.code(m, "MODSW", 1, &[0, 1, 2, 3, 4, 5, 6])?,
        in_service: r.status(m + 2, "STAT")?,
        binit_mvar: r.real_or(b, "BINIT", 0.0)?,
        line: r.line,
    })
}

fn vsc(recs: &[Record]) -> Result<RawVscLine, RawError> {
    // Line 1: 'NAME',MDC,RDC,O1,F1,...
    // Lines 2, 3: IBUS,TYPE,MODE,DCSET,ACSET,ALOSS,BLOSS,MINLOSS,SMAX,IMAX,PWF,MAXQ,MINQ,...
    let [r, c1, c2] = recs else {
        return Err(RawError::Structure {
            file: String::new(),
            line: 0,
            reason: "VSC record without its three lines".into(),
        });
    };
    let conv = |c: &Record| -> Result<RawVscConverter, RawError> {
        Ok(RawVscConverter {
            bus: c.bus(0, "IBUS", false)?,
            kind: c.code(1, "TYPE", 1, &[0, 1, 2])?,
            mode: c.code(2, "MODE", 1, &[1, 2])?,
            dcset: c.real_or(3, "DCSET", 0.0)?,
            acset: c.real_or(4, "ACSET", 1.0)?,
            smax_mva: c.real_or(8, "SMAX", 0.0)?,
            imax_a: c.real_or(9, "IMAX", 0.0)?,
            q_limits_mvar: (
                c.real_or(11, "MAXQ", 9999.0)?,
                c.real_or(12, "MINQ", -9999.0)?,
            ),
        })
    };
    let rdc_ohm = r.real(2, "RDC")?;
    if rdc_ohm < 0.0 {
        return Err(r.err("RDC", &rdc_ohm.to_string(), "must be >= 0 ohm"));
    }
    Ok(RawVscLine {
        name: r.text(0, ""),
        mdc: r.code(1, "MDC", 1, &[0, 1])?,
        rdc_ohm,
        converters: [conv(c1)?, conv(c2)?],
        line: r.line,
    })
}

#[cfg(test)]
mod tests {
    use super::tokenize;

    fn texts(line: &str) -> Vec<String> {
        tokenize(line).0.into_iter().map(|t| t.text).collect()
    }

    #[test]
    fn quoted_names_keep_commas_blanks_and_slashes() {
        assert_eq!(
            texts("  101,'A, B / C ',138.0 / comment, 'x'"),
            ["101", "A, B / C ", "138.0"]
        );
        assert_eq!(texts("\"TWO, TERM\",1, 7.85"), ["TWO, TERM", "1", "7.85"]);
    }

    #[test]
    fn blanks_and_commas_separate_and_double_commas_are_empty_fields() {
        assert_eq!(texts("1 2   3"), ["1", "2", "3"]);
        assert_eq!(texts("1,,3"), ["1", "", "3"]);
        assert_eq!(texts("1 , 2 ,3,"), ["1", "2", "3"]);
        assert!(tokenize("0 / END OF BUS DATA").1);
        assert_eq!(texts("0 / END OF BUS DATA"), ["0"]);
    }
}
