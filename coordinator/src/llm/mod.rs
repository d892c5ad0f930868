//! The LLM reasoner: Alex asks any OpenAI-compatible model which robot and
//! action achieve a failed condition, checks every answer against the
//! domain before using it, and falls back to the symbolic reasoner.
//!
//! - `chat`: what the reasoner asks through (`ChatBackend`); the HTTP
//!   client and the transcripts (record, replay) implement it in the
//!   `hbt-llm` crate, so this crate does no I/O.
//! - `reasoner`: the prompt, validation, retries with the error, the cache,
//!   the fallback, the counters.
//!
//! Prompts are template files (`coordinator/prompts/*.md`, versioned by
//! name); a user's own template can replace the built-in one.

pub mod chat;
pub mod reasoner;

pub use chat::{ChatBackend, ChatMessage, ChatReply, LlmError, first_json_object};
pub use reasoner::{Fallback, LlmReasoner};

/// The built-in prompt for choosing a helper (`{{...}}` are filled in).
pub const ASSIGN_PROMPT_V1: &str = include_str!("../../prompts/assign.v1.md");

/// The built-in prompt for turning an instruction into goal conditions.
pub const GOAL_PROMPT_V1: &str = include_str!("../../prompts/goal.v1.md");

/// The built-in prompt for LLM-MCTS's prior over a decision step's moves.
pub const MCTS_PRIOR_PROMPT_V1: &str = include_str!("../../prompts/mcts_prior.v1.md");

/// What the LLM reasoner did over a mission (in protocol: Alex's summary
/// carries it to the launcher of a distributed run).
pub use hbt_protocol::message::LlmStats;

/// What is true in `state`, for a prompt: every atom that is not a fixed
/// fact, comma-separated.
pub fn facts(domain: &hbt_protocol::Domain, state: &hbt_protocol::AtomSet) -> String {
    state
        .iter()
        .filter(|a| !domain.is_static(a.pred))
        .map(|a| domain.fmt_atom(&a))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Invalid answers sent back to the model, with the error, before giving up.
pub const MAX_INVALID: u32 = 2;

/// Asks once, reads the first JSON object of the reply and checks it with
/// `check`; an invalid answer goes back with the error, [`MAX_INVALID`]
/// times at most. Counts every call, its tokens and latency, and every
/// invalid answer and failed request in `stats`.
pub fn converse<T>(
    backend: &mut dyn ChatBackend,
    stats: &mut LlmStats,
    prompt: &str,
    schema: &serde_json::Value,
    check: impl Fn(&serde_json::Value) -> Result<T, String>,
) -> Result<T, String> {
    let mut messages = vec![ChatMessage::user(prompt)];
    let mut last = String::new();
    for _ in 0..=MAX_INVALID {
        let reply = match backend.chat(&messages, Some(schema)) {
            Ok(r) => r,
            Err(e) => {
                stats.errors += 1;
                return Err(e.to_string());
            }
        };
        stats.calls += 1;
        stats.prompt_tokens += reply.prompt_tokens;
        stats.completion_tokens += reply.completion_tokens;
        stats.latency_ms += reply.latency_ms;
        let verdict = match chat::first_json_object(&reply.content) {
            _ if reply.finish_reason.as_deref() == Some("length") => Err(
                "the answer was cut at the token limit (finish_reason \"length\"): give the JSON object alone, with a short reason"
                    .to_string(),
            ),
            None => Err("the answer holds no JSON object".to_string()),
            Some(v) => check(&v),
        };
        match verdict {
            Ok(a) => return Ok(a),
            Err(e) => {
                stats.invalid_answers += 1;
                messages.push(ChatMessage::assistant(&reply.content));
                messages.push(ChatMessage::user(&format!(
                    "That answer is invalid: {e}. Answer again with one JSON object."
                )));
                last = e;
            }
        }
    }
    Err(format!("{} invalid answers, the last: {last}", MAX_INVALID + 1))
}
