//! A valve: a rod of particles hinged on the membrane.

use crate::cells::Domain;
use crate::particles::{Kind, Particles};
use schemas::fluid_scene::ValveSpec;

#[derive(Debug, Clone, PartialEq)]
pub struct Valve {
    /// Its particles' indices.
    pub particles: Vec<usize>,
    /// Their positions relative to the hinge at angle 0 (hanging straight down).
    pub(super) body: Vec<[f64; 2]>,
    pub hinge_x: f64,
    pub angle: f64,
    pub omega: f64,
    pub(super) stops: [f64; 2],
    pub(super) floor: Option<f64>,
    /// Distance of the farthest particle from the hinge along the rod.
    pub(super) reach: f64,
    /// The rectangle of the particles' centres in body coordinates, `[x0, x1, y0, y1]`: what the
    /// fluid touches (a particle a spacing from its neighbours along the rod would let fluid
    /// through the gaps at the contact distance).
    pub(super) bounds: [f64; 4],
    pub(super) half_spacing: f64,
    /// The hinge spring's angular acceleration per radian from the closing stop: its torque per
    /// radian over the rod's moment of inertia about the hinge (particles of mass rho l0^2).
    pub(super) spring_rate: f64,
}

/// A valve's motion state, saved with a checkpoint.
pub type ValveState = (f64, f64);

impl Valve {
    /// Turn the fluid particles inside the rod (`thickness` spacings wide, `length` down from the
    /// membrane at (x, `top`)) into the valve's particles. `None` if the rod holds no fluid particle.
    /// `rho` is the density: the rod's particles have the fluid's mass rho l0^2.
    pub fn build(spec: &ValveSpec, l0: f64, rho: f64, top: f64, domain: &Domain, p: &mut Particles) -> Option<Valve> {
        let hinge = [spec.x, top];
        let pivot = Self::pivot_below(top, l0);
        let half_width = 0.5 * spec.thickness as f64 * l0;
        let mut particles = Vec::new();
        let mut body = Vec::new();
        for i in 0..p.len() {
            if p.kind[i] != Kind::Fluid {
                continue;
            }
            let d = domain.delta(hinge, p.position[i]);
            if d[0].abs() < half_width && d[1] < 0.0 && -d[1] < spec.length {
                p.kind[i] = Kind::Rigid;
                p.velocity[i] = [0.0, 0.0];
                particles.push(i);
                body.push([d[0], p.position[i][1] - pivot]);
            }
        }
        if particles.is_empty() {
            return None;
        }
        let reach = body.iter().map(|b| -b[1]).fold(0.0, f64::max);
        let mut bounds = [f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY];
        for b in &body {
            bounds = [
                bounds[0].min(b[0]),
                bounds[1].max(b[0]),
                bounds[2].min(b[1]),
                bounds[3].max(b[1]),
            ];
        }
        let inertia = rho * l0 * l0 * body.iter().map(|b| b[0] * b[0] + b[1] * b[1]).sum::<f64>();
        Some(Valve {
            spring_rate: spec.spring / inertia,
            particles,
            body,
            hinge_x: spec.x,
            angle: 0.0,
            omega: 0.0,
            stops: spec.stops,
            floor: spec.floor,
            reach,
            bounds,
            half_spacing: 0.5 * l0,
        })
    }

    /// The pivot's height for a membrane at `eta` over the hinge.
    pub fn pivot_below(eta: f64, l0: f64) -> f64 {
        eta - 0.5 * l0
    }

    pub fn state(&self) -> ValveState {
        (self.angle, self.omega)
    }

    pub fn set_state(&mut self, s: ValveState) {
        (self.angle, self.omega) = s;
    }

    /// After a sub-step of length `h` moved the valve's particles as fluid: the rotation about
    /// the hinge, now at `hinge` and moving at `hinge_v`, that keeps their angular momentum,
    /// held by the stops. Rewrites the particles' positions and velocities.
    pub fn constrain(&mut self, h: f64, hinge: [f64; 2], hinge_v: [f64; 2], domain: &Domain, p: &mut Particles) {
        let (mut torque, mut inertia) = (0.0, 0.0);
        for &i in &self.particles {
            let r = domain.delta(hinge, p.position[i]);
            let v = [p.velocity[i][0] - hinge_v[0], p.velocity[i][1] - hinge_v[1]];
            torque += r[0] * v[1] - r[1] * v[0];
            inertia += r[0] * r[0] + r[1] * r[1];
        }
        // the hinge spring's angular impulse over the sub-step, towards the closing stop
        let omega =
            if inertia > 0.0 { torque / inertia } else { 0.0 } - h * self.spring_rate * (self.angle - self.stops[0]);
        // The sub-step was sized (Courant) by the speeds before it, the rod's new speed is known only
        // now: a valve released by a pressure jump would move its tip by many spacings into
        // the fluid in one sub-step. It turns by at most a fifth of a spacing (the default
        // Courant limit) at the tip per sub-step; the sub-steps then shrink to its speed.
        let most = 0.4 * self.half_spacing / self.reach;
        let turn = (h * omega).clamp(-most, most);
        let angle = self.admissible(self.angle, self.angle + turn, [hinge[1], hinge_v[1]], h);
        self.omega = (angle - self.angle) / h;
        self.angle = angle;
        self.place(hinge, hinge_v, domain, p);
    }

    /// `proposed`, turned from `prev` in a sub-step `h`, held by the floor and the stops, the
    /// hinge at height `hinge[0]` moving up at `hinge[1]`. The angles that clear the floor are
    /// |angle| >= acos(c); the floor turns the rod to the side of them that the stops allow (a
    /// valve pushed shut against its stop by the flow, while its hinge sinks, must still swing
    /// open over the floor rather than dig its tip into it).
    pub(super) fn admissible(&self, prev: f64, proposed: f64, hinge: [f64; 2], h: f64) -> f64 {
        let mut angle = proposed;
        if self.floor.is_some() {
            // the tip, on the rod's axis, stays half a spacing above the floor (a corner of a
            // turned rod dips by sin(angle) half its thickness more)
            // The angle that clears the floor, acos(c), changes infinitely fast as c nears 1 (a
            // hinge sinking over a tip that rests on the floor: the tip slides at the hinge's
            // speed times cot(angle)); the floor turns the rod at most as fast as at the angle
            // where the tip is half a spacing off the vertical (cot = reach / half a spacing),
            // and by at most a fifth of a spacing of tip travel per sub-step, so it never slams
            // the tip into the fluid beside it (the tip dips into the floor's half spacing
            // meanwhile). A rate per sub-step alone would be a speed that grows as the sub-step
            // shrinks, and the rod's speed shrinks the sub-step (it counts in the Courant
            // limit): a runaway.
            let turn = (0.4 * self.half_spacing / self.reach).min(h * hinge[1].abs() / self.half_spacing);
            let least = self.floor_angle(hinge[0]);
            let (up, down) = (self.stops[1] >= least, self.stops[0] <= -least);
            if up && (!down || angle >= 0.0) {
                angle = angle.max(least.min(prev.max(0.0) + turn));
            } else if down {
                angle = angle.min((-least).max(prev.min(0.0) - turn));
            }
        }
        angle.clamp(self.stops[0], self.stops[1])
    }

    /// Put the particles at the body's angle about `hinge`, moving with its rotation.
    pub(super) fn place(&self, hinge: [f64; 2], hinge_v: [f64; 2], domain: &Domain, p: &mut Particles) {
        let (sin, cos) = self.angle.sin_cos();
        for (&i, b) in self.particles.iter().zip(&self.body) {
            let r = [cos * b[0] - sin * b[1], sin * b[0] + cos * b[1]];
            let mut x = [hinge[0] + r[0], hinge[1] + r[1]];
            domain.wrap(&mut x);
            p.position[i] = x;
            p.velocity[i] = [hinge_v[0] - self.omega * r[1], hinge_v[1] + self.omega * r[0]];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rod(stops: [f64; 2], floor: Option<f64>) -> (Valve, Particles) {
        sprung_rod(stops, floor, 0.0)
    }

    fn sprung_rod(stops: [f64; 2], floor: Option<f64>, spring: f64) -> (Valve, Particles) {
        let mut p = Particles::default();
        for j in 0..2 {
            for i in 0..5 {
                p.push(
                    Kind::Fluid,
                    [0.5 + (j as f64 - 0.5) * 0.1, 1.0 - (i as f64 + 0.5) * 0.1],
                    [0.0, 0.0],
                );
            }
        }
        p.push(Kind::Fluid, [2.0, 0.5], [0.0, 0.0]); // outside the rod
        let spec = ValveSpec {
            x: 0.5,
            length: 0.5,
            thickness: 2,
            stops,
            floor,
            spring,
        };
        let v = Valve::build(&spec, 0.1, 1.0, 1.0, &Domain { periodic_x: None }, &mut p).expect("a rod");
        (v, p)
    }

    #[test]
    fn a_uniform_push_turns_the_valve_about_its_hinge_and_keeps_it_rigid() {
        let (mut v, mut p) = rod([-1.0, 1.0], None);
        assert_eq!(v.particles.len(), 10);
        assert_eq!(p.count(Kind::Rigid), 10);
        // every particle pushed towards +x at 1: the rod swings open, counter-clockwise
        for &i in &v.particles {
            p.velocity[i] = [1.0, 0.0];
        }
        let before: Vec<f64> = v
            .particles
            .iter()
            .map(|&i| (p.position[i][0] - 0.5).hypot(p.position[i][1] - 0.95))
            .collect();
        v.constrain(0.01, [0.5, 0.95], [0.0, 0.0], &Domain { periodic_x: None }, &mut p);
        assert!(v.omega > 0.0 && v.angle > 0.0, "{} {}", v.omega, v.angle);
        for (k, &i) in v.particles.iter().enumerate() {
            let r = (p.position[i][0] - 0.5).hypot(p.position[i][1] - 0.95);
            assert!((r - before[k]).abs() < 1e-12, "rigid: distances to the hinge kept");
            // the velocity is the rotation: perpendicular to the arm
            let arm = [p.position[i][0] - 0.5, p.position[i][1] - 0.95];
            assert!((arm[0] * p.velocity[i][0] + arm[1] * p.velocity[i][1]).abs() < 1e-12);
        }
    }

    #[test]
    fn the_hinge_spring_swings_the_rod_back_to_its_closing_stop_at_its_natural_frequency() {
        // ten particles of mass 0.01 (rho 1, spacing 0.1) at |r|^2 summing to 0.625 about the
        // pivot (0.5, 0.95): I = 0.00625; a spring of 0.02 per radian, omega_n = sqrt(3.2)
        let (k, inertia): (f64, f64) = (0.02, 0.00625);
        let wn = (k / inertia).sqrt();
        let hinge = [0.5, 0.95];
        let (mut v, mut p) = sprung_rod([0.0, 1.0], None, k);
        let kick = 0.5;
        for &i in &v.particles {
            let r = [p.position[i][0] - hinge[0], p.position[i][1] - hinge[1]];
            p.velocity[i] = [-kick * r[1], kick * r[0]];
        }
        let (h, mut t, mut widest) = (1e-3, 0.0, 0.0_f64);
        loop {
            v.constrain(h, hinge, [0.0, 0.0], &Domain { periodic_x: None }, &mut p);
            t += h;
            widest = widest.max(v.angle);
            if v.angle <= 0.0 || t > 10.0 {
                break;
            }
        }
        let half = std::f64::consts::PI / wn;
        assert!(
            (t - half).abs() < 0.01 * half,
            "back at the closing stop after {t}, not {half}"
        );
        assert!(
            (widest - kick / wn).abs() < 0.01 * kick / wn,
            "swung to {widest}, not {}",
            kick / wn
        );
        // without the spring the same kick keeps turning it
        let (mut free, mut p) = rod([-1.0, 1.0], None);
        for &i in &free.particles {
            let r = [p.position[i][0] - hinge[0], p.position[i][1] - hinge[1]];
            p.velocity[i] = [-kick * r[1], kick * r[0]];
        }
        for _ in 0..(half / h) as usize {
            free.constrain(h, hinge, [0.0, 0.0], &Domain { periodic_x: None }, &mut p);
        }
        assert!(
            (free.omega - kick).abs() < 1e-9 && free.angle > 0.8,
            "{} {}",
            free.omega,
            free.angle
        );
    }

    #[test]
    fn stops_and_floor_hold_the_angle() {
        let (mut v, mut p) = rod([0.0, 0.3], None);
        for &i in &v.particles {
            p.velocity[i] = [-1.0, 0.0]; // pushes it shut, against the stop at 0
        }
        v.constrain(0.01, [0.5, 0.95], [0.0, 0.0], &Domain { periodic_x: None }, &mut p);
        assert_eq!((v.angle, v.omega), (0.0, 0.0));
        for k in 0..7 {
            for &i in &v.particles {
                p.velocity[i] = [100.0, 0.0]; // flung open: held at the upper stop
            }
            v.constrain(0.01, [0.5, 0.95], [0.0, 0.0], &Domain { periodic_x: None }, &mut p);
            // at most a fifth of a spacing (0.02) at the tip (0.4 from the pivot) per sub-step
            assert!(
                (v.angle - (0.05 * (k + 1) as f64).min(0.3)).abs() < 1e-12,
                "{k}: {}",
                v.angle
            );
        }
        assert_eq!(v.angle, 0.3);
        // the pivot sinks to 0.85 over a floor at 0.5: the tip (0.4 below the pivot) is lifted, a fifth
        // of a spacing of tip travel per sub-step, until it clears the floor
        let (mut v, mut p) = rod([0.0, 1.0], Some(0.5));
        let lowest = |v: &Valve, p: &Particles| v.particles.iter().map(|&i| p.position[i][1]).fold(f64::MAX, f64::min);
        v.constrain(0.01, [0.5, 0.85], [0.0, -10.0], &Domain { periodic_x: None }, &mut p);
        assert!((v.angle - 0.02 / 0.4).abs() < 1e-12, "{}", v.angle);
        for _ in 0..40 {
            v.constrain(0.01, [0.5, 0.85], [0.0, -10.0], &Domain { periodic_x: None }, &mut p);
        }
        assert!(lowest(&v, &p) >= 0.5 && v.angle > 0.0, "{} {}", lowest(&v, &p), v.angle);
    }

    #[test]
    fn a_valve_pushed_shut_while_its_hinge_sinks_still_swings_open_over_the_floor() {
        // stops [0, 1]: the floor-clearing angle on the negative side is not allowed
        let (mut v, mut p) = rod([0.0, 1.0], Some(0.5));
        for &i in &v.particles {
            p.velocity[i] = [-1.0, 0.0];
        }
        v.constrain(0.01, [0.5, 0.85], [0.0, -10.0], &Domain { periodic_x: None }, &mut p);
        assert!(v.angle > 0.0, "{}", v.angle);
    }

    #[test]
    fn the_floor_turns_the_rod_no_faster_than_its_sinking_hinge_asks_whatever_the_sub_step() {
        // the pivot sinking at 0.01 over the floor: the tip is lifted at most at the hinge's
        // speed times reach / half a spacing, in large sub-steps and in small ones
        for h in [0.01, 0.001, 0.0001] {
            let (mut v, mut p) = rod([0.0, 1.0], Some(0.5));
            v.constrain(h, [0.5, 0.85], [0.0, -0.01], &Domain { periodic_x: None }, &mut p);
            assert!(v.angle > 0.0, "{h}: {}", v.angle);
            assert!(v.omega <= 0.01 / 0.05 * (1.0 + 1e-12), "{h}: {}", v.omega);
        }
    }

    /// Fluid particles in a lattice column one spacing to the +x side of the rod of `rod`.
    fn fluid_column(p: &mut Particles) -> Vec<usize> {
        (0..5)
            .map(|i| {
                p.push(Kind::Fluid, [0.65, 1.0 - (i as f64 + 0.5) * 0.1], [0.0, 0.0]);
                p.len() - 1
            })
            .collect()
    }

    /// The smallest distance of a fluid particle from the segments between neighbouring rod
    /// particles (the rod's rectangle of centres), by brute force.
    fn closest(v: &Valve, p: &Particles, fluid: &[usize]) -> f64 {
        let seg = |x: [f64; 2], a: [f64; 2], b: [f64; 2]| {
            let (ab, ax) = ([b[0] - a[0], b[1] - a[1]], [x[0] - a[0], x[1] - a[1]]);
            let t = ((ax[0] * ab[0] + ax[1] * ab[1]) / (ab[0] * ab[0] + ab[1] * ab[1])).clamp(0.0, 1.0);
            (ax[0] - t * ab[0]).hypot(ax[1] - t * ab[1])
        };
        let mut d = f64::MAX;
        for &i in fluid {
            for &j in &v.particles {
                for &k in &v.particles {
                    let (a, b) = (p.position[j], p.position[k]);
                    if j != k && (a[0] - b[0]).hypot(a[1] - b[1]) < 0.1 + 1e-9 {
                        d = d.min(seg(p.position[i], a, b));
                    }
                }
            }
        }
        d
    }

    /// Neighbour lists in which every particle sees every other.
    fn everyone(p: &Particles, domain: &Domain) -> crate::cells::Neighbours {
        crate::cells::Neighbours::build(&p.position, domain, 10.0).unwrap()
    }

    #[test]
    fn a_rod_driven_into_fluid_never_brings_a_fluid_particle_within_the_contact_distance() {
        let domain = Domain { periodic_x: None };
        let (mut v, mut p) = rod([-1.0, 1.0], None);
        let fluid = fluid_column(&mut p);
        let start: Vec<[f64; 2]> = fluid.iter().map(|&i| p.position[i]).collect();
        let distance = 0.05;
        for _ in 0..30 {
            // the flow drives the rod open, into the column, much faster than the column moves
            for &i in &v.particles {
                p.velocity[i] = [2.0, 0.0];
            }
            v.constrain(0.01, [0.5, 0.95], [0.0, 0.0], &domain, &mut p);
            let nb = everyone(&p, &domain);
            v.contact(0.01, [0.5, 0.95], [0.0, 0.0], distance, 0.2, &domain, &nb, &mut p);
            let d = closest(&v, &p, &fluid);
            assert!(
                d >= distance * (1.0 - 1e-9),
                "a fluid particle {d} from the rod (angle {})",
                v.angle
            );
        }
        // the rod did turn into the column's place, and pushed it
        assert!(v.angle > 0.3, "{}", v.angle);
        let pushed = fluid
            .iter()
            .zip(&start)
            .map(|(&i, s)| (p.position[i][0] - s[0]).hypot(p.position[i][1] - s[1]))
            .fold(0.0, f64::max);
        assert!(pushed > 0.05, "{pushed} {}", v.angle);
    }

    #[test]
    fn the_contact_impulse_keeps_the_angular_momentum_about_the_hinge() {
        let domain = Domain { periodic_x: None };
        let hinge = [0.5, 0.95];
        let (mut v, mut p) = rod([-1.0, 1.0], None);
        let fluid = fluid_column(&mut p);
        // the rod swinging open, the column coming at it and within the contact distance
        for &i in &v.particles {
            p.velocity[i] = [1.0, 0.0];
        }
        v.constrain(0.01, hinge, [0.0, 0.0], &domain, &mut p);
        for (k, &i) in fluid.iter().enumerate() {
            p.position[i][0] = 0.58 + 0.004 * k as f64;
            p.velocity[i] = [-0.5, 0.1 * k as f64];
        }
        let arms: Vec<[f64; 2]> = fluid.iter().map(|&i| domain.delta(hinge, p.position[i])).collect();
        let inertia: f64 = v.body.iter().map(|b| b[0] * b[0] + b[1] * b[1]).sum();
        let momentum = |v: &Valve, p: &Particles| {
            inertia * v.omega
                + fluid
                    .iter()
                    .zip(&arms)
                    .map(|(&i, r)| r[0] * p.velocity[i][1] - r[1] * p.velocity[i][0])
                    .sum::<f64>()
        };
        let (before, omega) = (momentum(&v, &p), v.omega);
        let nb = everyone(&p, &domain);
        let hits = v.contact(0.01, hinge, [0.0, 0.0], 0.05, 0.2, &domain, &nb, &mut p);
        assert!(hits >= 3, "{hits}");
        assert!(
            v.omega < omega,
            "the rod is slowed by the fluid: {} from {omega}",
            v.omega
        );
        let after = momentum(&v, &p);
        assert!((after - before).abs() < 1e-12 * before.abs(), "{before} -> {after}");
    }
}
