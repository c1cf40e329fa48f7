//! PSS/E IMPEDANCE CORRECTION DATA: tables of a factor F(T) by which a transformer
//! winding's impedance is multiplied, T its phase shift (degrees) when the winding controls
//! the angle (COD = ±3) and its off-nominal ratio (pu) otherwise (PSS/E Program Operation
//! Manual, "Impedance Correction Tables"). F is interpolated linearly between the points
//! and held at the end points outside them; v34/v35 factors are complex (Re F, Im F), v33
//! ones real.

use super::psse_raw::{RawError, Record};

/// One table.
#[derive(Clone, Debug, PartialEq)]
pub struct RawImpedanceTable {
    /// I: the table number the windings' TAB fields name.
    pub number: u32,
    /// The points (T, F) with F = (Re, Im), in the file's order (T increasing).
    pub points: Vec<(f64, (f64, f64))>,
    /// Line of the record's first line.
    pub line: usize,
}

/// Whether a v35 record of these lines is complete: its last line has a point with
/// F = 0 + j0 (the terminator) or fewer than six points.
pub(crate) fn v35_table_ends(recs: &[Record], first_only: bool) -> bool {
    let Some(last) = recs.last() else {
        return true;
    };
    // On the first line the points follow the table number I.
    let skip = usize::from(first_only);
    let vals: Vec<Option<f64>> = last
        .fields
        .iter()
        .skip(skip)
        .map(|t| super::psse_raw::parse_real(&t.text))
        .collect();
    let n_points = vals.len() / 3;
    let terminated = vals
        .chunks(3)
        .any(|p| p.len() == 3 && p[1] == Some(0.0) && p[2] == Some(0.0));
    terminated || n_points < 6
}

/// Read a table record (one line for v33/v34, lines until the terminating point for v35).
pub(crate) fn table(recs: &[Record], version: u32) -> Result<RawImpedanceTable, RawError> {
    let Some(first) = recs.first() else {
        return Err(RawError::Structure {
            file: String::new(),
            line: 0,
            reason: "impedance correction record without its lines".into(),
        });
    };
    let number = first.int(0, "I")?;
    let number = u32::try_from(number)
        .ok()
        .filter(|n| *n > 0)
        .ok_or_else(|| first.err("I", &number.to_string(), "a table number must be >= 1"))?;
    let width = if version >= 34 { 3 } else { 2 };
    let mut points: Vec<(f64, (f64, f64))> = Vec::new();
    'lines: for (k, r) in recs.iter().enumerate() {
        let skip = usize::from(k == 0);
        let n = r.fields.len().saturating_sub(skip) / width;
        for p in 0..n {
            let at = skip + p * width;
            let t = r.real(at, "T")?;
            let re = r.real(at + 1, if width == 3 { "Re(F)" } else { "F" })?;
            let im = if width == 3 {
                r.real(at + 2, "Im(F)")?
            } else {
                0.0
            };
            if re == 0.0 && im == 0.0 {
                break 'lines;
            }
            if let Some(&(t_prev, _)) = points.last()
                && t <= t_prev
            {
                return Err(r.err(
                    "T",
                    &t.to_string(),
                    format!("points must have increasing T (after {t_prev})"),
                ));
            }
            points.push((t, (re, im)));
        }
    }
    if points.is_empty() {
        return Err(first.err("F", "", "a table needs at least one point with F != 0"));
    }
    Ok(RawImpedanceTable {
        number,
        points,
        line: first.line,
    })
}

impl RawImpedanceTable {
    /// F at `t`: linear between the points, the end point's value outside them; the bool
    /// says whether `t` is outside the table's range.
    pub fn factor(&self, t: f64) -> ((f64, f64), bool) {
        let (Some(&(t0, f0)), Some(&(t1, f1))) = (self.points.first(), self.points.last()) else {
            return ((1.0, 0.0), true);
        };
        if t <= t0 {
            return (f0, t < t0);
        }
        if t >= t1 {
            return (f1, t > t1);
        }
        for w in self.points.windows(2) {
            if let [(ta, fa), (tb, fb)] = w
                && t >= *ta
                && t <= *tb
            {
                let s = (t - ta) / (tb - ta);
                return ((fa.0 + s * (fb.0 - fa.0), fa.1 + s * (fb.1 - fa.1)), false);
            }
        }
        (f1, false)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// case25_v35_savnwb.raw's table 3: (0.95, 1.0062 + 0.00058j), (1.0, 1), (1.05,
    /// 0.99006 + 0.00011j). By hand at 1.0375 (three quarters from 1.0 to 1.05):
    /// 1 + 0.75·(−0.00994) = 0.992545, 0.75·0.00011 = 0.0000825.
    #[test]
    fn the_factor_is_linear_between_points_and_held_outside() {
        let t = RawImpedanceTable {
            number: 3,
            points: vec![
                (0.95, (1.0062, 0.00058)),
                (1.0, (1.0, 0.0)),
                (1.05, (0.99006, 0.00011)),
            ],
            line: 1,
        };
        let ((re, im), out) = t.factor(1.0375);
        assert!(!out);
        assert!((re - 0.992_545).abs() < 1e-12 && (im - 0.000_082_5).abs() < 1e-12);
        assert_eq!(t.factor(1.0), ((1.0, 0.0), false));
        assert_eq!(t.factor(1.2), ((0.99006, 0.00011), true));
        assert_eq!(t.factor(0.5), ((1.0062, 0.00058), true));
    }
}
