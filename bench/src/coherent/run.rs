//! `hbt bench coherent`: COHERENT's tasks converted (`crate::coherent`), run by
//! hbt and solved by the optimal search, measured against each task's
//! `ground_truth_step_num`.

use crate::coherent::{self, Task};
use hbt_baselines::{Model, Optimum, optimal_action_plan};
use hbt_deploy::mission::{MissionOptions, planner_for, run_in_process};
use hbt_sim::Sim;
use serde::Serialize;
use std::sync::Arc;
use std::time::Instant;

/// States the optimal search may expand per task (COHERENT's tasks need up to
/// ~16 actions of 4 robots; the café-sized default is too small).
pub const OPTIMAL_BUDGET: usize = 2_000_000;

/// One task of one file.
#[derive(Clone, Debug, Serialize)]
pub struct CoherentRun {
    pub file: String,
    pub task_id: u32,
    pub scenario: String,
    pub ground_truth: Option<u32>,
    /// Why the task did not convert (then nothing below ran).
    pub import_error: Option<String>,
    pub hbt_success: bool,
    pub hbt_actions: Option<u64>,
    pub hbt_ticks: Option<u64>,
    pub hbt_note: String,
    pub hbt_ms: f64,
    /// The fewest actions (`None` when unreachable or over the budget).
    pub optimal_actions: Option<u32>,
    /// Over the budget: the lower bound proved.
    pub optimal_bound: Option<u32>,
    pub optimal_expanded: usize,
    pub optimal_ms: f64,
    /// One optimal plan, when found.
    pub optimal_plan: Vec<String>,
}

#[derive(Clone, Debug)]
pub struct CoherentOptions {
    pub run_hbt: bool,
    pub run_optimal: bool,
    pub tasks: Vec<u32>,
    pub optimal_budget: usize,
}

impl Default for CoherentOptions {
    fn default() -> Self {
        CoherentOptions {
            run_hbt: true,
            run_optimal: true,
            tasks: Vec::new(),
            optimal_budget: OPTIMAL_BUDGET,
        }
    }
}

/// Runs one task.
pub fn run_task(file_stem: &str, task: &Task, opts: &CoherentOptions) -> CoherentRun {
    let mut rec = CoherentRun {
        file: file_stem.to_string(),
        task_id: task.task_id,
        scenario: coherent::scenario_name(file_stem, task),
        ground_truth: task.ground_truth(),
        import_error: None,
        hbt_success: false,
        hbt_actions: None,
        hbt_ticks: None,
        hbt_note: String::new(),
        hbt_ms: 0.0,
        optimal_actions: None,
        optimal_bound: None,
        optimal_expanded: 0,
        optimal_ms: 0.0,
        optimal_plan: Vec::new(),
    };
    let s = match coherent::scenario(file_stem, task) {
        Ok(s) => Arc::new(s),
        Err(e) => {
            rec.import_error = Some(e.to_string());
            return rec;
        }
    };
    if opts.run_hbt {
        let t0 = Instant::now();
        match run_in_process(
            s.clone(),
            &MissionOptions {
                seed: 0,
                max_ticks: None,
                record: false,
                llm: None,
            },
            &mut |_| {},
        ) {
            Ok(r) => {
                rec.hbt_success = r.success;
                rec.hbt_actions = r.success.then_some(r.actions);
                rec.hbt_ticks = r.success.then_some(r.ticks);
                if !r.success {
                    rec.hbt_note = r.reason;
                }
            }
            Err(e) => rec.hbt_note = e.to_string(),
        }
        rec.hbt_ms = t0.elapsed().as_secs_f64() * 1e3;
    }
    if opts.run_optimal {
        let t0 = Instant::now();
        let sim = Sim::new(s.clone(), 0);
        match planner_for(&s.domain, &sim.statics()).and_then(|p| Model::new(Arc::new(p), &s)) {
            Ok(m) => {
                let (optimum, plan) = optimal_action_plan(&m, sim.state(), opts.optimal_budget);
                rec.optimal_plan = plan.iter().map(|a| s.domain.fmt_action(a)).collect();
                match optimum {
                    Optimum::Found { cost, expanded } => {
                        rec.optimal_actions = Some(cost);
                        rec.optimal_expanded = expanded;
                    }
                    Optimum::Budget { bound } => {
                        rec.optimal_bound = Some(bound);
                        rec.optimal_expanded = opts.optimal_budget;
                    }
                    Optimum::Unreachable { expanded } => rec.optimal_expanded = expanded,
                }
            }
            Err(e) => rec.hbt_note = e.to_string(),
        }
        rec.optimal_ms = t0.elapsed().as_secs_f64() * 1e3;
    }
    rec
}

/// Every selected task of every file, spread over the cores, in file and task order.
pub fn run_files(
    files: &[(String, Vec<Task>)],
    opts: &CoherentOptions,
    progress: &mut (dyn FnMut(usize, usize, &CoherentRun) + Send),
) -> Vec<CoherentRun> {
    let jobs: Vec<(&str, &Task)> = files
        .iter()
        .flat_map(|(stem, tasks)| tasks.iter().map(move |t| (stem.as_str(), t)))
        .filter(|(_, t)| opts.tasks.is_empty() || opts.tasks.contains(&t.task_id))
        .collect();
    crate::parallel::run_parallel(
        &jobs,
        crate::parallel::cores(),
        |&(stem, task)| run_task(stem, task, opts),
        progress,
    )
}

/// Totals over a set of records.
#[derive(Clone, Debug, Serialize)]
pub struct CoherentSummary {
    pub tasks: usize,
    pub converted: usize,
    pub hbt_solved: usize,
    /// hbt's actions over the ground truth's, summed over the tasks hbt solved.
    pub hbt_actions: u64,
    pub ground_truth_of_solved: u64,
    pub hbt_ratio: Option<f64>,
    /// Tasks where the optimum was found and equals the ground truth.
    pub optimal_equal: usize,
    pub optimal_found: usize,
    /// (file, task, optimum or bound, ground truth) where they differ.
    pub optimal_differs: Vec<(String, u32, Option<u32>, Option<u32>)>,
}

pub fn summarize(records: &[CoherentRun]) -> CoherentSummary {
    let solved: Vec<&CoherentRun> = records.iter().filter(|r| r.hbt_success).collect();
    let hbt_actions: u64 = solved.iter().filter_map(|r| r.hbt_actions).sum();
    let gt: u64 = solved.iter().filter_map(|r| r.ground_truth).map(u64::from).sum();
    let ran_optimal: Vec<&CoherentRun> = records
        .iter()
        .filter(|r| r.optimal_actions.is_some() || r.optimal_bound.is_some() || r.optimal_expanded > 0)
        .collect();
    CoherentSummary {
        tasks: records.len(),
        converted: records.iter().filter(|r| r.import_error.is_none()).count(),
        hbt_solved: solved.len(),
        hbt_actions,
        ground_truth_of_solved: gt,
        hbt_ratio: (gt > 0).then(|| hbt_actions as f64 / gt as f64),
        optimal_equal: records
            .iter()
            .filter(|r| r.optimal_actions.is_some() && r.optimal_actions == r.ground_truth)
            .count(),
        optimal_found: records.iter().filter(|r| r.optimal_actions.is_some()).count(),
        optimal_differs: ran_optimal
            .iter()
            .filter(|r| r.optimal_actions != r.ground_truth)
            .map(|r| {
                (
                    r.file.clone(),
                    r.task_id,
                    r.optimal_actions.or(r.optimal_bound),
                    r.ground_truth,
                )
            })
            .collect(),
    }
}

fn opt_cell(r: &CoherentRun) -> String {
    match (r.optimal_actions, r.optimal_bound) {
        (Some(a), _) => a.to_string(),
        (None, Some(b)) => format!(">={b}"),
        (None, None) if r.optimal_expanded > 0 => "none".into(),
        _ => "-".into(),
    }
}

/// The per-task table and the summary, as printed.
pub fn table(records: &[CoherentRun]) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "{:<6} {:>4} {:>4} {:>7} {:>5} {:>6} {:>5} {:>9} {:>9}  note\n",
        "file", "task", "GT", "optimal", "hbt", "hbt/GT", "ticks", "opt ms", "hbt ms"
    ));
    for r in records {
        let hbt = r.hbt_actions.map(|a| a.to_string()).unwrap_or_else(|| "x".into());
        let ratio = match (r.hbt_actions, r.ground_truth) {
            (Some(a), Some(g)) if g > 0 => format!("{:.2}", a as f64 / g as f64),
            _ => "-".into(),
        };
        let note = r.import_error.clone().unwrap_or_else(|| r.hbt_note.clone());
        s.push_str(&format!(
            "{:<6} {:>4} {:>4} {:>7} {:>5} {:>6} {:>5} {:>9.1} {:>9.1}  {}\n",
            r.file,
            r.task_id,
            r.ground_truth
                .map(|g| g.to_string())
                .unwrap_or_else(|| "-".into()),
            opt_cell(r),
            hbt,
            ratio,
            r.hbt_ticks.map(|t| t.to_string()).unwrap_or_else(|| "-".into()),
            r.optimal_ms,
            r.hbt_ms,
            note
        ));
    }
    let sum = summarize(records);
    s.push_str(&format!(
        "\n{} tasks, {} converted; hbt solved {} ({:.0}%), actions {} vs ground truth {} (ratio {}); optimal = ground truth on {}/{} found\n",
        sum.tasks,
        sum.converted,
        sum.hbt_solved,
        100.0 * sum.hbt_solved as f64 / sum.tasks.max(1) as f64,
        sum.hbt_actions,
        sum.ground_truth_of_solved,
        sum.hbt_ratio.map(|r| format!("{r:.3}")).unwrap_or_else(|| "-".into()),
        sum.optimal_equal,
        sum.optimal_found,
    ));
    for (f, t, o, g) in &sum.optimal_differs {
        s.push_str(&format!(
            "  {f} task {t}: optimal {} vs ground truth {}\n",
            o.map(|x| x.to_string()).unwrap_or_else(|| "none".into()),
            g.map(|x| x.to_string()).unwrap_or_else(|| "-".into())
        ));
    }
    s
}
