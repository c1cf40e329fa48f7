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
//! design's own stages: the exact-penalty sampling (the embedded solver on the rayon pool,
//! next to clarabel on one thread, the path before issue 11, in the same run), the design
//! without the certificate (`design::design`), the PMU estimator, the iteration cap's
//! sampling certificate (`cap::certify` on the default or given n), the explicit law (when
//! the grid asks for it) and the emission of the crate's files; then the full design
//! (`pipeline::design`) and their totals with and without the certificate.
//!
//! Each stage of `inspect` also has its process CPU time (the `CPU s` column), and the
//! child prints the power flow's PV→PQ rounds and a `modes check` (whether the largest
//! Re λ is rounding: the same from A₂₁ᵀ, ε‖A₂₁‖, and the asymmetry of ∂P_e/∂θ).
//!
//! `--baseline EXE` also runs another build's bench (e.g. main's, built in another folder)
//! as `EXE --scale-child auto GRID` and shows its times of the same stages, and their ratio
//! to this build's, in the same run.

use std::process::Command;
use std::time::Instant;

use generator::grid::Grid;
use generator::network::{self, Topology};
use generator::operating_point::{self, Path};
use generator::penalty::PenaltySolver;
use generator::{
    cap, condense, constraints, crate_out, design, discretise, estimator, linearise, lqr, pipeline,
    powerflow_limits, report, sparse,
};
use nalgebra::DMatrix;

/// The stages timed, in table order.
const STAGES: [&str; 24] = [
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
    "exact penalty (embedded, parallel)",
    "exact penalty (clarabel, 1 thread)",
    "design without certificate",
    "estimator",
    "certificate",
    "explicit law",
    "emission (crate files)",
    "full design",
    "sampling (rest)",
    "generate without certificate",
    "generate (total)",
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

/// CPU time (user + system) of this process, s, from /proc/self/stat (clock ticks of
/// 10 ms); `None` where unavailable.
fn cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which is in parentheses): state is field 3, utime 14.
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| fields.get(i).and_then(|v| v.parse::<f64>().ok());
    Some((ticks(11)? + ticks(12)?) / 100.0)
}

fn time<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t0 = Instant::now();
    let out = f();
    (out, t0.elapsed().as_secs_f64())
}

/// [`time`] and the CPU time of `f` (all threads), s (NaN where unavailable).
fn time_cpu<T>(f: impl FnOnce() -> T) -> (T, f64, f64) {
    let c0 = cpu_s();
    let (out, wall) = time(f);
    let cpu = match (c0, cpu_s()) {
        (Some(a), Some(b)) => b - a,
        _ => f64::NAN,
    };
    (out, wall, cpu)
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
    let mut cpu: Vec<(&str, f64)> = Vec::new();
    let (grid, t_parse, c_parse) = time_cpu(|| Grid::from_json(&text));
    let grid = grid.map_err(e)?;
    cpu.push(("parse + validate", c_parse));
    let large = grid.buses.len() > sparse::DENSE_MAX_BUSES;
    times.push(("parse + validate", t_parse));
    // The stages of the operating point one by one (the same calls as
    // operating_point::compute_with).
    let (ybus, t_y, c_y) = time_cpu(|| sparse::bus_admittance(&grid, &Topology::default()));
    let ybus = ybus.map_err(e)?;
    cpu.push(("Y (sparse)", c_y));
    times.push(("Y (sparse)", t_y));
    let (pf, t_pf, c_pf) = time_cpu(|| {
        if use_sparse && large {
            powerflow_limits::solve(&grid, &ybus)
        } else {
            powerflow_limits::solve(&grid, &network::bus_admittance(&grid, &Topology::default()))
        }
    });
    let pf = pf.map_err(e)?;
    times.push(("power flow", t_pf));
    cpu.push(("power flow", c_pf));
    println!(
        "power flow\t{} Newton iterations in the last PV→PQ round, {} buses switched in {} rounds",
        pf.iterations,
        pf.switched_to_pq.len(),
        pf.switched_to_pq
            .iter()
            .map(|s| s.iteration)
            .max()
            .map_or(1, |r| r + 1)
    );
    let (red, t_kron, c_kron) = time_cpu(|| {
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
    cpu.push(("Kron reduction", c_kron));
    let (op, t_op, c_op) = time_cpu(|| operating_point::compute_with(&grid, path));
    let op = op.map_err(e)?;
    times.push(("operating point (all)", t_op));
    cpu.push(("operating point (all)", c_op));
    let (cont, t_lin, c_lin) = time_cpu(|| linearise::linearise(&op));
    times.push(("linearisation", t_lin));
    cpu.push(("linearisation", c_lin));
    let (modes, t_modes, c_modes) = time_cpu(|| linearise::modes(&cont.a));
    let modes = modes.map_err(e)?;
    times.push(("modes", t_modes));
    cpu.push(("modes", c_modes));
    modes_check(&cont.a, &op.plant.inertia_pu_s2, &modes)?;
    // The modes as computed before (nalgebra's Schur form of the 2NG × 2NG Â), for the
    // ratio in the same run; skipped above NALGEBRA_MAX_STATES states (minutes).
    if cont.a.nrows() <= NALGEBRA_MAX_STATES {
        let (old, t_old) = time(|| generator::linalg::complex_eigenvalues(&cont.a, "A"));
        old.map_err(|e| e.to_string())?;
        times.push(("modes (nalgebra Schur, 2NG)", t_old));
    }
    let (rep, t_rep, c_rep) =
        time_cpu(|| report::model_report(&grid, &op, &cont).map(|r| r.to_text()));
    let text_len = rep.map_err(e)?.len();
    times.push(("report text", t_rep));
    cpu.push(("report text", c_rep));
    // `inspect` = parse + operating point + linearisation + report (which computes the modes).
    times.push(("inspect (total)", t_parse + t_op + t_lin + t_rep));
    cpu.push(("inspect (total)", c_parse + c_op + c_lin + c_rep));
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
            let placeholder = constraints::build_problem(
                &grid,
                &op,
                &disc,
                &term.p,
                constraints::Penalties::default(),
            )
            .map_err(e)?;
            let (pen, t_pen, c_pen) = time_cpu(|| {
                design::choose_penalties(
                    &grid,
                    &placeholder,
                    PenaltySolver::Embedded,
                    &design::no_progress,
                )
            });
            let (embedded, _) = pen.map_err(e)?;
            times.push(("exact penalty (embedded, parallel)", t_pen));
            cpu.push(("exact penalty (embedded, parallel)", c_pen));
            let one = rayon::ThreadPoolBuilder::new()
                .num_threads(1)
                .build()
                .map_err(|e| e.to_string())?;
            let (pen, t_pen1, c_pen1) = time_cpu(|| {
                one.install(|| {
                    design::choose_penalties(
                        &grid,
                        &placeholder,
                        PenaltySolver::Clarabel,
                        &design::no_progress,
                    )
                })
            });
            let (clarabel, _) = pen.map_err(e)?;
            times.push(("exact penalty (clarabel, 1 thread)", t_pen1));
            cpu.push(("exact penalty (clarabel, 1 thread)", c_pen1));
            println!(
                "rho\tembedded {:?}, clarabel {:?}",
                embedded.angle.or(embedded.voltage),
                clarabel.angle.or(clarabel.voltage)
            );
            let (d, t_design, c_design) = time_cpu(|| design::design(grid.clone()));
            let d = d.map_err(e)?;
            times.push(("design without certificate", t_design));
            cpu.push(("design without certificate", c_design));
            let (est, t_est) = time(|| estimator::design(&d));
            let estimator = est.map_err(e)?;
            times.push(("estimator", t_est));
            let solver = &grid.controller.solver;
            let n = cap::certificate_size(&d);
            let (c, t_cert, c_cert) =
                time_cpu(|| cap::certify(&d, n, solver.max_iterations, &|_, _| {}));
            let cap = c.map_err(e)?;
            times.push(("certificate", t_cert));
            cpu.push(("certificate", c_cert));
            println!(
                "certificate n\t{} QPs (default {})",
                cap.solves,
                grid.controller.solver.certificate_samples.is_none()
            );
            let mut designed = pipeline::Designed {
                design: d,
                cap,
                estimator,
                explicit: None,
            };
            let mut t_explicit = 0.0;
            if grid.controller.law == generator::grid::LawKind::Explicit {
                let (x, t) = time(|| pipeline::with_explicit(designed));
                designed = x;
                t_explicit = t;
                times.push(("explicit law", t));
            }
            let opts = crate_out::CrateOptions {
                name: "bench-scale".into(),
                source_name: grid_path.clone(),
                command: "bench --scale".into(),
            };
            let (files, t_emit, c_emit) =
                time_cpu(|| crate_out::crate_files(&designed, &text, &opts));
            files.map_err(e)?;
            times.push(("emission (crate files)", t_emit));
            cpu.push(("emission (crate files)", c_emit));
            let (d, t_full, c_full) = time_cpu(|| pipeline::design(&text));
            d.map_err(e)?;
            times.push(("full design", t_full));
            cpu.push(("full design", c_full));
            let rest = t_full - (t_parse + t_op + t_lin + t_disc + t_dare + t_cond);
            times.push(("sampling (rest)", rest.max(0.0)));
            let without = t_design + t_est + t_explicit + t_emit;
            times.push(("generate without certificate", without));
            times.push(("generate (total)", without + t_cert));
        }
    }
    for (name, t) in &times {
        println!("{name}\t{t}");
    }
    for (name, t) in &cpu {
        println!("cpu:{name}\t{t}");
    }
    println!("peak_rss_kb\t{}", peak_rss_kb().unwrap_or(0));
    println!("threads\t{} (rayon)", rayon::current_num_threads());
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

/// Whether the least-damped modes' real parts are rounding or the model's: for Â with
/// uniform damping α (D = 0: α = 0, where λ and −λ are both eigenvalues, so any ν = λ² off
/// the negative real axis gives one Re λ > 0), prints the largest Re λ, the same from the
/// eigenvalues of A₂₁ᵀ (the same spectrum, other rounding), ε‖A₂₁‖_F (the eigenvalue
/// solver's backward error scale), and the asymmetry ‖K − Kᵀ‖_F / ‖K‖_F of
/// K = −M A₂₁ = ∂P_e/∂θ (zero for a lossless reduced network, where every ν is real).
fn modes_check(a: &DMatrix<f64>, inertia: &[f64], modes: &[linearise::Mode]) -> Result<(), String> {
    let Some(alpha) = generator::swing_modes::uniform_damping(a) else {
        return Ok(());
    };
    let ng = a.nrows() / 2;
    let a21 = a.view((ng, 0), (ng, ng)).into_owned();
    let k = DMatrix::from_fn(ng, ng, |i, j| -inertia[i] * a21[(i, j)]);
    let asym = (&k - k.transpose()).norm() / k.norm();
    let nu_t = generator::swing_modes::eigenvalues(&a21.transpose(), "A21^T")
        .map_err(|e| e.to_string())?;
    let max_re_t = nu_t
        .iter()
        .map(|v| {
            let d = (v * 4.0 + alpha * alpha).sqrt();
            ((d - alpha) * 0.5).re.max(((-d - alpha) * 0.5).re)
        })
        .fold(f64::NEG_INFINITY, f64::max);
    let max_re = modes.first().map_or(f64::NAN, |m| m.re);
    println!(
        "modes check\talpha = {alpha:e} 1/s; max Re lambda {max_re:e} (A21), {max_re_t:e} (A21^T); eps*|A21|_F = {:e}; |K - K^T|_F/|K|_F = {asym:e}",
        f64::EPSILON * a21.norm()
    );
    Ok(())
}

struct CaseResult {
    times: Vec<(String, f64)>,
    rss_kb: u64,
    size: String,
    /// Other `key<TAB>text` lines (ρ, the certificate's n, the threads).
    notes: Vec<(String, String)>,
}

impl CaseResult {
    fn time(&self, stage: &str) -> Option<f64> {
        self.times.iter().find(|(k, _)| k == stage).map(|(_, t)| *t)
    }
}

fn run_child(exe: &std::path::Path, path: &str, grid: &str) -> Result<CaseResult, String> {
    let out = Command::new(exe)
        .args(["--scale-child", path, grid])
        .output()
        .map_err(|e| format!("{}: {e}", exe.display()))?;
    if !out.status.success() {
        return Err(format!(
            "{grid} ({path}, {}): {}",
            exe.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    let mut r = CaseResult {
        times: Vec::new(),
        rss_kb: 0,
        size: String::new(),
        notes: Vec::new(),
    };
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let Some((k, v)) = line.split_once('\t') else {
            continue;
        };
        match (k, v.parse::<f64>()) {
            ("peak_rss_kb", _) => r.rss_kb = v.parse().unwrap_or(0),
            ("size", _) => r.size = v.to_string(),
            (_, Ok(t)) => r.times.push((k.to_string(), t)),
            (_, Err(_)) => r.notes.push((k.to_string(), v.to_string())),
        }
    }
    Ok(r)
}

fn show(t: Option<f64>) -> String {
    t.map(|t| format!("{t:.4}")).unwrap_or_else(|| "-".into())
}

fn ratio(num: Option<f64>, den: Option<f64>) -> String {
    match (num, den) {
        (Some(n), Some(d)) if d > 0.0 => format!("{:.1}", n / d),
        _ => "-".into(),
    }
}

/// The parent: one table per grid.
pub fn run(args: &[String]) -> Result<(), String> {
    let dense = !args.iter().any(|a| a == "--no-dense");
    let baseline = args
        .iter()
        .position(|a| a == "--baseline")
        .map(|i| {
            args.get(i + 1)
                .map(std::path::PathBuf::from)
                .ok_or("--baseline EXE")
        })
        .transpose()?;
    let grids: Vec<&String> = args
        .iter()
        .enumerate()
        .filter(|(i, a)| {
            !a.starts_with("--")
                && i.checked_sub(1)
                    .and_then(|j| args.get(j))
                    .is_none_or(|p| p != "--baseline")
        })
        .map(|(_, a)| a)
        .collect();
    if grids.is_empty() {
        return Err("--scale GRID.json… [--no-dense] [--baseline EXE]".into());
    }
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    for grid in grids {
        let auto = run_child(&exe, "auto", grid)?;
        let dense_r = if dense {
            Some(run_child(&exe, "dense", grid)?)
        } else {
            None
        };
        // A baseline that fails (e.g. main cannot design the grid) is shown as its error.
        let base = baseline
            .as_ref()
            .map(|b| run_child(b, "auto", grid).map_err(|e| e.replace('\n', " ")));
        println!("\n### {grid}: {}\n", auto.size);
        for (k, v) in &auto.notes {
            println!("- {k}: {v}");
        }
        if let Some(Err(e)) = &base {
            println!("- baseline failed: {e}");
        }
        println!();
        let base = base.and_then(Result::ok);
        print!(
            "| stage | auto (sparse above {} buses) s | CPU s | dense s | dense / auto |",
            sparse::DENSE_MAX_BUSES
        );
        if baseline.is_some() {
            print!(" baseline s | baseline / auto |");
        }
        println!();
        println!(
            "|---|---|---|---|---|{}",
            if baseline.is_some() { "---|---|" } else { "" }
        );
        for stage in STAGES {
            let a = auto.time(stage);
            let d = dense_r.as_ref().and_then(|r| r.time(stage));
            let b = base.as_ref().and_then(|r| r.time(stage));
            if a.is_none() && d.is_none() && b.is_none() {
                continue;
            }
            let c = auto.time(&format!("cpu:{stage}"));
            let c = c.map(|c| format!("{c:.2}")).unwrap_or_else(|| "-".into());
            print!(
                "| {stage} | {} | {c} | {} | {} |",
                show(a),
                show(d),
                ratio(d, a)
            );
            if baseline.is_some() {
                print!(" {} | {} |", show(b), ratio(b, a));
            }
            println!();
        }
        print!(
            "| peak RSS (MB) | {:.1} | - | {} | - |",
            auto.rss_kb as f64 / 1024.0,
            dense_r
                .as_ref()
                .map(|r| format!("{:.1}", r.rss_kb as f64 / 1024.0))
                .unwrap_or_else(|| "-".into())
        );
        if baseline.is_some() {
            print!(
                " {} | - |",
                base.as_ref()
                    .map(|r| format!("{:.1}", r.rss_kb as f64 / 1024.0))
                    .unwrap_or_else(|| "-".into())
            );
        }
        println!();
    }
    Ok(())
}
