//! Heat-map PNGs of the fault sweep: the CCT of each bus per controller, and the survival
//! rate over measurement delay × loss probability.

use std::path::Path;

use plotters::coord::ranged1d::SegmentValue;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::RuntimeError;
use crate::plot::{ensure_font, plot_err};
use crate::sweep::{CctStatus, SurvivalSpec, SweepResult};

/// Red (0) → yellow (0.5) → green (1).
fn ramp(v: f64) -> RGBColor {
    let v = if v.is_finite() {
        v.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let lerp = |a: u8, b: u8, t: f64| (a as f64 + (b as f64 - a as f64) * t).round() as u8;
    let (lo, mid, hi) = ((215, 48, 39), (254, 224, 139), (26, 152, 80));
    let (a, b, t): ((u8, u8, u8), (u8, u8, u8), f64) = if v < 0.5 {
        (lo, mid, v * 2.0)
    } else {
        (mid, hi, v * 2.0 - 1.0)
    };
    RGBColor(lerp(a.0, b.0, t), lerp(a.1, b.1, t), lerp(a.2, b.2, t))
}

/// One cell: colour value in [0, 1] and its text.
struct Cell {
    value: f64,
    text: String,
}

/// Draw a grid of cells: `cells[row][col]`, rows bottom to top.
fn draw(
    path: &Path,
    title: &str,
    (x_desc, x_labels): (&str, &[String]),
    (y_desc, y_labels): (&str, &[String]),
    cells: &[Vec<Cell>],
) -> Result<(), RuntimeError> {
    ensure_font()?;
    let (nx, ny) = (x_labels.len(), y_labels.len());
    let width = (160 + 70 * nx).clamp(640, 3200) as u32;
    let height = (200 + 60 * ny).clamp(320, 2400) as u32;
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let mut ctx = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(110)
        .build_cartesian_2d(
            (0..nx.max(1) - 1).into_segmented(),
            (0..ny.max(1) - 1).into_segmented(),
        )
        .map_err(plot_err)?;
    let label = |labels: &[String], v: &SegmentValue<usize>| match v {
        SegmentValue::CenterOf(i) => labels.get(*i).cloned().unwrap_or_default(),
        _ => String::new(),
    };
    ctx.configure_mesh()
        .disable_mesh()
        .x_labels(nx)
        .y_labels(ny)
        .x_label_formatter(&|v| label(x_labels, v))
        .y_label_formatter(&|v| label(y_labels, v))
        .x_desc(x_desc)
        .y_desc(y_desc)
        .axis_desc_style(("sans-serif", 16))
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(plot_err)?;
    let text_style = ("sans-serif", 13)
        .into_font()
        .color(&BLACK)
        .pos(Pos::new(HPos::Center, VPos::Center));
    for (j, row) in cells.iter().enumerate() {
        for (i, cell) in row.iter().enumerate() {
            let corners = [
                (SegmentValue::Exact(i), SegmentValue::Exact(j)),
                (SegmentValue::Exact(i + 1), SegmentValue::Exact(j + 1)),
            ];
            ctx.draw_series(std::iter::once(Rectangle::new(
                corners.clone(),
                ramp(cell.value).filled(),
            )))
            .map_err(plot_err)?;
            ctx.draw_series(std::iter::once(Rectangle::new(
                corners,
                WHITE.stroke_width(1),
            )))
            .map_err(plot_err)?;
            ctx.draw_series(std::iter::once(Text::new(
                cell.text.clone(),
                (SegmentValue::CenterOf(i), SegmentValue::CenterOf(j)),
                text_style.clone(),
            )))
            .map_err(plot_err)?;
        }
    }
    root.present().map_err(plot_err)?;
    Ok(())
}

/// `cct.png`: buses × controllers, colour = CCT relative to the longest one found, text =
/// CCT in ms (`<a` lost at the shortest clearing time a, `≥b` survived the longest b).
pub fn cct(r: &SweepResult, path: &Path) -> Result<(), RuntimeError> {
    let mut buses: Vec<u32> = Vec::new();
    let mut names: Vec<&str> = Vec::new();
    for c in &r.cct {
        if !buses.contains(&c.bus) {
            buses.push(c.bus);
        }
        if !names.contains(&c.controller) {
            names.push(c.controller);
        }
    }
    let top = r
        .cct
        .iter()
        .filter_map(|c| c.survived_s)
        .fold(0.0_f64, f64::max);
    let cells: Vec<Vec<Cell>> = names
        .iter()
        .map(|n| {
            buses
                .iter()
                .map(
                    |b| match r.cct.iter().find(|c| c.bus == *b && c.controller == *n) {
                        Some(c) => {
                            let ms = |v: Option<f64>| v.map_or(0.0, |x| x * 1e3);
                            let text = match c.status {
                                CctStatus::LostAtMin => format!("<{:.0}", ms(c.lost_s)),
                                CctStatus::SurvivedAtMax => format!("≥{:.0}", ms(c.survived_s)),
                                CctStatus::Bracketed => format!("{:.0}", ms(c.survived_s)),
                            };
                            let value = c
                                .survived_s
                                .map_or(0.0, |v| if top > 0.0 { v / top } else { 0.0 });
                            Cell { value, text }
                        }
                        None => Cell {
                            value: 0.0,
                            text: String::from("—"),
                        },
                    },
                )
                .collect()
        })
        .collect();
    let x: Vec<String> = buses.iter().map(|b| b.to_string()).collect();
    let y: Vec<String> = names.iter().map(|n| n.to_string()).collect();
    draw(
        path,
        &format!("{}: critical clearing time, ms", r.name),
        ("faulted bus", &x),
        ("controller", &y),
        &cells,
    )
}

/// `survival_<controller>.png`: delay × loss probability, colour and text = survived/runs.
pub fn survival(
    r: &SweepResult,
    spec: &SurvivalSpec,
    controller: &str,
    path: &Path,
) -> Result<(), RuntimeError> {
    let cells: Vec<Vec<Cell>> = spec
        .delays_s
        .iter()
        .map(|d| {
            spec.loss_probabilities
                .iter()
                .map(|p| {
                    match r.survival.iter().find(|c| {
                        c.controller == controller && c.delay_s == *d && c.loss_probability == *p
                    }) {
                        Some(c) => Cell {
                            value: c.survived as f64 / c.runs.max(1) as f64,
                            text: format!("{}/{}", c.survived, c.runs),
                        },
                        None => Cell {
                            value: 0.0,
                            text: String::from("—"),
                        },
                    }
                })
                .collect()
        })
        .collect();
    let x: Vec<String> = spec
        .loss_probabilities
        .iter()
        .map(|p| format!("{p}"))
        .collect();
    let y: Vec<String> = spec
        .delays_s
        .iter()
        .map(|d| format!("{:.0}", d * 1e3))
        .collect();
    draw(
        path,
        &format!(
            "{}: {controller} survival, fault at bus {} cleared after {:.0} ms",
            r.name,
            spec.bus,
            spec.clearing_s * 1e3
        ),
        ("loss probability", &x),
        ("measurement delay, ms", &y),
        &cells,
    )
}
