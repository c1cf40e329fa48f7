//! Stage 4: discretisation and the delay-compensation tables (paper (20)–(21), §III-B).
//!
//! In: [`ContinuousModel`] and the controller's sample time and delay model. Out:
//! [`DiscreteModel`]: `A`, `B` by exact zero-order hold (default) or Euler forward, plus the
//! offline tables that the embedded predictor uses to turn a delayed measurement into the
//! current state:
//!
//! ```text
//! measurement x̂ = x(t_k − τ),  τ = (d + q/S)·T,  d ∈ 0…d_max,  q ∈ 0…S−1
//! x(t_{k−d}) = Φ_q x̂ + Γ_q u_{k−d−1}                 (the partial interval, q > 0)
//! x(t_k)     = A^d x(t_{k−d}) + Σ_{j=0}^{d−1} A^j B u_{k−1−j}
//! ```
//!
//! where `u_j` are the inputs the controller itself applied (its own record, Maciejowski
//! §2.5). A control-signal delay of `c` samples adds `c` more steps with the inputs already
//! committed. An age that is not on the sub-sample grid T/S is rounded to the nearest grid
//! point; the prediction error this leaves is bounded by the state change over T/(2S).

use nalgebra::DMatrix;

use crate::error::GenError;
use crate::grid::{ControllerSpec, Discretisation};
use crate::linalg;
use crate::linearise::ContinuousModel;

/// The discrete model and its delay tables.
#[derive(Clone, Debug, PartialEq)]
pub struct DiscreteModel {
    /// T, s: the sample time.
    pub dt_s: f64,
    /// Method used for `a`, `b` and the fractional tables.
    pub method: Discretisation,
    /// A, NX × NX: x̃_{k+1} = A x̃_k + B ũ_k.
    pub a: DMatrix<f64>,
    /// B, NX × NU, rad/pu and rad/(s·pu).
    pub b: DMatrix<f64>,
    /// d_max, samples: the oldest measurement that is compensated.
    pub max_delay_samples: usize,
    /// c, samples: the control-signal delay.
    pub control_delay_samples: usize,
    /// S: sub-sample steps per T for fractional ages.
    pub subsample_steps: usize,
    /// A^j for j = 0 … d_max + c (NX × NX each).
    pub a_pow: Vec<DMatrix<f64>>,
    /// A^j B for j = 0 … d_max + c − 1 (NX × NU each).
    pub a_pow_b: Vec<DMatrix<f64>>,
    /// Φ_q = e^{Â qT/S} (or its Euler form), q = 0 … S−1 (NX × NX).
    pub frac_a: Vec<DMatrix<f64>>,
    /// Γ_q = ∫₀^{qT/S} e^{Âs} ds B̂ (or its Euler form), q = 0 … S−1 (NX × NU).
    pub frac_b: Vec<DMatrix<f64>>,
}

fn numerical(stage: &'static str) -> impl Fn(linalg::LinalgError) -> GenError {
    move |e| GenError::Numerical {
        stage,
        message: e.to_string(),
    }
}

/// Discretise with one method (no delay tables): (A, B).
pub fn discretise_pair(
    model: &ContinuousModel,
    dt_s: f64,
    method: Discretisation,
) -> Result<(DMatrix<f64>, DMatrix<f64>), GenError> {
    let d = match method {
        Discretisation::Zoh => linalg::zoh(&model.a, &model.b, dt_s),
        Discretisation::Euler => linalg::euler(&model.a, &model.b, dt_s),
    }
    .map_err(numerical("discretisation"))?;
    Ok((d.a, d.b))
}

/// Discretise and build the delay tables.
pub fn discretise(
    model: &ContinuousModel,
    spec: &ControllerSpec,
) -> Result<DiscreteModel, GenError> {
    let dt_s = spec.dt_s;
    let method = spec.discretisation;
    let (a, b) = discretise_pair(model, dt_s, method)?;
    let d_max = spec.delay.max_measurement_delay_samples;
    let c = spec.delay.control_delay_samples;
    let s = spec.delay.subsample_steps;
    let nx = a.nrows();
    let mut a_pow = vec![DMatrix::identity(nx, nx)];
    let mut a_pow_b = Vec::new();
    for j in 0..(d_max + c) {
        let prev = a_pow
            .get(j)
            .cloned()
            .unwrap_or_else(|| DMatrix::identity(nx, nx));
        a_pow_b.push(&prev * &b);
        a_pow.push(&a * prev);
    }
    let mut frac_a = Vec::with_capacity(s);
    let mut frac_b = Vec::with_capacity(s);
    frac_a.push(DMatrix::identity(nx, nx));
    frac_b.push(DMatrix::zeros(nx, b.ncols()));
    for q in 1..s {
        let (fa, fb) = discretise_pair(model, dt_s * q as f64 / s as f64, method)?;
        frac_a.push(fa);
        frac_b.push(fb);
    }
    Ok(DiscreteModel {
        dt_s,
        method,
        a,
        b,
        max_delay_samples: d_max,
        control_delay_samples: c,
        subsample_steps: s,
        a_pow,
        a_pow_b,
        frac_a,
        frac_b,
    })
}
