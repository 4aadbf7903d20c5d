//! The CG iterations as two lanes with fixed shares of the work, met at a spin barrier.

use super::csr::{row_dot, Csr};
use super::deflation::Deflation;
use super::factor::Factor;

/// A raw view of a vector that disjoint chunks write through.
#[derive(Clone, Copy)]
pub(super) struct Out(pub(super) *mut f64);
unsafe impl Send for Out {}
unsafe impl Sync for Out {}

impl Out {
    /// # Safety
    /// Callers write each index from one chunk only, and nothing else reads it meanwhile.
    #[inline]
    pub(super) unsafe fn set(self, i: usize, v: f64) {
        unsafe { *self.0.add(i) = v };
    }
}

/// A sense-reversing barrier of two lanes that spins (yielding after a while).
#[derive(Default)]
pub(super) struct SpinBarrier {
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
pub(super) struct Slot(pub(super) std::cell::UnsafeCell<f64>);
unsafe impl Sync for Slot {}

/// The state the CG lanes share (vectors written through disjoint ranges between barriers).
pub(super) struct Lanes<'a> {
    pub(super) a: &'a Csr,
    pub(super) m: &'a Factor,
    /// The coarse level, if the directions are deflated.
    pub(super) defl: Option<&'a Deflation>,
    pub(super) n: usize,
    pub(super) x: Out,
    pub(super) r: Out,
    pub(super) z: Out,
    pub(super) p: Out,
    pub(super) ap: Out,
    /// Z^T r - (AZ)^T z and Z^T r (see [`Deflation::coarse_rhs`]).
    pub(super) y: Out,
    pub(super) g: Out,
    /// [phase][lane] partial sums: p.Ap, r.r, r.z (separator, part 0, part 1).
    pub(super) partial: [Slot; 7],
    pub(super) barrier: SpinBarrier,
    pub(super) rz0: f64,
    pub(super) res0: f64,
    pub(super) bnorm: f64,
    pub(super) tol: f64,
    pub(super) max_iter: u32,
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
    pub(super) fn run(&self, lane: Option<usize>) -> (u32, f64, bool) {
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
