//! Independent extension (PA-BT): a failed condition `c` that the robot's own
//! library can achieve is replaced by `Fallback(c, Sequence(pre(a)..., a))`.

use hbt_planning::{Costs, Operator, Planner, Rank};
use hbt_protocol::action::holds;
use hbt_protocol::tree::{ExpandedBy, IdAllocator, NodeTag, expansion_subtree};
use hbt_protocol::{AtomSet, GroundAction, Literal, NodeKind, Patch, PatchOp, RobotIdx, Tree};

/// The penalty of an achiever for slot `s` that undoes a goal this tick
/// already passed (one that holds, earlier in the root Sequence): such
/// achievers come after every one that does not (putting the first turf
/// back on the lawn to free the gripper for the second would go round).
///
/// In a small world (a kept grounding) the relaxed plans of the achiever's
/// unmet preconditions count too: taking the rag "from the bowl" undoes
/// nothing by itself, but getting the rag into the bowl first takes it
/// off the shelf, where a goal passed wants it; without this the robot
/// kept asking the dog to move the rag into the bowl for it, put it back,
/// and asked again.
fn undo_penalty<'a>(
    planner: &'a Planner,
    tree: &Tree,
    s: u32,
    belief: &'a AtomSet,
    costs: &'a Costs,
) -> impl Fn(&Operator) -> u32 + 'a {
    let passed: Vec<Literal> = tree
        .goals_passed_before(s)
        .into_iter()
        .filter(|l| holds(belief, l))
        .collect();
    let deep = planner.is_grounded() && !passed.is_empty();
    // Per unmet precondition, whether its relaxed plan undoes a goal passed.
    let memo: std::cell::RefCell<std::collections::HashMap<Literal, bool>> = Default::default();
    move |op: &Operator| {
        let undoes = |atom: &hbt_protocol::Atom, positive: bool| {
            passed.iter().any(|p| p.atom == *atom && p.positive != positive)
        };
        if op.effects.iter().any(|e| undoes(&e.atom, e.positive)) {
            return UNDO_PENALTY;
        }
        if deep {
            for pre in op.pre.iter().filter(|l| !holds(belief, l)) {
                let bad = *memo.borrow_mut().entry(*pre).or_insert_with(|| {
                    planner.relaxed_plan_actions(pre, belief, costs).iter().any(|a| {
                        let e = a.effects(planner.domain(), belief);
                        passed.iter().any(|p| e.undoes(p))
                    })
                });
                if bad {
                    return UNDO_PENALTY;
                }
            }
        }
        0
    }
}

/// What an achiever that undoes a condition already passed costs on top:
/// more than any plan here, less than unreachable.
const UNDO_PENALTY: u32 = 1_000_000;

/// What a stuck achiever costs on top when re-grounding (see [`reground`]):
/// more than one that undoes a condition passed.
const STUCK_PENALTY: u32 = 100_000_000;

/// The local extension of the failed condition at slot `s`, if the robot's own
/// library achieves it without a cycle: the patch and the chosen action.
///
/// An action qualifies when every precondition it needs can be achieved by
/// someone on the team (finite h_add over all robots' actions): the robot takes
/// on what it can do itself and leaves the rest to later failure nodes, which
/// may become calls for help. When no action of its own qualifies, the robot
/// asks for help with the condition itself.
pub fn extend_locally(
    planner: &Planner,
    robot: RobotIdx,
    tree: &Tree,
    s: u32,
    belief: &AtomSet,
    costs: &Costs,
    ids: &mut IdAllocator,
) -> Option<(Patch, GroundAction)> {
    let NodeKind::Condition(condition) = tree.slot(s).kind else {
        return None;
    };
    let mut exclude = tree.ancestor_conditions(s);
    exclude.push(condition);
    let undoes = undo_penalty(planner, tree, s, belief, costs);
    let (mut op, cost) =
        planner.best_achiever_penalized(robot, &condition, belief, costs, &exclude, &undoes)?;
    // Among equally cheap achievers, one that also achieves a condition the
    // tick needs next: walking to the counter reaches the cup *and* the
    // tray the cup goes on, walking to the cup reaches the cup alone.
    let next = needed_after(tree, s, belief);
    let helps = |op: &Operator| {
        let hbt_protocol::action::Effects { add, del } = op.action.effects(planner.domain(), belief);
        next.iter().any(|l| {
            if l.positive {
                add.contains(&l.atom)
            } else {
                del.contains(&l.atom) && !add.contains(&l.atom)
            }
        })
    };
    if !next.is_empty() && !helps(&op) {
        let only_helpful = |o: &Operator| {
            if helps(o) { undoes(o) } else { hbt_planning::INF }
        };
        // Only as cheap as the first choice: the search stops where nothing
        // can be (a free hand has thousands of achievers in a warehouse).
        let rank = Rank {
            penalty: &only_helpful,
            below: cost.saturating_add(1),
            ..Rank::default()
        };
        if let Some((o, c)) = planner.best_achiever_by(robot, &condition, belief, costs, &exclude, &rank)
            && c <= cost
        {
            op = o;
        }
    }
    // Small worlds only: in a large one nothing of this runs per extension.
    let later = if planner.is_grounded() {
        later_goals(tree, s)
    } else {
        Vec::new()
    };
    if !later.is_empty() {
        let eligible = |o: &Operator| next.is_empty() || helps(o);
        op = planner.cheapest_for_later_goals(
            robot,
            &condition,
            op,
            cost,
            &later,
            belief,
            costs,
            &exclude,
            &|o| {
                if eligible(o) { undoes(o) } else { hbt_planning::INF }
            },
        );
    }
    let patch = local_expansion(
        planner,
        tree,
        tree.slot(s).id,
        condition,
        &op,
        belief,
        costs,
        &exclude,
        ids,
    );
    Some((patch, op.action.clone()))
}

/// Later goals a tie is weighed against at most.
const MAX_LATER_GOALS: usize = 8;

/// The goals of the root Sequence after the one slot `s` is in, the next
/// [`MAX_LATER_GOALS`] of them: those that hold too, since an achiever
/// may undo one (the pan taken off the counter to be dipped in the oil).
fn later_goals(tree: &Tree, s: u32) -> Vec<Literal> {
    let mut top = s;
    while let Some(p) = tree.parent(top) {
        if p == Tree::ROOT_SLOT {
            break;
        }
        top = p;
    }
    tree.slot(Tree::ROOT_SLOT)
        .children
        .iter()
        .skip_while(|&&c| c != top)
        .skip(1)
        .filter_map(|&c| tree.checked_condition(c))
        .take(MAX_LATER_GOALS)
        .collect()
}

/// The conditions that do not hold and that the Sequences around slot `s`
/// check after the branch holding it, up to (not across) the goal it
/// belongs to: what the tick needs once `s` is achieved.
fn needed_after(tree: &Tree, s: u32, belief: &AtomSet) -> Vec<Literal> {
    let mut out = Vec::new();
    let mut child = s;
    while let Some(p) = tree.parent(child) {
        if p == Tree::ROOT_SLOT {
            break;
        }
        let node = tree.slot(p);
        if matches!(node.kind, NodeKind::Sequence) {
            for &c in node.children.iter().skip_while(|c| **c != child).skip(1) {
                if let Some(l) = tree.checked_condition(c)
                    && !holds(belief, &l)
                    && !out.contains(&l)
                {
                    out.push(l);
                }
            }
        }
        child = p;
    }
    out
}

/// Re-grounding a stale extension. The failed condition at slot `s` is a
/// precondition of the local extension `E` of some condition `c` right above
/// it, grounded when the world was different (`takeoff_from(floor)` for
/// `flying`, while the drone has since landed on a table). When another
/// action of the robot now achieves `c` more cheaply (h_add from the belief)
/// than `E`'s action with its failed precondition, or `E`'s action is stuck
/// (nobody achieves its failed precondition without a condition above it),
/// `E` is replaced by the extension of `c` with that action, instead of
/// extending the precondition.
pub fn reground(
    planner: &Planner,
    robot: RobotIdx,
    tree: &Tree,
    s: u32,
    belief: &AtomSet,
    costs: &Costs,
    ids: &mut IdAllocator,
) -> Option<(Patch, GroundAction, Literal)> {
    let seq = tree.parent(s)?;
    let e = tree.parent(seq)?;
    let NodeTag::Expansion {
        condition,
        by: ExpandedBy::Local,
    } = tree.slot(e).tag
    else {
        return None;
    };
    let NodeKind::Action(old) = &tree.slot(*tree.slot(seq).children.last()?).kind else {
        return None;
    };
    let mut exclude = tree.ancestor_conditions(e);
    exclude.push(condition);
    let undoes = undo_penalty(planner, tree, e, belief, costs);
    // An action with an unmet precondition that nobody can achieve without
    // one of the conditions above it (`landed_on(drone, table)` needs
    // `flying`, the very condition `E` is for) is stuck: any other achiever
    // beats it, even one that undoes a goal passed.
    let stuck = |o: &Operator| {
        o.pre
            .iter()
            .any(|p| !holds(belief, p) && !planner.achievable_without(p, costs, &exclude))
    };
    let penalty = |o: &Operator| undoes(o).saturating_add(if stuck(o) { STUCK_PENALTY } else { 0 });
    let (op, cost) = planner.best_achiever_penalized(robot, &condition, belief, costs, &exclude, &penalty)?;
    if op.action == *old || stuck(&op) {
        return None;
    }
    let old_stuck = tree
        .checked_condition(s)
        .is_some_and(|failed| !planner.achievable_without(&failed, costs, &exclude));
    if !old_stuck {
        let old_cost = planner
            .operators_of(old, &condition)
            .iter()
            .map(|o| planner.op_cost(o, belief, costs).saturating_add(undoes(o)))
            .min()
            .unwrap_or(u32::MAX);
        if cost >= old_cost {
            return None;
        }
    }
    let target = tree.slot(e).id;
    let patch = local_expansion(
        planner, tree, target, condition, &op, belief, costs, &exclude, ids,
    );
    Some((patch, op.action.clone(), condition))
}

/// Re-grounding higher up, for a failed condition at slot `s` that the
/// robot cannot achieve itself (it would call for help): each local
/// extension above it, from the nearest, is tried as [`reground`] tries
/// the one right above. The manipulator that chose to wipe with the paper
/// filter, which the dog has since taken to the bin, would ask for the
/// filter back; a rag at hand now wipes more cheaply, so the wiping is
/// grounded again with the rag instead. The first replacement found wins;
/// the walk is bounded by the tree's depth.
pub fn reground_above(
    planner: &Planner,
    robot: RobotIdx,
    tree: &Tree,
    s: u32,
    belief: &AtomSet,
    costs: &Costs,
    ids: &mut IdAllocator,
) -> Option<(Patch, GroundAction, Literal)> {
    // `s` sits in the Sequence of the extension `e`; `e` in turn sits in
    // the Sequence of the extension above it, which `reground(e)` weighs.
    let mut e = tree.parent(tree.parent(s)?)?;
    loop {
        if !matches!(
            tree.slot(e).tag,
            NodeTag::Expansion {
                by: ExpandedBy::Local,
                ..
            }
        ) {
            return None;
        }
        if let Some(found) = reground(planner, robot, tree, e, belief, costs, ids) {
            return Some(found);
        }
        e = tree.parent(tree.parent(e)?)?;
    }
}

/// A shortcut at the start of an action. `action` (node `action_node`) is
/// a step towards the local extensions above its own: each one's condition
/// `c` waits for `action` and then at least its own action. When another
/// action of the robot makes `c` true and can start now, taking no longer
/// than those two, the extension of `c` is replaced by it, so that it
/// starts instead. Grounded when the towel lay on the floor, the robot's
/// way to fold it was to fold it there; the dog has since put it in the
/// basket the robot stands at, and the robot would take it out, lay it on
/// the floor and fold it there (the dog then putting it back), where it
/// can fold it in the basket at once.
///
/// Not taken when the shortcut undoes a goal passed before (earlier in
/// the root Sequence), a condition checked before it (the conflict rule)
/// or one of `protected`. Only local extensions are weighed, from the
/// nearest up, and the first shortcut found wins; the walk is bounded by
/// the tree's depth. The patch is made by [`Shortcut::patch`], once the
/// tick has found it (the tree does not change in between).
pub fn shortcut_at_start(
    planner: &Planner,
    tree: &Tree,
    action_node: hbt_protocol::NodeId,
    action: &GroundAction,
    belief: &AtomSet,
    protected: &[Literal],
) -> Option<Shortcut> {
    let d = planner.domain();
    let robot = action.robot;
    let is_local = |e: u32| {
        matches!(
            tree.slot(e).tag,
            NodeTag::Expansion {
                by: ExpandedBy::Local,
                ..
            }
        )
    };
    let own = tree.parent(tree.parent(tree.find(action_node)?)?)?;
    if !is_local(own) {
        return None;
    }
    let step = d.schema(action).duration;
    let mut e = tree.parent(tree.parent(own)?)?;
    while is_local(e) {
        let NodeTag::Expansion { condition, .. } = tree.slot(e).tag else {
            return None;
        };
        let seq = *tree.slot(e).children.last()?;
        let NodeKind::Action(old) = &tree.slot(*tree.slot(seq).children.last()?).kind else {
            return None;
        };
        let within = step.saturating_add(d.schema(old).duration);
        let passed = std::cell::OnceCell::new();
        let mut found = None;
        planner.for_each_own_operator_making(robot, &condition, &mut |op| {
            let a = &op.action;
            let fits = op.pre.iter().all(|p| holds(belief, p))
                && a != old
                && a != action
                && d.schema(a).duration <= within
                && a.unmet_pre(d, belief).is_none()
                && {
                    let passed: &Vec<Literal> = passed.get_or_init(|| {
                        tree.goals_passed_before(e)
                            .into_iter()
                            .filter(|l| holds(belief, l))
                            .collect()
                    });
                    let effects = a.effects(d, belief);
                    !passed.iter().chain(protected).any(|l| effects.undoes(l))
                }
                && resolve_conflict(
                    planner,
                    tree,
                    tree.slot(e).id,
                    a,
                    belief,
                    &mut IdAllocator::robot(robot),
                )
                .is_none();
            if fits {
                found = Some(op);
            }
            !fits
        });
        if let Some(op) = found {
            return Some(Shortcut {
                target: tree.slot(e).id,
                condition,
                op,
            });
        }
        e = tree.parent(tree.parent(e)?)?;
    }
    None
}

/// What [`shortcut_at_start`] found: the extension to replace, its
/// condition, and the operator whose action starts instead.
#[derive(Clone, Debug)]
pub struct Shortcut {
    pub target: hbt_protocol::NodeId,
    pub condition: Literal,
    pub op: hbt_planning::Operator,
}

impl Shortcut {
    /// The patch that replaces the extension by the shortcut's (for `tree`,
    /// the tree it was found in).
    pub fn patch(&self, planner: &Planner, tree: &Tree, belief: &AtomSet, ids: &mut IdAllocator) -> Patch {
        let s = tree.find(self.target).expect("a shortcut of the current tree");
        let mut above = tree.ancestor_conditions(s);
        above.push(self.condition);
        // Every precondition holds; h_add orders them (all at no cost) and
        // spots their conflicts as for any extension.
        let costs = planner.h_add(belief);
        local_expansion(
            planner,
            tree,
            self.target,
            self.condition,
            &self.op,
            belief,
            &costs,
            &above,
            ids,
        )
    }
}

/// The patch that replaces node `target` by the local extension of
/// `condition` with `op`'s action, its preconditions in order; `above` are
/// the conditions being achieved above it (`condition` among them).
#[allow(clippy::too_many_arguments)]
fn local_expansion(
    planner: &Planner,
    tree: &Tree,
    target: hbt_protocol::NodeId,
    condition: Literal,
    op: &hbt_planning::Operator,
    belief: &AtomSet,
    costs: &Costs,
    above: &[Literal],
    ids: &mut IdAllocator,
) -> Patch {
    let pre = planner.ordered_pre_within(op, belief, costs, above);
    let subtree = expansion_subtree(condition, &pre, &op.action, ExpandedBy::Local, ids);
    Patch {
        id: ids.patch(),
        base_version: tree.version(),
        ops: vec![PatchOp::Replace { target, subtree }],
    }
}

/// The conflict rule for an action about to start (node `action_node`): the
/// local extension it ends (its Sequence's Fallback), that extension's
/// condition, and the move of [`resolve_conflict`] with the condition it
/// moves before, if starting it would undo a condition checked before it.
pub fn conflict_at_start(
    planner: &Planner,
    tree: &Tree,
    action_node: hbt_protocol::NodeId,
    action: &GroundAction,
    belief: &AtomSet,
    ids: &mut IdAllocator,
) -> Option<(hbt_protocol::NodeId, Literal, Patch, Literal)> {
    let seq = tree.parent(tree.find(action_node)?)?;
    let root = tree.parent(seq)?;
    let NodeTag::Expansion {
        condition,
        by: ExpandedBy::Local,
    } = tree.slot(root).tag
    else {
        return None;
    };
    let id = tree.slot(root).id;
    let (mv, before) = resolve_conflict(planner, tree, id, action, belief, ids)?;
    Some((id, condition, mv, before))
}

/// PA-BT's conflict rule. The expansion rooted at `node` runs `action`; if
/// the action would undo a condition that an enclosing Sequence checks before
/// the branch holding `node` (and that holds now), the branch moves just
/// before that condition, so it is achieved first. Returns the move as a
/// patch for the tree's current version, and the condition it moved before.
pub fn resolve_conflict(
    planner: &Planner,
    tree: &Tree,
    node: hbt_protocol::NodeId,
    action: &GroundAction,
    belief: &AtomSet,
    ids: &mut IdAllocator,
) -> Option<(Patch, Literal)> {
    let d = planner.domain();
    // The action's effects, once for every condition looked at.
    let effects = std::cell::OnceCell::new();
    let undone = |l: &Literal| effects.get_or_init(|| action.effects(d, belief)).undoes(l);
    let mut child = tree.find(node)?;
    while let Some(p) = tree.parent(child) {
        let seq = tree.slot(p);
        if seq.kind == NodeKind::Sequence {
            let pos = seq.children.iter().position(|c| *c == child)?;
            for (j, &sib) in seq.children[..pos].iter().enumerate() {
                if let Some(l) = tree.checked_condition(sib)
                    && hbt_protocol::action::holds(belief, &l)
                    && undone(&l)
                {
                    let patch = Patch {
                        id: ids.patch(),
                        base_version: tree.version(),
                        ops: vec![PatchOp::Move {
                            target: tree.slot(child).id,
                            parent: seq.id,
                            index: j as u32,
                        }],
                    };
                    return Some((patch, l));
                }
            }
        }
        child = p;
    }
    None
}
