//! Stage 4: the number density n* at x*, who carries a pressure, and the free surface.

use super::Frame;
use crate::cells::{task_len, Neighbours};
use crate::kernel::{beyond, weight};
use rayon::prelude::*;

/// Which particles enter the pressure equation, and how.
pub(crate) struct Surface {
    /// n* with the number-density radius (0 for particles that carry no pressure).
    pub n_star: Vec<f64>,
    /// Whether each particle carries a pressure.
    pub pressured: Vec<bool>,
    /// Whether it is on the free surface: p = 0 (Dirichlet).
    pub dirichlet: Vec<bool>,
    /// The closest distance from a fluid particle to any other, in spacings.
    pub min_distance: f64,
    /// Fluid particles on the free surface.
    pub free_surface: usize,
}

/// `capable`: the particles that may carry a pressure (the pressure-solving kinds, and the
/// membrane's dummies beside a higher column's fluid). Those with n* < beta n0* are on the free
/// surface, unless the fluid has none. In a sealed fluid a boundary particle carries a pressure
/// only with a fluid particle within the Laplacian radius: the floor under a dry membrane, and
/// the dry membrane on it, would otherwise carry the fluid's pressure out by diffusion (and onto
/// the dry nodes' loads); the others enter the equation as dummies do.
pub(super) fn density_and_surface(
    f: &Frame,
    nb: &Neighbours,
    xs: &[[f64; 2]],
    capable: &[bool],
    n0_star: f64,
) -> Surface {
    let (k, prm, domain, kind) = (f.k, f.prm, f.domain, f.kind);
    let n = xs.len();
    // n* with its own radius: the near lists (r_e plus the skin) if that is enough, else the
    // full lists (the largest radius plus the skin).
    let re_star = prm.re_density * prm.l0;
    let wide = re_star > k.re;
    let star: Vec<(f64, f64)> = (0..n)
        .into_par_iter()
        .with_min_len(task_len(n))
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
    let threshold = prm.beta * n0_star;
    let surface = prm.free_surface;
    let re_lap2 = k.re_lap * k.re_lap;
    let pressured: Vec<bool> = (0..n)
        .into_par_iter()
        .with_min_len(task_len(n))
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
    let free_surface = (0..n).filter(|&i| dirichlet[i] && kind[i].is_fluid()).count();
    Surface {
        n_star,
        pressured,
        dirichlet,
        min_distance: rmin2.sqrt() / prm.l0,
        free_surface,
    }
}
