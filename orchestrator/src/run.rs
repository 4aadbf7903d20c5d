//! One run of a scene: start the participants, drive the clock, log, shut down.
//!
//! The orchestrator owns time: step n+1 goes from t_n = n dt to t_{n+1}, and every
//! participant is told which step it is producing, so one that falls out of step is caught.
//! With only a membrane in the scene, its fluid loads are zero. A membrane and a fluid (the
//! MPS fluid, or the hydrostatic liquid) are coupled by the scene's scheme; the membrane's
//! first step gets the loads of the fluid's start state.

use crate::coupling::divergence::Divergence;
use crate::coupling::scheme::{Coupler, Participants, StepRecord};
use crate::launcher::{Backend, Launcher};
use crate::log::McapLog;
use crate::progress::Progress;
use crate::energy::StepBalance;
use crate::report::{Stats, Summary};
use crate::sides::{log_loads, FluidSide, MembraneSide};
use crate::Error;
use schemas::scene::{CouplingScheme, Scene};
use schemas::topics::{self, CouplingStep, RunSummary};
use schemas::wire::{Command, CommandKind, FLAG_SNAPSHOT};
use std::path::{Path, PathBuf};
use std::time::Instant;

mod resume;
pub use resume::{checkpoint_path, default_resume_out, resume};

/// How to run a scene: where its log goes, what is shown, where the solvers run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOptions {
    /// The MCAP log.
    pub out: PathBuf,
    /// No progress on stderr.
    pub quiet: bool,
    /// What the progress lines call the run (default: the scene's title).
    pub label: Option<String>,
    pub backend: Backend,
    /// The program of the built-in nodes with [`Backend::Processes`], run as `PROGRAM node
    /// ROLE ...` (default: this executable, which is right for the `cosim` binary; another
    /// program that links the library names the `cosim` binary here).
    pub node_program: Option<PathBuf>,
    /// Serve the run live on this address too ([`crate::live`]); none: no socket is opened.
    pub live: Option<std::net::SocketAddr>,
    /// With `live`: at most this many simulated seconds per wall second.
    pub realtime: Option<f64>,
}

impl RunOptions {
    /// Log to `out`, with progress, each solver in its own process.
    pub fn new(out: impl Into<PathBuf>) -> Self {
        Self {
            out: out.into(),
            quiet: false,
            label: None,
            backend: Backend::Processes,
            node_program: None,
            live: None,
            realtime: None,
        }
    }

    /// No progress on stderr.
    pub fn quiet(mut self) -> Self {
        self.quiet = true;
        self
    }

    /// Run the built-in solvers in this process ([`Backend::InProcess`]).
    pub fn in_process(mut self) -> Self {
        self.backend = Backend::InProcess;
        self
    }
}

/// Run `scene` as `options` say; the summary, or what stopped it (with the log up to there,
/// if it got as far as making one).
pub fn run(scene: &Scene, options: &RunOptions) -> Result<Summary, Error> {
    let launcher = Launcher::new(scene, options.backend, options.node_program.as_deref())?;
    let mut log = McapLog::create(&options.out, &scene.to_toml(), &scene.title)?;
    let label = options.label.as_deref().unwrap_or(&scene.title);
    if let Some(addr) = options.live {
        let live = crate::live::Live::start(addr, label)?;
        // Said even when quiet: it is how a viewer finds the run.
        eprintln!("cosim: {label}: live on ws://{}", live.addr());
        log.serve_live(live);
    }
    let result = Run::launch(scene, &launcher)
        .and_then(|mut r| r.take_start(&mut log).map(|()| r))
        .and_then(|r| r.drive(1, label, options, &mut log));
    close(log, &launcher, result, &options.out)
}

/// Close the log on every path, so whatever was written stays readable; after a failure,
/// reclaim what dead nodes left.
pub(crate) fn close(log: McapLog, launcher: &Launcher, result: Result<Summary, Error>, out: &Path) -> Result<Summary, Error> {
    let closed = log.finish();
    if result.is_err() {
        launcher.reclaim();
    }
    let summary = result.map_err(|e| e.with_log(out))?;
    closed.map_err(|e| e.with_log(out))?;
    Ok(summary)
}

/// Where a run's log goes when `--out` is not given.
pub fn default_out(scene_arg: &str) -> PathBuf {
    Path::new(&format!("{}.mcap", crate::scenes::stem(scene_arg))).to_path_buf()
}

/// Membrane nodes the fluid is coupled to: all of them with a membrane, none without.
pub(crate) fn interface_nodes(scene: &Scene) -> usize {
    if scene.has_membrane() {
        scene.membrane_x().len()
    } else {
        0
    }
}

/// Step `step` of a run: its command (from t0 = (step - 1) dt), its end time, and what of it
/// is logged.
pub(crate) struct Clock {
    pub step: u64,
    pub t1: f64,
    pub cmd: Command,
    /// The fluid's command flags: a particle snapshot or not.
    pub flags: u32,
    /// An `output.every` step (or the last).
    pub log_now: bool,
}

impl Clock {
    pub fn new(scene: &Scene, step: u64) -> Self {
        let (dt, steps) = (scene.time.dt, scene.steps());
        let snapshot = step.is_multiple_of(scene.output.particles_every()) || step == steps;
        Self {
            step,
            t1: step as f64 * dt,
            cmd: Command::new(CommandKind::Advance, step, (step - 1) as f64 * dt, dt),
            flags: if snapshot { FLAG_SNAPSHOT } else { 0 },
            log_now: step.is_multiple_of(scene.output.every) || step == steps,
        }
    }
}

/// A run under way.
pub(crate) struct Run<'a> {
    scene: &'a Scene,
    membrane: Option<MembraneSide>,
    fluid: Option<FluidSide>,
    coupler: Coupler,
    divergence: Divergence,
    stats: Stats,
    /// The membrane's loads without a fluid.
    no_loads: Vec<f64>,
    /// `explicit`, `implicit/iqnils`: for the coupling records.
    scheme: String,
}

impl<'a> Run<'a> {
    /// Start the participants (each says hello).
    pub(crate) fn launch(scene: &'a Scene, launcher: &Launcher) -> Result<Self, Error> {
        let membrane = match scene.has_membrane() {
            true => Some(MembraneSide::start(scene, launcher.membrane(scene)?)?),
            false => None,
        };
        let n = interface_nodes(scene);
        let fluid = match scene.has_fluid() || scene.hydrostatic() {
            true => Some(FluidSide::start(launcher.fluid(scene, n)?, scene, n)?),
            false => None,
        };
        let scheme = match scene.coupling.scheme {
            CouplingScheme::Explicit => "explicit".to_string(),
            CouplingScheme::Implicit => format!("implicit/{:?}", scene.coupling.acceleration).to_lowercase(),
        };
        Ok(Run {
            scene,
            membrane,
            fluid,
            coupler: Coupler::new(&scene.coupling, n),
            divergence: Divergence::new(scene.coupling.divergence_steps),
            stats: Stats::default(),
            no_loads: vec![0.0; 2 * n],
            scheme,
        })
    }

    /// Take the participants' start states and log them (step 0).
    pub(crate) fn take_start(&mut self, log: &mut McapLog) -> Result<(), Error> {
        let dt = self.scene.time.dt;
        if let Some(m) = self.membrane.as_mut() {
            m.p.start()?;
            m.record(log, 0, 0.0, 0.0, &mut self.stats, true)?;
        }
        if let Some(f) = self.fluid.as_mut() {
            f.p.start()?;
            f.record(log, 0, 0.0, dt, &mut self.stats, true)?;
        }
        if let (Some(m), Some(f)) = (&self.membrane, &self.fluid) {
            self.coupler.start_from(f.loads());
            log_loads(log, topics::FLUID_RETURNED, 0.0, 0, &m.x, f.loads())?;
        }
        Ok(())
    }

    /// Every step from `first`, then the participants' finish and the summary.
    pub(crate) fn drive(mut self, first: u64, label: &str, options: &RunOptions, log: &mut McapLog) -> Result<Summary, Error> {
        let (steps, dt) = (self.scene.steps(), self.scene.time.dt);
        let mut progress = Progress::new(label, steps, options.quiet);
        let started = Instant::now();
        let mut done = first - 1;
        let mut pace = options.realtime.map(crate::live::Pace::new);
        for step in first..=steps {
            if let Some(p) = pace.as_mut() {
                p.wait(done as f64 * dt);
            }
            let clock = Clock::new(self.scene, step);
            if let Err(e) = self.step(&clock, log) {
                if log.failed() {
                    // The nodes are well and took the step (its logging failed): let them
                    // end as at the end of a run.
                    let _ = self.finish_nodes(step);
                }
                return Err(e);
            }
            if self.scene.output.checkpoint_every.is_some_and(|n| step.is_multiple_of(n)) {
                self.write_checkpoint(step, &options.out)?;
            }
            progress.update(step, || format!("t = {:.4} of {:.4}", clock.t1, steps as f64 * dt));
            done = step;
            if crate::stop::requested().is_some() {
                break;
            }
        }
        progress.finish();
        // Read once: the summary and the error say the same.
        let stopped_by = crate::stop::requested();
        let summary = self.finish(done, started, stopped_by, log)?;
        match stopped_by {
            Some(signal) => Err(Error::Interrupted {
                signal,
                failure: crate::error::Failure {
                    message: format!(
                        "stopped by {} after step {done} of {steps}: the nodes finished and the log has its summary",
                        crate::stop::name(signal)
                    ),
                    log: None,
                },
            }),
            None => Ok(summary),
        }
    }

    fn step(&mut self, c: &Clock, log: &mut McapLog) -> Result<(), Error> {
        let step_start = Instant::now();
        let exchanged = self.stats.exchange_seconds.len();
        let record = self.advance(c)?;
        let wall = step_start.elapsed().as_secs_f64();
        if let Some(rec) = &record {
            let exchange: f64 = self.stats.exchange_seconds[exchanged..].iter().sum();
            self.record_coupling(log, c, rec, wall, exchange)?;
        }
        let every_step = self.scene.coupled();
        if let Some(m) = self.membrane.as_mut() {
            m.record(log, c.step, c.t1, wall, &mut self.stats, c.log_now || every_step)?;
        }
        if let Some(f) = self.fluid.as_mut() {
            f.record(log, c.step, c.t1, self.scene.time.dt, &mut self.stats, c.log_now)?;
        }
        self.stats.step_seconds.push(step_start.elapsed().as_secs_f64());
        Ok(())
    }

    /// Take the step: coupled (a record of it), or one participant alone.
    fn advance(&mut self, c: &Clock) -> Result<Option<StepRecord>, Error> {
        let stats = &mut self.stats;
        match (self.membrane.as_mut(), self.fluid.as_mut()) {
            (Some(m), Some(f)) => {
                let mut pair = Pair {
                    m,
                    f,
                    cmd: c.cmd,
                    flags: c.flags,
                    stats,
                };
                self.coupler.step(&mut pair).map(Some)
            }
            (Some(m), None) => m.advance(c.cmd, 0, &self.no_loads, stats).map(|()| None),
            (None, Some(f)) => f.advance(c.cmd.with_flags(c.flags), 0, &[], stats).map(|()| None),
            (None, None) => Ok(None),
        }
    }

    /// A coupled step's interface: logged every step when a fluid node takes part (so either
    /// side can be replayed, [`crate::replay`]), checked, and watched for instability.
    fn record_coupling(
        &mut self,
        log: &mut McapLog,
        c: &Clock,
        rec: &StepRecord,
        wall: f64,
        exchange: f64,
    ) -> Result<(), Error> {
        let (Some(m), Some(f)) = (&self.membrane, &self.fluid) else {
            return Ok(());
        };
        let (ms, fs) = (m.view()?.scalars, f.view()?.scalars);
        let energy = ms.energy + fs.kinetic_energy;
        let every_step = self.scene.coupled();
        if every_step {
            self.stats.record_coupling(rec);
            let balance = self.stats.energy.step(&ms, &fs);
            log.write(
                topics::COUPLING,
                c.t1,
                &self.coupling_step(c, rec, &balance, wall, exchange),
            )?;
        }
        if every_step || c.log_now {
            log_loads(log, topics::FLUID_LOADS, c.t1, c.step, &m.x, self.coupler.used_loads())?;
            log_loads(log, topics::FLUID_RETURNED, c.t1, c.step, &m.x, f.loads())?;
        }
        if every_step {
            self.watch(c.step, rec, energy)?;
        }
        Ok(())
    }

    fn coupling_step(&self, c: &Clock, rec: &StepRecord, balance: &StepBalance, wall: f64, exchange: f64) -> CouplingStep {
        let (held, flows) = (&balance.held, &balance.flows);
        CouplingStep {
            t: c.t1,
            step: c.step,
            scheme: self.scheme.clone(),
            iterations: rec.iterations,
            residuals: rec.residuals.clone(),
            relaxation: rec.relaxation.clone(),
            converged: rec.converged,
            energy: held.membrane + held.kinetic,
            membrane_energy: held.membrane,
            fluid_kinetic_energy: held.kinetic,
            fluid_potential_energy: held.potential,
            work_external: flows.work_external,
            work_fluid: flows.work_fluid,
            dissipated_membrane: flows.dissipated_membrane,
            dissipated_fluid: flows.dissipated_fluid,
            step_seconds: wall,
            exchange_seconds: exchange,
        }
    }

    /// The instability watch; for explicit coupling, its message says what to do.
    fn watch(&mut self, step: u64, rec: &StepRecord, energy: f64) -> Result<(), Error> {
        let residual = rec.residuals.last().copied().unwrap_or(0.0);
        self.divergence.observe(step, residual, energy).map_err(|e| {
            Error::unstable(match self.scene.coupling.scheme {
                CouplingScheme::Explicit => format!(
                    "{e}. Explicit coupling cannot carry a membrane this light on this much fluid (the added-mass \
                     instability, at any time step); set coupling.scheme = \"implicit\""
                ),
                CouplingScheme::Implicit => e,
            })
        })
    }

    /// Tell the participants the run is over after `steps`; the time it ended at.
    fn finish_nodes(&mut self, steps: u64) -> Result<f64, Error> {
        let t_end = steps as f64 * self.scene.time.dt;
        if let Some(m) = self.membrane.as_mut() {
            m.p.finish(steps, t_end)?;
        }
        if let Some(f) = self.fluid.as_mut() {
            f.p.finish(steps, t_end)?;
        }
        Ok(t_end)
    }

    /// Tell the participants the run is over, and sum it up in the summary and the log.
    fn finish(
        mut self,
        steps: u64,
        started: Instant,
        stopped_by: Option<i32>,
        log: &mut McapLog,
    ) -> Result<Summary, Error> {
        let t_end = self.finish_nodes(steps)?;
        let mut summary = self.stats.summary(steps, t_end, started.elapsed().as_secs_f64());
        summary.flux_periods = self.fluid.as_ref().map_or(Vec::new(), |f| f.flux_periods().to_vec());
        summary.droplet = self.membrane.as_ref().and_then(|m| m.droplet());
        let m = summary.membrane.as_ref();
        let record = RunSummary {
            steps,
            t_end,
            wall_seconds: summary.wall_seconds,
            max_volume_error: m.map_or(0.0, |m| m.max_volume_error),
            energy_start: m.map_or(0.0, |m| m.energy_start),
            energy_end: m.map_or(0.0, |m| m.energy_end),
            seconds_per_step: summary.seconds_per_step(),
            steps_planned: self.scene.steps(),
            interrupted: stopped_by.is_some(),
            stopped_by: stopped_by.map(crate::stop::name).unwrap_or_default(),
            work_external: self.stats.energy.total.work_external,
            work_fluid: self.stats.energy.total.work_fluid,
            dissipated_membrane: self.stats.energy.total.dissipated_membrane,
            dissipated_fluid: self.stats.energy.total.dissipated_fluid,
        };
        log.write(topics::SUMMARY, t_end, &record)?;
        Ok(summary)
    }
}

/// Err naming the first load of `loads` = [f_p, f_v] (at `n` nodes) that is not finite: the
/// fluid's loads are checked as they arrive, these are the coupling's own (relaxed,
/// quasi-Newton) values, checked before the membrane is given them.
fn check_finite(step: u64, iteration: u32, loads: &[f64], n: usize) -> Result<(), Error> {
    match loads.iter().position(|x| !x.is_finite()) {
        Some(i) => {
            let (q, node) = if i < n { ("f_p", i) } else { ("f_v", i - n) };
            Err(Error::unstable(format!(
                "step {step}: the coupling's load {q} (iteration {iteration}) is not finite at membrane node {node} \
                 (the value is {})",
                loads[i]
            )))
        }
        None => Ok(()),
    }
}

/// The two participants as the coupling scheme sees them.
struct Pair<'a> {
    m: &'a mut MembraneSide,
    f: &'a mut FluidSide,
    cmd: Command,
    flags: u32,
    stats: &'a mut Stats,
}

impl Participants for Pair<'_> {
    fn membrane(&mut self, iteration: u32, loads: &[f64], boundary: &mut [f64]) -> Result<(), Error> {
        check_finite(self.cmd.step, iteration, loads, self.m.n)?;
        self.m.advance(self.cmd, iteration, loads, self.stats)?;
        boundary.copy_from_slice(self.m.boundary());
        Ok(())
    }

    fn fluid(&mut self, iteration: u32, boundary: &[f64], loads: &mut [f64]) -> Result<(), Error> {
        self.f
            .advance(self.cmd.with_flags(self.flags), iteration, boundary, self.stats)?;
        loads.copy_from_slice(self.f.loads());
        Ok(())
    }
}
