//! What the web view shows, built from a run's record: every version of every
//! robot's tree as labelled rows (depth, label, provenance, whether the node
//! is new in that version), and the run's events by tick (failure nodes,
//! extensions, calls for help, Alex's decisions with their reasons).

use crate::record::RecordEntry;
use hbt_protocol::Event;
use hbt_protocol::render::node_label;
use hbt_protocol::tree::{ExpandedBy, NodeTag};
use hbt_protocol::{Domain, NodeKind, Subtree};
use serde::Serialize;
use std::collections::{BTreeMap, HashSet};

#[derive(Clone, Debug, Default, Serialize)]
pub struct View {
    pub scenario: String,
    pub robots: Vec<String>,
    /// The last tick seen so far.
    pub last_tick: u64,
    /// Whether the run has ended.
    pub done: bool,
    pub result: Option<String>,
    pub trees: Vec<TreeFrame>,
    pub events: Vec<EventLine>,
    /// What each robot's tree returned node by node, per tick.
    pub ticked: Vec<TickedFrame>,
}

#[derive(Clone, Debug, Serialize)]
pub struct TickedFrame {
    pub tick: u64,
    pub robot: String,
    /// Node id (as in `NodeRow::id`) -> `success`, `failure` or `running`.
    pub status: BTreeMap<String, String>,
}

#[derive(Clone, Debug, Serialize)]
pub struct TreeFrame {
    pub tick: u64,
    pub robot: String,
    pub version: u64,
    pub nodes: Vec<NodeRow>,
}

#[derive(Clone, Debug, Serialize)]
pub struct NodeRow {
    pub id: String,
    pub depth: usize,
    /// `sequence`, `fallback`, `parallel`, `condition`, `action` or
    /// `wait`: the shape the graph draws.
    pub kind: String,
    /// The node's own text (`on(bottle, counter)`, `rover.Grab(bottle,
    /// human)`, `Sequence`), without its provenance.
    pub text: String,
    pub label: String,
    /// Why the node is there: the failed condition its branch extends,
    /// and for a delegated one the delegation (`d1`).
    pub why: Option<String>,
    pub delegation: Option<String>,
    /// `goal`, `local`, `delegated` (an expansion) or empty.
    pub tag: String,
    /// For a delegated expansion: who asked.
    pub requester: Option<String>,
    /// Not in the robot's previous version.
    pub new: bool,
}

#[derive(Clone, Debug, Serialize)]
pub struct EventLine {
    pub tick: u64,
    /// The event's kind (`FailureNode`, `LocalExtension`, `Delegated`, ...).
    pub kind: String,
    pub text: String,
    /// For a call for help, a delegation and its retirement: the robot
    /// that asked, and the condition (so the page can tell which calls
    /// Alex has not answered yet).
    pub robot: Option<String>,
    pub condition: Option<String>,
}

impl View {
    pub fn new(scenario: &str, domain: &Domain) -> View {
        View {
            scenario: scenario.to_string(),
            robots: domain.robots.iter().map(|r| r.name.clone()).collect(),
            ..View::default()
        }
    }

    /// Takes one record entry (tree versions; messages only move the clock).
    pub fn add_entry(&mut self, d: &Domain, e: &RecordEntry) {
        match e {
            RecordEntry::Tree {
                tick,
                robot,
                version,
                tree,
            } => {
                let before: HashSet<String> = self
                    .trees
                    .iter()
                    .rev()
                    .find(|f| f.robot == *robot)
                    .map(|f| f.nodes.iter().map(|n| n.id.clone()).collect())
                    .unwrap_or_default();
                let mut nodes = Vec::new();
                rows(d, tree, 0, &before, &mut nodes);
                self.last_tick = self.last_tick.max(*tick);
                self.trees.push(TreeFrame {
                    tick: *tick,
                    robot: robot.clone(),
                    version: *version,
                    nodes,
                });
            }
            RecordEntry::Message { tick, .. } => self.last_tick = self.last_tick.max(*tick),
            RecordEntry::Ticked {
                tick,
                robot,
                statuses,
            } => {
                self.ticked.push(TickedFrame {
                    tick: *tick,
                    robot: robot.clone(),
                    status: statuses
                        .iter()
                        .map(|(id, s)| {
                            let s = match s {
                                hbt_protocol::Status::Success => "success",
                                hbt_protocol::Status::Failure => "failure",
                                hbt_protocol::Status::Running => "running",
                            };
                            (format!("{:x}", id.0), s.to_string())
                        })
                        .collect(),
                });
            }
            RecordEntry::Event { event } => self.add_event(d, event),
        }
    }

    pub fn add_event(&mut self, d: &Domain, e: &Event) {
        let (kind, tick) = event_kind_tick(e);
        self.last_tick = self.last_tick.max(tick);
        let name = |r: &hbt_protocol::RobotIdx| d.robots.get(r.index()).map(|x| x.name.clone());
        let (robot, condition) = match e {
            Event::CallHelp { robot, condition, .. }
            | Event::Delegated {
                requester: robot,
                condition,
                ..
            }
            | Event::HelpOffered {
                requester: robot,
                condition,
                ..
            }
            | Event::Retired {
                requester: robot,
                condition,
                ..
            } => (name(robot), Some(d.fmt_lit(condition))),
            _ => (None, None),
        };
        self.events.push(EventLine {
            tick,
            kind,
            text: e.describe(d),
            robot,
            condition,
        });
    }

    /// The run ended after `ticks` ticks: the timeline reaches the world as
    /// it ended (the tick the goal was seen to hold, one past the last
    /// ticked), so that the slider ends where the result says.
    pub fn finish(&mut self, reason: &str, ticks: u64) {
        self.done = true;
        self.result = Some(reason.to_string());
        self.last_tick = self.last_tick.max(ticks);
    }

    /// Node counts per robot in their last version at `tick`.
    pub fn nodes_at(&self, tick: u64) -> BTreeMap<String, usize> {
        let mut out = BTreeMap::new();
        for f in self.trees.iter().filter(|f| f.tick <= tick) {
            out.insert(f.robot.clone(), f.nodes.len());
        }
        out
    }
}

fn event_kind_tick(e: &Event) -> (String, u64) {
    // Every variant but `Initialized` carries its tick; read both off the
    // serialized form rather than list the variants twice.
    let v = serde_json::to_value(e).unwrap_or_default();
    match v.as_object().and_then(|o| o.iter().next()) {
        Some((k, inner)) => (k.clone(), inner.get("tick").and_then(|t| t.as_u64()).unwrap_or(0)),
        None => (v.as_str().unwrap_or("Event").to_string(), 0),
    }
}

fn rows(d: &Domain, n: &Subtree, depth: usize, before: &HashSet<String>, out: &mut Vec<NodeRow>) {
    let id = format!("{:x}", n.id.0);
    let (tag, requester, delegation) = match &n.tag {
        NodeTag::Goal => ("goal", None, None),
        NodeTag::Expansion {
            by: ExpandedBy::Local,
            ..
        } => ("local", None, None),
        NodeTag::Expansion {
            by: ExpandedBy::Delegated {
                requester,
                delegation,
            },
            ..
        } => (
            "delegated",
            d.robots.get(requester.index()).map(|r| r.name.clone()),
            Some(delegation.to_string()),
        ),
        NodeTag::None => ("", None, None),
    };
    let why = match &n.tag {
        NodeTag::Expansion { condition, .. } => Some(d.fmt_lit(condition)),
        _ => None,
    };
    let (kind, text) = match &n.kind {
        NodeKind::Sequence => ("sequence", "Sequence".to_string()),
        NodeKind::Fallback => ("fallback", "Fallback".to_string()),
        NodeKind::Parallel { success_threshold } => ("parallel", format!("Parallel {success_threshold}")),
        NodeKind::Condition(l) => ("condition", d.fmt_lit(l)),
        NodeKind::Action(a) => ("action", d.fmt_action(a)),
        NodeKind::Wait { condition, .. } => ("wait", format!("wait {}", d.fmt_lit(condition))),
    };
    out.push(NodeRow {
        new: !before.is_empty() && !before.contains(&id),
        id,
        depth,
        kind: kind.to_string(),
        text,
        label: node_label(n, d),
        why,
        delegation,
        tag: tag.to_string(),
        requester,
    });
    for c in &n.children {
        rows(d, c, depth + 1, before, out);
    }
}
