//! The `[fluid]` section of a scene: an MPS particle fluid in 2-D.
//!
//! ```toml
//! [fluid]
//! solver = "mps"            # "none" (default), "mps", "mps-hs-hl", "hydrostatic"
//! spacing = 0.005           # l0, the lattice spacing of the particles
//! gravity = [0.0, -9.81]
//! [[fluid.blocks]]          # fluid rectangles, filled on the lattice
//! x = [0.0, 0.1]
//! y = [0.0, 0.2]
//! # under_membrane = true   # coupled: only the points under the membrane's eta0 (a drop)
//! [[fluid.walls]]           # a tank: floor and two side walls, open top
//! box = [0.0, 0.6, 0.0, 0.3]
//! [[fluid.walls]]           # or any polyline; the solid is on its right-hand side
//! polyline = [[0.3, 0.0], [0.3, 0.05], [0.35, 0.05]]
//! ```
//!
//! Every particle sits on one lattice, `origin + ((i + 1/2) l0, (j + 1/2) l0)`, so that fluid
//! and wall particles start a spacing apart. The origin is the periodic `x0` (if any) in x and,
//! otherwise, the first wall's first corner (a box's `(x0, y0)`, a polyline's first point), or
//! the first block's lower-left corner. Put walls and block edges on that lattice (multiples
//! of the spacing from the origin) for a clean start; other edges are rasterised (a lattice
//! point belongs to a block if its centre lies in `[x0, x1) x [y0, y1)`).
//!
//! Walls are one layer of wall particles (pressure solved) backed by dummy particles (they only
//! count in the number density); the number of layers follows from the radii so that a wall
//! particle and a fluid particle next to the wall see a full neighbourhood:
//! `max(ceil(r_e), ceil(r_e_density), ceil(r_e_laplacian - 1))` layers in all (4 for the
//! defaults: the number density reaches 3.1 spacings).

use crate::scene::{Check, SceneError};
use serde::{Deserialize, Serialize};

/// `fluid.solver`: which fluid, if any, or the name an outside solver (`fluid.command`) goes
/// by; a scene spells it by [`FluidSolverKind::name`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(from = "String", into = "String")]
pub enum FluidSolverKind {
    /// No fluid (the default).
    None,
    /// MPS after Koshizuka & Oka (1996).
    Mps,
    /// The low-noise MPS variant (higher-order source and Laplacian, after Khayyer & Gotoh).
    MpsHsHl,
    /// The pressure of a liquid at rest under the membrane, p = p0 + rho g . (x, y), with p0
    /// absorbed by the membrane's multiplier: computed by the orchestrator, no fluid process.
    Hydrostatic,
    /// Not built in: the name of the solver `fluid.command` runs.
    Outside(String),
}

impl FluidSolverKind {
    /// The fluids built in.
    pub const BUILT_IN: [Self; 3] = [Self::Mps, Self::MpsHsHl, Self::Hydrostatic];
    /// The particle solvers: what the built-in fluid process runs.
    pub const PARTICLES: [Self; 2] = [Self::Mps, Self::MpsHsHl];

    /// The name in scene files.
    pub fn name(&self) -> &str {
        match self {
            Self::None => "none",
            Self::Mps => "mps",
            Self::MpsHsHl => "mps-hs-hl",
            Self::Hydrostatic => "hydrostatic",
            Self::Outside(name) => name,
        }
    }
}

crate::solver_kind::solver_kind_names!(FluidSolverKind);

/// The most particles a scene may ask for (fluid and boundary, estimated before any is made).
pub const MAX_PARTICLES: usize = 5_000_000;

/// The default number-density radius (`fluid.r_e_density`), in spacings: MPS-Basic's
/// (github.com/MPS-Basic/MPS-Basic, `radiusRatioForNumberDensity` of its examples).
pub const DENSITY_RADIUS: f64 = 3.1;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FluidSection {
    /// Default `none`: no fluid process.
    pub solver: FluidSolverKind,
    /// An outside executable (and its arguments) to run instead of the built-in node. It is
    /// started with `--run ID --role fluid --scene FILE` appended and must speak the protocol
    /// of `schemas::wire` (docs/protocol.md). Empty (default): the built-in `cosim node fluid`.
    /// An outside fluid reads the keys it needs from the scene; only `rho`, `mu` and `gravity`
    /// are checked here.
    pub command: Vec<String>,
    /// Particle spacing l0 (length). Default 0.01.
    pub spacing: f64,
    /// Density. Default 1000 (water, SI).
    pub rho: f64,
    /// Dynamic viscosity (0 = inviscid). Default 1e-3 (water, SI).
    pub mu: f64,
    /// Body force per unit mass, `[gx, gy]`. Default `[0, -9.81]`.
    pub gravity: [f64; 2],
    /// Kernel radius of the gradient (and of `mps-hs-hl`'s number density), in spacings. Default 2.1.
    pub r_e: f64,
    /// Kernel radius for the Laplacians (viscosity and pressure), in spacings. Default 4.0
    /// (Koshizuka & Oka 1996).
    pub r_e_laplacian: f64,
    /// Kernel radius of the number density n* that the pressure equation's source and the
    /// free-surface test (n* < beta n0) read, in spacings. Default 3.1, the radius
    /// MPS-Basic's standard MPS uses for the number density: with the gradient's 2.1 the
    /// density source of `mps` turns each particle's jitter into a pressure noise of about
    /// 0.4 rho g H in the hydrostatic tank (0.1 with 3.1), and the free-surface test of
    /// `mps-hs-hl` (whose source is the velocity divergence) flickers on the top row (0.15;
    /// 0.04 with 3.1).
    pub r_e_density: f64,
    /// Free-surface threshold: a particle with n* < beta n0 gets p = 0. Default 0.97.
    pub beta: f64,
    /// Relative residual ||b - A p|| / ||b|| at which the pressure solve stops.
    /// Default 1e-9.
    pub tolerance: f64,
    /// Pressure-solve iteration limit per step; reaching it is an error. Default 2000.
    pub max_iterations: u32,
    /// The preconditioner of the pressure solve's conjugate gradients: `gauss-seidel`
    /// (default) or `ic0` (see [`Preconditioner`]).
    pub preconditioner: Preconditioner,
    /// Courant limit: dt * u_max / l0 <= courant. Default 0.2.
    pub courant: f64,
    /// false (default): every step is `time.dt`, checked against the Courant and viscous
    /// limits. true: each `time.dt` is split into equal sub-steps under both limits, from the
    /// actual particle speed.
    pub adaptive_dt: bool,
    /// Periodic in x over `[x0, x1)` (a whole number of spacings). Default: not periodic.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub periodic_x: Option<[f64; 2]>,
    /// Ikeda's compressibility term: the pressure equation gets `- rho alpha p / dt^2`
    /// (alpha in 1/pressure, sound speed 1/sqrt(rho alpha)). It keeps the system regular
    /// when the fluid has no free surface. Default 0.45e-9 (water, 1/Pa); 0 disables it, and a
    /// step then fails if a region of fluid has no free surface.
    pub compressibility: f64,
    /// Whether particles with n* < beta n0 are free surface (p = 0). Default: true for a
    /// fluid alone, false for a fluid coupled to a membrane, which encloses it. Without a free
    /// surface the pressure is known up to a constant; each connected region gets zero mean
    /// pressure (the membrane's volume multiplier takes up the level, see docs/coupling.md),
    /// and negative pressures are kept.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub free_surface: Option<bool>,
    /// `mps`: relaxation factor gamma of the density source term, b = gamma rho/dt^2 (n* - n0)/n0.
    /// Default 0.2, the value of Koshizuka's textbook code (Koshizuka, Shibata, Kondo &
    /// Matsunaga 2014); 1 is the 1996 paper, which lets close pairs blow up in a dam break.
    pub relaxation: f64,
    /// `mps-hs-hl`: weight gamma of the density-deviation term mixed into the
    /// velocity-divergence source (Tanaka & Masunaga 2010 use 0.01 to 0.05). Default 0.01.
    pub density_weight: f64,
    /// The particle-collision step that keeps particles apart.
    pub collision: CollisionSection,
    /// Fluid rectangles (a coupled one may be cut to the region under the membrane's eta0:
    /// `under_membrane = true`).
    pub blocks: Vec<FluidBlock>,
    /// Walls: `{ box = [x0, x1, y0, y1] }` (floor and two side walls, open top) or
    /// `{ polyline = [[x, y], ...] }` (the solid is on the right when walking along it).
    pub walls: Vec<WallSpec>,
    /// Rigid valves hinged on the membrane (a fluid coupled to a membrane only).
    pub valves: Vec<ValveSpec>,
    /// x of a vertical section through which the fluid's volume flux is measured (logged per
    /// step, summed per `output.period`). Default: none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub flux_section: Option<f64>,
    /// Marks the fluid particles of the lattice column nearest this x at the start; their
    /// paths go out on `/fluid/marked` with every particle snapshot. Default: none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub marked_x: Option<f64>,
    /// A fluid under a membrane: the largest rise of the membrane between neighbouring
    /// particle columns (a drop's steep edge) that the columns' particles are built for, in
    /// spacings. Each column gets ceil(membrane_rise) dummies more than a wall's layers, so
    /// that a lower column's particles stand beside a higher column's fluid; a step that rises
    /// by more than membrane_rise + layers - 1 spacings stops the run with an error naming this
    /// key. Default: twice the steepest rise of eta0.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub membrane_rise: Option<f64>,
}

/// The preconditioner M = L L^T of the pressure CG (L lower triangular); from 500 unknowns
/// on (`fluid_node::pressure::DEFLATE_MIN`), a coarse level over aggregates of particles is added to either.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Preconditioner {
    /// Symmetric Gauss-Seidel (SSOR with omega = 1): L = (D + A_L) D^-1/2 from A's own
    /// entries, no factorisation to pay each step.
    #[default]
    GaussSeidel,
    /// Incomplete Cholesky IC(0) of A without its weakest couplings (row sums kept): fewer
    /// iterations on small systems, a factorisation each step.
    Ic0,
}

/// A rigid rod hanging from a hinge on the membrane, free only to rotate about it (the hinge
/// moves with the membrane); the fluid's forces and torques turn it (Koshizuka, Nobe & Oka
/// 1998: computed as fluid for a step, then given the rotation about the hinge that keeps its
/// angular momentum). Angles are radians from hanging straight down, positive turning the tip
/// towards +x.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValveSpec {
    /// x of the hinge on the membrane.
    pub x: f64,
    /// Length of the rod below the hinge.
    pub length: f64,
    /// Particles across the rod. Default 2 (one layer lets fluid squeeze through).
    #[serde(default = "ValveSpec::default_thickness")]
    pub thickness: usize,
    /// `[min, max]` angle: the stops. Default `[0, 1.2]`: closed hanging down, opening towards +x
    /// only, as a heart valve does.
    #[serde(default = "ValveSpec::default_stops")]
    pub stops: [f64; 2],
    /// Height the tip cannot go below (a floor it rests on, half a spacing above it). Default: none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub floor: Option<f64>,
    /// A torsion spring in the hinge: the torque (per unit depth) per radian turned from the
    /// closing stop `stops[0]`, pulling the rod back to it (a check valve's spring; a leaflet's
    /// own elasticity). Default 0: the rod turns only with the fluid.
    #[serde(default, skip_serializing_if = "ValveSpec::is_zero")]
    pub spring: f64,
}

impl ValveSpec {
    fn is_zero(x: &f64) -> bool {
        *x == 0.0
    }
    fn default_thickness() -> usize {
        2
    }
    fn default_stops() -> [f64; 2] {
        [0.0, 1.2]
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CollisionSection {
    /// Pairs closer than this many spacings that approach each other collide. Default 0.5.
    pub distance: f64,
    /// Coefficient of restitution of a collision. Default 0.2.
    pub restitution: f64,
}

impl Default for CollisionSection {
    fn default() -> Self {
        Self {
            distance: 0.5,
            restitution: 0.2,
        }
    }
}

/// A rectangle of fluid, `x = [x0, x1]`, `y = [y0, y1]`, with an initial velocity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidBlock {
    pub x: [f64; 2],
    pub y: [f64; 2],
    /// Initial velocity of the block's particles. Default `[0, 0]`.
    #[serde(default)]
    pub velocity: [f64; 2],
    /// Only the lattice points of the box whose centre lies under the membrane's initial
    /// shape, y < eta0(x), are fluid (a coupled scene only): a drop's shape is filled without
    /// describing it as rectangles. The centre rule (rather than the whole cell under eta0)
    /// makes the fluid's area match the membrane's volume to within half a cell per column
    /// instead of falling short by half a cell per column. Default false.
    #[serde(default)]
    pub under_membrane: bool,
}

/// One wall: exactly one of `box` and `polyline`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallSpec {
    /// `[x0, x1, y0, y1]`: floor at y0 from x0 to x1, side walls at x0 and x1 up to y1.
    #[serde(rename = "box", default, skip_serializing_if = "Option::is_none")]
    pub tank: Option<[f64; 4]>,
    /// Points of an open polyline; the solid lies to the right of the walking direction.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub polyline: Option<Vec<[f64; 2]>>,
}

impl Default for FluidSection {
    fn default() -> Self {
        Self {
            solver: FluidSolverKind::None,
            command: Vec::new(),
            spacing: 0.01,
            rho: 1000.0,
            mu: 1e-3,
            gravity: [0.0, -9.81],
            r_e: 2.1,
            r_e_laplacian: 4.0,
            r_e_density: DENSITY_RADIUS,
            beta: 0.97,
            tolerance: 1e-9,
            max_iterations: 2000,
            preconditioner: Preconditioner::default(),
            courant: 0.2,
            adaptive_dt: false,
            periodic_x: None,
            compressibility: 0.45e-9,
            free_surface: None,
            relaxation: 0.2,
            density_weight: 0.01,
            collision: CollisionSection::default(),
            blocks: Vec::new(),
            walls: Vec::new(),
            valves: Vec::new(),
            flux_section: None,
            marked_x: None,
            membrane_rise: None,
        }
    }
}

impl WallSpec {
    /// The wall as a polyline with the solid on its right (a box walks down its left wall,
    /// along the floor and up its right wall).
    pub fn points(&self) -> Vec<[f64; 2]> {
        match (&self.tank, &self.polyline) {
            (Some([x0, x1, y0, y1]), _) => vec![[*x0, *y1], [*x0, *y0], [*x1, *y0], [*x1, *y1]],
            (None, Some(p)) => p.clone(),
            (None, None) => Vec::new(),
        }
    }
}

impl FluidSection {
    /// Whether a fluid takes part.
    pub fn enabled(&self) -> bool {
        self.solver != FluidSolverKind::None
    }

    /// Whether an outside program (`fluid.command`) is the fluid.
    pub fn outside(&self) -> bool {
        self.enabled() && !self.command.is_empty()
    }

    /// Total boundary layers (one wall layer, the rest dummies) for the radii.
    pub fn boundary_layers(&self) -> usize {
        let need = |r: f64| (r - 1e-9).ceil().max(1.0) as usize;
        need(self.r_e)
            .max(need(self.r_e_density))
            .max(need(self.r_e_laplacian - 1.0))
    }

    /// Check the values the types cannot. Where the particles start and the fixed step's
    /// limits are the fluid solver's to check (`fluid_node::check_scene`).
    pub fn validate(&self, file: &str) -> Result<(), SceneError> {
        let check = Check::new(file);
        if !self.enabled() {
            return Ok(());
        }
        self.solver.check_runnable(&self.command, "fluid", &check)?;
        check.positive("fluid.rho", self.rho)?;
        check.non_negative("fluid.mu", self.mu)?;
        if !self.gravity.iter().all(|g| g.is_finite()) {
            return check.fail("fluid.gravity", format!("must be finite, got {:?}", self.gravity));
        }
        if self.outside() {
            return Ok(());
        }
        let l0 = self.spacing;
        check.positive("fluid.spacing", l0)?;
        for (key, r) in [
            ("fluid.r_e", self.r_e),
            ("fluid.r_e_laplacian", self.r_e_laplacian),
            ("fluid.r_e_density", self.r_e_density),
        ] {
            if !(r.is_finite() && r > 1.0) {
                return check.fail(
                    key,
                    format!("is in spacings and must be more than one spacing (a particle needs neighbours), got {r}; 2.1 to 4 is usual"),
                );
            }
            if r > 10.0 {
                return check.fail(
                    key,
                    format!("is in spacings; {r} is more than 10 spacings (2.1 to 4 is usual)"),
                );
            }
        }
        if !(self.beta > 0.0 && self.beta < 1.0) {
            return check.fail(
                "fluid.beta",
                format!("must lie strictly between 0 and 1, got {}", self.beta),
            );
        }
        if !(self.tolerance > 0.0 && self.tolerance < 1.0) {
            return check.fail(
                "fluid.tolerance",
                format!("must lie strictly between 0 and 1, got {}", self.tolerance),
            );
        }
        if self.max_iterations == 0 {
            return check.fail("fluid.max_iterations", "must be at least 1".into());
        }
        if !(self.courant > 0.0 && self.courant <= 1.0) {
            return check.fail("fluid.courant", format!("must lie in (0, 1], got {}", self.courant));
        }
        check.non_negative("fluid.compressibility", self.compressibility)?;
        if let Some(r) = self.membrane_rise {
            if !(r.is_finite() && (0.0..=1000.0).contains(&r)) {
                return check.fail(
                    "fluid.membrane_rise",
                    format!("is in spacings and must lie in [0, 1000], got {r}"),
                );
            }
        }
        if !(self.relaxation > 0.0 && self.relaxation <= 1.0) {
            return check.fail(
                "fluid.relaxation",
                format!("must lie in (0, 1], got {}", self.relaxation),
            );
        }
        if !(self.density_weight >= 0.0 && self.density_weight <= 1.0) {
            return check.fail(
                "fluid.density_weight",
                format!("must lie in [0, 1], got {}", self.density_weight),
            );
        }
        let c = &self.collision;
        if !(c.distance > 0.0 && c.distance < 1.0) {
            return check.fail(
                "fluid.collision.distance",
                format!("is in spacings and must lie in (0, 1), got {}", c.distance),
            );
        }
        if !(0.0..=1.0).contains(&c.restitution) {
            return check.fail(
                "fluid.collision.restitution",
                format!("must lie in [0, 1], got {}", c.restitution),
            );
        }
        if let Some([x0, x1]) = self.periodic_x {
            if !(x0.is_finite() && x1.is_finite() && x1 > x0) {
                return check.fail(
                    "fluid.periodic_x",
                    format!("must be [x0, x1] with x0 < x1, got [{x0}, {x1}]"),
                );
            }
            let cells = (x1 - x0) / l0;
            if (cells - cells.round()).abs() > 1e-6 * cells.max(1.0) {
                return check.fail(
                    "fluid.periodic_x",
                    format!(
                        "the period {} must be a whole number of spacings ({l0}); it is {cells:.4} spacings",
                        x1 - x0
                    ),
                );
            }
        }

        // Blocks.
        if self.blocks.is_empty() {
            return check.fail(
                "fluid.blocks",
                "a fluid needs at least one block (`[[fluid.blocks]]` with x = [x0, x1], y = [y0, y1])".into(),
            );
        }
        let mut estimate = 0.0f64;
        for (i, b) in self.blocks.iter().enumerate() {
            let key = format!("fluid.blocks[{i}]");
            let finite = b.x.iter().chain(&b.y).chain(&b.velocity).all(|v| v.is_finite());
            if !finite || b.x[1] <= b.x[0] || b.y[1] <= b.y[0] {
                return check.fail(
                    &key,
                    format!(
                        "must have x = [x0, x1], y = [y0, y1] with x0 < x1, y0 < y1, got x = {:?}, y = {:?}",
                        b.x, b.y
                    ),
                );
            }
            let (w, h) = (b.x[1] - b.x[0], b.y[1] - b.y[0]);
            if l0 > w.min(h) * (1.0 + 1e-9) {
                return check.fail(
                    "fluid.spacing",
                    format!("{l0} is larger than {key}, which is {w} x {h}: a block must be at least one spacing wide and high"),
                );
            }
            estimate += (w / l0 + 1.0) * (h / l0 + 1.0);
            for (k, o) in self.blocks.iter().enumerate().take(i) {
                let ox = b.x[1].min(o.x[1]) - b.x[0].max(o.x[0]);
                let oy = b.y[1].min(o.y[1]) - b.y[0].max(o.y[0]);
                if ox > 1e-9 * l0 && oy > 1e-9 * l0 {
                    return check.fail(
                        &key,
                        format!("overlaps fluid.blocks[{k}] (by {ox:.4} x {oy:.4}); fluid blocks must not overlap"),
                    );
                }
            }
        }

        // Walls.
        for (i, w) in self.walls.iter().enumerate() {
            let key = format!("fluid.walls[{i}]");
            match (&w.tank, &w.polyline) {
                (Some(_), Some(_)) | (None, None) => {
                    return check.fail(
                        &key,
                        "needs exactly one of `box = [x0, x1, y0, y1]` and `polyline = [[x, y], ...]`".into(),
                    );
                }
                (Some(t), None) => {
                    if !t.iter().all(|v| v.is_finite()) || t[1] <= t[0] || t[3] <= t[2] {
                        return check.fail(
                            &format!("{key}.box"),
                            format!("must be [x0, x1, y0, y1] with x0 < x1 and y0 < y1, got {t:?}"),
                        );
                    }
                    estimate += (2.0 * (t[3] - t[2]) + (t[1] - t[0])) / l0 * self.boundary_layers() as f64 + 4.0;
                }
                (None, Some(p)) => {
                    if p.len() < 2 {
                        return check.fail(
                            &format!("{key}.polyline"),
                            format!("needs at least two points, got {}", p.len()),
                        );
                    }
                    if !p.iter().flatten().all(|v| v.is_finite()) {
                        return check.fail(&format!("{key}.polyline"), "has a coordinate that is not finite".into());
                    }
                    for (s, seg) in p.windows(2).enumerate() {
                        let len = (seg[1][0] - seg[0][0]).hypot(seg[1][1] - seg[0][1]);
                        if len < 1e-9 * l0 {
                            return check.fail(&format!("{key}.polyline"), format!("points {s} and {} coincide", s + 1));
                        }
                        estimate += (len / l0 + 2.0) * (self.boundary_layers() as f64 + 2.0);
                    }
                }
            }
        }
        if estimate > MAX_PARTICLES as f64 {
            return check.fail(
                "fluid.spacing",
                format!("the scene would need about {estimate:.0} particles, more than this build allows ({MAX_PARTICLES}); use a larger spacing"),
            );
        }

        // A section or marked column outside the fluid's reach would log zeros all run long.
        let walls: Vec<Vec<[f64; 2]>> = self.walls.iter().map(|w| w.points()).collect();
        let (reach_lo, reach_hi) = match self.periodic_x {
            Some([x0, x1]) => (x0, x1),
            None => self
                .blocks
                .iter()
                .flat_map(|b| b.x)
                .chain(walls.iter().flatten().map(|p| p[0]))
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x))),
        };
        for (key, x) in [
            ("fluid.flux_section", self.flux_section),
            ("fluid.marked_x", self.marked_x),
        ] {
            if let Some(x) = x {
                if !(x.is_finite() && x >= reach_lo && x <= reach_hi) {
                    return check.fail(
                        key,
                        format!("must lie where the fluid can be, x in [{reach_lo}, {reach_hi}] (the blocks, walls or periodic range), got {x}"),
                    );
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;

    const TANK: &str = r#"
[time]
dt = 1e-4
t_end = 0.1
[membrane]
solver = "none"
[fluid]
solver = "mps"
spacing = 0.01
[[fluid.blocks]]
x = [0.0, 0.2]
y = [0.0, 0.1]
[[fluid.walls]]
box = [0.0, 0.4, 0.0, 0.3]
"#;

    fn load(text: &str) -> Result<Scene, SceneError> {
        Scene::load("s.toml", text, &[])
    }

    #[test]
    fn tank_scene_loads_and_round_trips() {
        let s = load(TANK).unwrap();
        assert_eq!(s.fluid.blocks.len(), 1);
        assert_eq!(s.fluid.walls[0].tank, Some([0.0, 0.4, 0.0, 0.3]));
        assert_eq!(s.fluid.boundary_layers(), 4, "the number density reaches 3.1 spacings");
        let mut short = s.fluid.clone();
        short.r_e_density = short.r_e;
        assert_eq!(short.boundary_layers(), 3);
        let again = Scene::load("again.toml", &s.to_toml(), &[]).unwrap();
        assert_eq!(again, s);
    }

    #[test]
    fn unknown_solver_is_rejected() {
        let e = load(&TANK.replace("\"mps\"", "\"sph\"")).unwrap_err();
        assert_eq!(e.key, "fluid.solver", "{e}");
    }

    #[test]
    fn flux_section_and_marked_column_must_lie_in_the_fluids_reach() {
        let with = |line: &str| TANK.replace("spacing = 0.01\n", &format!("spacing = 0.01\n{line}\n"));
        let e = load(&with("flux_section = 0.5")).unwrap_err();
        assert_eq!(e.key, "fluid.flux_section", "{e}");
        let e = load(&with("marked_x = -0.1")).unwrap_err();
        assert_eq!(e.key, "fluid.marked_x", "{e}");
        assert!(load(&with("flux_section = 0.3")).is_ok());
    }
}
