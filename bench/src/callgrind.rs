//! Instruction counts of the shipped controller's `step` under callgrind.
//!
//! `--callgrind-step f64|f32 --sequence closed|hard` replays the sequence through
//! [`cg_step_f64`] / [`cg_step_f32`] (never inlined), so that
//! `valgrind --tool=callgrind --toggle-collect='*generated::mpc::step*'
//! --dump-after=generated::mpc::step` counts exactly the instructions executed inside
//! `step` (the wrappers tail-call it), one dump per call.
//! `--callgrind-report` does that for the four combinations and prints the table.

use std::hint::black_box;
use std::process::Command;

use generated::controller_f32 as c32;
use generated::controller_f64 as c64;
use generated::mpc::Output;
use generator::grid::Grid;

use crate::Args;
use crate::timing;
use runtime::data::NX;

/// Steps of the closed-loop sequence per start, and starts.
const CLOSED: (usize, usize) = (8, 100);
/// Hard states kept, out of samples.
const HARD: (usize, usize) = (60, 1000);

/// The counted f64 step.
#[inline(never)]
pub fn cg_step_f64(
    ctrl: &mut c64::Controller,
    m: &[f64; c64::NX],
    age_s: f64,
    arrived: bool,
) -> Output<f64, { c64::NU }> {
    c64::step(ctrl, m, age_s, arrived)
}

/// The counted f32 step.
#[inline(never)]
pub fn cg_step_f32(
    ctrl: &mut c32::Controller,
    m: &[f32; c32::NX],
    age_s: f32,
    arrived: bool,
) -> Output<f32, { c32::NU }> {
    c32::step(ctrl, m, age_s, arrived)
}

/// The sequences of the shipped design (same construction as the timing mode).
/// Sequences of states and whether each step is a cold start.
type Sequences = (Vec<Vec<[f64; NX]>>, bool);

fn sequences(args: &Args, which: &str) -> Result<Sequences, String> {
    let d = &c64::DATA;
    match which {
        "closed" => Ok((timing::closed_loop(d, CLOSED.0, CLOSED.1, 0.9), false)),
        "hard" => {
            let text =
                std::fs::read_to_string(&args.grid).map_err(|e| format!("{}: {e}", args.grid))?;
            let grid = Grid::from_json(&text).map_err(|e| e.to_string())?;
            let (states, _) = timing::hard_states(d, &grid, HARD.1, HARD.0);
            Ok((vec![states], true))
        }
        other => Err(format!("--sequence takes closed or hard, not {other:?}")),
    }
}

/// `--callgrind-step`: replay the sequence through the counted function.
pub fn step_mode(args: &Args, scalar: &str) -> Result<(), String> {
    let (seqs, cold) = sequences(args, &args.sequence)?;
    let mut calls = 0usize;
    let mut iters = 0u64;
    match scalar {
        "f64" => {
            let mut ctrl: Box<c64::Controller> = Box::default();
            for seq in &seqs {
                ctrl.reset();
                for p in seq {
                    if cold {
                        ctrl.reset();
                    }
                    let mut m = [0.0; NX];
                    for i in 0..NX {
                        m[i] = c64::X_SS[i] + p[i];
                    }
                    let out = black_box(cg_step_f64(&mut ctrl, black_box(&m), 0.0, true));
                    iters += u64::from(out.iterations);
                    calls += 1;
                }
            }
        }
        "f32" => {
            let mut ctrl: Box<c32::Controller> = Box::default();
            for seq in &seqs {
                ctrl.reset();
                for p in seq {
                    if cold {
                        ctrl.reset();
                    }
                    let mut m = [0.0f32; NX];
                    for i in 0..NX {
                        m[i] = (f64::from(c32::X_SS[i]) + p[i]) as f32;
                    }
                    let out = black_box(cg_step_f32(&mut ctrl, black_box(&m), 0.0, true));
                    iters += u64::from(out.iterations);
                    calls += 1;
                }
            }
        }
        other => return Err(format!("--callgrind-step takes f64 or f32, not {other:?}")),
    }
    println!(
        "calls {calls} iterations_mean {:.2}",
        iters as f64 / calls.max(1) as f64
    );
    Ok(())
}

/// Ir of one callgrind dump file (its `summary:` or `totals:` line).
fn dump_ir(text: &str) -> Option<u64> {
    text.lines()
        .find_map(|l| {
            l.strip_prefix("summary:")
                .or_else(|| l.strip_prefix("totals:"))
        })
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
}

/// `--callgrind-report`: run valgrind on this binary for f64/f32 × closed/hard.
pub fn report(args: &Args) -> Result<(), String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let dir = std::env::temp_dir().join(format!("bench-callgrind-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    println!(
        "| scalar | sequence | calls | instructions per step: median | p99 | worst | mean | mean iterations |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for scalar in ["f64", "f32"] {
        for seq in ["closed", "hard"] {
            let out = dir.join(format!("cg-{scalar}-{seq}.out"));
            // `cg_step_*` tail-calls `generated::mpc::step`, so the pattern names the
            // latter; the sequence generation calls it too (before the replay), so only
            // the last `calls` dumps are the replay's.
            let pattern = "*generated::mpc::step*".to_string();
            let run = Command::new("valgrind")
                .arg("--tool=callgrind")
                .arg(format!("--toggle-collect={pattern}"))
                // --dump-after takes the exact (demangled) name, no wildcard.
                .arg("--dump-after=generated::mpc::step")
                .arg("--dump-instr=no")
                .arg(format!("--callgrind-out-file={}", out.display()))
                .arg(&exe)
                .args([
                    "--grid",
                    &args.grid,
                    "--callgrind-step",
                    scalar,
                    "--sequence",
                    seq,
                ])
                .output()
                .map_err(|e| format!("cannot run valgrind: {e}"))?;
            if !run.status.success() {
                return Err(format!(
                    "valgrind failed: {}",
                    String::from_utf8_lossy(&run.stderr)
                ));
            }
            let stdout = String::from_utf8_lossy(&run.stdout).to_string();
            // Dumps are written as <out>.<n> (one per call), plus <out> for the remainder.
            let prefix = format!(
                "{}.",
                out.file_name()
                    .map(|n| n.to_string_lossy().to_string())
                    .unwrap_or_default()
            );
            let mut dumps: Vec<(u64, u64)> = Vec::new();
            for entry in std::fs::read_dir(&dir).map_err(|e| e.to_string())? {
                let entry = entry.map_err(|e| e.to_string())?;
                let name = entry.file_name().to_string_lossy().to_string();
                if let Some(index) = name.strip_prefix(&prefix).and_then(|r| r.parse().ok()) {
                    let text = std::fs::read_to_string(entry.path()).map_err(|e| e.to_string())?;
                    if let Some(ir) = dump_ir(&text) {
                        dumps.push((index, ir));
                    }
                }
            }
            dumps.sort_unstable();
            let calls: usize = stdout
                .split_whitespace()
                .skip_while(|w| *w != "calls")
                .nth(1)
                .and_then(|v| v.parse().ok())
                .unwrap_or(0);
            let skip = dumps.len().saturating_sub(calls);
            let mut counts: Vec<u64> = dumps[skip..].iter().map(|d| d.1).collect();
            counts.sort_unstable();
            let n = counts.len();
            let q = |p: f64| {
                counts
                    .get(((n.max(1) - 1) as f64 * p).round() as usize)
                    .copied()
                    .unwrap_or(0)
            };
            let mean = counts.iter().sum::<u64>() as f64 / n.max(1) as f64;
            let iters = stdout
                .split_whitespace()
                .skip_while(|w| *w != "iterations_mean")
                .nth(1)
                .unwrap_or("?")
                .to_string();
            println!(
                "| {scalar} | {seq} | {n} | {} | {} | {} | {mean:.0} | {iters} |",
                q(0.5),
                q(0.99),
                counts.last().copied().unwrap_or(0)
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
