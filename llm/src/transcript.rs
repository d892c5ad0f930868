//! `--llm-record FILE` and `--llm-replay FILE`: every exchange with the model
//! as one JSON line (the request's messages, the reply or the error), so that
//! an LLM run can be repeated offline and in CI. A replayed request is found
//! by its messages (FNV-1a of their JSON), not by its position, so a run that
//! asks in a different order still finds its answers.

use hbt_coordinator::llm::{ChatBackend, ChatMessage, ChatReply, LlmError};
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, VecDeque};
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Exchange {
    pub key: String,
    pub messages: Vec<ChatMessage>,
    #[serde(default)]
    pub reply: Option<ChatReply>,
    #[serde(default)]
    pub error: Option<String>,
}

/// The key of a request: FNV-1a (64 bit) of its messages as JSON, in hex.
pub fn request_key(messages: &[ChatMessage]) -> String {
    let json = serde_json::to_string(messages).expect("messages serialize");
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in json.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// Passes requests to `inner` and appends each exchange to a file.
pub struct RecordingBackend<B: ChatBackend> {
    inner: B,
    file: std::fs::File,
    path: PathBuf,
}

impl<B: ChatBackend> RecordingBackend<B> {
    pub fn new(inner: B, path: &Path) -> Result<RecordingBackend<B>, LlmError> {
        let file = std::fs::File::create(path)
            .map_err(|e| LlmError::Transcript(format!("cannot create {}: {e}", path.display())))?;
        Ok(RecordingBackend {
            inner,
            file,
            path: path.to_path_buf(),
        })
    }
}

impl<B: ChatBackend> ChatBackend for RecordingBackend<B> {
    fn chat(
        &mut self,
        messages: &[ChatMessage],
        schema: Option<&serde_json::Value>,
    ) -> Result<ChatReply, LlmError> {
        let r = self.inner.chat(messages, schema);
        let ex = Exchange {
            key: request_key(messages),
            messages: messages.to_vec(),
            reply: r.as_ref().ok().cloned(),
            error: r.as_ref().err().map(|e| e.to_string()),
        };
        let line = serde_json::to_string(&ex).expect("an exchange serializes");
        writeln!(self.file, "{line}")
            .and_then(|_| self.file.sync_data())
            .map_err(|e| LlmError::Transcript(format!("cannot write {}: {e}", self.path.display())))?;
        r
    }
}

/// Answers from a recorded transcript; a request it has no answer for is an
/// error (never a guess).
pub struct Replay {
    file: String,
    answers: HashMap<String, VecDeque<Exchange>>,
}

impl Replay {
    pub fn open(path: &Path) -> Result<Replay, LlmError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| LlmError::Transcript(format!("cannot read {}: {e}", path.display())))?;
        let mut answers: HashMap<String, VecDeque<Exchange>> = HashMap::new();
        for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
            let ex: Exchange = serde_json::from_str(line).map_err(|e| {
                LlmError::Transcript(format!("{}:{}: not an exchange: {e}", path.display(), i + 1))
            })?;
            answers.entry(ex.key.clone()).or_default().push_back(ex);
        }
        Ok(Replay {
            file: path.display().to_string(),
            answers,
        })
    }
}

impl ChatBackend for Replay {
    fn chat(
        &mut self,
        messages: &[ChatMessage],
        _schema: Option<&serde_json::Value>,
    ) -> Result<ChatReply, LlmError> {
        let key = request_key(messages);
        let q = self.answers.get_mut(&key).ok_or_else(|| LlmError::NotRecorded {
            file: self.file.clone(),
        })?;
        // The last answer repeats once the queue is down to it.
        let ex = if q.len() > 1 {
            q.pop_front()
        } else {
            q.front().cloned()
        }
        .ok_or_else(|| LlmError::NotRecorded {
            file: self.file.clone(),
        })?;
        match (ex.reply, ex.error) {
            (Some(r), _) => Ok(r),
            (None, Some(e)) => Err(LlmError::Transcript(format!("recorded error: {e}"))),
            (None, None) => Err(LlmError::Transcript(format!(
                "{}: an exchange with neither reply nor error",
                self.file
            ))),
        }
    }
}
