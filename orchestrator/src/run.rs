//! One run of a scene: start the nodes, drive the clock, log, shut down.
//!
//! The orchestrator owns time: step n+1 goes from t_n = n dt to t_{n+1}, and every node is
//! told which step it is producing, so a node that falls out of step is caught. With only a
//! membrane in the scene, its fluid loads are zero.

use crate::coupling::divergence::Divergence;
use crate::coupling::scheme::{Coupler, Participants};
use crate::exchange::NodeLink;
use crate::launch::NodeProcess;
use crate::log::McapLog;
use crate::report::{Stats, Summary};
use crate::progress::Progress;
use crate::scratch::TempDir;
use crate::views;
use schemas::particle::Kind;
use schemas::scene::{CouplingScheme, Scene};
use schemas::services::{create_node, OrchestratorEnd, Svc};
use schemas::topics::{
    self, CouplingStep, Diagnostics, DropletState, FluidDiagnostics, FluidLoads, FluxPeriod, MembraneState, RunSummary,
};
use schemas::wire::{layout, Command, CommandKind, FLAG_SNAPSHOT};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A scene ready to run: where it came from, and where its log goes.
pub struct RunPlan {
    pub source: String,
    /// What the progress lines call the run.
    pub label: String,
    pub scene: Scene,
    pub out: PathBuf,
    /// No progress on stderr (and, from `cosim run`, no summary).
    pub quiet: bool,
}

/// A unique id per run: service names carry it, so concurrent runs never meet.
fn run_id() -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    format!("{}-{:x}", std::process::id(), nanos & 0xffff_ffff_ffff)
}

/// The run's folder is named after the part of the run id after the pid (the folder's own
/// name starts with the pid).
fn run_dir_name(run: &str) -> &str {
    run.split_once('-').map_or(run, |(_, rest)| rest)
}

/// The run's folder, holding the scene file the nodes read: the scene as resolved, with
/// every override and default.
struct RunDir(TempDir);

impl RunDir {
    fn create(run: &str, scene: &Scene) -> Result<Self, String> {
        let me = Self(TempDir::create(run_dir_name(run))?);
        std::fs::write(me.scene(), scene.to_toml()).map_err(|e| format!("{}: {e}", me.scene().display()))?;
        Ok(me)
    }
    fn scene(&self) -> PathBuf {
        self.0.join("scene.toml")
    }
}

/// A run that failed: why, and the log it leaves (none if it failed before the log was made).
#[derive(Debug)]
pub struct RunError {
    pub message: String,
    pub log: Option<PathBuf>,
}

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

pub fn execute(plan: &RunPlan) -> Result<Summary, RunError> {
    let before_log = |message: String| RunError { message, log: None };
    let run = run_id();
    crate::scratch::reclaim_stale();
    let dir = RunDir::create(&run, &plan.scene).map_err(before_log)?;
    let node = create_node(&run, "orchestrator").map_err(|e| before_log(e.to_string()))?;
    // Shared memory left by runs that were killed is reclaimed here.
    node.try_cleanup_dead_nodes();
    let mut log = McapLog::create(&plan.out, &plan.scene.to_toml(), &plan.scene.title).map_err(before_log)?;
    let result = drive(plan, &run, &node, &dir, &mut log);
    // The log is closed on every path, so whatever was written stays readable.
    let closed = log.finish();
    if result.is_err() {
        // A node that died cannot remove its shared memory; do it for it.
        node.try_cleanup_dead_nodes();
    }
    let with_log = |message: String| RunError {
        message,
        log: Some(plan.out.clone()),
    };
    let summary = result.map_err(with_log)?;
    closed.map_err(with_log)?;
    Ok(summary)
}

fn drive(
    plan: &RunPlan,
    run: &str,
    node: &iceoryx2::node::Node<Svc>,
    dir: &RunDir,
    log: &mut McapLog,
) -> Result<Summary, String> {
    let scene = &plan.scene;
    let timeout = Duration::from_secs_f64(scene.run.timeout);
    let spin = Duration::from_micros(scene.run.spin_us);
    let start_node = |role: &str, command: &[String], max_len: usize| -> Result<NodeLink, String> {
        let end = OrchestratorEnd::orchestrator(node, run, role, max_len, spin).map_err(|e| e.to_string())?;
        let process = NodeProcess::spawn(role, command, run, &dir.scene())?;
        NodeLink::connect(process, end, timeout)
    };
    let mut membrane = match scene.has_membrane() {
        true => Some(MembraneSide::start(
            scene,
            start_node(
                "membrane",
                &scene.membrane.command,
                layout::membrane_in_len(scene.membrane_x().len()),
            )?,
        )?),
        false => None,
    };
    let n = if scene.coupled() { scene.membrane_x().len() } else { 0 };
    let mut fluid = match scene.has_fluid() {
        true => Some(FluidSide::start(
            start_node("fluid", &scene.fluid.command, layout::fluid_in_len(n).max(1))?,
            scene,
            n,
        )?),
        false => None,
    };

    let steps = scene.steps();
    let dt = scene.time.dt;
    let mut progress = Progress::new(&plan.label, steps, plan.quiet);
    let mut stats = Stats::default();
    let started = Instant::now();
    if let Some(m) = membrane.as_mut() {
        m.receive_start()?;
        m.record(log, 0, 0.0, 0.0, &mut stats, true)?;
    }
    if let Some(f) = fluid.as_mut() {
        f.receive_start()?;
        f.record(log, 0, 0.0, dt, &mut stats, true)?;
    }
    let n = membrane.as_ref().map_or(0, |m| m.n);
    let mut coupler = Coupler::new(&scene.coupling, n);
    let mut divergence = Divergence::new(scene.coupling.divergence_steps);
    let scheme = match scene.coupling.scheme {
        CouplingScheme::Explicit => "explicit".to_string(),
        CouplingScheme::Implicit => format!("implicit/{:?}", scene.coupling.acceleration).to_lowercase(),
    };

    // `fluid.solver = "hydrostatic"`: the loads come from the membrane's last shape, here.
    let hydrostatic = scene.hydrostatic().then_some(fluid_node::hydrostatic::Hydrostatic {
        rho: scene.fluid.rho,
        gravity: scene.fluid.gravity,
    });
    let mut loads = vec![0.0; 2 * n];
    for step in 1..=steps {
        let t0 = (step - 1) as f64 * dt;
        let t1 = step as f64 * dt;
        let step_start = Instant::now();
        let exchanged = stats.exchange_seconds.len();
        let log_now = step % scene.output.every == 0 || step == steps;
        let snapshot = step % scene.output.particles_every() == 0 || step == steps;
        let cmd = Command::new(CommandKind::Advance, step, t0, dt);
        let flags = if snapshot { FLAG_SNAPSHOT } else { 0 };
        let record = match (membrane.as_mut(), fluid.as_mut()) {
            (Some(m), Some(f)) => Some(coupler.step(&mut Pair {
                m,
                f,
                cmd,
                flags,
                stats: &mut stats,
            })?),
            (Some(m), None) => {
                match &hydrostatic {
                    Some(h) => {
                        let n = m.n;
                        let eta = &m.last[..n];
                        h.loads(&m.link.x, eta, &mut loads[..n]);
                        // Stamped as a coupled run stamps them: the loads step `step` used.
                        if log_now {
                            log_loads(log, t1, step, &m.link.x, &loads)?;
                        }
                        m.advance(cmd, 0, |p| p.copy_from_slice(&loads), &mut stats)?;
                    }
                    None => m.advance(cmd, 0, |p| p.fill(0.0), &mut stats)?,
                }
                None
            }
            (None, Some(f)) => {
                f.advance(cmd.with_flags(flags), 0, &[], &mut stats)?;
                None
            }
            (None, None) => None,
        };
        let wall = step_start.elapsed().as_secs_f64();
        if let Some(rec) = &record {
            let membrane_energy = membrane
                .as_ref()
                .map_or(Ok(0.0), |m| m.view().map(|s| s.scalars.energy))?;
            let kinetic = fluid
                .as_ref()
                .map_or(Ok(0.0), |f| f.view().map(|s| s.scalars.kinetic_energy))?;
            let energy = membrane_energy + kinetic;
            let exchange: f64 = stats.exchange_seconds[exchanged..].iter().sum();
            stats.record_coupling(rec);
            // The interface record goes out every step, so either side can be replayed.
            log.write(
                topics::COUPLING,
                t1,
                &CouplingStep {
                    t: t1,
                    step,
                    scheme: scheme.clone(),
                    iterations: rec.iterations,
                    residuals: rec.residuals.clone(),
                    relaxation: rec.relaxation.clone(),
                    converged: rec.converged,
                    energy,
                    step_seconds: wall,
                    exchange_seconds: exchange,
                },
            )?;
            let x = membrane.as_ref().map_or(&[][..], |m| &m.link.x[..]);
            log_loads(log, t1, step, x, coupler.used_loads())?;
            let bad = |v: &[f64]| v.iter().position(|x| !x.is_finite());
            if let Some(i) = bad(coupler.used_loads()) {
                let (q, i) = if i < n { ("f_p", i) } else { ("f_v", i - n) };
                return Err(format!(
                    "step {step}: the fluid's load {q} is not finite at membrane node {i}"
                ));
            }
            divergence
                .observe(step, rec.residuals.last().copied().unwrap_or(0.0), energy)
                .map_err(|e| match scene.coupling.scheme {
                    CouplingScheme::Explicit => format!(
                        "{e}. Explicit coupling cannot carry a membrane this light on this much fluid (the added-mass \
                     instability, at any time step); set coupling.scheme = \"implicit\""
                    ),
                    CouplingScheme::Implicit => e,
                })?;
        }
        let coupled = record.is_some();
        if let Some(m) = membrane.as_mut() {
            m.record(log, step, t1, wall, &mut stats, log_now || coupled)?;
        }
        if let Some(f) = fluid.as_mut() {
            f.record(log, step, t1, dt, &mut stats, log_now)?;
        }
        stats.step_seconds.push(step_start.elapsed().as_secs_f64());
        progress.update(step, || format!("t = {t1:.4} of {:.4}", steps as f64 * dt));
    }
    progress.finish();
    let t_end = steps as f64 * dt;
    if let Some(m) = membrane.as_mut() {
        m.link.finish(steps, t_end)?;
    }
    if let Some(f) = fluid.as_mut() {
        f.link.finish(steps, t_end)?;
    }

    let mut summary = stats.summary(steps, t_end, started.elapsed().as_secs_f64());
    summary.flux_periods = fluid.as_ref().map_or(Vec::new(), |f| f.flux.done.clone());
    summary.droplet = membrane
        .as_ref()
        .and_then(|m| m.droplet.as_ref())
        .and_then(|d| d.last.clone());
    log.write(
        topics::SUMMARY,
        t_end,
        &RunSummary {
            steps,
            t_end,
            wall_seconds: summary.wall_seconds,
            max_volume_error: summary.membrane.as_ref().map_or(0.0, |m| m.max_volume_error),
            energy_start: summary.membrane.as_ref().map_or(0.0, |m| m.energy_start),
            energy_end: summary.membrane.as_ref().map_or(0.0, |m| m.energy_end),
            seconds_per_step: summary.seconds_per_step(),
        },
    )?;
    Ok(summary)
}

/// The two nodes as the coupling scheme sees them.
struct Pair<'a> {
    m: &'a mut MembraneSide,
    f: &'a mut FluidSide,
    cmd: Command,
    flags: u32,
    stats: &'a mut Stats,
}

impl Participants for Pair<'_> {
    fn membrane(&mut self, iteration: u32, loads: &[f64], boundary: &mut [f64]) -> Result<(), String> {
        self.m
            .advance(self.cmd, iteration, |p| p.copy_from_slice(loads), self.stats)?;
        boundary.copy_from_slice(&self.m.last[..2 * self.m.n]);
        Ok(())
    }

    fn fluid(&mut self, iteration: u32, boundary: &[f64], loads: &mut [f64]) -> Result<(), String> {
        self.f
            .advance(self.cmd.with_flags(self.flags), iteration, boundary, self.stats)?;
        loads.copy_from_slice(&self.f.last[..loads.len()]);
        Ok(())
    }
}

/// The membrane node, as the run loop sees it.
struct MembraneSide {
    link: NodeLink,
    n: usize,
    length: f64,
    /// The last state's payload.
    last: Vec<f64>,
    /// A droplet's shape, measured every step (`dmf-surface`).
    droplet: Option<DropletWatch>,
}

/// Follows a drop's contact lines and centroid from the membrane's shape. The speed is the
/// centroid's over the interval since the last record: a step's own displacement carries the
/// mesh's ripple (the contact lines cross nodes), a few steps' does not.
struct DropletWatch {
    eps: f64,
    dt: f64,
    last: Option<DropletState>,
}

impl DropletWatch {
    fn observe(&mut self, x: &[f64], eta: &[f64], step: u64, t: f64) -> Option<&DropletState> {
        let shape = membrane_node::droplet::measure(x, eta, self.eps)?;
        let speed = match &self.last {
            Some(prev) if step > prev.step => (shape.centroid - prev.centroid) / (self.dt * (step - prev.step) as f64),
            _ => 0.0,
        };
        self.last = Some(DropletState {
            t,
            step,
            rear_x: shape.left.x,
            front_x: shape.right.x,
            rear_angle_deg: shape.left.angle_deg,
            front_angle_deg: shape.right.angle_deg,
            centroid: shape.centroid,
            speed,
            wetted_length: shape.wetted_length,
            height: shape.height,
        });
        self.last.as_ref()
    }
}

impl MembraneSide {
    fn start(scene: &Scene, link: NodeLink) -> Result<Self, String> {
        let n = scene.membrane_x().len();
        if link.x.len() != n {
            return Err(format!(
                "the membrane node announced {} nodes, the scene has {n}",
                link.x.len()
            ));
        }
        let m = &scene.membrane;
        Ok(Self {
            link,
            n,
            length: m.length,
            last: Vec::new(),
            droplet: scene.surface().then(|| DropletWatch {
                eps: m.surface.eps(m.length, m.elements),
                dt: scene.time.dt,
                last: None,
            }),
        })
    }

    /// Take the start state (step 0).
    fn receive_start(&mut self) -> Result<(), String> {
        self.link.receive_state_into(0, &mut self.last)
    }

    /// Run (or repeat, `iteration` > 0) the step of `cmd` with the loads `fill` writes.
    fn advance(
        &mut self,
        cmd: Command,
        iteration: u32,
        fill: impl FnOnce(&mut [f64]),
        stats: &mut Stats,
    ) -> Result<(), String> {
        self.link
            .send(cmd.with_iteration(iteration), layout::membrane_in_len(self.n), fill)?;
        self.link.receive_state_into(cmd.step, &mut self.last)?;
        let own = self.view()?.scalars.solve_seconds;
        stats.record_exchange(self.link.waits.last().copied().unwrap_or(0.0), own, true);
        Ok(())
    }

    fn view(&self) -> Result<layout::MembraneStateView<'_>, String> {
        layout::MembraneStateView::parse(&self.last, self.n)
            .ok_or_else(|| "the membrane node's state has the wrong length".into())
    }

    /// Record the last state as step `step`'s, and log it if asked.
    fn record(
        &mut self,
        log: &mut McapLog,
        step: u64,
        t: f64,
        wall: f64,
        stats: &mut Stats,
        log_now: bool,
    ) -> Result<(), String> {
        let s = layout::MembraneStateView::parse(&self.last, self.n)
            .ok_or("the membrane node's state has the wrong length")?;
        stats.record_membrane(&s, step);
        if log_now {
            log_membrane(log, &self.link.x, self.length, step, t, &s, wall, stats.volume0)?;
        }
        if let (Some(d), true) = (self.droplet.as_mut(), log_now) {
            if let Some(state) = d.observe(&self.link.x, s.eta, step, t) {
                log.write(topics::DROPLET, t, state)?;
            }
        }
        Ok(())
    }
}

/// The fluid node, as the run loop sees it.
struct FluidSide {
    link: NodeLink,
    particles: usize,
    /// The particle spacing, from the hello.
    spacing: f64,
    /// Membrane nodes it is coupled to, and valves.
    n: usize,
    valves: usize,
    last: Vec<f64>,
    /// `fluid.marked_x`, and the ids it marks (from the first snapshot).
    marked_x: Option<f64>,
    marked: Vec<u32>,
    /// Flux through `fluid.flux_section` per `output.period`.
    flux: FluxPeriods,
}

/// The flux and the mean x-velocity summed per forcing period.
#[derive(Debug, Default)]
pub struct FluxPeriods {
    pub period: Option<f64>,
    /// Per completed period: (area through the section, time-mean of the mean x-velocity).
    pub done: Vec<(f64, f64)>,
    area: f64,
    vx_time: f64,
    elapsed: f64,
}

impl FluxPeriods {
    /// Add a step of length `dt`; returns the period just completed, if one did.
    fn add(&mut self, dt: f64, flux: f64, mean_vx: f64) -> Option<(f64, f64)> {
        let period = self.period?;
        self.area += flux;
        self.vx_time += mean_vx * dt;
        self.elapsed += dt;
        if self.elapsed < period * (1.0 - 1e-9) {
            return None;
        }
        let done = (self.area, self.vx_time / self.elapsed);
        self.done.push(done);
        (self.area, self.vx_time, self.elapsed) = (0.0, 0.0, 0.0);
        Some(done)
    }
}

impl FluidSide {
    fn start(link: NodeLink, scene: &Scene, n: usize) -> Result<Self, String> {
        let hello = (link.x.len() == layout::FluidHello::LEN).then(|| layout::FluidHello::read_from(&link.x));
        let Some(hello) = hello.filter(|h| h.particles >= 0.0 && h.particles.fract() == 0.0) else {
            return Err(format!(
                "the fluid node's hello carries {} values, not the {} of [{}] (a whole particle count, 0 for a fluid without particles)",
                link.x.len(),
                layout::FluidHello::LEN,
                layout::FluidHello::NAMES.join(", ")
            ));
        };
        Ok(Self {
            link,
            particles: hello.particles as usize,
            spacing: hello.spacing,
            n,
            valves: scene.fluid.valves.len(),
            last: Vec::new(),
            marked_x: scene.fluid.marked_x,
            marked: Vec::new(),
            flux: FluxPeriods {
                period: scene.output.period,
                ..Default::default()
            },
        })
    }

    fn receive_start(&mut self) -> Result<(), String> {
        self.link.receive_state_into(0, &mut self.last)
    }

    fn advance(&mut self, cmd: Command, iteration: u32, boundary: &[f64], stats: &mut Stats) -> Result<(), String> {
        self.link.send(cmd.with_iteration(iteration), boundary.len(), |p| {
            p.copy_from_slice(boundary)
        })?;
        self.link.receive_state_into(cmd.step, &mut self.last)?;
        let own = self.view()?.scalars.seconds_step;
        stats.record_exchange(self.link.waits.last().copied().unwrap_or(0.0), own, false);
        Ok(())
    }

    fn view(&self) -> Result<layout::FluidStateView<'_>, String> {
        layout::FluidStateView::parse(&self.last, self.n, self.valves, self.particles)
            .ok_or_else(|| "the fluid node's state has the wrong length".into())
    }

    #[allow(clippy::too_many_arguments)]
    fn record(
        &mut self,
        log: &mut McapLog,
        step: u64,
        t: f64,
        dt: f64,
        stats: &mut Stats,
        log_now: bool,
    ) -> Result<(), String> {
        let s = layout::FluidStateView::parse(&self.last, self.n, self.valves, self.particles)
            .ok_or("the fluid node's state has the wrong length")?;
        stats.record_fluid(&s, step);
        if log_now {
            log.write(topics::FLUID_DIAGNOSTICS, t, &fluid_diagnostics(step, t, &s))?;
        }
        if step > 0 {
            if let Some((area, mean_vx)) = self.flux.add(dt, s.scalars.flux, s.scalars.mean_vx) {
                let period = self.flux.done.len() as u32;
                log.write(
                    topics::FLUID_FLUX,
                    t,
                    &FluxPeriod {
                        t,
                        period,
                        area,
                        mean_vx,
                    },
                )?;
            }
        }
        if s.snapshot.is_some() {
            let f = |name| {
                s.field(name)
                    .ok_or_else(|| format!("the fluid node's snapshot lacks `{name}`"))
            };
            let fields = views::ParticleFields {
                x: f("x")?,
                y: f("y")?,
                vx: f("vx")?,
                vy: f("vy")?,
                p: f("p")?,
                kind: f("kind")?,
                id: f("id")?,
            };
            log.write(topics::FLUID_PARTICLES, t, &views::particle_cloud(t, &fields))?;
            if let Some(mx) = self.marked_x {
                if step == 0 {
                    // the lattice column nearest marked_x: within half a spacing of it
                    let half = 0.5 * self.spacing;
                    self.marked = (0..fields.x.len())
                        .filter(|&i| {
                            Kind::from_code(fields.kind[i]) == Some(Kind::Fluid) && (fields.x[i] - mx).abs() <= half
                        })
                        .map(|i| fields.id[i] as u32)
                        .collect();
                }
                log.write(topics::FLUID_MARKED, t, &views::marked(t, step, &self.marked, &fields))?;
            }
        }
        Ok(())
    }
}

/// The loads [f_p, f_v] the membrane got for step `step`, on /fluid/loads.
fn log_loads(log: &mut McapLog, t: f64, step: u64, x: &[f64], loads: &[f64]) -> Result<(), String> {
    let (f_p, f_v) = loads.split_at(x.len().min(loads.len()));
    log.write(
        topics::FLUID_LOADS,
        t,
        &FluidLoads {
            t,
            step,
            x: x.to_vec(),
            f_p: f_p.to_vec(),
            f_v: f_v.to_vec(),
        },
    )
}

fn fluid_diagnostics(step: u64, t: f64, s: &layout::FluidStateView) -> FluidDiagnostics {
    let c = &s.scalars;
    FluidDiagnostics {
        t,
        step,
        substeps: c.substeps as u32,
        ppe_iterations: c.ppe_iterations as u32,
        ppe_residual: c.ppe_residual,
        unknowns: c.unknowns as u32,
        free_surface: c.free_surface as u32,
        collisions: c.collisions as u32,
        min_distance: c.min_distance,
        max_speed: c.max_speed,
        courant: c.courant,
        seconds_neighbours: c.seconds_neighbours,
        seconds_explicit: c.seconds_explicit,
        seconds_collision: c.seconds_collision,
        seconds_assemble: c.seconds_assemble,
        seconds_solve: c.seconds_solve,
        seconds_correct: c.seconds_correct,
        seconds_step: c.seconds_step,
        fluid_particles: c.fluid_particles as u32,
        fluid_mass: c.fluid_mass,
        kinetic_energy: c.kinetic_energy,
        fluid_area: c.fluid_area,
        flux: c.flux,
        mean_vx: c.mean_vx,
        valve_angles: s.valves.to_vec(),
    }
}

#[allow(clippy::too_many_arguments)]
fn log_membrane(
    log: &mut McapLog,
    x: &[f64],
    length: f64,
    step: u64,
    t: f64,
    s: &layout::MembraneStateView,
    wall: f64,
    volume0: f64,
) -> Result<(), String> {
    log.write(
        topics::MEMBRANE_STATE,
        t,
        &MembraneState {
            t,
            step,
            x: x.to_vec(),
            eta: s.eta.to_vec(),
            eta_t: s.eta_t.to_vec(),
            volume: s.scalars.volume,
            lambda: s.scalars.lambda,
            iterations: s.scalars.iterations as u32,
            residual: s.scalars.residual,
        },
    )?;
    log.write(topics::MEMBRANE_SCENE, t, &views::membrane_scene(t, x, s.eta, length))?;
    log.write(
        topics::MEMBRANE_POINTS,
        t,
        &views::membrane_points(t, x, s.eta, s.eta_t),
    )?;
    log.write(
        topics::DIAGNOSTICS,
        t,
        &Diagnostics {
            t,
            step,
            volume_error: (s.scalars.volume - volume0) / volume0,
            energy: s.scalars.energy,
            step_wall_seconds: wall,
            membrane_solve_seconds: s.scalars.solve_seconds,
        },
    )
}

/// Where a run's log goes when `--out` is not given.
pub fn default_out(scene_arg: &str) -> PathBuf {
    Path::new(&format!("{}.mcap", crate::scenes::stem(scene_arg))).to_path_buf()
}
