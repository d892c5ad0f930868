//! Graphviz DOT and Mermaid: pictures of a tree. Composites are boxes
//! (Sequence `->`, Fallback `?`, Parallel `=>`), conditions ellipses, actions
//! rounded boxes, waits hexagons; delegated subtrees are filled orange, local
//! extensions blue, goals green.

use crate::name_of;
use hbt_protocol::Domain;
use hbt_protocol::render::node_label;
use hbt_protocol::tree::{ExpandedBy, NodeKind, NodeTag, Subtree};
use std::fmt::Write;

pub(super) fn fill(n: &Subtree) -> Option<&'static str> {
    match &n.tag {
        NodeTag::Expansion {
            by: ExpandedBy::Delegated { .. },
            ..
        } => Some("#f6c28b"),
        NodeTag::Expansion {
            by: ExpandedBy::Local,
            ..
        } => Some("#a7c7e7"),
        NodeTag::Goal => Some("#b5e3b5"),
        NodeTag::None => None,
    }
}

fn esc(s: &str) -> String {
    s.replace('\\', "\\\\").replace('"', "\\\"")
}

/// One `digraph` per tree.
pub fn to_dot(name: &str, root: &Subtree, d: &Domain) -> String {
    let mut out = format!(
        "digraph \"{}\" {{\n  node [fontname=\"sans-serif\" fontsize=10];\n",
        esc(name)
    );
    fn walk(n: &Subtree, d: &Domain, out: &mut String) {
        let shape = match n.kind {
            NodeKind::Condition(_) => "ellipse",
            NodeKind::Action(_) => "box, style=rounded",
            NodeKind::Wait { .. } => "hexagon",
            _ => "box",
        };
        let style = match fill(n) {
            Some(c) => format!(
                ", style=\"filled{}\", fillcolor=\"{c}\"",
                if shape.contains("rounded") { ",rounded" } else { "" }
            ),
            None => String::new(),
        };
        let _ = writeln!(
            out,
            "  \"{}\" [shape={shape}{style}, label=\"{}\\n{}\"];",
            n.id,
            esc(&node_label(n, d)),
            esc(&name_of(n, d))
        );
        for c in &n.children {
            let _ = writeln!(out, "  \"{}\" -> \"{}\";", n.id, c.id);
            walk(c, d, out);
        }
    }
    walk(root, d, &mut out);
    out.push_str("}\n");
    out
}

/// A Mermaid flowchart, top-down.
pub fn to_mermaid(root: &Subtree, d: &Domain) -> String {
    let mut out = String::from("flowchart TD\n");
    let id = |n: &Subtree| format!("n{}", n.id.0);
    fn label(s: &str) -> String {
        s.replace('"', "'")
    }
    let mut styles = String::new();
    let mut stack = vec![root];
    while let Some(n) = stack.pop() {
        let l = label(&node_label(n, d));
        let shape = match n.kind {
            NodeKind::Condition(_) => format!("(\"{l}\")"),
            NodeKind::Action(_) => format!("([\"{l}\"])"),
            NodeKind::Wait { .. } => format!("{{{{\"{l}\"}}}}"),
            _ => format!("[\"{l}\"]"),
        };
        let _ = writeln!(out, "  {}{shape}", id(n));
        if let Some(c) = fill(n) {
            let _ = writeln!(styles, "  style {} fill:{c}", id(n));
        }
        for c in &n.children {
            let _ = writeln!(out, "  {} --> {}", id(n), id(c));
        }
        stack.extend(n.children.iter().rev());
    }
    out + &styles
}
