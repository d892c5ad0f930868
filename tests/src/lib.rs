//! Helpers for hbt's end-to-end tests: load the shipped scenarios (or variants
//! of them written to a temporary directory beside the shipped robot files)
//! and run them through the same driver `hbt run` uses.

pub mod certs;
pub mod log;
pub mod netns;

use hbt_deploy::mission::{MissionOptions, MissionResult, run_in_process};
use hbt_protocol::Event;
use hbt_protocol::{Domain, Scenario};
pub mod mock_llm;
pub mod real_llm;

use std::path::{Path, PathBuf};
use std::sync::Arc;

/// `deploy/scenarios` in this checkout.
pub fn scenarios_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios")
}

/// The text of a shipped scenario.
pub fn shipped(name: &str) -> String {
    std::fs::read_to_string(scenarios_dir().join(format!("{name}.toml"))).expect("shipped scenario")
}

/// Writes `text` as a scenario file in a fresh temporary directory whose
/// `robots` link points at the shipped robot files, and loads it.
pub fn load_variant(text: &str) -> (tempfile::TempDir, Result<Scenario, hbt_protocol::load::LoadError>) {
    let (dir, file) = write_variant(text);
    let s = hbt_protocol::load::load_scenario(&file, hbt_deploy::builtin::options());
    (dir, s)
}

/// Writes `text` as `variant.toml` in a fresh temporary directory, with
/// `robot_dir` pointing at the shipped robot files; returns the directory
/// (removed on drop) and the file.
pub fn write_variant(text: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().expect("temp dir");
    let robots = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/robots");
    let file = dir.path().join("variant.toml");
    let text = format!(
        "robot_dir = {:?}\n{text}",
        robots.canonicalize().expect("robots dir").display().to_string()
    );
    std::fs::write(&file, text).expect("write scenario");
    (dir, file)
}

/// Runs `hbt <args>` (which must include `--json`), asserts it exits 0, and
/// returns the JSON summary on the last line of its stdout.
/// Runs `hbt <args>` to its end; it must exit 0 (else its stderr is shown).
pub fn hbt_ok<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> std::process::Output {
    let out = std::process::Command::new(hbt_binary())
        .args(args)
        .output()
        .expect("run hbt");
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// A JSON file read whole.
pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

pub fn run_json(args: &[&str]) -> serde_json::Value {
    let out = hbt_ok(args);
    let stdout = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(stdout.lines().last().expect("a last line")).expect("JSON on the last line")
}

/// Alex on `config`'s server, symbolic fallback, nothing recorded.
pub fn llm_options(config: hbt_llm::LlmConfig) -> hbt_deploy::mission::LlmOptions {
    hbt_deploy::mission::LlmOptions {
        config,
        record: None,
        replay: None,
        fallback: hbt_coordinator::llm::Fallback::Symbolic,
        prompt: None,
        instruction: None,
        shuffle: None,
    }
}

/// The café in process with Alex on an LLM, and its events.
pub fn cafe_with_llm(
    llm: hbt_deploy::mission::LlmOptions,
) -> (
    Result<MissionResult, hbt_deploy::mission::MissionError>,
    Vec<Event>,
) {
    let s = Arc::new(hbt_deploy::builtin::load("cafe").expect("the built-in café"));
    let mut events = Vec::new();
    let r = run_in_process(
        s,
        &MissionOptions {
            llm: Some(llm),
            ..Default::default()
        },
        &mut |e: &Event| events.push(e.clone()),
    );
    (r, events)
}

/// The shipped café's domain (names for the events of its runs).
pub fn cafe_domain() -> Arc<Domain> {
    hbt_deploy::builtin::load(scenarios_dir().join("cafe.toml").to_str().unwrap())
        .expect("the café loads")
        .domain
}

/// The café with every role joined and Alex's initial patches applied.
pub fn cafe_initialized() -> (Arc<Scenario>, hbt_deploy::mission::Team) {
    let scn =
        Arc::new(hbt_deploy::builtin::load(scenarios_dir().join("cafe.toml").to_str().unwrap()).unwrap());
    let mut team = hbt_deploy::mission::Team::assemble(&scn, 0).expect("plannable");
    for p in team.alex.initialize().expect("the café initializes") {
        assert!(team.agents[p.robot.index()].on_patch(&p).result.is_ok());
    }
    (scn, team)
}

/// What a run gave: the result, every event in order, and the domain to
/// print names with.
pub struct Run {
    pub result: MissionResult,
    pub events: Vec<Event>,
    pub domain: Arc<Domain>,
}

impl Run {
    /// The tick of the first start of an action of `robot` whose text
    /// (`robot.Action(args)`) contains `action` ("" for any).
    pub fn first_start(&self, robot: &str, action: &str) -> Option<u64> {
        self.events.iter().find_map(|e| match e {
            Event::ActionStarted { tick, action: a }
                if self.domain.robots[a.robot.index()].name == robot
                    && self.domain.fmt_action(a).contains(action) =>
            {
                Some(*tick)
            }
            _ => None,
        })
    }

    /// The actions that completed, as `robot.Action(args)`, in order.
    pub fn completed(&self) -> Vec<String> {
        self.events
            .iter()
            .filter_map(|e| match e {
                Event::ActionFinished { action, ok: true, .. } => Some(self.domain.fmt_action(action)),
                _ => None,
            })
            .collect()
    }

    /// The helpers of every delegation, by name, in order.
    pub fn helpers(&self) -> Vec<String> {
        self.events
            .iter()
            .filter_map(|e| match e {
                Event::Delegated { helper, .. } => Some(self.domain.robots[helper.index()].name.clone()),
                _ => None,
            })
            .collect()
    }
}

/// Runs a scenario in process.
pub fn run(s: Scenario, seed: u64) -> Run {
    let domain = s.domain.clone();
    let mut events = Vec::new();
    let result = run_in_process(
        Arc::new(s),
        &MissionOptions {
            seed,
            max_ticks: None,
            record: false,
            llm: None,
        },
        &mut |e| events.push(e.clone()),
    )
    .expect("plannable");
    Run {
        result,
        events,
        domain,
    }
}

/// Runs a shipped scenario.
pub fn run_shipped(name: &str, seed: u64) -> Run {
    run(
        hbt_deploy::builtin::load(scenarios_dir().join(format!("{name}.toml")).to_str().unwrap()).unwrap(),
        seed,
    )
}

/// The `hbt` binary of this build (`target/<profile>/hbt`, beside the test's
/// own `deps/` folder). `cargo nextest run --workspace` builds it.
pub fn hbt_binary() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable");
    let bin = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile>")
        .join("hbt");
    assert!(
        bin.exists(),
        "{} is not built: run `cargo build -p hbt` first",
        bin.display()
    );
    bin
}

/// A free TCP port on 127.0.0.1, so that tests can run in parallel.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// What one process of a mission did.
#[derive(Debug)]
pub struct Finished {
    pub label: String,
    pub code: Option<i32>,
    pub stdout: String,
    pub stderr: String,
}

impl Finished {
    /// What it logged (JSON records: the tests start every process with
    /// `HBT_LOG_FORMAT=json`), stdout's then stderr's.
    pub fn log(&self) -> Vec<log::Record> {
        let mut r = log::records(&self.stdout);
        r.extend(log::records(&self.stderr));
        r
    }

    /// The error it ended with.
    pub fn error(&self) -> String {
        use log::Records;
        self.log()
            .error()
            .unwrap_or_else(|| panic!("{} ended with no error record: {}", self.label, self.stderr))
    }
}

/// Processes started from the built binary, their output in files. Every
/// process is killed when this is dropped, whatever happened in the test.
pub struct Processes {
    dir: tempfile::TempDir,
    children: Vec<(String, std::process::Child)>,
}

impl Processes {
    pub fn new() -> Processes {
        Processes {
            dir: tempfile::tempdir().expect("temp dir"),
            children: Vec::new(),
        }
    }

    /// Starts `hbt <args>`; its output goes to files named after `label`.
    pub fn spawn(&mut self, label: &str, args: &[&str]) {
        self.spawn_cmd(label, std::process::Command::new(hbt_binary()).args(args));
    }

    /// Starts `hbt <args>` with extra environment variables (e.g. a password).
    pub fn spawn_env(&mut self, label: &str, args: &[&str], env: &[(&str, &str)]) {
        let mut cmd = std::process::Command::new(hbt_binary());
        cmd.args(args).envs(env.iter().copied());
        self.spawn_cmd(label, &mut cmd);
    }

    /// Starts `hbt <args>` inside a network namespace (`ip netns exec`,
    /// which execs hbt itself, so killing the child kills hbt).
    pub fn spawn_in(&mut self, ns: &str, label: &str, args: &[&str]) {
        let bin = hbt_binary();
        let mut cmd = std::process::Command::new("ip");
        cmd.args(["netns", "exec", ns]).arg(bin).args(args);
        self.spawn_cmd(label, &mut cmd);
    }

    /// Starts another program (a robot's executor) with extra environment
    /// variables; its output goes to files named after `label`.
    pub fn spawn_program(&mut self, label: &str, program: &Path, args: &[&str], env: &[(&str, &str)]) {
        let mut cmd = std::process::Command::new(program);
        cmd.args(args).envs(env.iter().copied());
        self.spawn_cmd(label, &mut cmd);
    }

    fn spawn_cmd(&mut self, label: &str, cmd: &mut std::process::Command) {
        let out = std::fs::File::create(self.dir.path().join(format!("{label}.out"))).unwrap();
        let err = std::fs::File::create(self.dir.path().join(format!("{label}.err"))).unwrap();
        let child = cmd
            .env("HBT_LOG_FORMAT", "json")
            .stdin(std::process::Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .expect("start hbt");
        self.children.push((label.to_string(), child));
    }

    /// Kills one process with SIGKILL (no chance to clean up) and reaps it.
    pub fn kill(&mut self, label: &str) {
        let (_, c) = self
            .children
            .iter_mut()
            .find(|(l, _)| l == label)
            .unwrap_or_else(|| panic!("no process labelled {label}"));
        c.kill().expect("SIGKILL");
        c.wait().expect("reap");
    }

    /// Whether a process has exited.
    pub fn exited(&mut self, label: &str) -> bool {
        self.children
            .iter_mut()
            .find(|(l, _)| l == label)
            .is_some_and(|(_, c)| c.try_wait().ok().flatten().is_some())
    }

    /// What a process has written to stdout so far.
    pub fn stdout(&self, label: &str) -> String {
        std::fs::read_to_string(self.dir.path().join(format!("{label}.out"))).unwrap_or_default()
    }

    /// What a process has logged on stdout so far (JSON records; a line
    /// still being written is left for the next look).
    pub fn records(&self, label: &str) -> Vec<log::Record> {
        let out = self.stdout(label);
        let whole = out.rfind('\n').map_or("", |i| &out[..i]);
        log::records(whole)
    }

    /// What a process has logged so far on stdout and stderr (warnings and
    /// errors go to stderr), complete lines only.
    pub fn all_records(&self, label: &str) -> Vec<log::Record> {
        let mut r = self.records(label);
        let err = std::fs::read_to_string(self.dir.path().join(format!("{label}.err"))).unwrap_or_default();
        let whole = err.rfind('\n').map_or("", |i| &err[..i]);
        r.extend(log::records(whole));
        r
    }

    /// Waits (polling, bounded) until a process has logged a record that
    /// `f` accepts.
    pub fn wait_for(
        &self,
        label: &str,
        timeout: std::time::Duration,
        f: impl Fn(&log::Record) -> bool,
    ) -> bool {
        wait_until(timeout, || self.records(label).iter().any(&f))
    }

    /// Waits (polling, bounded by `timeout`) until every process has exited;
    /// on timeout kills them all and panics naming the ones still running.
    pub fn wait(mut self, timeout: std::time::Duration) -> Vec<Finished> {
        let deadline = std::time::Instant::now() + timeout;
        let mut codes: Vec<Option<Option<i32>>> = vec![None; self.children.len()];
        while codes.iter().any(Option::is_none) {
            for (i, (_, c)) in self.children.iter_mut().enumerate() {
                if codes[i].is_none()
                    && let Some(st) = c.try_wait().expect("try_wait")
                {
                    codes[i] = Some(st.code());
                }
            }
            if std::time::Instant::now() > deadline {
                let running: Vec<&str> = self
                    .children
                    .iter()
                    .zip(&codes)
                    .filter(|(_, c)| c.is_none())
                    .map(|((l, _), _)| l.as_str())
                    .collect();
                panic!("still running after {timeout:?}: {running:?} (all killed)");
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        let read = |l: &str, ext: &str| {
            std::fs::read_to_string(self.dir.path().join(format!("{l}.{ext}"))).unwrap_or_default()
        };
        self.children
            .iter()
            .zip(codes)
            .map(|((label, _), code)| Finished {
                label: label.clone(),
                code: code.flatten(),
                stdout: read(label, "out"),
                stderr: read(label, "err"),
            })
            .collect()
    }
}

/// A Zenoh client session dialling `endpoint` (e.g. a mission's router),
/// tried again for up to 5 s while the router comes up.
pub async fn zenoh_client(endpoint: &str) -> zenoh::Session {
    let mut config = zenoh::Config::default();
    config.insert_json5("mode", "\"client\"").unwrap();
    config
        .insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))
        .unwrap();
    config
        .insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    for _ in 0..100 {
        if let Ok(s) = zenoh::open(config.clone()).await {
            return s;
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    panic!("no Zenoh router answers on {endpoint}");
}

/// Polls `f` every 20 ms until it holds or `timeout` has passed.
pub fn wait_until(timeout: std::time::Duration, mut f: impl FnMut() -> bool) -> bool {
    let deadline = std::time::Instant::now() + timeout;
    while std::time::Instant::now() < deadline {
        if f() {
            return true;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    f()
}

impl Default for Processes {
    fn default() -> Self {
        Processes::new()
    }
}

impl Drop for Processes {
    fn drop(&mut self) {
        for (_, c) in &mut self.children {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The café with a second wheeled-legged robot at the entrance: either
/// rover can bring the bottle to the counter.
pub const TWO_ROVERS: &str = r#"
name = "cafe_two_rovers"
description = "The cafe, with a second rover that can take over."
max_ticks = 200
objects = ["bottle - item", "human dock entrance counter - place", "counter_spot - place"]
init = [
  "on(bottle, human)", "at(rover, dock)", "at(rover2, entrance)",
  "handempty(rover)", "handempty(rover2)", "handempty(arm)",
  "reaches(arm, counter)", "reaches(arm, counter_spot)", "high(counter_spot)",
]
goal = ["on(bottle, counter_spot)"]

[[robot]]
name = "arm"
kind = "arm"

[[robot]]
name = "rover"
kind = "quadruped"

[[robot]]
name = "rover2"
kind = "quadruped"
"#;

/// A Python with the `eclipse-zenoh` package, for the executors' tests:
/// `$HBT_PYTHON`, or the repository's `.venv` (which `.ci/run` makes).
/// Without one the caller skips its test, except under `CI=true`, where a
/// check that cannot run is a failure.
pub fn python_with_zenoh() -> Option<PathBuf> {
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python");
    let candidates: Vec<PathBuf> = std::env::var_os("HBT_PYTHON")
        .map(PathBuf::from)
        .into_iter()
        .chain([venv])
        .collect();
    let found = candidates.into_iter().find(|p| {
        std::process::Command::new(p)
            .args(["-c", "import zenoh"])
            .output()
            .is_ok_and(|o| o.status.success())
    });
    if found.is_none() {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "no Python with eclipse-zenoh (HBT_PYTHON or .venv/bin/python) under CI=true (.ci/run makes the venv)"
        );
        eprintln!("SKIPPED: no Python with eclipse-zenoh (set HBT_PYTHON, or make .venv as .ci/run does)");
    }
    found
}

/// The shipped Python executors (`deploy/executors/python/`).
pub fn python_executor(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/executors/python")
        .join(name)
        .canonicalize()
        .expect("a shipped executor")
}

/// Asserts that two runs of one mission are the same run: both succeed,
/// with the same ticks, actions at the same ticks, extensions, delegations,
/// reasoner calls and final trees (lock-step over any network against in
/// process).
pub fn assert_same_run(
    what: &str,
    a: &hbt_deploy::mission::MissionResult,
    b: &hbt_deploy::mission::MissionResult,
) {
    assert!(a.success && b.success, "{what}: {} / {}", a.reason, b.reason);
    assert_eq!(
        (a.ticks, a.actions, &a.reason),
        (b.ticks, b.actions, &b.reason),
        "{what}"
    );
    assert_eq!(
        a.completed, b.completed,
        "{what}: the same actions at the same ticks"
    );
    assert_eq!(
        (a.local_extensions, a.delegations, a.reasoner_calls),
        (b.local_extensions, b.delegations, b.reasoner_calls),
        "{what}"
    );
    let trees = |r: &hbt_deploy::mission::MissionResult| {
        r.final_trees
            .iter()
            .map(|t| (t.robot.clone(), t.version, t.tree.clone()))
            .collect::<Vec<_>>()
    };
    assert_eq!(trees(a), trees(b), "{what}: the same final trees");
}
