//! The COHERENT benchmark's task files as written (`env/*.json` upstream):
//! a JSON array of tasks, each an initial scene graph, goal keys and the
//! optimal action count. See COHERENT's own documentation.

use serde::{Deserialize, Serialize};

/// One task of a COHERENT task file.
#[derive(Clone, Debug, Deserialize, Serialize)]
pub struct Task {
    pub task_id: u32,
    #[serde(default)]
    pub task_name: String,
    #[serde(default)]
    pub env_id: serde_json::Value,
    pub init_graph: Graph,
    /// `relation_<name>(id)_<name>(id)` -> `[1 or 0, [...]]`: must (not) hold at the end.
    pub task_goal: serde_json::Map<String, serde_json::Value>,
    /// `[N]`: the optimal number of actions, all robots together.
    #[serde(default)]
    pub ground_truth_step_num: Vec<u32>,
    #[serde(default)]
    pub goal_instruction: Vec<String>,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
pub struct Graph {
    pub nodes: Vec<Node>,
    pub edges: Vec<Edge>,
}

#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
pub struct Node {
    pub id: i64,
    pub category: String,
    pub class_name: String,
    #[serde(default)]
    pub properties: Vec<String>,
    #[serde(default)]
    pub states: Vec<String>,
}

impl Node {
    pub fn has_property(&self, p: &str) -> bool {
        self.properties.iter().any(|x| x == p)
    }

    pub fn has_state(&self, s: &str) -> bool {
        self.states.iter().any(|x| x == s)
    }
}

#[derive(Clone, Debug, Deserialize, Serialize)]
pub struct Edge {
    pub from_id: i64,
    pub to_id: i64,
    pub relation_type: String,
}

impl Task {
    /// The ground truth: the optimal number of actions.
    pub fn ground_truth(&self) -> Option<u32> {
        self.ground_truth_step_num.first().copied()
    }
}

/// One goal key, parsed: `inside_<bread>(26)_<plate>(51)`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GoalKey {
    pub relation: String,
    pub subject: i64,
    pub object: i64,
}

/// Parses `relation_<name>(id)_<name>(id)` (a name may hold anything but
/// `>(`); the error says what is wrong.
pub fn parse_goal_key(key: &str) -> Result<GoalKey, String> {
    let (relation, rest) = key
        .split_once("_<")
        .ok_or_else(|| "expected `relation_<name>(id)_<name>(id)`".to_string())?;
    let ids: Vec<i64> = rest
        .split(">(")
        .skip(1)
        .map(|p| {
            p.split_once(')')
                .and_then(|(n, _)| n.trim().parse().ok())
                .ok_or_else(|| format!("`>({p}` does not hold a numeric id"))
        })
        .collect::<Result<_, _>>()?;
    match ids[..] {
        [subject, object] => Ok(GoalKey {
            relation: relation.to_string(),
            subject,
            object,
        }),
        _ => Err(format!("expected two `<name>(id)`s, found {}", ids.len())),
    }
}

/// Reads a task file; errors name the file, and serde's message the line and column.
pub fn read_tasks(path: &std::path::Path) -> anyhow::Result<Vec<Task>> {
    use anyhow::Context;
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not a COHERENT task file", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn goal_keys() {
        assert_eq!(
            parse_goal_key("inside_<bread>(26)_<plate>(51)").unwrap(),
            GoalKey {
                relation: "inside".into(),
                subject: 26,
                object: 51
            }
        );
        assert_eq!(parse_goal_key("on_<table (2)>(35)_<x>(1)").unwrap().subject, 35);
        assert!(
            parse_goal_key("on_<a>(x)_<b>(1)")
                .unwrap_err()
                .contains("numeric id")
        );
        assert!(parse_goal_key("nonsense").is_err());
        assert!(parse_goal_key("on_<a>(1)").is_err());
    }
}
