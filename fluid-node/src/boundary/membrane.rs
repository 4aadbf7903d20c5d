//! The membrane as the fluid's moving boundary, and the mapping of data between the
//! membrane's nodes and the particles.
//!
//! The membrane y = eta(x) is a boundary of particles standing in columns one spacing wide,
//! centred at x_c = (c + 1/2) l0: per column one membrane particle (pressure solved) half a
//! spacing above the interface and dummies above it, so the interface lies midway between
//! the fluid's top row and the membrane layer, as a fixed wall does between the fluid and its
//! wall layer. The particles follow eta with velocity (0, eta_t) (no slip, physics.md eq. 13).
//! A membrane with fixed ends gets a lid of dummy columns beyond each end, at the rim height,
//! so that the corner where it meets the walls is closed; walls reaching above the rim are
//! cut there (the membrane takes their place).
//!
//! Mapping (*not in the paper*): eta and eta_t at a column are the membrane's piecewise-linear
//! interpolant (exact for linear fields). A load is a field p(x) constant on each column
//! cell; the membrane gets its lumped L2 projection onto the hat functions,
//! f_i = int phi_i p dx / int phi_i dx, which is exact for a constant field and conserves the
//! total force: sum_i f_i int phi_i dx = int p dx.

use crate::particles::{Kind, Particles};

/// The membrane's mesh as the fluid sees it: uniform P1 elements on [0, L].
#[derive(Debug, Clone, PartialEq)]
pub struct InterfaceSpec {
    pub length: f64,
    pub elements: usize,
    pub periodic: bool,
    /// eta at the nodes at t = 0 (M + 1 values for fixed ends, M for periodic).
    pub eta0: Vec<f64>,
    /// eta_t at the nodes at t = 0.
    pub eta_t0: Vec<f64>,
}

impl InterfaceSpec {
    pub fn nodes(&self) -> usize {
        if self.periodic {
            self.elements
        } else {
            self.elements + 1
        }
    }

    fn h(&self) -> f64 {
        self.length / self.elements as f64
    }

    /// The element holding x and the local coordinate in it, in [0, 1].
    fn locate(&self, x: f64) -> (usize, usize, f64) {
        let h = self.h();
        let m = self.elements;
        let x = if self.periodic {
            x.rem_euclid(self.length)
        } else {
            x.clamp(0.0, self.length)
        };
        let e = ((x / h).floor() as usize).min(m - 1);
        let s = ((x - e as f64 * h) / h).clamp(0.0, 1.0);
        let right = if self.periodic { (e + 1) % m } else { e + 1 };
        (e, right, s)
    }

    /// The piecewise-linear interpolant of nodal `v` at x, and its slope.
    pub fn interpolate(&self, v: &[f64], x: f64) -> (f64, f64) {
        let (a, b, s) = self.locate(x);
        (v[a] + s * (v[b] - v[a]), (v[b] - v[a]) / self.h())
    }

    /// Lumped L2 projection of a field constant on cells `[lo, hi)` (which tile [0, L], or a
    /// part of it: the field is then projected on that part) onto the nodes:
    /// `out[i] = int phi_i p / int phi_i`, 0 at a node whose hat meets no cell.
    pub fn project(&self, cells: &[(f64, f64, f64)], out: &mut [f64]) {
        let h = self.h();
        let n = self.nodes();
        let mut num = vec![0.0; n];
        let mut den = vec![0.0; n];
        for &(lo, hi, value) in cells {
            let (lo, hi) = (lo.max(0.0), hi.min(self.length));
            if hi <= lo {
                continue;
            }
            let e0 = ((lo / h).floor() as usize).min(self.elements - 1);
            let e1 = (((hi / h).ceil() as usize).max(e0 + 1)).min(self.elements);
            for e in e0..e1 {
                let (xa, xb) = (e as f64 * h, (e + 1) as f64 * h);
                let (s, t) = (lo.max(xa), hi.min(xb));
                if t <= s {
                    continue;
                }
                // int_s^t of the left hat (xb - x)/h and the right hat (x - xa)/h
                let left = ((xb - s).powi(2) - (xb - t).powi(2)) / (2.0 * h);
                let right = ((t - xa).powi(2) - (s - xa).powi(2)) / (2.0 * h);
                let b = if self.periodic { (e + 1) % self.elements } else { e + 1 };
                num[e] += value * left;
                den[e] += left;
                num[b] += value * right;
                den[b] += right;
            }
        }
        for i in 0..n {
            out[i] = if den[i] > 0.0 { num[i] / den[i] } else { 0.0 };
        }
    }
}

/// A membrane particle's place: (index, position, velocity, normal, depth).
pub type Placed = (usize, [f64; 2], [f64; 2], [f64; 2], f64);

/// The membrane's particles in the fluid.
#[derive(Debug, Clone, PartialEq)]
pub struct MembraneBoundary {
    pub spec: InterfaceSpec,
    l0: f64,
    layers: usize,
    /// Particles per column: `layers`, and above them as many dummies again as the steepest
    /// step between neighbouring columns of eta0 twice over, in spacings (see `build`).
    pub stack: usize,
    /// Column centres x_c over [0, L] (the columns that move).
    pub columns: Vec<f64>,
    /// Index of the first particle of column c; its `stack` particles follow, bottom first.
    pub first: Vec<usize>,
}

impl MembraneBoundary {
    /// Add the membrane's particles (and the lid of a fixed membrane) to `p` at eta0, after
    /// removing the boundary particles that stand where the membrane's do or above them.
    /// `layers`: the boundary thickness in spacings (wall layer and dummies).
    ///
    /// Where eta rises by S between neighbouring columns (a drop's edge, up to a vertical
    /// one), the lower column's stack stands beside the higher column's fluid: a stack of
    /// `layers` would leave that fluid a side open above it, and a thin neighbourhood. So each
    /// column carries ceil(rise) more dummies on top, `rise` in spacings (`fluid.membrane_rise`;
    /// None: twice the steepest step of eta0, for the shape to steepen), which change nothing
    /// where the membrane is flat: they stand beyond the Laplacian radius of the fluid. The
    /// ones beside fluid carry a pressure (see [`MembraneBoundary::side_walls`]).
    pub fn build(
        spec: InterfaceSpec,
        l0: f64,
        layers: usize,
        rise: Option<f64>,
        p: &mut Particles,
    ) -> MembraneBoundary {
        let length = spec.length;
        let count = (length / l0).round() as usize;
        let columns: Vec<f64> = (0..count).map(|c| (c as f64 + 0.5) * l0).collect();
        let lid = if spec.periodic { 0 } else { layers };
        let reach = lid as f64 * l0;
        let line = |x: f64| spec.interpolate(&spec.eta0, x).0;
        // Walls under the membrane's span stay; what stands above the membrane goes.
        let keep: Vec<usize> = (0..p.len())
            .filter(|&i| {
                let [x, y] = p.position[i];
                let inside = if spec.periodic {
                    true
                } else {
                    x > -reach - 1e-9 * l0 && x < length + reach + 1e-9 * l0
                };
                p.kind[i].is_fluid() || !inside || y < line(x)
            })
            .collect();
        if keep.len() != p.len() {
            let mut kept = Particles::default();
            for &i in &keep {
                kept.push_boundary(p.kind[i], p.position[i], p.velocity[i], p.normal[i], p.depth[i]);
                let last = kept.len() - 1;
                kept.pressure[last] = p.pressure[i];
            }
            *p = kept;
        }
        let heights: Vec<f64> = columns.iter().map(|&x| line(x)).collect();
        let steepest = heights.windows(2).map(|w| (w[1] - w[0]).abs()).fold(0.0, f64::max);
        let wrap = match (spec.periodic, heights.first(), heights.last()) {
            (true, Some(a), Some(b)) => (a - b).abs(),
            _ => 0.0,
        };
        let rise = rise.unwrap_or(2.0 * steepest.max(wrap) / l0);
        let stack = layers + (rise - 1e-6).ceil().max(0.0) as usize;
        let mut first = Vec::with_capacity(count);
        for &x in &columns {
            first.push(p.len());
            let (eta, slope) = spec.interpolate(&spec.eta0, x);
            let (eta_t, _) = spec.interpolate(&spec.eta_t0, x);
            for k in 0..stack {
                let (normal, depth) = column_frame(slope, k, l0);
                let kind = if k == 0 { Kind::Membrane } else { Kind::Dummy };
                p.push_boundary(kind, [x, eta + (k as f64 + 0.5) * l0], [0.0, eta_t], normal, depth);
            }
        }
        // The lid: fixed columns beyond the ends, dummies only (no fluid reaches them).
        for c in 0..lid {
            for (x, end) in [
                (-(c as f64 + 0.5) * l0, 0),
                (length + (c as f64 + 0.5) * l0, spec.eta0.len() - 1),
            ] {
                for k in 0..layers {
                    let (normal, depth) = column_frame(0.0, k, l0);
                    p.push_boundary(
                        Kind::Dummy,
                        [x, spec.eta0[end] + (k as f64 + 0.5) * l0],
                        [0.0, 0.0],
                        normal,
                        depth,
                    );
                }
            }
        }
        MembraneBoundary {
            spec,
            l0,
            layers,
            stack,
            columns,
            first,
        }
    }

    /// Where the membrane's particles stand for the boundary (eta, eta_t) at the nodes, with
    /// their velocities, normals and depths: (index, position, velocity, normal, depth).
    pub fn place(&self, eta: &[f64], eta_t: &[f64]) -> Vec<Placed> {
        let mut out = Vec::with_capacity(self.columns.len() * self.stack);
        for (c, &x) in self.columns.iter().enumerate() {
            let (e, slope) = self.spec.interpolate(eta, x);
            let (v, _) = self.spec.interpolate(eta_t, x);
            for k in 0..self.stack {
                let (normal, depth) = column_frame(slope, k, self.l0);
                out.push((
                    self.first[c] + k,
                    [x, e + (k as f64 + 0.5) * self.l0],
                    [0.0, v],
                    normal,
                    depth,
                ));
            }
        }
        out
    }

    /// Mark in `capable` the dummies of the columns that stand beside a higher neighbour's
    /// fluid, as wall particles do (a pressure, so that the fluid is pushed back from the
    /// side as from a wall's first layer, not drawn into a layer of dummies): particle k >= 1
    /// of column c when it stands below a neighbour's interface, (k + 1/2) l0 <
    /// max(eta_{c-1}, eta_{c+1}) - eta_c, the heights read from the
    /// membrane particles in `pos`; a fixed membrane's lid counts at the rim height.
    pub fn side_walls(&self, pos: &[[f64; 2]], capable: &mut [bool]) {
        let n = self.columns.len();
        let height = |c: usize| pos[self.first[c]][1] - 0.5 * self.l0;
        let rim = |end: usize| self.spec.eta0[end];
        for c in 0..n {
            let left = match (c, self.spec.periodic) {
                (0, true) => height(n - 1),
                (0, false) => rim(0),
                _ => height(c - 1),
            };
            let right = match (c + 1 == n, self.spec.periodic) {
                (true, true) => height(0),
                (true, false) => rim(self.spec.eta0.len() - 1),
                _ => height(c + 1),
            };
            let rise = left.max(right) - height(c);
            for k in 1..self.stack {
                if (k as f64 + 0.5) * self.l0 < rise {
                    capable[self.first[c] + k] = true;
                }
            }
        }
    }

    /// The boundary thickness in spacings (a wall's layers).
    pub fn layers(&self) -> usize {
        self.layers
    }

    /// The steepest rise of `eta` between neighbouring columns, in spacings, if it is more than
    /// the columns are built for (stack - 1 spacings: beyond it a higher column's fluid has
    /// nothing beside it above the lower column's top particle), with the two columns' x.
    pub fn too_steep(&self, eta: &[f64]) -> Option<(f64, f64, f64)> {
        let n = self.columns.len();
        let h: Vec<f64> = self.columns.iter().map(|&x| self.spec.interpolate(eta, x).0).collect();
        let pairs = (0..n - 1)
            .map(|c| (c, c + 1))
            .chain(self.spec.periodic.then_some((n - 1, 0)));
        let limit = (self.stack as f64 - 1.0) * self.l0;
        pairs
            .map(|(a, b)| ((h[a] - h[b]).abs(), a, b))
            .filter(|&(r, ..)| r > limit * (1.0 + 1e-9))
            .max_by(|x, y| x.0.total_cmp(&y.0))
            .map(|(r, a, b)| (r / self.l0, self.columns[a], self.columns[b]))
    }

    /// The cells of the columns, for [`InterfaceSpec::project`], with one value per column.
    pub fn cells(&self, values: &[f64]) -> Vec<(f64, f64, f64)> {
        let h = 0.5 * self.l0;
        self.columns
            .iter()
            .zip(values)
            .map(|(&x, &v)| (x - h, x + h, v))
            .collect()
    }
}

/// A column's k-th particle: the unit normal into the fluid (down the column, tilted with the
/// membrane's slope) and its distance behind the interface along that normal.
fn column_frame(slope: f64, k: usize, l0: f64) -> ([f64; 2], f64) {
    let norm = (1.0 + slope * slope).sqrt();
    ([slope / norm, -1.0 / norm], (k as f64 + 0.5) * l0 / norm)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(periodic: bool, elements: usize) -> InterfaceSpec {
        let n = if periodic { elements } else { elements + 1 };
        InterfaceSpec {
            length: 2.0,
            elements,
            periodic,
            eta0: vec![1.0; n],
            eta_t0: vec![0.0; n],
        }
    }

    #[test]
    fn interpolation_is_exact_for_linear_fields() {
        let s = spec(false, 7);
        let h = 2.0 / 7.0;
        let v: Vec<f64> = (0..8).map(|i| 3.0 - 0.5 * i as f64 * h).collect();
        for x in [0.0, 0.13, 1.0, 1.77, 2.0] {
            let (val, slope) = s.interpolate(&v, x);
            assert!((val - (3.0 - 0.5 * x)).abs() < 1e-12 && (slope + 0.5).abs() < 1e-12);
        }
    }

    #[test]
    fn projection_is_exact_for_constants_and_conserves_the_total_force() {
        for periodic in [false, true] {
            // 0.03-wide cells against elements of 2/7: no alignment at all
            let s = spec(periodic, 7);
            let l0 = 2.0 / 64.0;
            let cells: Vec<(f64, f64, f64)> = (0..64).map(|c| (c as f64 * l0, (c + 1) as f64 * l0, 2.5)).collect();
            let mut f = vec![0.0; s.nodes()];
            s.project(&cells, &mut f);
            assert!(f.iter().all(|v| (v - 2.5).abs() < 1e-12), "{f:?}");
            let varied: Vec<(f64, f64, f64)> = cells
                .iter()
                .enumerate()
                .map(|(c, &(a, b, _))| (a, b, (c as f64 * 0.37).sin()))
                .collect();
            s.project(&varied, &mut f);
            let total: f64 = varied.iter().map(|&(a, b, v)| (b - a) * v).sum();
            let h = 2.0 / 7.0;
            let mass = |i: usize| if !periodic && (i == 0 || i == 7) { 0.5 * h } else { h };
            let mapped: f64 = f.iter().enumerate().map(|(i, v)| v * mass(i)).sum();
            assert!(
                (mapped - total).abs() < 1e-12 * total.abs().max(1.0),
                "{mapped} vs {total}"
            );
        }
    }

    #[test]
    fn columns_follow_eta_and_a_fixed_membrane_caps_the_walls() {
        let mut p = Particles::default();
        p.push(Kind::Fluid, [0.5, 0.5], [0.0, 0.0]);
        p.push_boundary(Kind::Wall, [-0.05, 0.95], [0.0, 0.0], [1.0, 0.0], 0.05);
        p.push_boundary(Kind::Wall, [-0.05, 1.05], [0.0, 0.0], [1.0, 0.0], 0.05); // above the rim: cut
        let b = MembraneBoundary::build(spec(false, 4), 0.1, 3, None, &mut p);
        assert_eq!(b.columns.len(), 20);
        assert_eq!(p.count(Kind::Wall), 1);
        assert_eq!(p.count(Kind::Membrane), 20);
        assert_eq!(p.count(Kind::Dummy), 20 * 2 + 2 * 3 * 3);
        let eta: Vec<f64> = (0..5).map(|i| 1.0 + 0.1 * i as f64).collect();
        let placed = b.place(&eta, &[0.2; 5]);
        let (i, pos, vel, normal, depth) = placed[0];
        assert_eq!(p.kind[i], Kind::Membrane);
        assert!((pos[1] - (1.0 + 0.05 * 0.2 + 0.05)).abs() < 1e-12 && vel == [0.0, 0.2]);
        assert!(normal[1] < 0.0 && normal[0] > 0.0 && depth < 0.05);
    }
}
