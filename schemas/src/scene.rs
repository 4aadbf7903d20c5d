//! The scene file: a TOML document saying what to simulate, with documented defaults.
//!
//! Loading goes text -> TOML table -> `--set` overrides -> typed [`Scene`] -> [`Scene::validate`].
//! Every error names the file and the dotted key, so that a user can find the line to fix.

use crate::fluid_scene::{FluidSection, FluidSolverKind};
use crate::formula::Formula;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Variables a membrane formula may read, in the order [`membrane_args`] supplies them.
pub const MEMBRANE_FORMULA_VARS: &[&str] = &["x", "t", "L", "pi"];

/// Arguments for a membrane formula at (x, t).
pub fn membrane_args(x: f64, t: f64, length: f64) -> [f64; 4] {
    [x, t, length, std::f64::consts::PI]
}

/// A membrane formula at the points `x` at time `t`, its errors under `membrane.<key>`.
pub fn sample_membrane(f: &Formula, x: &[f64], t: f64, length: f64, key: &str) -> Result<Vec<f64>, String> {
    x.iter()
        .map(|&xi| f.eval(&membrane_args(xi, t, length)).map_err(|e| format!("membrane.{key}: {e}")))
        .collect()
}

/// Variables a contact-angle formula may read (the floor's wettability is a property of the
/// floor, fixed in time), in the order [`angle_args`] supplies them.
pub const ANGLE_FORMULA_VARS: &[&str] = &["x", "L", "pi"];

/// Arguments for a contact-angle formula at x.
pub fn angle_args(x: f64, length: f64) -> [f64; 3] {
    [x, length, std::f64::consts::PI]
}

/// `membrane.solver`: a built-in membrane solver, none, or the name an outside solver
/// (`membrane.command`) goes by; a scene spells it by [`MembraneSolverKind::name`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(from = "String", into = "String")]
pub enum MembraneSolverKind {
    /// No membrane process.
    None,
    /// Discrete Morse flow, each step's minimisation by descent.
    DmfDescent,
    /// Discrete Morse flow, each step's minimiser solved for exactly (the default).
    DmfExact,
    /// The average-acceleration (Newmark) scheme: conserves the energy.
    DmfNewmark,
    /// A droplet's surface membrane over a floor (eta >= 0, Young's contact angle).
    DmfSurface,
    /// Not built in: the name of the solver `membrane.command` runs.
    Outside(String),
}

impl MembraneSolverKind {
    /// What `membrane_node::build` makes from the membrane's parameters alone (`dmf-surface`
    /// also needs the scene's surface section).
    pub const WAVE_SOLVERS: [Self; 3] = [Self::DmfDescent, Self::DmfExact, Self::DmfNewmark];
    /// The membrane solvers built in.
    pub const BUILT_IN: [Self; 4] = [Self::DmfDescent, Self::DmfExact, Self::DmfNewmark, Self::DmfSurface];

    /// The name in scene files.
    pub fn name(&self) -> &str {
        match self {
            Self::None => "none",
            Self::DmfDescent => "dmf-descent",
            Self::DmfExact => "dmf-exact",
            Self::DmfNewmark => "dmf-newmark",
            Self::DmfSurface => "dmf-surface",
            Self::Outside(name) => name,
        }
    }
}

crate::solver_kind::solver_kind_names!(MembraneSolverKind);

/// The largest membrane a scene may ask for: beyond it the per-step arrays and the shared
/// memory segments alone pass a gigabyte.
pub const MAX_ELEMENTS: usize = 10_000_000;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// A short title shown in logs and viewers.
    #[serde(default)]
    pub title: String,
    pub time: TimeSection,
    #[serde(default)]
    pub membrane: MembraneSection,
    #[serde(default)]
    pub fluid: FluidSection,
    #[serde(default)]
    pub coupling: CouplingSection,
    #[serde(default)]
    pub output: OutputSection,
    #[serde(default)]
    pub run: RunSection,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeSection {
    /// Time step h.
    pub dt: f64,
    /// End time; the run takes round(t_end / dt) steps.
    pub t_end: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BoundaryKind {
    Fixed,
    Periodic,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MembraneSection {
    /// Default `dmf-exact`.
    pub solver: MembraneSolverKind,
    /// Length L of the membrane, x in [0, L]. Default 1.
    pub length: f64,
    /// Number of P1 elements. Default 240.
    pub elements: usize,
    /// Areal density. Default 1.
    pub sigma: f64,
    /// Tension. Default 1.
    pub gamma: f64,
    /// `fixed` (default) or `periodic`.
    pub boundary: BoundaryKind,
    /// Initial height above the floor, a formula in x (and L, pi). Default "1".
    pub eta0: String,
    /// Initial vertical velocity, a formula in x. Default "0".
    pub eta_t0: String,
    /// External force density f(x, t). Default "0".
    pub force: String,
    /// `dmf-descent`: relative error bound at which a step's minimisation stops. Default 1e-10.
    pub tolerance: f64,
    /// `dmf-descent`: iteration limit per step; reaching it is an error. Default 100000.
    pub max_iterations: u32,
    /// An outside executable (and its arguments) to run instead of the built-in node. It is
    /// started with `--run ID --role membrane --scene FILE` appended and must speak the protocol
    /// of `schemas::wire`. Empty (default): the built-in `cosim node membrane`.
    pub command: Vec<String>,
    /// `dmf-surface`: the droplet's surface model (eq. 35); `gamma` is its tension gamma_g.
    pub surface: SurfaceSection,
}

/// The virtual surface membrane of a droplet (`membrane.solver = "dmf-surface"`, physics.md
/// section 5): eta >= 0 over a floor, with Young's contact angle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SurfaceSection {
    /// Inertia beta on the wetted set. Default 0: slow motion without oscillation (the paper's
    /// choice for such motion); beta is not a material constant.
    pub beta: f64,
    /// Damping alpha of eta_t: sets how fast the contact line moves (fitted to experiment in
    /// the paper). Default 1.
    pub alpha: f64,
    /// Height over which chi_eps ramps from 0 to 1. Default: four elements (4 L / elements);
    /// much below that the discrete contact line is pinned between nodes; it must stay well
    /// below the drop's height.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub eps: Option<f64>,
    /// Young's contact angle theta in degrees, a formula in x (and L, pi; not t), in (0, 90]:
    /// gamma_s = -gamma cos theta. Default "90".
    pub contact_angle: String,
    /// The contact angle where the drop has wetted the floor (the paper's wetted floor).
    /// Default: `contact_angle`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub contact_angle_wetted: Option<String>,
    /// Minimiser iterations per step at most; reaching it is an error. Default 5000 (a fast
    /// contact line can take a thousand; a resting drop takes a few).
    pub max_iterations: u32,
    /// A step's minimisation stops when the relative stationarity residual is below this.
    /// Default 1e-8 (the contact line's nearly neutral mode converges only linearly below it).
    pub tolerance: f64,
}

impl Default for SurfaceSection {
    fn default() -> Self {
        Self {
            beta: 0.0,
            alpha: 1.0,
            eps: None,
            contact_angle: "90".into(),
            contact_angle_wetted: None,
            max_iterations: 5000,
            tolerance: 1e-8,
        }
    }
}

impl SurfaceSection {
    /// eps, or its default for a mesh of `elements` elements over `length`.
    pub fn eps(&self, length: f64, elements: usize) -> f64 {
        self.eps.unwrap_or(4.0 * length / elements as f64)
    }

    /// The wetted floor's angle formula.
    pub fn contact_angle_wetted(&self) -> &str {
        self.contact_angle_wetted.as_deref().unwrap_or(&self.contact_angle)
    }
}

impl Default for MembraneSection {
    fn default() -> Self {
        Self {
            solver: MembraneSolverKind::DmfExact,
            length: 1.0,
            elements: 240,
            sigma: 1.0,
            gamma: 1.0,
            boundary: BoundaryKind::Fixed,
            eta0: "1".into(),
            eta_t0: "0".into(),
            force: "0".into(),
            tolerance: 1e-10,
            max_iterations: 100_000,
            command: Vec::new(),
            surface: SurfaceSection::default(),
        }
    }
}

/// How the orchestrator couples a membrane and a fluid (used only when both take part).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CouplingScheme {
    /// The paper's serial staggered scheme: the membrane with the last step's loads, then
    /// the fluid with the new boundary; one pass per step.
    Explicit,
    /// Each step iterated to a fixed point of the loads (both nodes repeat the step).
    Implicit,
}

/// The acceleration of an implicit step's fixed-point iteration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AccelerationKind {
    /// x <- x + relaxation (H(x) - x).
    Constant,
    /// Aitken's dynamic relaxation, started from `relaxation` each step.
    Aitken,
    /// Interface quasi-Newton with an inverse Jacobian from least squares, reusing `reuse` steps.
    IqnIls,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CouplingSection {
    /// `explicit` (default) or `implicit`.
    pub scheme: CouplingScheme,
    /// Implicit: a step has converged when the loads change by less than this, relative
    /// (||H(x) - x|| / ||H(x)||). Default 1e-6.
    pub tolerance: f64,
    /// Implicit: iterations per step at most; a step that reaches it goes on unconverged and
    /// is counted in the log and the summary. Default 50.
    pub max_iterations: u32,
    /// Implicit: `constant`, `aitken` or `iqn-ils` (default).
    pub acceleration: AccelerationKind,
    /// The constant relaxation factor, and the first one of each step for the others. Default
    /// 0.1 (preCICE's usual initial relaxation); a pass multiplies an error by about
    /// m_added / m_membrane, so the first update must be below 2 / (1 + that ratio).
    pub relaxation: f64,
    /// `iqn-ils`: past steps whose columns are reused. Default 8.
    pub reuse: usize,
    /// The run is stopped as unstable when, in consecutive steps, the loads change by more
    /// than their own size while the coupled energy (membrane energy plus the fluid's kinetic
    /// energy) grows more than 2-fold: for this many steps, or for two steps of which the
    /// second grew 10-fold. That is faster than any motion the step resolves (the explicit
    /// scheme's added-mass instability). Default 5; 0 disables the watch.
    pub divergence_steps: u32,
}

impl Default for CouplingSection {
    fn default() -> Self {
        Self {
            scheme: CouplingScheme::Explicit,
            tolerance: 1e-6,
            max_iterations: 50,
            acceleration: AccelerationKind::IqnIls,
            relaxation: 0.1,
            reuse: 8,
            divergence_steps: 5,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSection {
    /// Log every N-th step (the first and the last step are always logged). Default 1.
    pub every: u64,
    /// Log the fluid's particles every N-th step (first and last always). Default: `every`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub particles_every: Option<u64>,
    /// The forcing period: the flux through `fluid.flux_section` is summed per period and
    /// summarised at the end. Default: none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub period: Option<f64>,
    /// Write a checkpoint of the whole run every N-th step (`cosim resume` continues from
    /// one). Default: none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checkpoint_every: Option<u64>,
}

impl Default for OutputSection {
    fn default() -> Self {
        Self {
            every: 1,
            particles_every: None,
            period: None,
            checkpoint_every: None,
        }
    }
}

impl OutputSection {
    pub fn particles_every(&self) -> u64 {
        self.particles_every.unwrap_or(self.every)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunSection {
    /// Seconds a node may show no sign of life (no CPU time used) while it owes its
    /// connection or an answer. Default 30.
    pub timeout: f64,
    /// How long, in microseconds, a wait spins before it blocks on an event. Default 50.
    pub spin_us: u64,
}

/// The longest `run.timeout`, seconds.
pub const MAX_TIMEOUT: f64 = 86_400.0;
/// The longest `run.spin_us`, microseconds.
pub const MAX_SPIN_US: u64 = 1_000_000;

impl Default for RunSection {
    fn default() -> Self {
        Self {
            timeout: 30.0,
            spin_us: 50,
        }
    }
}

/// One problem in a scene: where (file and dotted key) and what.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneError {
    pub file: String,
    pub key: String,
    pub problem: String,
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.key.is_empty() {
            write!(f, "{}: {}", self.file, self.problem)
        } else {
            write!(f, "{}: key `{}`: {}", self.file, self.key, self.problem)
        }
    }
}

impl std::error::Error for SceneError {}

/// The checks every section's validation makes, each failure a [`SceneError`] naming the
/// file and the key.
pub struct Check<'a> {
    file: &'a str,
}

impl<'a> Check<'a> {
    pub fn new(file: &'a str) -> Self {
        Self { file }
    }

    pub fn error(&self, key: &str, problem: String) -> SceneError {
        SceneError {
            file: self.file.into(),
            key: key.into(),
            problem,
        }
    }

    pub fn fail<T>(&self, key: &str, problem: String) -> Result<T, SceneError> {
        Err(self.error(key, problem))
    }

    /// `v` is a finite number above 0.
    pub fn positive(&self, key: &str, v: f64) -> Result<(), SceneError> {
        match v.is_finite() && v > 0.0 {
            true => Ok(()),
            false => self.fail(key, format!("must be a positive number, got {v}")),
        }
    }

    /// `v` is a finite number, 0 or above.
    pub fn non_negative(&self, key: &str, v: f64) -> Result<(), SceneError> {
        match v.is_finite() && v >= 0.0 {
            true => Ok(()),
            false => self.fail(key, format!("must be zero or positive, got {v}")),
        }
    }
}

impl Scene {
    /// Parse a scene from TOML text, apply `key=value` overrides, and validate it.
    /// `file` only names the source in errors.
    pub fn load(file: &str, text: &str, overrides: &[String]) -> Result<Scene, SceneError> {
        let check = Check::new(file);
        let mut table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| check.error("", one_line(&e.to_string())))?;
        for o in overrides {
            let malformed = || check.error(o, "an override must look like `section.key=value`".into());
            let (key, value) = o.split_once('=').ok_or_else(malformed)?;
            if key.trim().split('.').any(|part| part.trim().is_empty()) {
                return Err(malformed());
            }
            set_dotted(&mut table, key.trim(), parse_value(value.trim())).map_err(|p| check.error(key.trim(), p))?;
        }
        if let Some((key, v)) = first_non_finite(&table, "") {
            return Err(check.error(&key, format!("must be a finite number, got {v}")));
        }
        let scene: Scene = Scene::deserialize(toml::Value::Table(table.clone())).map_err(|e| {
            let msg = one_line(&e.to_string());
            check.error(&key_of_serde_error(&msg, &table), msg)
        })?;
        scene.validate(file)?;
        Ok(scene)
    }

    /// Number of time steps of the run.
    pub fn steps(&self) -> u64 {
        (self.time.t_end / self.time.dt).round() as u64
    }

    /// Whether a membrane process takes part.
    pub fn has_membrane(&self) -> bool {
        self.membrane.solver != MembraneSolverKind::None
    }

    /// Whether a fluid process takes part (`hydrostatic` needs none).
    pub fn has_fluid(&self) -> bool {
        self.fluid.solver != FluidSolverKind::None && !self.hydrostatic()
    }

    /// Whether the fluid is the pressure of a liquid at rest, computed without a process.
    pub fn hydrostatic(&self) -> bool {
        self.fluid.solver == FluidSolverKind::Hydrostatic
    }

    /// Whether the membrane is a droplet's surface (eta >= 0 over a floor).
    pub fn surface(&self) -> bool {
        self.membrane.solver == MembraneSolverKind::DmfSurface
    }

    /// Check values the types cannot: signs, ranges, formulas, and that a membrane solver
    /// that is not built in comes with the command that runs it. Where the fluid's particles
    /// start and its time step are the fluid solver's to check (`fluid_node::check_scene`).
    pub fn validate(&self, file: &str) -> Result<(), SceneError> {
        let check = Check::new(file);
        check.positive("time.dt", self.time.dt)?;
        check.positive("time.t_end", self.time.t_end)?;
        if self.time.t_end < self.time.dt {
            return check.fail(
                "time.t_end",
                format!("must be at least time.dt = {}, got {}", self.time.dt, self.time.t_end),
            );
        }
        if self.output.every == 0 {
            return check.fail("output.every", "must be at least 1".into());
        }
        if self.output.checkpoint_every == Some(0) {
            return check.fail("output.checkpoint_every", "must be at least 1 (steps)".into());
        }
        if self.output.particles_every == Some(0) {
            return check.fail("output.particles_every", "must be at least 1".into());
        }
        if let Some(period) = self.output.period {
            if !(period.is_finite() && period > 0.0) {
                return check.fail("output.period", format!("must be a positive number, got {period}"));
            }
        }
        check.positive("run.timeout", self.run.timeout)?;
        // Every process turns these into a Duration (and the nodes wait ten times the
        // timeout): a day, and a second of spinning, are more than any run needs.
        if self.run.timeout > MAX_TIMEOUT {
            return check.fail(
                "run.timeout",
                format!("is in seconds and at most {MAX_TIMEOUT} (a day), got {}", self.run.timeout),
            );
        }
        if self.run.spin_us > MAX_SPIN_US {
            return check.fail(
                "run.spin_us",
                format!("is in microseconds and at most {MAX_SPIN_US} (a second), got {}", self.run.spin_us),
            );
        }
        if self.has_membrane() {
            let m = &self.membrane;
            m.solver.check_runnable(&m.command, "membrane", &check)?;
            check.positive("membrane.length", m.length)?;
            check.positive("membrane.sigma", m.sigma)?;
            check.positive("membrane.gamma", m.gamma)?;
            if m.elements < 2 {
                return check.fail("membrane.elements", format!("must be at least 2, got {}", m.elements));
            }
            if m.elements > MAX_ELEMENTS {
                return check.fail(
                    "membrane.elements",
                    format!(
                        "{} elements is more than this build allows ({MAX_ELEMENTS})",
                        m.elements
                    ),
                );
            }
            check.positive("membrane.tolerance", m.tolerance)?;
            if m.max_iterations == 0 {
                return check.fail("membrane.max_iterations", "must be at least 1".into());
            }
            let nodes = self.membrane_x();
            for (key, src) in [
                ("membrane.eta0", &m.eta0),
                ("membrane.eta_t0", &m.eta_t0),
                ("membrane.force", &m.force),
            ] {
                let f = Formula::compile(src, MEMBRANE_FORMULA_VARS).map_err(|p| check.error(key, p))?;
                // Time-dependent formulas are sampled at t = 0 and t = t_end here; the node
                // checks every value it evaluates.
                for t in [0.0, self.time.t_end] {
                    for &x in &nodes {
                        f.eval(&membrane_args(x, t, m.length)).map_err(|p| check.error(key, p))?;
                    }
                }
            }
            let eta0 = Formula::compile(&m.eta0, MEMBRANE_FORMULA_VARS).map_err(|p| check.error("membrane.eta0", p))?;
            let (mut volume, mut peak) = (0.0f64, 0.0f64);
            let h = m.length / m.elements as f64;
            for i in 0..=m.elements {
                let wgt = if i == 0 || i == m.elements { 0.5 * h } else { h };
                let eta = eta0
                    .eval(&membrane_args(i as f64 * h, 0.0, m.length))
                    .map_err(|p| check.error("membrane.eta0", p))?;
                volume += wgt * eta;
                peak = peak.max(eta.abs());
            }
            // Round-off of a zero-mean shape must not pass for a positive volume.
            if volume <= 1e-12 * m.length * peak {
                return check.fail(
                    "membrane.eta0",
                    format!("the enclosed volume is {volume}, it must be positive (eta is a height above the floor)"),
                );
            }
        }
        if self.surface() {
            self.validate_surface(file)?;
        }
        if self.hydrostatic() {
            if !self.has_membrane() {
                return check.fail(
                    "fluid.solver",
                    "`hydrostatic` is the pressure under a membrane, and the scene has none".into(),
                );
            }
            check.positive("fluid.rho", self.fluid.rho)?;
            if !self.fluid.gravity.iter().all(|g| g.is_finite()) {
                return check.fail("fluid.gravity", format!("must be finite, got {:?}", self.fluid.gravity));
            }
            if !self.fluid.valves.is_empty() {
                return check.fail(
                    "fluid.valves",
                    "valves are rigid bodies in a particle fluid; `hydrostatic` has no particles".into(),
                );
            }
        }
        if self.has_fluid() {
            self.fluid.validate(file)?;
        }
        if self.coupled() {
            self.validate_coupling(file)?;
        } else if self.has_fluid() && !self.fluid.valves.is_empty() {
            return check.fail(
                "fluid.valves",
                "valves hang from the membrane, and the scene has none".into(),
            );
        } else if self.has_fluid() && self.fluid.membrane_rise.is_some() {
            return check.fail(
                "fluid.membrane_rise",
                "sizes the membrane's particle columns, and the scene has no membrane".into(),
            );
        } else if let Some(i) = self.fluid.blocks.iter().position(|b| b.under_membrane) {
            if self.has_fluid() {
                return check.fail(
                    &format!("fluid.blocks[{i}].under_membrane"),
                    "fills the region under the membrane's eta0, and the scene has no membrane \
                     (membrane.solver = \"none\")"
                        .into(),
                );
            }
        }
        if !self.has_membrane() && !self.has_fluid() {
            return check.fail(
                "membrane.solver",
                "the scene has neither a membrane nor a fluid: nothing to run".into(),
            );
        }
        Ok(())
    }

    /// A droplet's surface: fixed dry ends, eta0 >= 0, angles in (0, 90] degrees.
    fn validate_surface(&self, file: &str) -> Result<(), SceneError> {
        let check = Check::new(file);
        let (m, sf) = (&self.membrane, &self.membrane.surface);
        if m.boundary != BoundaryKind::Fixed {
            return Err(check.error(
                "membrane.boundary",
                "`dmf-surface` needs \"fixed\": the drop's domain ends on dry floor".into(),
            ));
        }
        for (key, v) in [("membrane.surface.beta", sf.beta), ("membrane.surface.alpha", sf.alpha)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(check.error(key, format!("must be a non-negative number, got {v}")));
            }
        }
        if let Some(e) = sf.eps {
            if !(e.is_finite() && e > 0.0) {
                return Err(check.error(
                    "membrane.surface.eps",
                    format!("must be a positive number, got {e}"),
                ));
            }
        }
        if sf.max_iterations == 0 {
            return Err(check.error("membrane.surface.max_iterations", "must be at least 1".into()));
        }
        if !(sf.tolerance.is_finite() && sf.tolerance > 0.0) {
            return Err(check.error(
                "membrane.surface.tolerance",
                format!("must be a positive number, got {}", sf.tolerance),
            ));
        }
        let nodes = self.membrane_x();
        for (key, src) in [
            ("membrane.surface.contact_angle", sf.contact_angle.as_str()),
            ("membrane.surface.contact_angle_wetted", sf.contact_angle_wetted()),
        ] {
            let f = Formula::compile(src, ANGLE_FORMULA_VARS).map_err(|p| check.error(key, p))?;
            for &x in &nodes {
                let theta = f.eval(&angle_args(x, m.length)).map_err(|p| check.error(key, p))?;
                if !(theta > 0.0 && theta <= 90.0) {
                    return Err(check.error(
                        key,
                        format!(
                            "is {theta} degrees at x = {x}; a drop whose surface is a graph over the floor has an angle \
                             in (0, 90]"
                        ),
                    ));
                }
            }
        }
        let eta0 = Formula::compile(&m.eta0, MEMBRANE_FORMULA_VARS).map_err(|p| check.error("membrane.eta0", p))?;
        for (i, &x) in nodes.iter().enumerate() {
            let e = eta0
                .eval(&membrane_args(x, 0.0, m.length))
                .map_err(|p| check.error("membrane.eta0", p))?;
            let end = i == 0 || i + 1 == nodes.len();
            if e < 0.0 || (end && e != 0.0) {
                return Err(check.error(
                    "membrane.eta0",
                    format!(
                        "is {e} at x = {x}; a drop's surface is >= 0 everywhere and 0 (dry floor) at both ends \
                         (use max(0, ...))"
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Whether the fluid is enclosed by the membrane, with no free surface (`fluid.free_surface`
    /// is false, the default when coupled) and no droplet's surface that it could slide in.
    pub fn sealed(&self) -> bool {
        self.coupled() && !self.surface() && !self.fluid.free_surface.unwrap_or(false)
    }

    /// Whether a membrane and a fluid are coupled.
    pub fn coupled(&self) -> bool {
        self.has_membrane() && self.has_fluid()
    }

    /// What a coupled scene needs beyond each section on its own: a coupling that can
    /// converge, and a fluid section that fits the membrane (its columns, ends and valves).
    fn validate_coupling(&self, file: &str) -> Result<(), SceneError> {
        let check = Check::new(file);
        let c = &self.coupling;
        if !(c.tolerance.is_finite() && c.tolerance > 0.0) {
            return check.fail(
                "coupling.tolerance",
                format!("must be a positive number, got {}", c.tolerance),
            );
        }
        if c.max_iterations == 0 {
            return check.fail("coupling.max_iterations", "must be at least 1".into());
        }
        if !(c.relaxation.is_finite() && c.relaxation > 0.0 && c.relaxation <= 1.0) {
            return check.fail(
                "coupling.relaxation",
                format!("must be in (0, 1], got {}", c.relaxation),
            );
        }
        let (m, f) = (&self.membrane, &self.fluid);
        if f.outside() {
            // What fits the built-in fluid's particles to the membrane is the outside fluid's
            // own business.
            return Ok(());
        }
        let columns = m.length / f.spacing;
        if (columns - columns.round()).abs() > 1e-6 * columns.max(1.0) {
            return check.fail(
                "fluid.spacing",
                format!(
                    "must divide membrane.length = {} (the membrane's particles stand in columns one spacing \
                     wide), got {} ({columns:.4} columns)",
                    m.length, f.spacing
                ),
            );
        }
        if m.boundary == BoundaryKind::Periodic && f.periodic_x != Some([0.0, m.length]) {
            return check.fail(
                "fluid.periodic_x",
                format!(
                    "a periodic membrane needs the fluid periodic over [0, {}] too",
                    m.length
                ),
            );
        }
        if m.boundary == BoundaryKind::Fixed && f.periodic_x.is_some() {
            return check.fail(
                "fluid.periodic_x",
                "a membrane with fixed ends closes the fluid at x = 0 and x = L; a periodic fluid under it needs \
                 membrane.boundary = \"periodic\""
                    .into(),
            );
        }
        let eta0 = Formula::compile(&m.eta0, MEMBRANE_FORMULA_VARS).map_err(|p| check.error("membrane.eta0", p))?;
        for (i, v) in f.valves.iter().enumerate() {
            let key = |k: &str| format!("fluid.valves[{i}].{k}");
            let top = eta0.eval(&membrane_args(v.x, 0.0, m.length)).unwrap_or(f64::NAN);
            if !(v.x.is_finite() && v.x >= 0.0 && v.x <= m.length) {
                return check.fail(
                    &key("x"),
                    format!("must lie on the membrane, in [0, {}], got {}", m.length, v.x),
                );
            }
            if !(v.length.is_finite() && v.length >= 2.0 * f.spacing && v.length <= top + 1e-9 * f.spacing) {
                return check.fail(
                    &key("length"),
                    format!(
                        "must be at least two spacings and at most eta0 there ({top}), got {}",
                        v.length
                    ),
                );
            }
            if v.thickness == 0 {
                return check.fail(&key("thickness"), "must be at least 1".into());
            }
            let [lo, hi] = v.stops;
            if !(lo <= 0.0 && hi >= 0.0 && lo > -1.5 && hi < 1.5) {
                return check.fail(
                    &key("stops"),
                    format!("must hold 0 (the valve starts hanging down) within (-1.5, 1.5) rad, got [{lo}, {hi}]"),
                );
            }
            if let Some(floor) = v.floor {
                if !(floor.is_finite() && top - v.length >= floor - 1e-9 * f.spacing) {
                    return check.fail(
                        &key("floor"),
                        format!("the rod reaches down to {}, below the floor {floor}", top - v.length),
                    );
                }
            }
        }
        Ok(())
    }

    /// Node positions of the membrane mesh (M + 1 for fixed ends, M for periodic).
    pub fn membrane_x(&self) -> Vec<f64> {
        let m = &self.membrane;
        let n = match m.boundary {
            BoundaryKind::Fixed => m.elements + 1,
            BoundaryKind::Periodic => m.elements,
        };
        let h = m.length / m.elements as f64;
        (0..n).map(|i| i as f64 * h).collect()
    }

    /// The scene as TOML, with every default spelled out (what a run actually used).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# scene could not be written: {e}\n"))
    }
}

/// The first number of a scene that is NaN or infinite, with its key: no key takes one (TOML
/// writes them `nan` and `inf`), in the sections a scene uses or not.
fn first_non_finite(table: &toml::Table, prefix: &str) -> Option<(String, f64)> {
    table.iter().find_map(|(k, v)| {
        let key = format!("{prefix}{k}");
        match v {
            toml::Value::Float(f) if !f.is_finite() => Some((key, *f)),
            toml::Value::Table(t) => first_non_finite(t, &format!("{key}.")),
            toml::Value::Array(items) => items.iter().enumerate().find_map(|(i, item)| match item {
                toml::Value::Float(f) if !f.is_finite() => Some((key.clone(), *f)),
                toml::Value::Table(t) => first_non_finite(t, &format!("{key}[{i}].")),
                toml::Value::Array(inner) => inner
                    .iter()
                    .find_map(|x| x.as_float().filter(|f| !f.is_finite()))
                    .map(|f| (key.clone(), f)),
                _ => None,
            }),
            _ => None,
        }
    })
}

/// TOML values in `--set` are TOML (`0.5`, `"dmf-exact"`, `[1, 2]`); a bare word is a string.
fn parse_value(text: &str) -> toml::Value {
    match format!("v = {text}").parse::<toml::Table>() {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(text.into())),
        Err(_) => toml::Value::String(text.into()),
    }
}

/// Set `key` (`section.key`, and `section.array[i].key` into an array of tables) to `value`.
fn set_dotted(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    let mut parts: Vec<&str> = key.split('.').collect();
    let last = parts.pop().filter(|s| !s.is_empty()).ok_or("empty key")?;
    let mut t = table;
    for p in parts {
        t = match p.split_once('[') {
            Some((name, index)) => entry_of(t, name, index)?,
            None => t
                .entry(p.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                .as_table_mut()
                .ok_or_else(|| format!("`{p}` is not a section"))?,
        };
    }
    t.insert(last.to_string(), value);
    Ok(())
}

/// Entry `index]` (the text after `[`) of the array of tables `name` in `t`.
fn entry_of<'t>(t: &'t mut toml::Table, name: &str, index: &str) -> Result<&'t mut toml::Table, String> {
    let i: usize = index
        .strip_suffix(']')
        .and_then(|i| i.parse().ok())
        .ok_or_else(|| format!("`{name}[{index}` is not an entry of a list: write `{name}[0]`"))?;
    let items = t
        .get_mut(name)
        .and_then(|v| v.as_array_mut())
        .ok_or_else(|| format!("`{name}` is not a list of entries in the scene"))?;
    let len = items.len();
    items
        .get_mut(i)
        .and_then(|v| v.as_table_mut())
        .ok_or_else(|| format!("`{name}` has {len} entries (from 0), so there is no `{name}[{i}]`"))
}

/// serde names the offending field but not where it sits; find it in the table (depth
/// first, arrays of tables included) so the message carries the full dotted key.
fn key_of_serde_error(msg: &str, table: &toml::Table) -> String {
    // serde's path of the value or table concerned (" in `fluid.blocks.y`"): no array index.
    let path = msg.rsplit_once(" in `").and_then(|(_, tail)| tail.split_once('`')).map(|(p, _)| p);
    let quoted: Vec<&str> = msg.split('`').skip(1).step_by(2).collect();
    let field = quoted.first().copied();
    if let Some(path) = path {
        // A value's path (a type error: its first quoted word is the offending value,
        // `invalid type: integer `1``, which must not pass for the key).
        if let Some((key, value)) = resolve_path(table, path, msg) {
            if !value.is_table() || msg.starts_with("invalid ") {
                return key;
            }
        }
        // An unknown field's message ends with the path of its table; a missing one is named
        // under the table it is missing from (searching the scene for it would find a
        // namesake elsewhere: a valve's `length` is not `membrane.length`).
        let missing = msg.starts_with("missing field");
        match field.filter(|_| missing || msg.starts_with("unknown field")) {
            Some(field) => {
                return field_in_table(table, path, field, missing).unwrap_or_else(|| format!("{path}.{field}"));
            }
            // Anything else is about the value at the path, whatever it quotes (`unknown
            // variant `a``, `wanted exactly 1 element`).
            None => return resolve_path(table, path, msg).map_or_else(|| path.to_string(), |(key, _)| key),
        }
    }
    let Some(field) = field else {
        return String::new();
    };
    find_key(table, field, "").unwrap_or_else(|| field.to_string())
}

/// The dotted path of serde's `path` with the index of the array-of-tables entry it runs
/// through (the first entry whose value is of the kind the message says is wrong).
fn resolve_path(table: &toml::Table, path: &str, msg: &str) -> Option<(String, toml::Value)> {
    let kind = msg.strip_prefix("invalid type: ").unwrap_or("");
    let (mut at, mut out) = (toml::Value::Table(table.clone()), String::new());
    for part in path.split('.') {
        let next = match &at {
            toml::Value::Table(t) => t.get(part)?.clone(),
            _ => return None,
        };
        out += &if out.is_empty() { part.to_string() } else { format!(".{part}") };
        at = match next {
            toml::Value::Array(items) if items.iter().any(|i| i.is_table()) => {
                let rest = path.strip_prefix(&format!("{out}."))?;
                let leaf = rest.split('.').next()?;
                let holds = |i: &toml::Value| i.get(leaf).map(type_word);
                let pick = items
                    .iter()
                    .position(|i| holds(i).is_some_and(|w| kind.starts_with(w)))
                    .or_else(|| items.iter().position(|i| holds(i).is_some()))?;
                out += &format!("[{pick}]");
                items[pick].clone()
            }
            v => v,
        };
    }
    Some((out, at))
}

/// How serde's messages call a TOML value's type.
fn type_word(v: &toml::Value) -> &'static str {
    match v {
        toml::Value::String(_) => "string",
        toml::Value::Integer(_) => "integer",
        toml::Value::Float(_) => "floating point",
        toml::Value::Boolean(_) => "boolean",
        toml::Value::Datetime(_) => "datetime",
        toml::Value::Array(_) => "sequence",
        toml::Value::Table(_) => "map",
    }
}

/// `path.field` where `path` is a table or an array of tables: in an array, the first entry
/// that holds the field (`missing`: that lacks it).
fn field_in_table(table: &toml::Table, path: &str, field: &str, missing: bool) -> Option<String> {
    let at = path
        .split('.')
        .try_fold(toml::Value::Table(table.clone()), |v, k| v.get(k).cloned())?;
    match at {
        toml::Value::Array(items) => {
            let i = items
                .iter()
                .position(|i| i.as_table().is_some_and(|t| t.contains_key(field) != missing))?;
            Some(format!("{path}[{i}].{field}"))
        }
        toml::Value::Table(_) => Some(format!("{path}.{field}")),
        _ => None,
    }
}

fn find_key(table: &toml::Table, field: &str, prefix: &str) -> Option<String> {
    if table.contains_key(field) {
        return Some(format!("{prefix}{field}"));
    }
    for (name, v) in table {
        let found = match v {
            toml::Value::Table(t) => find_key(t, field, &format!("{prefix}{name}.")),
            toml::Value::Array(items) => items.iter().enumerate().find_map(|(i, item)| {
                item.as_table()
                    .and_then(|t| find_key(t, field, &format!("{prefix}{name}[{i}].")))
            }),
            _ => None,
        };
        if found.is_some() {
            return found;
        }
    }
    None
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    const MIN: &str = "[time]\ndt = 0.01\nt_end = 1.0\n";

    #[test]
    fn defaults_fill_missing_sections() {
        let s = Scene::load("s.toml", MIN, &[]).unwrap();
        assert_eq!(s.membrane.elements, 240);
        assert_eq!(s.steps(), 100);
    }

    #[test]
    fn override_replaces_value() {
        let s = Scene::load(
            "s.toml",
            MIN,
            &["membrane.sigma=0.5".into(), "membrane.solver=dmf-newmark".into()],
        )
        .unwrap();
        assert_eq!(s.membrane.sigma, 0.5);
        assert_eq!(s.membrane.solver.name(), "dmf-newmark");
    }

    #[test]
    fn unknown_key_names_section_and_key() {
        let e = Scene::load("s.toml", &format!("{MIN}[membrane]\nsigmaa = 1\n"), &[]).unwrap_err();
        assert_eq!(e.key, "membrane.sigmaa", "{e}");
    }

    #[test]
    fn unknown_nested_key_names_its_full_path() {
        let text = format!("{MIN}[fluid]\nsolver = \"mps\"\n[[fluid.blocks]]\nx = [0, 1]\ny = [0, 1]\nz = 2\n");
        let e = Scene::load("s.toml", &text, &[]).unwrap_err();
        assert_eq!(e.key, "fluid.blocks[0].z", "{e}");
    }

    #[test]
    fn missing_field_is_named_where_it_is_missing_not_by_a_namesake() {
        // `length` exists as membrane.length; the valve's own must be named.
        let text = format!(
            "{MIN}[membrane]\nlength = 2.0\n[fluid]\nsolver = \"mps\"\n[[fluid.valves]]\nx = 0.5\nlength = 0.2\n[[fluid.valves]]\nx = 1.5\n"
        );
        let e = Scene::load("s.toml", &text, &[]).unwrap_err();
        assert_eq!(e.key, "fluid.valves[1].length", "{e}");
        let e = Scene::load("s.toml", "[time]\nt_end = 1.0\n", &[]).unwrap_err();
        assert_eq!(e.key, "time.dt", "{e}");
    }

    /// Found by tests/scene_fuzz.rs: each message named no key, or a wrong one.
    #[test]
    fn malformed_overrides_and_misplaced_values_are_named_by_their_key() {
        for o in ["=1", " = ", "time..dt=1", ".dt=1"] {
            let e = Scene::load("s.toml", MIN, &[o.into()]).unwrap_err();
            assert_eq!((e.key.as_str(), e.problem.as_str()), (o, "an override must look like `section.key=value`"));
        }
        let blocks = format!("{MIN}[fluid]\nsolver = \"mps\"\n[[fluid.blocks]]\nx = [0, 1]\ny = [0, 1]\n");
        let two = format!("{blocks}[[fluid.blocks]]\nx = [1, 2]\ny = 3\n");
        let e = Scene::load("s.toml", &two, &[]).unwrap_err();
        assert_eq!(e.key, "fluid.blocks[1].y", "{e}");
        let e = Scene::load("s.toml", MIN, &["membrane.sigma={ a = 1 }".into()]).unwrap_err();
        assert_eq!(e.key, "membrane.sigma", "{e}");
        let e = Scene::load("s.toml", MIN, &["coupling.acceleration={}".into()]).unwrap_err();
        assert_eq!(e.key, "coupling.acceleration", "{e}");
        let e = Scene::load("s.toml", MIN, &["membrane.boundary={ a = 1 }".into()]).unwrap_err();
        assert_eq!(e.key, "membrane.boundary", "{e}");
        let e = Scene::load("s.toml", &format!("{MIN}x = 1\n"), &[]).unwrap_err();
        assert_eq!(e.key, "time.x", "{e}");
    }

    /// Found by `cosim validate --set KEY=nan` over every key: a section the scene does not use
    /// took NaN and infinity, and the log's scene held them.
    #[test]
    fn no_key_takes_nan_or_infinity_used_or_not() {
        for (o, key) in [
            ("membrane.sigma=nan", "membrane.sigma"),
            ("coupling.relaxation=inf", "coupling.relaxation"),
            ("fluid.rho=-inf", "fluid.rho"),
            ("fluid.gravity=[0, nan]", "fluid.gravity"),
            ("membrane.surface.eps=inf", "membrane.surface.eps"),
        ] {
            let e = Scene::load("s.toml", MIN, &[o.into()]).unwrap_err();
            assert_eq!(e.key, key, "{o}: {e}");
            assert!(e.problem.starts_with("must be a finite number, got "), "{o}: {e}");
        }
        let text = format!("{MIN}[fluid]\nsolver = \"mps\"\n[[fluid.blocks]]\nx = [0, 1]\ny = [0, inf]\n");
        assert_eq!(Scene::load("s.toml", &text, &[]).unwrap_err().key, "fluid.blocks[0].y");
    }

    #[test]
    fn an_override_reaches_an_entry_of_a_list() {
        let text = format!("{MIN}[fluid]\nsolver = \"mps\"\n[[fluid.blocks]]\nx = [0, 1]\ny = [0, 1]\n");
        let s = Scene::load("s.toml", &text, &["fluid.blocks[0].y=[0, 0.5]".into()]).unwrap();
        assert_eq!(s.fluid.blocks[0].y, [0.0, 0.5]);
        for (o, says) in [
            ("fluid.blocks[1].y=[0, 1]", "`blocks` has 1 entries (from 0), so there is no `blocks[1]`"),
            ("fluid.walls[0].box=[0, 1, 0, 1]", "`walls` is not a list of entries in the scene"),
            ("fluid.blocks[x].y=1", "`blocks[x]` is not an entry of a list: write `blocks[0]`"),
        ] {
            let e = Scene::load("s.toml", &text, &[o.into()]).unwrap_err();
            assert_eq!((e.key.as_str(), e.problem.as_str()), (o.split('=').next().unwrap(), says), "{o}");
        }
    }

    #[test]
    fn negative_sigma_is_rejected_by_key() {
        let e = Scene::load("s.toml", MIN, &["membrane.sigma=-1".into()]).unwrap_err();
        assert_eq!(e.key, "membrane.sigma");
    }

    /// Every formula key takes every way of writing a number (exmex alone refuses `1e6`).
    #[test]
    fn every_formula_key_takes_e_notation_and_bare_decimals() {
        let numbers = ["1e-3", "2.5E-3", ".5", "5.", "1e+0"];
        for key in ["membrane.eta0", "membrane.eta_t0", "membrane.force"] {
            for n in numbers {
                let formula = format!("1 + {n}*sin(2*pi*x/L)");
                let s = Scene::load("s.toml", MIN, &[format!("{key}=\"{formula}\"")])
                    .unwrap_or_else(|e| panic!("{key} = {formula}: {e}"));
                let src = match key {
                    "membrane.eta0" => &s.membrane.eta0,
                    "membrane.eta_t0" => &s.membrane.eta_t0,
                    _ => &s.membrane.force,
                };
                let f = Formula::compile(src, MEMBRANE_FORMULA_VARS).unwrap();
                let want = 1.0 + n.parse::<f64>().unwrap() * (0.5 * std::f64::consts::PI).sin();
                assert_eq!(f.eval(&membrane_args(0.25, 0.0, 1.0)).unwrap(), want, "{key} = {formula}");
            }
        }
        let drop = "[membrane]\nsolver = \"dmf-surface\"\neta0 = \"max(0, 0.1 - 4e-1*(x - 0.5)^2)\"\n";
        for key in ["membrane.surface.contact_angle", "membrane.surface.contact_angle_wetted"] {
            for n in ["4.5e1", "4.5E+1", "45.", ".45e2"] {
                let s = Scene::load("s.toml", &format!("{MIN}{drop}"), &[format!("{key}=\"{n}\"")])
                    .unwrap_or_else(|e| panic!("{key} = {n}: {e}"));
                let sf = &s.membrane.surface;
                let src = if key.ends_with("wetted") { sf.contact_angle_wetted() } else { &sf.contact_angle };
                let f = Formula::compile(src, ANGLE_FORMULA_VARS).unwrap();
                assert_eq!(f.eval(&angle_args(0.5, 1.0)).unwrap(), 45.0, "{key} = {n}");
            }
        }
    }

    #[test]
    fn zero_volume_is_rejected() {
        let e = Scene::load("s.toml", MIN, &["membrane.eta0=\"sin(2*pi*x)\"".into()]).unwrap_err();
        assert_eq!(e.key, "membrane.eta0");
        assert!(e.problem.contains("volume"), "{e}");
    }
}
