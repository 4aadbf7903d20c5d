//! Subdomain deflation for the pressure CG: the coarse level of a two-level preconditioner.
//!
//! IC(0) or Gauss-Seidel damps the short waves of the error well but the long ones slowly, so its iterations
//! double each time the spacing halves. Deflation removes the long waves exactly: the unknowns
//! are grouped into small aggregates (a few dozen neighbouring particles, built greedily in
//! index order from the strong couplings of A, as in aggregation AMG), Z holds one
//! piecewise-constant vector per aggregate, and the preconditioned residual gets the coarse
//! correction z = P^T M^-1 r + Q r, Q = Z E^-1 Z^T, P^T = I - Q A, with the coarse matrix
//! E = Z^T A Z solved exactly: the "A-DEF2" two-level preconditioner of Tang, Nabben, Vuik &
//! Erlangga (2009). Started from x0 + Q (b - A x0) it is equivalent to CG with the SPD balancing
//! preconditioner P^T M^-1 P + Q, and unlike the plain deflation of the directions (Saad et al.
//! 2000) it does not let rounding build up in span(Z), which made CG diverge on the nearly
//! singular matrix of a sealed (periodic) box. With aggregates of a fixed number of particles
//! the iteration count no longer grows with the resolution; E has one row per aggregate and is
//! factorised by an envelope Cholesky in reverse Cuthill-McKee order (its band is about the
//! domain's width in aggregates), which stays cheap up to ~1e5 unknowns.
//!
//! Everything here is sequential or split in fixed ranges, so it is the same on any number of
//! threads.

use super::csr::{max2, row_dot, Csr, CsrError};
use rayon::prelude::*;

/// Rows per parallel task of the set-up.
const ROWS: usize = 1024;

/// A coupling a_ij is strong if |a_ij| >= theta max(m_i, m_j), m_i the largest off-diagonal
/// magnitude of row i; aggregates are a particle and its strong neighbours. With the MPS
/// Laplacian weight re/r - 1 (re = 4 spacings) 0.25 takes pairs closer than ~2.3 spacings:
/// aggregates of ~25 particles. Stronger thresholds make smaller aggregates, more of them, and
/// the coarse Cholesky costs ~k^2 for k aggregates in 2-D (see docs/fluid.md).
pub const STRENGTH: f64 = 0.25;

const NONE: u32 = u32::MAX;

/// The coarse level: aggregates, (AZ)^T and the Cholesky factor of E = Z^T A Z.
#[derive(Debug, Clone)]
pub struct Deflation {
    /// Aggregate (coarse unknown) of each fine unknown, in the coarse factor's order.
    pub(crate) agg: Vec<u32>,
    /// The unknowns of aggregate c: members[members_start[c]..members_start[c + 1]], in order.
    members_start: Vec<usize>,
    members: Vec<u32>,
    /// Coarse rows of (AZ)^T: row c lists the unknowns i with (AZ)_ic = sum_{j in c} a_ij != 0.
    azt_start: Vec<usize>,
    azt_col: Vec<u32>,
    azt_val: Vec<f64>,
    chol: Envelope,
}

impl Deflation {
    /// The coarse level of A, or None if there is nothing to deflate or E is not positive
    /// definite to rounding (then the one-level preconditioner is used alone).
    ///
    /// `max_off[i]`: the largest off-diagonal magnitude of row i (see [`super::max_off`]).
    pub fn new(a: &Csr, theta: f64, max_off: &[f64]) -> Option<Deflation> {
        let (agg0, k) = aggregate(a, theta, max_off);
        if k == 0 {
            return None;
        }
        let az = az_rows(a, &agg0, k);
        // E's columns are aggregates, below k: it cannot be malformed, and if it were, the
        // one-level preconditioner would serve alone.
        let e = coarse_matrix(&az, &group(&agg0, k), k).ok()?;
        let perm = rcm(&e);
        let agg: Vec<u32> = agg0.iter().map(|&c| perm[c as usize]).collect();
        let chol = Envelope::factor(&e, &perm)?;
        // Transpose AZ (renumbered) into coarse rows, each in increasing unknown order.
        let mut count = vec![0usize; k + 1];
        for &c in &az.col {
            count[perm[c as usize] as usize + 1] += 1;
        }
        for c in 0..k {
            count[c + 1] += count[c];
        }
        let azt_start = count.clone();
        let mut azt_col = vec![0u32; az.col.len()];
        let mut azt_val = vec![0.0; az.col.len()];
        for i in 0..a.n() {
            for e in az.row(i) {
                let c = perm[az.col[e] as usize] as usize;
                azt_col[count[c]] = i as u32;
                azt_val[count[c]] = az.val[e];
                count[c] += 1;
            }
        }
        let (members_start, members) = group(&agg, k);
        Some(Deflation {
            agg,
            members_start,
            members,
            azt_start,
            azt_col,
            azt_val,
            chol,
        })
    }

    /// The bytes [`Deflation::coarse_rhs`] reads over all coarse rows: (AZ)^T, the members, r
    /// and z.
    pub(crate) fn rhs_bytes(&self) -> f64 {
        12.0 * self.azt_col.len() as f64 + 4.0 * self.members.len() as f64 + 16.0 * self.agg.len() as f64
    }

    /// Coarse unknowns.
    pub fn unknowns(&self) -> usize {
        self.chol.first.len()
    }

    /// For the coarse rows `rows` (outputs indexed from rows.start): g = Z^T r and
    /// y = Z^T r - (AZ)^T z, the right-hand side of the coarse correction of z = M^-1 r.
    pub(crate) fn coarse_rhs(&self, rows: std::ops::Range<usize>, r: &[f64], z: &[f64], g: &mut [f64], y: &mut [f64]) {
        let lo = rows.start;
        for c in rows {
            let gc: f64 = self.members[self.members_start[c]..self.members_start[c + 1]]
                .iter()
                .map(|&i| r[i as usize])
                .sum();
            let (s, e) = (self.azt_start[c], self.azt_start[c + 1]);
            g[c - lo] = gc;
            y[c - lo] = gc - row_dot(&self.azt_col[s..e], &self.azt_val[s..e], z);
        }
    }

    /// y = E^-1 y in place.
    pub(crate) fn coarse_solve(&self, y: &mut [f64]) {
        self.chol.solve(y);
    }

    /// y = Z^T v (aggregate sums).
    pub(crate) fn restrict(&self, v: &[f64], y: &mut [f64]) {
        for (c, yc) in y.iter_mut().enumerate() {
            *yc = self.members[self.members_start[c]..self.members_start[c + 1]]
                .iter()
                .map(|&i| v[i as usize])
                .sum();
        }
    }
}

/// The unknowns of each aggregate, in increasing order: (start of each aggregate, members).
fn group(agg: &[u32], k: usize) -> (Vec<usize>, Vec<u32>) {
    let mut start = vec![0usize; k + 1];
    for &c in agg {
        start[c as usize + 1] += 1;
    }
    for c in 0..k {
        start[c + 1] += start[c];
    }
    let mut fill = start.clone();
    let mut members = vec![0u32; agg.len()];
    for (i, &c) in agg.iter().enumerate() {
        members[fill[c as usize]] = i as u32;
        fill[c as usize] += 1;
    }
    (start, members)
}

/// Greedy aggregation in index order (unknowns are in cell order, so aggregates are compact):
/// a particle whose strong neighbours are all free starts an aggregate with them; then each
/// free particle joins the aggregate it is most strongly coupled to; what is left (no
/// aggregated strong neighbour) starts aggregates with its free strong neighbours. Returns the
/// aggregate of each unknown and their number.
fn aggregate(a: &Csr, theta: f64, max_off: &[f64]) -> (Vec<u32>, usize) {
    let n = a.n();
    let strong = |i: usize| {
        let max_i = max_off[i];
        let (cols, vals) = (a.cols(), a.vals());
        a.row(i).filter_map(move |e| {
            let j = cols[e] as usize;
            (j != i && vals[e].abs() >= theta * max2(max_i, max_off[j]) && vals[e] != 0.0)
                .then_some((j, e))
        })
    };
    let mut agg = vec![NONE; n];
    let mut k = 0u32;
    for i in 0..n {
        if agg[i] == NONE && strong(i).all(|(j, _)| agg[j] == NONE) {
            agg[i] = k;
            for (j, _) in strong(i) {
                agg[j] = k;
            }
            k += 1;
        }
    }
    // Join the strongest neighbouring aggregate of the first pass (a function of the first
    // pass only, so parallel).
    let first = &agg;
    let mut agg: Vec<u32> = (0..n)
        .into_par_iter()
        .with_min_len(ROWS)
        .map(|i| {
            if first[i] != NONE {
                return first[i];
            }
            let mut best = (0.0, NONE);
            for (j, e) in strong(i) {
                if first[j] != NONE && a.vals()[e].abs() > best.0 {
                    best = (a.vals()[e].abs(), first[j]);
                }
            }
            best.1
        })
        .collect();
    for i in 0..n {
        if agg[i] == NONE {
            agg[i] = k;
            for (j, _) in strong(i) {
                if agg[j] == NONE {
                    agg[j] = k;
                }
            }
            k += 1;
        }
    }
    (agg, k as usize)
}

/// The rows of AZ (n x k): row i lists (c, sum_{j in c} a_ij), c in order of first
/// appearance (so not a [`Csr`], whose columns are sorted and square).
struct AzRows {
    row_start: Vec<usize>,
    col: Vec<u32>,
    val: Vec<f64>,
}

impl AzRows {
    fn row(&self, i: usize) -> std::ops::Range<usize> {
        self.row_start[i]..self.row_start[i + 1]
    }
}

/// The rows of AZ, by fixed chunks of rows in parallel.
fn az_rows(a: &Csr, agg: &[u32], k: usize) -> AzRows {
    let chunks = a.n().div_ceil(ROWS);
    let (cols, vals) = (a.cols(), a.vals());
    let parts: Vec<(Vec<usize>, Vec<u32>, Vec<f64>)> = (0..chunks)
        .into_par_iter()
        .map(|ch| {
            let rows = ch * ROWS..((ch + 1) * ROWS).min(a.n());
            let mut at = vec![NONE; k];
            let (mut len, mut col, mut val) = (Vec::with_capacity(rows.len()), Vec::new(), Vec::new());
            for i in rows {
                let base = col.len();
                // Runs of columns in one aggregate (common: both are in cell order) are summed
                // in a register first, which keeps the scatter's store-load chain short.
                let std::ops::Range { start: mut e, end: hi } = a.row(i);
                while e < hi {
                    let c = agg[cols[e] as usize];
                    let mut s = vals[e];
                    e += 1;
                    while e < hi && agg[cols[e] as usize] == c {
                        s += vals[e];
                        e += 1;
                    }
                    let c = c as usize;
                    if at[c] == NONE {
                        at[c] = (col.len() - base) as u32;
                        col.push(c as u32);
                        val.push(s);
                    } else {
                        val[base + at[c] as usize] += s;
                    }
                }
                for &c in &col[base..] {
                    at[c as usize] = NONE;
                }
                len.push(col.len() - base);
            }
            (len, col, val)
        })
        .collect();
    let nnz = parts.iter().map(|p| p.1.len()).sum();
    let mut out = AzRows {
        row_start: Vec::with_capacity(a.n() + 1),
        col: Vec::with_capacity(nnz),
        val: Vec::with_capacity(nnz),
    };
    out.row_start.push(0);
    for (len, col, val) in parts {
        let mut end = out.col.len();
        for l in len {
            end += l;
            out.row_start.push(end);
        }
        out.col.extend_from_slice(&col);
        out.val.extend_from_slice(&val);
    }
    out
}

/// E = Z^T A Z (k x k, both triangles, columns sorted), summed over each aggregate's members
/// (see [`group`]) in index order.
fn coarse_matrix(
    az: &AzRows,
    (members_start, members): &(Vec<usize>, Vec<u32>),
    k: usize,
) -> Result<Csr, CsrError> {
    let mut acc = vec![0.0; k];
    let mut seen = vec![false; k];
    let mut rows = Vec::with_capacity(k);
    let mut touched: Vec<u32> = Vec::new();
    for c in 0..k {
        touched.clear();
        for &i in &members[members_start[c]..members_start[c + 1]] {
            let i = i as usize;
            for e in az.row(i) {
                let d = az.col[e] as usize;
                if !seen[d] {
                    seen[d] = true;
                    touched.push(d as u32);
                }
                acc[d] += az.val[e];
            }
        }
        let row: Vec<(u32, f64)> = touched.iter().map(|&d| (d, acc[d as usize])).collect();
        for &d in &touched {
            seen[d as usize] = false;
            acc[d as usize] = 0.0;
        }
        rows.push(row);
    }
    Csr::from_rows(rows)
}

/// Reverse Cuthill-McKee order of E's graph (new index of each row): each component from a
/// pseudo-peripheral start (the lowest-degree row, then the lowest-degree row of its last BFS
/// level), neighbours by degree then index.
fn rcm(e: &Csr) -> Vec<u32> {
    let k = e.n();
    let degree = |i: usize| e.row(i).len();
    let mut placed = vec![false; k];
    let mut order: Vec<u32> = Vec::with_capacity(k);
    let mut by_degree: Vec<u32> = (0..k as u32).collect();
    by_degree.sort_by_key(|&i| (degree(i as usize), i));
    let mut level = vec![NONE; k];
    let mut nbrs: Vec<u32> = Vec::new();
    // BFS from s over the unplaced rows, appending to `order` if `keep`; returns the
    // lowest-degree row of the last level.
    let mut bfs = |s: usize, keep: bool, placed: &mut Vec<bool>, order: &mut Vec<u32>| -> usize {
        let mut queue: Vec<u32> = vec![s as u32];
        level[s] = 0;
        let mut head = 0;
        while head < queue.len() {
            let i = queue[head] as usize;
            head += 1;
            nbrs.clear();
            for q in e.row(i) {
                let j = e.cols()[q] as usize;
                if level[j] == NONE && !placed[j] {
                    level[j] = level[i] + 1;
                    nbrs.push(j as u32);
                }
            }
            nbrs.sort_by_key(|&j| (degree(j as usize), j));
            queue.extend_from_slice(&nbrs);
        }
        let last = level[*queue.last().unwrap_or(&(s as u32)) as usize];
        let far = queue
            .iter()
            .filter(|&&j| level[j as usize] == last)
            .min_by_key(|&&j| (degree(j as usize), j))
            .copied()
            .unwrap_or(s as u32);
        for &j in &queue {
            level[j as usize] = NONE;
            if keep {
                placed[j as usize] = true;
            }
        }
        if keep {
            order.extend_from_slice(&queue);
        }
        far as usize
    };
    for &s in &by_degree {
        if !placed[s as usize] {
            let far = bfs(s as usize, false, &mut placed, &mut order);
            bfs(far, true, &mut placed, &mut order);
        }
    }
    let mut new_of = vec![0u32; k];
    for (p, &i) in order.iter().rev().enumerate() {
        new_of[i as usize] = p as u32;
    }
    new_of
}

/// A Cholesky factor in envelope (skyline) storage: row i holds columns first[i]..=i.
#[derive(Debug, Clone)]
struct Envelope {
    first: Vec<usize>,
    start: Vec<usize>,
    val: Vec<f64>,
}

impl Envelope {
    /// L L^T = E renumbered by `perm` (row i of E is row perm[i] of the factor); None if a
    /// pivot is not positive (E not positive definite to rounding).
    fn factor(e: &Csr, perm: &[u32]) -> Option<Envelope> {
        let k = e.n();
        let mut first: Vec<usize> = (0..k).collect();
        for i in 0..k {
            let pi = perm[i] as usize;
            for q in e.row(i) {
                let pj = perm[e.cols()[q] as usize] as usize;
                first[pi] = first[pi].min(pj);
            }
        }
        let mut start = Vec::with_capacity(k + 1);
        start.push(0);
        for (i, &f) in first.iter().enumerate() {
            start.push(start[i] + i + 1 - f);
        }
        let mut val = vec![0.0; start[k]];
        // The lower triangle of E, renumbered.
        for i in 0..k {
            let pi = perm[i] as usize;
            for q in e.row(i) {
                let pj = perm[e.cols()[q] as usize] as usize;
                if pj <= pi {
                    val[start[pi] + pj - first[pi]] = e.vals()[q];
                }
            }
        }
        for i in 0..k {
            let (fi, si) = (first[i], start[i]);
            for j in fi..=i {
                let (fj, sj) = (first[j], start[j]);
                let m0 = fi.max(fj);
                let mut s = val[si + j - fi];
                for m in m0..j {
                    s -= val[si + m - fi] * val[sj + m - fj];
                }
                if j < i {
                    val[si + j - fi] = s / val[sj + j - fj];
                } else {
                    if !(s > 1e-12 * val[si + i - fi] && s.is_finite()) {
                        return None;
                    }
                    val[si + i - fi] = s.sqrt();
                }
            }
        }
        Some(Envelope { first, start, val })
    }

    /// y = (L L^T)^-1 y in place.
    fn solve(&self, y: &mut [f64]) {
        let k = self.first.len();
        for i in 0..k {
            let (f, s) = (self.first[i], self.start[i]);
            let row = &self.val[s..s + i - f];
            let mut t = y[i];
            for (l, yj) in row.iter().zip(&y[f..i]) {
                t -= l * yj;
            }
            y[i] = t / self.val[s + i - f];
        }
        for i in (0..k).rev() {
            let (f, s) = (self.first[i], self.start[i]);
            let yi = y[i] / self.val[s + i - f];
            y[i] = yi;
            for (l, yj) in self.val[s..s + i - f].iter().zip(&mut y[f..i]) {
                *yj -= l * yi;
            }
        }
    }
}
