//! Benchmarks of the generated controller (see `BENCHMARKS.md`).
//!
//! - `bench [--quick] [--grid grid.json]`: per-step time of `generated::mpc::step` (f64 and
//!   f32) for N = 10, 20, 50 and d_max = 0, 5, next to clarabel (and OSQP with the `osqp`
//!   feature) on the same QPs, plus the footprint of every variant.
//! - `bench --footprint`: only the footprint table (designs, no timing).
//! - `bench --callgrind-step f32|f64 --sequence closed|hard`: run the shipped controller's
//!   `step` through `cg_step_*` (the function to count under callgrind).
//! - `bench --callgrind-report`: run the above under valgrind for all four combinations
//!   and print instructions per step (median, worst, mean).
//! - `bench --batch FILE --grid GRID [--reps R]`: time the generated QP solver on an
//!   exported `peers-qp-batch/1` file (JSON on stdout, for `bench/peers/run_peers.py`).
//! - `bench --generator-cost`: wall time and peak RSS of `target/release/generator`.
//! - `bench --scale GRID… [--no-dense]`: wall time per generator stage and peak RSS on
//!   (large) grids, the sparse path next to the dense one (`scale.rs`).
//!
//! Not a test: nothing here asserts a timing.

mod batch;
mod callgrind;
mod gencost;
mod peers;
mod scale;
mod timing;

use std::process::ExitCode;

/// Command-line options.
#[derive(Clone, Debug)]
pub struct Args {
    /// Fewer sequences and repetitions.
    pub quick: bool,
    /// The grid file.
    pub grid: String,
    /// Only the footprint.
    pub footprint: bool,
    /// `--callgrind-step` scalar.
    pub callgrind_step: Option<String>,
    /// `--sequence`.
    pub sequence: String,
    /// `--callgrind-report`.
    pub callgrind_report: bool,
    /// `--batch FILE`.
    pub batch: Option<String>,
    /// `--reps R`.
    pub reps: Option<usize>,
    /// `--generator-cost`.
    pub generator_cost: bool,
    /// `--only N` (one horizon).
    pub only_horizon: Option<usize>,
}

fn parse() -> Result<Args, String> {
    let mut a = Args {
        quick: false,
        grid: "grid.json".into(),
        footprint: false,
        callgrind_step: None,
        sequence: "closed".into(),
        callgrind_report: false,
        batch: None,
        reps: None,
        generator_cost: false,
        only_horizon: None,
    };
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut it = args.iter();
    while let Some(x) = it.next() {
        let mut val = |name: &str| {
            it.next()
                .cloned()
                .ok_or_else(|| format!("{name} needs a value"))
        };
        match x.as_str() {
            "--quick" => a.quick = true,
            "--grid" => a.grid = val("--grid")?,
            "--footprint" => a.footprint = true,
            "--callgrind-step" => a.callgrind_step = Some(val("--callgrind-step")?),
            "--sequence" => a.sequence = val("--sequence")?,
            "--callgrind-report" => a.callgrind_report = true,
            "--batch" => a.batch = Some(val("--batch")?),
            "--reps" => a.reps = Some(val("--reps")?.parse().map_err(|e| format!("--reps: {e}"))?),
            "--only" => {
                a.only_horizon = Some(val("--only")?.parse().map_err(|e| format!("--only: {e}"))?)
            }
            "--generator-cost" => a.generator_cost = true,
            "--bench" => {} // passed by `cargo bench`-style runners; ignored
            other => return Err(format!("unknown argument {other:?}")),
        }
    }
    Ok(a)
}

fn run(args: &Args) -> Result<(), String> {
    if let Some(s) = &args.callgrind_step {
        return callgrind::step_mode(args, s);
    }
    if args.callgrind_report {
        return callgrind::report(args);
    }
    if let Some(b) = &args.batch {
        return batch::run(args, b);
    }
    if args.generator_cost {
        return gencost::run(args);
    }
    timing::run(args)
}

fn main() -> ExitCode {
    let raw: Vec<String> = std::env::args().skip(1).collect();
    let scale = match raw.first().map(String::as_str) {
        Some("--scale") => Some(scale::run(raw.get(1..).unwrap_or(&[]))),
        Some("--scale-child") => Some(scale::child(raw.get(1..).unwrap_or(&[]))),
        _ => None,
    };
    if let Some(result) = scale {
        return match result {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("bench: {e}");
                ExitCode::FAILURE
            }
        };
    }
    let args = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("bench: {e}");
            return ExitCode::from(2);
        }
    };
    // Large controllers (N = 50: ~0.5 MB of workspace) are built on a big stack.
    let worker = std::thread::Builder::new()
        .stack_size(512 << 20)
        .spawn(move || run(&args));
    match worker.map(|h| h.join()) {
        Ok(Ok(Ok(()))) => ExitCode::SUCCESS,
        Ok(Ok(Err(e))) => {
            eprintln!("bench: {e}");
            ExitCode::FAILURE
        }
        _ => {
            eprintln!("bench: worker thread failed");
            ExitCode::FAILURE
        }
    }
}
