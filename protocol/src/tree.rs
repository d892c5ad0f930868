//! The behavior tree as data.
//!
//! A [`Tree`] is an arena of nodes with stable [`NodeId`]s that survive patches,
//! a version that every applied patch increments, and the ids of the patches
//! already applied. It knows nothing of running: what is running lives in the
//! agent's engine, keyed by node id (bonsai-bt's split of `Behavior` and `State`).
//! A [`Subtree`] is the nested, serializable form that patches and snapshots carry.

use crate::action::GroundAction;

use crate::atom::Literal;
use crate::patch::{Patch, PatchError, PatchId, PatchOp};
use crate::symbols::RobotIdx;
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, HashSet};
use std::fmt;

/// A node id, unique within a mission: the creator in the top 16 bits (0 for
/// Alex, 1 + robot index for a robot) and the creator's counter below.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct NodeId(pub u64);

impl NodeId {
    /// Every tree's root: a Sequence that exists from the start and is never removed.
    pub const ROOT: NodeId = NodeId(0);

    pub fn creator(self) -> u16 {
        (self.0 >> 48) as u16
    }
}

impl fmt::Display for NodeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.creator() {
            0 => write!(f, "a{}", self.0 & 0xffff_ffff_ffff),
            c => write!(f, "r{}.{}", c - 1, self.0 & 0xffff_ffff_ffff),
        }
    }
}

/// Identifies one delegation: a failed condition of a requester handed to a helper.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct DelegationId(pub u64);

impl fmt::Display for DelegationId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "d{}", self.0)
    }
}

/// Hands out ids for one creator (Alex or one robot): node ids, patch ids.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct IdAllocator {
    creator: u16,
    next: u64,
}

impl IdAllocator {
    pub fn alex() -> IdAllocator {
        // Alex's counter starts at 1: 0 is the root.
        IdAllocator { creator: 0, next: 1 }
    }

    pub fn robot(r: RobotIdx) -> IdAllocator {
        IdAllocator {
            creator: r.0 + 1,
            next: 0,
        }
    }

    fn next_raw(&mut self) -> u64 {
        let v = ((self.creator as u64) << 48) | self.next;
        self.next += 1;
        v
    }

    pub fn node(&mut self) -> NodeId {
        NodeId(self.next_raw())
    }

    pub fn patch(&mut self) -> PatchId {
        PatchId(self.next_raw())
    }

    /// Moves the counter past every id of this creator in `tree`, so that a
    /// restarted robot (whose tree came back from Alex) never hands out an id
    /// its earlier life already used.
    pub fn resume_after(&mut self, tree: &Tree) {
        for s in tree.preorder() {
            let id = tree.slot(s).id.0;
            if id >> 48 == self.creator as u64 {
                self.next = self.next.max((id & ((1 << 48) - 1)) + 1);
            }
        }
    }
}

/// What a node does when ticked.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum NodeKind {
    /// Ticks children in order; fails or runs with the first child that does.
    Sequence,
    /// Ticks children in order; succeeds or runs with the first child that does.
    Fallback,
    /// Ticks every child; succeeds when `success_threshold` children succeeded,
    /// fails when so many failed that the threshold can no longer be met.
    Parallel { success_threshold: u32 },
    /// Success when the literal holds in the robot's belief, else Failure.
    Condition(Literal),
    /// Runs a ground action through the robot's adapter.
    Action(GroundAction),
    /// Waits for a condition that `helper` is achieving for this robot:
    /// Success when it holds, Running otherwise.
    Wait {
        condition: Literal,
        delegation: DelegationId,
        helper: RobotIdx,
    },
}

impl NodeKind {
    pub fn is_composite(&self) -> bool {
        matches!(
            self,
            NodeKind::Sequence | NodeKind::Fallback | NodeKind::Parallel { .. }
        )
    }
}

/// Where a subtree came from, for reports and viewers.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum NodeTag {
    None,
    /// A goal condition placed by task initialization.
    Goal,
    /// `Fallback(c, Sequence(pre..., a))` built by an extension.
    Expansion {
        condition: Literal,
        by: ExpandedBy,
    },
}

#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ExpandedBy {
    /// The robot extended its own tree.
    Local,
    /// Alex delegated the condition from `requester` to this robot.
    Delegated {
        delegation: DelegationId,
        requester: RobotIdx,
    },
}

/// A tree in nested form, with ids: what patches and snapshots carry.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Subtree {
    pub id: NodeId,
    pub kind: NodeKind,
    pub tag: NodeTag,
    pub children: Vec<Subtree>,
}

impl Subtree {
    pub fn leaf(id: NodeId, kind: NodeKind) -> Subtree {
        Subtree {
            id,
            kind,
            tag: NodeTag::None,
            children: Vec::new(),
        }
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        1 + self.children.iter().map(Subtree::len).sum::<usize>()
    }

    pub fn is_empty(&self) -> bool {
        false
    }

    fn ids(&self, out: &mut Vec<NodeId>) {
        out.push(self.id);
        for c in &self.children {
            c.ids(out);
        }
    }
}

const NO_PARENT: u32 = u32::MAX;

/// One node in the arena.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Slot {
    pub id: NodeId,
    pub kind: NodeKind,
    pub tag: NodeTag,
    pub parent: u32,
    pub children: Vec<u32>,
    live: bool,
}

/// What applying a patch did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Applied {
    /// The ids of every node the patch took out of the tree (so that the engine
    /// can halt a running action among them).
    pub removed: Vec<NodeId>,
    pub version: u64,
}

/// A behavior tree with stable node ids, a version and a log of applied
/// patches. Serialized as it is (arena, free list and all) for Alex's
/// journal snapshot, so that a restored mirror is the same value.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Tree {
    version: u64,
    slots: Vec<Slot>,
    free: Vec<u32>,
    index: HashMap<NodeId, u32>,
    applied: HashSet<PatchId>,
}

impl Default for Tree {
    fn default() -> Self {
        Tree::new()
    }
}

impl Tree {
    /// A tree of version 0 whose root is an empty Sequence (which succeeds).
    pub fn new() -> Tree {
        let mut t = Tree {
            version: 0,
            slots: Vec::new(),
            free: Vec::new(),
            index: HashMap::new(),
            applied: HashSet::new(),
        };
        t.alloc(NodeId::ROOT, NodeKind::Sequence, NodeTag::None, NO_PARENT);
        t
    }

    /// Rebuilds a tree from a snapshot (a resync from Alex's mirror).
    pub fn from_snapshot(version: u64, root: &Subtree) -> Result<Tree, PatchError> {
        if root.id != NodeId::ROOT || root.kind != NodeKind::Sequence {
            return Err(PatchError::RootImmutable);
        }
        let mut t = Tree::new();
        t.version = version;
        let mut ids = Vec::new();
        root.ids(&mut ids);
        let mut seen = HashSet::new();
        for id in ids {
            if !seen.insert(id) {
                return Err(PatchError::DuplicateNodeId(id));
            }
        }
        for c in &root.children {
            t.insert_subtree(0, c);
        }
        Ok(t)
    }

    pub fn version(&self) -> u64 {
        self.version
    }

    /// The root's slot (always 0).
    pub const ROOT_SLOT: u32 = 0;

    #[inline]
    pub fn slot(&self, s: u32) -> &Slot {
        &self.slots[s as usize]
    }

    /// Number of slots (live or free): an upper bound for per-slot side tables.
    pub fn capacity(&self) -> usize {
        self.slots.len()
    }

    pub fn find(&self, id: NodeId) -> Option<u32> {
        self.index.get(&id).copied()
    }

    pub fn contains(&self, id: NodeId) -> bool {
        self.index.contains_key(&id)
    }

    /// Number of nodes in the tree.
    pub fn len(&self) -> usize {
        self.index.len()
    }

    pub fn is_empty(&self) -> bool {
        false
    }

    pub fn has_applied(&self, id: PatchId) -> bool {
        self.applied.contains(&id)
    }

    /// Records patches as applied without applying them: a tree rebuilt from
    /// a snapshot that already includes them (see `TreeState`).
    pub fn mark_applied(&mut self, ids: &[PatchId]) {
        self.applied.extend(ids.iter().copied());
    }

    /// The condition slot `s` checks: a condition's or wait's literal, or the
    /// condition an expansion achieves (what a Sequence relies on there).
    pub fn checked_condition(&self, s: u32) -> Option<Literal> {
        let n = self.slot(s);
        match (&n.kind, &n.tag) {
            (NodeKind::Condition(l), _) | (NodeKind::Wait { condition: l, .. }, _) => Some(*l),
            (_, NodeTag::Expansion { condition, .. }) => Some(*condition),
            _ => None,
        }
    }

    /// The parent's slot, `None` for the root.
    pub fn parent(&self, s: u32) -> Option<u32> {
        let p = self.slots[s as usize].parent;
        (p != NO_PARENT).then_some(p)
    }

    /// Slots in depth-first pre-order from the root.
    pub fn preorder(&self) -> Vec<u32> {
        let mut out = Vec::with_capacity(self.len());
        let mut stack = vec![Self::ROOT_SLOT];
        while let Some(s) = stack.pop() {
            out.push(s);
            stack.extend(self.slots[s as usize].children.iter().rev());
        }
        out
    }

    /// The nested form of the subtree at `s`.
    pub fn subtree(&self, s: u32) -> Subtree {
        let n = &self.slots[s as usize];
        Subtree {
            id: n.id,
            kind: n.kind.clone(),
            tag: n.tag.clone(),
            children: n.children.iter().map(|c| self.subtree(*c)).collect(),
        }
    }

    /// The goals this tick has passed before reaching slot `s`: the
    /// conditions of the root Sequence's children before the one `s` is
    /// under (goals met earlier in the tree's order). The next tick checks
    /// them again, so an achiever for `s` that undoes one makes work (or,
    /// done over and over, a livelock). Conditions passed deeper down are
    /// left out: undoing one of those (putting down what the robot holds to
    /// open a door) is how a branch makes room for its next step.
    pub fn goals_passed_before(&self, s: u32) -> Vec<crate::Literal> {
        let mut child = s;
        while let Some(p) = self.parent(child) {
            if p == Self::ROOT_SLOT {
                break;
            }
            child = p;
        }
        let root = self.slot(Self::ROOT_SLOT);
        if child == Self::ROOT_SLOT || !matches!(root.kind, NodeKind::Sequence) {
            return Vec::new();
        }
        root.children
            .iter()
            .take_while(|c| **c != child)
            .filter_map(|c| self.checked_condition(*c))
            .collect()
    }

    /// The conditions that the expansions above slot `s` achieve, nearest
    /// first: an achiever for `s` that needs one of them undone would go round
    /// in a cycle.
    pub fn ancestor_conditions(&self, s: u32) -> Vec<crate::Literal> {
        let mut out = Vec::new();
        let mut cur = self.parent(s);
        while let Some(p) = cur {
            if let NodeTag::Expansion { condition, .. } = &self.slot(p).tag {
                out.push(*condition);
            }
            cur = self.parent(p);
        }
        out
    }

    pub fn snapshot(&self) -> Subtree {
        self.subtree(Self::ROOT_SLOT)
    }

    fn alloc(&mut self, id: NodeId, kind: NodeKind, tag: NodeTag, parent: u32) -> u32 {
        let slot = Slot {
            id,
            kind,
            tag,
            parent,
            children: Vec::new(),
            live: true,
        };
        let s = match self.free.pop() {
            Some(s) => {
                self.slots[s as usize] = slot;
                s
            }
            None => {
                self.slots.push(slot);
                (self.slots.len() - 1) as u32
            }
        };
        self.index.insert(id, s);
        s
    }

    /// Adds `sub` under `parent` (at the end of its children) and returns its slot.
    fn insert_subtree(&mut self, parent: u32, sub: &Subtree) -> u32 {
        let s = self.alloc(sub.id, sub.kind.clone(), sub.tag.clone(), parent);
        if parent != NO_PARENT {
            self.slots[parent as usize].children.push(s);
        }
        for c in &sub.children {
            self.insert_subtree(s, c);
        }
        s
    }

    fn free_subtree(&mut self, s: u32, removed: &mut Vec<NodeId>) {
        let children = std::mem::take(&mut self.slots[s as usize].children);
        for c in children {
            self.free_subtree(c, removed);
        }
        let n = &mut self.slots[s as usize];
        n.live = false;
        removed.push(n.id);
        self.index.remove(&n.id);
        self.free.push(s);
    }

    /// Checks a patch without changing anything. Ops may only name nodes that
    /// exist before the patch and are not removed by an earlier op of it; new
    /// ids must be unique in the patch and absent from the tree.
    pub fn validate(&self, patch: &Patch) -> Result<(), PatchError> {
        if self.applied.contains(&patch.id) {
            return Err(PatchError::Duplicate(patch.id));
        }
        if patch.base_version != self.version {
            return Err(PatchError::Stale {
                patch: patch.id,
                base: patch.base_version,
                current: self.version,
            });
        }
        // The tree as the earlier ops of this patch leave it, without
        // changing it: slots removed or replaced (with everything under them),
        // slots moved to a new parent, and children gained (+) or lost (-)
        // per parent slot. Whether a node is still there is a walk up its
        // (moved) parents, so a node moved out of a subtree before the subtree
        // goes stays, and one moved into it goes with it.
        let mut removed: HashSet<u32> = HashSet::new();
        let mut moved: HashMap<u32, u32> = HashMap::new();
        let mut grown: HashMap<u32, isize> = HashMap::new();
        let mut new_ids: HashSet<NodeId> = HashSet::new();
        let parent_of = |s: u32, moved: &HashMap<u32, u32>| -> Option<u32> {
            match moved.get(&s) {
                Some(p) => Some(*p),
                None => self.parent(s),
            }
        };
        let live =
            |id: NodeId, removed: &HashSet<u32>, moved: &HashMap<u32, u32>| -> Result<u32, PatchError> {
                let s = *self.index.get(&id).ok_or(PatchError::UnknownNode(id))?;
                let mut cur = Some(s);
                while let Some(c) = cur {
                    if removed.contains(&c) {
                        return Err(PatchError::UnknownNode(id));
                    }
                    cur = parent_of(c, moved);
                }
                Ok(s)
            };
        let check_new = |sub: &Subtree, new_ids: &mut HashSet<NodeId>| -> Result<(), PatchError> {
            let mut ids = Vec::new();
            sub.ids(&mut ids);
            for id in ids {
                if self.index.contains_key(&id) || !new_ids.insert(id) {
                    return Err(PatchError::DuplicateNodeId(id));
                }
            }
            Ok(())
        };
        let len_of = |s: u32, grown: &HashMap<u32, isize>| -> u32 {
            (self.slots[s as usize].children.len() as isize + grown.get(&s).copied().unwrap_or(0)) as u32
        };
        for op in &patch.ops {
            match op {
                PatchOp::Replace { target, subtree } => {
                    let s = live(*target, &removed, &moved)?;
                    if s == Self::ROOT_SLOT {
                        return Err(PatchError::RootImmutable);
                    }
                    check_new(subtree, &mut new_ids)?;
                    removed.insert(s);
                }
                PatchOp::Insert {
                    parent,
                    index,
                    subtree,
                } => {
                    let s = live(*parent, &removed, &moved)?;
                    if !self.slots[s as usize].kind.is_composite() {
                        return Err(PatchError::NotComposite(*parent));
                    }
                    let len = len_of(s, &grown);
                    if *index > len {
                        return Err(PatchError::IndexOutOfRange {
                            parent: *parent,
                            index: *index,
                            len,
                        });
                    }
                    check_new(subtree, &mut new_ids)?;
                    *grown.entry(s).or_insert(0) += 1;
                }
                PatchOp::Remove { target } => {
                    let s = live(*target, &removed, &moved)?;
                    if s == Self::ROOT_SLOT {
                        return Err(PatchError::RootImmutable);
                    }
                    let old = parent_of(s, &moved).expect("a non-root node has a parent");
                    *grown.entry(old).or_insert(0) -= 1;
                    removed.insert(s);
                }
                PatchOp::Move {
                    target,
                    parent,
                    index,
                } => {
                    let s = live(*target, &removed, &moved)?;
                    let p = live(*parent, &removed, &moved)?;
                    if s == Self::ROOT_SLOT {
                        return Err(PatchError::RootImmutable);
                    }
                    if !self.slots[p as usize].kind.is_composite() {
                        return Err(PatchError::NotComposite(*parent));
                    }
                    let mut up = Some(p);
                    while let Some(u) = up {
                        if u == s {
                            return Err(PatchError::MoveIntoItself(*target));
                        }
                        up = parent_of(u, &moved);
                    }
                    let old = parent_of(s, &moved).expect("a non-root node has a parent");
                    *grown.entry(old).or_insert(0) -= 1;
                    let len = len_of(p, &grown);
                    if *index > len {
                        return Err(PatchError::IndexOutOfRange {
                            parent: *parent,
                            index: *index,
                            len,
                        });
                    }
                    *grown.entry(p).or_insert(0) += 1;
                    moved.insert(s, p);
                }
            }
        }
        Ok(())
    }

    /// Applies a patch atomically: on any error nothing changes. Applying a patch
    /// whose id was already applied returns [`PatchError::Duplicate`].
    pub fn apply(&mut self, patch: &Patch) -> Result<Applied, PatchError> {
        self.validate(patch)?;
        let mut removed = Vec::new();
        for op in &patch.ops {
            match op {
                PatchOp::Replace { target, subtree } => {
                    let s = self.index[target];
                    let parent = self.slots[s as usize].parent;
                    let pos = self.slots[parent as usize]
                        .children
                        .iter()
                        .position(|c| *c == s)
                        .expect("child of its parent");
                    self.free_subtree(s, &mut removed);
                    let new = self.insert_subtree(parent, subtree);
                    let children = &mut self.slots[parent as usize].children;
                    children.pop();
                    children[pos] = new;
                }
                PatchOp::Insert {
                    parent,
                    index,
                    subtree,
                } => {
                    let p = self.index[parent];
                    let new = self.insert_subtree(p, subtree);
                    let children = &mut self.slots[p as usize].children;
                    children.pop();
                    children.insert(*index as usize, new);
                }
                PatchOp::Remove { target } => {
                    let s = self.index[target];
                    let parent = self.slots[s as usize].parent;
                    self.slots[parent as usize].children.retain(|c| *c != s);
                    self.free_subtree(s, &mut removed);
                }
                PatchOp::Move {
                    target,
                    parent,
                    index,
                } => {
                    let s = self.index[target];
                    let old = self.slots[s as usize].parent;
                    self.slots[old as usize].children.retain(|c| *c != s);
                    let p = self.index[parent];
                    self.slots[p as usize].children.insert(*index as usize, s);
                    self.slots[s as usize].parent = p;
                }
            }
        }
        self.version += 1;
        self.applied.insert(patch.id);
        Ok(Applied {
            removed,
            version: self.version,
        })
    }

    /// Whether slot `s` is in the tree (not freed).
    pub fn is_live(&self, s: u32) -> bool {
        self.slots.get(s as usize).is_some_and(|n| n.live)
    }
}

/// Builds the PA-BT expansion `Fallback(c, Sequence(pre..., action))` with
/// fresh ids: the shape of every extension, local or delegated.
pub fn expansion_subtree(
    condition: Literal,
    pre: &[Literal],
    action: &GroundAction,
    by: ExpandedBy,
    ids: &mut IdAllocator,
) -> Subtree {
    let fallback = ids.node();
    let cond = Subtree::leaf(ids.node(), NodeKind::Condition(condition));
    let seq = ids.node();
    let mut steps: Vec<Subtree> = pre
        .iter()
        .map(|p| Subtree::leaf(ids.node(), NodeKind::Condition(*p)))
        .collect();
    steps.push(Subtree::leaf(ids.node(), NodeKind::Action(action.clone())));
    Subtree {
        id: fallback,
        kind: NodeKind::Fallback,
        tag: NodeTag::Expansion { condition, by },
        children: vec![
            cond,
            Subtree {
                id: seq,
                kind: NodeKind::Sequence,
                tag: NodeTag::None,
                children: steps,
            },
        ],
    }
}
