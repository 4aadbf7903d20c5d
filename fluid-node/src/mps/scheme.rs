//! What an MPS variant changes: the pressure Laplacian's kernel, the source, the wall
//! condition of the pressure equation and the normalisation of the gradient.

use super::Params;
use crate::cells::{Domain, Neighbours};
use crate::kernel::{weight, Reference};
use crate::particles::Kind;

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
