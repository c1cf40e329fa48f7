//! PNG line charts with plotters: axes with units, a legend, and bounds drawn dashed.

use std::path::Path;

use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

use crate::RuntimeError;

/// One line of a chart.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// (t, y) points.
    pub points: Vec<(f64, f64)>,
    /// Dashed (equilibria, bounds) or solid.
    pub dashed: bool,
    /// Colour index.
    pub colour: usize,
}

/// A chart.
#[derive(Clone, Debug)]
pub struct Chart {
    /// Title.
    pub title: String,
    /// x-axis label with unit.
    pub x_label: String,
    /// y-axis label with unit.
    pub y_label: String,
    /// The lines.
    pub series: Vec<Series>,
}

const FONT_PATHS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

/// Register a TrueType font for the chart text (`HVDC_MPC_FONT` overrides the search).
pub(crate) fn ensure_font() -> Result<(), RuntimeError> {
    let candidates: Vec<String> = std::env::var("HVDC_MPC_FONT")
        .into_iter()
        .chain(FONT_PATHS.iter().map(|s| s.to_string()))
        .collect();
    for path in &candidates {
        if let Ok(bytes) = std::fs::read(path) {
            let leaked: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            return register_font("sans-serif", FontStyle::Normal, leaked)
                .map_err(|_| RuntimeError::Plot(format!("cannot use the font {path}")));
        }
    }
    Err(RuntimeError::Plot(format!(
        "no TrueType font found for the figure text (tried {}); install fonts-dejavu-core or set HVDC_MPC_FONT",
        candidates.join(", ")
    )))
}

fn colour(k: usize) -> RGBColor {
    const C: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(255, 127, 14),
        RGBColor(140, 86, 75),
        RGBColor(0, 0, 0),
        RGBColor(127, 127, 127),
    ];
    C[k % C.len()]
}

pub(crate) fn plot_err<E: std::fmt::Debug>(e: E) -> RuntimeError {
    RuntimeError::Plot(format!("{e:?}"))
}

/// Draw a chart to a PNG file.
pub fn draw(chart: &Chart, path: &Path) -> Result<(), RuntimeError> {
    ensure_font()?;
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for s in &chart.series {
        for (x, y) in &s.points {
            if x.is_finite() && y.is_finite() {
                x0 = x0.min(*x);
                x1 = x1.max(*x);
                y0 = y0.min(*y);
                y1 = y1.max(*y);
            }
        }
    }
    if !(x0.is_finite() && x1.is_finite() && y0.is_finite() && y1.is_finite()) {
        return Err(RuntimeError::Plot(format!(
            "{}: no finite data to draw (x {x0}..{x1}, y {y0}..{y1})",
            chart.title
        )));
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    let pad = ((y1 - y0) * 0.08).max(1e-6);
    let (y0, y1) = (y0 - pad, y1 + pad);
    let root = BitMapBackend::new(path, (1000, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let mut ctx = ChartBuilder::on(&root)
        .caption(&chart.title, ("sans-serif", 24))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(plot_err)?;
    ctx.configure_mesh()
        .x_labels(11)
        .y_labels(9)
        .x_desc(chart.x_label.as_str())
        .y_desc(chart.y_label.as_str())
        .axis_desc_style(("sans-serif", 18))
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(plot_err)?;
    for s in &chart.series {
        let c = colour(s.colour);
        let style = if s.dashed {
            c.stroke_width(1)
        } else {
            c.stroke_width(2)
        };
        let anno = if s.dashed {
            let pts: Vec<(f64, f64)> = s.points.clone();
            ctx.draw_series(DashedLineSeries::new(pts, 8, 6, style))
                .map_err(plot_err)?
        } else {
            ctx.draw_series(LineSeries::new(s.points.clone(), style))
                .map_err(plot_err)?
        };
        if !s.label.is_empty() {
            anno.label(s.label.as_str()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
            });
        }
    }
    ctx.configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(plot_err)?;
    root.present().map_err(plot_err)?;
    Ok(())
}
