//! The coupled run's energy balance, step by step: what each side holds, the work done on the
//! membrane, and what each side dissipated as the remainder.
//!
//! The membrane's balance is its solver's own: energy after = energy before + the work of
//! `membrane.force` + the work of the fluid's loads - what the scheme dissipates (the solver
//! reports both works, with the loads it was given). The fluid gives up the work its loads do
//! on the membrane: kinetic + potential after = before - that work - what is lost, in the
//! fluid itself or in the coupling (loads that lag the motion, relaxed loads). The two are
//! not told apart here: a work the fluid reckons itself, from the pressure it returns over the
//! boundary's move in its step, is dominated by the pressure's particle-scale noise, step by
//! step a hundred times the wave's energy either way. Implicit coupling to a tight tolerance
//! leaves the fluid's own loss. A fluid node counts only its fluid particles, so a valve's
//! energy is in that loss too.

use schemas::wire::layout::{FluidScalars, MembraneScalars};

/// What the two sides hold after a step.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Held {
    pub membrane: f64,
    pub kinetic: f64,
    pub potential: f64,
}

impl Held {
    pub fn of(m: &MembraneScalars, f: &FluidScalars) -> Held {
        Held {
            membrane: m.energy,
            kinetic: f.kinetic_energy,
            potential: f.potential_energy,
        }
    }
}

/// The energy that moved over a span of steps: the work done on the membrane by
/// `membrane.force` and by the fluid's loads, and what the membrane, and the fluid with the
/// coupling, lost.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Flows {
    pub work_external: f64,
    pub work_fluid: f64,
    pub dissipated_membrane: f64,
    pub dissipated_fluid: f64,
}

impl std::ops::AddAssign for Flows {
    fn add_assign(&mut self, o: Flows) {
        self.work_external += o.work_external;
        self.work_fluid += o.work_fluid;
        self.dissipated_membrane += o.dissipated_membrane;
        self.dissipated_fluid += o.dissipated_fluid;
    }
}

/// One step's balance: what both sides hold after it, and its flows (nothing lost for the
/// first step balanced: no state before it).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepBalance {
    pub held: Held,
    pub flows: Flows,
}

/// The running balance of a coupled run.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EnergyBalance {
    /// After the first step balanced, and after the last.
    pub first: Option<Held>,
    pub last: Option<Held>,
    /// Summed over the steps after the first.
    pub total: Flows,
}

impl EnergyBalance {
    /// The step that ended with these states.
    pub fn step(&mut self, m: &MembraneScalars, f: &FluidScalars) -> StepBalance {
        let held = Held::of(m, f);
        let mut flows = Flows {
            work_external: m.work_external,
            work_fluid: m.work_fluid,
            ..Flows::default()
        };
        match self.last {
            Some(before) => {
                flows.dissipated_membrane = m.work_external + m.work_fluid - (held.membrane - before.membrane);
                flows.dissipated_fluid =
                    -m.work_fluid - (held.kinetic - before.kinetic) - (held.potential - before.potential);
                self.total += flows;
            }
            None => self.first = Some(held),
        }
        self.last = Some(held);
        StepBalance { held, flows }
    }

    /// The summary's sentence, or None before two steps.
    pub fn describe(&self) -> Option<String> {
        let (first, last) = (self.first?, self.last?);
        let t = &self.total;
        let scale = first.membrane.abs() + first.kinetic.abs() + t.work_external.abs();
        let share = |v: f64| if scale > 0.0 { format!(" ({:.1} %)", 100.0 * v / scale) } else { String::new() };
        Some(format!(
            "Energy from step 1: membrane {:.4e} -> {:.4e}, fluid kinetic {:.4e} -> {:.4e}, fluid potential {:+.4e}; \
             work of the force {:.4e}, of the fluid on the membrane {:.4e}; dissipated by the membrane {:.4e}{}, \
             by the fluid and the coupling {:.4e}{}.",
            first.membrane,
            last.membrane,
            first.kinetic,
            last.kinetic,
            last.potential - first.potential,
            t.work_external,
            t.work_fluid,
            t.dissipated_membrane,
            share(t.dissipated_membrane),
            t.dissipated_fluid,
            share(t.dissipated_fluid),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn states(e: f64, k: f64, u: f64, we: f64, wf: f64) -> (MembraneScalars, FluidScalars) {
        let mut m = MembraneScalars::read_from(&[0.0; MembraneScalars::LEN]);
        (m.energy, m.work_external, m.work_fluid) = (e, we, wf);
        let mut f = FluidScalars::read_from(&[0.0; FluidScalars::LEN]);
        (f.kinetic_energy, f.potential_energy) = (k, u);
        (m, f)
    }

    #[test]
    fn each_side_dissipates_what_its_balance_leaves() {
        let mut b = EnergyBalance::default();
        let (m, f) = states(1.0, 0.5, 2.0, 0.0, 0.0);
        assert_eq!(b.step(&m, &f).flows.dissipated_membrane, 0.0);
        // The force puts in 0.3, the fluid's loads take 0.1 from the membrane (work_fluid
        // -0.1) and the membrane keeps 0.15: it lost 0.05. The fluid gains 0.1 and holds 0.06
        // more: 0.04.
        let (m, f) = states(1.15, 0.53, 2.03, 0.3, -0.1);
        let s = b.step(&m, &f).flows;
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(close(s.dissipated_membrane, 0.05), "{s:?}");
        assert!(close(s.dissipated_fluid, 0.04), "{s:?}");
        // Every loss together is what the force put in less what both sides gained.
        assert!(close(b.total.dissipated_membrane + b.total.dissipated_fluid, 0.3 - (0.15 + 0.03 + 0.03)), "{b:?}");
        assert!(b.describe().unwrap().contains("dissipated by the membrane 5.0000e-2 (2.8 %)"));
    }
}
