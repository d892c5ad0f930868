//! The LLM reasoner: Alex asks any OpenAI-compatible model which robot and
//! action achieve a failed condition, checks every answer against the
//! domain before using it, and falls back to the symbolic reasoner.
//!
//! - `client`: the HTTP client (`/chat/completions`, `/models`).
//! - `transcript`: record and replay of every exchange (JSONL).
//! - `reasoner`: the prompt, validation, retries with the error, the cache,
//!   the fallback, the counters.
//!
//! Prompts are template files (`coordinator/prompts/*.md`, versioned by
//! name); a user's own template can replace the built-in one.

pub mod client;
pub mod reasoner;
pub mod transcript;

pub use client::{ChatBackend, ChatMessage, ChatReply, HttpBackend, LlmConfig, LlmError};
pub use reasoner::{Fallback, LlmReasoner};
pub use transcript::{Recording, Replay};

use serde::Serialize;

/// The built-in prompt for choosing a helper (`{{...}}` are filled in).
pub const ASSIGN_PROMPT_V1: &str = include_str!("../../prompts/assign.v1.md");

/// The built-in prompt for turning an instruction into goal conditions.
pub const GOAL_PROMPT_V1: &str = include_str!("../../prompts/goal.v1.md");

/// What the LLM reasoner did over a mission.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct LlmStats {
    /// Requests answered by the model (each retry after an invalid answer counts).
    pub calls: u64,
    /// Questions answered from the cache, without a call.
    pub cache_hits: u64,
    pub prompt_tokens: u64,
    pub completion_tokens: u64,
    pub latency_ms: f64,
    /// Answers that failed validation (unknown robot or action, wrong
    /// arguments, not an achiever, not JSON).
    pub invalid_answers: u64,
    /// Requests that failed (HTTP error, timeout, unreachable).
    pub errors: u64,
    /// Questions the symbolic reasoner answered instead.
    pub fallbacks: u64,
}
