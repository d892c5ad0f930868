//! The COHERENT benchmark (Liu et al. 2024): its task files, their conversion
//! to hbt scenarios for the COHERENT robot kinds, and `hbt bench coherent`.
//!
//! The kinds (`deploy/robots/coherent/`) encode the rules of COHERENT's
//! environment as COHERENT's documentation states them; an exhaustive
//! search over a converted task reproduces the task's `ground_truth_step_num`
//! (the test suite checks that on fixtures, `hbt bench coherent` on the
//! benchmark's own files).

pub mod convert;
pub mod format;
pub mod run;

pub use convert::{ImportError, scenario_name, to_scenario_text};
pub use format::{Task, read_tasks};
pub use run::*;

use hbt_protocol::Scenario;
use hbt_protocol::load::{LoadError, LoadOptions, load_scenario_text};
use std::path::{Path, PathBuf};

/// The COHERENT robot kinds, shipped in the binary and written next to
/// imported scenarios.
pub const KINDS: &[(&str, &str)] = hbt_deploy::builtin::COHERENT_KINDS;

pub fn options() -> LoadOptions<'static> {
    LoadOptions {
        builtin_kinds: KINDS,
        builtin_dir: "robots/coherent",
    }
}

/// Where a task file's stem names its tasks (`env0` for `.../env0.json`).
pub fn file_stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "coherent".into())
}

/// Either half of a failed conversion: the task could not be expressed, or
/// the scenario written for it did not load (a bug here; the message says where).
#[derive(Debug, thiserror::Error)]
pub enum ConvertError {
    #[error(transparent)]
    Import(#[from] ImportError),
    #[error("the converted scenario does not load: {0}")]
    Load(#[from] LoadError),
}

/// Converts and loads one task in memory, with the built-in COHERENT kinds.
pub fn scenario(file_stem: &str, task: &Task) -> Result<Scenario, ConvertError> {
    let text = to_scenario_text(file_stem, task, "robots")?;
    let name = scenario_name(file_stem, task);
    Ok(load_scenario_text(
        PathBuf::from(format!("<built-in>/coherent/{name}.toml")),
        text,
        options(),
    )?)
}

/// What `import` did: the files written, and per task that did not convert, why.
pub struct Imported {
    pub written: Vec<PathBuf>,
    pub failed: Vec<(u32, ConvertError)>,
}

/// `hbt import coherent`: writes `DIR/<scenario>.toml` for each task (all, or
/// those in `only`) and the kinds under `DIR/robots/`.
pub fn import(path: &Path, only: &[u32], out: &Path) -> anyhow::Result<Imported> {
    use anyhow::Context;
    let tasks = read_tasks(path)?;
    for id in only {
        if !tasks.iter().any(|t| t.task_id == *id) {
            let ids: Vec<String> = tasks.iter().map(|t| t.task_id.to_string()).collect();
            anyhow::bail!("{}: no task {id} (tasks: {})", path.display(), ids.join(", "));
        }
    }
    let stem = file_stem(path);
    let robots = out.join("robots");
    std::fs::create_dir_all(&robots).with_context(|| format!("creating {}", robots.display()))?;
    let mut written = Vec::new();
    for (kind, text) in KINDS {
        let f = robots.join(format!("{kind}.toml"));
        std::fs::write(&f, text).with_context(|| format!("writing {}", f.display()))?;
        written.push(f);
    }
    let mut failed = Vec::new();
    for t in tasks
        .iter()
        .filter(|t| only.is_empty() || only.contains(&t.task_id))
    {
        let text = match to_scenario_text(&stem, t, "robots") {
            Ok(text) => text,
            Err(e) => {
                failed.push((t.task_id, e.into()));
                continue;
            }
        };
        let f = out.join(format!("{}.toml", scenario_name(&stem, t)));
        std::fs::write(&f, &text).with_context(|| format!("writing {}", f.display()))?;
        // What we wrote must load; say so now rather than at the first run.
        if let Err(e) = hbt_protocol::load::load_scenario(&f, LoadOptions::default()) {
            failed.push((t.task_id, e.into()));
            continue;
        }
        written.push(f);
    }
    Ok(Imported { written, failed })
}
