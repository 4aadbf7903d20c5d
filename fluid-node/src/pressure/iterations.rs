//! The CG iterations as phases of fixed tasks (row chunks, parts of the dissection, chunks of
//! coarse rows) that a [`Crew`] shares out; every sum is per task, the tasks' sums added in
//! task order.

use super::csr::{gather_dot, Csr, DOT_CHUNK};
use super::deflation::Deflation;
use super::factor::Factor;
use super::team::{Crew, MAX_TASKS};
use std::ops::Range;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

/// Coarse rows per task of the coarse right-hand side.
const COARSE_CHUNK: usize = 128;

/// The vectors of the iterations: x, r, z, p, ap of the dimension n, y and g of the coarse
/// level's (0 without one).
pub(super) struct Vectors<'a> {
    pub x: &'a mut [f64],
    pub r: &'a mut [f64],
    pub z: &'a mut [f64],
    pub p: &'a mut [f64],
    pub ap: &'a mut [f64],
    pub y: &'a mut [f64],
    pub g: &'a mut [f64],
}

/// Where the iterations start and when they stop.
pub(super) struct Start {
    /// r . z and the relative residual after the initial guess.
    pub rz: f64,
    pub res: f64,
    pub bnorm: f64,
    pub tol: f64,
    pub max_iter: u32,
}

/// A raw view of a vector that the tasks of a phase write through disjoint ranges.
#[derive(Clone, Copy)]
struct Raw(*mut f64);
// SAFETY: a `Raw` is only a pointer; every access through it is in an `unsafe` block whose
// phase writes each element from one task at most and reads no element another task writes.
unsafe impl Send for Raw {}
// SAFETY: as for Send.
unsafe impl Sync for Raw {}

/// The state of the iterations: the vectors as raw pointers. Made only by
/// [`Iterations::new`], which checks every length: the unchecked accesses rely on it.
pub(super) struct Iterations<'a> {
    a: &'a Csr,
    m: &'a Factor<'a>,
    defl: Option<&'a Deflation>,
    n: usize,
    k: usize,
    x: Raw,
    r: Raw,
    z: Raw,
    p: Raw,
    ap: Raw,
    y: Raw,
    g: Raw,
    /// One partial sum per task (f64 bits), read after the phase.
    sums: Vec<AtomicU64>,
    start: Start,
    _vectors: std::marker::PhantomData<&'a mut [f64]>,
}

impl<'a> Iterations<'a> {
    /// Panics unless the factor, the coarse level and the vectors fit the matrix.
    pub(super) fn new(a: &'a Csr, m: &'a Factor<'a>, defl: Option<&'a Deflation>, v: Vectors<'a>, start: Start) -> Self {
        let (n, k) = (a.n, defl.map_or(0, Deflation::unknowns));
        assert!(m.n == n, "CG: a factor of dimension {} for a matrix of {n}", m.n);
        assert!(defl.is_none_or(|d| d.agg.len() == n), "CG: a coarse level of another dimension");
        for (name, len, want) in [
            ("x", v.x.len(), n),
            ("r", v.r.len(), n),
            ("z", v.z.len(), n),
            ("p", v.p.len(), n),
            ("ap", v.ap.len(), n),
            ("y", v.y.len(), k),
            ("g", v.g.len(), k),
        ] {
            assert!(len == want, "CG: {name} has {len} entries, not {want}");
        }
        let tasks = n.div_ceil(DOT_CHUNK).max(m.parts.nodes.len()).max(k.div_ceil(COARSE_CHUNK));
        assert!(tasks <= MAX_TASKS, "CG: {n} unknowns are too many");
        Iterations {
            a,
            m,
            defl,
            n,
            k,
            x: Raw(v.x.as_mut_ptr()),
            r: Raw(v.r.as_mut_ptr()),
            z: Raw(v.z.as_mut_ptr()),
            p: Raw(v.p.as_mut_ptr()),
            ap: Raw(v.ap.as_mut_ptr()),
            y: Raw(v.y.as_mut_ptr()),
            g: Raw(v.g.as_mut_ptr()),
            sums: (0..tasks).map(|_| AtomicU64::new(0)).collect(),
            start,
            _vectors: std::marker::PhantomData,
        }
    }

    fn rows(&self, t: usize) -> Range<usize> {
        t * DOT_CHUNK..((t + 1) * DOT_CHUNK).min(self.n)
    }

    fn chunks(&self) -> usize {
        self.n.div_ceil(DOT_CHUNK)
    }

    fn put(&self, t: usize, v: f64) {
        self.sums[t].store(v.to_bits(), Relaxed);
    }

    /// The sum of the first `tasks` partial sums, in task order (the crew's completion count
    /// orders their stores before this).
    fn total(&self, tasks: usize) -> f64 {
        self.sums[..tasks].iter().map(|s| f64::from_bits(s.load(Relaxed))).sum()
    }

    /// The vector behind `v`, to read in a phase that does not write it.
    ///
    /// # Safety
    /// No task writes `v` while the slice is used.
    unsafe fn view(&self, v: Raw, len: usize) -> &[f64] {
        // SAFETY: `new` checked that v points at len values; the caller's contract.
        unsafe { std::slice::from_raw_parts(v.0 as *const f64, len) }
    }

    /// The CG iterations: (iterations, residual, converged).
    pub(super) fn run(&self, crew: &Crew) -> (u32, f64, bool) {
        let (a, m, n, k) = (self.a, self.m, self.n, self.k);
        let (mut rz, mut res) = (self.start.rz, self.start.res);
        let mut mu = vec![0.0; k];
        let chunks = self.chunks();
        let nodes = &m.parts.nodes;
        for it in 1..=self.start.max_iter {
            // ap = A p, with p . ap.
            crew.run(chunks, &|t| {
                // SAFETY: p is only read in this phase; ap is written on this task's rows only.
                let pr = unsafe { self.view(self.p, n) };
                let mut s = 0.0;
                for i in self.rows(t) {
                    let e = a.row(i);
                    // SAFETY: a's columns are below n = p.len().
                    let v = unsafe { gather_dot(&a.col[e.clone()], &a.val[e], pr.as_ptr()) };
                    // SAFETY: i < n, on this task's rows.
                    unsafe { *self.ap.0.add(i) = v };
                    s += pr[i] * v;
                }
                self.put(t, s);
            });
            let pap = self.total(chunks);
            if pap.is_nan() || pap <= 0.0 {
                return (it, res, false);
            }
            let alpha = rz / pap;
            // x += alpha p, r -= alpha ap, with r . r.
            crew.run(chunks, &|t| {
                let mut s = 0.0;
                for i in self.rows(t) {
                    // SAFETY: i < n on this task's rows, where alone x and r are touched; p and
                    // ap are only read.
                    unsafe {
                        let ri = *self.r.0.add(i) - alpha * *self.ap.0.add(i);
                        *self.x.0.add(i) += alpha * *self.p.0.add(i);
                        *self.r.0.add(i) = ri;
                        s += ri * ri;
                    }
                }
                self.put(t, s);
            });
            res = self.total(chunks).sqrt() / self.start.bnorm;
            if res <= self.start.tol {
                return (it, res, true);
            }
            // z = M^-1 r with r . z: the heights of the dissection upwards, then downwards.
            // SAFETY: r is only read until the next iteration's second phase.
            let r = unsafe { self.view(self.r, n) };
            for level in &m.parts.levels {
                crew.run(level.len(), &|t| {
                    // SAFETY: the nodes of one height have disjoint subtrees; a node's forward
                    // rows read only its subtree (done at lower heights, or its own earlier
                    // rows) and write only its own rows.
                    unsafe { m.forward(nodes[level.start + t].own.clone(), r, self.z.0) };
                });
            }
            for level in m.parts.levels.iter().rev() {
                crew.run(level.len(), &|t| {
                    let v = level.start + t;
                    // SAFETY: as forward; backward rows read their own later rows and their
                    // ancestors' (done at greater heights).
                    let s = unsafe { m.backward_dot(nodes[v].own.clone(), r, self.z.0) };
                    self.put(v, s);
                });
            }
            let rz_new = self.total(nodes.len());
            let Some(d) = self.defl else {
                let beta = rz_new / rz;
                rz = rz_new;
                // p = z + beta p.
                crew.run(chunks, &|t| {
                    for i in self.rows(t) {
                        // SAFETY: i < n on this task's rows, where alone p is touched; z is only
                        // read.
                        unsafe { *self.p.0.add(i) = *self.z.0.add(i) + beta * *self.p.0.add(i) };
                    }
                });
                continue;
            };
            // The coarse correction: z += Z mu with mu = E^-1 (Z^T r - (AZ)^T z), i.e. z = P^T
            // M^-1 r + Q r (the "A-DEF2" form: unlike projecting p alone, it also takes back
            // what rounding leaks into span(Z), which matters when A is near-singular); then
            // p = z + beta p.
            let coarse_tasks = k.div_ceil(COARSE_CHUNK);
            crew.run(coarse_tasks, &|t| {
                let rows = t * COARSE_CHUNK..((t + 1) * COARSE_CHUNK).min(k);
                let (lo, len) = (rows.start, rows.len());
                // SAFETY: rows lo..lo + len of y and g (length k, checked by `new`) are this
                // task's; r and z are only read.
                let (ys, gs, zr) = unsafe {
                    (
                        std::slice::from_raw_parts_mut(self.y.0.add(lo), len),
                        std::slice::from_raw_parts_mut(self.g.0.add(lo), len),
                        self.view(self.z, n),
                    )
                };
                d.coarse_rhs(rows, r, zr, gs, ys);
            });
            // SAFETY: no phase runs until the next coarse one: y and g are only read here.
            let (yv, gv) = unsafe { (self.view(self.y, k), self.view(self.g, k)) };
            mu.copy_from_slice(yv);
            d.coarse_solve(&mut mu);
            // r . (z + Z mu) = r . z + (Z^T r) . mu.
            let rz_new = rz_new + gv.iter().zip(&mu).map(|(u, v)| u * v).sum::<f64>();
            let beta = rz_new / rz;
            rz = rz_new;
            crew.run(chunks, &|t| {
                for i in self.rows(t) {
                    let c = d.agg[i] as usize;
                    // SAFETY: i < n on this task's rows, where alone p is touched; z is only read.
                    unsafe { *self.p.0.add(i) = *self.z.0.add(i) + mu[c] + beta * *self.p.0.add(i) };
                }
            });
        }
        (self.start.max_iter, res, false)
    }
}
