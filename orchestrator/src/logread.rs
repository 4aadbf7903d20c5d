//! Reading a run's MCAP log back: the scene it ran, and its messages on chosen topics, in
//! streaming mode (no summary section needed, so the log of a killed run reads up to where it
//! breaks off). Every log is checked first: a CRC that does not match is reported with its
//! byte offset rather than read as if it were data.

use crate::Error;
use foxglove::messages::packed_element_field::NumericType;
use foxglove::messages::{PackedElementField, PointCloud};
use schemas::particle::Kind;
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

/// `/run/summary` (`schemas::topics::RunSummary`).
#[derive(Clone, PartialEq, prost::Message)]
pub struct RunSummaryMsg {
    #[prost(uint64, tag = "1")]
    pub steps: u64,
    #[prost(double, tag = "2")]
    pub t_end: f64,
    #[prost(double, tag = "3")]
    pub wall_seconds: f64,
    #[prost(double, tag = "4")]
    pub max_volume_error: f64,
    #[prost(double, tag = "5")]
    pub energy_start: f64,
    #[prost(double, tag = "6")]
    pub energy_end: f64,
    #[prost(double, tag = "7")]
    pub seconds_per_step: f64,
    #[prost(uint64, tag = "8")]
    pub steps_planned: u64,
    #[prost(bool, tag = "9")]
    pub interrupted: bool,
    #[prost(string, tag = "10")]
    pub stopped_by: String,
    #[prost(double, tag = "11")]
    pub work_external: f64,
    #[prost(double, tag = "12")]
    pub work_fluid: f64,
    #[prost(double, tag = "13")]
    pub dissipated_membrane: f64,
    #[prost(double, tag = "14")]
    pub dissipated_fluid: f64,
}

impl LogFile {
    /// Read the log at `path` and check it ([`check`]); one that cannot be read, or is
    /// damaged, is bad input (a torn one, as a killed run or a run under way leaves it, reads
    /// up to its last complete record).
    pub fn open(path: &Path) -> Result<Self, Error> {
        let name = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| Error::bad_input(format!("{name}: cannot read: {e}")))?;
        check(&bytes).map_err(|d| Error::bad_input(format!("{name}: {d}")))?;
        Ok(Self { name, bytes })
    }

    /// The whole file.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes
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

/// Where a log stands, from a walk over its records.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Extent {
    /// The end of the last complete record of the data section: where a torn log is cut
    /// back to before it is given an end.
    pub data_end: usize,
    /// It ends as a finished log does: data end, summary, footer and the closing magic.
    pub finished: bool,
}

/// Where a log is damaged (a CRC that does not match, a chunk that does not decompress), as
/// opposed to torn (cut off after its last complete record, as a killed run leaves it).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("damaged at byte {offset}: {what}")]
pub struct Damage {
    pub offset: usize,
    pub what: String,
}

/// Bytes of a record's opcode and length.
const RECORD_HEAD: usize = 9;
/// Bytes of the footer record (opcode, length, summary start, summary offset start, CRC).
const FOOTER_LEN: usize = RECORD_HEAD + 20;

/// Walk the records of a log, checking every chunk's CRC, the data section's and the
/// summary's (where the writer recorded them). A log cut off inside a record is not damaged:
/// the walk ends at its last complete record.
pub fn check(bytes: &[u8]) -> Result<Extent, Damage> {
    let magic = mcap::MAGIC.len();
    if bytes.len() < magic || bytes[..magic] != *mcap::MAGIC {
        return Err(Damage {
            offset: 0,
            what: "not an MCAP file (it does not start with the MCAP magic)".into(),
        });
    }
    let (mut offset, mut chunks) = (magic, 0);
    while let Some((op, body)) = record_at(bytes, offset) {
        let damaged = |what: String| Damage { offset, what };
        match op {
            mcap::records::op::CHUNK => {
                chunks += 1;
                check_chunk(body).map_err(|e| damaged(format!("chunk {chunks}: {e}")))?;
            }
            mcap::records::op::DATA_END => {
                let saved = u32::from_le_bytes(body.get(..4).and_then(|b| b.try_into().ok()).unwrap_or_default());
                let calculated = crc32fast::hash(&bytes[..offset]);
                if saved != 0 && saved != calculated {
                    return Err(damaged(format!(
                        "the data section's CRC does not match (saved {saved:08x}, calculated {calculated:08x})"
                    )));
                }
                return Ok(Extent {
                    data_end: offset,
                    finished: check_footer(bytes, offset + RECORD_HEAD + body.len())?,
                });
            }
            _ => {}
        }
        offset += RECORD_HEAD + body.len();
    }
    Ok(Extent {
        data_end: offset,
        finished: false,
    })
}

/// The opcode and body of the record at `offset`, if all of it is there.
fn record_at(bytes: &[u8], offset: usize) -> Option<(u8, &[u8])> {
    let head = bytes.get(offset..offset.checked_add(RECORD_HEAD)?)?;
    let len = usize::try_from(u64::from_le_bytes(head[1..].try_into().ok()?)).ok()?;
    let start = offset + RECORD_HEAD;
    Some((head[0], bytes.get(start..start.checked_add(len)?)?))
}

/// A chunk decompresses to the size and the CRC its header gives (when it gives one). Checked
/// on the data as it streams out, before any record inside is parsed.
fn check_chunk(body: &[u8]) -> Result<(), String> {
    let Ok(mcap::records::Record::Chunk { header, data }) = mcap::read::parse_record(mcap::records::op::CHUNK, body)
    else {
        return Err("its header does not parse".into());
    };
    if header.uncompressed_crc == 0 {
        return Ok(());
    }
    let mut out = Hashed {
        hasher: crc32fast::Hasher::new(),
        len: 0,
        limit: header.uncompressed_size,
    };
    match header.compression.as_str() {
        "" => std::io::Write::write_all(&mut out, &data),
        "zstd" => zstd::stream::copy_decode(&*data, &mut out),
        other => return Err(format!("its compression `{other}` is not one cosim reads")),
    }
    .map_err(|e| format!("it does not decompress: {e}"))?;
    if out.len != header.uncompressed_size {
        return Err(format!(
            "it decompresses to {} bytes, its header says {}",
            out.len, header.uncompressed_size
        ));
    }
    let calculated = out.hasher.finalize();
    match calculated == header.uncompressed_crc {
        true => Ok(()),
        false => Err(format!(
            "its CRC does not match (saved {:08x}, calculated {calculated:08x})",
            header.uncompressed_crc
        )),
    }
}

/// A sink that hashes what it is given, refusing more than `limit` bytes.
struct Hashed {
    hasher: crc32fast::Hasher,
    len: u64,
    limit: u64,
}

impl std::io::Write for Hashed {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.len += buf.len() as u64;
        if self.len > self.limit {
            return Err(std::io::Error::other(format!(
                "more than the {} bytes its header says",
                self.limit
            )));
        }
        self.hasher.update(buf);
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// Whether the log ends with a footer and the closing magic (a finished log); damage if the
/// footer's summary CRC does not match, or its summary does not start at `summary`, where the
/// data end record ends.
fn check_footer(bytes: &[u8], summary: usize) -> Result<bool, Damage> {
    let magic = mcap::MAGIC.len();
    let Some(at) = bytes.len().checked_sub(magic + FOOTER_LEN) else {
        return Ok(false);
    };
    let footer = &bytes[at..bytes.len() - magic];
    if bytes[bytes.len() - magic..] != *mcap::MAGIC || footer[0] != mcap::records::op::FOOTER {
        return Ok(false);
    }
    let field = |i: usize| {
        u64::from_le_bytes(
            footer[RECORD_HEAD + 8 * i..RECORD_HEAD + 8 * (i + 1)]
                .try_into()
                .unwrap(),
        )
    };
    let saved = u32::from_le_bytes(footer[FOOTER_LEN - 4..].try_into().unwrap());
    // The CRC covers the summary section (starting where the footer says, or at the footer
    // itself when there is none) up to the CRC field.
    let start = match usize::try_from(field(0)) {
        Ok(0) => at,
        Ok(s) => s,
        Err(_) => usize::MAX,
    };
    if start != summary {
        return Err(Damage {
            offset: at,
            what: format!("the summary starts at byte {start} by the footer, but the data section ends at {summary}"),
        });
    }
    let calculated = crc32fast::hash(&bytes[start..bytes.len() - magic - 4]);
    if saved != 0 && saved != calculated {
        return Err(Damage {
            offset: start,
            what: format!("the summary section's CRC does not match (saved {saved:08x}, calculated {calculated:08x})"),
        });
    }
    Ok(true)
}

/// A particle of a logged point cloud (`/fluid/particles`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CloudParticle {
    pub x: f64,
    pub y: f64,
    pub p: f64,
    pub id: u32,
    /// `None`: a code that is no kind's (not drawn).
    pub kind: Option<Kind>,
}

/// The particles of a point cloud, reading each field by its declared offset and type (x and y
/// are needed; without p, kind or id a particle is drawn as fluid at zero pressure, id its index).
pub fn cloud_particles(cloud: &PointCloud) -> Result<Vec<CloudParticle>, String> {
    let stride = cloud.point_stride as usize;
    if stride == 0 {
        return Err("point stride 0".into());
    }
    let field = |name: &str| cloud.fields.iter().find(|f| f.name == name);
    let (Some(fx), Some(fy)) = (field("x"), field("y")) else {
        return Err("no x and y fields".into());
    };
    let (fp, fid, fkind) = (field("p"), field("id"), field("kind"));
    let mut out = Vec::with_capacity(cloud.data.len() / stride);
    for (i, point) in cloud.data.chunks_exact(stride).enumerate() {
        let get = |f: &PackedElementField| read(f, point).ok_or_else(|| format!("field {} beyond the point", f.name));
        let opt = |f: Option<&PackedElementField>, default: f64| f.map_or(Ok(default), get);
        out.push(CloudParticle {
            x: get(fx)?,
            y: get(fy)?,
            p: opt(fp, 0.0)?,
            id: opt(fid, i as f64)? as u32,
            kind: Kind::from_code(opt(fkind, 0.0)?),
        });
    }
    Ok(out)
}

/// One field of one point, as f64; `None` if it lies outside the point or has no numeric type.
fn read(f: &PackedElementField, point: &[u8]) -> Option<f64> {
    let at = f.offset as usize;
    let bytes = |n: usize| point.get(at..at + n);
    Some(match f.r#type() {
        NumericType::Uint8 => bytes(1)?[0] as f64,
        NumericType::Int8 => bytes(1)?[0] as i8 as f64,
        NumericType::Uint16 => u16::from_le_bytes(bytes(2)?.try_into().ok()?) as f64,
        NumericType::Int16 => i16::from_le_bytes(bytes(2)?.try_into().ok()?) as f64,
        NumericType::Uint32 => u32::from_le_bytes(bytes(4)?.try_into().ok()?) as f64,
        NumericType::Int32 => i32::from_le_bytes(bytes(4)?.try_into().ok()?) as f64,
        NumericType::Float32 => f32::from_le_bytes(bytes(4)?.try_into().ok()?) as f64,
        NumericType::Float64 => f64::from_le_bytes(bytes(8)?.try_into().ok()?),
        NumericType::Unknown => return None,
    })
}
