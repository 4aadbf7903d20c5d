//! What each step reports: pressure-solve effort, free surface, particle spacing, speed and
//! the time spent in each stage.

use std::fmt;

/// Wall-clock seconds per stage of a step.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct StageTimes {
    /// Cell list and neighbour lists.
    pub neighbours: f64,
    /// Viscosity, gravity, predicted positions (and the current number density).
    pub explicit: f64,
    /// The collision step.
    pub collision: f64,
    /// Number density at the predicted positions, free surface, source, matrix.
    pub assemble: f64,
    /// The pressure CG (its set-up included).
    pub solve: f64,
    /// Pressure gradient and the correction of velocities and positions.
    pub correct: f64,
}

impl StageTimes {
    pub const NAMES: [&'static str; 6] = ["neighbours", "explicit", "collision", "assemble", "solve", "correct"];

    pub fn as_array(&self) -> [f64; 6] {
        [
            self.neighbours,
            self.explicit,
            self.collision,
            self.assemble,
            self.solve,
            self.correct,
        ]
    }

    pub fn total(&self) -> f64 {
        self.as_array().iter().sum()
    }

    pub fn add(&mut self, o: &StageTimes) {
        self.neighbours += o.neighbours;
        self.explicit += o.explicit;
        self.collision += o.collision;
        self.assemble += o.assemble;
        self.solve += o.solve;
        self.correct += o.correct;
    }
}

/// One step's report (a step of `dt`, possibly made of several sub-steps).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct StepDiagnostics {
    /// Steps taken so far, this one included.
    pub step: u64,
    /// Time at the end of the step.
    pub time: f64,
    /// The step asked for.
    pub dt: f64,
    /// Sub-steps taken (1 unless `adaptive_dt` split the step).
    pub substeps: u32,
    /// Pressure CG iterations, summed over the sub-steps.
    pub ppe_iterations: u32,
    /// Largest pressure CG iteration count of one sub-step.
    pub ppe_max_iterations: u32,
    /// Largest final relative residual of the sub-steps.
    pub ppe_residual: f64,
    /// Pressure unknowns in the last sub-step.
    pub unknowns: usize,
    /// Fluid particles on the free surface (n* < beta n0) in the last sub-step.
    pub free_surface: usize,
    /// Collisions (approaching pairs pushed apart) over the sub-steps.
    pub collisions: u32,
    /// Smallest distance between a fluid particle and any other, in spacings, at the
    /// predicted positions the pressure equation saw.
    pub min_distance: f64,
    /// Largest fluid speed at the end of the step.
    pub max_speed: f64,
    /// Largest Courant number dt_sub * u_max / l0 of the sub-steps (u_max at their start).
    pub courant: f64,
    /// Area the fluid fills, sum l0^2 n0 / n_i, at the start of the last sub-step.
    pub fluid_area: f64,
    /// The fluid particles' kinetic energy at the end of the step.
    pub kinetic_energy: f64,
    /// The fluid particles' sum -m g.x (per unit depth).
    pub potential_energy: f64,
    /// Fluid area that crossed `fluid.flux_section` towards +x in the step (net; 0 without one).
    pub flux: f64,
    /// Mean x-velocity of the fluid particles at the end of the step.
    pub mean_vx: f64,
    pub stages: StageTimes,
}

impl fmt::Display for StepDiagnostics {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "step {} t={:.6} substeps={} ppe_it={} res={:.2e} unknowns={} surface={} collisions={} min_dist={:.3} u_max={:.4} courant={:.3}",
            self.step,
            self.time,
            self.substeps,
            self.ppe_iterations,
            self.ppe_residual,
            self.unknowns,
            self.free_surface,
            self.collisions,
            self.min_distance,
            self.max_speed,
            self.courant
        )
    }
}
