//! The journals of Alex and the sim: an append-only file of everything that
//! changed the role's state, in order, each entry synced to disk before the
//! role acts on it (the write-ahead rule). After a restart Alex replays it
//! into a fresh coordinator and is where it was (the same trees and
//! versions, failure queue, delegations, unacknowledged patches and ids);
//! the sim replays it into a fresh world of the same seed and continues the
//! same mission.
//!
//! What the entries are and how they are replayed: `hbt_coordinator::journal`
//! and `hbt_sim::journal`.
//!
//! On disk: a sequence of records, each a little-endian `u32` length and
//! that many bytes of postcard. A record cut short by a crash mid-write can
//! only be the last one: it is dropped (and said so) and the file truncated
//! to the last whole record.

pub use hbt_coordinator::journal::Entry;
pub use hbt_sim::SimEntry;
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: record {index} at byte {offset}: {message}")]
    Bad {
        path: PathBuf,
        index: usize,
        offset: u64,
        message: String,
    },
    #[error("{path} is the journal of mission `{found}`, not `{expected}`")]
    OtherMission {
        path: PathBuf,
        found: String,
        expected: String,
    },
}

/// Records over this size are refused both ways (a journal entry is one
/// tick's reports at most).
const MAX_RECORD: usize = 16 << 20;

/// A journal's record: Alex's [`Entry`] or the sim's [`SimEntry`].
pub trait Record: Serialize + DeserializeOwned {
    /// The role whose journal this is: the file is `<role>-<mission>.journal`.
    const ROLE: &'static str;
    /// The mission a header (the first record) names.
    fn header_mission(&self) -> Option<&str>;
    /// Whether this record ends the mission (a new start begins afresh).
    fn is_end(&self) -> bool;
}

impl Record for Entry {
    const ROLE: &'static str = "alex";
    fn header_mission(&self) -> Option<&str> {
        match self {
            Entry::Header { mission, .. } => Some(mission),
            _ => None,
        }
    }
    fn is_end(&self) -> bool {
        matches!(self, Entry::Ended)
    }
}

impl Record for SimEntry {
    const ROLE: &'static str = "sim";
    fn header_mission(&self) -> Option<&str> {
        match self {
            SimEntry::Header { mission, .. } => Some(mission),
            _ => None,
        }
    }
    fn is_end(&self) -> bool {
        matches!(self, SimEntry::Ended)
    }
}

pub struct Journal<E: Record = Entry> {
    path: PathBuf,
    file: File,
    appended: u64,
    /// Records in the file.
    records: u64,
    _records: std::marker::PhantomData<fn(E)>,
}

impl<E: Record> Journal<E> {
    /// `<dir>/<role>-<mission>.journal`: opens it and returns what it
    /// holds, or starts it with `header` (also when the mission it holds
    /// has ended).
    pub fn open(dir: &Path, mission: &str, header: E) -> Result<(Journal<E>, Vec<E>), JournalError> {
        let path = dir.join(format!("{}-{mission}.journal", E::ROLE));
        let io = |source| JournalError::Io {
            path: path.clone(),
            source,
        };
        std::fs::create_dir_all(dir).map_err(io)?;
        let mut entries = Vec::new();
        if path.exists() {
            let (read, good_len, torn) = read_all::<E>(&path)?;
            if let Some(m) = read.first().and_then(E::header_mission)
                && m != mission
            {
                return Err(JournalError::OtherMission {
                    path,
                    found: m.to_string(),
                    expected: mission.to_string(),
                });
            }
            if torn > 0 {
                tracing::warn!(
                    target: "hbt::note",
                    role = E::ROLE,
                    kind = "journal_torn",
                    bytes = torn,
                    "{}: {}: dropped a torn last record ({torn} bytes, cut short by a crash)",
                    E::ROLE,
                    path.display()
                );
                let f = OpenOptions::new().write(true).open(&path).map_err(io)?;
                f.set_len(good_len).map_err(io)?;
                f.sync_all().map_err(io)?;
            }
            if !read.last().is_none_or(E::is_end) {
                entries = read;
            }
        }
        let fresh = entries.is_empty();
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(io)?;
        if fresh {
            file.set_len(0).map_err(io)?;
        }
        let records = entries.len() as u64;
        let mut j = Journal {
            path,
            file,
            appended: 0,
            records,
            _records: std::marker::PhantomData,
        };
        if fresh {
            j.append(&header)?;
        }
        Ok((j, entries))
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one entry and syncs it to disk before returning.
    pub fn append(&mut self, e: &E) -> Result<(), JournalError> {
        let body = postcard::to_allocvec(e).map_err(|err| JournalError::Bad {
            path: self.path.clone(),
            index: self.appended as usize,
            offset: 0,
            message: err.to_string(),
        })?;
        let mut rec = (body.len() as u32).to_le_bytes().to_vec();
        rec.extend_from_slice(&body);
        let io = |source| JournalError::Io {
            path: self.path.clone(),
            source,
        };
        self.file.write_all(&rec).map_err(io)?;
        self.file.sync_data().map_err(io)?;
        self.appended += 1;
        self.records += 1;
        Ok(())
    }

    /// The number of records in the file.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// Every record in the file, as a restart would read it.
    pub fn read(&self) -> Result<Vec<E>, JournalError> {
        Ok(read_all::<E>(&self.path)?.0)
    }

    /// Replaces the file's records with `entries` (a compaction): they are
    /// written to a file beside it and synced, which then takes its place
    /// in one rename, so that a crash leaves the old journal or the new
    /// one, never a part of either.
    pub fn rewrite(&mut self, entries: &[E]) -> Result<(), JournalError> {
        let io = |source| JournalError::Io {
            path: self.path.clone(),
            source,
        };
        let tmp = self.path.with_extension("journal.new");
        let mut bytes = Vec::new();
        for (index, e) in entries.iter().enumerate() {
            let body = postcard::to_allocvec(e).map_err(|err| JournalError::Bad {
                path: tmp.clone(),
                index,
                offset: bytes.len() as u64,
                message: err.to_string(),
            })?;
            bytes.extend_from_slice(&(body.len() as u32).to_le_bytes());
            bytes.extend_from_slice(&body);
        }
        let mut f = File::create(&tmp).map_err(io)?;
        f.write_all(&bytes).map_err(io)?;
        f.sync_all().map_err(io)?;
        drop(f);
        std::fs::rename(&tmp, &self.path).map_err(io)?;
        if let Some(dir) = self.path.parent() {
            File::open(dir).and_then(|d| d.sync_all()).map_err(io)?;
        }
        self.file = OpenOptions::new().append(true).open(&self.path).map_err(io)?;
        self.records = entries.len() as u64;
        Ok(())
    }
}

/// Every whole record, the length of the file up to the last of them, and
/// how many bytes after it are a torn record.
fn read_all<E: Record>(path: &Path) -> Result<(Vec<E>, u64, u64), JournalError> {
    let mut bytes = Vec::new();
    File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|source| JournalError::Io {
            path: path.to_path_buf(),
            source,
        })?;
    let mut entries = Vec::new();
    let mut at = 0usize;
    while at < bytes.len() {
        let Some(len) = bytes.get(at..at + 4) else {
            break; // a torn length
        };
        let len = u32::from_le_bytes(len.try_into().expect("4 bytes")) as usize;
        let bad = |message: String| JournalError::Bad {
            path: path.to_path_buf(),
            index: entries.len(),
            offset: at as u64,
            message,
        };
        if len > MAX_RECORD {
            return Err(bad(format!(
                "a record of {len} bytes (the limit is {MAX_RECORD})"
            )));
        }
        let Some(body) = bytes.get(at + 4..at + 4 + len) else {
            break; // a torn body
        };
        let e: E = postcard::from_bytes(body).map_err(|e| bad(e.to_string()))?;
        entries.push(e);
        at += 4 + len;
    }
    Ok((entries, at as u64, (bytes.len() - at) as u64))
}

#[cfg(test)]
mod tests {
    use super::*;
    use hbt_protocol::RobotIdx;

    fn header(mission: &str) -> Entry {
        Entry::Header {
            mission: mission.into(),
            scenario: "cafe".into(),
        }
    }

    #[test]
    fn entries_come_back_and_a_torn_tail_is_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let (mut j, old) = Journal::open(dir.path(), "m", header("m")).unwrap();
        assert!(old.is_empty());
        j.append(&Entry::Initialized).unwrap();
        j.append(&Entry::Served(RobotIdx(1))).unwrap();
        drop(j);
        let path = dir.path().join("alex-m.journal");
        let mut f = OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(&[9, 0, 0, 0, 1, 2]).unwrap(); // a record cut short
        drop(f);
        let (_j, back) = Journal::open(dir.path(), "m", header("m")).unwrap();
        assert_eq!(
            back,
            vec![
                Entry::Header {
                    mission: "m".into(),
                    scenario: "cafe".into()
                },
                Entry::Initialized,
                Entry::Served(RobotIdx(1)),
            ]
        );
        let (_, _, torn) = read_all::<Entry>(&path).unwrap();
        assert_eq!(torn, 0, "the torn record was cut off");
    }

    #[test]
    fn an_ended_mission_starts_afresh_and_another_mission_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let (mut j, _) = Journal::open(dir.path(), "m", header("m")).unwrap();
        j.append(&Entry::Ended).unwrap();
        drop(j);
        let (_, back) = Journal::open(dir.path(), "m", header("m")).unwrap();
        assert!(back.is_empty());
        std::fs::rename(
            dir.path().join("alex-m.journal"),
            dir.path().join("alex-n.journal"),
        )
        .unwrap();
        let e = Journal::open(dir.path(), "n", header("n")).err().unwrap();
        assert!(
            e.to_string().contains("is the journal of mission `m`, not `n`"),
            "{e}"
        );
    }

    #[test]
    fn a_bad_record_names_the_file_and_the_offset() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("alex-m.journal");
        std::fs::write(&path, [2, 0, 0, 0, 0xff, 0xff]).unwrap();
        let e = Journal::open(dir.path(), "m", header("m"))
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("alex-m.journal: record 0 at byte 0"), "{e}");
    }
}
