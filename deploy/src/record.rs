//! A run's record (`hbt run --record DIR` writes `DIR/record.jsonl`, `hbt
//! replay DIR` reads it): typed both ways, so that what is written is what
//! is read.
//!
//! The file is JSON lines: a header (`{"scenario": ..., "seed": ...}`), then
//! one [`RecordEntry`] per line (messages, tree versions, traces, events, in
//! the order the driver saw them), then the result (`{"result": ...}`, the
//! `--json` summary). A line that is not what its place says is an error
//! naming the file and the line.

use crate::mission::MissionResult;
use hbt_protocol::Event;
use hbt_protocol::{Domain, RobotIdx, Subtree};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The record's name in its folder.
pub const RECORD_FILE: &str = "record.jsonl";

/// One line of a run record (`hbt run --record DIR`, `hbt replay DIR`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RecordEntry {
    /// A message between roles, in the order the driver passed it.
    Message {
        tick: u64,
        from: String,
        to: String,
        message: hbt_protocol::message::Message,
    },
    /// A robot's tree after it changed.
    Tree {
        tick: u64,
        robot: String,
        version: u64,
        tree: Subtree,
    },
    /// The nodes a robot's tree visited in a tick and what each returned.
    Ticked {
        tick: u64,
        robot: String,
        statuses: Vec<(hbt_protocol::NodeId, hbt_protocol::Status)>,
    },
    /// What the run printed.
    Event { event: Event },
}

/// Every robot's tree rebuilt from the patches that messages carry (a
/// robot's own, in its reports and acks; Alex's), as Alex rebuilds his mirrors: one
/// tree version per patch. Both drivers record tree versions this way.
pub struct TreeMirrors {
    robots: Vec<String>,
    trees: Vec<hbt_protocol::Tree>,
}

impl TreeMirrors {
    pub fn new(d: &Domain) -> TreeMirrors {
        TreeMirrors {
            robots: d.robots.iter().map(|r| r.name.clone()).collect(),
            trees: vec![hbt_protocol::Tree::new(); d.robots.len()],
        }
    }

    /// The tree versions `msg` makes: one entry per patch that applies.
    pub fn versions(&mut self, tick: u64, msg: &hbt_protocol::message::Message) -> Vec<RecordEntry> {
        use hbt_protocol::message::Message;
        let (robot, patches): (RobotIdx, Vec<&hbt_protocol::Patch>) = match msg {
            Message::Report(r) => (r.robot, r.local.iter().flat_map(|l| l.patches.iter()).collect()),
            // The pass a patch within a tick gave (see `Agent::on_patch`).
            Message::Ack(a) => match &a.pass {
                Some(r) => (a.robot, r.local.iter().flat_map(|l| l.patches.iter()).collect()),
                None => return Vec::new(),
            },
            Message::Patch(p) => (p.robot, vec![&p.patch]),
            _ => return Vec::new(),
        };
        let Some(tree) = self.trees.get_mut(robot.index()) else {
            return Vec::new();
        };
        let mut out = Vec::new();
        for p in patches {
            // A patch the robot refused is refused here too: same rules.
            if tree.apply(p).is_ok() {
                out.push(RecordEntry::Tree {
                    tick,
                    robot: self.robots[robot.index()].clone(),
                    version: tree.version(),
                    tree: tree.snapshot(),
                });
            }
        }
        out
    }
}

/// The record's first line: what was run.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RecordHeader {
    /// The scenario as given to `hbt run` (a file or a built-in's name).
    pub scenario: String,
    pub seed: u64,
}

/// The record's last line, as read back: the parts of the result that a
/// replay shows.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RecordedResult {
    pub success: bool,
    pub reason: String,
    pub ticks: u64,
    pub actions: u64,
}

#[derive(Serialize)]
struct ResultLine<'a> {
    result: &'a MissionResult,
}

#[derive(Deserialize)]
struct ResultLineIn {
    result: RecordedResult,
}

/// A record read back.
#[derive(Clone, Debug)]
pub struct RunRecord {
    pub header: RecordHeader,
    pub entries: Vec<RecordEntry>,
    /// `None` when the run was cut short before its result was written.
    pub result: Option<RecordedResult>,
}

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}:{line}: {message}")]
    Bad {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{path}: cannot write the record as JSON: {message}")]
    Json { path: PathBuf, message: String },
}

/// Writes `dir/record.jsonl` for `result` (its `record` entries); returns the file.
pub fn write(dir: &Path, header: &RecordHeader, result: &MissionResult) -> Result<PathBuf, RecordError> {
    let path = dir.join(RECORD_FILE);
    let io = |source| RecordError::Io {
        path: path.clone(),
        source,
    };
    std::fs::create_dir_all(dir).map_err(|source| RecordError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut out = line(&path, header)?;
    for e in &result.record {
        out.push_str(&line(&path, e)?);
    }
    out.push_str(&line(&path, &ResultLine { result })?);
    std::fs::write(&path, out).map_err(io)?;
    Ok(path)
}

/// Reads a record written by [`write`].
pub fn read(path: &Path) -> Result<RunRecord, RecordError> {
    let text = std::fs::read_to_string(path).map_err(|source| RecordError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |line: usize, message: String| RecordError::Bad {
        path: path.to_path_buf(),
        line,
        message,
    };
    // A line that is no JSON at all is said so; one that is JSON of the
    // wrong shape, with what was expected.
    let what = |e: serde_json::Error, expected: &str| match e.classify() {
        serde_json::error::Category::Syntax | serde_json::error::Category::Eof => format!("not JSON: {e}"),
        _ => format!("not {expected}: {e}"),
    };
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
    let (_, head) = lines.next().ok_or_else(|| bad(1, "an empty record".into()))?;
    let header: RecordHeader = serde_json::from_str(head).map_err(|e| bad(1, what(e, "a record header")))?;
    let mut entries = Vec::new();
    let mut result = None;
    for (n, line) in lines {
        if result.is_some() {
            return Err(bad(n, "a line after the result".into()));
        }
        if line.starts_with("{\"result\"") {
            let r: ResultLineIn = serde_json::from_str(line).map_err(|e| bad(n, what(e, "a result")))?;
            result = Some(r.result);
            continue;
        }
        entries.push(serde_json::from_str(line).map_err(|e| bad(n, what(e, "a record entry")))?);
    }
    Ok(RunRecord {
        header,
        entries,
        result,
    })
}

/// One JSON line.
fn line<T: Serialize>(path: &Path, v: &T) -> Result<String, RecordError> {
    let mut s = serde_json::to_string(v).map_err(|e| RecordError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    s.push('\n');
    Ok(s)
}
