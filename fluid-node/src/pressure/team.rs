//! A team for the CG's phases: the calling thread and up to `workers - 1` helpers from the
//! rayon pool share each phase's fixed tasks, claimed one by one. Nobody waits for a given
//! helper: a helper that is not running (descheduled on a busy machine, or never started
//! because the pool is busy) only leaves its share to the others, and the caller does every
//! task that nobody else takes, so the solve cannot deadlock inside a pool thread. The caller
//! waits only for tasks already taken; waits spin briefly, then sleep.

use std::sync::atomic::AtomicU64;
use std::sync::atomic::Ordering::{AcqRel, Acquire, Relaxed, SeqCst};
use std::sync::{Condvar, Mutex};

/// Spins before a waiting thread sleeps: about 10-20 us, a phase's length at the sizes where
/// the team has helpers.
const SPINS: u32 = 2048;

/// A place to sleep until a condition holds, and to be woken when it may.
#[derive(Default)]
struct Signal {
    /// Threads asleep on `cv` (under `lock`), or about to be.
    sleepers: std::sync::atomic::AtomicUsize,
    lock: Mutex<()>,
    cv: Condvar,
}

impl Signal {
    /// Return once `ready()` holds: spin, then sleep. `ready` must read with SeqCst what the
    /// waker changes before [`Signal::wake`].
    fn wait_until(&self, ready: impl Fn() -> bool) {
        for _ in 0..SPINS {
            if ready() {
                return;
            }
            std::hint::spin_loop();
        }
        let mut held = self.lock.lock().unwrap_or_else(|e| e.into_inner());
        self.sleepers.fetch_add(1, SeqCst);
        // SeqCst with the waker's change and its load of `sleepers`: either this sees the
        // change, or the waker sees this counted and notifies under the lock.
        while !ready() {
            held = self.cv.wait(held).unwrap_or_else(|e| e.into_inner());
        }
        self.sleepers.fetch_sub(1, SeqCst);
    }

    fn wake(&self) {
        if self.sleepers.load(SeqCst) > 0 {
            let _held = self.lock.lock().unwrap_or_else(|e| e.into_inner());
            self.cv.notify_all();
        }
    }
}

/// The phase word: epoch (32 bits) | tasks (16) | next task to claim (16).
fn pack(epoch: u64, tasks: u64, next: u64) -> u64 {
    (epoch << 32) | (tasks << 16) | next
}

fn unpack(s: u64) -> (u64, u64, u64) {
    (s >> 32, (s >> 16) & 0xffff, s & 0xffff)
}

/// The epoch that tells the helpers to leave.
const STOP: u64 = u32::MAX as u64;
/// Most tasks in a phase.
pub(super) const MAX_TASKS: usize = 0xffff;

type Job<'a> = dyn Fn(usize) + Sync + 'a;

/// What the caller and its helpers share (see the module).
pub(super) struct Crew {
    state: AtomicU64,
    /// The current phase's task function, valid while a task of its epoch can be claimed.
    job: Mutex<Option<JobPtr>>,
    done: AtomicU64,
    helpers: Signal,
    caller: Signal,
}

/// A phase's task function with its lifetime erased (see [`Crew::run`]).
#[derive(Clone, Copy)]
struct JobPtr(*const Job<'static>);
// SAFETY: the pointee is Sync (a `Job`), and `Crew::run` keeps it alive while it is reachable.
unsafe impl Send for JobPtr {}

impl Crew {
    fn new() -> Crew {
        Crew {
            state: AtomicU64::new(0),
            job: Mutex::new(None),
            done: AtomicU64::new(0),
            helpers: Signal::default(),
            caller: Signal::default(),
        }
    }

    /// Run `f(t)` for every task t in 0..tasks, each once, on whichever member claims it; return
    /// when all are done. Only the thread that made the team calls this.
    pub(super) fn run(&self, tasks: usize, f: &(dyn Fn(usize) + Sync)) {
        assert!(tasks <= MAX_TASKS, "a CG phase of {tasks} tasks");
        let epoch = unpack(self.state.load(Relaxed)).0 + 1;
        assert!(epoch < STOP, "too many CG phases");
        // SAFETY: the lifetime is erased only while this call runs: a helper calls the job only
        // after claiming a task of this epoch (the claim checks the epoch and the count), and
        // this returns only after every claimed task is done; afterwards no task of this epoch
        // is left to claim, and the next epoch installs its own job first.
        let erased = unsafe { std::mem::transmute::<&(dyn Fn(usize) + Sync), &Job<'static>>(f) };
        *self.job.lock().unwrap_or_else(|e| e.into_inner()) = Some(JobPtr(erased));
        self.done.store(0, SeqCst);
        self.state.store(pack(epoch, tasks as u64, 0), SeqCst);
        self.helpers.wake();
        while let Some(t) = self.claim(epoch) {
            f(t);
            self.done.fetch_add(1, SeqCst);
        }
        self.caller.wait_until(|| self.done.load(SeqCst) == tasks as u64);
    }

    /// Claim a task of `epoch`, if one is left.
    fn claim(&self, epoch: u64) -> Option<usize> {
        let mut s = self.state.load(Acquire);
        loop {
            let (e, tasks, next) = unpack(s);
            if e != epoch || next >= tasks {
                return None;
            }
            match self.state.compare_exchange_weak(s, s + 1, AcqRel, Acquire) {
                Ok(_) => return Some(next as usize),
                Err(now) => s = now,
            }
        }
    }

    /// A helper's loop: take tasks of each new phase until told to stop.
    fn help(&self) {
        let mut seen = 0;
        loop {
            self.helpers.wait_until(|| unpack(self.state.load(SeqCst)).0 != seen);
            let epoch = unpack(self.state.load(Acquire)).0;
            if epoch == STOP {
                return;
            }
            seen = epoch;
            let job = *self.job.lock().unwrap_or_else(|e| e.into_inner());
            while let Some(t) = self.claim(epoch) {
                // Counted done even if the task panics, so that the caller does not wait
                // forever: the panic comes back to it at the end of the scope.
                let _done = Done(self);
                if let Some(JobPtr(f)) = job {
                    // SAFETY: a task of `epoch` was claimed, so its phase has not returned and
                    // `job` (read after the epoch was published) is still its function: see `run`.
                    unsafe { (*f)(t) };
                }
            }
        }
    }

    fn stop(&self) {
        self.state.store(pack(STOP, 0, 0), SeqCst);
        self.helpers.wake();
    }
}

/// Counts a helper's task done when dropped, and wakes the caller after the phase's last.
struct Done<'a>(&'a Crew);

impl Drop for Done<'_> {
    fn drop(&mut self) {
        let crew = self.0;
        if crew.done.fetch_add(1, SeqCst) + 1 == unpack(crew.state.load(Relaxed)).1 {
            crew.caller.wake();
        }
    }
}

/// Run `body` on this thread with a crew of up to `workers - 1` helpers spawned into the current
/// rayon pool; the helpers leave when `body` returns.
pub(super) fn with_crew<R>(workers: usize, body: impl FnOnce(&Crew) -> R) -> R {
    let crew = Crew::new();
    if workers <= 1 {
        return body(&crew);
    }
    rayon::in_place_scope(|s| {
        for _ in 1..workers {
            s.spawn(|_| crew.help());
        }
        // Stop the helpers even if `body` panics, so that the scope can end.
        struct Stop<'a>(&'a Crew);
        impl Drop for Stop<'_> {
            fn drop(&mut self) {
                self.0.stop();
            }
        }
        let _stop = Stop(&crew);
        body(&crew)
    })
}

#[cfg(test)]
mod tests {
    use super::with_crew;
    use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

    /// Every task of every phase runs exactly once, whatever the pool's size (1 to 4), and also
    /// when the solve is called from inside a pool thread that the helpers cannot reach.
    #[test]
    fn every_task_runs_once_in_every_phase() {
        for threads in 1..=4 {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build();
            let Ok(pool) = pool else { panic!("thread pool") };
            let hits: Vec<AtomicU64> = (0..37).map(|_| AtomicU64::new(0)).collect();
            pool.install(|| {
                with_crew(threads, |crew| {
                    for phase in 0..5000u64 {
                        let tasks = 1 + (phase as usize * 7) % 37;
                        crew.run(tasks, &|t| {
                            hits[t].fetch_add(1, Relaxed);
                        });
                    }
                })
            });
            let want: Vec<u64> = (0..37).map(|t| (0..5000).filter(|p| 1 + (p * 7) % 37 > t).count() as u64).collect();
            let got: Vec<u64> = hits.iter().map(|h| h.load(Relaxed)).collect();
            assert_eq!(got, want, "{threads} threads");
        }
    }

    /// Teams inside every thread of a busy pool: the helpers queue behind the pool's other work,
    /// and each caller does its phases alone rather than wait for them.
    #[test]
    fn teams_inside_a_busy_pool_do_not_deadlock() {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build();
        let Ok(pool) = pool else { panic!("thread pool") };
        let sums: Vec<u64> = pool.install(|| {
            use rayon::prelude::*;
            (0..8u64)
                .into_par_iter()
                .map(|k| {
                    let total = AtomicU64::new(0);
                    with_crew(2, |crew| {
                        for _ in 0..200 {
                            crew.run(4, &|t| {
                                total.fetch_add(t as u64 + k, Relaxed);
                            });
                        }
                    });
                    total.load(Relaxed)
                })
                .collect()
        });
        let want: Vec<u64> = (0..8u64).map(|k| 200 * (6 + 4 * k)).collect();
        assert_eq!(sums, want);
    }
}
