//! The fluid's loads on the membrane's nodes.

use super::membrane::MembraneBoundary;
use crate::cells::{Domain, Neighbours};
use crate::kernel::{weight, Reference};
use crate::mps::correct::{invert_moments, min_moment};
use crate::mps::Params;
use crate::particles::{Kind, Particles};

/// The fluid a step left, as the loads read it.
pub struct Fluid<'a> {
    pub particles: &'a Particles,
    pub params: &'a Params,
    pub reference: &'a Reference,
    pub domain: &'a Domain,
    pub nb: &'a Neighbours,
    /// Whether each particle carried a pressure in the last sub-step.
    pub pressured: &'a [bool],
}

/// `[f_p, f_v]` at the nodes for the membrane at `eta`: per column the pressure at the
/// interface, p_c + rho g . n d (the membrane particle's pressure carried hydrostatically over
/// its depth d to the interface), and the viscous load mu eta_x (dv_y/dx - dv_x/dy)
/// (physics.md eq. 8), the velocity gradient from the fluid and membrane particles within r_e
/// of the membrane particle, with the moment matrix (exact for a linear velocity); then
/// projected onto the nodes.
///
/// Only wet columns take part: eta > 0 there and the membrane particle carried a pressure (it
/// had fluid within the Laplacian radius). A node gets the projection of the wet columns in its
/// hat's support, and exactly 0 where eta = 0 (dry: the membrane solver holds it on the floor)
/// or where no column of its support is wet.
pub fn membrane_loads(b: &MembraneBoundary, eta: &[f64], f: &Fluid) -> [Vec<f64>; 2] {
    let (p, prm, k, domain) = (f.particles, f.params, f.reference, f.domain);
    let g = prm.gravity;
    let min_moment = min_moment(k.n0);
    let wet: Vec<bool> = b
        .first
        .iter()
        .zip(&b.columns)
        .map(|(&i, &x)| f.pressured.get(i).copied().unwrap_or(false) && b.spec.interpolate(eta, x).0 > 0.0)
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
            for &j in f.nb.near(i) {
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
        for (f, &e) in o.iter_mut().zip(eta) {
            if e <= 0.0 {
                *f = 0.0;
            }
        }
    }
    out
}
