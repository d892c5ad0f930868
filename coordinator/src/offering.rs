//! Help offered: a less busy robot takes a precondition that a busy robot
//! extended its own tree for and has not started, when the busy robot
//! would be done sooner for it (issue 32, decision 31).
//!
//! The paper's robots fix what they can themselves and call for help only
//! where they cannot: the manipulator that must open the oven and the
//! fridge, fetch the pie, put it in and switch the oven on does all of it
//! while the dog beside it stands idle (9 ticks where the team needs 6).
//! Alex, who sees every robot's queue, offers the idle (or less busy)
//! robot's help instead: the busy robot's own branch for the precondition becomes a
//! `Wait` and the idle robot gets the job, as if the busy robot had called
//! for help; the busy robot goes on with the steps after it meanwhile
//! (work while waiting).
//!
//! This module finds the candidates (pure reads of the mirrors); Alex
//! weighs each against the best idle helper and hands the job over.

use hbt_planning::{Costs, INF, Planner};
use hbt_protocol::action::holds;
use hbt_protocol::tree::{ExpandedBy, NodeKind, NodeTag, Tree};
use hbt_protocol::{AtomSet, GroundAction, Literal, NodeId, RobotIdx};

/// At most this many candidates are weighed per tick (each costs the
/// reasoner's choice among the idle robots): a thousand busy robots'
/// trees are not searched for a few idle ones.
pub const MAX_CANDIDATES_PER_TICK: usize = 16;

/// A precondition a busy robot is achieving itself, not started.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Candidate {
    pub robot: RobotIdx,
    /// The root of its branch (`Fallback(c, Sequence(pre..., a))`).
    pub node: NodeId,
    pub condition: Literal,
    /// The conditions its tree is achieving above it.
    pub ancestors: Vec<Literal>,
    /// Estimated ticks of the robot's own steps before the branch (in the
    /// Sequences on the way up to its goal) and after it (in the branch's
    /// own Sequence, before the action that needs the condition): what it
    /// does meanwhile while another achieves the condition.
    pub before: u32,
    pub after: u32,
    /// The robot's own estimated cost of the condition (its cheapest
    /// achiever's duration plus h_add of its preconditions).
    pub own: u32,
}

impl Candidate {
    /// Estimated ticks the robot saves when another achieves the condition
    /// at estimated cost `helper`: it would have been done with the action
    /// needing it at `before + own + after`, and is at `max(before + after,
    /// helper)` (it waits at the action for what is not there yet).
    pub fn gain(&self, helper: u32) -> u32 {
        let meanwhile = self.before.saturating_add(self.after);
        meanwhile
            .saturating_add(self.own)
            .saturating_sub(meanwhile.max(helper))
    }
}

/// What Alex knows of one robot for the search: its tree, its own goals
/// (not the jobs it does for others), and the action it started before
/// this tick that is still running, if any (its branch is not moved: the
/// robot would stop it half done).
pub struct Busy<'a> {
    pub robot: RobotIdx,
    pub tree: &'a Tree,
    pub goals: &'a [(Literal, u32)],
    /// The mission's goals, every robot's and those held back.
    pub mission: &'a [Literal],
    pub running: Option<&'a GroundAction>,
}

/// The candidates of `robot`'s step in progress (the first goal of its
/// root Sequence that does not hold, when that is one of its own goals):
/// each branch it extended itself below the goal whose condition does not
/// hold, with nothing below it waiting for another robot and not holding
/// the action it has running. Preorder: the soonest needed first.
pub fn candidates(
    planner: &Planner,
    costs: &Costs,
    state: &AtomSet,
    busy: &Busy<'_>,
    can_help: &dyn Fn(usize) -> bool,
    limit: usize,
    out: &mut Vec<Candidate>,
) {
    let tree = busy.tree;
    // Every goal of the robot's not met yet, in its order. A later goal's
    // precondition is offered as well (the dog brings the second glove to
    // the washer while the manipulator washes the first), its `before`
    // counting the goals ahead of it; but not one about a thing another
    // unmet goal of the mission names: the strawberries to be cooked and then
    // put in the jar, set on the stove by the dog while the manipulator
    // moved the cooked ones, came back to the same state again and again.
    let open: Vec<(u32, Literal)> = tree
        .slot(Tree::ROOT_SLOT)
        .children
        .iter()
        .filter_map(|&c| Some((c, tree.checked_condition(c)?)))
        .filter(|(_, g)| !holds(state, g))
        .collect();
    for (i, &(step, goal)) in open.iter().enumerate() {
        if !busy.goals.iter().any(|(g, _)| *g == goal) {
            return; // a job for another robot: not this robot's to give away
        }
        let from = out.len();
        in_goal(planner, costs, state, busy, step, can_help, limit, out);
        if i > 0 {
            let named_elsewhere = |c: &Candidate| {
                c.condition
                    .atom
                    .args
                    .iter()
                    .filter(|o| **o != hbt_protocol::ObjId::NONE)
                    .any(|o| {
                        busy.mission
                            .iter()
                            .any(|g| *g != goal && !holds(state, g) && g.atom.args.contains(o))
                    })
            };
            let mut k = from;
            while k < out.len() {
                if named_elsewhere(&out[k]) {
                    out.remove(k);
                } else {
                    k += 1;
                }
            }
        }
        if out.len() >= limit {
            return;
        }
    }
}

/// [`candidates`] in the branch `step` of one goal.
#[allow(clippy::too_many_arguments)]
fn in_goal(
    planner: &Planner,
    costs: &Costs,
    state: &AtomSet,
    busy: &Busy<'_>,
    step: u32,
    can_help: &dyn Fn(usize) -> bool,
    limit: usize,
    out: &mut Vec<Candidate>,
) {
    let tree = busy.tree;
    let mut stack: Vec<u32> = tree.slot(step).children.iter().rev().copied().collect();
    while let Some(s) = stack.pop() {
        if out.len() >= limit {
            return;
        }
        let slot = tree.slot(s);
        if let NodeTag::Expansion {
            condition,
            by: ExpandedBy::Local,
        } = &slot.tag
        {
            if holds(state, condition) {
                continue; // done: nothing below it runs now
            }
            if !has_wait_or(tree, s, busy.running)
                && !worked_on_before(tree, s, Tree::ROOT_SLOT, state, condition)
                && made_by_one_of(planner, condition, can_help)
            {
                let ancestors = tree.ancestor_conditions(s);
                let mut exclude = ancestors.clone();
                exclude.push(*condition);
                let own = crate::allocation::estimate(planner, costs, state, busy.robot, condition, &exclude);
                if own < INF {
                    let (before, after) = around(tree, s, Tree::ROOT_SLOT, planner, costs, state);
                    out.push(Candidate {
                        robot: busy.robot,
                        node: slot.id,
                        condition: *condition,
                        ancestors,
                        before,
                        after,
                        own,
                    });
                }
            }
        }
        stack.extend(slot.children.iter().rev().copied());
    }
}

/// Whether a robot that `can_help` has an action that makes `lit` true
/// (whatever its preconditions): most of a busy robot's conditions name it
/// (where it stands, what it holds), and nobody else can take those.
fn made_by_one_of(planner: &Planner, lit: &Literal, can_help: &dyn Fn(usize) -> bool) -> bool {
    let mut found = false;
    planner.for_each_operator_making(lit, &mut |op| {
        found = can_help(op.action.robot.index());
        !found
    });
    found
}

/// Whether the subtree at `s` has a Wait (help asked for below it), or the
/// action `running`.
fn has_wait_or(tree: &Tree, s: u32, running: Option<&GroundAction>) -> bool {
    match &tree.slot(s).kind {
        NodeKind::Wait { .. } => return true,
        NodeKind::Action(a) if Some(a) == running => return true,
        _ => {}
    }
    tree.slot(s)
        .children
        .iter()
        .any(|&c| has_wait_or(tree, c, running))
}

/// Whether the thing `condition` is about (its first argument: the pot of
/// `on(pot, stove)`) is one the robot still works on before the branch at
/// `s`: the subject of an unmet condition checked before it in a Sequence
/// up to the goal's branch `step`, or of one below such a condition. Handing it to another then splits one thing's steps
/// between two robots that both want it: the dog set the pot on the stove
/// while the manipulator was to fill it at the sink first, each took it
/// from the other, and the run livelocked (`make_a_basic_brine`). The
/// oven the manipulator walks to (`at(robot, oven)`) is not worked on:
/// the quadruped may open it.
fn worked_on_before(tree: &Tree, s: u32, step: u32, state: &AtomSet, condition: &Literal) -> bool {
    let subject = condition.atom.args[0];
    let about = |l: &Literal| !holds(state, l) && l.atom.args[0] == subject;
    fn any_below(tree: &Tree, c: u32, f: &dyn Fn(&Literal) -> bool) -> bool {
        tree.checked_condition(c).is_some_and(|l| f(&l))
            || tree.slot(c).children.iter().any(|&k| any_below(tree, k, f))
    }
    sequences_up(tree, s, step)
        .iter()
        .any(|(kids, k)| kids[..*k].iter().any(|&c| any_below(tree, c, &about)))
}

/// The Sequences on the way from the branch at `s` up to the goal's branch
/// `step`, nearest first: each one's children and the place of the way in
/// them.
fn sequences_up(tree: &Tree, s: u32, step: u32) -> Vec<(&[u32], usize)> {
    let mut out = Vec::new();
    let mut x = s;
    while x != step {
        let Some(p) = tree.parent(x) else { break };
        if matches!(tree.slot(p).kind, NodeKind::Sequence) {
            let kids = tree.slot(p).children.as_slice();
            out.push((kids, kids.iter().position(|&c| c == x).unwrap_or(0)));
        }
        x = p;
    }
    out
}

/// The estimated ticks of the unmet conditions checked before the branch
/// at `s` in every Sequence up to the goal's branch `step`, and after it in
/// its own Sequence.
fn around(tree: &Tree, s: u32, step: u32, planner: &Planner, costs: &Costs, state: &AtomSet) -> (u32, u32) {
    let cost_of = |c: u32| {
        tree.checked_condition(c)
            .filter(|l| !holds(state, l))
            .map_or(0, |l| planner.cost(costs, state, &l).min(INF - 1))
    };
    let up = sequences_up(tree, s, step);
    let before = up.iter().fold(0u32, |a, (kids, k)| {
        kids[..*k].iter().fold(a, |a, &c| a.saturating_add(cost_of(c)))
    });
    let after = up.first().map_or(0, |(kids, k)| {
        kids[k + 1..]
            .iter()
            .fold(0u32, |a, &c| a.saturating_add(cost_of(c)))
    });
    (before, after)
}

/// Whether the node `inner` is in the subtree of the node `outer` (or is it).
pub fn within(tree: &Tree, outer: NodeId, inner: NodeId) -> bool {
    let (Some(o), Some(mut s)) = (tree.find(outer), tree.find(inner)) else {
        return false;
    };
    loop {
        if s == o {
            return true;
        }
        match tree.parent(s) {
            Some(p) => s = p,
            None => return false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn candidate(before: u32, own: u32, after: u32) -> Candidate {
        Candidate {
            robot: RobotIdx(0),
            node: NodeId(1),
            condition: Literal {
                atom: hbt_protocol::Atom::new(hbt_protocol::symbols::PredId(0), &[]),
                positive: true,
            },
            ancestors: Vec::new(),
            before,
            after,
            own,
        }
    }

    #[test]
    fn the_gain_is_the_robots_own_cost_less_what_it_waits_for() {
        // Opening the oven (2) before fetching the pie (5): the dog opens it
        // meanwhile, and all of the robot's 2 ticks are saved.
        assert_eq!(candidate(0, 2, 5).gain(2), 2);
        // The robot has nothing to do meanwhile: it saves what the helper is
        // quicker by, nothing where the helper is as slow.
        assert_eq!(candidate(0, 3, 0).gain(1), 2);
        assert_eq!(candidate(0, 2, 0).gain(2), 0);
        // A slow helper the robot would wait for costs more than it saves.
        assert_eq!(candidate(1, 2, 1).gain(6), 0);
        assert_eq!(candidate(1, 2, 1).gain(3), 1);
    }
}
