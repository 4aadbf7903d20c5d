//! Progress of long work on stderr: a bar on a terminal; otherwise (a file, a pipe, CI) a
//! line every [`LINE_EVERY`], so that whoever reads the output sees the work go on, how far it
//! is and how long is left.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::time::{Duration, Instant};

/// Time between progress lines when stderr is not a terminal.
pub const LINE_EVERY: Duration = Duration::from_secs(5);

/// Redraws of the bar at most this often: a terminal redraw is not free.
const BAR_EVERY: Duration = Duration::from_millis(100);

pub struct Progress {
    label: String,
    total: u64,
    unit: &'static str,
    bar: Option<ProgressBar>,
    lines: bool,
    started: Instant,
    last: Instant,
}

impl Progress {
    /// Progress of `total` steps, reported under `label`; nothing at all if `quiet`.
    pub fn new(label: &str, total: u64, quiet: bool) -> Self {
        Self::counting(label, total, "steps", quiet)
    }

    /// Progress of `total` of `unit` (`steps`, `ms simulated`).
    pub fn counting(label: &str, total: u64, unit: &'static str, quiet: bool) -> Self {
        let terminal = std::io::stderr().is_terminal();
        let bar = (!quiet && terminal).then(|| {
            let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
            if let Ok(style) = ProgressStyle::with_template(&format!(
                "{{spinner}} {label} [{{elapsed_precise}}] {{wide_bar}} {{pos}}/{{len}} {unit} ({{eta}} left)"
            )) {
                bar.set_style(style);
            }
            bar
        });
        let now = Instant::now();
        Self {
            label: label.to_string(),
            total,
            unit,
            bar,
            lines: !quiet && !terminal,
            started: now,
            last: now,
        }
    }

    /// `done` units are done; `detail` says where the work is (called only for a line).
    pub fn update(&mut self, done: u64, detail: impl FnOnce() -> String) {
        if self.bar.is_none() && !self.lines {
            return;
        }
        let now = Instant::now();
        if let Some(bar) = &self.bar {
            if now - self.last >= BAR_EVERY {
                bar.set_position(done);
                self.last = now;
            }
            return;
        }
        if now - self.last < LINE_EVERY {
            return;
        }
        self.last = now;
        let wall = (now - self.started).as_secs_f64();
        let left = match done {
            0 => "time left unknown".to_string(),
            _ => format!("about {} left", duration(wall * (self.total - done.min(self.total)) as f64 / done as f64)),
        };
        eprintln!(
            "cosim: {}: {}/{} {}, {}, {} wall, {left}",
            self.label,
            done,
            self.total,
            self.unit,
            detail(),
            duration(wall)
        );
    }

    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

/// `42 s`, `3 min 20 s`, `1 h 05 min`.
pub fn duration(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    match s {
        0..=59 => format!("{s} s"),
        60..=3599 => format!("{} min {:02} s", s / 60, s % 60),
        _ => format!("{} h {:02} min", s / 3600, (s % 3600) / 60),
    }
}

#[cfg(test)]
mod tests {
    use super::duration;

    #[test]
    fn durations_read_as_a_person_says_them() {
        assert_eq!(duration(4.4), "4 s");
        assert_eq!(duration(200.0), "3 min 20 s");
        assert_eq!(duration(3900.0), "1 h 05 min");
    }
}
