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
    // Whether the server took `response_format` with a JSON schema; once it
    // refuses (HTTP 400 naming it), ask without and read the first JSON object.
    let mut schema_ok = true;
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
                    let s = schema.as_ref().filter(|_| schema_ok);
                    let r = chat_once(client, &config, key.as_deref(), &messages, s);
                    match &r {
                        Err(LlmError::Http {
                            status: 400, body, ..
                        }) if s.is_some() && body.contains("response_format") => {
                            schema_ok = false;
                            continue;
                        }
                        Err(LlmError::Unreachable { .. } | LlmError::Timeout { .. })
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
        return Err(LlmError::Http {
            url: url.to_string(),
            status,
            body: body.chars().take(300).collect(),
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
) -> Result<ChatReply, LlmError> {
    let url = format!("{}/chat/completions", config.base_url);
    let mut body = serde_json::json!({
        "model": config.model,
        "messages": messages,
        "temperature": 0,
    });
    if let Some(s) = schema {
        body["response_format"] = serde_json::json!({
            "type": "json_schema",
            "json_schema": { "name": "answer", "strict": true, "schema": s },
        });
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
    })
}
