//! `hbt run`: a mission, every role its own process (or `--in-process`), with
//! the web view, records and exports.

use super::args::{LlmArgs, UiArgs};
use anyhow::Context;
use clap::Args;
use hbt_deploy::mission::{MissionOptions, MissionResult};
use hbt_deploy::net::LaunchOptions;
use hbt_protocol::Scenario;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

/// `hbt run`'s options.
#[derive(Args)]
pub struct RunArgs {
    /// A scenario file, or a built-in scenario (cafe, apple_handover, rooftop_parcel).
    pub scenario: String,
    /// Run every role in this process instead, messages passed in memory.
    #[arg(long)]
    pub in_process: bool,
    /// Seed of the randomized initial positions and failures.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Override the scenario's tick bound.
    #[arg(long)]
    pub max_ticks: Option<u32>,
    /// Print the summary as one JSON object on the last line of stdout.
    #[arg(long)]
    pub json: bool,
    /// Print only the final report (and the JSON line).
    #[arg(long, short)]
    pub quiet: bool,
    /// How long a process may stay silent before that is an error.
    #[arg(long, default_value_t = 10_000)]
    pub timeout_ms: u64,
    /// Free-running clock (for real robots): tick every `--tick-ms`, wait for nobody.
    #[arg(long, conflicts_with = "in_process")]
    pub realtime: bool,
    /// The tick period with `--realtime`.
    #[arg(long, default_value_t = 100)]
    pub tick_ms: u64,
    /// Write the final trees here: trees.xml (BehaviorTree.CPP v4, every
    /// robot), and <robot>.dot and <robot>.mmd (Graphviz, Mermaid).
    #[arg(long)]
    pub export: Option<PathBuf>,
    /// Save a record of the run here (record.jsonl: every message with its
    /// tick, every tree version, and in-process every event too), and
    /// each robot's final tree as <robot>.svg.
    #[arg(long)]
    pub record: Option<PathBuf>,
    #[command(flatten)]
    pub llm: LlmArgs,
    /// The task as a sentence: the LLM turns it into goal conditions
    /// (checked against the scenario's predicates and objects), which
    /// replace the scenario's goal.
    #[arg(long)]
    pub instruction: Option<String>,
    /// The web view (in-process: a tick every --tick-ms).
    #[command(flatten)]
    pub ui: UiArgs,
    /// Lock-step: each tick lasts at least this long (robots on executors
    /// act in real time: give their actions ticks to take).
    #[arg(long, default_value_t = 0)]
    pub pace_ms: u64,
    /// Robots whose own executor runs their actions, and the command that
    /// starts it: `rover='python3 rover.py'`, or `arm,rover=CMD` for one
    /// process that runs both (repeatable). Their agents use `--adapter
    /// exec`; the command finds the mission in HBT_CONNECT, HBT_MISSION,
    /// HBT_ROBOTS and HBT_SEED.
    #[arg(long, value_name = "ROBOTS=COMMAND", conflicts_with = "in_process")]
    pub executor: Vec<hbt_deploy::net::ExecutorLaunch>,
    /// No simulated world: `hbt mission` keeps the clock and the team's view
    /// from what the executors perceive (every robot needs --executor).
    #[arg(long, requires = "executor")]
    pub no_sim: bool,
    /// How long an executor may say nothing about a running action before
    /// the action fails.
    #[arg(long, default_value_t = 3_000)]
    pub exec_timeout_ms: u64,
    /// Alex and the sim journal the mission here (alex-<mission>.journal,
    /// sim-<mission>.journal, each change synced to disk), as `hbt
    /// coordinator --state-dir` and `hbt sim --state-dir` do.
    #[arg(long, conflicts_with = "in_process")]
    pub state_dir: Option<PathBuf>,
    /// TLS on every link, a password per role made for this run, and access
    /// rules that give each role only its own keys (as
    /// deploy/config/secure/ sets up by hand). The certificates are made
    /// for the run unless --certs names them.
    #[arg(long, conflicts_with = "in_process")]
    pub secure: bool,
    /// A mesh of N Zenoh routers on loopback instead of one: the
    /// launcher's own router and N - 1 `hbt router` processes, each
    /// dialling every one before it; the sim and Alex on the first, the
    /// robots spread over the others, each with the rest as fallbacks.
    /// With --secure: N routers in the launcher, QUIC only, a password per
    /// role, the mission's rules and the routers authenticated to each
    /// other (certificates made for the run).
    #[arg(long, value_name = "N", conflicts_with = "in_process")]
    pub mesh: Option<usize>,
    /// With --mesh: each router dials only the one before it (a line).
    #[arg(long, requires = "mesh")]
    pub mesh_line: bool,
    /// With --mesh: kill the second router (the first robots' own) this
    /// many ms after the roles start; its robots dial the next router.
    #[arg(long, value_name = "MS", requires = "mesh")]
    pub kill_router_after_ms: Option<u64>,
    /// With --secure: a folder with ca.pem, router.pem and router.key (the
    /// router's certificate must name 127.0.0.1).
    #[arg(long, requires = "secure")]
    pub certs: Option<PathBuf>,
    /// With --mesh and --certs: the common name of the routers'
    /// certificate, by which each router knows the others that dial it.
    #[arg(
        long,
        value_name = "CN",
        requires = "certs",
        requires = "mesh",
        default_value = "localhost"
    )]
    pub mesh_cert_name: String,
}

/// `hbt run`: the options checked, the scenario loaded, the mission run.
pub fn command(a: RunArgs, rt: &tokio::runtime::Runtime) -> anyhow::Result<bool> {
    let llm = a.llm.options(a.instruction.as_ref())?;
    let mut scn = Arc::new(hbt_deploy::builtin::load(&a.scenario)?);
    // One process per role: the launcher asks the model for the goal once
    // and hands it to every role (`--goal`); in process the team does.
    let goal = match (&llm, a.in_process) {
        (Some(o), false) if o.instruction.is_some() => {
            scn = hbt_deploy::in_process::reasoner_for(&scn, a.seed, Some(o))?.scenario;
            Some(scn.goal.iter().map(|g| scn.domain.fmt_lit(g)).collect())
        }
        _ => None,
    };
    let launch = LaunchOptions {
        goal,
        scenario_arg: a.scenario,
        seed: a.seed,
        max_ticks: a.max_ticks,
        verbose: !a.quiet,
        timeout: Duration::from_millis(a.timeout_ms),
        exe: None,
        realtime: a.realtime.then(|| Duration::from_millis(a.tick_ms)),
        coordinator_args: {
            let mut args = a.llm.child_args();
            if let Some(dir) = &a.state_dir {
                args.extend(["--state-dir".to_string(), dir.display().to_string()]);
            }
            args
        },
        sim_args: a
            .state_dir
            .iter()
            .flat_map(|dir| ["--state-dir".to_string(), dir.display().to_string()])
            .collect(),
        record: a.record.is_some(),
        view: None,
        pace: Duration::from_millis(a.pace_ms),
        executors: a.executor,
        no_sim: a.no_sim,
        exec_timeout: Duration::from_millis(a.exec_timeout_ms),
        secure: a.secure.then_some(hbt_deploy::net::SecureLaunch {
            certs: a.certs,
            mesh_cert_name: Some(a.mesh_cert_name),
        }),
        router: None,
        mesh_routers: Vec::new(),
        mesh: a.mesh.map(|routers| hbt_deploy::net::Mesh {
            routers,
            line: a.mesh_line,
            kill_after: a.kill_router_after_ms.map(Duration::from_millis),
        }),
        credentials: None,
    };
    let out = RunOutput {
        in_process: a.in_process,
        json: a.json,
        quiet: a.quiet,
        export: a.export,
        record: a.record,
        llm,
        ui: a.ui,
        tick_ms: a.tick_ms,
    };
    rt.block_on(run(scn, &launch, out))
}

/// What `hbt run` does with a mission besides running it.
pub struct RunOutput {
    pub in_process: bool,
    pub json: bool,
    pub quiet: bool,
    pub export: Option<PathBuf>,
    pub record: Option<PathBuf>,
    pub llm: Option<hbt_deploy::mission::LlmOptions>,
    pub ui: UiArgs,
    /// With the view: the pace of the in-process run.
    pub tick_ms: u64,
}

pub async fn run(scn: Arc<Scenario>, launch: &LaunchOptions, out: RunOutput) -> anyhow::Result<bool> {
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
        let drawn = hbt_deploy::mission::drawn(&scn, launch.seed);
        if !drawn.is_empty() && !launch.no_sim {
            println!("drawn by seed {}: {}", launch.seed, drawn.join(", "));
        }
        let mut mode = if in_process {
            "in-process".to_string()
        } else {
            "one process per role over Zenoh".to_string()
        };
        for x in &launch.executors {
            mode += &format!("; {} on an executor ({})", x.robots.join(", "), x.command);
        }
        if launch.no_sim {
            mode += "; no sim (hbt mission keeps the clock and the team's view)";
        }
        if launch.secure.is_some() {
            mode += "; TLS, a password per role, access rules";
        }
        println!("mode: {mode}");
    }
    let mut ui_server: Option<hbt_deploy::ui::Ui> = if ui.ui {
        let s = hbt_deploy::ui::Ui::start(hbt_deploy::ui::View::new(&scn.name, &d), ui.ui_port)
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
        let r = hbt_deploy::mission::run_in_process_observed(
            scn.clone(),
            &opts,
            // The driver logs every event (hbt_deploy::log; `--quiet` hides them).
            &mut |e| {
                if let Some(v) = &view {
                    v.lock().expect("view").add_event(&d, e);
                }
            },
            &mut |e| {
                if let Some(v) = &view {
                    v.lock().expect("view").add_entry(&d, e);
                    if let hbt_deploy::record::RecordEntry::Message { tick, .. } = e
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
            s.view.lock().expect("view").finish(&r.reason, r.ticks);
        }
        ui_server = server;
        r
    } else {
        let mut launch = launch.clone();
        launch.view = ui_server.as_ref().map(|s| s.view.clone());
        let r = hbt_deploy::net::run_distributed(scn.clone(), &launch).await?;
        if let Some(s) = &ui_server {
            s.view.lock().expect("view").finish(&r.reason, r.ticks);
        }
        r
    };
    print!("{}", hbt_deploy::report::final_report(&result, &d));
    if let Some(dir) = record {
        let header = hbt_deploy::record::RecordHeader {
            scenario: launch.scenario_arg.clone(),
            seed: launch.seed,
        };
        let file = hbt_deploy::record::write(&dir, &header, &result)?;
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
            result.peak_rss_mb = hbt_deploy::timing::peak_rss_mb();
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
