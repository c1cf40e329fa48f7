//! The link-count sweep (issue 11, item 3): for every grid of a spec (IEEE 39 and IEEE 68
//! with 2–5 links, `scenarios/links_sweep/`), the design with its defaults, then the
//! generated MPC (`generated::mpc::step` on the design's constants, `runtime::sizes`) and
//! open loop (u = u_ss) in closed loop against the nonlinear plant through the spec's bus
//! fault; one table row per grid.
//!
//! ```sh
//! cargo run -p runtime --release --bin links_sweep -- scenarios/links_sweep/sweep.json --out DIR [--figures CASE]
//! ```
//!
//! Writes `DIR/table.md` (also printed) and `DIR/results.json`; with `--figures CASE` (a
//! case's `name`) also that case's traces (`DIR/CASE/{mpc,open_loop}.csv`) and figures
//! (`DIR/CASE/angles_mpc.png`, `angles_open_loop.png`, `dc_voltage.png`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use runtime::metrics::{self, Metrics};
use runtime::plot::{self, Chart, Series};
use runtime::scenario::{ControllerChoice, Fault, MeasurementSpec, Scenario};
use runtime::sim::Trace;
use runtime::sweep::{Criterion, judge};

/// The sweep's spec.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Spec {
    /// Simulated time of each run, s.
    duration_s: f64,
    /// Constant measurement delay, s.
    delay_s: f64,
    /// Fault start, s.
    fault_start_s: f64,
    /// The grids.
    cases: Vec<Case>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Case {
    /// Name in the table.
    name: String,
    /// grid.json, relative to the spec's folder.
    grid: String,
    /// The faulted bus (id).
    fault_bus: u32,
    /// Fault duration (clearing time), s.
    clearing_s: f64,
}

/// One controller's run.
#[derive(Debug, Serialize)]
struct Run {
    /// max |θ_i − θ_ss,i| over machines and samples, rad.
    peak_angle_rad: f64,
    /// max over machines of |θ_i − θ_ss,i| at the end, rad.
    final_angle_rad: f64,
    /// max over samples of the angles relative to the centre of inertia (COI), minus
    /// their value at the operating point, rad (`runtime::sweep::judge`).
    peak_coi_angle_rad: f64,
    /// The same over the last second of the run, rad.
    final_coi_angle_rad: f64,
    /// |COI speed| over the last second, rad/s.
    final_coi_speed_rad_s: f64,
    /// Whether `runtime::sweep::judge` counts the run as survived (default criterion).
    survived: bool,
    /// min and max over links and samples of U_DC / U_DC,ref.
    dc_voltage_rel: (f64, f64),
    /// The run's metrics (statuses, iterations, trips, …).
    metrics: Metrics,
}

#[derive(Debug, Serialize)]
struct Row {
    name: String,
    links: usize,
    nx: usize,
    nu: usize,
    nz: usize,
    nc: usize,
    design_wall_s: f64,
    iteration_cap: u32,
    fault_bus: u32,
    clearing_s: f64,
    mpc: Run,
    open_loop: Run,
}

fn last_second(t: &Trace) -> Trace {
    let end = t.rows.last().map_or(0.0, |r| r.t_s);
    let mut out = t.clone();
    out.rows.retain(|r| r.t_s >= end - 1.0 - 1e-9);
    out
}

fn summarise(design: &generator::design::Design, t: &Trace) -> Run {
    let c = Criterion::default();
    let whole = judge(design, t, &c);
    let tail = judge(design, &last_second(t), &c);
    let ng = t.x_ss.len() / 2;
    let final_angle_rad = (0..ng)
        .map(|i| (t.x_final[i] - t.x_ss[i]).abs())
        .fold(0.0, f64::max);
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for r in &t.rows {
        for (u, l) in r.u_dc_pu.iter().zip(&design.dc) {
            let rel = u / l.u_ref_pu;
            lo = lo.min(rel);
            hi = hi.max(rel);
        }
    }
    let m = metrics::metrics(t);
    Run {
        peak_angle_rad: m.max_angle_deviation_rad,
        final_angle_rad,
        peak_coi_angle_rad: whole.max_relative_angle_rad,
        final_coi_angle_rad: tail.max_relative_angle_rad,
        final_coi_speed_rad_s: whole.final_coi_speed_rad_s,
        survived: whole.survived,
        dc_voltage_rel: (lo, hi),
        metrics: m,
    }
}

fn scenario(spec: &Spec, case: &Case, controller: ControllerChoice) -> Scenario {
    Scenario {
        name: format!("{}_{:?}", case.name, controller),
        duration_s: spec.duration_s,
        initial: Default::default(),
        controller,
        design: Default::default(),
        measurement: MeasurementSpec {
            delay_s: spec.delay_s,
            ..Default::default()
        },
        faults: vec![Fault::BusFault {
            bus: case.fault_bus,
            start_s: spec.fault_start_s,
            duration_s: case.clearing_s,
            r_pu: 0.0,
            x_pu: 0.001,
        }],
        plant_step_s: 0.001,
        pmu: None,
    }
}

fn trips(r: &Run) -> String {
    if r.metrics.dc_trips.is_empty() {
        return "none".into();
    }
    r.metrics
        .dc_trips
        .iter()
        .map(|e| format!("{} {} {:.3} s", e.link, e.kind, e.t_s))
        .collect::<Vec<_>>()
        .join("; ")
}

fn statuses(r: &Run) -> String {
    r.metrics
        .status_counts
        .iter()
        .map(|(k, v)| format!("{v} {k}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn table(spec: &Spec, rows: &[Row]) -> String {
    let mut s = format!(
        "Fault at the bus shown, cleared after the time shown, at {} s; measurement delay {} s; {} s runs. Angles: peak and final |θ − θ_ss| (absolute) and, in brackets, relative to the centre of inertia; MPC / open loop.\n\n",
        spec.fault_start_s, spec.delay_s, spec.duration_s
    );
    s += "| grid | links | NX | NU | NZ | NC | design (wall) s | cap | fault | peak angle rad MPC / OL | final angle rad MPC / OL | U_DC/U_ref min–max MPC | OL | trips MPC | trips OL | MPC statuses | MPC iterations median / max |\n";
    s += "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for r in rows {
        let (m, o) = (&r.mpc, &r.open_loop);
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | {:.1} | {} | bus {}, {} ms | {:.3} ({:.3}) / {:.3} ({:.3}) | {:.3} ({:.3}) / {:.3} ({:.3}) | {:.3}–{:.3} | {:.3}–{:.3} | {} | {} | {} | {} / {} |\n",
            r.name,
            r.links,
            r.nx,
            r.nu,
            r.nz,
            r.nc,
            r.design_wall_s,
            r.iteration_cap,
            r.fault_bus,
            (r.clearing_s * 1000.0).round(),
            m.peak_angle_rad,
            m.peak_coi_angle_rad,
            o.peak_angle_rad,
            o.peak_coi_angle_rad,
            m.final_angle_rad,
            m.final_coi_angle_rad,
            o.final_angle_rad,
            o.final_coi_angle_rad,
            m.dc_voltage_rel.0,
            m.dc_voltage_rel.1,
            o.dc_voltage_rel.0,
            o.dc_voltage_rel.1,
            trips(m),
            trips(o),
            statuses(m),
            m.metrics.median_iterations,
            m.metrics.max_iterations,
        );
    }
    s
}

fn angle_chart(title: String, t: &Trace) -> Chart {
    let ng = t.x_ss.len() / 2;
    Chart {
        title,
        x_label: "time (s)".into(),
        y_label: "θ − θ_ss (rad)".into(),
        series: (0..ng)
            .map(|i| Series {
                label: format!("θ{}", i + 1),
                points: t.rows.iter().map(|r| (r.t_s, r.x[i] - t.x_ss[i])).collect(),
                dashed: false,
                colour: i,
            })
            .collect(),
    }
}

fn figures(dir: &Path, case: &Case, mpc: &Trace, ol: &Trace, ids: &[String]) -> Result<()> {
    std::fs::create_dir_all(dir)?;
    std::fs::write(dir.join("mpc.csv"), metrics::csv(mpc))?;
    std::fs::write(dir.join("open_loop.csv"), metrics::csv(ol))?;
    let what = format!(
        "{}: fault at bus {}, {} ms",
        case.name,
        case.fault_bus,
        (case.clearing_s * 1000.0).round()
    );
    plot::draw(
        &angle_chart(format!("{what}, generated MPC"), mpc),
        &dir.join("angles_mpc.png"),
    )?;
    plot::draw(
        &angle_chart(format!("{what}, open loop"), ol),
        &dir.join("angles_open_loop.png"),
    )?;
    let mut series = Vec::new();
    for (t, name, dashed) in [(mpc, "MPC", false), (ol, "open loop", true)] {
        for (l, id) in ids.iter().enumerate() {
            series.push(Series {
                label: format!("{id} {name}"),
                points: t
                    .rows
                    .iter()
                    .filter_map(|r| r.u_dc_pu.get(l).map(|u| (r.t_s, *u)))
                    .collect(),
                dashed,
                colour: l,
            });
        }
    }
    plot::draw(
        &Chart {
            title: format!("{what}: DC voltages (MPC solid, open loop dashed)"),
            x_label: "time (s)".into(),
            y_label: "U_DC (pu)".into(),
            series,
        },
        &dir.join("dc_voltage.png"),
    )?;
    Ok(())
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: links_sweep SPEC.json --out DIR [--figures CASE]";
    let mut spec_path = None;
    let mut out = None;
    let mut fig_case = None;
    let mut it = args.into_iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--out" => out = it.next().map(PathBuf::from),
            "--figures" => fig_case = it.next(),
            s if s.starts_with('-') => bail!("{usage}"),
            _ => spec_path = Some(PathBuf::from(a)),
        }
    }
    let (Some(spec_path), Some(out)) = (spec_path, out) else {
        bail!("{usage}")
    };
    let text = std::fs::read_to_string(&spec_path)
        .with_context(|| format!("cannot read {}", spec_path.display()))?;
    let spec: Spec = serde_json::from_str(&text)
        .with_context(|| format!("{}: invalid spec", spec_path.display()))?;
    let base = spec_path.parent().unwrap_or(Path::new("."));
    let mut rows = Vec::new();
    for case in &spec.cases {
        let grid_path = base.join(&case.grid);
        let grid_text = std::fs::read_to_string(&grid_path)
            .with_context(|| format!("cannot read {}", grid_path.display()))?;
        let t0 = Instant::now();
        let (designed, overridden) = runtime::design_for(&grid_text, &Default::default())
            .with_context(|| format!("{}: design", case.name))?;
        let design_wall_s = t0.elapsed().as_secs_f64();
        let d = &designed.design;
        let mut traces = Vec::new();
        for c in [ControllerChoice::Mpc, ControllerChoice::OpenLoop] {
            let (trace, _) =
                runtime::run_designed(&grid_text, &designed, overridden, &scenario(&spec, case, c))
                    .with_context(|| format!("{}: {c:?}", case.name))?;
            traces.push(trace);
        }
        let (Some(ol), Some(mpc)) = (traces.pop(), traces.pop()) else {
            bail!("{}: missing run", case.name)
        };
        let row = Row {
            name: case.name.clone(),
            links: d.dc.len(),
            nx: d.qp.nx,
            nu: d.qp.nu,
            nz: d.qp.nz,
            nc: d.qp.nc(),
            design_wall_s,
            iteration_cap: designed.cap.cap,
            fault_bus: case.fault_bus,
            clearing_s: case.clearing_s,
            mpc: summarise(d, &mpc),
            open_loop: summarise(d, &ol),
        };
        eprintln!(
            "{}: design {:.1} s; MPC peak {:.3} rad final {:.3} rad; open loop peak {:.3} final {:.3}",
            case.name,
            design_wall_s,
            row.mpc.peak_angle_rad,
            row.mpc.final_angle_rad,
            row.open_loop.peak_angle_rad,
            row.open_loop.final_angle_rad
        );
        if fig_case.as_deref() == Some(case.name.as_str()) {
            let ids: Vec<String> = d.dc.iter().map(|l| l.id.clone()).collect();
            figures(&out.join(&case.name), case, &mpc, &ol, &ids)?;
        }
        rows.push(row);
    }
    std::fs::create_dir_all(&out)?;
    let md = table(&spec, &rows);
    std::fs::write(out.join("table.md"), &md)?;
    std::fs::write(
        out.join("results.json"),
        serde_json::to_string_pretty(&rows)?,
    )?;
    print!("{md}");
    Ok(())
}
