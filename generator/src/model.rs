//! The nonlinear power-system model (paper (2)–(7), (13)), shared by the generator and the
//! runtime's plant.
//!
//! State x = (θ_1 … θ_NG, θ̇_1 … θ̇_NG): EMF angles in rad (synchronous frame) and their
//! rates in rad/s. Input u = (Re I_h1 … Re I_hNH, Im I_h1 … Im I_hNH): converter current
//! injections, pu on the system base (14)–(15). Swing equation, system base:
//!
//! ```text
//! M_i θ̈_i = Pm_i − Pe_i − D_i θ̇_i / ω_s,   M_i = 2 H_i S_i / (S_base ω_s)
//! Pe_i = Re(V_g,i conj(I_g,i)),  I_g = M_g1 V_g + M_g2 I_h,  V_g,i = |E_i| e^{jθ_i}
//! ```

use nalgebra::{DMatrix, DVector};

use crate::network::{C64, ReducedNetwork};

/// The classical multi-machine model with converter current injections.
#[derive(Clone, Debug, PartialEq)]
pub struct PlantModel {
    /// The Kron-reduced network.
    pub network: ReducedNetwork,
    /// |E'_i|, pu: constant EMF magnitudes.
    pub e_mag_pu: Vec<f64>,
    /// Pm_i, pu on the system base: mechanical power.
    pub pm_pu: Vec<f64>,
    /// M_i = 2 H_i S_i / (S_base ω_s), pu·s²/rad.
    pub inertia_pu_s2: Vec<f64>,
    /// D_i S_i / (S_base ω_s), pu·s/rad: damping torque per rad/s of speed deviation.
    pub damping_pu_s: Vec<f64>,
}

impl PlantModel {
    /// NG, the number of machines.
    pub fn ng(&self) -> usize {
        self.e_mag_pu.len()
    }
    /// NH, the number of converter ends.
    pub fn nh(&self) -> usize {
        self.network.mg2.ncols()
    }

    /// EMF phasors V_g,i = |E_i| e^{jθ_i} for the angles in `x`.
    pub fn emf(&self, x: &DVector<f64>) -> DVector<C64> {
        DVector::from_iterator(
            self.ng(),
            self.e_mag_pu
                .iter()
                .zip(x.iter())
                .map(|(&e, &th)| C64::from_polar(e, th)),
        )
    }

    /// Complex converter currents I_h from u = (Re…, Im…).
    pub fn converter_currents(&self, u: &DVector<f64>) -> DVector<C64> {
        let nh = self.nh();
        DVector::from_fn(nh, |m, _| C64::new(u[m], u[nh + m]))
    }

    /// Machine currents I_g = M_g1 V_g + M_g2 I_h (2).
    pub fn machine_currents(&self, x: &DVector<f64>, u: &DVector<f64>) -> DVector<C64> {
        &self.network.mg1 * self.emf(x) + &self.network.mg2 * self.converter_currents(u)
    }

    /// Converter bus voltages V_h = M_h1 V_g + M_h2 I_h (25).
    pub fn converter_voltages(&self, x: &DVector<f64>, u: &DVector<f64>) -> DVector<C64> {
        &self.network.mh1 * self.emf(x) + &self.network.mh2 * self.converter_currents(u)
    }

    /// Electrical powers Pe_i = Re(V_g,i conj(I_g,i)), pu (6).
    pub fn electrical_power(&self, x: &DVector<f64>, u: &DVector<f64>) -> DVector<f64> {
        let e = self.emf(x);
        let i = self.machine_currents(x, u);
        DVector::from_fn(self.ng(), |k, _| (e[k] * i[k].conj()).re)
    }

    /// ẋ = f(x, u) (13): (θ̇, θ̈) in (rad/s, rad/s²).
    pub fn f(&self, x: &DVector<f64>, u: &DVector<f64>) -> DVector<f64> {
        let ng = self.ng();
        let pe = self.electrical_power(x, u);
        DVector::from_fn(2 * ng, |r, _| {
            if r < ng {
                x[ng + r]
            } else {
                let k = r - ng;
                (self.pm_pu[k] - pe[k] - self.damping_pu_s[k] * x[ng + k]) / self.inertia_pu_s2[k]
            }
        })
    }

    /// ∂Pe/∂θ (NG × NG, pu/rad) and ∂Pe/∂u (NG × 2NH, pu/pu), analytic.
    pub fn power_jacobians(
        &self,
        x: &DVector<f64>,
        u: &DVector<f64>,
    ) -> (DMatrix<f64>, DMatrix<f64>) {
        let (ng, nh) = (self.ng(), self.nh());
        let e = self.emf(x);
        let i = self.machine_currents(x, u);
        let mg1 = &self.network.mg1;
        let mg2 = &self.network.mg2;
        let dpe_dth = DMatrix::from_fn(ng, ng, |r, k| {
            let cross = (e[r] * (mg1[(r, k)] * e[k]).conj()).im;
            if r == k {
                cross - (e[r] * i[r].conj()).im
            } else {
                cross
            }
        });
        let dpe_du = DMatrix::from_fn(ng, 2 * nh, |r, c| {
            let m = c % nh.max(1);
            let w = e[r] * mg2[(r, m)].conj();
            if c < nh { w.re } else { w.im }
        });
        (dpe_dth, dpe_du)
    }

    /// The analytic Jacobians Â = ∂f/∂x (2NG × 2NG) and B̂ = ∂f/∂u (2NG × 2NH) (17).
    pub fn jacobians(&self, x: &DVector<f64>, u: &DVector<f64>) -> (DMatrix<f64>, DMatrix<f64>) {
        let (ng, nh) = (self.ng(), self.nh());
        let (dpe_dth, dpe_du) = self.power_jacobians(x, u);
        let mut a = DMatrix::zeros(2 * ng, 2 * ng);
        let mut b = DMatrix::zeros(2 * ng, 2 * nh);
        for k in 0..ng {
            a[(k, ng + k)] = 1.0;
            let m = self.inertia_pu_s2[k];
            for j in 0..ng {
                a[(ng + k, j)] = -dpe_dth[(k, j)] / m;
            }
            a[(ng + k, ng + k)] = -self.damping_pu_s[k] / m;
            for c in 0..2 * nh {
                b[(ng + k, c)] = -dpe_du[(k, c)] / m;
            }
        }
        (a, b)
    }
}
