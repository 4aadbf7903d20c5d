//! `mps-hs-hl`: MPS with lower pressure noise, after Khayyer & Gotoh and Tanaka & Masunaga.
//! Four stages differ from [`super::Standard`]:
//!
//! - source (HS, Khayyer & Gotoh 2009): the time derivative of the number density at the
//!   predicted state, Dn/Dt = sum_j w'(r_ij) (x_ij . v_ij) / r_ij, w' = -r_e / r^2 (its
//!   last 4 % tapered to zero, [`crate::kernel::taper`], so that a pair crossing r_e does not
//!   make the source jump; `Reference::rate_coefficient` renormalises it if the band holds a
//!   lattice distance), so b_i = rho/(n0 h) Dn_i/Dt, mixed with the density deviation at
//!   x^n as in Tanaka & Masunaga (2010): + gamma rho/h^2 (n_i - n0)/n0, gamma = `fluid.density_weight`, which
//!   keeps the volume from drifting;
//! - Laplacian (HL, Khayyer & Gotoh 2010): kernel w'' - w'/r = 3 r_e / r^3 (2-D, tapered
//!   likewise), normalised like the standard Laplacian (the lattice sum is exact for |x|^2)
//!   rather than by 1/n0 (which overshoots by 2.1 on the lattice for r_e = 2.1, by 3/2 in the
//!   continuum limit);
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

use crate::kernel::{beyond, rate_slope, weight_hl, Reference};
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
            let vj = flow(j);
            dndt += rate_slope(r, k.re) * (d[0] * (vj[0] - vi[0]) + d[1] * (vj[1] - vi[1])) / r;
        }
        rho / (n0 * h) * k.rate_coefficient * dndt + s.params.density_weight * rho / (h * h) * (s.n_now[i] - n0) / n0
    }

    fn ghost_dummies(&self) -> bool {
        true
    }

    fn corrected_gradient(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cells::{Domain, Neighbours};
    use crate::mps::Params;
    use crate::particles::Kind;
    use schemas::fluid_scene::FluidSection;

    /// The source of particle 0 of `pos` moving at `vel`: spacing 1, no gravity, no density
    /// deviation (n = n0 everywhere), so only the density rate speaks.
    fn source_of_first(pos: &[[f64; 2]], vel: &[[f64; 2]]) -> (f64, Reference) {
        let section = FluidSection {
            spacing: 1.0,
            rho: 1.0,
            gravity: [0.0, 0.0],
            ..Default::default()
        };
        let params = Params::from_section(&section, false);
        let k = Reference::new(1.0, params.re, params.re_lap);
        let domain = Domain { periodic_x: None };
        let nb = Neighbours::build(pos, &domain, 1.5 * k.re).expect("lists");
        let kind = vec![Kind::Fluid; pos.len()];
        let n = vec![k.n0; pos.len()];
        let input = SourceInput {
            kind: &kind,
            pos,
            vel,
            n_star: &n,
            n0_star: k.n0,
            n_now: &n,
            nb: &nb,
            domain: &domain,
            reference: &k,
            params: &params,
            dt: 1.0,
        };
        (HsHl.source(0, &input), k)
    }

    #[test]
    fn the_density_rate_is_the_standard_kernel_s_for_a_linear_velocity() {
        // a full lattice around particle 0, moving at v = G x: the standard kernel's
        // Dn/Dt = -r_e sum (x . G x) / r^3 = -tr(G)/2 sum r_e / r (the lattice's symmetry)
        let g = [[0.3, -1.1], [0.7, -0.8]];
        let mut pos = vec![[0.0, 0.0]];
        for i in -3i32..=3 {
            for j in -3i32..=3 {
                if (i, j) != (0, 0) {
                    pos.push([i as f64, j as f64]);
                }
            }
        }
        let vel: Vec<[f64; 2]> = pos.iter().map(|x| [g[0][0] * x[0] + g[0][1] * x[1], g[1][0] * x[0] + g[1][1] * x[1]]).collect();
        let (b, k) = source_of_first(&pos, &vel);
        let sum: f64 = pos[1..].iter().map(|x| x[0].hypot(x[1])).filter(|&r| r < k.re).map(|r| k.re / r).sum();
        let standard = -(g[0][0] + g[1][1]) / 2.0 * sum / k.n0;
        assert!((b - standard).abs() < 1e-12 * standard.abs(), "{b} against {standard}");
    }

    #[test]
    fn a_neighbour_crossing_the_radius_changes_the_source_continuously() {
        // one neighbour coming straight at particle 0 at unit speed, just inside and just
        // outside r_e: the standard slope -r_e / r^2 would jump by 1 / (r_e n0)
        let at = |r: f64| {
            let (c, s) = (0.3f64.cos(), 0.3f64.sin());
            source_of_first(&[[0.0, 0.0], [r * c, r * s]], &[[0.0, 0.0], [-c, -s]])
        };
        let (_, k) = at(1.0);
        let eps = 1e-6 * k.re;
        let jump = (at(k.re - eps).0 - at(k.re + eps).0).abs();
        assert!(jump < 1e-5 / (k.re * k.n0), "the source jumps by {jump:e} across r_e");
        assert!(at(0.5 * k.re).0 > 0.0, "an approaching neighbour compresses");
    }
}
