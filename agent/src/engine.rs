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
use hbt_protocol::{AtomSet, GroundAction, Literal, NodeId, NodeKind, Status, Tree};
use std::collections::{HashMap, HashSet};

/// How many later goals in progress (planned, or waiting for help asked
/// ahead) the look-ahead passes before it stops: the robot asks for help
/// with a goal while the one before it is still on its way, so a helper's
/// trip overlaps two of the robot's own goals (double buffering: the arm
/// puts one load away while the next lies on its table and a quadruped
/// brings the one after). One (asking only for the next goal) left each arm
/// of the staged depot idle a tick in three (1.43x its lower bound); two
/// brings every depot of `hbt bench scale` within 1.05x; three or more commit
/// helpers to jobs far ahead that a helper freed later would do sooner
/// (1.30x at 5 stations / 10 quadrupeds / 80 items). The paper's, COHERENT's
/// and the random worlds' figures are the same with one and with two.
pub const LOOKAHEAD_GOALS: usize = 2;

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
    /// A condition that failed past a step that waits for another robot,
    /// inside a goal (see [`StartRules::while_waiting`]): the robot may fix
    /// it with its own actions meanwhile; it does not ask for help with it.
    pub waiting_failure: Option<u32>,
    /// A condition that failed in a later step of the step in progress
    /// (see `Engine::look_ahead_in_step`): planned, or asked help for, now.
    pub step_lookahead: Option<u32>,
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

/// Whether an action past a waiting step may start, given the conditions
/// the waiting steps rely on (see [`StartRules::while_waiting`]).
pub type WhileWaiting<'a> = &'a dyn Fn(&GroundAction, &[Literal]) -> bool;

/// Which actions a tick may start.
#[derive(Clone, Copy)]
pub struct StartRules<'a> {
    /// An action it refuses is not started this tick and counts as Running
    /// (it waits, see `Agent`'s protected conditions).
    pub may_start: &'a dyn Fn(NodeId, &GroundAction) -> bool,
    /// Work while waiting: with this, a Sequence whose step waits for
    /// another robot (it is Running, and nothing below it acts: only Wait
    /// nodes hold it) goes on to the steps after it, so that the robot does
    /// its own part meanwhile (the dog walks to the porch while the drone
    /// brings the parcel there, instead of after). Past such a step an
    /// action starts only if this says so, given the conditions that hold
    /// in the waiting steps (they must stay true: the robot at the porch
    /// does not walk away for a later step); else it is Running, unstarted.
    /// Without it, a Sequence stops at its first step that is not done, as
    /// the paper's Sequence does.
    pub while_waiting: Option<WhileWaiting<'a>>,
}

impl StartRules<'_> {
    /// Every action may start; a Sequence stops at its first unfinished step.
    pub fn plain() -> StartRules<'static> {
        StartRules {
            may_start: &|_, _| true,
            while_waiting: None,
        }
    }
}

struct Ctx<'a> {
    tree: &'a Tree,
    belief: &'a AtomSet,
    adapter: &'a mut dyn RobotAdapter,
    rules: StartRules<'a>,
    served: &'a HashSet<DelegationId>,
    /// Planning the later goals: conditions are checked, nothing starts.
    lookahead: bool,
    /// Conditions that held, in ticking order (the waiting steps' share is
    /// what the steps past them must keep).
    held_true: Vec<Literal>,
    /// The length of `held_true` when the first Wait still waiting was met.
    first_wait: Option<usize>,
    /// Conditions of expansions (the robot's extensions, delegated work)
    /// that hold, in ticking order: work done, which a later goal must not
    /// undo while the goal that did it waits.
    achieved: Vec<Literal>,
    /// Past how many waiting steps the tick is (see `StartRules::while_waiting`),
    /// and the conditions those steps rely on.
    waiting: u32,
    keep: Vec<Literal>,
    out: TickOutcome,
}

impl Ctx<'_> {
    /// A condition met (remembered only for work while waiting: the plain
    /// engine's tick does no more than it did).
    fn note_held(&mut self, lit: Literal) {
        if self.rules.while_waiting.is_some() {
            self.held_true.push(lit);
        }
    }

    /// What acts so far this tick: actions running or started, and those held.
    fn activity(&self, engine: &Engine) -> usize {
        engine.now_running.len() + self.out.held.len()
    }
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
        self.tick_with(tree, belief, adapter, StartRules::plain(), &HashSet::new())
    }

    /// Ticks the tree once, starting actions as `rules` allow (see
    /// [`StartRules`]). Actions already running are not affected.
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
    /// the carriers deliver both at once). The look-ahead passes up to
    /// [`LOOKAHEAD_GOALS`] later goals in progress. The tree's status is
    /// the current goal's, as in any Sequence.
    pub fn tick_with(
        &mut self,
        tree: &Tree,
        belief: &AtomSet,
        adapter: &mut dyn RobotAdapter,
        rules: StartRules<'_>,
        served: &HashSet<DelegationId>,
    ) -> TickOutcome {
        self.now_running.clear();
        let mut cx = Ctx {
            tree,
            belief,
            adapter,
            rules,
            served,
            lookahead: false,
            held_true: Vec::new(),
            first_wait: None,
            achieved: Vec::new(),
            waiting: 0,
            keep: Vec::new(),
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
                // Past a waiting step: the length of `keep` to restore.
                let mut past_wait: Option<usize> = None;
                let seq_from = cx.held_true.len();
                for (i, &c) in node.children.iter().enumerate() {
                    let (acting, held_from, achieved_from) =
                        (cx.activity(self), cx.held_true.len(), cx.achieved.len());
                    let outer_wait = cx.first_wait.take();
                    let x = self.tick_node(cx, c);
                    let wait_at = cx.first_wait.unwrap_or(cx.held_true.len());
                    cx.first_wait = outer_wait.or(cx.first_wait);
                    if past_wait.is_some() {
                        // A later step: done, or where the robot works
                        // meanwhile; the Sequence still waits.
                        if x.0 == Status::Failure {
                            let slot = if s == Tree::ROOT_SLOT {
                                &mut cx.out.lookahead_failure
                            } else {
                                &mut cx.out.waiting_failure
                            };
                            *slot = slot.or(x.1);
                        }
                        if x.0 == Status::Success {
                            continue;
                        }
                        break;
                    }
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
                        let blocked = x.0 == Status::Running && cx.activity(self) == acting;
                        if blocked && cx.rules.while_waiting.is_some() && !cx.lookahead && !delegated {
                            past_wait = Some(cx.keep.len());
                            cx.waiting += 1;
                            // What the waiting step relies on stays true.
                            // Inside a goal that is every condition on its
                            // way, from the Sequence's first step (the dog at the porch, waiting for the
                            // parcel there, does not walk on to where it
                            // will carry it). A later goal keeps what the
                            // waiting goal needs up to its wait and the work
                            // it has done (the apple the arm took while the
                            // basket comes), and may borrow the rest (the
                            // arm's free hand: it puts the letter away and
                            // has it free again).
                            if s == Tree::ROOT_SLOT {
                                let from = cx.keep.len();
                                cx.keep
                                    .extend_from_slice(&cx.held_true[held_from..wait_at.max(held_from)]);
                                for l in &cx.achieved[achieved_from..] {
                                    if !cx.keep[from..].contains(l) {
                                        cx.keep.push(*l);
                                    }
                                }
                            } else {
                                cx.keep.extend_from_slice(&cx.held_true[seq_from..]);
                            }
                            continue;
                        }
                        if x.0 == Status::Running && s == Tree::ROOT_SLOT && !cx.lookahead && !delegated {
                            self.look_ahead(cx, &node.children[i + 1..]);
                        } else if x.0 == Status::Running
                            && !cx.lookahead
                            && cx.waiting == 0
                            && cx.out.step_lookahead.is_none()
                        {
                            self.look_ahead_in_step(cx, &node.children[i + 1..]);
                        }
                        break;
                    }
                }
                if let Some(n) = past_wait {
                    cx.waiting -= 1;
                    cx.keep.truncate(n);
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
                    cx.note_held(*lit);
                    (Status::Success, None)
                } else {
                    (Status::Failure, Some(s))
                }
            }
            NodeKind::Wait { condition, .. } => {
                if holds(cx.belief, condition) {
                    cx.note_held(*condition);
                    (Status::Success, None)
                } else {
                    cx.first_wait.get_or_insert(cx.held_true.len());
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
                    // Past a waiting step: only what keeps that step's
                    // conditions and can run now (else it waits, unstarted).
                    None if cx.waiting > 0
                        && !cx.rules.while_waiting.is_some_and(|ok| ok(action, &cx.keep)) =>
                    {
                        ActionState::Running
                    }
                    None if !(cx.rules.may_start)(id, action) => {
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
        if let NodeTag::Expansion { condition, .. } = &node.tag
            && cx.rules.while_waiting.is_some()
            && holds(cx.belief, condition)
        {
            cx.achieved.push(*condition);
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
    /// one fails or [`LOOKAHEAD_GOALS`] of them are in progress.
    fn look_ahead(&mut self, cx: &mut Ctx<'_>, rest: &[u32]) {
        cx.lookahead = true;
        let mut pending = 0;
        for &d in rest {
            let (st, cause) = self.tick_node(cx, d);
            if st == Status::Failure && cx.out.lookahead_failure.is_none() {
                cx.out.lookahead_failure = cause;
            }
            if st == Status::Failure {
                break;
            }
            if st == Status::Running {
                pending += 1;
                if pending >= LOOKAHEAD_GOALS {
                    break;
                }
            }
        }
        cx.lookahead = false;
    }

    /// Ticks the later steps `rest` of a step in progress to plan them (the
    /// innermost Sequence that runs; nothing starts): the first condition
    /// that fails is `step_lookahead`. The dog opening the cabinet for the
    /// letter asks for the letter now, not once the cabinet is open, so the
    /// drone flies meanwhile.
    fn look_ahead_in_step(&mut self, cx: &mut Ctx<'_>, rest: &[u32]) {
        cx.lookahead = true;
        for &d in rest {
            let (st, cause) = self.tick_node(cx, d);
            if st == Status::Failure {
                cx.out.step_lookahead = cause;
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
