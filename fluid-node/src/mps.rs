//! Standard MPS (Koshizuka & Oka 1996), and the step every MPS variant shares.
//!
//! One step of size h (docs/physics.md eqs. 26-33):
//!
//! 1. neighbour lists at x^n (radius: the largest kernel radius plus a skin of half a spacing);
//! 2. explicit: v* = v^n + h (nu <Lap v>^n + g), x* = x^n + h v* for fluid particles (and the
//!    particles of rigid bodies, computed as fluid for the step); boundary particles move with
//!    their prescribed velocity (zero for fixed walls), a membrane's are put where the membrane
//!    is at the end of the sub-step ([`crate::interface`]). *(Not in the 1996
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
//!    higher column's fluid (steep edges, [`MembraneBoundary::side_walls`]); in a sealed fluid a
//!    boundary particle carries a pressure only with fluid within the Laplacian radius (not a
//!    dry floor or membrane);
//! 5. the pressure equation A p = b with A = -<Lap> + rho alpha / h^2 (Ikeda's compressibility,
//!    `fluid.compressibility`), a symmetric M-matrix, solved by conjugate gradients from the
//!    last pressure, preconditioned by symmetric Gauss-Seidel or IC(0)
//!    (`fluid.preconditioner`; unknowns in nested-dissection order for parallel sweeps),
//!    deflated by a coarse level on large systems ([`crate::ppe`], [`crate::deflation`]);
//!    negative pressures are clipped to 0. Without a free surface each connected region is
//!    made regular and given zero mean pressure instead, negative values kept (`seal`);
//! 6. correction with the pressure gradient: v^{n+1} = v* - h/rho <grad p>,
//!    x^{n+1} = x* - h^2/rho <grad p>; then each rigid valve keeps only its rotation about its
//!    hinge, and fluid particles it ran into within the collision distance are pushed out of
//!    its way ([`crate::rigid`]).
//!
//! What a variant changes is a [`Scheme`]: the pressure Laplacian's kernel, the source b, the
//! wall condition of the pressure equation and the normalisation of the gradient.
//! [`Standard`] is the 1996 method with the textbook's relaxation of the source:
//! b = relaxation rho/h^2 (n* - n0)/n0 (n* and n0 with the number-density radius, 3.1
//! spacings by default: MPS-Basic's value; the 1996 paper's 2.1 makes the source, which sees
//! about 12 neighbours, turn the particles' jitter into a pressure noise of 0.4 rho g H in the
//! hydrostatic tank, and with negative pressures clipped the mean bottom pressure reads 2.6 %
//! high; 3.1 brings the noise to 0.1 and the level to the -0.5 l0/H of p = 0 at the top
//! particle's centre), the Laplacian 2d/(lambda n0) sum (p_j - p_i) w, dummies
//! left out of the pressure equation, the gradient d/n0 sum (p_j - p_min,i) x_ij/|x_ij|^2 w
//! with p_min,i the smallest pressure around i.

use crate::cells::{Domain, Neighbours, SearchError, CHUNK, NEIGHBOUR_SKIN};
use crate::diagnostics::{StageTimes, StepDiagnostics};
use crate::geometry;
use crate::interface::{InterfaceSpec, MembraneBoundary, Placed};
use crate::kernel::{beyond, weight, Reference};
use crate::particles::{Kind, Particles};
use crate::ppe::{pcg, Csr, SolveOptions};
use crate::rigid::Valve;
use crate::solver::{FluidError, FluidSolver, FluidState};
use crate::timestep::{adaptive_substep, check_fixed, Fastest, Limits};
use rayon::prelude::*;
use schemas::fluid_scene::FluidSection;
use std::time::Instant;

const D: f64 = 2.0;

/// The most sub-steps an adaptive step may take before it is called a blow-up.
pub const MAX_SUBSTEPS: u32 = 1000;

/// The numbers of a fluid section, in the solver's units (radii in spacings).
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    pub l0: f64,
    pub rho: f64,
    pub mu: f64,
    pub gravity: [f64; 2],
    pub re: f64,
    pub re_lap: f64,
    /// Radius of the number density n* of the source and the free-surface test (spacings).
    pub re_density: f64,
    pub beta: f64,
    pub tolerance: f64,
    pub max_iterations: u32,
    pub preconditioner: schemas::fluid_scene::Preconditioner,
    pub courant: f64,
    pub adaptive_dt: bool,
    pub compressibility: f64,
    /// Whether low-density particles are free surface (see `fluid.free_surface`).
    pub free_surface: bool,
    /// x of the section the flux is measured through.
    pub flux_section: Option<f64>,
    pub relaxation: f64,
    pub density_weight: f64,
    pub collision_distance: f64,
    pub restitution: f64,
}

impl Params {
    /// `coupled`: a membrane encloses the fluid (it then has no free surface by default).
    pub fn from_section(s: &FluidSection, coupled: bool) -> Params {
        Params {
            l0: s.spacing,
            rho: s.rho,
            mu: s.mu,
            gravity: s.gravity,
            re: s.r_e,
            re_lap: s.r_e_laplacian,
            re_density: s.r_e_density,
            beta: s.beta,
            tolerance: s.tolerance,
            max_iterations: s.max_iterations,
            preconditioner: s.preconditioner,
            courant: s.courant,
            adaptive_dt: s.adaptive_dt,
            compressibility: s.compressibility,
            free_surface: s.free_surface.unwrap_or(!coupled),
            flux_section: s.flux_section,
            relaxation: s.relaxation,
            density_weight: s.density_weight,
            collision_distance: s.collision.distance,
            restitution: s.collision.restitution,
        }
    }
}

/// What the source term of a particle may read (all at the predicted state x*, v*, except
/// `n_now`, the number density at x^n with r_e). `n_star` is taken with the number-density
/// radius `Params::re_density`, and `n0_star` is its lattice value.
pub struct SourceInput<'a> {
    pub kind: &'a [Kind],
    pub pos: &'a [[f64; 2]],
    pub vel: &'a [[f64; 2]],
    pub n_star: &'a [f64],
    pub n0_star: f64,
    pub n_now: &'a [f64],
    pub nb: &'a Neighbours,
    pub domain: &'a Domain,
    pub reference: &'a Reference,
    pub params: &'a Params,
    pub dt: f64,
}

/// The stages in which MPS variants differ.
pub trait Scheme: Send + Sync + 'static {
    fn name(&self) -> &'static str;
    /// a_ij of the pressure Laplacian <Lap p>_i = sum_j a_ij (p_j - p_i), for a pair at distance
    /// r (absolute); zero outside the Laplacian radius.
    fn laplacian_weight(&self, r: f64, k: &Reference) -> f64;
    /// b_i of A p = b, A = -<Lap> + rho alpha/h^2, for a pressure-carrying particle i.
    fn source(&self, i: usize, s: &SourceInput) -> f64;
    /// Whether dummy particles enter the pressure Laplacian with the hydrostatic ghost
    /// pressure p_d = p_i + rho g . (x_d - x_i), i.e. a Neumann condition dp/dn = rho g . n at
    /// walls (a right-hand-side term only: the matrix stays symmetric). Standard MPS leaves
    /// dummies out of the pressure equation.
    fn ghost_dummies(&self) -> bool {
        false
    }
    /// Whether the consistent part of the pressure gradient, sum_j (p_j - p_i) x_ij w / r^2,
    /// is normalised with the inverse of the moment matrix M_i = sum_j w x_ij x_ij^T / r^2
    /// (exact for linear fields on any neighbourhood) instead of the lattice value d/n0. The
    /// stabilising part (p_i - p_min,i) sum_j x_ij w / r^2 keeps d/n0 either way.
    fn corrected_gradient(&self) -> bool {
        false
    }
}

/// Koshizuka & Oka (1996).
#[derive(Debug, Clone, Copy, Default)]
pub struct Standard;

impl Scheme for Standard {
    fn name(&self) -> &'static str {
        "mps"
    }

    fn laplacian_weight(&self, r: f64, k: &Reference) -> f64 {
        k.lap_coefficient * weight(r, k.re_lap)
    }

    fn source(&self, i: usize, s: &SourceInput) -> f64 {
        let n0 = s.n0_star;
        s.params.relaxation * s.params.rho / (s.dt * s.dt) * (s.n_star[i] - n0) / n0
    }
}

/// Sums a sub-step adds to a step's report.
#[derive(Debug, Default)]
struct Accum {
    substeps: u32,
    iterations: u32,
    max_iterations: u32,
    residual: f64,
    unknowns: usize,
    free_surface: usize,
    collisions: u32,
    min_distance: f64,
    courant: f64,
    /// Fluid area sum l0^2 n0 / n at the start of the last sub-step.
    area: f64,
    stages: StageTimes,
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
    /// The membrane, if one bounds the fluid.
    interface: Option<MembraneBoundary>,
    /// The membrane particles at the end of the coming step: (index, position, velocity,
    /// normal, depth), from the last `set_interface`.
    boundary_end: Vec<Placed>,
    /// This sub-step's positions of the membrane particles.
    moving: Vec<(usize, [f64; 2])>,
    /// Loads on the membrane's nodes after the last step, `[f_p, f_v]`.
    loads: [Vec<f64>; 2],
    /// The membrane's nodal eta where its particles stand now, and at the end of the coming
    /// step (from the last `set_interface`).
    eta: Vec<f64>,
    eta_end: Vec<f64>,
    /// Whether each particle carried a pressure in the last sub-step (a pressure-solving kind,
    /// and for a boundary particle of a sealed fluid: with a fluid particle within the
    /// Laplacian radius).
    pressured: Vec<bool>,
    /// Valves hinged on the membrane, their hinges now and at the end of the coming step.
    valves: Vec<Valve>,
    hinges: Vec<[f64; 2]>,
    hinges_end: Vec<[f64; 2]>,
    /// This sub-step's hinge positions and velocities.
    hinges_sub: Vec<([f64; 2], [f64; 2])>,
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
        let interface = interface.map(|spec| {
            MembraneBoundary::build(
                spec,
                params.l0,
                section.boundary_layers(),
                section.membrane_rise,
                &mut g.particles,
            )
        });
        let loads = match &interface {
            Some(b) => [vec![0.0; b.spec.nodes()], vec![0.0; b.spec.nodes()]],
            None => [Vec::new(), Vec::new()],
        };
        let (mut valves, mut hinges) = (Vec::new(), Vec::new());
        for (i, v) in section.valves.iter().enumerate() {
            let Some(b) = &interface else {
                return Err(FluidError::Invalid(
                    "valves hang from a membrane, and this fluid has none".into(),
                ));
            };
            let top = b.spec.interpolate(&b.spec.eta0, v.x).0;
            let valve = Valve::build(v, params.l0, params.rho, top, &g.domain, &mut g.particles).ok_or_else(|| {
                FluidError::Invalid(format!(
                    "fluid.valves[{i}]: the rod at x = {} holds no fluid particle",
                    v.x
                ))
            })?;
            valves.push(valve);
            hinges.push([v.x, Valve::pivot_below(top, params.l0)]);
        }
        let eta = interface.as_ref().map_or(Vec::new(), |b| b.spec.eta0.clone());
        Ok(Mps {
            eta_end: eta.clone(),
            eta,
            pressured: Vec::new(),
            hinges_end: hinges.clone(),
            hinges_sub: Vec::new(),
            valves,
            hinges,
            interface,
            boundary_end: Vec::new(),
            moving: Vec::new(),
            loads,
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

    fn fastest(&self) -> Fastest {
        let p = &self.particles;
        let (speed, index) = (0..p.len())
            .into_par_iter()
            .with_min_len(CHUNK)
            .filter(|&i| p.kind[i].moves_with_flow())
            .map(|i| (p.velocity[i][0].hypot(p.velocity[i][1]), i))
            .reduce(
                || (0.0, usize::MAX),
                |a, b| {
                    if b.0 > a.0 || (b.0 == a.0 && b.1 < a.1) {
                        b
                    } else {
                        a
                    }
                },
            );
        Fastest {
            speed,
            index: if index == usize::MAX { 0 } else { index },
        }
    }

    /// Rebuild `nb` (its buffers reused) for positions `pos`.
    fn neighbours(&self, pos: &[[f64; 2]], nb: &mut Neighbours) -> Result<(), FluidError> {
        nb.rebuild(pos, &self.domain, self.search_radius, self.near_radius)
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

    /// One sub-step of size h.
    fn substep(&mut self, h: f64, acc: &mut Accum) -> Result<(), FluidError> {
        let step = self.steps + 1;
        let prm = &self.params;
        let k = self.reference;
        let domain = self.domain;
        let n = self.particles.len();
        let kind = &self.particles.kind;

        // 1. Neighbours at x^n: the last sub-step's lists while no particle has moved half the
        //    skin since they were built (every stage filters its pairs by distance).
        let t = Instant::now();
        let mut nb = std::mem::take(&mut self.nb_buf);
        let stale = nb.anchor.len() != n
            || nb.radius != self.search_radius
            || 2.0 * nb.max_drift(&self.particles.position, &domain) > NEIGHBOUR_SKIN * prm.l0;
        if stale {
            self.neighbours(&self.particles.position, &mut nb)?;
        }
        acc.stages.neighbours += t.elapsed().as_secs_f64();

        // 2. Explicit viscosity and gravity; the number density at x^n on the way.
        let t = Instant::now();
        let (x0, v0) = (&self.particles.position, &self.particles.velocity);
        let (normal, depth) = (&self.particles.normal, &self.particles.depth);
        let d_min = 0.5 * prm.l0;
        let nu_c = prm.mu / prm.rho * k.lap_coefficient;
        let g = prm.gravity;
        let explicit: Vec<([f64; 2], [f64; 2], f64)> = (0..n)
            .into_par_iter()
            .with_min_len(CHUNK)
            .map(|i| {
                let (xi, vi) = (x0[i], v0[i]);
                let fluid = kind[i].moves_with_flow();
                let (mut n_now, mut lap) = (0.0, [0.0, 0.0]);
                let reach = if fluid { k.re.max(k.re_lap) } else { k.re };
                for &j in nb.of(i) {
                    let j = j as usize;
                    let d = domain.delta(xi, x0[j]);
                    let r2 = d[0] * d[0] + d[1] * d[1];
                    if beyond(r2, reach) {
                        continue;
                    }
                    let r = r2.sqrt();
                    // weight(r, re) and weight(r, re_lap) with one division.
                    let inv = if r > 0.0 { 1.0 / r } else { 0.0 };
                    if r < k.re && r > 0.0 {
                        n_now += k.re * inv - 1.0;
                    }
                    if fluid {
                        let mut w = if r < k.re_lap && r > 0.0 {
                            k.re_lap * inv - 1.0
                        } else {
                            0.0
                        };
                        if w > 0.0 && kind[j].is_boundary() {
                            // No slip (Morris, Fox & Zhu 1997): the boundary particle carries
                            // the ghost velocity v_j - (d_j / d_i)(v_i - v_j), the linear profile
                            // continued through the wall; d_i is i's distance from the wall
                            // (at least half a spacing), d_j the boundary particle's depth.
                            let n = normal[j];
                            let d_i = (-(d[0] * n[0] + d[1] * n[1]) - depth[j]).max(d_min);
                            w *= 1.0 + depth[j] / d_i;
                        }
                        lap[0] += (v0[j][0] - vi[0]) * w;
                        lap[1] += (v0[j][1] - vi[1]) * w;
                    }
                }
                if fluid {
                    let v = [vi[0] + h * (nu_c * lap[0] + g[0]), vi[1] + h * (nu_c * lap[1] + g[1])];
                    ([xi[0] + h * v[0], xi[1] + h * v[1]], v, n_now)
                } else {
                    ([xi[0] + h * vi[0], xi[1] + h * vi[1]], vi, n_now)
                }
            })
            .collect();
        let n_now: Vec<f64> = explicit.iter().map(|e| e.2).collect();
        let (mut xs, vs): (Vec<[f64; 2]>, Vec<[f64; 2]>) = explicit.into_iter().map(|e| (e.0, e.1)).unzip();
        // The membrane's particles go where the membrane is at the end of the sub-step.
        for &(i, x) in &self.moving {
            xs[i] = x;
        }
        acc.area = (0..n)
            .filter(|&i| kind[i].is_fluid() && n_now[i] > 0.0)
            .map(|i| prm.l0 * prm.l0 * k.n0 / n_now[i])
            .sum();
        acc.stages.explicit += t.elapsed().as_secs_f64();

        // 3. Collisions at x*.
        let t = Instant::now();
        let cd2 = (prm.collision_distance * prm.l0).powi(2);
        let half = 0.5 * (1.0 + prm.restitution);
        let collided: Vec<([f64; 2], [f64; 2], u32)> = (0..n)
            .into_par_iter()
            .with_min_len(CHUNK)
            .map(|i| {
                if !kind[i].moves_with_flow() {
                    return (xs[i], vs[i], 0);
                }
                let mut v = vs[i];
                let mut hits = 0;
                for &j in nb.near(i) {
                    let j = j as usize;
                    let d = domain.delta(xs[i], xs[j]);
                    let r2 = d[0] * d[0] + d[1] * d[1];
                    if r2 < cd2 && r2 > 0.0 {
                        let r = r2.sqrt();
                        let e = [d[0] / r, d[1] / r];
                        let approach = (v[0] - vs[j][0]) * e[0] + (v[1] - vs[j][1]) * e[1];
                        if approach > 0.0 {
                            v[0] -= half * approach * e[0];
                            v[1] -= half * approach * e[1];
                            hits += 1;
                        }
                    }
                }
                let x = [xs[i][0] + h * (v[0] - vs[i][0]), xs[i][1] + h * (v[1] - vs[i][1])];
                (x, v, hits)
            })
            .collect();
        acc.collisions += collided.iter().map(|c| c.2).sum::<u32>();
        let (xs, vs): (Vec<[f64; 2]>, Vec<[f64; 2]>) = collided.into_iter().map(|c| (c.0, c.1)).unzip();
        acc.stages.collision += t.elapsed().as_secs_f64();

        // 4. Number density at x*; free surface.
        let tn = Instant::now();
        if 2.0 * nb.max_drift(&xs, &domain) > NEIGHBOUR_SKIN * prm.l0 {
            self.neighbours(&xs, &mut nb)?;
        }
        acc.stages.neighbours += tn.elapsed().as_secs_f64();
        let t = Instant::now();
        // Which particles may carry a pressure: the pressure-solving kinds, and a membrane
        // column's dummies that stand beside the fluid of a higher column (a steep edge).
        let mut capable: Vec<bool> = kind.iter().map(|k| k.solves_pressure()).collect();
        if let Some(b) = &self.interface {
            b.side_walls(&xs, &mut capable);
        }
        // n* with its own radius: the near lists (r_e plus the skin) if that is enough, else the
        // full lists (the largest radius plus the skin).
        let re_star = prm.re_density * prm.l0;
        let n0_star = self.n0_star;
        let wide = re_star > k.re;
        let star: Vec<(f64, f64)> = (0..n)
            .into_par_iter()
            .with_min_len(CHUNK)
            .map(|i| {
                if !capable[i] {
                    return (0.0, f64::INFINITY);
                }
                let (mut ns, mut rmin2) = (0.0, f64::INFINITY);
                let fluid = kind[i].moves_with_flow();
                for &j in if wide { nb.of(i) } else { nb.near(i) } {
                    let d = domain.delta(xs[i], xs[j as usize]);
                    let r2 = d[0] * d[0] + d[1] * d[1];
                    if fluid {
                        rmin2 = rmin2.min(r2);
                    }
                    if !beyond(r2, re_star) {
                        ns += weight(r2.sqrt(), re_star);
                    }
                }
                (ns, rmin2)
            })
            .collect();
        let n_star: Vec<f64> = star.iter().map(|s| s.0).collect();
        let rmin2 = star.iter().map(|s| s.1).fold(f64::INFINITY, f64::min);
        acc.min_distance = acc.min_distance.min(rmin2.sqrt() / prm.l0);
        let threshold = prm.beta * n0_star;
        let surface = prm.free_surface;
        // In a sealed fluid a boundary particle carries a pressure only with a fluid particle
        // within the Laplacian radius: the floor under a dry membrane, and the dry membrane on
        // it, would otherwise carry the fluid's pressure out by diffusion (and onto the dry
        // nodes' loads). The others enter the equation as dummies do. With a free surface such
        // particles get p = 0 from their low density, as before.
        let re_lap2 = k.re_lap * k.re_lap;
        let pressured: Vec<bool> = (0..n)
            .into_par_iter()
            .with_min_len(CHUNK)
            .map(|i| {
                if !capable[i] {
                    return false;
                }
                if surface || kind[i].moves_with_flow() {
                    return true;
                }
                nb.of(i).iter().any(|&j| {
                    let j = j as usize;
                    let d = domain.delta(xs[i], xs[j]);
                    kind[j].moves_with_flow() && d[0] * d[0] + d[1] * d[1] < re_lap2
                })
            })
            .collect();
        let dirichlet: Vec<bool> = (0..n)
            .map(|i| surface && pressured[i] && n_star[i] < threshold)
            .collect();
        acc.free_surface = (0..n).filter(|&i| dirichlet[i] && kind[i].is_fluid()).count();

        // 5. The pressure equation over the pressure-carrying, non-surface particles, numbered
        //    in cell order within the two halves and the separator of `dissect`.
        const NONE: u32 = u32::MAX;
        let mut unknown_of = vec![NONE; n];
        let candidates: Vec<u32> = nb
            .order
            .iter()
            .copied()
            .filter(|&i| pressured[i as usize] && !dirichlet[i as usize])
            .collect();
        let (unknowns, split) = dissect(&candidates, &xs, k.re_lap, domain.periodic_x.is_some());
        for (u, &i) in unknowns.iter().enumerate() {
            unknown_of[i as usize] = u as u32;
        }
        let shift = prm.rho * prm.compressibility / (h * h);
        let scheme = &self.scheme;
        let ghosts = scheme.ghost_dummies();
        let rho_g = [prm.rho * g[0], prm.rho * g[1]];
        // The matrix, built by fixed chunks of unknowns: per chunk the rows' columns and values
        // (each row sorted by column), whether each row touches the free surface, its ghost term.
        const ROWS: usize = 256;
        /// Row lengths, columns, values, touches-the-surface flags, ghost terms of a chunk.
        type Chunk = (Vec<u32>, Vec<u32>, Vec<f64>, Vec<bool>, Vec<f64>);
        let chunks: Vec<Chunk> = unknowns
            .par_chunks(ROWS)
            .map(|chunk| {
                let cap = chunk.iter().map(|&i| nb.of(i as usize).len() + 1).sum();
                let (mut len, mut cols, mut vals) = (
                    Vec::with_capacity(chunk.len()),
                    Vec::with_capacity(cap),
                    Vec::with_capacity(cap),
                );
                let (mut touches, mut ghost) = (Vec::with_capacity(chunk.len()), Vec::with_capacity(chunk.len()));
                let mut row: Vec<(u32, f64)> = Vec::with_capacity(64);
                for &i in chunk {
                    let i = i as usize;
                    row.clear();
                    let mut diag = shift;
                    let mut touches_surface = false;
                    let mut gh = 0.0;
                    for &j in nb.of(i) {
                        let j = j as usize;
                        let carries = pressured[j];
                        if !carries && !ghosts {
                            continue;
                        }
                        let d = domain.delta(xs[i], xs[j]);
                        let r2 = d[0] * d[0] + d[1] * d[1];
                        if beyond(r2, k.re_lap) {
                            continue;
                        }
                        let a = scheme.laplacian_weight(r2.sqrt(), &k);
                        if a == 0.0 {
                            continue;
                        }
                        if !carries {
                            gh += a * (rho_g[0] * d[0] + rho_g[1] * d[1]);
                            continue;
                        }
                        diag += a;
                        if unknown_of[j] == NONE {
                            touches_surface = true;
                        } else {
                            row.push((unknown_of[j], -a));
                        }
                    }
                    row.push((unknown_of[i], diag));
                    // Nearly sorted already (neighbours come cell by cell, unknowns are numbered
                    // in cell order): a cheap insertion sort.
                    for a in 1..row.len() {
                        let mut b = a;
                        while b > 0 && row[b - 1].0 > row[b].0 {
                            row.swap(b - 1, b);
                            b -= 1;
                        }
                    }
                    len.push(row.len() as u32);
                    cols.extend(row.iter().map(|e| e.0));
                    vals.extend(row.iter().map(|e| e.1));
                    touches.push(touches_surface);
                    ghost.push(gh);
                }
                (len, cols, vals, touches, ghost)
            })
            .collect();
        let nnz: usize = chunks.iter().map(|c| c.1.len()).sum();
        let (mut row_start, mut col, mut val) = (
            Vec::with_capacity(unknowns.len() + 1),
            Vec::with_capacity(nnz),
            Vec::with_capacity(nnz),
        );
        let (mut touches, mut ghost) = (Vec::with_capacity(unknowns.len()), Vec::with_capacity(unknowns.len()));
        row_start.push(0);
        for (len, cols, vals, t, g) in chunks {
            for l in len {
                let last = *row_start.last().unwrap_or(&0);
                row_start.push(last + l as usize);
            }
            col.extend_from_slice(&cols);
            val.extend_from_slice(&vals);
            touches.extend_from_slice(&t);
            ghost.extend_from_slice(&g);
        }
        let mut a = Csr::from_parts(unknowns.len(), row_start, col, val)
            .map_err(|e| FluidError::Invalid(format!("step {step}: the pressure matrix is malformed: {e}")))?;
        let input = SourceInput {
            kind,
            pos: &xs,
            vel: &vs,
            n_star: &n_star,
            n0_star,
            n_now: &n_now,
            nb: &nb,
            domain: &domain,
            reference: &k,
            params: prm,
            dt: h,
        };
        let mut b: Vec<f64> = unknowns
            .par_iter()
            .zip(ghost.par_iter())
            .with_min_len(CHUNK)
            .map(|(&i, &gh)| scheme.source(i as usize, &input) + gh)
            .collect();
        if let Some(u) = b.iter().position(|v| !v.is_finite()) {
            let index = unknowns[u] as usize;
            return Err(FluidError::NonFinite {
                step,
                index,
                id: self.particles.id[index],
                kind: kind[index],
                quantity: "pressure source",
            });
        }
        // Without a free surface the pressure is fixed only up to a constant per region.
        let regions = if surface {
            if prm.compressibility == 0.0 {
                self.check_determined(step, &a, &touches, &unknowns)?;
            }
            None
        } else {
            Some(seal(&mut a, &mut b, &unknowns, &self.particles.id))
        };
        acc.stages.assemble += t.elapsed().as_secs_f64();

        let t = Instant::now();
        let mut p: Vec<f64> = unknowns.iter().map(|&i| self.particles.pressure[i as usize]).collect();
        let opts = SolveOptions::new(prm.tolerance, prm.max_iterations).preconditioner(prm.preconditioner);
        let rep = pcg(&a, &b, &mut p, &opts, split);
        acc.iterations += rep.iterations;
        acc.max_iterations = acc.max_iterations.max(rep.iterations);
        acc.residual = acc.residual.max(rep.residual);
        acc.unknowns = unknowns.len();
        if !rep.converged {
            return Err(FluidError::PpeNotConverged {
                step,
                iterations: rep.iterations,
                residual: rep.residual,
                tolerance: prm.tolerance,
                unknowns: unknowns.len(),
            });
        }
        let mut pressure = vec![0.0; n];
        match &regions {
            // Negative pressures are clipped at a free surface (tensile instability), kept in
            // an enclosed fluid, whose level is arbitrary: zero mean per region.
            None => {
                for (u, &i) in unknowns.iter().enumerate() {
                    pressure[i as usize] = p[u].max(0.0);
                }
            }
            Some((region, count)) => {
                let (mut sum, mut cnt) = (vec![0.0; *count], vec![0usize; *count]);
                for (u, &r) in region.iter().enumerate() {
                    sum[r as usize] += p[u];
                    cnt[r as usize] += 1;
                }
                for (u, &i) in unknowns.iter().enumerate() {
                    let r = region[u] as usize;
                    pressure[i as usize] = p[u] - sum[r] / cnt[r] as f64;
                }
            }
        }
        acc.stages.solve += t.elapsed().as_secs_f64();

        // 6. Gradient and correction.
        let t = Instant::now();
        let pmin: Vec<f64> = (0..n)
            .into_par_iter()
            .with_min_len(CHUNK)
            .map(|i| {
                let mut m = pressure[i];
                if pressured[i] {
                    for &j in nb.near(i) {
                        let j = j as usize;
                        if pressured[j] && pressure[j] < m {
                            let d = domain.delta(xs[i], xs[j]);
                            if d[0] * d[0] + d[1] * d[1] < k.re * k.re {
                                m = pressure[j];
                            }
                        }
                    }
                }
                m
            })
            .collect();
        let c_grad = D / k.n0;
        let corrected = scheme.corrected_gradient();
        // Below this smallest eigenvalue of M (a quarter of the lattice value n0/d) the
        // neighbourhood is too one-sided or sparse to invert: the plain gradient is used.
        let min_moment = 0.25 * k.n0 / D;
        let (h_rho, h2_rho) = (h / prm.rho, h * h / prm.rho);
        let corrected: Vec<([f64; 2], [f64; 2])> = (0..n)
            .into_par_iter()
            .with_min_len(CHUNK)
            .map(|i| {
                if !kind[i].moves_with_flow() {
                    return (xs[i], vs[i]);
                }
                // <grad p>_i = d/n0 sum_j (p_j - p_min,i) x_ij w / r^2, split into the consistent
                // part (p_j - p_i) and the stabilising part (p_i - p_min,i).
                let mut gp = [0.0, 0.0];
                let mut s0 = [0.0, 0.0];
                let mut m = [0.0; 3]; // xx, xy, yy
                for &j in nb.near(i) {
                    let j = j as usize;
                    if !pressured[j] {
                        continue;
                    }
                    let d = domain.delta(xs[i], xs[j]);
                    let r2 = d[0] * d[0] + d[1] * d[1];
                    if beyond(r2, k.re) {
                        continue;
                    }
                    let w = weight(r2.sqrt(), k.re);
                    if w > 0.0 {
                        let q = w / r2;
                        let f = (pressure[j] - pressure[i]) * q;
                        gp[0] += f * d[0];
                        gp[1] += f * d[1];
                        s0[0] += q * d[0];
                        s0[1] += q * d[1];
                        m[0] += q * d[0] * d[0];
                        m[1] += q * d[0] * d[1];
                        m[2] += q * d[1] * d[1];
                    }
                }
                let stab = pressure[i] - pmin[i];
                let consistent = match corrected.then(|| invert_moments(m, min_moment)).flatten() {
                    Some(inv) => [inv[0] * gp[0] + inv[1] * gp[1], inv[1] * gp[0] + inv[2] * gp[1]],
                    None => [c_grad * gp[0], c_grad * gp[1]],
                };
                gp = [
                    consistent[0] + c_grad * stab * s0[0],
                    consistent[1] + c_grad * stab * s0[1],
                ];
                let mut x = [xs[i][0] - h2_rho * gp[0], xs[i][1] - h2_rho * gp[1]];
                domain.wrap(&mut x);
                ([x[0], x[1]], [vs[i][0] - h_rho * gp[0], vs[i][1] - h_rho * gp[1]])
            })
            .collect();
        let mut bad = None;
        for (i, (x, v)) in corrected.iter().enumerate() {
            if !(x[0].is_finite() && x[1].is_finite()) {
                bad = Some((i, "position"));
            } else if !(v[0].is_finite() && v[1].is_finite()) {
                bad = Some((i, "velocity"));
            }
            if bad.is_some() {
                break;
            }
        }
        if let Some((index, quantity)) = bad {
            return Err(FluidError::NonFinite {
                step,
                index,
                id: self.particles.id[index],
                kind: kind[index],
                quantity,
            });
        }
        let pt = &mut self.particles;
        for (i, (x, v)) in corrected.into_iter().enumerate() {
            pt.position[i] = x;
            pt.velocity[i] = v;
        }
        pt.pressure = pressure;
        let contact = prm.collision_distance * prm.l0;
        for (v, &(hinge, hinge_v)) in self.valves.iter_mut().zip(&self.hinges_sub) {
            v.constrain(h, hinge, hinge_v, &domain, pt);
            acc.collisions += v.contact(h, hinge, hinge_v, contact, prm.restitution, &domain, pt);
        }
        acc.stages.correct += t.elapsed().as_secs_f64();
        acc.substeps += 1;
        self.time += h;
        self.nb_buf = nb;
        self.pressured = pressured;
        Ok(())
    }

    /// With no compressibility, every connected region of unknowns must touch the free surface.
    fn check_determined(&self, step: u64, a: &Csr, touches: &[bool], unknowns: &[u32]) -> Result<(), FluidError> {
        let mut reached: Vec<bool> = touches.to_vec();
        let mut queue: Vec<usize> = (0..a.n()).filter(|&u| reached[u]).collect();
        while let Some(u) = queue.pop() {
            for e in a.row(u) {
                let v = a.cols()[e] as usize;
                if !reached[v] {
                    reached[v] = true;
                    queue.push(v);
                }
            }
        }
        let missing: Vec<usize> = (0..a.n()).filter(|&u| !reached[u]).collect();
        if let Some(&u) = missing.first() {
            let index = unknowns[u] as usize;
            return Err(FluidError::NoFreeSurface {
                step,
                particles: missing.len(),
                index,
                id: self.particles.id[index],
            });
        }
        Ok(())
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
            loads: self.loads.clone(),
            eta: self.eta.clone(),
            valves: self.valves.iter().map(|v| v.state()).collect(),
            hinges: self.hinges.clone(),
        }
    }

    fn restore(&mut self, state: &FluidState) {
        self.time = state.time;
        self.steps = state.steps;
        self.particles = state.particles.clone();
        self.loads = state.loads.clone();
        self.eta.clone_from(&state.eta);
        self.eta_end.clone_from(&state.eta);
        for (v, &s) in self.valves.iter_mut().zip(&state.valves) {
            v.set_state(s);
        }
        self.hinges.clone_from(&state.hinges);
        self.hinges_end.clone_from(&state.hinges);
        self.boundary_end.clear();
    }

    fn valve_angles(&self) -> Vec<f64> {
        self.valves.iter().map(|v| v.angle).collect()
    }

    fn interface_nodes(&self) -> usize {
        self.interface.as_ref().map_or(0, |b| b.spec.nodes())
    }

    fn set_interface(&mut self, eta: &[f64], eta_t: &[f64]) -> Result<(), FluidError> {
        let Some(b) = &self.interface else {
            return Err(FluidError::Invalid("this fluid is not coupled to a membrane".into()));
        };
        let n = b.spec.nodes();
        if eta.len() != n || eta_t.len() != n {
            return Err(FluidError::Invalid(format!(
                "the membrane boundary has {} and {} values, the interface {n} nodes",
                eta.len(),
                eta_t.len()
            )));
        }
        let step = self.steps + 1;
        for (q, v) in [("eta", eta), ("eta_t", eta_t)] {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(FluidError::Invalid(format!(
                    "step {step}: the membrane's {q} is not finite at node {i} (x = {})",
                    i as f64 * b.spec.length / b.spec.elements as f64
                )));
            }
        }
        if let Some((rise, a, c)) = b.too_steep(eta) {
            return Err(FluidError::Invalid(format!(
                "step {step}: the membrane rises by {rise:.2} spacings between the particle columns at x = {a:.6} and \
                 x = {c:.6}, more than the {} its columns were built for; set fluid.membrane_rise to at least {:.0}",
                b.stack - 1,
                (rise - b.layers() as f64 + 1.0 - 1e-6).ceil()
            )));
        }
        self.boundary_end = b.place(eta, eta_t);
        self.eta_end = eta.to_vec();
        for (end, v) in self.hinges_end.iter_mut().zip(&self.valves) {
            *end = [
                v.hinge_x,
                Valve::pivot_below(b.spec.interpolate(eta, v.hinge_x).0, self.params.l0),
            ];
        }
        Ok(())
    }

    fn loads(&self) -> (&[f64], &[f64]) {
        (&self.loads[0], &self.loads[1])
    }
}

impl<S: Scheme> Mps<S> {
    fn step_on_pool(&mut self, dt: f64) -> Result<StepDiagnostics, FluidError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(FluidError::Invalid(format!(
                "the step must be positive and finite, got {dt}"
            )));
        }
        let prm = self.params.clone();
        let step = self.steps + 1;
        let mut acc = Accum {
            min_distance: f64::INFINITY,
            ..Default::default()
        };
        let t_start = self.time;
        let t_end = self.time + dt;
        let mut remaining = dt;
        let x_start: Vec<[f64; 2]> = match prm.flux_section {
            Some(_) => self.particles.position.clone(),
            None => Vec::new(),
        };
        // The membrane moves from where it is to where the coming step ends, at eta_t.
        let start: Vec<[f64; 2]> = self.boundary_end.iter().map(|b| self.particles.position[b.0]).collect();
        for &(i, _, v, normal, depth) in &self.boundary_end {
            let pt = &mut self.particles;
            (pt.velocity[i], pt.normal[i], pt.depth[i]) = (v, normal, depth);
        }
        loop {
            let fastest = self.fastest();
            let h = if prm.adaptive_dt {
                let h = adaptive_substep(
                    remaining,
                    &Limits::new(prm.l0, prm.rho, prm.mu, prm.courant, fastest.speed),
                );
                if acc.substeps as f64 + remaining / h > MAX_SUBSTEPS as f64 + 0.5 {
                    return Err(FluidError::Runaway {
                        step,
                        index: fastest.index,
                        id: self.particles.id.get(fastest.index).copied().unwrap_or(0),
                        speed: fastest.speed,
                        max: MAX_SUBSTEPS,
                    });
                }
                h
            } else {
                let id = self.particles.id.get(fastest.index).copied().unwrap_or(0);
                check_fixed(step, dt, prm.l0, prm.rho, prm.mu, prm.courant, fastest, id)?;
                dt
            };
            acc.courant = acc.courant.max(h * fastest.speed / prm.l0);
            let f = ((self.time + h - t_start) / dt).min(1.0);
            self.moving.clear();
            for (b, x0) in self.boundary_end.iter().zip(&start) {
                self.moving
                    .push((b.0, [x0[0] + f * (b.1[0] - x0[0]), x0[1] + f * (b.1[1] - x0[1])]));
            }
            self.hinges_sub.clear();
            for (a, b) in self.hinges.iter().zip(&self.hinges_end) {
                let v = [(b[0] - a[0]) / dt, (b[1] - a[1]) / dt];
                self.hinges_sub
                    .push(([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])], v));
            }
            self.substep(h, &mut acc)?;
            remaining -= h;
            if !prm.adaptive_dt || remaining <= 1e-12 * dt {
                break;
            }
        }
        self.time = t_end;
        self.steps = step;
        if !self.boundary_end.is_empty() {
            self.eta.clone_from(&self.eta_end);
        }
        self.boundary_end.clear();
        self.moving.clear();
        self.hinges.clone_from(&self.hinges_end);
        if self.interface.is_some() {
            self.loads = self.membrane_loads();
        }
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
            flux: self.flux(&x_start),
            mean_vx: self.mean_vx(),
            stages: acc.stages,
        })
    }

    /// Net fluid area that crossed the flux section towards +x since the positions `from`
    /// (a particle moves less than half a period in a step).
    fn flux(&self, from: &[[f64; 2]]) -> f64 {
        let Some(xs) = self.params.flux_section else {
            return 0.0;
        };
        let p = &self.particles;
        let period = self.domain.periodic_x.map(|[a, b]| b - a);
        let mut net = 0i64;
        for i in (0..p.len()).filter(|&i| p.kind[i].is_fluid()) {
            let d = self.domain.delta(from[i], p.position[i])[0];
            // distance past the section before the step, in [0, period) if periodic
            let a = match period {
                Some(l) => (from[i][0] - xs).rem_euclid(l),
                None => from[i][0] - xs,
            };
            let b = a + d;
            net += match period {
                Some(l) => (b >= l) as i64 - (b < 0.0) as i64,
                None => (a < 0.0 && b >= 0.0) as i64 - (a >= 0.0 && b < 0.0) as i64,
            };
        }
        net as f64 * self.params.l0 * self.params.l0
    }

    fn mean_vx(&self) -> f64 {
        let p = &self.particles;
        let (sum, count) = (0..p.len())
            .filter(|&i| p.kind[i].is_fluid())
            .fold((0.0, 0usize), |(s, c), i| (s + p.velocity[i][0], c + 1));
        sum / count.max(1) as f64
    }

    fn kinetic_energy(&self) -> f64 {
        let p = &self.particles;
        let m = self.particle_mass();
        (0..p.len())
            .filter(|&i| p.kind[i].is_fluid())
            .map(|i| 0.5 * m * (p.velocity[i][0].powi(2) + p.velocity[i][1].powi(2)))
            .sum()
    }

    /// The loads on the membrane's nodes from the state just reached (see [`crate::interface`]):
    /// per column the pressure at the interface, p_c + rho g . n d (the membrane particle's
    /// pressure carried hydrostatically over its depth d to the interface), and the viscous
    /// load mu eta_x (dv_y/dx - dv_x/dy) (physics.md eq. 8), the velocity gradient from the
    /// fluid and membrane particles within r_e of the membrane particle, with the moment
    /// matrix (exact for a linear velocity); then projected onto the nodes.
    ///
    /// Only wet columns take part: eta > 0 there and the membrane particle carried a pressure
    /// (it had fluid within the Laplacian radius). A node gets the projection of the wet
    /// columns in its hat's support, and exactly 0 where eta = 0 (dry: the membrane solver
    /// holds it on the floor) or where no column of its support is wet.
    fn membrane_loads(&self) -> [Vec<f64>; 2] {
        let Some(b) = &self.interface else {
            return [Vec::new(), Vec::new()];
        };
        let (p, prm, k, domain) = (&self.particles, &self.params, &self.reference, &self.domain);
        let g = prm.gravity;
        let min_moment = 0.25 * k.n0 / D;
        let wet: Vec<bool> = b
            .first
            .iter()
            .zip(&b.columns)
            .map(|(&i, &x)| self.pressured.get(i).copied().unwrap_or(false) && b.spec.interpolate(&self.eta, x).0 > 0.0)
            .collect();
        let cols: Vec<(f64, f64)> = b
            .first
            .iter()
            .map(|&i| {
                let (n, d) = (p.normal[i], p.depth[i]);
                let f_p = p.pressure[i] + prm.rho * (g[0] * n[0] + g[1] * n[1]) * d;
                if prm.mu == 0.0 {
                    return (f_p, 0.0);
                }
                let (mut gx, mut gy, mut m) = ([0.0; 2], [0.0; 2], [0.0; 3]);
                let (xi, vi) = (p.position[i], p.velocity[i]);
                for &j in self.nb_buf.near(i) {
                    let j = j as usize;
                    if !(p.kind[j].is_fluid() || p.kind[j] == Kind::Membrane) {
                        continue;
                    }
                    let dd = domain.delta(xi, p.position[j]);
                    let r2 = dd[0] * dd[0] + dd[1] * dd[1];
                    let w = weight(r2.sqrt(), k.re);
                    if w > 0.0 {
                        let q = w / r2;
                        let (du, dv) = (p.velocity[j][0] - vi[0], p.velocity[j][1] - vi[1]);
                        gx[0] += q * du * dd[0];
                        gx[1] += q * du * dd[1];
                        gy[0] += q * dv * dd[0];
                        gy[1] += q * dv * dd[1];
                        m[0] += q * dd[0] * dd[0];
                        m[1] += q * dd[0] * dd[1];
                        m[2] += q * dd[1] * dd[1];
                    }
                }
                let Some(inv) = invert_moments(m, min_moment) else {
                    return (f_p, 0.0);
                };
                let dvx_dy = inv[1] * gx[0] + inv[2] * gx[1];
                let dvy_dx = inv[0] * gy[0] + inv[1] * gy[1];
                let slope = -n[0] / n[1];
                (f_p, prm.mu * slope * (dvy_dx - dvx_dy))
            })
            .collect();
        let mut out = [vec![0.0; b.spec.nodes()], vec![0.0; b.spec.nodes()]];
        for (q, o) in out.iter_mut().enumerate() {
            let v: Vec<f64> = cols.iter().map(|c| if q == 0 { c.0 } else { c.1 }).collect();
            let cells: Vec<(f64, f64, f64)> = b
                .cells(&v)
                .into_iter()
                .zip(&wet)
                .filter(|c| *c.1)
                .map(|c| c.0)
                .collect();
            b.spec.project(&cells, o);
            for (f, &e) in o.iter_mut().zip(&self.eta) {
                if e <= 0.0 {
                    *f = 0.0;
                }
            }
        }
        out
    }
}

/// Make the pressure system of an enclosed fluid (no free surface) regular: per connected
/// region of unknowns, remove the mean of the source (the compatibility condition of the
/// Neumann problem: the enclosure's volume is fixed, so the fluid cannot compress as a whole)
/// and pin the unknown of the smallest particle id to zero, as a Dirichlet row that keeps the
/// matrix symmetric. With the mean removed, the pinned row's equation is implied by the others,
/// so the pin only picks the constant. Returns each unknown's region and the region count.
fn seal(a: &mut Csr, b: &mut [f64], unknowns: &[u32], id: &[u32]) -> (Vec<u32>, usize) {
    const NONE: u32 = u32::MAX;
    let n = a.n();
    let mut region = vec![NONE; n];
    let mut count = 0usize;
    let mut stack = Vec::new();
    for s in 0..n {
        if region[s] != NONE {
            continue;
        }
        region[s] = count as u32;
        stack.push(s);
        while let Some(u) = stack.pop() {
            for e in a.row(u) {
                let v = a.cols()[e] as usize;
                if region[v] == NONE {
                    region[v] = count as u32;
                    stack.push(v);
                }
            }
        }
        count += 1;
    }
    let (mut sum, mut cnt) = (vec![0.0; count], vec![0usize; count]);
    let mut pin = vec![usize::MAX; count];
    for u in 0..n {
        let r = region[u] as usize;
        sum[r] += b[u];
        cnt[r] += 1;
        if pin[r] == usize::MAX || id[unknowns[u] as usize] < id[unknowns[pin[r]] as usize] {
            pin[r] = u;
        }
    }
    let mut pinned = vec![false; n];
    for &u in &pin {
        pinned[u] = true;
    }
    for u in 0..n {
        b[u] = if pinned[u] {
            0.0
        } else {
            b[u] - sum[region[u] as usize] / cnt[region[u] as usize] as f64
        };
        for e in a.row(u) {
            let v = a.cols()[e] as usize;
            if v != u && (pinned[u] || pinned[v]) {
                a.vals_mut()[e] = 0.0;
            }
        }
    }
    (region, count)
}

/// Below this many unknowns the pressure system is not split (one sequential factor).
const DISSECT_MIN: usize = 512;

/// One level of nested dissection of the unknowns `cand` (particle indices, in cell order) for
/// parallel triangular sweeps: split along the longer extent of the cloud (along y only if periodic in
/// x) at the median coordinate; particles within `reach` / 2 of the cut form the separator, so
/// that no particle of one half is within `reach` (the Laplacian radius: no matrix entry) of
/// one of the other. Returns the unknowns ordered [half 0, half 1, separator], each in cell
/// order, and the halves' sizes. Depends on the positions only, never on threads.
fn dissect(cand: &[u32], pos: &[[f64; 2]], reach: f64, periodic_x: bool) -> (Vec<u32>, [usize; 2]) {
    if cand.len() < DISSECT_MIN {
        return (cand.to_vec(), [0, 0]);
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for &i in cand {
        let p = pos[i as usize];
        for a in 0..2 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let axis = if !periodic_x && hi[0] - lo[0] > hi[1] - lo[1] {
        0
    } else {
        1
    };
    let mut c: Vec<f64> = cand.iter().map(|&i| pos[i as usize][axis]).collect();
    let mid = c.len() / 2;
    let (_, &mut cut, _) = c.select_nth_unstable_by(mid, f64::total_cmp);
    let half = 0.5 * reach * (1.0 + 1e-6); // a margin over rounding (the split is checked too)
    let (mut h0, mut h1, mut sep) = (Vec::new(), Vec::new(), Vec::new());
    for &i in cand {
        let x = pos[i as usize][axis];
        if x <= cut - half {
            h0.push(i);
        } else if x >= cut + half {
            h1.push(i);
        } else {
            sep.push(i);
        }
    }
    let split = [h0.len(), h1.len()];
    h0.extend_from_slice(&h1);
    h0.extend_from_slice(&sep);
    (h0, split)
}

/// The inverse of the symmetric 2x2 moment matrix [xx, xy, yy], if its smaller eigenvalue is
/// at least `min`.
pub(crate) fn invert_moments(m: [f64; 3], min: f64) -> Option<[f64; 3]> {
    let (a, b, c) = (m[0], m[1], m[2]);
    let half_tr = 0.5 * (a + c);
    let disc = (0.25 * (a - c) * (a - c) + b * b).sqrt();
    if half_tr - disc < min {
        return None;
    }
    let det = a * c - b * b;
    Some([c / det, -b / det, a / det])
}
