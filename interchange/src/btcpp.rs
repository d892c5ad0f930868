//! BehaviorTree.CPP v4 XML (`<root BTCPP_format="4">`), the format Groot2
//! reads and BT.CPP's factory loads.
//!
//! - One `<BehaviorTree ID="<robot>">` per robot.
//! - Sequence, Fallback and Parallel (`success_count`, `failure_count`) are
//!   BT.CPP's own control nodes. An empty composite holds one
//!   `<AlwaysSuccess name="empty"/>` (BT.CPP wants a child; dropped on import).
//! - A condition is a leaf named after its predicate with ports `a1`, `a2`,
//!   `a3`; a negative one sits under an `<Inverter>`.
//! - An action is a leaf named after its schema, with the robot and one port
//!   per parameter, named as in the robot file.
//! - A wait is `<WaitFor condition=... helper=... delegation=...>`.
//! - Every node's `name` carries its hbt id and provenance (`r0.5 local:
//!   on(bottle, counter)`), so an import gives back the same tree.
//! - `<TreeNodesModel>` declares every leaf type with its ports.
//!
//! The reader also takes what BT.CPP users write by hand (the explicit
//! `<Action ID=...>` forms, `AlwaysSuccess`, Parallel's negative counts) and
//! refuses, with the line, whatever hbt's tree cannot hold as BT.CPP means
//! it (scripts, extra ports, Parallel counts hbt's Parallel is not, another
//! robot's action): an import never changes a tree's meaning silently.

use crate::name_of;
use hbt_protocol::Domain;
use hbt_protocol::ObjId;
use hbt_protocol::tree::{DelegationId, ExpandedBy, NodeId, NodeKind, NodeTag, Subtree};
use hbt_protocol::{Atom, GroundAction, Literal, RobotIdx};
use std::collections::BTreeMap;
use std::fmt::Write;

use crate::escape_xml as esc;

#[derive(Default)]
struct Model {
    conditions: BTreeMap<String, usize>,
    actions: BTreeMap<String, Vec<String>>,
    wait: bool,
}

fn write_node(n: &Subtree, d: &Domain, depth: usize, model: &mut Model, out: &mut String) {
    let pad = "  ".repeat(depth);
    let name = esc(&name_of(n, d)).into_owned();
    let composite = |tag: &str, extra: String, out: &mut String, model: &mut Model| {
        let _ = writeln!(out, "{pad}<{tag} name=\"{name}\"{extra}>");
        if n.children.is_empty() {
            let _ = writeln!(out, "{pad}  <AlwaysSuccess name=\"empty\"/>");
        }
        for c in &n.children {
            write_node(c, d, depth + 1, model, out);
        }
        let _ = writeln!(out, "{pad}</{tag}>");
    };
    let cond = |l: &Literal, name: Option<&str>, model: &mut Model| {
        let p = &d.predicates[l.atom.pred.0 as usize];
        model.conditions.insert(p.name.clone(), p.params.len());
        let mut s = format!("<{}", p.name);
        if let Some(nm) = name {
            let _ = write!(s, " name=\"{nm}\"");
        }
        for (i, o) in l.atom.args[..p.params.len()].iter().enumerate() {
            let _ = write!(s, " a{}=\"{}\"", i + 1, esc(d.obj_name(*o)));
        }
        s + "/>"
    };
    match &n.kind {
        NodeKind::Sequence => composite("Sequence", String::new(), out, model),
        NodeKind::Fallback => composite("Fallback", String::new(), out, model),
        NodeKind::Parallel { success_threshold } => {
            let k = (*success_threshold).min(n.children.len() as u32);
            let fail = n.children.len() as u32 - k + 1;
            composite(
                "Parallel",
                format!(" success_count=\"{k}\" failure_count=\"{fail}\""),
                out,
                model,
            )
        }
        NodeKind::Condition(l) if l.positive => {
            let _ = writeln!(out, "{pad}{}", cond(l, Some(&name), model));
        }
        NodeKind::Condition(l) => {
            let _ = writeln!(out, "{pad}<Inverter name=\"{name}\">");
            let _ = writeln!(out, "{pad}  {}", cond(l, None, model));
            let _ = writeln!(out, "{pad}</Inverter>");
        }
        NodeKind::Action(a) => {
            let schema = d.schema(a);
            let ports: Vec<String> = schema.params[1..].iter().map(|p| p.name.clone()).collect();
            let entry = model.actions.entry(schema.name.clone()).or_default();
            for p in &ports {
                if !entry.contains(p) {
                    entry.push(p.clone());
                }
            }
            let mut s = format!(
                "{pad}<{} name=\"{name}\" robot=\"{}\"",
                schema.name,
                esc(&d.robots[a.robot.index()].name)
            );
            for (p, o) in ports.iter().zip(&a.args[1..]) {
                let _ = write!(s, " {p}=\"{}\"", esc(d.obj_name(*o)));
            }
            let _ = writeln!(out, "{s}/>");
        }
        NodeKind::Wait {
            condition,
            delegation,
            helper,
        } => {
            model.wait = true;
            let _ = writeln!(
                out,
                "{pad}<WaitFor name=\"{name}\" condition=\"{}\" helper=\"{}\" delegation=\"{delegation}\"/>",
                esc(&d.fmt_lit(condition)),
                esc(d
                    .robots
                    .get(helper.index())
                    .map(|r| r.name.as_str())
                    .unwrap_or("?"))
            );
        }
    }
}

/// The trees (robot name, root) as one BT.CPP v4 document.
pub fn to_btcpp_xml(trees: &[(&str, &Subtree)], d: &Domain) -> String {
    let mut model = Model::default();
    let mut body = String::new();
    for (robot, root) in trees {
        let _ = writeln!(body, "  <BehaviorTree ID=\"{}\">", esc(robot));
        write_node(root, d, 2, &mut model, &mut body);
        let _ = writeln!(body, "  </BehaviorTree>");
    }
    let main = trees.first().map(|(r, _)| esc(r)).unwrap_or_default();
    let mut out = format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<root BTCPP_format=\"4\" main_tree_to_execute=\"{main}\">\n"
    );
    out.push_str(&body);
    out.push_str("  <TreeNodesModel>\n");
    for (c, n) in &model.conditions {
        let _ = write!(out, "    <Condition ID=\"{c}\">");
        for i in 1..=*n {
            let _ = write!(out, "<input_port name=\"a{i}\"/>");
        }
        out.push_str("</Condition>\n");
    }
    for (a, ports) in &model.actions {
        let _ = write!(out, "    <Action ID=\"{a}\"><input_port name=\"robot\"/>");
        for p in ports {
            let _ = write!(out, "<input_port name=\"{p}\"/>");
        }
        out.push_str("</Action>\n");
    }
    if model.wait {
        out.push_str("    <Action ID=\"WaitFor\"><input_port name=\"condition\"/><input_port name=\"helper\"/><input_port name=\"delegation\"/></Action>\n");
    }
    out.push_str("  </TreeNodesModel>\n</root>\n");
    out
}

/// A BT.CPP XML file that does not fit this domain, with the line at fault.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("line {line}: {message}")]
pub struct XmlError {
    pub line: usize,
    pub message: String,
}

struct El {
    name: String,
    attrs: Vec<(String, String)>,
    children: Vec<El>,
    line: usize,
}

impl El {
    fn attr(&self, k: &str) -> Option<&str> {
        self.attrs.iter().find(|(a, _)| a == k).map(|(_, v)| v.as_str())
    }
}

use hbt_protocol::validate::MAX_TREE_DEPTH;

fn parse(xml: &str) -> Result<Vec<El>, XmlError> {
    use quick_xml::events::Event;
    let mut reader = quick_xml::Reader::from_str(xml);
    reader.config_mut().trim_text(true);
    // The line of the first thing at or after `pos` (events start after the
    // whitespace that trimming skipped).
    let line_at = |pos: usize| {
        let pos = pos.min(xml.len());
        let start = pos + (xml[pos..].len() - xml[pos..].trim_start().len());
        xml[..start].matches('\n').count() + 1
    };
    let mut stack: Vec<El> = vec![El {
        name: String::new(),
        attrs: vec![],
        children: vec![],
        line: 1,
    }];
    loop {
        let pos = reader.buffer_position() as usize;
        let ev = reader.read_event().map_err(|e| XmlError {
            line: line_at(pos),
            message: e.to_string(),
        })?;
        let element = |e: &quick_xml::events::BytesStart<'_>| -> Result<El, XmlError> {
            let mut attrs = Vec::new();
            for a in e.attributes() {
                let a = a.map_err(|e| XmlError {
                    line: line_at(pos),
                    message: e.to_string(),
                })?;
                let v = a.unescape_value().map_err(|e| XmlError {
                    line: line_at(pos),
                    message: e.to_string(),
                })?;
                attrs.push((
                    String::from_utf8_lossy(a.key.as_ref()).into_owned(),
                    v.into_owned(),
                ));
            }
            Ok(El {
                name: String::from_utf8_lossy(e.name().as_ref()).into_owned(),
                attrs,
                children: vec![],
                line: line_at(pos),
            })
        };
        match ev {
            // The document, <root> and <BehaviorTree> above the tree's own
            // levels. Deeper is refused here, before anything recurses
            // (reading or dropping 10 000 nested elements overflowed the
            // stack); BT.CPP stops at the same depth.
            Event::Start(_) if stack.len() >= MAX_TREE_DEPTH + 3 => {
                return Err(XmlError {
                    line: line_at(pos),
                    message: format!("elements nested deeper than {MAX_TREE_DEPTH} levels"),
                });
            }
            Event::Start(e) => stack.push(element(&e)?),
            Event::Empty(e) => {
                let el = element(&e)?;
                stack.last_mut().expect("document").children.push(el);
            }
            Event::End(_) => {
                let el = stack.pop().expect("balanced");
                match stack.last_mut() {
                    Some(parent) => parent.children.push(el),
                    None => {
                        return Err(XmlError {
                            line: line_at(pos),
                            message: "unbalanced end tag".into(),
                        });
                    }
                }
            }
            Event::Eof => break,
            _ => {}
        }
    }
    if stack.len() != 1 {
        return Err(XmlError {
            line: line_at(xml.len()),
            message: format!(
                "<{}> is never closed",
                stack.last().map(|e| e.name.as_str()).unwrap_or("?")
            ),
        });
    }
    Ok(stack.pop().expect("document").children)
}

struct Importer<'a> {
    d: &'a Domain,
    robot: RobotIdx,
    fresh: u64,
}

impl Importer<'_> {
    fn err(&self, el: &El, m: impl Into<String>) -> XmlError {
        XmlError {
            line: el.line,
            message: m.into(),
        }
    }

    /// `r0.5 local: on(a, b)` -> (id, tag).
    fn ident(&mut self, el: &El) -> Result<(NodeId, NodeTag), XmlError> {
        let Some(name) = el.attr("name").filter(|n| !n.is_empty()) else {
            // Not one of ours: a fresh id from a creator no process uses.
            self.fresh += 1;
            return Ok((NodeId((0xffffu64 << 48) | self.fresh), NodeTag::None));
        };
        let (id, rest) = name.split_once(' ').unwrap_or((name, ""));
        let bad = || self.err(el, format!("`{name}` is not an hbt node name (a12, r0.5, ...)"));
        let id = if let Some(n) = id.strip_prefix('a') {
            NodeId(n.parse::<u64>().map_err(|_| bad())?)
        } else if let Some(rn) = id.strip_prefix('r') {
            let (r, n) = rn.split_once('.').ok_or_else(bad)?;
            let r: u64 = r.parse().map_err(|_| bad())?;
            NodeId(((r + 1) << 48) | n.parse::<u64>().map_err(|_| bad())?)
        } else {
            return Err(bad());
        };
        let lit = |s: &str| self.d.parse_literal(s).map_err(|m| self.err(el, m));
        let tag = if rest.is_empty() {
            NodeTag::None
        } else if rest == "goal" {
            NodeTag::Goal
        } else if let Some(l) = rest.strip_prefix("local: ") {
            NodeTag::Expansion {
                condition: lit(l)?,
                by: ExpandedBy::Local,
            }
        } else if let Some(r) = rest.strip_prefix("delegated ") {
            let (dl, r) = r.split_once(" from ").ok_or_else(bad)?;
            let (req, l) = r.split_once(": ").ok_or_else(bad)?;
            let delegation = DelegationId(dl.trim_start_matches('d').parse().map_err(|_| bad())?);
            let requester = self
                .d
                .robot(req)
                .ok_or_else(|| self.err(el, format!("unknown robot `{req}`")))?;
            NodeTag::Expansion {
                condition: lit(l)?,
                by: ExpandedBy::Delegated {
                    delegation,
                    requester,
                },
            }
        } else {
            return Err(bad());
        };
        Ok((id, tag))
    }

    fn object(&self, el: &El, port: &str) -> Result<ObjId, XmlError> {
        let v = el
            .attr(port)
            .ok_or_else(|| self.err(el, format!("<{}> has no port `{port}`", el.name)))?;
        self.d
            .object(v)
            .ok_or_else(|| self.err(el, format!("unknown object `{v}`")))
    }

    /// Refuses every attribute of `el` outside `ports` (and `name`, and
    /// `ID` in the explicit forms): an extra port, or one of BT.CPP's
    /// scripts (`_skipIf`, `_onSuccess`, ...), would change what the node
    /// does in BT.CPP, and hbt would drop it without a word.
    fn only_ports(&self, el: &El, ty: &str, ports: &[&str]) -> Result<(), XmlError> {
        for (a, _) in &el.attrs {
            let a = a.as_str();
            if a == "name" || (a == "ID" && el.name != ty) || ports.contains(&a) {
                continue;
            }
            return Err(if a.starts_with('_') {
                self.err(
                    el,
                    format!("<{ty}> has `{a}`: BT.CPP's pre- and post-condition scripts have no hbt counterpart, and dropping it would change the tree"),
                )
            } else {
                self.err(
                    el,
                    format!(
                        "<{ty}> has no port `{a}` (its ports: {})",
                        if ports.is_empty() {
                            "none".to_string()
                        } else {
                            ports.join(", ")
                        }
                    ),
                )
            });
        }
        Ok(())
    }

    /// The node's type: the element's name, or the `ID` of the explicit
    /// forms `<Action ID=...>`, `<Condition ID=...>`, `<Control ID=...>`,
    /// `<Decorator ID=...>` that BT.CPP also reads.
    fn type_of<'e>(&self, el: &'e El) -> Result<&'e str, XmlError> {
        match el.name.as_str() {
            form @ ("Action" | "Condition" | "Control" | "Decorator") => {
                let ty = el
                    .attr("ID")
                    .filter(|t| !t.is_empty())
                    .ok_or_else(|| self.err(el, format!("<{form}> needs an `ID`: the node's type")))?;
                let predicate = self.d.predicate(ty).is_some();
                let fits = match form {
                    "Condition" => predicate,
                    "Action" => !predicate && !is_control(ty) && ty != "Inverter",
                    "Control" => is_control(ty) || hbt_protocol::load::is_btcpp_node(ty),
                    _ => ty == "Inverter" || (hbt_protocol::load::is_btcpp_node(ty) && !is_control(ty)),
                };
                if !fits {
                    return Err(self.err(
                        el,
                        format!(
                            "<{form} ID=\"{ty}\">: `{ty}` is not a{} {}",
                            if form == "Action" { "n" } else { "" },
                            form.to_lowercase()
                        ),
                    ));
                }
                Ok(ty)
            }
            ty => Ok(ty),
        }
    }

    fn condition(&self, el: &El, ty: &str) -> Result<Option<Literal>, XmlError> {
        let Some(pred) = self.d.predicate(ty) else {
            return Ok(None);
        };
        let n = self.d.predicates[pred.0 as usize].params.len();
        let ports: Vec<String> = (1..=n).map(|i| format!("a{i}")).collect();
        self.only_ports(el, ty, &ports.iter().map(String::as_str).collect::<Vec<_>>())?;
        let args = ports
            .iter()
            .map(|p| self.object(el, p))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Some(Literal::pos(Atom::new(pred, &args))))
    }

    /// BT.CPP's Parallel counts, read as BT.CPP reads them (a negative
    /// count is counted from the number of children, -1 = all; by default
    /// all must succeed and one failure fails). hbt's Parallel fails as soon
    /// as its success count can no longer be reached, so only
    /// `failure_count = children - success_count + 1` is that node; any
    /// other pair is refused rather than changed.
    fn parallel(&self, el: &El, n: usize) -> Result<u32, XmlError> {
        let count = |port: &str, default: i64| -> Result<i64, XmlError> {
            let c: i64 = match el.attr(port) {
                None => default,
                Some(v) => v.trim().parse().map_err(|_| {
                    self.err(el, format!("<Parallel> `{port}=\"{v}\"` is not a whole number"))
                })?,
            };
            Ok(if c < 0 { n as i64 + c + 1 } else { c })
        };
        let (k, f) = (count("success_count", -1)?, count("failure_count", 1)?);
        if k < 0 || k > n as i64 {
            return Err(self.err(
                el,
                format!("<Parallel> needs {k} successes but has {n} children: it could never succeed"),
            ));
        }
        let fails_at = n as i64 - k + 1;
        if f != fails_at {
            return Err(self.err(
                el,
                format!(
                    "<Parallel> with success_count {k} and failure_count {f} of {n} children: hbt's Parallel fails when {k} successes can no longer be reached (failure_count {fails_at}); it cannot be another"
                ),
            ));
        }
        Ok(k as u32)
    }

    fn node(&mut self, el: &El) -> Result<Subtree, XmlError> {
        let (id, tag) = self.ident(el)?;
        let ty = self.type_of(el)?;
        // The one `<AlwaysSuccess name="empty"/>` an export puts into an
        // empty composite (BT.CPP wants a child).
        let children: Vec<&El> = match el.children.as_slice() {
            [c] if c.name == "AlwaysSuccess" && c.attr("name") == Some("empty") => vec![],
            cs => cs.iter().collect(),
        };
        let kind = match ty {
            // hbt ticks every composite from its first child each tick (the
            // paper's semantics), which is BT.CPP's reactive one; a plain
            // BT.CPP Sequence is read as the same structure.
            "Sequence" | "ReactiveSequence" => {
                self.only_ports(el, ty, &[])?;
                NodeKind::Sequence
            }
            "Fallback" | "ReactiveFallback" => {
                self.only_ports(el, ty, &[])?;
                NodeKind::Fallback
            }
            "Parallel" => {
                self.only_ports(el, ty, &["success_count", "failure_count"])?;
                NodeKind::Parallel {
                    success_threshold: self.parallel(el, children.len())?,
                }
            }
            // What always succeeds is hbt's empty Sequence, what always
            // fails its empty Fallback (an export writes them back as a
            // composite holding the `empty` marker: the same node in BT.CPP).
            "AlwaysSuccess" | "AlwaysFailure" => {
                self.only_ports(el, ty, &[])?;
                let kind = if ty == "AlwaysSuccess" {
                    NodeKind::Sequence
                } else {
                    NodeKind::Fallback
                };
                return Ok(Subtree {
                    id,
                    kind,
                    tag,
                    children: vec![],
                });
            }
            "Inverter" => {
                self.only_ports(el, ty, &[])?;
                let [inner] = el.children.as_slice() else {
                    return Err(self.err(el, "an <Inverter> holds exactly one condition"));
                };
                let inner_ty = self.type_of(inner)?;
                let l = self.condition(inner, inner_ty)?.ok_or_else(|| {
                    self.err(
                        inner,
                        format!("<{inner_ty}> is not a predicate: hbt inverts conditions only"),
                    )
                })?;
                return Ok(Subtree {
                    id,
                    kind: NodeKind::Condition(l.negated()),
                    tag,
                    children: vec![],
                });
            }
            "WaitFor" => {
                self.only_ports(el, ty, &["condition", "helper", "delegation"])?;
                let c = el
                    .attr("condition")
                    .ok_or_else(|| self.err(el, "<WaitFor> needs `condition`"))?;
                let condition = self.d.parse_literal(c).map_err(|m| self.err(el, m))?;
                let h = el.attr("helper").unwrap_or("");
                let helper = self
                    .d
                    .robot(h)
                    .ok_or_else(|| self.err(el, format!("unknown robot `{h}`")))?;
                let dl = el.attr("delegation").unwrap_or("d0").trim_start_matches('d');
                let delegation = DelegationId(dl.parse().map_err(|_| self.err(el, "bad delegation"))?);
                NodeKind::Wait {
                    condition,
                    delegation,
                    helper,
                }
            }
            other => {
                if let Some(l) = self.condition(el, other)? {
                    NodeKind::Condition(l)
                } else {
                    NodeKind::Action(self.action(el, other)?)
                }
            }
        };
        let children = if kind.is_composite() {
            children
                .into_iter()
                .map(|c| self.node(c))
                .collect::<Result<_, _>>()?
        } else {
            if !el.children.is_empty() {
                return Err(self.err(el, format!("<{ty}> is a leaf: it holds no nodes")));
            }
            vec![]
        };
        Ok(Subtree {
            id,
            kind,
            tag,
            children,
        })
    }

    /// An action of this tree's robot: one port per parameter, and `robot`,
    /// if given, this robot (a tree runs only its own robot's actions).
    fn action(&self, el: &El, ty: &str) -> Result<GroundAction, XmlError> {
        let me = &self.d.robots[self.robot.index()];
        let kind = self.d.robot_kind(self.robot);
        let Some(si) = kind.actions.iter().position(|a| a.name == ty) else {
            if hbt_protocol::load::is_btcpp_node(ty) {
                return Err(self.err(
                    el,
                    format!("BT.CPP's <{ty}> has no hbt counterpart (hbt reads Sequence, Fallback, Parallel, Inverter, AlwaysSuccess, AlwaysFailure, WaitFor, conditions and actions)"),
                ));
            }
            if let Some(other) = self
                .d
                .robots
                .iter()
                .find(|r| r.name != me.name && self.d.kinds[r.kind].actions.iter().any(|a| a.name == ty))
            {
                return Err(self.err(
                    el,
                    format!("`{ty}` is not an action of `{}` (robot `{}` has it): a tree runs only its own robot's actions", me.name, other.name),
                ));
            }
            let mut known: Vec<&str> = self.d.predicates.iter().map(|p| p.name.as_str()).collect();
            known.extend(kind.actions.iter().map(|a| a.name.as_str()));
            return Err(self.err(el, format!("unknown node type <{ty}> (known: Sequence, Fallback, Parallel, Inverter, AlwaysSuccess, AlwaysFailure, WaitFor, {})", known.join(", "))));
        };
        let schema = &kind.actions[si];
        let mut ports: Vec<&str> = schema.params[1..].iter().map(|p| p.name.as_str()).collect();
        ports.push("robot");
        self.only_ports(el, ty, &ports)?;
        if let Some(r) = el.attr("robot")
            && r != me.name
        {
            return Err(self.err(
                el,
                match self.d.robot(r) {
                    Some(_) => format!("<{ty} robot=\"{r}\"> in the tree of `{}`: a tree runs only its own robot's actions (put it in <BehaviorTree ID=\"{r}\">)", me.name),
                    None => format!("unknown robot `{r}`"),
                },
            ));
        }
        let mut args = vec![me.object];
        for p in &schema.params[1..] {
            args.push(self.object(el, &p.name)?);
        }
        let a = GroundAction {
            robot: self.robot,
            schema: si as u16,
            args,
        };
        self.d.check_action(&a).map_err(|m| self.err(el, m))?;
        Ok(a)
    }
}

/// BT.CPP's control nodes that hbt reads.
fn is_control(ty: &str) -> bool {
    matches!(
        ty,
        "Sequence" | "ReactiveSequence" | "Fallback" | "ReactiveFallback" | "Parallel"
    )
}

/// Reads trees back: (robot name, root) per `<BehaviorTree>`.
pub fn from_btcpp_xml(xml: &str, d: &Domain) -> Result<Vec<(String, Subtree)>, XmlError> {
    let doc = parse(xml)?;
    let root = doc.iter().find(|e| e.name == "root").ok_or(XmlError {
        line: 1,
        message: "no <root> element".into(),
    })?;
    if root.attr("BTCPP_format") != Some("4") {
        return Err(XmlError {
            line: root.line,
            message: "only BTCPP_format=\"4\" is read".into(),
        });
    }
    let mut out = Vec::new();
    for bt in root.children.iter().filter(|e| e.name == "BehaviorTree") {
        let id = bt.attr("ID").unwrap_or("");
        let robot = d.robot(id).ok_or_else(|| XmlError {
            line: bt.line,
            message: format!(
                "<BehaviorTree ID=\"{id}\"> names no robot (robots: {})",
                Domain::list_names(d.robots.iter().map(|r| r.name.as_str()))
            ),
        })?;
        let [top] = bt.children.as_slice() else {
            return Err(XmlError {
                line: bt.line,
                message: "a <BehaviorTree> holds exactly one root node".into(),
            });
        };
        let mut imp = Importer { d, robot, fresh: 0 };
        out.push((id.to_string(), imp.node(top)?));
    }
    Ok(out)
}
