//! Checkpoint blobs: the one place that turns a saved state into bytes and back (serde +
//! bincode), so every node and the orchestrator write the same frame and a resumed run can
//! trust what it reads.
//!
//! A blob is `MAGIC`, the format version (u32, little endian), then the bincode of a
//! [`Header`] and the body, then the SHA-256 of everything before it. The checksum catches a
//! damaged file before bincode can read nonsense from it; the header says what the blob holds
//! (a role, or `run`), the scene it belongs to and the step it was taken after.

use crate::scene::{OutputSection, RunSection, Scene};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::Path;

/// The first bytes of every checkpoint.
pub const MAGIC: &[u8; 8] = b"COSIMCKP";
/// Bumped whenever a saved type changes: a blob of another version is refused.
pub const FORMAT_VERSION: u32 = 2;
const CHECKSUM_LEN: usize = 32;

/// What a blob says about itself.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Header {
    /// `membrane`, `fluid` (a node's state) or `run` (the whole run).
    pub kind: String,
    /// [`scene_hash`] of the scene the state belongs to.
    pub scene_hash: String,
    /// The step the state was taken after.
    pub step: u64,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CheckpointError {
    #[error("not a cosim checkpoint (it does not start with {:?})", std::str::from_utf8(MAGIC).unwrap_or(""))]
    NotACheckpoint,
    #[error("checkpoint format version {found}, but this cosim reads version {expected}")]
    Version { found: u32, expected: u32 },
    #[error("damaged: {0}")]
    Damaged(String),
    #[error("holds the {found} state where the {expected} state was expected")]
    Kind { found: String, expected: String },
    #[error("belongs to another scene (scene hash {found}, this scene's is {expected}): only time.t_end, output.* and run.* may change on resume")]
    Scene { found: String, expected: String },
    #[error("cannot be encoded: {0}")]
    Encode(String),
}

/// A hash of everything in `scene` that sets the physics: the resolved scene without
/// `time.t_end`, `output.*` and `run.*`, which a resumed run may change.
pub fn scene_hash(scene: &Scene) -> String {
    let mut s = scene.clone();
    s.time.t_end = 0.0;
    s.output = OutputSection::default();
    s.run = RunSection::default();
    let digest = Sha256::digest(s.to_toml().as_bytes());
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

fn config() -> impl bincode::config::Config {
    bincode::config::standard()
}

/// The blob of `body`, saved after `step`, as `kind` of the scene hashed `scene_hash`.
pub fn encode<T: Serialize>(kind: &str, scene_hash: &str, step: u64, body: &T) -> Result<Vec<u8>, CheckpointError> {
    let header = Header {
        kind: kind.to_string(),
        scene_hash: scene_hash.to_string(),
        step,
    };
    let mut out = MAGIC.to_vec();
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    let encoded =
        bincode::serde::encode_to_vec((&header, body), config()).map_err(|e| CheckpointError::Encode(e.to_string()))?;
    out.extend_from_slice(&encoded);
    let sum = Sha256::digest(&out);
    out.extend_from_slice(&sum);
    Ok(out)
}

/// The header and body of a blob that holds `kind`, of the scene hashed `scene_hash` (any
/// scene if `None`: the caller checks the header itself).
pub fn decode<T: DeserializeOwned>(
    bytes: &[u8],
    kind: &str,
    scene_hash: Option<&str>,
) -> Result<(Header, T), CheckpointError> {
    let inner = checked(bytes)?;
    let ((header, body), used): ((Header, T), usize) =
        bincode::serde::decode_from_slice(inner, config()).map_err(|e| CheckpointError::Damaged(e.to_string()))?;
    if used != inner.len() {
        return Err(CheckpointError::Damaged(format!(
            "{} bytes after the state",
            inner.len() - used
        )));
    }
    if header.kind != kind {
        return Err(CheckpointError::Kind {
            found: header.kind,
            expected: kind.to_string(),
        });
    }
    match scene_hash {
        Some(h) if h != header.scene_hash => Err(CheckpointError::Scene {
            found: header.scene_hash,
            expected: h.to_string(),
        }),
        _ => Ok((header, body)),
    }
}

/// The bytes between the version and the checksum, once magic, version and checksum are right.
fn checked(bytes: &[u8]) -> Result<&[u8], CheckpointError> {
    let head = MAGIC.len() + 4;
    if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
        return Err(CheckpointError::NotACheckpoint);
    }
    if bytes.len() < head + CHECKSUM_LEN {
        return Err(CheckpointError::Damaged(format!("cut short at {} bytes", bytes.len())));
    }
    let mut v = [0u8; 4];
    v.copy_from_slice(&bytes[MAGIC.len()..head]);
    let found = u32::from_le_bytes(v);
    if found != FORMAT_VERSION {
        return Err(CheckpointError::Version {
            found,
            expected: FORMAT_VERSION,
        });
    }
    let (content, sum) = bytes.split_at(bytes.len() - CHECKSUM_LEN);
    if Sha256::digest(content).as_slice() != sum {
        return Err(CheckpointError::Damaged(
            "its checksum does not match its contents (cut short or altered)".into(),
        ));
    }
    Ok(&content[head..])
}

/// Write `bytes` to `path` through a temporary name in the same folder and a rename, so a
/// crash never leaves half a checkpoint under the real name.
pub fn write_file(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
    let written = std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// A path carried in a command's payload: one UTF-8 byte per value (see docs/protocol.md).
pub fn path_to_payload(path: &Path) -> Vec<f64> {
    path.to_string_lossy().bytes().map(f64::from).collect()
}

/// The path in a command's payload, or why it is not one.
pub fn path_from_payload(payload: &[f64]) -> Result<std::path::PathBuf, String> {
    let bytes = payload
        .iter()
        .map(|&v| match v {
            v if v.fract() == 0.0 && (1.0..=255.0).contains(&v) => Ok(v as u8),
            v => Err(format!("the path in the command holds {v}, which is not a byte")),
        })
        .collect::<Result<Vec<u8>, String>>()?;
    let text = String::from_utf8(bytes).map_err(|_| "the path in the command is not UTF-8".to_string())?;
    if text.is_empty() {
        return Err("the command carries no path".into());
    }
    Ok(text.into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_blob_reads_back_and_refuses_what_differs() {
        let body = (3u64, vec![1.5f64, -0.0, f64::MIN_POSITIVE]);
        let blob = encode("membrane", "abc", 7, &body).unwrap();
        let (h, back): (Header, (u64, Vec<f64>)) = decode(&blob, "membrane", Some("abc")).unwrap();
        assert_eq!((h.step, back.0), (7, 3));
        assert_eq!(
            back.1.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            body.1.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
        let e = decode::<(u64, Vec<f64>)>(&blob, "fluid", Some("abc")).unwrap_err();
        assert!(matches!(e, CheckpointError::Kind { .. }), "{e}");
        let e = decode::<(u64, Vec<f64>)>(&blob, "membrane", Some("abd")).unwrap_err();
        assert!(e.to_string().contains("another scene"), "{e}");
        let mut bad = blob.clone();
        bad[20] ^= 1;
        assert!(matches!(
            decode::<(u64, Vec<f64>)>(&bad, "membrane", None),
            Err(CheckpointError::Damaged(_))
        ));
        let e = decode::<(u64, Vec<f64>)>(&blob[..blob.len() - 1], "membrane", None).unwrap_err();
        assert!(matches!(e, CheckpointError::Damaged(_)), "{e}");
        let mut other = blob.clone();
        other[8] = 9;
        assert_eq!(
            decode::<(u64, Vec<f64>)>(&other, "membrane", None).unwrap_err(),
            CheckpointError::Version {
                found: 9,
                expected: FORMAT_VERSION
            }
        );
        assert_eq!(
            decode::<u8>(b"MCAP0000", "run", None).unwrap_err(),
            CheckpointError::NotACheckpoint
        );
    }

    #[test]
    fn a_path_survives_the_payload() {
        let p = Path::new("/tmp/cosim-1-x/membrane é.ckpt");
        assert_eq!(path_from_payload(&path_to_payload(p)).unwrap(), p);
        assert!(path_from_payload(&[0.5]).is_err());
        assert!(path_from_payload(&[]).is_err());
    }
}
