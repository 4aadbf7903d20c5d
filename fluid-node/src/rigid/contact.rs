//! A valve's contact with the fluid particles it runs into.

use super::Valve;
use crate::cells::{Domain, Neighbours};
use crate::particles::Particles;

impl Valve {
    /// Contact with the fluid, after [`Valve::constrain`]: the rod is moved kinematically, and
    /// turning or carried by its hinge it can run into fluid particles faster than the pressure
    /// step moves them away (a particle squeezed at its tip is then flung out). So every fluid
    /// particle closer than `distance` to a rod particle is handled as a collision with the
    /// rigid body, as in the MPS collision step but with the rod's effective mass at the
    /// contact, I / (r x n)^2 (I = sum |r|^2, equal particle masses, r the arm from the hinge,
    /// n the contact normal): if they approach along n, an impulse with restitution
    /// `restitution` that keeps the angular momentum about the hinge (the hinge takes the
    /// linear reaction); then the overlap is undone along n, shared in inverse proportion to the
    /// two masses (the rod yields by turning, within its stops, never into the floor), until no
    /// pair is closer than `distance`. Returns the contacts that exchanged momentum.
    #[allow(clippy::too_many_arguments)]
    pub fn contact(
        &mut self,
        h: f64,
        hinge: [f64; 2],
        hinge_v: [f64; 2],
        distance: f64,
        restitution: f64,
        domain: &Domain,
        nb: &Neighbours,
        p: &mut Particles,
    ) -> u32 {
        let extent = self.body.iter().map(|b| b[0].hypot(b[1])).fold(0.0, f64::max) + distance;
        let inertia: f64 = self.body.iter().map(|b| b[0] * b[0] + b[1] * b[1]).sum();
        // The fluid particles in the rod's reach, from its particles' neighbour lists (their
        // radius is several spacings, the contact distance a fraction of one), in index order.
        let mut near: Vec<usize> = self
            .particles
            .iter()
            .flat_map(|&r| nb.of(r).iter().map(|&j| j as usize))
            .filter(|&i| p.kind[i].is_fluid())
            .filter(|&i| {
                let d = domain.delta(hinge, p.position[i]);
                d[0] * d[0] + d[1] * d[1] < extent * extent
            })
            .collect();
        near.sort_unstable();
        near.dedup();
        if near.is_empty() || inertia == 0.0 {
            return 0;
        }
        let cross = |a: [f64; 2], b: [f64; 2]| a[0] * b[1] - a[1] * b[0];
        // 1. Momentum, once, at the positions the rigid update left.
        let mut hits = 0;
        for &i in &near {
            let (arm, n, r) = self.nearest(hinge, domain, p, i);
            if r >= distance {
                continue;
            }
            let at = [hinge_v[0] - self.omega * arm[1], hinge_v[1] + self.omega * arm[0]];
            let v = p.velocity[i];
            let approach = (v[0] - at[0]) * n[0] + (v[1] - at[1]) * n[1];
            if approach < 0.0 {
                let k = cross(arm, n).powi(2) / inertia;
                let j = -(1.0 + restitution) * approach / (1.0 + k);
                p.velocity[i] = [v[0] + j * n[0], v[1] + j * n[1]];
                self.omega -= j * cross(arm, n) / inertia;
                hits += 1;
            }
        }
        // 2. Positions: undo the overlaps, one pair at a time (no momentum moves in this part).
        const SWEEPS: usize = 50;
        let least = self.floor_angle(hinge[1]);
        for _ in 0..SWEEPS {
            let mut worst: f64 = 0.0;
            for &i in &near {
                let (arm, n, r) = self.nearest(hinge, domain, p, i);
                if r >= distance {
                    continue;
                }
                worst = worst.max(distance - r);
                let k = cross(arm, n).powi(2) / inertia;
                let turn = -(distance - r) * cross(arm, n) / inertia / (1.0 + k);
                let proposed = (self.angle + turn).clamp(self.stops[0], self.stops[1]);
                let angle = if proposed.abs() < least && proposed.abs() < self.angle.abs() {
                    self.angle // never into the floor
                } else {
                    proposed
                };
                // the fluid particle takes what the rod does not
                let yielded = (angle - self.angle) * -cross(arm, n);
                let a = (distance - r - yielded).max(0.0);
                let mut x = [p.position[i][0] + a * n[0], p.position[i][1] + a * n[1]];
                domain.wrap(&mut x);
                p.position[i] = x;
                if angle != self.angle {
                    self.angle = angle;
                    self.place(hinge, hinge_v, domain, p);
                }
            }
            if worst <= 1e-9 * distance {
                break;
            }
        }
        // the stops and the floor absorb a rotation into them
        let ahead =
            (self.admissible(self.angle, self.angle + h * self.omega, [hinge[1], hinge_v[1]], h) - self.angle) / h;
        self.omega = if self.omega > 0.0 {
            self.omega.min(ahead.max(0.0))
        } else {
            self.omega.max(ahead.min(0.0))
        };
        self.place(hinge, hinge_v, domain, p);
        hits
    }

    /// The point of the rod's rectangle nearest to particle `i`: its arm from the hinge, the unit
    /// normal from it to `i` (out of the rod), the distance (negative inside the rectangle).
    pub(super) fn nearest(&self, hinge: [f64; 2], domain: &Domain, p: &Particles, i: usize) -> ([f64; 2], [f64; 2], f64) {
        let (sin, cos) = self.angle.sin_cos();
        let d = domain.delta(hinge, p.position[i]);
        let q = [cos * d[0] + sin * d[1], -sin * d[0] + cos * d[1]]; // in body coordinates
        let [x0, x1, y0, y1] = self.bounds;
        let c = [q[0].clamp(x0, x1), q[1].clamp(y0, y1)];
        let (e, r) = if c != q {
            let e = [q[0] - c[0], q[1] - c[1]];
            let r = e[0].hypot(e[1]);
            ([e[0] / r, e[1] / r], r)
        } else {
            // inside: out through the nearest side
            let sides = [
                (q[0] - x0, [-1.0, 0.0]),
                (x1 - q[0], [1.0, 0.0]),
                (q[1] - y0, [0.0, -1.0]),
                (y1 - q[1], [0.0, 1.0]),
            ];
            let (depth, e) = sides
                .into_iter()
                .fold((f64::INFINITY, [0.0, 0.0]), |a, s| if s.0 < a.0 { s } else { a });
            (e, -depth)
        };
        let c = if r < 0.0 { q } else { c };
        let arm = [cos * c[0] - sin * c[1], sin * c[0] + cos * c[1]];
        (arm, [cos * e[0] - sin * e[1], sin * e[0] + cos * e[1]], r)
    }

    /// The smallest |angle| at which the tip clears the floor (0 without one).
    pub(super) fn floor_angle(&self, hinge_y: f64) -> f64 {
        match self.floor {
            Some(floor) => ((hinge_y - floor - self.half_spacing) / self.reach)
                .clamp(-1.0, 1.0)
                .acos(),
            None => 0.0,
        }
    }
}
