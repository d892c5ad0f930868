//! A mission's options, results, records and events, and the entry point of
//! the in-process driver ([`crate::in_process`]: the same nodes as over
//! Zenoh, messages in memory). Deterministic for a seed.
//!
//! One tick, in order: the sim fires due disturbances and checks the goal;
//! every robot gets its observation and action statuses, ticks its tree
//! (extending it locally as far as it can) and reports to Alex; its action
//! commands go to the sim; Alex retires served delegations, answers every call
//! for help and sends patches, which the robots apply before the next tick;
//! then the sim advances every running action by one tick.

use crate::record::RecordEntry;
use hbt_agent::{Agent, SimAdapter};
use hbt_coordinator::Alex;
use hbt_planning::{Planner, PlanningError};
use hbt_protocol::{Domain, Event, GroundAction, RobotIdx, Scenario, Subtree};
use hbt_sim::Sim;
use serde::Serialize;
use std::sync::Arc;

/// Knobs of one run.
#[derive(Clone, Debug, Default)]
pub struct MissionOptions {
    pub seed: u64,
    /// Overrides the scenario's `max_ticks`.
    pub max_ticks: Option<u32>,
    /// Keep every message, tree version and event in `MissionResult::record`.
    pub record: bool,
    /// Alex asks this LLM instead of using the symbolic reasoner alone.
    pub llm: Option<LlmOptions>,
}

/// The LLM reasoner's setup (`hbt run --llm URL --llm-model M ...`).
#[derive(Clone, Debug)]
pub struct LlmOptions {
    pub config: hbt_llm::LlmConfig,
    /// Write every exchange here (JSONL).
    pub record: Option<std::path::PathBuf>,
    /// Answer from this transcript instead of a server (offline, CI).
    pub replay: Option<std::path::PathBuf>,
    pub fallback: hbt_coordinator::llm::Fallback,
    /// A prompt template instead of the built-in `assign.v1`.
    pub prompt: Option<std::path::PathBuf>,
    /// Task initialization from this sentence: the model names the goal
    /// conditions, which replace the scenario's goal.
    pub instruction: Option<String>,
    /// List the candidates in an order drawn from this seed (`--llm-shuffle`).
    pub shuffle: Option<u64>,
}

impl LlmOptions {
    /// The reasoner: the replay, or the HTTP client after its start-up check
    /// (`GET /models` lists the model), with recording if asked.
    pub fn reasoner(&self, planner: Arc<Planner>) -> Result<hbt_coordinator::llm::LlmReasoner, MissionError> {
        use hbt_coordinator::llm::{LlmError, LlmReasoner};
        let backend = self.backend()?;
        let mut r = LlmReasoner::new(planner, backend, self.fallback);
        if let Some(p) = &self.prompt {
            let text = std::fs::read_to_string(p)
                .map_err(|e| LlmError::Transcript(format!("cannot read the prompt {}: {e}", p.display())))?;
            r = r.with_template(text);
        }
        if let Some(seed) = self.shuffle {
            r = r.with_shuffle(seed);
        }
        Ok(r)
    }

    /// The model's connection: the replay, or the HTTP client after its
    /// start-up check, recording if asked.
    pub fn backend(&self) -> Result<Box<dyn hbt_coordinator::llm::ChatBackend>, MissionError> {
        use hbt_coordinator::llm::ChatBackend;
        use hbt_llm::{HttpBackend, RecordingBackend, Replay};
        let backend: Box<dyn ChatBackend> = match &self.replay {
            Some(f) => Box::new(Replay::open(f)?),
            None => {
                let http = HttpBackend::new(self.config.clone())?;
                http.check(&self.config.model, &self.config.base_url)?;
                match &self.record {
                    Some(f) => Box::new(RecordingBackend::new(http, f)?),
                    None => Box::new(http),
                }
            }
        };
        Ok(backend)
    }
}

/// Why a mission could not start.
#[derive(Debug, thiserror::Error)]
pub enum MissionError {
    #[error(transparent)]
    Planning(#[from] PlanningError),
    #[error(transparent)]
    Llm(#[from] hbt_coordinator::llm::LlmError),
    #[error("the instruction gave no goal: {0}")]
    Instruction(String),
    /// A node stopped the in-process exchange (a bug: see `in_process`).
    #[error("{0}")]
    Driver(String),
}

/// A robot's tree at the end of the run.
#[derive(Clone, Debug, Serialize)]
pub struct FinalTree {
    pub robot: String,
    pub version: u64,
    pub nodes: usize,
    #[serde(skip)]
    pub tree: Subtree,
}

/// The outcome of a run; `--json` prints it.
#[derive(Clone, Debug, Serialize)]
pub struct MissionResult {
    pub scenario: String,
    pub seed: u64,
    pub success: bool,
    pub reason: String,
    pub ticks: u64,
    /// Actions completed successfully.
    pub actions: u64,
    pub actions_failed: u64,
    pub local_extensions: u64,
    pub delegations: u64,
    pub reasoner_calls: u64,
    pub reasoner: String,
    /// The LLM's counters, with `--llm`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub llm: Option<hbt_coordinator::llm::LlmStats>,
    /// The goal conditions the mission pursued.
    pub goal: Vec<String>,
    /// The start atoms the seed drew (the scenario's `[[randomize]]`).
    pub drawn: Vec<String>,
    /// Nodes per robot in the final trees.
    pub tree_nodes: std::collections::BTreeMap<String, usize>,
    #[serde(skip)]
    pub final_trees: Vec<FinalTree>,
    /// Completed actions with their tick, in order.
    #[serde(skip)]
    pub completed: Vec<(u64, GroundAction)>,
    /// With `MissionOptions::record`: every message, tree version and event.
    #[serde(skip)]
    pub record: Vec<RecordEntry>,
    /// Actions completed per robot (every robot of the team, 0 for the idle).
    pub actions_by_robot: std::collections::BTreeMap<String, u64>,
    /// In-process: how long planning took (see [`crate::timing`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub timing: Option<crate::timing::PlanningTimes>,
    /// In-process: this process's peak resident memory (set by `hbt run`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_rss_mb: Option<f64>,
    /// Distributed: what went over the mission's keys (counted by the launcher).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub traffic: Option<crate::timing::Traffic>,
    /// Distributed: each process's peak resident memory, by role (sampled
    /// by the launcher every 100 ms while the process runs).
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub process_rss_mb: std::collections::BTreeMap<String, f64>,
    /// Distributed: of that, each process's pages mapped from files (the
    /// binary's code, shared libraries) at the end: shared among the
    /// processes of one binary (see `team_memory_mb`).
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub process_file_rss_mb: std::collections::BTreeMap<String, f64>,
}

/// The team's memory on one machine from its processes' peaks (`peak`)
/// and file-backed pages (`file`), by role: each process's own pages
/// (peak less file-backed) plus the largest file-backed set once, since
/// the roles run one binary and share its code. The plain sum of peaks
/// counts hbt's code (about 15 MB here) once per process.
pub fn team_memory_mb(
    peak: &std::collections::BTreeMap<String, f64>,
    file: &std::collections::BTreeMap<String, f64>,
) -> f64 {
    let own: f64 = peak
        .iter()
        .map(|(role, mb)| (mb - file.get(role).copied().unwrap_or(0.0)).max(0.0))
        .sum();
    own + file.values().copied().fold(0.0, f64::max)
}

/// The start atoms `seed` draws in `scenario`, as text.
pub fn drawn(scenario: &Scenario, seed: u64) -> Vec<String> {
    hbt_sim::drawn_start(scenario, seed)
        .iter()
        .map(|a| scenario.domain.fmt_atom(a))
        .collect()
}

/// A mission's result from what its roles said at the end: the sim's end,
/// every robot's final tree, Alex's summary. Both drivers build it so; each
/// then fills in what only it knows (records, memory, traffic, the LLM's
/// counters).
pub fn result_from_end(
    scenario: &Scenario,
    seed: u64,
    end: hbt_protocol::message::MissionEnd,
    finals: Vec<hbt_protocol::message::FinalTree>,
    summary: hbt_protocol::message::AlexSummary,
    setup_ms: Option<f64>,
    loop_ms: f64,
) -> MissionResult {
    let d = &scenario.domain;
    let micros = |us: &u32| std::time::Duration::from_micros(u64::from(*us));
    let robot_decisions: Vec<std::time::Duration> = finals
        .iter()
        .flat_map(|f| f.decisions_us.iter().map(micros))
        .collect();
    let alex_decisions: Vec<std::time::Duration> = summary.decisions_us.iter().map(micros).collect();
    let alex_assignments: Vec<std::time::Duration> = summary.assignments_us.iter().map(micros).collect();
    let timing = crate::timing::PlanningTimes {
        robot_decisions: crate::timing::Percentiles::of(&robot_decisions),
        alex_decisions: crate::timing::Percentiles::of(&alex_decisions),
        alex_assignments: crate::timing::Percentiles::of(&alex_assignments),
        setup_ms,
        loop_ms,
        per_tick_ms: loop_ms / end.ticks.max(1) as f64,
        ticks: crate::timing::Percentiles::default(),
    };
    let final_trees: Vec<FinalTree> = finals
        .into_iter()
        .map(|f| FinalTree {
            robot: d.robots[f.robot.index()].name.clone(),
            version: f.version,
            nodes: f.tree.len(),
            tree: f.tree,
        })
        .collect();
    MissionResult {
        scenario: scenario.name.clone(),
        seed,
        success: end.success,
        reason: end.reason,
        ticks: end.ticks,
        actions: end.actions,
        actions_failed: end.actions_failed,
        local_extensions: summary.local_extensions,
        delegations: summary.delegations,
        reasoner_calls: summary.reasoner_calls,
        reasoner: summary.reasoner,
        llm: summary.llm,
        goal: scenario.goal.iter().map(|g| d.fmt_lit(g)).collect(),
        drawn: drawn(scenario, seed),
        tree_nodes: final_trees.iter().map(|t| (t.robot.clone(), t.nodes)).collect(),
        final_trees,
        actions_by_robot: actions_by_robot(d, &end.completed),
        completed: end.completed,
        timing: Some(timing),
        peak_rss_mb: None,
        traffic: None,
        process_rss_mb: Default::default(),
        process_file_rss_mb: Default::default(),
        record: Vec::new(),
    }
}

/// Actions completed per robot, every robot of the team named.
pub fn actions_by_robot(
    d: &Domain,
    completed: &[(u64, GroundAction)],
) -> std::collections::BTreeMap<String, u64> {
    let mut m: std::collections::BTreeMap<String, u64> =
        d.robots.iter().map(|r| (r.name.clone(), 0)).collect();
    for (_, a) in completed {
        if let Some(r) = d.robots.get(a.robot.index()) {
            *m.entry(r.name.clone()).or_insert(0) += 1;
        }
    }
    m
}

/// The team's planner over the fixed facts a `Join` carries.
pub fn planner_for(d: &Arc<Domain>, statics: &[hbt_protocol::Atom]) -> Result<Planner, PlanningError> {
    Planner::with_statics(d.clone(), statics)
}

/// Every role of a mission in one process, joined: the sim (initial state
/// drawn for the seed), one agent per robot on the sim adapter, and Alex with
/// the symbolic reasoner, who has every robot's join. The in-process driver
/// starts from here, and so do tests and benchmarks that drive roles by hand.
pub struct Team {
    pub sim: Sim,
    pub robots: Vec<RobotIdx>,
    pub agents: Vec<Agent<SimAdapter>>,
    pub alex: Alex,
    /// The scenario the team runs (its goal from the instruction, if one was given).
    pub scenario: Arc<Scenario>,
}

impl Team {
    pub fn assemble(scenario: &Arc<Scenario>, seed: u64) -> Result<Team, PlanningError> {
        match Team::assemble_with(scenario, seed, None) {
            Ok(t) => Ok(t),
            Err(MissionError::Planning(e)) => Err(e),
            Err(e @ (MissionError::Llm(_) | MissionError::Instruction(_) | MissionError::Driver(_))) => {
                unreachable!("no LLM asked for, no exchange run: {e}")
            }
        }
    }

    /// [`Team::assemble`] with Alex on the LLM reasoner when `llm` is given.
    pub fn assemble_with(
        scenario: &Arc<Scenario>,
        seed: u64,
        llm: Option<&LlmOptions>,
    ) -> Result<Team, MissionError> {
        let crate::in_process::Setup {
            planner,
            reasoner,
            scenario,
        } = crate::in_process::reasoner_for(scenario, seed, llm)?;
        let d = scenario.domain.clone();
        let sim = Sim::new(scenario.clone(), seed);
        let robots: Vec<RobotIdx> = (0..d.robots.len() as u16).map(RobotIdx).collect();
        let mut agents: Vec<Agent<SimAdapter>> = robots
            .iter()
            .map(|&r| Agent::new(r, planner.clone(), SimAdapter::new(r)))
            .collect();
        let mut alex = Alex::new(planner, reasoner, scenario.goal.clone());
        for (r, agent) in robots.iter().zip(agents.iter_mut()) {
            alex.on_join(&agent.join(&sim.join_msg(*r)));
        }
        Ok(Team {
            sim,
            robots,
            agents,
            alex,
            scenario,
        })
    }
}

/// Runs a mission to its end: the goal holds, Alex says why it cannot, or
/// the tick bound is reached.
pub fn run_in_process(
    scenario: Arc<Scenario>,
    opts: &MissionOptions,
    on_event: &mut dyn FnMut(&Event),
) -> Result<MissionResult, MissionError> {
    run_in_process_observed(scenario, opts, on_event, &mut |_| {})
}

/// [`run_in_process`] that also hands each record entry (messages, tree
/// versions) to `on_entry` as soon as a tick phase ends, for a live view.
/// Entries are made only with `opts.record`.
pub fn run_in_process_observed(
    scenario: Arc<Scenario>,
    opts: &MissionOptions,
    on_event: &mut dyn FnMut(&Event),
    on_entry: &mut dyn FnMut(&RecordEntry),
) -> Result<MissionResult, MissionError> {
    crate::in_process::run(scenario, opts, on_event, on_entry)
}

#[cfg(test)]
mod tests {
    use super::team_memory_mb;
    use std::collections::BTreeMap;

    /// Each process's own pages, and the code they share once.
    #[test]
    fn a_teams_memory_counts_the_shared_code_once() {
        let peak: BTreeMap<String, f64> = [("a", 30.0), ("b", 25.0), ("exec", 12.0)]
            .map(|(k, v)| (k.to_string(), v))
            .into();
        let file: BTreeMap<String, f64> = [("a", 15.0), ("b", 15.0), ("exec", 5.0)]
            .map(|(k, v)| (k.to_string(), v))
            .into();
        assert_eq!(team_memory_mb(&peak, &file), 15.0 + 10.0 + 7.0 + 15.0);
        // A process whose file-backed pages were not read counts whole.
        assert_eq!(team_memory_mb(&peak, &BTreeMap::new()), 67.0);
    }
}
