//! Ours: `cosim run dam-break --set fluid.spacing=... --set time.t_end=... --set
//! output.every=1 [the user's --set ...] --quiet --out LOG` as a child, then its log read
//! back: the front after every step (the same definition as the peer's), the fluid's
//! sub-steps, the particle counts.

use crate::scene::{front, Case};
use crate::Error;
use foxglove::messages::packed_element_field::NumericType;
use foxglove::messages::{PackedElementField, PointCloud};
use prost::Message;
use schemas::topics::{FLUID_DIAGNOSTICS, FLUID_PARTICLES};
use std::path::Path;
use std::process::Command;

/// What a run's log says.
#[derive(Debug, Clone, PartialEq)]
pub struct OursRun {
    pub fluid: usize,
    pub boundary: usize,
    /// Sub-steps of the fluid, when every step's diagnostics are in the log (`output.every = 1`).
    pub substeps: Option<u64>,
    /// (T*, Z) at every logged particle snapshot.
    pub history: Vec<(f64, f64)>,
}

/// The part of `/fluid/diagnostics` read here: its tags follow the declaration order of
/// `schemas::topics::FluidDiagnostics` (t, step, substeps, ...).
#[derive(Clone, PartialEq, prost::Message)]
struct SubstepsMsg {
    #[prost(uint32, tag = "3")]
    substeps: u32,
}

/// The `cosim run` command of `case`, logging to `log`.
pub fn command(cosim: &Path, case: &Case, log: &Path) -> Command {
    let mut c = Command::new(cosim);
    c.arg("run").arg(crate::scene::SCENE);
    for o in &case.overrides {
        c.arg("--set").arg(o);
    }
    c.arg("--quiet").arg("--out").arg(log);
    c
}

/// One field of one point as f64 (x, y: float32 or float64; kind: uint8).
fn read(f: &PackedElementField, point: &[u8]) -> Option<f64> {
    let at = f.offset as usize;
    let b = |n: usize| point.get(at..at + n);
    Some(match f.r#type() {
        NumericType::Float32 => f64::from(f32::from_le_bytes(b(4)?.try_into().ok()?)),
        NumericType::Float64 => f64::from_le_bytes(b(8)?.try_into().ok()?),
        NumericType::Uint8 => f64::from(b(1)?[0]),
        _ => return None,
    })
}

/// The (fluid positions, boundary count) of one particle snapshot.
fn snapshot(cloud: &PointCloud) -> Result<(Vec<[f64; 2]>, usize), String> {
    let field = |name: &str| {
        cloud
            .fields
            .iter()
            .find(|f| f.name == name)
            .ok_or_else(|| format!("no field `{name}`"))
    };
    let (fx, fy, fk) = (field("x")?, field("y")?, field("kind")?);
    let stride = cloud.point_stride as usize;
    if stride == 0 {
        return Err("point stride 0".into());
    }
    let (mut fluid, mut boundary) = (Vec::new(), 0);
    for point in cloud.data.chunks_exact(stride) {
        let get = |f: &PackedElementField| read(f, point).ok_or_else(|| format!("field `{}` unreadable", f.name));
        if get(fk)? == fluid_node::Kind::Fluid.code() {
            fluid.push([get(fx)?, get(fy)?]);
        } else {
            boundary += 1;
        }
    }
    Ok((fluid, boundary))
}

/// Read the run of `case` back from its log.
pub fn read_log(log: &Path, case: &Case) -> Result<OursRun, Error> {
    let file = cosim::logread::LogFile::open(log).map_err(|e| Error::RunFailed(e.message()))?;
    let (l0, a, scale) = (case.fluid.spacing, case.a, case.time_scale());
    let mut run = OursRun {
        fluid: 0,
        boundary: 0,
        substeps: None,
        history: Vec::new(),
    };
    let (mut substeps, mut logged) = (0u64, 0u64);
    let torn = file
        .each_message(&[FLUID_PARTICLES, FLUID_DIAGNOSTICS], |topic, t, data| {
            if topic == FLUID_DIAGNOSTICS {
                let d = SubstepsMsg::decode(data).map_err(|e| format!("{topic} at t = {t}: {e}"))?;
                substeps += u64::from(d.substeps);
                logged += 1;
                return Ok(());
            }
            let cloud = PointCloud::decode(data).map_err(|e| format!("{topic} at t = {t}: {e}"))?;
            let (fluid, boundary) = snapshot(&cloud).map_err(|e| format!("{topic} at t = {t}: {e}"))?;
            (run.fluid, run.boundary) = (fluid.len(), boundary);
            run.history.push((t * scale, front(fluid, l0, a)));
            Ok(())
        })
        .map_err(|e| Error::RunFailed(e.message()))?;
    if let Some(why) = torn {
        return Err(Error::RunFailed(format!("{}: the log breaks off: {why}", log.display())));
    }
    if logged >= case.steps {
        run.substeps = Some(substeps);
    }
    if run.history.is_empty() {
        return Err(Error::RunFailed(format!("{}: no {FLUID_PARTICLES} messages", log.display())));
    }
    Ok(run)
}
