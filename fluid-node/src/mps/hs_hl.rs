//! `mps-hs-hl`: MPS with lower pressure noise, after Khayyer & Gotoh and Tanaka & Masunaga.
//! Four stages differ from [`super::Standard`]:
//!
//! - source (HS, Khayyer & Gotoh 2009): the exact time derivative of the number density at
//!   the predicted state, Dn/Dt = sum_j -r_e (x_ij . v_ij) / r_ij^3, so
//!   b_i = rho/(n0 h) Dn_i/Dt, mixed with the density deviation at x^n as in Tanaka &
//!   Masunaga (2010): + gamma rho/h^2 (n_i - n0)/n0, gamma = `fluid.density_weight`, which
//!   keeps the volume from drifting;
//! - Laplacian (HL, Khayyer & Gotoh 2010): kernel w'' - w'/r = 3 r_e / r^3 (2-D), normalised
//!   like the standard Laplacian (the lattice sum is exact for |x|^2) rather than by 1/n0
//!   (which overshoots by 2.1 on the lattice for r_e = 2.1, by 3/2 in the continuum limit);
//! - walls: a velocity-divergence source has no compression to lean on at a wall, so the
//!   wall carries the Neumann condition dp/dn = rho g . n: dummy particles enter the pressure
//!   Laplacian with the hydrostatic ghost pressure p_i + rho g . (x_d - x_i) (a
//!   right-hand-side term; the matrix stays symmetric). Gravity is then counted there and not
//!   again in the source: Dn/Dt uses the fluid velocities without this step's g h
//!   (fluid-fluid pairs are unaffected, g h being uniform; fluid-wall pairs see only the flow's
//!   own approach);
//! - gradient (GC, Khayyer & Gotoh 2011): the consistent part sum_j (p_j - p_i) x_ij w / r^2
//!   is normalised with the inverse moment matrix, exact for linear pressure on truncated
//!   neighbourhoods (the free surface: without it the top layer feels only about half of
//!   rho g and the column swells by a few per cent); the minimum-pressure stabilisation keeps
//!   its lattice normalisation (amplifying it too pushes surface particles outward).
//!
//! Not taken: the antisymmetric CMPS gradient (p_i + p_j) - (p_min,i + p_min,j) of Khayyer &
//! Gotoh (2008), which vanishes for a linear pressure on a full neighbourhood, so it cannot
//! hold a column of water at rest.

use crate::kernel::{beyond, weight_hl, within_cutoff, Reference};
use super::{Scheme, SourceInput};

#[derive(Debug, Clone, Copy, Default)]
pub struct HsHl;

impl Scheme for HsHl {
    fn name(&self) -> &'static str {
        "mps-hs-hl"
    }

    fn laplacian_weight(&self, r: f64, k: &Reference) -> f64 {
        k.hl_coefficient * weight_hl(r, k.re_lap)
    }

    fn source(&self, i: usize, s: &SourceInput) -> f64 {
        let k = s.reference;
        let (rho, h, n0) = (s.params.rho, s.dt, k.n0);
        let gh = [s.params.gravity[0] * h, s.params.gravity[1] * h];
        let flow = |j: usize| {
            let v = s.vel[j];
            if s.kind[j].moves_with_flow() {
                [v[0] - gh[0], v[1] - gh[1]]
            } else {
                v
            }
        };
        let (xi, vi) = (s.pos[i], flow(i));
        let mut dndt = 0.0;
        for &j in s.nb.near(i) {
            let j = j as usize;
            let d = s.domain.delta(xi, s.pos[j]);
            let r2 = d[0] * d[0] + d[1] * d[1];
            if beyond(r2, k.re) {
                continue;
            }
            let r = r2.sqrt();
            if within_cutoff(r, k.re) {
                let vj = flow(j);
                dndt -= k.re * (d[0] * (vj[0] - vi[0]) + d[1] * (vj[1] - vi[1])) / (r2 * r);
            }
        }
        rho / (n0 * h) * dndt + s.params.density_weight * rho / (h * h) * (s.n_now[i] - n0) / n0
    }

    fn ghost_dummies(&self) -> bool {
        true
    }

    fn corrected_gradient(&self) -> bool {
        true
    }
}
