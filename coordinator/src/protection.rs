//! What each robot's tree relies on right now, so that the others leave it
//! alone: PA-BT's conflict rule across robots.
//!
//! A robot's tree is walked as the engine would tick it, over Alex's view:
//! every Sequence on the active path (the path to the node that runs or
//! fails next) needs all of its checked conditions that hold now, those
//! before the active child (achieved, still needed by the step they lead to)
//! and those after it (true already, needed once the active child is done:
//! the dog fetching the knife needs the basket to stay low). Another robot
//! that would undo one of them waits instead (`TickMsg::protect`).
//!
//! Each such condition comes with whose it is: `None` for the tree's own
//! conditions, `Some(r)` for what robot `r`'s action in the relaxed plan of
//! a failed condition needs, and for what the tree achieved at robot `r`'s
//! request (`r` may consume it: that is what it asked for). Robot `r` is not held back by the latter: it
//! is its own step to take (the drone need not stay landed because the
//! relaxed plan for the letter on the porch has the drone take off).

use hbt_protocol::action::holds;
use hbt_protocol::tree::{ExpandedBy, NodeTag};
use hbt_protocol::{AtomSet, Literal, NodeKind, RobotIdx, Tree};

/// How a node would come out of a tick, as far as conditions tell (an action
/// counts as running).
#[derive(Clone, Copy, PartialEq, Eq)]
enum Outcome {
    Success,
    Failure,
    Running,
}

/// A condition relied on, and whose step needs it (see the module doc).
pub type Use = (Literal, Option<RobotIdx>);

/// What the relaxed plans (Alex's planner) say about conditions not met yet.
pub trait Foresight {
    /// What achieving the failed, not yet extended condition `c` will rely
    /// on, each with whose action needs it (a relaxed plan's preconditions).
    fn needs(&mut self, c: &Literal) -> Vec<(Literal, RobotIdx)>;
    /// Whether achieving the unmet condition `c` takes an action that
    /// undoes `l` (an action of its relaxed plan, whoever's it is).
    fn undoes_on_way(&mut self, c: &Literal, l: &Literal) -> bool;
}

/// No foresight: a failed condition not extended yet relies on nothing
/// (and achieving one undoes nothing on its way). What a tree relies on
/// for certain, cheaply: Alex's look at the world after a tick
/// (`Alex::protections`).
pub struct Unforeseen;

impl Foresight for Unforeseen {
    fn needs(&mut self, _: &Literal) -> Vec<(Literal, RobotIdx)> {
        Vec::new()
    }
    fn undoes_on_way(&mut self, _: &Literal, _: &Literal) -> bool {
        false
    }
}

fn walk(tree: &Tree, s: u32, state: &AtomSet, needs: &mut dyn Foresight, out: &mut Vec<Use>) -> Outcome {
    let n = tree.slot(s);
    match &n.kind {
        NodeKind::Condition(l) => {
            if holds(state, l) {
                Outcome::Success
            } else {
                Outcome::Failure
            }
        }
        NodeKind::Wait { condition, .. } => {
            if holds(state, condition) {
                Outcome::Success
            } else {
                Outcome::Running
            }
        }
        NodeKind::Action(_) => Outcome::Running,
        NodeKind::Sequence => {
            let mut active = None;
            let held: Vec<(usize, Literal)> = n
                .children
                .iter()
                .enumerate()
                .filter_map(|(i, &c)| tree.checked_condition(c).map(|l| (i, l)))
                .filter(|(_, l)| holds(state, l))
                .collect();
            // Work done for another robot is kept from everyone but that
            // robot: the bottle the arm put into the basket for the other
            // arm is that arm's to take out.
            let whose = |i: usize| match &tree.slot(n.children[i]).tag {
                NodeTag::Expansion {
                    by: ExpandedBy::Delegated { requester, .. },
                    ..
                } => Some(*requester),
                _ => None,
            };
            let at = out.len();
            let mut active_at = n.children.len();
            for (i, &c) in n.children.iter().enumerate() {
                let o = walk(tree, c, state, needs, out);
                if o != Outcome::Success {
                    // A failed condition nobody has extended yet: what its
                    // relaxed plan will rely on.
                    if o == Outcome::Failure
                        && let NodeKind::Condition(l) = &tree.slot(c).kind
                    {
                        for (x, r) in needs.needs(l) {
                            if !out.contains(&(x, Some(r))) {
                                out.push((x, Some(r)));
                            }
                        }
                    }
                    active = Some(o);
                    active_at = i;
                    break;
                }
            }
            // A later step that holds now is needed once the active one is
            // done, unless the active one's branch is to make it false on
            // its way: the toolbox that is to end closed must be open while
            // the tools go in; the arm waiting for the drone's basket on its
            // table needs the drone to take off, though its last goal is the
            // drone landed where it stands (the plan for what it waits for
            // undoes the later step: holding that step back would only
            // stall the team until the hold runs out).
            // Nor is a condition whose undoing is what this Sequence is for
            // (`closed(cabinet)` in the extension of `not closed(cabinet)`):
            // whoever undoes it does the step's work. Held, two dogs that
            // both mean to open the cabinet would each wait for the other.
            let serves = |l: &Literal| {
                tree.parent(s).is_some_and(|p| {
                    matches!(&tree.slot(p).tag, NodeTag::Expansion { condition, .. } if *condition == l.negated())
                })
            };
            let kept: Vec<Use> = held
                .into_iter()
                .filter(|(_, l)| !serves(l))
                .filter(|(i, l)| {
                    *i <= active_at
                        || !(wants(tree, n.children[active_at], &l.negated(), state)
                            || undone_on_way(tree, n.children[active_at], l, state, needs))
                })
                .map(|(i, l)| (l, whose(i)))
                .filter(|u| !out.contains(u))
                .collect();
            out.splice(at..at, kept);
            active.unwrap_or(Outcome::Success)
        }
        NodeKind::Fallback => {
            for &c in &n.children {
                let o = walk(tree, c, state, needs, out);
                if o != Outcome::Failure {
                    return o;
                }
            }
            Outcome::Failure
        }
        // Parallel children run together: each one's needs count.
        NodeKind::Parallel { .. } => {
            let mut any_running = false;
            for &c in &n.children {
                any_running |= walk(tree, c, state, needs, out) == Outcome::Running;
            }
            if any_running {
                Outcome::Running
            } else {
                Outcome::Success
            }
        }
    }
}

/// Whether the subtree at slot `s` checks `lit` where it does not hold yet
/// (a step of its branch is to make it true).
fn wants(tree: &Tree, s: u32, lit: &Literal, state: &AtomSet) -> bool {
    let mut stack = vec![s];
    while let Some(x) = stack.pop() {
        if let NodeKind::Condition(l) = &tree.slot(x).kind
            && l == lit
            && !holds(state, l)
        {
            return true;
        }
        stack.extend(tree.slot(x).children.iter().copied());
    }
    false
}

/// Whether achieving a condition the subtree at slot `s` checks or waits
/// for, unmet now, takes an action that undoes `lit` (see
/// [`Foresight::undoes_on_way`]).
fn undone_on_way(tree: &Tree, s: u32, lit: &Literal, state: &AtomSet, foresight: &mut dyn Foresight) -> bool {
    let mut stack = vec![s];
    while let Some(x) = stack.pop() {
        let n = tree.slot(x);
        if let NodeKind::Condition(c) | NodeKind::Wait { condition: c, .. } = &n.kind
            && !holds(state, c)
            && foresight.undoes_on_way(c, lit)
        {
            return true;
        }
        stack.extend(n.children.iter().copied());
    }
    false
}

/// The conditions `tree` relies on in `state` (see the module doc); nothing
/// once the whole tree succeeds. `foresight` says what achieving a failed,
/// not yet extended condition will rely on and undo (a relaxed plan's).
/// What the branch of the goal after the one the robot is on relies on
/// now, each with whose it is, if that branch is built (see `Alex`'s use
/// of it: only what another robot's goals name is kept from them).
pub fn next_goal_in_use(tree: &Tree, state: &AtomSet) -> Vec<Use> {
    let root = &tree.slot(Tree::ROOT_SLOT).children;
    let unmet = |c: u32| tree.checked_condition(c).is_some_and(|g| !holds(state, &g));
    let mut out = Vec::new();
    if let Some(k) = root.iter().position(|&c| unmet(c))
        && let Some(&next) = root.get(k + 1)
        && unmet(next)
        && !tree.slot(next).children.is_empty()
    {
        walk(tree, next, state, &mut Unforeseen, &mut out);
    }
    out
}

pub fn in_use(tree: &Tree, state: &AtomSet, needs: &mut dyn Foresight) -> Vec<Use> {
    let mut out = Vec::new();
    if walk(tree, Tree::ROOT_SLOT, state, needs, &mut out) == Outcome::Success {
        out.clear();
    }
    out
}
