//! Drawing the panels: particles by kind (fluid by pressure, with its colour bar), the
//! membrane line, the tracked particles' paths (cut where they wrap through a periodic end),
//! and axes with lengths. Every panel of a picture, and every frame of an animation, shares
//! one [`Style`], so they compare.

use super::{Frame, Path3};
use crate::logread::CloudParticle as Particle;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use schemas::particle::Kind;

const MARGIN: i32 = 8;
/// The panel's time label, above the picture.
pub(super) const LABEL_HEIGHT: i32 = 24;
/// Room for the y axis's numbers, and for the x axis's below.
const AXIS_WIDTH: i32 = 40;
const AXIS_HEIGHT: i32 = 20;
/// Room right of the picture for the pressure colour bar and its numbers.
const BAR_ROOM: i32 = 76;
const BAR_WIDTH: i32 = 12;
const FONT: u32 = 13;

const FLUID_LOW: RGBColor = RGBColor(170, 210, 255);
const FLUID_HIGH: RGBColor = RGBColor(0, 50, 170);
const WALL: RGBColor = RGBColor(110, 110, 110);
const DUMMY: RGBColor = RGBColor(205, 205, 205);
const RIGID: RGBColor = RGBColor(230, 90, 20);
const MEMBRANE_PARTICLE: RGBColor = RGBColor(40, 160, 40);
/// The membrane line eta(x); tests/render.rs counts its pixels.
const MEMBRANE_LINE: RGBColor = RGBColor(0, 90, 0);
const TRACK: RGBColor = RGBColor(200, 0, 160);
const AXIS: RGBColor = RGBColor(60, 60, 60);

pub(super) type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// What the panels share: the world's bounds and scale, the dots' radius, the pressure range
/// of the colours (none: no fluid), the period of x (paths wrap there), whether text is drawn.
pub(super) struct Style {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    scale: f64,
    radius: i32,
    /// The particle spacing in lengths, for the dots' radius.
    spacing: f64,
    pressure: Option<(f64, f64)>,
    period: Option<f64>,
    labelled: bool,
}

impl Style {
    /// The style of `frames` and `paths`, to be [`Style::sized`] for its panels.
    pub(super) fn new(frames: &[Frame], paths: &[&Path3], period: Option<f64>, labelled: bool) -> Self {
        let (x0, x1, y0, y1) = bounds(frames, paths);
        Style {
            x0,
            x1,
            y0,
            y1,
            scale: 1.0,
            radius: 1,
            spacing: spacing(frames),
            pressure: pressure_range(frames),
            period,
            labelled,
        }
    }

    /// This style drawn in panels of `cell` pixels: its scale and the dots' radius.
    pub(super) fn sized(mut self, cell: (u32, u32)) -> Self {
        self.scale = self.fit(cell);
        self.radius = (0.45 * self.spacing * self.scale).round().max(1.0) as i32;
        self
    }

    /// Pixels around the picture in a panel: (left, top, right, bottom).
    fn chrome(&self) -> (i32, i32, i32, i32) {
        let text = |n: i32| if self.labelled { n } else { 0 };
        let bar = if self.pressure.is_some() { text(BAR_ROOM - 3 * BAR_WIDTH) + 3 * BAR_WIDTH } else { 0 };
        (
            MARGIN + text(AXIS_WIDTH),
            MARGIN + text(LABEL_HEIGHT),
            MARGIN + bar,
            MARGIN + text(AXIS_HEIGHT),
        )
    }

    /// The scale (pixels per length) that fits the world into a panel of `cell` pixels.
    pub(super) fn fit(&self, cell: (u32, u32)) -> f64 {
        let (l, t, r, b) = self.chrome();
        let w = cell.0 as f64 - (l + r) as f64;
        let h = cell.1 as f64 - (t + b) as f64;
        (w / (self.x1 - self.x0)).min(h / (self.y1 - self.y0)).max(1e-9)
    }

    /// The world-to-pixel map in a panel of `cell` pixels: the picture centred in what the
    /// chrome leaves.
    fn view(&self, cell: (u32, u32)) -> View {
        let (l, t, r, b) = self.chrome();
        let free = |size: u32, before: i32, after: i32, span: f64| {
            before as f64 + ((size as f64 - (before + after) as f64) - span * self.scale).max(0.0) / 2.0
        };
        View {
            x0: self.x0,
            y1: self.y1,
            scale: self.scale,
            left: free(cell.0, l, r, self.x1 - self.x0),
            top: free(cell.1, t, b, self.y1 - self.y0),
        }
    }
}

/// The world-to-pixel map of a panel: one scale for x and y.
struct View {
    x0: f64,
    y1: f64,
    scale: f64,
    left: f64,
    top: f64,
}

impl View {
    fn px(&self, x: f64, y: f64) -> (i32, i32) {
        (
            (self.left + (x - self.x0) * self.scale).round() as i32,
            (self.top + (self.y1 - y) * self.scale).round() as i32,
        )
    }
}

/// Draw one panel of `frame` into `cell`, titled `label` (when text is drawn).
pub(super) fn panel(cell: &Area, style: &Style, frame: &Frame, paths: &[&Path3], label: &str) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<_>| e.to_string();
    let (cw, ch) = cell.dim_in_pixel();
    let view = style.view((cw, ch));
    cell.draw(&Rectangle::new([(0, 0), (cw as i32 - 1, ch as i32 - 1)], RGBColor(225, 225, 225)))
        .map_err(err)?;
    // back to front: dummies, walls, fluid, rigid bodies, membrane particles
    for kind in [Kind::Dummy, Kind::Wall, Kind::Fluid, Kind::Rigid, Kind::Membrane] {
        for q in frame.particles.iter().filter(|q| q.kind == Some(kind)) {
            let color = match kind {
                Kind::Fluid => style.pressure.map_or(FLUID_HIGH, |(lo, hi)| blend(FLUID_LOW, FLUID_HIGH, (q.p - lo) / (hi - lo))),
                Kind::Wall => WALL,
                Kind::Dummy => DUMMY,
                Kind::Rigid => RIGID,
                Kind::Membrane => MEMBRANE_PARTICLE,
            };
            cell.draw(&Circle::new(view.px(q.x, q.y), style.radius, color.filled())).map_err(err)?;
        }
    }
    for path in paths {
        let pieces = segments(path, frame.until, style.period);
        // the path, and a dot where the particle is at the panel's time
        if let Some(&(x, y)) = pieces.last().and_then(|p| p.last()) {
            cell.draw(&Circle::new(view.px(x, y), style.radius + 1, TRACK.filled())).map_err(err)?;
        }
        for piece in pieces {
            let line: Vec<_> = piece.iter().map(|&(x, y)| view.px(x, y)).collect();
            cell.draw(&PathElement::new(line, TRACK.stroke_width(2))).map_err(err)?;
        }
    }
    if let Some(m) = frame.membrane {
        let line: Vec<_> = m.x.iter().zip(&m.eta).map(|(&x, &y)| view.px(x, y)).collect();
        cell.draw(&PathElement::new(line, MEMBRANE_LINE.stroke_width(2))).map_err(err)?;
    }
    axes(cell, style, &view)?;
    if let Some(range) = style.pressure {
        colour_bar(cell, style, &view, range)?;
    }
    if style.labelled {
        cell.draw(&Text::new(label.to_string(), (MARGIN, MARGIN / 2), ("sans-serif", 20).into_font()))
            .map_err(err)?;
    }
    Ok(())
}

/// The x axis below the picture and the y axis left of it, with ticks at round lengths.
fn axes(cell: &Area, style: &Style, view: &View) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<_>| e.to_string();
    let (left, bottom) = view.px(style.x0, style.y0);
    let (right, top) = view.px(style.x1, style.y1);
    cell.draw(&PathElement::new(vec![(left, top), (left, bottom), (right, bottom)], AXIS.stroke_width(1)))
        .map_err(err)?;
    let font = ("sans-serif", FONT).into_font().color(&AXIS);
    for x in ticks(style.x0, style.x1) {
        let (px, _) = view.px(x, style.y0);
        cell.draw(&PathElement::new(vec![(px, bottom), (px, bottom + 4)], AXIS.stroke_width(1))).map_err(err)?;
        if style.labelled {
            let at = font.clone().pos(Pos::new(HPos::Center, VPos::Top));
            cell.draw(&Text::new(number(x), (px, bottom + 7), at)).map_err(err)?;
        }
    }
    for y in ticks(style.y0, style.y1) {
        let (_, py) = view.px(style.x0, y);
        cell.draw(&PathElement::new(vec![(left - 4, py), (left, py)], AXIS.stroke_width(1))).map_err(err)?;
        if style.labelled {
            let at = font.clone().pos(Pos::new(HPos::Right, VPos::Center));
            cell.draw(&Text::new(number(y), (left - 6, py), at)).map_err(err)?;
        }
    }
    Ok(())
}

/// The pressure's colours from `lo` (bottom) to `hi` (top), right of the picture, with both
/// numbers and the pressure's unit.
fn colour_bar(cell: &Area, style: &Style, view: &View, (lo, hi): (f64, f64)) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<_>| e.to_string();
    let (right, bottom) = view.px(style.x1, style.y0);
    let (_, top) = view.px(style.x1, style.y1);
    let x = right + BAR_WIDTH;
    let rows = (bottom - top).max(1);
    for r in 0..=rows {
        let c = blend(FLUID_LOW, FLUID_HIGH, r as f64 / rows as f64);
        cell.draw(&PathElement::new(vec![(x, bottom - r), (x + BAR_WIDTH, bottom - r)], c.stroke_width(1)))
            .map_err(err)?;
    }
    cell.draw(&Rectangle::new([(x, top), (x + BAR_WIDTH, bottom)], AXIS.stroke_width(1))).map_err(err)?;
    if style.labelled {
        let font = ("sans-serif", FONT).into_font().color(&AXIS);
        let side = |v: VPos| font.clone().pos(Pos::new(HPos::Left, v));
        let tx = x + BAR_WIDTH + 4;
        cell.draw(&Text::new(number(hi), (tx, top), side(VPos::Top))).map_err(err)?;
        cell.draw(&Text::new(number(lo), (tx, bottom), side(VPos::Bottom))).map_err(err)?;
        // Pressure in the scene's units: density times (length / time)^2, Pa in SI.
        cell.draw(&Text::new("p", (tx, (top + bottom) / 2 - FONT as i32), side(VPos::Center))).map_err(err)?;
        cell.draw(&Text::new("ρL²/T²", (tx, (top + bottom) / 2 + 2), side(VPos::Center))).map_err(err)?;
    }
    Ok(())
}

/// Round values in [a, b]: steps of 1, 2 or 5 times a power of ten, at most 5 steps.
fn ticks(a: f64, b: f64) -> Vec<f64> {
    let span = b - a;
    if !(span.is_finite() && span > 0.0) {
        return Vec::new();
    }
    let e = (span / 5.0).log10().floor() as i32;
    let m = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .find(|m| span / (m * 10f64.powi(e)) <= 5.0)
        .unwrap_or(10.0);
    // i m 10^e, divided rather than multiplied by a negative power: 0.3, not 0.30000000000000004
    let value = |i: i64| match e < 0 {
        true => i as f64 * m / 10f64.powi(-e),
        false => i as f64 * m * 10f64.powi(e),
    };
    let step = m * 10f64.powi(e);
    ((a / step).ceil() as i64..=(b / step).floor() as i64).map(value).collect()
}

/// A tick's or a bound's number: three significant digits, no trailing zeros.
fn number(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{}", if v.is_finite() { 0.0 } else { v });
    }
    let magnitude = v.abs().log10().floor() as i32;
    if !(-3..5).contains(&magnitude) {
        return format!("{v:.2e}");
    }
    let decimals = (2 - magnitude).max(0) as usize;
    let s = format!("{v:.decimals$}");
    match s.contains('.') {
        true => s.trim_end_matches('0').trim_end_matches('.').to_string(),
        false => s,
    }
}

/// The pieces of `path` up to time `until`: a new piece wherever a step jumps by more than
/// half of `period` in x (a wrap through the periodic ends, not a motion).
pub(super) fn segments(path: &Path3, until: f64, period: Option<f64>) -> Vec<Vec<(f64, f64)>> {
    let mut pieces: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut last: Option<f64> = None;
    for &(_, x, y) in path.iter().filter(|p| p.0 <= until) {
        let wrapped = matches!((last, period), (Some(lx), Some(p)) if (x - lx).abs() > 0.5 * p);
        if wrapped || pieces.is_empty() {
            pieces.push(Vec::new());
        }
        if let Some(piece) = pieces.last_mut() {
            piece.push((x, y));
        }
        last = Some(x);
    }
    pieces
}

/// The bounds of everything drawn, padded by 3 %.
fn bounds(frames: &[Frame], paths: &[&Path3]) -> (f64, f64, f64, f64) {
    let mut points: Vec<(f64, f64)> = Vec::new();
    for f in frames {
        points.extend(f.particles.iter().map(|q| (q.x, q.y)));
        if let Some(m) = f.membrane {
            points.extend(m.x.iter().copied().zip(m.eta.iter().copied()));
        }
    }
    points.extend(paths.iter().flat_map(|p| p.iter()).map(|&(_, x, y)| (x, y)));
    let (mut x0, mut x1, mut y0, mut y1) = points.iter().filter(|(x, y)| x.is_finite() && y.is_finite()).fold(
        (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY),
        |(a, b, c, d), &(x, y)| (a.min(x), b.max(x), c.min(y), d.max(y)),
    );
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    let pad = 0.03 * (x1 - x0).max(y1 - y0).max(1e-9);
    (x0 - pad, x1 + pad, y0 - pad, y1 + pad)
}

/// The particle spacing, as the median nearest-neighbour distance of a sample of the first
/// frame's particles (a log carries no spacing; the dots should just touch).
fn spacing(frames: &[Frame]) -> f64 {
    let Some(ps) = frames.iter().map(|s| s.particles).find(|p| p.len() > 1) else {
        return 0.0;
    };
    let step = ps.len().div_ceil(200);
    let mut d: Vec<f64> = (0..ps.len())
        .step_by(step)
        .map(|i| {
            ps.iter()
                .enumerate()
                .filter(|&(j, _)| j != i)
                .map(|(_, q)| (q.x - ps[i].x).hypot(q.y - ps[i].y))
                .fold(f64::INFINITY, f64::min)
        })
        .filter(|d| d.is_finite() && *d > 0.0)
        .collect();
    d.sort_by(f64::total_cmp);
    d.get(d.len() / 2).copied().unwrap_or(0.0)
}

/// The 2nd and 98th percentiles of the fluid pressure over all frames (a few noisy particles
/// should not wash out the colours of the rest); none without fluid particles.
fn pressure_range(frames: &[Frame]) -> Option<(f64, f64)> {
    let fluid = |q: &&Particle| q.kind == Some(Kind::Fluid);
    let mut p: Vec<f64> = frames
        .iter()
        .flat_map(|s| s.particles.iter().filter(fluid).map(|q| q.p))
        .filter(|p| p.is_finite())
        .collect();
    if p.is_empty() {
        return None;
    }
    p.sort_by(f64::total_cmp);
    let at = |f: f64| p[((p.len() as f64 - 1.0) * f).round() as usize];
    let (low, high) = (at(0.02), at(0.98));
    Some((low, if high > low { high } else { low + 1.0 }))
}

fn blend(a: RGBColor, b: RGBColor, s: f64) -> RGBColor {
    let s = if s.is_finite() { s.clamp(0.0, 1.0) } else { 0.0 };
    let mix = |u: u8, v: u8| (u as f64 + (v as f64 - u as f64) * s).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_path_through_the_periodic_ends_is_cut_there_and_nowhere_else() {
        // x in [0, 2): out at 1.98, back in at 0.01.
        let path = vec![(0.0, 1.9, 0.1), (1.0, 1.98, 0.1), (2.0, 0.01, 0.1), (3.0, 0.08, 0.12), (4.0, 0.2, 0.1)];
        let pieces = segments(&path, 3.5, Some(2.0));
        assert_eq!(pieces, vec![vec![(1.9, 0.1), (1.98, 0.1)], vec![(0.01, 0.1), (0.08, 0.12)]]);
        for piece in &pieces {
            assert!(piece.windows(2).all(|w| (w[1].0 - w[0].0).abs() < 1.0));
        }
        // Without a period the same points are one path.
        assert_eq!(segments(&path, 10.0, None).len(), 1);
    }

    #[test]
    fn ticks_are_round_and_inside() {
        assert_eq!(ticks(-0.06, 2.06), vec![0.0, 0.5, 1.0, 1.5, 2.0]);
        assert_eq!(ticks(0.0, 0.35), vec![0.0, 0.1, 0.2, 0.3]);
        assert!(ticks(1.0, 1.0).is_empty());
        assert_eq!((number(0.5), number(1200.0), number(-0.0125), number(2.5e-5)), ("0.5".into(), "1200".into(), "-0.0125".into(), "2.50e-5".into()));
    }
}
