//! Trees as indented text, for the terminal and for logs.

use crate::domain::Domain;
use crate::tree::{ExpandedBy, NodeKind, NodeTag, Subtree};

/// One line per node, two spaces per level:
///
/// ```text
/// Sequence
///   Fallback  [local extension of on(bottle, counter_spot)]
///     Condition on(bottle, counter_spot)
///     Sequence
///       Wait on(bottle, counter) (rover, d1)
///       Action arm.PutOn(bottle, counter_spot)
/// ```
pub fn tree_text(root: &Subtree, domain: &Domain) -> String {
    let mut out = String::new();
    line(root, domain, 0, &mut out);
    out
}

/// The label of one node, without children.
pub fn node_label(n: &Subtree, domain: &Domain) -> String {
    let kind = match &n.kind {
        NodeKind::Sequence => "Sequence".to_string(),
        NodeKind::Fallback => "Fallback".to_string(),
        NodeKind::Parallel { success_threshold } => format!("Parallel(success >= {success_threshold})"),
        NodeKind::Condition(l) => format!("Condition {}", domain.fmt_lit(l)),
        NodeKind::Action(a) => format!("Action {}", domain.fmt_action(a)),
        NodeKind::Wait {
            condition,
            delegation,
            helper,
        } => format!(
            "Wait {} (by {}, {delegation})",
            domain.fmt_lit(condition),
            domain
                .robots
                .get(helper.index())
                .map(|r| r.name.as_str())
                .unwrap_or("?")
        ),
    };
    let tag = match &n.tag {
        NodeTag::None => String::new(),
        NodeTag::Goal => "  [goal]".to_string(),
        NodeTag::Expansion { condition, by } => match by {
            ExpandedBy::Local => format!("  [local extension of {}]", domain.fmt_lit(condition)),
            ExpandedBy::Delegated {
                delegation,
                requester,
            } => format!(
                "  [delegated {delegation} from {}: {}]",
                domain
                    .robots
                    .get(requester.index())
                    .map(|r| r.name.as_str())
                    .unwrap_or("?"),
                domain.fmt_lit(condition)
            ),
        },
    };
    format!("{kind}{tag}")
}

fn line(n: &Subtree, domain: &Domain, depth: usize, out: &mut String) {
    for _ in 0..depth {
        out.push_str("  ");
    }
    out.push_str(&node_label(n, domain));
    out.push('\n');
    for c in &n.children {
        line(c, domain, depth + 1, out);
    }
}
