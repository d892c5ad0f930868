//! Trees in other people's formats: BehaviorTree.CPP v4 XML (which Groot2 and
//! BT.CPP's factory load), Graphviz DOT and Mermaid, and an SVG picture.

mod btcpp;
mod graph;
mod svg;

pub use btcpp::{XmlError, from_btcpp_xml, to_btcpp_xml};
pub use graph::{to_dot, to_mermaid};
pub use svg::to_svg;

use hbt_protocol::Domain;
use hbt_protocol::tree::{ExpandedBy, NodeTag, Subtree};

/// Text made safe for XML, SVG and HTML (quick-xml's escaping, the crate
/// the BT.CPP import parses with).
pub fn escape_xml(s: &str) -> std::borrow::Cow<'_, str> {
    quick_xml::escape::escape(s)
}

/// A node's id and provenance as one `name` attribute / label:
/// `r0.5`, `a3 goal`, `r0.7 local: on(bottle, counter)`,
/// `a9 delegated d2 from arm: on(bottle, counter)`.
pub(crate) fn name_of(n: &Subtree, d: &Domain) -> String {
    let id = n.id.to_string();
    match &n.tag {
        NodeTag::None => id,
        NodeTag::Goal => format!("{id} goal"),
        NodeTag::Expansion {
            condition,
            by: ExpandedBy::Local,
        } => format!("{id} local: {}", d.fmt_lit(condition)),
        NodeTag::Expansion {
            condition,
            by: ExpandedBy::Delegated {
                delegation,
                requester,
            },
        } => format!(
            "{id} delegated {delegation} from {}: {}",
            d.robots
                .get(requester.index())
                .map(|r| r.name.as_str())
                .unwrap_or("?"),
            d.fmt_lit(condition)
        ),
    }
}
