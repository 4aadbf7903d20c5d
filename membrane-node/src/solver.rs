//! The interface every membrane solver implements, and the data it shares.

use schemas::scene::MembraneSolverKind;
use thiserror::Error;

/// How the membrane ends behave.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Boundary {
    /// Heights at x = 0 and x = L are held at their initial values (a sealed glass rim).
    Fixed,
    /// x = L is identified with x = 0 (the pump channel).
    Periodic,
}

/// A membrane problem: geometry, material and time step. Plain data; the scene fills it.
#[derive(Debug, Clone, PartialEq)]
pub struct MembraneParams {
    /// Length L of the interval [0, L].
    pub length: f64,
    /// Number of P1 elements M on the uniform mesh.
    pub elements: usize,
    /// Areal density sigma (> 0).
    pub sigma: f64,
    /// Tension gamma (> 0).
    pub gamma: f64,
    pub boundary: Boundary,
    /// Time step h (> 0).
    pub dt: f64,
}

/// What one step reports besides the new shape.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct StepReport {
    /// Minimiser iterations (1 for the direct solvers).
    pub iterations: u32,
    /// The solver's convergence measure (0 for direct solvers up to round-off; see each solver).
    pub residual: f64,
    /// Volume multiplier lambda_n of this step (a force density).
    pub lambda: f64,
}

/// A failure inside a solver: always names the step, and where it applies the node and quantity.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum SolverError {
    #[error("step {step}: {quantity} is not finite at node {node} (x = {x})")]
    NonFinite {
        step: u64,
        node: usize,
        x: f64,
        quantity: &'static str,
    },
    #[error("step {step}: the membrane's {quantity} is not finite ({value})")]
    NonFiniteScalar {
        step: u64,
        quantity: &'static str,
        value: f64,
    },
    #[error("step {step}: {solver} did not converge in {iterations} iterations (residual {residual:e} > tolerance {tolerance:e})")]
    NotConverged {
        step: u64,
        solver: &'static str,
        iterations: u32,
        residual: f64,
        tolerance: f64,
    },
    #[error("{0}")]
    Invalid(String),
}

/// The time levels a step needs; cloning it is a checkpoint (implicit coupling repeats a step from one).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct History {
    /// Step index n of `eta`.
    pub step: u64,
    /// eta^n at every node (fixed ends included).
    pub eta: Vec<f64>,
    /// eta^{n-1} at every node.
    pub eta_prev: Vec<f64>,
    /// Nodes a drop's bulk has covered (`dmf-surface`'s wetted floor); empty for the others.
    pub passed: Vec<bool>,
}

/// A discrete-Morse-flow membrane solver: each step minimises J_n over the constant-volume set.
pub trait MembraneSolver: Send {
    /// The name used in scene files (`membrane.solver`).
    fn name(&self) -> &'static str;
    /// Node positions x_i (M + 1 for fixed ends, M for periodic).
    fn x(&self) -> &[f64];
    /// The current and previous levels.
    fn history(&self) -> &History;
    /// Replace the current levels (restore a checkpoint).
    fn set_history(&mut self, history: History);
    /// Advance eta^n -> eta^{n+1} under the nodal load density `load` (f + f_p + f_v at t_n),
    /// one value per node; entries at fixed ends are ignored.
    fn step(&mut self, load: &[f64]) -> Result<StepReport, SolverError>;
    /// The discrete energy the scheme dissipates (dmf) or conserves (newmark), without load work.
    fn energy(&self) -> f64;
    /// The work `load` did over the step just taken from `before`, in the scheme's own energy
    /// balance: energy after = energy before + the work of every load - what the scheme
    /// dissipates. First-order schemes: hx sum load_i (eta_i^{n+1} - eta_i^n), the fixed ends
    /// (which do not move) left out.
    fn load_work(&self, before: &History, load: &[f64]) -> f64 {
        increment_work(self.x(), load, &self.history().eta, &before.eta)
    }
}

/// hx sum load_i (to_i - from_i) over the nodes that moved (a fixed end's load is never read).
pub fn increment_work(x: &[f64], load: &[f64], to: &[f64], from: &[f64]) -> f64 {
    let hx = if x.len() > 1 { x[1] - x[0] } else { 0.0 };
    let sum: f64 = load
        .iter()
        .zip(to.iter().zip(from))
        .filter(|(_, (a, b))| a != b)
        .map(|(l, (a, b))| l * (a - b))
        .sum();
    hx * sum
}

impl MembraneParams {
    /// Rejects parameters no solver can run with, naming the offending one.
    pub fn validate(&self) -> Result<(), SolverError> {
        for (name, value) in [
            ("length", self.length),
            ("sigma", self.sigma),
            ("gamma", self.gamma),
            ("dt", self.dt),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(SolverError::Invalid(format!(
                    "membrane parameter `{name}` must be positive and finite, got {value}"
                )));
            }
        }
        if self.elements < 2 {
            return Err(SolverError::Invalid(format!(
                "membrane parameter `elements` must be at least 2, got {}",
                self.elements
            )));
        }
        Ok(())
    }
}

/// Builds the solver a scene names (one of [`MembraneSolverKind::WAVE_SOLVERS`]), started
/// from eta0, eta_t0 and the load at t = 0 (see [`crate::start`]); `descent` applies to
/// `dmf-descent` only.
pub fn build(
    kind: &MembraneSolverKind,
    params: &MembraneParams,
    descent: crate::dmf_descent::DescentOptions,
    eta0: &[f64],
    eta_t0: &[f64],
    load0: &[f64],
) -> Result<Box<dyn MembraneSolver>, SolverError> {
    use crate::{dmf_descent::DmfDescent, dmf_exact, dmf_newmark};
    let expected = MembraneSolverKind::names(&MembraneSolverKind::WAVE_SOLVERS);
    Ok(match kind {
        MembraneSolverKind::DmfDescent => Box::new(DmfDescent::new(params, descent, eta0, eta_t0, load0)?),
        MembraneSolverKind::DmfExact => Box::new(dmf_exact::new(params, eta0, eta_t0, load0)?),
        MembraneSolverKind::DmfNewmark => Box::new(dmf_newmark::new(params, eta0, eta_t0, load0)?),
        MembraneSolverKind::Outside(name) => {
            return Err(SolverError::Invalid(format!(
                "unknown membrane solver `{name}`; expected one of {expected}"
            )))
        }
        other @ (MembraneSolverKind::None | MembraneSolverKind::DmfSurface) => {
            return Err(SolverError::Invalid(format!(
                "membrane solver `{other}` is not built from the membrane's parameters alone; expected one of \
                 {expected}"
            )))
        }
    })
}
