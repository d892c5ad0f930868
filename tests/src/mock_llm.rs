//! A chat-completions server for tests, on 127.0.0.1: `GET /v1/models` lists
//! its models, `POST /v1/chat/completions` answers from a script (content,
//! HTTP status, delay) in the OpenAI wire format, with `usage`. It keeps
//! every request body for assertions and stops when dropped.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// One scripted answer to a chat request.
#[derive(Clone, Debug)]
pub enum Reply {
    /// HTTP 200 with this message content.
    Content(String),
    /// This status and body.
    Status(u16, String),
    /// Wait, then answer.
    Slow(Duration, String),
    /// The content paired with the first substring the last message holds
    /// (the last pair when none does).
    ByPrompt(Vec<(String, String)>),
    /// HTTP 200 with this content, cut at the token limit
    /// (`finish_reason: "length"`).
    Truncated(String),
}

pub struct MockLlm {
    pub url: String,
    pub requests: Arc<Mutex<Vec<serde_json::Value>>>,
    stop: Arc<AtomicBool>,
    addr: std::net::SocketAddr,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl MockLlm {
    /// Serves `models`; chat requests take the script in order, and the last
    /// entry repeats once the script is used up.
    pub fn start(models: &[&str], script: Vec<Reply>) -> MockLlm {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap();
        let requests = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let models: Vec<String> = models.iter().map(|m| m.to_string()).collect();
        let (req2, stop2) = (requests.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            let script = Mutex::new((script, 0usize));
            for conn in listener.incoming() {
                if stop2.load(Ordering::SeqCst) {
                    break;
                }
                let Ok(conn) = conn else { continue };
                let _ = serve(conn, &models, &script, &req2);
            }
        });
        MockLlm {
            url: format!("http://{addr}/v1"),
            requests,
            stop,
            addr,
            thread: Some(thread),
        }
    }

    pub fn chat_requests(&self) -> Vec<serde_json::Value> {
        self.requests.lock().unwrap().clone()
    }
}

impl Drop for MockLlm {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        let _ = TcpStream::connect(self.addr);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn serve(
    conn: TcpStream,
    models: &[String],
    script: &Mutex<(Vec<Reply>, usize)>,
    requests: &Mutex<Vec<serde_json::Value>>,
) -> std::io::Result<()> {
    conn.set_read_timeout(Some(Duration::from_secs(5)))?;
    let mut reader = BufReader::new(conn.try_clone()?);
    let mut line = String::new();
    reader.read_line(&mut line)?;
    let path = line.split_whitespace().nth(1).unwrap_or("").to_string();
    let mut len = 0usize;
    loop {
        let mut h = String::new();
        if reader.read_line(&mut h)? == 0 || h == "\r\n" {
            break;
        }
        if let Some((k, v)) = h.split_once(':')
            && k.eq_ignore_ascii_case("content-length")
        {
            len = v.trim().parse().unwrap_or(0);
        }
    }
    let mut body = vec![0; len];
    reader.read_exact(&mut body)?;
    let (status, text) = if path.ends_with("/models") {
        let data: Vec<serde_json::Value> = models
            .iter()
            .map(|m| serde_json::json!({"id": m, "object": "model"}))
            .collect();
        (
            200,
            serde_json::json!({"object": "list", "data": data}).to_string(),
        )
    } else if path.ends_with("/chat/completions") {
        requests
            .lock()
            .unwrap()
            .push(serde_json::from_slice(&body).unwrap_or(serde_json::Value::Null));
        let req: serde_json::Value = serde_json::from_slice(&body).unwrap_or(serde_json::Value::Null);
        let last = req["messages"]
            .as_array()
            .and_then(|m| m.last())
            .and_then(|m| m["content"].as_str())
            .unwrap_or("")
            .to_string();
        let reply = {
            let mut s = script.lock().unwrap();
            let i = s.1.min(s.0.len().saturating_sub(1));
            s.1 += 1;
            s.0.get(i)
                .cloned()
                .unwrap_or(Reply::Status(500, "empty script".into()))
        };
        let finish = if matches!(reply, Reply::Truncated(_)) {
            "length"
        } else {
            "stop"
        };
        let content = match reply {
            Reply::Status(code, body) => return respond(conn, code, &body),
            Reply::Truncated(c) => c,
            Reply::Slow(d, c) => {
                std::thread::sleep(d);
                c
            }
            Reply::Content(c) => c,
            Reply::ByPrompt(pairs) => pairs
                .iter()
                .find(|(k, _)| last.contains(k.as_str()))
                .or(pairs.last())
                .map(|(_, c)| c.clone())
                .unwrap_or_default(),
        };
        let resp = serde_json::json!({
            "id": "chatcmpl-test",
            "object": "chat.completion",
            "model": "mock",
            "choices": [{"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": finish}],
            "usage": {"prompt_tokens": 100, "completion_tokens": 20, "total_tokens": 120}
        });
        (200, resp.to_string())
    } else {
        (404, "{\"error\": \"no such path\"}".to_string())
    };
    respond(conn, status, &text)
}

fn respond(mut conn: TcpStream, status: u16, body: &str) -> std::io::Result<()> {
    let reason = if status == 200 { "OK" } else { "Error" };
    write!(
        conn,
        "HTTP/1.1 {status} {reason}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )?;
    conn.flush()
}
