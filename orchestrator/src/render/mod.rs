//! `cosim render`: pictures of a run from its MCAP log, one panel per instant in one PNG, or
//! the whole run as an animated GIF, one frame per particle snapshot ([`draw`] draws them).
//!
//! The log is read twice in streaming mode (no summary needed, so a killed run's log renders
//! too): once for the times of the particle and membrane messages, once to decode only the
//! messages the panels (or frames) and the particle paths need.

mod draw;

use crate::logread::{cloud_particles as particles, CloudParticle as Particle, MembraneStateMsg};
use crate::Error;
use foxglove::messages::PointCloud;
use plotters::prelude::*;
use prost::Message;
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
/// A tracked particle's path: (t, x, y).
type Path3 = Vec<(f64, f64, f64)>;

/// What to draw. Empty `times`: [`DEFAULT_PANELS`] instants evenly over the run. `track`: ids
/// of particles whose paths are drawn (a caller that knows "marked" particles passes theirs).
/// `animate`: an animated GIF instead of panels.
pub struct Request {
    pub times: Vec<f64>,
    pub width: u32,
    pub height: u32,
    pub track: Vec<u32>,
    pub animate: Option<Animation>,
}

/// The run as an animation: a frame for every `every`-th particle snapshot (for a log without
/// particles, membrane state), shown at `fps` frames per second.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Animation {
    pub fps: f64,
    pub every: usize,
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
    if let Some(a) = req.animate.filter(|a| !(a.fps > 0.0 && a.fps <= 100.0) || a.every == 0) {
        return Err(Error::bad_input(format!(
            "--fps {} and --every {}: give a frame rate in (0, 100] and a step of at least 1",
            a.fps, a.every
        )));
    }
    crate::log::refuse_overwriting(input, out, "--out")?;
    let file = crate::logread::LogFile::open(input)?;
    let bytes = file.bytes();
    let period = periodic_x(&file);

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
    let panel_times = if let Some(a) = req.animate {
        let frames = if cloud_times.is_empty() { &membrane_times } else { &cloud_times };
        frames.iter().copied().step_by(a.every).collect()
    } else if req.times.is_empty() {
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
    let mut paths: BTreeMap<u32, Path3> = BTreeMap::new();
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
    let frames: Vec<Frame> = picks
        .iter()
        .zip(&panels)
        .map(|(&(c, m), panel)| Frame {
            particles: c.and_then(|i| clouds.get(&i)).map_or(&[], Vec::as_slice),
            membrane: m.and_then(|i| states.get(&i)),
            until: c.map_or(f64::NEG_INFINITY, |i| cloud_times[i]),
            t: panel.particles.map_or(panel.membrane.unwrap_or(panel.t), |p| p.0),
        })
        .collect();
    let drawn: Vec<&Path3> = paths.values().collect();
    match req.animate {
        Some(a) => animate(out, req, a, &frames, &drawn, period, labelled)?,
        None => tile(out, req, &frames, &drawn, period, labelled)?,
    }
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

/// What one panel or frame shows: particle paths are drawn up to `until`, the time of its
/// particles; `t` is the time it is labelled with.
struct Frame<'a> {
    particles: &'a [Particle],
    membrane: Option<&'a MembraneStateMsg>,
    until: f64,
    t: f64,
}

/// The period of x of the logged scene (`fluid.periodic_x`), where particle paths wrap.
fn periodic_x(file: &crate::logread::LogFile) -> Option<f64> {
    let scene: toml::Table = file.scene_text().ok()?.parse().ok()?;
    let ends = scene.get("fluid")?.get("periodic_x")?.as_array()?;
    let end = |i: usize| ends.get(i)?.as_float().or_else(|| ends.get(i)?.as_integer().map(|v| v as f64));
    Some(end(1)? - end(0)?).filter(|p| *p > 0.0)
}

/// The frames as panels in one PNG: the grid of rows and columns that draws them largest.
fn tile(out: &Path, req: &Request, frames: &[Frame], paths: &[&Path3], period: Option<f64>, labelled: bool) -> Result<(), Error> {
    let failed = |e: String| Error::io(format!("{}: {e}", out.display()));
    crate::log::make_parent(out)?;
    let n = frames.len().max(1);
    let cell = |cols: usize| (req.width / cols as u32, req.height / n.div_ceil(cols) as u32);
    let style = draw::Style::new(frames, paths, period, labelled);
    let cols = (1..=n).max_by(|&a, &b| style.fit(cell(a)).total_cmp(&style.fit(cell(b)))).unwrap_or(1);
    let style = style.sized(cell(cols));
    let root = BitMapBackend::new(out, (req.width, req.height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| failed(e.to_string()))?;
    for (area, frame) in root.split_evenly((n.div_ceil(cols), cols)).iter().zip(frames) {
        draw::panel(area, &style, frame, paths, &format!("t = {:.3}", frame.t)).map_err(failed)?;
    }
    root.present().map_err(|e| failed(e.to_string()))
}

/// The frames as an animated GIF at `a.fps`.
fn animate(
    out: &Path,
    req: &Request,
    a: Animation,
    frames: &[Frame],
    paths: &[&Path3],
    period: Option<f64>,
    labelled: bool,
) -> Result<(), Error> {
    let failed = |e: String| Error::io(format!("{}: {e}", out.display()));
    crate::log::make_parent(out)?;
    let style = draw::Style::new(frames, paths, period, labelled).sized((req.width, req.height));
    let delay_ms = (1000.0 / a.fps).round() as u32;
    let root = BitMapBackend::gif(out, (req.width, req.height), delay_ms)
        .map_err(|e| failed(e.to_string()))?
        .into_drawing_area();
    for frame in frames {
        root.fill(&WHITE).map_err(|e| failed(e.to_string()))?;
        draw::panel(&root, &style, frame, paths, &format!("t = {:.3}", frame.t)).map_err(failed)?;
        root.present().map_err(|e| failed(e.to_string()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::views::{particle_cloud, ParticleFields};

    /// A log of a periodic channel x in [0, 2): a frame of still wall particles, and particle
    /// 7 leaving through x = 2 and coming back in at x = 0.
    fn wrapping_log(path: &Path) {
        let mut log = crate::log::McapLog::create(path, "[fluid]\nperiodic_x = [0.0, 2.0]\n", "wrap").unwrap();
        for (step, x) in [1.90, 1.95, 1.99, 0.03, 0.08].into_iter().enumerate() {
            let (xs, ys) = (vec![0.0, 2.0, 0.0, 2.0, x], vec![0.0, 0.0, 1.0, 1.0, 0.5]);
            let zero = vec![0.0; 5];
            let fields = ParticleFields {
                x: &xs,
                y: &ys,
                vx: &zero,
                vy: &zero,
                p: &zero,
                kind: &[1.0, 1.0, 1.0, 1.0, 0.0],
                id: &[0.0, 1.0, 2.0, 3.0, 7.0],
            };
            let t = step as f64 * 0.1;
            log.write(FLUID_PARTICLES, t, &particle_cloud(t, &fields)).unwrap();
        }
        log.finish().unwrap();
    }

    #[test]
    fn a_path_that_wraps_through_the_periodic_ends_draws_no_line_across_the_channel() {
        let dir = std::env::temp_dir().join(format!("cosim-render-wrap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (log, png) = (dir.join("wrap.mcap"), dir.join("wrap.png"));
        wrapping_log(&log);
        let req = Request {
            times: vec![0.4],
            width: 600,
            height: 400,
            track: vec![7],
            animate: None,
        };
        render(&log, &png, &req).unwrap();
        let decoder = png::Decoder::new(std::fs::File::open(&png).unwrap());
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        let channels = info.color_type.samples();
        let track: Vec<u32> = buf[..info.buffer_size()]
            .chunks_exact(channels)
            .enumerate()
            .filter(|(_, c)| c[..3] == [200, 0, 160])
            .map(|(i, _)| i as u32 % info.width)
            .collect();
        std::fs::remove_dir_all(&dir).ok();
        // The path is drawn at both ends of the channel, and nothing of it in the middle half.
        let (w, x) = (info.width, |f: f64| (f * info.width as f64) as u32);
        assert!(track.iter().any(|&c| c < x(0.3)) && track.iter().any(|&c| c > x(0.7)), "{track:?} of {w}");
        assert!(track.iter().all(|&c| c < x(0.3) || c > x(0.7)), "a line across: {track:?} of {w}");
    }
}
