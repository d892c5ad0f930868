//! The LLM reasoner's I/O, kept out of the sans-IO coordinator: an
//! OpenAI-compatible HTTP client (`http`) and the transcripts that record
//! every exchange and replay them (`transcript`). Both implement
//! `hbt_coordinator::llm::ChatBackend`, the interface the reasoner asks
//! through.

pub mod http;
pub mod transcript;

pub use http::{HttpBackend, LlmConfig};
pub use transcript::{Exchange, RecordingBackend, Replay, request_key};
