//! `hbt run` (distributed, the default): the sim, Alex and one agent per
//! robot as child processes of this one, connected through a Zenoh router
//! embedded here on a free loopback port (multicast scouting off, endpoints
//! dialled explicitly). Their output is shown as one stream prefixed by role;
//! they are ended when the mission ends, on Ctrl-C, and when this process dies
//! (each child watches its stdin, a pipe from here: EOF means we are gone).

use super::bus::{Bus, NetOptions};
use super::secure::{ALEX_USER, SIM_USER};
use super::secure_run::SecureRun;
use crate::mission::MissionResult;
use anyhow::{Context, anyhow, bail};
use hbt_protocol::Scenario;
use hbt_protocol::message::{AlexSummary, FinalTree, Message, MissionEnd};
use std::process::Stdio;
use std::sync::Arc;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::process::{Child, Command};

/// How to launch the processes of one mission.
#[derive(Clone, Debug)]
pub struct LaunchOptions {
    /// How the children find the scenario: the argument `hbt run` was given.
    pub scenario_arg: String,
    pub seed: u64,
    pub max_ticks: Option<u32>,
    /// Show the children's progress lines.
    pub verbose: bool,
    pub timeout: Duration,
    /// The hbt executable to start the roles with; this one by default.
    pub exe: Option<std::path::PathBuf>,
    /// Free-running with this tick period instead of lock-step.
    pub realtime: Option<Duration>,
    /// Extra arguments for the coordinator (the LLM flags).
    pub coordinator_args: Vec<String>,
    /// Extra arguments for the sim (or `hbt mission`), e.g. `--state-dir DIR`.
    pub sim_args: Vec<String>,
    /// Every role's goal instead of the scenario's (`--goal`): the goal
    /// the model named from `hbt run --instruction`.
    pub goal: Option<Vec<String>>,
    /// Keep a record of every message and tree version (`MissionResult::record`).
    pub record: bool,
    /// Feed the web view as messages arrive (trees, ticks, and the failure
    /// nodes, extensions and calls for help the reports carry).
    pub view: Option<std::sync::Arc<std::sync::Mutex<crate::ui::View>>>,
    /// Lock-step: each tick lasts at least this long.
    pub pace: Duration,
    /// Robots whose own executors run their actions, and the commands that
    /// start those executors (`hbt run --executor ROBOTS=CMD`).
    pub executors: Vec<ExecutorLaunch>,
    /// No simulated world: `hbt mission` keeps the clock and the team's
    /// view (every robot must be on an executor).
    pub no_sim: bool,
    /// With executors: how long one may say nothing about a running action.
    pub exec_timeout: Duration,
    /// TLS, a password per role and the team's access rules (`hbt run
    /// --secure`; see `secure_run.rs`).
    pub secure: Option<SecureLaunch>,
    /// A Zenoh router that is already up (`tcp/HOST:PORT`): every role, and
    /// the launcher, join it instead of a router of the launcher's own
    /// (`hbt bench soak` runs many missions against one router).
    pub router: Option<String>,
    /// With `router`: the other routers of a mesh that is already up. The
    /// sim and Alex join `router`; the robots are spread over these, each
    /// with the rest (and `router`) as fallbacks, as with [`Mesh`].
    pub mesh_routers: Vec<String>,
    /// A mesh of routers instead of one (`hbt run --mesh N`): see [`Mesh`].
    pub mesh: Option<Mesh>,
    /// With `router`: a secure router (or mesh) shared by missions, and
    /// this mission's id and users on it (`hbt bench soak --secure`; see
    /// [`super::secure_run::SharedSecure`]). Every role, and the launcher,
    /// joins as `<mission>.<role>`.
    pub credentials: Option<super::secure_run::MissionCredentials>,
}

/// A mesh of Zenoh routers on loopback for one mission: the launcher's own
/// router and `routers - 1` more (`hbt router` children), each dialling the
/// ones before it (`line`: only the one before it). The sim and Alex join
/// the first router; the robots the others in turn, each with every other
/// router after its own as a fallback (`--connect` in that order), so a
/// robot whose router goes dials the next.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Mesh {
    pub routers: usize,
    pub line: bool,
    /// A fault: the second router (the first robots' own) is killed
    /// (SIGKILL) this long after the roles start; its robots dial the next
    /// router of their list (`hbt run --mesh N --kill-router-after-ms T`).
    pub kill_after: Option<Duration>,
}

impl Mesh {
    /// The routers that router `i` dials.
    pub fn dials(&self, i: usize) -> std::ops::Range<usize> {
        if self.line { i.saturating_sub(1)..i } else { 0..i }
    }

    /// Robot `k`'s routers, its own first: the robots' routers in turn (all
    /// but the first when there are two or more), then the others.
    pub fn robot_routers(&self, k: usize) -> Vec<usize> {
        let n = self.routers.max(1);
        let spread = if n > 1 { 1 } else { 0 };
        let own = spread + k % (n - spread);
        let mut order = vec![own];
        order.extend((0..n).map(|j| (own + j) % n).filter(|&j| j != own));
        order
    }
}

/// `hbt run --secure`: where the certificates are, or none (made for the run).
#[derive(Clone, Debug, Default)]
pub struct SecureLaunch {
    pub certs: Option<std::path::PathBuf>,
    /// On a mesh with `certs`: the common name of the routers' certificate,
    /// by which a router knows the ones that dial it (default `localhost`,
    /// as the certificates made for a run name).
    pub mesh_cert_name: Option<String>,
}

/// One executor process: the robots it runs and the shell command that
/// starts it. It finds the mission in its environment: `HBT_CONNECT` (the
/// Zenoh endpoint), `HBT_MISSION`, `HBT_ROBOTS` (comma-separated), `HBT_SEED`
/// and `HBT_LOG_FORMAT`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ExecutorLaunch {
    pub robots: Vec<String>,
    pub command: String,
}

impl std::str::FromStr for ExecutorLaunch {
    type Err = String;

    /// `rover=python3 cafe.py` or `arm,rover=python3 cafe.py`.
    fn from_str(s: &str) -> Result<ExecutorLaunch, String> {
        let (robots, command) = s
            .split_once('=')
            .ok_or_else(|| format!("`{s}`: expected ROBOTS=COMMAND, e.g. rover='python3 rover.py'"))?;
        let robots: Vec<String> = robots.split(',').map(|r| r.trim().to_string()).collect();
        if robots.iter().any(String::is_empty) || command.trim().is_empty() {
            return Err(format!(
                "`{s}`: expected ROBOTS=COMMAND, e.g. rover='python3 rover.py'"
            ));
        }
        Ok(ExecutorLaunch {
            robots,
            command: command.to_string(),
        })
    }
}

impl LaunchOptions {
    /// The options for `scenario_arg` with every default: lock-step, no
    /// executors, nothing recorded.
    pub fn new(scenario_arg: &str, timeout: Duration) -> LaunchOptions {
        LaunchOptions {
            scenario_arg: scenario_arg.to_string(),
            seed: 0,
            max_ticks: None,
            verbose: false,
            timeout,
            exe: None,
            realtime: None,
            coordinator_args: Vec::new(),
            sim_args: Vec::new(),
            goal: None,
            record: false,
            view: None,
            pace: Duration::ZERO,
            executors: Vec::new(),
            no_sim: false,
            exec_timeout: hbt_agent::EXEC_TIMEOUT,
            secure: None,
            router: None,
            mesh_routers: Vec::new(),
            mesh: None,
            credentials: None,
        }
    }

    /// Checks the executors against the team: every robot named exists and
    /// has one executor, and with `no_sim` every robot has one.
    pub fn check_executors(&self, d: &hbt_protocol::Domain) -> anyhow::Result<()> {
        let mut on: Vec<&str> = Vec::new();
        for x in &self.executors {
            for r in &x.robots {
                if d.robot(r).is_none() {
                    let names: Vec<&str> = d.robots.iter().map(|r| r.name.as_str()).collect();
                    bail!(
                        "--executor {r}=...: no robot `{r}` in the scenario (robots: {})",
                        names.join(", ")
                    );
                }
                if on.contains(&r.as_str()) {
                    bail!("--executor: robot `{r}` is given two executors");
                }
                on.push(r);
            }
        }
        if self.no_sim
            && let Some(r) = d.robots.iter().find(|r| !on.contains(&r.name.as_str()))
        {
            bail!(
                "--no-sim: robot `{}` has no executor, and with no sim nothing would run its actions (give --executor {}=COMMAND)",
                r.name,
                r.name
            );
        }
        Ok(())
    }

    fn on_executor(&self, robot: &str) -> bool {
        self.executors.iter().any(|x| x.robots.iter().any(|r| r == robot))
    }
}

struct Proc {
    label: String,
    child: Child,
    /// The highest peak resident memory read while it ran.
    peak_rss_mb: Option<f64>,
    /// Its file-backed resident pages at the last sample.
    file_rss_mb: Option<f64>,
}

impl Proc {
    fn sample_rss(&mut self) {
        if let Some(pid) = self.child.id()
            && let Some(mb) = crate::timing::peak_rss_mb_of(pid)
        {
            self.peak_rss_mb = Some(self.peak_rss_mb.map_or(mb, |p| p.max(mb)));
            self.file_rss_mb = crate::timing::file_rss_mb_of(pid).or(self.file_rss_mb);
        }
    }
}

/// A free TCP port on 127.0.0.1 (the OS picks it; we release it for the router).
pub fn free_port() -> anyhow::Result<u16> {
    let l = std::net::TcpListener::bind("127.0.0.1:0").context("no free loopback port")?;
    Ok(l.local_addr()?.port())
}

fn spawn(
    exe: &std::path::Path,
    label: &str,
    args: &[String],
    env: &[(&str, &str)],
    out: Option<&Stream>,
) -> anyhow::Result<Proc> {
    let mut cmd = Command::new(exe);
    cmd.args(args);
    for (k, v) in env {
        cmd.env(k, v);
    }
    spawn_command(cmd, label, out, false)
        .with_context(|| format!("cannot start {} {}", exe.display(), args.join(" ")))
}

/// Starts an executor: its command through `sh -c` (exec'd, so that ending
/// it ends the program), with the mission in its environment.
fn spawn_executor(x: &ExecutorLaunch, env: &[(&str, String)], out: Option<&Stream>) -> anyhow::Result<Proc> {
    let mut cmd = Command::new("sh");
    cmd.arg("-c").arg(format!("exec {}", x.command));
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.env("HBT_ROBOTS", x.robots.join(","));
    cmd.env("HBT_STDIN_LIFELINE", "1");
    let label = format!("exec:{}", x.robots.join(","));
    spawn_command(cmd, &label, out, true)
        .with_context(|| format!("cannot start the executor `{}`", x.command))
}

/// A line of an executor's output as the launcher shows it in JSON mode:
/// JSON records pass through; any other line (the executor's own print)
/// becomes a record of kind `output`, so the stream stays one JSON object
/// per line. hbt's own roles write JSON records only, and are not read.
fn as_json_line(label: &str, line: &str, level: &str, foreign: bool) -> String {
    if !foreign || serde_json::from_str::<serde_json::Value>(line).is_ok_and(|v| v.is_object()) {
        return line.to_string();
    }
    serde_json::json!({
        "level": level,
        "target": "hbt::output",
        "role": label,
        "kind": "output",
        "message": line,
    })
    .to_string()
}

/// Where the children's standard output goes: the launcher's stream, in
/// tick order (see [`super::stream`]).
type Stream = tokio::sync::mpsc::UnboundedSender<String>;

/// Starts a child with its output shown as one stream (`out`; `None`: not
/// shown); `foreign`: not one of hbt's roles (an executor), whose lines may
/// be no JSON records.
fn spawn_command(
    mut cmd: Command,
    label: &str,
    out_to: Option<&Stream>,
    foreign: bool,
) -> anyhow::Result<Proc> {
    let stream = out_to.cloned();
    let json = crate::log::format() == crate::log::LogFormat::Json;
    let mut child = cmd
        .env("HBT_LOG_FORMAT", crate::log::format().name())
        .env("HBT_DECISION_BUDGET", hbt_planning::default_budget().to_string())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .kill_on_drop(true)
        .spawn()?;
    let out = child.stdout.take().expect("piped");
    let err = child.stderr.take().expect("piped");
    let l = label.to_string();
    tokio::spawn(async move {
        let mut lines = BufReader::new(out).lines();
        while let Ok(Some(line)) = lines.next_line().await {
            // JSON lines name their role already and stay parseable.
            let Some(stream) = &stream else { continue };
            let text = match json {
                false => format!("{l:>8} | {line}"),
                true => as_json_line(&l, &line, "INFO", foreign),
            };
            let _ = stream.send(text);
        }
    });
    let l = label.to_string();
    tokio::spawn(async move {
        let mut lines = BufReader::new(err).lines();
        while let Ok(Some(line)) = lines.next_line().await {
            if json {
                eprintln!("{}", as_json_line(&l, &line, "WARN", foreign));
            } else {
                eprintln!("{l:>8} ! {line}");
            }
        }
    });
    Ok(Proc {
        label: label.to_string(),
        child,
        peak_rss_mb: None,
        file_rss_mb: None,
    })
}

async fn end_all(procs: &mut [Proc], grace: Duration) {
    let deadline = tokio::time::Instant::now() + grace;
    for p in procs.iter_mut() {
        match tokio::time::timeout_at(deadline, p.child.wait()).await {
            Ok(_) => {}
            Err(_) => {
                let _ = p.child.kill().await;
            }
        }
    }
}

/// The time from each tick's first roster to the next tick's, for ticks
/// that follow one another (a roster sent again mid-tick is not a start).
fn tick_intervals(starts: &[(u64, std::time::Instant)]) -> Vec<Duration> {
    let mut first: Vec<(u64, std::time::Instant)> = Vec::new();
    for &(t, at) in starts {
        if first.last().is_none_or(|(l, _)| t > *l) {
            first.push((t, at));
        }
    }
    first
        .windows(2)
        .filter(|w| w[1].0 == w[0].0 + 1)
        .map(|w| w[1].1 - w[0].1)
        .collect()
}

/// Waits until every `tcp/HOST:PORT` endpoint accepts a connection (the
/// mesh's routers are up), at most `timeout`.
async fn wait_listening(endpoints: &[String], timeout: Duration) -> anyhow::Result<()> {
    let deadline = tokio::time::Instant::now() + timeout;
    for ep in endpoints {
        let addr = ep.strip_prefix("tcp/").unwrap_or(ep);
        while tokio::net::TcpStream::connect(addr).await.is_err() {
            if tokio::time::Instant::now() >= deadline {
                bail!("the mesh's router on {ep} is not up after {timeout:?}");
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }
    Ok(())
}

/// Waits until data published on each router of the mesh reaches the
/// launcher's (the first): the routers have dialled each other and routes
/// between them. What a role declares before its router has joined the
/// mesh may not reach the rest (seen: a robot's liveliness token, so that
/// Alex never started), so the roles start only then.
async fn wait_linked(bus: &Bus, mission: &str, routers: &[String], timeout: Duration) -> anyhow::Result<()> {
    let deadline = tokio::time::Instant::now() + timeout;
    for (i, ep) in routers.iter().enumerate().skip(1) {
        let net = NetOptions {
            connect: vec![ep.clone()],
            mode: Some("client".into()),
            ..NetOptions::default()
        };
        let probe = zenoh::open(super::bus::zenoh_config(&net)?)
            .await
            .map_err(|e| anyhow!("{e}"))?;
        let key = format!("hbt_mesh_probe/{mission}/{i}");
        let reached = super::router::routes_to(&bus.session, &probe, &key, deadline).await;
        probe.close().await.map_err(|e| anyhow!("{e}"))?;
        if !reached? {
            bail!(
                "the mesh's router on {ep} does not route to {} after {timeout:?}",
                routers[0]
            );
        }
    }
    Ok(())
}

/// `hbt run --mesh N --secure`: N routers in this process (QUIC only, a
/// password per role, the mission's rules and the mesh's links, the files
/// made for the run: [`super::secure_run::SharedSecure`]), and the mission
/// on them as on an outside mesh, each role under its mission's user.
async fn run_on_secure_mesh(
    scn: Arc<Scenario>,
    opts: &LaunchOptions,
    m: Mesh,
) -> anyhow::Result<MissionResult> {
    if opts.router.is_some() {
        bail!("--mesh with --secure: an outside router is not built yet");
    }
    let mission = uuid::Uuid::new_v4().simple().to_string();
    let certs = opts.secure.as_ref().and_then(|s| {
        let dir = s.certs.as_deref()?;
        Some((dir, s.mesh_cert_name.as_deref().unwrap_or("localhost")))
    });
    // The mission's rules give each executor its robots' keys.
    opts.check_executors(&scn.domain)?;
    let groups: Vec<Vec<String>> = opts.executors.iter().map(|x| x.robots.clone()).collect();
    let shared = super::secure_run::SharedSecure::create(
        &[(mission.clone(), &*scn.domain)],
        m.routers,
        certs,
        (!groups.is_empty()).then_some(&groups[..]),
    )?;
    let mut mesh = super::RouterMesh::open_secure(&shared.routers, &shared.mesh_user, m.line, opts.timeout)
        .await
        .with_context(|| match certs {
            Some((dir, name)) => format!(
                "with --certs {}: a router dialled knows the others by their certificate's common name, `{name}` (--mesh-cert-name)",
                dir.display()
            ),
            None => "the secure mesh made for the run".to_string(),
        })?;
    let routers = mesh.endpoints().to_vec();
    tracing::info!(
        kind = "mesh",
        routers = ?routers,
        line = m.line,
        secure = true,
        "a secure mesh of {} routers ({}; QUIC, a password per role, the mission's rules): {}",
        m.routers,
        if m.line { "a line" } else { "each dials every one before it" },
        routers.join(", ")
    );
    let inner = LaunchOptions {
        secure: None,
        mesh: None,
        router: Some(routers[0].clone()),
        mesh_routers: routers[1..].to_vec(),
        credentials: shared.credentials(&mission),
        ..opts.clone()
    };
    // The fault asked for: the second router (the first robots' own) goes,
    // this long after the roles have started (the clock's token is up, the
    // clock starting last); its robots dial the next.
    let victim = m.kill_after.and_then(|after| Some((after, mesh.take(1)?)));
    let fault = match victim {
        Some((after, (ep, victim))) => {
            let watch = NetOptions {
                mission: mission.clone(),
                zenoh_config: Some(shared.client_config.clone()),
                user: inner
                    .credentials
                    .as_ref()
                    .map(|c| c.user(super::secure::LAUNCHER_USER)),
                connect: vec![routers[0].clone()],
                mode: Some("client".into()),
                ..NetOptions::default()
            };
            let clock = hbt_protocol::keys::Keys::new(&mission)
                .map_err(|e| anyhow!(e))?
                .alive(if opts.no_sim { "mission" } else { "sim" });
            let timeout = opts.timeout;
            Some(tokio::spawn(async move {
                if let Err(e) = wait_for_token(&watch, &clock, timeout).await {
                    tracing::warn!(kind = "error", "the fault waits for the clock: {e:#}");
                }
                tokio::time::sleep(after).await;
                tracing::info!(kind = "router_killed", label = %ep, "killing the router on {ep} (the fault asked for)");
                let _ = victim.close().await;
            }))
        }
        None => None,
    };
    let result = run_distributed(scn, &inner).await;
    if let Some(f) = fault {
        f.abort();
    }
    mesh.close().await?;
    result
}

/// Waits, at most `timeout`, until the liveliness token `key` is up, seen
/// through a session of `net`'s.
async fn wait_for_token(net: &NetOptions, key: &str, timeout: Duration) -> anyhow::Result<()> {
    let session = zenoh::open(super::bus::zenoh_config(net)?)
        .await
        .map_err(|e| anyhow!("{e}"))?;
    let deadline = tokio::time::Instant::now() + timeout;
    let mut up = false;
    while !up && tokio::time::Instant::now() < deadline {
        if let Ok(replies) = session.liveliness().get(key).await {
            up = replies.recv_async().await.is_ok_and(|r| r.result().is_ok());
        }
        if !up {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
    session.close().await.map_err(|e| anyhow!("{e}"))?;
    anyhow::ensure!(up, "no token on {key} after {timeout:?}");
    Ok(())
}

/// Runs a mission as separate processes and gathers the same result the
/// in-process driver gives.
pub async fn run_distributed(scn: Arc<Scenario>, opts: &LaunchOptions) -> anyhow::Result<MissionResult> {
    if let (Some(_), Some(m)) = (&opts.secure, opts.mesh.filter(|m| m.routers > 1)) {
        return Box::pin(run_on_secure_mesh(scn, opts, m)).await;
    }
    let d = scn.domain.clone();
    let creds = opts.credentials.as_ref();
    if creds.is_some() && (opts.router.is_none() || opts.secure.is_some()) {
        bail!("a mission's credentials on a shared secure router need that router (and no --secure)");
    }
    let mission = match creds {
        Some(c) => c.mission.clone(),
        None => uuid::Uuid::new_v4().simple().to_string(),
    };
    // A role's user and password on the shared router.
    let shared_user = |role: &str| creds.map(|c| c.user(role));
    let port = free_port()?;

    // Removed (with its passwords) when the run ends.
    let secure = match &opts.secure {
        Some(s) => {
            let executors: Vec<Vec<String>> = opts.executors.iter().map(|x| x.robots.clone()).collect();
            Some(SecureRun::create(&d, s.certs.as_deref(), port, &executors)?)
        }
        None => None,
    };
    let endpoint = match (&secure, &opts.router) {
        (Some(s), _) => s.endpoint.clone(),
        (None, Some(r)) => r.clone(),
        (None, None) => format!("tcp/127.0.0.1:{port}"),
    };
    let mesh = opts.mesh.filter(|m| m.routers > 1);
    if mesh.is_some() && (secure.is_some() || opts.router.is_some()) {
        // (--mesh with --secure is `run_on_secure_mesh`.)
        bail!("a mesh of routers (--mesh) with an outside router is not built yet");
    }
    if !opts.mesh_routers.is_empty() && (secure.is_some() || opts.router.is_none()) {
        bail!("an outside mesh needs its first router (and no --secure yet)");
    }
    // The mesh's endpoints: the launcher's (or the outside) router first.
    let mut routers = vec![endpoint.clone()];
    routers.extend(opts.mesh_routers.iter().cloned());
    for _ in 1..mesh.map_or(1, |m| m.routers) {
        routers.push(format!("tcp/127.0.0.1:{}", free_port()?));
    }
    // Where the robots go: over the mesh, whoever started it.
    let spread = (routers.len() > 1).then_some(Mesh {
        routers: routers.len(),
        line: mesh.is_some_and(|m| m.line),
        kill_after: None,
    });
    let (listen, connect, mode) = match &opts.router {
        Some(r) => (vec![], vec![r.clone()], "client"),
        None => (vec![endpoint.clone()], vec![], "router"),
    };
    let net = NetOptions {
        mission: mission.clone(),
        zenoh_config: match creds {
            Some(c) => Some(c.client_config.clone()),
            None => secure.as_ref().map(|s| s.router_config.clone()),
        },
        user: shared_user(super::secure::LAUNCHER_USER),
        listen,
        connect,
        mode: Some(mode.into()),
        timeout: opts.timeout,
        grace: opts.timeout,
        ..NetOptions::default()
    };
    let mut bus = Bus::open(&net, "launcher").await?;
    // A router of the run's own is news; one shared by many missions is not.
    if opts.router.is_none() {
        tracing::info!(
            kind = "router",
            endpoint = %endpoint,
            secure = secure.is_some(),
            files = secure.as_ref().map(|s| s.dir().display().to_string()),
            "the mission's router listens on {endpoint}{}",
            if secure.is_some() { " (TLS, a password per role, access rules)" } else { "" }
        );
    }
    bus.validate_against(d.clone());
    let keys = bus.keys.clone();
    let recorder = (opts.record || opts.view.is_some())
        .then(|| std::sync::Arc::new(std::sync::Mutex::new(super::NetRecorder::new(keys.clone(), &d))));
    let recording = match &recorder {
        Some(r) => {
            let wanted = r.lock().expect("recorder").keys();
            let mut rx = bus.subscribe(&wanted).await?;
            let r = r.clone();
            let view = opts.view.clone();
            let d = d.clone();
            Some(tokio::spawn(async move {
                while let Some(inc) = rx.recv().await {
                    let mut rec = r.lock().expect("recorder");
                    let from = rec.entries.len();
                    rec.on_message(&inc.key, &inc.msg);
                    if let Some(v) = &view {
                        let mut v = v.lock().expect("view");
                        for e in &rec.entries[from..] {
                            v.add_entry(&d, e);
                        }
                        if let hbt_protocol::message::Message::Report(rep) = &inc.msg {
                            for e in hbt_protocol::Event::of_report(rep) {
                                v.add_event(&d, &e);
                            }
                        }
                    }
                }
            }))
        }
        None => None,
    };
    let mut rx = bus
        .subscribe(&[keys.sim_end(), keys.all_robots("final"), keys.alex("summary")])
        .await?;
    let traffic = bus.count_traffic(&keys.everything()).await?;
    let tick_starts = bus.tick_starts().await?;

    let mut common = vec![
        opts.scenario_arg.clone(),
        "--mission".into(),
        mission.clone(),
        "--seed".into(),
        opts.seed.to_string(),
        "--timeout-ms".into(),
        opts.timeout.as_millis().to_string(),
        "--stdin-lifeline".into(),
    ];
    if let Some(m) = opts.max_ticks {
        common.extend(["--max-ticks".into(), m.to_string()]);
    }
    if let Some(g) = &opts.goal {
        common.extend(["--goal".into(), g.join("; ")]);
    }
    if let Some(p) = opts.realtime {
        common.extend(["--realtime".into(), "--tick-ms".into(), p.as_millis().to_string()]);
    }
    opts.check_executors(&d)?;
    let exe = match &opts.exe {
        Some(e) => e.clone(),
        None => std::env::current_exe().context("cannot find the hbt executable")?,
    };
    // The children's lines, merged into one stream in tick order.
    let (stream, printer) = match opts.verbose {
        true => {
            let (tx, task) = super::stream::printer();
            (Some(tx), Some(task))
        }
        false => (None, None),
    };
    let exec_env = [
        ("HBT_CONNECT", endpoint.clone()),
        ("HBT_MISSION", mission.clone()),
        ("HBT_SEED", opts.seed.to_string()),
    ];
    // A role's arguments, and under --secure its configuration, user and
    // password (in the environment, never on the command line).
    let with = |role: &[&str], user: &str, to: &[usize]| -> (Vec<String>, Vec<(&'static str, String)>) {
        let mut args: Vec<String> = role.iter().map(|s| s.to_string()).chain(common.clone()).collect();
        for &r in to {
            args.extend(["--connect".into(), routers[r].clone()]);
        }
        let mut env = Vec::new();
        if let (Some(c), Some((u, pw))) = (creds, shared_user(user)) {
            args.extend([
                "--zenoh-config".into(),
                c.client_config.display().to_string(),
                "--zenoh-user".into(),
                u,
            ]);
            env.push(("HBT_ZENOH_PASSWORD", pw));
        }
        if let Some(s) = &secure {
            args.extend([
                "--zenoh-config".into(),
                s.client_config.display().to_string(),
                "--zenoh-user".into(),
                user.to_string(),
            ]);
            env.push((
                "HBT_ZENOH_PASSWORD",
                s.password(user).unwrap_or_default().to_string(),
            ));
        }
        (args, env)
    };
    let start = |label: &str, role: &[&str], user: &str, to: &[usize]| -> anyhow::Result<Proc> {
        let (args, env) = with(role, user, to);
        let env: Vec<(&str, &str)> = env.iter().map(|(k, v)| (*k, v.as_str())).collect();
        spawn(&exe, label, &args, &env, stream.as_ref())
    };
    let mut alex_args = vec!["coordinator"];
    alex_args.extend(opts.coordinator_args.iter().map(String::as_str));
    // The view and the record show Alex's decisions with their reasons.
    if opts.record || opts.view.is_some() {
        alex_args.push("--events");
    }
    let mut mesh_routers = Vec::new();
    if let Some(m) = mesh {
        for (i, ep) in routers.iter().enumerate().skip(1) {
            let mut args = vec![
                "router".to_string(),
                "--listen".into(),
                ep.clone(),
                "--stdin-lifeline".into(),
            ];
            for j in m.dials(i) {
                args.extend(["--connect".into(), routers[j].clone()]);
            }
            mesh_routers.push(spawn(&exe, &format!("router{i}"), &args, &[], stream.as_ref())?);
        }
        wait_listening(&routers[1..], opts.timeout).await?;
        wait_linked(&bus, &mission, &routers, opts.timeout).await?;
        tracing::info!(
            kind = "mesh",
            routers = ?routers,
            line = m.line,
            "a mesh of {} routers ({}): {}",
            m.routers,
            if m.line { "a line" } else { "each dials every one before it" },
            routers.join(", ")
        );
    }
    let mut procs = vec![start("alex", &alex_args, ALEX_USER, &[0])?];
    let exec_timeout = opts.exec_timeout.as_millis().to_string();
    for (k, r) in d.robots.iter().enumerate() {
        let mut args = vec!["agent", "--robot", &r.name];
        if opts.on_executor(&r.name) {
            args.extend(["--adapter", "exec", "--exec-timeout-ms", &exec_timeout]);
        }
        // The view and the record show what each node returned.
        if opts.record || opts.view.is_some() {
            args.push("--trace");
        }
        let to = match spread {
            Some(m) => m.robot_routers(k),
            None => vec![0],
        };
        procs.push(start(&r.name, &args, &r.name, &to)?);
    }
    for x in &opts.executors {
        // Under --secure: the client configuration (TLS), its user and
        // password, in the environment.
        let mut env = exec_env.to_vec();
        // On a shared secure router: the mission's user for the executor
        // (its robots' keys, see `run_on_secure_mesh`).
        if let (Some(c), Some((user, pw))) = (creds, shared_user(&super::secure::executor_user(&x.robots))) {
            env.push(("HBT_ZENOH_CONFIG", c.client_config.display().to_string()));
            env.push(("HBT_ZENOH_PASSWORD", pw));
            env.push(("HBT_ZENOH_USER", user));
        }
        if let Some(s) = &secure {
            let user = super::secure::executor_user(&x.robots);
            env.push(("HBT_ZENOH_CONFIG", s.client_config.display().to_string()));
            env.push((
                "HBT_ZENOH_PASSWORD",
                s.password(&user).unwrap_or_default().to_string(),
            ));
            env.push(("HBT_ZENOH_USER", user));
        }
        procs.push(spawn_executor(x, &env, stream.as_ref())?);
    }
    let pace = opts.pace.as_millis().to_string();
    let clock = if opts.no_sim { "mission" } else { "sim" };
    let mut sim_args = vec![clock, "--pace-ms", &pace];
    sim_args.extend(opts.sim_args.iter().map(String::as_str));
    procs.push(start(clock, &sim_args, SIM_USER, &[0])?);

    let launched = std::time::Instant::now();
    if let (Some(after), false) = (mesh.and_then(|m| m.kill_after), mesh_routers.is_empty()) {
        let mut victim = mesh_routers.remove(0);
        tokio::spawn(async move {
            tokio::time::sleep(after).await;
            tracing::info!(kind = "router_killed", label = %victim.label, "killing {} (the fault asked for)", victim.label);
            let _ = victim.child.kill().await;
        });
    }
    let result = gather(&mut rx, &keys, &d, &mut procs, opts).await;
    let loop_ms = launched.elapsed().as_secs_f64() * 1e3;
    for p in procs.iter_mut() {
        p.sample_rss();
    }
    let process_rss_mb = procs
        .iter()
        .filter_map(|p| p.peak_rss_mb.map(|mb| (p.label.clone(), mb)))
        .collect();
    let process_file_rss_mb = procs
        .iter()
        .filter_map(|p| p.file_rss_mb.map(|mb| (p.label.clone(), mb)))
        .collect();
    end_all(&mut procs, Duration::from_secs(5)).await;
    // The mesh's routers wait for no one: ended once the roles have.
    for r in &mut mesh_routers {
        let _ = r.child.kill().await;
    }
    // The children are gone: their readers end, and with them the stream,
    // whose last lines are printed before the launcher's summary.
    drop(stream);
    if let Some(p) = printer {
        let _ = tokio::time::timeout(Duration::from_secs(3), p).await;
    }
    bus.close().await;
    // The session is closed: the recorder's channel ends once drained.
    if let Some(task) = recording {
        let _ = tokio::time::timeout(Duration::from_secs(5), task).await;
    }
    let record = recorder
        .filter(|_| opts.record)
        .map(|r| std::mem::take(&mut r.lock().expect("recorder").entries))
        .unwrap_or_default();
    let (end, finals, summary) = result?;
    let mut result = crate::mission::result_from_end(&scn, opts.seed, end, finals, summary, None, loop_ms);
    if let Some(t) = result.timing.as_mut() {
        t.ticks = crate::timing::Percentiles::of(&tick_intervals(&tick_starts.lock().expect("tick starts")));
    }
    result.traffic = Some(crate::timing::Traffic {
        messages: traffic.0.load(std::sync::atomic::Ordering::Relaxed),
        bytes: traffic.1.load(std::sync::atomic::Ordering::Relaxed),
    });
    result.record = record;
    result.process_rss_mb = process_rss_mb;
    result.process_file_rss_mb = process_file_rss_mb;
    Ok(result)
}

type Gathered = (MissionEnd, Vec<FinalTree>, AlexSummary);

/// Waits for the end, every final tree and Alex's summary, while watching the
/// children and Ctrl-C.
async fn gather(
    rx: &mut tokio::sync::mpsc::Receiver<super::Incoming>,
    keys: &hbt_protocol::keys::Keys,
    d: &hbt_protocol::Domain,
    procs: &mut [Proc],
    opts: &LaunchOptions,
) -> anyhow::Result<Gathered> {
    let n = d.robots.len();
    let mut end: Option<MissionEnd> = None;
    let mut finals: Vec<Option<FinalTree>> = vec![None; n];
    let mut summary: Option<AlexSummary> = None;
    // A mission lasts at most its tick bound; each tick waits at most the timeout.
    let ticks = opts.max_ticks.map(u64::from).unwrap_or(10_000).min(10_000) as u32;
    let mut deadline = tokio::time::Instant::now() + opts.timeout * (ticks + 5);
    let mut poll = tokio::time::interval(Duration::from_millis(100));
    loop {
        if let (Some(e), Some(s)) = (&end, &summary)
            && finals.iter().all(Option::is_some)
        {
            return Ok((e.clone(), finals.into_iter().flatten().collect(), s.clone()));
        }
        tokio::select! {
            inc = rx.recv() => {
                let inc = inc.ok_or_else(|| anyhow!("the launcher's Zenoh session closed"))?;
                match inc.msg {
                    Message::End(e) if inc.key == keys.sim_end() => {
                        end = Some(e);
                        // The rest follows at once; allow one timeout for it.
                        deadline = tokio::time::Instant::now() + opts.timeout;
                    }
                    Message::FinalTree(f) if f.robot.index() < n && keys.robot_of(&inc.key) == Some(d.robots[f.robot.index()].name.as_str()) => {
                        let i = f.robot.index();
                        finals[i] = Some(f);
                    }
                    Message::AlexSummary(s) if inc.key == keys.alex("summary") => summary = Some(s),
                    _ => crate::log::refused("launcher", &inc.key, "an unexpected message"),
                }
            }
            _ = poll.tick() => {
                for p in procs.iter_mut() {
                    p.sample_rss();
                    // Exit 1 is the sim's "the mission failed": once the end
                    // is announced, the sim may exit so before the last
                    // final tree or Alex's summary has arrived here.
                    if let Some(status) = p.child.try_wait()?
                        && !status.success()
                        && !(end.is_some() && status.code() == Some(1))
                    {
                        bail!("{} exited with {status} before the mission ended", p.label);
                    }
                }
            }
            _ = tokio::signal::ctrl_c() => bail!("interrupted: ending every process of the mission"),
            _ = tokio::time::sleep_until(deadline) => {
                let mut missing: Vec<String> = Vec::new();
                if end.is_none() { missing.push(keys.sim_end()); }
                if summary.is_none() { missing.push(keys.alex("summary")); }
                for (r, f) in d.robots.iter().zip(&finals) {
                    if f.is_none() { missing.push(keys.robot(&r.name, "final")); }
                }
                bail!("timed out waiting for {}", missing.join(", "));
            }
        }
    }
}
