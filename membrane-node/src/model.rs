//! A membrane as a scene describes it: a solver plus the external force, advanced one step at a
//! time with the fluid's loads. The node process and in-process callers (tests, benchmarks)
//! both drive this type, so a run gives the same numbers either way.

use crate::dmf_descent::DescentOptions;
use crate::dmf_surface::{DmfSurface, SurfaceParams};
use crate::mesh::Mesh;
use crate::solver::{Boundary, History, MembraneParams, MembraneSolver, SolverError, StepReport};
use schemas::formula::Formula;
use schemas::scene::{
    angle_args, membrane_args, sample_membrane, BoundaryKind, Scene, ANGLE_FORMULA_VARS, MEMBRANE_FORMULA_VARS,
};
use schemas::wire::layout;

/// A saved membrane state (see [`Membrane::checkpoint`]).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Checkpoint {
    history: History,
    last: StepReport,
}

impl Checkpoint {
    pub fn step(&self) -> u64 {
        self.history.step
    }
}

pub struct Membrane {
    solver: Box<dyn MembraneSolver>,
    force: Formula,
    /// The force sampled once, when it does not depend on t.
    steady_force: Option<Vec<f64>>,
    length: f64,
    mesh: Mesh,
    dt: f64,
    load: Vec<f64>,
    /// The fluid's part of `load` (f_p + f_v).
    fluid_load: Vec<f64>,
    volume0: f64,
    last: StepReport,
    work: Work,
}

/// The work the loads did on the membrane over the last step, in the solver's energy balance
/// ([`MembraneSolver::load_work`]); zero before the first step and after a restore.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Work {
    /// Of `membrane.force`.
    external: f64,
    /// Of the fluid's pressure and viscous loads.
    fluid: f64,
}

/// The droplet's surface solver from `membrane.surface`: gamma_s = -gamma cos theta per node.
fn surface_solver(
    scene: &Scene,
    params: &MembraneParams,
    x: &[f64],
    eta0: &[f64],
    eta_t0: &[f64],
) -> Result<DmfSurface, String> {
    let (m, sf) = (&scene.membrane, &scene.membrane.surface);
    let gamma_s = |key: &str, src: &str| -> Result<Vec<f64>, String> {
        let f = Formula::compile(src, ANGLE_FORMULA_VARS).map_err(|e| format!("membrane.surface.{key}: {e}"))?;
        let theta = x
            .iter()
            .map(|&xi| {
                f.eval(&angle_args(xi, m.length))
                    .map_err(|e| format!("membrane.surface.{key}: {e}"))
            })
            .collect::<Result<Vec<f64>, String>>()?;
        Ok(theta.iter().map(|t| -m.gamma * t.to_radians().cos()).collect())
    };
    let surface = SurfaceParams {
        beta: sf.beta,
        alpha: sf.alpha,
        eps: sf.eps(m.length, m.elements),
        gamma_s: gamma_s("contact_angle", &sf.contact_angle)?,
        gamma_s_wetted: gamma_s("contact_angle_wetted", sf.contact_angle_wetted())?,
        max_iterations: sf.max_iterations,
        tolerance: sf.tolerance,
    };
    DmfSurface::new(params, surface, eta0, eta_t0).map_err(|e| e.to_string())
}

impl Membrane {
    pub fn from_scene(scene: &Scene) -> Result<Self, String> {
        let m = &scene.membrane;
        let params = MembraneParams {
            length: m.length,
            elements: m.elements,
            sigma: m.sigma,
            gamma: m.gamma,
            boundary: match m.boundary {
                BoundaryKind::Fixed => Boundary::Fixed,
                BoundaryKind::Periodic => Boundary::Periodic,
            },
            dt: scene.time.dt,
        };
        let compile = |key: &str, src: &str| {
            Formula::compile(src, MEMBRANE_FORMULA_VARS).map_err(|e| format!("membrane.{key}: {e}"))
        };
        let x = scene.membrane_x();
        let eta0 = sample_membrane(&compile("eta0", &m.eta0)?, &x, 0.0, m.length, "eta0")?;
        let eta_t0 = sample_membrane(&compile("eta_t0", &m.eta_t0)?, &x, 0.0, m.length, "eta_t0")?;
        let force = compile("force", &m.force)?;
        let steady_force = if force.uses(1) {
            None
        } else {
            Some(sample_membrane(&force, &x, 0.0, m.length, "force")?)
        };
        let load0 = sample_membrane(&force, &x, 0.0, m.length, "force")?;
        let descent = DescentOptions {
            tolerance: m.tolerance,
            max_iterations: m.max_iterations,
        };
        let solver: Box<dyn MembraneSolver> = if scene.surface() {
            Box::new(surface_solver(scene, &params, &x, &eta0, &eta_t0)?)
        } else {
            crate::build(&m.solver, &params, descent, &eta0, &eta_t0, &load0).map_err(|e| e.to_string())?
        };
        let mut me = Self {
            solver,
            force,
            steady_force,
            length: m.length,
            mesh: Mesh::new(params.length, params.elements, params.boundary).map_err(|e| e.to_string())?,
            dt: scene.time.dt,
            load: vec![0.0; x.len()],
            fluid_load: vec![0.0; x.len()],
            volume0: 0.0,
            last: StepReport::default(),
            work: Work::default(),
        };
        me.volume0 = me.volume();
        me.check_finite().map_err(|e| {
            format!(
                "{e}: the start the scene gives (membrane.sigma, membrane.gamma, membrane.eta0, membrane.eta_t0, \
                 time.dt) is beyond floating-point range"
            )
        })?;
        Ok(me)
    }

    pub fn solver_name(&self) -> &'static str {
        self.solver.name()
    }

    pub fn x(&self) -> &[f64] {
        self.solver.x()
    }

    pub fn nodes(&self) -> usize {
        self.solver.x().len()
    }

    pub fn step_index(&self) -> u64 {
        self.solver.history().step
    }

    /// Time of the current state, computed from the step index so it never drifts.
    pub fn t(&self) -> f64 {
        self.step_index() as f64 * self.dt
    }

    pub fn eta(&self) -> &[f64] {
        &self.solver.history().eta
    }

    /// Backward difference (eta^n - eta^{n-1}) / h: the velocity the boundary moved with over
    /// the last step, which is what a fluid needs to stay consistent with the displacement.
    pub fn eta_t(&self, out: &mut [f64]) {
        let h = self.solver.history();
        for ((o, a), b) in out.iter_mut().zip(&h.eta).zip(&h.eta_prev) {
            *o = (a - b) / self.dt;
        }
    }

    /// Trapezoid-rule area under eta.
    pub fn volume(&self) -> f64 {
        self.mesh.volume(self.eta())
    }

    pub fn volume0(&self) -> f64 {
        self.volume0
    }

    pub fn energy(&self) -> f64 {
        self.solver.energy()
    }

    /// The state at the start of a step, to repeat the step from (implicit coupling).
    pub fn checkpoint(&self) -> Checkpoint {
        Checkpoint {
            history: self.solver.history().clone(),
            last: self.last,
        }
    }

    /// Err unless `c` fits this membrane (a checkpoint read from a file).
    pub fn check_checkpoint(&self, c: &Checkpoint) -> Result<(), String> {
        let (h, own) = (&c.history, self.solver.history());
        if h.eta.len() != own.eta.len() || h.eta_prev.len() != own.eta_prev.len() || h.passed.len() != own.passed.len() {
            return Err(format!(
                "the saved membrane has {} nodes ({} wetted flags), this one {} ({})",
                h.eta.len(),
                h.passed.len(),
                own.eta.len(),
                own.passed.len()
            ));
        }
        Ok(())
    }

    pub fn restore(&mut self, c: &Checkpoint) {
        self.solver.set_history(c.history.clone());
        self.last = c.last;
        self.work = Work::default();
    }

    pub fn last_report(&self) -> StepReport {
        self.last
    }

    /// One step with the fluid's pressure and viscous loads at the nodes (zeros when no fluid).
    pub fn advance(&mut self, f_p: &[f64], f_v: &[f64]) -> Result<StepReport, String> {
        let n = self.nodes();
        if f_p.len() != n || f_v.len() != n {
            return Err(format!(
                "fluid loads have {} and {} values, the membrane has {n} nodes",
                f_p.len(),
                f_v.len()
            ));
        }
        let t = self.t();
        let next = self.step_index() + 1;
        match &self.steady_force {
            Some(f) => self.load.copy_from_slice(f),
            None => {
                for (l, &x) in self.load.iter_mut().zip(self.solver.x()) {
                    *l = self
                        .force
                        .eval(&membrane_args(x, t, self.length))
                        .map_err(|e| format!("step {next}: membrane.force at x = {x}: {e}"))?;
                }
            }
        }
        for ((fl, p), v) in self.fluid_load.iter_mut().zip(f_p).zip(f_v) {
            *fl = p + v;
        }
        let before = self.solver.history().clone();
        for (l, fl) in self.load.iter_mut().zip(&self.fluid_load) {
            *l += fl;
        }
        let report = self.solver.step(&self.load).map_err(|e| e.to_string())?;
        // The work is linear in the load: the force's is the whole less the fluid's.
        let total = self.solver.load_work(&before, &self.load);
        let fluid = self.solver.load_work(&before, &self.fluid_load);
        self.work = Work {
            external: total - fluid,
            fluid,
        };
        self.last = report;
        self.check_finite().map_err(|e| e.to_string())?;
        Ok(report)
    }

    /// Err naming the step and the first quantity of the state that is not finite: each
    /// solver checks what it iterates on, this checks everything the state reports.
    pub fn check_finite(&self) -> Result<(), SolverError> {
        let (step, h) = (self.step_index(), self.solver.history());
        self.mesh.check_finite(step, "eta", &h.eta, 0..self.nodes())?;
        // eta_t as `eta_t` computes it, without a vector per step
        let rate = |i: usize| (h.eta[i] - h.eta_prev[i]) / self.dt;
        if let Some(node) = (0..self.nodes()).find(|&i| !rate(i).is_finite()) {
            let x = self.x()[node];
            return Err(SolverError::NonFinite { step, node, x, quantity: "eta_t" });
        }
        let scalars = [
            ("energy", self.energy()),
            ("volume", self.volume()),
            ("volume multiplier lambda", self.last.lambda),
            ("residual", self.last.residual),
        ];
        match scalars.into_iter().find(|(_, v)| !v.is_finite()) {
            Some((quantity, value)) => Err(SolverError::NonFiniteScalar { step, quantity, value }),
            None => Ok(()),
        }
    }

    /// The state as the wire carries it ([`layout::membrane_out_len`] values).
    pub fn write_state(&self, solve_seconds: f64, out: &mut [f64]) {
        let n = self.nodes();
        out[..n].copy_from_slice(self.eta());
        self.eta_t(&mut out[n..2 * n]);
        let scalars = layout::MembraneScalars {
            volume: self.volume(),
            lambda: self.last.lambda,
            iterations: self.last.iterations as f64,
            residual: self.last.residual,
            energy: self.energy(),
            solve_seconds,
            work_external: self.work.external,
            work_fluid: self.work.fluid,
        };
        scalars.write_to(&mut out[2 * n..]);
        debug_assert_eq!(out.len(), layout::membrane_out_len(n));
    }
}
