//! The first two time levels from the initial data (eta0, eta_t0, load at t = 0).
//!
//! The schemes need eta^n and eta^{n-1}. Rather than take eta^1 from the scene, the state
//! starts at n = 0 with a virtual level
//!
//! ```text
//! eta^{-1} = eta^0 - h v0 + h^2/2 a0,
//! ```
//!
//! a Taylor step backwards, so the ordinary first step yields eta^1 to second order.
//! Here a0 = M^{-1}(-gamma K eta^0 + F0 + lambda0 w) / sigma is the semi-discrete
//! acceleration, with lambda0 chosen so that w^T a0 = 0 (the constraint's second derivative).
//!
//! v0 is eta_t0 made volume-neutral: a velocity with nonzero weighted mean over the free
//! nodes would change the enclosed volume, which the constraint forbids, so that mean is
//! subtracted (the M-orthogonal projection onto w^T v = 0). Values of eta_t0 and the load at
//! fixed ends are ignored; eta^{-1} = eta^0 there.

use crate::mesh::Mesh;
use crate::solver::{History, SolverError};

/// An initial shape must match the mesh, be finite and enclose a positive volume.
pub fn check_shape(mesh: &Mesh, eta0: &[f64]) -> Result<(), SolverError> {
    mesh.check_len("eta0", eta0)?;
    check_finite(mesh, "eta0", eta0, 0..mesh.nodes())?;
    let volume = mesh.volume(eta0);
    if volume.is_nan() || volume <= 0.0 {
        return Err(SolverError::Invalid(format!(
            "eta0 encloses volume {volume}; the membrane must enclose a positive volume above y = 0"
        )));
    }
    Ok(())
}

/// History at n = 0 (see the module doc).
pub fn initial_history(
    mesh: &Mesh,
    sigma: f64,
    gamma: f64,
    dt: f64,
    eta0: &[f64],
    eta_t0: &[f64],
    load0: &[f64],
) -> Result<History, SolverError> {
    check_shape(mesh, eta0)?;
    mesh.check_len("eta_t0", eta_t0)?;
    mesh.check_len("initial load", load0)?;
    check_finite(mesh, "eta_t0", eta_t0, mesh.free())?;
    check_finite(mesh, "initial load", load0, mesh.free())?;

    let free = mesh.free();
    let count = free.len() as f64;
    let hx = mesh.hx();
    // Force density at each free node without the multiplier: gamma eta_xx + f.
    let force: Vec<f64> = free
        .clone()
        .map(|i| -gamma * mesh.stiffness_row(eta0, i) / hx + load0[i])
        .collect();
    let lambda0 = -force.iter().sum::<f64>() / count;
    let mean_velocity = eta_t0[free.clone()].iter().sum::<f64>() / count;

    let mut eta_prev = eta0.to_vec();
    for (j, i) in free.enumerate() {
        let a0 = (force[j] + lambda0) / sigma;
        let v0 = eta_t0[i] - mean_velocity;
        eta_prev[i] = eta0[i] - dt * v0 + 0.5 * dt * dt * a0;
    }
    check_finite(mesh, "the virtual level eta^{-1}", &eta_prev, mesh.free())?;
    Ok(History {
        step: 0,
        eta: eta0.to_vec(),
        eta_prev,
        passed: Vec::new(),
    })
}

fn check_finite(mesh: &Mesh, quantity: &str, v: &[f64], nodes: std::ops::Range<usize>) -> Result<(), SolverError> {
    match nodes.clone().find(|&i| !v[i].is_finite()) {
        Some(i) => Err(SolverError::Invalid(format!(
            "{quantity} is not finite at node {i} (x = {}): {}",
            mesh.x()[i],
            v[i]
        ))),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::Boundary;

    #[test]
    fn virtual_level_is_a_backward_taylor_step() {
        // eta0 = 1 + x(1 - x): eta_xx = -2 everywhere, so with gamma = 1, sigma = 2 and no load the
        // acceleration before the constraint is -1 and lambda0 = 1 cancels it: a0 = 0.
        let mesh = Mesh::new(1.0, 8, Boundary::Fixed).unwrap();
        let eta0: Vec<f64> = mesh.x().iter().map(|x| 1.0 + x * (1.0 - x)).collect();
        let eta_t0 = vec![0.5; mesh.nodes()];
        let load = vec![0.0; mesh.nodes()];
        let h = 0.01;
        let history = initial_history(&mesh, 2.0, 1.0, h, &eta0, &eta_t0, &load).unwrap();
        // The uniform velocity is pure volume change: removed, so eta^{-1} = eta^0.
        for (a, b) in history.eta_prev.iter().zip(&eta0) {
            assert!((a - b).abs() < 1e-15);
        }
        assert_eq!(history.step, 0);
    }

    #[test]
    fn virtual_level_keeps_the_volume() {
        let mesh = Mesh::new(2.0, 10, Boundary::Periodic).unwrap();
        let eta0: Vec<f64> = mesh.x().iter().map(|x| 1.0 + 0.3 * (3.0 * x).sin()).collect();
        let eta_t0: Vec<f64> = mesh.x().iter().map(|x| 0.2 + x.cos()).collect();
        let load: Vec<f64> = mesh.x().iter().map(|x| x * x).collect();
        let history = initial_history(&mesh, 1.0, 3.0, 0.1, &eta0, &eta_t0, &load).unwrap();
        let v0 = mesh.volume(&eta0);
        assert!((mesh.volume(&history.eta_prev) - v0).abs() < 1e-14 * v0);
    }

    #[test]
    fn bad_initial_data_is_invalid() {
        let mesh = Mesh::new(1.0, 4, Boundary::Fixed).unwrap();
        let ok = vec![1.0; 5];
        let run =
            |eta0: &[f64], eta_t0: &[f64], load: &[f64]| initial_history(&mesh, 1.0, 1.0, 0.1, eta0, eta_t0, load);
        assert!(matches!(run(&[1.0; 4], &ok, &ok), Err(SolverError::Invalid(m)) if m.contains("eta0 has 4 values")));
        assert!(matches!(run(&[-1.0; 5], &ok, &ok), Err(SolverError::Invalid(m)) if m.contains("positive volume")));
        let mut nan = ok.clone();
        nan[2] = f64::NAN;
        assert!(
            matches!(run(&ok, &nan, &ok), Err(SolverError::Invalid(m)) if m.contains("eta_t0 is not finite at node 2"))
        );
        // Fixed-end values of velocity and load are ignored, even when not finite.
        let mut end = ok.clone();
        end[4] = f64::INFINITY;
        assert!(run(&ok, &end, &end).is_ok());
    }
}
