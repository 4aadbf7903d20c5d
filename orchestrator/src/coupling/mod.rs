//! The coupling layer: how the orchestrator turns two solvers into one time step.
//!
//! An implicit step is a fixed-point problem on the interface data x (the loads the fluid
//! puts on the membrane): x = H(x), where H runs the membrane with loads x and then the
//! fluid with the membrane's new boundary. Plain iteration diverges when the fluid's added
//! mass outweighs the membrane; the accelerators below make it converge. Solvers know
//! nothing of this: they only repeat a step when asked.

pub mod aitken;
pub mod divergence;
pub mod iqn_ils;
pub mod relaxation;
pub mod scheme;

/// Turns the last input x_k and its image H(x_k) into the next input x_{k+1}.
pub trait Acceleration: Send {
    /// `x`: what the solvers were given; `hx`: what came back. Writes x_{k+1} into `next`.
    fn next(&mut self, x: &[f64], hx: &[f64], next: &mut [f64]);
    /// The time step converged: forget per-step state (IQN-ILS keeps what it reuses).
    fn end_step(&mut self);
    /// The relaxation factor of the last update, for the log (1 for quasi-Newton updates).
    fn relaxation(&self) -> f64;
    /// Forget everything learnt, past steps included: the iteration is not converging and what
    /// was reused may be what misleads it.
    fn restart(&mut self) {
        self.end_step();
    }
    /// What it has learnt, for a checkpoint.
    fn memory(&self) -> Memory;
    /// Take back what [`Acceleration::memory`] gave; Err if it is another acceleration's.
    fn recall(&mut self, memory: Memory) -> Result<(), String>;
}

/// What an acceleration carries from one step (or iteration) to the next: all a resumed run
/// needs to update the loads as the run that saved it would have.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Memory {
    /// Constant relaxation learns nothing.
    None,
    Aitken(aitken::Aitken),
    IqnIls(iqn_ils::IqnIls),
}

impl Memory {
    fn name(&self) -> &'static str {
        match self {
            Memory::None => "constant",
            Memory::Aitken(_) => "aitken",
            Memory::IqnIls(_) => "iqnils",
        }
    }

    /// The error for a memory that is not `own`'s kind.
    pub(crate) fn mismatch(&self, own: &str) -> String {
        format!("the checkpoint's coupling acceleration is {}, the scene's {own}", self.name())
    }
}

/// ||a - b||_2 / max(||b||_2, floor): the relative change the convergence test uses.
pub fn relative_change(a: &[f64], b: &[f64], floor: f64) -> f64 {
    let d: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt();
    let n: f64 = b.iter().map(|y| y * y).sum::<f64>().sqrt();
    d / n.max(floor)
}

#[cfg(test)]
pub(crate) mod test_problem {
    /// H(x) = A x + c with A = -k I + a small off-diagonal coupling: plain iteration diverges
    /// for k > 1, as a light membrane on a heavy fluid does (the added-mass effect).
    pub fn h(x: &[f64], k: f64) -> Vec<f64> {
        let n = x.len();
        (0..n)
            .map(|i| {
                let left = if i > 0 { x[i - 1] } else { 0.0 };
                let right = if i + 1 < n { x[i + 1] } else { 0.0 };
                -k * x[i] + 0.1 * (left + right) + 1.0 + i as f64 / n as f64
            })
            .collect()
    }

    /// Iterations to reach |H(x) - x| / |H(x)| < 1e-10 from x = 0, or None after `max`.
    pub fn iterations(acc: &mut dyn super::Acceleration, n: usize, k: f64, max: usize) -> Option<usize> {
        let mut x = vec![0.0; n];
        let mut next = vec![0.0; n];
        for it in 1..=max {
            let hx = h(&x, k);
            if super::relative_change(&hx, &x, 1e-300) < 1e-10 {
                return Some(it);
            }
            acc.next(&x, &hx, &mut next);
            std::mem::swap(&mut x, &mut next);
        }
        None
    }
}
