//! A tree as a standalone SVG picture: one row per node, indented by depth,
//! with the connector lines of an outline, coloured by provenance (goal,
//! local extension, delegated extension) as in the DOT export. Needs no
//! layout tool: `hbt run --export/--record` writes one per robot.

use crate::graph::fill;
use hbt_protocol::Domain;
use hbt_protocol::render::node_label;
use hbt_protocol::tree::Subtree;
use std::fmt::Write;

const ROW: usize = 20;
const INDENT: usize = 18;

use crate::escape_xml as esc;

/// `root` drawn as an SVG document titled `title`.
pub fn to_svg(title: &str, root: &Subtree, d: &Domain) -> String {
    let mut rows: Vec<(usize, String, Option<&'static str>, Option<usize>)> = Vec::new();
    fn walk(
        n: &Subtree,
        depth: usize,
        parent: Option<usize>,
        d: &Domain,
        rows: &mut Vec<(usize, String, Option<&'static str>, Option<usize>)>,
    ) {
        let i = rows.len();
        rows.push((depth, node_label(n, d), fill(n), parent));
        for c in &n.children {
            walk(c, depth + 1, Some(i), d, rows);
        }
    }
    walk(root, 0, None, d, &mut rows);
    let width = rows
        .iter()
        .map(|(depth, label, _, _)| 24 + depth * INDENT + label.chars().count() * 7)
        .max()
        .unwrap_or(200)
        .max(200);
    let height = 40 + rows.len() * ROW;
    let mut out = String::new();
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" font-family="monospace" font-size="12">"#
    );
    let _ = writeln!(out, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        out,
        r#"<text x="8" y="18" font-weight="bold">{}</text>"#,
        esc(title)
    );
    let y = |i: usize| 40 + i * ROW;
    for (i, (depth, label, colour, parent)) in rows.iter().enumerate() {
        let x = 12 + depth * INDENT;
        if let Some(p) = parent {
            let px = 12 + rows[*p].0 * INDENT + 4;
            let _ = writeln!(
                out,
                r##"<path d="M{px} {} V{} H{}" fill="none" stroke="#999"/>"##,
                y(*p) + 4,
                y(i) - 4,
                x - 2
            );
        }
        if let Some(c) = colour {
            let w = label.chars().count() * 7 + 8;
            let _ = writeln!(
                out,
                r##"<rect x="{}" y="{}" width="{w}" height="{}" rx="3" fill="{c}"/>"##,
                x - 2,
                y(i) - 13,
                ROW - 3
            );
        }
        let _ = writeln!(out, r#"<text x="{}" y="{}">{}</text>"#, x + 2, y(i), esc(label));
    }
    out.push_str("</svg>\n");
    out
}
