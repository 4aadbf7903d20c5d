//! What a run reports: running statistics, and the closing summary.

use schemas::wire::layout::{FluidStateView, MembraneStateView};

#[derive(Debug, Default, Clone, serde::Serialize, serde::Deserialize)]
pub struct Stats {
    pub volume0: f64,
    pub energy_start: f64,
    pub energy_end: f64,
    pub max_volume_error: f64,
    /// Fluid mass and particle count at the start, and the largest relative change since.
    pub fluid: Option<(f64, f64)>,
    pub max_mass_change: f64,
    pub ppe_iterations: f64,
    pub max_courant: f64,
    /// Orchestrator-side wall time per step.
    pub step_seconds: Vec<f64>,
    /// Per reply: the wait minus the node's own compute, i.e. what the exchange costs.
    pub exchange_seconds: Vec<f64>,
    pub membrane_seconds: f64,
    pub fluid_seconds: f64,
    /// Coupled runs: steps, passes through both nodes, the most in one step, steps that
    /// reached coupling.max_iterations unconverged.
    pub coupled_steps: u64,
    pub coupling_iterations: u64,
    pub max_coupling_iterations: u32,
    pub unconverged_steps: u64,
    /// Checkpoints written (`output.checkpoint_every`).
    pub checkpoints: Vec<CheckpointRecord>,
    /// Coupled runs: the energy balance so far.
    pub energy: crate::energy::EnergyBalance,
}

/// One checkpoint a run wrote: after which step, its size, the wall time to take and write it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CheckpointRecord {
    pub step: u64,
    pub bytes: u64,
    pub seconds: f64,
}

impl Stats {
    /// One reply: `wait` for it (`None` in-process: no exchange), `own` of it the solver's
    /// compute.
    pub fn record_exchange(&mut self, wait: Option<f64>, own: f64, membrane: bool) {
        if let Some(wait) = wait {
            self.exchange_seconds.push((wait - own).max(0.0));
        }
        if membrane {
            self.membrane_seconds += own;
        } else {
            self.fluid_seconds += own;
        }
    }

    pub fn record_coupling(&mut self, r: &crate::coupling::scheme::StepRecord) {
        self.coupled_steps += 1;
        self.coupling_iterations += r.iterations as u64;
        self.max_coupling_iterations = self.max_coupling_iterations.max(r.iterations);
        self.unconverged_steps += u64::from(!r.converged);
    }

    pub fn record_membrane(&mut self, s: &MembraneStateView, step: u64) {
        let s = &s.scalars;
        if step == 0 {
            self.volume0 = s.volume;
            self.energy_start = s.energy;
        }
        self.energy_end = s.energy;
        let err = ((s.volume - self.volume0) / self.volume0).abs();
        self.max_volume_error = self.max_volume_error.max(err);
    }

    pub fn record_fluid(&mut self, s: &FluidStateView, step: u64) {
        let s = &s.scalars;
        let (mass, count) = (s.fluid_mass, s.fluid_particles);
        let (mass0, count0) = *self.fluid.get_or_insert((mass, count));
        if count != count0 {
            self.max_mass_change = f64::INFINITY;
        }
        // A fluid without particles (an outside one may have none) reports no mass.
        let change = match (mass0 == 0.0, mass == 0.0) {
            (false, _) => ((mass - mass0) / mass0).abs(),
            (true, true) => 0.0,
            (true, false) => f64::INFINITY,
        };
        self.max_mass_change = self.max_mass_change.max(change);
        if step > 0 {
            self.ppe_iterations += s.ppe_iterations;
            self.max_courant = self.max_courant.max(s.courant);
        }
    }

    pub fn summary(&self, steps: u64, t_end: f64, wall_seconds: f64) -> Summary {
        let mut ex = self.exchange_seconds.clone();
        ex.sort_by(f64::total_cmp);
        Summary {
            steps,
            t_end,
            wall_seconds,
            membrane: (self.volume0 != 0.0).then_some(MembraneSummary {
                max_volume_error: self.max_volume_error,
                energy_start: self.energy_start,
                energy_end: self.energy_end,
                solve_seconds: self.membrane_seconds,
            }),
            fluid: self.fluid.map(|(_, count)| FluidSummary {
                fluid_particles: count as u64,
                max_mass_change: self.max_mass_change,
                mean_ppe_iterations: self.ppe_iterations / steps.max(1) as f64,
                max_courant: self.max_courant,
                solve_seconds: self.fluid_seconds,
            }),
            coupling: (self.coupled_steps > 0).then(|| CouplingSummary {
                mean_iterations: self.coupling_iterations as f64 / self.coupled_steps as f64,
                max_iterations: self.max_coupling_iterations,
                unconverged_steps: self.unconverged_steps,
                energy: self.energy.clone(),
            }),
            flux_periods: Vec::new(),
            droplet: None,
            checkpoints: self.checkpoints.clone(),
            stepping_seconds: self.step_seconds.iter().sum(),
            exchange_median: percentile(&ex, 0.5),
            exchange_p99: percentile(&ex, 0.99),
            exchange_total: ex.iter().sum(),
        }
    }
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

#[derive(Debug, Clone)]
pub struct MembraneSummary {
    pub max_volume_error: f64,
    pub energy_start: f64,
    pub energy_end: f64,
    pub solve_seconds: f64,
}

#[derive(Debug, Clone)]
pub struct FluidSummary {
    pub fluid_particles: u64,
    pub max_mass_change: f64,
    pub mean_ppe_iterations: f64,
    pub max_courant: f64,
    pub solve_seconds: f64,
}

#[derive(Debug, Clone)]
pub struct CouplingSummary {
    pub mean_iterations: f64,
    pub max_iterations: u32,
    pub unconverged_steps: u64,
    pub energy: crate::energy::EnergyBalance,
}

#[derive(Debug, Clone)]
pub struct Summary {
    pub steps: u64,
    pub t_end: f64,
    pub wall_seconds: f64,
    pub membrane: Option<MembraneSummary>,
    pub fluid: Option<FluidSummary>,
    pub coupling: Option<CouplingSummary>,
    /// Per completed forcing period: (flux through the section, mean x-velocity).
    pub flux_periods: Vec<(f64, f64)>,
    /// A droplet's last measured shape.
    pub droplet: Option<schemas::topics::DropletState>,
    /// Checkpoints written, the resumed run's own and those before its checkpoint.
    pub checkpoints: Vec<CheckpointRecord>,
    /// Wall time inside the step loop (excludes start-up and shutdown).
    pub stepping_seconds: f64,
    pub exchange_median: f64,
    pub exchange_p99: f64,
    pub exchange_total: f64,
}

impl Summary {
    /// Mean and standard deviation of the flux per period over the periods after the first
    /// (the start-up), and their count; None with fewer than two periods.
    pub fn flux_after_first(&self) -> Option<(f64, f64, usize)> {
        let rest = self.flux_periods.get(1..).filter(|r| !r.is_empty())?;
        let n = rest.len();
        let mean = rest.iter().map(|f| f.0).sum::<f64>() / n as f64;
        let var = rest.iter().map(|f| (f.0 - mean).powi(2)).sum::<f64>() / n as f64;
        Some((mean, var.sqrt(), n))
    }

    pub fn seconds_per_step(&self) -> f64 {
        self.stepping_seconds / self.steps.max(1) as f64
    }

    /// The one paragraph printed at the end of a run.
    pub fn paragraph(&self, out: &std::path::Path) -> String {
        let per_step = |s: f64| 1e6 * s / self.steps.max(1) as f64;
        let mut p = format!(
            "{} steps to t = {} in {:.2} s wall ({:.1} us per step; exchange median {:.1} us, p99 {:.1} us, {:.1} % of the step time).",
            self.steps,
            self.t_end,
            self.wall_seconds,
            1e6 * self.seconds_per_step(),
            1e6 * self.exchange_median,
            1e6 * self.exchange_p99,
            100.0 * self.exchange_total / self.stepping_seconds.max(1e-300),
        );
        if let Some(m) = &self.membrane {
            // A membrane starting at rest has no energy to compare with.
            let change = if m.energy_start != 0.0 {
                format!("{:+.2e} relative", (m.energy_end - m.energy_start) / m.energy_start)
            } else {
                "from rest".to_string()
            };
            p += &format!(
                " Membrane: {:.1} us per step solving, volume drift at most {:.2e} relative, energy {:.6e} -> {:.6e} ({change}).",
                per_step(m.solve_seconds),
                m.max_volume_error,
                m.energy_start,
                m.energy_end,
            );
        }
        if let Some(f) = self.fluid.as_ref().filter(|f| f.fluid_particles == 0) {
            p += &format!(" Fluid: no particles, {:.1} us per step.", per_step(f.solve_seconds));
        } else if let Some(f) = &self.fluid {
            p += &format!(
                " Fluid: {} particles, {:.1} us per step ({:.2e} particle-steps/s), {:.1} pressure iterations per step, Courant number at most {:.3}, mass change {:.1e}.",
                f.fluid_particles,
                per_step(f.solve_seconds),
                f.fluid_particles as f64 * self.steps as f64 / f.solve_seconds.max(1e-300),
                f.mean_ppe_iterations,
                f.max_courant,
                f.max_mass_change
            );
        }
        if let Some((mean, std, n)) = self.flux_after_first() {
            p += &format!(
                " Flux per period through the section (periods 2..{}): {mean:.4e} +- {std:.1e} (std), mean x-velocity {:.4e}.",
                n + 1,
                self.flux_periods[1..].iter().map(|f| f.1).sum::<f64>() / n as f64
            );
        }
        if let Some(d) = &self.droplet {
            p += &format!(
                " Drop: contact lines {:.4} .. {:.4}, angles {:.2} (rear) and {:.2} (front) degrees, centroid {:.4} moving at {:.3e}.",
                d.rear_x, d.front_x, d.rear_angle_deg, d.front_angle_deg, d.centroid, d.speed
            );
        }
        if let Some(c) = &self.coupling {
            p += &format!(
                " Coupling: {:.2} passes per step on average, {} at most, {} steps unconverged.",
                c.mean_iterations, c.max_iterations, c.unconverged_steps
            );
            if let Some(e) = c.energy.describe() {
                p += " ";
                p += &e;
            }
        }
        if let Some(last) = self.checkpoints.last() {
            let n = self.checkpoints.len() as f64;
            p += &format!(
                " Checkpoints: {} ({:.3} MB and {:.1} ms each on average), the last after step {}: {}.",
                self.checkpoints.len(),
                self.checkpoints.iter().map(|c| c.bytes as f64).sum::<f64>() / n / 1e6,
                1e3 * self.checkpoints.iter().map(|c| c.seconds).sum::<f64>() / n,
                last.step,
                crate::checkpoint_path(out, last.step).display()
            );
        }
        p + &format!(" Log: {}", out.display())
    }
}
