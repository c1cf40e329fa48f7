//! Fuzz harnesses of hvdc-mpc: one function per cargo-fuzz target.
//!
//! Each function takes the fuzzer's raw bytes, runs the code under test, and panics when a
//! property fails (a panic inside the code under test is a failure too). The same file is
//! compiled by the cargo-fuzz crate (`fuzz/`, nightly, outside the workspace) and by the
//! corpus replay of the normal test suite (`tests/tests/fuzz_corpus_replay.rs`, stable,
//! through `#[path]`), so the replay asserts exactly what the targets assert.
//!
//! | target | function | input |
//! |---|---|---|
//! | `grid_parse` | [`grid_parse`] | any bytes, read as (lossy) UTF-8 grid.json text |
//! | `grid_numbers` | [`grid_numbers`] | edits of the numeric fields of a shipped grid ([`Edits`]) |
//! | `pipeline` | [`pipeline`] | grid.json text (`{…`) or edits of a small shipped grid |
//! | `step` | [`step`] | a sequence of controller calls ([`step`] documents the layout) |

#![allow(missing_docs)]

use generated::mpc::{SampleStatus, Status};
use generated::{controller_f32, controller_f64};
use generator::grid::{Grid, Scalar};
use generator::pipeline;
use serde_json::Value;

/// The shipped grid.
pub const SHIPPED_GRID: &str = include_str!("../../grid.json");
/// The documented two-machine example.
pub const TWO_MACHINE: &str = include_str!("../../docs/examples/two_machine.json");

/// Largest pipeline input (bytes of grid text) the `pipeline` target designs.
pub const PIPELINE_MAX_TEXT_BYTES: usize = 16_384;
/// Largest horizon the `pipeline` target designs (small grids, quick designs).
pub const PIPELINE_MAX_HORIZON: u64 = 6;
/// Largest `solver.region_samples` the `pipeline` target designs (it must be given).
pub const PIPELINE_MAX_REGION_SAMPLES: u64 = 50;
/// `solver.certificate_samples` the `pipeline` target designs with when the input leaves
/// it at its default (`null`: up to 100,000 host solves of the iteration cap's certificate,
/// seconds per design); larger given values are skipped.
pub const PIPELINE_CERTIFICATE_SAMPLES: u64 = 200;
/// Largest number of elements of any array (buses, lines, …) in a `pipeline` input.
pub const PIPELINE_MAX_ELEMENTS: usize = 16;
/// Largest count fields (facets, sub-samples, delays, …) of a `pipeline` input.
pub const PIPELINE_MAX_COUNT: u64 = 16;
/// Magnitude range of every non-zero number in a `pipeline` input: every finite number
/// (the generator's range checks of issue 14 reject what is out of range, so the target no
/// longer needs to skip huge or tiny values; it was [1e-6, 1e4] before those checks).
pub const PIPELINE_NUMBER_RANGE: (f64, f64) = (f64::MIN_POSITIVE, f64::MAX);
/// Most controller calls of one `step` input.
pub const STEP_MAX_CALLS: usize = 512;

/// A cursor over the fuzzer's bytes; reads past the end give zeros.
pub struct Bytes<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Bytes<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Bytes { data, pos: 0 }
    }
    pub fn is_empty(&self) -> bool {
        self.pos >= self.data.len()
    }
    pub fn u8(&mut self) -> u8 {
        let b = self.data.get(self.pos).copied().unwrap_or(0);
        self.pos = self.pos.saturating_add(1);
        b
    }
    pub fn u16(&mut self) -> u16 {
        u16::from_le_bytes([self.u8(), self.u8()])
    }
    pub fn u64(&mut self) -> u64 {
        let mut b = [0u8; 8];
        for v in b.iter_mut() {
            *v = self.u8();
        }
        u64::from_le_bytes(b)
    }
}

/// Numbers that break naive code: non-finite, signed zero, subnormal, extremes, and
/// values near the documented limits.
pub const SPECIAL_F64: [f64; 32] = [
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    0.0,
    -0.0,
    f64::MIN_POSITIVE,
    -f64::MIN_POSITIVE,
    5e-324,
    -5e-324,
    f64::MAX,
    f64::MIN,
    f64::EPSILON,
    1e-300,
    1e300,
    1e-12,
    1e-6,
    1e-3,
    0.5,
    1.0,
    -1.0,
    2.0,
    std::f64::consts::PI,
    -std::f64::consts::PI,
    10.0,
    100.0,
    1e4,
    1e6,
    1e9,
    4294967296.0,
    4294967295.0,
    18446744073709551615.0,
    -1e6,
];

/// Multipliers applied to an existing value.
const FACTORS: [f64; 16] = [
    0.0, -1.0, 0.5, 2.0, 10.0, 0.1, 1e3, 1e-3, 1e6, 1e-6, 1.01, 0.99, -0.5, 100.0, 0.01, 3.0,
];

/// Paths (JSON pointers) of every number and null in `v`, in document order.
pub fn numeric_leaves(v: &Value) -> Vec<String> {
    fn walk(v: &Value, path: String, out: &mut Vec<String>) {
        match v {
            Value::Number(_) | Value::Null => out.push(path),
            Value::Array(a) => {
                for (k, x) in a.iter().enumerate() {
                    walk(x, format!("{path}/{k}"), out);
                }
            }
            Value::Object(m) => {
                for (k, x) in m.iter() {
                    walk(x, format!("{path}/{k}"), out);
                }
            }
            Value::Bool(_) | Value::String(_) => {}
        }
    }
    let mut out = Vec::new();
    walk(v, String::new(), &mut out);
    out
}

fn number(x: f64) -> Value {
    // JSON has no NaN or infinity: serde_json writes them as null.
    serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number)
}

/// Apply the edits encoded in `bytes` to the numeric leaves of `base`.
///
/// Layout, repeated until the bytes run out (at most 16 edits): leaf index (u16, modulo the
/// number of leaves), kind (u8), payload (u64). Kinds (modulo 6): 0 raw f64 bits, 1 a
/// [`SPECIAL_F64`] value, 2 the old value times a factor, 3 an unsigned integer, 4 a signed
/// integer, 5 null.
pub fn apply_edits(base: &mut Value, bytes: &mut Bytes<'_>) {
    let leaves = numeric_leaves(base);
    if leaves.is_empty() {
        return;
    }
    for _ in 0..16 {
        if bytes.is_empty() {
            break;
        }
        let idx = usize::from(bytes.u16()) % leaves.len();
        let kind = bytes.u8() % 6;
        let payload = bytes.u64();
        let Some(slot) = leaves.get(idx).and_then(|p| base.pointer_mut(p)) else {
            continue;
        };
        let old = slot.as_f64().unwrap_or(1.0);
        let pick = |table_len: usize| (payload % table_len as u64) as usize;
        *slot = match kind {
            0 => number(f64::from_bits(payload)),
            1 => number(
                SPECIAL_F64
                    .get(pick(SPECIAL_F64.len()))
                    .copied()
                    .unwrap_or(0.0),
            ),
            2 => number(old * FACTORS.get(pick(FACTORS.len())).copied().unwrap_or(1.0)),
            3 => Value::from(payload >> (payload % 64)),
            4 => Value::from((payload as i64) >> (payload % 64)),
            _ => Value::Null,
        };
    }
}

/// The text of `base_text` with the edits of `bytes` applied (`None` if it is not JSON).
pub fn edited_text(base_text: &str, bytes: &mut Bytes<'_>) -> Option<String> {
    let mut v: Value = serde_json::from_str(base_text).ok()?;
    apply_edits(&mut v, bytes);
    Some(v.to_string())
}

/// Target `grid_parse`: any text → parse + validate. Must return (Ok or an error with a
/// message), never panic.
pub fn grid_parse(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    check_grid_text(&text);
}

fn check_grid_text(text: &str) {
    match Grid::from_json(text) {
        Ok(grid) => {
            // An accepted grid stays accepted (validation is a pure function of the grid).
            assert!(
                grid.validate().is_ok(),
                "validate() rejects a grid from_json accepted"
            );
            let _ = grid.bus_index();
        }
        Err(e) => assert!(!e.to_string().is_empty(), "empty error message"),
    }
}

/// The shipped grid a selector byte picks: even grid.json, odd two_machine.json.
pub fn base_grid(selector: u8) -> &'static str {
    if selector.is_multiple_of(2) {
        SHIPPED_GRID
    } else {
        TWO_MACHINE
    }
}

/// Target `grid_numbers`: the first byte picks a shipped grid (even: grid.json, odd:
/// two_machine.json), the rest are [`apply_edits`] edits; the result is parsed and
/// validated.
pub fn grid_numbers(data: &[u8]) {
    let mut bytes = Bytes::new(data);
    let base = base_grid(bytes.u8());
    if let Some(text) = edited_text(base, &mut bytes) {
        check_grid_text(&text);
    }
}

/// A shipped grid made small for the pipeline: horizon 4, d_max 2, 20 region samples.
pub fn small_base(text: &str) -> Option<Value> {
    let mut v: Value = serde_json::from_str(text).ok()?;
    let c = v.get_mut("controller")?.as_object_mut()?;
    c.insert("horizon".into(), Value::from(4));
    let delay = c
        .entry("delay")
        .or_insert_with(|| Value::Object(Default::default()));
    delay
        .as_object_mut()?
        .insert("max_measurement_delay_samples".into(), Value::from(2));
    let solver = c
        .entry("solver")
        .or_insert_with(|| Value::Object(Default::default()));
    let s = solver.as_object_mut()?;
    s.insert("region_samples".into(), Value::from(20));
    s.insert("region_speed_rad_s".into(), Value::from(3.0));
    s.insert(
        "certificate_samples".into(),
        Value::from(PIPELINE_CERTIFICATE_SAMPLES),
    );
    Some(v)
}

/// Whether a pipeline input is within the limits the `pipeline` target designs: every
/// number finite, 0 or of magnitude in [`PIPELINE_NUMBER_RANGE`], arrays of at most
/// [`PIPELINE_MAX_ELEMENTS`], counts at most [`PIPELINE_MAX_COUNT`], horizon at most
/// [`PIPELINE_MAX_HORIZON`], `solver.region_samples` given and at most
/// [`PIPELINE_MAX_REGION_SAMPLES`]. Inputs beyond them are skipped: huge weights and
/// currents, tiny weights, long horizons and many region samples are known hangs or slow
/// designs of issue 14 (defect 1), which the generator's range checks are to reject.
pub fn within_pipeline_limits(v: &Value) -> bool {
    fn numbers_ok(v: &Value) -> bool {
        match v {
            Value::Number(n) => n.as_f64().is_some_and(|x| {
                let a = x.abs();
                x.is_finite()
                    && (a == 0.0
                        || (PIPELINE_NUMBER_RANGE.0..=PIPELINE_NUMBER_RANGE.1).contains(&a))
            }),
            Value::Array(a) => a.len() <= PIPELINE_MAX_ELEMENTS && a.iter().all(numbers_ok),
            Value::Object(m) => m.values().all(numbers_ok),
            Value::Null | Value::Bool(_) | Value::String(_) => true,
        }
    }
    let count_ok = |p: &str, max: u64| match v.pointer(p) {
        None | Some(Value::Null) => true,
        Some(x) => x.as_u64().is_some_and(|n| n <= max),
    };
    numbers_ok(v)
        && v.pointer("/controller/horizon")
            .and_then(Value::as_u64)
            .is_some_and(|n| n <= PIPELINE_MAX_HORIZON)
        && v.pointer("/controller/solver/region_samples")
            .and_then(Value::as_u64)
            .is_some_and(|n| n <= PIPELINE_MAX_REGION_SAMPLES)
        && [
            "/controller/delay/max_measurement_delay_samples",
            "/controller/delay/control_delay_samples",
            "/controller/delay/subsample_steps",
            "/controller/delay/max_lost_samples",
            "/controller/constraints/current_polygon_facets",
            "/controller/constraints/voltage_polygon_facets",
        ]
        .iter()
        .all(|p| count_ok(p, PIPELINE_MAX_COUNT))
        && count_ok("/controller/solver/max_iterations", 10_000)
}

/// Target `pipeline`: design and emit (f64 and f32) a small grid; Ok or an error, never a
/// panic. Input: grid.json text if it starts with `{`, else a base selector byte (even:
/// grid.json, odd: two_machine.json, both made small by [`small_base`]) and
/// [`apply_edits`] edits. Inputs outside [`within_pipeline_limits`] are skipped.
pub fn pipeline(data: &[u8]) {
    let _ = pipeline_outcome(data);
}

/// How far a `pipeline` input got.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum PipelineOutcome {
    /// Not JSON, or outside [`within_pipeline_limits`]: not designed.
    Skipped,
    /// The design returned an error (with a message).
    Rejected,
    /// Designed; both emissions returned (Ok with a `step` function, or an error).
    Designed,
}

/// The `pipeline` target's work and checks, returning how far the input got.
pub fn pipeline_outcome(data: &[u8]) -> PipelineOutcome {
    if data.len() > PIPELINE_MAX_TEXT_BYTES {
        return PipelineOutcome::Skipped;
    }
    let mut value = if data.first() == Some(&b'{') {
        match serde_json::from_slice::<Value>(data) {
            Ok(v) => v,
            Err(_) => return PipelineOutcome::Skipped,
        }
    } else {
        let mut bytes = Bytes::new(data);
        let base = base_grid(bytes.u8());
        let Some(mut v) = small_base(base) else {
            return PipelineOutcome::Skipped;
        };
        apply_edits(&mut v, &mut bytes);
        v
    };
    if !within_pipeline_limits(&value) {
        return PipelineOutcome::Skipped;
    }
    match value.pointer("/controller/solver/certificate_samples") {
        None | Some(Value::Null) => {
            if let Some(s) = value
                .pointer_mut("/controller/solver")
                .and_then(Value::as_object_mut)
            {
                s.insert(
                    "certificate_samples".into(),
                    Value::from(PIPELINE_CERTIFICATE_SAMPLES),
                );
            } else if let Some(c) = value
                .pointer_mut("/controller")
                .and_then(Value::as_object_mut)
            {
                let mut s = serde_json::Map::new();
                s.insert(
                    "certificate_samples".into(),
                    Value::from(PIPELINE_CERTIFICATE_SAMPLES),
                );
                c.insert("solver".into(), Value::Object(s));
            }
        }
        Some(n) if n.as_u64().is_some_and(|n| n > PIPELINE_CERTIFICATE_SAMPLES) => {
            return PipelineOutcome::Skipped;
        }
        Some(_) => {}
    }
    let text = value.to_string();
    let designed = match pipeline::design(&text) {
        Ok(d) => d,
        Err(e) => {
            assert!(!e.to_string().is_empty(), "empty error message");
            return PipelineOutcome::Rejected;
        }
    };
    for scalar in [Scalar::F64, Scalar::F32] {
        let options = pipeline::Options {
            scalar,
            ..pipeline::Options::default()
        };
        match pipeline::emit(&designed, &text, &options) {
            Ok(g) => assert!(
                g.text.contains("pub fn step("),
                "emitted {scalar:?} controller has no step function"
            ),
            Err(e) => assert!(!e.to_string().is_empty(), "empty error message"),
        }
    }
    PipelineOutcome::Designed
}

/// One value of a `step` input: tag < 128 near the operating point (`centre` ± 1.5·`scale`),
/// 128 … 159 a [`SPECIAL_F64`] value, otherwise raw f64 bits from the next 8 bytes.
fn step_value(bytes: &mut Bytes<'_>, centre: f64, scale: f64) -> f64 {
    let tag = bytes.u8();
    match tag {
        0..=127 => centre + (f64::from(tag) - 64.0) / 64.0 * 1.5 * scale,
        128..=159 => SPECIAL_F64
            .get(usize::from(tag - 128))
            .copied()
            .unwrap_or(0.0),
        _ => f64::from_bits(bytes.u64()),
    }
}

/// Assert the properties of one output of either controller.
#[allow(clippy::too_many_arguments)]
pub fn check_output<T: Copy + PartialOrd + Into<f64>>(
    what: &str,
    command: &[T],
    status: Status,
    sample: SampleStatus,
    u_min: &[T],
    u_max: &[T],
    u_ss: &[T],
    arrived: bool,
    all_finite: bool,
) {
    for (k, ((c, lo), hi)) in command.iter().zip(u_min).zip(u_max).enumerate() {
        let (c, lo, hi): (f64, f64, f64) = ((*c).into(), (*lo).into(), (*hi).into());
        assert!(
            c.is_finite(),
            "{what}: command[{k}] = {c} is not finite ({status:?})"
        );
        assert!(
            lo <= c && c <= hi,
            "{what}: command[{k}] = {c} outside [{lo}, {hi}] ({status:?})"
        );
    }
    if !arrived {
        assert_eq!(sample, SampleStatus::Lost, "{what}: no sample arrived");
    } else if !all_finite {
        assert_eq!(sample, SampleStatus::Invalid, "{what}: non-finite sample");
    }
    if status == Status::Solved {
        assert!(
            sample.is_used(),
            "{what}: Solved needs a sample used this period (Fresh or DelayBeyondDesign), got {sample:?}"
        );
    }
    if status == Status::FallbackSteady {
        for (k, (((c, s), lo), hi)) in command.iter().zip(u_ss).zip(u_min).zip(u_max).enumerate() {
            let (c, s, lo, hi): (f64, f64, f64, f64) =
                ((*c).into(), (*s).into(), (*lo).into(), (*hi).into());
            assert!(
                c == s.max(lo).min(hi),
                "{what}: FallbackSteady command[{k}] = {c} is not u_ss = {s}"
            );
        }
    }
}

/// Target `step`: a sequence of calls of the generated controllers' `step`, the same call
/// on the f64 and the f32 controller. Every output is finite and inside [U_MIN, U_MAX]
/// whatever the status; a lost sample is reported `Lost`, a non-finite one `Invalid`;
/// `Solved` only on a sample used this period (fresh or beyond the design's delay);
/// `FallbackSteady` commands u_ss.
///
/// Layout of one call (repeated until the bytes run out, at most [`STEP_MAX_CALLS`]
/// calls): an op byte (bit 0: arrived; bit 1: reset first; bit 2: poison the state first;
/// bits 3–7: repeat the call 1 … 32 times), then NX measurement values and the age, each
/// encoded as in `step_value` (angles around X_SS ± π, speeds ± 40 rad/s, age over
/// 0 … 1.5·(d_max + 1)·T).
pub fn step(data: &[u8]) {
    let mut bytes = Bytes::new(data);
    let mut c64 = controller_f64::Controller::new();
    let mut c32 = controller_f32::Controller::new();
    let age_scale = (controller_f64::MAX_DELAY_SAMPLES as f64 + 1.0) * controller_f64::DT_S;
    let mut calls = 0usize;
    while !bytes.is_empty() && calls < STEP_MAX_CALLS {
        let op = bytes.u8();
        let arrived = op & 1 == 1;
        if op & 2 != 0 {
            c64.reset();
            c32.reset();
        }
        if op & 4 != 0 {
            c64.poison_for_test();
            c32.poison_for_test();
        }
        let repeat = usize::from(op >> 3) + 1;
        let mut m64 = [0.0f64; controller_f64::NX];
        for (k, m) in m64.iter_mut().enumerate() {
            let (centre, scale) = if k < controller_f64::NG {
                (
                    controller_f64::X_SS.get(k).copied().unwrap_or(0.0),
                    std::f64::consts::PI,
                )
            } else {
                (0.0, 40.0)
            };
            *m = step_value(&mut bytes, centre, scale);
        }
        let age64 = step_value(&mut bytes, 0.5 * age_scale, age_scale);
        let mut m32 = [0.0f32; controller_f32::NX];
        for (a, b) in m32.iter_mut().zip(m64.iter()) {
            *a = *b as f32;
        }
        let age32 = age64 as f32;
        let finite64 = m64.iter().all(|v| v.is_finite()) && age64.is_finite();
        let finite32 = m32.iter().all(|v| v.is_finite()) && age32.is_finite();
        for _ in 0..repeat {
            if calls >= STEP_MAX_CALLS {
                break;
            }
            calls += 1;
            let o = controller_f64::step(&mut c64, &m64, age64, arrived);
            check_output(
                "f64",
                &o.command,
                o.status,
                o.sample,
                &controller_f64::U_MIN,
                &controller_f64::U_MAX,
                &controller_f64::U_SS,
                arrived,
                finite64,
            );
            let o = controller_f32::step(&mut c32, &m32, age32, arrived);
            check_output(
                "f32",
                &o.command,
                o.status,
                o.sample,
                &controller_f32::U_MIN,
                &controller_f32::U_MAX,
                &controller_f32::U_SS,
                arrived,
                finite32,
            );
        }
    }
}

/// The harness of a target by its name (the directory name under `fuzz/corpus/`).
pub fn harness(target: &str) -> Option<fn(&[u8])> {
    match target {
        "grid_parse" => Some(grid_parse),
        "grid_numbers" => Some(grid_numbers),
        "pipeline" => Some(pipeline),
        "step" => Some(step),
        _ => None,
    }
}
