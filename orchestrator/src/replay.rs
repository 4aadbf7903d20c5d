//! Replay: one side of a logged coupled run driven again, step by step, with the inputs its
//! log recorded, and its outputs compared with the recorded ones.
//!
//! A coupled run logs, every step, the loads the membrane got (`/fluid/loads`), the membrane's
//! state (`/membrane/state`, whose eta and eta_t are the boundary the fluid got at the step's
//! last pass) and the loads the fluid returned from it (`/fluid/returned`), and the scene as
//! run. With implicit coupling these are the converged pass's: a side that is given them
//! repeats what it did at that pass. The membrane is replayed with the logged loads and
//! compared on eta, eta_t, volume and lambda; the fluid with the logged boundary, on f_p and
//! f_v. The same solver gives the same bits; another solver (`--set membrane.solver=...`)
//! measures how far it is from the logged one.

use crate::launcher::{Backend, Launcher};
use crate::log::McapLog;
use crate::logread::{LoadsMsg, LogFile, MembraneStateMsg};
use crate::progress::Progress;
use crate::report::Stats;
use crate::run::{interface_nodes, Clock};
use crate::sides::{log_loads, FluidSide, MembraneSide};
use crate::{Error, Scene};
use schemas::topics::{self, MembraneState};
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The side of a coupled run to replay.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The membrane, with the logged loads.
    Membrane,
    /// The fluid, with the logged membrane boundary.
    Fluid,
}

impl Role {
    pub fn name(self) -> &'static str {
        match self {
            Role::Membrane => "membrane",
            Role::Fluid => "fluid",
        }
    }
}

impl std::str::FromStr for Role {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "membrane" => Ok(Role::Membrane),
            "fluid" => Ok(Role::Fluid),
            other => Err(format!("no role `{other}` (roles: membrane, fluid)")),
        }
    }
}

/// How to replay.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayOptions {
    pub role: Role,
    /// Overrides of the logged scene (`section.key=value`), e.g. another solver.
    pub overrides: Vec<String>,
    /// A log of the replay (its inputs and the replayed side's states), if wanted.
    pub out: Option<PathBuf>,
    /// No progress on stderr.
    pub quiet: bool,
    pub backend: Backend,
    /// As [`crate::RunOptions::node_program`].
    pub node_program: Option<PathBuf>,
}

impl ReplayOptions {
    /// Replay `role` as the logged scene has it, without a log, each solver in its own process.
    pub fn new(role: Role) -> Self {
        Self {
            role,
            overrides: Vec::new(),
            out: None,
            quiet: false,
            backend: Backend::Processes,
            node_program: None,
        }
    }
}

/// How far one quantity of the replay is from the log, over every compared step (and node).
#[derive(Debug, Clone, PartialEq)]
pub struct Deviation {
    pub quantity: &'static str,
    /// The largest |replayed - logged|.
    pub max: f64,
    /// The root mean square of replayed - logged.
    pub rms: f64,
    /// The first step at which a value's bits differ from the log's.
    pub first_step: Option<u64>,
    sum_sq: f64,
    count: u64,
}

impl Deviation {
    fn new(quantity: &'static str) -> Self {
        Self {
            quantity,
            max: 0.0,
            rms: 0.0,
            first_step: None,
            sum_sq: 0.0,
            count: 0,
        }
    }

    fn add(&mut self, step: u64, replayed: &[f64], logged: &[f64]) {
        for (a, b) in replayed.iter().zip(logged) {
            let d = a - b;
            self.max = self.max.max(d.abs());
            self.sum_sq += d * d;
            self.count += 1;
            if a.to_bits() != b.to_bits() && self.first_step.is_none() {
                self.first_step = Some(step);
            }
        }
        self.rms = (self.sum_sq / self.count.max(1) as f64).sqrt();
    }
}

/// What a replay found.
#[derive(Debug, Clone, PartialEq)]
pub struct Replay {
    pub log: PathBuf,
    pub role: Role,
    /// The solver replayed, and the one the log ran.
    pub solver: String,
    pub logged_solver: String,
    /// Steps replayed (the start, step 0, is compared too).
    pub steps: u64,
    pub deviations: Vec<Deviation>,
}

impl Replay {
    /// Whether every compared value has the log's bits.
    pub fn identical(&self) -> bool {
        self.first_difference().is_none()
    }

    /// The first step at which any quantity differs.
    pub fn first_difference(&self) -> Option<u64> {
        self.deviations.iter().filter_map(|d| d.first_step).min()
    }
}

impl fmt::Display for Replay {
    /// The table `cosim replay` prints.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let given = match self.role {
            Role::Membrane => "the logged loads",
            Role::Fluid => "the logged membrane boundary",
        };
        writeln!(
            f,
            "{}: the {} replayed ({}; the log's: {}), {} steps with {given}",
            self.log.display(),
            self.role.name(),
            self.solver,
            self.logged_solver,
            self.steps
        )?;
        writeln!(
            f,
            "{:<9} {:>18} {:>14} {:>21}",
            "quantity", "max |replay - log|", "RMS", "first differing step"
        )?;
        let number = |x: f64| if x == 0.0 { "0".to_string() } else { format!("{x:.6e}") };
        for d in &self.deviations {
            let first = d.first_step.map_or("-".to_string(), |s| s.to_string());
            writeln!(
                f,
                "{:<9} {:>18} {:>14} {first:>21}",
                d.quantity,
                number(d.max),
                number(d.rms)
            )?;
        }
        match self.first_difference() {
            None => write!(f, "identical to the log, bit for bit"),
            Some(s) => write!(f, "differs from the log from step {s}"),
        }
    }
}

/// Replay `options.role` of the coupled run logged in `log`.
pub fn replay(log: &Path, options: &ReplayOptions) -> Result<Replay, Error> {
    if let Some(out) = &options.out {
        crate::log::refuse_overwriting(log, out, "--out")?;
    }
    let file = LogFile::open(log)?;
    let text = file.scene_text()?;
    let source = format!("{} (its scene)", file.name);
    let logged = crate::parse_scene(&source, &text, &[] as &[&str])?;
    let scene = crate::parse_scene(&source, &text, &options.overrides)?;
    let recorded = Recorded::read(&file, options.role, &logged)?;
    let launcher = Launcher::new(&scene, options.backend, options.node_program.as_deref())?;
    let out = match &options.out {
        Some(p) => McapLog::create(p, &scene.to_toml(), &scene.title)?,
        None => McapLog::discard(),
    };
    let mut replay = Replay {
        log: log.to_path_buf(),
        role: options.role,
        solver: String::new(),
        logged_solver: match options.role {
            Role::Membrane => logged.membrane.solver.to_string(),
            Role::Fluid => logged.fluid.solver.to_string(),
        },
        steps: recorded.steps,
        deviations: Vec::new(),
    };
    let label = format!("replay of the {} in {}", options.role.name(), file.name);
    let mut session = Session {
        scene: &scene,
        launcher: &launcher,
        rec: &recorded,
        out,
        progress: Progress::new(&label, recorded.steps, options.quiet),
    };
    let result = match options.role {
        Role::Membrane => session.membrane(&mut replay),
        Role::Fluid => session.fluid(&mut replay),
    };
    session.progress.finish();
    let closed = session.out.finish();
    if result.is_err() {
        launcher.reclaim();
    }
    let with_log = |e: Error| match &options.out {
        Some(p) => e.with_log(p),
        None => e,
    };
    result.map_err(with_log)?;
    closed.map_err(with_log)?;
    Ok(replay)
}

/// What a coupled log recorded of each step, by step.
struct Recorded {
    /// The log, for messages.
    name: String,
    /// Steps 1..=steps have their inputs, and 0..=steps their outputs.
    steps: u64,
    states: BTreeMap<u64, MembraneStateMsg>,
    /// The membrane's loads (membrane role), or the fluid's (fluid role).
    loads: BTreeMap<u64, LoadsMsg>,
}

impl Recorded {
    fn read(file: &LogFile, role: Role, logged: &Scene) -> Result<Self, Error> {
        let missing = |what: String| Error::bad_input(format!("{}: {what}", file.name));
        let (has, loads_topic) = match role {
            Role::Membrane => (logged.has_membrane(), topics::FLUID_LOADS),
            Role::Fluid => (logged.has_fluid() || logged.hydrostatic(), topics::FLUID_RETURNED),
        };
        if !has {
            return Err(missing(format!("its scene has no {} to replay", role.name())));
        }
        let states = by_step(file.decode::<MembraneStateMsg>(topics::MEMBRANE_STATE)?, |s| s.step);
        let loads = by_step(file.decode::<LoadsMsg>(loads_topic)?, |l| l.step);
        for (topic, empty) in [
            (topics::MEMBRANE_STATE, states.is_empty()),
            (loads_topic, loads.is_empty()),
        ] {
            if empty && logged.coupled() {
                return Err(missing(format!(
                    "the log has no {topic} to replay the {} with (the cosim that wrote it did not log it)",
                    role.name()
                )));
            }
            if empty {
                return Err(missing(format!(
                    "no coupled data to replay: the log has no {topic} ({}); replay needs the log of a coupled run",
                    alone(logged)
                )));
            }
        }
        // Each step's inputs and outputs are the state and the loads: either way round.
        let steps = (1..)
            .take_while(|s| states.contains_key(s) && loads.contains_key(s))
            .count() as u64;
        let outputs_start = match role {
            Role::Membrane => states.contains_key(&0),
            Role::Fluid => loads.contains_key(&0),
        };
        if steps == 0 || !outputs_start || steps + 1 < states.len().min(loads.len()) as u64 {
            return Err(missing(format!(
                "the log's {} and {loads_topic} do not cover every step from the start ({} and {} records): \
                 replay needs every step's, which a run logs when its fluid is a node (at output.every steps \
                 otherwise)",
                topics::MEMBRANE_STATE,
                states.len(),
                loads.len()
            )));
        }
        Ok(Self {
            name: file.name.clone(),
            steps,
            states,
            loads,
        })
    }
}

/// What a scene without coupled data runs, for the message.
fn alone(scene: &Scene) -> &'static str {
    match (scene.has_membrane(), scene.has_fluid() || scene.hydrostatic()) {
        (true, false) => "its scene runs a membrane alone",
        (false, true) => "its scene runs a fluid alone",
        _ => "no coupled step was logged",
    }
}

fn by_step<M>(messages: Vec<M>, step: impl Fn(&M) -> u64) -> BTreeMap<u64, M> {
    messages.into_iter().map(|m| (step(&m), m)).collect()
}

/// The logged record of `step` in `map` (present: [`Recorded::read`] checked).
fn at<M>(map: &BTreeMap<u64, M>, step: u64) -> &M {
    &map[&step]
}

impl Recorded {
    /// The replayed side has as many values of `quantity` as the log (`logged`), or the
    /// overrides changed the interface.
    fn same_length(&self, quantity: &str, replayed: usize, logged: usize) -> Result<(), Error> {
        if replayed == logged {
            return Ok(());
        }
        Err(Error::bad_input(format!(
            "{}: the log's {quantity} has {logged} values per step, the replayed side {replayed}: the overrides \
             must keep the membrane's nodes (membrane.elements, membrane.boundary) as logged",
            self.name
        )))
    }
}

/// What a replay of either side works with.
struct Session<'a> {
    scene: &'a Scene,
    launcher: &'a Launcher,
    rec: &'a Recorded,
    out: McapLog,
    progress: Progress,
}

impl Session<'_> {
    /// The membrane given the logged loads, compared with the logged states.
    fn membrane(&mut self, replay: &mut Replay) -> Result<(), Error> {
        let (scene, rec, out) = (self.scene, self.rec, &mut self.out);
        let mut m = MembraneSide::start(scene, self.launcher.membrane(scene)?)?;
        replay.solver = m.p.solver().to_string();
        replay.deviations = ["eta", "eta_t", "volume", "lambda"].map(Deviation::new).to_vec();
        let mut stats = Stats::default();
        m.p.start()?;
        compare_membrane(rec, &m, 0, &mut replay.deviations)?;
        m.record(out, 0, 0.0, 0.0, &mut stats, true)?;
        for step in 1..=rec.steps {
            let c = Clock::new(scene, step);
            let l = at(&rec.loads, step);
            rec.same_length("f_p", m.n, l.f_p.len())?;
            let loads = [l.f_p.as_slice(), l.f_v.as_slice()].concat();
            let started = Instant::now();
            m.advance(c.cmd, 0, &loads, &mut stats)?;
            let wall = started.elapsed().as_secs_f64();
            compare_membrane(rec, &m, step, &mut replay.deviations)?;
            log_loads(out, topics::FLUID_LOADS, c.t1, step, &m.x, &loads)?;
            m.record(out, step, c.t1, wall, &mut stats, true)?;
            self.progress.update(step, || format!("t = {:.4}", c.t1));
        }
        m.p.finish(rec.steps, rec.steps as f64 * scene.time.dt)
    }

    /// The fluid given the logged membrane boundary, compared with the logged loads it returned.
    fn fluid(&mut self, replay: &mut Replay) -> Result<(), Error> {
        let (scene, rec, out) = (self.scene, self.rec, &mut self.out);
        let n = interface_nodes(scene);
        let mut f = FluidSide::start(self.launcher.fluid(scene, n)?, scene, n)?;
        replay.solver = f.p.solver().to_string();
        replay.deviations = ["f_p", "f_v"].map(Deviation::new).to_vec();
        let mut stats = Stats::default();
        let dt = scene.time.dt;
        let x = &at(&rec.states, 0).x;
        f.p.start()?;
        compare_loads(rec, &f, 0, &mut replay.deviations)?;
        f.record(out, 0, 0.0, dt, &mut stats, true)?;
        log_loads(out, topics::FLUID_RETURNED, 0.0, 0, x, f.loads())?;
        for step in 1..=rec.steps {
            let c = Clock::new(scene, step);
            let s = at(&rec.states, step);
            rec.same_length("eta", n, s.eta.len())?;
            let boundary = [s.eta.as_slice(), s.eta_t.as_slice()].concat();
            f.advance(c.cmd.with_flags(c.flags), 0, &boundary, &mut stats)?;
            compare_loads(rec, &f, step, &mut replay.deviations)?;
            out.write(topics::MEMBRANE_STATE, c.t1, &membrane_state(s))?;
            f.record(out, step, c.t1, dt, &mut stats, true)?;
            log_loads(out, topics::FLUID_RETURNED, c.t1, step, x, f.loads())?;
            self.progress.update(step, || format!("t = {:.4}", c.t1));
        }
        f.p.finish(rec.steps, rec.steps as f64 * dt)
    }
}

fn compare_membrane(rec: &Recorded, m: &MembraneSide, step: u64, d: &mut [Deviation]) -> Result<(), Error> {
    let (s, logged) = (m.view()?, at(&rec.states, step));
    rec.same_length("eta", s.eta.len(), logged.eta.len())?;
    d[0].add(step, s.eta, &logged.eta);
    d[1].add(step, s.eta_t, &logged.eta_t);
    d[2].add(step, &[s.scalars.volume], &[logged.volume]);
    d[3].add(step, &[s.scalars.lambda], &[logged.lambda]);
    Ok(())
}

fn compare_loads(rec: &Recorded, f: &FluidSide, step: u64, d: &mut [Deviation]) -> Result<(), Error> {
    let (s, logged) = (f.view()?, at(&rec.loads, step));
    rec.same_length("f_p", s.f_p.len(), logged.f_p.len())?;
    d[0].add(step, s.f_p, &logged.f_p);
    d[1].add(step, s.f_v, &logged.f_v);
    Ok(())
}

/// A logged membrane state as it goes back into a log.
fn membrane_state(s: &MembraneStateMsg) -> MembraneState {
    MembraneState {
        t: s.t,
        step: s.step,
        x: s.x.clone(),
        eta: s.eta.clone(),
        eta_t: s.eta_t.clone(),
        volume: s.volume,
        lambda: s.lambda,
        iterations: s.iterations,
        residual: s.residual,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_deviation_is_its_largest_and_rms_difference_and_the_first_step_whose_bits_differ() {
        let mut d = Deviation::new("eta");
        d.add(0, &[1.0, 2.0], &[1.0, 2.0]);
        d.add(1, &[0.0], &[-0.0]);
        d.add(2, &[1.0, 5.0], &[1.0, 2.0]);
        assert_eq!(d.first_step, Some(1), "0.0 and -0.0 differ in their bits");
        assert_eq!(d.max, 3.0);
        assert!((d.rms - (9.0f64 / 5.0).sqrt()).abs() < 1e-15);
        let r = Replay {
            log: "run.mcap".into(),
            role: Role::Membrane,
            solver: "dmf-newmark".into(),
            logged_solver: "dmf-exact".into(),
            steps: 2,
            deviations: vec![d, Deviation::new("lambda")],
        };
        assert!(!r.identical());
        let table = r.to_string();
        assert!(table.contains("dmf-newmark; the log's: dmf-exact"), "{table}");
        assert!(table.ends_with("differs from the log from step 1"), "{table}");
    }
}
