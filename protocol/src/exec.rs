//! The executor protocol: how a robot's agent talks to the robot's own
//! software (its "executor", in any language), over Zenoh, in JSON.
//!
//! hbt's roles speak postcard to one another; an executor is written by the
//! robot's engineers in Python, C++ or on ROS 2, so its messages are JSON
//! objects that any language reads, each with a version field `v` and a
//! `type`. The schema is `deploy/executors/exec.v1.schema.json`; the keys:
//!
//! | key | publisher -> subscriber | payload |
//! |---|---|---|
//! | `robot/<name>/exec/command` | agent -> executor | `start`, `halt`, `sync`, `end` |
//! | `robot/<name>/exec/report` | executor -> agent | `status`, `perception` |
//!
//! Statuses and perceptions share one key so that their order is kept: an
//! executor sends what it perceives after an action before the action's
//! `success`, and the robot's next tick sees both.
//!
//! This module only encodes and checks messages; the agent's
//! `ExecAdapter` is the state machine that uses them.

use crate::action::GroundAction;
use crate::atom::Atom;
use crate::domain::Domain;
use crate::message::{ActionHandle, ActionState};
use serde::{Deserialize, Serialize};

/// The protocol's version, the `v` of every message.
pub const EXEC_VERSION: u32 = 1;
/// The largest report an agent takes; a larger one is refused unread.
pub const EXEC_MAX_BYTES: usize = 64 * 1024;
/// The most atoms one perception may carry.
pub const EXEC_MAX_ATOMS: usize = 4096;
/// The longest `reason` of a status that is kept (longer ones are cut).
pub const EXEC_MAX_REASON: usize = 512;

/// Agent -> executor on `robot/<name>/exec/command`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ExecCommand {
    /// Start an action. `handle` names this run in the statuses; `action`
    /// and `args` are the schema's name and its arguments after `?self`
    /// (object names as in the scenario); `text` is for logs.
    Start {
        v: u32,
        handle: u64,
        action: String,
        args: Vec<String>,
        text: String,
    },
    /// Stop the run `handle` (a no-op if it is over).
    Halt { v: u32, handle: u64 },
    /// Report everything you perceive now (sent when the robot joins).
    Sync { v: u32 },
    /// The mission is over: stop and exit.
    End { v: u32, success: bool },
}

impl ExecCommand {
    pub fn start(handle: ActionHandle, action: &GroundAction, d: &Domain) -> ExecCommand {
        ExecCommand::Start {
            v: EXEC_VERSION,
            handle: handle.0,
            action: d.schema(action).name.clone(),
            args: action
                .args
                .iter()
                .skip(1)
                .map(|o| d.obj_name(*o).to_string())
                .collect(),
            text: d.fmt_action(action),
        }
    }

    pub fn halt(handle: ActionHandle) -> ExecCommand {
        ExecCommand::Halt {
            v: EXEC_VERSION,
            handle: handle.0,
        }
    }

    pub fn sync() -> ExecCommand {
        ExecCommand::Sync { v: EXEC_VERSION }
    }

    pub fn end(success: bool) -> ExecCommand {
        ExecCommand::End {
            v: EXEC_VERSION,
            success,
        }
    }

    /// The JSON text sent on the wire.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("an exec command always encodes")
    }
}

/// Executor -> agent on `robot/<name>/exec/report`, checked against the
/// domain ([`decode_report`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ExecReport {
    /// How the run `handle` is doing. An executor sends one when the state
    /// changes, and `running` at least once per second while it runs (the
    /// agent fails an action its executor has said nothing about for its
    /// timeout).
    Status {
        handle: ActionHandle,
        state: ActionState,
        reason: Option<String>,
    },
    /// Ground atoms the robot observes now, each with its truth. Atoms it
    /// does not mention keep what the team last knew of them.
    Perception(Vec<(Atom, bool)>),
}

/// Why a report was refused: said with the report's field at fault.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ExecError {
    #[error("{0} bytes: larger than the limit of {EXEC_MAX_BYTES}")]
    TooLarge(usize),
    #[error("not a JSON report: {0}")]
    Json(String),
    #[error("version {0} is not spoken here (this agent speaks v{EXEC_VERSION})")]
    Version(u32),
    #[error("{field}: {reason}")]
    Field { field: String, reason: String },
}

#[derive(Deserialize)]
struct Envelope {
    v: u32,
}

#[derive(Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
enum WireReport {
    Status {
        #[allow(dead_code)]
        v: u32,
        handle: u64,
        state: WireState,
        #[serde(default)]
        reason: Option<String>,
    },
    Perception {
        #[allow(dead_code)]
        v: u32,
        atoms: Vec<WireAtom>,
    },
}

#[derive(Deserialize)]
#[serde(rename_all = "snake_case")]
enum WireState {
    Running,
    Success,
    Failure,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct WireAtom {
    atom: String,
    holds: bool,
}

/// Decodes and checks one report: the version, the fields, and every atom
/// against the domain (a known predicate over known objects of the right
/// types, and not a static one: the scenario's fixed facts are not perceived).
pub fn decode_report(bytes: &[u8], d: &Domain) -> Result<ExecReport, ExecError> {
    if bytes.len() > EXEC_MAX_BYTES {
        return Err(ExecError::TooLarge(bytes.len()));
    }
    let env: Envelope = serde_json::from_slice(bytes).map_err(|e| ExecError::Json(e.to_string()))?;
    if env.v != EXEC_VERSION {
        return Err(ExecError::Version(env.v));
    }
    let wire: WireReport = serde_json::from_slice(bytes).map_err(|e| ExecError::Json(e.to_string()))?;
    Ok(match wire {
        WireReport::Status {
            handle,
            state,
            reason,
            ..
        } => ExecReport::Status {
            handle: ActionHandle(handle),
            state: match state {
                WireState::Running => ActionState::Running,
                WireState::Success => ActionState::Success,
                WireState::Failure => ActionState::Failure,
            },
            reason: reason.map(|mut r| {
                if r.len() > EXEC_MAX_REASON {
                    let mut cut = EXEC_MAX_REASON;
                    while !r.is_char_boundary(cut) {
                        cut -= 1;
                    }
                    r.truncate(cut);
                }
                r
            }),
        },
        WireReport::Perception { atoms, .. } => {
            if atoms.len() > EXEC_MAX_ATOMS {
                return Err(ExecError::Field {
                    field: "atoms".into(),
                    reason: format!("{} atoms: more than {EXEC_MAX_ATOMS}", atoms.len()),
                });
            }
            let mut out = Vec::with_capacity(atoms.len());
            for (i, a) in atoms.iter().enumerate() {
                let field = || format!("atoms[{i}].atom");
                let lit = d.parse_literal(&a.atom).map_err(|reason| ExecError::Field {
                    field: field(),
                    reason,
                })?;
                if !lit.positive {
                    return Err(ExecError::Field {
                        field: field(),
                        reason: format!("`{}`: give the atom and its truth in `holds`, not `not`", a.atom),
                    });
                }
                if d.is_static(lit.atom.pred) {
                    return Err(ExecError::Field {
                        field: field(),
                        reason: format!(
                            "`{}` is a fixed fact of the scenario, not something perceived",
                            a.atom
                        ),
                    });
                }
                out.push((lit.atom, a.holds));
            }
            ExecReport::Perception(out)
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cafe() -> Domain {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios/cafe.toml");
        let scn = crate::load::load_scenario(&path, crate::load::LoadOptions::default()).unwrap();
        (*scn.domain).clone()
    }

    #[test]
    fn commands_are_json_with_a_version_and_a_type() {
        let c = ExecCommand::halt(ActionHandle(7)).to_json();
        assert_eq!(c, r#"{"type":"halt","v":1,"handle":7}"#);
        let back: ExecCommand = serde_json::from_str(&ExecCommand::sync().to_json()).unwrap();
        assert_eq!(back, ExecCommand::sync());
    }

    #[test]
    fn reports_are_checked_against_the_domain() {
        let d = cafe();
        let ok = br#"{"v":1,"type":"perception","atoms":[{"atom":"on(bottle, counter)","holds":true}]}"#;
        match decode_report(ok, &d).unwrap() {
            ExecReport::Perception(a) => assert_eq!(a.len(), 1),
            other => panic!("{other:?}"),
        }
        let s = br#"{"v":1,"type":"status","handle":3,"state":"success"}"#;
        assert!(matches!(
            decode_report(s, &d).unwrap(),
            ExecReport::Status {
                handle: ActionHandle(3),
                state: ActionState::Success,
                reason: None
            }
        ));
        let cases: [(&[u8], &str); 6] = [
            (
                br#"{"v":2,"type":"status","handle":3,"state":"success"}"#,
                "version 2",
            ),
            (
                br#"{"v":1,"type":"status","handle":3,"state":"done"}"#,
                "unknown variant",
            ),
            (
                br#"{"v":1,"type":"perception","atoms":[{"atom":"on(bottle, moon)","holds":true}]}"#,
                "atoms[0].atom: unknown object `moon`",
            ),
            (
                br#"{"v":1,"type":"perception","atoms":[{"atom":"reaches(arm, counter)","holds":false}]}"#,
                "fixed fact",
            ),
            (
                br#"{"v":1,"type":"perception","atoms":[{"atom":"not on(bottle, counter)","holds":true}]}"#,
                "not `not`",
            ),
            (b"[1,2", "not a JSON report"),
        ];
        for (bytes, want) in cases {
            let e = decode_report(bytes, &d).unwrap_err().to_string();
            assert!(e.contains(want), "{e} should say {want}");
        }
        let big = vec![b' '; EXEC_MAX_BYTES + 1];
        assert_eq!(
            decode_report(&big, &d),
            Err(ExecError::TooLarge(EXEC_MAX_BYTES + 1))
        );
    }
}
