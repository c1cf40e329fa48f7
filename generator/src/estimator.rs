//! Stage 5b: the state estimator's design, from PMU phasors to (θ, θ̇).
//!
//! In: the [`Design`] (the discrete model (A, B) at T, the reduced network, the operating
//! point) and the grid's `measurement` section ([`crate::grid::MeasurementDesign`]). Out:
//! [`EstimatorDesign`]: the PMUs, the linear measurement model y = C x̃ + v, the noise
//! levels, and the steady-state Kalman gain from the DARE of the dual problem.
//!
//! Measurement rows, two per PMU:
//!
//! ```text
//! machine PMU (machine i):  E'_i = V_i + (Ra_i + jX'd_i)·I_i   (exact in the classical model)
//!                           y = (arg E'_i − θ_ss,i,  2π(f − f₀))
//!                             ≈ (θ̃_i,  Σ_j Im((δ_ij − Z_i M_g1[i,j]) j V_g,ss,j / V_t,ss,i) θ̃̇_j) + v
//!                           (f is the terminal voltage's frequency, d/dt arg V_i, not the rotor's)
//! converter PMU (end m):    r_m = V_h,m − Σ_n M_h2[m,n] I_h,n  = Σ_i M_h1[m,i] |E_i| e^{jθ_i}
//!                           y = (Re, Im)(r_m − r_ss,m) ≈ Σ_i (Re, Im)(j M_h1[m,i] V_g,ss,i) θ̃_i + v
//! ```
//!
//! A TVE bound ε (`tve_pct`/100) is modelled as an error uniform in the disc of radius ε|X|
//! (variance ε²|X|²/4 per component), a frequency-error bound e as uniform in [−e, e]
//! (variance e²/3). The process noise is on the speeds (σ_w² per sample) and, integrated,
//! on the angles ((σ_w T/2)²). The prior covariance P solves the dual DARE
//! P = A P Aᵀ − A P Cᵀ (C P Cᵀ + R)⁻¹ C P Aᵀ + Q and the gain is K = P Cᵀ (C P Cᵀ + R)⁻¹.
//! The pair (A, C) must be observable: otherwise the design is refused with the list of
//! states that the PMUs cannot see.

use nalgebra::{DMatrix, DVector};

use crate::design::Design;
use crate::error::GenError;
use crate::grid::{Pmu, PmuTarget};
use crate::linalg;
use crate::network::{C64, machine_impedance};

/// |V| above this is an implausible voltage phasor, pu.
pub const VOLTAGE_PLAUSIBLE_PU: f64 = 2.0;
/// |I| above this is an implausible current phasor, pu on the system base.
pub const CURRENT_PLAUSIBLE_PU: f64 = 50.0;
/// |f − f₀| above this fraction of f₀ is an implausible frequency (0.1 pu, as the
/// controller's speed gate).
pub const FREQUENCY_PLAUSIBLE_PU: f64 = 0.1;
/// Relative singular value of the observability matrix below which a direction is
/// unobservable.
pub const OBSERVABILITY_TOLERANCE: f64 = 1e-9;

/// The estimator's design.
#[derive(Clone, Debug, PartialEq)]
pub struct EstimatorDesign {
    /// The PMUs, machine PMUs and converter PMUs in the order of the grid's `measurement`.
    pub pmus: Vec<Pmu>,
    /// C, NY × NX (NY = 2·N_PMU): rad/rad, (rad/s)/(rad/s) on machine rows; pu/rad on
    /// converter rows.
    pub c: DMatrix<f64>,
    /// Standard deviation of each row's noise (NY): rad, rad/s, pu.
    pub noise_std: DVector<f64>,
    /// Q, NX × NX: process-noise covariance per sample (rad², (rad/s)²).
    pub q: DMatrix<f64>,
    /// P, NX × NX: the prior (one-step predicted) error covariance, the dual DARE's solution.
    pub p: DMatrix<f64>,
    /// K, NX × NY: x̃ ← x̃⁻ + K (y − C x̃⁻).
    pub gain: DMatrix<f64>,
    /// ρ((I − K C) A): the spectral radius of the estimation-error dynamics (< 1).
    pub error_spectral_radius: f64,
    /// Ra_i, pu on the system base (NG).
    pub machine_r_pu: DVector<f64>,
    /// X'd_i, pu on the system base (NG).
    pub machine_x_pu: DVector<f64>,
    /// |E_i|, pu (NG).
    pub emf_pu: DVector<f64>,
    /// M_h2 (NH × NH, pu impedance): real part.
    pub mh2_re: DMatrix<f64>,
    /// M_h2: imaginary part.
    pub mh2_im: DMatrix<f64>,
    /// r_ss = M_h1 V_g,ss (NH, pu): real part.
    pub r_ss_re: DVector<f64>,
    /// r_ss: imaginary part.
    pub r_ss_im: DVector<f64>,
    /// f₀, Hz.
    pub nominal_frequency_hz: f64,
    /// Samples the estimator waits for the frames of one time stamp.
    pub pdc_wait_samples: usize,
    /// Relative |E'| tolerance of a machine frame.
    pub emf_tolerance: f64,
}

impl EstimatorDesign {
    /// N_PMU.
    pub fn n_pmu(&self) -> usize {
        self.pmus.len()
    }
    /// The emitted target index of each PMU: g for machine g, NG + m for converter end m.
    pub fn targets(&self) -> Vec<usize> {
        let ng = self.emf_pu.len();
        self.pmus
            .iter()
            .map(|p| match p.target {
                PmuTarget::Machine(g) => g,
                PmuTarget::Converter(m) => ng + m,
            })
            .collect()
    }
}

fn state_name(design: &Design, k: usize) -> String {
    let ng = design.op.x_ss.len() / 2;
    let (sym, g) = if k < ng { ("θ", k) } else { ("θ̇", k - ng) };
    match design.grid.generators.get(g) {
        Some(m) => format!("{sym}_{} ({} at bus {})", g + 1, m.id, m.bus),
        None => format!("{sym}_{}", g + 1),
    }
}

/// The states of x̃ that (A, C) cannot observe: every state with a component above 0.1 in
/// a unit vector of the observability matrix's numerical null space.
pub fn unobservable_states(a: &DMatrix<f64>, c: &DMatrix<f64>) -> Vec<usize> {
    let n = a.nrows();
    if c.nrows() == 0 {
        return (0..n).collect();
    }
    let mut blocks = Vec::with_capacity(n);
    let mut ck = c.clone();
    for _ in 0..n {
        let scale = ck.norm().max(f64::MIN_POSITIVE);
        blocks.push(&ck / scale);
        ck = &ck * a;
    }
    let rows: usize = blocks.iter().map(|b| b.nrows()).sum();
    let mut o = DMatrix::zeros(rows, n);
    let mut r0 = 0;
    for b in &blocks {
        o.view_mut((r0, 0), (b.nrows(), n)).copy_from(b);
        r0 += b.nrows();
    }
    // The null space of O is that of OᵀO (n × n, symmetric).
    let gram = o.transpose() * &o;
    let eig = gram.symmetric_eigen();
    let largest = eig.eigenvalues.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let mut out = Vec::new();
    for (j, &lambda) in eig.eigenvalues.iter().enumerate() {
        // σ_j² = λ_j: compare σ_j / σ_max with the tolerance.
        if lambda <= largest * OBSERVABILITY_TOLERANCE * OBSERVABILITY_TOLERANCE {
            for k in 0..n {
                if eig.eigenvectors[(k, j)].abs() > 0.1 && !out.contains(&k) {
                    out.push(k);
                }
            }
        }
    }
    out.sort_unstable();
    out
}

/// Design the estimator for `design` (its grid's `measurement` section).
///
/// Errors: a `measurement` key out of range or a bad PMU placement (validated with the
/// grid), an unobservable state (naming every state the PMUs cannot see), or a dual DARE
/// without a stabilising solution.
pub fn design(design: &Design) -> Result<EstimatorDesign, GenError> {
    let grid = &design.grid;
    let spec = &grid.measurement;
    let pmus = spec.pmus(grid)?;
    let op = &design.op;
    let plant = &op.plant;
    let (nx, ng, nh) = (op.x_ss.len(), plant.ng(), plant.nh());
    let dt = design.discrete.dt_s;
    let a = &design.discrete.a;
    let ny = 2 * pmus.len();
    let tve = spec.tve_pct / 100.0;
    let e_ss = plant.emf(&op.x_ss);
    let ig_ss = plant.machine_currents(&op.x_ss, &op.u_ss);
    let ih_ss = plant.converter_currents(&op.u_ss);
    let vh_ss = plant.converter_voltages(&op.x_ss, &op.u_ss);
    let z: Vec<C64> = (0..ng).map(|g| machine_impedance(grid, g)).collect();
    let mh1 = &plant.network.mh1;
    let mh2 = &plant.network.mh2;
    let mut c = DMatrix::zeros(ny, nx);
    let mut std = DVector::zeros(ny);
    let f_err_hz = spec.frequency_error_mhz * 1e-3;
    let speed_std = 2.0 * std::f64::consts::PI * f_err_hz / 3f64.sqrt();
    for (p, pmu) in pmus.iter().enumerate() {
        let (r0, r1) = (2 * p, 2 * p + 1);
        match pmu.target {
            PmuTarget::Machine(g) => {
                c[(r0, g)] = 1.0;
                let zg = z.get(g).copied().unwrap_or_default();
                let zi = zg * ig_ss[g];
                let v = e_ss[g] - zi;
                // The terminal frequency: d/dt arg V_t,g with V_t = E − Z (M_g1 E + M_g2 I_h),
                // linearised (the inputs held): Σ_j Im((δ_gj − Z M_g1[g,j]) j E_j / V_t,g) θ̃̇_j.
                for j in 0..ng {
                    let t = if j == g {
                        C64::new(1.0, 0.0)
                    } else {
                        C64::new(0.0, 0.0)
                    } - zg * plant.network.mg1[(g, j)];
                    let w = t * C64::new(0.0, 1.0) * e_ss[j] / v;
                    c[(r1, ng + j)] = w.im;
                }
                let var = (v.norm_sqr() + zi.norm_sqr()) * tve * tve / 4.0;
                std[r0] = var.sqrt() / e_ss[g].norm().max(f64::MIN_POSITIVE);
                std[r1] = speed_std;
            }
            PmuTarget::Converter(m) => {
                for i in 0..ng {
                    let w = mh1[(m, i)] * e_ss[i];
                    c[(r0, i)] = -w.im;
                    c[(r1, i)] = w.re;
                }
                let mut var = vh_ss[m].norm_sqr();
                for n in 0..nh {
                    var += (mh2[(m, n)] * ih_ss[n]).norm_sqr();
                }
                let s = (var * tve * tve / 4.0).sqrt();
                std[r0] = s;
                std[r1] = s;
            }
        }
    }
    let bad = unobservable_states(a, &c);
    if !bad.is_empty() {
        let names: Vec<String> = bad.iter().map(|&k| state_name(design, k)).collect();
        let placed: Vec<u32> = pmus.iter().map(|p| p.bus).collect();
        return Err(GenError::invalid(
            "measurement",
            "pmu_buses",
            format!("{placed:?}"),
            format!(
                "the estimator cannot observe {} from these PMUs (the pair (A, C) is unobservable); add a PMU at a machine's terminal bus or at every converter bus",
                names.join(", ")
            ),
        ));
    }
    let sw = spec.process_noise_rad_s;
    let mut q = DMatrix::zeros(nx, nx);
    for g in 0..ng {
        q[(g, g)] = (sw * dt / 2.0).powi(2);
        q[(ng + g, ng + g)] = sw * sw;
    }
    let r = DMatrix::from_diagonal(&std.map(|s| s * s));
    let dual = linalg::dare(&a.transpose(), &c.transpose(), &q, &r).map_err(|e| {
        GenError::Numerical {
            stage: "state estimator (dual DARE)",
            message: format!(
                "{e}; check measurement.tve_pct, measurement.frequency_error_mhz, measurement.process_noise_rad_s"
            ),
        }
    })?;
    let p = dual.p;
    let s = &c * &p * c.transpose() + &r;
    let s_inv = s.try_inverse().ok_or_else(|| GenError::Numerical {
        stage: "state estimator (gain)",
        message: "C P Cᵀ + R is singular".into(),
    })?;
    let gain = &p * c.transpose() * s_inv;
    let err = (DMatrix::identity(nx, nx) - &gain * &c) * a;
    let rho = linalg::complex_eigenvalues(&err, "(I − K C) A")
        .map_err(|e| GenError::Numerical {
            stage: "state estimator (error dynamics)",
            message: e.to_string(),
        })?
        .iter()
        .map(|l| l.norm())
        .fold(0.0, f64::max);
    if rho.is_nan() || rho >= 1.0 {
        return Err(GenError::Numerical {
            stage: "state estimator (error dynamics)",
            message: format!("ρ((I − K C) A) = {rho} is not below 1"),
        });
    }
    let r_ss = mh1 * &e_ss;
    Ok(EstimatorDesign {
        pmus,
        c,
        noise_std: std,
        q,
        p,
        gain,
        error_spectral_radius: rho,
        machine_r_pu: DVector::from_iterator(ng, z.iter().map(|z| z.re)),
        machine_x_pu: DVector::from_iterator(ng, z.iter().map(|z| z.im)),
        emf_pu: DVector::from_vec(plant.e_mag_pu.clone()),
        mh2_re: mh2.map(|z| z.re),
        mh2_im: mh2.map(|z| z.im),
        r_ss_re: r_ss.map(|z| z.re),
        r_ss_im: r_ss.map(|z| z.im),
        nominal_frequency_hz: grid.system.f_hz,
        pdc_wait_samples: spec.pdc_wait(grid),
        emf_tolerance: spec.emf_tolerance,
    })
}
