//! The pressure Poisson system: a sparse symmetric positive definite matrix in CSR, and its
//! solution by preconditioned conjugate gradients ([`pcg`]): symmetric Gauss-Seidel or IC(0)
//! ([`Preconditioner`], `fluid.preconditioner`), from [`DEFLATE_MIN`] unknowns on with a
//! coarse-level correction over aggregates of particles ([`crate::deflation`]), which keeps the
//! iteration count from growing with the resolution.
//!
//! Deterministic whatever the thread count: matrix-vector products are row-parallel (each row
//! summed in column order), and dot products sum fixed-size chunks, then the chunk sums in
//! order. The CG iterations run as two lanes with fixed shares of the work (see [`Lanes`]):
//! on two or more threads a second OS thread takes lane 1 and the lanes meet at a spin barrier
//! (rayon's wake-ups cost more than the work at these sizes), on one thread the lanes run in
//! turn; the dot products p.Ap, r.r and r.z are fused into the passes that produce them. The
//! IC(0) factor is taken of A without its weakest couplings (see [`IC_DROP`]); with
//! the unknowns numbered by one level of nested dissection (two uncoupled halves, then the
//! separator: see [`pcg`]) the halves are factorised and swept in parallel, the
//! separator after them; the arithmetic is the same on any number of threads.

use crate::deflation::{Deflation, STRENGTH};
use rayon::prelude::*;
pub use schemas::fluid_scene::Preconditioner;

/// Entries per chunk of a dot product (fixed: the rounding must not depend on threads).
const DOT_CHUNK: usize = 1024;
/// Rows per parallel task in a matrix-vector product.
const ROW_CHUNK: usize = 256;

/// A square sparse matrix in compressed sparse rows, both triangles stored: row i's entries
/// are `row_start[i]..row_start[i + 1]`, their columns strictly increasing and below `n`.
/// The fields are private, so that every `Csr` has passed the checks of [`Csr::from_parts`]:
/// the products and factors read `x[col]` unchecked, which is sound because of them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Csr {
    n: usize,
    row_start: Vec<usize>,
    col: Vec<u32>,
    val: Vec<f64>,
}

/// What makes a would-be [`Csr`] malformed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CsrError {
    #[error("row_start has {got} entries for {n} rows (expected n + 1, starting at 0)")]
    RowStarts { got: usize, n: usize },
    #[error("row {row} ends at entry {end}, before it starts ({start})")]
    RowOrder { row: usize, start: usize, end: usize },
    #[error("the rows end at entry {end}, and there are {cols} columns and {vals} values")]
    Lengths { end: usize, cols: usize, vals: usize },
    #[error("row {row}: column {col} is not below the dimension {n}")]
    Column { row: usize, col: u32, n: usize },
    #[error("row {row}: column {col} follows column {prev} (columns must increase)")]
    Unsorted { row: usize, col: u32, prev: u32 },
}

impl Csr {
    /// The matrix of `n` rows with these arrays, checked: `row_start` has n + 1 entries from 0,
    /// non-decreasing, ending at the number of columns and values, and each row's columns
    /// increase strictly and stay below n.
    pub fn from_parts(n: usize, row_start: Vec<usize>, col: Vec<u32>, val: Vec<f64>) -> Result<Csr, CsrError> {
        if row_start.len() != n + 1 || row_start[0] != 0 {
            return Err(CsrError::RowStarts {
                got: row_start.len(),
                n,
            });
        }
        let end = row_start[n];
        if end != col.len() || end != val.len() {
            return Err(CsrError::Lengths {
                end,
                cols: col.len(),
                vals: val.len(),
            });
        }
        for row in 0..n {
            let (start, end) = (row_start[row], row_start[row + 1]);
            if end < start || end > row_start[n] {
                return Err(CsrError::RowOrder { row, start, end });
            }
            let cols = &col[start..end];
            if let Some(&c) = cols.iter().find(|&&c| c as usize >= n) {
                return Err(CsrError::Column { row, col: c, n });
            }
            if let Some(w) = cols.windows(2).find(|w| w[1] <= w[0]) {
                return Err(CsrError::Unsorted {
                    row,
                    col: w[1],
                    prev: w[0],
                });
            }
        }
        Ok(Csr { n, row_start, col, val })
    }

    /// Build from rows of (column, value), each row's columns distinct and below the number of
    /// rows; sorts the columns.
    pub fn from_rows(rows: Vec<Vec<(u32, f64)>>) -> Result<Csr, CsrError> {
        let n = rows.len();
        let mut row_start = Vec::with_capacity(n + 1);
        row_start.push(0);
        let nnz: usize = rows.iter().map(|r| r.len()).sum();
        let mut col = Vec::with_capacity(nnz);
        let mut val = Vec::with_capacity(nnz);
        for mut r in rows {
            r.sort_unstable_by_key(|&(c, _)| c);
            for (c, v) in r {
                col.push(c);
                val.push(v);
            }
            row_start.push(col.len());
        }
        Csr::from_parts(n, row_start, col, val)
    }

    /// The dimension.
    pub fn n(&self) -> usize {
        self.n
    }

    /// The entries of row i: indices into [`Csr::cols`] and [`Csr::vals`].
    pub fn row(&self, i: usize) -> std::ops::Range<usize> {
        self.row_start[i]..self.row_start[i + 1]
    }

    pub fn cols(&self) -> &[u32] {
        &self.col
    }

    pub fn vals(&self) -> &[f64] {
        &self.val
    }

    /// The values, to change in place (the pattern, which the invariants are about, stays).
    pub fn vals_mut(&mut self) -> &mut [f64] {
        &mut self.val
    }

    /// y = A x. Panics unless x and y have the matrix's dimension.
    pub fn mul(&self, x: &[f64], y: &mut [f64]) {
        check_dims("Csr::mul", ("x", x.len()), ("y", y.len()), "matrix", self.n);
        y.par_chunks_mut(ROW_CHUNK).enumerate().for_each(|(c, out)| {
            let lo = c * ROW_CHUNK;
            for (k, yi) in out.iter_mut().enumerate() {
                let i = lo + k;
                let (a, b) = (self.row_start[i], self.row_start[i + 1]);
                *yi = row_dot(&self.col[a..b], &self.val[a..b], x);
            }
        });
    }

    /// The largest asymmetry |a_ij - a_ji| relative to the largest entry (a test helper).
    pub fn asymmetry(&self) -> f64 {
        let mut worst = 0.0f64;
        let mut big = 0.0f64;
        for i in 0..self.n {
            for e in self.row_start[i]..self.row_start[i + 1] {
                let j = self.col[e] as usize;
                big = big.max(self.val[e].abs());
                let cols = &self.col[self.row_start[j]..self.row_start[j + 1]];
                let aji = match cols.binary_search(&(i as u32)) {
                    Ok(k) => self.val[self.row_start[j] + k],
                    Err(_) => 0.0,
                };
                worst = worst.max((self.val[e] - aji).abs());
            }
        }
        if big > 0.0 {
            worst / big
        } else {
            0.0
        }
    }
}

/// Panic with the lengths unless both vectors have the dimension `n` of the matrix or factor
/// they go with: the unchecked reads of the products and sweeps rely on it.
#[track_caller]
fn check_dims(at: &str, (x, nx): (&str, usize), (y, ny): (&str, usize), what: &str, n: usize) {
    assert!(
        nx == n && ny == n,
        "{at}: {x} has {nx} and {y} {ny} entries for a {what} of dimension {n}"
    );
}

/// sum_e val[e] x[col[e]] over one row's entries, in column order. Callers pass a row of a
/// [`Csr`] or a [`Factor`] and an `x` of at least its dimension.
#[inline(always)]
pub(crate) fn row_dot(cols: &[u32], vals: &[f64], x: &[f64]) -> f64 {
    let mut s = 0.0;
    for (&c, &v) in cols.iter().zip(vals) {
        debug_assert!((c as usize) < x.len());
        // SAFETY: a Csr's columns are below its dimension (checked by Csr::from_parts), a
        // Factor's are columns of the Csr it was made from, and every public entry point
        // (Csr::mul, Factor::apply, pcg) checks that x has that dimension.
        s += v * unsafe { *x.get_unchecked(c as usize) };
    }
    s
}

/// The largest off-diagonal magnitude of each row (rows in parallel).
pub fn max_off(a: &Csr) -> Vec<f64> {
    (0..a.n)
        .into_par_iter()
        .with_min_len(ROW_CHUNK)
        .map(|i| {
            let (lo, hi) = (a.row_start[i], a.row_start[i + 1]);
            let mut m = 0.0f64;
            for (&c, &v) in a.col[lo..hi].iter().zip(&a.val[lo..hi]) {
                // Plain compares (not f64::max, whose NaN rule costs a branch per entry).
                let v = if c as usize == i { 0.0 } else { v.abs() };
                if v > m {
                    m = v;
                }
            }
            m
        })
        .collect()
}

/// The larger of two magnitudes (no NaN: a plain compare, cheaper than f64::max).
#[inline(always)]
pub(crate) fn max2(a: f64, b: f64) -> f64 {
    if b > a {
        b
    } else {
        a
    }
}

/// Dot product with a fixed summation order.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    let part = |(x, y): (&[f64], &[f64])| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>();
    let partial: Vec<f64> = if a.len() >= PAR_N {
        a.par_chunks(DOT_CHUNK).zip(b.par_chunks(DOT_CHUNK)).map(part).collect()
    } else {
        a.chunks(DOT_CHUNK).zip(b.chunks(DOT_CHUNK)).map(part).collect()
    };
    partial.iter().sum()
}

/// The lower-triangular factor L of a preconditioner M = L L^T, on (part of) the
/// lower-triangle pattern of A: IC(0) (A ~ L L^T) or symmetric Gauss-Seidel (see
/// [`Preconditioner`]).
#[derive(Debug, Clone, Default)]
pub struct Factor {
    n: usize,
    row_start: Vec<usize>,
    /// Columns < i, sorted, then the diagonal last.
    col: Vec<u32>,
    val: Vec<f64>,
    /// Pivots that had to be replaced (not positive): 0 for M-matrices.
    pub modified_pivots: usize,
    /// [n0, n1]: rows 0..n0 and n0..n0+n1 are two parts with no coupling between them (the
    /// rest, the separator, couples to both): the parts are factorised and solved in parallel.
    split: [usize; 2],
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

    /// L y = r over rows `rows`, z holding rows zoff.. (every row they reference).
    fn forward(&self, rows: std::ops::Range<usize>, r: &[f64], z: &mut [f64], zoff: usize) {
        for i in rows {
            let (lo, hi) = (self.row_start[i], self.row_start[i + 1] - 1);
            let mut s = r[i];
            for (&c, &v) in self.col[lo..hi].iter().zip(&self.val[lo..hi]) {
                debug_assert!(c as usize >= zoff && (c as usize) - zoff < z.len());
                // SAFETY: the columns of these rows lie in zoff..zoff + z.len().
                s -= v * unsafe { *z.get_unchecked(c as usize - zoff) };
            }
            z[i - zoff] = s / self.val[hi];
        }
    }

    /// L^T z = y over rows `rows` (descending), column-oriented, z holding rows zoff..
    fn backward(&self, rows: std::ops::Range<usize>, z: &mut [f64], zoff: usize) {
        for i in rows.rev() {
            let (lo, hi) = (self.row_start[i], self.row_start[i + 1] - 1);
            let zi = z[i - zoff] / self.val[hi];
            z[i - zoff] = zi;
            for (&c, &v) in self.col[lo..hi].iter().zip(&self.val[lo..hi]) {
                debug_assert!(c as usize >= zoff && (c as usize) - zoff < z.len());
                // SAFETY: the columns of these rows lie in zoff..zoff + z.len().
                unsafe { *z.get_unchecked_mut(c as usize - zoff) -= v * zi };
            }
        }
    }

    /// `backward`, returning sum r_i z_i over the rows (in descending order).
    fn backward_dot(&self, rows: std::ops::Range<usize>, z: &mut [f64], zoff: usize, r: &[f64]) -> f64 {
        let mut dot = 0.0;
        for i in rows.rev() {
            let (lo, hi) = (self.row_start[i], self.row_start[i + 1] - 1);
            let zi = z[i - zoff] / self.val[hi];
            z[i - zoff] = zi;
            dot += r[i] * zi;
            for (&c, &v) in self.col[lo..hi].iter().zip(&self.val[lo..hi]) {
                debug_assert!(c as usize >= zoff && (c as usize) - zoff < z.len());
                // SAFETY: the columns of these rows lie in zoff..zoff + z.len().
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
/// rows' strongest (compensated on the diagonal, see [`Factor::sparsified`]): with the default
/// Laplacian radius of 4 spacings the factorisation and the triangular solves get much cheaper,
/// for more iterations (dam break, 1 thread: `mps` 26 -> 37 at a/40, 56 -> 72 at a/80;
/// `mps-hs-hl`, whose 1/r^3 kernel puts more weight on the far pairs, 26 -> 57 and 57 -> 95),
/// and still 7-15 % less wall time (measured at a/40 and a/80; 0.03 gives fewer iterations but
/// less gain). The tolerance of the solve is unchanged. The same drop under the coarse level
/// of [`crate::deflation`]: 0.3 was ~10 % faster on `mps` but doubled the iterations of
/// `mps-hs-hl` over a whole dam break at a/40 (17.6 -> 38.4, solve 6.6 -> 10.3 ms per step).
pub const IC_DROP: f64 = 0.1;

/// What a solve did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SolveReport {
    pub iterations: u32,
    /// Final relative residual ||b - A x|| / ||b|| (0 for b = 0).
    pub residual: f64,
    pub converged: bool,
    /// Seconds spent in the set-up: the IC(0) factorisation and the coarse level.
    pub factor_seconds: f64,
    /// Unknowns of the coarse level (0: plain IC(0)).
    pub coarse: usize,
}

/// Matrix-vector products (and the CG's two lanes) go parallel from this many stored entries,
/// dot products outside the iterations from this many unknowns: below, a parallel loop costs
/// more than it saves. Either way the chunks and so the sums are the same.
const PAR_NNZ: usize = 50_000;
const PAR_N: usize = 65_536;

/// Run `f(chunk index, range)` over fixed chunks of 0..n, in parallel if `par`, and return the
/// per-chunk results in order.
fn chunked<T: Send>(n: usize, par: bool, f: impl Fn(usize, std::ops::Range<usize>) -> T + Sync) -> Vec<T> {
    let chunks = n.div_ceil(DOT_CHUNK);
    let range = |c: usize| c * DOT_CHUNK..((c + 1) * DOT_CHUNK).min(n);
    if par {
        (0..chunks).into_par_iter().map(|c| f(c, range(c))).collect()
    } else {
        (0..chunks).map(|c| f(c, range(c))).collect()
    }
}

/// A raw view of a vector that disjoint chunks write through.
#[derive(Clone, Copy)]
struct Out(*mut f64);
unsafe impl Send for Out {}
unsafe impl Sync for Out {}

impl Out {
    /// # Safety
    /// Callers write each index from one chunk only, and nothing else reads it meanwhile.
    #[inline]
    unsafe fn set(self, i: usize, v: f64) {
        unsafe { *self.0.add(i) = v };
    }
}

/// How a pressure solve runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveOptions {
    /// Stop at ||b - A x|| <= tolerance ||b||.
    pub tolerance: f64,
    pub max_iterations: u32,
    pub preconditioner: Preconditioner,
    /// The coarse level of [`crate::deflation`]: None (the default) from [`DEFLATE_MIN`]
    /// unknowns on.
    pub deflate: Option<bool>,
}

impl SolveOptions {
    /// The default preconditioner, the coarse level from [`DEFLATE_MIN`] unknowns on.
    pub fn new(tolerance: f64, max_iterations: u32) -> SolveOptions {
        SolveOptions {
            tolerance,
            max_iterations,
            preconditioner: Preconditioner::default(),
            deflate: None,
        }
    }

    pub fn preconditioner(self, preconditioner: Preconditioner) -> SolveOptions {
        SolveOptions { preconditioner, ..self }
    }

    pub fn deflate(self, deflate: bool) -> SolveOptions {
        SolveOptions {
            deflate: Some(deflate),
            ..self
        }
    }
}

/// From this many unknowns on the CG gets the coarse level (see [`crate::deflation`]): below,
/// it costs about what it saves (dam break a/20, ~800 unknowns: 20 -> 13.5 iterations, the
/// same time; a/40, ~3200: 36 -> 17, 10-30 % less solve time; measured with IC(0)).
pub const DEFLATE_MIN: usize = 1500;

/// Solve A x = b by preconditioned conjugate gradients from the initial guess in `x`, the
/// unknowns in two uncoupled parts and a separator (see [`Factor`]'s `split`; [0, 0] for
/// none): rows 0..split[0] and split[0]..split[0] + split[1] have no entries between them.
/// Panics unless b and x have the matrix's dimension and the split's parts fit in it.
pub fn pcg(a: &Csr, b: &[f64], x: &mut [f64], opts: &SolveOptions, split: [usize; 2]) -> SolveReport {
    check_dims("pcg", ("b", b.len()), ("x", x.len()), "matrix", a.n);
    assert!(
        split[0] + split[1] <= a.n,
        "pcg: the split {split:?} does not fit in the dimension {}",
        a.n
    );
    let (tol, max_iter) = (opts.tolerance, opts.max_iterations);
    let deflate = opts.deflate.unwrap_or(a.n >= DEFLATE_MIN);
    let n = a.n;
    let bnorm = dot(b, b).sqrt();
    if n == 0 || bnorm == 0.0 {
        x.iter_mut().for_each(|v| *v = 0.0);
        return SolveReport {
            iterations: 0,
            residual: 0.0,
            converged: true,
            factor_seconds: 0.0,
            coarse: 0,
        };
    }
    let t0 = std::time::Instant::now();
    let kind = opts.preconditioner;
    let max_off = if deflate || kind == Preconditioner::Ic0 {
        max_off(a)
    } else {
        Vec::new()
    };
    let (m, defl) = if deflate {
        rayon::join(
            || Factor::of(a, kind, split, &max_off),
            || Deflation::new(a, STRENGTH, &max_off),
        )
    } else {
        (Factor::of(a, kind, split, &max_off), None)
    };
    let factor_seconds = t0.elapsed().as_secs_f64();
    let coarse = defl.as_ref().map_or(0, Deflation::unknowns);
    let par_mul = a.col.len() >= PAR_NNZ;
    let row = |i: usize, v: &[f64]| -> f64 {
        let (lo, hi) = (a.row_start[i], a.row_start[i + 1]);
        row_dot(&a.col[lo..hi], &a.val[lo..hi], v)
    };
    let mut r = vec![0.0; n];
    let residual = |x: &[f64], r: &mut [f64]| {
        let out = Out(r.as_mut_ptr());
        chunked(n, par_mul, |_, rg| {
            for i in rg {
                // SAFETY: chunk ranges are disjoint.
                unsafe { out.set(i, b[i] - row(i, x)) };
            }
        });
    };
    residual(x, &mut r);
    let mut y = vec![0.0; coarse];
    if let Some(d) = &defl {
        // Start from the coarse solution's correction: Z^T r = 0 from here on.
        d.restrict(&r, &mut y);
        d.coarse_solve(&mut y);
        x.iter_mut().zip(&d.agg).for_each(|(xi, &c)| *xi += y[c as usize]);
        residual(x, &mut r);
    }
    let res = dot(&r, &r).sqrt() / bnorm;
    if res <= tol {
        return SolveReport {
            iterations: 0,
            residual: res,
            converged: true,
            factor_seconds,
            coarse,
        };
    }
    let mut z = vec![0.0; n];
    m.apply(&r, &mut z);
    let mut rz = dot(&r, &z);
    let mut p = z.clone();
    let mut g = vec![0.0; coarse];
    if let Some(d) = &defl {
        d.coarse_rhs(0..coarse, &r, &z, &mut g, &mut y);
        d.coarse_solve(&mut y);
        p.iter_mut().zip(&d.agg).for_each(|(pi, &c)| *pi += y[c as usize]);
        rz += g.iter().zip(&y).map(|(u, v)| u * v).sum::<f64>();
    }
    let mut ap = vec![0.0; n];
    // The iterations run as two lanes with fixed shares of the work (rows 0..n/2 and n/2..n
    // of the vector work, the two parts of the split in the triangular solves, the separator on
    // lane 0, the first and second half of the coarse rows), each summing its share in order
    // and the shares added in lane order: on two threads the lanes run at once, synchronised by
    // a spin barrier (far cheaper than a parallel loop's wake-ups at these sizes), on one in
    // turn between the barriers; the arithmetic is the same either way.
    let lanes = if rayon::current_num_threads() >= 2 && a.col.len() >= PAR_NNZ {
        2
    } else {
        1
    };
    let shared = Lanes {
        a,
        m: &m,
        defl: defl.as_ref(),
        n,
        x: Out(x.as_mut_ptr()),
        r: Out(r.as_mut_ptr()),
        z: Out(z.as_mut_ptr()),
        p: Out(p.as_mut_ptr()),
        ap: Out(ap.as_mut_ptr()),
        y: Out(y.as_mut_ptr()),
        g: Out(g.as_mut_ptr()),
        partial: std::array::from_fn(|_| Slot(std::cell::UnsafeCell::new(0.0))),
        barrier: SpinBarrier::default(),
        rz0: rz,
        res0: res,
        bnorm,
        tol,
        max_iter,
    };
    let (iterations, res, converged) = if lanes == 2 {
        std::thread::scope(|s| {
            let h = s.spawn(|| shared.run(Some(1)));
            let out = shared.run(Some(0));
            let other = h.join().expect("CG lane panicked");
            debug_assert_eq!(out, other);
            out
        })
    } else {
        shared.run(None)
    };
    SolveReport {
        iterations,
        residual: res,
        converged,
        factor_seconds,
        coarse,
    }
}

/// A sense-reversing barrier of two lanes that spins (yielding after a while).
#[derive(Default)]
struct SpinBarrier {
    count: std::sync::atomic::AtomicUsize,
    generation: std::sync::atomic::AtomicUsize,
}

impl SpinBarrier {
    fn wait(&self) {
        use std::sync::atomic::Ordering::{AcqRel, Acquire, Relaxed, Release};
        let g = self.generation.load(Acquire);
        if self.count.fetch_add(1, AcqRel) + 1 == 2 {
            self.count.store(0, Relaxed);
            self.generation.fetch_add(1, Release);
        } else {
            let mut spins = 0u32;
            while self.generation.load(Acquire) == g {
                spins += 1;
                if spins < 4096 {
                    std::hint::spin_loop();
                } else {
                    std::thread::yield_now();
                }
            }
        }
    }
}

/// A partial sum one lane writes and both read after a barrier.
struct Slot(std::cell::UnsafeCell<f64>);
unsafe impl Sync for Slot {}

/// The state the CG lanes share (vectors written through disjoint ranges between barriers).
struct Lanes<'a> {
    a: &'a Csr,
    m: &'a Factor,
    /// The coarse level, if the directions are deflated.
    defl: Option<&'a Deflation>,
    n: usize,
    x: Out,
    r: Out,
    z: Out,
    p: Out,
    ap: Out,
    /// Z^T r - (AZ)^T z and Z^T r (see [`Deflation::coarse_rhs`]).
    y: Out,
    g: Out,
    /// [phase][lane] partial sums: p.Ap, r.r, r.z (separator, part 0, part 1).
    partial: [Slot; 7],
    barrier: SpinBarrier,
    rz0: f64,
    res0: f64,
    bnorm: f64,
    tol: f64,
    max_iter: u32,
}

impl Lanes<'_> {
    /// Rows of lane l in the vector work.
    fn rows(&self, l: usize) -> std::ops::Range<usize> {
        let h = self.n / 2;
        if l == 0 {
            0..h
        } else {
            h..self.n
        }
    }

    fn get(&self, k: usize) -> f64 {
        // SAFETY: read after the barrier that follows its write.
        unsafe { *self.partial[k].0.get() }
    }

    fn set(&self, k: usize, v: f64) {
        // SAFETY: each slot is written by one lane, between barriers, and read after them.
        unsafe { *self.partial[k].0.get() = v };
    }

    /// Run phase `f` for lane `lane` (then wait for the other), or for both lanes in turn.
    fn phase(&self, lane: Option<usize>, f: impl Fn(usize)) {
        match lane {
            Some(l) => {
                f(l);
                self.barrier.wait();
            }
            None => {
                f(0);
                f(1);
            }
        }
    }

    /// The CG iterations; returns (iterations, residual, converged), the same on both lanes.
    fn run(&self, lane: Option<usize>) -> (u32, f64, bool) {
        let (a, m, n) = (self.a, self.m, self.n);
        let [n0, n1] = m.split;
        let s0 = n0 + n1;
        // SAFETY (throughout): between two barriers each element is written by one lane only,
        // and read by the other only after the next barrier.
        let vec = |o: Out| unsafe { std::slice::from_raw_parts(o.0 as *const f64, n) };
        let mut rz = self.rz0;
        let mut res = self.res0;
        let k = self.defl.map_or(0, Deflation::unknowns);
        let mut mu = vec![0.0; k];
        for it in 1..=self.max_iter {
            // ap = A p with p . ap.
            self.phase(lane, |l| {
                let pr = vec(self.p);
                let mut s = 0.0;
                for i in self.rows(l) {
                    let (lo, hi) = (a.row_start[i], a.row_start[i + 1]);
                    let v = row_dot(&a.col[lo..hi], &a.val[lo..hi], pr);
                    unsafe { self.ap.set(i, v) };
                    s += pr[i] * v;
                }
                self.set(l, s);
            });
            let pap = self.get(0) + self.get(1);
            if pap.is_nan() || pap <= 0.0 {
                return (it, res, false);
            }
            let alpha = rz / pap;
            // x += alpha p, r -= alpha ap, with r . r.
            self.phase(lane, |l| {
                let (pr, apr) = (vec(self.p), vec(self.ap));
                let mut s = 0.0;
                for i in self.rows(l) {
                    unsafe {
                        let ri = *self.r.0.add(i) - alpha * apr[i];
                        self.x.set(i, *self.x.0.add(i) + alpha * pr[i]);
                        self.r.set(i, ri);
                        s += ri * ri;
                    }
                }
                self.set(2 + l, s);
            });
            res = (self.get(2) + self.get(3)).sqrt() / self.bnorm;
            if res <= self.tol {
                return (it, res, true);
            }
            // z = M^-1 r, with r . z: the parts forward, the separator, the parts backward.
            let r = vec(self.r);
            let zpart = |l: usize| unsafe {
                if l == 0 {
                    (0..n0, std::slice::from_raw_parts_mut(self.z.0, n0), 0)
                } else {
                    (n0..s0, std::slice::from_raw_parts_mut(self.z.0.add(n0), n1), n0)
                }
            };
            self.phase(lane, |l| {
                let (rows, zs, off) = zpart(l);
                m.forward(rows, r, zs, off);
            });
            self.phase(lane, |l| {
                if l == 0 {
                    let zs = unsafe { std::slice::from_raw_parts_mut(self.z.0, n) };
                    m.forward(s0..n, r, zs, 0);
                    self.set(4, m.backward_dot(s0..n, zs, 0, r));
                }
            });
            self.phase(lane, |l| {
                let (rows, zs, off) = zpart(l);
                self.set(5 + l, m.backward_dot(rows, zs, off, r));
            });
            let rz_new = self.get(4) + self.get(5) + self.get(6);
            let Some(d) = self.defl else {
                let beta = rz_new / rz;
                rz = rz_new;
                // p = z + beta p.
                self.phase(lane, |l| {
                    let zr = vec(self.z);
                    for i in self.rows(l) {
                        unsafe { self.p.set(i, zr[i] + beta * *self.p.0.add(i)) };
                    }
                });
                continue;
            };
            // The coarse correction: z += Z mu with mu = E^-1 (Z^T r - (AZ)^T z), i.e. z = P^T
            // M^-1 r + Q r (the "A-DEF2" form: unlike projecting p alone, it also takes back
            // what rounding leaks into span(Z), which matters when A is near-singular), mu on
            // each lane (the same bits); then p = z + beta p.
            self.phase(lane, |l| {
                let rows = if l == 0 { 0..k / 2 } else { k / 2..k };
                let (lo, len) = (rows.start, rows.len());
                let ys = unsafe { std::slice::from_raw_parts_mut(self.y.0.add(lo), len) };
                let gs = unsafe { std::slice::from_raw_parts_mut(self.g.0.add(lo), len) };
                d.coarse_rhs(rows, vec(self.r), vec(self.z), gs, ys);
            });
            mu.copy_from_slice(unsafe { std::slice::from_raw_parts(self.y.0 as *const f64, k) });
            d.coarse_solve(&mut mu);
            let g = unsafe { std::slice::from_raw_parts(self.g.0 as *const f64, k) };
            // r . (z + Z mu) = r . z + (Z^T r) . mu.
            let rz_new = rz_new + g.iter().zip(&mu).map(|(u, v)| u * v).sum::<f64>();
            let beta = rz_new / rz;
            rz = rz_new;
            self.phase(lane, |l| {
                let zr = vec(self.z);
                for i in self.rows(l) {
                    let c = d.agg[i] as usize;
                    unsafe { self.p.set(i, zr[i] + mu[c] + beta * *self.p.0.add(i)) };
                }
            });
        }
        (self.max_iter, res, false)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A malformed matrix is an error naming what is wrong, never a `Csr`.
    #[test]
    fn a_malformed_matrix_is_refused_with_its_fault() {
        let ok = || (vec![0, 2, 3], vec![0u32, 1, 1], vec![2.0, -1.0, 2.0]);
        let (rs, c, v) = ok();
        assert!(Csr::from_parts(2, rs, c, v).is_ok());
        let (rs, _, v) = ok();
        let e = Csr::from_parts(2, rs, vec![0, 2, 1], v).unwrap_err();
        assert_eq!(e, CsrError::Column { row: 0, col: 2, n: 2 });
        let (rs, _, v) = ok();
        let e = Csr::from_parts(2, rs, vec![1, 0, 1], v).unwrap_err();
        assert_eq!(e, CsrError::Unsorted { row: 0, col: 0, prev: 1 });
        let (_, c, v) = ok();
        assert!(matches!(Csr::from_parts(2, vec![0, 2], c, v), Err(CsrError::RowStarts { .. })));
        let (_, c, v) = ok();
        assert!(matches!(Csr::from_parts(2, vec![0, 9, 3], c, v), Err(CsrError::RowOrder { row: 0, .. })));
        let (rs, c, _) = ok();
        assert!(matches!(Csr::from_parts(2, rs, c, vec![1.0]), Err(CsrError::Lengths { .. })));
        let dup = Csr::from_rows(vec![vec![(0, 1.0), (0, 2.0)], vec![(1, 1.0)]]).unwrap_err();
        assert!(dup.to_string().contains("columns must increase"), "{dup}");
    }

    #[test]
    #[should_panic(expected = "Csr::mul: x has 3 and y 4 entries for a matrix of dimension 4")]
    fn a_short_vector_to_mul_panics_with_the_lengths() {
        let a = laplacian(2);
        a.mul(&[1.0; 3], &mut [0.0; 4]);
    }

    #[test]
    #[should_panic(expected = "pcg: b has 4 and x 3 entries for a matrix of dimension 4")]
    fn a_short_vector_to_pcg_panics_with_the_lengths() {
        let a = laplacian(2);
        pcg(&a, &[1.0; 4], &mut [0.0; 3], &SolveOptions::new(1e-9, 10), [0, 0]);
    }

    #[test]
    #[should_panic(expected = "Factor::apply: r has 4 and z 2 entries for a factor of dimension 4")]
    fn a_short_vector_to_a_factor_panics_with_the_lengths() {
        Factor::new(&laplacian(2)).apply(&[1.0; 4], &mut [0.0; 2]);
    }

    /// The 5-point Laplacian on an m x m grid with Dirichlet boundary, plus a shift.
    fn laplacian(m: usize) -> Csr {
        let idx = |i: usize, j: usize| (i * m + j) as u32;
        let mut rows = Vec::new();
        for i in 0..m {
            for j in 0..m {
                let mut r = vec![(idx(i, j), 4.0)];
                if i > 0 {
                    r.push((idx(i - 1, j), -1.0));
                }
                if i + 1 < m {
                    r.push((idx(i + 1, j), -1.0));
                }
                if j > 0 {
                    r.push((idx(i, j - 1), -1.0));
                }
                if j + 1 < m {
                    r.push((idx(i, j + 1), -1.0));
                }
                rows.push(r);
            }
        }
        Csr::from_rows(rows).unwrap()
    }

    #[test]
    fn iccg_solves_a_poisson_problem() {
        let a = laplacian(40);
        assert_eq!(a.asymmetry(), 0.0);
        let exact: Vec<f64> = (0..a.n).map(|k| ((k * 7919) % 101) as f64 / 101.0).collect();
        let mut b = vec![0.0; a.n];
        a.mul(&exact, &mut b);
        let mut x = vec![0.0; a.n];
        let rep = pcg(
            &a,
            &b,
            &mut x,
            &SolveOptions::new(1e-12, 500).preconditioner(Preconditioner::Ic0),
            [0, 0],
        );
        assert!(rep.converged, "{rep:?}");
        assert_eq!(m_pivots(&a), 0);
        let err = x.iter().zip(&exact).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
        assert!(err < 1e-9, "max error {err}");
        // IC(0) must beat plain CG by a good margin on this problem.
        assert!(rep.iterations < 60, "{} iterations", rep.iterations);
    }

    #[test]
    fn split_iccg_solves_a_dissected_poisson_problem() {
        // 41 x 41 grid, numbered: grid rows 0..20, rows 21..41, then the separator row 20.
        let m = 41;
        let num = |i: usize, j: usize| -> u32 {
            (if i < 20 {
                i * m + j
            } else if i > 20 {
                (i - 1) * m + j
            } else {
                40 * m + j
            }) as u32
        };
        let mut rows = vec![Vec::new(); m * m];
        for i in 0..m {
            for j in 0..m {
                let mut r = vec![(num(i, j), 4.0)];
                if i > 0 {
                    r.push((num(i - 1, j), -1.0));
                }
                if i + 1 < m {
                    r.push((num(i + 1, j), -1.0));
                }
                if j > 0 {
                    r.push((num(i, j - 1), -1.0));
                }
                if j + 1 < m {
                    r.push((num(i, j + 1), -1.0));
                }
                rows[num(i, j) as usize] = r;
            }
        }
        let a = Csr::from_rows(rows).unwrap();
        let exact: Vec<f64> = (0..a.n).map(|k| ((k * 7919) % 101) as f64 / 101.0).collect();
        let mut b = vec![0.0; a.n];
        a.mul(&exact, &mut b);
        for kind in [Preconditioner::Ic0, Preconditioner::GaussSeidel] {
            let opts = SolveOptions::new(1e-12, 500).preconditioner(kind);
            for split in [[20 * m, 20 * m], [0, 0]] {
                let mut x = vec![0.0; a.n];
                let rep = pcg(&a, &b, &mut x, &opts, split);
                assert!(rep.converged, "{kind:?}: {rep:?}");
                let err = x.iter().zip(&exact).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
                assert!(err < 1e-9, "{kind:?}, split {split:?}: max error {err}");
            }
            // A wrong split (rows of the second part coupled to the first) falls back to none.
            let mut x = vec![0.0; a.n];
            assert!(pcg(&a, &b, &mut x, &opts, [10 * m, 20 * m]).converged);
        }
    }

    fn m_pivots(a: &Csr) -> usize {
        Factor::new(a).modified_pivots
    }

    /// An MPS-like pressure matrix on an m x m lattice: weights re/r - 1 for r < re (in
    /// spacings), Dirichlet (p = 0) lattice points outside the square (their couplings stay
    /// on the diagonal), plus a small shift.
    fn mps_like(m: usize, re: f64) -> Csr {
        mps_like_with(m, re, true, 1e-6)
    }

    /// [`mps_like`], or with no Dirichlet points (a sealed box: couplings to outside dropped,
    /// only the shift keeps it regular).
    fn mps_like_with(m: usize, re: f64, dirichlet: bool, shift: f64) -> Csr {
        let reach = re.ceil() as i64;
        let mut rows = Vec::with_capacity(m * m);
        for i in 0..m as i64 {
            for j in 0..m as i64 {
                let mut row = Vec::new();
                let mut diag = shift;
                for di in -reach..=reach {
                    for dj in -reach..=reach {
                        let r = ((di * di + dj * dj) as f64).sqrt();
                        if r == 0.0 || r >= re {
                            continue;
                        }
                        let w = re / r - 1.0;
                        let (p, q) = (i + di, j + dj);
                        if (0..m as i64).contains(&p) && (0..m as i64).contains(&q) {
                            row.push(((p * m as i64 + q) as u32, -w));
                            diag += w;
                        } else if dirichlet {
                            diag += w;
                        }
                    }
                }
                row.push(((i * m as i64 + j) as u32, diag));
                rows.push(row);
            }
        }
        Csr::from_rows(rows).unwrap()
    }

    fn rhs(a: &Csr) -> Vec<f64> {
        (0..a.n).map(|k| 1.0 + ((k * 7919) % 101) as f64 / 101.0).collect()
    }

    /// The balancing preconditioner that deflated CG is equivalent to:
    /// (I - Q A) M^-1 (I - A Q) r + Q r, Q = Z E^-1 Z^T.
    fn balancing(a: &Csr, m: &Factor, d: &Deflation, r: &[f64]) -> Vec<f64> {
        let q = |v: &[f64]| {
            let mut y = vec![0.0; d.unknowns()];
            d.restrict(v, &mut y);
            d.coarse_solve(&mut y);
            d.agg.iter().map(|&c| y[c as usize]).collect::<Vec<f64>>()
        };
        let mut aqr = vec![0.0; a.n];
        a.mul(&q(r), &mut aqr);
        let pr: Vec<f64> = r.iter().zip(&aqr).map(|(u, v)| u - v).collect();
        let mut z = vec![0.0; a.n];
        m.apply(&pr, &mut z);
        let mut az = vec![0.0; a.n];
        a.mul(&z, &mut az);
        let qaz = q(&az);
        let qr = q(r);
        (0..a.n).map(|i| z[i] - qaz[i] + qr[i]).collect()
    }

    #[test]
    fn the_deflated_preconditioner_is_symmetric_positive_definite() {
        let a = mps_like(40, 4.0);
        for m in [
            Factor::sparsified(&a, IC_DROP, [0, 0]),
            Factor::gauss_seidel(&a, [0, 0]),
        ] {
            balancing_is_spd(&a, &m);
        }
    }

    fn balancing_is_spd(a: &Csr, m: &Factor) {
        let Some(d) = Deflation::new(a, STRENGTH, &max_off(a)) else {
            panic!("no coarse level")
        };
        assert!(
            d.unknowns() > 10 && d.unknowns() < a.n / 10,
            "{} aggregates",
            d.unknowns()
        );
        for seed in 0..5usize {
            let u: Vec<f64> = (0..a.n)
                .map(|k| (((k + 13 * seed) * 7919) % 211) as f64 / 105.0 - 1.0)
                .collect();
            let v: Vec<f64> = (0..a.n)
                .map(|k| (((k + 7 * seed) * 104_729) % 97) as f64 / 48.0 - 1.0)
                .collect();
            let (mu, mv) = (balancing(a, m, &d, &u), balancing(a, m, &d, &v));
            assert!(dot(&u, &mu) > 0.0 && dot(&v, &mv) > 0.0);
            let (uv, vu) = (dot(&u, &mv), dot(&v, &mu));
            assert!(
                (uv - vu).abs() <= 1e-10 * (dot(&u, &mu) * dot(&v, &mv)).sqrt(),
                "{uv} vs {vu}"
            );
        }
    }

    #[test]
    fn deflated_cg_converges_to_the_iccg_solution() {
        let a = mps_like(50, 4.0);
        let b = rhs(&a);
        let (mut x0, mut x1) = (vec![0.0; a.n], vec![0.0; a.n]);
        let r0 = pcg(&a, &b, &mut x0, &SolveOptions::new(1e-11, 2000).deflate(false), [0, 0]);
        let r1 = pcg(&a, &b, &mut x1, &SolveOptions::new(1e-11, 2000).deflate(true), [0, 0]);
        assert!(r0.converged && r1.converged && r1.coarse > 0, "{r0:?} {r1:?}");
        let big = x0.iter().fold(0.0f64, |s, v| s.max(v.abs()));
        let err = x0.iter().zip(&x1).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
        assert!(err < 1e-8 * big, "max difference {err} of {big}");
    }

    #[test]
    fn deflated_cg_converges_on_a_nearly_singular_sealed_box() {
        // No free surface, only a shift of 1e-11 of the diagonal (as in the periodic Poiseuille
        // test): projecting the directions alone (without the coarse correction of the
        // residual) stalls and then diverges here.
        let a = mps_like_with(40, 4.0, false, 1e-10);
        let b: Vec<f64> = rhs(&a).iter().map(|v| v - 1.5).collect();
        let (mut x0, mut x1) = (vec![0.0; a.n], vec![0.0; a.n]);
        let r0 = pcg(&a, &b, &mut x0, &SolveOptions::new(1e-9, 2000).deflate(false), [0, 0]);
        let r1 = pcg(&a, &b, &mut x1, &SolveOptions::new(1e-9, 2000).deflate(true), [0, 0]);
        assert!(r0.converged && r1.converged, "{r0:?} {r1:?}");
        assert!(r1.iterations < r0.iterations, "{r0:?} {r1:?}");
    }

    /// Iterations to 1e-9 on the m x m MPS-like matrix, one-level and deflated.
    fn iterations(m: usize, kind: Preconditioner) -> [u32; 2] {
        let a = mps_like(m, 4.0);
        let b = rhs(&a);
        [false, true].map(|deflate| {
            let mut x = vec![0.0; a.n];
            let opts = SolveOptions::new(1e-9, 2000).preconditioner(kind).deflate(deflate);
            let rep = pcg(&a, &b, &mut x, &opts, [0, 0]);
            assert!(rep.converged, "{m}: {rep:?}");
            rep.iterations
        })
    }

    #[test]
    fn deflated_iterations_grow_slowly_with_size() {
        for kind in [Preconditioner::Ic0, Preconditioner::GaussSeidel] {
            let [one32, d32] = iterations(32, kind);
            let [one128, d128] = iterations(128, kind);
            println!("{kind:?} iterations 32^2: one level {one32}, deflated {d32}; 128^2: one level {one128}, deflated {d128}");
            // One level triples (IC(0) 16 -> 49); deflated CG 12 -> 19 (with 49 aggregates the
            // smallest grid is mostly boundary: the count levels off with size, docs/fluid.md).
            assert!(d128 as f64 <= 1.75 * d32 as f64, "{kind:?} deflated: {d32} -> {d128}");
            assert!(
                one128 as f64 > 1.75 * one32 as f64,
                "{kind:?}: one level would pass too: {one32} -> {one128}"
            );
        }
    }

    #[test]
    fn deflated_cg_is_the_same_on_one_and_two_threads() {
        let a = mps_like(100, 4.0);
        assert!(a.col.len() >= PAR_NNZ);
        let b = rhs(&a);
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build();
            let Ok(pool) = pool else { panic!("thread pool") };
            pool.install(|| {
                let mut x = vec![0.0; a.n];
                let rep = pcg(&a, &b, &mut x, &SolveOptions::new(1e-9, 2000).deflate(true), [0, 0]);
                (rep.iterations, x.iter().map(|v| v.to_bits()).collect::<Vec<u64>>())
            })
        };
        assert!(run(1) == run(2));
    }
}
