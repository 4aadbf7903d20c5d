//! What a step reports of the fluid: its fastest particle, kinetic energy, mean flow, the flux
//! through a section and the area it fills.

use super::{Mps, Scheme};
use crate::cells::task_len;
use crate::solver::FluidSolver;
use crate::timestep::Fastest;
use rayon::prelude::*;

impl<S: Scheme> Mps<S> {
    /// The fastest particle that moves with the flow (the smallest index of equals).
    pub(super) fn fastest(&self) -> Fastest {
        let p = &self.particles;
        let (speed, index) = (0..p.len())
            .into_par_iter()
            .with_min_len(task_len(p.len()))
            .filter(|&i| p.kind[i].moves_with_flow())
            .map(|i| (p.velocity[i][0].hypot(p.velocity[i][1]), i))
            .reduce(
                || (0.0, usize::MAX),
                |a, b| {
                    if b.0 > a.0 || (b.0 == a.0 && b.1 < a.1) {
                        b
                    } else {
                        a
                    }
                },
            );
        Fastest {
            speed,
            index: if index == usize::MAX { 0 } else { index },
        }
    }

    /// The fluid's area, sum l0^2 n0 / n over the fluid particles with number density `n_now`.
    pub(super) fn fluid_area(&self, n_now: &[f64]) -> f64 {
        let (kind, l0, n0) = (&self.particles.kind, self.params.l0, self.reference.n0);
        (0..n_now.len())
            .filter(|&i| kind[i].is_fluid() && n_now[i] > 0.0)
            .map(|i| l0 * l0 * n0 / n_now[i])
            .sum()
    }

    /// Net fluid area that crossed the flux section towards +x since the positions `from`
    /// (a particle moves less than half a period in a step).
    pub(super) fn flux(&self, from: &[[f64; 2]]) -> f64 {
        let Some(xs) = self.params.flux_section else {
            return 0.0;
        };
        let p = &self.particles;
        let period = self.domain.periodic_x.map(|[a, b]| b - a);
        let mut net = 0i64;
        for i in (0..p.len()).filter(|&i| p.kind[i].is_fluid()) {
            let d = self.domain.delta(from[i], p.position[i])[0];
            // distance past the section before the step, in [0, period) if periodic
            let a = match period {
                Some(l) => (from[i][0] - xs).rem_euclid(l),
                None => from[i][0] - xs,
            };
            let b = a + d;
            net += match period {
                Some(l) => (b >= l) as i64 - (b < 0.0) as i64,
                None => (a < 0.0 && b >= 0.0) as i64 - (a >= 0.0 && b < 0.0) as i64,
            };
        }
        net as f64 * self.params.l0 * self.params.l0
    }

    pub(super) fn mean_vx(&self) -> f64 {
        let p = &self.particles;
        let (sum, count) = (0..p.len())
            .filter(|&i| p.kind[i].is_fluid())
            .fold((0.0, 0usize), |(s, c), i| (s + p.velocity[i][0], c + 1));
        sum / count.max(1) as f64
    }

    /// sum -m g.x over the fluid particles.
    pub(super) fn potential_energy(&self) -> f64 {
        let (p, m, g) = (&self.particles, self.particle_mass(), self.params.gravity);
        (0..p.len())
            .filter(|&i| p.kind[i].is_fluid())
            .map(|i| -m * (g[0] * p.position[i][0] + g[1] * p.position[i][1]))
            .sum()
    }

    pub(super) fn kinetic_energy(&self) -> f64 {
        let (p, m) = (&self.particles, self.particle_mass());
        (0..p.len())
            .filter(|&i| p.kind[i].is_fluid())
            .map(|i| 0.5 * m * (p.velocity[i][0].powi(2) + p.velocity[i][1].powi(2)))
            .sum()
    }
}
