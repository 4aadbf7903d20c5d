//! The numbers of a fluid section, in the solver's units.

use schemas::fluid_scene::FluidSection;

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
