//! `cosim render`: pictures of a run from its MCAP log, one panel per instant, in one PNG.
//!
//! The log is read twice in streaming mode (no summary needed, so a killed run's log renders
//! too): once for the times of the particle and membrane messages, once to decode only the
//! messages the panels and the particle paths need, so memory does not grow with the run.

use foxglove::messages::PointCloud;
use plotters::prelude::*;
use prost::Message;
use schemas::particle::Kind;
use crate::logread::{cloud_particles as particles, CloudParticle as Particle, MembraneStateMsg};
use crate::Error;
use schemas::topics::{FLUID_PARTICLES, MEMBRANE_STATE};
use std::collections::{BTreeMap, HashMap, HashSet};
use std::fmt;
use std::path::{Path, PathBuf};

/// Panels when no times are asked for.
const DEFAULT_PANELS: usize = 4;
/// Fonts tried for the panel labels (plotters' `ab_glyph` reads no system font list);
/// `COSIM_FONT` names another. Without one the panels go unlabelled.
const FONTS: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
];
const MARGIN: i32 = 8;
const LABEL_HEIGHT: i32 = 24;

const FLUID_LOW: RGBColor = RGBColor(170, 210, 255);
const FLUID_HIGH: RGBColor = RGBColor(0, 50, 170);
const WALL: RGBColor = RGBColor(110, 110, 110);
const DUMMY: RGBColor = RGBColor(205, 205, 205);
const RIGID: RGBColor = RGBColor(230, 90, 20);
const MEMBRANE_PARTICLE: RGBColor = RGBColor(40, 160, 40);
/// The membrane line eta(x); tests/render.rs counts its pixels.
const MEMBRANE_LINE: RGBColor = RGBColor(0, 90, 0);
const TRACK: RGBColor = RGBColor(200, 0, 160);

/// What to draw. Empty `times`: [`DEFAULT_PANELS`] instants evenly over the run. `track`: ids
/// of particles whose paths are drawn (a caller that knows "marked" particles passes theirs).
pub struct Request {
    pub times: Vec<f64>,
    pub width: u32,
    pub height: u32,
    pub track: Vec<u32>,
}

/// One panel as drawn: the instant asked for and the times of the messages nearest it.
pub struct Panel {
    pub t: f64,
    pub particles: Option<(f64, usize)>,
    pub membrane: Option<f64>,
}

impl fmt::Display for Panel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "t = {:.4}:", self.t)?;
        match self.particles {
            Some((t, n)) => write!(f, " {n} particles at t = {t:.4}")?,
            None => write!(f, " no particles")?,
        }
        match self.membrane {
            Some(t) => write!(f, ", membrane at t = {t:.4}"),
            None => write!(f, ", no membrane"),
        }
    }
}

/// The picture written: its panels, tracked ids found in no message, whether the panels are
/// labelled, and why reading stopped early (a log cut off by a killed run).
pub struct Picture {
    pub panels: Vec<Panel>,
    pub untracked: Vec<u32>,
    pub labelled: bool,
    pub stopped_early: Option<String>,
}

enum Topic {
    Particles,
    Membrane,
}

/// Render `input` to `out` as `req` asks. A log that cannot be read or has nothing to draw is
/// [`Error::BadInput`]; a picture that cannot be written, [`Error::Io`].
pub fn render(input: &Path, out: &Path, req: &Request) -> Result<Picture, Error> {
    let name = input.display().to_string();
    let bad = |e: String| Error::bad_input(format!("{name}: {e}"));
    if let Some(t) = req.times.iter().find(|t| !t.is_finite()) {
        return Err(bad(format!("time {t} is not a number")));
    }
    crate::log::refuse_overwriting(input, out, "--out")?;
    let file = crate::logread::LogFile::open(input)?;
    let bytes = file.bytes();

    // Pass 1: when each message was logged.
    let (mut cloud_times, mut membrane_times) = (Vec::new(), Vec::new());
    let stopped_early = each_message(bytes, |topic, t, _| {
        match topic {
            Topic::Particles => cloud_times.push(t),
            Topic::Membrane => membrane_times.push(t),
        }
        Ok(())
    })
    .map_err(bad)?;
    let all = cloud_times.iter().chain(&membrane_times);
    let (t0, t1) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &t| (a.min(t), b.max(t)));
    if t0 > t1 {
        return Err(bad(format!(
            "no {FLUID_PARTICLES} and no {MEMBRANE_STATE} messages to draw"
        )));
    }
    let panel_times = if req.times.is_empty() {
        (0..DEFAULT_PANELS)
            .map(|i| t0 + (t1 - t0) * i as f64 / (DEFAULT_PANELS - 1) as f64)
            .collect()
    } else {
        req.times.clone()
    };
    let picks: Vec<(Option<usize>, Option<usize>)> = panel_times
        .iter()
        .map(|&t| (nearest(&cloud_times, t), nearest(&membrane_times, t)))
        .collect();

    // Pass 2: decode what the panels show, and the tracked particles up to the last panel.
    let wanted_clouds: HashSet<usize> = picks.iter().filter_map(|p| p.0).collect();
    let wanted_states: HashSet<usize> = picks.iter().filter_map(|p| p.1).collect();
    let track_until = wanted_clouds
        .iter()
        .map(|&i| cloud_times[i])
        .fold(f64::NEG_INFINITY, f64::max);
    let tracked: HashSet<u32> = req.track.iter().copied().collect();
    let mut clouds: HashMap<usize, Vec<Particle>> = HashMap::new();
    let mut states: HashMap<usize, MembraneStateMsg> = HashMap::new();
    let mut paths: BTreeMap<u32, Vec<(f64, f64, f64)>> = BTreeMap::new();
    let mut counts = (0, 0);
    each_message(bytes, |topic, t, data| {
        match topic {
            Topic::Particles => {
                let i = counts.0;
                counts.0 += 1;
                let tracking = !tracked.is_empty() && t <= track_until;
                if !wanted_clouds.contains(&i) && !tracking {
                    return Ok(());
                }
                let cloud = PointCloud::decode(data).map_err(|e| format!("{FLUID_PARTICLES} at t = {t}: {e}"))?;
                let points = particles(&cloud).map_err(|e| format!("{FLUID_PARTICLES} at t = {t}: {e}"))?;
                if tracking {
                    for q in points.iter().filter(|q| tracked.contains(&q.id)) {
                        paths.entry(q.id).or_default().push((t, q.x, q.y));
                    }
                }
                if wanted_clouds.contains(&i) {
                    clouds.insert(i, points);
                }
            }
            Topic::Membrane => {
                let i = counts.1;
                counts.1 += 1;
                if wanted_states.contains(&i) {
                    let m = MembraneStateMsg::decode(data).map_err(|e| format!("{MEMBRANE_STATE} at t = {t}: {e}"))?;
                    states.insert(i, m);
                }
            }
        }
        Ok(())
    })
    .map_err(bad)?;

    let panels: Vec<Panel> = panel_times
        .iter()
        .zip(&picks)
        .map(|(&t, &(c, m))| Panel {
            t,
            particles: c.map(|i| (cloud_times[i], clouds.get(&i).map_or(0, Vec::len))),
            membrane: m.map(|i| membrane_times[i]),
        })
        .collect();
    let labelled = load_font();
    let scenes: Vec<Scene> = picks
        .iter()
        .map(|&(c, m)| Scene {
            particles: c.and_then(|i| clouds.get(&i)).map_or(&[], Vec::as_slice),
            membrane: m.and_then(|i| states.get(&i)),
            until: c.map_or(f64::NEG_INFINITY, |i| cloud_times[i]),
        })
        .collect();
    draw(out, req, &panels, &scenes, &paths, labelled)?;
    Ok(Picture {
        untracked: req.track.iter().copied().filter(|id| !paths.contains_key(id)).collect(),
        panels,
        labelled,
        stopped_early,
    })
}

/// Call `f` with every particle and membrane message; returns why reading stopped early, if it
/// did after at least one message (what a killed run leaves is still worth drawing).
fn each_message(
    bytes: &[u8],
    mut f: impl FnMut(Topic, f64, &[u8]) -> Result<(), String>,
) -> Result<Option<String>, String> {
    crate::logread::each_message(bytes, &[FLUID_PARTICLES, MEMBRANE_STATE], |topic, t, data| {
        let topic = match topic {
            FLUID_PARTICLES => Topic::Particles,
            _ => Topic::Membrane,
        };
        f(topic, t, data)
    })
}

/// Index of the time nearest `t` (the first of equals).
fn nearest(times: &[f64], t: f64) -> Option<usize> {
    (0..times.len()).min_by(|&a, &b| (times[a] - t).abs().total_cmp(&(times[b] - t).abs()))
}


/// Register the first font found as plotters' "sans-serif"; false if there is none.
pub(crate) fn load_font() -> bool {
    let from_env = std::env::var_os("COSIM_FONT").map(PathBuf::from);
    from_env.into_iter().chain(FONTS.iter().map(PathBuf::from)).any(|path| {
        std::fs::read(path).is_ok_and(|bytes| {
            // plotters keeps fonts for the life of the program, and this command is one-shot
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok()
        })
    })
}

/// What one panel shows; particle paths are drawn up to `until`, the time of its particles.
struct Scene<'a> {
    particles: &'a [Particle],
    membrane: Option<&'a MembraneStateMsg>,
    until: f64,
}

/// The world-to-pixel map of a panel: one scale for x and y, the data centred.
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

fn draw(
    out: &Path,
    req: &Request,
    panels: &[Panel],
    scenes: &[Scene],
    paths: &BTreeMap<u32, Vec<(f64, f64, f64)>>,
    labelled: bool,
) -> Result<(), Error> {
    let failed = |e: String| Error::io(format!("{}: {e}", out.display()));
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| failed(format!("cannot create {}: {e}", dir.display())))?;
    }

    // The same bounds and scale in every panel, so the panels compare.
    let mut points: Vec<(f64, f64)> = Vec::new();
    for s in scenes {
        points.extend(s.particles.iter().map(|q| (q.x, q.y)));
        if let Some(m) = s.membrane {
            points.extend(m.x.iter().copied().zip(m.eta.iter().copied()));
        }
    }
    points.extend(paths.values().flatten().map(|&(_, x, y)| (x, y)));
    let (mut x0, mut x1, mut y0, mut y1) = points.iter().filter(|(x, y)| x.is_finite() && y.is_finite()).fold(
        (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY),
        |(a, b, c, d), &(x, y)| (a.min(x), b.max(x), c.min(y), d.max(y)),
    );
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    let pad = 0.03 * (x1 - x0).max(y1 - y0).max(1e-9);
    let (x0, x1, y0, y1) = (x0 - pad, x1 + pad, y0 - pad, y1 + pad);

    let label = if labelled { LABEL_HEIGHT } else { 0 };
    let (w, h) = (req.width as f64, req.height as f64);
    let fit = |cols: usize| {
        let rows = panels.len().div_ceil(cols);
        let cw = w / cols as f64 - 2.0 * MARGIN as f64;
        let ch = h / rows as f64 - 2.0 * MARGIN as f64 - label as f64;
        (cw / (x1 - x0)).min(ch / (y1 - y0))
    };
    let cols = (1..=panels.len())
        .max_by(|&a, &b| fit(a).total_cmp(&fit(b)))
        .unwrap_or(1);
    let rows = panels.len().div_ceil(cols);
    let scale = fit(cols).max(1e-9);
    let radius = (0.45 * spacing(scenes) * scale).round().max(1.0) as i32;
    let (p_low, p_high) = pressure_range(scenes);

    let root = BitMapBackend::new(out, (req.width, req.height)).into_drawing_area();
    let err = |e: DrawingAreaErrorKind<_>| failed(e.to_string());
    root.fill(&WHITE).map_err(err)?;
    for ((cell, panel), scene) in root.split_evenly((rows, cols)).iter().zip(panels).zip(scenes) {
        let (cw, ch) = cell.dim_in_pixel();
        let view = View {
            x0,
            y1,
            scale,
            left: (cw as f64 - (x1 - x0) * scale) / 2.0,
            top: label as f64 + (ch as f64 - label as f64 - (y1 - y0) * scale) / 2.0,
        };
        cell.draw(&Rectangle::new(
            [(0, 0), (cw as i32 - 1, ch as i32 - 1)],
            RGBColor(225, 225, 225),
        ))
        .map_err(err)?;
        // back to front: dummies, walls, fluid, rigid bodies, membrane particles
        for kind in [Kind::Dummy, Kind::Wall, Kind::Fluid, Kind::Rigid, Kind::Membrane] {
            for q in scene.particles.iter().filter(|q| q.kind == Some(kind)) {
                let color = match kind {
                    Kind::Fluid => blend(FLUID_LOW, FLUID_HIGH, (q.p - p_low) / (p_high - p_low)),
                    Kind::Wall => WALL,
                    Kind::Dummy => DUMMY,
                    Kind::Rigid => RIGID,
                    Kind::Membrane => MEMBRANE_PARTICLE,
                };
                cell.draw(&Circle::new(view.px(q.x, q.y), radius, color.filled()))
                    .map_err(err)?;
            }
        }
        for path in paths.values() {
            let line: Vec<_> = path
                .iter()
                .filter(|p| p.0 <= scene.until)
                .map(|&(_, x, y)| view.px(x, y))
                .collect();
            // the path, and a dot where the particle is at the panel's time
            if let Some(&now) = line.last() {
                cell.draw(&Circle::new(now, radius + 1, TRACK.filled())).map_err(err)?;
                cell.draw(&PathElement::new(line, TRACK.stroke_width(2))).map_err(err)?;
            }
        }
        if let Some(m) = scene.membrane {
            let line = m.x.iter().zip(&m.eta).map(|(&x, &y)| view.px(x, y));
            cell.draw(&PathElement::new(
                line.collect::<Vec<_>>(),
                MEMBRANE_LINE.stroke_width(2),
            ))
            .map_err(err)?;
        }
        if labelled {
            let text = format!(
                "t = {:.3}",
                panel.particles.map_or(panel.membrane.unwrap_or(panel.t), |p| p.0)
            );
            cell.draw(&Text::new(text, (MARGIN, MARGIN / 2), ("sans-serif", 20).into_font()))
                .map_err(err)?;
        }
    }
    root.present().map_err(err)
}

/// The particle spacing, as the median nearest-neighbour distance of a sample of the first
/// panel's particles (a log carries no spacing; the dots should just touch).
fn spacing(scenes: &[Scene]) -> f64 {
    let Some(ps) = scenes.iter().map(|s| s.particles).find(|p| p.len() > 1) else {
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

/// The 2nd and 98th percentiles of the fluid pressure over all panels: a few noisy particles
/// should not wash out the colours of the rest.
fn pressure_range(scenes: &[Scene]) -> (f64, f64) {
    let mut p: Vec<f64> = scenes
        .iter()
        .flat_map(|s| s.particles.iter().filter(|q| q.kind == Some(Kind::Fluid)).map(|q| q.p))
        .filter(|p| p.is_finite())
        .collect();
    p.sort_by(f64::total_cmp);
    let at = |f: f64| {
        p.get(((p.len() as f64 - 1.0) * f).round() as usize)
            .copied()
            .unwrap_or(0.0)
    };
    let (low, high) = (at(0.02), at(0.98));
    (low, if high > low { high } else { low + 1.0 })
}

fn blend(a: RGBColor, b: RGBColor, s: f64) -> RGBColor {
    let s = if s.is_finite() { s.clamp(0.0, 1.0) } else { 0.0 };
    let mix = |u: u8, v: u8| (u as f64 + (v as f64 - u as f64) * s).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}
