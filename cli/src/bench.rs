//! `hbt bench`: the paper's experiment, COHERENT's tasks, teams at scale.

use super::args::LlmArgs;
use anyhow::Context;
use clap::{Args, Subcommand, ValueEnum};
use hbt_bench::Method;
use std::path::PathBuf;
use std::time::Duration;

/// The methods `hbt bench coherent` runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum CoherentMethod {
    Hbt,
    Optimal,
}

/// `hbt bench paper`'s options.
#[derive(Args)]
pub struct PaperArgs {
    /// Comma-separated.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "hbt,optimal,mcts,llm-mcts,hbt-llm"
    )]
    pub methods: Vec<Method>,
    #[arg(long, default_value_t = 5)]
    pub trials: u32,
    /// Only these tasks (e.g. T1,T7), in every scenario.
    #[arg(long, value_delimiter = ',')]
    pub tasks: Vec<String>,
    /// Suite files instead of the built-in S1-S3 (repeatable).
    #[arg(long)]
    pub suite: Vec<PathBuf>,
    /// Write records.json, summary.json, records.csv, chart.svg, index.html
    /// and the final trees (trees/*.svg) here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Add scripted disturbances (hbt only): a placed object moved back, a
    /// container closed again, actions failing with p = 0.1.
    #[arg(long)]
    pub disturb: bool,
    #[command(flatten)]
    pub mcts: MctsArgs,
    /// Run hbt's tasks as `hbt run` does by default, every role its own process.
    #[arg(long)]
    pub distributed: bool,
    /// The model of the hbt-llm and llm-mcts methods; `--llm-record` and
    /// `--llm-replay` name folders, one transcript per run.
    #[command(flatten)]
    pub llm: LlmArgs,
}

/// `hbt bench scale`'s options.
#[derive(Args)]
pub struct ScaleArgs {
    /// Warehouse sizes as robots x items, comma-separated (default
    /// 1x10,3x10,10x30,30x100,100x500 when no --depots are given).
    #[arg(long)]
    pub sizes: Option<String>,
    /// Staged depots as stations/quadrupeds/drones/items, comma-separated
    /// (e.g. 5/10/5/40,10/30/10/150): each station's arm puts away what
    /// quadrupeds fetch from shelves and drones land on its table.
    #[arg(long)]
    pub depots: Option<String>,
    /// Packing stations, each with an arm that alone reaches its high bin
    /// (every 5th item goes there, so robots need the arms' help).
    #[arg(long, default_value_t = 0)]
    pub arms: u32,
    /// Seed of the generated layouts.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Also run one process per role, for teams up to this many robots.
    #[arg(long, default_value_t = 30)]
    pub distributed_up_to: u32,
    /// Each distributed run again on a mesh of N routers (`hbt run --mesh
    /// N`): one router against the mesh, the same run.
    #[arg(long, value_name = "N")]
    pub mesh: Option<usize>,
    /// A run that takes longer (seconds) is ended and counted as failed.
    #[arg(long, default_value_t = 600)]
    pub timeout_s: u64,
    /// Write the scenarios (scenarios/*.toml), scale.json, scale.csv and the
    /// plots (makespan.svg, tick_time.svg) here; without it the scenarios go
    /// to a temporary folder.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// `hbt bench soak`'s options.
#[derive(Args)]
pub struct SoakArgs {
    /// A scenario file, or a built-in scenario.
    #[arg(default_value = "cafe")]
    pub scenario: String,
    /// Missions to run, one after another.
    #[arg(long, default_value_t = 1000)]
    pub missions: u32,
    /// Sample memory and file descriptors after every this many missions.
    #[arg(long, default_value_t = 50)]
    pub every: u32,
    /// How long a role may stay silent before its mission fails.
    #[arg(long, default_value_t = 10_000)]
    pub timeout_ms: u64,
    /// Write soak.json and soak.csv here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Give each mission a router of its own instead (to tell the shared
    /// router's growth from the launcher's).
    #[arg(long)]
    pub router_per_mission: bool,
    /// The long-lived routers as a mesh of N (each dialling every one
    /// before it): the sim and Alex on the first, the robots spread over
    /// the others.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub mesh: usize,
    /// Missions at a time, each with its own id.
    #[arg(long, default_value_t = 1)]
    pub concurrent: u32,
    /// The routers take QUIC (TLS) only, a password per role, and rules
    /// per mission: each of the missions at a time has an id (s0, s1, ...)
    /// and users of its own, and the first one's credentials watch that
    /// nothing of the others reaches them (certificates and passwords made
    /// for the run, removed after it).
    #[arg(long, conflicts_with = "router_per_mission")]
    pub secure: bool,
}

#[derive(Args)]
pub struct FailoverArgs {
    /// A scenario file, or a built-in scenario.
    #[arg(default_value = "cafe")]
    pub scenario: String,
    /// Runs, each with the router killed at its own seeded moment.
    #[arg(long, default_value_t = 20)]
    pub runs: u32,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Routers in the mesh (at least 3).
    #[arg(long, default_value_t = 3)]
    pub routers: usize,
    /// Each tick lasts at least this long, so that the kill lands mid-mission.
    #[arg(long, default_value_t = 300)]
    pub pace_ms: u64,
    #[arg(long, default_value_t = 20_000)]
    pub timeout_ms: u64,
    /// A secure mesh (`hbt run --mesh N --secure`): QUIC, a password per
    /// role, the mission's rules; the router is closed in the launcher.
    #[arg(long)]
    pub secure: bool,
    /// Write failover.json here.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Subcommand)]
pub enum BenchCommand {
    /// Many missions in a row against one Zenoh router (every role its own
    /// process): the long-lived process's memory and open files, sampled.
    Soak(SoakArgs),
    /// A mission on a mesh of routers with one router killed mid-mission,
    /// run after run: how many succeed, and with the same actions at the
    /// same ticks as in process.
    Failover(FailoverArgs),
    /// Teams from 1 to 100 robots on generated warehouses: makespan against
    /// a lower bound, planning time, time per tick, memory, traffic.
    Scale(ScaleArgs),
    /// The paper's experiment: S1-S3, 20 tasks each, seeded trials, per method.
    Paper(PaperArgs),
    /// BEHAVIOR-1K's activities (the `bddl` package) for the paper's three
    /// teams: hbt and the optimum on every expressible one, MCTS on a sample.
    Behavior(crate::bench_behavior::BehaviorArgs),
    /// COHERENT's tasks (a task file such as env0.json from COHERENT's repository):
    /// hbt and the optimum against each task's ground truth.
    Coherent {
        /// COHERENT task files (JSON).
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Comma-separated.
        #[arg(long, value_enum, value_delimiter = ',', default_value = "hbt,optimal")]
        methods: Vec<CoherentMethod>,
        /// Only these task ids.
        #[arg(long, value_delimiter = ',')]
        tasks: Vec<u32>,
        /// States the optimal search may expand per task.
        #[arg(long, default_value_t = hbt_bench::coherent::OPTIMAL_BUDGET)]
        optimal_budget: usize,
        /// Write records.json and summary.json here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Seeded random worlds (rooms and doors, tables high and low,
    /// containers open and closed, 1-6 robots of COHERENT's kinds, 1-8
    /// goals): hbt against the optimal ticks on each; every world at fault
    /// is printed and written as a task file and a scenario.
    Random(RandomArgs),
    /// Your own scenario files (or suites): hbt and, with `--methods`, the
    /// optimum and MCTS on each, with the paper bench's tables, chart and
    /// report
    Scenarios(ScenariosArgs),
    /// Instructions to goals: a model reads each task's instruction
    /// (COHERENT's `goal_instruction`, a suite task's description) and names
    /// the goal; scored against the task's goal (exact, precision, recall,
    /// F1), then hbt's mission to that goal is checked against the true one
    Instructions(InstructionsArgs),
}

/// `hbt bench instructions`'s options.
#[derive(Args)]
pub struct InstructionsArgs {
    /// COHERENT task files (JSON), suites (TOML, `[[task]]` entries), or the
    /// built-in suites `s1`, `s2`, `s3` (the paper's: each task's
    /// description is its instruction)
    #[arg(required = true)]
    pub files: Vec<String>,
    /// Only the first N tasks of each file
    #[arg(long)]
    pub limit: Option<usize>,
    /// The seed of each mission (a scenario's `[[randomize]]` draws)
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Write records.json and summary.json here
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub llm: LlmArgs,
}

/// MCTS's options, shared by the benches that run it.
#[derive(Args, Clone, Copy)]
pub struct MctsArgs {
    /// MCTS rollouts per decision step.
    #[arg(long, default_value_t = 500)]
    pub rollouts: u32,
    /// MCTS maximum search depth.
    #[arg(long, default_value_t = 20)]
    pub depth: u32,
}

impl MctsArgs {
    pub fn config(self) -> hbt_baselines::MctsConfig {
        hbt_baselines::MctsConfig {
            rollouts: self.rollouts,
            depth: self.depth,
            ..Default::default()
        }
    }
}

/// `hbt bench scenarios`'s options.
#[derive(Args)]
pub struct ScenariosArgs {
    /// Scenario files as `hbt run` takes them, or suites (`[[task]]`
    /// entries: every task is run)
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Methods to run (the optimum and MCTS compare; hbt-llm needs --llm)
    #[arg(long, value_enum, value_delimiter = ',', default_value = "hbt")]
    pub methods: Vec<Method>,
    /// Seeded trials per scenario and method (a scenario's `[[randomize]]`
    /// draws and disturbances differ per trial)
    #[arg(long, default_value_t = 1)]
    pub trials: u32,
    /// States the optimal search may expand per measure; past it the cell
    /// shows the lower bound proved (`>=`)
    #[arg(long, default_value_t = hbt_baselines::MAX_EXPANSIONS)]
    pub optimal_budget: usize,
    #[command(flatten)]
    pub mcts: MctsArgs,
    /// Run hbt with every role its own process over Zenoh
    #[arg(long)]
    pub distributed: bool,
    /// Write records.json, summary.json, records.csv, chart.svg, index.html
    /// and the trees here
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub llm: LlmArgs,
}

/// `hbt bench random`'s options.
#[derive(Args)]
pub struct RandomArgs {
    /// How many worlds.
    #[arg(long, default_value_t = 200)]
    pub worlds: u32,
    /// The first world's seed; world i has seed + i.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Run these worlds instead of drawing (a name as a report gives it:
    /// `random_r2_d1_q0_a1_o4_g3_s7013`); repeatable.
    #[arg(long = "world", value_name = "NAME")]
    pub world: Vec<String>,
    #[arg(long, default_value_t = 6)]
    pub max_robots: u32,
    #[arg(long, default_value_t = 8)]
    pub max_goals: u32,
    /// States the optimal tick search may expand per world.
    #[arg(long, default_value_t = 20_000)]
    pub optimal_budget: usize,
    /// A world where hbt takes more ticks than this times the optimum's is
    /// at fault.
    #[arg(long, default_value_t = 1.5)]
    pub max_ratio: f64,
    /// Write checks.json and every world at fault (<world>.json, the COHERENT
    /// task; <world>.toml, the scenario) here.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn bench(what: BenchCommand) -> anyhow::Result<bool> {
    use hbt_bench::{BenchOptions, output, run_paper};
    let PaperArgs {
        methods,
        trials,
        tasks,
        suite,
        out,
        disturb,
        mcts,
        distributed,
        llm,
    } = match what {
        BenchCommand::Paper(a) => a,
        BenchCommand::Scale(a) => return bench_scale(a),
        BenchCommand::Soak(a) => return bench_soak(a),
        BenchCommand::Failover(a) => return bench_failover(a),
        BenchCommand::Behavior(a) => return crate::bench_behavior::bench_behavior(a),
        BenchCommand::Coherent {
            files,
            methods,
            tasks,
            optimal_budget,
            out,
        } => return bench_coherent(files, &methods, tasks, optimal_budget, out),
        BenchCommand::Random(a) => return bench_random(a),
        BenchCommand::Scenarios(a) => return bench_scenarios(a),
        BenchCommand::Instructions(a) => return bench_instructions(a),
    };
    let suites = if suite.is_empty() {
        hbt_deploy::builtin::paper_suites()?
    } else {
        suite
            .iter()
            .map(|p| hbt_protocol::load::load_suite(p, hbt_deploy::builtin::options()))
            .collect::<Result<Vec<_>, _>>()?
    };
    let opts = BenchOptions {
        methods,
        trials,
        mcts: mcts.config(),
        disturb,
        tasks,
        distributed: if distributed {
            Some(std::env::current_exe()?)
        } else {
            None
        },
        llm: llm.bench_options()?,
        optimal_budget: hbt_baselines::MAX_EXPANSIONS,
    };
    let t0 = std::time::Instant::now();
    let mut bar = Progress::default();
    let records = run_paper(&suites, &opts, &mut |done, total, r| {
        bar.report_run(done, total, r)
    });
    bar.finish();
    eprintln!("{} runs in {:.1} s", records.len(), t0.elapsed().as_secs_f64());
    let summary = output::summarize(&records);
    println!("{}", output::table_iv(&records));
    println!("{}", output::table_iii(&summary));
    if let Some(dir) = out {
        write_report(&dir, &records, &summary, &output::table_iv(&records))?;
    }
    Ok(true)
}

/// Writes a paper-style bench's records, summary, CSV, chart, trees and
/// HTML report (with `table`, its per-task table) to `dir`.
fn write_report(
    dir: &std::path::Path,
    records: &[hbt_bench::PaperRun],
    summary: &[hbt_bench::output::Summary],
    table: &str,
) -> anyhow::Result<()> {
    use hbt_bench::output;
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let write = |name: &str, text: String| {
        std::fs::write(dir.join(name), text)
            .with_context(|| format!("cannot write {}", dir.join(name).display()))
    };
    write("records.json", serde_json::to_string_pretty(records)?)?;
    write("summary.json", serde_json::to_string_pretty(summary)?)?;
    write("records.csv", output::csv(records))?;
    write("chart.svg", output::svg(summary))?;
    let mut trees = Vec::new();
    let tree_dir = dir.join("trees");
    for r in records.iter().filter(|r| !r.tree_svgs.is_empty()) {
        std::fs::create_dir_all(&tree_dir)
            .with_context(|| format!("cannot create {}", tree_dir.display()))?;
        for (robot, svg) in &r.tree_svgs {
            // A task may be named by its path ("B/cook_a_ham"): one file
            // name per picture, whatever the names hold.
            let name = file_name(&format!(
                "{}_{}_{}_{robot}.svg",
                r.scenario,
                r.task,
                r.method.name()
            ));
            std::fs::write(tree_dir.join(&name), svg)
                .with_context(|| format!("cannot write {}", tree_dir.join(&name).display()))?;
            trees.push(name);
        }
    }
    write(
        "index.html",
        output::html_report(&output::table_iii(summary), table, &trees),
    )?;
    println!(
        "wrote records.json, summary.json, records.csv, chart.svg, index.html and {} tree pictures to {}",
        trees.len(),
        dir.display()
    );
    Ok(())
}

/// `hbt bench scenarios`: the paper bench's runs on a user's files, every
/// scenario a task of one suite named `scenarios` (Table III's summary is
/// over all of them; the per-file table has a row each).
fn bench_scenarios(a: ScenariosArgs) -> anyhow::Result<bool> {
    use hbt_bench::{BenchOptions, output, run_paper};
    let mut tasks = Vec::new();
    for f in &a.files {
        for mut s in hbt_protocol::load::load_scenarios(f, hbt_deploy::builtin::options())? {
            // Two files may hold scenarios of one name: the file tells them apart.
            if tasks
                .iter()
                .any(|t: &hbt_protocol::Scenario| t.name == format!("scenarios/{}", s.name))
            {
                s.name = format!("{} ({})", s.name, f.display());
            }
            s.name = format!("scenarios/{}", s.name);
            tasks.push(s);
        }
    }
    let opts = BenchOptions {
        methods: a.methods,
        trials: a.trials,
        mcts: a.mcts.config(),
        disturb: false,
        tasks: Vec::new(),
        distributed: if a.distributed {
            Some(std::env::current_exe()?)
        } else {
            None
        },
        llm: a.llm.bench_options()?,
        optimal_budget: a.optimal_budget,
    };
    let t0 = std::time::Instant::now();
    let mut bar = Progress::default();
    let records = run_paper(&[tasks], &opts, &mut |done, total, r| {
        bar.report_run(done, total, r)
    });
    bar.finish();
    eprintln!("{} runs in {:.1} s", records.len(), t0.elapsed().as_secs_f64());
    let summary = output::summarize(&records);
    let table = output::table_by_task(&records);
    println!("{table}");
    println!("{}", output::table_iii(&summary));
    if let Some(dir) = a.out {
        write_report(&dir, &records, &summary, &table)?;
    }
    Ok(true)
}

fn bench_scale(a: ScaleArgs) -> anyhow::Result<bool> {
    use hbt_bench::scale::{ScaleOptions, csv, parse_depots, parse_sizes, run_scale, svg_plot, table};
    let sizes = match (&a.sizes, &a.depots) {
        (Some(s), _) => parse_sizes(s).map_err(|e| anyhow::anyhow!("--sizes: {e}"))?,
        (None, Some(_)) => Vec::new(),
        (None, None) => hbt_bench::scale::DEFAULT_SIZES.to_vec(),
    };
    let depots = match &a.depots {
        Some(s) => parse_depots(s, a.seed).map_err(|e| anyhow::anyhow!("--depots: {e}"))?,
        None => Vec::new(),
    };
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
        depots,
        arms: a.arms,
        seed: a.seed,
        distributed_up_to: a.distributed_up_to,
        exe: std::env::current_exe()?,
        scenario_dir,
        timeout: Duration::from_secs(a.timeout_s),
        mesh: a.mesh,
    };
    let t0 = std::time::Instant::now();
    let mut bar = Progress::default();
    let records = run_scale(&opts, &mut |done, total, r| {
        bar.report(done, total, &format!("{} {:<12}", r.layout, r.mode.name()))
    })?;
    bar.finish();
    eprintln!("{} runs in {:.1} s", records.len(), t0.elapsed().as_secs_f64());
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

fn bench_failover(a: FailoverArgs) -> anyhow::Result<bool> {
    use hbt_bench::failover::{FailoverOptions, run_failover, table};
    let opts = FailoverOptions {
        scenario: a.scenario,
        runs: a.runs,
        seed: a.seed,
        routers: a.routers,
        pace: Duration::from_millis(a.pace_ms),
        timeout: Duration::from_millis(a.timeout_ms),
        exe: std::env::current_exe()?,
        secure: a.secure,
    };
    let rt = tokio::runtime::Runtime::new()?;
    let mut bar = Progress::default();
    let report = rt.block_on(run_failover(&opts, &mut |done, total| {
        bar.report(done as usize, total as usize, "runs")
    }))?;
    bar.finish();
    print!("{}", table(&report));
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let file = dir.join("failover.json");
        std::fs::write(&file, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("cannot write {}", file.display()))?;
        println!("wrote failover.json to {}", dir.display());
    }
    Ok(report.runs.iter().all(|r| r.success))
}

fn bench_soak(a: SoakArgs) -> anyhow::Result<bool> {
    use hbt_bench::soak::{SoakOptions, csv, run_soak, table};
    let opts = SoakOptions {
        scenario: a.scenario,
        missions: a.missions,
        every: a.every,
        timeout: Duration::from_millis(a.timeout_ms),
        exe: std::env::current_exe()?,
        router_per_mission: a.router_per_mission,
        mesh: a.mesh,
        concurrent: a.concurrent,
        secure: a.secure,
    };
    let rt = tokio::runtime::Runtime::new()?;
    let mut bar = Progress::default();
    let report = rt.block_on(run_soak(&opts, &mut |done, total| {
        bar.report(done as usize, total as usize, "missions")
    }))?;
    bar.finish();
    print!("{}", table(&report));
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let write = |name: &str, text: String| {
            std::fs::write(dir.join(name), text)
                .with_context(|| format!("cannot write {}", dir.join(name).display()))
        };
        write("soak.json", serde_json::to_string_pretty(&report)?)?;
        write("soak.csv", csv(&report)?)?;
        println!("wrote soak.json and soak.csv to {}", dir.display());
    }
    let isolated = report
        .isolation
        .as_ref()
        .is_none_or(|i| i.others_messages == 0 && i.own_reports > 0);
    Ok(report.failures.is_empty() && isolated)
}

/// A progress bar on stderr (indicatif: drawn only on a terminal, at most
/// 20 times a second), made at the first report, when the total is known.
#[derive(Default)]
pub struct Progress(Option<indicatif::ProgressBar>);

impl Progress {
    /// A paper-style run finished: its scenario, task, trial and method.
    pub fn report_run(&mut self, done: usize, total: usize, r: &hbt_bench::PaperRun) {
        let what = format!(
            "{}/{} trial {} {:<8}",
            r.scenario,
            r.task,
            r.trial,
            r.method.name()
        );
        self.report(done, total, &what);
    }

    pub fn report(&mut self, done: usize, total: usize, what: &str) {
        let bar = self.0.get_or_insert_with(|| {
            let bar = indicatif::ProgressBar::new(total as u64);
            if let Ok(style) = indicatif::ProgressStyle::with_template("[{bar:30}] {pos}/{len} {msg}") {
                bar.set_style(style.progress_chars("#  "));
            }
            bar
        });
        bar.set_position(done as u64);
        bar.set_message(what.to_string());
    }

    pub fn finish(&mut self) {
        if let Some(bar) = self.0.take() {
            bar.finish();
        }
    }
}

/// A fresh folder under the system's temporary directory.
pub fn tempfile_dir() -> anyhow::Result<PathBuf> {
    let d = std::env::temp_dir().join(format!("hbt-scale-{}", std::process::id()));
    std::fs::create_dir_all(&d).with_context(|| format!("cannot create {}", d.display()))?;
    Ok(d)
}

fn bench_coherent(
    files: Vec<PathBuf>,
    methods: &[CoherentMethod],
    tasks: Vec<u32>,
    optimal_budget: usize,
    out: Option<PathBuf>,
) -> anyhow::Result<bool> {
    use hbt_bench::coherent::{CoherentOptions, run_files, summarize, table};
    let mut opts = CoherentOptions {
        run_hbt: false,
        run_optimal: false,
        tasks,
        optimal_budget,
    };
    for m in methods {
        match m {
            CoherentMethod::Hbt => opts.run_hbt = true,
            CoherentMethod::Optimal => opts.run_optimal = true,
        }
    }
    let files = files
        .iter()
        .map(|f| {
            Ok((
                hbt_bench::coherent::file_stem(f),
                hbt_bench::coherent::read_tasks(f)?,
            ))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let t0 = std::time::Instant::now();
    let mut bar = Progress::default();
    let records = run_files(&files, &opts, &mut |done, total, r| {
        bar.report(done, total, &format!("{} task {:<4}", r.file, r.task_id))
    });
    bar.finish();
    eprintln!("{} tasks in {:.1} s", records.len(), t0.elapsed().as_secs_f64());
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

fn bench_random(a: RandomArgs) -> anyhow::Result<bool> {
    use hbt_bench::random_world::{WorldSpec, check, summary, write_world};
    let specs: Vec<WorldSpec> = if a.world.is_empty() {
        (0..a.worlds as u64)
            .map(|i| WorldSpec::draw(a.seed + i, a.max_robots, a.max_goals))
            .collect()
    } else {
        a.world
            .iter()
            .map(|n| {
                WorldSpec::parse(n).with_context(|| {
                    format!("--world {n}: not a world's name (random_r<rooms>_d<dogs>_q<drones>_a<arms>_o<objects>_g<goals>_s<seed>)")
                })
            })
            .collect::<anyhow::Result<_>>()?
    };
    let t0 = std::time::Instant::now();
    let mut bar = Progress::default();
    let checks = hbt_bench::parallel::run_parallel(
        &specs,
        hbt_bench::parallel::cores(),
        |spec| check(spec, a.optimal_budget),
        &mut |done, total, c: &hbt_bench::random_world::WorldCheck| bar.report(done, total, &c.world),
    );
    bar.finish();
    eprintln!("{} worlds in {:.1} s", checks.len(), t0.elapsed().as_secs_f64());
    let mut faults = 0;
    for (spec, c) in specs.iter().zip(&checks) {
        let fault = c.fault(a.max_ratio);
        faults += usize::from(fault.is_some());
        if let Some(why) = fault.or_else(|| c.undecided_failure()) {
            println!("{}: {why}", c.world);
            if let Some(dir) = &a.out {
                for f in write_world(spec, dir)? {
                    println!("  wrote {}", f.display());
                }
            }
        }
    }
    println!("{}", summary(&checks, a.max_ratio));
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let path = dir.join("checks.json");
        std::fs::write(&path, serde_json::to_string_pretty(&checks)?)
            .with_context(|| format!("cannot write {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(faults == 0)
}

/// `hbt bench instructions`: every task's instruction to the model, its
/// goal scored and run (see `hbt_bench::instructions`).
fn bench_instructions(a: InstructionsArgs) -> anyhow::Result<bool> {
    use hbt_bench::instructions::{SharedBackend, coherent_tasks, run_task, suite_tasks, summarize, table};
    let Some(mut llm) = a.llm.options(None)? else {
        anyhow::bail!(
            "hbt bench instructions needs a model: give --llm URL --llm-model M (or --llm-replay FILE)"
        );
    };
    // One transcript for the whole bench: a file, not a folder of runs.
    if let Some(dir) = &llm.record {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        llm.record = Some(dir.join("instructions.jsonl"));
    }
    if let Some(p) = &llm.replay
        && p.is_dir()
    {
        llm.replay = Some(p.join("instructions.jsonl"));
    }
    let mut tasks = Vec::new();
    for f in &a.files {
        let mut these = if let Some(i) = hbt_deploy::builtin::PAPER_SUITES.iter().position(|(n, _)| n == f) {
            suite_tasks(&hbt_deploy::builtin::paper_suites()?[i])
        } else if f.ends_with(".json") {
            let (ok, failed) = coherent_tasks(std::path::Path::new(f))?;
            for (name, why) in failed {
                eprintln!("{name}: not converted: {why}");
            }
            ok
        } else {
            let suite =
                hbt_protocol::load::load_suite(std::path::Path::new(f), hbt_deploy::builtin::options())?;
            suite_tasks(&suite)
        };
        if let Some(n) = a.limit {
            these.truncate(n);
        }
        tasks.extend(these);
    }
    let backend = SharedBackend(std::sync::Arc::new(std::sync::Mutex::new(llm.backend()?)));
    let t0 = std::time::Instant::now();
    let mut runs = Vec::new();
    for (i, t) in tasks.iter().enumerate() {
        let r = run_task(t, backend.clone(), a.seed);
        eprintln!(
            "[{}/{}] {}: {}",
            i + 1,
            tasks.len(),
            r.name,
            if r.invalid.is_some() {
                "no valid goal"
            } else if r.exact {
                "exact"
            } else {
                "not exact"
            }
        );
        runs.push(r);
    }
    eprintln!(
        "{} instructions in {:.1} s",
        runs.len(),
        t0.elapsed().as_secs_f64()
    );
    let summary = summarize(&runs);
    println!("{}", table(&runs, &summary));
    if let Some(dir) = a.out {
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let write = |name: &str, v: String| {
            let f = dir.join(name);
            std::fs::write(&f, v).with_context(|| format!("writing {}", f.display()))
        };
        write("records.json", serde_json::to_string_pretty(&runs)?)?;
        write("summary.json", serde_json::to_string_pretty(&summary)?)?;
        eprintln!("wrote records.json and summary.json to {}", dir.display());
    }
    Ok(true)
}

/// `name` with every character that is not a letter, digit, `.`, `-` or
/// `_` made a `_`, so that a scenario or task named with a `/` stays one
/// file in its folder.
fn file_name(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_') {
                c
            } else {
                '_'
            }
        })
        .collect()
}
