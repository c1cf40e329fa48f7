//! The closed loop: nonlinear plant (RK4), wide-area measurements (delay, loss,
//! disturbance), the controller, faults, and the trace.

use std::collections::{BTreeMap, VecDeque};

use nalgebra::DVector;

use generator::design::{Design, SplitMix};
use generator::model::PlantModel;
use generator::network::{C64, Topology};
use generator::operating_point;

use crate::RuntimeError;
use crate::controllers::LoopController;
use crate::scenario::{Fault, Scenario};

/// One row of the trace, at a sample instant t_k.
#[derive(Clone, Debug, PartialEq)]
pub struct TraceRow {
    /// t_k, s.
    pub t_s: f64,
    /// x(t_k): angles rad, speeds rad/s.
    pub x: Vec<f64>,
    /// The input applied during [t_k, t_{k+1}) after the plant's DC-current saturation, pu.
    pub u: Vec<f64>,
    /// The command the controller issued at t_k, pu.
    pub command: Vec<f64>,
    /// Converter active power injected into the AC network per end, MW.
    pub p_mw: Vec<f64>,
    /// Converter reactive power per end, MVAr.
    pub q_mvar: Vec<f64>,
    /// Controller status name.
    pub status: &'static str,
    /// Sample status name.
    pub sample: &'static str,
    /// QP iterations.
    pub iterations: u32,
    /// U_DC of each link at t_k, pu (see [`crate::dc`]).
    pub u_dc_pu: Vec<f64>,
    /// The DC-voltage station's active-power trim of each link at t_k, MW (before the
    /// clipping to the box).
    pub dc_trim_mw: Vec<f64>,
}

/// A simulation result.
#[derive(Clone, Debug, PartialEq)]
pub struct Trace {
    /// Scenario name.
    pub name: String,
    /// Rows, one per sample.
    pub rows: Vec<TraceRow>,
    /// x_ss.
    pub x_ss: Vec<f64>,
    /// u_ss.
    pub u_ss: Vec<f64>,
    /// δ_max used by the controller (if the angle bound is on).
    pub angle_max_rad: Option<f64>,
    /// The input box limit (if on).
    pub current_box_pu: Option<f64>,
    /// Final state x(t_end).
    pub x_final: Vec<f64>,
    /// Wall time of the loop itself (plant + controller + measurements), s.
    pub loop_time_s: f64,
    /// U_DC,ref of each link, pu.
    pub u_dc_ref_pu: Vec<f64>,
    /// (P_from + P_to) of each link at the operating point, MW.
    pub dc_balance_ss_mw: Vec<f64>,
    /// max |U_DC − U_DC,ref| of each link over every plant step, pu.
    pub dc_peak_deviation_pu: Vec<f64>,
    /// Protection trips, in time order.
    pub dc_events: Vec<crate::dc::DcEvent>,
    /// Each link's energy ledger over the run.
    pub dc_energy: Vec<crate::dc::DcEnergy>,
}

/// A measurement as delivered to the controller.
#[derive(Clone, Debug, PartialEq)]
pub struct Measurement {
    /// x̂ (rad, rad/s), absolute, in the frame of x_ss.
    pub x: Vec<f64>,
    /// Its age τ_k, s.
    pub age_s: f64,
    /// `false` if the sample was lost.
    pub arrived: bool,
}

/// RK4 step of ẋ = f(x, u).
pub fn rk4(plant: &PlantModel, x: &DVector<f64>, u: &DVector<f64>, h: f64) -> DVector<f64> {
    let k1 = plant.f(x, u);
    let k2 = plant.f(&(x + &k1 * (h / 2.0)), u);
    let k3 = plant.f(&(x + &k2 * (h / 2.0)), u);
    let k4 = plant.f(&(x + &k3 * h), u);
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}

/// The plant: the nonlinear model for each topology the faults create.
pub struct Plant<'a> {
    design: &'a Design,
    models: BTreeMap<Vec<usize>, PlantModel>,
    faults: Vec<Fault>,
}

impl<'a> Plant<'a> {
    /// A plant for the design's grid and the scenario's faults.
    pub fn new(design: &'a Design, faults: &[Fault]) -> Self {
        Plant {
            design,
            models: BTreeMap::new(),
            faults: faults.to_vec(),
        }
    }

    /// Indices of the faults active at time t (a bus fault on [start, start + duration),
    /// a line trip from its time on).
    fn active(&self, t: f64) -> Vec<usize> {
        let eps = 1e-9;
        self.faults
            .iter()
            .enumerate()
            .filter(|(_, f)| match f {
                Fault::BusFault {
                    start_s,
                    duration_s,
                    ..
                } => t + eps >= *start_s && t + eps < start_s + duration_s,
                Fault::LineTrip { at_s, .. } => t + eps >= *at_s,
            })
            .map(|(k, _)| k)
            .collect()
    }

    /// The model valid at time t.
    pub fn model_at(&mut self, t: f64) -> Result<&PlantModel, RuntimeError> {
        let key = self.active(t);
        if !self.models.contains_key(&key) {
            let mut topology = Topology::default();
            for &k in &key {
                match self.faults.get(k) {
                    Some(Fault::BusFault {
                        bus, r_pu, x_pu, ..
                    }) => {
                        topology
                            .extra_shunts
                            .push((*bus, 1.0 / C64::new(*r_pu, *x_pu)));
                    }
                    Some(Fault::LineTrip { line, .. }) => topology.tripped_lines.push(*line),
                    None => {}
                }
            }
            let grid = &self.design.grid;
            let op = &self.design.op;
            let y = operating_point::network_with_loads(grid, &op.load_admittance_pu, &topology);
            let model = operating_point::plant_for(
                grid,
                &y,
                op.plant.e_mag_pu.clone(),
                op.plant.pm_pu.clone(),
            )
            .map_err(|e| RuntimeError::Plant(format!("faulted network at t = {t} s: {e}")))?;
            self.models.insert(key.clone(), model);
        }
        self.models
            .get(&key)
            .ok_or_else(|| RuntimeError::Plant("model cache".into()))
    }
}

/// Most passes of [`saturate_dc`]: the scale is a fixed-point iteration (V_h depends on
/// I_h); each pass shrinks the relative excess by about the share of |P| that the link's
/// own currents cause through M_h2 (small: M_h2 is nearly reactive), so a few passes reach
/// rounding level.
const SATURATION_PASSES: usize = 20;

/// The DC-current limit (12), as the plant's saturation: if a converter end's AC power
/// exceeds U_DC·I_DC,max, both ends of that link are scaled down together (repeated until
/// no end exceeds the limit, as V_h depends on I_h). `u_dc_pu`: the links' present DC
/// voltages U_DC(t) (pu, one per link, from the plant's DC circuit); `None`, or a missing
/// entry, uses the link's set-point `u_dc_pu`.
pub fn saturate_dc(
    design: &Design,
    plant: &PlantModel,
    x: &DVector<f64>,
    u: &DVector<f64>,
    u_dc_pu: Option<&[f64]>,
) -> DVector<f64> {
    let nh = plant.nh();
    let mut u = u.clone();
    for _ in 0..SATURATION_PASSES {
        let mut scaled = false;
        let v = plant.converter_voltages(x, &u);
        let i = plant.converter_currents(&u);
        for (l, link) in design.grid.hvdc.iter().enumerate() {
            let u_dc = u_dc_pu
                .and_then(|v| v.get(l).copied())
                .filter(|v| v.is_finite() && *v > 0.0)
                .unwrap_or(link.u_dc_pu);
            let limit = u_dc * link.i_dc_max_pu;
            let worst = [2 * l, 2 * l + 1]
                .iter()
                .map(|&m| (v[m] * i[m].conj()).re.abs())
                .fold(0.0, f64::max);
            if worst > limit && worst > 0.0 {
                let scale = limit / worst;
                for m in [2 * l, 2 * l + 1] {
                    // Scale the deviation from zero current: the converter cannot exceed the limit.
                    u[m] *= scale;
                    u[nh + m] *= scale;
                }
                scaled = true;
            }
        }
        if !scaled {
            break;
        }
    }
    u
}

/// Linear interpolation of the stored trajectory at time t (clamped to its ends).
fn interpolate(history: &VecDeque<(f64, DVector<f64>)>, t: f64) -> Option<DVector<f64>> {
    let first = history.front()?;
    if t <= first.0 {
        return Some(first.1.clone());
    }
    let idx = history.partition_point(|(ti, _)| *ti <= t);
    match (history.get(idx.wrapping_sub(1)), history.get(idx)) {
        (Some((t0, x0)), Some((t1, x1))) => {
            let a = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
            Some(x0 * (1.0 - a) + x1 * a)
        }
        (Some((_, x0)), None) => Some(x0.clone()),
        _ => None,
    }
}

/// Run a scenario with a controller.
pub fn simulate(
    design: &Design,
    scenario: &Scenario,
    controller: &mut dyn LoopController,
) -> Result<Trace, RuntimeError> {
    simulate_with_pmu(design, scenario, controller).map(|(trace, _)| trace)
}

/// [`simulate`], with the statistics of the PMU chain when the scenario has a `pmu`
/// section ([`crate::pmu`]: the controller then gets the generated estimator's output).
pub fn simulate_with_pmu(
    design: &Design,
    scenario: &Scenario,
    controller: &mut dyn LoopController,
) -> Result<(Trace, Option<crate::pmu::PmuStats>), RuntimeError> {
    let started = std::time::Instant::now();
    let dt = design.discrete.dt_s;
    let h = scenario.plant_step_s;
    let substeps = (dt / h).round() as usize;
    if h.is_nan() || h <= 0.0 || substeps == 0 || ((substeps as f64) * h - dt).abs() > 1e-9 {
        return Err(RuntimeError::Scenario(format!(
            "plant_step_s = {h} must be positive and divide the sample time {dt} s"
        )));
    }
    if !(scenario.duration_s > 0.0 && scenario.duration_s.is_finite()) {
        return Err(RuntimeError::Scenario(format!(
            "duration_s = {} must be positive",
            scenario.duration_s
        )));
    }
    let op = &design.op;
    let nx = op.x_ss.len();
    let ng = nx / 2;
    let nu = op.u_ss.len();
    let nh = nu / 2;
    let base = design.grid.system.base_mva;
    let mut x = op.x_ss.clone();
    for (k, v) in scenario
        .initial
        .theta_offset_rad
        .iter()
        .enumerate()
        .take(ng)
    {
        x[k] += v;
    }
    for (k, v) in scenario
        .initial
        .speed_offset_rad_s
        .iter()
        .enumerate()
        .take(ng)
    {
        x[ng + k] += v;
    }
    let n_samples = (scenario.duration_s / dt).round() as usize;
    let c = design.discrete.control_delay_samples;
    let mut plant = Plant::new(design, &scenario.faults);
    let dc = crate::dc::DcCircuit::new(design);
    dc.check_step(h).map_err(RuntimeError::Scenario)?;
    let mut dc_state = dc.initial();
    let u_dc_ref: Vec<f64> = dc.links().iter().map(|l| l.u_ref_pu).collect();
    let mut dc_peak = vec![0.0f64; u_dc_ref.len()];
    let mut dc_events = Vec::new();
    let mut rng = SplitMix(scenario.measurement.seed);
    let mut uniform = move || (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
    let mut issued: VecDeque<DVector<f64>> = VecDeque::new();
    let keep_s = scenario.measurement.delay_s + scenario.measurement.delay_jitter_s + 2.0 * dt;
    let mut history: VecDeque<(f64, DVector<f64>)> = VecDeque::new();
    history.push_back((0.0, x.clone()));
    let mut rows = Vec::with_capacity(n_samples);
    let m = &scenario.measurement;
    let mut chain = match &scenario.pmu {
        Some(spec) => Some(crate::pmu::PmuChain::new(design, spec, h)?),
        None => None,
    };
    let mut acting_prev = op.u_ss.clone();
    let mut plant_steps = 0usize;
    for k in 0..n_samples {
        let t = k as f64 * dt;
        // The wide-area measurement of this sample.
        let in_burst = m
            .loss_bursts
            .iter()
            .any(|(start, count)| t + 1e-9 >= *start && t < start + *count as f64 * dt - 1e-9);
        let lost = in_burst || (m.loss_probability > 0.0 && uniform() < m.loss_probability);
        let tau = m.delay_s
            + if m.delay_jitter_s > 0.0 {
                uniform() * m.delay_jitter_s
            } else {
                0.0
            };
        let mut xm = interpolate(&history, t - tau).unwrap_or_else(|| x.clone());
        for (i, d) in m.angle_disturbance_rad.iter().enumerate().take(ng) {
            xm[i] += d;
        }
        let meas = match chain.as_mut() {
            Some(chain) => chain.measurement(t, &acting_prev),
            None => Measurement {
                x: xm.iter().copied().collect(),
                age_s: tau,
                arrived: !lost,
            },
        };
        let out = controller.step(&meas);
        let command = DVector::from_vec(out.command.clone());
        issued.push_back(command.clone());
        // The command issued c samples ago acts now (u_ss before the first one).
        let acting = if issued.len() > c {
            issued.pop_front().unwrap_or_else(|| op.u_ss.clone())
        } else {
            op.u_ss.clone()
        };
        let model = plant.model_at(t)?.clone();
        let u = dc.applied_input(&model, &x, &acting, &dc_state);
        let v = model.converter_voltages(&x, &u);
        let i = model.converter_currents(&u);
        let s: Vec<C64> = (0..nh).map(|e| v[e] * i[e].conj()).collect();
        rows.push(TraceRow {
            t_s: t,
            x: x.iter().copied().collect(),
            u: u.iter().copied().collect(),
            command: out.command.clone(),
            p_mw: s.iter().map(|z| z.re * base).collect(),
            q_mvar: s.iter().map(|z| z.im * base).collect(),
            status: out.status,
            sample: out.sample,
            iterations: out.iterations,
            u_dc_pu: dc.voltages_pu(&dc_state),
            dc_trim_mw: dc.trims_pu(&dc_state).iter().map(|p| p * base).collect(),
        });
        for j in 0..substeps {
            let ts = t + j as f64 * h;
            let model = plant.model_at(ts)?;
            plant_steps += 1;
            let reporting = chain
                .as_ref()
                .filter(|c| c.is_frame_step(plant_steps))
                .map(|_| (x.clone(), dc.applied_input(model, &x, &acting, &dc_state)));
            (x, dc_state) = dc.step(model, &x, &acting, &dc_state, h);
            if let (Some(chain), Some((x_before, u_now))) = (chain.as_mut(), reporting) {
                chain.report(ts + h, h, model, &x_before, &x, &u_now);
            }
            dc.protect(&mut dc_state, ts + h, &mut dc_events);
            for ((p, u), r) in dc_peak
                .iter_mut()
                .zip(dc.voltages_pu(&dc_state))
                .zip(u_dc_ref.iter())
            {
                *p = p.max((u - r).abs());
            }
            if !x
                .iter()
                .chain(dc_state.links.iter().flatten())
                .all(|v| v.is_finite())
            {
                return Err(RuntimeError::Plant(format!(
                    "the plant state became non-finite at t = {ts} s"
                )));
            }
            history.push_back((ts + h, x.clone()));
        }
        acting_prev = acting;
        while history.len() > 2 && history.front().is_some_and(|(ti, _)| *ti < t + dt - keep_s) {
            history.pop_front();
        }
    }
    let c = &design.grid.controller.constraints;
    let stats = chain.map(|c| c.stats());
    let trace = Trace {
        name: scenario.name.clone(),
        rows,
        x_ss: op.x_ss.iter().copied().collect(),
        u_ss: op.u_ss.iter().copied().collect(),
        angle_max_rad: c.angle_max_rad,
        current_box_pu: c.current_box_pu,
        x_final: x.iter().copied().collect(),
        loop_time_s: started.elapsed().as_secs_f64(),
        dc_energy: dc.energy(&dc_state),
        u_dc_ref_pu: u_dc_ref,
        dc_balance_ss_mw: dc.links().iter().map(|l| l.balance_ss_pu * base).collect(),
        dc_peak_deviation_pu: dc_peak,
        dc_events,
    };
    Ok((trace, stats))
}
