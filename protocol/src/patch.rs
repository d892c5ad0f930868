//! Tree patches: the diffs Alex sends to robots and robots report of their own
//! extensions. Each carries a unique id and the tree version it applies to.

use crate::tree::{NodeId, Subtree};
use serde::{Deserialize, Serialize};
use std::fmt;

#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct PatchId(pub u64);

impl fmt::Display for PatchId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "p{:x}", self.0)
    }
}

/// One change to a tree.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum PatchOp {
    /// Put `subtree` where `target` is (`target` and its descendants go).
    Replace { target: NodeId, subtree: Subtree },
    /// Insert `subtree` as child number `index` of the composite `parent`.
    Insert {
        parent: NodeId,
        index: u32,
        subtree: Subtree,
    },
    /// Take `target` and its descendants out.
    Remove { target: NodeId },
    /// Move `target` (with its descendants, ids unchanged, a running action
    /// still running) to be child number `index` of `parent`, counted after
    /// `target` left its place. PA-BT's conflict resolution moves a subtree
    /// left of the condition it would undo.
    Move {
        target: NodeId,
        parent: NodeId,
        index: u32,
    },
}

/// A set of ops applied atomically to the tree of version `base_version`,
/// which then becomes `base_version + 1`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Patch {
    pub id: PatchId,
    pub base_version: u64,
    pub ops: Vec<PatchOp>,
}

/// Why a patch was refused. A refused patch changes nothing.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error, Serialize, Deserialize)]
pub enum PatchError {
    #[error("patch {0} was already applied")]
    Duplicate(PatchId),
    #[error("patch {patch} is for tree version {base}, but the tree is at version {current}")]
    Stale { patch: PatchId, base: u64, current: u64 },
    #[error("no node {0} in the tree")]
    UnknownNode(NodeId),
    #[error("node id {0} is already in the tree or twice in the patch")]
    DuplicateNodeId(NodeId),
    #[error("node {0} is not a composite and cannot take children")]
    NotComposite(NodeId),
    #[error("index {index} is past the {len} children of node {parent}")]
    IndexOutOfRange { parent: NodeId, index: u32, len: u32 },
    #[error("the root cannot be replaced or removed")]
    RootImmutable,
    #[error("node {0} cannot move into its own subtree")]
    MoveIntoItself(NodeId),
    #[error("action {action} is not in this robot's library")]
    ForeignAction { action: String },
}
