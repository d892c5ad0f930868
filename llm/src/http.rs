//! An OpenAI-compatible chat-completions client (`POST {base}/chat/completions`,
//! `GET {base}/models`), as Ollama, vLLM, llama.cpp's server and OpenAI speak
//! it. reqwest's blocking client runs on a thread of its own, so the client
//! works from plain threads and from inside a tokio runtime alike.

use hbt_coordinator::llm::{ChatBackend, ChatMessage, ChatReply, LlmError};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Where the model is and how to talk to it. The API key comes from an
/// environment variable (`api_key_env`), never a flag or a file.
#[derive(Clone, Debug)]
pub struct LlmConfig {
    /// e.g. `http://127.0.0.1:11434/v1` (Ollama) or `https://api.openai.com/v1`.
    pub base_url: String,
    pub model: String,
    pub api_key_env: Option<String>,
    pub timeout: Duration,
    /// Further attempts after a transport error or an HTTP 5xx.
    pub retries: u32,
    /// First backoff; doubled each retry.
    pub backoff: Duration,
    /// The most tokens one answer may take (`max_tokens`): an answer is
    /// one small JSON object, and a model that loops inside it under a
    /// grammar is stopped here rather than by the timeout.
    pub max_tokens: u32,
}

/// How the request asks for JSON: with the schema (`json_schema`), as any
/// JSON object (`json_object`), or not at all. A server that refuses one is
/// asked with the next (llama-cpp-python's server answers HTTP 500 to
/// `json_schema`; others 400), and the reply's first JSON object is read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ResponseFormat {
    JsonSchema,
    JsonObject,
    Plain,
}

impl ResponseFormat {
    fn next(self) -> ResponseFormat {
        match self {
            ResponseFormat::JsonSchema => ResponseFormat::JsonObject,
            _ => ResponseFormat::Plain,
        }
    }
}

/// Whether an error answer refuses the request's `response_format`.
fn refuses_format(status: u16, body: &str) -> bool {
    (400..600).contains(&status)
        && ["response_format", "json_schema", "json_object"]
            .iter()
            .any(|w| body.contains(w))
}

impl LlmConfig {
    pub fn new(base_url: &str, model: &str) -> LlmConfig {
        LlmConfig {
            base_url: base_url.trim_end_matches('/').to_string(),
            model: model.to_string(),
            api_key_env: None,
            timeout: Duration::from_secs(60),
            retries: 2,
            backoff: Duration::from_millis(200),
            max_tokens: 256,
        }
    }
}

enum Job {
    Chat(
        Vec<ChatMessage>,
        Option<serde_json::Value>,
        mpsc::Sender<Result<ChatReply, LlmError>>,
    ),
    Models(mpsc::Sender<Result<Vec<String>, LlmError>>),
}

/// The HTTP client; dropping it ends its thread.
pub struct HttpBackend {
    jobs: Option<mpsc::Sender<Job>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl HttpBackend {
    pub fn new(config: LlmConfig) -> Result<HttpBackend, LlmError> {
        let key = match &config.api_key_env {
            Some(var) => Some(std::env::var(var).map_err(|_| LlmError::MissingKey(var.clone()))?),
            None => None,
        };
        let (tx, rx) = mpsc::channel::<Job>();
        let thread = std::thread::Builder::new()
            .name("hbt-llm-http".into())
            .spawn(move || worker(config, key, rx))
            .map_err(|e| LlmError::Unreachable {
                url: String::new(),
                reason: format!("cannot start the client thread: {e}"),
            })?;
        Ok(HttpBackend {
            jobs: Some(tx),
            thread: Some(thread),
        })
    }

    fn ask<T>(&self, job: impl FnOnce(mpsc::Sender<Result<T, LlmError>>) -> Job) -> Result<T, LlmError> {
        let (tx, rx) = mpsc::channel();
        let gone = || LlmError::Unreachable {
            url: String::new(),
            reason: "the client thread has ended".into(),
        };
        self.jobs
            .as_ref()
            .ok_or_else(gone)?
            .send(job(tx))
            .map_err(|_| gone())?;
        rx.recv().map_err(|_| gone())?
    }

    /// The start-up check: the server answers `GET /models` and serves `model`.
    pub fn check(&self, model: &str, url: &str) -> Result<(), LlmError> {
        let models = self.ask(Job::Models)?;
        if models.iter().any(|m| m == model) {
            Ok(())
        } else {
            Err(LlmError::NoSuchModel {
                url: url.to_string(),
                model: model.to_string(),
                available: if models.is_empty() {
                    "none".into()
                } else {
                    models.join(", ")
                },
            })
        }
    }
}

impl ChatBackend for HttpBackend {
    fn chat(
        &mut self,
        messages: &[ChatMessage],
        schema: Option<&serde_json::Value>,
    ) -> Result<ChatReply, LlmError> {
        let (m, s) = (messages.to_vec(), schema.cloned());
        self.ask(|tx| Job::Chat(m, s, tx))
    }
}

impl Drop for HttpBackend {
    fn drop(&mut self) {
        self.jobs.take();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn worker(config: LlmConfig, key: Option<String>, jobs: mpsc::Receiver<Job>) {
    let client = reqwest::blocking::Client::builder()
        .timeout(config.timeout)
        .build();
    // What the server takes of `response_format`: stepped down at each
    // refusal, for the rest of the run.
    let mut format = ResponseFormat::JsonSchema;
    for job in jobs {
        let client = match &client {
            Ok(c) => c,
            Err(e) => {
                let err = LlmError::Unreachable {
                    url: config.base_url.clone(),
                    reason: e.to_string(),
                };
                match job {
                    Job::Chat(_, _, tx) => drop(tx.send(Err(err))),
                    Job::Models(tx) => drop(tx.send(Err(err))),
                }
                continue;
            }
        };
        match job {
            Job::Models(tx) => {
                let _ = tx.send(models(client, &config, key.as_deref()));
            }
            Job::Chat(messages, schema, tx) => {
                let mut attempt = 0;
                let result = loop {
                    let asked = if schema.is_some() {
                        format
                    } else {
                        ResponseFormat::Plain
                    };
                    let r = chat_once(client, &config, key.as_deref(), &messages, schema.as_ref(), asked);
                    match &r {
                        Err(LlmError::Http { status, body, .. })
                            if asked != ResponseFormat::Plain && refuses_format(*status, body) =>
                        {
                            format = asked.next();
                            tracing::warn!(
                                target: "hbt::note",
                                kind = "llm_format_refused",
                                status = *status,
                                now = ?format,
                                "the LLM server refused response_format {asked:?} (HTTP {status}); asking with {format:?} from now on"
                            );
                            continue;
                        }
                        // A timeout is not retried: a model that used the
                        // whole of it once (a grammar it loops in, a long
                        // prompt on a slow machine) will again, and the
                        // question goes to the fallback instead.
                        Err(LlmError::Unreachable { .. })
                        | Err(LlmError::Http {
                            status: 500..=599, ..
                        }) if attempt < config.retries => {
                            std::thread::sleep(config.backoff * 2u32.pow(attempt));
                            attempt += 1;
                        }
                        _ => break r,
                    }
                };
                let _ = tx.send(result);
            }
        }
    }
}

fn transport_error(config: &LlmConfig, e: reqwest::Error) -> LlmError {
    if e.is_timeout() {
        LlmError::Timeout {
            url: config.base_url.clone(),
            timeout_ms: config.timeout.as_millis() as u64,
        }
    } else {
        LlmError::Unreachable {
            url: config.base_url.clone(),
            reason: e.to_string(),
        }
    }
}

fn models(
    client: &reqwest::blocking::Client,
    config: &LlmConfig,
    key: Option<&str>,
) -> Result<Vec<String>, LlmError> {
    let url = format!("{}/models", config.base_url);
    let mut req = client.get(&url);
    if let Some(k) = key {
        req = req.bearer_auth(k);
    }
    let body = send(config, &url, req)?;
    let v: serde_json::Value = serde_json::from_str(&body).map_err(|e| LlmError::BadReply {
        url: url.clone(),
        reason: e.to_string(),
    })?;
    Ok(v["data"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|m| m["id"].as_str().map(String::from))
                .collect()
        })
        .unwrap_or_default())
}

/// Sends `req` to `url`: the body of a 200 answer, else the status and
/// the start of the body as the error.
fn send(config: &LlmConfig, url: &str, req: reqwest::blocking::RequestBuilder) -> Result<String, LlmError> {
    let resp = req.send().map_err(|e| transport_error(config, e))?;
    let status = resp.status().as_u16();
    let body = resp.text().map_err(|e| transport_error(config, e))?;
    if status != 200 {
        let mut body: String = body.chars().take(300).collect();
        if status == 404 && !config.base_url.ends_with("/v1") {
            body.push_str(" (no such path: OpenAI-compatible servers serve under /v1, e.g. http://127.0.0.1:8080/v1; is that the base URL given?)");
        }
        return Err(LlmError::Http {
            url: url.to_string(),
            status,
            body,
        });
    }
    Ok(body)
}

fn chat_once(
    client: &reqwest::blocking::Client,
    config: &LlmConfig,
    key: Option<&str>,
    messages: &[ChatMessage],
    schema: Option<&serde_json::Value>,
    format: ResponseFormat,
) -> Result<ChatReply, LlmError> {
    let url = format!("{}/chat/completions", config.base_url);
    let mut body = serde_json::json!({
        "model": config.model,
        "messages": messages,
        "temperature": 0,
        "max_tokens": config.max_tokens,
    });
    match (format, schema) {
        (ResponseFormat::JsonSchema, Some(s)) => {
            body["response_format"] = serde_json::json!({
                "type": "json_schema",
                "json_schema": { "name": "answer", "strict": true, "schema": s },
            });
        }
        (ResponseFormat::JsonObject, Some(_)) => {
            body["response_format"] = serde_json::json!({"type": "json_object"});
        }
        _ => {}
    }
    let mut req = client.post(&url).json(&body);
    if let Some(k) = key {
        req = req.bearer_auth(k);
    }
    let t0 = Instant::now();
    let text = send(config, &url, req)?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| LlmError::BadReply {
        url: url.clone(),
        reason: format!("{e} in {}", text.chars().take(200).collect::<String>()),
    })?;
    let content = v["choices"][0]["message"]["content"]
        .as_str()
        .ok_or_else(|| LlmError::BadReply {
            url: url.clone(),
            reason: "no choices[0].message.content".into(),
        })?
        .to_string();
    Ok(ChatReply {
        content,
        prompt_tokens: v["usage"]["prompt_tokens"].as_u64().unwrap_or(0),
        completion_tokens: v["usage"]["completion_tokens"].as_u64().unwrap_or(0),
        latency_ms: t0.elapsed().as_secs_f64() * 1e3,
        finish_reason: v["choices"][0]["finish_reason"].as_str().map(String::from),
    })
}
