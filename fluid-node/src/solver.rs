//! The interface every fluid solver implements, its errors and saved state, and the factory.

use crate::diagnostics::StepDiagnostics;
use crate::boundary::InterfaceSpec;
use crate::particles::{Kind, Particles};
use schemas::fluid_scene::{FluidSection, FluidSolverKind};
use schemas::scene::SceneError;
use thiserror::Error;

/// A failure: names the step, and where it applies the particle (index and id) and quantity.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum FluidError {
    #[error("{0}")]
    Scene(#[from] SceneError),
    #[error("fluid: {0}")]
    Invalid(String),
    #[error("step {step}: {quantity} is not finite at particle {index} (id {id}, {kind:?})")]
    NonFinite {
        step: u64,
        index: usize,
        id: u32,
        kind: Kind,
        quantity: &'static str,
    },
    #[error("step {step}: the fluid's load {quantity} on the membrane is not finite at membrane node {node} ({value})")]
    NonFiniteLoad {
        step: u64,
        quantity: &'static str,
        node: usize,
        value: f64,
    },
    #[error("step {step}: the fluid's {quantity} is not finite ({value})")]
    NonFiniteScalar {
        step: u64,
        quantity: &'static str,
        value: f64,
    },
    #[error(
        "step {step}: the pressure solve (preconditioned CG) did not converge in {iterations} iterations: relative residual \
         {residual:e} > fluid.tolerance = {tolerance:e} ({unknowns} unknowns)"
    )]
    PpeNotConverged {
        step: u64,
        iterations: u32,
        residual: f64,
        tolerance: f64,
        unknowns: usize,
    },
    #[error(
        "step {step}: Courant limit exceeded: fluid particle {index} (id {id}) moves at {speed:.4e}, so dt = {dt:e} \
         gives dt * u / spacing = {number:.3} > fluid.courant = {limit}; the largest allowed dt now is {max_dt:.4e} \
         (or set fluid.adaptive_dt = true)"
    )]
    Courant {
        step: u64,
        index: usize,
        id: u32,
        speed: f64,
        dt: f64,
        number: f64,
        limit: f64,
        max_dt: f64,
    },
    #[error(
        "step {step}: viscous limit exceeded: dt = {dt:e} > {max_dt:.4e} = 0.2 rho spacing^2 / mu \
         (or set fluid.adaptive_dt = true)"
    )]
    Viscous { step: u64, dt: f64, max_dt: f64 },
    #[error(
        "step {step}: {particles} particles (the first: index {index}, id {id}) form a region with no free surface, \
         so their pressure is undetermined; set fluid.compressibility > 0"
    )]
    NoFreeSurface {
        step: u64,
        particles: usize,
        index: usize,
        id: u32,
    },
    #[error(
        "step {step}: adaptive stepping would need more than {max} sub-steps: fluid particle {index} (id {id}) \
         moves at {speed:.4e} (a blow-up?)"
    )]
    Runaway {
        step: u64,
        index: usize,
        id: u32,
        speed: f64,
        max: u32,
    },
    #[error("step {step}: the particles spread over too large a region for the cell list (a blow-up?)")]
    Spread { step: u64 },
}

/// Everything a solver needs to resume: a checkpoint.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FluidState {
    pub time: f64,
    pub steps: u64,
    pub particles: Particles,
    /// The membrane's loads, eta where its particles stand, and the valves.
    pub boundary: crate::boundary::BoundaryState,
}

/// A particle fluid solver. Time steps are given by the caller; with `fluid.adaptive_dt` a
/// step is split into sub-steps under the Courant and viscous limits.
pub trait FluidSolver: Send {
    /// The name used in scene files (`fluid.solver`).
    fn name(&self) -> &'static str;
    fn particles(&self) -> &Particles;
    /// Advance by `dt`.
    fn step(&mut self, dt: f64) -> Result<StepDiagnostics, FluidError>;
    fn time(&self) -> f64;
    /// Steps taken.
    fn steps(&self) -> u64;
    /// Particle spacing l0.
    fn spacing(&self) -> f64;
    /// Mass of one fluid particle per unit depth, rho l0^2.
    fn particle_mass(&self) -> f64;
    fn save(&self) -> FluidState;
    fn restore(&mut self, state: &FluidState);
    /// Where the particles stood when the neighbour lists the next step starts from were
    /// built (they are reused while no particle has moved half the skin). A checkpoint keeps
    /// these positions rather than the lists: rebuilt from them, the lists are the same.
    fn neighbour_anchor(&self) -> &[[f64; 2]];
    /// Rebuild the neighbour lists at `anchor` (a [`FluidSolver::neighbour_anchor`]).
    fn rebuild_neighbours(&mut self, anchor: &[[f64; 2]]) -> Result<(), FluidError>;
    /// Membrane nodes this fluid is bounded by (0: none).
    fn interface_nodes(&self) -> usize;
    /// Where the membrane is at the end of the coming step: eta and eta_t at its nodes. The
    /// membrane stands still in a step without one.
    fn set_interface(&mut self, eta: &[f64], eta_t: &[f64]) -> Result<(), FluidError>;
    /// The loads on the membrane's nodes after the last step: (f_p, f_v).
    fn loads(&self) -> (&[f64], &[f64]);
    /// The valves' angles (radians from hanging down), in scene order.
    fn valve_angles(&self) -> Vec<f64>;
}

/// Build the solver `section.solver` names, with its particles from the scene. `dt` is the
/// step the caller will use (checked against the limits unless `adaptive_dt`).
pub fn build(section: &FluidSection, dt: f64) -> Result<Box<dyn FluidSolver>, FluidError> {
    build_coupled(section, dt, None)
}

/// As [`build`], with the fluid bounded by a membrane if `interface` is given.
pub fn build_coupled(
    section: &FluidSection,
    dt: f64,
    interface: Option<InterfaceSpec>,
) -> Result<Box<dyn FluidSolver>, FluidError> {
    use crate::mps::{Mps, Standard};
    use crate::mps::HsHl;
    section.validate("scene")?;
    crate::check::check_fluid(section, "scene")?;
    if interface.is_none() {
        // A coupled fluid's step was checked with the scene, at the speed the membrane gives it.
        crate::speed::validate_step(section, "scene", dt)?;
    }
    Ok(match &section.solver {
        FluidSolverKind::Mps => Box::new(Mps::new(Standard, section, interface)?),
        FluidSolverKind::MpsHsHl => Box::new(Mps::new(HsHl, section, interface)?),
        other @ (FluidSolverKind::None | FluidSolverKind::Hydrostatic | FluidSolverKind::Outside(_)) => {
            return Err(FluidError::Invalid(format!(
                "fluid solver `{other}` runs no particles; expected one of {}",
                FluidSolverKind::names(&FluidSolverKind::PARTICLES)
            )))
        }
    })
}
