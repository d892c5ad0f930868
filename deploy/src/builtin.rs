//! The robot kinds, scenarios and suites shipped inside the binary, so `hbt run cafe`
//! works from any directory. The files under `deploy/robots` and
//! `deploy/scenarios` are the sources; a file on disk always wins.

use hbt_protocol::Scenario;
use hbt_protocol::load::{LoadError, LoadOptions, load_scenario, load_scenario_text};
use std::path::{Path, PathBuf};

pub const KINDS: &[(&str, &str)] = &[
    ("arm", include_str!("../robots/arm.toml")),
    ("quadruped", include_str!("../robots/quadruped.toml")),
    ("drone", include_str!("../robots/drone.toml")),
    ("manipulator", include_str!("../robots/manipulator.toml")),
];

/// The COHERENT benchmark's robot kinds (`hbt bench coherent`, `hbt import
/// coherent`).
pub const COHERENT_KINDS: &[(&str, &str)] = &[
    ("quadruped", include_str!("../robots/coherent/quadruped.toml")),
    ("drone", include_str!("../robots/coherent/drone.toml")),
    ("arm", include_str!("../robots/coherent/arm.toml")),
];

pub const SCENARIOS: &[(&str, &str)] = &[
    ("cafe", include_str!("../scenarios/cafe.toml")),
    ("apple_handover", include_str!("../scenarios/apple_handover.toml")),
    ("rooftop_parcel", include_str!("../scenarios/rooftop_parcel.toml")),
];

/// The paper benchmark's suites (`hbt bench paper`).
pub const PAPER_SUITES: &[(&str, &str)] = &[
    ("s1", include_str!("../bench/paper/s1.toml")),
    ("s2", include_str!("../bench/paper/s2.toml")),
    ("s3", include_str!("../bench/paper/s3.toml")),
];

/// Loads the built-in paper suites.
pub fn paper_suites() -> Result<Vec<Vec<Scenario>>, LoadError> {
    PAPER_SUITES
        .iter()
        .map(|(name, text)| {
            hbt_protocol::load::load_suite_text(
                PathBuf::from(format!("<built-in>/bench/paper/{name}.toml")),
                text.to_string(),
                options(),
            )
        })
        .collect()
}

pub fn options() -> LoadOptions<'static> {
    LoadOptions {
        builtin_kinds: KINDS,
        ..Default::default()
    }
}

/// How a process names one task of a suite: `SUITE#TASK`, where SUITE is a
/// suite file or a built-in suite (`s1`, `s2`, `s3`).
pub fn task_arg(s: &Scenario) -> Option<String> {
    let (_, task) = s.name.split_once('/')?;
    let src = s.source.to_string_lossy();
    let suite = match src.strip_prefix("<built-in>/bench/paper/") {
        Some(f) => f.trim_end_matches(".toml").to_string(),
        None => src.into_owned(),
    };
    Some(format!("{suite}#{task}"))
}

fn load_task(suite: &str, task: &str) -> Result<Scenario, LoadError> {
    let tasks = match PAPER_SUITES.iter().find(|(n, _)| *n == suite) {
        Some((name, text)) if !Path::new(suite).exists() => hbt_protocol::load::load_suite_text(
            PathBuf::from(format!("<built-in>/bench/paper/{name}.toml")),
            text.to_string(),
            options(),
        )?,
        _ => hbt_protocol::load::load_suite(Path::new(suite), options())?,
    };
    let names: Vec<String> = tasks
        .iter()
        .filter_map(|t| t.name.split_once('/').map(|(_, n)| n.to_string()))
        .collect();
    tasks
        .into_iter()
        .find(|t| t.name.split_once('/').is_some_and(|(_, n)| n == task))
        .ok_or_else(|| LoadError::File {
            file: PathBuf::from(suite),
            message: format!("no task `{task}` (tasks: {})", names.join(", ")),
        })
}

/// Loads `arg`: a scenario file, the name of a built-in scenario, or one task
/// of a suite as `SUITE#TASK` (`s2#T9`, `my_suite.toml#T1`).
pub fn load(arg: &str) -> Result<Scenario, LoadError> {
    if let Some((suite, task)) = arg.split_once('#') {
        return load_task(suite, task);
    }
    let path = Path::new(arg);
    if path.exists() || arg.ends_with(".toml") || arg.contains('/') {
        return load_scenario(path, options());
    }
    match SCENARIOS.iter().find(|(n, _)| *n == arg) {
        Some((name, text)) => load_scenario_text(
            PathBuf::from(format!("<built-in>/scenarios/{name}.toml")),
            text.to_string(),
            options(),
        ),
        None => Err(LoadError::File {
            file: path.to_path_buf(),
            message: format!(
                "no such file, and no built-in scenario of that name (built-in: {})",
                SCENARIOS.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
            ),
        }),
    }
}
