//! Pacing a run to a multiple of real time (`cosim run --live --realtime F`), for
//! demonstrations: a run that is faster than F times real time waits between steps.

use std::time::{Duration, Instant};

/// Sleeps at most this long at a time, so a stop is seen at once.
const NAP: Duration = Duration::from_millis(50);

pub struct Pace {
    factor: f64,
    /// The wall instant and simulation time of the first [`Pace::wait`].
    anchor: Option<(Instant, f64)>,
}

impl Pace {
    /// F simulated seconds per wall second; `factor` must be positive and finite.
    pub fn new(factor: f64) -> Self {
        debug_assert!(factor > 0.0 && factor.is_finite());
        Self { factor, anchor: None }
    }

    /// Wait until the wall clock, run at the factor, reaches simulation time `t` (the first
    /// call sets the start); returns early if a stop was asked.
    pub fn wait(&mut self, t: f64) {
        let (start, t0) = *self.anchor.get_or_insert((Instant::now(), t));
        let due = start + Duration::from_secs_f64(((t - t0) / self.factor).max(0.0));
        loop {
            let now = Instant::now();
            if now >= due || crate::stop::requested().is_some() {
                return;
            }
            std::thread::sleep((due - now).min(NAP));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_paced_clock_keeps_simulation_time_at_the_factor() {
        let mut pace = Pace::new(10.0);
        let start = Instant::now();
        pace.wait(1.0);
        pace.wait(1.5);
        let took = start.elapsed().as_secs_f64();
        // 0.5 simulated seconds at 10 times real time: 0.05 s of wall at least.
        assert!(took >= 0.05, "{took}");
    }
}
