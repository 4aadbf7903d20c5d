//! The MCAP log of a run.
//!
//! Messages are written in chunks, and a chunk is closed at least every [`FLUSH_EVERY`] of
//! wall time, so a run that is killed loses only its last fraction of a second; readers that
//! stream (no summary needed) read everything up to there. The scene as run is stored both as
//! a metadata record and as an attachment.
//!
//! The log is owned: the run holds an exclusive lock (`flock`) on the file while it writes,
//! taken before the file is emptied, so a second run to the same file is refused and cannot
//! spoil the first one's log. The lock, not a temporary name renamed at the end, because a
//! run that is killed then leaves its log where the user looks, readable up to its last
//! chunk, and the kernel drops the lock whatever way the process ends.
//!
//! A write that fails (a full disk) stops the log: nothing more is written after it, the file
//! is cut back to its last complete record and given a valid end where space allows.

use crate::Error;
use foxglove::Encode;
use std::collections::{BTreeMap, HashMap};
use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

pub const FLUSH_EVERY: Duration = Duration::from_millis(200);

/// What the MCAP writer writes to: the log's file, or in tests a stand-in for a disk that fills.
pub(crate) trait Storage: Write + Seek + Send {}
impl<T: Write + Seek + Send> Storage for T {}

/// The first write error, as the OS gave it.
type FirstError = Arc<OnceLock<(io::ErrorKind, String)>>;

/// The log's storage as the MCAP writer sees it: after the first failed write or seek it
/// refuses everything, so nothing lands after a torn record (not the writer's later calls,
/// nor its drop, nor the buffer's flush on drop).
struct Sink {
    inner: Box<dyn Storage>,
    failed: FirstError,
}

impl Sink {
    fn guard<T>(&mut self, op: impl FnOnce(&mut dyn Storage) -> io::Result<T>) -> io::Result<T> {
        if let Some((kind, _)) = self.failed.get() {
            return Err(io::Error::new(*kind, "the log stopped at an earlier write error"));
        }
        op(&mut *self.inner).inspect_err(|e| {
            let _ = self.failed.set((e.kind(), e.to_string()));
        })
    }
}

impl Write for Sink {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.guard(|w| w.write(buf))
    }
    fn flush(&mut self) -> io::Result<()> {
        self.guard(|w| w.flush())
    }
}

impl Seek for Sink {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        self.guard(|w| w.seek(pos))
    }
}

type Writer = mcap::Writer<BufWriter<Sink>>;

/// The file a log is written to, locked for the run.
struct Owned {
    path: PathBuf,
    /// Holds the lock, and cuts the file back after a failed write.
    file: File,
    failed: FirstError,
}

pub struct McapLog {
    /// `None`: a log that writes nothing ([`McapLog::discard`]), or one stopped by a write
    /// error (then `owned` is kept).
    writer: Option<Writer>,
    owned: Option<Owned>,
    channels: HashMap<&'static str, u16>,
    sequence: u32,
    last_flush: Instant,
    buf: Vec<u8>,
    /// The live server that gets every message too (`cosim run --live`).
    live: Option<crate::live::Live>,
}

fn nanos(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

/// Make `path`'s folder; a parent that is a file is named as such.
pub(crate) fn make_parent(path: &Path) -> Result<(), Error> {
    let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) else {
        return Ok(());
    };
    // create_dir_all says "File exists" of a parent that is a file: say what is wrong.
    if let Some(file) = dir.ancestors().find(|a| a.exists()).filter(|a| !a.is_dir()) {
        return Err(Error::io(format!(
            "{}: cannot create the log: {} is not a directory",
            path.display(),
            file.display()
        )));
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io(format!("{}: cannot create the directory: {e}", dir.display())))
}

/// Open `path` for the log and own it: lock it (a regular file), then empty it. Opened
/// without truncating, so a file another run is writing is refused before it is touched.
fn open_owned(path: &Path) -> Result<File, Error> {
    let name = path.display();
    let file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(|e| Error::io(format!("{name}: cannot create: {e}")))?;
    let regular = file.metadata().is_ok_and(|m| m.is_file());
    if !regular {
        // A device (/dev/null, /dev/full) or a pipe: nothing to own or empty.
        return Ok(file);
    }
    lock(&file, path, "wait for it to end, or give this run another --out")?;
    file.set_len(0)
        .map_err(|e| Error::io(format!("{name}: cannot empty: {e}")))?;
    Ok(file)
}

/// Err (bad input) if `out` names the file `input` is read from: writing it would empty the
/// input first. `what`: the command's word for its output (`--out`).
pub(crate) fn refuse_overwriting(input: &Path, out: &Path, what: &str) -> Result<(), Error> {
    use std::os::unix::fs::MetadataExt;
    let (Ok(a), Ok(b)) = (std::fs::metadata(input), std::fs::metadata(out)) else {
        return Ok(());
    };
    if a.is_file() && (a.dev(), a.ino()) == (b.dev(), b.ino()) {
        return Err(Error::bad_input(format!(
            "{what} {} is {}, the log being read: writing it would destroy it; give {what} another path",
            out.display(),
            input.display()
        )));
    }
    Ok(())
}

/// Lock `file` (at `path`) for this process, or say that a live run is writing it (and
/// `what_then`: what the user can do).
fn lock(file: &File, path: &Path, what_then: &str) -> Result<(), Error> {
    let name = path.display();
    match file.try_lock() {
        Ok(()) => Ok(()),
        Err(std::fs::TryLockError::WouldBlock) => Err(Error::io(format!(
            "{name}: another run is writing this log (it holds the file's lock); {what_then}"
        ))),
        Err(std::fs::TryLockError::Error(e)) => Err(Error::io(format!("{name}: cannot lock: {e}"))),
    }
}

impl McapLog {
    pub fn create(path: &Path, scene_toml: &str, title: &str) -> Result<Self, Error> {
        Self::create_with(path, scene_toml, title, |file| {
            file.try_clone().map(|f| Box::new(f) as Box<dyn Storage>)
        })
    }

    /// [`McapLog::create`], writing through `storage` made from the owned file.
    pub(crate) fn create_with(
        path: &Path,
        scene_toml: &str,
        title: &str,
        storage: impl FnOnce(&File) -> io::Result<Box<dyn Storage>>,
    ) -> Result<Self, Error> {
        make_parent(path)?;
        let file = open_owned(path)?;
        let inner = storage(&file).map_err(|e| Error::io(format!("{}: cannot open: {e}", path.display())))?;
        let failed = FirstError::default();
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library(concat!("cosim ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(Sink {
                inner,
                failed: failed.clone(),
            }));
        let mut log = Self {
            writer: None,
            owned: Some(Owned {
                path: path.to_path_buf(),
                file,
                failed,
            }),
            ..Self::discard()
        };
        match writer {
            Ok(w) => log.writer = Some(w),
            Err(e) => return Err(log.stop(format!("writing the log's header: {e}"))),
        }
        log.write_scene(scene_toml, title)?;
        Ok(log)
    }

    fn write_scene(&mut self, scene_toml: &str, title: &str) -> Result<(), Error> {
        let Some(writer) = self.writer.as_mut() else {
            return Ok(());
        };
        let mut meta = BTreeMap::new();
        meta.insert("toml".to_string(), scene_toml.to_string());
        meta.insert("title".to_string(), title.to_string());
        let written = writer
            .write_metadata(&mcap::records::Metadata {
                name: schemas::topics::SCENE_RECORD.into(),
                metadata: meta,
            })
            .and_then(|()| {
                writer.attach(&mcap::Attachment {
                    log_time: 0,
                    create_time: 0,
                    name: "scene.toml".into(),
                    media_type: "application/toml".into(),
                    data: std::borrow::Cow::Borrowed(scene_toml.as_bytes()),
                })
            });
        written.map_err(|e| self.stop(format!("writing the scene: {e}")))
    }

    /// A log that writes nothing, for work whose caller asked for none.
    pub fn discard() -> Self {
        Self {
            writer: None,
            owned: None,
            channels: HashMap::new(),
            sequence: 0,
            last_flush: Instant::now(),
            buf: Vec::new(),
            live: None,
        }
    }

    /// Send every message from now on to `live` as well; it stops when the log is finished
    /// or dropped.
    pub(crate) fn serve_live(&mut self, live: crate::live::Live) {
        self.live = Some(live);
    }

    /// Whether a write error stopped the log.
    pub fn failed(&self) -> bool {
        self.owned.as_ref().is_some_and(|o| o.failed.get().is_some())
    }

    fn channel<T: Encode>(
        writer: &mut Writer,
        channels: &mut HashMap<&'static str, u16>,
        topic: &'static str,
    ) -> mcap::McapResult<u16> {
        if let Some(&id) = channels.get(topic) {
            return Ok(id);
        }
        let schema_id = match schemas::topics::schema::<T>() {
            Some(s) => writer.add_schema(&s.name, &s.encoding, &s.data)?,
            None => 0,
        };
        let id = writer.add_channel(schema_id, topic, &T::get_message_encoding(), &BTreeMap::new())?;
        channels.insert(topic, id);
        Ok(id)
    }

    /// Log `msg` on `topic` at simulation time `t` (and send it live, after the log has it).
    pub fn write<T: Encode>(&mut self, topic: &'static str, t: f64, msg: &T) -> Result<(), Error> {
        if self.writer.is_none() && self.live.is_none() {
            return Ok(());
        }
        self.buf.clear();
        msg.encode(&mut self.buf)
            .map_err(|e| Error::io(format!("encoding {topic}: {e:?}")))?;
        let logged = self.record::<T>(topic, t);
        if let Some(live) = self.live.as_mut() {
            live.publish(topic, &T::get_message_encoding(), schemas::topics::schema::<T>, nanos(t), &self.buf)?;
        }
        logged
    }

    /// Write the message encoded in `buf` to the file, if the log writes one.
    fn record<T: Encode>(&mut self, topic: &'static str, t: f64) -> Result<(), Error> {
        let Some(writer) = self.writer.as_mut() else {
            return Ok(());
        };
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: 0,
            sequence: self.sequence,
            log_time: nanos(t),
            publish_time: nanos(t),
        };
        let flush = self.last_flush.elapsed() >= FLUSH_EVERY;
        let written = Self::channel::<T>(writer, &mut self.channels, topic)
            .and_then(|channel_id| {
                writer.write_to_known_channel(&mcap::records::MessageHeader { channel_id, ..header }, &self.buf)
            })
            // Close the current chunk and push it to the file.
            .and_then(|()| if flush { writer.flush() } else { Ok(()) });
        if flush {
            self.last_flush = Instant::now();
        }
        written.map_err(|e| self.stop(format!("writing {topic}: {e}")))
    }

    /// Write the summary and footer, and have the file on disk before the run reports done.
    pub fn finish(mut self) -> Result<(), Error> {
        match self.writer.as_mut().map(|w| w.finish()) {
            Some(Err(e)) => Err(self.stop(format!("closing the log: {e}"))),
            Some(Ok(_)) => self.sync(),
            None => Ok(()),
        }
    }

    /// Push the file to the disk (a regular one: a device has nothing to keep).
    fn sync(&self) -> Result<(), Error> {
        let Some(o) = self.owned.as_ref().filter(|o| o.file.metadata().is_ok_and(|m| m.is_file())) else {
            return Ok(());
        };
        o.file
            .sync_data()
            .map_err(|e| Error::io(format!("{}: writing the log to disk: {e}", o.path.display())))
    }

    /// After a write error: write nothing more, leave the file readable, and say what failed
    /// (`what`, when the OS gave no error of its own) and what the file holds now.
    fn stop(&mut self, what: String) -> Error {
        // Dropped, the writer tries to finish: the sink refuses it.
        self.writer = None;
        let Some(owned) = &self.owned else {
            return Error::io(what);
        };
        let name = owned.path.display();
        let cause = owned
            .failed
            .get()
            .map_or(what, |(_, os)| format!("writing the log: {os}"));
        let state = match end_torn(&owned.file) {
            Ok(Some(true)) => "it is readable up to its last complete chunk, with a valid end".to_string(),
            Ok(Some(false)) => "it is readable up to its last complete chunk (no space left for its end)".to_string(),
            Ok(None) => "it is a device, not a file: nothing of it is kept".to_string(),
            Err(e) => format!("it could not be repaired: {e}"),
        };
        Error::io(format!("{name}: {cause}; {state}"))
    }
}

/// Cut the log of a run that stopped writing back to its last complete record and give it an
/// end; `Some(false)` if there was no room for the end (the cut log still streams), `None` for
/// a file that is not a regular one.
fn end_torn(file: &File) -> io::Result<Option<bool>> {
    if !file.metadata()?.is_file() {
        return Ok(None);
    }
    let bytes = read_all(file)?;
    // Torn inside the opening magic: nothing to keep.
    let keep = crate::logread::check(&bytes).map_or(0, |e| e.data_end);
    end_at(file, &bytes, keep).map(Some)
}

/// The whole of `file`, from the start (a writer's handle may share its file offset).
fn read_all(file: &File) -> io::Result<Vec<u8>> {
    let mut bytes = vec![0; file.metadata()?.len() as usize];
    file.read_exact_at(&mut bytes, 0)?;
    Ok(bytes)
}

/// Cut the log `file` (holding `bytes`) to its first `keep` bytes and give it a data end, a
/// footer and the closing magic, so every standard reader reads it; false if there was no
/// room for the end (then it is left cut, which still streams).
fn end_at(file: &File, bytes: &[u8], keep: usize) -> io::Result<bool> {
    file.set_len(keep as u64)?;
    let (start, kept) = match keep < mcap::MAGIC.len() {
        true => (mcap::MAGIC.to_vec(), mcap::MAGIC),
        false => (Vec::new(), &bytes[..keep]),
    };
    let end = [start, data_end_and_footer(crc32fast::hash(kept))].concat();
    match file.write_all_at(&end, keep as u64).and_then(|()| file.sync_data()) {
        Ok(()) => Ok(true),
        Err(_) => file.set_len(keep as u64).map(|()| false),
    }
}

/// What [`repair`] did to a log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Repaired {
    /// It was finished already: left as it was.
    Finished,
    /// Cut back to its last complete record, `kept` of its bytes, and ended.
    Ended { kept: usize, cut: usize },
}

/// End the log at `path` that a run left unfinished (killed with SIGKILL, the machine went
/// down): cut it back to its last complete record and give it a valid end, so readers that
/// need one (Python's `mcap` stops at a torn chunk) read it. A log a live run is writing is
/// refused (its lock), and so is a damaged one (cutting it would lose more than a torn end).
pub fn repair(path: &Path) -> Result<Repaired, Error> {
    let name = path.display();
    let file = OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)
        .map_err(|e| Error::bad_input(format!("{name}: cannot open: {e}")))?;
    lock(&file, path, "it ends its log itself")?;
    let bytes = read_all(&file).map_err(|e| Error::io(format!("{name}: cannot read: {e}")))?;
    let extent = crate::logread::check(&bytes).map_err(|d| Error::bad_input(format!("{name}: {d}; not repaired")))?;
    if extent.finished {
        return Ok(Repaired::Finished);
    }
    match end_at(&file, &bytes, extent.data_end) {
        Ok(true) => Ok(Repaired::Ended {
            kept: extent.data_end,
            cut: bytes.len() - extent.data_end,
        }),
        Ok(false) => Err(Error::io(format!(
            "{name}: no space left to end the log (it is cut back to its last complete record)"
        ))),
        Err(e) => Err(Error::io(format!("{name}: cannot repair: {e}"))),
    }
}

/// A data end record with the data section's CRC `crc`, a footer without a summary, and the
/// closing magic.
fn data_end_and_footer(crc: u32) -> Vec<u8> {
    use mcap::records::op;
    let mut end = vec![op::DATA_END];
    end.extend(4u64.to_le_bytes());
    end.extend(crc.to_le_bytes());
    end.push(op::FOOTER);
    end.extend(20u64.to_le_bytes());
    // summary start, summary offset start: none; summary CRC: none.
    end.extend([0u8; 20]);
    end.extend_from_slice(mcap::MAGIC);
    end
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scratch::TempDir;

    /// A disk that is full past `cap` bytes: writes beyond it fail with ENOSPC, one that
    /// crosses it lands in part, as the kernel does.
    struct FullAt {
        file: File,
        cap: u64,
    }

    impl Write for FullAt {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            let room = self.cap.saturating_sub(self.file.stream_position()?);
            if room == 0 && !buf.is_empty() {
                return Err(io::Error::from_raw_os_error(28));
            }
            self.file.write(&buf[..buf.len().min(room as usize)])
        }
        fn flush(&mut self) -> io::Result<()> {
            self.file.flush()
        }
    }

    impl Seek for FullAt {
        fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
            self.file.seek(pos)
        }
    }

    /// A message of `i`: 400 bytes that zstd cannot shrink much.
    fn message(i: u64) -> schemas::topics::RunSummary {
        let mut x = i.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let text = (0..400)
            .map(|_| {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
                char::from(b'a' + (x >> 59) as u8)
            })
            .collect();
        schemas::topics::RunSummary {
            steps: i,
            t_end: 0.0,
            wall_seconds: 0.0,
            max_volume_error: 0.0,
            energy_start: 0.0,
            energy_end: 0.0,
            seconds_per_step: 0.0,
            steps_planned: 0,
            interrupted: false,
            stopped_by: text,
            work_external: 0.0,
            work_fluid: 0.0,
            dissipated_membrane: 0.0,
            dissipated_fluid: 0.0,
        }
    }

    const MESSAGES: u64 = 300;

    /// Write [`MESSAGES`] messages (a chunk every 20) to `path` through a disk full at `cap`;
    /// the error that stopped it, if one did.
    fn write_log(path: &Path, cap: u64) -> Option<Error> {
        let full = |file: &File| -> io::Result<Box<dyn Storage>> {
            Ok(Box::new(FullAt {
                file: file.try_clone()?,
                cap,
            }))
        };
        let mut log = match McapLog::create_with(path, "a = 1", "test", full) {
            Ok(log) => log,
            Err(e) => return Some(e),
        };
        for i in 1..=MESSAGES {
            if i % 20 == 0 {
                log.last_flush = Instant::now() - FLUSH_EVERY;
            }
            if let Err(e) = log.write("/run/summary", i as f64, &message(i)) {
                assert!(log.failed());
                return Some(e);
            }
        }
        log.finish().err()
    }

    /// The messages a log holds, read as a stream, and whether its summary reads.
    fn read_back(bytes: &[u8]) -> Vec<u64> {
        use prost::Message;
        mcap::MessageStream::new(bytes)
            .expect("the log starts as MCAP")
            .map(|m| {
                let m = m.expect("every message of the log reads");
                crate::logread::RunSummaryMsg::decode(&*m.data).expect("decodes").steps
            })
            .collect()
    }

    #[test]
    fn a_full_disk_at_any_byte_leaves_a_log_that_reads_up_to_its_last_chunk() {
        let dir = TempDir::create("log-full-disk").unwrap();
        let whole = dir.join("whole.mcap");
        assert_eq!(write_log(&whole, u64::MAX), None);
        let size = std::fs::metadata(&whole).unwrap().len();
        let extent = crate::logread::check(&std::fs::read(&whole).unwrap()).expect("a finished log checks");
        assert!(extent.finished);
        let mut caps: Vec<u64> = (0..200).map(|k| size * k / 200).collect();
        caps.extend([1, 7, 8, 9, size - 1, size - 8, size - 9]);
        for cap in caps {
            let path = dir.join(&format!("full-at-{cap}.mcap"));
            let e =
                write_log(&path, cap).unwrap_or_else(|| panic!("a disk full at {cap} of {size} bytes went unnoticed"));
            let text = e.to_string();
            assert!(
                text.contains(path.to_str().unwrap()) && text.contains("os error 28"),
                "{cap}: {text}"
            );
            assert!(text.contains("with a valid end"), "{cap}: {text}");
            let bytes = std::fs::read(&path).unwrap();
            let extent = crate::logread::check(&bytes).unwrap_or_else(|d| panic!("{cap}: {d}"));
            assert!(extent.finished, "{cap}: the log has an end");
            // The seeking reader: a footer without a summary.
            mcap::Summary::read(&bytes).unwrap_or_else(|e| panic!("{cap}: {e}"));
            let steps = read_back(&bytes);
            assert_eq!(
                steps,
                (1..=steps.len() as u64).collect::<Vec<_>>(),
                "{cap}: the messages are a prefix"
            );
            if cap > size * 3 / 4 {
                assert!(
                    steps.len() >= 200,
                    "{cap}: {} of the chunks written were kept",
                    steps.len()
                );
            }
        }
    }

    #[test]
    fn a_second_log_on_a_file_being_written_is_refused_and_spoils_nothing() {
        let dir = TempDir::create("log-owned").unwrap();
        let path = dir.join("owned.mcap");
        let mut first = McapLog::create(&path, "a = 1", "first").unwrap();
        first.write("/run/summary", 1.0, &message(1)).unwrap();
        let second = McapLog::create(&path, "a = 2", "second")
            .err()
            .expect("the second log is refused");
        assert!(
            second.to_string().contains("another run is writing this log"),
            "{second}"
        );
        first.write("/run/summary", 2.0, &message(2)).unwrap();
        first.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert!(crate::logread::check(&bytes).unwrap().finished);
        assert_eq!(read_back(&bytes), [1, 2]);
        // Once the first is done, the file is free again.
        McapLog::create(&path, "a = 2", "third").unwrap().finish().unwrap();
    }

    #[test]
    fn a_flipped_byte_anywhere_in_a_log_is_found() {
        let dir = TempDir::create("log-flipped").unwrap();
        let path = dir.join("small.mcap");
        let mut log = McapLog::create(&path, "a = 1", "small").unwrap();
        for i in 1..=6 {
            log.last_flush = Instant::now() - FLUSH_EVERY;
            log.write("/run/summary", i as f64, &message(i)).unwrap();
        }
        log.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let whole = crate::logread::check(&bytes).unwrap();
        for at in 0..bytes.len() {
            let mut flipped = bytes.clone();
            flipped[at] ^= 0x10;
            // Damage, or (a length, an opcode, the end magic) a log that no longer ends as
            // it did: never read as the whole log.
            if let Ok(extent) = crate::logread::check(&flipped) {
                assert_ne!(extent, whole, "a flipped byte {at} of {} went unnoticed", bytes.len());
            }
        }
    }
}
