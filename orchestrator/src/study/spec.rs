//! The study file (TOML): a base scene, the keys to vary, the error metrics and their
//! references. Every mistake is bad input naming the file and the key.

use crate::Error;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A study as written.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Study {
    /// One line on what it measures (`cosim study --list`).
    pub title: String,
    /// The base scene: a built-in name, or a file (relative to the study file).
    pub scene: String,
    /// Overrides of the base scene every point gets (`key=value`, as `--set` takes them).
    #[serde(default)]
    pub set: Vec<String>,
    /// Keys whose values together name a point's series (one marker and colour each).
    #[serde(default)]
    pub series: Vec<String>,
    /// The keys to vary and their values: every combination (a grid).
    #[serde(default)]
    pub grid: BTreeMap<String, Vec<toml::Value>>,
    /// Further points, each a table of key = value (a list of combinations).
    #[serde(default)]
    pub points: Vec<BTreeMap<String, toml::Value>>,
    /// The error metrics; the first is the one plotted.
    pub metrics: Vec<Metric>,
}

/// One error metric: what is measured from a point's log, and against what.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Metric {
    /// The CSV column (`<name>` holds the error, `<name>_value` what was measured).
    pub name: String,
    pub measure: Measure,
    /// The reference value (analytic, or measured elsewhere), or `"finest"`: the study's
    /// point with the most particles, then elements, then steps (of equals the last). Not given
    /// for a measure that is an error against its own reference (front-rms, bottom-noise).
    #[serde(default)]
    pub reference: Option<Reference>,
    /// mode-period, mode-amplitude-kept: the mode shape, a formula of x (and L, pi).
    #[serde(default)]
    pub mode: Option<String>,
    /// front-rms-shifted: the shift of the experiment's clock, in T = t sqrt(2 g / a).
    #[serde(default)]
    pub shift: Option<f64>,
    /// Measures over time (bottom-level, bottom-noise): sampled after this time (s).
    #[serde(default)]
    pub after: Option<f64>,
}

/// What a metric measures in a point's log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Measure {
    /// Mean period of the membrane's projection on `mode` (upward zero crossings), s.
    ModePeriod,
    /// Amplitude of that projection kept per period (geometric mean over its peaks).
    ModeAmplitudeKept,
    /// RMS relative error of the surge front against Martin & Moyce (1952).
    FrontRms,
    /// The same against the experiment's clock shifted by `shift`.
    FrontRmsShifted,
    /// Bottom-layer pressure over rho g (H - y), time mean.
    BottomLevel,
    /// Time standard deviation of the bottom-layer mean pressure over rho g H.
    BottomNoise,
    /// Mean of the drop's rear and front contact angles at the end, degrees.
    ContactAngle,
    /// The drop's half-width (contact line to contact line over 2) at the end.
    HalfWidth,
    /// Net area through `fluid.flux_section` per `output.period`, mean over periods 2..N.
    FluxPerPeriod,
}

impl Measure {
    /// The measure is already an error against its own reference (data or the exact state).
    pub fn is_error(self) -> bool {
        matches!(self, Measure::FrontRms | Measure::FrontRmsShifted | Measure::BottomNoise)
    }

    pub fn name(self) -> &'static str {
        match self {
            Measure::ModePeriod => "mode-period",
            Measure::ModeAmplitudeKept => "mode-amplitude-kept",
            Measure::FrontRms => "front-rms",
            Measure::FrontRmsShifted => "front-rms-shifted",
            Measure::BottomLevel => "bottom-level",
            Measure::BottomNoise => "bottom-noise",
            Measure::ContactAngle => "contact-angle",
            Measure::HalfWidth => "half-width",
            Measure::FluxPerPeriod => "flux-per-period",
        }
    }
}

/// What a measured value is compared with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Reference {
    Value(f64),
    Named(String),
}

impl Reference {
    pub fn is_finest(&self) -> bool {
        matches!(self, Reference::Named(n) if n == "finest")
    }
}

/// Parse a study's text; `source` names it in messages.
pub fn parse(source: &str, text: &str) -> Result<Study, Error> {
    let bad = |e: String| Error::bad_input(format!("{source}: {e}"));
    let de = toml::Deserializer::parse(text).map_err(|e| bad(e.to_string()))?;
    let study: Study = serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner().to_string();
        match path.as_str() {
            "." | "" => bad(inner),
            _ => bad(format!("`{path}`: {inner}")),
        }
    })?;
    check(source, &study)?;
    Ok(study)
}

/// What the format cannot say: an empty grid, a metric without what it needs.
fn check(source: &str, s: &Study) -> Result<(), Error> {
    let bad = |key: &str, why: String| Err(Error::bad_input(format!("{source}: `{key}`: {why}")));
    for (key, values) in &s.grid {
        if values.is_empty() {
            return bad(&format!("grid.{key}"), "an empty list of values: give at least one".into());
        }
    }
    for (i, p) in s.points.iter().enumerate() {
        if p.is_empty() {
            return bad(&format!("points[{i}]"), "an empty point: give at least one key".into());
        }
    }
    if s.grid.is_empty() && s.points.is_empty() {
        return bad("grid", "the study has no points: give `[grid]` values or `[[points]]`".into());
    }
    if s.metrics.is_empty() {
        return bad("metrics", "no metric: give at least one `[[metrics]]`".into());
    }
    let mut names = std::collections::BTreeSet::new();
    for (i, m) in s.metrics.iter().enumerate() {
        let key = |k: &str| format!("metrics[{i}].{k}");
        if !names.insert(&m.name) {
            return bad(&key("name"), format!("`{}` is given twice", m.name));
        }
        match (&m.reference, m.measure.is_error()) {
            (Some(_), true) => {
                return bad(
                    &key("reference"),
                    format!("{} is an error against its own reference; give none", m.measure.name()),
                )
            }
            (None, false) => {
                return bad(
                    &key("reference"),
                    format!("{} needs a reference: a number or \"finest\"", m.measure.name()),
                )
            }
            (Some(Reference::Named(n)), false) if n != "finest" => {
                return bad(&key("reference"), format!("`{n}`: a number or \"finest\""))
            }
            (Some(Reference::Value(v)), false) if !v.is_finite() || *v == 0.0 => {
                return bad(&key("reference"), format!("{v}: a relative error needs a finite, non-zero reference"))
            }
            _ => {}
        }
        let modal = matches!(m.measure, Measure::ModePeriod | Measure::ModeAmplitudeKept);
        if modal != m.mode.is_some() {
            let why = if modal { "needed: the mode shape, a formula of x" } else { "only for mode-period and mode-amplitude-kept" };
            return bad(&key("mode"), why.into());
        }
        if let Some(mode) = &m.mode {
            schemas::formula::Formula::compile(mode, &["x", "L", "pi"]).map_err(|e| Error::bad_input(format!("{source}: `{}`: {e}", key("mode"))))?;
        }
        if (m.measure == Measure::FrontRmsShifted) != m.shift.is_some() {
            return bad(&key("shift"), "needed by front-rms-shifted, and only there".into());
        }
        let timed = matches!(m.measure, Measure::BottomLevel | Measure::BottomNoise);
        if m.after.is_some() && !timed {
            return bad(&key("after"), "only for bottom-level and bottom-noise".into());
        }
    }
    Ok(())
}
