//! `hbt tree`: trees saved as BehaviorTree.CPP XML, shown or converted.

use anyhow::Context;
use clap::{Subcommand, ValueEnum};
use std::path::PathBuf;

/// What `hbt tree show` prints.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum TreeFormat {
    Text,
    Xml,
    Dot,
    Mermaid,
}

#[derive(Subcommand)]
pub enum TreeCommand {
    /// Read a BT.CPP v4 XML file and show or convert its trees
    /// (`hbt tree export` is the same, for converting).
    #[command(alias = "export")]
    Show {
        /// The XML file.
        file: PathBuf,
        /// The scenario the trees belong to (its names).
        #[arg(long)]
        scenario: String,
        #[arg(long, value_enum, default_value_t = TreeFormat::Text)]
        format: TreeFormat,
    },
}

pub fn tree(what: TreeCommand) -> anyhow::Result<bool> {
    use hbt_interchange::{from_btcpp_xml, to_btcpp_xml, to_dot, to_mermaid};
    let TreeCommand::Show {
        file,
        scenario,
        format,
    } = what;
    let scn = hbt_deploy::builtin::load(&scenario)?;
    let d = &scn.domain;
    let text = std::fs::read_to_string(&file).with_context(|| format!("cannot read {}", file.display()))?;
    let trees = from_btcpp_xml(&text, d).map_err(|e| anyhow::anyhow!("{}:{e}", file.display()))?;
    match format {
        TreeFormat::Text => {
            for (robot, t) in &trees {
                println!(
                    "{robot} ({}):",
                    hbt_deploy::report::count(t.len() as u64, "node", "nodes")
                );
                print!("{}", hbt_protocol::render::tree_text(t, d));
            }
        }
        TreeFormat::Xml => {
            let refs: Vec<(&str, &hbt_protocol::Subtree)> =
                trees.iter().map(|(r, t)| (r.as_str(), t)).collect();
            print!("{}", to_btcpp_xml(&refs, d));
        }
        TreeFormat::Dot => trees.iter().for_each(|(r, t)| print!("{}", to_dot(r, t, d))),
        TreeFormat::Mermaid => trees.iter().for_each(|(_, t)| print!("{}", to_mermaid(t, d))),
    }
    Ok(true)
}
