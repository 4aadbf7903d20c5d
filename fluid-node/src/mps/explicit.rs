//! Stage 2: viscosity and gravity, explicitly, and the number density at x^n on the way.

use super::{Frame, Motion};
use crate::cells::{task_len, Neighbours};
use crate::kernel::beyond;
use crate::particles::Particles;
use rayon::prelude::*;

/// v* = v^n + h (nu <Lap v>^n + g), x* = x^n + h v* for the particles that move with the flow;
/// the others move on with their prescribed velocity. Returns x*, v* and the number density
/// at x^n (radius r_e).
///
/// In the viscous term a boundary particle carries the no-slip ghost velocity of Morris, Fox &
/// Zhu (1997), v_j - (d_j / d_i)(v_i - v_j): the fluid's linear profile continued through the
/// wall, so that the no-slip point sits on the wall line (d_i is i's distance from the wall,
/// at least half a spacing, d_j the boundary particle's depth).
pub(super) fn explicit(f: &Frame, nb: &Neighbours, p: &Particles) -> (Motion, Vec<f64>) {
    let (k, prm, domain, kind, h) = (f.k, f.prm, f.domain, f.kind, f.h);
    let (x0, v0) = (&p.position, &p.velocity);
    let (normal, depth) = (&p.normal, &p.depth);
    let d_min = 0.5 * prm.l0;
    let nu_c = prm.mu / prm.rho * k.lap_coefficient;
    let g = prm.gravity;
    let out: Vec<([f64; 2], [f64; 2], f64)> = (0..p.len())
        .into_par_iter()
        .with_min_len(task_len(p.len()))
        .map(|i| {
            let (xi, vi) = (x0[i], v0[i]);
            let fluid = kind[i].moves_with_flow();
            let (mut n_now, mut lap) = (0.0, [0.0, 0.0]);
            let reach = if fluid { k.re.max(k.re_lap) } else { k.re };
            // The boundary needs only r_e: its near lists.
            for &j in if fluid { nb.of(i) } else { nb.near(i) } {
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
    let n_now: Vec<f64> = out.iter().map(|e| e.2).collect();
    let (x, v) = out.into_iter().map(|e| (e.0, e.1)).unzip();
    (Motion { x, v }, n_now)
}
