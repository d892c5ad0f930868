//! The `hbt` command: one file per command, the flags as typed values
//! (`ValueEnum`s, not strings matched by hand).

mod args;
mod bench;
mod bench_behavior;
mod import;
mod reference;
mod replay;
mod role;
mod router;
mod run;
mod secure;
mod tree;

use args::UiArgs;
use bench::BenchCommand;
use clap::{CommandFactory, Parser, Subcommand};

use import::ImportCommand;
use secure::SecureCommand;
use std::path::PathBuf;
use std::process::ExitCode;
use tree::TreeCommand;

#[derive(Parser)]
#[command(
    name = "hbt",
    version,
    about = "Behavior trees that grow at run time, for teams of different robots"
)]
struct Cli {
    /// How log lines look: `human` (the line alone) or `json` (one object
    /// per line with its kind and fields; a mission event's `event` typed).
    #[arg(long, global = true, value_enum, env = "HBT_LOG_FORMAT", default_value_t = hbt_deploy::log::LogFormat::Human)]
    log_format: hbt_deploy::log::LogFormat,
    /// How many operators one estimate of the planner may value (a robot's
    /// extension, Alex's choice of helper, the order of preconditions ask
    /// for many): one that reaches it takes the best value found so far and
    /// logs a `decision_budget` event, instead of running on.
    #[arg(long, global = true, env = "HBT_DECISION_BUDGET", default_value_t = hbt_planning::DEFAULT_BUDGET, value_parser = clap::value_parser!(u64).range(1..))]
    decision_budget: u64,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a mission: the sim, Alex and one agent per robot, each its own process.
    Run(run::RunArgs),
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
    Sim(role::SimArgs),
    /// Run a mission's clock with no simulated world, for robots that
    /// perceive for themselves (every agent on `--adapter exec`): it keeps
    /// the team's view from what their executors perceive, decides presence
    /// from liveliness, checks the goal on the view and ends the mission.
    Mission(role::SimArgs),
    /// Run Alex, the coordinator, as its own process.
    Coordinator(role::CoordinatorArgs),
    /// Run one robot as its own process.
    Agent(role::AgentArgs),
    /// Run a Zenoh router for missions: alone, or one of a mesh of routers
    /// that dial each other (robots then connect to the nearest, with the
    /// others as their fallbacks).
    Router(router::RouterArgs),
    /// Print this command-line reference (every command and flag) as
    /// Markdown: the page docs/cli.md is this output.
    Reference,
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
        Command::Replay { .. }
            | Command::Tree { .. }
            | Command::Import { .. }
            | Command::Secure { .. }
            | Command::Reference
    );
    #[cfg(unix)]
    if for_a_reader {
        // SAFETY: setting a signal's disposition to its default before any
        // other thread exists has no preconditions.
        unsafe {
            libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        }
    }
    let format = cli.log_format;
    hbt_planning::set_default_budget(cli.decision_budget);
    let (role, quiet) = match &cli.command {
        Command::Sim(_) => ("sim".to_string(), false),
        Command::Mission(_) => ("mission".to_string(), false),
        Command::Coordinator(_) => ("alex".to_string(), false),
        Command::Agent(a) => (a.robot.clone(), false),
        Command::Router(_) => ("router".to_string(), false),
        Command::Run(a) => ("hbt".to_string(), a.quiet),
        // The benchmarks run many missions: their events would drown the tables.
        Command::Bench { .. } => ("hbt".to_string(), true),
        _ => ("hbt".to_string(), false),
    };
    hbt_deploy::log::init(format, &role, quiet);
    let rt = match tokio::runtime::Runtime::new() {
        Ok(rt) => rt,
        Err(e) => {
            hbt_deploy::log::error(&format!("cannot start the async runtime: {e}"));
            return ExitCode::from(2);
        }
    };
    // `hbt run --json` prints one JSON object whatever happens: on an error
    // too, so that a script reading stdout gets why rather than nothing.
    let json_run = matches!(&cli.command, Command::Run(a) if a.json);
    let outcome = match cli.command {
        Command::Run(args) => run::command(args, &rt),
        Command::Bench { what } => bench::bench(what),
        Command::Import { what } => import::import(what),
        Command::Tree { what } => tree::tree(what),
        Command::Secure { what } => secure::secure(what),
        Command::Replay { dir, ui } => replay::replay(&dir, &ui, &rt),
        Command::Sim(a) => role::sim(&rt, a, true),
        Command::Mission(a) => role::sim(&rt, a, false),
        Command::Coordinator(a) => role::coordinator(&rt, a),
        Command::Agent(a) => role::agent(&rt, a),
        Command::Router(a) => router::router(&rt, a),
        Command::Reference => {
            print!("{}", reference::markdown(Cli::command()));
            Ok(true)
        }
    };
    match outcome {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            let message = error_chain(&e);
            hbt_deploy::log::error(&message);
            if json_run {
                println!("{}", serde_json::json!({"success": false, "error": message}));
            }
            ExitCode::from(2)
        }
    }
}

/// The error and its causes, each once: a library error whose message
/// already quotes its source (`cannot read: No such file ...`) does not
/// have that source printed again after it, as anyhow's `{:#}` would.
fn error_chain(e: &anyhow::Error) -> String {
    let mut message = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if !message.contains(&text) {
            if !message.is_empty() {
                message.push_str(": ");
            }
            message.push_str(&text);
        }
    }
    message
}
