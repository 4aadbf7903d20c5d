//! Standard MPS (Koshizuka & Oka 1996), and the step every MPS variant shares.
//!
//! One step of size h (docs/physics.md eqs. 26-33):
//!
//! 1. neighbour lists at x^n (radius: the largest kernel radius plus a skin of half a spacing);
//! 2. explicit: v* = v^n + h (nu <Lap v>^n + g), x* = x^n + h v* for fluid particles (and the
//!    particles of rigid bodies, computed as fluid for the step); boundary particles move with
//!    their prescribed velocity (zero for fixed walls), a membrane's are put where the membrane
//!    is at the end of the sub-step ([`crate::boundary`]). *(Not in the 1996
//!    paper)* In the viscous term a boundary particle carries the no-slip ghost velocity of
//!    Morris, Fox & Zhu (1997), the fluid's linear profile continued through the wall, so the
//!    wall sits on its line (with plain zero-velocity wall particles the no-slip point lies
//!    about 0.8 spacings behind the wall line, a first-order error in a channel flow);
//! 3. collision: fluid pairs (and fluid-boundary pairs) closer than `collision.distance`
//!    spacings that approach each other exchange momentum with restitution e (equal masses;
//!    Koshizuka's textbook model, velocities of the partners from before the stage, so the
//!    result does not depend on the order);
//! 4. number density n* at x* (the lists are rebuilt if a particle moved more than half the
//!    skin), with its own radius `fluid.r_e_density` (3.1 spacings, as MPS-Basic; the
//!    gradient keeps r_e = 2.1) and its own lattice value n0;
//!    pressure-carrying particles (fluid, wall) with n* < beta n0 are on the free
//!    surface and get p = 0 (Dirichlet), unless `fluid.free_surface` is off (a fluid enclosed by
//!    a membrane); dummies carry no pressure, except a membrane column's dummies beside a
//!    higher column's fluid (steep edges, [`crate::boundary::MembraneBoundary::side_walls`]); in a sealed fluid a
//!    boundary particle carries a pressure only with fluid within the Laplacian radius (not a
//!    dry floor or membrane);
//! 5. the pressure equation A p = b with A = -<Lap> + rho alpha / h^2 (Ikeda's compressibility,
//!    `fluid.compressibility`), a symmetric M-matrix, solved by conjugate gradients from the
//!    last pressure, preconditioned by symmetric Gauss-Seidel or IC(0)
//!    (`fluid.preconditioner`; unknowns in nested-dissection order for parallel sweeps),
//!    deflated by a coarse level on large systems ([`crate::pressure`]);
//!    negative pressures are clipped to 0. Without a free surface each connected region is
//!    made regular and given zero mean pressure instead, negative values kept ([`crate::pressure::regions::seal`]);
//! 6. correction with the pressure gradient: v^{n+1} = v* - h/rho <grad p>,
//!    x^{n+1} = x* - h^2/rho <grad p>; then each rigid valve keeps only its rotation about its
//!    hinge, and fluid particles it ran into within the collision distance are pushed out of
//!    its way ([`crate::rigid`]).
//!
//! What a variant changes is a [`Scheme`]: the pressure Laplacian's kernel, the source b, the
//! wall condition of the pressure equation and the normalisation of the gradient.
//! [`Standard`] is the 1996 method with the textbook's relaxation of the source:
//! b = relaxation rho/h^2 (n* - n0)/n0 (n* and n0 with the number-density radius, 3.1
//! spacings by default: MPS-Basic's value; why not the 1996 paper's 2.1 is in docs/fluid.md,
//! the number-density radius), the Laplacian 2d/(lambda n0) sum (p_j - p_i) w, dummies
//! left out of the pressure equation, the gradient d/n0 sum (p_j - p_min,i) x_ij/|x_ij|^2 w
//! with p_min,i the smallest pressure around i.
//!
//! The stages are functions of their own, in the order [`Mps::substep`] calls them:
//! [`explicit`], [`collide`], [`density`], [`crate::pressure::assemble`], the solve
//! ([`crate::pressure::pcg`]) and [`correct`]; the membrane and the valves move with
//! [`crate::boundary::MovingBoundary`].

pub mod collide;
pub mod correct;
pub mod density;
pub mod explicit;
pub mod hs_hl;
mod measures;
pub mod params;
pub mod scheme;
mod substep;

pub use hs_hl::HsHl;
pub use params::{Params, MAX_SUBSTEPS};
pub use scheme::{Scheme, SourceInput, Standard};

use crate::boundary::{Fluid, InterfaceSpec, MovingBoundary};
use crate::cells::{Domain, Neighbours, SearchError};
use crate::diagnostics::StepDiagnostics;
use crate::geometry;
use crate::kernel::Reference;
use crate::particles::{Kind, Particles};
use crate::solver::{FluidError, FluidSolver, FluidState};
use crate::timestep::{adaptive_substep, check_fixed, Limits};
use crate::cells::NEIGHBOUR_SKIN;
use schemas::fluid_scene::FluidSection;
use substep::Accum;

/// What every stage of a sub-step reads.
pub(crate) struct Frame<'a> {
    pub kind: &'a [Kind],
    pub domain: &'a Domain,
    pub k: &'a Reference,
    pub prm: &'a Params,
    /// The sub-step.
    pub h: f64,
}

/// Positions and velocities of every particle, as a stage leaves them.
pub(crate) struct Motion {
    pub x: Vec<[f64; 2]>,
    pub v: Vec<[f64; 2]>,
}

/// An MPS solver: the shared step with the stages of scheme `S`.
pub struct Mps<S: Scheme> {
    scheme: S,
    params: Params,
    reference: Reference,
    /// n0 of the number density n* (radius `params.re_density`).
    n0_star: f64,
    domain: Domain,
    particles: Particles,
    time: f64,
    steps: u64,
    search_radius: f64,
    /// The radius of the near lists: the number-density/gradient radius plus the skin.
    near_radius: f64,
    /// The neighbour lists of the last sub-step, kept for their buffers.
    nb_buf: Neighbours,
    /// The membrane and its valves, if a membrane bounds the fluid.
    boundary: MovingBoundary,
    /// Whether each particle carried a pressure in the last sub-step (a pressure-solving kind,
    /// and for a boundary particle of a sealed fluid: with a fluid particle within the
    /// Laplacian radius).
    pressured: Vec<bool>,
}

impl<S: Scheme> Mps<S> {
    /// Build from a validated section (see [`crate::solver::build`]), bounded by a membrane
    /// if `interface` is given.
    pub fn new(scheme: S, section: &FluidSection, interface: Option<InterfaceSpec>) -> Result<Self, FluidError> {
        if let (None, Some(i)) = (&interface, section.blocks.iter().position(|b| b.under_membrane)) {
            return Err(FluidError::Invalid(format!(
                "fluid.blocks[{i}].under_membrane: the block fills the region under a membrane, and this fluid has none"
            )));
        }
        let ceiling = interface
            .as_ref()
            .map(|spec: &InterfaceSpec| move |x: f64| spec.interpolate(&spec.eta0, x).0);
        let mut g = geometry::build(section, ceiling.as_ref().map(|f| f as &dyn Fn(f64) -> f64));
        if g.fluid == 0 {
            return Err(FluidError::Invalid("the scene has no fluid particles".into()));
        }
        let params = Params::from_section(section, interface.is_some());
        let reference = Reference::new(params.l0, params.re, params.re_lap);
        let n0_star = Reference::new(params.l0, params.re_density, params.re_density).n0;
        let boundary = MovingBoundary::build(interface, section, params.l0, params.rho, &mut g)?;
        Ok(Mps {
            boundary,
            pressured: Vec::new(),
            scheme,
            search_radius: (params.re.max(params.re_lap).max(params.re_density) + NEIGHBOUR_SKIN) * params.l0,
            n0_star,
            near_radius: (params.re + NEIGHBOUR_SKIN) * params.l0,
            params,
            reference,
            domain: g.domain,
            particles: g.particles,
            time: 0.0,
            steps: 0,
            nb_buf: Neighbours::default(),
        })
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    pub fn reference(&self) -> &Reference {
        &self.reference
    }

    pub fn domain(&self) -> &Domain {
        &self.domain
    }

    /// Rebuild `nb` (its buffers reused) for positions `pos`.
    fn neighbours(&self, pos: &[[f64; 2]], nb: &mut Neighbours) -> Result<(), FluidError> {
        let kind = &self.particles.kind;
        nb.rebuild(pos, &self.domain, self.search_radius, self.near_radius, |i| kind[i] != Kind::Dummy)
            .map_err(|e| match e {
                SearchError::NotFinite(i) => FluidError::NonFinite {
                    step: self.steps + 1,
                    index: i,
                    id: self.particles.id[i],
                    kind: self.particles.kind[i],
                    quantity: "position",
                },
                SearchError::TooSpread => FluidError::Spread { step: self.steps + 1 },
            })
    }

    /// The sub-step that the time-step control allows with `remaining` of the step left, or
    /// the whole step `dt` if it is fixed (checked against the limits).
    fn next_substep(&self, step: u64, dt: f64, remaining: f64, substeps: u32) -> Result<(f64, f64), FluidError> {
        let prm = &self.params;
        let fastest = self.fastest();
        let id = self.particles.id.get(fastest.index).copied().unwrap_or(0);
        let h = if prm.adaptive_dt {
            let h = adaptive_substep(
                remaining,
                &Limits::new(prm.l0, prm.rho, prm.mu, prm.courant, fastest.speed),
            );
            if substeps as f64 + remaining / h > MAX_SUBSTEPS as f64 + 0.5 {
                return Err(FluidError::Runaway {
                    step,
                    index: fastest.index,
                    id,
                    speed: fastest.speed,
                    max: MAX_SUBSTEPS,
                });
            }
            h
        } else {
            check_fixed(step, dt, prm.l0, prm.rho, prm.mu, prm.courant, fastest, id)?;
            dt
        };
        Ok((h, h * fastest.speed / prm.l0))
    }

    fn step_on_pool(&mut self, dt: f64) -> Result<StepDiagnostics, FluidError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(FluidError::Invalid(format!(
                "the step must be positive and finite, got {dt}"
            )));
        }
        let step = self.steps + 1;
        let mut acc = Accum {
            min_distance: f64::INFINITY,
            ..Default::default()
        };
        let (t_start, t_end) = (self.time, self.time + dt);
        let x_start: Vec<[f64; 2]> = match self.params.flux_section {
            Some(_) => self.particles.position.clone(),
            None => Vec::new(),
        };
        self.boundary.begin_step(&mut self.particles);
        let mut remaining = dt;
        loop {
            let (h, courant) = self.next_substep(step, dt, remaining, acc.substeps)?;
            acc.courant = acc.courant.max(courant);
            self.boundary.at_fraction(((self.time + h - t_start) / dt).min(1.0), dt);
            self.substep(h, &mut acc)?;
            remaining -= h;
            if !self.params.adaptive_dt || remaining <= 1e-12 * dt {
                break;
            }
        }
        self.time = t_end;
        self.steps = step;
        self.boundary.end_step(&Fluid {
            particles: &self.particles,
            params: &self.params,
            reference: &self.reference,
            domain: &self.domain,
            nb: &self.nb_buf,
            pressured: &self.pressured,
        });
        Ok(StepDiagnostics {
            step,
            time: self.time,
            dt,
            substeps: acc.substeps,
            ppe_iterations: acc.iterations,
            ppe_max_iterations: acc.max_iterations,
            ppe_residual: acc.residual,
            unknowns: acc.unknowns,
            free_surface: acc.free_surface,
            collisions: acc.collisions,
            min_distance: acc.min_distance,
            max_speed: self.fastest().speed,
            courant: acc.courant,
            fluid_area: acc.area,
            kinetic_energy: self.kinetic_energy(),
            potential_energy: self.potential_energy(),
            flux: self.flux(&x_start),
            mean_vx: self.mean_vx(),
            stages: acc.stages,
        })
    }
}

impl<S: Scheme> FluidSolver for Mps<S> {
    fn name(&self) -> &'static str {
        self.scheme.name()
    }

    fn particles(&self) -> &Particles {
        &self.particles
    }

    fn step(&mut self, dt: f64) -> Result<StepDiagnostics, FluidError> {
        // Run the whole step on a worker of the current pool: one hand-over per step rather
        // than one per parallel loop (those are small and many, e.g. in every CG iteration).
        rayon::scope(|_| self.step_on_pool(dt))
    }

    fn time(&self) -> f64 {
        self.time
    }

    fn steps(&self) -> u64 {
        self.steps
    }

    fn spacing(&self) -> f64 {
        self.params.l0
    }

    fn particle_mass(&self) -> f64 {
        self.params.rho * self.params.l0 * self.params.l0
    }

    fn save(&self) -> FluidState {
        FluidState {
            time: self.time,
            steps: self.steps,
            particles: self.particles.clone(),
            boundary: self.boundary.save(),
        }
    }

    fn restore(&mut self, state: &FluidState) {
        self.time = state.time;
        self.steps = state.steps;
        self.particles = state.particles.clone();
        self.boundary.restore(&state.boundary);
    }

    fn neighbour_anchor(&self) -> &[[f64; 2]] {
        &self.nb_buf.anchor
    }

    fn rebuild_neighbours(&mut self, anchor: &[[f64; 2]]) -> Result<(), FluidError> {
        if anchor.is_empty() {
            self.nb_buf = Neighbours::default();
            return Ok(());
        }
        if anchor.len() != self.particles.len() {
            return Err(FluidError::Invalid(format!(
                "the saved neighbour lists are of {} particles, the fluid has {}",
                anchor.len(),
                self.particles.len()
            )));
        }
        let mut nb = std::mem::take(&mut self.nb_buf);
        let built = self.neighbours(anchor, &mut nb);
        self.nb_buf = nb;
        built
    }

    fn valve_angles(&self) -> Vec<f64> {
        self.boundary.valve_angles()
    }

    fn interface_nodes(&self) -> usize {
        self.boundary.nodes()
    }

    fn set_interface(&mut self, eta: &[f64], eta_t: &[f64]) -> Result<(), FluidError> {
        self.boundary.set_target(eta, eta_t, self.steps + 1, self.params.l0)
    }

    fn loads(&self) -> (&[f64], &[f64]) {
        self.boundary.loads()
    }
}
