//! The tick engine: the paper's semantics (eq. 1 and its Fallback/Parallel
//! analogues) with Running, over a [`Tree`] it does not own.
//!
//! Composites are reactive (no memory): every tick starts from the root and
//! re-evaluates every condition on the way, so a disturbance is noticed at the
//! next tick. An action that ran last tick and is not reached this tick is
//! halted (its branch was abandoned); one that a patch removes is halted by
//! [`Engine::forget`].

use crate::adapter::RobotAdapter;
use hbt_protocol::action::holds;
use hbt_protocol::message::{ActionHandle, ActionState};
use hbt_protocol::tree::{DelegationId, ExpandedBy, NodeTag};
use hbt_protocol::{AtomSet, GroundAction, NodeId, NodeKind, Status, Tree};
use std::collections::{HashMap, HashSet};

/// What one tick of a tree gave.
#[derive(Clone, Debug, Default)]
pub struct TickOutcome {
    pub status: Option<Status>,
    /// The failure node: the condition whose failure made the tree fail.
    pub failure: Option<u32>,
    /// A condition that failed in a later goal while the current one runs
    /// (see `Engine::tick_with`): the robot can plan it, and ask for help
    /// with it, meanwhile.
    pub lookahead_failure: Option<u32>,
    /// Delegated subtrees that succeeded.
    pub served: Vec<DelegationId>,
    /// Actions started this tick.
    pub started: Vec<(NodeId, GroundAction)>,
    /// Actions that reported failure this tick.
    pub action_failures: Vec<NodeId>,
    /// Actions reached but not started: `may_start` refused them.
    pub held: Vec<NodeId>,
    /// With tracing on: every node ticked and what it returned, in order.
    pub trace: Vec<(NodeId, Status)>,
    /// Nodes visited.
    pub visited: u32,
}

/// Run-time state of a tree: which actions run, under which handles.
#[derive(Debug, Default)]
pub struct Engine {
    running: HashMap<NodeId, ActionHandle>,
    now_running: HashMap<NodeId, ActionHandle>,
    next_handle: u64,
    handle_base: u64,
    /// Record each ticked node's status in `TickOutcome::trace` (for a run
    /// record and the web view; off by default, it costs a push per node).
    pub tracing: bool,
}

struct Ctx<'a> {
    tree: &'a Tree,
    belief: &'a AtomSet,
    adapter: &'a mut dyn RobotAdapter,
    may_start: &'a dyn Fn(&GroundAction) -> bool,
    served: &'a HashSet<DelegationId>,
    /// Planning the later goals: conditions are checked, nothing starts.
    lookahead: bool,
    out: TickOutcome,
}

impl Engine {
    /// `handle_base` keeps handles of different robots apart (robot index << 40).
    pub fn new(handle_base: u64) -> Engine {
        Engine {
            handle_base,
            ..Engine::default()
        }
    }

    /// Ticks the tree once from the root.
    pub fn tick(&mut self, tree: &Tree, belief: &AtomSet, adapter: &mut dyn RobotAdapter) -> TickOutcome {
        self.tick_with(tree, belief, adapter, &|_| true, &HashSet::new())
    }

    /// Ticks the tree once; an action that `may_start` refuses is not started
    /// this tick and counts as Running (it waits, see `Agent`'s protected
    /// conditions). Actions already running are not affected.
    ///
    /// A delegated subtree whose delegation is in `served` (its condition
    /// held once, the requester was told) and whose condition no longer
    /// holds is skipped as a success: the helper does not achieve it again
    /// on its own (the requester has most likely used it up: the arm took
    /// the bottle the rover brought). Alex retires it, or, when the
    /// requester still needs it, retires it so that the requester's failure
    /// node asks again.
    ///
    /// While the root Sequence's current child runs (a goal in progress),
    /// the goals after it are ticked too, to plan, not to act: no action
    /// starts there, and the first condition that fails is
    /// `lookahead_failure`, which the robot extends or asks help for now
    /// (the arm asks for its second item while the first is on its way, so
    /// the carriers deliver both at once). The tree's status is the
    /// current goal's, as in any Sequence.
    pub fn tick_with(
        &mut self,
        tree: &Tree,
        belief: &AtomSet,
        adapter: &mut dyn RobotAdapter,
        may_start: &dyn Fn(&GroundAction) -> bool,
        served: &HashSet<DelegationId>,
    ) -> TickOutcome {
        self.now_running.clear();
        let mut cx = Ctx {
            tree,
            belief,
            adapter,
            may_start,
            served,
            lookahead: false,
            out: TickOutcome::default(),
        };
        let (status, cause) = self.tick_node(&mut cx, Tree::ROOT_SLOT);
        cx.out.status = Some(status);
        if status == Status::Failure {
            cx.out.failure = cause;
        }
        // Halt what ran last tick and was not reached now.
        for (id, h) in self.running.drain() {
            if !self.now_running.contains_key(&id) {
                cx.adapter.halt(h);
            }
        }
        std::mem::swap(&mut self.running, &mut self.now_running);
        cx.out
    }

    /// The node ids of running actions.
    pub fn running(&self) -> impl Iterator<Item = NodeId> + '_ {
        self.running.keys().copied()
    }

    /// Halts the actions among `removed` (nodes a patch took out); true when
    /// there was one.
    pub fn forget(&mut self, removed: &[NodeId], adapter: &mut dyn RobotAdapter) -> bool {
        let mut any = false;
        for id in removed {
            if let Some(h) = self.running.remove(id) {
                adapter.halt(h);
                any = true;
            }
        }
        any
    }

    fn tick_node(&mut self, cx: &mut Ctx<'_>, s: u32) -> (Status, Option<u32>) {
        cx.out.visited += 1;
        let node = cx.tree.slot(s);
        if let NodeTag::Expansion {
            condition,
            by: ExpandedBy::Delegated { delegation, .. },
        } = &node.tag
            && cx.served.contains(delegation)
            && !holds(cx.belief, condition)
        {
            if self.tracing {
                cx.out.trace.push((node.id, Status::Success));
            }
            return (Status::Success, None);
        }
        let result = match &node.kind {
            NodeKind::Sequence => {
                let mut r = (Status::Success, None);
                for (i, &c) in node.children.iter().enumerate() {
                    let x = self.tick_node(cx, c);
                    if x.0 != Status::Success {
                        r = x;
                        // (Not past another robot's delegated work: that
                        // comes first, and planning around it would move
                        // the robot's own goals before it.)
                        let delegated = matches!(
                            cx.tree.slot(c).tag,
                            NodeTag::Expansion {
                                by: ExpandedBy::Delegated { .. },
                                ..
                            }
                        );
                        if x.0 == Status::Running && s == Tree::ROOT_SLOT && !cx.lookahead && !delegated {
                            self.look_ahead(cx, &node.children[i + 1..]);
                        }
                        break;
                    }
                }
                r
            }
            NodeKind::Fallback => {
                let mut r = (Status::Failure, None);
                for &c in &node.children {
                    let x = self.tick_node(cx, c);
                    if x.0 != Status::Failure {
                        r = (x.0, None);
                        break;
                    }
                    // The last failing child's cause is the one to extend.
                    r.1 = x.1;
                }
                r
            }
            NodeKind::Parallel { success_threshold } => {
                let n = node.children.len() as u32;
                let k = (*success_threshold).min(n);
                let (mut ok, mut failed, mut cause) = (0, 0, None);
                for &c in &node.children {
                    let x = self.tick_node(cx, c);
                    match x.0 {
                        Status::Success => ok += 1,
                        Status::Failure => {
                            failed += 1;
                            cause = cause.or(x.1);
                        }
                        Status::Running => {}
                    }
                }
                let status = if ok >= k {
                    Status::Success
                } else if failed > n - k {
                    Status::Failure
                } else {
                    Status::Running
                };
                if status != Status::Running {
                    // A finished Parallel stops the children still running.
                    self.halt_below(cx, s);
                }
                (status, if status == Status::Failure { cause } else { None })
            }
            NodeKind::Condition(lit) => {
                if holds(cx.belief, lit) {
                    (Status::Success, None)
                } else {
                    (Status::Failure, Some(s))
                }
            }
            NodeKind::Wait { condition, .. } => {
                if holds(cx.belief, condition) {
                    (Status::Success, None)
                } else {
                    (Status::Running, None)
                }
            }
            NodeKind::Action(action) => {
                let id = node.id;
                let state = match self
                    .running
                    .get(&id)
                    .copied()
                    .or_else(|| self.now_running.get(&id).copied())
                {
                    Some(h) => {
                        let st = cx.adapter.poll(h);
                        if st == ActionState::Running {
                            self.now_running.insert(id, h);
                        } else {
                            self.running.remove(&id);
                            self.now_running.remove(&id);
                        }
                        st
                    }
                    // Planning ahead: nothing starts.
                    None if cx.lookahead => ActionState::Running,
                    None if !(cx.may_start)(action) => {
                        cx.out.held.push(id);
                        ActionState::Running
                    }
                    None => {
                        let h = ActionHandle(self.handle_base | self.next_handle);
                        self.next_handle += 1;
                        cx.adapter.start(h, action);
                        cx.out.started.push((id, action.clone()));
                        self.now_running.insert(id, h);
                        ActionState::Running
                    }
                };
                match state {
                    ActionState::Running => (Status::Running, None),
                    ActionState::Success => (Status::Success, None),
                    ActionState::Failure => {
                        cx.out.action_failures.push(id);
                        (Status::Failure, None)
                    }
                }
            }
        };
        if self.tracing {
            cx.out.trace.push((node.id, result.0));
        }
        if result.0 == Status::Success
            && let NodeTag::Expansion {
                by: ExpandedBy::Delegated { delegation, .. },
                ..
            } = &node.tag
        {
            cx.out.served.push(*delegation);
        }
        result
    }

    /// Ticks the later goals `rest` to plan them (see `tick_with`), until
    /// one does not succeed.
    fn look_ahead(&mut self, cx: &mut Ctx<'_>, rest: &[u32]) {
        cx.lookahead = true;
        for &d in rest {
            let (st, cause) = self.tick_node(cx, d);
            if st == Status::Failure && cx.out.lookahead_failure.is_none() {
                cx.out.lookahead_failure = cause;
            }
            if st != Status::Success {
                break;
            }
        }
        cx.lookahead = false;
    }

    /// Halts every action running (this tick) below slot `s`.
    fn halt_below(&mut self, cx: &mut Ctx<'_>, s: u32) {
        for &c in &cx.tree.slot(s).children {
            let id = cx.tree.slot(c).id;
            if let Some(h) = self.now_running.remove(&id) {
                self.running.remove(&id);
                cx.adapter.halt(h);
            }
            self.halt_below(cx, c);
        }
    }
}
