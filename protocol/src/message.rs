//! Wire messages: everything the roles exchange. Each role is a state machine
//! that takes these in and gives these out; the drivers only move them.

use crate::action::GroundAction;
use crate::atom::{Atom, Literal};
use crate::patch::{Patch, PatchError, PatchId};
use crate::symbols::{ObjId, RobotIdx};
use crate::tree::{DelegationId, NodeId};
use serde::{Deserialize, Serialize};

/// What a node, or a whole tree, returned from a tick.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Status {
    Success,
    Failure,
    Running,
}

/// What one robot sees at the start of a tick: the objects it can see and the
/// dynamic atoms that hold among them. Atoms about objects it cannot see are
/// absent; the robot keeps what it last knew of them (see `hbt_agent::Belief`).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Observation {
    pub robot: RobotIdx,
    pub tick: u64,
    pub visible: Vec<ObjId>,
    pub atoms: Vec<Atom>,
}

/// Names one start of an action by one robot, so a late status of an earlier
/// run is never taken for the current one.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct ActionHandle(pub u64);

/// Progress of an action.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ActionState {
    Running,
    Success,
    Failure,
}

/// Agent -> sim (or a real robot's adapter): start or halt an action.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ActionCommand {
    Start {
        robot: RobotIdx,
        handle: ActionHandle,
        action: GroundAction,
    },
    Halt {
        robot: RobotIdx,
        handle: ActionHandle,
    },
}

/// Sim -> agent: how an action is doing.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ActionStatus {
    pub robot: RobotIdx,
    pub handle: ActionHandle,
    pub state: ActionState,
    /// Why it failed, when it did.
    pub reason: Option<String>,
}

/// Sim -> agent: the clock. Tick `tick` starts with this observation and the
/// statuses of the robot's actions since the previous tick.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TickMsg {
    pub tick: u64,
    pub observation: Observation,
    pub statuses: Vec<ActionStatus>,
}

/// A failure node: a condition whose failure made the robot's tree fail.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FailureNode {
    pub node: NodeId,
    pub condition: Literal,
}

/// A robot cannot achieve `condition` itself and asks Alex for help.
/// `ancestors` are the conditions its tree is achieving above this one, so that
/// Alex does not pick an achiever that needs one of them undone (a cycle).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct CallHelp {
    pub node: NodeId,
    pub condition: Literal,
    pub ancestors: Vec<Literal>,
}

/// A robot extended its own tree: it replaced `node` (a failed `condition`) by
/// `Fallback(condition, Sequence(pre..., action))`, as `patch`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LocalExtension {
    pub node: NodeId,
    pub condition: Literal,
    pub action: GroundAction,
    pub patch: Patch,
}

/// Agent -> Alex, once per tick: what happened in the robot's tree.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TickReport {
    pub robot: RobotIdx,
    pub tick: u64,
    /// The tree's version after this tick's local extensions.
    pub tree_version: u64,
    pub status: Status,
    pub observation: Observation,
    /// Failure nodes found this tick, each reported once.
    pub failures: Vec<FailureNode>,
    pub local: Vec<LocalExtension>,
    pub call_help: Vec<CallHelp>,
    /// Delegated subtrees that succeeded this tick: their condition holds.
    pub served: Vec<DelegationId>,
    /// Actions started this tick.
    pub started: Vec<GroundAction>,
}

/// Agent -> Alex on start: here I am, and this is what I see.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Join {
    pub robot: RobotIdx,
    pub observation: Observation,
}

/// Alex -> agent.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PatchMsg {
    pub robot: RobotIdx,
    pub patch: Patch,
}

/// Agent -> Alex: a patch applied (the tree's new version) or refused.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PatchAck {
    pub robot: RobotIdx,
    pub patch: PatchId,
    pub result: Result<u64, PatchError>,
}

/// Every message of the protocol.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Message {
    Tick(TickMsg),
    Command(ActionCommand),
    Report(TickReport),
    Join(Join),
    Patch(PatchMsg),
    Ack(PatchAck),
}
