//! The study's picture: per metric a panel of error against wall time, log-log, one marker
//! and colour per series, the Pareto front drawn through the points no faster point beats.

use super::spec::{Measure, Metric, Reference};
use super::table::{pareto, Row};
use crate::Error;
use plotters::prelude::*;
use std::path::Path;

/// Pixels of one metric's panel.
pub const PANEL_WIDTH: u32 = 800;
pub const HEIGHT: u32 = 600;

/// The picture's size for `metrics` metrics.
pub fn size(metrics: usize) -> (u32, u32) {
    (PANEL_WIDTH * metrics.max(1) as u32, HEIGHT)
}

/// The y-axis label of a metric: what its error is, against what (all are dimensionless).
fn y_label(m: &Metric) -> String {
    let against = match &m.reference {
        Some(Reference::Value(v)) => format!("vs {v:.6}"),
        Some(_) => "vs the finest point".into(),
        None => match m.measure {
            Measure::FrontRms => "vs Martin & Moyce".into(),
            Measure::FrontRmsShifted => format!("vs Martin & Moyce, clock shifted {}", m.shift.unwrap_or(0.0)),
            _ => "vs the fluid at rest".into(),
        },
    };
    let what = match m.measure {
        Measure::FrontRms | Measure::FrontRmsShifted => "front RMS relative error",
        Measure::BottomNoise => "bottom pressure std / (rho g H)",
        _ => "relative error",
    };
    format!("{}: {what} {against} (1)", m.name)
}

/// Draw `rows` into the PNG at `path`; `title` heads each panel.
pub fn draw(path: &Path, title: &str, metrics: &[Metric], rows: &[Row]) -> Result<(), Error> {
    let failed = |e: String| Error::io(format!("{}: {e}", path.display()));
    let labelled = crate::render::load_font();
    let root = BitMapBackend::new(path, size(metrics.len())).into_drawing_area();
    root.fill(&WHITE).map_err(|e| failed(e.to_string()))?;
    let root = match labelled {
        true => root.titled(title, ("sans-serif", 20)).map_err(|e| failed(e.to_string()))?,
        false => root,
    };
    let panels = root.split_evenly((1, metrics.len().max(1)));
    let mut series: Vec<&str> = Vec::new();
    for r in rows {
        if !series.contains(&r.series.as_str()) {
            series.push(&r.series);
        }
    }
    for (m, (metric, area)) in metrics.iter().zip(&panels).enumerate() {
        panel(area, metric, m, rows, &series, labelled).map_err(failed)?;
    }
    root.present().map_err(|e| failed(e.to_string()))
}

/// The bounds of positive values, widened to whole decades' quarters.
fn bounds(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values
        .filter(|v| *v > 0.0 && v.is_finite())
        .fold((f64::INFINITY, 0.0_f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if !lo.is_finite() {
        return 0.1..10.0;
    }
    (lo / 1.5)..(hi * 1.5).max(lo * 2.0)
}

fn panel(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    metric: &Metric,
    m: usize,
    rows: &[Row],
    series: &[&str],
    labelled: bool,
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<_>| e.to_string();
    let point = |r: &Row| r.errors[m].map(|(_, e)| (r.result.wall_seconds, e)).filter(|&(w, e)| w > 0.0 && e > 0.0);
    let xs = bounds(rows.iter().filter_map(point).map(|p| p.0));
    let ys = bounds(rows.iter().filter_map(point).map(|p| p.1));
    let mut builder = ChartBuilder::on(area);
    builder.margin(12);
    if labelled {
        builder.caption(&metric.name, ("sans-serif", 16)).x_label_area_size(44).y_label_area_size(80);
    }
    let mut chart = builder.build_cartesian_2d(xs.log_scale(), ys.log_scale()).map_err(err)?;
    if labelled {
        chart
            .configure_mesh()
            .x_desc("wall time of the run (s)")
            .x_labels(6)
            .y_labels(6)
            .x_label_formatter(&|v| tick(*v))
            .y_label_formatter(&|v| format!("{v:.1e}"))
            .y_desc(y_label(metric))
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .draw()
            .map_err(err)?;
    }
    let front: Vec<(f64, f64)> = pareto(rows, m).into_iter().filter_map(|i| point(&rows[i])).collect();
    chart
        .draw_series(front.iter().map(|&p| Circle::new(p, 11, BLACK.stroke_width(2))))
        .map_err(err)?;
    let line = chart
        .draw_series(std::iter::once(PathElement::new(front, BLACK.stroke_width(2))))
        .map_err(err)?;
    if labelled {
        line.label("Pareto front").legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], BLACK.stroke_width(2)));
    }
    for (k, name) in series.iter().enumerate() {
        let colour = Palette99::pick(k).to_rgba();
        let pts: Vec<(f64, f64)> = rows.iter().filter(|r| r.series == *name).filter_map(point).collect();
        let shape = k % 3;
        let drawn = chart
            .draw_series(pts.iter().map(|&p| marker(p, shape, colour)))
            .map_err(err)?;
        if labelled {
            drawn.label(name.to_string()).legend(move |(x, y)| marker((x + 8, y), shape, colour));
        }
    }
    if labelled {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(err)?;
    }
    Ok(())
}

/// The marker of a series: a filled circle, a filled triangle or a cross, by `shape`.
fn marker<DB: DrawingBackend, C: Clone + 'static>(at: C, shape: usize, colour: RGBAColor) -> DynElement<'static, DB, C> {
    match shape {
        0 => Circle::new(at, 6, colour.filled()).into_dyn(),
        1 => TriangleMarker::new(at, 8, colour.filled()).into_dyn(),
        _ => Cross::new(at, 6, colour.stroke_width(3)).into_dyn(),
    }
}

/// A tick label: three significant digits, no trailing zeros (`10`, `2.5`, `0.0125`).
fn tick(v: f64) -> String {
    let s = format!("{:.*}", (2 - v.abs().log10().floor() as i32).max(0) as usize, v);
    match s.contains('.') {
        true => s.trim_end_matches('0').trim_end_matches('.').to_string(),
        false => s,
    }
}
