//! The membrane and the fluid as the run loop sees them: a participant (wherever it runs),
//! what its states mean, and how they are counted and logged.

use crate::log::McapLog;
use crate::participant::Participant;
use crate::report::Stats;
use crate::views;
use crate::Error;
use schemas::particle::Kind;
use schemas::scene::Scene;
use schemas::topics::{self, Diagnostics, DropletState, FluidDiagnostics, FluidLoads, FluxPeriod, MembraneState};
use schemas::wire::layout::{self, NonFinite};
use schemas::wire::Command;

/// The membrane, as the run loop sees it.
pub struct MembraneSide {
    pub p: Box<dyn Participant>,
    pub n: usize,
    /// The node positions it announced.
    pub x: Vec<f64>,
    length: f64,
    /// A droplet's shape, measured every logged step (`dmf-surface`).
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
    pub fn start(scene: &Scene, p: Box<dyn Participant>) -> Result<Self, Error> {
        let n = scene.membrane_x().len();
        if p.hello().len() != n {
            return Err(Error::protocol(format!(
                "the membrane node announced {} nodes, the scene has {n}",
                p.hello().len()
            )));
        }
        let m = &scene.membrane;
        Ok(Self {
            x: p.hello().to_vec(),
            p,
            n,
            length: m.length,
            droplet: scene.surface().then(|| DropletWatch {
                eps: m.surface.eps(m.length, m.elements),
                dt: scene.time.dt,
                last: None,
            }),
        })
    }

    /// Run (or repeat, `iteration` > 0) the step of `cmd` with `loads` = [f_p, f_v].
    pub fn advance(&mut self, cmd: Command, iteration: u32, loads: &[f64], stats: &mut Stats) -> Result<(), Error> {
        self.p.advance(cmd.with_iteration(iteration), loads)?;
        let own = self.checked_view(cmd.step)?.scalars.solve_seconds;
        stats.record_exchange(self.p.last_wait(), own, true);
        Ok(())
    }

    pub fn view(&self) -> Result<layout::MembraneStateView<'_>, Error> {
        membrane_view(self.p.state(), self.n)
    }

    /// The last state, refused if any value in it is not finite (it is step `step`'s).
    fn checked_view(&self, step: u64) -> Result<layout::MembraneStateView<'_>, Error> {
        let view = self.view()?;
        refuse_non_finite(&*self.p, step, view.non_finite())?;
        Ok(view)
    }

    /// A droplet's shape as last measured.
    pub fn droplet(&self) -> Option<DropletState> {
        self.droplet.as_ref().and_then(|d| d.last.clone())
    }

    /// Carry on from a checkpoint's last droplet shape.
    pub fn resume(&mut self, last: Option<DropletState>) {
        if let Some(d) = self.droplet.as_mut() {
            d.last = last;
        }
    }

    /// The boundary the last state gives the fluid, [eta, eta_t].
    pub fn boundary(&self) -> &[f64] {
        &self.p.state()[..2 * self.n]
    }

    /// Record the last state as step `step`'s, and log it if asked.
    pub fn record(
        &mut self,
        log: &mut McapLog,
        step: u64,
        t: f64,
        wall: f64,
        stats: &mut Stats,
        log_now: bool,
    ) -> Result<(), Error> {
        self.checked_view(step)?;
        let s = membrane_view(self.p.state(), self.n)?;
        stats.record_membrane(&s, step);
        if log_now {
            log_membrane(log, &self.x, self.length, step, t, &s, wall, stats.volume0)?;
        }
        if let (Some(d), true) = (self.droplet.as_mut(), log_now) {
            if let Some(state) = d.observe(&self.x, s.eta, step, t) {
                log.write(topics::DROPLET, t, state)?;
            }
        }
        Ok(())
    }
}

/// The fluid, as the run loop sees it.
pub struct FluidSide {
    pub p: Box<dyn Participant>,
    /// Particles in a snapshot: 0 for a fluid without particles (the hydrostatic liquid), of
    /// which only the loads are logged.
    particles: usize,
    /// The particle spacing, from the hello.
    spacing: f64,
    /// Membrane nodes it is coupled to, and valves.
    pub n: usize,
    valves: usize,
    /// `fluid.marked_x`, and the ids it marks (from the first snapshot).
    marked_x: Option<f64>,
    marked: Vec<u32>,
    /// Flux through `fluid.flux_section` per `output.period`.
    flux: FluxPeriods,
}

/// What a fluid side carries between steps.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct FluidSideState {
    marked: Vec<u32>,
    flux: FluxPeriods,
}

/// The flux and the mean x-velocity summed per forcing period.
#[derive(Debug, Default, Clone, serde::Serialize, serde::Deserialize)]
struct FluxPeriods {
    period: Option<f64>,
    /// Per completed period: (area through the section, time-mean of the mean x-velocity).
    done: Vec<(f64, f64)>,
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
    pub fn start(p: Box<dyn Participant>, scene: &Scene, n: usize) -> Result<Self, Error> {
        let hello = (p.hello().len() == layout::FluidHello::LEN).then(|| layout::FluidHello::read_from(p.hello()));
        let Some(hello) = hello.filter(|h| h.particles >= 0.0 && h.particles.fract() == 0.0) else {
            return Err(Error::protocol(format!(
                "the fluid node's hello carries {} values, not the {} of [{}] (a whole particle count, 0 for a fluid without particles)",
                p.hello().len(),
                layout::FluidHello::LEN,
                layout::FluidHello::NAMES.join(", ")
            )));
        };
        Ok(Self {
            p,
            particles: hello.particles as usize,
            spacing: hello.spacing,
            n,
            valves: scene.fluid.valves.len(),
            marked_x: scene.fluid.marked_x,
            marked: Vec::new(),
            flux: FluxPeriods {
                period: scene.output.period,
                ..Default::default()
            },
        })
    }

    /// Run (or repeat, `iteration` > 0) the step of `cmd` with the membrane's `boundary`.
    pub fn advance(&mut self, cmd: Command, iteration: u32, boundary: &[f64], stats: &mut Stats) -> Result<(), Error> {
        self.p.advance(cmd.with_iteration(iteration), boundary)?;
        let own = self.checked_view(cmd.step)?.scalars.seconds_step;
        stats.record_exchange(self.p.last_wait(), own, false);
        Ok(())
    }

    pub fn view(&self) -> Result<layout::FluidStateView<'_>, Error> {
        fluid_view(self.p.state(), self.n, self.valves, self.particles)
    }

    /// What the side carries between steps, for a checkpoint: the marked ids and the flux sums.
    pub fn saved(&self) -> FluidSideState {
        FluidSideState {
            marked: self.marked.clone(),
            flux: self.flux.clone(),
        }
    }

    /// Carry on from `s` (a [`FluidSide::saved`]); the forcing period is this run's.
    pub fn resume(&mut self, s: FluidSideState) {
        let period = self.flux.period;
        self.marked = s.marked;
        self.flux = FluxPeriods { period, ..s.flux };
    }

    /// The last state, refused if any value in it is not finite (it is step `step`'s).
    fn checked_view(&self, step: u64) -> Result<layout::FluidStateView<'_>, Error> {
        let view = self.view()?;
        refuse_non_finite(&*self.p, step, view.non_finite())?;
        Ok(view)
    }

    /// Per completed forcing period: (flux through the section, mean x-velocity).
    pub fn flux_periods(&self) -> &[(f64, f64)] {
        &self.flux.done
    }

    /// The loads the last state puts on the membrane, [f_p, f_v].
    pub fn loads(&self) -> &[f64] {
        &self.p.state()[..2 * self.n]
    }

    /// Record the last state as step `step`'s, and log it if asked (a fluid without particles
    /// has nothing to record but its loads, which the run logs).
    pub fn record(
        &mut self,
        log: &mut McapLog,
        step: u64,
        t: f64,
        dt: f64,
        stats: &mut Stats,
        log_now: bool,
    ) -> Result<(), Error> {
        self.checked_view(step)?;
        if self.particles == 0 {
            return Ok(());
        }
        let s = fluid_view(self.p.state(), self.n, self.valves, self.particles)?;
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
                    .ok_or_else(|| Error::protocol(format!("the fluid node's snapshot lacks `{name}`")))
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

/// Err naming the participant, the step, the quantity and where, if its state held a value
/// that is not finite.
fn refuse_non_finite(p: &dyn Participant, step: u64, found: Option<NonFinite>) -> Result<(), Error> {
    let Some(bad) = found else {
        return Ok(());
    };
    let at = match (bad.quantity, bad.index) {
        (_, None) => String::new(),
        ("eta" | "eta_t", Some(i)) => format!(" at node {i}"),
        ("f_p" | "f_v", Some(i)) => format!(" at membrane node {i}"),
        ("valve angle", Some(i)) => format!(" of valve {i}"),
        (_, Some(i)) => format!(" at particle {i}"),
    };
    Err(Error::non_finite(format!(
        "the {} node ({}) sent a non-finite {}{at} in step {step} (the value is {})",
        p.role(),
        p.solver(),
        bad.quantity,
        bad.value
    )))
}

fn membrane_view(state: &[f64], n: usize) -> Result<layout::MembraneStateView<'_>, Error> {
    layout::MembraneStateView::parse(state, n)
        .ok_or_else(|| Error::protocol("the membrane node's state has the wrong length"))
}

fn fluid_view(state: &[f64], n: usize, valves: usize, particles: usize) -> Result<layout::FluidStateView<'_>, Error> {
    layout::FluidStateView::parse(state, n, valves, particles)
        .ok_or_else(|| Error::protocol("the fluid node's state has the wrong length"))
}

/// Loads [f_p, f_v] at the nodes `x` at step `step`, on `topic`.
pub fn log_loads(
    log: &mut McapLog,
    topic: &'static str,
    t: f64,
    step: u64,
    x: &[f64],
    loads: &[f64],
) -> Result<(), Error> {
    let (f_p, f_v) = loads.split_at(x.len().min(loads.len()));
    log.write(
        topic,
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
        potential_energy: c.potential_energy,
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
) -> Result<(), Error> {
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
