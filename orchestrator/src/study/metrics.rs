//! A point's metrics, measured from its MCAP log with the project's log reader, by the
//! functions the benchmarks and tests use (the surge front and Martin & Moyce, the bottom
//! pressure, the drop's contact angles, the flux per period).

use super::spec::{Measure, Metric};
use crate::logread::{cloud_particles, LogFile, MembraneStateMsg, RunSummaryMsg};
use crate::Error;
use fluid_node::measure::validation as fv;
use prost::Message;
use schemas::particle::Kind;
use schemas::topics;
use std::collections::BTreeMap;
use std::path::Path;

/// What a point's log gives the study.
#[derive(Debug, Clone, PartialEq)]
pub struct Measured {
    pub steps: u64,
    pub particles: u64,
    pub elements: u64,
    pub values: BTreeMap<String, f64>,
}

/// `/fluid/diagnostics` (`schemas::topics::FluidDiagnostics`), the particle count only.
#[derive(Clone, PartialEq, prost::Message)]
struct FluidCountMsg {
    #[prost(uint32, tag = "19")]
    fluid_particles: u32,
}

/// `/droplet` (`schemas::topics::DropletState`).
#[derive(Clone, PartialEq, prost::Message)]
struct DropletMsg {
    #[prost(double, tag = "3")]
    rear_x: f64,
    #[prost(double, tag = "4")]
    front_x: f64,
    #[prost(double, tag = "5")]
    rear_angle_deg: f64,
    #[prost(double, tag = "6")]
    front_angle_deg: f64,
}

/// `/fluid/flux` (`schemas::topics::FluxPeriod`).
#[derive(Clone, PartialEq, prost::Message)]
struct FluxMsg {
    #[prost(double, tag = "3")]
    area: f64,
}

/// Every metric of `metrics` from the log at `path`.
pub fn measure(path: &Path, metrics: &[Metric]) -> Result<Measured, Error> {
    let log = LogFile::open(path)?;
    let scene = crate::parse_scene(&log.name, &log.scene_text()?, &[] as &[&str])?;
    let summary = log.decode::<RunSummaryMsg>(topics::SUMMARY)?;
    let steps = summary.last().map_or(0, |s| s.steps);
    let particles = log
        .decode::<FluidCountMsg>(topics::FLUID_DIAGNOSTICS)?
        .first()
        .map_or(0, |d| u64::from(d.fluid_particles));
    let elements = if scene.has_membrane() { scene.membrane.elements as u64 } else { 0 };
    let mut values = BTreeMap::new();
    for m in metrics {
        let bad = |why: String| Error::bad_input(format!("{}: metric `{}` ({}): {why}", log.name, m.name, m.measure.name()));
        let v = one(&log, &scene, m).map_err(bad)?;
        values.insert(m.name.clone(), v);
    }
    Ok(Measured { steps, particles, elements, values })
}

fn one(log: &LogFile, scene: &crate::Scene, m: &Metric) -> Result<f64, String> {
    let s = |e: Error| e.message();
    match m.measure {
        Measure::ModePeriod | Measure::ModeAmplitudeKept => {
            let (t, a) = mode_amplitude(log, scene, m.mode.as_deref().unwrap_or("0"))?;
            match m.measure {
                Measure::ModePeriod => crossing_period(&t, &a),
                _ => amplitude_kept(&t, &a),
            }
        }
        Measure::FrontRms => front_rms(log, scene, 0.0),
        Measure::FrontRmsShifted => front_rms(log, scene, m.shift.unwrap_or(0.0)),
        Measure::BottomLevel => bottom(log, scene, m.after.unwrap_or(0.0)).map(|n| n.ratio),
        Measure::BottomNoise => bottom(log, scene, m.after.unwrap_or(0.0)).map(|n| n.std_over_rho_g_h),
        Measure::ContactAngle | Measure::HalfWidth => {
            let d = log.decode::<DropletMsg>(topics::DROPLET).map_err(s)?;
            let last = d.last().ok_or("no /droplet record in the log (not a droplet scene?)")?;
            Ok(match m.measure {
                Measure::ContactAngle => 0.5 * (last.rear_angle_deg + last.front_angle_deg),
                _ => 0.5 * (last.front_x - last.rear_x),
            })
        }
        Measure::FluxPerPeriod => {
            let f = log.decode::<FluxMsg>(topics::FLUID_FLUX).map_err(s)?;
            let rest = f.get(1..).filter(|r| !r.is_empty()).ok_or(format!(
                "{} flux periods logged: at least 2 are needed (the first is left out)",
                f.len()
            ))?;
            Ok(rest.iter().map(|p| p.area).sum::<f64>() / rest.len() as f64)
        }
    }
}

/// The membrane's amplitude in `mode` (a formula of x) at each logged state: the projection
/// of eta minus its mean on the mode, sum (eta - mean) phi / sum phi^2.
fn mode_amplitude(log: &LogFile, scene: &crate::Scene, mode: &str) -> Result<(Vec<f64>, Vec<f64>), String> {
    let phi = schemas::formula::Formula::compile(mode, &["x", "L", "pi"])?;
    let states = log.decode::<MembraneStateMsg>(topics::MEMBRANE_STATE).map_err(|e| e.message())?;
    let first = states.first().ok_or("no /membrane/state in the log (no membrane?)")?;
    let l = scene.membrane.length;
    let shape: Vec<f64> = first
        .x
        .iter()
        .map(|&x| phi.eval(&[x, l, std::f64::consts::PI]))
        .collect::<Result<_, _>>()?;
    let norm: f64 = shape.iter().map(|p| p * p).sum();
    if norm == 0.0 {
        return Err(format!("the mode `{mode}` is zero at every node"));
    }
    let amplitude = |eta: &[f64]| {
        let mean = eta.iter().sum::<f64>() / eta.len() as f64;
        eta.iter().zip(&shape).map(|(e, p)| (e - mean) * p).sum::<f64>() / norm
    };
    Ok(states.iter().map(|s| (s.t, amplitude(&s.eta))).unzip())
}

/// Upward zero crossings of `a` over times `t`, linear between samples.
fn crossings(t: &[f64], a: &[f64]) -> Vec<f64> {
    (1..a.len())
        .filter(|&i| a[i - 1] < 0.0 && a[i] >= 0.0)
        .map(|i| t[i - 1] + (t[i] - t[i - 1]) * a[i - 1] / (a[i - 1] - a[i]))
        .collect()
}

/// The mean period from the first to the last upward zero crossing.
fn crossing_period(t: &[f64], a: &[f64]) -> Result<f64, String> {
    let c = crossings(t, a);
    if c.len() < 3 {
        return Err(format!("{} upward zero crossings of the mode: need at least 3 (two periods)", c.len()));
    }
    Ok((c[c.len() - 1] - c[0]) / (c.len() - 1) as f64)
}

/// The amplitude kept per period: the largest |a| in each whole period between upward
/// crossings, (last / first)^(1 / periods between them). 1 for an undamped mode.
fn amplitude_kept(t: &[f64], a: &[f64]) -> Result<f64, String> {
    let c = crossings(t, a);
    if c.len() < 3 {
        return Err(format!("{} upward zero crossings of the mode: need at least 3 (two periods)", c.len()));
    }
    let peak = |from: f64, to: f64| {
        t.iter()
            .zip(a)
            .filter(|(ti, _)| **ti >= from && **ti < to)
            .fold(0.0_f64, |m, (_, ai)| m.max(ai.abs()))
    };
    let (first, last) = (peak(c[0], c[1]), peak(c[c.len() - 2], c[c.len() - 1]));
    if first == 0.0 {
        return Err("the mode's first period has no amplitude".into());
    }
    Ok((last / first).powf(1.0 / (c.len() - 2).max(1) as f64))
}

/// A logged point cloud's time and its fluid particles (x, y, p).
type Cloud = (f64, Vec<(f64, f64, f64)>);

/// The fluid particles of every logged point cloud, with its time.
fn clouds(log: &LogFile) -> Result<Vec<Cloud>, String> {
    let mut out = Vec::new();
    log.each_message(&[topics::FLUID_PARTICLES], |_, t, data| {
        let cloud = foxglove::messages::PointCloud::decode(data).map_err(|e| format!("particles at t = {t}: {e}"))?;
        let fluid = cloud_particles(&cloud)?
            .into_iter()
            .filter(|p| p.kind == Some(Kind::Fluid))
            .map(|p| (p.x, p.y, p.p))
            .collect();
        out.push((t, fluid));
        Ok(())
    })
    .map_err(|e| e.message())?;
    if out.is_empty() {
        return Err("no /fluid/particles in the log".into());
    }
    Ok(out)
}

/// Column width a (the first block's) and |g| of a dam-break scene.
fn column(scene: &crate::Scene) -> Result<(f64, f64), String> {
    let b = scene.fluid.blocks.first().ok_or("the scene has no fluid block (the column)")?;
    let g = scene.fluid.gravity[0].hypot(scene.fluid.gravity[1]);
    Ok((b.x[1] - b.x[0], g))
}

/// RMS relative error of the logged surge front against Martin & Moyce, the experiment's
/// clock shifted by `shift` (T = t sqrt(2 g / a)); the points it moves before T = 0 are left out.
fn front_rms(log: &LogFile, scene: &crate::Scene, shift: f64) -> Result<f64, String> {
    let (a, g) = column(scene)?;
    let scale = (2.0 * g / a).sqrt();
    let l0 = scene.fluid.spacing;
    let history: Vec<(f64, f64)> = clouds(log)?
        .into_iter()
        .map(|(t, fluid)| {
            let xy: Vec<[f64; 2]> = fluid.iter().map(|&(x, y, _)| [x, y]).collect();
            (t * scale, fv::surge_front_of(&xy, l0) / a)
        })
        .collect();
    let data: Vec<(f64, f64)> = fv::martin_moyce()
        .into_iter()
        .map(|(t, z)| (t - shift, z))
        .filter(|&(t, _)| t > 0.0)
        .collect();
    fv::rms_relative_error(&history, &data).map(|e| e.rms).ok_or_else(|| {
        format!(
            "the log ends at T = {:.3}, before the last measured point T = {:.3} (t = {:.3} s)",
            history.last().map_or(0.0, |h| h.0),
            data.last().map_or(0.0, |d| d.0),
            data.last().map_or(0.0, |d| d.0) / scale
        )
    })
}

/// The bottom-pressure statistics over the logged clouds after `after` seconds; the depth H
/// is the top of the fluid blocks.
fn bottom(log: &LogFile, scene: &crate::Scene, after: f64) -> Result<fv::HydrostaticNoise, String> {
    let depth = scene.fluid.blocks.iter().map(|b| b.y[1]).fold(f64::NEG_INFINITY, f64::max);
    let (_, g) = column(scene)?;
    let rho = scene.fluid.rho;
    let mut samples = fv::BottomSamples::default();
    for (_, fluid) in clouds(log)?.into_iter().filter(|(t, _)| *t > after) {
        let sums = fv::bottom_pressure_of(fluid.iter().map(|&(_, y, p)| (y, p)), scene.fluid.spacing, rho, g, depth);
        samples.add(sums, rho * g * depth);
    }
    let noise = samples.noise();
    if noise.samples < 2 {
        return Err(format!("{} particle clouds after t = {after}: need at least 2", noise.samples));
    }
    Ok(noise)
}
