//! The agent role: one robot's tree, belief, engine and adapter, as a sans-IO
//! state machine. It takes tick messages and patches, and gives tick reports,
//! patch acks and (through its adapter) action commands.

use crate::adapter::RobotAdapter;
use crate::engine::{Engine, StartRules};
use crate::extension::{
    conflict_at_start, extend_locally, reground, reground_above, resolve_conflict, shortcut_at_start,
};
use hbt_planning::Planner;
use hbt_protocol::belief::Belief;
use hbt_protocol::message::{
    CallHelp, FailureNode, Join, LocalExtension, PatchAck, PatchMsg, TickMsg, TickReport, TreeState,
};
use hbt_protocol::tree::{DelegationId, IdAllocator};
use hbt_protocol::{NodeId, NodeKind, PatchError, PatchOp, RobotIdx, Status, Subtree, Tree};
use std::collections::HashSet;
use std::sync::Arc;

/// Local extensions one robot may make within one tick before it stops and
/// reports (a bound on work per tick, not on the mission).
pub const MAX_EXTENSIONS_PER_TICK: usize = 64;

/// Ticks a robot waits for the conditions others rely on (`TickMsg::protect`
/// and its own delegated ones) before it acts anyway: two robots that each
/// wait for the other would otherwise wait forever.
pub const MAX_HOLD_TICKS: u32 = 20;

pub struct Agent<A: RobotAdapter> {
    robot: RobotIdx,
    planner: Arc<Planner>,
    tree: Tree,
    belief: Belief,
    engine: Engine,
    adapter: A,
    ids: IdAllocator,
    /// Failure nodes already reported with a call for help.
    helped: HashSet<NodeId>,
    /// Waits for help Alex offered (a branch of this robot's own handed to
    /// a less busy one), not asked for.
    offered: HashSet<NodeId>,
    /// Delegations already reported as served.
    served: HashSet<DelegationId>,
    last_visited: u32,
    /// Consecutive ticks in which the robot held back an action.
    held_for: u32,
    /// With tracing: the nodes the last tick visited and their statuses.
    last_trace: Vec<(NodeId, Status)>,
    /// Patches that came again (Alex resends one whose ack it did not get):
    /// the tree knows every id it applied; these are acknowledged again,
    /// not applied twice.
    duplicate_patches: u64,
    /// Patches whose application halted or started an action: a copy's ack
    /// says so again, so that the sim still waits for those commands.
    halting: HashSet<hbt_protocol::PatchId>,
    /// This tick's passes after patches, by patch: a copy's ack carries its
    /// pass again (Alex resends a patch whose ack was lost, and the pass's
    /// extensions must reach his mirror).
    passes: Vec<(hbt_protocol::PatchId, Box<TickReport>)>,
    /// The tick in progress (its number, observation and protections):
    /// a patch that comes within it is acted on in it (see `on_patch`).
    current: Option<TickMsg>,
}

impl<A: RobotAdapter> Agent<A> {
    pub fn new(robot: RobotIdx, planner: Arc<Planner>, adapter: A) -> Agent<A> {
        Agent {
            belief: Belief::new(planner.statics().clone()),
            robot,
            planner,
            tree: Tree::new(),
            engine: Engine::new((robot.0 as u64) << 40),
            adapter,
            ids: IdAllocator::robot(robot),
            helped: HashSet::new(),
            offered: HashSet::new(),
            served: HashSet::new(),
            last_visited: 0,
            held_for: 0,
            last_trace: Vec::new(),
            duplicate_patches: 0,
            halting: HashSet::new(),
            current: None,
            passes: Vec::new(),
        }
    }

    /// Failure nodes already reported with a call for help are reported again
    /// at the next tick: Alex may have lost those calls (it restarted while
    /// the clock ran on). One it already answered is no longer in the tree.
    pub fn ask_again_for_help(&mut self) {
        self.helped.clear();
    }

    /// Patches that came again and were acknowledged without applying them.
    pub fn duplicate_patches(&self) -> u64 {
        self.duplicate_patches
    }

    /// Takes Alex's copy of this robot's tree (`TreeState`, the answer to its
    /// query when it joins or rejoins) as its own: the tree, its version, and
    /// the patches it already includes (a copy of one of those that arrives
    /// later is acknowledged, not applied). Nothing of an earlier life stays:
    /// no running action, no call for help pending.
    pub fn restore(&mut self, state: &TreeState) -> Result<(), PatchError> {
        let mut tree = Tree::from_snapshot(state.version, &state.tree)?;
        tree.mark_applied(&state.includes);
        self.ids.resume_after(&tree);
        self.tree = tree;
        self.helped.clear();
        self.offered.clear();
        self.served.clear();
        self.held_for = 0;
        self.current = None;
        Ok(())
    }

    pub fn robot(&self) -> RobotIdx {
        self.robot
    }

    pub fn tree(&self) -> &Tree {
        &self.tree
    }

    pub fn adapter_mut(&mut self) -> &mut A {
        &mut self.adapter
    }

    pub fn belief(&self) -> &Belief {
        &self.belief
    }

    /// Record which nodes each tick visits and what they returned.
    pub fn set_tracing(&mut self, on: bool) {
        self.engine.tracing = on;
    }

    /// With tracing: the last tick's visited nodes and their statuses (the
    /// final pass of the tick, after its extensions).
    pub fn last_trace(&self) -> &[(NodeId, Status)] {
        &self.last_trace
    }

    /// Nodes visited by the last tick (for the engine benchmark and reports).
    pub fn last_visited(&self) -> u32 {
        self.last_visited
    }

    /// The sim's first message: what the robot sees. Returned as the robot's
    /// own join for Alex.
    pub fn join(&mut self, msg: &Join) -> Join {
        if msg.epoch > 0 {
            // A new life: action handles of its own, none running.
            let tracing = self.engine.tracing;
            self.engine = Engine::new(((self.robot.0 as u64) << 40) | ((msg.epoch as u64 & 0xff) << 32));
            self.engine.tracing = tracing;
        }
        self.belief.update(self.planner.domain(), &msg.observation);
        Join {
            robot: self.robot,
            ..msg.clone()
        }
    }

    /// Every action node in `sub` must be one of this robot's own actions
    /// (defence in depth: Alex never sends another's, a forged patch might).
    fn check_actions(&self, sub: &Subtree) -> Result<(), PatchError> {
        if let NodeKind::Action(a) = &sub.kind {
            let kind = self.planner.domain().robot_kind(self.robot);
            if a.robot != self.robot
                || kind
                    .actions
                    .get(a.schema as usize)
                    .is_none_or(|s| s.params.len() != a.args.len())
                || a.args.first() != Some(&self.planner.domain().robots[self.robot.index()].object)
            {
                return Err(PatchError::ForeignAction {
                    action: format!("{a:?}"),
                });
            }
        }
        sub.children.iter().try_for_each(|c| self.check_actions(c))
    }

    /// Applies a patch from Alex, halting any running action it removes.
    ///
    /// The last patch of Alex's answer within a tick (he answers the tick's
    /// calls for help before the sim completes it; `act_now` says it is the
    /// last and what the others rely on now) is acted on in that tick: the
    /// tree
    /// is ticked again on the tick's belief, so that a helper starts its
    /// delegated action at once instead of a tick later, and so does a
    /// robot given a goal that moved to it. That pass is the ack's `pass`
    /// (its extensions and calls for help, which Alex takes as he takes a
    /// report); the commands it gave the adapter go to the sim with the
    /// halts, before the tick ends. A robot busy with an action keeps it
    /// (one action at a time); the decisions of a tick still cost no tick.
    pub fn on_patch(&mut self, msg: &PatchMsg) -> PatchAck {
        if self.tree.has_applied(msg.patch.id) {
            self.duplicate_patches += 1;
            return PatchAck {
                robot: self.robot,
                patch: msg.patch.id,
                result: Ok(self.tree.version()),
                sent_commands: self.halting.contains(&msg.patch.id),
                snapshot: None,
                pass: self
                    .passes
                    .iter()
                    .find(|(id, _)| *id == msg.patch.id)
                    .map(|(_, p)| p.clone()),
            };
        }
        let mut halted = false;
        let result = (|| {
            for op in &msg.patch.ops {
                if let PatchOp::Replace { subtree, .. } | PatchOp::Insert { subtree, .. } = op {
                    self.check_actions(subtree)?;
                }
            }
            // A Wait in place of a branch of the robot's own, not of a
            // call for help: an offer (see `offered`).
            for op in &msg.patch.ops {
                if let PatchOp::Replace { target, subtree } = op
                    && matches!(subtree.kind, NodeKind::Wait { .. })
                    && !self.helped.contains(target)
                {
                    self.offered.insert(subtree.id);
                }
            }
            let applied = self.tree.apply(&msg.patch)?;
            halted = self.engine.forget(&applied.removed, &mut self.adapter);
            self.helped.retain(|id| !applied.removed.contains(id));
            self.offered.retain(|id| !applied.removed.contains(id));
            Ok(applied.version)
        })();
        let pass = match (&result, self.current.clone()) {
            (Ok(_), Some(tick)) if let Some(protect) = &msg.act_now => {
                let tick = TickMsg {
                    protect: protect.clone(),
                    ..tick
                };
                let pass = self.tick_tree(&tick, false);
                self.current = Some(tick);
                Some(Box::new(pass))
            }
            _ => None,
        };
        let sent_commands = halted || pass.as_ref().is_some_and(|p| !p.started.is_empty());
        if sent_commands {
            self.halting.insert(msg.patch.id);
        }
        if let Some(p) = &pass {
            self.passes.push((msg.patch.id, p.clone()));
        }
        PatchAck {
            robot: self.robot,
            patch: msg.patch.id,
            snapshot: matches!(result, Err(PatchError::Stale { .. }))
                .then(|| (self.tree.version(), self.tree.snapshot())),
            result,
            sent_commands,
            pass,
        }
    }

    /// The conditions this robot achieved for others and must keep (besides
    /// those Alex sends with each tick, what the others' trees rely on): those of
    /// the delegated expansions in its tree that hold now. Alex removes such
    /// an expansion once the requester no longer needs the condition (its own
    /// step that needed it is done); until then the robot starts no action
    /// that would undo it (it waits instead), so the helper's own work cannot
    /// take away what the requester is about to use.
    fn protected(&self) -> Vec<hbt_protocol::Literal> {
        self.tree
            .preorder()
            .into_iter()
            .filter_map(|s| match &self.tree.slot(s).tag {
                hbt_protocol::tree::NodeTag::Expansion {
                    condition,
                    by: hbt_protocol::tree::ExpandedBy::Delegated { .. },
                } if hbt_protocol::action::holds(self.belief.state(), condition) => Some(*condition),
                _ => None,
            })
            .collect()
    }

    /// One tick: update the belief, tick the tree, extend it locally while the
    /// robot can, and report failure nodes it cannot fix as calls for help.
    pub fn on_tick(&mut self, msg: &TickMsg) -> TickReport {
        for s in &msg.statuses {
            self.adapter.on_status(s);
        }
        let domain = self.planner.domain().clone();
        self.belief.update(&domain, &msg.observation);
        // Kept for a pass after patches within the tick (the statuses are
        // taken already).
        let tick = TickMsg {
            tick: msg.tick,
            observation: msg.observation.clone(),
            statuses: Vec::new(),
            protect: msg.protect.clone(),
        };
        self.passes.clear();
        let report = self.tick_tree(&tick, true);
        self.current = Some(tick);
        report
    }

    /// Ticks the tree on the current belief (a tick, or a pass after a
    /// patch within it: `first` false, which leaves the hold count alone).
    fn tick_tree(&mut self, msg: &TickMsg, first: bool) -> TickReport {
        let mut report = TickReport {
            robot: self.robot,
            tick: msg.tick,
            tree_version: 0,
            status: Status::Running,
            observation: msg.observation.clone(),
            failures: Vec::new(),
            local: Vec::new(),
            call_help: Vec::new(),
            served: Vec::new(),
            started: Vec::new(),
        };
        let mut costs = None;
        let mut held = false;
        // What the robot must not undo this tick: its served delegations'
        // conditions and what the others rely on (neither changes within a
        // tick: Alex's patches and the next observation come between ticks).
        let mut protected = Vec::new();
        if self.held_for < MAX_HOLD_TICKS {
            protected = self.protected();
            protected.extend(msg.protect.iter().copied());
        }
        let domain = self.planner.domain().clone();
        let me = self.robot;
        for round in 0..=MAX_EXTENSIONS_PER_TICK {
            let belief = &self.belief;
            let tree = &self.tree;
            // PA-BT's conflict rule at the start of an action too, not only
            // when its branch was made: a step grounded while the robot was
            // elsewhere (walk to the counter to put the bottle down, planned
            // at the fridge) would now undo a condition checked before it
            // (being at the oven to open it). Such an action waits; its
            // branch moves before that condition below, and the tick runs
            // again.
            let conflicts = std::cell::RefCell::new(Vec::new());
            let shortcuts = std::cell::RefCell::new(Vec::new());
            let may_start = |id: NodeId, a: &hbt_protocol::GroundAction| {
                if !protected.is_empty() {
                    let effects = a.effects(&domain, belief.state());
                    if protected.iter().any(|l| effects.undoes(l)) {
                        return false;
                    }
                }
                if conflict_at_start(
                    &self.planner,
                    tree,
                    id,
                    a,
                    belief.state(),
                    &mut IdAllocator::robot(me),
                )
                .is_some()
                {
                    conflicts.borrow_mut().push((id, a.clone()));
                    return false;
                }
                // A step towards an extension that another action of the
                // robot's completes now: that one starts instead.
                if let Some(found) = shortcut_at_start(&self.planner, tree, id, a, belief.state(), &protected)
                {
                    shortcuts.borrow_mut().push((id, found));
                    return false;
                }
                true
            };
            // Work while waiting (see `StartRules::while_waiting`): an action
            // past a step that waits for another robot starts when it can run
            // now and undoes nothing that step relies on.
            let while_waiting = |a: &hbt_protocol::GroundAction, keep: &[hbt_protocol::Literal]| {
                a.unmet_pre(&domain, belief.state()).is_none() && {
                    let effects = a.effects(&domain, belief.state());
                    !keep.iter().any(|l| effects.undoes(l))
                }
            };
            let rules = StartRules {
                may_start: &may_start,
                while_waiting: Some(&while_waiting),
            };
            let out = self.engine.tick_with(
                &self.tree,
                self.belief.state(),
                &mut self.adapter,
                rules,
                &self.served,
            );
            let conflicts = conflicts.into_inner();
            let shortcuts = shortcuts.into_inner();
            self.last_visited = out.visited;
            self.last_trace = out.trace;
            held |= out.held.iter().any(|h| {
                !conflicts
                    .iter()
                    .map(|(c, _)| c)
                    .chain(shortcuts.iter().map(|(c, _)| c))
                    .any(|c| c == h)
            });
            if let Some((id, action)) = conflicts.first()
                && round < MAX_EXTENSIONS_PER_TICK
                && let Some((root, condition, mv, before)) = conflict_at_start(
                    &self.planner,
                    &self.tree,
                    *id,
                    action,
                    self.belief.state(),
                    &mut self.ids,
                )
            {
                self.tree
                    .apply(&mv)
                    .expect("a move of the current version applies");
                report.local.push(LocalExtension {
                    node: root,
                    condition,
                    action: action.clone(),
                    patches: vec![mv],
                    moved_before: Some(before),
                });
                continue;
            }
            if let Some((_, found)) = shortcuts.first()
                && round < MAX_EXTENSIONS_PER_TICK
            {
                let patch = found.patch(&self.planner, &self.tree, self.belief.state(), &mut self.ids);
                let applied = self
                    .tree
                    .apply(&patch)
                    .expect("a local patch of the current version applies");
                self.engine.forget(&applied.removed, &mut self.adapter);
                report.local.push(LocalExtension {
                    node: found.target,
                    condition: found.condition,
                    action: found.op.action.clone(),
                    patches: vec![patch],
                    moved_before: None,
                });
                continue;
            }
            report.status = out.status.unwrap_or(Status::Failure);
            for d in out.served {
                if self.served.insert(d) {
                    report.served.push(d);
                }
            }
            report.started.extend(out.started.into_iter().map(|(_, a)| a));
            // A failure in a later goal or a later step of the one in
            // progress (planned ahead) is extended too, or asked help for,
            // but not reordered by the conflict rule: its branch acts later.
            // So is one past a step that waits for another robot, but only
            // by the robot itself (`waiting`: no call for help for it yet).
            let ahead = out.failure.is_none();
            let waiting = ahead && out.lookahead_failure.is_none() && out.waiting_failure.is_some();
            let Some(s) = out
                .failure
                .or(out.lookahead_failure)
                .or(out.waiting_failure)
                .or(out.step_lookahead)
            else {
                break;
            };
            let node = self.tree.slot(s).id;
            let NodeKind::Condition(condition) = self.tree.slot(s).kind else {
                break;
            };
            if self.helped.contains(&node) || round == MAX_EXTENSIONS_PER_TICK {
                break;
            }
            // A condition Alex offered to a helper in another branch (one
            // the robot would have done itself): this branch waits for it
            // too. Done here as well, the robot and its helper each took
            // the thing from the other (BEHAVIOR B+S3 `make_muffins`: the
            // dog bringing the egg to the mixer for one muffin's batter, the
            // manipulator fetching it for the next). Not for help it asked
            // for: that came when it could not, and it may be able to now
            // (a seeded random world took 28 ticks against 21 so).
            let awaited = self.offered.iter().any(|w| {
                self.tree.find(*w).is_some_and(|s| {
                    matches!(&self.tree.slot(s).kind, NodeKind::Wait { condition: c, .. } if *c == condition)
                })
            });
            if awaited && !hbt_protocol::action::holds(self.belief.state(), &condition) {
                break;
            }
            // A step of a later goal that names something the robot does
            // not see is not planned ahead: it may hold where the robot
            // cannot look yet (it walks over first, then sees).
            let inner = self.tree.parent(s) != Some(Tree::ROOT_SLOT);
            if ahead
                && inner
                && condition
                    .atom
                    .used_args()
                    .any(|o| !msg.observation.visible.contains(&o))
            {
                break;
            }
            let costs = costs.get_or_insert_with(|| self.planner.h_add(self.belief.state()));
            report.failures.push(FailureNode { node, condition });
            let extension = reground(
                &self.planner,
                self.robot,
                &self.tree,
                s,
                self.belief.state(),
                costs,
                &mut self.ids,
            )
            .or_else(|| {
                extend_locally(
                    &self.planner,
                    self.robot,
                    &self.tree,
                    s,
                    self.belief.state(),
                    costs,
                    &mut self.ids,
                )
                .map(|(p, a)| (p, a, condition))
            })
            .or_else(|| {
                reground_above(
                    &self.planner,
                    self.robot,
                    &self.tree,
                    s,
                    self.belief.state(),
                    costs,
                    &mut self.ids,
                )
            });
            match extension {
                Some((patch, action, extended)) => {
                    let applied = self
                        .tree
                        .apply(&patch)
                        .expect("a local patch of the current version applies");
                    self.engine.forget(&applied.removed, &mut self.adapter);
                    let root = match &patch.ops[0] {
                        PatchOp::Replace { subtree, .. } => subtree.id,
                        _ => unreachable!("a local extension replaces the failed condition"),
                    };
                    let mut patches = vec![patch];
                    let mut moved_before = None;
                    // Not for a later goal or a later step planned ahead
                    // (their branch acts later), but for work past a wait
                    // in the goal in progress: it acts as soon as the wait
                    // ends (the drone's take-off for the plate, planned
                    // while the arm puts it in the basket, would undo the
                    // landing of its own earlier goal).
                    let conflict = if ahead && !waiting {
                        None
                    } else {
                        resolve_conflict(
                            &self.planner,
                            &self.tree,
                            root,
                            &action,
                            self.belief.state(),
                            &mut self.ids,
                        )
                    };
                    if let Some((mv, before)) = conflict {
                        self.tree
                            .apply(&mv)
                            .expect("a move of the current version applies");
                        patches.push(mv);
                        moved_before = Some(before);
                    }
                    report.local.push(LocalExtension {
                        node,
                        condition: extended,
                        action,
                        patches,
                        moved_before,
                    });
                }
                // A later goal itself failing (not a step of it) is left for
                // when the robot gets to it: asking now would have a helper
                // redo it while the current goal may need it as it is (the
                // drone landing back on the floor while the arm waits for it
                // on the table).
                // (Nor reported: it is a failure node once the robot is there.)
                None if waiting || ahead && self.tree.parent(s) == Some(Tree::ROOT_SLOT) => {
                    report.failures.pop();
                    break;
                }
                None => {
                    self.helped.insert(node);
                    report.call_help.push(CallHelp {
                        node,
                        condition,
                        ancestors: self.tree.ancestor_conditions(s),
                    });
                    break;
                }
            }
        }
        if first {
            self.held_for = if held { self.held_for + 1 } else { 0 };
        }
        report.tree_version = self.tree.version();
        report
    }
}
