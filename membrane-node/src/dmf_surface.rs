//! The virtual surface membrane of a droplet (physics.md section 5, eq. 35) as a discrete
//! Morse flow over eta >= 0 with the volume fixed and the contact line free.
//!
//! Step n -> n+1 minimises, over eta >= 0 with w^T eta = V (lumped P1 quadrature weights w),
//!
//! ```text
//! J(eta) = sum_i w_i [ beta chi_i (eta_i - 2 a_i + b_i)^2 / (2 h^2) + alpha (eta_i - a_i)^2 / (2 h)
//!                      + c_i chi_eps(eta_i) - F_i eta_i ]  +  gamma_g/2 eta^T K eta
//! ```
//!
//! with a = eta^n, b = eta^{n-1}, chi_i = [a_i > 0] (the wetted set of the previous step),
//! c_i = gamma_g + gamma_s(x_i) = gamma_g (1 - cos theta_i) and chi_eps(s) = chi(s / eps) a
//! smoothed indicator (see [`chi`]). Its first variation is eq. (35); on dry nodes the bound's
//! multiplier takes up lambda. Across the foot where chi_eps ramps up, the first integral of
//! (35) gives gamma_g eta_x^2 = 2 c at the foot's top, Young's law (37), for any eps.
//!
//! J is not convex (chi_eps has a concave part). Each iteration minimises a quadratic model of
//! J over the constraints exactly, by a primal-dual active-set method (one tridiagonal solve per
//! iteration): Newton's model, then its convex part, each backtracked until J falls, and as a
//! last resort a majorant (chi's tangent plus its curvature bound), whose minimiser always
//! lowers J. The step ends when J's stationarity residual is below the tolerance.
//!
//! The ramp's choice matters on a mesh (measured in docs/droplet.md): chi's slope at 0 is what
//! keeps a dry node dry, and a kink anywhere else (the linear ramp min(t, 1)) pins the contact
//! line between nodes, within a band of angles ~ hx / eps wide. The smooth chi with slope 1 at
//! 0 and eps = 4 elements (the default) pins least; refining the mesh and, more slowly, eps
//! brings the error down.
//!
//! *Not in the paper:* the minimiser, the ramp's shape and the wetted-floor memory
//! (`passed`: the initial footprint, and nodes the drop's bulk has covered since, eta >= eps,
//! take `gamma_s_wetted`; a node merely in the advancing foot is not yet wetted, so the front
//! meets dry floor and the rear recedes over wetted floor).

use crate::mesh::Mesh;
use crate::solver::{Boundary, History, MembraneParams, MembraneSolver, SolverError, StepReport};
use crate::tridiag::Thomas;

/// The droplet's surface model beyond [`MembraneParams`] (whose `gamma` is gamma_g and whose
/// `sigma` is not used).
#[derive(Debug, Clone, PartialEq)]
pub struct SurfaceParams {
    /// Inertia beta on the wetted set. 0 for slow motion without oscillation (the default).
    pub beta: f64,
    /// Damping alpha of eta_t: sets the time scale of the contact line's motion.
    pub alpha: f64,
    /// Height over which chi_eps ramps from 0 to 1.
    pub eps: f64,
    /// gamma_s at each node on a floor the drop has not wetted (nodal; = -gamma_g cos theta).
    pub gamma_s: Vec<f64>,
    /// gamma_s at each node once the drop has wetted it (the paper's wetted floor).
    pub gamma_s_wetted: Vec<f64>,
    /// Majorise-minimise iterations per step at most.
    pub max_iterations: u32,
    /// A step is done when J's relative stationarity residual is below this.
    pub tolerance: f64,
}

/// Active-set iterations per convex subproblem at most (they terminate in a handful).
const MAX_ACTIVE_SET_ITERATIONS: u32 = 500;

/// The same for a Newton model: one whose active set does not settle this fast is
/// indefinite, and the next model takes over.
const MAX_NEWTON_ACTIVE_SET_ITERATIONS: u32 = 6;

pub struct DmfSurface {
    mesh: Mesh,
    gamma: f64,
    dt: f64,
    p: SurfaceParams,
    /// The volume every step keeps (the ends are dry, so it is the free nodes' w^T eta).
    volume: f64,
    history: History,
}

impl DmfSurface {
    pub fn new(
        params: &MembraneParams,
        surface: SurfaceParams,
        eta0: &[f64],
        eta_t0: &[f64],
    ) -> Result<Self, SolverError> {
        params.validate()?;
        if params.boundary != Boundary::Fixed {
            return Err(SolverError::Invalid(
                "dmf-surface needs `boundary = \"fixed\"`: the drop's domain ends on dry floor".into(),
            ));
        }
        let mesh = Mesh::new(params.length, params.elements, params.boundary)?;
        let n = mesh.nodes();
        for (name, value) in [("beta", surface.beta), ("alpha", surface.alpha)] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(SolverError::Invalid(format!(
                    "surface parameter `{name}` must be non-negative and finite, got {value}"
                )));
            }
        }
        if !(surface.eps.is_finite() && surface.eps > 0.0) {
            return Err(SolverError::Invalid(format!(
                "surface parameter `eps` must be positive and finite, got {}",
                surface.eps
            )));
        }
        for (name, v) in [
            ("gamma_s", &surface.gamma_s),
            ("gamma_s_wetted", &surface.gamma_s_wetted),
        ] {
            mesh.check_len(name, v)?;
            if let Some(i) = v.iter().position(|g| !(g.is_finite() && params.gamma + g >= 0.0)) {
                return Err(SolverError::Invalid(format!(
                    "surface `{name}` = {} at x = {}: gamma_g + gamma_s must be >= 0 (a contact angle in [0, 180] degrees)",
                    v[i],
                    mesh.x()[i]
                )));
            }
        }
        if !(surface.tolerance.is_finite() && surface.tolerance > 0.0) {
            return Err(SolverError::Invalid(format!(
                "surface parameter `tolerance` must be positive, got {}",
                surface.tolerance
            )));
        }
        if surface.max_iterations == 0 {
            return Err(SolverError::Invalid(
                "surface parameter `max_iterations` must be at least 1".into(),
            ));
        }
        crate::start::check_shape(&mesh, eta0)?;
        mesh.check_len("eta_t0", eta_t0)?;
        if let Some(i) = eta0.iter().position(|&e| e < 0.0) {
            return Err(SolverError::Invalid(format!(
                "eta0 = {} < 0 at x = {}: a surface membrane lies on or above the floor",
                eta0[i],
                mesh.x()[i]
            )));
        }
        if eta0[0] != 0.0 || eta0[n - 1] != 0.0 {
            return Err(SolverError::Invalid(format!(
                "eta0 must be 0 at both ends (dry floor), got {} and {}",
                eta0[0],
                eta0[n - 1]
            )));
        }
        if let Some(i) = eta_t0.iter().position(|v| !v.is_finite()) {
            return Err(SolverError::Invalid(format!(
                "eta_t0 is not finite at x = {}",
                mesh.x()[i]
            )));
        }
        // A backward step of the initial velocity, kept on the floor: only beta > 0 reads it.
        let eta_prev = eta0
            .iter()
            .zip(eta_t0)
            .map(|(&e, &v)| if e > 0.0 { (e - params.dt * v).max(0.0) } else { 0.0 })
            .collect();
        let history = History {
            step: 0,
            eta: eta0.to_vec(),
            eta_prev,
            // The drop has been where it starts: its whole footprint is wetted floor.
            passed: eta0.iter().map(|&e| e > 0.0).collect(),
        };
        Ok(Self {
            volume: mesh.free_volume(eta0),
            mesh,
            gamma: params.gamma,
            dt: params.dt,
            p: surface,
            history,
        })
    }

    /// c_i = gamma_g + gamma_s at node i, for the floor's state in `passed`.
    fn wetting(&self, i: usize) -> f64 {
        let g = if self.history.passed[i] {
            self.p.gamma_s_wetted[i]
        } else {
            self.p.gamma_s[i]
        };
        self.gamma + g
    }
}

/// A quadratic model's subproblem: min 1/2 eta^T A eta - b^T eta over eta >= 0, w^T eta = V,
/// on the free nodes, A = diag(d) + gamma K tridiagonal (an M-matrix, except for a Newton
/// model where chi is concave).
struct Subproblem<'a> {
    d: &'a [f64],
    off: f64,
    w: f64,
    volume: f64,
}

impl Subproblem<'_> {
    /// Primal-dual active set (Hintermüller, Ito & Kunisch 2002) from the active set `active`
    /// (nodes held at 0): solve on the inactive nodes with the volume multiplier, then free
    /// active nodes whose bound force pulls down and hold inactive ones that went negative.
    /// `spent` counts the tridiagonal solves, whether or not it settles.
    fn solve(&self, b: &[f64], active: &mut [bool], limit: u32, spent: &mut u32) -> Result<Vec<f64>, String> {
        let n = self.d.len();
        let mut eta = vec![0.0; n];
        let mut z = vec![0.0; n];
        let (mut diag, mut band) = (Vec::with_capacity(n), Vec::with_capacity(n));
        let mut lu: Option<Thomas> = None;
        for _ in 0..limit {
            *spent += 1;
            // Held nodes are rows of the identity, decoupled from the rest: the solve needs only
            // the window spanning the free ones (the drop, not the whole floor).
            let (Some(first), Some(last)) = (active.iter().position(|a| !a), active.iter().rposition(|a| !a)) else {
                return Err("every node is held on the floor: the drop has no volume left to carry".into());
            };
            let window = first..last + 1;
            diag.clear();
            diag.extend(
                window
                    .clone()
                    .map(|i| if active[i] { 1.0 } else { self.d[i] - 2.0 * self.off }),
            );
            band.clear();
            band.extend(
                window
                    .clone()
                    .skip(1)
                    .map(|i| if active[i - 1] || active[i] { 0.0 } else { self.off }),
            );
            let lu = match lu.as_mut() {
                Some(f) => {
                    f.refactor(&band, &diag, &band).map_err(|e| e.to_string())?;
                    f
                }
                None => lu.insert(Thomas::new(&band, &diag, &band).map_err(|e| e.to_string())?),
            };
            for i in 0..n {
                (eta[i], z[i]) = if active[i] { (0.0, 0.0) } else { (b[i], self.w) };
            }
            lu.solve_in_place(&mut eta[window.clone()]);
            lu.solve_in_place(&mut z[window]);
            let wz: f64 = self.w * z.iter().sum::<f64>();
            if wz <= 0.0 {
                // Only a Newton model with chi's concave curvature can do this (the others are
                // M-matrices): it is not positive definite on the free nodes.
                return Err("the quadratic model is not positive definite on the free nodes".into());
            }
            let lambda = (self.volume - self.w * eta.iter().sum::<f64>()) / wz;
            for (e, zi) in eta.iter_mut().zip(&z) {
                *e += lambda * zi;
            }
            let mut changed = false;
            for i in 0..n {
                let now = if active[i] {
                    let left = if i > 0 { eta[i - 1] } else { 0.0 };
                    let right = if i + 1 < n { eta[i + 1] } else { 0.0 };
                    // The bound's force, (A eta - b - lambda w)_i, must push up to stay active.
                    self.off * (left + right) - b[i] - lambda * self.w > 0.0
                } else {
                    eta[i] < 0.0
                };
                changed |= now != active[i];
                active[i] = now;
            }
            if !changed {
                return Ok(eta);
            }
        }
        Err(format!("the active-set iteration did not settle in {limit} iterations"))
    }
}

/// chi(t) = t^2 (3 - 2 t) + k t (1 - t)^2 on [0, 1] and 1 above: C1 except at t = 0, where
/// its slope k is the threshold a dry node's lifting force must beat (with k = 0 the volume
/// multiplier would lift every dry node into a film). Returns chi and its first two
/// derivatives in t.
fn chi(t: f64) -> (f64, f64, f64) {
    if t >= 1.0 {
        return (1.0, 0.0, 0.0);
    }
    let (u, k) = (1.0 - t, WETTING_THRESHOLD);
    (
        t * t * (3.0 - 2.0 * t) + k * t * u * u,
        6.0 * t * u + k * u * (1.0 - 3.0 * t),
        6.0 - 12.0 * t + k * (6.0 * t - 4.0),
    )
}

/// chi's slope at t = 0 (see [`chi`]). A dry node feels a band of forces, k c hx / eps wide,
/// that do not lift it; k must exceed about 2 eps / (s R) (foot width over drop radius) or
/// lambda lifts the floor around the drop. k = 1, the linear ramp's slope, always does.
const WETTING_THRESHOLD: f64 = 1.0;

/// An upper bound of chi'' on [0, 1] (it is 6 - 12 t + k (6 t - 4) there, 0 above).
const CHI_CURVATURE: f64 = 6.0 - 4.0 * WETTING_THRESHOLD;

/// The local model of chi_eps a descent iteration minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Model {
    Newton,
    Convexified,
    Majorant,
}

/// One step's functional J on the free nodes: 1/2 eta^T A eta - base^T eta + sum w c chi_eps(eta),
/// A = diag(d) + gamma K, minimised over eta >= 0, w^T eta = volume.
struct StepFunctional {
    d: Vec<f64>,
    base: Vec<f64>,
    /// c_i = gamma_g + gamma_s.
    wetting: Vec<f64>,
    gamma: f64,
    hx: f64,
    eps: f64,
    volume: f64,
}

/// A stationary point of [`StepFunctional`].
struct Descent {
    eta: Vec<f64>,
    lambda: f64,
    /// Active-set iterations (tridiagonal solves) it took.
    iterations: u32,
    residual: f64,
}

impl StepFunctional {
    /// Majorise-minimise from `start`: each foot node's chi_eps is replaced by its quadratic
    /// upper bound at the current iterate (tangent plus CHI_CURVATURE / 2), each node above the
    /// foot's by the constant 1, and the convex quadratic that results is solved exactly; J
    /// falls at every iteration. Stops when the stationarity residual is below `tolerance`.
    fn descend(&self, start: &[f64], max_iterations: u32, tolerance: f64) -> Result<Result<Descent, f64>, String> {
        let n = self.d.len();
        let mut current = start.to_vec();
        let mut value = self.value(&current);
        let mut active: Vec<bool> = current.iter().map(|&e| e <= 0.0).collect();
        let (mut iterations, mut residual) = (0, self.stationarity(start).0);
        let mut d = self.d.clone();
        let mut rhs = vec![0.0; n];
        for _ in 0..max_iterations {
            // Newton steps first: with chi's own curvature (quadratic convergence where the
            // Hessian is positive definite), then with its convex part only (a descent direction
            // even where the foot's concave part makes the Hessian indefinite), each backtracked
            // until it lowers J or, where J's change is below its round-off, the residual; else
            // the majorant's step, which always lowers J.
            let mut accepted = None;
            for model in [Model::Newton, Model::Convexified, Model::Majorant] {
                let majorant = model == Model::Majorant;
                for j in 0..n {
                    let t = current[j] / self.eps;
                    let cw = self.hx * self.wetting[j];
                    (d[j], rhs[j]) = if t < 1.0 {
                        let (_, slope, curv) = chi(t);
                        let k = cw / (self.eps * self.eps)
                            * match model {
                                Model::Newton => curv,
                                Model::Convexified => curv.max(0.0),
                                Model::Majorant => CHI_CURVATURE,
                            };
                        (self.d[j] + k, self.base[j] - cw * slope / self.eps + k * current[j])
                    } else {
                        (self.d[j], self.base[j])
                    };
                }
                let sub = Subproblem {
                    d: &d,
                    off: -self.gamma / self.hx,
                    w: self.hx,
                    volume: self.volume,
                };
                let mut trial_active = active.clone();
                let limit = if majorant {
                    MAX_ACTIVE_SET_ITERATIONS
                } else {
                    MAX_NEWTON_ACTIVE_SET_ITERATIONS
                };
                let s = match sub.solve(&rhs, &mut trial_active, limit, &mut iterations) {
                    Ok(s) => s,
                    // An indefinite Newton matrix: the next model, and no more full Newton
                    // in this step (it would fail again near the same shape).
                    Err(_) if !majorant => continue,
                    Err(e) => return Err(e),
                };
                if majorant {
                    let v = self.value(&s);
                    accepted = Some((s, v, trial_active));
                    break;
                }
                // Backtrack along the Newton step: shapes between two feasible ones are
                // feasible (the constraints are convex).
                let mut tau = 1.0;
                while tau >= 1.0 / 16.0 && accepted.is_none() {
                    let trial: Vec<f64> = current.iter().zip(&s).map(|(c, e)| c + tau * (e - c)).collect();
                    let v = self.value(&trial);
                    let round_off = 1e-13 * value.abs();
                    if v < value - round_off || (v <= value + round_off && self.stationarity(&trial).0 < residual) {
                        let now = trial.iter().map(|&e| e <= 0.0).collect();
                        accepted = Some((trial, v, now));
                    }
                    tau *= 0.5;
                }
                if accepted.is_some() {
                    break;
                }
            }
            let Some((eta, v, now_active)) = accepted else {
                unreachable!("the majorant step is always accepted")
            };
            (current, value, active) = (eta, v, now_active);
            let lambda;
            (residual, lambda) = self.stationarity(&current);

            if residual <= tolerance {
                return Ok(Ok(Descent {
                    eta: current,
                    lambda,
                    iterations,
                    residual,
                }));
            }
        }
        Ok(Err(residual))
    }

    /// J at eta (up to a constant).
    fn value(&self, eta: &[f64]) -> f64 {
        let n = eta.len();
        let mut v = 0.5 * self.gamma * (eta[0] * eta[0] + eta[n - 1] * eta[n - 1]) / self.hx;
        for j in 0..n {
            v += 0.5 * self.d[j] * eta[j] * eta[j] - self.base[j] * eta[j]
                + self.hx * self.wetting[j] * chi(eta[j] / self.eps).0;
            if j + 1 < n {
                v += 0.5 * self.gamma * (eta[j + 1] - eta[j]).powi(2) / self.hx;
            }
        }
        v
    }

    /// The first-order condition of J itself (not the model), relative to the largest force,
    /// with the multiplier that fits it best (the wet nodes' mean gradient): on wet nodes the
    /// gradient must balance lambda, on dry ones the bound must hold. Returns it and lambda.
    fn stationarity(&self, eta: &[f64]) -> (f64, f64) {
        let n = eta.len();
        let grad: Vec<f64> = (0..n)
            .map(|j| {
                let left = if j > 0 { eta[j - 1] } else { 0.0 };
                let right = if j + 1 < n { eta[j + 1] } else { 0.0 };
                let wetting = self.hx * self.wetting[j] * chi(eta[j] / self.eps).1 / self.eps;
                self.d[j] * eta[j] + self.gamma * (2.0 * eta[j] - left - right) / self.hx - self.base[j] + wetting
            })
            .collect();
        let wet = eta.iter().filter(|&&e| e > 0.0).count().max(1);
        let lambda = (0..n).filter(|&j| eta[j] > 0.0).map(|j| grad[j]).sum::<f64>() / (wet as f64 * self.hx);
        let (mut worst, mut scale) = (0.0_f64, f64::MIN_POSITIVE);
        for j in 0..n {
            scale = scale
                .max(self.base[j].abs())
                .max(self.hx * self.wetting[j] / self.eps)
                .max(self.hx * lambda.abs());
            let g = grad[j] - self.hx * lambda;
            worst = worst.max(if eta[j] > 0.0 { g.abs() } else { (-g).max(0.0) });
        }
        (worst / scale, lambda)
    }
}

impl MembraneSolver for DmfSurface {
    fn name(&self) -> &'static str {
        "dmf-surface"
    }

    fn x(&self) -> &[f64] {
        self.mesh.x()
    }

    fn history(&self) -> &History {
        &self.history
    }

    fn set_history(&mut self, history: History) {
        self.history = history;
    }

    fn step(&mut self, load: &[f64]) -> Result<StepReport, SolverError> {
        let next = self.history.step + 1;
        let mesh = &self.mesh;
        mesh.check_len("load", load)?;
        if let Some(i) = mesh.free().find(|&i| !load[i].is_finite()) {
            return Err(SolverError::NonFinite {
                step: next,
                node: i,
                x: mesh.x()[i],
                quantity: "load",
            });
        }
        let (h, hx) = (self.dt, mesh.hx());
        let free = mesh.free();
        let (a, b) = (&self.history.eta, &self.history.eta_prev);
        let (beta, alpha) = (self.p.beta, self.p.alpha);
        let j = StepFunctional {
            d: free
                .clone()
                .map(|i| hx * (if a[i] > 0.0 { beta / (h * h) } else { 0.0 } + alpha / h))
                .collect(),
            base: free
                .clone()
                .map(|i| {
                    let inertia = if a[i] > 0.0 {
                        beta * (2.0 * a[i] - b[i]) / (h * h)
                    } else {
                        0.0
                    };
                    hx * (inertia + alpha * a[i] / h + load[i])
                })
                .collect(),
            wetting: free.clone().map(|i| self.wetting(i)).collect(),
            gamma: self.gamma,
            hx,
            eps: self.p.eps,
            volume: self.volume,
        };
        let fail = |e: String| SolverError::Invalid(format!("step {next}: dmf-surface: {e}"));
        let best = j
            .descend(&a[free.clone()], self.p.max_iterations, self.p.tolerance)
            .map_err(fail)?
            .map_err(|residual| SolverError::NotConverged {
                step: next,
                solver: "dmf-surface",
                iterations: self.p.max_iterations,
                residual,
                tolerance: self.p.tolerance,
            })?;
        let mut eta = vec![0.0; mesh.nodes()];
        eta[free].copy_from_slice(&best.eta);
        if let Some(i) = eta.iter().position(|e| !e.is_finite()) {
            return Err(SolverError::NonFinite {
                step: next,
                node: i,
                x: mesh.x()[i],
                quantity: "eta",
            });
        }
        let h = &mut self.history;
        h.eta_prev = std::mem::replace(&mut h.eta, eta);
        h.step = next;
        for (p, &e) in h.passed.iter_mut().zip(&h.eta) {
            *p |= e >= self.p.eps;
        }
        Ok(StepReport {
            iterations: best.iterations,
            residual: best.residual,
            lambda: best.lambda,
        })
    }

    fn energy(&self) -> f64 {
        let h = &self.history;
        let mut e = 0.5 * self.gamma * self.mesh.dirichlet(&h.eta);
        for i in self.mesh.free() {
            let v = (h.eta[i] - h.eta_prev[i]) / self.dt;
            if h.eta_prev[i] > 0.0 {
                e += 0.5 * self.mesh.hx() * self.p.beta * v * v;
            }
            e += self.mesh.hx() * self.wetting(i) * chi(h.eta[i] / self.p.eps).0;
        }
        e
    }
}
