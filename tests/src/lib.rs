//! Helpers for hbt's end-to-end tests: load the shipped scenarios (or variants
//! of them written to a temporary directory beside the shipped robot files)
//! and run them through the same driver `hbt run` uses.

use hbt::mission::{Event, MissionOptions, MissionResult, run_in_process};
use hbt_protocol::{Domain, Scenario};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// `deploy/scenarios` in this checkout.
pub fn scenarios_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios")
}

/// The text of a shipped scenario.
pub fn shipped(name: &str) -> String {
    std::fs::read_to_string(scenarios_dir().join(format!("{name}.toml"))).expect("shipped scenario")
}

/// Writes `text` as a scenario file in a fresh temporary directory whose
/// `robots` link points at the shipped robot files, and loads it.
pub fn load_variant(text: &str) -> (tempfile::TempDir, Result<Scenario, hbt_protocol::load::LoadError>) {
    let dir = tempfile::tempdir().expect("temp dir");
    let robots = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/robots");
    let file = dir.path().join("variant.toml");
    let text = format!(
        "robot_dir = {:?}\n{text}",
        robots.canonicalize().expect("robots dir").display().to_string()
    );
    std::fs::write(&file, text).expect("write scenario");
    let s = hbt_protocol::load::load_scenario(&file, hbt::builtin::options());
    (dir, s)
}

/// What a run gave: the result, every event in order, and the domain to
/// print names with.
pub struct Run {
    pub result: MissionResult,
    pub events: Vec<Event>,
    pub domain: Arc<Domain>,
}

impl Run {
    /// The actions that completed, as `robot.Action(args)`, in order.
    pub fn completed(&self) -> Vec<String> {
        self.events
            .iter()
            .filter_map(|e| match e {
                Event::ActionFinished { action, ok: true, .. } => Some(self.domain.fmt_action(action)),
                _ => None,
            })
            .collect()
    }

    /// The helpers of every delegation, by name, in order.
    pub fn helpers(&self) -> Vec<String> {
        self.events
            .iter()
            .filter_map(|e| match e {
                Event::Delegated { helper, .. } => Some(self.domain.robots[helper.index()].name.clone()),
                _ => None,
            })
            .collect()
    }
}

/// Runs a scenario in process.
pub fn run(s: Scenario, seed: u64) -> Run {
    let domain = s.domain.clone();
    let mut events = Vec::new();
    let result = run_in_process(
        Arc::new(s),
        &MissionOptions {
            seed,
            max_ticks: None,
        },
        &mut |e| events.push(e.clone()),
    )
    .expect("plannable");
    Run {
        result,
        events,
        domain,
    }
}

/// Runs a shipped scenario.
pub fn run_shipped(name: &str, seed: u64) -> Run {
    run(
        hbt::builtin::load(scenarios_dir().join(format!("{name}.toml")).to_str().unwrap()).unwrap(),
        seed,
    )
}
