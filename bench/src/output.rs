//! The benchmark's outputs: the paper's Table IV (per task) and Table III
//! (per scenario) as text, CSV and JSON of every run, and an SVG chart.

use super::paper::{Method, PaperRun};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write;

/// SR and AS of one method on one scenario.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    pub scenario: String,
    pub method: Method,
    pub runs: usize,
    pub sr_percent: f64,
    /// Mean ticks of the successful runs.
    pub avg_steps: Option<f64>,
    /// Mean actions of the successful runs.
    pub avg_actions: Option<f64>,
    /// Ticks over the optimum's, on the runs both solved.
    pub ticks_vs_optimal: Option<f64>,
    pub planning_ms_total: f64,
    pub skipped: Option<String>,
    /// Runs of the scenario whose `optimal` ticks are only a proven lower
    /// bound (its search budget ran out): the optimum's AS is then at least
    /// what is shown, and a method's ratio to it at most.
    pub optimal_bounds: usize,
    /// An LLM method's counters over the runs: who decided.
    pub llm: Option<LlmTotals>,
}

/// What an LLM method's model did over a scenario's runs.
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct LlmTotals {
    /// Questions Alex asked the reasoner.
    pub questions: u64,
    /// Those the symbolic fallback answered (the rest the model did).
    pub fallbacks: u64,
    /// Requests made (retries after an invalid answer count).
    pub calls: u64,
    pub invalid_answers: u64,
    pub errors: u64,
    /// Runs that succeeded only with the fallback's help (not counted in SR).
    pub fallback_successes: usize,
    /// The model's own choices: decided (valid answers), with more than
    /// one candidate, the symbolic reasoner's choice, the first listed
    /// (with more than one), the example's reason copied (`LlmStats`).
    pub decided: u64,
    pub among_several: u64,
    pub same_as_symbolic: u64,
    pub first_listed: u64,
    pub reason_copied: u64,
}

/// Whether an `optimal` run's ticks are only a lower bound.
fn ticks_bound(r: &PaperRun) -> bool {
    r.method == Method::Optimal && r.note.contains("ticks: a lower bound")
}

fn scenarios(records: &[PaperRun]) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for r in records {
        if !v.contains(&r.scenario) {
            v.push(r.scenario.clone());
        }
    }
    v
}

fn methods(records: &[PaperRun]) -> Vec<Method> {
    let mut v: Vec<Method> = Vec::new();
    for r in records {
        if !v.contains(&r.method) {
            v.push(r.method);
        }
    }
    v
}

fn mean(v: impl Iterator<Item = f64>) -> Option<f64> {
    let v: Vec<f64> = v.collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

pub fn summarize(records: &[PaperRun]) -> Vec<Summary> {
    let mut out = Vec::new();
    for s in scenarios(records) {
        for m in methods(records) {
            let runs: Vec<&PaperRun> = records
                .iter()
                .filter(|r| r.scenario == s && r.method == m)
                .collect();
            let skipped = runs
                .first()
                .and_then(|r| r.note.strip_prefix("skipped: ").map(String::from));
            let ok: Vec<&&PaperRun> = runs.iter().filter(|r| r.success).collect();
            let paired = mean(ok.iter().filter_map(|r| {
                let opt = records.iter().find(|o| {
                    o.method == Method::Optimal
                        && o.scenario == r.scenario
                        && o.task == r.task
                        && o.trial == r.trial
                        && o.success
                })?;
                Some(r.ticks? as f64 / opt.ticks?.max(1) as f64)
            }));
            let optimal_bounds = records
                .iter()
                .filter(|r| r.scenario == s && ticks_bound(r))
                .count();
            let llm = runs.iter().any(|r| r.llm.is_some()).then(|| {
                let mut t = LlmTotals::default();
                for r in &runs {
                    if let Some(l) = &r.llm {
                        t.questions += r.reasoner_calls;
                        t.fallbacks += l.fallbacks;
                        t.calls += l.calls;
                        t.invalid_answers += l.invalid_answers;
                        t.errors += l.errors;
                        t.decided += l.decided;
                        t.among_several += l.among_several;
                        t.same_as_symbolic += l.same_as_symbolic;
                        t.first_listed += l.first_listed;
                        t.reason_copied += l.reason_copied;
                        t.fallback_successes += usize::from(r.note.contains("not the model's success"));
                    }
                }
                t
            });
            out.push(Summary {
                llm,
                optimal_bounds,
                scenario: s.clone(),
                method: m,
                runs: runs.len(),
                sr_percent: if runs.is_empty() {
                    0.0
                } else {
                    100.0 * ok.len() as f64 / runs.len() as f64
                },
                avg_steps: mean(ok.iter().filter_map(|r| r.ticks.map(|t| t as f64))),
                avg_actions: mean(ok.iter().filter_map(|r| r.actions.map(|t| t as f64))),
                ticks_vs_optimal: if m == Method::Optimal { None } else { paired },
                planning_ms_total: runs.iter().map(|r| r.planning_ms).sum(),
                skipped,
            });
        }
    }
    out
}

/// Table IV: one block per scenario, a row per method, a cell per task: the
/// mean ticks over the trials, `x` when no trial succeeded, and the success
/// count when only some did.
pub fn table_iv(records: &[PaperRun]) -> String {
    let mut out = String::new();
    for s in scenarios(records) {
        let tasks = tasks_of(records, &s);
        let _ = write!(out, "{s:<9}");
        for t in &tasks {
            let _ = write!(out, " {t:>6}");
        }
        out.push('\n');
        for m in methods(records) {
            let _ = write!(out, "{:<9}", m.name());
            for t in &tasks {
                let _ = write!(out, " {:>6}", cell(records, &s, t, m));
            }
            out.push('\n');
        }
        out.push('\n');
    }
    out.push_str(CELLS);
    out
}

/// Table IV turned for a user's scenario files (`hbt bench scenarios`): a
/// row per file, a column per method, the same cells.
pub fn table_by_task(records: &[PaperRun]) -> String {
    let mut out = String::new();
    let rows: Vec<(String, String)> = scenarios(records)
        .into_iter()
        .flat_map(|s| tasks_of(records, &s).into_iter().map(move |t| (s.clone(), t)))
        .collect();
    let width = rows
        .iter()
        .map(|(_, t)| t.len())
        .max()
        .unwrap_or(0)
        .max("scenario".len());
    let _ = write!(out, "{:<width$}", "scenario");
    let ms = methods(records);
    for m in &ms {
        let _ = write!(out, " {:>9}", m.name());
    }
    out.push('\n');
    for (s, t) in &rows {
        let _ = write!(out, "{t:<width$}");
        for &m in &ms {
            let _ = write!(out, " {:>9}", cell(records, s, t, m));
        }
        out.push('\n');
    }
    out.push('\n');
    out.push_str(CELLS);
    out
}

const CELLS: &str = "cells: mean ticks over the trials; x: no trial succeeded; 5.0*3: only 3 trials succeeded; -: skipped; >=9.0: optimal's search budget ran out, a proven lower bound\n";

/// The tasks of scenario `s`, in the records' order.
fn tasks_of(records: &[PaperRun], s: &str) -> Vec<String> {
    let mut tasks: Vec<String> = Vec::new();
    for r in records.iter().filter(|r| r.scenario == s) {
        if !tasks.contains(&r.task) {
            tasks.push(r.task.clone());
        }
    }
    tasks
}

/// One cell of Table IV: method `m` on task `t` of scenario `s`.
fn cell(records: &[PaperRun], s: &str, t: &str, m: Method) -> String {
    let runs: Vec<&PaperRun> = records
        .iter()
        .filter(|r| r.scenario == s && r.task == t && r.method == m)
        .collect();
    let ok: Vec<f64> = runs
        .iter()
        .filter(|r| r.success)
        .filter_map(|r| r.ticks.map(|x| x as f64))
        .collect();
    if runs.first().is_some_and(|r| r.note.starts_with("skipped")) {
        "-".to_string()
    } else if ok.is_empty() {
        "x".to_string()
    } else {
        let avg = ok.iter().sum::<f64>() / ok.len() as f64;
        let at_least = if runs.iter().any(|r| ticks_bound(r)) {
            ">="
        } else {
            ""
        };
        if ok.len() == runs.len() {
            format!("{at_least}{avg:.1}")
        } else {
            format!("{at_least}{avg:.1}*{}", ok.len())
        }
    }
}

/// Table III: SR and AS per scenario and method, with the ratio to the optimum.
pub fn table_iii(summary: &[Summary]) -> String {
    let mut out = String::new();
    let scen: Vec<String> = {
        let mut v: Vec<String> = Vec::new();
        for s in summary {
            if !v.contains(&s.scenario) {
                v.push(s.scenario.clone());
            }
        }
        v
    };
    let _ = write!(out, "{:<9}", "method");
    for s in &scen {
        let _ = write!(out, " | {s:>5} SR%      AS   /opt");
    }
    out.push('\n');
    let mut ms: Vec<Method> = Vec::new();
    for s in summary {
        if !ms.contains(&s.method) {
            ms.push(s.method);
        }
    }
    let mut any_bound = false;
    for m in ms {
        let _ = write!(out, "{:<9}", m.name());
        for sc in &scen {
            let Some(x) = summary.iter().find(|x| x.method == m && &x.scenario == sc) else {
                continue;
            };
            if x.skipped.is_some() {
                let _ = write!(out, " | {:>22}", "skipped");
                continue;
            }
            let f = |v: Option<f64>, p: usize, mark: &str| {
                v.map(|v| format!("{mark}{v:.p$}")).unwrap_or_else(|| "-".into())
            };
            let bound = x.optimal_bounds > 0;
            let steps_mark = if bound && m == Method::Optimal { ">=" } else { "" };
            let ratio_mark = if bound { "<=" } else { "" };
            let _ = write!(
                out,
                " | {:>9.0} {:>7} {:>6}",
                x.sr_percent,
                f(x.avg_steps, 2, steps_mark),
                f(x.ticks_vs_optimal, 2, ratio_mark)
            );
            any_bound |= bound;
        }
        out.push('\n');
    }
    if any_bound {
        out.push_str("optimal's search budget ran out on some runs: its AS there is a proven lower bound (>=), so the ratios to it are upper bounds (<=)\n");
    }
    for s in summary
        .iter()
        .filter_map(|s| s.skipped.as_ref().map(|w| (s.method, w)))
        .collect::<BTreeMap<_, _>>()
        .iter()
        .map(|(m, w)| format!("{}: skipped, {w}", m.name()))
    {
        let _ = writeln!(out, "{s}");
    }
    // Who decided an LLM method's runs: SR counts the model's decisions
    // only (a run the fallback rescued is not a success of the model).
    for s in summary.iter().filter(|s| s.skipped.is_none()) {
        if let Some(t) = &s.llm {
            let _ = writeln!(
                out,
                "{} {}: {} questions, {} decided by the model, {} by the symbolic fallback ({} runs it rescued, not counted in SR); {} requests, {} invalid answers, {} request errors",
                s.method.name(),
                s.scenario,
                t.questions,
                t.questions.saturating_sub(t.fallbacks),
                t.fallbacks,
                t.fallback_successes,
                t.calls,
                t.invalid_answers,
                t.errors
            );
            let _ = writeln!(
                out,
                "{} {}: of the model's {} choices, {} among several candidates, {} the symbolic reasoner's, {} the first listed (of those among several), {} with the example's reason copied",
                s.method.name(),
                s.scenario,
                t.decided,
                t.among_several,
                t.same_as_symbolic,
                t.first_listed,
                t.reason_copied
            );
        }
    }
    out
}

pub fn csv(records: &[PaperRun]) -> String {
    let o = |v: Option<u64>| v.map(|v| v.to_string()).unwrap_or_default();
    let rows = records.iter().map(|r| {
        vec![
            r.scenario.clone(),
            r.task.clone(),
            r.trial.to_string(),
            r.seed.to_string(),
            r.method.name().to_string(),
            r.success.to_string(),
            o(r.ticks),
            o(r.actions),
            r.extensions.to_string(),
            r.delegations.to_string(),
            r.reasoner_calls.to_string(),
            format!("{:.3}", r.planning_ms),
            r.tree_nodes.to_string(),
            r.note.clone(),
        ]
    });
    csv_text(
        &[
            "scenario",
            "task",
            "trial",
            "seed",
            "method",
            "success",
            "ticks",
            "actions",
            "extensions",
            "delegations",
            "reasoner_calls",
            "planning_ms",
            "tree_nodes",
            "note",
        ],
        rows,
    )
}

/// A CSV table (the csv crate quotes every field that needs it).
pub fn csv_text(header: &[&str], rows: impl Iterator<Item = Vec<String>>) -> String {
    let mut w = ::csv::Writer::from_writer(Vec::new());
    // Writing to memory cannot fail but for a row of the wrong length,
    // which the callers' fixed columns rule out.
    w.write_record(header).expect("a CSV header in memory");
    for row in rows {
        w.write_record(&row).expect("a CSV row in memory");
    }
    let bytes = w.into_inner().expect("a CSV table in memory");
    String::from_utf8(bytes).expect("CSV of UTF-8 fields is UTF-8")
}

/// Two grouped bar charts side by side: SR (%) and AS (ticks) per scenario,
/// one bar per method.
pub fn svg(summary: &[Summary]) -> String {
    let colors = ["#4e79a7", "#f28e2b", "#59a14f", "#e15759", "#76b7b2"];
    let mut scen: Vec<&str> = Vec::new();
    let mut ms: Vec<Method> = Vec::new();
    for s in summary {
        if !scen.contains(&s.scenario.as_str()) {
            scen.push(&s.scenario);
        }
        if s.skipped.is_none() && !ms.contains(&s.method) {
            ms.push(s.method);
        }
    }
    let (w, h, pad) = (360.0, 220.0, 40.0);
    let max_as = summary.iter().filter_map(|s| s.avg_steps).fold(1.0f64, f64::max);
    let mut out = format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{}" height="{}" font-family="sans-serif" font-size="11">"#,
        2.0 * w + 3.0 * pad,
        h + 3.0 * pad
    );
    for (panel, (title, maxv)) in [
        ("Success rate (%)", 100.0),
        ("Average steps (ticks)", max_as * 1.1),
    ]
    .iter()
    .enumerate()
    {
        let x0 = pad + panel as f64 * (w + pad);
        let _ = write!(out, r#"<text x="{}" y="20" font-size="13">{title}</text>"#, x0);
        let _ = write!(
            out,
            r#"<line x1="{x0}" y1="{}" x2="{}" y2="{}" stroke="black"/>"#,
            pad + h,
            x0 + w,
            pad + h
        );
        let group = w / scen.len().max(1) as f64;
        let bar = group * 0.8 / ms.len().max(1) as f64;
        for (i, sc) in scen.iter().enumerate() {
            let gx = x0 + i as f64 * group + group * 0.1;
            let _ = write!(
                out,
                r#"<text x="{}" y="{}" text-anchor="middle">{sc}</text>"#,
                gx + group * 0.4,
                pad + h + 15.0
            );
            for (j, m) in ms.iter().enumerate() {
                let Some(s) = summary.iter().find(|s| s.scenario == *sc && s.method == *m) else {
                    continue;
                };
                let v = if panel == 0 {
                    Some(s.sr_percent)
                } else {
                    s.avg_steps
                };
                let Some(v) = v else { continue };
                let bh = h * v / maxv;
                let bx = gx + j as f64 * bar;
                let _ = write!(
                    out,
                    r#"<rect x="{bx:.1}" y="{:.1}" width="{:.1}" height="{bh:.1}" fill="{}"><title>{} {sc}: {v:.2}</title></rect>"#,
                    pad + h - bh,
                    bar * 0.9,
                    colors[j % colors.len()],
                    m.name()
                );
                let _ = write!(
                    out,
                    r#"<text x="{:.1}" y="{:.1}" text-anchor="middle" font-size="9">{v:.1}</text>"#,
                    bx + bar * 0.45,
                    pad + h - bh - 3.0
                );
            }
        }
    }
    for (j, m) in ms.iter().enumerate() {
        let y = 2.0 * pad + h + 5.0;
        let x = pad + j as f64 * 90.0;
        let _ = write!(
            out,
            r#"<rect x="{x}" y="{}" width="10" height="10" fill="{}"/><text x="{}" y="{}">{}</text>"#,
            y - 9.0,
            colors[j % colors.len()],
            x + 14.0,
            y,
            m.name()
        );
    }
    out.push_str("</svg>\n");
    out
}

/// One page for the benchmark's results: the chart, both tables, and links
/// to the data files written beside it.
pub fn html_report(table_iii: &str, table_iv: &str, trees: &[String]) -> String {
    let esc = hbt_interchange::escape_xml;
    format!(
        "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>hbt bench</title>\n\
<style>body{{font:14px system-ui,sans-serif;margin:1em}} pre{{font-size:12px}}</style></head><body>\n\
<h1>hbt bench paper</h1>\n<p><img src=\"chart.svg\" alt=\"SR and AS per scenario and method\"></p>\n\
<h2>Table III: success rate and average steps</h2>\n<pre>{}</pre>\n\
<h2>Table IV: ticks per task</h2>\n<pre>{}</pre>\n\
<p>Data: <a href=\"records.json\">records.json</a>, <a href=\"records.csv\">records.csv</a>, \
<a href=\"summary.json\">summary.json</a>, <a href=\"chart.svg\">chart.svg</a></p>\n\
<h2>Final trees (hbt, trial 0)</h2>\n<p>{}</p>\n</body></html>\n",
        esc(table_iii),
        esc(table_iv),
        trees
            .iter()
            .map(|f| format!("<a href=\"trees/{f}\">{}</a>", esc(f.trim_end_matches(".svg"))))
            .collect::<Vec<_>>()
            .join(" · ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(method: Method, task: &str, ticks: u64, note: &str) -> PaperRun {
        PaperRun {
            scenario: "S3".into(),
            task: task.into(),
            trial: 0,
            seed: 0,
            method,
            success: true,
            ticks: Some(ticks),
            actions: Some(ticks),
            extensions: 0,
            delegations: 0,
            reasoner_calls: 0,
            planning_ms: 0.0,
            tree_nodes: 0,
            llm: None,
            note: note.into(),
            tree_svgs: vec![],
        }
    }

    #[test]
    fn a_lower_bound_of_the_optimum_is_marked_where_it_shows() {
        let records = vec![
            run(Method::Hbt, "T1", 5, ""),
            run(Method::Optimal, "T1", 5, ""),
            run(Method::Hbt, "T2", 12, ""),
            run(
                Method::Optimal,
                "T2",
                10,
                "ticks: a lower bound (search budget reached)",
            ),
        ];
        let iv = table_iv(&records);
        let optimal = iv.lines().find(|l| l.starts_with("optimal")).unwrap();
        assert_eq!(
            optimal.split_whitespace().collect::<Vec<_>>(),
            ["optimal", "5.0", ">=10.0"]
        );
        let iii = table_iii(&summarize(&records));
        assert!(iii.contains(">=7.50") && iii.contains("<=1.10"), "{iii}");
        assert!(iii.contains("proven lower bound"), "{iii}");
        // Without a bound, nothing is marked.
        let exact = table_iii(&summarize(&records[..2]));
        assert!(!exact.contains(">=") && !exact.contains("<="), "{exact}");
    }

    #[test]
    fn an_llm_methods_row_says_who_decided() {
        let mut decided = run(Method::HbtLlm, "T1", 5, "");
        decided.reasoner_calls = 3;
        decided.llm = Some(hbt_coordinator::llm::LlmStats {
            calls: 4,
            invalid_answers: 1,
            ..Default::default()
        });
        let (ok, why) = crate::paper::llm_success(
            true,
            Some(&hbt_coordinator::llm::LlmStats {
                fallbacks: 2,
                ..Default::default()
            }),
        );
        let mut rescued = run(Method::HbtLlm, "T2", 6, &why.unwrap());
        rescued.success = ok;
        rescued.reasoner_calls = 2;
        rescued.llm = Some(hbt_coordinator::llm::LlmStats {
            calls: 6,
            invalid_answers: 6,
            fallbacks: 2,
            ..Default::default()
        });
        let summary = summarize(&[decided, rescued]);
        assert_eq!(
            summary[0].sr_percent, 50.0,
            "the rescued run is no success of the model"
        );
        let iii = table_iii(&summary);
        assert!(
            iii.contains("hbt-llm S3: 5 questions, 3 decided by the model, 2 by the symbolic fallback (1 runs it rescued, not counted in SR); 10 requests, 7 invalid answers, 0 request errors"),
            "{iii}"
        );
    }
}
