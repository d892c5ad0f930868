//! The chat interface the LLM reasoner asks through: messages, replies,
//! errors and the `ChatBackend` trait. No I/O here: the HTTP client and the
//! transcripts (record, replay) are in the `hbt-llm` crate.

use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ChatMessage {
    pub role: String,
    pub content: String,
}

impl ChatMessage {
    pub fn system(s: &str) -> ChatMessage {
        ChatMessage {
            role: "system".into(),
            content: s.into(),
        }
    }
    pub fn user(s: &str) -> ChatMessage {
        ChatMessage {
            role: "user".into(),
            content: s.into(),
        }
    }
    pub fn assistant(s: &str) -> ChatMessage {
        ChatMessage {
            role: "assistant".into(),
            content: s.into(),
        }
    }
}

/// The model's answer and what it cost.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ChatReply {
    pub content: String,
    pub prompt_tokens: u64,
    pub completion_tokens: u64,
    pub latency_ms: f64,
    /// Why the model stopped (`stop`; `length`: cut at the token limit).
    #[serde(default)]
    pub finish_reason: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LlmError {
    #[error("cannot reach the LLM server at {url}: {reason}")]
    Unreachable { url: String, reason: String },
    #[error("the LLM server at {url} did not answer within {timeout_ms} ms")]
    Timeout { url: String, timeout_ms: u64 },
    #[error("the LLM server at {url} answered HTTP {status}: {body}")]
    Http { url: String, status: u16, body: String },
    #[error("the LLM server at {url} sent a reply that is not a chat completion: {reason}")]
    BadReply { url: String, reason: String },
    #[error("model `{model}` is not served at {url} (models there: {available})")]
    NoSuchModel {
        url: String,
        model: String,
        available: String,
    },
    #[error("the environment variable {0} (the API key) is not set")]
    MissingKey(String),
    #[error("no recorded answer for this request in {file} (the run differs from the recorded one)")]
    NotRecorded { file: String },
    #[error("{0}")]
    Transcript(String),
}

/// Anything that answers chat requests: the HTTP client, a transcript replay.
pub trait ChatBackend: Send {
    fn chat(
        &mut self,
        messages: &[ChatMessage],
        schema: Option<&serde_json::Value>,
    ) -> Result<ChatReply, LlmError>;
}

/// The first JSON object in `text` (models wrap answers in prose or fences).
pub fn first_json_object(text: &str) -> Option<serde_json::Value> {
    for (i, _) in text.match_indices('{') {
        let mut de = serde_json::Deserializer::from_str(&text[i..]).into_iter::<serde_json::Value>();
        if let Some(Ok(v)) = de.next()
            && v.is_object()
        {
            return Some(v);
        }
    }
    None
}
