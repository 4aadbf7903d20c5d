//! `dmf-exact`: the constrained minimiser of J_n (physics.md eq. 23) by one direct solve.
//!
//! With P1 elements and lumped mass J_n is a quadratic form on the free nodes,
//! J_n(eta) = 1/2 eta^T A eta - b^T eta + const, and its minimiser over
//! {w^T eta = V_free} solves the KKT system A eta = b + lambda w, w^T eta = V_free.
//! A does not change while dt is fixed, so it is factorised once and z = A^{-1} w
//! precomputed; a step is then one tridiagonal solve plus a rank-one volume correction.
//! The quadratic form ([`StepProblem`]) and the solve ([`KktStep`]) are shared with
//! `dmf-newmark` (another elastic weighting) and `dmf-descent` (same form, iterative minimiser).

use crate::mesh::Mesh;
use crate::solver::{History, MembraneParams, MembraneSolver, SolverError, StepReport};
use crate::start;
use crate::tridiag::Factor;

/// How the elastic term of J_n weights the time levels: its gradient is
/// gamma K (c_new eta + c_cur eta^n + c_prev eta^{n-1}).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Elastic {
    /// gamma/2 |eta_x|^2 at the new level (eq. 23): first order, dissipative.
    Implicit,
    /// gamma/8 |(eta + 2 eta^n + eta^{n-1})_x|^2 (Newmark's average acceleration):
    /// second order, energy-conserving.
    AverageAcceleration,
}

impl Elastic {
    /// (c_new, c_cur, c_prev).
    pub fn weights(self) -> [f64; 3] {
        match self {
            Elastic::Implicit => [1.0, 0.0, 0.0],
            Elastic::AverageAcceleration => [0.25, 0.5, 0.25],
        }
    }
}

/// One step's minimisation problem: J_n as a quadratic form on the free nodes, and the volume
/// it is minimised at. V is fixed from eta0, so round-off never accumulates in the volume.
#[derive(Debug, Clone)]
pub struct StepProblem {
    mesh: Mesh,
    sigma: f64,
    gamma: f64,
    dt: f64,
    elastic: Elastic,
    /// Nodal: the held end heights, zero at free nodes.
    ends: Vec<f64>,
    volume: f64,
    free_volume: f64,
}

impl StepProblem {
    pub fn new(params: &MembraneParams, elastic: Elastic, eta0: &[f64]) -> Result<Self, SolverError> {
        params.validate()?;
        let mesh = Mesh::new(params.length, params.elements, params.boundary)?;
        start::check_shape(&mesh, eta0)?;
        let mut ends = eta0.to_vec();
        for i in mesh.free() {
            ends[i] = 0.0;
        }
        Ok(Self {
            volume: mesh.volume(eta0),
            free_volume: mesh.free_volume(eta0),
            mesh,
            sigma: params.sigma,
            gamma: params.gamma,
            dt: params.dt,
            elastic,
            ends,
        })
    }

    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }

    pub fn elastic(&self) -> Elastic {
        self.elastic
    }

    /// The enclosed volume every step restores.
    pub fn volume(&self) -> f64 {
        self.volume
    }

    /// V minus the fixed ends' share: the target of w^T eta over the free nodes.
    pub fn free_volume(&self) -> f64 {
        self.free_volume
    }

    /// sigma hx / h^2: A's mass term, and a lower bound of its spectrum (K is semi-definite).
    pub fn mass(&self) -> f64 {
        self.sigma * self.mesh.hx() / (self.dt * self.dt)
    }

    /// History at n = 0 from the initial data (see [`crate::start`]).
    pub fn initial_history(&self, eta0: &[f64], eta_t0: &[f64], load0: &[f64]) -> Result<History, SolverError> {
        start::initial_history(&self.mesh, self.sigma, self.gamma, self.dt, eta0, eta_t0, load0)
    }

    /// A = sigma/h^2 M + c_new gamma K_ff, factorised.
    pub fn factorise(&self) -> Result<Factor, SolverError> {
        let k = self.elastic.weights()[0] * self.gamma / self.mesh.hx();
        Factor::symmetric_toeplitz(self.mesh.free_count(), self.mass() + 2.0 * k, -k, self.mesh.is_cyclic())
            .map_err(|e| SolverError::Invalid(format!("membrane step matrix: {e}")))
    }

    /// out = A x for a free vector.
    pub fn apply(&self, x: &[f64], out: &mut [f64]) {
        self.mesh.apply_free_stiffness(x, out);
        let elastic = self.elastic.weights()[0] * self.gamma;
        let mass = self.mass();
        for (o, xi) in out.iter_mut().zip(x) {
            *o = mass * xi + elastic * *o;
        }
    }

    /// Lengths of the step's inputs, and a finite load where it acts.
    pub fn check_inputs(&self, history: &History, load: &[f64]) -> Result<(), SolverError> {
        self.mesh.check_len("history eta", &history.eta)?;
        self.mesh.check_len("history eta_prev", &history.eta_prev)?;
        self.mesh.check_len("load", load)?;
        self.mesh.check_finite(history.step + 1, "load", load, self.mesh.free())
    }

    /// b with grad J_n(eta) = A eta_free - b (free vector): inertia, load, and the elastic
    /// pull of the held ends and of the old levels.
    pub fn rhs(&self, history: &History, load: &[f64]) -> Vec<f64> {
        let [c_new, c_cur, c_prev] = self.elastic.weights();
        let known: Vec<f64> = (0..self.mesh.nodes())
            .map(|i| c_new * self.ends[i] + c_cur * history.eta[i] + c_prev * history.eta_prev[i])
            .collect();
        let (mass, hx) = (self.mass(), self.mesh.hx());
        self.mesh
            .free()
            .map(|i| {
                mass * (2.0 * history.eta[i] - history.eta_prev[i]) + hx * load[i]
                    - self.gamma * self.mesh.stiffness_row(&known, i)
            })
            .collect()
    }

    /// The nodal shape with these free values and the held ends.
    pub fn to_nodal(&self, free: &[f64]) -> Vec<f64> {
        let mut eta = self.ends.clone();
        eta[self.mesh.free()].copy_from_slice(free);
        eta
    }

    /// |V(eta) - V| / V.
    pub fn volume_error(&self, eta: &[f64]) -> f64 {
        ((self.mesh.volume(eta) - self.volume) / self.volume).abs()
    }

    /// Checks the new level and makes it current.
    pub fn accept(&self, history: &mut History, eta: Vec<f64>) -> Result<(), SolverError> {
        self.mesh
            .check_finite(history.step + 1, "eta", &eta, 0..self.mesh.nodes())?;
        history.eta_prev = std::mem::replace(&mut history.eta, eta);
        history.step += 1;
        Ok(())
    }

    /// The scheme's discrete energy at (eta^n, eta^{n-1}): kinetic sigma/(2h^2)|eta^n - eta^{n-1}|_M^2
    /// plus gamma/2 q^T K q, q = eta^n (implicit: dissipated) or (eta^n + eta^{n-1})/2
    /// (average acceleration: conserved). K is the full stiffness, so only differences count.
    pub fn energy(&self, history: &History) -> f64 {
        let difference: Vec<f64> = history.eta.iter().zip(&history.eta_prev).map(|(a, b)| a - b).collect();
        let kinetic = self.sigma / (2.0 * self.dt * self.dt) * self.mesh.mass_norm_sq(&difference);
        let elastic = match self.elastic {
            Elastic::Implicit => 0.5 * self.gamma * self.mesh.dirichlet(&history.eta),
            Elastic::AverageAcceleration => {
                let sum: Vec<f64> = history.eta.iter().zip(&history.eta_prev).map(|(a, b)| a + b).collect();
                self.gamma / 8.0 * self.mesh.dirichlet(&sum)
            }
        };
        kinetic + elastic
    }
}

/// The exact KKT solve: A factorised and z = A^{-1} w kept.
#[derive(Debug, Clone)]
pub struct KktStep {
    problem: StepProblem,
    factor: Factor,
    z: Vec<f64>,
    /// w^T z (> 0: A is positive definite).
    wz: f64,
}

impl KktStep {
    pub fn new(problem: StepProblem) -> Result<Self, SolverError> {
        let factor = problem.factorise()?;
        let hx = problem.mesh().hx();
        let mut z = vec![hx; problem.mesh().free_count()];
        factor.solve_in_place(&mut z);
        let wz = hx * z.iter().sum::<f64>();
        Ok(Self { problem, factor, z, wz })
    }

    pub fn problem(&self) -> &StepProblem {
        &self.problem
    }

    /// Checks the inputs, solves for eta^{n+1} and makes it current.
    pub fn advance(&self, history: &mut History, load: &[f64]) -> Result<StepReport, SolverError> {
        self.problem.check_inputs(history, load)?;
        let mut eta = self.problem.rhs(history, load);
        self.factor.solve_in_place(&mut eta);
        let hx = self.problem.mesh().hx();
        let lambda = (self.problem.free_volume() - hx * eta.iter().sum::<f64>()) / self.wz;
        for (e, z) in eta.iter_mut().zip(&self.z) {
            *e += lambda * z;
        }
        let eta = self.problem.to_nodal(&eta);
        let residual = self.problem.volume_error(&eta);
        self.problem.accept(history, eta)?;
        Ok(StepReport {
            iterations: 1,
            residual,
            lambda,
        })
    }
}

/// A discrete Morse flow minimised exactly through its KKT system: `dmf-exact` with the
/// paper's elastic term (eq. 23), `dmf-newmark` with the average-acceleration one.
#[derive(Debug, Clone)]
pub struct DirectDmf {
    kkt: KktStep,
    history: History,
}

impl DirectDmf {
    pub fn new(
        params: &MembraneParams,
        elastic: Elastic,
        eta0: &[f64],
        eta_t0: &[f64],
        load0: &[f64],
    ) -> Result<Self, SolverError> {
        let problem = StepProblem::new(params, elastic, eta0)?;
        let history = problem.initial_history(eta0, eta_t0, load0)?;
        Ok(Self {
            kkt: KktStep::new(problem)?,
            history,
        })
    }
}

/// `dmf-exact`: the paper's scheme (eq. 23), minimised exactly.
pub fn new(params: &MembraneParams, eta0: &[f64], eta_t0: &[f64], load0: &[f64]) -> Result<DirectDmf, SolverError> {
    DirectDmf::new(params, Elastic::Implicit, eta0, eta_t0, load0)
}

impl MembraneSolver for DirectDmf {
    fn name(&self) -> &'static str {
        match self.kkt.problem().elastic() {
            Elastic::Implicit => "dmf-exact",
            Elastic::AverageAcceleration => "dmf-newmark",
        }
    }

    fn x(&self) -> &[f64] {
        self.kkt.problem().mesh().x()
    }

    fn history(&self) -> &History {
        &self.history
    }

    fn set_history(&mut self, history: History) {
        self.history = history;
    }

    fn step(&mut self, load: &[f64]) -> Result<StepReport, SolverError> {
        self.kkt.advance(&mut self.history, load)
    }

    /// dmf-exact: non-increasing without load (the scheme dissipates it); dmf-newmark:
    /// E_{n-1/2}, constant without load.
    fn energy(&self) -> f64 {
        self.kkt.problem().energy(&self.history)
    }

    /// dmf-newmark's balance of E_{n+1/2} takes the load over the centred increment
    /// (eta^{n+1} - eta^{n-1}) / 2.
    fn load_work(&self, before: &History, load: &[f64]) -> f64 {
        let x = self.x();
        match self.kkt.problem().elastic() {
            Elastic::Implicit => crate::solver::increment_work(x, load, &self.history.eta, &before.eta),
            Elastic::AverageAcceleration => {
                0.5 * crate::solver::increment_work(x, load, &self.history.eta, &before.eta_prev)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::Boundary;

    fn params(boundary: Boundary) -> MembraneParams {
        MembraneParams {
            length: 1.0,
            elements: 12,
            sigma: 1.5,
            gamma: 0.7,
            boundary,
            dt: 0.05,
        }
    }

    #[test]
    fn step_satisfies_the_kkt_system() {
        for boundary in [Boundary::Fixed, Boundary::Periodic] {
            let p = params(boundary);
            let mesh = Mesh::new(p.length, p.elements, boundary).unwrap();
            let eta0: Vec<f64> = mesh.x().iter().map(|x| 1.0 + 0.3 * x + 0.1 * (5.0 * x).sin()).collect();
            let zero = vec![0.0; mesh.nodes()];
            let load: Vec<f64> = mesh.x().iter().map(|x| 0.4 - x).collect();
            let mut solver = new(&p, &eta0, &zero, &zero).unwrap();
            let before = solver.history().clone();
            let report = solver.step(&load).unwrap();
            let problem = solver.kkt.problem();
            let eta = &solver.history().eta;
            // grad J_n = A eta - b = lambda w at the constrained minimiser.
            let free = &eta[mesh.free()];
            let mut a_eta = vec![0.0; free.len()];
            problem.apply(free, &mut a_eta);
            let b = problem.rhs(&before, &load);
            for (ae, bi) in a_eta.iter().zip(&b) {
                let g = ae - bi;
                assert!((g - report.lambda * mesh.hx()).abs() < 1e-9 * bi.abs());
            }
            assert!(report.residual < 1e-14);
            if boundary == Boundary::Fixed {
                assert_eq!((eta[0], eta[p.elements]), (eta0[0], eta0[p.elements]));
            }
        }
    }

    /// Energy after = energy before + the load's work - what the scheme dissipates: nothing
    /// for dmf-newmark (to rounding), for dmf-exact sigma/(2h^2)|eta^{n+1} - 2 eta^n +
    /// eta^{n-1}|_M^2 + gamma/2 |eta^{n+1} - eta^n|_K^2 >= 0.
    #[test]
    fn the_load_work_closes_each_scheme_s_energy_balance() {
        for boundary in [Boundary::Fixed, Boundary::Periodic] {
            let p = params(boundary);
            let mesh = Mesh::new(p.length, p.elements, boundary).unwrap();
            let eta0: Vec<f64> = mesh.x().iter().map(|x| 1.0 + 0.1 * (2.0 * std::f64::consts::PI * x).sin()).collect();
            let zero = vec![0.0; mesh.nodes()];
            for (step, elastic) in [(new as fn(&_, &_, &_, &_) -> _, Elastic::Implicit), (crate::dmf_newmark::new, Elastic::AverageAcceleration)] {
                let mut solver = step(&p, &eta0, &zero, &zero).unwrap();
                for n in 0..20 {
                    let load: Vec<f64> = mesh.x().iter().map(|x| (0.4 - x) * (0.3 * n as f64).cos()).collect();
                    let (before, e0) = (solver.history().clone(), solver.energy());
                    solver.step(&load).unwrap();
                    let lost = e0 + solver.load_work(&before, &load) - solver.energy();
                    let h = solver.history();
                    let scale = e0.abs() + solver.energy().abs();
                    match elastic {
                        Elastic::AverageAcceleration => assert!(lost.abs() < 1e-12 * scale, "{boundary:?} step {n}: {lost}"),
                        Elastic::Implicit => {
                            let acc: Vec<f64> = (0..mesh.nodes()).map(|i| h.eta[i] - 2.0 * before.eta[i] + before.eta_prev[i]).collect();
                            let inc: Vec<f64> = (0..mesh.nodes()).map(|i| h.eta[i] - before.eta[i]).collect();
                            let scheme = p.sigma / (2.0 * p.dt * p.dt) * mesh.mass_norm_sq(&acc)
                                + 0.5 * p.gamma * mesh.dirichlet(&inc);
                            assert!(
                                (lost - scheme).abs() < 1e-9 * scale,
                                "{boundary:?} step {n}: lost {lost}, the scheme's dissipation {scheme}"
                            );
                        }
                    }
                }
            }
        }
    }
}
