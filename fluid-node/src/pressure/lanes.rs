//! The CG iterations as two lanes with fixed shares of the work, met at a barrier that spins
//! briefly, then sleeps.

use super::csr::{row_dot, Csr};
use super::deflation::Deflation;
use super::factor::Factor;

/// A raw view of a vector that disjoint chunks write through.
#[derive(Clone, Copy)]
pub(super) struct Out(pub(super) *mut f64);
// SAFETY: an `Out` is only a pointer; every access through it is an `unsafe` call whose
// caller guarantees the index is in bounds and that no other thread reads or writes that
// element meanwhile.
unsafe impl Send for Out {}
// SAFETY: as for Send.
unsafe impl Sync for Out {}

impl Out {
    /// # Safety
    /// `i` is within the vector, each index is written from one chunk only, and nothing else
    /// reads it meanwhile.
    #[inline]
    pub(super) unsafe fn set(self, i: usize, v: f64) {
        // SAFETY: the caller's contract.
        unsafe { *self.0.add(i) = v };
    }
}

/// The vectors the lanes work on: x, r, z, p, ap of the dimension n, y and g of the coarse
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

/// A barrier of two lanes: the first to arrive spins for a few microseconds (a CG phase is
/// that short when both lanes run), then sleeps until the other arrives. Spinning alone would
/// burn the CPU the late lane needs on a busy machine, where it may not be running at all.
#[derive(Default)]
pub(super) struct SpinBarrier {
    count: std::sync::atomic::AtomicUsize,
    generation: std::sync::atomic::AtomicUsize,
    /// Lanes asleep on `wake` (under `lock`), or about to be. A count, not a flag: a lane
    /// just woken from one barrier may still be counted when the other falls asleep at the next.
    sleepers: std::sync::atomic::AtomicUsize,
    lock: std::sync::Mutex<()>,
    wake: std::sync::Condvar,
}

/// Spins before a lane sleeps at the barrier: about 10-20 us.
const SPINS: u32 = 2048;

impl SpinBarrier {
    fn wait(&self) {
        use std::sync::atomic::Ordering::{AcqRel, Acquire, Relaxed, SeqCst};
        let g = self.generation.load(Acquire);
        if self.count.fetch_add(1, AcqRel) + 1 == 2 {
            self.count.store(0, Relaxed);
            // SeqCst with the sleeper's count and its load of `generation`: either it sees the
            // new generation, or this sees it counted and wakes it.
            self.generation.fetch_add(1, SeqCst);
            if self.sleepers.load(SeqCst) > 0 {
                let _held = self.lock.lock().unwrap_or_else(|e| e.into_inner());
                self.wake.notify_all();
            }
            return;
        }
        for _ in 0..SPINS {
            if self.generation.load(Acquire) != g {
                return;
            }
            std::hint::spin_loop();
        }
        let mut held = self.lock.lock().unwrap_or_else(|e| e.into_inner());
        self.sleepers.fetch_add(1, SeqCst);
        while self.generation.load(SeqCst) == g {
            held = self.wake.wait(held).unwrap_or_else(|e| e.into_inner());
        }
        self.sleepers.fetch_sub(1, SeqCst);
    }
}

/// A partial sum one lane writes and both read after a barrier.
struct Slot(std::cell::UnsafeCell<f64>);
// SAFETY: a slot is written by one lane between two barriers and read only after the next
// one (see `Lanes::set` and `Lanes::get`), so no access races.
unsafe impl Sync for Slot {}

/// The state the CG lanes share: the vectors as raw pointers, written through disjoint ranges
/// between barriers. Made only by [`Lanes::new`], which checks every length: the unchecked
/// accesses in [`Lanes::run`] rely on it.
pub(super) struct Lanes<'a> {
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
    /// The vectors behind the pointers, borrowed for as long as the lanes live.
    _vectors: std::marker::PhantomData<&'a mut [f64]>,
}

impl<'a> Lanes<'a> {
    /// Panics unless the factor, the coarse level and the vectors fit the matrix.
    pub(super) fn new(a: &'a Csr, m: &'a Factor, defl: Option<&'a Deflation>, v: Vectors<'a>, start: Start) -> Self {
        let (n, k) = (a.n, defl.map_or(0, Deflation::unknowns));
        let [n0, n1] = m.split;
        assert!(m.n == n && n0 + n1 <= n, "CG lanes: a factor of dimension {} for a matrix of {n}", m.n);
        assert!(defl.is_none_or(|d| d.agg.len() == n), "CG lanes: a coarse level of another dimension");
        for (name, len, want) in [
            ("x", v.x.len(), n),
            ("r", v.r.len(), n),
            ("z", v.z.len(), n),
            ("p", v.p.len(), n),
            ("ap", v.ap.len(), n),
            ("y", v.y.len(), k),
            ("g", v.g.len(), k),
        ] {
            assert!(len == want, "CG lanes: {name} has {len} entries, not {want}");
        }
        Lanes {
            a,
            m,
            defl,
            n,
            x: Out(v.x.as_mut_ptr()),
            r: Out(v.r.as_mut_ptr()),
            z: Out(v.z.as_mut_ptr()),
            p: Out(v.p.as_mut_ptr()),
            ap: Out(v.ap.as_mut_ptr()),
            y: Out(v.y.as_mut_ptr()),
            g: Out(v.g.as_mut_ptr()),
            partial: std::array::from_fn(|_| Slot(std::cell::UnsafeCell::new(0.0))),
            barrier: SpinBarrier::default(),
            rz0: start.rz,
            res0: start.res,
            bnorm: start.bnorm,
            tol: start.tol,
            max_iter: start.max_iter,
            _vectors: std::marker::PhantomData,
        }
    }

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
        // The phases below share the vectors by raw pointers. Their lengths were checked by
        // `new`; within a phase (between two barriers, or one lane after the other on one
        // thread) a vector is either only read, by both lanes, or written by one lane on its
        // own rows, and read by the other only after the next barrier.
        // SAFETY: `o` points at n initialised values (checked by `new`) and `vec` is taken only
        // of a vector that no lane writes in the phase that reads it.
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
                    // SAFETY: i < n is in this lane's rows; ap is not read in this phase.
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
                    // SAFETY: i < n is in this lane's rows: x and r are read and written only
                    // there in this phase.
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
            // SAFETY: the two parts 0..n0 and n0..n0 + n1 of z (within n, checked by `new`)
            // are disjoint, each lane takes its own, and z is not read otherwise in the phase.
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
                    // SAFETY: lane 1 does nothing in this phase: lane 0 has z to itself.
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
                        // SAFETY: i < n is in this lane's rows, where alone p is touched.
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
                // SAFETY: rows lo..lo + len of y and g (length k, checked by `new`) are this
                // lane's half of the coarse rows, disjoint from the other's.
                let ys = unsafe { std::slice::from_raw_parts_mut(self.y.0.add(lo), len) };
                // SAFETY: as for y.
                let gs = unsafe { std::slice::from_raw_parts_mut(self.g.0.add(lo), len) };
                d.coarse_rhs(rows, vec(self.r), vec(self.z), gs, ys);
            });
            // SAFETY: y and g have k values and are only read until the next coarse phase,
            // after a barrier.
            mu.copy_from_slice(unsafe { std::slice::from_raw_parts(self.y.0 as *const f64, k) });
            d.coarse_solve(&mut mu);
            // SAFETY: as for y.
            let g = unsafe { std::slice::from_raw_parts(self.g.0 as *const f64, k) };
            // r . (z + Z mu) = r . z + (Z^T r) . mu.
            let rz_new = rz_new + g.iter().zip(&mu).map(|(u, v)| u * v).sum::<f64>();
            let beta = rz_new / rz;
            rz = rz_new;
            self.phase(lane, |l| {
                let zr = vec(self.z);
                for i in self.rows(l) {
                    let c = d.agg[i] as usize;
                    // SAFETY: i < n is in this lane's rows, where alone p is touched.
                    unsafe { self.p.set(i, zr[i] + mu[c] + beta * *self.p.0.add(i)) };
                }
            });
        }
        (self.max_iter, res, false)
    }
}

#[cfg(test)]
mod tests {
    use super::SpinBarrier;
    use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
    use std::sync::{mpsc, Arc};
    use std::time::Duration;

    /// Two lanes pass 20 000 barriers, one of them often late (so the other falls asleep, and
    /// wakes while the late one is already at the next barrier): no lane passes a barrier
    /// before the other reached it, and none sleeps forever (a watchdog bounds the wait).
    #[test]
    fn two_lanes_meet_at_every_barrier_whoever_is_late() {
        const ROUNDS: u64 = 20_000;
        let barrier = Arc::new(SpinBarrier::default());
        let reached = Arc::new([AtomicU64::new(0), AtomicU64::new(0)]);
        let (done, finished) = mpsc::channel();
        for lane in 0..2 {
            let (barrier, reached, done) = (barrier.clone(), reached.clone(), done.clone());
            std::thread::spawn(move || {
                for round in 1..=ROUNDS {
                    if (round + lane as u64).is_multiple_of(7) {
                        std::thread::sleep(Duration::from_micros(50));
                    }
                    reached[lane].store(round, Relaxed);
                    barrier.wait();
                    let other = reached[1 - lane].load(Relaxed);
                    assert!(other >= round, "lane {lane} passed barrier {round} before lane {} reached it", 1 - lane);
                    barrier.wait();
                }
                done.send(lane).unwrap();
            });
        }
        for _ in 0..2 {
            let lane = finished.recv_timeout(Duration::from_secs(120));
            assert!(lane.is_ok(), "a lane is stuck at a barrier (a lost wake-up)");
        }
    }
}
