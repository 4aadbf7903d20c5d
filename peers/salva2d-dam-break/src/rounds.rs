//! The alternation: per resolution, round after round, salva2d then ours, each a child
//! process with the same number of rayon threads.

use crate::child::{self, Timed};
use crate::ours::{self, OursRun};
use crate::salva::SalvaRun;
use crate::scene::{measure, Case, FrontMeasure};
use crate::Error;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The two codes, in the order they alternate.
pub const CODES: [&str; 2] = ["salva2d", "mps"];

/// One code's run: its cost and what it computed.
#[derive(Debug, Clone)]
pub struct Run {
    pub cpu_seconds: f64,
    pub wall_seconds: f64,
    /// Sub-steps, if known (ours logs them with `output.every = 1`).
    pub substeps: Option<u64>,
    pub fluid: usize,
    pub boundary: usize,
    pub history: Vec<(f64, f64)>,
    pub front: FrontMeasure,
}

/// What the benchmark was asked to do.
#[derive(Debug, Clone)]
pub struct Plan {
    pub cosim: PathBuf,
    pub resolutions: Vec<usize>,
    pub rounds: usize,
    pub threads: usize,
    pub overrides: Vec<String>,
    /// salva2d's DFSPH `max_density_error`.
    pub salva_density_error: f64,
}

/// Every run of one resolution: `runs[c]` the rounds of code `CODES[c]`.
#[derive(Debug, Clone)]
pub struct Resolution {
    pub case: Case,
    pub runs: [Vec<Run>; 2],
}

fn salva_run(plan: &Plan, case: &Case) -> Result<Run, Error> {
    let me = std::env::current_exe().map_err(|e| Error::RunFailed(format!("cannot locate this binary: {e}")))?;
    let mut c = Command::new(me);
    c.arg("salva").arg("--resolution").arg(case.resolution.to_string());
    for o in &plan.overrides {
        c.arg("--set").arg(o);
    }
    c.arg("--density-error").arg(plan.salva_density_error.to_string());
    let what = format!("salva2d at a/{}", case.resolution);
    let Timed {
        output,
        cpu_seconds,
        wall_seconds,
    } = child::run(c, plan.threads, &what)?;
    let r = SalvaRun::from_text(&String::from_utf8_lossy(&output.stdout))?;
    Ok(Run {
        cpu_seconds,
        wall_seconds,
        substeps: Some(r.substeps),
        fluid: r.fluid,
        boundary: r.boundary,
        front: measure(&r.history, &what)?,
        history: r.history,
    })
}

fn ours_run(plan: &Plan, case: &Case, log: &Path) -> Result<Run, Error> {
    let what = format!("mps (cosim run) at a/{}", case.resolution);
    let t = child::run(ours::command(&plan.cosim, case, log), plan.threads, &what)?;
    let r: OursRun = ours::read_log(log, case)?;
    std::fs::remove_file(log).ok();
    Ok(Run {
        cpu_seconds: t.cpu_seconds,
        wall_seconds: t.wall_seconds,
        substeps: r.substeps,
        fluid: r.fluid,
        boundary: r.boundary,
        front: measure(&r.history, &what)?,
        history: r.history,
    })
}

/// Run the plan; `each` hears every finished run (code index, round, resolution).
pub fn run_all(plan: &Plan, mut each: impl FnMut(usize, usize, &Case, &Run)) -> Result<Vec<Resolution>, Error> {
    let cases: Vec<Case> = plan
        .resolutions
        .iter()
        .map(|&r| Case::load(r, &plan.overrides))
        .collect::<Result<_, _>>()?;
    let dir = std::env::temp_dir();
    let mut out = Vec::new();
    for case in cases {
        let log = dir.join(format!("salva2d-dam-break-{}-a{}.mcap", std::process::id(), case.resolution));
        let mut runs: [Vec<Run>; 2] = [Vec::new(), Vec::new()];
        for round in 1..=plan.rounds {
            let s = salva_run(plan, &case)?;
            each(0, round, &case, &s);
            runs[0].push(s);
            let o = ours_run(plan, &case, &log);
            if o.is_err() {
                std::fs::remove_file(&log).ok();
            }
            let o = o?;
            each(1, round, &case, &o);
            runs[1].push(o);
        }
        out.push(Resolution { case, runs });
    }
    Ok(out)
}
