//! `runtime record --out DIR`, second part: the estimator's input sequence and the host's
//! expected outputs, for the firmware's estimator replay (`firmware/`, feature `estimator`;
//! `.ci/firmware-check.sh`). The controller's files (`record.rs`) are not touched.
//!
//! 1. The paper's run from PMUs (`runtime::paper_pmu`, `pmu_mpc_dmax_1`: 1 % TVE, 20 ms +
//!    ≤ 10 ms delay) with 5 % of the frames lost per PMU and G2's PMU failed for 0.5 s is
//!    run in closed loop (f64 estimator, shipped f64 MPC) for [`PERIODS`] periods; every
//!    estimator call's inputs are recorded (frames and input rounded to f32).
//! 2. Bad frames are added to the recorded calls (a NaN, an implausible |V|, a duplicate, a
//!    stale and an off-grid time stamp, an unknown PMU), so that the replay covers them.
//! 3. The sequence is replayed on the host through fresh `controller_f32::estimate` and
//!    `controller_f64::estimate` (values widened exactly); their outputs are the expected
//!    files, one line per call: `k x0 … x7 age arrived status accepted rejected`, the
//!    floats as IEEE bits in lower-case hex.
//!
//! Files: `pmu_sequence.rs`, `expected_pmu_f32.txt`, `expected_pmu_f64.txt`.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result, ensure};
use generated::controller_f32 as c32;
use generated::controller_f64 as c64;
use generated::estimator::{EstimatorOutput, Frame};
use runtime::pmu::{EstimatorCall, PmuFailure};
use runtime::scenario::DesignOverrides;

/// Periods recorded (4 s).
pub const PERIODS: usize = 200;

fn literal(v: f32) -> Result<String> {
    let s = format!("{v:?}");
    if v.is_finite() {
        let back: f32 = s.parse().with_context(|| format!("cannot parse {s}"))?;
        ensure!(back.to_bits() == v.to_bits(), "{s} does not round-trip");
        Ok(s)
    } else {
        Ok(format!("f32::from_bits({:#010x})", v.to_bits()))
    }
}

fn round(f: &Frame<f64>) -> Frame<f32> {
    Frame {
        pmu: f.pmu,
        time_us: f.time_us,
        v_pu: f.v_pu.map(|v| v as f32),
        i_pu: f.i_pu.map(|v| v as f32),
        frequency_hz: f.frequency_hz as f32,
        rocof_hz_s: f.rocof_hz_s as f32,
    }
}

fn widen(f: &Frame<f32>) -> Frame<f64> {
    Frame {
        pmu: f.pmu,
        time_us: f.time_us,
        v_pu: f.v_pu.map(f64::from),
        i_pu: f.i_pu.map(f64::from),
        frequency_hz: f64::from(f.frequency_hz),
        rocof_hz_s: f64::from(f.rocof_hz_s),
    }
}

fn line<T>(k: usize, o: &EstimatorOutput<T, { c32::NX }>, hex: impl Fn(&T) -> String) -> String {
    let xs: Vec<String> = o.x.iter().map(&hex).collect();
    let rejected: u32 = o.frames.iter().skip(1).sum();
    format!(
        "{k} {} {} {} {} {} {}\n",
        xs.join(" "),
        hex(&o.age_s),
        u8::from(o.arrived),
        o.status as u8,
        o.frames[0],
        rejected
    )
}

/// What was recorded.
pub struct Summary {
    /// Calls.
    pub periods: usize,
    /// Frames in the sequence (bad ones included).
    pub frames: usize,
    /// Frames the f32 replay rejected.
    pub rejected: u32,
}

/// Record and write the three files into `out`.
pub fn run(grid_text: &str, out: &Path) -> Result<Summary> {
    let (designed, overridden) = runtime::design_for(grid_text, &DesignOverrides::default())?;
    let mut s = runtime::paper_pmu::runs()
        .into_iter()
        .find(|r| r.scenario.name == "pmu_mpc_dmax_1")
        .context("no pmu_mpc_dmax_1 run")?
        .scenario;
    s.duration_s = PERIODS as f64 * designed.design.discrete.dt_s;
    if let Some(p) = s.pmu.as_mut() {
        p.loss_probability = 0.05;
        p.failures = vec![PmuFailure {
            pmu: 1,
            start_s: 1.0,
            duration_s: 0.5,
        }];
        p.record_calls = true;
    }
    let (_, _, stats) = runtime::run_designed_pmu(grid_text, &designed, overridden, &s)?;
    let mut calls: Vec<EstimatorCall> = stats.context("no PMU statistics")?.calls;
    ensure!(calls.len() == PERIODS, "{} calls", calls.len());
    // The bad frames.
    let mut add = |k: usize, edit: &dyn Fn(&mut Frame<f64>)| {
        if let Some(c) = calls.get_mut(k)
            && let Some(f) = c.frames.first().copied()
        {
            let mut f = f;
            edit(&mut f);
            c.frames.push(f);
        }
    };
    add(50, &|f| f.v_pu[0] = f64::NAN);
    add(60, &|f| f.v_pu = [3.0, 0.0]);
    add(70, &|_| {}); // a duplicate
    add(80, &|f| f.time_us -= 10 * c64::DT_US as u64); // stale
    add(90, &|f| f.time_us += 7); // off grid
    add(100, &|f| f.pmu = 42);
    let rounded: Vec<(u64, Vec<Frame<f32>>, [f32; c32::NU])> = calls
        .iter()
        .map(|c| {
            (
                c.now_us,
                c.frames.iter().map(round).collect(),
                c.u_prev.map(|v| v as f32),
            )
        })
        .collect();
    let mut e32 = Box::new(c32::Estimator::new());
    let mut e64 = Box::new(c64::Estimator::new());
    let (mut x32, mut x64) = (String::new(), String::new());
    let mut rejected = 0;
    for (k, (now, frames, u)) in rounded.iter().enumerate() {
        let o32 = c32::estimate(&mut e32, *now, frames, u);
        let wide: Vec<Frame<f64>> = frames.iter().map(widen).collect();
        let o64 = c64::estimate(&mut e64, *now, &wide, &u.map(f64::from));
        rejected += o32.frames.iter().skip(1).sum::<u32>();
        x32.push_str(&line(k, &o32, |v| format!("{:08x}", v.to_bits())));
        x64.push_str(&line(k, &o64, |v| format!("{:016x}", v.to_bits())));
    }
    ensure!(rejected >= 6, "only {rejected} frames rejected");
    let mut seq = String::new();
    writeln!(
        seq,
        "// Generated by `cargo run -p runtime --release -- record --out firmware/data`. Do not edit.\n\
         // The estimator's inputs in closed loop: the paper's run from PMUs (1 % TVE, 20 ms + <= 10 ms delay),\n\
         // 5 % of the frames lost, G2's PMU failed 1-1.5 s, six bad frames added (calls 50-100).\n\
         /// Estimator calls in the sequence.\n\
         pub const PMU_PERIODS: usize = {};\n\
         /// Frames in the sequence.\n\
         pub const PMU_FRAMES: usize = {};\n\
         /// Per call: (now_us, first frame, frame count, u_prev as f32).\n\
         pub static PMU_CALLS: [(u64, usize, usize, [f32; {}]); PMU_PERIODS] = [",
        rounded.len(),
        rounded.iter().map(|c| c.1.len()).sum::<usize>(),
        c32::NU
    )?;
    let mut first = 0;
    for (now, frames, u) in &rounded {
        let us = u.iter().map(|v| literal(*v)).collect::<Result<Vec<_>>>()?;
        writeln!(
            seq,
            "    ({now}, {first}, {}, [{}]),",
            frames.len(),
            us.join(", ")
        )?;
        first += frames.len();
    }
    seq.push_str("];\n/// Frames: (pmu, time_us, [Re V, Im V, Re I, Im I, f, ROCOF] as f32).\npub static PMU_FRAME_DATA: [(usize, u64, [f32; 6]); PMU_FRAMES] = [\n");
    for (_, frames, _) in &rounded {
        for f in frames {
            let v = [
                f.v_pu[0],
                f.v_pu[1],
                f.i_pu[0],
                f.i_pu[1],
                f.frequency_hz,
                f.rocof_hz_s,
            ];
            let vs = v.iter().map(|x| literal(*x)).collect::<Result<Vec<_>>>()?;
            writeln!(seq, "    ({}, {}, [{}]),", f.pmu, f.time_us, vs.join(", "))?;
        }
    }
    seq.push_str("];\n");
    std::fs::create_dir_all(out)?;
    std::fs::write(out.join("pmu_sequence.rs"), seq)?;
    std::fs::write(out.join("expected_pmu_f32.txt"), x32)?;
    std::fs::write(out.join("expected_pmu_f64.txt"), x64)?;
    Ok(Summary {
        periods: rounded.len(),
        frames: first,
        rejected,
    })
}
