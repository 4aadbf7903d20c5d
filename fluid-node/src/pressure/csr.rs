//! The matrix: compressed sparse rows behind a validating constructor, and the summation
//! kernels every product shares.

use rayon::prelude::*;

/// Entries per chunk of a dot product (fixed: the rounding must not depend on threads).
pub(super) const DOT_CHUNK: usize = 1024;
/// Rows per parallel task in a matrix-vector product.
pub(super) const ROW_CHUNK: usize = 256;

/// A square sparse matrix in compressed sparse rows, both triangles stored: row i's entries
/// are `row_start[i]..row_start[i + 1]`, their columns strictly increasing and below `n`.
/// The fields are private to [`super`], so that every `Csr` has passed the checks of [`Csr::from_parts`]:
/// the products and factors read `x[col]` unchecked, which is sound because of them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Csr {
    pub(super) n: usize,
    pub(super) row_start: Vec<usize>,
    pub(super) col: Vec<u32>,
    pub(super) val: Vec<f64>,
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

    /// r = b - A x, rows in parallel from [`PAR_N_SETUP`] rows (the same bits either way).
    pub(super) fn residual(&self, b: &[f64], x: &[f64], r: &mut [f64]) {
        check_dims("Csr::residual", ("b", b.len()), ("x", x.len()), "matrix", self.n);
        check_dims("Csr::residual", ("r", r.len()), ("x", x.len()), "matrix", self.n);
        let rows = |(c, out): (usize, &mut [f64])| {
            for (k, ri) in out.iter_mut().enumerate() {
                let i = c * ROW_CHUNK + k;
                let e = self.row(i);
                *ri = b[i] - row_dot(&self.col[e.clone()], &self.val[e], x);
            }
        };
        if self.n >= PAR_N_SETUP {
            r.par_chunks_mut(ROW_CHUNK).enumerate().for_each(rows);
        } else {
            r.chunks_mut(ROW_CHUNK).enumerate().for_each(rows);
        }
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
pub(super) fn check_dims(at: &str, (x, nx): (&str, usize), (y, ny): (&str, usize), what: &str, n: usize) {
    assert!(
        nx == n && ny == n,
        "{at}: {x} has {nx} and {y} {ny} entries for a {what} of dimension {n}"
    );
}

/// sum_e val[e] x[col[e]] over one row's entries. Callers pass a row of a [`Csr`] and an `x`
/// of at least its dimension.
#[inline(always)]
pub(super) fn row_dot(cols: &[u32], vals: &[f64], x: &[f64]) -> f64 {
    debug_assert!(cols.iter().all(|&c| (c as usize) < x.len()));
    // SAFETY: a Csr's columns are below its dimension (checked by Csr::from_parts), and every
    // public entry point (Csr::mul, Factor::apply, pcg) checks that x has that dimension.
    unsafe { gather_dot(cols, vals, x.as_ptr()) }
}

/// sum_e val[e] x[col[e]] in four interleaved partial sums, added in a fixed order: the rows
/// are short (~40 entries), and one running sum would make each addition wait for the last.
///
/// # Safety
/// `x` points at values, initialised and not written by another thread meanwhile, at every
/// index in `cols`.
#[inline(always)]
pub(super) unsafe fn gather_dot(cols: &[u32], vals: &[f64], x: *const f64) -> f64 {
    let (c4, v4) = (cols.chunks_exact(4), vals.chunks_exact(4));
    let (cr, vr) = (c4.remainder(), v4.remainder());
    let mut s = [0.0f64; 4];
    // SAFETY: the caller's contract.
    let at = |c: u32| unsafe { *x.add(c as usize) };
    for (c, v) in c4.zip(v4) {
        s[0] += v[0] * at(c[0]);
        s[1] += v[1] * at(c[1]);
        s[2] += v[2] * at(c[2]);
        s[3] += v[3] * at(c[3]);
    }
    for (&c, &v) in cr.iter().zip(vr) {
        s[0] += v * at(c);
    }
    (s[0] + s[1]) + (s[2] + s[3])
}

/// `f(c)` for the chunks c in 0..chunks, in parallel if `par`, the results in chunk order (the
/// same either way: `par` is a matter of speed only).
pub(super) fn map_chunks<T: Send>(chunks: usize, par: bool, f: impl Fn(usize) -> T + Sync + Send) -> Vec<T> {
    if par {
        (0..chunks).into_par_iter().map(f).collect()
    } else {
        (0..chunks).map(f).collect()
    }
}

/// The largest off-diagonal magnitude of each row (rows in parallel).
pub fn max_off(a: &Csr) -> Vec<f64> {
    let row = |i: usize| {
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
    };
    if a.n >= PAR_N_SETUP {
        (0..a.n).into_par_iter().with_min_len(ROW_CHUNK).map(row).collect()
    } else {
        (0..a.n).map(row).collect()
    }
}

/// Set-up passes (over rows or unknowns: the assembly, the preconditioner and coarse level)
/// go parallel from this many rows: below, a parallel loop costs more than it saves, and on a
/// busy machine a stolen task can wait for a CPU. At 2048 the a/40 dam break (3200 unknowns)
/// runs 10 % faster on 2 threads than at 4096 (docs/fluid.md).
pub(super) const PAR_N_SETUP: usize = 2048;

/// The larger of two magnitudes (no NaN: a plain compare, cheaper than f64::max).
#[inline(always)]
pub(super) fn max2(a: f64, b: f64) -> f64 {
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

/// Dot products outside the CG iterations go parallel from this many unknowns (the chunks, and
/// so the sums, are the same either way).
pub(super) const PAR_N: usize = 65_536;
