//! `--scale GRID…`: the generator's cost per stage on large grids, sparse vs dense.
//!
//! For every grid and each path (`auto`: sparse above `generator::sparse::DENSE_MAX_BUSES`
//! buses; `dense`: the dense power flow and Kron inverse), a child process
//! (`bench --scale-child PATH GRID`) runs the stages one by one and prints their wall times
//! and its peak RSS (VmHWM of /proc/self/status), so that each case's memory is its own.
//! The table gives each stage's time on both paths and their ratio, measured in the same
//! run. `--no-dense` skips the dense path (90 s on ACTIVSg2000).
//!
//! Stages: parse (grid.json → validated grid), Y (sparse assembly), power flow, Kron
//! (load admittances + reduction), linearisation, modes (eigenvalues of Â by
//! `generator::swing_modes`; also by nalgebra's Schur form, the method before, up to
//! 2NG = 1000, outside the inspect total), report
//! (the `inspect` text), `inspect` (their sum, what `generator inspect` does for a grid
//! without links); for a grid with links also discretisation, DARE, condensing, and the
//! full design (`pipeline::design`: every stage, the exact-penalty sampling and the
//! iteration cap), whose remainder after the other stages is the sampling.

use std::process::Command;
use std::time::Instant;

use generator::grid::Grid;
use generator::network::{self, Topology};
use generator::operating_point::{self, Path};
use generator::{
    condense, constraints, design, discretise, linearise, lqr, pipeline, powerflow_limits, report,
    sparse,
};
use nalgebra::DMatrix;

/// The stages timed, in table order.
const STAGES: [&str; 15] = [
    "parse + validate",
    "Y (sparse)",
    "power flow",
    "Kron reduction",
    "operating point (all)",
    "linearisation",
    "modes",
    "modes (nalgebra Schur, 2NG)",
    "report text",
    "inspect (total)",
    "discretisation",
    "DARE",
    "condensing",
    "full design",
    "sampling (rest)",
];

/// Largest 2NG for which the nalgebra reference of the modes is timed.
const NALGEBRA_MAX_STATES: usize = 1000;

fn peak_rss_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

fn time<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t0 = Instant::now();
    let out = f();
    (out, t0.elapsed().as_secs_f64())
}

/// The child: run the stages on one grid with one path and print `stage<TAB>seconds`
/// lines, then `peak_rss_kb<TAB>N` and the grid's size.
pub fn child(args: &[String]) -> Result<(), String> {
    let [path_name, grid_path] = args else {
        return Err("--scale-child PATH(auto|dense) GRID".into());
    };
    let path = match path_name.as_str() {
        "auto" => Path::Auto,
        "dense" => Path::Dense,
        other => return Err(format!("unknown path {other}")),
    };
    let use_sparse = path == Path::Auto;
    let text = std::fs::read_to_string(grid_path).map_err(|e| format!("{grid_path}: {e}"))?;
    let e = |e: generator::GenError| e.to_string();
    let mut times = Vec::new();
    let (grid, t_parse) = time(|| Grid::from_json(&text));
    let grid = grid.map_err(e)?;
    let large = grid.buses.len() > sparse::DENSE_MAX_BUSES;
    times.push(("parse + validate", t_parse));
    // The stages of the operating point one by one (the same calls as
    // operating_point::compute_with).
    let (ybus, t_y) = time(|| sparse::bus_admittance(&grid, &Topology::default()));
    let ybus = ybus.map_err(e)?;
    times.push(("Y (sparse)", t_y));
    let (pf, t_pf) = time(|| {
        if use_sparse && large {
            powerflow_limits::solve(&grid, &ybus)
        } else {
            powerflow_limits::solve(&grid, &network::bus_admittance(&grid, &Topology::default()))
        }
    });
    let pf = pf.map_err(e)?;
    times.push(("power flow", t_pf));
    let (red, t_kron) = time(|| {
        let load_y = operating_point::load_admittances(&grid, &pf);
        if use_sparse && large {
            ybus.with_diagonal(&load_y)
                .and_then(|y| sparse::reduce(&grid, &y))
        } else {
            let y = operating_point::network_with_loads(&grid, &load_y, &Topology::default());
            network::reduce(&grid, &y)
        }
    });
    red.map_err(e)?;
    times.push(("Kron reduction", t_kron));
    let (op, t_op) = time(|| operating_point::compute_with(&grid, path));
    let op = op.map_err(e)?;
    times.push(("operating point (all)", t_op));
    let (cont, t_lin) = time(|| linearise::linearise(&op));
    times.push(("linearisation", t_lin));
    let (modes, t_modes) = time(|| linearise::modes(&cont.a));
    modes.map_err(e)?;
    times.push(("modes", t_modes));
    // The modes as computed before (nalgebra's Schur form of the 2NG × 2NG Â), for the
    // ratio in the same run; skipped above NALGEBRA_MAX_STATES states (minutes).
    if cont.a.nrows() <= NALGEBRA_MAX_STATES {
        let (old, t_old) = time(|| generator::linalg::complex_eigenvalues(&cont.a, "A"));
        old.map_err(|e| e.to_string())?;
        times.push(("modes (nalgebra Schur, 2NG)", t_old));
    }
    let (rep, t_rep) = time(|| report::model_report(&grid, &op, &cont).map(|r| r.to_text()));
    let text_len = rep.map_err(e)?.len();
    times.push(("report text", t_rep));
    // `inspect` = parse + operating point + linearisation + report (which computes the modes).
    times.push(("inspect (total)", t_parse + t_op + t_lin + t_rep));
    if !grid.hvdc.is_empty() {
        let spec = &grid.controller;
        let (disc, t_disc) = time(|| discretise::discretise(&cont, spec));
        let disc = disc.map_err(e)?;
        times.push(("discretisation", t_disc));
        let (q, _) = design::state_weight(&grid, &op, &cont);
        let r = DMatrix::identity(cont.b.ncols(), cont.b.ncols()) * spec.r_input;
        let (term, t_dare) = time(|| lqr::terminal_weight(&disc.a, &disc.b, &q, &r));
        let term = term.map_err(e)?;
        times.push(("DARE", t_dare));
        let (qp, t_cond) = time(|| {
            constraints::build_problem(&grid, &op, &disc, &term.p, Default::default())
                .and_then(|p| condense::condense(&p))
        });
        qp.map_err(e)?;
        times.push(("condensing", t_cond));
        if path == Path::Auto {
            let (d, t_full) = time(|| pipeline::design(&text));
            d.map_err(e)?;
            times.push(("full design", t_full));
            let rest = t_full - (t_parse + t_op + t_lin + t_disc + t_dare + t_cond);
            times.push(("sampling (rest)", rest.max(0.0)));
        }
    }
    for (name, t) in &times {
        println!("{name}\t{t}");
    }
    println!("peak_rss_kb\t{}", peak_rss_kb().unwrap_or(0));
    println!(
        "size\t{} buses, {} branches, {} machines, {} links; report {} bytes",
        grid.buses.len(),
        grid.lines.len() + grid.transformers.len(),
        grid.generators.len(),
        grid.hvdc.len(),
        text_len
    );
    Ok(())
}

struct CaseResult {
    times: Vec<(String, f64)>,
    rss_kb: u64,
    size: String,
}

fn run_child(path: &str, grid: &str) -> Result<CaseResult, String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let out = Command::new(exe)
        .args(["--scale-child", path, grid])
        .output()
        .map_err(|e| e.to_string())?;
    if !out.status.success() {
        return Err(format!(
            "{grid} ({path}): {}",
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    let mut r = CaseResult {
        times: Vec::new(),
        rss_kb: 0,
        size: String::new(),
    };
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let Some((k, v)) = line.split_once('\t') else {
            continue;
        };
        match k {
            "peak_rss_kb" => r.rss_kb = v.parse().unwrap_or(0),
            "size" => r.size = v.to_string(),
            _ => r.times.push((k.to_string(), v.parse().unwrap_or(f64::NAN))),
        }
    }
    Ok(r)
}

/// The parent: one table per grid.
pub fn run(args: &[String]) -> Result<(), String> {
    let dense = !args.iter().any(|a| a == "--no-dense");
    let grids: Vec<&String> = args.iter().filter(|a| !a.starts_with("--")).collect();
    if grids.is_empty() {
        return Err("--scale GRID.json… [--no-dense]".into());
    }
    for grid in grids {
        let auto = run_child("auto", grid)?;
        let dense_r = if dense {
            Some(run_child("dense", grid)?)
        } else {
            None
        };
        println!("\n### {grid}: {}\n", auto.size);
        println!(
            "| stage | auto (sparse above {} buses) s | dense s | dense / auto |",
            sparse::DENSE_MAX_BUSES
        );
        println!("|---|---|---|---|");
        for stage in STAGES {
            let a = auto.times.iter().find(|(k, _)| k == stage).map(|(_, t)| *t);
            let d = dense_r
                .as_ref()
                .and_then(|r| r.times.iter().find(|(k, _)| k == stage).map(|(_, t)| *t));
            if a.is_none() && d.is_none() {
                continue;
            }
            let show = |t: Option<f64>| t.map(|t| format!("{t:.4}")).unwrap_or_else(|| "-".into());
            let ratio = match (a, d) {
                (Some(a), Some(d)) if a > 0.0 => format!("{:.1}", d / a),
                _ => "-".into(),
            };
            println!("| {stage} | {} | {} | {ratio} |", show(a), show(d));
        }
        println!(
            "| peak RSS (MB) | {:.1} | {} | - |",
            auto.rss_kb as f64 / 1024.0,
            dense_r
                .as_ref()
                .map(|r| format!("{:.1}", r.rss_kb as f64 / 1024.0))
                .unwrap_or_else(|| "-".into())
        );
    }
    Ok(())
}
