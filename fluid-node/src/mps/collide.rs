//! Stage 3: collisions at x*.

use super::{Frame, Motion};
use crate::cells::{task_len, Neighbours};
use rayon::prelude::*;

/// Pairs closer than `collision.distance` spacings that approach each other exchange momentum
/// with restitution e (equal masses; Koshizuka's textbook model), each particle moved by its
/// change of velocity over the sub-step. The partners' velocities are those from before the
/// stage, so the result does not depend on the order. Returns the state and the hits.
pub(super) fn collide(f: &Frame, nb: &Neighbours, m: Motion) -> (Motion, u32) {
    let (prm, domain, kind, h) = (f.prm, f.domain, f.kind, f.h);
    let (xs, vs) = (&m.x, &m.v);
    let cd2 = (prm.collision_distance * prm.l0).powi(2);
    let half = 0.5 * (1.0 + prm.restitution);
    let out: Vec<([f64; 2], [f64; 2], u32)> = (0..xs.len())
        .into_par_iter()
        .with_min_len(task_len(xs.len()))
        .map(|i| {
            if !kind[i].moves_with_flow() {
                return (xs[i], vs[i], 0);
            }
            let mut v = vs[i];
            let mut hits = 0;
            for &j in nb.near(i) {
                let j = j as usize;
                let d = domain.delta(xs[i], xs[j]);
                let r2 = d[0] * d[0] + d[1] * d[1];
                if r2 < cd2 && r2 > 0.0 {
                    let r = r2.sqrt();
                    let e = [d[0] / r, d[1] / r];
                    let approach = (v[0] - vs[j][0]) * e[0] + (v[1] - vs[j][1]) * e[1];
                    if approach > 0.0 {
                        v[0] -= half * approach * e[0];
                        v[1] -= half * approach * e[1];
                        hits += 1;
                    }
                }
            }
            let x = [xs[i][0] + h * (v[0] - vs[i][0]), xs[i][1] + h * (v[1] - vs[i][1])];
            (x, v, hits)
        })
        .collect();
    let hits = out.iter().map(|c| c.2).sum::<u32>();
    let (x, v) = out.into_iter().map(|c| (c.0, c.1)).unzip();
    (Motion { x, v }, hits)
}
