//! The DC circuit of each link in the plant: the stored energy as a state, the DC-voltage
//! station's own fast loop, the protection, and an energy ledger.
//!
//! Per link l (parameters from [`generator::dc::DcLink`], signs there): P_from, P_to are
//! the active powers the two ends inject into the AC network, and
//!
//! ```text
//! dW/dt = C U_DC dU_DC/dt = −(P_from + P_to + P_loss),   W = ½ C U_DC²
//! ```
//!
//! The state is ΔW = W − W_ref (U_DC = √(2W/C)): integrating the energy keeps the
//! ledger's balance ΔW + E_from + E_to + E_loss = 0 exact under RK4 (a linear invariant).
//!
//! **DC-voltage control.** The station at `dc_voltage_control` (default the `to` end) runs
//! a PI loop on the stored energy that trims its active power:
//! ΔP = 2ω_b ΔW + ω_b² ∫ΔW dt, so the linearised loop d²ΔW/dt² + 2ω_b dΔW/dt + ω_b² ΔW =
//! −d(P_from + P_to + P_loss)/dt has a double pole at −ω_b. The trim is a current
//! ΔI = ΔP V_h / |V_h|² in phase with that end's bus voltage (V_h at the untrimmed
//! current), the trimmed current is clipped to the box (35) (the station's current limit
//! in the study), then the DC-current saturation (12) of [`crate::sim::saturate_dc`] acts
//! on both ends. With a voltage margin set (below), the trim is also clipped to the
//! station's rating I_AC,max and, while a clip acts, the loop's integrator holds
//! (conditional-integration anti-windup); without one the station is the earlier model
//! (box clip only), which the shipped grid's documented results were measured with.
//!
//! **Voltage-margin control** (`hvdc[].dc_voltage_margin_pu` = m, optional). The station at
//! the other end, which follows the MPC's power command, takes over the DC voltage when
//! U_DC leaves U_ref ± m: it trims its own active power by ΔP = 2ω_b (W − W_edge), W_edge
//! the stored energy at the nearer band edge (proportional, the same ω_b), as a current in
//! phase with its bus voltage under the same clipping. This is the voltage-margin method of
//! point-to-point VSC links: with the DC-voltage station's own AC bus faulted, its power
//! collapses with its voltage while the other end keeps charging the capacitor; without a
//! margin the link then trips on over-voltage within tens of ms.
//!
//! **Protection.** When U_DC leaves [`u_dc_trip_low_pu`, `u_dc_trip_high_pu`] at the end
//! of a plant step, the link trips: both converters block (zero current, no power, no
//! loss) for the rest of the run, U_DC stays where it is, and a [`DcEvent`] is recorded.

use nalgebra::DVector;
use serde::Serialize;

use generator::dc::{DcLink, link_powers};
use generator::design::Design;
use generator::model::PlantModel;

use crate::sim::saturate_dc;

/// U_DC below this fraction of U_ref is taken as this fraction in I_dc = P/U (the link
/// trips long before: the default under-voltage threshold is 0.8).
const MIN_VOLTAGE_FRACTION: f64 = 1e-3;

/// Largest 2·ω_b·h accepted (see [`DcCircuit::check_step`]).
pub const MAX_BANDWIDTH_STEP: f64 = 0.5;

/// Per-link DC states: ΔW (pu·s), ∫ΔW dt (pu·s²), and the energies since t = 0 (pu·s)
/// injected into the AC network by the from end and the to end, and lost.
pub type LinkState = [f64; 5];

/// The DC side of the plant at one instant.
#[derive(Clone, Debug, PartialEq)]
pub struct DcState {
    /// One [`LinkState`] per link.
    pub links: Vec<LinkState>,
    /// Whether each link has tripped.
    pub tripped: Vec<bool>,
}

/// A protection trip.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct DcEvent {
    /// Time of the trip (end of the plant step where U_DC crossed the threshold), s.
    pub t_s: f64,
    /// The link's id.
    pub link: String,
    /// `over_voltage` or `under_voltage`.
    pub kind: &'static str,
    /// U_DC at the trip, pu.
    pub u_dc_pu: f64,
    /// The threshold it crossed, pu.
    pub threshold_pu: f64,
}

/// A link's energy ledger over a run, pu·s (= MJ / S_base).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct DcEnergy {
    /// The link's id.
    pub link: String,
    /// W(t_end) − W(0).
    pub stored_change_pu_s: f64,
    /// ∫ P_from dt: injected into the AC network by the from end.
    pub from_end_pu_s: f64,
    /// ∫ P_to dt.
    pub to_end_pu_s: f64,
    /// ∫ P_loss dt.
    pub loss_pu_s: f64,
}

/// The DC circuits of a design's links.
pub struct DcCircuit<'a> {
    design: &'a Design,
}

fn trim_pu(link: &DcLink, s: &LinkState) -> f64 {
    let w = link.bandwidth_rad_s;
    2.0 * w * s[0] + w * w * s[1]
}

/// The power-controlling end's voltage-margin trim, pu: 2ω_b (W − W_edge) outside the band
/// U_ref ± m (W_edge = ½ C U_edge² of the nearer edge), 0 inside or without a margin.
fn margin_trim_pu(link: &DcLink, s: &LinkState) -> f64 {
    let Some(m) = link.margin_pu else { return 0.0 };
    let w = link.energy_ref_pu_s() + s[0];
    let edge = |u: f64| 0.5 * link.c_pu * u * u;
    let (w_low, w_high) = (edge(link.u_ref_pu - m), edge(link.u_ref_pu + m));
    let excess = if w > w_high {
        w - w_high
    } else if w < w_low {
        w - w_low
    } else {
        0.0
    };
    2.0 * link.bandwidth_rad_s * excess
}

/// Add the active-power trim `dp_pu` at end `m` (bus voltage `v_m`) to the currents `u` as a
/// current in phase with `v_m`, clipped to the box (35) and to the station's rating I_AC,max
/// (a trim during a fault at the station's own bus, V_h → 0, would be huge).
/// Whether a clip acted.
fn add_trim(
    u: &mut DVector<f64>,
    nh: usize,
    m: usize,
    v_m: generator::network::C64,
    dp_pu: f64,
    box_pu: Option<f64>,
    i_ac_max_pu: Option<f64>,
) -> bool {
    let vm2 = v_m.norm_sqr();
    if dp_pu == 0.0 || vm2 <= 0.0 || m >= nh {
        return false;
    }
    let di = v_m * (dp_pu / vm2);
    u[m] += di.re;
    u[nh + m] += di.im;
    let mut clipped = false;
    if let Some(b) = box_pu {
        let (re, im) = (u[m].clamp(-b, b), u[nh + m].clamp(-b, b));
        clipped = re != u[m] || im != u[nh + m];
        u[m] = re;
        u[nh + m] = im;
    }
    if let Some(h) = i_ac_max_pu {
        let i_abs = (u[m] * u[m] + u[nh + m] * u[nh + m]).sqrt();
        if i_abs > h && i_abs > 0.0 {
            let k = h / i_abs;
            u[m] *= k;
            u[nh + m] *= k;
            clipped = true;
        }
    }
    clipped
}

fn add(s: &DcState, k: &[LinkState], a: f64) -> DcState {
    DcState {
        links: s
            .links
            .iter()
            .zip(k.iter())
            .map(|(x, d)| {
                let mut o = *x;
                for (o, d) in o.iter_mut().zip(d.iter()) {
                    *o += a * d;
                }
                o
            })
            .collect(),
        tripped: s.tripped.clone(),
    }
}

impl<'a> DcCircuit<'a> {
    /// The DC circuits of `design.dc`.
    pub fn new(design: &'a Design) -> Self {
        DcCircuit { design }
    }

    /// The links.
    pub fn links(&self) -> &[DcLink] {
        &self.design.dc
    }

    /// Check that the plant step resolves every DC-voltage loop: 2·ω_b·h ≤
    /// [`MAX_BANDWIDTH_STEP`] (RK4 is accurate well inside its stability limit |λh| < 2.78).
    pub fn check_step(&self, h_s: f64) -> Result<(), String> {
        for l in &self.design.dc {
            if 2.0 * l.bandwidth_rad_s * h_s > MAX_BANDWIDTH_STEP {
                return Err(format!(
                    "link {}: dc_voltage_bandwidth_rad_s = {} is too fast for plant_step_s = {h_s} (2·ω_b·h must be at most {MAX_BANDWIDTH_STEP}); use a smaller plant step",
                    l.id, l.bandwidth_rad_s
                ));
            }
        }
        Ok(())
    }

    /// Every link at U_ref, integrator and ledger at zero, not tripped.
    pub fn initial(&self) -> DcState {
        let n = self.design.dc.len();
        DcState {
            links: vec![[0.0; 5]; n],
            tripped: vec![false; n],
        }
    }

    /// U_DC of each link, pu.
    pub fn voltages_pu(&self, s: &DcState) -> Vec<f64> {
        self.design
            .dc
            .iter()
            .zip(s.links.iter())
            .map(|(l, st)| l.voltage_pu(l.energy_ref_pu_s() + st[0]))
            .collect()
    }

    /// The DC-voltage stations' active-power trims ΔP (pu, injected), 0 for a tripped link.
    pub fn trims_pu(&self, s: &DcState) -> Vec<f64> {
        self.design
            .dc
            .iter()
            .zip(s.links.iter().zip(s.tripped.iter()))
            .map(|(l, (st, tripped))| if *tripped { 0.0 } else { trim_pu(l, st) })
            .collect()
    }

    /// The currents the AC network sees for a command: the DC-voltage stations' trims
    /// added and clipped to the box (35), the saturation (12), tripped links at zero.
    pub fn applied_input(
        &self,
        plant: &PlantModel,
        x: &DVector<f64>,
        command: &DVector<f64>,
        s: &DcState,
    ) -> DVector<f64> {
        self.applied_input_limited(plant, x, command, s).0
    }

    /// [`Self::applied_input`], and for each link whether its DC-voltage station's trimmed
    /// current was clipped (to the box or to I_AC,max): then the station's integrator holds
    /// (conditional-integration anti-windup), so that a trim the station could not deliver,
    /// e.g. with its own bus faulted, is not dumped into the grid when the fault clears.
    fn applied_input_limited(
        &self,
        plant: &PlantModel,
        x: &DVector<f64>,
        command: &DVector<f64>,
        s: &DcState,
    ) -> (DVector<f64>, Vec<bool>) {
        let nh = plant.nh();
        let mut u = command.clone();
        let mut limited = vec![false; self.design.dc.len()];
        let v = plant.converter_voltages(x, command);
        let limit = self.design.grid.controller.constraints.current_box_pu;
        for (l, link) in self.design.dc.iter().enumerate() {
            if s.tripped.get(l).copied().unwrap_or(false) {
                continue;
            }
            let Some(st) = s.links.get(l) else { continue };
            let i_ac_max = self.design.grid.hvdc.get(l).map(|h| h.i_ac_max_pu);
            let m = link.control_end;
            // The station model of the voltage-margin scheme (a margin set): its trim also
            // clipped to I_AC,max, its integrator held while clipped. Without a margin, the
            // station as before (trim clipped to the box only, no anti-windup), so that the
            // shipped grid's documented results stand.
            let margin_station = link.margin_pu.is_some();
            let station_rating = if margin_station { i_ac_max } else { None };
            let clipped = add_trim(
                &mut u,
                nh,
                m,
                v[m],
                trim_pu(link, st),
                limit,
                station_rating,
            );
            if let Some(f) = limited.get_mut(l) {
                *f = margin_station && clipped;
            }
            // Voltage-margin control: the other end (2l + 1 ↔ 2l) holds U_DC at the band's
            // edge once the station cannot (e.g. with its own bus faulted).
            let other = m ^ 1;
            add_trim(
                &mut u,
                nh,
                other,
                v[other],
                margin_trim_pu(link, st),
                limit,
                i_ac_max,
            );
        }
        let u_dc = self.voltages_pu(s);
        let mut u = saturate_dc(self.design, plant, x, &u, Some(&u_dc));
        for (l, tripped) in s.tripped.iter().enumerate() {
            if *tripped {
                for m in [2 * l, 2 * l + 1] {
                    u[m] = 0.0;
                    u[nh + m] = 0.0;
                }
            }
        }
        (u, limited)
    }

    /// d/dt of each link's state for the applied input `u`.
    fn derivative(
        &self,
        plant: &PlantModel,
        x: &DVector<f64>,
        u: &DVector<f64>,
        s: &DcState,
        limited: &[bool],
    ) -> Vec<LinkState> {
        let nh = plant.nh();
        self.design
            .dc
            .iter()
            .enumerate()
            .map(|(l, link)| {
                let (Some(st), false) = (s.links.get(l), s.tripped.get(l).copied().unwrap_or(true))
                else {
                    return [0.0; 5];
                };
                let [sf, sto] = link_powers(plant, x, u, l);
                let (pf, pt) = (sf.re, sto.re);
                let u_dc = link
                    .voltage_pu(link.energy_ref_pu_s() + st[0])
                    .max(MIN_VOLTAGE_FRACTION * link.u_ref_pu);
                let mag = |m: usize| u[m].hypot(u[nh + m]);
                let var = link.loss_variable_pu(pf, pt, mag(2 * l), mag(2 * l + 1), u_dc);
                // In deviations from the operating point, so that the equilibrium is exact.
                let dw = -((pf + pt - link.balance_ss_pu) + (var - link.loss_variable_ss_pu));
                let held = limited.get(l).copied().unwrap_or(false);
                let integrate = if held { 0.0 } else { st[0] };
                [dw, integrate, pf, pt, link.loss_no_load_pu + var]
            })
            .collect()
    }

    /// One RK4 step of length h (s) of the AC state `x` and the DC state together, for a
    /// command held over the step.
    pub fn step(
        &self,
        plant: &PlantModel,
        x: &DVector<f64>,
        command: &DVector<f64>,
        s: &DcState,
        h: f64,
    ) -> (DVector<f64>, DcState) {
        let stage = |x: &DVector<f64>, s: &DcState| {
            let (u, limited) = self.applied_input_limited(plant, x, command, s);
            (plant.f(x, &u), self.derivative(plant, x, &u, s, &limited))
        };
        let (k1x, k1s) = stage(x, s);
        let (k2x, k2s) = stage(&(x + &k1x * (h / 2.0)), &add(s, &k1s, h / 2.0));
        let (k3x, k3s) = stage(&(x + &k2x * (h / 2.0)), &add(s, &k2s, h / 2.0));
        let (k4x, k4s) = stage(&(x + &k3x * h), &add(s, &k3s, h));
        let xn = x + (k1x + k2x * 2.0 + k3x * 2.0 + k4x) * (h / 6.0);
        let mut sn = s.clone();
        for (l, o) in sn.links.iter_mut().enumerate() {
            let (Some(a), Some(b), Some(c), Some(d)) =
                (k1s.get(l), k2s.get(l), k3s.get(l), k4s.get(l))
            else {
                continue;
            };
            for i in 0..o.len() {
                o[i] += (a[i] + 2.0 * b[i] + 2.0 * c[i] + d[i]) * (h / 6.0);
            }
        }
        (xn, sn)
    }

    /// Trip every link whose U_DC is outside its thresholds at time `t_s`.
    pub fn protect(&self, s: &mut DcState, t_s: f64, events: &mut Vec<DcEvent>) {
        let u = self.voltages_pu(s);
        for (l, link) in self.design.dc.iter().enumerate() {
            let (Some(tripped), Some(&u_dc)) = (s.tripped.get_mut(l), u.get(l)) else {
                continue;
            };
            if *tripped {
                continue;
            }
            let crossed = if u_dc > link.trip_high_pu {
                Some(("over_voltage", link.trip_high_pu))
            } else if u_dc < link.trip_low_pu {
                Some(("under_voltage", link.trip_low_pu))
            } else {
                None
            };
            if let Some((kind, threshold_pu)) = crossed {
                *tripped = true;
                events.push(DcEvent {
                    t_s,
                    link: link.id.clone(),
                    kind,
                    u_dc_pu: u_dc,
                    threshold_pu,
                });
            }
        }
    }

    /// The energy ledger of each link.
    pub fn energy(&self, s: &DcState) -> Vec<DcEnergy> {
        self.design
            .dc
            .iter()
            .zip(s.links.iter())
            .map(|(l, st)| DcEnergy {
                link: l.id.clone(),
                stored_change_pu_s: st[0],
                from_end_pu_s: st[2],
                to_end_pu_s: st[3],
                loss_pu_s: st[4],
            })
            .collect()
    }
}
