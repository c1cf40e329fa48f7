//! Per-step time of the generated controller and of clarabel / OSQP on the same QPs.

use std::hint::black_box;
use std::time::Instant;

use generated::mpc::{self, Controller};
use generated::qp::{self, Real, Workspace};
use generator::grid::Scalar;
use generator::pipeline::{self, Designed};
use nalgebra::DVector;

use crate::Args;
use crate::peers;
use runtime::data::{self, Data, NU, NX};

/// The grid text with the horizon, d_max and (optionally) region_samples replaced.
pub fn variant_grid(
    base: &str,
    horizon: usize,
    d_max: usize,
    region_samples: Option<usize>,
) -> Result<String, String> {
    let mut v: serde_json::Value = serde_json::from_str(base).map_err(|e| e.to_string())?;
    let c = v
        .get_mut("controller")
        .and_then(|c| c.as_object_mut())
        .ok_or("grid has no controller object")?;
    c.insert("horizon".into(), horizon.into());
    let delay = c
        .entry("delay")
        .or_insert_with(|| serde_json::json!({}))
        .as_object_mut()
        .ok_or("controller.delay is not an object")?;
    delay.insert("max_measurement_delay_samples".into(), d_max.into());
    if let Some(r) = region_samples {
        let solver = c
            .entry("solver")
            .or_insert_with(|| serde_json::json!({}))
            .as_object_mut()
            .ok_or("controller.solver is not an object")?;
        solver.insert("region_samples".into(), r.into());
    }
    serde_json::to_string_pretty(&v).map_err(|e| e.to_string())
}

/// region_samples used for a horizon (the default 300 makes the N = 50 design slow).
pub fn region_samples_for(horizon: usize) -> Option<usize> {
    if horizon >= 50 { Some(60) } else { None }
}

/// The variants benchmarked.
pub const HORIZONS: [usize; 3] = [10, 20, 50];
/// d_max values.
pub const DELAYS: [usize; 2] = [5, 0];

/// median, p99, max of nanosecond samples, in µs.
pub fn stats(v: &[u64]) -> (f64, f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    let mut s = v.to_vec();
    s.sort_unstable();
    let q = |p: f64| s[((s.len() - 1) as f64 * p).round() as usize] as f64 / 1e3;
    (q(0.5), q(0.99), s[s.len() - 1] as f64 / 1e3)
}

fn int_stats(v: &[u32]) -> (u32, u32) {
    let mut s = v.to_vec();
    s.sort_unstable();
    (
        s.get(s.len() / 2).copied().unwrap_or(0),
        s.last().copied().unwrap_or(0),
    )
}

/// One solver's samples on one sequence kind.
#[derive(Clone, Debug, Default)]
pub struct Series {
    /// Per-solve wall time, ns.
    pub ns: Vec<u64>,
    /// Iterations.
    pub iters: Vec<u32>,
    /// ũ₀ of every solve, in sequence order (last repetition).
    pub u0: Vec<Vec<f64>>,
    /// Solves not reported optimal.
    pub failures: usize,
}

impl Series {
    /// Record one timed solve.
    fn record(&mut self, dt: std::time::Duration, iterations: u32, ok: bool, u0: Vec<f64>) {
        self.ns.push(dt.as_nanos() as u64);
        self.iters.push(iterations);
        if !ok {
            self.failures += 1;
        }
        self.u0.push(u0);
    }
}

/// The QP parameters: sequences of states p (deviation), each replayed in order.
pub struct Workload {
    /// Name (closed / hard).
    pub name: &'static str,
    /// Sequences; the controller is reset at the start of each.
    pub seqs: Vec<Vec<[f64; NX]>>,
    /// Reset the controller before every step (cold start).
    pub cold: bool,
}

/// The closed loop of the discrete linear model under the f64 controller, from angle
/// perturbations of ±`frac`·δ_max on each machine in turn (measurement age 0).
pub fn closed_loop<const NZ: usize, const NC: usize, const NP: usize>(
    d: &Data<f64, NZ, NC, NP>,
    starts: usize,
    steps: usize,
    perturbation_rad: f64,
) -> Vec<Vec<[f64; NX]>> {
    let mut out = Vec::new();
    let mut ctrl: Box<Controller<f64, NX, NU, NZ, NC, NP>> = Box::default();
    for k in 0..starts {
        ctrl.reset();
        let mut x = [0.0; NX];
        let machine = k % (NX / 2);
        x[machine] = if (k / (NX / 2)).is_multiple_of(2) {
            perturbation_rad
        } else {
            -perturbation_rad
        };
        let mut seq = Vec::with_capacity(steps);
        for _ in 0..steps {
            seq.push(x);
            let mut m = [0.0; NX];
            for i in 0..NX {
                m[i] = d.x_ss[i] + x[i];
            }
            let out = mpc::step(d, &mut ctrl, &m, 0.0, true);
            let mut next = [0.0; NX];
            for (i, n) in next.iter_mut().enumerate() {
                let mut acc = 0.0;
                for (a, xj) in d.a[i].iter().zip(x.iter()) {
                    acc += a * xj;
                }
                for ((b, c), us) in d.b[i].iter().zip(out.command.iter()).zip(d.u_ss.iter()) {
                    acc += b * (c - us);
                }
                *n = acc;
            }
            x = next;
        }
        out.push(seq);
    }
    out
}

/// Working-set size at the f64 generated solver's cold solution of parameter p.
pub fn active_count<const NZ: usize, const NC: usize, const NP: usize>(
    d: &Data<f64, NZ, NC, NP>,
    ws: &mut Workspace<f64, NZ, NC>,
    p: &[f64; NX],
) -> usize {
    let (f, w) = qp_vectors(d, p);
    ws.reset();
    let _ = qp::solve(&d.qp, &f, &w, d.z_lower, d.z_upper, &d.settings, ws);
    ws.active_len()
}

fn qp_vectors<const NZ: usize, const NC: usize, const NP: usize>(
    d: &Data<f64, NZ, NC, NP>,
    p: &[f64; NX],
) -> ([f64; NZ], [f64; NC]) {
    let mut f = [0.0; NZ];
    for (i, fi) in f.iter_mut().enumerate() {
        let acc: f64 = d.f[i].iter().zip(p.iter()).map(|(a, b)| a * b).sum();
        *fi = acc + d.f0[i];
    }
    let mut w = [0.0; NC];
    for (i, wi) in w.iter_mut().enumerate() {
        let acc: f64 = d.s[i].iter().zip(p.iter()).map(|(a, b)| a * b).sum();
        *wi = acc + d.w0[i];
    }
    (f, w)
}

/// The `keep` sampled states (of `samples`) with the largest working set at the solution.
pub fn hard_states<const NZ: usize, const NC: usize, const NP: usize>(
    d: &Data<f64, NZ, NC, NP>,
    grid: &generator::grid::Grid,
    samples: usize,
    keep: usize,
) -> (Vec<[f64; NX]>, f64) {
    let mut ws: Box<Workspace<f64, NZ, NC>> = Box::default();
    let mut scored: Vec<(usize, [f64; NX])> =
        generator::design::sample_region(grid, NX, samples, 0x5EED_BE4C)
            .into_iter()
            .map(|p| {
                let mut a = [0.0; NX];
                for (o, v) in a.iter_mut().zip(p.iter()) {
                    *o = *v;
                }
                (active_count(d, &mut ws, &a), a)
            })
            .collect();
    // Stable: ties keep the sampling order.
    scored.sort_by_key(|s| std::cmp::Reverse(s.0));
    scored.truncate(keep);
    let mean = scored.iter().map(|s| s.0 as f64).sum::<f64>() / scored.len().max(1) as f64;
    (scored.into_iter().map(|s| s.1).collect(), mean)
}

/// Run the generated controller in scalar T over a workload (one repetition).
fn run_generated<T: Real, const NZ: usize, const NC: usize, const NP: usize>(
    d: &Data<T, NZ, NC, NP>,
    ctrl: &mut Controller<T, NX, NU, NZ, NC, NP>,
    x_ss: &[f64; NX],
    u_ss: &[f64; NU],
    work: &Workload,
    series: &mut Series,
) {
    series.u0.clear();
    for seq in &work.seqs {
        ctrl.reset();
        for p in seq {
            if work.cold {
                ctrl.reset();
            }
            let mut m = [T::ZERO; NX];
            for i in 0..NX {
                m[i] = T::from_f64(x_ss[i] + p[i]);
            }
            let t0 = Instant::now();
            let out = mpc::step(d, ctrl, black_box(&m), T::ZERO, true);
            let dt = t0.elapsed();
            let out = black_box(out);
            series.record(
                dt,
                out.iterations,
                out.status.is_optimal(),
                (0..NU).map(|k| out.command[k].to_f64() - u_ss[k]).collect(),
            );
        }
    }
}

/// The f, w of parameter p in f64 (nalgebra), as the peers take them.
fn peer_vectors(designed: &Designed, p: &[f64; NX]) -> (DVector<f64>, DVector<f64>) {
    let pv = DVector::from_column_slice(p);
    let qp = &designed.design.qp;
    (qp.linear_term(&pv), qp.rhs(&pv))
}

fn run_clarabel_persistent(
    designed: &Designed,
    solver: &mut peers::ClarabelPersistent,
    work: &Workload,
    series: &mut Series,
) {
    series.u0.clear();
    for seq in &work.seqs {
        for p in seq {
            let (f, w) = peer_vectors(designed, p);
            let f: Vec<f64> = f.iter().copied().collect();
            let b = solver.b_of(&w);
            let t0 = Instant::now();
            let s = solver.solve(black_box(&f), black_box(&b));
            let dt = t0.elapsed();
            series.record(dt, s.iterations, s.ok, s.u0);
        }
    }
}

fn run_clarabel_dense(designed: &Designed, work: &Workload, series: &mut Series) {
    series.u0.clear();
    for seq in &work.seqs {
        for p in seq {
            let (f, w) = peer_vectors(designed, p);
            let t0 = Instant::now();
            let s = peers::clarabel_dense(&designed.design, black_box(&f), black_box(&w));
            let dt = t0.elapsed();
            series.record(dt, s.iterations, s.ok, s.u0);
        }
    }
}

#[cfg(feature = "osqp")]
fn run_osqp(designed: &Designed, work: &Workload, series: &mut Series) -> Result<(), String> {
    series.u0.clear();
    for seq in &work.seqs {
        // A fresh problem per sequence (setup not timed), warm-started along it.
        let mut solver = peers::Osqp::new(&designed.design)?;
        for p in seq {
            if work.cold {
                solver.cold();
            }
            let (f, w) = peer_vectors(designed, p);
            let f: Vec<f64> = f.iter().copied().collect();
            let u = solver.upper_of(&w);
            let t0 = Instant::now();
            let s = solver.solve(black_box(&f), black_box(&u));
            let dt = t0.elapsed();
            series.record(dt, s.iterations, s.ok, s.u0);
        }
    }
    Ok(())
}

/// The solvers of a run, in their base order (rotated every repetition).
const SOLVERS: &[&str] = &[
    "generated f64",
    "generated f32",
    "clarabel (setup once)",
    "clarabel (dense_qp::solve)",
    #[cfg(feature = "osqp")]
    "osqp 0.6",
];

fn max_abs_diff(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    a.iter()
        .zip(b.iter())
        .flat_map(|(x, y)| x.iter().zip(y.iter()).map(|(p, q)| (p - q).abs()))
        .fold(0.0, |m, d| {
            if m.is_nan() || d.is_nan() {
                f64::NAN
            } else {
                m.max(d)
            }
        })
}

/// One variant's result line per solver and workload.
pub struct Line {
    /// Variant label.
    pub variant: String,
    /// Workload name.
    pub workload: &'static str,
    /// Solver name.
    pub solver: &'static str,
    /// median, p99, max, µs.
    pub t: (f64, f64, f64),
    /// Iterations median, max.
    pub it: (u32, u32),
    /// Failures.
    pub failures: usize,
    /// Solves.
    pub solves: usize,
    /// max |ũ₀ − ũ₀(clarabel)|.
    pub du: f64,
    /// Median ratio to generated f64 and f32.
    pub ratio: (f64, f64),
}

/// Footprint of one variant.
pub struct Footprint {
    /// Variant label.
    pub variant: String,
    /// NZ, NC, NP.
    pub dims: (usize, usize, usize),
    /// Constants f64, f32.
    pub constants: (usize, usize),
    /// size_of Controller f64, f32.
    pub state: (usize, usize),
    /// The generator's own state_bytes prediction f64, f32.
    pub predicted_state: (usize, usize),
    /// Iteration cap.
    pub cap: u32,
}

/// Everything measured for one variant with const sizes NZ, NC, NP.
fn variant<const NZ: usize, const NC: usize, const NP: usize>(
    designed: &Designed,
    label: &str,
    args: &Args,
    footprint_only: bool,
    lines: &mut Vec<Line>,
) -> Result<Footprint, String> {
    let d64 = data::build::<f64, NZ, NC, NP>(designed, Scalar::F64)?;
    let d32 = data::build::<f32, NZ, NC, NP>(designed, Scalar::F32)?;
    let fp = Footprint {
        variant: label.to_string(),
        dims: (NZ, NC, NP),
        constants: (
            data::constant_bytes(8, NZ, NC, NP),
            data::constant_bytes(4, NZ, NC, NP),
        ),
        state: (
            std::mem::size_of::<Controller<f64, NX, NU, NZ, NC, NP>>(),
            std::mem::size_of::<Controller<f32, NX, NU, NZ, NC, NP>>(),
        ),
        predicted_state: (
            pipeline::state_bytes(designed, Scalar::F64),
            pipeline::state_bytes(designed, Scalar::F32),
        ),
        cap: designed.cap.cap,
    };
    if footprint_only {
        return Ok(fp);
    }
    let (starts, steps, samples, keep, reps) = if args.quick {
        (4, 60, 200, 20, 2)
    } else {
        (8, 100, 1000, 60, 3)
    };
    let reps = args.reps.unwrap_or(reps);
    let angle = designed
        .design
        .grid
        .controller
        .constraints
        .angle_max_rad
        .unwrap_or(0.5);
    let closed = closed_loop(d64, starts, steps, 0.9 * angle);
    let (hard, mean_active) = hard_states(d64, &designed.design.grid, samples, keep);
    let mut ws: Box<Workspace<f64, NZ, NC>> = Box::default();
    let closed_active: Vec<usize> = closed
        .iter()
        .flatten()
        .map(|p| active_count(d64, &mut ws, p))
        .collect();
    let closed_mean = closed_active.iter().sum::<usize>() as f64 / closed_active.len() as f64;
    let closed_max = closed_active.iter().copied().max().unwrap_or(0);
    let works = [
        Workload {
            name: "closed",
            seqs: closed,
            cold: false,
        },
        Workload {
            name: "hard",
            seqs: vec![hard],
            cold: true,
        },
    ];
    println!(
        "\n### {label} (NZ = {NZ}, NC = {NC}, NP = {NP}, iteration cap {})\n",
        designed.cap.cap
    );
    println!(
        "closed: {starts} runs × {steps} steps from θ_i = ±{:.2} rad, warm-started; working set at the solution: mean {closed_mean:.1}, max {closed_max}.  \nhard: the {keep} of {samples} sampled states with the largest working set (mean {mean_active:.1}), each solved cold.  \n{reps} repetitions, solver order rotated every repetition.\n",
        0.9 * angle
    );
    let x_ss: [f64; NX] = *d64.x_ss;
    let u_ss: [f64; NU] = *d64.u_ss;
    let mut c64: Box<Controller<f64, NX, NU, NZ, NC, NP>> = Box::default();
    let mut c32: Box<Controller<f32, NX, NU, NZ, NC, NP>> = Box::default();
    let mut cl = peers::ClarabelPersistent::new(&designed.design)?;
    println!(
        "| workload | solver | median µs | p99 µs | max µs | × gen f64 (median) | × gen f32 (median) | iters median / max | max abs(ũ₀ − clarabel) | not optimal |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for work in &works {
        let mut series: Vec<Series> = vec![Series::default(); SOLVERS.len()];
        for rep in 0..reps {
            for k in 0..SOLVERS.len() {
                let s = (k + rep) % SOLVERS.len();
                let out = &mut series[s];
                match s {
                    0 => run_generated(d64, &mut c64, &x_ss, &u_ss, work, out),
                    1 => run_generated(d32, &mut c32, &x_ss, &u_ss, work, out),
                    2 => run_clarabel_persistent(designed, &mut cl, work, out),
                    3 => run_clarabel_dense(designed, work, out),
                    #[cfg(feature = "osqp")]
                    4 => run_osqp(designed, work, out)?,
                    _ => {}
                }
            }
        }
        let med = |s: &Series| stats(&s.ns).0;
        let (g64, g32) = (med(&series[0]), med(&series[1]));
        let reference = series[2].u0.clone();
        for (s, name) in series.iter().zip(SOLVERS.iter()) {
            let t = stats(&s.ns);
            let it = int_stats(&s.iters);
            let du = max_abs_diff(&s.u0, &reference);
            let solves_per_rep = s.ns.len() / reps.max(1);
            let line = Line {
                variant: label.to_string(),
                workload: work.name,
                solver: name,
                t,
                it,
                failures: s.failures / reps.max(1),
                solves: solves_per_rep,
                du,
                ratio: (t.0 / g64, t.0 / g32),
            };
            println!(
                "| {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {} / {} | {:.1e} | {} / {} |",
                line.workload,
                line.solver,
                t.0,
                t.1,
                t.2,
                line.ratio.0,
                line.ratio.1,
                it.0,
                it.1,
                du,
                line.failures,
                line.solves
            );
            lines.push(line);
        }
    }
    Ok(fp)
}

/// Dispatch a design to the const sizes computed by hand for the shipped grid.
macro_rules! sized {
    ($designed:expr, $label:expr, $args:expr, $fp_only:expr, $lines:expr; $( ($nz:literal, $nc:literal, $np:literal) ),* ) => {{
        let qp = &$designed.design.qp;
        let key = (qp.nz, qp.nc(), $designed.design.discrete.a_pow.len());
        match key {
            $( ($nz, $nc, $np) => variant::<$nz, $nc, $np>(&$designed, $label, $args, $fp_only, $lines), )*
            other => Err(format!("no bench instance for (NZ, NC, NP) = {other:?}: add it to the sized! list")),
        }
    }};
}

/// Design (timed) one variant.
pub fn design_variant(base: &str, horizon: usize, d_max: usize) -> Result<(Designed, f64), String> {
    let text = variant_grid(base, horizon, d_max, region_samples_for(horizon))?;
    let t0 = Instant::now();
    let designed = pipeline::design(&text).map_err(|e| e.to_string())?;
    Ok((designed, t0.elapsed().as_secs_f64()))
}

/// Entry point of the default mode and of `--footprint`.
pub fn run(args: &Args) -> Result<(), String> {
    let base = std::fs::read_to_string(&args.grid).map_err(|e| format!("{}: {e}", args.grid))?;
    let mut lines = Vec::new();
    let mut fps = Vec::new();
    println!(
        "# generated controller benchmark ({}{})",
        if args.quick { "quick" } else { "full" },
        if cfg!(feature = "osqp") {
            ", with osqp"
        } else {
            ", without osqp (build with --features osqp)"
        }
    );
    println!(
        "clarabel tolerance {:e} (gap abs/rel, feasibility, kt ratio); generated solver tolerances: the emitted ones (f64: 1e-9 primal; f32: 1e-5).",
        peers::CLARABEL_TOL
    );
    #[cfg(feature = "osqp")]
    println!(
        "osqp: eps_abs = eps_rel = {:e}, max_iter {}, polishing on, warm start along each sequence (cold on `hard`); a solve that hits max_iter counts as not optimal (its iterate is still compared).",
        peers::OSQP_EPS,
        peers::OSQP_MAX_ITER
    );
    for horizon in HORIZONS {
        if args.only_horizon.is_some_and(|h| h != horizon) {
            continue;
        }
        for d_max in DELAYS {
            let (designed, secs) = design_variant(&base, horizon, d_max)?;
            let label = format!("N = {horizon}, d_max = {d_max}");
            eprintln!("designed {label} in {secs:.1} s");
            let fp = sized!(designed, &label, args, args.footprint, &mut lines;
                (41, 80, 6), (41, 80, 1), (81, 160, 6), (81, 160, 1), (201, 400, 6), (201, 400, 1))?;
            fps.push(fp);
        }
    }
    println!("\n## Footprint\n");
    println!(
        "| variant | NZ | NC | NP | constants f64 (B) | constants f32 (B) | Controller f64 size_of (B) | Controller f32 size_of (B) | generator's state_bytes f64 / f32 | iteration cap |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for f in &fps {
        println!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} / {} | {} |",
            f.variant,
            f.dims.0,
            f.dims.1,
            f.dims.2,
            f.constants.0,
            f.constants.1,
            f.state.0,
            f.state.1,
            f.predicted_state.0,
            f.predicted_state.1,
            f.cap
        );
    }
    if !lines.is_empty() {
        println!("\n## Summary: median step time (µs) and ratios to the generated controller\n");
        println!(
            "| variant | workload | gen f64 | gen f32 | gen iters med/max | clarabel (setup once) | × f64 | clarabel dense_qp | × f64 | osqp | × f64 | max abs(ũ₀ gen f64 − clarabel) |"
        );
        println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
        let mut k = 0;
        while k < lines.len() {
            let group: Vec<&Line> = lines[k..]
                .iter()
                .take_while(|l| l.variant == lines[k].variant && l.workload == lines[k].workload)
                .collect();
            let get = |name: &str| group.iter().find(|l| l.solver.starts_with(name));
            let cell = |name: &str| match get(name) {
                Some(l) => format!("{:.1} | {:.1}", l.t.0, l.ratio.0),
                None => "n/a | n/a".into(),
            };
            let g64 = get("generated f64");
            println!(
                "| {} | {} | {:.2} | {:.2} | {} | {} | {} | {} | {:.1e} |",
                lines[k].variant,
                lines[k].workload,
                g64.map(|l| l.t.0).unwrap_or(f64::NAN),
                get("generated f32").map(|l| l.t.0).unwrap_or(f64::NAN),
                g64.map(|l| format!("{} / {}", l.it.0, l.it.1))
                    .unwrap_or_default(),
                cell("clarabel (setup"),
                cell("clarabel (dense"),
                cell("osqp"),
                g64.map(|l| l.du).unwrap_or(f64::NAN)
            );
            k += group.len().max(1);
        }
    }
    Ok(())
}
