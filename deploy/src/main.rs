//! The `hbt` command.

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use hbt::mission::{MissionOptions, MissionResult};
use hbt::net::{Bus, LaunchOptions, NetOptions};
use hbt_protocol::Scenario;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "hbt",
    version,
    about = "Behavior trees that grow at run time, for teams of different robots"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum TreeCommand {
    /// Read a BT.CPP v4 XML file and show or convert its trees
    /// (`hbt tree export` is the same, for converting).
    #[command(alias = "export")]
    Show {
        /// The XML file.
        file: PathBuf,
        /// The scenario the trees belong to (its names).
        #[arg(long)]
        scenario: String,
        /// text, xml, dot or mermaid.
        #[arg(long, default_value = "text")]
        format: String,
    },
}

#[derive(Subcommand)]
enum SecureCommand {
    /// Print the sim's Zenoh configuration for a scenario's team: a router
    /// on TLS only, user/password authentication, and access-control rules
    /// that give each role only its own keys (see deploy/config/secure/).
    RouterConfig {
        /// A scenario file, or a built-in scenario.
        scenario: String,
        /// The certificate authority's certificate (PEM).
        #[arg(long, default_value = "certs/ca.pem")]
        ca: String,
        /// The router's certificate (PEM), for the name clients dial.
        #[arg(long, default_value = "certs/router.pem")]
        cert: String,
        /// The router's private key (PEM).
        #[arg(long, default_value = "certs/router.key")]
        key: String,
        /// The `user:password` file, one line per role (alex and each robot).
        #[arg(long, default_value = "users.txt")]
        dictionary: String,
        /// Endpoints to listen on.
        #[arg(long, default_value = "tls/0.0.0.0:7447")]
        listen: Vec<String>,
    },
    /// Print a role's Zenoh configuration: a client over TLS.
    ClientConfig {
        /// The certificate authority's certificate (PEM).
        #[arg(long, default_value = "certs/ca.pem")]
        ca: String,
        /// The router's endpoint.
        #[arg(long, default_value = "tls/localhost:7447")]
        connect: Vec<String>,
    },
}

/// `hbt bench paper`'s options.
#[derive(Args)]
struct PaperArgs {
    /// Comma-separated: hbt, optimal, mcts, llm-mcts, hbt-llm.
    #[arg(long, default_value = "hbt,optimal,mcts,llm-mcts,hbt-llm")]
    methods: String,
    #[arg(long, default_value_t = 5)]
    trials: u32,
    /// Only these tasks (e.g. T1,T7), in every scenario.
    #[arg(long, value_delimiter = ',')]
    tasks: Vec<String>,
    /// Suite files instead of the built-in S1-S3 (repeatable).
    #[arg(long)]
    suite: Vec<PathBuf>,
    /// Write records.json, summary.json, records.csv, chart.svg, index.html
    /// and the final trees (trees/*.svg) here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Add scripted disturbances (hbt only): a placed object moved back, a
    /// container closed again, actions failing with p = 0.1.
    #[arg(long)]
    disturb: bool,
    /// MCTS rollouts per decision step.
    #[arg(long, default_value_t = 500)]
    rollouts: u32,
    /// MCTS maximum search depth.
    #[arg(long, default_value_t = 20)]
    depth: u32,
    /// Run hbt's tasks as `hbt run` does by default, every role its own process.
    #[arg(long)]
    distributed: bool,
    /// The model of the hbt-llm and llm-mcts methods; `--llm-record` and
    /// `--llm-replay` name folders, one transcript per run.
    #[command(flatten)]
    llm: LlmArgs,
}

/// `hbt bench scale`'s options.
#[derive(Args)]
struct ScaleArgs {
    /// Team sizes as robots x items, comma-separated.
    #[arg(long, default_value = "1x10,3x10,10x30,30x100,100x500")]
    sizes: String,
    /// Packing stations, each with an arm that alone reaches its high bin
    /// (every 5th item goes there, so robots need the arms' help).
    #[arg(long, default_value_t = 0)]
    arms: u32,
    /// Seed of the generated layouts.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Also run one process per role, for teams up to this many robots.
    #[arg(long, default_value_t = 30)]
    distributed_up_to: u32,
    /// A run that takes longer (seconds) is ended and counted as failed.
    #[arg(long, default_value_t = 600)]
    timeout_s: u64,
    /// Write the scenarios (scenarios/*.toml), scale.json, scale.csv and the
    /// plots (makespan.svg, tick_time.svg) here; without it the scenarios go
    /// to a temporary folder.
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Teams from 1 to 100 robots on generated warehouses: makespan against
    /// a lower bound, planning time, time per tick, memory, traffic.
    Scale(ScaleArgs),
    /// The paper's experiment: S1-S3, 20 tasks each, seeded trials, per method.
    Paper(PaperArgs),
    /// COHERENT's tasks (a task file such as ../shared/coherent/env0.json):
    /// hbt and the optimum against each task's ground truth.
    Coherent {
        /// COHERENT task files (JSON).
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Comma-separated: hbt, optimal.
        #[arg(long, default_value = "hbt,optimal")]
        methods: String,
        /// Only these task ids.
        #[arg(long, value_delimiter = ',')]
        tasks: Vec<u32>,
        /// States the optimal search may expand per task.
        #[arg(long, default_value_t = hbt::bench::coherent::OPTIMAL_BUDGET)]
        optimal_budget: usize,
        /// Write records.json and summary.json here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

#[derive(Subcommand)]
enum ImportCommand {
    /// COHERENT task files -> hbt scenario files (+ the COHERENT robot kinds).
    Coherent {
        /// A COHERENT task file (JSON).
        file: PathBuf,
        /// Only these task ids (repeatable or comma-separated).
        #[arg(long, value_delimiter = ',')]
        task: Vec<u32>,
        /// The folder to write to.
        #[arg(long)]
        out: PathBuf,
    },
}

/// The web view.
#[derive(Args, Clone, Default)]
struct UiArgs {
    /// Serve a web page on 127.0.0.1 that shows the trees as they grow.
    #[arg(long)]
    ui: bool,
    /// The page's port (0: any free one; the URL is printed).
    #[arg(long, default_value_t = 8470)]
    ui_port: u16,
    /// Stop serving this long after the run (default: at Ctrl-C).
    #[arg(long)]
    ui_for_ms: Option<u64>,
}

impl UiArgs {
    /// Keeps the page up once the run is over: until Ctrl-C or `--ui-for-ms`.
    fn linger(&self, rt: &tokio::runtime::Runtime) {
        rt.block_on(async {
            match self.ui_for_ms {
                Some(ms) => tokio::time::sleep(Duration::from_millis(ms)).await,
                None => {
                    let _ = tokio::signal::ctrl_c().await;
                }
            }
        });
    }
}

/// The model's connection from the flags both `hbt run` and `hbt bench` take;
/// `None` when neither a server nor a transcript is given.
fn llm_config(
    url: &Option<String>,
    model: &Option<String>,
    replay: &Option<PathBuf>,
    key_env: &Option<String>,
    timeout_ms: u64,
) -> Option<hbt_llm::LlmConfig> {
    use hbt_llm::LlmConfig;
    let mut config = match (url, replay) {
        (Some(url), _) => LlmConfig::new(url, model.as_deref().unwrap_or_default()),
        (None, Some(_)) => LlmConfig::new("replay", model.as_deref().unwrap_or("replay")),
        (None, None) => return None,
    };
    config.api_key_env = key_env.clone();
    config.timeout = Duration::from_millis(timeout_ms);
    Some(config)
}

/// Alex on an OpenAI-compatible LLM.
#[derive(Args, Clone, Default)]
struct LlmArgs {
    /// The server's base URL, e.g. http://127.0.0.1:11434/v1 (Ollama).
    #[arg(long, requires = "llm_model")]
    llm: Option<String>,
    /// The model to ask.
    #[arg(long)]
    llm_model: Option<String>,
    /// The environment variable holding the API key (never a flag or a file).
    #[arg(long)]
    llm_key_env: Option<String>,
    /// How long one request may take.
    #[arg(long, default_value_t = 60_000)]
    llm_timeout_ms: u64,
    /// Write every exchange with the model here (JSONL; for `hbt bench`, a
    /// folder of one transcript per run).
    #[arg(long)]
    llm_record: Option<PathBuf>,
    /// Answer from a recorded transcript instead of a server (for `hbt
    /// bench`, a folder of them).
    #[arg(long, conflicts_with = "llm")]
    llm_replay: Option<PathBuf>,
    /// When the model gives no valid answer: `symbolic` decides, or the mission `fail`s.
    #[arg(long, default_value = "symbolic")]
    llm_fallback: String,
    /// A prompt template instead of the built-in coordinator/prompts/assign.v1.md.
    #[arg(long)]
    llm_prompt: Option<PathBuf>,
}

impl LlmArgs {
    /// The benchmark's LLM methods: record and replay are folders.
    fn bench_options(&self) -> anyhow::Result<Option<hbt::mission::LlmOptions>> {
        if let Some(d) = &self.llm_record {
            std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
        }
        self.options(None)
    }

    /// The same flags for the coordinator process `hbt run` starts.
    fn child_args(&self) -> Vec<String> {
        let mut out = Vec::new();
        let mut put = |k: &str, v: Option<String>| {
            if let Some(v) = v {
                out.push(k.to_string());
                out.push(v);
            }
        };
        put("--llm", self.llm.clone());
        put("--llm-model", self.llm_model.clone());
        put("--llm-key-env", self.llm_key_env.clone());
        put("--llm-timeout-ms", Some(self.llm_timeout_ms.to_string()));
        put(
            "--llm-record",
            self.llm_record.as_ref().map(|p| p.display().to_string()),
        );
        put(
            "--llm-replay",
            self.llm_replay.as_ref().map(|p| p.display().to_string()),
        );
        put("--llm-fallback", Some(self.llm_fallback.clone()));
        put(
            "--llm-prompt",
            self.llm_prompt.as_ref().map(|p| p.display().to_string()),
        );
        out
    }

    fn options(&self, instruction: Option<&String>) -> anyhow::Result<Option<hbt::mission::LlmOptions>> {
        use hbt_coordinator::llm::Fallback;
        let fallback = match self.llm_fallback.as_str() {
            "symbolic" => Fallback::Symbolic,
            "fail" => Fallback::Fail,
            other => anyhow::bail!("--llm-fallback `{other}`: expected symbolic or fail"),
        };
        if self.llm.is_none() && self.llm_replay.is_none() && instruction.is_some() {
            anyhow::bail!("--instruction needs an LLM: give --llm URL --llm-model M (or --llm-replay FILE)")
        }
        let Some(config) = llm_config(
            &self.llm,
            &self.llm_model,
            &self.llm_replay,
            &self.llm_key_env,
            self.llm_timeout_ms,
        ) else {
            return Ok(None);
        };
        Ok(Some(hbt::mission::LlmOptions {
            config,
            record: self.llm_record.clone(),
            replay: self.llm_replay.clone(),
            fallback,
            prompt: self.llm_prompt.clone(),
            instruction: instruction.cloned(),
        }))
    }
}

/// What every role needs: the scenario, the mission, the network.
#[derive(Args, Clone)]
struct RoleArgs {
    /// A scenario file, or a built-in scenario (cafe, apple_handover, rooftop_parcel).
    scenario: String,
    /// Keeps missions on one network apart (a key-expression chunk).
    #[arg(long, default_value = "default")]
    mission: String,
    /// Seed of the randomized initial positions and failures (the sim's).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Override the scenario's tick bound (the sim's).
    #[arg(long)]
    max_ticks: Option<u32>,
    /// A Zenoh JSON5 configuration file (see deploy/config/).
    #[arg(long)]
    zenoh_config: Option<PathBuf>,
    /// Zenoh endpoint to dial, e.g. tcp/10.0.0.5:7447 (repeatable).
    #[arg(long)]
    connect: Vec<String>,
    /// Zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable).
    #[arg(long)]
    listen: Vec<String>,
    /// Zenoh mode: client, peer or router.
    #[arg(long)]
    mode: Option<String>,
    /// A Zenoh configuration override KEY:VALUE, the value in JSON5, e.g.
    /// 'transport/link/tls/root_ca_certificate:"certs/ca.pem"' (repeatable;
    /// applied after --zenoh-config).
    #[arg(long, value_name = "KEY:VALUE")]
    zenoh_cfg: Vec<String>,
    /// User name for Zenoh's user/password authentication; the password is
    /// read from the environment variable HBT_ZENOH_PASSWORD (never from the
    /// command line, which other users can see).
    #[arg(long)]
    zenoh_user: Option<String>,
    /// How long to wait for another process before that is an error.
    #[arg(long, default_value_t = 10_000)]
    timeout_ms: u64,
    /// How long a process whose liveliness token went may take to come back
    /// (restart, or its link back): after it a robot is lost (Alex hands its
    /// work on) and a missing sim ends the mission.
    #[arg(long, default_value_t = 3_000)]
    grace_ms: u64,
    /// Lock-step: each tick lasts at least this long (the sim's; to watch a
    /// run, or to have time to break things in it).
    #[arg(long, default_value_t = 0)]
    pace_ms: u64,
    /// Free-running clock for real robots: the sim ticks every `--tick-ms`
    /// and waits for nobody; Alex answers each report as it comes.
    #[arg(long)]
    realtime: bool,
    /// The tick period with `--realtime`.
    #[arg(long, default_value_t = 100)]
    tick_ms: u64,
    /// Exit when standard input closes (set by `hbt run` for its children, so
    /// none outlives it).
    #[arg(long, hide = true)]
    stdin_lifeline: bool,
}

#[derive(Subcommand)]
enum Command {
    /// Run a mission: the sim, Alex and one agent per robot, each its own process.
    Run {
        /// A scenario file, or a built-in scenario (cafe, apple_handover, rooftop_parcel).
        scenario: String,
        /// Run every role in this process instead, messages passed in memory.
        #[arg(long)]
        in_process: bool,
        /// Seed of the randomized initial positions and failures.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Override the scenario's tick bound.
        #[arg(long)]
        max_ticks: Option<u32>,
        /// Print the summary as one JSON object on the last line of stdout.
        #[arg(long)]
        json: bool,
        /// Print only the final report (and the JSON line).
        #[arg(long, short)]
        quiet: bool,
        /// How long a process may stay silent before that is an error.
        #[arg(long, default_value_t = 10_000)]
        timeout_ms: u64,
        /// Free-running clock (for real robots): tick every `--tick-ms`, wait for nobody.
        #[arg(long, conflicts_with = "in_process")]
        realtime: bool,
        /// The tick period with `--realtime`.
        #[arg(long, default_value_t = 100)]
        tick_ms: u64,
        /// Write the final trees here: trees.xml (BehaviorTree.CPP v4, every
        /// robot), and <robot>.dot and <robot>.mmd (Graphviz, Mermaid).
        #[arg(long)]
        export: Option<PathBuf>,
        /// Save a record of the run here (record.jsonl: every message with its
        /// tick, every tree version, and in-process every event too), and
        /// each robot's final tree as <robot>.svg.
        #[arg(long)]
        record: Option<PathBuf>,
        #[command(flatten)]
        llm: LlmArgs,
        /// The task as a sentence: the LLM turns it into goal conditions
        /// (checked against the scenario's predicates and objects), which
        /// replace the scenario's goal.
        #[arg(long, requires = "in_process")]
        instruction: Option<String>,
        /// The web view (in-process: a tick every --tick-ms).
        #[command(flatten)]
        ui: UiArgs,
    },
    /// Show a recorded run again (`hbt run --record DIR`), running nothing.
    Replay {
        /// The record's folder.
        dir: PathBuf,
        #[command(flatten)]
        ui: UiArgs,
    },
    /// Trees saved as BehaviorTree.CPP XML (`hbt run --export`).
    Tree {
        #[command(subcommand)]
        what: TreeCommand,
    },
    /// Convert another benchmark's tasks to hbt scenarios.
    Import {
        #[command(subcommand)]
        what: ImportCommand,
    },
    /// Zenoh security: TLS, user/password and access-control configurations.
    Secure {
        #[command(subcommand)]
        what: SecureCommand,
    },
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        what: BenchCommand,
    },
    /// Run the simulated world (the mission's clock) as its own process.
    Sim(RoleArgs),
    /// Run Alex, the coordinator, as its own process.
    Coordinator {
        #[command(flatten)]
        role: RoleArgs,
        #[command(flatten)]
        llm: LlmArgs,
        /// Journal the mission's state here (alex-<mission>.journal, each
        /// change synced to disk); started again with the same folder, Alex
        /// recovers and the mission goes on.
        #[arg(long)]
        state_dir: Option<PathBuf>,
    },
    /// Run one robot as its own process.
    Agent {
        /// The robot's name in the scenario.
        #[arg(long)]
        robot: String,
        /// How actions run: `sim` (commands to the sim) or `logging` (the
        /// same, with a line per adapter call on stderr: the worked example).
        #[arg(long, default_value = "sim")]
        adapter: String,
        /// Fault injection for tests: do not send the first N acks.
        #[arg(long, default_value_t = 0, hide = true)]
        drop_acks: u32,
        /// Fault injection for tests: exit when the sim's join arrives.
        #[arg(long, hide = true)]
        crash_on_join: bool,
        #[command(flatten)]
        role: RoleArgs,
    },
}

fn load(arg: &str) -> Result<Arc<Scenario>, ExitCode> {
    hbt::builtin::load(arg).map(Arc::new).map_err(|e| {
        eprintln!("hbt: error: {e}");
        ExitCode::from(2)
    })
}

/// Exit codes: 0 the mission succeeded, 1 it failed, 2 bad input or a
/// process that could not do its part.
fn main() -> ExitCode {
    let cli = Cli::parse();
    // Rust ignores SIGPIPE, so `hbt replay DIR | head` would panic on the
    // closed pipe; for the commands that print for a reader, the default
    // action ends the process quietly, as a Unix tool should. Not for those
    // that talk over the network: a peer that closes its connection would
    // kill the process with SIGPIPE while it writes to the socket (seen with
    // TLS links on shutdown); those get EPIPE as an error instead.
    let for_a_reader = matches!(
        cli.command,
        Command::Replay { .. } | Command::Tree { .. } | Command::Import { .. } | Command::Secure { .. }
    );
    #[cfg(unix)]
    if for_a_reader {
        // SAFETY: setting a signal's disposition to its default before any
        // other thread exists has no preconditions.
        unsafe {
            libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        }
    }
    let rt = match tokio::runtime::Runtime::new() {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("hbt: error: cannot start the async runtime: {e}");
            return ExitCode::from(2);
        }
    };
    let outcome = match cli.command {
        Command::Run {
            scenario,
            in_process,
            seed,
            max_ticks,
            json,
            quiet,
            timeout_ms,
            realtime,
            tick_ms,
            export,
            record,
            llm: llm_args,
            instruction,
            ui,
        } => {
            let llm = match llm_args.options(instruction.as_ref()) {
                Ok(o) => o,
                Err(e) => {
                    eprintln!("hbt: error: {e}");
                    return ExitCode::from(2);
                }
            };
            let scn = match load(&scenario) {
                Ok(s) => s,
                Err(code) => return code,
            };
            let launch = LaunchOptions {
                scenario_arg: scenario,
                seed,
                max_ticks,
                verbose: !quiet,
                timeout: Duration::from_millis(timeout_ms),
                exe: None,
                realtime: realtime.then(|| Duration::from_millis(tick_ms)),
                coordinator_args: llm_args.child_args(),
                record: record.is_some(),
                view: None,
            };
            rt.block_on(run(
                scn,
                &launch,
                RunOutput {
                    in_process,
                    json,
                    quiet,
                    export,
                    record,
                    llm,
                    ui,
                    tick_ms,
                },
            ))
        }
        Command::Bench { what } => bench(what),
        Command::Import { what } => import(what),
        Command::Tree { what } => tree(what),
        Command::Secure { what } => secure(what),
        Command::Replay { dir, ui } => replay(&dir, &ui, &rt),
        Command::Sim(a) => role(&rt, &a, "sim", |bus, scn, print| {
            Box::pin(async move {
                hbt::net::run_sim(
                    bus,
                    scn,
                    a.seed,
                    hbt::net::SimClock {
                        max_ticks: a.max_ticks,
                        realtime: a.realtime.then(|| Duration::from_millis(a.tick_ms)),
                        pace: Duration::from_millis(a.pace_ms),
                    },
                    print,
                )
                .await
                .map(|e| e.success)
            })
        }),
        Command::Coordinator {
            role: a,
            llm,
            state_dir,
        } => {
            let llm = match llm.options(None) {
                Ok(o) => o,
                Err(e) => {
                    eprintln!("hbt: error: {e}");
                    return ExitCode::from(2);
                }
            };
            let opts = hbt::net::AlexOptions {
                realtime: a.realtime,
                llm,
                state_dir,
            };
            role(&rt, &a, "alex", |bus, scn, print| {
                Box::pin(async move { hbt::net::run_alex(bus, scn, &opts, print).await.map(|_| true) })
            })
        }
        Command::Agent {
            robot,
            adapter,
            drop_acks,
            crash_on_join,
            role: a,
        } => {
            let adapter = match adapter.as_str() {
                "sim" => hbt::net::AdapterKind::Sim,
                "logging" => hbt::net::AdapterKind::Logging,
                other => {
                    eprintln!("hbt: error: unknown adapter `{other}` (adapters: sim, logging)");
                    return ExitCode::from(2);
                }
            };
            // A wrong robot name is bad input: say so before touching the network.
            let scn = match load(&a.scenario) {
                Ok(s) => s,
                Err(code) => return code,
            };
            if scn.domain.robot(&robot).is_none() {
                let names: Vec<&str> = scn.domain.robots.iter().map(|r| r.name.as_str()).collect();
                eprintln!(
                    "hbt: error: no robot `{robot}` in {} (robots: {})",
                    scn.source.display(),
                    names.join(", ")
                );
                return ExitCode::from(2);
            }
            let name = robot.clone();
            role(&rt, &a, &robot, move |bus, scn, print| {
                Box::pin(async move {
                    let opts = hbt::net::AgentOptions {
                        adapter,
                        drop_acks,
                        crash_on_join,
                    };
                    hbt::net::run_agent(bus, scn, &name, &opts, print)
                        .await
                        .map(|_| true)
                })
            })
        }
    };
    match outcome {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!("hbt: error: {e:#}");
            ExitCode::from(2)
        }
    }
}

type RoleFuture<'a> = std::pin::Pin<Box<dyn std::future::Future<Output = anyhow::Result<bool>> + 'a>>;

/// Runs one role in this process: opens the session, runs, closes.
fn role(
    rt: &tokio::runtime::Runtime,
    a: &RoleArgs,
    label: &str,
    body: impl for<'a> FnOnce(
        &'a mut Bus,
        Arc<Scenario>,
        &'a mut dyn FnMut(&hbt::mission::Event),
    ) -> RoleFuture<'a>,
) -> anyhow::Result<bool> {
    let scn = load(&a.scenario).map_err(|_| anyhow::anyhow!("cannot load {}", a.scenario))?;
    // Zenoh's own log on stderr when RUST_LOG asks for it (e.g. RUST_LOG=zenoh=debug).
    zenoh::try_init_log_from_env();
    if a.stdin_lifeline {
        std::thread::spawn(|| {
            let _ = std::io::copy(&mut std::io::stdin(), &mut std::io::sink());
            std::process::exit(3);
        });
    }
    let cfg = a
        .zenoh_cfg
        .iter()
        .map(|kv| {
            kv.split_once(':')
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .ok_or_else(|| anyhow::anyhow!("--zenoh-cfg {kv}: expected KEY:VALUE"))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let user = match &a.zenoh_user {
        Some(u) => {
            let pw = std::env::var("HBT_ZENOH_PASSWORD").map_err(|_| {
                anyhow::anyhow!("--zenoh-user {u}: the password goes in the environment variable HBT_ZENOH_PASSWORD, which is not set")
            })?;
            Some((u.clone(), pw))
        }
        None => None,
    };
    let net = NetOptions {
        mission: a.mission.clone(),
        zenoh_config: a.zenoh_config.clone(),
        connect: a.connect.clone(),
        listen: a.listen.clone(),
        mode: a.mode.clone(),
        cfg,
        user,
        timeout: Duration::from_millis(a.timeout_ms),
        grace: Duration::from_millis(a.grace_ms),
    };
    let d = scn.domain.clone();
    rt.block_on(async {
        let mut bus = Bus::open(&net, label).await?;
        bus.validate_against(d.clone());
        let mut print = |e: &hbt::mission::Event| println!("{}", e.describe(&d));
        let r = body(&mut bus, scn, &mut print).await;
        println!("{}", bus.traffic());
        bus.close().await;
        r
    })
}

/// What `hbt run` does with a mission besides running it.
struct RunOutput {
    in_process: bool,
    json: bool,
    quiet: bool,
    export: Option<PathBuf>,
    record: Option<PathBuf>,
    llm: Option<hbt::mission::LlmOptions>,
    ui: UiArgs,
    /// With the view: the pace of the in-process run.
    tick_ms: u64,
}

async fn run(scn: Arc<Scenario>, launch: &LaunchOptions, out: RunOutput) -> anyhow::Result<bool> {
    let RunOutput {
        in_process,
        json,
        quiet,
        export,
        record,
        llm,
        ui,
        tick_ms,
    } = out;
    let d = scn.domain.clone();
    if !quiet {
        println!(
            "hbt: scenario {} (seed {}): {}",
            scn.name, launch.seed, scn.description
        );
        let robots: Vec<String> = d
            .robots
            .iter()
            .map(|r| format!("{} ({})", r.name, d.kinds[r.kind].name))
            .collect();
        println!("robots: {}", robots.join(", "));
        let goal: Vec<String> = scn.goal.iter().map(|g| d.fmt_lit(g)).collect();
        println!("goal: {}", goal.join(", "));
        println!(
            "mode: {}",
            if in_process {
                "in-process"
            } else {
                "one process per role over Zenoh"
            }
        );
    }
    let mut ui_server: Option<hbt::ui::Ui> = if ui.ui {
        let s = hbt::ui::Ui::start(hbt::ui::View::new(&scn.name, &d), ui.ui_port)
            .with_context(|| format!("cannot serve the view on 127.0.0.1:{}", ui.ui_port))?;
        println!("view: {}", s.url);
        Some(s)
    } else {
        None
    };
    let result: MissionResult = if in_process {
        let opts = MissionOptions {
            seed: launch.seed,
            max_ticks: launch.max_ticks,
            record: record.is_some() || ui.ui,
            llm,
        };
        let server = ui_server.take();
        let view = server.as_ref().map(|s| s.view.clone());
        let mut last_tick = 0;
        let r = hbt::mission::run_in_process_observed(
            scn.clone(),
            &opts,
            &mut |e| {
                if !quiet {
                    println!("{}", e.describe(&d));
                }
                if let Some(v) = &view {
                    v.lock().expect("view").add_event(&d, e);
                }
            },
            &mut |e| {
                if let Some(v) = &view {
                    v.lock().expect("view").add_entry(&d, e);
                    if let hbt::mission::RecordEntry::Message { tick, .. } = e
                        && *tick > last_tick
                    {
                        // A watchable pace: one tick every --tick-ms.
                        last_tick = *tick;
                        std::thread::sleep(Duration::from_millis(tick_ms));
                    }
                }
            },
        )
        .with_context(|| format!("cannot run {}", scn.source.display()))?;
        if let Some(s) = &server {
            let mut v = s.view.lock().expect("view");
            v.done = true;
            v.result = Some(r.reason.clone());
        }
        ui_server = server;
        r
    } else {
        let mut launch = launch.clone();
        launch.view = ui_server.as_ref().map(|s| s.view.clone());
        let r = hbt::net::run_distributed(scn.clone(), &launch).await?;
        if let Some(s) = &ui_server {
            let mut v = s.view.lock().expect("view");
            v.done = true;
            v.result = Some(r.reason.clone());
        }
        r
    };
    print!("{}", hbt::report::final_report(&result, &d));
    if let Some(dir) = record {
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let mut out = serde_json::to_string(
            &serde_json::json!({ "scenario": launch.scenario_arg, "seed": launch.seed }),
        )?;
        out.push('\n');
        for e in &result.record {
            out.push_str(&serde_json::to_string(e)?);
            out.push('\n');
        }
        out.push_str(&serde_json::to_string(&serde_json::json!({ "result": &result }))?);
        out.push('\n');
        let file = dir.join("record.jsonl");
        std::fs::write(&file, out).with_context(|| format!("cannot write {}", file.display()))?;
        for t in &result.final_trees {
            let f = dir.join(format!("{}.svg", t.robot));
            let svg = hbt_interchange::to_svg(&format!("{}: final tree", t.robot), &t.tree, &d);
            std::fs::write(&f, svg).with_context(|| format!("cannot write {}", f.display()))?;
        }
        println!(
            "recorded {} entries in {}, and each robot's final tree as <robot>.svg",
            result.record.len(),
            file.display()
        );
    }
    if let Some(dir) = export {
        use hbt_interchange::{to_btcpp_xml, to_dot, to_mermaid};
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let trees: Vec<(&str, &hbt_protocol::Subtree)> = result
            .final_trees
            .iter()
            .map(|t| (t.robot.as_str(), &t.tree))
            .collect();
        let write = |name: String, text: String| {
            std::fs::write(dir.join(&name), text)
                .with_context(|| format!("cannot write {}", dir.join(&name).display()))
        };
        write("trees.xml".into(), to_btcpp_xml(&trees, &d))?;
        for (robot, t) in &trees {
            write(format!("{robot}.dot"), to_dot(robot, t, &d))?;
            write(format!("{robot}.mmd"), to_mermaid(t, &d))?;
            write(
                format!("{robot}.svg"),
                hbt_interchange::to_svg(&format!("{robot}: final tree"), t, &d),
            )?;
        }
        println!(
            "wrote trees.xml and a .dot, .mmd and .svg per robot to {}",
            dir.display()
        );
    }
    if json {
        let mut result = result.clone();
        if in_process {
            result.peak_rss_mb = hbt::timing::peak_rss_mb();
        }
        println!("{}", serde_json::to_string(&result)?);
    }
    if let Some(s) = ui_server {
        use std::io::Write;
        let _ = std::io::stdout().flush();
        match ui.ui_for_ms {
            Some(ms) => tokio::time::sleep(Duration::from_millis(ms)).await,
            None => {
                println!("(the view stays up until Ctrl-C)");
                let _ = tokio::signal::ctrl_c().await;
            }
        }
        drop(s);
    }
    Ok(result.success)
}

fn bench(what: BenchCommand) -> anyhow::Result<bool> {
    use hbt::bench::{BenchOptions, Method, output, run_paper};
    let PaperArgs {
        methods,
        trials,
        tasks,
        suite,
        out,
        disturb,
        rollouts,
        depth,
        distributed,
        llm,
    } = match what {
        BenchCommand::Paper(a) => a,
        BenchCommand::Scale(a) => return bench_scale(a),
        BenchCommand::Coherent {
            files,
            methods,
            tasks,
            optimal_budget,
            out,
        } => return bench_coherent(files, &methods, tasks, optimal_budget, out),
    };
    let methods = methods
        .split(',')
        .map(|m| Method::parse(m.trim()))
        .collect::<Result<Vec<_>, _>>()
        .map_err(anyhow::Error::msg)?;
    let suites = if suite.is_empty() {
        hbt::builtin::paper_suites()?
    } else {
        suite
            .iter()
            .map(|p| hbt_protocol::load::load_suite(p, hbt::builtin::options()))
            .collect::<Result<Vec<_>, _>>()?
    };
    let opts = BenchOptions {
        methods,
        trials,
        mcts: hbt_baselines::MctsConfig {
            rollouts,
            depth,
            ..Default::default()
        },
        disturb,
        tasks,
        distributed: if distributed {
            Some(std::env::current_exe()?)
        } else {
            None
        },
        llm: llm.bench_options()?,
    };
    let t0 = std::time::Instant::now();
    let records = run_paper(&suites, &opts, &mut |done, total, r| {
        progress(
            done,
            total,
            &format!(
                "{}/{} trial {} {:<8}",
                r.scenario,
                r.task,
                r.trial,
                r.method.name()
            ),
        )
    });
    eprintln!("\n{} runs in {:.1} s", records.len(), t0.elapsed().as_secs_f64());
    let summary = output::summarize(&records);
    println!("{}", output::table_iv(&records));
    println!("{}", output::table_iii(&summary));
    if let Some(dir) = out {
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let write = |name: &str, text: String| {
            std::fs::write(dir.join(name), text)
                .with_context(|| format!("cannot write {}", dir.join(name).display()))
        };
        write("records.json", serde_json::to_string_pretty(&records)?)?;
        write("summary.json", serde_json::to_string_pretty(&summary)?)?;
        write("records.csv", output::csv(&records))?;
        write("chart.svg", output::svg(&summary))?;
        let mut trees = Vec::new();
        let tree_dir = dir.join("trees");
        for r in records.iter().filter(|r| !r.tree_svgs.is_empty()) {
            std::fs::create_dir_all(&tree_dir)
                .with_context(|| format!("cannot create {}", tree_dir.display()))?;
            for (robot, svg) in &r.tree_svgs {
                let name = format!("{}_{}_{}_{robot}.svg", r.scenario, r.task, r.method.name());
                std::fs::write(tree_dir.join(&name), svg)
                    .with_context(|| format!("cannot write {}", tree_dir.join(&name).display()))?;
                trees.push(name);
            }
        }
        write(
            "index.html",
            output::html_report(&output::table_iii(&summary), &output::table_iv(&records), &trees),
        )?;
        println!(
            "wrote records.json, summary.json, records.csv, chart.svg, index.html and {} tree pictures to {}",
            trees.len(),
            dir.display()
        );
    }
    Ok(true)
}

fn bench_scale(a: ScaleArgs) -> anyhow::Result<bool> {
    use hbt::bench::scale::{ScaleOptions, csv, parse_sizes, run_scale, svg_plot, table};
    let sizes = parse_sizes(&a.sizes).map_err(|e| anyhow::anyhow!("--sizes: {e}"))?;
    let tmp;
    let scenario_dir = match &a.out {
        Some(d) => d.join("scenarios"),
        None => {
            tmp = tempfile_dir()?;
            tmp.clone()
        }
    };
    let opts = ScaleOptions {
        sizes,
        arms: a.arms,
        seed: a.seed,
        distributed_up_to: a.distributed_up_to,
        exe: std::env::current_exe()?,
        scenario_dir,
        timeout: Duration::from_secs(a.timeout_s),
    };
    let t0 = std::time::Instant::now();
    let records = run_scale(&opts, &mut |done, total, r| {
        progress(
            done,
            total,
            &format!("{}x{} {:<12}", r.robots, r.items, r.mode.name()),
        )
    })?;
    eprintln!("\n{} runs in {:.1} s", records.len(), t0.elapsed().as_secs_f64());
    print!("{}", table(&records));
    if let Some(dir) = &a.out {
        let write = |name: &str, text: String| {
            std::fs::write(dir.join(name), text)
                .with_context(|| format!("cannot write {}", dir.join(name).display()))
        };
        write("scale.json", serde_json::to_string_pretty(&records)?)?;
        write("scale.csv", csv(&records))?;
        write(
            "makespan.svg",
            svg_plot(&records, "Makespan / lower bound", &|r| r.ratio),
        )?;
        write(
            "tick_time.svg",
            svg_plot(&records, "Wall time per tick (ms)", &|r| r.per_tick_ms),
        )?;
        println!(
            "wrote scale.json, scale.csv, makespan.svg, tick_time.svg and the scenarios (scenarios/) to {}",
            dir.display()
        );
    }
    Ok(records.iter().all(|r| r.success))
}

/// One line of progress on stderr, redrawn in place.
fn progress(done: usize, total: usize, what: &str) {
    use std::io::Write;
    let width = 30;
    let filled = done * width / total.max(1);
    eprint!(
        "\r[{}{}] {done}/{total} {what}",
        "#".repeat(filled),
        " ".repeat(width - filled)
    );
    let _ = std::io::stderr().flush();
}

/// A fresh folder under the system's temporary directory.
fn tempfile_dir() -> anyhow::Result<PathBuf> {
    let d = std::env::temp_dir().join(format!("hbt-scale-{}", std::process::id()));
    std::fs::create_dir_all(&d).with_context(|| format!("cannot create {}", d.display()))?;
    Ok(d)
}

fn bench_coherent(
    files: Vec<PathBuf>,
    methods: &str,
    tasks: Vec<u32>,
    optimal_budget: usize,
    out: Option<PathBuf>,
) -> anyhow::Result<bool> {
    use hbt::bench::coherent::{CoherentOptions, run_files, summarize, table};
    use std::io::Write;
    let mut opts = CoherentOptions {
        run_hbt: false,
        run_optimal: false,
        tasks,
        optimal_budget,
    };
    for m in methods.split(',').map(str::trim) {
        match m {
            "hbt" => opts.run_hbt = true,
            "optimal" => opts.run_optimal = true,
            other => anyhow::bail!("unknown method `{other}` for COHERENT (methods: hbt, optimal)"),
        }
    }
    let files = files
        .iter()
        .map(|f| Ok((hbt::coherent::file_stem(f), hbt::coherent::read_tasks(f)?)))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let t0 = std::time::Instant::now();
    let records = run_files(&files, &opts, &mut |done, total, r| {
        eprint!("\r{done}/{total} {} task {:<4}", r.file, r.task_id);
        let _ = std::io::stderr().flush();
    });
    eprintln!("\n{} tasks in {:.1} s", records.len(), t0.elapsed().as_secs_f64());
    print!("{}", table(&records));
    if let Some(dir) = out {
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        std::fs::write(dir.join("records.json"), serde_json::to_string_pretty(&records)?)?;
        std::fs::write(
            dir.join("summary.json"),
            serde_json::to_string_pretty(&summarize(&records))?,
        )?;
        println!("wrote records.json and summary.json to {}", dir.display());
    }
    Ok(true)
}

fn import(what: ImportCommand) -> anyhow::Result<bool> {
    let ImportCommand::Coherent { file, task, out } = what;
    let hbt::coherent::Imported { written, failed } = hbt::coherent::import(&file, &task, &out)?;
    for f in &written {
        println!("wrote {}", f.display());
    }
    for (_, e) in &failed {
        eprintln!("hbt: not converted: {e}");
    }
    Ok(failed.is_empty())
}

fn secure(what: SecureCommand) -> anyhow::Result<bool> {
    use hbt::net::secure::{RouterFiles, client_config, router_config};
    let config = match what {
        SecureCommand::RouterConfig {
            scenario,
            ca,
            cert,
            key,
            dictionary,
            listen,
        } => {
            let scn = hbt::builtin::load(&scenario)?;
            let files = RouterFiles {
                ca,
                certificate: cert,
                private_key: key,
                dictionary,
            };
            router_config(&scn.domain, &files, &listen)?
        }
        SecureCommand::ClientConfig { ca, connect } => client_config(&ca, &connect),
    };
    println!("{}", serde_json::to_string_pretty(&config)?);
    Ok(true)
}

fn tree(what: TreeCommand) -> anyhow::Result<bool> {
    use hbt_interchange::{from_btcpp_xml, to_btcpp_xml, to_dot, to_mermaid};
    let TreeCommand::Show {
        file,
        scenario,
        format,
    } = what;
    let scn = hbt::builtin::load(&scenario)?;
    let d = &scn.domain;
    let text = std::fs::read_to_string(&file).with_context(|| format!("cannot read {}", file.display()))?;
    let trees = from_btcpp_xml(&text, d).map_err(|e| anyhow::anyhow!("{}:{e}", file.display()))?;
    match format.as_str() {
        "text" => {
            for (robot, t) in &trees {
                println!(
                    "{robot} ({}):",
                    hbt::report::count(t.len() as u64, "node", "nodes")
                );
                print!("{}", hbt_protocol::render::tree_text(t, d));
            }
        }
        "xml" => {
            let refs: Vec<(&str, &hbt_protocol::Subtree)> =
                trees.iter().map(|(r, t)| (r.as_str(), t)).collect();
            print!("{}", to_btcpp_xml(&refs, d));
        }
        "dot" => trees.iter().for_each(|(r, t)| print!("{}", to_dot(r, t, d))),
        "mermaid" => trees.iter().for_each(|(_, t)| print!("{}", to_mermaid(t, d))),
        other => anyhow::bail!("unknown format `{other}` (formats: text, xml, dot, mermaid)"),
    }
    Ok(true)
}

/// Reads `DIR/record.jsonl` and prints the run again: its events in order,
/// every robot's last tree, the summary.
fn replay(dir: &std::path::Path, ui: &UiArgs, rt: &tokio::runtime::Runtime) -> anyhow::Result<bool> {
    use hbt::mission::RecordEntry;
    let mut entries: Vec<RecordEntry> = Vec::new();
    let file = dir.join("record.jsonl");
    let text = std::fs::read_to_string(&file).with_context(|| format!("cannot read {}", file.display()))?;
    let mut lines = text.lines().enumerate();
    let (_, head) = lines
        .next()
        .ok_or_else(|| anyhow::anyhow!("{}: empty record", file.display()))?;
    let head: serde_json::Value =
        serde_json::from_str(head).with_context(|| format!("{}:1: not a record header", file.display()))?;
    let scenario = head["scenario"]
        .as_str()
        .ok_or_else(|| anyhow::anyhow!("{}:1: no scenario", file.display()))?;
    let scn = hbt::builtin::load(scenario)?;
    let d = &scn.domain;
    println!("replay of {} (seed {})", scn.name, head["seed"]);
    let mut trees: std::collections::BTreeMap<String, (u64, hbt_protocol::Subtree)> = Default::default();
    let mut result: Option<serde_json::Value> = None;
    let (mut messages, mut versions) = (0, 0);
    for (i, line) in lines {
        let v: serde_json::Value =
            serde_json::from_str(line).with_context(|| format!("{}:{}: not JSON", file.display(), i + 1))?;
        if let Some(r) = v.get("result") {
            result = Some(r.clone());
            continue;
        }
        let e: RecordEntry = serde_json::from_value(v)
            .with_context(|| format!("{}:{}: not a record entry", file.display(), i + 1))?;
        if ui.ui {
            entries.push(e.clone());
        }
        match e {
            RecordEntry::Event { event } => println!("{}", event.describe(d)),
            RecordEntry::Tree {
                robot, version, tree, ..
            } => {
                versions += 1;
                trees.insert(robot, (version, tree));
            }
            RecordEntry::Message { .. } => messages += 1,
            RecordEntry::Ticked { .. } => {}
        }
    }
    println!("\n== final trees ==");
    for r in &d.robots {
        let (version, tree) = trees
            .get(&r.name)
            .cloned()
            .unwrap_or((0, hbt_protocol::Tree::new().snapshot()));
        println!(
            "{} (version {version}, {}):",
            r.name,
            hbt::report::count(tree.len() as u64, "node", "nodes")
        );
        for line in hbt_protocol::render::tree_text(&tree, d).lines() {
            println!("  {line}");
        }
    }
    let result = result
        .ok_or_else(|| anyhow::anyhow!("{}: the record has no result line (cut short?)", file.display()))?;
    println!(
        "\n== summary ==\n{}: {}",
        if result["success"] == true {
            "SUCCESS"
        } else {
            "FAILURE"
        },
        result["reason"].as_str().unwrap_or("")
    );
    println!("{messages} messages and {versions} tree versions recorded");
    if ui.ui {
        let mut view = hbt::ui::View::new(&scn.name, d);
        for e in &entries {
            view.add_entry(d, e);
        }
        view.done = true;
        view.result = result["reason"].as_str().map(String::from);
        let server = hbt::ui::Ui::start(view, ui.ui_port)
            .with_context(|| format!("cannot serve the view on 127.0.0.1:{}", ui.ui_port))?;
        println!("view: {}", server.url);
        use std::io::Write;
        let _ = std::io::stdout().flush();
        ui.linger(rt);
    }
    Ok(result["success"] == true)
}
