//! The pressure of a liquid at rest under a membrane, for scenes that need no flow
//! (`fluid.solver = "hydrostatic"`, a drop at rest or moving slowly): p = p0 + rho g . (x, y)
//! at the membrane, with p0 left to the membrane's volume multiplier. It runs in the
//! orchestrator's process: there is nothing to solve. [`HydrostaticLiquid`] steps it as the
//! orchestrator steps any fluid, through [`Stepper`] and the fluid's wire state.

use schemas::node_loop::Stepper;
use schemas::scene::Scene;
use schemas::wire::{layout, Command, FLAG_SNAPSHOT};

/// A liquid of density `rho` under gravity `gravity` (any direction: a slope is gravity tilted
/// against the floor, a ceiling is gravity pointing away from it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hydrostatic {
    pub rho: f64,
    pub gravity: [f64; 2],
}

impl Hydrostatic {
    /// f_p at each membrane node (x_i, eta_i): rho g . (x_i - x_c, eta_i) where the liquid is
    /// (eta > 0), 0 on dry floor. x_c, the liquid's centroid, only fixes p0 (which lambda
    /// absorbs); measuring from it keeps lambda the drop's own pressure wherever it slides.
    pub fn loads(&self, x: &[f64], eta: &[f64], f_p: &mut [f64]) {
        let area: f64 = eta.iter().filter(|&&e| e > 0.0).sum();
        let moment: f64 = x.iter().zip(eta).filter(|(_, &e)| e > 0.0).map(|(x, e)| x * e).sum();
        let xc = if area > 0.0 { moment / area } else { 0.0 };
        let [gx, gy] = self.gravity;
        for ((f, &xi), &e) in f_p.iter_mut().zip(x).zip(eta) {
            *f = if e > 0.0 {
                self.rho * (gx * (xi - xc) + gy * e)
            } else {
                0.0
            };
        }
    }
}

/// The hydrostatic liquid under a membrane as a fluid solver: its state is a fluid's wire
/// state (`layout::fluid_out_len` with no valves and no particles) whose loads are the
/// pressure at the membrane's shape of the step just taken; at the start, at the scene's eta0.
#[derive(Debug, Clone)]
pub struct HydrostaticLiquid {
    liquid: Hydrostatic,
    x: Vec<f64>,
    f_p: Vec<f64>,
    f_v: Vec<f64>,
    step: u64,
    t: f64,
}

impl HydrostaticLiquid {
    /// The solver's name, as in `fluid.solver`.
    pub const NAME: &'static str = "hydrostatic";

    /// The liquid of `fluid.rho` and `fluid.gravity` under the scene's membrane at its start.
    pub fn from_scene(scene: &Scene) -> Result<Self, String> {
        let x = scene.membrane_x();
        let (eta0, _) = crate::node::membrane_start(scene)?;
        let mut me = Self {
            liquid: Hydrostatic {
                rho: scene.fluid.rho,
                gravity: scene.fluid.gravity,
            },
            f_p: vec![0.0; x.len()],
            f_v: vec![0.0; x.len()],
            x,
            step: 0,
            t: 0.0,
        };
        me.liquid.loads(&me.x, &eta0, &mut me.f_p);
        me.check_finite()?;
        Ok(me)
    }

    /// Err naming the step and the node where the pressure is not finite (a density or a
    /// gravity that overflows with the membrane's height).
    fn check_finite(&self) -> Result<(), String> {
        match self.f_p.iter().position(|f| !f.is_finite()) {
            Some(i) => Err(format!(
                "step {}: the hydrostatic pressure f_p is not finite at membrane node {i} ({}): fluid.rho times \
                 fluid.gravity times the membrane's height is beyond floating-point range",
                self.step, self.f_p[i]
            )),
            None => Ok(()),
        }
    }

    /// The payload of its hello: no particles.
    pub fn hello(&self) -> layout::FluidHello {
        layout::FluidHello::default()
    }
}

impl Stepper for HydrostaticLiquid {
    type Saved = (u64, f64, Vec<f64>);

    fn step_index(&self) -> u64 {
        self.step
    }

    fn time(&self) -> f64 {
        self.t
    }

    fn save(&self) -> Self::Saved {
        (self.step, self.t, self.f_p.clone())
    }

    fn saved_step(saved: &Self::Saved) -> u64 {
        saved.0
    }

    fn restore(&mut self, saved: &Self::Saved) {
        (self.step, self.t) = (saved.0, saved.1);
        self.f_p.clone_from(&saved.2);
    }

    type Durable = Self::Saved;

    fn durable(&self) -> Self::Saved {
        self.save()
    }

    fn resume(&mut self, d: Self::Saved) -> Result<(), String> {
        if d.2.len() != self.f_p.len() {
            return Err(format!("the saved liquid loads {} nodes, this one {}", d.2.len(), self.f_p.len()));
        }
        self.restore(&d);
        Ok(())
    }

    /// The loads at the membrane's boundary `[eta, eta_t]` at the end of the step.
    fn advance(&mut self, cmd: &Command, input: &[f64]) -> Result<(), String> {
        let n = self.x.len();
        if input.len() != layout::fluid_in_len(n) {
            return Err(format!(
                "step {}: the membrane boundary has {} values, {} expected (eta and eta_t at {n} nodes)",
                cmd.step,
                input.len(),
                layout::fluid_in_len(n)
            ));
        }
        self.liquid.loads(&self.x, &input[..n], &mut self.f_p);
        (self.step, self.t) = (cmd.step, cmd.t + cmd.dt);
        self.check_finite()
    }

    fn state_len(&self, flags: u32) -> usize {
        layout::fluid_out_len(self.x.len(), 0, (flags & FLAG_SNAPSHOT != 0).then_some(0))
    }

    fn write_state(&self, _flags: u32, seconds: f64, out: &mut [f64]) {
        let n = self.x.len();
        out[..n].copy_from_slice(&self.f_p);
        out[n..2 * n].copy_from_slice(&self.f_v);
        let scalars = layout::FluidScalars {
            time: self.t,
            seconds_step: seconds,
            ..Default::default()
        };
        scalars.write_to(&mut out[2 * n..]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pressure_falls_with_height_and_grows_downhill_and_is_zero_on_dry_floor() {
        let h = Hydrostatic {
            rho: 2.0,
            gravity: [0.5, -1.0],
        };
        let x = [0.0, 1.0, 2.0, 3.0, 4.0];
        let eta = [0.0, 1.0, 2.0, 1.0, 0.0];
        let mut f = [9.0; 5];
        h.loads(&x, &eta, &mut f);
        // centroid x_c = 2: f = 2 (0.5 (x - 2) - eta)
        assert_eq!(f, [0.0, 2.0 * (-0.5 - 1.0), 2.0 * -2.0, 2.0 * (0.5 - 1.0), 0.0]);
    }
}
