//! `runtime` CLI.
//!
//! - `runtime simulate SCENARIO.json --out DIR [--grid grid.json]`: one closed-loop run,
//!   writing `trace.csv` and `metrics.json`.
//! - `runtime paper --out DIR [--grid grid.json]`: the paper's study (figures, metrics, summary).
//! - `runtime record --out DIR [--grid grid.json]`: the firmware's input sequence and the
//!   host's expected outputs (see `record.rs`; `--out firmware/data` regenerates them).
//! - `runtime delay-curve SCENARIO.json --out DIR [--grid grid.json]`: final error against a
//!   constant and a jittered delay from 0 to 3·d_max·T (`delay_curve.csv`, `delay_curve.md`).
//! - `runtime sweep SPEC.json --out DIR`: the fault sweep (`runtime::sweep`, `docs/sweep.md`):
//!   critical clearing times per bus with and without the controller, survival under delay
//!   and loss; CSV, PNG heat maps, summary.md. The grid is the spec's `grid`.

mod record;
mod record_pmu;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use std::io::{IsTerminal, Write};

use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use runtime::{metrics, paper, run_scenario, scenario::Scenario, sweep};

const USAGE: &str = "usage: runtime simulate SCENARIO.json --out DIR [--grid GRID.json]\n       runtime paper --out DIR [--grid GRID.json]\n       runtime record --out DIR [--grid GRID.json]\n       runtime delay-curve SCENARIO.json --out DIR [--grid GRID.json]\n       runtime sweep SPEC.json --out DIR";

struct Args {
    command: String,
    scenario: Option<String>,
    out: PathBuf,
    grid: String,
}

fn parse(args: &[String]) -> Result<Args> {
    let mut it = args.iter();
    let command = it.next().context(USAGE)?.clone();
    let mut scenario = None;
    let mut out = None;
    let mut grid = "grid.json".to_string();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--out" => out = Some(PathBuf::from(it.next().context("--out needs a DIR")?)),
            "--grid" => grid = it.next().context("--grid needs a FILE")?.clone(),
            s if s.starts_with('-') => bail!("unknown option {s}\n{USAGE}"),
            s => {
                if scenario.replace(s.to_string()).is_some() {
                    bail!("more than one scenario given\n{USAGE}");
                }
            }
        }
    }
    Ok(Args {
        command,
        scenario,
        out: out.context(USAGE)?,
        grid,
    })
}

/// `runtime sweep SPEC --out DIR`: design the spec's grid, run the sweep on all cores with a
/// progress bar (hidden when stderr is not a terminal), then write the results.
fn run_sweep(spec_path: &str, out: &std::path::Path) -> Result<()> {
    let text =
        std::fs::read_to_string(spec_path).with_context(|| format!("cannot read {spec_path}"))?;
    let spec = sweep::SweepSpec::from_json(&text, spec_path)?;
    let dir = std::path::Path::new(spec_path)
        .parent()
        .unwrap_or(std::path::Path::new("."));
    let grid_path = dir.join(&spec.grid);
    let grid_text = std::fs::read_to_string(&grid_path)
        .with_context(|| format!("{spec_path}: `grid` = {}: cannot read", grid_path.display()))?;
    let start = Instant::now();
    let (designed, _) = runtime::design_for(&grid_text, &spec.design)
        .with_context(|| format!("designing {}", grid_path.display()))?;
    let design_s = start.elapsed().as_secs_f64();
    let buses = spec.validate(&designed.design)?;
    let total = sweep::planned_runs(&spec, buses.len()) as u64;
    let bar = if std::io::stderr().is_terminal() {
        ProgressBar::new(total)
    } else {
        ProgressBar::hidden()
    };
    if let Ok(style) =
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} runs (≤) {eta} left")
    {
        bar.set_style(style);
    }
    let tick = || bar.inc(1);
    let result = sweep::run(&spec, &grid_text, &designed, &tick)?;
    bar.finish_and_clear();
    let written = sweep::write(&spec, &result, out)?;
    // Written (not println!) so that a closed pipe is an error, not a panic.
    let mut stdout = std::io::stdout().lock();
    writeln!(
        stdout,
        "{}: {} runs on {} threads in {:.1} s (design {:.1} s); wrote {} in {}",
        spec.name,
        result.runs,
        rayon::current_num_threads(),
        start.elapsed().as_secs_f64() - design_s,
        design_s,
        written.join(", "),
        out.display()
    )?;
    write!(stdout, "{}", sweep::cct_csv(&result))?;
    Ok(())
}

fn run(args: &[String]) -> Result<()> {
    let a = parse(args)?;
    if a.command == "sweep" {
        let path = a.scenario.context(USAGE)?;
        return run_sweep(&path, &a.out);
    }
    let grid_text =
        std::fs::read_to_string(&a.grid).with_context(|| format!("cannot read {}", a.grid))?;
    match a.command.as_str() {
        "simulate" => {
            let path = a.scenario.context(USAGE)?;
            let text =
                std::fs::read_to_string(&path).with_context(|| format!("cannot read {path}"))?;
            let scenario: Scenario = serde_json::from_str(&text)
                .with_context(|| format!("{path} is not a valid scenario"))?;
            let start = Instant::now();
            let (trace, m) = run_scenario(&grid_text, &scenario)?;
            let elapsed = start.elapsed();
            std::fs::create_dir_all(&a.out)?;
            std::fs::write(a.out.join("trace.csv"), metrics::csv(&trace))?;
            std::fs::write(
                a.out.join("metrics.json"),
                serde_json::to_string_pretty(&m)? + "\n",
            )?;
            println!(
                "{}: {} samples; closed loop (plant + controller) {:.1} ms, with the design {:.1} ms; max |θ−θss| {:.4} rad, final ‖x−xss‖ {:.2e}; statuses {:?}",
                scenario.name,
                trace.rows.len(),
                trace.loop_time_s * 1e3,
                elapsed.as_secs_f64() * 1e3,
                m.max_angle_deviation_rad,
                m.final_state_error,
                m.status_counts
            );
            println!(
                "DC: max |U_DC − U_ref| {:.4} pu ({:.2} %), max station trim {:.1} MW, trips {:?}",
                m.max_dc_voltage_deviation_pu,
                100.0 * m.max_dc_voltage_deviation_rel,
                m.max_dc_trim_mw,
                m.dc_trips
            );
            println!(
                "wrote {}/trace.csv and {}/metrics.json",
                a.out.display(),
                a.out.display()
            );
        }
        "paper" => {
            let start = Instant::now();
            let all = paper::run(&grid_text, &a.out)?;
            println!(
                "{} runs in {:.1} s; figures, metrics.json and summary.md in {}",
                all.len(),
                start.elapsed().as_secs_f64(),
                a.out.display()
            );
        }
        "record" => {
            let s = record::run(&grid_text, &a.out)?;
            println!(
                "recorded {} samples ({} arrived); max QP iterations f32 {} / f64 {}; f32/f64 status differences {}; wrote sequence.rs, expected_f32.txt, expected_f64.txt in {}",
                s.samples,
                s.arrived,
                s.max_iterations.0,
                s.max_iterations.1,
                s.f32_f64_status_differences,
                a.out.display()
            );
            let p = record_pmu::run(&grid_text, &a.out)?;
            println!(
                "recorded {} estimator calls ({} frames, {} rejected by the f32 replay); wrote pmu_sequence.rs, expected_pmu_f32.txt, expected_pmu_f64.txt",
                p.periods, p.frames, p.rejected
            );
        }
        "delay-curve" => {
            let path = a.scenario.context(USAGE)?;
            let text =
                std::fs::read_to_string(&path).with_context(|| format!("cannot read {path}"))?;
            let scenario: Scenario = serde_json::from_str(&text)
                .with_context(|| format!("{path} is not a valid scenario"))?;
            let start = Instant::now();
            let points = runtime::delay_curve::run(&grid_text, &scenario)?;
            let table = runtime::delay_curve::table(&points);
            std::fs::create_dir_all(&a.out)?;
            std::fs::write(
                a.out.join("delay_curve.csv"),
                runtime::delay_curve::csv(&points),
            )?;
            std::fs::write(a.out.join("delay_curve.md"), &table)?;
            print!("{table}");
            println!(
                "{}: {} points ({} runs) in {:.1} s; wrote {}/delay_curve.csv and {}/delay_curve.md",
                scenario.name,
                points.len(),
                2 * points.len(),
                start.elapsed().as_secs_f64(),
                a.out.display(),
                a.out.display()
            );
        }
        other => bail!("unknown command {other}\n{USAGE}"),
    }
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
