//! `cosim study NAME|FILE`: speed against error. A study (TOML, [`spec`]) names a base scene,
//! the keys to vary and the error metrics with their references; its points ([`grid`]) run as
//! real `cosim run` processes ([`run`]), `jobs` at a time, each measured from its log
//! ([`metrics`]); the rows go to a CSV ([`csv`]) and a log-log picture of error against wall
//! time with the Pareto front ([`plot`]). A point's result is kept in the output directory
//! under a hash of its resolved scene, so a study continues where it stopped; [`plan`] writes
//! the same points as jobs for a scheduler on other machines.

pub mod csv;
pub mod grid;
pub mod metrics;
pub mod plan;
pub mod plot;
pub mod run;
pub mod spec;
pub mod table;

use crate::Error;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// (name, TOML text) of every built-in study.
pub const BUILT_IN: &[(&str, &str)] = &[
    ("membrane", include_str!("../studies/membrane.toml")),
    ("membrane-wave", include_str!("../studies/membrane-wave.toml")),
    ("energy", include_str!("../studies/energy.toml")),
    ("dam-break", include_str!("../studies/dam-break.toml")),
    ("hydrostatic", include_str!("../studies/hydrostatic.toml")),
    ("droplet", include_str!("../studies/droplet.toml")),
    ("pump", include_str!("../studies/pump.toml")),
];

/// A study argument: a file if one exists there, else a built-in name. Returns (a name for
/// messages and files, the directory its base scene path is relative to, the text).
pub fn resolve(arg: &str) -> Result<(String, PathBuf, String), Error> {
    let path = Path::new(arg);
    if path.exists() {
        let text = std::fs::read_to_string(path).map_err(|e| Error::bad_input(format!("{arg}: cannot read: {e}")))?;
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        return Ok((arg.to_string(), dir, text));
    }
    if let Some((_, text)) = BUILT_IN.iter().find(|(n, _)| *n == arg) {
        return Ok((format!("{arg} (built-in)"), PathBuf::new(), text.to_string()));
    }
    let names: Vec<&str> = BUILT_IN.iter().map(|(n, _)| *n).collect();
    Err(Error::bad_input(format!(
        "{arg}: no such file, and no built-in study of that name (built-in: {})",
        names.join(", ")
    )))
}

/// The name and title of every built-in study.
pub fn list() -> Result<Vec<(&'static str, String)>, Error> {
    BUILT_IN
        .iter()
        .map(|(name, text)| Ok((*name, spec::parse(name, text)?.title)))
        .collect()
}

/// A study parsed and its points resolved against its base scene.
pub struct Resolved {
    pub source: String,
    pub text: String,
    pub study: spec::Study,
    pub points: Vec<grid::Point>,
}

/// Parse the study `arg` and resolve every point (nothing runs).
pub fn load(arg: &str) -> Result<Resolved, Error> {
    let (source, dir, text) = resolve(arg)?;
    let study = spec::parse(&source, &text)?;
    let relative = dir.join(&study.scene);
    let scene_arg = if relative.exists() { relative.display().to_string() } else { study.scene.clone() };
    let base = crate::scenes::resolve(&scene_arg).map_err(|e| Error::bad_input(format!("{source}: `scene`: {}", e.message())))?;
    let points = grid::points(&source, &study, &base)?;
    Ok(Resolved { source, text, study, points })
}

/// How a study went.
#[derive(Debug, Clone, Default)]
pub struct Outcome {
    pub points: usize,
    pub run: usize,
    pub reused: usize,
    pub failed: usize,
    pub csv: PathBuf,
    pub png: PathBuf,
    /// The Pareto front of the first metric: (error, wall s, the point's keys), fastest first.
    pub front: Vec<(f64, f64, String)>,
}

/// Options of a study run.
pub struct Options {
    pub out: PathBuf,
    pub jobs: usize,
    pub keep_logs: bool,
    /// The `cosim` the points run with.
    pub exe: PathBuf,
}

/// Run the study `r` into `options.out` (a plan in `out/points`, run here), reusing the
/// points already done; `line` hears one line per point as it finishes.
pub fn run_study(r: &Resolved, options: &Options, line: &mut dyn FnMut(&str)) -> Result<Outcome, Error> {
    let dir = options.out.join("points");
    let jobs = plan::write(&dir, &r.text, &r.study, &r.points, &options.exe)?;
    let todo: Vec<usize> = (0..jobs.len()).filter(|&i| run::cached(&jobs[i]).is_none()).collect();
    let reused = jobs.len() - todo.len();
    line(&format!("{}: {} points, {reused} done already, {} to run, {} at a time", r.source, jobs.len(), todo.len(), options.jobs));
    let mut progress = crate::progress::Progress::counting(&format!("study {}", r.source), todo.len() as u64, "points", false);
    let next = AtomicUsize::new(0);
    let (tx, rx) = std::sync::mpsc::channel();
    let mut first_error = None;
    std::thread::scope(|s| {
        for _ in 0..options.jobs.max(1) {
            let tx = tx.clone();
            let (next, todo, jobs) = (&next, &todo, &jobs);
            s.spawn(move || loop {
                let k = next.fetch_add(1, Ordering::SeqCst);
                if k >= todo.len() || crate::stop::requested().is_some() {
                    break;
                }
                let i = todo[k];
                let _ = tx.send((i, run::run_point(&options.exe, &jobs[i], options.keep_logs)));
            });
        }
        drop(tx);
        for (done, (i, result)) in rx.iter().enumerate() {
            progress.update(done as u64 + 1, || format!("point {}", r.points[i].id));
            match result {
                Ok(res) => line(&point_line(&r.points[i], &res)),
                Err(e) => {
                    first_error.get_or_insert(e);
                }
            }
        }
    });
    progress.finish();
    if let Some(e) = first_error {
        return Err(e);
    }
    let mut outcome = collect(&dir, &options.out, &stem(&r.source))?;
    outcome.reused = reused;
    outcome.run = todo.len();
    Ok(outcome)
}

/// One line on a finished point.
fn point_line(p: &grid::Point, r: &run::PointResult) -> String {
    let keys: Vec<String> = p.keys.iter().map(|(k, v)| format!("{k}={v}")).collect();
    let values: Vec<String> = r.values.iter().map(|(k, v)| format!("{k} {v:.6e}")).collect();
    format!(
        "{} [{}]: {}, wall {:.2} s, CPU {:.2} s, {} steps; {}",
        p.id,
        keys.join(" "),
        r.status,
        r.wall_seconds,
        r.cpu_seconds,
        r.steps,
        values.join(", ")
    )
}

/// A file name for the study's CSV and PNG.
fn stem(source: &str) -> String {
    let name = source.trim_end_matches(" (built-in)");
    crate::scenes::stem(name)
}

/// Read the plan in `dir` and write `<out>/<name>.csv`, `.png` and `.md` (the table in
/// Markdown) from the results there.
/// Points without a result yet are left out of both and counted as not done (an error:
/// the collection is incomplete).
pub fn collect(dir: &Path, out: &Path, name: &str) -> Result<Outcome, Error> {
    let c = plan::read(dir)?;
    let missing: Vec<&str> = c.points.iter().zip(&c.results).filter(|(_, r)| r.is_none()).map(|(p, _)| p.id.as_str()).collect();
    if !missing.is_empty() {
        return Err(Error::node_failed(format!(
            "{}: {} of {} points have no result.toml yet: {}",
            dir.display(),
            missing.len(),
            c.points.len(),
            missing.join(", ")
        )));
    }
    let results: Vec<run::PointResult> = c.results.into_iter().flatten().collect();
    let keys = varied(&c.points);
    let rows = table::rows(&c.study, &keys, &c.points, &results);
    std::fs::create_dir_all(out).map_err(|e| Error::io(format!("{}: {e}", out.display())))?;
    let csv = out.join(format!("{name}.csv"));
    csv::write(&csv, &c.study, &keys, &rows)?;
    let png = out.join(format!("{name}.png"));
    plot::draw(&png, &c.study.title, &c.study.metrics, &rows)?;
    let on_front = table::pareto(&rows, 0);
    let md = out.join(format!("{name}.md"));
    std::fs::write(&md, csv::markdown(&c.study, &keys, &rows, &on_front))
        .map_err(|e| Error::io(format!("{}: {e}", md.display())))?;
    let front = on_front
        .into_iter()
        .map(|i| {
            let r = &rows[i];
            let keys: Vec<String> = r.keys.iter().map(|(k, v)| format!("{k}={v}")).collect();
            (r.errors[0].map_or(f64::NAN, |e| e.1), r.result.wall_seconds, keys.join(" "))
        })
        .collect();
    Ok(Outcome {
        points: rows.len(),
        failed: rows.iter().filter(|r| !r.result.ok()).count(),
        csv,
        png,
        front,
        ..Outcome::default()
    })
}

/// The varied keys in the points' order of first appearance.
fn varied(points: &[grid::Point]) -> Vec<String> {
    let mut keys: Vec<String> = Vec::new();
    for p in points {
        for (k, _) in &p.keys {
            if !keys.contains(k) {
                keys.push(k.clone());
            }
        }
    }
    keys
}
