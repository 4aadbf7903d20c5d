//! One coupled time step, explicit or implicit, between two participants that know nothing
//! of each other: the membrane turns loads into a boundary, the fluid a boundary into loads.

use super::aitken::Aitken;
use super::iqn_ils::IqnIls;
use super::relaxation::Constant;
use super::{relative_change, Acceleration};
use crate::Error;
use schemas::scene::{AccelerationKind, CouplingScheme, CouplingSection};

/// The two sides of one step as the scheme drives them. `iteration` 0 starts the step; a
/// later one repeats it from the same start.
pub trait Participants {
    /// The membrane's step with `loads` = [f_p, f_v]; writes its boundary [eta, eta_t].
    fn membrane(&mut self, iteration: u32, loads: &[f64], boundary: &mut [f64]) -> Result<(), Error>;
    /// The fluid's step with `boundary` = [eta, eta_t]; writes its loads [f_p, f_v].
    fn fluid(&mut self, iteration: u32, boundary: &[f64], loads: &mut [f64]) -> Result<(), Error>;
}

/// What one step did, for the log.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepRecord {
    pub iterations: u32,
    /// Relative change of the loads per pass (explicit: from the loads used to the new ones).
    pub residuals: Vec<f64>,
    /// Relaxation factor of each update.
    pub relaxation: Vec<f64>,
    pub converged: bool,
}

/// What a coupler carries from one step to the next: the loads the membrane gets next, those
/// it got last (logged), and what the acceleration has learnt.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CouplerState {
    loads: Vec<f64>,
    used: Vec<f64>,
    memory: super::Memory,
}

pub struct Coupler {
    scheme: CouplingScheme,
    tolerance: f64,
    max_iterations: u32,
    acceleration: Box<dyn Acceleration>,
    /// The loads the membrane gets next: the last ones the fluid returned (implicit: the
    /// converged ones); before the first step, those of the fluid's start state (zero unless
    /// [`Coupler::start_from`] says otherwise).
    loads: Vec<f64>,
    /// The loads the membrane got in the last step, as logged.
    used: Vec<f64>,
    boundary: Vec<f64>,
    image: Vec<f64>,
    next: Vec<f64>,
}

impl Coupler {
    /// For `n` membrane nodes.
    pub fn new(c: &CouplingSection, n: usize) -> Coupler {
        let acceleration: Box<dyn Acceleration> = match c.acceleration {
            AccelerationKind::Constant => Box::new(Constant { omega: c.relaxation }),
            AccelerationKind::Aitken => Box::new(Aitken::new(c.relaxation)),
            AccelerationKind::IqnIls => Box::new(IqnIls::new(c.relaxation, c.reuse)),
        };
        Coupler {
            scheme: c.scheme,
            tolerance: c.tolerance,
            max_iterations: c.max_iterations,
            acceleration,
            loads: vec![0.0; 2 * n],
            used: vec![0.0; 2 * n],
            boundary: vec![0.0; 2 * n],
            image: vec![0.0; 2 * n],
            next: vec![0.0; 2 * n],
        }
    }

    /// The membrane's first step gets `loads` = [f_p, f_v]: the fluid's at its start.
    pub fn start_from(&mut self, loads: &[f64]) {
        self.loads.copy_from_slice(loads);
    }

    /// The loads the membrane was given in the last step, `[f_p, f_v]`.
    pub fn used_loads(&self) -> &[f64] {
        &self.used
    }

    /// What carries over to the next step, for a checkpoint.
    pub fn saved(&self) -> CouplerState {
        CouplerState {
            loads: self.loads.clone(),
            used: self.used.clone(),
            memory: self.acceleration.memory(),
        }
    }

    /// Carry on from `s` (a [`Coupler::saved`] of the same scene).
    pub fn resume(&mut self, s: CouplerState) -> Result<(), String> {
        if s.loads.len() != self.loads.len() || s.used.len() != self.used.len() {
            return Err(format!(
                "the checkpoint's coupling carries {} loads, the scene's {}",
                s.loads.len(),
                self.loads.len()
            ));
        }
        self.acceleration.recall(s.memory)?;
        (self.loads, self.used) = (s.loads, s.used);
        Ok(())
    }

    pub fn step(&mut self, p: &mut impl Participants) -> Result<StepRecord, Error> {
        let mut rec = StepRecord::default();
        let mut x = std::mem::take(&mut self.loads);
        for k in 0.. {
            p.membrane(k, &x, &mut self.boundary)?;
            p.fluid(k, &self.boundary, &mut self.image)?;
            rec.iterations = k + 1;
            rec.residuals.push(relative_change(&x, &self.image, f64::MIN_POSITIVE));
            let done = match self.scheme {
                CouplingScheme::Explicit => true,
                CouplingScheme::Implicit => {
                    rec.converged = rec.residuals[k as usize] <= self.tolerance;
                    rec.converged || k + 1 >= self.max_iterations
                }
            };
            if done {
                break;
            }
            if k + 1 == self.max_iterations / 2 {
                // half the budget gone: start the model afresh from here
                self.acceleration.restart();
            }
            self.acceleration.next(&x, &self.image, &mut self.next);
            rec.relaxation.push(self.acceleration.relaxation());
            std::mem::swap(&mut x, &mut self.next);
        }
        if self.scheme == CouplingScheme::Explicit {
            rec.converged = true;
        } else if rec.converged {
            self.acceleration.end_step();
        } else {
            self.acceleration.restart();
        }
        self.used.copy_from_slice(&x);
        self.loads = x;
        self.loads.copy_from_slice(&self.image);
        Ok(rec)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A membrane of one mass-spring mode and a fluid of added mass `ma` (its load is
    /// -ma times the membrane's acceleration): the smallest model of the added-mass effect.
    struct Oscillator {
        ma: f64,
        sigma: f64,
        k: f64,
        dt: f64,
        /// (eta, eta_t) at the start of the step and as last computed.
        start: (f64, f64),
        now: (f64, f64),
    }

    impl Participants for Oscillator {
        fn membrane(&mut self, iteration: u32, loads: &[f64], boundary: &mut [f64]) -> Result<(), Error> {
            if iteration == 0 {
                self.start = self.now;
            }
            // implicit Euler for sigma eta_tt = -k eta + f
            let (e, v) = self.start;
            let v1 =
                (v + self.dt * (loads[0] - self.k * e) / self.sigma) / (1.0 + self.dt * self.dt * self.k / self.sigma);
            self.now = (e + self.dt * v1, v1);
            boundary[0] = self.now.0;
            boundary[1] = self.now.1;
            Ok(())
        }

        fn fluid(&mut self, _iteration: u32, boundary: &[f64], loads: &mut [f64]) -> Result<(), Error> {
            loads[0] = -self.ma * (boundary[1] - self.start.1) / self.dt;
            loads[1] = 0.0;
            Ok(())
        }
    }

    fn run(scheme: CouplingScheme, acceleration: AccelerationKind, ma: f64) -> (f64, u32) {
        let c = CouplingSection {
            scheme,
            acceleration,
            tolerance: 1e-10,
            max_iterations: 200,
            ..Default::default()
        };
        let mut coupler = Coupler::new(&c, 1);
        let mut o = Oscillator {
            ma,
            sigma: 1.0,
            k: 1.0,
            dt: 0.05,
            start: (1.0, 0.0),
            now: (1.0, 0.0),
        };
        let mut most = 0;
        for _ in 0..400 {
            let rec = coupler.step(&mut o).expect("steps");
            assert!(scheme == CouplingScheme::Explicit || rec.converged, "{rec:?}");
            most = most.max(rec.iterations);
        }
        (o.now.0.abs().max(o.now.1.abs()), most)
    }

    #[test]
    fn explicit_coupling_blows_up_when_the_added_mass_outweighs_the_membrane() {
        assert!(run(CouplingScheme::Explicit, AccelerationKind::Constant, 0.5).0 < 2.0);
        assert!(run(CouplingScheme::Explicit, AccelerationKind::Constant, 3.0).0 > 1e6);
    }

    #[test]
    fn implicit_coupling_is_stable_with_every_acceleration() {
        for acc in [
            AccelerationKind::Constant,
            AccelerationKind::Aitken,
            AccelerationKind::IqnIls,
        ] {
            let (amplitude, iterations) = run(CouplingScheme::Implicit, acc, 3.0);
            // an implicit Euler oscillator with mass 1 + ma only decays
            assert!(amplitude < 1.0 + 1e-6, "{acc:?}: {amplitude}");
            assert!(iterations < 200, "{acc:?}: {iterations}");
        }
    }
}
