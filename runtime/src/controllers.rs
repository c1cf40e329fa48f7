//! The controllers the loop can run: the generated MPC (linked from the `generated`
//! crate), the same ignoring delays, constant injections, and the online clarabel MPC.

use nalgebra::DVector;

use generated::controller_f64 as shipped;
use generated::mpc::{self, Controller, ControllerData, SampleStatus, Status};
use generator::design::Design;
use generator::pipeline::Designed;
use generator::reference::{self, ReferenceSettings};

use crate::RuntimeError;
use crate::sim::Measurement;

/// What a controller returns each sample.
#[derive(Clone, Debug, PartialEq)]
pub struct StepOut {
    /// The command u, pu.
    pub command: Vec<f64>,
    /// Status name.
    pub status: &'static str,
    /// Sample status name.
    pub sample: &'static str,
    /// QP iterations (0 if none).
    pub iterations: u32,
}

/// A controller in the loop.
pub trait LoopController {
    /// One sample.
    fn step(&mut self, m: &Measurement) -> StepOut;
}

/// The shipped controller's data type (its dimensions are those of the shipped grid).
pub type Data = ControllerData<
    'static,
    f64,
    { shipped::NX },
    { shipped::NU },
    { shipped::NZ },
    { shipped::NC },
    { shipped::NP },
    { shipped::NS },
>;

/// Name of a controller status.
pub fn status_name(s: Status) -> &'static str {
    match s {
        Status::Solved => "solved",
        Status::Predicted => "predicted",
        Status::IterationLimit => "iteration_limit",
        Status::FallbackPlan => "fallback_plan",
        Status::FallbackSteady => "fallback_steady",
    }
}

/// Name of a sample status.
pub fn sample_name(s: SampleStatus) -> &'static str {
    match s {
        SampleStatus::Fresh => "fresh",
        SampleStatus::Lost => "lost",
        SampleStatus::Stale => "stale",
        SampleStatus::Invalid => "invalid",
        SampleStatus::OutOfOrder => "out_of_order",
        SampleStatus::DelayBeyondDesign => "delay_beyond_design",
    }
}

/// NC of a design of the shipped grid with (9) on: one equality row per link and stage
/// on top of the shipped rows (the shipped grid.json has (9) off).
pub const NC_WITH_BALANCE: usize = shipped::NC + shipped::N_HORIZON * (shipped::NH / 2);

/// The generated MPC (`generated::mpc::step`) on constants of any size: the one loop
/// adapter of the generated code, used by [`GeneratedMpc`] and by the sweep.
pub struct SizedMpc<
    const NX: usize,
    const NU: usize,
    const NZ: usize,
    const NC: usize,
    const NP: usize,
    const NS: usize,
> {
    data: &'static ControllerData<'static, f64, NX, NU, NZ, NC, NP, NS>,
    controller: Box<Controller<f64, NX, NU, NZ, NC, NP>>,
    ignore_delay: bool,
}

impl<
    const NX: usize,
    const NU: usize,
    const NZ: usize,
    const NC: usize,
    const NP: usize,
    const NS: usize,
> SizedMpc<NX, NU, NZ, NC, NP, NS>
{
    /// A fresh controller on `data` (age 0 for every sample if `ignore_delay`).
    pub fn new(
        data: &'static ControllerData<'static, f64, NX, NU, NZ, NC, NP, NS>,
        ignore_delay: bool,
    ) -> Self {
        SizedMpc {
            data,
            controller: Box::new(Controller::new()),
            ignore_delay,
        }
    }
}

impl<
    const NX: usize,
    const NU: usize,
    const NZ: usize,
    const NC: usize,
    const NP: usize,
    const NS: usize,
> LoopController for SizedMpc<NX, NU, NZ, NC, NP, NS>
{
    fn step(&mut self, m: &Measurement) -> StepOut {
        generated_step(self.data, &mut self.controller, m, self.ignore_delay)
    }
}

/// The generated MPC: `generated::mpc::step` on generated constants.
pub struct GeneratedMpc {
    inner: Box<dyn LoopController>,
}

impl GeneratedMpc {
    /// The checked-in controller generated from the shipped grid.json.
    pub fn shipped(ignore_delay: bool) -> Self {
        GeneratedMpc {
            inner: Box::new(SizedMpc::new(&shipped::DATA, ignore_delay)),
        }
    }
    /// The same generated code on constants of another design produced in-process by the
    /// generator's pipeline: of the shipped dimensions (e.g. another δ_max), with the DC
    /// power balance (9) added ([`NC_WITH_BALANCE`] rows), and with any control delay
    /// c < N the design accepts (NP = d_max + c + 1 delay-table entries, see
    /// [`MAX_CONTROL_DELAY_SAMPLES`]).
    /// Any other grid's design runs at its own size, if [`crate::sizes::GRID_SIZES`] has it.
    pub fn from_design(designed: &Designed, ignore_delay: bool) -> Result<Self, RuntimeError> {
        let d = &designed.design;
        if (d.qp.nx, d.qp.nu, d.qp.nz, d.discrete.subsample_steps)
            != (shipped::NX, shipped::NU, shipped::NZ, shipped::NS)
        {
            let make = crate::sizes::factory(designed)?;
            return Ok(GeneratedMpc {
                inner: make(ignore_delay),
            });
        }
        let balance = designed.design.qp.nc() == NC_WITH_BALANCE && NC_WITH_BALANCE != shipped::NC;
        let inner = if balance {
            sized_by_delay::<NC_WITH_BALANCE>(designed, ignore_delay)?
        } else {
            sized_by_delay::<{ shipped::NC }>(designed, ignore_delay)?
        };
        Ok(GeneratedMpc { inner })
    }
}

/// The largest control delay c (samples) the runtime instantiates the generated MPC for with
/// the shipped grid's d_max: every c < N of the shipped horizon (N = 10), which is every
/// c the design accepts (`constraints.rs`: c < N).
pub const MAX_CONTROL_DELAY_SAMPLES: usize = 9;

/// The generated MPC on NC rows, for the design's NP = d_max + c + 1 (one instance per c).
fn sized_by_delay<const NC: usize>(
    designed: &Designed,
    ignore_delay: bool,
) -> Result<Box<dyn LoopController>, RuntimeError> {
    fn one<const NC: usize, const NP: usize>(
        designed: &Designed,
        ignore_delay: bool,
    ) -> Result<Box<dyn LoopController>, RuntimeError> {
        let data = crate::data::build::<f64, { shipped::NZ }, NC, NP>(
            designed,
            generator::grid::Scalar::F64,
        )
        .map_err(RuntimeError::Dimensions)?;
        Ok(Box::new(SizedMpc::new(data, ignore_delay)))
    }
    // NP of the shipped d_max with no control delay; c adds one entry each.
    const NP0: usize = shipped::NP - shipped::CONTROL_DELAY_SAMPLES;
    let np = designed.design.discrete.a_pow.len();
    match np.checked_sub(NP0) {
        Some(0) => one::<NC, NP0>(designed, ignore_delay),
        Some(1) => one::<NC, { NP0 + 1 }>(designed, ignore_delay),
        Some(2) => one::<NC, { NP0 + 2 }>(designed, ignore_delay),
        Some(3) => one::<NC, { NP0 + 3 }>(designed, ignore_delay),
        Some(4) => one::<NC, { NP0 + 4 }>(designed, ignore_delay),
        Some(5) => one::<NC, { NP0 + 5 }>(designed, ignore_delay),
        Some(6) => one::<NC, { NP0 + 6 }>(designed, ignore_delay),
        Some(7) => one::<NC, { NP0 + 7 }>(designed, ignore_delay),
        Some(8) => one::<NC, { NP0 + 8 }>(designed, ignore_delay),
        Some(9) => one::<NC, { NP0 + 9 }>(designed, ignore_delay),
        // Another d_max (or c ≥ 10): the shipped size's error names the dimensions.
        _ => one::<NC, NP0>(designed, ignore_delay),
    }
}

impl LoopController for GeneratedMpc {
    fn step(&mut self, m: &Measurement) -> StepOut {
        self.inner.step(m)
    }
}

/// One `generated::mpc::step` at any size on a loop measurement (missing entries NaN; age 0
/// if `ignore_delay`).
pub fn generated_step<
    const NX: usize,
    const NU: usize,
    const NZ: usize,
    const NC: usize,
    const NP: usize,
    const NS: usize,
>(
    data: &ControllerData<'_, f64, NX, NU, NZ, NC, NP, NS>,
    controller: &mut Controller<f64, NX, NU, NZ, NC, NP>,
    m: &Measurement,
    ignore_delay: bool,
) -> StepOut {
    let mut x = [f64::NAN; NX];
    for (a, b) in x.iter_mut().zip(m.x.iter()) {
        *a = *b;
    }
    let age = if ignore_delay { 0.0 } else { m.age_s };
    let out = mpc::step(data, controller, &x, age, m.arrived);
    StepOut {
        command: out.command.to_vec(),
        status: status_name(out.status),
        sample: sample_name(out.sample),
        iterations: out.iterations,
    }
}

/// Constant injections u_ss.
pub struct OpenLoop {
    /// u_ss.
    pub u_ss: Vec<f64>,
}

impl LoopController for OpenLoop {
    fn step(&mut self, _m: &Measurement) -> StepOut {
        StepOut {
            command: self.u_ss.clone(),
            status: "open_loop",
            sample: "ignored",
            iterations: 0,
        }
    }
}

/// The online MPC on clarabel: the sparse reference QP of `generator::reference` solved
/// every sample, with the same delay compensation written with nalgebra.
pub struct ClarabelMpc {
    design: Design,
    estimate: Option<DVector<f64>>,
    /// Issued command deviations, newest first.
    record: Vec<DVector<f64>>,
    lost_in_row: usize,
}

impl ClarabelMpc {
    /// A clarabel MPC for a design.
    pub fn new(design: &Design) -> Self {
        let nu = design.qp.nu;
        let np = design.discrete.a_pow.len();
        ClarabelMpc {
            design: design.clone(),
            estimate: None,
            record: vec![DVector::zeros(nu); np],
            lost_in_row: 0,
        }
    }
}

impl LoopController for ClarabelMpc {
    fn step(&mut self, m: &Measurement) -> StepOut {
        let d = &self.design;
        let disc = &d.discrete;
        let c = disc.control_delay_samples;
        let ns = disc.subsample_steps;
        let applied = |rec: &Vec<DVector<f64>>, j: usize| {
            rec.get(j + c)
                .cloned()
                .unwrap_or_else(|| DVector::zeros(d.qp.nu))
        };
        let steps = (m.age_s / disc.dt_s * ns as f64).round();
        let usable = m.arrived
            && m.x.iter().all(|v| v.is_finite())
            && steps >= 0.0
            && steps <= (disc.max_delay_samples * ns) as f64;
        let mut sample = "fresh";
        if usable {
            let n = steps as usize;
            let (dd, q) = (n / ns, n % ns);
            let xm = DVector::from_vec(m.x.clone()) - &d.op.x_ss;
            let mut x = &disc.frac_a[q] * xm + &disc.frac_b[q] * applied(&self.record, dd);
            x = &disc.a_pow[dd] * x;
            for j in 0..dd {
                x += &disc.a_pow_b[j] * applied(&self.record, j);
            }
            self.estimate = Some(x);
            self.lost_in_row = 0;
        } else {
            sample = if m.arrived { "stale" } else { "lost" };
            if let Some(e) = &self.estimate {
                self.estimate = Some(&disc.a * e + &disc.b * applied(&self.record, 0));
            }
            self.lost_in_row += 1;
        }
        let mut du = DVector::zeros(d.qp.nu);
        let mut status = "fallback_steady";
        let mut iterations = 0;
        if let Some(e) = &self.estimate
            && self.lost_in_row <= d.grid.controller.delay.max_lost_samples
        {
            let mut p = &disc.a_pow[c] * e;
            for j in 0..c {
                p += &disc.a_pow_b[j] * &self.record[j];
            }
            let settings = ReferenceSettings {
                tol: 1e-10,
                ..ReferenceSettings::default()
            };
            if let Ok(sol) = reference::solve_reference(&d.problem, &p, &settings)
                && let Some(u0) = sol.u.first()
            {
                du = u0.clone();
                status = if sample == "fresh" {
                    "solved"
                } else {
                    "predicted"
                };
                iterations = sol.iterations;
            }
        }
        for k in 0..du.len() {
            du[k] = du[k].clamp(d.problem.u_lower[k], d.problem.u_upper[k]);
        }
        self.record.rotate_right(1);
        if let Some(first) = self.record.first_mut() {
            *first = du.clone();
        }
        let limit = generator::pipeline::box_limit_pu(d);
        StepOut {
            command: (&d.op.u_ss + du)
                .iter()
                .map(|v| v.clamp(-limit, limit))
                .collect(),
            status,
            sample,
            iterations,
        }
    }
}

/// Build (and leak, for the life of the process) the controller data of a design with the
/// shipped controller's dimensions, exactly as the emitter would print it.
pub fn leak_data(designed: &Designed) -> Result<&'static Data, RuntimeError> {
    crate::data::build::<f64, { shipped::NZ }, { shipped::NC }, { shipped::NP }>(
        designed,
        generator::grid::Scalar::F64,
    )
    .map_err(RuntimeError::Dimensions)
}
