//! What `hbt run` prints at the end: every robot's final tree and a summary.

use crate::mission::MissionResult;
use hbt_protocol::Domain;
use hbt_protocol::render::tree_text;
use std::fmt::Write;

pub fn final_report(r: &MissionResult, d: &Domain) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "\n== final trees ==");
    for t in &r.final_trees {
        let _ = writeln!(out, "{} (version {}, {} nodes):", t.robot, t.version, t.nodes);
        for line in tree_text(&t.tree, d).lines() {
            let _ = writeln!(out, "  {line}");
        }
    }
    let _ = writeln!(out, "\n== summary ==");
    let _ = writeln!(
        out,
        "{}: {}\n{} ticks, {} actions ({} failed), {} local extensions, {} delegations, {} reasoner calls ({})",
        if r.success { "SUCCESS" } else { "FAILURE" },
        r.reason,
        r.ticks,
        r.actions,
        r.actions_failed,
        r.local_extensions,
        r.delegations,
        r.reasoner_calls,
        r.reasoner
    );
    if let Some(l) = &r.llm {
        let _ = writeln!(
            out,
            "LLM: {} calls ({} answered from the cache), {} prompt + {} completion tokens, {:.0} ms, {} invalid answers, {} errors, {} fallbacks to the symbolic reasoner",
            l.calls,
            l.cache_hits,
            l.prompt_tokens,
            l.completion_tokens,
            l.latency_ms,
            l.invalid_answers,
            l.errors,
            l.fallbacks
        );
    }
    out
}
