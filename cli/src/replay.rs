//! `hbt replay DIR`: a recorded run shown again, running nothing.

use super::args::UiArgs;
use anyhow::Context;

/// Reads `DIR/record.jsonl` and prints the run again: its events in order,
/// every robot's last tree, the summary.
pub fn replay(dir: &std::path::Path, ui: &UiArgs, rt: &tokio::runtime::Runtime) -> anyhow::Result<bool> {
    use hbt_deploy::record::RecordEntry;
    let file = dir.join(hbt_deploy::record::RECORD_FILE);
    let record = hbt_deploy::record::read(&file)?;
    let scn = hbt_deploy::builtin::load(&record.header.scenario)?;
    let d = &scn.domain;
    println!("replay of {} (seed {})", scn.name, record.header.seed);
    let mut trees: std::collections::BTreeMap<String, (u64, hbt_protocol::Subtree)> = Default::default();
    let (mut messages, mut versions) = (0, 0);
    for e in &record.entries {
        match e {
            RecordEntry::Event { event } => println!("{}", event.describe(d)),
            RecordEntry::Tree {
                robot, version, tree, ..
            } => {
                versions += 1;
                trees.insert(robot.clone(), (*version, tree.clone()));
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
            hbt_deploy::report::count(tree.len() as u64, "node", "nodes")
        );
        for line in hbt_protocol::render::tree_text(&tree, d).lines() {
            println!("  {line}");
        }
    }
    let result = record
        .result
        .ok_or_else(|| anyhow::anyhow!("{}: the record has no result line (cut short?)", file.display()))?;
    println!(
        "\n== summary ==\n{}: {}",
        if result.success { "SUCCESS" } else { "FAILURE" },
        result.reason
    );
    println!("{messages} messages and {versions} tree versions recorded");
    if ui.ui {
        let mut view = hbt_deploy::ui::View::new(&scn.name, d);
        for e in &record.entries {
            view.add_entry(d, e);
        }
        view.finish(&result.reason, result.ticks);
        let server = hbt_deploy::ui::Ui::start(view, ui.ui_port)
            .with_context(|| format!("cannot serve the view on 127.0.0.1:{}", ui.ui_port))?;
        println!("view: {}", server.url);
        use std::io::Write;
        let _ = std::io::stdout().flush();
        ui.linger(rt);
    }
    Ok(result.success)
}
