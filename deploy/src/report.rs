//! What `hbt run` prints at the end: every robot's final tree and a summary.

use crate::mission::MissionResult;
use hbt_protocol::Domain;
use hbt_protocol::render::tree_text;
use std::fmt::Write;

/// `1 delegation`, `2 delegations`.
pub fn count(n: u64, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

pub fn final_report(r: &MissionResult, d: &Domain) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "\n== final trees ==");
    for t in &r.final_trees {
        let _ = writeln!(
            out,
            "{} (version {}, {}):",
            t.robot,
            t.version,
            count(t.nodes as u64, "node", "nodes")
        );
        for line in tree_text(&t.tree, d).lines() {
            let _ = writeln!(out, "  {line}");
        }
    }
    let _ = writeln!(out, "\n== summary ==");
    let _ = writeln!(
        out,
        "{}: {}\n{}, {} ({} failed), {}, {}, {} ({})",
        if r.success { "SUCCESS" } else { "FAILURE" },
        r.reason,
        count(r.ticks, "tick", "ticks"),
        count(r.actions, "action", "actions"),
        r.actions_failed,
        count(r.local_extensions, "local extension", "local extensions"),
        count(r.delegations, "delegation", "delegations"),
        count(r.reasoner_calls, "reasoner call", "reasoner calls"),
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
