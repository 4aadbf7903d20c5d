//! `--plan DIR`: one self-contained job directory per point (the resolved scene, the metrics,
//! a `run.sh` and its `command` line, which write the point's `result.toml`), listed in
//! `jobs.txt` for a scheduler; `--collect DIR` reads them back. A study run on this machine
//! is the same plan, run here.

use super::grid::Point;
use super::run::{self, PointResult};
use super::spec::{self, Study};
use crate::Error;
use std::path::{Path, PathBuf};

/// The files of a plan: the study as given, and the job directories in point order.
pub const STUDY_FILE: &str = "study.toml";
pub const JOBS_FILE: &str = "jobs.txt";
/// A job's varied keys (for the CSV).
pub const POINT_FILE: &str = "point.toml";

#[derive(serde::Serialize, serde::Deserialize)]
struct PointKeys {
    keys: Vec<(String, String)>,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |e| Error::io(format!("{}: {e}", path.display()))
}

/// Write the plan of `points` into `dir`; `exe` is the `cosim` the jobs run (`$COSIM`
/// overrides it on the machine that runs them). Returns the job directories, in order.
pub fn write(dir: &Path, study_text: &str, study: &Study, points: &[Point], exe: &Path) -> Result<Vec<PathBuf>, Error> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    std::fs::write(dir.join(STUDY_FILE), study_text).map_err(io(dir))?;
    let mut jobs = Vec::new();
    for p in points {
        let job = dir.join(&p.id);
        run::prepare(&job, &p.scene_toml, &study.metrics)?;
        let keys = toml::to_string(&PointKeys { keys: p.keys.clone() }).map_err(|e| Error::io(e.to_string()))?;
        std::fs::write(job.join(POINT_FILE), keys).map_err(io(&job))?;
        let command = format!("\"${{COSIM:-{}}}\" study --run-point \"$(dirname \"$0\")\"", exe.display());
        let script = format!(
            "#!/bin/sh\n# One point of a cosim study: runs its scene, writes result.toml here.\n# COSIM=/path/to/cosim picks the executable on the machine that runs it.\nexec {command}\n"
        );
        std::fs::write(job.join("run.sh"), script).map_err(io(&job))?;
        std::fs::write(job.join("command"), format!("sh {}/run.sh\n", job.display())).map_err(io(&job))?;
        jobs.push(job);
    }
    let list: String = jobs.iter().map(|j| format!("{}\n", j.display())).collect();
    std::fs::write(dir.join(JOBS_FILE), list).map_err(io(dir))?;
    Ok(jobs)
}

/// A plan read back: the study, and per job its point (keys, id) and result if it has one.
pub struct Collected {
    pub study: Study,
    pub points: Vec<Point>,
    pub results: Vec<Option<PointResult>>,
}

/// Read the plan in `dir` and whatever results its jobs wrote.
pub fn read(dir: &Path) -> Result<Collected, Error> {
    let study_path = dir.join(STUDY_FILE);
    let text = std::fs::read_to_string(&study_path)
        .map_err(|e| Error::bad_input(format!("{}: cannot read: {e} (not a directory `cosim study --plan` wrote?)", study_path.display())))?;
    let study = spec::parse(&study_path.display().to_string(), &text)?;
    let jobs_path = dir.join(JOBS_FILE);
    let jobs = std::fs::read_to_string(&jobs_path)
        .map_err(|e| Error::bad_input(format!("{}: cannot read: {e}", jobs_path.display())))?;
    let (mut points, mut results) = (Vec::new(), Vec::new());
    for line in jobs.lines().filter(|l| !l.trim().is_empty()) {
        // A plan moved to another place: its jobs are found beside jobs.txt.
        let name = Path::new(line).file_name().map(PathBuf::from).unwrap_or_default();
        let job = dir.join(name);
        let keys_path = job.join(POINT_FILE);
        let keys: PointKeys = std::fs::read_to_string(&keys_path)
            .ok()
            .and_then(|t| toml::from_str(&t).ok())
            .ok_or_else(|| Error::bad_input(format!("{}: missing or unreadable", keys_path.display())))?;
        let scene_toml = std::fs::read_to_string(job.join(run::SCENE_FILE)).unwrap_or_default();
        points.push(Point {
            keys: keys.keys,
            scene_toml,
            id: job.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
        });
        results.push(run::cached(&job));
    }
    Ok(Collected { study, points, results })
}
