//! A study's points: every combination of the grid, then the listed points, each resolved to
//! the scene it runs (the base scene with the study's and the point's overrides).

use super::spec::Study;
use crate::Error;
use sha2::{Digest, Sha256};

/// One point: the varied keys' values, and the scene they resolve to.
#[derive(Debug, Clone)]
pub struct Point {
    /// (key, value as `--set` takes it), in the study's key order.
    pub keys: Vec<(String, String)>,
    /// The resolved scene, every default spelled out (what the run is given).
    pub scene_toml: String,
    /// The cache key: a hash of the resolved scene and the metrics.
    pub id: String,
}

impl Point {
    /// The value of `key` at this point, if it is varied.
    pub fn get(&self, key: &str) -> Option<&str> {
        self.keys.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }
}

/// A value as an override takes it: strings bare, numbers and booleans as TOML writes them.
pub fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// The combinations of keys and values (not yet resolved), grid first.
fn combinations(study: &Study) -> Vec<Vec<(String, String)>> {
    let mut out: Vec<Vec<(String, String)>> = vec![Vec::new()];
    if !study.grid.is_empty() {
        for (key, values) in &study.grid {
            out = out
                .into_iter()
                .flat_map(|c| {
                    values.iter().map(move |v| {
                        let mut c = c.clone();
                        c.push((key.clone(), value_text(v)));
                        c
                    })
                })
                .collect();
        }
    } else {
        out.clear();
    }
    for p in &study.points {
        out.push(p.iter().map(|(k, v)| (k.clone(), value_text(v))).collect());
    }
    out
}

/// Every point of `study`, resolved against its base scene (`base` = name for messages, text).
/// A key or value the scene refuses is bad input naming the study, the point and the key.
pub fn points(source: &str, study: &Study, base: &(String, String)) -> Result<Vec<Point>, Error> {
    let metrics = toml::to_string(&Metrics { metrics: &study.metrics }).unwrap_or_default();
    let mut seen = std::collections::BTreeSet::new();
    let mut out = Vec::new();
    for keys in combinations(study) {
        let overrides: Vec<String> = study
            .set
            .iter()
            .cloned()
            .chain(keys.iter().map(|(k, v)| format!("{k}={v}")))
            .collect();
        let scene = crate::parse_scene(&base.0, &base.1, &overrides).map_err(|e| {
            let at: Vec<String> = keys.iter().map(|(k, v)| format!("{k} = {v}")).collect();
            Error::bad_input(format!("{source}: the point {{{}}}: {}", at.join(", "), e.message()))
        })?;
        let scene_toml = scene.to_toml();
        let id = hex(&Sha256::digest(format!("{scene_toml}\n{metrics}").as_bytes())[..8]);
        if !seen.insert(id.clone()) {
            continue;
        }
        out.push(Point {
            keys,
            scene_toml,
            id,
        });
    }
    Ok(out)
}

#[derive(serde::Serialize)]
struct Metrics<'a> {
    metrics: &'a [super::spec::Metric],
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}
