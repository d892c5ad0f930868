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
}

pub fn import(what: ImportCommand) -> anyhow::Result<bool> {
    let ImportCommand::Coherent { file, task, out } = what;
    let hbt_bench::coherent::Imported { written, failed } = hbt_bench::coherent::import(&file, &task, &out)?;
    for f in &written {
        println!("wrote {}", f.display());
    }
    for (_, e) in &failed {
        eprintln!("hbt: not converted: {e}");
    }
    Ok(failed.is_empty())
}
