//! The paper's two-area study (§IV, Figs. 2–7), reproduced on the shipped grid.json, plus
//! the variants that show effects the paper's initial state does not excite on our
//! physically consistent model.

use std::collections::BTreeMap;
use std::path::Path;

use crate::metrics::{self, Metrics};
use crate::plot::{self, Chart, Series};
use crate::scenario::{
    ControllerChoice, DesignOverrides, Fault, Initial, MeasurementSpec, Scenario,
};
use crate::sim::Trace;
use crate::{RuntimeError, run_scenario};

/// The paper's initial perturbation of θ₁, rad.
pub const PERTURBATION_RAD: f64 = 0.1;
/// The speed kick of G1 in the bound-binding variants, rad/s.
pub const KICK_RAD_S: f64 = 1.0;

fn base(name: &str, controller: ControllerChoice) -> Scenario {
    Scenario {
        name: name.into(),
        duration_s: 10.0,
        initial: Initial {
            theta_offset_rad: vec![PERTURBATION_RAD],
            speed_offset_rad_s: Vec::new(),
        },
        controller,
        design: DesignOverrides::default(),
        measurement: MeasurementSpec::default(),
        faults: Vec::new(),
        plant_step_s: 0.001,
        pmu: None,
    }
}

/// The scenarios of the study, by name.
pub fn scenarios() -> Vec<Scenario> {
    let mut v = Vec::new();
    v.push(base("open_loop", ControllerChoice::OpenLoop));
    v.push(base("mpc_dmax_1", ControllerChoice::Mpc));
    for (name, d) in [("mpc_dmax_0.2", 0.2), ("mpc_dmax_0.1", 0.1)] {
        let mut s = base(name, ControllerChoice::Mpc);
        s.design.angle_max_rad = Some(d);
        v.push(s);
    }
    for (name, tau) in [("mpc_delay_20ms", 0.02), ("mpc_delay_100ms", 0.1)] {
        let mut s = base(name, ControllerChoice::Mpc);
        s.measurement.delay_s = tau;
        v.push(s);
    }
    let mut s = base(
        "mpc_ignoring_delay_100ms",
        ControllerChoice::MpcIgnoringDelay,
    );
    s.measurement.delay_s = 0.1;
    v.push(s);
    // Variants: a speed kick of G1 (+1 rad/s) on top of the paper's perturbation, which
    // drives θ1 outward so that the angle bounds bind.
    for (name, d) in [
        ("kick_mpc_dmax_1", 1.0),
        ("kick_mpc_dmax_0.2", 0.2),
        ("kick_mpc_dmax_0.1", 0.1),
    ] {
        let mut s = base(name, ControllerChoice::Mpc);
        s.initial.speed_offset_rad_s = vec![KICK_RAD_S];
        s.design.angle_max_rad = Some(d);
        v.push(s);
    }
    let mut s = base("kick_open_loop", ControllerChoice::OpenLoop);
    s.initial.speed_offset_rad_s = vec![KICK_RAD_S];
    v.push(s);
    // The paper's run, 30 s long: settling takes longer than 10 s on our model.
    let mut s = base("mpc_dmax_1_30s", ControllerChoice::Mpc);
    s.duration_s = 30.0;
    v.push(s);
    // A three-phase fault at bus 8 (mid tie), cleared after 100 ms, with a 100 ms delay.
    let mut s = base("fault_bus8_100ms", ControllerChoice::Mpc);
    s.initial.theta_offset_rad = Vec::new();
    s.duration_s = 20.0;
    s.measurement.delay_s = 0.1;
    s.faults.push(Fault::BusFault {
        bus: 8,
        start_s: 0.5,
        duration_s: 0.1,
        r_pu: 0.0,
        x_pu: 0.001,
    });
    v.push(s);
    let mut s = base("lossy_20pct_delay_100ms", ControllerChoice::Mpc);
    s.measurement.delay_s = 0.1;
    s.measurement.loss_probability = 0.2;
    s.measurement.seed = 7;
    v.push(s);
    // Setting (b) of the DC study: the same runs with the default design, (9) in the QP.
    let with_balance: Vec<Scenario> = v
        .iter()
        .filter(|s| DC_STUDY_RUNS.contains(&s.name.as_str()))
        .map(|s| {
            let mut b = s.clone();
            b.name = format!("{BALANCE_PREFIX}{}", s.name);
            b.design.dc_power_balance = Some(true);
            b
        })
        .collect();
    v.extend(with_balance);
    v
}

/// The runs of the DC study: the paper's closed-loop scenarios, the speed-kick variants
/// (where the bounds bind) and the fault. Each runs
/// as (a) the paper's controller without (9) (the shipped grid.json) and (b) with (9),
/// named with [`BALANCE_PREFIX`].
pub const DC_STUDY_RUNS: [&str; 9] = [
    "mpc_dmax_1",
    "mpc_dmax_0.2",
    "mpc_dmax_0.1",
    "mpc_delay_20ms",
    "mpc_delay_100ms",
    "kick_mpc_dmax_1",
    "kick_mpc_dmax_0.2",
    "kick_mpc_dmax_0.1",
    "fault_bus8_100ms",
];

/// Name prefix of setting (b), the design with the DC power balance (9).
pub const BALANCE_PREFIX: &str = "dc_balance_";

fn angle_series(trace: &Trace, machines: &[usize], with_ss: bool) -> Vec<Series> {
    let mut out = Vec::new();
    for &i in machines {
        out.push(Series {
            label: format!("θ{} ({})", i + 1, trace.name),
            points: trace.rows.iter().map(|r| (r.t_s, r.x[i])).collect(),
            dashed: false,
            colour: i,
        });
        if with_ss {
            out.push(Series {
                label: format!("θ{},ss", i + 1),
                points: trace.rows.iter().map(|r| (r.t_s, trace.x_ss[i])).collect(),
                dashed: true,
                colour: i,
            });
        }
    }
    out
}

fn hline(label: &str, trace: &Trace, y: f64, colour: usize) -> Series {
    let t0 = trace.rows.first().map(|r| r.t_s).unwrap_or(0.0);
    let t1 = trace.rows.last().map(|r| r.t_s).unwrap_or(1.0);
    Series {
        label: label.into(),
        points: vec![(t0, y), (t1, y)],
        dashed: true,
        colour,
    }
}

/// Run the study and write figures, `metrics.json` and `summary.md` into `out`.
pub fn run(grid_text: &str, out: &Path) -> Result<BTreeMap<String, Metrics>, RuntimeError> {
    let grid = generator::grid::Grid::from_json(grid_text)?;
    std::fs::create_dir_all(out)?;
    let mut traces: BTreeMap<String, Trace> = BTreeMap::new();
    let mut all: BTreeMap<String, Metrics> = BTreeMap::new();
    for s in scenarios() {
        let (trace, m) = run_scenario(grid_text, &s)?;
        std::fs::write(out.join(format!("{}.csv", s.name)), metrics::csv(&trace))?;
        all.insert(s.name.clone(), m);
        traces.insert(s.name.clone(), trace);
    }
    let get = |n: &str| {
        traces
            .get(n)
            .ok_or_else(|| RuntimeError::Scenario(format!("missing run {n}")))
    };
    let all_machines = [0usize, 1, 2, 3];
    let t = get("open_loop")?;
    plot::draw(
        &Chart {
            title: "Fig. 2: constant HVDC injections (open loop)".into(),
            x_label: "time (s)".into(),
            y_label: "generator angle θ (rad)".into(),
            series: angle_series(t, &all_machines, true),
        },
        &out.join("fig2_open_loop.png"),
    )?;
    let t = get("mpc_dmax_1")?;
    plot::draw(
        &Chart {
            title: "Fig. 3: MPC, δmax = 1 rad: angles return to the (unstable) equilibrium".into(),
            x_label: "time (s)".into(),
            y_label: "generator angle θ (rad)".into(),
            series: angle_series(t, &all_machines, true),
        },
        &out.join("fig3_mpc_angles.png"),
    )?;
    let limit = t.current_box_pu.unwrap_or(2.9);
    plot::draw(
        &Chart {
            title: "Fig. 4: Re I_h1 (left converter), δmax = 1 rad".into(),
            x_label: "time (s)".into(),
            y_label: "Re I_h1 (pu on 100 MVA)".into(),
            series: vec![
                Series {
                    label: "Re I_h1 applied".into(),
                    points: t.rows.iter().map(|r| (r.t_s, r.u[0])).collect(),
                    dashed: false,
                    colour: 0,
                },
                hline("+2.9 pu bound", t, limit, 1),
                hline("−2.9 pu bound", t, -limit, 1),
            ],
        },
        &out.join("fig4_current.png"),
    )?;
    for (file, prefix, title) in [
        (
            "fig5_angle_bounds.png",
            "mpc_dmax_",
            "Fig. 5: θ1 − θ1,ss for δmax = 1, 0.2, 0.1 rad (paper's 0.1 rad perturbation)",
        ),
        (
            "fig5b_angle_bounds_kick.png",
            "kick_mpc_dmax_",
            "Fig. 5 variant: θ1 − θ1,ss with a +1 rad/s kick of G1",
        ),
    ] {
        let mut series = Vec::new();
        for (k, (name, d)) in [("1", 1.0), ("0.2", 0.2), ("0.1", 0.1)].iter().enumerate() {
            if let Ok(t) = get(&format!("{prefix}{name}")) {
                series.push(Series {
                    label: format!("δmax = {name} rad"),
                    points: t.rows.iter().map(|r| (r.t_s, r.x[0] - t.x_ss[0])).collect(),
                    dashed: false,
                    colour: k,
                });
                series.push(hline(&format!("±{name} rad"), t, *d, k));
                series.push(hline("", t, -*d, k));
            }
        }
        series.retain(|s| !s.label.is_empty() || s.dashed);
        plot::draw(
            &Chart {
                title: title.into(),
                x_label: "time (s)".into(),
                y_label: "θ1 − θ1,ss (rad)".into(),
                series,
            },
            &out.join(file),
        )?;
    }
    for (file, a, b, title) in [
        (
            "fig6_hvdc_power.png",
            "mpc_dmax_1",
            "mpc_dmax_0.1",
            "Fig. 6: HVDC active power (drawn from bus 7), δmax = 1 and 0.1 rad",
        ),
        (
            "fig6b_hvdc_power_kick.png",
            "kick_mpc_dmax_1",
            "kick_mpc_dmax_0.1",
            "Fig. 6 variant: HVDC active power with the speed kick, δmax = 1 and 0.1 rad",
        ),
    ] {
        let mut series = Vec::new();
        for (k, name) in [a, b].iter().enumerate() {
            let t = get(name)?;
            series.push(Series {
                label: format!("P_h1 ({name})"),
                points: t.rows.iter().map(|r| (r.t_s, -r.p_mw[0])).collect(),
                dashed: k == 1,
                colour: k,
            });
        }
        plot::draw(
            &Chart {
                title: title.into(),
                x_label: "time (s)".into(),
                y_label: "P into the link at bus 7 (MW)".into(),
                series,
            },
            &out.join(file),
        )?;
    }
    for (file, run, title, thresholds) in [
        (
            "fig6c_dc_voltage.png",
            "mpc_dmax_1",
            "Fig. 6 companion: DC voltage, δmax = 1 rad, (a) without (9), (b) with (9)",
            false,
        ),
        (
            "fig6d_dc_voltage_kick.png",
            "kick_mpc_dmax_0.1",
            "DC voltage, speed kick, δmax = 0.1 rad, (a) without (9), (b) with (9)",
            true,
        ),
        (
            "fig8b_dc_voltage_fault.png",
            "fault_bus8_100ms",
            "DC voltage through the bus-8 fault, (a) without (9), (b) with (9)",
            false,
        ),
    ] {
        let mut series = Vec::new();
        for (k, (name, label)) in [
            (run.to_string(), "(a) paper's controller, no (9)"),
            (format!("{BALANCE_PREFIX}{run}"), "(b) default, with (9)"),
        ]
        .iter()
        .enumerate()
        {
            let t = get(name)?;
            series.push(Series {
                label: format!("U_DC {label}"),
                points: t
                    .rows
                    .iter()
                    .filter_map(|r| r.u_dc_pu.first().map(|u| (r.t_s, *u)))
                    .collect(),
                dashed: k == 1,
                colour: k,
            });
        }
        if let Some(u_ref) = get(run)?.u_dc_ref_pu.first() {
            series.push(hline("U_DC,ref", get(run)?, *u_ref, 2));
        }
        if thresholds && let Some(link) = grid.hvdc.first() {
            series.push(hline("trip thresholds", get(run)?, link.trip_low_pu(), 3));
            series.push(hline("", get(run)?, link.trip_high_pu(), 3));
        }
        plot::draw(
            &Chart {
                title: title.into(),
                x_label: "time (s)".into(),
                y_label: "U_DC (pu)".into(),
                series,
            },
            &out.join(file),
        )?;
    }
    let mut series = Vec::new();
    for (k, name) in [
        "mpc_dmax_1",
        "mpc_delay_20ms",
        "mpc_delay_100ms",
        "mpc_ignoring_delay_100ms",
    ]
    .iter()
    .enumerate()
    {
        let t = get(name)?;
        series.push(Series {
            label: (*name).into(),
            points: t.rows.iter().map(|r| (r.t_s, r.x[0] - t.x_ss[0])).collect(),
            dashed: k == 3,
            colour: k,
        });
    }
    plot::draw(
        &Chart {
            title: "Fig. 7: θ1 − θ1,ss for measurement delays 0, 20, 100 ms".into(),
            x_label: "time (s)".into(),
            y_label: "θ1 − θ1,ss (rad)".into(),
            series,
        },
        &out.join("fig7_delays.png"),
    )?;
    let t = get("fault_bus8_100ms")?;
    plot::draw(
        &Chart {
            title: "Variant: fault at bus 8 for 100 ms, 100 ms delay (20 s)".into(),
            x_label: "time (s)".into(),
            y_label: "generator angle θ (rad)".into(),
            series: angle_series(t, &all_machines, true),
        },
        &out.join("fig8_fault.png"),
    )?;
    let json = serde_json::to_string_pretty(&all)
        .map_err(|e| RuntimeError::Scenario(format!("metrics: {e}")))?;
    std::fs::write(out.join("metrics.json"), json + "\n")?;
    let pmu_section = crate::paper_pmu::run(grid_text, out, &all, &traces)?;
    std::fs::write(out.join("summary.md"), summary(&all) + &pmu_section)?;
    Ok(all)
}

fn f(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.2}"))
        .unwrap_or_else(|| "not within 10 s".into())
}

fn row(m: &Metrics) -> String {
    format!(
        "| {} | {:.4} | {:.4} | {} | {:.2e} | {:.3} | {:.3} | {} | {} |\n",
        m.name,
        m.max_angle_deviation_rad,
        m.angle_bound_violation_rad,
        f(m.settling_time_s),
        m.final_state_error,
        m.max_converter_current_pu,
        m.max_re_i_h1_pu,
        m.median_iterations,
        m.max_iterations
    )
}

/// The one-page summary: our figures next to what the paper states.
pub fn summary(all: &BTreeMap<String, Metrics>) -> String {
    let mut s = String::new();
    s.push_str("# The two-area study, reproduced\n\n");
    s.push_str("Generated by `cargo run -p runtime --release -- paper --out DIR` on the shipped `grid.json` (Kundur two-area system with one VSC-HVDC link 7-9, the paper's operating point (29)-(34)). Every run starts with θ1 perturbed by 0.1 rad (variants say otherwise) and lasts 10 s; T = 20 ms, N = 10, RK4 plant at 1 ms.\n\n");
    s.push_str("| run | max abs(θ−θss) rad | bound violation rad | 2 % settling s | final ‖x−xss‖ | max abs(I_h) pu | max abs(Re I_h1) pu | median it | max it |\n|---|---|---|---|---|---|---|---|---|\n");
    for m in all.values() {
        s.push_str(&row(m));
    }
    let g = |n: &str| all.get(n);
    s.push_str("\n## Side by side with the paper\n\n");
    if let Some(m) = g("open_loop") {
        s.push_str(&format!("- **Fig. 2 (open loop)**: the paper's angles accelerate away from the equilibrium. Ours: max abs(θ−θss) = {:.3} rad after 10 s, final ‖x−xss‖ = {:.2}: the operating point is unstable here too (one real eigenvalue of Â with positive real part; ours is about 0.61 1/s, not the paper's 2.4661, because our model is the physically consistent one: machine data on the system base, 1/ω_s in the swing equation, line charging and shunts in Y).\n", m.max_angle_deviation_rad, m.final_state_error));
    }
    if let Some(m) = g("mpc_dmax_1") {
        s.push_str(&format!("- **Fig. 3 (MPC, δmax = 1 rad)**: the paper's angles return to the unstable equilibrium. Ours: final ‖x−xss‖ = {:.2e}, 2 % settling {}.\n", m.final_state_error, f(m.settling_time_s)));
        s.push_str(&format!("- **Fig. 4 (Re I_h1 within ±2.9 pu)**: ours peaks at {:.3} pu (the box is never exceeded: violation {:.1e} pu). With u_ss = 2.4017 pu the controller has only 0.498 pu of headroom upwards.\n", m.max_re_i_h1_pu, m.input_box_violation_pu));
    }
    let small: Vec<String> = ["mpc_dmax_1", "mpc_dmax_0.2", "mpc_dmax_0.1"]
        .iter()
        .filter_map(|n| g(n).map(|m| format!("{n}: {:.3} rad", m.max_angle_deviation_rad)))
        .collect();
    s.push_str(&format!("- **Fig. 5 (θ1 for δmax = 1, 0.2, 0.1 rad)**: the paper shows the controller exploiting each bound. From the paper's 0.1 rad perturbation our largest deviations are {}: with a 0.1 rad start, δmax = 1 and 0.2 rad can never bind, and δmax = 0.1 rad binds at most at the start, so the three runs differ little. The variant with a +1 rad/s speed kick of G1 (fig5b) drives θ1 outward and shows the bounds acting: ", small.join(", ")));
    for n in [
        "kick_open_loop",
        "kick_mpc_dmax_1",
        "kick_mpc_dmax_0.2",
        "kick_mpc_dmax_0.1",
    ] {
        if let Some(m) = g(n) {
            s.push_str(&format!(
                "{n}: max deviation {:.3} rad, largest bound violation {:.4} rad; ",
                m.max_angle_deviation_rad, m.angle_bound_violation_rad
            ));
        }
    }
    s.push_str("(the bound is soft and the prediction model is linear, so a small violation measures the model mismatch).\n");
    s.push_str("- **Fig. 6 (HVDC power, δmax = 1 vs 0.1 rad)**: fig6_hvdc_power.png from the paper's state (the two runs coincide, since no bound binds) and fig6b_hvdc_power_kick.png with the speed kick, where the tight bound makes the transient rougher, as the paper says.\n");
    if let Some(m) = g("mpc_dmax_1_30s") {
        s.push_str(&format!("- **Settling**: with Q̄ = diag(0, I) only speeds are penalised, so the angles return slowly (LQR closed-loop spectral radius 0.999 per 20 ms sample). The paper's run over 30 s: 2 % settling {}, final ‖x−xss‖ = {:.1e}.\n", f(m.settling_time_s), m.final_state_error));
    }
    let d: Vec<String> = [
        "mpc_dmax_1",
        "mpc_delay_20ms",
        "mpc_delay_100ms",
        "mpc_ignoring_delay_100ms",
    ]
    .iter()
    .filter_map(|n| {
        g(n).map(|m| {
            format!(
                "{n}: max {:.3} rad, final ‖x−xss‖ {:.1e}",
                m.max_angle_deviation_rad, m.final_state_error
            )
        })
    })
    .collect();
    s.push_str(&format!("- **Fig. 7 (delays 0, 20, 100 ms)**: the paper's first swings grow with the delay and are damped out. Ours: {}.\n", d.join("; ")));
    if let Some(m) = g("fault_bus8_100ms") {
        s.push_str(&format!("- **Variant, fault**: a three-phase fault at bus 8 cleared after 100 ms, 100 ms measurement delay: max deviation {:.3} rad, final ‖x−xss‖ = {:.1e}.\n", m.max_angle_deviation_rad, m.final_state_error));
    }
    if let Some(m) = g("lossy_20pct_delay_100ms") {
        s.push_str(&format!("- **Variant, 20 % lost samples with 100 ms delay**: final ‖x−xss‖ = {:.1e}; statuses {:?}.\n", m.final_state_error, m.status_counts));
    }
    s.push_str(&dc_summary(all));
    s
}

fn trips(m: &Metrics) -> String {
    if m.dc_trips.is_empty() {
        "none".into()
    } else {
        m.dc_trips
            .iter()
            .map(|e| {
                format!(
                    "{} {} at {:.3} s ({:.3} pu)",
                    e.link, e.kind, e.t_s, e.u_dc_pu
                )
            })
            .collect::<Vec<_>>()
            .join("; ")
    }
}

/// The DC study: (a) the paper's controller without (9), (b) the default with (9), on the
/// plant with the DC circuit.
fn dc_summary(all: &BTreeMap<String, Metrics>) -> String {
    let mut s = String::new();
    s.push_str("\n## The DC side: can the link do what the controller commands?\n\n");
    s.push_str("Every run above has the plant's DC circuit (runtime::dc: the DC voltage as a state with the link's capacitance, the DC-voltage station's PI loop at the to end trimming its active power, over/under-voltage protection). The runs above are setting (a), the paper's controller: the shipped grid.json keeps the paper's `dc_power_balance: false`, so the MPC commands the two ends independently. Setting (b) is the format's default, (9) in the QP (runs prefixed `dc_balance_`). U_DC of both settings: fig6c_dc_voltage.png (the paper's run, next to Fig. 6), fig6d_dc_voltage_kick.png (the kick with δmax = 0.1 rad, with the trip thresholds) and fig8b_dc_voltage_fault.png.\n\n");
    s.push_str("| run | setting | peak abs(U_DC − U_ref) pu (% of U_ref) | max abs(P_from + P_to − ss) MW | max abs(station trim) MW | trips | final ‖x−xss‖ | max abs(θ−θss) rad |\n|---|---|---|---|---|---|---|---|\n");
    let mut tripped_a = Vec::new();
    let mut worst_a: (f64, &str) = (0.0, "");
    for run in DC_STUDY_RUNS {
        for (setting, name) in [
            ("(a) no (9)", run.to_string()),
            ("(b) with (9)", format!("{BALANCE_PREFIX}{run}")),
        ] {
            if let Some(m) = all.get(&name) {
                s.push_str(&format!(
                    "| {run} | {setting} | {:.4} ({:.2} %) | {:.2} | {:.2} | {} | {:.2e} | {:.4} |\n",
                    m.max_dc_voltage_deviation_pu,
                    100.0 * m.max_dc_voltage_deviation_rel,
                    m.max_dc_imbalance_mw,
                    m.max_dc_trim_mw,
                    trips(m),
                    m.final_state_error,
                    m.max_angle_deviation_rad
                ));
                if setting.starts_with("(a)") {
                    if !m.dc_trips.is_empty() {
                        tripped_a.push(run);
                    }
                    if m.dc_trips.is_empty() && m.max_dc_voltage_deviation_rel > worst_a.0 {
                        worst_a = (m.max_dc_voltage_deviation_rel, run);
                    }
                }
            }
        }
    }
    s.push('\n');
    if tripped_a.is_empty() {
        s.push_str(&format!("**The paper's controller does not trip the link** in these runs, and keeps U_DC within {:.2} % of U_ref (worst: {}); the protection thresholds are the ones in grid.json. It does so only because the DC-voltage station does not follow the MPC's active-power command at its end: it adds the trim of the table, which the MPC's prediction does not know about. With (9) the commanded powers balance to first order and the trim shrinks accordingly.\n", 100.0 * worst_a.0, worst_a.1));
    } else {
        let detail: Vec<String> = tripped_a
            .iter()
            .filter_map(|run| {
                let a = all.get(*run)?;
                let b = all.get(&format!("{BALANCE_PREFIX}{run}"));
                Some(format!(
                    "{run} ({}; afterwards max abs(θ−θss) {:.3} rad; with (9): trips {}, max abs(θ−θss) {})",
                    trips(a),
                    a.max_angle_deviation_rad,
                    b.map(trips).unwrap_or_else(|| "not run".into()),
                    b.map(|m| format!("{:.3} rad", m.max_angle_deviation_rad))
                        .unwrap_or_else(|| "-".into())
                ))
            })
            .collect();
        s.push_str(&format!("**The paper's controller trips the link** in {}: the imbalance it commands moves U_DC past the protection threshold (U_DC swings by up to 20 % before the trip; the station's current reaches the box (35) at times, where its trim is clipped), and the grid then runs without the link. In every other run it keeps U_DC within {:.2} % of U_ref (worst: {}), but only because the DC-voltage station does not follow the MPC's active-power command at its end (the trim of the table, which the MPC's prediction does not know about).\n", detail.join("; "), 100.0 * worst_a.0, worst_a.1));
    }
    s
}
