//! PSS/E TWO-TERMINAL DC DATA (line-commutated converters): the record and the converters'
//! steady state at given AC voltages, as the active and reactive power each converter
//! takes from (rectifier) or gives to (inverter) its AC bus.
//!
//! The equations (PSS/E Program Operation Manual, "Two-terminal dc transmission lines";
//! Kundur, *Power System Stability and Control*, §10.2), per converter with N bridges in
//! series, the AC bus voltage V (pu), the converter transformer's primary base EBAS (kV),
//! ratio TR and tap TAP:
//! - valve-side AC voltage E = V·EBAS·TR/TAP (kV, line to line), no-load DC voltage of one
//!   bridge V_d0 = 3√2/π·E (kV);
//! - DC voltage V_d = N·(V_d0·cos θ − (3/π·X_c + 2·R_c)·I_d) (kV), θ the rectifier's firing
//!   angle α or the inverter's extinction angle γ, X_c, R_c the commutating reactance and
//!   resistance per bridge (Ω), I_d the DC current (kA);
//! - power factor cos φ = V_d/(N·V_d0) (the usual approximation of the commutation
//!   overlap), AC power P = V_d·I_d (MW, the valves lossless), Q = P·tan φ (MVAr,
//!   consumed by both converters);
//! - the control: the inverter holds the compounded voltage V_di + RCOMP·I_d at VSCHD, the
//!   rectifier the scheduled power (MDC 1: SETVL > 0 MW at the rectifier's DC terminal,
//!   SETVL < 0 at the inverter's) or current (MDC 2: SETVL in A); V_dr = V_di + RDC·I_d.
//!   With MDC 1 at the rectifier, V_dr·I_d = SETVL gives (RDC − RCOMP)·I_d² + VSCHD·I_d −
//!   SETVL = 0; at the inverter, (VSCHD − RCOMP·I_d)·I_d = |SETVL|.
//! - each converter's angle follows from its V_d at the tap the file stores (TAPR, TAPI); if
//!   it falls outside [ANMN, ANMX], the tap moves in steps STP from TMN to the step closest
//!   to putting the angle at the violated limit, within [TMN, TMX] (PSS/E's tap adjustment);
//!   if the angle still cannot be within its limits the line has no operating point here.
//!
//! The converters' P and Q depend on the AC voltages: [`super::psse::import`] computes them
//! first at the voltages the file stores, then re-solves them with the AC power flow
//! ([`resolve_with_power_flow`], outer iterations to a fixed point). Not modelled (each
//! reported): the DC-voltage mode switch (VCMOD), the current margin (DELTI) and the
//! capacitor of a capacitor-commutated converter (XCAP).

use super::psse_raw::{RawError, Record};

/// One converter of a two-terminal DC line (line 2: rectifier, line 3: inverter).
#[derive(Clone, Debug, PartialEq)]
pub struct RawLccConverter {
    /// IPR / IPI: the AC bus.
    pub bus: u32,
    /// NBR / NBI: bridges in series (0: no converter).
    pub bridges: u32,
    /// ANMXR / ANMXI: largest firing (extinction) angle, degrees.
    pub angle_max_deg: f64,
    /// ANMNR / ANMNI: smallest firing (extinction) angle, degrees.
    pub angle_min_deg: f64,
    /// RCR / RCI: commutating resistance per bridge, Ω.
    pub rc_ohm: f64,
    /// XCR / XCI: commutating reactance per bridge, Ω.
    pub xc_ohm: f64,
    /// EBASR / EBASI: primary base AC voltage of the converter transformer, kV.
    pub ebas_kv: f64,
    /// TRR / TRI: converter transformer ratio.
    pub ratio: f64,
    /// TAPR / TAPI: tap setting.
    pub tap: f64,
    /// TMXR / TMXI: largest tap.
    pub tap_max: f64,
    /// TMNR / TMNI: smallest tap.
    pub tap_min: f64,
    /// STPR / STPI: tap step (0: continuous).
    pub tap_step: f64,
    /// XCAPR / XCAPI: commutating capacitor reactance, Ω (0: none).
    pub xcap_ohm: f64,
    /// Line of the converter's line in the file.
    pub line: usize,
}

/// TWO-TERMINAL DC DATA: one line, its control and its two converters.
#[derive(Clone, Debug, PartialEq)]
pub struct RawTwoTerminalDc {
    /// NAME.
    pub name: String,
    /// MDC: 0 blocked, 1 power control, 2 current control.
    pub mdc: i64,
    /// RDC: DC line resistance, Ω.
    pub rdc_ohm: f64,
    /// SETVL: MW (MDC 1; > 0 at the rectifier, < 0 at the inverter) or A (MDC 2).
    pub setvl: f64,
    /// VSCHD: scheduled compounded DC voltage, kV.
    pub vschd_kv: f64,
    /// VCMOD: mode-switch DC voltage, kV.
    pub vcmod_kv: f64,
    /// RCOMP: compounding resistance, Ω.
    pub rcomp_ohm: f64,
    /// DELTI: current margin, pu of the desired current.
    pub delti: f64,
    /// The rectifier (line 2).
    pub rectifier: RawLccConverter,
    /// The inverter (line 3).
    pub inverter: RawLccConverter,
    /// Line of the record's first line.
    pub line: usize,
}

/// Read a TWO-TERMINAL DC DATA record (three lines). Version 34+ insert NDR/NDI after
/// ICR/ICI; the fields read here (the first twelve of each converter line and XCAP) are
/// located accordingly.
pub(crate) fn two_terminal_dc(recs: &[Record], version: u32) -> Result<RawTwoTerminalDc, RawError> {
    let [r, cr, ci] = recs else {
        return Err(RawError::Structure {
            file: String::new(),
            line: 0,
            reason: "two-terminal DC record without its three lines".into(),
        });
    };
    const REC: [&str; 13] = [
        "IPR", "NBR", "ANMXR", "ANMNR", "RCR", "XCR", "EBASR", "TRR", "TAPR", "TMXR", "TMNR",
        "STPR", "XCAPR",
    ];
    const INV: [&str; 13] = [
        "IPI", "NBI", "ANMXI", "ANMNI", "RCI", "XCI", "EBASI", "TRI", "TAPI", "TMXI", "TMNI",
        "STPI", "XCAPI",
    ];
    let xcap_at = if version >= 34 { 17 } else { 16 };
    let conv = |c: &Record, n: &[&'static str; 13]| -> Result<RawLccConverter, RawError> {
        let bus = c.bus(0, n[0], false)?;
        let bridges = c.int(1, n[1])?;
        if !(0..=12).contains(&bridges) {
            return Err(c.err(n[1], &bridges.to_string(), "must be 0..12 bridges"));
        }
        let positive = |k: usize, name: &'static str| -> Result<f64, RawError> {
            let v = c.real(k, name)?;
            if v > 0.0 {
                Ok(v)
            } else {
                Err(c.err(name, &v.to_string(), "must be > 0"))
            }
        };
        let angle_max_deg = c.real(2, n[2])?;
        let angle_min_deg = c.real(3, n[3])?;
        for (v, name) in [(angle_max_deg, n[2]), (angle_min_deg, n[3])] {
            if !(0.0..=90.0).contains(&v) {
                return Err(c.err(name, &v.to_string(), "must be 0..90 degrees"));
            }
        }
        if angle_min_deg > angle_max_deg {
            return Err(c.err(
                n[3],
                &angle_min_deg.to_string(),
                format!("must not exceed {} = {angle_max_deg}", n[2]),
            ));
        }
        let rc_ohm = c.real(4, n[4])?;
        let xc_ohm = c.real(5, n[5])?;
        for (v, name) in [(rc_ohm, n[4]), (xc_ohm, n[5])] {
            if v < 0.0 {
                return Err(c.err(name, &v.to_string(), "must be >= 0 ohm"));
            }
        }
        let tap_max = c.real_or(9, n[9], 1.5)?;
        let tap_min = c.real_or(10, n[10], 0.51)?;
        if tap_min <= 0.0 || tap_min > tap_max {
            return Err(c.err(
                n[10],
                &tap_min.to_string(),
                format!("must be > 0 and not above {} = {tap_max}", n[9]),
            ));
        }
        let tap_step = c.real_or(11, n[11], 0.00625)?;
        if tap_step < 0.0 {
            return Err(c.err(n[11], &tap_step.to_string(), "must be >= 0"));
        }
        Ok(RawLccConverter {
            bus,
            bridges: u32::try_from(bridges).unwrap_or(0),
            angle_max_deg,
            angle_min_deg,
            rc_ohm,
            xc_ohm,
            ebas_kv: positive(6, n[6])?,
            ratio: c.real_or(7, n[7], 1.0).and_then(|v| {
                if v > 0.0 {
                    Ok(v)
                } else {
                    Err(c.err(n[7], &v.to_string(), "must be > 0"))
                }
            })?,
            tap: positive(8, n[8])?,
            tap_max,
            tap_min,
            tap_step,
            xcap_ohm: c.real_or(xcap_at, n[12], 0.0)?,
            line: c.line,
        })
    };
    let rdc_ohm = r.real(2, "RDC")?;
    if rdc_ohm < 0.0 {
        return Err(r.err("RDC", &rdc_ohm.to_string(), "must be >= 0 ohm"));
    }
    let vschd_kv = r.real(4, "VSCHD")?;
    if vschd_kv <= 0.0 {
        return Err(r.err("VSCHD", &vschd_kv.to_string(), "must be > 0 kV"));
    }
    let rcomp_ohm = r.real_or(6, "RCOMP", 0.0)?;
    if rcomp_ohm < 0.0 {
        return Err(r.err("RCOMP", &rcomp_ohm.to_string(), "must be >= 0 ohm"));
    }
    Ok(RawTwoTerminalDc {
        name: r.text(0, ""),
        mdc: r.code(1, "MDC", 0, &[0, 1, 2])?,
        rdc_ohm,
        setvl: r.real(3, "SETVL")?,
        vschd_kv,
        vcmod_kv: r.real_or(5, "VCMOD", 0.0)?,
        rcomp_ohm,
        delti: r.real_or(7, "DELTI", 0.0)?,
        rectifier: conv(cr, &REC)?,
        inverter: conv(ci, &INV)?,
        line: r.line,
    })
}

/// One converter's steady state.
#[derive(Clone, Debug, PartialEq)]
pub struct LccConverterState {
    /// DC voltage, kV.
    pub vd_kv: f64,
    /// Firing (rectifier) or extinction (inverter) angle, degrees.
    pub angle_deg: f64,
    /// Tap used.
    pub tap: f64,
    /// Active power at the AC bus, MW (taken by the rectifier, given by the inverter).
    pub p_mw: f64,
    /// Reactive power consumed at the AC bus, MVAr (both converters).
    pub q_mvar: f64,
}

/// A two-terminal DC line's steady state at given AC voltages.
#[derive(Clone, Debug, PartialEq)]
pub struct LccOperatingPoint {
    /// DC current, kA.
    pub id_ka: f64,
    /// The rectifier.
    pub rectifier: LccConverterState,
    /// The inverter.
    pub inverter: LccConverterState,
}

/// 3√2/π: a six-pulse bridge's no-load DC voltage per kV of AC line voltage.
const BRIDGE_VD0_PER_KV: f64 = 3.0 * std::f64::consts::SQRT_2 / std::f64::consts::PI;

/// The converter at DC voltage `vd_kv` and current `id_ka` with its AC bus at `v_pu`:
/// the tap (stored, else adjusted), the angle and P, Q; `Err` says why no angle within
/// the limits exists.
fn converter(
    c: &RawLccConverter,
    v_pu: f64,
    vd_kv: f64,
    id_ka: f64,
) -> Result<LccConverterState, String> {
    let n = f64::from(c.bridges);
    let drop_kv = (3.0 / std::f64::consts::PI * c.xc_ohm + 2.0 * c.rc_ohm) * id_ka;
    let vd0_at = |tap: f64| BRIDGE_VD0_PER_KV * v_pu * c.ebas_kv * c.ratio / tap;
    let cos_at = |tap: f64| (vd_kv / n + drop_kv) / vd0_at(tap);
    let (cos_lo, cos_hi) = (
        c.angle_max_deg.to_radians().cos(),
        c.angle_min_deg.to_radians().cos(),
    );
    let mut tap = c.tap;
    let cos0 = cos_at(tap);
    if !(cos_lo..=cos_hi).contains(&cos0) {
        // The tap that puts the angle at the violated limit: cos θ ∝ tap.
        let target = if cos0 > cos_hi { cos_hi } else { cos_lo };
        let exact = tap * target / cos0;
        tap = if c.tap_step > 0.0 {
            let k = ((exact - c.tap_min) / c.tap_step).round();
            c.tap_min + k * c.tap_step
        } else {
            exact
        }
        .clamp(c.tap_min, c.tap_max);
        // A rounded step may land just past the limit: the step on the inside.
        if c.tap_step > 0.0 && !(cos_lo..=cos_hi).contains(&cos_at(tap)) {
            let inside = if cos_at(tap) > cos_hi {
                tap - c.tap_step
            } else {
                tap + c.tap_step
            };
            if inside >= c.tap_min && inside <= c.tap_max {
                tap = inside;
            }
        }
    }
    let cos_theta = cos_at(tap);
    if !(cos_lo..=cos_hi).contains(&cos_theta) {
        return Err(format!(
            "at |V| = {v_pu} pu and I_d = {id_ka:.4} kA the angle would be {} (cos = {cos_theta:.4}), outside [{}, {}] degrees even at tap {tap} (taps {}..{})",
            if cos_theta.abs() <= 1.0 {
                format!("{:.3} degrees", cos_theta.acos().to_degrees())
            } else {
                "undefined".into()
            },
            c.angle_min_deg,
            c.angle_max_deg,
            c.tap_min,
            c.tap_max
        ));
    }
    let p_mw = vd_kv * id_ka;
    let cos_phi = vd_kv / (n * vd0_at(tap));
    let q_mvar = p_mw * (1.0 - cos_phi * cos_phi).max(0.0).sqrt() / cos_phi;
    Ok(LccConverterState {
        vd_kv,
        angle_deg: cos_theta.acos().to_degrees(),
        tap,
        p_mw,
        q_mvar,
    })
}

/// The line's steady state with the rectifier's AC bus at `vr_pu` and the inverter's at
/// `vi_pu` (see the module doc); `Err` names why it has none (blocked, no bridges, the
/// schedule not reachable, an angle outside its limits).
pub fn operating_point(
    dc: &RawTwoTerminalDc,
    vr_pu: f64,
    vi_pu: f64,
) -> Result<LccOperatingPoint, String> {
    if dc.mdc == 0 {
        return Err("blocked (MDC = 0)".into());
    }
    if dc.rectifier.bridges == 0 || dc.inverter.bridges == 0 {
        return Err(format!(
            "no converter bridges (NBR = {}, NBI = {})",
            dc.rectifier.bridges, dc.inverter.bridges
        ));
    }
    let (v, rc, rdc) = (dc.vschd_kv, dc.rcomp_ohm, dc.rdc_ohm);
    let id_ka = match dc.mdc {
        2 => dc.setvl / 1000.0,
        _ if dc.setvl >= 0.0 => {
            // (RDC − RCOMP)·I² + VSCHD·I − P = 0, the positive root.
            let (a, p) = (rdc - rc, dc.setvl);
            if a.abs() < 1e-12 {
                p / v
            } else {
                let disc = v * v + 4.0 * a * p;
                if disc < 0.0 {
                    return Err(format!(
                        "SETVL = {p} MW at the rectifier is not reachable at VSCHD = {v} kV"
                    ));
                }
                (-v + disc.sqrt()) / (2.0 * a)
            }
        }
        _ => {
            // (VSCHD − RCOMP·I)·I = |P|, the smaller root.
            let p = -dc.setvl;
            if rc < 1e-12 {
                p / v
            } else {
                let disc = v * v - 4.0 * rc * p;
                if disc < 0.0 {
                    return Err(format!(
                        "SETVL = {} MW at the inverter exceeds the largest power at VSCHD = {v} kV with RCOMP = {rc} ohm",
                        dc.setvl
                    ));
                }
                (v - disc.sqrt()) / (2.0 * rc)
            }
        }
    };
    if !(id_ka.is_finite() && id_ka > 0.0) {
        return Err(format!("DC current {id_ka} kA: no transfer"));
    }
    let vdi = v - rc * id_ka;
    let vdr = vdi + rdc * id_ka;
    if vdi <= 0.0 {
        return Err(format!(
            "inverter DC voltage {vdi:.3} kV <= 0 at I_d = {id_ka:.4} kA"
        ));
    }
    let rectifier =
        converter(&dc.rectifier, vr_pu, vdr, id_ka).map_err(|e| format!("rectifier: {e}"))?;
    let inverter =
        converter(&dc.inverter, vi_pu, vdi, id_ka).map_err(|e| format!("inverter: {e}"))?;
    Ok(LccOperatingPoint {
        id_ka,
        rectifier,
        inverter,
    })
}

/// A two-terminal DC line represented in a grid by two loads (indices into `grid.loads`).
#[derive(Clone, Debug, PartialEq)]
pub struct DcConverterLoads {
    /// The record.
    pub dc: RawTwoTerminalDc,
    /// The rectifier's load (P_r + jQ_r).
    pub rectifier_load: usize,
    /// The inverter's load (−P_i + jQ_i).
    pub inverter_load: usize,
}

/// Outer iterations of [`resolve_with_power_flow`] at most.
pub const MAX_OUTER_ITERATIONS: usize = 20;
/// [`resolve_with_power_flow`] stops when no converter's P or Q changes by more, MW/MVAr.
pub const OUTER_TOLERANCE_MW: f64 = 1e-6;

/// Re-solve the converter loads with the AC voltages: power flow (the dense or sparse path
/// by size, with reactive limits), the lines' operating points at the solved |V|, loads
/// updated, until no P or Q moves by more than [`OUTER_TOLERANCE_MW`] (at most
/// [`MAX_OUTER_ITERATIONS`]). The outcome is added to `grid.import`'s `approximated`; when
/// the power flow fails or a line has no operating point at the solved voltages, the last
/// loads (first: those at the stored voltages) are kept and the report says so.
pub fn resolve_with_power_flow(grid: &mut crate::grid::Grid, lines: &[DcConverterLoads]) {
    let mut notes = Vec::new();
    let mut settled = None;
    let mut last_change = f64::INFINITY;
    for it in 1..=MAX_OUTER_ITERATIONS {
        let solved = grid.clone().in_service().and_then(|g| {
            let pf = if g.buses.len() > crate::sparse::DENSE_MAX_BUSES {
                let y = crate::sparse::bus_admittance(&g, &Default::default())?;
                crate::powerflow_limits::solve(&g, &y)
            } else {
                let y = crate::network::bus_admittance(&g, &Default::default());
                crate::powerflow_limits::solve(&g, &y)
            }?;
            Ok((g.bus_index(), pf))
        });
        let (index, pf) = match solved {
            Ok(x) => x,
            Err(e) => {
                notes.push(format!(
                    "two-terminal DC lines: converter P, Q not re-solved with the AC voltages (outer iteration {it}: {e}); the last values kept"
                ));
                break;
            }
        };
        let vm = |bus: u32| index.get(&bus).and_then(|&i| pf.v.get(i)).map(|v| v.norm());
        let mut change: f64 = 0.0;
        let mut failed = false;
        for l in lines {
            let (Some(r), Some(i)) = (
                grid.loads.get(l.rectifier_load).map(|x| x.bus),
                grid.loads.get(l.inverter_load).map(|x| x.bus),
            ) else {
                continue;
            };
            let (Some(vr), Some(vi)) = (vm(r), vm(i)) else {
                continue;
            };
            match operating_point(&l.dc, vr, vi) {
                Ok(op) => {
                    for (k, p, q) in [
                        (l.rectifier_load, op.rectifier.p_mw, op.rectifier.q_mvar),
                        (l.inverter_load, -op.inverter.p_mw, op.inverter.q_mvar),
                    ] {
                        if let Some(load) = grid.loads.get_mut(k) {
                            change = change
                                .max((load.p_mw - p).abs())
                                .max((load.q_mvar - q).abs());
                            load.p_mw = p;
                            load.q_mvar = q;
                        }
                    }
                }
                Err(e) => {
                    notes.push(format!(
                        "two-terminal DC line {:?}: no operating point at the solved |V| ({vr} pu, {vi} pu): {e}; the last values kept",
                        l.dc.name
                    ));
                    failed = true;
                }
            }
        }
        last_change = change;
        if failed {
            break;
        }
        if change <= OUTER_TOLERANCE_MW {
            settled = Some(it);
            break;
        }
    }
    for l in lines {
        let (Some(r), Some(i)) = (
            grid.loads.get(l.rectifier_load),
            grid.loads.get(l.inverter_load),
        ) else {
            continue;
        };
        notes.push(format!(
            "two-terminal DC line {:?}: {}; rectifier takes {:.3} MW + {:.3} MVAr at bus {}, inverter gives {:.3} MW and takes {:.3} MVAr at bus {}",
            l.dc.name,
            match settled {
                Some(n) => format!("converter loads re-solved with the AC power flow ({n} outer iterations)"),
                None if last_change.is_finite() => format!(
                    "converter loads not settled with the AC power flow (last change {last_change:.3e} MW/MVAr)"
                ),
                None => "converter loads at the stored voltages' values (not re-solved)".into(),
            },
            r.p_mw,
            r.q_mvar,
            r.bus,
            -i.p_mw,
            i.q_mvar,
            i.bus
        ));
    }
    if let Some(report) = grid.import.as_mut() {
        report.approximated.extend(notes);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One bridge on 100 kV (EBAS 100, TR 1, TAP 1, |V| 1 pu), X_c = π/3 Ω so that the
    /// commutation drop 3/π·X_c·I_d is 1 kV at 1 kA, R_c = 0.
    fn converter_100kv(angle_min_deg: f64, angle_max_deg: f64) -> RawLccConverter {
        RawLccConverter {
            bus: 1,
            bridges: 1,
            angle_max_deg,
            angle_min_deg,
            rc_ohm: 0.0,
            xc_ohm: std::f64::consts::PI / 3.0,
            ebas_kv: 100.0,
            ratio: 1.0,
            tap: 1.0,
            tap_max: 1.5,
            tap_min: 0.9,
            tap_step: 0.00625,
            xcap_ohm: 0.0,
            line: 2,
        }
    }

    fn line(rectifier: RawLccConverter, inverter: RawLccConverter) -> RawTwoTerminalDc {
        RawTwoTerminalDc {
            name: "T".into(),
            mdc: 1,
            rdc_ohm: 0.0,
            setvl: 100.0,
            vschd_kv: 100.0,
            vcmod_kv: 0.0,
            rcomp_ohm: 0.0,
            delti: 0.0,
            rectifier,
            inverter,
            line: 1,
        }
    }

    /// By hand: I_d = 100 MW / 100 kV = 1 kA; V_d0 = 3√2/π·100 = 135.0474 kV;
    /// cos θ = (100 + 1)/135.0474 = 0.747885, θ = 41.5925°; cos φ = 100/135.0474,
    /// Q = 100·tan φ = 90.7624 MVAr at both ends.
    #[test]
    fn angles_and_reactive_power_at_the_stored_taps() {
        let dc = line(converter_100kv(5.0, 60.0), converter_100kv(15.0, 60.0));
        let op = operating_point(&dc, 1.0, 1.0).unwrap_or_else(|e| panic!("{e}"));
        assert!((op.id_ka - 1.0).abs() < 1e-12);
        for c in [&op.rectifier, &op.inverter] {
            assert!((c.angle_deg - 41.592_473_868).abs() < 1e-6, "{c:?}");
            assert!((c.q_mvar - 90.762_398_908).abs() < 1e-6, "{c:?}");
            assert!((c.p_mw - 100.0).abs() < 1e-9);
            assert_eq!(c.tap, 1.0);
        }
    }

    /// By hand: α = 41.6° exceeds ANMX = 20°: the tap that puts α at 20° is 1.2565; the
    /// nearest step from TMN 0.9 in steps 0.00625 is 0.9 + 57·0.00625 = 1.25625, where
    /// α = 20.027° is still above, so the next step 1.2625 (α = 19.2298°); then
    /// cos φ = 100·1.2625/135.0474, Q = 37.9765 MVAr.
    #[test]
    fn a_firing_angle_above_its_limit_moves_the_tap_by_whole_steps() {
        let dc = line(converter_100kv(5.0, 20.0), converter_100kv(15.0, 60.0));
        let op = operating_point(&dc, 1.0, 1.0).unwrap_or_else(|e| panic!("{e}"));
        assert!(
            (op.rectifier.tap - 1.2625).abs() < 1e-12,
            "{:?}",
            op.rectifier
        );
        assert!((op.rectifier.angle_deg - 19.229_802_067).abs() < 1e-6);
        assert!((op.rectifier.q_mvar - 37.976_465_034).abs() < 1e-6);
        // The inverter is inside its limits at its stored tap.
        assert_eq!(op.inverter.tap, 1.0);
    }

    #[test]
    fn no_operating_point_is_an_error_naming_why() {
        // Taps limited to 1.0..1.1: α cannot come down to 20°.
        let mut c = converter_100kv(5.0, 20.0);
        c.tap_max = 1.1;
        let e = operating_point(&line(c, converter_100kv(15.0, 60.0)), 1.0, 1.0).unwrap_err();
        assert!(
            e.starts_with("rectifier: ") && e.contains("outside [5, 20]"),
            "{e}"
        );
        let mut blocked = line(converter_100kv(5.0, 60.0), converter_100kv(15.0, 60.0));
        blocked.inverter.bridges = 0;
        let e = operating_point(&blocked, 1.0, 1.0).unwrap_err();
        assert!(e.contains("NBI = 0"), "{e}");
        // SETVL < 0 at the inverter beyond VSCHD²/(4·RCOMP) = 100²/40 = 250 MW.
        let mut over = line(converter_100kv(5.0, 60.0), converter_100kv(15.0, 60.0));
        over.rcomp_ohm = 10.0;
        over.setvl = -300.0;
        let e = operating_point(&over, 1.0, 1.0).unwrap_err();
        assert!(e.contains("exceeds the largest power"), "{e}");
    }
}
