//! Reading a run's MCAP log back: the scene it ran, and its messages on chosen topics, in
//! streaming mode (no summary section needed, so the log of a killed run reads up to where it
//! breaks off).

use crate::Error;
use std::path::Path;

/// A log read into memory.
pub struct LogFile {
    /// The path, for messages.
    pub name: String,
    bytes: Vec<u8>,
}

/// `/membrane/state` as protobuf; tags follow the declaration order of
/// `schemas::topics::MembraneState`, which is what the embedded schema says.
#[derive(Clone, PartialEq, prost::Message)]
pub struct MembraneStateMsg {
    #[prost(double, tag = "1")]
    pub t: f64,
    #[prost(uint64, tag = "2")]
    pub step: u64,
    #[prost(double, repeated, tag = "3")]
    pub x: Vec<f64>,
    #[prost(double, repeated, tag = "4")]
    pub eta: Vec<f64>,
    #[prost(double, repeated, tag = "5")]
    pub eta_t: Vec<f64>,
    #[prost(double, tag = "6")]
    pub volume: f64,
    #[prost(double, tag = "7")]
    pub lambda: f64,
    #[prost(uint32, tag = "8")]
    pub iterations: u32,
    #[prost(double, tag = "9")]
    pub residual: f64,
}

/// `/fluid/loads` and `/fluid/returned` (`schemas::topics::FluidLoads`).
#[derive(Clone, PartialEq, prost::Message)]
pub struct LoadsMsg {
    #[prost(double, tag = "1")]
    pub t: f64,
    #[prost(uint64, tag = "2")]
    pub step: u64,
    #[prost(double, repeated, tag = "3")]
    pub x: Vec<f64>,
    #[prost(double, repeated, tag = "4")]
    pub f_p: Vec<f64>,
    #[prost(double, repeated, tag = "5")]
    pub f_v: Vec<f64>,
}

impl LogFile {
    /// Read the log at `path`; one that cannot be read is bad input.
    pub fn open(path: &Path) -> Result<Self, Error> {
        let name = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| Error::bad_input(format!("{name}: cannot read: {e}")))?;
        Ok(Self { name, bytes })
    }

    /// The scene as run: the metadata record `scene`, key `toml`.
    pub fn scene_text(&self) -> Result<String, Error> {
        let bad = |why: String| Error::bad_input(format!("{}: {why}", self.name));
        let reader =
            mcap::read::LinearReader::new(&self.bytes).map_err(|e| bad(format!("not a readable MCAP file: {e}")))?;
        for record in reader {
            let Ok(mcap::records::Record::Metadata(m)) = record else {
                continue;
            };
            if m.name == schemas::topics::SCENE_RECORD {
                if let Some(text) = m.metadata.get("toml") {
                    return Ok(text.clone());
                }
            }
        }
        Err(bad(format!(
            "no scene in the log (the metadata record `{}`): not a log cosim wrote",
            schemas::topics::SCENE_RECORD
        )))
    }

    /// Call `f` with (topic, log time in seconds, data) of every message on one of `topics`;
    /// returns why reading stopped early, if it did after at least one message.
    pub fn each_message(
        &self,
        topics: &[&str],
        f: impl FnMut(&str, f64, &[u8]) -> Result<(), String>,
    ) -> Result<Option<String>, Error> {
        each_message(&self.bytes, topics, f).map_err(|e| Error::bad_input(format!("{}: {e}", self.name)))
    }

    /// Every message on `topic`, decoded as `M`.
    pub fn decode<M: prost::Message + Default>(&self, topic: &str) -> Result<Vec<M>, Error> {
        let mut out = Vec::new();
        self.each_message(&[topic], |_, t, data| {
            out.push(M::decode(data).map_err(|e| format!("{topic} at t = {t}: {e}"))?);
            Ok(())
        })?;
        Ok(out)
    }
}

/// Call `f` with every message on one of `topics` in `bytes`; returns why reading stopped
/// early, if it did after at least one message (what a killed run leaves is still worth
/// reading).
pub fn each_message(
    bytes: &[u8],
    topics: &[&str],
    mut f: impl FnMut(&str, f64, &[u8]) -> Result<(), String>,
) -> Result<Option<String>, String> {
    let stream = mcap::MessageStream::new(bytes).map_err(|e| format!("not a readable MCAP file: {e}"))?;
    let mut read_any = false;
    for m in stream {
        let m = match m {
            Ok(m) => m,
            Err(e) if read_any => return Ok(Some(e.to_string())),
            Err(e) => return Err(format!("not a readable MCAP file: {e}")),
        };
        read_any = true;
        if topics.contains(&m.channel.topic.as_str()) {
            f(&m.channel.topic, m.log_time as f64 / 1e9, &m.data)?;
        }
    }
    Ok(None)
}
