//! One sub-step: the stages in order.

use super::{collide, correct, density, explicit, Frame, Motion, Mps, Scheme, SourceInput};
use crate::diagnostics::StageTimes;
use crate::pressure::assemble::{assemble, AssembleError, System};
use crate::pressure::regions::{seal, undetermined, zero_mean, Regions};
use crate::pressure::{pcg, SolveOptions};
use crate::solver::FluidError;
use crate::cells::NEIGHBOUR_SKIN;
use std::time::Instant;

/// Sums a sub-step adds to a step's report.
#[derive(Debug, Default)]
pub(super) struct Accum {
    pub substeps: u32,
    pub iterations: u32,
    pub max_iterations: u32,
    pub residual: f64,
    pub unknowns: usize,
    pub free_surface: usize,
    pub collisions: u32,
    pub min_distance: f64,
    pub courant: f64,
    /// Fluid area sum l0^2 n0 / n at the start of the last sub-step.
    pub area: f64,
    pub stages: StageTimes,
}

impl<S: Scheme> Mps<S> {
    /// One sub-step of size h, the boundary already placed for it.
    pub(super) fn substep(&mut self, h: f64, acc: &mut Accum) -> Result<(), FluidError> {
        let t = Instant::now();
        let mut nb = std::mem::take(&mut self.nb_buf);
        self.refresh_neighbours(&mut nb, None)?;
        acc.stages.neighbours += t.elapsed().as_secs_f64();

        let (prm, k, domain) = (&self.params, &self.reference, &self.domain);
        let f = Frame {
            kind: &self.particles.kind,
            domain,
            k,
            prm,
            h,
        };
        let t = Instant::now();
        let (mut m, n_now) = explicit::explicit(&f, &nb, &self.particles);
        self.boundary.place(&mut m.x);
        acc.area = self.fluid_area(&n_now);
        acc.stages.explicit += t.elapsed().as_secs_f64();

        let t = Instant::now();
        let (m, hits) = collide::collide(&f, &nb, m);
        acc.collisions += hits;
        acc.stages.collision += t.elapsed().as_secs_f64();

        let t = Instant::now();
        self.refresh_neighbours(&mut nb, Some(&m.x))?;
        acc.stages.neighbours += t.elapsed().as_secs_f64();

        let t = Instant::now();
        let mut capable: Vec<bool> = f.kind.iter().map(|k| k.solves_pressure()).collect();
        self.boundary.side_walls(&m.x, &mut capable);
        let surface = density::density_and_surface(&f, &nb, &m.x, &capable, self.n0_star);
        acc.min_distance = acc.min_distance.min(surface.min_distance);
        acc.free_surface = surface.free_surface;
        let input = SourceInput {
            kind: f.kind,
            pos: &m.x,
            vel: &m.v,
            n_star: &surface.n_star,
            n0_star: self.n0_star,
            n_now: &n_now,
            nb: &nb,
            domain,
            reference: k,
            params: prm,
            dt: h,
        };
        let (system, regions) = self.pressure_system(&input, &surface)?;
        acc.stages.assemble += t.elapsed().as_secs_f64();

        let t = Instant::now();
        let pressure = self.solve(&system, regions.as_ref(), acc)?;
        acc.stages.solve += t.elapsed().as_secs_f64();

        let t = Instant::now();
        let corrected = self.scheme.corrected_gradient();
        let next = correct::correct(&f, &nb, &m, &pressure, &surface.pressured, corrected);
        self.accept(next, pressure)?;
        let contact = self.params.collision_distance * self.params.l0;
        acc.collisions += self.boundary.move_valves(
            h,
            contact,
            self.params.restitution,
            &self.domain,
            &nb,
            &mut self.particles,
        );
        acc.stages.correct += t.elapsed().as_secs_f64();
        acc.substeps += 1;
        self.time += h;
        self.nb_buf = nb;
        self.pressured = surface.pressured;
        Ok(())
    }

    /// Rebuild `nb` at x^n (`at` None) unless the lists of the last sub-step still hold (no
    /// particle moved half the skin since they were built: every stage filters its pairs by
    /// distance), or at `at` if a particle moved half the skin since.
    fn refresh_neighbours(&self, nb: &mut crate::cells::Neighbours, at: Option<&[[f64; 2]]>) -> Result<(), FluidError> {
        let skin = NEIGHBOUR_SKIN * self.params.l0;
        match at {
            None => {
                let x = &self.particles.position;
                let stale = nb.anchor.len() != x.len()
                    || nb.radius != self.search_radius
                    || 2.0 * nb.max_drift(x, &self.domain) > skin;
                if stale {
                    self.neighbours(x, nb)?;
                }
            }
            Some(x) => {
                if 2.0 * nb.max_drift(x, &self.domain) > skin {
                    self.neighbours(x, nb)?;
                }
            }
        }
        Ok(())
    }

    /// Assemble A p = b and, without a free surface, make it regular per region; with one and
    /// no compressibility, every region must touch the surface.
    fn pressure_system(
        &self,
        input: &SourceInput,
        surface: &density::Surface,
    ) -> Result<(System, Option<Regions>), FluidError> {
        let step = self.steps + 1;
        let mut sys = assemble(&self.scheme, input, &surface.pressured, &surface.dirichlet).map_err(|e| match e {
            AssembleError::NonFiniteSource { index } => FluidError::NonFinite {
                step,
                index,
                id: self.particles.id[index],
                kind: self.particles.kind[index],
                quantity: "pressure source",
            },
            e @ AssembleError::Malformed(_) => FluidError::Invalid(format!("step {step}: {e}")),
        })?;
        if !self.params.free_surface {
            let id = |u: usize| self.particles.id[sys.unknowns[u] as usize];
            let regions = seal(&mut sys.a, &mut sys.b, id);
            return Ok((sys, Some(regions)));
        }
        if self.params.compressibility == 0.0 {
            let missing = undetermined(&sys.a, &sys.touches);
            if let Some(&u) = missing.first() {
                let index = sys.unknowns[u] as usize;
                return Err(FluidError::NoFreeSurface {
                    step,
                    particles: missing.len(),
                    index,
                    id: self.particles.id[index],
                });
            }
        }
        Ok((sys, None))
    }

    /// Solve from the last pressure; return each particle's pressure: clipped at 0 with a free
    /// surface (tensile instability), of zero mean per region in an enclosed fluid, whose level
    /// is arbitrary.
    fn solve(&self, sys: &System, regions: Option<&Regions>, acc: &mut Accum) -> Result<Vec<f64>, FluidError> {
        let prm = &self.params;
        let mut p: Vec<f64> = sys.unknowns.iter().map(|&i| self.particles.pressure[i as usize]).collect();
        let opts = SolveOptions::new(prm.tolerance, prm.max_iterations).preconditioner(prm.preconditioner);
        let rep = pcg(&sys.a, &sys.b, &mut p, &opts, &sys.parts);
        acc.iterations += rep.iterations;
        acc.max_iterations = acc.max_iterations.max(rep.iterations);
        acc.residual = acc.residual.max(rep.residual);
        acc.unknowns = sys.unknowns.len();
        if !rep.converged {
            return Err(FluidError::PpeNotConverged {
                step: self.steps + 1,
                iterations: rep.iterations,
                residual: rep.residual,
                tolerance: prm.tolerance,
                unknowns: sys.unknowns.len(),
            });
        }
        match regions {
            None => p.iter_mut().for_each(|v| *v = v.max(0.0)),
            Some(r) => zero_mean(&mut p, r),
        }
        let mut pressure = vec![0.0; self.particles.len()];
        for (u, &i) in sys.unknowns.iter().enumerate() {
            pressure[i as usize] = p[u];
        }
        Ok(pressure)
    }

    /// Take the corrected state and the pressure, unless a position or velocity is not finite.
    fn accept(&mut self, next: Motion, pressure: Vec<f64>) -> Result<(), FluidError> {
        let finite = |v: [f64; 2]| v[0].is_finite() && v[1].is_finite();
        let bad = next.x.iter().zip(&next.v).enumerate().find_map(|(i, (x, v))| {
            if !finite(*x) {
                Some((i, "position"))
            } else if !finite(*v) {
                Some((i, "velocity"))
            } else {
                None
            }
        });
        if let Some((index, quantity)) = bad {
            return Err(FluidError::NonFinite {
                step: self.steps + 1,
                index,
                id: self.particles.id[index],
                kind: self.particles.kind[index],
                quantity,
            });
        }
        let pt = &mut self.particles;
        pt.position = next.x;
        pt.velocity = next.v;
        pt.pressure = pressure;
        Ok(())
    }
}
