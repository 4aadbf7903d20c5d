//! Stage 6: the pressure gradient corrects the predicted state.

use super::{Frame, Motion};
use crate::cells::{task_len, Neighbours};
use crate::kernel::{beyond, weight};
use rayon::prelude::*;

const D: f64 = 2.0;

/// v^{n+1} = v* - h/rho <grad p>, x^{n+1} = x* - h^2/rho <grad p> for the particles that move
/// with the flow, with <grad p>_i = d/n0 sum_j (p_j - p_min,i) x_ij w / r^2 split into the
/// consistent part (p_j - p_i), normalised by the inverse moment matrix if `corrected` (and the
/// neighbourhood is full enough to invert), and the stabilising part (p_i - p_min,i), p_min,i
/// the smallest pressure around i.
pub(super) fn correct(
    f: &Frame,
    nb: &Neighbours,
    m: &Motion,
    pressure: &[f64],
    pressured: &[bool],
    corrected: bool,
) -> Motion {
    let (k, prm, domain, kind, h) = (f.k, f.prm, f.domain, f.kind, f.h);
    let (xs, vs) = (&m.x, &m.v);
    let n = xs.len();
    let pmin: Vec<f64> = (0..n)
        .into_par_iter()
        .with_min_len(task_len(n))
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
    let min_moment = min_moment(k.n0);
    let (h_rho, h2_rho) = (h / prm.rho, h * h / prm.rho);
    let out: Vec<([f64; 2], [f64; 2])> = (0..n)
        .into_par_iter()
        .with_min_len(task_len(n))
        .map(|i| {
            if !kind[i].moves_with_flow() {
                return (xs[i], vs[i]);
            }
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
    let (x, v) = out.into_iter().unzip();
    Motion { x, v }
}

/// Below this smallest eigenvalue of the moment matrix M (a quarter of the lattice value n0/d)
/// a neighbourhood is too one-sided or sparse to invert: the plain gradient is used.
pub(crate) fn min_moment(n0: f64) -> f64 {
    0.25 * n0 / D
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
