//! The preconditioners: IC(0) of the sparsified matrix, or symmetric Gauss-Seidel, as a
//! lower-triangular factor swept in two parallel parts and a separator.

use super::csr::{check_dims, gather_dot, map_chunks, max2, max_off, Csr, PAR_N_SETUP, ROW_CHUNK};
use super::ordering::Parts;
use rayon::prelude::*;
use std::borrow::Cow;
pub use schemas::fluid_scene::Preconditioner;

/// A preconditioner M = L L^T swept by rows: F's strict lower triangle forward, its strict upper
/// triangle backward. Symmetric Gauss-Seidel sweeps A's own rows (F = A, L = (D + A_L) D^-1/2),
/// IC(0) the rows of L + L^T of the sparsified A (see [`Preconditioner`]). Row-wise both ways,
/// so each node of the [`Parts`] writes only its own unknowns and its sums are fixed.
#[derive(Debug, Clone)]
pub struct Factor<'a> {
    pub(super) n: usize,
    mat: Cow<'a, Csr>,
    /// Per row: the end of its entries left of the diagonal, the start of those right of it.
    lower_end: Vec<usize>,
    upper_start: Vec<usize>,
    /// 1 / F_ii (a replaced pivot where it is not positive).
    inv: Vec<f64>,
    /// Gauss-Seidel's backward sweep is z_i = w_i - (sum_{j>i} F_ij z_j) / F_ii.
    scaled: bool,
    /// Pivots that had to be replaced (not positive): 0 for M-matrices.
    pub modified_pivots: usize,
    /// The nodes the sweeps run in (fitted to the matrix: one part if the given ones did not).
    pub(super) parts: Parts,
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
    let parts: Vec<Rows> = map_chunks(n.div_ceil(ROW_CHUNK), n >= PAR_N_SETUP, |c| {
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
        });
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

impl<'a> Factor<'a> {
    /// IC(0) of A.
    pub fn new(a: &'a Csr) -> Factor<'a> {
        Factor::sparsified(a, 0.0, &Parts::whole(a.n))
    }

    /// The factor `kind` of A (`max_off`: see [`Factor::sparsified_with`]; only IC(0) reads it).
    pub fn of(a: &'a Csr, kind: Preconditioner, parts: &Parts, max_off: &[f64]) -> Factor<'a> {
        match kind {
            Preconditioner::GaussSeidel => Factor::gauss_seidel(a, parts),
            Preconditioner::Ic0 => Factor::sparsified_with(a, IC_DROP, parts, max_off),
        }
    }

    /// Symmetric Gauss-Seidel, M = (D + A_L) D^-1 (D + A_L)^T with D the diagonal and A_L the
    /// strict lower triangle of A: swept on A's own rows (nothing is copied), so the set-up is
    /// one pass to find the diagonals where IC(0) costs a factorisation; the iteration counts of
    /// both are compared in docs/fluid.md. Positive definite for any SPD A.
    pub fn gauss_seidel(a: &'a Csr, parts: &Parts) -> Factor<'a> {
        let (lower_end, upper_start) = diagonals(a);
        // A's diagonal is positive where A is definite; a pivot that is not is replaced, as in
        // IC(0).
        let mut modified = 0;
        let inv = (0..a.n)
            .map(|i| {
                let d = pivot(a, &lower_end, &upper_start, i);
                if d > 0.0 && d.is_finite() {
                    1.0 / d
                } else {
                    modified += 1;
                    1.0 / d.abs().max(f64::MIN_POSITIVE)
                }
            })
            .collect();
        Factor::with(Cow::Borrowed(a), (lower_end, upper_start), inv, modified, true, fitted(a, parts))
    }

    /// IC(0) of a sparsified A: an off-diagonal a_ij is kept if |a_ij| >= theta max(m_i, m_j),
    /// m_i the largest off-diagonal magnitude of row i (a symmetric rule), and the dropped ones
    /// are added to the diagonal, so that every row sum is kept (Gustafsson's compensation: the
    /// sparsified matrix is still a diagonally dominant M-matrix where A is). theta = 0 is
    /// plain IC(0) of A. The nodes of `parts` of one height are factorised in parallel.
    pub fn sparsified(a: &Csr, theta: f64, parts: &Parts) -> Factor<'a> {
        let max_off = if theta > 0.0 { max_off(a) } else { Vec::new() };
        Factor::sparsified_with(a, theta, parts, &max_off)
    }

    /// [`Factor::sparsified`] with the rows' largest off-diagonal magnitudes given ([`max_off`];
    /// may be empty if theta = 0).
    pub fn sparsified_with(a: &Csr, theta: f64, parts: &Parts, max_off: &[f64]) -> Factor<'a> {
        let n = a.n;
        let (row_start, col, mut val, diag_a) = lower(a, theta, max_off);
        let parts = fitted(a, parts);
        let part = Part {
            row_start: &row_start,
            col: &col,
            diag_a: &diag_a,
        };
        let mut modified = 0;
        for level in &parts.levels {
            // The subtrees of one height are disjoint: each node's entries, and those its rows
            // read, lie in its subtree's slice of `val`.
            let mut slices = Vec::with_capacity(level.len());
            let mut rest: &mut [f64] = &mut val;
            let mut at = 0;
            for node in &parts.nodes[level.clone()] {
                let (lo, hi) = (row_start[node.sub.start], row_start[node.sub.end]);
                let (_, tail) = std::mem::take(&mut rest).split_at_mut(lo - at);
                let (mine, tail) = tail.split_at_mut(hi - lo);
                slices.push((node.own.clone(), mine, lo));
                rest = tail;
                at = hi;
            }
            let factor = |(rows, v, base): (std::ops::Range<usize>, &mut [f64], usize)| part.factor(rows, v, base);
            modified += if n >= PAR_N_SETUP {
                slices.into_par_iter().map(factor).sum::<usize>()
            } else {
                slices.into_iter().map(factor).sum::<usize>()
            };
        }
        let sym = symmetric(n, &row_start, &col, &val);
        let (lower_end, upper_start) = diagonals(&sym);
        let inv = (0..n).map(|i| 1.0 / pivot(&sym, &lower_end, &upper_start, i)).collect();
        // L's pattern is within A's, so the parts that fit A fit it.
        Factor::with(Cow::Owned(sym), (lower_end, upper_start), inv, modified, false, parts)
    }

    fn with(
        mat: Cow<'a, Csr>,
        (lower_end, upper_start): (Vec<usize>, Vec<usize>),
        inv: Vec<f64>,
        modified: usize,
        scaled: bool,
        parts: Parts,
    ) -> Factor<'a> {
        Factor {
            n: mat.n,
            mat,
            lower_end,
            upper_start,
            inv,
            scaled,
            modified_pivots: modified,
            parts,
        }
    }

    // `sweeps_in_bounds`: the sweeps read z[c] for the columns c of the swept rows, which are
    // columns of a `Csr` and so below n; their callers pass a z of n values.

    /// w_i = (r_i - sum_{j<i} F_ij w_j) / F_ii over `rows`, ascending, into z.
    ///
    /// # Safety
    /// z points at n values; no other thread writes z's entries of `rows` and of the columns
    /// they read, nor reads the entries of `rows`, meanwhile.
    pub(super) unsafe fn forward(&self, rows: std::ops::Range<usize>, r: &[f64], z: *mut f64) {
        let m = &*self.mat;
        for i in rows {
            let (lo, d) = (m.row_start[i], self.lower_end[i]);
            // SAFETY: see `Factor::sweeps_in_bounds` and the contract.
            unsafe {
                let s = r[i] - gather_dot(&m.col[lo..d], &m.val[lo..d], z);
                *z.add(i) = s * self.inv[i];
            }
        }
    }

    /// z_i = (c_i w_i - sum_{j>i} F_ij z_j) / F_ii over `rows`, descending, in place (c_i = F_ii
    /// for Gauss-Seidel, 1 for IC(0)); returns sum r_i z_i over the rows, in that order.
    ///
    /// # Safety
    /// As for [`Factor::forward`].
    pub(super) unsafe fn backward_dot(&self, rows: std::ops::Range<usize>, r: &[f64], z: *mut f64) -> f64 {
        let m = &*self.mat;
        let mut dot = 0.0;
        for i in rows.rev() {
            let (d, hi) = (self.upper_start[i], m.row_start[i + 1]);
            // SAFETY: see `Factor::sweeps_in_bounds` and the contract.
            unsafe {
                let s = gather_dot(&m.col[d..hi], &m.val[d..hi], z);
                let w = *z.add(i);
                let zi = if self.scaled { w - s * self.inv[i] } else { (w - s) * self.inv[i] };
                *z.add(i) = zi;
                dot += r[i] * zi;
            }
        }
        dot
    }

    /// Stored entries of the preconditioner's own rows (None: it sweeps A's).
    pub(super) fn entries(&self) -> Option<usize> {
        match &self.mat {
            Cow::Owned(f) => Some(f.col.len()),
            Cow::Borrowed(_) => None,
        }
    }

    /// z = M^-1 r, node after node (the order of the parallel sweeps, so the same bits).
    pub fn apply(&self, r: &[f64], z: &mut [f64]) {
        check_dims("Factor::apply", ("r", r.len()), ("z", z.len()), "factor", self.n);
        let zp = z.as_mut_ptr();
        // SAFETY: z has n values, and one thread does all.
        unsafe {
            for node in &self.parts.nodes {
                self.forward(node.own.clone(), r, zp);
            }
            for node in self.parts.nodes.iter().rev() {
                self.backward_dot(node.own.clone(), r, zp);
            }
        }
    }
}

/// `parts` if it fits the matrix (see [`Parts::fits`]), else one part.
fn fitted(a: &Csr, parts: &Parts) -> Parts {
    if parts.fits(a) {
        parts.clone()
    } else {
        Parts::whole(a.n)
    }
}

/// Per row, the first entry at or right of the diagonal and the first right of it.
fn diagonals(a: &Csr) -> (Vec<usize>, Vec<usize>) {
    (0..a.n)
        .map(|i| {
            let (lo, hi) = (a.row_start[i], a.row_start[i + 1]);
            match a.col[lo..hi].binary_search(&(i as u32)) {
                Ok(k) => (lo + k, lo + k + 1),
                Err(k) => (lo + k, lo + k),
            }
        })
        .unzip()
}

/// The diagonal entry of row i, 0 where none is stored.
fn pivot(a: &Csr, lower_end: &[usize], upper_start: &[usize], i: usize) -> f64 {
    if upper_start[i] > lower_end[i] {
        a.val[lower_end[i]]
    } else {
        0.0
    }
}

/// L + L^T in rows from the lower factor L (each row's columns < i, then its diagonal).
fn symmetric(n: usize, row_start: &[usize], col: &[u32], val: &[f64]) -> Csr {
    let mut upper = vec![0usize; n + 1];
    for i in 0..n {
        for &c in &col[row_start[i]..row_start[i + 1] - 1] {
            upper[c as usize + 1] += 1;
        }
    }
    for i in 0..n {
        upper[i + 1] += upper[i];
    }
    let mut out_start = Vec::with_capacity(n + 1);
    out_start.push(0);
    for i in 0..n {
        let len = row_start[i + 1] - row_start[i] + upper[i + 1] - upper[i];
        out_start.push(out_start[i] + len);
    }
    let nnz = out_start[n];
    let (mut oc, mut ov) = (vec![0u32; nnz], vec![0.0; nnz]);
    // Lower entries and the diagonal first; the upper ones after, rows k ascending.
    let mut fill: Vec<usize> = (0..n).map(|i| out_start[i] + row_start[i + 1] - row_start[i]).collect();
    for i in 0..n {
        let (lo, hi) = (row_start[i], row_start[i + 1]);
        let o = out_start[i];
        oc[o..o + hi - lo].copy_from_slice(&col[lo..hi]);
        ov[o..o + hi - lo].copy_from_slice(&val[lo..hi]);
        for e in lo..hi - 1 {
            let c = col[e] as usize;
            oc[fill[c]] = i as u32;
            ov[fill[c]] = val[e];
            fill[c] += 1;
        }
    }
    Csr {
        n,
        row_start: out_start,
        col: oc,
        val: ov,
    }
}

/// The preconditioner is IC(0) of A without its couplings weaker than this fraction of the
/// rows' strongest (compensated on the diagonal, see [`Factor::sparsified`]): the factorisation
/// and the triangular solves get much cheaper for somewhat more iterations, less wall time in
/// all (measured in docs/fluid.md, the pressure solver). The tolerance is unchanged.
pub const IC_DROP: f64 = 0.1;
