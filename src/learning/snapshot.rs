//! Snapshots: the estimate of one library's log at a publish point, so that
//! a restart replays only what came after it.
//!
//! One file per log, `snapshots/LOG.snap` in the data directory, replaced
//! atomically (written to `LOG.snap.tmp`, fsynced, renamed, the directory
//! fsynced). Its bytes:
//!
//! ```text
//! "FECHNER-SNAPSHOT"                 16 bytes
//! format                             u32 = 1
//! header length, header              u64, JSON {"log", "fingerprint", "version",
//!                                    "sequence", "resume_position", "resume_skip"}
//! estimate length, estimate          u64, the estimator's own encoding
//! checksum                           u64, FNV-1a of everything before it
//! ```
//!
//! little-endian. A snapshot that is missing, torn, of another log or
//! fingerprint, or whose estimate does not fit is ignored: the log is then
//! replayed from its start, which gives the same estimate.

use super::bytes::{Fnv, Reader};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 16] = b"FECHNER-SNAPSHOT";
const FORMAT: u32 = 1;

/// Where an applier stands in its log: what a snapshot records besides the
/// estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct Progress {
    /// The version last published (0: the shipped library).
    pub version: u64,
    /// Transitions applied.
    pub sequence: u64,
    /// The sequence the last version was published at.
    pub published_sequence: u64,
    /// Replay resumes at this position…
    pub resume_position: u64,
    /// …skipping this many transitions of the entry there (a version can
    /// fall inside a batch).
    pub resume_skip: u64,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Header {
    log: String,
    fingerprint: String,
    #[serde(flatten)]
    progress: ProgressFields,
}

#[derive(Debug, Serialize, Deserialize)]
struct ProgressFields {
    version: u64,
    sequence: u64,
    published_sequence: u64,
    resume_position: u64,
    resume_skip: u64,
}

/// The snapshot file of log `name` in the data directory `dir`.
pub fn path(dir: &Path, name: &str) -> PathBuf {
    dir.join("snapshots").join(format!("{name}.snap"))
}

/// Writes the snapshot of log `name` atomically.
///
/// # Errors
/// Those of the file system.
pub fn write(
    dir: &Path,
    name: &str,
    fingerprint: u64,
    progress: &Progress,
    estimate: &[u8],
) -> std::io::Result<()> {
    let header = Header {
        log: name.to_string(),
        fingerprint: format!("{fingerprint:016x}"),
        progress: ProgressFields {
            version: progress.version,
            sequence: progress.sequence,
            published_sequence: progress.published_sequence,
            resume_position: progress.resume_position,
            resume_skip: progress.resume_skip,
        },
    };
    let header = serde_json::to_vec(&header).map_err(std::io::Error::other)?;
    let mut bytes = Vec::with_capacity(48 + header.len() + estimate.len());
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&FORMAT.to_le_bytes());
    bytes.extend_from_slice(&(header.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&header);
    bytes.extend_from_slice(&(estimate.len() as u64).to_le_bytes());
    bytes.extend_from_slice(estimate);
    let mut h = Fnv::default();
    h.bytes(&bytes);
    bytes.extend_from_slice(&h.finish().to_le_bytes());

    let target = path(dir, name);
    let folder = target
        .parent()
        .map_or_else(|| dir.to_path_buf(), Path::to_path_buf);
    std::fs::create_dir_all(&folder)?;
    let tmp = target.with_extension("snap.tmp");
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(&bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, &target)?;
    std::fs::File::open(&folder)?.sync_all()?;
    Ok(())
}

/// The snapshot of log `name` with this fingerprint: its progress and the
/// estimate's bytes; `None` when there is none that fits (and why, logged).
pub fn read(dir: &Path, name: &str, fingerprint: u64) -> Option<(Progress, Vec<u8>)> {
    let file = path(dir, name);
    let bytes = match std::fs::read(&file) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return None,
        Err(e) => {
            tracing::warn!(file = %file.display(), error = %e, "cannot read the snapshot; replaying the log from its start");
            return None;
        }
    };
    let parsed = parse(&bytes, name, fingerprint);
    if parsed.is_none() {
        tracing::warn!(file = %file.display(), "the snapshot does not fit this log (torn, or another library); replaying the log from its start");
    }
    parsed
}

fn parse(bytes: &[u8], name: &str, fingerprint: u64) -> Option<(Progress, Vec<u8>)> {
    let body_len = bytes.len().checked_sub(8)?;
    let (body, sum) = bytes.split_at(body_len);
    let mut h = Fnv::default();
    h.bytes(body);
    if h.finish().to_le_bytes() != sum {
        return None;
    }
    let mut r = Reader::new(body);
    if r.take(16)? != MAGIC || r.u32()? != FORMAT {
        return None;
    }
    let header_len = usize::try_from(r.u64()?).ok()?;
    let header: Header = serde_json::from_slice(r.take(header_len)?).ok()?;
    if header.log != name || header.fingerprint != format!("{fingerprint:016x}") {
        return None;
    }
    let estimate_len = usize::try_from(r.u64()?).ok()?;
    let estimate = r.take(estimate_len)?.to_vec();
    if !r.is_empty() {
        return None;
    }
    let p = header.progress;
    Some((
        Progress {
            version: p.version,
            sequence: p.sequence,
            published_sequence: p.published_sequence,
            resume_position: p.resume_position,
            resume_skip: p.resume_skip,
        },
        estimate,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_refusals() {
        let dir = std::env::temp_dir().join(format!("fechner-snap-{}", std::process::id()));
        let p = Progress {
            version: 3,
            sequence: 3000,
            published_sequence: 3000,
            resume_position: 4,
            resume_skip: 200,
        };
        write(&dir, "lib.00", 7, &p, b"estimate").expect("write");
        assert_eq!(read(&dir, "lib.00", 7), Some((p, b"estimate".to_vec())));
        assert_eq!(read(&dir, "lib.00", 8), None);
        assert_eq!(read(&dir, "other", 7), None);
        let file = path(&dir, "lib.00");
        let mut bytes = std::fs::read(&file).expect("read");
        bytes[40] ^= 1;
        std::fs::write(&file, &bytes).expect("write");
        assert_eq!(read(&dir, "lib.00", 7), None);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
