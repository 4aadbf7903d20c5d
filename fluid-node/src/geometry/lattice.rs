//! The particle lattice, `origin + ((i + 1/2) l0, (j + 1/2) l0)`, on which every particle
//! of a scene starts (see `schemas::fluid_scene` for the rules a scene file follows), and the
//! lattice points of a fluid block.

use schemas::fluid_scene::{FluidBlock, FluidSection};

/// The origin of the particle lattice: the periodic `x0` (if any) in x and, otherwise, the
/// first wall's first corner (a box's `(x0, y0)`, a polyline's first point), or the first
/// block's lower-left corner.
pub fn lattice_origin(section: &FluidSection) -> [f64; 2] {
    let mut o = section
        .walls
        .iter()
        .find_map(|w| match (&w.tank, &w.polyline) {
            (Some([x0, _, y0, _]), _) => Some([*x0, *y0]),
            (None, Some(p)) => p.first().copied(),
            _ => None,
        })
        .or_else(|| section.blocks.first().map(|b| [b.x[0], b.y[0]]))
        .unwrap_or([0.0, 0.0]);
    if let Some([x0, _]) = section.periodic_x {
        o[0] = x0;
    }
    o
}

/// Lattice centres of block `b` (not wrapped), row by row from the bottom.
pub fn block_points(section: &FluidSection, b: &FluidBlock) -> Vec<[f64; 2]> {
    let l0 = section.spacing;
    let o = lattice_origin(section);
    let range = |lo: f64, hi: f64, o: f64| {
        let i0 = ((lo - o) / l0 - 0.5).ceil() as i64;
        let i1 = ((hi - o) / l0 - 0.5).ceil() as i64; // exclusive
        (i0, i1)
    };
    let (i0, i1) = range(b.x[0], b.x[1], o[0]);
    let (j0, j1) = range(b.y[0], b.y[1], o[1]);
    let mut out = Vec::with_capacity(((i1 - i0).max(0) * (j1 - j0).max(0)) as usize);
    for j in j0..j1 {
        for i in i0..i1 {
            out.push([o[0] + (i as f64 + 0.5) * l0, o[1] + (j as f64 + 0.5) * l0]);
        }
    }
    out
}
