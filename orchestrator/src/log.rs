//! The MCAP log of a run.
//!
//! Messages are written in chunks, and a chunk is closed at least every [`FLUSH_EVERY`] of
//! wall time, so a run that is killed loses only its last fraction of a second; readers that
//! stream (no summary needed) read everything up to there. The scene as run is stored both as
//! a metadata record and as an attachment.

use crate::Error;
use foxglove::Encode;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::time::{Duration, Instant};

pub const FLUSH_EVERY: Duration = Duration::from_millis(200);

pub struct McapLog {
    /// `None`: a log that writes nothing ([`McapLog::discard`]).
    writer: Option<mcap::Writer<BufWriter<File>>>,
    channels: HashMap<&'static str, u16>,
    sequence: u32,
    last_flush: Instant,
    buf: Vec<u8>,
}

fn nanos(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

impl McapLog {
    pub fn create(path: &Path, scene_toml: &str, title: &str) -> Result<Self, Error> {
        let err = |e: mcap::McapError| Error::io(format!("{}: {e}", path.display()));
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            // create_dir_all says "File exists" of a parent that is a file: say what is wrong.
            if let Some(file) = dir.ancestors().find(|a| a.exists()).filter(|a| !a.is_dir()) {
                return Err(Error::io(format!(
                    "{}: cannot create the log: {} is not a directory",
                    path.display(),
                    file.display()
                )));
            }
            std::fs::create_dir_all(dir)
                .map_err(|e| Error::io(format!("{}: cannot create the directory: {e}", dir.display())))?;
        }
        let file = File::create(path).map_err(|e| Error::io(format!("{}: cannot create: {e}", path.display())))?;
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library(concat!("cosim ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(err)?;
        let mut meta = BTreeMap::new();
        meta.insert("toml".to_string(), scene_toml.to_string());
        meta.insert("title".to_string(), title.to_string());
        writer
            .write_metadata(&mcap::records::Metadata {
                name: schemas::topics::SCENE_RECORD.into(),
                metadata: meta,
            })
            .map_err(err)?;
        writer
            .attach(&mcap::Attachment {
                log_time: 0,
                create_time: 0,
                name: "scene.toml".into(),
                media_type: "application/toml".into(),
                data: std::borrow::Cow::Borrowed(scene_toml.as_bytes()),
            })
            .map_err(err)?;
        Ok(Self {
            writer: Some(writer),
            channels: HashMap::new(),
            sequence: 0,
            last_flush: Instant::now(),
            buf: Vec::new(),
        })
    }

    /// A log that writes nothing, for work whose caller asked for none.
    pub fn discard() -> Self {
        Self {
            writer: None,
            channels: HashMap::new(),
            sequence: 0,
            last_flush: Instant::now(),
            buf: Vec::new(),
        }
    }

    fn channel<T: Encode>(
        &mut self,
        writer: &mut mcap::Writer<BufWriter<File>>,
        topic: &'static str,
    ) -> Result<u16, Error> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let err = |e: mcap::McapError| Error::io(format!("MCAP channel {topic}: {e}"));
        let schema_id = match schemas::topics::schema::<T>() {
            Some(s) => writer.add_schema(&s.name, &s.encoding, &s.data).map_err(err)?,
            None => 0,
        };
        let id = writer
            .add_channel(schema_id, topic, &T::get_message_encoding(), &BTreeMap::new())
            .map_err(err)?;
        self.channels.insert(topic, id);
        Ok(id)
    }

    /// Log `msg` on `topic` at simulation time `t`.
    pub fn write<T: Encode>(&mut self, topic: &'static str, t: f64, msg: &T) -> Result<(), Error> {
        let Some(mut writer) = self.writer.take() else {
            return Ok(());
        };
        let written = self.write_with(&mut writer, topic, t, msg);
        self.writer = Some(writer);
        written
    }

    fn write_with<T: Encode>(
        &mut self,
        writer: &mut mcap::Writer<BufWriter<File>>,
        topic: &'static str,
        t: f64,
        msg: &T,
    ) -> Result<(), Error> {
        let channel_id = self.channel::<T>(writer, topic)?;
        self.buf.clear();
        msg.encode(&mut self.buf)
            .map_err(|e| Error::io(format!("encoding {topic}: {e:?}")))?;
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: nanos(t),
            publish_time: nanos(t),
        };
        writer
            .write_to_known_channel(&header, &self.buf)
            .map_err(|e| Error::io(format!("writing {topic}: {e}")))?;
        if self.last_flush.elapsed() >= FLUSH_EVERY {
            // Close the current chunk and push it to the file.
            self.last_flush = Instant::now();
            writer
                .flush()
                .map_err(|e| Error::io(format!("flushing the MCAP log: {e}")))?;
        }
        Ok(())
    }

    /// Write the summary and footer.
    pub fn finish(self) -> Result<(), Error> {
        if let Some(mut writer) = self.writer {
            writer
                .finish()
                .map_err(|e| Error::io(format!("closing the MCAP log: {e}")))?;
        }
        Ok(())
    }
}
