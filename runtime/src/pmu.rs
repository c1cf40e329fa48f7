//! The wide-area measurement system: PMUs on the plant, a phasor data concentrator's
//! delays and losses, and the generated estimator between them and the controller.
//!
//! Each PMU of the design (`grid.json` `measurement`, default each machine's terminal bus
//! and each converter bus) measures, from the same network solution the plant integrates,
//! the positive-sequence voltage phasor of its bus, the current phasor of the machine or
//! converter it watches, the frequency (the backward difference of the voltage angle over
//! one plant step, plus f₀) and the ROCOF (the difference of successive frequencies over one
//! reporting interval). Noise: each phasor X is reported as X(1 + ε) with ε uniform in the
//! disc |ε| ≤ TVE (the IEEE C37.118.1 total vector error |X̂ − X|/|X|, so TVE is a bound),
//! the frequency with an error uniform in ±`frequency_error_mhz`, the ROCOF in
//! ±`rocof_error_hz_s`. Each frame carries its GPS time stamp (the measurement instant) and
//! arrives after `delay_s` + the PMU's `extra_delay_s` + a jitter uniform in
//! [0, `delay_jitter_s`]. Frames are lost per PMU (`loss_probability`), for all PMUs at once
//! (`frame_loss_probability`, `frame_loss_bursts`), or because a PMU failed (`failures`).
//! Documented key by key in `docs/scenarios.md`.

use std::collections::VecDeque;

use nalgebra::DVector;
use serde::Deserialize;

use generated::controller_f64 as shipped;
use generated::estimator::{self, EstimateStatus, EstimatorData, EstimatorOutput, Frame};
use generator::design::{Design, SplitMix};
use generator::estimator::EstimatorDesign;
use generator::grid::PmuTarget;
use generator::model::PlantModel;
use generator::network::{C64, machine_impedance};

use crate::RuntimeError;
use crate::sim::Measurement;

/// The scenario's `pmu` section.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PmuSpec {
    /// TVE bound of every phasor, % (default 1).
    pub tve_pct: f64,
    /// Frequency-error bound, mHz (default 5).
    pub frequency_error_mhz: f64,
    /// ROCOF-error bound, Hz/s (default 0.01).
    pub rocof_error_hz_s: f64,
    /// Frames per second (default 50; 1/rate must be a whole number of plant steps).
    pub reporting_rate_fps: f64,
    /// Delay of every frame, s (default 0.02).
    pub delay_s: f64,
    /// Extra delay per PMU, s (missing entries 0).
    pub extra_delay_s: Vec<f64>,
    /// Random extra delay, uniform in [0, `delay_jitter_s`], s (default 0.01).
    pub delay_jitter_s: f64,
    /// Probability that one PMU's frame is lost, independently (default 0).
    pub loss_probability: f64,
    /// Probability that a whole frame (every PMU's) is lost (default 0).
    pub frame_loss_probability: f64,
    /// Bursts of whole frames lost: `[start_s, count]` pairs.
    pub frame_loss_bursts: Vec<(f64, usize)>,
    /// PMUs that stop reporting.
    pub failures: Vec<PmuFailure>,
    /// Seed of the noise, jitter and losses (default 7).
    pub seed: u64,
    /// Keep every estimator call's inputs in [`PmuStats::calls`] (for `runtime record`;
    /// not a scenario key).
    #[serde(skip)]
    pub record_calls: bool,
}

impl Default for PmuSpec {
    fn default() -> Self {
        PmuSpec {
            tve_pct: 1.0,
            frequency_error_mhz: 5.0,
            rocof_error_hz_s: 0.01,
            reporting_rate_fps: 50.0,
            delay_s: 0.02,
            extra_delay_s: Vec::new(),
            delay_jitter_s: 0.01,
            loss_probability: 0.0,
            frame_loss_probability: 0.0,
            frame_loss_bursts: Vec::new(),
            failures: Vec::new(),
            seed: 7,
            record_calls: false,
        }
    }
}

/// A failed PMU: no frames from `start_s` for `duration_s`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PmuFailure {
    /// Index of the PMU in the design's list.
    pub pmu: usize,
    /// Start, s.
    pub start_s: f64,
    /// Duration, s (default: to the end).
    #[serde(default = "forever")]
    pub duration_s: f64,
}

fn forever() -> f64 {
    f64::INFINITY
}

/// The exact phasors of one PMU at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruePhasors {
    /// Bus voltage, pu.
    pub v: C64,
    /// Current of the watched machine (out of it) or converter (injected), pu.
    pub i: C64,
}

/// The phasors every PMU of `est` sees on `plant` at state `x` with input `u`: machine
/// terminal voltage V = E − (Ra + jX'd) I_g and current I_g; converter bus voltage V_h and
/// current I_h.
pub fn true_phasors(
    design: &Design,
    est: &EstimatorDesign,
    plant: &PlantModel,
    x: &DVector<f64>,
    u: &DVector<f64>,
) -> Vec<TruePhasors> {
    let e = plant.emf(x);
    let ig = plant.machine_currents(x, u);
    let vh = plant.converter_voltages(x, u);
    let ih = plant.converter_currents(u);
    est.pmus
        .iter()
        .map(|p| match p.target {
            PmuTarget::Machine(g) => {
                let z = machine_impedance(&design.grid, g);
                TruePhasors {
                    v: e[g] - z * ig[g],
                    i: ig[g],
                }
            }
            PmuTarget::Converter(m) => TruePhasors { v: vh[m], i: ih[m] },
        })
        .collect()
}

/// The estimator's constants of a design, in f64 at the shipped controller's sizes
/// (leaked for the life of the process), exactly as the emitter prints them.
pub type Data = EstimatorData<
    'static,
    f64,
    { shipped::NX },
    { shipped::NU },
    { shipped::NG },
    { shipped::NH },
    { shipped::N_PMU },
    { shipped::NY },
>;

/// The estimator state at the shipped sizes.
pub type State = shipped::Estimator;

/// Build [`Data`] from an estimator design (an error if its sizes are not the shipped ones).
pub fn leak_data(design: &Design, est: &EstimatorDesign) -> Result<&'static Data, RuntimeError> {
    use crate::data::{leak, matrix, vector};
    let dims = |e: String| RuntimeError::Dimensions(format!("estimator: {e}"));
    if est.pdc_wait_samples + 2 != shipped::N_SLOTS {
        return Err(dims(format!(
            "pdc_wait_samples = {} needs {} slots, the shipped estimator has {}",
            est.pdc_wait_samples,
            est.pdc_wait_samples + 2,
            shipped::N_SLOTS
        )));
    }
    let targets = est.targets();
    let mut pmu_target = [0usize; shipped::N_PMU];
    if targets.len() != shipped::N_PMU {
        return Err(dims(format!(
            "{} PMUs, the shipped estimator has {}",
            targets.len(),
            shipped::N_PMU
        )));
    }
    pmu_target.copy_from_slice(&targets);
    let d = Data {
        dt_us: (design.discrete.dt_s * 1e6).round() as u32,
        pdc_wait_samples: est.pdc_wait_samples as u32,
        x_ss: leak(vector(&design.op.x_ss, "x_ss").map_err(dims)?),
        u_ss: leak(vector(&design.op.u_ss, "u_ss").map_err(dims)?),
        a: matrix(&design.discrete.a, "A").map_err(dims)?,
        b: matrix(&design.discrete.b, "B").map_err(dims)?,
        c: matrix(&est.c, "C").map_err(dims)?,
        gain: matrix(&est.gain, "K").map_err(dims)?,
        pmu_target: leak(pmu_target),
        machine_r_pu: leak(vector(&est.machine_r_pu, "Ra").map_err(dims)?),
        machine_x_pu: leak(vector(&est.machine_x_pu, "X'd").map_err(dims)?),
        emf_pu: leak(vector(&est.emf_pu, "|E|").map_err(dims)?),
        mh2_re: matrix(&est.mh2_re, "Re M_h2").map_err(dims)?,
        mh2_im: matrix(&est.mh2_im, "Im M_h2").map_err(dims)?,
        r_ss_re: leak(vector(&est.r_ss_re, "Re r_ss").map_err(dims)?),
        r_ss_im: leak(vector(&est.r_ss_im, "Im r_ss").map_err(dims)?),
        nominal_frequency_hz: est.nominal_frequency_hz,
        emf_tolerance: est.emf_tolerance,
        voltage_plausible_pu: generator::estimator::VOLTAGE_PLAUSIBLE_PU,
        current_plausible_pu: generator::estimator::CURRENT_PLAUSIBLE_PU,
        frequency_plausible_hz: generator::estimator::FREQUENCY_PLAUSIBLE_PU
            * est.nominal_frequency_hz,
    };
    Ok(leak(d))
}

/// A frame on its way, with its arrival time.
#[derive(Clone, Debug, PartialEq)]
pub struct InFlight {
    /// Arrival at the controller, s.
    pub arrival_s: f64,
    /// The frame.
    pub frame: Frame<f64>,
}

/// Per-run statistics of the measurement chain.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PmuStats {
    /// Frames sent by the PMUs (after losses and failures).
    pub frames_sent: usize,
    /// Frames lost (per PMU, whole frames, bursts, failures).
    pub frames_lost: usize,
    /// Frames the estimator accepted / rejected (by status index).
    pub frames_by_status: [u64; estimator::N_FRAME_STATUS],
    /// Largest |θ̂ − θ| over the run (estimate at its time stamp against the plant then), rad.
    pub max_angle_error_rad: f64,
    /// Largest |θ̂̇ − θ̇|, rad/s.
    pub max_speed_error_rad_s: f64,
    /// RMS angle error over the samples with an estimate, rad.
    pub rms_angle_error_rad: f64,
    /// Largest estimate age delivered, s.
    pub max_age_s: f64,
    /// Every estimator call (only with `record_calls`).
    pub calls: Vec<EstimatorCall>,
}

/// The inputs of one estimator call.
#[derive(Clone, Debug, PartialEq)]
pub struct EstimatorCall {
    /// t_k, µs.
    pub now_us: u64,
    /// The frames that arrived.
    pub frames: Vec<Frame<f64>>,
    /// The input that acted over the last period, pu.
    pub u_prev: [f64; shipped::NU],
}

/// The PMUs, the concentrator and the estimator of one run.
pub struct PmuChain {
    design: Design,
    est_design: EstimatorDesign,
    spec: PmuSpec,
    data: &'static Data,
    state: Box<State>,
    rng: SplitMix,
    frame_period_steps: usize,
    frame_period_s: f64,
    last_frequency_hz: Vec<Option<f64>>,
    in_flight: VecDeque<InFlight>,
    /// x(t) at each time stamp sent, for the error statistics: (stamp µs, x).
    truth: VecDeque<(u64, DVector<f64>)>,
    stats: PmuStats,
    err_sq: f64,
    err_n: usize,
    /// The last estimator output.
    pub last: Option<EstimatorOutput<f64, { shipped::NX }>>,
}

impl PmuChain {
    /// A chain for `design` with the scenario's `pmu` section; `plant_step_s` is the
    /// plant's RK4 step (the reporting interval must be a whole number of them).
    pub fn new(design: &Design, spec: &PmuSpec, plant_step_s: f64) -> Result<Self, RuntimeError> {
        let est_design = generator::estimator::design(design)?;
        let bad = |field: &str, v: f64, why: &str| {
            RuntimeError::Scenario(format!("pmu.{field} = {v}: {why}"))
        };
        let pos = |field: &str, v: f64, hi: f64| {
            if v.is_finite() && (0.0..=hi).contains(&v) {
                Ok(())
            } else {
                Err(bad(field, v, &format!("must be between 0 and {hi}")))
            }
        };
        pos("tve_pct", spec.tve_pct, 20.0)?;
        pos("frequency_error_mhz", spec.frequency_error_mhz, 1000.0)?;
        pos("rocof_error_hz_s", spec.rocof_error_hz_s, 100.0)?;
        pos("delay_s", spec.delay_s, 10.0)?;
        pos("delay_jitter_s", spec.delay_jitter_s, 10.0)?;
        pos("loss_probability", spec.loss_probability, 1.0)?;
        pos("frame_loss_probability", spec.frame_loss_probability, 1.0)?;
        for (k, d) in spec.extra_delay_s.iter().enumerate() {
            pos(&format!("extra_delay_s[{k}]"), *d, 10.0)?;
        }
        let n_pmu = est_design.n_pmu();
        for (k, f) in spec.failures.iter().enumerate() {
            if f.pmu >= n_pmu {
                return Err(RuntimeError::Scenario(format!(
                    "pmu.failures[{k}].pmu = {}: the design has {n_pmu} PMUs (0 … {})",
                    f.pmu,
                    n_pmu.saturating_sub(1)
                )));
            }
        }
        let rate = spec.reporting_rate_fps;
        let steps = (1.0 / (rate * plant_step_s)).round();
        if !(rate.is_finite() && rate > 0.0)
            || steps < 1.0
            || (steps * plant_step_s * rate - 1.0).abs() > 1e-9
        {
            return Err(bad(
                "reporting_rate_fps",
                rate,
                &format!("1/rate must be a whole number of plant steps ({plant_step_s} s)"),
            ));
        }
        let data = leak_data(design, &est_design)?;
        Ok(PmuChain {
            design: design.clone(),
            est_design,
            spec: spec.clone(),
            data,
            state: Box::new(State::new()),
            rng: SplitMix(spec.seed),
            frame_period_steps: steps as usize,
            frame_period_s: steps * plant_step_s,
            last_frequency_hz: vec![None; n_pmu],
            in_flight: VecDeque::new(),
            truth: VecDeque::new(),
            stats: PmuStats::default(),
            err_sq: 0.0,
            err_n: 0,
            last: None,
        })
    }

    /// The estimator's design.
    pub fn estimator_design(&self) -> &EstimatorDesign {
        &self.est_design
    }

    fn uniform(&mut self) -> f64 {
        (self.rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A point uniform in the unit disc.
    fn disc(&mut self) -> C64 {
        loop {
            let a = 2.0 * self.uniform() - 1.0;
            let b = 2.0 * self.uniform() - 1.0;
            if a * a + b * b <= 1.0 {
                return C64::new(a, b);
            }
        }
    }

    /// Whether plant step `step` (ending at `step · h`) ends on a reporting instant.
    pub fn is_frame_step(&self, step_end: usize) -> bool {
        step_end.is_multiple_of(self.frame_period_steps)
    }

    /// The PMUs report at `t_s` (the end of a plant step of length `h`): `x_before` is the
    /// state at t − h, `x` at t, `plant` and `u` the network and input over that step.
    #[allow(clippy::too_many_arguments)]
    pub fn report(
        &mut self,
        t_s: f64,
        h: f64,
        plant: &PlantModel,
        x_before: &DVector<f64>,
        x: &DVector<f64>,
        u: &DVector<f64>,
    ) {
        let now = true_phasors(&self.design, &self.est_design, plant, x, u);
        let before = true_phasors(&self.design, &self.est_design, plant, x_before, u);
        let f0 = self.est_design.nominal_frequency_hz;
        let time_us = (t_s * 1e6).round() as u64;
        self.truth.push_back((time_us, x.clone()));
        while self.truth.len() > 400 {
            self.truth.pop_front();
        }
        let eps = 1e-9;
        let in_burst = self.spec.frame_loss_bursts.iter().any(|(start, count)| {
            t_s + eps >= *start && t_s < start + *count as f64 * self.frame_period_s - eps
        });
        let frame_lost = in_burst
            || (self.spec.frame_loss_probability > 0.0
                && self.uniform() < self.spec.frame_loss_probability);
        let tve = self.spec.tve_pct / 100.0;
        let fe = self.spec.frequency_error_mhz * 1e-3;
        let re = self.spec.rocof_error_hz_s;
        for (p, (ph, ph0)) in now.iter().zip(before.iter()).enumerate() {
            let dphi = (ph.v * ph0.v.conj()).arg();
            let f = f0 + dphi / (2.0 * std::f64::consts::PI * h);
            let rocof = self
                .last_frequency_hz
                .get(p)
                .copied()
                .flatten()
                .map(|fp| (f - fp) / self.frame_period_s)
                .unwrap_or(0.0);
            if let Some(slot) = self.last_frequency_hz.get_mut(p) {
                *slot = Some(f);
            }
            let failed = self.spec.failures.iter().any(|fl| {
                fl.pmu == p && t_s + eps >= fl.start_s && t_s < fl.start_s + fl.duration_s - eps
            });
            let lost_one =
                self.spec.loss_probability > 0.0 && self.uniform() < self.spec.loss_probability;
            if frame_lost || failed || lost_one {
                self.stats.frames_lost += 1;
                continue;
            }
            let v = ph.v * (C64::new(1.0, 0.0) + self.disc() * tve);
            let i = ph.i * (C64::new(1.0, 0.0) + self.disc() * tve);
            let fm = f + (2.0 * self.uniform() - 1.0) * fe;
            let rm = rocof + (2.0 * self.uniform() - 1.0) * re;
            let extra = self.spec.extra_delay_s.get(p).copied().unwrap_or(0.0);
            let jitter = if self.spec.delay_jitter_s > 0.0 {
                self.uniform() * self.spec.delay_jitter_s
            } else {
                0.0
            };
            let arrival_s = t_s + self.spec.delay_s + extra + jitter;
            let item = InFlight {
                arrival_s,
                frame: Frame {
                    pmu: p,
                    time_us,
                    v_pu: [v.re, v.im],
                    i_pu: [i.re, i.im],
                    frequency_hz: fm,
                    rocof_hz_s: rm,
                },
            };
            let at = self.in_flight.partition_point(|f| f.arrival_s <= arrival_s);
            self.in_flight.insert(at, item);
            self.stats.frames_sent += 1;
        }
    }

    /// The controller's sample at `t_s`: deliver the frames that arrived by then to the
    /// estimator (with `u_prev`, the input that acted over the last period) and hand its
    /// estimate and age to the controller.
    pub fn measurement(&mut self, t_s: f64, u_prev: &DVector<f64>) -> Measurement {
        let mut frames = Vec::new();
        while let Some(f) = self.in_flight.front() {
            if f.arrival_s <= t_s + 1e-9 {
                if let Some(f) = self.in_flight.pop_front() {
                    frames.push(f.frame);
                }
            } else {
                break;
            }
        }
        let mut u = [0.0; shipped::NU];
        for (a, b) in u.iter_mut().zip(u_prev.iter()) {
            *a = *b;
        }
        let now_us = (t_s * 1e6).round() as u64;
        if self.spec.record_calls {
            self.stats.calls.push(EstimatorCall {
                now_us,
                frames: frames.clone(),
                u_prev: u,
            });
        }
        let out = estimator::estimate(self.data, &mut self.state, now_us, &frames, &u);
        for (s, n) in self
            .stats
            .frames_by_status
            .iter_mut()
            .zip(out.frames.iter())
        {
            *s += u64::from(*n);
        }
        if out.status != EstimateStatus::NoEstimate {
            self.stats.max_age_s = self.stats.max_age_s.max(out.age_s);
            if out.arrived
                && let Some((_, xt)) = self.truth.iter().find(|(s, _)| *s == out.time_us)
            {
                let ng = shipped::NG;
                for g in 0..ng {
                    let ea = (out.x[g] - xt[g]).abs();
                    let es = (out.x[ng + g] - xt[ng + g]).abs();
                    self.stats.max_angle_error_rad = self.stats.max_angle_error_rad.max(ea);
                    self.stats.max_speed_error_rad_s = self.stats.max_speed_error_rad_s.max(es);
                    self.err_sq += ea * ea;
                    self.err_n += 1;
                }
            }
        }
        self.last = Some(out);
        Measurement {
            x: out.x.to_vec(),
            age_s: out.age_s,
            arrived: out.arrived,
        }
    }

    /// The run's statistics.
    pub fn stats(&self) -> PmuStats {
        let mut s = self.stats.clone();
        if self.err_n > 0 {
            s.rms_angle_error_rad = (self.err_sq / self.err_n as f64).sqrt();
        }
        s
    }
}
