//! The watch that stops an unstable coupling before it runs into NaN.
//!
//! The explicit scheme's added-mass instability multiplies the interface error by about
//! -m_added / m_membrane every step, so the loads change by more than their own size from one
//! step to the next while the energy soars. A motion the step resolves does neither: the run
//! is stopped when, in consecutive steps, the relative interface residual exceeds 1 while the
//! coupled energy grows more than 2-fold, for `steps` steps, or for two steps of which the last
//! grew 10-fold. The first two steps are not judged: the loads start from zero.

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Divergence {
    steps: u32,
    last_energy: Option<f64>,
    /// Growing steps in a row, and the step and energy before the first of them.
    run: u32,
    start: (u64, f64),
}

impl Divergence {
    /// `steps` = 0 disables the watch.
    pub fn new(steps: u32) -> Self {
        Self {
            steps,
            last_energy: None,
            run: 0,
            start: (0, 0.0),
        }
    }

    /// Observe step `step`'s relative interface residual (of its last pass: for explicit
    /// coupling the change from the loads used to the new ones, for implicit what is left
    /// after the iteration) and the coupled energy after it; Err when the coupling is unstable.
    pub fn observe(&mut self, step: u64, residual: f64, energy: f64) -> Result<(), String> {
        if self.steps == 0 {
            return Ok(());
        }
        if !energy.is_finite() {
            return Err(format!("step {step}: the coupling is unstable: the energy is {energy}"));
        }
        let growth = match self.last_energy {
            // the first step starts from zero loads: its residual says nothing
            Some(e0) if e0 > 0.0 && step > 2 && residual > 1.0 => energy / e0,
            _ => 1.0,
        };
        if growth > 2.0 {
            if self.run == 0 {
                self.start = (step - 1, self.last_energy.unwrap_or(0.0));
            }
            self.run += 1;
        } else {
            self.run = 0;
        }
        self.last_energy = Some(energy);
        if (growth > 10.0 && self.run >= 2) || self.run >= self.steps {
            let (s0, e0) = self.start;
            return Err(format!(
                "step {step}: the coupling is unstable: the loads changed by {residual:.3e} times their size in the \
                 step and the energy grew from {e0:.3e} (step {s0}) to {energy:.3e}"
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smooth_growth_passes() {
        let mut d = Divergence::new(5);
        for s in 1..200u64 {
            // from rest under a force ramp: the energy grows, the loads change a little
            d.observe(s, 0.1, (s * s) as f64).expect("smooth growth passes");
        }
        // loads that jump while the energy stays put (noise at rest) pass too
        let mut d = Divergence::new(5);
        for s in 1..200u64 {
            d.observe(s, 3.0, 1.0 + 0.5 * (s as f64).sin()).expect("noise passes");
        }
    }

    #[test]
    fn geometric_growth_is_stopped() {
        let mut d = Divergence::new(5);
        let stopped = (1..20u64).find_map(|s| d.observe(s, 3.0, 3f64.powi(s as i32)).err().map(|e| (s, e)));
        let (s, e) = stopped.expect("stopped");
        assert_eq!(s, 7, "{e}");
        assert!(e.contains("unstable") && e.contains("(step 2)"), "{e}");
        // 30-fold jumps stop at the second
        let mut d = Divergence::new(5);
        for s in 1..=3 {
            d.observe(s, 50.0, 30f64.powi(s as i32)).unwrap();
        }
        let e = d.observe(4, 50.0, 30f64.powi(4)).unwrap_err();
        assert!(e.contains("step 4"), "{e}");
    }
}
