//! The initial particles of a scene: fluid blocks on the lattice, then wall and dummy layers
//! along the walls (boxes and polylines), wrapped into a periodic x.

pub mod lattice;
pub mod walls;

use crate::cells::Domain;
use crate::particles::{Kind, Particles};
use lattice::{block_points, lattice_origin};
use schemas::fluid_scene::FluidSection;
use walls::locate_on_polyline;
use std::collections::{BTreeMap, BTreeSet};

/// A boundary lattice point: kind, wall normal (into the fluid), depth behind the wall.
type Solid = (Kind, [f64; 2], f64);

/// The particles of a scene and its domain.
#[derive(Debug, Clone)]
pub struct Geometry {
    pub particles: Particles,
    pub domain: Domain,
    pub fluid: usize,
    pub walls: usize,
    pub dummies: usize,
}

/// An `under_membrane` block's lattice points: of those whose centre lies under y = eta0(x),
/// the deepest, as many as the block's area under eta0 holds particles (rounded). Counting
/// every centre under a curved eta0 overfills it by about a row's worth at a drop's edges
/// (docs/fluid.md, filling the drop), and the membrane, which keeps its own volume, would then
/// squeeze a liquid that cannot be squeezed.
fn under_membrane(
    section: &FluidSection,
    b: &schemas::fluid_scene::FluidBlock,
    eta: &dyn Fn(f64) -> f64,
) -> Vec<[f64; 2]> {
    let l0 = section.spacing;
    // The block's area under eta0 by the midpoint rule on sixteen samples per spacing.
    let samples = (16.0 * (b.x[1] - b.x[0]) / l0).ceil().max(1.0) as usize;
    let dx = (b.x[1] - b.x[0]) / samples as f64;
    let area: f64 = (0..samples)
        .map(|k| (eta(b.x[0] + (k as f64 + 0.5) * dx).clamp(b.y[0], b.y[1]) - b.y[0]) * dx)
        .sum();
    let mut under: Vec<([f64; 2], f64)> = block_points(section, b)
        .into_iter()
        .map(|p| (p, eta(p[0]) - p[1]))
        .filter(|&(_, depth)| depth > 0.0)
        .collect();
    // Deepest first; among equally deep points (a flat top) the outermost go first, since the
    // overfill is at the edges; then lattice order, so the choice is deterministic.
    let xc = under.iter().map(|(p, _)| p[0]).sum::<f64>() / under.len().max(1) as f64;
    under.sort_by(|a, b| {
        b.1.total_cmp(&a.1)
            .then((a.0[0] - xc).abs().total_cmp(&(b.0[0] - xc).abs()))
            .then(a.0[1].total_cmp(&b.0[1]))
            .then(a.0[0].total_cmp(&b.0[0]))
    });
    under.truncate((area / (l0 * l0)).round() as usize);
    let mut points: Vec<[f64; 2]> = under.into_iter().map(|(p, _)| p).collect();
    points.sort_by(|a, b| a[1].total_cmp(&b[1]).then(a[0].total_cmp(&b[0])));
    points
}

/// Build the particles of a (validated) section: fluid first (block by block, row by row),
/// then the boundary particles in lattice order. `ceiling` is the membrane's initial shape
/// y = eta0(x), which bounds the blocks marked `under_membrane` (a point is fluid if its
/// centre lies under it); such blocks hold nothing without one.
pub fn build(section: &FluidSection, ceiling: Option<&dyn Fn(f64) -> f64>) -> Geometry {
    let l0 = section.spacing;
    let o = lattice_origin(section);
    let domain = Domain {
        periodic_x: section.periodic_x,
    };
    let period_cells = section.periodic_x.map(|[x0, x1]| ((x1 - x0) / l0).round() as i64);
    let index = |p: [f64; 2]| -> (i64, i64) {
        let i = ((p[0] - o[0]) / l0 - 0.5).round() as i64;
        let j = ((p[1] - o[1]) / l0 - 0.5).round() as i64;
        (period_cells.map_or(i, |m| i.rem_euclid(m)), j)
    };
    let at = |(i, j): (i64, i64)| [o[0] + (i as f64 + 0.5) * l0, o[1] + (j as f64 + 0.5) * l0];

    let mut particles = Particles::default();
    let mut fluid_cells = BTreeSet::new();
    for b in &section.blocks {
        let points = match (b.under_membrane, ceiling) {
            (false, _) => block_points(section, b),
            (true, None) => Vec::new(),
            (true, Some(eta)) => under_membrane(section, b, eta),
        };
        for p in points {
            let c = index(p);
            if fluid_cells.insert(c) {
                particles.push(Kind::Fluid, at(c), b.velocity);
            }
        }
    }
    let fluid = particles.len();

    // Boundary: lattice points within `layers` spacings on the solid side of a wall (not
    // beyond its open ends); the first spacing is the wall layer, the rest dummies.
    let layers = section.boundary_layers() as f64;
    let thick = layers * l0 * (1.0 - 1e-9);
    let wall_band = l0 * (1.0 - 1e-9);
    let mut solid: BTreeMap<(i64, i64), Solid> = BTreeMap::new();
    for w in &section.walls {
        let pts = w.points();
        for seg in pts.windows(2) {
            let (lo_x, hi_x) = (seg[0][0].min(seg[1][0]) - thick, seg[0][0].max(seg[1][0]) + thick);
            let (lo_y, hi_y) = (seg[0][1].min(seg[1][1]) - thick, seg[0][1].max(seg[1][1]) + thick);
            let i0 = ((lo_x - o[0]) / l0 - 0.5).floor() as i64;
            let i1 = ((hi_x - o[0]) / l0 - 0.5).ceil() as i64;
            let j0 = ((lo_y - o[1]) / l0 - 0.5).floor() as i64;
            let j1 = ((hi_y - o[1]) / l0 - 0.5).ceil() as i64;
            for j in j0..=j1 {
                for i in i0..=i1 {
                    let p = at((i, j));
                    let Some(d) = locate_on_polyline(&pts, p) else { continue };
                    if !d.solid || d.beyond_end || d.distance >= thick {
                        continue;
                    }
                    let c = index(p); // a polyline running past the period folds back onto it
                    if fluid_cells.contains(&c) {
                        continue;
                    }
                    let kind = if d.distance < wall_band {
                        Kind::Wall
                    } else {
                        Kind::Dummy
                    };
                    let new = (kind, d.toward, d.distance);
                    // Claimed by several walls: the nearest one decides.
                    solid
                        .entry(c)
                        .and_modify(|old| {
                            if d.distance < old.2 {
                                *old = new
                            }
                        })
                        .or_insert(new);
                }
            }
        }
    }
    let (mut walls, mut dummies) = (0, 0);
    // Emit row by row (j, then i).
    let mut rows: Vec<((i64, i64), Solid)> = solid.into_iter().map(|((i, j), k)| ((j, i), k)).collect();
    rows.sort_by_key(|&(c, _)| c);
    for ((j, i), (kind, normal, depth)) in rows {
        match kind {
            Kind::Wall => walls += 1,
            _ => dummies += 1,
        }
        particles.push_boundary(kind, at((i, j)), [0.0, 0.0], normal, depth);
    }
    Geometry {
        particles,
        domain,
        fluid,
        walls,
        dummies,
    }
}
