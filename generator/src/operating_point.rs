//! Stage 2b: the operating point (x_ss, u_ss) and the dynamic model around it.
//!
//! In: a validated [`Grid`]. Out: [`OperatingPoint`]: the base-case power flow, the load
//! admittances (constant impedance at the power-flow voltage), the nonlinear
//! [`PlantModel`] with Pm chosen so that f(x_ss, u_ss) = 0 (16), and x_ss, u_ss.
//!
//! Two ways (grid.json `operating_point.kind`):
//! - `power_flow`: E' = V + (Ra + jX'd) I from the power flow, θ_ss = ∠E', the converter
//!   currents from their scheduled injections, Pm = Pe.
//! - `explicit`: θ_ss and u_ss given (paper (29)–(34)); |E'| from the base-case power flow;
//!   Pm := Pe(θ_ss, u_ss).
//!
//! Every phasor is expressed in the frame where the first machine's EMF angle is 0 (the
//! paper's convention); `frame_rotation_rad` is the slack-frame angle that was subtracted.

use nalgebra::{DMatrix, DVector};

use crate::error::GenError;
use crate::grid::{Grid, OperatingPointSpec};
use crate::model::PlantModel;
use crate::network::{self, C64, Topology};
use crate::powerflow::PowerFlow;
use crate::powerflow_limits;
use crate::sparse::{self, SparseY};

/// ‖f(x_ss, u_ss)‖∞ above this (rad/s or rad/s²) is an error.
pub const EQUILIBRIUM_TOLERANCE: f64 = 1e-8;

/// The operating point and the model around it.
#[derive(Clone, Debug, PartialEq)]
pub struct OperatingPoint {
    /// The base-case power flow (slack frame).
    pub power_flow: PowerFlow,
    /// The angle (rad) subtracted from every slack-frame phasor so that θ_1 = 0.
    pub frame_rotation_rad: f64,
    /// Load admittance per bus, pu (P − jQ)/|V|², in `grid.buses` order.
    pub load_admittance_pu: Vec<C64>,
    /// Bus admittance matrix including the load admittances (nb × nb, pu), sparse.
    pub y_net: SparseY,
    /// The nonlinear model with Pm set for equilibrium.
    pub plant: PlantModel,
    /// x_ss = (θ_ss, θ̇_ss), rad and rad/s.
    pub x_ss: DVector<f64>,
    /// u_ss = (Re I_h,ss, Im I_h,ss), pu.
    pub u_ss: DVector<f64>,
    /// ‖f(x_ss, u_ss)‖∞.
    pub residual: f64,
}

impl OperatingPoint {
    /// Converter voltages V_h at the operating point, pu.
    pub fn converter_voltages(&self) -> DVector<C64> {
        self.plant.converter_voltages(&self.x_ss, &self.u_ss)
    }
    /// Complex power injected by each converter end at the operating point, pu.
    pub fn converter_power(&self) -> Vec<C64> {
        let v = self.converter_voltages();
        let i = self.plant.converter_currents(&self.u_ss);
        v.iter().zip(i.iter()).map(|(v, i)| v * i.conj()).collect()
    }
}

/// Load admittances y = (P − jQ)/|V|² per bus at the power-flow voltages; each static
/// generator adds a negative one at its power-flow output, −(P_g − jQ_g)/|V|².
pub fn load_admittances(grid: &Grid, pf: &PowerFlow) -> Vec<C64> {
    let index = grid.bus_index();
    let base = grid.system.base_mva;
    let mut y = vec![C64::new(0.0, 0.0); grid.buses.len()];
    for l in &grid.loads {
        if let Some(&i) = index.get(&l.bus) {
            let vm2 = pf.v[i].norm_sqr();
            y[i] += C64::new(l.p_mw / base, -l.q_mvar / base) / vm2;
        }
    }
    for (u, s) in grid.static_generators.iter().zip(&pf.static_s_pu) {
        if let Some(&i) = index.get(&u.bus) {
            y[i] -= s.conj() / pf.v[i].norm_sqr();
        }
    }
    y
}

/// Build the nonlinear model for a network topology, given EMF magnitudes and Pm.
pub fn plant_for(
    grid: &Grid,
    y_net: &DMatrix<C64>,
    e_mag_pu: Vec<f64>,
    pm_pu: Vec<f64>,
) -> Result<PlantModel, GenError> {
    Ok(plant_with_network(
        grid,
        network::reduce(grid, y_net)?,
        e_mag_pu,
        pm_pu,
    ))
}

/// Build the nonlinear model around a reduced network.
pub fn plant_with_network(
    grid: &Grid,
    network: network::ReducedNetwork,
    e_mag_pu: Vec<f64>,
    pm_pu: Vec<f64>,
) -> PlantModel {
    let base = grid.system.base_mva;
    let ws = grid.omega_s();
    PlantModel {
        network,
        e_mag_pu,
        pm_pu,
        inertia_pu_s2: grid
            .generators
            .iter()
            .map(|g| 2.0 * g.h_s * g.s_mva / (base * ws))
            .collect(),
        damping_pu_s: grid
            .generators
            .iter()
            .map(|g| g.d_pu * g.s_mva / (base * ws))
            .collect(),
    }
}

/// The network matrix with loads, for a topology (the runtime passes faults and trips here).
pub fn network_with_loads(grid: &Grid, load_y: &[C64], topology: &Topology) -> DMatrix<C64> {
    let mut y = network::bus_admittance(grid, topology);
    for (k, yl) in load_y.iter().enumerate() {
        if let Some(e) = y.get_mut((k, k)) {
            *e += *yl;
        }
    }
    y
}

/// Which linear algebra the power flow and the Kron reduction use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Path {
    /// Sparse above [`sparse::DENSE_MAX_BUSES`] buses, dense otherwise.
    Auto,
    /// Dense matrices (LU of the full Jacobian, inverse of Y_rr).
    Dense,
    /// Sparse matrices (faer's sparse LU, [`crate::sparse`]).
    Sparse,
}

/// Compute the operating point from the grid's `operating_point` section.
pub fn compute(grid: &Grid) -> Result<OperatingPoint, GenError> {
    compute_with(grid, Path::Auto)
}

/// [`compute`] with the dense or the sparse linear algebra ([`Path`]).
pub fn compute_with(grid: &Grid, path: Path) -> Result<OperatingPoint, GenError> {
    let use_sparse = match path {
        Path::Auto => grid.buses.len() > sparse::DENSE_MAX_BUSES,
        Path::Dense => false,
        Path::Sparse => true,
    };
    let ybus = sparse::bus_admittance(grid, &Topology::default())?;
    let pf = if use_sparse {
        powerflow_limits::solve(grid, &ybus)?
    } else {
        powerflow_limits::solve(grid, &network::bus_admittance(grid, &Topology::default()))?
    };
    let load_y = load_admittances(grid, &pf);
    let y_net = ybus.with_diagonal(&load_y)?;
    let network = if use_sparse {
        sparse::reduce(grid, &y_net)?
    } else {
        network::reduce(
            grid,
            &network_with_loads(grid, &load_y, &Topology::default()),
        )?
    };
    let index = grid.bus_index();
    let ng = grid.generators.len();
    let nh = grid.n_converters();
    // EMF behind Ra + jX'd from the power-flow terminal conditions (slack frame).
    let emf: Vec<C64> = grid
        .generators
        .iter()
        .enumerate()
        .map(|(k, g)| {
            let v = pf.v[index.get(&g.bus).copied().unwrap_or(0)];
            let s = C64::new(pf.gen_p_pu[k], pf.gen_q_pu[k]);
            let i = (s / v).conj();
            v + network::machine_impedance(grid, k) * i
        })
        .collect();
    let rotation = emf.first().map(|e| e.arg()).unwrap_or(0.0);
    let e_mag: Vec<f64> = emf.iter().map(|e| e.norm()).collect();
    let (theta, theta_dot, u) = match &grid.operating_point {
        OperatingPointSpec::PowerFlow => {
            let rot = C64::from_polar(1.0, -rotation);
            let mut u = DVector::zeros(2 * nh);
            for (m, s) in pf.converter_s_pu.iter().enumerate() {
                let bus = grid.converter_bus(m).and_then(|b| index.get(&b).copied());
                let v = pf.v[bus.unwrap_or(0)];
                let i = (s / v).conj() * rot;
                u[m] = i.re;
                u[nh + m] = i.im;
            }
            let theta: Vec<f64> = emf.iter().map(|e| e.arg() - rotation).collect();
            (theta, vec![0.0; ng], u)
        }
        OperatingPointSpec::Explicit {
            theta_rad,
            theta_dot_rad_s,
            i_re_pu,
            i_im_pu,
        } => {
            let u = DVector::from_iterator(2 * nh, i_re_pu.iter().chain(i_im_pu).copied());
            let td = theta_dot_rad_s.clone().unwrap_or_else(|| vec![0.0; ng]);
            (theta_rad.clone(), td, u)
        }
    };
    let x_ss = DVector::from_iterator(2 * ng, theta.iter().chain(theta_dot.iter()).copied());
    let mut plant = plant_with_network(grid, network, e_mag, vec![0.0; ng]);
    plant.pm_pu = plant.electrical_power(&x_ss, &u).iter().copied().collect();
    let fx = plant.f(&x_ss, &u);
    let (worst_k, residual) = fx.iter().enumerate().fold((0, 0.0f64), |(wk, w), (k, v)| {
        if !v.is_finite() || v.abs() > w {
            (
                k,
                if v.is_finite() {
                    v.abs()
                } else {
                    f64::INFINITY
                },
            )
        } else {
            (wk, w)
        }
    });
    if residual > EQUILIBRIUM_TOLERANCE || !residual.is_finite() {
        let name = grid
            .generators
            .get(worst_k % ng.max(1))
            .map(|g| g.id.as_str())
            .unwrap_or("?");
        let what = if worst_k < ng { "dθ/dt" } else { "d²θ/dt²" };
        return Err(GenError::NotEquilibrium {
            residual,
            tolerance: EQUILIBRIUM_TOLERANCE,
            worst: format!("{what} of {name} = {:e}", fx[worst_k]),
        });
    }
    Ok(OperatingPoint {
        power_flow: pf,
        frame_rotation_rad: rotation,
        load_admittance_pu: load_y,
        y_net,
        plant,
        x_ss,
        u_ss: u,
        residual,
    })
}
