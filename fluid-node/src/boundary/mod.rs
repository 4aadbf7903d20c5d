//! The fluid's moving boundary: the membrane's particles and the valves hinged on it.
//!
//! The coupling hands the fluid where the membrane will be at the end of a step
//! ([`MovingBoundary::set_target`]); within the step the membrane's particles and the valves'
//! hinges move linearly from where they were ([`MovingBoundary::at_fraction`]), and at its end
//! the boundary turns the fluid's state into loads on the membrane's nodes
//! ([`MovingBoundary::end_step`]).

pub mod loads;
pub mod membrane;

pub use loads::Fluid;
pub use membrane::{InterfaceSpec, MembraneBoundary, Placed};

use crate::cells::{Domain, Neighbours};
use crate::geometry::Geometry;
use crate::particles::Particles;
use crate::rigid::{Valve, ValveState};
use crate::solver::FluidError;
use schemas::fluid_scene::FluidSection;

/// The membrane (if the fluid has one) and its valves, between and within steps.
#[derive(Debug, Clone, Default)]
pub struct MovingBoundary {
    membrane: Option<MembraneBoundary>,
    /// The membrane's nodal eta where its particles stand now, and at the end of the coming
    /// step.
    eta: Vec<f64>,
    eta_end: Vec<f64>,
    /// The membrane particles at the end of the coming step, from the last `set_target`.
    target: Vec<Placed>,
    /// Their positions at the start of the step.
    start: Vec<[f64; 2]>,
    /// Their positions in the current sub-step.
    now: Vec<(usize, [f64; 2])>,
    /// Loads on the membrane's nodes after the last step, `[f_p, f_v]`.
    loads: [Vec<f64>; 2],
    valves: Vec<Valve>,
    /// The valves' hinges now and at the end of the coming step.
    hinges: Vec<[f64; 2]>,
    hinges_end: Vec<[f64; 2]>,
    /// This sub-step's hinge positions and velocities.
    hinges_now: Vec<([f64; 2], [f64; 2])>,
}

/// What a checkpoint keeps of the boundary.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct BoundaryState {
    pub loads: [Vec<f64>; 2],
    pub eta: Vec<f64>,
    pub valves: Vec<ValveState>,
    pub hinges: Vec<[f64; 2]>,
}

impl MovingBoundary {
    /// Add the membrane's particles (if `spec` is given) and the section's valves to `g`.
    pub fn build(
        spec: Option<InterfaceSpec>,
        section: &FluidSection,
        l0: f64,
        rho: f64,
        g: &mut Geometry,
    ) -> Result<Self, FluidError> {
        let membrane = spec.map(|spec| {
            MembraneBoundary::build(
                spec,
                l0,
                section.boundary_layers(),
                section.membrane_rise,
                &mut g.particles,
            )
        });
        let nodes = membrane.as_ref().map_or(0, |b| b.spec.nodes());
        let (mut valves, mut hinges) = (Vec::new(), Vec::new());
        for (i, v) in section.valves.iter().enumerate() {
            let Some(b) = &membrane else {
                return Err(FluidError::Invalid(
                    "valves hang from a membrane, and this fluid has none".into(),
                ));
            };
            let top = b.spec.interpolate(&b.spec.eta0, v.x).0;
            let valve = Valve::build(v, l0, rho, top, &g.domain, &mut g.particles).ok_or_else(|| {
                FluidError::Invalid(format!(
                    "fluid.valves[{i}]: the rod at x = {} holds no fluid particle",
                    v.x
                ))
            })?;
            valves.push(valve);
            hinges.push([v.x, Valve::pivot_below(top, l0)]);
        }
        let eta = membrane.as_ref().map_or(Vec::new(), |b| b.spec.eta0.clone());
        Ok(MovingBoundary {
            eta_end: eta.clone(),
            eta,
            loads: [vec![0.0; nodes], vec![0.0; nodes]],
            hinges_end: hinges.clone(),
            valves,
            hinges,
            membrane,
            ..Default::default()
        })
    }

    pub fn membrane(&self) -> Option<&MembraneBoundary> {
        self.membrane.as_ref()
    }

    /// The membrane's nodes (0 without one).
    pub fn nodes(&self) -> usize {
        self.membrane.as_ref().map_or(0, |b| b.spec.nodes())
    }

    pub fn valve_angles(&self) -> Vec<f64> {
        self.valves.iter().map(|v| v.angle).collect()
    }

    /// `[f_p, f_v]` at the nodes after the last step (empty without a membrane).
    pub fn loads(&self) -> (&[f64], &[f64]) {
        (&self.loads[0], &self.loads[1])
    }

    /// Where the membrane will be at the end of the coming step (step number `step`, for
    /// messages): nodal eta and eta_t, checked.
    pub fn set_target(&mut self, eta: &[f64], eta_t: &[f64], step: u64, l0: f64) -> Result<(), FluidError> {
        let Some(b) = &self.membrane else {
            return Err(FluidError::Invalid("this fluid is not coupled to a membrane".into()));
        };
        check_target(b, eta, eta_t, step)?;
        self.target = b.place(eta, eta_t);
        self.eta_end = eta.to_vec();
        for (end, v) in self.hinges_end.iter_mut().zip(&self.valves) {
            *end = [v.hinge_x, Valve::pivot_below(b.spec.interpolate(eta, v.hinge_x).0, l0)];
        }
        Ok(())
    }

    /// Start a step: the membrane's particles take their velocity, normal and depth at the
    /// target; their positions now are where the step starts from.
    pub fn begin_step(&mut self, p: &mut Particles) {
        self.start = self.target.iter().map(|b| p.position[b.0]).collect();
        for &(i, _, v, normal, depth) in &self.target {
            (p.velocity[i], p.normal[i], p.depth[i]) = (v, normal, depth);
        }
    }

    /// The boundary at fraction `f` of a step of size `dt`: the membrane's particles and the
    /// hinges moved linearly from the start to the target.
    pub fn at_fraction(&mut self, f: f64, dt: f64) {
        self.now.clear();
        for (b, x0) in self.target.iter().zip(&self.start) {
            self.now
                .push((b.0, [x0[0] + f * (b.1[0] - x0[0]), x0[1] + f * (b.1[1] - x0[1])]));
        }
        self.hinges_now.clear();
        for (a, b) in self.hinges.iter().zip(&self.hinges_end) {
            let v = [(b[0] - a[0]) / dt, (b[1] - a[1]) / dt];
            self.hinges_now
                .push(([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])], v));
        }
    }

    /// Put the membrane's particles where the membrane is in this sub-step.
    pub fn place(&self, x: &mut [[f64; 2]]) {
        for &(i, xi) in &self.now {
            x[i] = xi;
        }
    }

    /// Mark the membrane's dummies that stand beside a higher column's fluid as able to carry
    /// a pressure (see [`MembraneBoundary::side_walls`]).
    pub fn side_walls(&self, x: &[[f64; 2]], capable: &mut [bool]) {
        if let Some(b) = &self.membrane {
            b.side_walls(x, capable);
        }
    }

    /// Move each valve rigidly about its hinge, then out of the fluid particles it ran into
    /// (within `contact`); returns the contacts that exchanged momentum.
    pub fn move_valves(
        &mut self,
        h: f64,
        contact: f64,
        restitution: f64,
        domain: &Domain,
        nb: &Neighbours,
        p: &mut Particles,
    ) -> u32 {
        let mut hits = 0;
        for (v, &(hinge, hinge_v)) in self.valves.iter_mut().zip(&self.hinges_now) {
            v.constrain(h, hinge, hinge_v, domain, p);
            hits += v.contact(h, hinge, hinge_v, contact, restitution, domain, nb, p);
        }
        hits
    }

    /// End a step: the boundary is at its target, and the loads come from the fluid it left.
    pub fn end_step(&mut self, fluid: &Fluid) {
        if !self.target.is_empty() {
            self.eta.clone_from(&self.eta_end);
        }
        self.target.clear();
        self.now.clear();
        self.hinges.clone_from(&self.hinges_end);
        if let Some(b) = &self.membrane {
            self.loads = loads::membrane_loads(b, &self.eta, fluid);
        }
    }

    pub fn save(&self) -> BoundaryState {
        BoundaryState {
            loads: self.loads.clone(),
            eta: self.eta.clone(),
            valves: self.valves.iter().map(|v| v.state()).collect(),
            hinges: self.hinges.clone(),
        }
    }

    pub fn restore(&mut self, s: &BoundaryState) {
        self.loads = s.loads.clone();
        self.eta.clone_from(&s.eta);
        self.eta_end.clone_from(&s.eta);
        for (v, &st) in self.valves.iter_mut().zip(&s.valves) {
            v.set_state(st);
        }
        self.hinges.clone_from(&s.hinges);
        self.hinges_end.clone_from(&s.hinges);
        self.target.clear();
    }
}

/// The membrane's boundary for a step: one value per node, finite, and no steeper than its
/// particle columns were built for.
fn check_target(b: &MembraneBoundary, eta: &[f64], eta_t: &[f64], step: u64) -> Result<(), FluidError> {
    let n = b.spec.nodes();
    if eta.len() != n || eta_t.len() != n {
        return Err(FluidError::Invalid(format!(
            "the membrane boundary has {} and {} values, the interface {n} nodes",
            eta.len(),
            eta_t.len()
        )));
    }
    for (q, v) in [("eta", eta), ("eta_t", eta_t)] {
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(FluidError::Invalid(format!(
                "step {step}: the membrane's {q} is not finite at node {i} (x = {})",
                i as f64 * b.spec.length / b.spec.elements as f64
            )));
        }
    }
    if let Some((rise, a, c)) = b.too_steep(eta) {
        return Err(FluidError::Invalid(format!(
            "step {step}: the membrane rises by {rise:.2} spacings between the particle columns at x = {a:.6} and \
             x = {c:.6}, more than the {} its columns were built for; set fluid.membrane_rise to at least {:.0}",
            b.stack - 1,
            (rise - b.layers() as f64 + 1.0 - 1e-6).ceil()
        )));
    }
    Ok(())
}
