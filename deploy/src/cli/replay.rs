//! `hbt replay DIR`: a recorded run shown again, running nothing.

use super::args::UiArgs;
use anyhow::Context;

/// Reads `DIR/record.jsonl` and prints the run again: its events in order,
/// every robot's last tree, the summary.
pub fn replay(dir: &std::path::Path, ui: &UiArgs, rt: &tokio::runtime::Runtime) -> anyhow::Result<bool> {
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
