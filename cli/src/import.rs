//! `hbt import`: another benchmark's tasks as hbt scenarios.

use clap::Subcommand;
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum ImportCommand {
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
    /// BEHAVIOR-1K activities (the `bddl` package's problem0.bddl files) ->
    /// hbt scenario files for one of the paper's teams or BEHAVIOR's own
    /// robot (+ the robot kinds).
    Bddl {
        /// Activity names (`bag_groceries`) or paths of .bddl files.
        #[arg(required = true)]
        activities: Vec<String>,
        /// The `bddl` package's folder (holding activity_definitions/ and
        /// generated_data/): `python3 -c 'import bddl, os; print(os.path.dirname(bddl.__file__))'`.
        #[arg(long, env = "HBT_BDDL")]
        bddl: PathBuf,
        /// S1 (a quadruped), S2 (+ a drone), S3 (+ an arm), B (BEHAVIOR's
        /// mobile manipulator: cleaning, cooking, filling, switching, folding)
        /// or B+S3 (the manipulator with the paper's three).
        #[arg(long, default_value = "S3")]
        team: hbt_bench::behavior::Team,
        /// The folder to write to.
        #[arg(long)]
        out: PathBuf,
    },
}

pub fn import(what: ImportCommand) -> anyhow::Result<bool> {
    let (file, task, out) = match what {
        ImportCommand::Coherent { file, task, out } => (file, task, out),
        ImportCommand::Bddl {
            activities,
            bddl,
            team,
            out,
        } => return import_bddl(&activities, &bddl, team, &out),
    };
    let hbt_bench::coherent::Imported { written, failed } = hbt_bench::coherent::import(&file, &task, &out)?;
    for f in &written {
        println!("wrote {}", f.display());
    }
    for (_, e) in &failed {
        eprintln!("hbt: not converted: {e}");
    }
    Ok(failed.is_empty())
}

fn import_bddl(
    activities: &[String],
    bddl: &std::path::Path,
    team: hbt_bench::behavior::Team,
    out: &std::path::Path,
) -> anyhow::Result<bool> {
    use anyhow::Context;
    use hbt_bench::behavior::{ActivityError, Knowledge, activity_dir, convert, read_problem};
    let dir = activity_dir(bddl);
    let kb = Knowledge::read(&Knowledge::beside(&dir))?;
    let robots = out.join("robots");
    std::fs::create_dir_all(&robots).with_context(|| format!("creating {}", robots.display()))?;
    for (kind, text) in hbt_deploy::builtin::KINDS {
        let f = robots.join(format!("{kind}.toml"));
        std::fs::write(&f, text).with_context(|| format!("writing {}", f.display()))?;
    }
    let mut all_ok = true;
    for a in activities {
        let path = if a.ends_with(".bddl") {
            PathBuf::from(a)
        } else {
            let p = dir.join(a).join("problem0.bddl");
            if !p.is_file() {
                anyhow::bail!("no activity `{a}` in {} (no {})", dir.display(), p.display());
            }
            p
        };
        let problem = read_problem(&path)?;
        match convert(&problem, &kb, team, Some("robots")) {
            Ok(c) => {
                let f = out.join(format!("{}-{}.toml", team.scenario(), c.activity));
                std::fs::write(&f, &c.text).with_context(|| format!("writing {}", f.display()))?;
                // What we wrote must load; say so now rather than at the first run.
                hbt_protocol::load::load_scenario(&f, hbt_protocol::load::LoadOptions::default()).map_err(
                    |error| ActivityError::Load {
                        activity: c.activity.clone(),
                        error,
                    },
                )?;
                println!("wrote {}", f.display());
                for n in &c.notes {
                    println!("  {n}");
                }
            }
            Err(e) => {
                all_ok = false;
                eprintln!("hbt: not expressible: {e}");
            }
        }
    }
    Ok(all_ok)
}
