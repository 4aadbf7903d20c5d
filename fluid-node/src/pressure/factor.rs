//! The preconditioners: IC(0) of the sparsified matrix, or symmetric Gauss-Seidel, as a
//! lower-triangular factor swept in two parallel parts and a separator.

use super::csr::{check_dims, max2, max_off, Csr, ROW_CHUNK};
use rayon::prelude::*;
pub use schemas::fluid_scene::Preconditioner;

/// The lower-triangular factor L of a preconditioner M = L L^T, on (part of) the
/// lower-triangle pattern of A: IC(0) (A ~ L L^T) or symmetric Gauss-Seidel (see
/// [`Preconditioner`]).
#[derive(Debug, Clone, Default)]
pub struct Factor {
    pub(super) n: usize,
    pub(super) row_start: Vec<usize>,
    /// Columns < i, sorted, then the diagonal last.
    pub(super) col: Vec<u32>,
    pub(super) val: Vec<f64>,
    /// Pivots that had to be replaced (not positive): 0 for M-matrices.
    pub modified_pivots: usize,
    /// [n0, n1]: rows 0..n0 and n0..n0+n1 are two parts with no coupling between them (the
    /// rest, the separator, couples to both): the parts are factorised and solved in parallel.
    pub(super) split: [usize; 2],
}

/// The entries of L from global index `base` on: `val[e - base]`.
struct Part<'a> {
    row_start: &'a [usize],
    col: &'a [u32],
    diag_a: &'a [f64],
}

impl Part<'_> {
    /// The numeric IC(0) of rows `rows`, whose rows and referenced rows have their entries in
    /// `val` (global entry e at val[e - base]); returns the modified pivots.
    fn factor(&self, rows: std::ops::Range<usize>, val: &mut [f64], base: usize) -> usize {
        const NONE: u32 = u32::MAX;
        let (row_start, col) = (self.row_start, self.col);
        let mut at = vec![NONE; row_start.len()];
        let mut modified = 0;
        for i in rows {
            let (lo, hi) = (row_start[i], row_start[i + 1] - 1); // hi: diagonal slot
            for e in lo..hi {
                at[col[e] as usize] = (e - base) as u32;
            }
            for e in lo..hi {
                let k = col[e] as usize;
                // L_ik = (A_ik - sum_{m<k} L_im L_km) / L_kk over row k's columns m < k.
                let (klo, khi) = (row_start[k], row_start[k + 1] - 1);
                let mut s = 0.0;
                for q in klo..khi {
                    // SAFETY: q < khi <= col.len(); columns are below n < at.len(); scatter
                    // entries and q - base are positions in val (row k is in this part).
                    unsafe {
                        let p = *at.get_unchecked(*col.get_unchecked(q) as usize);
                        if p != NONE {
                            s += *val.get_unchecked(p as usize) * *val.get_unchecked(q - base);
                        }
                    }
                }
                val[e - base] = (val[e - base] - s) / val[khi - base];
            }
            for e in lo..hi {
                at[col[e] as usize] = NONE;
            }
            let s: f64 = val[lo - base..hi - base].iter().map(|v| v * v).sum();
            let d = val[hi - base] - s;
            val[hi - base] = if d > 1e-12 * self.diag_a[i].abs() && d.is_finite() {
                d.sqrt()
            } else {
                modified += 1;
                self.diag_a[i].abs().max(f64::MIN_POSITIVE).sqrt()
            };
        }
        modified
    }
}

/// The lower triangle of A without the off-diagonal entries weaker than theta max(m_i, m_j)
/// (see [`Factor::sparsified`]), each row's columns < i in order and then its diagonal, which
/// takes the dropped entries (row sums kept): (row_start, col, val, diagonal).
fn lower(a: &Csr, theta: f64, max_off: &[f64]) -> (Vec<usize>, Vec<u32>, Vec<f64>, Vec<f64>) {
    let n = a.n;
    // By fixed chunks of rows in parallel, then joined in order.
    /// A chunk's row lengths, columns, values and diagonals.
    type Rows = (Vec<u32>, Vec<u32>, Vec<f64>, Vec<f64>);
    let parts: Vec<Rows> = (0..n.div_ceil(ROW_CHUNK))
        .into_par_iter()
        .map(|c| {
            let rows = c * ROW_CHUNK..((c + 1) * ROW_CHUNK).min(n);
            let nnz = a.row_start[rows.end] - a.row_start[rows.start];
            let (mut len, mut col, mut val, mut diag) = (
                Vec::with_capacity(rows.len()),
                Vec::with_capacity(nnz / 2 + rows.len()),
                Vec::with_capacity(nnz / 2 + rows.len()),
                Vec::with_capacity(rows.len()),
            );
            for i in rows {
                let (mut d, mut dropped, start) = (0.0, 0.0, col.len());
                for e in a.row_start[i]..a.row_start[i + 1] {
                    let j = a.col[e] as usize;
                    if j != i && theta > 0.0 && a.val[e].abs() < theta * max2(max_off[i], max_off[j]) {
                        dropped += a.val[e];
                        continue;
                    }
                    if j < i {
                        col.push(j as u32);
                        val.push(a.val[e]);
                    } else if j == i {
                        d = a.val[e];
                    }
                }
                d += dropped;
                diag.push(d);
                col.push(i as u32);
                val.push(d);
                len.push((col.len() - start) as u32);
            }
            (len, col, val, diag)
        })
        .collect();
    let nnz = parts.iter().map(|p| p.1.len()).sum();
    let mut row_start = Vec::with_capacity(n + 1);
    let (mut col, mut val, mut diag) = (Vec::with_capacity(nnz), Vec::with_capacity(nnz), Vec::with_capacity(n));
    row_start.push(0);
    for (len, c, v, d) in parts {
        for l in len {
            row_start.push(row_start[row_start.len() - 1] + l as usize);
        }
        col.extend_from_slice(&c);
        val.extend_from_slice(&v);
        diag.extend_from_slice(&d);
    }
    (row_start, col, val, diag)
}

/// `split` if it holds for the lower pattern (no entry of rows n0..n0+n1 in columns below
/// n0), else none.
fn checked_split(row_start: &[usize], col: &[u32], split: [usize; 2]) -> [usize; 2] {
    let n = row_start.len() - 1;
    let holds = split[0] + split[1] <= n
        && (split[0]..split[0] + split[1]).all(|i| {
            col[row_start[i]..row_start[i + 1]]
                .iter()
                .all(|&c| c as usize >= split[0])
        });
    if holds {
        split
    } else {
        [0, 0]
    }
}

impl Factor {
    /// IC(0) of A.
    pub fn new(a: &Csr) -> Factor {
        Factor::sparsified(a, 0.0, [0, 0])
    }

    /// The factor `kind` of A (`max_off`: see [`Factor::sparsified_with`]; only IC(0) reads it).
    pub fn of(a: &Csr, kind: Preconditioner, split: [usize; 2], max_off: &[f64]) -> Factor {
        match kind {
            Preconditioner::GaussSeidel => Factor::gauss_seidel(a, split),
            Preconditioner::Ic0 => Factor::sparsified_with(a, IC_DROP, split, max_off),
        }
    }

    /// Symmetric Gauss-Seidel, M = (D + A_L) D^-1 (D + A_L)^T with D the diagonal and A_L the
    /// strict lower triangle of A: L = (D + A_L) D^-1/2, a scaling of A's own entries, so the
    /// set-up costs one pass over the lower triangle where IC(0) costs a factorisation; the
    /// iteration counts of both are compared in docs/fluid.md. Positive definite for any SPD A.
    pub fn gauss_seidel(a: &Csr, split: [usize; 2]) -> Factor {
        let (row_start, col, mut val, diag_a) = lower(a, 0.0, &[]);
        // A's diagonal is positive where A is definite; a pivot that is not is replaced, as in
        // IC(0).
        let mut modified = 0;
        let root: Vec<f64> = diag_a
            .iter()
            .map(|&d| {
                if d > 0.0 && d.is_finite() {
                    d.sqrt()
                } else {
                    modified += 1;
                    d.abs().max(f64::MIN_POSITIVE).sqrt()
                }
            })
            .collect();
        let inverse: Vec<f64> = root.iter().map(|r| 1.0 / r).collect();
        for i in 0..a.n {
            let hi = row_start[i + 1] - 1;
            for e in row_start[i]..hi {
                val[e] *= inverse[col[e] as usize];
            }
            val[hi] = root[i];
        }
        let split = checked_split(&row_start, &col, split);
        Factor {
            n: a.n,
            row_start,
            col,
            val,
            modified_pivots: modified,
            split,
        }
    }

    /// IC(0) of a sparsified A: an off-diagonal a_ij is kept if |a_ij| >= theta max(m_i, m_j),
    /// m_i the largest off-diagonal magnitude of row i (a symmetric rule), and the dropped ones
    /// are added to the diagonal, so that every row sum is kept (Gustafsson's compensation: the
    /// sparsified matrix is still a diagonally dominant M-matrix where A is). theta = 0 is
    /// plain IC(0) of A.
    ///
    /// `split` = [n0, n1]: rows 0..n0 and n0..n0+n1 have no entries coupling them (see
    /// the struct); [0, 0] for none.
    pub fn sparsified(a: &Csr, theta: f64, split: [usize; 2]) -> Factor {
        let max_off = if theta > 0.0 { max_off(a) } else { Vec::new() };
        Factor::sparsified_with(a, theta, split, &max_off)
    }

    /// [`Factor::sparsified`] with the rows' largest off-diagonal magnitudes given ([`max_off`];
    /// may be empty if theta = 0).
    pub fn sparsified_with(a: &Csr, theta: f64, split: [usize; 2], max_off: &[f64]) -> Factor {
        let n = a.n;
        let (row_start, col, mut val, diag_a) = lower(a, theta, max_off);
        let split = checked_split(&row_start, &col, split);
        let part = Part {
            row_start: &row_start,
            col: &col,
            diag_a: &diag_a,
        };
        let (e0, e1) = (row_start[split[0]], row_start[split[0] + split[1]]);
        let (both, _) = val.split_at_mut(e1);
        let (v0, v1) = both.split_at_mut(e0);
        let (m0, m1) = rayon::join(
            || part.factor(0..split[0], v0, 0),
            || part.factor(split[0]..split[0] + split[1], v1, e0),
        );
        let modified = m0 + m1 + part.factor(split[0] + split[1]..n, &mut val, 0);
        Factor {
            n,
            row_start,
            col,
            val,
            modified_pivots: modified,
            split,
        }
    }

    // `sweeps_in_bounds`: the sweeps below read z[c - zoff] unchecked for the columns c of
    // rows `rows`. Their callers pass (0..n0, z[..n0], 0), (n0..n0 + n1, z[n0..n0 + n1], n0) or
    // (any rows, all of z, 0). A row's columns are at most its own index (a lower factor) and
    // at least 0, so the first and last cases are in bounds with z of the dimension
    // (`Factor::apply` and `Lanes::new` check it); rows of the second part have no column
    // below n0 (`checked_split` keeps a split only if that holds, else none).

    /// L y = r over rows `rows`, z holding rows zoff.. (every row they reference).
    pub(super) fn forward(&self, rows: std::ops::Range<usize>, r: &[f64], z: &mut [f64], zoff: usize) {
        for i in rows {
            let (lo, hi) = (self.row_start[i], self.row_start[i + 1] - 1);
            let mut s = r[i];
            for (&c, &v) in self.col[lo..hi].iter().zip(&self.val[lo..hi]) {
                debug_assert!(c as usize >= zoff && (c as usize) - zoff < z.len());
                // SAFETY: see `Factor::sweeps_in_bounds`.
                s -= v * unsafe { *z.get_unchecked(c as usize - zoff) };
            }
            z[i - zoff] = s / self.val[hi];
        }
    }

    /// L^T z = y over rows `rows` (descending), column-oriented, z holding rows zoff..
    pub(super) fn backward(&self, rows: std::ops::Range<usize>, z: &mut [f64], zoff: usize) {
        for i in rows.rev() {
            let (lo, hi) = (self.row_start[i], self.row_start[i + 1] - 1);
            let zi = z[i - zoff] / self.val[hi];
            z[i - zoff] = zi;
            for (&c, &v) in self.col[lo..hi].iter().zip(&self.val[lo..hi]) {
                debug_assert!(c as usize >= zoff && (c as usize) - zoff < z.len());
                // SAFETY: see `Factor::sweeps_in_bounds`.
                unsafe { *z.get_unchecked_mut(c as usize - zoff) -= v * zi };
            }
        }
    }

    /// `backward`, returning sum r_i z_i over the rows (in descending order).
    pub(super) fn backward_dot(&self, rows: std::ops::Range<usize>, z: &mut [f64], zoff: usize, r: &[f64]) -> f64 {
        let mut dot = 0.0;
        for i in rows.rev() {
            let (lo, hi) = (self.row_start[i], self.row_start[i + 1] - 1);
            let zi = z[i - zoff] / self.val[hi];
            z[i - zoff] = zi;
            dot += r[i] * zi;
            for (&c, &v) in self.col[lo..hi].iter().zip(&self.val[lo..hi]) {
                debug_assert!(c as usize >= zoff && (c as usize) - zoff < z.len());
                // SAFETY: see `Factor::sweeps_in_bounds`.
                unsafe { *z.get_unchecked_mut(c as usize - zoff) -= v * zi };
            }
        }
        dot
    }

    /// z = (L L^T)^-1 r. The two parts of a split go in parallel (the same arithmetic either
    /// way: the result does not depend on the thread count).
    pub fn apply(&self, r: &[f64], z: &mut [f64]) {
        check_dims("Factor::apply", ("r", r.len()), ("z", z.len()), "factor", self.n);
        let [n0, n1] = self.split;
        let s0 = n0 + n1;
        {
            let (both, _) = z.split_at_mut(s0);
            let (z0, z1) = both.split_at_mut(n0);
            rayon::join(|| self.forward(0..n0, r, z0, 0), || self.forward(n0..s0, r, z1, n0));
        }
        self.forward(s0..self.n, r, z, 0);
        self.backward(s0..self.n, z, 0);
        let (both, _) = z.split_at_mut(s0);
        let (z0, z1) = both.split_at_mut(n0);
        rayon::join(|| self.backward(0..n0, z0, 0), || self.backward(n0..s0, z1, n0));
    }
}

/// The preconditioner is IC(0) of A without its couplings weaker than this fraction of the
/// rows' strongest (compensated on the diagonal, see [`Factor::sparsified`]): the factorisation
/// and the triangular solves get much cheaper for somewhat more iterations, less wall time in
/// all (measured in docs/fluid.md, the pressure solver). The tolerance is unchanged.
pub const IC_DROP: f64 = 0.1;
