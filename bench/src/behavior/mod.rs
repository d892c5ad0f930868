//! BEHAVIOR-1K (Li et al. 2023), the benchmark the paper samples its tasks
//! from: its activity definitions (`problemN.bddl` in the `bddl` package on
//! PyPI, read in place, never copied here), their conversion to hbt
//! scenarios for the paper's three teams (`hbt import bddl`), and
//! `hbt bench behavior`.

pub mod bddl;
pub mod convert;
pub mod household;
pub mod knowledge;
mod recipes;
pub mod run;

pub use bddl::{BddlError, Problem, parse};
pub use convert::{Converted, NotExpressible, Team, convert};
pub use knowledge::{Knowledge, KnowledgeError};
pub use run::*;

use hbt_protocol::Scenario;
use hbt_protocol::load::{LoadError, load_scenario_text};
use std::path::{Path, PathBuf};

/// Why an activity gave no scenario.
#[derive(Debug, thiserror::Error)]
pub enum ActivityError {
    #[error("{path}: {error}")]
    Read { path: PathBuf, error: std::io::Error },
    #[error("{path}: {error}")]
    Parse { path: PathBuf, error: BddlError },
    #[error(transparent)]
    NotExpressible(#[from] NotExpressible),
    /// A bug of the conversion: what it wrote does not load.
    #[error("{activity}: the converted scenario does not load: {error}")]
    Load { activity: String, error: LoadError },
}

/// One activity's problem file.
#[derive(Clone, Debug)]
pub struct Activity {
    pub name: String,
    pub path: PathBuf,
}

/// The activities of a `bddl` package's `activity_definitions/` (each a
/// folder holding `problem0.bddl`), sorted by name.
pub fn activities(dir: &Path) -> std::io::Result<Vec<Activity>> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir)? {
        let e = e?;
        let path = e.path().join("problem0.bddl");
        if path.is_file() {
            out.push(Activity {
                name: e.file_name().to_string_lossy().into_owned(),
                path,
            });
        }
    }
    out.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(out)
}

/// Where the `bddl` package keeps its activities: `DIR/activity_definitions`
/// when `dir` is the package, `dir` itself when it is that folder.
pub fn activity_dir(dir: &Path) -> PathBuf {
    let inner = dir.join("activity_definitions");
    if inner.is_dir() { inner } else { dir.to_path_buf() }
}

/// Reads one activity file.
pub fn read_problem(path: &Path) -> Result<Problem, ActivityError> {
    let text = std::fs::read_to_string(path).map_err(|error| ActivityError::Read {
        path: path.to_path_buf(),
        error,
    })?;
    parse(&text).map_err(|error| ActivityError::Parse {
        path: path.to_path_buf(),
        error,
    })
}

/// Converts and loads one activity in memory, with the built-in kinds.
pub fn scenario(p: &Problem, kb: &Knowledge, team: Team) -> Result<Scenario, ActivityError> {
    let c = convert(p, kb, team, None)?;
    let activity = c.activity.clone();
    load_scenario_text(
        PathBuf::from(format!("<built-in>/behavior/{}-{activity}.toml", team.scenario())),
        c.text,
        hbt_deploy::builtin::options(),
    )
    .map_err(|error| ActivityError::Load { activity, error })
}
