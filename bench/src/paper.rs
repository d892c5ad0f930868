//! Running the benchmark: every suite x task x trial x method.

use hbt_baselines::{MctsConfig, Model, Optimum, optimal_actions_within, optimal_ticks_within, run_mcts};
use hbt_deploy::mission::{MissionOptions, planner_for, run_in_process};
use hbt_protocol::Scenario;
use hbt_protocol::scenario::{Disturbance, DisturbanceEffect, Trigger};
use hbt_sim::Sim;
use serde::Serialize;
use std::sync::Arc;
use std::time::Instant;

/// A method of the benchmark.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    Hbt,
    Optimal,
    Mcts,
    LlmMcts,
    HbtLlm,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Hbt => "hbt",
            Method::Optimal => "optimal",
            Method::Mcts => "mcts",
            Method::LlmMcts => "llm-mcts",
            Method::HbtLlm => "hbt-llm",
        }
    }

    /// Why a method does not run here, if it does not.
    pub fn skipped(self, opts: &BenchOptions) -> Option<&'static str> {
        match self {
            Method::HbtLlm if opts.llm.is_none() => {
                Some("no LLM is configured (--llm URL --llm-model M, or --llm-replay DIR)")
            }
            Method::LlmMcts if opts.llm.is_none() => {
                Some("no LLM is configured (--llm URL --llm-model M, or --llm-replay DIR)")
            }
            _ => None,
        }
    }
}

#[derive(Clone, Debug)]
pub struct BenchOptions {
    pub methods: Vec<Method>,
    pub trials: u32,
    pub mcts: MctsConfig,
    /// Add scripted disturbances to every task (hbt only; see `disturbed`).
    pub disturb: bool,
    /// Only the tasks with these names (e.g. `T1`), all when empty.
    pub tasks: Vec<String>,
    /// Run hbt as `hbt run` does by default: every role its own process over
    /// Zenoh, started from this executable. In process when `None`.
    pub distributed: Option<std::path::PathBuf>,
    /// The LLM for `hbt-llm`; its `record`/`replay` are folders holding one
    /// transcript per run (`<scenario>_<task>_t<trial>.jsonl`).
    pub llm: Option<hbt_deploy::mission::LlmOptions>,
    /// States the optimal search may expand per measure
    /// ([`hbt_baselines::MAX_EXPANSIONS`] by default); past it the run
    /// reports the lower bound proved.
    pub optimal_budget: usize,
}

/// One run: a task, a trial, a method.
#[derive(Clone, Debug, Serialize)]
pub struct PaperRun {
    pub scenario: String,
    pub task: String,
    pub trial: u32,
    pub seed: u64,
    pub method: Method,
    pub success: bool,
    /// Ticks until the goal held (the paper's AS), for successful runs.
    pub ticks: Option<u64>,
    pub actions: Option<u64>,
    pub extensions: u64,
    pub delegations: u64,
    pub reasoner_calls: u64,
    pub planning_ms: f64,
    pub tree_nodes: usize,
    /// hbt-llm: the LLM's counters for the run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub llm: Option<hbt_coordinator::llm::LlmStats>,
    pub note: String,
    /// hbt, trial 0: each robot's final tree as SVG (robot, picture), for
    /// the report (`--out`), not the JSON.
    #[serde(skip)]
    pub tree_svgs: Vec<(String, String)>,
}

/// The same task with the disturbances: the first goal object moved
/// back where it was once it is placed, a container closed again at tick 3,
/// and every action failing with p = 0.1.
pub fn disturbed(s: &Scenario) -> Scenario {
    let mut s = s.clone();
    let d = s.domain.clone();
    s.action_failure_p = 0.1;
    if let (Some(on), Some(first)) = (
        d.predicate("on"),
        s.goal
            .iter()
            .find(|g| g.positive && d.predicate("on") == Some(g.atom.pred)),
    ) && let Some(from) = s
        .init
        .iter()
        .find(|a| a.pred == on && a.args[0] == first.atom.args[0])
    {
        s.disturbances.push(Disturbance {
            trigger: Trigger::When(vec![*first]),
            effect: DisturbanceEffect::Change {
                set: vec![*from],
                clear: vec![first.atom],
            },
        });
    }
    if let Some(closed) = d.predicate("closed")
        && let Some(c) = d.type_id("container").and_then(|t| d.objects_of(t).next())
    {
        let a = hbt_protocol::Atom::new(closed, &[c]);
        s.disturbances.push(Disturbance {
            trigger: Trigger::AtTick(3),
            effect: DisturbanceEffect::Change {
                set: vec![a],
                clear: vec![],
            },
        });
    }
    s
}

fn model_for(s: &Arc<Scenario>, seed: u64) -> (Model, hbt_protocol::AtomSet) {
    let sim = Sim::new(s.clone(), seed);
    let planner = Arc::new(planner_for(&s.domain, &sim.statics()).expect("plannable"));
    (Model::new(planner, s).expect("groundable"), sim.state().clone())
}

fn task_name(s: &Scenario) -> (String, String) {
    match s.name.split_once('/') {
        Some((a, b)) => (a.to_string(), b.to_string()),
        None => (s.name.clone(), s.name.clone()),
    }
}

/// Runs one method on one task and trial.
pub fn run_one(s: &Arc<Scenario>, trial: u32, method: Method, opts: &BenchOptions) -> PaperRun {
    let (scenario, task) = task_name(s);
    let seed = trial as u64;
    let mut rec = PaperRun {
        scenario,
        task,
        trial,
        seed,
        method,
        success: false,
        ticks: None,
        actions: None,
        extensions: 0,
        delegations: 0,
        reasoner_calls: 0,
        planning_ms: 0.0,
        tree_nodes: 0,
        llm: None,
        note: String::new(),
        tree_svgs: Vec::new(),
    };
    if let Some(why) = method.skipped(opts) {
        rec.note = format!("skipped: {why}");
        return rec;
    }
    let t0 = Instant::now();
    match method {
        Method::Hbt | Method::HbtLlm => {
            let llm = (method == Method::HbtLlm).then(|| {
                let mut o = opts.llm.clone().expect("hbt-llm runs with an LLM");
                let file = format!("{}_{}_t{trial}.jsonl", rec.scenario, rec.task);
                o.record = o.record.map(|d| d.join(&file));
                o.replay = o.replay.map(|d| d.join(&file));
                o
            });
            let s = if opts.disturb {
                Arc::new(disturbed(s))
            } else {
                s.clone()
            };
            let result = match (&opts.distributed, hbt_deploy::builtin::task_arg(&s)) {
                (Some(exe), Some(arg)) if !opts.disturb && llm.is_none() => {
                    let launch = hbt_deploy::net::LaunchOptions {
                        scenario_arg: arg,
                        seed,
                        max_ticks: None,
                        verbose: false,
                        timeout: std::time::Duration::from_secs(10),
                        exe: Some(exe.clone()),
                        realtime: None,
                        coordinator_args: vec![],
                        sim_args: vec![],
                        record: false,
                        view: None,
                        ..hbt_deploy::net::LaunchOptions::new("", std::time::Duration::ZERO)
                    };
                    tokio::runtime::Runtime::new()
                        .map_err(|e| e.to_string())
                        .and_then(|rt| {
                            rt.block_on(hbt_deploy::net::run_distributed(s.clone(), &launch))
                                .map_err(|e| format!("{e:#}"))
                        })
                }
                _ => run_in_process(
                    s.clone(),
                    &MissionOptions {
                        seed,
                        max_ticks: None,
                        // The first trial's trees are drawn at their largest.
                        record: trial == 0,
                        llm,
                    },
                    &mut |_| {},
                )
                .map_err(|e| e.to_string()),
            };
            match result {
                Ok(r) => {
                    // hbt-llm succeeds only where the model decided: a run
                    // whose questions the symbolic fallback answered is the
                    // symbolic reasoner's success, not the LLM's.
                    let (success, why) = llm_success(r.success, r.llm.as_ref());
                    rec.success = success;
                    rec.ticks = success.then_some(r.ticks);
                    rec.actions = success.then_some(r.actions);
                    rec.extensions = r.local_extensions + r.delegations;
                    rec.delegations = r.delegations;
                    rec.reasoner_calls = r.reasoner_calls;
                    rec.tree_nodes = r.tree_nodes.values().sum();
                    rec.llm = r.llm;
                    if trial == 0 {
                        rec.tree_svgs = r
                            .final_trees
                            .iter()
                            .map(|f| {
                                let head =
                                    format!("{} {} ({}): {}", rec.scenario, rec.task, method.name(), f.robot);
                                let (title, tree) = match largest_version(&r.record, &f.robot) {
                                    Some((tick, version, t)) if t.len() > f.tree.len() => (
                                        format!("{head} at its largest (version {version}, tick {tick})"),
                                        t,
                                    ),
                                    _ => (format!("{head}, final"), &f.tree),
                                };
                                (f.robot.clone(), hbt_interchange::to_svg(&title, tree, &s.domain))
                            })
                            .collect();
                    }
                    if let Some(why) = why {
                        rec.note = why;
                    } else if !r.success {
                        rec.note = r.reason;
                    }
                }
                Err(e) => rec.note = e,
            }
        }
        Method::Optimal => {
            let (m, init) = model_for(s, seed);
            let a = optimal_actions_within(&m, &init, opts.optimal_budget);
            let t = optimal_ticks_within(&m, &init, opts.optimal_budget);
            rec.success = a.lower_bound().is_some() && t.lower_bound().is_some();
            rec.ticks = t.lower_bound().map(u64::from);
            rec.actions = a.lower_bound().map(u64::from);
            let mut notes = Vec::new();
            if let Optimum::Budget { .. } = a {
                notes.push("actions: a lower bound (search budget reached)");
            }
            if let Optimum::Budget { .. } = t {
                notes.push("ticks: a lower bound (search budget reached)");
            }
            rec.note = notes.join("; ");
        }
        Method::Mcts => {
            let (m, init) = model_for(s, seed);
            let o = run_mcts(&m, &init, &opts.mcts, seed);
            rec.success = o.success;
            rec.ticks = o.success.then_some(o.ticks as u64);
            rec.actions = o.success.then_some(o.actions as u64);
            if !o.success {
                rec.note = format!("no goal after {} decision steps", o.ticks);
            }
        }
        Method::LlmMcts => {
            let (m, init) = model_for(s, seed);
            let mut o = opts.llm.clone().expect("llm-mcts runs with an LLM");
            let file = format!("{}_{}_t{trial}_mcts.jsonl", rec.scenario, rec.task);
            o.record = o.record.map(|d| d.join(&file));
            o.replay = o.replay.map(|d| d.join(&file));
            match o.backend() {
                Ok(backend) => {
                    let mut prior = super::llm_mcts::LlmPrior::new(backend, s.domain.clone(), s.goal.clone());
                    let out = hbt_baselines::run_mcts_with(&m, &init, &opts.mcts, seed, Some(&mut prior));
                    rec.success = out.success;
                    rec.ticks = out.success.then_some(out.ticks as u64);
                    rec.actions = out.success.then_some(out.actions as u64);
                    rec.llm = Some(prior.stats.clone());
                    if !out.success {
                        rec.note = format!("no goal after {} decision steps", out.ticks);
                    }
                }
                Err(e) => rec.note = e.to_string(),
            }
        }
    }
    rec.planning_ms = t0.elapsed().as_secs_f64() * 1e3;
    rec
}

/// Runs every task of every suite on every core (runs are independent and
/// seeded, so the records do not depend on the scheduling), in a fixed order,
/// calling `progress(done, total, record)` as runs finish.
pub fn run_paper(
    suites: &[Vec<Scenario>],
    opts: &BenchOptions,
    progress: &mut (dyn FnMut(usize, usize, &PaperRun) + Send),
) -> Vec<PaperRun> {
    let tasks: Vec<Arc<Scenario>> = suites
        .iter()
        .flatten()
        .filter(|s| opts.tasks.is_empty() || opts.tasks.contains(&task_name(s).1))
        .cloned()
        .map(Arc::new)
        .collect();
    let mut jobs: Vec<(usize, u32, Method)> = Vec::new();
    for t in 0..tasks.len() {
        for trial in 0..opts.trials {
            for &m in &opts.methods {
                jobs.push((t, trial, m));
            }
        }
    }
    // Distributed runs use the machine's cores for their own processes.
    let workers = if opts.distributed.is_some() {
        1
    } else {
        super::parallel::cores()
    };
    super::parallel::run_parallel(
        &jobs,
        workers,
        |&(t, trial, m)| run_one(&tasks[t], trial, m, opts),
        progress,
    )
}

/// A robot's tree at its largest in a run's record (the first version with
/// the most nodes), with its tick and version: served subtrees are retired,
/// so a final tree is often a lone Sequence.
fn largest_version<'a>(
    record: &'a [hbt_deploy::record::RecordEntry],
    robot: &str,
) -> Option<(u64, u64, &'a hbt_protocol::Subtree)> {
    let mut best: Option<(u64, u64, &hbt_protocol::Subtree)> = None;
    for e in record {
        if let hbt_deploy::record::RecordEntry::Tree {
            tick,
            robot: r,
            version,
            tree,
        } = e
            && r == robot
            && best.is_none_or(|(_, _, b)| tree.len() > b.len())
        {
            best = Some((*tick, *version, tree));
        }
    }
    best
}

/// Whether a run counts as a success of its method: an LLM's run (`llm`
/// counters present) only if the model answered every question (no
/// fallback), and why not.
pub fn llm_success(success: bool, llm: Option<&hbt_coordinator::llm::LlmStats>) -> (bool, Option<String>) {
    match llm {
        Some(l) if success && l.fallbacks > 0 => (
            false,
            Some(format!(
                "succeeded, but the symbolic fallback answered {} question(s) (invalid answers {}, request errors {}): not the model's success",
                l.fallbacks, l.invalid_answers, l.errors
            )),
        ),
        _ => (success, None),
    }
}

#[cfg(test)]
mod llm_rows {
    use super::*;

    #[test]
    fn a_run_the_fallback_decided_is_no_llm_success() {
        let mut l = hbt_coordinator::llm::LlmStats::default();
        assert_eq!(llm_success(true, Some(&l)), (true, None), "the model decided");
        l.fallbacks = 2;
        l.invalid_answers = 6;
        let (ok, why) = llm_success(true, Some(&l));
        assert!(!ok);
        assert!(why.unwrap().contains("fallback answered 2"));
        assert_eq!(llm_success(true, None), (true, None), "not an LLM's run");
        assert!(!llm_success(false, Some(&l)).0);
    }
}
