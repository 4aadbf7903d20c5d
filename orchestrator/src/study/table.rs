//! A study's rows: each point's keys and result, with each metric's error against its
//! reference (a number, or the study's finest point).

use super::grid::Point;
use super::run::PointResult;
use super::spec::{Reference, Study};

/// One row: a point, what it gave, and its errors by metric (in the study's order).
#[derive(Debug, Clone)]
pub struct Row {
    /// Every varied key of the study with its value here (the scene's where this point
    /// does not vary it).
    pub keys: Vec<(String, String)>,
    pub series: String,
    pub result: PointResult,
    /// Per metric: the measured value and the error; `None` where the point failed.
    pub errors: Vec<Option<(f64, f64)>>,
}

/// The rows of `points` with their `results` (in the same order): errors computed, the
/// finest point (most particles, then elements, then steps, among those that ran) the
/// reference of every metric that asks for it.
pub fn rows(study: &Study, keys: &[String], points: &[Point], results: &[PointResult]) -> Vec<Row> {
    let finest = results
        .iter()
        .filter(|r| r.ok())
        .max_by_key(|r| (r.particles, r.elements, r.steps));
    points
        .iter()
        .zip(results)
        .map(|(p, r)| {
            let errors = study
                .metrics
                .iter()
                .map(|m| {
                    let v = *r.values.get(&m.name).filter(|_| r.ok())?;
                    let reference = match &m.reference {
                        None => return Some((v, v)),
                        Some(Reference::Value(x)) => *x,
                        Some(_) => *finest?.values.get(&m.name)?,
                    };
                    Some((v, ((v - reference) / reference).abs()))
                })
                .collect();
            Row {
                keys: keys.iter().map(|k| (k.clone(), value(p, k).unwrap_or_default())).collect(),
                series: series_name(study, p),
                result: r.clone(),
                errors,
            }
        })
        .collect()
}

/// The series of a point: the values of the study's `series` keys, `key=value` joined.
fn series_name(study: &Study, p: &Point) -> String {
    let parts: Vec<String> = study
        .series
        .iter()
        .map(|k| format!("{}={}", short_key(k), value(p, k).as_deref().unwrap_or("?")))
        .collect();
    if parts.is_empty() {
        "all points".into()
    } else {
        parts.join(" ")
    }
}

/// The value of `key` at point `p`: varied, or its scene's.
fn value(p: &Point, key: &str) -> Option<String> {
    p.get(key).map(String::from).or_else(|| scene_value(&p.scene_toml, key))
}

/// The value of the dotted `key` in a resolved scene (a key the point does not vary).
fn scene_value(scene_toml: &str, key: &str) -> Option<String> {
    let table: toml::Table = toml::from_str(scene_toml).ok()?;
    let mut v = table.get(key.split('.').next()?)?;
    for part in key.split('.').skip(1) {
        v = v.get(part)?;
    }
    Some(super::grid::value_text(v))
}

/// `fluid.solver` -> `solver`: the last part of a key, for legends.
pub fn short_key(k: &str) -> &str {
    k.rsplit('.').next().unwrap_or(k)
}

/// The points on the Pareto front of (wall time, error): none faster has a smaller error.
/// Indices into `rows`, fastest first, for metric `m`.
pub fn pareto(rows: &[Row], m: usize) -> Vec<usize> {
    let mut ok: Vec<usize> = (0..rows.len())
        .filter(|&i| rows[i].errors[m].is_some_and(|(_, e)| e > 0.0 && e.is_finite()))
        .collect();
    ok.sort_by(|&a, &b| rows[a].result.wall_seconds.total_cmp(&rows[b].result.wall_seconds));
    let mut best = f64::INFINITY;
    ok.into_iter()
        .filter(|&i| {
            let e = rows[i].errors[m].map_or(f64::INFINITY, |(_, e)| e);
            let on = e < best;
            best = best.min(e);
            on
        })
        .collect()
}
