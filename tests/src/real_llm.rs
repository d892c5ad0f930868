//! A real chat-completions server for tests: llama.cpp's `llama-server`
//! serving SmolLM2-135M-Instruct as model `smollm2`, both made by
//! `deploy/llm/real-model.sh build` in `$HBT_LLAMA_DIR` (default
//! `~/.cache/hbt/llama-cpp-python-<version>`, the script's). Started on a
//! free loopback port, ended when dropped.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The llama-cpp-python release the script builds (its `LLAMA_CPP_PYTHON`).
const LLAMA_CPP_PYTHON: &str = "0.3.38";
const MODEL_FILE: &str = "SmolLM2-135M-Instruct.Q4_1.gguf";
/// A cold start loads a 100 MB model and warms up; generous on two cores.
const READY_WITHIN: Duration = Duration::from_secs(120);

pub struct LlamaServer {
    /// The OpenAI-compatible base URL, `http://127.0.0.1:<port>/v1`.
    pub url: String,
    child: Child,
    log: PathBuf,
    _dir: tempfile::TempDir,
}

/// Where the script puts the server and the model.
pub fn llama_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("HBT_LLAMA_DIR") {
        return PathBuf::from(d);
    }
    let home = std::env::var_os("HOME").unwrap_or_else(|| "/root".into());
    PathBuf::from(home).join(format!(".cache/hbt/llama-cpp-python-{LLAMA_CPP_PYTHON}"))
}

impl LlamaServer {
    /// The server, up and answering; `None` (with SKIPPED printed) when the
    /// script has not been run here. Under `CI=true` a missing server fails.
    pub fn start() -> Option<LlamaServer> {
        let dir = llama_dir();
        let (server, model) = (dir.join("llama-server"), dir.join(MODEL_FILE));
        if !server.is_file() || !model.is_file() {
            let why = format!(
                "no llama-server and {MODEL_FILE} in {} (run deploy/llm/real-model.sh build)",
                dir.display()
            );
            assert!(
                std::env::var("CI").as_deref() != Ok("true"),
                "{why} under CI=true"
            );
            eprintln!("SKIPPED: {why}");
            return None;
        }
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("a free port")
            .port();
        let tmp = tempfile::tempdir().expect("temp dir");
        let log = tmp.path().join("llama-server.log");
        let child = Command::new(&server)
            .args(["-m"])
            .arg(&model)
            .args(["--alias", "smollm2", "--host", "127.0.0.1", "--port"])
            .arg(port.to_string())
            .args(["-c", "4096", "--threads", "2", "--parallel", "1", "--no-webui"])
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&log).expect("log file"))
            .stderr(std::fs::File::create(tmp.path().join("stderr.log")).expect("log file"))
            .spawn()
            .unwrap_or_else(|e| panic!("{}: {e}", server.display()));
        let mut s = LlamaServer {
            url: format!("http://127.0.0.1:{port}/v1"),
            child,
            log,
            _dir: tmp,
        };
        let start = Instant::now();
        loop {
            if health(port) {
                return Some(s);
            }
            if let Ok(Some(status)) = s.child.try_wait() {
                panic!("llama-server exited ({status}): {}", s.logs());
            }
            assert!(
                start.elapsed() < READY_WITHIN,
                "llama-server not ready within {READY_WITHIN:?}: {}",
                s.logs()
            );
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    /// What the server wrote, for a failure's message.
    pub fn logs(&self) -> String {
        let err = self.log.with_file_name("stderr.log");
        let read = |p: &PathBuf| std::fs::read_to_string(p).unwrap_or_default();
        let all = read(&self.log) + &read(&err);
        let tail: Vec<&str> = all.lines().rev().take(20).collect();
        tail.into_iter().rev().collect::<Vec<_>>().join("\n")
    }
}

/// `GET /health` answers 200 once the model is loaded.
fn health(port: u16) -> bool {
    let Ok(mut s) = TcpStream::connect(("127.0.0.1", port)) else {
        return false;
    };
    let _ = s.set_read_timeout(Some(Duration::from_secs(2)));
    if s.write_all(b"GET /health HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
        .is_err()
    {
        return false;
    }
    let mut head = [0u8; 12];
    s.read_exact(&mut head).is_ok() && head.starts_with(b"HTTP/1.1 200")
}

impl Drop for LlamaServer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
