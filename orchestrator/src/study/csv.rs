//! The study's CSV: one row per point, every varied key, the status, wall and CPU time,
//! steps, particles, elements, and per metric the measured value and the error.

use super::spec::Study;
use super::table::Row;
use crate::Error;
use std::fmt::Write;
use std::path::Path;

/// The header: the varied keys, then the fixed columns, then per metric `<name>_value,<name>`.
pub fn header(study: &Study, keys: &[String]) -> Vec<String> {
    let mut h: Vec<String> = keys.to_vec();
    h.extend(["series", "status", "wall_s", "cpu_s", "steps", "particles", "elements"].map(String::from));
    for m in &study.metrics {
        h.push(format!("{}_value", m.name));
        h.push(m.name.clone());
    }
    h
}

/// Quote a field that holds a comma, a quote or a line break (RFC 4180).
fn field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// The CSV text of `rows`.
pub fn text(study: &Study, keys: &[String], rows: &[Row]) -> String {
    let mut out = header(study, keys).join(",");
    out.push('\n');
    for r in rows {
        let mut cells: Vec<String> = keys
            .iter()
            .map(|k| r.keys.iter().find(|(rk, _)| rk == k).map_or(String::new(), |(_, v)| v.clone()))
            .collect();
        let res = &r.result;
        cells.push(r.series.clone());
        cells.push(res.status.clone());
        cells.push(format!("{:.3}", res.wall_seconds));
        cells.push(format!("{:.3}", res.cpu_seconds));
        cells.extend([res.steps, res.particles, res.elements].map(|n| n.to_string()));
        for e in &r.errors {
            match e {
                Some((v, err)) => cells.extend([format!("{v:e}"), format!("{err:e}")]),
                None => cells.extend([String::new(), String::new()]),
            }
        }
        let line: Vec<String> = cells.iter().map(|c| field(c)).collect();
        let _ = writeln!(out, "{}", line.join(","));
    }
    out
}

pub fn write(path: &Path, study: &Study, keys: &[String], rows: &[Row]) -> Result<(), Error> {
    std::fs::write(path, text(study, keys, rows)).map_err(|e| Error::io(format!("{}: {e}", path.display())))
}

/// The rows as a Markdown table (for the docs): the varied keys, wall and CPU time,
/// particles or elements, and each metric's error in percent; the Pareto front's rows marked.
pub fn markdown(study: &Study, keys: &[String], rows: &[Row], front: &[usize]) -> String {
    let mut head: Vec<String> = keys.iter().map(|k| format!("`{k}`")).collect();
    head.extend(["wall s", "CPU s", "particles", "elements"].map(String::from));
    head.extend(study.metrics.iter().map(|m| format!("{} error %", m.name)));
    head.push("front".into());
    let mut out = format!("| {} |\n|{}\n", head.join(" | "), "---|".repeat(head.len()));
    for (i, r) in rows.iter().enumerate() {
        let mut cells: Vec<String> = keys
            .iter()
            .map(|k| r.keys.iter().find(|(rk, _)| rk == k).map_or("".into(), |(_, v)| v.clone()))
            .collect();
        let res = &r.result;
        cells.push(format!("{:.2}", res.wall_seconds));
        cells.push(format!("{:.2}", res.cpu_seconds));
        cells.push(res.particles.to_string());
        cells.push(res.elements.to_string());
        for e in &r.errors {
            cells.push(match e {
                Some((_, err)) => format!("{:.3}", 100.0 * err),
                None => format!("failed: {}", short_status(&res.status)),
            });
        }
        cells.push(if front.contains(&i) { "*".into() } else { String::new() });
        let _ = writeln!(out, "| {} |", cells.join(" | "));
    }
    out
}

/// A failed point's reason for a table cell: the run's error without the command's prefix
/// and without where its log is.
fn short_status(status: &str) -> &str {
    let why = status.split_once("cosim: error: ").map_or(status, |(_, w)| w);
    why.split(" (the log up to there").next().unwrap_or(why)
}
