//! One COHERENT task -> one hbt scenario file for the COHERENT robot kinds
//! (`deploy/robots/coherent/`).
//!
//! The scene graph becomes objects with type tags (the static properties) and
//! init atoms (the edges and states); derived facts the kinds' rules need are
//! computed here once: which room each thing is in (following `ON`/`INSIDE`
//! down to a floor or a room), what is `hidden` (inside a closed container,
//! at any depth) and what is `high` (marked `HIGH_HEIGHT`/`ON_HIGH_SURFACE`,
//! or standing on or in something high).
//!
//! Goal keys become the relation they name, `on(a, b)` or `inside(a, b)`, and
//! `landed_on(d, s)` for the drone; where `b` cannot take the named one (an
//! `inside` of a plain surface, an `on` of a container that is no surface),
//! the other. The README says a goal holds when the
//! object is on *or* inside the named one; read that way, env0's task 14
//! ("put the sunglasses into the cabinet", a closed cabinet that is also a
//! surface) takes 12 actions (put them on top) against its ground truth of
//! 14, while the named relation reproduces all 21 ground truths of env0. No
//! other task of env0/env1 tells the two readings apart.

use super::format::{Node, Task, parse_goal_key};
use std::collections::{BTreeMap, BTreeSet};

/// Why a task cannot be converted; each names the task and the part at fault.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ImportError {
    #[error("task {task}: node {id} (`{class}`): {reason}")]
    Node {
        task: u32,
        id: i64,
        class: String,
        reason: String,
    },
    #[error("task {task}: edge {from} -{relation}-> {to}: {reason}")]
    Edge {
        task: u32,
        from: i64,
        to: i64,
        relation: String,
        reason: String,
    },
    #[error("task {task}: goal `{key}`: {reason}")]
    Goal { task: u32, key: String, reason: String },
    #[error("task {task}: {reason}")]
    Task { task: u32, reason: String },
}

/// Which of our kinds an agent node is.
fn kind_of(class: &str) -> Option<&'static str> {
    match class {
        "quadrotor" => Some("drone"),
        "robot dog" => Some("quadruped"),
        "robot arm" => Some("arm"),
        _ => None,
    }
}

/// `high kitchen table`, 35 -> `high_kitchen_table_35`: unique (ids are) and
/// a valid identifier.
pub fn object_name(node: &Node) -> String {
    let mut s: String = node
        .class_name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '_'
            }
        })
        .collect();
    if !s.starts_with(|c: char| c.is_ascii_alphabetic()) {
        s.insert(0, 'x');
    }
    format!("{s}_{}", node.id)
}

fn is_room(n: &Node) -> bool {
    n.category == "Rooms"
}

fn is_door(n: &Node) -> bool {
    n.category == "Doors" || n.category == "Door"
}

fn is_agent(n: &Node) -> bool {
    n.category == "Agents"
}

/// Can be opened and closed (not open forever): marked `CAN_OPEN`, or a
/// container the scene gives as `CLOSED` or `OPEN` (COHERENT's `open` and
/// `close` act on a container's state, not on the mark: env3's closed
/// toaster oven has no `CAN_OPEN`, and its task 12's ground truth opens it).
fn openable(n: &Node, container: bool) -> bool {
    (n.has_property("CAN_OPEN") || (container && (n.has_state("CLOSED") || n.has_state("OPEN"))))
        && !n.has_state("OPEN_FOREVER")
}

/// The nodes that hold things without a `CONTAINERS` mark: the target of
/// an `INSIDE` edge from an object, or of an `inside_` goal where the
/// target is marked neither a container nor a surface (env3's trash can has
/// no properties at all; its task 0 puts two paper cups into it in 8
/// actions). A goal into a mere surface stays `on` it (see the goals).
fn implied_containers(task: &Task, nodes: &BTreeMap<i64, &Node>) -> BTreeSet<i64> {
    let mut out = BTreeSet::new();
    for e in &task.init_graph.edges {
        if e.relation_type == "INSIDE"
            && let (Some(from), Some(to)) = (nodes.get(&e.from_id), nodes.get(&e.to_id))
            && !is_room(to)
            && !is_agent(from)
        {
            out.insert(to.id);
        }
    }
    for key in task.task_goal.keys() {
        if let Ok(k) = parse_goal_key(key)
            && k.relation == "inside"
            && let Some(b) = nodes.get(&k.object)
            && !b.has_property("SURFACES")
            && !b.has_property("CONTAINERS")
            && b.category != "Floor"
            && !is_room(b)
            && !is_agent(b)
        {
            out.insert(b.id);
        }
    }
    out
}

/// The scenario's suite-independent name: `coherent_<file stem>_t<task id>`.
pub fn scenario_name(file_stem: &str, task: &Task) -> String {
    let stem: String = file_stem
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    format!("coherent_{stem}_t{}", task.task_id)
}

/// A scenario file as the `toml` crate writes it (quoting and escaping are
/// its own).
#[derive(serde::Serialize)]
struct ScenarioFile<'a> {
    name: String,
    description: &'a str,
    robot_dir: &'a str,
    max_ticks: u32,
    objects: Vec<String>,
    init: Vec<String>,
    goal: Vec<String>,
    robot: Vec<RobotEntry<'a>>,
}

#[derive(serde::Serialize)]
struct RobotEntry<'a> {
    name: String,
    kind: &'a str,
}

/// Converts one task to the text of a scenario file whose robot kinds live in
/// `robot_dir` (relative to the file).
pub fn to_scenario_text(file_stem: &str, task: &Task, robot_dir: &str) -> Result<String, ImportError> {
    let tid = task.task_id;
    // COHERENT's own scenes list some nodes twice; a copy is one node. Two
    // different nodes under one id (env3's task 18: `jam` and `hot dog`,
    // both id 24) are one node to the environment, whose scene graph is
    // keyed by id: the later one listed stands, and every edge of the id is
    // its. That is taken where nothing hangs on which one it is: the goal
    // does not name the id and the two differ only in name (category,
    // properties and states alike). Otherwise the task is refused, naming
    // both.
    let goal_ids: BTreeSet<i64> = task
        .task_goal
        .keys()
        .filter_map(|k| parse_goal_key(k).ok())
        .flat_map(|k| [k.subject, k.object])
        .collect();
    let mut nodes: BTreeMap<i64, &Node> = BTreeMap::new();
    let mut merged: Vec<(i64, String, String)> = Vec::new();
    for n in &task.init_graph.nodes {
        if let Some(prev) = nodes.insert(n.id, n)
            && prev != n
        {
            let alike =
                prev.category == n.category && prev.properties == n.properties && prev.states == n.states;
            if goal_ids.contains(&n.id) || !alike {
                let why = if alike {
                    "the goal names the id"
                } else {
                    "they differ in more than their names"
                };
                return Err(ImportError::Node {
                    task: tid,
                    id: n.id,
                    class: n.class_name.clone(),
                    reason: format!("the id is also node `{}`, and {why}", prev.class_name),
                });
            }
            merged.push((n.id, prev.class_name.clone(), n.class_name.clone()));
        }
    }
    let name = |id: i64| object_name(nodes[&id]);
    let node_err = |n: &Node, reason: &str| ImportError::Node {
        task: tid,
        id: n.id,
        class: n.class_name.clone(),
        reason: reason.to_string(),
    };

    let implied = implied_containers(task, &nodes);
    let is_container =
        |n: &Node| n.has_property("CONTAINERS") || n.category == "AgentTool" || implied.contains(&n.id);

    // Objects with their type tags.
    let mut objects = Vec::new();
    let mut robots = Vec::new();
    for n in nodes.values() {
        if is_agent(n) {
            let kind = kind_of(&n.class_name).ok_or_else(|| {
                node_err(
                    n,
                    "an agent of a kind hbt has no rules for (known: quadrotor, robot dog, robot arm)",
                )
            })?;
            robots.push((object_name(n), kind));
            continue;
        }
        let mut tags: Vec<&str> = Vec::new();
        if is_room(n) {
            tags.push("room");
        } else {
            tags.push("thing");
            if is_door(n) {
                tags.push("door");
            }
            if n.category == "Floor" {
                tags.extend(["floor", "surface", "landable"]);
            }
            if n.category == "AgentTool" {
                tags.extend(["basket", "container", "movable"]);
            }
            if n.has_property("SURFACES") && !tags.contains(&"surface") {
                tags.push("surface");
            }
            if is_container(n) && !tags.contains(&"container") {
                tags.push("container");
            }
            if n.has_property("LANDABLE") && !tags.contains(&"landable") {
                tags.push("landable");
            }
            if n.has_property("GRABABLE") {
                tags.extend(["grabable", "movable"]);
                tags.dedup();
            }
            if openable(n, is_container(n)) {
                tags.push("openable");
            }
        }
        objects.push(format!("{} - {}", object_name(n), tags.join(" ")));
    }
    let drones: Vec<_> = robots.iter().filter(|(_, k)| *k == "drone").collect();
    if drones.len() > 1 {
        return Err(ImportError::Task {
            task: tid,
            reason: "more than one quadrotor: the basket rules assume one drone per basket, which holds, but no task of the benchmark has two and this importer is untested for it".into(),
        });
    }

    // Edges.
    let mut init: BTreeSet<String> = BTreeSet::new();
    let mut parent: BTreeMap<i64, (i64, &str)> = BTreeMap::new(); // thing -> (support, ON|INSIDE)
    let mut room_of: BTreeMap<i64, i64> = BTreeMap::new(); // direct INSIDE room edges
    let mut doors: BTreeMap<i64, Vec<i64>> = BTreeMap::new();
    for e in &task.init_graph.edges {
        let edge_err = |reason: &str| ImportError::Edge {
            task: tid,
            from: e.from_id,
            to: e.to_id,
            relation: e.relation_type.clone(),
            reason: reason.to_string(),
        };
        let (Some(from), Some(to)) = (nodes.get(&e.from_id), nodes.get(&e.to_id)) else {
            return Err(edge_err("names a node that is not in the graph"));
        };
        match e.relation_type.as_str() {
            "ON" | "INSIDE" if is_room(to) => {
                if e.relation_type == "ON" {
                    return Err(edge_err("ON a room: rooms are not surfaces"));
                }
                if from.category == "Floor" {
                    init.insert(format!("floor_of({}, {})", name(from.id), name(to.id)));
                    init.insert(format!("is_floor({})", name(from.id)));
                }
                if is_agent(from) {
                    init.insert(format!("robot_in({}, {})", name(from.id), name(to.id)));
                }
                room_of.insert(from.id, to.id);
            }
            "ON" | "INSIDE" if is_agent(from) => match kind_of(&from.class_name) {
                Some("drone") if e.relation_type == "ON" => {
                    init.insert(format!("landed_on({}, {})", name(from.id), name(to.id)));
                    parent.insert(from.id, (to.id, "ON"));
                }
                Some("arm") if e.relation_type == "ON" => {
                    init.insert(format!("mounted({}, {})", name(from.id), name(to.id)));
                    parent.insert(from.id, (to.id, "ON"));
                }
                // Where on the floor the dog stands does not matter: it reaches nothing yet.
                Some("quadruped") if e.relation_type == "ON" => {
                    parent.insert(from.id, (to.id, "ON"));
                }
                _ => {
                    return Err(edge_err(
                        "an agent can only stand ON something or be INSIDE a room",
                    ));
                }
            },
            "ON" | "INSIDE" => {
                if is_agent(to) || is_door(to) {
                    return Err(edge_err(
                        "things stand on furniture, floors and containers, not on agents or doors",
                    ));
                }
                if let Some(prev) = parent.insert(from.id, (to.id, e.relation_type.as_str())) {
                    return Err(edge_err(&format!(
                        "the thing is already {} node {}",
                        prev.1, prev.0
                    )));
                }
                let rel = if e.relation_type == "ON" { "on" } else { "inside" };
                init.insert(format!("{rel}({}, {})", name(from.id), name(to.id)));
                init.insert(format!("placed({}, {})", name(from.id), name(to.id)));
            }
            "LEADING TO" => {
                if !is_door(from) || !is_room(to) {
                    return Err(edge_err("LEADING TO joins a door to a room"));
                }
                doors.entry(from.id).or_default().push(to.id);
            }
            "WITH" => {
                if kind_of(&from.class_name) != Some("drone") || to.category != "AgentTool" {
                    return Err(edge_err("WITH joins the quadrotor to its basket"));
                }
                init.insert(format!("basket_of({}, {})", name(from.id), name(to.id)));
            }
            other => {
                return Err(edge_err(&format!(
                    "unknown relation `{other}` (known: ON, INSIDE, LEADING TO, WITH)"
                )));
            }
        }
    }
    for (d, rooms) in &doors {
        let [a, b] = rooms[..] else {
            return Err(node_err(
                nodes[d],
                &format!("a door must lead to two rooms, this one to {}", rooms.len()),
            ));
        };
        for (x, y) in [(a, b), (b, a)] {
            init.insert(format!("leads({}, {}, {})", name(*d), name(x), name(y)));
            init.insert(format!("in_room({}, {})", name(*d), name(x)));
        }
    }

    // Derived facts, following each thing's supports.
    let chain = |id: i64| -> Vec<i64> {
        let mut out = Vec::new();
        let mut cur = id;
        while let Some(&(p, _)) = parent.get(&cur) {
            if out.contains(&p) || out.len() > nodes.len() {
                break;
            }
            out.push(p);
            cur = p;
        }
        out
    };
    for n in nodes.values() {
        // Closed for good when it cannot be opened.
        if !is_room(n) && !is_agent(n) && n.has_state("CLOSED") {
            init.insert(format!("closed({})", name(n.id)));
        }
        if is_room(n) || is_door(n) {
            continue;
        }
        let up = chain(n.id);
        if up.contains(&n.id) {
            return Err(node_err(n, "stands on or in itself through a cycle of edges"));
        }
        let room = std::iter::once(n.id)
            .chain(up.iter().copied())
            .find_map(|x| room_of.get(&x).copied());
        if !is_agent(n)
            && let Some(r) = room
        {
            init.insert(format!("in_room({}, {})", name(n.id), name(r)));
        }
        if is_agent(n) {
            let placed_in_room = init
                .iter()
                .any(|a| a.starts_with(&format!("robot_in({},", name(n.id))));
            match room {
                Some(r) if !placed_in_room => {
                    init.insert(format!("robot_in({}, {})", name(n.id), name(r)));
                }
                None if !placed_in_room => return Err(node_err(n, "the agent is in no room")),
                _ => {}
            }
            if kind_of(&n.class_name) != Some("drone") {
                init.insert(format!("handempty({})", name(n.id)));
            } else if n.has_state("FLYING") {
                return Err(node_err(
                    n,
                    "a drone that starts flying: the task does not say above what",
                ));
            } else {
                init.insert(format!("landed({})", name(n.id)));
            }
            continue;
        }
        // Hidden: some container below it (not itself) is closed.
        let mut below = n.id;
        for &p in &up {
            let rel = parent[&below].1;
            if rel == "INSIDE" && nodes.get(&p).is_some_and(|c| c.has_state("CLOSED")) {
                init.insert(format!("hidden({})", name(n.id)));
                break;
            }
            below = p;
        }
        let high_mark = |x: &Node| x.has_property("HIGH_HEIGHT") || x.has_property("ON_HIGH_SURFACE");
        if high_mark(n) || up.iter().any(|p| nodes.get(p).is_some_and(|x| high_mark(x))) {
            init.insert(format!("high({})", name(n.id)));
        }
    }

    // Goals.
    let mut goal = Vec::new();
    for (key, value) in &task.task_goal {
        let goal_err = |reason: String| ImportError::Goal {
            task: tid,
            key: key.clone(),
            reason,
        };
        let k = parse_goal_key(key).map_err(goal_err)?;
        let (Some(a), Some(b)) = (nodes.get(&k.subject), nodes.get(&k.object)) else {
            return Err(goal_err("names a node that is not in the graph".into()));
        };
        let positive = match value.get(0).and_then(|v| v.as_i64()) {
            Some(1) => true,
            Some(0) => false,
            _ => {
                return Err(goal_err(format!(
                    "the value `{value}` is not [1, ...] or [0, ...]"
                )));
            }
        };
        let atom = match (k.relation.as_str(), kind_of(&a.class_name)) {
            ("on", Some("drone")) => format!("landed_on({}, {})", name(a.id), name(b.id)),
            (_, Some(_)) => {
                return Err(goal_err(
                    "a robot can only be the subject of the drone's `on`".into(),
                ));
            }
            // The named relation, or the other where the named one cannot
            // be made: COHERENT's goals hold when the object is on or inside
            // the named one, so `inside_<cup>_<tray>` of a tray that is only
            // a surface is the cup on it.
            ("on" | "inside", None) => {
                let container = is_container(b);
                let surface = b.has_property("SURFACES") || b.category == "Floor";
                let rel = match k.relation.as_str() {
                    "inside" if !container && surface => "on",
                    "on" if !surface && container => "inside",
                    r => r,
                };
                format!("{rel}({}, {})", name(a.id), name(b.id))
            }
            (other, None) => {
                return Err(goal_err(format!(
                    "unknown relation `{other}` (known: on, inside)"
                )));
            }
        };
        goal.push(if positive { atom } else { format!("not {atom}") });
    }
    if goal.is_empty() {
        return Err(ImportError::Task {
            task: tid,
            reason: "the task has no goal".into(),
        });
    }

    let mut out = String::new();
    out.push_str(&format!(
        "# Imported by `hbt import coherent` from COHERENT {file_stem}.json, task {tid} ({}).\n",
        task.task_name
    ));
    for line in &task.goal_instruction {
        out.push_str(&format!("# {}\n", line.trim()));
    }
    if let Some(gt) = task.ground_truth() {
        out.push_str(&format!("# ground_truth_step_num: {gt}\n"));
    }
    for (id, dropped, kept) in &merged {
        out.push_str(&format!(
            "# node {id} is listed as `{dropped}` and as `{kept}`: kept the later, as the environment's graph keyed by id does\n"
        ));
    }
    let file = ScenarioFile {
        name: scenario_name(file_stem, task),
        description: task.goal_instruction.first().map(|s| s.trim()).unwrap_or(""),
        robot_dir,
        max_ticks: 200,
        objects,
        init: init.into_iter().collect(),
        goal,
        robot: robots
            .into_iter()
            .map(|(name, kind)| RobotEntry { name, kind })
            .collect(),
    };
    let text = toml::to_string_pretty(&file).map_err(|e| ImportError::Task {
        task: tid,
        reason: format!("cannot write the scenario as TOML: {e}"),
    })?;
    out.push_str(&text);
    Ok(out)
}
