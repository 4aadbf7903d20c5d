//! The peer: the dam break in salva2d 0.11 (DFSPH, f32), run as a child process of this
//! binary (`salva2d-dam-break salva`), on the project's lattice and tank.
//!
//! What it runs with, all salva2d's defaults but where the case fixes a value:
//! - `LiquidWorld::new(DFSPHSolver::new(), l0 / 2, 2.0, 1.0)`: particle radius half the
//!   spacing (salva's particle volume 0.8 (2 r)^2 is then at rest on this lattice), smoothing
//!   factor 2 as in salva's examples (cubic-spline kernel radius 2 l0), full boundary force.
//!   DFSPH's defaults: density error 5 % (`--salva-density-error` changes it), divergence
//!   error 10 %, 1..50 iterations of each.
//! - Walls as boundary particles (salva's Akinci volumes, no collider coupling): the project's
//!   own wall and dummy particles of the tank that lie within salva's kernel radius of the
//!   wall surface.
//! - Viscosity: `ArtificialViscosity` (Monaghan's), the model of salva's three that stands for
//!   a kinematic viscosity, nu = K alpha c h / 8 in 2-D (h the kernel radius, salva's alpha = 1
//!   and c = 10 m/s); K is set so that nu is the scene's mu / rho (water: 1e-6 m^2/s), for the
//!   fluid and at the walls. salva's DFSPH viscosity is a 0..1 strain-rate blend, XSPH a
//!   velocity smoothing: neither stands for water's viscosity.
//! - Sub-steps: salva 0.11's `TimestepManager` takes each `step(dt)` whole (its Courant rule
//!   is commented out), so this driver applies that rule itself: per output step, n = ceil(dt
//!   / (0.4 * 2 r / v_max)) sub-steps, clamped to salva's 1..10.

use crate::scene::{front, Case};
use crate::Error;
use fluid_node::Kind;
use nalgebra::Vector2;
use salva2d::object::interaction_groups::InteractionGroups;
use salva2d::object::{Boundary, Fluid};
use salva2d::solver::{ArtificialViscosity, DFSPHSolver};
use salva2d::LiquidWorld;

/// salva's examples' smoothing factor: kernel radius = 2 * smoothing * particle radius.
const SMOOTHING: f32 = 2.0;
/// salva's `TimestepManager` defaults: Courant coefficient, sub-steps per step.
const CFL: f64 = 0.4;
const SUBSTEPS: (u32, u32) = (1, 10);

/// What the child reports: sizes, sub-steps, and the front (T*, Z) after every output step.
#[derive(Debug, Clone, PartialEq)]
pub struct SalvaRun {
    pub fluid: usize,
    pub boundary: usize,
    pub substeps: u64,
    pub history: Vec<(f64, f64)>,
}

/// The world: fluid on the project's lattice, the tank's boundary particles near its walls.
fn world(case: &Case, density_error: f64) -> (LiquidWorld, usize, usize) {
    let l0 = case.fluid.spacing;
    let r = (0.5 * l0) as f32;
    let mut solver: DFSPHSolver = DFSPHSolver::new();
    solver.max_density_error = density_error as f32;
    let mut world = LiquidWorld::new(solver, r, SMOOTHING, 1.0);
    let kernel_radius = f64::from(world.h());
    let geometry = fluid_node::geometry::build(&case.fluid, None);
    let p = &geometry.particles;
    let at = |i: usize| Vector2::new(p.position[i][0] as f32, p.position[i][1] as f32);
    let fluid: Vec<_> = (0..p.len()).filter(|&i| p.kind[i] == Kind::Fluid).map(at).collect();
    let boundary: Vec<_> = (0..p.len())
        .filter(|&i| matches!(p.kind[i], Kind::Wall | Kind::Dummy) && p.depth[i] < kernel_radius)
        .map(at)
        .collect();
    let (nf, nb) = (fluid.len(), boundary.len());
    let mut liquid = Fluid::new(fluid, r, case.fluid.rho as f32, InteractionGroups::default());
    let mut viscosity = ArtificialViscosity::new(0.0, 0.0);
    let nu = case.fluid.mu / case.fluid.rho;
    let k = 8.0 * nu / (f64::from(viscosity.alpha) * f64::from(viscosity.speed_of_sound) * kernel_radius);
    viscosity.fluid_viscosity_coefficient = k as f32;
    viscosity.boundary_viscosity_coefficient = k as f32;
    liquid.nonpressure_forces.push(Box::new(viscosity));
    let _ = world.add_fluid(liquid);
    let _ = world.add_boundary(Boundary::new(boundary, InteractionGroups::default()));
    (world, nf, nb)
}

/// Sub-steps for the next output step `dt` under salva's Courant rule.
fn substeps(world: &LiquidWorld, r: f64, dt: f64) -> u32 {
    let v_max = world
        .fluids()
        .iter()
        .flat_map(|(_, f)| f.velocities.iter())
        .map(|v| f64::from(v.norm()))
        .fold(0.0, f64::max);
    let limit = CFL * 2.0 * r / v_max.max(f64::MIN_POSITIVE);
    ((dt / limit).ceil() as u32).clamp(SUBSTEPS.0, SUBSTEPS.1)
}

/// salva2d's default DFSPH density error (a fraction).
pub const DEFAULT_DENSITY_ERROR: f64 = 0.05;

/// Run the case in salva2d with DFSPH's `max_density_error` (a fraction; salva's default is
/// [`DEFAULT_DENSITY_ERROR`]), recording the front after every output step.
pub fn run(case: &Case, density_error: f64) -> Result<SalvaRun, Error> {
    let (mut world, fluid, boundary) = world(case, density_error);
    let (l0, a, scale, dt) = (case.fluid.spacing, case.a, case.time_scale(), case.dt);
    let g = case.fluid.gravity;
    let gravity = Vector2::new(g[0] as f32, g[1] as f32);
    let positions = |w: &LiquidWorld| -> Vec<[f64; 2]> {
        w.fluids()
            .iter()
            .flat_map(|(_, f)| f.positions.iter())
            .map(|x| [f64::from(x.x), f64::from(x.y)])
            .collect()
    };
    let mut history = vec![(0.0, front(positions(&world), l0, a))];
    let mut total = 0u64;
    for k in 1..=case.steps {
        let n = substeps(&world, 0.5 * l0, dt);
        for _ in 0..n {
            world.step((dt / f64::from(n)) as f32, &gravity);
        }
        total += u64::from(n);
        let x = positions(&world);
        if x.iter().any(|p| !p[0].is_finite() || !p[1].is_finite()) {
            return Err(Error::RunFailed(format!(
                "salva2d: a particle position is not finite after step {k} (t = {} s)",
                k as f64 * dt
            )));
        }
        history.push((k as f64 * dt * scale, front(x, l0, a)));
    }
    Ok(SalvaRun {
        fluid,
        boundary,
        substeps: total,
        history,
    })
}

impl SalvaRun {
    /// The child's report on stdout, one `key value...` per line.
    pub fn to_text(&self) -> String {
        let mut s = format!("particles {} {}\nsubsteps {}\n", self.fluid, self.boundary, self.substeps);
        for (t, z) in &self.history {
            s.push_str(&format!("front {t:e} {z:e}\n"));
        }
        s
    }

    /// Read a child's report back.
    pub fn from_text(text: &str) -> Result<Self, Error> {
        let bad = |line: &str| Error::RunFailed(format!("salva2d child: cannot read its report line `{line}`"));
        let mut run = SalvaRun {
            fluid: 0,
            boundary: 0,
            substeps: 0,
            history: Vec::new(),
        };
        for line in text.lines() {
            let w: Vec<&str> = line.split_whitespace().collect();
            match w.as_slice() {
                ["particles", f, b] => {
                    run.fluid = f.parse().map_err(|_| bad(line))?;
                    run.boundary = b.parse().map_err(|_| bad(line))?;
                }
                ["substeps", n] => run.substeps = n.parse().map_err(|_| bad(line))?,
                ["front", t, z] => run
                    .history
                    .push((t.parse().map_err(|_| bad(line))?, z.parse().map_err(|_| bad(line))?)),
                _ => return Err(bad(line)),
            }
        }
        if run.history.is_empty() {
            return Err(Error::RunFailed("salva2d child: no front in its report".into()));
        }
        Ok(run)
    }
}
