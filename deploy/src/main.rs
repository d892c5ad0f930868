//! The `hbt` command.

use anyhow::Context;
use clap::{Parser, Subcommand};
use hbt::mission::{MissionOptions, run_in_process};
use std::process::ExitCode;
use std::sync::Arc;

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
enum Command {
    /// Run a mission: the sim, Alex and one agent per robot.
    Run {
        /// A scenario file, or a built-in scenario (cafe, apple_handover, rooftop_parcel).
        scenario: String,
        /// Run every role in this process (today the only mode; the default
        /// becomes one process per role with the distributed runtime).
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
    },
}

/// Exit codes: 0 the mission succeeded, 1 it failed, 2 bad input.
fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Run {
            scenario,
            in_process: _,
            seed,
            max_ticks,
            json,
            quiet,
        } => {
            let scn = match hbt::builtin::load(&scenario) {
                Ok(s) => Arc::new(s),
                Err(e) => {
                    eprintln!("hbt: error: {e}");
                    return ExitCode::from(2);
                }
            };
            match run(scn, seed, max_ticks, json, quiet) {
                Ok(true) => ExitCode::SUCCESS,
                Ok(false) => ExitCode::from(1),
                Err(e) => {
                    eprintln!("hbt: error: {e:#}");
                    ExitCode::from(2)
                }
            }
        }
    }
}

fn run(
    scn: Arc<hbt_protocol::Scenario>,
    seed: u64,
    max_ticks: Option<u32>,
    json: bool,
    quiet: bool,
) -> anyhow::Result<bool> {
    let d = scn.domain.clone();
    if !quiet {
        println!("hbt: scenario {} (seed {seed}): {}", scn.name, scn.description);
        let robots: Vec<String> = d
            .robots
            .iter()
            .map(|r| format!("{} ({})", r.name, d.kinds[r.kind].name))
            .collect();
        println!("robots: {}", robots.join(", "));
        let goal: Vec<String> = scn.goal.iter().map(|g| d.fmt_lit(g)).collect();
        println!("goal: {}", goal.join(", "));
    }
    let opts = MissionOptions { seed, max_ticks };
    let result = run_in_process(scn.clone(), &opts, &mut |e| {
        if !quiet {
            println!("{}", e.describe(&d));
        }
    })
    .with_context(|| format!("cannot plan for {}", scn.source.display()))?;
    print!("{}", hbt::report::final_report(&result, &d));
    if json {
        println!("{}", serde_json::to_string(&result)?);
    }
    Ok(result.success)
}
