//! `hbt bench instructions`: what a model makes of a person's words. Each
//! task pairs an instruction with its goal: COHERENT's task files give
//! `goal_instruction` and `task_goal` (converted as `hbt bench coherent`
//! converts them), a suite of ours gives each task's `description` and
//! `goal`. The model is asked for the goal conditions (the `--instruction`
//! path, `LlmReasoner::goals_from_instruction`: constrained to the scene's
//! facts, an invalid answer sent back with the error), and its answer is
//! scored against the truth as sets of goal facts: exact match, precision,
//! recall and F1. Then hbt runs a mission to the parsed goal (the symbolic
//! reasoner, in process) and the world it ends in is checked against the
//! true goal: a different but equivalent wording still counts there.

use hbt_coordinator::llm::{ChatBackend, ChatMessage, ChatReply, LlmError, LlmReasoner};
use hbt_coordinator::reasoner::Reasoner;
use hbt_protocol::{Literal, Scenario};
use serde::Serialize;
use std::sync::{Arc, Mutex};

/// One instruction and the goal it means.
pub struct InstructionTask {
    /// `env0#3`, `S1/T4`: where the pair comes from.
    pub name: String,
    pub instruction: String,
    /// The scene, with the true goal as its goal.
    pub scenario: Arc<Scenario>,
}

/// How one instruction came out.
#[derive(Clone, Debug, Serialize)]
pub struct InstructionRun {
    pub name: String,
    pub instruction: String,
    pub truth: Vec<String>,
    /// The model's goal, parsed (empty when it gave no valid one).
    pub answer: Vec<String>,
    /// Why no valid goal came back (after the retries), if it did not.
    pub invalid: Option<String>,
    /// Invalid answers sent back to the model on the way (each retry).
    pub invalid_answers: u64,
    pub exact: bool,
    pub precision: f64,
    pub recall: f64,
    pub f1: f64,
    /// Whether hbt's mission to the model's goal ends where the true goal
    /// holds (`None`: no valid goal to run).
    pub mission_meets_truth: Option<bool>,
    /// Why the mission did not (it failed, or its end misses a true fact).
    pub mission_note: Option<String>,
    pub calls: u64,
    pub latency_ms: f64,
}

/// A backend shared by every task's reasoner: one HTTP client, one
/// transcript recorded or replayed for the whole bench.
#[derive(Clone)]
pub struct SharedBackend(pub Arc<Mutex<Box<dyn ChatBackend>>>);

impl ChatBackend for SharedBackend {
    fn chat(
        &mut self,
        messages: &[ChatMessage],
        schema: Option<&serde_json::Value>,
    ) -> Result<ChatReply, LlmError> {
        self.0.lock().expect("shared backend").chat(messages, schema)
    }
}

/// A task that did not convert, and why.
pub type NotConverted = (String, String);

/// The tasks of COHERENT task files: every task that converts (the others
/// are returned with why, as `hbt bench coherent` reports them).
pub fn coherent_tasks(path: &std::path::Path) -> anyhow::Result<(Vec<InstructionTask>, Vec<NotConverted>)> {
    let stem = crate::coherent::file_stem(path);
    let mut out = Vec::new();
    let mut failed = Vec::new();
    for t in crate::coherent::read_tasks(path)? {
        let name = format!("{stem}#{}", t.task_id);
        let instruction = t
            .goal_instruction
            .iter()
            .map(|s| s.trim())
            .collect::<Vec<_>>()
            .join(" ");
        match crate::coherent::scenario(&stem, &t) {
            Ok(s) => out.push(InstructionTask {
                name,
                instruction,
                scenario: Arc::new(s),
            }),
            Err(e) => failed.push((name, e.to_string())),
        }
    }
    Ok((out, failed))
}

/// The tasks of a suite: each task's description is its instruction.
pub fn suite_tasks(suite: &[Scenario]) -> Vec<InstructionTask> {
    suite
        .iter()
        .map(|s| InstructionTask {
            name: s.name.clone(),
            instruction: s.description.clone(),
            scenario: Arc::new(s.clone()),
        })
        .collect()
}

/// Precision, recall and F1 of `answer` against `truth` (sets of facts).
pub fn score(answer: &[Literal], truth: &[Literal]) -> (bool, f64, f64, f64) {
    let mut a: Vec<Literal> = answer.to_vec();
    a.sort();
    a.dedup();
    let mut t: Vec<Literal> = truth.to_vec();
    t.sort();
    t.dedup();
    let hit = a.iter().filter(|l| t.contains(l)).count() as f64;
    let p = if a.is_empty() { 0.0 } else { hit / a.len() as f64 };
    let r = if t.is_empty() { 0.0 } else { hit / t.len() as f64 };
    let f1 = if p + r > 0.0 { 2.0 * p * r / (p + r) } else { 0.0 };
    (a == t, p, r, f1)
}

/// Asks `backend`'s model for `task`'s goal, scores it and runs the
/// mission check.
pub fn run_task(task: &InstructionTask, backend: SharedBackend, seed: u64) -> InstructionRun {
    let s = &task.scenario;
    let d = s.domain.clone();
    let truth: Vec<String> = s.goal.iter().map(|l| d.fmt_lit(l)).collect();
    let mut run = InstructionRun {
        name: task.name.clone(),
        instruction: task.instruction.clone(),
        truth,
        answer: Vec::new(),
        invalid: None,
        invalid_answers: 0,
        exact: false,
        precision: 0.0,
        recall: 0.0,
        f1: 0.0,
        mission_meets_truth: None,
        mission_note: None,
        calls: 0,
        latency_ms: 0.0,
    };
    let sim = hbt_sim::Sim::new(s.clone(), seed);
    let planner = match hbt_deploy::mission::planner_for(&d, &sim.statics()) {
        Ok(p) => Arc::new(p),
        Err(e) => {
            run.invalid = Some(format!("the scene cannot be planned: {e}"));
            return run;
        }
    };
    let mut r = LlmReasoner::new(planner, Box::new(backend), hbt_coordinator::llm::Fallback::Fail);
    let answer = r.goals_from_instruction(sim.state(), &task.instruction);
    if let Some(st) = r.llm_stats() {
        run.invalid_answers = st.invalid_answers;
        run.calls = st.calls;
        run.latency_ms = st.latency_ms;
    }
    let goal = match answer {
        Ok(g) => g,
        Err(why) => {
            run.invalid = Some(why);
            return run;
        }
    };
    run.answer = goal.iter().map(|l| d.fmt_lit(l)).collect();
    (run.exact, run.precision, run.recall, run.f1) = score(&goal, &s.goal);
    let (meets, note) = mission_check(s, &goal, seed);
    run.mission_meets_truth = Some(meets);
    run.mission_note = note;
    run
}

/// hbt's mission to `goal` from `s`'s start, and whether the world it ends
/// in satisfies `s`'s own goal (the completed actions applied to the start,
/// as the sim applied them: the sim is deterministic for a seed).
fn mission_check(s: &Arc<Scenario>, goal: &[Literal], seed: u64) -> (bool, Option<String>) {
    let mut to = (**s).clone();
    to.goal = goal.to_vec();
    let to = Arc::new(to);
    let opts = hbt_deploy::mission::MissionOptions {
        seed,
        max_ticks: None,
        record: false,
        llm: None,
    };
    let result = match hbt_deploy::in_process::run(to.clone(), &opts, &mut |_| {}, &mut |_| {}) {
        Ok(r) => r,
        Err(e) => return (false, Some(format!("the mission did not run: {e}"))),
    };
    if !result.success {
        return (false, Some(format!("the mission failed: {}", result.reason)));
    }
    let d = &s.domain;
    let mut state = hbt_sim::Sim::new(to, seed).state().clone();
    for (_, a) in &result.completed {
        a.apply(d, &mut state);
    }
    let missed: Vec<String> = s
        .goal
        .iter()
        .filter(|l| !hbt_protocol::action::holds(&state, l))
        .map(|l| d.fmt_lit(l))
        .collect();
    if missed.is_empty() {
        (true, None)
    } else {
        (false, Some(format!("the true goal misses {}", missed.join(", "))))
    }
}

/// The bench's figures over its runs.
#[derive(Clone, Debug, Serialize)]
pub struct InstructionSummary {
    pub tasks: usize,
    pub valid: usize,
    pub invalid: usize,
    /// Invalid answers sent back with the error (a task can have several).
    pub invalid_answers: u64,
    pub exact: usize,
    /// Means over every task (an invalid one scores 0).
    pub precision: f64,
    pub recall: f64,
    pub f1: f64,
    /// Missions run (one per valid goal) and how many ended where the true
    /// goal holds; of those, the exact matches' missions.
    pub missions: usize,
    pub missions_meet_truth: usize,
    pub exact_missions_meet_truth: usize,
    pub calls: u64,
    pub mean_latency_ms: f64,
}

pub fn summarize(runs: &[InstructionRun]) -> InstructionSummary {
    let n = runs.len().max(1) as f64;
    let mean = |f: &dyn Fn(&InstructionRun) -> f64| runs.iter().map(f).sum::<f64>() / n;
    let calls: u64 = runs.iter().map(|r| r.calls).sum();
    InstructionSummary {
        tasks: runs.len(),
        valid: runs.iter().filter(|r| r.invalid.is_none()).count(),
        invalid: runs.iter().filter(|r| r.invalid.is_some()).count(),
        invalid_answers: runs.iter().map(|r| r.invalid_answers).sum(),
        exact: runs.iter().filter(|r| r.exact).count(),
        precision: mean(&|r| r.precision),
        recall: mean(&|r| r.recall),
        f1: mean(&|r| r.f1),
        missions: runs.iter().filter(|r| r.mission_meets_truth.is_some()).count(),
        missions_meet_truth: runs
            .iter()
            .filter(|r| r.mission_meets_truth == Some(true))
            .count(),
        exact_missions_meet_truth: runs
            .iter()
            .filter(|r| r.exact && r.mission_meets_truth == Some(true))
            .count(),
        calls,
        mean_latency_ms: if calls == 0 {
            0.0
        } else {
            runs.iter().map(|r| r.latency_ms).sum::<f64>() / calls as f64
        },
    }
}

/// One line per task, then the summary.
pub fn table(runs: &[InstructionRun], s: &InstructionSummary) -> String {
    use std::fmt::Write;
    let mut t = String::new();
    let _ = writeln!(
        t,
        "{:<14} {:>5} {:>5} {:>5} {:>5} {:>7} {:>8}  answer",
        "task", "exact", "P", "R", "F1", "invalid", "mission"
    );
    for r in runs {
        let answer = match &r.invalid {
            Some(why) => format!("(no valid goal: {})", why.chars().take(80).collect::<String>()),
            None => r.answer.join(", "),
        };
        let _ = writeln!(
            t,
            "{:<14} {:>5} {:>5.2} {:>5.2} {:>5.2} {:>7} {:>8}  {}",
            r.name,
            if r.exact { "yes" } else { "no" },
            r.precision,
            r.recall,
            r.f1,
            r.invalid_answers,
            match r.mission_meets_truth {
                Some(true) => "meets",
                Some(false) => "misses",
                None => "-",
            },
            answer
        );
    }
    let _ = writeln!(
        t,
        "\n{} tasks: {} exact ({:.0}%), precision {:.2}, recall {:.2}, F1 {:.2} (means; no valid goal scores 0); \
         {} without a valid goal, {} invalid answers sent back; missions to the model's goal meet the true goal on {}/{} \
         ({} of the {} exact); {} calls, {:.0} ms a call",
        s.tasks,
        s.exact,
        100.0 * s.exact as f64 / s.tasks.max(1) as f64,
        s.precision,
        s.recall,
        s.f1,
        s.invalid,
        s.invalid_answers,
        s.missions_meet_truth,
        s.missions,
        s.exact_missions_meet_truth,
        s.exact,
        s.calls,
        s.mean_latency_ms
    );
    t
}
