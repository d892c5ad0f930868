//! Reading what hbt's processes logged: the tests start them with
//! `HBT_LOG_FORMAT=json` and check the structured records (a `kind`, its
//! fields, a mission event typed), not the wording of the lines.

use hbt_protocol::{Domain, Event};
use serde_json::Value;

/// One record of `--log-format json`.
#[derive(Clone, Debug)]
pub struct Record(pub serde_json::Map<String, Value>);

impl Record {
    /// The record's kind (`delegated`, `robot_gone`, `message_refused`, ...).
    pub fn kind(&self) -> &str {
        self.str("kind").unwrap_or("")
    }

    /// The process or node that logged it (`sim`, `alex`, a robot's name).
    pub fn role(&self) -> &str {
        self.str("role").unwrap_or("")
    }

    /// The robot a note is about.
    pub fn subject(&self) -> Option<&str> {
        self.str("subject")
    }

    pub fn str(&self, field: &str) -> Option<&str> {
        self.0.get(field).and_then(Value::as_str)
    }

    pub fn u64(&self, field: &str) -> Option<u64> {
        self.0.get(field).and_then(Value::as_u64)
    }

    pub fn tick(&self) -> Option<u64> {
        self.u64("tick")
    }

    /// The line a person would have read.
    pub fn message(&self) -> &str {
        self.str("message").unwrap_or("")
    }

    /// The delegation it carries, by name: requester, helper, condition.
    pub fn delegation(&self, d: &Domain) -> Option<(String, String, String)> {
        match self.event()? {
            Event::Delegated {
                requester,
                helper,
                condition,
                ..
            } => Some((
                d.robots[requester.index()].name.clone(),
                d.robots[helper.index()].name.clone(),
                d.fmt_lit(&condition),
            )),
            _ => None,
        }
    }

    /// Whether it says the mission's sim completed `action` (`robot.Action(args)`).
    pub fn completes(&self, d: &Domain, action: &str) -> bool {
        matches!(self.event(), Some(Event::ActionFinished { action: a, ok: true, .. }) if d.fmt_action(&a) == action)
    }

    /// The mission event it carries, typed.
    pub fn event(&self) -> Option<Event> {
        self.0
            .get("event")
            .map(|v| serde_json::from_value(v.clone()).expect("an event field that is an hbt Event"))
    }
}

/// Every record in a process's output. Each line must be one: a role
/// process logs nothing else, so a line that is no JSON is a bug.
pub fn records(text: &str) -> Vec<Record> {
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| match serde_json::from_str::<Value>(l) {
            Ok(Value::Object(o)) => Record(o),
            _ => panic!("a log line that is no JSON record: {l}"),
        })
        .collect()
}

/// The records of a command's output that also prints for a person (`hbt
/// run`'s header and final trees): the JSON lines only.
pub fn records_among(text: &str) -> Vec<Record> {
    text.lines()
        .filter_map(|l| match serde_json::from_str::<Value>(l) {
            Ok(Value::Object(o)) if o.contains_key("kind") => Some(Record(o)),
            _ => None,
        })
        .collect()
}

/// Queries over a process's records.
pub trait Records {
    /// The records of this kind.
    fn of_kind(&self, kind: &str) -> Vec<&Record>;
    /// Whether a record of this kind is about `subject` (`None`: any).
    fn has(&self, kind: &str, subject: Option<&str>) -> bool;
    /// The mission events, in order.
    fn events(&self) -> Vec<Event>;
    /// The actions that completed, as `robot.Action(args)`, in order.
    fn completed(&self, d: &Domain) -> Vec<String>;
    /// Whether the mission ended so (the sim's `mission_ended`).
    fn ended(&self, success: bool) -> bool;
    /// Whether `robot.Action(args)` completed.
    fn did(&self, d: &Domain, action: &str) -> bool;
    /// The error the process ended with (kind `error`).
    fn error(&self) -> Option<String>;
}

impl Records for [Record] {
    fn of_kind(&self, kind: &str) -> Vec<&Record> {
        self.iter().filter(|r| r.kind() == kind).collect()
    }

    fn has(&self, kind: &str, subject: Option<&str>) -> bool {
        self.iter()
            .any(|r| r.kind() == kind && subject.is_none_or(|s| r.subject() == Some(s)))
    }

    fn events(&self) -> Vec<Event> {
        self.iter().filter_map(Record::event).collect()
    }

    fn completed(&self, d: &Domain) -> Vec<String> {
        self.events()
            .iter()
            .filter_map(|e| match e {
                Event::ActionFinished { action, ok: true, .. } => Some(d.fmt_action(action)),
                _ => None,
            })
            .collect()
    }

    fn ended(&self, success: bool) -> bool {
        self.of_kind("mission_ended")
            .iter()
            .any(|r| r.0.get("success").and_then(Value::as_bool) == Some(success))
    }

    fn did(&self, d: &Domain, action: &str) -> bool {
        self.completed(d).iter().any(|a| a == action)
    }

    fn error(&self) -> Option<String> {
        self.of_kind("error")
            .first()
            .and_then(|r| r.str("error"))
            .map(str::to_string)
    }
}
