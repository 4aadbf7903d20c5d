//! The table, the fronts' comparison and the CSV of both front series.

use crate::rounds::{Resolution, Run, CODES};
use crate::scene::T_STAR_END;
use crate::Error;
use fluid_node::measure::validation::interpolate;
use std::fmt::Write;
use std::path::Path;

/// The 1, 5 and 15 minute load averages, from /proc/loadavg.
pub fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|e| format!("unknown ({e})"))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => f64::NAN,
        _ if n % 2 == 1 => v[n / 2],
        _ => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// min and max of `f` over the runs.
fn range(runs: &[Run], f: impl Fn(&Run) -> f64) -> (f64, f64) {
    runs.iter()
        .map(f)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x)))
}

/// The table's header.
pub fn header() -> String {
    format!(
        "{:<8} {:>7} {:>6} {:>22} {:>7} {:>6} {:>12} {:>10} {:>13} {:>12}",
        "code",
        "spacing",
        "rounds",
        "CPU s median (min-max)",
        "wall s",
        "steps",
        "particles",
        "RMS front",
        "shifted 0.3",
        "front T*=3.33"
    )
}

/// A value that reads the same in every round, or its range.
fn same_or_range(lo: f64, hi: f64, one: impl Fn(f64) -> String) -> String {
    let (lo, hi) = (one(lo), one(hi));
    if lo == hi {
        lo
    } else {
        format!("{lo}-{hi}")
    }
}

/// One code's row at one resolution.
pub fn row(code: &str, resolution: usize, runs: &[Run]) -> String {
    let cpu = median(runs.iter().map(|r| r.cpu_seconds).collect());
    let (lo, hi) = range(runs, |r| r.cpu_seconds);
    let wall = median(runs.iter().map(|r| r.wall_seconds).collect());
    let steps = match runs.iter().map(|r| r.substeps).collect::<Option<Vec<u64>>>() {
        Some(s) => {
            let (lo, hi) = (s.iter().min().copied().unwrap_or(0), s.iter().max().copied().unwrap_or(0));
            same_or_range(lo as f64, hi as f64, |x| format!("{x:.0}"))
        }
        None => "-".to_string(),
    };
    let (e_lo, e_hi) = range(runs, |r| r.front.rms);
    let (s_lo, s_hi) = range(runs, |r| r.front.rms_shifted);
    let (z_lo, z_hi) = range(runs, |r| r.front.at_end);
    let first = &runs[0];
    format!(
        "{:<8} {:>7} {:>6} {:>22} {:>7.1} {:>6} {:>12} {:>10} {:>13} {:>12}",
        code,
        format!("a/{resolution}"),
        runs.len(),
        format!("{cpu:.1} ({lo:.1}-{hi:.1})"),
        wall,
        steps,
        format!("{}+{}", first.fluid, first.boundary),
        same_or_range(e_lo, e_hi, |x| format!("{:.1}", 100.0 * x)) + " %",
        same_or_range(s_lo, s_hi, |x| format!("{:.1}", 100.0 * x)) + " %",
        same_or_range(z_lo, z_hi, |x| format!("{x:.2}")) + " a",
    )
}

/// The largest |Z_salva - Z_mps| of the first rounds over 0 <= T* <= 3.33, and where.
pub fn fronts_apart(r: &Resolution) -> (f64, f64) {
    let (s, o) = (&r.runs[0][0].history, &r.runs[1][0].history);
    s.iter()
        .filter(|(t, _)| *t <= T_STAR_END)
        .filter_map(|&(t, z)| interpolate(o, t).map(|zo| ((z - zo).abs(), t)))
        .fold((0.0, 0.0), |best, d| if d.0 > best.0 { d } else { best })
}

/// The whole table, with the fronts' largest distance per resolution.
pub fn table(results: &[Resolution]) -> String {
    let mut s = header();
    for r in results {
        for (c, code) in CODES.iter().enumerate() {
            let _ = write!(s, "\n{}", row(code, r.case.resolution, &r.runs[c]));
        }
    }
    for r in results {
        let (d, t) = fronts_apart(r);
        let _ = write!(
            s,
            "\na/{}: the two fronts are at most {d:.3} a apart (at T* = {t:.2}), 0 <= T* <= {T_STAR_END}",
            r.case.resolution
        );
    }
    s
}

/// The first round's fronts, `resolution,T,salva2d,mps`, at salva2d's output instants.
pub fn write_csv(path: &Path, results: &[Resolution]) -> Result<(), Error> {
    let mut s = String::from("resolution,T,front_salva2d,front_mps\n");
    for r in results {
        let (salva, ours) = (&r.runs[0][0].history, &r.runs[1][0].history);
        for &(t, z) in salva {
            let zo = interpolate(ours, t).map_or(String::new(), |z| format!("{z:.5}"));
            let _ = writeln!(s, "{},{t:.5},{z:.5},{zo}", r.case.resolution);
        }
    }
    std::fs::write(path, s).map_err(|e| Error::BadInput(format!("--csv {}: cannot write: {e}", path.display())))
}
